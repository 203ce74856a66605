//! The stacked misfit of the calibration model, its covariance and weights, the
//! maximum-likelihood solve on SO(3), and the model test and item tests at its
//! solution — shared by the `optimal` backend and by every report
//! ([`CalibrationReport::assemble`](super::report::CalibrationReport)).
//!
//! # Model
//! Pair `k` (a posture, or the mechanical adjustment with `u_T = e_z`) has the 2-vector
//! misfit `ρ_k = B_kᵀ (R u_T,k − u_I,k)`, `B_k` a basis of the plane orthogonal to
//! `u_I,k`, with Jacobian `J_k = −B_kᵀ [R u_T,k]×` for `R ← exp([δ]×) R`. Its covariance
//! is
//!
//! ```text
//!   C = D + U Uᵀ,   D = blockdiag(B_kᵀ (Σ_uI,k + R Σ_uT,k Rᵀ) B_k),
//!   U_k = B_kᵀ R [u_T,k]× S_k L        (2 × m; zero for the mechanical pair)
//! ```
//!
//! with `S_k L` the common errors' square-root sensitivities
//! ([`CommonErrors`](super::CommonErrors)). The weights `W = C⁻¹` are applied without
//! forming any m × m or (for many postures) 2P × 2P matrix: by Woodbury,
//! `W = D⁻¹ − D⁻¹U (I_m + UᵀD⁻¹U)⁻¹ UᵀD⁻¹` when `m` is the smaller side, else by the
//! Cholesky factor of the dense 2P × 2P `C`, whichever costs fewer operations
//! (`P m² + m³/3` against `P² m + 8P³/3`).

use super::error::CalibrationError;
use super::problem::{CalibrationProblem, CalibrationSensor};
use super::warning::DegeneracyReason;
use crate::frames::{skew, Rotation, I, T};
use crate::linalg::{dot, LowerCholesky};
use crate::quality::ModelTest;
use crate::sensors::{SensorReading, MAX_READING_AXES};
use crate::termination::Termination;
use nalgebra::{DMatrix, Matrix2, Matrix2x3, Matrix3, Matrix3x2, Vector2, Vector3};

/// A basis of the plane orthogonal to unit `u` (3×2, orthonormal columns).
pub(crate) fn tangent_basis(u: &Vector3<f64>) -> Matrix3x2<f64> {
    let a = if u.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let b1 = u.cross(&a).normalize();
    let b2 = u.cross(&b1);
    Matrix3x2::from_columns(&[b1, b2])
}

/// One pair of the weighted problem.
pub(crate) struct Pair {
    pub u_t: Vector3<f64>,
    pub u_i: Vector3<f64>,
    pub basis: Matrix3x2<f64>,
    pub sigma_t: Matrix3<f64>,
    pub sigma_i: Matrix3<f64>,
}

/// The postures' pairs, then the mechanical pair if any.
pub(crate) fn pairs<S: CalibrationSensor>(problem: &CalibrationProblem<S>) -> Vec<Pair> {
    let mut v: Vec<Pair> = problem
        .postures()
        .iter()
        .map(|p| Pair {
            u_t: p.u_t,
            u_i: p.u_i.direction,
            basis: tangent_basis(&p.u_i.direction),
            sigma_t: p.u_t_covariance,
            sigma_i: p.u_i.covariance,
        })
        .collect();
    if let Some(m) = problem.mechanical() {
        v.push(Pair {
            u_t: Vector3::z(),
            u_i: m.direction,
            basis: tangent_basis(&m.direction),
            sigma_t: Matrix3::zeros(),
            sigma_i: m.covariance,
        });
    }
    v
}

/// `(a₀·b, a₁·b)` over the common length of all three, each summed exactly as
/// [`dot`] sums it (four partial sums, then the tail), so bit for bit the same values;
/// sharing the loads of `b` and running eight partial sums at once makes it faster.
fn dot2(a0: &[f64], a1: &[f64], b: &[f64]) -> (f64, f64) {
    let n = a0.len().min(a1.len()).min(b.len());
    let (a0, a1, b) = (&a0[..n], &a1[..n], &b[..n]);
    let split = n - n % 4;
    let mut s = [0.0; 4];
    let mut t = [0.0; 4];
    for ((x0, x1), y) in a0[..split]
        .chunks_exact(4)
        .zip(a1[..split].chunks_exact(4))
        .zip(b[..split].chunks_exact(4))
    {
        for i in 0..4 {
            s[i] += x0[i] * y[i];
            t[i] += x1[i] * y[i];
        }
    }
    let mut s = (s[0] + s[1]) + (s[2] + s[3]);
    let mut t = (t[0] + t[1]) + (t[2] + t[3]);
    for ((x0, x1), y) in a0[split..].iter().zip(&a1[split..]).zip(&b[split..]) {
        s += x0 * y;
        t += x1 * y;
    }
    (s, t)
}

/// `W = C⁻¹` of the stacked misfits (module docs).
pub(crate) enum Weights {
    /// No common errors: `W = D⁻¹`, block diagonal.
    Blocks(Vec<Matrix2<f64>>),
    /// Woodbury: `D⁻¹` blocks, `D⁻¹U` (2P × m), Cholesky of `I + UᵀD⁻¹U`.
    Woodbury {
        dinv: Vec<Matrix2<f64>>,
        dinv_u: DMatrix<f64>,
        k: nalgebra::Cholesky<f64, nalgebra::Dyn>,
    },
    /// The dense `C = L Lᵀ` by its Cholesky factor: `W = L⁻ᵀ L⁻¹`, so
    /// `xᵀ W y = (L⁻¹x)ᵀ (L⁻¹y)` costs one triangular solve per operand.
    Dense(LowerCholesky),
}

fn not_pd() -> CalibrationError {
    CalibrationError::Degenerate(DegeneracyReason::PairsCovarianceNotPositiveDefinite)
}

impl Weights {
    /// The weights at rotation `r`. They depend on `r` only to second order, so a solve
    /// evaluates them once, at its start.
    pub(crate) fn at<S: CalibrationSensor>(
        problem: &CalibrationProblem<S>,
        pairs: &[Pair],
        r: &Rotation<T, I>,
        floor: f64,
    ) -> Result<Self, CalibrationError> {
        let m = r.matrix();
        let mut dinv = Vec::with_capacity(pairs.len());
        let mut dblocks = Vec::with_capacity(pairs.len());
        for p in pairs {
            let c = p.sigma_i + m * p.sigma_t * m.transpose();
            let mut c2: Matrix2<f64> = p.basis.transpose() * c * p.basis;
            c2[(0, 0)] += floor;
            c2[(1, 1)] += floor;
            dblocks.push(c2);
            dinv.push(
                c2.try_inverse()
                    .filter(|w| w.iter().all(|x| x.is_finite()))
                    .ok_or(CalibrationError::Degenerate(
                        DegeneracyReason::PairCovarianceSingular,
                    ))?,
            );
        }
        let Some(common) = problem.common_errors().filter(|c| !c.is_empty()) else {
            return Ok(Weights::Blocks(dinv));
        };
        let np = pairs.len();
        let dim = 2 * np;
        let ne = common.len();
        // Uᵀ, m × 2P (column r is row r of U; the mechanical rows stay zero), built
        // with fixed-size 2 × 3 factors: U_k = A_k (S_k L), A_k = B_kᵀ R [u_T,k]×.
        // Filled in place (no growth, no per-element capacity check): one trial of the
        // Monte Carlo builds it three times.
        let mut ut = vec![0.0; ne * dim];
        for (k, ((p, sl), rows)) in problem
            .postures()
            .iter()
            .zip(common.weighted())
            .zip(ut.chunks_exact_mut(2 * ne))
            .enumerate()
        {
            let a = pairs[k].basis.transpose() * m * skew(&p.u_t);
            // the columns of the 3 × m S_k L, contiguous
            for (i, row) in rows.chunks_exact_mut(ne).enumerate() {
                let (a0, a1, a2) = (a[(i, 0)], a[(i, 1)], a[(i, 2)]);
                for (o, w) in row.iter_mut().zip(sl.as_slice().chunks_exact(3)) {
                    *o = a0 * w[0] + a1 * w[1] + a2 * w[2];
                }
            }
        }
        let (p_f, m_f) = (np as f64, ne as f64);
        let woodbury = p_f * m_f * m_f + m_f.powi(3) / 3.0;
        let dense = p_f * p_f * m_f + 8.0 * p_f.powi(3) / 3.0;
        if woodbury <= dense {
            let u = DMatrix::from_vec(ne, dim, ut).transpose();
            let mut dinv_u = u.clone();
            for (k, w) in dinv.iter().enumerate() {
                let block = w * u.rows(2 * k, 2);
                dinv_u.rows_mut(2 * k, 2).copy_from(&block);
            }
            let mut kmat = u.transpose() * &dinv_u;
            for i in 0..ne {
                kmat[(i, i)] += 1.0;
            }
            let k = kmat.cholesky().ok_or_else(not_pd)?;
            Ok(Weights::Woodbury { dinv, dinv_u, k })
        } else {
            // C = D + U Uᵀ (lower triangle, column-major), its entries dot products
            // of Uᵀ's contiguous columns.
            // of Uᵀ's contiguous columns, two rows of C at a time (`dot2`).
            let mut c = vec![0.0; dim * dim];
            for (b, col) in c.chunks_exact_mut(dim).enumerate() {
                let ub = &ut[b * ne..(b + 1) * ne];
                let mut rows = ut[b * ne..].chunks_exact(ne);
                let mut out = col[b..].chunks_exact_mut(2);
                for o in &mut out {
                    let (Some(u0), Some(u1)) = (rows.next(), rows.next()) else {
                        break;
                    };
                    (o[0], o[1]) = dot2(u0, u1, ub);
                }
                if let (Some(o), Some(u0)) = (out.into_remainder().first_mut(), rows.next()) {
                    *o = dot(u0, ub);
                }
            }
            for (k, d) in dblocks.iter().enumerate() {
                let j = 2 * k;
                c[j * dim + j] += d[(0, 0)];
                c[j * dim + j + 1] += d[(1, 0)];
                c[(j + 1) * dim + j + 1] += d[(1, 1)];
            }
            Ok(Weights::Dense(
                LowerCholesky::new(c, dim).ok_or_else(not_pd)?,
            ))
        }
    }

    /// `W x` for a 2P × k matrix `x`.
    pub(crate) fn apply(&self, x: &DMatrix<f64>) -> DMatrix<f64> {
        let blocks = |dinv: &[Matrix2<f64>]| {
            let mut y = x.clone();
            for (k, w) in dinv.iter().enumerate() {
                let b = w * x.rows(2 * k, 2);
                y.rows_mut(2 * k, 2).copy_from(&b);
            }
            y
        };
        match self {
            Weights::Blocks(dinv) => blocks(dinv),
            Weights::Woodbury { dinv, dinv_u, k } => {
                let y = blocks(dinv);
                let t = k.solve(&(dinv_u.transpose() * x));
                y - dinv_u * t
            }
            Weights::Dense(ch) => {
                let mut y = x.clone();
                let n = y.nrows();
                if n > 0 {
                    for col in y.as_mut_slice().chunks_exact_mut(n) {
                        ch.solve(col);
                    }
                }
                y
            }
        }
    }

    /// The 2 × 2 diagonal blocks `W_kk`.
    pub(crate) fn diagonal_blocks(&self) -> Vec<Matrix2<f64>> {
        match self {
            Weights::Blocks(dinv) => dinv.clone(),
            Weights::Woodbury { dinv, dinv_u, k } => {
                // W_kk = D_k⁻¹ − (D⁻¹U)_k K⁻¹ (D⁻¹U)_kᵀ
                let x = k.solve(&dinv_u.transpose());
                dinv.iter()
                    .enumerate()
                    .map(|(n, d)| {
                        let a = dinv_u.rows(2 * n, 2) * x.columns(2 * n, 2);
                        d - Matrix2::from_fn(|i, j| a[(i, j)])
                    })
                    .collect()
            }
            Weights::Dense(ch) => {
                // W_kk = (L⁻¹ E_k)ᵀ (L⁻¹ E_k); L is lower triangular, so L⁻¹ E_k is zero
                // above row 2k.
                let dim = ch.dim();
                let mut x = vec![[0.0; 2]; dim];
                (0..dim / 2)
                    .map(|n| {
                        let s = 2 * n;
                        x[s..].fill([0.0; 2]);
                        x[s] = [1.0, 0.0];
                        x[s + 1] = [0.0, 1.0];
                        ch.forward_solve_rows(s, &mut x);
                        let mut w = Matrix2::zeros();
                        for r in &x[s..] {
                            w[(0, 0)] += r[0] * r[0];
                            w[(0, 1)] += r[0] * r[1];
                            w[(1, 1)] += r[1] * r[1];
                        }
                        w[(1, 0)] = w[(0, 1)];
                        w
                    })
                    .collect()
            }
        }
    }
}

/// The stacked misfit `ρ` (2P) and Jacobian `J` (2P × 3) at `r`.
fn stacked(pairs: &[Pair], r: &Rotation<T, I>) -> (DMatrix<f64>, DMatrix<f64>) {
    let m = r.matrix();
    let dim = 2 * pairs.len();
    let mut jd = DMatrix::<f64>::zeros(dim, 3);
    let mut rd = DMatrix::<f64>::zeros(dim, 1);
    for (k, p) in pairs.iter().enumerate() {
        let v = m * p.u_t;
        let rk = p.basis.transpose() * (v - p.u_i);
        rd[(2 * k, 0)] = rk[0];
        rd[(2 * k + 1, 0)] = rk[1];
        jd.view_mut((2 * k, 0), (2, 3))
            .copy_from(&(-(p.basis.transpose() * skew(&v))));
    }
    (rd, jd)
}

/// `[J ρ]` (2P × 4) at `r`: the stacked Jacobian beside the stacked misfit.
fn stacked_both(pairs: &[Pair], r: &Rotation<T, I>) -> DMatrix<f64> {
    let m = r.matrix();
    let mut both = DMatrix::<f64>::zeros(2 * pairs.len(), 4);
    for (k, p) in pairs.iter().enumerate() {
        let v = m * p.u_t;
        let bt = p.basis.transpose();
        let rk = bt * (v - p.u_i);
        let jk = -(bt * skew(&v));
        for i in 0..2 {
            for c in 0..3 {
                both[(2 * k + i, c)] = jk[(i, c)];
            }
            both[(2 * k + i, 3)] = rk[i];
        }
    }
    both
}

/// Gauss–Newton normal equations at `r` with fixed weights: (H, g, cost).
pub(crate) fn normal_equations(
    pairs: &[Pair],
    r: &Rotation<T, I>,
    weights: &Weights,
) -> (Matrix3<f64>, Vector3<f64>, f64) {
    let m = r.matrix();
    let mut h = Matrix3::zeros();
    let mut g = Vector3::zeros();
    let mut cost = 0.0;
    match weights {
        Weights::Blocks(w) => {
            for (p, w) in pairs.iter().zip(w) {
                let v = m * p.u_t;
                let rh = p.basis.transpose() * (v - p.u_i);
                let j = -(p.basis.transpose() * skew(&v));
                let wj = w * j;
                h += j.transpose() * wj;
                g += wj.transpose() * rh;
                cost += (rh.transpose() * w * rh)[(0, 0)];
            }
        }
        Weights::Dense(ch) => {
            // Whitened: y = L⁻¹ [J ρ], H = yᵀy over the first three columns.
            let mut y: Vec<[f64; 4]> = Vec::with_capacity(2 * pairs.len());
            for p in pairs {
                let v = m * p.u_t;
                let bt = p.basis.transpose();
                let rk = bt * (v - p.u_i);
                let jk = -(bt * skew(&v));
                for i in 0..2 {
                    y.push([jk[(i, 0)], jk[(i, 1)], jk[(i, 2)], rk[i]]);
                }
            }
            ch.forward_solve_rows(0, &mut y);
            let mut hd = [[0.0; 4]; 4];
            for row in &y {
                for a in 0..4 {
                    for b in a..4 {
                        hd[a][b] += row[a] * row[b];
                    }
                }
            }
            h = Matrix3::from_fn(|i, j| hd[i.min(j)][i.max(j)]);
            g = Vector3::new(hd[0][3], hd[1][3], hd[2][3]);
            cost = hd[3][3];
        }
        Weights::Woodbury { .. } => {
            let (rd, jd) = stacked(pairs, r);
            let mut both = DMatrix::<f64>::zeros(rd.nrows(), 4);
            both.columns_mut(0, 3).copy_from(&jd);
            both.column_mut(3).copy_from(&rd.column(0));
            let wb = weights.apply(&both);
            let hd = jd.transpose() * &wb;
            let rw = rd.transpose() * &wb;
            h = Matrix3::from_fn(|i, j| hd[(i, j)]);
            g = Vector3::new(hd[(0, 3)], hd[(1, 3)], hd[(2, 3)]);
            cost = rw[(0, 3)];
        }
    }
    (h, g, cost)
}

/// The weighted Wahba solution: the rotation maximising `tr(Rᵀ Σ w u_I u_Tᵀ)`,
/// `w = 2 / tr C_k`.
pub(crate) fn wahba(pairs: &[Pair], floor: f64) -> Result<Rotation<T, I>, CalibrationError> {
    let mut b = Matrix3::zeros();
    for p in pairs {
        let var = ((p.sigma_t.trace() + p.sigma_i.trace()) / 2.0).max(floor);
        b += p.u_i * p.u_t.transpose() / var;
    }
    Ok(Rotation::nearest(&b, "attitude profile matrix")?)
}

/// `H⁻¹`, or the reason it does not exist.
pub(crate) fn invert(h: &Matrix3<f64>) -> Result<Matrix3<f64>, CalibrationError> {
    h.try_inverse()
        .filter(|x| x.iter().all(|v| v.is_finite()))
        .ok_or(CalibrationError::Degenerate(
            DegeneracyReason::InformationSingular,
        ))
}

/// The settings of the maximum-likelihood solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct MlSettings {
    pub max_iterations: usize,
    pub step_tolerance: f64,
    pub variance_floor: f64,
}

/// The maximum-likelihood solution with what the tests need.
pub(crate) struct MlSolution {
    pub rotation: Rotation<T, I>,
    pub weights: Weights,
    pub pairs: Vec<Pair>,
    /// `H = Jᵀ W J` at the solution.
    pub information: Matrix3<f64>,
    pub cost: f64,
    pub iterations: usize,
    pub termination: Termination,
}

/// Below this step (rad) the Gauss–Newton model is exact to round-off: steps are taken
/// without the cost test.
const QUADRATIC_REGIME: f64 = 1e-8;

/// The weights are evaluated again wherever the estimate has moved by more than this
/// (rad) from where they were: they depend on R only to second order.
const REWEIGHT: f64 = 1e-6;

/// `ρᵀ W ρ` with fixed weights as a problem of the engine ([`crate::lsq`]) on SO(3):
/// its normal equations are [`normal_equations`]'s, the update `R ⊞ δ = exp([δ]×) R`.
/// It tells the solve (through `moved`, read by the observer) when an accepted point
/// is more than [`REWEIGHT`] from where the weights were evaluated.
struct MlProblem<'a> {
    pairs: &'a [Pair],
    weights: &'a Weights,
    weighted_at: Rotation<T, I>,
    /// The point last evaluated (the current one once accepted).
    last: Rotation<T, I>,
    /// Whether the start is still to be evaluated.
    at_start: bool,
    moved: &'a std::cell::Cell<bool>,
}

impl crate::lsq::LeastSquares<3> for MlProblem<'_> {
    type Param = Rotation<T, I>;

    fn normal_equations(&mut self, x: &Rotation<T, I>) -> Option<crate::lsq::NormalEquations<3>> {
        let (h, g, cost) = normal_equations(self.pairs, x, self.weights);
        if std::mem::take(&mut self.at_start) && invert(&h).is_err() {
            // The postures do not determine R_TI at the start: refused (`BadStart`).
            return None;
        }
        self.last = *x;
        Some(crate::lsq::NormalEquations::new(h, g, cost))
    }

    fn accept(&mut self) {
        self.moved
            .set(self.last.angle_to(&self.weighted_at) > REWEIGHT);
    }
}

/// Gauss–Newton on SO(3) from `start`, minimising `ρᵀ W ρ`, on the crate's engine
/// ([`crate::lsq::solve_observed`]): the undamped step first, taken without the cost
/// test below [`QUADRATIC_REGIME`]; a longer one must pass the gain test (Armijo's
/// 1e-4), a far start that overshoots is damped (Levenberg–Marquardt, the damping
/// growing tenfold per rejection, beyond 2⁴⁰ `NoProgress`). It has converged when the
/// full step is below `step_tolerance`. The weights are evaluated at the start and
/// again wherever the estimate has moved by more than [`REWEIGHT`] from where they
/// were: the solve stops there (by its observer), and goes on from that point with the
/// new weights, within one iteration budget.
pub(crate) fn ml_solve<S: CalibrationSensor>(
    problem: &CalibrationProblem<S>,
    start: Option<Rotation<T, I>>,
    s: &MlSettings,
) -> Result<MlSolution, CalibrationError> {
    use crate::lsq::{self, Acceptance, DampingUpdate, Options, Scaling};
    let pairs = pairs(problem);
    let mut r = match start {
        Some(r) => r,
        None => wahba(&pairs, s.variance_floor)?,
    };
    let mut weights = Weights::at(problem, &pairs, &r, s.variance_floor)?;
    let mut iterations = 0;
    let moved = std::cell::Cell::new(false);
    let mut options = Options {
        max_iterations: s.max_iterations,
        initial_damping: 0.0,
        max_damping: 2f64.powi(40),
        damping_update: DampingUpdate::Factors {
            decrease: 0.1,
            increase: 10.0,
            min: 0.0,
            restart: 1e-6,
        },
        acceptance: Acceptance::GainRatio(1e-4),
        scaling: Scaling::DiagonalMax,
        step_tolerance: s.step_tolerance,
        // a short step is convergence only undamped
        converged_max_damping: 0.0,
        untested_step_below: Some(QUADRATIC_REGIME),
        ..Options::default()
    };
    loop {
        options.max_iterations = s.max_iterations - iterations;
        moved.set(false);
        let mut lsq_problem = MlProblem {
            pairs: &pairs,
            weights: &weights,
            weighted_at: r,
            last: r,
            at_start: true,
            moved: &moved,
        };
        let sol = lsq::solve_observed(&mut lsq_problem, r, &options, |_| {
            if moved.get() {
                std::ops::ControlFlow::Break(())
            } else {
                std::ops::ControlFlow::Continue(())
            }
        })
        .map_err(|e| match e {
            lsq::LsqError::BadStart => {
                CalibrationError::Degenerate(DegeneracyReason::InformationSingular)
            }
            error => CalibrationError::Degenerate(DegeneracyReason::Engine {
                backend: "optimal",
                error,
            }),
        })?;
        iterations += sol.iterations;
        r = sol.x;
        let termination = match sol.termination {
            Termination::Stopped { .. } if iterations < s.max_iterations => {
                // moved beyond REWEIGHT: new weights, and on
                weights = Weights::at(problem, &pairs, &r, s.variance_floor)?;
                continue;
            }
            Termination::Stopped { .. } | Termination::MaxIterations { .. } => {
                Termination::MaxIterations {
                    limit: s.max_iterations,
                }
            }
            t => t,
        };
        return Ok(MlSolution {
            rotation: r,
            weights,
            pairs,
            information: sol.normal.hessian,
            cost: sol.normal.cost,
            iterations,
            termination,
        });
    }
}

/// The maximum-likelihood solution of a problem with its diagnostics: what every report
/// needs, computed once per problem ([`CalibrationProblem::ml`]).
///
/// The solve's weights and pairs are dropped once the diagnostics are made (with many
/// postures the weights are the largest part); what is kept is O(postures).
pub(crate) struct MlOutcome {
    pub solution: MlSummary,
    pub diagnostics: Diagnostics,
}

/// What is kept of an [`MlSolution`].
pub(crate) struct MlSummary {
    pub rotation: Rotation<T, I>,
    /// `H = Jᵀ W J` at the solution.
    pub information: Matrix3<f64>,
    pub cost: f64,
    pub iterations: usize,
    pub termination: Termination,
}

/// [`ml_solve`], then [`diagnostics`] at its solution.
pub(crate) fn ml_outcome<S: CalibrationSensor>(
    problem: &CalibrationProblem<S>,
    start: Option<Rotation<T, I>>,
    s: &MlSettings,
) -> Result<MlOutcome, CalibrationError> {
    let ml = ml_solve(problem, start, s)?;
    let diagnostics = diagnostics(problem, &ml);
    Ok(MlOutcome {
        solution: MlSummary {
            rotation: ml.rotation,
            information: ml.information,
            cost: ml.cost,
            iterations: ml.iterations,
            termination: ml.termination,
        },
        diagnostics,
    })
}

/// The item tests of one candidate gross error (a posture's tilt reading, or the
/// mechanical adjustment), at the maximum-likelihood solution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct ItemStats {
    pub statistic: f64,
    pub dof: usize,
    pub w: [f64; 2],
    pub redundancy: [f64; 2],
    pub mdb: [f64; 2],
    /// The same for every reading axis (the first two are `w`, `redundancy`, `mdb`).
    pub axes: super::report::AxisTests,
}

/// Everything the report needs from the model test.
pub(crate) struct Diagnostics {
    pub fit: ModelTest,
    pub items: Vec<ItemStats>,
    pub mechanical: Option<ItemStats>,
    pub critical: f64,
    pub ml_rotation: Rotation<T, I>,
    pub ml_covariance: Option<Matrix3<f64>>,
}

/// The names of a reading's `n` axes from its type's [`SensorReading::AXES`]: all of
/// them when there are `n`; for a type whose `AXES` joins its variants' (the dispatch
/// [`TiltSensorReading`](crate::sensors::TiltSensorReading): alpha, beta, ax, ay, az),
/// the inclinometer's first two when `n` = 2 and the last `n` otherwise; none (the
/// α/β labels of [`ItemTest`](super::report::ItemTest)) when there are fewer than `n`.
fn axis_names(all: &'static [&'static str], n: usize) -> &'static [&'static str] {
    if all.len() == n {
        all
    } else if n == 2 && all.starts_with(&["alpha", "beta"]) {
        &all[..2]
    } else if n < all.len() {
        &all[all.len() - n..]
    } else {
        &[]
    }
}

/// Eigenvalues and unit eigenvectors of a symmetric 2×2 matrix, in closed form.
fn sym2_eigen(q: &Matrix2<f64>) -> ([f64; 2], [Vector2<f64>; 2]) {
    let (a, b, d) = (q[(0, 0)], q[(0, 1)], q[(1, 1)]);
    let mean = 0.5 * (a + d);
    let rad = (0.25 * (a - d) * (a - d) + b * b).sqrt();
    let (l1, l2) = (mean + rad, mean - rad);
    // the angle of the first eigenvector
    let t = 0.5 * (2.0 * b).atan2(a - d);
    let (s, c) = t.sin_cos();
    ([l1, l2], [Vector2::new(c, s), Vector2::new(-s, c)])
}

/// `ModelTest::new` with its critical value computed beforehand (the quantile costs
/// more than the calibration).
pub(crate) fn model_test(
    weighted_sum: f64,
    redundancy: usize,
    significance: f64,
    critical: f64,
) -> ModelTest {
    if redundancy == 0 {
        return ModelTest::new(weighted_sum, 0, significance);
    }
    ModelTest::with_critical(weighted_sum, redundancy, significance, critical)
}

/// The model test and the item tests at the maximum-likelihood solution `ml`.
pub(crate) fn diagnostics<S: CalibrationSensor>(
    problem: &CalibrationProblem<S>,
    ml: &MlSolution,
) -> Diagnostics {
    let opts = problem.tests();
    let tc = problem.test_constants();
    let np = ml.pairs.len();
    let redundancy = (2 * np).saturating_sub(3);
    let fit = model_test(ml.cost, redundancy, opts.significance, tc.global_critical);
    let critical = tc.item_critical;
    let hinv = invert(&ml.information).ok();
    let ml_covariance = hinv;
    let Some(hinv) = hinv else {
        return Diagnostics {
            fit,
            items: Vec::new(),
            mechanical: None,
            critical,
            ml_rotation: ml.rotation,
            ml_covariance,
        };
    };
    // Per pair: (W J)_k, (W v)_k and W_kk, in fixed-size pieces when W is block
    // diagonal.
    #[allow(clippy::type_complexity)]
    let (wjv, wblocks): (
        Vec<(Matrix2x3<f64>, Vector2<f64>)>,
        std::borrow::Cow<[Matrix2<f64>]>,
    ) = match &ml.weights {
        Weights::Blocks(dinv) => {
            let m = ml.rotation.matrix();
            let wjv = ml
                .pairs
                .iter()
                .zip(dinv)
                .map(|(p, w)| {
                    let v = m * p.u_t;
                    let bt = p.basis.transpose();
                    (w * -(bt * skew(&v)), w * (bt * (v - p.u_i)))
                })
                .collect();
            (wjv, std::borrow::Cow::Borrowed(&dinv[..]))
        }
        _ => {
            let wb = ml.weights.apply(&stacked_both(&ml.pairs, &ml.rotation));
            let wjv = (0..np)
                .map(|k| {
                    (
                        Matrix2x3::from_fn(|i, c| wb[(2 * k + i, c)]),
                        Vector2::new(wb[(2 * k, 3)], wb[(2 * k + 1, 3)]),
                    )
                })
                .collect();
            (wjv, std::borrow::Cow::Owned(ml.weights.diagonal_blocks()))
        }
    };
    let sensor = problem.sensor();
    // The σ of each reading axis, from the reading's full covariance (its diagonal: a
    // bias in axis a is tested against every axis's noise through W): the sensor's own
    // for a posture, σ_ca for the mechanical adjustment.
    let sigma_r = sensor.reading_covariance();
    let n_axes = sigma_r.nrows().min(MAX_READING_AXES);
    let names = axis_names(<S::Reading as SensorReading>::AXES, n_axes);
    let mut posture_sigmas = [f64::NAN; MAX_READING_AXES];
    for (a, s) in posture_sigmas.iter_mut().enumerate().take(n_axes) {
        *s = sigma_r
            .get((a, a))
            .copied()
            .unwrap_or(f64::NAN)
            .max(0.0)
            .sqrt();
    }
    // Every reading axis's column of ∂u_I/∂r (α, β; ax, ay, az), if the sensor gives it.
    let jac = |r: &S::Reading| -> Option<nalgebra::Matrix3xX<f64>> {
        let j = sensor.up_jacobian(r).ok()?;
        (j.ncols() >= n_axes).then_some(j)
    };
    let stats = |k: usize,
                 reading_jac: Option<nalgebra::Matrix3xX<f64>>,
                 sigmas: &[f64; MAX_READING_AXES]|
     -> ItemStats {
        let (wj, wv) = wjv[k];
        // (W Q_v W)_kk = W_kk − (WJ)_k H⁻¹ (WJ)_kᵀ
        let q = wblocks[k] - wj * hinv * wj.transpose();
        let q = (q + q.transpose()) * 0.5;
        let (vals, vecs) = sym2_eigen(&q);
        let top = vals[0].abs().max(vals[1].abs()).max(f64::MIN_POSITIVE);
        let mut statistic = 0.0;
        let mut dof = 0;
        for i in 0..2 {
            let l = vals[i];
            if l > 1e-9 * wblocks[k].trace().abs().max(top) {
                statistic += vecs[i].dot(&wv).powi(2) / l;
                dof += 1;
            }
        }
        let mut axes = super::report::AxisTests::untested(names, n_axes);
        if let Some(jr) = reading_jac {
            // A bias b in reading axis a changes ρ_k by c b, c = −B_kᵀ ∂u_I/∂a: every
            // axis of the reading (an accelerometer's az too), not only the first two.
            let bt = ml.pairs[k].basis.transpose();
            for (a, &sigma) in sigmas.iter().enumerate().take(n_axes) {
                let c: Vector2<f64> = -(bt * jr.fixed_view::<3, 1>(0, a));
                let cqc = (c.transpose() * q * c)[(0, 0)];
                if cqc > 0.0 {
                    let r = sigma * sigma * cqc;
                    axes.w[a] = c.dot(&wv) / cqc.sqrt();
                    axes.redundancy[a] = r;
                    // quality::minimal_detectable_bias, with its δ₀ computed once
                    axes.mdb[a] = if r > 1e-12 {
                        sigma * tc.delta0 / r.sqrt()
                    } else {
                        f64::INFINITY
                    };
                }
            }
        }
        let first = |v: &[f64; MAX_READING_AXES], none: f64| {
            [0, 1].map(|a| if a < n_axes { v[a] } else { none })
        };
        ItemStats {
            statistic,
            dof,
            w: first(&axes.w, f64::NAN),
            redundancy: first(&axes.redundancy, 0.0),
            mdb: first(&axes.mdb, f64::INFINITY),
            axes,
        }
    };
    let items = problem
        .postures()
        .iter()
        .enumerate()
        .map(|(k, p)| stats(k, jac(&p.estimate.reading), &posture_sigmas))
        .collect();
    let mechanical = problem.mechanical_reading().map(|r| {
        let s = problem.noise().mechanical_adjustment;
        stats(np - 1, jac(&r), &[s; MAX_READING_AXES])
    });
    Diagnostics {
        fit,
        items,
        mechanical,
        critical,
        ml_rotation: ml.rotation,
        ml_covariance,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// `dot2` is two `dot`s, bit for bit (the weights must not change with it),
        /// for every length (tails of 0–3) and unequal lengths.
        #[test]
        fn dot2_is_two_dots_exactly(
            a0 in prop::collection::vec(-1e3f64..1e3, 0..40),
            a1 in prop::collection::vec(-1e3f64..1e3, 0..40),
            b in prop::collection::vec(-1e3f64..1e3, 0..40),
        ) {
            let n = a0.len().min(a1.len()).min(b.len());
            let (s, t) = dot2(&a0, &a1, &b);
            prop_assert_eq!(s.to_bits(), dot(&a0[..n], &b[..n]).to_bits());
            prop_assert_eq!(t.to_bits(), dot(&a1[..n], &b[..n]).to_bits());
        }
    }
}
