//! `wmps orient NETWORK` end to end (issue 13): a network file generated here from a
//! seeded simulation (four fan-plane transmitters around a 12 m × 8 m floor, a 1 m
//! scale bar at 40 places, four control points), oriented with the bar and the first
//! transmitter as datum, with control points and with tilt sensors — each pose against
//! its truth within its own σ; a corrupted scan angle named in "rejected"; hostile
//! inputs refused in one line naming the item.

use nalgebra::{Matrix3, Matrix6, Rotation3, Vector3, Vector6};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde_json::{json, Value};
use std::path::PathBuf;
use std::process::{Command, Output};
use wmps::frames::{Pose, Rotation, H, I, T};
use wmps::sensors::{FanTransmitter, Inclinometer, SweepModel, TiltSensorModel};

const DEG: f64 = std::f64::consts::PI / 180.0;
const BAR: f64 = 1.0;
const BAR_SIGMA: f64 = 10e-6;
const CONTROL_SIGMA: f64 = 20e-6;
/// χ²₆ at 1 − 1e-4: a pose error beyond it is not explained by its σ.
const CHI2_6: f64 = 27.86;

fn wmps() -> Command {
    Command::new(env!("CARGO_BIN_EXE_wmps"))
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("wmps-cli-orient-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn pose_at(centre: Vector3<f64>, roll: f64, pitch: f64, yaw: f64) -> Pose<H, T> {
    let r_th: Rotation<T, H> = Rotation::from_euler_zyx(roll, pitch, yaw);
    let r = r_th.inverse();
    Pose::new(r, -(r.matrix() * centre))
}

struct Truth {
    poses: Vec<Pose<H, T>>,
    points: Vec<(String, Vector3<f64>)>,
    bars: Vec<(usize, usize)>,
    control: Vec<usize>,
    r_ts: Vec<Rotation<T, I>>,
}

/// T1 at the identity (its frame is the truth's, levelled), the others at the corners.
fn truth(places: usize, seed: u64) -> Truth {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let poses = vec![
        Pose::identity(),
        pose_at(Vector3::new(12.0, 0.0, -0.2), 0.4 * DEG, -0.3 * DEG, 2.1),
        pose_at(Vector3::new(12.0, 8.0, 0.2), -0.2 * DEG, 0.5 * DEG, -2.4),
        pose_at(Vector3::new(0.0, 8.0, -0.1), 0.3 * DEG, 0.2 * DEG, -0.9),
    ];
    let mut points = Vec::new();
    let mut bars = Vec::new();
    for i in 0..places {
        let c = Vector3::new(
            rng.random_range(1.5..10.5),
            rng.random_range(1.5..6.5),
            rng.random_range(-1.6..-0.2),
        );
        let d = loop {
            let v = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            let n: f64 = v.norm();
            if n > 0.2 && n < 1.0 {
                break v / n;
            }
        };
        bars.push((points.len(), points.len() + 1));
        points.push((format!("B{i:03}a"), c - d * (BAR / 2.0)));
        points.push((format!("B{i:03}b"), c + d * (BAR / 2.0)));
    }
    let mut control = Vec::new();
    for (k, c) in [
        Vector3::new(1.0, 1.0, -2.0),
        Vector3::new(11.0, 1.2, -1.9),
        Vector3::new(10.8, 7.0, -0.1),
        Vector3::new(1.2, 6.8, -1.0),
    ]
    .into_iter()
    .enumerate()
    {
        control.push(points.len());
        points.push((format!("C{}", k + 1), c));
    }
    let r_ts = (0..4)
        .map(|j| Rotation::from_euler_zyx(0.3 * DEG, -0.2 * DEG * j as f64, 0.7 + j as f64))
        .collect();
    Truth {
        poses,
        points,
        bars,
        control,
        r_ts,
    }
}

fn rows(m: &Matrix3<f64>) -> Value {
    json!([
        [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
        [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
        [m[(2, 0)], m[(2, 1)], m[(2, 2)]]
    ])
}

/// The network file of the truth with seeded noise; `corrupt` adds an error to one
/// scan angle (point index, transmitter index, fan 0-based, radians).
fn network(
    tr: &Truth,
    seed: u64,
    datum: Value,
    tilt: bool,
    control: bool,
    corrupt: Option<(usize, usize, usize, f64)>,
) -> Value {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let tx = FanTransmitter::typical();
    let sigma = tx.scan_angle_sigma();
    let noise = Normal::new(0.0, sigma).unwrap();
    let inc = Inclinometer::default();
    let inc_noise = Normal::new(0.0, inc.sigma).unwrap();
    let planes: Vec<Value> = tx
        .fan_planes()
        .iter()
        .map(|p| {
            json!({ "normal": [p.normal().x, p.normal().y, p.normal().z],
                    "offset": p.offset(), "fan": [p.fan().x, p.fan().y, p.fan().z] })
        })
        .collect();
    let mut transmitters = Vec::new();
    for (j, pose) in tr.poses.iter().enumerate() {
        let mut t = json!({ "id": format!("T{}", j + 1), "transmitter": { "planes": planes } });
        if tilt {
            let clean = inc.predict(&(tr.r_ts[j] * pose.rotation)).unwrap();
            t["tilt_sensor"] = json!({ "model": "inclinometer" });
            t["tilt"] = json!([
                clean.alpha + inc_noise.sample(&mut rng),
                clean.beta + inc_noise.sample(&mut rng)
            ]);
            t["R_TS"] = rows(tr.r_ts[j].matrix());
        }
        transmitters.push(t);
    }
    let mut points = Vec::new();
    for (k, (id, x)) in tr.points.iter().enumerate() {
        let mut observations = Vec::new();
        for (j, pose) in tr.poses.iter().enumerate() {
            let pt = pose.transform(x);
            let angles: Vec<Option<f64>> = (0..2)
                .map(|m| {
                    tx.scan_angle(m, &pt).ok().map(|th| {
                        let mut a = th + noise.sample(&mut rng);
                        if corrupt.is_some_and(|(ck, cj, cm, _)| (ck, cj, cm) == (k, j, m)) {
                            a += corrupt.unwrap().3;
                        }
                        a.rem_euclid(std::f64::consts::TAU)
                    })
                })
                .collect();
            observations.push(json!({ "transmitter": format!("T{}", j + 1), "angles": angles }));
        }
        points.push(json!({ "id": id, "observations": observations }));
    }
    let ln = Normal::new(0.0, BAR_SIGMA).unwrap();
    let bars: Vec<Value> = tr
        .bars
        .iter()
        .map(|&(a, b)| {
            json!({ "ends": [tr.points[a].0, tr.points[b].0],
                    "length": BAR + ln.sample(&mut rng), "sigma": BAR_SIGMA })
        })
        .collect();
    let mut v = json!({
        "transmitters": transmitters,
        "points": points,
        "scale_bars": bars,
        "datum": datum,
        "noise": { "scan_angle": sigma, "inclinometer": inc.sigma },
    });
    if control {
        let cn = Normal::new(0.0, CONTROL_SIGMA).unwrap();
        let c: Vec<Value> = tr
            .control
            .iter()
            .map(|&k| {
                let x = tr.points[k].1;
                json!({ "point": tr.points[k].0,
                        "position": [x.x + cn.sample(&mut rng), x.y + cn.sample(&mut rng),
                                     x.z + cn.sample(&mut rng)],
                        "sigma": [CONTROL_SIGMA, CONTROL_SIGMA, CONTROL_SIGMA] })
            })
            .collect();
        v["control"] = json!(c);
    }
    v
}

fn run(file: &Value, name: &str, extra: &[&str]) -> Output {
    let path = tmp(name);
    std::fs::write(&path, serde_json::to_string_pretty(file).unwrap()).unwrap();
    let mut c = wmps();
    c.arg("orient").arg(&path).args(extra);
    c.output().unwrap()
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

fn matrix3(v: &Value) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| f(&v[i][j]))
}

/// Every transmitter not held by the datum within its own σ of the truth:
/// `e = (δ, ε)`, `R̂ = exp([δ]×) R`, `t̂ = t + ε`, `eᵀ Σ⁻¹ e < χ²₆(1 − 1e-4)`; the σ
/// printed are the square roots of the covariance's diagonal. Returns the largest e.
fn check_poses(out: &Value, tr: &Truth, held: &[usize], label: &str) -> f64 {
    let txs = out["transmitters"].as_array().unwrap();
    assert_eq!(txs.len(), tr.poses.len(), "{label}");
    let mut worst: f64 = 0.0;
    for (j, t) in txs.iter().enumerate() {
        assert_eq!(t["id"], format!("T{}", j + 1), "{label}");
        let r = matrix3(&t["rotation"]);
        let tt = Vector3::from_fn(|i, _| f(&t["translation"][i]));
        let c = Matrix6::from_fn(|a, b| f(&t["covariance"][a][b]));
        for i in 0..3 {
            assert_eq!(f(&t["sigma"]["rotation"][i]), c[(i, i)].sqrt(), "{label}");
            assert_eq!(f(&t["sigma"]["translation"][i]), c[(i + 3, i + 3)].sqrt());
        }
        if held.contains(&j) {
            continue;
        }
        let truth = &tr.poses[j];
        let d =
            Rotation3::from_matrix_unchecked(r * truth.rotation.matrix().transpose()).scaled_axis();
        let e = tt - truth.translation;
        let err = Vector6::new(d.x, d.y, d.z, e.x, e.y, e.z);
        // A pose error of many σ would still be small in absolute terms: check both.
        assert!(
            d.norm() < 1e-4 && e.norm() < 1e-3,
            "{label} T{}: {err}",
            j + 1
        );
        let m = err.dot(&(c.try_inverse().expect("covariance invertible") * err));
        assert!(
            m < CHI2_6,
            "{label} T{}: e = {m:.2} (χ²₆ bound {CHI2_6})",
            j + 1
        );
        worst = worst.max(m);
    }
    eprintln!("{label}: largest pose error eᵀ Σ⁻¹ e = {worst:.2} (bound {CHI2_6})");
    worst
}

fn success(out: &Output, label: &str) -> Value {
    assert!(
        out.status.success(),
        "{label}: status {:?}: {}",
        out.status.code(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn scale_bar_with_the_first_transmitter_as_datum() {
    let tr = truth(40, 1);
    let file = network(
        &tr,
        11,
        json!({ "kind": "transmitter", "id": "T1" }),
        false,
        false,
        None,
    );
    let v = success(&run(&file, "bar.json", &[]), "bar");
    assert!(v["fit"]["passed"].as_bool().unwrap());
    assert!(v["fit"]["redundancy"].as_u64().unwrap() > 300);
    assert!(v["datum"].as_str().unwrap().starts_with("transmitter T1"));
    assert_eq!(v["rejected"].as_array().unwrap().len(), 0);
    // T1 is H: held at the identity with zero covariance.
    let t1 = &v["transmitters"][0];
    assert_eq!(matrix3(&t1["rotation"]), Matrix3::identity());
    assert!((0..6).all(|i| f(&t1["covariance"][i][i]) == 0.0));
    check_poses(&v, &tr, &[0], "bar");
    // The points: every one printed, near its truth.
    let pts = v["points"].as_array().unwrap();
    assert_eq!(pts.len(), tr.points.len());
    for (p, (id, x)) in pts.iter().zip(&tr.points) {
        assert_eq!(p["id"], id.as_str());
        for i in 0..3 {
            let s = f(&p["sigma"][i]);
            assert!(s > 0.0 && (f(&p["position"][i]) - x[i]).abs() < 6.0 * s + 1e-9);
        }
    }
}

#[test]
fn control_points_and_the_datum_option() {
    let tr = truth(40, 2);
    // The file says free; --datum control replaces it.
    let file = network(&tr, 12, json!({ "kind": "free" }), false, true, None);
    let out = tmp("control.out.json");
    let o = run(
        &file,
        "control.json",
        &["--datum", "control", "--out", out.to_str().unwrap()],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(o.stdout.is_empty(), "--out: nothing on stdout");
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert!(v["datum"].as_str().unwrap().starts_with("control"));
    assert!(v["fit"]["passed"].as_bool().unwrap());
    check_poses(&v, &tr, &[], "control");
}

#[test]
fn tilt_sensors_with_the_first_transmitter_as_datum() {
    let tr = truth(40, 3);
    let file = network(
        &tr,
        13,
        json!({ "kind": "transmitter", "id": "T1" }),
        true,
        false,
        None,
    );
    let v = success(&run(&file, "tilt.json", &[]), "tilt");
    assert!(v["fit"]["passed"].as_bool().unwrap());
    assert!(v["datum"].as_str().unwrap().contains("tilt sensors"));
    // T1 is not held in tilt: its rotation is estimated (nonzero σ), its translation is.
    let t1 = &v["transmitters"][0];
    assert!(f(&t1["sigma"]["rotation"][0]) > 0.0);
    assert_eq!(f(&t1["sigma"]["translation"][0]), 0.0);
    // The truth's T1 is level with x_T1 along x_H, so H is the truth's frame. T1's
    // covariance is rank 2 (tilt only): its rotation within 6 of its σ.
    let r1 = matrix3(&t1["rotation"]);
    let d = Rotation3::from_matrix_unchecked(r1).scaled_axis();
    for i in 0..2 {
        assert!(
            d[i].abs() < 6.0 * f(&t1["sigma"]["rotation"][i]),
            "T1 δ{i} = {}",
            d[i]
        );
    }
    check_poses(&v, &tr, &[0], "tilt");
}

#[test]
fn a_corrupted_scan_angle_is_rejected_and_named() {
    let tr = truth(40, 4);
    // Point 17 (B008b), transmitter T3, fan 2 (0-based 1): 40 σ.
    let sigma = FanTransmitter::typical().scan_angle_sigma();
    let file = network(
        &tr,
        14,
        json!({ "kind": "transmitter", "id": "T1" }),
        false,
        false,
        Some((17, 2, 1, 40.0 * sigma)),
    );
    let v = success(&run(&file, "corrupt.json", &[]), "corrupt");
    let rej = v["rejected"].as_array().unwrap();
    assert_eq!(rej.len(), 1, "{rej:?}");
    assert_eq!(rej[0]["point"], tr.points[17].0.as_str());
    assert_eq!(rej[0]["transmitter"], "T3");
    assert_eq!(rej[0]["fan"], 2, "fans are numbered from 1");
    assert!(f(&rej[0]["w"]).abs() > 10.0);
    // Its residual at the final solution: minus the error, within a few σ.
    assert!(
        (f(&rej[0]["value"]) + 40.0 * sigma).abs() < 5.0 * sigma,
        "{}",
        rej[0]
    );
    assert!(v["fit"]["passed"].as_bool().unwrap());
    check_poses(&v, &tr, &[0], "corrupt");
}

/// One line on stderr containing `expect`, a non-zero status that is not a panic,
/// nothing on stdout.
fn refused(out: &Output, expect: &str, label: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{label}: accepted");
    assert_ne!(out.status.code(), Some(101), "{label}: panicked: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{label}: {err}");
    assert!(
        err.contains(expect),
        "{label}: {err:?} does not name {expect:?}"
    );
    assert!(out.stdout.is_empty(), "{label}: stdout not empty");
    eprintln!("{label}: {}", err.trim_end());
}

#[test]
fn hostile_inputs_are_refused_in_one_line_naming_the_item() {
    let tr = truth(6, 5);
    let good = network(
        &tr,
        15,
        json!({ "kind": "transmitter", "id": "T1" }),
        false,
        true,
        None,
    );
    let write = |name: &str, text: &str| {
        let p = tmp(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let orient = |path: &PathBuf, extra: &[&str]| {
        wmps().arg("orient").arg(path).args(extra).output().unwrap()
    };
    let text = serde_json::to_string_pretty(&good).unwrap();
    // The good file is accepted (so the refusals below are the edits').
    success(&orient(&write("good.json", &text), &[]), "good");

    let mut v = good.clone();
    v["points"][2]["observations"][1]["transmitter"] = json!("T9");
    refused(
        &run(&v, "unknown.json", &[]),
        "observation of point B001a: there is no transmitter T9",
        "unknown transmitter",
    );

    // NaN is not JSON: the line and column.
    let nan = text.replacen(&format!("{}", good["scale_bars"][0]["length"]), "NaN", 1);
    refused(&orient(&write("nan.json", &nan), &[]), "line", "NaN");
    // A NaN written as null by a careless writer.
    let mut v = good.clone();
    v["control"][1]["position"][2] = Value::Null;
    refused(
        &run(&v, "null.json", &[]),
        "control point \"C2\": a number is not finite",
        "null",
    );

    let mut v = good.clone();
    v["points"][3]["observations"][0]
        .as_object_mut()
        .unwrap()
        .remove("angles");
    refused(
        &run(&v, "missing.json", &[]),
        "point \"B001b\", observation 1: missing key \"angles\"",
        "missing key",
    );
    let mut v = good.clone();
    v.as_object_mut().unwrap().remove("points");
    refused(
        &run(&v, "nopoints.json", &[]),
        "missing key \"points\"",
        "no points",
    );

    let mut v = good.clone();
    v["scale_bars"][1]["sigma"] = json!(-1e-5);
    refused(
        &run(&v, "neg.json", &[]),
        "scale bar 2 (B001a–B001b)",
        "negative bar σ",
    );
    let mut v = good.clone();
    v["control"][0]["sigma"][0] = json!(-1e-5);
    refused(
        &run(&v, "negc.json", &[]),
        "control point C1, axis x",
        "negative control σ",
    );
    let mut v = good.clone();
    v["noise"]["scan_angle"] = json!(-1e-5);
    refused(
        &run(&v, "negn.json", &[]),
        "noise.scan_angle",
        "negative noise σ",
    );

    refused(
        &orient(&write("empty.json", ""), &[]),
        "network: JSON syntax error",
        "empty",
    );

    let g = write("good2.json", &text);
    for bad in ["tilted", "transmitter:", "transmitter"] {
        refused(&orient(&g, &["--datum", bad]), "--datum", bad);
    }
    refused(
        &orient(&g, &["--datum", "transmitter:T7"]),
        "datum: there is no transmitter T7",
        "unknown datum transmitter",
    );

    let mut v = good.clone();
    v["transmitters"][1]["transmitter"]["planes"][0]["normal"] = json!([0, 0, 2]);
    refused(
        &run(&v, "plane.json", &[]),
        "transmitter \"T2\", transmitter plane 1",
        "plane",
    );
    let mut v = good.clone();
    v["transmitters"][0]["tilt"] = json!([1e-4, 2e-4]);
    refused(
        &run(&v, "rts.json", &[]),
        "transmitter \"T1\": missing key \"R_TS\"",
        "R_TS",
    );

    // A calibration dataset given by mistake.
    let dataset = format!(
        "{}/tests/data/rig-6-postures-noise-free.json",
        env!("CARGO_MANIFEST_DIR")
    );
    refused(
        &wmps().args(["orient", &dataset]).output().unwrap(),
        "this is a calibration dataset",
        "old-style dataset",
    );
}

/// The committed example (tests/data/network_bar_tilt_control.json: the simulation
/// above with 8 places, tilt sensors, control points and the control datum, written
/// once by `network(&truth(8, 7), 17, …)`): oriented, its poses within σ of the
/// truth's (which do not depend on the seed).
#[test]
fn the_committed_example_orients_to_its_truth() {
    let path = format!(
        "{}/tests/data/network_bar_tilt_control.json",
        env!("CARGO_MANIFEST_DIR")
    );
    let v = success(&wmps().args(["orient", &path]).output().unwrap(), "example");
    assert!(v["fit"]["passed"].as_bool().unwrap());
    assert!(v["datum"].as_str().unwrap().starts_with("control"));
    check_poses(&v, &truth(8, 7), &[], "example");
}

/// A declared scan-angle σ a third of the real one: the JSON is printed, the model
/// test fails (and data snooping does not "find" errors one angle at a time), exit
/// status 3 with one line on stderr.
#[test]
fn a_failed_model_test_exits_3_with_the_json() {
    let tr = truth(40, 8);
    let mut file = network(
        &tr,
        18,
        json!({ "kind": "transmitter", "id": "T1" }),
        false,
        false,
        None,
    );
    let sigma = FanTransmitter::typical().scan_angle_sigma();
    file["noise"]["scan_angle"] = json!(sigma / 3.0);
    let out = run(&file, "small-sigma.json", &[]);
    assert_eq!(out.status.code(), Some(3));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(err.contains("fails its model test"), "{err}");
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(!v["fit"]["passed"].as_bool().unwrap());
    assert!(f(&v["fit"]["variance_factor"]) > 5.0);
    assert!(
        v["rejected"].as_array().unwrap().is_empty(),
        "{}",
        v["rejected"]
    );
}

/// A probe of four receivers on a 0.3 m cross at 40 places (no scale bar: the probe
/// gives the scale), the first transmitter as datum: every pose within its σ, and the
/// probes' poses written (`"probes"`: rotation, translation, covariance) within their
/// σ of the truth, their receivers in `"points"`.
#[test]
fn probes_give_the_scale_and_their_poses() {
    let mut tr = truth(0, 5);
    tr.points.clear();
    tr.control.clear();
    let offsets = [
        Vector3::new(0.15, 0.0, 0.0),
        Vector3::new(-0.15, 0.0, 0.0),
        Vector3::new(0.0, 0.15, 0.02),
        Vector3::new(0.0, -0.15, 0.05),
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(25);
    let mut probes = Vec::new();
    let mut truth_probes = Vec::new();
    for i in 0..40 {
        let t = Vector3::new(
            rng.random_range(1.5..10.5),
            rng.random_range(1.5..6.5),
            rng.random_range(-1.6..-0.2),
        );
        let r = *Rotation::<H, H>::from_euler_zyx(
            rng.random_range(-0.2..0.2),
            rng.random_range(-0.2..0.2),
            rng.random_range(-3.0..3.0),
        )
        .matrix();
        let mut ids = Vec::new();
        for (n, o) in offsets.iter().enumerate() {
            let id = format!("P{i:02}r{n}");
            tr.points.push((id.clone(), r * o + t));
            ids.push(id);
        }
        probes.push(json!({ "points": ids,
            "offsets": offsets.iter().map(|o| [o.x, o.y, o.z]).collect::<Vec<_>>() }));
        truth_probes.push((r, t));
    }
    let mut file = network(
        &tr,
        15,
        json!({ "kind": "transmitter", "id": "T1" }),
        false,
        false,
        None,
    );
    file["probes"] = json!(probes);
    let v = success(&run(&file, "probes.json", &[]), "probes");
    assert!(v["fit"]["passed"].as_bool().unwrap(), "{}", v["fit"]);
    check_poses(&v, &tr, &[0], "probes");
    let out = v["probes"].as_array().unwrap();
    assert_eq!(out.len(), 40);
    for (i, (p, (r, t))) in out.iter().zip(&truth_probes).enumerate() {
        assert_eq!(p["points"][0], format!("P{i:02}r0"));
        let rh = matrix3(&p["rotation"]);
        let th = Vector3::from_fn(|k, _| f(&p["translation"][k]));
        let c = Matrix6::from_fn(|a, b| f(&p["covariance"][a][b]));
        let d = Rotation3::from_matrix_unchecked(rh * r.transpose()).scaled_axis();
        let e = th - t;
        let err = Vector6::new(d.x, d.y, d.z, e.x, e.y, e.z);
        let m = err.dot(&(c.try_inverse().expect("covariance invertible") * err));
        assert!(m < CHI2_6, "probe {}: e = {m:.2}", i + 1);
    }
    // A probe's receiver, written as a point, sits on its pose.
    let pt = &v["points"][5];
    assert_eq!(pt["id"], "P01r1");
    let (rh, th) = (
        matrix3(&out[1]["rotation"]),
        Vector3::from_fn(|k, _| f(&out[1]["translation"][k])),
    );
    let x = Vector3::from_fn(|k, _| f(&pt["position"][k]));
    assert!((x - (rh * offsets[1] + th)).norm() < 1e-9);
}

#[test]
fn timing_reports_the_orientation_s_own_time() {
    let tr = truth(40, 1);
    let file = network(
        &tr,
        11,
        json!({ "kind": "transmitter", "id": "T1" }),
        false,
        false,
        None,
    );
    let plain = success(&run(&file, "timing-plain.json", &[]), "plain");
    let out = run(&file, "timing.json", &["--timing"]);
    let timed = success(&out, "timing");
    // The same JSON: --timing only adds the stderr line.
    assert_eq!(plain, timed);
    let err = String::from_utf8_lossy(&out.stderr);
    let line = err
        .lines()
        .find(|l| l.starts_with("wmps orient: timing: "))
        .unwrap_or_else(|| panic!("no timing line in {err:?}"));
    let field = |k: &str| -> f64 {
        line.split_whitespace()
            .find_map(|kv| kv.strip_prefix(&format!("{k}=")))
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("{k} in {line:?}"))
    };
    let (cpu, wall, runs) = (field("cpu_s"), field("wall_s"), field("runs"));
    // Repeated until 0.5 s of CPU (10 ms ticks) or 1000 runs: the runs' total at least
    // 0.5 s, each a positive time below the 10 s a test machine could take.
    assert!((1.0..=1000.0).contains(&runs), "{line}");
    assert!(wall > 0.0 && wall < 10.0, "{line}");
    if cpu.is_finite() {
        assert!((0.0..10.0).contains(&cpu), "{line}");
        // (cpu_s is printed to 1 µs: the product to runs · 1 µs.)
        assert!(runs == 1000.0 || cpu * runs >= 0.5 - runs * 1e-6, "{line}");
    }
}
