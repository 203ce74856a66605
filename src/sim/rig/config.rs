//! The configuration of the simulated rig ([`doc::model`](crate::doc::model), paper section 5): targets, laser
//! tracker, automatic level, stand, the transmitter and tilt-sensor models with their
//! noise, and the true `R_TI` — and the simulation traits [`SimTransmitter`] and
//! [`SimTiltSensor`] that let the rig simulate any model.

use crate::calibration::{FanAngles, NoiseModel, ObservationAngles};
use crate::frames::EulerZyx;
use crate::sensors::{
    Accelerometer, AccelerometerReading, FanTransmitter, Inclinometer, LighthouseV2,
    MultiFanTransmitter, SweepModel, TiltReading, TiltSensorKind, TiltSensorModel,
    TiltSensorReading, TransmitterModel, ARCSEC,
};
use crate::sim::SimError;
use nalgebra::{Vector2, Vector3};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use std::f64::consts::PI;

pub(super) const DEG: f64 = PI / 180.0;

/// A standard-normal draw.
#[inline]
pub(super) fn gauss<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    StandardNormal.sample(rng)
}

/// A transmitter model the rig can simulate: a [`SweepModel`] whose scan-angle σ can be
/// set, with the form of its observations' angles in a dataset.
pub trait SimTransmitter: SweepModel + Clone + std::fmt::Debug + PartialEq {
    /// The angles of one observation in a dataset of this model (`[Option<f64>; 2]`
    /// for two-fan models, [`FanAngles`] for any number).
    type Angles: ObservationAngles;
    /// The same model with 1σ of a scan angle `sigma` (radians): the noise the rig
    /// draws, and (where not zero) what the dataset declares.
    fn with_scan_angle_sigma(&self, sigma: f64) -> Self;
}

macro_rules! sim_transmitter {
    ($ty:ty, $angles:ty, |$t:ident, $s:ident| $set:expr) => {
        /// The rig's noise is the model's `sigma`.
        impl SimTransmitter for $ty {
            type Angles = $angles;
            fn with_scan_angle_sigma(&self, $s: f64) -> Self {
                let mut $t = self.clone();
                $set;
                $t
            }
        }
    };
}
sim_transmitter!(FanTransmitter, [Option<f64>; 2], |t, s| t.sigma = s);
sim_transmitter!(LighthouseV2, [Option<f64>; 2], |t, s| t.sigma = s);
sim_transmitter!(MultiFanTransmitter, FanAngles, |t, s| t.sigma = s);
sim_transmitter!(TransmitterModel, FanAngles, |t, s| t
    .set_scan_angle_sigma(s));

/// A tilt sensor the rig can simulate: how its readings get their noise, and what a
/// dataset declares for it.
pub trait SimTiltSensor: TiltSensorModel + Clone + std::fmt::Debug + PartialEq {
    /// The 1σ per axis the rig draws for a posture's reading (the largest axis where
    /// they differ), in the reading's unit; 0 for a noise-free sensor.
    fn noise_sigma(&self) -> f64;
    /// The default 1σ per axis of this kind of sensor (2″ for the inclinometer, 1e-4 g
    /// for the accelerometer): what a noise-free rig declares, and the default σ of
    /// the mechanical-adjustment reading.
    fn default_sigma(&self) -> f64;
    /// The same sensor without noise.
    fn noise_free(&self) -> Self;
    /// Puts this sensor's σ where the dataset's noise model keeps it: for the
    /// inclinometer `noise.inclinometer` (its σ, or the default where it is zero); an
    /// accelerometer keeps its σ itself ([`declared`](Self::declared)), and the noise
    /// model's inclinometer entry keeps its default.
    fn declare_noise(&self, noise: &mut NoiseModel);
    /// The sensor a dataset of this rig declares: a zero σ replaced by
    /// [`default_sigma`](Self::default_sigma) (a noise-free dataset is weighted like a
    /// real one).
    fn declared(&self) -> Self;
    /// `reading` with Gaussian noise: 1σ `sigma` on each component, or the sensor's
    /// own σ per axis where `sigma` is `None`. Components are drawn in order.
    fn noisy<R: Rng + ?Sized>(
        &self,
        reading: &Self::Reading,
        sigma: Option<f64>,
        rng: &mut R,
    ) -> Self::Reading;
}

/// σ on α, then β.
impl SimTiltSensor for Inclinometer {
    fn noise_sigma(&self) -> f64 {
        self.sigma
    }
    fn default_sigma(&self) -> f64 {
        Inclinometer::default().sigma
    }
    fn noise_free(&self) -> Self {
        Self {
            sigma: 0.0,
            ..*self
        }
    }
    fn declare_noise(&self, noise: &mut NoiseModel) {
        noise.inclinometer = self.declared().sigma;
    }
    fn declared(&self) -> Self {
        let sigma = if self.sigma > 0.0 {
            self.sigma
        } else {
            self.default_sigma()
        };
        Self { sigma, ..*self }
    }
    #[inline]
    fn noisy<R: Rng + ?Sized>(
        &self,
        r: &TiltReading,
        sigma: Option<f64>,
        rng: &mut R,
    ) -> TiltReading {
        let s = sigma.unwrap_or(self.sigma);
        TiltReading::new(r.alpha + s * gauss(rng), r.beta + s * gauss(rng))
    }
}

/// σ per axis on `a_x`, `a_y`, `a_z`.
impl SimTiltSensor for Accelerometer {
    fn noise_sigma(&self) -> f64 {
        self.sigma.iter().copied().fold(0.0, f64::max)
    }
    fn default_sigma(&self) -> f64 {
        Accelerometer::default().sigma[0]
    }
    fn noise_free(&self) -> Self {
        Self {
            sigma: [0.0; 3],
            ..*self
        }
    }
    fn declare_noise(&self, _noise: &mut NoiseModel) {}
    fn declared(&self) -> Self {
        let d = self.default_sigma();
        Self {
            sigma: self.sigma.map(|s| if s > 0.0 { s } else { d }),
            ..*self
        }
    }
    #[inline]
    fn noisy<R: Rng + ?Sized>(
        &self,
        r: &AccelerometerReading,
        sigma: Option<f64>,
        rng: &mut R,
    ) -> AccelerometerReading {
        let s = sigma.map_or(self.sigma, |s| [s; 3]);
        AccelerometerReading::new(
            r.ax + s[0] * gauss(rng),
            r.ay + s[1] * gauss(rng),
            r.az + s[2] * gauss(rng),
        )
    }
}

/// The variant's.
impl SimTiltSensor for TiltSensorKind {
    fn noise_sigma(&self) -> f64 {
        match self {
            Self::Inclinometer(s) => s.noise_sigma(),
            Self::Accelerometer(s) => s.noise_sigma(),
        }
    }
    fn default_sigma(&self) -> f64 {
        match self {
            Self::Inclinometer(s) => s.default_sigma(),
            Self::Accelerometer(s) => s.default_sigma(),
        }
    }
    fn noise_free(&self) -> Self {
        match self {
            Self::Inclinometer(s) => Self::Inclinometer(s.noise_free()),
            Self::Accelerometer(s) => Self::Accelerometer(s.noise_free()),
        }
    }
    fn declare_noise(&self, noise: &mut NoiseModel) {
        match self {
            Self::Inclinometer(s) => s.declare_noise(noise),
            Self::Accelerometer(s) => s.declare_noise(noise),
        }
    }
    fn declared(&self) -> Self {
        match self {
            Self::Inclinometer(s) => Self::Inclinometer(s.declared()),
            Self::Accelerometer(s) => Self::Accelerometer(s.declared()),
        }
    }
    fn noisy<R: Rng + ?Sized>(
        &self,
        r: &TiltSensorReading,
        sigma: Option<f64>,
        rng: &mut R,
    ) -> TiltSensorReading {
        match (self, r) {
            (Self::Inclinometer(s), TiltSensorReading::Inclinometer(r)) => {
                s.noisy(r, sigma, rng).into()
            }
            (Self::Accelerometer(s), TiltSensorReading::Accelerometer(r)) => {
                s.noisy(r, sigma, rng).into()
            }
            // A reading of the other kind: the sensor refuses it later (validate).
            _ => *r,
        }
    }
}

/// One target of the rig.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetSpec {
    /// Its name in the dataset ("P01").
    pub id: String,
    /// Its nominal position in site coordinates (metres, z up, origin at the
    /// transmitter's nominal origin). For a levelled target the height is the level's
    /// target height; the level's settling error is added to it.
    pub position: Vector3<f64>,
    /// Whether it was brought to the common height with the automatic level (and so
    /// defines H).
    pub levelled: bool,
}

impl TargetSpec {
    /// A target at site position `(x, y, z)`.
    pub fn new(id: &str, x: f64, y: f64, z: f64, levelled: bool) -> Self {
        Self {
            id: id.to_string(),
            position: Vector3::new(x, y, z),
            levelled,
        }
    }
}

/// The laser tracker: where it stands and how well it measures
/// ([`doc::model`, "Horizontal reference frame"](crate::doc::model#horizontal-reference-frame); paper section 5). Each σ is half the MPE of the paper's tracker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerConfig {
    /// The tracker's origin in site coordinates. Default (−1.2, 1.6, −0.3) m: beside
    /// the transmitter, so that every target lies within about 9 m.
    pub position: Vector3<f64>,
    /// Rotation of `x_L` about the vertical from site x, radians. Default 35°
    /// (arbitrary: H's heading follows the tracker's x axis).
    pub heading: f64,
    /// Small rotations of L about site x and y, radians: the tracker is set up roughly,
    /// not levelled. Default (0.02°, −0.03°).
    pub tilt: Vector2<f64>,
    /// Constant part of each transverse (angular) σ, metres. Default 7.5 µm
    /// (MPE ±15 µm, σ = MPE/2).
    pub angular_sigma: f64,
    /// Distance-proportional part of each transverse σ, metres per metre. Default
    /// 3 µm/m (MPE ±6 µm/m).
    pub angular_sigma_per_m: f64,
    /// Constant part of the interferometer σ along the line of sight, metres. Default
    /// 0.2 µm (MPE ±0.4 µm).
    pub distance_sigma: f64,
    /// Distance-proportional part of the interferometer σ, metres per metre. Default
    /// 0.15 µm/m (MPE ±0.3 µm/m).
    pub distance_sigma_per_m: f64,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            position: Vector3::new(-1.2, 1.6, -0.3),
            heading: 35.0 * DEG,
            tilt: Vector2::new(0.02 * DEG, -0.03 * DEG),
            angular_sigma: 7.5e-6,
            angular_sigma_per_m: 3e-6,
            distance_sigma: 0.2e-6,
            distance_sigma_per_m: 0.15e-6,
        }
    }
}

impl TrackerConfig {
    /// The transverse and line-of-sight σ (metres) at distance `d` (metres).
    pub fn sigmas(&self, d: f64) -> (f64, f64) {
        (
            self.angular_sigma + self.angular_sigma_per_m * d,
            self.distance_sigma + self.distance_sigma_per_m * d,
        )
    }
}

/// The automatic level (paper section 5: settling uncertainty 0.3″).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LevelConfig {
    /// Where the level stands, site coordinates (only x and y matter). Default
    /// (0.6, −0.5) m: near the transmitter, as [`doc::model`](crate::doc::model) says.
    pub position: Vector3<f64>,
    /// Settling σ of the line of sight, radians. Default 0.3″; a levelled target's
    /// height error is this times its horizontal distance from the level.
    pub settling_sigma: f64,
}

impl Default for LevelConfig {
    fn default() -> Self {
        Self {
            position: Vector3::new(0.6, -0.5, 0.0),
            settling_sigma: 0.3 * ARCSEC,
        }
    }
}

/// The transmitter's stand and levelling base: how the postures are made.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StandConfig {
    /// Range `[min, max]` of the tilt of the spin axis from the vertical, radians;
    /// each posture draws its tilt uniformly in it and its direction uniformly around
    /// the circle. Default 0.5°–2°: what a levelling base allows (shared/data).
    pub tilt_range: [f64; 2],
    /// Heading of the transmitter about its spin axis when plumb, radians. Default 0.
    pub heading: f64,
    /// Half-width of the uniform spread of the heading between postures, radians.
    /// Default π: any heading (headings do not matter to the calibration, [`doc::model`](crate::doc::model)).
    pub heading_spread: f64,
    /// Distance of the levelling base's pivot below the transmitter origin, metres:
    /// tilting by `t` moves the origin sideways by about `pivot_below · t`. Default
    /// 0.10 m (a few millimetres at 2°, as in shared/data).
    pub pivot_below: f64,
}

impl Default for StandConfig {
    fn default() -> Self {
        Self {
            tilt_range: [0.5 * DEG, 2.0 * DEG],
            heading: 0.0,
            heading_spread: PI,
            pivot_below: 0.10,
        }
    }
}

/// How the true `R_TI` is chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum RotationTruth {
    /// A fixed rotation.
    Fixed(EulerZyx),
    /// Drawn per simulation: roll and pitch uniform in `±max_tilt`, yaw uniform on the
    /// circle.
    Random {
        /// Half-width of the roll and pitch range, radians.
        max_tilt: f64,
    },
}

impl Default for RotationTruth {
    /// roll 0.4°, pitch −0.2°, yaw 80°: an inclinometer mounted a fraction of a degree
    /// off the spin axis and turned arbitrarily about it, like shared/data's.
    fn default() -> Self {
        RotationTruth::Fixed(EulerZyx::new(0.4 * DEG, -0.2 * DEG, 80.0 * DEG))
    }
}

/// Everything that defines the simulated rig. `Default` is the rig of [`doc::model`](crate::doc::model) and
/// shared/data with the paper's noise (section 5); [`noise_free`](Self::noise_free)
/// turns every error source off.
///
/// Generic over the transmitter model `M` ([`SimTransmitter`]) and the tilt sensor `S`
/// ([`SimTiltSensor`]), by default the flat-fan [`FanTransmitter`] and the
/// [`Inclinometer`]: `RigConfig` alone is the rig of [`doc::model`](crate::doc::model), and
/// [`lighthouse`](RigConfig::lighthouse) lays one out for a Lighthouse station.
#[derive(Debug, Clone, PartialEq)]
pub struct RigConfig<M = FanTransmitter, S = Inclinometer> {
    /// Number of postures. Default 14 (the largest N of the paper's figure 4).
    pub postures: usize,
    /// The targets. Default: ten targets at 3–8 m around the transmitter, four of
    /// them levelled 0.2 m above the transmitter origin, heights −1.0…+1.5 m (the
    /// layout of shared/data).
    pub targets: Vec<TargetSpec>,
    /// The laser tracker.
    pub tracker: TrackerConfig,
    /// The automatic level.
    pub level: LevelConfig,
    /// The stand and levelling base.
    pub stand: StandConfig,
    /// The transmitter model and its scan-angle σ (`sigma`, default 2.6″/3).
    pub transmitter: M,
    /// The tilt sensor and its σ per axis (named after the default sensor: the
    /// inclinometer, `sigma` 2″, range ±10°).
    pub inclinometer: S,
    /// The true `R_TI`.
    pub r_ti: RotationTruth,
    /// Whether the mechanical adjustment is made (and its reading put in the dataset).
    /// Default true.
    pub mechanical: bool,
    /// σ of each axis of the mechanical-adjustment reading (level and tilt sensor
    /// combined), in the reading's unit (radians for the inclinometer, g for the
    /// accelerometer). Default 2″ (paper section 5).
    pub mechanical_sigma: f64,
}

impl Default for RigConfig {
    fn default() -> Self {
        Self::with_models(FanTransmitter::typical(), Inclinometer::default())
    }
}

impl<M: SimTransmitter, S: SimTiltSensor> RigConfig<M, S> {
    /// The rig of [`doc::model`](crate::doc::model) ([`RigConfig::default`]'s targets, tracker, level and stand)
    /// with this transmitter and tilt sensor; the mechanical-adjustment σ is the
    /// sensor's default σ per axis (2″ for the inclinometer, as the paper's).
    pub fn with_models(transmitter: M, sensor: S) -> Self {
        let t = |id, x, y, z, lev| TargetSpec::new(id, x, y, z, lev);
        Self {
            postures: 14,
            targets: vec![
                t("P01", 2.544, -1.590, 0.2, true),
                t("P02", 5.586, 0.390, 1.5, false),
                t("P03", 3.398, 2.468, -0.6, false),
                t("P04", 2.281, 7.459, 0.2, true),
                t("P05", -1.139, 3.309, 0.9, false),
                t("P06", -5.178, 3.762, 0.2, true),
                t("P07", -7.989, 0.419, -1.0, false),
                t("P08", -3.932, -2.753, 1.2, false),
                t("P09", -2.017, -6.599, 0.2, true),
                t("P10", 0.910, -3.172, -0.3, false),
            ],
            tracker: TrackerConfig::default(),
            level: LevelConfig::default(),
            stand: StandConfig::default(),
            mechanical_sigma: sensor.default_sigma(),
            transmitter,
            inclinometer: sensor,
            r_ti: RotationTruth::default(),
            mechanical: true,
        }
    }

    /// A rig laid out for a station with a limited field of view (a Lighthouse v2
    /// base station sweeps ±75° × ±55°): ten targets in front of the transmitter
    /// (`x_T` forward), 2.5–6.5 m away within ±50° of azimuth and ±25° of elevation,
    /// four of them levelled 0.2 m above its origin, and a stand whose heading varies
    /// by ±5° only, so that every target stays in view in every posture.
    pub fn lighthouse(transmitter: M, sensor: S) -> Self {
        let t = |id, x, y, z, lev| TargetSpec::new(id, x, y, z, lev);
        let mut c = Self::with_models(transmitter, sensor);
        c.targets = vec![
            t("P01", 3.0, -1.8, 0.2, true),
            t("P02", 5.5, 0.4, 1.5, false),
            t("P03", 3.4, 2.0, -0.6, false),
            t("P04", 4.2, 4.1, 0.2, true),
            t("P05", 2.6, 0.9, 0.9, false),
            t("P06", 6.0, -2.5, 0.2, true),
            t("P07", 4.8, -3.9, -1.0, false),
            t("P08", 3.9, 2.9, 1.2, false),
            t("P09", 2.5, -0.4, 0.2, true),
            t("P10", 5.8, 2.2, -0.3, false),
        ];
        c.stand.heading_spread = 5.0 * DEG;
        c
    }

    /// The same rig with every error source off (all σ = 0): the dataset is then exact
    /// and a calibration must recover the truth. The dataset still declares the
    /// default noise model (the solvers' weights).
    pub fn noise_free(mut self) -> Self {
        self.tracker.angular_sigma = 0.0;
        self.tracker.angular_sigma_per_m = 0.0;
        self.tracker.distance_sigma = 0.0;
        self.tracker.distance_sigma_per_m = 0.0;
        self.level.settling_sigma = 0.0;
        self.transmitter = self.transmitter.with_scan_angle_sigma(0.0);
        self.inclinometer = self.inclinometer.noise_free();
        self.mechanical_sigma = 0.0;
        self
    }

    /// The same rig with `n` postures.
    pub fn with_postures(mut self, n: usize) -> Self {
        self.postures = n;
        self
    }

    /// The same rig with or without the mechanical adjustment.
    pub fn with_mechanical(mut self, mechanical: bool) -> Self {
        self.mechanical = mechanical;
        self
    }

    /// Checks every setting.
    ///
    /// # Errors
    /// [`SimError::BadConfig`] naming the first setting out of its domain: a negative
    /// or non-finite σ, a tilt range outside `0 ≤ min ≤ max < 10°`, fewer than three
    /// levelled targets, duplicate ids, non-finite positions.
    pub fn validate(&self) -> Result<(), SimError> {
        if self.postures > 100_000 {
            return Err(SimError::config("postures", "at most 100000 postures"));
        }
        let sig = [
            ("rig.tracker.angular_sigma", self.tracker.angular_sigma),
            (
                "rig.tracker.angular_sigma_per_m",
                self.tracker.angular_sigma_per_m,
            ),
            ("rig.tracker.distance_sigma", self.tracker.distance_sigma),
            (
                "rig.tracker.distance_sigma_per_m",
                self.tracker.distance_sigma_per_m,
            ),
            ("rig.level.settling_sigma", self.level.settling_sigma),
            ("rig.transmitter.sigma", self.transmitter.scan_angle_sigma()),
            ("rig.inclinometer.sigma", self.inclinometer.noise_sigma()),
            ("rig.mechanical_sigma", self.mechanical_sigma),
        ];
        for (item, v) in sig {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(SimError::config(
                    item,
                    format!("{v} is not a non-negative finite σ"),
                ));
            }
        }
        let [lo, hi] = self.stand.tilt_range;
        if !(lo >= 0.0 && lo <= hi && hi < 10.0 * DEG) {
            return Err(SimError::config(
                "rig.stand.tilt_range",
                format!(
                    "[{:.4}°, {:.4}°] is not a range with 0 ≤ min ≤ max < 10°",
                    lo / DEG,
                    hi / DEG
                ),
            ));
        }
        for (item, v) in [
            ("rig.stand.heading", self.stand.heading),
            ("rig.stand.heading_spread", self.stand.heading_spread),
            ("rig.stand.pivot_below", self.stand.pivot_below),
            ("rig.tracker.heading", self.tracker.heading),
            ("rig.tracker.tilt", self.tracker.tilt.x),
            ("rig.tracker.tilt", self.tracker.tilt.y),
        ] {
            if !v.is_finite() {
                return Err(SimError::config(item, "not a finite number"));
            }
        }
        if self.stand.heading_spread < 0.0 {
            return Err(SimError::config(
                "rig.stand.heading_spread",
                "must not be negative",
            ));
        }
        for (item, v) in [
            ("rig.tracker.position", &self.tracker.position),
            ("rig.level.position", &self.level.position),
        ] {
            if v.iter().any(|x| !x.is_finite()) {
                return Err(SimError::config(item, "not a finite point"));
            }
        }
        match self.r_ti {
            RotationTruth::Fixed(e) => {
                if ![e.roll, e.pitch, e.yaw].iter().all(|x| x.is_finite()) {
                    return Err(SimError::config("rig.r_ti", "non-finite Euler angle"));
                }
            }
            RotationTruth::Random { max_tilt } => {
                if !(0.0..5.0 * DEG).contains(&max_tilt) {
                    return Err(SimError::config(
                        "rig.r_ti.max_tilt",
                        format!("{max_tilt} rad is not in [0, 5°)"),
                    ));
                }
            }
        }
        let mut ids: Vec<&str> = Vec::with_capacity(self.targets.len());
        for t in &self.targets {
            if t.position.iter().any(|x| !x.is_finite()) {
                return Err(SimError::config(
                    format!("rig.targets {}", t.id),
                    "position not finite",
                ));
            }
            if ids.contains(&t.id.as_str()) {
                return Err(SimError::config(
                    format!("rig.targets {}", t.id),
                    "duplicate id",
                ));
            }
            ids.push(&t.id);
        }
        let lev = self.targets.iter().filter(|t| t.levelled).count();
        if lev < 3 {
            return Err(SimError::config(
                "rig.targets",
                format!("{lev} levelled targets, at least 3 needed to define H"),
            ));
        }
        Ok(())
    }

    /// The noise model the dataset declares (without the tilt of H, which
    /// [`Rig::declared_noise`](super::Rig::declared_noise) adds): the rig's σ, where one is zero the
    /// default of [`NoiseModel`] (so that a noise-free dataset is weighted like a real
    /// one). The target σ is the rms, over the targets and their three coordinates, of
    /// the tracker's σ at each target's distance.
    pub fn declared_noise(&self) -> NoiseModel {
        let d = NoiseModel::default();
        let or = |v: f64, def: f64| if v > 0.0 { v } else { def };
        let mut acc = 0.0;
        let mut n = 0usize;
        for t in &self.targets {
            let dist = (t.position - self.tracker.position).norm();
            let (sa, sr) = self.tracker.sigmas(dist);
            acc += (2.0 * sa * sa + sr * sr) / 3.0;
            n += 1;
        }
        let target = if n > 0 { (acc / n as f64).sqrt() } else { 0.0 };
        let mut noise = NoiseModel {
            scan_angle: or(self.transmitter.scan_angle_sigma(), d.scan_angle),
            inclinometer: d.inclinometer,
            mechanical_adjustment: or(self.mechanical_sigma, self.inclinometer.default_sigma()),
            target: or(target, d.target),
            horizontal_frame: 0.0,
        };
        self.inclinometer.declare_noise(&mut noise);
        noise
    }
}
