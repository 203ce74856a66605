//! The example datasets (made by an independent implementation of MODEL.md) read with
//! the crate's conventions: resection and calibration recover their truth. Public API only.

use std::path::PathBuf;
use wmps::calibration::{calibrate, Backend, CalibrationProblem};
use wmps::io::{read_dataset_file, read_truth_file};
use wmps::sensors::ARCSEC;

fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

#[test]
fn noise_free_dataset_is_recovered_exactly_by_every_backend() {
    let ds = read_dataset_file(&data("rig-6-postures-noise-free.json")).unwrap();
    let truth = read_truth_file(&data("rig-6-postures-noise-free.truth.json")).unwrap();
    let problem = CalibrationProblem::from_dataset(&ds).unwrap();
    for (rep, pose) in problem.resection_reports().iter().zip(&truth.postures) {
        assert!(rep.pose.rotation.angle_to(&pose.rotation) < 1e-9);
        assert!((rep.pose.translation - pose.translation).norm() < 1e-9);
    }
    for b in Backend::ALL {
        let rep = calibrate(&problem, b.instance().as_ref()).unwrap();
        let err = rep.rotation.angle_to(&truth.r_ti);
        assert!(err < 1e-9, "{b}: {err:e} rad");
    }
}

#[test]
fn noisy_datasets_agree_with_their_truth_within_the_reported_sigma() {
    for (name, mech) in [("rig-8-postures", true), ("rig-12-postures-no-mech", false)] {
        let ds = read_dataset_file(&data(&format!("{name}.json"))).unwrap();
        let truth = read_truth_file(&data(&format!("{name}.truth.json"))).unwrap();
        assert_eq!(ds.mechanical_adjustment.is_some(), mech);
        let problem = CalibrationProblem::from_dataset(&ds).unwrap();
        let t = truth.r_ti.euler_zyx();
        for b in Backend::ALL {
            let rep = calibrate(&problem, b.instance().as_ref()).unwrap();
            let s = rep.sigma.unwrap();
            let e = rep.euler;
            // The dataset's H carries a levelled-plane tilt the format gives no σ for
            // (MODEL.md: about 1″), so allow 4σ plus 2″ on roll and pitch.
            for (what, d, sig, extra) in [
                ("roll", wrap(e.roll - t.roll), s.roll, 2.0 * ARCSEC),
                ("pitch", wrap(e.pitch - t.pitch), s.pitch, 2.0 * ARCSEC),
                ("yaw", wrap(e.yaw - t.yaw), s.yaw, 0.0),
            ] {
                assert!(
                    d.abs() <= 4.0 * sig + extra,
                    "{name} {b} {what}: error {:.2}″, σ {:.2}″",
                    d / ARCSEC,
                    sig / ARCSEC
                );
            }
            // data README: roll and pitch about 1″, yaw some tens of arc-seconds
            if b == Backend::Optimal {
                assert!(s.roll < 3.0 * ARCSEC && s.pitch < 3.0 * ARCSEC, "{s:?}");
                assert!(s.yaw > 5.0 * ARCSEC && s.yaw < 200.0 * ARCSEC, "{s:?}");
            }
        }
    }
}

#[test]
fn the_model_test_of_the_example_datasets_passes_and_unseen_targets_cost_nothing() {
    use wmps::calibration::{Target, TestedItem};
    use wmps::frames::Point;
    for name in ["rig-8-postures", "rig-12-postures-no-mech"] {
        let mut ds = read_dataset_file(&data(&format!("{name}.json"))).unwrap();
        let problem = CalibrationProblem::from_dataset(&ds).unwrap();
        let rep = calibrate(&problem, Backend::Optimal.instance().as_ref()).unwrap();
        // the declared noise explains the misfits; no gross error
        assert!(rep.fit.passed, "{name}: {}", rep.fit);
        assert!(rep.rejections.is_empty(), "{name}: {:?}", rep.warnings);
        assert_eq!(rep.posture_tests.len(), ds.postures.len());
        assert_eq!(rep.posture_tests[2].item, TestedItem::Posture(2));
        for t in &rep.posture_tests {
            // every reading checked: an error of a few σ (2″) would be found
            assert!(
                t.mdb[0] < 20.0 * ARCSEC && t.mdb[1] < 20.0 * ARCSEC,
                "{t:?}"
            );
        }
        // 2,000 targets no posture saw: same problem, same result
        let common = problem.common_errors().unwrap().len();
        for k in 0..2000 {
            ds.targets.push(Target {
                id: format!("X{k}"),
                position: Point::new(k as f64, 1.0, 2.0),
            });
        }
        let wide = CalibrationProblem::from_dataset(&ds).unwrap();
        assert_eq!(wide.common_errors().unwrap().len(), common);
        let rep2 = calibrate(&wide, Backend::Optimal.instance().as_ref()).unwrap();
        assert!(rep2.rotation.angle_to(&rep.rotation) < 1e-12);
    }
}

#[test]
fn a_declared_tilt_of_h_enters_the_covariance_and_not_the_fit() {
    // noise.horizontal_frame (INTERFACE.md): the levelled plane's tilt ε, common to every
    // posture. Each u_T,n moves by R_HT,n (ε × e_z) — a shift that turns with the
    // posture's heading, so over varied headings it partly averages out. Reading the key
    // must give exactly `with_horizontal_tilt(σ² I)`, widen roll and pitch, and leave
    // the misfits and the model test alone.
    for name in ["rig-12-postures-no-mech", "rig-8-postures"] {
        let text = std::fs::read_to_string(data(&format!("{name}.json"))).unwrap();
        let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
        let plain = wmps::io::read_dataset(&text).unwrap();
        assert_eq!(plain.noise.horizontal_frame, 0.0);
        v["noise"]["horizontal_frame"] = serde_json::Value::from(ARCSEC);
        let tilted = wmps::io::read_dataset(&v.to_string()).unwrap();
        assert_eq!(tilted.noise.horizontal_frame, ARCSEC);
        let b = Backend::Optimal.instance();
        let p0 = CalibrationProblem::from_dataset(&plain).unwrap();
        let by_hand = p0
            .clone()
            .with_horizontal_tilt(&(wmps::nalgebra::Matrix2::identity() * ARCSEC * ARCSEC))
            .unwrap();
        let r0 = calibrate(&p0, b.as_ref()).unwrap();
        let r1 = calibrate(
            &CalibrationProblem::from_dataset(&tilted).unwrap(),
            b.as_ref(),
        )
        .unwrap();
        let r2 = calibrate(&by_hand, b.as_ref()).unwrap();
        let (s0, s1, s2) = (r0.sigma.unwrap(), r1.sigma.unwrap(), r2.sigma.unwrap());
        assert_eq!(s1, s2, "{name}");
        for (what, a, b) in [("roll", s0.roll, s1.roll), ("pitch", s0.pitch, s1.pitch)] {
            assert!(
                b > a * 1.001 && b < (a * a + ARCSEC * ARCSEC).sqrt(),
                "{name} {what}: σ {:.3}″ → {:.3}″",
                a / ARCSEC,
                b / ARCSEC
            );
        }
        assert!(r1.fit.passed && r0.fit.passed);
        assert!((r1.fit.weighted_sum - r0.fit.weighted_sum).abs() < 0.5 * r0.fit.weighted_sum);
        // Refused when negative, naming the key.
        v["noise"]["horizontal_frame"] = serde_json::Value::from(-1e-6);
        let e = wmps::io::read_dataset(&v.to_string())
            .unwrap_err()
            .to_string();
        assert!(e.contains("noise.horizontal_frame"), "{e}");
    }
}

// ---- Datasets of every model (INTERFACE.md, "Other models") -------------------------

mod models {
    use super::data;
    use serde_json::{json, Value};
    use wmps::calibration::AnyDataset;
    use wmps::io::{
        read_any_dataset, read_dataset, read_dataset_file, write_any_dataset, write_dataset,
        IoError,
    };
    use wmps::sensors::{
        Accelerometer, FanPlane, FanTransmitter, Inclinometer, LighthouseV2, MultiFanTransmitter,
        SweepCalibration, SweepModel, TiltSensorKind, TiltSensorModel, TiltSensorReading,
        TransmitterModel,
    };
    use wmps::sim::{simulate_seeded, RigConfig, SimTiltSensor, SimTransmitter};

    const DEG: f64 = std::f64::consts::PI / 180.0;

    fn station() -> LighthouseV2 {
        LighthouseV2::new([
            SweepCalibration::new(-0.0021, 0.0012, 0.35, 0.0016),
            SweepCalibration::new(0.0017, -0.0008, -0.42, -0.0011),
        ])
        .unwrap()
    }

    fn three_fans() -> MultiFanTransmitter {
        MultiFanTransmitter::new(vec![
            FanPlane::typical(0.0, 30.0 * DEG, 0.003).unwrap(),
            FanPlane::typical(120.0 * DEG, -30.0 * DEG, -0.002).unwrap(),
            FanPlane::typical(240.0 * DEG, 20.0 * DEG, 0.001).unwrap(),
        ])
        .unwrap()
    }

    /// A simulated dataset of these models, as a dataset of any model.
    fn simulated<M, S>(config: RigConfig<M, S>, seed: u64) -> AnyDataset
    where
        M: SimTransmitter + Into<TransmitterModel>,
        S: SimTiltSensor + Into<TiltSensorKind>,
        S::Reading: Into<TiltSensorReading>,
    {
        simulate_seeded(&config.with_postures(5), seed)
            .unwrap()
            .dataset
            .into_any()
    }

    fn every_model() -> Vec<(&'static str, AnyDataset)> {
        vec![
            (
                "fan-plane + inclinometer",
                simulated(RigConfig::default(), 1),
            ),
            (
                "fan-plane + accelerometer",
                simulated(
                    RigConfig::with_models(FanTransmitter::typical(), Accelerometer::default()),
                    2,
                ),
            ),
            (
                "three fans + inclinometer",
                simulated(
                    RigConfig::with_models(three_fans(), Inclinometer::default()),
                    3,
                ),
            ),
            (
                "lighthouse-v2 + inclinometer",
                simulated(RigConfig::lighthouse(station(), Inclinometer::default()), 4),
            ),
            (
                "lighthouse-v2 + accelerometer",
                simulated(
                    RigConfig::lighthouse(station(), Accelerometer::default()),
                    5,
                ),
            ),
        ]
    }

    #[test]
    fn every_model_round_trips_bit_for_bit() {
        for (name, d) in every_model() {
            let text = write_any_dataset(&d);
            let back = read_any_dataset(&text).unwrap_or_else(|e| panic!("{name}: {e}"));
            // Everything but the plane vectors exactly; those the reader stores as the
            // nearest fixed points of the normalisation (≤ 1e-15 away, see
            // write_dataset), after which the round trip is exact.
            assert_eq!(back.postures, d.postures, "{name}");
            assert_eq!(
                back.mechanical_adjustment, d.mechanical_adjustment,
                "{name}"
            );
            assert_eq!(back.targets, d.targets, "{name}");
            assert_eq!(back.noise, d.noise, "{name}");
            assert_eq!(back.tilt_sensor, d.tilt_sensor, "{name}");
            if !name.starts_with("three") {
                assert_eq!(back, d, "{name}");
            }
            let p = nalgebra::Vector3::new(3.0, 0.4, 0.5);
            for m in 0..SweepModel::fan_count(&d.transmitter) {
                let a = SweepModel::scan_angle(&d.transmitter, m, &p).unwrap();
                let b = SweepModel::scan_angle(&back.transmitter, m, &p).unwrap();
                assert!((a - b).abs() < 1e-14, "{name}: fan {m}: {a} vs {b}");
            }
            let again = read_any_dataset(&write_any_dataset(&back)).unwrap();
            assert_eq!(again, back, "{name}");
            assert_eq!(
                write_any_dataset(&again),
                write_any_dataset(&back),
                "{name}"
            );
            let fans = SweepModel::fan_count(&d.transmitter);
            for p in &back.postures {
                for o in &p.observations {
                    assert_eq!(o.angles.len(), fans, "{name}");
                }
            }
        }
    }

    #[test]
    fn model_keys_are_written_for_other_models_only() {
        for (name, d) in every_model() {
            let v: Value = serde_json::from_str(&write_any_dataset(&d)).unwrap();
            let lighthouse = name.starts_with("lighthouse");
            let accelerometer = name.ends_with("accelerometer");
            assert_eq!(
                v["transmitter"].get("model").and_then(Value::as_str),
                lighthouse.then_some("lighthouse-v2"),
                "{name}"
            );
            assert_eq!(
                v["transmitter"].get("sweeps").is_some(),
                lighthouse,
                "{name}"
            );
            assert_eq!(
                v["transmitter"].get("planes").is_some(),
                !lighthouse,
                "{name}"
            );
            assert_eq!(
                v.get("tilt_sensor").map(|t| t["model"].clone()),
                accelerometer.then(|| json!("accelerometer")),
                "{name}"
            );
            let p0 = &v["postures"][0];
            assert_eq!(p0.get("accelerometer").is_some(), accelerometer, "{name}");
            assert_eq!(p0.get("inclinometer").is_some(), !accelerometer, "{name}");
            assert_eq!(
                v["noise"].get("accelerometer").is_some(),
                accelerometer,
                "{name}"
            );
            assert_eq!(
                v["noise"].get("inclinometer").is_some(),
                !accelerometer,
                "{name}"
            );
            let mech = v["mechanical_adjustment"].as_array().unwrap().len();
            assert_eq!(mech, if accelerometer { 3 } else { 2 }, "{name}");
            if name.starts_with("three") {
                assert_eq!(v["transmitter"]["planes"].as_array().unwrap().len(), 3);
                assert_eq!(p0["observations"][0]["angles"].as_array().unwrap().len(), 3);
            }
        }
    }

    #[test]
    fn old_files_read_the_same_by_both_readers() {
        for name in [
            "rig-8-postures.json",
            "rig-12-postures-no-mech.json",
            "rig-6-postures-noise-free.json",
        ] {
            let text = std::fs::read_to_string(data(name)).unwrap();
            let old = read_dataset_file(&data(name)).unwrap();
            let any = read_any_dataset(&text).unwrap();
            assert_eq!(any.transmitter.name(), "fan-plane");
            assert_eq!(any.tilt_sensor.name(), "inclinometer");
            // The same numbers, and written the same way by both writers.
            assert_eq!(write_any_dataset(&any), write_dataset(&old), "{name}");
            assert_eq!(old.clone().into_any().postures, any.postures, "{name}");
            assert_eq!(old.targets, any.targets, "{name}");
            assert_eq!(old.noise, any.noise, "{name}");
        }
    }

    #[test]
    fn the_original_reader_names_the_model_it_does_not_take() {
        let all = every_model();
        let text = |k: usize| write_any_dataset(&all[k].1);
        // Two flat fans and an inclinometer: read by both.
        assert!(read_dataset(&text(0)).is_ok());
        for (k, frag) in [
            (
                1,
                "tilt_sensor: model \"accelerometer\" is not the original format",
            ),
            (2, "transmitter: 3 planes given, exactly 2 needed"),
            (
                3,
                "transmitter: model \"lighthouse-v2\" is not the original format",
            ),
            (
                4,
                "transmitter: model \"lighthouse-v2\" is not the original format",
            ),
        ] {
            let e = read_dataset(&text(k)).unwrap_err().to_string();
            assert!(e.starts_with(frag), "{}: {e}", all[k].0);
            assert!(e.contains("read_any_dataset") || k == 2, "{e}");
            assert!(!e.contains('\n'), "{e}");
        }
    }

    /// Edits the JSON of dataset `k` of [`every_model`] and returns the general reader's
    /// message.
    fn refused(k: usize, edit: impl FnOnce(&mut Value)) -> String {
        let d = &every_model()[k].1;
        let mut v: Value = serde_json::from_str(&write_any_dataset(d)).unwrap();
        edit(&mut v);
        match read_any_dataset(&serde_json::to_string_pretty(&v).unwrap()) {
            Ok(_) => panic!("accepted a malformed dataset: {v}"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn corrupt_datasets_of_other_models_are_refused_naming_item_and_reason() {
        type Edit = Box<dyn FnOnce(&mut Value)>;
        let (lh_acc, fan_acc, three, lh_inc) = (4, 1, 2, 3);
        let cases: Vec<(usize, Edit, &str)> = vec![
            (
                lh_acc,
                Box::new(|v| v["transmitter"]["sweeps"][1]["curve"] = json!(0.01)),
                "transmitter: sweep 2: calibration parameter curve = 1.000000e-2 is not modelled",
            ),
            (
                lh_acc,
                Box::new(|v| v["transmitter"]["sweeps"][0]["ogeemag"] = json!(-0.2)),
                "transmitter: sweep 1: calibration parameter ogeemag = -2.000000e-1 is not modelled",
            ),
            (
                lh_acc,
                Box::new(|v| {
                    v["transmitter"]["sweeps"].as_array_mut().unwrap().push(json!({}))
                }),
                "transmitter: Lighthouse v2 sweeps: a base station has 2 sweeps, 3 given",
            ),
            (
                lh_acc,
                Box::new(|v| v["transmitter"]["sweeps"][0]["phase"] = json!("x")),
                "transmitter sweep 1: invalid type: string \"x\", expected",
            ),
            (
                lh_acc,
                Box::new(|v| {
                    v["transmitter"].as_object_mut().unwrap().remove("sweeps");
                }),
                "transmitter: missing key \"sweeps\" (model \"lighthouse-v2\")",
            ),
            (
                lh_acc,
                Box::new(|v| v["transmitter"]["model"] = json!("lighthouse-v3")),
                "transmitter: unknown model \"lighthouse-v3\"",
            ),
            (
                lh_acc,
                Box::new(|v| v["tilt_sensor"]["model"] = json!("gyro")),
                "tilt_sensor: unknown model \"gyro\"",
            ),
            (
                lh_acc,
                Box::new(|v| v["postures"][2]["accelerometer"] = json!([0.0, 0.0, 1.2])),
                "posture 3: accelerometer",
            ),
            (
                fan_acc,
                Box::new(|v| v["postures"][1]["accelerometer"] = json!([0.0, 0.0, 0.5])),
                "posture 2: accelerometer",
            ),
            (
                fan_acc,
                Box::new(|v| v["postures"][0]["accelerometer"] = json!([0.0, 1.0])),
                "posture 1, accelerometer: invalid length 2",
            ),
            (
                fan_acc,
                Box::new(|v| v["postures"][0]["accelerometer"] = json!([0.0, "g", 1.0])),
                "posture 1, accelerometer: invalid type: string \"g\", expected a number",
            ),
            (
                fan_acc,
                Box::new(|v| {
                    v["postures"][3].as_object_mut().unwrap().remove("accelerometer");
                }),
                "posture 4: missing key \"accelerometer\"",
            ),
            (
                fan_acc,
                Box::new(|v| v["mechanical_adjustment"] = json!([0.0, 0.0])),
                "mechanical_adjustment: invalid length 2, expected 3 (accelerometer reading)",
            ),
            (
                fan_acc,
                Box::new(|v| v["mechanical_adjustment"] = json!([0.0, 0.0, 1.3])),
                "mechanical_adjustment: accelerometer",
            ),
            (
                fan_acc,
                Box::new(|v| v["noise"]["accelerometer"] = json!(-1e-4)),
                "noise.accelerometer: -0.0001 is not a positive finite σ (g)",
            ),
            (
                fan_acc,
                Box::new(|v| v["noise"]["accelerometer"] = json!(0.0)),
                "noise.accelerometer: 0 is not a positive finite σ (g)",
            ),
            (
                lh_inc,
                Box::new(|v| v["noise"]["accelerometer"] = json!(1e-4)),
                "noise.accelerometer: given, but the tilt sensor is an inclinometer",
            ),
            (
                three,
                Box::new(|v| v["postures"][1]["observations"][4]["angles"] = json!([1.0, 2.0])),
                "posture 2, observation 5: invalid length 2, expected 3 angles (one per fan)",
            ),
            (
                three,
                Box::new(|v| v["postures"][0]["observations"][0]["angles"][2] = json!(7.0)),
                "posture 1, observation 1: angle of fan 3 is 7 rad, outside [0, 2π)",
            ),
            (
                three,
                Box::new(|v| v["transmitter"]["planes"][2]["normal"] = json!([0.0, 0.0, 1.0])),
                "transmitter plane 3: normal is parallel to the spin axis",
            ),
            (
                three,
                Box::new(|v| v["transmitter"]["planes"] = json!([])),
                "transmitter: 0 planes given, at least 1 needed",
            ),
            (
                lh_inc,
                Box::new(|v| v["postures"][0]["observations"][0]["target"] = json!("Q1")),
                "posture 1, observation 1: unknown target \"Q1\"",
            ),
        ];
        for (k, edit, frag) in cases {
            let msg = refused(k, edit);
            assert!(msg.contains(frag), "\n  gave: {msg}\n  want: {frag}");
            assert!(!msg.contains('\n'), "one line: {msg}");
        }
    }

    #[test]
    fn repeated_keys_in_the_new_objects_are_refused() {
        let d = &every_model()[4].1;
        let text = write_any_dataset(d);
        for (key, object) in [
            ("\"phase\"", "transmitter, sweep 1"),
            ("\"model\"", "tilt_sensor"),
        ] {
            let at = match object {
                "tilt_sensor" => {
                    text.find("\"tilt_sensor\"").unwrap()
                        + text[text.find("\"tilt_sensor\"").unwrap()..]
                            .find(key)
                            .unwrap()
                }
                _ => text.find(key).unwrap(),
            };
            let bad = format!("{}{key}: 0, {}", &text[..at], &text[at..]);
            let e: IoError = read_any_dataset(&bad).unwrap_err();
            let e = e.to_string();
            assert!(
                e.starts_with(&format!("{object}: key {key} appears twice")),
                "{e}"
            );
        }
    }

    #[test]
    fn a_dataset_of_every_model_reads_its_sensor_noise() {
        let d = &every_model()[1].1;
        let mut v: Value = serde_json::from_str(&write_any_dataset(d)).unwrap();
        v["noise"]["accelerometer"] = json!(3e-4);
        v["noise"]
            .as_object_mut()
            .unwrap()
            .remove("mechanical_adjustment");
        let back = read_any_dataset(&v.to_string()).unwrap();
        match back.tilt_sensor {
            TiltSensorKind::Accelerometer(a) => assert_eq!(a.sigma, [3e-4; 3]),
            other => panic!("{other:?}"),
        }
        // The adjustment's σ defaults to the accelerometer's (in g, not 2″).
        assert_eq!(back.noise.mechanical_adjustment, 3e-4);
        let c = back.tilt_sensor.reading_covariance()[(2, 2)];
        assert!((c - 9e-8).abs() < 1e-20, "{c}");
        let s = SweepModel::scan_angle_sigma(&back.transmitter);
        assert_eq!(s, back.noise.scan_angle);
    }
}
