//! The input of a network orientation and its validation (named items, no panics).

// `!(x > 0.0)` rejects NaN as well as non-positive values: on purpose throughout.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::OrientError;
use crate::frames::{Rotation, I, T};
use crate::sensors::{SensorError, SweepModel, TiltSensorModel};
use nalgebra::{Matrix2, Matrix3, Matrix3x2, Vector3};
use std::collections::HashMap;
use std::f64::consts::TAU;

/// One transmitter of the network: its id, its sweep model and, optionally, the up
/// vector its tilt sensor reads now.
pub struct NetworkTransmitter {
    /// Its name ("T1"), unique in the network.
    pub id: String,
    /// The sweep model (any [`SweepModel`]: fan-plane transmitter, Lighthouse v2, …).
    pub model: Box<dyn SweepModel>,
    /// The tilt-sensor reading through its calibrated `R_TS`, if the transmitter has one.
    pub tilt: Option<TiltObservation>,
}

impl NetworkTransmitter {
    /// A transmitter without a tilt sensor.
    pub fn new(id: impl Into<String>, model: impl SweepModel + 'static) -> Self {
        Self {
            id: id.into(),
            model: Box::new(model),
            tilt: None,
        }
    }

    /// The same transmitter with a tilt reading.
    pub fn with_tilt(mut self, tilt: TiltObservation) -> Self {
        self.tilt = Some(tilt);
        self
    }
}

impl std::fmt::Debug for NetworkTransmitter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NetworkTransmitter")
            .field("id", &self.id)
            .field("fans", &self.model.fan_count())
            .field("tilt", &self.tilt)
            .finish()
    }
}

/// A tilt-sensor reading of a transmitter as a weighted observation of its attitude:
/// `u_S = R_TS R_HT e_z` ([`doc::model`, "Network orientation"](crate::doc::model#network-orientation)), with the covariance of `u_S`
/// and, optionally, of the calibrated `R_TS`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TiltObservation {
    /// `u_S`, the up vector in the sensor frame (made unit on use).
    pub up: Vector3<f64>,
    /// Its 3×3 covariance (rank 2, orthogonal to `u_S`, as
    /// [`UpVector`](crate::sensors::UpVector) gives it).
    pub covariance: Matrix3<f64>,
    /// The calibrated rotation `R_TS` (transmitter → sensor; the crate's `R_TI`).
    pub r_ts: Rotation<T, I>,
    /// Covariance of `R_TS` as a left perturbation `R_TS ← exp([φ]×) R_TS` (φ in S,
    /// rad²); `None` takes `R_TS` as exact. It adds `[u_S]× Σ_φ [u_S]×ᵀ` to the
    /// covariance of `u_S`.
    pub r_ts_covariance: Option<Matrix3<f64>>,
}

impl TiltObservation {
    /// From a reading of any [`TiltSensorModel`] (its up vector and covariance).
    ///
    /// # Errors
    /// The sensor's error for a reading it refuses (out of range, faulty, not finite).
    pub fn from_reading<S: TiltSensorModel>(
        sensor: &S,
        reading: &S::Reading,
        r_ts: Rotation<T, I>,
    ) -> Result<Self, SensorError> {
        let u = sensor.up_vector(reading)?;
        Ok(Self {
            up: u.direction,
            covariance: u.covariance,
            r_ts,
            r_ts_covariance: None,
        })
    }
}

/// What one transmitter saw of one point: the scan angle of each fan in fan order
/// (radians in `[0, 2π)`, `None` where that fan missed it).
#[derive(Debug, Clone, PartialEq)]
pub struct PointObservation {
    /// The transmitter's id.
    pub transmitter: String,
    /// One entry per fan, in fan order (shorter than the fan count: the rest missed).
    pub angles: Vec<Option<f64>>,
}

/// A point of the network (a receiver position the probe visited), with what every
/// transmitter saw of it.
#[derive(Debug, Clone, PartialEq)]
pub struct NetworkPoint {
    /// Its name ("K0001"), unique in the network.
    pub id: String,
    /// One per transmitter that saw it (a transmitter at most once).
    pub observations: Vec<PointObservation>,
}

/// A measured distance between two points: `‖p_a − p_b‖ = length ± sigma`.
#[derive(Debug, Clone, PartialEq)]
pub struct ScaleBar {
    /// The ids of its two ends (two different points).
    pub ends: [String; 2],
    /// Its length, metres (positive).
    pub length: f64,
    /// 1σ of the length, metres (positive).
    pub sigma: f64,
}

/// A rigid probe at one place (one pose): receivers at known offsets in the probe's
/// frame P, `p_H,k = R_HP o_k + t_HP` (a Crazyflie Lighthouse deck: four receivers).
/// Its pose (six unknowns) replaces its points' `3n` coordinates in the adjustment;
/// its offsets give the scale like a scale bar.
#[derive(Debug, Clone, PartialEq)]
pub struct Probe {
    /// The ids of its receivers' points (at least three, not on a line; a point in at
    /// most one probe).
    pub points: Vec<String>,
    /// The receivers' offsets in P, metres, one per point in the same order.
    pub offsets: Vec<Vector3<f64>>,
}

/// A point of known coordinates in H, per axis: an axis with `None` is free (e.g. a
/// height-only point: `[None, None, Some(σ)]`).
#[derive(Debug, Clone, PartialEq)]
pub struct ControlPoint {
    /// The id of the network point.
    pub point: String,
    /// Its coordinates in H, metres.
    pub position: Vector3<f64>,
    /// 1σ per axis, metres (positive), `None` for a free axis.
    pub sigma: [Option<f64>; 3],
}

/// How the frame H (and with it the 7 — with tilt sensors 4 — free degrees of freedom
/// of a network: translation, rotation, scale) is fixed; see the module docs of
/// [`orient`](super) for exactly how each is imposed.
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum Datum {
    /// H is the frame of the control points (weighted observations); they must fix
    /// translation, rotation and scale (with tilt sensors: translation, heading and
    /// scale, and the control frame must then have z up).
    Control,
    /// H is the frame of this transmitter (without tilt sensors: `R_HT = I`, `t_HT = 0`
    /// held); with tilt sensors, z_H is up, the origin the transmitter's centre and
    /// x_H the horizontal direction of its x_T. The scale comes from scale bars.
    Transmitter {
        /// The transmitter's id.
        id: String,
    },
    /// A free network: inner constraints (minimum trace of the transmitter poses'
    /// covariance, relative to the start). The scale comes from scale bars.
    Free,
}

/// A network to orient (bundle adjustment): transmitters, points with their scan
/// angles, scale bars, control points, the datum and the scan-angle noise.
#[derive(Debug)]
pub struct NetworkProblem {
    /// The transmitters (at least two).
    pub transmitters: Vec<NetworkTransmitter>,
    /// The points.
    pub points: Vec<NetworkPoint>,
    /// Scale bars (lengths between points).
    pub scale_bars: Vec<ScaleBar>,
    /// Control points.
    pub control: Vec<ControlPoint>,
    /// Rigid probes (each one pose with its receivers at known offsets).
    pub probes: Vec<Probe>,
    /// The datum.
    pub datum: Datum,
    /// 1σ of a scan angle, radians, for every transmitter; `None` takes each model's
    /// own [`scan_angle_sigma`](SweepModel::scan_angle_sigma).
    pub scan_angle_sigma: Option<f64>,
}

impl NetworkProblem {
    /// An empty problem with the given datum (fill the vectors).
    pub fn new(datum: Datum) -> Self {
        Self {
            transmitters: Vec::new(),
            points: Vec::new(),
            scale_bars: Vec::new(),
            control: Vec::new(),
            probes: Vec::new(),
            datum,
            scan_angle_sigma: None,
        }
    }

    /// Checks the problem; `Err` names the first bad item and the reason.
    ///
    /// # Errors
    /// See [`OrientError`].
    pub fn validate(&self) -> Result<(), OrientError> {
        Net::new(self).map(|_| ())
    }
}

/// A validated tilt observation, projected on the plane orthogonal to `u_S`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct TiltW {
    /// `u_S` observed (unit).
    pub up: Vector3<f64>,
    /// `R_TS`.
    pub r_ts: Matrix3<f64>,
    /// `L⁻¹ Bᵀ` (2×3): the whitened projection (`B` an orthonormal basis of the plane
    /// orthogonal to `u_S`, `L Lᵀ = Bᵀ C B`).
    pub white: nalgebra::Matrix2x3<f64>,
}

/// One scan angle.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Ang {
    pub tx: usize,
    pub pt: usize,
    pub fan: usize,
    pub theta: f64,
    pub sigma: f64,
}

/// A validated scale bar.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Bar {
    pub a: usize,
    pub b: usize,
    pub length: f64,
    pub sigma: f64,
}

/// One controlled axis.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Ctrl {
    pub pt: usize,
    pub axis: usize,
    pub value: f64,
    pub sigma: f64,
}

/// A validated probe.
#[derive(Debug, Clone)]
pub(crate) struct ProbeIx {
    pub points: Vec<usize>,
    pub offsets: Vec<Vector3<f64>>,
}

/// Points coupled by scale bars or probes are eliminated together. The group's
/// parameters: its free points (3 each) and its probes' poses (6 each), at the offsets
/// in [`Net::slot`] (a probe point's slot is its probe's offset).
#[derive(Debug, Clone, Default)]
pub(crate) struct Group {
    pub points: Vec<usize>,
    pub probes: Vec<usize>,
    /// The number of parameters.
    pub dim: usize,
    pub angles: Vec<usize>,
    pub bars: Vec<usize>,
    pub ctrl: Vec<usize>,
}

/// The validated datum.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum DatumIx {
    Control,
    Transmitter(usize),
    Free,
}

/// The validated, indexed network.
pub(crate) struct Net<'a> {
    pub models: Vec<&'a dyn SweepModel>,
    pub tilt: Vec<Option<TiltW>>,
    pub tx_ids: Vec<&'a str>,
    pub pt_ids: Vec<&'a str>,
    pub angles: Vec<Ang>,
    pub bars: Vec<Bar>,
    pub ctrl: Vec<Ctrl>,
    pub groups: Vec<Group>,
    /// (group, parameter offset in the group) of every point.
    pub slot: Vec<(usize, usize)>,
    /// The probes.
    pub probes: Vec<ProbeIx>,
    /// The probe of every point (`None`: a free point).
    pub probe_of: Vec<Option<usize>>,
    pub datum: DatumIx,
    pub has_tilt: bool,
}

fn finite3(v: &Vector3<f64>) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn tilt_weights(id: &str, t: &TiltObservation) -> Result<TiltW, OrientError> {
    let item = || format!("tilt reading of transmitter {id}");
    if !finite3(&t.up) || t.covariance.iter().any(|x| !x.is_finite()) {
        return Err(OrientError::NonFinite { item: item() });
    }
    let n = t.up.norm();
    if !(n > 0.5 && n < 1.5) {
        return Err(OrientError::Invalid {
            item: item(),
            reason: format!("the up vector has length {n}, not 1"),
        });
    }
    let u = t.up / n;
    let mut c = t.covariance;
    if let Some(s) = t.r_ts_covariance {
        if s.iter().any(|x| !x.is_finite()) {
            return Err(OrientError::NonFinite {
                item: format!("R_TS covariance of transmitter {id}"),
            });
        }
        let k = crate::frames::skew(&u);
        c += k * s * k.transpose();
    }
    // An orthonormal basis of the plane orthogonal to u.
    let a = if u.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let b1 = (a - u * u.dot(&a)).normalize();
    let b2 = u.cross(&b1);
    let b = Matrix3x2::from_columns(&[b1, b2]);
    let c2: Matrix2<f64> = b.transpose() * c * b;
    let c2 = (c2 + c2.transpose()) * 0.5;
    let l = c2.cholesky().ok_or_else(|| OrientError::Invalid {
        item: item(),
        reason: "its covariance is not positive definite on the plane orthogonal to u_S".into(),
    })?;
    let linv = l.l().try_inverse().ok_or_else(|| OrientError::Invalid {
        item: item(),
        reason: "its covariance cannot be inverted".into(),
    })?;
    let r_ts = *t.r_ts.matrix();
    if r_ts.iter().any(|x| !x.is_finite()) {
        return Err(OrientError::NonFinite {
            item: format!("R_TS of transmitter {id}"),
        });
    }
    Ok(TiltW {
        up: u,
        r_ts,
        white: linv * b.transpose(),
    })
}

impl<'a> Net<'a> {
    pub fn new(p: &'a NetworkProblem) -> Result<Self, OrientError> {
        if p.transmitters.is_empty() {
            return Err(OrientError::Empty {
                what: "transmitters",
            });
        }
        if p.points.is_empty() {
            return Err(OrientError::Empty { what: "points" });
        }
        if let Some(s) = p.scan_angle_sigma {
            if !(s > 0.0 && s.is_finite()) {
                return Err(OrientError::Invalid {
                    item: "scan-angle sigma".into(),
                    reason: format!("{s} is not a positive finite number"),
                });
            }
        }
        let mut tx_index: HashMap<&str, usize> = HashMap::new();
        let mut models = Vec::new();
        let mut tilt = Vec::new();
        let mut tx_ids = Vec::new();
        for (j, t) in p.transmitters.iter().enumerate() {
            if tx_index.insert(t.id.as_str(), j).is_some() {
                return Err(OrientError::DuplicateId {
                    kind: "transmitter",
                    id: t.id.clone(),
                });
            }
            if t.model.fan_count() == 0 {
                return Err(OrientError::Invalid {
                    item: format!("transmitter {}", t.id),
                    reason: "its model has no fan".into(),
                });
            }
            let s = p.scan_angle_sigma.unwrap_or(t.model.scan_angle_sigma());
            if !(s > 0.0 && s.is_finite()) {
                return Err(OrientError::Invalid {
                    item: format!("scan-angle sigma of transmitter {}", t.id),
                    reason: format!("{s} is not a positive finite number"),
                });
            }
            models.push(t.model.as_ref());
            tilt.push(match &t.tilt {
                Some(o) => Some(tilt_weights(&t.id, o)?),
                None => None,
            });
            tx_ids.push(t.id.as_str());
        }
        if p.transmitters.len() < 2 {
            return Err(OrientError::TooFewTransmitters {
                got: p.transmitters.len(),
            });
        }
        let mut pt_index: HashMap<&str, usize> = HashMap::new();
        let mut angles = Vec::new();
        let mut pt_ids = Vec::new();
        for (k, pt) in p.points.iter().enumerate() {
            if pt_index.insert(pt.id.as_str(), k).is_some() {
                return Err(OrientError::DuplicateId {
                    kind: "point",
                    id: pt.id.clone(),
                });
            }
            pt_ids.push(pt.id.as_str());
            let mut seen = vec![false; p.transmitters.len()];
            for o in &pt.observations {
                let j = *tx_index.get(o.transmitter.as_str()).ok_or_else(|| {
                    OrientError::UnknownId {
                        item: format!("observation of point {}", pt.id),
                        kind: "transmitter",
                        id: o.transmitter.clone(),
                    }
                })?;
                if std::mem::replace(&mut seen[j], true) {
                    return Err(OrientError::Invalid {
                        item: format!("point {}", pt.id),
                        reason: format!("transmitter {} observes it twice", o.transmitter),
                    });
                }
                let nf = models[j].fan_count();
                for (m, a) in o.angles.iter().enumerate() {
                    let Some(theta) = *a else { continue };
                    let item = || {
                        format!(
                            "scan angle of point {}, transmitter {}, fan {}",
                            pt.id,
                            o.transmitter,
                            m + 1
                        )
                    };
                    if m >= nf {
                        return Err(OrientError::Invalid {
                            item: item(),
                            reason: format!("the transmitter has {nf} fans"),
                        });
                    }
                    if !theta.is_finite() {
                        return Err(OrientError::NonFinite { item: item() });
                    }
                    if !(0.0..TAU).contains(&theta) {
                        return Err(OrientError::Invalid {
                            item: item(),
                            reason: format!("{theta} rad is outside [0, 2π)"),
                        });
                    }
                    let sigma = p.scan_angle_sigma.unwrap_or(models[j].scan_angle_sigma());
                    angles.push(Ang {
                        tx: j,
                        pt: k,
                        fan: m,
                        theta,
                        sigma,
                    });
                }
            }
        }
        let point = |item: String, id: &str| -> Result<usize, OrientError> {
            pt_index
                .get(id)
                .copied()
                .ok_or_else(|| OrientError::UnknownId {
                    item,
                    kind: "point",
                    id: id.to_string(),
                })
        };
        let mut bars = Vec::new();
        for (i, b) in p.scale_bars.iter().enumerate() {
            let item = || format!("scale bar {} ({}–{})", i + 1, b.ends[0], b.ends[1]);
            let a = point(item(), &b.ends[0])?;
            let c = point(item(), &b.ends[1])?;
            if a == c {
                return Err(OrientError::Invalid {
                    item: item(),
                    reason: "both ends are the same point".into(),
                });
            }
            if !b.length.is_finite() || !b.sigma.is_finite() {
                return Err(OrientError::NonFinite { item: item() });
            }
            if !(b.length > 0.0) || !(b.sigma > 0.0) {
                return Err(OrientError::Invalid {
                    item: item(),
                    reason: format!(
                        "length {} m and sigma {} m must be positive",
                        b.length, b.sigma
                    ),
                });
            }
            bars.push(Bar {
                a,
                b: c,
                length: b.length,
                sigma: b.sigma,
            });
        }
        let mut ctrl = Vec::new();
        let mut controlled = vec![0usize; p.points.len()];
        for c in &p.control {
            let item = || format!("control point {}", c.point);
            let k = point(item(), &c.point)?;
            if !finite3(&c.position) {
                return Err(OrientError::NonFinite { item: item() });
            }
            for axis in 0..3 {
                let Some(s) = c.sigma[axis] else { continue };
                if !(s > 0.0 && s.is_finite()) {
                    return Err(OrientError::Invalid {
                        item: format!("{}, axis {}", item(), ["x", "y", "z"][axis]),
                        reason: format!("sigma {s} m is not a positive finite number"),
                    });
                }
                controlled[k] += 1;
                ctrl.push(Ctrl {
                    pt: k,
                    axis,
                    value: c.position[axis],
                    sigma: s,
                });
            }
        }
        let mut probes: Vec<ProbeIx> = Vec::new();
        let mut probe_of: Vec<Option<usize>> = vec![None; p.points.len()];
        for (i, pr) in p.probes.iter().enumerate() {
            let item = || format!("probe {}", i + 1);
            if pr.points.len() != pr.offsets.len() {
                return Err(OrientError::Invalid {
                    item: item(),
                    reason: format!(
                        "{} points but {} offsets",
                        pr.points.len(),
                        pr.offsets.len()
                    ),
                });
            }
            if pr.points.len() < 3 {
                return Err(OrientError::Invalid {
                    item: item(),
                    reason: format!(
                        "{} receivers (at least three, not on a line, fix a pose)",
                        pr.points.len()
                    ),
                });
            }
            let mut pts = Vec::new();
            for (id, o) in pr.points.iter().zip(&pr.offsets) {
                let k = point(item(), id)?;
                if !finite3(o) {
                    return Err(OrientError::NonFinite {
                        item: format!("{}, offset of point {id}", item()),
                    });
                }
                if let Some(other) = probe_of[k] {
                    return Err(OrientError::Invalid {
                        item: item(),
                        reason: format!("point {id} is already a receiver of probe {}", other + 1),
                    });
                }
                probe_of[k] = Some(i);
                pts.push(k);
            }
            // Not on a line: the offsets' scatter has rank ≥ 2, relative to its size.
            let n = pr.offsets.len() as f64;
            let c: Vector3<f64> = pr.offsets.iter().sum::<Vector3<f64>>() / n;
            let mut m = Matrix3::<f64>::zeros();
            for o in &pr.offsets {
                m += (o - c) * (o - c).transpose();
            }
            let ev = m.symmetric_eigenvalues();
            let mut ev: Vec<f64> = ev.iter().copied().collect();
            ev.sort_by(f64::total_cmp);
            if !(ev[2] > 0.0) || !(ev[1] > 1e-8 * ev[2]) {
                return Err(OrientError::Invalid {
                    item: item(),
                    reason: "its offsets are on a line (or coincide): they do not fix a pose"
                        .into(),
                });
            }
            probes.push(ProbeIx {
                points: pts,
                offsets: pr.offsets.clone(),
            });
        }
        for (i, b) in bars.iter().enumerate() {
            if let (Some(x), Some(y)) = (probe_of[b.a], probe_of[b.b]) {
                if x == y {
                    return Err(OrientError::Invalid {
                        item: format!("scale bar {}", i + 1),
                        reason: format!(
                            "both ends are receivers of probe {}: already rigid",
                            x + 1
                        ),
                    });
                }
            }
        }
        // Every point must be fixed by the network: two transmitters and three angles,
        // or control; a probe by six angles from two transmitters.
        let mut n_tx = vec![0usize; p.points.len()];
        let mut n_ang = vec![0usize; p.points.len()];
        {
            let mut last = vec![usize::MAX; p.points.len()];
            for a in &angles {
                n_ang[a.pt] += 1;
                if last[a.pt] != a.tx {
                    last[a.pt] = a.tx;
                    n_tx[a.pt] += 1;
                }
            }
        }
        let mut probe_txs: Vec<Vec<usize>> = vec![Vec::new(); probes.len()];
        for a in &angles {
            if let Some(i) = probe_of[a.pt] {
                if !probe_txs[i].contains(&a.tx) {
                    probe_txs[i].push(a.tx);
                }
            }
        }
        for (i, pr) in probes.iter().enumerate() {
            let na: usize = pr.points.iter().map(|&k| n_ang[k]).sum();
            let txs = &probe_txs[i];
            if na < 6 || txs.len() < 2 {
                return Err(OrientError::PointUndetermined {
                    point: pt_ids[pr.points[0]].to_string(),
                    reason: format!(
                        "its probe ({}) is seen by {} transmitters with {na} scan angles (at \
                         least 2 and 6 needed)",
                        i + 1,
                        txs.len()
                    ),
                });
            }
        }
        for k in 0..p.points.len() {
            if probe_of[k].is_none() && (n_tx[k] < 2 || n_ang[k] < 3) && controlled[k] < 3 {
                return Err(OrientError::PointUndetermined {
                    point: pt_ids[k].to_string(),
                    reason: format!(
                        "seen by {} transmitters with {} scan angles (at least 2 and 3 needed)",
                        n_tx[k], n_ang[k]
                    ),
                });
            }
        }
        let datum = match &p.datum {
            Datum::Control => DatumIx::Control,
            Datum::Free => DatumIx::Free,
            Datum::Transmitter { id } => {
                DatumIx::Transmitter(*tx_index.get(id.as_str()).ok_or_else(|| {
                    OrientError::UnknownId {
                        item: "datum".into(),
                        kind: "transmitter",
                        id: id.clone(),
                    }
                })?)
            }
        };
        match datum {
            DatumIx::Control => {
                if ctrl.is_empty() {
                    return Err(OrientError::Datum {
                        reason: "the datum is control but there are no control points".into(),
                    });
                }
            }
            _ => {
                if bars.is_empty() && ctrl.is_empty() && probes.is_empty() {
                    return Err(OrientError::Datum {
                        reason: "nothing gives the scale: add a scale bar, a probe or control \
                                 points"
                            .into(),
                    });
                }
            }
        }
        // Groups: points joined by scale bars (union–find).
        let n = p.points.len();
        let mut parent: Vec<usize> = (0..n).collect();
        fn find(parent: &mut [usize], mut x: usize) -> usize {
            while parent[x] != x {
                parent[x] = parent[parent[x]];
                x = parent[x];
            }
            x
        }
        let mut join = |a: usize, b: usize| {
            let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
            if ra != rb {
                parent[ra] = rb;
            }
        };
        for b in &bars {
            join(b.a, b.b);
        }
        for pr in &probes {
            for w in pr.points.windows(2) {
                join(w[0], w[1]);
            }
        }
        let mut group_of_root = vec![usize::MAX; n];
        let mut groups: Vec<Group> = Vec::new();
        let mut slot = vec![(0, 0); n];
        for (k, sk) in slot.iter_mut().enumerate() {
            let r = find(&mut parent, k);
            if group_of_root[r] == usize::MAX {
                group_of_root[r] = groups.len();
                groups.push(Group::default());
            }
            let g = group_of_root[r];
            groups[g].points.push(k);
            if probe_of[k].is_none() {
                *sk = (g, groups[g].dim);
                groups[g].dim += 3;
            }
        }
        for (i, pr) in probes.iter().enumerate() {
            let g = slot_group(&mut parent, &group_of_root, pr.points[0]);
            let off = groups[g].dim;
            groups[g].dim += 6;
            groups[g].probes.push(i);
            for &k in &pr.points {
                slot[k] = (g, off);
            }
        }
        fn slot_group(parent: &mut [usize], group_of_root: &[usize], k: usize) -> usize {
            group_of_root[find(parent, k)]
        }
        for (i, a) in angles.iter().enumerate() {
            groups[slot[a.pt].0].angles.push(i);
        }
        for (i, b) in bars.iter().enumerate() {
            groups[slot[b.a].0].bars.push(i);
        }
        for (i, c) in ctrl.iter().enumerate() {
            groups[slot[c.pt].0].ctrl.push(i);
        }
        if let Some(g) = groups.iter().find(|g| g.dim > 192) {
            return Err(OrientError::Invalid {
                item: format!("point {}", pt_ids[g.points[0]]),
                reason: format!(
                    "{} points are joined by scale bars and probes into one group of {} \
                     unknowns (at most 192)",
                    g.points.len(),
                    g.dim
                ),
            });
        }
        let has_tilt = tilt.iter().any(Option::is_some);
        Ok(Self {
            models,
            tilt,
            tx_ids,
            pt_ids,
            angles,
            bars,
            ctrl,
            groups,
            slot,
            probes,
            probe_of,
            datum,
            has_tilt,
        })
    }
}
