//! `wmps track --network STATE --stream EPOCHS` end to end (issue 12): a state and a
//! stream generated here from two seeded drifting stands ([`wmps::sim::stand`]) seen by
//! four reference receivers, one of which moves by 1 mm; the poses checked against the
//! truth within their σ, the statuses, a bad row in the middle that becomes one
//! `fault` row with the stream going on, and hostile inputs refused in one line (or a
//! `fault` row for a stream row).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde_json::{json, Value};
use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::{Command, Output};
use wmps::frames::{Point, Pose, Rotation, H, I, T};
use wmps::nalgebra::{Matrix3, Rotation3, Vector3};
use wmps::sensors::{FanTransmitter, Inclinometer, ARCSEC};
use wmps::sim::stand::{DriftingStand, ReferenceMove, StandScenario};
use wmps::tracking::{ReferenceReceiver, StandMotion};

const DEG: f64 = std::f64::consts::PI / 180.0;
/// Initial σ of the state: 1″ per rotation, 10 µm per coordinate.
const S_R: f64 = ARCSEC;
const S_T: f64 = 10e-6;
/// Epochs (1 Hz) and the time the reference R3 moves.
const EPOCHS: usize = 80;
const MOVE_AT: f64 = 40.0;

fn wmps() -> Command {
    Command::new(env!("CARGO_BIN_EXE_wmps"))
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("wmps-cli-track-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn motion() -> StandMotion {
    StandMotion::from_drift(60.0 * ARCSEC, 60.0 * ARCSEC, 200e-6, 3600.0)
}

/// Four reference receivers around a 10 m × 6 m floor.
fn references() -> Vec<ReferenceReceiver> {
    [
        ("R1", [5.0, -2.0, 0.8]),
        ("R2", [5.0, 8.0, -0.5]),
        ("R3", [-3.0, 3.0, 1.2]),
        ("R4", [13.0, 3.0, 0.3]),
    ]
    .iter()
    .map(|(id, p)| ReferenceReceiver::new(*id, Point::new(p[0], p[1], p[2]), Matrix3::zeros()))
    .collect()
}

fn pose_at(origin: Vector3<f64>, roll: f64, pitch: f64, heading: f64) -> Pose<H, T> {
    let r_th: Rotation<T, H> = Rotation::from_euler_zyx(roll, pitch, heading);
    let r = r_th.inverse();
    Pose::new(r, -(r.transform(&origin)))
}

fn truths() -> [Pose<H, T>; 2] {
    [
        pose_at(
            Vector3::new(0.2, -0.1, 0.0),
            0.3 * DEG,
            -0.2 * DEG,
            40.0 * DEG,
        ),
        pose_at(
            Vector3::new(10.0, 6.0, 0.1),
            -0.2 * DEG,
            0.4 * DEG,
            -140.0 * DEG,
        ),
    ]
}

fn r_ts(j: usize) -> Rotation<T, I> {
    Rotation::from_euler_zyx(0.4 * DEG, -0.7 * DEG, (12.0 + 30.0 * j as f64) * DEG)
}

fn rows(m: &Matrix3<f64>) -> Value {
    json!([
        [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
        [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
        [m[(2, 0)], m[(2, 1)], m[(2, 2)]]
    ])
}

/// The state (initial poses drawn from their covariance around the truth) and the
/// stream of both stands, with the true poses per epoch.
struct Scenario {
    state: Value,
    stream: String,
    truth: Vec<[Pose<H, T>; 2]>,
}

fn scenario(seed: u64) -> Scenario {
    scenario_with(seed, false)
}

/// `exact`: the state holds the true poses with a zero covariance (as `wmps orient`
/// writes its datum transmitter).
fn scenario_with(seed: u64, exact: bool) -> Scenario {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let tx = FanTransmitter::typical();
    let planes: Vec<Value> = tx
        .fan_planes()
        .iter()
        .map(|p| {
            json!({ "normal": [p.normal().x, p.normal().y, p.normal().z],
                    "offset": p.offset(), "fan": [p.fan().x, p.fan().y, p.fan().z] })
        })
        .collect();
    let mut transmitters = Vec::new();
    let mut stands = Vec::new();
    for (j, truth) in truths().iter().enumerate() {
        let mut z = || -> f64 { StandardNormal.sample(&mut rng) };
        let d = Vector3::new(z(), z(), z()) * S_R;
        let e = Vector3::new(z(), z(), z()) * S_T;
        // truth = exp(d) est.
        let est = if exact {
            *truth
        } else {
            Pose::new(truth.rotation.retract(&(-d)), truth.translation - e)
        };
        let reading = wmps::sensors::TiltSensorModel::reading_from_up(
            &Inclinometer::default(),
            &r_ts(j).transform(&truth.rotation.z_image()),
        )
        .unwrap();
        let cov: Vec<Value> = (0..6)
            .map(|i| {
                let v = match (exact, i < 3) {
                    (true, _) => 0.0,
                    (false, true) => S_R * S_R,
                    (false, false) => S_T * S_T,
                };
                let mut r = [0.0; 6];
                r[i] = v;
                json!(r)
            })
            .collect();
        transmitters.push(json!({
            "id": format!("T{}", j + 1),
            "rotation": rows(est.rotation.matrix()),
            "translation": [est.translation.x, est.translation.y, est.translation.z],
            "covariance": cov,
            "time": 0.0,
            "transmitter": { "planes": planes },
            "tilt_sensor": { "model": "inclinometer" },
            "tilt": [reading.alpha, reading.beta],
            "R_TS": rows(r_ts(j).matrix()),
        }));
        let mut sc = StandScenario::new(
            tx.clone(),
            Inclinometer::default(),
            r_ts(j),
            references(),
            *truth,
            motion(),
            1.0,
        );
        sc.moved_reference = Some(ReferenceMove {
            id: "R3".into(),
            time: MOVE_AT,
            shift: Vector3::new(0.3e-3, -0.3e-3, 0.9e-3),
        });
        stands.push(DriftingStand::new(sc, seed * 10 + j as u64).unwrap());
    }
    let refs: Vec<Value> = references()
        .iter()
        .map(|r| {
            let p = r.position.coords();
            json!({ "id": &*r.id, "position": [p.x, p.y, p.z], "sigma": [0.0, 0.0, 0.0] })
        })
        .collect();
    let m = motion();
    let state = json!({
        "transmitters": transmitters,
        "references": refs,
        "motion": { "tilt": m.tilt, "heading": m.heading, "position": m.position },
    });
    let mut stream = String::from("time,transmitter,kind,id,v1,v2,v3\n");
    let mut truth = Vec::new();
    for _ in 0..EPOCHS {
        let mut poses = [Pose::identity(); 2];
        for (j, stand) in stands.iter_mut().enumerate() {
            let (epoch, pose) = stand.next_epoch().unwrap();
            poses[j] = pose;
            let t = epoch.time;
            for s in &epoch.sweeps {
                let a = |m: usize| s.angles[m].map(|v| v.to_string()).unwrap_or_default();
                writeln!(stream, "{t},T{},sweep,{},{},{},", j + 1, s.id, a(0), a(1)).unwrap();
            }
            let r = epoch.tilt.unwrap();
            writeln!(stream, "{t},T{},tilt,,{},{},", j + 1, r.alpha, r.beta).unwrap();
        }
        truth.push(poses);
    }
    Scenario {
        state,
        stream,
        truth,
    }
}

fn run(name: &str, state: &str, stream: &str) -> Output {
    let s = tmp(&format!("{name}.json"));
    let e = tmp(&format!("{name}.csv"));
    std::fs::write(&s, state).unwrap();
    std::fs::write(&e, stream).unwrap();
    wmps()
        .args(["track", "--network"])
        .arg(&s)
        .arg("--stream")
        .arg(&e)
        .output()
        .unwrap()
}

/// One output row, parsed.
struct Row {
    time: String,
    transmitter: String,
    status: String,
    pose: Option<Pose<H, T>>,
    sigma: [f64; 6],
    excluded: Vec<String>,
}

fn parse(out: &Output) -> Vec<Row> {
    let text = String::from_utf8(out.stdout.clone()).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some(wmps::io::TRACKED_HEADER));
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            assert_eq!(f.len(), 22, "{l}");
            let num: Vec<Option<f64>> = f[3..21].iter().map(|v| v.parse().ok()).collect();
            let pose = num.iter().all(Option::is_some).then(|| {
                let v: Vec<f64> = num.iter().map(|x| x.unwrap()).collect();
                let m = Matrix3::from_row_slice(&v[0..9]);
                Pose::new(
                    Rotation::from_matrix(&m).unwrap(),
                    Vector3::new(v[9], v[10], v[11]),
                )
            });
            let mut sigma = [f64::NAN; 6];
            for (k, s) in sigma.iter_mut().enumerate() {
                *s = num[12 + k].unwrap_or(f64::NAN);
            }
            Row {
                time: f[0].into(),
                transmitter: f[1].into(),
                status: f[2].into(),
                pose,
                sigma,
                excluded: f[21]
                    .split(';')
                    .filter(|s| !s.is_empty())
                    .map(String::from)
                    .collect(),
            }
        })
        .collect()
}

/// The error of `est` against `truth` in the stand's terms: ω (R_TH ← exp([ω]×) R_TH,
/// rad, in H) and the shift of the origin in H (m).
fn stand_error(est: &Pose<H, T>, truth: &Pose<H, T>) -> [f64; 6] {
    let rt = truth.rotation.matrix();
    let re = est.rotation.matrix();
    let w = Rotation3::from_matrix_unchecked(rt.transpose() * re).scaled_axis();
    let o_t = -(rt.transpose() * truth.translation);
    let o_e = -(re.transpose() * est.translation);
    let d = o_t - o_e;
    [w.x, w.y, w.z, d.x, d.y, d.z]
}

fn one_line_error(out: &Output, starts: &str) {
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    assert!(out.stdout.is_empty(), "{out:?}");
    let err = String::from_utf8(out.stderr.clone()).unwrap();
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.starts_with("wmps: "), "{err}");
    assert!(err.contains(starts), "expected {starts:?} in {err}");
}

/// Seed 5: every epoch of both transmitters within its σ (each component within 4.5σ,
/// the mean of (e/σ)² in [0.5, 2]); `tracking` until R3 moves, then `reference-moved`
/// with R3 in `excluded` within 10 s, R3 excluded from then on.
#[test]
fn poses_within_sigma_and_a_moved_reference_named() {
    let sc = scenario(5);
    let out = run("good", &sc.state.to_string(), &sc.stream);
    assert!(out.status.success(), "{out:?}");
    assert!(
        out.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rows = parse(&out);
    assert_eq!(rows.len(), 2 * EPOCHS);
    let (mut sum, mut count) = (0.0, 0);
    let mut named = [None; 2];
    for (i, row) in rows.iter().enumerate() {
        let (epoch, j) = (i / 2, i % 2);
        assert_eq!(row.transmitter, format!("T{}", j + 1));
        assert_eq!(row.time, format!("{}", epoch + 1));
        let time = (epoch + 1) as f64;
        let e = stand_error(row.pose.as_ref().unwrap(), &sc.truth[epoch][j]);
        for (k, (e, s)) in e.iter().zip(&row.sigma).enumerate() {
            let z = e / s;
            assert!(
                z.abs() < 4.5,
                "{} at t = {time}: component {k}: {z}σ",
                row.transmitter
            );
            sum += z * z;
            count += 1;
        }
        // Plausible σ: heading below 2″, position below 30 µm.
        assert!(
            row.sigma[2] < 2.0 * ARCSEC && row.sigma[3] < 30e-6,
            "{:?}",
            row.sigma
        );
        if time < MOVE_AT {
            assert_eq!(row.status, "tracking", "t = {time}");
            assert!(row.excluded.is_empty());
        } else if row.status == "reference-moved" {
            assert_eq!(row.excluded, ["R3"]);
            assert!(named[j].is_none());
            named[j] = Some(time);
        } else if named[j].is_some() {
            assert_eq!(row.status, "tracking", "t = {time}");
            assert_eq!(row.excluded, ["R3"]);
        }
    }
    let mean = sum / count as f64;
    assert!((0.5..2.0).contains(&mean), "mean (e/σ)² = {mean}");
    for (j, t) in named.iter().enumerate() {
        let t = t.unwrap_or_else(|| panic!("T{}: R3 not named", j + 1));
        assert!(t < MOVE_AT + 10.0, "T{}: R3 named at t = {t}", j + 1);
    }
}

/// A state whose poses are held exact (a zero covariance, as orient's datum
/// transmitter) is taken with [`wmps::io::COVARIANCE_FLOOR`]: the random walk carries the
/// prior from t = 0 to the first epoch, and every epoch is within its σ.
#[test]
fn a_zero_covariance_state_is_tracked() {
    let sc = scenario_with(9, true);
    let out = run("exact", &sc.state.to_string(), &sc.stream);
    assert!(out.status.success(), "{out:?}");
    let rows = parse(&out);
    assert_eq!(rows.len(), 2 * EPOCHS);
    for (i, row) in rows
        .iter()
        .enumerate()
        .filter(|(i, _)| (i / 2 + 1) < MOVE_AT as usize)
    {
        assert_eq!(
            row.status, "tracking",
            "{} at t = {}",
            row.transmitter, row.time
        );
        let e = stand_error(row.pose.as_ref().unwrap(), &sc.truth[i / 2][i % 2]);
        for (k, (e, s)) in e.iter().zip(&row.sigma).enumerate() {
            assert!(
                (e / s).abs() < 4.5,
                "{} at t = {}: {k}: {}σ",
                row.transmitter,
                row.time,
                e / s
            );
        }
    }
}

/// A bad row in the middle (a scan angle that is not a number) is one `fault` row with
/// its time and transmitter; the epoch goes on without it and so does the stream.
#[test]
fn a_bad_row_is_one_fault_row_and_the_stream_goes_on() {
    let sc = scenario(6);
    let target = "20,T1,sweep,R2,";
    let stream: String = sc
        .stream
        .lines()
        .map(|l| {
            if l.starts_with(target) {
                format!("{target}0.5x,1.0,\n")
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    assert_ne!(stream, sc.stream);
    let out = run("badrow", &sc.state.to_string(), &stream);
    assert!(out.status.success(), "{out:?}");
    let err = String::from_utf8(out.stderr.clone()).unwrap();
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("1 of 161 output rows are faults")
            && err.contains("v1 is not a number (\"0.5x\")"),
        "{err}"
    );
    let rows = parse(&out);
    assert_eq!(rows.len(), 2 * EPOCHS + 1);
    let faults: Vec<&Row> = rows.iter().filter(|r| r.status == "fault").collect();
    assert_eq!(faults.len(), 1);
    assert_eq!(
        (faults[0].time.as_str(), faults[0].transmitter.as_str()),
        ("20", "T1")
    );
    assert!(faults[0].pose.is_none() && faults[0].excluded.is_empty());
    // T1's epoch at t = 20 without R2, and everything after, still tracked.
    let t1_20 = rows
        .iter()
        .find(|r| r.time == "20" && r.transmitter == "T1" && r.status != "fault")
        .unwrap();
    assert_eq!(t1_20.status, "tracking");
    let e = stand_error(t1_20.pose.as_ref().unwrap(), &sc.truth[19][0]);
    assert!((0..6).all(|k| (e[k] / t1_20.sigma[k]).abs() < 4.5), "{e:?}");
    assert_eq!(rows.last().unwrap().time, EPOCHS.to_string());
}

/// Stream rows with an unknown transmitter, a NaN value, a kind unknown, too few
/// fields, or an epoch earlier than the last: each one `fault` row, the rest tracked.
#[test]
fn hostile_stream_rows_are_fault_rows() {
    let sc = scenario(7);
    let mut lines: Vec<String> = sc.stream.lines().map(String::from).collect();
    let at = lines
        .iter()
        .position(|l| l.starts_with("10,T2,tilt"))
        .unwrap();
    let bad = [
        "10,T9,sweep,R1,1.0,2.0,",
        "10,T2,sweep,R4,NaN,2.0,",
        "10,T2,sweep,R7,1.0,2.0,",
        "10,T2,laser,R1,1.0,2.0,",
        "10,T2,sweep",
    ];
    for (k, b) in bad.iter().enumerate() {
        lines.insert(at + 1 + k, (*b).into());
    }
    // A stray epoch of T1 back at t = 3 after its t = 10.
    lines.insert(at + 1 + bad.len(), "3,T1,tilt,,0.001,0.002,".into());
    let stream = lines.join("\n") + "\n";
    let out = run("hostile_rows", &sc.state.to_string(), &stream);
    assert!(out.status.success(), "{out:?}");
    let err = String::from_utf8(out.stderr.clone()).unwrap();
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("6 of"), "{err}");
    assert!(err.contains("unknown transmitter \"T9\""), "{err}");
    let rows = parse(&out);
    let faults: Vec<(&str, &str)> = rows
        .iter()
        .filter(|r| r.status == "fault")
        .map(|r| (r.time.as_str(), r.transmitter.as_str()))
        .collect();
    assert_eq!(
        faults,
        [
            ("10", "T9"),
            ("10", "T2"),
            ("10", "T2"),
            ("10", "T2"),
            ("10", "T2"),
            ("3", "T1")
        ]
    );
    assert_eq!(rows.len(), 2 * EPOCHS + 6);
    for r in rows.iter().filter(|r| r.status != "fault") {
        assert!(
            r.status == "tracking" || r.status == "reference-moved",
            "{} at t = {}: {}",
            r.transmitter,
            r.time,
            r.status
        );
    }
}

/// Hostile states and streams refused in one line naming the item.
#[test]
fn hostile_inputs_are_refused_in_one_line() {
    let sc = scenario(8);
    let stream = sc.stream.as_str();
    let with = |f: &dyn Fn(&mut Value)| {
        let mut v = sc.state.clone();
        f(&mut v);
        v.to_string()
    };
    let cases: Vec<(&str, String, &str)> = vec![
        (
            "no_motion",
            with(&|v| {
                v.as_object_mut().unwrap().remove("motion");
            }),
            "state: missing key \"motion\"",
        ),
        (
            "no_refs",
            with(&|v| {
                v.as_object_mut().unwrap().remove("references");
            }),
            "state: missing key \"references\"",
        ),
        (
            "no_rts",
            with(&|v| {
                v["transmitters"][1].as_object_mut().unwrap().remove("R_TS");
            }),
            "transmitter \"T2\": missing key \"tilt\" or \"R_TS\"",
        ),
        (
            "no_cov",
            with(&|v| {
                v["transmitters"][0]
                    .as_object_mut()
                    .unwrap()
                    .remove("covariance");
            }),
            "transmitter \"T1\": missing key \"covariance\"",
        ),
        (
            "bad_rts",
            with(&|v| {
                let r = v["transmitters"][0]["R_TS"][0].clone();
                let scaled: Vec<f64> = r
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_f64().unwrap() * 1.1)
                    .collect();
                v["transmitters"][0]["R_TS"][0] = json!(scaled);
            }),
            "transmitter \"T1\", R_TS: not a rotation",
        ),
        (
            "nan_state",
            sc.state
                .to_string()
                .replacen("\"sigma\":[0.0,0.0,0.0]", "\"sigma\":[NaN,0.0,0.0]", 1),
            "JSON syntax error",
        ),
        (
            "neg_sigma",
            with(&|v| v["references"][1]["sigma"] = json!([0.0, -1e-5, 0.0])),
            "reference \"R2\", sigma: -0.00001 is not a finite σ ≥ 0",
        ),
        (
            "bad_motion",
            with(&|v| v["motion"]["heading"] = json!(-1.0)),
            "motion: stand motion density heading",
        ),
        (
            "dup_ref",
            with(&|v| v["references"][2]["id"] = json!("R1")),
            "reference \"R1\": given twice",
        ),
        (
            "asym_cov",
            with(&|v| v["transmitters"][1]["covariance"][0][5] = json!(1e-9)),
            "transmitter \"T2\", covariance: not symmetric",
        ),
    ];
    for (name, state, msg) in &cases {
        let out = run(name, state, stream);
        one_line_error(&out, msg);
    }
    let state = sc.state.to_string();
    one_line_error(
        &run("empty", &state, ""),
        "epochs: empty file, expected the header",
    );
    one_line_error(
        &run("header", &state, "time,alpha,beta\n0,0,0\n"),
        "epochs line 1: header is \"time,alpha,beta\"",
    );
    // A header alone is an empty result, not an error.
    let out = run("header_only", &state, "time,transmitter,kind,id,v1,v2,v3\n");
    assert!(out.status.success(), "{out:?}");
    assert!(parse(&out).is_empty());
}

#[test]
fn the_demo_shows_the_tracking_scenario_and_writes_its_plot() {
    let dir = tmp("demo");
    let out = wmps()
        .args(["demo", "--out"])
        .arg(&dir)
        .output()
        .expect("wmps runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let section = &text[text.find("8. Tracking the whole pose").expect("section 8")..];
    // The table of the four methods beside the true poses, each with a figure in µm;
    // the fused one below every other method.
    let figure = |name: &str| -> f64 {
        let line = section
            .lines()
            .find(|l| l.trim_start().starts_with(name))
            .unwrap_or_else(|| panic!("row {name}"));
        line.split_whitespace().nth(1).unwrap().parse().unwrap()
    };
    let fused = figure("fused");
    for m in ["none", "tilt-only", "references-only"] {
        assert!(fused < figure(m), "fused {fused} vs {m}");
    }
    let truth = figure("true-poses");
    assert!(
        fused >= truth && fused < 1.2 * truth,
        "fused {fused}, true poses {truth}"
    );
    assert!(section.contains("moved reference declared after"));
    for f in ["tracking.csv", "tracking.png", "tracking.svg"] {
        let len = std::fs::metadata(dir.join(f)).map(|m| m.len()).unwrap_or(0);
        assert!(len > 1000, "{f}: {len} bytes");
    }
    let csv = std::fs::read_to_string(dir.join("tracking.csv")).unwrap();
    assert!(csv.starts_with("time_s,method,receiver_rms_m"));
    let svg = std::fs::read_to_string(dir.join("tracking.svg")).unwrap();
    assert!(svg.contains("heading error") && svg.contains("fused"));
}
