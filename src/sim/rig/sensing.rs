//! What the transmitter and the tilt sensor record in a posture: scan angles of every
//! target by every fan, the tilt-sensor reading, the mechanical-adjustment reading —
//! each with its noise.

use super::{Rig, SimTiltSensor, SimTransmitter};
use crate::calibration::{CalibrationDataset, Observation, ObservationAngles, Posture};
use crate::frames::{Pose, H, T};
use crate::sensors::FanPlane;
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
            let err = |e| SimError::Sensor {
                item: format!("target {}", cfg.targets[k].id),
                source: e,
            };
            let slots = angles.as_mut();
            match tx.flat_fans() {
                // flat fans: one atan2 for both (the same angles bit for bit, the same
                // draws in the same order)
                Some(flat) if flat.len() == slots.len() => {
                    FanPlane::scan_angles_each(flat, &p_t, |m, th| {
                        slots[m] = Some(wrap_once(th + sigma * gauss(rng)));
                    })
                    .map_err(err)?;
                }
                _ => {
                    for (m, a) in slots.iter_mut().enumerate() {
                        let th = tx.scan_angle(m, &p_t).map_err(err)?;
                        *a = Some(wrap_once(th + sigma * gauss(rng)));
                    }
                }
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

/// `x.rem_euclid(2π)` (then 2π itself, where rounding gives it, as 0) for
/// `x ∈ (−2π, 4π)`, without the `fmod` call: bit for bit the same there, since
/// `x − 2π` is exact for `x ∈ [2π, 4π)` (Sterbenz) and `fmod` returns `x` itself for
/// `|x| < 2π`. A scan angle in `[0, 2π)` plus noise far below 2π always lies there;
/// anything else takes `rem_euclid`.
#[inline]
fn wrap_once(x: f64) -> f64 {
    let r = if (0.0..TAU).contains(&x) {
        x
    } else if (TAU..2.0 * TAU).contains(&x) {
        x - TAU
    } else if x < 0.0 && x > -TAU {
        x + TAU
    } else {
        x.rem_euclid(TAU)
    };
    if r >= TAU {
        0.0
    } else {
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_once_is_rem_euclid_bit_for_bit() {
        let tiny = f64::MIN_POSITIVE;
        let mut xs = vec![0.0, -0.0, tiny, -tiny, TAU, -TAU, 2.0 * TAU, 1e300, -1e300];
        for k in 0..20_000 {
            let t = (k as f64) * 0.000_731 - 7.0;
            xs.extend([t, t.next_up(), t.next_down()]);
        }
        xs.extend([TAU.next_down(), TAU.next_up(), (-TAU).next_up(), -1e-300]);
        for x in xs {
            let want = {
                let r = x.rem_euclid(TAU);
                if r >= TAU {
                    0.0
                } else {
                    r
                }
            };
            assert_eq!(wrap_once(x).to_bits(), want.to_bits(), "{x:e}");
        }
        assert!(wrap_once(f64::NAN).is_nan());
    }
}
