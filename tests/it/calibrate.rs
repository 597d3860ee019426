//! End-to-end tests of `rotortwin calibrate` on the example spec
//! (configs/calibration/example.toml, a self-check on the bundled machine
//! file): the JSON's structure, the files written, the calibrated machine
//! file keeping every other line and comment, and a bad spec refused with
//! every error listed and exit code 2.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn calibrate(spec: &Path, out: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rotortwin"))
        .args(["calibrate", "--machine"])
        .arg(root().join("configs/szlh420.toml"))
        .arg("--spec")
        .arg(spec)
        .arg("--out")
        .arg(out)
        .arg("--json")
        .output()
        .expect("binary runs")
}

#[test]
fn calibrate_example_should_recover_the_machine_files_values_and_keep_its_comments() {
    let dir = tempfile::tempdir().unwrap();
    let out = calibrate(&root().join("configs/calibration/example.toml"), dir.path());
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: Value = serde_json::from_slice(&out.stdout).expect("stdout is JSON");
    let file: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("results.json")).unwrap()).unwrap();
    assert_eq!(
        v["parameters"], file["parameters"],
        "results.json holds the same report"
    );
    assert_eq!(v["converged"], true);
    assert!(v["chi2_after"].as_f64().unwrap() < v["chi2_before"].as_f64().unwrap());
    assert_eq!(v["dof"], 8 + 1 - 4, "8 targets and one prior");
    // The example's targets are the model's own values at the file's values.
    let truth = [7.0e8, 9.0e8, 50.0, 22.0];
    let params = v["parameters"].as_array().unwrap();
    assert_eq!(params.len(), 4);
    for (p, t) in params.iter().zip(truth) {
        let (x, se) = (
            p["value"].as_f64().unwrap(),
            p["standard_error"].as_f64().unwrap(),
        );
        assert!((x - t).abs() < 2.0 * se, "{}: {x} +- {se}, truth {t}", p["key"]);
        assert!(p["at_bound"].is_null() && p["identifiable"] == true, "{p}");
        assert!(p["transform"]["kind"].is_string());
    }
    let corr = &v["correlation"];
    assert_eq!(corr["keys"].as_array().unwrap().len(), 4);
    assert_eq!(corr["matrix"][2][2], 1.0);
    let sv = v["singular_values"].as_array().unwrap();
    assert_eq!(sv.len(), 4);
    assert!(sv
        .iter()
        .all(|s| s["value"].is_f64() && s["direction"].as_array().unwrap().len() == 4));
    assert_eq!(v["not_identifiable"].as_array().unwrap().len(), 0);
    let res = v["residuals"].as_array().unwrap();
    assert_eq!(res.len(), 8);
    for r in res {
        for k in ["target", "run", "quantity", "unit"] {
            assert!(r[k].is_string(), "{k} in {r}");
        }
        for k in [
            "measured",
            "sigma",
            "before",
            "after",
            "before_sigmas",
            "after_sigmas",
        ] {
            assert!(r[k].is_f64(), "{k} in {r}");
        }
        assert!(r["after_sigmas"].as_f64().unwrap().abs() < 1.0, "{r}");
    }
    assert_eq!(v["priors"][0]["key"], "bearings.1.stiffness_n_per_m");
    for f in ["residuals.svg", "residuals.png", "calibrated.toml"] {
        assert!(dir.path().join(f).exists(), "{f}");
    }
    check_calibrated_file(&dir.path().join("calibrated.toml"), params);
}

/// calibrated.toml differs from the machine file only in the four free keys'
/// lines and one comment line above each; every original comment is kept.
fn check_calibrated_file(path: &Path, params: &[Value]) {
    let original = std::fs::read_to_string(root().join("configs/szlh420.toml")).unwrap();
    let calibrated = std::fs::read_to_string(path).unwrap();
    let new_lines: Vec<&str> = calibrated.lines().collect();
    let added: Vec<&&str> = new_lines
        .iter()
        .filter(|l| l.starts_with("# calibrated by "))
        .collect();
    assert_eq!(added.len(), 4, "{added:?}");
    assert!(added
        .iter()
        .all(|l| l.contains("configs/calibration/example.toml")));
    let kept: Vec<&str> = new_lines
        .iter()
        .copied()
        .filter(|l| !l.starts_with("# calibrated by "))
        .collect();
    let old: Vec<&str> = original.lines().collect();
    assert_eq!(kept.len(), old.len());
    let changed: Vec<(&str, &str)> = old.iter().copied().zip(kept).filter(|(a, b)| a != b).collect();
    assert_eq!(changed.len(), 4, "{changed:#?}");
    for (a, b) in changed {
        let (ka, ca) = a.split_once('#').unwrap();
        let (kb, cb) = b.split_once('#').unwrap();
        assert_eq!(ca, cb, "the key's comment is kept");
        assert_eq!(ka.split('=').next(), kb.split('=').next(), "same key");
    }
    // And it is a valid machine file holding the fitted values.
    let f = rotortwin::machine::parse_str(&calibrated, path, &[]).unwrap();
    let k1 = f.bearings.ordered()[0].1.stiffness_n_per_m;
    assert!(
        (k1 / params[0]["value"].as_f64().unwrap() - 1.0).abs() < 1e-6,
        "{k1}"
    );
}

#[test]
fn calibrate_should_refuse_a_bad_spec_before_any_run_listing_every_error() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(root().join("configs/calibration/example.toml")).unwrap();
    let bad = text
        .replacen(
            "key = \"die.plateau_pressure_mpa\"",
            "key = \"die.plateau_presure_mpa\"",
            1,
        )
        .replacen("start = 30.0", "start = 300.0", 1)
        .replacen("pedestal = 2", "pedestal = 3", 1);
    let spec: PathBuf = dir.path().join("bad.toml");
    std::fs::write(&spec, bad).unwrap();
    let started = std::time::Instant::now();
    let out = calibrate(&spec, &dir.path().join("out"));
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    println!("{err}");
    assert!(err.contains("3 error(s)"), "{err}");
    for key in ["parameters.3.key", "parameters.4.lower", "targets.7.pedestal"] {
        assert!(err.contains(key), "{key} in {err}");
    }
    assert!(err.matches("(fix: ").count() >= 3, "{err}");
    assert!(err.contains("did you mean `plateau_pressure_mpa`?"), "{err}");
    assert!(!dir.path().join("out").exists(), "nothing was run or written");
    assert!(started.elapsed().as_secs_f64() < 5.0);
}
