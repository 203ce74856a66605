//! The conformance suite of a calibration backend: what any [`CalibrationBackend`] —
//! the crate's or one written downstream — must do to be trusted as much as ours.
//!
//! [`run`] returns a typed [`ConformanceReport`] of named [`Check`]s;
//! [`assert_conforms`] panics with the failed ones (for tests). A panic of the backend
//! inside a check is caught and fails that check.
//!
//! # The checks
//! - `noise-free recovery (simulated rig)`: a noise-free simulation ([`crate::sim`], 8
//!   postures, with and without the mechanical adjustment) through resection: the
//!   estimate within 1e-8 rad (0.002″) of the true R_TI.
//! - `noise-free recovery (exact postures)`: exact pairs, 10 postures: within 1e-10 rad.
//! - `posture order`: the postures reversed: the same estimate (1e-9 rad) and σ (1e-6
//!   relative).
//! - `heading of H`: H turned about the vertical by 1 rad (`R_HT,n → R_HT,n Rz(−1)`):
//!   the spin axes and readings are unchanged, so is the estimate (1e-9 rad) — the
//!   heading is unobservable ([`doc::model`](crate::doc::model#rotation-between-transmitter-and-inclinometer)).
//! - `σ against Monte Carlo`: [`ConformanceOptions::trials`] seeded trials of 14
//!   postures (tilts 0.5–2° round the circle; posture rotations with σ 0.5″, readings
//!   with the inclinometer's 2″, drawn from exactly the covariances the problem
//!   declares), with and without the mechanical adjustment: per Euler angle, the rms
//!   error against the rms reported σ. The rms of `n` trials has a relative sampling
//!   error of `1/√(2n)` (4.1 % at the default 300), so the default tolerance of 20 %
//!   is ≈ 5 of those: a failure is a σ that is wrong, not bad luck.
//! - `too few postures`: one posture: refused (an `Err`).
//! - `one tilt`: eight postures with one spin axis (only the heading varies): refused.
//! - `tilts about one axis`: exact pairs whose spin axes vary along one horizontal
//!   direction only: refused, or the truth recovered (1e-8 rad): never a confident
//!   wrong answer.
//! - `adversarial input`: NaN, infinite and huge readings and covariances, zero
//!   covariances, readings at the range's edge, nearly coincident spin axes. Where the
//!   problem's constructor accepts the input, the backend must not panic and must
//!   return an error or a report with a finite rotation.

use super::backends::CalibrationBackend;
use super::data::NoiseModel;
use super::problem::{CalibrationProblem, PostureEstimate};
use crate::frames::{Rotation, H, I, T};
use crate::sensors::{Inclinometer, TiltReading, TiltSensorModel, ARCSEC};
use crate::sim::{simulate_seeded, RigConfig};
use nalgebra::{Matrix3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use std::fmt;
use std::panic::{catch_unwind, AssertUnwindSafe};

/// Settings of the suite.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct ConformanceOptions {
    /// Monte Carlo trials per configuration. Default 300.
    pub trials: usize,
    /// Relative tolerance of the rms error against the rms σ. Default 0.2 (≈ 5 sampling
    /// errors at 300 trials; see the module docs).
    pub sigma_tolerance: f64,
    /// Seed of the Monte Carlo and of the simulations. Default 2017.
    pub seed: u64,
}

impl Default for ConformanceOptions {
    fn default() -> Self {
        Self {
            trials: 300,
            sigma_tolerance: 0.2,
            seed: 2017,
        }
    }
}

/// One named check of the suite.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct Check {
    /// The check's name (see the module docs).
    pub name: &'static str,
    /// Whether the backend passed it.
    pub passed: bool,
    /// What was measured, against what: a human report (a sentence for the reader of
    /// [`ConformanceReport`]'s `Display`), not a result to match on — the typed
    /// results are [`passed`](Self::passed) and the backend's own
    /// [`CalibrationReport`](super::CalibrationReport) / [`CalibrationError`](super::CalibrationError).
    pub detail: String,
}

/// The result of [`run`].
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct ConformanceReport {
    /// The backend's name.
    pub backend: &'static str,
    /// The checks, in the order of the module docs.
    pub checks: Vec<Check>,
}

impl ConformanceReport {
    /// Whether every check passed.
    pub fn passed(&self) -> bool {
        self.checks.iter().all(|c| c.passed)
    }

    /// The failed checks.
    pub fn failures(&self) -> impl Iterator<Item = &Check> {
        self.checks.iter().filter(|c| !c.passed)
    }
}

impl fmt::Display for ConformanceReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "conformance of backend {}:", self.backend)?;
        for c in &self.checks {
            writeln!(
                f,
                "  [{}] {}: {}",
                if c.passed { "pass" } else { "FAIL" },
                c.name,
                c.detail
            )?;
        }
        Ok(())
    }
}

/// Runs the suite on `backend` with the default options and panics, listing the failed
/// checks, unless every one passes.
pub fn assert_conforms(backend: &dyn CalibrationBackend) {
    let report = run(backend, &ConformanceOptions::default());
    assert!(report.passed(), "{report}");
}

/// Runs every check of the suite (see the module docs) on `backend`.
pub fn run(backend: &dyn CalibrationBackend, options: &ConformanceOptions) -> ConformanceReport {
    let checks = vec![
        guarded("noise-free recovery (simulated rig)", || {
            noise_free_sim(backend, options.seed)
        }),
        guarded("noise-free recovery (exact postures)", || {
            noise_free_exact(backend)
        }),
        guarded("posture order", || posture_order(backend, options.seed)),
        guarded("heading of H", || heading(backend, options.seed)),
        guarded("σ against Monte Carlo", || monte_carlo(backend, options)),
        guarded("too few postures", || too_few(backend)),
        guarded("one tilt", || one_tilt(backend)),
        guarded("tilts about one axis", || one_axis(backend)),
        guarded("adversarial input", || adversarial(backend)),
    ];
    ConformanceReport {
        backend: backend.name(),
        checks,
    }
}

/// The outcome of one check's helper: `Ok(detail)` passes, `Err(detail)` fails; the
/// text on either side is the check's [`Check::detail`], a human report (the suite's
/// only text result, on purpose: it says what was measured against what).
type Outcome = Result<String, String>;

/// A check run with panics caught: `Ok(detail)` passes, `Err(detail)` fails.
fn guarded(name: &'static str, f: impl FnOnce() -> Outcome) -> Check {
    let (passed, detail) = match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(d)) => (true, d),
        Ok(Err(d)) => (false, d),
        Err(p) => (
            false,
            format!(
                "the backend panicked: {}",
                p.downcast_ref::<String>()
                    .map(String::as_str)
                    .or_else(|| p.downcast_ref::<&str>().copied())
                    .unwrap_or("(no message)")
            ),
        ),
    };
    Check {
        name,
        passed,
        detail,
    }
}

/// The true rotation of the exact-posture checks.
fn truth() -> Rotation<T, I> {
    Rotation::from_euler_zyx(
        0.4f64.to_radians(),
        -0.25f64.to_radians(),
        80f64.to_radians(),
    )
}

/// Posture `n` of `count`: tilt 0.5–2° in a direction spread round the circle, a random
/// heading.
fn posture_rotation(rng: &mut ChaCha8Rng, n: usize, count: usize) -> Rotation<H, T> {
    let dir = std::f64::consts::TAU * (n as f64 + rng.random::<f64>() * 0.5) / count as f64;
    let tilt = (0.5 + 1.5 * rng.random::<f64>()).to_radians();
    let heading = rng.random::<f64>() * std::f64::consts::TAU;
    let axis = Vector3::new(dir.cos(), dir.sin(), 0.0);
    Rotation::<H, T>::from_axis_angle(&axis, tilt) * Rotation::<H, H>::rz(heading)
}

/// The declared σ of each posture's rotation in the exact-posture problems.
const SIGMA_ROT: f64 = 0.5 * ARCSEC;

/// A problem of `count` postures from `poses`; with `noisy`, errors drawn from the
/// declared covariances.
fn problem_from(
    rng: &mut ChaCha8Rng,
    poses: &[Rotation<H, T>],
    mechanical: bool,
    noisy: bool,
) -> Result<CalibrationProblem, String> {
    let inc = Inclinometer::default();
    let noise = NoiseModel::default();
    let r_ti = truth();
    let mut n01 = || -> f64 { StandardNormal.sample(&mut *rng) };
    let mut postures = Vec::with_capacity(poses.len());
    for r_ht in poses {
        let mut reading = inc
            .predict(&(r_ti * *r_ht))
            .map_err(|e| format!("simulating a reading: {e}"))?;
        let mut est = *r_ht;
        if noisy {
            reading.alpha += noise.inclinometer * n01();
            reading.beta += noise.inclinometer * n01();
            let d = Vector3::new(n01(), n01(), n01()) * SIGMA_ROT;
            est = Rotation::<T, T>::exp(&d) * *r_ht;
        }
        postures.push(PostureEstimate {
            r_ht: est,
            covariance: Matrix3::identity() * SIGMA_ROT * SIGMA_ROT,
            reading,
        });
    }
    let mech = if mechanical {
        let mut m = inc
            .reading_from_up(&r_ti.z_image())
            .map_err(|e| format!("simulating the mechanical reading: {e}"))?;
        if noisy {
            m.alpha += noise.mechanical_adjustment * n01();
            m.beta += noise.mechanical_adjustment * n01();
        }
        Some(m)
    } else {
        None
    };
    CalibrationProblem::new(postures, mech, inc, noise)
        .map_err(|e| format!("building the problem: {e}"))
}

/// A noisy problem of `count` postures round the circle.
fn noisy_problem(seed: u64, count: usize, mechanical: bool) -> Result<CalibrationProblem, String> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let poses: Vec<_> = (0..count)
        .map(|n| posture_rotation(&mut rng, n, count))
        .collect();
    problem_from(&mut rng, &poses, mechanical, true)
}

fn angle(a: &Rotation<T, I>, b: &Rotation<T, I>) -> f64 {
    a.local(b).norm()
}

fn noise_free_sim(backend: &dyn CalibrationBackend, seed: u64) -> Outcome {
    let mut worst: f64 = 0.0;
    for mechanical in [false, true] {
        let cfg = RigConfig::default()
            .noise_free()
            .with_postures(8)
            .with_mechanical(mechanical);
        let s = simulate_seeded(&cfg, seed).map_err(|e| format!("simulation: {e}"))?;
        let p = CalibrationProblem::from_dataset(&s.dataset)
            .map_err(|e| format!("building the problem: {e}"))?;
        let rep = backend
            .solve(&p)
            .map_err(|e| format!("refused (mechanical {mechanical}): {e}"))?;
        let err = angle(&s.truth.r_ti, &rep.rotation);
        if !(err < 1e-8) {
            return Err(format!(
                "mechanical {mechanical}: {:.3e} rad from the truth, above 1e-8",
                err
            ));
        }
        worst = worst.max(err);
    }
    Ok(format!("within {worst:.1e} rad of the truth (limit 1e-8)"))
}

fn noise_free_exact(backend: &dyn CalibrationBackend) -> Outcome {
    let mut worst: f64 = 0.0;
    for mechanical in [false, true] {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let poses: Vec<_> = (0..10).map(|n| posture_rotation(&mut rng, n, 10)).collect();
        let p = problem_from(&mut rng, &poses, mechanical, false)?;
        let rep = backend
            .solve(&p)
            .map_err(|e| format!("refused (mechanical {mechanical}): {e}"))?;
        let err = angle(&truth(), &rep.rotation);
        if !(err < 1e-10) {
            return Err(format!(
                "mechanical {mechanical}: {err:.3e} rad from the truth, above 1e-10"
            ));
        }
        worst = worst.max(err);
    }
    Ok(format!("within {worst:.1e} rad of the truth (limit 1e-10)"))
}

/// The σ of a report as a vector (roll, pitch, yaw), or why there is none.
fn sigma_of(rep: &super::report::CalibrationReport) -> Result<[f64; 3], String> {
    let s = rep.sigma.ok_or("the report has no σ")?;
    Ok([s.roll, s.pitch, s.yaw])
}

fn same_solution(
    what: &str,
    a: &super::report::CalibrationReport,
    b: &super::report::CalibrationReport,
) -> Outcome {
    let d = angle(&a.rotation, &b.rotation);
    if !(d < 1e-9) {
        return Err(format!(
            "{what}: the estimate moved by {d:.3e} rad (limit 1e-9)"
        ));
    }
    let (sa, sb) = (sigma_of(a)?, sigma_of(b)?);
    for k in 0..3 {
        let rel = (sa[k] - sb[k]).abs() / sa[k].abs().max(f64::MIN_POSITIVE);
        if !(rel < 1e-6) {
            return Err(format!(
                "{what}: σ of axis {k} changed by {rel:.3e} (relative; limit 1e-6)"
            ));
        }
    }
    Ok(format!(
        "estimate moved {d:.1e} rad (limit 1e-9), σ unchanged"
    ))
}

fn posture_order(backend: &dyn CalibrationBackend, seed: u64) -> Outcome {
    let p = noisy_problem(seed ^ 0x0dd, 12, true)?;
    let order: Vec<usize> = (0..p.postures().len()).rev().collect();
    let q = p
        .reordered(&order)
        .map_err(|e| format!("reordering: {e}"))?;
    let a = backend.solve(&p).map_err(|e| format!("refused: {e}"))?;
    let b = backend
        .solve(&q)
        .map_err(|e| format!("refused reordered: {e}"))?;
    same_solution("postures reversed", &a, &b)
}

fn heading(backend: &dyn CalibrationBackend, seed: u64) -> Outcome {
    let p = noisy_problem(seed ^ 0x4ead, 12, true)?;
    let turn: Rotation<H, H> = Rotation::rz(1.0);
    let postures: Vec<PostureEstimate> = p
        .postures()
        .iter()
        .map(|d| PostureEstimate {
            r_ht: d.estimate.r_ht * turn.inverse(),
            ..d.estimate
        })
        .collect();
    let q = CalibrationProblem::new(
        postures,
        p.mechanical_reading(),
        Inclinometer::default(),
        *p.noise(),
    )
    .map_err(|e| format!("building the turned problem: {e}"))?;
    let a = backend.solve(&p).map_err(|e| format!("refused: {e}"))?;
    let b = backend
        .solve(&q)
        .map_err(|e| format!("refused with H turned: {e}"))?;
    same_solution("H turned by 1 rad", &a, &b)
}

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

fn monte_carlo(backend: &dyn CalibrationBackend, o: &ConformanceOptions) -> Outcome {
    if o.trials < 50 {
        return Err(format!(
            "{} trials are too few to judge a σ (at least 50)",
            o.trials
        ));
    }
    let e0 = truth().euler_zyx();
    let mut out = Vec::new();
    for mechanical in [false, true] {
        let mut sq = [0.0f64; 3];
        let mut pred = [0.0f64; 3];
        for t in 0..o.trials {
            let seed =
                o.seed.wrapping_mul(1_000_003) + t as u64 + if mechanical { 1 << 32 } else { 0 };
            let p = noisy_problem(seed, 14, mechanical)?;
            let rep = backend
                .solve(&p)
                .map_err(|e| format!("trial {t} (mechanical {mechanical}) refused: {e}"))?;
            let e = rep.euler;
            let err = [
                wrap(e.roll - e0.roll),
                wrap(e.pitch - e0.pitch),
                wrap(e.yaw - e0.yaw),
            ];
            let s = sigma_of(&rep)?;
            for k in 0..3 {
                sq[k] += err[k] * err[k];
                pred[k] += s[k] * s[k];
            }
        }
        let n = o.trials as f64;
        for (k, axis) in ["roll", "pitch", "yaw"].iter().enumerate() {
            let (spread, sigma) = ((sq[k] / n).sqrt(), (pred[k] / n).sqrt());
            let ratio = spread / sigma;
            if !((ratio - 1.0).abs() <= o.sigma_tolerance) {
                return Err(format!(
                    "mechanical {mechanical}, {axis}: rms error {:.3}″ against σ {:.3}″ (ratio {ratio:.3}, tolerance ±{})",
                    spread / ARCSEC,
                    sigma / ARCSEC,
                    o.sigma_tolerance
                ));
            }
            out.push(format!("{ratio:.2}"));
        }
    }
    Ok(format!(
        "rms error / σ (roll, pitch, yaw; without, with the mechanical adjustment): {} over {} trials each, tolerance ±{}",
        out.join(", "),
        o.trials,
        o.sigma_tolerance
    ))
}

fn refused(
    what: &str,
    r: Result<super::report::CalibrationReport, super::CalibrationError>,
) -> Outcome {
    match r {
        Err(e) => Ok(format!("refused: {e}")),
        Ok(rep) => Err(format!(
            "{what}: an estimate was returned ({:?}) where the data cannot determine one",
            rep.euler
        )),
    }
}

fn too_few(backend: &dyn CalibrationBackend) -> Outcome {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let poses = [posture_rotation(&mut rng, 0, 1)];
    let p = problem_from(&mut rng, &poses, false, false)?;
    refused("one posture", backend.solve(&p))
}

fn one_tilt(backend: &dyn CalibrationBackend) -> Outcome {
    let tilt: Rotation<H, T> = Rotation::from_axis_angle(&Vector3::x(), 1f64.to_radians());
    let poses: Vec<_> = (0..8)
        .map(|k| tilt * Rotation::<H, H>::rz(0.7 * k as f64))
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let p = problem_from(&mut rng, &poses, false, false)?;
    refused("one spin axis", backend.solve(&p))
}

fn one_axis(backend: &dyn CalibrationBackend) -> Outcome {
    let poses: Vec<_> = (0..8)
        .map(|k| {
            Rotation::<H, T>::from_axis_angle(&Vector3::x(), (k as f64 - 3.5) * 0.4f64.to_radians())
                * Rotation::<H, H>::rz(0.9 * k as f64)
        })
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let p = problem_from(&mut rng, &poses, false, false)?;
    match backend.solve(&p) {
        Err(e) => Ok(format!("refused: {e}")),
        Ok(rep) => {
            let err = angle(&truth(), &rep.rotation);
            if err < 1e-8 {
                Ok(format!("recovered within {err:.1e} rad"))
            } else {
                Err(format!(
                    "an estimate {err:.3e} rad from the truth (limit 1e-8) instead of a refusal"
                ))
            }
        }
    }
}

fn adversarial(backend: &dyn CalibrationBackend) -> Outcome {
    let inc = Inclinometer::default();
    let noise = NoiseModel::default();
    let mut rng = ChaCha8Rng::seed_from_u64(14);
    let base: Vec<PostureEstimate> = {
        let poses: Vec<_> = (0..8).map(|n| posture_rotation(&mut rng, n, 8)).collect();
        problem_from(&mut rng, &poses, false, false)?
            .postures()
            .iter()
            .map(|d| d.estimate)
            .collect()
    };
    type Corrupt = fn(&mut Vec<PostureEstimate>);
    let cases: [(&str, Corrupt); 10] = [
        ("a NaN reading", |p| p[2].reading.alpha = f64::NAN),
        ("an infinite reading", |p| p[3].reading.beta = f64::INFINITY),
        ("a huge reading", |p| p[1].reading.alpha = 1e300),
        ("a reading at the range's edge", |p| {
            p[0].reading = TiltReading {
                alpha: 10f64.to_radians() * (1.0 - 1e-12),
                beta: -10f64.to_radians() * (1.0 - 1e-12),
            }
        }),
        ("a NaN covariance", |p| p[4].covariance[(0, 0)] = f64::NAN),
        ("a huge covariance", |p| {
            p[5].covariance = Matrix3::identity() * 1e10
        }),
        ("zero covariances", |p| {
            for q in p.iter_mut() {
                q.covariance = Matrix3::zeros();
            }
        }),
        ("a tiny covariance", |p| {
            p[6].covariance = Matrix3::identity() * 1e-300
        }),
        ("nearly coincident spin axes", |p| {
            let r0 = p[0].r_ht;
            for (k, q) in p.iter_mut().enumerate() {
                q.r_ht = Rotation::<T, T>::exp(&Vector3::new(1e-9 * k as f64, 0.0, 0.0)) * r0;
                q.reading = p_reading(&q.r_ht);
            }
        }),
        ("a duplicated posture and nothing else", |p| {
            let q0 = p[0];
            p.clear();
            p.extend([q0, q0, q0]);
        }),
    ];
    fn p_reading(r_ht: &Rotation<H, T>) -> TiltReading {
        Inclinometer::default()
            .predict(&(truth() * *r_ht))
            .unwrap_or(TiltReading {
                alpha: 0.0,
                beta: 0.0,
            })
    }
    let mut notes = Vec::new();
    for (what, corrupt) in cases {
        let mut postures = base.clone();
        corrupt(&mut postures);
        let Ok(p) = CalibrationProblem::new(postures, None, inc, noise) else {
            notes.push(format!("{what}: refused by the problem"));
            continue;
        };
        match catch_unwind(AssertUnwindSafe(|| backend.solve(&p))) {
            Err(_) => return Err(format!("{what}: the backend panicked")),
            Ok(Err(_)) => notes.push(format!("{what}: refused by the backend")),
            Ok(Ok(rep)) => {
                if rep.rotation.matrix().iter().any(|v| !v.is_finite()) {
                    return Err(format!("{what}: a report with a non-finite rotation"));
                }
                notes.push(format!("{what}: a finite estimate"));
            }
        }
    }
    Ok(notes.join("; "))
}
