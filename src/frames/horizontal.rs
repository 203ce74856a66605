//! The horizontal reference frame from levelled targets (paper section 3.3;
//! [`doc::model`, "Horizontal reference frame"](crate::doc::model#horizontal-reference-frame)).

use super::{FrameError, Point, Pose, Rotation, H, L};
use crate::Invalid;
use nalgebra::{Matrix3, SymmetricEigen, Vector3};

/// Where the origin of H is put.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[non_exhaustive]
pub enum OriginChoice {
    /// The centroid of the levelled points (the default of [`doc::model`](crate::doc::model#horizontal-reference-frame)).
    #[default]
    Centroid,
    /// This point of L, projected orthogonally onto the levelled plane.
    Point(Point<L>),
}

/// Choices in building H. The defaults are those of [`doc::model`](crate::doc::model#horizontal-reference-frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HorizontalFrameOptions {
    /// The side of the plane that is "up": the normal is oriented to have a positive
    /// component along this direction. Default `+z_L` (a tracker stands upright).
    pub up_hint: Vector3<f64>,
    /// The direction whose horizontal projection is `x_H`. Default `x_L`.
    pub x_direction: Vector3<f64>,
    /// Where the origin of H lies.
    pub origin: OriginChoice,
}

impl Default for HorizontalFrameOptions {
    fn default() -> Self {
        Self {
            up_hint: Vector3::z(),
            x_direction: Vector3::x(),
            origin: OriginChoice::Centroid,
        }
    }
}

/// The horizontal reference frame H built from levelled points measured in L.
#[derive(Debug, Clone, PartialEq)]
pub struct HorizontalFrame {
    /// `p_H = R_LH p_L + t_LH`.
    pub pose_lh: Pose<L, H>,
    /// Signed distance (metres, positive up) of each levelled point from the fitted
    /// plane, in the order given.
    pub residuals: Vec<f64>,
    /// Root-mean-square of [`residuals`](Self::residuals), metres.
    pub rms_residual: f64,
}

impl HorizontalFrame {
    /// Builds H from the levelled points (at least three, not collinear) by an
    /// orthogonal least-squares plane: `z_H` is the plane normal (the eigenvector of the
    /// scatter matrix with the smallest eigenvalue), oriented along `up_hint`;
    /// `x_H = normalize(d − (d·z_H) z_H)` with `d = x_direction`; `y_H = z_H × x_H`.
    ///
    /// ```
    /// use wmps::frames::{HorizontalFrame, HorizontalFrameOptions, Point, L};
    /// let pts = [Point::<L>::new(0.0, 0.0, 1.0), Point::new(4.0, 0.0, 1.0), Point::new(0.0, 3.0, 1.0)];
    /// let h = HorizontalFrame::from_levelled_points(&pts, &HorizontalFrameOptions::default())?;
    /// let p = h.to_h(&Point::new(0.0, 0.0, 2.0));
    /// assert!((p.coords().z - 1.0).abs() < 1e-12);
    /// # Ok::<(), wmps::frames::FrameError>(())
    /// ```
    ///
    /// # Errors
    /// Fewer than three points, non-finite coordinates or options, collinear points, an
    /// `up_hint` in the plane, an `x_direction` along the normal.
    pub fn from_levelled_points(
        points: &[Point<L>],
        options: &HorizontalFrameOptions,
    ) -> Result<Self, FrameError> {
        let item = "horizontal frame";
        if points.len() < 3 {
            return Err(FrameError::TooFewPoints {
                item: item.into(),
                needed: 3,
                got: points.len(),
            });
        }
        for (k, p) in points.iter().enumerate() {
            if !p.is_finite() {
                return Err(FrameError::NonFinite {
                    item: format!("levelled point {k}"),
                });
            }
        }
        for (name, v) in [
            ("up_hint", &options.up_hint),
            ("x_direction", &options.x_direction),
        ] {
            if v.iter().any(|x| !x.is_finite()) {
                return Err(FrameError::NonFinite { item: name.into() });
            }
        }
        let n = points.len() as f64;
        let centroid = points.iter().fold(Vector3::zeros(), |a, p| a + p.coords()) / n;
        let mut scatter = Matrix3::zeros();
        for p in points {
            let d = p.coords() - centroid;
            scatter += d * d.transpose();
        }
        let eig = SymmetricEigen::new(scatter);
        let mut idx = [0usize, 1, 2];
        idx.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
        let spread2 = (eig.eigenvalues[idx[1]].max(0.0) / n).sqrt();
        let spread1 = (eig.eigenvalues[idx[2]].max(0.0) / n).sqrt();
        let threshold = (1e-9 * spread1).max(1e-12);
        if !(spread2 > threshold) {
            return Err(FrameError::Collinear {
                item: item.into(),
                spread: spread2,
                threshold,
            });
        }
        let mut z = eig.eigenvectors.column(idx[0]).into_owned().normalize();
        let up = options.up_hint;
        let upn = up.norm();
        if !(upn > 0.0) || (z.dot(&up) / upn).abs() < 1e-9 {
            return Err(FrameError::DegenerateDirection {
                item: "up_hint".into(),
                reason: Box::new(Invalid::Required(
                    "zero or lying in the levelled plane: cannot tell up from down",
                )),
            });
        }
        if z.dot(&up) < 0.0 {
            z = -z;
        }
        let d = options.x_direction;
        let xh = d - z * z.dot(&d);
        let xn = xh.norm();
        if !(xn > 1e-9 * d.norm().max(f64::MIN_POSITIVE)) || !(d.norm() > 0.0) {
            return Err(FrameError::DegenerateDirection {
                item: "x_direction".into(),
                reason: Box::new(Invalid::Required(
                    "zero or along the plane normal: its horizontal projection vanishes",
                )),
            });
        }
        let x = xh / xn;
        let y = z.cross(&x);
        let r_hl = Matrix3::from_columns(&[x, y, z]);
        let origin_l = match options.origin {
            OriginChoice::Centroid => centroid,
            OriginChoice::Point(p) => {
                if !p.is_finite() {
                    return Err(FrameError::NonFinite {
                        item: "origin point".into(),
                    });
                }
                let q = p.coords();
                q - z * z.dot(&(q - centroid))
            }
        };
        let r_lh: Rotation<L, H> = Rotation::from_matrix_unchecked(r_hl.transpose());
        let pose_lh = Pose::new(r_lh, -(r_lh.matrix() * origin_l));
        let residuals: Vec<f64> = points
            .iter()
            .map(|p| z.dot(&(p.coords() - centroid)))
            .collect();
        let rms_residual = (residuals.iter().map(|r| r * r).sum::<f64>() / n).sqrt();
        Ok(Self {
            pose_lh,
            residuals,
            rms_residual,
        })
    }

    /// A point of L re-expressed in H.
    pub fn to_h(&self, p: &Point<L>) -> Point<H> {
        self.pose_lh.transform_point(p)
    }

    /// Many points of L re-expressed in H.
    pub fn targets_in_h(&self, points: &[Point<L>]) -> Vec<Point<H>> {
        points.iter().map(|p| self.to_h(p)).collect()
    }

    /// The up direction `z_H` seen in L.
    pub fn up_in_l(&self) -> Vector3<f64> {
        self.pose_lh.rotation.inverse().z_image()
    }
}
