#!/usr/bin/env bash
# The plant-time acceptance on all 20 drawn plants and the foreign plants
# A, C and D, with one sensor and with two (docs/twin.md, "Validation in
# plant time"; docs/testing.md, "The long acceptance"). Too long for
# `.ci/run`, whose validation tier runs the first two drawn plants: each
# plant's two-sensor commissioning computes its own maps, some 4-5 min of
# both cores, so this takes about 2.5 h on 2 cores with empty caches
# (sessions and maps are kept by content key in target/tmp, so a second
# run is some 25 min).
#
# The report (per-plant table, coverage per 10 um band, every criterion)
# goes to target/tmp/acceptance/report.md, each session's windows to
# target/tmp/acceptance/*.csv; this script copies the report to
# target/tmp/acceptance/report-<commit>.md.
set -euo pipefail
cd "$(dirname "$0")/.."
commit=$(git rev-parse --short HEAD)
status=0
ROTORTWIN_ACCEPTANCE_PLANTS=all cargo test --workspace --test it -- \
  acceptance::drawn_and_foreign_plants --ignored --nocapture || status=$?
cp target/tmp/acceptance/report.md "target/tmp/acceptance/report-$commit.md"
echo "report: target/tmp/acceptance/report-$commit.md (commit $commit)"
exit "$status"
