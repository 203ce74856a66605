//! What downstream software does with the core: read a dataset, calibrate, compensate,
//! with one error type.

use wmps::calibration::{calibrate, Backend, CalibrationProblem};
use wmps::compensation::{Compensator, CompensatorOptions, ReferenceState};
use wmps::frames::{Rotation, H, T};
use wmps::nalgebra::Vector3;
use wmps::sensors::TiltReading;

/// `R_TI` of a dataset (JSON text) by maximum likelihood, and the compensated spin axis
/// `u_T` for a reference state and a new reading.
pub fn compensated_up(
    dataset_json: &str,
    r_ht_old: Rotation<H, T>,
    old: TiltReading,
    new: TiltReading,
) -> Result<Vector3<f64>, wmps::Error> {
    let dataset = wmps::io::read_dataset(dataset_json)?;
    let problem = CalibrationProblem::from_dataset(&dataset)?;
    let report = calibrate(&problem, Backend::Optimal.instance().as_ref())?;
    let reference = ReferenceState {
        rotation: r_ht_old,
        reading: old,
        translation: None,
    };
    let compensator = Compensator::new(
        report.rotation,
        report.covariance,
        reference,
        CompensatorOptions::default(),
    )?;
    Ok(compensator.compensate(&new)?.rotation.z_image())
}
