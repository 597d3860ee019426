#!/usr/bin/env bash
# Reproduces the paper's Fig. 9-15 cases and the three bifurcation diagrams.
# Output goes to out/paper (not committed); the figures used by
# docs/paper-reproduction.md are copied next to this script.
# Run from the repository root: bash docs/paper-reproduction/run.sh
# Takes about 3 minutes on 2 cores (the calibration itself about 2 s).
set -euo pipefail
B=target/release/rotortwin
cargo build --release --quiet
M=configs/szlh420.toml
O=out/paper
mkdir -p "$O"
sim() { # name, then --set arguments
  local name=$1; shift
  $B simulate --machine $M "$@" --duration-s 20 --discard-s 2 --node 19 --node 2 \
     --output-every 2 --out "$O/$name" --json > "$O/$name.json"
}
sim baseline &
sim l7_90 --set shaft.elements.7.length_mm=90
wait
sim l7_120 --set shaft.elements.7.length_mm=120 &
sim e_0099 --set die.eccentricity_m=0.099
wait
sim e_0101 --set die.eccentricity_m=0.101 &
sim c_40 --set bearings.1.clearance_um=40 --set bearings.2.clearance_um=40
wait
sim c_80 --set bearings.1.clearance_um=80 --set bearings.2.clearance_um=80
$B sweep --machine $M --param shaft.elements.7.length_mm --from 50 --to 130 --steps 9 \
   --duration-s 10 --discard-s 2 --out "$O/sweep_l7" --json > "$O/sweep_l7.json"
$B sweep --machine $M --param die.eccentricity_m --from 0.098 --to 0.102 --steps 9 \
   --duration-s 10 --discard-s 2 --out "$O/sweep_e" --json > "$O/sweep_e.json"
$B sweep --machine $M --param bearings.1.clearance_um --with bearings.2.clearance_um \
   --from 10 --to 80 --steps 8 --duration-s 10 --discard-s 2 --out "$O/sweep_c" --json > "$O/sweep_c.json"
# Calibrated to the paper's baseline (configs/calibration/paper-baseline.toml),
# then the paper's other five cases with the calibrated file, nothing refitted.
$B calibrate --machine $M --spec configs/calibration/paper-baseline.toml \
   --out "$O/calibration" --json > "$O/calibration.json"
C="$O/calibration/calibrated.toml"
csim() { # name, then --set arguments
  local name=$1; shift
  $B simulate --machine "$C" "$@" --duration-s 20 --discard-s 2 --node 19 --node 2 \
     --output-every 2 --out "$O/$name" --json > "$O/$name.json"
}
csim cal_baseline &
csim cal_l7_120 --set shaft.elements.7.length_mm=120
wait
csim cal_e_0099 --set die.eccentricity_m=0.099 &
csim cal_e_0101 --set die.eccentricity_m=0.101
wait
csim cal_c_40 --set bearings.1.clearance_um=40 --set bearings.2.clearance_um=40 &
csim cal_c_80 --set bearings.1.clearance_um=80 --set bearings.2.clearance_um=80
wait
cp "$O/calibration/residuals.png" docs/paper-reproduction/calibration_residuals.png
cp "$O/cal_baseline/node19_x.png" docs/paper-reproduction/cal_baseline_node19_x.png
D=docs/paper-reproduction
for c in baseline l7_120 e_0101 c_80; do
  cp "$O/$c/node19_x.png" "$D/${c}_node19_x.png"
done
cp "$O/baseline/node2_x.png" "$D/baseline_node2_x.png"
python3 "$D/table.py"
for s in l7 e c; do cp "$O/sweep_$s/bifurcation.png" "$D/bifurcation_$s.png"; done
echo done
