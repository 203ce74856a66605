//! `wmps simulate --postures N --seed S [--no-mechanical] [--transmitter M]
//! [--tilt-sensor S] --out DATASET --truth TRUTH` (docs/formats.md): a dataset of the
//! simulated rig (docs/model.md noise) and its truth. The same seed gives the same files.
//!
//! `--transmitter fan-plane` (default) is the rig of docs/model.md with two flat fans;
//! `lighthouse-v2` a Lighthouse v2 base station with calibration terms of a real
//! station's size, its targets laid out in its field of view
//! ([`RigConfig::lighthouse`]). `--tilt-sensor inclinometer` (default) or
//! `accelerometer` (1e-4 g per axis). The dataset names a non-default model
//! (docs/formats.md, "Other models"); the defaults write the original format.
//!
//! Both files are written or neither (each to a temporary file beside it, synced, then
//! both renamed; see [`wmps::io::write_files_atomic`]); `--out` and `--truth` naming
//! the same file (in any spelling) are refused before anything is simulated.
use crate::SimulateArgs;
use wmps::io::{DatasetTiltSensor, DatasetTransmitter};
use wmps::sensors::{Accelerometer, FanTransmitter, Inclinometer, LighthouseV2, SweepCalibration};
use wmps::sim::{simulate_seeded, RigConfig, SimTiltSensor, SimTransmitter};

/// The Lighthouse station simulated: calibration terms of the size a real station
/// broadcasts (a few milliradians).
fn lighthouse() -> Result<LighthouseV2, String> {
    LighthouseV2::new([
        SweepCalibration::new(-0.0021, 0.0012, 0.35, 0.0016),
        SweepCalibration::new(0.0017, -0.0008, -0.42, -0.0011),
    ])
    .map_err(|e| format!("--transmitter lighthouse-v2: {e}"))
}

/// Runs the subcommand.
pub fn run(args: &SimulateArgs) -> Result<(), String> {
    if args.postures == 0 || args.postures > 100_000 {
        return Err(format!(
            "--postures {}: must lie in 1..=100000",
            args.postures
        ));
    }
    wmps::io::check_distinct(&[("--out", &args.out), ("--truth", &args.truth)])
        .map_err(|e| e.to_string())?;
    let unknown =
        |flag: &str, v: &str, known: &str| format!("{flag} {v}: unknown (known: {known})");
    match (args.transmitter.as_str(), args.tilt_sensor.as_str()) {
        ("fan-plane", "inclinometer") => write(RigConfig::default(), args),
        ("fan-plane", "accelerometer") => write(
            RigConfig::with_models(FanTransmitter::typical(), Accelerometer::default()),
            args,
        ),
        ("lighthouse-v2", "inclinometer") => write(
            RigConfig::lighthouse(lighthouse()?, Inclinometer::default()),
            args,
        ),
        ("lighthouse-v2", "accelerometer") => write(
            RigConfig::lighthouse(lighthouse()?, Accelerometer::default()),
            args,
        ),
        ("fan-plane" | "lighthouse-v2", s) => {
            Err(unknown("--tilt-sensor", s, "inclinometer, accelerometer"))
        }
        (t, _) => Err(unknown("--transmitter", t, "fan-plane, lighthouse-v2")),
    }
}

fn write<M, S>(config: RigConfig<M, S>, args: &SimulateArgs) -> Result<(), String>
where
    M: SimTransmitter + DatasetTransmitter,
    S: SimTiltSensor + DatasetTiltSensor,
{
    let config = config
        .with_postures(args.postures)
        .with_mechanical(!args.no_mechanical);
    let sim = simulate_seeded(&config, args.seed).map_err(|e| format!("simulate: {e}"))?;
    let dataset = wmps::io::write_any_dataset(&sim.dataset);
    let truth = wmps::io::write_truth(&sim.truth);
    wmps::io::write_files_atomic(&[
        ("--out", &args.out, dataset.as_bytes()),
        ("--truth", &args.truth, truth.as_bytes()),
    ])
    .map_err(|e| match e {
        wmps::io::IoError::File { path, reason } => format!("{path}: cannot write: {reason}"),
        other => other.to_string(),
    })
}
