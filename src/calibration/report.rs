//! The result of a rotation calibration, common to all backends.

use super::problem::{CalibrationProblem, Observability, WARN_TILT_SPREAD};
use crate::frames::{EulerZyx, Rotation, I, T};
use crate::linalg::angle_between;
use crate::sensors::ARCSEC;
use crate::termination::Termination;
use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

/// The report warns when the yaw σ that the inclinometer noise alone implies exceeds
/// this (rad): one arc-minute, ten times the roll/pitch σ of a good calibration.
pub const WARN_YAW_SIGMA: f64 = 60.0 * ARCSEC;

/// 1σ of the ZYX Euler angles of R_TI, radians.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EulerSigma {
    /// σ of roll.
    pub roll: f64,
    /// σ of pitch.
    pub pitch: f64,
    /// σ of yaw.
    pub yaw: f64,
}

impl EulerSigma {
    /// The σ of the Euler angles of `r` from the 3×3 covariance of its left
    /// perturbation δ (in I): `J Σ Jᵀ` with `J = ∂(roll, pitch, yaw)/∂δ`. `None` at
    /// gimbal lock or for a non-finite covariance.
    pub fn from_covariance(r: &Rotation<T, I>, covariance: &Matrix3<f64>) -> Option<Self> {
        let j = r.euler_zyx().jacobian_left()?;
        let c = j * covariance * j.transpose();
        let s = |k: usize| {
            let v = c[(k, k)];
            (v >= 0.0 && v.is_finite()).then(|| v.sqrt())
        };
        Some(Self {
            roll: s(0)?,
            pitch: s(1)?,
            yaw: s(2)?,
        })
    }
}

/// A calibration of the transmitter-to-inclinometer rotation.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationReport {
    /// The backend that produced it.
    pub backend: &'static str,
    /// `R_TI`: `p_I = R_TI · p_T`.
    pub rotation: Rotation<T, I>,
    /// Its ZYX Euler angles.
    pub euler: EulerZyx,
    /// Covariance of the left perturbation δ (in I) of R_TI, rad², where the backend
    /// has one.
    pub covariance: Option<Matrix3<f64>>,
    /// 1σ of roll, pitch, yaw from [`covariance`](Self::covariance).
    pub sigma: Option<EulerSigma>,
    /// Per posture, the angle (rad) between `R_TI u_T,n` and `u_I,n` (eq. 9's misfit).
    pub posture_residuals: Vec<f64>,
    /// The same for the mechanical-adjustment pair (`R_TI e_z` against `u_I,ca`).
    pub mechanical_residual: Option<f64>,
    /// Iterations of the backend (0 for a closed form).
    pub iterations: usize,
    /// The backend's final cost (its own objective).
    pub cost: f64,
    /// How the backend ended.
    pub termination: Termination,
    /// How well the postures' tilts determine the rotation.
    pub observability: Observability,
    /// Warnings a user should read (poorly determined yaw, a hard constraint that pins
    /// roll and pitch, …).
    pub warnings: Vec<String>,
}

impl CalibrationReport {
    /// Assembles a report: computes Euler angles, σ, residuals and the warnings the
    /// geometry calls for.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn assemble(
        backend: &'static str,
        problem: &CalibrationProblem,
        rotation: Rotation<T, I>,
        covariance: Option<Matrix3<f64>>,
        iterations: usize,
        cost: f64,
        termination: Termination,
        observability: Observability,
    ) -> Self {
        let r = rotation.matrix();
        let posture_residuals = problem
            .postures()
            .iter()
            .map(|p| angle_between(&(r * p.u_t), &p.u_i.direction))
            .collect();
        let mechanical_residual = problem
            .mechanical()
            .map(|m| angle_between(&r.column(2).into_owned(), &m.direction));
        let sigma = covariance.and_then(|c| EulerSigma::from_covariance(&rotation, &c));
        let mut warnings = Vec::new();
        if observability.tilt_spread < WARN_TILT_SPREAD {
            warnings.push(format!(
                "yaw is poorly determined: the postures' tilt spread is {:.1}″ (rms), below {:.0}″; tilt the levelling base further",
                observability.tilt_spread / ARCSEC,
                WARN_TILT_SPREAD / ARCSEC
            ));
        }
        if observability.tilt_spread >= WARN_TILT_SPREAD
            && observability.yaw_sigma_floor > WARN_YAW_SIGMA
        {
            warnings.push(format!(
                "yaw is poorly determined: with this tilt geometry the inclinometer noise alone leaves σ_yaw ≥ {:.0}″ (above {:.0}″); add postures or tilt further",
                observability.yaw_sigma_floor / ARCSEC,
                WARN_YAW_SIGMA / ARCSEC
            ));
        }
        if !termination.converged() {
            warnings.push(format!(
                "the {backend} backend did not converge: {termination}"
            ));
        }
        Self {
            backend,
            rotation,
            euler: rotation.euler_zyx(),
            covariance,
            sigma,
            posture_residuals,
            mechanical_residual,
            iterations,
            cost,
            termination,
            observability,
            warnings,
        }
    }
}
