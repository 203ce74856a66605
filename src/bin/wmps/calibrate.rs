//! `wmps calibrate DATASET [--backend B]`: resection of every posture, then the rotation
//! calibration; the JSON of docs/formats.md on stdout, with the model tests.
//!
//! Exit status: 0 when every model test passed (after any gross errors were found,
//! named and removed); 3 when the JSON is printed but a model test still fails — the
//! calibration's, a posture's resection, or the backend's agreement with the
//! maximum-likelihood estimate — with one line on stderr naming the worst item; 1
//! when the input is refused (one line on stderr, nothing on stdout).

use crate::CalibrateArgs;
use wmps::calibration::{calibrate, Backend, CalibrationProblem, CalibrationSensor, TestedItem};
use wmps::frames::{Pose, H, T};
use wmps::io::{
    add_resection_tests, calibration_output, read_any_dataset_file, read_dataset_file,
    write_calibration_output, IoError, TiltSensorOutput,
};
use wmps::sensors::{TiltSensorKind, TiltSensorModel};

/// The exit status of a run whose model test failed.
pub const MODEL_TEST_FAILED: u8 = 3;

/// Runs the subcommand: `Ok(None)` when every test passed, `Ok(Some(line))` when the
/// JSON was printed but a model test failed (`line` names the worst item).
pub fn run(args: &CalibrateArgs) -> Result<Option<String>, String> {
    let backend: Backend = args
        .backend
        .parse()
        .map_err(|e| format!("--backend: {e}"))?;
    let name = args.dataset.display().to_string();
    match read_dataset_file(&args.dataset) {
        Ok(dataset) => {
            let problem =
                CalibrationProblem::from_dataset(&dataset).map_err(|e| format!("{name}: {e}"))?;
            finish(&problem, backend, &name, None)
        }
        // A valid dataset of another model (docs/formats.md, "Other models"): calibrated
        // with that model, the tilt sensor named in the output.
        Err(e) => {
            // The original reader refuses another model by its name before reading the
            // rest; then the general reader's error is the file's real fault.
            let other_model = matches!(e, IoError::OtherModel { .. });
            let any = read_any_dataset_file(&args.dataset).map_err(|general| {
                if other_model {
                    general.to_string()
                } else {
                    e.to_string()
                }
            })?;
            let problem =
                CalibrationProblem::from_dataset(&any).map_err(|e| format!("{name}: {e}"))?;
            let sensor = match &any.tilt_sensor {
                TiltSensorKind::Inclinometer(_) => None,
                other => Some(TiltSensorOutput::new(other.name())),
            };
            finish(&problem, backend, &name, sensor)
        }
    }
}

/// Calibrates `problem` with `backend`, prints the JSON and names the worst failed test.
fn finish<S: CalibrationSensor>(
    problem: &CalibrationProblem<S>,
    backend: Backend,
    name: &str,
    tilt_sensor: Option<TiltSensorOutput>,
) -> Result<Option<String>, String> {
    let report =
        calibrate(problem, backend.instance().as_ref()).map_err(|e| format!("{name}: {e}"))?;
    let resections = problem.resection_reports();
    let postures: Vec<(Pose<H, T>, f64)> = resections
        .iter()
        .map(|r| (r.pose, r.rms_residual))
        .collect();
    let mut output = calibration_output(&report, &postures);
    output.tilt_sensor = tilt_sensor;
    add_resection_tests(&mut output, resections);
    outln!("{}", write_calibration_output(&output));

    // The worst failed test, in the order a user should look at them: a posture whose
    // resection does not fit (or did not converge), then the calibration's own fit, then the backend's
    // estimate against the maximum-likelihood one.
    let used = |n: usize| report.posture_labels.contains(&n);
    if let Some((n, r)) = resections
        .iter()
        .enumerate()
        .filter(|(n, r)| !r.is_trusted() && used(*n))
        .max_by(|a, b| a.1.fit.weighted_sum.total_cmp(&b.1.fit.weighted_sum))
    {
        let worst = match &r.worst {
            Some(g) => match g.fan {
                Some(m) => format!("; worst: target {}, fan {}", g.id, m + 1),
                None => format!("; worst: target {}", g.id),
            },
            None => String::new(),
        };
        if !r.termination.converged() {
            return Ok(Some(format!(
                "{name}: posture {}: resection did not converge ({})",
                n + 1,
                r.termination
            )));
        }
        return Ok(Some(format!(
            "{name}: posture {}: resection fails its model test ({}){worst}",
            n + 1,
            r.fit
        )));
    }
    if !report.fit.passed {
        let worst = report
            .posture_tests
            .iter()
            .chain(report.mechanical_test.iter())
            .max_by(|a, b| a.statistic.total_cmp(&b.statistic));
        let worst = match worst {
            Some(t) => match t.item {
                TestedItem::Posture(n) => {
                    format!("; worst: posture {} (T = {:.1})", n + 1, t.statistic)
                }
                _ => format!(
                    "; worst: the mechanical adjustment (T = {:.1})",
                    t.statistic
                ),
            },
            None => String::new(),
        };
        return Ok(Some(format!(
            "{name}: the calibration fails its model test ({}){worst}",
            report.fit
        )));
    }
    if !report.ml_agreement.passed {
        return Ok(Some(format!(
            "{name}: the {} estimate lies outside its σ of the maximum-likelihood one ({})",
            report.backend, report.ml_agreement
        )));
    }
    Ok(None)
}
