//! The transmitter's stand and levelling base: the true pose of each posture.

use super::reference::Site;
use super::{Rig, SimTiltSensor, SimTransmitter};
use crate::frames::{Pose, Rotation, H, T};
use nalgebra::Vector3;
use rand::{Rng, RngExt};
use std::f64::consts::TAU;

impl<M: SimTransmitter, S: SimTiltSensor> Rig<M, S> {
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
        let lever = Vector3::new(0.0, 0.0, self.setup.config.stand.pivot_below);
        let origin = tilt_rot.matrix() * lever - lever;
        let r_st = body.inverse();
        let pose_st: Pose<Site, T> = Pose::new(r_st, -(r_st.matrix() * origin));
        pose_st * self.setup.pose_hs
    }

    /// A random posture of the stand: tilt uniform in the configured range, direction
    /// uniform on the circle, heading uniform within the configured spread.
    pub fn random_stand_pose<R: Rng + ?Sized>(&self, rng: &mut R) -> Pose<H, T> {
        let stand = &self.setup.config.stand;
        let [lo, hi] = stand.tilt_range;
        let u1: f64 = rng.random();
        let u2: f64 = rng.random();
        let u3: f64 = rng.random();
        let tilt = lo + (hi - lo) * u1;
        let dir = TAU * u2;
        let heading = stand.heading + stand.heading_spread * (2.0 * u3 - 1.0);
        self.stand_pose(tilt, dir, heading)
    }
}
