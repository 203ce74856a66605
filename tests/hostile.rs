//! A hostile user at the command line: one number (a reading, a key, a sign, a size) of
//! a good dataset corrupted at a time, and `wmps calibrate` run on each. Every run must
//! either refuse — a non-zero status (1: refused, 3: the model test failed) with one
//! line on stderr — or be right within its own σ, its model test passed, and any gross
//! error it removed named. No run may exit 0 with a confident wrong R_TI.
//!
//! The dataset (tests/data/rig-8-postures.json, from an independent implementation of
//! the model) carries a tilt of H that its noise block does not declare (about 1″,
//! data README), so roll and pitch are allowed 2″ beyond 4σ, as in tests/datasets.rs.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;
use wmps::sensors::ARCSEC;

fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

/// What a run did.
#[derive(Debug)]
enum Outcome {
    /// Exit 0: the JSON.
    Accepted(Value),
    /// Exit 1 or 3 with one stderr line.
    Refused { status: i32, line: String },
}

fn run(dir: &Path, name: &str, text: &str, backend: &str) -> Outcome {
    let path = dir.join(format!("{name}.json"));
    std::fs::write(&path, text).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_wmps"))
        .args(["calibrate", path.to_str().unwrap(), "--backend", backend])
        .output()
        .unwrap();
    let status = out.status.code().expect("killed by a signal");
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_ne!(status, 101, "{name} ({backend}): panicked: {stderr}");
    if status == 0 {
        let v: Value = serde_json::from_slice(&out.stdout)
            .unwrap_or_else(|e| panic!("{name} ({backend}): stdout is not JSON: {e}"));
        return Outcome::Accepted(v);
    }
    assert!(
        status == 1 || status == 3,
        "{name} ({backend}): exit status {status}: {stderr}"
    );
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(
        lines.len(),
        1,
        "{name} ({backend}): stderr is not one line: {stderr}"
    );
    for bad in ["Some(", "None", "Os {", "Error(", "{ "] {
        assert!(
            !lines[0].contains(bad),
            "{name} ({backend}): debug text in {:?}",
            lines[0]
        );
    }
    if status == 3 {
        // The JSON is printed all the same, with the failed test in it.
        let v: Value = serde_json::from_slice(&out.stdout)
            .unwrap_or_else(|e| panic!("{name} ({backend}): status 3 without JSON: {e}"));
        let postures_fail = v["postures"].as_array().is_some_and(|ps| {
            ps.iter()
                .any(|p| p["used"] == true && p["fit"]["passed"] == false)
        });
        assert!(
            v["fit"]["passed"] == false || v["agreement"]["passed"] == false || postures_fail,
            "{name} ({backend}): status 3 with every test passed"
        );
    }
    Outcome::Refused {
        status,
        line: lines[0].to_string(),
    }
}

struct Truth {
    roll: f64,
    pitch: f64,
    yaw: f64,
}

/// An accepted result must be within 4σ (+2″ roll/pitch) of the truth, with a passed
/// model test in its JSON.
fn check_accepted(name: &str, backend: &str, v: &Value, t: &Truth) {
    assert_eq!(
        v["fit"]["passed"], true,
        "{name} ({backend}): accepted with {}",
        v["fit"]
    );
    for (k, truth, extra) in [
        ("roll", t.roll, 2.0 * ARCSEC),
        ("pitch", t.pitch, 2.0 * ARCSEC),
        ("yaw", t.yaw, 0.0),
    ] {
        let e = v[k].as_f64().unwrap();
        let s = v["sigma"][k]
            .as_f64()
            .unwrap_or_else(|| panic!("{name} ({backend}): no σ for {k}"));
        let d = wrap(e - truth);
        assert!(
            d.abs() <= 4.0 * s + extra,
            "{name} ({backend}): {k} off by {:.1}″ with σ {:.2}″ — a confident wrong answer",
            d / ARCSEC,
            s / ARCSEC
        );
    }
}

/// One corrupted dataset: its name, its text, and — when the corruption is a gross error
/// the calibration can find and remove — the item as (kind, posture).
type Case = (String, String, Option<(&'static str, usize)>);

/// The corrupted datasets.
fn cases(good: &Value) -> Vec<Case> {
    let mut out = Vec::new();
    let mut push = |name: String, v: Value, named: Option<(&'static str, usize)>| {
        out.push((name, serde_json::to_string(&v).unwrap(), named))
    };
    let np = good["postures"].as_array().unwrap().len();
    for n in 0..np {
        for axis in 0..2 {
            for (label, d) in [
                ("100as", 100.0 * ARCSEC),
                ("1000as", 1000.0 * ARCSEC),
                ("0.05rad", 0.05),
                ("-30as", -30.0 * ARCSEC),
            ] {
                let mut v = good.clone();
                let x = v["postures"][n]["inclinometer"][axis].as_f64().unwrap();
                v["postures"][n]["inclinometer"][axis] = Value::from(x + d);
                push(
                    format!("p{}-axis{}-{label}", n + 1, axis + 1),
                    v,
                    Some(("posture", n)),
                );
            }
        }
        let mut v = good.clone();
        let a = v["postures"][n]["inclinometer"][0].clone();
        let b = v["postures"][n]["inclinometer"][1].clone();
        v["postures"][n]["inclinometer"] = Value::from(vec![b, a]);
        push(format!("p{}-swapped", n + 1), v, Some(("posture", n)));
        let mut v = good.clone();
        let a = v["postures"][n]["inclinometer"][0].as_f64().unwrap();
        v["postures"][n]["inclinometer"][0] = Value::from(-a);
        push(format!("p{}-alpha-sign", n + 1), v, Some(("posture", n)));
        // A gross scan angle (20σ, then 0.01 rad) in the third observation, each fan:
        // resection's business; the calibration sees a clean posture.
        for fan in 0..2 {
            for (label, d) in [("20sigma", 20.0 * 2.6 / 3.0 * ARCSEC), ("0.01rad", 0.01)] {
                let mut v = good.clone();
                let x = &mut v["postures"][n]["observations"][2]["angles"][fan];
                if let Some(a) = x.as_f64() {
                    *x = Value::from((a + d).rem_euclid(std::f64::consts::TAU));
                    push(format!("p{}-obs3-fan{}-{label}", n + 1, fan + 1), v, None);
                }
            }
        }
    }
    for (axis, d) in [
        (0, 1000.0 * ARCSEC),
        (1, 100.0 * ARCSEC),
        (0, 30.0 * ARCSEC),
    ] {
        let mut v = good.clone();
        let x = v["mechanical_adjustment"][axis].as_f64().unwrap();
        v["mechanical_adjustment"][axis] = Value::from(x + d);
        push(
            format!("mech-axis{}-{:.0}as", axis + 1, d / ARCSEC),
            v,
            Some(("mechanical_adjustment", 0)),
        );
    }
    let nt = good["targets"].as_array().unwrap().len();
    for k in 0..nt {
        for (label, d) in [("5mm", 5e-3), ("0.3mm", 3e-4)] {
            let mut v = good.clone();
            let x = v["targets"][k]["position"][2].as_f64().unwrap();
            v["targets"][k]["position"][2] = Value::from(x + d);
            push(format!("target{}-z-{label}", k + 1), v, None);
        }
    }
    for m in 0..2 {
        let mut v = good.clone();
        for c in 0..3 {
            let x = v["transmitter"]["planes"][m]["fan"][c].as_f64().unwrap();
            v["transmitter"]["planes"][m]["fan"][c] = Value::from(-x);
        }
        push(format!("fan{}-sign", m + 1), v, None);
        let mut v = good.clone();
        let d = v["transmitter"]["planes"][m]["offset"].as_f64().unwrap();
        v["transmitter"]["planes"][m]["offset"] = Value::from(-10.0 * d);
        push(format!("fan{}-offset", m + 1), v, None);
        let mut v = good.clone();
        let d = v["transmitter"]["planes"][m]["offset"].as_f64().unwrap();
        v["transmitter"]["planes"][m]["offset"] = Value::from(-d);
        push(format!("fan{}-offset-sign", m + 1), v, None);
    }
    for (key, f) in [
        ("scan_angle", 0.1),
        ("inclinometer", 0.1),
        ("scan_angle", 10.0),
        ("inclinometer", 10.0),
        ("target", 0.0),
        ("target", 100.0),
        ("mechanical_adjustment", 0.01),
    ] {
        let mut v = good.clone();
        let x = v["noise"][key].as_f64().unwrap();
        v["noise"][key] = Value::from(x * f);
        push(format!("noise-{key}-x{f}"), v, None);
    }
    for (name, v) in [
        ("noise-negative", {
            let mut v = good.clone();
            v["noise"]["scan_angle"] = Value::from(-1e-6);
            v
        }),
        ("no-postures", {
            let mut v = good.clone();
            v["postures"] = Value::from(Vec::<Value>::new());
            v
        }),
        ("one-posture", {
            let mut v = good.clone();
            let p = v["postures"][0].clone();
            v["postures"] = Value::from(vec![p]);
            v
        }),
        ("unknown-target", {
            let mut v = good.clone();
            v["postures"][0]["observations"][0]["target"] = Value::from("P99");
            v
        }),
        ("reading-missing", {
            let mut v = good.clone();
            v["postures"][0]
                .as_object_mut()
                .unwrap()
                .remove("inclinometer");
            v
        }),
        ("reading-one-axis", {
            let mut v = good.clone();
            v["postures"][0]["inclinometer"] = Value::from(vec![0.001]);
            v
        }),
        ("reading-huge", {
            let mut v = good.clone();
            v["postures"][0]["inclinometer"][0] = Value::from(1.5);
            v
        }),
        ("angle-out-of-range", {
            let mut v = good.clone();
            v["postures"][0]["observations"][0]["angles"][0] = Value::from(7.0);
            v
        }),
        ("normal-not-unit", {
            let mut v = good.clone();
            v["transmitter"]["planes"][0]["normal"][2] = Value::from(-0.6);
            v
        }),
    ] {
        push(name.to_string(), v, None);
    }
    out
}

#[test]
fn no_corruption_of_a_good_dataset_passes_silently() {
    let text = std::fs::read_to_string(data("rig-8-postures.json")).unwrap();
    let good: Value = serde_json::from_str(&text).unwrap();
    let truth = wmps::io::read_truth_file(&data("rig-8-postures.truth.json")).unwrap();
    let e = truth.r_ti.euler_zyx();
    let t = Truth {
        roll: e.roll,
        pitch: e.pitch,
        yaw: e.yaw,
    };
    let dir = std::env::temp_dir().join(format!("wmps-hostile-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();

    // The good dataset itself: accepted by every backend, nothing removed.
    for backend in ["optimal", "linear", "penalty-lm", "constrained"] {
        match run(&dir, "good", &text, backend) {
            Outcome::Accepted(v) => {
                check_accepted("good", backend, &v, &t);
                assert_eq!(v["rejected"].as_array().map_or(0, |r| r.len()), 0);
            }
            o => panic!("good ({backend}): {o:?}"),
        }
    }

    let mut accepted = 0;
    let mut refused = 0;
    let mut model_test_failed = 0;
    let mut corrected = 0;
    let all = cases(&good);
    for (i, (name, text, named)) in all.iter().enumerate() {
        // Every case with the default backend; every fourth with each of the others.
        let backends: &[&str] = if i % 4 == 0 {
            &["optimal", "linear", "penalty-lm", "constrained"]
        } else {
            &["optimal"]
        };
        for backend in backends {
            match run(&dir, name, text, backend) {
                Outcome::Accepted(v) => {
                    accepted += 1;
                    check_accepted(name, backend, &v, &t);
                    let rejected = v["rejected"].as_array().cloned().unwrap_or_default();
                    if !rejected.is_empty() {
                        corrected += 1;
                    }
                    // A gross error big enough to matter must have been named: it was
                    // either removed (and named) or too small to move the result out of
                    // its σ, which check_accepted has just confirmed.
                    if let (Some((kind, n)), false) = (named, rejected.is_empty()) {
                        let r = &rejected[0];
                        assert_eq!(r["kind"], *kind, "{name} ({backend}): removed {r}");
                        if *kind == "posture" {
                            assert_eq!(r["posture"], n + 1, "{name} ({backend}): removed {r}");
                        }
                    }
                }
                Outcome::Refused { status, line } => {
                    refused += 1;
                    model_test_failed += usize::from(status == 3);
                    assert!(!line.is_empty());
                }
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    eprintln!(
        "{} corruptions: {accepted} runs accepted within σ ({corrected} after removing a named gross error), {refused} refused ({model_test_failed} of them with status 3, a failed model test)",
        all.len()
    );
    // The runs are deterministic: the counts the README gives (231 accepted, 143 of them
    // after a removal, 46 refused) may move with a better estimator, but not collapse.
    assert!(
        accepted >= 200 && corrected >= 120 && refused >= 30,
        "counts changed"
    );
}

/// Every leaf of `v` (numbers, strings, booleans, nulls) and every array, by its path.
fn paths(
    v: &Value,
    here: &mut Vec<PathStep>,
    leaves: &mut Vec<Vec<PathStep>>,
    arrays: &mut Vec<Vec<PathStep>>,
) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                here.push(PathStep::Key(k.clone()));
                paths(x, here, leaves, arrays);
                here.pop();
            }
        }
        Value::Array(a) => {
            arrays.push(here.clone());
            for (i, x) in a.iter().enumerate() {
                here.push(PathStep::Index(i));
                paths(x, here, leaves, arrays);
                here.pop();
            }
        }
        _ => leaves.push(here.clone()),
    }
}

#[derive(Debug, Clone)]
enum PathStep {
    Key(String),
    Index(usize),
}

fn at<'a>(v: &'a mut Value, path: &[PathStep]) -> &'a mut Value {
    path.iter().fold(v, |v, s| match s {
        PathStep::Key(k) => &mut v[k.as_str()],
        PathStep::Index(i) => &mut v[*i],
    })
}

/// Feeds `text` to every JSON reader of the crate; a panic fails the test, naming the
/// case. Refusals and acceptances are both fine here (the CLI test above checks what
/// an accepted dataset yields).
fn read_everything(case: &str, text: &str) {
    use wmps::compensation::ReferenceState;
    use wmps::io::*;
    use wmps::sensors::{Accelerometer, AccelerometerReading, Inclinometer, TiltReading};
    let run = std::panic::catch_unwind(|| {
        let _ = read_dataset(text);
        let _ = read_any_dataset(text);
        let _ = read_truth(text);
        let _ = read_calibration(text);
        let _ = read_reference(text);
        let _ = read_reference_for(text, &Accelerometer::default());
        let _ = read_reference_for(text, &Inclinometer::new(1.5, 1e-5));
        let _ = read_sensor_reference(text);
        let _ = StoredCalibration::from_json(text);
        let _ = ReferenceState::<TiltReading>::from_json_of(text);
        let _ = ReferenceState::<AccelerometerReading>::from_json_of(text);
    });
    assert!(run.is_ok(), "a reader panicked on {case}");
}

/// The readers themselves (`wmps::io`), without the calibration behind them: every leaf
/// of every kind of file replaced by a hostile value (the extremes of f64, a
/// subnormal, zero, a wrong type), every array one entry short and one long, and the
/// text cut short at many places. No reader may panic.
#[test]
fn no_reader_panics_on_a_hostile_file() {
    use wmps::compensation::ReferenceState;
    use wmps::frames::Rotation;
    use wmps::nalgebra::Vector3;
    use wmps::sensors::{AccelerometerReading, TiltReading};
    let dataset = std::fs::read_to_string(data("rig-8-postures.json")).unwrap();
    let truth = std::fs::read_to_string(data("rig-8-postures.truth.json")).unwrap();
    let any = wmps::io::write_any_dataset(
        &wmps::io::read_any_dataset(
            &std::fs::read_to_string(data("simulate-6-postures-seed-7.json")).unwrap(),
        )
        .unwrap(),
    );
    let reference = ReferenceState {
        rotation: Rotation::rz(0.3),
        reading: TiltReading::new(1e-4, -2e-4),
        translation: Some(Vector3::new(1.0, 2.0, 3.0)),
    };
    let acc_reference = ReferenceState {
        rotation: Rotation::rz(0.3),
        reading: AccelerometerReading::new(0.01, -0.02, 0.9997),
        translation: None,
    };
    let texts = [
        ("dataset", dataset),
        ("truth", truth),
        ("any dataset", any),
        ("reference", wmps::io::write_reference(&reference)),
        (
            "accelerometer reference",
            wmps::io::write_reference(&acc_reference),
        ),
        ("stored reference", reference.to_json()),
        ("stored accelerometer reference", acc_reference.to_json()),
    ];
    let hostile = [
        serde_json::json!(1e308),
        serde_json::json!(-1e308),
        serde_json::json!(5e-324),
        serde_json::json!(0.0),
        serde_json::json!(-1),
        serde_json::json!(u64::MAX),
        serde_json::json!(null),
        serde_json::json!("x"),
        serde_json::json!([]),
        serde_json::json!({}),
    ];
    for (name, text) in &texts {
        read_everything(name, text);
        let good: Value = serde_json::from_str(text).unwrap();
        let (mut leaves, mut arrays) = (Vec::new(), Vec::new());
        paths(&good, &mut Vec::new(), &mut leaves, &mut arrays);
        assert!(!leaves.is_empty(), "{name}");
        for path in &leaves {
            for h in &hostile {
                let mut v = good.clone();
                *at(&mut v, path) = h.clone();
                read_everything(&format!("{name}: {path:?} = {h}"), &v.to_string());
            }
        }
        for path in &arrays {
            let mut short = good.clone();
            if let Some(a) = at(&mut short, path).as_array_mut() {
                a.pop();
            }
            read_everything(&format!("{name}: {path:?} one short"), &short.to_string());
            let mut long = good.clone();
            if let Some(a) = at(&mut long, path).as_array_mut() {
                let extra = a.last().cloned().unwrap_or(Value::Null);
                a.push(extra);
            }
            read_everything(&format!("{name}: {path:?} one long"), &long.to_string());
        }
        let step = (text.len() / 200).max(1);
        for cut in (0..text.len()).step_by(step) {
            if text.is_char_boundary(cut) {
                read_everything(&format!("{name} cut at byte {cut}"), &text[..cut]);
            }
        }
    }
}

/// The readings stream of `wmps compensate`: hostile rows (extreme, non-finite and
/// malformed numbers, too few and too many fields, bytes that are not UTF-8, an endless
/// line) are fault rows, never a panic, for both sensors.
#[test]
fn no_hostile_readings_row_panics() {
    use wmps::compensation::*;
    use wmps::frames::{Rotation, H, I, T};
    use wmps::io::{compensate_stream, readings_header};
    use wmps::sensors::{Accelerometer, Inclinometer, TiltSensorModel};
    fn stream<S: TiltSensorModel + Clone>(sensor: S, rows: &[Vec<u8>]) {
        let r_ti: Rotation<T, I> = Rotation::from_euler_zyx(0.002, -0.001, 1.2);
        let r_ht: Rotation<H, T> = Rotation::rz(0.4);
        let reading = sensor.predict(&(r_ti * r_ht)).unwrap();
        let reference = ReferenceState {
            rotation: r_ht,
            reading,
            translation: None,
        };
        let options = CompensatorOptions::with_sensor(sensor);
        let c = Compensator::with_sensor(r_ti, None, reference, options).unwrap();
        let mut m = Monitor::new(c, MonitorSettings::default()).unwrap();
        let mut input = format!("{}\n", readings_header::<S::Reading>()).into_bytes();
        for r in rows {
            input.extend_from_slice(r);
            input.push(b'\n');
        }
        let mut out = Vec::new();
        let run = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            compensate_stream(&mut m, &input[..], &mut out)
        }));
        let summary = run.expect("compensate_stream panicked").unwrap();
        assert!(summary.faults > 0);
    }
    let mut rows: Vec<Vec<u8>> = Vec::new();
    for v in [
        "1e308", "-1e308", "5e-324", "1e999", "nan", "NaN", "inf", "-inf", "-0", "0x1", "", " ",
        "1,2", "١",
    ] {
        rows.push(format!("{v},0,0").into_bytes());
        rows.push(format!("0.5,{v},0").into_bytes());
        rows.push(format!("0.6,0,{v}").into_bytes());
        rows.push(format!("0.7,0,0,{v}").into_bytes());
        rows.push(format!("0.8,{v},0,1").into_bytes());
    }
    rows.push(vec![0xff, b',', 0xfe, b',', b'0']);
    rows.push(b"0.9".to_vec());
    rows.push(b",,,,,,,,,,,,,,,,,,,,,,,,,,".to_vec());
    rows.push(vec![b'1'; 100_000]);
    stream(Inclinometer::default(), &rows);
    stream(Accelerometer::default(), &rows);
}
