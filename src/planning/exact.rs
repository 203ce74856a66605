//! The exact prediction of a design (the Cramér–Rao bound of the calibration model,
//! common errors included), the paper's baseline, and a Monte Carlo check.

use super::{euler_sigma, PlanningError, Posture};
use crate::calibration::backends::optimal::covariance_at;
use crate::calibration::{calibrate, CalibrationProblem, Optimal};
use crate::frames::{EulerZyx, Pose, Rotation, H, I, T};
use crate::par::*;
use crate::sim::montecarlo::{euler_errors, trial_seed};
use crate::sim::rig::{Rig, RigSetup, SimTiltSensor, SimTransmitter};
use crate::sim::RigConfig;
use crate::Invalid;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::{PI, TAU};
use std::sync::Arc;

/// The stand pose whose `u_T = R_HT e_z` has the posture's tilt and azimuth (the stand
/// tilts towards site direction `a + π + heading`, [`Rig::stand_pose`]).
fn pose_of(rig: &Rig, p: &Posture) -> Pose<H, T> {
    let heading = rig.config().stand.heading;
    rig.stand_pose(p.tilt, p.azimuth + PI + heading, heading)
}

fn check(postures: &[Posture]) -> Result<(), PlanningError> {
    for p in postures {
        p.check("posture")?;
    }
    Ok(())
}

/// The calibration problem of `postures` on a noise-free realisation of `rig` (exact
/// geometry) with the rig's declared noise and its analytic tilt-of-H covariance, and
/// the true R_TI.
pub(super) fn noise_free_problem(
    rig: &RigConfig,
    postures: &[Posture],
    mechanical: bool,
) -> Result<(CalibrationProblem, Rotation<T, I>), PlanningError> {
    check(postures)?;
    let cfg = rig.clone().with_mechanical(mechanical);
    let real = Arc::new(RigSetup::new(&cfg)?);
    let exact = Arc::new(RigSetup::new(&cfg.clone().noise_free())?);
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let real_rig = real.sample(&mut rng)?;
    let exact_rig = exact.sample(&mut rng)?;
    let poses: Vec<_> = postures.iter().map(|p| pose_of(&exact_rig, p)).collect();
    let mut ds = exact_rig.dataset(&poses, &mut rng)?;
    let mut noise = real_rig.declared_noise();
    noise.horizontal_frame = 0.0;
    ds.transmitter = cfg.transmitter.with_scan_angle_sigma(noise.scan_angle);
    ds.tilt_sensor = cfg.inclinometer.declared();
    ds.noise = noise;
    let problem = CalibrationProblem::from_dataset(&ds)?
        .with_horizontal_tilt(&real_rig.horizontal_tilt_covariance())?;
    Ok((problem, exact_rig.r_ti()))
}

/// The exact predicted 1σ (radians) of roll, pitch, yaw of R_TI calibrated by the
/// `optimal` backend from `postures` on `rig` (with the mechanical adjustment if
/// `mechanical`): `covariance_at` at the true R_TI for a noise-free simulated dataset
/// of these postures, with the rig's noise, the targets' errors and the tilt of H.
///
/// # Errors
/// An invalid posture or rig; postures that do not determine R_TI.
pub fn exact_sigma(
    rig: &RigConfig,
    postures: &[Posture],
    mechanical: bool,
) -> Result<EulerZyx, PlanningError> {
    let (problem, r_ti) = noise_free_problem(rig, postures, mechanical)?;
    let cov = covariance_at(&problem, &r_ti)?;
    euler_sigma(&r_ti, &cov).ok_or(PlanningError::Undetermined("the exact covariance"))
}

/// The paper's postures ([`doc::formats`](crate::doc::formats)'s baseline): `n` tilts drawn uniformly in
/// `[0.5°, max_tilt]` (`[max_tilt/2, max_tilt]` if `max_tilt` < 1°) from `seed`,
/// azimuths evenly spread, `2π k / n`.
pub fn baseline_postures(n: usize, max_tilt: f64, seed: u64) -> Vec<Posture> {
    let lo = (0.5f64).to_radians().min(max_tilt / 2.0);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|k| {
            let u: f64 = rng.random();
            Posture::new(lo + (max_tilt - lo) * u, TAU * k as f64 / n as f64)
        })
        .collect()
}

/// The baseline's exact σ: the rms over `draws` seeded draws of
/// [`baseline_postures`] (seeds `seed..seed + draws`) of [`exact_sigma`].
///
/// # Errors
/// As [`exact_sigma`]; `draws` = 0.
pub fn baseline_sigma(
    rig: &RigConfig,
    n: usize,
    max_tilt: f64,
    mechanical: bool,
    seed: u64,
    draws: usize,
) -> Result<EulerZyx, PlanningError> {
    if draws == 0 {
        return Err(PlanningError::BadSetting {
            item: "baseline draws",
            reason: Box::new(Invalid::Required("0: need at least one")),
        });
    }
    let mut acc = [0.0; 3];
    for k in 0..draws {
        let s = exact_sigma(
            rig,
            &baseline_postures(n, max_tilt, seed + k as u64),
            mechanical,
        )?;
        for (a, v) in acc.iter_mut().zip(s.to_array()) {
            *a += v * v;
        }
    }
    Ok(EulerZyx::from_array(acc.map(|a| (a / draws as f64).sqrt())))
}

/// The spread (sample standard deviation, radians) of roll, pitch, yaw errors of the
/// `optimal` backend over `trials` seeded simulations of `rig` at `postures`: every
/// error source drawn afresh per trial (as in the crate's Monte Carlo,
/// [`trial_seed`]), the tilt of H entering with the rig's analytic covariance.
///
/// # Errors
/// An invalid rig or posture; fewer than 2 trials; the first failing trial.
pub fn monte_carlo_spread(
    rig: &RigConfig,
    postures: &[Posture],
    mechanical: bool,
    trials: usize,
    seed: u64,
) -> Result<EulerZyx, PlanningError> {
    check(postures)?;
    if trials < 2 {
        return Err(PlanningError::BadSetting {
            item: "trials",
            reason: Box::new(Invalid::CountBreaks {
                found: trials,
                rule: "at least 2 are needed for a spread",
            }),
        });
    }
    let cfg = rig.clone().with_mechanical(mechanical);
    let setup = Arc::new(RigSetup::new(&cfg)?);
    let errors: Result<Vec<[f64; 3]>, PlanningError> = (0..trials)
        .into_par_iter()
        .map(|k| {
            let mut rng =
                ChaCha8Rng::seed_from_u64(trial_seed(seed, postures.len(), mechanical, k));
            let r = setup.sample(&mut rng)?;
            let poses: Vec<_> = postures.iter().map(|p| pose_of(&r, p)).collect();
            let mut ds = r.dataset(&poses, &mut rng)?;
            ds.noise.horizontal_frame = 0.0;
            let problem = CalibrationProblem::from_dataset(&ds)?
                .with_horizontal_tilt(&r.horizontal_tilt_covariance())?;
            let rep = calibrate(&problem, &Optimal::default())?;
            Ok(euler_errors(&rep.rotation, &r.r_ti()).to_array())
        })
        .collect();
    let errors = errors?;
    let n = errors.len() as f64;
    let mut out = [0.0; 3];
    for (k, o) in out.iter_mut().enumerate() {
        let mean = errors.iter().map(|e| e[k]).sum::<f64>() / n;
        *o = (errors.iter().map(|e| (e[k] - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    }
    Ok(EulerZyx::from_array(out))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stand_pose_has_the_postures_up_vector() {
        let setup = Arc::new(RigSetup::new(&RigConfig::default().noise_free()).unwrap());
        let rig = setup.sample(&mut ChaCha8Rng::seed_from_u64(1)).unwrap();
        for (t, a) in [(0.02, 0.3), (0.035, 2.5), (0.01, -1.2)] {
            let p = Posture::new(t, a);
            let u = pose_of(&rig, &p).rotation.matrix() * nalgebra::Vector3::z();
            assert!((u - p.u_t()).norm() < 1e-9, "{u} vs {}", p.u_t());
        }
    }
}
