//! The typed reasons of the other layers' errors (issue 11, after
//! `tests/calibration_errors.rs`): each converted check, triggered through the public
//! API, gives the [`Invalid`] variant (or the layer's own typed reason) a caller can
//! match on, and its message names the item and the reason — the same one-line sentence
//! as before the conversion.

use nalgebra::{Matrix3, Vector3};
use wmps::compensation::{
    CompensationError, Compensator, CompensatorOptions, Filter, FilterError, Monitor,
    MonitorSettings, ReferenceState,
};
use wmps::frames::{FrameError, HorizontalFrame, HorizontalFrameOptions, Point, Rotation, H, L};
use wmps::sensors::{
    Accelerometer, AccelerometerReading, FanPlane, FieldOfView, Inclinometer, LighthouseV2,
    ScanTiming, SensorError, SweepCalibration, TiltReading, TiltSensorKind, TiltSensorModel,
    TiltSensorReading,
};
use wmps::tracking::{ReferenceReceiver, TrackerError, TrackerOptions};
use wmps::Invalid;

// ---- frames -------------------------------------------------------------------------

fn levelled() -> Vec<Point<L>> {
    vec![
        Point::new(0.0, 0.0, 0.0),
        Point::new(1.0, 0.0, 0.0),
        Point::new(0.0, 1.0, 0.0),
        Point::new(1.0, 1.0, 0.0),
    ]
}

fn direction(e: FrameError) -> (String, Invalid, String) {
    let message = e.to_string();
    match e {
        FrameError::DegenerateDirection { item, reason } => {
            assert_eq!(message, format!("{item}: {reason}"));
            (item, *reason, message)
        }
        other => panic!("not a degenerate direction: {other:?}"),
    }
}

#[test]
fn frames_degenerate_directions() {
    let options = HorizontalFrameOptions {
        up_hint: Vector3::new(1.0, 0.0, 0.0),
        ..HorizontalFrameOptions::default()
    };
    let (item, reason, message) =
        direction(HorizontalFrame::from_levelled_points(&levelled(), &options).unwrap_err());
    assert_eq!(item, "up_hint");
    assert!(matches!(reason, Invalid::Required(_)));
    assert_eq!(
        message,
        "up_hint: zero or lying in the levelled plane: cannot tell up from down"
    );
    let options = HorizontalFrameOptions {
        x_direction: Vector3::new(0.0, 0.0, 2.0),
        ..HorizontalFrameOptions::default()
    };
    let (item, _, message) =
        direction(HorizontalFrame::from_levelled_points(&levelled(), &options).unwrap_err());
    assert_eq!(item, "x_direction");
    assert_eq!(
        message,
        "x_direction: zero or along the plane normal: its horizontal projection vanishes"
    );
}

// ---- sensors ------------------------------------------------------------------------

fn plane(e: SensorError) -> (usize, Invalid, String) {
    let message = e.to_string();
    match e {
        SensorError::InvalidPlane { fan, reason } => (fan, *reason, message),
        other => panic!("not an invalid plane: {other:?}"),
    }
}

fn parameter(e: SensorError) -> (String, Invalid, String) {
    let message = e.to_string();
    match e {
        SensorError::InvalidParameter { item, reason } => {
            assert_eq!(message, format!("{item}: {reason}"));
            (item, *reason, message)
        }
        other => panic!("not an invalid parameter: {other:?}"),
    }
}

#[test]
fn sensors_fan_planes() {
    let n = Vector3::new(1.0, 0.0, 0.0);
    let f = Vector3::new(0.0, 1.0, 0.0);
    let (fan, reason, message) = plane(FanPlane::new_indexed(1, n * 1.5, 0.0, f).unwrap_err());
    assert_eq!(fan, 1);
    assert!(matches!(
        reason,
        Invalid::NotUnitWithin { what: "normal", norm, tolerance }
            if norm == 1.5 && tolerance == 1e-9
    ));
    assert_eq!(
        message,
        "fan plane 2: normal has length 1.500000000000, not 1 within 1e-9"
    );
    let (_, reason, message) =
        plane(FanPlane::new(n, 0.0, Vector3::new(0.0, 2.0, 0.0)).unwrap_err());
    assert!(matches!(
        reason,
        Invalid::NotUnitWithin {
            what: "fan direction",
            ..
        }
    ));
    assert_eq!(
        message,
        "fan plane 1: fan direction has length 2.000000000000, not 1 within 1e-9"
    );
    let tilted = Vector3::new(0.0, (1.0f64 - 1e-6).sqrt(), 1e-3);
    let (_, reason, message) = plane(FanPlane::new(n, 0.0, tilted).unwrap_err());
    assert!(matches!(
        reason,
        Invalid::Deviation { what: "fan direction", rule: "horizontal", symbol: "f_z", value }
            if value == 1e-3
    ));
    assert_eq!(
        message,
        "fan plane 1: fan direction is not horizontal (f_z = 1.000e-3)"
    );
    let (_, reason, message) = plane(FanPlane::new(n, 0.0, n).unwrap_err());
    assert!(matches!(
        reason,
        Invalid::Deviation {
            rule: "in the plane",
            ..
        }
    ));
    assert_eq!(
        message,
        "fan plane 1: fan direction is not in the plane (f·n = 1.000e0)"
    );
    let (_, reason, message) = plane(FanPlane::new(Vector3::z(), 0.0, Vector3::x()).unwrap_err());
    assert!(matches!(reason, Invalid::Required(_)));
    assert_eq!(
        message,
        "fan plane 1: normal is parallel to the spin axis z_T: the plane never sweeps"
    );
    let (_, _, message) = plane(FanPlane::new(n, f64::NAN, f).unwrap_err());
    assert_eq!(
        message,
        "fan plane 1: normal, offset and fan must be finite"
    );
}

#[test]
fn sensors_timing() {
    let timing = ScanTiming { period: -1.0 };
    match timing.angle(0.0, 0.01).unwrap_err() {
        e @ SensorError::InvalidTiming { .. } => {
            assert_eq!(
                e.to_string(),
                "timing: revolution period -1 s is not positive and finite"
            );
            let SensorError::InvalidTiming { reason } = e else {
                unreachable!()
            };
            assert_eq!(
                *reason,
                Invalid::NotPositiveAndFinite {
                    what: "revolution period",
                    value: -1.0,
                    unit: "s"
                }
            );
        }
        other => panic!("{other:?}"),
    }
    let e = ScanTiming::default().angle(f64::NAN, 0.0).unwrap_err();
    assert_eq!(e.to_string(), "timing: sync or sweep time is not finite");
}

#[test]
fn sensors_attitudes_and_parameters() {
    let inc = Inclinometer::default();
    match inc
        .reading_from_up(&Vector3::new(0.0, 0.0, -1.0))
        .unwrap_err()
    {
        SensorError::BadAttitude { reason } => {
            assert_eq!(*reason, Invalid::UpsideDown { u_z: -1.0 });
            assert_eq!(
                reason.to_string(),
                "the sensor is upside down or on its side (u_z = -1.000000)"
            );
        }
        other => panic!("{other:?}"),
    }
    let e = inc.reading_from_up(&Vector3::zeros()).unwrap_err();
    assert_eq!(e.to_string(), "attitude: zero up vector");

    let bad_range = Inclinometer {
        range: -1.0,
        ..Inclinometer::default()
    };
    let (item, reason, message) =
        parameter(bad_range.validate(&TiltReading::new(0.0, 0.0)).unwrap_err());
    assert_eq!(item, "inclinometer range");
    assert_eq!(
        reason,
        Invalid::NotPositiveFinite {
            value: -1.0,
            what: "angle"
        }
    );
    assert_eq!(
        message,
        "inclinometer range: -1 is not a positive finite angle"
    );

    let level = AccelerometerReading {
        ax: 0.0,
        ay: 0.0,
        az: 1.0,
    };
    let acc = Accelerometer {
        magnitude_tolerance: 1.5,
        ..Accelerometer::default()
    };
    let (item, reason, message) = parameter(acc.validate(&level).unwrap_err());
    assert_eq!(item, "accelerometer magnitude tolerance");
    assert!(matches!(reason, Invalid::Breaks { value, rule: "not in (0, 1)", .. } if value == 1.5));
    assert_eq!(
        message,
        "accelerometer magnitude tolerance: 1.5 is not in (0, 1)"
    );
    let acc = Accelerometer {
        full_scale: 0.0,
        ..Accelerometer::default()
    };
    let (_, reason, message) = parameter(acc.validate(&level).unwrap_err());
    assert!(matches!(
        reason,
        Invalid::NotPositiveAndFinite { unit: "g", .. }
    ));
    assert_eq!(
        message,
        "accelerometer full scale: 0 g is not positive and finite"
    );

    let kind = TiltSensorKind::Inclinometer(Inclinometer::default());
    let (item, reason, message) = parameter(
        kind.validate(&TiltSensorReading::Accelerometer(level))
            .unwrap_err(),
    );
    assert_eq!(item, "inclinometer reading");
    assert_eq!(
        reason,
        Invalid::WrongReading {
            given: "accelerometer"
        }
    );
    assert_eq!(
        message,
        "inclinometer reading: an accelerometer reading was given"
    );
}

#[test]
fn sensors_lighthouse() {
    let s = SweepCalibration::new(0.0, 0.0, 0.0, 0.0);
    let (item, reason, message) = parameter(LighthouseV2::from_sweeps(&[s]).unwrap_err());
    assert_eq!(item, "Lighthouse v2 sweeps");
    assert_eq!(
        reason,
        Invalid::CountGiven {
            rule: "a base station has 2 sweeps",
            found: 1
        }
    );
    assert_eq!(
        message,
        "Lighthouse v2 sweeps: a base station has 2 sweeps, 1 given"
    );
    let fov = FieldOfView {
        half_azimuth: 4.0,
        half_elevation: 0.5,
    };
    let (_, reason, message) =
        parameter(LighthouseV2::ideal().with_field_of_view(fov).unwrap_err());
    assert!(matches!(reason, Invalid::FieldOfView { .. }));
    assert_eq!(
        message,
        "Lighthouse field of view: half-widths (4, 0.5) rad must lie in (0, π] and (0, π/2]"
    );
    let steep = SweepCalibration::new(3.0, 0.0, 0.0, 0.0);
    let (item, reason, _) = parameter(LighthouseV2::new([steep, s]).unwrap_err());
    assert_eq!(item, "Lighthouse sweep 1 parameter tilt");
    assert!(matches!(reason, Invalid::VerticalSweepPlane { tilt, .. } if tilt == 3.0));
}

// ---- compensation -------------------------------------------------------------------

fn reference() -> ReferenceState {
    ReferenceState {
        rotation: Rotation::identity(),
        reading: TiltReading::new(1e-3, -2e-3),
        translation: None,
    }
}

fn compensation_setting(e: CompensationError) -> (&'static str, Invalid, String) {
    let message = e.to_string();
    match e {
        CompensationError::Setting { item, reason } => {
            assert_eq!(message, format!("{item}: {reason}"));
            (item, *reason, message)
        }
        other => panic!("not a setting: {other:?}"),
    }
}

#[test]
fn compensation_settings() {
    let opts = CompensatorOptions::default;
    let asym = Matrix3::new(1.0, 0.5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0) * 1e-10;
    let (item, reason, message) = compensation_setting(
        Compensator::new(Rotation::identity(), Some(asym), reference(), opts()).unwrap_err(),
    );
    assert_eq!(item, "calibration covariance");
    assert_eq!(
        reason,
        Invalid::Lacks {
            what: "",
            property: "symmetric"
        }
    );
    assert_eq!(message, "calibration covariance: not symmetric");
    let neg = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -1.0));
    let (_, _, message) = compensation_setting(
        Compensator::new(Rotation::identity(), Some(neg), reference(), opts()).unwrap_err(),
    );
    assert_eq!(
        message,
        "calibration covariance: not positive semi-definite"
    );

    let mut o = opts();
    o.reference_sigma = Some(-1.0);
    let (item, reason, message) = compensation_setting(
        Compensator::new(Rotation::identity(), None, reference(), o).unwrap_err(),
    );
    assert_eq!(item, "reference sigma");
    assert!(matches!(reason, Invalid::Breaks { value, .. } if value == -1.0));
    assert_eq!(
        message,
        "reference sigma: -1 is not non-negative and finite"
    );

    let mut o = opts();
    o.pivot = Some(Point::<H>::new(0.0, 0.0, 0.1));
    let (item, reason, message) = compensation_setting(
        Compensator::new(Rotation::identity(), None, reference(), o).unwrap_err(),
    );
    assert_eq!(item, "pivot");
    assert!(matches!(reason, Invalid::Conflict(_)));
    assert_eq!(
        message,
        "pivot: the position correction needs the reference translation t_HT,old"
    );
}

#[test]
fn compensation_monitor() {
    let c = || {
        Compensator::new(
            Rotation::identity(),
            None,
            reference(),
            CompensatorOptions::default(),
        )
        .unwrap()
    };
    let settings = MonitorSettings {
        stable_threshold: Some(2e-5),
        recalibrate_limit: Some(1e-5),
        ..MonitorSettings::default()
    };
    let (item, reason, message) = compensation_setting(Monitor::new(c(), settings).unwrap_err());
    assert_eq!(item, "thresholds");
    assert_eq!(
        reason,
        Invalid::ThresholdOrder {
            stable: 2e-5,
            limit: 1e-5
        }
    );
    assert_eq!(
        message,
        "thresholds: the stable threshold 2.000e-5 rad is not below the recalibration limit \
         1.000e-5 rad"
    );
    let settings = MonitorSettings {
        max_gap: -3.0,
        ..MonitorSettings::default()
    };
    let (item, reason, message) = compensation_setting(Monitor::new(c(), settings).unwrap_err());
    assert_eq!(item, "max gap");
    assert!(matches!(reason, Invalid::NotPositiveAndFinite { value, .. } if value == -3.0));
    assert_eq!(message, "max gap: -3 is not positive and finite");
    let settings = MonitorSettings {
        false_alarm_rate: 2.0,
        ..MonitorSettings::default()
    };
    let (_, reason, _) = compensation_setting(Monitor::new(c(), settings).unwrap_err());
    assert_eq!(reason, Invalid::NotProbability { value: 2.0 });

    let settings = MonitorSettings {
        filter: Filter::Median { window: 4 },
        ..MonitorSettings::default()
    };
    match Monitor::new(c(), settings).unwrap_err() {
        e @ CompensationError::Filter { .. } => {
            let message = e.to_string();
            let CompensationError::Filter { source } = e else {
                unreachable!()
            };
            assert_eq!(source, FilterError::MedianWindow { window: 4 });
            assert_eq!(message, format!("filter: {source}"));
        }
        other => panic!("{other:?}"),
    }
}

// ---- tracking -----------------------------------------------------------------------

fn bad_reference(e: TrackerError) -> (String, Invalid, String) {
    let message = e.to_string();
    match e {
        TrackerError::BadReference { id, reason } => {
            assert_eq!(message, format!("reference receiver {id}: {reason}"));
            (id, reason, message)
        }
        other => panic!("not a bad reference: {other:?}"),
    }
}

#[test]
fn tracking_references_and_options() {
    let p = Point::<H>::new(1.0, 2.0, 0.5);
    let asym = Matrix3::new(1.0, 0.1, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0) * 1e-6;
    let (id, reason, message) = bad_reference(
        ReferenceReceiver::new("R1", p, asym)
            .validate()
            .unwrap_err(),
    );
    assert_eq!(id, "R1");
    assert_eq!(
        reason,
        Invalid::Lacks {
            what: "covariance",
            property: "symmetric"
        }
    );
    assert_eq!(
        message,
        "reference receiver R1: covariance is not symmetric"
    );
    let neg = Matrix3::from_diagonal(&Vector3::new(1e-6, 1e-6, -1e-6));
    let (_, reason, message) =
        bad_reference(ReferenceReceiver::new("R2", p, neg).validate().unwrap_err());
    assert!(matches!(
        reason,
        Invalid::NotPositiveSemidefinite { what: "covariance", eigenvalue: Some(e) } if e == -1e-6
    ));
    assert_eq!(
        message,
        "reference receiver R2: covariance is not positive semidefinite (eigenvalue -1.000e-6)"
    );
    let nan = Point::<H>::new(f64::NAN, 0.0, 0.0);
    let (_, reason, message) = bad_reference(
        ReferenceReceiver::new("R3", nan, Matrix3::zeros())
            .validate()
            .unwrap_err(),
    );
    assert_eq!(reason, Invalid::NotFinite { what: "position" });
    assert_eq!(message, "reference receiver R3: position is not finite");

    let mut o = TrackerOptions::default();
    o.significance = 1.5;
    match o.validate().unwrap_err() {
        e @ TrackerError::BadOption { .. } => {
            assert_eq!(
                e.to_string(),
                "tracker option significance: 1.5 is not a probability in (0, 1)"
            );
            let TrackerError::BadOption { item, reason } = e else {
                unreachable!()
            };
            assert_eq!(item, "significance");
            assert_eq!(reason, Invalid::NotProbability { value: 1.5 });
        }
        other => panic!("{other:?}"),
    }
    let mut o = TrackerOptions::default();
    o.persistence = 0;
    assert_eq!(
        o.validate().unwrap_err().to_string(),
        "tracker option persistence: must be at least 1 epoch"
    );
}

// ---- planning -----------------------------------------------------------------------

/// The conic solver's failures are an enum with the solver's status as an enum (not
/// its debug string); the message is the one the command line prints. (A failing
/// Clarabel solve cannot be provoked through the public API: the designs it is given
/// are feasible by construction, so the values are built here.)
#[test]
fn planning_solver_status() {
    use wmps::planning::{ConicStatus, PlanningError, SolverFailure};
    let cases = [
        (
            SolverFailure::Stopped(ConicStatus::MaxIterations),
            "design solver: MaxIterations",
        ),
        (
            SolverFailure::Stopped(ConicStatus::AlmostDualInfeasible),
            "design solver: AlmostDualInfeasible",
        ),
        (SolverFailure::SetupFailed, "design solver: setup failed"),
        (
            SolverFailure::NonFiniteSolution,
            "design solver: non-finite solution",
        ),
        (SolverFailure::ZeroWeights, "design solver: zero weights"),
        (
            SolverFailure::SingularInformation,
            "design solver: singular information at the solution",
        ),
    ];
    for (failure, message) in cases {
        let e = PlanningError::Solver(failure);
        assert_eq!(e.to_string(), message);
        assert!(matches!(e, PlanningError::Solver(f) if f == failure));
    }
}

/// A planning setting out of its domain carries the typed reason.
#[test]
fn planning_settings() {
    use wmps::planning::{baseline_sigma, PlanningError};
    use wmps::sim::RigConfig;
    let e = baseline_sigma(&RigConfig::default(), 6, 0.1, true, 1, 0).unwrap_err();
    let message = e.to_string();
    match e {
        PlanningError::BadSetting { item, reason } => {
            assert_eq!(item, "baseline draws");
            assert_eq!(*reason, Invalid::Required("0: need at least one"));
            assert_eq!(message, "baseline draws: 0: need at least one");
        }
        other => panic!("{other:?}"),
    }
}

/// An unknown criterion's name is echoed as data in a typed reason.
#[test]
fn planning_criterion_name() {
    use wmps::planning::{Criterion, PlanningError};
    let e = "e".parse::<Criterion>().unwrap_err();
    assert_eq!(e.to_string(), "criterion: \"e\" is not yaw, a or d");
    match e {
        PlanningError::BadSetting { item, reason } => {
            assert_eq!(item, "criterion");
            assert!(matches!(*reason, Invalid::UnknownName { ref given, .. } if given == "e"));
        }
        other => panic!("{other:?}"),
    }
}
