//! The convex design over candidates and its rounding (see the module docs of
//! [`planning`](super)).

use super::{ConicStatus, Criterion, PlanningError, SolverFailure};
use crate::linalg::csc;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, SolverStatus,
    SupportedConeT::{SecondOrderConeT, ZeroConeT},
};
use nalgebra::{Matrix3, Matrix3x2};

/// Candidates of the first column-generation round.
pub(super) const FIRST: usize = 96;
/// Candidates added per round at most.
pub(super) const ADD: usize = 32;

/// The pieces of one design problem, scaled so that the information matrices are O(1).
pub(super) struct Design<'a> {
    /// Per candidate `A_c` with `A_c A_cᵀ = M_c / scale`.
    pub factors: &'a [Matrix3x2<f64>],
    /// Per candidate `M_c / scale`.
    pub infos: &'a [Matrix3<f64>],
    /// The fixed information `F / scale`.
    pub fixed: Matrix3<f64>,
    /// N.
    pub n: f64,
    /// `K = Σ c_k c_kᵀ` of the criterion (c or A) and its columns `c_k`.
    pub columns: Vec<nalgebra::Vector3<f64>>,
    /// The criterion.
    pub criterion: Criterion,
}

/// The convex solution: weights, the criterion's value at them (scaled), the KKT
/// violation and the solver iterations.
pub(super) struct Relaxed {
    pub weights: Vec<f64>,
    pub value: f64,
    /// `φ(w) − (max_c g_c − Σ w g)`: a lower bound on the optimum (φ is convex).
    pub bound: f64,
    pub kkt_violation: f64,
    pub iterations: usize,
}

impl Design<'_> {
    /// `M(w) = F + N Σ w_c M_c`.
    pub fn moment(&self, w: &[f64]) -> Matrix3<f64> {
        let mut m = self.fixed;
        for (wc, mc) in w.iter().zip(self.infos) {
            if *wc != 0.0 {
                m += mc * (self.n * wc);
            }
        }
        m
    }

    /// The criterion at information `m`: `Σ c_kᵀ m⁻¹ c_k` (c, A), `−log det m` (D);
    /// `None` when `m` is singular.
    pub fn value(&self, m: &Matrix3<f64>) -> Option<f64> {
        let chol = m.cholesky()?;
        // a rank-deficient information passes Cholesky with a round-off pivot
        let d = chol.l().diagonal();
        if !(d.min() * d.min() > 1e-12 * d.max() * d.max()) {
            return None;
        }
        let v = match self.criterion {
            Criterion::D => -chol
                .l()
                .diagonal()
                .iter()
                .map(|d| 2.0 * d.ln())
                .sum::<f64>(),
            _ => self
                .columns
                .iter()
                .map(|c| c.dot(&chol.solve(c)))
                .sum::<f64>(),
        };
        v.is_finite().then_some(v)
    }

    /// The directional derivatives `g_c = −∂φ/∂w_c` and `λ = Σ w_c g_c`: the general
    /// equivalence theorem says `max_c g_c ≤ λ` at the optimum.
    pub fn gradient(&self, w: &[f64]) -> Option<(Vec<f64>, f64)> {
        let inv = self.moment(w).try_inverse()?;
        let g_mat = match self.criterion {
            Criterion::D => inv,
            _ => {
                let mut k = Matrix3::zeros();
                for c in &self.columns {
                    k += c * c.transpose();
                }
                inv * k * inv
            }
        };
        let g: Vec<f64> = self
            .infos
            .iter()
            .map(|mc| self.n * (g_mat.component_mul(mc)).sum())
            .collect();
        let lambda: f64 = g.iter().zip(w).map(|(g, w)| g * w).sum();
        Some((g, lambda))
    }

    /// `(max_c g_c, λ)` ([`gradient`](Self::gradient)).
    pub fn kkt(&self, w: &[f64]) -> (f64, f64) {
        match self.gradient(w) {
            Some((g, lambda)) => (g.iter().copied().fold(f64::NEG_INFINITY, f64::max), lambda),
            None => (f64::INFINITY, 0.0),
        }
    }

    fn relaxed(&self, weights: Vec<f64>, iterations: usize) -> Option<Relaxed> {
        let value = self.value(&self.moment(&weights))?;
        let (max, lambda) = self.kkt(&weights);
        if !(lambda > 0.0) || !max.is_finite() {
            return None;
        }
        Some(Relaxed {
            bound: value - (max - lambda).max(0.0),
            kkt_violation: max / lambda - 1.0,
            weights,
            value,
            iterations,
        })
    }

    /// Solves the relaxation: the SOCP by Clarabel for c and A, the multiplicative
    /// algorithm for D.
    ///
    /// Over many candidates, by column generation: the relaxation on an evenly strided
    /// subset of [`FIRST`] candidates, then repeatedly with the [`ADD`] candidates of
    /// the largest `g_c` above every active one added, until no candidate outside the
    /// active set has a larger `g_c` than the active ones (the equivalence theorem over
    /// the whole set, to the solver's tolerance). The bound is certified over all
    /// candidates.
    pub fn solve(&self) -> Result<Relaxed, PlanningError> {
        let k = self.infos.len();
        if k <= FIRST {
            return self.solve_all();
        }
        let mut active: Vec<usize> = (0..FIRST).map(|i| i * k / FIRST).collect();
        let mut is_active = vec![false; k];
        active.iter().for_each(|&i| is_active[i] = true);
        let mut iterations = 0;
        loop {
            let factors: Vec<Matrix3x2<f64>> = active.iter().map(|&i| self.factors[i]).collect();
            let infos: Vec<Matrix3<f64>> = active.iter().map(|&i| self.infos[i]).collect();
            let sub = Design {
                factors: &factors,
                infos: &infos,
                fixed: self.fixed,
                n: self.n,
                columns: self.columns.clone(),
                criterion: self.criterion,
            };
            let r = sub.solve_all()?;
            iterations += r.iterations;
            let mut w = vec![0.0; k];
            for (j, &i) in active.iter().enumerate() {
                w[i] = r.weights[j];
            }
            let (g, _) = self.gradient(&w).ok_or(PlanningError::Undetermined(
                "singular information at the solution",
            ))?;
            let top = active
                .iter()
                .map(|&i| g[i])
                .fold(f64::NEG_INFINITY, f64::max);
            let mut out: Vec<usize> = (0..k).filter(|&i| !is_active[i] && g[i] > top).collect();
            if out.is_empty() || active.len() >= k {
                return self
                    .relaxed(w, iterations)
                    .ok_or(PlanningError::Undetermined(
                        "singular information at the solution",
                    ));
            }
            out.sort_by(|&a, &b| g[b].total_cmp(&g[a]));
            for &i in out.iter().take(ADD) {
                is_active[i] = true;
                active.push(i);
            }
        }
    }

    fn solve_all(&self) -> Result<Relaxed, PlanningError> {
        match self.criterion {
            Criterion::D => self.multiplicative(),
            _ => self.socp(),
        }
    }

    /// Titterington's multiplicative algorithm `w_c ← w_c g_c / λ`.
    fn multiplicative(&self) -> Result<Relaxed, PlanningError> {
        let k = self.infos.len();
        let mut w = vec![1.0 / k as f64; k];
        let mut iterations = 0;
        for it in 0..1000 {
            iterations = it + 1;
            let Some(inv) = self.moment(&w).try_inverse() else {
                break;
            };
            let g: Vec<f64> = self
                .infos
                .iter()
                .map(|mc| self.n * inv.component_mul(mc).sum())
                .collect();
            let lambda: f64 = g.iter().zip(&w).map(|(g, w)| g * w).sum();
            if !(lambda > 0.0) {
                break;
            }
            let max = g.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            if max / lambda - 1.0 < 1e-4 {
                break;
            }
            for (wc, gc) in w.iter_mut().zip(&g) {
                *wc *= gc / lambda;
            }
            let s: f64 = w.iter().sum();
            w.iter_mut().for_each(|x| *x /= s);
        }
        self.relaxed(w, iterations)
            .ok_or(PlanningError::Undetermined(
                "singular information at the D-optimal weights",
            ))
    }

    /// The SOCP (Sagnol 2011, with a fixed part): variables `w, τ, Z_c, u, Z_F`.
    fn socp(&self) -> Result<Relaxed, PlanningError> {
        let k = self.infos.len();
        let m = self.columns.len();
        // a square root of F (3 × r)
        let eig = self.fixed.symmetric_eigen();
        let fmax = eig.eigenvalues.max().max(0.0);
        let froot: Vec<nalgebra::Vector3<f64>> = (0..3)
            .filter(|&i| eig.eigenvalues[i] > 1e-12 * fmax.max(1e-300))
            .map(|i| eig.eigenvectors.column(i) * eig.eigenvalues[i].sqrt())
            .collect();
        let r = froot.len();
        let iw = 0;
        let it = k;
        let iz = 2 * k;
        let iu = iz + 2 * m * k;
        let izf = iu + 1;
        let nvar = izf + r * m;
        let mut q = vec![0.0; nvar];
        for c in 0..k {
            q[it + c] = 1.0 / self.n;
        }
        q[iu] = 1.0;
        let mut trip: Vec<(usize, usize, f64)> = Vec::with_capacity(k * (2 + 8 * m) + 16);
        let mut b = Vec::new();
        let mut cones = Vec::new();
        // equalities: Σ w = 1; Σ_c A_c z_{c,j} + A_F z_{F,j} = c_j
        for c in 0..k {
            trip.push((0, iw + c, 1.0));
        }
        b.push(1.0);
        for (j, col) in self.columns.iter().enumerate() {
            let row0 = 1 + 3 * j;
            for (c, a) in self.factors.iter().enumerate() {
                for l in 0..2 {
                    let var = iz + 2 * m * c + 2 * j + l;
                    for i in 0..3 {
                        trip.push((row0 + i, var, a[(i, l)]));
                    }
                }
            }
            for (l, f) in froot.iter().enumerate() {
                let var = izf + r * j + l;
                for i in 0..3 {
                    trip.push((row0 + i, var, f[i]));
                }
            }
            b.extend_from_slice(col.as_slice());
        }
        let mut row = 1 + 3 * m;
        cones.push(ZeroConeT(row));
        // per candidate: (τ+w, τ−w, 2 z) ∈ SOC
        for c in 0..k {
            trip.push((row, it + c, -1.0));
            trip.push((row, iw + c, -1.0));
            trip.push((row + 1, it + c, -1.0));
            trip.push((row + 1, iw + c, 1.0));
            b.extend_from_slice(&[0.0, 0.0]);
            for l in 0..2 * m {
                trip.push((row + 2 + l, iz + 2 * m * c + l, -2.0));
                b.push(0.0);
            }
            cones.push(SecondOrderConeT(2 + 2 * m));
            row += 2 + 2 * m;
        }
        // fixed part: (u+1, u−1, 2 z_F) ∈ SOC, or u ≥ 0 without one
        trip.push((row, iu, -1.0));
        trip.push((row + 1, iu, -1.0));
        b.extend_from_slice(&[1.0, -1.0]);
        for l in 0..r * m {
            trip.push((row + 2 + l, izf + l, -2.0));
            b.push(0.0);
        }
        cones.push(SecondOrderConeT(2 + r * m));
        row += 2 + r * m;
        let a = csc(row, nvar, &trip);
        let p = CscMatrix::zeros((nvar, nvar));
        let settings = DefaultSettings {
            verbose: false,
            tol_gap_abs: 1e-9,
            tol_gap_rel: 1e-7,
            tol_feas: 1e-8,
            max_iter: 100,
            // refinement of the KKT solves changes no digit the certified bound keeps
            // (as in the constrained backend) and costs a quarter of the solve
            iterative_refinement_enable: false,
            ..DefaultSettings::default()
        };
        let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings)
            .map_err(|_| PlanningError::Solver(SolverFailure::SetupFailed))?;
        solver.solve();
        match solver.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {}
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
        let mut w: Vec<f64> = x[iw..iw + k].iter().map(|v| v.max(0.0)).collect();
        let s: f64 = w.iter().sum();
        if !(s > 0.0) {
            return Err(PlanningError::Solver(SolverFailure::ZeroWeights));
        }
        w.iter_mut().for_each(|v| *v /= s);
        self.relaxed(w, solver.solution.iterations as usize)
            .ok_or(PlanningError::Solver(SolverFailure::SingularInformation))
    }

    /// Efficient rounding (Pukelsheim & Rieder 1992) of `w` to `n` points (indices,
    /// with repetition), over the support `w_c > 1e-4 max w`.
    pub fn round(&self, w: &[f64], n: usize) -> Vec<usize> {
        let wmax = w.iter().copied().fold(0.0, f64::max);
        let mut support: Vec<usize> = (0..w.len()).filter(|&c| w[c] > 1e-4 * wmax).collect();
        // more support points than N: keep the N heaviest
        if support.len() > n {
            support.sort_by(|&a, &b| w[b].total_cmp(&w[a]));
            support.truncate(n);
        }
        let total: f64 = support.iter().map(|&c| w[c]).sum();
        let l = support.len() as f64;
        let mut counts: Vec<usize> = support
            .iter()
            .map(|&c| ((n as f64 - l / 2.0) * w[c] / total).ceil().max(0.0) as usize)
            .collect();
        loop {
            let sum: usize = counts.iter().sum();
            if sum == n {
                break;
            }
            if sum < n {
                let j = (0..support.len())
                    .min_by(|&a, &b| {
                        (counts[a] as f64 / w[support[a]])
                            .total_cmp(&(counts[b] as f64 / w[support[b]]))
                    })
                    .unwrap_or(0);
                counts[j] += 1;
            } else {
                let j = (0..support.len())
                    .filter(|&a| counts[a] > 0)
                    .max_by(|&a, &b| {
                        ((counts[a] - 1) as f64 / w[support[a]])
                            .total_cmp(&((counts[b] - 1) as f64 / w[support[b]]))
                    })
                    .unwrap_or(0);
                counts[j] -= 1;
            }
        }
        support
            .iter()
            .zip(&counts)
            .flat_map(|(&c, &k)| std::iter::repeat_n(c, k))
            .collect()
    }

    /// The criterion of an exact design (indices): `F + Σ_i M_{c_i}` (N = 1 per point).
    pub fn exact_value(&self, design: &[usize]) -> Option<f64> {
        let mut m = self.fixed;
        for &c in design {
            m += self.infos[c];
        }
        self.value(&m)
    }

    /// Exchange moves (Fedorov): replace one point by the candidate that lowers the
    /// exact criterion most, until none does (at most 100 sweeps). Returns the number of
    /// exchanges made.
    pub fn polish(&self, design: &mut [usize]) -> usize {
        let mut moves = 0;
        let Some(mut best) = self.exact_value(design) else {
            return 0;
        };
        for _ in 0..100 {
            let mut improved = None;
            for i in 0..design.len() {
                let mut base = self.fixed;
                for (j, &c) in design.iter().enumerate() {
                    if j != i {
                        base += self.infos[c];
                    }
                }
                for (c, mc) in self.infos.iter().enumerate() {
                    if c == design[i] {
                        continue;
                    }
                    if let Some(v) = self.value(&(base + mc)) {
                        if v < best - 1e-12 * best.abs() && improved.is_none_or(|(_, _, b)| v < b) {
                            improved = Some((i, c, v));
                        }
                    }
                }
            }
            match improved {
                Some((i, c, v)) => {
                    design[i] = c;
                    best = v;
                    moves += 1;
                }
                None => break,
            }
        }
        moves
    }
}
