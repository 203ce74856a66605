//! The errors of the simulation layer.

use crate::calibration::{CalibrationError, ResectionError};
use crate::compensation::CompensationError;
use crate::frames::FrameError;
use crate::sensors::SensorError;
use thiserror::Error;

/// Errors of [`crate::sim`]: each names the item and the reason. An `Err` means the
/// simulation (or plot) could not be produced; nothing in this module panics.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum SimError {
    /// A setting of the rig, the Monte Carlo or a plot is out of its domain.
    #[error("{item}: {reason}")]
    BadConfig {
        /// The setting (e.g. `"rig.tilt_range"`).
        item: String,
        /// Why it cannot be used.
        reason: String,
    },
    /// A frame construction failed (e.g. the levelled targets are collinear).
    #[error("{item}: {source}")]
    Frame {
        /// What was being built.
        item: String,
        /// The frames layer's reason.
        source: FrameError,
    },
    /// A sensor model refused an input (e.g. a fan that cannot reach a target).
    #[error("{item}: {source}")]
    Sensor {
        /// What was being simulated (e.g. `"posture 3, target P07"`).
        item: String,
        /// The sensor's reason.
        source: SensorError,
    },
    /// Resection or calibration of a simulated dataset failed.
    #[error("{item}: {source}")]
    Calibration {
        /// What was being computed (e.g. `"trial 12 (N = 6), optimal"`).
        item: String,
        /// The calibration's reason.
        source: CalibrationError,
    },
    /// Resection of a simulated posture failed.
    #[error("{item}: {source}")]
    Resection {
        /// The posture (e.g. `"verification posture 3"`, counted from 1).
        item: String,
        /// The resection's reason.
        source: ResectionError,
    },
    /// Compensation of a simulated reading failed.
    #[error("{item}: {source}")]
    Compensation {
        /// What was being compensated (e.g. `"verification posture 3"`).
        item: String,
        /// The compensation's reason.
        source: CompensationError,
    },
    /// A plot could not be drawn or written.
    #[error("plot {path}: {reason}")]
    Plot {
        /// The file.
        path: String,
        /// Why.
        reason: String,
    },
}

impl SimError {
    pub(crate) fn config(item: impl Into<String>, reason: impl Into<String>) -> Self {
        SimError::BadConfig {
            item: item.into(),
            reason: reason.into(),
        }
    }
}
