//! The calibration dataset of INTERFACE.md, with serde types of its own converted at the
//! boundary to and from [`CalibrationDataset`].

use super::{parse_value, IoError};
use crate::calibration::{CalibrationDataset, NoiseModel, Observation, Posture, Target};
use crate::frames::Point;
use crate::sensors::{
    FanPlane, FanTransmitter, Inclinometer, SensorError, TiltReading, TiltSensor,
};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::HashMap;
use std::f64::consts::TAU;

#[derive(Debug, Serialize, Deserialize)]
struct DatasetFile {
    transmitter: TransmitterFile,
    targets: Vec<TargetFile>,
    postures: Vec<PostureFile>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    mechanical_adjustment: Option<[f64; 2]>,
    #[serde(default)]
    noise: Option<NoiseFile>,
}

#[derive(Debug, Serialize, Deserialize)]
struct TransmitterFile {
    planes: Vec<PlaneFile>,
}

#[derive(Debug, Serialize, Deserialize)]
struct PlaneFile {
    normal: [f64; 3],
    offset: f64,
    fan: [f64; 3],
}

#[derive(Debug, Serialize, Deserialize)]
struct TargetFile {
    id: String,
    position: [f64; 3],
}

#[derive(Debug, Serialize, Deserialize)]
struct PostureFile {
    observations: Vec<ObservationFile>,
    inclinometer: [f64; 2],
}

#[derive(Debug, Serialize, Deserialize)]
struct ObservationFile {
    target: String,
    angles: [Option<f64>; 2],
}

#[derive(Debug, Default, Serialize, Deserialize)]
struct NoiseFile {
    #[serde(default)]
    scan_angle: Option<f64>,
    #[serde(default)]
    inclinometer: Option<f64>,
    #[serde(default)]
    mechanical_adjustment: Option<f64>,
    #[serde(default)]
    target: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    horizontal_frame: Option<f64>,
}

/// Reads a calibration dataset (INTERFACE.md, "Calibration dataset") from JSON text.
///
/// Checks, each refused with one [`IoError`] naming the item (1-based indices) and the
/// reason: JSON syntax (line and column), missing keys and wrong types, exactly two
/// transmitter planes each valid by [`FanPlane::new_indexed`] (unit normal within 1e-9,
/// normalised; fan unit, horizontal and in the plane within 1e-9), unique non-empty
/// target ids, finite positions, every observation naming a known target at most once
/// per posture, scan angles in `[0, 2π)` or `null` for a missed fan, and every
/// inclinometer reading (postures and mechanical adjustment) valid for
/// [`Inclinometer::default`] (finite, within ±10°, `sin²α + sin²β < 1`).
///
/// Keys not in the format are ignored. `noise` is optional, and so is each of its keys:
/// what is absent takes the value of [`NoiseModel::default`]; a present σ must be finite
/// and non-negative.
///
/// The transmitter gets the default [`ScanTiming`](crate::sensors::ScanTiming) and σ of
/// [`FanTransmitter::new`]: the format holds the scan-angle σ in `noise.scan_angle`.
///
/// ```
/// let text = r#"{ "transmitter": { "planes": [
///   { "normal": [0, -0.8660254037844387, -0.5], "offset": 0.003, "fan": [1, 0, 0] },
///   { "normal": [0.8660254037844387, 0, 0.5], "offset": -0.002, "fan": [0, 1, 0] } ] },
///   "targets": [ { "id": "P01", "position": [3, 1, 0.5] } ],
///   "postures": [ { "observations": [ { "target": "P01", "angles": [1.0, null] } ],
///                   "inclinometer": [1e-4, -2e-4] } ] }"#;
/// let d = wmps::io::read_dataset(text)?;
/// assert_eq!(d.postures[0].observations[0].angles, [Some(1.0), None]);
/// let bad = text.replace("\"target\": \"P01\"", "\"target\": \"P11\"");
/// let e = wmps::io::read_dataset(&bad).unwrap_err();
/// assert_eq!(e.to_string(), "posture 1, observation 1: unknown target \"P11\"");
/// # Ok::<(), wmps::io::IoError>(())
/// ```
///
/// # Errors
/// [`IoError::Syntax`] for text that is not JSON, [`IoError::Invalid`] for the rest.
pub fn read_dataset(text: &str) -> Result<CalibrationDataset, IoError> {
    let value = parse_value("dataset", text)?;
    let file = match DatasetFile::deserialize(&value) {
        Ok(f) => f,
        Err(e) => return Err(locate(&value, &e)),
    };
    to_core(file)
}

/// [`read_dataset`] from a file.
///
/// # Errors
/// [`IoError::File`] when the file cannot be read; otherwise as [`read_dataset`].
pub fn read_dataset_file(path: &std::path::Path) -> Result<CalibrationDataset, IoError> {
    read_dataset(&super::read_text(path)?)
}

/// Writes a dataset as JSON (INTERFACE.md), pretty-printed. Numbers are written in the
/// shortest form that reads back to the same `f64`, so
/// `read_dataset(&write_dataset(&d)) == d` for every dataset the reader produced
/// (timing and σ of the transmitter aside, which the format does not hold).
///
/// The reader stores each plane normal and fan direction as the vector (within a few
/// ulps of the file's, normalised) whose computed norm is exactly 1, a fixed point of
/// [`FanPlane`]'s normalisation. A dataset built in code whose unit vectors are not such
/// fixed points reads back with those vectors changed in the last bits (≤ 1e-15).
///
/// An observation whose target index lies beyond the target list is written with the
/// id `"#k"` (k its 0-based index), which the reader refuses.
pub fn write_dataset(dataset: &CalibrationDataset) -> String {
    let file = from_core(dataset);
    serde_json::to_string_pretty(&file).unwrap_or_default()
}

/// [`write_dataset`] to a file.
///
/// # Errors
/// [`IoError::File`] when the file cannot be written.
pub fn write_dataset_file(
    dataset: &CalibrationDataset,
    path: &std::path::Path,
) -> Result<(), IoError> {
    super::write_text(path, &write_dataset(dataset))
}

fn from_core(d: &CalibrationDataset) -> DatasetFile {
    let arr3 = |v: &Vector3<f64>| [v.x, v.y, v.z];
    let planes = d
        .transmitter
        .fan_planes()
        .iter()
        .map(|p| PlaneFile {
            normal: arr3(p.normal()),
            offset: p.offset(),
            fan: arr3(p.fan()),
        })
        .collect();
    let targets = d
        .targets
        .iter()
        .map(|t| TargetFile {
            id: t.id.clone(),
            position: arr3(t.position.coords()),
        })
        .collect();
    let postures = d
        .postures
        .iter()
        .map(|p| PostureFile {
            observations: p
                .observations
                .iter()
                .map(|o| ObservationFile {
                    target: d
                        .targets
                        .get(o.target)
                        .map(|t| t.id.clone())
                        .unwrap_or_else(|| format!("#{}", o.target)),
                    angles: o.angles,
                })
                .collect(),
            inclinometer: [p.inclinometer.alpha, p.inclinometer.beta],
        })
        .collect();
    DatasetFile {
        transmitter: TransmitterFile { planes },
        targets,
        postures,
        mechanical_adjustment: d.mechanical_adjustment.map(|r| [r.alpha, r.beta]),
        noise: Some(NoiseFile {
            scan_angle: Some(d.noise.scan_angle),
            inclinometer: Some(d.noise.inclinometer),
            mechanical_adjustment: Some(d.noise.mechanical_adjustment),
            target: Some(d.noise.target),
            horizontal_frame: (d.noise.horizontal_frame > 0.0).then_some(d.noise.horizontal_frame),
        }),
    }
}

/// Within 1e-9 of unit length: the nearest vector (a few ulps away at most) whose
/// computed norm is exactly 1.0, so that [`FanPlane::new_indexed`]'s normalisation
/// leaves it unchanged and a written dataset reads back bit for bit. Other vectors are
/// returned as given (the plane then refuses them, naming their length).
fn unit_fixed_point(v: Vector3<f64>) -> Vector3<f64> {
    let n = v.norm();
    if n.is_nan() || (n - 1.0).abs() > 1e-9 {
        return v;
    }
    let mut w = v;
    for _ in 0..4 {
        let n = w.norm();
        if n == 1.0 {
            return w;
        }
        w /= n;
    }
    // Nudge the components, largest first, by a few ulps of magnitude.
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| w[b].abs().total_cmp(&w[a].abs()));
    for k in 1..=8u64 {
        for &i in &order {
            if w[i] == 0.0 {
                continue;
            }
            for bits in [
                w[i].to_bits().wrapping_add(k),
                w[i].to_bits().wrapping_sub(k),
            ] {
                let mut t = w;
                t[i] = f64::from_bits(bits);
                if t.norm() == 1.0 {
                    return t;
                }
            }
        }
    }
    w
}

fn reading_check(item: &str, r: [f64; 2]) -> Result<TiltReading, IoError> {
    let reading = TiltReading::new(r[0], r[1]);
    Inclinometer::default()
        .validate(&reading)
        .map_err(|e| IoError::invalid(item, e.to_string()))?;
    Ok(reading)
}

fn to_core(f: DatasetFile) -> Result<CalibrationDataset, IoError> {
    // Transmitter.
    if f.transmitter.planes.len() != 2 {
        return Err(IoError::invalid(
            "transmitter",
            format!(
                "{} planes given, exactly 2 needed",
                f.transmitter.planes.len()
            ),
        ));
    }
    let mut planes = Vec::with_capacity(2);
    for (i, p) in f.transmitter.planes.iter().enumerate() {
        let item = format!("transmitter plane {}", i + 1);
        let plane = FanPlane::new_indexed(
            i,
            unit_fixed_point(Vector3::from(p.normal)),
            p.offset,
            unit_fixed_point(Vector3::from(p.fan)),
        )
        .map_err(|e| match e {
            SensorError::InvalidPlane { reason, .. } => IoError::invalid(&item, reason),
            other => IoError::invalid(&item, other.to_string()),
        })?;
        planes.push(plane);
    }
    let transmitter = FanTransmitter::new([planes[0], planes[1]]);

    // Targets.
    let mut index: HashMap<&str, usize> = HashMap::with_capacity(f.targets.len());
    let mut targets = Vec::with_capacity(f.targets.len());
    for (k, t) in f.targets.iter().enumerate() {
        if t.id.is_empty() {
            return Err(IoError::invalid(format!("target {}", k + 1), "empty id"));
        }
        if let Some(&first) = index.get(t.id.as_str()) {
            return Err(IoError::invalid(
                format!("target {}", k + 1),
                format!("duplicate id \"{}\" (also target {})", t.id, first + 1),
            ));
        }
        if t.position.iter().any(|x| !x.is_finite()) {
            return Err(IoError::invalid(
                format!("target \"{}\"", t.id),
                "position is not finite",
            ));
        }
        index.insert(&t.id, k);
        targets.push(Target {
            id: t.id.clone(),
            position: Point::from_nalgebra(Vector3::from(t.position)),
        });
    }

    // Postures.
    let mut postures = Vec::with_capacity(f.postures.len());
    for (n, p) in f.postures.iter().enumerate() {
        let mut seen: HashMap<usize, usize> = HashMap::with_capacity(p.observations.len());
        let mut observations = Vec::with_capacity(p.observations.len());
        for (k, o) in p.observations.iter().enumerate() {
            let item = format!("posture {}, observation {}", n + 1, k + 1);
            let Some(&target) = index.get(o.target.as_str()) else {
                return Err(IoError::invalid(
                    item,
                    format!("unknown target \"{}\"", o.target),
                ));
            };
            if let Some(&first) = seen.get(&target) {
                return Err(IoError::invalid(
                    item,
                    format!(
                        "target \"{}\" already observed (observation {})",
                        o.target,
                        first + 1
                    ),
                ));
            }
            seen.insert(target, k);
            for (m, a) in o.angles.iter().enumerate() {
                if let Some(a) = a {
                    if !(a.is_finite() && *a >= 0.0 && *a < TAU) {
                        return Err(IoError::invalid(
                            item,
                            format!("angle of fan {} is {a} rad, outside [0, 2π)", m + 1),
                        ));
                    }
                }
            }
            observations.push(Observation {
                target,
                angles: o.angles,
            });
        }
        let inclinometer = reading_check(&format!("posture {}", n + 1), p.inclinometer)?;
        postures.push(Posture {
            observations,
            inclinometer,
        });
    }

    let mechanical_adjustment = match f.mechanical_adjustment {
        None => None,
        Some(r) => Some(reading_check("mechanical_adjustment", r)?),
    };

    let mut noise = NoiseModel::default();
    if let Some(nf) = f.noise {
        for (name, given, slot) in [
            ("noise.scan_angle", nf.scan_angle, &mut noise.scan_angle),
            (
                "noise.inclinometer",
                nf.inclinometer,
                &mut noise.inclinometer,
            ),
            (
                "noise.mechanical_adjustment",
                nf.mechanical_adjustment,
                &mut noise.mechanical_adjustment,
            ),
            ("noise.target", nf.target, &mut noise.target),
            (
                "noise.horizontal_frame",
                nf.horizontal_frame,
                &mut noise.horizontal_frame,
            ),
        ] {
            if let Some(v) = given {
                if !(v.is_finite() && v >= 0.0) {
                    return Err(IoError::invalid(
                        name,
                        format!("{v} is not a non-negative finite σ"),
                    ));
                }
                *slot = v;
            }
        }
    }

    Ok(CalibrationDataset {
        transmitter,
        targets,
        postures,
        mechanical_adjustment,
        noise,
    })
}

/// Finds the item that made the typed deserialisation fail, by deserialising the
/// parts one by one.
fn locate(v: &Value, whole: &serde_json::Error) -> IoError {
    let Some(obj) = v.as_object() else {
        return IoError::invalid("dataset", "expected a JSON object");
    };
    for key in ["transmitter", "targets", "postures"] {
        if !obj.contains_key(key) {
            return IoError::invalid("dataset", format!("missing key \"{key}\""));
        }
    }
    // Transmitter.
    let tx = &obj["transmitter"];
    match tx.as_object().and_then(|o| o.get("planes")) {
        None if !tx.is_object() => {
            return IoError::invalid("transmitter", "expected an object");
        }
        None => return IoError::invalid("transmitter", "missing key \"planes\""),
        Some(planes) => match planes.as_array() {
            None => return IoError::invalid("transmitter planes", "expected an array"),
            Some(a) => {
                for (i, p) in a.iter().enumerate() {
                    if let Err(e) = PlaneFile::deserialize(p) {
                        return IoError::serde(format!("transmitter plane {}", i + 1), &e);
                    }
                }
            }
        },
    }
    // Targets.
    match obj["targets"].as_array() {
        None => return IoError::invalid("targets", "expected an array"),
        Some(a) => {
            for (k, t) in a.iter().enumerate() {
                if let Err(e) = TargetFile::deserialize(t) {
                    let item = match t.get("id").and_then(Value::as_str) {
                        Some(id) => format!("target \"{id}\""),
                        None => format!("target {}", k + 1),
                    };
                    // A NaN or infinity written by a careless writer comes out as null.
                    let has_null = t
                        .get("position")
                        .and_then(Value::as_array)
                        .is_some_and(|a| a.iter().any(Value::is_null));
                    if has_null {
                        return IoError::invalid(item, "position is not finite (null)");
                    }
                    return IoError::serde(item, &e);
                }
            }
        }
    }
    // Postures.
    match obj["postures"].as_array() {
        None => return IoError::invalid("postures", "expected an array"),
        Some(a) => {
            for (n, p) in a.iter().enumerate() {
                let item = format!("posture {}", n + 1);
                let Some(po) = p.as_object() else {
                    return IoError::invalid(item, "expected an object");
                };
                match po.get("observations") {
                    None => return IoError::invalid(item, "missing key \"observations\""),
                    Some(obs) => match obs.as_array() {
                        None => {
                            return IoError::invalid(
                                format!("{item}, observations"),
                                "expected an array",
                            )
                        }
                        Some(obs) => {
                            for (k, o) in obs.iter().enumerate() {
                                if let Err(e) = ObservationFile::deserialize(o) {
                                    return IoError::serde(
                                        format!("{item}, observation {}", k + 1),
                                        &e,
                                    );
                                }
                            }
                        }
                    },
                }
                match po.get("inclinometer") {
                    None => return IoError::invalid(item, "missing key \"inclinometer\""),
                    Some(r) => {
                        if let Err(e) = <[f64; 2]>::deserialize(r) {
                            return IoError::serde(format!("{item}, inclinometer"), &e);
                        }
                    }
                }
            }
        }
    }
    if let Some(m) = obj.get("mechanical_adjustment") {
        if let Err(e) = <Option<[f64; 2]>>::deserialize(m) {
            return IoError::serde("mechanical_adjustment", &e);
        }
    }
    if let Some(nv) = obj.get("noise") {
        if let Err(e) = <Option<NoiseFile>>::deserialize(nv) {
            return IoError::serde("noise", &e);
        }
    }
    IoError::serde("dataset", whole)
}
