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
use std::fmt;
use std::str::FromStr;

/// A solver of the transmitter-to-inclinometer rotation. A backend owns only its
/// settings; the [`CalibrationProblem`] owns the data. Object-safe: one entry point,
/// [`calibrate`], runs any of them.
pub trait CalibrationBackend: Send + Sync {
    /// A short name ("linear", "penalty-lm", …).
    fn name(&self) -> &'static str;
    /// Solves the problem.
    fn solve(&self, problem: &CalibrationProblem) -> Result<CalibrationReport, CalibrationError>;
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
