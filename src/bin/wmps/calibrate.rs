//! `wmps calibrate`.
use crate::CalibrateArgs;

/// Runs the subcommand.
pub fn run(_args: &CalibrateArgs) -> Result<(), String> {
    Err("calibrate: not yet available".into())
}
