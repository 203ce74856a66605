//! The typed reasons of `CalibrationError::{BadSetting, BadPosture}` (issue 11): each
//! check of the calibration layer, triggered through the public API, gives the
//! [`Invalid`] variant a caller can match on, and its message names the item (the
//! setting, the posture) and the reason — the same one-line sentence the command line
//! prints.

use nalgebra::{DMatrix, Matrix2, Matrix3, Vector3};
use wmps::calibration::{
    influence_covariance, report_from_estimate, CalibrationBackend, CalibrationError,
    CalibrationProblem, CommonErrors, Constrained, NoiseModel, Optimal, PenaltyLm, PostureEstimate,
};
use wmps::frames::{Rotation, H, I, T};
use wmps::quality::TestOptions;
use wmps::sensors::{Inclinometer, TiltSensorModel, ARCSEC};
use wmps::{Invalid, Termination};

fn truth() -> Rotation<T, I> {
    Rotation::from_euler_zyx(0.004, -0.003, 1.2)
}

/// Six noise-free postures tilted 1° in six directions, with the mechanical adjustment.
fn postures() -> Vec<PostureEstimate> {
    let inc = Inclinometer::default();
    (0..6)
        .map(|n| {
            let dir = std::f64::consts::TAU * n as f64 / 6.0;
            let axis = Vector3::new(dir.cos(), dir.sin(), 0.0);
            let r_ht = Rotation::<H, T>::from_axis_angle(&axis, 1f64.to_radians())
                * Rotation::<H, H>::rz(0.7 * n as f64);
            PostureEstimate {
                r_ht,
                covariance: Matrix3::identity() * (0.5 * ARCSEC).powi(2),
                reading: inc.predict(&(truth() * r_ht)).unwrap(),
            }
        })
        .collect()
}

fn problem() -> CalibrationProblem {
    let inc = Inclinometer::default();
    let mech = inc.reading_from_up(&truth().z_image()).unwrap();
    CalibrationProblem::new(postures(), Some(mech), inc, NoiseModel::default()).unwrap()
}

/// The setting's name and reason, and the message built from them.
fn setting(e: CalibrationError) -> (&'static str, Invalid, String) {
    let message = e.to_string();
    match e {
        CalibrationError::BadSetting { item, reason } => {
            assert_eq!(message, format!("calibration setting {item}: {reason}"));
            (item, reason, message)
        }
        other => panic!("not a bad setting: {other:?}"),
    }
}

/// The posture (0-based) and reason, and the message built from them.
fn posture(e: CalibrationError) -> (usize, Invalid, String) {
    let message = e.to_string();
    match e {
        CalibrationError::BadPosture { posture, reason } => {
            assert_eq!(message, format!("posture {}: {reason}", posture + 1));
            (posture, reason, message)
        }
        other => panic!("not a bad posture: {other:?}"),
    }
}

#[test]
fn bad_settings_name_the_item_and_the_typed_reason() {
    let p = problem();

    let mut tests = TestOptions::default();
    tests.power = 1.5;
    let (item, reason, msg) = setting(p.clone().with_tests(tests).unwrap_err());
    assert_eq!(item, "tests.power");
    assert_eq!(reason, Invalid::NotProbability { value: 1.5 });
    assert_eq!(
        msg,
        "calibration setting tests.power: 1.5 is not a probability in (0, 1)"
    );

    let (item, reason, msg) = setting(p.without_posture(6).unwrap_err());
    assert_eq!(item, "posture");
    assert!(matches!(
        reason,
        Invalid::NoSuchItem {
            index: 7,
            count: 6,
            ..
        }
    ));
    assert_eq!(
        msg,
        "calibration setting posture: 7 is not one of the 6 postures"
    );

    let (item, reason, msg) = setting(p.reordered(&[0, 1, 2, 3, 4, 4]).unwrap_err());
    assert_eq!(item, "order");
    assert!(matches!(reason, Invalid::NotPermutation { .. }));
    assert_eq!(
        msg,
        "calibration setting order: not a permutation of the postures"
    );

    let noise = NoiseModel {
        target: -1.0,
        ..NoiseModel::default()
    };
    let (_, reason, msg) = setting(
        CalibrationProblem::new(postures(), None, Inclinometer::default(), noise).unwrap_err(),
    );
    assert_eq!(reason, Invalid::NotSigma { value: -1.0 });
    assert!(
        msg.ends_with(": -1 is not a non-negative finite σ"),
        "{msg}"
    );

    let lm = PenaltyLm {
        orthonormality_penalty: -2.0,
        ..PenaltyLm::default()
    };
    let (_, reason, msg) = setting(lm.solve(&p).unwrap_err());
    assert!(matches!(
        reason,
        Invalid::NotPositiveFinite { value, .. } if value == -2.0
    ));
    assert!(
        msg.ends_with(": -2 is not a positive finite penalty factor"),
        "{msg}"
    );

    let opt = Optimal {
        variance_floor: 0.0,
        ..Optimal::default()
    };
    let (item, reason, msg) = setting(opt.solve(&p).unwrap_err());
    assert_eq!(item, "optimal");
    assert!(matches!(reason, Invalid::Required(_)));
    assert_eq!(
        msg,
        "calibration setting optimal: variance_floor and step_tolerance must be positive"
    );

    let c = Constrained {
        solver_tolerance: 2.0,
        ..Constrained::default()
    };
    let (item, reason, msg) = setting(c.solve(&p).unwrap_err());
    assert_eq!(item, "constrained.solver_tolerance");
    assert!(matches!(reason, Invalid::Required(_)));
    assert_eq!(
        msg,
        "calibration setting constrained.solver_tolerance: must lie in (0, 1)"
    );
}

#[test]
fn common_errors_and_backend_helpers_give_typed_reasons() {
    let p = problem();
    let sens = vec![DMatrix::<f64>::zeros(3, 2); 6];

    let (item, reason, msg) =
        setting(CommonErrors::new(DMatrix::zeros(2, 3), sens.clone()).unwrap_err());
    assert_eq!(item, "common errors");
    assert!(matches!(
        reason,
        Invalid::NotSquare {
            rows: 2,
            cols: 3,
            ..
        }
    ));
    assert_eq!(
        msg,
        "calibration setting common errors: covariance is 2×3, not square"
    );

    let asym = DMatrix::from_row_slice(2, 2, &[1.0, 0.5, 0.0, 1.0]);
    let (_, reason, msg) = setting(CommonErrors::new(asym, sens.clone()).unwrap_err());
    assert!(matches!(reason, Invalid::NotSymmetric { asymmetry, .. } if asymmetry == 0.5));
    assert_eq!(
        msg,
        "calibration setting common errors: covariance is not symmetric (asymmetry 5.000e-1)"
    );

    let indefinite = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
    let (_, reason, _) = setting(CommonErrors::new(indefinite, sens.clone()).unwrap_err());
    assert!(matches!(reason, Invalid::NotPositiveSemidefinite { .. }));

    let (_, reason, msg) = setting(CommonErrors::independent(&[1.0, -3.0], sens).unwrap_err());
    assert!(matches!(
        reason,
        Invalid::NotSigmaOf { index: 2, value, .. } if value == -3.0
    ));
    assert_eq!(
        msg,
        "calibration setting common errors: σ of parameter 2 is -3, not a non-negative finite σ"
    );

    // a sensitivity of the wrong shape names its posture
    let mut bad = vec![DMatrix::<f64>::zeros(3, 2); 6];
    bad[3] = DMatrix::zeros(2, 2);
    let (n, reason, msg) = posture(CommonErrors::independent(&[1.0, 1.0], bad).unwrap_err());
    assert_eq!(n, 3);
    assert!(matches!(reason, Invalid::WrongShape { .. }));
    assert_eq!(
        msg,
        "posture 4: common-error sensitivity is 2×2, not 3×2 finite"
    );

    // one sensitivity per posture
    let few = CommonErrors::independent(&[1.0], vec![DMatrix::zeros(3, 1); 4]).unwrap();
    let (_, reason, msg) = setting(p.clone().with_common_errors(few).unwrap_err());
    assert!(matches!(
        reason,
        Invalid::WrongCount {
            found: 4,
            expected: 6,
            ..
        }
    ));
    assert_eq!(
        msg,
        "calibration setting common errors: 4 sensitivities for 6 postures"
    );

    let (_, reason, msg) = setting(
        p.clone()
            .with_horizontal_tilt(&Matrix2::new(1.0, 0.0, 0.0, f64::NAN))
            .unwrap_err(),
    );
    assert_eq!(reason, Invalid::NotFinite { what: "" });
    assert_eq!(
        msg,
        "calibration setting horizontal tilt covariance: not finite"
    );

    // influence matrices: count, presence of the mechanical one, finiteness
    let r = truth();
    let a = vec![Matrix3::identity(); 6];
    let (item, reason, msg) =
        setting(influence_covariance(&p, &r, &a[..5], Some(Matrix3::identity())).unwrap_err());
    assert_eq!(item, "influence matrices");
    assert!(matches!(reason, Invalid::WrongCount { found: 5, .. }));
    assert_eq!(
        msg,
        "calibration setting influence matrices: 5 given for 6 postures"
    );
    let (_, reason, _) = setting(influence_covariance(&p, &r, &a, None).unwrap_err());
    assert!(matches!(reason, Invalid::Conflict(_)));
    let mut nan = a.clone();
    nan[2][(1, 1)] = f64::NAN;
    let (_, reason, msg) =
        setting(influence_covariance(&p, &r, &nan, Some(Matrix3::identity())).unwrap_err());
    assert!(matches!(reason, Invalid::Entry { index: 3, .. }));
    assert_eq!(
        msg,
        "calibration setting influence matrices: posture 3's matrix is not finite"
    );

    // a report from a non-finite estimate names the backend
    let obs = p.observability();
    let (item, reason, msg) = setting(
        report_from_estimate(
            "mine",
            &p,
            r,
            Some(Matrix3::from_element(f64::INFINITY)),
            1,
            0.0,
            Termination::Direct,
            obs,
        )
        .unwrap_err(),
    );
    assert_eq!(item, "estimate");
    assert!(matches!(reason, Invalid::Of { owner: "mine", .. }));
    assert_eq!(
        msg,
        "calibration setting estimate: the mine covariance is not finite"
    );
}

#[test]
fn bad_postures_name_the_posture_and_the_typed_reason() {
    let inc = Inclinometer::default();
    let mut ps = postures();
    ps[2].covariance[(0, 1)] = 1e-3;
    let (n, reason, msg) =
        posture(CalibrationProblem::new(ps, None, inc, NoiseModel::default()).unwrap_err());
    assert_eq!(n, 2);
    assert!(matches!(reason, Invalid::NotSymmetric { .. }));
    assert_eq!(
        msg,
        "posture 3: covariance is not symmetric (asymmetry 1.000e-3)"
    );

    let mut ps = postures();
    ps[4].covariance = Matrix3::from_diagonal(&Vector3::new(1e-12, 1e-12, -1e-6));
    let (n, reason, msg) =
        posture(CalibrationProblem::new(ps, None, inc, NoiseModel::default()).unwrap_err());
    assert_eq!(n, 4);
    assert!(matches!(
        reason,
        Invalid::NotPositiveSemidefinite { eigenvalue: Some(e), .. } if e == -1e-6
    ));
    assert_eq!(
        msg,
        "posture 5: covariance is not positive semidefinite (eigenvalue -1.000e-6)"
    );

    let mut ps = postures();
    ps[0].covariance[(2, 2)] = f64::NAN;
    let (n, reason, msg) =
        posture(CalibrationProblem::new(ps, None, inc, NoiseModel::default()).unwrap_err());
    assert_eq!(n, 0);
    assert_eq!(reason, Invalid::NotFinite { what: "covariance" });
    assert_eq!(msg, "posture 1: covariance is not finite");
}
