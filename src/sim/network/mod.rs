//! Simulated networks for [`orient`](crate::orient) (issue 13): transmitters around a
//! workspace, a probe moved to `places` places, the scan angles each sweep reaches, the
//! tilt readings, and the truth.
//!
//! # The scenario
//! The transmitters ([`SimNetworkTransmitter`]) stand in a world frame W with `z_W` up
//! (gravity). Their poses are `p_T = R_j p_W + t_j`. The probe ([`Probe`]) is
//! - a **scale bar** of length `L` with a receiver at each end (wMPS practice): at each
//!   place its centre is uniform in the workspace box and its direction uniform on the
//!   sphere; the bar's length is measured with σ `sigma` (one [`ScaleBar`] per place,
//!   its length drawn with that noise); or
//! - a **Lighthouse deck** of four receivers at known offsets in the deck frame
//!   ([`CFLIB_DECK_OFFSETS`], cflib's `LhDeck4SensorPositions`, `x` forward, `z` up):
//!   at each place a uniform centre in the box, a uniform yaw and roll, pitch uniform
//!   in `±max_probe_tilt`.
//!
//! Scan angles (docs/model.md): `θ = θ_m(R_j p + t_j) + e`, `e ~ N(0, σ_θ²)` wrapped to
//! `[0, 2π)`, σ_θ the model's own or [`NetworkConfig::scan_angle_sigma`]. A fan that
//! cannot reach a receiver (the model's [`scan_angle`](crate::sensors::SweepModel::scan_angle)
//! refuses it: outside a Lighthouse's field of view, on the axis) gives no angle. A
//! place is kept only when every receiver of the probe is seen by at least two
//! transmitters with at least three angles (what [`orient`](crate::orient::orient) needs); others are
//! drawn again (at most 200 draws per place, then [`SimError::BadConfig`]).
//!
//! Tilt sensors ([`NetworkConfig::tilt`]): each transmitter's inclinometer reads
//! `u_S = R_TS R_j e_z` ([`Inclinometer::predict`](crate::sensors::TiltSensorModel::predict)) with
//! its noise `N(0, σ²)` on α and β; the observation carries the calibrated `R_TS`.
//!
//! # The deck as bars
//! [`NetworkProblem`] has no rigid probes yet (the network format's `"probes"` is the
//! contract; the reader refuses it until they land), so the problem carries the deck's
//! four receivers as points joined by its six distances ([`Probe::Deck`]'s
//! `bar_sigma`, default 1 µm: the deck is rigid). [`SimulatedNetwork::probes`] gives
//! the probes for a writer of the `"probes"` form
//! ([`write_network_with`](crate::io::write_network_with)).
//!
//! # The truth frame
//! [`NetworkTruth`] is expressed in the frame H the datum defines
//! ([`orient`](crate::orient) module docs, "Datum"), so that an oriented network is
//! compared with it directly: for [`Datum::Transmitter`] without tilt sensors, that
//! transmitter's frame; with tilt sensors, z up, the origin at its centre and `x_H` the
//! horizontal direction of its `x_T`; for [`Datum::Control`] and [`Datum::Free`], W
//! (a free network is then compared through frame-invariant quantities).
//!
//! ```
//! use wmps::sim::network::{simulate_network, NetworkConfig};
//! let sim = simulate_network(&NetworkConfig::wmps_bar().with_places(40).with_tilt(true), 3)?;
//! let solution = wmps::orient::orient(&sim.problem, &Default::default()).expect("oriented");
//! assert!(solution.fit.passed);
//! // T2's centre within a few σ of the truth.
//! let t = &solution.transmitters[1];
//! let err = t.centre() - sim.truth.centre(1);
//! let s = t.centre_covariance().trace().sqrt();
//! assert!(err.norm() < 6.0 * s, "{err} against σ {s}");
//! # Ok::<(), wmps::sim::SimError>(())
//! ```

// `!(x > 0.0)` rejects NaN as well as non-positive values: on purpose.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

#[cfg(feature = "plot")]
pub mod plot;

use super::SimError;
use crate::frames::{Pose, Rotation, H, I, T};
pub use crate::io::ProbeEntry;
use crate::orient::{
    ControlPoint, Datum, NetworkPoint, NetworkProblem, NetworkTransmitter, PointObservation,
    ScaleBar, TiltObservation,
};
use crate::sensors::{
    FanTransmitter, Inclinometer, LighthouseV2, SweepModel, TiltReading, TiltSensorModel,
    TransmitterModel,
};
use nalgebra::{Matrix3, Vector3};
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::f64::consts::{PI, TAU};

const DEG: f64 = PI / 180.0;

/// The receiver offsets of a Crazyflie Lighthouse deck in the deck frame (m; `x`
/// forward, `z` up), as cflib's `LhDeck4SensorPositions.positions` (0.1.34): a
/// 30 mm × 15 mm rectangle.
pub const CFLIB_DECK_OFFSETS: [[f64; 3]; 4] = [
    [-0.015, 0.0075, 0.0],
    [-0.015, -0.0075, 0.0],
    [0.015, 0.0075, 0.0],
    [0.015, -0.0075, 0.0],
];

/// Draws allowed per place before the configuration is refused.
const DRAWS_PER_PLACE: usize = 200;

/// One simulated transmitter.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct SimNetworkTransmitter {
    /// Its id ("T1").
    pub id: String,
    /// The sweep model (its σ is replaced by [`NetworkConfig::scan_angle_sigma`] when
    /// that is set).
    pub model: TransmitterModel,
    /// Its pose in W: `p_T = R p_W + t`.
    pub pose: Pose<H, T>,
    /// The calibrated `R_TS` of its tilt sensor (used with [`NetworkConfig::tilt`]).
    pub r_ts: Rotation<T, I>,
}

impl SimNetworkTransmitter {
    /// A transmitter at `centre` (W) whose attitude `R_TW = Rz(yaw) Ry(pitch) Rx(roll)`
    /// (its axes seen in W), with `R_TS` = identity.
    pub fn at(
        id: impl Into<String>,
        model: impl Into<TransmitterModel>,
        centre: Vector3<f64>,
        roll: f64,
        pitch: f64,
        yaw: f64,
    ) -> Self {
        let r_tw: Rotation<T, H> = Rotation::from_euler_zyx(roll, pitch, yaw);
        let r = r_tw.inverse();
        Self {
            id: id.into(),
            model: model.into(),
            pose: Pose::new(r, -(r.matrix() * centre)),
            r_ts: Rotation::identity(),
        }
    }

    /// The same with `R_TS`.
    pub fn with_r_ts(mut self, r_ts: Rotation<T, I>) -> Self {
        self.r_ts = r_ts;
        self
    }
}

/// The probe moved through the workspace.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Probe {
    /// A scale bar: a receiver at each end, `length` apart, measured with 1σ `sigma` (m).
    ScaleBar {
        /// Its length (m).
        length: f64,
        /// 1σ of its measured length (m).
        sigma: f64,
    },
    /// A rigid deck of receivers at `offsets` (deck frame, m). The problem joins them by
    /// their distances with 1σ `bar_sigma` (see the module docs).
    Deck {
        /// The receivers' offsets (at least 3, not collinear).
        offsets: Vec<Vector3<f64>>,
        /// 1σ of the distances standing in for the rigid deck (m).
        bar_sigma: f64,
    },
}

impl Probe {
    /// The receivers in the probe's frame.
    fn offsets(&self) -> Vec<Vector3<f64>> {
        match self {
            Probe::ScaleBar { length, .. } => vec![
                Vector3::new(-length / 2.0, 0.0, 0.0),
                Vector3::new(length / 2.0, 0.0, 0.0),
            ],
            Probe::Deck { offsets, .. } => offsets.clone(),
        }
    }
}

/// A simulated network: the transmitters, the probe, the places, the noise, control and
/// datum. Presets: [`NetworkConfig::wmps_bar`], [`NetworkConfig::lighthouse_deck`].
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct NetworkConfig {
    /// The transmitters (at least two).
    pub transmitters: Vec<SimNetworkTransmitter>,
    /// Whether every transmitter carries a tilt sensor (an inclinometer).
    pub tilt: bool,
    /// The inclinometer (range and σ; default: docs/model.md's 2″).
    pub inclinometer: Inclinometer,
    /// The probe.
    pub probe: Probe,
    /// Number of places the probe visits (1..=100 000).
    pub places: usize,
    /// The box of the probe's centre in W: (min, max) corners, m.
    pub workspace: (Vector3<f64>, Vector3<f64>),
    /// A deck's largest pitch at a place (rad).
    pub max_probe_tilt: f64,
    /// 1σ of a scan angle (rad), replacing every model's own; `None` keeps the models'.
    pub scan_angle_sigma: Option<f64>,
    /// Control points (positions in W), observed by the transmitters like the probe's
    /// receivers and given with σ `control_sigma` on every axis.
    pub control: Vec<Vector3<f64>>,
    /// 1σ of a control coordinate (m), also the noise drawn on the given coordinates.
    pub control_sigma: f64,
    /// The datum of the problem (and the frame of the truth, module docs).
    pub datum: Datum,
}

/// `M` positions on the boundary of the rectangle of half-sizes `(a, b)` around `c`,
/// the first at 45° + `phase`.
fn ring(m: usize, c: Vector3<f64>, a: f64, b: f64, z: f64) -> Vec<Vector3<f64>> {
    (0..m)
        .map(|k| {
            let ang = 45.0 * DEG + TAU * k as f64 / m as f64;
            let (s, co) = ang.sin_cos();
            let f = (co.abs() / a).max(s.abs() / b);
            Vector3::new(c.x + co / f, c.y + s / f, z)
        })
        .collect()
}

impl NetworkConfig {
    /// A wMPS network: four fan-plane transmitters ([`FanTransmitter::typical`]) around
    /// a 10 m × 6 m floor (on a 12 m × 8 m rectangle, 1.8–2.0 m high, tilted by a few
    /// tenths of a degree, headings spread), a 1 m scale bar (σ 10 µm) at 150 places
    /// with its centre in `[0.5, 9.5] × [0.5, 5.5] × [0.3, 1.5]` m, no tilt sensors,
    /// the datum transmitter T1. [`with_transmitters`](Self::with_transmitters) takes
    /// 2–8.
    pub fn wmps_bar() -> Self {
        let mut c = Self {
            transmitters: Vec::new(),
            tilt: false,
            inclinometer: Inclinometer::default(),
            probe: Probe::ScaleBar {
                length: 1.0,
                sigma: 10e-6,
            },
            places: 150,
            workspace: (Vector3::new(0.5, 0.5, 0.3), Vector3::new(9.5, 5.5, 1.5)),
            max_probe_tilt: 10.0 * DEG,
            scan_angle_sigma: None,
            control: Vec::new(),
            control_sigma: 20e-6,
            datum: Datum::Transmitter { id: "T1".into() },
        };
        c.set_wmps_transmitters(4);
        c
    }

    fn set_wmps_transmitters(&mut self, m: usize) {
        let centres = ring(m, Vector3::new(5.0, 3.0, 0.0), 6.0, 4.0, 0.0);
        self.transmitters = centres
            .iter()
            .enumerate()
            .map(|(j, c)| {
                let jf = j as f64;
                let centre = Vector3::new(c.x, c.y, 1.8 + 0.07 * (j % 3) as f64);
                SimNetworkTransmitter::at(
                    format!("T{}", j + 1),
                    FanTransmitter::typical(),
                    centre,
                    (0.4 - 0.25 * jf).sin() * 0.5 * DEG,
                    (0.3 + 0.6 * jf).cos() * 0.4 * DEG,
                    0.9 + 2.3 * jf,
                )
                .with_r_ts(Rotation::from_euler_zyx(
                    0.3 * DEG,
                    -0.2 * DEG * jf,
                    0.7 + jf,
                ))
            })
            .collect();
    }

    fn set_lighthouse_transmitters(&mut self, m: usize) {
        let centres = ring(m, Vector3::zeros(), 1.9, 1.9, 2.5);
        self.transmitters = centres
            .iter()
            .enumerate()
            .map(|(j, c)| {
                let jf = j as f64;
                // Facing the room's centre, pitched down 35° (x_T forward, z_T the rotor axis).
                let yaw = (-c.y).atan2(-c.x);
                SimNetworkTransmitter::at(
                    format!("T{}", j + 1),
                    LighthouseV2::ideal(),
                    *c,
                    (0.7 * jf).sin() * 2.0 * DEG,
                    35.0 * DEG + 2.0 * DEG * (jf * 1.3).cos(),
                    yaw,
                )
                .with_r_ts(Rotation::from_euler_zyx(
                    0.2 * DEG,
                    -0.1 * DEG * jf,
                    0.4 + jf,
                ))
            })
            .collect();
    }

    /// The Lighthouse scenario of issue 13: four ideal Lighthouse v2 stations
    /// ([`LighthouseV2::ideal`], its field of view and σ ≈ 0.87″) at 2.5 m in the corners
    /// of a 4 m × 4 m room (at (±1.9, ±1.9) m), facing its centre and pitched down 35°;
    /// a Crazyflie Lighthouse deck ([`CFLIB_DECK_OFFSETS`]) at 50 places with its centre
    /// in `[−1.5, 1.5]² × [0.1, 1.5]` m and a pitch and roll of at most 10°; datum T1.
    /// [`with_transmitters`](Self::with_transmitters) takes 2–8 (on the room's walls).
    pub fn lighthouse_deck() -> Self {
        let mut c = Self {
            transmitters: Vec::new(),
            tilt: false,
            inclinometer: Inclinometer::default(),
            probe: Probe::Deck {
                offsets: CFLIB_DECK_OFFSETS
                    .iter()
                    .map(|o| Vector3::from(*o))
                    .collect(),
                bar_sigma: 1e-6,
            },
            places: 50,
            workspace: (Vector3::new(-1.5, -1.5, 0.1), Vector3::new(1.5, 1.5, 1.5)),
            max_probe_tilt: 10.0 * DEG,
            scan_angle_sigma: None,
            control: Vec::new(),
            control_sigma: 20e-6,
            datum: Datum::Transmitter { id: "T1".into() },
        };
        c.set_lighthouse_transmitters(4);
        c
    }

    /// The same with `places` places.
    pub fn with_places(mut self, places: usize) -> Self {
        self.places = places;
        self
    }

    /// The same with tilt sensors on every transmitter (or none).
    pub fn with_tilt(mut self, tilt: bool) -> Self {
        self.tilt = tilt;
        self
    }

    /// The same with every scan angle's σ (rad).
    pub fn with_scan_angle_sigma(mut self, sigma: f64) -> Self {
        self.scan_angle_sigma = Some(sigma);
        self
    }

    /// The same with another datum.
    pub fn with_datum(mut self, datum: Datum) -> Self {
        self.datum = datum;
        self
    }

    /// The same with control points (W) of σ `sigma` per axis.
    pub fn with_control(mut self, points: Vec<Vector3<f64>>, sigma: f64) -> Self {
        self.control = points;
        self.control_sigma = sigma;
        self
    }

    /// The same with `m` transmitters laid out as the preset lays them out (a
    /// Lighthouse preset keeps Lighthouse stations, any other fan-plane ones).
    ///
    /// # Errors
    /// [`SimError::BadConfig`] for `m` outside 2..=8.
    pub fn with_transmitters(mut self, m: usize) -> Result<Self, SimError> {
        if !(2..=8).contains(&m) {
            return Err(SimError::BadConfig {
                item: "network.transmitters".into(),
                reason: format!("{m}: the presets lay out 2 to 8 transmitters"),
            });
        }
        let lighthouse = self
            .transmitters
            .first()
            .is_some_and(|t| matches!(t.model, TransmitterModel::LighthouseV2(_)));
        if lighthouse {
            self.set_lighthouse_transmitters(m);
        } else {
            self.set_wmps_transmitters(m);
        }
        Ok(self)
    }

    fn validate(&self) -> Result<(), SimError> {
        let bad = |item: &str, reason: String| SimError::BadConfig {
            item: format!("network.{item}"),
            reason,
        };
        if self.transmitters.len() < 2 {
            return Err(bad(
                "transmitters",
                format!("{} given, at least 2 needed", self.transmitters.len()),
            ));
        }
        for (j, t) in self.transmitters.iter().enumerate() {
            if self.transmitters[..j].iter().any(|u| u.id == t.id) {
                return Err(bad("transmitters", format!("two are named {}", t.id)));
            }
        }
        if !(1..=100_000).contains(&self.places) {
            return Err(bad(
                "places",
                format!("{}: must lie in 1..=100000", self.places),
            ));
        }
        let (lo, hi) = self.workspace;
        if !(lo.iter().chain(hi.iter()).all(|x| x.is_finite()) && (0..3).all(|i| lo[i] <= hi[i])) {
            return Err(bad(
                "workspace",
                "its corners must be finite with min ≤ max on every axis".into(),
            ));
        }
        if !(self.max_probe_tilt >= 0.0 && self.max_probe_tilt < 0.5 * PI) {
            return Err(bad(
                "max_probe_tilt",
                format!("{} rad is not in [0, π/2)", self.max_probe_tilt),
            ));
        }
        if let Some(s) = self.scan_angle_sigma {
            if !(s > 0.0 && s.is_finite()) {
                return Err(bad(
                    "scan_angle_sigma",
                    format!("{s} is not a positive finite number"),
                ));
            }
        }
        if self
            .control
            .iter()
            .any(|c| !c.iter().all(|x| x.is_finite()))
            || !(self.control_sigma > 0.0 && self.control_sigma.is_finite())
        {
            return Err(bad(
                "control",
                "positions must be finite and σ positive and finite".into(),
            ));
        }
        match &self.probe {
            Probe::ScaleBar { length, sigma } => {
                if !(*length > 0.0 && length.is_finite() && *sigma > 0.0 && sigma.is_finite()) {
                    return Err(bad(
                        "probe",
                        format!("bar length {length} m and σ {sigma} m must be positive"),
                    ));
                }
            }
            Probe::Deck { offsets, bar_sigma } => {
                if offsets.len() < 3 || offsets.len() > 64 {
                    return Err(bad(
                        "probe",
                        format!("a deck needs 3 to 64 receivers, {} given", offsets.len()),
                    ));
                }
                if offsets.iter().any(|o| !o.iter().all(|x| x.is_finite()))
                    || !(*bar_sigma > 0.0 && bar_sigma.is_finite())
                {
                    return Err(bad(
                        "probe",
                        "offsets must be finite and bar σ positive".into(),
                    ));
                }
                let o = offsets[0];
                let spread = offsets
                    .iter()
                    .flat_map(|a| offsets.iter().map(move |b| (a - o).cross(&(b - o)).norm()))
                    .fold(0.0, f64::max);
                if !(spread > 1e-8) {
                    return Err(bad(
                        "probe",
                        "the deck's receivers are collinear (no rigid pose)".into(),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// The truth of a simulated network, in the datum's frame H (module docs).
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct NetworkTruth {
    /// How H relates to W (for the truth file).
    pub frame: String,
    /// The transmitters' ids.
    pub ids: Vec<String>,
    /// `p_T = R_HT p_H + t_HT`, one per transmitter.
    pub poses: Vec<Pose<H, T>>,
    /// The points' ids, in the problem's order.
    pub point_ids: Vec<String>,
    /// The points in H, in the problem's order.
    pub points: Vec<Vector3<f64>>,
}

impl NetworkTruth {
    /// Transmitter `j`'s centre in H, `−R_HTᵀ t_HT`.
    pub fn centre(&self, j: usize) -> Vector3<f64> {
        let p = &self.poses[j];
        -(p.rotation.matrix().transpose() * p.translation)
    }
}

/// The output of [`simulate_network`].
#[derive(Debug)]
#[non_exhaustive]
pub struct SimulatedNetwork {
    /// The problem (a deck as points joined by its distances).
    pub problem: NetworkProblem,
    /// The truth in the datum's frame.
    pub truth: NetworkTruth,
    /// The transmitters' models, one per transmitter (for a writer).
    pub models: Vec<TransmitterModel>,
    /// The deck's places as probes (empty for a scale bar).
    pub probes: Vec<ProbeEntry>,
}

/// The frame H of the datum in W: `p_H = Q (p_W − o)`, returned as a pose W → H.
fn datum_frame(config: &NetworkConfig) -> (Pose<H, H>, String) {
    match &config.datum {
        Datum::Transmitter { id } => {
            let Some(t) = config.transmitters.iter().find(|t| &t.id == id) else {
                return (Pose::identity(), "W".into());
            };
            let r = *t.pose.rotation.matrix();
            let centre = -(r.transpose() * t.pose.translation);
            if config.tilt {
                // z up; x_H the horizontal direction of x_T.
                let x_t = r.transpose() * Vector3::x();
                let x = Vector3::new(x_t.x, x_t.y, 0.0).normalize();
                let z = Vector3::z();
                let y = z.cross(&x);
                let q = Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
                (
                    Pose::new(Rotation::from_matrix_unchecked(q), -(q * centre)),
                    format!(
                        "transmitter {id}: origin at its centre, z up (gravity), x_H the horizontal direction of its x_T"
                    ),
                )
            } else {
                (
                    Pose::new(Rotation::from_matrix_unchecked(r), t.pose.translation),
                    format!("transmitter {id}: its frame (R_HT = I, t_HT = 0)"),
                )
            }
        }
        _ => (
            Pose::identity(),
            "W: the simulation's world frame, z up (the control points' frame)".into(),
        ),
    }
}

fn uniform_in<R: Rng>(rng: &mut R, lo: &Vector3<f64>, hi: &Vector3<f64>) -> Vector3<f64> {
    Vector3::from_fn(|i, _| {
        if hi[i] > lo[i] {
            rng.random_range(lo[i]..hi[i])
        } else {
            lo[i]
        }
    })
}

fn unit_sphere<R: Rng>(rng: &mut R) -> Vector3<f64> {
    loop {
        let v = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        let n: f64 = v.norm();
        if n > 0.1 && n <= 1.0 {
            return v / n;
        }
    }
}

/// The rotation probe → W of a place.
fn probe_rotation<R: Rng>(rng: &mut R, probe: &Probe, max_tilt: f64) -> Matrix3<f64> {
    match probe {
        Probe::ScaleBar { .. } => {
            // x along a uniform direction.
            let x = unit_sphere(rng);
            let a = if x.z.abs() < 0.9 {
                Vector3::z()
            } else {
                Vector3::x()
            };
            let y = a.cross(&x).normalize();
            let z = x.cross(&y);
            Matrix3::from_columns(&[x, y, z])
        }
        Probe::Deck { .. } => {
            let yaw = rng.random_range(-PI..PI);
            let (pitch, roll) = if max_tilt > 0.0 {
                (
                    rng.random_range(-max_tilt..max_tilt),
                    rng.random_range(-max_tilt..max_tilt),
                )
            } else {
                (0.0, 0.0)
            };
            *Rotation::<T, H>::from_euler_zyx(roll, pitch, yaw).matrix()
        }
    }
}

/// Clean angles of a point from every transmitter (`None` where a fan misses it).
fn clean_angles(
    models: &[TransmitterModel],
    poses: &[Pose<H, T>],
    p: &Vector3<f64>,
) -> Vec<Vec<Option<f64>>> {
    models
        .iter()
        .zip(poses)
        .map(|(m, pose)| {
            let pt = pose.transform(p);
            (0..m.fan_count())
                .map(|f| m.scan_angle(f, &pt).ok())
                .collect()
        })
        .collect()
}

fn enough(a: &[Vec<Option<f64>>]) -> bool {
    let tx = a.iter().filter(|v| v.iter().any(Option::is_some)).count();
    let n: usize = a.iter().map(|v| v.iter().flatten().count()).sum();
    tx >= 2 && n >= 3
}

/// Simulates the network with a seeded generator (ChaCha8): the same seed gives the
/// same problem and truth.
///
/// # Errors
/// [`SimError::BadConfig`] for a setting out of its domain or a workspace the
/// transmitters do not see (no acceptable place in 200 draws); [`SimError::Sensor`]
/// for a tilt reading the inclinometer refuses (a transmitter tilted beyond its range).
pub fn simulate_network(config: &NetworkConfig, seed: u64) -> Result<SimulatedNetwork, SimError> {
    config.validate()?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let models: Vec<TransmitterModel> = config
        .transmitters
        .iter()
        .map(|t| {
            let mut m = t.model.clone();
            if let Some(s) = config.scan_angle_sigma {
                m.set_scan_angle_sigma(s);
            }
            m
        })
        .collect();
    let world: Vec<Pose<H, T>> = config.transmitters.iter().map(|t| t.pose).collect();
    let (to_h, frame) = datum_frame(config);
    let from_h = to_h.inverse();
    // Poses in H: p_T = R (Qᵀ p_H + o) + t = (R Qᵀ) p_H + (R o + t), with from_h = (Qᵀ, o).
    let poses_h: Vec<Pose<H, T>> = world
        .iter()
        .map(|p| {
            let r = p.rotation.matrix() * from_h.rotation.matrix();
            Pose::new(
                Rotation::from_matrix_unchecked(r),
                p.rotation.matrix() * from_h.translation + p.translation,
            )
        })
        .collect();

    let mut problem = NetworkProblem::new(config.datum.clone());
    problem.scan_angle_sigma = config.scan_angle_sigma;
    let inc = &config.inclinometer;
    let inc_noise = Normal::new(0.0, inc.sigma).map_err(|e| SimError::BadConfig {
        item: "network.inclinometer.sigma".into(),
        reason: e.to_string(),
    })?;
    for (j, t) in config.transmitters.iter().enumerate() {
        let mut nt = NetworkTransmitter::new(t.id.clone(), models[j].clone());
        if config.tilt {
            let item = || format!("tilt reading of transmitter {}", t.id);
            // The sensor's attitude in the gravity frame: R_TS R_j (W has z up).
            let clean = inc
                .predict(&(t.r_ts * world[j].rotation))
                .map_err(|source| SimError::Sensor {
                    item: item(),
                    source,
                })?;
            let reading = TiltReading::new(
                clean.alpha + inc_noise.sample(&mut rng),
                clean.beta + inc_noise.sample(&mut rng),
            );
            let obs = TiltObservation::from_reading(inc, &reading, t.r_ts).map_err(|source| {
                SimError::Sensor {
                    item: item(),
                    source,
                }
            })?;
            nt = nt.with_tilt(obs);
        }
        problem.transmitters.push(nt);
    }

    let sigmas: Vec<f64> = models.iter().map(|m| m.scan_angle_sigma()).collect();
    let noises: Vec<Normal<f64>> = sigmas
        .iter()
        .map(|s| Normal::new(0.0, *s))
        .collect::<Result<_, _>>()
        .map_err(|e| SimError::BadConfig {
            item: "network.scan_angle_sigma".into(),
            reason: e.to_string(),
        })?;
    let mut truth_ids = Vec::new();
    let mut truth_points = Vec::new();
    let mut probes = Vec::new();
    let offsets = config.probe.offsets();
    let (lo, hi) = config.workspace;
    let mut push_point = |problem: &mut NetworkProblem,
                          rng: &mut ChaCha8Rng,
                          id: String,
                          p_w: &Vector3<f64>,
                          clean: &[Vec<Option<f64>>]| {
        let mut observations = Vec::new();
        for (j, a) in clean.iter().enumerate() {
            if a.iter().all(Option::is_none) {
                continue;
            }
            let angles = a
                .iter()
                .map(|x| x.map(|th| (th + noises[j].sample(rng)).rem_euclid(TAU) % TAU))
                .collect();
            observations.push(PointObservation {
                transmitter: config.transmitters[j].id.clone(),
                angles,
            });
        }
        problem.points.push(NetworkPoint {
            id: id.clone(),
            observations,
        });
        truth_ids.push(id);
        truth_points.push(to_h.transform(p_w));
    };
    let width = (config.places.max(1) as f64).log10().floor() as usize + 1;
    for place in 0..config.places {
        let mut accepted = None;
        for _ in 0..DRAWS_PER_PLACE {
            let c = uniform_in(&mut rng, &lo, &hi);
            let r = probe_rotation(&mut rng, &config.probe, config.max_probe_tilt);
            let pts: Vec<Vector3<f64>> = offsets.iter().map(|o| c + r * o).collect();
            let clean: Vec<_> = pts
                .iter()
                .map(|p| clean_angles(&models, &world, p))
                .collect();
            if clean.iter().all(|a| enough(a)) {
                accepted = Some((pts, clean));
                break;
            }
        }
        let Some((pts, clean)) = accepted else {
            return Err(SimError::BadConfig {
                item: "network.workspace".into(),
                reason: format!(
                    "no place of the probe in {DRAWS_PER_PLACE} draws is seen by two transmitters at every receiver"
                ),
            });
        };
        let ids: Vec<String> = (0..pts.len())
            .map(|i| match &config.probe {
                Probe::ScaleBar { .. } => {
                    format!("B{:0w$}{}", place + 1, ["a", "b"][i.min(1)], w = width)
                }
                Probe::Deck { .. } => format!("D{:0w$}.{}", place + 1, i + 1, w = width),
            })
            .collect();
        for ((id, p), a) in ids.iter().zip(&pts).zip(&clean) {
            push_point(&mut problem, &mut rng, id.clone(), p, a);
        }
        match &config.probe {
            Probe::ScaleBar { length, sigma } => {
                let e = Normal::new(0.0, *sigma).map_err(|e| SimError::BadConfig {
                    item: "network.probe".into(),
                    reason: e.to_string(),
                })?;
                problem.scale_bars.push(ScaleBar {
                    ends: [ids[0].clone(), ids[1].clone()],
                    length: length + e.sample(&mut rng),
                    sigma: *sigma,
                });
            }
            Probe::Deck { offsets, bar_sigma } => {
                for a in 0..offsets.len() {
                    for b in a + 1..offsets.len() {
                        problem.scale_bars.push(ScaleBar {
                            ends: [ids[a].clone(), ids[b].clone()],
                            length: (offsets[a] - offsets[b]).norm(),
                            sigma: *bar_sigma,
                        });
                    }
                }
                probes.push(ProbeEntry::new(ids.clone(), offsets.clone()));
            }
        }
    }
    let cn = Normal::new(0.0, config.control_sigma).map_err(|e| SimError::BadConfig {
        item: "network.control_sigma".into(),
        reason: e.to_string(),
    })?;
    for (k, c) in config.control.iter().enumerate() {
        let clean = clean_angles(&models, &world, c);
        if !enough(&clean) {
            return Err(SimError::BadConfig {
                item: format!("network.control[{}]", k + 1),
                reason: "seen by fewer than two transmitters".into(),
            });
        }
        let id = format!("C{}", k + 1);
        push_point(&mut problem, &mut rng, id.clone(), c, &clean);
        let given = to_h.transform(c) + Vector3::from_fn(|_, _| cn.sample(&mut rng));
        problem.control.push(ControlPoint {
            point: id,
            position: given,
            sigma: [Some(config.control_sigma); 3],
        });
    }
    Ok(SimulatedNetwork {
        problem,
        truth: NetworkTruth {
            frame,
            ids: config.transmitters.iter().map(|t| t.id.clone()).collect(),
            poses: poses_h,
            point_ids: truth_ids,
            points: truth_points,
        },
        models,
        probes,
    })
}
