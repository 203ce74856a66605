//! Rotation-calibration backends on 14 postures with the mechanical adjustment, and the
//! `optimal` backend with common errors (target positions, tilt of H) as the number of
//! targets and of postures grows: time must grow linearly in each.
//!
//! `cargo bench --bench calibration` (targets: linear and optimal < 5 µs, penalty-lm
//! < 50 µs, constrained < 2 ms; `calibrate` adds the model test and data snooping to
//! the backend's `solve`). Every iteration solves a fresh clone of the problem: a
//! problem computes its maximum-likelihood solution once and keeps it, so solving the
//! same value again would measure the cache.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use nalgebra::{DMatrix, Matrix2, Matrix3, Vector3};
use std::hint::black_box;
use wmps::calibration::{
    calibrate, Backend, CalibrationBackend, CalibrationProblem, CommonErrors, NoiseModel, Optimal,
    PostureEstimate,
};
use wmps::frames::{Rotation, H, I, T};
use wmps::sensors::{Inclinometer, TiltSensorModel, ARCSEC};

/// 14 postures tilted 0.5–2° round the circle, readings with 2″-sized deterministic
/// perturbations, and the mechanical adjustment.
fn problem(mechanical: bool) -> CalibrationProblem {
    problem_n(14, mechanical)
}

/// `n` postures as in [`problem`], with `targets` targets' coordinates (σ 25 µm,
/// sensitivities of the size resection gives, every target seen by every posture) and
/// the tilt of H (1″) as common errors.
fn with_common(n: usize, targets: usize) -> CalibrationProblem {
    let p = problem_n(n, true);
    let m = 3 * targets;
    let sens: Vec<DMatrix<f64>> = (0..n)
        .map(|k| {
            DMatrix::from_fn(3, m, |i, j| {
                0.05 / (targets as f64).sqrt()
                    * (((k * 31 + i * 7 + j * 13) % 17) as f64 / 8.0 - 1.0)
            })
        })
        .collect();
    let ce = CommonErrors::independent(&vec![25e-6; m], sens).expect("valid");
    p.with_common_errors(ce)
        .and_then(|p| p.with_horizontal_tilt(&(Matrix2::identity() * ARCSEC * ARCSEC)))
        .expect("valid")
}

fn problem_n(n: usize, mechanical: bool) -> CalibrationProblem {
    let inc = Inclinometer::default();
    let r_ti: Rotation<T, I> = Rotation::from_euler_zyx(0.007, -0.004, 1.4);
    let postures = (0..n)
        .map(|k| {
            let dir = std::f64::consts::TAU * k as f64 / n as f64;
            let tilt = (0.5 + 1.5 * ((k * 7) % n) as f64 / n as f64).to_radians();
            let r_ht: Rotation<H, T> =
                Rotation::<H, T>::from_axis_angle(&Vector3::new(dir.cos(), dir.sin(), 0.0), tilt)
                    * Rotation::<H, H>::rz(0.3 * k as f64);
            let mut reading = inc.predict(&(r_ti * r_ht)).expect("valid attitude");
            reading.alpha += 2.0 * ARCSEC * (k as f64 * 1.7).sin();
            reading.beta += 2.0 * ARCSEC * (k as f64 * 2.3).cos();
            PostureEstimate {
                r_ht,
                covariance: Matrix3::identity() * (0.5 * ARCSEC).powi(2),
                reading,
            }
        })
        .collect();
    let mech = mechanical.then(|| inc.reading_from_up(&r_ti.z_image()).expect("valid"));
    CalibrationProblem::new(postures, mech, inc, NoiseModel::default()).expect("valid problem")
}

fn bench(c: &mut Criterion) {
    let p = problem(true);
    let mut g = c.benchmark_group("calibration_14_postures_mechanical");
    for b in Backend::ALL {
        let backend = b.instance();
        g.bench_function(b.name(), |bench| {
            bench.iter_batched_ref(
                || p.clone(),
                |p| calibrate(black_box(p), backend.as_ref()).expect("solves"),
                BatchSize::SmallInput,
            )
        });
    }
    g.finish();
    let q = problem(false);
    let backend = Backend::Constrained.instance();
    c.bench_function(
        "calibration_14_postures/constrained_sequential_socp",
        |bench| {
            bench.iter_batched_ref(
                || q.clone(),
                |p| calibrate(black_box(p), backend.as_ref()).expect("solves"),
                BatchSize::SmallInput,
            )
        },
    );
    // The backend alone (no data snooping layer) and without common errors.
    let opt = Optimal::default();
    let mut g = c.benchmark_group("optimal_solve_14_postures");
    g.bench_function("no_common_errors", |bench| {
        bench.iter_batched_ref(
            || p.clone(),
            |p| opt.solve(black_box(p)).expect("solves"),
            BatchSize::SmallInput,
        )
    });
    let p10 = with_common(14, 10);
    g.bench_function("10_targets_solve", |bench| {
        bench.iter_batched_ref(
            || p10.clone(),
            |p| opt.solve(black_box(p)).expect("solves"),
            BatchSize::SmallInput,
        )
    });
    g.finish();
    let mut g = c.benchmark_group("optimal_common_errors_14_postures");
    g.sample_size(10);
    for targets in [10usize, 1_000, 10_000] {
        let p = with_common(14, targets);
        g.bench_function(format!("{targets}_targets"), |bench| {
            bench.iter_batched_ref(
                || p.clone(),
                |p| calibrate(black_box(p), &opt).expect("solves"),
                BatchSize::LargeInput,
            )
        });
    }
    g.finish();
    let mut g = c.benchmark_group("optimal_common_errors_10_targets");
    g.sample_size(10);
    for n in [14usize, 1_000, 10_000] {
        let p = with_common(n, 10);
        g.bench_function(format!("{n}_postures"), |bench| {
            bench.iter_batched_ref(
                || p.clone(),
                |p| calibrate(black_box(p), &opt).expect("solves"),
                BatchSize::LargeInput,
            )
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
