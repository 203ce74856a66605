//! Benchmarks of network orientation (issue 13): 8 fan-plane transmitters around a
//! 10 m × 6 m floor, a 1 m scale bar at 500, 2,000 and 8,000 places (1,000 / 4,000 /
//! 16,000 points, ~8,000 / ~32,000 / ~128,000 scan angles), the first transmitter as
//! datum, seeded noise (the time should be linear in the places). Ten samples each (the
//! least criterion takes), so that the 8,000 places keep the bench near a minute.
//! `orient` is the whole run (start, adjustment, covariance, model test);
//! `adjust` is the adjustment from the start alone (`orient_from`).
//! `adjust/corridor …` compares the reduced system's dense and sparse solves on a corridor of
//! 32 transmitters where each sees only its neighbours.
//!
//! `cargo bench --bench orient -- --warm-up-time 1 --measurement-time 3`

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::hint::black_box;
use wmps::frames::{Pose, Rotation, H, T};
use wmps::orient::{
    initial_state, orient, orient_from, Datum, NetworkPoint, NetworkProblem, NetworkTransmitter,
    OrientOptions, PointObservation, ReducedSolver, ScaleBar,
};
use wmps::sensors::{FanTransmitter, SweepModel};

fn network(places: usize) -> NetworkProblem {
    let mut rng = ChaCha8Rng::seed_from_u64(places as u64);
    let deg = std::f64::consts::PI / 180.0;
    let centres = [
        (0.0, 0.0, 0.0),
        (6.0, -0.5, 0.1),
        (12.0, 0.0, -0.2),
        (12.5, 4.0, 0.15),
        (12.0, 8.0, 0.2),
        (6.0, 8.5, -0.1),
        (0.0, 8.0, -0.1),
        (-0.5, 4.0, 0.05),
    ];
    let poses: Vec<Pose<H, T>> = centres
        .iter()
        .enumerate()
        .map(|(j, &(x, y, z))| {
            if j == 0 {
                return Pose::identity();
            }
            let r_th: Rotation<T, H> =
                Rotation::from_euler_zyx(0.3 * deg, -0.2 * deg, 0.8 * j as f64);
            let r = r_th.inverse();
            Pose::new(r, -(r.matrix() * Vector3::new(x, y, z)))
        })
        .collect();
    let tx = FanTransmitter::typical();
    let noise = Normal::new(0.0, tx.scan_angle_sigma()).unwrap();
    let mut p = NetworkProblem::new(Datum::Transmitter { id: "T1".into() });
    for j in 0..poses.len() {
        p.transmitters.push(NetworkTransmitter::new(
            format!("T{}", j + 1),
            FanTransmitter::typical(),
        ));
    }
    for i in 0..places {
        let c = Vector3::new(
            rng.random_range(1.5..10.5),
            rng.random_range(1.5..6.5),
            rng.random_range(-1.6..-0.2),
        );
        let d = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        )
        .normalize();
        for (e, x) in [("a", c - d * 0.5), ("b", c + d * 0.5)] {
            let observations = poses
                .iter()
                .enumerate()
                .map(|(j, pose)| {
                    let pt = pose.transform(&x);
                    PointObservation {
                        transmitter: format!("T{}", j + 1),
                        angles: (0..2)
                            .map(|m| {
                                tx.scan_angle(m, &pt).ok().map(|a| {
                                    (a + noise.sample(&mut rng)).rem_euclid(std::f64::consts::TAU)
                                })
                            })
                            .collect(),
                    }
                })
                .collect();
            p.points.push(NetworkPoint {
                id: format!("B{i:04}{e}"),
                observations,
            });
        }
        p.scale_bars.push(ScaleBar {
            ends: [format!("B{i:04}a"), format!("B{i:04}b")],
            length: 1.0,
            sigma: 10e-6,
        });
    }
    p
}

/// The corridor of tests/orient_sparse.rs (T1 the datum, no tilt sensors): `m` transmitters every 4 m along a corridor (alternately at y = 0 and 3 m), a 1 m
/// scale bar at `places` places between them; a point is seen by the transmitters
/// within 7 m of it along x (two or three).
fn corridor(m: usize, places: usize, seed: u64) -> NetworkProblem {
    let datum = Datum::Transmitter { id: "T1".into() };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let deg = std::f64::consts::PI / 180.0;
    let centres: Vec<Vector3<f64>> = (0..m)
        .map(|j| {
            Vector3::new(
                4.0 * j as f64,
                if j % 2 == 0 { 0.0 } else { 3.0 },
                0.1 * ((j % 3) as f64 - 1.0),
            )
        })
        .collect();
    let poses: Vec<Pose<H, T>> = centres
        .iter()
        .enumerate()
        .map(|(j, c)| {
            if j == 0 {
                return Pose::identity();
            }
            let r_th: Rotation<T, H> =
                Rotation::from_euler_zyx(0.3 * deg, -0.2 * deg, 0.7 * j as f64);
            let r = r_th.inverse();
            Pose::new(r, -(r.matrix() * c))
        })
        .collect();
    let tx = FanTransmitter::typical();
    let noise = Normal::new(0.0, tx.scan_angle_sigma()).unwrap();
    let mut p = NetworkProblem::new(datum);
    for j in 0..m {
        p.transmitters.push(NetworkTransmitter::new(
            format!("T{}", j + 1),
            FanTransmitter::typical(),
        ));
    }
    let len = 4.0 * (m - 1) as f64;
    for i in 0..places {
        let c = Vector3::new(
            rng.random_range(1.0..len - 1.0),
            rng.random_range(0.5..2.5),
            rng.random_range(-1.6..-0.2),
        );
        let d = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        )
        .normalize();
        for (e, x) in [("a", c - d * 0.5), ("b", c + d * 0.5)] {
            let observations = poses
                .iter()
                .enumerate()
                .filter(|(j, _)| (centres[*j].x - c.x).abs() < 7.0)
                .map(|(j, pose)| {
                    let pt = pose.transform(&x);
                    PointObservation {
                        transmitter: format!("T{}", j + 1),
                        angles: (0..2)
                            .map(|f| {
                                tx.scan_angle(f, &pt).ok().map(|a| {
                                    (a + noise.sample(&mut rng)).rem_euclid(std::f64::consts::TAU)
                                })
                            })
                            .collect(),
                    }
                })
                .collect();
            p.points.push(NetworkPoint {
                id: format!("B{i:04}{e}"),
                observations,
            });
        }
        p.scale_bars.push(ScaleBar {
            ends: [format!("B{i:04}a"), format!("B{i:04}b")],
            length: 1.0,
            sigma: 10e-6,
        });
    }
    p
}

/// utime + stime of this process, seconds (Linux; NaN elsewhere).
fn cpu_seconds() -> f64 {
    let Ok(s) = std::fs::read_to_string("/proc/self/stat") else {
        return f64::NAN;
    };
    let Some(rest) = s.rsplit(')').next() else {
        return f64::NAN;
    };
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| {
        f.get(i)
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(f64::NAN)
    };
    // Fields 14 and 15 of stat (1-based), i.e. 11 and 12 after the ')'.
    (ticks(11) + ticks(12)) / 100.0
}

fn bench_orient(c: &mut Criterion) {
    let o = OrientOptions::default();
    for places in [500, 2000, 8000] {
        let p = network(places);
        let sol = orient(&p, &o).expect("the bench network orients");
        assert!(sol.fit.passed, "{}", sol.fit);
        eprintln!(
            "{places} places: {} scan angles, {} iterations, {:?}",
            sol.residuals.len(),
            sol.iterations,
            sol.termination
        );
        let start = initial_state(&p).unwrap();
        // On a loaded machine the wall time says little: the process CPU time of five
        // adjustments, for the record.
        let runs = if places > 2000 { 1 } else { 5 };
        let cpu0 = cpu_seconds();
        let w0 = std::time::Instant::now();
        for _ in 0..runs {
            black_box(orient_from(&p, &start, &o).unwrap());
        }
        eprintln!(
            "{places} places: adjust {:.3} s wall, {:.3} s CPU (all threads) per run",
            w0.elapsed().as_secs_f64() / runs as f64,
            (cpu_seconds() - cpu0) / runs as f64
        );
        c.bench_function(&format!("orient/8 transmitters, {places} places"), |b| {
            b.iter(|| black_box(orient(black_box(&p), &o).unwrap()))
        });
        c.bench_function(&format!("adjust/8 transmitters, {places} places"), |b| {
            b.iter(|| black_box(orient_from(black_box(&p), &start, &o).unwrap()))
        });
    }
}

/// The reduced system's two paths on a corridor of 32 transmitters (each seeing its
/// neighbours within 7 m: ~7 of the 31 others coupled), 2,000 places: the adjustment from
/// the start, dense and sparse.
fn bench_corridor(c: &mut Criterion) {
    let p = corridor(32, 2000, 7);
    let start = initial_state(&p).expect("the corridor starts");
    for (name, how) in [
        ("dense", ReducedSolver::Dense),
        ("sparse", ReducedSolver::Sparse),
    ] {
        let mut o = OrientOptions::default();
        o.reduced_solver = how;
        let sol = orient_from(&p, &start, &o).expect("the corridor orients");
        let runs = 3;
        let cpu0 = cpu_seconds();
        let w0 = std::time::Instant::now();
        for _ in 0..runs {
            black_box(orient_from(&p, &start, &o).unwrap());
        }
        eprintln!(
            "corridor, 32 transmitters, 2000 places, {name}: {} iterations, adjust {:.3} s \
             wall, {:.3} s CPU (all threads) per run",
            sol.iterations,
            w0.elapsed().as_secs_f64() / runs as f64,
            (cpu_seconds() - cpu0) / runs as f64
        );
        c.bench_function(
            &format!("adjust/corridor 32 transmitters, 2000 places, {name}"),
            |b| b.iter(|| black_box(orient_from(black_box(&p), &start, &o).unwrap())),
        );
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench_corridor, bench_orient
}
criterion_main!(benches);
