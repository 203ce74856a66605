//! The backends of the rotation calibration, behind one trait.

mod constrained;
pub(crate) mod influence;
mod linear;
pub mod optimal;
mod penalty_lm;

pub use constrained::{Certificate, Constrained, MechanicalMode, Relaxation, HUBER_95};
pub use linear::Linear;
pub use optimal::{covariance_at, Optimal};
pub use penalty_lm::PenaltyLm;

use super::error::CalibrationError;
use super::problem::Observability;
use super::problem::{CalibrationProblem, CalibrationSensor};
use super::report::{CalibrationReport, Rejection};
use super::warning::Warning;
use crate::frames::{Rotation, I, T};
use crate::invalid::Invalid;
use crate::sensors::Inclinometer;
use crate::termination::Termination;
use nalgebra::Matrix3;
use std::fmt;
use std::str::FromStr;

/// A solver of the transmitter-to-inclinometer rotation. A backend owns only its
/// settings; the [`CalibrationProblem`] owns the data. Object-safe: one entry point,
/// [`calibrate`], runs any of them.
///
/// Generic over the tilt sensor `S` (default the inclinometer); every built-in backend
/// implements it for every [`CalibrationSensor`].
pub trait CalibrationBackend<S: CalibrationSensor = Inclinometer>: Send + Sync {
    /// A short name ("linear", "penalty-lm", …).
    fn name(&self) -> &'static str;
    /// Solves the problem from the backend's own start (or the given one, for
    /// iterative backends; closed forms ignore it).
    fn solve_from(
        &self,
        problem: &CalibrationProblem<S>,
        start: Option<&Rotation<T, I>>,
    ) -> Result<CalibrationReport, CalibrationError>;

    /// Solves the problem from the backend's own start.
    fn solve(
        &self,
        problem: &CalibrationProblem<S>,
    ) -> Result<CalibrationReport, CalibrationError> {
        self.solve_from(problem, None)
    }
}

// ---------------------------------------------------------------------------------
// What a backend needs, public: a backend written outside the crate gets the same
// checks, σ, model tests and warnings as the built-in ones.
// ---------------------------------------------------------------------------------

/// The checks every built-in backend makes first: at least `needed` postures
/// ([`CalibrationError::TooFewPostures`], naming `backend`), and a spread of the spin
/// axes of at least [`MIN_TILT_SPREAD`](super::problem::MIN_TILT_SPREAD)
/// ([`CalibrationError::Degenerate`]: the rotation about the vertical is then not
/// determined). Returns the problem's [`Observability`] for
/// [`report_from_estimate`].
///
/// # Errors
/// As above.
pub fn check_problem<S: CalibrationSensor>(
    problem: &CalibrationProblem<S>,
    backend: &'static str,
    needed: usize,
) -> Result<Observability, CalibrationError> {
    problem.check_common(backend, needed)
}

/// The first-order covariance of an estimate `R_TI` from its influence matrices: with `e_n = δu_I,n − R δu_T,n` the misfit of posture `n` (paper eq. 9)
/// and `e_ca = δu_I,ca`, a backend whose estimate moves by `δ = Σ A_n e_n + A_ca e_ca`
/// (δ the left perturbation of R_TI, in I) has
///
/// ```text
///   Cov(δ) = Σ A_n C_n A_nᵀ + A_ca C_ca A_caᵀ + G Σ_e Gᵀ,   C_n = Σ_uI,n + R Σ_uT,n Rᵀ
/// ```
///
/// with the errors common to all postures (`G = Σ_n A_n R [u_T,n]× S_n`) when the problem
/// declares them ([`CalibrationProblem::common_errors`]). This is the sandwich
/// covariance the built-in backends report.
///
/// # Errors
/// [`CalibrationError::BadSetting`] when `postures` does not have one matrix per
/// posture, when `mechanical` is given without a mechanical adjustment in the problem
/// or missing with one, or when a matrix is not finite.
pub fn influence_covariance<S: CalibrationSensor>(
    problem: &CalibrationProblem<S>,
    rotation: &Rotation<T, I>,
    postures: &[Matrix3<f64>],
    mechanical: Option<Matrix3<f64>>,
) -> Result<Matrix3<f64>, CalibrationError> {
    let bad = |reason: Invalid| CalibrationError::BadSetting {
        item: "influence matrices",
        reason,
    };
    if postures.len() != problem.postures().len() {
        return Err(bad(Invalid::WrongCount {
            what: "",
            found: postures.len(),
            expected: problem.postures().len(),
            per: "postures",
        }));
    }
    if mechanical.is_some() != problem.mechanical().is_some() {
        return Err(bad(Invalid::Conflict(
            "the mechanical adjustment's matrix is given exactly when the problem has that reading",
        )));
    }
    if let Some(k) = postures
        .iter()
        .position(|a| a.iter().any(|v| !v.is_finite()))
    {
        return Err(bad(Invalid::Entry {
            what: "posture",
            index: k + 1,
            reason: Box::new(Invalid::NotFinite { what: "matrix" }),
        }));
    }
    if mechanical.is_some_and(|a| a.iter().any(|v| !v.is_finite())) {
        return Err(bad(Invalid::NotFinite {
            what: "the mechanical adjustment's matrix",
        }));
    }
    let inf = influence::Influence {
        postures: postures.to_vec(),
        mechanical,
    };
    Ok(influence::covariance(problem, rotation, &inf))
}

/// The report of an estimate, exactly as the built-in backends build theirs: Euler
/// angles and σ from `covariance` (`None`: no σ, and the tests that need it are not
/// made), per-posture residuals, the model test at the problem's maximum-likelihood
/// rotation, the item tests for data snooping, the agreement with the
/// maximum-likelihood estimate, and the warnings the geometry and the tests call for.
///
/// `observability` comes from [`check_problem`]; `cost` and `iterations` are the
/// backend's own; an iterative backend passes its [`Termination`] (a closed form
/// [`Termination::Direct`]). [`calibrate`] then adds the search for gross errors.
///
/// # Errors
/// [`CalibrationError::BadSetting`] for a rotation or covariance that is not finite.
#[allow(clippy::too_many_arguments)]
pub fn report_from_estimate<S: CalibrationSensor>(
    backend: &'static str,
    problem: &CalibrationProblem<S>,
    rotation: Rotation<T, I>,
    covariance: Option<Matrix3<f64>>,
    iterations: usize,
    cost: f64,
    termination: Termination,
    observability: Observability,
) -> Result<CalibrationReport, CalibrationError> {
    if rotation.matrix().iter().any(|v| !v.is_finite()) {
        return Err(CalibrationError::BadSetting {
            item: "estimate",
            reason: Invalid::of(backend, Invalid::NotFinite { what: "rotation" }),
        });
    }
    if covariance.is_some_and(|c| c.iter().any(|v| !v.is_finite())) {
        return Err(CalibrationError::BadSetting {
            item: "estimate",
            reason: Invalid::of(backend, Invalid::NotFinite { what: "covariance" }),
        });
    }
    Ok(CalibrationReport::assemble(
        backend,
        problem,
        rotation,
        covariance,
        iterations,
        cost,
        termination,
        observability,
    ))
}

/// One backend started from another's result: `then.solve_from(problem, first's R_TI)`
/// (e.g. `linear` → `penalty-lm`, the paper's scheme, or `constrained` → `optimal`).
///
/// ```
/// use wmps::calibration::{Chain, Linear, Optimal};
/// let chain: Chain = Chain { first: Box::new(Linear::default()), then: Box::new(Optimal::default()) };
/// # let _ = chain;
/// ```
pub struct Chain<S: CalibrationSensor = Inclinometer> {
    /// The backend whose result starts the second.
    pub first: Box<dyn CalibrationBackend<S>>,
    /// The backend that produces the report.
    pub then: Box<dyn CalibrationBackend<S>>,
}

impl<S: CalibrationSensor> CalibrationBackend<S> for Chain<S> {
    fn name(&self) -> &'static str {
        self.then.name()
    }
    fn solve_from(
        &self,
        problem: &CalibrationProblem<S>,
        start: Option<&Rotation<T, I>>,
    ) -> Result<CalibrationReport, CalibrationError> {
        let first = self.first.solve_from(problem, start)?;
        let mut report = self.then.solve_from(problem, Some(&first.rotation))?;
        report.iterations += first.iterations;
        Ok(report)
    }
}

/// Runs `backend` on `problem`, with the model test and data snooping of
/// [`problem.tests()`](CalibrationProblem::tests) (set them with
/// [`CalibrationProblem::with_tests`]; default α = 0.1 %, rejection on, at most 3).
///
/// # Method (quality.rs's)
/// 1. The backend solves the problem; an iterative backend that did not converge is an
///    error ([`CalibrationError::NotConverged`]).
/// 2. If the report's global test ([`CalibrationReport::fit`]) fails, the item with the
///    smallest p-value among the postures' tilt readings and the mechanical adjustment
///    ([`CalibrationReport::posture_tests`], [`CalibrationReport::mechanical_test`],
///    2-dof `T` each) is named if `T` exceeds the Šidák critical value
///    ([`CalibrationReport::item_critical`]); with [`TestOptions::reject`](crate::quality::TestOptions)
///    it is removed ([`CalibrationProblem::without_posture`],
///    [`CalibrationProblem::without_mechanical`]) and the backend re-run; repeated up
///    to `max_rejections` times. Each is recorded in [`CalibrationReport::rejections`]
///    and a warning (postures numbered from 1 as first given).
/// 3. A removal that leaves too few postures, or a problem the backend then refuses,
///    stops the search: the last report is returned with a warning.
///
/// # Errors
/// The backend's, on the problem as given.
pub fn calibrate<S: CalibrationSensor>(
    problem: &CalibrationProblem<S>,
    backend: &dyn CalibrationBackend<S>,
) -> Result<CalibrationReport, CalibrationError> {
    let opts = *problem.tests();
    let solve = |p: &CalibrationProblem<S>| -> Result<CalibrationReport, CalibrationError> {
        let rep = backend.solve(p)?;
        if !rep.termination.converged() {
            return Err(CalibrationError::NotConverged {
                backend: rep.backend,
                termination: rep.termination,
            });
        }
        Ok(rep)
    };
    let mut report = solve(problem)?;
    let mut current: Option<CalibrationProblem<S>> = None;
    let mut rejections: Vec<Rejection> = Vec::new();
    let mut notes: Vec<Warning> = Vec::new();
    while !report.fit.passed && report.fit.weighted_sum.is_finite() {
        if rejections.len() >= opts.max_rejections {
            notes.push(if opts.max_rejections == 0 {
                Warning::SearchOff
            } else {
                Warning::StillFailing {
                    rejections: rejections.len(),
                }
            });
            break;
        }
        let worst = report
            .posture_tests
            .iter()
            .enumerate()
            .map(|(k, t)| (Some(k), t))
            .chain(report.mechanical_test.iter().map(|t| (None, t)))
            .filter(|(_, t)| t.dof > 0)
            .min_by(|a, b| {
                a.1.p_value
                    .total_cmp(&b.1.p_value)
                    .then(b.1.statistic.total_cmp(&a.1.statistic))
            });
        let Some((index, test)) = worst else { break };
        let critical = if test.dof == 2 {
            report.item_critical
        } else {
            crate::quality::item_critical(
                opts.significance,
                report.posture_tests.len() + usize::from(report.mechanical_test.is_some()),
                test.dof,
            )
        };
        if !(test.statistic > critical) {
            notes.push(Warning::NoItemStandsOut {
                item: test.item,
                statistic: test.statistic,
                critical,
            });
            break;
        }
        let base = current.as_ref().unwrap_or(problem);
        let reduced = match index {
            Some(k) => base.without_posture(k),
            None => Ok(base.without_mechanical()),
        };
        // With rejection off the item is only named; otherwise the backend is re-run
        // without it (`None` also when that re-run cannot be made).
        let rerun = opts
            .reject
            .then(|| reduced.and_then(|p| solve(&p).map(|r| (p, r))).ok())
            .flatten();
        let removed = rerun.is_some();
        rejections.push(Rejection {
            test: *test,
            critical,
            fit: report.fit,
            removed,
            rejection_on: opts.reject,
        });
        match rerun {
            Some((p, r)) => {
                current = Some(p);
                report = r;
            }
            None => break,
        }
    }
    report.warnings.extend(
        rejections
            .iter()
            .map(|r| Warning::GrossError(Box::new(r.clone()))),
    );
    report.warnings.extend(notes);
    report.rejections = rejections;
    Ok(report)
}

/// The built-in backends, for choosing one at run time (e.g. from the command line).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Backend {
    /// Closed-form linear initializer (eq. 9 stacked, nearest rotation).
    Linear,
    /// The paper's penalty Levenberg–Marquardt (eq. 13).
    PenaltyLm,
    /// Orthonormality and mechanical constraints held exactly (Clarabel).
    Constrained,
    /// Maximum likelihood (weighted Wahba, refined on SO(3)).
    Optimal,
}

impl Backend {
    /// All built-in backends.
    pub const ALL: [Backend; 4] = [
        Backend::Linear,
        Backend::PenaltyLm,
        Backend::Constrained,
        Backend::Optimal,
    ];

    /// The backend with its default settings (for the tilt sensor `S` of the problem it
    /// will solve; the inclinometer where nothing else fixes it).
    pub fn instance<S: CalibrationSensor>(&self) -> Box<dyn CalibrationBackend<S>> {
        match self {
            Backend::Linear => Box::new(Linear::default()),
            Backend::PenaltyLm => Box::new(PenaltyLm::default()),
            Backend::Constrained => Box::new(Constrained::default()),
            Backend::Optimal => Box::new(Optimal::default()),
        }
    }

    /// The name used on the command line and in reports.
    pub fn name(&self) -> &'static str {
        match self {
            Backend::Linear => "linear",
            Backend::PenaltyLm => "penalty-lm",
            Backend::Constrained => "constrained",
            Backend::Optimal => "optimal",
        }
    }
}

impl fmt::Display for Backend {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A name that is not a built-in backend's ([`Backend::from_str`]).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown backend \"{given}\" (linear, penalty-lm, constrained, optimal)")]
#[non_exhaustive]
pub struct ParseBackendError {
    /// The name given.
    pub given: String,
}

impl FromStr for Backend {
    type Err = ParseBackendError;
    fn from_str(s: &str) -> Result<Self, ParseBackendError> {
        Backend::ALL
            .iter()
            .copied()
            .find(|b| b.name() == s)
            .ok_or_else(|| ParseBackendError {
                given: s.to_string(),
            })
    }
}
