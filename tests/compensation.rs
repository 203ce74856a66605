//! Compensation, monitor, network and persistence through the public API.

use approx::assert_relative_eq;
use nalgebra::{Matrix3, Vector3};
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use wmps::compensation::*;
use wmps::frames::{Point, Rotation, H, I, T};
use wmps::sensors::{Inclinometer, TiltReading, TiltSensorModel, ARCSEC};

fn inc() -> Inclinometer {
    Inclinometer::default()
}

fn reading(r_ti: &Rotation<T, I>, r_ht: &Rotation<H, T>) -> TiltReading {
    inc().predict(&(*r_ti * *r_ht)).unwrap()
}

fn compensator(r_ti: Rotation<T, I>, r_ht: Rotation<H, T>, gauge: HeadingGauge) -> Compensator {
    let reference = ReferenceState {
        rotation: r_ht,
        reading: reading(&r_ti, &r_ht),
        translation: None,
    };
    let options = CompensatorOptions {
        gauge,
        ..Default::default()
    };
    Compensator::new(r_ti, None, reference, options).unwrap()
}

/// The body turns by `q` in H: `R_TH,new = q · R_TH,old`, i.e. `R_HT,new = R_HT,old · qᵀ`.
fn moved(r_ht: &Rotation<H, T>, q: &Rotation<H, H>) -> Rotation<H, T> {
    *r_ht * q.inverse()
}

const GAUGES: [HeadingGauge; 2] = [HeadingGauge::SameHeading, HeadingGauge::NoTwist];

proptest! {
    /// Noise-free: the tilt the sensor sees, u_T = R_HT e_z, is compensated to 1e-9 rad,
    /// whatever the heading does (the motion includes a turn about the vertical).
    #[test]
    fn noise_free_tilt_is_exact(
        ti in (-0.02f64..0.02, -0.02f64..0.02, -3.1f64..3.1),
        ht in (-0.02f64..0.02, -0.02f64..0.02, -3.1f64..3.1),
        axis in (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0),
        angle in 0.0f64..0.02,
        turn in -0.5f64..0.5,
    ) {
        let r_ti: Rotation<T, I> = Rotation::from_euler_zyx(ti.0, ti.1, ti.2);
        let r_ht: Rotation<H, T> = Rotation::from_euler_zyx(ht.0, ht.1, ht.2);
        let q = Rotation::<H, H>::rz(turn)
            * Rotation::<H, H>::from_axis_angle(&Vector3::new(axis.0, axis.1, axis.2), angle);
        let truth = moved(&r_ht, &q);
        for gauge in GAUGES {
            let c = compensator(r_ti, r_ht, gauge);
            let out = c.compensate(&reading(&r_ti, &truth)).unwrap();
            let u = out.rotation.z_image();
            let u_true = truth.z_image();
            prop_assert!(u.cross(&u_true).norm() < 1e-9, "{gauge:?}: {}", u.cross(&u_true).norm());
            // The tilt change is the angle between the up vectors in I.
            let d = r_ht.z_image().cross(&u_true).norm().atan2(r_ht.z_image().dot(&u_true));
            prop_assert!((out.tilt_change - d).abs() < 1e-9);
            prop_assert_eq!(out.heading, HeadingStatus::NotObserved { gauge });
            // A proper rotation.
            let m = out.rotation.matrix();
            prop_assert!((m.transpose() * m - Matrix3::identity()).abs().max() < 1e-14);
        }
    }

    /// The no-twist gauge reproduces the whole R_HT (and, with a pivot, t_HT) when the
    /// stand tilts about a horizontal hinge: no turn about the vertical.
    #[test]
    fn no_twist_is_exact_for_a_hinge(
        ti in (-0.02f64..0.02, -0.02f64..0.02, -3.1f64..3.1),
        ht in (-0.02f64..0.02, -0.02f64..0.02, -3.1f64..3.1),
        azimuth in -3.1f64..3.1,
        angle in -0.02f64..0.02,
        pivot in (-0.1f64..0.1, -0.1f64..0.1, -0.5f64..-0.1),
    ) {
        let r_ti: Rotation<T, I> = Rotation::from_euler_zyx(ti.0, ti.1, ti.2);
        let r_ht: Rotation<H, T> = Rotation::from_euler_zyx(ht.0, ht.1, ht.2);
        let t_old = Vector3::new(0.3, -0.2, 0.1);
        let c_h = Vector3::new(pivot.0, pivot.1, pivot.2);
        let hinge = Vector3::new(azimuth.cos(), azimuth.sin(), 0.0);
        let q = Rotation::<H, H>::from_axis_angle(&hinge, angle);
        let truth = moved(&r_ht, &q);
        // The origin of T moves about the pivot: o ↦ c + q (o − c).
        let o_old = -(r_ht.matrix().transpose() * t_old);
        let o_new = c_h + q.matrix() * (o_old - c_h);
        let t_new = -(truth.matrix() * o_new);
        let reference = ReferenceState { rotation: r_ht, reading: reading(&r_ti, &r_ht), translation: Some(t_old) };
        let options = CompensatorOptions {
            gauge: HeadingGauge::NoTwist,
            pivot: Some(Point::from_nalgebra(c_h)),
            ..Default::default()
        };
        let c = Compensator::new(r_ti, None, reference, options).unwrap();
        let out = c.compensate(&reading(&r_ti, &truth)).unwrap();
        prop_assert!(out.rotation.angle_to(&truth) < 1e-9);
        prop_assert!((out.translation.unwrap() - t_new).norm() < 1e-9);
    }
}

/// For a 0.5° tilt about a horizontal hinge, the two gauges agree on the tilt and differ
/// in heading by a second-order amount (0.2–2.3″ over these geometries, the figure
/// quoted in the docs of `HeadingGauge`); no-twist is the exact one for a hinge.
#[test]
fn same_heading_gauge_differs_from_no_twist_only_in_heading_and_little() {
    let geometries = [
        ((0.0, 0.0, 0.7), (0.0, 0.0, -1.3)),
        ((0.004, -0.003, 0.7), (0.0, 0.0, -1.3)),
        ((0.004, -0.003, 0.7), (0.006, 0.002, -1.3)),
        ((0.02, 0.01, 0.7), (0.0, 0.0, -1.3)),
    ];
    let q = Rotation::<H, H>::from_axis_angle(&Vector3::new(1.0, 1.0, 0.0), 0.5f64.to_radians());
    let mut diffs = Vec::new();
    for (ti, ht) in geometries {
        let r_ti: Rotation<T, I> = Rotation::from_euler_zyx(ti.0, ti.1, ti.2);
        let r_ht: Rotation<H, T> = Rotation::from_euler_zyx(ht.0, ht.1, ht.2);
        let truth = moved(&r_ht, &q);
        let a = compensator(r_ti, r_ht, HeadingGauge::SameHeading)
            .compensate(&reading(&r_ti, &truth))
            .unwrap();
        let b = compensator(r_ti, r_ht, HeadingGauge::NoTwist)
            .compensate(&reading(&r_ti, &truth))
            .unwrap();
        assert!(b.rotation.angle_to(&truth) < 1e-12);
        assert!(a.rotation.z_image().cross(&b.rotation.z_image()).norm() < 1e-12);
        diffs.push(a.rotation.angle_to(&b.rotation) / ARCSEC);
    }
    let (lo, hi) = diffs
        .iter()
        .fold((f64::MAX, 0.0f64), |(l, h), d| (l.min(*d), h.max(*d)));
    assert!(lo > 0.2 && hi < 2.3, "{diffs:?}″");
}

#[test]
fn no_change_leaves_r_ht_unchanged() {
    let r_ti: Rotation<T, I> = Rotation::from_euler_zyx(0.01, 0.004, 2.0);
    let r_ht: Rotation<H, T> = Rotation::from_euler_zyx(-0.003, 0.008, 0.3);
    for gauge in GAUGES {
        let c = compensator(r_ti, r_ht, gauge);
        let out = c.compensate(&c.reference().reading).unwrap();
        assert!(out.rotation.angle_to(&r_ht) < 1e-15, "{gauge:?}");
        assert_eq!(out.tilt_change, 0.0);
        let mut m = Monitor::new(c, MonitorSettings::default()).unwrap();
        let u = m.update(1.0, &m.compensator().reference().reading.clone());
        assert_eq!(u.status, Status::Stable);
        assert_eq!(u.rotation, Some(r_ht)); // exactly R_HT,old
    }
}

fn tilted_reading(r_ti: &Rotation<T, I>, r_ht: &Rotation<H, T>, arcsec: f64) -> TiltReading {
    let q = Rotation::<H, H>::from_axis_angle(&Vector3::new(0.6, 0.8, 0.0), arcsec * ARCSEC);
    reading(r_ti, &moved(r_ht, &q))
}

#[test]
fn thresholds_switch_status_where_they_say() {
    let r_ti: Rotation<T, I> = Rotation::from_euler_zyx(0.001, 0.002, 0.3);
    let r_ht: Rotation<H, T> = Rotation::from_euler_zyx(0.002, -0.001, 1.0);
    let settings = MonitorSettings {
        stable_threshold: Some(10.0 * ARCSEC),
        recalibrate_limit: Some(100.0 * ARCSEC),
        filter: Filter::None,
        ..Default::default()
    };
    let mut m = Monitor::new(compensator(r_ti, r_ht, HeadingGauge::SameHeading), settings).unwrap();
    assert_eq!(m.thresholds().stable_basis, ThresholdBasis::Given);
    let cases = [
        (0.0, Status::Stable),
        (9.99, Status::Stable),
        (10.01, Status::Compensated),
        (50.0, Status::Compensated),
        (99.99, Status::Compensated),
        (100.01, Status::Recalibrate),
        (3600.0, Status::Recalibrate),
    ];
    for (k, (arcsec, want)) in cases.iter().enumerate() {
        let u = m.update(k as f64 * 0.1, &tilted_reading(&r_ti, &r_ht, *arcsec));
        assert_eq!(u.status, *want, "{arcsec}″");
        assert_relative_eq!(u.tilt_change.unwrap() / ARCSEC, arcsec, epsilon = 1e-6);
        let r = u.rotation.unwrap();
        if *want == Status::Stable {
            assert_eq!(r, r_ht);
        } else {
            assert!(r.angle_to(&r_ht) > 9.0 * ARCSEC);
        }
    }
}

#[test]
fn derived_thresholds_follow_the_noise_and_the_calibration() {
    let r_ti: Rotation<T, I> = Rotation::identity();
    let r_ht: Rotation<H, T> = Rotation::identity();
    let c = compensator(r_ti, r_ht, HeadingGauge::SameHeading);
    let m = Monitor::new(c.clone(), MonitorSettings::default()).unwrap();
    let th = *m.thresholds();
    // 2″ per axis, single reference reading: s = 2√2″, threshold = s √(−2 ln 1e-3).
    let s = 2.0 * 2f64.sqrt() * ARCSEC;
    assert_relative_eq!(th.stable, s * (-2.0 * 1e-3f64.ln()).sqrt(), epsilon = 1e-15);
    assert!(matches!(th.stable_basis, ThresholdBasis::FalseAlarm { .. }));
    assert_eq!(th.limit, DEFAULT_MAX_LIMIT);
    assert_eq!(th.limit_basis, ThresholdBasis::Cap);
    // With a covariance: σ_yaw = 200″ dominates; the limit is 2″ / 200″ rad (0.57°).
    let cov = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 200.0f64.powi(2))) * ARCSEC * ARCSEC;
    let reference = *c.reference();
    let c2 = Compensator::new(r_ti, Some(cov), reference, CompensatorOptions::default()).unwrap();
    let m2 = Monitor::new(c2.clone(), MonitorSettings::default()).unwrap();
    assert_relative_eq!(m2.thresholds().limit, 2.0 / 200.0, epsilon = 1e-12);
    assert!(matches!(
        m2.thresholds().limit_basis,
        ThresholdBasis::CalibrationError { .. }
    ));
    // The compensation error from R_TI at the limit is about the allowed 2″.
    let at_limit = tilted_reading(&r_ti, &r_ht, m2.thresholds().limit / ARCSEC);
    let u = c2.tilt_uncertainty(&at_limit).unwrap();
    let cal = u.from_calibration.unwrap();
    assert!(cal > 1.0 * ARCSEC && cal < 2.0 * ARCSEC, "{}", cal / ARCSEC);
    // Two readings of 2″ per axis: 2√2″.
    assert_relative_eq!(
        u.from_readings,
        2.0 * 2f64.sqrt() * ARCSEC,
        epsilon = 0.01 * ARCSEC
    );
    // And it grows with the tilt change.
    let small = c2
        .tilt_uncertainty(&tilted_reading(&r_ti, &r_ht, 30.0))
        .unwrap();
    assert!(small.from_calibration.unwrap() < cal / 50.0);
    // Bad settings are errors.
    for s in [
        MonitorSettings {
            false_alarm_rate: 0.0,
            ..Default::default()
        },
        MonitorSettings {
            stable_threshold: Some(-1.0),
            ..Default::default()
        },
        MonitorSettings {
            stable_threshold: Some(0.1),
            recalibrate_limit: Some(0.01),
            ..Default::default()
        },
        MonitorSettings {
            filter: Filter::Median { window: 4 },
            ..Default::default()
        },
        MonitorSettings {
            max_gap: f64::NAN,
            ..Default::default()
        },
    ] {
        assert!(Monitor::new(c.clone(), s).is_err(), "{s:?}");
    }
}

/// A slowly drifting tilt with noise, as a sequence of (time, reading).
fn stream(
    r_ti: &Rotation<T, I>,
    r_ht: &Rotation<H, T>,
    n: usize,
    seed: u64,
) -> Vec<(f64, TiltReading)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let noise = Normal::new(0.0, 2.0 * ARCSEC).unwrap();
    (0..n)
        .map(|k| {
            let mut r = tilted_reading(r_ti, r_ht, 0.5 * k as f64);
            r.alpha += noise.sample(&mut rng);
            r.beta += noise.sample(&mut rng);
            (0.1 * k as f64, r)
        })
        .collect()
}

#[test]
fn faults_do_not_corrupt_the_state() {
    let r_ti: Rotation<T, I> = Rotation::from_euler_zyx(0.001, 0.002, 0.3);
    let r_ht: Rotation<H, T> = Rotation::from_euler_zyx(0.002, -0.001, 1.0);
    let good = stream(&r_ti, &r_ht, 60, 7);
    for filter in [
        Filter::None,
        Filter::default(),
        Filter::Median { window: 5 },
        Filter::LowPass { time_constant: 0.5 },
    ] {
        let settings = MonitorSettings {
            filter,
            max_gap: 1.0,
            ..Default::default()
        };
        let mut clean =
            Monitor::new(compensator(r_ti, r_ht, HeadingGauge::SameHeading), settings).unwrap();
        let mut dirty = clean.clone();
        for (k, (t, r)) in good.iter().enumerate() {
            if k % 7 == 3 {
                let prev = good[k - 1].0;
                let bad = [
                    (*t, TiltReading::new(f64::NAN, 0.0)),
                    (*t, TiltReading::new(0.0, f64::INFINITY)),
                    (*t, TiltReading::new(0.5, 0.0)), // out of range (±10°)
                    (prev - 0.05, *r),                // time backwards
                    (prev, *r),                       // repeated time of the previous reading
                    (f64::NAN, *r),
                ];
                for (bt, br) in bad {
                    let u = dirty.update(bt, &br);
                    assert_eq!(u.status, Status::Fault, "{bt} {br:?}");
                    assert!(u.rotation.is_none() && u.fault.is_some());
                }
            }
            let a = clean.update(*t, r);
            let b = dirty.update(*t, r);
            assert_eq!(a, b, "{filter:?}, reading {k}");
            assert_ne!(a.status, Status::Fault);
        }
        assert_eq!(clean, dirty);
    }
}

#[test]
fn a_gap_restarts_the_filter_and_the_reading_is_used() {
    let r_ti: Rotation<T, I> = Rotation::identity();
    let r_ht: Rotation<H, T> = Rotation::identity();
    let settings = MonitorSettings {
        filter: Filter::Median { window: 5 },
        max_gap: 1.0,
        ..Default::default()
    };
    let mut m = Monitor::new(compensator(r_ti, r_ht, HeadingGauge::SameHeading), settings).unwrap();
    let level = TiltReading::new(0.0, 0.0);
    for k in 0..5 {
        let u = m.update(k as f64 * 0.1, &level);
        assert_eq!(u.status, Status::Stable);
        assert!(!u.filter_restarted);
    }
    // The restarted filter has no memory of the level readings: the first reading after
    // the gap is seen at once (a median of one sample), and it is used.
    let tilted = tilted_reading(&r_ti, &r_ht, 300.0);
    let u = m.update(10.0, &tilted);
    assert!(u.filter_restarted);
    assert_eq!(u.status, Status::Compensated);
    assert_relative_eq!(u.tilt_change.unwrap() / ARCSEC, 300.0, epsilon = 1e-6);
    let u = m.update(10.1, &tilted);
    assert!(!u.filter_restarted);
    assert_eq!(u.status, Status::Compensated);
}

#[test]
fn a_slow_stream_is_compensated_reading_by_reading() {
    // one reading a minute (far beyond max_gap): every reading is used
    let r_ti: Rotation<T, I> = Rotation::from_euler_zyx(0.001, 0.002, 0.3);
    let r_ht: Rotation<H, T> = Rotation::identity();
    let mut m = Monitor::new(
        compensator(r_ti, r_ht, HeadingGauge::SameHeading),
        MonitorSettings::default(),
    )
    .unwrap();
    for k in 0..10 {
        let u = m.update(60.0 * k as f64, &tilted_reading(&r_ti, &r_ht, 100.0));
        assert_eq!(u.status, Status::Compensated, "reading {k}");
    }
}

#[test]
fn the_filter_rejects_a_spike() {
    let r_ti: Rotation<T, I> = Rotation::from_euler_zyx(0.001, 0.002, 0.3);
    let r_ht: Rotation<H, T> = Rotation::from_euler_zyx(0.002, -0.001, 1.0);
    let base = tilted_reading(&r_ti, &r_ht, 40.0);
    let spike = TiltReading::new(base.alpha + 0.02, base.beta - 0.02); // ≈ 5800″
    let run = |filter: Filter, with_spike: bool| {
        let settings = MonitorSettings {
            filter,
            ..Default::default()
        };
        let mut m =
            Monitor::new(compensator(r_ti, r_ht, HeadingGauge::SameHeading), settings).unwrap();
        (0..30)
            .map(|k| {
                let r = if with_spike && k == 15 { spike } else { base };
                m.update(k as f64 * 0.1, &r)
            })
            .collect::<Vec<_>>()
    };
    for filter in [Filter::Median { window: 5 }, Filter::default()] {
        let a = run(filter, false);
        let b = run(filter, true);
        assert_eq!(a, b, "{filter:?}: the spike moved the output");
        assert!(b.iter().all(|u| u.status == Status::Compensated));
    }
    // Without a median the spike passes through (no filter: judged a recalibration) or
    // drags the output (the low-pass alone, by g ≈ 10 % of ≈ 5800″).
    assert_eq!(run(Filter::None, true)[15].status, Status::Recalibrate);
    let lp = Filter::LowPass { time_constant: 1.0 };
    let (a, b) = (run(lp, false), run(lp, true));
    let drag = b[15].tilt_change.unwrap() - a[15].tilt_change.unwrap();
    assert!(drag > 100.0 * ARCSEC, "{}", drag / ARCSEC);
    // Parsing of the command line's --filter.
    assert_eq!(
        "median".parse::<Filter>().unwrap(),
        Filter::Median { window: 5 }
    );
    assert_eq!(
        "median-lowpass:7:2.5".parse::<Filter>().unwrap(),
        Filter::MedianLowPass {
            window: 7,
            time_constant: 2.5
        }
    );
    assert_eq!(
        "lowpass:0.5".parse::<Filter>().unwrap(),
        Filter::LowPass { time_constant: 0.5 }
    );
    for bad in ["kalman", "median:x", "lowpass:-1", "median:2", "none:3", ""] {
        assert!(bad.parse::<Filter>().is_err(), "{bad}");
    }
    for f in [
        Filter::None,
        Filter::default(),
        Filter::LowPass {
            time_constant: 0.25,
        },
    ] {
        assert_eq!(f.to_string().parse::<Filter>().unwrap(), f);
    }
}

#[test]
fn the_lowpass_averages_noise() {
    let r_ti: Rotation<T, I> = Rotation::identity();
    let r_ht: Rotation<H, T> = Rotation::identity();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let noise = Normal::new(0.0, 2.0 * ARCSEC).unwrap();
    let settings = MonitorSettings {
        filter: Filter::LowPass { time_constant: 1.0 },
        ..Default::default()
    };
    let mut m = Monitor::new(compensator(r_ti, r_ht, HeadingGauge::SameHeading), settings).unwrap();
    let mut sq = 0.0;
    let n = 4000;
    for k in 0..n {
        let r = TiltReading::new(noise.sample(&mut rng), noise.sample(&mut rng));
        let u = m.update(k as f64 * 0.1, &r);
        if k > 100 {
            sq += u.filtered.unwrap().alpha.powi(2);
        }
    }
    let sigma = (sq / (n - 101) as f64).sqrt();
    // A first-order low-pass of gain g = 1 − e^(−Δt/τ) passes g / (2 − g) of white
    // noise's variance: σ = 2″ · 0.2235. The output is correlated over ≈ 2/g samples,
    // so 3900 samples estimate σ to ≈ 5 %; 15 % is 3σ.
    let g = 1.0 - (-0.1f64 / 1.0).exp();
    let expected = 2.0 * ARCSEC * (g / (2.0 - g)).sqrt();
    assert!(
        (sigma / expected - 1.0).abs() < 0.15,
        "{}″ vs {}″",
        sigma / ARCSEC,
        expected / ARCSEC
    );
}

/// The seeded false-alarm rate of the derived stable threshold matches its p_fa
/// within a binomial tolerance (4σ).
#[test]
fn false_alarm_rate_matches_its_statement() {
    let r_ti: Rotation<T, I> = Rotation::from_euler_zyx(0.001, -0.002, 0.4);
    let r_ht: Rotation<H, T> = Rotation::from_euler_zyx(0.003, 0.002, -0.7);
    let truth = reading(&r_ti, &r_ht);
    let mut rng = ChaCha8Rng::seed_from_u64(2017);
    let noise = Normal::new(0.0, 2.0 * ARCSEC).unwrap();
    let check = |alarms: usize, n: usize, p: f64| {
        let mean = n as f64 * p;
        let sd = (n as f64 * p * (1.0 - p)).sqrt();
        eprintln!("inclinometer false alarms: {alarms} in {n} at a stated rate {p} (expected {mean:.0} ± {sd:.1})");
        assert!(
            (alarms as f64 - mean).abs() < 4.0 * sd,
            "{alarms} alarms in {n}, expected {mean} ± {sd}"
        );
    };
    // (a) an exact (averaged) reference, σ_ref = 0: one monitor, many readings.
    let p = 1e-3;
    let reference = ReferenceState {
        rotation: r_ht,
        reading: truth,
        translation: None,
    };
    let options = CompensatorOptions {
        reference_sigma: Some(0.0),
        ..Default::default()
    };
    let c = Compensator::new(r_ti, None, reference, options).unwrap();
    let settings = MonitorSettings {
        filter: Filter::None,
        false_alarm_rate: p,
        ..Default::default()
    };
    let mut m = Monitor::new(c, settings).unwrap();
    let n = 200_000;
    let mut alarms = 0;
    for k in 0..n {
        let r = TiltReading::new(
            truth.alpha + noise.sample(&mut rng),
            truth.beta + noise.sample(&mut rng),
        );
        if m.update(k as f64 * 0.01, &r).status != Status::Stable {
            alarms += 1;
        }
    }
    check(alarms, n, p);
    // (b) a single noisy reference reading (the default σ_ref = σ): a new reference in
    // each trial.
    let p = 1e-2;
    let n = 20_000;
    let mut alarms = 0;
    for _ in 0..n {
        let old = TiltReading::new(
            truth.alpha + noise.sample(&mut rng),
            truth.beta + noise.sample(&mut rng),
        );
        let reference = ReferenceState {
            rotation: r_ht,
            reading: old,
            translation: None,
        };
        let c = Compensator::new(r_ti, None, reference, CompensatorOptions::default()).unwrap();
        let settings = MonitorSettings {
            filter: Filter::None,
            false_alarm_rate: p,
            ..Default::default()
        };
        let mut m = Monitor::new(c, settings).unwrap();
        let r = TiltReading::new(
            truth.alpha + noise.sample(&mut rng),
            truth.beta + noise.sample(&mut rng),
        );
        if m.update(0.0, &r).status != Status::Stable {
            alarms += 1;
        }
    }
    check(alarms, n, p);
}

#[test]
fn network_routes_readings_to_each_transmitter() {
    let mut net: Network = Network::new();
    let r_ti: Rotation<T, I> = Rotation::from_euler_zyx(0.001, 0.002, 0.3);
    let poses: Vec<Rotation<H, T>> = (0..4)
        .map(|k| Rotation::from_euler_zyx(0.001 * k as f64, 0.0, k as f64))
        .collect();
    for (k, p) in poses.iter().enumerate() {
        let settings = MonitorSettings {
            filter: Filter::None,
            ..Default::default()
        };
        net.insert(
            format!("T{}", k + 1),
            Monitor::new(compensator(r_ti, *p, HeadingGauge::NoTwist), settings).unwrap(),
        );
    }
    assert_eq!(net.len(), 4);
    for (k, p) in poses.iter().enumerate() {
        let id = format!("T{}", k + 1);
        let r = if k == 2 {
            tilted_reading(&r_ti, p, 30.0)
        } else {
            reading(&r_ti, p)
        };
        let u = net.update(id.as_str(), 0.0, &r).unwrap();
        assert_eq!(
            u.status,
            if k == 2 {
                Status::Compensated
            } else {
                Status::Stable
            }
        );
    }
    // Each monitor keeps its own time.
    assert_eq!(
        net.update("T1", 0.0, &reading(&r_ti, &poses[0]))
            .unwrap()
            .status,
        Status::Fault
    );
    assert_eq!(net.get("T2").unwrap().last_time(), Some(0.0));
    let e = net
        .update("T5", 1.0, &reading(&r_ti, &poses[0]))
        .unwrap_err();
    assert_eq!(e.to_string(), "network: no transmitter \"T5\"");
    assert_eq!(
        net.iter().map(|(k, _)| k.clone()).collect::<Vec<_>>(),
        ["T1", "T2", "T3", "T4"]
    );
}

#[test]
fn persistence_round_trip_is_exact_and_errors_are_clear() {
    let mut metadata = std::collections::BTreeMap::new();
    metadata.insert("backend".to_string(), "optimal".to_string());
    metadata.insert("serial".to_string(), "TX-0042".to_string());
    let cov = Matrix3::new(
        1.1e-11, 2e-13, -3e-13, 2e-13, 0.7e-11, 1e-14, -3e-13, 1e-14, 2.3e-8,
    );
    let cal = StoredCalibration {
        rotation: Rotation::from_euler_zyx(0.0012345678901234, -0.003, 1.23456789),
        covariance: Some(cov),
        metadata,
    };
    let json = cal.to_json();
    assert_eq!(StoredCalibration::from_json(&json).unwrap(), cal);
    let none = StoredCalibration {
        covariance: None,
        ..cal.clone()
    };
    assert_eq!(StoredCalibration::from_json(&none.to_json()).unwrap(), none);
    let reference = ReferenceState {
        rotation: Rotation::from_euler_zyx(0.1, 0.2, 0.3),
        reading: TiltReading::new(1.0e-4 / 3.0, -2.0e-4 / 7.0),
        translation: Some(Vector3::new(0.1 + 0.2, -1.0 / 3.0, 2.0)),
    };
    let rj = reference.to_json();
    assert_eq!(ReferenceState::from_json(&rj).unwrap(), reference);

    let v2 = json.replace("\"version\": 1", "\"version\": 2");
    let e = StoredCalibration::from_json(&v2).unwrap_err();
    assert_eq!(
        e,
        PersistError::Version {
            kind: "calibration",
            found: 2,
            supported: 1
        }
    );
    assert!(e.to_string().contains("version 2 is not supported"));
    let damaged = &json[..json.len() / 2];
    let e = StoredCalibration::from_json(damaged).unwrap_err();
    assert!(matches!(e, PersistError::Syntax { .. }), "{e}");
    assert!(e.to_string().contains("damaged"));
    let e = StoredCalibration::from_json(&rj).unwrap_err();
    assert!(matches!(e, PersistError::Kind { .. }), "{e}");
    let e = StoredCalibration::from_json("{\"rotation\": 1}").unwrap_err();
    assert!(matches!(e, PersistError::NoVersion { .. }), "{e}");
    let e = ReferenceState::from_json(&rj.replace("\"inclinometer\"", "\"inclino\"")).unwrap_err();
    assert_eq!(e.to_string(), "reference file: inclinometer: missing");
    let mut v: serde_json::Value = serde_json::from_str(&json).unwrap();
    v["rotation"][2][2] = serde_json::json!(1.5);
    let e = StoredCalibration::from_json(&v.to_string()).unwrap_err();
    assert!(
        e.to_string().starts_with("calibration file: rotation: "),
        "{e}"
    );
    assert!(e.to_string().contains("not a rotation"), "{e}");
}

#[test]
fn compensator_refuses_bad_inputs() {
    let r_ti: Rotation<T, I> = Rotation::identity();
    let r_ht: Rotation<H, T> = Rotation::identity();
    let good = ReferenceState {
        rotation: r_ht,
        reading: TiltReading::new(0.0, 0.0),
        translation: None,
    };
    let bad_reading = ReferenceState {
        reading: TiltReading::new(f64::NAN, 0.0),
        ..good
    };
    assert!(Compensator::new(r_ti, None, bad_reading, Default::default()).is_err());
    let nan_cov = Matrix3::from_element(f64::NAN);
    assert!(Compensator::new(r_ti, Some(nan_cov), good, Default::default()).is_err());
    let neg = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, 1.0));
    assert!(Compensator::new(r_ti, Some(neg), good, Default::default()).is_err());
    let pivot = CompensatorOptions {
        pivot: Some(Point::new(0.0, 0.0, -0.3)),
        ..Default::default()
    };
    let e = Compensator::new(r_ti, None, good, pivot).unwrap_err();
    assert!(e.to_string().starts_with("pivot:"), "{e}");
    let c = Compensator::new(r_ti, None, good, Default::default()).unwrap();
    assert!(c.compensate(&TiltReading::new(0.0, 1.0)).is_err());
    assert!(c.compensate(&TiltReading::new(f64::NAN, 0.0)).is_err());
    assert_eq!(c.reference_misfit(), 0.0);
}

/// The propagated σ of the compensated tilt agrees with a seeded Monte Carlo, for the
/// reading noise and for the uncertainty of R_TI.
#[test]
fn tilt_uncertainty_matches_monte_carlo() {
    let r_ti: Rotation<T, I> = Rotation::from_euler_zyx(0.003, -0.002, 0.9);
    let r_ht: Rotation<H, T> = Rotation::from_euler_zyx(0.004, 0.001, -0.6);
    let q = Rotation::<H, H>::from_axis_angle(&Vector3::new(0.3, 1.0, 0.0), 0.5f64.to_radians());
    let truth = moved(&r_ht, &q);
    let old = reading(&r_ti, &r_ht);
    let new = reading(&r_ti, &truth);
    let cov = Matrix3::from_diagonal(&Vector3::new(1.0, 1.5, 30.0f64.powi(2))) * ARCSEC * ARCSEC;
    let reference = ReferenceState {
        rotation: r_ht,
        reading: old,
        translation: None,
    };
    let predicted = Compensator::new(r_ti, Some(cov), reference, CompensatorOptions::default())
        .unwrap()
        .tilt_uncertainty(&new)
        .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let n = 4000;
    let u_true = truth.z_image();
    let rms = |errors: &[f64]| {
        (errors.iter().map(|e| e * e).sum::<f64>() / (2 * errors.len()) as f64).sqrt()
    };
    // Reading noise on both readings.
    let s = Normal::new(0.0, 2.0 * ARCSEC).unwrap();
    let mut e = Vec::with_capacity(n);
    for _ in 0..n {
        let mut o = old;
        let mut r = new;
        o.alpha += s.sample(&mut rng);
        o.beta += s.sample(&mut rng);
        r.alpha += s.sample(&mut rng);
        r.beta += s.sample(&mut rng);
        let c = Compensator::new(
            r_ti,
            None,
            ReferenceState {
                reading: o,
                ..reference
            },
            Default::default(),
        )
        .unwrap();
        e.push(
            c.compensate(&r)
                .unwrap()
                .rotation
                .z_image()
                .cross(&u_true)
                .norm(),
        );
    }
    let mc = rms(&e);
    assert!(
        (mc / predicted.from_readings - 1.0).abs() < 0.05,
        "{} vs {}",
        mc / ARCSEC,
        predicted.from_readings / ARCSEC
    );
    // R_TI drawn from its covariance (left perturbation in I).
    let chol = cov.cholesky().unwrap().l();
    let z = Normal::new(0.0, 1.0).unwrap();
    e.clear();
    for _ in 0..n {
        let d = chol * Vector3::new(z.sample(&mut rng), z.sample(&mut rng), z.sample(&mut rng));
        let c = Compensator::new(r_ti.retract(&d), None, reference, Default::default()).unwrap();
        // The tilt *change* is what the calibration error corrupts: compare with the
        // change eq. 15 gives with the true R_TI (zero error here, readings exact).
        e.push(
            c.compensate(&new)
                .unwrap()
                .rotation
                .z_image()
                .cross(&u_true)
                .norm(),
        );
    }
    let mc = rms(&e);
    let p = predicted.from_calibration.unwrap();
    assert!(
        (mc / p - 1.0).abs() < 0.1,
        "{} vs {}",
        mc / ARCSEC,
        p / ARCSEC
    );
    assert!(p < 0.5 * ARCSEC && p > 0.05 * ARCSEC, "{}", p / ARCSEC);
}

/// Runs `stream` through a fresh monitor with `filter`.
fn run_monitor(
    r_ti: Rotation<T, I>,
    r_ht: Rotation<H, T>,
    filter: Filter,
    stream: &[(f64, TiltReading)],
) -> Vec<Update> {
    let settings = MonitorSettings {
        filter,
        ..Default::default()
    };
    let mut m = Monitor::new(compensator(r_ti, r_ht, HeadingGauge::SameHeading), settings).unwrap();
    stream.iter().map(|(t, r)| m.update(*t, r)).collect()
}

#[test]
fn a_forward_time_glitch_is_one_fault_then_the_stream_resynchronises() {
    let r_ti: Rotation<T, I> = Rotation::from_euler_zyx(0.001, 0.002, 0.3);
    let r_ht: Rotation<H, T> = Rotation::from_euler_zyx(0.002, -0.001, 1.0);
    let good = stream(&r_ti, &r_ht, 80, 11);
    for filter in [
        Filter::None,
        Filter::default(),
        Filter::Median { window: 5 },
    ] {
        // Reading 30's time jumps a day ahead, then the clock is right again.
        let mut dirty = good.clone();
        dirty[30].0 = 86_400.0;
        let d = run_monitor(r_ti, r_ht, filter, &dirty);
        let faults: Vec<usize> = (0..d.len())
            .filter(|&k| d[k].status == Status::Fault)
            .collect();
        assert_eq!(faults, [31], "{filter:?}");
        assert!(matches!(d[31].fault, Some(Fault::TimeGlitch { .. })));
        assert!(d[30].filter_restarted);
        // From reading 32 on, exactly as if readings 30 and 31 had not come: the filter
        // state before the jump was restored.
        let mut clean = good.clone();
        clean.drain(30..32);
        let c = run_monitor(r_ti, r_ht, filter, &clean);
        assert_eq!(&d[32..], &c[30..], "{filter:?}");
        assert_eq!(&d[..30], &c[..30]);
    }
    // A real interruption (the clock goes on from the jump) keeps the new time base.
    let mut resumed = good.clone();
    for (t, _) in resumed.iter_mut().skip(30) {
        *t += 600.0;
    }
    let u = run_monitor(r_ti, r_ht, Filter::default(), &resumed);
    assert!(u.iter().all(|u| u.status != Status::Fault));
    assert!(u[30].filter_restarted && !u[31].filter_restarted);
}

#[test]
fn a_clock_set_back_is_one_fault_then_the_new_time_base() {
    let r_ti: Rotation<T, I> = Rotation::from_euler_zyx(0.001, 0.002, 0.3);
    let r_ht: Rotation<H, T> = Rotation::from_euler_zyx(0.002, -0.001, 1.0);
    let mut s = stream(&r_ti, &r_ht, 60, 12);
    for (k, (t, _)) in s.iter_mut().enumerate() {
        // 1000 s on, then the device restarts its clock at 0.
        *t = if k < 30 {
            1000.0 + 0.1 * k as f64
        } else {
            0.1 * (k - 30) as f64
        };
    }
    let u = run_monitor(r_ti, r_ht, Filter::default(), &s);
    let faults: Vec<usize> = (0..u.len())
        .filter(|&k| u[k].status == Status::Fault)
        .collect();
    assert_eq!(faults, [30]);
    assert!(u[31].filter_restarted);
    // A single early reading (jitter) is one fault; the stream goes on.
    let mut j = stream(&r_ti, &r_ht, 40, 13);
    j[20].0 = j[19].0 - 0.05;
    let u = run_monitor(r_ti, r_ht, Filter::default(), &j);
    let faults: Vec<usize> = (0..u.len())
        .filter(|&k| u[k].status == Status::Fault)
        .collect();
    assert_eq!(faults, [20]);
    assert!(u.iter().all(|u| !u.filter_restarted));
}

/// A readings CSV generated as it is read (never held whole), one line per
/// `fill_buf`, counting the lines handed out.
struct Generated {
    produced: std::rc::Rc<std::cell::Cell<u64>>,
    rows: u64,
    line: Vec<u8>,
    pos: usize,
    reading: TiltReading,
}

impl std::io::Read for Generated {
    fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
        use std::io::BufRead;
        let n = {
            let b = self.fill_buf()?;
            let n = b.len().min(out.len());
            out[..n].copy_from_slice(&b[..n]);
            n
        };
        self.consume(n);
        Ok(n)
    }
}

impl std::io::BufRead for Generated {
    fn fill_buf(&mut self) -> std::io::Result<&[u8]> {
        if self.pos == self.line.len() {
            let k = self.produced.get();
            if k > self.rows {
                return Ok(&[]);
            }
            self.line = if k == 0 {
                b"time,alpha,beta\n".to_vec()
            } else {
                format!(
                    "{},{:?},{:?}\n",
                    0.1 * k as f64,
                    self.reading.alpha,
                    self.reading.beta
                )
                .into_bytes()
            };
            self.pos = 0;
            self.produced.set(k + 1);
        }
        Ok(&self.line[self.pos..])
    }
    fn consume(&mut self, n: usize) {
        self.pos += n;
    }
}

/// Counts the output rows, and the largest number of input lines read ahead of them.
struct Rows {
    produced: std::rc::Rc<std::cell::Cell<u64>>,
    rows: u64,
    ahead: u64,
    statuses: std::collections::BTreeMap<String, u64>,
    current: Vec<u8>,
}

impl std::io::Write for Rows {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        for &b in buf {
            if b == b'\n' {
                self.rows += 1;
                self.ahead = self.ahead.max(self.produced.get() - self.rows);
                let line = String::from_utf8_lossy(&self.current).into_owned();
                let status = line.split(',').nth(1).unwrap_or("").to_string();
                *self.statuses.entry(status).or_default() += 1;
                self.current.clear();
            } else {
                self.current.push(b);
            }
        }
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

#[test]
fn compensate_stream_writes_each_row_before_reading_the_next() {
    let r_ti: Rotation<T, I> = Rotation::from_euler_zyx(0.001, 0.002, 0.3);
    let r_ht: Rotation<H, T> = Rotation::from_euler_zyx(0.002, -0.001, 1.0);
    let produced = std::rc::Rc::new(std::cell::Cell::new(0));
    let n = 200_000;
    let input = Generated {
        produced: produced.clone(),
        rows: n,
        line: Vec::new(),
        pos: 0,
        reading: tilted_reading(&r_ti, &r_ht, 40.0),
    };
    let mut out = Rows {
        produced: produced.clone(),
        rows: 0,
        ahead: 0,
        statuses: Default::default(),
        current: Vec::new(),
    };
    let mut m = Monitor::new(
        compensator(r_ti, r_ht, HeadingGauge::SameHeading),
        MonitorSettings::default(),
    )
    .unwrap();
    let s = wmps::io::compensate_stream(&mut m, input, &mut out).unwrap();
    assert_eq!((s.readings, s.faults), (n, 0));
    assert_eq!(out.rows, n + 1);
    // Row k is out before line k + 2 is read: nothing is held back.
    assert_eq!(out.ahead, 0);
    assert_eq!(out.statuses.get("compensated"), Some(&n));
    assert_eq!(out.statuses.get("status"), Some(&1)); // the header
}

#[test]
fn compensate_stream_refuses_only_a_wrong_header() {
    let r_ti: Rotation<T, I> = Rotation::identity();
    let r_ht: Rotation<H, T> = Rotation::identity();
    let mut m = Monitor::new(
        compensator(r_ti, r_ht, HeadingGauge::SameHeading),
        MonitorSettings::default(),
    )
    .unwrap();
    for (input, want) in [
        ("", "readings: empty file"),
        ("\n\n", "readings: empty file"),
        ("t,a,b\n0,0,0\n", "readings line 1: header is \"t,a,b\""),
        (
            "\ntime,alpha\n",
            "readings line 2: header is \"time,alpha\"",
        ),
    ] {
        let mut out = Vec::new();
        let e = wmps::io::compensate_stream(&mut m, input.as_bytes(), &mut out).unwrap_err();
        assert!(e.to_string().starts_with(want), "{e}");
        assert!(out.is_empty());
    }
    // A byte-order mark, blank lines, a line far too long and bytes that are not UTF-8.
    let long = "1".repeat(10_000);
    let mut input = b"\xef\xbb\xbftime,alpha,beta\n0,0,0\n\n".to_vec();
    input.extend_from_slice(format!("{long},0,0\n").as_bytes());
    input.extend_from_slice(b"0.2,\xff,0\n0.3,0,0");
    let mut out = Vec::new();
    let s = wmps::io::compensate_stream(&mut m, &input[..], &mut out).unwrap();
    let text = String::from_utf8(out).unwrap();
    let status: Vec<&str> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap())
        .collect();
    assert_eq!(status, ["stable", "fault", "fault", "stable"]);
    assert_eq!((s.readings, s.faults), (4, 2));
    assert!(s
        .first_fault
        .unwrap()
        .starts_with("readings line 4: line longer than"));
}
