use super::resection::ResectionError;
use super::warning::{ConicStatus, DegeneracyReason};
use crate::frames::FrameError;
use crate::invalid::Invalid;
use crate::sensors::SensorError;
use thiserror::Error;

/// Errors of the rotation calibration: the solve could not run. Each names the item and
/// the reason.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum CalibrationError {
    /// Fewer postures than the backend needs.
    #[error("calibration: {got} postures given, the {backend} backend needs at least {needed}")]
    TooFewPostures {
        /// The backend.
        backend: &'static str,
        /// Needed.
        needed: usize,
        /// Given.
        got: usize,
    },
    /// The postures' tilts do not determine the rotation.
    #[error("calibration: {0}")]
    Degenerate(
        /// Why (with the measured spread and its threshold).
        DegeneracyReason,
    ),
    /// A posture's input is unusable.
    #[error("posture {}: {reason}", .posture + 1)]
    BadPosture {
        /// Index of the posture (0-based; messages count from 1).
        posture: usize,
        /// Why (typed: [`Invalid`] renders the sentence).
        reason: Invalid,
    },
    /// A posture's inclinometer reading is unusable.
    #[error("posture {}: {source}", .posture + 1)]
    Reading {
        /// Index of the posture (0-based; messages count from 1).
        posture: usize,
        /// The sensor's reason.
        source: SensorError,
    },
    /// The mechanical-adjustment reading is unusable.
    #[error("mechanical adjustment: {0}")]
    MechanicalReading(SensorError),
    /// Resection of a posture failed.
    #[error("posture {}: {source}", .posture + 1)]
    Resection {
        /// Index of the posture (0-based; messages count from 1).
        posture: usize,
        /// Why.
        source: ResectionError,
    },
    /// A setting is out of its domain.
    #[error("calibration setting {item}: {reason}")]
    BadSetting {
        /// The setting.
        item: &'static str,
        /// Why (typed: [`Invalid`] renders the sentence).
        reason: Invalid,
    },
    /// A linear-algebra step failed (singular system).
    #[error("calibration: {0}")]
    Frame(#[from] FrameError),
    /// An iterative backend stopped before converging: its last iterate is not a
    /// solution, so no estimate is given.
    #[error("calibration ({backend}): did not converge: {termination}")]
    NotConverged {
        /// The backend.
        backend: &'static str,
        /// How it ended.
        termination: crate::termination::Termination,
    },
    /// The external conic solver failed to produce a solution.
    #[error("calibration ({backend}): conic solver ended with status {status}")]
    Solver {
        /// The backend.
        backend: &'static str,
        /// The solver's status.
        status: ConicStatus,
    },
}
