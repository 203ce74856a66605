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
//!    orthogonal to `u_I,n`, `C` the covariance of the stacked `ρ` — block diagonal, or
//!    full when the problem has [`CommonErrors`](crate::calibration::CommonErrors)
//!    (target positions, tilt of H), which correlate all postures.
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
//! # Errors
//! [`CalibrationError::TooFewPostures`], [`CalibrationError::Degenerate`].

use super::CalibrationBackend;
use crate::calibration::error::CalibrationError;
use crate::calibration::problem::CalibrationProblem;
use crate::calibration::report::CalibrationReport;
use crate::frames::{skew, Rotation, I, T};
use crate::termination::Termination;
use nalgebra::{DMatrix, DVector, Matrix2, Matrix3, Matrix3x2, Vector3};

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

/// A basis of the plane orthogonal to unit `u` (3×2, orthonormal columns).
pub(crate) fn tangent_basis(u: &Vector3<f64>) -> Matrix3x2<f64> {
    let a = if u.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let b1 = u.cross(&a).normalize();
    let b2 = u.cross(&b1);
    Matrix3x2::from_columns(&[b1, b2])
}

/// One pair of the weighted problem.
struct Pair {
    u_t: Vector3<f64>,
    u_i: Vector3<f64>,
    basis: Matrix3x2<f64>,
    sigma_t: Matrix3<f64>,
    sigma_i: Matrix3<f64>,
}

fn pairs(problem: &CalibrationProblem) -> Vec<Pair> {
    let mut v: Vec<Pair> = problem
        .postures()
        .iter()
        .map(|p| Pair {
            u_t: p.u_t,
            u_i: p.u_i.direction,
            basis: tangent_basis(&p.u_i.direction),
            sigma_t: p.u_t_covariance,
            sigma_i: p.u_i.covariance,
        })
        .collect();
    if let Some(m) = problem.mechanical() {
        v.push(Pair {
            u_t: Vector3::z(),
            u_i: m.direction,
            basis: tangent_basis(&m.direction),
            sigma_t: Matrix3::zeros(),
            sigma_i: m.covariance,
        });
    }
    v
}

/// The weighted Wahba solution: the rotation maximising `tr(Rᵀ Σ w u_I u_Tᵀ)`.
fn wahba(pairs: &[Pair], floor: f64) -> Result<Rotation<T, I>, CalibrationError> {
    let mut b = Matrix3::zeros();
    for p in pairs {
        let var = ((p.sigma_t.trace() + p.sigma_i.trace()) / 2.0).max(floor);
        b += p.u_i * p.u_t.transpose() / var;
    }
    Ok(Rotation::nearest(&b, "attitude profile matrix")?)
}

/// The weights of the stacked 2-vector misfits: the inverse of their covariance,
/// block diagonal or (with common errors) full.
enum Weights {
    Blocks(Vec<Matrix2<f64>>),
    Full(nalgebra::Cholesky<f64, nalgebra::Dyn>),
}

impl Weights {
    /// The weights at rotation `r`: `C_n = Σ_uI,n + R Σ_uT,n Rᵀ` in each pair's basis,
    /// plus `G Σ_e Gᵀ` for the common errors. They depend on `r` only to second order,
    /// so a solve evaluates them once, at its start.
    fn at(
        problem: &CalibrationProblem,
        pairs: &[Pair],
        r: &Rotation<T, I>,
        floor: f64,
    ) -> Result<Self, CalibrationError> {
        let m = r.matrix();
        let blocks: Vec<Matrix2<f64>> = pairs
            .iter()
            .map(|p| {
                let c = p.sigma_i + m * p.sigma_t * m.transpose();
                let mut c2: Matrix2<f64> = p.basis.transpose() * c * p.basis;
                c2[(0, 0)] += floor;
                c2[(1, 1)] += floor;
                c2
            })
            .collect();
        match problem.common_errors() {
            None => blocks
                .iter()
                .map(|c2| {
                    c2.try_inverse()
                        .ok_or_else(|| CalibrationError::Degenerate {
                            reason: "a pair's covariance is singular".into(),
                        })
                })
                .collect::<Result<Vec<_>, _>>()
                .map(Weights::Blocks),
            Some(common) => {
                // Full covariance of the stacked 2-vectors: block diagonal + G Σ_e Gᵀ,
                // ρ_n's error from e being B_nᵀ R [u_T]× S_n e (the sign is irrelevant).
                let np = pairs.len();
                let dim = 2 * np;
                let ne = common.covariance.nrows();
                let mut c = DMatrix::<f64>::zeros(dim, dim);
                for (k, c2) in blocks.iter().enumerate() {
                    c.view_mut((2 * k, 2 * k), (2, 2)).copy_from(c2);
                }
                let mut gmat = DMatrix::<f64>::zeros(dim, ne);
                for (k, (p, s)) in problem
                    .postures()
                    .iter()
                    .zip(&common.sensitivities)
                    .enumerate()
                {
                    let k3 = pairs[k].basis.transpose() * m * skew(&p.u_t);
                    let k3d = DMatrix::from_column_slice(2, 3, k3.as_slice());
                    gmat.view_mut((2 * k, 0), (2, ne)).copy_from(&(k3d * s));
                }
                // G Σ_e Gᵀ = (G L)(G L)ᵀ with L the problem's square root of Σ_e,
                // multiplied skipping its zeros (diagonal for the targets).
                match problem.common_sqrt() {
                    Some(l) => {
                        let mut gl = DMatrix::<f64>::zeros(dim, ne);
                        for j in 0..ne {
                            for i in 0..ne {
                                let lij = l[(i, j)];
                                if lij != 0.0 {
                                    gl.column_mut(j).axpy(lij, &gmat.column(i), 1.0);
                                }
                            }
                        }
                        c += &gl * gl.transpose();
                    }
                    None => c += &gmat * &common.covariance * gmat.transpose(),
                }
                c.cholesky()
                    .map(Weights::Full)
                    .ok_or_else(|| CalibrationError::Degenerate {
                        reason: "the covariance of the pairs is not positive definite".into(),
                    })
            }
        }
    }
}

/// Gauss–Newton normal equations at `r` with fixed weights: (H, g, cost).
fn normal_equations(
    pairs: &[Pair],
    r: &Rotation<T, I>,
    weights: &Weights,
) -> (Matrix3<f64>, Vector3<f64>, f64) {
    let m = r.matrix();
    let mut h = Matrix3::zeros();
    let mut g = Vector3::zeros();
    let mut cost = 0.0;
    match weights {
        Weights::Blocks(w) => {
            for (p, w) in pairs.iter().zip(w) {
                let v = m * p.u_t;
                let rh = p.basis.transpose() * (v - p.u_i);
                let j = -(p.basis.transpose() * skew(&v));
                let wj = w * j;
                h += j.transpose() * wj;
                g += wj.transpose() * rh;
                cost += (rh.transpose() * w * rh)[(0, 0)];
            }
        }
        Weights::Full(chol) => {
            let dim = 2 * pairs.len();
            let mut jd = DMatrix::<f64>::zeros(dim, 3);
            let mut rd = DVector::<f64>::zeros(dim);
            for (k, p) in pairs.iter().enumerate() {
                let v = m * p.u_t;
                rd.rows_mut(2 * k, 2)
                    .copy_from(&(p.basis.transpose() * (v - p.u_i)));
                jd.view_mut((2 * k, 0), (2, 3))
                    .copy_from(&(-(p.basis.transpose() * skew(&v))));
            }
            let wj = chol.solve(&jd);
            let wr = chol.solve(&rd);
            let hd = jd.transpose() * &wj;
            let gd = jd.transpose() * &wr;
            h = Matrix3::from_iterator(hd.iter().copied());
            g = Vector3::new(gd[0], gd[1], gd[2]);
            cost = rd.dot(&wr);
        }
    }
    (h, g, cost)
}

fn invert(h: &Matrix3<f64>) -> Result<Matrix3<f64>, CalibrationError> {
    h.try_inverse()
        .filter(|x| x.iter().all(|v| v.is_finite()))
        .ok_or_else(|| CalibrationError::Degenerate {
            reason: "the information matrix of R_TI is singular: the postures do not determine it"
                .into(),
        })
}

/// The covariance `(Jᵀ C⁻¹ J)⁻¹` of the maximum-likelihood R_TI at `rotation`, for the
/// geometry and noise of `problem` (common errors included). Evaluated at the true
/// rotation with the true geometry, it is the Cramér–Rao bound of this model.
///
/// # Errors
/// A singular information matrix (postures that do not determine R_TI).
pub fn covariance_at(
    problem: &CalibrationProblem,
    rotation: &Rotation<T, I>,
) -> Result<Matrix3<f64>, CalibrationError> {
    let pairs = pairs(problem);
    let weights = Weights::at(problem, &pairs, rotation, Optimal::default().variance_floor)?;
    let (h, _, _) = normal_equations(&pairs, rotation, &weights);
    invert(&h)
}

impl CalibrationBackend for Optimal {
    fn name(&self) -> &'static str {
        "optimal"
    }

    fn solve_from(
        &self,
        problem: &CalibrationProblem,
        start: Option<&Rotation<T, I>>,
    ) -> Result<CalibrationReport, CalibrationError> {
        let obs = problem.check_common("optimal", 2)?;
        if !(self.variance_floor > 0.0) || !(self.step_tolerance > 0.0) {
            return Err(CalibrationError::BadSetting {
                item: "optimal",
                reason: "variance_floor and step_tolerance must be positive".into(),
            });
        }
        let pairs = pairs(problem);
        let mut r = match start {
            Some(s) => *s,
            None => wahba(&pairs, self.variance_floor)?,
        };
        let mut termination = Termination::MaxIterations {
            limit: self.max_iterations,
        };
        let mut iterations = 0;
        // The weights are evaluated at the start and again wherever the estimate has
        // moved by more than REWEIGHT from where they were evaluated.
        const REWEIGHT: f64 = 1e-6;
        let mut weighted_at = r;
        let mut weights = Weights::at(problem, &pairs, &r, self.variance_floor)?;
        let (mut h, mut g, mut cost) = normal_equations(&pairs, &r, &weights);
        while iterations < self.max_iterations {
            if r.angle_to(&weighted_at) > REWEIGHT {
                weighted_at = r;
                weights = Weights::at(problem, &pairs, &r, self.variance_floor)?;
                (h, g, cost) = normal_equations(&pairs, &r, &weights);
            }
            iterations += 1;
            let full = -(invert(&h)? * g);
            let size = full.norm();
            // Converged when the Gauss–Newton step is below tolerance.
            let predicted = -g.dot(&full);
            if size < self.step_tolerance && r.angle_to(&weighted_at) <= REWEIGHT {
                termination = Termination::StepSmall {
                    step: size,
                    threshold: self.step_tolerance,
                };
                break;
            }
            // Backtracking line search: from a far start (`solve_from`) a full
            // Gauss–Newton step can overshoot.
            let mut t = 1.0;
            let mut accepted = None;
            for _ in 0..40 {
                let candidate = r.retract(&(full * t));
                let (h2, g2, cost2) = normal_equations(&pairs, &candidate, &weights);
                // Near the solution the cost's change is round-off: the Gauss–Newton
                // step is taken without the test.
                if cost2 <= cost - 1e-4 * t * predicted
                    || t * size < super::constrained::QUADRATIC_REGIME
                {
                    accepted = Some((candidate, h2, g2, cost2));
                    break;
                }
                t *= 0.5;
            }
            match accepted {
                Some((c, h2, g2, cost2)) => {
                    r = c;
                    h = h2;
                    g = g2;
                    cost = cost2;
                    if t * size < self.step_tolerance && r.angle_to(&weighted_at) <= REWEIGHT {
                        termination = Termination::StepSmall {
                            step: t * size,
                            threshold: self.step_tolerance,
                        };
                        break;
                    }
                }
                None => {
                    termination = Termination::NoProgress {
                        damping: 1.0 / t,
                        limit: 2f64.powi(40),
                    };
                    break;
                }
            }
        }
        let cov = invert(&h)?;
        Ok(CalibrationReport::assemble(
            "optimal",
            problem,
            r,
            Some(cov),
            iterations,
            cost,
            termination,
            obs,
        ))
    }
}
