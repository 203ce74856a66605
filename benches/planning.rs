//! Posture planning (issue 14): N = 14 postures from 2,000 candidates (10 tilts × 200
//! azimuths up to 2°), for each criterion: the candidates' information, the convex
//! design (Clarabel's SOCP for yaw and A, the multiplicative algorithm for D), the
//! efficient rounding and the exchange polish.
//!
//! `cargo bench --bench planning -- --warm-up-time 1 --measurement-time 3` (target:
//! ≤ 50 ms for the yaw plan).

use criterion::{criterion_group, criterion_main, Criterion as Bench};
use std::hint::black_box;
use wmps::planning::{plan, Criterion, PlanRequest, PostureModel};
use wmps::sim::RigConfig;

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

criterion_group!(benches, bench);
criterion_main!(benches);
