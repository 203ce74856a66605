//! Reference receiver placement for the tracker (issue 14): which K of the candidate
//! locations to survey so that the tracked pose's predicted σ is smallest.
//!
//! # Information per candidate
//! With the transmitter at `(R_HT, t_HT)` and the tracker's left perturbation `(δ, ε)`
//! ([`crate::tracking`]), a reference at `p` in H with survey covariance `Σ_k` gives,
//! per fan m, the row `j_km = ((R p) × g, g)`, `g = ∂θ_m/∂p_T` at `p_T = R p + t`; its
//! M angles have the covariance `C_k = σ_θ² I + [h_aᵀ Σ_k h_b]` (`h = Rᵀg`: the survey
//! error is common to the fans), `C_k = L Lᵀ`, and the rows whitened together (the
//! tracker's rows) are `A_kᵀ = L⁻¹ [j_k1 … j_kM]ᵀ`. Its information is `A_k A_kᵀ`
//! (6 × M). The tilt sensor, if
//! used, adds the fixed `M_0 = A_0 A_0ᵀ` from its two rows `(u_T × R_TSᵀ b_i, 0)` whitened
//! by `(b_1, b_2)ᵀ Σ_u (b_1, b_2)` (`Σ_u` the sensor's up-vector covariance plus
//! `[u]× Σ_TS [u]×ᵀ`), as in the tracker's epoch.
//!
//! # Criterion
//! With `A` the Jacobian from `(δ, ε)` to the stand's `(ω, Δo)`
//! ([`stand_covariance`](crate::tracking::stand_covariance)), rows `a_ω3` (heading) and
//! `a_Δo,1..3` (position): `φ(M) = Σ_j c_jᵀ M⁻¹ c_j` with the columns `c_j` of
//! [`ReferenceCriterion`]: heading `c = a_ω3` (σ_h²), position `c_j = a_Δo,j`
//! (`tr Σ_pos`), or both weighted (`√w_h a_ω3`, `√w_p a_Δo,j`).
//!
//! # The convex design and its bound
//! Weights `w_k ∈ [0, 1]`, `Σ w_k = K`, `M(w) = M_0 + Σ_k w_k A_k A_kᵀ`. Sagnol's SOCP
//! (2011), with `C = [c_1 …]`:
//!
//! ```text
//!   minimise   u + Σ_k τ_k
//!   subject to Σ_k w_k = K,  w_k ≤ 1,   A_0 Z_0 + Σ_k A_k Z_k = C,
//!              ‖(2 vec Z_k, τ_k − w_k)‖ ≤ τ_k + w_k   (‖Z_k‖² ≤ τ_k w_k)
//!              ‖(2 vec Z_0, u − 1)‖ ≤ u + 1            (‖Z_0‖² ≤ u)
//! ```
//!
//! solved by Clarabel. Every K-subset is a feasible `w`, so the relaxed optimum bounds
//! every subset's `φ` from below. The reported [`ReferencePlan::bound`] is certified by
//! convexity whatever the solver's tolerance: with `g_k = −∂φ/∂w_k = ‖A_kᵀ M(w)⁻¹ C‖²`,
//! `φ* ≥ φ(w) − (Σ_{K largest} g_k − Σ_k w_k g_k)`.
//!
//! # Rounding and polish
//! The K largest weights, then exchanges (swap one chosen for one unchosen candidate
//! while the exact `φ(M_0 + Σ_chosen A_k A_kᵀ)` drops; the same from the naive set,
//! the better kept), and the gap
//! `φ(chosen) / bound − 1 ≥ 0`. The naive choice for comparison: the K candidates
//! nearest to the transmitter's origin.

use super::{ConicStatus, PlanningError, SolverFailure};
use crate::frames::{skew, Pose, Rotation, H, I, T};
use crate::linalg::csc;
use crate::sensors::{SweepModel, TiltSensorModel};
use crate::tracking::ReferenceReceiver;
use crate::Invalid;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, SolverStatus,
    SupportedConeT::{NonnegativeConeT, SecondOrderConeT, ZeroConeT},
};
use nalgebra::{DMatrix, Matrix3, Matrix6, Vector3, Vector6};

/// What the placement minimises (`φ = Σ_j c_jᵀ M⁻¹ c_j`, see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ReferenceCriterion {
    /// The heading variance σ_h² (rad²).
    Heading,
    /// The trace of the position covariance of the stand's origin in H (m²).
    Position,
    /// `w_h σ_h² + w_p tr Σ_pos` (weights ≥ 0, not both zero; `w_h` in m²/rad² makes
    /// the sum m² with `w_p = 1`).
    Weighted {
        /// `w_h`.
        heading: f64,
        /// `w_p`.
        position: f64,
    },
}

/// The tilt sensor as the tracker uses it: its model, `R_TS` and the covariance of its
/// left perturbation (rad²).
#[derive(Debug, Clone, Copy)]
pub struct TiltInformation<'a, S: TiltSensorModel> {
    /// The sensor model (its reading noise gives `Σ_u`).
    pub sensor: &'a S,
    /// `R_TS`.
    pub rotation: Rotation<T, I>,
    /// Covariance of `R_TS`'s left perturbation, rad².
    pub covariance: Matrix3<f64>,
}

/// Predicted 1σ of a reference set in the stand's terms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceSigma {
    /// Heading σ, rad.
    pub heading: f64,
    /// `√tr Σ_pos` of the stand's origin, m.
    pub position: f64,
    /// The criterion's value `φ`.
    pub value: f64,
}

/// A placement: the chosen candidates with their predicted σ, the relaxation's bound,
/// the gap, and the naive choice for comparison.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct ReferencePlan {
    /// Indices of the chosen candidates (ascending).
    pub chosen: Vec<usize>,
    /// Predicted σ of the chosen set.
    pub sigma: ReferenceSigma,
    /// Certified lower bound on `φ` of every K-subset.
    pub bound: f64,
    /// `φ(chosen) / bound − 1` (≥ 0).
    pub gap: f64,
    /// The relaxed weights `w_k`.
    pub weights: Vec<f64>,
    /// Exchanges made by the polish (of the start kept).
    pub exchanges: usize,
    /// The naive choice (the K candidates nearest to the transmitter's origin).
    pub naive: Vec<usize>,
    /// Its predicted σ (`None` when it does not determine the pose).
    pub naive_sigma: Option<ReferenceSigma>,
}

/// The design problem of one transmitter pose over candidate reference locations.
#[derive(Debug, Clone)]
pub struct ReferenceDesign {
    /// Per candidate `A_k` (6 × M), scaled by `1/σ_θ` away (`A_k σ_θ`).
    factors: Vec<DMatrix<f64>>,
    /// `M_0 σ_θ²`.
    fixed: Matrix6<f64>,
    /// Columns `c_j`.
    columns: Vec<Vector6<f64>>,
    /// Heading row and position rows of the stand Jacobian.
    stand: Matrix6<f64>,
    /// σ_θ².
    scale: f64,
    /// Distance of each candidate from the transmitter's origin, m.
    distance: Vec<f64>,
}

fn bad(msg: String) -> PlanningError {
    PlanningError::BadCandidates(msg)
}

impl ReferenceDesign {
    /// The design of `model` at `pose` (`p_T = R_HT p_H + t_HT`) with the tilt sensor
    /// (`None`: references only) over `candidates` (their survey covariances carried).
    ///
    /// # Errors
    /// [`PlanningError::BadCandidates`] for no candidates, a candidate that fails
    /// [`ReferenceReceiver::validate`] or that a fan does not reach (named by index and
    /// id); [`PlanningError::BadSetting`] for a bad criterion weight or a scan angle σ
    /// that is not positive; [`PlanningError::NotFinite`] for a non-finite pose.
    pub fn new<M: SweepModel, S: TiltSensorModel>(
        model: &M,
        pose: &Pose<H, T>,
        tilt: Option<&TiltInformation<'_, S>>,
        candidates: &[ReferenceReceiver],
        criterion: ReferenceCriterion,
    ) -> Result<Self, PlanningError> {
        if candidates.is_empty() {
            return Err(bad("none given".into()));
        }
        if !pose.translation.iter().all(|v| v.is_finite())
            || !pose.rotation.matrix().iter().all(|v| v.is_finite())
        {
            return Err(PlanningError::NotFinite("transmitter pose"));
        }
        let sigma = model.scan_angle_sigma();
        if !(sigma.is_finite() && sigma > 0.0) {
            return Err(PlanningError::BadSetting {
                item: "scan angle sigma",
                reason: Box::new(Invalid::NotPositiveFinite {
                    value: sigma,
                    what: "angle",
                }),
            });
        }
        let (wh, wp) = match criterion {
            ReferenceCriterion::Heading => (1.0, 0.0),
            ReferenceCriterion::Position => (0.0, 1.0),
            ReferenceCriterion::Weighted { heading, position } => {
                if !(heading.is_finite() && position.is_finite())
                    || heading < 0.0
                    || position < 0.0
                    || heading + position <= 0.0
                {
                    return Err(PlanningError::BadSetting {
                        item: "criterion weights",
                        reason: Box::new(Invalid::Weights { heading, position }),
                    });
                }
                (heading, position)
            }
        };
        let r = *pose.rotation.matrix();
        let origin = -(r.transpose() * pose.translation);
        let fans = model.fan_count();
        let mut factors = Vec::with_capacity(candidates.len());
        let mut distance = Vec::with_capacity(candidates.len());
        for (k, c) in candidates.iter().enumerate() {
            c.validate()
                .map_err(|e| bad(format!("{k} ({}): {e}", c.id)))?;
            let q = r * c.position.coords();
            let p = q + pose.translation;
            // Unwhitened rows (in units of σ_θ) and the angles' covariance
            // C = I + [h_aᵀ Σ_k h_b] / σ_θ² (h = R_HTᵀ g; the survey error is common to
            // the fans), then A_k = Jᵀ L⁻ᵀ with C = L Lᵀ.
            let mut jm = DMatrix::zeros(6, fans);
            let mut h = Vec::with_capacity(fans);
            for m in 0..fans {
                let (_, g) = model.scan_angle_with_gradient(m, &p).map_err(|e| {
                    bad(format!(
                        "{k} ({}): fan {} does not reach it: {e}",
                        c.id,
                        m + 1
                    ))
                })?;
                h.push(r.transpose() * g);
                let jr = q.cross(&g);
                let col = Vector6::new(jr[0], jr[1], jr[2], g[0], g[1], g[2]);
                if !col.iter().all(|v| v.is_finite()) {
                    return Err(bad(format!("{k} ({}): non-finite gradient", c.id)));
                }
                jm.set_column(m, &col);
            }
            let cm = DMatrix::from_fn(fans, fans, |i, j| {
                f64::from(u8::from(i == j)) + h[i].dot(&(c.covariance * h[j])) / (sigma * sigma)
            });
            let a = match cm.cholesky() {
                Some(ch) => {
                    // A = Jᵀ L⁻ᵀ ⇔ L Aᵀ = J (row by row: solve L x = J_row).
                    let at = ch
                        .l()
                        .solve_lower_triangular(&jm.transpose())
                        .ok_or_else(|| bad(format!("{k} ({}): singular angle covariance", c.id)))?;
                    at.transpose()
                }
                None => return Err(bad(format!("{k} ({}): singular angle covariance", c.id))),
            };
            if !a.iter().all(|v| v.is_finite()) {
                return Err(bad(format!("{k} ({}): non-finite gradient", c.id)));
            }
            factors.push(a);
            distance.push((c.position.coords() - origin).norm());
        }
        let mut fixed = Matrix6::zeros();
        if let Some(t) = tilt {
            let u = r.column(2).into_owned();
            let u_s = t.rotation.matrix() * u;
            let fault = |source| PlanningError::TiltSensor { source };
            let reading = t.sensor.reading_from_up(&u_s).map_err(fault)?;
            let up = t.sensor.up_vector(&reading).map_err(fault)?;
            let us = up.direction;
            let e = if us.x.abs() < 0.9 {
                Vector3::x()
            } else {
                Vector3::y()
            };
            let b1 = (e - us * us.dot(&e)).normalize();
            let b2 = us.cross(&b1);
            let ux = skew(&us);
            let cov = up.covariance + ux * t.covariance * ux.transpose();
            let s2 = nalgebra::Matrix2::new(
                b1.dot(&(cov * b1)),
                b1.dot(&(cov * b2)),
                b2.dot(&(cov * b1)),
                b2.dot(&(cov * b2)),
            ) / (sigma * sigma);
            let winv = s2
                .try_inverse()
                .filter(|w| w.iter().all(|v| v.is_finite()))
                .ok_or_else(|| PlanningError::BadSetting {
                    item: "tilt sensor",
                    reason: Box::new(Invalid::Required("singular up-vector covariance")),
                })?;
            let rt = t.rotation.matrix().transpose();
            let c = [u.cross(&(rt * b1)), u.cross(&(rt * b2))];
            for i in 0..2 {
                for j in 0..2 {
                    let mut blk = Matrix6::zeros();
                    blk.fixed_view_mut::<3, 3>(0, 0)
                        .copy_from(&(c[i] * c[j].transpose() * winv[(i, j)]));
                    fixed += blk;
                }
            }
        }
        // the stand Jacobian A: A Σ Aᵀ = stand_covariance(pose, Σ)
        let a = crate::tracking::stand_jacobian(pose);
        let mut columns = Vec::new();
        if wh > 0.0 {
            columns.push(a.row(2).transpose() * wh.sqrt());
        }
        if wp > 0.0 {
            for j in 3..6 {
                columns.push(a.row(j).transpose() * wp.sqrt());
            }
        }
        Ok(Self {
            factors,
            fixed,
            columns,
            stand: a,
            scale: sigma * sigma,
            distance,
        })
    }

    /// The number of candidates.
    pub fn len(&self) -> usize {
        self.factors.len()
    }

    /// Whether there are no candidates (never, once built).
    pub fn is_empty(&self) -> bool {
        self.factors.is_empty()
    }

    fn moment(&self, w: &[f64]) -> Matrix6<f64> {
        let mut m = self.fixed;
        for (wk, a) in w.iter().zip(&self.factors) {
            if *wk != 0.0 {
                let aa = a * a.transpose();
                m += Matrix6::from_iterator(aa.iter().copied()) * *wk;
            }
        }
        m
    }

    fn set_moment(&self, set: &[usize]) -> Matrix6<f64> {
        let mut w = vec![0.0; self.len()];
        for &k in set {
            if let Some(x) = w.get_mut(k) {
                *x += 1.0;
            }
        }
        self.moment(&w)
    }

    /// Scaled `φ` at `m`, `None` when singular.
    fn phi(&self, m: &Matrix6<f64>) -> Option<f64> {
        let chol = m.cholesky()?;
        let d = chol.l().diagonal();
        if !(d.min() * d.min() > 1e-12 * d.max() * d.max()) {
            return None;
        }
        let v: f64 = self.columns.iter().map(|c| c.dot(&chol.solve(c))).sum();
        v.is_finite().then_some(v)
    }

    /// The covariance of `(δ, ε)` of a set (indices into the candidates) for one
    /// epoch: `(M_0 + Σ_{k ∈ set} A_k A_kᵀ)⁻¹`; `None` when the set (with the tilt
    /// sensor) does not determine the pose or an index is out of range.
    pub fn covariance(&self, set: &[usize]) -> Option<Matrix6<f64>> {
        if set.iter().any(|&k| k >= self.len()) {
            return None;
        }
        let m = self.set_moment(set);
        self.phi(&m)?;
        m.try_inverse().map(|c| c * self.scale)
    }

    /// The predicted σ of a set (see [`covariance`](Self::covariance)).
    pub fn sigma(&self, set: &[usize]) -> Option<ReferenceSigma> {
        let c = self.covariance(set)?;
        let s = self.stand * c * self.stand.transpose();
        let value = self.columns.iter().map(|v| v.dot(&(c * v))).sum();
        Some(ReferenceSigma {
            heading: s[(2, 2)].sqrt(),
            position: (s[(3, 3)] + s[(4, 4)] + s[(5, 5)]).sqrt(),
            value,
        })
    }

    /// `φ` of a set (unscaled; `None` as [`covariance`](Self::covariance)).
    pub fn value(&self, set: &[usize]) -> Option<f64> {
        self.sigma(set).map(|s| s.value)
    }

    /// The K candidates nearest to the transmitter's origin `o_H = −R_HTᵀ t_HT`.
    pub fn nearest(&self, k: usize) -> Vec<usize> {
        let mut idx: Vec<usize> = (0..self.len()).collect();
        idx.sort_by(|&a, &b| self.distance[a].total_cmp(&self.distance[b]));
        idx.truncate(k);
        idx.sort_unstable();
        idx
    }

    /// `(g_k)`, `g_k = ‖A_kᵀ M(w)⁻¹ C‖²` (scaled).
    fn gradient(&self, w: &[f64]) -> Option<Vec<f64>> {
        let inv = self.moment(w).try_inverse()?;
        Some(
            self.factors
                .iter()
                .map(|a| {
                    self.columns
                        .iter()
                        .map(|c| (a.transpose() * (inv * c)).norm_squared())
                        .sum()
                })
                .collect(),
        )
    }

    /// Solves the relaxation (module docs): the weights and the certified bound
    /// (scaled).
    fn relax(&self, k: usize) -> Result<(Vec<f64>, f64), PlanningError> {
        let n = self.len();
        let mcol = self.columns.len();
        let eig = self.fixed.symmetric_eigen();
        let fmax = eig.eigenvalues.max().max(0.0);
        let froot: Vec<Vector6<f64>> = (0..6)
            .filter(|&i| eig.eigenvalues[i] > 1e-12 * fmax.max(1e-300))
            .map(|i| eig.eigenvectors.column(i) * eig.eigenvalues[i].sqrt())
            .collect();
        let r = froot.len();
        let iw = 0;
        let it = n;
        let mut iz = Vec::with_capacity(n);
        let mut next = 2 * n;
        for a in &self.factors {
            iz.push(next);
            next += a.ncols() * mcol;
        }
        let iu = next;
        let izf = iu + 1;
        let nvar = izf + r * mcol;
        let mut q = vec![0.0; nvar];
        q[it..it + n].iter_mut().for_each(|v| *v = 1.0);
        q[iu] = 1.0;
        let mut trip = Vec::new();
        let mut b = Vec::new();
        let mut cones = Vec::new();
        for c in 0..n {
            trip.push((0, iw + c, 1.0));
        }
        b.push(k as f64);
        for (j, col) in self.columns.iter().enumerate() {
            let row0 = 1 + 6 * j;
            for (c, a) in self.factors.iter().enumerate() {
                let mc = a.ncols();
                for l in 0..mc {
                    let var = iz[c] + mc * j + l;
                    for i in 0..6 {
                        trip.push((row0 + i, var, a[(i, l)]));
                    }
                }
            }
            for (l, f) in froot.iter().enumerate() {
                for i in 0..6 {
                    trip.push((row0 + i, izf + r * j + l, f[i]));
                }
            }
            b.extend_from_slice(col.as_slice());
        }
        let mut row = 1 + 6 * mcol;
        cones.push(ZeroConeT(row));
        for c in 0..n {
            trip.push((row + c, iw + c, 1.0));
            b.push(1.0);
        }
        cones.push(NonnegativeConeT(n));
        row += n;
        for (c, a) in self.factors.iter().enumerate() {
            let len = a.ncols() * mcol;
            trip.push((row, it + c, -1.0));
            trip.push((row, iw + c, -1.0));
            trip.push((row + 1, it + c, -1.0));
            trip.push((row + 1, iw + c, 1.0));
            b.extend_from_slice(&[0.0, 0.0]);
            for l in 0..len {
                trip.push((row + 2 + l, iz[c] + l, -2.0));
                b.push(0.0);
            }
            cones.push(SecondOrderConeT(2 + len));
            row += 2 + len;
        }
        trip.push((row, iu, -1.0));
        trip.push((row + 1, iu, -1.0));
        b.extend_from_slice(&[1.0, -1.0]);
        for l in 0..r * mcol {
            trip.push((row + 2 + l, izf + l, -2.0));
            b.push(0.0);
        }
        cones.push(SecondOrderConeT(2 + r * mcol));
        row += 2 + r * mcol;
        let a = csc(row, nvar, &trip);
        let p = CscMatrix::zeros((nvar, nvar));
        let settings = DefaultSettings {
            verbose: false,
            tol_gap_abs: 1e-10,
            tol_gap_rel: 1e-8,
            tol_feas: 1e-9,
            max_iter: 200,
            ..DefaultSettings::default()
        };
        let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings)
            .map_err(|_| PlanningError::Solver(SolverFailure::SetupFailed))?;
        solver.solve();
        match solver.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {}
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                return Err(bad(format!(
                    "no {k} of them determine the criterion's pose components"
                )))
            }
            other => {
                return Err(PlanningError::Solver(SolverFailure::Stopped(
                    ConicStatus::from_clarabel(other),
                )))
            }
        }
        let x = &solver.solution.x;
        if x.iter().any(|v| !v.is_finite()) {
            return Err(PlanningError::Solver(SolverFailure::NonFiniteSolution));
        }
        let w: Vec<f64> = x[iw..iw + n].iter().map(|v| v.clamp(0.0, 1.0)).collect();
        let degenerate = || bad(format!("no {k} of them determine the pose"));
        let value = self.phi(&self.moment(&w)).ok_or_else(degenerate)?;
        let g = self.gradient(&w).ok_or_else(degenerate)?;
        let mut sorted = g.clone();
        sorted.sort_by(|a, b| b.total_cmp(a));
        let top: f64 = sorted.iter().take(k).sum();
        let lin: f64 = g.iter().zip(&w).map(|(g, w)| g * w).sum();
        Ok((w, value - (top - lin).max(0.0)))
    }

    /// Exchanges (swap one chosen for one unchosen candidate, the best swap each
    /// sweep) while the exact scaled `φ` drops: the set, its `φ` and the swaps made.
    fn polish(&self, mut chosen: Vec<usize>) -> (Vec<usize>, Option<f64>, usize) {
        let n = self.len();
        let k = chosen.len();
        let mut best = self.phi(&self.set_moment(&chosen));
        let mut exchanges = 0;
        for _ in 0..100 {
            let mut improved: Option<(usize, usize, f64)> = None;
            for i in 0..k {
                for c in 0..n {
                    if chosen.contains(&c) {
                        continue;
                    }
                    let mut trial = chosen.clone();
                    trial[i] = c;
                    if let Some(v) = self.phi(&self.set_moment(&trial)) {
                        let better = match best {
                            Some(b) => v < b - 1e-12 * b.abs(),
                            None => true,
                        };
                        if better && improved.is_none_or(|(_, _, b)| v < b) {
                            improved = Some((i, c, v));
                        }
                    }
                }
            }
            match improved {
                Some((i, c, v)) => {
                    chosen[i] = c;
                    best = Some(v);
                    exchanges += 1;
                }
                None => break,
            }
        }
        (chosen, best, exchanges)
    }

    /// Plans `k` references (module docs).
    ///
    /// # Errors
    /// [`PlanningError::BadSetting`] for `k = 0` or `k` above the candidates;
    /// [`PlanningError::BadCandidates`] when no `k` of them (with the tilt sensor)
    /// determine the pose; [`PlanningError::Solver`] when Clarabel fails.
    pub fn plan(&self, k: usize) -> Result<ReferencePlan, PlanningError> {
        let n = self.len();
        if k == 0 || k > n {
            return Err(PlanningError::BadSetting {
                item: "references K",
                reason: Box::new(Invalid::NotInCount {
                    value: k,
                    count: n,
                    what: "the candidates",
                }),
            });
        }
        // the relaxation is feasible only if all candidates together determine the pose
        let uniform = vec![k as f64 / n as f64; n];
        if self.phi(&self.moment(&uniform)).is_none() {
            return Err(bad(format!(
                "the {n} candidates{} do not determine the pose",
                if self.fixed == Matrix6::zeros() {
                    ""
                } else {
                    " with the tilt sensor"
                }
            )));
        }
        let (weights, bound) = self.relax(k)?;
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&a, &b| weights[b].total_cmp(&weights[a]));
        // the rounded set polished; the nearest set polished as a second start (the
        // exchanges find a local optimum only), the better kept
        let (mut chosen, best, mut exchanges) = self.polish(order[..k].to_vec());
        let (other, other_best, other_moves) = self.polish(self.nearest(k));
        if let Some(o) = other_best {
            if best.is_none_or(|b| o < b) {
                chosen = other;
                exchanges = other_moves;
            }
        }
        chosen.sort_unstable();
        let sigma = self
            .sigma(&chosen)
            .ok_or_else(|| bad(format!("no {k} of them determine the pose")))?;
        let bound = bound * self.scale;
        let gap = (sigma.value / bound - 1.0).max(0.0);
        let naive = self.nearest(k);
        let naive_sigma = self.sigma(&naive);
        Ok(ReferencePlan {
            chosen,
            sigma,
            bound,
            gap,
            weights,
            exchanges,
            naive,
            naive_sigma,
        })
    }
}
