//! `wmps calibrate DATASET [--backend B]`: resection of every posture, then the rotation
//! calibration; the JSON of INTERFACE.md on stdout.

use crate::CalibrateArgs;
use wmps::calibration::{calibrate, Backend, CalibrationProblem};
use wmps::frames::{Pose, H, T};
use wmps::io::{calibration_output, read_dataset_file, write_calibration_output};

/// Runs the subcommand.
pub fn run(args: &CalibrateArgs) -> Result<(), String> {
    let backend: Backend = args
        .backend
        .parse()
        .map_err(|e| format!("--backend: {e}"))?;
    let dataset = read_dataset_file(&args.dataset).map_err(|e| e.to_string())?;
    let problem = CalibrationProblem::from_dataset(&dataset)
        .map_err(|e| format!("{}: {e}", args.dataset.display()))?;
    let report = calibrate(&problem, backend.instance().as_ref())
        .map_err(|e| format!("{}: {e}", args.dataset.display()))?;
    let postures: Vec<(Pose<H, T>, f64)> = problem
        .resection_reports()
        .iter()
        .map(|r| (r.pose, r.rms_residual))
        .collect();
    outln!(
        "{}",
        write_calibration_output(&calibration_output(&report, &postures))
    );
    Ok(())
}
