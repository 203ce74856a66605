//! What the transmitter and the tilt sensor record in a posture: scan angles of every
//! target by every fan, the tilt-sensor reading, the mechanical-adjustment reading —
//! each with its noise.

use super::{Rig, SimTiltSensor, SimTransmitter};
use crate::calibration::{CalibrationDataset, Observation, ObservationAngles, Posture};
use crate::frames::{Pose, H, T};
use crate::sim::SimError;
use nalgebra::Vector3;
use rand::Rng;
use std::f64::consts::TAU;

use super::config::gauss;

impl<M: SimTransmitter, S: SimTiltSensor> Rig<M, S> {
    /// What the transmitter and tilt sensor record at the true pose `pose`: the scan
    /// angles of every target by every fan, each with Gaussian noise of the
    /// transmitter's σ (wrapped to [0, 2π)), and the reading of `R_HI = R_TI · R_HT`
    /// with the sensor's σ on each axis.
    ///
    /// # Errors
    /// A fan that cannot reach a target; a reading the sensor refuses (out of range).
    pub fn observe<R: Rng + ?Sized>(
        &self,
        pose: &Pose<H, T>,
        rng: &mut R,
    ) -> Result<Posture<S::Reading, M::Angles>, SimError> {
        let cfg = &self.setup.config;
        let tx = &cfg.transmitter;
        let sigma = tx.scan_angle_sigma();
        let fans = tx.fan_count();
        let mut observations = Vec::with_capacity(self.targets_h.len());
        for (k, p) in self.targets_h.iter().enumerate() {
            let p_t = pose.transform(p);
            let Some(mut angles) = M::Angles::unseen(fans) else {
                return Err(SimError::config(
                    "rig.transmitter",
                    format!("{fans} fans do not fit the dataset's observations"),
                ));
            };
            for (m, a) in angles.as_mut().iter_mut().enumerate() {
                let th = tx.scan_angle(m, &p_t).map_err(|e| SimError::Sensor {
                    item: format!("target {}", cfg.targets[k].id),
                    source: e,
                })?;
                let noisy = (th + sigma * gauss(rng)).rem_euclid(TAU);
                *a = Some(if noisy >= TAU { 0.0 } else { noisy });
            }
            observations.push(Observation { target: k, angles });
        }
        let r_hi = self.r_ti * pose.rotation;
        let inclinometer = self.noisy_reading(&r_hi.z_image(), None, rng)?;
        Ok(Posture {
            observations,
            inclinometer,
        })
    }

    /// The tilt-sensor reading of the mechanical adjustment (paper section 3.2, eq. 5):
    /// the spin axis made plumb (`u_T = e_z` exactly), so `u_I = R_TI e_z`, read with
    /// the combined σ ([`RigConfig::mechanical_sigma`](super::RigConfig::mechanical_sigma))
    /// on each axis.
    ///
    /// # Errors
    /// A reading the sensor refuses.
    pub fn mechanical_reading<R: Rng + ?Sized>(&self, rng: &mut R) -> Result<S::Reading, SimError> {
        let s = self.setup.config.mechanical_sigma;
        self.noisy_reading(&self.r_ti.z_image(), Some(s), rng)
    }

    fn noisy_reading<R: Rng + ?Sized>(
        &self,
        up_i: &Vector3<f64>,
        sigma: Option<f64>,
        rng: &mut R,
    ) -> Result<S::Reading, SimError> {
        let sensor = &self.setup.sensor;
        let err = |e| SimError::Sensor {
            item: sensor.name().into(),
            source: e,
        };
        let r = sensor.reading_from_up(up_i).map_err(err)?;
        let noisy = self.setup.config.inclinometer.noisy(&r, sigma, rng);
        sensor.validate(&noisy).map_err(err)?;
        Ok(noisy)
    }

    /// A dataset of these postures: scan angles and readings drawn by
    /// [`observe`](Self::observe), the mechanical-adjustment reading (if configured)
    /// drawn last.
    ///
    /// # Errors
    /// As [`observe`](Self::observe).
    #[allow(clippy::type_complexity)]
    pub fn dataset<R: Rng + ?Sized>(
        &self,
        poses: &[Pose<H, T>],
        rng: &mut R,
    ) -> Result<CalibrationDataset<M, S, M::Angles>, SimError> {
        let mut postures = Vec::with_capacity(poses.len());
        for (n, pose) in poses.iter().enumerate() {
            postures.push(self.observe(pose, rng).map_err(|e| super::prefix(e, n))?);
        }
        let mechanical_adjustment = if self.setup.config.mechanical {
            Some(self.mechanical_reading(rng)?)
        } else {
            None
        };
        Ok(CalibrationDataset {
            transmitter: self.setup.transmitter.clone(),
            tilt_sensor: self.setup.sensor.clone(),
            targets: self.targets_measured.clone(),
            postures,
            mechanical_adjustment,
            noise: self.setup.noise,
        })
    }
}
