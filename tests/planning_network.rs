//! Network design (issue 14): the predicted positioning uncertainty of a four-transmitter
//! network checked against a seeded Monte Carlo of `wmps::positioning::locate` at a few
//! points (scan-angle noise alone, then with the transmitters' pose errors), the map's
//! grid, CSV and marking of points seen by fewer than two transmitters, and refusals.
//! The README's figures: `cargo test --release --test planning_network -- --nocapture
//! --test-threads 1`.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use std::f64::consts::TAU;
use wmps::frames::{Pose, Rotation, H, T};
use wmps::nalgebra::{Matrix3, Matrix6, Vector3};
use wmps::planning::network::{
    point_uncertainty, uncertainty_map, MapGrid, MapOptions, Station, MAP_HEADER,
};
use wmps::positioning::{locate, PositioningOptions, Sighting};
use wmps::sensors::{FanTransmitter, SweepModel, ARCSEC};

/// Monte Carlo trials per point: the sample σ's relative standard error is
/// `1/√(2·2000) ≈ 1.6 %`, so the 10 % band is over 6 standard errors.
const TRIALS: usize = 2000;

/// Four transmitters at the corners of a 8 m × 6 m hall, 0.5 m to 1.2 m high, each
/// turned towards the middle.
fn poses() -> Vec<Pose<H, T>> {
    [
        (0.0, 0.0, 0.5, 0.6),
        (8.0, 0.0, 1.2, 2.4),
        (8.0, 6.0, 0.8, -2.4),
        (0.0, 6.0, 1.0, -0.7),
    ]
    .iter()
    .map(|&(x, y, z, yaw)| {
        let r: Rotation<H, T> = Rotation::from_euler_zyx(0.01, -0.02, yaw);
        Pose::new(r, -(r.matrix() * Vector3::new(x, y, z)))
    })
    .collect()
}

fn stations<'a>(tx: &'a FanTransmitter, cov: Option<Matrix6<f64>>) -> Vec<Station<'a>> {
    poses()
        .into_iter()
        .map(|pose| Station {
            pose_covariance: cov,
            ..Station::new(tx, pose)
        })
        .collect()
}

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    StandardNormal.sample(rng)
}

/// The sample covariance of `locate`'s position over seeded trials: scan angles with
/// the transmitter's σ, and (with `pose_sigma`) each transmitter's true pose drawn from
/// its covariance per trial, `locate` given the nominal poses.
fn monte_carlo(
    tx: &FanTransmitter,
    p: &Vector3<f64>,
    pose_sigma: Option<(f64, f64)>,
    seed: u64,
) -> Matrix3<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let nominal = poses();
    let sigma = tx.scan_angle_sigma();
    let mut errs = Vec::with_capacity(TRIALS);
    for _ in 0..TRIALS {
        let sightings: Vec<Sighting> = nominal
            .iter()
            .map(|pose| {
                let truth = match pose_sigma {
                    Some((sr, st)) => {
                        let d =
                            Vector3::new(normal(&mut rng), normal(&mut rng), normal(&mut rng)) * sr;
                        let e =
                            Vector3::new(normal(&mut rng), normal(&mut rng), normal(&mut rng)) * st;
                        Pose::new(pose.rotation.retract(&d), pose.translation + e)
                    }
                    None => *pose,
                };
                let p_t = truth.transform(p);
                let mut angle = |m: usize| {
                    let a = tx.scan_angle(m, &p_t).expect("the fan sweeps the point")
                        + sigma * normal(&mut rng);
                    Some(a.rem_euclid(TAU))
                };
                let angles = [angle(0), angle(1)];
                Sighting {
                    transmitter: tx as &dyn SweepModel,
                    pose: *pose,
                    angles,
                    pose_covariance: None,
                }
            })
            .collect();
        let r = locate(&sightings, &PositioningOptions::default()).expect("located");
        errs.push(r.position.coords() - p);
    }
    let mean = errs.iter().sum::<Vector3<f64>>() / TRIALS as f64;
    errs.iter()
        .map(|e| (e - mean) * (e - mean).transpose())
        .sum::<Matrix3<f64>>()
        / (TRIALS - 1) as f64
}

fn check(predicted: &Matrix3<f64>, mc: &Matrix3<f64>, what: &str) {
    for k in 0..3 {
        let (p, m) = (predicted[(k, k)].sqrt(), mc[(k, k)].sqrt());
        assert!(
            (p / m - 1.0).abs() < 0.10,
            "{what}, axis {k}: predicted σ {p:e} m, Monte Carlo {m:e} m"
        );
    }
    let (p, m) = (predicted.trace().sqrt(), mc.trace().sqrt());
    println!(
        "{what}: σ_3d predicted {:.2} µm, Monte Carlo {:.2} µm, ratio {:.3}",
        p * 1e6,
        m * 1e6,
        p / m
    );
    assert!(
        (p / m - 1.0).abs() < 0.10,
        "{what}, σ_3d: predicted {p:e} m, Monte Carlo {m:e} m"
    );
}

const POINTS: [[f64; 3]; 3] = [[4.0, 3.0, 1.0], [1.5, 4.5, 0.3], [6.5, 1.0, 1.8]];

#[test]
fn the_predicted_sigma_matches_a_monte_carlo_of_locate() {
    let tx = FanTransmitter::typical();
    let st = stations(&tx, None);
    for (k, p) in POINTS.iter().enumerate() {
        let p = Vector3::from(*p);
        let u = point_uncertainty(&st, &p, &MapOptions::default()).unwrap();
        assert_eq!(u.seen_by, 4);
        let cov = u.covariance.expect("a σ");
        assert_eq!(Some(cov), u.covariance_scan, "no pose covariance");
        let mc = monte_carlo(&tx, &p, None, 100 + k as u64);
        check(&cov, &mc, &format!("point {p:?}"));
        let g = u.gdop.unwrap();
        assert!(g > 0.5 && g < 100.0, "gdop {g}");
    }
}

#[test]
fn the_pose_covariance_is_propagated_and_matches_a_monte_carlo() {
    let tx = FanTransmitter::typical();
    // 2″ per rotation axis, 20 µm per coordinate: of the order of the scan-angle part.
    let (sr, s_t) = (2.0 * ARCSEC, 20e-6);
    let mut c = Matrix6::zeros();
    for i in 0..6 {
        c[(i, i)] = if i < 3 { sr * sr } else { s_t * s_t };
    }
    let st = stations(&tx, Some(c));
    for (k, p) in POINTS.iter().enumerate() {
        let p = Vector3::from(*p);
        let u = point_uncertainty(&st, &p, &MapOptions::default()).unwrap();
        let cov = u.covariance.unwrap();
        let scan = u.covariance_scan.unwrap();
        // The pose part is not negligible here (otherwise the test could not fail).
        assert!(
            cov.trace() > 1.3 * scan.trace(),
            "pose part {:e} vs scan {:e}",
            cov.trace(),
            scan.trace()
        );
        let mc = monte_carlo(&tx, &p, Some((sr, s_t)), 200 + k as u64);
        check(&cov, &mc, &format!("point {p:?} with pose errors"));
        // The scan-angle part alone does not explain the spread.
        assert!(scan.trace().sqrt() < 0.9 * mc.trace().sqrt());
    }
}

#[test]
fn the_map_matches_the_point_prediction_and_writes_its_csv() {
    let tx = FanTransmitter::typical();
    let st = stations(&tx, None);
    let grid = MapGrid::around(&st, 0.5, 1.0).unwrap();
    // Centres span 8 × 6 m; a margin of 2 m each side.
    assert!((grid.x_min + 2.0).abs() < 1e-12 && (grid.y_min + 2.0).abs() < 1e-12);
    assert_eq!((grid.nx, grid.ny), (25, 21));
    let map = uncertainty_map(&st, &grid, &MapOptions::default()).unwrap();
    assert_eq!(map.points.len(), 25 * 21);
    let p = map.points[10 * 25 + 12];
    assert_eq!(p.position, Vector3::new(4.0, 3.0, 1.0));
    let q = point_uncertainty(&st, &p.position, &MapOptions::default()).unwrap();
    assert_eq!(p, q);
    let csv = map.to_csv();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some(MAP_HEADER));
    assert_eq!(lines.clone().count(), 25 * 21);
    let row: Vec<&str> = lines.nth(10 * 25 + 12).unwrap().split(',').collect();
    assert_eq!(row.len(), 9);
    let s3: f64 = row[6].parse().unwrap();
    assert!((s3 / p.sigma_3d().unwrap() - 1.0).abs() < 1e-12);
    assert_eq!(row[8], "4");
    let (lo, hi) = map.sigma_range().unwrap();
    assert!(lo > 0.0 && hi > lo);
    let mut s: Vec<f64> = map.points.iter().filter_map(|p| p.sigma_3d()).collect();
    s.sort_by(f64::total_cmp);
    let mut g: Vec<f64> = map.points.iter().filter_map(|p| p.gdop).collect();
    g.sort_by(f64::total_cmp);
    println!(
        "map {} × {} at z = 1 m: σ_3d min / median / max {:.2} / {:.2} / {:.2} µm; \
         GDOP min / median {:.2} / {:.2}; at (4, 3, 1): σ_3d {:.2} µm, GDOP {:.2}",
        grid.nx,
        grid.ny,
        lo * 1e6,
        s[s.len() / 2] * 1e6,
        hi * 1e6,
        g[0],
        g[g.len() / 2],
        p.sigma_3d().unwrap() * 1e6,
        p.gdop.unwrap()
    );
}

#[test]
fn points_seen_by_fewer_than_two_transmitters_are_marked() {
    let tx = FanTransmitter::typical();
    let st = stations(&tx, None);
    // A range of 5 m: the far corners of the hall are seen by one transmitter alone.
    let opts = MapOptions {
        max_range: Some(5.0),
    };
    let u = point_uncertainty(&st, &Vector3::new(-1.5, -1.5, 0.5), &opts).unwrap();
    assert_eq!(u.seen_by, 1);
    assert!(u.covariance.is_none() && u.gdop.is_none() && u.sigma_3d().is_none());
    let grid = MapGrid::around(&st, 0.5, 1.0).unwrap();
    let map = uncertainty_map(&st, &grid, &opts).unwrap();
    let marked = map.points.iter().filter(|p| p.seen_by < 2).count();
    assert!(marked > 0 && marked < map.points.len());
    assert!(map
        .points
        .iter()
        .all(|p| (p.seen_by >= 2) || p.covariance.is_none()));
    let csv = map.to_csv();
    assert!(csv
        .lines()
        .any(|l| l.ends_with(",,,,,,1") || l.ends_with(",,,,,,0")));
}

#[test]
fn bad_networks_and_grids_are_refused_naming_the_item() {
    let tx = FanTransmitter::typical();
    let mut st = stations(&tx, None);
    let opts = MapOptions::default();
    let p = Vector3::new(4.0, 3.0, 1.0);
    let e = point_uncertainty(&[], &p, &opts).unwrap_err().to_string();
    assert!(e.contains("transmitters"), "{e}");
    let e = point_uncertainty(&st, &Vector3::new(f64::NAN, 0.0, 0.0), &opts)
        .unwrap_err()
        .to_string();
    assert!(e.contains("point"), "{e}");
    let mut c = Matrix6::identity();
    c[(0, 0)] = -1.0;
    st[2].pose_covariance = Some(c);
    let e = point_uncertainty(&st, &p, &opts).unwrap_err().to_string();
    assert!(
        e.contains("transmitter 3") && e.contains("positive semidefinite"),
        "{e}"
    );
    st[2].pose_covariance = None;
    st[1].pose.translation.x = f64::INFINITY;
    let e = point_uncertainty(&st, &p, &opts).unwrap_err().to_string();
    assert!(e.contains("transmitter 2"), "{e}");
    let st = stations(&tx, None);
    for step in [0.0, -1.0, f64::NAN, 1e-7] {
        let e = MapGrid::around(&st, step, 1.0).unwrap_err().to_string();
        assert!(e.contains("grid"), "step {step}: {e}");
    }
    let e = MapGrid::around(&st, 0.5, f64::NAN).unwrap_err().to_string();
    assert!(e.contains("height"), "{e}");
    let bad_range = MapOptions {
        max_range: Some(-1.0),
    };
    let e = point_uncertainty(&st, &p, &bad_range)
        .unwrap_err()
        .to_string();
    assert!(e.contains("max range"), "{e}");
}
