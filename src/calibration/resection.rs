//! Space resection of a transmitter from known targets (paper section 3.3, ref. 11;
//! MODEL.md, "Space resection").
//!
//! CONTRACT (to be implemented): the signatures below are what the rest of the crate
//! calls.

use super::data::{Observation, Target};
use crate::frames::{Pose, H, T};
use crate::sensors::{RotaryLaserTransmitter, SensorError};
use crate::termination::Termination;
use nalgebra::{DMatrix, Matrix6};
use thiserror::Error;

/// Errors of resection.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum ResectionError {
    /// Fewer usable targets than needed.
    #[error("resection: {got} usable targets, at least {needed} needed")]
    TooFewTargets {
        /// Needed.
        needed: usize,
        /// Given (after removing misses and rejected gross errors).
        got: usize,
    },
    /// A sensor-model error (e.g. a fan that cannot reach a target).
    #[error("resection: {0}")]
    Sensor(#[from] SensorError),
}

/// Settings of [`resect`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResectionOptions {
    /// 1σ of a scan angle, radians.
    pub scan_angle_sigma: f64,
    /// 1σ of each target coordinate, metres.
    pub target_sigma: f64,
}

impl Default for ResectionOptions {
    fn default() -> Self {
        Self {
            scan_angle_sigma: 2.6 / 3.0 * crate::sensors::ARCSEC,
            target_sigma: 0.0,
        }
    }
}

/// The result of [`resect`].
#[derive(Debug, Clone, PartialEq)]
pub struct ResectionReport {
    /// `p_T = R_HT p_H + t_HT`.
    pub pose: Pose<H, T>,
    /// 6×6 covariance of `(δ, ε)`: `R ← exp([δ]×) R` (δ in T), `t ← t + ε`.
    pub covariance: Matrix6<f64>,
    /// Covariance from the scan-angle noise alone.
    pub covariance_scan: Matrix6<f64>,
    /// `∂(δ, ε) / ∂p_H`, 6 × 3K for the K targets given (zero columns for unused ones).
    pub target_sensitivity: DMatrix<f64>,
    /// Scan-angle rms residual, radians.
    pub rms_residual: f64,
    /// Iterations of the refinement.
    pub iterations: usize,
    /// How the refinement ended.
    pub termination: Termination,
}

/// Resection of one posture.
pub fn resect(
    _transmitter: &dyn RotaryLaserTransmitter,
    _targets: &[Target],
    _observations: &[Observation],
    _options: &ResectionOptions,
) -> Result<ResectionReport, ResectionError> {
    Err(ResectionError::TooFewTargets { needed: 6, got: 0 })
}
