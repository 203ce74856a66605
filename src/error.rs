//! One error type for downstream code: [`Error`] wraps the error of every layer.
//!
//! Each layer keeps its own error (typed, matched on by callers who care:
//! [`ResectionError::TooFewTargets`](crate::network::ResectionError), …); code that only
//! passes errors up converts any of them into [`Error`] with `?`. The message is the
//! layer's own one line, naming the item and the reason, unchanged.

use thiserror::Error as ThisError;

use crate::calibration::CalibrationError;
use crate::compensation::{CompensationError, PersistError};
use crate::frames::FrameError;
use crate::io::{IoError, StreamError};
use crate::lsq::LsqError;
use crate::network::{PositioningError, ResectionError};
use crate::orient::OrientError;
use crate::sensors::SensorError;
use crate::sim::SimError;
use crate::tracking::TrackerError;

/// Any error of this crate: the layer's error, unchanged (its message and
/// [`source`](std::error::Error::source) are the layer's).
///
/// Every layer's error converts into it (`From`), so one `?` serves a function that
/// reads a dataset, calibrates and compensates:
///
/// ```
/// use wmps::calibration::{calibrate, Backend, CalibrationProblem};
/// use wmps::io::{read_dataset, write_dataset};
/// use wmps::sim::{simulate_seeded, RigConfig};
///
/// // Reads a dataset (IoError), resects every posture (CalibrationError) and calibrates.
/// fn r_ti_yaw(json: &str) -> Result<f64, wmps::Error> {
///     let dataset = read_dataset(json)?;
///     let problem = CalibrationProblem::from_dataset(&dataset)?;
///     let report = calibrate(&problem, Backend::Optimal.instance().as_ref())?;
///     Ok(report.euler.yaw)
/// }
///
/// let sim = simulate_seeded(&RigConfig::default().with_postures(8), 7)?; // SimError
/// let json = write_dataset(&sim.dataset);
/// assert!(r_ti_yaw(&json)?.is_finite());
/// // A bad input is an error naming the item and the reason, on one line:
/// let e = r_ti_yaw("{\"targets\": []}").unwrap_err();
/// assert!(matches!(e, wmps::Error::Io(_)), "{e}");
/// assert!(!e.to_string().contains('\n'));
/// # Ok::<(), wmps::Error>(())
/// ```
#[derive(Debug, ThisError)]
#[non_exhaustive]
pub enum Error {
    /// Frames and rotations ([`crate::frames`]).
    #[error(transparent)]
    Frame(#[from] FrameError),
    /// Sensor models ([`crate::sensors`]).
    #[error(transparent)]
    Sensor(#[from] SensorError),
    /// Space resection ([`crate::network::resection`]).
    #[error(transparent)]
    Resection(#[from] ResectionError),
    /// Receiver positioning ([`crate::network::positioning`]).
    #[error(transparent)]
    Positioning(#[from] PositioningError),
    /// The least-squares engine ([`crate::lsq`]).
    #[error(transparent)]
    Lsq(#[from] LsqError),
    /// Calibration of `R_TI` ([`crate::calibration`]).
    #[error(transparent)]
    Calibration(#[from] CalibrationError),
    /// Online compensation ([`crate::compensation`]).
    #[error(transparent)]
    Compensation(#[from] CompensationError),
    /// A persisted calibration or reference state could not be loaded.
    #[error(transparent)]
    Persist(#[from] PersistError),
    /// A file could not be read, parsed or written ([`crate::io`]).
    #[error(transparent)]
    Io(#[from] IoError),
    /// The readings stream stopped ([`crate::io::compensate_stream`]).
    #[error(transparent)]
    Stream(#[from] StreamError),
    /// A simulation, Monte Carlo or plot could not be produced ([`crate::sim`]).
    #[error(transparent)]
    Sim(#[from] SimError),
    /// Network orientation, the bundle adjustment ([`crate::orient`]).
    #[error(transparent)]
    Orient(#[from] OrientError),
    /// Six-degree-of-freedom tracking of a transmitter's pose ([`crate::tracking`]).
    #[error(transparent)]
    Tracker(#[from] TrackerError),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn message_and_source_are_the_layers() {
        let inner = FrameError::NonFinite {
            item: "levelled point 3".into(),
        };
        let e: Error = inner.clone().into();
        assert_eq!(e.to_string(), inner.to_string());
        assert!(matches!(e, Error::Frame(ref f) if *f == inner));
    }
}
