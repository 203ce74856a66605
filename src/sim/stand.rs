//! A drifting stand for the tracker (issue 12): a transmitter whose pose drifts by a
//! random walk in tilt, heading and position, seen by reference receivers, with a
//! knock at a stated time and a reference receiver that moves at a stated time;
//! epochs with the model's scan-angle noise and the tilt sensor's noise.
//!
//! The truth follows the tracker's motion model exactly ([`crate::tracking`]): at every
//! step `Δt = 1 / rate`, `R_TH ← exp([ω]×) R_TH`, `ω ~ N(0, diag(q_t, q_t, q_h) Δt)`
//! (in H), and the origin `o_H ← o_H + Δo`, `Δo ~ N(0, q_p Δt I)`; `R_HT = R_THᵀ`,
//! `t_HT = −R_HT o_H`. Scan angles get `N(0, σ_θ²)` (the model's
//! [`scan_angle_sigma`](crate::sensors::SweepModel::scan_angle_sigma); the paper's
//! 0.87″ for [`FanTransmitter::typical`](crate::sensors::FanTransmitter::typical)),
//! tilt readings the sensor's own noise ([`SimTiltSensor::noisy`]).

use super::rig::SimTiltSensor;
use super::SimError;
use crate::frames::{Pose, Rotation, H, I, T};
use crate::sensors::SweepModel;
use crate::tracking::{Epoch, ReferenceReceiver, StandMotion, Sweep};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use std::f64::consts::TAU;
use std::sync::Arc;

/// An epoch of the stand with the true pose at it.
pub type StandEpoch<R> = (Epoch<R>, Pose<H, T>);

/// A knock of the stand at a time: the transmitter turned by `rotation` (a rotation
/// vector in H, rad) and shifted by `shift` (m, in H).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Knock {
    /// When, s.
    pub time: f64,
    /// Rotation vector in H, rad.
    pub rotation: Vector3<f64>,
    /// Shift of the origin in H, m.
    pub shift: Vector3<f64>,
}

/// A reference receiver that moves at a time by `shift` (m, in H), its surveyed
/// position unchanged.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceMove {
    /// The reference's id.
    pub id: Arc<str>,
    /// When, s.
    pub time: f64,
    /// The shift, m in H.
    pub shift: Vector3<f64>,
}

/// The scenario of a drifting stand.
#[derive(Debug, Clone)]
#[non_exhaustive]
pub struct StandScenario<M, S> {
    /// The transmitter model (its σ is the scan-angle noise drawn).
    pub transmitter: M,
    /// The tilt sensor (its σ is the noise drawn).
    pub sensor: S,
    /// `R_TS` (the sensor's true mounting).
    pub r_ts: Rotation<T, I>,
    /// A constant bias of the tilt sensor: its readings are those of an up vector
    /// turned by this rotation vector (in the sensor frame, rad). Zero: no bias.
    pub tilt_bias: Vector3<f64>,
    /// The reference receivers at their surveyed positions (the truth unless
    /// `survey_error`).
    pub references: Vec<ReferenceReceiver>,
    /// Whether the true positions are drawn once from the survey covariances.
    pub survey_error: bool,
    /// The pose at time 0.
    pub initial: Pose<H, T>,
    /// The random walk.
    pub motion: StandMotion,
    /// Epochs per second.
    pub rate: f64,
    /// Whether each epoch carries a tilt reading.
    pub with_tilt: bool,
    /// A knock, if any.
    pub knock: Option<Knock>,
    /// A moving reference, if any.
    pub moved_reference: Option<ReferenceMove>,
}

impl<M, S> StandScenario<M, S> {
    /// A scenario without bias, knock or moving reference, surveyed positions exact,
    /// tilt readings at every epoch.
    pub fn new(
        transmitter: M,
        sensor: S,
        r_ts: Rotation<T, I>,
        references: Vec<ReferenceReceiver>,
        initial: Pose<H, T>,
        motion: StandMotion,
        rate: f64,
    ) -> Self {
        Self {
            transmitter,
            sensor,
            r_ts,
            tilt_bias: Vector3::zeros(),
            references,
            survey_error: false,
            initial,
            motion,
            rate,
            with_tilt: true,
            knock: None,
            moved_reference: None,
        }
    }
}

/// The drifting stand: draws epochs of a [`StandScenario`] one at a time (bounded
/// memory), with the true pose of each.
#[derive(Debug, Clone)]
pub struct DriftingStand<M, S> {
    scenario: StandScenario<M, S>,
    rng: ChaCha8Rng,
    r_th: Rotation<T, H>,
    origin: Vector3<f64>,
    positions: Vec<Vector3<f64>>,
    moved_slot: Option<usize>,
    step: u64,
    knocked: bool,
    moved: bool,
}

fn normal<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    StandardNormal.sample(rng)
}

impl<M: SweepModel, S: SimTiltSensor> DriftingStand<M, S> {
    /// The stand of `scenario`, seeded.
    ///
    /// # Errors
    /// [`SimError::BadConfig`] for a rate that is not positive, a refused motion or
    /// reference, a moving reference that is not among the references.
    pub fn new(scenario: StandScenario<M, S>, seed: u64) -> Result<Self, SimError> {
        let bad = |item: &str, reason: String| SimError::BadConfig {
            item: item.into(),
            reason,
        };
        if !(scenario.rate > 0.0) || !scenario.rate.is_finite() {
            return Err(bad(
                "stand.rate",
                format!("{} is not positive", scenario.rate),
            ));
        }
        scenario
            .motion
            .validate()
            .map_err(|e| bad("stand.motion", e.to_string()))?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut positions = Vec::with_capacity(scenario.references.len());
        for r in &scenario.references {
            r.validate()
                .map_err(|e| bad("stand.references", e.to_string()))?;
            let mut p = *r.position.coords();
            if scenario.survey_error {
                if let Some(ch) = (r.covariance + nalgebra::Matrix3::identity() * 1e-300).cholesky()
                {
                    let z = Vector3::new(normal(&mut rng), normal(&mut rng), normal(&mut rng));
                    p += ch.l() * z;
                }
            }
            positions.push(p);
        }
        let moved_slot = match &scenario.moved_reference {
            Some(m) => Some(
                scenario
                    .references
                    .iter()
                    .position(|r| r.id == m.id)
                    .ok_or_else(|| {
                        bad(
                            "stand.moved_reference",
                            format!("{} is not a reference", m.id),
                        )
                    })?,
            ),
            None => None,
        };
        let r_th = scenario.initial.rotation.inverse();
        let origin = -(r_th.transform(&scenario.initial.translation));
        Ok(Self {
            scenario,
            rng,
            r_th,
            origin,
            positions,
            moved_slot,
            step: 0,
            knocked: false,
            moved: false,
        })
    }

    /// The scenario.
    pub fn scenario(&self) -> &StandScenario<M, S> {
        &self.scenario
    }

    /// The true pose now.
    pub fn pose(&self) -> Pose<H, T> {
        let r_ht = self.r_th.inverse();
        Pose::new(r_ht, -(r_ht.transform(&self.origin)))
    }

    /// The true positions of the references now (H, m).
    pub fn true_positions(&self) -> &[Vector3<f64>] {
        &self.positions
    }

    /// The next epoch (the stand first drifts over one step; the knock and the
    /// reference's move apply from their times on) and the true pose at it.
    ///
    /// # Errors
    /// [`SimError::Sensor`] where the tilt sensor cannot read the attitude. A reference
    /// out of a fan's reach gives `None` for that angle, not an error.
    pub fn next_epoch(&mut self) -> Result<StandEpoch<S::Reading>, SimError> {
        let sc = &self.scenario;
        self.step += 1;
        let dt = 1.0 / sc.rate;
        let time = self.step as f64 * dt;
        let m = sc.motion;
        let w = Vector3::new(
            normal(&mut self.rng) * (m.tilt * dt).sqrt(),
            normal(&mut self.rng) * (m.tilt * dt).sqrt(),
            normal(&mut self.rng) * (m.heading * dt).sqrt(),
        );
        let s = (m.position * dt).sqrt();
        let d = Vector3::new(
            normal(&mut self.rng) * s,
            normal(&mut self.rng) * s,
            normal(&mut self.rng) * s,
        );
        self.r_th = Rotation::<H, H>::exp(&w) * self.r_th;
        self.origin += d;
        if let Some(k) = &sc.knock {
            if !self.knocked && time >= k.time {
                self.knocked = true;
                self.r_th = Rotation::<H, H>::exp(&k.rotation) * self.r_th;
                self.origin += k.shift;
            }
        }
        if let (Some(mv), Some(slot)) = (&sc.moved_reference, self.moved_slot) {
            if !self.moved && time >= mv.time {
                self.moved = true;
                self.positions[slot] += mv.shift;
            }
        }
        let pose = self.pose();
        let sigma = sc.transmitter.scan_angle_sigma();
        let mut sweeps = Vec::with_capacity(sc.references.len());
        for (r, p_h) in sc.references.iter().zip(&self.positions) {
            let p = pose.transform(p_h);
            let angles = (0..sc.transmitter.fan_count())
                .map(|f| {
                    sc.transmitter
                        .scan_angle(f, &p)
                        .ok()
                        .map(|a| (a + sigma * normal(&mut self.rng)).rem_euclid(TAU))
                })
                .collect();
            sweeps.push(Sweep::new(r.id.clone(), angles));
        }
        let tilt = if sc.with_tilt {
            let u_s = Rotation::<I, I>::exp(&sc.tilt_bias)
                .transform(&sc.r_ts.transform(&pose.rotation.z_image()));
            let clean = sc
                .sensor
                .reading_from_up(&u_s)
                .map_err(|source| SimError::Sensor {
                    item: format!("tilt reading at t = {time}"),
                    source,
                })?;
            Some(sc.sensor.noisy(&clean, None, &mut self.rng))
        } else {
            None
        };
        Ok((Epoch::new(time, sweeps, tilt), pose))
    }
}
