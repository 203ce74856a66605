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

/// `wmps simulate --transmitter lighthouse-v2 --tilt-sensor accelerometer`, then
/// `wmps calibrate` on it: the output names the sensor, and the estimate lies within
/// its σ of the truth (`e = δᵀ Σ⁻¹ δ` per seed; their sum over the seeds inside the
/// χ²₃ₙ band at 2·10⁻⁴).
#[test]
fn calibrates_a_simulated_lighthouse_and_accelerometer_dataset() {
    let dir = std::env::temp_dir().join(format!("wmps-cli-gencal-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let rows = |v: &serde_json::Value| -> nalgebra::Matrix3<f64> {
        nalgebra::Matrix3::from_fn(|i, j| v[i][j].as_f64().unwrap())
    };
    let n = 8u64;
    let mut sum = 0.0;
    let mut failed = 0;
    for seed in 0..n {
        let ds = dir.join(format!("ds{seed}.json"));
        let truth = dir.join(format!("truth{seed}.json"));
        let out = wmps()
            .args([
                "simulate",
                "--transmitter",
                "lighthouse-v2",
                "--tilt-sensor",
                "accelerometer",
            ])
            .args(["--postures", "12", "--seed", &(40 + seed).to_string()])
            .arg("--out")
            .arg(&ds)
            .arg("--truth")
            .arg(&truth)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let out = wmps().arg("calibrate").arg(&ds).output().unwrap();
        // 0, or 3 when a model test (of 12 resections and the calibration, each at
        // α = 0.1 %) fails: the JSON is printed either way.
        match out.status.code() {
            Some(0) => {}
            Some(3) => failed += 1,
            _ => panic!("{}", String::from_utf8_lossy(&out.stderr)),
        }
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(v["tilt_sensor"]["model"], "accelerometer");
        let t: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&truth).unwrap()).unwrap();
        let r = rows(&v["rotation"]);
        let r0 = rows(&t["rotation"]);
        let d = r * r0.transpose();
        // log of a small rotation: the skew part.
        let delta = nalgebra::Vector3::new(
            d[(2, 1)] - d[(1, 2)],
            d[(0, 2)] - d[(2, 0)],
            d[(1, 0)] - d[(0, 1)],
        ) * 0.5;
        let c = rows(&v["covariance"]);
        sum += (delta.transpose() * c.try_inverse().unwrap() * delta)[(0, 0)];
    }
    std::fs::remove_dir_all(&dir).ok();
    let k = 3.0 * n as f64;
    let (lo, hi) = (
        wmps::stats::chi2_upper_quantile(1.0 - 1e-4, k),
        wmps::stats::chi2_upper_quantile(1e-4, k),
    );
    assert!(
        (lo..=hi).contains(&sum),
        "Σ e = {sum:.1} outside [{lo:.1}, {hi:.1}]"
    );
    // 8 runs × 13 tests at α = 0.1 %: P(more than 2 failing runs) < 2·10⁻⁴.
    assert!(failed <= 2, "{failed} of {n} runs failed a model test");
}

/// The default dataset's output has no `"tilt_sensor"` (unchanged for the default
/// models).
#[test]
fn the_default_models_output_names_no_tilt_sensor() {
    let out = wmps()
        .args(["calibrate", &data("rig-8-postures.json")])
        .output()
        .unwrap();
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v.get("tilt_sensor").is_none());
}

/// A dataset of another model with one bad item is refused in one line naming that
/// item and its reason — not with the original reader's "not the original format".
#[test]
fn a_bad_item_of_another_model_is_named() {
    let dir = std::env::temp_dir().join(format!("wmps-cli-badmodel-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let ds = dir.join("ds.json");
    let out = wmps()
        .args(["simulate", "--transmitter", "lighthouse-v2"])
        .args([
            "--tilt-sensor",
            "accelerometer",
            "--postures",
            "6",
            "--seed",
            "5",
        ])
        .arg("--out")
        .arg(&ds)
        .arg("--truth")
        .arg(dir.join("truth.json"))
        .output()
        .unwrap();
    assert!(out.status.success());
    let good: serde_json::Value = serde_json::from_slice(&std::fs::read(&ds).unwrap()).unwrap();
    type Corruption = fn(&mut serde_json::Value);
    let cases: [(&str, Corruption); 3] = [
        ("posture 3: accelerometer reading", |v| {
            let a = &mut v["postures"][2]["accelerometer"];
            for k in 0..3 {
                a[k] = serde_json::json!(a[k].as_f64().unwrap() * 2.0);
            }
        }),
        ("a base station has 2 sweeps, 1 given", |v| {
            v["transmitter"]["sweeps"].as_array_mut().unwrap().pop();
        }),
        ("mechanical_adjustment", |v| {
            v["mechanical_adjustment"] = serde_json::json!([0.0, 0.0]);
        }),
    ];
    for (want, corrupt) in cases {
        let mut v = good.clone();
        corrupt(&mut v);
        let bad = dir.join("bad.json");
        std::fs::write(&bad, serde_json::to_vec(&v).unwrap()).unwrap();
        let out = wmps().arg("calibrate").arg(&bad).output().unwrap();
        let e = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{want}: {e}");
        assert!(out.stdout.is_empty(), "{want}");
        assert_eq!(e.trim_end().lines().count(), 1, "{e}");
        assert!(
            e.contains(want) && !e.contains("original format"),
            "{want}: {e}"
        );
    }
}

/// A dataset of three flat fans (another model for the original reader, by its plane
/// count) with one bad reading is refused naming that reading: the fallback to the
/// general reader is decided on the error's type (`IoError::OtherModel`), not on its
/// words, so the original reader's "3 planes given" does not hide the real fault.
#[test]
fn a_bad_item_of_a_three_fan_dataset_is_named() {
    let text = std::fs::read_to_string(data("rig-8-postures.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let first = v["transmitter"]["planes"][0].clone();
    v["transmitter"]["planes"]
        .as_array_mut()
        .unwrap()
        .push(first);
    for p in v["postures"].as_array_mut().unwrap() {
        for o in p["observations"].as_array_mut().unwrap() {
            o["angles"]
                .as_array_mut()
                .unwrap()
                .push(serde_json::Value::Null);
        }
    }
    let dir = std::env::temp_dir().join(format!("wmps-cli-threefan-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let good = dir.join("good.json");
    std::fs::write(&good, serde_json::to_vec(&v).unwrap()).unwrap();
    let typed = wmps::io::read_dataset_file(&good).unwrap_err();
    assert!(
        matches!(
            typed,
            wmps::io::IoError::OtherModel {
                planes: Some(3),
                tilt_sensor: None,
                ..
            }
        ),
        "{typed:?}"
    );
    // The good three-fan dataset calibrates (the general reader).
    let out = wmps().arg("calibrate").arg(&good).output().unwrap();
    assert!(
        matches!(out.status.code(), Some(0 | 3)),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // One reading out of range: refused, naming it.
    v["postures"][2]["inclinometer"][0] = serde_json::json!(0.5);
    let bad = dir.join("bad.json");
    std::fs::write(&bad, serde_json::to_vec(&v).unwrap()).unwrap();
    let out = wmps().arg("calibrate").arg(&bad).output().unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{e}");
    assert_eq!(e.trim_end().lines().count(), 1, "{e}");
    assert!(
        e.contains("posture 3") && e.contains("alpha") && !e.contains("planes given"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
