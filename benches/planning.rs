//! Posture planning (issue 14): N = 14 postures from 2,000 candidates (10 tilts × 200
//! azimuths up to 2°), for each criterion: the candidates' information, the convex
//! design (Clarabel's SOCP for yaw and A, the multiplicative algorithm for D), the
//! efficient rounding and the exchange polish.
//!
//! `cargo bench --bench planning -- --warm-up-time 1 --measurement-time 3` (target:
//! ≤ 50 ms for the yaw plan).
//!
//! `network_map/100x60_of_4`: the predicted-uncertainty map of a four-transmitter
//! network (typical fans, pose covariances given) over a 100 × 60 grid (target ≤ 20 ms).

use criterion::{criterion_group, criterion_main, Criterion as Bench};
use std::hint::black_box;
use wmps::frames::{Pose, Rotation, H, T};
use wmps::nalgebra::{Matrix6, Vector3};
use wmps::planning::network::{uncertainty_map, MapGrid, MapOptions, Station};
use wmps::planning::{plan, Criterion, PlanRequest, PostureModel};
use wmps::sensors::FanTransmitter;
use wmps::sim::RigConfig;

fn bench_map(c: &mut Bench) {
    let tx = FanTransmitter::typical();
    let cov = Matrix6::from_diagonal(&wmps::nalgebra::Vector6::new(
        2e-11, 2e-11, 2e-11, 1e-10, 1e-10, 1e-10,
    ));
    let stations: Vec<Station> = [
        (0.0, 0.0, 0.5, 0.6),
        (10.0, 0.0, 1.2, 2.4),
        (10.0, 6.0, 0.8, -2.4),
        (0.0, 6.0, 1.0, -0.7),
    ]
    .iter()
    .map(|&(x, y, z, yaw)| {
        let r: Rotation<H, T> = Rotation::from_euler_zyx(0.0, 0.0, yaw);
        Station {
            pose_covariance: Some(cov),
            ..Station::new(&tx, Pose::new(r, -(r.matrix() * Vector3::new(x, y, z))))
        }
    })
    .collect();
    let grid = MapGrid::new(-0.05, -0.05, 0.1, 100, 60, 1.0).expect("a grid");
    let mut g = c.benchmark_group("network_map");
    g.bench_function("100x60_of_4", |b| {
        b.iter(|| {
            uncertainty_map(
                black_box(&stations),
                black_box(&grid),
                &MapOptions::default(),
            )
            .expect("a map")
        })
    });
    g.finish();
}

fn bench(c: &mut Bench) {
    let model = PostureModel::from_rig(&RigConfig::default()).expect("the default rig");
    let mut g = c.benchmark_group("plan_14_of_2000");
    for criterion in [Criterion::Yaw, Criterion::A, Criterion::D] {
        let req = PlanRequest {
            criterion,
            tilt_levels: 10,
            azimuths: 200,
            ..PlanRequest::new(2f64.to_radians(), 14)
        };
        assert_eq!(req.candidate_set().len(), 2000);
        g.bench_function(criterion.name(), |b| {
            b.iter(|| plan(black_box(&model), black_box(&req)).expect("a plan"))
        });
    }
    g.finish();
}

criterion_group!(benches, bench, bench_map);
criterion_main!(benches);
