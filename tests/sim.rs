//! The simulated rig, through the public API only.

use wmps::calibration::{calibrate, resect, Backend, CalibrationProblem, ResectionOptions};
use wmps::sensors::ARCSEC;
use wmps::sim::{simulate_seeded, Rig, RigConfig, SimError};

#[test]
fn same_seed_same_dataset_other_seed_other_dataset() {
    let cfg = RigConfig::default().with_postures(8);
    let a = simulate_seeded(&cfg, 42).unwrap();
    let b = simulate_seeded(&cfg, 42).unwrap();
    let c = simulate_seeded(&cfg, 43).unwrap();
    assert_eq!(a, b);
    assert_ne!(a.dataset, c.dataset);
    assert_eq!(a.dataset.targets.len(), 10);
    assert_eq!(a.dataset.postures.len(), 8);
    assert!(a.dataset.mechanical_adjustment.is_some());
    let n = simulate_seeded(&cfg.clone().with_mechanical(false), 42).unwrap();
    assert!(n.dataset.mechanical_adjustment.is_none());
    // Without the mechanical reading, the postures are the same draws.
    assert_eq!(n.dataset.postures, a.dataset.postures);
}

#[test]
fn rig_geometry_mimics_the_shared_datasets() {
    let s = simulate_seeded(&RigConfig::default().with_postures(30), 1).unwrap();
    for pose in &s.truth.postures {
        let origin = pose.inverse().translation;
        for t in &s.dataset.targets {
            let d = t.position.coords() - origin;
            let horizontal = (d.x * d.x + d.y * d.y).sqrt();
            assert!(
                (2.9..=8.1).contains(&horizontal),
                "{}: {horizontal} m",
                t.id
            );
        }
        let tilt = pose.rotation.z_image().z.acos().to_degrees();
        assert!((0.5 - 1e-9..=2.0 + 1e-9).contains(&tilt), "tilt {tilt}°");
    }
    // Levelled targets (P01, P04, P06, P09) at the height of H's origin, within the
    // level's and tracker's errors.
    for id in ["P01", "P04", "P06", "P09"] {
        let t = s.dataset.targets.iter().find(|t| t.id == id).unwrap();
        assert!(t.position.coords().z.abs() < 1e-4, "{id}");
    }
    // The tilt of H is sub-arc-second (0.3″ level, 20–40 µm tracker over ~10 m).
    let c = s.horizontal_tilt_covariance;
    for k in 0..2 {
        let sd = c[(k, k)].sqrt() / ARCSEC;
        assert!(sd > 0.1 && sd < 3.0, "σ_ε{k} = {sd}″");
    }
}

#[test]
fn analytic_horizontal_tilt_covariance_matches_the_spread() {
    let cfg = RigConfig::default().with_postures(0);
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(5);
    let n = 4000;
    let mut s = nalgebra::Matrix2::zeros();
    let mut cov = nalgebra::Matrix2::zeros();
    for _ in 0..n {
        let rig = Rig::sample(&cfg, &mut rng).unwrap();
        let e = rig.horizontal_tilt();
        s += e * e.transpose();
        cov = rig.horizontal_tilt_covariance();
    }
    s /= n as f64;
    for k in 0..2 {
        let ratio = (s[(k, k)] / cov[(k, k)]).sqrt();
        assert!(
            (ratio - 1.0).abs() < 0.05,
            "axis {k}: sampled/analytic {ratio}"
        );
    }
    let corr = s[(0, 1)] / (s[(0, 0)] * s[(1, 1)]).sqrt();
    let corr_a = cov[(0, 1)] / (cov[(0, 0)] * cov[(1, 1)]).sqrt();
    assert!(
        (corr - corr_a).abs() < 0.06,
        "correlation {corr} vs {corr_a}"
    );
}

#[test]
fn noise_free_rig_is_recovered_exactly() {
    let cfg = RigConfig::default().noise_free().with_postures(8);
    let s = simulate_seeded(&cfg, 9).unwrap();
    assert_eq!(s.horizontal_tilt_covariance, nalgebra::Matrix2::zeros());
    #[allow(clippy::needless_update)]
    let opts = ResectionOptions {
        scan_angle_sigma: s.dataset.noise.scan_angle,
        target_sigma: s.dataset.noise.target,
        ..ResectionOptions::default()
    };
    for (n, (p, truth)) in s.dataset.postures.iter().zip(&s.truth.postures).enumerate() {
        let r = resect(
            &s.dataset.transmitter,
            &s.dataset.targets,
            &p.observations,
            &opts,
        )
        .unwrap_or_else(|e| panic!("posture {n}: {e}"));
        let dr = r.pose.rotation.angle_to(&truth.rotation);
        let dt = (r.pose.translation - truth.translation).norm();
        assert!(dr < 1e-9 && dt < 1e-9, "posture {n}: {dr} rad, {dt} m");
    }
    let problem = CalibrationProblem::from_dataset(&s.dataset)
        .unwrap()
        .with_horizontal_tilt(&s.horizontal_tilt_covariance)
        .unwrap();
    for backend in Backend::ALL {
        for p in [problem.clone(), problem.without_mechanical()] {
            match calibrate(&p, backend.instance().as_ref()) {
                Ok(rep) => {
                    let d = rep.rotation.angle_to(&s.truth.r_ti);
                    assert!(d < 1e-9, "{backend}: {d} rad");
                }
                // A backend may require the mechanical adjustment.
                Err(e) => assert!(
                    p.mechanical().is_none(),
                    "{backend} failed with the mechanical adjustment: {e}"
                ),
            }
        }
    }
}

#[test]
fn bad_configurations_are_errors_naming_the_item() {
    let mut cfg = RigConfig::default();
    cfg.stand.tilt_range = [2.0f64.to_radians(), 1.0f64.to_radians()];
    let e = simulate_seeded(&cfg, 1).unwrap_err();
    assert!(matches!(e, SimError::BadConfig { .. }));
    assert!(e.to_string().contains("tilt_range"), "{e}");

    let mut cfg = RigConfig::default();
    cfg.inclinometer.sigma = f64::NAN;
    assert!(simulate_seeded(&cfg, 1)
        .unwrap_err()
        .to_string()
        .contains("inclinometer"));

    let mut cfg = RigConfig::default();
    for t in cfg.targets.iter_mut().skip(1) {
        t.levelled = false;
    }
    assert!(simulate_seeded(&cfg, 1)
        .unwrap_err()
        .to_string()
        .contains("levelled"));

    let mut cfg = RigConfig::default();
    cfg.targets[1].id = "P01".into();
    assert!(simulate_seeded(&cfg, 1)
        .unwrap_err()
        .to_string()
        .contains("duplicate"));

    // A target straight above the transmitter cannot be reached by the fans.
    let mut cfg = RigConfig::default();
    cfg.targets[1].position = nalgebra::Vector3::new(0.0, 0.1, 5.0);
    let e = simulate_seeded(&cfg, 1).unwrap_err();
    assert!(matches!(e, SimError::Sensor { .. }), "{e}");
    assert!(e.to_string().contains("P02"), "{e}");
}

#[test]
fn truth_serialises_as_interface_md() {
    let s = simulate_seeded(&RigConfig::default().with_postures(2), 3).unwrap();
    let v: serde_json::Value = serde_json::to_value(&s.truth).unwrap();
    assert_eq!(v["rotation"].as_array().unwrap().len(), 3);
    assert_eq!(v["postures"].as_array().unwrap().len(), 2);
    assert_eq!(v["postures"][0]["translation"].as_array().unwrap().len(), 3);
    let back: wmps::sim::Truth = serde_json::from_value(v).unwrap();
    assert_eq!(back, s.truth);
}

#[test]
fn verification_experiment_compensates_tilt_not_heading() {
    use wmps::sim::{verification, VerificationConfig};
    let cfg = VerificationConfig::default();
    let t = verification(&cfg).unwrap();
    assert_eq!(t.rows.len(), cfg.steps);
    eprintln!("{}", t.to_text());
    assert_eq!(t.to_text().lines().count(), 3 + cfg.steps);
    // R_TI calibrated to within 5σ on each angle.
    let (e, e0, sig) = (
        t.r_ti.euler_zyx(),
        t.r_ti_truth.euler_zyx(),
        t.r_ti_sigma.unwrap(),
    );
    let wrap = wmps::sim::montecarlo::wrap_angle;
    for (d, s) in [
        (wrap(e.roll - e0.roll), sig.roll),
        (wrap(e.pitch - e0.pitch), sig.pitch),
        (wrap(e.yaw - e0.yaw), sig.yaw),
    ] {
        assert!(
            d.abs() < 5.0 * s,
            "R_TI off by {}″ (σ {}″)",
            d / ARCSEC,
            s / ARCSEC
        );
    }
    // The stand really moved.
    assert!(t.rows.iter().any(|r| r.tilt_change > 0.3f64.to_radians()));
    let mut reference_turned = 0.0f64;
    for r in &t.rows {
        // Compensation puts u_T where resection sees it, within the noise: two readings
        // (2″ per axis each) and two resections, ≈ 3″ per axis, so 12″ is a 4σ bound on
        // the angle.
        assert!(
            r.tilt_error < 12.0 * ARCSEC,
            "step {}: {}″",
            r.step,
            r.tilt_error / ARCSEC
        );
        // Yaw is not compensated: the compensated yaw stays at the initial one, but for
        // eq. 15's second-order heading (≲ 31″ at 1°; MODEL.md), while the reference
        // follows the stand's turn.
        assert!(
            wrap(r.compensated.yaw - t.initial.yaw).abs() < 60.0 * ARCSEC,
            "step {}: compensated yaw moved {}″",
            r.step,
            wrap(r.compensated.yaw - t.initial.yaw) / ARCSEC
        );
        reference_turned = reference_turned.max(wrap(r.reference.yaw - t.initial.yaw).abs());
    }
    assert!(
        reference_turned > 300.0 * ARCSEC,
        "the reference yaw moved only {}″",
        reference_turned / ARCSEC
    );
    #[cfg(feature = "plot")]
    {
        let dir = std::env::temp_dir().join(format!("wmps-verif-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let files = wmps::sim::plot::plot_verification(&t, &dir.join("verification")).unwrap();
        assert_eq!(files.len(), 2);
    }
}

#[test]
fn simulated_dataset_round_trips_through_the_file_format() {
    let s = simulate_seeded(&RigConfig::default().with_postures(5), 8).unwrap();
    let text = wmps::io::write_dataset(&s.dataset);
    let back = wmps::io::read_dataset(&text).unwrap();
    assert_eq!(back.targets, s.dataset.targets);
    assert_eq!(back.postures, s.dataset.postures);
    assert_eq!(back.mechanical_adjustment, s.dataset.mechanical_adjustment);
    assert_eq!(back.noise, s.dataset.noise);
    let t = wmps::io::read_truth(&wmps::io::write_truth(&s.truth)).unwrap();
    assert_eq!(t.r_ti, s.truth.r_ti);
    assert_eq!(t.postures, s.truth.postures);
}

// ---- Any transmitter model, any tilt sensor (issue 10) ------------------------------

mod models {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use std::sync::Arc;
    use wmps::sensors::{
        Accelerometer, FanPlane, Inclinometer, LighthouseV2, MultiFanTransmitter, SweepCalibration,
        SweepModel, TiltSensorModel,
    };
    use wmps::sim::{simulate_seeded, RigConfig, RigSetup};

    const DEG: f64 = std::f64::consts::PI / 180.0;

    fn station() -> LighthouseV2 {
        LighthouseV2::new([
            SweepCalibration::new(-0.0021, 0.0012, 0.35, 0.0016),
            SweepCalibration::new(0.0017, -0.0008, -0.42, -0.0011),
        ])
        .unwrap()
    }

    fn wrap(a: f64) -> f64 {
        (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
    }

    #[test]
    fn noise_free_lighthouse_and_accelerometer_record_the_models_exactly() {
        let cfg = RigConfig::lighthouse(station(), Accelerometer::default())
            .noise_free()
            .with_postures(8);
        let s = simulate_seeded(&cfg, 5).unwrap();
        let d = &s.dataset;
        let acc = &d.tilt_sensor;
        // The dataset declares the default σ (a noise-free dataset weighted as a real one).
        assert_eq!(acc.sigma, Accelerometer::default().sigma);
        assert_eq!(d.noise.mechanical_adjustment, 1e-4);
        for (pose, post) in s.truth.postures.iter().zip(&d.postures) {
            for o in &post.observations {
                // Noise-free, the measured target is the true one (up to the frame
                // construction's rounding).
                let p_t = pose.transform(d.targets[o.target].position.coords());
                for m in 0..2 {
                    let model = SweepModel::scan_angle(&d.transmitter, m, &p_t).unwrap();
                    let got = o.angles[m].unwrap();
                    assert!(wrap(got - model).abs() < 1e-12, "{got} vs {model}");
                }
            }
            let want = acc.predict(&(s.truth.r_ti * pose.rotation)).unwrap();
            let r = post.inclinometer;
            assert!(
                (r.vector() - want.vector()).norm() < 1e-15,
                "{r:?} vs {want:?}"
            );
            assert!((r.magnitude() - 1.0).abs() < 1e-15);
        }
        let m = d.mechanical_adjustment.unwrap();
        let u = acc.up_vector(&m).unwrap().direction;
        assert!((u - s.truth.r_ti.z_image()).norm() < 1e-15);
    }

    #[test]
    fn lighthouse_angles_and_accelerometer_readings_carry_their_noise() {
        // Residuals against the noise-free draw of the same seed: the same geometry
        // (the tracker's and level's errors are off in both), only the sensors' noise.
        let base = RigConfig::lighthouse(station(), Accelerometer::default()).with_postures(40);
        let mut quiet = base.clone();
        quiet.tracker.angular_sigma = 0.0;
        quiet.tracker.angular_sigma_per_m = 0.0;
        quiet.tracker.distance_sigma = 0.0;
        quiet.tracker.distance_sigma_per_m = 0.0;
        quiet.level.settling_sigma = 0.0;
        let exact = simulate_seeded(&quiet.clone().noise_free(), 9).unwrap();
        let noisy = simulate_seeded(&quiet, 9).unwrap();
        let sigma = SweepModel::scan_angle_sigma(&base.transmitter);
        let (mut ss, mut n) = (0.0, 0usize);
        let (mut sa, mut na) = (0.0, 0usize);
        for (pe, pn) in exact.dataset.postures.iter().zip(&noisy.dataset.postures) {
            for (oe, on) in pe.observations.iter().zip(&pn.observations) {
                for m in 0..2 {
                    let r = wrap(on.angles[m].unwrap() - oe.angles[m].unwrap()) / sigma;
                    ss += r * r;
                    n += 1;
                }
            }
            let de = pn.inclinometer.vector() - pe.inclinometer.vector();
            for k in 0..3 {
                let r = de[k] / 1e-4;
                sa += r * r;
                na += 1;
            }
        }
        // Mean square of standard normals: 1 ± 3·√(2/n).
        let (ms, ma) = (ss / n as f64, sa / na as f64);
        assert!(
            (ms - 1.0).abs() < 3.0 * (2.0 / n as f64).sqrt(),
            "angles: {ms} over {n}"
        );
        assert!(
            (ma - 1.0).abs() < 3.0 * (2.0 / na as f64).sqrt(),
            "readings: {ma} over {na}"
        );
    }

    #[test]
    fn a_three_fan_transmitter_records_three_angles() {
        let tx = MultiFanTransmitter::new(vec![
            FanPlane::typical(0.0, 30.0 * DEG, 0.003).unwrap(),
            FanPlane::typical(120.0 * DEG, -30.0 * DEG, -0.002).unwrap(),
            FanPlane::typical(240.0 * DEG, 20.0 * DEG, 0.001).unwrap(),
        ])
        .unwrap();
        let cfg = RigConfig::with_models(tx, Inclinometer::default()).noise_free();
        let s = simulate_seeded(&cfg.with_postures(3), 2).unwrap();
        for (pose, post) in s.truth.postures.iter().zip(&s.dataset.postures) {
            for o in &post.observations {
                assert_eq!(o.angles.len(), 3);
                let p_t = pose.transform(s.dataset.targets[o.target].position.coords());
                for (m, a) in o.angles.iter().enumerate() {
                    let th = SweepModel::scan_angle(&s.dataset.transmitter, m, &p_t).unwrap();
                    assert!(wrap(a.unwrap() - th).abs() < 1e-12);
                }
            }
        }
    }

    #[test]
    fn a_prepared_rig_draws_what_simulate_draws() {
        for mech in [true, false] {
            let cfg = RigConfig::default().with_postures(7).with_mechanical(mech);
            let setup = Arc::new(RigSetup::new(&cfg).unwrap());
            for seed in [1, 2, 3] {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                assert_eq!(
                    setup.simulate(&mut rng).unwrap(),
                    simulate_seeded(&cfg, seed).unwrap()
                );
            }
        }
        // A bad configuration is refused once, when the rig is prepared.
        let mut bad = RigConfig::default();
        bad.stand.tilt_range = [0.1, 0.0];
        assert!(RigSetup::new(&bad).is_err());
    }

    #[test]
    fn a_lighthouse_target_out_of_view_is_named() {
        let mut cfg = RigConfig::lighthouse(station(), Inclinometer::default()).with_postures(2);
        cfg.targets[4].position = nalgebra::Vector3::new(-3.0, 0.5, 0.4); // behind
        let e = simulate_seeded(&cfg, 1).unwrap_err().to_string();
        assert!(e.starts_with("posture 1, target P05: sweep 1:"), "{e}");
    }
}
