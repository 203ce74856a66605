//! Benchmarks of the sweep-model kernels: one scan angle with its gradient, for the flat
//! fan (`FanTransmitter`, the resection hot path) and for the Lighthouse v2 station with
//! a full calibration; plus the same flat fan through `&dyn SweepModel` and the
//! accelerometer's up vector.
//!
//! `cargo bench --bench sensors -- --warm-up-time 1 --measurement-time 3`

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Vector3;
use std::hint::black_box;
use wmps::sensors::{
    Accelerometer, AccelerometerReading, FanTransmitter, LighthouseV2, SweepCalibration,
    SweepModel, TiltSensorModel,
};

fn bench_sweeps(c: &mut Criterion) {
    let fan = FanTransmitter::typical();
    let lh = LighthouseV2::new([
        SweepCalibration::new(0.0032, -0.0211, 0.51, 0.0027),
        SweepCalibration::new(-0.0044, 0.0175, 2.93, -0.0019),
    ])
    .expect("valid calibration");
    let p = Vector3::new(3.2, 0.9, 0.7);
    let mut g = c.benchmark_group("scan_angle_with_gradient");
    g.bench_function("flat_fan", |b| {
        b.iter(|| black_box(&fan).scan_angle_with_gradient(black_box(1), black_box(&p)))
    });
    g.bench_function("lighthouse_v2", |b| {
        b.iter(|| black_box(&lh).scan_angle_with_gradient(black_box(1), black_box(&p)))
    });
    let dynamic: &dyn SweepModel = &fan;
    g.bench_function("flat_fan_dyn", |b| {
        b.iter(|| black_box(dynamic).scan_angle_with_gradient(black_box(1), black_box(&p)))
    });
    g.finish();
    let mut g = c.benchmark_group("scan_angle");
    g.bench_function("flat_fan", |b| {
        b.iter(|| SweepModel::scan_angle(black_box(&fan), black_box(1), black_box(&p)))
    });
    g.bench_function("lighthouse_v2", |b| {
        b.iter(|| black_box(&lh).scan_angle(black_box(1), black_box(&p)))
    });
    g.finish();
}

fn bench_tilt(c: &mut Criterion) {
    let acc = Accelerometer::default();
    let r = AccelerometerReading::new(0.01, -0.02, 0.999);
    c.bench_function("accelerometer_up_vector", |b| {
        b.iter(|| black_box(&acc).up_vector(black_box(&r)))
    });
}

criterion_group!(benches, bench_sweeps, bench_tilt);
criterion_main!(benches);
