//! The file formats of INTERFACE.md: the calibration dataset, the simulation truth, the
//! output of `wmps calibrate`, the reference state and the readings stream of
//! `wmps compensate` — and the writing of files (completely or not at all).
//!
//! Each format has serde types of its own, private to this module (or plain output
//! structs), converted at the boundary to and from the core types
//! ([`CalibrationDataset`](crate::calibration::CalibrationDataset),
//! [`Rotation`](crate::frames::Rotation), [`Pose`](crate::frames::Pose),
//! [`ReferenceState`](crate::compensation::ReferenceState)), so a change of format
//! never reaches the mathematics.
//!
//! # Errors
//! Every malformed input is refused with one [`IoError`] whose message names the item
//! and the reason, e.g. `posture 3, observation 2: unknown target "P11"` or
//! `transmitter plane 2: normal has length 1.100000000000, not 1 within 1e-9`. Indices
//! in messages are **1-based**: posture 1 is the first posture in the file. JSON syntax
//! errors carry the line and column.
//!
//! A key that appears twice in one object is refused, naming the object and the key
//! (`transmitter, plane 2: key "offset" appears twice (line 24, column 13)`): serde_json
//! alone keeps the last value without a word, and a merge or an edit gone wrong would
//! then read as a plausible file with a wrong number in it. This holds for every reader
//! here and for the persistence files of [`compensation`](crate::compensation).
//!
//! # Files written completely or not at all
//! Every file the crate writes ([`write_dataset_file`], [`write_truth_file`], the plots
//! of [`sim::plot`](crate::sim::plot), and the `wmps` command's outputs) goes through
//! [`AtomicFile`]: a temporary file beside the target, flushed and synced, then renamed
//! over it; on an error the temporary file is removed and the target is untouched.
//! Files that belong together are written all or none ([`write_files_atomic`]), and
//! output paths that name the same file in another spelling are refused
//! ([`check_distinct`]).
//!
//! # Streams
//! The readings of `wmps compensate` are read as a stream ([`compensate_stream`]): one
//! line at a time, each output row written as its reading is read, bounded memory; a
//! row that cannot be used is a `fault` row and the stream goes on.
//!
//! # Exactness
//! Numbers are written by serde_json in the shortest form that reads back to the same
//! `f64` and read with its correctly rounded parser (`float_roundtrip`), so write → read
//! is bit-exact.

mod atomic;
mod calibration;
mod dataset;
mod error;
pub(crate) mod json;
mod readings;
mod truth;

pub use atomic::{
    check_distinct, same_file, write_file_atomic, write_files_atomic, AtomicFile, StagedFile,
};

pub use calibration::{
    add_resection_tests, calibration_output, read_calibration, read_calibration_file,
    read_reference, read_reference_file, read_reference_for, read_sensor_reference,
    read_sensor_reference_file, write_calibration_output, write_reference, write_reference_file,
    CalibrationFile, CalibrationOutput, PostureOutput, RejectionOutput, ReliabilityOutput,
    ResectionRejectionOutput, SensorReference, SigmaOutput, StoredCalibration, TiltSensorOutput,
    PERSIST_VERSION,
};
pub use dataset::{
    read_any_dataset, read_any_dataset_file, read_dataset, read_dataset_file, write_any_dataset,
    write_any_dataset_file, write_dataset, write_dataset_file, DatasetTiltSensor,
    DatasetTransmitter,
};
pub use error::IoError;
pub use readings::{
    compensate_stream, readings_header, StreamError, StreamSummary, COMPENSATED_HEADER,
    MAX_LINE_BYTES, READINGS_HEADER,
};
pub use truth::{read_truth, read_truth_file, write_truth, write_truth_file, Truth};

use std::path::Path;

/// Parses JSON text, turning a syntax error into [`IoError::Syntax`] and a key repeated
/// within an object into [`IoError::Invalid`] naming the object and the key.
fn parse_value(what: &'static str, text: &str) -> Result<serde_json::Value, IoError> {
    json::parse_checked(text).map_err(|e| match e {
        json::ParseError::Syntax(e) => IoError::syntax(what, &e),
        json::ParseError::Repeated(r) => {
            let item = match (r.path.is_empty(), what) {
                (true, _) => what.to_string(),
                (false, "dataset") => r.path,
                (false, _) => format!("{what} {}", r.path),
            };
            IoError::invalid(
                item,
                format!(
                    "key \"{}\" appears twice (line {}, column {})",
                    r.key, r.line, r.column
                ),
            )
        }
    })
}

fn read_text(path: &Path) -> Result<String, IoError> {
    std::fs::read_to_string(path).map_err(|e| IoError::file(path, &e))
}

fn write_text(path: &Path, text: &str) -> Result<(), IoError> {
    write_file_atomic(path, text.as_bytes())
}

/// A rotation from three rows, checked within 1e-9 by
/// [`Rotation::from_matrix`](crate::frames::Rotation::from_matrix), the error naming
/// `item`.
fn rotation_from_rows<A: crate::frames::Frame, B: crate::frames::Frame>(
    item: &str,
    rows: &[[f64; 3]; 3],
) -> Result<crate::frames::Rotation<A, B>, IoError> {
    let m = crate::frames::matrix_from_rows(rows);
    crate::frames::Rotation::from_matrix(&m).map_err(|e| match e {
        crate::frames::FrameError::NotARotation {
            error, tolerance, ..
        } => IoError::invalid(
            item,
            format!("not a rotation (orthonormality error {error:.3e} exceeds {tolerance:.1e})"),
        ),
        crate::frames::FrameError::NonFinite { .. } => {
            IoError::invalid(item, "not a finite number")
        }
        other => IoError::invalid(item, other.to_string()),
    })
}

/// A rotation as three rows.
fn rows<A: crate::frames::Frame, B: crate::frames::Frame>(
    r: &crate::frames::Rotation<A, B>,
) -> [[f64; 3]; 3] {
    matrix_rows(r.matrix())
}

use crate::frames::matrix_rows;
