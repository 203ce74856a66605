//! The tracker's σ with survey and R_TS errors that are constant over a run (issue 12):
//! the reference receivers' surveyed positions and the calibrated R_TS are drawn from
//! their stated covariances ONCE per run, the stand sees the true ones. Public API only.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use wmps::frames::{Point, Pose, Rotation, H, I, T};
use wmps::nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use wmps::sensors::{FanTransmitter, Inclinometer, ARCSEC};
use wmps::sim::stand::{DriftingStand, StandScenario};
use wmps::tracking::*;

fn motion() -> StandMotion {
    StandMotion::from_drift(60.0 * ARCSEC, 60.0 * ARCSEC, 200e-6, 3600.0)
}

const REFS: [(&str, [f64; 3]); 3] = [
    ("R1", [5.0, 1.0, 0.8]),
    ("R2", [-2.0, 6.0, -0.5]),
    ("R3", [-4.0, -5.0, 1.2]),
];

fn truth0() -> Pose<H, T> {
    let deg = std::f64::consts::PI / 180.0;
    let r_th: Rotation<T, H> = Rotation::from_euler_zyx(0.3 * deg, -0.2 * deg, 40.0 * deg);
    let r_ht = r_th.inverse();
    let o = Vector3::new(0.2, -0.1, 0.0);
    Pose::new(r_ht, -(r_ht.transform(&o)))
}

fn r_ts() -> Rotation<T, I> {
    let deg = std::f64::consts::PI / 180.0;
    Rotation::from_euler_zyx(0.4 * deg, -0.7 * deg, 12.0 * deg)
}

fn gauss3(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    Vector3::new(
        StandardNormal.sample(&mut *rng),
        StandardNormal.sample(&mut *rng),
        StandardNormal.sample(&mut *rng),
    )
}

/// Mean NEES at the last epoch over `runs` runs of `epochs` epochs at 1 Hz.
fn mean_nees(
    k: usize,
    survey_sigma: f64,
    r_ts_sigma: f64,
    runs: usize,
    epochs: usize,
) -> (f64, f64) {
    let mut sum = 0.0;
    let mut sum_mid = 0.0;
    for run in 0..runs {
        let base: u64 = std::env::var("SEEDBASE")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(1000);
        let mut rng = ChaCha8Rng::seed_from_u64(base + run as u64);
        let truth = truth0();
        let true_refs: Vec<_> = REFS[..k]
            .iter()
            .map(|(id, p)| {
                ReferenceReceiver::new(*id, Point::new(p[0], p[1], p[2]), Matrix3::zeros())
            })
            .collect();
        let cov = Matrix3::identity() * survey_sigma * survey_sigma;
        let surveyed: Vec<_> = REFS[..k]
            .iter()
            .map(|(id, p)| {
                let e = gauss3(&mut rng) * survey_sigma;
                ReferenceReceiver::new(*id, Point::new(p[0] + e.x, p[1] + e.y, p[2] + e.z), cov)
            })
            .collect();
        let phi = gauss3(&mut rng) * r_ts_sigma;
        let r_ts_est: Rotation<T, I> = r_ts().retract(&phi);
        let sc = StandScenario::new(
            FanTransmitter::typical(),
            Inclinometer::default(),
            r_ts(),
            true_refs,
            truth,
            motion(),
            1.0,
        );
        let s_r = ARCSEC;
        let s_t = 10e-6;
        let c0 = Matrix6::from_diagonal(&Vector6::new(
            s_r * s_r,
            s_r * s_r,
            s_r * s_r,
            s_t * s_t,
            s_t * s_t,
            s_t * s_t,
        ));
        let d = gauss3(&mut rng) * s_r;
        let e = gauss3(&mut rng) * s_t;
        let est = Pose::new(truth.rotation.retract(&(-d)), truth.translation - e);
        let mut tracker = Tracker::new(
            FanTransmitter::typical(),
            Inclinometer::default(),
            TiltCalibration::new(r_ts_est, Matrix3::identity() * r_ts_sigma * r_ts_sigma),
            InitialPose::new(est, c0, 0.0),
            surveyed,
            motion(),
            TrackerOptions::default(),
        )
        .unwrap();
        let mut stand = DriftingStand::new(sc, 77 + run as u64).unwrap();
        for k in 0..epochs {
            let (epoch, truth) = stand.next_epoch().unwrap();
            let out = tracker.update(&epoch).unwrap();
            if k == epochs / 10 {
                sum_mid += out.nees(&truth);
            }
            if k + 1 == epochs {
                sum += out.nees(&truth);
            }
        }
    }
    (sum_mid / runs as f64, sum / runs as f64)
}

/// The two-sided 0.1 % band of the mean of `runs` χ²₆ values.
fn band(runs: usize) -> (f64, f64) {
    let n = 6.0 * runs as f64;
    (
        wmps::stats::chi2_upper_quantile(1.0 - 5e-4, n) / runs as f64,
        wmps::stats::chi2_upper_quantile(5e-4, n) / runs as f64,
    )
}

/// Survey errors of 30 µm and an `R_TS` error of 3″, each drawn once per run: the
/// mean NEES over 200 runs (seeded) after 30 s and after 300 s lies in the 0.1 % band
/// of χ²₆ (without the consider covariance it was 26–28: σ too small by 2.1×); and
/// with exact surveys it is the filter's own.
#[test]
fn the_covariance_holds_with_survey_and_r_ts_errors_constant_over_a_run() {
    let runs = 200;
    let (lo, hi) = band(runs);
    for (k, s, r) in [
        (3, 0.0, 0.0),
        (3, 30e-6, 0.0),
        (3, 0.0, 3.0 * ARCSEC),
        (3, 30e-6, 3.0 * ARCSEC),
        (2, 30e-6, 3.0 * ARCSEC),
        (0, 0.0, 3.0 * ARCSEC),
    ] {
        let (mid, end) = mean_nees(k, s, r, runs, 300);
        println!(
            "K = {k}, survey σ {:.0} µm, R_TS σ {:.1}″: mean NEES at 30 s {mid:.2}, at 300 s {end:.2} (band {lo:.2}–{hi:.2})",
            s * 1e6,
            r / ARCSEC
        );
        assert!(mid > lo && mid < hi, "K = {k}, {s}, {r}: at 30 s {mid}");
        assert!(end > lo && end < hi, "K = {k}, {s}, {r}: at 300 s {end}");
    }
}
