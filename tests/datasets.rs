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
        let err = rep.rotation.angle_to(&truth.rotation);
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
        let t = truth.rotation.euler_zyx();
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
