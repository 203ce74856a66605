//! Reference receiver placement for the tracker (`wmps::planning::ReferenceDesign`,
//! issue 14): the plan against brute force and its bound, against the naive choice,
//! its predicted σ against a seeded Monte Carlo of the single-epoch least squares, and
//! bad input refused by name.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use wmps::frames::{Point, Pose, Rotation, H, T};
use wmps::nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use wmps::planning::{PlanningError, ReferenceCriterion, ReferenceDesign, TiltInformation};
use wmps::sensors::{FanTransmitter, Inclinometer, SweepModel};
use wmps::tracking::{stand_error, ReferenceReceiver};

fn truth() -> Pose<H, T> {
    Pose::new(
        Rotation::from_euler_zyx(0.002, -0.001, 0.4),
        Vector3::new(0.1, -0.2, -1.0),
    )
}

/// Ten candidates at 2–9 m around the transmitter, heights 0–2 m, 0.1 mm survey σ.
fn candidates() -> Vec<ReferenceReceiver> {
    let spots = [
        (2.0, 0.3, 0.5),
        (-2.5, 0.8, 1.2),
        (0.5, -3.0, 0.0),
        (6.0, 2.0, 1.8),
        (-5.0, 5.5, 0.4),
        (3.0, -7.0, 2.0),
        (-8.0, -2.0, 1.0),
        (8.5, -3.5, 0.2),
        (1.0, 8.0, 1.5),
        (-4.0, -6.0, 0.8),
    ];
    spots
        .iter()
        .enumerate()
        .map(|(i, &(x, y, z))| {
            ReferenceReceiver::new(
                format!("C{}", i + 1),
                Point::new(x, y, z),
                Matrix3::identity() * 1e-8,
            )
        })
        .collect()
}

fn design(criterion: ReferenceCriterion, tilt: bool) -> ReferenceDesign {
    let tx = FanTransmitter::typical();
    let sensor = Inclinometer::default();
    let info = TiltInformation {
        sensor: &sensor,
        rotation: Rotation::identity(),
        covariance: Matrix3::identity() * 1e-12,
    };
    ReferenceDesign::new(
        &tx,
        &truth(),
        tilt.then_some(&info),
        &candidates(),
        criterion,
    )
    .expect("design")
}

fn subsets(n: usize, k: usize) -> Vec<Vec<usize>> {
    let mut out = Vec::new();
    let mut cur = Vec::new();
    fn rec(start: usize, n: usize, k: usize, cur: &mut Vec<usize>, out: &mut Vec<Vec<usize>>) {
        if cur.len() == k {
            out.push(cur.clone());
            return;
        }
        for i in start..n {
            cur.push(i);
            rec(i + 1, n, k, cur, out);
            cur.pop();
        }
    }
    rec(0, n, k, &mut cur, &mut out);
    out
}

#[test]
fn plan_is_the_brute_force_best_or_within_its_gap_and_the_bound_holds() {
    let criteria = [
        ReferenceCriterion::Heading,
        ReferenceCriterion::Position,
        ReferenceCriterion::Weighted {
            heading: 10.0,
            position: 1.0,
        },
    ];
    for tilt in [true, false] {
        for criterion in criteria {
            let d = design(criterion, tilt);
            let k = 3;
            let plan = d.plan(k).expect("plan");
            let mut best = f64::INFINITY;
            for s in subsets(d.len(), k) {
                if let Some(v) = d.value(&s) {
                    assert!(
                        plan.bound <= v * (1.0 + 1e-9),
                        "{criterion:?} tilt {tilt}: bound {} above subset {s:?} {v}",
                        plan.bound
                    );
                    best = best.min(v);
                }
            }
            let v = plan.sigma.value;
            assert!(v >= best * (1.0 - 1e-12));
            assert!(
                v <= best * (1.0 + 1e-9) || v <= plan.bound * (1.0 + plan.gap) * (1.0 + 1e-9),
                "{criterion:?}: {v} vs best {best}"
            );
            assert!(plan.gap >= 0.0 && plan.bound > 0.0);
            // the rounded-and-polished choice is within the stated gap of the bound
            assert!((v / plan.bound - 1.0 - plan.gap).abs() < 1e-9);
            let wsum: f64 = plan.weights.iter().sum();
            assert!((wsum - k as f64).abs() < 1e-5, "Σw = {wsum}");
            assert!(plan
                .weights
                .iter()
                .all(|w| (-1e-9..=1.0 + 1e-9).contains(w)));
            // beats or equals the naive choice
            if let Some(n) = plan.naive_sigma {
                assert!(v <= n.value * (1.0 + 1e-12));
            }
            println!(
                "{criterion:?} tilt {tilt}: chosen {:?} heading {:.3}″ pos {:.1} µm; naive {:?} {:?}; bound φ {:.4e} vs φ {:.4e} gap {:.2} %; brute best φ {best:.4e}",
                plan.chosen,
                plan.sigma.heading / wmps::sensors::ARCSEC,
                plan.sigma.position * 1e6,
                plan.naive,
                plan.naive_sigma.map(|s| (s.heading / wmps::sensors::ARCSEC, s.position * 1e6)),
                plan.bound,
                v,
                plan.gap * 100.0
            );
        }
    }
}

#[test]
fn the_heading_plan_beats_the_nearest_references_by_a_margin() {
    let d = design(ReferenceCriterion::Heading, true);
    let plan = d.plan(3).expect("plan");
    let naive = plan
        .naive_sigma
        .expect("the nearest three determine the pose");
    // the nearest are at 2–3 m, in one half-plane: a far spread set does far better
    assert!(
        plan.sigma.heading < 0.8 * naive.heading,
        "{} vs {}",
        plan.sigma.heading,
        naive.heading
    );
}

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    StandardNormal.sample(rng)
}

/// The single-epoch Gauss–Newton of the pose from the references' scan angles alone.
fn solve(tx: &FanTransmitter, refs: &[(Vector3<f64>, [f64; 2])], start: Pose<H, T>) -> Pose<H, T> {
    let mut x = start;
    let s = tx.scan_angle_sigma();
    for _ in 0..10 {
        let mut h = Matrix6::zeros();
        let mut g = Vector6::zeros();
        for (p, th) in refs {
            let q = x.rotation.matrix() * p;
            let pt = q + x.translation;
            for (m, t) in th.iter().enumerate() {
                let (theta, grad) = tx.scan_angle_with_gradient(m, &pt).expect("reach");
                let mut r = theta - t;
                r = (r + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                    - std::f64::consts::PI;
                let jr = q.cross(&grad);
                let j = Vector6::new(jr[0], jr[1], jr[2], grad[0], grad[1], grad[2]) / s;
                h += j * j.transpose();
                g += j * (r / s);
            }
        }
        let d = -h.cholesky().expect("determined").solve(&g);
        x = Pose::new(
            x.rotation.retract(&Vector3::new(d[0], d[1], d[2])),
            x.translation + Vector3::new(d[3], d[4], d[5]),
        );
        if d.amax() < 1e-13 {
            break;
        }
    }
    x
}

#[test]
fn predicted_sigma_agrees_with_a_seeded_monte_carlo() {
    let tx = FanTransmitter::typical();
    let cands: Vec<ReferenceReceiver> = candidates()
        .into_iter()
        .map(|c| ReferenceReceiver::new(c.id.clone(), c.position, Matrix3::zeros()))
        .collect();
    let d = ReferenceDesign::new::<_, Inclinometer>(
        &tx,
        &truth(),
        None,
        &cands,
        ReferenceCriterion::Weighted {
            heading: 1.0,
            position: 1.0,
        },
    )
    .expect("design");
    let plan = d.plan(4).expect("plan");
    let truth = truth();
    let sig = tx.scan_angle_sigma();
    let mut rng = ChaCha8Rng::seed_from_u64(14);
    let trials = 2000;
    let (mut hh, mut pp) = (0.0, 0.0);
    for _ in 0..trials {
        let refs: Vec<(Vector3<f64>, [f64; 2])> = plan
            .chosen
            .iter()
            .map(|&k| {
                let p = *cands[k].position.coords();
                let pt = truth.transform(&p);
                let a0 = tx.scan_angle(0, &pt).expect("reach") + sig * normal(&mut rng);
                let a1 = tx.scan_angle(1, &pt).expect("reach") + sig * normal(&mut rng);
                (p, [a0, a1])
            })
            .collect();
        let est = solve(&tx, &refs, truth);
        let e = stand_error(&est, &truth);
        hh += e[2] * e[2];
        pp += e[3] * e[3] + e[4] * e[4] + e[5] * e[5];
    }
    let mc_h = (hh / trials as f64).sqrt();
    let mc_p = (pp / trials as f64).sqrt();
    println!(
        "chosen {:?}: heading predicted {:.3}″ MC {:.3}″; position predicted {:.1} µm MC {:.1} µm",
        plan.chosen,
        plan.sigma.heading / wmps::sensors::ARCSEC,
        mc_h / wmps::sensors::ARCSEC,
        plan.sigma.position * 1e6,
        mc_p * 1e6
    );
    assert!((mc_h / plan.sigma.heading - 1.0).abs() < 0.10);
    assert!((mc_p / plan.sigma.position - 1.0).abs() < 0.10);
}

#[test]
fn bad_input_is_refused_by_name() {
    let d = design(ReferenceCriterion::Heading, true);
    assert!(matches!(
        d.plan(0),
        Err(PlanningError::BadSetting {
            item: "references K",
            ..
        })
    ));
    assert!(matches!(
        d.plan(11),
        Err(PlanningError::BadSetting {
            item: "references K",
            ..
        })
    ));
    let tx = FanTransmitter::typical();
    // straight above the transmitter's origin (−0.1, 0.2, 1): no fan reaches it
    let mut cands = candidates();
    cands.push(ReferenceReceiver::new(
        "ABOVE",
        Point::new(-0.1, 0.2, 6.0),
        Matrix3::zeros(),
    ));
    let e = ReferenceDesign::new::<_, Inclinometer>(
        &tx,
        &truth(),
        None,
        &cands,
        ReferenceCriterion::Heading,
    )
    .expect_err("unreachable");
    assert!(e.to_string().contains("ABOVE"), "{e}");
    // every candidate at one spot: no three determine the pose
    let same: Vec<ReferenceReceiver> = (0..4)
        .map(|i| {
            ReferenceReceiver::new(format!("S{i}"), Point::new(3.0, 1.0, 0.5), Matrix3::zeros())
        })
        .collect();
    let d = ReferenceDesign::new::<_, Inclinometer>(
        &tx,
        &truth(),
        None,
        &same,
        ReferenceCriterion::Position,
    )
    .expect("built");
    let r = d.plan(3);
    assert!(matches!(r, Err(PlanningError::BadCandidates(_))), "{r:?}");
    assert!(ReferenceDesign::new::<_, Inclinometer>(
        &tx,
        &truth(),
        None,
        &[],
        ReferenceCriterion::Heading,
    )
    .is_err());
    let w = ReferenceDesign::new::<_, Inclinometer>(
        &tx,
        &truth(),
        None,
        &candidates(),
        ReferenceCriterion::Weighted {
            heading: f64::NAN,
            position: 1.0,
        },
    );
    assert!(matches!(
        w,
        Err(PlanningError::BadSetting {
            item: "criterion weights",
            ..
        })
    ));
}

/// The prediction with the tilt sensor and the survey σ is the tracker's own: one
/// noise-free epoch of the chosen set from a loose prior (information 10² against
/// ~10¹⁰) gives the same covariance.
#[test]
fn predicted_covariance_is_the_trackers_single_epoch_covariance() {
    use wmps::sensors::TiltSensorModel;
    use wmps::tracking::{
        Epoch, InitialPose, StandMotion, Sweep, TiltCalibration, Tracker, TrackerOptions,
    };
    let d = design(ReferenceCriterion::Heading, true);
    let plan = d.plan(3).expect("plan");
    let predicted = d.covariance(&plan.chosen).expect("determined");
    let tx = FanTransmitter::typical();
    let refs: Vec<ReferenceReceiver> = plan
        .chosen
        .iter()
        .map(|&k| candidates()[k].clone())
        .collect();
    let truth = truth();
    let mut tracker = Tracker::new(
        tx.clone(),
        Inclinometer::default(),
        TiltCalibration::new(Rotation::identity(), Matrix3::identity() * 1e-12),
        InitialPose::new(truth, Matrix6::identity() * 1e-2, 0.0),
        refs.clone(),
        StandMotion::from_drift(1e-9, 1e-9, 1e-9, 3600.0),
        TrackerOptions::default(),
    )
    .expect("tracker");
    let sweeps = refs
        .iter()
        .map(|r| {
            let p = truth.transform(r.position.coords());
            Sweep::new(
                r.id.clone(),
                vec![tx.scan_angle(0, &p).ok(), tx.scan_angle(1, &p).ok()],
            )
        })
        .collect();
    let up = truth.rotation.matrix().column(2).into_owned();
    let tilt = Inclinometer::default()
        .reading_from_up(&up)
        .expect("reading");
    let out = tracker
        .update(&Epoch::new(1.0, sweeps, Some(tilt)))
        .expect("epoch");
    let s = out.sigma();
    println!(
        "tracker heading {:.4}″ position {:.2} µm; predicted {:.4}″ {:.2} µm",
        s.heading / wmps::sensors::ARCSEC,
        s.position.norm() * 1e6,
        plan.sigma.heading / wmps::sensors::ARCSEC,
        plan.sigma.position * 1e6
    );
    assert!((s.heading / plan.sigma.heading - 1.0).abs() < 1e-4);
    assert!((s.position.norm() / plan.sigma.position - 1.0).abs() < 1e-4);
    for i in 0..6 {
        let (a, b) = (out.covariance[(i, i)], predicted[(i, i)]);
        assert!((a / b - 1.0).abs() < 1e-4, "{i}: {a} vs {b}");
    }
}
