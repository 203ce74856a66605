//! `wmps calibrate` end to end: the JSON of INTERFACE.md, and one-line errors.

use std::process::Command;

fn wmps() -> Command {
    Command::new(env!("CARGO_BIN_EXE_wmps"))
}

fn data(name: &str) -> String {
    format!("{}/tests/data/{name}", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn prints_the_interface_json_for_every_backend() {
    for b in ["linear", "penalty-lm", "constrained", "optimal"] {
        let out = wmps()
            .args(["calibrate", &data("rig-8-postures.json"), "--backend", b])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{b}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(v["backend"], b);
        assert_eq!(v["rotation"].as_array().unwrap().len(), 3);
        for k in ["roll", "pitch", "yaw"] {
            assert!(v[k].is_f64(), "{k}");
            assert!(v["sigma"][k].is_f64(), "sigma.{k}");
        }
        let postures = v["postures"].as_array().unwrap();
        assert_eq!(postures.len(), 8);
        for p in postures {
            assert!(p["rms_residual"].as_f64().unwrap() < 2e-5);
            assert_eq!(p["translation"].as_array().unwrap().len(), 3);
        }
    }
    // the default backend is optimal
    let out = wmps()
        .args(["calibrate", &data("rig-8-postures.json")])
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["backend"], "optimal");
}

#[test]
fn bad_input_ends_with_one_line_and_a_nonzero_status() {
    let dir = std::env::temp_dir().join(format!("wmps-cli-cal-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.json");
    std::fs::write(&bad, "{ \"transmitter\": 3 }").unwrap();
    let cases: Vec<Vec<String>> = vec![
        vec![
            "calibrate".into(),
            data("rig-8-postures.json"),
            "--backend".into(),
            "simplex".into(),
        ],
        vec![
            "calibrate".into(),
            dir.join("missing.json").display().to_string(),
        ],
        vec!["calibrate".into(), bad.display().to_string()],
    ];
    for args in cases {
        let out = wmps().args(&args).output().unwrap();
        assert!(!out.status.success(), "{args:?}");
        assert_ne!(out.status.code(), Some(101), "panicked: {args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
    }
}
