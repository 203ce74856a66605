//! The simulated calibration rig of [`doc::model`](crate::doc::model) (paper sections 3.3 and 5), for any
//! transmitter model and tilt sensor.
//!
//! A transmitter stands on a levelling base among targets. A laser tracker (frame L)
//! measures the targets; an automatic level brought some of them to one height; the
//! horizontal frame H is built from the measured levelled points
//! ([`HorizontalFrame::from_levelled_points`](crate::frames::HorizontalFrame::from_levelled_points)). The transmitter is then tilted through
//! the levelling base into N postures; in each, it scans every target (every fan) and
//! the tilt sensor is read. Optionally the spin axis is first made plumb (the mechanical
//! adjustment, paper section 3.2) and the inclinometer read then.
//!
//! Every error source of [`doc::model`](crate::doc::model) is drawn, each with the paper's magnitude by default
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
//! plumb). The **true H** is the frame that the construction of [`doc::model`](crate::doc::model) gives from the
//! noise-free levelled points (their centroid, `x_H` the horizontal projection of the
//! tracker's `x_L`): it differs from the site frame by a rotation about the vertical and
//! a shift. Every truth ([`Truth`]) is expressed in the true H; the dataset's targets are
//! the *measured* points in the *estimated* H, as a user's would be.

//!
//! # Files
//! - [`config`]: what defines the rig ([`RigConfig`]) and the simulation traits of the
//!   models ([`SimTransmitter`], [`SimTiltSensor`]);
//! - `reference`: the reference chain — site, tracker, level, true and estimated H;
//! - `stand`: the stand's postures ([`Rig::stand_pose`], [`Rig::random_stand_pose`]);
//! - `sensing`: scan angles and readings ([`Rig::observe`], [`Rig::mechanical_reading`],
//!   [`Rig::dataset`]).
//!
//! A configuration is checked and its fixed part computed once ([`RigSetup`]); each
//! realisation ([`RigSetup::sample`], [`RigSetup::simulate`]) then only draws.

pub mod config;
mod reference;
mod sensing;
mod stand;

pub use crate::io::Truth;
pub use config::{
    LevelConfig, RigConfig, RotationTruth, SimTiltSensor, SimTransmitter, StandConfig, TargetSpec,
    TrackerConfig,
};

use super::SimError;
use crate::calibration::{CalibrationDataset, NoiseModel, Target};
use crate::frames::{Point, Pose, Rotation, H, I, T};
use crate::sensors::{FanTransmitter, Inclinometer};
use nalgebra::{Matrix2, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use reference::{Chain, Site};
use std::sync::Arc;

/// One simulated calibration: the dataset a user would have, the truth, and the
/// covariance of the tilt of the estimated H.
#[derive(Debug, Clone, PartialEq)]
pub struct SimulatedCalibration<M: SimTransmitter = FanTransmitter, S: SimTiltSensor = Inclinometer>
{
    /// The dataset: the measured targets in the estimated H, the scan angles and
    /// readings of every posture, the mechanical-adjustment reading (if made), the
    /// declared noise ([`RigConfig::declared_noise`]), the transmitter with the
    /// declared scan-angle σ and the declared sensor ([`SimTiltSensor::declared`]).
    pub dataset: CalibrationDataset<M, S, M::Angles>,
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

/// A checked configuration with everything it fixes before a draw: the tracker's pose,
/// the true H, the covariance of the estimated H's tilt, the declared noise, transmitter
/// and sensor. Make it once ([`new`](Self::new)) and draw many realisations
/// ([`sample`](Self::sample), [`simulate`](Self::simulate)): what a Monte Carlo does.
#[derive(Debug, Clone, PartialEq)]
pub struct RigSetup<M: SimTransmitter = FanTransmitter, S: SimTiltSensor = Inclinometer> {
    config: RigConfig<M, S>,
    chain: Chain,
    /// True H → site (the inverse of the chain's site → H).
    pose_hs: Pose<H, Site>,
    noise: NoiseModel,
    transmitter: M,
    sensor: S,
}

impl<M: SimTransmitter, S: SimTiltSensor> RigSetup<M, S> {
    /// Checks `config` and computes its fixed part.
    ///
    /// # Errors
    /// An invalid configuration ([`RigConfig::validate`]); levelled targets that do not
    /// define a plane.
    pub fn new(config: &RigConfig<M, S>) -> Result<Self, SimError> {
        config.validate()?;
        let chain = Chain::new(config)?;
        let mut noise = config.declared_noise();
        noise.horizontal_frame = (chain.tilt_covariance.trace() / 2.0).max(0.0).sqrt();
        Ok(Self {
            pose_hs: chain.pose_sh.inverse(),
            transmitter: config.transmitter.with_scan_angle_sigma(noise.scan_angle),
            sensor: config.inclinometer.declared(),
            noise,
            chain,
            config: config.clone(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &RigConfig<M, S> {
        &self.config
    }

    /// Draws one realisation of the rig (see [`Rig::sample`]).
    ///
    /// # Errors
    /// Measured levelled targets that do not define a plane.
    pub fn sample<R: Rng + ?Sized>(self: &Arc<Self>, rng: &mut R) -> Result<Rig<M, S>, SimError> {
        let d = self.chain.draw(&self.config, rng)?;
        Ok(Rig {
            setup: Arc::clone(self),
            targets_h: d.targets_h,
            targets_measured: d.targets_measured,
            r_ti: d.r_ti,
            tilt: d.tilt,
        })
    }

    /// Simulates one calibration (see [`simulate`]): the draws in the same order, so a
    /// seed gives the same result as [`simulate`] with this configuration.
    ///
    /// # Errors
    /// As [`simulate`].
    pub fn simulate<R: Rng + ?Sized>(
        self: &Arc<Self>,
        rng: &mut R,
    ) -> Result<SimulatedCalibration<M, S>, SimError> {
        let rig = self.sample(rng)?;
        let n_postures = self.config.postures;
        let mut poses = Vec::with_capacity(n_postures);
        let mut postures = Vec::with_capacity(n_postures);
        for n in 0..n_postures {
            let pose = rig.random_stand_pose(rng);
            postures.push(rig.observe(&pose, rng).map_err(|e| prefix(e, n))?);
            poses.push(pose);
        }
        let mechanical_adjustment = if self.config.mechanical {
            Some(rig.mechanical_reading(rng)?)
        } else {
            None
        };
        Ok(SimulatedCalibration {
            dataset: CalibrationDataset {
                transmitter: self.transmitter.clone(),
                tilt_sensor: self.sensor.clone(),
                targets: rig.targets_measured,
                postures,
                mechanical_adjustment,
                noise: self.noise,
            },
            truth: Truth {
                r_ti: rig.r_ti,
                postures: poses,
            },
            horizontal_tilt_covariance: self.chain.tilt_covariance,
            horizontal_tilt: rig.tilt,
        })
    }
}

/// One realisation of the rig: the targets (with their level errors), the tracker's
/// measurements of them, the estimated H, and the true `R_TI`. Postures are then made
/// with [`stand_pose`](Self::stand_pose) and observed with [`observe`](Self::observe).
#[derive(Debug, Clone, PartialEq)]
pub struct Rig<M: SimTransmitter = FanTransmitter, S: SimTiltSensor = Inclinometer> {
    setup: Arc<RigSetup<M, S>>,
    /// The actual target positions (level errors included) in the true H.
    targets_h: Vec<Vector3<f64>>,
    /// The dataset's targets: measured, in the estimated H.
    targets_measured: Vec<Target>,
    r_ti: Rotation<T, I>,
    tilt: Vector2<f64>,
}

impl<M: SimTransmitter, S: SimTiltSensor> Rig<M, S> {
    /// Draws one realisation of the rig: the true `R_TI` (if random), the level's
    /// settling errors, the tracker's errors, and builds the true and the estimated H.
    ///
    /// # Errors
    /// An invalid configuration; levelled targets that do not define a plane.
    pub fn sample<R: Rng + ?Sized>(
        config: &RigConfig<M, S>,
        rng: &mut R,
    ) -> Result<Self, SimError> {
        Arc::new(RigSetup::new(config)?).sample(rng)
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
        self.setup.chain.tilt_covariance
    }

    /// The noise model a dataset of this rig declares: the configuration's
    /// ([`RigConfig::declared_noise`]) with the tilt of H, `noise.horizontal_frame`,
    /// the rms of the two axes of [`horizontal_tilt_covariance`](Self::horizontal_tilt_covariance).
    pub fn declared_noise(&self) -> NoiseModel {
        self.setup.noise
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
    pub fn config(&self) -> &RigConfig<M, S> {
        &self.setup.config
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

/// Simulates one calibration with `config`, drawing every error source from `rng`:
/// [`Rig::sample`], then `config.postures` random stand poses
/// ([`Rig::random_stand_pose`]), each observed ([`Rig::observe`]), then the mechanical
/// reading. The draws come in this fixed order, so a seed fixes the result.
///
/// # Errors
/// As [`Rig::sample`] and [`Rig::observe`].
pub fn simulate<M: SimTransmitter, S: SimTiltSensor, R: Rng + ?Sized>(
    config: &RigConfig<M, S>,
    rng: &mut R,
) -> Result<SimulatedCalibration<M, S>, SimError> {
    Arc::new(RigSetup::new(config)?).simulate(rng)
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
pub fn simulate_seeded<M: SimTransmitter, S: SimTiltSensor>(
    config: &RigConfig<M, S>,
    seed: u64,
) -> Result<SimulatedCalibration<M, S>, SimError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    simulate(config, &mut rng)
}

#[cfg(test)]
mod tests {
    use super::config::DEG;
    use super::*;
    use crate::sensors::ARCSEC;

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
