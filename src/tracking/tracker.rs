//! The tracker: an iterated EKF over SE(3) on the crate's least-squares engine (see the
//! module docs of [`crate::tracking`]).

use super::types::*;
use crate::frames::{skew, Pose, Rotation, H, I, T};
use crate::linalg::wrap_angle;
use crate::lsq::{self, LeastSquares, NormalEquations};
use crate::quality::ModelTest;
use crate::sensors::{Inclinometer, ReadingFault, SweepModel, TiltSensorModel};
use crate::stats::chi2_upper_quantile;
use crate::Invalid;
use nalgebra::{
    Matrix2, Matrix3, Matrix4, Matrix6, Matrix6xX, SMatrix, Vector2, Vector3, Vector4, Vector6,
};
use std::sync::Arc;

/// The most fans a tracked transmitter may have (a reference's test is at most 4-dof).
pub const MAX_FANS: usize = 4;

/// The calibrated rotation from the transmitter to its tilt sensor, `R_TS` (written
/// `R_TI` in the crate's types), with the 3×3 covariance of its left perturbation
/// (`R_TS = exp([φ]×) R̂_TS`, φ in the sensor frame), rad².
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TiltCalibration {
    /// `R_TS`.
    pub rotation: Rotation<T, I>,
    /// Covariance of φ, rad².
    pub covariance: Matrix3<f64>,
}

impl TiltCalibration {
    /// From the rotation and its covariance.
    pub fn new(rotation: Rotation<T, I>, covariance: Matrix3<f64>) -> Self {
        Self {
            rotation,
            covariance,
        }
    }
}

/// The pose the tracker starts from, at a time, with the 6×6 covariance of its left
/// perturbation `(δ, ε)` (as resection reports it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InitialPose {
    /// `(R_HT, t_HT)`.
    pub pose: Pose<H, T>,
    /// Its covariance (positive definite).
    pub covariance: Matrix6<f64>,
    /// The time it holds at, s.
    pub time: f64,
}

impl InitialPose {
    /// From its parts.
    pub fn new(pose: Pose<H, T>, covariance: Matrix6<f64>, time: f64) -> Self {
        Self {
            pose,
            covariance,
            time,
        }
    }
}

/// The steady-state covariance of the tracker in one configuration
/// ([`Tracker::steady_state`]).
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct SteadyState {
    /// The a-posteriori covariance of `(δ, ε)` the Riccati iteration converges to.
    pub covariance: Matrix6<f64>,
    /// Its iterations.
    pub iterations: usize,
}

impl SteadyState {
    /// 1σ in the stand's terms at `pose`.
    pub fn sigma(&self, pose: &Pose<H, T>) -> StandSigma {
        let c = stand_covariance(pose, &self.covariance);
        StandSigma {
            roll: c[(0, 0)].sqrt(),
            pitch: c[(1, 1)].sqrt(),
            heading: c[(2, 2)].sqrt(),
            position: Vector3::new(c[(3, 3)].sqrt(), c[(4, 4)].sqrt(), c[(5, 5)].sqrt()),
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct AngleObs {
    slot: usize,
    fan: usize,
    theta: f64,
    item: usize,
}

#[derive(Debug, Clone, Copy)]
struct TiltObs {
    /// `R_TSᵀ b_k` for the basis `b_1, b_2` orthogonal to the measured `u_S`.
    c: [Vector3<f64>; 2],
    /// `L⁻¹`, `L Lᵀ` the 2×2 covariance of `(b_1, b_2)ᵀ u_S`.
    winv: Matrix2<f64>,
    /// The part of `L Lᵀ` that is the reading's own noise (without `R_TS`'s), for the
    /// consider covariance.
    reading: Matrix2<f64>,
    item: usize,
}

#[derive(Debug, Clone, Copy)]
struct Row {
    item: usize,
    r: f64,
    j: Vector6<f64>,
}

#[derive(Debug, Clone, Copy)]
enum ItemKind {
    Reference(usize),
    Tilt,
}

/// One epoch's problem for the engine: prior (optional), scan angles, tilt reading.
struct EpochProblem<'a, M> {
    model: &'a M,
    refs: &'a [ReferenceReceiver],
    sigma2: f64,
    obs: &'a [AngleObs],
    on: &'a [bool],
    /// Every item, whatever `on` says (for the tests of items left out).
    every: bool,
    tilt: Option<&'a TiltObs>,
    prior: Option<(&'a Pose<H, T>, &'a Matrix6<f64>)>,
    /// The rows at the current point and at the trial (swapped on acceptance).
    current: Vec<Row>,
    trial: Vec<Row>,
}

/// One angle's whitened row on its own (an exactly surveyed reference, or one angle of
/// it): `w = 1/√(σ_θ² + hᵀ Σ_k h)`, `h = R_HTᵀ g`; the residual `w·wrap(θ − θ_obs)`, the
/// Jacobian `w·((R p) × g, g)` and, for the consider covariance, `w·h`.
struct AngleRow {
    r: f64,
    j: Vector6<f64>,
    g: Vector3<f64>,
    w: f64,
}

/// [`AngleRow`] of `o` at the reference's `q = R_HT p_H` and `p = q + t_HT`; `None`
/// where the fan cannot sweep it.
#[inline]
fn angle_row<M: SweepModel>(
    model: &M,
    sigma2: f64,
    rf: &ReferenceReceiver,
    r: &Matrix3<f64>,
    q: &Vector3<f64>,
    p: &Vector3<f64>,
    o: &AngleObs,
) -> Option<AngleRow> {
    let (theta, g) = model.scan_angle_with_gradient(o.fan, p).ok()?;
    let rg = r.transpose() * g;
    let var = sigma2 + rg.dot(&(rf.covariance * rg));
    let w = 1.0 / var.sqrt();
    let jr = q.cross(&g) * w;
    Some(AngleRow {
        r: wrap_angle(theta - o.theta) * w,
        j: Vector6::new(jr[0], jr[1], jr[2], g[0] * w, g[1] * w, g[2] * w),
        g: rg * w,
        w,
    })
}

/// One reference's angles whitened together: with `e_m` the angle residuals, `J_m`
/// their Jacobians in `(δ, ε)` and `h_m = R_HTᵀ g_m` their gradients in the reference's
/// H coordinates, the covariance of the epoch's angle errors is
/// `C = σ_θ² I + [h_aᵀ Σ_k h_b]` (the survey error is common to the reference's fans),
/// `C = L Lᵀ`, and the rows are `L⁻¹ e`, `L⁻¹ J`, `L⁻¹ [h_mᵀ]` (the last for the
/// consider covariance), with `L⁻¹` kept.
#[derive(Debug, Clone, Copy)]
struct ReferenceBlock {
    n: usize,
    r: [f64; MAX_FANS],
    j: [Vector6<f64>; MAX_FANS],
    g: [Vector3<f64>; MAX_FANS],
    /// `L⁻¹` (lower triangular).
    linv: [[f64; MAX_FANS]; MAX_FANS],
}

/// [`ReferenceBlock`] of the angles `group` (one reference's, at most [`MAX_FANS`]) at
/// the pose `x`; `None` where an angle cannot be evaluated or `C` is not positive
/// definite.
#[allow(clippy::needless_range_loop)] // triangular index arithmetic
fn reference_block<M: SweepModel>(
    model: &M,
    sigma2: f64,
    rf: &ReferenceReceiver,
    x: &Pose<H, T>,
    group: &[AngleObs],
) -> Option<ReferenceBlock> {
    let r = x.rotation.matrix();
    let q = r * rf.position.coords();
    let p = q + x.translation;
    let n = group.len().min(MAX_FANS);
    let mut e = [0.0; MAX_FANS];
    let mut j = [Vector6::zeros(); MAX_FANS];
    let mut h = [Vector3::zeros(); MAX_FANS];
    for (a, o) in group[..n].iter().enumerate() {
        let (theta, g) = model.scan_angle_with_gradient(o.fan, &p).ok()?;
        h[a] = r.transpose() * g;
        let jr = q.cross(&g);
        j[a] = Vector6::new(jr[0], jr[1], jr[2], g[0], g[1], g[2]);
        e[a] = wrap_angle(theta - o.theta);
    }
    // C and its Cholesky factor.
    let mut l = [[0.0; MAX_FANS]; MAX_FANS];
    for a in 0..n {
        let sh = rf.covariance * h[a];
        for b in 0..=a {
            let mut c = h[b].dot(&sh);
            if a == b {
                c += sigma2;
            }
            for k in 0..b {
                c -= l[a][k] * l[b][k];
            }
            if a == b {
                if !(c > 0.0) {
                    return None;
                }
                l[a][a] = c.sqrt();
            } else {
                l[a][b] = c / l[b][b];
            }
        }
    }
    // L⁻¹ by forward substitution, then the whitened rows.
    let mut linv = [[0.0; MAX_FANS]; MAX_FANS];
    for c in 0..n {
        for a in c..n {
            let mut v = if a == c { 1.0 } else { 0.0 };
            for k in c..a {
                v -= l[a][k] * linv[k][c];
            }
            linv[a][c] = v / l[a][a];
        }
    }
    let mut out = ReferenceBlock {
        n,
        r: [0.0; MAX_FANS],
        j: [Vector6::zeros(); MAX_FANS],
        g: [Vector3::zeros(); MAX_FANS],
        linv,
    };
    for a in 0..n {
        for b in 0..=a {
            let w = linv[a][b];
            out.r[a] += w * e[b];
            out.j[a] += j[b] * w;
            out.g[a] += h[b] * w;
        }
    }
    Some(out)
}

impl<M: SweepModel> EpochProblem<'_, M> {
    /// Calls `sink(item, r, J)` with every whitened observation row at `x`; `None`
    /// where an angle cannot be evaluated. A reference's angles are whitened together
    /// ([`reference_block`]): its survey error is common to them.
    #[inline]
    fn rows(&self, x: &Pose<H, T>, mut sink: impl FnMut(usize, f64, &Vector6<f64>)) -> Option<()> {
        let r = x.rotation.matrix();
        let mut i = 0;
        while i < self.obs.len() {
            let o = &self.obs[i];
            let mut end = i + 1;
            while end < self.obs.len() && self.obs[end].item == o.item {
                end += 1;
            }
            let group = &self.obs[i..end];
            i = end;
            if !self.every && !self.on[o.item] {
                continue;
            }
            let rf = &self.refs[o.slot];
            if rf.covariance == Matrix3::zeros() || group.len() == 1 {
                // Exact survey or one angle: each angle on its own.
                let q = r * rf.position.coords();
                let p = q + x.translation;
                for o in group {
                    let a = angle_row(self.model, self.sigma2, rf, r, &q, &p, o)?;
                    sink(o.item, a.r, &a.j);
                }
            } else {
                let b = reference_block(self.model, self.sigma2, rf, x, group)?;
                for a in 0..b.n {
                    sink(o.item, b.r[a], &b.j[a]);
                }
            }
        }
        if let Some(t) = self.tilt {
            if self.every || self.on[t.item] {
                let u = r.column(2).into_owned();
                let raw = Vector2::new(t.c[0].dot(&u), t.c[1].dot(&u));
                let a = u.cross(&t.c[0]);
                let b = u.cross(&t.c[1]);
                let rr = t.winv * raw;
                for k in 0..2 {
                    let (w0, w1) = (t.winv[(k, 0)], t.winv[(k, 1)]);
                    let jr = a * w0 + b * w1;
                    let j = Vector6::new(jr[0], jr[1], jr[2], 0.0, 0.0, 0.0);
                    sink(t.item, rr[k], &j);
                }
            }
        }
        Some(())
    }
}

impl<M: SweepModel> LeastSquares<6> for EpochProblem<'_, M> {
    type Param = Pose<H, T>;

    #[inline]
    fn normal_equations(&mut self, x: &Pose<H, T>) -> Option<NormalEquations<6>> {
        let mut h = Matrix6::zeros();
        let mut g = Vector6::zeros();
        let mut c = 0.0;
        let mut trial = std::mem::take(&mut self.trial);
        trial.clear();
        let ok = self.rows(x, |item, r, j| {
            h.ger(1.0, j, j, 1.0);
            g.axpy(r, j, 1.0);
            c += r * r;
            trial.push(Row { item, r, j: *j });
        });
        self.trial = trial;
        ok?;
        if let Some((mean, info)) = self.prior {
            let e = pose_error(mean, x);
            let ie = info * e;
            h += info;
            g += ie;
            c += e.dot(&ie);
        }
        Some(NormalEquations::new(h, g, c))
    }

    fn step_size(&self, _x: &Pose<H, T>, d: &Vector6<f64>) -> f64 {
        d.amax()
    }

    fn apply_first_order(&mut self, d: &Vector6<f64>) {
        for row in &mut self.current {
            row.r += row.j.dot(d);
        }
    }

    fn accept(&mut self) {
        std::mem::swap(&mut self.current, &mut self.trial);
    }
}

struct Solved {
    /// The solve whose rows `Tracker::rows` holds (0: none).
    generation: u64,
    pose: Pose<H, T>,
    covariance: Matrix6<f64>,
    cost: f64,
    iterations: usize,
}

/// Six-degree-of-freedom tracking of one transmitter's pose `(R_HT, t_HT)` from
/// reference receivers and its tilt sensor (see the module docs of
/// [`crate::tracking`]).
#[derive(Debug, Clone)]
pub struct Tracker<M: SweepModel, S: TiltSensorModel = Inclinometer> {
    model: M,
    sensor: S,
    r_ts: Matrix3<f64>,
    r_ts_cov: Matrix3<f64>,
    refs: Vec<ReferenceReceiver>,
    motion: StandMotion,
    options: TrackerOptions,
    pose: Pose<H, T>,
    /// The filter's covariance (scan noise and survey and `R_TS` errors taken as
    /// independent per epoch): what weights the prior.
    cov: Matrix6<f64>,
    /// The covariance of the estimate's actual error, with the survey and `R_TS` errors
    /// constant over time (the consider covariance, `Tracker::consider`); equal to
    /// `cov` when every such covariance is zero.
    actual: Matrix6<f64>,
    /// `E[e bᵀ]`: the estimate's error against the considered errors `b` (each
    /// reference's survey error, then `R_TS`'s φ), 6 × (3K + 3).
    cross: Matrix6xX<f64>,
    /// Whether any survey or `R_TS` covariance is non-zero (else `actual = cov`).
    consider: bool,
    time: f64,
    moved: Vec<bool>,
    counts: Vec<usize>,
    tilt_count: usize,
    tilt_excluded: bool,
    /// Consecutive epochs whose global test failed unexplained.
    global_count: usize,
    /// The estimate rests on a re-initialisation from an epoch with no redundancy of its
    /// own, not yet verified by an epoch that has some (reported `Degraded` till then).
    unverified: bool,
    tilt_id: Arc<str>,
    tests: Vec<(f64, usize)>,
    trial_rows: Vec<Row>,
    generation: u64,
    /// `crit_item[m][q]`: χ² critical value of a `q`-dof item among `m`.
    crit_item: Vec<[f64; MAX_FANS + 1]>,
    /// `crit_global[n]`: `χ²_{n, 1−α}`.
    crit_global: Vec<f64>,
    // scratch, reused between epochs
    obs: Vec<AngleObs>,
    rows: Vec<Row>,
    items: Vec<ItemKind>,
    on: Vec<bool>,
    seen: Vec<bool>,
}

impl<M: SweepModel, S: TiltSensorModel> Tracker<M, S> {
    /// A tracker of the transmitter `model` with its tilt `sensor` and calibration
    /// `tilt`, starting from `initial`, with these reference receivers, stand motion and
    /// options.
    ///
    /// # Errors
    /// [`TrackerError`] naming the item refused: an option, a motion density, a
    /// reference (or two with one id), a transmitter with more than [`MAX_FANS`] fans
    /// or without a positive scan-angle σ, a non-finite or not positive definite
    /// initial covariance, a calibration covariance that is not PSD.
    pub fn new(
        model: M,
        sensor: S,
        tilt: TiltCalibration,
        initial: InitialPose,
        references: Vec<ReferenceReceiver>,
        motion: StandMotion,
        options: TrackerOptions,
    ) -> Result<Self, TrackerError> {
        options.validate()?;
        motion.validate()?;
        let setup = |item: &'static str, reason: Invalid| TrackerError::BadSetup { item, reason };
        let fans = model.fan_count();
        if fans == 0 || fans > MAX_FANS {
            return Err(setup(
                "transmitter",
                Invalid::UnsupportedCount {
                    found: fans,
                    what: "fans",
                    min: 1,
                    max: MAX_FANS,
                },
            ));
        }
        let s = model.scan_angle_sigma();
        if !(s > 0.0) || !s.is_finite() {
            return Err(setup(
                "transmitter",
                Invalid::Breaks {
                    what: "scan-angle σ",
                    value: s,
                    unit: "",
                    rule: "not a positive number",
                },
            ));
        }
        for (i, r) in references.iter().enumerate() {
            r.validate()?;
            if references[..i].iter().any(|o| o.id == r.id) {
                return Err(TrackerError::DuplicateReference {
                    id: r.id.to_string(),
                });
            }
        }
        check_psd(&tilt.covariance, "").map_err(|r| setup("R_TS covariance", r))?;
        let p = &initial.pose;
        if !initial.time.is_finite() {
            return Err(setup("initial time", Invalid::NotFinite { what: "" }));
        }
        if p.translation.iter().any(|v| !v.is_finite())
            || p.rotation.matrix().iter().any(|v| !v.is_finite())
        {
            return Err(setup("initial pose", Invalid::NotFinite { what: "" }));
        }
        let c = &initial.covariance;
        if c.iter().any(|v| !v.is_finite())
            || (c - c.transpose()).abs().max() > 1e-9 * c.abs().max()
            || c.cholesky().is_none()
        {
            return Err(setup(
                "initial covariance",
                Invalid::Lacks {
                    what: "",
                    property: "a finite symmetric positive definite matrix",
                },
            ));
        }
        let k = references.len();
        let alpha = options.significance;
        let crit_item = (0..=k + 1)
            .map(|m| {
                let mut row = [f64::INFINITY; MAX_FANS + 1];
                for (q, v) in row.iter_mut().enumerate().skip(1) {
                    *v = crate::quality::item_critical(alpha, m.max(1), q);
                }
                row
            })
            .collect();
        let crit_global = (0..=k * fans + 2)
            .map(|n| {
                if n == 0 {
                    f64::INFINITY
                } else {
                    chi2_upper_quantile(alpha, n as f64)
                }
            })
            .collect();
        let mut tracker = Self {
            model,
            sensor,
            r_ts: *tilt.rotation.matrix(),
            r_ts_cov: tilt.covariance,
            moved: vec![false; k],
            counts: vec![0; k],
            refs: references,
            motion,
            options,
            pose: initial.pose,
            cov: (c + c.transpose()) * 0.5,
            actual: (c + c.transpose()) * 0.5,
            cross: Matrix6xX::zeros(3 * k + 3),
            consider: false,
            time: initial.time,
            tilt_count: 0,
            tilt_excluded: false,
            global_count: 0,
            unverified: false,
            tilt_id: Arc::from("tilt"),
            trial_rows: Vec::with_capacity(k * fans + 2),
            generation: 0,
            tests: Vec::with_capacity(k + 1),
            crit_item,
            crit_global,
            obs: Vec::with_capacity(k * fans),
            rows: Vec::with_capacity(k * fans + 2),
            items: Vec::with_capacity(k + 1),
            on: Vec::with_capacity(k + 1),
            seen: vec![false; k],
        };
        tracker.consider = tracker.any_considered();
        Ok(tracker)
    }

    /// Whether a survey or the `R_TS` calibration has a non-zero covariance.
    fn any_considered(&self) -> bool {
        self.refs.iter().any(|r| r.covariance != Matrix3::zeros())
            || self.r_ts_cov != Matrix3::zeros()
    }

    /// The transmitter model.
    pub fn model(&self) -> &M {
        &self.model
    }

    /// The current pose estimate.
    pub fn pose(&self) -> &Pose<H, T> {
        &self.pose
    }

    /// Its covariance (of `(δ, ε)`): that of the estimate's actual error, with the
    /// references' survey errors and `R_TS`'s error constant over time (the consider
    /// covariance of [`TrackedPose::covariance`]).
    pub fn covariance(&self) -> &Matrix6<f64> {
        &self.actual
    }

    /// The time of the current estimate, s.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// The reference receivers.
    pub fn references(&self) -> &[ReferenceReceiver] {
        &self.refs
    }

    /// The ids of the references declared moved (excluded).
    pub fn excluded(&self) -> Vec<Arc<str>> {
        self.refs
            .iter()
            .zip(&self.moved)
            .filter(|(_, m)| **m)
            .map(|(r, _)| r.id.clone())
            .collect()
    }

    /// Whether the tilt sensor was declared faulty (and is left out).
    pub fn tilt_sensor_excluded(&self) -> bool {
        self.tilt_excluded
    }

    /// The options.
    pub fn options(&self) -> &TrackerOptions {
        &self.options
    }

    /// The stand motion.
    pub fn motion(&self) -> &StandMotion {
        &self.motion
    }

    /// Takes a reference declared moved back in (after it was re-surveyed), at a new
    /// position and covariance.
    ///
    /// # Errors
    /// [`TrackerError::UnknownReference`]; [`TrackerError::BadReference`] for a refused
    /// position or covariance.
    pub fn readmit_reference(&mut self, reference: ReferenceReceiver) -> Result<(), TrackerError> {
        reference.validate()?;
        let slot = self
            .slot(&reference.id)
            .ok_or(TrackerError::UnknownReference {
                id: reference.id.to_string(),
                time: self.time,
            })?;
        self.refs[slot] = reference;
        self.moved[slot] = false;
        self.counts[slot] = 0;
        // A new survey: its error is independent of the estimate's so far.
        self.cross.columns_mut(3 * slot, 3).fill(0.0);
        self.consider = self.any_considered();
        Ok(())
    }

    /// Takes the tilt sensor back in (after it or `R_TS` was recalibrated).
    pub fn readmit_tilt_sensor(&mut self, tilt: TiltCalibration) -> Result<(), TrackerError> {
        check_psd(&tilt.covariance, "").map_err(|reason| TrackerError::BadSetup {
            item: "R_TS covariance",
            reason,
        })?;
        self.r_ts = *tilt.rotation.matrix();
        self.r_ts_cov = tilt.covariance;
        self.tilt_excluded = false;
        self.tilt_count = 0;
        let k = self.refs.len();
        self.cross.columns_mut(3 * k, 3).fill(0.0);
        self.consider = self.any_considered();
        Ok(())
    }

    fn slot(&self, id: &str) -> Option<usize> {
        self.refs.iter().position(|r| &*r.id == id)
    }

    /// `Q = G diag(q_t, q_t, q_h, q_p, q_p, q_p) Gᵀ Δt`,
    /// `G = [−R, 0; [t]× R, −R]` (the stand's `(ω, Δo)` into `(δ, ε)`).
    fn process_noise(&self, pose: &Pose<H, T>, dt: f64) -> Matrix6<f64> {
        let r = pose.rotation.matrix();
        let tx = skew(&pose.translation);
        let m = &self.motion;
        let qw = Matrix3::from_diagonal(&Vector3::new(m.tilt, m.tilt, m.heading)) * dt;
        let qp = dt * m.position;
        // δ = −R ω, ε = [t]× R ω − R Δo.
        let a = -r; // ∂δ/∂ω
        let b = tx * r; // ∂ε/∂ω
        let mut q = Matrix6::zeros();
        let aqa = a * qw * a.transpose();
        let aqb = a * qw * b.transpose();
        let bqb = b * qw * b.transpose() + Matrix3::identity() * qp;
        q.fixed_view_mut::<3, 3>(0, 0).copy_from(&aqa);
        q.fixed_view_mut::<3, 3>(0, 3).copy_from(&aqb);
        q.fixed_view_mut::<3, 3>(3, 0).copy_from(&aqb.transpose());
        q.fixed_view_mut::<3, 3>(3, 3).copy_from(&bqb);
        q
    }

    fn tilt_obs(&self, reading: &S::Reading, item: usize) -> Result<TiltObs, ReadingFault> {
        self.sensor.check(reading)?;
        let up = self
            .sensor
            .up_vector(reading)
            .map_err(|e| ReadingFault::from(&e))?;
        let u = up.direction;
        let e = if u.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let b1 = (e - u * u.dot(&e)).normalize();
        let b2 = u.cross(&b1);
        let ux = skew(&u);
        let cov = up.covariance + ux * self.r_ts_cov * ux.transpose();
        let project = |c: &Matrix3<f64>| {
            Matrix2::new(
                b1.dot(&(c * b1)),
                b1.dot(&(c * b2)),
                b2.dot(&(c * b1)),
                b2.dot(&(c * b2)),
            )
        };
        let s2 = project(&cov);
        let reading = project(&up.covariance);
        let l = s2.cholesky().ok_or(ReadingFault::Refused)?.l();
        let winv = l.try_inverse().ok_or(ReadingFault::Refused)?;
        let rt = self.r_ts.transpose();
        Ok(TiltObs {
            c: [rt * b1, rt * b2],
            winv,
            reading,
            item,
        })
    }

    fn problem<'a>(
        &'a self,
        on: &'a [bool],
        tilt: Option<&'a TiltObs>,
        prior: Option<(&'a Pose<H, T>, &'a Matrix6<f64>)>,
    ) -> EpochProblem<'a, M> {
        let s = self.model.scan_angle_sigma();
        EpochProblem {
            model: &self.model,
            refs: &self.refs,
            sigma2: s * s,
            obs: &self.obs,
            on,
            every: false,
            tilt,
            prior,
            current: Vec::new(),
            trial: Vec::new(),
        }
    }

    fn solve(
        &mut self,
        on: &[bool],
        tilt: Option<&TiltObs>,
        start: &Pose<H, T>,
        prior: Option<(&Pose<H, T>, &Matrix6<f64>)>,
    ) -> Option<Solved> {
        let mut current = std::mem::take(&mut self.rows);
        let mut trial = std::mem::take(&mut self.trial_rows);
        current.clear();
        trial.clear();
        let mut problem = self.problem(on, tilt, prior);
        problem.current = current;
        problem.trial = trial;
        let opts = lsq::Options {
            max_iterations: self.options.max_iterations,
            initial_damping: 1e-9,
            damping_update: lsq::DampingUpdate::Factors {
                decrease: 0.1,
                increase: 10.0,
                min: 1e-15,
                restart: 1e-6,
            },
            acceptance: lsq::Acceptance::CostNotIncreased,
            scaling: lsq::Scaling::Diagonal,
            // 1e-9 rad or m: a thousandth of the σ the tracker reaches (µrad, µm), and
            // above the round-off zone of the cost (steps of 1e-11 there are noise).
            step_tolerance: 1e-9,
            converged_max_damping: 1e-3,
            apply_converged_step: true,
            ..lsq::Options::default()
        };
        let sol = lsq::solve(&mut problem, *start, &opts);
        let EpochProblem { current, trial, .. } = problem;
        self.rows = current;
        self.trial_rows = trial;
        self.generation += 1;
        let sol = sol.ok()?;
        let h = sol.normal.hessian;
        let covariance = h.cholesky()?.inverse();
        Some(Solved {
            generation: self.generation,
            pose: sol.x,
            covariance: (covariance + covariance.transpose()) * 0.5,
            cost: sol.normal.cost,
            iterations: sol.iterations,
        })
    }

    /// The item tests at a solution (`T = ṽᵀ Q̃⁻¹ ṽ`), into `out` (one per item).
    fn item_tests(
        &mut self,
        on: &[bool],
        tilt: Option<&TiltObs>,
        sol: &Solved,
        out: &mut Vec<(f64, usize)>,
    ) {
        let mut rows = std::mem::take(&mut self.rows);
        if sol.generation != self.generation || on.iter().any(|o| !o) {
            // Not the rows of the last solve (or items were left out of it): evaluate.
            self.generation += 1;
            rows.clear();
            let mut problem = self.problem(on, tilt, None);
            problem.every = true;
            let _ = problem.rows(&sol.pose, |item, r, j| rows.push(Row { item, r, j: *j }));
        }
        out.clear();
        let p = &sol.covariance;
        let mut start = 0;
        for (i, &used) in on.iter().enumerate() {
            let sign = if used { -1.0 } else { 1.0 };
            // Rows come grouped by item, in item order.
            let mut end = start;
            while end < rows.len() && rows[end].item == i {
                end += 1;
            }
            let group = &rows[start..end];
            start = end;
            match group.len() {
                0 => {
                    out.push((f64::NAN, 0));
                    continue;
                }
                1 => {
                    let g = &group[0];
                    let q = 1.0 + sign * g.j.dot(&(p * g.j));
                    out.push((if q > 0.0 { g.r * g.r / q } else { f64::NAN }, 1));
                    continue;
                }
                2 => {
                    let (a, b) = (&group[0], &group[1]);
                    let pa = p * a.j;
                    let pb = p * b.j;
                    let m = Matrix2::new(
                        1.0 + sign * a.j.dot(&pa),
                        sign * a.j.dot(&pb),
                        sign * b.j.dot(&pa),
                        1.0 + sign * b.j.dot(&pb),
                    );
                    let v = Vector2::new(a.r, b.r);
                    let t = m.cholesky().map(|ch| v.dot(&ch.solve(&v)));
                    out.push((t.unwrap_or(f64::NAN), 2));
                    continue;
                }
                _ => {}
            }
            let mut v = Vector4::zeros();
            let mut jm = SMatrix::<f64, 4, 6>::zeros();
            let mut q = 0;
            for row in group {
                if q < 4 {
                    v[q] = row.r;
                    jm.set_row(q, &row.j.transpose());
                    q += 1;
                }
            }
            if q == 0 {
                out.push((f64::NAN, 0));
                continue;
            }
            let jpj = jm * p * jm.transpose();
            let mut qm = Matrix4::identity();
            for a in 0..q {
                for b in 0..q {
                    qm[(a, b)] += sign * jpj[(a, b)];
                }
            }
            let t = qm.cholesky().map(|ch| v.dot(&ch.solve(&v)));
            out.push((t.unwrap_or(f64::NAN), q));
        }
        self.rows = rows;
    }

    /// Takes one epoch: propagates the last estimate by the random walk over `Δt`,
    /// then solves the MAP of prior, scan angles and tilt reading, tests it, searches
    /// for a faulty item, and reports (see the module docs).
    ///
    /// # Errors
    /// An epoch refused leaves the tracker as it was: [`TrackerError::NonFinite`] for a
    /// non-finite time or scan angle (naming the reference and fan),
    /// [`TrackerError::TimeNotIncreasing`], [`TrackerError::UnknownReference`],
    /// [`TrackerError::DuplicateReference`], [`TrackerError::FanCount`]. An unusable
    /// tilt reading is not an error: the epoch goes on without it
    /// ([`TrackingStatus::TiltReadingFault`]).
    pub fn update(&mut self, epoch: &Epoch<S::Reading>) -> Result<TrackedPose, TrackerError> {
        let time = epoch.time;
        if !time.is_finite() {
            return Err(TrackerError::NonFinite {
                item: "epoch time".into(),
            });
        }
        if time < self.time {
            return Err(TrackerError::TimeNotIncreasing {
                time,
                last: self.time,
            });
        }
        let dt = time - self.time;
        let fans = self.model.fan_count();
        // Observations.
        let mut obs = std::mem::take(&mut self.obs);
        let mut items = std::mem::take(&mut self.items);
        obs.clear();
        items.clear();
        self.seen.iter_mut().for_each(|s| *s = false);
        let collected = (|| {
            for sweep in &epoch.sweeps {
                let slot = self
                    .slot(&sweep.id)
                    .ok_or_else(|| TrackerError::UnknownReference {
                        id: sweep.id.to_string(),
                        time,
                    })?;
                if self.seen[slot] {
                    return Err(TrackerError::DuplicateReference {
                        id: sweep.id.to_string(),
                    });
                }
                self.seen[slot] = true;
                if sweep.angles.len() != fans {
                    return Err(TrackerError::FanCount {
                        id: sweep.id.to_string(),
                        time,
                        expected: fans,
                        got: sweep.angles.len(),
                    });
                }
                for (m, a) in sweep.angles.iter().enumerate() {
                    if let Some(a) = a {
                        if !a.is_finite() {
                            return Err(TrackerError::NonFinite {
                                item: format!(
                                    "epoch at t = {time}: scan angle of fan {} of reference {}",
                                    m + 1,
                                    sweep.id
                                ),
                            });
                        }
                    }
                }
                if self.moved[slot] {
                    continue;
                }
                let item = items.len();
                let mut any = false;
                for (m, a) in sweep.angles.iter().enumerate() {
                    if let Some(a) = a {
                        obs.push(AngleObs {
                            slot,
                            fan: m,
                            theta: *a,
                            item,
                        });
                        any = true;
                    }
                }
                if any {
                    items.push(ItemKind::Reference(slot));
                }
            }
            Ok(())
        })();
        if let Err(e) = collected {
            self.obs = obs;
            self.items = items;
            return Err(e);
        }
        let mut tilt_use = TiltUse::Absent;
        let mut tilt_obs = None;
        if let Some(reading) = &epoch.tilt {
            if self.tilt_excluded {
                tilt_use = TiltUse::Excluded;
            } else {
                match self.tilt_obs(reading, items.len()) {
                    Ok(t) => {
                        tilt_obs = Some(t);
                        items.push(ItemKind::Tilt);
                        tilt_use = TiltUse::Used;
                    }
                    Err(f) => tilt_use = TiltUse::Unusable(f),
                }
            }
        }
        self.obs = obs;
        let n_items = items.len();
        let mut on = std::mem::take(&mut self.on);
        on.clear();
        on.resize(n_items, true);

        // Prediction.
        let q_dt = self.process_noise(&self.pose, dt);
        let prior_cov = self.cov + q_dt;
        let prior_cov = (prior_cov + prior_cov.transpose()) * 0.5;
        let Some(info) = prior_cov.cholesky().map(|c| c.inverse()) else {
            self.items = items;
            self.on = on;
            return Err(TrackerError::BadSetup {
                item: "covariance",
                reason: Invalid::Lacks {
                    what: "the propagated covariance",
                    property: "positive definite",
                },
            });
        };
        let prior_pose = self.pose;
        let alpha = self.options.significance;
        let classify = |on: &[bool], obs: &[AngleObs], items: &[ItemKind]| {
            let refs = items
                .iter()
                .enumerate()
                .filter(|(i, k)| {
                    on[*i]
                        && matches!(k, ItemKind::Reference(_))
                        && obs.iter().any(|o| o.item == *i)
                })
                .count();
            let angles = obs.iter().filter(|o| on[o.item]).count();
            let tilt = items
                .iter()
                .zip(on)
                .any(|(k, o)| *o && matches!(k, ItemKind::Tilt));
            Observability::classify(refs, angles, tilt)
        };
        let equations = |o: &Observability| o.angles + if o.tilt { 2 } else { 0 };
        let mut tests = std::mem::take(&mut self.tests);
        let mut rejected_items: Vec<usize> = Vec::new();
        let mut knocked = false;
        let mut iterations = 0;
        let mut start_obs = classify(&on, &self.obs, &items);

        let mut solved = self.solve(
            &on,
            tilt_obs.as_ref(),
            &prior_pose,
            Some((&prior_pose, &info)),
        );
        if solved.is_none() && !self.obs.is_empty() {
            // A fan that cannot reach its reference at the prediction: that angle is
            // left out (a sighting inconsistent with the geometry), and the epoch solved
            // again.
            let (model, refs) = (&self.model, &self.refs);
            self.obs.retain(|o| {
                let p = prior_pose.transform(refs[o.slot].position.coords());
                model.scan_angle(o.fan, &p).is_ok()
            });
            start_obs = classify(&on, &self.obs, &items);
            solved = self.solve(
                &on,
                tilt_obs.as_ref(),
                &prior_pose,
                Some((&prior_pose, &info)),
            );
        }
        let mut sol = match solved {
            Some(s) => s,
            None => Solved {
                pose: prior_pose,
                covariance: prior_cov,
                cost: f64::NAN,
                iterations: 0,
                generation: 0,
            },
        };
        iterations += sol.iterations;
        let mut obsv = start_obs;
        let mut n_eq = equations(&obsv);
        let global_passes =
            |cost: f64, n: usize, crit: &[f64]| n == 0 || (cost.is_finite() && cost <= crit[n]);
        // Without redundancy of its own the epoch is still tested by the prior: where its
        // global test fails, each item is left out in turn, and a reference whose
        // exclusion alone makes the rest consistent with the prediction (their MAP cost
        // within `χ²_{n', 1−α}`), while its own prediction test (`Σ + J P Jᵀ` at that
        // solution) exceeds its critical value, is the faulty one (a moved reference).
        // Where no exclusion makes the rest consistent, the stand moved as a whole (the
        // knock hypothesis below); where several do, the fault cannot be named.
        let prior_tested = !start_obs.can_isolate() && start_obs.references >= 2;
        let mut explained = 0usize;
        let mut prior_identified = false;
        if prior_tested && !global_passes(sol.cost, n_eq, &self.crit_global) {
            let mut found: Option<(usize, Solved)> = None;
            for i in 0..n_items {
                if !on[i] {
                    continue;
                }
                let mut trial_on = on.clone();
                trial_on[i] = false;
                let rest = classify(&trial_on, &self.obs, &items);
                let n_rest = equations(&rest);
                if n_rest == 0 {
                    continue;
                }
                let Some(s) = self.solve(
                    &trial_on,
                    tilt_obs.as_ref(),
                    &prior_pose,
                    Some((&prior_pose, &info)),
                ) else {
                    continue;
                };
                iterations += s.iterations;
                if global_passes(s.cost, n_rest, &self.crit_global) {
                    explained += 1;
                    let mut t = Vec::new();
                    self.item_tests(&trial_on, tilt_obs.as_ref(), &s, &mut t);
                    let crit = &self.crit_item[n_items.min(self.crit_item.len() - 1)];
                    let (stat, q) = t.get(i).copied().unwrap_or((f64::NAN, 0));
                    let significant = q > 0 && stat > crit[q];
                    if significant && matches!(items[i], ItemKind::Reference(_)) {
                        found = Some((i, s));
                    }
                }
            }
            if explained == 1 && self.options.max_rejections >= 1 {
                if let Some((i, s)) = found {
                    on[i] = false;
                    rejected_items.push(i);
                    sol = s;
                    obsv = classify(&on, &self.obs, &items);
                    n_eq = equations(&obsv);
                    prior_identified = true;
                }
            }
        }
        if !global_passes(sol.cost, n_eq, &self.crit_global)
            && explained == 0
            && self.options.reinitialise_on_knock
            && start_obs.references >= 2
            && n_eq >= 6
        {
            // The knock hypothesis: every reference disagrees with the prediction (its
            // prediction test, `Q = Σ + J P⁻ Jᵀ`, exceeds its critical value) and the
            // epoch alone (no prior) fits.
            let predicted = Solved {
                pose: prior_pose,
                covariance: prior_cov,
                cost: f64::NAN,
                iterations: 0,
                generation: 0,
            };
            let none = vec![false; n_items];
            self.item_tests(&none, tilt_obs.as_ref(), &predicted, &mut tests);
            let crit = &self.crit_item[n_items.min(self.crit_item.len() - 1)];
            let all_disagree = items.iter().enumerate().all(|(i, k)| match k {
                ItemKind::Reference(_) => tests[i].1 > 0 && tests[i].0 > crit[tests[i].1],
                ItemKind::Tilt => true,
            });
            let epoch_alone = if all_disagree {
                self.solve(&on, tilt_obs.as_ref(), &prior_pose, None)
            } else {
                None
            };
            if let Some(e) = epoch_alone {
                iterations += e.iterations;
                let dof = n_eq - 6;
                let fits = if dof == 0 {
                    !start_obs.can_isolate()
                } else {
                    let mut t = Vec::new();
                    self.item_tests(&on, tilt_obs.as_ref(), &e, &mut t);
                    e.cost <= chi2_upper_quantile(alpha, dof as f64)
                        && t.iter().all(|&(s, q)| {
                            q == 0 || s <= self.crit_item[n_items.min(self.crit_item.len() - 1)][q]
                        })
                };
                if fits {
                    knocked = true;
                    // Nothing tests a pose from an epoch without redundancy.
                    self.unverified = dof == 0;
                    sol = e;
                }
            }
        }
        if !knocked {
            loop {
                self.item_tests(&on, tilt_obs.as_ref(), &sol, &mut tests);
                if global_passes(sol.cost, n_eq, &self.crit_global)
                    || !obsv.can_isolate()
                    || rejected_items.len() >= self.options.max_rejections
                {
                    break;
                }
                let crit = &self.crit_item[n_items.min(self.crit_item.len() - 1)];
                let worst = (0..n_items)
                    .filter(|&i| on[i] && tests[i].1 > 0)
                    .map(|i| (i, tests[i].0 / crit[tests[i].1]))
                    .filter(|(_, r)| r.is_finite())
                    .max_by(|a, b| a.1.total_cmp(&b.1));
                let Some((i, ratio)) = worst else { break };
                if ratio <= 1.0 {
                    break;
                }
                let mut trial_on = on.clone();
                trial_on[i] = false;
                let Some(s) = self.solve(
                    &trial_on,
                    tilt_obs.as_ref(),
                    &prior_pose,
                    Some((&prior_pose, &info)),
                ) else {
                    break;
                };
                iterations += s.iterations;
                on = trial_on;
                rejected_items.push(i);
                sol = s;
                obsv = classify(&on, &self.obs, &items);
                n_eq = equations(&obsv);
            }
        }
        if knocked {
            self.item_tests(&on, tilt_obs.as_ref(), &sol, &mut tests);
        }

        // Tests, persistence, declarations.
        let crit = self.crit_item[n_items.min(self.crit_item.len() - 1)];
        let model_test = if knocked {
            let dof = n_eq - 6;
            ModelTest::new(sol.cost, dof, alpha)
        } else if n_eq == 0 {
            ModelTest::new(0.0, 0, alpha)
        } else {
            ModelTest::with_critical(sol.cost, n_eq, alpha, self.crit_global[n_eq])
        };
        self.global_count = if model_test.passed || knocked {
            0
        } else {
            self.global_count + 1
        };
        if !knocked && model_test.passed && obsv.can_isolate() {
            // An epoch with redundancy of its own agrees with the estimate: verified.
            self.unverified = false;
        }
        let mut item_tests = Vec::with_capacity(n_items);
        let mut declared: Option<TrackingStatus> = None;
        let attributable = start_obs.can_isolate();
        for (i, kind) in items.iter().enumerate() {
            let (stat, q) = tests.get(i).copied().unwrap_or((f64::NAN, 0));
            let critical = if q > 0 { crit[q] } else { f64::INFINITY };
            let id: Arc<str> = match kind {
                ItemKind::Reference(s) => self.refs[*s].id.clone(),
                ItemKind::Tilt => self.tilt_id.clone(),
            };
            let exceeded = rejected_items.contains(&i) || (q > 0 && !(stat <= critical));
            // An epoch tested by the prior only counts the item its exclusion named.
            let counted = if attributable {
                Some(exceeded)
            } else if prior_tested {
                Some(prior_identified && rejected_items.contains(&i))
            } else {
                None
            };
            if let (Some(exceeded), false) = (counted, knocked) {
                let count = match kind {
                    ItemKind::Reference(s) => &mut self.counts[*s],
                    ItemKind::Tilt => &mut self.tilt_count,
                };
                *count = if exceeded { *count + 1 } else { 0 };
                if *count >= self.options.persistence && declared.is_none() {
                    match kind {
                        ItemKind::Reference(s) => {
                            self.moved[*s] = true;
                            declared = Some(TrackingStatus::ReferenceMoved { id: id.clone() });
                        }
                        ItemKind::Tilt => {
                            self.tilt_excluded = true;
                            declared = Some(TrackingStatus::TiltSensorFault);
                        }
                    }
                }
            }
            item_tests.push(ItemTest {
                id,
                statistic: stat,
                dof: q,
                critical,
                used: on[i],
            });
        }
        if knocked {
            self.counts.iter_mut().for_each(|c| *c = 0);
            self.tilt_count = 0;
        }
        if let Some(t) = &tilt_obs {
            if !on[t.item] {
                tilt_use = TiltUse::Rejected;
            }
        }
        let rejected: Vec<Arc<str>> = rejected_items
            .iter()
            .filter_map(|&i| match items[i] {
                ItemKind::Reference(s) => Some(self.refs[s].id.clone()),
                ItemKind::Tilt => None,
            })
            .collect();
        let status = if let Some(d) = declared {
            d
        } else if knocked {
            TrackingStatus::Reinitialised
        } else if !model_test.passed && self.global_count >= self.options.persistence {
            TrackingStatus::Fault
        } else if let TiltUse::Unusable(f) = tilt_use {
            TrackingStatus::TiltReadingFault(f)
        } else if matches!(obsv.determined, Determined::All | Determined::AllRedundant)
            && !self.unverified
        {
            TrackingStatus::Tracking
        } else {
            TrackingStatus::Degraded
        };
        let covariance = if !self.consider {
            sol.covariance
        } else if sol.generation == 0 {
            // Nothing solved: the prediction.
            let a = self.actual + q_dt;
            (a + a.transpose()) * 0.5
        } else {
            let prior = (!knocked).then_some(&info);
            self.consider_update(&on, tilt_obs.as_ref(), &sol, prior, &(self.actual + q_dt))
        };
        self.pose = sol.pose;
        self.cov = sol.covariance;
        self.actual = covariance;
        self.time = time;
        self.items = items;
        self.on = on;
        self.tests = tests;
        Ok(TrackedPose {
            time,
            pose: sol.pose,
            covariance,
            model_test,
            item_tests,
            status,
            observability: obsv,
            tilt: tilt_use,
            rejected,
            excluded: if self.moved.iter().any(|m| *m) {
                self.excluded()
            } else {
                Vec::new()
            },
            iterations,
        })
    }

    /// The consider covariance of the solution `sol` of an epoch (module docs of
    /// [`crate::tracking`], "Survey and calibration errors"): the filter weights each
    /// epoch as if the references' survey errors and `R_TS`'s error were new at every
    /// epoch, but they are the same at every epoch. With `e` the estimate's error, `b`
    /// those errors (`Σ_b` block-diagonal: the survey covariances, then `R_TS`'s), the
    /// whitened rows `J` (m × 6) of the items used, `G = ∂r/∂b` (m × 3K+3), `D` the
    /// covariance of the rows' own noise (`σ_θ² w²` per angle, the reading's 2×2),
    /// `P⁺` the solve's covariance and `Λ` the prior's information (zero for an epoch
    /// solved alone), the linearised update `e⁺ = M e⁻ − U b + P⁺Jᵀ n` with
    /// `M = P⁺Λ`, `U = P⁺JᵀG` gives
    ///
    /// `A⁺ = M A⁻ Mᵀ + P⁺JᵀDJP⁺ + U Σ_b Uᵀ − M X⁻ Uᵀ − U X⁻ᵀ Mᵀ`, `X⁺ = M X⁻ − U Σ_b`,
    ///
    /// `A = E[e eᵀ]`, `X = E[e bᵀ]` (A⁻ = A + Q, X⁻ = X: the random walk leaves `b`
    /// alone). With `Σ_b = 0` it is the filter's own `P⁺`.
    #[allow(clippy::needless_range_loop)] // block index arithmetic
    fn consider_update(
        &mut self,
        on: &[bool],
        tilt: Option<&TiltObs>,
        sol: &Solved,
        prior_info: Option<&Matrix6<f64>>,
        a_prior: &Matrix6<f64>,
    ) -> Matrix6<f64> {
        let k = self.refs.len();
        let nb = 3 * k + 3;
        let p = &sol.covariance;
        let x = &sol.pose;
        let r = x.rotation.matrix();
        let s2 = self.model.scan_angle_sigma().powi(2);
        // V D Vᵀ and U = Σ_i (P j_i) g_iᵀ.
        let mut vdv = Matrix6::zeros();
        let mut u = Matrix6xX::<f64>::zeros(nb);
        let mut i = 0;
        while i < self.obs.len() {
            let o = self.obs[i];
            let mut end = i + 1;
            while end < self.obs.len() && self.obs[end].item == o.item {
                end += 1;
            }
            let group = &self.obs[i..end];
            i = end;
            if !on[o.item] {
                continue;
            }
            let rf = &self.refs[o.slot];
            if rf.covariance == Matrix3::zeros() || group.len() == 1 {
                let q = r * rf.position.coords();
                let pt = q + x.translation;
                for o in group {
                    let Some(a) = angle_row(&self.model, s2, rf, r, &q, &pt, o) else {
                        continue;
                    };
                    let v = p * a.j;
                    vdv += v * v.transpose() * (s2 * a.w * a.w);
                    for c in 0..3 {
                        u.column_mut(3 * o.slot + c).axpy(a.g[c], &v, 1.0);
                    }
                }
            } else if let Some(b) = reference_block(&self.model, s2, rf, x, group) {
                let mut v = [Vector6::zeros(); MAX_FANS];
                for a in 0..b.n {
                    v[a] = p * b.j[a];
                    for c in 0..3 {
                        u.column_mut(3 * o.slot + c).axpy(b.g[a][c], &v[a], 1.0);
                    }
                }
                // D = σ² L⁻¹ L⁻ᵀ.
                for a in 0..b.n {
                    for c in 0..b.n {
                        let d: f64 =
                            (0..b.n).map(|k| b.linv[a][k] * b.linv[c][k]).sum::<f64>() * s2;
                        vdv += v[a] * v[c].transpose() * d;
                    }
                }
            }
        }
        if let Some(t) = tilt.filter(|t| on[t.item]) {
            let uu = r.column(2).into_owned();
            let a = uu.cross(&t.c[0]);
            let b = uu.cross(&t.c[1]);
            // The sensor-frame basis b_k = R_TS c_k and the up vector s = R_TS u.
            let su = self.r_ts * uu;
            let sb = [
                su.cross(&(self.r_ts * t.c[0])),
                su.cross(&(self.r_ts * t.c[1])),
            ];
            let mut v = [Vector6::zeros(); 2];
            for (kk, vk) in v.iter_mut().enumerate() {
                let (w0, w1) = (t.winv[(kk, 0)], t.winv[(kk, 1)]);
                let jr = a * w0 + b * w1;
                *vk = p * Vector6::new(jr[0], jr[1], jr[2], 0.0, 0.0, 0.0);
                let gk = sb[0] * w0 + sb[1] * w1;
                for c in 0..3 {
                    let mut col = u.column_mut(3 * k + c);
                    col.axpy(gk[c], vk, 1.0);
                }
            }
            let d = t.winv * t.reading * t.winv.transpose();
            for a_ in 0..2 {
                for b_ in 0..2 {
                    vdv += v[a_] * v[b_].transpose() * d[(a_, b_)];
                }
            }
        }
        // U Σ_b, block by block.
        let mut us = Matrix6xX::<f64>::zeros(nb);
        for blk in 0..=k {
            let sigma = if blk < k {
                self.refs[blk].covariance
            } else {
                self.r_ts_cov
            };
            let ub = u.columns(3 * blk, 3) * sigma;
            us.columns_mut(3 * blk, 3).copy_from(&ub);
        }
        let mut a: Matrix6<f64> = vdv + &us * u.transpose();
        let x_prior = &self.cross;
        if let Some(l) = prior_info {
            let m = p * l;
            let mxu: Matrix6<f64> = m * (x_prior * u.transpose());
            a += m * a_prior * m.transpose() - mxu - mxu.transpose();
            self.cross = m * x_prior - us;
        } else {
            self.cross = -us;
        }
        (a + a.transpose()) * 0.5
    }

    /// The steady-state covariance of this filter at the current pose, epochs every
    /// `dt` seconds seeing every fan of every reference not excluded and, with
    /// `with_tilt`, a tilt reading: the fixed point of the discrete Riccati iteration
    /// `P ← ((P + Q)⁻¹ + Jᵀ W J)⁻¹` (the information `Jᵀ W J` of one epoch at the
    /// current pose). It is the Cramér–Rao bound of the tracked pose for this
    /// configuration and motion model.
    ///
    /// # Errors
    /// [`TrackerError::NoSteadyState`] where some component is not observed (its
    /// variance grows without bound) or `dt` is not positive, or a reference is out of
    /// reach.
    pub fn steady_state(&self, dt: f64, with_tilt: bool) -> Result<SteadyState, TrackerError> {
        let no = |reason: NoSteadyState| TrackerError::NoSteadyState {
            reason: Box::new(reason),
        };
        if !(dt > 0.0) || !dt.is_finite() {
            return Err(no(NoSteadyState::BadInterval { dt }));
        }
        let mut info = Matrix6::zeros();
        let s2 = self.model.scan_angle_sigma().powi(2);
        let r = self.pose.rotation.matrix();
        for (slot, rf) in self.refs.iter().enumerate() {
            if self.moved[slot] {
                continue;
            }
            let q = r * rf.position.coords();
            let p = q + self.pose.translation;
            for m in 0..self.model.fan_count() {
                let (_, g) = self
                    .model
                    .scan_angle_with_gradient(m, &p)
                    .map_err(|source| {
                        no(NoSteadyState::Reference {
                            id: rf.id.to_string(),
                            source,
                        })
                    })?;
                if rf.covariance != Matrix3::zeros() && self.model.fan_count() > 1 {
                    continue;
                }
                let rg = r.transpose() * g;
                let var = s2 + rg.dot(&(rf.covariance * rg));
                let jr = q.cross(&g);
                let j = Vector6::new(jr[0], jr[1], jr[2], g[0], g[1], g[2]);
                info += j * j.transpose() / var;
            }
            if rf.covariance != Matrix3::zeros() && self.model.fan_count() > 1 {
                // The fans together (their survey error is common).
                let group: Vec<AngleObs> = (0..self.model.fan_count())
                    .map(|fan| AngleObs {
                        slot,
                        fan,
                        theta: 0.0,
                        item: 0,
                    })
                    .collect();
                let b = reference_block(&self.model, s2, rf, &self.pose, &group)
                    .ok_or(no(NoSteadyState::NotPositiveDefinite))?;
                for a in 0..b.n {
                    info += b.j[a] * b.j[a].transpose();
                }
            }
        }
        if with_tilt && !self.tilt_excluded {
            let u_s = self.r_ts * r.column(2);
            let reading = self.sensor.reading_from_up(&u_s).map_err(|e| {
                no(NoSteadyState::TiltSensor {
                    reason: TiltFailure::Reading(e),
                })
            })?;
            let t = self.tilt_obs(&reading, 0).map_err(|e| {
                no(NoSteadyState::TiltSensor {
                    reason: TiltFailure::Fault(e),
                })
            })?;
            let on = [true];
            let obs = [];
            let problem = EpochProblem {
                model: &self.model,
                refs: &self.refs,
                sigma2: s2,
                obs: &obs,
                on: &on,
                every: false,
                tilt: Some(&t),
                prior: None,
                current: Vec::new(),
                trial: Vec::new(),
            };
            let _ = problem.rows(&self.pose, |_, _, j| info += j * j.transpose());
        }
        let mut p = self.cov;
        let q = self.process_noise(&self.pose, dt);
        for it in 1..=200_000 {
            let pm = p + q;
            let next = pm
                .cholesky()
                .map(|c| c.inverse() + info)
                .and_then(|a| a.cholesky())
                .map(|c| c.inverse())
                .ok_or_else(|| no(NoSteadyState::NotPositiveDefinite))?;
            let next = (next + next.transpose()) * 0.5;
            let change = (0..6)
                .map(|k| ((next[(k, k)] - p[(k, k)]) / next[(k, k)]).abs())
                .fold(0.0, f64::max);
            p = next;
            if change < 1e-12 {
                return Ok(SteadyState {
                    covariance: p,
                    iterations: it,
                });
            }
        }
        Err(no(NoSteadyState::NotConverging))
    }
}
