//! The backends of the rotation calibration, behind one trait.

mod constrained;
pub(crate) mod influence;
mod linear;
pub mod optimal;
mod penalty_lm;

pub use constrained::Constrained;
pub use linear::Linear;
pub use optimal::{covariance_at, Optimal};
pub use penalty_lm::PenaltyLm;

use super::error::CalibrationError;
use super::problem::CalibrationProblem;
use super::report::CalibrationReport;
use crate::frames::{Rotation, I, T};
use std::fmt;
use std::str::FromStr;

/// A solver of the transmitter-to-inclinometer rotation. A backend owns only its
/// settings; the [`CalibrationProblem`] owns the data. Object-safe: one entry point,
/// [`calibrate`], runs any of them.
pub trait CalibrationBackend: Send + Sync {
    /// A short name ("linear", "penalty-lm", …).
    fn name(&self) -> &'static str;
    /// Solves the problem from the backend's own start (or the given one, for
    /// iterative backends; closed forms ignore it).
    fn solve_from(
        &self,
        problem: &CalibrationProblem,
        start: Option<&Rotation<T, I>>,
    ) -> Result<CalibrationReport, CalibrationError>;

    /// Solves the problem from the backend's own start.
    fn solve(&self, problem: &CalibrationProblem) -> Result<CalibrationReport, CalibrationError> {
        self.solve_from(problem, None)
    }
}

/// One backend started from another's result: `then.solve_from(problem, first's R_TI)`
/// (e.g. `linear` → `penalty-lm`, the paper's scheme, or `constrained` → `optimal`).
///
/// ```
/// use wmps::calibration::{Chain, Linear, Optimal};
/// let chain = Chain { first: Box::new(Linear::default()), then: Box::new(Optimal::default()) };
/// # let _ = chain;
/// ```
pub struct Chain {
    /// The backend whose result starts the second.
    pub first: Box<dyn CalibrationBackend>,
    /// The backend that produces the report.
    pub then: Box<dyn CalibrationBackend>,
}

impl CalibrationBackend for Chain {
    fn name(&self) -> &'static str {
        self.then.name()
    }
    fn solve_from(
        &self,
        problem: &CalibrationProblem,
        start: Option<&Rotation<T, I>>,
    ) -> Result<CalibrationReport, CalibrationError> {
        let first = self.first.solve_from(problem, start)?;
        let mut report = self.then.solve_from(problem, Some(&first.rotation))?;
        report.iterations += first.iterations;
        Ok(report)
    }
}

/// Runs `backend` on `problem`.
pub fn calibrate(
    problem: &CalibrationProblem,
    backend: &dyn CalibrationBackend,
) -> Result<CalibrationReport, CalibrationError> {
    backend.solve(problem)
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

    /// The backend with its default settings.
    pub fn instance(&self) -> Box<dyn CalibrationBackend> {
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

impl FromStr for Backend {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Backend::ALL
            .iter()
            .copied()
            .find(|b| b.name() == s)
            .ok_or_else(|| {
                format!("unknown backend \"{s}\" (linear, penalty-lm, constrained, optimal)")
            })
    }
}
