//! The readings CSV of `wmps compensate` and its output ([`doc::formats`](crate::doc::formats#readings-stream)), as a stream.

use super::IoError;
use crate::compensation::{Fault, Monitor, Status};
use crate::sensors::{SensorReading, TiltSensorModel, MAX_READING_AXES};
use std::fmt;
use std::io::{BufRead, Write};
use thiserror::Error;

/// The header of the readings CSV: time (s) and the inclinometer's α, β (rad).
/// Another sensor's: [`readings_header`] (`time,ax,ay,az` for the accelerometer, g).
pub const READINGS_HEADER: &str = "time,alpha,beta";

/// The header of the readings CSV for readings `R`: `time` and the reading's
/// components ([`SensorReading::AXES`]): `time,alpha,beta`, `time,ax,ay,az`.
pub fn readings_header<R: SensorReading>() -> String {
    let mut h = String::from("time");
    for a in R::AXES {
        h.push(',');
        h.push_str(a);
    }
    h
}

/// The header of the output: the time as read, the [`Status`] name and the nine
/// entries of `R_HT` row by row (empty for a fault).
pub const COMPENSATED_HEADER: &str = "time,status,r11,r12,r13,r21,r22,r23,r31,r32,r33";

/// The longest line read (bytes, end of line included): a longer one is a `fault` row
/// (and is skipped without being held in memory). A row of three full-precision
/// numbers takes about 70.
pub const MAX_LINE_BYTES: usize = 4096;

/// What a stream held.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
#[non_exhaustive]
pub struct StreamSummary {
    /// Readings (rows after the header, blank lines not counted), each one output row.
    pub readings: u64,
    /// Of which `fault` rows.
    pub faults: u64,
    /// The first fault: `readings line N: reason`.
    pub first_fault: Option<String>,
}

/// Why [`compensate_stream`] stopped.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum StreamError {
    /// The input could not be read or has a wrong header (one line naming the line).
    #[error("{0}")]
    Input(IoError),
    /// The output could not be written (e.g. a closed pipe:
    /// [`std::io::ErrorKind::BrokenPipe`]).
    #[error("output: {0}")]
    Output(std::io::Error),
}

/// One line, at most [`MAX_LINE_BYTES`] held: `None` at the end of the input,
/// `Some(false)` when the line did not fit (its bytes are skipped up to the end of the
/// line, `buf` left empty).
pub(super) fn read_line<R: BufRead>(r: &mut R, buf: &mut Vec<u8>) -> std::io::Result<Option<bool>> {
    buf.clear();
    let mut fits = true;
    let mut any = false;
    loop {
        let available = match r.fill_buf() {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e),
        };
        if available.is_empty() {
            return Ok(any.then_some(fits));
        }
        any = true;
        let (used, done) = match available.iter().position(|&b| b == b'\n') {
            Some(i) => (i + 1, true),
            None => (available.len(), false),
        };
        if fits {
            if buf.len() + used > MAX_LINE_BYTES {
                fits = false;
                buf.clear();
            } else {
                buf.extend_from_slice(&available[..used]);
            }
        }
        r.consume(used);
        if done {
            return Ok(Some(fits));
        }
    }
}

/// The error of a stream's line `n` that cannot be read (`"STREAM line N: cannot be read: …"`).
pub(super) fn line_unreadable(stream: &str, n: u64, e: std::io::Error) -> StreamError {
    StreamError::Input(IoError::invalid(
        format!("{stream} line {n}"),
        format!("cannot be read: {e}"),
    ))
}

/// Reads a CSV stream's header — its first line that is not blank, a UTF-8 byte-order
/// mark allowed — and checks that its fields (trimmed) are `fields`; `expected` is the
/// header as the messages show it. Returns the number of the header's line (the
/// stream's lines are counted from 1, for the messages of the rows that follow).
///
/// # Errors
/// [`StreamError::Input`], naming `stream` (and the line), when the input cannot be
/// read, is empty, its header is longer than [`MAX_LINE_BYTES`] or is not `fields`.
pub(super) fn read_csv_header<'a, R: BufRead>(
    input: &mut R,
    buf: &mut Vec<u8>,
    stream: &str,
    expected: &str,
    fields: impl Iterator<Item = &'a str> + Clone,
) -> Result<u64, StreamError> {
    let mut n: u64 = 0;
    loop {
        n += 1;
        match read_line(input, buf).map_err(|e| line_unreadable(stream, n, e))? {
            None => {
                return Err(StreamError::Input(IoError::invalid(
                    stream,
                    format!("empty file, expected the header \"{expected}\""),
                )))
            }
            Some(false) => {
                return Err(StreamError::Input(IoError::invalid(
                    format!("{stream} line {n}"),
                    format!("header longer than {MAX_LINE_BYTES} bytes, expected \"{expected}\""),
                )))
            }
            Some(true) => {}
        }
        let text = String::from_utf8_lossy(buf);
        let head = text.trim_start_matches('\u{feff}').trim();
        if head.is_empty() {
            continue;
        }
        if !head.split(',').map(str::trim).eq(fields.clone()) {
            return Err(StreamError::Input(IoError::invalid(
                format!("{stream} line {n}"),
                format!("header is \"{}\", expected \"{expected}\"", shown(head)),
            )));
        }
        return Ok(n);
    }
}

/// A field for a message: at most 40 characters, control characters shown as `?`.
pub(super) fn shown(text: &str) -> String {
    let mut s: String = text
        .chars()
        .take(40)
        .map(|c| if c.is_control() { '?' } else { c })
        .collect();
    if text.chars().count() > 40 {
        s.push('…');
    }
    s
}

/// Writes a field echoed into the output CSV, quoted when it holds a quote, a comma
/// or an end of line.
pub(super) fn write_csv_field<W: Write>(out: &mut W, text: &str) -> std::io::Result<()> {
    if text.contains(['"', ',', '\n', '\r']) {
        out.write_all(b"\"")?;
        for (k, part) in text.split('"').enumerate() {
            if k > 0 {
                out.write_all(b"\"\"")?;
            }
            out.write_all(part.as_bytes())?;
        }
        out.write_all(b"\"")
    } else {
        out.write_all(text.as_bytes())
    }
}

/// Why a row is a fault, as borrowed data: formatted only for the first fault, so a
/// stream of faults allocates nothing per row.
#[derive(Debug, Clone, Copy)]
enum RowFault<'a, R> {
    /// Not the number of fields the header has.
    Fields { got: usize, expected: usize },
    /// A field is empty.
    Empty { name: &'a str },
    /// A field is not a number.
    NotNumber { name: &'a str, text: &'a str },
    /// A line too long.
    TooLong,
    /// Not UTF-8 text.
    NotText,
    /// The monitor's fault.
    Monitor(Option<Fault<R>>),
}

impl<R: SensorReading> fmt::Display for RowFault<'_, R> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RowFault::Fields { got, expected } => {
                write!(f, "{got} fields, expected {expected} (time")?;
                for a in R::AXES {
                    write!(f, ",{a}")?;
                }
                write!(f, ")")
            }
            RowFault::Empty { name } => write!(f, "{name} is empty"),
            RowFault::NotNumber { name, text } => {
                write!(f, "{name} is not a number (\"{}\")", shown(text))
            }
            RowFault::TooLong => write!(f, "line longer than {MAX_LINE_BYTES} bytes"),
            RowFault::NotText => write!(f, "not UTF-8 text"),
            RowFault::Monitor(Some(fault)) => write!(f, "{fault}"),
            RowFault::Monitor(None) => write!(f, "unusable reading"),
        }
    }
}

/// A parsed row, or the reason it is a fault. No allocation.
fn parse_row<R: SensorReading>(line: &str) -> Result<(f64, R), RowFault<'_, R>> {
    let expected = R::AXES.len() + 1;
    let mut v = [0.0; MAX_READING_AXES + 1];
    let mut got = 0;
    let mut first_bad: Option<RowFault<'_, R>> = None;
    for (k, field) in line.split(',').map(str::trim).enumerate() {
        got += 1;
        if k >= expected || first_bad.is_some() {
            continue;
        }
        let name = if k == 0 { "time" } else { R::AXES[k - 1] };
        if field.is_empty() {
            first_bad = Some(RowFault::Empty { name });
        } else {
            match field.parse::<f64>() {
                Ok(x) => v[k] = x,
                Err(_) => first_bad = Some(RowFault::NotNumber { name, text: field }),
            }
        }
    }
    if got != expected {
        return Err(RowFault::Fields { got, expected });
    }
    if let Some(e) = first_bad {
        return Err(e);
    }
    let reading = R::from_components(R::SENSOR, &v[1..expected])
        .map_err(|_| RowFault::Fields { got, expected })?;
    Ok((v[0], reading))
}

/// Compensates a stream of readings ([`doc::formats`, `wmps compensate`](crate::doc::formats#readings-stream)): reads the CSV
/// `time,alpha,beta` (for the monitor's sensor: [`readings_header`], e.g.
/// `time,ax,ay,az` for the accelerometer) line by line from `input`, and writes to `output` the header
/// [`COMPENSATED_HEADER`] and then, for each reading as soon as it is read, one row:
/// the time as written, the [`Status`] of [`Monitor::update`] and `R_HT`.
///
/// Memory is bounded: one line (at most [`MAX_LINE_BYTES`]) is held at a time and
/// nothing is kept of the rows already written (pass a buffered `output`; it is
/// flushed at the end). Nothing is allocated per row (the first fault's reason
/// excepted).
///
/// A row that cannot be used is a `fault` row — the time as written and nine empty
/// fields — and the stream goes on: a value missing, empty or not a number, a row of
/// other than the header's number of fields, a line longer than [`MAX_LINE_BYTES`] or not UTF-8 text,
/// and whatever the monitor calls a fault (a time or reading NaN or infinite, a reading
/// the sensor refuses — outside the inclinometer's range, an accelerometer's shock,
/// free fall or saturation —, a time not after the last accepted one — see
/// [`Monitor`] for the resynchronisation after a time glitch). A fault leaves the
/// monitor's state as it was. Blank lines are skipped; a byte-order mark before the
/// header is ignored.
///
/// ```
/// # use wmps::compensation::*;
/// # use wmps::frames::{Rotation, H, T, I};
/// # use wmps::sensors::{Inclinometer, TiltSensorModel};
/// # let r_ti: Rotation<T, I> = Rotation::rx(0.001);
/// # let r_ht: Rotation<H, T> = Rotation::rz(0.3);
/// # let reading = Inclinometer::default().predict(&(r_ti * r_ht))?;
/// # let reference = ReferenceState { rotation: r_ht, reading, translation: None };
/// # let comp = Compensator::new(r_ti, None, reference, Default::default())?;
/// let mut monitor = Monitor::new(comp, MonitorSettings::default())?;
/// let input = format!("time,alpha,beta\n0,{},{}\n0.1,x,0\n", reading.alpha, reading.beta);
/// let mut out = Vec::new();
/// let s = wmps::io::compensate_stream(&mut monitor, input.as_bytes(), &mut out)?;
/// assert_eq!((s.readings, s.faults), (2, 1));
/// let text = String::from_utf8(out)?;
/// assert!(text.lines().nth(1).unwrap().starts_with("0,stable,"));
/// assert_eq!(text.lines().nth(2), Some("0.1,fault,,,,,,,,,"));
/// assert_eq!(s.first_fault.as_deref(), Some("readings line 3: alpha is not a number (\"x\")"));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
///
/// # Errors
/// [`StreamError::Input`] when the input cannot be read, is empty or its header is not
/// `time,alpha,beta` ([`readings_header`]; nothing is written then);
/// [`StreamError::Output`] when `output` fails.
pub fn compensate_stream<S: TiltSensorModel, R: BufRead, W: Write>(
    monitor: &mut Monitor<S>,
    mut input: R,
    mut output: W,
) -> Result<StreamSummary, StreamError> {
    let header = readings_header::<S::Reading>();
    let read_err = |n: u64, e: std::io::Error| line_unreadable("readings", n, e);
    let mut buf = Vec::with_capacity(256);
    let fields = std::iter::once("time").chain(S::Reading::AXES.iter().copied());
    let mut n = read_csv_header(&mut input, &mut buf, "readings", &header, fields)?;
    writeln!(output, "{COMPENSATED_HEADER}").map_err(StreamError::Output)?;
    let mut summary = StreamSummary::default();
    loop {
        n += 1;
        let Some(fits) = read_line(&mut input, &mut buf).map_err(|e| read_err(n, e))? else {
            break;
        };
        let (time_text, result) = if !fits {
            ("", Err(RowFault::TooLong))
        } else {
            match std::str::from_utf8(&buf) {
                Err(_) => ("", Err(RowFault::NotText)),
                Ok(line) => {
                    let line = line.trim();
                    if line.is_empty() {
                        continue;
                    }
                    let time_text = line.split(',').next().unwrap_or("").trim();
                    (time_text, parse_row::<S::Reading>(line))
                }
            }
        };
        summary.readings += 1;
        let verdict = result.and_then(|(time, reading)| {
            let u = monitor.update(time, &reading);
            match (u.status, u.rotation) {
                (Status::Fault, _) | (_, None) => Err(RowFault::Monitor(u.fault)),
                (status, Some(r)) => Ok((status, r)),
            }
        });
        write_csv_field(&mut output, time_text).map_err(StreamError::Output)?;
        match verdict {
            Ok((status, r)) => {
                let m = r.matrix();
                writeln!(
                    output,
                    ",{},{},{},{},{},{},{},{},{},{}",
                    status.name(),
                    m[(0, 0)],
                    m[(0, 1)],
                    m[(0, 2)],
                    m[(1, 0)],
                    m[(1, 1)],
                    m[(1, 2)],
                    m[(2, 0)],
                    m[(2, 1)],
                    m[(2, 2)]
                )
            }
            Err(reason) => {
                summary.faults += 1;
                if summary.first_fault.is_none() {
                    summary.first_fault = Some(format!("readings line {n}: {reason}"));
                }
                writeln!(output, ",fault,,,,,,,,,")
            }
        }
        .map_err(StreamError::Output)?;
    }
    output.flush().map_err(StreamError::Output)?;
    Ok(summary)
}
