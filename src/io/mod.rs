//! The file formats of [`doc::formats`](crate::doc::formats): the calibration dataset, the simulation truth, the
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
//! of `sim::plot` (feature `plot`), and the `wmps` command's outputs) goes through
//! [`AtomicFile`]: a temporary file beside the target, flushed and synced, then renamed
//! over it; on an error the temporary file is removed and the target is untouched.
//! Files that belong together are written all or none ([`write_files_atomic`]), and
//! output paths that name the same file in another spelling are refused
//! ([`check_distinct`]).
//!
//! # Streams
//! The readings of `wmps compensate` are read as a stream ([`compensate_stream`]): one
//! line at a time, each output row written as its reading is read, bounded memory; a
//! row that cannot be used is a `fault` row and the stream goes on. So are the epochs
//! of `wmps track` ([`track_stream`], [below](#tracking)).
//!
//! # Exactness
//! Numbers are written by serde_json in the shortest form that reads back to the same
//! `f64` and read with its correctly rounded parser (`float_roundtrip`), so write → read
//! is bit-exact.
//!
//! # Network files
//! The input of `wmps orient` ([`read_network`]; [`doc::formats`](crate::doc::formats), "wmps orient NETWORK"),
//! every value in SI units and radians:
//!
//! ```text
//! { "transmitters": [
//!     { "id": "T1",
//!       "transmitter": { "planes": [ … ] },        // as in a dataset (any model)
//!       "tilt_sensor": { "model": "inclinometer" },// optional, as in a dataset
//!       "tilt": [alpha, beta],                     // optional: the reading now
//!                                                  //   (3 values, g, for an accelerometer)
//!       "R_TS": [[…], […], […]],                   // required with "tilt": calibrated T → S
//!       "R_TS_sigma": { "roll": s, "pitch": s, "yaw": s } },  // optional, rad
//!     … ],
//!   "points": [ { "id": "K0001",
//!                 "observations": [ { "transmitter": "T1", "angles": [θ1, θ2] }, … ] }, … ],
//!   "scale_bars": [ { "ends": ["K0001", "K0002"], "length": L, "sigma": s }, … ],  // optional
//!   "probes": [ { "points": ["K0101", …], "offsets": [[x, y, z], …] }, … ],    // optional
//!   "control": [ { "point": "K0001", "position": [x, y, z],
//!                  "sigma": [sx, sy, sz] }, … ],   // optional; null leaves an axis free
//!   "datum": { "kind": "control" } | { "kind": "transmitter", "id": "T1" } | { "kind": "free" },
//!   "noise": { "scan_angle": s, "inclinometer": s, "accelerometer": s } }   // optional
//! ```
//!
//! `"transmitter"` and `"tilt_sensor"` are read by the dataset reader's code (so a
//! `"lighthouse-v2"` station with its `"sweeps"` is read too). A scan angle is in
//! `[0, 2π)`, `null` where that fan missed the point. `noise.scan_angle` replaces every
//! transmitter model's own σ; `noise.inclinometer` / `noise.accelerometer` set the
//! tilt sensors' σ (defaults: those of [`Inclinometer::default`](crate::sensors::Inclinometer)
//! and [`Accelerometer::default`](crate::sensors::Accelerometer)). `R_TS_sigma` gives the
//! covariance `diag(roll², pitch², yaw²)` of `R_TS` as a left perturbation in S. The
//! `"datum"` is required unless `--datum` replaces it. `"probes"` (optional: `[ {
//! "points": [ids…], "offsets": [[x, y, z], …] } ]`, one rigid pose per entry, its
//! receivers at the offsets, metres) are adjusted by their poses. A calibration
//! dataset given by mistake (`"postures"`, `"targets"`, no `"points"`) is refused by
//! name.
//!
//! The output ([`write_network_solution`]):
//!
//! ```text
//! { "datum": "transmitter T1: R_HT = I, t_HT = 0 held; …",   // how H was fixed
//!   "transmitters": [ { "id": "T1", "rotation": R_HT (rows), "translation": t_HT,
//!       "covariance": 6×6 (rows; (δ, ε): R ← exp([δ]×) R, δ in T, then t ← t + ε),
//!       "sigma": { "rotation": [σδx, σδy, σδz], "translation": [σεx, σεy, σεz],
//!                  "centre": [σx, σy, σz], "heading": σ } }, … ],   // rad, m
//!   "points": [ { "id": "K0001", "position": [x, y, z], "sigma": [sx, sy, sz] }, … ],
//!   "fit": { "weighted_sum": Ω, "redundancy": r, "variance_factor": Ω / r,
//!            "p_value": P(χ²_r ≥ Ω), "significance": α, "critical": χ²_{r,1−α},
//!            "passed": Ω ≤ critical },
//!   "probes": [ { "points": [ids…], "rotation": R_HP (rows), "translation": t_HP,
//!       "covariance": 6×6 ((δ, ε), δ in H), "sigma": { "rotation", "translation" } }, … ],
//!   "rejected": [ { "kind": "scan_angle", "point": "K0007", "transmitter": "T2", "fan": 1,
//!                   "w": standardised residual when removed,
//!                   "value": residual at the final solution (rad) }, … ],
//!                   // or "kind": "scale_bar" + "bar" (from 1), "control" + "point",
//!                   // "axis", "tilt" + "transmitter" (w = √T of its 2-dof test)
//!   "kept_suspects": [ { "kind", …, "w", "reason" } ],   // only when not empty
//!   "iterations": n, "termination": "…" }
//! ```
//!
//! `"fan"` in `"rejected"` is numbered **from 1** (the first entry of `"angles"` is fan
//! 1), as everywhere in the crate's files and messages. A number that is not finite
//! (a `critical` of ∞ when `r = 0`) is written `null`. Poses and σ with `"passed":
//! false` are not to be trusted.
//!
//! ```
//! let planes = r#"{ "planes": [
//!     { "normal": [0, -0.8660254037844387, -0.5], "offset": 0.003, "fan": [1, 0, 0] },
//!     { "normal": [0.8660254037844387, 0, 0.5], "offset": -0.002, "fan": [0, 1, 0] } ] }"#;
//! let text = format!(r#"{{ "transmitters": [ {{ "id": "T1", "transmitter": {planes} }},
//!                                          {{ "id": "T2", "transmitter": {planes} }} ],
//!   "points": [ {{ "id": "K1", "observations": [
//!       {{ "transmitter": "T1", "angles": [1.0, 2.0] }},
//!       {{ "transmitter": "T2", "angles": [3.0, null] }} ] }} ],
//!   "control": [ {{ "point": "K1", "position": [1, 2, 0], "sigma": [null, null, 1e-4] }} ],
//!   "datum": {{ "kind": "control" }} }}"#);
//! let p = wmps::io::read_network(&text, None)?;
//! assert_eq!(p.points[0].observations[1].angles, [Some(3.0), None]);
//! assert_eq!(p.control[0].sigma, [None, None, Some(1e-4)]);
//! let bad = text.replace("\"T2\", \"angles\"", "\"T3\", \"angles\"");
//! assert_eq!(
//!     wmps::io::read_network(&bad, None).unwrap_err().to_string(),
//!     "network: observation of point K1: there is no transmitter T3"
//! );
//! # Ok::<(), wmps::io::IoError>(())
//! ```
//!
//! # Tracking
//! The state of `wmps track` ([`read_tracking_state`]; [`doc::formats`](crate::doc::formats),
//! "Tracking") is `wmps orient`'s output with, per transmitter, what the tracker needs —
//! SI units and radians throughout:
//!
//! ```text
//! { "transmitters": [
//!     { "id": "T1",
//!       "rotation": R_HT (rows), "translation": t_HT,
//!       "covariance": 6×6 (rows; (δ, ε), as wmps orient writes it),
//!       "time": t,                                 // optional: when the pose holds (s);
//!                                                  //   absent: at T1's first epoch
//!       "transmitter": { "planes": [ … ] },        // as in a network file (any model)
//!       "tilt_sensor": { "model": "inclinometer" },// optional, as in a network file
//!       "tilt": [alpha, beta],                     // the reference reading (3 values, g,
//!                                                  //   for an accelerometer)
//!       "R_TS": [[…], […], […]],                   // calibrated T → S
//!       "R_TS_sigma": { "roll": s, "pitch": s, "yaw": s },  // optional, rad
//!       … },                                       // other keys of orient's output ignored
//!     … ],
//!   "references": [ { "id": "R1", "position": [x, y, z], "sigma": [sx, sy, sz] }, … ],
//!   "motion": { "tilt": q, "heading": q, "position": q } }   // rad²/s, rad²/s, m²/s
//! ```
//!
//! The transmitter, its tilt sensor, `"tilt"`, `"R_TS"` and `"R_TS_sigma"` are read and
//! checked by the network reader's own code ([`read_network`]); the reference reading
//! is checked but not used by the tracker (the stream carries the readings). The
//! reference receivers (fixed in H, σ ≥ 0 per axis, `diag(σ²)` their survey covariance)
//! are shared by every transmitter; `"motion"` is the stands' random walk
//! ([`StandMotion`](crate::tracking::StandMotion)). A covariance that is positive
//! semidefinite but singular (orient's datum transmitter, held exact) gets
//! [`COVARIANCE_FLOOR`] on its diagonal.
//!
//! The epochs ([`track_stream`]) are CSV with the header [`EPOCHS_HEADER`]
//! `time,transmitter,kind,id,v1,v2,v3`: a `sweep` row gives reference `id`'s scan
//! angles, one per fan (at most [`MAX_STREAM_FANS`]), empty where a fan missed it; a
//! `tilt` row (empty `id`) the tilt reading: `v1`, `v2` = α, β of an inclinometer,
//! `v1`, `v2`, `v3` an accelerometer's (g). Consecutive rows of one time and
//! transmitter form one epoch. The output has the header [`TRACKED_HEADER`], one row
//! per epoch: the time and transmitter as read, the status
//! ([`TrackingStatus::as_str`](crate::tracking::TrackingStatus::as_str)), `R_HT` row by
//! row, `t_HT`, the 1σ in the stand's terms (rad, m) and the reference receivers left
//! out (declared moved, or rejected in this epoch), separated by `;`. A row that cannot
//! be used is a `fault` row with nineteen empty fields, and the stream goes on.
//!
//! ```
//! use wmps::sensors::{FanTransmitter, SweepModel};
//! let tx = FanTransmitter::typical();
//! let planes: Vec<String> = tx.fan_planes().iter().map(|p| {
//!     let (n, f) = (p.normal(), p.fan());
//!     format!(r#"{{ "normal": [{}, {}, {}], "offset": {}, "fan": [{}, {}, {}] }}"#,
//!             n.x, n.y, n.z, p.offset(), f.x, f.y, f.z)
//! }).collect();
//! let refs = [("R1", [4.0, 0.5, 1.5]), ("R2", [-1.0, 5.0, 0.5]), ("R3", [-3.0, -4.0, 1.0])];
//! let state = format!(r#"{{
//!   "transmitters": [ {{ "id": "T1",
//!       "rotation": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "translation": [0, 0, 0],
//!       "covariance": [[1e-10, 0, 0, 0, 0, 0], [0, 1e-10, 0, 0, 0, 0], [0, 0, 1e-10, 0, 0, 0],
//!                      [0, 0, 0, 1e-10, 0, 0], [0, 0, 0, 0, 1e-10, 0], [0, 0, 0, 0, 0, 1e-10]],
//!       "transmitter": {{ "planes": [{}] }},
//!       "tilt": [0, 0], "R_TS": [[1, 0, 0], [0, 1, 0], [0, 0, 1]] }} ],
//!   "references": [ {} ],
//!   "motion": {{ "tilt": 2.35e-11, "heading": 2.35e-11, "position": 1.1e-11 }} }}"#,
//!   planes.join(", "),
//!   refs.iter().map(|(id, p)| format!(
//!       r#"{{ "id": "{id}", "position": [{}, {}, {}], "sigma": [0, 0, 0] }}"#, p[0], p[1], p[2]))
//!       .collect::<Vec<_>>().join(", "));
//! let state = wmps::io::read_tracking_state(&state)?;
//! // One epoch at t = 1 s of the transmitter at rest: the three references and the tilt.
//! let mut epochs = String::from("time,transmitter,kind,id,v1,v2,v3\n");
//! for (id, p) in refs {
//!     let p = wmps::nalgebra::Vector3::from(p);
//!     let (a, b) = (tx.scan_angle(0, &p)?, tx.scan_angle(1, &p)?);
//!     epochs += &format!("1,T1,sweep,{id},{a},{b},\n");
//! }
//! epochs += "1,T1,tilt,,0,0,\n2,T1,sweep,R1,abc,0.1,\n";   // and a bad row
//! let mut out = Vec::new();
//! let summary = wmps::io::track_stream(&state, epochs.as_bytes(), &mut out)?;
//! let text = String::from_utf8(out)?;
//! let lines: Vec<&str> = text.lines().collect();
//! assert_eq!(lines[0], wmps::io::TRACKED_HEADER);
//! assert!(lines[1].starts_with("1,T1,tracking,"));
//! assert_eq!(lines[2], "2,T1,fault,,,,,,,,,,,,,,,,,,,");
//! assert_eq!(summary.first_fault.as_deref(),
//!            Some("epochs line 6: v1 is not a number (\"abc\")"));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod atomic;
mod calibration;
mod dataset;
mod error;
pub(crate) mod json;
mod network;
mod network_write;
mod readings;
mod tracking;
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
pub use network::{
    parse_datum, read_network, read_network_file, write_network_solution,
    write_network_solution_file,
};
pub use network_write::{
    write_network, write_network_file, write_network_truth, write_network_with, NetworkFileExtras,
    ProbeEntry,
};
pub use readings::{
    compensate_stream, readings_header, StreamError, StreamSummary, COMPENSATED_HEADER,
    MAX_LINE_BYTES, READINGS_HEADER,
};
pub use tracking::{
    read_tracking_state, read_tracking_state_file, track_stream, TrackingState, TransmitterState,
    COVARIANCE_FLOOR, EPOCHS_HEADER, MAX_STREAM_FANS, TRACKED_HEADER,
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
