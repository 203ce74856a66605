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
