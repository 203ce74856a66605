//! `wmps compensate --calibration CAL --reference REF --readings CSV [options]`
//! (INTERFACE.md).
//!
//! Reads `R_TI` from CAL (`calibrate`'s output; only `rotation` is needed, `covariance`
//! is used for the recalibration limit when present), the reference state from REF and
//! the readings from CSV (`time,alpha,beta`, radians and seconds), and prints one CSV row
//! per reading: `time,status,r11,…,r33` with the compensated `R_HT` (eq. 15, the
//! paper's heading gauge).
//!
//! A row that is not three numbers is an input error (non-zero exit, one line on
//! stderr naming the line). A row of numbers that cannot be used — NaN or infinite, a
//! reading outside the inclinometer's ±10°, a time not after the previous one, a gap
//! of more than 5 s — is a `fault` row with nine empty fields: the monitor's job is to
//! flag those in a live stream.

use crate::CompensateArgs;
use std::io::Write;
use wmps::compensation::{
    Compensator, CompensatorOptions, Filter, Monitor, MonitorSettings, Status,
};
use wmps::sensors::{TiltReading, ARCSEC};

/// The filter when `--filter` is not given (the help text's default).
const DEFAULT_FILTER: &str = "median";

fn arcsec_option(name: &str, v: Option<f64>) -> Result<Option<f64>, String> {
    match v {
        None => Ok(None),
        Some(x) if x > 0.0 && x.is_finite() => Ok(Some(x * ARCSEC)),
        Some(x) => Err(format!(
            "{name}: {x} is not a positive number of arc-seconds"
        )),
    }
}

/// One parsed row: the time as written (echoed in the output), and the numbers.
struct Row {
    time_text: String,
    time: f64,
    reading: TiltReading,
}

fn parse_readings(text: &str) -> Result<Vec<Row>, String> {
    let mut lines = text.lines().enumerate();
    let header = loop {
        match lines.next() {
            None => {
                return Err("readings: empty file, expected the header \"time,alpha,beta\"".into())
            }
            Some((_, l)) if l.trim().is_empty() => continue,
            Some((n, l)) => break (n, l),
        }
    };
    // A byte-order mark (as some spreadsheets write) is not part of the header.
    let head = header.1.strip_prefix('\u{feff}').unwrap_or(header.1);
    let fields: Vec<&str> = head.split(',').map(str::trim).collect();
    if fields != ["time", "alpha", "beta"] {
        return Err(format!(
            "readings line {}: header is \"{}\", expected \"time,alpha,beta\"",
            header.0 + 1,
            header.1.trim()
        ));
    }
    let mut rows = Vec::new();
    for (n, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        if f.len() != 3 {
            return Err(format!(
                "readings line {}: {} fields, expected 3 (time,alpha,beta)",
                n + 1,
                f.len()
            ));
        }
        let mut v = [0.0; 3];
        for (k, name) in ["time", "alpha", "beta"].iter().enumerate() {
            v[k] = f[k].parse::<f64>().map_err(|_| {
                format!(
                    "readings line {}: {name} is not a number (\"{}\")",
                    n + 1,
                    f[k]
                )
            })?;
        }
        rows.push(Row {
            time_text: f[0].to_string(),
            time: v[0],
            reading: TiltReading::new(v[1], v[2]),
        });
    }
    Ok(rows)
}

/// Runs the subcommand.
pub fn run(args: &CompensateArgs) -> Result<(), String> {
    let stable = arcsec_option("--stable", args.stable)?;
    let limit = arcsec_option("--limit", args.limit)?;
    let filter: Filter = args
        .filter
        .as_deref()
        .unwrap_or(DEFAULT_FILTER)
        .parse()
        .map_err(|e| format!("--filter: {e}"))?;
    let cal = wmps::io::read_calibration_file(&args.calibration).map_err(|e| e.to_string())?;
    let reference = wmps::io::read_reference_file(&args.reference).map_err(|e| e.to_string())?;
    let text = std::fs::read_to_string(&args.readings)
        .map_err(|e| format!("{}: {e}", args.readings.display()))?;
    let rows = parse_readings(&text)?;

    let compensator = Compensator::new(
        cal.rotation,
        cal.covariance,
        reference,
        CompensatorOptions::default(),
    )
    .map_err(|e| e.to_string())?;
    let mut settings = MonitorSettings {
        stable_threshold: stable,
        recalibrate_limit: limit,
        filter,
        ..Default::default()
    };
    if let Some(g) = args.max_gap {
        settings.max_gap = g;
    }
    let mut monitor = Monitor::new(compensator, settings).map_err(|e| {
        // Name the options rather than the internal settings.
        let msg = e.to_string();
        if msg.starts_with("thresholds") {
            let th = (stable, limit);
            format!(
                "--stable/--limit: the stable threshold must be below the limit (given {:?}″ and {:?}″)",
                th.0.map(|x| x / ARCSEC),
                th.1.map(|x| x / ARCSEC)
            )
        } else {
            msg
        }
    })?;

    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let w = |e: std::io::Error| format!("stdout: {e}");
    writeln!(out, "time,status,r11,r12,r13,r21,r22,r23,r31,r32,r33").map_err(w)?;
    for row in &rows {
        let u = monitor.update(row.time, &row.reading);
        match (u.status, u.rotation) {
            (Status::Fault, _) | (_, None) => {
                writeln!(out, "{},fault,,,,,,,,,", row.time_text).map_err(w)?;
            }
            (status, Some(r)) => {
                let m = r.matrix();
                writeln!(
                    out,
                    "{},{},{},{},{},{},{},{},{},{},{}",
                    row.time_text,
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
                .map_err(w)?;
            }
        }
    }
    out.flush().map_err(w)?;
    Ok(())
}
