//! `wmps simulate --postures N --seed S [--no-mechanical] --out DATASET --truth TRUTH`
//! (INTERFACE.md): a dataset of the simulated rig (MODEL.md noise) and its truth. The
//! same seed gives the same files.
//!
//! Both files are written or neither (each to a temporary file beside it, synced, then
//! both renamed; see [`wmps::io::write_files_atomic`]); `--out` and `--truth` naming
//! the same file (in any spelling) are refused before anything is simulated.
use crate::SimulateArgs;
use wmps::sim::{simulate_seeded, RigConfig};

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
    let config = RigConfig::default()
        .with_postures(args.postures)
        .with_mechanical(!args.no_mechanical);
    let sim = simulate_seeded(&config, args.seed).map_err(|e| format!("simulate: {e}"))?;
    let dataset = wmps::io::write_dataset(&sim.dataset);
    let truth = wmps::io::write_truth(&sim.truth.to_io());
    wmps::io::write_files_atomic(&[
        ("--out", &args.out, dataset.as_bytes()),
        ("--truth", &args.truth, truth.as_bytes()),
    ])
    .map_err(|e| match e {
        wmps::io::IoError::File { path, reason } => format!("{path}: cannot write: {reason}"),
        other => other.to_string(),
    })
}
