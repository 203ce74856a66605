//! The readings CSV of `wmps compensate` and its output (INTERFACE.md), as a stream.

use super::IoError;
use crate::compensation::{Monitor, Status};
use crate::sensors::TiltReading;
use std::io::{BufRead, Write};
use thiserror::Error;

/// The header of the readings CSV: time (s) and the inclinometer's α, β (rad).
pub const READINGS_HEADER: &str = "time,alpha,beta";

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
fn read_line<R: BufRead>(r: &mut R, buf: &mut Vec<u8>) -> std::io::Result<Option<bool>> {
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

/// A field for a message: at most 40 characters, control characters shown as `?`.
fn shown(text: &str) -> String {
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

/// A field echoed into the output CSV, quoted when it holds a quote.
fn csv_field(text: &str) -> String {
    if text.contains(['"', ',', '\n', '\r']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text.to_string()
    }
}

/// A parsed row, or the reason it is a fault (with the time text to echo).
fn parse_row(line: &str) -> Result<(f64, TiltReading), String> {
    let f: Vec<&str> = line.split(',').map(str::trim).collect();
    if f.len() != 3 {
        return Err(format!(
            "{} fields, expected 3 ({READINGS_HEADER})",
            f.len()
        ));
    }
    let mut v = [0.0; 3];
    for (k, name) in ["time", "alpha", "beta"].iter().enumerate() {
        if f[k].is_empty() {
            return Err(format!("{name} is empty"));
        }
        v[k] = f[k]
            .parse::<f64>()
            .map_err(|_| format!("{name} is not a number (\"{}\")", shown(f[k])))?;
    }
    Ok((v[0], TiltReading::new(v[1], v[2])))
}

/// Compensates a stream of readings (INTERFACE.md, `wmps compensate`): reads the CSV
/// `time,alpha,beta` line by line from `input`, and writes to `output` the header
/// [`COMPENSATED_HEADER`] and then, for each reading as soon as it is read, one row:
/// the time as written, the [`Status`] of [`Monitor::update`] and `R_HT`.
///
/// Memory is bounded: one line (at most [`MAX_LINE_BYTES`]) is held at a time and
/// nothing is kept of the rows already written (pass a buffered `output`; it is
/// flushed at the end).
///
/// A row that cannot be used is a `fault` row — the time as written and nine empty
/// fields — and the stream goes on: a value missing, empty or not a number, a row of
/// other than three fields, a line longer than [`MAX_LINE_BYTES`] or not UTF-8 text,
/// and whatever the monitor calls a fault (a time or reading NaN or infinite, a reading
/// outside the inclinometer's range, a time not after the last accepted one — see
/// [`Monitor`] for the resynchronisation after a time glitch). A fault leaves the
/// monitor's state as it was. Blank lines are skipped; a byte-order mark before the
/// header is ignored.
///
/// ```
/// # use wmps::compensation::*;
/// # use wmps::frames::{Rotation, H, T, I};
/// # use wmps::sensors::{Inclinometer, TiltSensor};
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
/// `time,alpha,beta` (nothing is written then); [`StreamError::Output`] when `output`
/// fails.
pub fn compensate_stream<R: BufRead, W: Write>(
    monitor: &mut Monitor,
    mut input: R,
    mut output: W,
) -> Result<StreamSummary, StreamError> {
    let read_err = |n: u64, e: std::io::Error| {
        StreamError::Input(IoError::invalid(
            format!("readings line {n}"),
            format!("cannot be read: {e}"),
        ))
    };
    let mut buf = Vec::with_capacity(256);
    let mut n: u64 = 0;
    // The header: the first line that is not blank.
    loop {
        n += 1;
        match read_line(&mut input, &mut buf).map_err(|e| read_err(n, e))? {
            None => {
                return Err(StreamError::Input(IoError::invalid(
                    "readings",
                    format!("empty file, expected the header \"{READINGS_HEADER}\""),
                )))
            }
            Some(false) => {
                return Err(StreamError::Input(IoError::invalid(
                    format!("readings line {n}"),
                    format!(
                        "header longer than {MAX_LINE_BYTES} bytes, expected \"{READINGS_HEADER}\""
                    ),
                )))
            }
            Some(true) => {}
        }
        let text = String::from_utf8_lossy(&buf);
        let head = text.trim_start_matches('\u{feff}').trim();
        if head.is_empty() {
            continue;
        }
        let fields: Vec<&str> = head.split(',').map(str::trim).collect();
        if fields != ["time", "alpha", "beta"] {
            return Err(StreamError::Input(IoError::invalid(
                format!("readings line {n}"),
                format!(
                    "header is \"{}\", expected \"{READINGS_HEADER}\"",
                    shown(head)
                ),
            )));
        }
        break;
    }
    writeln!(output, "{COMPENSATED_HEADER}").map_err(StreamError::Output)?;
    let mut summary = StreamSummary::default();
    loop {
        n += 1;
        let Some(fits) = read_line(&mut input, &mut buf).map_err(|e| read_err(n, e))? else {
            break;
        };
        let (time_text, result) = if !fits {
            (
                String::new(),
                Err(format!("line longer than {MAX_LINE_BYTES} bytes")),
            )
        } else {
            match std::str::from_utf8(&buf) {
                Err(_) => (String::new(), Err("not UTF-8 text".to_string())),
                Ok(line) => {
                    let line = line.trim();
                    if line.is_empty() {
                        continue;
                    }
                    let time_text = line.split(',').next().unwrap_or("").trim();
                    (csv_field(time_text), parse_row(line))
                }
            }
        };
        summary.readings += 1;
        let verdict = result.and_then(|(time, reading)| {
            let u = monitor.update(time, &reading);
            match (u.status, u.rotation) {
                (Status::Fault, _) | (_, None) => Err(u
                    .fault
                    .map_or_else(|| "unusable reading".to_string(), |f| f.to_string())),
                (status, Some(r)) => Ok((status, r)),
            }
        });
        match verdict {
            Ok((status, r)) => {
                let m = r.matrix();
                writeln!(
                    output,
                    "{time_text},{},{},{},{},{},{},{},{},{},{}",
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
                writeln!(output, "{time_text},fault,,,,,,,,,")
            }
        }
        .map_err(StreamError::Output)?;
    }
    output.flush().map_err(StreamError::Output)?;
    Ok(summary)
}
