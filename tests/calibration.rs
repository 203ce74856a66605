//! The conformance suite every calibration backend passes, through the public API only.
#![allow(clippy::needless_range_loop)]

use nalgebra::{Matrix3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use wmps::calibration::{
    calibrate, Backend, CalibrationBackend, CalibrationError, CalibrationProblem, Constrained,
    NoiseModel, PenaltyLm, PostureEstimate,
};
use wmps::frames::{Rotation, H, I, T};
use wmps::sensors::{Inclinometer, TiltReading, TiltSensor, ARCSEC};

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

struct Case {
    problem: CalibrationProblem,
}

/// A problem; `sigma_rot` is the 1σ of each posture's rotation (rad), `noise` says
/// whether to draw errors.
fn make(seed: u64, count: usize, mechanical: bool, noisy: bool) -> Case {
    make_with_tilt(seed, count, mechanical, noisy, 0.0)
}

/// As [`make`], with a tilt error of H of 1σ `sigma_h` per axis, common to all postures
/// (δ_n = −R_HT,n ε), declared to the problem through `with_horizontal_tilt`.
fn make_with_tilt(seed: u64, count: usize, mechanical: bool, noisy: bool, sigma_h: f64) -> Case {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let inc = Inclinometer::default();
    let r_ti = truth();
    let noise = NoiseModel::default();
    let sigma_rot = 0.5 * ARCSEC;
    let n01 = Normal::new(0.0, 1.0).unwrap();
    let eps = Vector3::new(n01.sample(&mut rng), n01.sample(&mut rng), 0.0) * sigma_h;
    let mut postures = Vec::new();
    for n in 0..count {
        let r_ht = posture_rotation(&mut rng, n, count);
        let r_hi: Rotation<H, I> = r_ti * r_ht;
        let mut reading = inc.predict(&r_hi).unwrap();
        let mut est = r_ht;
        if noisy {
            reading.alpha += noise.inclinometer * n01.sample(&mut rng);
            reading.beta += noise.inclinometer * n01.sample(&mut rng);
            let d = Vector3::new(
                n01.sample(&mut rng),
                n01.sample(&mut rng),
                n01.sample(&mut rng),
            ) * sigma_rot;
            est = r_ht.retract(&d).retract(&(-(r_ht.matrix() * eps)));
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
    let mut problem = CalibrationProblem::new(postures, mech, inc, noise).unwrap();
    if sigma_h > 0.0 {
        problem = problem
            .with_horizontal_tilt(&(nalgebra::Matrix2::identity() * sigma_h * sigma_h))
            .unwrap();
    }
    Case { problem }
}

fn backends() -> Vec<Box<dyn CalibrationBackend>> {
    Backend::ALL.iter().map(|b| b.instance()).collect()
}

#[test]
fn noise_free_recovery_every_backend() {
    for mech in [false, true] {
        for count in [4, 8, 14] {
            let case = make(7 + count as u64, count, mech, false);
            for b in backends() {
                let rep = calibrate(&case.problem, b.as_ref())
                    .unwrap_or_else(|e| panic!("{} (mech {mech}, N {count}): {e}", b.name()));
                let err = rep.rotation.angle_to(&truth());
                assert!(
                    err < 1e-9,
                    "{} mech {mech} N {count}: error {err:e} rad",
                    b.name()
                );
                assert!(
                    rep.termination.converged(),
                    "{}: {}",
                    b.name(),
                    rep.termination
                );
                assert_eq!(rep.posture_residuals.len(), count);
            }
        }
    }
}

#[test]
fn result_does_not_depend_on_posture_order() {
    for mech in [false, true] {
        let case = make(99, 10, mech, true);
        let order: Vec<usize> = (0..10).rev().collect();
        let re = case.problem.reordered(&order).unwrap();
        for b in backends() {
            let a = calibrate(&case.problem, b.as_ref()).unwrap();
            let c = calibrate(&re, b.as_ref()).unwrap();
            let d = a.rotation.angle_to(&c.rotation);
            assert!(
                d < 1e-10,
                "{} mech {mech}: order changes the result by {d:e}",
                b.name()
            );
        }
    }
}

#[test]
fn degenerate_input_is_refused_with_a_reason() {
    let inc = Inclinometer::default();
    let r_ti = truth();
    // all postures at one tilt (headings differ: u_T identical)
    // R_HT = tilt · Rz(heading): u_T = R_HT e_z is the same for every heading.
    let tilt: Rotation<H, T> = Rotation::rx(1f64.to_radians());
    let same: Vec<PostureEstimate> = (0..6)
        .map(|k| {
            let r_ht: Rotation<H, T> = tilt * Rotation::<H, H>::rz(k as f64);
            PostureEstimate {
                r_ht,
                covariance: Matrix3::identity() * 1e-12,
                reading: inc.predict(&(r_ti * r_ht)).unwrap(),
            }
        })
        .collect();
    let p = CalibrationProblem::new(same, None, inc, NoiseModel::default()).unwrap();
    for b in backends() {
        match calibrate(&p, b.as_ref()) {
            Err(CalibrationError::Degenerate { reason }) => {
                assert!(reason.contains("one tilt"), "{reason}")
            }
            other => panic!("{}: expected Degenerate, got {other:?}", b.name()),
        }
    }
    // too few postures
    let one = make(3, 14, false, false);
    let first = CalibrationProblem::new(
        vec![PostureEstimate {
            r_ht: one.problem.postures()[0].estimate.r_ht,
            covariance: Matrix3::identity() * 1e-12,
            reading: one.problem.postures()[0].estimate.reading,
        }],
        None,
        inc,
        NoiseModel::default(),
    )
    .unwrap();
    for b in backends() {
        assert!(
            matches!(
                calibrate(&first, b.as_ref()),
                Err(CalibrationError::TooFewPostures { got: 1, .. })
            ),
            "{}",
            b.name()
        );
    }
    // a reading out of range, naming the posture
    let bad = CalibrationProblem::new(
        vec![PostureEstimate {
            r_ht: Rotation::identity(),
            covariance: Matrix3::zeros(),
            reading: TiltReading::new(0.5, 0.0),
        }],
        None,
        inc,
        NoiseModel::default(),
    );
    let e = bad.unwrap_err();
    assert!(
        matches!(e, CalibrationError::Reading { posture: 0, .. }),
        "{e}"
    );
    assert!(e.to_string().contains("posture 1"), "{e}");
    let nan = CalibrationProblem::new(
        vec![PostureEstimate {
            r_ht: Rotation::identity(),
            covariance: Matrix3::zeros(),
            reading: TiltReading::new(f64::NAN, 0.0),
        }],
        None,
        inc,
        NoiseModel::default(),
    );
    assert!(nan.is_err());
}

/// The exact minimiser of Σ‖R u_T − u_I‖² on SO(3) (unweighted Wahba, SVD) and, with the
/// mechanical constraint R e_z = u_ca, the closed form φ = atan2(g₂, g₁).
fn exact_minimiser(p: &CalibrationProblem) -> Rotation<T, I> {
    match p.mechanical() {
        None => {
            let mut b = Matrix3::zeros();
            for q in p.postures() {
                b += q.u_i.direction * q.u_t.transpose();
            }
            Rotation::nearest(&b, "B").unwrap()
        }
        Some(m) => {
            // Every R with R e_z = u_ca is R0 Rz(φ); R0 by Gram–Schmidt. Minimise the
            // eq. 10 cost over φ directly: a dense scan, then bisection on its
            // derivative computed from the residuals themselves.
            let u = m.direction;
            let a = if u.x.abs() < 0.9 {
                Vector3::x()
            } else {
                Vector3::y()
            };
            let x = (a - u * u.dot(&a)).normalize();
            let r0 = Matrix3::from_columns(&[x, u.cross(&x), u]);
            let rot = |phi: f64| r0 * Rotation::<T, T>::rz(phi).matrix();
            let cost = |phi: f64| -> f64 {
                p.postures()
                    .iter()
                    .map(|q| (rot(phi) * q.u_t - q.u_i.direction).norm_squared())
                    .sum()
            };
            let deriv = |phi: f64| -> f64 {
                let dz = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0);
                let dr = r0 * Rotation::<T, T>::rz(phi).matrix() * dz;
                p.postures()
                    .iter()
                    .map(|q| 2.0 * (rot(phi) * q.u_t - q.u_i.direction).dot(&(dr * q.u_t)))
                    .sum()
            };
            let n = 36_000;
            let best = (0..n)
                .map(|k| -std::f64::consts::PI + std::f64::consts::TAU * k as f64 / n as f64)
                .min_by(|a, b| cost(*a).total_cmp(&cost(*b)))
                .unwrap();
            let (mut lo, mut hi) = (best - 2e-3, best + 2e-3);
            assert!(deriv(lo) < 0.0 && deriv(hi) > 0.0);
            for _ in 0..200 {
                let mid = 0.5 * (lo + hi);
                if deriv(mid) < 0.0 {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            Rotation::from_matrix(&rot(0.5 * (lo + hi))).unwrap()
        }
    }
}

#[test]
fn constrained_reaches_the_exact_constrained_minimiser() {
    for mech in [false, true] {
        for seed in 0..5 {
            let case = make(1000 + seed, 12, mech, true);
            let exact = exact_minimiser(&case.problem);
            let rep = calibrate(&case.problem, &Constrained::default()).unwrap();
            assert!(rep.termination.converged(), "{}", rep.termination);
            let d = rep.rotation.angle_to(&exact);
            assert!(
                d < 1e-9,
                "mech {mech} seed {seed}: {d:e} rad from the exact minimiser"
            );
            if mech {
                let col = rep.rotation.z_image();
                let u = case.problem.mechanical().unwrap().direction;
                assert!(
                    (col - u).norm() < 1e-12,
                    "mechanical constraint held exactly"
                );
            }
        }
    }
}

#[test]
fn penalty_lm_approaches_the_constrained_minimiser_as_penalties_grow() {
    for mech in [false, true] {
        let case = make(4242, 12, mech, true);
        let exact = exact_minimiser(&case.problem);
        let mut last = f64::INFINITY;
        for k in [1.0, 1e2, 1e4, 1e6, 1e8] {
            let b = PenaltyLm {
                orthonormality_penalty: k,
                mechanical_penalty: k,
                ..PenaltyLm::default()
            };
            let rep = calibrate(&case.problem, &b).unwrap();
            let d = rep.rotation.angle_to(&exact);
            if mech {
                // the distance shrinks with the mechanical penalty N
                assert!(
                    d <= last * 1.01 + 1e-12,
                    "mech: M=N={k}: {d:e} after {last:e}"
                );
            }
            last = d;
        }
        assert!(
            last < 1e-9,
            "mech {mech}: at M = N = 1e8 still {last:e} rad away"
        );
    }
}

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

#[test]
fn every_backend_spread_matches_its_sigma_and_optimal_is_best() {
    // 400 seeded trials: the rms error of each backend against its own predicted σ
    // (sampling error of an rms from 400 trials ≈ 3.5 %, so 15 % is > 4σ), with a
    // common tilt error of H of 1″ per axis that no number of postures averages away.
    let trials = 400;
    let sigma_h = 1.0 * ARCSEC;
    for mech in [false, true] {
        let mut errs = vec![vec![[0.0f64; 3]; trials]; 4];
        let mut predicted = [[0.0f64; 3]; 4];
        for t in 0..trials {
            let case = make_with_tilt(
                50_000 + t as u64 + if mech { 100_000 } else { 0 },
                14,
                mech,
                true,
                sigma_h,
            );
            let e0 = truth().euler_zyx();
            for (k, b) in Backend::ALL.iter().enumerate() {
                let rep = calibrate(&case.problem, b.instance().as_ref()).unwrap();
                assert!(rep.termination.converged(), "{b}: {}", rep.termination);
                let e = rep.euler;
                errs[k][t] = [
                    wrap(e.roll - e0.roll),
                    wrap(e.pitch - e0.pitch),
                    wrap(e.yaw - e0.yaw),
                ];
                let s = rep.sigma.unwrap();
                predicted[k][0] += s.roll.powi(2) / trials as f64;
                predicted[k][1] += s.pitch.powi(2) / trials as f64;
                predicted[k][2] += s.yaw.powi(2) / trials as f64;
            }
        }
        let rms = |k: usize, a: usize| {
            (errs[k].iter().map(|e| e[a] * e[a]).sum::<f64>() / trials as f64).sqrt()
        };
        for a in 0..3 {
            for k in 0..4 {
                let (spread, pred) = (rms(k, a), predicted[k][a].sqrt());
                assert!(
                    (spread / pred - 1.0).abs() < 0.15,
                    "{} mech {mech} axis {a}: spread {:.3}″ vs predicted {:.3}″",
                    Backend::ALL[k],
                    spread / ARCSEC,
                    pred / ARCSEC
                );
            }
            let s_opt = rms(3, a);
            for k in 0..3 {
                // not worse than any other backend, within the sampling error of the
                // difference (the errors are strongly correlated: shared data)
                assert!(
                    s_opt <= rms(k, a) * 1.05,
                    "mech {mech} axis {a}: optimal {:.3}″ worse than {} {:.3}″",
                    s_opt / ARCSEC,
                    Backend::ALL[k],
                    rms(k, a) / ARCSEC
                );
            }
        }
    }
}

#[test]
fn one_backend_can_start_another() {
    use wmps::calibration::{Chain, Optimal};
    let case = make(777, 10, true, true);
    let direct = calibrate(&case.problem, &Optimal::default()).unwrap();
    let chain = Chain {
        first: Box::new(Constrained::default()),
        then: Box::new(Optimal::default()),
    };
    let chained = calibrate(&case.problem, &chain).unwrap();
    assert_eq!(chained.backend, "optimal");
    assert!(chained.rotation.angle_to(&direct.rotation) < 1e-10);
    // penalty-lm started from constrained's result (not its own linear start)
    let lm = Chain {
        first: Box::new(Constrained::default()),
        then: Box::new(PenaltyLm::default()),
    };
    let a = calibrate(&case.problem, &lm).unwrap();
    let b = calibrate(&case.problem, &PenaltyLm::default()).unwrap();
    assert!(a.rotation.angle_to(&b.rotation) < 1e-10);
    // from a far start, optimal still converges to its own minimiser
    let far = direct.rotation.retract(&Vector3::new(0.1, -0.15, 0.2));
    let from_far = Optimal::default()
        .solve_from(&case.problem, Some(&far))
        .unwrap();
    assert!(from_far.termination.converged(), "{}", from_far.termination);
    assert!(from_far.rotation.angle_to(&direct.rotation) < 1e-10);
}

#[test]
fn the_report_shows_what_a_hard_mechanical_constraint_costs() {
    // Held exactly, the adjustment pins roll and pitch to its own 2″; weighted, it helps.
    let case = make(31337, 14, true, true);
    let opt = calibrate(&case.problem, Backend::Optimal.instance().as_ref()).unwrap();
    let con = calibrate(&case.problem, Backend::Constrained.instance().as_ref()).unwrap();
    let (so, sc) = (opt.sigma.unwrap(), con.sigma.unwrap());
    let mech = case.problem.noise().mechanical_adjustment;
    assert!(
        (sc.roll / mech - 1.0).abs() < 0.1 && (sc.pitch / mech - 1.0).abs() < 0.1,
        "{sc:?}"
    );
    assert!(
        so.roll < 0.5 * sc.roll && so.pitch < 0.5 * sc.pitch,
        "{so:?} vs {sc:?}"
    );
    assert!(con
        .warnings
        .iter()
        .any(|w| w.contains("held as a constraint")));
    assert!(opt.warnings.is_empty(), "{:?}", opt.warnings);
    // and without it the optimal σ is larger than with it
    let free = calibrate(
        &case.problem.without_mechanical(),
        Backend::Optimal.instance().as_ref(),
    )
    .unwrap();
    let sf = free.sigma.unwrap();
    assert!(
        so.roll < sf.roll && so.pitch < sf.pitch && so.yaw <= sf.yaw * 1.0001,
        "{so:?} vs {sf:?}"
    );
}

#[test]
fn poor_yaw_geometry_is_reported() {
    // two postures: yaw is determined, but poorly — the report says so
    let case = make(5150, 2, false, true);
    let rep = calibrate(&case.problem, Backend::Optimal.instance().as_ref()).unwrap();
    assert!(rep.observability.yaw_sigma_floor > wmps::calibration::WARN_YAW_SIGMA);
    assert!(
        rep.warnings
            .iter()
            .any(|w| w.contains("yaw is poorly determined")),
        "{:?}",
        rep.warnings
    );
    // fourteen: no warning
    let good = make(5151, 14, false, true);
    let rep = calibrate(&good.problem, Backend::Optimal.instance().as_ref()).unwrap();
    assert!(rep.warnings.is_empty(), "{:?}", rep.warnings);
}
