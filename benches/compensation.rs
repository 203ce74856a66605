//! One monitor update (reading → status and R_HT), the target: under 100 ns.
//!
//! `cargo bench --bench compensation`

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use wmps::compensation::{
    Compensator, CompensatorOptions, Filter, HeadingGauge, Monitor, MonitorSettings, ReferenceState,
};
use wmps::frames::{Rotation, H, I, T};
use wmps::sensors::{Inclinometer, TiltSensor, ARCSEC};

fn bench(c: &mut Criterion) {
    let r_ti: Rotation<T, I> = Rotation::from_euler_zyx(0.0021, -0.0013, 1.2);
    let r_ht: Rotation<H, T> = Rotation::from_euler_zyx(0.003, 0.001, -0.4);
    let inc = Inclinometer::default();
    let old = inc.predict(&(r_ti * r_ht)).unwrap_or_default();
    let new = inc
        .predict(&(r_ti * r_ht * Rotation::<H, H>::rx(30.0 * ARCSEC)))
        .unwrap_or_default();
    let reference = ReferenceState {
        rotation: r_ht,
        reading: old,
        translation: None,
    };
    for (name, gauge, filter) in [
        (
            "update/eq15/median-lowpass",
            HeadingGauge::SameHeading,
            Filter::default(),
        ),
        ("update/eq15/none", HeadingGauge::SameHeading, Filter::None),
        (
            "update/no-twist/median-lowpass",
            HeadingGauge::NoTwist,
            Filter::default(),
        ),
    ] {
        let options = CompensatorOptions {
            gauge,
            ..Default::default()
        };
        let Ok(comp) = Compensator::new(r_ti, None, reference, options) else {
            return;
        };
        let settings = MonitorSettings {
            filter,
            ..Default::default()
        };
        let Ok(mut monitor) = Monitor::new(comp, settings) else {
            return;
        };
        let mut t = 0.0;
        c.bench_function(name, |b| {
            b.iter(|| {
                t += 0.1;
                black_box(monitor.update(black_box(t), black_box(&new)))
            })
        });
    }
    if let Ok(comp) = Compensator::new(r_ti, None, reference, CompensatorOptions::default()) {
        c.bench_function("compensate/eq15", |b| {
            b.iter(|| black_box(comp.compensate(black_box(&new))))
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
