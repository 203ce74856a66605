//! The simulated calibration rig of MODEL.md (paper sections 3.3 and 5).
//!
//! A transmitter stands on a levelling base among targets. A laser tracker (frame L)
//! measures the targets; an automatic level brought some of them to one height; the
//! horizontal frame H is built from the measured levelled points
//! ([`HorizontalFrame::from_levelled_points`]). The transmitter is then tilted through
//! the levelling base into N postures; in each, it scans every target (two fans) and the
//! inclinometer is read. Optionally the spin axis is first made plumb (the mechanical
//! adjustment, paper section 3.2) and the inclinometer read then.
//!
//! Every error source of MODEL.md is drawn, each with the paper's magnitude by default
//! (section 5) and configurable in [`RigConfig`]:
//!
//! | source | default 1σ | where |
//! |---|---|---|
//! | tracker, each transverse axis | (15 µm + 6 µm/m · D)/2 | [`TrackerConfig`] |
//! | tracker interferometer (line of sight) | (0.4 µm + 0.3 µm/m · D)/2 | [`TrackerConfig`] |
//! | automatic level settling | 0.3″ × distance from the level | [`LevelConfig`] |
//! | scan angle | 2.6″/3 | [`RigConfig::transmitter`] (`sigma`) |
//! | inclinometer, each axis | 2″ | [`RigConfig::inclinometer`] (`sigma`) |
//! | mechanical adjustment, each axis | 2″ | [`RigConfig::mechanical_sigma`] |
//!
//! The level and tracker errors of the levelled points tilt the estimated H as a whole;
//! that tilt is common to every posture of one simulation (one Monte Carlo trial).
//!
//! # Frames of the simulation
//! The rig is laid out in *site coordinates*: metres, `z` up (exactly against gravity),
//! origin at the transmitter's nominal origin (on the spin axis, the transmitter
//! plumb). The **true H** is the frame that the construction of MODEL.md gives from the
//! noise-free levelled points (their centroid, `x_H` the horizontal projection of the
//! tracker's `x_L`): it differs from the site frame by a rotation about the vertical and
//! a shift. Every truth ([`Truth`]) is expressed in the true H; the dataset's targets are
//! the *measured* points in the *estimated* H, as a user's would be.

use super::SimError;
use crate::calibration::{CalibrationDataset, NoiseModel, Observation, Posture, Target};
use crate::frames::{
    EulerZyx, Frame, HorizontalFrame, HorizontalFrameOptions, Point, Pose, Rotation, H, I, L, T,
};
use crate::sensors::{
    FanTransmitter, Inclinometer, RotaryLaserTransmitter, TiltReading, TiltSensor, ARCSEC,
};
use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use std::f64::consts::{PI, TAU};

/// The site frame (private): z up against gravity, origin at the transmitter's nominal
/// origin.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
struct Site;
impl Frame for Site {
    const NAME: &'static str = "site";
}

const DEG: f64 = PI / 180.0;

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

/// The laser tracker: where it stands and how well it measures (MODEL.md, "Horizontal
/// reference frame"; paper section 5). Each σ is half the MPE of the paper's tracker.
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
    /// (0.6, −0.5) m: near the transmitter, as MODEL.md says.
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
    /// Default π: any heading (headings do not matter to the calibration, MODEL.md).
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

/// Everything that defines the simulated rig. `Default` is the rig of MODEL.md and
/// shared/data with the paper's noise (section 5); [`noise_free`](Self::noise_free)
/// turns every error source off.
#[derive(Debug, Clone, PartialEq)]
pub struct RigConfig {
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
    pub transmitter: FanTransmitter,
    /// The inclinometer model and its σ (`sigma`, default 2″, range ±10°).
    pub inclinometer: Inclinometer,
    /// The true `R_TI`.
    pub r_ti: RotationTruth,
    /// Whether the mechanical adjustment is made (and its reading put in the dataset).
    /// Default true.
    pub mechanical: bool,
    /// σ of each axis of the mechanical-adjustment reading (level and inclinometer
    /// combined), radians. Default 2″ (paper section 5).
    pub mechanical_sigma: f64,
}

impl Default for RigConfig {
    fn default() -> Self {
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
            transmitter: FanTransmitter::typical(),
            inclinometer: Inclinometer::default(),
            r_ti: RotationTruth::default(),
            mechanical: true,
            mechanical_sigma: 2.0 * ARCSEC,
        }
    }
}

impl RigConfig {
    /// The same rig with every error source off (all σ = 0): the dataset is then exact
    /// and a calibration must recover the truth. The dataset still declares the
    /// default noise model (the solvers' weights).
    pub fn noise_free(mut self) -> Self {
        self.tracker.angular_sigma = 0.0;
        self.tracker.angular_sigma_per_m = 0.0;
        self.tracker.distance_sigma = 0.0;
        self.tracker.distance_sigma_per_m = 0.0;
        self.level.settling_sigma = 0.0;
        self.transmitter.sigma = 0.0;
        self.inclinometer.sigma = 0.0;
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
            ("rig.transmitter.sigma", self.transmitter.sigma),
            ("rig.inclinometer.sigma", self.inclinometer.sigma),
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
    /// [`Rig::declared_noise`] adds): the rig's σ, where one is zero the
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
        NoiseModel {
            scan_angle: or(self.transmitter.sigma, d.scan_angle),
            inclinometer: or(self.inclinometer.sigma, d.inclinometer),
            mechanical_adjustment: or(self.mechanical_sigma, d.mechanical_adjustment),
            target: or(target, d.target),
            horizontal_frame: 0.0,
        }
    }
}

/// The truth of a simulation (INTERFACE.md, `wmps simulate --truth`):
/// `{ "rotation": R_TI, "postures": [ { "rotation": R_HT, "translation": t_HT }, … ] }`,
/// the postures in the true H.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Truth {
    /// The true `R_TI`.
    #[serde(rename = "rotation")]
    pub r_ti: Rotation<T, I>,
    /// The true pose of every posture, `p_T = R_HT p_H + t_HT`, in the true H.
    pub postures: Vec<Pose<H, T>>,
}

impl Truth {
    /// As the file type of [`crate::io`] ([`io::write_truth`](crate::io::write_truth)
    /// writes INTERFACE.md's truth file from it).
    pub fn to_io(&self) -> crate::io::Truth {
        crate::io::Truth {
            rotation: self.r_ti,
            postures: self.postures.clone(),
        }
    }
}

/// One simulated calibration: the dataset a user would have, the truth, and the
/// covariance of the tilt of the estimated H.
#[derive(Debug, Clone, PartialEq)]
pub struct SimulatedCalibration {
    /// The dataset: the measured targets in the estimated H, the scan angles and
    /// readings of every posture, the mechanical-adjustment reading (if made) and the
    /// declared noise ([`RigConfig::declared_noise`]).
    pub dataset: CalibrationDataset,
    /// The truth.
    pub truth: Truth,
    /// First-order covariance (rad²) of the tilt `(ε_x, ε_y)` of the estimated H
    /// against the true one (`p_Ĥ = exp([ε]×) p_H`, the convention of
    /// [`CalibrationProblem::with_horizontal_tilt`](crate::calibration::CalibrationProblem::with_horizontal_tilt)),
    /// from the level and tracker errors of the levelled points; see
    /// [`Rig::horizontal_tilt_covariance`].
    pub horizontal_tilt_covariance: Matrix2<f64>,
    /// The tilt `(ε_x, ε_y)` this simulation actually drew, radians.
    pub horizontal_tilt: Vector2<f64>,
}

/// A standard-normal draw.
fn gauss<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    StandardNormal.sample(rng)
}

/// One realisation of the rig: the targets (with their level errors), the tracker's
/// measurements of them, the estimated H, and the true `R_TI`. Postures are then made
/// with [`stand_pose`](Self::stand_pose) and observed with [`observe`](Self::observe).
#[derive(Debug, Clone, PartialEq)]
pub struct Rig {
    config: RigConfig,
    /// Site → true H.
    pose_sh: Pose<Site, H>,
    /// The actual target positions (level errors included) in the true H.
    targets_h: Vec<Vector3<f64>>,
    /// The dataset's targets: measured, in the estimated H.
    targets_measured: Vec<Target>,
    r_ti: Rotation<T, I>,
    tilt_covariance: Matrix2<f64>,
    tilt: Vector2<f64>,
}

impl Rig {
    /// Draws one realisation of the rig: the true `R_TI` (if random), the level's
    /// settling errors, the tracker's errors, and builds the true and the estimated H.
    ///
    /// # Errors
    /// An invalid configuration; levelled targets that do not define a plane.
    pub fn sample<R: Rng + ?Sized>(config: &RigConfig, rng: &mut R) -> Result<Self, SimError> {
        config.validate()?;
        let r_ti: Rotation<T, I> = match config.r_ti {
            RotationTruth::Fixed(e) => Rotation::from_euler_zyx(e.roll, e.pitch, e.yaw),
            RotationTruth::Random { max_tilt } => {
                let u1: f64 = rng.random();
                let u2: f64 = rng.random();
                let u3: f64 = rng.random();
                Rotation::from_euler_zyx(
                    (2.0 * u1 - 1.0) * max_tilt,
                    (2.0 * u2 - 1.0) * max_tilt,
                    (2.0 * u3 - 1.0) * PI,
                )
            }
        };
        // The tracker: p_L = R_SL (p_S − o).
        let tr = &config.tracker;
        let body_l: Rotation<L, Site> = Rotation::rz(tr.heading)
            * Rotation::<L, L>::ry(tr.tilt.y)
            * Rotation::<L, L>::rx(tr.tilt.x);
        let r_sl = body_l.inverse();
        let pose_sl: Pose<Site, L> = Pose::new(r_sl, -(r_sl.matrix() * tr.position));
        // True H: the construction from the noise-free levelled points.
        let opts = HorizontalFrameOptions::default();
        let nominal_l: Vec<Point<L>> = config
            .targets
            .iter()
            .filter(|t| t.levelled)
            .map(|t| Point::from_nalgebra(pose_sl.transform(&t.position)))
            .collect();
        let h_true = HorizontalFrame::from_levelled_points(&nominal_l, &opts).map_err(|e| {
            SimError::Frame {
                item: "true horizontal frame".into(),
                source: e,
            }
        })?;
        let pose_sh = h_true.pose_lh * pose_sl;
        // Level settling errors: heights of the levelled targets.
        let mut actual_s = Vec::with_capacity(config.targets.len());
        for t in &config.targets {
            let mut p = t.position;
            if t.levelled {
                let dx = p.x - config.level.position.x;
                let dy = p.y - config.level.position.y;
                let d = (dx * dx + dy * dy).sqrt();
                p.z += config.level.settling_sigma * d * gauss(rng);
            }
            actual_s.push(p);
        }
        // Tracker measurements in L.
        let mut measured_l = Vec::with_capacity(actual_s.len());
        for p in &actual_s {
            let pl = pose_sl.transform(p);
            let d = pl.norm();
            let (sa, sr) = tr.sigmas(d);
            let (l, a1, a2) = line_of_sight_axes(&pl);
            let (g1, g2, g3) = (gauss(rng), gauss(rng), gauss(rng));
            measured_l.push(pl + l * (sr * g1) + a1 * (sa * g2) + a2 * (sa * g3));
        }
        let lev_meas: Vec<Point<L>> = config
            .targets
            .iter()
            .zip(&measured_l)
            .filter(|(t, _)| t.levelled)
            .map(|(_, p)| Point::from_nalgebra(*p))
            .collect();
        let h_est = HorizontalFrame::from_levelled_points(&lev_meas, &opts).map_err(|e| {
            SimError::Frame {
                item: "estimated horizontal frame".into(),
                source: e,
            }
        })?;
        let eps = h_true.pose_lh.rotation.local(&h_est.pose_lh.rotation);
        let targets_measured = config
            .targets
            .iter()
            .zip(&measured_l)
            .map(|(t, p)| Target {
                id: t.id.clone(),
                position: Point::from_nalgebra(h_est.pose_lh.transform(p)),
            })
            .collect();
        let targets_h = actual_s.iter().map(|p| pose_sh.transform(p)).collect();
        let mut rig = Self {
            config: config.clone(),
            pose_sh,
            targets_h,
            targets_measured,
            r_ti,
            tilt_covariance: Matrix2::zeros(),
            tilt: Vector2::new(eps.x, eps.y),
        };
        rig.tilt_covariance = rig.horizontal_tilt_covariance_of(&pose_sl);
        Ok(rig)
    }

    /// First-order covariance of the tilt of the estimated H (analytic, from the plane
    /// fit's geometry).
    ///
    /// With the levelled points at centred horizontal positions `(x_k, y_k)` (true H)
    /// and independent vertical errors `e_k` of variance
    /// `σ_k² = (σ_level · D_k)² + z_Hᵀ C_k z_H` (the level's settling over the
    /// distance `D_k` from the level, and the vertical part of the tracker's error
    /// covariance `C_k = σ_a² (I − l lᵀ) + σ_r² l lᵀ` along its line of sight `l`),
    /// the fitted plane `z = a x + b y + c` has
    /// `Cov(a, b) = (AᵀA)⁻¹ Aᵀ Σ_e A (AᵀA)⁻¹`, `A = [x_k  y_k]`. The estimated `z_H`
    /// is `(−a, −b, 1)` in the true H, so `ε = (−b, a)` and
    /// `Cov(ε) = M Cov(a, b) Mᵀ`, `M = [0 −1; 1 0]`. Horizontal errors enter only at
    /// second order; the orthogonal and the vertical least-squares planes agree to
    /// first order.
    pub fn horizontal_tilt_covariance(&self) -> Matrix2<f64> {
        self.tilt_covariance
    }

    /// The noise model a dataset of this rig declares: the configuration's
    /// ([`RigConfig::declared_noise`]) with the tilt of H, `noise.horizontal_frame`,
    /// the rms of the two axes of [`horizontal_tilt_covariance`](Self::horizontal_tilt_covariance).
    pub fn declared_noise(&self) -> NoiseModel {
        let mut noise = self.config.declared_noise();
        noise.horizontal_frame = (self.tilt_covariance.trace() / 2.0).max(0.0).sqrt();
        noise
    }

    fn horizontal_tilt_covariance_of(&self, pose_sl: &Pose<Site, L>) -> Matrix2<f64> {
        let cfg = &self.config;
        let pose_hl = *pose_sl * self.pose_sh.inverse();
        let z_l = pose_hl.rotation.z_image();
        let lev: Vec<(Vector3<f64>, f64)> = cfg
            .targets
            .iter()
            .filter(|t| t.levelled)
            .map(|t| {
                let p_h = self.pose_sh.transform(&t.position);
                let dx = t.position.x - cfg.level.position.x;
                let dy = t.position.y - cfg.level.position.y;
                let s_level = cfg.level.settling_sigma * (dx * dx + dy * dy).sqrt();
                let pl = pose_sl.transform(&t.position);
                let (sa, sr) = cfg.tracker.sigmas(pl.norm());
                let l = pl.try_normalize(0.0).unwrap_or_else(Vector3::z);
                let c = (Matrix3::identity() - l * l.transpose()) * (sa * sa)
                    + l * l.transpose() * (sr * sr);
                let var = s_level * s_level + (z_l.transpose() * c * z_l)[(0, 0)];
                (p_h, var)
            })
            .collect();
        let n = lev.len().max(1) as f64;
        let centroid = lev.iter().fold(Vector3::zeros(), |a, (p, _)| a + p) / n;
        let mut ata = Matrix2::zeros();
        let mut atsa = Matrix2::zeros();
        for (p, var) in &lev {
            let a = Vector2::new(p.x - centroid.x, p.y - centroid.y);
            ata += a * a.transpose();
            atsa += a * a.transpose() * *var;
        }
        let Some(inv) = ata.try_inverse() else {
            return Matrix2::zeros();
        };
        let cab = inv * atsa * inv;
        let m = Matrix2::new(0.0, -1.0, 1.0, 0.0);
        let c = m * cab * m.transpose();
        (c + c.transpose()) * 0.5
    }

    /// The tilt `(ε_x, ε_y)` of the estimated H that this realisation drew, radians.
    pub fn horizontal_tilt(&self) -> Vector2<f64> {
        self.tilt
    }

    /// The true `R_TI`.
    pub fn r_ti(&self) -> Rotation<T, I> {
        self.r_ti
    }

    /// The configuration.
    pub fn config(&self) -> &RigConfig {
        &self.config
    }

    /// The targets as the dataset has them: measured, in the estimated H.
    pub fn measured_targets(&self) -> &[Target] {
        &self.targets_measured
    }

    /// The actual target positions (with the level's errors) in the true H.
    pub fn true_targets(&self) -> Vec<Point<H>> {
        self.targets_h
            .iter()
            .map(|p| Point::from_nalgebra(*p))
            .collect()
    }

    /// The true pose `R_HT, t_HT` of the transmitter with its spin axis tilted by
    /// `tilt` (radians) towards the site direction `direction` (radians from site x)
    /// and turned by `heading` about the spin axis: body orientation
    /// `B = Rot(e_z × d, tilt) · Rz(heading)` in site coordinates, origin
    /// `o = pivot + Rot(e_z × d, tilt) (0, 0, pivot_below)` (the stand tilts about the
    /// levelling base's pivot below the transmitter), `p_T = Bᵀ (p_site − o)`.
    pub fn stand_pose(&self, tilt: f64, direction: f64, heading: f64) -> Pose<H, T> {
        let axis = Vector3::new(-direction.sin(), direction.cos(), 0.0);
        let tilt_rot: Rotation<Site, Site> = Rotation::from_axis_angle(&axis, tilt);
        let body: Rotation<T, Site> = tilt_rot * Rotation::<T, Site>::rz(heading);
        let lever = Vector3::new(0.0, 0.0, self.config.stand.pivot_below);
        let origin = tilt_rot.matrix() * lever - lever;
        let r_st = body.inverse();
        let pose_st: Pose<Site, T> = Pose::new(r_st, -(r_st.matrix() * origin));
        pose_st * self.pose_sh.inverse()
    }

    /// A random posture of the stand: tilt uniform in the configured range, direction
    /// uniform on the circle, heading uniform within the configured spread.
    pub fn random_stand_pose<R: Rng + ?Sized>(&self, rng: &mut R) -> Pose<H, T> {
        let [lo, hi] = self.config.stand.tilt_range;
        let u1: f64 = rng.random();
        let u2: f64 = rng.random();
        let u3: f64 = rng.random();
        let tilt = lo + (hi - lo) * u1;
        let dir = TAU * u2;
        let heading =
            self.config.stand.heading + self.config.stand.heading_spread * (2.0 * u3 - 1.0);
        self.stand_pose(tilt, dir, heading)
    }

    /// What the transmitter and inclinometer record at the true pose `pose`: the scan
    /// angles of every target by both fans, each with Gaussian noise of the
    /// transmitter's σ (wrapped to [0, 2π)), and the reading of
    /// `R_HI = R_TI · R_HT` with the inclinometer's σ on each axis.
    ///
    /// # Errors
    /// A fan that cannot reach a target; a reading outside the inclinometer's range.
    pub fn observe<R: Rng + ?Sized>(
        &self,
        pose: &Pose<H, T>,
        rng: &mut R,
    ) -> Result<Posture, SimError> {
        let tx = &self.config.transmitter;
        let mut observations = Vec::with_capacity(self.targets_h.len());
        for (k, p) in self.targets_h.iter().enumerate() {
            let p_t = pose.transform(p);
            let mut angles = [None, None];
            for (m, a) in angles.iter_mut().enumerate() {
                let th = tx.scan_angle(m, &p_t).map_err(|e| SimError::Sensor {
                    item: format!("target {}", self.targets_measured[k].id),
                    source: e,
                })?;
                let noisy = (th + tx.sigma * gauss(rng)).rem_euclid(TAU);
                *a = Some(if noisy >= TAU { 0.0 } else { noisy });
            }
            observations.push(Observation { target: k, angles });
        }
        let r_hi = self.r_ti * pose.rotation;
        let inclinometer =
            self.noisy_reading(&r_hi.z_image(), self.config.inclinometer.sigma, rng)?;
        Ok(Posture {
            observations,
            inclinometer,
        })
    }

    /// The inclinometer reading of the mechanical adjustment (paper section 3.2, eq. 5):
    /// the spin axis made plumb (`u_T = e_z` exactly), so `u_I = R_TI e_z`, read with
    /// the combined σ ([`RigConfig::mechanical_sigma`]) on each axis.
    ///
    /// # Errors
    /// A reading outside the inclinometer's range.
    pub fn mechanical_reading<R: Rng + ?Sized>(
        &self,
        rng: &mut R,
    ) -> Result<TiltReading, SimError> {
        self.noisy_reading(&self.r_ti.z_image(), self.config.mechanical_sigma, rng)
    }

    fn noisy_reading<R: Rng + ?Sized>(
        &self,
        up_i: &Vector3<f64>,
        sigma: f64,
        rng: &mut R,
    ) -> Result<TiltReading, SimError> {
        let inc = &self.config.inclinometer;
        let sensor = |e| SimError::Sensor {
            item: "inclinometer".into(),
            source: e,
        };
        let r = inc.reading_from_up(up_i).map_err(sensor)?;
        let noisy = TiltReading::new(r.alpha + sigma * gauss(rng), r.beta + sigma * gauss(rng));
        inc.validate(&noisy).map_err(sensor)?;
        Ok(noisy)
    }

    /// A dataset of these postures: scan angles and readings drawn by
    /// [`observe`](Self::observe), the mechanical-adjustment reading (if configured)
    /// drawn last.
    ///
    /// # Errors
    /// As [`observe`](Self::observe).
    pub fn dataset<R: Rng + ?Sized>(
        &self,
        poses: &[Pose<H, T>],
        rng: &mut R,
    ) -> Result<CalibrationDataset, SimError> {
        let mut postures = Vec::with_capacity(poses.len());
        for (n, pose) in poses.iter().enumerate() {
            postures.push(self.observe(pose, rng).map_err(|e| prefix(e, n))?);
        }
        let mechanical_adjustment = if self.config.mechanical {
            Some(self.mechanical_reading(rng)?)
        } else {
            None
        };
        let mut transmitter = self.config.transmitter.clone();
        transmitter.sigma = self.config.declared_noise().scan_angle;
        Ok(CalibrationDataset {
            transmitter,
            tilt_sensor: Inclinometer::default(),
            targets: self.targets_measured.clone(),
            postures,
            mechanical_adjustment,
            noise: self.declared_noise(),
        })
    }
}

/// Names the posture (0-based `n`, counted from 1 in the message) in a sensor error.
fn prefix(e: SimError, n: usize) -> SimError {
    match e {
        SimError::Sensor { item, source } => SimError::Sensor {
            item: format!("posture {}, {item}", n + 1),
            source,
        },
        other => other,
    }
}

/// The line of sight `l` to `p` (from the origin) and two unit axes transverse to it.
fn line_of_sight_axes(p: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
    let l = p.try_normalize(0.0).unwrap_or_else(Vector3::x);
    let helper = if l.z.abs() < 0.9 {
        Vector3::z()
    } else {
        Vector3::x()
    };
    let a1 = l.cross(&helper).normalize();
    let a2 = l.cross(&a1);
    (l, a1, a2)
}

/// Simulates one calibration with `config`, drawing every error source from `rng`:
/// [`Rig::sample`], then `config.postures` random stand poses
/// ([`Rig::random_stand_pose`]), each observed ([`Rig::observe`]), then the mechanical
/// reading. The draws come in this fixed order, so a seed fixes the result.
///
/// # Errors
/// As [`Rig::sample`] and [`Rig::observe`].
pub fn simulate<R: Rng + ?Sized>(
    config: &RigConfig,
    rng: &mut R,
) -> Result<SimulatedCalibration, SimError> {
    let rig = Rig::sample(config, rng)?;
    let mut poses = Vec::with_capacity(config.postures);
    let mut postures = Vec::with_capacity(config.postures);
    for n in 0..config.postures {
        let pose = rig.random_stand_pose(rng);
        postures.push(rig.observe(&pose, rng).map_err(|e| prefix(e, n))?);
        poses.push(pose);
    }
    let mechanical_adjustment = if config.mechanical {
        Some(rig.mechanical_reading(rng)?)
    } else {
        None
    };
    let noise = rig.declared_noise();
    let mut transmitter = config.transmitter.clone();
    transmitter.sigma = noise.scan_angle;
    Ok(SimulatedCalibration {
        dataset: CalibrationDataset {
            transmitter,
            tilt_sensor: Inclinometer::default(),
            targets: rig.targets_measured.clone(),
            postures,
            mechanical_adjustment,
            noise,
        },
        truth: Truth {
            r_ti: rig.r_ti,
            postures: poses,
        },
        horizontal_tilt_covariance: rig.tilt_covariance,
        horizontal_tilt: rig.tilt,
    })
}

/// [`simulate`] with a [`ChaCha8Rng`] seeded from `seed`: the same seed gives the same
/// simulation, on any machine.
///
/// ```
/// use wmps::sim::{simulate_seeded, RigConfig};
/// let a = simulate_seeded(&RigConfig::default().with_postures(6), 7)?;
/// let b = simulate_seeded(&RigConfig::default().with_postures(6), 7)?;
/// assert_eq!(a, b);
/// assert_eq!(a.dataset.postures.len(), 6);
/// # Ok::<(), wmps::sim::SimError>(())
/// ```
///
/// # Errors
/// As [`simulate`].
pub fn simulate_seeded(config: &RigConfig, seed: u64) -> Result<SimulatedCalibration, SimError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    simulate(config, &mut rng)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_free_scan_angles_lie_on_the_planes() {
        let cfg = RigConfig::default().noise_free().with_postures(3);
        let s = simulate_seeded(&cfg, 1).unwrap();
        let tx = &s.dataset.transmitter;
        for (pose, post) in s.truth.postures.iter().zip(&s.dataset.postures) {
            for o in &post.observations {
                let p = s.dataset.targets[o.target].position;
                let p_t = pose.transform(p.coords());
                for m in 0..2 {
                    let th = o.angles[m].unwrap();
                    let f = &tx.fan_planes()[m];
                    assert!(f.plane_residual(th, &p_t).abs() < 1e-12);
                    assert!(f.fan_side(th, &p_t) > 0.0);
                }
            }
        }
        assert_eq!(s.horizontal_tilt, Vector2::zeros());
    }

    #[test]
    fn tilts_are_in_range_and_origin_moves_a_little() {
        let cfg = RigConfig::default().noise_free().with_postures(50);
        let s = simulate_seeded(&cfg, 3).unwrap();
        let o0 = s.truth.postures[0].inverse().translation;
        for p in &s.truth.postures {
            let up_t = p.rotation.z_image();
            let tilt = up_t.z.acos();
            assert!(
                (0.5 * DEG - 1e-9..=2.0 * DEG + 1e-9).contains(&tilt),
                "{tilt}"
            );
            let o = p.inverse().translation;
            assert!((o - o0).norm() < 0.01);
        }
    }

    #[test]
    fn analytic_tilt_covariance_matches_sampling() {
        let cfg = RigConfig::default().with_postures(0);
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let n = 3000;
        let mut acc = Matrix2::zeros();
        let mut cov = Matrix2::zeros();
        for _ in 0..n {
            let rig = Rig::sample(&cfg, &mut rng).unwrap();
            let e = rig.horizontal_tilt();
            acc += e * e.transpose();
            cov = rig.horizontal_tilt_covariance();
        }
        acc /= n as f64;
        for k in 0..2 {
            let ratio = (acc[(k, k)] / cov[(k, k)]).sqrt();
            assert!((ratio - 1.0).abs() < 0.05, "axis {k}: ratio {ratio}");
        }
        assert!(cov[(0, 0)].sqrt() / ARCSEC > 0.05 && cov[(0, 0)].sqrt() / ARCSEC < 5.0);
    }
}
