//! `wmps demo`.
use crate::DemoArgs;

/// Runs the subcommand.
pub fn run(_args: &DemoArgs) -> Result<(), String> {
    Err("demo: not yet available".into())
}
