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

// ---- wmps plan network ----

use serde_json::{json, Value};
use std::path::PathBuf;
use wmps::frames::{Pose, Rotation, H, T};
use wmps::nalgebra::{Matrix3, Matrix6, Vector3};
use wmps::planning::network::{point_uncertainty, MapOptions, Station, MAP_HEADER};
use wmps::sensors::{FanTransmitter, Inclinometer, TiltSensorModel, ARCSEC};

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("wmps-cli-plan-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn rows(m: &Matrix3<f64>) -> Value {
    json!([
        [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
        [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
        [m[(2, 0)], m[(2, 1)], m[(2, 2)]]
    ])
}

/// Four transmitters at the corners of a 8 m × 6 m hall (1″ and 10 µm pose σ), as a
/// `wmps track` state.
fn network() -> (Value, Vec<Pose<H, T>>, Matrix6<f64>) {
    let tx = FanTransmitter::typical();
    let planes: Vec<Value> = tx
        .fan_planes()
        .iter()
        .map(|p| {
            json!({ "normal": [p.normal().x, p.normal().y, p.normal().z],
                    "offset": p.offset(), "fan": [p.fan().x, p.fan().y, p.fan().z] })
        })
        .collect();
    let mut c = Matrix6::zeros();
    for i in 0..6 {
        c[(i, i)] = if i < 3 { ARCSEC * ARCSEC } else { 1e-10 };
    }
    let cov: Vec<Value> = (0..6)
        .map(|i| json!((0..6).map(|k| c[(i, k)]).collect::<Vec<_>>()))
        .collect();
    let mut poses = Vec::new();
    let mut txs = Vec::new();
    for (j, &(x, y, z, yaw)) in [
        (0.0, 0.0, 0.5, 0.6),
        (8.0, 0.0, 1.2, 2.4),
        (8.0, 6.0, 0.8, -2.4),
        (0.0, 6.0, 1.0, -0.7),
    ]
    .iter()
    .enumerate()
    {
        let r: Rotation<H, T> = Rotation::from_euler_zyx(0.002, -0.003, yaw);
        let pose = Pose::new(r, -(r.matrix() * Vector3::new(x, y, z)));
        let reading =
            TiltSensorModel::reading_from_up(&Inclinometer::default(), &r.z_image()).unwrap();
        txs.push(json!({
            "id": format!("T{}", j + 1),
            "rotation": rows(pose.rotation.matrix()),
            "translation": [pose.translation.x, pose.translation.y, pose.translation.z],
            "covariance": cov,
            "transmitter": { "planes": planes },
            "tilt_sensor": { "model": "inclinometer" },
            "tilt": [reading.alpha, reading.beta],
            "R_TS": rows(&Matrix3::identity()),
        }));
        poses.push(pose);
    }
    let state = json!({
        "transmitters": txs,
        "references": [],
        "motion": { "tilt": 1e-12, "heading": 1e-12, "position": 1e-12 },
    });
    (state, poses, c)
}

#[test]
fn a_network_map_is_written_with_its_csv_and_plots() {
    let (state, poses, c) = network();
    let path = tmp("network.json");
    std::fs::write(&path, state.to_string()).unwrap();
    let dir = tmp("map");
    let _ = std::fs::remove_dir_all(&dir);
    let out = wmps(&[
        "plan",
        "network",
        path.to_str().unwrap(),
        "--grid",
        "0.5",
        "--height",
        "1.0",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).expect("JSON on stdout");
    assert_eq!(v["points"], 25 * 21);
    assert_eq!(v["points_with_sigma"], 25 * 21);
    let csv = std::fs::read_to_string(dir.join("sigma.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some(MAP_HEADER));
    assert_eq!(lines.clone().count(), 25 * 21);
    // The row of (4, 3, 1) is the library's prediction, pose covariance included.
    let tx = FanTransmitter::typical();
    let stations: Vec<Station> = poses
        .iter()
        .map(|p| Station {
            pose_covariance: Some(c),
            ..Station::new(&tx, *p)
        })
        .collect();
    let u = point_uncertainty(
        &stations,
        &Vector3::new(4.0, 3.0, 1.0),
        &MapOptions::default(),
    )
    .unwrap();
    let row: Vec<f64> = lines
        .nth(10 * 25 + 12)
        .unwrap()
        .split(',')
        .map(|x| x.parse().unwrap())
        .collect();
    assert_eq!(&row[..3], &[4.0, 3.0, 1.0]);
    let s3 = u.sigma_3d().unwrap();
    assert!((row[6] / s3 - 1.0).abs() < 1e-9, "{} vs {s3}", row[6]);
    assert!(u.covariance.unwrap().trace() > 1.05 * u.covariance_scan.unwrap().trace());
    assert_eq!(row[8], 4.0);
    let png = std::fs::read(dir.join("sigma.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let svg = std::fs::read_to_string(dir.join("sigma.svg")).unwrap();
    assert!(svg.contains("<svg") && svg.contains("T3") && svg.contains("µm"));
    let names: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
    assert_eq!(names.len(), 3, "no temporary file is left");
    println!(
        "the map (network {}): {} (σ_3d {} to {} m)",
        path.display(),
        dir.display(),
        v["sigma_3d"]["min"],
        v["sigma_3d"]["max"]
    );
}

#[test]
fn bad_network_runs_are_refused_in_one_line_and_write_nothing() {
    let (state, _, _) = network();
    let good = tmp("network-good.json");
    std::fs::write(&good, state.to_string()).unwrap();
    let mut nan = state.clone();
    nan["transmitters"][1]["translation"][0] = json!("x");
    let bad = tmp("network-bad.json");
    std::fs::write(&bad, nan.to_string()).unwrap();
    let file_out = tmp("a-file");
    std::fs::write(&file_out, "x").unwrap();
    let dir = tmp("nomap");
    let _ = std::fs::remove_dir_all(&dir);
    let g = good.to_str().unwrap();
    let d = dir.to_str().unwrap();
    for (args, needle) in [
        (
            vec![g, "--grid", "0", "--height", "1", "--out", d],
            "--grid",
        ),
        (
            vec![g, "--grid", "NaN", "--height", "1", "--out", d],
            "--grid",
        ),
        (
            vec![g, "--grid", "1e-6", "--height", "1", "--out", d],
            "grid",
        ),
        (
            vec![g, "--grid", "0.5", "--height", "inf", "--out", d],
            "--height",
        ),
        (
            vec![
                g,
                "--grid",
                "0.5",
                "--height",
                "1",
                "--out",
                d,
                "--max-range=-1",
            ],
            "max range",
        ),
        (
            vec![
                bad.to_str().unwrap(),
                "--grid",
                "0.5",
                "--height",
                "1",
                "--out",
                d,
            ],
            "transmitter \"T2\"",
        ),
        (
            vec![
                "/nonexistent/n.json",
                "--grid",
                "0.5",
                "--height",
                "1",
                "--out",
                d,
            ],
            "n.json",
        ),
        (
            vec![
                g,
                "--grid",
                "0.5",
                "--height",
                "1",
                "--out",
                file_out.to_str().unwrap(),
            ],
            "--out",
        ),
    ] {
        let mut all = vec!["plan", "network"];
        all.extend(&args);
        let out = wmps(&all);
        assert!(!out.status.success(), "{args:?} accepted");
        assert_ne!(out.status.code(), Some(101), "{args:?} panicked");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(out.stdout.is_empty(), "{args:?} wrote to stdout");
        assert!(!dir.join("sigma.csv").exists(), "{args:?} wrote the CSV");
    }
}

// ---- wmps plan postures --dataset ----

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
