//! The first generation of the sensor traits, [`TiltSensor`] and
//! [`RotaryLaserTransmitter`], kept for one release so that code written against them
//! still compiles (with a deprecation warning). Nothing in the crate uses them: the
//! plug-in points are [`TiltSensorModel`] and [`SweepModel`]. This module is deleted
//! in the next release.
#![allow(deprecated)]

use super::{
    FanPlane, FanTransmitter, Inclinometer, MultiFanTransmitter, ScanTiming, SensorError,
    TiltReading, TiltSensorModel, UpVector,
};
use crate::frames::{Rotation, H, I};
use nalgebra::{Matrix2, Matrix3x2, Vector3};

/// **Deprecated** — the tilt-sensor trait is [`TiltSensorModel`] (same method names;
/// `jacobian` is [`TiltSensorModel::up_jacobian`], 3 × n). An inclinometer-only trait of
/// the first release, implemented for [`Inclinometer`] by delegation to its
/// [`TiltSensorModel`] implementation.
#[deprecated(
    since = "0.1.0",
    note = "use `TiltSensorModel` (the only tilt-sensor trait the pipeline takes); \
            `jacobian` is `up_jacobian`"
)]
#[doc(hidden)]
pub trait TiltSensor {
    /// [`TiltSensorModel::validate`].
    fn validate(&self, reading: &TiltReading) -> Result<(), SensorError>;

    /// [`TiltSensorModel::up_vector`].
    fn up_vector(&self, reading: &TiltReading) -> Result<UpVector, SensorError>;

    /// [`TiltSensorModel::up_jacobian`] as a 3×2 matrix.
    fn jacobian(&self, reading: &TiltReading) -> Result<Matrix3x2<f64>, SensorError>;

    /// [`TiltSensorModel::reading_covariance`] as a 2×2 matrix.
    fn reading_covariance(&self) -> Matrix2<f64>;

    /// [`TiltSensorModel::attitude`].
    fn attitude(&self, reading: &TiltReading, psi: f64) -> Result<Rotation<H, I>, SensorError>;

    /// [`TiltSensorModel::predict`].
    fn predict(&self, attitude: &Rotation<H, I>) -> Result<TiltReading, SensorError> {
        self.reading_from_up(&attitude.z_image())
    }

    /// [`TiltSensorModel::reading_from_up`].
    fn reading_from_up(&self, up: &Vector3<f64>) -> Result<TiltReading, SensorError>;
}

/// Delegates to [`TiltSensorModel`] (the same numbers, bit for bit).
impl TiltSensor for Inclinometer {
    fn validate(&self, reading: &TiltReading) -> Result<(), SensorError> {
        TiltSensorModel::validate(self, reading)
    }
    fn up_vector(&self, reading: &TiltReading) -> Result<UpVector, SensorError> {
        TiltSensorModel::up_vector(self, reading)
    }
    fn jacobian(&self, reading: &TiltReading) -> Result<Matrix3x2<f64>, SensorError> {
        self.jacobian_2(reading)
    }
    fn reading_covariance(&self) -> Matrix2<f64> {
        self.covariance_2()
    }
    fn attitude(&self, reading: &TiltReading, psi: f64) -> Result<Rotation<H, I>, SensorError> {
        TiltSensorModel::attitude(self, reading, psi)
    }
    fn reading_from_up(&self, up: &Vector3<f64>) -> Result<TiltReading, SensorError> {
        TiltSensorModel::reading_from_up(self, up)
    }
}

/// **Deprecated** — the transmitter trait is [`SweepModel`] (`scan_angle`,
/// `scan_angles` and `scan_angle_sigma` have the same names; the fans of a flat-fan
/// model are [`SweepModel::flat_fans`] or the inherent `fan_planes()`, the plane at a
/// head angle [`SweepModel::local_plane`], the timing the public `timing` field). A
/// fan-plane trait of the first release, implemented for [`FanTransmitter`] and
/// [`MultiFanTransmitter`].
#[deprecated(
    since = "0.1.0",
    note = "use `SweepModel` (the only transmitter trait the pipeline takes); fans: \
            `fan_planes()`, the plane at a head angle: `local_plane`, timing: the `timing` field"
)]
#[doc(hidden)]
pub trait RotaryLaserTransmitter: Send + Sync {
    /// The fans, in order (fan 0 is "laser module 1").
    fn fans(&self) -> &[FanPlane];

    /// The head timing.
    fn timing(&self) -> ScanTiming;

    /// 1σ of one scan angle, radians.
    fn scan_angle_sigma(&self) -> f64;

    /// Fan `m`, or an error naming it.
    fn fan(&self, m: usize) -> Result<&FanPlane, SensorError> {
        let fans = self.fans();
        fans.get(m).ok_or(SensorError::NoSuchFan {
            fan: m,
            count: fans.len(),
        })
    }

    /// The plane `(normal, offset)` of fan `m` at head angle θ, in T.
    fn plane_at(&self, m: usize, theta: f64) -> Result<(Vector3<f64>, f64), SensorError> {
        let f = self.fan(m)?;
        Ok((f.normal_at(theta), f.offset()))
    }

    /// The scan angle at which fan `m` sweeps `p_T`.
    fn scan_angle(&self, m: usize, p_t: &Vector3<f64>) -> Result<f64, SensorError> {
        self.fan(m)?.scan_angle_indexed(m, p_t)
    }

    /// The scan angles of every fan at `p_T`.
    fn scan_angles(&self, p_t: &Vector3<f64>) -> Result<Vec<f64>, SensorError> {
        (0..self.fans().len())
            .map(|m| self.scan_angle(m, p_t))
            .collect()
    }
}

macro_rules! flat_fan_shim {
    ($($ty:ty),*) => {$(
        impl RotaryLaserTransmitter for $ty {
            fn fans(&self) -> &[FanPlane] {
                self.fan_planes()
            }
            fn timing(&self) -> ScanTiming {
                self.timing
            }
            fn scan_angle_sigma(&self) -> f64 {
                self.sigma
            }
        }
    )*};
}
flat_fan_shim!(FanTransmitter, MultiFanTransmitter);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensors::{SensorReading, SweepModel};

    #[test]
    fn old_tilt_trait_is_the_model_bit_for_bit() {
        let inc = Inclinometer::default();
        let r = TiltReading::new(0.031, -0.017);
        assert_eq!(
            TiltSensorModel::up_vector(&inc, &r).unwrap(),
            TiltSensor::up_vector(&inc, &r).unwrap()
        );
        let j2 = TiltSensor::jacobian(&inc, &r).unwrap();
        let jx = TiltSensorModel::up_jacobian(&inc, &r).unwrap();
        assert_eq!(jx.ncols(), 2);
        for i in 0..3 {
            for k in 0..2 {
                assert_eq!(jx[(i, k)], j2[(i, k)]);
            }
        }
        let att = TiltSensorModel::attitude(&inc, &r, 0.4).unwrap();
        assert_eq!(att, TiltSensor::attitude(&inc, &r, 0.4).unwrap());
        assert_eq!(
            TiltSensorModel::predict(&inc, &att).unwrap(),
            TiltSensor::predict(&inc, &att).unwrap()
        );
        let c = TiltSensorModel::reading_covariance(&inc);
        let c2 = TiltSensor::reading_covariance(&inc);
        assert_eq!(c[(0, 0)], inc.sigma * inc.sigma);
        assert_eq!((c[(0, 1)], c2[(0, 1)], c2[(1, 1)]), (0.0, 0.0, c[(1, 1)]));
        assert_eq!(
            TiltReading::from_components("inclinometer", &[0.1, 0.2]).unwrap(),
            TiltReading::new(0.1, 0.2)
        );
        let e = TiltReading::from_components("inclinometer", &[0.1]).unwrap_err();
        assert_eq!(
            e.to_string(),
            "inclinometer reading: expected 2 components (alpha, beta), got 1"
        );
    }

    #[test]
    fn old_transmitter_trait_is_the_sweep_model_bit_for_bit() {
        let tx = FanTransmitter::typical();
        let multi = MultiFanTransmitter::from(tx.clone());
        let p = Vector3::new(2.0, -3.0, 0.7);
        for m in 0..2 {
            let th = SweepModel::scan_angle(&tx, m, &p).unwrap();
            assert_eq!(RotaryLaserTransmitter::scan_angle(&tx, m, &p).unwrap(), th);
            assert_eq!(
                RotaryLaserTransmitter::scan_angle(&multi, m, &p).unwrap(),
                th
            );
            let (n, d) = tx.plane_at(m, th).unwrap();
            let pl = tx.local_plane(m, th).unwrap().unwrap();
            assert_eq!((n, d), (pl.normal, pl.offset));
        }
        assert_eq!(
            RotaryLaserTransmitter::scan_angles(&tx, &p).unwrap(),
            SweepModel::scan_angles(&tx, &p).unwrap()
        );
        assert_eq!(RotaryLaserTransmitter::fans(&tx), tx.fan_planes());
        assert_eq!(RotaryLaserTransmitter::timing(&multi), multi.timing);
        assert!(RotaryLaserTransmitter::fan(&tx, 2).is_err());
    }
}
