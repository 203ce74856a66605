//! Benchmarks of space resection (linear start, refinement, model test and the
//! reliability numbers, on clean data: 10, 1,000 and 10,000 targets; flat fans and a
//! Lighthouse v2 station) and of receiver positioning (one receiver, 4 transmitters).
//!
//! `cargo bench --bench resection`

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use wmps::calibration::{resect, ResectionOptions};
use wmps::positioning::{locate, PositioningOptions};
use wmps::sensors::FanTransmitter;

#[path = "common/resection_problems.rs"]
mod problems;
use problems::{lighthouse_problem, positioning_problem, resection_problem, resection_problem_of};

fn bench_resection(c: &mut Criterion) {
    let (tx, targets, obs) = resection_problem();
    let opts = ResectionOptions {
        target_sigma: 25e-6,
        ..ResectionOptions::default()
    };
    c.bench_function("resection 10 targets", |b| {
        b.iter(|| resect(black_box(&tx), black_box(&targets), black_box(&obs), &opts).unwrap())
    });
    let fixed = ResectionOptions {
        reject_gross_errors: false,
        ..opts
    };
    c.bench_function("resection 10 targets, no gross-error test", |b| {
        b.iter(|| resect(black_box(&tx), black_box(&targets), black_box(&obs), &fixed).unwrap())
    });
    let (lh, lh_targets, lh_obs) = lighthouse_problem();
    let rep = resect(&lh, &lh_targets, &lh_obs, &opts).unwrap();
    assert!(rep.fit.passed, "Lighthouse: {}", rep.fit);
    c.bench_function("resection 10 targets, Lighthouse v2", |b| {
        b.iter(|| {
            resect(
                black_box(&lh),
                black_box(&lh_targets),
                black_box(&lh_obs),
                &opts,
            )
            .unwrap()
        })
    });
    let mut group = c.benchmark_group("resection with snooping, clean data");
    group.sample_size(10);
    for k in [1_000usize, 10_000] {
        let (tx, targets, obs) = resection_problem_of(k);
        let rep = resect(&tx, &targets, &obs, &opts).unwrap();
        assert!(rep.fit.passed, "{k} targets: {}", rep.fit);
        group.bench_function(format!("{k} targets"), |b| {
            b.iter(|| resect(black_box(&tx), black_box(&targets), black_box(&obs), &opts).unwrap())
        });
    }
    group.finish();
}

/// Four transmitters at the corners of a 10 m square, one receiver inside.
fn bench_positioning(c: &mut Criterion) {
    let tx = FanTransmitter::typical();
    let sightings = positioning_problem(&tx);
    let opts = PositioningOptions::default();
    c.bench_function("positioning 1 receiver, 4 transmitters", |b| {
        b.iter(|| locate(black_box(&sightings), &opts).unwrap())
    });
}

criterion_group!(benches, bench_resection, bench_positioning);
criterion_main!(benches);
