//! First-order error propagation shared by the backends.
//!
//! Every backend's estimate, to first order in the data errors, is a linear function of
//! the pair errors: with `v_n = R_TI u_T,n`,
//!
//! ```text
//!   e_n  = δu_I,n − R_TI δu_T,n          (posture n, eq. 9's misfit)
//!   e_ca = δu_I,ca                        (the mechanical pair; u_T = e_z exactly)
//!   δ    = Σ_n A_n e_n + A_ca e_ca        (δ: left perturbation of R_TI, in I)
//! ```
//!
//! and `Cov(δ) = Σ A_n C_n A_nᵀ + A_ca C_ca A_caᵀ + G Σ_e Gᵀ`, with
//! `C_n = Σ_uI,n + R Σ_uT,n Rᵀ` and, for errors common to all postures
//! (`δ_n = S_n e`, so `−R δu_T,n = R [u_T,n]× S_n e`), `G = Σ_n A_n R [u_T,n]× S_n`,
//! computed as `(G L)(G L)ᵀ` from the square-root sensitivities `S_n L` (3 × m): O(N m).
//! Each backend supplies its own `A_n`, `A_ca`.

use crate::calibration::problem::{CalibrationProblem, CalibrationSensor};
use crate::frames::{skew, Rotation, I, T};
use nalgebra::{DMatrix, Matrix3};

/// The influence matrices of one estimate.
pub(crate) struct Influence {
    pub postures: Vec<Matrix3<f64>>,
    pub mechanical: Option<Matrix3<f64>>,
}

/// `C_n = Σ_uI,n + R Σ_uT,n Rᵀ` for every posture.
pub(crate) fn pair_covariances<S: CalibrationSensor>(
    problem: &CalibrationProblem<S>,
    r: &Rotation<T, I>,
) -> Vec<Matrix3<f64>> {
    let m = r.matrix();
    problem
        .postures()
        .iter()
        .map(|p| p.u_i.covariance + m * p.u_t_covariance * m.transpose())
        .collect()
}

/// `Cov(δ)` from the influence matrices, with the common errors if the problem has
/// them.
pub(crate) fn covariance<S: CalibrationSensor>(
    problem: &CalibrationProblem<S>,
    r: &Rotation<T, I>,
    inf: &Influence,
) -> Matrix3<f64> {
    let cn = pair_covariances(problem, r);
    let mut cov = Matrix3::zeros();
    for (a, c) in inf.postures.iter().zip(&cn) {
        cov += a * c * a.transpose();
    }
    if let (Some(a), Some(m)) = (inf.mechanical, problem.mechanical()) {
        cov += a * m.covariance * a.transpose();
    }
    if let Some(common) = problem.common_errors().filter(|c| !c.is_empty()) {
        // G Σ_e Gᵀ = (G L)(G L)ᵀ, G L = Σ_n A_n R [u_T,n]× (S_n L): 3 × m, never m × m.
        let m = common.len();
        let rm = r.matrix();
        let mut gl = DMatrix::<f64>::zeros(3, m);
        for ((a, p), sl) in inf
            .postures
            .iter()
            .zip(problem.postures())
            .zip(common.weighted())
        {
            let k = a * rm * skew(&p.u_t);
            gl += DMatrix::from_column_slice(3, 3, k.as_slice()) * sl;
        }
        let c = &gl * gl.transpose();
        for i in 0..3 {
            for j in 0..3 {
                cov[(i, j)] += c[(i, j)];
            }
        }
    }
    // Symmetrise against round-off.
    (cov + cov.transpose()) * 0.5
}
