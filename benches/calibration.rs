//! Rotation-calibration backends on 14 postures with the mechanical adjustment.
//!
//! `cargo bench --bench calibration` (targets: linear and optimal < 5 µs, penalty-lm
//! < 50 µs, constrained < 2 ms).

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Matrix3, Vector3};
use std::hint::black_box;
use wmps::calibration::{calibrate, Backend, CalibrationProblem, NoiseModel, PostureEstimate};
use wmps::frames::{Rotation, H, I, T};
use wmps::sensors::{Inclinometer, TiltSensor, ARCSEC};

/// 14 postures tilted 0.5–2° round the circle, readings with 2″-sized deterministic
/// perturbations, and the mechanical adjustment.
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
            bench.iter(|| calibrate(black_box(&p), backend.as_ref()).expect("solves"))
        });
    }
    g.finish();
    let q = problem(false);
    let backend = Backend::Constrained.instance();
    c.bench_function(
        "calibration_14_postures/constrained_sequential_socp",
        |bench| bench.iter(|| calibrate(black_box(&q), backend.as_ref()).expect("solves")),
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
