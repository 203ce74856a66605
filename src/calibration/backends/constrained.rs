//! The `constrained` backend: eq. 13's objective with orthonormality and the mechanical
//! constraints held exactly, as conic programs solved by Clarabel.
//!
//! # Formulation
//! The objective is eq. 10's, `Σ_n ‖R u_T,n − u_I,n‖²`, over `R ∈ SO(3)` (eq. 11 held
//! exactly) and, when the mechanical adjustment is present, `R e_z = u_I,ca` (eq. 12 held
//! exactly). Only Clarabel's pure-Rust cones are used (zero, nonnegative, second-order);
//! its semidefinite cones would need a system BLAS/LAPACK.
//!
//! **With the mechanical adjustment** every feasible `R` is `R₀ Rz(φ)`, `R₀` any rotation
//! with `R₀ e_z = u_I,ca`. Writing `x = (cos φ, sin φ)`, `R u_T = R₀(x₁ a + x₂ b + c)` is
//! affine in `x` and, on the circle `‖x‖ = 1`, the objective is `const − 2 gᵀx` with
//! `g_1 = Σ (R₀ a_n)·u_I,n`, `g_2 = Σ (R₀ b_n)·u_I,n`. The problem
//!
//! ```text
//!   minimise −gᵀx   subject to  (1, x) ∈ SOC₃
//! ```
//!
//! is its exact convex relaxation: a linear objective over the disk attains its minimum on
//! the boundary, so the relaxation is tight and the one conic program gives the exact
//! constrained minimiser. The solver's point is polished onto the circle
//! (`φ = atan2(x₂, x₁)`).
//!
//! **Without it**, a sequence of second-order-cone trust-region programs on SO(3): at
//! `R_k`, with the stacked misfit `r` and its Jacobian `J` for `R = exp([δ]×) R_k`,
//! `JᵀJ = L Lᵀ`,
//!
//! ```text
//!   minimise t   subject to  (t, Lᵀδ + L⁻¹Jᵀr) ∈ SOC₄,   (Δ, δ) ∈ SOC₄
//! ```
//!
//! Every iterate is a rotation (orthonormality exact); the trust radius Δ follows the
//! ratio of actual to predicted decrease. When the trust-region cone is inactive at the
//! solver's solution, the step is polished by the reduced KKT system (the Gauss–Newton
//! step), as OSQP polishes. The limit is the exact minimiser on SO(3) — the unweighted
//! Wahba solution.
//!
//! # Uncertainty
//! First-order, through the constrained optimality conditions (with the mechanical
//! constraint, only the angle φ about `u_I,ca` is estimated from the postures; the other
//! two components of δ follow the mechanical reading's error exactly).
//!
//! # Requirements
//! Two postures with distinct spin axes.
//!
//! # Errors
//! [`CalibrationError::TooFewPostures`], [`CalibrationError::Degenerate`],
//! [`CalibrationError::Solver`] when Clarabel does not solve a program.

use super::influence::{covariance, Influence};
use super::linear::{solve_linear, Linear};
use super::penalty_lm::warn_hard_mechanical;
use super::CalibrationBackend;
use crate::calibration::error::CalibrationError;
use crate::calibration::problem::CalibrationProblem;
use crate::calibration::report::CalibrationReport;
use crate::frames::{skew, Rotation, I, T};
use crate::termination::Termination;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT::SecondOrderConeT,
};
use nalgebra::{Matrix3, Vector3};

/// Settings of the `constrained` backend.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Constrained {
    /// Trust-region iterations at most (no mechanical adjustment). Default 50.
    pub max_iterations: usize,
    /// Stop when the step is below this (rad). Default 1e-12: well below the 1e-9 rad
    /// the tests ask for, above the round-off floor of the step about the vertical
    /// (≈ 2e-16 / (√N · tilt spread)) for any spread the problem accepts.
    pub step_tolerance: f64,
    /// Initial trust radius (rad). Default 0.05 (≈ 3°): larger than any error of the
    /// start.
    pub initial_radius: f64,
    /// Clarabel's gap and feasibility tolerances. Default 1e-10.
    pub solver_tolerance: f64,
}

impl Default for Constrained {
    fn default() -> Self {
        Self {
            max_iterations: 50,
            step_tolerance: 1e-12,
            initial_radius: 0.05,
            solver_tolerance: 1e-10,
        }
    }
}

/// Below this step (rad) the Gauss–Newton model is exact to round-off: steps are taken
/// without the cost test.
pub(crate) const QUADRATIC_REGIME: f64 = 1e-8;

fn csc(rows: usize, cols: usize, dense: &[Vec<f64>]) -> CscMatrix<f64> {
    let (mut ii, mut jj, mut vv) = (Vec::new(), Vec::new(), Vec::new());
    for (i, row) in dense.iter().enumerate() {
        for (j, &v) in row.iter().enumerate() {
            if v != 0.0 {
                ii.push(i);
                jj.push(j);
                vv.push(v);
            }
        }
    }
    CscMatrix::new_from_triplets(rows, cols, ii, jj, vv)
}

impl Constrained {
    fn settings(&self) -> DefaultSettings<f64> {
        DefaultSettings {
            verbose: false,
            tol_gap_abs: self.solver_tolerance,
            tol_gap_rel: self.solver_tolerance,
            tol_feas: self.solver_tolerance,
            max_iter: 100,
            ..DefaultSettings::default()
        }
    }

    /// Runs Clarabel; returns x.
    fn run(
        &self,
        p: &CscMatrix<f64>,
        q: &[f64],
        a: &CscMatrix<f64>,
        b: &[f64],
        cones: &[clarabel::solver::SupportedConeT<f64>],
    ) -> Result<(Vec<f64>, &'static str), CalibrationError> {
        let mut solver = DefaultSolver::new(p, q, a, b, cones, self.settings()).map_err(|e| {
            CalibrationError::Solver {
                backend: "constrained",
                status: format!("setup failed: {e}"),
            }
        })?;
        solver.solve();
        let status = solver.solution.status;
        let name = match status {
            SolverStatus::Solved => "Solved",
            SolverStatus::AlmostSolved => "AlmostSolved",
            other => {
                return Err(CalibrationError::Solver {
                    backend: "constrained",
                    status: format!("{other:?}"),
                })
            }
        };
        Ok((solver.solution.x.clone(), name))
    }

    fn with_mechanical(
        &self,
        problem: &CalibrationProblem,
        u_ca: &Vector3<f64>,
    ) -> Result<(Rotation<T, I>, &'static str), CalibrationError> {
        // R0: the smallest rotation taking e_z to u_ca.
        let ez = Vector3::z();
        let axis = ez.cross(u_ca);
        let ang = axis.norm().atan2(ez.dot(u_ca));
        let r0: Rotation<T, I> = Rotation::from_axis_angle(&axis, ang);
        let m0 = r0.matrix();
        let mut g = [0.0f64; 2];
        for p in problem.postures() {
            let u = p.u_t;
            let a = Vector3::new(u.x, u.y, 0.0);
            let b = Vector3::new(-u.y, u.x, 0.0);
            g[0] += (m0 * a).dot(&p.u_i.direction);
            g[1] += (m0 * b).dot(&p.u_i.direction);
        }
        let gn = (g[0] * g[0] + g[1] * g[1]).sqrt();
        if !(gn > 0.0) {
            return Err(CalibrationError::Degenerate {
                reason: "constrained: the postures do not determine the rotation about the mechanical axis".into(),
            });
        }
        // Scale the objective to unit size for the solver.
        let q = [-g[0] / gn, -g[1] / gn];
        let p = CscMatrix::zeros((2, 2));
        let a = csc(3, 2, &[vec![0.0, 0.0], vec![-1.0, 0.0], vec![0.0, -1.0]]);
        let b = [1.0, 0.0, 0.0];
        let (x, status) = self.run(&p, &q, &a, &b, &[SecondOrderConeT(3)])?;
        // Polish onto the circle (the relaxation is tight: the optimum is on it).
        let phi = x[1].atan2(x[0]);
        let r = r0 * Rotation::<T, T>::rz(phi);
        Ok((r, status))
    }

    fn without_mechanical(
        &self,
        problem: &CalibrationProblem,
        start: Option<&Rotation<T, I>>,
    ) -> Result<(Rotation<T, I>, usize, Termination), CalibrationError> {
        let mut r: Rotation<T, I> = match start {
            Some(s) => *s,
            None => {
                // The linear solution, or with fewer than three independent axes the
                // unweighted Wahba solution.
                let m = match solve_linear(problem, Linear::default().min_reciprocal_condition) {
                    Ok((r_lin, _)) => r_lin,
                    Err(_) => problem.postures().iter().fold(Matrix3::zeros(), |b, p| {
                        b + p.u_i.direction * p.u_t.transpose()
                    }),
                };
                Rotation::nearest(&m, "constrained start")?
            }
        };
        let cost_at = |r: &Rotation<T, I>| -> f64 {
            problem
                .postures()
                .iter()
                .map(|p| (r.matrix() * p.u_t - p.u_i.direction).norm_squared())
                .sum()
        };
        let mut cost = cost_at(&r);
        let mut radius = self.initial_radius;
        let mut iterations = 0;
        let mut termination = Termination::MaxIterations {
            limit: self.max_iterations,
        };
        while iterations < self.max_iterations {
            iterations += 1;
            let m = r.matrix();
            let mut h = Matrix3::zeros();
            let mut gr = Vector3::zeros();
            for p in problem.postures() {
                let v = m * p.u_t;
                let j = -skew(&v);
                h += j.transpose() * j;
                gr += j.transpose() * (v - p.u_i.direction);
            }
            let chol = h.cholesky().ok_or_else(|| CalibrationError::Degenerate {
                reason:
                    "constrained: the postures do not determine R_TI (singular Gauss–Newton matrix)"
                        .into(),
            })?;
            let gn = -chol.solve(&gr);
            if gn.norm() < self.step_tolerance {
                termination = Termination::StepSmall {
                    step: gn.norm(),
                    threshold: self.step_tolerance,
                };
                break;
            }
            let l = chol.l();
            let w = l.solve_lower_triangular(&gr).unwrap_or_else(Vector3::zeros);
            // Scale for the solver: δ in units of the radius, t in units bounded away
            // from zero (the model's value at δ = 0 or its change over the region).
            let scale = w.norm().max(l.norm() * radius).max(1e-300);
            let lt = l.transpose() * radius / scale;
            let ws = w / scale;
            let rows = vec![
                vec![0.0, 0.0, 0.0, -1.0],
                vec![-lt[(0, 0)], -lt[(0, 1)], -lt[(0, 2)], 0.0],
                vec![-lt[(1, 0)], -lt[(1, 1)], -lt[(1, 2)], 0.0],
                vec![-lt[(2, 0)], -lt[(2, 1)], -lt[(2, 2)], 0.0],
                vec![0.0, 0.0, 0.0, 0.0],
                vec![-1.0, 0.0, 0.0, 0.0],
                vec![0.0, -1.0, 0.0, 0.0],
                vec![0.0, 0.0, -1.0, 0.0],
            ];
            let a = csc(8, 4, &rows);
            let b = [0.0, ws.x, ws.y, ws.z, 1.0, 0.0, 0.0, 0.0];
            let p = CscMatrix::zeros((4, 4));
            let q = [0.0, 0.0, 0.0, 1.0];
            let inside = gn.norm() <= radius * (1.0 - 1e-6);
            let mut step =
                match self.run(&p, &q, &a, &b, &[SecondOrderConeT(4), SecondOrderConeT(4)]) {
                    Ok((x, _)) => Vector3::new(x[0], x[1], x[2]) * radius,
                    // The subproblem's solution is known exactly when the region is inactive.
                    Err(_) if inside => gn,
                    Err(e) => return Err(e),
                };
            // Polish: inactive trust region → the reduced KKT system is the GN step.
            if inside && step.norm() < radius * (1.0 - 1e-4) {
                step = gn;
            }
            let size = step.norm();
            let pred = -(2.0 * gr.dot(&step) + (step.transpose() * h * step)[(0, 0)]);
            let cand = r.retract(&step);
            let c2 = cost_at(&cand);
            let ratio = if pred > 0.0 { (cost - c2) / pred } else { -1.0 };
            // Near the solution the cost's change is below its round-off; the
            // Gauss–Newton step (exact model, tiny misfits) is taken without the test.
            let quadratic = inside && size < QUADRATIC_REGIME;
            if ratio > 0.0 || quadratic {
                r = cand;
                cost = c2;
                if ratio > 0.75 && size > 0.99 * radius {
                    radius *= 2.0;
                }
            }
            if ratio < 0.25 && !quadratic {
                radius /= 4.0;
            }
            if size < self.step_tolerance {
                termination = Termination::StepSmall {
                    step: size,
                    threshold: self.step_tolerance,
                };
                break;
            }
            if radius < self.step_tolerance {
                termination = Termination::NoProgress {
                    damping: 1.0 / radius,
                    limit: 1.0 / self.step_tolerance,
                };
                break;
            }
        }
        Ok((r, iterations, termination))
    }
}

impl CalibrationBackend for Constrained {
    fn name(&self) -> &'static str {
        "constrained"
    }

    fn solve_from(
        &self,
        problem: &CalibrationProblem,
        start: Option<&Rotation<T, I>>,
    ) -> Result<CalibrationReport, CalibrationError> {
        let obs = problem.check_common("constrained", 2)?;
        if !(self.solver_tolerance > 0.0) || !(self.initial_radius > 0.0) {
            return Err(CalibrationError::BadSetting {
                item: "constrained",
                reason: "solver_tolerance and initial_radius must be positive".into(),
            });
        }
        let (r, iterations, termination) = match problem.mechanical() {
            Some(m) => {
                let (r, status) = self.with_mechanical(problem, &m.direction)?;
                (r, 1, Termination::Solver { status })
            }
            None => self.without_mechanical(problem, start)?,
        };
        let rm = r.matrix();
        let vs: Vec<Vector3<f64>> = problem.postures().iter().map(|p| rm * p.u_t).collect();
        let inf = match problem.mechanical() {
            None => {
                let mut h = Matrix3::zeros();
                for v in &vs {
                    let k = skew(v);
                    h += k.transpose() * k;
                }
                let hi = h
                    .try_inverse()
                    .ok_or_else(|| CalibrationError::Degenerate {
                        reason: "constrained: singular information matrix".into(),
                    })?;
                Influence {
                    postures: vs.iter().map(|v| hi * skew(v)).collect(),
                    mechanical: None,
                }
            }
            Some(m) => {
                let u = m.direction;
                // k_n = J_n u = −v_n × u ; D = Σ ‖k_n‖²
                let ks: Vec<Vector3<f64>> = vs.iter().map(|v| -v.cross(&u)).collect();
                let d: f64 = ks.iter().map(|k| k.norm_squared()).sum();
                if !(d > 0.0) {
                    return Err(CalibrationError::Degenerate {
                        reason: "constrained: the postures do not determine the rotation about the mechanical axis".into(),
                    });
                }
                let mut s = Vector3::zeros().transpose();
                for (k, v) in ks.iter().zip(&vs) {
                    s += k.transpose() * (-skew(v));
                }
                let ux = skew(&u);
                Influence {
                    postures: ks.iter().map(|k| u * k.transpose() / d).collect(),
                    mechanical: Some(ux - u * (s * ux) / d),
                }
            }
        };
        let cov = covariance(problem, &r, &inf);
        let cost = vs
            .iter()
            .zip(problem.postures())
            .map(|(v, p)| (v - p.u_i.direction).norm_squared())
            .sum();
        let mut report = CalibrationReport::assemble(
            "constrained",
            problem,
            r,
            Some(cov),
            iterations,
            cost,
            termination,
            obs,
        );
        if problem.mechanical().is_some() {
            warn_hard_mechanical(&mut report, problem);
        }
        Ok(report)
    }
}
