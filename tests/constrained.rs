//! The `constrained` backend: robust (Huber) cost, the mechanical adjustment in each
//! mode, the optimality certificate, its σ against the Monte Carlo spread — through the
//! public API only.

use nalgebra::{Matrix3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use wmps::calibration::{
    CalibrationBackend, CalibrationError, CalibrationProblem, CalibrationReport, Constrained,
    NoiseModel, Optimal, PostureEstimate, Warning,
};
use wmps::frames::{Rotation, H, I, T};
use wmps::sensors::{Inclinometer, TiltReading, TiltSensorModel, ARCSEC};

fn truth() -> Rotation<T, I> {
    Rotation::from_euler_zyx(
        0.4f64.to_radians(),
        -0.25f64.to_radians(),
        80f64.to_radians(),
    )
}

/// Posture n: tilt of 0.5–2° in a direction spread round the circle, any heading.
fn posture_rotation(rng: &mut ChaCha8Rng, n: usize, count: usize) -> Rotation<H, T> {
    let dir = std::f64::consts::TAU * (n as f64 + rng.random::<f64>() * 0.5) / count as f64;
    let tilt = (0.5 + 1.5 * rng.random::<f64>()).to_radians();
    let heading = rng.random::<f64>() * std::f64::consts::TAU;
    let axis = Vector3::new(dir.cos(), dir.sin(), 0.0);
    Rotation::<H, T>::from_axis_angle(&axis, tilt) * Rotation::<H, H>::rz(heading)
}

/// A problem with `count` postures, noisy or not, with or without the mechanical
/// adjustment; posture `knock` (if any) has its tilt reading knocked by `knock_size`
/// (rad) in a random direction.
fn make(
    seed: u64,
    count: usize,
    mechanical: bool,
    noisy: bool,
    knock: Option<(usize, f64)>,
) -> CalibrationProblem {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let inc = Inclinometer::default();
    let r_ti = truth();
    let noise = NoiseModel::default();
    let sigma_rot = 0.5 * ARCSEC;
    let n01 = Normal::new(0.0, 1.0).unwrap();
    let mut postures = Vec::new();
    for n in 0..count {
        let r_ht = posture_rotation(&mut rng, n, count);
        let mut reading = inc.predict(&(r_ti * r_ht)).unwrap();
        let mut est = r_ht;
        if noisy {
            reading.alpha += noise.inclinometer * n01.sample(&mut rng);
            reading.beta += noise.inclinometer * n01.sample(&mut rng);
            let d = Vector3::new(
                n01.sample(&mut rng),
                n01.sample(&mut rng),
                n01.sample(&mut rng),
            ) * sigma_rot;
            est = r_ht.retract(&d);
        }
        if let Some((k, size)) = knock {
            let a = rng.random::<f64>() * std::f64::consts::TAU;
            if k == n {
                reading.alpha += size * a.cos();
                reading.beta += size * a.sin();
            }
        }
        postures.push(PostureEstimate {
            r_ht: est,
            covariance: Matrix3::identity() * sigma_rot * sigma_rot,
            reading,
        });
    }
    let mech = mechanical.then(|| {
        let mut r = inc.reading_from_up(&r_ti.z_image()).unwrap();
        if noisy {
            r.alpha += noise.mechanical_adjustment * n01.sample(&mut rng);
            r.beta += noise.mechanical_adjustment * n01.sample(&mut rng);
        }
        r
    });
    CalibrationProblem::new(postures, mech, inc, noise).unwrap()
}

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

/// Euler errors against the truth, and whether each is within `m` of its σ.
fn errors(rep: &CalibrationReport) -> [f64; 3] {
    let (e, e0) = (rep.euler, truth().euler_zyx());
    [
        wrap(e.roll - e0.roll),
        wrap(e.pitch - e0.pitch),
        wrap(e.yaw - e0.yaw),
    ]
}

fn within(rep: &CalibrationReport, m: f64) -> bool {
    let s = rep.sigma.unwrap();
    let e = errors(rep);
    e[0].abs() <= m * s.roll && e[1].abs() <= m * s.pitch && e[2].abs() <= m * s.yaw
}

fn is_rotation(r: &Rotation<T, I>) -> bool {
    let m = r.matrix();
    (m.transpose() * m - Matrix3::identity()).amax() < 1e-12
        && (m.determinant() - 1.0).abs() < 1e-12
}

#[test]
fn noise_free_recovery_is_certified_in_every_mode() {
    let modes = [
        Constrained::exact(),
        Constrained::tolerance(None),
        Constrained::weighted(),
    ];
    for count in [4, 14] {
        for mech in [false, true] {
            let p = make(10 + count as u64, count, mech, false, None);
            for b in &modes {
                let (rep, cert) = b.solve_certified(&p, None).unwrap();
                let err = rep.rotation.angle_to(&truth());
                assert!(
                    err < 1e-8,
                    "{:?} mech {mech} N {count}: {err:e}",
                    b.mechanical
                );
                assert!(cert.certified, "{:?}: {cert:?}", b.mechanical);
                assert!(cert.gap <= 1e-6, "{cert:?}");
                assert!(rep.termination.converged(), "{}", rep.termination);
                assert!(is_rotation(&rep.rotation));
                if mech && *b == Constrained::exact() {
                    let u = p.mechanical().unwrap().direction;
                    assert!((rep.rotation.z_image() - u).norm() < 1e-12);
                    assert!(cert.relaxation_distance.unwrap().abs() < 1e-6, "{cert:?}");
                }
            }
        }
    }
}

#[test]
fn a_knocked_posture_does_not_drag_the_robust_estimate() {
    // N = 14, posture 5's reading knocked by 60″ (≈ 30 σ of its misfit) in a random
    // direction, no mechanical adjustment: least squares is pulled by ≈ 60″/14 in tilt
    // (≈ 8 σ of roll/pitch), the Huber estimate by at most ≈ k σ/N.
    let trials = 100;
    let (mut robust_ok, mut ls_ok, mut clean_ok) = (0, 0, 0);
    let mut worse = 0;
    for t in 0..trials {
        let p = make(7000 + t, 14, false, true, Some((4, 60.0 * ARCSEC)));
        let con = Constrained::default().solve(&p).unwrap();
        let opt = Optimal::default().solve(&p).unwrap();
        let clean = make(7000 + t, 14, false, true, None);
        let conc = Constrained::default().solve(&clean).unwrap();
        robust_ok += within(&con, 2.0) as usize;
        clean_ok += within(&conc, 2.0) as usize;
        ls_ok += within(&opt, 2.0) as usize;
        worse += (opt.rotation.angle_to(&truth()) > con.rotation.angle_to(&truth())) as usize;
        assert_eq!(con.posture_residuals.len(), 14, "no rejection");
    }
    eprintln!(
        "knocked 60″: constrained within 2σ in {robust_ok}/{trials} (clean data {clean_ok}), optimal in {ls_ok}; optimal farther from the truth in {worse}"
    );
    // Clean, all three angles within 2σ: ≈ 0.95³ ≈ 86 %.
    assert!(clean_ok >= 75, "clean {clean_ok}/{trials}");
    assert!(
        robust_ok + 10 >= clean_ok,
        "robust {robust_ok} vs clean {clean_ok}"
    );
    assert!(ls_ok <= 10, "least squares within 2σ in {ls_ok}/{trials}");
    assert!(
        worse >= 80,
        "least squares farther from the truth in {worse}/{trials}"
    );
}

#[test]
fn clean_spread_is_near_optimal_and_matches_its_sigma() {
    // 300 trials, N = 14: the robust estimate's spread ≤ 1.10 × the maximum
    // likelihood's per angle (expected 1/√0.95 ≈ 1.026), and its predicted σ matches
    // its spread within 15 % (sampling error of an rms from 300 trials ≈ 4 %).
    let trials = 300;
    for mech in [false, true] {
        let mut se = [[0.0f64; 3]; 2];
        let mut pred = [0.0f64; 3];
        for t in 0..trials {
            let p = make(
                90_000 + t + if mech { 10_000 } else { 0 },
                14,
                mech,
                true,
                None,
            );
            // with the adjustment, compare like with like: both weight it
            let con = if mech {
                Constrained::weighted().solve(&p).unwrap()
            } else {
                Constrained::default().solve(&p).unwrap()
            };
            let opt = Optimal::default().solve(&p).unwrap();
            let (ec, eo) = (errors(&con), errors(&opt));
            let s = con.sigma.unwrap();
            for a in 0..3 {
                se[0][a] += ec[a] * ec[a] / trials as f64;
                se[1][a] += eo[a] * eo[a] / trials as f64;
            }
            pred[0] += s.roll.powi(2) / trials as f64;
            pred[1] += s.pitch.powi(2) / trials as f64;
            pred[2] += s.yaw.powi(2) / trials as f64;
        }
        for a in 0..3 {
            let (c, o, pr) = (se[0][a].sqrt(), se[1][a].sqrt(), pred[a].sqrt());
            eprintln!(
                "mech {mech} {}: spread {:.3}″ = {:.3} × optimal's, predicted σ {:.3}″",
                ["roll", "pitch", "yaw"][a],
                c / ARCSEC,
                c / o,
                pr / ARCSEC
            );
            assert!(
                c <= 1.10 * o,
                "mech {mech} axis {a}: {:.3}″ vs optimal {:.3}″",
                c / ARCSEC,
                o / ARCSEC
            );
            assert!(
                (c / pr - 1.0).abs() < 0.15,
                "mech {mech} axis {a}: spread {:.3}″ vs predicted {:.3}″",
                c / ARCSEC,
                pr / ARCSEC
            );
        }
    }
}

#[test]
fn exact_mode_certifies_tight_cases_and_polishes_the_others() {
    // Noisy data: the disk relaxation is tight when the data pull R outward from the
    // hull; otherwise its optimum is inside the disk, projected and polished.
    let (mut tight, mut loose) = (0, 0);
    for seed in 0..40 {
        let p = make(500 + seed, 14, true, true, None);
        let (rep, cert) = Constrained::exact().solve_certified(&p, None).unwrap();
        let u = p.mechanical().unwrap().direction;
        assert!(is_rotation(&rep.rotation));
        assert!((rep.rotation.z_image() - u).norm() < 1e-12, "held exactly");
        assert!(rep.termination.converged(), "{}", rep.termination);
        let d = cert.relaxation_distance.unwrap();
        if cert.certified {
            tight += 1;
            assert!(
                d.abs() < 1e-5,
                "certified with the relaxed optimum {d:e} off the circle"
            );
        } else {
            loose += 1;
            assert!(cert.projected && d > 0.0, "{cert:?}");
            assert!(rep
                .warnings
                .iter()
                .any(|w| matches!(w, Warning::NotCertified { .. })
                    && w.to_string().contains("not certified")));
            // polished: a local minimum on the circle (rotating about u either way costs)
            let b = Constrained::exact();
            for s in [1e-7, -1e-7] {
                let moved = rep.rotation.retract(&(u * s));
                let (_, c2) = cost_at(&b, &p, &moved);
                assert!(c2 >= cert.cost - 1e-9, "{c2} < {}", cert.cost);
            }
        }
    }
    assert!(tight >= 5 && loose >= 5, "tight {tight}, loose {loose}");
}

/// The backend's cost at a given rotation: started there with no iteration allowed
/// is not public, so evaluate through a problem solve started at `r` with the
/// tolerance mode… instead use a zero-iteration weighted solve's reported cost.
fn cost_at(
    b: &Constrained,
    p: &CalibrationProblem,
    r: &Rotation<T, I>,
) -> (CalibrationReport, f64) {
    let zero = Constrained {
        max_iterations: 0,
        ..*b
    };
    let free = p.without_mechanical();
    let (rep, cert) = zero.solve_certified(&free, Some(r)).unwrap();
    (rep, cert.cost)
}

#[test]
fn a_local_optimum_is_reported_as_not_certified() {
    // Two clusters of postures, 8 consistent with the truth and 6 with the truth turned
    // 90° about the vertical: the robust cost has a local minimum at each. Started at
    // the minority's, the solver stays there, a rotation, and the certificate fails.
    let inc = Inclinometer::default();
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let other: Rotation<T, I> = truth() * Rotation::<T, T>::rz(std::f64::consts::FRAC_PI_2);
    let mut postures = Vec::new();
    for n in 0..14 {
        let r_ht = posture_rotation(&mut rng, n, 14);
        let r = if n % 7 < 4 { truth() } else { other };
        postures.push(PostureEstimate {
            r_ht,
            covariance: Matrix3::identity() * (0.5 * ARCSEC).powi(2),
            reading: inc.predict(&(r * r_ht)).unwrap(),
        });
    }
    let p = CalibrationProblem::new(postures, None, inc, NoiseModel::default()).unwrap();
    let (rep, cert) = Constrained::default()
        .solve_certified(&p, Some(&other))
        .unwrap();
    assert!(is_rotation(&rep.rotation));
    // near the minority's rotation (the majority pulls on it with bounded force)
    assert!(
        rep.rotation.angle_to(&other) < 1e-2,
        "{}",
        rep.rotation.angle_to(&other)
    );
    assert!(!cert.certified, "{cert:?}");
    assert!(rep.warnings.iter().any(|w| matches!(
        w,
        Warning::NotCertified { gap, tolerance, .. } if gap > tolerance
    )));
    // from the majority's side it finds the majority's rotation, with a lower cost
    let (rep2, cert2) = Constrained::default()
        .solve_certified(&p, Some(&truth()))
        .unwrap();
    assert!(rep2.rotation.angle_to(&truth()) < 1e-2);
    assert!(cert2.cost < cert.cost);
}

#[test]
fn adversarial_inputs_are_refused_without_panic() {
    let inc = Inclinometer::default();
    // all postures at one tilt
    let r_ht = Rotation::<H, T>::from_axis_angle(&Vector3::x(), 0.01);
    let same: Vec<PostureEstimate> = (0..6)
        .map(|_| PostureEstimate {
            r_ht,
            covariance: Matrix3::identity() * 1e-12,
            reading: inc.predict(&(truth() * r_ht)).unwrap(),
        })
        .collect();
    let p = CalibrationProblem::new(same.clone(), None, inc, NoiseModel::default()).unwrap();
    for b in [
        Constrained::exact(),
        Constrained::tolerance(None),
        Constrained::weighted(),
    ] {
        assert!(matches!(b.solve(&p), Err(CalibrationError::Degenerate(_))));
    }
    // one posture
    let p1 = CalibrationProblem::new(same[..1].to_vec(), None, inc, NoiseModel::default()).unwrap();
    assert!(matches!(
        Constrained::default().solve(&p1),
        Err(CalibrationError::TooFewPostures { .. })
    ));
    // NaN is refused by the problem
    let mut nan = same[0];
    nan.reading = TiltReading {
        alpha: f64::NAN,
        beta: 0.0,
    };
    assert!(CalibrationProblem::new(vec![nan], None, inc, NoiseModel::default()).is_err());
    // bad settings
    let good = make(3, 8, true, true, None);
    for b in [
        Constrained {
            huber_threshold: -1.0,
            ..Constrained::default()
        },
        Constrained {
            huber_threshold: f64::NAN,
            ..Constrained::default()
        },
        Constrained {
            solver_tolerance: 0.0,
            ..Constrained::default()
        },
        Constrained::tolerance(Some(-1.0)),
    ] {
        assert!(matches!(
            b.solve(&good),
            Err(CalibrationError::BadSetting { .. })
        ));
    }
    // least squares (k = ∞), and zero noise everywhere: still a rotation, no panic
    let ls = Constrained {
        huber_threshold: f64::INFINITY,
        ..Constrained::default()
    };
    assert!(ls.solve(&good).is_ok());
    let zero = NoiseModel {
        inclinometer: 0.0,
        mechanical_adjustment: 0.0,
        scan_angle: 0.0,
        target: 0.0,
        horizontal_frame: 0.0,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let ps: Vec<PostureEstimate> = (0..6)
        .map(|n| {
            let r_ht = posture_rotation(&mut rng, n, 6);
            PostureEstimate {
                r_ht,
                covariance: Matrix3::zeros(),
                reading: inc.predict(&(truth() * r_ht)).unwrap(),
            }
        })
        .collect();
    let mech = inc.reading_from_up(&truth().z_image()).unwrap();
    let pz = CalibrationProblem::new(ps, Some(mech), inc, zero).unwrap();
    for b in [
        Constrained::exact(),
        Constrained::tolerance(None),
        Constrained::weighted(),
    ] {
        if let Ok(r) = b.solve(&pz) {
            assert!(is_rotation(&r.rotation));
        }
    }
    // a far start converges to the same answer
    let (a, _) = Constrained::default()
        .solve_certified(&good.without_mechanical(), None)
        .unwrap();
    let far = a.rotation.retract(&Vector3::new(0.05, -0.04, 0.3));
    let b = Constrained::default()
        .solve_from(&good.without_mechanical(), Some(&far))
        .unwrap();
    assert!(
        b.rotation.angle_to(&a.rotation) < 1e-9,
        "{:e}",
        b.rotation.angle_to(&a.rotation)
    );
}

#[test]
fn tolerance_mode_keeps_the_axis_within_epsilon() {
    for seed in 0..10 {
        let p = make(300 + seed, 14, true, true, Some((2, 60.0 * ARCSEC)));
        let eps = 1.0 * ARCSEC;
        let b = Constrained::tolerance(Some(eps));
        let (rep, _cert) = b.solve_certified(&p, None).unwrap();
        let u = p.mechanical().unwrap().direction;
        let d = (rep.rotation.z_image() - u).norm();
        assert!(
            d <= eps * (1.0 + 1e-6),
            "seed {seed}: {:.4}″ > ε",
            d / ARCSEC
        );
        assert!(rep.termination.converged(), "{}", rep.termination);
    }
}
