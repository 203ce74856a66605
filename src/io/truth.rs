//! The truth of a simulated dataset ([`doc::formats`, `wmps simulate --truth`](crate::doc::formats#simulation-truth)):
//! `{ "rotation": R_TI, "postures": [ { "rotation": R_HT, "translation": t_HT }, … ] }`.

use super::{parse_value, rotation_from_rows, rows, IoError};
use crate::frames::{Pose, Rotation, H, I, T};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use serde_json::Value;

/// The true values behind a simulated dataset: the one truth type of the crate (the
/// simulator's [`SimulatedCalibration::truth`](crate::sim::SimulatedCalibration::truth)
/// and the file's). Its serde form is the file's ([`doc::formats`](crate::doc::formats#simulation-truth)); [`read_truth`] is the
/// checked reader.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Truth {
    /// `R_TI`: `p_I = R_TI · p_T` (the file's `"rotation"`).
    #[serde(rename = "rotation")]
    pub r_ti: Rotation<T, I>,
    /// Per posture, `p_T = R_HT · p_H + t_HT`.
    pub postures: Vec<Pose<H, T>>,
}

#[derive(Debug, Serialize, Deserialize)]
struct TruthFile {
    rotation: [[f64; 3]; 3],
    postures: Vec<PoseFile>,
}

#[derive(Debug, Serialize, Deserialize)]
struct PoseFile {
    rotation: [[f64; 3]; 3],
    translation: [f64; 3],
}

/// Reads a truth file. Rotations must be orthonormal within 1e-9 (kept exactly as
/// written), translations finite. Errors name the item (`truth posture 3, rotation`,
/// 1-based).
///
/// # Errors
/// [`IoError::Syntax`] for text that is not JSON; [`IoError::Invalid`] for a missing key,
/// a wrong type or a matrix that is not a rotation.
pub fn read_truth(text: &str) -> Result<Truth, IoError> {
    let v = parse_value("truth", text)?;
    let file = TruthFile::deserialize(&v).map_err(|e| locate(&v, &e))?;
    let rotation = rotation_from_rows("truth rotation", &file.rotation)?;
    let mut postures = Vec::with_capacity(file.postures.len());
    for (n, p) in file.postures.iter().enumerate() {
        let r = rotation_from_rows(&format!("truth posture {}, rotation", n + 1), &p.rotation)?;
        if p.translation.iter().any(|x| !x.is_finite()) {
            return Err(IoError::invalid(
                format!("truth posture {}, translation", n + 1),
                "not a finite number",
            ));
        }
        postures.push(Pose::new(r, Vector3::from(p.translation)));
    }
    Ok(Truth {
        r_ti: rotation,
        postures,
    })
}

/// [`read_truth`] from a file.
///
/// # Errors
/// [`IoError::File`] when it cannot be read; otherwise as [`read_truth`].
pub fn read_truth_file(path: &std::path::Path) -> Result<Truth, IoError> {
    read_truth(&super::read_text(path)?)
}

/// Writes a truth file (pretty JSON, bit-exact on reading back).
pub fn write_truth(truth: &Truth) -> String {
    let file = TruthFile {
        rotation: rows(&truth.r_ti),
        postures: truth
            .postures
            .iter()
            .map(|p| PoseFile {
                rotation: rows(&p.rotation),
                translation: [p.translation.x, p.translation.y, p.translation.z],
            })
            .collect(),
    };
    serde_json::to_string_pretty(&file).unwrap_or_default()
}

/// [`write_truth`] to a file.
///
/// # Errors
/// [`IoError::File`] when it cannot be written.
pub fn write_truth_file(truth: &Truth, path: &std::path::Path) -> Result<(), IoError> {
    super::write_text(path, &write_truth(truth))
}

fn locate(v: &Value, whole: &serde_json::Error) -> IoError {
    let Some(obj) = v.as_object() else {
        return IoError::invalid("truth", "expected a JSON object");
    };
    for key in ["rotation", "postures"] {
        if !obj.contains_key(key) {
            return IoError::invalid("truth", format!("missing key \"{key}\""));
        }
    }
    if let Err(e) = <[[f64; 3]; 3]>::deserialize(&obj["rotation"]) {
        return IoError::serde("truth rotation", &e);
    }
    if let Some(a) = obj["postures"].as_array() {
        for (n, p) in a.iter().enumerate() {
            if let Err(e) = PoseFile::deserialize(p) {
                return IoError::serde(format!("truth posture {}", n + 1), &e);
            }
        }
    }
    IoError::serde("truth", whole)
}
