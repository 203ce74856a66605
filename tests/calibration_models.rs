//! Calibration of datasets of other models, simulated by the crate's rig: a
//! Lighthouse v2 base station with a three-axis accelerometer, and the fan-plane
//! transmitter with an accelerometer. Through the public API only: the estimate of
//! R_TI lies within its reported σ (normalised errors χ²₃ per trial, their sum over
//! seeded trials inside a two-sided χ² band), and the model test passes at its rate.

use wmps::calibration::{calibrate, Backend, CalibrationProblem, CalibrationSensor};
use wmps::sensors::{
    Accelerometer, FanTransmitter, LighthouseV2, SweepCalibration, TiltSensorModel,
};
use wmps::sim::{simulate_seeded, RigConfig, SimTiltSensor, SimTransmitter};
use wmps::stats::chi2_upper_quantile;

fn station() -> LighthouseV2 {
    LighthouseV2::new([
        SweepCalibration::new(-0.0021, 0.0012, 0.35, 0.0016),
        SweepCalibration::new(0.0017, -0.0008, -0.42, -0.0011),
    ])
    .unwrap()
}

/// `(Σ e_k, model-test failures)` over `trials` seeded simulations with `cfg`, where
/// `e_k = δᵀ Σ⁻¹ δ`, δ the left perturbation of the estimate from the true R_TI.
fn trials<M, S>(cfg: &RigConfig<M, S>, trials: u64) -> (f64, usize)
where
    M: SimTransmitter + wmps::sensors::SweepModel,
    S: SimTiltSensor + CalibrationSensor,
    wmps::calibration::Observation<M::Angles>: wmps::network::FanAngles,
{
    let mut sum = 0.0;
    let mut failed = 0;
    for seed in 0..trials {
        let s = simulate_seeded(cfg, 1000 + seed).unwrap();
        let problem = CalibrationProblem::from_dataset(&s.dataset).unwrap();
        let report = calibrate(&problem, Backend::Optimal.instance().as_ref()).unwrap();
        let delta = (report.rotation * s.truth.r_ti.inverse()).log();
        let c = report.covariance.expect("optimal reports a covariance");
        let e = (delta.transpose() * c.try_inverse().unwrap() * delta)[(0, 0)];
        assert!(e.is_finite(), "seed {seed}: e = {e}");
        sum += e;
        failed += usize::from(!report.fit.passed);
    }
    (sum, failed)
}

/// The two-sided band of χ²_k at total significance 2·10⁻⁴.
fn band(k: f64) -> (f64, f64) {
    (
        chi2_upper_quantile(1.0 - 1e-4, k),
        chi2_upper_quantile(1e-4, k),
    )
}

fn check<M, S>(cfg: &RigConfig<M, S>, n: u64)
where
    M: SimTransmitter + wmps::sensors::SweepModel,
    S: SimTiltSensor + CalibrationSensor,
    wmps::calibration::Observation<M::Angles>: wmps::network::FanAngles,
{
    let (sum, failed) = trials(cfg, n);
    let (lo, hi) = band(3.0 * n as f64);
    assert!(
        (lo..=hi).contains(&sum),
        "Σ e = {sum:.1} over {n} trials outside the χ²_{} band [{lo:.1}, {hi:.1}]",
        3 * n
    );
    // α = 0.1 %: over n trials more than 2 failures has probability < 1e-4.
    assert!(failed <= 2, "{failed} of {n} model tests failed");
}

#[test]
fn lighthouse_and_accelerometer_recover_r_ti_within_sigma() {
    let cfg = RigConfig::lighthouse(station(), Accelerometer::default()).with_postures(12);
    check(&cfg, 30);
}

#[test]
fn fan_plane_and_accelerometer_recover_r_ti_within_sigma() {
    let cfg = RigConfig::with_models(FanTransmitter::typical(), Accelerometer::default())
        .with_postures(12);
    check(&cfg, 30);
}

#[test]
fn any_dataset_of_lighthouse_and_accelerometer_calibrates_as_the_typed_one() {
    let cfg = RigConfig::lighthouse(station(), Accelerometer::default()).with_postures(10);
    let s = simulate_seeded(&cfg, 77).unwrap();
    let typed = CalibrationProblem::from_dataset(&s.dataset).unwrap();
    let any = CalibrationProblem::from_dataset(&s.dataset.clone().into_any()).unwrap();
    let a = calibrate(&typed, Backend::Optimal.instance().as_ref()).unwrap();
    let b = calibrate(&any, Backend::Optimal.instance().as_ref()).unwrap();
    let d = (a.rotation * b.rotation.inverse()).log().norm();
    assert!(
        d < 1e-9,
        "typed and dispatch-enum calibrations differ by {d:e} rad"
    );
    assert_eq!(any.sensor().name(), "accelerometer");
}

/// A gross error on the third axis of an accelerometer — 10σ on `az` of one posture —
/// is found and named by its axis: the per-item test covers every component of the
/// reading, not only the first two (an inclinometer's α, β).
#[test]
fn a_gross_error_on_az_is_named() {
    let sigma = Accelerometer::default().sigma;
    let mut cfg = RigConfig::with_models(FanTransmitter::typical(), Accelerometer::default())
        .with_postures(12);
    // An IMU mounted at an angle to the spin axis: gravity spread over the three axes,
    // so that az carries tilt information (near level, ∂u/∂az ≈ 0 and a bias in az only
    // changes ‖a‖, which the tilt model does not use).
    cfg.r_ti = wmps::sim::RotationTruth::Fixed(wmps::frames::EulerZyx::new(
        35f64.to_radians(),
        -30f64.to_radians(),
        80f64.to_radians(),
    ));
    let seeds = 10u64;
    let mut named = 0;
    for seed in 0..seeds {
        let mut s = simulate_seeded(&cfg, 3000 + seed).unwrap();
        let n = (seed as usize * 5) % s.dataset.postures.len();
        s.dataset.postures[n].inclinometer.az += 10.0 * sigma[2];
        let problem = CalibrationProblem::from_dataset(&s.dataset).unwrap();
        let rep = calibrate(&problem, Backend::Optimal.instance().as_ref()).unwrap();
        let first = rep
            .rejections
            .first()
            .unwrap_or_else(|| panic!("seed {seed}: nothing found; {:?}", rep.warnings));
        let t = &first.test;
        let what = format!(
            "seed {seed}: {:?}, axis {:?}, w {:?}: {}",
            t.item,
            t.dominant_axis(),
            &t.axes.w[..t.axes.count],
            first
        );
        // The posture, always; its az as the axis, or no axis where the geometry
        // cannot tell az from another — never a wrong one.
        assert_eq!(t.item, wmps::calibration::TestedItem::Posture(n), "{what}");
        assert_eq!(t.axes.count, 3, "{what}");
        assert!(matches!(t.dominant_axis(), None | Some("az")), "{what}");
        // w_az the largest of the three (a 10σ bias: E[w_az] ≈ 10 √r_az).
        let w = t.axes.w.map(f64::abs);
        assert!(w[2] >= w[0] && w[2] >= w[1], "{what}");
        named += usize::from(t.dominant_axis() == Some("az"));
    }
    assert!(named >= 8, "az named in {named} of {seeds} seeds");
}
