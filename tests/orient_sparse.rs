//! The reduced system's sparse path (issue 13): on a corridor of 14 transmitters where
//! each sees only its neighbours (a point within 7 m along the corridor), the sparse
//! Cholesky and the dense one give the same solution and covariance, for a held
//! transmitter datum and for inner constraints, with and without tilt sensors.

use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use wmps::frames::{Pose, Rotation, H, I, T};
use wmps::orient::{
    orient, Datum, NetworkPoint, NetworkProblem, NetworkSolution, NetworkTransmitter,
    OrientOptions, PointObservation, ReducedSolver, ScaleBar, TiltObservation,
};
use wmps::sensors::{FanTransmitter, Inclinometer, SweepModel, TiltReading, TiltSensorModel};

/// `m` transmitters every 4 m along a corridor (alternately at y = 0 and 3 m), a 1 m
/// scale bar at `places` places between them; a point is seen by the transmitters
/// within 7 m of it along x (two or three).
fn corridor(m: usize, places: usize, datum: Datum, tilt: bool, seed: u64) -> NetworkProblem {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let deg = std::f64::consts::PI / 180.0;
    let centres: Vec<Vector3<f64>> = (0..m)
        .map(|j| {
            Vector3::new(
                4.0 * j as f64,
                if j % 2 == 0 { 0.0 } else { 3.0 },
                0.1 * ((j % 3) as f64 - 1.0),
            )
        })
        .collect();
    let poses: Vec<Pose<H, T>> = centres
        .iter()
        .enumerate()
        .map(|(j, c)| {
            if j == 0 {
                return Pose::identity();
            }
            let r_th: Rotation<T, H> =
                Rotation::from_euler_zyx(0.3 * deg, -0.2 * deg, 0.7 * j as f64);
            let r = r_th.inverse();
            Pose::new(r, -(r.matrix() * c))
        })
        .collect();
    let tx = FanTransmitter::typical();
    let noise = Normal::new(0.0, tx.scan_angle_sigma()).unwrap();
    let mut p = NetworkProblem::new(datum);
    let inc = Inclinometer::default();
    let inc_noise = Normal::new(0.0, inc.sigma).unwrap();
    for pose in &poses {
        let j = p.transmitters.len();
        let mut t = NetworkTransmitter::new(format!("T{}", j + 1), FanTransmitter::typical());
        if tilt {
            // R_TS = I: the sensor reads the transmitter's own tilt.
            let r_ts: Rotation<T, I> = Rotation::identity();
            let clean = inc.predict(&(r_ts * pose.rotation)).unwrap();
            let reading = TiltReading::new(
                clean.alpha + inc_noise.sample(&mut rng),
                clean.beta + inc_noise.sample(&mut rng),
            );
            let obs = TiltObservation::from_reading(&inc, &reading, r_ts).unwrap();
            t = t.with_tilt(obs);
        }
        p.transmitters.push(t);
    }
    let len = 4.0 * (m - 1) as f64;
    for i in 0..places {
        let c = Vector3::new(
            rng.random_range(1.0..len - 1.0),
            rng.random_range(0.5..2.5),
            rng.random_range(-1.6..-0.2),
        );
        let d = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        )
        .normalize();
        for (e, x) in [("a", c - d * 0.5), ("b", c + d * 0.5)] {
            let observations = poses
                .iter()
                .enumerate()
                .filter(|(j, _)| (centres[*j].x - c.x).abs() < 7.0)
                .map(|(j, pose)| {
                    let pt = pose.transform(&x);
                    PointObservation {
                        transmitter: format!("T{}", j + 1),
                        angles: (0..2)
                            .map(|f| {
                                tx.scan_angle(f, &pt).ok().map(|a| {
                                    (a + noise.sample(&mut rng)).rem_euclid(std::f64::consts::TAU)
                                })
                            })
                            .collect(),
                    }
                })
                .collect();
            p.points.push(NetworkPoint {
                id: format!("B{i:04}{e}"),
                observations,
            });
        }
        p.scale_bars.push(ScaleBar {
            ends: [format!("B{i:04}a"), format!("B{i:04}b")],
            length: 1.0,
            sigma: 10e-6,
        });
    }
    p
}

fn solve(p: &NetworkProblem, how: ReducedSolver) -> NetworkSolution {
    let mut o = OrientOptions::default();
    o.full_covariance = true;
    o.reduced_solver = how;
    orient(p, &o).unwrap_or_else(|e| panic!("{how:?}: {e}"))
}

/// `|a − b| ≤ tol · scale` entry by entry.
fn close(what: &str, a: &[f64], b: &[f64], scale: f64, tol: f64) {
    assert_eq!(a.len(), b.len(), "{what}");
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(
            (x - y).abs() <= tol * scale,
            "{what}[{i}]: {x} vs {y} (scale {scale})"
        );
    }
}

fn compare(p: &NetworkProblem) {
    let d = solve(p, ReducedSolver::Dense);
    let s = solve(p, ReducedSolver::Sparse);
    assert_eq!(d.rejected.len(), s.rejected.len());
    assert!(
        (d.fit.weighted_sum - s.fit.weighted_sum).abs() <= 1e-9 * d.fit.weighted_sum,
        "Ω {} vs {}",
        d.fit.weighted_sum,
        s.fit.weighted_sum
    );
    assert_eq!(d.fit.redundancy, s.fit.redundancy);
    // The solution: the poses (rotation entries and translations, m) and the points.
    let flat = |x: &NetworkSolution| -> Vec<f64> {
        let mut v = Vec::new();
        for t in &x.transmitters {
            let iso = t.pose.to_nalgebra();
            v.extend(iso.rotation.to_rotation_matrix().matrix().iter().copied());
            v.extend(iso.translation.vector.iter().copied());
        }
        for q in &x.points {
            v.extend(q.position.coords().iter().copied());
        }
        v
    };
    // 1e-9 relative to the corridor's size (~50 m): 50 nm, far below σ (~10 µm); the
    // two paths converge to the same minimum within the step tolerance.
    close("solution", &flat(&d), &flat(&s), 50.0, 1e-9);
    let cd = d.pose_covariance.as_ref().expect("dense covariance");
    let cs = s.pose_covariance.as_ref().expect("sparse covariance");
    let big = cd.amax();
    assert!(big > 0.0);
    close("pose covariance", cd.as_slice(), cs.as_slice(), big, 1e-9);
    for (a, b) in d.points.iter().zip(&s.points) {
        let sc = a.covariance.amax();
        close(
            "point covariance",
            a.covariance.as_slice(),
            b.covariance.as_slice(),
            sc,
            1e-9,
        );
    }
}

#[test]
fn corridor_sparse_equals_dense_held_transmitter() {
    let p = corridor(14, 300, Datum::Transmitter { id: "T1".into() }, false, 1);
    compare(&p);
}

#[test]
fn corridor_sparse_equals_dense_inner_constraints() {
    let p = corridor(14, 300, Datum::Free, false, 2);
    compare(&p);
}

#[test]
fn corridor_sparse_equals_dense_with_tilt_sensors() {
    // The held transmitter keeps its two tilts (a 6 × 2 basis block); inner constraints
    // keep all tilts (four gauge directions).
    let p = corridor(14, 300, Datum::Transmitter { id: "T1".into() }, true, 3);
    compare(&p);
    let p = corridor(14, 300, Datum::Free, true, 4);
    compare(&p);
}
