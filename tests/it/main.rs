//! rotortwin's end-to-end tests, as one test binary (one link instead of
//! one per file; docs/testing.md). Each module was a file of its own in
//! `tests/` before 2026-12-25 and keeps its name, so a test is run with
//! `cargo test --workspace --test it -- MODULE::NAME`.
//!
//! Two tiers (docs/testing.md): `cargo test --workspace` runs the default
//! tier; the validation tier's acceptance runs at full size are
//! `#[ignore = "validation tier: ..."]` and run with
//! `cargo test --workspace -- --ignored`.

mod common;

mod acceptance;
mod alarm_faults;
mod bearings;
mod broker_acl;
mod calibrate;
mod cli;
mod clock_and_silence;
mod constants_table;
mod daemon;
mod drawn_plants;
mod faults;
mod foreign_plants;
mod layering;
mod live_stream;
mod live_twin;
mod mcap_python;
mod overload;
mod plant_time;
mod sparkplug_host;
mod systemd_notify;
mod twin;
