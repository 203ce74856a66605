//! The `penalty-lm` backend: the paper's eq. 13 by Levenberg–Marquardt.
//!
//! # Objective (paper eq. 13)
//! Over the nine entries `x = vec(R)` (row-major, `r_i1 … r_i9`):
//!
//! ```text
//!   E(x) = Σ_n ‖F_n‖² + M Σ_{j=1..6} f_j² + N Σ_j h_j²
//! ```
//!
//! - `F_n = R u_T,n − u_I,n` — eq. 10, the misfit of eq. 9 ([`doc::model`](crate::doc::model#rotation-between-transmitter-and-inclinometer)'s form: eq. 10's
//!   `−cos θ sin γ`, `sin θ`, `cos θ cos γ` are the components of `u_I,n`);
//! - `f_1..3 = ‖row_i‖² − 1`, `f_4..6 = row_i · row_k` — eq. 11, orthonormality;
//! - `h = R e_z − u_I,ca` — eq. 12, the mechanical adjustment, in [`doc::model`](crate::doc::model#rotation-between-transmitter-and-inclinometer)'s
//!   convention (eq. 12's `arcsin(r_i6) = θ_ca`, `arctan(−r_i3/r_i9) = γ_ca` fix the same
//!   third column; the component form is smooth and needs no branch of arctan).
//!
//! Minimised by Levenberg–Marquardt with Marquardt's diagonal scaling and Nielsen's
//! damping update (Moré 1978, the paper's ref. 12), started from [`Linear`](super::Linear).
//! The result is projected onto SO(3) (it is within `O(1/M)` of it).
//!
//! # Penalty factors
//! `M = 1e6` and `N = 1e6` by default. The misfits are of the order of the noise
//! (1e-5 rad), so these make the orthonormality error `O(√N_postures · σ / M)` ≈ 4e-11
//! and hold the mechanical constraint to `O(1e-11)` rad — the paper's intent (constraints) without the condition
//! number (≈ M / (N_postures · tilt²) ≈ 1e10) losing the solution's digits. As `M, N`
//! grow the estimate approaches the exact constrained minimiser of
//! [`Constrained`](super::Constrained).
//!
//! Held this hard, the mechanical adjustment pins roll and pitch of R_TI to that one
//! reading's own error (≈ 2″): the report's σ shows it, and a warning says so.
//!
//! # Implementation
//! A problem of the crate's engine ([`crate::lsq`], on R⁹): the data rows are reduced
//! once by a QR of the shared matrix `U`, so every iteration forms and factors a
//! fixed-size 9×9 system from 15 rows, with no allocation whatever the number of
//! postures, and the final normal matrix gives the covariance. The normal equations
//! square J's condition (≈ 2√M / (√N_postures · tilt) ≈ 1e4 by default, so ≈ 1e8): the
//! steps lose digits, not the solution, whose accuracy is set by the residuals each
//! iteration evaluates exactly.
//!
//! # Uncertainty
//! First-order, by the implicit-function theorem on the Gauss–Newton normal equations:
//! `δx = (JᵀJ)⁻¹ Jᵀ (∂ρ/∂data) δdata`, projected onto the rotation's tangent space.
//!
//! # Requirements
//! Two postures with distinct spin axes. The start is [`Linear`](super::Linear)'s
//! solution, or, where `linear` refuses the geometry (spin axes varying along one
//! horizontal direction only), the weighted Wahba closed form of
//! [`Optimal`](super::Optimal): a start three of whose entries were set by noise would
//! leave the iteration in a wrong valley of the penalty.
//!
//! # Errors
//! [`CalibrationError::TooFewPostures`], [`CalibrationError::Degenerate`];
//! [`CalibrationError::BadSetting`] for non-positive factors;
//! [`CalibrationError::NotConverged`] when the iteration ends without converging.

use super::influence::{covariance, Influence};
use super::linear::{solve_linear, Linear};
use super::CalibrationBackend;
use crate::calibration::error::CalibrationError;
use crate::calibration::problem::{CalibrationProblem, CalibrationSensor};
use crate::calibration::report::CalibrationReport;
use crate::calibration::warning::DegeneracyReason;
use crate::frames::{Rotation, I, T};
use crate::invalid::Invalid;
use crate::lsq::{
    self, Acceptance, DampingUpdate, LeastSquares, NormalEquations, Options, Scaling,
};
use nalgebra::{DMatrix, Matrix3, SMatrix, SVector, Vector3};

type V9 = SVector<f64, 9>;
type V15 = SVector<f64, 15>;
type J15 = SMatrix<f64, 15, 9>;

/// The data rows reduced by one QR (see `PenaltyLm::reduce`).
struct Reduced {
    r_u: Matrix3<f64>,
    c: Matrix3<f64>,
    rest: f64,
}

/// Settings of the `penalty-lm` backend.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PenaltyLm {
    /// M, the orthonormality penalty (eq. 13). Default 1e6 (see the module docs).
    pub orthonormality_penalty: f64,
    /// N, the mechanical-adjustment penalty (eq. 13). Default 1e6.
    pub mechanical_penalty: f64,
    /// Iteration limit. Default 200.
    pub max_iterations: usize,
    /// Relative step tolerance (MINPACK's xtol) on the undamped Gauss–Newton step.
    /// Default 1e-13: well below the 1e-9 rad asked of the result, above the round-off
    /// floor ε · cond J.
    pub step_tolerance: f64,
    /// Relative cost-decrease tolerance (MINPACK's ftol). Default 1e-20: below round-off,
    /// so the step test ends the iteration.
    pub cost_tolerance: f64,
    /// Gradient tolerance on `‖Jᵀρ‖∞` (MINPACK's gtol). Default 1e-30.
    pub gradient_tolerance: f64,
}

impl Default for PenaltyLm {
    fn default() -> Self {
        Self {
            orthonormality_penalty: 1e6,
            mechanical_penalty: 1e6,
            max_iterations: 200,
            step_tolerance: 1e-13,
            cost_tolerance: 1e-20,
            gradient_tolerance: 1e-30,
        }
    }
}

fn mat(x: &V9) -> Matrix3<f64> {
    Matrix3::new(x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8])
}

impl PenaltyLm {
    /// The data rows (eq. 10 and √N·eq. 12) are linear in `x` and share, for each row
    /// `x_i` of R, the matrix `U = [u_T,1ᵀ; …; u_T,Nᵀ; √N e_zᵀ]`: one QR of `U` reduces them
    /// to `‖R_U x_i − c_i‖² + rest_i` (`R_U` 3×3, `c_i = (Q_Uᵀ b_i)₁..₃`), so each
    /// iteration works on 15 rows whatever the number of postures.
    fn reduce<S: CalibrationSensor>(
        &self,
        problem: &CalibrationProblem<S>,
    ) -> Result<Reduced, CalibrationError> {
        let np = problem.postures().len();
        let nm = usize::from(problem.mechanical().is_some());
        let rows = np + nm;
        let mut u = DMatrix::<f64>::zeros(rows, 3);
        let mut b = DMatrix::<f64>::zeros(rows, 3);
        for (n, p) in problem.postures().iter().enumerate() {
            for k in 0..3 {
                u[(n, k)] = p.u_t[k];
                b[(n, k)] = p.u_i.direction[k];
            }
        }
        if let Some(ca) = problem.mechanical() {
            let sn = self.mechanical_penalty.sqrt();
            u[(np, 2)] = sn;
            for k in 0..3 {
                b[(np, k)] = sn * ca.direction[k];
            }
        }
        let qr = u.qr();
        qr.q_tr_mul(&mut b);
        let ru = qr.r();
        if ru.nrows() < 3 {
            return Err(CalibrationError::TooFewPostures {
                backend: "penalty-lm",
                needed: 3,
                got: np,
            });
        }
        let r_u = Matrix3::from_fn(|i, j| ru[(i, j)]);
        let c = Matrix3::from_fn(|i, j| b[(i, j)]); // column j = c_j (for row j of R)
                                                    // The part of the data no R can fit: the rows of Qᵀb below the third.
        let rest = b.rows(3, rows - 3).norm_squared();
        Ok(Reduced { r_u, c, rest })
    }

    /// The reduced residual vector (R_U x_i − c_i for i = 1..3, then √M·eq. 11) and its
    /// Jacobian at `x`; the cost is `‖ρ‖² + rest`.
    fn residuals(&self, red: &Reduced, x: &V9) -> (J15, V15) {
        let mut j = J15::zeros();
        let mut r = V15::zeros();
        let m = mat(x);
        for i in 0..3 {
            let xi = m.row(i).transpose();
            let ri = red.r_u * xi - red.c.column(i);
            for k in 0..3 {
                r[3 * i + k] = ri[k];
                for c in 0..3 {
                    j[(3 * i + k, 3 * i + c)] = red.r_u[(k, c)];
                }
            }
        }
        // eq. 11
        let sm = self.orthonormality_penalty.sqrt();
        let row = |i: usize| m.row(i).transpose();
        let mut k = 9;
        for i in 0..3 {
            r[k] = sm * (row(i).norm_squared() - 1.0);
            for c in 0..3 {
                j[(k, 3 * i + c)] = 2.0 * sm * row(i)[c];
            }
            k += 1;
        }
        for (i, l) in [(0usize, 1usize), (0, 2), (1, 2)] {
            r[k] = sm * row(i).dot(&row(l));
            for c in 0..3 {
                j[(k, 3 * i + c)] = sm * row(l)[c];
                j[(k, 3 * l + c)] = sm * row(i)[c];
            }
            k += 1;
        }
        (j, r)
    }

    /// The engine's settings for these tolerances (see [`crate::lsq`]): Nielsen's
    /// damping from 1e-9 with Moré's running-maximum scaling, gain ratio 1e-4, and the
    /// round-off shortcut (a step below 1e-8 of `‖x‖` is taken without the gain test).
    fn options(&self) -> Options {
        Options {
            max_iterations: self.max_iterations,
            initial_damping: 1e-9,
            max_damping: 1e30,
            damping_update: DampingUpdate::Nielsen,
            acceptance: Acceptance::GainRatio(1e-4),
            scaling: Scaling::DiagonalMax,
            step_tolerance: self.step_tolerance,
            gradient_tolerance: self.gradient_tolerance,
            cost_tolerance: self.cost_tolerance,
            untested_step_below: Some(1e-8),
            ..Options::default()
        }
    }
}

/// Eq. 13 on the reduced rows, as a problem of the engine on R⁹.
struct Penalty<'a> {
    backend: &'a PenaltyLm,
    red: &'a Reduced,
}

impl LeastSquares<9> for Penalty<'_> {
    type Param = V9;
    fn normal_equations(&mut self, x: &V9) -> Option<NormalEquations<9>> {
        let (j, r) = self.backend.residuals(self.red, x);
        let mut ne = NormalEquations::from_residuals(&r, &j);
        ne.cost += self.red.rest;
        Some(ne)
    }
    /// Relative to `‖x‖` (MINPACK's xtol).
    fn step_size(&self, x: &V9, delta: &V9) -> f64 {
        delta.norm() / x.norm().max(f64::MIN_POSITIVE)
    }
}

impl<S: CalibrationSensor> CalibrationBackend<S> for PenaltyLm {
    fn name(&self) -> &'static str {
        "penalty-lm"
    }

    fn solve_from(
        &self,
        problem: &CalibrationProblem<S>,
        start: Option<&Rotation<T, I>>,
    ) -> Result<CalibrationReport, CalibrationError> {
        let obs = problem.check_common("penalty-lm", 3)?;
        for (item, v) in [
            ("penalty-lm M", self.orthonormality_penalty),
            ("penalty-lm N", self.mechanical_penalty),
        ] {
            if !(v > 0.0) || !v.is_finite() {
                return Err(CalibrationError::BadSetting {
                    item,
                    reason: Invalid::NotPositiveFinite {
                        value: v,
                        what: "penalty factor",
                    },
                });
            }
        }
        // Start: the linear solution, projected (paper: "the linear solution to eq. 9").
        // Where the linear solution is refused (spin axes varying along one horizontal
        // direction only: three of its entries set by noise) the start is the weighted
        // Wahba closed form, valid whenever two spin axes differ.
        let r0: Rotation<T, I> = match start {
            Some(s) => *s,
            None => match solve_linear(problem, Linear::default().min_reciprocal_condition) {
                Ok((r_lin, _)) => Rotation::nearest(&r_lin, "linear start")?,
                Err(CalibrationError::Degenerate(_)) => super::optimal::closed_form(problem)?,
                Err(e) => return Err(e),
            },
        };
        let m0 = r0.matrix();
        let x = V9::from_row_slice(&[
            m0[(0, 0)],
            m0[(0, 1)],
            m0[(0, 2)],
            m0[(1, 0)],
            m0[(1, 1)],
            m0[(1, 2)],
            m0[(2, 0)],
            m0[(2, 1)],
            m0[(2, 2)],
        ]);
        let red = self.reduce(problem)?;
        let mut lsq = Penalty {
            backend: self,
            red: &red,
        };
        let sol = lsq::solve(&mut lsq, x, &self.options()).map_err(|error| {
            CalibrationError::Degenerate(DegeneracyReason::Engine {
                backend: "penalty-lm",
                error,
            })
        })?;
        let (x, iterations, termination, cost) =
            (sol.x, sol.iterations, sol.termination, sol.normal.cost);
        if !termination.converged() {
            return Err(CalibrationError::NotConverged {
                backend: "penalty-lm",
                termination,
            });
        }
        let rot: Rotation<T, I> = Rotation::nearest(&mat(&x), "penalty-lm solution")?;
        // First-order influence: δx = (JᵀJ)⁻¹ Jᵀ_data e (through the Cholesky factor of
        // the final normal matrix), then δ = vex(asym(δX Rᵀ)).
        let ch = sol.normal.hessian.cholesky();
        let solve_h = |g: &V9| -> Option<V9> {
            let y = ch.as_ref()?.solve(g);
            y.iter().all(|v| v.is_finite()).then_some(y)
        };
        let rm = *rot.matrix();
        let to_delta = |dx: &V9| {
            let e = mat(dx) * rm.transpose();
            let a = (e - e.transpose()) * 0.5;
            Vector3::new(a[(2, 1)], a[(0, 2)], a[(1, 0)])
        };
        let singular = || {
            CalibrationError::Degenerate(DegeneracyReason::SingularJacobian {
                backend: "penalty-lm",
            })
        };
        let column_map = |grad: &dyn Fn(usize) -> V9| -> Result<Matrix3<f64>, CalibrationError> {
            let mut a = Matrix3::zeros();
            for k in 0..3 {
                a.set_column(k, &to_delta(&solve_h(&grad(k)).ok_or_else(singular)?));
            }
            Ok(a)
        };
        let postures = problem
            .postures()
            .iter()
            .map(|p| {
                column_map(&|k| {
                    // Jᵀ of F_n for a unit error e_k: entries (k, j) = u_j
                    let mut g = V9::zeros();
                    for c in 0..3 {
                        g[3 * k + c] = p.u_t[c];
                    }
                    g
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let mechanical = match problem.mechanical() {
            None => None,
            Some(_) => {
                let n = self.mechanical_penalty;
                Some(column_map(&|k| {
                    let mut g = V9::zeros();
                    g[3 * k + 2] = n;
                    g
                })?)
            }
        };
        let inf = Influence {
            postures,
            mechanical,
        };
        let cov = covariance(problem, &rot, &inf);
        let mut report = CalibrationReport::assemble(
            "penalty-lm",
            problem,
            rot,
            Some(cov),
            iterations,
            cost,
            termination,
            obs,
        );
        if problem.mechanical().is_some() && self.mechanical_penalty >= 1e2 {
            warn_hard_mechanical(&mut report, problem);
        }
        Ok(report)
    }
}

/// The warning for backends that hold the mechanical adjustment (nearly) exactly.
pub(crate) fn warn_hard_mechanical<S: CalibrationSensor>(
    report: &mut CalibrationReport,
    problem: &CalibrationProblem<S>,
) {
    report
        .warnings
        .push(crate::calibration::Warning::HardConstraintPinsRollPitch {
            sigma: problem.noise().mechanical_adjustment,
        });
}
