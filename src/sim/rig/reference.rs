//! The reference chain of the rig ([`doc::model`, "Horizontal reference frame"](crate::doc::model#horizontal-reference-frame)): the site,
//! the laser tracker's frame L, the true H built from the noise-free levelled points,
//! and, per realisation, the level's settling errors, the tracker's measurements and
//! the estimated H — with the analytic covariance of the estimated H's tilt.

use super::config::{gauss, RigConfig, RotationTruth};
use crate::calibration::Target;
use crate::frames::{
    Frame, HorizontalFrame, HorizontalFrameOptions, Point, Pose, Rotation, H, I, L, T,
};
use crate::sim::SimError;
use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use rand::{Rng, RngExt};
use std::f64::consts::PI;

/// The site frame (private): z up against gravity, origin at the transmitter's nominal
/// origin.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(super) struct Site;
impl Frame for Site {
    const NAME: &'static str = "site";
}

/// What a configuration fixes before anything is drawn: the tracker's pose, the true H,
/// and the covariance of the estimated H's tilt (all exact functions of the nominal
/// layout), computed once per configuration.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Chain {
    /// Site → L.
    pub pose_sl: Pose<Site, L>,
    /// Site → true H.
    pub pose_sh: Pose<Site, H>,
    /// L → true H, as the construction gave it.
    pub pose_lh: Pose<L, H>,
    /// First-order covariance of the tilt of the estimated H.
    pub tilt_covariance: Matrix2<f64>,
}

/// One realisation of the reference chain.
pub(super) struct Drawn {
    pub r_ti: Rotation<T, I>,
    pub targets_h: Vec<Vector3<f64>>,
    pub targets_measured: Vec<Target>,
    pub tilt: Vector2<f64>,
}

impl Chain {
    /// The fixed part of the chain of `config` (assumed valid).
    ///
    /// # Errors
    /// Levelled targets that do not define a plane.
    pub fn new<M, S>(config: &RigConfig<M, S>) -> Result<Self, SimError> {
        // The tracker: p_L = R_SL (p_S − o).
        let tr = &config.tracker;
        let body_l: Rotation<L, Site> = Rotation::rz(tr.heading)
            * Rotation::<L, L>::ry(tr.tilt.y)
            * Rotation::<L, L>::rx(tr.tilt.x);
        let r_sl = body_l.inverse();
        let pose_sl: Pose<Site, L> = Pose::new(r_sl, -(r_sl.matrix() * tr.position));
        // True H: the construction from the noise-free levelled points.
        let nominal_l: Vec<Point<L>> = config
            .targets
            .iter()
            .filter(|t| t.levelled)
            .map(|t| Point::from_nalgebra(pose_sl.transform(&t.position)))
            .collect();
        let h_true =
            HorizontalFrame::from_levelled_points(&nominal_l, &HorizontalFrameOptions::default())
                .map_err(|e| SimError::Frame {
                item: "true horizontal frame".into(),
                source: e,
            })?;
        let pose_sh = h_true.pose_lh * pose_sl;
        let mut chain = Self {
            pose_sl,
            pose_sh,
            pose_lh: h_true.pose_lh,
            tilt_covariance: Matrix2::zeros(),
        };
        chain.tilt_covariance = chain.horizontal_tilt_covariance(config);
        Ok(chain)
    }

    /// Draws one realisation: the true `R_TI` (if random), the level's settling errors,
    /// the tracker's errors, and the estimated H; the dataset's targets are the
    /// measured points in the estimated H.
    ///
    /// # Errors
    /// Measured levelled targets that do not define a plane.
    pub fn draw<M, S, R: Rng + ?Sized>(
        &self,
        config: &RigConfig<M, S>,
        rng: &mut R,
    ) -> Result<Drawn, SimError> {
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
        let n = config.targets.len();
        // Level settling errors: heights of the levelled targets.
        let mut actual_s = Vec::with_capacity(n);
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
        let tr = &config.tracker;
        let mut measured_l = Vec::with_capacity(n);
        let mut lev_meas: Vec<Point<L>> = Vec::with_capacity(n);
        for (p, t) in actual_s.iter().zip(&config.targets) {
            let pl = self.pose_sl.transform(p);
            let d = pl.norm();
            let (sa, sr) = tr.sigmas(d);
            let (l, a1, a2) = line_of_sight_axes(&pl);
            let (g1, g2, g3) = (gauss(rng), gauss(rng), gauss(rng));
            let m = pl + l * (sr * g1) + a1 * (sa * g2) + a2 * (sa * g3);
            measured_l.push(m);
            if t.levelled {
                lev_meas.push(Point::from_nalgebra(m));
            }
        }
        let h_est =
            HorizontalFrame::from_levelled_points(&lev_meas, &HorizontalFrameOptions::default())
                .map_err(|e| SimError::Frame {
                    item: "estimated horizontal frame".into(),
                    source: e,
                })?;
        let eps = self.pose_lh.rotation.local(&h_est.pose_lh.rotation);
        let targets_measured = config
            .targets
            .iter()
            .zip(&measured_l)
            .map(|(t, p)| Target {
                id: t.id.clone(),
                position: Point::from_nalgebra(h_est.pose_lh.transform(p)),
            })
            .collect();
        let targets_h = actual_s.iter().map(|p| self.pose_sh.transform(p)).collect();
        Ok(Drawn {
            r_ti,
            targets_h,
            targets_measured,
            tilt: Vector2::new(eps.x, eps.y),
        })
    }

    /// First-order covariance of the tilt of the estimated H (see
    /// [`Rig::horizontal_tilt_covariance`](super::Rig::horizontal_tilt_covariance)).
    fn horizontal_tilt_covariance<M, S>(&self, cfg: &RigConfig<M, S>) -> Matrix2<f64> {
        let pose_hl = self.pose_sl * self.pose_sh.inverse();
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
                let pl = self.pose_sl.transform(&t.position);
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
