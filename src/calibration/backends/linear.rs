//! The `linear` backend: the closed-form initializer.
//!
//! # Method
//! Paper eq. 9, `R_TI u_T,n = u_I,n`, is linear in the nine entries of R_TI. Stacked over
//! the postures it is `(I₃ ⊗ U) vec(R) = vec(U_I)` with `U` the N×3 matrix of the
//! `u_T,nᵀ`: three least-squares problems sharing `U`, whose solution is
//!
//! ```text
//!   R_lin = (Σ w_n u_I,n u_T,nᵀ) (Σ w_n u_T,n u_T,nᵀ)⁻¹
//! ```
//!
//! The mechanical adjustment adds its rows, the pair `(e_z, u_I,ca)` (paper eq. 5) with
//! weight `σ_I² / σ_ca²` relative to a posture. `R_TI` is the rotation nearest to
//! `R_lin` (polar decomposition).
//!
//! # Uncertainty
//! First-order: `δR_lin = Σ w_n e_n u_T,nᵀ M⁻¹` with `e_n = δu_I,n − R δu_T,n`, and the
//! polar factor takes its antisymmetric part, so `δ = Σ ½ [q_n]× e_n`,
//! `q_n = w_n R M⁻¹ u_T,n` (see [`influence`](super::influence)).
//!
//! # Requirements
//! At least three postures whose `u_T,n` (with `e_z` of the mechanical pair) span R³:
//! with small tilts `M` is ill-conditioned in the two horizontal directions, which is why
//! the paper calls this solution "sensitive to the error introduced by space resection".
//! Spin axes that vary along only one horizontal direction (all tilts about one axis)
//! are refused: see [`Linear::min_reciprocal_condition`].
//!
//! # Reference
//! Paper eq. 9 and the text after it (section 3.4).
//!
//! # Errors
//! [`CalibrationError::TooFewPostures`], [`CalibrationError::Degenerate`].

use super::influence::{covariance, Influence};
use super::CalibrationBackend;
use crate::calibration::error::CalibrationError;
use crate::calibration::problem::{CalibrationProblem, CalibrationSensor};
use crate::calibration::report::CalibrationReport;
use crate::calibration::warning::DegeneracyReason;
use crate::frames::{skew, Rotation, I, T};
use crate::linalg::sym3_eigenvalues;
use crate::termination::Termination;
use nalgebra::{Matrix3, Vector3};

/// The `linear` backend (no settings but the conditioning limit).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Linear {
    /// Refuse when `λ_min / λ_max` of `M = Σ w u_T u_Tᵀ` is below this, or below
    /// `(10 σ̄)²`, `σ̄` the rms per-axis noise of the pairs (`√(mean tr C_n / 2)`).
    ///
    /// `λ_max ≈ N (+ w)` and `λ_min ≈ N s²`, `s` the rms of the spin axes along their
    /// weakest horizontal direction, so the ratio is `≈ s²`: the system is judged on this
    /// normalised scale, and against the noise. A direction along which the `u_T,n`
    /// vary by no more than ten times their noise (e.g. every tilt about one axis, a
    /// levelling base adjusted with one screw) leaves three entries of `R_lin` set by the
    /// noise alone. Default 1e-8 (`s` = 1e-4 rad ≈ 20″, ten times the default 2″).
    pub min_reciprocal_condition: f64,
}

impl Default for Linear {
    fn default() -> Self {
        Self {
            min_reciprocal_condition: 1e-8,
        }
    }
}

/// The linear solution: (R_lin, M⁻¹) or an error.
pub(crate) fn solve_linear<S: CalibrationSensor>(
    problem: &CalibrationProblem<S>,
    min_rcond: f64,
) -> Result<(Matrix3<f64>, Matrix3<f64>), CalibrationError> {
    let mut m = Matrix3::zeros();
    let mut b = Matrix3::zeros();
    for p in problem.postures() {
        m += p.u_t * p.u_t.transpose();
        b += p.u_i.direction * p.u_t.transpose();
    }
    if let Some(ca) = problem.mechanical() {
        let w = problem.mechanical_weight();
        let e = Vector3::z();
        m += e * e.transpose() * w;
        b += ca.direction * e.transpose() * w;
    }
    let ev = sym3_eigenvalues(&m);
    let rc = ev[0] / ev[2];
    let np = problem.postures().len().max(1) as f64;
    let noise2 = problem
        .postures()
        .iter()
        .map(|p| (p.u_i.covariance.trace() + p.u_t_covariance.trace()) / 2.0)
        .sum::<f64>()
        / np;
    let threshold = min_rcond.max(100.0 * noise2);
    if !(rc >= threshold) {
        return Err(CalibrationError::Degenerate(
            DegeneracyReason::SpinAxesInPlane {
                backend: "linear",
                reciprocal_condition: rc,
                threshold,
            },
        ));
    }
    let mi = m.try_inverse().ok_or(CalibrationError::Degenerate(
        DegeneracyReason::SingularNormalMatrix { backend: "linear" },
    ))?;
    Ok((b * mi, mi))
}

impl<S: CalibrationSensor> CalibrationBackend<S> for Linear {
    fn name(&self) -> &'static str {
        "linear"
    }

    fn solve_from(
        &self,
        problem: &CalibrationProblem<S>,
        _start: Option<&Rotation<T, I>>,
    ) -> Result<CalibrationReport, CalibrationError> {
        let obs = problem.check_common("linear", 3)?;
        let (r_lin, mi) = solve_linear(problem, self.min_reciprocal_condition)?;
        let r: Rotation<T, I> = Rotation::nearest(&r_lin, "linear solution")?;
        let rm = r.matrix();
        let postures = problem
            .postures()
            .iter()
            .map(|p| skew(&(rm * mi * p.u_t)) * 0.5)
            .collect();
        let mechanical = problem
            .mechanical()
            .map(|_| skew(&(rm * mi * Vector3::z() * problem.mechanical_weight())) * 0.5);
        let inf = Influence {
            postures,
            mechanical,
        };
        let cov = covariance(problem, &r, &inf);
        let cost = problem
            .postures()
            .iter()
            .map(|p| (rm * p.u_t - p.u_i.direction).norm_squared())
            .sum();
        Ok(CalibrationReport::assemble(
            "linear",
            problem,
            r,
            Some(cov),
            0,
            cost,
            Termination::Direct,
            obs,
        ))
    }
}
