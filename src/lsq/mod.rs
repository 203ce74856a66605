//! The crate's one least-squares engine: damped Gauss–Newton / Levenberg–Marquardt on a
//! manifold, fixed-size and allocation-free.
//!
//! # Problem
//! A [`LeastSquares<D>`] problem has a parameter `x` on a [`Manifold<D>`] and, at any
//! `x`, supplies its Gauss–Newton normal equations in the tangent space — what the
//! crate's solvers form per target, without a stacked Jacobian:
//!
//! ```text
//!   H = Jᵀ W J,   g = Jᵀ W r,   c = rᵀ W r        (r(x ⊞ δ) ≈ r + J δ)
//! ```
//!
//! For a problem given as residuals and a Jacobian, [`Residuals`] builds them
//! ([`NormalEquations::from_residuals`]).
//!
//! # Method (Marquardt 1963; Moré 1978; Nielsen 1999)
//! Each iteration solves, by Cholesky,
//!
//! ```text
//!   (H + λ D) δ = −g,    D = diag(H) (Marquardt's scaling; its running maximum, or I)
//! ```
//!
//! and tries `x ⊞ δ`. The step is accepted when the gain ratio
//! `ρ = (c − c(x ⊞ δ)) / (c − ‖r + J δ‖²_W)` passes [`Acceptance`]; λ then falls, else
//! it rises ([`DampingUpdate`]). The solve stops with a typed [`Termination`]:
//!
//! - `GradientSmall`: `‖g‖∞ ≤ gradient_tolerance`;
//! - `StepSmall`: the step's size ([`LeastSquares::step_size`]) is at most
//!   `step_tolerance` while λ ≤ `converged_max_damping` (a short step under heavy damping
//!   is not convergence), or an accepted step is that short;
//! - `CostStalled`: an accepted step decreased the cost by at most `cost_tolerance`
//!   (relative);
//! - `MaxIterations`, `NoProgress` (λ beyond `max_damping`: no step decreases the cost),
//!   `Stopped` (the observer asked to stop).
//!
//! # Convergence shortcuts (as resection and penalty-lm use them)
//! - [`Options::apply_converged_step`]: the final short step is applied without a new
//!   evaluation; the problem updates its residuals to first order
//!   ([`LeastSquares::apply_first_order`], `r ← r + J δ`, exact to `O(δ²)`), and the
//!   returned normal equations are those of the last evaluation with the cost updated
//!   to the model's.
//! - [`Options::untested_step_below`]: a step shorter than this is accepted without the
//!   gain test (in that zone the cost's change is round-off), the problem re-evaluated.
//!
//! # Cost of an iteration
//! One evaluation of the problem and one `D × D` Cholesky, no allocation: resection
//! (`D = 6`) and positioning (`D = 3`) run on it at the cost of their evaluation.

pub(crate) mod dense;
pub mod manifold;

pub use manifold::{Manifold, Product};

use crate::termination::Termination;
use dense::Cholesky;
use nalgebra::{SMatrix, SVector};
use std::ops::ControlFlow;

/// The Gauss–Newton normal equations of a problem at a point (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct NormalEquations<const D: usize> {
    /// `H = Jᵀ W J` (symmetric positive semidefinite).
    pub hessian: SMatrix<f64, D, D>,
    /// `g = Jᵀ W r` (half the cost's gradient).
    pub gradient: SVector<f64, D>,
    /// `c = rᵀ W r`.
    pub cost: f64,
}

impl<const D: usize> NormalEquations<D> {
    /// From its parts.
    pub fn new(hessian: SMatrix<f64, D, D>, gradient: SVector<f64, D>, cost: f64) -> Self {
        Self {
            hessian,
            gradient,
            cost,
        }
    }

    /// From residuals `r` (`M` rows) and their Jacobian `J` (`M × D`), unweighted
    /// (`W = I`; whiten the rows to weight them).
    pub fn from_residuals<const M: usize>(
        residuals: &SVector<f64, M>,
        jacobian: &SMatrix<f64, M, D>,
    ) -> Self {
        Self {
            hessian: jacobian.tr_mul(jacobian),
            gradient: jacobian.tr_mul(residuals),
            cost: residuals.norm_squared(),
        }
    }

    /// Whether every entry is finite.
    #[inline(always)]
    #[allow(clippy::eq_op)] // `v − v` on purpose (see below)
    pub fn is_finite(&self) -> bool {
        // `v − v` is 0 for a finite v and NaN otherwise: one branch-free sum.
        let mut acc = self.cost - self.cost;
        for v in self.hessian.as_slice() {
            acc += v - v;
        }
        for v in self.gradient.as_slice() {
            acc += v - v;
        }
        acc == 0.0
    }

    /// The model cost `‖r + J δ‖²_W = c + 2 gᵀδ + δᵀ H δ` after a step `δ`. (Inlined
    /// only where the compiler chooses: always inlined, positioning gained 37
    /// instructions and resection lost 66–168.)
    #[inline]
    pub fn model_cost(&self, delta: &SVector<f64, D>) -> f64 {
        self.cost + 2.0 * self.gradient.dot(delta) + delta.dot(&(self.hessian * delta))
    }
}

/// A least-squares problem on a manifold (see the module docs).
pub trait LeastSquares<const D: usize> {
    /// The parameter.
    type Param: Manifold<D>;

    /// The normal equations at `x`; `None` where the residuals cannot be evaluated (a
    /// point outside the model's domain, a non-finite value): the solver treats that as
    /// a rejected step.
    fn normal_equations(&mut self, x: &Self::Param) -> Option<NormalEquations<D>>;

    /// The size of a step `δ` at `x` compared with [`Options::step_tolerance`]. Default
    /// `‖δ‖` (absolute); a problem whose parameters mix units scales them here.
    fn step_size(&self, _x: &Self::Param, delta: &SVector<f64, D>) -> f64 {
        delta.norm()
    }

    /// Called when [`Options::apply_converged_step`] applies the step `δ` without a new
    /// evaluation: a problem that keeps its residuals updates them to first order
    /// (`r ← r + J δ`). Default: nothing.
    fn apply_first_order(&mut self, _delta: &SVector<f64, D>) {}

    /// The point last evaluated ([`normal_equations`](Self::normal_equations)) is now
    /// the current one: called after the start's evaluation and after every accepted
    /// step. A problem that keeps per-term scratch of its evaluations (Jacobians,
    /// residuals) in two buffers, the current point's and the trial's, swaps them here.
    /// Default: nothing.
    fn accept(&mut self) {}
}

/// A problem given as residuals and a Jacobian (for simple problems; `M` rows).
///
/// `f(x)` returns `(r, J)` or `None` outside its domain.
pub struct Residuals<P, F, const M: usize, const D: usize> {
    f: F,
    _param: std::marker::PhantomData<fn(&P)>,
}

impl<P, F, const M: usize, const D: usize> Residuals<P, F, M, D>
where
    P: Manifold<D>,
    F: FnMut(&P) -> Option<(SVector<f64, M>, SMatrix<f64, M, D>)>,
{
    /// The problem of the residual function `f`.
    pub fn new(f: F) -> Self {
        Self {
            f,
            _param: std::marker::PhantomData,
        }
    }
}

impl<P, F, const M: usize, const D: usize> LeastSquares<D> for Residuals<P, F, M, D>
where
    P: Manifold<D>,
    F: FnMut(&P) -> Option<(SVector<f64, M>, SMatrix<f64, M, D>)>,
{
    type Param = P;
    fn normal_equations(&mut self, x: &P) -> Option<NormalEquations<D>> {
        let (r, j) = (self.f)(x)?;
        Some(NormalEquations::from_residuals(&r, &j))
    }
}

/// How λ changes after a step.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum DampingUpdate {
    /// Nielsen (1999): on acceptance `λ ← λ · max(1/3, 1 − (2ρ − 1)³)`, `ν ← 2`; on
    /// rejection `λ ← λ ν`, `ν ← 2ν`.
    Nielsen,
    /// Fixed factors: on acceptance `λ ← max(λ · decrease, min)`; on rejection
    /// `λ ← max(λ, restart) · increase` (resection's 0.1, 10, 1e-15, 1e-6); where the
    /// damped system cannot be factored, `λ ← λ · increase`.
    Factors {
        /// Factor on acceptance (< 1).
        decrease: f64,
        /// Factor on rejection (> 1).
        increase: f64,
        /// Floor of λ after an acceptance.
        min: f64,
        /// Floor of λ before a rejection's increase.
        restart: f64,
    },
}

/// When a step is accepted.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum Acceptance {
    /// The gain ratio ρ exceeds the value (Moré's 1e-4).
    GainRatio(f64),
    /// The cost does not increase (`c(x ⊞ δ) ≤ c`).
    CostNotIncreased,
    /// Every step that can be evaluated is taken (Gauss–Newton with `λ = 0`, as
    /// positioning uses it from its linear start).
    Always,
}

/// The damping's scaling matrix `D` in `(H + λ D) δ = −g`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Scaling {
    /// `D = I` (Levenberg).
    Identity,
    /// `D = diag(H)` at the current point (Marquardt).
    Diagonal,
    /// `D` the running maximum of `diag(H)` over the iterations (Moré 1978).
    DiagonalMax,
}

/// Settings of [`solve`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct Options {
    /// Iteration limit (an iteration is one linear solve). Default 100.
    pub max_iterations: usize,
    /// Start of λ. Default 1e-9.
    pub initial_damping: f64,
    /// λ beyond this ends the solve with `NoProgress`. Default 1e10.
    pub max_damping: f64,
    /// How λ changes. Default [`DampingUpdate::Nielsen`].
    pub damping_update: DampingUpdate,
    /// When a step is accepted. Default `GainRatio(1e-4)`.
    pub acceptance: Acceptance,
    /// The damping's scaling. Default [`Scaling::DiagonalMax`].
    pub scaling: Scaling,
    /// Step tolerance on [`LeastSquares::step_size`]. Default 1e-12. An accepted step
    /// that short (computed with λ ≤ `converged_max_damping`) also ends the solve.
    pub step_tolerance: f64,
    /// Tolerance on `‖g‖∞`. Default 0 (off).
    pub gradient_tolerance: f64,
    /// Tolerance on the relative cost decrease of an accepted step. Default 0 (off).
    pub cost_tolerance: f64,
    /// A short step is convergence only while λ is at most this. Default ∞.
    pub converged_max_damping: f64,
    /// Apply the final short step without a new evaluation (see the module docs).
    /// Default false.
    pub apply_converged_step: bool,
    /// Take an undamped Gauss–Newton step shorter than this without the gain test (see
    /// the module docs). Default `None`.
    pub untested_step_below: Option<f64>,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            initial_damping: 1e-9,
            max_damping: 1e10,
            damping_update: DampingUpdate::Nielsen,
            acceptance: Acceptance::GainRatio(1e-4),
            scaling: Scaling::DiagonalMax,
            step_tolerance: 1e-12,
            gradient_tolerance: 0.0,
            cost_tolerance: 0.0,
            converged_max_damping: f64::INFINITY,
            apply_converged_step: false,
            untested_step_below: None,
        }
    }
}

impl Options {
    /// Checks the settings; `Err` names the first out of its domain. (Inlined: a solve
    /// calls it once, and where the settings are constants the checks fold away.)
    #[inline(always)]
    pub fn validate(&self) -> Result<(), LsqError> {
        let bad = |item: &'static str, value: f64| LsqError::BadOption { item, value };
        if !(self.initial_damping >= 0.0) || !self.initial_damping.is_finite() {
            return Err(bad("initial_damping", self.initial_damping));
        }
        if !(self.max_damping > 0.0) {
            return Err(bad("max_damping", self.max_damping));
        }
        for (item, v) in [
            ("step_tolerance", self.step_tolerance),
            ("gradient_tolerance", self.gradient_tolerance),
            ("cost_tolerance", self.cost_tolerance),
            ("converged_max_damping", self.converged_max_damping),
        ] {
            if !(v >= 0.0) {
                return Err(bad(item, v));
            }
        }
        if let Some(v) = self.untested_step_below {
            if !(v >= 0.0) {
                return Err(bad("untested_step_below", v));
            }
        }
        if let DampingUpdate::Factors {
            decrease,
            increase,
            min,
            restart,
        } = self.damping_update
        {
            if !(decrease > 0.0 && decrease < 1.0) {
                return Err(bad("damping_update.decrease", decrease));
            }
            if !(increase > 1.0) || !increase.is_finite() {
                return Err(bad("damping_update.increase", increase));
            }
            if !(min >= 0.0) {
                return Err(bad("damping_update.min", min));
            }
            if !(restart > 0.0) || !restart.is_finite() {
                return Err(bad("damping_update.restart", restart));
            }
        }
        if let Acceptance::GainRatio(v) = self.acceptance {
            if !(0.0..1.0).contains(&v) {
                return Err(bad("acceptance", v));
            }
        }
        Ok(())
    }
}

/// Why a solve could not run.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum LsqError {
    /// A setting out of its domain.
    #[error("least-squares option {item}: {value} is out of its domain")]
    BadOption {
        /// The setting.
        item: &'static str,
        /// Its value.
        value: f64,
    },
    /// The problem cannot be evaluated at the start (outside its domain or not finite).
    #[error("least squares: the problem cannot be evaluated at the start")]
    BadStart,
}

/// What the observer sees after each iteration.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct Iteration {
    /// The iteration, from 1.
    pub iteration: usize,
    /// The cost after it (the current point's).
    pub cost: f64,
    /// The size of the step tried ([`LeastSquares::step_size`]; NaN if the damped system
    /// could not be factored).
    pub step: f64,
    /// λ with which the step was computed.
    pub damping: f64,
    /// Whether the step was taken.
    pub accepted: bool,
}

/// The result of [`solve`]: the last iterate whatever the termination.
#[derive(Debug, Clone)]
#[non_exhaustive]
pub struct Solution<P, const D: usize> {
    /// The estimate.
    pub x: P,
    /// The normal equations at it (for the covariance `H⁻¹` of whitened residuals).
    pub normal: NormalEquations<D>,
    /// Iterations made.
    pub iterations: usize,
    /// How the solve ended.
    pub termination: Termination,
}

/// [`solve_observed`] without an observer.
#[inline]
pub fn solve<P: LeastSquares<D>, const D: usize>(
    problem: &mut P,
    start: P::Param,
    options: &Options,
) -> Result<Solution<P::Param, D>, LsqError> {
    solve_observed(problem, start, options, |_| ControlFlow::Continue(()))
}

/// Minimises the problem's cost from `start` (see the module docs). `observer` is
/// called after every iteration; `ControlFlow::Break(())` ends the solve with
/// [`Termination::Stopped`].
///
/// # Errors
/// [`LsqError::BadOption`] for settings out of their domain, [`LsqError::BadStart`]
/// where the problem cannot be evaluated at `start`.
#[inline]
pub fn solve_observed<P: LeastSquares<D>, const D: usize>(
    problem: &mut P,
    start: P::Param,
    options: &Options,
    observer: impl FnMut(&Iteration) -> ControlFlow<()>,
) -> Result<Solution<P::Param, D>, LsqError> {
    solve_inlined(problem, start, options, observer)
}

/// [`solve_observed`], inlined into its caller without condition: where the caller's
/// options are constants (positioning's), their tests fold away at compile time — the
/// per-solve overhead of the general loop (callgrind, one receiver from 4 transmitters:
/// 9.21k instructions per locate with the engine out of line, 9.03k inlined; 8.46k
/// with the hand-rolled loop, which computed no cost).
#[inline(always)]
pub(crate) fn solve_inlined<P: LeastSquares<D>, const D: usize>(
    problem: &mut P,
    start: P::Param,
    options: &Options,
    mut observer: impl FnMut(&Iteration) -> ControlFlow<()>,
) -> Result<Solution<P::Param, D>, LsqError> {
    options.validate()?;
    let o = options;
    let mut x = start;
    let mut ne = match problem.normal_equations(&x) {
        Some(ne) if ne.is_finite() => ne,
        _ => return Err(LsqError::BadStart),
    };
    problem.accept();
    // The running maximum of diag(H), kept only for the scaling that reads it.
    let mut d = if matches!(o.scaling, Scaling::DiagonalMax) {
        ne.hessian.diagonal()
    } else {
        SVector::zeros()
    };
    let mut lambda = o.initial_damping;
    let mut nu = 2.0;
    let mut iterations = 0;
    let mut termination = Termination::MaxIterations {
        limit: o.max_iterations,
    };
    let grow = |lambda: &mut f64, nu: &mut f64| match o.damping_update {
        DampingUpdate::Nielsen => {
            *lambda *= *nu;
            *nu *= 2.0;
        }
        DampingUpdate::Factors {
            increase, restart, ..
        } => *lambda = lambda.max(restart) * increase,
    };
    while iterations < o.max_iterations {
        iterations += 1;
        // ‖g‖∞ only where the test is on.
        if o.gradient_tolerance > 0.0 {
            let g_inf = ne.gradient.amax();
            if g_inf <= o.gradient_tolerance {
                termination = Termination::GradientSmall {
                    gradient: g_inf,
                    threshold: o.gradient_tolerance,
                };
                break;
            }
        }
        if let Some(below) = o.untested_step_below {
            // The undamped Gauss–Newton step first: in the round-off zone it is taken
            // without the gain test (damping there would only slow the convergence).
            if let Some(gn) = Cholesky::new(&ne.hessian).map(|ch| -ch.solve(&ne.gradient)) {
                let size = problem.step_size(&x, &gn);
                if size <= o.step_tolerance {
                    if o.apply_converged_step {
                        ne.cost = ne.model_cost(&gn).max(0.0);
                        x = x.retract(&gn);
                        problem.apply_first_order(&gn);
                    }
                    termination = Termination::StepSmall {
                        step: size,
                        threshold: o.step_tolerance,
                    };
                    let _ = observer(&Iteration {
                        iteration: iterations,
                        cost: ne.cost,
                        step: size,
                        damping: 0.0,
                        accepted: o.apply_converged_step,
                    });
                    break;
                }
                if size < below {
                    let xn = x.retract(&gn);
                    if let Some(tr) = match problem.normal_equations(&xn) {
                        Some(tr) if tr.is_finite() => Some(tr),
                        _ => None,
                    } {
                        x = xn;
                        ne = tr;
                        problem.accept();
                        if matches!(o.scaling, Scaling::DiagonalMax) {
                            for k in 0..D {
                                d[k] = d[k].max(ne.hessian[(k, k)]);
                            }
                        }
                        let it = Iteration {
                            iteration: iterations,
                            cost: ne.cost,
                            step: size,
                            damping: 0.0,
                            accepted: true,
                        };
                        if observer(&it).is_break() {
                            termination = Termination::Stopped {
                                iteration: iterations,
                            };
                            break;
                        }
                        continue;
                    }
                }
            }
        }
        let mut a = ne.hessian;
        for k in 0..D {
            let dk = match o.scaling {
                Scaling::Identity => 1.0,
                Scaling::Diagonal => ne.hessian[(k, k)].max(1e-300),
                Scaling::DiagonalMax => d[k].max(1e-300),
            };
            a[(k, k)] += lambda * dk;
        }
        let tried = lambda;
        let Some(ch) = Cholesky::new(&a) else {
            match o.damping_update {
                DampingUpdate::Factors { increase, .. } => {
                    lambda = lambda.max(f64::MIN_POSITIVE) * increase;
                }
                DampingUpdate::Nielsen => grow(&mut lambda, &mut nu),
            }
            let it = Iteration {
                iteration: iterations,
                cost: ne.cost,
                step: f64::NAN,
                damping: tried,
                accepted: false,
            };
            if observer(&it).is_break() {
                termination = Termination::Stopped {
                    iteration: iterations,
                };
                break;
            }
            if lambda > o.max_damping {
                termination = Termination::NoProgress {
                    damping: lambda,
                    limit: o.max_damping,
                };
                break;
            }
            continue;
        };
        let delta = -ch.solve(&ne.gradient);
        let step = problem.step_size(&x, &delta);
        if !step.is_finite() {
            grow(&mut lambda, &mut nu);
        } else if step <= o.step_tolerance && lambda <= o.converged_max_damping {
            if o.apply_converged_step {
                ne.cost = ne.model_cost(&delta).max(0.0);
                x = x.retract(&delta);
                problem.apply_first_order(&delta);
            }
            termination = Termination::StepSmall {
                step,
                threshold: o.step_tolerance,
            };
            let it = Iteration {
                iteration: iterations,
                cost: ne.cost,
                step,
                damping: tried,
                accepted: o.apply_converged_step,
            };
            let _ = observer(&it);
            break;
        }
        let mut accepted = false;
        let mut stop: Option<Termination> = None;
        if step.is_finite() {
            let xn = x.retract(&delta);
            // (the finiteness test below, not `Option::filter`: callgrind found the latter
            // out of line)
            if let Some(tr) = problem.normal_equations(&xn) {
                let actual = ne.cost - tr.cost;
                // The gain ratio only where the acceptance or the damping reads it.
                let needs_rho = matches!(o.acceptance, Acceptance::GainRatio(_))
                    || matches!(o.damping_update, DampingUpdate::Nielsen);
                let rho = if needs_rho {
                    let pred = ne.cost - ne.model_cost(&delta);
                    if pred > 0.0 {
                        actual / pred
                    } else {
                        -1.0
                    }
                } else {
                    f64::NAN
                };
                let ok = match o.acceptance {
                    Acceptance::GainRatio(min) => rho > min,
                    Acceptance::CostNotIncreased => tr.cost <= ne.cost,
                    Acceptance::Always => true,
                };
                if ok && tr.is_finite() {
                    accepted = true;
                    let rel = actual / ne.cost.max(f64::MIN_POSITIVE);
                    x = xn;
                    ne = tr;
                    problem.accept();
                    if matches!(o.scaling, Scaling::DiagonalMax) {
                        for k in 0..D {
                            d[k] = d[k].max(ne.hessian[(k, k)]);
                        }
                    }
                    match o.damping_update {
                        DampingUpdate::Nielsen => {
                            lambda *= (1.0f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3));
                            nu = 2.0;
                        }
                        DampingUpdate::Factors { decrease, min, .. } => {
                            lambda = (lambda * decrease).max(min);
                        }
                    }
                    if step <= o.step_tolerance * (1.0 + o.step_tolerance)
                        && tried <= o.converged_max_damping
                    {
                        stop = Some(Termination::StepSmall {
                            step,
                            threshold: o.step_tolerance,
                        });
                    } else if o.cost_tolerance > 0.0 && rel.abs() <= o.cost_tolerance {
                        stop = Some(Termination::CostStalled {
                            relative_decrease: rel,
                            threshold: o.cost_tolerance,
                        });
                    }
                }
            }
            if !accepted {
                grow(&mut lambda, &mut nu);
            }
        }
        let it = Iteration {
            iteration: iterations,
            cost: ne.cost,
            step,
            damping: tried,
            accepted,
        };
        if let Some(t) = stop {
            let _ = observer(&it);
            termination = t;
            break;
        }
        if observer(&it).is_break() {
            termination = Termination::Stopped {
                iteration: iterations,
            };
            break;
        }
        if lambda > o.max_damping {
            termination = Termination::NoProgress {
                damping: lambda,
                limit: o.max_damping,
            };
            break;
        }
    }
    Ok(Solution {
        x,
        normal: ne,
        iterations,
        termination,
    })
}
