//! The verification experiment of the paper (section 6, figure 7), simulated.
//!
//! R_TI is first calibrated on the rig ([`RigConfig`]: resection of every calibration
//! posture, the tilt of H as a common error, the chosen backend). Then the transmitter
//! is set up in an initial posture; resection gives `R_HT,old` and the inclinometer
//! `(α, β)_old`. The stand is tilted through the levelling base into several postures
//! (heading unchanged); in each, resection gives the **reference** `R_HT` and the
//! inclinometer's reading gives the **compensated** one by the paper's eq. 15:
//!
//! `R_HT,new = R_TIᵀ · ΔR_I · R_TI · R_HT,old`, `ΔR_I = R_HI,new(0) · R_HI,old(0)ᵀ`,
//!
//! with `R_HI(ψ)` the inclinometer's attitude family (eq. 2–3), computed by
//! [`Compensator`] with the paper's gauge [`HeadingGauge::SameHeading`]. As in the
//! paper, roll and pitch follow the reference, and yaw is not compensated (the
//! inclinometer cannot see heading): when the stand turns (here by up to
//! [`VerificationConfig::heading_change`]) the reference yaw moves and the compensated
//! one stays near its initial value, off also by the gauge's second-order heading
//! (tens of arc-seconds after a 1° tilt). What compensation gets right is what the
//! tilt sensor sees, the up vector `u_T = R_HT e_z` ([`doc::model`](crate::doc::model)), reported as
//! [`VerificationRow::tilt_error`]; the spin axis's direction in H also carries the
//! unobserved heading (its azimuth turns with it).

use super::montecarlo::wrap_angle;
use super::rig::{Rig, RigConfig};
use super::SimError;
use crate::calibration::{
    calibrate, resect, Backend, CalibrationDataset, CalibrationProblem, EulerSigma,
    ResectionOptions,
};
use crate::compensation::{Compensator, CompensatorOptions, HeadingGauge, ReferenceState};
use crate::frames::{EulerZyx, Pose, Rotation, H, I, T};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::{PI, TAU};

const DEG: f64 = PI / 180.0;

/// Settings of the simulated verification experiment.
#[derive(Debug, Clone, PartialEq)]
pub struct VerificationConfig {
    /// The calibration rig (its postures calibrate R_TI). Default: the rig of
    /// [`doc::model`](crate::doc::model), 14 postures, with the mechanical adjustment.
    pub rig: RigConfig,
    /// The backend that calibrates R_TI. Default `Optimal`.
    pub backend: Backend,
    /// Number of postures after the initial one. Default 8.
    pub steps: usize,
    /// Tilt of the spin axis from the vertical in the initial posture, radians.
    /// Default 0.2°.
    pub initial_tilt: f64,
    /// Range of the tilts of the later postures, radians (direction random). Default
    /// 0.1°–1°: a levelling base turned by its screws.
    pub tilt_range: [f64; 2],
    /// The transmitter's nominal heading, radians. Default 30°.
    pub heading: f64,
    /// Each later posture turns the head by a uniform random angle within ±this
    /// (radians) about the vertical, as working the levelling screws does. Default
    /// 0.3°: the reference yaw then moves while the compensated one cannot (the
    /// inclinometer does not see heading) — the paper's "yaw is not compensated".
    pub heading_change: f64,
    /// The seed. Default 2017.
    pub seed: u64,
}

impl Default for VerificationConfig {
    fn default() -> Self {
        Self {
            rig: RigConfig::default(),
            backend: Backend::Optimal,
            steps: 8,
            initial_tilt: 0.2 * DEG,
            tilt_range: [0.1 * DEG, 1.0 * DEG],
            heading: 30.0 * DEG,
            heading_change: 0.3 * DEG,
            seed: 2017,
        }
    }
}

/// One posture of the verification: ZYX Euler angles of `R_HT` (radians) by each
/// method.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VerificationRow {
    /// Posture index (1-based; 0 is the initial posture).
    pub step: usize,
    /// The truth (true H).
    pub truth: EulerZyx,
    /// From resection: the reference (estimated H).
    pub reference: EulerZyx,
    /// From compensation (eq. 15) of the initial `R_HT` with the inclinometer.
    pub compensated: EulerZyx,
    /// The same compensation in the no-twist gauge ([`HeadingGauge::NoTwist`]: the
    /// smallest rotation producing the new tilt) — nearer the truth in heading when the
    /// stand tilts without turning, as here; identical in tilt.
    pub compensated_no_twist: EulerZyx,
    /// The angle (rad) between the initial and this posture's spin axis in H, from
    /// resection: how far the stand was tilted.
    pub tilt_change: f64,
    /// The angle (rad) between the up vectors `u_T = R_HT e_z` of the compensated and
    /// the reference `R_HT`: what the compensation got wrong in what the tilt sensor
    /// can see (blind to the heading).
    pub tilt_error: f64,
}

impl VerificationRow {
    /// Compensated − reference of roll, pitch, yaw (wrapped), radians.
    pub fn deviation(&self) -> [f64; 3] {
        [
            wrap_angle(self.compensated.roll - self.reference.roll),
            wrap_angle(self.compensated.pitch - self.reference.pitch),
            wrap_angle(self.compensated.yaw - self.reference.yaw),
        ]
    }
}

/// The result of [`verification`].
#[derive(Debug, Clone, PartialEq)]
pub struct VerificationTable {
    /// The calibrated `R_TI`.
    pub r_ti: Rotation<T, I>,
    /// Its σ, if the backend gives one.
    pub r_ti_sigma: Option<EulerSigma>,
    /// The true `R_TI`.
    pub r_ti_truth: Rotation<T, I>,
    /// ZYX Euler angles of the initial `R_HT` from resection (the paper's "initial
    /// angle").
    pub initial: EulerZyx,
    /// One row per posture after the initial one.
    pub rows: Vec<VerificationRow>,
}

fn spin_axis_in_h(r: &Rotation<H, T>) -> nalgebra::Vector3<f64> {
    r.inverse().z_image()
}

use crate::linalg::angle_between as angle;

fn resect_pose(
    ds: &CalibrationDataset,
    posture: &crate::calibration::Posture,
    index: usize,
) -> Result<Pose<H, T>, SimError> {
    // Struct update: resection may grow settings of its own.
    #[allow(clippy::needless_update)]
    let opts = ResectionOptions {
        scan_angle_sigma: ds.noise.scan_angle,
        target_sigma: ds.noise.target,
        ..ResectionOptions::default()
    };
    resect(&ds.transmitter, &ds.targets, &posture.observations, &opts)
        .map(|r| r.pose)
        .map_err(|source| SimError::Resection {
            item: if index == 0 {
                "verification, initial posture".to_string()
            } else {
                format!("verification posture {index}")
            },
            source,
        })
}

impl VerificationTable {
    /// The table as aligned text: per posture the tilt change, roll/pitch/yaw of
    /// `R_HT` from resection (degrees) and the deviations compensated − reference
    /// (arc-seconds, eq. 15 and the no-twist gauge's yaw), and the spin-axis error.
    pub fn to_text(&self) -> String {
        use std::fmt::Write as _;
        let asec = crate::sensors::ARCSEC;
        let mut s = String::new();
        let e = self.r_ti.euler_zyx();
        let t = self.r_ti_truth.euler_zyx();
        let _ = writeln!(
            s,
            "R_TI calibrated: roll {:.2}″ pitch {:.2}″ yaw {:.1}″ off the truth{}",
            wrap_angle(e.roll - t.roll) / asec,
            wrap_angle(e.pitch - t.pitch) / asec,
            wrap_angle(e.yaw - t.yaw) / asec,
            match self.r_ti_sigma {
                Some(sg) => format!(
                    " (σ {:.2}″, {:.2}″, {:.1}″)",
                    sg.roll / asec,
                    sg.pitch / asec,
                    sg.yaw / asec
                ),
                None => String::new(),
            }
        );
        let _ = writeln!(
            s,
            "initial R_HT: roll {:.4}° pitch {:.4}° yaw {:.4}°",
            self.initial.roll.to_degrees(),
            self.initial.pitch.to_degrees(),
            self.initial.yaw.to_degrees()
        );
        let _ = writeln!(
            s,
            "posture  tilt change  reference roll/pitch/yaw (°)      compensated − reference (″): roll   pitch  yaw(eq.15) yaw(no-twist)  u_T err"
        );
        for r in &self.rows {
            let d = r.deviation();
            let dy_nt = wrap_angle(r.compensated_no_twist.yaw - r.reference.yaw);
            let _ = writeln!(
                s,
                "{:>7}  {:>9.1}″  {:>9.4} {:>9.4} {:>9.4}          {:>8.2} {:>7.2} {:>10.2} {:>13.2} {:>10.2}",
                r.step,
                r.tilt_change / asec,
                r.reference.roll.to_degrees(),
                r.reference.pitch.to_degrees(),
                r.reference.yaw.to_degrees(),
                d[0] / asec,
                d[1] / asec,
                d[2] / asec,
                dy_nt / asec,
                r.tilt_error / asec
            );
        }
        s
    }
}

/// Runs the simulated verification experiment.
///
/// # Errors
/// An invalid configuration; a failed resection or calibration (naming the posture).
pub fn verification(config: &VerificationConfig) -> Result<VerificationTable, SimError> {
    let [lo, hi] = config.tilt_range;
    let ok = lo >= 0.0 && lo <= hi && hi < 5.0 * DEG && config.initial_tilt.abs() < 5.0 * DEG;
    if !ok {
        return Err(SimError::config(
            "verification.tilt_range",
            "tilts must satisfy 0 ≤ min ≤ max < 5° and |initial| < 5°",
        ));
    }
    if config.steps == 0 || config.steps > 10_000 {
        return Err(SimError::config(
            "verification.steps",
            format!("{} steps: must lie in 1..=10000", config.steps),
        ));
    }
    if !config.heading.is_finite() {
        return Err(SimError::config("verification.heading", "not finite"));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let rig = Rig::sample(&config.rig, &mut rng)?;
    // 1. Calibration of R_TI.
    let poses: Vec<_> = (0..config.rig.postures)
        .map(|_| rig.random_stand_pose(&mut rng))
        .collect();
    let mut ds = rig.dataset(&poses, &mut rng)?;
    // The tilt of H enters once, with the rig's analytic covariance: not also as the
    // isotropic σ the dataset declares (`from_dataset` would add that one too).
    ds.noise.horizontal_frame = 0.0;
    let cal_err = |source| SimError::Calibration {
        item: format!("verification calibration ({})", config.backend),
        source,
    };
    let problem = CalibrationProblem::from_dataset(&ds)
        .and_then(|p| p.with_horizontal_tilt(&rig.horizontal_tilt_covariance()))
        .map_err(cal_err)?;
    let report = calibrate(&problem, config.backend.instance().as_ref()).map_err(cal_err)?;
    // 2. The experiment.
    let initial_pose = rig.stand_pose(config.initial_tilt, 0.0, config.heading);
    let initial_obs = rig.observe(&initial_pose, &mut rng)?;
    let r_old = resect_pose(&ds, &initial_obs, 0)?.rotation;
    let axis_old = spin_axis_in_h(&r_old);
    let comp_err = |item: String| move |source| SimError::Compensation { item, source };
    let compensator = |gauge| {
        Compensator::new(
            report.rotation,
            report.covariance,
            ReferenceState {
                rotation: r_old,
                reading: initial_obs.inclinometer,
                translation: None,
            },
            CompensatorOptions {
                gauge,
                sensor: config.rig.inclinometer,
                ..CompensatorOptions::default()
            },
        )
        .map_err(comp_err("verification reference state".into()))
    };
    let eq15 = compensator(HeadingGauge::SameHeading)?;
    let no_twist = compensator(HeadingGauge::NoTwist)?;
    let mut rows = Vec::with_capacity(config.steps);
    for step in 1..=config.steps {
        let u1: f64 = rng.random();
        let u2: f64 = rng.random();
        let u3: f64 = rng.random();
        let heading = config.heading + config.heading_change * (2.0 * u3 - 1.0);
        let pose = rig.stand_pose(lo + (hi - lo) * u1, TAU * u2, heading);
        let obs = rig.observe(&pose, &mut rng)?;
        let reference = resect_pose(&ds, &obs, step)?.rotation;
        let item = || format!("verification posture {step}");
        let compensated = eq15
            .compensate(&obs.inclinometer)
            .map_err(comp_err(item()))?
            .rotation;
        let compensated_no_twist = no_twist
            .compensate(&obs.inclinometer)
            .map_err(comp_err(item()))?
            .rotation;
        let axis_ref = spin_axis_in_h(&reference);
        rows.push(VerificationRow {
            step,
            truth: pose.rotation.euler_zyx(),
            reference: reference.euler_zyx(),
            compensated: compensated.euler_zyx(),
            compensated_no_twist: compensated_no_twist.euler_zyx(),
            tilt_change: angle(&axis_old, &axis_ref),
            tilt_error: angle(&compensated.z_image(), &reference.z_image()),
        });
    }
    Ok(VerificationTable {
        r_ti: report.rotation,
        r_ti_sigma: report.sigma,
        r_ti_truth: rig.r_ti(),
        initial: r_old.euler_zyx(),
        rows,
    })
}
