//! One monitor update (reading → status and R_HT), the target: under 100 ns;
//! the same with the accelerometer; the readings stream of `wmps compensate`.
//!
//! `cargo bench --bench compensation`

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use wmps::compensation::{
    Compensator, CompensatorOptions, Filter, HeadingGauge, Monitor, MonitorSettings, ReferenceState,
};
use wmps::frames::{Rotation, H, I, T};
use wmps::sensors::{Inclinometer, TiltSensorModel, ARCSEC};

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
    // The readings stream of `wmps compensate`: 1000 rows, into a reused buffer.
    if let Ok(comp) = Compensator::new(r_ti, None, reference, CompensatorOptions::default()) {
        let settings = MonitorSettings {
            filter: Filter::default(),
            ..Default::default()
        };
        if let Ok(monitor) = Monitor::new(comp, settings) {
            let mut csv = String::from("time,alpha,beta\n");
            for k in 0..1000 {
                let r = if k % 100 == 7 {
                    "NaN,0".to_string()
                } else {
                    format!("{:?},{:?}", new.alpha, new.beta)
                };
                csv.push_str(&format!("{:?},{r}\n", k as f64 * 0.1));
            }
            let mut out = Vec::with_capacity(1 << 20);
            c.bench_function("stream/1000-rows", |b| {
                b.iter(|| {
                    let mut m = monitor.clone();
                    out.clear();
                    black_box(wmps::io::compensate_stream(&mut m, csv.as_bytes(), &mut out).is_ok())
                })
            });
        }
    }
    // The same update with the accelerometer (the generic path, monomorphised).
    {
        use wmps::sensors::{Accelerometer, AccelerometerReading};
        let acc = Accelerometer::default();
        let old: AccelerometerReading = acc.predict(&(r_ti * r_ht)).unwrap_or_default();
        let new: AccelerometerReading = acc
            .predict(&(r_ti * r_ht * Rotation::<H, H>::rx(30.0 * ARCSEC)))
            .unwrap_or_default();
        let reference = ReferenceState {
            rotation: r_ht,
            reading: old,
            translation: None,
        };
        for (name, filter) in [
            ("update/eq15/none/accelerometer", Filter::None),
            (
                "update/eq15/median-lowpass/accelerometer",
                Filter::default(),
            ),
        ] {
            let options = CompensatorOptions::with_sensor(acc);
            let Ok(comp) = Compensator::with_sensor(r_ti, None, reference, options) else {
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
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
