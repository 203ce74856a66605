//! The `simulate` and `montecarlo` commands, run as a user would.

use std::path::PathBuf;
use std::process::Command;

fn wmps() -> Command {
    Command::new(env!("CARGO_BIN_EXE_wmps"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wmps-cli-sim-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn simulate_same_seed_same_files() {
    let d = tmp("simulate");
    let run = |tag: &str, seed: &str| {
        let out = d.join(format!("{tag}.json"));
        let truth = d.join(format!("{tag}.truth.json"));
        let st = wmps()
            .args(["simulate", "--postures", "6", "--seed", seed, "--out"])
            .arg(&out)
            .arg("--truth")
            .arg(&truth)
            .output()
            .unwrap();
        assert!(
            st.status.success(),
            "{}",
            String::from_utf8_lossy(&st.stderr)
        );
        (std::fs::read(out).unwrap(), std::fs::read(truth).unwrap())
    };
    let a = run("a", "11");
    let b = run("b", "11");
    let c = run("c", "12");
    assert_eq!(a, b);
    assert_ne!(a.0, c.0);
    let v: serde_json::Value = serde_json::from_slice(&a.0).unwrap();
    assert_eq!(v["postures"].as_array().unwrap().len(), 6);
    assert_eq!(v["targets"].as_array().unwrap().len(), 10);
    assert_eq!(v["transmitter"]["planes"].as_array().unwrap().len(), 2);
    assert!(v["mechanical_adjustment"].is_array());
    assert_eq!(v["postures"][0]["observations"][0]["target"], "P01");
    let t: serde_json::Value = serde_json::from_slice(&a.1).unwrap();
    assert_eq!(t["rotation"].as_array().unwrap().len(), 3);
    assert_eq!(t["postures"].as_array().unwrap().len(), 6);

    let out = d.join("n.json");
    let st = wmps()
        .args([
            "simulate",
            "--postures",
            "4",
            "--seed",
            "1",
            "--no-mechanical",
            "--out",
        ])
        .arg(&out)
        .arg("--truth")
        .arg(d.join("n.truth.json"))
        .output()
        .unwrap();
    assert!(st.status.success());
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(out).unwrap()).unwrap();
    assert!(v.get("mechanical_adjustment").is_none());
}

#[test]
fn simulate_errors_are_one_line() {
    let d = tmp("simulate-err");
    let st = wmps()
        .args(["simulate", "--postures", "3", "--seed", "1", "--out"])
        .arg(d.join("no/such/dir/x.json"))
        .arg("--truth")
        .arg(d.join("t.json"))
        .output()
        .unwrap();
    assert!(!st.status.success());
    assert_ne!(st.status.code(), Some(101));
    let err = String::from_utf8_lossy(&st.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(err.contains("x.json"), "{err}");
}

#[test]
fn montecarlo_writes_the_table_and_plots() {
    let d = tmp("montecarlo");
    let st = wmps()
        .args([
            "montecarlo",
            "--trials",
            "6",
            "--postures",
            "4..5",
            "--backend",
            "all",
            "--quiet",
            "--out",
        ])
        .arg(&d)
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let csv = std::fs::read_to_string(d.join("montecarlo.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next().unwrap(),
        "postures,mechanical,backend,trials,std_roll,std_pitch,std_yaw,crlb_roll,crlb_pitch,crlb_yaw"
    );
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), 2 * 2 * 4);
    assert!(rows[0].starts_with("4,false,linear,"), "{}", rows[0]);
    assert!(rows.iter().any(|r| r.starts_with("5,true,optimal,")));
    for r in &rows {
        assert_eq!(r.split(',').count(), 10, "{r}");
    }
    for f in ["montecarlo.png", "montecarlo.svg"] {
        assert!(std::fs::metadata(d.join(f)).unwrap().len() > 1000, "{f}");
    }
}

#[test]
fn montecarlo_bad_arguments_are_one_line_errors() {
    let d = tmp("montecarlo-err");
    for (args, word) in [
        (vec!["--postures", "9..4"], "--postures"),
        (vec!["--postures", "x..4"], "--postures"),
        (vec!["--postures", "2..4"], "--postures"),
        (vec!["--backend", "magic"], "--backend"),
        (vec!["--trials", "1"], "--trials"),
    ] {
        let mut c = wmps();
        c.args(["montecarlo", "--quiet", "--out"]).arg(&d);
        if !args.contains(&"--trials") {
            c.args(["--trials", "3"]);
        }
        let st = c.args(&args).output().unwrap();
        assert!(!st.status.success(), "{args:?}");
        assert_ne!(st.status.code(), Some(101), "{args:?}");
        let err = String::from_utf8_lossy(&st.stderr);
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
        assert!(err.contains(word), "{args:?}: {err}");
    }
}

#[test]
fn montecarlo_same_seed_same_table() {
    let run = |tag: &str| {
        let d = tmp(tag);
        let st = wmps()
            .args([
                "montecarlo",
                "--trials",
                "5",
                "--postures",
                "6",
                "--seed",
                "9",
                "--quiet",
                "--out",
            ])
            .arg(&d)
            .output()
            .unwrap();
        assert!(
            st.status.success(),
            "{}",
            String::from_utf8_lossy(&st.stderr)
        );
        std::fs::read_to_string(d.join("montecarlo.csv")).unwrap()
    };
    let a = run("mc-a");
    assert_eq!(a, run("mc-b"));
    assert_eq!(a.lines().count(), 3);
}

#[test]
fn simulated_dataset_calibrates_near_its_truth() {
    let d = tmp("sim-cal");
    let out = d.join("ds.json");
    let truth = d.join("truth.json");
    let st = wmps()
        .args(["simulate", "--postures", "12", "--seed", "4", "--out"])
        .arg(&out)
        .arg("--truth")
        .arg(&truth)
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    // Read back as a user's file and calibrated with the default backend.
    let ds = wmps::io::read_dataset_file(&out).unwrap();
    let problem = wmps::calibration::CalibrationProblem::from_dataset(&ds).unwrap();
    let rep = wmps::calibration::calibrate(
        &problem,
        wmps::calibration::Backend::Optimal.instance().as_ref(),
    )
    .unwrap();
    let t = wmps::io::read_truth_file(&truth).unwrap();
    let e = t.r_ti.euler_zyx();
    let arcsec = std::f64::consts::PI / 648_000.0;
    let dr = (rep.euler.roll - e.roll).abs() / arcsec;
    let dp = (rep.euler.pitch - e.pitch).abs() / arcsec;
    let dy = (rep.euler.yaw - e.yaw).abs() / arcsec;
    // About 0.7″ and 30″ 1σ (the Monte Carlo at N = 12): 6σ bounds.
    assert!(dr < 5.0 && dp < 5.0 && dy < 200.0, "{dr}″ {dp}″ {dy}″");
}

fn names(d: &std::path::Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn simulate_writes_both_files_or_neither() {
    let d = tmp("simulate-atomic");
    // The truth cannot be written (its folder is missing): no dataset is left either.
    let st = wmps()
        .args(["simulate", "--postures", "4", "--seed", "3", "--out"])
        .arg(d.join("data.json"))
        .arg("--truth")
        .arg(d.join("missing/truth.json"))
        .output()
        .unwrap();
    assert!(!st.status.success());
    assert_ne!(st.status.code(), Some(101));
    let err = String::from_utf8_lossy(&st.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(err.contains("truth.json"), "{err}");
    assert!(names(&d).is_empty(), "left behind: {:?}", names(&d));
    // An old dataset is not touched by a failed run.
    std::fs::write(d.join("data.json"), "old").unwrap();
    let st = wmps()
        .args(["simulate", "--postures", "4", "--seed", "3", "--out"])
        .arg(d.join("data.json"))
        .arg("--truth")
        .arg(d.join("missing/truth.json"))
        .output()
        .unwrap();
    assert!(!st.status.success());
    assert_eq!(std::fs::read_to_string(d.join("data.json")).unwrap(), "old");
    assert_eq!(names(&d), ["data.json"]);

    // --out and --truth naming one file, in two spellings: refused, naming both.
    std::fs::create_dir_all(d.join("sub")).unwrap();
    for (out, truth) in [
        (d.join("x.json"), d.join("x.json")),
        (d.join("x.json"), d.join("sub/../x.json")),
        (d.join("data.json"), d.join("./data.json")),
    ] {
        let st = wmps()
            .args(["simulate", "--postures", "4", "--seed", "3", "--out"])
            .arg(&out)
            .arg("--truth")
            .arg(&truth)
            .output()
            .unwrap();
        assert!(!st.status.success());
        assert_ne!(st.status.code(), Some(101));
        let err = String::from_utf8_lossy(&st.stderr);
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
        assert!(
            err.contains("--out") && err.contains("--truth") && err.contains("name the same file"),
            "{err}"
        );
    }
    assert_eq!(names(&d), ["data.json", "sub"]);
    assert_eq!(std::fs::read_to_string(d.join("data.json")).unwrap(), "old");

    // A good run replaces both, and leaves no temporary file.
    let st = wmps()
        .args(["simulate", "--postures", "4", "--seed", "3", "--out"])
        .arg(d.join("data.json"))
        .arg("--truth")
        .arg(d.join("truth.json"))
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    assert_eq!(names(&d), ["data.json", "sub", "truth.json"]);
    wmps::io::read_dataset_file(&d.join("data.json")).unwrap();
    wmps::io::read_truth_file(&d.join("truth.json")).unwrap();
}

#[test]
fn plot_errors_are_one_plain_line() {
    let d = tmp("montecarlo-plot-err");
    // The plot's target is a folder: the rename over it fails.
    std::fs::create_dir_all(d.join("montecarlo.png")).unwrap();
    let st = wmps()
        .args([
            "montecarlo",
            "--trials",
            "2",
            "--postures",
            "4",
            "--quiet",
            "--out",
        ])
        .arg(&d)
        .output()
        .unwrap();
    assert!(!st.status.success());
    assert_ne!(st.status.code(), Some(101));
    let err = String::from_utf8_lossy(&st.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(err.contains("montecarlo.png"), "{err}");
    for debug in ["Os {", "Some(", "Error(", "kind:"] {
        assert!(!err.contains(debug), "{err}");
    }
    // The table was written; no temporary file is left.
    assert_eq!(names(&d), ["montecarlo.csv", "montecarlo.png"]);
    // --out is a file.
    let file = d.join("montecarlo.csv");
    let st = wmps()
        .args([
            "montecarlo",
            "--trials",
            "2",
            "--postures",
            "4",
            "--quiet",
            "--out",
        ])
        .arg(&file)
        .output()
        .unwrap();
    assert!(!st.status.success());
    let err = String::from_utf8_lossy(&st.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    for debug in ["Os {", "Some(", "Error("] {
        assert!(!err.contains(debug), "{err}");
    }
}

fn simulate_to(d: &std::path::Path, tag: &str, extra: &[&str]) -> (Vec<u8>, Vec<u8>, String) {
    let out = d.join(format!("{tag}.json"));
    let truth = d.join(format!("{tag}.truth.json"));
    let st = wmps()
        .args(["simulate", "--postures", "6", "--seed", "7"])
        .args(extra)
        .arg("--out")
        .arg(&out)
        .arg("--truth")
        .arg(&truth)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&st.stderr).to_string();
    if !st.status.success() {
        return (Vec::new(), Vec::new(), err);
    }
    (
        std::fs::read(out).unwrap(),
        std::fs::read(truth).unwrap(),
        err,
    )
}

#[test]
fn default_simulation_writes_todays_files_byte_for_byte() {
    let d = tmp("golden");
    let data = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let want = std::fs::read(data.join("simulate-6-postures-seed-7.json")).unwrap();
    let want_truth = std::fs::read(data.join("simulate-6-postures-seed-7.truth.json")).unwrap();
    for flags in [
        &[][..],
        &[
            "--transmitter",
            "fan-plane",
            "--tilt-sensor",
            "inclinometer",
        ][..],
    ] {
        let (ds, truth, err) = simulate_to(&d, "g", flags);
        assert!(err.is_empty(), "{err}");
        assert!(
            ds == want,
            "{flags:?}: the dataset differs from the committed one"
        );
        assert!(truth == want_truth, "{flags:?}: the truth differs");
    }
}

#[test]
fn simulate_writes_every_model_and_calibrate_takes_each() {
    let d = tmp("models");
    for (t, s) in [
        ("fan-plane", "accelerometer"),
        ("lighthouse-v2", "inclinometer"),
        ("lighthouse-v2", "accelerometer"),
    ] {
        let tag = format!("{t}-{s}");
        let flags = ["--transmitter", t, "--tilt-sensor", s];
        let (a, at, err) = simulate_to(&d, &tag, &flags);
        assert!(err.is_empty(), "{tag}: {err}");
        let (b, bt, _) = simulate_to(&d, &format!("{tag}-again"), &flags);
        assert!(a == b && at == bt, "{tag}: same seed, other files");
        let text = String::from_utf8(a).unwrap();
        let any = wmps::io::read_any_dataset(&text).unwrap();
        assert_eq!(any.transmitter.name(), t);
        assert_eq!(wmps::sensors::TiltSensorModel::name(&any.tilt_sensor), s);
        assert_eq!(any.postures.len(), 6);
        assert!(
            any.postures.iter().all(|p| p.observations.len() == 10),
            "{tag}"
        );
        let truth = wmps::io::read_truth(&String::from_utf8(at).unwrap()).unwrap();
        assert_eq!(truth.postures.len(), 6);
        // wmps calibrate takes every model: it prints the calibration (status 0, or 3
        // when a model test still fails), naming a tilt sensor other than the
        // inclinometer.
        let out = wmps()
            .arg("calibrate")
            .arg(d.join(format!("{tag}.json")))
            .output()
            .unwrap();
        let code = out.status.code();
        assert!(
            code == Some(0) || code == Some(3),
            "{tag}: {code:?} {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert!(json["rotation"].is_array(), "{tag}");
        if s == "inclinometer" {
            assert!(json.get("tilt_sensor").is_none(), "{tag}");
        } else {
            assert_eq!(json["tilt_sensor"]["model"], s, "{tag}");
        }
    }
    for (flags, frag) in [
        (
            &["--transmitter", "laser"][..],
            "--transmitter laser: unknown (known: fan-plane, lighthouse-v2)",
        ),
        (
            &["--tilt-sensor", "gyro"][..],
            "--tilt-sensor gyro: unknown (known: inclinometer, accelerometer)",
        ),
    ] {
        let (ds, _, err) = simulate_to(&d, "bad", flags);
        assert!(ds.is_empty());
        assert!(
            err.contains(frag) && err.trim_end().lines().count() == 1,
            "{err}"
        );
        assert!(!d.join("bad.json").exists());
    }
}

// ── wmps simulate --network ───────────────────────────────────────────────────

/// `wmps simulate --network …` into `d`, then `wmps orient` of the written network:
/// (network JSON, truth JSON, orient's JSON).
fn network_then_orient(
    d: &std::path::Path,
    tag: &str,
    args: &[&str],
) -> (serde_json::Value, serde_json::Value, serde_json::Value) {
    let (net, truth) = (
        d.join(format!("{tag}.json")),
        d.join(format!("{tag}.truth.json")),
    );
    let st = wmps()
        .arg("simulate")
        .args(args)
        .arg("--out")
        .arg(&net)
        .arg("--truth")
        .arg(&truth)
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let o = wmps().arg("orient").arg(&net).output().unwrap();
    assert!(
        o.status.success(),
        "{tag}: orient: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let read = |p: &std::path::Path| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap()
    };
    (
        read(&net),
        read(&truth),
        serde_json::from_slice(&o.stdout).unwrap(),
    )
}

fn vec3(v: &serde_json::Value) -> nalgebra::Vector3<f64> {
    let a: [f64; 3] = serde_json::from_value(v.clone()).unwrap();
    nalgebra::Vector3::from(a)
}

fn mat3(v: &serde_json::Value) -> nalgebra::Matrix3<f64> {
    let r: [[f64; 3]; 3] = serde_json::from_value(v.clone()).unwrap();
    nalgebra::Matrix3::from_fn(|i, k| r[i][k])
}

/// χ² of orient's poses (transmitters 2.., each against its own 6×6 covariance)
/// against the truth, and its degrees of freedom. The error is `(δ, ε)`:
/// `R = exp([δ]×) R_true`, `t = t_true + ε`, the covariance's parametrisation.
fn chi2_against_truth(truth: &serde_json::Value, out: &serde_json::Value) -> (f64, usize) {
    let (mut chi2, mut dof) = (0.0, 0);
    let est = out["transmitters"].as_array().unwrap();
    let tru = truth["transmitters"].as_array().unwrap();
    assert_eq!(est.len(), tru.len());
    for (e, t) in est.iter().zip(tru).skip(1) {
        assert_eq!(e["id"], t["id"]);
        let r = mat3(&e["rotation"]) * mat3(&t["rotation"]).transpose();
        let d = nalgebra::Rotation3::from_matrix_unchecked(r).scaled_axis();
        let eps = vec3(&e["translation"]) - vec3(&t["translation"]);
        let c: Vec<[f64; 6]> = serde_json::from_value(e["covariance"].clone()).unwrap();
        let c = nalgebra::Matrix6::from_fn(|i, k| c[i][k]);
        let x = nalgebra::Vector6::new(d.x, d.y, d.z, eps.x, eps.y, eps.z);
        chi2 += x.dot(&c.cholesky().expect("positive definite").solve(&x));
        dof += 6;
    }
    (chi2, dof)
}

#[test]
fn simulated_networks_orient_within_their_sigma_of_the_truth() {
    let d = tmp("network");
    for (tag, args) in [
        (
            "bar",
            vec!["--network", "wmps-bar", "--places", "80", "--seed", "3"],
        ),
        (
            "bar-tilt",
            vec![
                "--network",
                "wmps-bar",
                "--places",
                "80",
                "--tilt",
                "--seed",
                "4",
            ],
        ),
        ("deck", vec!["--network", "lighthouse-deck", "--seed", "5"]),
        (
            "deck-noisy",
            vec![
                "--network",
                "lighthouse-deck",
                "--scan-angle-sigma",
                "1e-4",
                "--places",
                "20",
                "--seed",
                "6",
            ],
        ),
    ] {
        let (net, truth, out) = network_then_orient(&d, tag, &args);
        assert_eq!(out["fit"]["passed"], true, "{tag}");
        let (chi2, dof) = chi2_against_truth(&truth, &out);
        // Each transmitter's χ²_6 summed (correlated between transmitters): its mean is
        // dof; 3× the mean is beyond the 0.1 % point of χ²_dof for dof ≥ 18 even with
        // full correlation between two transmitters.
        assert!(chi2 < 3.0 * dof as f64, "{tag}: χ² {chi2:.1} over {dof}");
        assert!(
            chi2 > 0.1 * dof as f64,
            "{tag}: χ² {chi2:.2} over {dof}: σ too large"
        );
        if tag.starts_with("deck") {
            assert_eq!(
                net["transmitters"][0]["transmitter"]["model"],
                "lighthouse-v2"
            );
            assert!(net.get("probes").is_none());
            assert_eq!(
                net["scale_bars"].as_array().unwrap().len(),
                6 * net["points"].as_array().unwrap().len() / 4
            );
        }
        if tag == "bar-tilt" {
            assert!(net["transmitters"][1]["tilt"].is_array());
            assert!(net["noise"]["inclinometer"].is_number());
        }
        if tag == "deck-noisy" {
            assert_eq!(net["noise"]["scan_angle"], 1e-4);
        }
    }
}

#[test]
fn simulate_network_refusals_are_one_line() {
    let d = tmp("network-refused");
    for (args, status, msg) in [
        (
            vec!["--network", "wmps-bar", "--postures", "4"],
            2,
            "cannot be used with",
        ),
        (
            vec!["--postures", "4", "--places", "9"],
            1,
            "--places: only with --network",
        ),
        (vec!["--network", "floor"], 1, "--network floor: unknown"),
        (
            vec!["--network", "wmps-bar", "--transmitters", "1"],
            1,
            "--transmitters 1:",
        ),
        (
            vec!["--network", "wmps-bar", "--places", "0"],
            1,
            "--places 0:",
        ),
        (
            vec!["--network", "wmps-bar", "--deck", "probes"],
            1,
            "--deck: only with --network lighthouse-deck",
        ),
        (
            vec!["--network", "lighthouse-deck", "--scan-angle-sigma", "-1"],
            1,
            "--scan-angle-sigma -1",
        ),
    ] {
        let st = wmps()
            .arg("simulate")
            .args(&args)
            .args(["--seed", "1", "--out"])
            .arg(d.join("n.json"))
            .arg("--truth")
            .arg(d.join("t.json"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&st.stderr);
        assert_eq!(st.status.code(), Some(status), "{args:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
        assert!(err.contains(msg), "{args:?}: {err}");
        assert!(!d.join("n.json").exists() && !d.join("t.json").exists());
    }
}

#[test]
fn the_deck_as_probes_is_the_contract_form() {
    let d = tmp("network-probes");
    let (net, truth) = (d.join("p.json"), d.join("t.json"));
    let st = wmps()
        .args([
            "simulate",
            "--network",
            "lighthouse-deck",
            "--deck",
            "probes",
            "--places",
            "10",
            "--seed",
            "2",
            "--out",
        ])
        .arg(&net)
        .arg("--truth")
        .arg(&truth)
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&net).unwrap()).unwrap();
    assert_eq!(v["probes"].as_array().unwrap().len(), 10);
    assert!(v.get("scale_bars").is_none());
    // Until rigid probes land in the reader, `wmps orient` refuses them by name (and
    // once they do, it orients the network).
    let o = wmps().arg("orient").arg(&net).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.success() || err.contains("probes: rigid probes are not supported yet"),
        "{err}"
    );
}
