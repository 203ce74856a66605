//! The network state and the epoch stream of `wmps track`
//! ([`doc::formats`](crate::doc::formats), "Tracking"): a reader of the state to a
//! [`TrackingState`], and [`track_stream`], which reads the epochs CSV row by row and
//! writes one pose row per epoch.
//!
//! The formats, with an example, are described in the [module docs](super#tracking).

// `!(x >= 0.0)` rejects NaN as well as negative values: on purpose.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::dataset::{self, TiltSensorFile, TransmitterFile};
use super::readings::{line_unreadable, read_csv_header, read_line, shown, write_csv_field};
use super::{network, parse_value, read_text, rotation_from_rows, IoError};
use super::{StreamError, StreamSummary, MAX_LINE_BYTES};
use crate::frames::{Pose, H, T};
use crate::sensors::{
    AccelerometerReading, SweepModel, TiltReading, TiltSensorKind, TiltSensorReading,
    TransmitterModel,
};
use crate::tracking::{
    Epoch, InitialPose, ReferenceReceiver, StandMotion, Sweep, TiltCalibration, Tracker,
    TrackerError, TrackerOptions,
};
use nalgebra::{Matrix3, Matrix6, Vector3};
use serde::Deserialize;
use serde_json::Value;
use std::io::{BufRead, Write};
use std::path::Path;

/// The header of the epochs CSV of `wmps track`.
pub const EPOCHS_HEADER: &str = "time,transmitter,kind,id,v1,v2,v3";

/// The header of the output of `wmps track`: the time and transmitter as read, the
/// status, `R_HT` row by row, `t_HT`, the 1σ in the stand's terms
/// ([`TrackedPose::sigma`](crate::tracking::TrackedPose::sigma)) and the reference
/// receivers left out.
pub const TRACKED_HEADER: &str = "time,transmitter,status,r11,r12,r13,r21,r22,r23,r31,r32,r33,t1,t2,t3,sigma_roll,sigma_pitch,sigma_heading,sigma_x,sigma_y,sigma_z,excluded";

/// Scan angles a row of the epochs CSV carries (`v1`, `v2`, `v3`): a transmitter with
/// more fans cannot be tracked from it.
pub const MAX_STREAM_FANS: usize = 3;

/// A covariance of the state that is positive semidefinite but singular (the datum
/// transmitter of `wmps orient`, held exact) gets this variance added on its diagonal
/// (rad², m²: 1 nrad, 1 nm), so that the tracker's prior is positive definite; the
/// stand's random walk dominates it after the first second.
pub const COVARIANCE_FLOOR: f64 = 1e-18;

/// One transmitter of a tracking state.
#[derive(Debug, Clone)]
#[non_exhaustive]
pub struct TransmitterState {
    /// Its id, as the epochs name it.
    pub id: String,
    /// Its sweep model.
    pub model: TransmitterModel,
    /// Its tilt sensor.
    pub sensor: TiltSensorKind,
    /// `R_TS` with its covariance (zero when `"R_TS_sigma"` is not given).
    pub calibration: TiltCalibration,
    /// `(R_HT, t_HT)` of the state.
    pub pose: Pose<H, T>,
    /// Its 6×6 covariance of `(δ, ε)` (the crate's left perturbation, as `wmps orient`
    /// writes it; [`COVARIANCE_FLOOR`] added when singular).
    pub covariance: Matrix6<f64>,
    /// The time the pose holds at, s (`"time"`; `None`: the transmitter's first epoch).
    pub time: Option<f64>,
}

impl TransmitterState {
    /// The tracker of this transmitter starting at `time` from the state's pose.
    ///
    /// # Errors
    /// [`Tracker::new`]'s.
    pub fn tracker(
        &self,
        references: &[ReferenceReceiver],
        motion: StandMotion,
        time: f64,
    ) -> Result<Tracker<TransmitterModel, TiltSensorKind>, TrackerError> {
        Tracker::new(
            self.model.clone(),
            self.sensor,
            self.calibration,
            InitialPose::new(self.pose, self.covariance, time),
            references.to_vec(),
            motion,
            TrackerOptions::default(),
        )
    }
}

/// The network state `wmps track` starts from ([`read_tracking_state`]).
#[derive(Debug, Clone)]
#[non_exhaustive]
pub struct TrackingState {
    /// The transmitters, in the file's order.
    pub transmitters: Vec<TransmitterState>,
    /// The reference receivers (shared by every transmitter).
    pub references: Vec<ReferenceReceiver>,
    /// The stands' motion model.
    pub motion: StandMotion,
}

#[derive(Debug, Deserialize)]
struct PoseFile {
    rotation: [[f64; 3]; 3],
    translation: [f64; 3],
    covariance: Vec<[f64; 6]>,
    #[serde(default)]
    time: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ReferenceFile {
    id: String,
    position: [f64; 3],
    sigma: [f64; 3],
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct MotionFile {
    tilt: f64,
    heading: f64,
    position: f64,
}

/// Deserialises one element, the error naming it.
fn element<'de, X: Deserialize<'de>>(v: &'de Value, item: &str) -> Result<X, IoError> {
    X::deserialize(v).map_err(|e| {
        if e.to_string().contains("invalid type: null, expected f64") {
            IoError::invalid(item, "a number is not finite (null)")
        } else {
            IoError::serde(item, &e)
        }
    })
}

fn key<'a>(
    obj: &'a serde_json::Map<String, Value>,
    item: &str,
    key: &str,
) -> Result<&'a Value, IoError> {
    obj.get(key)
        .ok_or_else(|| IoError::invalid(item, format!("missing key \"{key}\"")))
}

fn finite(item: &str, v: &[f64]) -> Result<(), IoError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(IoError::invalid(item, "a number is not finite"))
    }
}

/// Reads the state of `wmps track` ([`doc::formats`](crate::doc::formats), "Tracking";
/// the format in the [module docs](super#tracking)) into a [`TrackingState`]: every
/// transmitter's tracker is built once here, so every refusal of the state comes from
/// here, in one line naming the item.
///
/// # Errors
/// [`IoError::Syntax`] for text that is not JSON (a `NaN` is not JSON);
/// [`IoError::Invalid`] naming the item for the rest: a missing key, a transmitter,
/// tilt sensor, reading or `R_TS` refused as `wmps orient` refuses them (an `R_TS`
/// that is not a rotation…), a transmitter without `"tilt"` and `"R_TS"`, one with more
/// than [`MAX_STREAM_FANS`] fans, two transmitters or references with one id, a
/// covariance that is not 6×6, finite, symmetric and positive semidefinite, a
/// reference σ negative or not finite, a motion density negative or not finite.
pub fn read_tracking_state(text: &str) -> Result<TrackingState, IoError> {
    let v = parse_value("state", text)?;
    let Some(obj) = v.as_object() else {
        return Err(IoError::invalid("state", "expected a JSON object"));
    };
    let m: MotionFile = element(key(obj, "state", "motion")?, "motion")?;
    let motion = StandMotion::new(m.tilt, m.heading, m.position);
    motion
        .validate()
        .map_err(|e| IoError::invalid("motion", e.to_string()))?;

    let Value::Array(refs) = key(obj, "state", "references")? else {
        return Err(IoError::invalid("references", "expected an array"));
    };
    let mut references = Vec::with_capacity(refs.len());
    for (k, r) in refs.iter().enumerate() {
        let item = match r.get("id").and_then(Value::as_str) {
            Some(id) => format!("reference \"{id}\""),
            None => format!("reference {}", k + 1),
        };
        let f: ReferenceFile = element(r, &item)?;
        finite(&format!("{item}, position"), &f.position)?;
        if let Some(s) = f.sigma.iter().find(|s| !(**s >= 0.0) || !s.is_finite()) {
            return Err(IoError::invalid(
                format!("{item}, sigma"),
                format!("{s} is not a finite σ ≥ 0"),
            ));
        }
        let s = Vector3::from(f.sigma);
        let rr = ReferenceReceiver::new(
            f.id.as_str(),
            crate::frames::Point::new(f.position[0], f.position[1], f.position[2]),
            Matrix3::from_diagonal(&s.component_mul(&s)),
        );
        rr.validate()
            .map_err(|e| IoError::invalid(&item, e.to_string()))?;
        if references.iter().any(|o: &ReferenceReceiver| o.id == rr.id) {
            return Err(IoError::invalid(item, "given twice"));
        }
        references.push(rr);
    }

    let Value::Array(txs) = key(obj, "state", "transmitters")? else {
        return Err(IoError::invalid("transmitters", "expected an array"));
    };
    let mut transmitters: Vec<TransmitterState> = Vec::with_capacity(txs.len());
    for (j, t) in txs.iter().enumerate() {
        let item = match t.get("id").and_then(Value::as_str) {
            Some(id) => format!("transmitter \"{id}\""),
            None => format!("transmitter {}", j + 1),
        };
        let s = transmitter(&item, t, &references, motion)?;
        if transmitters.iter().any(|o| o.id == s.id) {
            return Err(IoError::invalid(item, "given twice"));
        }
        transmitters.push(s);
    }
    if transmitters.is_empty() {
        return Err(IoError::invalid("transmitters", "none given"));
    }
    Ok(TrackingState {
        transmitters,
        references,
        motion,
    })
}

/// One transmitter of the state: its model, tilt sensor and `R_TS` by the network
/// reader's code, its pose and covariance as `wmps orient` writes them.
fn transmitter(
    item: &str,
    t: &Value,
    references: &[ReferenceReceiver],
    motion: StandMotion,
) -> Result<TransmitterState, IoError> {
    let Some(obj) = t.as_object() else {
        return Err(IoError::invalid(item, "expected an object"));
    };
    for k in ["id", "transmitter", "rotation", "translation", "covariance"] {
        key(obj, item, k)?;
    }
    if !obj.contains_key("tilt") || !obj.contains_key("R_TS") {
        return Err(IoError::invalid(
            item,
            "missing key \"tilt\" or \"R_TS\" (the tracker needs the tilt sensor's calibration)",
        ));
    }
    let checked = network::transmitter_entry(item, t)?;
    let Some(obs) = checked.tilt else {
        return Err(IoError::invalid(item, "no tilt sensor"));
    };
    let within = |e: IoError| match e {
        IoError::Invalid { item: i, reason } => IoError::invalid(format!("{item}, {i}"), reason),
        other => IoError::invalid(item, other.to_string()),
    };
    let tf: TransmitterFile = element(&obj["transmitter"], &format!("{item}, transmitter"))?;
    let model = dataset::transmitter(&tf).map_err(within)?;
    let sf: Option<TiltSensorFile> = match obj.get("tilt_sensor") {
        None | Some(Value::Null) => None,
        Some(s) => Some(element(s, &format!("{item}, tilt_sensor"))?),
    };
    let sensor = dataset::tilt_sensor(sf.as_ref()).map_err(within)?;
    let fans = model.fan_count();
    if fans > MAX_STREAM_FANS {
        return Err(IoError::invalid(
            format!("{item}, transmitter"),
            format!("{fans} fans: the epochs carry at most {MAX_STREAM_FANS} scan angles a row"),
        ));
    }
    let p: PoseFile = element(t, item)?;
    if let Some(time) = p.time {
        finite(&format!("{item}, time"), &[time])?;
    }
    let rotation = rotation_from_rows::<H, T>(&format!("{item}, rotation"), &p.rotation)?;
    finite(&format!("{item}, translation"), &p.translation)?;
    if p.covariance.len() != 6 {
        return Err(IoError::invalid(
            format!("{item}, covariance"),
            format!("{} rows, expected 6", p.covariance.len()),
        ));
    }
    let mut c = Matrix6::from_fn(|i, k| p.covariance[i][k]);
    let citem = format!("{item}, covariance");
    if c.iter().any(|x| !x.is_finite()) {
        return Err(IoError::invalid(citem, "a number is not finite"));
    }
    let scale = c.abs().max().max(f64::MIN_POSITIVE);
    if (c - c.transpose()).abs().max() > 1e-9 * scale {
        return Err(IoError::invalid(citem, "not symmetric"));
    }
    let min = c.symmetric_eigenvalues().min();
    if min < -1e-9 * scale {
        return Err(IoError::invalid(
            citem,
            format!("not positive semidefinite (eigenvalue {min:e})"),
        ));
    }
    if c.cholesky().is_none() {
        c += Matrix6::identity() * COVARIANCE_FLOOR;
    }
    let state = TransmitterState {
        id: checked.id,
        model,
        sensor,
        calibration: TiltCalibration::new(
            obs.r_ts,
            obs.r_ts_covariance.unwrap_or_else(Matrix3::zeros),
        ),
        pose: Pose::new(rotation, Vector3::from(p.translation)),
        covariance: c,
        time: p.time,
    };
    // Built once here so that every refusal comes from the reader.
    state
        .tracker(references, motion, state.time.unwrap_or(0.0))
        .map_err(|e| IoError::invalid(item, e.to_string()))?;
    Ok(state)
}

/// Reads a tracking state; see [`read_tracking_state`].
///
/// # Errors
/// [`IoError::File`] when it cannot be read; as [`read_tracking_state`].
pub fn read_tracking_state_file(path: &Path) -> Result<TrackingState, IoError> {
    read_tracking_state(&read_text(path)?)
}

/// What one row of the epochs CSV holds.
enum RowData {
    Sweep(usize, [Option<f64>; MAX_STREAM_FANS]),
    Tilt(TiltSensorReading),
}

/// The epoch being gathered: the rows of one time and transmitter.
struct Pending {
    time: f64,
    time_text: String,
    tx: usize,
    line: u64,
    sweeps: Vec<Sweep>,
    tilt: Option<TiltSensorReading>,
}

fn number(name: &str, text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(x) if x.is_finite() => Ok(x),
        Ok(_) => Err(format!("{name} is not finite (\"{}\")", shown(text))),
        Err(_) => Err(format!("{name} is not a number (\"{}\")", shown(text))),
    }
}

/// The kind, id and values of a row whose transmitter is `tx`.
fn parse_rest(state: &TrackingState, tx: usize, f: &[&str; 7]) -> Result<RowData, String> {
    let t = &state.transmitters[tx];
    let names = ["v1", "v2", "v3"];
    match f[2] {
        "sweep" => {
            let Some(k) = state.references.iter().position(|r| &*r.id == f[3]) else {
                return Err(format!("unknown reference receiver \"{}\"", shown(f[3])));
            };
            let fans = t.model.fan_count();
            let mut angles = [None; MAX_STREAM_FANS];
            for (m, v) in f[4..].iter().enumerate() {
                if v.is_empty() {
                    continue;
                }
                if m >= fans {
                    return Err(format!(
                        "{} given, the transmitter has {fans} fans",
                        names[m]
                    ));
                }
                angles[m] = Some(number(names[m], v)?);
            }
            Ok(RowData::Sweep(k, angles))
        }
        "tilt" => {
            if !f[3].is_empty() {
                return Err(format!("id \"{}\" given in a tilt row", shown(f[3])));
            }
            let n = match t.sensor {
                TiltSensorKind::Accelerometer(_) => 3,
                _ => 2,
            };
            let mut v = [0.0; 3];
            for m in 0..3 {
                match (m < n, f[4 + m].is_empty()) {
                    (true, true) => return Err(format!("{} is empty", names[m])),
                    (true, false) => v[m] = number(names[m], f[4 + m])?,
                    (false, false) => {
                        return Err(format!(
                            "{} given, the tilt sensor reads {n} values",
                            names[m]
                        ))
                    }
                    (false, true) => {}
                }
            }
            Ok(RowData::Tilt(match t.sensor {
                TiltSensorKind::Accelerometer(_) => {
                    TiltSensorReading::Accelerometer(AccelerometerReading::from_g(v))
                }
                _ => TiltSensorReading::Inclinometer(TiltReading::new(v[0], v[1])),
            }))
        }
        other => Err(format!("kind \"{}\" is not sweep or tilt", shown(other))),
    }
}

/// Writes a `fault` row: the time and transmitter as read, nineteen empty fields.
fn fault_row<W: Write>(out: &mut W, time: &str, tx: &str) -> std::io::Result<()> {
    write_csv_field(out, time)?;
    out.write_all(b",")?;
    write_csv_field(out, tx)?;
    out.write_all(b",fault,,,,,,,,,,,,,,,,,,,\n")
}

/// The stream's state: the trackers (built at each transmitter's first epoch), the
/// epoch gathered, the summary.
struct Run<'a> {
    state: &'a TrackingState,
    trackers: Vec<Option<Tracker<TransmitterModel, TiltSensorKind>>>,
    summary: StreamSummary,
}

impl Run<'_> {
    fn fault(&mut self, line: u64, reason: impl FnOnce() -> String) {
        self.summary.readings += 1;
        self.summary.faults += 1;
        if self.summary.first_fault.is_none() {
            self.summary.first_fault = Some(format!("epochs line {line}: {}", reason()));
        }
    }

    /// Solves the gathered epoch and writes its row.
    fn flush<W: Write>(&mut self, p: Pending, out: &mut W) -> std::io::Result<()> {
        self.summary.readings += 1;
        let t = &self.state.transmitters[p.tx];
        let tracker = match &mut self.trackers[p.tx] {
            Some(tr) => Ok(tr),
            slot => t
                .tracker(
                    &self.state.references,
                    self.state.motion,
                    t.time.unwrap_or(p.time),
                )
                .map(|tr| slot.insert(tr)),
        };
        let result = tracker.and_then(|tr| tr.update(&Epoch::new(p.time, p.sweeps, p.tilt)));
        let pose = match result {
            Ok(pose) => pose,
            Err(e) => {
                self.summary.readings -= 1;
                self.fault(p.line, || format!("transmitter {}: {e}", t.id));
                return fault_row(out, &p.time_text, &t.id);
            }
        };
        write_csv_field(out, &p.time_text)?;
        out.write_all(b",")?;
        write_csv_field(out, &t.id)?;
        let m = pose.pose.rotation.matrix();
        let tr = &pose.pose.translation;
        let s = pose.sigma();
        write!(
            out,
            ",{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},",
            pose.status.as_str(),
            m[(0, 0)],
            m[(0, 1)],
            m[(0, 2)],
            m[(1, 0)],
            m[(1, 1)],
            m[(1, 2)],
            m[(2, 0)],
            m[(2, 1)],
            m[(2, 2)],
            tr[0],
            tr[1],
            tr[2],
            s.roll,
            s.pitch,
            s.heading,
            s.position[0],
            s.position[1],
            s.position[2]
        )?;
        let left_out = pose
            .excluded
            .iter()
            .chain(pose.rejected.iter().filter(|r| !pose.excluded.contains(r)));
        for (k, id) in left_out.enumerate() {
            if k > 0 {
                out.write_all(b";")?;
            }
            write_csv_field(out, id)?;
        }
        out.write_all(b"\n")
    }
}

/// Tracks a stream of epochs ([`doc::formats`](crate::doc::formats), "Tracking"; the
/// format in the [module docs](super#tracking)): reads the CSV [`EPOCHS_HEADER`] line
/// by line from `input`, gathers the rows of one time and transmitter into an epoch
/// (an epoch ends where the time or the transmitter changes), and writes to `output`
/// the header [`TRACKED_HEADER`] and one row per epoch as soon as it ends. Each
/// transmitter's tracker starts from the state's pose at its `"time"`, or, without
/// one, at the time of the transmitter's first epoch.
///
/// Memory is bounded: one line (at most [`MAX_LINE_BYTES`]) and one epoch (at most one
/// sweep per reference and one tilt reading) are held.
///
/// A row that cannot be used is a `fault` row — its time and transmitter as written
/// and nineteen empty fields — and the stream goes on (the epoch it belongs to goes on
/// without it): a row of other than 7 fields, a time empty, not a number or not finite,
/// an unknown transmitter or reference receiver, a kind other than `sweep` or `tilt`, a
/// value not a number or not finite, a value missing or one too many, a reference or
/// tilt reading given twice in one epoch, a line too long or not UTF-8 text. An epoch
/// the tracker refuses ([`Tracker::update`]'s errors: a time earlier than the last…)
/// is a `fault` row too, the tracker left as it was; an unusable tilt reading is the
/// tracker's `fault` status with the pose of the references. Blank lines are skipped.
///
/// The summary counts the output rows (`readings`: epochs and `fault` rows of bad
/// rows) and the `fault` rows of bad rows and refused epochs (`faults`), with the
/// first one's reason (`epochs line N: …`).
///
/// # Errors
/// [`StreamError::Input`] when the input cannot be read, is empty or its header is not
/// [`EPOCHS_HEADER`] (nothing is written then); [`StreamError::Output`] when `output`
/// fails.
pub fn track_stream<R: BufRead, W: Write>(
    state: &TrackingState,
    mut input: R,
    mut output: W,
) -> Result<StreamSummary, StreamError> {
    let read_err = |n: u64, e: std::io::Error| line_unreadable("epochs", n, e);
    let mut buf = Vec::with_capacity(256);
    let mut n = read_csv_header(
        &mut input,
        &mut buf,
        "epochs",
        EPOCHS_HEADER,
        EPOCHS_HEADER.split(','),
    )?;
    writeln!(output, "{TRACKED_HEADER}").map_err(StreamError::Output)?;
    let mut run = Run {
        state,
        trackers: vec![None; state.transmitters.len()],
        summary: StreamSummary::default(),
    };
    let mut pending: Option<Pending> = None;
    loop {
        n += 1;
        let Some(fits) = read_line(&mut input, &mut buf).map_err(|e| read_err(n, e))? else {
            break;
        };
        let line = if fits {
            std::str::from_utf8(&buf).map_err(|_| "not UTF-8 text".to_string())
        } else {
            Err(format!("line longer than {MAX_LINE_BYTES} bytes"))
        };
        let line = match line {
            Ok(l) if l.trim().is_empty() => continue,
            Ok(l) => l.trim(),
            Err(reason) => {
                run.fault(n, || reason);
                fault_row(&mut output, "", "").map_err(StreamError::Output)?;
                continue;
            }
        };
        let mut f = [""; 7];
        let mut got = 0;
        for (k, field) in line.split(',').map(str::trim).enumerate() {
            if k < 7 {
                f[k] = field;
            }
            got += 1;
        }
        let head = if got != 7 {
            Err(format!("{got} fields, expected 7 ({EPOCHS_HEADER})"))
        } else if f[0].is_empty() {
            Err("time is empty".into())
        } else {
            number("time", f[0]).and_then(|time| {
                match state.transmitters.iter().position(|t| t.id == f[1]) {
                    Some(tx) => Ok((time, tx)),
                    None => Err(format!("unknown transmitter \"{}\"", shown(f[1]))),
                }
            })
        };
        if let Ok((time, tx)) = head {
            // A new time or transmitter ends the epoch gathered.
            if let Some(p) = pending.take_if(|p| p.time != time || p.tx != tx) {
                run.flush(p, &mut output).map_err(StreamError::Output)?;
            }
        }
        let row = head.and_then(|(time, tx)| {
            let data = parse_rest(state, tx, &f)?;
            let p = pending.get_or_insert_with(|| Pending {
                time,
                time_text: f[0].to_string(),
                tx,
                line: n,
                sweeps: Vec::with_capacity(state.references.len()),
                tilt: None,
            });
            match data {
                RowData::Sweep(k, angles) => {
                    let id = &state.references[k].id;
                    if p.sweeps.iter().any(|s| &s.id == id) {
                        return Err(format!("reference receiver {id} given twice in the epoch"));
                    }
                    let fans = state.transmitters[tx].model.fan_count();
                    p.sweeps
                        .push(Sweep::new(id.clone(), angles[..fans].to_vec()));
                }
                RowData::Tilt(r) => {
                    if p.tilt.is_some() {
                        return Err("tilt reading given twice in the epoch".into());
                    }
                    p.tilt = Some(r);
                }
            }
            Ok(())
        });
        if let Err(reason) = row {
            run.fault(n, || reason);
            fault_row(&mut output, f[0], f[1]).map_err(StreamError::Output)?;
        }
    }
    if let Some(p) = pending.take() {
        run.flush(p, &mut output).map_err(StreamError::Output)?;
    }
    output.flush().map_err(StreamError::Output)?;
    Ok(run.summary)
}
