//! The `wmps` command line (docs/formats.md): `calibrate`, `compensate`, `simulate`,
//! `montecarlo`, `demo`, `orient`, `plan postures`, `track`.
//!
//! Every error ends the command with a non-zero status and one line on stderr naming
//! the item and the reason; nothing panics.

use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

/// `println!` that returns an error instead of panicking when stdout is closed (a
/// broken pipe must not end in exit status 101).
macro_rules! outln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout(), $($arg)*).map_err(|e| format!("stdout: {e}"))?;
    }};
}

mod calibrate;
mod compensate;
mod demo;
mod demo_network;
mod demo_tracking;
mod montecarlo;
mod orient;
mod plan;
mod simulate;
mod track;

#[derive(Parser, Debug)]
#[command(
    name = "wmps",
    version,
    about = "Rotary-laser scanning measurement: resection, transmitter-to-inclinometer calibration, orientation compensation, simulation"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Resection of every posture of DATASET, then the rotation calibration; JSON on stdout.
    Calibrate(CalibrateArgs),
    /// Compensated R_HT for each inclinometer reading of a CSV; CSV on stdout.
    Compensate(CompensateArgs),
    /// Writes a simulated dataset (or, with --network, a network for `orient`) and its truth.
    Simulate(SimulateArgs),
    /// Monte Carlo of the calibration (paper section 5): CSV table and plots.
    Montecarlo(MontecarloArgs),
    /// The whole pipeline on the built-in rig, as a readable report with plots.
    Demo(DemoArgs),
    /// Bundle adjustment of a network of transmitters (poses, σ, model test); JSON on stdout.
    Orient(OrientArgs),
    /// Planning from the Cramér–Rao bound: `plan postures` proposes the postures of an R_TI
    /// calibration, `plan network` maps a network's predicted positioning σ.
    #[command(subcommand)]
    Plan(PlanCommand),
    /// Six-degree-of-freedom tracking: poses with σ and status from a stream of epochs
    /// (docs/formats.md, "Tracking").
    Track(TrackArgs),
}

/// `wmps plan …`
#[derive(Subcommand, Debug)]
pub enum PlanCommand {
    /// The N postures of an R_TI calibration that minimise the predicted σ; JSON on stdout.
    Postures(PlanPosturesArgs),
    /// The predicted 1σ positioning uncertainty of a network over a grid: DIR/sigma.csv, .png, .svg.
    Network(PlanNetworkArgs),
}

/// `wmps plan network NETWORK.json --grid STEP --height Z --out DIR [--max-range M]`
#[derive(Args, Debug)]
pub struct PlanNetworkArgs {
    /// The network: a `wmps track` state (docs/formats.md, "Tracking"); its poses,
    /// pose covariances and transmitter models are used.
    pub network: PathBuf,
    /// The grid's step, metres (the grid covers the transmitters with a margin).
    #[arg(long)]
    pub grid: f64,
    /// The grid's height z in H, metres.
    #[arg(long)]
    pub height: f64,
    /// The folder the map is written to (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// The largest distance at which a sweep is received, metres (default: no limit).
    #[arg(long = "max-range")]
    pub max_range: Option<f64>,
}

/// `wmps plan postures --max-tilt DEG --postures N [--criterion yaw|a|d] [--mechanical]`
#[derive(Args, Debug)]
pub struct PlanPosturesArgs {
    /// The largest tilt the stand reaches, degrees (0 < DEG < 90).
    #[arg(long = "max-tilt")]
    pub max_tilt: f64,
    /// N, the number of postures (3..=1000).
    #[arg(long)]
    pub postures: usize,
    /// The criterion: yaw (the yaw σ), a (sum of the roll, pitch, yaw variances) or d (log det).
    #[arg(long, default_value = "yaw")]
    pub criterion: String,
    /// Plan for a calibration with the mechanical adjustment.
    #[arg(long)]
    pub mechanical: bool,
    /// Plan for a dataset's targets, transmitter, tilt sensor and noise (its postures ignored).
    #[arg(long)]
    pub dataset: Option<PathBuf>,
}

/// `wmps orient NETWORK [--datum control|free|transmitter:ID] [--out FILE] [--timing]`
#[derive(Args, Debug)]
pub struct TrackArgs {
    /// The network state: orient's output with each transmitter's model, tilt sensor,
    /// R_TS and reference tilt reading, and "references", "motion".
    #[arg(long)]
    pub network: PathBuf,
    /// The epochs CSV: time,transmitter,kind,id,v1,v2,v3.
    #[arg(long)]
    pub stream: PathBuf,
}

#[derive(Args, Debug)]
pub struct OrientArgs {
    /// The network file (JSON; the format in the docs of `wmps::io`, "Network files").
    pub network: PathBuf,
    /// The datum, replacing the file's: control | free | transmitter:ID.
    #[arg(long)]
    pub datum: Option<String>,
    /// Write the JSON to this file (completely or not at all) instead of stdout.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print on stderr the orientation's own time per run, from the angles in memory to
    /// the solution (start, adjustment, covariance, tests; not the JSON read or write),
    /// the orientation repeated until 0.5 s of CPU: `wmps orient: timing: cpu_s=C
    /// wall_s=W runs=N` (C the CPU time of all the process's threads, Linux; NaN
    /// elsewhere).
    #[arg(long)]
    pub timing: bool,
}

/// `wmps calibrate DATASET [--backend B]`
#[derive(Args, Debug)]
pub struct CalibrateArgs {
    /// The calibration dataset (docs/formats.md JSON).
    pub dataset: PathBuf,
    /// linear | penalty-lm | constrained | optimal
    #[arg(long, default_value = "optimal")]
    pub backend: String,
}

/// `wmps compensate --calibration CAL --reference REF --readings CSV [options]`
#[derive(Args, Debug)]
pub struct CompensateArgs {
    /// `calibrate`'s output (only `rotation` is needed).
    #[arg(long)]
    pub calibration: PathBuf,
    /// `{ "rotation": R_HT_old, "inclinometer": [alpha, beta] }`.
    #[arg(long)]
    pub reference: PathBuf,
    /// CSV with header `time,alpha,beta`.
    #[arg(long)]
    pub readings: PathBuf,
    /// Stable threshold on the tilt change, arc-seconds (default: from the noise).
    #[arg(long)]
    pub stable: Option<f64>,
    /// Recalibration limit on the tilt change, arc-seconds.
    #[arg(long)]
    pub limit: Option<f64>,
    /// Longest interval between readings (s) over which the filter keeps its memory;
    /// after a longer one it restarts with the reading (default 5 s)
    #[arg(long)]
    pub max_gap: Option<f64>,
    /// Reading filter: none | median[:W] | lowpass[:TAU] | median-lowpass[:W:TAU] (default: median, window 5: a spike does not drag it)
    #[arg(long)]
    pub filter: Option<String>,
}

/// `wmps simulate --postures N --seed S [--no-mechanical] [--transmitter M]
/// [--tilt-sensor S] --out DATASET --truth TRUTH`, or
/// `wmps simulate --network wmps-bar|lighthouse-deck [--places N] [--transmitters M]
/// [--tilt] [--scan-angle-sigma RAD] [--deck bars|probes] --seed S --out NETWORK --truth TRUTH`
#[derive(Args, Debug)]
pub struct SimulateArgs {
    /// Number of postures (a calibration dataset; not with --network).
    #[arg(long, required_unless_present = "network", conflicts_with = "network")]
    pub postures: Option<usize>,
    /// Random seed.
    #[arg(long)]
    pub seed: u64,
    /// Leave out the mechanical adjustment.
    #[arg(long)]
    pub no_mechanical: bool,
    /// The transmitter model: fan-plane (two flat fans, the rig of docs/model.md) or
    /// lighthouse-v2 (a Lighthouse v2 base station, targets in its field of view).
    #[arg(long, default_value = "fan-plane")]
    pub transmitter: String,
    /// The tilt sensor: inclinometer or accelerometer.
    #[arg(long = "tilt-sensor", default_value = "inclinometer")]
    pub tilt_sensor: String,
    /// A network for `wmps orient` instead of a calibration dataset: wmps-bar (4
    /// fan-plane transmitters, a 1 m scale bar at 150 places) or lighthouse-deck (4
    /// Lighthouse v2 stations in a 4 m room, a 4-receiver deck at 50 places); datum T1
    /// (docs/formats.md, "Simulated network").
    #[arg(long)]
    pub network: Option<String>,
    /// With --network: the places of the probe (default: the preset's, 150 / 50).
    #[arg(long)]
    pub places: Option<usize>,
    /// With --network: the number of transmitters, 2..=8 (default 4).
    #[arg(long)]
    pub transmitters: Option<usize>,
    /// With --network: an inclinometer on every transmitter.
    #[arg(long)]
    pub tilt: bool,
    /// With --network: 1σ of every scan angle, rad (default: the model's).
    #[arg(long = "scan-angle-sigma", allow_negative_numbers = true)]
    pub scan_angle_sigma: Option<f64>,
    /// With --network lighthouse-deck: write the deck as `bars` (its four receivers
    /// joined by its six distances, read by `wmps orient` today) or `probes` (the
    /// format's rigid probes).
    #[arg(long, default_value = "bars")]
    pub deck: String,
    /// Where to write the dataset (or the network).
    #[arg(long)]
    pub out: PathBuf,
    /// Where to write the truth.
    #[arg(long)]
    pub truth: PathBuf,
}

/// `wmps montecarlo --trials M [--postures 4..14] [--backend B] --out DIR`
#[derive(Args, Debug)]
pub struct MontecarloArgs {
    /// Trials per (N, mechanical, backend).
    #[arg(long)]
    pub trials: usize,
    /// Range of posture counts, `A..B` inclusive.
    #[arg(long, default_value = "4..14")]
    pub postures: String,
    /// Backend (default optimal); `all` runs every backend.
    #[arg(long, default_value = "optimal")]
    pub backend: String,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Random seed.
    #[arg(long, default_value_t = 2017)]
    pub seed: u64,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// `wmps demo [--out DIR]`
#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Folder for the plots.
    #[arg(long, default_value = "wmps-demo")]
    pub out: PathBuf,
    /// Random seed.
    #[arg(long, default_value_t = 2017)]
    pub seed: u64,
}

fn main() -> ExitCode {
    // Argument errors end in one line on stderr and status 2 (docs/formats.md); --help
    // and --version print as usual.
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(
                e.kind(),
                ErrorKind::DisplayHelp
                    | ErrorKind::DisplayVersion
                    | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
            ) {
                let _ = e.print();
                return if e.kind() == ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand {
                    ExitCode::from(2)
                } else {
                    ExitCode::SUCCESS
                };
            }
            // clap's first paragraph (the error and the items it names), on one line.
            let text = e.to_string();
            let first: Vec<&str> = text
                .lines()
                .take_while(|l| !l.trim().is_empty())
                .map(str::trim)
                .collect();
            let line = first.join(" ");
            eprintln!("wmps: {}", line.trim_start_matches("error: "));
            return ExitCode::from(2);
        }
    };
    let result = match &cli.command {
        Command::Calibrate(a) => match calibrate::run(a) {
            Ok(None) => Ok(()),
            Ok(Some(line)) => {
                eprintln!("wmps: {}", line.replace('\n', " "));
                return ExitCode::from(calibrate::MODEL_TEST_FAILED);
            }
            Err(e) => Err(e),
        },
        Command::Compensate(a) => compensate::run(a),
        Command::Simulate(a) => simulate::run(a),
        Command::Montecarlo(a) => montecarlo::run(a),
        Command::Demo(a) => demo::run(a),
        Command::Plan(PlanCommand::Postures(a)) => plan::run_postures(a),
        Command::Plan(PlanCommand::Network(a)) => plan::run_network(a),
        Command::Track(a) => track::run(a),
        Command::Orient(a) => match orient::run(a) {
            Ok(None) => Ok(()),
            Ok(Some(line)) => {
                eprintln!("wmps: {}", line.replace('\n', " "));
                return ExitCode::from(calibrate::MODEL_TEST_FAILED);
            }
            Err(e) => Err(e),
        },
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(msg) => {
            let line = msg.replace('\n', " ");
            eprintln!("wmps: {line}");
            ExitCode::FAILURE
        }
    }
}
