//! `wmps simulate`.
use crate::SimulateArgs;

/// Runs the subcommand.
pub fn run(_args: &SimulateArgs) -> Result<(), String> {
    Err("simulate: not yet available".into())
}
