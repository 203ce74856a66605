//! The models a dataset names ([`doc::formats`, "Other models"](crate::doc::formats#other-models)), as dispatch enums: a
//! transmitter of any model ([`TransmitterModel`]) and a tilt sensor of any model
//! ([`TiltSensorKind`], reading [`TiltSensorReading`]). Each implements its trait by a
//! `match` over the variants (static dispatch, no `dyn`), so code generic over the
//! traits takes a dataset of any model the files know.

use super::tilt::{SensorReading, TiltSensorModel};
use super::{
    Accelerometer, AccelerometerReading, FanPlane, FanTransmitter, Inclinometer, LighthouseV2,
    MultiFanTransmitter, SensorError, SweepModel, SweepPlane, TiltReading, UpVector,
};
use crate::frames::{Rotation, H, I};
use crate::Invalid;
use nalgebra::{DMatrix, Matrix3xX, Vector3};

/// A transmitter of any model a dataset names: `"fan-plane"` (any number of flat fans)
/// or `"lighthouse-v2"`.
#[derive(Debug, Clone, PartialEq)]
pub enum TransmitterModel {
    /// Flat fans ([`doc::model`, "Rotary-laser transmitter"](crate::doc::model#rotary-laser-transmitter)), one or more.
    FanPlane(MultiFanTransmitter),
    /// A Lighthouse v2 base station ([`doc::model`, "Lighthouse v2 base station"](crate::doc::model#lighthouse-v2-base-station)).
    LighthouseV2(LighthouseV2),
}

impl TransmitterModel {
    /// The model's name in files: `"fan-plane"` or `"lighthouse-v2"`.
    pub fn name(&self) -> &'static str {
        match self {
            Self::FanPlane(_) => "fan-plane",
            Self::LighthouseV2(_) => "lighthouse-v2",
        }
    }

    /// Sets the 1σ of a scan angle (radians).
    pub fn set_scan_angle_sigma(&mut self, sigma: f64) {
        match self {
            Self::FanPlane(t) => t.sigma = sigma,
            Self::LighthouseV2(t) => t.sigma = sigma,
        }
    }
}

impl From<FanTransmitter> for TransmitterModel {
    fn from(t: FanTransmitter) -> Self {
        Self::FanPlane(t.into())
    }
}

impl From<MultiFanTransmitter> for TransmitterModel {
    fn from(t: MultiFanTransmitter) -> Self {
        Self::FanPlane(t)
    }
}

impl From<LighthouseV2> for TransmitterModel {
    fn from(t: LighthouseV2) -> Self {
        Self::LighthouseV2(t)
    }
}

macro_rules! dispatch {
    ($self:expr, $t:ident => $e:expr) => {
        match $self {
            TransmitterModel::FanPlane($t) => $e,
            TransmitterModel::LighthouseV2($t) => $e,
        }
    };
}

/// The variant's model, method by method.
impl SweepModel for TransmitterModel {
    fn fan_count(&self) -> usize {
        dispatch!(self, t => t.fan_count())
    }
    fn scan_angle_sigma(&self) -> f64 {
        dispatch!(self, t => SweepModel::scan_angle_sigma(t))
    }
    #[inline]
    fn scan_angle(&self, m: usize, p_t: &Vector3<f64>) -> Result<f64, SensorError> {
        dispatch!(self, t => SweepModel::scan_angle(t, m, p_t))
    }
    #[inline]
    fn scan_angle_with_gradient(
        &self,
        m: usize,
        p_t: &Vector3<f64>,
    ) -> Result<(f64, Vector3<f64>), SensorError> {
        dispatch!(self, t => t.scan_angle_with_gradient(m, p_t))
    }
    fn scan_angle_gradient(
        &self,
        m: usize,
        p_t: &Vector3<f64>,
    ) -> Result<Vector3<f64>, SensorError> {
        dispatch!(self, t => t.scan_angle_gradient(m, p_t))
    }
    fn local_plane(&self, m: usize, theta: f64) -> Result<Option<SweepPlane>, SensorError> {
        dispatch!(self, t => t.local_plane(m, theta))
    }
    fn flat_fans(&self) -> Option<&[FanPlane]> {
        dispatch!(self, t => t.flat_fans())
    }
}

/// A tilt sensor of any model a dataset names: `"inclinometer"` or `"accelerometer"`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TiltSensorKind {
    /// The two-axis inclinometer ([`doc::model`](crate::doc::model), paper eq. 2–3).
    Inclinometer(Inclinometer),
    /// The three-axis accelerometer ([`doc::model`, "Three-axis accelerometer"](crate::doc::model#three-axis-accelerometer)).
    Accelerometer(Accelerometer),
}

impl Default for TiltSensorKind {
    /// The default inclinometer.
    fn default() -> Self {
        Self::Inclinometer(Inclinometer::default())
    }
}

impl From<Inclinometer> for TiltSensorKind {
    fn from(s: Inclinometer) -> Self {
        Self::Inclinometer(s)
    }
}

impl From<Accelerometer> for TiltSensorKind {
    fn from(s: Accelerometer) -> Self {
        Self::Accelerometer(s)
    }
}

/// A reading of a [`TiltSensorKind`]: the variant matches the sensor's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TiltSensorReading {
    /// `(α, β)`, radians.
    Inclinometer(TiltReading),
    /// `(a_x, a_y, a_z)`, g.
    Accelerometer(AccelerometerReading),
}

impl From<TiltReading> for TiltSensorReading {
    fn from(r: TiltReading) -> Self {
        Self::Inclinometer(r)
    }
}

impl From<AccelerometerReading> for TiltSensorReading {
    fn from(r: AccelerometerReading) -> Self {
        Self::Accelerometer(r)
    }
}

impl TiltSensorReading {
    /// The name of the sensor this reading belongs to.
    pub fn sensor_name(&self) -> &'static str {
        match self {
            Self::Inclinometer(_) => "inclinometer",
            Self::Accelerometer(_) => "accelerometer",
        }
    }
}

/// The components of the variant: `[alpha, beta]` (rad) or `[ax, ay, az]` (g).
///
/// [`AXES`](SensorReading::AXES) is the union `alpha, beta, ax, ay, az`: the axes of one
/// reading depend on its variant (two or three components);
/// [`from_components`](SensorReading::from_components) takes two for an inclinometer
/// and three for an accelerometer reading.
impl SensorReading for TiltSensorReading {
    const AXES: &'static [&'static str] = &["alpha", "beta", "ax", "ay", "az"];
    fn components(&self) -> Vec<f64> {
        match self {
            Self::Inclinometer(r) => r.components(),
            Self::Accelerometer(r) => r.components(),
        }
    }
    fn from_components(sensor: &'static str, values: &[f64]) -> Result<Self, SensorError> {
        match values.len() {
            2 => TiltReading::from_components(sensor, values).map(Self::Inclinometer),
            3 => AccelerometerReading::from_components(sensor, values).map(Self::Accelerometer),
            got => Err(SensorError::ReadingLength {
                sensor,
                expected: 2,
                axes: &["alpha", "beta"],
                got,
            }),
        }
    }
}

impl TiltSensorKind {
    fn mismatch(&self, r: &TiltSensorReading) -> SensorError {
        SensorError::InvalidParameter {
            item: format!("{} reading", self.name()),
            reason: Box::new(Invalid::WrongReading {
                given: r.sensor_name(),
            }),
        }
    }
}

/// The variant's model, method by method; a reading of the other variant is an error
/// ([`SensorError::InvalidParameter`]) naming both.
impl TiltSensorModel for TiltSensorKind {
    type Reading = TiltSensorReading;

    fn name(&self) -> &'static str {
        match self {
            Self::Inclinometer(s) => TiltSensorModel::name(s),
            Self::Accelerometer(s) => s.name(),
        }
    }
    fn validate(&self, reading: &TiltSensorReading) -> Result<(), SensorError> {
        match (self, reading) {
            (Self::Inclinometer(s), TiltSensorReading::Inclinometer(r)) => {
                TiltSensorModel::validate(s, r)
            }
            (Self::Accelerometer(s), TiltSensorReading::Accelerometer(r)) => s.validate(r),
            _ => Err(self.mismatch(reading)),
        }
    }
    fn up_vector(&self, reading: &TiltSensorReading) -> Result<UpVector, SensorError> {
        match (self, reading) {
            (Self::Inclinometer(s), TiltSensorReading::Inclinometer(r)) => {
                TiltSensorModel::up_vector(s, r)
            }
            (Self::Accelerometer(s), TiltSensorReading::Accelerometer(r)) => s.up_vector(r),
            _ => Err(self.mismatch(reading)),
        }
    }
    fn up_jacobian(&self, reading: &TiltSensorReading) -> Result<Matrix3xX<f64>, SensorError> {
        match (self, reading) {
            (Self::Inclinometer(s), TiltSensorReading::Inclinometer(r)) => s.up_jacobian(r),
            (Self::Accelerometer(s), TiltSensorReading::Accelerometer(r)) => s.up_jacobian(r),
            _ => Err(self.mismatch(reading)),
        }
    }
    fn reading_covariance(&self) -> DMatrix<f64> {
        match self {
            Self::Inclinometer(s) => TiltSensorModel::reading_covariance(s),
            Self::Accelerometer(s) => s.reading_covariance(),
        }
    }
    fn attitude(
        &self,
        reading: &TiltSensorReading,
        psi: f64,
    ) -> Result<Rotation<H, I>, SensorError> {
        match (self, reading) {
            (Self::Inclinometer(s), TiltSensorReading::Inclinometer(r)) => {
                TiltSensorModel::attitude(s, r, psi)
            }
            (Self::Accelerometer(s), TiltSensorReading::Accelerometer(r)) => s.attitude(r, psi),
            _ => Err(self.mismatch(reading)),
        }
    }
    fn predict(&self, attitude: &Rotation<H, I>) -> Result<TiltSensorReading, SensorError> {
        match self {
            Self::Inclinometer(s) => TiltSensorModel::predict(s, attitude).map(Into::into),
            Self::Accelerometer(s) => s.predict(attitude).map(Into::into),
        }
    }
    fn reading_from_up(&self, up: &Vector3<f64>) -> Result<TiltSensorReading, SensorError> {
        match self {
            Self::Inclinometer(s) => TiltSensorModel::reading_from_up(s, up).map(Into::into),
            Self::Accelerometer(s) => s.reading_from_up(up).map(Into::into),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transmitter_model_dispatches_to_its_variant() {
        let fan = FanTransmitter::typical();
        let any = TransmitterModel::from(fan.clone());
        let p = Vector3::new(2.0, -3.0, 0.7);
        assert_eq!(any.fan_count(), 2);
        assert_eq!(any.name(), "fan-plane");
        for m in 0..2 {
            assert_eq!(
                any.scan_angle_with_gradient(m, &p).unwrap(),
                fan.scan_angle_with_gradient(m, &p).unwrap()
            );
            assert_eq!(
                any.local_plane(m, 0.3).unwrap(),
                fan.local_plane(m, 0.3).unwrap()
            );
        }
        let lh = LighthouseV2::ideal();
        let any = TransmitterModel::from(lh.clone());
        assert_eq!(any.name(), "lighthouse-v2");
        let q = Vector3::new(3.0, 0.5, 0.8);
        assert_eq!(
            SweepModel::scan_angle(&any, 1, &q).unwrap(),
            SweepModel::scan_angle(&lh, 1, &q).unwrap()
        );
        assert!(SweepModel::scan_angle(&any, 2, &q).is_err());
        let mut any = any;
        any.set_scan_angle_sigma(1e-5);
        assert_eq!(SweepModel::scan_angle_sigma(&any), 1e-5);
    }

    #[test]
    fn tilt_sensor_kind_dispatches_and_refuses_the_other_reading() {
        let inc = TiltSensorKind::default();
        let acc = TiltSensorKind::from(Accelerometer::default());
        let r = TiltSensorReading::from(TiltReading::new(0.01, -0.02));
        let a = TiltSensorReading::from(AccelerometerReading::new(0.01, -0.02, 0.9997));
        assert_eq!(
            inc.up_vector(&r).unwrap(),
            TiltSensorModel::up_vector(&Inclinometer::default(), &TiltReading::new(0.01, -0.02))
                .unwrap()
        );
        assert!(acc.up_vector(&a).is_ok());
        let e = acc.up_vector(&r).unwrap_err().to_string();
        assert_eq!(
            e,
            "accelerometer reading: an inclinometer reading was given"
        );
        assert!(inc.validate(&a).is_err());
        let att = acc.attitude(&a, 0.2).unwrap();
        let back = acc.predict(&att).unwrap();
        assert!(matches!(back, TiltSensorReading::Accelerometer(_)));
        assert_eq!(acc.reading_covariance().nrows(), 3);
        assert_eq!(inc.reading_covariance().nrows(), 2);
        assert_eq!(
            TiltSensorReading::from_components("x", &[0.0, 0.0, 1.0]).unwrap(),
            TiltSensorReading::Accelerometer(AccelerometerReading::new(0.0, 0.0, 1.0))
        );
        assert!(TiltSensorReading::from_components("x", &[1.0]).is_err());
    }
}
