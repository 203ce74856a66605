//! Network orientation (issue 13) through the public API: a synthetic network of four
//! fan-plane transmitters around a 10 m × 6 m floor with a scale bar at 150 places,
//! oriented from the bar alone, from four control points and with tilt sensors, each
//! against its truth within its own σ; the Cramér–Rao bound against a seeded Monte
//! Carlo; the gain of the tilt sensors; a gross error found; bad input refused.

use nalgebra::{DMatrix, DVector, Matrix6, Vector3, Vector6};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use wmps::frames::{Pose, Rotation, H, I, T};
use wmps::orient::{
    initial_state, orient, orient_from, ControlPoint, Datum, NetworkPoint, NetworkProblem,
    NetworkSolution, NetworkState, NetworkTransmitter, OrientError, OrientOptions,
    PointObservation, ScaleBar, TiltObservation,
};
use wmps::sensors::{FanTransmitter, Inclinometer, SweepModel, TiltReading, TiltSensorModel};

const DEG: f64 = std::f64::consts::PI / 180.0;
const BAR: f64 = 1.0;
const BAR_SIGMA: f64 = 10e-6;
const CONTROL_SIGMA: f64 = 20e-6;

/// The truth of the room: T1 at the identity (so the datum frame of T1 is the truth's
/// frame, levelled and with x_T1 along x_H), the others at the far corners.
struct Truth {
    poses: Vec<Pose<H, T>>,
    points: Vec<Vector3<f64>>,
    ids: Vec<String>,
    bars: Vec<(usize, usize)>,
    control: Vec<usize>,
    r_ts: Vec<Rotation<T, I>>,
}

fn pose_at(centre: Vector3<f64>, roll: f64, pitch: f64, yaw: f64) -> Pose<H, T> {
    // R_HT maps H to T: the transmitter's attitude R_TH = Rz(yaw) Ry(pitch) Rx(roll).
    let r_th: Rotation<T, H> = Rotation::from_euler_zyx(roll, pitch, yaw);
    let r = r_th.inverse();
    Pose::new(r, -(r.matrix() * centre))
}

fn truth(places: usize, seed: u64, flat: bool) -> Truth {
    truth_with_relief(places, seed, flat, 0.0)
}

/// `flat`: the bar places at one height (−1 m), within `relief` (uniform ±) when
/// positive, the bar horizontal.
fn truth_with_relief(places: usize, seed: u64, flat: bool, relief: f64) -> Truth {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let poses = vec![
        Pose::identity(),
        pose_at(Vector3::new(12.0, 0.0, -0.2), 0.4 * DEG, -0.3 * DEG, 2.1),
        pose_at(Vector3::new(12.0, 8.0, 0.2), -0.2 * DEG, 0.5 * DEG, -2.4),
        pose_at(Vector3::new(0.0, 8.0, -0.1), 0.3 * DEG, 0.2 * DEG, -0.9),
    ];
    let mut points = Vec::new();
    let mut ids = Vec::new();
    let mut bars = Vec::new();
    for i in 0..places {
        let c = Vector3::new(
            rng.random_range(1.5..10.5),
            rng.random_range(1.5..6.5),
            if flat && relief > 0.0 {
                -1.0 + relief * rng.random_range(-1.0..1.0)
            } else if flat {
                -1.0
            } else {
                rng.random_range(-1.6..-0.2)
            },
        );
        let d = loop {
            let v = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                if flat {
                    0.0
                } else {
                    rng.random_range(-1.0..1.0)
                },
            );
            let n: f64 = v.norm();
            if n > 0.2 && n < 1.0 {
                break v / n;
            }
        };
        bars.push((points.len(), points.len() + 1));
        points.push(c - d * (BAR / 2.0));
        points.push(c + d * (BAR / 2.0));
        ids.push(format!("B{i:03}a"));
        ids.push(format!("B{i:03}b"));
    }
    let mut control = Vec::new();
    for (k, c) in [
        Vector3::new(1.0, 1.0, -2.0),
        Vector3::new(11.0, 1.2, -1.9),
        Vector3::new(10.8, 7.0, -0.1),
        Vector3::new(1.2, 6.8, -1.0),
    ]
    .iter()
    .enumerate()
    {
        control.push(points.len());
        points.push(*c);
        ids.push(format!("C{}", k + 1));
    }
    let r_ts = (0..4)
        .map(|j| Rotation::from_euler_zyx(0.3 * DEG, -0.2 * DEG * j as f64, 0.7 + j as f64))
        .collect();
    Truth {
        poses,
        points,
        ids,
        bars,
        control,
        r_ts,
    }
}

#[derive(Clone, Copy)]
struct Setup {
    bars: bool,
    control: bool,
    tilt: bool,
    datum_control: bool,
}

/// The problem with noisy observations (seeded); `corrupt` adds an error to one scan
/// angle (point, transmitter, fan).
fn problem(
    tr: &Truth,
    s: Setup,
    seed: u64,
    corrupt: Option<(usize, usize, usize, f64)>,
) -> NetworkProblem {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let tx = FanTransmitter::typical();
    let sigma = tx.scan_angle_sigma();
    let noise = Normal::new(0.0, sigma).unwrap();
    let inc = Inclinometer::default();
    let inc_noise = Normal::new(0.0, inc.sigma).unwrap();
    let datum = if s.datum_control {
        Datum::Control
    } else {
        Datum::Transmitter { id: "T1".into() }
    };
    let mut p = NetworkProblem::new(datum);
    for (j, pose) in tr.poses.iter().enumerate() {
        let mut t = NetworkTransmitter::new(format!("T{}", j + 1), FanTransmitter::typical());
        if s.tilt {
            let clean = inc.predict(&(tr.r_ts[j] * pose.rotation)).unwrap();
            let reading = TiltReading::new(
                clean.alpha + inc_noise.sample(&mut rng),
                clean.beta + inc_noise.sample(&mut rng),
            );
            t = t.with_tilt(TiltObservation::from_reading(&inc, &reading, tr.r_ts[j]).unwrap());
        }
        p.transmitters.push(t);
    }
    for (k, x) in tr.points.iter().enumerate() {
        let mut observations = Vec::new();
        for (j, pose) in tr.poses.iter().enumerate() {
            let pt = pose.transform(x);
            let mut angles = Vec::new();
            for m in 0..2 {
                angles.push(tx.scan_angle(m, &pt).ok().map(|th| {
                    let mut a = th + noise.sample(&mut rng);
                    if let Some((ck, cj, cm, e)) = corrupt {
                        if (ck, cj, cm) == (k, j, m) {
                            a += e;
                        }
                    }
                    a.rem_euclid(std::f64::consts::TAU)
                }));
            }
            observations.push(PointObservation {
                transmitter: format!("T{}", j + 1),
                angles,
            });
        }
        p.points.push(NetworkPoint {
            id: tr.ids[k].clone(),
            observations,
        });
    }
    if s.bars {
        let ln = Normal::new(0.0, BAR_SIGMA).unwrap();
        for &(a, b) in &tr.bars {
            p.scale_bars.push(ScaleBar {
                ends: [tr.ids[a].clone(), tr.ids[b].clone()],
                length: BAR + ln.sample(&mut rng),
                sigma: BAR_SIGMA,
            });
        }
    }
    if s.control {
        let cn = Normal::new(0.0, CONTROL_SIGMA).unwrap();
        for &k in &tr.control {
            let x = tr.points[k];
            p.control.push(ControlPoint {
                point: tr.ids[k].clone(),
                position: x + Vector3::from_fn(|_, _| cn.sample(&mut rng)),
                sigma: [Some(CONTROL_SIGMA); 3],
            });
        }
    }
    p
}

/// `(δ, ε)` of an estimated pose from the truth: `R̂ = exp([δ]×) R`, `t̂ = t + ε`.
fn pose_error(est: &Pose<H, T>, truth: &Pose<H, T>) -> Vector6<f64> {
    let d = (est.rotation * truth.rotation.inverse()).log();
    let e = est.translation - truth.translation;
    Vector6::new(d.x, d.y, d.z, e.x, e.y, e.z)
}

fn mahalanobis6(e: &Vector6<f64>, c: &Matrix6<f64>) -> f64 {
    let inv = c.try_inverse().expect("pose covariance invertible");
    e.dot(&(inv * e))
}

/// Every non-datum pose within its own σ (χ²₆ below its 0.01 % point, 27.86) and every
/// point within its own σ (χ²₃ below its 1e-6 point, 30.66, for ~300 points). (A mean
/// over the points is no test: the pose errors move them together; the Monte Carlo
/// checks the covariances' size.)
fn check_against_truth(sol: &NetworkSolution, tr: &Truth, skip: &[usize], label: &str) {
    assert!(sol.fit.passed, "{label}: {}", sol.fit);
    for (j, t) in sol.transmitters.iter().enumerate() {
        if skip.contains(&j) {
            continue;
        }
        let e = pose_error(&t.pose, &tr.poses[j]);
        let q = mahalanobis6(&e, &t.covariance);
        assert!(
            q < 27.86,
            "{label}: transmitter {} χ² = {q:.2}, error {e:?}",
            t.id
        );
    }
    for (k, p) in sol.points.iter().enumerate() {
        let e = p.position.coords() - tr.points[k];
        let inv = p.covariance.try_inverse().unwrap();
        let q = e.dot(&(inv * e));
        assert!(q < 30.66, "{label}: point {} χ² = {q:.2}", p.id);
    }
}

const A: Setup = Setup {
    bars: true,
    control: false,
    tilt: false,
    datum_control: false,
};

#[test]
fn scale_bar_alone_with_the_first_transmitter_as_datum() {
    let tr = truth(150, 1, false);
    let p = problem(&tr, A, 11, None);
    let sol = orient(&p, &OrientOptions::default()).unwrap();
    // The datum transmitter is held exactly.
    assert_eq!(sol.transmitters[0].pose, tr.poses[0]);
    assert!(sol.transmitters[0].covariance.amax() == 0.0);
    check_against_truth(&sol, &tr, &[0], "bar");
    assert!(sol.rejected.is_empty(), "{:?}", sol.rejected);
    // Redundancy: 304 points seen by 4 × 2 fans, 150 bars; 3 × 6 + 3 × 304 unknowns.
    let n_ang = sol
        .residuals
        .iter()
        .filter(|r| matches!(r.kind, wmps::orient::ObservationKind::ScanAngle { .. }))
        .count();
    assert_eq!(sol.fit.redundancy, n_ang + 150 - 18 - 3 * 304);
}

#[test]
fn four_control_points() {
    let tr = truth(150, 2, false);
    let s = Setup {
        bars: false,
        control: true,
        tilt: false,
        datum_control: true,
    };
    let p = problem(&tr, s, 12, None);
    let sol = orient(&p, &OrientOptions::default()).unwrap();
    check_against_truth(&sol, &tr, &[], "control");
}

#[test]
fn tilt_sensors_and_their_gain() {
    let tr = truth(150, 3, false);
    let s = Setup { tilt: true, ..A };
    let p = problem(&tr, s, 13, None);
    let sol = orient(&p, &OrientOptions::default()).unwrap();
    assert_eq!(sol.transmitters[0].pose.translation, Vector3::zeros());
    // T1's rotation is free to tilt: its error is within its σ on the two tilts.
    check_against_truth(&sol, &tr, &[0], "tilt");
    let e0 = pose_error(&sol.transmitters[0].pose, &tr.poses[0]);
    let c0 = sol.transmitters[0].covariance;
    for i in 0..2 {
        // δ about x_T and y_T (T1 is plumb in the truth, so those are its tilts).
        assert!(e0[i].abs() < 4.5 * c0[(i, i)].sqrt(), "T1 tilt {i}: {e0:?}");
    }
    // The gain, in a levelled frame without tilt sensors too: the control datum (the
    // four control points in H, z up), scale bars, the same observations with and
    // without the tilt readings.
    let s1 = Setup {
        bars: true,
        control: true,
        tilt: true,
        datum_control: true,
    };
    let s0 = Setup { tilt: false, ..s1 };
    let with = orient(&problem(&tr, s1, 14, None), &OrientOptions::default()).unwrap();
    let without = orient(&problem(&tr, s0, 14, None), &OrientOptions::default()).unwrap();
    check_against_truth(&with, &tr, &[], "control + tilt");
    let mut report = String::new();
    let (mut h_gain, mut psi_gain) = (f64::INFINITY, f64::INFINITY);
    for j in 0..4 {
        let (a, b) = (&without.transmitters[j], &with.transmitters[j]);
        let (za, zb) = (
            a.centre_covariance()[(2, 2)].sqrt(),
            b.centre_covariance()[(2, 2)].sqrt(),
        );
        let (ha, hb) = (a.heading_sigma(), b.heading_sigma());
        h_gain = h_gain.min(za / zb);
        psi_gain = psi_gain.min(ha / hb);
        report += &format!(
            "{}: σ_z {:.1} → {:.1} µm, σ_heading {:.3} → {:.3}″; ",
            a.id,
            za * 1e6,
            zb * 1e6,
            ha / wmps::sensors::ARCSEC,
            hb / wmps::sensors::ARCSEC
        );
    }
    eprintln!("tilt sensors (control datum): {report}");
    assert!(h_gain > H_GAIN, "height σ gain {h_gain:.2}: {report}");
    assert!(
        psi_gain > PSI_GAIN,
        "heading σ gain {psi_gain:.2}: {report}"
    );
}

/// The least gains over the four transmitters, a little below those measured (seeded;
/// the test prints the figures: heights 1.13–1.17×; heading 1.000–1.005×). Gravity
/// says nothing of the heading directly, and four control points at 20 µm already
/// level the network well: the tilt sensors' 2″ add a little to the heights.
const H_GAIN: f64 = 1.1;
const PSI_GAIN: f64 = 0.999;

#[test]
fn crlb_against_monte_carlo() {
    let tr = truth(150, 4, false);
    let state = NetworkState {
        poses: tr.poses.clone(),
        points: tr.points.clone(),
    };
    let mut o = OrientOptions::default();
    o.solver.max_iterations = 0;
    o.tests.reject = false;
    o.full_covariance = true;
    let crlb = orient_from(&problem(&tr, A, 0, None), &state, &o).unwrap();
    let c = crlb.pose_covariance.unwrap();
    let cv = c.view((6, 6), (18, 18)).clone_owned();
    let runs = 120;
    let mut errs: Vec<DVector<f64>> = Vec::new();
    let pinv: Vec<nalgebra::Matrix3<f64>> = crlb
        .points
        .iter()
        .map(|p| p.covariance.try_inverse().unwrap())
        .collect();
    let mut point_q = 0.0;
    for run in 0..runs {
        let p = problem(&tr, A, 1000 + run, None);
        let sol = orient(&p, &OrientOptions::default()).unwrap();
        for (k, pt) in sol.points.iter().enumerate() {
            let e = pt.position.coords() - tr.points[k];
            point_q += e.dot(&(pinv[k] * e));
        }
        let mut e = DVector::<f64>::zeros(18);
        for j in 1..4 {
            let ej = pose_error(&sol.transmitters[j].pose, &tr.poses[j]);
            e.rows_mut(6 * (j - 1), 6).copy_from(&ej);
        }
        errs.push(e);
    }
    // Mean Mahalanobis distance under the CRLB: 18 ± 0.55 (1σ over 120 runs).
    let inv = cv.clone().try_inverse().unwrap();
    let mean_q: f64 = errs.iter().map(|e| e.dot(&(&inv * e))).sum::<f64>() / runs as f64;
    assert!(
        (mean_q / 18.0 - 1.0).abs() < 0.10,
        "mean χ² {mean_q:.2} against 18"
    );
    // The points: the mean χ²₃ under their bounds over all runs and points is 3; its
    // σ is at most √6/√120 = 0.22 (7 %) even if the points moved as one.
    let mean_p = point_q / (runs as f64 * tr.points.len() as f64);
    assert!(
        (mean_p / 3.0 - 1.0).abs() < 0.15,
        "points: mean χ² {mean_p:.3} against 3"
    );
    // The spread of each transmitter's centre (rms over x, y, z) within 15 % of its bound.
    let mut spread = DMatrix::<f64>::zeros(18, 18);
    for e in &errs {
        spread += e * e.transpose();
    }
    spread /= runs as f64;
    let mut report = String::new();
    for j in 1..4 {
        let sol_t = &crlb.transmitters[j];
        let jc = centre_jacobian(sol_t.pose.rotation.matrix(), &sol_t.pose.translation);
        let bound = jc * cv.view((6 * (j - 1), 6 * (j - 1)), (6, 6)) * jc.transpose();
        let mc = jc * spread.view((6 * (j - 1), 6 * (j - 1)), (6, 6)) * jc.transpose();
        let ratio = (mc.trace() / bound.trace()).sqrt();
        report += &format!(
            "T{}: centre rms {:.1} µm (CRLB {:.1} µm); ",
            j + 1,
            mc.trace().sqrt() * 1e6,
            bound.trace().sqrt() * 1e6
        );
        assert!(
            (ratio - 1.0).abs() < 0.15,
            "T{} spread/CRLB {ratio:.3}: {report}",
            j + 1
        );
    }
    eprintln!("Monte Carlo ({runs} runs): poses mean χ² {mean_q:.2} / 18, points {mean_p:.3} / 3; {report}");
}

fn centre_jacobian(r: &nalgebra::Matrix3<f64>, t: &Vector3<f64>) -> nalgebra::Matrix3x6<f64> {
    let rt = r.transpose();
    let mut j = nalgebra::Matrix3x6::zeros();
    j.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&(-(rt * wmps::frames::skew(t))));
    j.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-rt));
    j
}

#[test]
fn a_corrupted_scan_angle_is_found_and_named() {
    let tr = truth(150, 5, false);
    let p = problem(&tr, A, 15, Some((37, 2, 1, 0.01)));
    let sol = orient(&p, &OrientOptions::default()).unwrap();
    assert_eq!(sol.rejected.len(), 1, "{:?}", sol.rejected);
    let r = &sol.rejected[0];
    assert_eq!(
        (r.point.as_str(), r.transmitter.as_str(), r.fan),
        (tr.ids[37].as_str(), "T3", 1)
    );
    assert!((r.value + 0.01).abs() < 1e-4, "{}", r.value);
    check_against_truth(&sol, &tr, &[0], "after rejection");
}

#[test]
fn free_network_keeps_the_distances() {
    let tr = truth(150, 6, false);
    let mut p = problem(&tr, A, 16, None);
    p.datum = Datum::Free;
    let sol = orient(&p, &OrientOptions::default()).unwrap();
    assert!(sol.fit.passed, "{}", sol.fit);
    // Gauge-free quantities: the distances between transmitter centres.
    let c: Vec<Vector3<f64>> = sol.transmitters.iter().map(|t| t.centre()).collect();
    let ct: Vec<Vector3<f64>> = tr
        .poses
        .iter()
        .map(|p| -(p.rotation.matrix().transpose() * p.translation))
        .collect();
    for a in 0..4 {
        for b in a + 1..4 {
            let d = (c[a] - c[b]).norm() - (ct[a] - ct[b]).norm();
            assert!(d.abs() < 2e-4, "T{}–T{}: {d:.2e} m", a + 1, b + 1);
        }
    }
}

#[test]
fn bad_input_is_refused_and_never_panics() {
    let tr = truth(20, 7, false);
    let o = OrientOptions::default();
    // NaN scan angle.
    let mut p = problem(&tr, A, 17, None);
    p.points[3].observations[1].angles[0] = Some(f64::NAN);
    let e = orient(&p, &o).unwrap_err();
    assert!(matches!(e, OrientError::NonFinite { .. }), "{e}");
    assert!(e.to_string().contains(&tr.ids[3]), "{e}");
    // Unknown transmitter id.
    let mut p = problem(&tr, A, 17, None);
    p.points[0].observations[0].transmitter = "T9".into();
    let e = orient(&p, &o).unwrap_err();
    assert!(
        matches!(e, OrientError::UnknownId { .. }) && e.to_string().contains("T9"),
        "{e}"
    );
    // Unknown datum transmitter.
    let mut p = problem(&tr, A, 17, None);
    p.datum = Datum::Transmitter { id: "X".into() };
    assert!(matches!(orient(&p, &o), Err(OrientError::UnknownId { .. })));
    // Empty network.
    let p = NetworkProblem::new(Datum::Free);
    assert!(matches!(orient(&p, &o), Err(OrientError::Empty { .. })));
    // A single transmitter.
    let mut p = problem(&tr, A, 17, None);
    p.transmitters.truncate(1);
    for pt in &mut p.points {
        pt.observations.truncate(1);
    }
    assert!(matches!(
        orient(&p, &o),
        Err(OrientError::TooFewTransmitters { got: 1 })
    ));
    // No scale.
    let mut p = problem(&tr, A, 17, None);
    p.scale_bars.clear();
    assert!(matches!(orient(&p, &o), Err(OrientError::Datum { .. })));
    // A point seen by one transmitter only.
    let mut p = problem(&tr, A, 17, None);
    p.points[5].observations.truncate(1);
    let e = orient(&p, &o).unwrap_err();
    assert!(matches!(e, OrientError::PointUndetermined { .. }), "{e}");
    // Infinite bar length, negative sigma.
    let mut p = problem(&tr, A, 17, None);
    p.scale_bars[0].length = f64::INFINITY;
    assert!(orient(&p, &o).is_err());
    let mut p = problem(&tr, A, 17, None);
    p.scale_bars[0].sigma = -1.0;
    assert!(orient(&p, &o).is_err());
    // A state of the wrong shape.
    let p = problem(&tr, A, 17, None);
    let s = NetworkState {
        poses: vec![Pose::identity()],
        points: vec![],
    };
    assert!(matches!(
        orient_from(&p, &s, &o),
        Err(OrientError::StateShape { .. })
    ));
}

#[test]
fn points_in_a_plane_are_refused_for_the_start() {
    let tr = truth(40, 8, true);
    let mut p = problem(&tr, A, 18, None);
    // Only the bar places (all at one height): drop the control points.
    p.points.truncate(80);
    let e = initial_state(&p).unwrap_err();
    assert!(matches!(e, OrientError::Start { .. }), "{e}");
    assert!(e.to_string().contains("plane"), "{e}");
}

#[test]
fn too_few_common_points_are_refused_for_the_start() {
    // One bar place and the four control points: six points, fewer than eight.
    let tr = truth(1, 9, false);
    let p = problem(&tr, A, 19, None);
    let e = initial_state(&p).unwrap_err();
    assert!(matches!(e, OrientError::Start { .. }), "{e}");
    assert!(e.to_string().contains("common points"), "{e}");
}

/// Four Lighthouse v2 stations with gibbous terms (their swept surfaces are not planes:
/// only the trait's scan angle and gradient describe them) at the corners of a 5 m
/// room, 1.4 m above a bar of 0.5 m at 100 places, σ = 1e-4 rad: the same adjustment,
/// through the same trait.
#[test]
fn lighthouse_stations_with_gibbous_terms() {
    use wmps::sensors::{LighthouseV2, SweepCalibration};
    let station = || {
        LighthouseV2::new([
            SweepCalibration::new(0.01, 0.002, 0.3, 0.004),
            SweepCalibration::new(-0.008, -0.001, 1.1, -0.003),
        ])
        .unwrap()
    };
    let sigma = 1e-4;
    let mut rng = ChaCha8Rng::seed_from_u64(20);
    let poses = [
        Pose::identity(),
        pose_at(
            Vector3::new(5.0, 0.0, 0.05),
            0.5 * DEG,
            0.0,
            std::f64::consts::PI,
        ),
        pose_at(
            Vector3::new(2.5, 2.5, -0.05),
            0.0,
            0.4 * DEG,
            -std::f64::consts::FRAC_PI_2,
        ),
        pose_at(
            Vector3::new(2.5, -2.5, 0.0),
            -0.3 * DEG,
            0.0,
            std::f64::consts::FRAC_PI_2,
        ),
    ];
    let mut p = NetworkProblem::new(Datum::Transmitter { id: "L1".into() });
    p.scan_angle_sigma = Some(sigma);
    for j in 0..4 {
        p.transmitters
            .push(NetworkTransmitter::new(format!("L{}", j + 1), station()));
    }
    let noise = Normal::new(0.0, sigma).unwrap();
    let model = station();
    let mut truth_pts = Vec::new();
    for i in 0..100 {
        let c = Vector3::new(
            rng.random_range(1.7..3.3),
            rng.random_range(-0.8..0.8),
            rng.random_range(-1.3..-0.6),
        );
        let d = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-0.5..0.5),
        )
        .normalize();
        for (e, x) in [("a", c - d * 0.25), ("b", c + d * 0.25)] {
            let observations = poses
                .iter()
                .enumerate()
                .map(|(j, pose)| PointObservation {
                    transmitter: format!("L{}", j + 1),
                    angles: (0..2)
                        .map(|m| {
                            model.scan_angle(m, &pose.transform(&x)).ok().map(|a| {
                                (a + noise.sample(&mut rng)).rem_euclid(std::f64::consts::TAU)
                            })
                        })
                        .collect(),
                })
                .collect();
            p.points.push(NetworkPoint {
                id: format!("D{i:03}{e}"),
                observations,
            });
            truth_pts.push(x);
        }
        p.scale_bars.push(ScaleBar {
            ends: [format!("D{i:03}a"), format!("D{i:03}b")],
            length: 0.5,
            sigma: 1e-5,
        });
    }
    let sol = orient(&p, &OrientOptions::default()).unwrap();
    assert!(sol.fit.passed, "{}", sol.fit);
    for (t, truth) in sol.transmitters.iter().zip(&poses).skip(1) {
        let e = pose_error(&t.pose, truth);
        let q = mahalanobis6(&e, &t.covariance);
        assert!(q < 27.86, "{}: χ² = {q:.2}, error {e:?}", t.id);
    }
    for (k, pt) in sol.points.iter().enumerate() {
        let e = pt.position.coords() - truth_pts[k];
        let q = e.dot(&(pt.covariance.try_inverse().unwrap() * e));
        assert!(q < 30.66, "{}: χ² = {q:.2}", pt.id);
    }
}

// ---- Gross errors of every kind (data snooping over all observations) ----

/// The model test's χ² band: `Ω` within `r ± 4.5 √(2r)` (the normal approximation of
/// χ²_r, r in the thousands): after the removals the σ agree with the residuals.
fn assert_chi2_band(sol: &NetworkSolution, label: &str) {
    let r = sol.fit.redundancy as f64;
    let half = 4.5 * (2.0 * r).sqrt();
    assert!(
        (sol.fit.weighted_sum - r).abs() < half,
        "{label}: Ω = {:.1} for r = {r}",
        sol.fit.weighted_sum
    );
}

/// The residual of a removed observation at the final solution against the gross
/// error put in: its σ is `σ √r_i` with the removed observation's `r_i = 1 + h`.
fn removed_residual(sol: &NetworkSolution, kind: &wmps::orient::ObservationKind) -> (f64, f64) {
    let r = sol
        .residuals
        .iter()
        .find(|r| &r.kind == kind)
        .unwrap_or_else(|| panic!("no residual for {kind}"));
    assert!(!r.used, "{kind} still used");
    let sigma = r.value / r.normalised;
    (r.value, sigma * r.redundancy_number.sqrt())
}

#[test]
fn a_scale_bar_one_percent_long_is_named_and_nothing_else() {
    use wmps::orient::ObservationKind;
    let tr = truth(150, 21, false);
    let mut p = problem(&tr, A, 31, None);
    p.scale_bars[37].length *= 1.01;
    let sol = orient(&p, &OrientOptions::default()).unwrap();
    assert_eq!(sol.rejected.len(), 1, "{:?}", sol.rejected);
    let kind = ObservationKind::ScaleBar { index: 37 };
    assert_eq!(sol.rejected[0].kind, kind);
    let (v, s) = removed_residual(&sol, &kind);
    assert!((v + 0.01).abs() < 4.5 * s, "{v} ± {s}");
    check_against_truth(&sol, &tr, &[0], "bar removed");
    assert_chi2_band(&sol, "bar removed");
}

#[test]
fn a_control_coordinate_five_millimetres_off_is_named() {
    use wmps::orient::ObservationKind;
    let tr = truth(150, 22, false);
    let s = Setup {
        bars: true,
        control: true,
        tilt: false,
        datum_control: true,
    };
    let mut p = problem(&tr, s, 32, None);
    p.control[2].position.y += 0.005;
    let sol = orient(&p, &OrientOptions::default()).unwrap();
    assert_eq!(sol.rejected.len(), 1, "{:?}", sol.rejected);
    let kind = ObservationKind::Control {
        point: "C3".into(),
        axis: 1,
    };
    assert_eq!(sol.rejected[0].kind, kind);
    assert_eq!(sol.rejected[0].point, "C3");
    let (v, s) = removed_residual(&sol, &kind);
    assert!((v + 0.005).abs() < 4.5 * s, "{v} ± {s}");
    check_against_truth(&sol, &tr, &[], "control removed");
    assert_chi2_band(&sol, "control removed");
}

#[test]
fn a_tilt_reading_sixty_arcseconds_off_is_named() {
    use wmps::orient::ObservationKind;
    let tr = truth(150, 23, false);
    let s = Setup { tilt: true, ..A };
    let mut p = problem(&tr, s, 33, None);
    let t = p.transmitters[2].tilt.as_mut().unwrap();
    // Turn u_S by 60″ about a direction orthogonal to it.
    let axis = t.up.cross(&Vector3::x()).normalize();
    let q = Rotation::<I, I>::exp(&(axis * 60.0 * wmps::sensors::ARCSEC));
    t.up = q.matrix() * t.up;
    let sol = orient(&p, &OrientOptions::default()).unwrap();
    assert_eq!(sol.rejected.len(), 1, "{:?}", sol.rejected);
    assert_eq!(
        sol.rejected[0].kind,
        ObservationKind::TiltReading {
            transmitter: "T3".into()
        }
    );
    assert_eq!(sol.rejected[0].transmitter, "T3");
    // Its misfit at the final solution: the 60″ put in, within the reading's σ (2″
    // per axis, a few times) and the network's.
    let v = sol.rejected[0].value / wmps::sensors::ARCSEC;
    assert!((v - 60.0).abs() < 15.0, "{v}″");
    check_against_truth(&sol, &tr, &[0], "tilt removed");
    assert_chi2_band(&sol, "tilt removed");
}

#[test]
fn three_scan_angles_with_twenty_sigma_errors_are_exactly_those_named() {
    let tr = truth(150, 24, false);
    let mut p = problem(&tr, A, 34, None);
    let sigma = FanTransmitter::typical().scan_angle_sigma();
    let bad = [
        (11usize, 1usize, 0usize, 20.0),
        (120, 3, 1, -20.0),
        (233, 0, 1, 20.0),
    ];
    for &(k, j, m, e) in &bad {
        let a = p.points[k].observations[j].angles[m].as_mut().unwrap();
        *a = (*a + e * sigma).rem_euclid(std::f64::consts::TAU);
    }
    let sol = orient(&p, &OrientOptions::default()).unwrap();
    let mut got: Vec<(String, String, usize)> = sol
        .rejected
        .iter()
        .map(|r| (r.point.clone(), r.transmitter.clone(), r.fan))
        .collect();
    got.sort();
    let mut want: Vec<(String, String, usize)> = bad
        .iter()
        .map(|&(k, j, m, _)| (tr.ids[k].clone(), format!("T{}", j + 1), m))
        .collect();
    want.sort();
    assert_eq!(got, want);
    check_against_truth(&sol, &tr, &[0], "angles removed");
    assert_chi2_band(&sol, "angles removed");
}

/// Clean data at a family-wise significance of 5 %: the share of runs with a false
/// alarm is at most α (Šidák's per-test level is exact for independent tests and
/// conservative for correlated ones) and not far below it. Binomial band over 200
/// runs at p = 0.05: P(X ≥ 21) ≈ 0.0010 and, for the lower side, P(X ≤ 2) ≈ 0.0023.
#[test]
fn clean_data_false_alarm_rate_within_its_binomial_band() {
    let mut o = OrientOptions::default();
    o.tests.significance = 0.05;
    let runs = 200;
    let mut alarms = 0;
    let mut fails = 0;
    for run in 0..runs {
        let tr = truth(25, 1000 + run, false);
        let p = problem(&tr, A, 2000 + run, None);
        let sol = orient(&p, &o).unwrap();
        if !sol.rejected.is_empty() {
            alarms += 1;
        }
        if !sol.fit.passed {
            fails += 1;
        }
    }
    eprintln!("false alarms {alarms} / {runs}, model test failed {fails}");
    assert!(
        (3..=20).contains(&alarms),
        "{alarms} false alarms in {runs}"
    );
}

// ---- Probes: one rigid pose per place, receivers at known offsets ----

struct ProbeTruth {
    problem: NetworkProblem,
    poses: Vec<Pose<H, T>>,
    points: Vec<Vector3<f64>>,
    probes: Vec<(nalgebra::Matrix3<f64>, Vector3<f64>)>,
}

/// A deck of receivers at `offsets` at `places` random places in `region` (random
/// heading, tilts up to 10°), seen by the transmitters at `poses` with noise `sigma`.
#[allow(clippy::too_many_arguments)]
fn probe_network(
    model: &dyn Fn() -> Box<dyn SweepModel>,
    poses: &[Pose<H, T>],
    offsets: &[Vector3<f64>],
    places: usize,
    region: [(f64, f64); 3],
    sigma: f64,
    seed: u64,
) -> ProbeTruth {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut p = NetworkProblem::new(Datum::Transmitter { id: "S1".into() });
    p.scan_angle_sigma = Some(sigma);
    for j in 0..poses.len() {
        p.transmitters.push(NetworkTransmitter {
            id: format!("S{}", j + 1),
            model: model(),
            tilt: None,
        });
    }
    let noise = Normal::new(0.0, sigma).unwrap();
    let m = model();
    let mut points = Vec::new();
    let mut probes = Vec::new();
    for i in 0..places {
        let t = Vector3::new(
            rng.random_range(region[0].0..region[0].1),
            rng.random_range(region[1].0..region[1].1),
            rng.random_range(region[2].0..region[2].1),
        );
        let r: Rotation<H, H> = Rotation::from_euler_zyx(
            rng.random_range(-0.17..0.17),
            rng.random_range(-0.17..0.17),
            rng.random_range(-3.1..3.1),
        );
        let r = *r.matrix();
        let mut ids = Vec::new();
        for (n, o) in offsets.iter().enumerate() {
            let x = r * o + t;
            let id = format!("P{i:03}r{n}");
            let observations = poses
                .iter()
                .enumerate()
                .map(|(j, pose)| PointObservation {
                    transmitter: format!("S{}", j + 1),
                    angles: (0..m.fan_count())
                        .map(|f| {
                            m.scan_angle(f, &pose.transform(&x)).ok().map(|a| {
                                (a + noise.sample(&mut rng)).rem_euclid(std::f64::consts::TAU)
                            })
                        })
                        .collect(),
                })
                .collect();
            p.points.push(NetworkPoint {
                id: id.clone(),
                observations,
            });
            ids.push(id);
            points.push(x);
        }
        p.probes.push(wmps::orient::Probe {
            points: ids,
            offsets: offsets.to_vec(),
        });
        probes.push((r, t));
    }
    // The truth in the datum's frame, S1's: p_S1 = R1 p + t1.
    let (r1, t1) = (*poses[0].rotation.matrix(), poses[0].translation);
    let poses = poses
        .iter()
        .map(|q| {
            let r = q.rotation.matrix() * r1.transpose();
            Pose::new(Rotation::from_matrix(&r).unwrap(), q.translation - r * t1)
        })
        .collect();
    ProbeTruth {
        problem: p,
        poses,
        points: points.iter().map(|x| r1 * x + t1).collect(),
        probes: probes.iter().map(|(r, t)| (r1 * r, r1 * t + t1)).collect(),
    }
}

fn check_probe_solution(sol: &NetworkSolution, tr: &ProbeTruth, label: &str) {
    assert!(sol.fit.passed, "{label}: {}", sol.fit);
    assert!(sol.rejected.is_empty(), "{label}: {:?}", sol.rejected);
    for (t, truth) in sol.transmitters.iter().zip(&tr.poses).skip(1) {
        let e = pose_error(&t.pose, truth);
        let q = mahalanobis6(&e, &t.covariance);
        assert!(q < 27.86, "{label}: {}: χ² = {q:.2}, error {e:?}", t.id);
    }
    for (k, pt) in sol.points.iter().enumerate() {
        let e = pt.position.coords() - tr.points[k];
        let q = e.dot(&(pt.covariance.try_inverse().unwrap() * e));
        assert!(q < 30.66, "{label}: {}: χ² = {q:.2}", pt.id);
    }
    assert_eq!(sol.probes.len(), tr.probes.len());
    for (i, (ps, (r, t))) in sol.probes.iter().zip(&tr.probes).enumerate() {
        let d = Rotation::<H, H>::from_matrix(&(ps.rotation * r.transpose()))
            .unwrap()
            .log();
        let e = ps.translation - t;
        let err = Vector6::new(d.x, d.y, d.z, e.x, e.y, e.z);
        let q = mahalanobis6(&err, &ps.covariance);
        assert!(
            q < 27.86,
            "{label}: probe {}: χ² = {q:.2}, error {err:?}",
            i + 1
        );
    }
}

/// The Crazyflie Lighthouse deck's four receivers (cflib's sensor positions), metres.
fn deck() -> Vec<Vector3<f64>> {
    vec![
        Vector3::new(-0.015, 0.0075, 0.0),
        Vector3::new(-0.015, -0.0075, 0.0),
        Vector3::new(0.015, 0.0075, 0.0),
        Vector3::new(0.015, -0.0075, 0.0),
    ]
}

/// Four Lighthouse v2 stations at the corners of a 4 m room, 2.5 m up, a
/// four-receiver deck at 50 places: the stations, receivers and deck poses against the
/// truth within their σ; the scale from the deck alone.
#[test]
fn lighthouse_deck_at_fifty_places() {
    use wmps::sensors::LighthouseV2;
    let pi = std::f64::consts::PI;
    // Stations look down (pitch 0.5 rad) at the room's centre (x_T at yaw).
    let poses = vec![
        pose_at(Vector3::zeros(), 0.0, 0.5, 0.25 * pi),
        pose_at(Vector3::new(4.0, 0.0, 0.02), 0.3 * DEG, 0.5, 0.75 * pi),
        pose_at(Vector3::new(4.0, 4.0, -0.03), 0.0, 0.48, -0.75 * pi),
        pose_at(Vector3::new(0.0, 4.0, 0.01), -0.2 * DEG, 0.52, -0.25 * pi),
    ];
    let model = || -> Box<dyn SweepModel> { Box::new(LighthouseV2::default()) };
    let tr = probe_network(
        &model,
        &poses,
        &deck(),
        50,
        [(0.8, 3.2), (0.8, 3.2), (-2.4, -1.0)],
        1e-4,
        41,
    );
    let sol = orient(&tr.problem, &OrientOptions::default()).unwrap();
    check_probe_solution(&sol, &tr, "lighthouse deck");
    // The redundancy counts a probe's six unknowns, not its points' twelve.
    let n_ang = sol
        .residuals
        .iter()
        .filter(|r| matches!(r.kind, wmps::orient::ObservationKind::ScanAngle { .. }))
        .count();
    assert_eq!(sol.fit.redundancy, n_ang - 18 - 6 * 50);
}

/// wMPS fan-plane transmitters in the 10 m × 6 m room with a probe of four receivers
/// on a 0.3 m cross at 50 places.
#[test]
fn wmps_probe_at_fifty_places() {
    let tr0 = truth(1, 1, false);
    let offsets = vec![
        Vector3::new(0.15, 0.0, 0.0),
        Vector3::new(-0.15, 0.0, 0.0),
        Vector3::new(0.0, 0.15, 0.02),
        Vector3::new(0.0, -0.15, 0.05),
    ];
    let model = || -> Box<dyn SweepModel> { Box::new(FanTransmitter::typical()) };
    let sigma = FanTransmitter::typical().scan_angle_sigma();
    let tr = probe_network(
        &model,
        &tr0.poses,
        &offsets,
        50,
        [(1.5, 10.5), (1.5, 6.5), (-1.6, -0.2)],
        sigma,
        42,
    );
    let sol = orient(&tr.problem, &OrientOptions::default()).unwrap();
    check_probe_solution(&sol, &tr, "wMPS probe");
}

// ---- The start with tilt sensors (relative orientation with gravity) ----

/// Bar places within ±2 cm of one height over the 10 m × 6 m floor (no control
/// points): the eight-point start is refused (or poor); with tilt sensors on the
/// transmitters the levelled relative orientation (heading and baseline direction)
/// starts the network, which is then oriented within its σ.
#[test]
fn near_planar_points_start_with_tilt_sensors() {
    let tr = truth_with_relief(150, 51, true, 0.02);
    let n = 2 * 150;
    let mut p0 = problem(&tr, A, 61, None);
    p0.points.truncate(n);
    let s = Setup { tilt: true, ..A };
    let mut p1 = problem(&tr, s, 61, None);
    p1.points.truncate(n);
    // The truth without the control points (the solution lists only the bar ends).
    let mut trb = truth_with_relief(150, 51, true, 0.02);
    trb.points.truncate(n);
    let centre_err = |st: &NetworkState| -> f64 {
        let c: Vec<Vector3<f64>> = st
            .poses
            .iter()
            .map(|q| -(q.rotation.matrix().transpose() * q.translation))
            .collect();
        let ct: Vec<Vector3<f64>> = tr
            .poses
            .iter()
            .map(|q| -(q.rotation.matrix().transpose() * q.translation))
            .collect();
        let mut worst: f64 = 0.0;
        for a in 0..4 {
            for b in a + 1..4 {
                worst = worst.max(((c[a] - c[b]).norm() - (ct[a] - ct[b]).norm()).abs());
            }
        }
        worst
    };
    let with = initial_state(&p1).expect("the levelled start");
    let e1 = centre_err(&with);
    match initial_state(&p0) {
        Err(e) => eprintln!("eight-point start: refused: {e}; levelled: {e1:.2e} m"),
        Ok(st) => {
            let e0 = centre_err(&st);
            eprintln!("eight-point start: {e0:.2e} m; levelled: {e1:.2e} m");
            assert!(e1 < e0, "levelled {e1:.2e} m, eight-point {e0:.2e} m");
        }
    }
    // Good enough a start that the adjustment lands on the truth.
    assert!(e1 < 0.05, "{e1} m");
    let sol = orient(&p1, &OrientOptions::default()).unwrap();
    check_against_truth(&sol, &trb, &[0], "near-planar, tilt");
}

/// Two transmitters 1 mm apart (points 2–11 m away: parallax ~1e-4 rad), both with tilt
/// sensors: the levelled start is refused, naming the pair and the reason (the
/// transmitters coincide), and so is the eight-point fallback; never a wrong start.
#[test]
fn coincident_transmitters_with_tilt_sensors_are_refused_for_the_start() {
    let mut tr = truth(60, 52, false);
    tr.poses[1] = pose_at(Vector3::new(0.001, 0.0, 0.0), 0.4 * DEG, -0.3 * DEG, 2.1);
    let s = Setup { tilt: true, ..A };
    let p = problem(&tr, s, 62, None);
    let e = initial_state(&p).unwrap_err();
    eprintln!("coincident transmitters: {e}");
    assert!(matches!(e, OrientError::Start { .. }), "{e}");
    let msg = e.to_string();
    assert!(msg.contains("T1 and T2"), "{msg}");
    assert!(
        msg.contains("parallax") && msg.contains("coincide"),
        "{msg}"
    );
    // Moved 3 m away, the same transmitter starts the network.
    tr.poses[1] = pose_at(Vector3::new(3.0, 0.0, 0.0), 0.4 * DEG, -0.3 * DEG, 2.1);
    let p = problem(&tr, s, 62, None);
    assert!(initial_state(&p).is_ok());
}

// ---- Monte Carlo spread against the CRLB, with and without tilt sensors ----

/// The control datum (four control points, z up), scale bars, 150 places: over 400
/// seeded runs each, with and without tilt sensors, the spread of the transmitters'
/// heights (centre z) and headings (`φ = δ · u_T`), pooled over the four transmitters,
/// is within 10 % of the CRLB (the covariance at the truth); the relative σ of a pooled
/// rms over 400 runs is at most 1/√800 = 3.5 % even if the four moved as one, so 10 %
/// is ≥ 2.8σ. The same for the positioned points (bar ends and control points: rms of
/// the 3-D error and of its height). The gain of the tilt sensors, in the bound and in
/// the spread, is printed.
#[test]
fn monte_carlo_spread_of_heights_and_headings_against_the_crlb_with_and_without_tilt() {
    let tr = truth(150, 5, false);
    let s1 = Setup {
        bars: true,
        control: true,
        tilt: true,
        datum_control: true,
    };
    let s0 = Setup { tilt: false, ..s1 };
    let state = NetworkState {
        poses: tr.poses.clone(),
        points: tr.points.clone(),
    };
    let mut ob = OrientOptions::default();
    ob.solver.max_iterations = 0;
    ob.tests.reject = false;
    let centre = |q: &Pose<H, T>| -(q.rotation.matrix().transpose() * q.translation);
    let runs = 400;
    let mut figures = Vec::new();
    let mut figures_p = Vec::new();
    for (label, s) in [("without tilt", s0), ("with tilt", s1)] {
        let bound = orient_from(&problem(&tr, s, 0, None), &state, &ob).unwrap();
        let (mut bz, mut bh) = (0.0, 0.0);
        let (mut bp, mut bpz) = (0.0, 0.0);
        for p in &bound.points {
            bp += p.covariance.trace();
            bpz += p.covariance[(2, 2)];
        }
        for t in &bound.transmitters {
            bz += t.centre_covariance()[(2, 2)];
            bh += t.heading_sigma().powi(2);
        }
        let (mut mz, mut mh) = (0.0, 0.0);
        let (mut mp, mut mpz) = (0.0, 0.0);
        for run in 0..runs {
            let sol = orient(
                &problem(&tr, s, 5000 + run, None),
                &OrientOptions::default(),
            )
            .unwrap();
            for (k, p) in sol.points.iter().enumerate() {
                let e = p.position.coords() - tr.points[k];
                mp += e.norm_squared();
                mpz += e.z * e.z;
            }
            for (j, t) in sol.transmitters.iter().enumerate() {
                let ez = centre(&t.pose).z - centre(&tr.poses[j]).z;
                let u: Vector3<f64> = tr.poses[j].rotation.matrix().column(2).into();
                let eh = pose_error(&t.pose, &tr.poses[j]).fixed_rows::<3>(0).dot(&u);
                mz += ez * ez;
                mh += eh * eh;
            }
        }
        let n = 4.0;
        let (bz, bh) = ((bz / n).sqrt(), (bh / n).sqrt());
        let (mz, mh) = (
            (mz / (n * runs as f64)).sqrt(),
            (mh / (n * runs as f64)).sqrt(),
        );
        eprintln!(
            "{label}: height rms {:.2} µm (CRLB {:.2}), heading rms {:.4}″ (CRLB {:.4})",
            mz * 1e6,
            bz * 1e6,
            mh / wmps::sensors::ARCSEC,
            bh / wmps::sensors::ARCSEC
        );
        let np = tr.points.len() as f64;
        let (bp, bpz) = ((bp / np).sqrt(), (bpz / np).sqrt());
        let (mp, mpz) = (
            (mp / (np * runs as f64)).sqrt(),
            (mpz / (np * runs as f64)).sqrt(),
        );
        eprintln!(
            "{label}: points rms {:.2} µm (CRLB {:.2}), their heights {:.2} µm (CRLB {:.2})",
            mp * 1e6,
            bp * 1e6,
            mpz * 1e6,
            bpz * 1e6
        );
        assert!(
            (mp / bp - 1.0).abs() < 0.10,
            "{label}: points {mp:.3e} vs {bp:.3e}"
        );
        assert!(
            (mpz / bpz - 1.0).abs() < 0.10,
            "{label}: point heights {mpz:.3e} vs {bpz:.3e}"
        );
        figures_p.push((mp, mpz, bpz));
        assert!(
            (mz / bz - 1.0).abs() < 0.10,
            "{label}: heights {mz:.3e} vs {bz:.3e}"
        );
        assert!(
            (mh / bh - 1.0).abs() < 0.10,
            "{label}: headings {mh:.3e} vs {bh:.3e}"
        );
        figures.push((mz, bz, mh, bh));
    }
    let (w0, w1) = (figures[0], figures[1]);
    eprintln!(
        "gain of the tilt sensors: heights {:.3}× (CRLB {:.3}×), headings {:.3}× (CRLB {:.3}×)",
        w0.0 / w1.0,
        w0.1 / w1.1,
        w0.2 / w1.2,
        w0.3 / w1.3
    );
    eprintln!(
        "gain of the tilt sensors: point heights {:.3}× (CRLB {:.3}×)",
        figures_p[0].1 / figures_p[1].1,
        figures_p[0].2 / figures_p[1].2
    );
    // The bound with tilt readings added can only be tighter.
    assert!(w1.1 <= w0.1 && w1.3 <= w0.3 * (1.0 + 1e-9));
}
