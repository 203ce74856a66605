//! One tracker update: 3 reference receivers, 2 fans, a tilt reading (issue 12's target
//! ≤ 5 µs). `cargo bench --bench tracking -- --warm-up-time 1 --measurement-time 3`.

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use wmps::frames::{Point, Pose, Rotation, H, T};
use wmps::nalgebra::{Matrix3, Matrix6, Vector3};
use wmps::sensors::{FanTransmitter, Inclinometer, ARCSEC};
use wmps::sim::stand::{DriftingStand, StandScenario};
use wmps::tracking::*;

fn setup() -> (
    Tracker<FanTransmitter, Inclinometer>,
    Vec<Epoch<wmps::sensors::TiltReading>>,
) {
    let deg = std::f64::consts::PI / 180.0;
    let r_th: Rotation<T, H> = Rotation::from_euler_zyx(0.3 * deg, -0.2 * deg, 40.0 * deg);
    let r_ht = r_th.inverse();
    let truth = Pose::new(r_ht, -(r_ht.transform(&Vector3::new(0.2, -0.1, 0.0))));
    let refs: Vec<ReferenceReceiver> = [
        ("R1", [5.0, 1.0, 0.8]),
        ("R2", [-2.0, 6.0, -0.5]),
        ("R3", [-4.0, -5.0, 1.2]),
    ]
    .iter()
    .map(|(id, p)| {
        ReferenceReceiver::new(
            *id,
            Point::new(p[0], p[1], p[2]),
            Matrix3::identity() * 1e-10,
        )
    })
    .collect();
    let motion = StandMotion::from_drift(60.0 * ARCSEC, 60.0 * ARCSEC, 200e-6, 3600.0);
    let r_ts = Rotation::from_euler_zyx(0.4 * deg, -0.7 * deg, 12.0 * deg);
    let sc = StandScenario::new(
        FanTransmitter::typical(),
        Inclinometer::default(),
        r_ts,
        refs.clone(),
        truth,
        motion,
        50.0,
    );
    let mut stand = DriftingStand::new(sc, 1).unwrap();
    let epochs = (0..1000).map(|_| stand.next_epoch().unwrap().0).collect();
    let tracker = Tracker::new(
        FanTransmitter::typical(),
        Inclinometer::default(),
        TiltCalibration::new(r_ts, Matrix3::zeros()),
        InitialPose::new(truth, Matrix6::identity() * 1e-11, 0.0),
        refs,
        motion,
        TrackerOptions::default(),
    )
    .unwrap();
    (tracker, epochs)
}

fn bench(c: &mut Criterion) {
    let (tracker, epochs) = setup();
    c.bench_function("tracker update (3 references, 2 fans, tilt)", |b| {
        // Epochs cycle through 1000 consecutive revolutions at 50 Hz; a fresh tracker
        // whenever the cycle restarts (the clone is outside the measured update only
        // once per 1000).
        let mut t = tracker.clone();
        let mut i = 0;
        b.iter(|| {
            if i == epochs.len() {
                i = 0;
                t = tracker.clone();
            }
            let out = t.update(black_box(&epochs[i]));
            i += 1;
            black_box(out)
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
