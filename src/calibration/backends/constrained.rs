//! The `constrained` backend: a robust (Huber) estimate of R_TI over the rotations, with
//! the mechanical adjustment held exactly (the paper), within its tolerance, or
//! weighted, as second-order-cone programs solved by Clarabel, and a certificate of
//! global optimality where the convex relaxation is tight.
//!
//! # Formulation
//! Each pair `(u_n, v_n)` — posture n's `(u_T,n, u_I,n)` (paper eq. 9) and, when
//! weighted, the mechanical pair `(e_z, u_I,ca)` — gives the whitened 2-vector misfit
//!
//! ```text
//!   ρ_n(R) = M_n (R u_n − v_n),   M_n = L_n⁻¹ B_nᵀ,   L_n L_nᵀ = B_nᵀ C_n B_n
//! ```
//!
//! with `B_n` a basis of the plane orthogonal to `v_n` and `C_n = Σ_uI,n + R₀ Σ_uT,n R₀ᵀ`
//! the pair's covariance (as in the `optimal` backend; evaluated once, at the start
//! `R₀`: it depends on R only to second order). `ρ_n` is linear in R. The cost is
//! Huber's (1964) in the norm of each misfit,
//!
//! ```text
//!   F(R) = Σ_n h_k(‖ρ_n(R)‖),   h_k(s) = s²/2 (s ≤ k),   k s − k²/2 (s > k),
//! ```
//!
//! quadratic for a misfit the noise explains, linear beyond `k`: a knocked posture pulls
//! on R with a bounded force instead of one proportional to its misfit, so it does not
//! drag R_TI (no rejection step). `k` defaults to `HUBER_95` = 1.50, the threshold at
//! which the estimator has 95 % asymptotic efficiency at the Gaussian in two dimensions
//! (misfit norms χ₂-distributed): its spread is `1/√0.95 ≈ 1.026` times the maximum
//! likelihood's. `h_k` is second-order-cone representable,
//!
//! ```text
//!   h_k(‖ρ‖) = min { a²/2 + k b :  ‖ρ‖ ≤ a + b,  b ≥ 0 },
//! ```
//!
//! so `F` over a convex set of R is an SOCP with the quadratic objective `½ Σ a_n²`
//! (Clarabel's `P`), one `SOC₃` per pair and `b ≥ 0`. `k = ∞` is weighted least squares.
//!
//! **The mechanical adjustment**, `MechanicalMode`:
//! - `Exact` (the paper's eq. 12, the default): `R e_z = u_I,ca`. Every such R is
//!   `R₀ Rz(φ)` with `R₀ e_z = u_I,ca`; writing `x = (cos φ, sin φ)`,
//!   `R(x) = R₀(x₁ A + x₂ B + e_z e_zᵀ)` (A = diag(1, 1, 0), B = [e_z]×) is affine in x,
//!   and the convex hull of these rotations is exactly the disk `‖x‖ ≤ 1`. One SOCP,
//!
//!   ```text
//!     minimise ½ Σ a_n² + k Σ b_n   s.t. (1, x) ∈ SOC₃,  (a_n + b_n, ρ_n(R(x))) ∈ SOC₃,  b ≥ 0,
//!   ```
//!
//!   is the convex relaxation; when its optimum lies on the circle it is the global
//!   optimum of the non-convex problem. Otherwise it is projected (`φ = atan2(x₂, x₁)`)
//!   and polished by Newton steps in φ, a local optimum.
//! - `Tolerance { epsilon }`: `‖R e_z − u_I,ca‖ ≤ ε` (one `SOC₄`), ε by default
//!   `3 σ_ca` (the 98.9 % radius of the reading's 2-D error);
//! - `Weighted`: the mechanical pair as one more robust pair, weighted by its own σ.
//!
//! Without the adjustment, or `Tolerance`/`Weighted`, R has three degrees of freedom:
//! **sequential SOCPs on SO(3)**. At `R_k`, with `R = exp([δ]×) R_k`, `ρ_n ≈ ρ_n(R_k) +
//! J_n δ`, `J_n = −M_n [R_k u_n]×`, the program
//!
//! ```text
//!   minimise ½ Σ a_n² + k Σ b_n   s.t. (a_n + b_n, ρ_n + J_n δ) ∈ SOC₃,  b ≥ 0,
//!            (Δ, δ) ∈ SOC₄ (trust region),  (ε, R_k e_z − u_ca − [R_k e_z]× δ) ∈ SOC₄ (tolerance)
//! ```
//!
//! gives the step; Δ follows the ratio of actual to predicted decrease, and every
//! iterate is a rotation. Once a step is not clipped by the trust region the active set
//! (which misfits are beyond k, whether the tolerance cone binds) is settled and the
//! estimate is polished by Newton on the Huber cost (with the active tolerance cone as
//! one equality), as OSQP polishes; where Newton cannot lower the cost the SOCPs go on.
//! A re-whitening (a far start) only polishes again. From the weighted Wahba start
//! (or the given one) one SOCP is the rule.
//!
//! **Not on the least-squares engine** ([`crate::lsq`]): each step here is a conic
//! program (the Huber cost's absolute-value part, the trust region and the tolerance
//! cone are second-order cones, solved by Clarabel), not the solution of damped normal
//! equations `(H + λD) δ = −g`; the trust radius is a constraint of that program, not
//! a damping of `H`. A damped Gauss–Newton loop cannot express the non-smooth cost or
//! the cone, so the engine would change the estimator. The polishes (Newton on the
//! settled active set, Newton in φ on the circle) are one- to three-parameter smooth
//! solves with backtracking on the Huber cost, kept next to the active-set logic they
//! serve.
//!
//! # Certificate
//! `conv(SO(3))` is the spectrahedron `{A(Z) : Z ⪰ 0 (4×4), tr Z = 1}`, `R(q) = A(q qᵀ)`
//! for the unit quaternion q (Saunderson, Parrilo & Willsky 2015). Clarabel's PSD cone
//! needs a system BLAS/LAPACK (its `sdp` feature), which this build does not have, so
//! the relaxation `min F over conv(SO(3))` is not solved directly: its optimality
//! condition is checked at the solution instead. `F` is convex, so for the gradient
//! `G = ∂F/∂R` at `R̂ = R(q̂)` (plus `μ ∂c/∂R` for an active tolerance cone `c ≤ 0`,
//! `μ ≥ 0` its multiplier) and `Q(G)` the 4×4 matrix with `qᵀ Q q = ⟨G, R(q)⟩`,
//!
//! ```text
//!   F(R̂) − min_{conv} F  ≤  gap = q̂ᵀ Q q̂ − λ_min(Q) − μ c(R̂)
//! ```
//!
//! (a linear function over `conv(SO(3))` is least at a rotation, `min ⟨G, R(q)⟩ =
//! λ_min(Q)`). With `Exact` the relaxation is the disk and `gap = ‖g‖ + gᵀx̂`, `g = ∇_x F`.
//! A gap below [`Constrained::certificate_tolerance`] certifies R̂ as the global optimum
//! (the relaxation is tight); `Certificate` carries the gap, the relaxed optimum's
//! distance to the feasible rotations (`Exact`) and the solver status. Tight is the rule
//! for noise-free data and for a misfit that pulls R outward from the hull; where the
//! data would fit best a contraction (shorter tilts) the relaxation is not tight and the
//! result is a local optimum, said in the report's warnings.
//!
//! # Uncertainty
//! First order, by the sandwich (influence) formula of an M-estimator: the estimating
//! equation `Σ J_nᵀ ψ(ρ_n) = 0`, `ψ(ρ) = h_k'(‖ρ‖) ρ/‖ρ‖`, linearised in the data gives
//! `δ = H⁻¹ Σ J_nᵀ D_n M_n e_n`. For a pair within the noise (‖ρ_n‖ below the χ₂ 99.9 %
//! radius 3.72) `D_n` is the Gaussian expectation: `E[∂ψ/∂ρ] = a I` in `H` and for the
//! common errors, `E[ψψᵀ] = b I` for the pair's own variance,
//! `a = P(s ≤ k) + (k/2) E[1/s; s > k]`, `b = ½ E[min(s, k)²]`; for a gross error `D_n`
//! is the observed `∂ψ/∂ρ = (k/s)(I − ρ̂ρ̂ᵀ)`. With `Exact` (or an active tolerance
//! cone) only φ about `u_ca` is estimated from the postures and the other two components
//! of δ follow the mechanical reading's error. Common errors enter as in the other
//! backends (they do not enter the weights).
//!
//! # Requirements
//! Two postures with distinct spin axes (tilt spread above
//! [`MIN_TILT_SPREAD`](crate::calibration::MIN_TILT_SPREAD)); the modes that use the
//! mechanical adjustment need its reading (without one, R has three degrees of freedom).
//!
//! # Reference
//! Paper eq. 9 (pairs), 10–13 (objective, orthonormality eq. 11 held exactly by
//! working on SO(3), mechanical adjustment eq. 12); P. J. Huber, "Robust estimation of a
//! location parameter", Ann. Math. Statist. 35 (1964); J. Saunderson, P. A. Parrilo,
//! A. S. Willsky, "Semidefinite descriptions of the convex hull of rotation matrices",
//! SIAM J. Optim. 25 (2015).
//!
//! # Errors
//! [`CalibrationError::TooFewPostures`], [`CalibrationError::Degenerate`] (tilts that
//! do not determine R, a singular pair covariance), [`CalibrationError::BadSetting`],
//! [`CalibrationError::Solver`] when Clarabel does not solve a program.

use super::CalibrationBackend;
use crate::calibration::error::CalibrationError;
use crate::calibration::misfit::tangent_basis;
use crate::calibration::problem::{CalibrationProblem, CalibrationSensor};
use crate::calibration::report::CalibrationReport;
use crate::calibration::warning::{ConicStatus, DegeneracyReason, Warning};
use crate::frames::{skew, Rotation, I, T};
use crate::invalid::Invalid;
use crate::linalg::csc;
use crate::termination::{SolverStatus as Status, Termination};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
    SupportedConeT::{NonnegativeConeT, SecondOrderConeT},
};
use nalgebra::{DMatrix, Matrix2, Matrix2x3, Matrix3, Matrix4, Vector2, Vector3, Vector4};

/// Huber's threshold (in σ of the whitened 2-D misfit) with 95 % asymptotic efficiency
/// at the Gaussian in two dimensions: 1.50 (1.345 is the one-dimensional value).
pub const HUBER_95: f64 = 1.50;

/// The χ₂ 99.9 % radius, `√(−2 ln 0.001)`: a whitened misfit beyond it is treated as a
/// gross error in the covariance (its observed influence), one within it as noise.
const GROSS_RADIUS: f64 = 3.716_922_188;

/// The exact-penalty weight of the tolerance cone's elastic slack (cost units per ε):
/// far above any multiplier of the cone (the cost changes by O(1) when the axis moves
/// by ε).
const ELASTIC_PENALTY: f64 = 1e6;

/// The solver status of an `Exact` solve that needed no program: the polish from the
/// least-squares member already satisfied the disk certificate.
const NOT_NEEDED: Status = Status::NotNeeded;

/// The pairs are whitened again where the estimate ends farther than this (rad) from
/// where their covariances were evaluated: `C_n` changes by a relative 1e-4 there,
/// which moves the estimate by a negligible 1e-4 of its σ.
const REWHITEN: f64 = 1e-4;

/// Below this step (rad) the Gauss–Newton model is exact to round-off: steps are taken
/// without the cost test.
pub(crate) const QUADRATIC_REGIME: f64 = 1e-8;

/// How the mechanical-adjustment reading enters (when the problem has one).
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum MechanicalMode {
    /// `R e_z = u_I,ca` exactly (paper eq. 12): roll and pitch follow that one reading.
    Exact,
    /// `‖R e_z − u_I,ca‖ ≤ ε` (one second-order cone); `None`: ε = 3 σ_ca (σ_ca the
    /// mechanical reading's σ per axis, floored at 1e-9 rad).
    Tolerance {
        /// ε (rad), or `None` for 3 σ_ca.
        epsilon: Option<f64>,
    },
    /// The pair `(e_z, u_I,ca)` as one more robust pair weighted by its own σ.
    Weighted,
}

/// Settings of the `constrained` backend.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Constrained {
    /// How the mechanical adjustment enters. Default `MechanicalMode::Exact`, as the
    /// paper: the report warns that it pins roll and pitch to that one reading.
    pub mechanical: MechanicalMode,
    /// Huber's threshold k in σ of the whitened misfit; `f64::INFINITY` for least
    /// squares. Default `HUBER_95`.
    pub huber_threshold: f64,
    /// Sequential-SOCP iterations at most (three-degree-of-freedom modes). Default 30:
    /// from the Wahba start one or two steps reach the polishing regime.
    pub max_iterations: usize,
    /// Stop when the step is below this (rad). Default 1e-12: the Newton polish
    /// converges quadratically, and 1e-12 is above the round-off of the step about the
    /// vertical for any accepted tilt spread.
    pub step_tolerance: f64,
    /// Initial trust radius (rad). Default 0.05 (≈ 3°): larger than any error of the
    /// start.
    pub initial_radius: f64,
    /// Clarabel's gap and feasibility tolerances. Default 1e-8: the SOCP only has to
    /// settle the active set and come within the polish's reach (the Newton polish
    /// does the last digits); tighter costs interior-point iterations for nothing.
    pub solver_tolerance: f64,
    /// The largest duality gap (in units of the cost, whose value is about half the
    /// number of misfit components) that certifies global optimality. Default 1e-6:
    /// with the cost's curvature this puts R̂ within about 0.0014 σ of the relaxation's
    /// optimum, far above the round-off of the gap (≈ 1e-10).
    pub certificate_tolerance: f64,
}

impl Default for Constrained {
    fn default() -> Self {
        Self {
            mechanical: MechanicalMode::Exact,
            huber_threshold: HUBER_95,
            max_iterations: 30,
            step_tolerance: 1e-12,
            initial_radius: 0.05,
            solver_tolerance: 1e-8,
            certificate_tolerance: 1e-6,
        }
    }
}

/// Which convex relaxation certified (or failed to certify) the result.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Relaxation {
    /// The disk `conv{R : R e_z = u_ca}`, solved by Clarabel (`Exact` mode).
    Disk,
    /// `conv(SO(3))` (Saunderson et al. 2015), its optimality condition checked at the
    /// solution (three degrees of freedom).
    ConvSo3,
}

/// The optimality certificate of a `constrained` solve.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct Certificate {
    /// Whether the result is certified globally optimal: `gap ≤ certificate_tolerance`
    /// (the relaxation is tight). Otherwise it is a local optimum.
    pub certified: bool,
    /// The relaxation the gap refers to.
    pub relaxation: Relaxation,
    /// `F(R̂) − min over the relaxation` is at most this (cost units); the global
    /// minimum over the rotations lies between the two.
    pub gap: f64,
    /// The distance of the relaxation's own optimum to the feasible rotations (`Disk`:
    /// `1 − ‖x̂‖`), where the relaxation was solved; `None` for `ConvSo3`.
    pub relaxation_distance: Option<f64>,
    /// Whether the result was polished (projected onto the rotations, then Newton)
    /// from a relaxed optimum that was not a rotation.
    pub projected: bool,
    /// The cost F at the result.
    pub cost: f64,
    /// Clarabel's status on the last program (`Fallback` where it could not solve it and
    /// a clipped Gauss–Newton step replaced it), or (`Exact`) `NotNeeded` when the disk
    /// certificate already held at the polished least-squares member and no program
    /// was solved.
    pub solver_status: Status,
}

/// One pair of the robust problem: `ρ = M (R u − v)`.
#[derive(Debug, Clone, Copy)]
struct Pair {
    u: Vector3<f64>,
    v: Vector3<f64>,
    m: Matrix2x3<f64>,
}

/// Huber's cost, weight `h'(s)/s` and `∂ψ/∂ρ` at misfit ρ.
fn huber_cost(s: f64, k: f64) -> f64 {
    if s <= k {
        0.5 * s * s
    } else {
        k * s - 0.5 * k * k
    }
}

fn huber_weight(s: f64, k: f64) -> f64 {
    if s <= k {
        1.0
    } else {
        k / s
    }
}

fn huber_jacobian(rho: &Vector2<f64>, k: f64) -> Matrix2<f64> {
    let s = rho.norm();
    if s <= k {
        Matrix2::identity()
    } else {
        let r = rho / s;
        (Matrix2::identity() - r * r.transpose()) * (k / s)
    }
}

/// Gaussian expectations `a = E[∂ψ/∂ρ]` (per axis) and `b = E[ψψᵀ]` (per axis) of the
/// 2-D Huber ψ for a whitened misfit `N(0, I₂)`.
fn huber_moments(k: f64) -> (f64, f64) {
    if !k.is_finite() {
        return (1.0, 1.0);
    }
    let tail = (-0.5 * k * k).exp(); // P(s > k)
    let inside_sq = 2.0 - (k * k + 2.0) * tail; // E[s²; s ≤ k]
    let inv = (2.0 * std::f64::consts::PI).sqrt() * crate::stats::normal_sf(k); // E[1/s; s > k]
    let a = (1.0 - tail) + 0.5 * k * inv;
    let b = 0.5 * (inside_sq + k * k * tail);
    (a, b)
}

/// `Q(G)`: the symmetric 4×4 matrix with `qᵀ Q q = ⟨G, R(q)⟩`, q = (w, x, y, z).
fn quaternion_form(g: &Matrix3<f64>) -> Matrix4<f64> {
    let (g00, g01, g02) = (g[(0, 0)], g[(0, 1)], g[(0, 2)]);
    let (g10, g11, g12) = (g[(1, 0)], g[(1, 1)], g[(1, 2)]);
    let (g20, g21, g22) = (g[(2, 0)], g[(2, 1)], g[(2, 2)]);
    Matrix4::new(
        g00 + g11 + g22,
        g21 - g12,
        g02 - g20,
        g10 - g01,
        g21 - g12,
        g00 - g11 - g22,
        g01 + g10,
        g02 + g20,
        g02 - g20,
        g01 + g10,
        -g00 + g11 - g22,
        g12 + g21,
        g10 - g01,
        g02 + g20,
        g12 + g21,
        -g00 - g11 + g22,
    )
}

/// The smallest rotation taking e_z to unit `u`.
fn tilt_to(u: &Vector3<f64>) -> Rotation<T, I> {
    let ez = Vector3::z();
    let axis = ez.cross(u);
    let ang = axis.norm().atan2(ez.dot(u));
    if axis.norm() > 0.0 {
        Rotation::from_axis_angle(&axis, ang)
    } else if ez.dot(u) > 0.0 {
        Rotation::identity()
    } else {
        Rotation::from_axis_angle(&Vector3::x(), std::f64::consts::PI)
    }
}

/// The active mechanical constraint of a three-degree-of-freedom solve.
#[derive(Debug, Clone, Copy)]
struct Ball {
    u: Vector3<f64>,
    eps: f64,
}

impl Ball {
    /// `c(R) = ‖R e_z − u‖ − ε`.
    fn value(&self, r: &Rotation<T, I>) -> f64 {
        (r.z_image() - self.u).norm() - self.eps
    }
}

/// What a solve found, before the report.
struct Solution {
    r: Rotation<T, I>,
    iterations: usize,
    termination: Termination,
    certificate: Certificate,
    /// Whether the mechanical direction is held (Exact, or an active tolerance cone).
    held: bool,
}

impl Constrained {
    /// The default settings with the mechanical adjustment held exactly
    /// (`MechanicalMode::Exact`, the paper's eq. 12; the default).
    pub fn exact() -> Self {
        Self::default()
    }

    /// The default settings with the mechanical adjustment held within `ε`
    /// (`MechanicalMode::Tolerance`: `‖R e_z − u_I,ca‖ ≤ ε`; `None` for 3 σ_ca).
    pub fn tolerance(epsilon: Option<f64>) -> Self {
        Self {
            mechanical: MechanicalMode::Tolerance { epsilon },
            ..Self::default()
        }
    }

    /// The default settings with the mechanical pair weighted by its σ
    /// (`MechanicalMode::Weighted`).
    pub fn weighted() -> Self {
        Self {
            mechanical: MechanicalMode::Weighted,
            ..Self::default()
        }
    }
}

impl Constrained {
    fn settings(&self) -> DefaultSettings<f64> {
        DefaultSettings {
            verbose: false,
            tol_gap_abs: self.solver_tolerance,
            tol_gap_rel: self.solver_tolerance,
            tol_feas: self.solver_tolerance,
            max_iter: 60,
            // Iterative refinement of the KKT solves costs a quarter of the solve on
            // these small, well-conditioned systems and changes no digit the polish
            // keeps (the Newton polish does the last digits).
            iterative_refinement_enable: false,
            ..DefaultSettings::default()
        }
    }

    /// Runs Clarabel; returns (x, objective, status).
    fn run(
        &self,
        p: &CscMatrix<f64>,
        q: &[f64],
        a: &CscMatrix<f64>,
        b: &[f64],
        cones: &[SupportedConeT<f64>],
    ) -> Result<(Vec<f64>, f64, Status), CalibrationError> {
        let mut solver = DefaultSolver::new(p, q, a, b, cones, self.settings()).map_err(|e| {
            let _ = e; // Clarabel's own error type is not part of this API
            CalibrationError::Solver {
                backend: "constrained",
                status: ConicStatus::SetupFailed,
            }
        })?;
        solver.solve();
        let name = match solver.solution.status {
            SolverStatus::Solved => Status::Solved,
            SolverStatus::AlmostSolved => Status::AlmostSolved,
            other => {
                let status = match other {
                    SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                        ConicStatus::PrimalInfeasible
                    }
                    SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible => {
                        ConicStatus::DualInfeasible
                    }
                    SolverStatus::MaxIterations => ConicStatus::MaxIterations,
                    SolverStatus::MaxTime => ConicStatus::MaxTime,
                    SolverStatus::NumericalError => ConicStatus::NumericalError,
                    SolverStatus::InsufficientProgress => ConicStatus::InsufficientProgress,
                    _ => ConicStatus::Unsolved,
                };
                return Err(CalibrationError::Solver {
                    backend: "constrained",
                    status,
                });
            }
        };
        if solver.solution.x.iter().any(|v| !v.is_finite()) {
            return Err(CalibrationError::Solver {
                backend: "constrained",
                status: ConicStatus::NonFiniteSolution,
            });
        }
        Ok((solver.solution.x.clone(), solver.solution.obj_val, name))
    }

    fn check_settings(&self) -> Result<(), CalibrationError> {
        let bad = |item: &'static str, rule: &'static str| {
            Err(CalibrationError::BadSetting {
                item,
                reason: Invalid::Required(rule),
            })
        };
        if !(self.huber_threshold > 0.0) {
            return bad(
                "constrained.huber_threshold",
                "must be positive (or infinite)",
            );
        }
        if !(self.solver_tolerance > 0.0 && self.solver_tolerance < 1.0) {
            return bad("constrained.solver_tolerance", "must lie in (0, 1)");
        }
        if !(self.initial_radius > 0.0 && self.initial_radius.is_finite()) {
            return bad("constrained.initial_radius", "must be positive and finite");
        }
        if !(self.step_tolerance > 0.0 && self.step_tolerance.is_finite()) {
            return bad("constrained.step_tolerance", "must be positive and finite");
        }
        if !(self.certificate_tolerance >= 0.0 && self.certificate_tolerance.is_finite()) {
            return bad(
                "constrained.certificate_tolerance",
                "must be non-negative and finite",
            );
        }
        if let MechanicalMode::Tolerance { epsilon: Some(e) } = self.mechanical {
            if !(e > 0.0 && e < 1.0) {
                return bad(
                    "constrained.mechanical",
                    "the tolerance ε must lie in (0, 1) rad",
                );
            }
        }
        Ok(())
    }

    /// The pairs, whitened at `r0`.
    fn pairs<S: CalibrationSensor>(
        &self,
        problem: &CalibrationProblem<S>,
        r0: &Rotation<T, I>,
        weighted_mechanical: bool,
    ) -> Result<Vec<Pair>, CalibrationError> {
        let floor = 1e-24;
        let m0 = r0.matrix();
        let mut out = Vec::with_capacity(problem.postures().len() + 1);
        let mut push = |u: Vector3<f64>, v: Vector3<f64>, c3: Matrix3<f64>, item: Option<usize>| {
            let b = tangent_basis(&v);
            let mut c2: Matrix2<f64> = b.transpose() * c3 * b;
            c2 = (c2 + c2.transpose()) * 0.5;
            c2[(0, 0)] += floor;
            c2[(1, 1)] += floor;
            let l = c2.cholesky().ok_or(match item {
                Some(posture) => CalibrationError::BadPosture {
                    posture,
                    reason: Invalid::Singular {
                        what: "the pair's covariance",
                    },
                },
                None => {
                    CalibrationError::Degenerate(DegeneracyReason::MechanicalCovarianceSingular)
                }
            })?;
            let li = l.l().try_inverse().ok_or(CalibrationError::Degenerate(
                DegeneracyReason::PairCovarianceSingular,
            ))?;
            let m = li * b.transpose();
            if m.iter().any(|x| !x.is_finite()) {
                return Err(CalibrationError::Degenerate(
                    DegeneracyReason::PairWeightNotFinite,
                ));
            }
            out.push(Pair { u, v, m });
            Ok(())
        };
        for (n, p) in problem.postures().iter().enumerate() {
            let c3 = p.u_i.covariance + m0 * p.u_t_covariance * m0.transpose();
            push(p.u_t, p.u_i.direction, c3, Some(n))?;
        }
        if weighted_mechanical {
            if let Some(m) = problem.mechanical() {
                push(Vector3::z(), m.direction, m.covariance, None)?;
            }
        }
        Ok(out)
    }

    fn cost(&self, pairs: &[Pair], r: &Rotation<T, I>) -> f64 {
        let m = r.matrix();
        pairs
            .iter()
            .map(|p| huber_cost((p.m * (m * p.u - p.v)).norm(), self.huber_threshold))
            .sum()
    }

    /// Gradient g (left perturbation), Gauss–Newton Hessian H, and `G = ∂F/∂R`.
    fn derivatives(
        &self,
        pairs: &[Pair],
        r: &Rotation<T, I>,
    ) -> (Vector3<f64>, Matrix3<f64>, Matrix3<f64>) {
        let k = self.huber_threshold;
        let m = r.matrix();
        let mut g = Vector3::zeros();
        let mut h = Matrix3::zeros();
        let mut gr = Matrix3::zeros();
        for p in pairs {
            let ru = m * p.u;
            let rho = p.m * (ru - p.v);
            let w = huber_weight(rho.norm(), k);
            let j = -(p.m * skew(&ru));
            let psi = rho * w;
            g += j.transpose() * psi;
            h += j.transpose() * huber_jacobian(&rho, k) * j;
            gr += p.m.transpose() * psi * p.u.transpose();
        }
        (g, h, gr)
    }

    /// Newton in φ (rotation about the mechanical axis) from `start`, backtracking on
    /// the cost outside the quadratic regime: (R, iterations, last step, cost).
    fn polish_circle(
        &self,
        pairs: &[Pair],
        start: Rotation<T, I>,
    ) -> Result<(Rotation<T, I>, usize, f64, f64), CalibrationError> {
        let mut r = start;
        let axis = r.z_image();
        let mut iterations = 0;
        let mut last = f64::INFINITY;
        let mut cost = self.cost(pairs, &r);
        for _ in 0..20 {
            let (g, h, _) = self.derivatives(pairs, &r);
            let (gp, hp) = (axis.dot(&g), (axis.transpose() * h * axis)[(0, 0)]);
            if !(hp > 0.0) {
                return Err(CalibrationError::Degenerate(
                    DegeneracyReason::MechanicalAxisUndetermined {
                        backend: "constrained",
                    },
                ));
            }
            let mut step = -gp / hp;
            // Backtrack on the cost outside the quadratic regime.
            let mut accepted = false;
            for _ in 0..30 {
                let cand = r.retract(&(axis * step));
                let c2 = self.cost(pairs, &cand);
                if c2 <= cost || step.abs() < QUADRATIC_REGIME {
                    r = cand;
                    cost = c2;
                    accepted = true;
                    break;
                }
                step *= 0.5;
            }
            iterations += 1;
            last = step.abs();
            if !accepted || last < self.step_tolerance {
                break;
            }
        }
        Ok((r, iterations, last, cost))
    }

    /// The disk certificate at `r` on the circle `R₀ Rz(φ)`: `gap = ‖g‖ + gᵀx̂`, `g = ∇_x F`
    /// at `x̂ = (cos φ, sin φ)`.
    fn disk_gap(
        pairs: &[Pair],
        coef: &[(Vector2<f64>, Vector2<f64>, Vector2<f64>)],
        r0: &Rotation<T, I>,
        r: &Rotation<T, I>,
        k: f64,
    ) -> f64 {
        let phi = {
            let rel = r0.inverse() * *r;
            let m = rel.matrix();
            m[(1, 0)].atan2(m[(0, 0)])
        };
        let xh = Vector2::new(phi.cos(), phi.sin());
        let rm = r.matrix();
        let mut gx = Vector2::zeros();
        for (pr, (al, be, _)) in pairs.iter().zip(coef) {
            let rho = pr.m * (rm * pr.u - pr.v);
            let psi = rho * huber_weight(rho.norm(), k);
            gx += Vector2::new(psi.dot(al), psi.dot(be));
        }
        (gx.norm() + gx.dot(&xh)).max(0.0)
    }

    /// `Exact`: the disk relaxation, then the polish on the circle.
    fn solve_exact<S: CalibrationSensor>(
        &self,
        problem: &CalibrationProblem<S>,
        u_ca: &Vector3<f64>,
    ) -> Result<Solution, CalibrationError> {
        let k = self.huber_threshold;
        let tilt = tilt_to(u_ca);
        // Whitening at the unweighted least-squares member of the family, in closed
        // form (eq. 10 on the circle is linear in (cos φ, sin φ)); C_n depends on R only
        // to second order.
        let mt = tilt.matrix();
        let mut g0 = Vector2::zeros();
        for p in problem.postures() {
            let a = Vector3::new(p.u_t.x, p.u_t.y, 0.0);
            let b = Vector3::new(-p.u_t.y, p.u_t.x, 0.0);
            g0 += Vector2::new(
                (mt * a).dot(&p.u_i.direction),
                (mt * b).dot(&p.u_i.direction),
            );
        }
        let r0 = tilt * Rotation::<T, T>::rz(g0.y.atan2(g0.x));
        let pairs = self.pairs(problem, &r0, false)?;
        let m0 = r0.matrix();
        let amat = Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0);
        let bmat = skew(&Vector3::z());
        let cmat = Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0);
        let np = pairs.len();
        let coef: Vec<(Vector2<f64>, Vector2<f64>, Vector2<f64>)> = pairs
            .iter()
            .map(|p| {
                (
                    p.m * (m0 * amat * p.u),
                    p.m * (m0 * bmat * p.u),
                    p.m * (m0 * cmat * p.u - p.v),
                )
            })
            .collect();
        // The polish from the least-squares member first: where the disk certificate
        // holds there, that point is the relaxation's optimum (F is convex on the disk
        // and the gap bounds F(x̂) − min F), so no program is needed. Otherwise (a
        // relaxation that is not tight, or a local optimum) Clarabel solves the disk.
        if let Ok((r_quick, it_quick, last_quick, cost_quick)) = self.polish_circle(&pairs, r0) {
            let gap_quick = Self::disk_gap(&pairs, &coef, &r0, &r_quick, k);
            if gap_quick <= self.certificate_tolerance
                && (last_quick < self.step_tolerance || last_quick < QUADRATIC_REGIME)
            {
                return Ok(Solution {
                    r: r_quick,
                    iterations: it_quick,
                    termination: Termination::StepSmall {
                        step: last_quick,
                        threshold: self.step_tolerance,
                    },
                    certificate: Certificate {
                        certified: true,
                        relaxation: Relaxation::Disk,
                        gap: gap_quick,
                        relaxation_distance: Some(0.0),
                        projected: false,
                        cost: cost_quick,
                        solver_status: NOT_NEEDED,
                    },
                    held: true,
                });
            }
        }
        let huber = k.is_finite();
        // Variables: x (2), a (np), b (np if Huber).
        let nv = 2 + np + if huber { np } else { 0 };
        let (ia, ib) = (2, 2 + np);
        let mut trip = Vec::new();
        let mut bv = Vec::new();
        let mut cones = Vec::new();
        // (1, x) ∈ SOC₃
        bv.extend_from_slice(&[1.0, 0.0, 0.0]);
        trip.push((1, 0, -1.0));
        trip.push((2, 1, -1.0));
        cones.push(SecondOrderConeT(3));
        for (n, (al, be, ga)) in coef.iter().enumerate() {
            let row = bv.len();
            trip.push((row, ia + n, -1.0));
            if huber {
                trip.push((row, ib + n, -1.0));
            }
            bv.push(0.0);
            for i in 0..2 {
                trip.push((row + 1 + i, 0, -al[i]));
                trip.push((row + 1 + i, 1, -be[i]));
                bv.push(ga[i]);
            }
            cones.push(SecondOrderConeT(3));
        }
        if huber {
            let row = bv.len();
            for n in 0..np {
                trip.push((row + n, ib + n, -1.0));
                bv.push(0.0);
            }
            cones.push(NonnegativeConeT(np));
        }
        let a = csc(bv.len(), nv, &trip);
        let ptrip: Vec<(usize, usize, f64)> = (0..np).map(|n| (ia + n, ia + n, 1.0)).collect();
        let p = csc(nv, nv, &ptrip);
        let mut q = vec![0.0; nv];
        if huber {
            for qn in q.iter_mut().skip(ib) {
                *qn = k;
            }
        }
        let (x, _, status) = self.run(&p, &q, &a, &bv, &cones)?;
        let xn = (x[0] * x[0] + x[1] * x[1]).sqrt();
        if !(xn > 0.0) {
            return Err(CalibrationError::Degenerate(
                DegeneracyReason::MechanicalAxisUndetermined {
                    backend: "constrained",
                },
            ));
        }
        let distance = 1.0 - xn;
        // Project onto the circle and polish by Newton in φ (rotation about u_ca).
        let (r, it, last, cost) =
            self.polish_circle(&pairs, r0 * Rotation::<T, T>::rz(x[1].atan2(x[0])))?;
        let iterations = 1 + it;
        let gap = Self::disk_gap(&pairs, &coef, &r0, &r, k);
        let certified = gap <= self.certificate_tolerance;
        let termination = if last < self.step_tolerance || last < QUADRATIC_REGIME {
            Termination::Solver { status }
        } else {
            Termination::NoProgress {
                damping: 1.0 / last.max(f64::MIN_POSITIVE),
                limit: 1.0 / QUADRATIC_REGIME,
            }
        };
        Ok(Solution {
            r,
            iterations,
            termination,
            certificate: Certificate {
                certified,
                relaxation: Relaxation::Disk,
                gap,
                relaxation_distance: Some(distance),
                projected: distance.abs() > 1e-9,
                cost,
                solver_status: status,
            },
            held: true,
        })
    }

    /// The weighted Wahba start.
    fn wahba(pairs: &[Pair]) -> Result<Rotation<T, I>, CalibrationError> {
        let mut b = Matrix3::zeros();
        for p in pairs {
            b += p.v * p.u.transpose() * (p.m.norm_squared() / 2.0);
        }
        Ok(Rotation::nearest(&b, "constrained start")?)
    }

    /// One trust-region SOCP at `r`: the step δ (rad) and the model's value.
    fn socp_step(
        &self,
        pairs: &[Pair],
        r: &Rotation<T, I>,
        radius: f64,
        ball: Option<&Ball>,
    ) -> Result<(Vector3<f64>, f64, Status), CalibrationError> {
        let k = self.huber_threshold;
        let huber = k.is_finite();
        let np = pairs.len();
        let m = r.matrix();
        // Variables: y = δ / radius (3), a (np), b (np if Huber), and with the
        // tolerance cone its elastic slack t ≥ 0 (exact penalty: a linearised cone
        // that the current iterate cannot reach within the trust region stays feasible).
        let nb = 3 + np + if huber { np } else { 0 };
        let nv = nb + usize::from(ball.is_some());
        let (ia, ib) = (3, 3 + np);
        let mut trip = Vec::new();
        let mut bv = Vec::new();
        let mut cones = Vec::new();
        bv.extend_from_slice(&[1.0, 0.0, 0.0, 0.0]);
        for i in 0..3 {
            trip.push((1 + i, i, -1.0));
        }
        cones.push(SecondOrderConeT(4));
        for (n, p) in pairs.iter().enumerate() {
            let ru = m * p.u;
            let rho = p.m * (ru - p.v);
            let j = -(p.m * skew(&ru)) * radius;
            let row = bv.len();
            trip.push((row, ia + n, -1.0));
            if huber {
                trip.push((row, ib + n, -1.0));
            }
            bv.push(0.0);
            for i in 0..2 {
                for c in 0..3 {
                    trip.push((row + 1 + i, c, -j[(i, c)]));
                }
                bv.push(rho[i]);
            }
            cones.push(SecondOrderConeT(3));
        }
        if huber {
            let row = bv.len();
            for n in 0..np {
                trip.push((row + n, ib + n, -1.0));
                bv.push(0.0);
            }
            cones.push(NonnegativeConeT(np));
        }
        if let Some(ball) = ball {
            // (ε, e − [m]× δ) ∈ SOC₄, e = R e_z − u, scaled by 1/ε.
            let mz = r.z_image();
            let e = (mz - ball.u) / ball.eps;
            let sk = skew(&mz) * (radius / ball.eps);
            let row = bv.len();
            bv.push(1.0);
            trip.push((row, nb, -1.0));
            for i in 0..3 {
                for c in 0..3 {
                    trip.push((row + 1 + i, c, sk[(i, c)]));
                }
                bv.push(e[i]);
            }
            cones.push(SecondOrderConeT(4));
            let row = bv.len();
            trip.push((row, nb, -1.0));
            bv.push(0.0);
            cones.push(NonnegativeConeT(1));
        }
        let a = csc(bv.len(), nv, &trip);
        let ptrip: Vec<(usize, usize, f64)> = (0..np).map(|n| (ia + n, ia + n, 1.0)).collect();
        let p = csc(nv, nv, &ptrip);
        let mut q = vec![0.0; nv];
        if huber {
            for qn in q.iter_mut().skip(ib) {
                *qn = k;
            }
        }
        if ball.is_some() {
            q[nb] = ELASTIC_PENALTY;
        }
        let (x, obj, status) = self.run(&p, &q, &a, &bv, &cones)?;
        let obj = if ball.is_some() {
            obj - ELASTIC_PENALTY * x[nb]
        } else {
            obj
        };
        Ok((Vector3::new(x[0], x[1], x[2]) * radius, obj, status))
    }

    /// The Newton polish on the settled active set (which misfits are beyond k,
    /// whether the tolerance cone binds) from `r` at cost `cost`: (R, iterations,
    /// termination, tolerance cone active, cost). A step that does not lower the cost
    /// ends it as `NoProgress` (the active set was not settled: the caller goes back to
    /// the SOCPs).
    #[allow(clippy::type_complexity)]
    fn polish(
        &self,
        pairs: &[Pair],
        start: Rotation<T, I>,
        start_cost: f64,
        ball: Option<Ball>,
    ) -> Result<(Rotation<T, I>, usize, Termination, bool, f64), CalibrationError> {
        let mut r = start;
        let mut cost = start_cost;
        let mut iterations = 0;
        let mut termination;
        let mut active = ball.is_some_and(|b| b.value(&r) > -1e-6 * b.eps);
        termination = Termination::MaxIterations { limit: 20 };
        for _ in 0..20 {
            iterations += 1;
            let (g, h, _) = self.derivatives(pairs, &r);
            let step = match (active, ball) {
                (true, Some(b)) => {
                    // KKT with the cone's boundary as one equality:
                    // [H a; aᵀ 0][δ; μ] = [−g; −c], a = ∇c = [m]× ê.
                    let mz = r.z_image();
                    let e = mz - b.u;
                    let en = e.norm();
                    if !(en > 0.0) {
                        break;
                    }
                    let eh = e / en;
                    let av = skew(&mz) * eh;
                    // The Lagrangian's Hessian H + μ ∇²c, μ from the gradient.
                    let mu = (-(g.dot(&av)) / av.norm_squared()).max(0.0);
                    let sk = skew(&mz);
                    let c2 = sk.transpose() * (Matrix3::identity() - eh * eh.transpose()) * sk / en
                        + (eh * mz.transpose() + mz * eh.transpose()) * 0.5
                        - Matrix3::identity() * eh.dot(&mz);
                    let hl = h + c2 * mu;
                    let mut kkt = Matrix4::zeros();
                    kkt.fixed_view_mut::<3, 3>(0, 0).copy_from(&hl);
                    kkt.fixed_view_mut::<3, 1>(0, 3).copy_from(&av);
                    kkt.fixed_view_mut::<1, 3>(3, 0).copy_from(&av.transpose());
                    let rhs = Vector4::new(-g.x, -g.y, -g.z, -(en - b.eps));
                    match kkt.lu().solve(&rhs) {
                        Some(s) => Vector3::new(s[0], s[1], s[2]),
                        None => break,
                    }
                }
                _ => match h.cholesky() {
                    Some(c) => -c.solve(&g),
                    None => {
                        return Err(CalibrationError::Degenerate(
                            DegeneracyReason::SingularHessian {
                                backend: "constrained",
                            },
                        ))
                    }
                },
            };
            let size = step.norm();
            if !size.is_finite() {
                break;
            }
            let cand = r.retract(&step);
            // A free step that leaves the tolerance ball makes the cone active.
            if let (false, Some(b)) = (active, ball) {
                if b.value(&cand) > 0.0 {
                    active = true;
                    continue;
                }
            }
            let c2 = self.cost(pairs, &cand);
            if c2 <= cost + 1e-12 * cost.abs().max(1.0) || size < QUADRATIC_REGIME || active {
                r = cand;
                cost = c2;
            } else {
                termination = Termination::NoProgress {
                    damping: 1.0 / size,
                    limit: 1.0 / QUADRATIC_REGIME,
                };
                break;
            }
            if size < self.step_tolerance {
                termination = Termination::StepSmall {
                    step: size,
                    threshold: self.step_tolerance,
                };
                break;
            }
        }
        Ok((r, iterations, termination, active, cost))
    }

    /// Sequential SOCPs from `r`, then the Newton polish: (R, iterations,
    /// termination, solver status, tolerance cone active, cost). With `settled` (the
    /// active set found by an earlier pass, the pairs only re-whitened since) the polish
    /// is tried first, and the SOCPs run only if it does not converge; `status` is the
    /// solver status to report when no program is solved.
    #[allow(clippy::type_complexity)]
    fn descend(
        &self,
        pairs: &[Pair],
        start: Rotation<T, I>,
        ball: Option<Ball>,
        settled: bool,
        status: Status,
    ) -> Result<(Rotation<T, I>, usize, Termination, Status, bool, f64), CalibrationError> {
        let mut r = start;
        let mut cost = self.cost(pairs, &r);
        let mut radius = self.initial_radius;
        let mut iterations = 0;
        let mut status = status;
        let mut termination = Termination::MaxIterations {
            limit: self.max_iterations,
        };
        if settled {
            let (r2, it, term, active, c2) = self.polish(pairs, r, cost, ball)?;
            iterations += it;
            if term.converged() {
                return Ok((r2, iterations, term, status, active, c2));
            }
            if c2 < cost {
                r = r2;
                cost = c2;
            }
        }
        let mut programs = 0;
        while programs < self.max_iterations {
            programs += 1;
            iterations += 1;
            let (step, model) =
                match self.socp_step(pairs, &r, radius, ball.as_ref()) {
                    Ok((step, model, st)) => {
                        status = st;
                        (step, model)
                    }
                    // A program Clarabel cannot solve (badly scaled, misfits of thousands
                    // of σ): the Gauss–Newton step of the Huber cost, clipped to the trust
                    // region, with its quadratic model.
                    Err(CalibrationError::Solver { .. }) => {
                        status = Status::Fallback;
                        let (g, h, _) = self.derivatives(pairs, &r);
                        let full = h.cholesky().map(|c| -c.solve(&g)).ok_or(
                            CalibrationError::Degenerate(DegeneracyReason::SingularHessian {
                                backend: "constrained",
                            }),
                        )?;
                        let step = if full.norm() > radius {
                            full * (radius / full.norm())
                        } else {
                            full
                        };
                        (
                            step,
                            cost + g.dot(&step) + 0.5 * (step.transpose() * h * step)[(0, 0)],
                        )
                    }
                    Err(e) => return Err(e),
                };
            let size = step.norm();
            let cand = r.retract(&step);
            let c2 = self.cost(pairs, &cand);
            let pred = cost - model;
            let ratio = if pred > 0.0 { (cost - c2) / pred } else { -1.0 };
            if ratio > 0.0 || size < QUADRATIC_REGIME {
                r = cand;
                cost = c2;
                if ratio > 0.75 && size > 0.99 * radius {
                    radius *= 2.0;
                }
            }
            if ratio < 0.25 && size >= QUADRATIC_REGIME {
                radius /= 4.0;
            }
            // A step the trust region did not clip has (nearly always) settled the
            // active set (which misfits are beyond k, whether the tolerance cone binds):
            // Newton from here. Newton re-evaluates the active set at every step, and
            // where it cannot lower the cost the SOCPs go on from the better point.
            if (ratio > 0.0 && size < 0.5 * radius) || size < QUADRATIC_REGIME {
                let (r2, it, term, active, c2) = self.polish(pairs, r, cost, ball)?;
                iterations += it;
                if term.converged() || size < QUADRATIC_REGIME {
                    return Ok((r2, iterations, term, status, active, c2));
                }
                if c2 < cost {
                    r = r2;
                    cost = c2;
                }
            }
            if radius < self.step_tolerance {
                termination = Termination::NoProgress {
                    damping: 1.0 / radius,
                    limit: 1.0 / self.step_tolerance,
                };
                break;
            }
        }
        let active = ball.is_some_and(|b| b.value(&r) > -1e-6 * b.eps);
        Ok((r, iterations, termination, status, active, cost))
    }

    /// Three degrees of freedom: sequential SOCPs, Newton polish, the conv(SO(3))
    /// certificate.
    fn solve_free<S: CalibrationSensor>(
        &self,
        problem: &CalibrationProblem<S>,
        start: Option<&Rotation<T, I>>,
        ball: Option<Ball>,
        weighted_mechanical: bool,
    ) -> Result<Solution, CalibrationError> {
        // Whiten at the start (or at the unweighted-Wahba rotation), start from the
        // weighted Wahba solution.
        let provisional = match start {
            Some(s) => *s,
            None => {
                let mut b = Matrix3::zeros();
                for p in problem.postures() {
                    b += p.u_i.direction * p.u_t.transpose();
                }
                if weighted_mechanical {
                    if let Some(m) = problem.mechanical() {
                        b += m.direction * Vector3::z().transpose();
                    }
                }
                Rotation::nearest(&b, "constrained start")?
            }
        };
        let mut pairs = self.pairs(problem, &provisional, weighted_mechanical)?;
        let mut r = match start {
            Some(s) => *s,
            None => Self::wahba(&pairs)?,
        };
        // Descend; re-whiten where the result is far from where the weights were
        // evaluated (a far start), and descend again from there.
        let mut whitened_at = provisional;
        let mut total = 0;
        let (mut termination, mut active, mut cost);
        let mut status = Status::Solved;
        let mut pass = 0;
        loop {
            let d = self.descend(&pairs, r, ball, pass > 0, status)?;
            r = d.0;
            total += d.1;
            termination = d.2;
            status = d.3;
            active = d.4;
            cost = d.5;
            pass += 1;
            if r.angle_to(&whitened_at) <= REWHITEN || pass >= 4 {
                break;
            }
            whitened_at = r;
            pairs = self.pairs(problem, &r, weighted_mechanical)?;
        }
        let iterations = total;
        // The certificate: F + μ c over conv(SO(3)).
        let (g, _, mut gr) = self.derivatives(&pairs, &r);
        let mut slack_term = 0.0;
        if let (true, Some(b)) = (active, ball) {
            let mz = r.z_image();
            let e = mz - b.u;
            let en = e.norm();
            if en > 0.0 {
                let av = skew(&mz) * (e / en);
                let mu = (-(g.dot(&av)) / av.norm_squared()).max(0.0);
                gr += (e / en) * Vector3::z().transpose() * mu;
                slack_term = -mu * b.value(&r).min(0.0);
            }
        }
        let qm = quaternion_form(&gr);
        let qh = r.to_unit_quaternion();
        let qv = Vector4::new(qh.w, qh.i, qh.j, qh.k);
        let at = (qv.transpose() * qm * qv)[(0, 0)];
        let lmin = qm.symmetric_eigenvalues().min();
        let gap = (at - lmin + slack_term).max(0.0);
        Ok(Solution {
            r,
            iterations,
            termination,
            certificate: Certificate {
                certified: gap <= self.certificate_tolerance,
                relaxation: Relaxation::ConvSo3,
                gap,
                relaxation_distance: None,
                projected: false,
                cost,
                solver_status: status,
            },
            held: active,
        })
    }

    /// The covariance of δ by the sandwich formula (module doc, Uncertainty).
    fn covariance<S: CalibrationSensor>(
        &self,
        problem: &CalibrationProblem<S>,
        r: &Rotation<T, I>,
        held: bool,
        weighted_mechanical: bool,
    ) -> Result<Matrix3<f64>, CalibrationError> {
        let k = self.huber_threshold;
        let (ea, eb) = huber_moments(k);
        let pairs = self.pairs(problem, r, weighted_mechanical)?;
        let rm = r.matrix();
        let np = problem.postures().len();
        // Per pair: J, D for H and the common errors, D for the pair's own variance.
        let mut js = Vec::with_capacity(pairs.len());
        let mut dh = Vec::with_capacity(pairs.len());
        let mut dv = Vec::with_capacity(pairs.len());
        for p in &pairs {
            let ru = rm * p.u;
            let rho = p.m * (ru - p.v);
            js.push(-(p.m * skew(&ru)));
            if rho.norm() > GROSS_RADIUS.max(k) {
                let d = huber_jacobian(&rho, k);
                dh.push(d);
                dv.push(d);
            } else {
                dh.push(Matrix2::identity() * ea);
                dv.push(Matrix2::identity() * eb.sqrt());
            }
        }
        // Influence matrices: posture variance (av), common errors (ah), mechanical.
        #[allow(clippy::type_complexity)]
        let (av, ah, amech): (Vec<Matrix3<f64>>, Vec<Matrix3<f64>>, Option<Matrix3<f64>>) = if held
        {
            let u = r.z_image();
            let mut d = 0.0;
            let mut s = Vector3::zeros().transpose();
            for ((j, dhn), _) in js.iter().zip(&dh).zip(&pairs) {
                let jn = j * u;
                d += (jn.transpose() * dhn * jn)[(0, 0)];
                s += jn.transpose() * dhn * j;
            }
            if !(d > 0.0) {
                return Err(CalibrationError::Degenerate(
                    DegeneracyReason::MechanicalAxisUndetermined {
                        backend: "constrained",
                    },
                ));
            }
            let make = |ds: &[Matrix2<f64>]| -> Vec<Matrix3<f64>> {
                js.iter()
                    .zip(ds)
                    .zip(&pairs)
                    .map(|((j, dn), p)| u * ((j * u).transpose() * dn * p.m) / d)
                    .collect()
            };
            let ux = skew(&u);
            (make(&dv), make(&dh), Some(ux - u * (s * ux) / d))
        } else {
            let mut h = Matrix3::zeros();
            for (j, dhn) in js.iter().zip(&dh) {
                h += j.transpose() * dhn * j;
            }
            let hi = h
                .try_inverse()
                .filter(|x| x.iter().all(|v| v.is_finite()))
                .ok_or(CalibrationError::Degenerate(
                    DegeneracyReason::SingularInformation {
                        backend: "constrained",
                    },
                ))?;
            let make = |ds: &[Matrix2<f64>]| -> Vec<Matrix3<f64>> {
                js.iter()
                    .zip(ds)
                    .zip(&pairs)
                    .map(|((j, dn), p)| hi * j.transpose() * dn * p.m)
                    .collect()
            };
            (make(&dv), make(&dh), None)
        };
        let mut cov = Matrix3::zeros();
        for (n, a) in av.iter().enumerate() {
            let c3 = if n < np {
                let p = &problem.postures()[n];
                p.u_i.covariance + rm * p.u_t_covariance * rm.transpose()
            } else {
                problem
                    .mechanical()
                    .map(|m| m.covariance)
                    .unwrap_or_else(Matrix3::zeros)
            };
            cov += a * c3 * a.transpose();
        }
        if let (Some(a), Some(m)) = (amech, problem.mechanical()) {
            cov += a * m.covariance * a.transpose();
        }
        if let Some(common) = problem.common_errors().filter(|c| !c.is_empty()) {
            // G Σ_e Gᵀ = (G L)(G L)ᵀ, G L = Σ_n A_n R [u_T,n]× (S_n L): 3 × m, never m × m.
            let mut gl = DMatrix::<f64>::zeros(3, common.len());
            for ((a, p), sl) in ah.iter().zip(problem.postures()).zip(common.weighted()) {
                let kk = a * rm * skew(&p.u_t);
                gl += DMatrix::from_column_slice(3, 3, kk.as_slice()) * sl;
            }
            let c = &gl * gl.transpose();
            for i in 0..3 {
                for j in 0..3 {
                    cov[(i, j)] += c[(i, j)];
                }
            }
        }
        Ok((cov + cov.transpose()) * 0.5)
    }

    /// Solves the problem and returns the report with the optimality `Certificate`.
    ///
    /// The report's `termination` is Clarabel's status (`Exact`) or the iteration's
    /// (`StepSmall`, …); a result that is not certified globally optimal adds a warning
    /// saying so, with the gap.
    ///
    /// # Errors
    /// [`CalibrationError::TooFewPostures`], [`CalibrationError::Degenerate`] (tilts that do
    /// not determine R, a singular pair covariance), [`CalibrationError::BadSetting`],
    /// [`CalibrationError::Solver`] when Clarabel fails on the disk program.
    pub fn solve_certified<S: CalibrationSensor>(
        &self,
        problem: &CalibrationProblem<S>,
        start: Option<&Rotation<T, I>>,
    ) -> Result<(CalibrationReport, Certificate), CalibrationError> {
        let obs = problem.check_common("constrained", 2)?;
        self.check_settings()?;
        let (sol, weighted) = match (problem.mechanical(), self.mechanical) {
            (Some(m), MechanicalMode::Exact) => (self.solve_exact(problem, &m.direction)?, false),
            (Some(m), MechanicalMode::Tolerance { epsilon }) => {
                let eps = epsilon.unwrap_or(3.0 * problem.noise().mechanical_adjustment.max(1e-9));
                let ball = Ball {
                    u: m.direction,
                    eps,
                };
                (self.solve_free(problem, start, Some(ball), false)?, false)
            }
            (Some(_), MechanicalMode::Weighted) => {
                (self.solve_free(problem, start, None, true)?, true)
            }
            (None, _) => (self.solve_free(problem, start, None, false)?, false),
        };
        let cov = self.covariance(problem, &sol.r, sol.held, weighted)?;
        let mut report = CalibrationReport::assemble(
            "constrained",
            problem,
            sol.r,
            Some(cov),
            sol.iterations,
            sol.certificate.cost,
            sol.termination,
            obs,
        );
        if sol.held && problem.mechanical().is_some() {
            super::penalty_lm::warn_hard_mechanical(&mut report, problem);
        }
        let c = &sol.certificate;
        if !c.certified {
            report.warnings.push(Warning::NotCertified {
                relaxation: c.relaxation,
                relaxation_distance: c.relaxation_distance.unwrap_or(0.0),
                gap: c.gap,
                tolerance: self.certificate_tolerance,
            });
        }
        report.certificate = Some(sol.certificate.clone());
        Ok((report, sol.certificate))
    }
}

impl<S: CalibrationSensor> CalibrationBackend<S> for Constrained {
    fn name(&self) -> &'static str {
        "constrained"
    }

    fn solve_from(
        &self,
        problem: &CalibrationProblem<S>,
        start: Option<&Rotation<T, I>>,
    ) -> Result<CalibrationReport, CalibrationError> {
        self.solve_certified(problem, start).map(|(r, _)| r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quaternion_form_matches_the_rotation() {
        let g = Matrix3::new(0.3, -1.2, 0.5, 2.0, 0.1, -0.7, 0.4, 0.9, -1.5);
        let q = nalgebra::UnitQuaternion::from_euler_angles(0.3, -0.8, 1.9);
        let r = q.to_rotation_matrix();
        let qv = Vector4::new(q.w, q.i, q.j, q.k);
        let lhs = (qv.transpose() * quaternion_form(&g) * qv)[(0, 0)];
        let rhs = g.component_mul(r.matrix()).sum();
        assert!((lhs - rhs).abs() < 1e-12, "{lhs} vs {rhs}");
    }

    #[test]
    fn huber_moments_give_95_percent_efficiency() {
        let (a, b) = huber_moments(HUBER_95);
        let eff = a * a / b;
        assert!((eff - 0.95).abs() < 2e-3, "{eff}");
        assert_eq!(huber_moments(f64::INFINITY), (1.0, 1.0));
    }
}
