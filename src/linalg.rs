//! Small numerical helpers shared across the crate.

use nalgebra::{Matrix3, Vector3};
use std::f64::consts::{PI, TAU};

/// `d` wrapped to (−π, π] (for the difference of two angles).
pub fn wrap_angle(d: f64) -> f64 {
    let w = (d + PI).rem_euclid(TAU) - PI;
    if w <= -PI {
        w + TAU
    } else {
        w
    }
}

/// The angle between two vectors, `atan2(‖a × b‖, a · b)`: accurate at small angles,
/// where `acos` of the dot product is not.
pub(crate) fn angle_between(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.cross(b).norm().atan2(a.dot(b))
}

/// Eigenvalues of a symmetric 3×3 matrix, ascending, in closed form (the trigonometric
/// solution of the characteristic cubic; Smith 1961). Accurate to round-off relative
/// to the largest eigenvalue.
pub(crate) fn sym3_eigenvalues(a: &Matrix3<f64>) -> [f64; 3] {
    let p1 = a[(0, 1)].powi(2) + a[(0, 2)].powi(2) + a[(1, 2)].powi(2);
    let q = a.trace() / 3.0;
    if p1 == 0.0 {
        let mut e = [a[(0, 0)], a[(1, 1)], a[(2, 2)]];
        e.sort_by(f64::total_cmp);
        return e;
    }
    let p2 = (a[(0, 0)] - q).powi(2) + (a[(1, 1)] - q).powi(2) + (a[(2, 2)] - q).powi(2) + 2.0 * p1;
    let p = (p2 / 6.0).sqrt();
    let b = (a - Matrix3::identity() * q) / p;
    let r = (b.determinant() / 2.0).clamp(-1.0, 1.0);
    let phi = r.acos() / 3.0;
    let e1 = q + 2.0 * p * phi.cos();
    let e3 = q + 2.0 * p * (phi + 2.0 * std::f64::consts::PI / 3.0).cos();
    let e2 = 3.0 * q - e1 - e3;
    let mut e = [e3, e2, e1];
    e.sort_by(f64::total_cmp);
    e
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::SymmetricEigen;

    #[test]
    fn matches_nalgebra() {
        let m = Matrix3::new(4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 1e-4);
        let mut r: Vec<f64> = SymmetricEigen::new(m).eigenvalues.iter().copied().collect();
        r.sort_by(f64::total_cmp);
        let e = sym3_eigenvalues(&m);
        for k in 0..3 {
            assert!((e[k] - r[k]).abs() < 1e-12, "{e:?} vs {r:?}");
        }
    }
}

/// `Σ a_i b_i` over the common length, with four partial sums (vectorisable).
#[inline]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let split = n - n % 4;
    let mut s = [0.0; 4];
    for (x, y) in a[..split].chunks_exact(4).zip(b[..split].chunks_exact(4)) {
        for i in 0..4 {
            s[i] += x[i] * y[i];
        }
    }
    let mut t = (s[0] + s[1]) + (s[2] + s[3]);
    for (x, y) in a[split..].iter().zip(&b[split..]) {
        t += x * y;
    }
    t
}

/// The Cholesky factor `L` (lower triangular, `C = L Lᵀ`) of a dense symmetric positive
/// definite `n × n` matrix, column-major, with the triangular solves on contiguous
/// columns: what the weights of many correlated misfits need, without the per-column
/// overhead of a general dynamic matrix.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct LowerCholesky {
    n: usize,
    /// Column-major `n × n`; only the lower triangle is meaningful.
    l: Vec<f64>,
}

impl LowerCholesky {
    /// Factorises the column-major `n × n` matrix `c`, reading only its lower triangle.
    /// `None` when `c` is not `n × n` or not (numerically) positive definite: a pivot
    /// that is not positive and finite.
    pub(crate) fn new(mut c: Vec<f64>, n: usize) -> Option<Self> {
        if c.len() != n * n {
            return None;
        }
        for j in 0..n {
            let (left, right) = c.split_at_mut(j * n);
            let col_j = &mut right[j..n];
            for k in 0..j {
                let col_k = &left[k * n + j..(k + 1) * n];
                let f = col_k[0];
                if f != 0.0 {
                    for (a, b) in col_j.iter_mut().zip(col_k) {
                        *a -= f * b;
                    }
                }
            }
            let d = col_j[0];
            if !(d > 0.0) || !d.is_finite() {
                return None;
            }
            let d = d.sqrt();
            col_j[0] = d;
            let inv = 1.0 / d;
            for a in &mut col_j[1..] {
                *a *= inv;
            }
        }
        Some(Self { n, l: c })
    }

    /// The dimension `n`.
    pub(crate) fn dim(&self) -> usize {
        self.n
    }

    /// Solves `L y = x` in place for rows `from..n`, taking `x[..from]` as zero (they
    /// are left untouched): the trailing part of `L⁻¹ x` for an `x` that vanishes
    /// above `from`.
    pub(crate) fn forward_solve_from(&self, from: usize, x: &mut [f64]) {
        let n = self.n;
        for i in from..n.min(x.len()) {
            let col = &self.l[i * n + i..(i + 1) * n];
            let yi = x[i] / col[0];
            x[i] = yi;
            if yi != 0.0 {
                for (a, b) in x[i + 1..n].iter_mut().zip(&col[1..]) {
                    *a -= yi * b;
                }
            }
        }
    }

    /// Solves `L Y = X` in place for `K` right-hand sides at once, `X` stored by rows
    /// (`x[r]` is row `r`), for rows `from..n`, taking the rows above `from` as zero
    /// (left untouched): one pass over `L` for all `K` columns.
    pub(crate) fn forward_solve_rows<const K: usize>(&self, from: usize, x: &mut [[f64; K]]) {
        let n = self.n;
        let end = n.min(x.len());
        for i in from..end {
            let col = &self.l[i * n + i..(i + 1) * n];
            let inv = 1.0 / col[0];
            let mut yi = x[i];
            for v in &mut yi {
                *v *= inv;
            }
            x[i] = yi;
            for (xr, l) in x[i + 1..end].iter_mut().zip(&col[1..]) {
                for k in 0..K {
                    xr[k] -= l * yi[k];
                }
            }
        }
    }

    /// Solves `L y = x` in place (`y = L⁻¹ x`, the whitened `x`).
    pub(crate) fn forward_solve(&self, x: &mut [f64]) {
        self.forward_solve_from(0, x);
    }

    /// Solves `Lᵀ z = y` in place.
    pub(crate) fn backward_solve(&self, y: &mut [f64]) {
        let n = self.n.min(y.len());
        for i in (0..n).rev() {
            let col = &self.l[i * self.n + i..i * self.n + n];
            let s = dot(&col[1..], &y[i + 1..n]);
            y[i] = (y[i] - s) / col[0];
        }
    }

    /// Solves `C z = x` in place (`z = C⁻¹ x`).
    pub(crate) fn solve(&self, x: &mut [f64]) {
        self.forward_solve(x);
        self.backward_solve(x);
    }
}

#[cfg(test)]
mod cholesky_tests {
    use super::*;
    use nalgebra::DMatrix;

    /// The factor, the solves and the dot product against nalgebra's on a random
    /// symmetric positive definite matrix.
    #[test]
    fn lower_cholesky_matches_nalgebra() {
        let n = 13;
        let a = DMatrix::from_fn(n, n, |i, j| ((i * 7 + j * 3) % 11) as f64 / 5.0 - 1.0);
        let c = &a * a.transpose() + DMatrix::identity(n, n) * 0.5;
        let ours = LowerCholesky::new(c.as_slice().to_vec(), n).expect("positive definite");
        let theirs = c.clone().cholesky().expect("positive definite");
        let l = theirs.l();
        for j in 0..n {
            for i in j..n {
                assert!((ours.l[j * n + i] - l[(i, j)]).abs() < 1e-12, "L[{i},{j}]");
            }
        }
        let b: Vec<f64> = (0..n).map(|i| (i as f64 * 0.7).sin()).collect();
        let mut z = b.clone();
        ours.solve(&mut z);
        let zt = theirs.solve(&nalgebra::DVector::from_vec(b.clone()));
        for i in 0..n {
            assert!((z[i] - zt[i]).abs() < 1e-10 * zt.amax(), "z[{i}]");
        }
        // the trailing solve of a vector that vanishes above row 4
        let mut e = vec![0.0; n];
        e[4] = 1.0;
        ours.forward_solve_from(4, &mut e);
        let mut full = DMatrix::<f64>::zeros(n, 1);
        full[(4, 0)] = 1.0;
        assert!(l.solve_lower_triangular_mut(&mut full));
        for i in 4..n {
            assert!((e[i] - full[(i, 0)]).abs() < 1e-12, "row {i}");
        }
        // two right-hand sides by rows: the same trailing solve
        let mut rows = vec![[0.0; 2]; n];
        rows[4] = [1.0, 0.0];
        rows[5] = [0.0, 1.0];
        ours.forward_solve_rows(4, &mut rows);
        let mut two = DMatrix::<f64>::zeros(n, 2);
        two[(4, 0)] = 1.0;
        two[(5, 1)] = 1.0;
        assert!(l.solve_lower_triangular_mut(&mut two));
        for i in 4..n {
            for k in 0..2 {
                assert!(
                    (rows[i][k] - two[(i, k)]).abs() < 1e-12,
                    "row {i} column {k}"
                );
            }
        }
        assert_eq!(ours.dim(), n);
        let x: Vec<f64> = (0..7).map(|i| i as f64).collect();
        assert_eq!(dot(&x, &x), 91.0);
        // not positive definite
        let mut bad = c.as_slice().to_vec();
        bad[0] = -1.0;
        assert!(LowerCholesky::new(bad, n).is_none());
        assert!(LowerCholesky::new(vec![1.0; 3], 2).is_none());
    }
}

/// A Clarabel sparse matrix (CSC) of `rows × cols` from `(row, column, value)` triplets,
/// zeros left out (the constrained backend's and the posture planner's cone programs).
pub(crate) fn csc(
    rows: usize,
    cols: usize,
    trip: &[(usize, usize, f64)],
) -> clarabel::algebra::CscMatrix<f64> {
    let (mut ii, mut jj, mut vv) = (Vec::new(), Vec::new(), Vec::new());
    for &(i, j, v) in trip {
        if v != 0.0 {
            ii.push(i);
            jj.push(j);
            vv.push(v);
        }
    }
    clarabel::algebra::CscMatrix::new_from_triplets(rows, cols, ii, jj, vv)
}
