//! A transmitter model defined here, outside the crate, through the public API only: a
//! three-sweep scanner whose swept surfaces are curved cones (no flat fans, no local
//! plane), resected and positioned. The crate reaches it only through `SweepModel`: the
//! linear start from planes fitted to its surfaces, the refinement and the model test
//! through its scan angle and gradient.

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::f64::consts::TAU;
use wmps::calibration::{resect, ResectionError, ResectionOptions, Target};
use wmps::frames::{Point, Pose, Rotation, H, T};
use wmps::network::MultiFanObservation;
use wmps::positioning::{locate, PositioningOptions, Sighting};
use wmps::sensors::{SensorError, SweepModel, ARCSEC};

/// Sweep `m` at `p = (x, y, z)`: `a = atan2(y, x)`, `w = k_m z / √(x² + y²)`,
/// `θ_m = a + asin(w) + φ_m + c_m w²` (mod 2π). With `c_m ≠ 0` the swept surface is not
/// a plane.
struct ConeScanner {
    k: [f64; 3],
    phi: [f64; 3],
    c: [f64; 3],
    sigma: f64,
}

impl ConeScanner {
    fn new() -> Self {
        Self {
            k: [-0.55, 0.6, 0.2],
            phi: [0.0, 0.4, -0.3],
            c: [0.01, -0.015, 0.02],
            sigma: 1.0 * ARCSEC,
        }
    }

    fn parts(&self, m: usize, p: &Vector3<f64>) -> Result<(f64, f64, f64), SensorError> {
        if m >= 3 {
            return Err(SensorError::NoSuchFan { fan: m, count: 3 });
        }
        if !p.iter().all(|x| x.is_finite()) {
            return Err(SensorError::NonFinite {
                item: "point swept by the cone scanner".into(),
            });
        }
        let r = (p.x * p.x + p.y * p.y).sqrt();
        let w = if r > 0.0 {
            self.k[m] * p.z / r
        } else {
            f64::INFINITY
        };
        // NaN-safe: an infinite or NaN w is refused too.
        if w.is_nan() || w.abs() >= 0.95 {
            return Err(SensorError::Unreachable {
                fan: m,
                x: p.x,
                y: p.y,
                z: p.z,
                reason: "too steep for the cone",
            });
        }
        Ok((p.y.atan2(p.x), r, w))
    }
}

impl SweepModel for ConeScanner {
    fn fan_count(&self) -> usize {
        3
    }
    fn scan_angle_sigma(&self) -> f64 {
        self.sigma
    }
    fn scan_angle(&self, m: usize, p: &Vector3<f64>) -> Result<f64, SensorError> {
        let (a, _, w) = self.parts(m, p)?;
        let th = (a + w.asin() + self.phi[m] + self.c[m] * w * w).rem_euclid(TAU);
        Ok(if th >= TAU { 0.0 } else { th })
    }
    fn scan_angle_with_gradient(
        &self,
        m: usize,
        p: &Vector3<f64>,
    ) -> Result<(f64, Vector3<f64>), SensorError> {
        let th = self.scan_angle(m, p)?;
        let (_, r, w) = self.parts(m, p)?;
        let r2 = r * r;
        let da = Vector3::new(-p.y / r2, p.x / r2, 0.0);
        let dw = Vector3::new(-w * p.x / r2, -w * p.y / r2, self.k[m] / r);
        let g = da + dw * (1.0 / (1.0 - w * w).sqrt() + 2.0 * self.c[m] * w);
        Ok((th, g))
    }
}

fn truth(rng: &mut ChaCha8Rng) -> Pose<H, T> {
    Pose::new(
        Rotation::from_euler_zyx(
            rng.random_range(-0.03..0.03),
            rng.random_range(-0.03..0.03),
            rng.random_range(0.0..TAU),
        ),
        Vector3::new(
            rng.random_range(-0.5..0.5),
            rng.random_range(-0.5..0.5),
            rng.random_range(-0.2..0.2),
        ),
    )
}

/// `k` targets at 2.5–7 m all around the scanner, heights ±1.2 m (in T), as targets
/// in H.
fn targets(rng: &mut ChaCha8Rng, pose: &Pose<H, T>, k: usize) -> Vec<Target> {
    (0..k)
        .map(|i| {
            let az = (i as f64 + rng.random_range(0.0..0.8)) * TAU / k as f64;
            let rho = rng.random_range(2.5..7.0);
            let p_t = Vector3::new(rho * az.cos(), rho * az.sin(), rng.random_range(-1.2..1.2));
            let p_h = pose.rotation.matrix().transpose() * (p_t - pose.translation);
            Target {
                id: format!("C{i:02}"),
                position: Point::new(p_h.x, p_h.y, p_h.z),
            }
        })
        .collect()
}

fn observe(
    tx: &ConeScanner,
    pose: &Pose<H, T>,
    targets: &[Target],
    rng: &mut ChaCha8Rng,
) -> Vec<MultiFanObservation> {
    let nd = Normal::new(0.0, tx.sigma).unwrap();
    targets
        .iter()
        .enumerate()
        .map(|(k, tg)| {
            let p = pose.transform(tg.position.coords());
            MultiFanObservation {
                target: k,
                angles: (0..3)
                    .map(|m| {
                        tx.scan_angle(m, &p)
                            .ok()
                            .map(|a| (a + nd.sample(rng)).rem_euclid(TAU))
                    })
                    .collect(),
            }
        })
        .collect()
}

#[test]
fn noise_free_custom_model_is_recovered_exactly() {
    let tx = ConeScanner::new();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let pose = truth(&mut rng);
    let tg = targets(&mut rng, &pose, 10);
    let mut obs = observe(&tx, &pose, &tg, &mut rng);
    for (o, t) in obs.iter_mut().zip(&tg) {
        let p = pose.transform(t.position.coords());
        o.angles = (0..3).map(|m| tx.scan_angle(m, &p).ok()).collect();
    }
    let opts = ResectionOptions {
        scan_angle_sigma: tx.sigma,
        ..ResectionOptions::default()
    };
    let rep = resect(&tx, &tg, &obs, &opts).unwrap();
    assert!(rep.fit.passed && rep.is_trusted(), "{}", rep.fit);
    assert!(rep.pose.rotation.angle_to(&pose.rotation) < 1e-9);
    assert!((rep.pose.translation - pose.translation).norm() < 1e-9);
    // 30 angles: redundancy 24, and every angle is in the residuals.
    assert_eq!(rep.fit.redundancy, 24);
    assert_eq!(rep.residuals.len(), 30);
    assert!(rep.residuals.iter().all(|r| r.used && r.w.is_finite()));
}

/// Seeded: 150 noisy resections. The spread of the pose error matches the reported
/// covariance (mean NEES of 6 dof within 4σ of 6, σ = √(12/150) ≈ 0.28), and the model
/// test passes at its rate (α = 0.1 %: at most 3 failures).
#[test]
fn custom_model_resection_spread_matches_its_covariance() {
    let tx = ConeScanner::new();
    let mut rng = ChaCha8Rng::seed_from_u64(77);
    let opts = ResectionOptions {
        scan_angle_sigma: tx.sigma,
        ..ResectionOptions::default()
    };
    let n = 150;
    let (mut nees, mut failed) = (0.0, 0);
    for _ in 0..n {
        let pose = truth(&mut rng);
        let tg = targets(&mut rng, &pose, 10);
        let obs = observe(&tx, &pose, &tg, &mut rng);
        let rep = resect(&tx, &tg, &obs, &opts).unwrap();
        failed += usize::from(!rep.fit.passed);
        let d = pose.rotation.local(&rep.pose.rotation);
        let e = rep.pose.translation - pose.translation;
        let x = Vector6::new(d.x, d.y, d.z, e.x, e.y, e.z);
        let ci: Matrix6<f64> = rep.covariance.try_inverse().unwrap();
        nees += x.dot(&(ci * x));
    }
    let mean = nees / n as f64;
    eprintln!("custom model, resection: mean NEES {mean:.3} (6 expected), {failed} of {n} model tests failed");
    assert!(
        (6.0 - 1.13..=6.0 + 1.13).contains(&mean),
        "mean NEES {mean}"
    );
    assert!(failed <= 3, "{failed} model tests failed");
}

/// A target the scanner cannot reach at the solved pose: the error names the target
/// and the fan (from 1).
#[test]
fn an_unreachable_target_is_named_with_its_fan() {
    let tx = ConeScanner::new();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let pose = truth(&mut rng);
    let mut tg = targets(&mut rng, &pose, 10);
    let mut obs = observe(&tx, &pose, &tg, &mut rng);
    // A target nearly above the scanner, given angles it cannot have.
    let p_t = Vector3::new(0.05, 0.02, 3.0);
    let p_h = pose.rotation.matrix().transpose() * (p_t - pose.translation);
    tg.push(Target {
        id: "ZENITH".into(),
        position: Point::new(p_h.x, p_h.y, p_h.z),
    });
    obs.push(MultiFanObservation {
        target: 10,
        angles: vec![None, Some(1.0), None],
    });
    let e = resect(&tx, &tg, &obs, &ResectionOptions::default()).unwrap_err();
    assert!(matches!(e, ResectionError::Unreachable { .. }), "{e}");
    let msg = e.to_string();
    assert!(
        msg.contains("target ZENITH") && msg.contains("fan 2"),
        "{msg}"
    );
}

/// Seeded: a receiver positioned from four custom scanners of known pose, 200 trials;
/// the mean NEES (3 dof) within 4σ of 3 (σ = √(6/200)).
#[test]
fn custom_model_positioning_spread_matches_its_covariance() {
    let tx = ConeScanner::new();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let nd = Normal::new(0.0, tx.sigma).unwrap();
    let poses: Vec<Pose<H, T>> = [
        (0.0, 0.0, 0.3),
        (8.0, 0.0, 2.0),
        (8.0, 8.0, -1.5),
        (0.0, 8.0, 4.0),
    ]
    .iter()
    .map(|&(x, y, yaw)| {
        let r: Rotation<H, T> = Rotation::from_euler_zyx(0.01, -0.02, yaw);
        Pose::new(r, -(r.matrix() * Vector3::new(x, y, 0.2)))
    })
    .collect();
    let n = 200;
    let mut nees = 0.0;
    for _ in 0..n {
        let receiver = Vector3::new(
            rng.random_range(2.0..6.0),
            rng.random_range(2.0..6.0),
            rng.random_range(-0.5..1.0),
        );
        let sightings: Vec<Sighting<'_, [Option<f64>; 3]>> = poses
            .iter()
            .map(|pose| {
                let p_t = pose.transform(&receiver);
                let mut angles = [None; 3];
                for (m, a) in angles.iter_mut().enumerate() {
                    *a = tx
                        .scan_angle(m, &p_t)
                        .ok()
                        .map(|x| (x + nd.sample(&mut rng)).rem_euclid(TAU));
                }
                Sighting {
                    transmitter: &tx,
                    pose: *pose,
                    angles,
                    pose_covariance: None,
                }
            })
            .collect();
        let rep = locate(&sightings, &PositioningOptions::default()).unwrap();
        assert!(rep.termination.converged());
        assert_eq!(rep.residuals.len(), 12);
        let e = rep.position.coords() - receiver;
        let ci: Matrix3<f64> = rep.covariance.try_inverse().unwrap();
        nees += e.dot(&(ci * e));
    }
    let mean = nees / n as f64;
    let band = 4.0 * (6.0 / n as f64).sqrt();
    eprintln!("custom model, positioning: mean NEES {mean:.3} (3 expected)");
    assert!((mean - 3.0).abs() < band, "mean NEES {mean}");
}
