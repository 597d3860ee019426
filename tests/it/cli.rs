//! End-to-end tests of the `rotortwin` command line on the bundled machine file.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rotortwin"))
}

fn machine() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/szlh420.toml")
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("binary runs")
}

fn json(args: &[&str]) -> Value {
    let out = run(args);
    assert!(
        out.status.success(),
        "{args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("stdout is JSON")
}

#[test]
fn check_should_accept_the_bundled_machine_file() {
    let m = machine();
    let out = run(&["check", "--machine", m.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains("OK"));
}

#[test]
fn check_should_reject_a_bad_file_with_exit_code_2_and_name_every_key() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(machine()).unwrap();
    let bad = text
        .replacen("length_mm = 60.0", "length_mm = -60.0", 1)
        .replacen("ball_count = 25", "bal_count = 25", 1);
    let p = dir.path().join("bad.toml");
    std::fs::write(&p, bad).unwrap();
    let out = run(&["check", "--machine", p.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bearings.2.bal_count") && err.contains("did you mean `ball_count`"),
        "{err}"
    );
    assert!(err.contains("shaft.elements.7.length_mm"), "{err}");
}

#[test]
fn modes_json_should_have_the_documented_fields_in_ascending_frequency() {
    let m = machine();
    let v = json(&[
        "modes",
        "--machine",
        m.to_str().unwrap(),
        "--speed-rpm",
        "300",
        "--count",
        "6",
        "--json",
    ]);
    assert_eq!(v["speed_rpm"], 300.0);
    let modes = v["modes"].as_array().unwrap();
    assert_eq!(modes.len(), 6);
    let mut last = 0.0;
    for md in modes {
        let f = md["frequency_hz"].as_f64().unwrap();
        assert!(f >= last);
        last = f;
        assert!(md["damping_ratio"].is_f64() && md["log_decrement"].is_f64());
        assert!(["forward", "backward", "planar"].contains(&md["whirl"].as_str().unwrap()));
    }
}

#[test]
fn modes_should_honour_set_overrides() {
    let m = machine();
    let base = [
        "modes",
        "--machine",
        m.to_str().unwrap(),
        "--count",
        "2",
        "--json",
        "--set",
        "bearings.support=linear",
    ];
    let a = json(&base);
    let mut longer = base.to_vec();
    longer.extend(["--set", "shaft.elements.7.length_mm=120"]);
    let b = json(&longer);
    let (fa, fb) = (
        a["modes"][0]["frequency_hz"].as_f64().unwrap(),
        b["modes"][0]["frequency_hz"].as_f64().unwrap(),
    );
    assert!(
        (fa - fb).abs() > 0.1,
        "changing l7 must change the first mode: {fa} vs {fb}"
    );
    let out = run(&[
        "modes",
        "--machine",
        m.to_str().unwrap(),
        "--set",
        "bearings.9.clearance_um=40",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("bearings.9"));
}

#[test]
fn static_json_should_list_every_node_and_both_reactions() {
    let m = machine();
    let v = json(&[
        "static",
        "--machine",
        m.to_str().unwrap(),
        "--json",
        "--set",
        "bearings.support=linear",
        "--set",
        "gear.model=rigid-disk",
        "--set",
        "die.process_load=none",
    ]);
    let nodes = v["nodes"].as_array().unwrap();
    assert_eq!(nodes.len(), 21);
    assert_eq!(nodes[0]["node"], 1);
    for k in ["x_m", "y_m", "theta_x_rad", "theta_y_rad"] {
        assert!(nodes[18][k].is_f64(), "{k}");
    }
    let y19 = nodes[18]["y_m"].as_f64().unwrap();
    assert!((y19 / -24.9e-6 - 1.0).abs() < 0.02, "{y19}");
    let r = v["reactions"].as_array().unwrap();
    assert_eq!(
        (r[0]["bearing"].as_u64(), r[1]["bearing"].as_u64()),
        (Some(1), Some(2))
    );
    let sum = r[0]["fy_n"].as_f64().unwrap() + r[1]["fy_n"].as_f64().unwrap();
    assert!((sum - 5174.0).abs() < 5.0, "reactions carry the weight: {sum}");
}

#[test]
fn campbell_should_write_a_plot_and_the_data() {
    let m = machine();
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("c");
    let v = json(&[
        "campbell",
        "--machine",
        m.to_str().unwrap(),
        "--speeds-rpm",
        "0:600:300",
        "--count",
        "4",
        "--out",
        out_dir.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(v["points"].as_array().unwrap().len(), 3);
    for f in ["campbell.svg", "campbell.png", "campbell.csv", "campbell.json"] {
        let p = out_dir.join(f);
        assert!(
            p.metadata().map(|m| m.len() > 200).unwrap_or(false),
            "{f} missing or empty"
        );
    }
    let svg = std::fs::read_to_string(out_dir.join("campbell.svg")).unwrap();
    assert!(svg.contains("1X") && svg.contains("forward whirl"));
    let csv = std::fs::read_to_string(out_dir.join("campbell.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 3 * 4);
}

#[test]
fn bad_speed_range_should_be_an_argument_error() {
    let m = machine();
    let out = run(&[
        "campbell",
        "--machine",
        m.to_str().unwrap(),
        "--speeds-rpm",
        "0:100",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("FROM:TO:STEP"));
}

#[test]
fn simulate_should_write_the_papers_figures_csv_and_the_documented_json() {
    let m = machine();
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("s");
    let v = json(&[
        "simulate",
        "--machine",
        m.to_str().unwrap(),
        "--duration-s",
        "0.3",
        "--node",
        "19",
        "--node",
        "2",
        "--output-every",
        "2",
        "--out",
        out_dir.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(v["steps"], 3000);
    assert!(v["wall_s"].as_f64().unwrap() > 0.0);
    let nodes = v["nodes"].as_array().unwrap();
    assert_eq!(
        (nodes[0]["node"].as_u64(), nodes[1]["node"].as_u64()),
        (Some(19), Some(2))
    );
    for k in [
        "max_abs_x_m",
        "max_abs_y_m",
        "mean_x_m",
        "mean_y_m",
        "pp_x_m",
        "pp_y_m",
    ] {
        assert!(nodes[0][k].is_f64(), "{k}");
    }
    let mean_x = nodes[0]["mean_x_m"].as_f64().unwrap();
    assert!(
        (mean_x / -1.79e-3 - 1.0).abs() < 0.03,
        "the die sits at its loaded offset: {mean_x}"
    );
    assert!(nodes[0]["peaks_x"].as_array().unwrap()[0]["frequency_hz"].is_f64());
    assert!(nodes[0]["peaks_x"][0]["amplitude_m"].is_f64());
    let motion = nodes[0]["motion"].as_str().unwrap();
    assert!([
        "period-1",
        "period-n",
        "quasi-periodic",
        "chaotic",
        "undetermined"
    ]
    .contains(&motion));
    for f in [
        "node19_x.svg",
        "node19_x.png",
        "node19_y.png",
        "node2_x.png",
        "node2_y.svg",
        "timeseries.csv",
        "summary.json",
    ] {
        assert!(
            out_dir.join(f).metadata().map(|m| m.len() > 200).unwrap_or(false),
            "{f}"
        );
    }
    let csv = std::fs::read_to_string(out_dir.join("timeseries.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 1501);
    assert!(csv.starts_with("t_s,n19_x_m,n19_y_m,n19_ax_m_per_s2,n19_ay_m_per_s2,n2_x_m"));
}

#[test]
fn sweep_should_draw_a_bifurcation_diagram_over_any_key() {
    let m = machine();
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("b");
    let v = json(&[
        "sweep",
        "--machine",
        m.to_str().unwrap(),
        "--param",
        "bearings.1.clearance_um",
        "--with",
        "bearings.2.clearance_um",
        "--from",
        "10",
        "--to",
        "80",
        "--steps",
        "3",
        "--duration-s",
        "0.6",
        "--discard-s",
        "0.2",
        "--out",
        out_dir.to_str().unwrap(),
        "--json",
    ]);
    let pts = v["points"].as_array().unwrap();
    assert_eq!(pts.len(), 3);
    assert_eq!(pts[2]["value"], 80.0);
    // 0.2-0.6 s analysed at 300 r/min: sections at 0.2, 0.4 and 0.6 s.
    assert_eq!(pts[0]["poincare_x_m"].as_array().unwrap().len(), 3);
    // Larger clearance, larger die response (the paper's trend).
    assert!(pts[2]["max_abs_x_m"].as_f64().unwrap() > pts[0]["max_abs_x_m"].as_f64().unwrap());
    for f in [
        "bifurcation.svg",
        "bifurcation.png",
        "bifurcation.csv",
        "bifurcation.json",
    ] {
        assert!(out_dir.join(f).exists(), "{f}");
    }
    let out = run(&[
        "sweep",
        "--machine",
        m.to_str().unwrap(),
        "--param",
        "bearings.1.clearence_um",
        "--from",
        "1",
        "--to",
        "2",
        "--steps",
        "2",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("clearence_um"));
}

fn replay_exit(session: &Path, extra: &[&str]) -> (Option<i32>, String, String) {
    let cfg = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/rotortwin.toml");
    let mut args = vec!["replay", "--config", cfg.to_str().unwrap(), "--no-twin", "--json"];
    args.extend_from_slice(extra);
    args.push(session.to_str().unwrap());
    let out = run(&args);
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A test pipeline that replays a broken session must not pass: a file
/// that is not MCAP, or one of which nothing matches, exits 4; a whole
/// session exits 0; one cut short after good data prints its summary and
/// exits 5 (documented in `rotortwin replay --help`).
#[test]
fn replay_should_exit_non_zero_on_a_file_it_cannot_read_and_distinctly_on_a_truncated_one() {
    let dir = tempfile::tempdir().unwrap();
    let junk = dir.path().join("junk.mcap");
    // Deterministic bytes that are not MCAP.
    let bytes: Vec<u8> = (0..5000u32)
        .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
        .collect();
    std::fs::write(&junk, bytes).unwrap();
    let (code, _, err) = replay_exit(&junk, &[]);
    assert_eq!(code, Some(4), "{err}");
    assert!(
        err.contains("nothing was read") && err.contains("not a valid MCAP"),
        "{err}"
    );

    let whole = Path::new(env!("CARGO_MANIFEST_DIR")).join("replay/baseline.mcap");
    let (code, out, err) = replay_exit(&whole, &[]);
    assert_eq!(code, Some(0), "{err}");
    let last: Value = serde_json::from_str(out.lines().last().unwrap()).unwrap();
    let all = last["messages"].as_u64().unwrap();

    let (code, _, err) = replay_exit(&whole, &["--topic", "no/such/topic"]);
    assert_eq!(code, Some(4), "{err}");

    // Cut after about half of the file: the complete chunks are read.
    let full = std::fs::read(&whole).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &full[..full.len() * 4 / 7]).unwrap();
    let (code, out, err) = replay_exit(&cut, &[]);
    assert_eq!(code, Some(5), "{err}");
    let last: Value = serde_json::from_str(out.lines().last().unwrap()).unwrap();
    let read = last["messages"].as_u64().unwrap();
    assert!(read > 0 && read < all, "{read} of {all}");
    assert!(last["error"].as_str().unwrap().contains("ends early"), "{last}");
    assert!(err.contains("damaged after"), "{err}");
}
