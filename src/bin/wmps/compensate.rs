//! `wmps compensate`.
use crate::CompensateArgs;

/// Runs the subcommand.
pub fn run(_args: &CompensateArgs) -> Result<(), String> {
    Err("compensate: not yet available".into())
}
