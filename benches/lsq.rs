//! The crate's least-squares engine (`wmps::lsq`) against the `levenberg-marquardt`
//! crate (0.15, a MINPACK port) on the same problems, from the same start, to the same
//! solution:
//!
//! - a 6-parameter SE(3) pose fit (`y_k = R p_k + t + noise`, σ 1 mm) of 10 and of 1000
//!   points, resection's shape: the engine takes the normal equations accumulated per
//!   point, the crate a stacked 3n × 6 Jacobian;
//! - a 3-parameter SO(3) rotation fit of 10 vector pairs.
//!
//! The crate has no manifold: its parameters are `(δ, ε)` about the start,
//! `R = exp([δ]×) R₀`, `t = t₀ + ε`, with the exact Jacobian (the left Jacobian of the
//! exponential), so both solve the same problem exactly.
//!
//! `cargo bench --bench lsq`

use criterion::{criterion_group, criterion_main, Criterion};
use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{
    storage::Owned, Dyn, Matrix3, OMatrix, OVector, Rotation3, SMatrix, SVector, Vector3, U3, U6,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use std::hint::black_box;
use wmps::frames::{skew, Pose, Rotation, H, T};
use wmps::lsq::{solve, LeastSquares, NormalEquations, Options};

const SIGMA: f64 = 1e-3;

struct Data {
    points: Vec<Vector3<f64>>,
    observed: Vec<Vector3<f64>>,
    truth: Pose<H, T>,
    start: Pose<H, T>,
}

fn data(n: usize, seed: u64, translate: bool) -> Data {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut n01 = || -> f64 { StandardNormal.sample(&mut rng) };
    let truth: Pose<H, T> = Pose::new(
        Rotation::from_euler_zyx(0.2, -0.4, 1.3),
        if translate {
            Vector3::new(0.5, -2.0, 1.0)
        } else {
            Vector3::zeros()
        },
    );
    let points: Vec<Vector3<f64>> = (0..n)
        .map(|_| Vector3::new(n01(), n01(), n01()) * 2.0)
        .collect();
    let observed = points
        .iter()
        .map(|p| truth.transform(p) + Vector3::new(n01(), n01(), n01()) * SIGMA)
        .collect();
    let start = Pose::new(
        Rotation::<T, T>::exp(&Vector3::new(0.05, -0.03, 0.04)) * truth.rotation,
        truth.translation
            + if translate {
                Vector3::new(0.1, 0.05, -0.1)
            } else {
                Vector3::zeros()
            },
    );
    Data {
        points,
        observed,
        truth,
        start,
    }
}

/// The engine's pose fit: normal equations per point.
struct EnginePose<'a>(&'a Data);

impl LeastSquares<6> for EnginePose<'_> {
    type Param = Pose<H, T>;
    fn normal_equations(&mut self, x: &Pose<H, T>) -> Option<NormalEquations<6>> {
        let mut h = SMatrix::<f64, 6, 6>::zeros();
        let mut g = SVector::<f64, 6>::zeros();
        let mut cost = 0.0;
        let w = 1.0 / (SIGMA * SIGMA);
        for (p, y) in self.0.points.iter().zip(&self.0.observed) {
            let v = x.rotation.matrix() * p;
            let r = v + x.translation - y;
            let s = skew(&v);
            // J = [−[v]×, I]: JᵀJ = [[−[v]×ᵀ... ]] written out
            let mut j = SMatrix::<f64, 3, 6>::zeros();
            j.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-s));
            j.fixed_view_mut::<3, 3>(0, 3)
                .copy_from(&Matrix3::identity());
            h += j.tr_mul(&j) * w;
            g += j.tr_mul(&r) * w;
            cost += r.norm_squared() * w;
        }
        Some(NormalEquations::new(h, g, cost))
    }
}

/// The engine's rotation fit (no translation).
struct EngineRot<'a>(&'a Data);

impl LeastSquares<3> for EngineRot<'_> {
    type Param = Rotation3<f64>;
    fn normal_equations(&mut self, x: &Rotation3<f64>) -> Option<NormalEquations<3>> {
        let mut h = Matrix3::zeros();
        let mut g = Vector3::zeros();
        let mut cost = 0.0;
        let w = 1.0 / (SIGMA * SIGMA);
        for (p, y) in self.0.points.iter().zip(&self.0.observed) {
            let v = x * p;
            let r = v - y;
            let j = -skew(&v);
            h += j.tr_mul(&j) * w;
            g += j.tr_mul(&r) * w;
            cost += r.norm_squared() * w;
        }
        Some(NormalEquations::new(h, g, cost))
    }
}

/// The left Jacobian of SO(3)'s exponential.
fn left_jacobian(d: &Vector3<f64>) -> Matrix3<f64> {
    let th = d.norm();
    let s = skew(d);
    if th < 1e-8 {
        return Matrix3::identity() + s * 0.5;
    }
    Matrix3::identity()
        + s * ((1.0 - th.cos()) / (th * th))
        + s * s * ((th - th.sin()) / (th * th * th))
}

/// The crate's pose fit: parameters `(δ, ε)` about the start, stacked Jacobian.
struct CratePose<'a> {
    d: &'a Data,
    x: OVector<f64, U6>,
}

impl CratePose<'_> {
    fn pose(&self) -> (Matrix3<f64>, Vector3<f64>) {
        let dl = Vector3::new(self.x[0], self.x[1], self.x[2]);
        let r = Rotation3::new(dl).matrix() * self.d.start.rotation.matrix();
        let t = self.d.start.translation + Vector3::new(self.x[3], self.x[4], self.x[5]);
        (r, t)
    }
}

impl LeastSquaresProblem<f64, Dyn, U6> for CratePose<'_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, U6>;
    type ParameterStorage = Owned<f64, U6>;
    fn set_params(&mut self, x: &OVector<f64, U6>) {
        self.x = *x;
    }
    fn params(&self) -> OVector<f64, U6> {
        self.x
    }
    fn residuals(&self) -> Option<OVector<f64, Dyn>> {
        let (r, t) = self.pose();
        let n = self.d.points.len();
        let mut out = OVector::<f64, Dyn>::zeros(3 * n);
        for (k, (p, y)) in self.d.points.iter().zip(&self.d.observed).enumerate() {
            let e = (r * p + t - y) / SIGMA;
            out.fixed_rows_mut::<3>(3 * k).copy_from(&e);
        }
        Some(out)
    }
    fn jacobian(&self) -> Option<OMatrix<f64, Dyn, U6>> {
        let (r, _) = self.pose();
        let jl = left_jacobian(&Vector3::new(self.x[0], self.x[1], self.x[2]));
        let n = self.d.points.len();
        let mut j = OMatrix::<f64, Dyn, U6>::zeros(3 * n);
        for (k, p) in self.d.points.iter().enumerate() {
            let v = r * p;
            j.fixed_view_mut::<3, 3>(3 * k, 0)
                .copy_from(&(-skew(&v) * jl / SIGMA));
            j.fixed_view_mut::<3, 3>(3 * k, 3)
                .copy_from(&(Matrix3::identity() / SIGMA));
        }
        Some(j)
    }
}

/// The crate's rotation fit.
struct CrateRot<'a> {
    d: &'a Data,
    x: OVector<f64, U3>,
}

impl LeastSquaresProblem<f64, Dyn, U3> for CrateRot<'_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, U3>;
    type ParameterStorage = Owned<f64, U3>;
    fn set_params(&mut self, x: &OVector<f64, U3>) {
        self.x = *x;
    }
    fn params(&self) -> OVector<f64, U3> {
        self.x
    }
    fn residuals(&self) -> Option<OVector<f64, Dyn>> {
        let r = Rotation3::new(self.x).matrix() * self.d.start.rotation.matrix();
        let n = self.d.points.len();
        let mut out = OVector::<f64, Dyn>::zeros(3 * n);
        for (k, (p, y)) in self.d.points.iter().zip(&self.d.observed).enumerate() {
            out.fixed_rows_mut::<3>(3 * k)
                .copy_from(&((r * p - y) / SIGMA));
        }
        Some(out)
    }
    fn jacobian(&self) -> Option<OMatrix<f64, Dyn, U3>> {
        let r = Rotation3::new(self.x).matrix() * self.d.start.rotation.matrix();
        let jl = left_jacobian(&self.x);
        let n = self.d.points.len();
        let mut j = OMatrix::<f64, Dyn, U3>::zeros(3 * n);
        for (k, p) in self.d.points.iter().enumerate() {
            j.fixed_view_mut::<3, 3>(3 * k, 0)
                .copy_from(&(-skew(&(r * p)) * jl / SIGMA));
        }
        Some(j)
    }
}

fn options() -> Options {
    let mut o = Options::default();
    o.step_tolerance = 1e-10;
    o
}

/// Both solve to the same pose (checked once, outside the timing).
fn check(d: &Data) {
    let e = solve(&mut EnginePose(d), d.start, &options()).expect("solves");
    assert!(e.termination.converged(), "{}", e.termination);
    let (c, rep) = LevenbergMarquardt::new().minimize(CratePose {
        d,
        x: OVector::<f64, U6>::zeros(),
    });
    assert!(rep.termination.was_successful(), "{:?}", rep.termination);
    let (r, t) = c.pose();
    let dr = (r * e.x.rotation.matrix().transpose() - Matrix3::identity()).amax();
    let dt = (t - e.x.translation).amax();
    assert!(
        dr < 1e-9 && dt < 1e-9,
        "engine and crate differ: {dr:e} {dt:e}"
    );
    let off = (e.x.translation - d.truth.translation).amax();
    assert!(off < 1e-2, "far from the truth: {off}");
}

fn bench(c: &mut Criterion) {
    for n in [10usize, 1000] {
        let d = data(n, 7 + n as u64, true);
        check(&d);
        let mut g = c.benchmark_group(format!("se3_pose_fit_{n}_points"));
        g.bench_function("wmps::lsq", |b| {
            b.iter(|| solve(&mut EnginePose(black_box(&d)), d.start, &options()).expect("solves"))
        });
        g.bench_function("levenberg-marquardt", |b| {
            b.iter(|| {
                LevenbergMarquardt::new().minimize(CratePose {
                    d: black_box(&d),
                    x: OVector::<f64, U6>::zeros(),
                })
            })
        });
        g.finish();
    }
    let d = data(10, 99, false);
    let start = d.start.rotation.to_nalgebra();
    let mut g = c.benchmark_group("so3_rotation_fit_10_pairs");
    g.bench_function("wmps::lsq", |b| {
        b.iter(|| solve(&mut EngineRot(black_box(&d)), start, &options()).expect("solves"))
    });
    g.bench_function("levenberg-marquardt", |b| {
        b.iter(|| {
            LevenbergMarquardt::new().minimize(CrateRot {
                d: black_box(&d),
                x: OVector::<f64, U3>::zeros(),
            })
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
