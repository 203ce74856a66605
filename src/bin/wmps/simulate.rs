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
//! `--network wmps-bar|lighthouse-deck` writes a network for `wmps orient` instead
//! ([`wmps::sim::network`]: [`NetworkConfig::wmps_bar`], [`NetworkConfig::lighthouse_deck`];
//! `--places`, `--transmitters`, `--tilt`, `--scan-angle-sigma` change the preset) and
//! its truth ([`wmps::io::write_network_truth`]). The deck is written as its receivers
//! joined by its six distances (`--deck bars`, default: `wmps orient` reads it today)
//! or as the format's rigid `"probes"` (`--deck probes`, the contract; refused by the
//! reader until rigid probes land in it). `--postures` with `--network` is refused.
//!
//! Both files are written or neither (each to a temporary file beside it, synced, then
//! both renamed; see [`wmps::io::write_files_atomic`]); `--out` and `--truth` naming
//! the same file (in any spelling) are refused before anything is simulated.
use crate::SimulateArgs;
use wmps::io::{DatasetTiltSensor, DatasetTransmitter};
use wmps::sensors::{Accelerometer, FanTransmitter, Inclinometer, LighthouseV2, SweepCalibration};
use wmps::sim::network::{simulate_network, NetworkConfig};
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
    wmps::io::check_distinct(&[("--out", &args.out), ("--truth", &args.truth)])
        .map_err(|e| e.to_string())?;
    if let Some(network) = &args.network {
        return run_network(network, args);
    }
    let network_only = [
        ("--places", args.places.is_some()),
        ("--transmitters", args.transmitters.is_some()),
        ("--tilt", args.tilt),
        ("--scan-angle-sigma", args.scan_angle_sigma.is_some()),
        ("--deck", args.deck != "bars"),
    ];
    if let Some((flag, _)) = network_only.iter().find(|(_, given)| *given) {
        return Err(format!(
            "{flag}: only with --network (a calibration dataset has postures)"
        ));
    }
    let Some(postures) = args.postures else {
        return Err("--postures N is required (or --network for a network)".into());
    };
    if postures == 0 || postures > 100_000 {
        return Err(format!("--postures {postures}: must lie in 1..=100000"));
    }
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
        .with_postures(args.postures.unwrap_or(0))
        .with_mechanical(!args.no_mechanical);
    let sim = simulate_seeded(&config, args.seed).map_err(|e| format!("simulate: {e}"))?;
    let dataset = wmps::io::write_any_dataset(&sim.dataset);
    let truth = wmps::io::write_truth(&sim.truth);
    write_both(args, &dataset, &truth)
}

fn write_both(args: &SimulateArgs, out: &str, truth: &str) -> Result<(), String> {
    wmps::io::write_files_atomic(&[
        ("--out", &args.out, out.as_bytes()),
        ("--truth", &args.truth, truth.as_bytes()),
    ])
    .map_err(|e| match e {
        wmps::io::IoError::File { path, reason } => format!("{path}: cannot write: {reason}"),
        other => other.to_string(),
    })
}

/// `--network`: a simulated network and its truth.
fn run_network(network: &str, args: &SimulateArgs) -> Result<(), String> {
    let mut config = match network {
        "wmps-bar" => NetworkConfig::wmps_bar(),
        "lighthouse-deck" => NetworkConfig::lighthouse_deck(),
        other => {
            return Err(format!(
                "--network {other}: unknown (known: wmps-bar, lighthouse-deck)"
            ))
        }
    };
    let probes = match (network, args.deck.as_str()) {
        (_, "bars") => false,
        ("lighthouse-deck", "probes") => true,
        ("lighthouse-deck", d) => return Err(format!("--deck {d}: unknown (known: bars, probes)")),
        (_, _) => return Err("--deck: only with --network lighthouse-deck".into()),
    };
    if let Some(m) = args.transmitters {
        config = config
            .with_transmitters(m)
            .map_err(|e| format!("--transmitters {m}: {e}"))?;
    }
    if let Some(n) = args.places {
        if n == 0 || n > 100_000 {
            return Err(format!("--places {n}: must lie in 1..=100000"));
        }
        config = config.with_places(n);
    }
    if let Some(s) = args.scan_angle_sigma {
        if !(s > 0.0 && s.is_finite() && s < 0.1) {
            return Err(format!(
                "--scan-angle-sigma {s}: must be a positive number of radians below 0.1"
            ));
        }
        config = config.with_scan_angle_sigma(s);
    }
    config = config.with_tilt(args.tilt);
    let sim = simulate_network(&config, args.seed).map_err(|e| format!("simulate: {e}"))?;
    let mut extras = wmps::io::NetworkFileExtras::default();
    extras.models = sim.models.iter().cloned().map(Some).collect();
    if probes {
        extras.probes = sim.probes.clone();
    }
    let text = wmps::io::write_network_with(&sim.problem, &extras)
        .map_err(|e| format!("simulate: {e}"))?;
    let truth = wmps::io::write_network_truth(&sim.truth).map_err(|e| format!("simulate: {e}"))?;
    write_both(args, &text, &truth)
}
