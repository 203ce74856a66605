//! `wmps plan postures` end to end: the JSON of docs/formats.md, a plan better than the
//! paper's random tilts, and one-line refusals.

use std::process::Command;

fn wmps(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_wmps"))
        .args(args)
        .output()
        .expect("the wmps binary runs")
}

#[test]
fn a_yaw_plan_beats_the_random_tilts_and_reports_its_gap() {
    let out = wmps(&["plan", "postures", "--max-tilt", "2", "--postures", "6"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON on stdout");
    assert_eq!(v["criterion"], "yaw");
    let postures = v["postures"].as_array().expect("postures");
    assert_eq!(postures.len(), 6);
    let max = 2f64.to_radians();
    for p in postures {
        let (t, a) = (p["tilt"].as_f64().unwrap(), p["azimuth"].as_f64().unwrap());
        assert!(t > 0.0 && t <= max * (1.0 + 1e-12), "tilt {t}");
        assert!(a.is_finite(), "azimuth {a}");
    }
    let yaw = v["sigma"]["yaw"].as_f64().unwrap();
    let base = v["baseline_sigma"]["yaw"].as_f64().unwrap();
    let proxy = v["proxy_sigma"]["yaw"].as_f64().unwrap();
    // The planned yaw σ is well below the random tilts' (tests/planning.rs: 24″ vs 37″).
    assert!(yaw < 0.8 * base, "planned {yaw} vs baseline {base}");
    // The exact prediction (common errors included) and the proxy agree closely on the
    // built-in rig.
    assert!(
        (yaw / proxy - 1.0).abs() < 0.05,
        "exact {yaw} vs proxy {proxy}"
    );
    let gap = v["gap"].as_f64().unwrap();
    assert!((0.0..0.01).contains(&gap), "gap {gap}");
    assert!(v["value"].as_f64().unwrap() >= v["bound"].as_f64().unwrap());
}

#[test]
fn bad_settings_are_refused_in_one_line() {
    for args in [
        &["plan", "postures", "--max-tilt", "0", "--postures", "6"][..],
        &["plan", "postures", "--max-tilt", "90", "--postures", "6"],
        &["plan", "postures", "--max-tilt", "NaN", "--postures", "6"],
        &["plan", "postures", "--max-tilt", "2", "--postures", "2"],
        &[
            "plan",
            "postures",
            "--max-tilt",
            "2",
            "--postures",
            "6",
            "--criterion",
            "e",
        ],
        &[
            "plan",
            "postures",
            "--max-tilt",
            "2",
            "--postures",
            "6",
            "--dataset",
            "x.json",
        ],
        &["plan", "postures", "--max-tilt", "2"],
    ] {
        let out = wmps(args);
        assert!(!out.status.success(), "{args:?} accepted");
        assert_ne!(out.status.code(), Some(101), "{args:?} panicked");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
        assert!(out.stdout.is_empty(), "{args:?} wrote to stdout");
    }
}

// ---- wmps plan postures --dataset ----

use serde_json::Value;
use std::path::PathBuf;

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("wmps-cli-plan-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn plan_json(args: &[&str]) -> Value {
    let out = wmps(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON on stdout")
}

fn check_dataset_plan(v: &Value, n: usize) {
    assert_eq!(v["model"], "proxy");
    assert_eq!(v["postures"].as_array().unwrap().len(), n);
    let yaw = v["sigma"]["yaw"].as_f64().unwrap();
    let base = v["baseline_sigma"]["yaw"].as_f64().unwrap();
    assert!(
        yaw > 0.0 && yaw < 0.8 * base,
        "planned {yaw} vs baseline {base}"
    );
    let gap = v["gap"].as_f64().unwrap();
    assert!((0.0..0.01).contains(&gap), "gap {gap}");
}

#[test]
fn a_fan_plane_dataset_is_planned_for_with_its_own_model() {
    let ds = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/rig-8-postures.json"
    );
    let common = ["plan", "postures", "--max-tilt", "2", "--postures", "6"];
    let mut args = common.to_vec();
    args.extend(["--dataset", ds]);
    let v = plan_json(&args);
    check_dataset_plan(&v, 6);
    // The dataset is of the built-in rig: its proxy σ is the built-in plan's, to the
    // difference between the resection covariance of a noisy posture and of the
    // noise-free plumb one (a few per cent).
    let built_in = plan_json(&common);
    let (a, b) = (
        v["sigma"]["yaw"].as_f64().unwrap(),
        built_in["proxy_sigma"]["yaw"].as_f64().unwrap(),
    );
    assert!((a / b - 1.0).abs() < 0.15, "dataset {a} vs built-in {b}");
}

#[test]
fn a_lighthouse_dataset_is_planned_for_with_its_own_model() {
    let ds = tmp("lh.json");
    let truth = tmp("lh.truth.json");
    let out = wmps(&[
        "simulate",
        "--postures",
        "6",
        "--seed",
        "5",
        "--transmitter",
        "lighthouse-v2",
        "--out",
        ds.to_str().unwrap(),
        "--truth",
        truth.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v = plan_json(&[
        "plan",
        "postures",
        "--max-tilt",
        "2",
        "--postures",
        "8",
        "--dataset",
        ds.to_str().unwrap(),
    ]);
    check_dataset_plan(&v, 8);
    // A bad dataset is refused in one line naming it.
    let bad = tmp("bad-ds.json");
    std::fs::write(&bad, "{\"transmitter\": 3}").unwrap();
    let out = wmps(&[
        "plan",
        "postures",
        "--max-tilt",
        "2",
        "--postures",
        "6",
        "--dataset",
        bad.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
}
