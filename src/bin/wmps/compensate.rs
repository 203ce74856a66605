//! `wmps compensate --calibration CAL --reference REF --readings CSV [options]`
//! (docs/formats.md).
//!
//! Reads `R_TI` from CAL (`calibrate`'s output; only `rotation` is needed, `covariance`
//! is used for the recalibration limit when present), the reference state from REF and
//! the readings from CSV (`time,alpha,beta`, radians and seconds), and prints one CSV row
//! per reading: `time,status,r11,…,r33` with the compensated `R_HT` (eq. 15, the
//! paper's heading gauge). With an accelerometer REF carries
//! `"accelerometer": [ax, ay, az]` instead of `"inclinometer"` and the CSV has the
//! header `time,ax,ay,az` (g); the sensor is then [`wmps::sensors::Accelerometer`]'s
//! default (1e-4 g per axis, faults beyond 5 % of 1 g or at 2 g full scale).
//!
//! The readings are a stream ([`wmps::io::compensate_stream`]): read line by line, each
//! output row written as soon as its reading is read (stdout buffered, flushed at the
//! end), in constant memory whatever the length of the file. A row that cannot be used
//! — a value missing, empty, not a number, NaN or infinite, a reading outside the
//! inclinometer's ±10°, an accelerometer's shock, free fall or saturation, a row of
//! other than the header's number of fields, a time not after the last
//! accepted one — is a `fault` row with nine empty fields, and the stream goes on; a
//! time glitch costs one fault row, then the stream resynchronises (the rule is
//! [`wmps::compensation::Monitor`]'s). When there were faults, one line on stderr says
//! how many and why the first was. Only a file that cannot be read or a wrong header
//! ends the command with an error. A closed stdout (`| head`) ends it quietly.
//! Refused: stdout redirected into the readings file itself (it would read its own
//! output).

use crate::CompensateArgs;
use wmps::compensation::{
    Compensator, CompensatorOptions, Filter, Monitor, MonitorSettings, ReferenceState,
};
use wmps::io::{SensorReference, StreamError};
use wmps::sensors::{Accelerometer, Inclinometer, TiltSensorModel, ARCSEC};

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
    let reference =
        wmps::io::read_sensor_reference_file(&args.reference).map_err(|e| e.to_string())?;
    let mut settings = MonitorSettings {
        stable_threshold: stable,
        recalibrate_limit: limit,
        filter,
        ..Default::default()
    };
    if let Some(g) = args.max_gap {
        settings.max_gap = g;
    }
    let cal = (cal.rotation, cal.covariance);
    match reference {
        SensorReference::Inclinometer(r) => stream(
            args,
            cal,
            r,
            Inclinometer::default(),
            settings,
            (stable, limit),
        ),
        SensorReference::Accelerometer(r) => stream(
            args,
            cal,
            r,
            Accelerometer::default(),
            settings,
            (stable, limit),
        ),
        _ => Err("the reference's tilt sensor is not supported by this command".into()),
    }
}

type Calibration = (
    wmps::frames::Rotation<wmps::frames::T, wmps::frames::I>,
    Option<nalgebra::Matrix3<f64>>,
);

/// Compensates the readings CSV with the sensor `sensor` (monomorphised).
fn stream<S: TiltSensorModel>(
    args: &CompensateArgs,
    (rotation, covariance): Calibration,
    reference: ReferenceState<S::Reading>,
    sensor: S,
    settings: MonitorSettings,
    th: (Option<f64>, Option<f64>),
) -> Result<(), String> {
    let options = CompensatorOptions::with_sensor(sensor);
    let compensator = Compensator::with_sensor(rotation, covariance, reference, options)
        .map_err(|e| e.to_string())?;
    let mut monitor = Monitor::new(compensator, settings).map_err(|e| {
        // Name the options rather than the internal settings.
        let msg = e.to_string();
        if msg.starts_with("thresholds") {
            format!(
                "--stable/--limit: the stable threshold must be below the limit (given {} and {})",
                shown(th.0),
                shown(th.1)
            )
        } else {
            msg
        }
    })?;

    let file = std::fs::File::open(&args.readings)
        .map_err(|e| format!("{}: {e}", args.readings.display()))?;
    refuse_stdout_into(&file, &args.readings)?;
    let input = std::io::BufReader::with_capacity(1 << 16, file);
    let stdout = std::io::stdout();
    let out = std::io::BufWriter::with_capacity(1 << 16, stdout.lock());
    match wmps::io::compensate_stream(&mut monitor, input, out) {
        Ok(summary) => {
            if summary.faults > 0 {
                eprintln!(
                    "wmps: warning: {} of {} readings are faults (first: {})",
                    summary.faults,
                    summary.readings,
                    summary.first_fault.as_deref().unwrap_or("unknown")
                );
            }
            Ok(())
        }
        Err(StreamError::Output(e)) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        Err(StreamError::Output(e)) => Err(format!("stdout: {e}")),
        Err(e) => Err(e.to_string()),
    }
}

/// A threshold for a message: `20″`, or `derived` when not given.
fn shown(v: Option<f64>) -> String {
    match v {
        Some(x) => format!("{}″", x / ARCSEC),
        None => "derived".into(),
    }
}

/// Refuses a stdout that is the readings file itself (`>> readings.csv`): the command
/// would read its own output without end.
fn refuse_stdout_into(input: &std::fs::File, path: &std::path::Path) -> Result<(), String> {
    #[cfg(unix)]
    {
        use std::os::fd::AsFd;
        use std::os::unix::fs::MetadataExt;
        let out = std::io::stdout();
        if let Ok(fd) = out.as_fd().try_clone_to_owned() {
            let out = std::fs::File::from(fd);
            if let (Ok(a), Ok(b)) = (out.metadata(), input.metadata()) {
                if a.is_file() && a.dev() == b.dev() && a.ino() == b.ino() {
                    return Err(format!(
                        "stdout and --readings {} name the same file",
                        path.display()
                    ));
                }
            }
        }
    }
    let _ = (input, path);
    Ok(())
}
