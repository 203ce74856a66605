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
    /// A sensor model refused an input (e.g. a fan that cannot reach a target). The
    /// message numbers fans from 1.
    #[error("{item}: {}", sensor_message(.source))]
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
    /// Resection of a simulated posture failed. The message numbers fans from 1.
    #[error("{item}: {}", resection_message(.source))]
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

/// A sensor error's message with fans numbered from 1 (the sensor layer's fields are
/// 0-based indices).
pub(crate) fn sensor_message(e: &SensorError) -> String {
    match e {
        SensorError::InvalidPlane { fan, reason } => format!("fan plane {}: {reason}", fan + 1),
        SensorError::Unreachable {
            fan,
            x,
            y,
            z,
            reason,
        } => format!(
            "fan {}: never reaches point ({x:.4}, {y:.4}, {z:.4}) m in T ({reason})",
            fan + 1
        ),
        SensorError::NoSuchFan { fan, count } => {
            format!("fan {}: the transmitter has only {count} fans", fan + 1)
        }
        other => other.to_string(),
    }
}

/// A resection error's message with fans numbered from 1.
fn resection_message(e: &ResectionError) -> String {
    match e {
        ResectionError::AngleOutOfRange { id, fan, angle } => format!(
            "resection: target {id}, fan {}: scan angle {angle} rad is outside [0, 2π)",
            fan + 1
        ),
        ResectionError::Unreachable { id, source } => {
            format!("resection: target {id}: {}", sensor_message(source))
        }
        other => other.to_string(),
    }
}

impl SimError {
    pub(crate) fn config(item: impl Into<String>, reason: impl Into<String>) -> Self {
        SimError::BadConfig {
            item: item.into(),
            reason: reason.into(),
        }
    }
}
