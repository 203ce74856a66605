//! One full Monte Carlo trial (paper section 5): the rig of MODEL.md with 10 targets and
//! 14 postures with the mechanical adjustment — simulation, resection of every posture,
//! calibration with the `optimal` backend, and the Cramér–Rao bound — then a batch of
//! 2000 trials through rayon on all cores, reported as trials per second (not run when
//! the environment variable `WMPS_BENCH_NO_BATCH` is set).
//!
//! The simulation alone is measured twice: from the configuration (`simulate_seeded`,
//! which checks it and computes its fixed part every time) and from a prepared rig
//! ([`RigSetup`], what the Monte Carlo uses for every trial of a cell).
//!
//! `cargo bench --bench montecarlo`

use criterion::{criterion_group, criterion_main, Criterion};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::hint::black_box;
use std::sync::Arc;
use std::time::Instant;
use wmps::calibration::{calibrate, Backend, CalibrationProblem};
use wmps::sim::montecarlo::{run_prepared_trial, run_trial, trial_seed};
use wmps::sim::{simulate_seeded, RigConfig, RigSetup};

fn bench(c: &mut Criterion) {
    let rig = RigConfig::default().with_postures(14).with_mechanical(true);
    let backends = vec![(Backend::Optimal, Backend::Optimal.instance())];
    let mut k = 0usize;
    // The parts, to see where the time goes.
    c.bench_function("simulate only (10 targets, 14 postures)", |b| {
        b.iter(|| {
            k += 1;
            black_box(simulate_seeded(&rig, trial_seed(1, 14, true, k)))
        })
    });
    let setup = Arc::new(RigSetup::new(&rig).expect("the default rig is valid"));
    c.bench_function(
        "simulate only, prepared rig (10 targets, 14 postures)",
        |b| {
            b.iter(|| {
                k += 1;
                let mut rng = ChaCha8Rng::seed_from_u64(trial_seed(1, 14, true, k));
                black_box(setup.simulate(&mut rng))
            })
        },
    );
    // The tilt of H once, with the rig's analytic covariance (as a Monte Carlo trial).
    let sim = simulate_seeded(&rig, 3).ok().map(|mut s| {
        s.dataset.noise.horizontal_frame = 0.0;
        s
    });
    if let Some(sim) = &sim {
        c.bench_function(
            "resection of 14 postures (CalibrationProblem::from_dataset)",
            |b| b.iter(|| black_box(CalibrationProblem::from_dataset(&sim.dataset))),
        );
        if let Ok(problem) = CalibrationProblem::from_dataset(&sim.dataset)
            .and_then(|p| p.with_horizontal_tilt(&sim.horizontal_tilt_covariance))
        {
            let optimal = Backend::Optimal.instance();
            // A fresh clone each iteration: the problem caches its maximum-likelihood
            // solve, so reusing one would time the cache.
            c.bench_function("calibration, optimal (14 postures)", |b| {
                b.iter_batched_ref(
                    || problem.clone(),
                    |p| black_box(calibrate(p, optimal.as_ref())),
                    criterion::BatchSize::SmallInput,
                )
            });
        }
    }
    c.bench_function("montecarlo trial (14 postures, optimal, with CRLB)", |b| {
        b.iter(|| {
            k += 1;
            black_box(run_trial(&rig, &backends, trial_seed(1, 14, true, k), true))
        })
    });
    c.bench_function(
        "montecarlo trial, prepared rig (14 postures, optimal, with CRLB)",
        |b| {
            b.iter(|| {
                k += 1;
                black_box(run_prepared_trial(
                    &setup,
                    &backends,
                    trial_seed(1, 14, true, k),
                    true,
                ))
            })
        },
    );
    c.bench_function("montecarlo trial (14 postures, optimal, no CRLB)", |b| {
        b.iter(|| {
            k += 1;
            black_box(run_trial(
                &rig,
                &backends,
                trial_seed(1, 14, true, k),
                false,
            ))
        })
    });

    // A batch through rayon, on every core (skipped with WMPS_BENCH_NO_BATCH set, e.g.
    // for a profile of the criterion benches alone).
    if std::env::var_os("WMPS_BENCH_NO_BATCH").is_some() {
        return;
    }
    let n = 2000usize;
    for crlb in [true, false] {
        let t0 = Instant::now();
        let ok = (0..n)
            .into_par_iter()
            .with_min_len(16)
            .map(|i| {
                run_prepared_trial(&setup, &backends, trial_seed(2, 14, true, i), crlb)
                    .failure
                    .is_none()
            })
            .filter(|&ok| ok)
            .count();
        let dt = t0.elapsed().as_secs_f64();
        println!(
            "batch: {n} trials (crlb = {crlb}) on {} threads in {:.3} s: {:.0} trials/s ({ok} succeeded)",
            rayon::current_num_threads(),
            dt,
            n as f64 / dt
        );
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
