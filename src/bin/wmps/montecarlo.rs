//! `wmps montecarlo`.
use crate::MontecarloArgs;

/// Runs the subcommand.
pub fn run(_args: &MontecarloArgs) -> Result<(), String> {
    Err("montecarlo: not yet available".into())
}
