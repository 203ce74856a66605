//! Network design (issue 14): the predicted 1σ positioning uncertainty of a network of
//! transmitters of known pose over a grid of the workspace, before it is built.
//!
//! # The prediction
//! A receiver at `p_H` lies at `p_T,j = R_j p_H + t_j` for transmitter `j`
//! (`(R_j, t_j)` = [`Station::pose`]). Every fan `m` of `j` that sweeps the point
//! ([`SweepModel::scan_angle_with_gradient`] succeeds, and within
//! [`MapOptions::max_range`] when set) gives a scan angle of 1σ `σ_j`
//! ([`SweepModel::scan_angle_sigma`]) with the gradient in H `g_jm = R_jᵀ ∂θ_jm/∂p_T`.
//! The Fisher information of the position and its Cramér–Rao covariance are
//!
//! ```text
//!   M = Σ_jm g_jm g_jmᵀ / σ_j²,          Σ_scan = M⁻¹
//! ```
//!
//! (the covariance [`locate`](crate::positioning::locate) reports, `(JᵀWJ)⁻¹`). The
//! transmitters' pose errors (`R ← exp([δ]×) R`, `t ← t + ε`, 6×6 covariance `Σ_j`, as
//! `wmps orient` writes it) move every scan angle of `j` by `b_jmᵀ (δ, ε)` with
//! `b_jm = (q_j × ∂θ/∂p_T, ∂θ/∂p_T)`, `q_j = R_j p_H`; the maximum-likelihood position
//! (poses taken as exact) then errs by `A_j (δ, ε)`, `A_j = M⁻¹ Σ_m g_jm b_jmᵀ / σ_j²`,
//! and
//!
//! ```text
//!   Σ = Σ_scan + Σ_j A_j Σ_j A_jᵀ            (first order, as locate's covariance).
//! ```
//!
//! A point is *seen* by a transmitter when at least one of its fans sweeps it; a point
//! seen by fewer than [`MIN_SEEN`] transmitters (one transmitter's planes all pass
//! through its centre) or whose information is singular has no σ.
//!
//! **GDOP** is the geometric factor of the planes: `√tr((Σ_jm n_jm n_jmᵀ)⁻¹)` with
//! `n_jm = g_jm / ‖g_jm‖` the unit normals of the swept planes in H, so that
//! `σ_3d ≈ GDOP × σ_plane` when every plane's distance noise `σ_plane = σ_j / ‖g_jm‖`
//! is the same (dimensionless; 1/√(…) of three orthogonal planes is √3).

// `!(x > 0.0)` rejects NaN as well as non-positive values: on purpose.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::PlanningError;
use crate::frames::{Pose, H, T};
use crate::par::*;
use crate::sensors::SweepModel;
use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

/// The fewest transmitters that fix a point.
pub const MIN_SEEN: usize = 2;

/// The most grid points a map may have (a step too small for its extent is refused,
/// not allocated).
pub const MAX_GRID_POINTS: usize = 4_000_000;

/// One transmitter of a network to be mapped.
#[derive(Clone, Copy)]
pub struct Station<'a> {
    /// Its sweep model (any [`SweepModel`]).
    pub model: &'a dyn SweepModel,
    /// Its pose, `p_T = R_HT p_H + t_HT`.
    pub pose: Pose<H, T>,
    /// The 6×6 covariance of `(δ, ε)` of the pose (`R ← exp([δ]×) R`, δ in T;
    /// `t ← t + ε`), as `wmps orient` writes it; `None` treats the pose as exact.
    pub pose_covariance: Option<Matrix6<f64>>,
}

impl std::fmt::Debug for Station<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Station")
            .field("pose", &self.pose)
            .field("pose_covariance", &self.pose_covariance)
            .finish_non_exhaustive()
    }
}

impl<'a> Station<'a> {
    /// A station of exact pose.
    pub fn new(model: &'a dyn SweepModel, pose: Pose<H, T>) -> Self {
        Self {
            model,
            pose,
            pose_covariance: None,
        }
    }

    /// The transmitter's centre in H, `−R_HTᵀ t_HT`.
    pub fn centre(&self) -> Vector3<f64> {
        -(self.pose.rotation.matrix().transpose() * self.pose.translation)
    }

    fn check(&self, j: usize) -> Result<(), PlanningError> {
        let r = self.pose.rotation.matrix();
        if r.iter()
            .chain(self.pose.translation.iter())
            .any(|x| !x.is_finite())
        {
            return Err(bad(format!("transmitter {}: pose", j + 1), "not finite"));
        }
        let s = self.model.scan_angle_sigma();
        if !(s > 0.0 && s.is_finite()) {
            return Err(bad(
                format!("transmitter {}: scan-angle σ", j + 1),
                format!("{s} is not positive and finite"),
            ));
        }
        if let Some(c) = &self.pose_covariance {
            let item = format!("transmitter {}: pose covariance", j + 1);
            if c.iter().any(|x| !x.is_finite()) {
                return Err(bad(item, "not finite"));
            }
            let scale = c.abs().max().max(f64::MIN_POSITIVE);
            if (c - c.transpose()).abs().max() > 1e-9 * scale {
                return Err(bad(item, "not symmetric"));
            }
            let min = c.symmetric_eigenvalues().min();
            if min < -1e-9 * scale {
                return Err(bad(
                    item,
                    format!("not positive semidefinite (eigenvalue {min:e})"),
                ));
            }
        }
        Ok(())
    }
}

fn bad(item: impl Into<String>, reason: impl Into<String>) -> PlanningError {
    PlanningError::Network {
        item: item.into(),
        reason: reason.into(),
    }
}

/// Settings of the map. Every default is documented with its reason.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MapOptions {
    /// The largest distance (metres) at which a transmitter's sweep is received; `None`
    /// (the default): every point a fan sweeps counts (the sweep models know no range).
    pub max_range: Option<f64>,
}

/// The predicted uncertainty at one point (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct PointUncertainty {
    /// The point, in H (metres).
    pub position: Vector3<f64>,
    /// How many transmitters sweep it with at least one fan.
    pub seen_by: usize,
    /// `Σ`: the 3×3 covariance (m²), scan angles and poses; `None` when the point is
    /// seen by fewer than [`MIN_SEEN`] transmitters or its information is singular.
    pub covariance: Option<Matrix3<f64>>,
    /// `Σ_scan = M⁻¹`, the scan-angle part alone.
    pub covariance_scan: Option<Matrix3<f64>>,
    /// The geometric dilution of precision (module docs).
    pub gdop: Option<f64>,
}

impl PointUncertainty {
    /// `(σ_x, σ_y, σ_z)`, metres: the square roots of `Σ`'s diagonal.
    pub fn sigma(&self) -> Option<Vector3<f64>> {
        self.covariance
            .map(|c| Vector3::new(c[(0, 0)].sqrt(), c[(1, 1)].sqrt(), c[(2, 2)].sqrt()))
    }

    /// `σ_3d = √tr Σ`, metres.
    pub fn sigma_3d(&self) -> Option<f64> {
        self.covariance.map(|c| c.trace().max(0.0).sqrt())
    }
}

/// The predicted 1σ uncertainty of a receiver at `p_h` (module docs).
///
/// # Errors
/// [`PlanningError::Network`] naming the transmitter: a non-finite pose, a scan-angle σ
/// that is not positive, a pose covariance that is not finite, symmetric and positive
/// semidefinite; a non-finite point or range.
pub fn point_uncertainty(
    stations: &[Station<'_>],
    p_h: &Vector3<f64>,
    options: &MapOptions,
) -> Result<PointUncertainty, PlanningError> {
    check_all(stations, options)?;
    if p_h.iter().any(|x| !x.is_finite()) {
        return Err(bad("point", "not finite"));
    }
    Ok(at_point(stations, p_h, options, &mut Vec::new()))
}

fn check_all(stations: &[Station<'_>], options: &MapOptions) -> Result<(), PlanningError> {
    if stations.is_empty() {
        return Err(bad("transmitters", "none given"));
    }
    for (j, s) in stations.iter().enumerate() {
        s.check(j)?;
    }
    if let Some(r) = options.max_range {
        if !(r > 0.0 && r.is_finite()) {
            return Err(bad(
                "max range",
                format!("{r} m is not positive and finite"),
            ));
        }
    }
    Ok(())
}

/// Per-station gradients at one point: `(station, g_H / σ, ∂θ/∂p_T / σ)`.
type Rows = Vec<(usize, Vector3<f64>, Vector3<f64>)>;

fn at_point(
    stations: &[Station<'_>],
    p_h: &Vector3<f64>,
    options: &MapOptions,
    rows: &mut Rows,
) -> PointUncertainty {
    rows.clear();
    let mut info = Matrix3::zeros();
    let mut geo = Matrix3::zeros();
    let mut seen_by = 0;
    for (j, s) in stations.iter().enumerate() {
        let r = s.pose.rotation.matrix();
        let p_t = r * p_h + s.pose.translation;
        if let Some(max) = options.max_range {
            if p_t.norm() > max {
                continue;
            }
        }
        let w = 1.0 / s.model.scan_angle_sigma();
        let mut any = false;
        for m in 0..s.model.fan_count() {
            let Ok((_, g_t)) = s.model.scan_angle_with_gradient(m, &p_t) else {
                continue;
            };
            let g_h = r.tr_mul(&g_t);
            let n2 = g_h.norm_squared();
            if !(n2 > 0.0 && n2.is_finite()) {
                continue;
            }
            any = true;
            let gw = g_h * w;
            info += gw * gw.transpose();
            geo += g_h * g_h.transpose() / n2;
            rows.push((j, gw, g_t * w));
        }
        if any {
            seen_by += 1;
        }
    }
    let mut out = PointUncertainty {
        position: *p_h,
        seen_by,
        covariance: None,
        covariance_scan: None,
        gdop: None,
    };
    if seen_by < MIN_SEEN {
        return out;
    }
    let (Some(scan), Some(geo_inv)) = (inverse_spd(&info), inverse_spd(&geo)) else {
        return out;
    };
    let scan = (scan + scan.transpose()) * 0.5;
    // Σ_j A_j Σ_j A_jᵀ = Σ_scan K Σ_scan with K = Σ_j Σ_mm' (b_mᵀ Σ_j b_m') g_m g_m'ᵀ
    // (A_j = Σ_scan Σ_m g_m b_mᵀ, weights folded into g and b).
    let mut k = Matrix3::zeros();
    let mut any_pose = false;
    let mut start = 0;
    for (j, s) in stations.iter().enumerate() {
        let end = start + rows[start..].iter().take_while(|r| r.0 == j).count();
        let own = &rows[start..end];
        start = end;
        let Some(sigma) = &s.pose_covariance else {
            continue;
        };
        any_pose = true;
        let q = s.pose.rotation.matrix() * p_h;
        let b = |gtw: &Vector3<f64>| {
            let c = q.cross(gtw);
            Vector6::new(c.x, c.y, c.z, gtw.x, gtw.y, gtw.z)
        };
        for (_, gm, gtm) in own {
            let sb = sigma * b(gtm);
            for (_, gn, gtn) in own {
                k += gm * gn.transpose() * b(gtn).dot(&sb);
            }
        }
    }
    let cov = if any_pose {
        let c = scan + scan * k * scan;
        (c + c.transpose()) * 0.5
    } else {
        scan
    };
    out.covariance = Some(cov);
    out.covariance_scan = Some(scan);
    out.gdop = Some(geo_inv.trace().max(0.0).sqrt());
    out
}

/// The inverse of a symmetric positive definite 3×3 matrix, `None` when it is not
/// (numerically) positive definite: its smallest eigenvalue is below `1e-12` of the
/// largest.
fn inverse_spd(m: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    let ch = m.cholesky()?;
    let inv = ch.inverse();
    let d = m.diagonal();
    let di = inv.diagonal();
    // tr(M)·tr(M⁻¹) ≥ κ(M): a cheap bound on the condition number.
    if d.sum() * di.sum() > 1e12 || !inv.iter().all(|x| x.is_finite()) {
        return None;
    }
    Some(inv)
}

/// A grid of points at one height: `x = x_min + i·step` for `i = 0 … nx − 1` and the
/// same in `y`, at `z = height` (metres, in H).
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct MapGrid {
    /// The first x, metres.
    pub x_min: f64,
    /// The first y, metres.
    pub y_min: f64,
    /// The spacing, metres.
    pub step: f64,
    /// The number of points along x.
    pub nx: usize,
    /// The number of points along y.
    pub ny: usize,
    /// The height z, metres.
    pub height: f64,
}

impl MapGrid {
    /// A grid from its first point, step and counts.
    ///
    /// # Errors
    /// [`PlanningError::Network`]: a non-finite value, a step that is not positive, no
    /// points or more than [`MAX_GRID_POINTS`].
    pub fn new(
        x_min: f64,
        y_min: f64,
        step: f64,
        nx: usize,
        ny: usize,
        height: f64,
    ) -> Result<Self, PlanningError> {
        if !(x_min.is_finite() && y_min.is_finite()) {
            return Err(bad("grid origin", "not finite"));
        }
        if !height.is_finite() {
            return Err(bad("height", "not finite"));
        }
        if !(step > 0.0 && step.is_finite()) {
            return Err(bad(
                "grid step",
                format!("{step} m is not positive and finite"),
            ));
        }
        if nx == 0 || ny == 0 || nx.saturating_mul(ny) > MAX_GRID_POINTS {
            return Err(bad(
                "grid",
                format!("{nx} × {ny} points: need 1 to {MAX_GRID_POINTS}"),
            ));
        }
        Ok(Self {
            x_min,
            y_min,
            step,
            nx,
            ny,
            height,
        })
    }

    /// The grid of step `step` at `height` over the transmitters' centres in x-y (in H),
    /// widened on every side by a quarter of the larger span (at least one step): the
    /// workspace a network surrounds.
    ///
    /// # Errors
    /// As [`MapGrid::new`]; no transmitters; a non-finite pose.
    pub fn around(stations: &[Station<'_>], step: f64, height: f64) -> Result<Self, PlanningError> {
        if stations.is_empty() {
            return Err(bad("transmitters", "none given"));
        }
        if !(step > 0.0 && step.is_finite()) {
            return Err(bad(
                "grid step",
                format!("{step} m is not positive and finite"),
            ));
        }
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        for (j, s) in stations.iter().enumerate() {
            let c = s.centre();
            if c.iter().any(|x| !x.is_finite()) {
                return Err(bad(format!("transmitter {}: pose", j + 1), "not finite"));
            }
            lo = lo.inf(&c);
            hi = hi.sup(&c);
        }
        let span = (hi.x - lo.x).max(hi.y - lo.y);
        let margin = (0.25 * span).max(step);
        let (x0, x1) = (lo.x - margin, hi.x + margin);
        let (y0, y1) = (lo.y - margin, hi.y + margin);
        let count = |a: f64, b: f64| -> Result<usize, PlanningError> {
            let n = ((b - a) / step + 1e-9).floor() + 1.0;
            if !(n.is_finite() && n <= MAX_GRID_POINTS as f64) {
                return Err(bad(
                    "grid",
                    format!("step {step} m gives too many points (at most {MAX_GRID_POINTS})"),
                ));
            }
            Ok(n as usize)
        };
        Self::new(x0, y0, step, count(x0, x1)?, count(y0, y1)?, height)
    }

    /// Point `(i, j)`: `(x_min + i·step, y_min + j·step, height)`.
    pub fn point(&self, i: usize, j: usize) -> Vector3<f64> {
        Vector3::new(
            self.x_min + i as f64 * self.step,
            self.y_min + j as f64 * self.step,
            self.height,
        )
    }

    /// The last x, metres.
    pub fn x_max(&self) -> f64 {
        self.x_min + (self.nx - 1) as f64 * self.step
    }

    /// The last y, metres.
    pub fn y_max(&self) -> f64 {
        self.y_min + (self.ny - 1) as f64 * self.step
    }
}

/// The predicted uncertainty over a grid ([`uncertainty_map`]).
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct UncertaintyMap {
    /// The grid.
    pub grid: MapGrid,
    /// The points, x fastest: point `(i, j)` is `points[j · nx + i]`.
    pub points: Vec<PointUncertainty>,
    /// The transmitters' centres in H, in the order given.
    pub centres: Vec<Vector3<f64>>,
}

/// The header of the map's CSV ([`UncertaintyMap::to_csv`]).
pub const MAP_HEADER: &str = "x,y,z,sigma_x,sigma_y,sigma_z,sigma_3d,gdop,seen_by";

impl UncertaintyMap {
    /// The smallest and largest `σ_3d` over the points that have one (metres).
    pub fn sigma_range(&self) -> Option<(f64, f64)> {
        let mut it = self.points.iter().filter_map(|p| p.sigma_3d());
        let first = it.next()?;
        Some(it.fold((first, first), |(lo, hi), s| (lo.min(s), hi.max(s))))
    }

    /// The CSV of the map ([`MAP_HEADER`], one row per point, x fastest; metres; the σ
    /// and GDOP fields empty where the point has none).
    pub fn to_csv(&self) -> String {
        use std::fmt::Write;
        let mut s = String::with_capacity(64 * (self.points.len() + 1));
        s.push_str(MAP_HEADER);
        s.push('\n');
        for p in &self.points {
            let q = p.position;
            let _ = write!(s, "{},{},{},", q.x, q.y, q.z);
            match (p.sigma(), p.sigma_3d(), p.gdop) {
                (Some(sg), Some(s3), Some(g)) => {
                    let _ = write!(s, "{:e},{:e},{:e},{:e},{}", sg.x, sg.y, sg.z, s3, g);
                }
                _ => s.push_str(",,,,"),
            }
            let _ = writeln!(s, ",{}", p.seen_by);
        }
        s
    }
}

/// The predicted 1σ uncertainty at every point of `grid` (module docs).
///
/// # Errors
/// As [`point_uncertainty`].
pub fn uncertainty_map(
    stations: &[Station<'_>],
    grid: &MapGrid,
    options: &MapOptions,
) -> Result<UncertaintyMap, PlanningError> {
    check_all(stations, options)?;
    // One row of the grid per task (all cores with the feature `parallel`; the same
    // points in the same order either way).
    let lines: Vec<Vec<PointUncertainty>> = (0..grid.ny)
        .into_par_iter()
        .map(|j| {
            let mut rows = Rows::with_capacity(8 * stations.len());
            (0..grid.nx)
                .map(|i| at_point(stations, &grid.point(i, j), options, &mut rows))
                .collect()
        })
        .collect();
    let points: Vec<PointUncertainty> = lines.into_iter().flatten().collect();
    Ok(UncertaintyMap {
        grid: *grid,
        points,
        centres: stations.iter().map(Station::centre).collect(),
    })
}
