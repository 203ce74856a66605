//! The file formats of INTERFACE.md through the public API only.

use std::path::PathBuf;
use wmps::calibration::CalibrationDataset;
use wmps::compensation::ReferenceState;
use wmps::frames::{Rotation, H, I, T};
use wmps::io::{
    read_calibration, read_dataset, read_dataset_file, read_reference, read_truth, read_truth_file,
    write_dataset, write_reference, write_truth, IoError,
};
use wmps::sensors::TiltReading;

const SETS: [(&str, usize, bool); 3] = [
    ("rig-8-postures", 8, true),
    ("rig-12-postures-no-mech", 12, false),
    ("rig-6-postures-noise-free", 6, true),
];

fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

fn text(name: &str) -> String {
    std::fs::read_to_string(data(name)).expect("test data present")
}

#[test]
fn reads_the_example_datasets_and_truths() {
    for (name, n, mech) in SETS {
        let d = read_dataset_file(&data(&format!("{name}.json"))).unwrap();
        assert_eq!(d.postures.len(), n, "{name}");
        assert_eq!(d.targets.len(), 10, "{name}");
        assert_eq!(d.mechanical_adjustment.is_some(), mech, "{name}");
        assert!(d.postures.iter().all(|p| p.observations.len() == 10));
        assert_eq!(d.target_index("P01"), Some(0));
        // The noise model is read, not defaulted: σ_θ = 2.6″/3 in the file.
        assert!((d.noise.scan_angle - 4.201718569615978e-06).abs() < 1e-20);
        let truth = read_truth_file(&data(&format!("{name}.truth.json"))).unwrap();
        assert_eq!(truth.postures.len(), n);
        // The truth's R_TI maps u_T of each posture near to its reading's u_I: the
        // files share MODEL.md's conventions.
        for (p, pose) in d.postures.iter().zip(&truth.postures) {
            let u_i = truth.r_ti.matrix() * pose.rotation.z_image();
            let (sa, sb) = (p.inclinometer.alpha.sin(), p.inclinometer.beta.sin());
            assert!(
                (u_i.x - sa).abs() < 1e-4 && (u_i.y - sb).abs() < 1e-4,
                "{name}"
            );
        }
    }
}

#[test]
fn round_trip_is_exact() {
    for (name, _, _) in SETS {
        let d = read_dataset(&text(&format!("{name}.json"))).unwrap();
        let w = write_dataset(&d);
        let back = read_dataset(&w).unwrap();
        assert_eq!(back, d, "{name}");
        assert_eq!(write_dataset(&back), w, "{name}");
        let t = read_truth(&text(&format!("{name}.truth.json"))).unwrap();
        let tw = write_truth(&t);
        assert_eq!(read_truth(&tw).unwrap(), t);
    }
}

#[test]
fn round_trip_of_awkward_numbers_and_misses() {
    let mut d: CalibrationDataset = read_dataset(&text("rig-8-postures.json")).unwrap();
    d.postures[0].observations[3].angles = [None, Some(0.0)];
    d.postures[1].observations[0].angles = [Some(std::f64::consts::TAU - 1e-15), None];
    d.postures[2].inclinometer = TiltReading::new(-0.0, 1.0e-300);
    d.targets[4].position = wmps::frames::Point::new(0.1 + 0.2, -1e-310, 123456789.12345679);
    d.mechanical_adjustment = None;
    let back = read_dataset(&write_dataset(&d)).unwrap();
    assert_eq!(back, d);
    assert!(back.postures[2].inclinometer.alpha.is_sign_negative());
}

#[test]
fn reference_and_calibration_readers() {
    let r: Rotation<H, T> = Rotation::from_euler_zyx(0.01, -0.02, 1.0);
    let reference = ReferenceState {
        rotation: r,
        reading: TiltReading::new(1e-4, -3e-4),
        translation: Some(nalgebra::Vector3::new(0.1, -0.2, 0.3)),
    };
    assert_eq!(
        read_reference(&write_reference(&reference)).unwrap(),
        reference
    );
    let plain = r#"{ "rotation": [[1,0,0],[0,1,0],[0,0,1]], "inclinometer": [0.001, 0.002] }"#;
    let p = read_reference(plain).unwrap();
    assert_eq!(p.translation, None);
    // calibrate's output: only `rotation` is needed, the rest ignored.
    let cal = r#"{ "backend": "optimal", "rotation": [[1,0,0],[0,1,0],[0,0,1]], "roll": 0,
                   "sigma": null, "postures": [], "anything": {"else": 1} }"#;
    let c = read_calibration(cal).unwrap();
    assert_eq!(c.rotation, Rotation::<T, I>::identity());
    assert!(c.covariance.is_none());
    for (bad, frag) in [
        (
            r#"{ "backend": "x" }"#,
            "calibration: missing key \"rotation\"",
        ),
        (
            r#"{ "rotation": [[1,0,0],[0,1,0],[0,0,2]] }"#,
            "calibration rotation: not a rotation",
        ),
        (
            r#"{ "rotation": [[1,0,0],[0,1,0]] }"#,
            "calibration rotation: invalid length 2",
        ),
        (
            r#"{ "rotation": [[1,0,0],[0,1,0],[0,0,1]], "covariance": [[1,2,0],[0,1,0],[0,0,1]] }"#,
            "calibration covariance: not symmetric",
        ),
        (
            "{ \"rotation\": ",
            "calibration: JSON syntax error at line 1, column 14",
        ),
    ] {
        let e = read_calibration(bad).unwrap_err().to_string();
        assert!(e.contains(frag), "{bad}\n  gave: {e}\n  want: {frag}");
    }
    for (bad, frag) in [
        (
            r#"{ "rotation": [[1,0,0],[0,1,0],[0,0,1]] }"#,
            "reference: missing key \"inclinometer\"",
        ),
        (
            r#"{ "rotation": [[1,0,0],[0,1,0],[0,0,1]], "inclinometer": [0.5, 0] }"#,
            "reference inclinometer: inclinometer reading: alpha",
        ),
        (
            r#"{ "rotation": [[1,0,0],[0,1,0],[0,0,1]], "inclinometer": ["a", 0] }"#,
            "reference inclinometer: invalid type: string \"a\", expected a number",
        ),
    ] {
        let e = read_reference(bad).unwrap_err().to_string();
        assert!(e.contains(frag), "{bad}\n  gave: {e}\n  want: {frag}");
    }
}

/// Edits the parsed JSON of the 8-posture dataset and returns the reader's message.
fn refused(edit: impl FnOnce(&mut serde_json::Value)) -> String {
    let mut v: serde_json::Value = serde_json::from_str(&text("rig-8-postures.json")).unwrap();
    edit(&mut v);
    let s = serde_json::to_string_pretty(&v).unwrap();
    match read_dataset(&s) {
        Ok(_) => panic!("accepted a malformed dataset"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn malformed_datasets_are_refused_naming_item_and_reason() {
    use serde_json::json;
    type Edit = Box<dyn FnOnce(&mut serde_json::Value)>;
    let cases: Vec<(Edit, &str)> = vec![
        (
            Box::new(|v| v["postures"][2]["observations"][1]["target"] = json!("P11")),
            "posture 3, observation 2: unknown target \"P11\"",
        ),
        (
            Box::new(|v| v["targets"][6]["position"][1] = json!(null)),
            "target \"P07\": position is not finite",
        ),
        (
            Box::new(|v| v["transmitter"]["planes"][1]["normal"] = json!([0.9, 0.0, 0.5])),
            "transmitter plane 2: normal has length",
        ),
        (
            Box::new(|v| v["transmitter"]["planes"][0]["fan"] = json!([0.0, 1.0, 0.0])),
            "transmitter plane 1: fan direction is not in the plane",
        ),
        (
            Box::new(|v| v["transmitter"]["planes"][0]["normal"] = json!([0.0, 0.0, 1.0])),
            "transmitter plane 1: normal is parallel to the spin axis",
        ),
        (
            Box::new(|v| {
                v["transmitter"]["planes"]
                    .as_array_mut()
                    .unwrap()
                    .pop()
                    .map(|_| ())
                    .unwrap()
            }),
            "transmitter: 1 planes given, exactly 2 needed",
        ),
        (
            Box::new(|v| v["targets"][6]["position"][2] = json!("high")),
            "target \"P07\": invalid type: string \"high\", expected a number",
        ),
        (
            Box::new(|v| v["targets"][4]["id"] = json!("P02")),
            "target 5: duplicate id \"P02\" (also target 2)",
        ),
        (
            Box::new(|v| v["targets"][0]["id"] = json!("")),
            "target 1: empty id",
        ),
        (
            Box::new(|v| v["postures"][0]["observations"][2]["angles"][0] = json!(6.3)),
            "posture 1, observation 3: angle of fan 1 is 6.3 rad, outside [0, 2π)",
        ),
        (
            Box::new(|v| v["postures"][0]["observations"][2]["angles"][1] = json!(-0.1)),
            "posture 1, observation 3: angle of fan 2 is -0.1 rad, outside [0, 2π)",
        ),
        (
            Box::new(|v| v["postures"][0]["observations"][2]["angles"] = json!([1.0])),
            "posture 1, observation 3: invalid length 1",
        ),
        (
            Box::new(|v| v["postures"][0]["observations"][2]["angles"][1] = json!("1.0")),
            "posture 1, observation 3: invalid type: string \"1.0\", expected a number",
        ),
        (
            Box::new(|v| v["postures"][1]["observations"][4]["target"] = json!("P01")),
            "posture 2, observation 5: target \"P01\" already observed (observation 1)",
        ),
        (
            Box::new(|v| v["postures"][3]["inclinometer"] = json!([0.2, 0.0])),
            "posture 4: inclinometer reading: alpha = 2.000000e-1 rad is outside the range",
        ),
        (
            Box::new(|v| v["postures"][3]["inclinometer"] = json!([0.0, "x"])),
            "posture 4, inclinometer: invalid type: string \"x\", expected a number",
        ),
        (
            Box::new(|v| {
                v["postures"][3]
                    .as_object_mut()
                    .unwrap()
                    .remove("inclinometer");
            }),
            "posture 4: missing key \"inclinometer\"",
        ),
        (
            Box::new(|v| {
                v["postures"][5]["observations"][0]
                    .as_object_mut()
                    .unwrap()
                    .remove("angles");
            }),
            "posture 6, observation 1: missing key \"angles\"",
        ),
        (
            Box::new(|v| {
                v.as_object_mut().unwrap().remove("targets");
            }),
            "dataset: missing key \"targets\"",
        ),
        (
            Box::new(|v| v["targets"] = json!({})),
            "targets: expected an array",
        ),
        (
            Box::new(|v| v["mechanical_adjustment"] = json!([0.0, 0.3])),
            "mechanical_adjustment: inclinometer reading: beta",
        ),
        (
            Box::new(|v| v["noise"]["scan_angle"] = json!(-1.0)),
            "noise.scan_angle: -1 is not a non-negative finite σ",
        ),
        (
            Box::new(|v| v["noise"]["target"] = json!("big")),
            "noise: invalid type: string \"big\", expected a number",
        ),
        (
            Box::new(|v| *v = json!([1, 2])),
            "dataset: expected a JSON object",
        ),
    ];
    for (edit, frag) in cases {
        let msg = refused(edit);
        assert!(msg.contains(frag), "\n  gave: {msg}\n  want: {frag}");
        assert!(!msg.contains('\n'), "one line: {msg}");
    }
}

#[test]
fn syntax_errors_have_line_and_column_and_extra_keys_are_ignored() {
    let good = text("rig-6-postures-noise-free.json");
    let broken = good.replacen("\"offset\": 0.003,", "\"offset\": 0.003", 1);
    let e = read_dataset(&broken).unwrap_err();
    assert!(matches!(e, IoError::Syntax { line, .. } if line > 1), "{e}");
    assert!(e
        .to_string()
        .starts_with("dataset: JSON syntax error at line"));
    let e = read_dataset("").unwrap_err().to_string();
    assert!(e.contains("line 1, column 0"), "{e}");
    let huge = good.replacen("0.003", "1e999", 1);
    assert!(read_dataset(&huge)
        .unwrap_err()
        .to_string()
        .contains("number out of range"));
    // Unknown keys, at every level, are ignored.
    let extra = good
        .replacen(
            "\"transmitter\": {",
            "\"comment\": \"x\", \"transmitter\": { \"maker\": 7,",
            1,
        )
        .replacen(
            "\"id\": \"P01\",",
            "\"id\": \"P01\", \"colour\": \"red\",",
            1,
        );
    assert_eq!(read_dataset(&extra).unwrap(), read_dataset(&good).unwrap());
    // "model" is a key of the format (INTERFACE.md, "Other models"): a wrong type is
    // refused, naming it.
    let model = good.replacen("\"transmitter\": {", "\"transmitter\": { \"model\": 7,", 1);
    assert_eq!(
        read_dataset(&model).unwrap_err().to_string(),
        "transmitter model: expected a string"
    );
    // noise is optional, and so is each key of it.
    let mut v: serde_json::Value = serde_json::from_str(&good).unwrap();
    v.as_object_mut().unwrap().remove("noise");
    let d = read_dataset(&v.to_string()).unwrap();
    assert_eq!(d.noise, wmps::calibration::NoiseModel::default());
    // A file that does not exist names its path.
    let e = read_dataset_file(&data("nope.json"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("nope.json"), "{e}");
}

#[test]
fn calibration_output_serialises_per_interface() {
    // The output types are non-exhaustive: built from their defaults, field by field.
    let mut posture = wmps::io::PostureOutput::default();
    posture.rotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    posture.translation = [0.1, 0.2, 0.3];
    posture.rms_residual = 1e-6;
    let mut out = wmps::io::CalibrationOutput::default();
    out.backend = "optimal".into();
    out.rotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    out.postures = vec![posture];
    let s = wmps::io::write_calibration_output(&out);
    let v: serde_json::Value = serde_json::from_str(&s).unwrap();
    for k in [
        "backend", "rotation", "roll", "pitch", "yaw", "sigma", "postures",
    ] {
        assert!(v.get(k).is_some(), "{k}");
    }
    assert!(v["sigma"].is_null());
    assert_eq!(v["postures"][0]["rms_residual"], serde_json::json!(1e-6));
    let back: wmps::io::CalibrationOutput = serde_json::from_str(&s).unwrap();
    assert_eq!(back, out);
    assert_eq!(
        read_calibration(&s).unwrap().rotation,
        Rotation::<T, I>::identity()
    );
}

mod round_trip_property {
    use super::*;
    use proptest::prelude::*;
    use wmps::calibration::{NoiseModel, Observation, Posture, Target};
    use wmps::frames::Point;
    use wmps::sensors::{FanPlane, FanTransmitter};

    proptest! {
        /// write → read is exact for arbitrary (valid) datasets, including planes whose
        /// normal the reader re-normalises.
        #[test]
        fn write_read_is_exact(
            zeta in -3.1f64..3.1, tau in 0.1f64..1.2, d in -0.01f64..0.01,
            zeta2 in -3.1f64..3.1, tau2 in -1.2f64..-0.1,
            pos in proptest::collection::vec((-10.0f64..10.0, -10.0f64..10.0, -3.0f64..3.0), 1..6),
            angles in proptest::collection::vec((0.0f64..std::f64::consts::TAU, 0.0f64..std::f64::consts::TAU, any::<bool>()), 1..6),
            tilt in (-0.17f64..0.17, -0.17f64..0.17),
            sigma in 0.0f64..1e-4,
        ) {
            let planes = [FanPlane::typical(zeta, tau, d).unwrap(), FanPlane::typical(zeta2, tau2, -d).unwrap()];
            let targets: Vec<Target> = pos.iter().enumerate()
                .map(|(k, p)| Target { id: format!("T{k}"), position: Point::new(p.0, p.1, p.2) })
                .collect();
            let observations: Vec<Observation> = angles.iter().take(targets.len()).enumerate()
                .map(|(k, a)| Observation { target: k, angles: [Some(a.0), if a.2 { None } else { Some(a.1) }] })
                .collect();
            let d0 = CalibrationDataset {
                transmitter: FanTransmitter::new(planes),
                tilt_sensor: Default::default(),
                targets,
                postures: vec![Posture { observations, inclinometer: TiltReading::new(tilt.0, tilt.1) }],
                mechanical_adjustment: Some(TiltReading::new(tilt.1, -tilt.0)),
                noise: NoiseModel { scan_angle: sigma, ..NoiseModel::default() },
            };
            // A dataset the reader produced round-trips exactly (its normals are already
            // the reader's normalisation of themselves).
            let d1 = read_dataset(&write_dataset(&d0)).unwrap();
            let d2 = read_dataset(&write_dataset(&d1)).unwrap();
            prop_assert_eq!(&d2, &d1);
            // And the first pass changed at most the last bits of the normals.
            for (a, b) in d0.transmitter.fan_planes().iter().zip(d1.transmitter.fan_planes()) {
                prop_assert!((a.normal() - b.normal()).norm() < 1e-15);
            }
        }
    }
}

#[test]
fn calibration_output_from_a_report_and_poses() {
    use nalgebra::{Matrix3, Vector3};
    use wmps::calibration::{calibrate, Backend, CalibrationProblem, NoiseModel, PostureEstimate};
    use wmps::frames::Pose;
    use wmps::sensors::{Inclinometer, TiltSensorModel};
    // A report is built only by a backend: calibrate six exact postures.
    let truth: Rotation<T, I> = Rotation::from_euler_zyx(0.001, -0.002, 1.4);
    let inc = Inclinometer::default();
    let postures = (0..6)
        .map(|k| {
            let d = std::f64::consts::TAU * k as f64 / 6.0;
            let r_ht =
                Rotation::<H, T>::from_axis_angle(&Vector3::new(d.cos(), d.sin(), 0.0), 0.02);
            PostureEstimate {
                r_ht,
                covariance: Matrix3::identity() * 1e-12,
                reading: inc.predict(&(truth * r_ht)).unwrap(),
            }
        })
        .collect();
    let problem = CalibrationProblem::new(postures, None, inc, NoiseModel::default()).unwrap();
    let report = calibrate(&problem, Backend::Optimal.instance().as_ref()).unwrap();
    let (rotation, covariance) = (report.rotation, report.covariance.unwrap());
    let poses = [
        (
            Pose::<H, T>::new(Rotation::rz(0.3), Vector3::new(0.1, 0.2, 0.3)),
            4e-6,
        ),
        (
            Pose::<H, T>::new(Rotation::rx(0.01), Vector3::new(-0.1, 0.0, 1.0)),
            5e-6,
        ),
    ];
    let out = wmps::io::calibration_output(&report, &poses);
    assert_eq!(out.backend, "optimal");
    assert_eq!(out.yaw, report.euler.yaw);
    assert_eq!(out.sigma.unwrap().yaw, report.sigma.unwrap().yaw);
    assert_eq!(out.postures.len(), 2);
    assert_eq!(out.postures[1].rms_residual, 5e-6);
    let text = wmps::io::write_calibration_output(&out);
    // What `compensate --calibration` takes back: the rotation and the covariance, exact.
    let back = read_calibration(&text).unwrap();
    assert_eq!(back.rotation, rotation);
    assert_eq!(back.covariance, Some(covariance));
}

/// The example dataset with the first `"offset"` of plane `plane` (0-based) repeated
/// with another value.
fn with_repeated_offset(plane: usize) -> String {
    let t = text("rig-8-postures.json");
    let mut at = 0;
    for _ in 0..=plane {
        at += t[at..].find("\"offset\"").unwrap() + 1;
    }
    let at = at - 1;
    format!("{}\"offset\": 13.5, {}", &t[..at], &t[at..])
}

#[test]
fn repeated_keys_are_refused_naming_the_object_and_key() {
    // A plane with "offset" twice: serde_json alone would keep the last value.
    let e = read_dataset(&with_repeated_offset(1))
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("transmitter, plane 2: key \"offset\" appears twice (line "),
        "{e}"
    );
    let e = read_dataset(&with_repeated_offset(0))
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("transmitter, plane 1: key \"offset\""), "{e}");
    // Deeper, and at the top level.
    let t = text("rig-8-postures.json");
    let k = t.find("\"target\": \"P03\"").unwrap();
    let obs = format!("{}\"target\": \"P04\", {}", &t[..k], &t[k..]);
    let e = read_dataset(&obs).unwrap_err().to_string();
    assert!(
        e.starts_with("posture 1, observation 3: key \"target\" appears twice"),
        "{e}"
    );
    let top = t.replacen('{', "{ \"postures\": [], ", 1);
    let e = read_dataset(&top).unwrap_err().to_string();
    assert!(
        e.starts_with("dataset: key \"postures\" appears twice"),
        "{e}"
    );
    // The same key in two different objects is fine (every plane has an "offset").
    assert!(read_dataset(&t).is_ok());

    // The truth, the calibration output and the reference state.
    let truth = text("rig-8-postures.truth.json");
    let k = truth.find("\"translation\"").unwrap();
    let bad = format!("{}\"translation\": [0, 0, 0], {}", &truth[..k], &truth[k..]);
    let e = read_truth(&bad).unwrap_err().to_string();
    assert!(
        e.starts_with("truth posture 1: key \"translation\" appears twice"),
        "{e}"
    );
    let cal =
        "{ \"rotation\": [[1,0,0],[0,1,0],[0,0,1]], \"rotation\": [[0,1,0],[1,0,0],[0,0,1]] }";
    let e = read_calibration(cal).unwrap_err().to_string();
    assert!(
        e.starts_with("calibration: key \"rotation\" appears twice"),
        "{e}"
    );
    let reference = "{ \"rotation\": [[1,0,0],[0,1,0],[0,0,1]], \"inclinometer\": [0, 0], \"inclinometer\": [0.001, 0] }";
    let e = read_reference(reference).unwrap_err().to_string();
    assert!(
        e.starts_with("reference: key \"inclinometer\" appears twice"),
        "{e}"
    );
    // The versioned persistence files of the compensation layer.
    let r = ReferenceState {
        rotation: Rotation::<H, T>::rz(0.3),
        reading: TiltReading::new(1e-4, -2e-4),
        translation: None,
    };
    let json = r.to_json();
    assert_eq!(ReferenceState::from_json(&json).unwrap(), r);
    let bad = json.replacen("\"kind\"", "\"version\": 1, \"kind\"", 1);
    let e = ReferenceState::from_json(&bad).unwrap_err().to_string();
    assert!(
        e.starts_with("reference file: top level: key \"version\" appears twice"),
        "{e}"
    );
    let cal = wmps::compensation::StoredCalibration {
        rotation: Rotation::<T, I>::rx(0.001),
        covariance: None,
        metadata: [("a".to_string(), "1".to_string())].into_iter().collect(),
    };
    let json = cal.to_json();
    let bad = json.replacen("\"a\": \"1\"", "\"a\": \"1\", \"a\": \"2\"", 1);
    assert_ne!(bad, json);
    let e = wmps::compensation::StoredCalibration::from_json(&bad)
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("calibration file: metadata: key \"a\" appears twice"),
        "{e}"
    );
}

/// A fresh empty folder.
fn folder(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wmps-io-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn entries(d: &std::path::Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn files_are_written_completely_or_not_at_all() {
    use std::io::Write;
    use wmps::io::{write_dataset_file, write_file_atomic, write_files_atomic, AtomicFile};
    let d = folder("atomic");
    let dataset = read_dataset(&text("rig-8-postures.json")).unwrap();
    // An old file is replaced only by the complete new one.
    let target = d.join("data.json");
    std::fs::write(&target, "old").unwrap();
    let mut f = AtomicFile::create(&target).unwrap();
    f.write_all(b"half of the new").unwrap();
    assert_eq!(std::fs::read_to_string(&target).unwrap(), "old");
    assert_eq!(
        entries(&d).len(),
        2,
        "the temporary file is beside the target"
    );
    drop(f); // an error before the commit: the temporary file goes, the old file stays
    assert_eq!(entries(&d), ["data.json"]);
    assert_eq!(std::fs::read_to_string(&target).unwrap(), "old");
    write_dataset_file(&dataset, &target).unwrap();
    assert_eq!(read_dataset_file(&target).unwrap(), dataset);
    assert_eq!(entries(&d), ["data.json"]);

    // A folder that does not exist: an error naming the file, nothing left.
    let e = write_file_atomic(&d.join("no/such/x.json"), b"x").unwrap_err();
    assert!(matches!(e, IoError::File { .. }));
    assert!(
        e.to_string().contains("x.json") && !e.to_string().contains("Os {"),
        "{e}"
    );

    // Two files all or none: the second cannot be written, so the first is not either.
    let a = d.join("a.json");
    let e = write_files_atomic(&[
        ("--out", &a, b"A"),
        ("--truth", &d.join("missing/b.json"), b"B"),
    ])
    .unwrap_err();
    assert!(e.to_string().contains("b.json"), "{e}");
    assert!(!a.exists());
    // The same file in another spelling is refused before anything is written.
    let other = d.join("sub/../a.json");
    std::fs::create_dir_all(d.join("sub")).unwrap();
    let e = write_files_atomic(&[("--out", &a, b"A"), ("--truth", &other, b"B")]).unwrap_err();
    assert!(matches!(e, IoError::SameFile { .. }));
    assert!(
        e.to_string().contains("--out") && e.to_string().contains("--truth"),
        "{e}"
    );
    assert!(!a.exists());
    write_files_atomic(&[("--out", &a, b"A"), ("--truth", &d.join("b.json"), b"B")]).unwrap();
    assert_eq!(entries(&d), ["a.json", "b.json", "data.json", "sub"]);
    assert!(wmps::io::same_file(&a, &other));
    assert!(!wmps::io::same_file(&a, &d.join("b.json")));
    let _ = std::fs::remove_dir_all(&d);
}
