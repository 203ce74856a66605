//! `wmps simulate --postures N --seed S [--no-mechanical] --out DATASET --truth TRUTH`
//! (INTERFACE.md): a dataset of the simulated rig (MODEL.md noise) and its truth. The
//! same seed gives the same files.
use crate::SimulateArgs;
use std::path::Path;
use wmps::sim::{simulate_seeded, RigConfig};

/// Runs the subcommand.
pub fn run(args: &SimulateArgs) -> Result<(), String> {
    if args.postures == 0 || args.postures > 100_000 {
        return Err(format!(
            "--postures {}: must lie in 1..=100000",
            args.postures
        ));
    }
    let config = RigConfig::default()
        .with_postures(args.postures)
        .with_mechanical(!args.no_mechanical);
    let sim = simulate_seeded(&config, args.seed).map_err(|e| format!("simulate: {e}"))?;
    let dataset = wmps::io::write_dataset(&sim.dataset);
    let truth = wmps::io::write_truth(&sim.truth.to_io());
    write(&args.out, &dataset)?;
    write(&args.truth, &truth)?;
    Ok(())
}

fn write(path: &Path, text: &str) -> Result<(), String> {
    std::fs::write(path, text).map_err(|e| format!("{}: cannot write: {e}", path.display()))
}
