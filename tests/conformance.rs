//! The conformance suite over the four built-in backends, and a check that it can fail.

use nalgebra::Matrix3;
use wmps::calibration::conformance::{self, ConformanceOptions};
use wmps::calibration::{
    check_problem, report_from_estimate, CalibrationBackend, CalibrationError, CalibrationProblem,
    CalibrationReport, Constrained, Linear, Optimal, PenaltyLm,
};
use wmps::frames::{Rotation, I, T};
use wmps::Termination;

fn passes(backend: &dyn CalibrationBackend) {
    let report = conformance::run(backend, &ConformanceOptions::default());
    println!("{report}");
    assert_eq!(report.checks.len(), 9);
    assert!(report.passed(), "{report}");
}

#[test]
fn linear_conforms() {
    passes(&Linear::default());
}

#[test]
fn penalty_lm_conforms() {
    passes(&PenaltyLm::default());
}

#[test]
fn optimal_conforms() {
    passes(&Optimal::default());
}

#[test]
fn constrained_conforms() {
    passes(&Constrained::default());
}

/// `optimal`'s estimate with its σ scaled, or its rotation turned by a fixed angle: a
/// backend the suite must reject.
struct Broken {
    sigma_scale: f64,
    offset: f64,
}

impl CalibrationBackend for Broken {
    fn name(&self) -> &'static str {
        "broken"
    }
    fn solve_from(
        &self,
        problem: &CalibrationProblem,
        start: Option<&Rotation<T, I>>,
    ) -> Result<CalibrationReport, CalibrationError> {
        let obs = check_problem(problem, "broken", 2)?;
        let r = Optimal::default().solve_from(problem, start)?;
        let turned = Rotation::<I, I>::rz(self.offset) * r.rotation;
        let cov: Option<Matrix3<f64>> = r.covariance.map(|c| c * self.sigma_scale.powi(2));
        report_from_estimate(
            "broken",
            problem,
            turned,
            cov,
            r.iterations,
            r.cost,
            Termination::Direct,
            obs,
        )
    }
}

fn failed(report: &conformance::ConformanceReport) -> Vec<&'static str> {
    report.failures().map(|c| c.name).collect()
}

#[test]
fn the_suite_catches_an_optimistic_sigma_and_a_biased_estimate() {
    let o = ConformanceOptions::default();
    // σ halved: only the Monte Carlo check can see it.
    let rep = conformance::run(
        &Broken {
            sigma_scale: 0.5,
            offset: 0.0,
        },
        &o,
    );
    assert_eq!(failed(&rep), ["σ against Monte Carlo"], "{rep}");
    // The unchanged wrapper passes: the failure above is the σ's.
    let rep = conformance::run(
        &Broken {
            sigma_scale: 1.0,
            offset: 0.0,
        },
        &o,
    );
    assert!(rep.passed(), "{rep}");
    // A bias of 1e-7 rad (0.02″, far below the noise) fails the noise-free recoveries.
    let rep = conformance::run(
        &Broken {
            sigma_scale: 1.0,
            offset: 1e-7,
        },
        &o,
    );
    let f = failed(&rep);
    assert!(f.contains(&"noise-free recovery (simulated rig)"), "{rep}");
    assert!(f.contains(&"noise-free recovery (exact postures)"), "{rep}");
}
