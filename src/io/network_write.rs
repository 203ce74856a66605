//! The writer of network files ([`doc::formats`](crate::doc::formats), "wmps orient
//! NETWORK"; the format in the [module docs](super#network-files)) and of the truth of
//! a simulated network.
//!
//! A [`NetworkProblem`] holds its transmitters as `dyn SweepModel` and its tilt
//! readings as up vectors, so the writer recovers the file's form:
//! - a transmitter whose model is flat fans ([`SweepModel::flat_fans`]) is written as
//!   its `"planes"`; any other model needs its file form given
//!   ([`NetworkFileExtras::models`]: a [`TransmitterModel`], e.g. `"lighthouse-v2"`
//!   with its `"sweeps"`), else the writer refuses it by name;
//! - a tilt observation is written as the inclinometer reading `[α, β]` of its up
//!   vector ([`TiltSensorModel::reading_from_up`]) under the default
//!   `"tilt_sensor"`, with `noise.inclinometer` the σ its covariance was made with
//!   (the covariance must be an inclinometer's, `σ² J Jᵀ`, one σ for every
//!   transmitter); `R_TS_sigma` from a diagonal `R_TS` covariance;
//! - `noise.scan_angle` is the problem's σ, or the models' common σ (written always, so
//!   the file is read back with the same σ; models of different σ are refused).
//!
//! With probes ([`NetworkFileExtras::probes`], the format's `"probes"`), a scale bar
//! whose two ends belong to one probe is not written: the rigid probe fixes that
//! distance. The reader refuses `"probes"` until rigid probes land in it, so
//! `wmps simulate --network lighthouse-deck` writes the deck as bars by default.

// `!(x > 0.0)` rejects NaN as well as non-positive values: on purpose.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::{rows, write_text, IoError};
use crate::orient::{Datum, NetworkProblem};
use crate::sensors::{Inclinometer, SweepModel, TiltSensorModel, TransmitterModel};
use crate::sim::network::NetworkTruth;
use nalgebra::Vector3;
use serde::Serialize;
use serde_json::{json, Map, Value};
use std::collections::HashMap;
use std::path::Path;

/// A rigid probe as the network format's `"probes"` entry: its receivers (points of
/// the network) and their offsets in the probe's frame.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct ProbeEntry {
    /// The ids of its receivers.
    pub points: Vec<String>,
    /// Their offsets in the probe's frame (m), one per point.
    pub offsets: Vec<Vector3<f64>>,
}

impl ProbeEntry {
    /// A probe of these points at these offsets.
    pub fn new(points: Vec<String>, offsets: Vec<Vector3<f64>>) -> Self {
        Self { points, offsets }
    }
}

/// What a [`NetworkProblem`] does not carry but a network file can: the file form of
/// models other than flat fans, and rigid probes.
#[derive(Debug, Clone, Default, PartialEq)]
#[non_exhaustive]
pub struct NetworkFileExtras {
    /// Per transmitter (in the problem's order; shorter: the rest `None`), the model to
    /// write in place of the problem's flat fans. Its scan angles must be the problem
    /// model's (the writer does not check them).
    pub models: Vec<Option<TransmitterModel>>,
    /// Rigid probes, written under `"probes"`.
    pub probes: Vec<ProbeEntry>,
}

fn arr3(v: &Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

fn model_json(m: &TransmitterModel) -> Value {
    match m {
        TransmitterModel::LighthouseV2(lh) => json!({
            "model": "lighthouse-v2",
            "sweeps": lh.sweeps().iter().map(|s| json!({
                "tilt": s.tilt, "phase": s.phase, "gibphase": s.gibphase, "gibmag": s.gibmag,
                "curve": s.curve, "ogeephase": s.ogeephase, "ogeemag": s.ogeemag,
            })).collect::<Vec<_>>(),
        }),
        other => planes_json(other).unwrap_or(Value::Null),
    }
}

fn planes_json(m: &dyn SweepModel) -> Option<Value> {
    let fans = m.flat_fans()?;
    Some(json!({
        "planes": fans.iter().map(|p| json!({
            "normal": arr3(p.normal()), "offset": p.offset(), "fan": arr3(p.fan()),
        })).collect::<Vec<_>>(),
    }))
}

/// The network file of a problem whose models are flat fans (see
/// [`write_network_with`] for others and for probes).
///
/// # Errors
/// As [`write_network_with`].
pub fn write_network(problem: &NetworkProblem) -> Result<String, IoError> {
    write_network_with(problem, &NetworkFileExtras::default())
}

/// The network file of a problem, in the documented format (module docs), read back by
/// [`read_network`](super::read_network) to the same problem (same ids, angles, σ,
/// bars, control, datum; tilt readings and their covariance to round-off).
///
/// # Errors
/// [`IoError::Invalid`] naming the item: a model without a file form; scan-angle σ
/// that differ between transmitters (the format has one); a tilt covariance that is not
/// an inclinometer's or σ that differ; an `R_TS` covariance that is not diagonal; a
/// probe whose points and offsets differ in number; a non-finite number.
pub fn write_network_with(
    problem: &NetworkProblem,
    extras: &NetworkFileExtras,
) -> Result<String, IoError> {
    problem.validate().map_err(|e| {
        let msg = e.to_string();
        IoError::invalid("network", msg.strip_prefix("orient: ").unwrap_or(&msg))
    })?;
    let mut top = Map::new();
    // Transmitters.
    let mut txs = Vec::new();
    let mut sigma_common: Option<f64> = problem.scan_angle_sigma;
    let mut inc_sigma: Option<f64> = None;
    let unit = Inclinometer {
        sigma: 1.0,
        ..Inclinometer::default()
    };
    let wide = Inclinometer {
        range: 80f64.to_radians(),
        sigma: 1.0,
    };
    for (j, t) in problem.transmitters.iter().enumerate() {
        let item = format!("transmitter {}", t.id);
        let given = extras.models.get(j).and_then(Option::as_ref);
        let model = match given {
            Some(m) => model_json(m),
            None => planes_json(t.model.as_ref()).ok_or_else(|| {
                IoError::invalid(
                    &item,
                    "its model is not flat fans and no file form was given \
                     (NetworkFileExtras::models)",
                )
            })?,
        };
        if problem.scan_angle_sigma.is_none() {
            let s = t.model.scan_angle_sigma();
            match sigma_common {
                None => sigma_common = Some(s),
                Some(c) if c == s => {}
                Some(c) => {
                    return Err(IoError::invalid(
                        &item,
                        format!(
                            "its scan-angle σ {s} differs from another transmitter's {c}: \
                             the format has one noise.scan_angle"
                        ),
                    ))
                }
            }
        }
        let mut o = Map::new();
        o.insert("id".into(), json!(t.id));
        o.insert("transmitter".into(), model);
        if let Some(obs) = &t.tilt {
            let titem = format!("{item}, tilt");
            let n = obs.up.norm();
            if !(n > 0.0) || !n.is_finite() {
                return Err(IoError::invalid(
                    &titem,
                    "the up vector is not a finite non-zero vector",
                ));
            }
            let u = obs.up / n;
            let reading = wide
                .reading_from_up(&u)
                .map_err(|e| IoError::invalid(&titem, e.to_string()))?;
            let c1 = unit
                .up_vector(&reading)
                .or_else(|_| wide.up_vector(&reading))
                .map_err(|e| IoError::invalid(&titem, e.to_string()))?
                .covariance;
            let s2 = obs.covariance.trace() / c1.trace();
            let dev =
                (obs.covariance - c1 * s2).norm() / obs.covariance.norm().max(f64::MIN_POSITIVE);
            if !(s2 > 0.0 && s2.is_finite() && dev < 1e-6) {
                return Err(IoError::invalid(
                    &titem,
                    "its covariance is not an inclinometer's (σ² J Jᵀ): only inclinometer readings can be written",
                ));
            }
            let s = s2.sqrt();
            match inc_sigma {
                None => inc_sigma = Some(s),
                Some(c) if ((c - s) / c).abs() < 1e-9 => {}
                Some(c) => {
                    return Err(IoError::invalid(
                        &titem,
                        format!(
                            "its inclinometer σ {s} differs from another's {c}: the format has one noise.inclinometer"
                        ),
                    ))
                }
            }
            o.insert("tilt".into(), json!([reading.alpha, reading.beta]));
            o.insert("R_TS".into(), json!(rows(&obs.r_ts)));
            if let Some(c) = obs.r_ts_covariance {
                let off = (0..3)
                    .flat_map(|a| (0..3).filter(move |b| *b != a).map(move |b| (a, b)))
                    .any(|(a, b)| c[(a, b)] != 0.0);
                if off || (0..3).any(|a| !(c[(a, a)] > 0.0)) {
                    return Err(IoError::invalid(
                        format!("{item}, R_TS covariance"),
                        "only a diagonal, positive covariance can be written (R_TS_sigma)",
                    ));
                }
                o.insert(
                    "R_TS_sigma".into(),
                    json!({ "roll": c[(0, 0)].sqrt(), "pitch": c[(1, 1)].sqrt(), "yaw": c[(2, 2)].sqrt() }),
                );
            }
        }
        txs.push(Value::Object(o));
    }
    top.insert("transmitters".into(), Value::Array(txs));
    // Points.
    let points: Vec<Value> = problem
        .points
        .iter()
        .map(|p| {
            json!({
                "id": p.id,
                "observations": p.observations.iter().map(|o| json!({
                    "transmitter": o.transmitter, "angles": o.angles,
                })).collect::<Vec<_>>(),
            })
        })
        .collect();
    top.insert("points".into(), Value::Array(points));
    // Probes, and the bars they make redundant.
    let mut probe_of: HashMap<&str, usize> = HashMap::new();
    let mut probes = Vec::new();
    for (i, p) in extras.probes.iter().enumerate() {
        if p.points.len() != p.offsets.len() {
            return Err(IoError::invalid(
                format!("probe {}", i + 1),
                format!("{} points but {} offsets", p.points.len(), p.offsets.len()),
            ));
        }
        for id in &p.points {
            probe_of.insert(id.as_str(), i);
        }
        probes.push(json!({
            "points": p.points,
            "offsets": p.offsets.iter().map(arr3).collect::<Vec<_>>(),
        }));
    }
    let bars: Vec<Value> = problem
        .scale_bars
        .iter()
        .filter(|b| {
            match (
                probe_of.get(b.ends[0].as_str()),
                probe_of.get(b.ends[1].as_str()),
            ) {
                (Some(a), Some(c)) => a != c,
                _ => true,
            }
        })
        .map(|b| json!({ "ends": b.ends, "length": b.length, "sigma": b.sigma }))
        .collect();
    if !bars.is_empty() {
        top.insert("scale_bars".into(), Value::Array(bars));
    }
    if !probes.is_empty() {
        top.insert("probes".into(), Value::Array(probes));
    }
    if !problem.control.is_empty() {
        let c: Vec<Value> = problem
            .control
            .iter()
            .map(|c| json!({ "point": c.point, "position": arr3(&c.position), "sigma": c.sigma }))
            .collect();
        top.insert("control".into(), Value::Array(c));
    }
    let datum = match &problem.datum {
        Datum::Control => json!({ "kind": "control" }),
        Datum::Transmitter { id } => json!({ "kind": "transmitter", "id": id }),
        Datum::Free => json!({ "kind": "free" }),
        #[allow(unreachable_patterns)]
        other => {
            return Err(IoError::invalid(
                "datum",
                format!("{other:?} has no file form"),
            ))
        }
    };
    top.insert("datum".into(), datum);
    let mut noise = Map::new();
    if let Some(s) = sigma_common {
        noise.insert("scan_angle".into(), json!(s));
    }
    if let Some(s) = inc_sigma {
        noise.insert("inclinometer".into(), json!(s));
    }
    if !noise.is_empty() {
        top.insert("noise".into(), Value::Object(noise));
    }
    finish("network", Value::Object(top))
}

/// Pretty JSON (the numbers were checked before: serde_json turns a NaN into `null`).
fn finish(what: &str, v: Value) -> Result<String, IoError> {
    fn finite(v: &Value) -> bool {
        match v {
            Value::Number(n) => n.as_f64().is_some_and(f64::is_finite),
            Value::Array(a) => a.iter().all(finite),
            Value::Object(o) => o.values().all(finite),
            _ => true,
        }
    }
    if !finite(&v) {
        return Err(IoError::invalid(what, "a number is not finite"));
    }
    let mut s =
        serde_json::to_string_pretty(&v).map_err(|e| IoError::invalid(what, e.to_string()))?;
    s.push('\n');
    Ok(s)
}

/// [`write_network_with`] to a file, atomically (written completely or not at all).
///
/// # Errors
/// As [`write_network_with`]; [`IoError::File`] when it cannot be written.
pub fn write_network_file(
    path: &Path,
    problem: &NetworkProblem,
    extras: &NetworkFileExtras,
) -> Result<(), IoError> {
    write_text(path, &write_network_with(problem, extras)?)
}

#[derive(Serialize)]
struct TruthTx<'a> {
    id: &'a str,
    rotation: [[f64; 3]; 3],
    translation: [f64; 3],
    centre: [f64; 3],
}

#[derive(Serialize)]
struct TruthPoint<'a> {
    id: &'a str,
    position: [f64; 3],
}

/// The truth of a simulated network as JSON ([`doc::formats`](crate::doc::formats),
/// "wmps simulate"):
///
/// ```text
/// { "frame": "transmitter T1: …",          // how H relates to the simulation's world
///   "transmitters": [ { "id": "T1", "rotation": R_HT (rows), "translation": t_HT,
///                       "centre": −R_HTᵀ t_HT }, … ],
///   "points": [ { "id": "B001a", "position": [x, y, z] }, … ] }   // in H, m
/// ```
///
/// # Errors
/// [`IoError::Invalid`] for a non-finite number.
pub fn write_network_truth(truth: &NetworkTruth) -> Result<String, IoError> {
    let txs: Vec<TruthTx<'_>> = truth
        .ids
        .iter()
        .zip(&truth.poses)
        .enumerate()
        .map(|(j, (id, p))| TruthTx {
            id,
            rotation: rows(&p.rotation),
            translation: arr3(&p.translation),
            centre: arr3(&truth.centre(j)),
        })
        .collect();
    let pts: Vec<TruthPoint<'_>> = truth
        .point_ids
        .iter()
        .zip(&truth.points)
        .map(|(id, p)| TruthPoint {
            id,
            position: arr3(p),
        })
        .collect();
    let v = json!({ "frame": truth.frame, "transmitters": txs, "points": pts });
    finish("network truth", v)
}
