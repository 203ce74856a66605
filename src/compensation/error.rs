use super::FilterError;
use crate::sensors::SensorError;
use crate::Invalid;
use thiserror::Error;

/// Errors of the compensation layer: a compensator, monitor or network could not be
/// built or addressed. Each names the item and the reason. (A bad *live* reading is not
/// an error: the [`Monitor`](super::Monitor) reports it as
/// [`Status::Fault`](super::Status::Fault).)
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum CompensationError {
    /// A reading given to [`Compensator`](super::Compensator) (the reference reading or
    /// a reading to compensate) is unusable.
    #[error("{item}: {source}")]
    Reading {
        /// Which reading ("reference reading", "reading").
        item: &'static str,
        /// The sensor's reason.
        source: SensorError,
    },
    /// A setting or input value out of its domain.
    #[error("{item}: {reason}")]
    Setting {
        /// Which setting.
        item: &'static str,
        /// Why (boxed: the error stays small).
        reason: Box<Invalid>,
    },
    /// The monitor's filter is invalid.
    #[error("filter: {source}")]
    Filter {
        /// The filter's reason.
        source: FilterError,
    },
    /// No transmitter with this id in the [`Network`](super::Network).
    #[error("network: no transmitter \"{id}\"")]
    UnknownTransmitter {
        /// The id asked for.
        id: String,
    },
}

/// Errors of loading a persisted calibration or reference state
/// ([`StoredCalibration::from_json`](super::StoredCalibration::from_json),
/// [`ReferenceState::from_json`](super::ReferenceState::from_json)).
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[non_exhaustive]
pub enum PersistError {
    /// The text is not JSON (truncated or damaged file).
    #[error("{kind} file: damaged, JSON syntax error at line {line}, column {column}: {reason}")]
    Syntax {
        /// What was being loaded.
        kind: &'static str,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// serde_json's reason.
        reason: String,
    },
    /// The file has no `version` key or it is not a non-negative integer.
    #[error("{kind} file: {reason}")]
    NoVersion {
        /// What was being loaded.
        kind: &'static str,
        /// Why.
        reason: String,
    },
    /// A file of a version this build does not read.
    #[error(
        "{kind} file: version {found} is not supported (this build reads version {supported})"
    )]
    Version {
        /// What was being loaded.
        kind: &'static str,
        /// The version in the file.
        found: u64,
        /// The version this build reads.
        supported: u64,
    },
    /// A file of another kind (e.g. a reference state given as a calibration).
    #[error("{kind} file: this is a \"{found}\" file, not \"{expected}\"")]
    Kind {
        /// What was being loaded.
        kind: &'static str,
        /// The `kind` key found.
        found: String,
        /// The `kind` key expected.
        expected: &'static str,
    },
    /// A key missing, of the wrong type, or with an invalid value.
    #[error("{kind} file: {item}: {reason}")]
    Invalid {
        /// What was being loaded.
        kind: &'static str,
        /// The key.
        item: String,
        /// Why.
        reason: String,
    },
}
