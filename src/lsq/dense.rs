//! Fixed-size Cholesky factorisation for the engine and the crate's small solvers.
//!
//! The same operations in the same order as nalgebra's `Cholesky` (left-looking column
//! updates `a_ij ← a_ij − l_jk l_ik`, `l_jj = √a_jj`, `l_ij = a_ij / l_jj`; column
//! forward substitution, nalgebra's blocked dot product in the back substitution), so
//! the results are the same numbers bit for bit, on plain arrays with the sizes known
//! at compile time. Used where it measured faster (callgrind): the engine's damped
//! `D × D` systems and positioning's 3×3 (positioning 9.17k → 9.02k instructions per
//! call); for resection's 9×9 and 6×6 inverse the generic code was as fast.

// Index loops on purpose: they spell out the order of operations.
#![allow(clippy::needless_range_loop)]

use nalgebra::{SMatrix, SVector};

/// The lower Cholesky factor `L` (`A = L Lᵀ`) of a symmetric positive definite `D × D`
/// matrix, stored by columns (`l[j][i]` = `L_ij`, `i ≥ j`).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Cholesky<const D: usize> {
    l: [[f64; D]; D],
}

impl<const D: usize> Cholesky<D> {
    /// The factor of `a` (its lower triangle is read), or `None` where a pivot is not
    /// positive (or NaN): `a` is not positive definite.
    #[inline]
    pub(crate) fn new(a: &SMatrix<f64, D, D>) -> Option<Self> {
        let mut l = [[0.0f64; D]; D];
        for j in 0..D {
            for i in j..D {
                l[j][i] = a[(i, j)];
            }
        }
        for j in 0..D {
            for k in 0..j {
                let factor = -l[k][j];
                for i in j..D {
                    l[j][i] += factor * l[k][i];
                }
            }
            let diag = l[j][j];
            if !(diag > 0.0) {
                return None;
            }
            let denom = diag.sqrt();
            l[j][j] = denom;
            for i in j + 1..D {
                l[j][i] /= denom;
            }
        }
        Some(Self { l })
    }

    /// `x` with `A x = b`, in place.
    #[inline(always)]
    pub(crate) fn solve_mut(&self, b: &mut [f64; D]) {
        let l = &self.l;
        for i in 0..D {
            let coeff = b[i] / l[i][i];
            b[i] = coeff;
            for k in i + 1..D {
                b[k] += -coeff * l[i][k];
            }
        }
        for i in (0..D).rev() {
            // nalgebra's dot product: eight partial sums over whole blocks of eight,
            // then the rest in order (the same numbers for every length).
            let mut k = i + 1;
            let mut acc = [0.0f64; 8];
            // (`D > 8` is known at compile time: no such block below nine.)
            while D > 8 && D - k >= 8 {
                for q in 0..8 {
                    acc[q] += l[i][k + q] * b[k + q];
                }
                k += 8;
            }
            let mut dot = 0.0;
            dot += acc[0] + acc[4];
            dot += acc[1] + acc[5];
            dot += acc[2] + acc[6];
            dot += acc[3] + acc[7];
            for k in k..D {
                dot += l[i][k] * b[k];
            }
            b[i] = (b[i] - dot) / l[i][i];
        }
    }

    /// `x` with `A x = b`.
    #[inline]
    pub(crate) fn solve(&self, b: &SVector<f64, D>) -> SVector<f64, D> {
        let mut x = [0.0f64; D];
        for i in 0..D {
            x[i] = b[i];
        }
        self.solve_mut(&mut x);
        SVector::from_fn(|i, _| x[i])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix6, Vector6};

    #[test]
    fn same_numbers_as_nalgebra() {
        let b = Matrix6::from_fn(|i, j| {
            ((i * 7 + j * 3) as f64 * 0.37).sin() + (i == j) as u8 as f64 * 0.1
        });
        let a = b * b.transpose() + Matrix6::identity() * 1e-3;
        let ours = Cholesky::new(&a).unwrap();
        let theirs = a.cholesky().unwrap();
        let rhs = Vector6::from_fn(|i, _| (i as f64 * 1.3).cos());
        assert_eq!(ours.solve(&rhs), theirs.solve(&rhs));
        assert!(Cholesky::new(&-a).is_none());
        // Nine and more: nalgebra's blocked dot product.
        let b9 = nalgebra::SMatrix::<f64, 10, 10>::from_fn(|i, j| {
            ((i * 5 + j * 11) as f64 * 0.29).cos()
        });
        let a9 = b9 * b9.transpose() + nalgebra::SMatrix::<f64, 10, 10>::identity() * 1e-2;
        let r9 = nalgebra::SVector::<f64, 10>::from_fn(|i, _| (i as f64 * 0.7).sin());
        assert_eq!(
            Cholesky::new(&a9).unwrap().solve(&r9),
            a9.cholesky().unwrap().solve(&r9)
        );
        let mut nan = a;
        nan[(0, 0)] = f64::NAN;
        assert!(Cholesky::new(&nan).is_none());
    }
}
