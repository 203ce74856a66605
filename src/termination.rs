//! How an iterative solve ended.
//!
//! An `Err` means a solve could not run; a [`Termination`] in a report says how a solve
//! that ran came to an end, with the measured value and the threshold it was compared
//! with. The last iterate is always kept in the report, whatever the termination.

use serde::{Deserialize, Serialize};
use std::fmt;

/// How an iterative solver stopped.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub enum Termination {
    /// The step became smaller than the tolerance (relative to the parameters' scale).
    StepSmall {
        /// Size of the last step.
        step: f64,
        /// The threshold.
        threshold: f64,
    },
    /// The gradient of the cost fell below the tolerance.
    GradientSmall {
        /// Infinity norm of the (scaled) gradient.
        gradient: f64,
        /// The threshold.
        threshold: f64,
    },
    /// The relative decrease of the cost fell below the tolerance.
    CostStalled {
        /// The last relative decrease.
        relative_decrease: f64,
        /// The threshold.
        threshold: f64,
    },
    /// The iteration limit was reached before any other test passed.
    MaxIterations {
        /// The limit.
        limit: usize,
    },
    /// The damping parameter grew past its limit: no step decreased the cost.
    NoProgress {
        /// The damping (or inverse trust radius) reached.
        damping: f64,
        /// The limit.
        limit: f64,
    },
    /// The observer of the solve ([`crate::lsq::solve_observed`]) asked it to stop
    /// after this iteration: not converged.
    Stopped {
        /// The iteration after which it stopped.
        iteration: usize,
    },
    /// A closed-form or single-shot solution: no iteration.
    Direct,
    /// An external solver reported its own status.
    Solver {
        /// The status, typed.
        status: SolverStatus,
    },
}

/// The status of an external solver (the conic solver of the `constrained` backend)
/// or of the step that replaced it. Serialised by name (`"Solved"`, `"AlmostSolved"`,
/// as the solver names them).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[non_exhaustive]
pub enum SolverStatus {
    /// Solved to the solver's tolerances.
    Solved,
    /// Solved to its reduced tolerances.
    AlmostSolved,
    /// No program was needed (certified at the polished least-squares member).
    NotNeeded,
    /// The solver could not solve the last program; a Gauss–Newton step clipped to the
    /// trust region replaced it.
    Fallback,
}

impl SolverStatus {
    /// Whether the status is a solution (every status but `Fallback`).
    pub fn solved(&self) -> bool {
        !matches!(self, SolverStatus::Fallback)
    }

    /// The name, in words.
    pub fn as_str(&self) -> &'static str {
        match self {
            SolverStatus::Solved => "Solved",
            SolverStatus::AlmostSolved => "AlmostSolved",
            SolverStatus::NotNeeded => {
                "not needed (certified at the polished least-squares member)"
            }
            SolverStatus::Fallback => "fallback",
        }
    }
}

impl fmt::Display for SolverStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl Termination {
    /// Whether the run converged (every variant but `MaxIterations`, `NoProgress`,
    /// `Stopped` and failing external statuses).
    pub fn converged(&self) -> bool {
        match self {
            Termination::MaxIterations { .. }
            | Termination::NoProgress { .. }
            | Termination::Stopped { .. } => false,
            Termination::Solver { status } => {
                matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved)
            }
            _ => true,
        }
    }
}

impl fmt::Display for Termination {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Termination::StepSmall { step, threshold } => {
                write!(f, "step {step:.3e} below {threshold:.1e}")
            }
            Termination::GradientSmall {
                gradient,
                threshold,
            } => write!(f, "gradient {gradient:.3e} below {threshold:.1e}"),
            Termination::CostStalled {
                relative_decrease,
                threshold,
            } => write!(
                f,
                "relative cost decrease {relative_decrease:.3e} below {threshold:.1e}"
            ),
            Termination::MaxIterations { limit } => write!(f, "iteration limit {limit} reached"),
            Termination::NoProgress { damping, limit } => {
                write!(f, "no progress: damping {damping:.3e} beyond {limit:.1e}")
            }
            Termination::Stopped { iteration } => {
                write!(f, "stopped by the observer after iteration {iteration}")
            }
            Termination::Direct => write!(f, "closed form"),
            Termination::Solver { status } => write!(f, "solver status {status}"),
        }
    }
}
