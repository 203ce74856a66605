//! The `optimal` backend: maximum-likelihood R_TI.
//!
//! # Model
//! Each posture gives the pair `(u_T,n, u_I,n)` with `u_I,n = R_TI u_T,n` (paper eq. 9)
//! and independent errors: `u_T,n` from resection (`Σ_uT,n = [u_T]× Σ_δ,n [u_T]×ᵀ`),
//! `u_I,n` from the reading (`Σ_uI,n = J Σ_αβ Jᵀ`). The misfit `r_n = R u_T,n − u_I,n`
//! has covariance `C_n = Σ_uI,n + R Σ_uT,n Rᵀ` (rank 2, in the plane orthogonal to
//! `u_I,n`). The mechanical adjustment is one more pair, `(e_z, u_I,ca)`, weighted by its
//! own σ — never a hard constraint.
//!
//! 1. **Closed form** — the weighted Wahba problem
//!    `max_R tr(Rᵀ Σ w_n u_I,n u_T,nᵀ)`, `w_n = 2 / tr C_n`, solved by the polar
//!    decomposition (SVD) of the attitude profile matrix.
//! 2. **Maximum likelihood on SO(3)** — Gauss–Newton on `R ← exp([δ]×) R` minimising
//!    `ρᵀ C⁻¹ ρ`, `ρ_n = B_nᵀ r_n` the 2-vector misfit in a basis `B_n` of the plane
//!    orthogonal to `u_I,n`, `C` the covariance of the stacked `ρ` — block diagonal, or,
//!    when the problem has [`CommonErrors`](crate::calibration::CommonErrors) (target
//!    positions, tilt of H, which correlate all postures), `C = D + U Uᵀ` with `D`
//!    block diagonal and `U` (2N × m) from the square-root sensitivities: applied by
//!    Woodbury, `C⁻¹ = D⁻¹ − D⁻¹U (I + UᵀD⁻¹U)⁻¹ UᵀD⁻¹`, or through the Cholesky
//!    factor of the 2N × 2N `C`, whichever side is smaller — linear in the number of
//!    targets and of postures, never an m × m covariance.
//! 3. **Covariance** — `(Jᵀ C⁻¹ J)⁻¹`, `J_n = −B_nᵀ [R u_T,n]×`: the Cramér–Rao bound of
//!    this model at the estimate ([`covariance_at`] evaluates it at any rotation).
//!
//! # Requirements
//! At least two postures whose spin axes differ (tilt spread above
//! [`MIN_TILT_SPREAD`](crate::calibration::MIN_TILT_SPREAD)).
//!
//! # Reference
//! Paper eq. 9 (the pairs), eq. 5 and 12 (the mechanical adjustment, here weighted);
//! Wahba (1965); Markley, "Attitude determination using vector observations and the
//! singular value decomposition" (1988).
//!
//! # Model test
//! The report's [`fit`](crate::calibration::CalibrationReport::fit) is the test of
//! `Ω = ρᵀ C⁻¹ ρ` at this solution, χ² with `2N (+2) − 3` degrees of freedom.
//!
//! # Errors
//! [`CalibrationError::TooFewPostures`], [`CalibrationError::Degenerate`],
//! [`CalibrationError::NotConverged`].

use super::CalibrationBackend;
use crate::calibration::error::CalibrationError;
use crate::calibration::misfit::{
    invert, ml_outcome, normal_equations, pairs, wahba, MlSettings, Weights,
};
use crate::calibration::problem::{CalibrationProblem, CalibrationSensor};
use crate::calibration::report::CalibrationReport;
use crate::frames::{Rotation, I, T};
use crate::invalid::Invalid;
use nalgebra::Matrix3;
use std::sync::Arc;

/// Settings of the `optimal` backend.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Optimal {
    /// Gauss–Newton iterations at most. Default 20: it converges in 2–4 from the closed
    /// form (the misfits are tiny).
    pub max_iterations: usize,
    /// Stop when the step is below this (rad). Default 1e-10: Gauss–Newton converges
    /// quadratically here (tiny misfits), so the step after one of 1e-10 would be below
    /// round-off.
    pub step_tolerance: f64,
    /// Variance floor (rad²) for a misfit whose covariance is zero (noise-free data).
    /// Default 1e-24 (σ = 1e-12 rad): keeps the weights finite without changing any
    /// real noise model.
    pub variance_floor: f64,
}

impl Default for Optimal {
    fn default() -> Self {
        Self {
            max_iterations: 20,
            step_tolerance: 1e-10,
            variance_floor: 1e-24,
        }
    }
}

impl Optimal {
    pub(crate) fn settings(&self) -> MlSettings {
        MlSettings {
            max_iterations: self.max_iterations,
            step_tolerance: self.step_tolerance,
            variance_floor: self.variance_floor,
        }
    }
}

/// The weighted Wahba solution of a problem (the closed form of `optimal`).
pub(crate) fn closed_form<S: CalibrationSensor>(
    problem: &CalibrationProblem<S>,
) -> Result<Rotation<T, I>, CalibrationError> {
    wahba(&pairs(problem), Optimal::default().variance_floor)
}

/// The covariance `(Jᵀ C⁻¹ J)⁻¹` of the maximum-likelihood R_TI at `rotation`, for the
/// geometry and noise of `problem` (common errors included). Evaluated at the true
/// rotation with the true geometry, it is the Cramér–Rao bound of this model.
///
/// # Errors
/// A singular information matrix (postures that do not determine R_TI).
pub fn covariance_at<S: CalibrationSensor>(
    problem: &CalibrationProblem<S>,
    rotation: &Rotation<T, I>,
) -> Result<Matrix3<f64>, CalibrationError> {
    let pairs = pairs(problem);
    let weights = Weights::at(problem, &pairs, rotation, Optimal::default().variance_floor)?;
    let (h, _, _) = normal_equations(&pairs, rotation, &weights);
    invert(&h)
}

impl<S: CalibrationSensor> CalibrationBackend<S> for Optimal {
    fn name(&self) -> &'static str {
        "optimal"
    }

    fn solve_from(
        &self,
        problem: &CalibrationProblem<S>,
        start: Option<&Rotation<T, I>>,
    ) -> Result<CalibrationReport, CalibrationError> {
        let obs = problem.check_common("optimal", 2)?;
        if !(self.variance_floor > 0.0) || !(self.step_tolerance > 0.0) {
            return Err(CalibrationError::BadSetting {
                item: "optimal",
                reason: Invalid::Required("variance_floor and step_tolerance must be positive"),
            });
        }
        // The problem's own maximum-likelihood solution (computed once, shared with
        // every report) when this is it: the default settings from the default start.
        let ml = if start.is_none() && self.settings() == Optimal::default().settings() {
            problem.ml()?
        } else {
            Arc::new(ml_outcome(problem, start.copied(), &self.settings())?)
        };
        if !ml.solution.termination.converged() {
            return Err(CalibrationError::NotConverged {
                backend: "optimal",
                termination: ml.solution.termination,
            });
        }
        let cov = match ml.diagnostics.ml_covariance {
            Some(c) => c,
            None => invert(&ml.solution.information)?,
        };
        Ok(CalibrationReport::assemble_ml(
            "optimal",
            problem,
            &ml,
            Some(cov),
            obs,
        ))
    }
}
