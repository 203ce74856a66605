//! The least-squares engine (`wmps::lsq`): retractions, known solutions, every
//! termination, the observer.

use nalgebra::{Rotation3, SMatrix, SVector, Vector2, Vector3};
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use std::ops::ControlFlow;
use wmps::frames::{skew, Pose, Rotation, H, T};
use wmps::lsq::{
    solve, solve_observed, LeastSquares, LsqError, Manifold, NormalEquations, Options, Product,
    Residuals,
};
use wmps::Termination;

/// What a residual function returns: `(r, J)`, or `None` outside its domain.
type Rj<const M: usize, const D: usize> = Option<(SVector<f64, M>, SMatrix<f64, M, D>)>;

/// The small rotation of `R` (≈ log R), from its antisymmetric part: accurate near the
/// identity, where nalgebra's `scaled_axis` (an arccosine of the trace) loses half the
/// digits.
fn vex(r: &Rotation3<f64>) -> Vector3<f64> {
    let m = r.matrix();
    Vector3::new(
        m[(2, 1)] - m[(1, 2)],
        m[(0, 2)] - m[(2, 0)],
        m[(1, 0)] - m[(0, 1)],
    ) * 0.5
}

/// Vectors with components in ±1.5 (norm below π, where the logarithm is unique).
fn v3() -> impl Strategy<Value = Vector3<f64>> {
    (-1.5..1.5f64, -1.5..1.5f64, -1.5..1.5f64).prop_map(|(a, b, c)| Vector3::new(a, b, c))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn euclidean_retraction_is_addition(x in v3(), d in v3()) {
        prop_assert_eq!(x.retract(&Vector3::zeros()), x);
        prop_assert!((x.retract(&d) - (x + d)).norm() == 0.0);
        prop_assert!((x.retract(&d).retract(&-d) - x).norm() <= 1e-15 * (1.0 + x.norm() + d.norm()));
    }

    #[test]
    fn so3_retraction_is_the_left_exponential(r in v3(), d in v3()) {
        let r0 = Rotation3::new(r);
        prop_assert!((r0.retract(&Vector3::zeros()).matrix() - r0.matrix()).amax() <= 1e-15);
        // R ⊞ δ ⊞ (−δ) = R
        let back = r0.retract(&d).retract(&-d);
        prop_assert!((back.matrix() - r0.matrix()).amax() <= 1e-14);
        // (R ⊞ δ) Rᵀ = exp([δ]×): its log is δ (|δ| < π here)
        let left = r0.retract(&d) * r0.inverse();
        prop_assert!((left.scaled_axis() - d).norm() <= 1e-12);
        // first order: R ⊞ δ ≈ (I + [δ]×) R
        let small = d * 1e-6;
        let lin = (SMatrix::<f64, 3, 3>::identity() + skew(&small)) * r0.matrix();
        prop_assert!((r0.retract(&small).matrix() - lin).amax() <= 1e-11);
        // the typed rotation does the same
        let typed: Rotation<H, T> = Rotation::exp(&r);
        prop_assert!((typed.retract(&d).matrix() - r0.retract(&d).matrix()).amax() <= 1e-14);
    }

    #[test]
    fn se3_retraction_rotates_left_and_translates(r in v3(), t in v3(), d in v3(), e in v3()) {
        let p: Pose<H, T> = Pose::new(Rotation::exp(&r), t);
        let delta = SVector::<f64, 6>::new(d[0], d[1], d[2], e[0], e[1], e[2]);
        let q = p.retract(&delta);
        let rot: Rotation<H, T> = Rotation::exp(&r);
        prop_assert!((q.rotation.matrix() - rot.retract(&d).matrix()).amax() <= 1e-14);
        prop_assert!((q.translation - (t + e)).norm() <= 1e-14);
        let back = q.retract(&-delta);
        prop_assert!((back.rotation.matrix() - p.rotation.matrix()).amax() <= 1e-14);
        prop_assert!((back.translation - t).norm() <= 1e-14);
    }

    #[test]
    fn product_retracts_each_factor(r in v3(), x in v3(), d in v3(), e in v3()) {
        let p: Product<Rotation3<f64>, Vector3<f64>, 3, 3> = Product::new(Rotation3::new(r), x);
        let delta = SVector::<f64, 6>::new(d[0], d[1], d[2], e[0], e[1], e[2]);
        let q = p.retract(&delta);
        prop_assert!((q.a.matrix() - p.a.retract(&d).matrix()).amax() == 0.0);
        prop_assert!((q.b - (x + e)).norm() == 0.0);
    }
}

/// Rosenbrock's function as least squares: `r = (10 (y − x²), 1 − x)`, minimum 0 at (1, 1).
fn rosenbrock() -> Residuals<Vector2<f64>, impl FnMut(&Vector2<f64>) -> Rj<2, 2>, 2, 2> {
    Residuals::new(|p: &Vector2<f64>| {
        let r = Vector2::new(10.0 * (p[1] - p[0] * p[0]), 1.0 - p[0]);
        let j = SMatrix::<f64, 2, 2>::new(-20.0 * p[0], 10.0, -1.0, 0.0);
        Some((r, j))
    })
}

#[test]
fn rosenbrock_is_solved_from_the_classic_start() {
    let mut p = rosenbrock();
    let sol = solve(&mut p, Vector2::new(-1.2, 1.0), &Options::default()).unwrap();
    assert!(
        matches!(sol.termination, Termination::StepSmall { .. }),
        "{}",
        sol.termination
    );
    assert!((sol.x - Vector2::new(1.0, 1.0)).amax() < 1e-10, "{}", sol.x);
    assert!(sol.normal.cost < 1e-20);
    assert!(sol.iterations > 5, "the start is far: {}", sol.iterations);
}

/// Residuals `exp([δ]×) R a_k − b_k` of a rotation fit, whitened by σ.
fn rotation_fit(
    a: Vec<Vector3<f64>>,
    b: Vec<Vector3<f64>>,
    sigma: f64,
) -> Residuals<Rotation3<f64>, impl FnMut(&Rotation3<f64>) -> Rj<15, 3>, 15, 3> {
    Residuals::new(move |r: &Rotation3<f64>| {
        let mut res = SVector::<f64, 15>::zeros();
        let mut j = SMatrix::<f64, 15, 3>::zeros();
        for k in 0..5 {
            let v = r * a[k];
            res.fixed_rows_mut::<3>(3 * k)
                .copy_from(&((v - b[k]) / sigma));
            j.fixed_view_mut::<3, 3>(3 * k, 0)
                .copy_from(&(-skew(&v) / sigma));
        }
        Some((res, j))
    })
}

#[test]
fn a_rotation_fit_recovers_the_rotation() {
    let truth = Rotation3::new(Vector3::new(0.3, -1.1, 2.0));
    let a: Vec<Vector3<f64>> = (0..5)
        .map(|k| {
            Vector3::new(
                (k as f64).cos(),
                (1.7 * k as f64).sin(),
                0.3 * k as f64 - 0.5,
            )
        })
        .collect();
    let b: Vec<Vector3<f64>> = a.iter().map(|v| truth * v).collect();
    let mut p = rotation_fit(a, b, 1.0);
    let start = Rotation3::new(Vector3::new(0.5, 0.2, -0.4)) * truth;
    let sol = solve(&mut p, start, &Options::default()).unwrap();
    assert!(sol.termination.converged(), "{}", sol.termination);
    let err = vex(&(sol.x * truth.inverse())).norm();
    assert!(
        err < 1e-12,
        "{err:e} {} {}",
        sol.termination,
        sol.iterations
    );
    assert!(sol.normal.cost < 1e-24);
}

/// A pose fit `y_k = R p_k + t + noise` on 10 points, whitened: residuals
/// `(exp([δ]×) R p_k + t + ε − y_k) / σ`, Jacobian `[−[R p_k]×, I] / σ`.
struct PoseFit {
    points: Vec<Vector3<f64>>,
    observed: Vec<Vector3<f64>>,
    sigma: f64,
}

impl LeastSquares<6> for PoseFit {
    type Param = Pose<H, T>;
    fn normal_equations(&mut self, x: &Pose<H, T>) -> Option<NormalEquations<6>> {
        let mut h = SMatrix::<f64, 6, 6>::zeros();
        let mut g = SVector::<f64, 6>::zeros();
        let mut cost = 0.0;
        for (p, y) in self.points.iter().zip(&self.observed) {
            let v = x.rotation.matrix() * p;
            let r = (v + x.translation - y) / self.sigma;
            let mut j = SMatrix::<f64, 3, 6>::zeros();
            j.fixed_view_mut::<3, 3>(0, 0)
                .copy_from(&(-skew(&v) / self.sigma));
            j.fixed_view_mut::<3, 3>(0, 3)
                .copy_from(&(SMatrix::<f64, 3, 3>::identity() / self.sigma));
            h += j.transpose() * j;
            g += j.transpose() * r;
            cost += r.norm_squared();
        }
        Some(NormalEquations::new(h, g, cost))
    }
}

#[test]
fn a_noisy_pose_fit_lies_within_its_covariance() {
    // NEES = eᵀ H e, e the error in the tangent space, is χ²₆ for a consistent
    // estimator: its mean over 300 seeded fits is 6 ± √(12/300) = 0.2; ±0.8 is 4 of those.
    let truth: Pose<H, T> = Pose::new(
        Rotation::from_euler_zyx(0.2, -0.4, 1.3),
        Vector3::new(0.5, -2.0, 1.0),
    );
    let sigma = 1e-3;
    let fits = 300;
    let mut nees = 0.0;
    for seed in 0..fits {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut n01 = || -> f64 { StandardNormal.sample(&mut rng) };
        let points: Vec<Vector3<f64>> = (0..10)
            .map(|_| Vector3::new(n01(), n01(), n01()) * 2.0)
            .collect();
        let observed = points
            .iter()
            .map(|p| truth.transform(p) + Vector3::new(n01(), n01(), n01()) * sigma)
            .collect();
        let mut fit = PoseFit {
            points,
            observed,
            sigma,
        };
        let start = truth.retract(&SVector::<f64, 6>::new(0.1, -0.1, 0.05, 0.2, 0.1, -0.3));
        let sol = solve(&mut fit, start, &Options::default()).unwrap();
        assert!(sol.termination.converged(), "{}", sol.termination);
        let dr = sol.x.rotation.matrix() * truth.rotation.matrix().transpose();
        let w = vex(&Rotation3::from_matrix_unchecked(dr));
        let dt = sol.x.translation - truth.translation;
        let e = SVector::<f64, 6>::new(w[0], w[1], w[2], dt[0], dt[1], dt[2]);
        nees += e.dot(&(sol.normal.hessian * e)) / fits as f64;
    }
    assert!((nees - 6.0).abs() < 0.8, "mean NEES {nees:.3}, expected 6");
}

/// `r = (x − 1, 1)`: minimum cost 1 at x = 1.
fn offset() -> Residuals<SVector<f64, 1>, impl FnMut(&SVector<f64, 1>) -> Rj<2, 1>, 2, 1> {
    Residuals::new(|x: &SVector<f64, 1>| {
        Some((
            Vector2::new(x[0] - 1.0, 1.0),
            SMatrix::<f64, 2, 1>::new(1.0, 0.0),
        ))
    })
}

/// Normal equations whose gradient points the wrong way: no step decreases the cost.
struct Uphill;
impl LeastSquares<1> for Uphill {
    type Param = SVector<f64, 1>;
    fn normal_equations(&mut self, x: &SVector<f64, 1>) -> Option<NormalEquations<1>> {
        let r = x[0] - 1.0;
        Some(NormalEquations::new(
            SMatrix::<f64, 1, 1>::new(1.0),
            SVector::<f64, 1>::new(-r),
            r * r,
        ))
    }
}

#[test]
fn every_termination_is_reachable() {
    // StepSmall: above. GradientSmall: at the solution.
    let mut o = Options::default();
    o.gradient_tolerance = 1e-12;
    let sol = solve(&mut rosenbrock(), Vector2::new(1.0, 1.0), &o).unwrap();
    assert!(
        matches!(sol.termination, Termination::GradientSmall { .. }),
        "{}",
        sol.termination
    );
    assert_eq!(sol.iterations, 1);
    // CostStalled: a relative decrease of ~1e-6 against a tolerance of 1e-3.
    let mut o = Options::default();
    o.cost_tolerance = 1e-3;
    o.step_tolerance = 0.0;
    let sol = solve(&mut offset(), SVector::<f64, 1>::new(1.001), &o).unwrap();
    assert!(
        matches!(sol.termination, Termination::CostStalled { .. }),
        "{}",
        sol.termination
    );
    assert!(sol.termination.converged());
    // MaxIterations.
    let mut o = Options::default();
    o.max_iterations = 2;
    let sol = solve(&mut rosenbrock(), Vector2::new(-1.2, 1.0), &o).unwrap();
    assert_eq!(sol.termination, Termination::MaxIterations { limit: 2 });
    assert!(!sol.termination.converged());
    assert_eq!(sol.iterations, 2);
    // NoProgress.
    let mut o = Options::default();
    o.max_damping = 1e3;
    let sol = solve(&mut Uphill, SVector::<f64, 1>::new(3.0), &o).unwrap();
    assert!(
        matches!(sol.termination, Termination::NoProgress { .. }),
        "{}",
        sol.termination
    );
    assert!(!sol.termination.converged());
    assert_eq!(sol.x[0], 3.0, "no step was taken");
    // Stopped: the observer's.
    let sol = solve_observed(
        &mut rosenbrock(),
        Vector2::new(-1.2, 1.0),
        &Options::default(),
        |it| {
            if it.iteration == 3 {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        },
    )
    .unwrap();
    assert_eq!(sol.termination, Termination::Stopped { iteration: 3 });
    assert_eq!(sol.iterations, 3);
    assert!(!sol.termination.converged());
}

#[test]
fn the_observer_sees_every_iteration_and_the_cost_falls() {
    let mut seen = Vec::new();
    let sol = solve_observed(
        &mut rosenbrock(),
        Vector2::new(-1.2, 1.0),
        &Options::default(),
        |it| {
            seen.push(*it);
            ControlFlow::Continue(())
        },
    )
    .unwrap();
    assert_eq!(seen.len(), sol.iterations);
    for (k, it) in seen.iter().enumerate() {
        assert_eq!(it.iteration, k + 1);
        assert!(it.damping >= 0.0 && it.step >= 0.0);
    }
    assert!(seen.iter().any(|it| it.accepted));
    for w in seen.windows(2) {
        assert!(w[1].cost <= w[0].cost, "{:?} then {:?}", w[0], w[1]);
    }
    assert_eq!(seen.last().unwrap().cost, sol.normal.cost);
}

/// A problem that records the first-order updates of its residual.
struct Linear1 {
    r: f64,
    updates: usize,
}
impl LeastSquares<1> for Linear1 {
    type Param = SVector<f64, 1>;
    fn normal_equations(&mut self, x: &SVector<f64, 1>) -> Option<NormalEquations<1>> {
        self.r = 2.0 * (x[0] - 0.5);
        Some(NormalEquations::new(
            SMatrix::<f64, 1, 1>::new(4.0),
            SVector::<f64, 1>::new(2.0 * self.r),
            self.r * self.r,
        ))
    }
    fn apply_first_order(&mut self, delta: &SVector<f64, 1>) {
        self.r += 2.0 * delta[0];
        self.updates += 1;
    }
}

#[test]
fn the_converged_step_is_applied_to_first_order_when_asked() {
    let mut o = Options::default();
    o.step_tolerance = 1e-3;
    o.apply_converged_step = true;
    let mut p = Linear1 { r: 0.0, updates: 0 };
    let sol = solve(&mut p, SVector::<f64, 1>::new(0.5004), &o).unwrap();
    assert!(matches!(sol.termination, Termination::StepSmall { .. }));
    assert_eq!(sol.iterations, 1);
    assert_eq!(p.updates, 1);
    // the step was applied: x is the minimiser, the residual and cost follow
    assert!((sol.x[0] - 0.5).abs() < 1e-12, "{}", sol.x[0]);
    assert!(p.r.abs() < 1e-12 && sol.normal.cost < 1e-20);
    // without the option the last short step is not taken
    o.apply_converged_step = false;
    let mut p = Linear1 { r: 0.0, updates: 0 };
    let sol = solve(&mut p, SVector::<f64, 1>::new(0.5004), &o).unwrap();
    assert_eq!(p.updates, 0);
    assert_eq!(sol.x[0], 0.5004);
}

#[test]
fn bad_options_and_a_bad_start_are_errors() {
    let mut o = Options::default();
    o.step_tolerance = -1.0;
    assert!(matches!(
        solve(&mut rosenbrock(), Vector2::new(0.0, 0.0), &o),
        Err(LsqError::BadOption {
            item: "step_tolerance",
            ..
        })
    ));
    let mut o = Options::default();
    o.initial_damping = f64::NAN;
    assert!(solve(&mut rosenbrock(), Vector2::new(0.0, 0.0), &o).is_err());
    let mut nowhere =
        Residuals::new(|_: &Vector2<f64>| -> Option<(Vector2<f64>, SMatrix<f64, 2, 2>)> { None });
    assert_eq!(
        solve(&mut nowhere, Vector2::new(0.0, 0.0), &Options::default()).unwrap_err(),
        LsqError::BadStart
    );
    let mut nan = rosenbrock();
    assert_eq!(
        solve(&mut nan, Vector2::new(f64::NAN, 0.0), &Options::default()).unwrap_err(),
        LsqError::BadStart
    );
}
