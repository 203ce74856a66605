//! A fifth calibration backend written outside the crate — Davenport's q-method on the
//! tilt directions — checked by the crate's conformance suite.
//!
//! `cargo run --release --example custom_backend` prints the suite's report and exits
//! non-zero if a check fails.
//!
//! # Method (Davenport 1968; Markley & Mortari 2000)
//! Wahba's problem on the pairs of paper eq. 9, `u_I,n ≈ R_TI u_T,n`, with the
//! mechanical adjustment as the pair `(e_z, u_I,ca)` weighted as the `linear` backend
//! weights it: with `B = Σ w_n u_I,n u_T,nᵀ`, `S = B + Bᵀ`, `z = Σ w_n u_T,n × u_I,n`,
//!
//! ```text
//!   K = [ S − tr(B) I   z  ]
//!       [ zᵀ          tr(B) ]
//! ```
//!
//! the optimal quaternion is K's eigenvector of the largest eigenvalue.
//!
//! # Uncertainty
//! To first order the cost is `Σ w_n ‖e_n + [v_n]× δ‖²` (`v_n = R u_T,n`, `e_n` the pair's
//! error), so `δ = Σ A_n e_n` with `A_n = M⁻¹ w_n [v_n]×`, `M = Σ w_n (I − v_n v_nᵀ)`;
//! `wmps::calibration::influence_covariance` turns these into the sandwich covariance,
//! `report_from_estimate` into the same report, tests and warnings as the crate's.

use nalgebra::{Matrix3, Matrix4, Quaternion, UnitQuaternion, Vector3};
use std::process::ExitCode;
use wmps::calibration::conformance::{self, ConformanceOptions};
use wmps::calibration::{
    check_problem, influence_covariance, report_from_estimate, CalibrationBackend,
    CalibrationError, CalibrationProblem, CalibrationReport, DegeneracyReason,
};
use wmps::frames::{skew, Rotation, I, T};
use wmps::sensors::Inclinometer;
use wmps::Termination;

/// Davenport's q-method.
pub struct QMethod;

impl CalibrationBackend<Inclinometer> for QMethod {
    fn name(&self) -> &'static str {
        "q-method"
    }

    fn solve_from(
        &self,
        problem: &CalibrationProblem<Inclinometer>,
        _start: Option<&Rotation<T, I>>,
    ) -> Result<CalibrationReport, CalibrationError> {
        let obs = check_problem(problem, "q-method", 2)?;
        // The pairs (u_T, u_I, w).
        let mut pairs: Vec<(Vector3<f64>, Vector3<f64>, f64)> = problem
            .postures()
            .iter()
            .map(|p| (p.u_t, p.u_i.direction, 1.0))
            .collect();
        if let Some(ca) = problem.mechanical() {
            pairs.push((Vector3::z(), ca.direction, problem.mechanical_weight()));
        }
        let mut b = Matrix3::zeros();
        let mut z = Vector3::zeros();
        for (ut, ui, w) in &pairs {
            b += ui * ut.transpose() * *w;
            z += ut.cross(ui) * *w;
        }
        let s = b + b.transpose();
        let tr = b.trace();
        let mut k = Matrix4::zeros();
        k.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(s - Matrix3::identity() * tr));
        k.fixed_view_mut::<3, 1>(0, 3).copy_from(&z);
        k.fixed_view_mut::<1, 3>(3, 0).copy_from(&z.transpose());
        k[(3, 3)] = tr;
        if k.iter().any(|v| !v.is_finite()) {
            return Err(CalibrationError::Degenerate(DegeneracyReason::NotFinite {
                backend: "q-method",
            }));
        }
        let e = k.symmetric_eigen();
        let mut order: Vec<usize> = (0..4).collect();
        order.sort_by(|&i, &j| e.eigenvalues[j].total_cmp(&e.eigenvalues[i]));
        // The gap between the two largest eigenvalues: zero where the pairs do not fix
        // the rotation (all spin axes alike).
        let gap = e.eigenvalues[order[0]] - e.eigenvalues[order[1]];
        if gap.is_nan() || gap <= 1e-12 * e.eigenvalues[order[0]].abs().max(1.0) {
            return Err(CalibrationError::Degenerate(DegeneracyReason::NotUnique {
                backend: "q-method",
                gap,
            }));
        }
        let q = e.eigenvectors.column(order[0]);
        // K's eigenvector is (q_vec, q_scalar) of the rotation mapping u_T to u_I.
        let uq = UnitQuaternion::from_quaternion(Quaternion::new(q[3], q[0], q[1], q[2]));
        let m = *uq.to_rotation_matrix().matrix();
        let rot: Rotation<T, I> = Rotation::nearest(&m, "q-method solution")?;
        let rm = *rot.matrix();
        // First-order influence matrices.
        let mut mm = Matrix3::zeros();
        for (ut, _, w) in &pairs {
            let v = rm * ut;
            mm += (Matrix3::identity() - v * v.transpose()) * *w;
        }
        let mi = mm.try_inverse().ok_or(CalibrationError::Degenerate(
            DegeneracyReason::SingularInformation {
                backend: "q-method",
            },
        ))?;
        let a: Vec<Matrix3<f64>> = pairs
            .iter()
            .map(|(ut, _, w)| mi * skew(&(rm * ut)) * *w)
            .collect();
        let np = problem.postures().len();
        let mechanical = problem.mechanical().map(|_| a[np]);
        let cov = influence_covariance(problem, &rot, &a[..np], mechanical)?;
        let cost = pairs
            .iter()
            .map(|(ut, ui, w)| w * (rm * ut - ui).norm_squared())
            .sum();
        report_from_estimate(
            "q-method",
            problem,
            rot,
            Some(cov),
            0,
            cost,
            Termination::Direct,
            obs,
        )
    }
}

fn main() -> ExitCode {
    let report = conformance::run(&QMethod, &ConformanceOptions::default());
    print!("{report}");
    if report.passed() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}
