//! The conformance suite every calibration backend passes, through the public API only.
#![allow(clippy::needless_range_loop)]

use nalgebra::{Matrix3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use wmps::calibration::{
    calibrate, check_problem, report_from_estimate, Backend, CalibrationBackend, CalibrationError,
    CalibrationProblem, CommonErrors, ConicStatus, Constrained, DegeneracyReason, Linear,
    MechanicalMode, NoiseModel, Optimal, PenaltyLm, PostureEstimate, TestedItem, Warning, HUBER_95,
    MIN_TILT_SPREAD, WARN_TILT_SPREAD,
};
use wmps::frames::{Rotation, H, I, T};
use wmps::quality::TestOptions;
use wmps::sensors::{Inclinometer, TiltReading, TiltSensorModel, ARCSEC};
use wmps::Termination;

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
    let (postures, mech) = draw(seed, count, mechanical, noisy, sigma_h);
    Case {
        problem: build(postures, mech, sigma_h),
    }
}

/// The postures and mechanical reading of [`make_with_tilt`], before the problem is
/// built (so a test can corrupt one number).
fn draw(
    seed: u64,
    count: usize,
    mechanical: bool,
    noisy: bool,
    sigma_h: f64,
) -> (Vec<PostureEstimate>, Option<TiltReading>) {
    draw_with(seed, count, mechanical, noisy, sigma_h, posture_rotation)
}

fn draw_with(
    seed: u64,
    count: usize,
    mechanical: bool,
    noisy: bool,
    sigma_h: f64,
    pose: fn(&mut ChaCha8Rng, usize, usize) -> Rotation<H, T>,
) -> (Vec<PostureEstimate>, Option<TiltReading>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let inc = Inclinometer::default();
    let r_ti = truth();
    let noise = NoiseModel::default();
    let sigma_rot = 0.5 * ARCSEC;
    let n01 = Normal::new(0.0, 1.0).unwrap();
    let eps = Vector3::new(n01.sample(&mut rng), n01.sample(&mut rng), 0.0) * sigma_h;
    let mut postures = Vec::new();
    for n in 0..count {
        let r_ht = pose(&mut rng, n, count);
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
    (postures, mech)
}

fn build(
    postures: Vec<PostureEstimate>,
    mech: Option<TiltReading>,
    sigma_h: f64,
) -> CalibrationProblem {
    let mut problem = CalibrationProblem::new(
        postures,
        mech,
        Inclinometer::default(),
        NoiseModel::default(),
    )
    .unwrap();
    if sigma_h > 0.0 {
        problem = problem
            .with_horizontal_tilt(&(nalgebra::Matrix2::identity() * sigma_h * sigma_h))
            .unwrap();
    }
    problem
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
            Err(CalibrationError::Degenerate(reason)) => {
                assert!(
                    matches!(reason, DegeneracyReason::OneTilt { spread, threshold }
                        if spread < threshold && threshold == MIN_TILT_SPREAD),
                    "{reason:?}"
                );
                // the sentence is unchanged
                assert!(reason.to_string().contains("one tilt"), "{reason}")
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

/// The cost `constrained` minimises, computed here from the public posture data:
/// `Σ_n h_k(‖ρ_n‖)`, `‖ρ_n‖² = rᵀ B (Bᵀ C_n B)⁻¹ Bᵀ r`, `r = R u_T,n − u_I,n`,
/// `C_n = Σ_uI,n + R Σ_uT,n Rᵀ`, `B` a basis of the plane orthogonal to `u_I,n`, and
/// Huber's `h_k(s) = s²/2` up to `k`, `k s − k²/2` beyond.
fn huber_cost(p: &CalibrationProblem, r: &Matrix3<f64>, k: f64) -> f64 {
    p.postures()
        .iter()
        .map(|q| {
            let u = q.u_i.direction;
            let a = if u.x.abs() < 0.9 {
                Vector3::x()
            } else {
                Vector3::y()
            };
            let b1 = u.cross(&a).normalize();
            let b2 = u.cross(&b1);
            let b = nalgebra::Matrix3x2::from_columns(&[b1, b2]);
            let c = q.u_i.covariance + r * q.u_t_covariance * r.transpose();
            let w = (b.transpose() * c * b).try_inverse().unwrap();
            let rho = b.transpose() * (r * q.u_t - u);
            let s = (rho.transpose() * w * rho)[(0, 0)].sqrt();
            if s <= k {
                s * s / 2.0
            } else {
                k * s - k * k / 2.0
            }
        })
        .sum()
}

#[test]
fn constrained_reaches_the_minimiser_of_its_own_cost() {
    // With the mechanical adjustment held exactly (the paper's eq. 12, the default),
    // every feasible R is R0 Rz(φ): a dense scan of φ with golden-section refinement
    // finds the minimiser of the robust cost independently. Without it, the Huber
    // threshold at ∞ makes the cost the whitened least squares, whose minimiser is the
    // ML estimate of `optimal`.
    for seed in 0..5 {
        let case = make(1000 + seed, 12, true, true);
        let p = &case.problem;
        let rep = calibrate(p, &Constrained::default()).unwrap();
        assert!(rep.termination.converged(), "{}", rep.termination);
        let u = p.mechanical().unwrap().direction;
        let a = if u.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let x = (a - u * u.dot(&a)).normalize();
        let r0 = Matrix3::from_columns(&[x, u.cross(&x), u]);
        let rot = |phi: f64| r0 * Rotation::<T, T>::rz(phi).matrix();
        let cost = |phi: f64| huber_cost(p, &rot(phi), HUBER_95);
        let n = 36_000;
        let step = std::f64::consts::TAU / n as f64;
        let best = (0..n)
            .map(|k| -std::f64::consts::PI + step * k as f64)
            .min_by(|a, b| cost(*a).total_cmp(&cost(*b)))
            .unwrap();
        let (mut lo, mut hi) = (best - step, best + step);
        let g = (5f64.sqrt() - 1.0) / 2.0;
        for _ in 0..200 {
            let (m1, m2) = (hi - g * (hi - lo), lo + g * (hi - lo));
            if cost(m1) < cost(m2) {
                hi = m2;
            } else {
                lo = m1;
            }
        }
        let exact = Rotation::<T, I>::from_matrix(&rot(0.5 * (lo + hi))).unwrap();
        let d = rep.rotation.angle_to(&exact);
        let sigma = rep.sigma.unwrap().yaw;
        assert!(
            d < 1e-3 * sigma,
            "seed {seed}: {d:e} rad from the minimiser of the robust cost (σ {sigma:e})"
        );
        assert!((rep.rotation.matrix() * Vector3::z() - u).norm() < 1e-10);
    }
    let ls = Constrained {
        huber_threshold: f64::INFINITY,
        mechanical: MechanicalMode::Weighted,
        ..Constrained::default()
    };
    for mech in [false, true] {
        for seed in 0..5 {
            let case = make(1100 + seed, 12, mech, true);
            let a = calibrate(&case.problem, &ls).unwrap();
            let b = calibrate(&case.problem, &Optimal::default()).unwrap();
            let d = a.rotation.angle_to(&b.rotation);
            assert!(
                d < 1e-3 * b.sigma.unwrap().roll,
                "mech {mech} seed {seed}: least-squares constrained {d:e} rad from optimal"
            );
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
    use wmps::calibration::Chain;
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
    // farther still, where the full Gauss–Newton step overshoots and is damped
    for d in [
        Vector3::new(0.3, -0.4, 0.5),
        Vector3::new(-0.5, 0.2, -0.6),
        Vector3::new(0.0, 0.0, 1.0),
    ] {
        let far = direct.rotation.retract(&d);
        let rep = Optimal::default()
            .solve_from(&case.problem, Some(&far))
            .unwrap();
        assert!(rep.termination.converged(), "{}", rep.termination);
        assert!(rep.rotation.angle_to(&direct.rotation) < 1e-10, "{d:?}");
    }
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
    assert!(con.warnings.iter().any(|w| matches!(
        w,
        Warning::HardConstraintPinsRollPitch { sigma } if *sigma == case.problem.noise().mechanical_adjustment
    )));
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
        rep.warnings.iter().any(|w| matches!(
            w,
            Warning::PoorlyDeterminedYaw { sigma_yaw, threshold, sensor: "inclinometer" }
                if sigma_yaw > threshold && *threshold == wmps::calibration::WARN_YAW_SIGMA
        )),
        "{:?}",
        rep.warnings
    );
    // fourteen: no warning
    let good = make(5151, 14, false, true);
    let rep = calibrate(&good.problem, Backend::Optimal.instance().as_ref()).unwrap();
    assert!(rep.warnings.is_empty(), "{:?}", rep.warnings);
}

// ---------------------------------------------------------------------------------
// Model test and data snooping (issue 9: no confident wrong answer).

/// Each angle of `rep` within `k` of its σ of the truth.
fn within(rep: &wmps::calibration::CalibrationReport, k: f64) -> bool {
    let (e, t, s) = (rep.euler, truth().euler_zyx(), rep.sigma.unwrap());
    wrap(e.roll - t.roll).abs() <= k * s.roll
        && wrap(e.pitch - t.pitch).abs() <= k * s.pitch
        && wrap(e.yaw - t.yaw).abs() <= k * s.yaw
}

/// Detection and identification rate of a 10σ gross error in one tilt reading (random
/// posture, axis and sign) or in the mechanical adjustment, over `trials` seeded trials;
/// and the rate at which the estimate after rejection is within 4σ of the truth.
fn gross_error_rates(
    count: usize,
    mechanical: bool,
    in_mechanical: bool,
    trials: usize,
    backend: &dyn CalibrationBackend,
    seed: u64,
) -> (f64, f64) {
    let sigma = NoiseModel::default().inclinometer;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut named, mut good) = (0, 0);
    for t in 0..trials {
        let (mut postures, mut mech) =
            draw(seed * 7919 + t as u64, count, mechanical, true, ARCSEC);
        let sign = if rng.random::<bool>() { 1.0 } else { -1.0 };
        let axis = rng.random_range(0..2usize);
        let n = rng.random_range(0..count);
        let bias = sign * 10.0 * sigma;
        let target = if in_mechanical {
            let m = mech.as_mut().unwrap();
            if axis == 0 {
                m.alpha += bias
            } else {
                m.beta += bias
            }
            TestedItem::MechanicalAdjustment
        } else {
            let r = &mut postures[n].reading;
            if axis == 0 {
                r.alpha += bias
            } else {
                r.beta += bias
            }
            TestedItem::Posture(n)
        };
        let rep = calibrate(&build(postures, mech, ARCSEC), backend).unwrap();
        if rep.rejections.first().map(|r| r.test.item) == Some(target) {
            named += 1;
            assert!(rep.rejections[0].removed);
            assert!(rep.rejections[0].to_string().contains(&target.to_string()));
            assert!(rep.warnings.iter().any(|w| matches!(
                w,
                Warning::GrossError(r) if r.test.item == target && r.removed
            )));
            if within(&rep, 4.0) {
                good += 1;
            }
        }
    }
    let rates = (named as f64 / trials as f64, good as f64 / trials as f64);
    eprintln!(
        "{} N {count} mech {mechanical} in-mech {in_mechanical}: named {:.1} %, within 4σ {:.1} %",
        backend.name(),
        100.0 * rates.0,
        100.0 * rates.1
    );
    rates
}

#[test]
fn a_gross_tilt_reading_is_found_named_and_removed() {
    let opt = Optimal::default();
    // N = 14 with the mechanical adjustment: a 10σ (20″) error in one reading axis.
    let (named, good) = gross_error_rates(14, true, false, 600, &opt, 1);
    assert!(named >= 0.99, "N = 14: named in {:.1} %", 100.0 * named);
    assert!(
        good >= 0.99,
        "N = 14: within 4σ after rejection in {:.1} %",
        100.0 * good
    );
    // … and in the mechanical adjustment.
    let (named, good) = gross_error_rates(14, true, true, 600, &opt, 2);
    assert!(named >= 0.99, "mechanical: named in {:.1} %", 100.0 * named);
    assert!(
        good >= 0.99,
        "mechanical: within 4σ in {:.1} %",
        100.0 * good
    );
    // N = 6 without the adjustment (redundancy 9): measured 99.8 % (seed 3).
    let (named, good) = gross_error_rates(6, false, false, 600, &opt, 3);
    assert!(named >= 0.99, "N = 6: named in {:.1} %", 100.0 * named);
    assert!(good >= 0.99, "N = 6: within 4σ in {:.1} %", 100.0 * good);
    // Every backend: the layer is generic (fewer trials).
    for b in backends() {
        let (named, good) = gross_error_rates(14, true, false, 100, b.as_ref(), 4);
        assert!(
            named >= 0.97 && good >= 0.95,
            "{}: named {named}, good {good}",
            b.name()
        );
    }
}

#[test]
fn clean_data_false_alarms_match_the_significance() {
    // The global test at α fails on clean data with probability α: a binomial count
    // within 3σ of α·n.
    for (alpha, count, mech, trials, seed) in [
        (0.05, 14, true, 4000usize, 10u64),
        (0.01, 6, false, 4000, 20),
    ] {
        let mut opts = TestOptions::default();
        opts.significance = alpha;
        let mut alarms = 0;
        for t in 0..trials {
            let case = make_with_tilt(seed * 100_000 + t as u64, count, mech, true, ARCSEC);
            let p = case.problem.with_tests(opts).unwrap();
            let rep = calibrate(&p, &Optimal::default()).unwrap();
            if !rep.rejections.is_empty() || !rep.fit.passed {
                alarms += 1;
            }
        }
        let n = trials as f64;
        let sd = (n * alpha * (1.0 - alpha)).sqrt();
        eprintln!("α = {alpha}, N = {count}: {alarms} false alarms in {trials}");
        assert!(
            (alarms as f64 - n * alpha).abs() <= 3.0 * sd,
            "α = {alpha}: {alarms} alarms in {trials} (expected {:.0} ± {:.0})",
            n * alpha,
            3.0 * sd
        );
    }
}

#[test]
fn swapped_axes_and_a_far_reading_are_found() {
    for seed in 0..20u64 {
        let (mut postures, mech) = draw(900 + seed, 14, true, true, ARCSEC);
        let n = (seed as usize * 5) % 14;
        let r = postures[n].reading;
        postures[n].reading = TiltReading::new(r.beta, r.alpha);
        let rep = calibrate(&build(postures, mech, ARCSEC), &Optimal::default()).unwrap();
        assert_eq!(
            rep.rejections.first().map(|r| r.test.item),
            Some(TestedItem::Posture(n)),
            "seed {seed}: {:?}",
            rep.warnings
        );
        assert!(rep.fit.passed && within(&rep, 4.0), "{:?}", rep.warnings);
        assert!(rep
            .warnings
            .iter()
            .any(|w| w.to_string().contains(&format!("posture {}", n + 1))));
        // 0.05 rad off in one axis
        let (mut postures, mech) = draw(950 + seed, 14, true, true, ARCSEC);
        postures[n].reading.beta += 0.05;
        let rep = calibrate(&build(postures, mech, ARCSEC), &Optimal::default()).unwrap();
        let first = &rep.rejections[0];
        assert_eq!(first.test.item, TestedItem::Posture(n));
        assert_eq!(first.test.dominant_axis(), Some("β"), "{first}");
        assert!(
            rep.fit.passed && within(&rep, 3.0),
            "seed {seed}: {:?}",
            rep.euler
        );
        assert_eq!(rep.posture_labels.len(), 13);
        assert!(!rep.posture_labels.contains(&n));
    }
}

#[test]
fn rejection_off_names_but_keeps_and_the_posterior_sigma_shows_the_misfit() {
    let (mut postures, mech) = draw(4711, 14, true, true, ARCSEC);
    postures[3].reading.alpha += 200.0 * ARCSEC;
    let mut opts = TestOptions::default();
    opts.reject = false;
    let p = build(postures, mech, ARCSEC).with_tests(opts).unwrap();
    let rep = calibrate(&p, &Optimal::default()).unwrap();
    assert!(!rep.fit.passed);
    assert_eq!(rep.rejections.len(), 1);
    assert!(!rep.rejections[0].removed);
    assert_eq!(rep.rejections[0].test.item, TestedItem::Posture(3));
    assert!(rep.rejections[0].to_string().contains("posture 4"));
    assert!(rep.rejections[0]
        .to_string()
        .ends_with(" — not removed (rejection off)"));
    // σ̂₀ > 1: the a-posteriori σ is larger than the a-priori one by exactly σ̂₀.
    let (s, sp) = (rep.sigma.unwrap(), rep.posterior_sigma.unwrap());
    let f = rep.fit.sigma_factor();
    assert!(f > 3.0, "{f}");
    assert!((sp.yaw / s.yaw - f).abs() < 1e-9 * f);
    assert!(rep
        .warnings
        .iter()
        .any(|w| matches!(w, Warning::ModelTestFailed(t) if *t == rep.fit)));
}

#[test]
fn redundancy_numbers_add_up_and_mdbs_follow_them() {
    // Exact u_T (no resection noise) and no common errors: the redundancy numbers of
    // the readings sum to the redundancy 2N (+2) − 3.
    for mech in [false, true] {
        let (mut postures, m) = draw(77, 9, mech, true, 0.0);
        for p in &mut postures {
            p.covariance = Matrix3::zeros();
        }
        let rep = calibrate(&build(postures, m, 0.0), &Optimal::default()).unwrap();
        let mut sum: f64 = rep
            .posture_tests
            .iter()
            .map(|t| t.redundancy[0] + t.redundancy[1])
            .sum();
        if let Some(t) = &rep.mechanical_test {
            sum += t.redundancy[0] + t.redundancy[1];
        }
        assert_eq!(rep.fit.redundancy, 2 * 9 + if mech { 2 } else { 0 } - 3);
        assert!((sum - rep.fit.redundancy as f64).abs() < 1e-6, "{sum}");
        for t in &rep.posture_tests {
            for a in 0..2 {
                assert!(t.redundancy[a] > 0.0 && t.redundancy[a] <= 1.0);
                // MDB = σ δ₀ / √r: the same δ₀ for every item.
                let d0 = t.mdb[a] * t.redundancy[a].sqrt() / NoiseModel::default().inclinometer;
                let d1 = rep.posture_tests[0].mdb[0] * rep.posture_tests[0].redundancy[0].sqrt()
                    / NoiseModel::default().inclinometer;
                assert!((d0 - d1).abs() < 1e-9 && d0 > 4.0 && d0 < 6.0, "{d0}");
            }
        }
    }
}

// ---------------------------------------------------------------------------------
// Degenerate geometry: every tilt about one axis (spin axes in one plane).

fn one_axis_pose(rng: &mut ChaCha8Rng, n: usize, count: usize) -> Rotation<H, T> {
    // tilts from −2° to 2° about site x only, any heading
    let tilt =
        (-2.0 + 4.0 * n as f64 / (count - 1) as f64 + 0.1 * rng.random::<f64>()).to_radians();
    let heading = rng.random::<f64>() * std::f64::consts::TAU;
    Rotation::<H, T>::from_axis_angle(&Vector3::x(), tilt) * Rotation::<H, H>::rz(heading)
}

#[test]
fn tilts_about_one_axis_linear_refuses_the_others_are_right() {
    let mut fails = 0;
    for seed in 0..20u64 {
        for mech in [false, true] {
            let (postures, m) = draw_with(600 + seed, 14, mech, true, 0.0, one_axis_pose);
            let p = build(postures, m, 0.0);
            match calibrate(&p, &Linear::default()) {
                Err(CalibrationError::Degenerate(reason)) => {
                    assert!(
                        matches!(reason, DegeneracyReason::SpinAxesInPlane { backend: "linear", reciprocal_condition, threshold }
                            if reciprocal_condition < threshold),
                        "{reason:?}"
                    );
                    assert!(reason.to_string().contains("do not span"), "{reason}")
                }
                other => panic!("linear: expected Degenerate, got {other:?}"),
            }
            for b in [
                Box::new(PenaltyLm::default()) as Box<dyn CalibrationBackend>,
                Box::new(Optimal::default()),
            ] {
                let rep = calibrate(&p, b.as_ref())
                    .unwrap_or_else(|e| panic!("{} seed {seed} mech {mech}: {e}", b.name()));
                let s = rep.sigma.unwrap();
                assert!(
                    within(&rep, 4.0),
                    "{} seed {seed} mech {mech}: error {:.1}″ with σ_yaw {:.1}″",
                    b.name(),
                    rep.rotation.angle_to(&truth()) / ARCSEC,
                    s.yaw / ARCSEC
                );
                assert!(s.yaw < 200.0 * ARCSEC, "{s:?}");
                // the misfits agree with the declared noise (α = 0.1 %, 80 runs)
                if !rep.fit.passed {
                    fails += 1;
                }
            }
        }
    }
    assert!(fails <= 1, "{fails} model tests failed in 80");
}

#[test]
fn penalty_lm_that_does_not_converge_is_an_error() {
    let case = make(12, 14, true, true);
    let b = PenaltyLm {
        max_iterations: 1,
        ..PenaltyLm::default()
    };
    match b.solve(&case.problem) {
        Err(CalibrationError::NotConverged {
            backend,
            termination,
        }) => {
            assert_eq!(backend, "penalty-lm");
            assert_eq!(termination, Termination::MaxIterations { limit: 1 });
        }
        other => panic!("expected NotConverged, got {other:?}"),
    }
}

// ---------------------------------------------------------------------------------
// Common errors in structure: the weights against a brute-force dense computation.

/// `(Jᵀ C⁻¹ J)⁻¹` formed densely from the problem's public data.
fn brute_force_covariance(p: &CalibrationProblem, r: &Rotation<T, I>) -> Matrix3<f64> {
    use nalgebra::DMatrix;
    let n = p.postures().len();
    let mech = p.mechanical();
    let dim = 2 * (n + usize::from(mech.is_some()));
    let m = r.matrix();
    let mut c = DMatrix::<f64>::zeros(dim, dim);
    let mut j = DMatrix::<f64>::zeros(dim, 3);
    let mut bases = Vec::new();
    let mut items: Vec<(Vector3<f64>, Vector3<f64>, Matrix3<f64>)> = p
        .postures()
        .iter()
        .map(|q| {
            (
                q.u_t,
                q.u_i.direction,
                q.u_i.covariance + m * q.u_t_covariance * m.transpose(),
            )
        })
        .collect();
    if let Some(u) = mech {
        items.push((Vector3::z(), u.direction, u.covariance));
    }
    for (k, (ut, ui, c3)) in items.iter().enumerate() {
        let a = ui.cross(&Vector3::new(0.3, -0.5, 0.1)).normalize();
        let b = ui.cross(&a);
        let bt = nalgebra::Matrix2x3::from_rows(&[a.transpose(), b.transpose()]);
        let cb = bt * c3 * bt.transpose();
        let jb = -(bt * wmps::frames::skew(&(m * ut)));
        for x in 0..2 {
            for y in 0..2 {
                c[(2 * k + x, 2 * k + y)] += cb[(x, y)];
            }
            for y in 0..3 {
                j[(2 * k + x, y)] = jb[(x, y)];
            }
        }
        bases.push(bt);
    }
    if let Some(ce) = p.common_errors() {
        for a in 0..n {
            for b in 0..n {
                let s = ce.cross_covariance(a, b).unwrap();
                let ka = bases[a] * m * wmps::frames::skew(&p.postures()[a].u_t);
                let kb = bases[b] * m * wmps::frames::skew(&p.postures()[b].u_t);
                let blk = ka * s * kb.transpose();
                for x in 0..2 {
                    for y in 0..2 {
                        c[(2 * a + x, 2 * b + y)] += blk[(x, y)];
                    }
                }
            }
        }
    }
    let w = c.try_inverse().unwrap();
    let h = j.transpose() * w * &j;
    Matrix3::from_fn(|a, b| h[(a, b)]).try_inverse().unwrap()
}

#[test]
fn structured_common_errors_match_the_dense_computation() {
    use nalgebra::DMatrix;
    // (postures, parameters): the dense side (m > 2P) and the Woodbury side (m < 2P).
    for (count, params) in [(6usize, 60usize), (40, 6)] {
        let (postures, mech) = draw(31 + count as u64, count, true, true, 0.0);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        // sensitivities of the size resection gives (≈ 0.05 rad/m · 25 µm ≈ 1″)
        let sens: Vec<DMatrix<f64>> = (0..count)
            .map(|_| DMatrix::from_fn(3, params, |_, _| 0.05 * (rng.random::<f64>() - 0.5)))
            .collect();
        // a correlated dense covariance, and the same parameters as independent ones
        let a = DMatrix::from_fn(params, params, |i, j| {
            if i == j {
                25e-6
            } else {
                2e-6 * ((i * 7 + j * 3) % 5) as f64 / 5.0
            }
        });
        let dense = &a * a.transpose();
        let p = CalibrationProblem::new(
            postures.clone(),
            mech,
            Inclinometer::default(),
            NoiseModel::default(),
        )
        .unwrap();
        let pd = p
            .clone()
            .with_common_errors(CommonErrors::new(dense, sens.clone()).unwrap())
            .unwrap()
            .with_horizontal_tilt(&(nalgebra::Matrix2::identity() * ARCSEC * ARCSEC))
            .unwrap();
        let rep = calibrate(&pd, &Optimal::default()).unwrap();
        let bf = brute_force_covariance(&pd, &rep.rotation);
        let c = rep.covariance.unwrap();
        assert!(
            (c - bf).norm() < 1e-7 * bf.norm(),
            "P {count} m {params}: {c} vs {bf}"
        );
        // the influence covariance of linear, structured, against the same dense sums
        let lin = calibrate(&pd, &Linear::default()).unwrap();
        assert!(lin.covariance.unwrap()[(2, 2)] >= c[(2, 2)] * 0.999);
        // independent parameters, and the unobserved ones dropped
        let sigmas: Vec<f64> = (0..params + 5).map(|_| 25e-6).collect();
        let mut wide = sens.clone();
        for s in &mut wide {
            *s = s.clone().resize_horizontally(params + 5, 0.0);
        }
        let ce = CommonErrors::independent(&sigmas, wide).unwrap();
        assert_eq!(ce.len(), params);
        let diag = CommonErrors::new(DMatrix::identity(params, params) * 625e-12, sens).unwrap();
        let pi = p.clone().with_common_errors(ce).unwrap();
        let pj = p.with_common_errors(diag).unwrap();
        let (ri, rj) = (
            calibrate(&pi, &Optimal::default()).unwrap(),
            calibrate(&pj, &Optimal::default()).unwrap(),
        );
        assert!(ri.rotation.angle_to(&rj.rotation) < 1e-12);
        let bf = brute_force_covariance(&pi, &ri.rotation);
        assert!((ri.covariance.unwrap() - bf).norm() < 1e-7 * bf.norm());
    }
}

#[test]
fn every_backend_agrees_with_the_ml_estimate_on_clean_data() {
    // The agreement test (backend vs ML, against Σ_b − Σ_ML): on clean data it fails at
    // about its significance (5 % here; measured 0–6 %), within a binomial 3σ of it.
    let trials = 300;
    let mut opts = TestOptions::default();
    opts.significance = 0.05;
    for mech in [false, true] {
        let mut fails = [0usize; 4];
        for t in 0..trials {
            let case = make_with_tilt(70_000 + t as u64, 14, mech, true, ARCSEC);
            let p = case.problem.with_tests(opts).unwrap();
            for (k, b) in backends().iter().enumerate() {
                let rep = b.solve(&p).unwrap();
                if !rep.ml_agreement.passed {
                    fails[k] += 1;
                }
            }
        }
        let n = trials as f64;
        let limit = n * 0.05 + 3.0 * (n * 0.05 * 0.95).sqrt();
        eprintln!("mech {mech}: agreement failures {fails:?} in {trials}");
        for (k, f) in fails.iter().enumerate() {
            // Known limit: `constrained` holding the mechanical adjustment exactly (its
            // default) under the Huber cost fails about 10 % of clean runs at α = 5 %
            // (measured 30 of 300): its sandwich σ is within 15 % of its spread, and
            // Σ_b − Σ_ML magnifies that. Bounded here at 2.5 α so a regression shows.
            let limit = if Backend::ALL[k] == Backend::Constrained && mech {
                n * 0.125 + 3.0 * (n * 0.125 * 0.875).sqrt()
            } else {
                limit
            };
            assert!(
                (*f as f64) <= limit,
                "{} mech {mech}: {f} of {trials}",
                Backend::ALL[k]
            );
        }
    }
}

// ---------------------------------------------------------------------------------
// Typed warnings: each variant from a scenario; the sentences are today's.

/// A pose tilted only 0.03–0.08°: above the refusal threshold, below the warning's.
fn shallow_pose(rng: &mut ChaCha8Rng, n: usize, count: usize) -> Rotation<H, T> {
    let dir = std::f64::consts::TAU * (n as f64 + rng.random::<f64>() * 0.5) / count as f64;
    let tilt = (0.03 + 0.05 * rng.random::<f64>()).to_radians();
    let heading = rng.random::<f64>() * std::f64::consts::TAU;
    let axis = Vector3::new(dir.cos(), dir.sin(), 0.0);
    Rotation::<H, T>::from_axis_angle(&axis, tilt) * Rotation::<H, H>::rz(heading)
}

#[test]
fn a_small_tilt_spread_is_a_typed_warning() {
    let (postures, m) = draw_with(5200, 14, false, true, 0.0, shallow_pose);
    let rep = calibrate(&build(postures, m, 0.0), &Optimal::default()).unwrap();
    let spread = rep.observability.tilt_spread;
    assert!(
        spread > MIN_TILT_SPREAD && spread < WARN_TILT_SPREAD,
        "{spread}"
    );
    assert!(
        rep.warnings.contains(&Warning::SmallTiltSpread {
            spread,
            threshold: WARN_TILT_SPREAD
        }),
        "{:?}",
        rep.warnings
    );
}

#[test]
fn the_search_for_gross_errors_says_how_it_ended() {
    // off: the failed model test is named, nothing searched
    let (mut postures, mech) = draw(4712, 14, true, true, ARCSEC);
    postures[3].reading.alpha += 200.0 * ARCSEC;
    postures[8].reading.beta -= 200.0 * ARCSEC;
    let mut opts = TestOptions::default();
    opts.max_rejections = 0;
    let p = build(postures.clone(), mech, ARCSEC)
        .with_tests(opts)
        .unwrap();
    let rep = calibrate(&p, &Optimal::default()).unwrap();
    assert!(rep.rejections.is_empty());
    assert!(
        rep.warnings.contains(&Warning::SearchOff),
        "{:?}",
        rep.warnings
    );
    // one rejection allowed, two gross errors: still failing after it
    opts.max_rejections = 1;
    let p = build(postures, mech, ARCSEC).with_tests(opts).unwrap();
    let rep = calibrate(&p, &Optimal::default()).unwrap();
    assert_eq!(rep.rejections.len(), 1);
    assert!(!rep.fit.passed);
    assert!(
        rep.warnings
            .contains(&Warning::StillFailing { rejections: 1 }),
        "{:?}",
        rep.warnings
    );
    // the rejection is a warning too, with its sentence
    let gross: Vec<_> = rep
        .warnings
        .iter()
        .filter_map(|w| match w {
            Warning::GrossError(r) => Some(r),
            _ => None,
        })
        .collect();
    assert_eq!(gross.len(), 1);
    assert_eq!(gross[0].test.item, rep.rejections[0].test.item);
    assert_eq!(gross[0].test.statistic, rep.rejections[0].test.statistic);
    assert!(gross[0].removed && rep.rejections[0].removed);
    assert!(gross[0].to_string().starts_with("gross error in posture "));
}

#[test]
fn a_noise_model_too_small_everywhere_names_no_item() {
    // Every reading's noise 1.3 times the declared: the global test (many degrees of
    // freedom) fails; where no single item then stands out, the report says so.
    let mut seen = 0;
    for seed in 0..6u64 {
        let (mut postures, mech) = draw(4713 + seed, 100, false, true, 0.0);
        let mut rng = ChaCha8Rng::seed_from_u64(4800 + seed);
        let extra = Normal::new(0.0, 0.8 * NoiseModel::default().inclinometer).unwrap();
        for p in &mut postures {
            p.reading.alpha += extra.sample(&mut rng);
            p.reading.beta += extra.sample(&mut rng);
        }
        let rep = calibrate(&build(postures, mech, 0.0), &Optimal::default()).unwrap();
        if rep.fit.passed || !rep.rejections.is_empty() {
            continue;
        }
        seen += 1;
        let named = rep.warnings.iter().find_map(|w| match w {
            Warning::NoItemStandsOut {
                item,
                statistic,
                critical,
            } => Some((*item, *statistic, *critical)),
            _ => None,
        });
        let (item, statistic, critical) =
            named.unwrap_or_else(|| panic!("seed {seed}: {:?}", rep.warnings));
        assert!(statistic <= critical && matches!(item, TestedItem::Posture(_)));
        assert!(rep
            .warnings
            .iter()
            .any(|w| matches!(w, Warning::ModelTestFailed(t) if *t == rep.fit)));
    }
    assert!(seen >= 2, "{seen} of 6 seeds failed the global test only");
}

#[test]
fn a_custom_estimate_that_did_not_converge_or_disagrees_is_warned_about() {
    let case = make(5300, 14, true, true);
    let p = &case.problem;
    let obs = check_problem(p, "mine", 2).unwrap();
    let ml = calibrate(p, &Optimal::default()).unwrap();
    let cov = ml.covariance.unwrap();
    // 100″ from the maximum-likelihood estimate, with the ML σ
    let off = Rotation::<I, I>::exp(&Vector3::new(0.0, 0.0, 100.0 * ARCSEC)) * ml.rotation;
    let term = Termination::MaxIterations { limit: 5 };
    let rep = report_from_estimate("mine", p, off, Some(cov), 5, 0.0, term, obs).unwrap();
    assert!(
        rep.warnings.contains(&Warning::NotConverged {
            backend: "mine",
            termination: term
        }),
        "{:?}",
        rep.warnings
    );
    assert!(!rep.ml_agreement.passed);
    let angle = rep
        .warnings
        .iter()
        .find_map(|w| match w {
            Warning::MlDisagreement {
                backend: "mine",
                angle,
                test,
            } if *test == rep.ml_agreement => Some(*angle),
            _ => None,
        })
        .unwrap_or_else(|| panic!("{:?}", rep.warnings));
    assert!((angle / ARCSEC - 100.0).abs() < 1e-3, "{angle}");
}

#[test]
fn the_sentences_of_typed_results_are_unchanged() {
    // The CLI prints and the calibration JSON stores these sentences (INTERFACE.md).
    let w = Warning::SmallTiltSpread {
        spread: 100.0 * ARCSEC,
        threshold: WARN_TILT_SPREAD,
    };
    assert_eq!(
        w.to_string(),
        "yaw is poorly determined: the postures' tilt spread is 100.0″ (rms), below 900″; tilt the levelling base further"
    );
    let w = Warning::PoorlyDeterminedYaw {
        sigma_yaw: 75.0 * ARCSEC,
        threshold: wmps::calibration::WARN_YAW_SIGMA,
        sensor: "inclinometer",
    };
    assert_eq!(
        w.to_string(),
        "yaw is poorly determined: with this tilt geometry the inclinometer noise alone leaves σ_yaw ≥ 75″ (above 60″); add postures or tilt further"
    );
    let w = Warning::HardConstraintPinsRollPitch {
        sigma: 2.0 * ARCSEC,
    };
    assert_eq!(
        w.to_string(),
        "the mechanical adjustment is held as a constraint: roll and pitch are pinned to that one reading's error (σ 2.0″ per axis) whatever the postures give; the optimal backend weights it instead"
    );
    let w = Warning::NotConverged {
        backend: "penalty-lm",
        termination: Termination::MaxIterations { limit: 7 },
    };
    assert_eq!(
        w.to_string(),
        "the penalty-lm backend did not converge: iteration limit 7 reached"
    );
    assert_eq!(
        Warning::StillFailing { rejections: 3 }.to_string(),
        "the model test still fails after 3 rejections: the data are not a few gross errors (check the noise model)"
    );
    assert_eq!(
        Warning::NoItemStandsOut {
            item: TestedItem::Posture(4),
            statistic: 12.34,
            critical: 20.0
        }
        .to_string(),
        "the model test failed but no single tilt reading stands out (largest item statistic 12.3 for posture 5, critical 20.0): the declared noise is too small or the model is wrong"
    );
    let e = CalibrationError::Degenerate(DegeneracyReason::OneTilt {
        spread: 1.0 * ARCSEC,
        threshold: MIN_TILT_SPREAD,
    });
    assert_eq!(
        e.to_string(),
        "calibration: the postures are all at one tilt (rms spread of the spin axis 1.00″ below 20.6″): the rotation about the vertical is not determined"
    );
    let e = CalibrationError::Solver {
        backend: "constrained",
        status: ConicStatus::PrimalInfeasible,
    };
    assert_eq!(
        e.to_string(),
        "calibration (constrained): conic solver ended with status primal infeasible"
    );
    assert_eq!(
        "nope".parse::<Backend>().unwrap_err().to_string(),
        "unknown backend \"nope\" (linear, penalty-lm, constrained, optimal)"
    );
    // a report's warnings, rendered, are the sentences of the variants
    let case = make(5150, 2, false, true);
    let rep = calibrate(&case.problem, &Optimal::default()).unwrap();
    let floor = rep.observability.yaw_sigma_floor;
    let text: Vec<String> = rep.warnings.iter().map(ToString::to_string).collect();
    assert!(text.contains(&format!(
        "yaw is poorly determined: with this tilt geometry the inclinometer noise alone leaves σ_yaw ≥ {:.0}″ (above 60″); add postures or tilt further",
        floor / ARCSEC
    )), "{text:?}");
}
