//! The `constrained` backend on 14 postures: the mechanical adjustment held exactly
//! (one disk SOCP and the polish), within its tolerance cone, weighted, and without it
//! (sequential SOCP on SO(3)), each with its certificate.
//!
//! `cargo bench --bench constrained -- --warm-up-time 1 --measurement-time 3` (target:
//! ≤ 200 µs for 14 postures). Each iteration solves a fresh clone of the problem (a
//! problem keeps its maximum-likelihood solution once computed).

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use nalgebra::{Matrix3, Vector3};
use std::hint::black_box;
use wmps::calibration::{CalibrationProblem, Constrained, NoiseModel, PostureEstimate};
use wmps::frames::{Rotation, H, I, T};
use wmps::sensors::{Inclinometer, TiltSensorModel, ARCSEC};

/// 14 postures tilted 0.5–2° round the circle, readings with 2″-sized deterministic
/// perturbations, posture 5 knocked by 60″, and the mechanical adjustment.
fn problem(mechanical: bool) -> CalibrationProblem {
    let inc = Inclinometer::default();
    let r_ti: Rotation<T, I> = Rotation::from_euler_zyx(0.007, -0.004, 1.4);
    let n = 14;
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
            if k == 4 {
                reading.alpha += 60.0 * ARCSEC;
            }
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
    let q = problem(false);
    let mut g = c.benchmark_group("constrained_14_postures");
    for (name, b, prob) in [
        ("exact", Constrained::exact(), &p),
        ("tolerance", Constrained::tolerance(None), &p),
        ("weighted", Constrained::weighted(), &p),
        ("no_mechanical", Constrained::default(), &q),
    ] {
        g.bench_function(name, |bench| {
            bench.iter_batched_ref(
                || prob.clone(),
                |p| b.solve_certified(black_box(p), None).expect("solves"),
                BatchSize::SmallInput,
            )
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
