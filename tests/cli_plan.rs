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
