//! The bundle adjustment: damped Gauss–Newton on the poses and points with the points
//! eliminated by the Schur complement (see the module docs of [`orient`](super)).

use super::problem::{Ang, DatumIx, Group, Net};
use super::OrientError;
use crate::frames::skew;
use crate::lsq::Options;
use crate::network::kernel::wrap;
use crate::par::*;
use crate::termination::Termination;
use nalgebra::{DMatrix, DVector, Matrix3, Matrix6, Vector3, Vector6};

/// The unknowns, internally: `p_T = R_j p_H + t_j`, points in H.
#[derive(Debug, Clone)]
pub(crate) struct St {
    pub r: Vec<Matrix3<f64>>,
    pub t: Vec<Vector3<f64>>,
    pub p: Vec<Vector3<f64>>,
    /// The probes' poses `p_H = R_HP o + t_HP` (their points in `p` follow them).
    pub probe: Vec<(Matrix3<f64>, Vector3<f64>)>,
}

impl St {
    /// Applies the similarity `p_H' = s Q p_H + c` to the whole network (poses follow so
    /// that every `p_T` is unchanged up to the scale `s`, which scales `t` too).
    pub fn transform(&mut self, q: &Matrix3<f64>, s: f64, c: &Vector3<f64>) {
        for p in &mut self.p {
            *p = q * *p * s + c;
        }
        for (r, t) in self.r.iter_mut().zip(&mut self.t) {
            // p_T = s (R p_H + t) in the new scale: R' = R Qᵀ, t' = s t − R' c.
            *r *= q.transpose();
            *t = *t * s - *r * c;
        }
        // A probe's offsets do not scale: its pose is rigid (s = 1 once probes are set).
        for (r, t) in &mut self.probe {
            *r = q * *r;
            *t = q * *t * s + c;
        }
    }

    /// Puts every probe's points at `R_HP o + t_HP`.
    pub fn place_probes(&mut self, net: &Net<'_>) {
        for (pr, (r, t)) in net.probes.iter().zip(&self.probe) {
            for (&k, o) in pr.points.iter().zip(&pr.offsets) {
                self.p[k] = r * o + t;
            }
        }
    }

    /// Network scale ℓ: rms distance of the points from their centroid (≥ 1 mm).
    pub fn scale(&self) -> f64 {
        let n = self.p.len().max(1) as f64;
        let c: Vector3<f64> = self.p.iter().sum::<Vector3<f64>>() / n;
        let s = (self.p.iter().map(|p| (p - c).norm_squared()).sum::<f64>() / n).sqrt();
        if s.is_finite() {
            s.max(1e-3)
        } else {
            1.0
        }
    }
}

/// Which observations take part (data snooping removes them one at a time).
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Used {
    /// Per scan angle.
    pub ang: Vec<bool>,
    /// Per scale bar.
    pub bar: Vec<bool>,
    /// Per controlled axis.
    pub ctrl: Vec<bool>,
    /// Per transmitter: its tilt reading (false where it has none).
    pub tilt: Vec<bool>,
}

impl Used {
    /// Every observation.
    pub fn all(net: &Net<'_>) -> Self {
        Self {
            ang: vec![true; net.angles.len()],
            bar: vec![true; net.bars.len()],
            ctrl: vec![true; net.ctrl.len()],
            tilt: net.tilt.iter().map(Option::is_some).collect(),
        }
    }
}

/// Whitened residual and Jacobians of one scan angle: `r = wrap(θ̂ − θ)/σ`,
/// `∂r/∂(δ, ε)`, `∂r/∂p_H`.
#[inline]
pub(crate) fn angle_terms(
    net: &Net<'_>,
    st: &St,
    a: &Ang,
) -> Option<(f64, Vector6<f64>, Vector3<f64>)> {
    let r = &st.r[a.tx];
    let rp = r * st.p[a.pt];
    let pt = rp + st.t[a.tx];
    let (th, g) = net.models[a.tx].scan_angle_with_gradient(a.fan, &pt).ok()?;
    let res = wrap(th - a.theta) / a.sigma;
    let gs = g / a.sigma;
    let jd = rp.cross(&gs);
    let jc = Vector6::new(jd.x, jd.y, jd.z, gs.x, gs.y, gs.z);
    let jp = r.transpose() * gs;
    if !res.is_finite() {
        return None;
    }
    Some((res, jc, jp))
}

/// Whitened tilt residual `L⁻¹Bᵀ(R_TS R e_z − u_S)` and its Jacobian w.r.t. δ.
pub(crate) fn tilt_terms(
    tw: &super::problem::TiltW,
    r: &Matrix3<f64>,
) -> (nalgebra::Vector2<f64>, nalgebra::Matrix2x3<f64>) {
    let ut: Vector3<f64> = r.column(2).into();
    let pred = tw.r_ts * ut;
    let res = tw.white * (pred - tw.up);
    let j = tw.white * (-(tw.r_ts * skew(&ut)));
    (res, j)
}

/// Scale-bar residual and the unit direction / σ (Jacobian `+e` for end a, `−e` for b).
pub(crate) fn bar_terms(st: &St, b: &super::problem::Bar) -> Option<(f64, Vector3<f64>)> {
    let d = st.p[b.a] - st.p[b.b];
    let n = d.norm();
    if !(n > 0.0) || !n.is_finite() {
        return None;
    }
    Some(((n - b.length) / b.sigma, d / (n * b.sigma)))
}

/// One observation's Jacobian with respect to its group's parameters: at most two
/// blocks (offset, length 3 or 6, values).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Row {
    pub n: usize,
    pub ent: [(usize, usize, [f64; 6]); 2],
}

impl Row {
    pub fn new() -> Self {
        Self {
            n: 0,
            ent: [(0, 0, [0.0; 6]); 2],
        }
    }

    /// Adds `∂r/∂p_k = jp` for point `k`: itself for a free point, through
    /// `p_k = R_HP o + t_HP` for a probe's (`(a × jp, jp)`, `a = R_HP o`).
    pub fn add(&mut self, net: &Net<'_>, st: &St, k: usize, jp: &Vector3<f64>) {
        let off = net.slot[k].1;
        let (len, v) = match net.probe_of[k] {
            None => (3, [jp.x, jp.y, jp.z, 0.0, 0.0, 0.0]),
            Some(pr) => {
                let a = st.p[k] - st.probe[pr].1;
                let d = a.cross(jp);
                (6, [d.x, d.y, d.z, jp.x, jp.y, jp.z])
            }
        };
        if let Some(e) = self.ent[..self.n].iter_mut().find(|e| e.0 == off) {
            for (x, y) in e.2.iter_mut().zip(&v).take(len) {
                *x += y;
            }
            return;
        }
        self.ent[self.n] = (off, len, v);
        self.n += 1;
    }

    /// `U += J Jᵀ`, `b += J r`.
    pub fn accumulate(&self, u: &mut DMatrix<f64>, b: &mut DVector<f64>, r: f64) {
        for &(oa, la, va) in &self.ent[..self.n] {
            for i in 0..la {
                b[oa + i] += va[i] * r;
            }
            for &(ob, lb, vb) in &self.ent[..self.n] {
                for i in 0..la {
                    for j in 0..lb {
                        u[(oa + i, ob + j)] += va[i] * vb[j];
                    }
                }
            }
        }
    }

    /// `J M Jᵀ` for a symmetric `M` of the group's dimension.
    pub fn quad(&self, m: &DMatrix<f64>) -> f64 {
        let mut s = 0.0;
        for &(oa, la, va) in &self.ent[..self.n] {
            for &(ob, lb, vb) in &self.ent[..self.n] {
                for i in 0..la {
                    for j in 0..lb {
                        s += va[i] * m[(oa + i, ob + j)] * vb[j];
                    }
                }
            }
        }
        s
    }
}

/// The linearisation of one group: `U`, `b_p`, and for the transmitters that see it
/// (`txs`) the stacked coupling `W` (6T × 3n) and their parts of `A` and `b_c`.
#[derive(Debug, Clone)]
pub(crate) struct GroupLin {
    pub u: DMatrix<f64>,
    pub bp: DVector<f64>,
    pub txs: Vec<usize>,
    pub w: DMatrix<f64>,
    pub a: Vec<Matrix6<f64>>,
    pub b: Vec<Vector6<f64>>,
    pub cost: f64,
}

impl GroupLin {
    /// The stacked pose step of the group's transmitters.
    pub fn gather(&self, dc: &DVector<f64>) -> DVector<f64> {
        let mut x = DVector::<f64>::zeros(6 * self.txs.len());
        for (q, &j) in self.txs.iter().enumerate() {
            x.fixed_rows_mut::<6>(6 * q)
                .copy_from(&dc.fixed_rows::<6>(6 * j));
        }
        x
    }
}

/// The linearised network: `A` (block diagonal), `b_c`, the groups, the cost.
pub(crate) struct Lin {
    pub a: Vec<Matrix6<f64>>,
    pub bc: Vec<Vector6<f64>>,
    pub groups: Vec<GroupLin>,
    pub cost: f64,
}

fn lin_group(net: &Net<'_>, st: &St, g: &Group, used: &Used) -> Option<GroupLin> {
    let d = g.dim;
    let mut txs: Vec<usize> = Vec::with_capacity(8);
    for &i in &g.angles {
        let j = net.angles[i].tx;
        if used.ang[i] && !txs.contains(&j) {
            txs.push(j);
        }
    }
    let nt = txs.len();
    let mut u = DMatrix::<f64>::zeros(d, d);
    let mut bp = DVector::<f64>::zeros(d);
    let mut w = DMatrix::<f64>::zeros(6 * nt, d);
    let mut am = vec![Matrix6::zeros(); nt];
    let mut bm = vec![Vector6::zeros(); nt];
    let mut cost = 0.0;
    for &i in &g.angles {
        if !used.ang[i] {
            continue;
        }
        let a = &net.angles[i];
        let (r, jc, jp) = angle_terms(net, st, a)?;
        let q = txs.iter().position(|&t| t == a.tx)?;
        am[q] += jc * jc.transpose();
        bm[q] += jc * r;
        let l = net.slot[a.pt].1;
        if net.probe_of[a.pt].is_none() {
            let mut ub = u.fixed_view_mut::<3, 3>(l, l);
            ub += jp * jp.transpose();
            let mut bb = bp.fixed_rows_mut::<3>(l);
            bb += jp * r;
            let mut wb = w.fixed_view_mut::<6, 3>(6 * q, l);
            wb += jc * jp.transpose();
        } else {
            let mut row = Row::new();
            row.add(net, st, a.pt, &jp);
            row.accumulate(&mut u, &mut bp, r);
            let (o, _, v) = row.ent[0];
            let jg = Vector6::from_column_slice(&v);
            let mut wb = w.fixed_view_mut::<6, 6>(6 * q, o);
            wb += jc * jg.transpose();
        }
        cost += r * r;
    }
    for &i in &g.bars {
        if !used.bar[i] {
            continue;
        }
        let b = &net.bars[i];
        let (r, e) = bar_terms(st, b)?;
        let mut row = Row::new();
        row.add(net, st, b.a, &e);
        row.add(net, st, b.b, &(-e));
        row.accumulate(&mut u, &mut bp, r);
        cost += r * r;
    }
    for &i in &g.ctrl {
        if !used.ctrl[i] {
            continue;
        }
        let c = &net.ctrl[i];
        let r = (st.p[c.pt][c.axis] - c.value) / c.sigma;
        let mut row = Row::new();
        row.add(net, st, c.pt, &(Vector3::ith(c.axis, 1.0 / c.sigma)));
        row.accumulate(&mut u, &mut bp, r);
        cost += r * r;
    }
    if !cost.is_finite() {
        return None;
    }
    Some(GroupLin {
        u,
        bp,
        txs,
        w,
        a: am,
        b: bm,
        cost,
    })
}

/// Linearises the network at `st`; `None` where a residual cannot be evaluated.
pub(crate) fn linearize(net: &Net<'_>, st: &St, used: &Used) -> Option<Lin> {
    let m = net.models.len();
    let groups: Option<Vec<GroupLin>> = net
        .groups
        .par_iter()
        .with_min_len(64)
        .map(|g| lin_group(net, st, g, used))
        .collect();
    let groups = groups?;
    let mut a = vec![Matrix6::zeros(); m];
    let mut bc = vec![Vector6::zeros(); m];
    let mut cost = 0.0;
    for g in &groups {
        cost += g.cost;
        for (q, &j) in g.txs.iter().enumerate() {
            a[j] += g.a[q];
            bc[j] += g.b[q];
        }
    }
    for j in 0..m {
        if let (Some(tw), true) = (&net.tilt[j], used.tilt[j]) {
            let (r, jt) = tilt_terms(tw, &st.r[j]);
            let ja = jt.transpose() * jt;
            let mut v = a[j].fixed_view_mut::<3, 3>(0, 0);
            v += ja;
            let gb = jt.transpose() * r;
            let mut v = bc[j].fixed_rows_mut::<3>(0);
            v += gb;
            cost += r.norm_squared();
        }
    }
    if !cost.is_finite() {
        return None;
    }
    Some(Lin {
        a,
        bc,
        groups,
        cost,
    })
}

/// One group's part of the reduction at damping λ.
pub(crate) struct GroupRed {
    pub chol: nalgebra::Cholesky<f64, nalgebra::Dyn>,
    /// `Yᵀ = U_λ⁻¹ Wᵀ` (3n × 6T).
    pub yt: DMatrix<f64>,
    /// The blocks `(qa, qb ≥ qa)` of `W U_λ⁻¹ Wᵀ` (6T × 6T, symmetric: the upper
    /// triangle only, row-major) and `W U_λ⁻¹ b_p` (6T).
    pub s: Vec<Matrix6<f64>>,
    pub g: DVector<f64>,
}

/// The reduced camera system `S Δc = −g` at damping λ.
pub(crate) struct Reduced {
    pub s: DMatrix<f64>,
    pub g: DVector<f64>,
    pub groups: Vec<GroupRed>,
}

fn reduce_group(gl: &GroupLin, lambda: f64) -> Option<GroupRed> {
    let mut u = gl.u.clone();
    if lambda > 0.0 {
        for i in 0..u.nrows() {
            let d = u[(i, i)];
            u[(i, i)] += lambda * d.max(1e-12);
        }
    }
    let chol = u.cholesky()?;
    // The products below are tiny (d = 3n ≤ a few tens, 6T ≤ 48): written out on the
    // column-major slices, they avoid the generic dynamic-size paths (triangular
    // solves column by column, matrixmultiply's packing), which took most of the
    // reduction's time.
    let d = gl.u.nrows();
    let nc = gl.w.nrows();
    if d == 0 {
        return None;
    }
    let l = chol.l();
    let ls = l.as_slice();
    let ws = gl.w.as_slice();
    // Z = L⁻¹ Wᵀ (column c by L z = w_c), Yᵀ = L⁻ᵀ Z; the blocks of W U⁻¹ Wᵀ = Zᵀ Z are
    // dot products of Z's contiguous columns.
    let mut z = DMatrix::<f64>::zeros(d, nc);
    for (c, y) in z.as_mut_slice().chunks_exact_mut(d).enumerate() {
        for i in 0..d {
            let (done, rest) = y.split_at_mut(i);
            let li = &ls[i..];
            let acc = ws[c + i * nc]
                - done
                    .iter()
                    .enumerate()
                    .map(|(k, yk)| li[k * d] * yk)
                    .sum::<f64>();
            rest[0] = acc / ls[i + i * d];
        }
    }
    let mut yt = z.clone();
    for y in yt.as_mut_slice().chunks_exact_mut(d) {
        for i in (0..d).rev() {
            let col = &ls[i * d..(i + 1) * d];
            let (head, tail) = y.split_at_mut(i + 1);
            let acc = head[i]
                - col[i + 1..]
                    .iter()
                    .zip(tail.iter())
                    .map(|(a, b)| a * b)
                    .sum::<f64>();
            head[i] = acc / col[i];
        }
    }
    let zs = z.as_slice();
    let col = |c: usize| &zs[c * d..(c + 1) * d];
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let nt = gl.txs.len();
    let mut s = Vec::with_capacity(nt * (nt + 1) / 2);
    for qa in 0..nt {
        for qb in qa..nt {
            let mut blk = Matrix6::zeros();
            for r in 0..6 {
                let za = col(6 * qa + r);
                let c0 = if qa == qb { r } else { 0 };
                for cc in c0..6 {
                    let v = dot(za, col(6 * qb + cc));
                    blk[(r, cc)] = v;
                    if qa == qb {
                        blk[(cc, r)] = v;
                    }
                }
            }
            s.push(blk);
        }
    }
    let bps = gl.bp.as_slice();
    let g = DVector::from_iterator(nc, yt.as_slice().chunks_exact(d).map(|yc| dot(yc, bps)));
    Some(GroupRed { chol, yt, s, g })
}

/// Every group's reduction at damping λ (in parallel).
pub(crate) fn reduce_groups(lin: &Lin, lambda: f64) -> Option<Vec<GroupRed>> {
    lin.groups
        .par_iter()
        .with_min_len(64)
        .map(|g| reduce_group(g, lambda))
        .collect()
}

/// Eliminates the points: `S = (A + λ diag A) − Σ W U_λ⁻¹ Wᵀ`, `g = b_c − Σ W U_λ⁻¹ b_p`.
pub(crate) fn reduce(lin: &Lin, lambda: f64) -> Option<Reduced> {
    let m = lin.a.len();
    let groups = reduce_groups(lin, lambda)?;
    let mut s = DMatrix::<f64>::zeros(6 * m, 6 * m);
    let mut g = DVector::<f64>::zeros(6 * m);
    for j in 0..m {
        let mut aj = lin.a[j];
        for i in 0..6 {
            aj[(i, i)] += lambda * lin.a[j][(i, i)].max(1e-12);
        }
        s.fixed_view_mut::<6, 6>(6 * j, 6 * j).copy_from(&aj);
        g.fixed_rows_mut::<6>(6 * j).copy_from(&lin.bc[j]);
    }
    for (gl, gr) in lin.groups.iter().zip(&groups) {
        let mut blocks = gr.s.iter();
        for (qa, &ja) in gl.txs.iter().enumerate() {
            let mut v = g.fixed_rows_mut::<6>(6 * ja);
            v -= gr.g.fixed_rows::<6>(6 * qa);
            for &jb in &gl.txs[qa..] {
                let Some(b) = blocks.next() else { break };
                let mut v = s.fixed_view_mut::<6, 6>(6 * ja, 6 * jb);
                v -= b;
                if jb != ja {
                    let mut v = s.fixed_view_mut::<6, 6>(6 * jb, 6 * ja);
                    v -= b.transpose();
                }
            }
        }
    }
    Some(Reduced { s, g, groups })
}

/// Cholesky of a symmetric matrix after Jacobi scaling, refused when a scaled pivot
/// falls below `1e-12` (singular or numerically so): `(scale, factor)`.
pub(crate) fn spd_factor(
    s: &DMatrix<f64>,
) -> Option<(DVector<f64>, nalgebra::Cholesky<f64, nalgebra::Dyn>)> {
    let n = s.nrows();
    let mut d = DVector::<f64>::zeros(n);
    for i in 0..n {
        let v = s[(i, i)];
        if !(v > 0.0) || !v.is_finite() {
            return None;
        }
        d[i] = 1.0 / v.sqrt();
    }
    let mut sc = s.clone();
    for i in 0..n {
        for j in 0..n {
            sc[(i, j)] *= d[i] * d[j];
        }
    }
    let sc = (&sc + sc.transpose()) * 0.5;
    let ch = sc.cholesky()?;
    let l = ch.l_dirty();
    for i in 0..n {
        if !(l[(i, i)] * l[(i, i)] > 1e-12) {
            return None;
        }
    }
    Some((d, ch))
}

/// Solves `S x = −g` with the Jacobi-scaled factor; `None` where singular.
fn spd_solve(s: &DMatrix<f64>, g: &DVector<f64>) -> Option<(DVector<f64>, DMatrix<f64>)> {
    let (d, ch) = spd_factor(s)?;
    let gs = g.component_mul(&d);
    let x = -ch.solve(&gs).component_mul(&d);
    let mut inv = ch.inverse();
    let n = inv.nrows();
    for i in 0..n {
        for j in 0..n {
            inv[(i, j)] *= d[i] * d[j];
        }
    }
    Some((x, inv))
}

/// How the datum enters the reduced system at the current state.
pub(crate) enum Gauge {
    /// Every pose parameter is free and the datum comes from observations (control).
    Full,
    /// The free pose parameters are `Δc = P η` (a transmitter's held).
    Basis(DMatrix<f64>),
    /// Inner constraints: `D` the metric (ℓ for rotations, 1 for translations), `G`
    /// the orthonormal gauge basis in the scaled coordinates.
    Inner { d: DVector<f64>, g: DMatrix<f64> },
}

impl Gauge {
    pub fn new(net: &Net<'_>, st: &St) -> Self {
        let m = net.models.len();
        match net.datum {
            DatumIx::Control => Gauge::Full,
            DatumIx::Transmitter(k) => {
                let extra = if net.has_tilt { 2 } else { 0 };
                let cols = 6 * (m - 1) + extra;
                let mut p = DMatrix::<f64>::zeros(6 * m, cols);
                let mut c = 0;
                for j in 0..m {
                    if j == k {
                        if net.has_tilt {
                            let u: Vector3<f64> = st.r[j].column(2).into();
                            let (b1, b2) = orthonormal_pair(&u);
                            for (q, b) in [b1, b2].iter().enumerate() {
                                for i in 0..3 {
                                    p[(6 * j + i, c + q)] = b[i];
                                }
                            }
                            c += 2;
                        }
                    } else {
                        for i in 0..6 {
                            p[(6 * j + i, c + i)] = 1.0;
                        }
                        c += 6;
                    }
                }
                Gauge::Basis(p)
            }
            DatumIx::Free => {
                let ell = st.scale();
                let mut d = DVector::<f64>::zeros(6 * m);
                for j in 0..m {
                    for i in 0..3 {
                        d[6 * j + i] = ell;
                        d[6 * j + 3 + i] = 1.0;
                    }
                }
                let rots: &[usize] = if net.has_tilt { &[2] } else { &[0, 1, 2] };
                let mut cols: Vec<DVector<f64>> = Vec::new();
                for i in 0..3 {
                    let e = Vector3::ith(i, 1.0);
                    let mut v = DVector::<f64>::zeros(6 * m);
                    for j in 0..m {
                        let eps = -(st.r[j] * e);
                        for q in 0..3 {
                            v[6 * j + 3 + q] = eps[q];
                        }
                    }
                    cols.push(v);
                }
                for &i in rots {
                    let e = Vector3::ith(i, 1.0);
                    let mut v = DVector::<f64>::zeros(6 * m);
                    for j in 0..m {
                        let del = -(st.r[j] * e);
                        for q in 0..3 {
                            v[6 * j + q] = del[q];
                        }
                    }
                    cols.push(v);
                }
                // Scaled and orthonormalised (Gram–Schmidt, twice).
                let mut g = DMatrix::<f64>::zeros(6 * m, cols.len());
                for (c, v) in cols.iter().enumerate() {
                    let mut v = v.component_mul(&d);
                    for _ in 0..2 {
                        for k in 0..c {
                            let gk = g.column(k).clone_owned();
                            let proj = gk.dot(&v);
                            v -= gk * proj;
                        }
                    }
                    let n = v.norm();
                    if n > 0.0 {
                        v /= n;
                    }
                    g.set_column(c, &v);
                }
                Gauge::Inner { d, g }
            }
        }
    }

    /// The number of datum defects removed from the unknowns (for the redundancy).
    pub fn defects(&self, m: usize) -> usize {
        match self {
            Gauge::Full => 0,
            Gauge::Basis(p) => 6 * m - p.ncols(),
            Gauge::Inner { g, .. } => g.ncols(),
        }
    }

    /// Solves the reduced system for the pose step and gives the pose covariance
    /// (`S⁻¹` in the datum's sense).
    pub fn solve(
        &self,
        s: &DMatrix<f64>,
        g: &DVector<f64>,
    ) -> Option<(DVector<f64>, DMatrix<f64>)> {
        match self {
            Gauge::Full => spd_solve(s, g),
            Gauge::Basis(p) => {
                if p.ncols() == 0 {
                    let n = s.nrows();
                    return Some((DVector::zeros(n), DMatrix::zeros(n, n)));
                }
                let sr = p.transpose() * s * p;
                let gr = p.transpose() * g;
                let (x, inv) = spd_solve(&sr, &gr)?;
                Some((p * x, p * inv * p.transpose()))
            }
            Gauge::Inner { d, g: gg } => {
                let n = s.nrows();
                let mut st = s.clone();
                for i in 0..n {
                    for j in 0..n {
                        st[(i, j)] /= d[i] * d[j];
                    }
                }
                let ggt = gg * gg.transpose();
                // Scale G Gᵀ to the size of S̃ so that the sum stays well conditioned.
                let mean_diag = (0..n).map(|i| st[(i, i)]).sum::<f64>() / n as f64;
                let k = if mean_diag > 0.0 { mean_diag } else { 1.0 };
                let sp = &st + &ggt * k;
                let gsc = g.component_div(d);
                let (mut x, inv) = spd_solve(&sp, &gsc)?;
                // Project out any gauge component (the damping may leave one).
                x -= &ggt * &x;
                // S̃⁺ = (S̃ + k G Gᵀ)⁻¹ − G Gᵀ / k for G an orthonormal null basis.
                let mut cov = inv - &ggt / k;
                let x = x.component_div(d);
                for i in 0..n {
                    for j in 0..n {
                        cov[(i, j)] /= d[i] * d[j];
                    }
                }
                Some((x, cov))
            }
        }
    }
}

/// Two unit vectors completing `u` to an orthonormal basis.
pub(crate) fn orthonormal_pair(u: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let a = if u.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let b1 = (a - u * u.dot(&a)).normalize();
    (b1, u.cross(&b1))
}

/// Holds the heading of the datum transmitter (with tilt sensors): rotates the whole
/// network about z_H so that its x_T, seen in H, has no y component. A pure gauge move:
/// no residual changes.
pub(crate) fn fix_heading(net: &Net<'_>, st: &mut St) {
    if let (DatumIx::Transmitter(k), true) = (net.datum, net.has_tilt) {
        let x = st.r[k].transpose() * Vector3::x();
        let phi = x.y.atan2(x.x);
        if phi.is_finite() && phi != 0.0 {
            let q = crate::frames::rz(-phi);
            st.transform(&q, 1.0, &Vector3::zeros());
            // Keep the datum transmitter's centre exactly at the origin.
            st.t[k] = Vector3::zeros();
        }
    }
}

/// The step for all unknowns at damping λ: `(Δc, Δx)` (Δx per group, in its
/// parameters), or `None` where singular.
fn step(
    lin: &Lin,
    st: &St,
    sv: &Solver,
    gauge: &Gauge,
    lambda: f64,
) -> Option<(DVector<f64>, Vec<DVector<f64>>)> {
    let (dc, _, groups) = sv.solve(lin, st, gauge, lambda, false)?;
    let dx = lin
        .groups
        .iter()
        .zip(&groups)
        .map(|(gl, gr)| {
            let rhs = &gl.bp + gl.w.tr_mul(&gl.gather(&dc));
            -gr.chol.solve(&rhs)
        })
        .collect();
    Some((dc, dx))
}

fn retract(net: &Net<'_>, st: &St, dc: &DVector<f64>, dx: &[DVector<f64>]) -> St {
    let mut n = st.clone();
    for j in 0..st.r.len() {
        let d = Vector3::new(dc[6 * j], dc[6 * j + 1], dc[6 * j + 2]);
        let e = Vector3::new(dc[6 * j + 3], dc[6 * j + 4], dc[6 * j + 5]);
        let q = *crate::frames::Rotation::<crate::frames::T, crate::frames::T>::exp(&d).matrix();
        n.r[j] = q * st.r[j];
        n.t[j] = st.t[j] + e;
    }
    for (g, x) in net.groups.iter().zip(dx) {
        for &k in &g.points {
            if net.probe_of[k].is_none() {
                let l = net.slot[k].1;
                n.p[k] += x.fixed_rows::<3>(l);
            }
        }
        for &pr in &g.probes {
            let l = net.slot[net.probes[pr].points[0]].1;
            let d = Vector3::new(x[l], x[l + 1], x[l + 2]);
            let e = Vector3::new(x[l + 3], x[l + 4], x[l + 5]);
            let q =
                *crate::frames::Rotation::<crate::frames::H, crate::frames::H>::exp(&d).matrix();
            let (r, t) = st.probe[pr];
            n.probe[pr] = (q * r, t + e);
        }
    }
    n.place_probes(net);
    n
}

/// `‖r + J Δ‖²` from the blocks of the linearisation.
fn model_cost(lin: &Lin, dc: &DVector<f64>, dx: &[DVector<f64>]) -> f64 {
    let mut lin_t = 0.0;
    let mut quad = 0.0;
    for j in 0..lin.a.len() {
        let x = dc.fixed_rows::<6>(6 * j);
        lin_t += lin.bc[j].dot(&x);
        quad += x.dot(&(lin.a[j] * x));
    }
    for (gl, x) in lin.groups.iter().zip(dx) {
        lin_t += gl.bp.dot(x);
        quad += x.dot(&(&gl.u * x));
        quad += 2.0 * gl.gather(dc).dot(&(&gl.w * x));
    }
    lin.cost + 2.0 * lin_t + quad
}

/// The result of the iterations.
pub(crate) struct Iterated {
    pub st: St,
    pub iterations: usize,
    pub termination: Termination,
}

/// Levenberg–Marquardt on the whole network (the engine's [`Options`]: iteration limit,
/// initial and maximum damping, step and cost tolerances, Nielsen's damping update,
/// Marquardt's scaling `diag` of the current normal matrix).
pub(crate) fn iterate(
    net: &Net<'_>,
    mut st: St,
    used: &Used,
    o: &Options,
    sv: &Solver,
) -> Result<Iterated, OrientError> {
    fix_heading(net, &mut st);
    let mut lin = linearize(net, &st, used).ok_or_else(|| OrientError::Start {
        reason: "a scan angle cannot be evaluated at the start (a fan does not reach a point)"
            .into(),
    })?;
    let mut lambda = o.initial_damping;
    let mut nu = 2.0;
    let mut iterations = 0;
    let mut termination = Termination::MaxIterations {
        limit: o.max_iterations,
    };
    let ell = st.scale();
    while iterations < o.max_iterations {
        iterations += 1;
        let gauge = Gauge::new(net, &st);
        let Some((dc, dx)) = step(&lin, &st, sv, &gauge, lambda) else {
            lambda = lambda.max(1e-12) * nu;
            nu *= 2.0;
            if lambda > o.max_damping {
                termination = Termination::NoProgress {
                    damping: lambda,
                    limit: o.max_damping,
                };
                break;
            }
            continue;
        };
        let mut size = 0.0f64;
        for j in 0..st.r.len() {
            for i in 0..3 {
                size = size
                    .max(dc[6 * j + i].abs())
                    .max(dc[6 * j + 3 + i].abs() / ell);
            }
        }
        let mut trial = retract(net, &st, &dc, &dx);
        for (a, b) in trial.p.iter().zip(&st.p) {
            size = size.max((a - b).amax() / ell);
        }
        if !size.is_finite() {
            lambda *= nu;
            nu *= 2.0;
            continue;
        }
        fix_heading(net, &mut trial);
        let mut accepted = false;
        if let Some(lt) = linearize(net, &trial, used) {
            let pred = lin.cost - model_cost(&lin, &dc, &dx);
            let actual = lin.cost - lt.cost;
            let rho = if pred > 0.0 { actual / pred } else { -1.0 };
            // Tiny steps in the round-off zone are taken when the cost does not rise.
            if rho > 1e-4 || (size <= o.step_tolerance * 1e3 && actual >= -1e-12 * lin.cost) {
                accepted = true;
                let rel = actual / lin.cost.max(f64::MIN_POSITIVE);
                st = trial;
                lin = lt;
                lambda *= (1.0f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3));
                nu = 2.0;
                if size <= o.step_tolerance {
                    termination = Termination::StepSmall {
                        step: size,
                        threshold: o.step_tolerance,
                    };
                    break;
                }
                if o.cost_tolerance > 0.0 && rel.abs() <= o.cost_tolerance {
                    termination = Termination::CostStalled {
                        relative_decrease: rel,
                        threshold: o.cost_tolerance,
                    };
                    break;
                }
            }
        }
        if !accepted {
            if size <= o.step_tolerance {
                termination = Termination::StepSmall {
                    step: size,
                    threshold: o.step_tolerance,
                };
                break;
            }
            lambda *= nu;
            nu *= 2.0;
            if lambda > o.max_damping {
                termination = Termination::NoProgress {
                    damping: lambda,
                    limit: o.max_damping,
                };
                break;
            }
        }
    }
    Ok(Iterated {
        st,
        iterations,
        termination,
    })
}

/// A reduced solve: the pose step `Δc`, the pose covariance (when asked), the groups'
/// reductions.
pub(crate) type Solved = (DVector<f64>, Option<DMatrix<f64>>, Vec<GroupRed>);

/// How the reduced (poses') system `S Δc = −g` is solved (see
/// [`ReducedSolver`](super::ReducedSolver)).
pub(crate) enum Solver {
    /// Dense Cholesky of the whole `6M × 6M` matrix (nalgebra).
    Dense,
    /// Sparse Cholesky (faer), its symbolic factorisation made once.
    Sparse(Box<SparsePlan>),
}

/// The sparse path's fixed structure: which transmitter pairs share a point, the
/// columns each transmitter keeps under the datum, the upper triangle's pattern and its
/// symbolic factorisation.
pub(crate) struct SparsePlan {
    m: usize,
    /// Per transmitter pair `(j, k)`, `j ≤ k`: its block's index in the upper triangle
    /// (`usize::MAX` where the two share no point).
    ix: Vec<usize>,
    /// Per block column `k`: the coupled `j ≤ k`, ascending.
    upper: Vec<Vec<usize>>,
    blocks: usize,
    /// The transmitter whose gauge columns are dropped (held datum; for inner
    /// constraints the first, the step then projected on the constraints).
    held: Option<usize>,
    tilt: bool,
    /// Columns kept per transmitter (6, or 2 / 0 for the held one) and their offsets.
    cols: Vec<usize>,
    off: Vec<usize>,
    n: usize,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    symbolic: faer::sparse::linalg::solvers::SymbolicLlt<usize>,
}

/// The rule of [`ReducedSolver::Auto`](super::ReducedSolver::Auto): sparse from this
/// many transmitters on…
pub(crate) const SPARSE_MIN_TRANSMITTERS: usize = 16;
/// …where at most this fraction of the transmitter pairs share a point.
pub(crate) const SPARSE_MAX_COUPLING: f64 = 0.25;

impl Solver {
    /// The solver for `net` (the pattern from every scan angle, so that it holds
    /// whatever data snooping removes).
    pub fn new(net: &Net<'_>, choice: super::ReducedSolver) -> Option<Self> {
        let m = net.models.len();
        let mut coupled = vec![false; m * m];
        let mut txs: Vec<usize> = Vec::with_capacity(8);
        for g in &net.groups {
            txs.clear();
            for &i in &g.angles {
                let j = net.angles[i].tx;
                if !txs.contains(&j) {
                    txs.push(j);
                }
            }
            for &a in &txs {
                for &b in &txs {
                    coupled[a.min(b) * m + a.max(b)] = true;
                }
            }
        }
        for j in 0..m {
            coupled[j * m + j] = true;
        }
        let pairs = (0..m)
            .flat_map(|j| (j + 1..m).map(move |k| (j, k)))
            .filter(|&(j, k)| coupled[j * m + k])
            .count();
        let total = (m * m.saturating_sub(1) / 2).max(1);
        let sparse = match choice {
            super::ReducedSolver::Dense => false,
            super::ReducedSolver::Sparse => true,
            super::ReducedSolver::Auto => {
                m >= SPARSE_MIN_TRANSMITTERS && pairs as f64 <= SPARSE_MAX_COUPLING * total as f64
            }
        };
        if !sparse {
            return Some(Solver::Dense);
        }
        let held = match net.datum {
            DatumIx::Control => None,
            DatumIx::Transmitter(k) => Some(k),
            DatumIx::Free => Some(0),
        };
        let cols: Vec<usize> = (0..m)
            .map(|j| match held {
                Some(k) if k == j => {
                    if net.has_tilt {
                        2
                    } else {
                        0
                    }
                }
                _ => 6,
            })
            .collect();
        let mut off = vec![0; m];
        let mut n = 0;
        for j in 0..m {
            off[j] = n;
            n += cols[j];
        }
        let mut ix = vec![usize::MAX; m * m];
        let mut upper = vec![Vec::new(); m];
        let mut blocks = 0;
        for k in 0..m {
            for j in 0..=k {
                if coupled[j * m + k] {
                    ix[j * m + k] = blocks;
                    blocks += 1;
                    upper[k].push(j);
                }
            }
        }
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx = Vec::new();
        col_ptr.push(0);
        for k in 0..m {
            for c in 0..cols[k] {
                for &j in &upper[k] {
                    let rows = if j < k { cols[j] } else { c + 1 };
                    row_idx.extend((0..rows).map(|r| off[j] + r));
                }
                col_ptr.push(row_idx.len());
            }
        }
        let sym =
            faer::sparse::SymbolicSparseColMatRef::new_checked(n, n, &col_ptr, None, &row_idx);
        let symbolic =
            faer::sparse::linalg::solvers::SymbolicLlt::try_new(sym, faer::Side::Upper).ok()?;
        Some(Solver::Sparse(Box::new(SparsePlan {
            m,
            ix,
            upper,
            blocks,
            held,
            tilt: net.has_tilt,
            cols,
            off,
            n,
            col_ptr,
            row_idx,
            symbolic,
        })))
    }

    /// The pose step `Δc` (and with `cov` the pose covariance) of the reduced system at
    /// damping λ, and the groups' reductions; `None` where singular.
    pub fn solve(
        &self,
        lin: &Lin,
        st: &St,
        gauge: &Gauge,
        lambda: f64,
        cov: bool,
    ) -> Option<Solved> {
        match self {
            Solver::Dense => {
                let red = reduce(lin, lambda)?;
                let (dc, c) = gauge.solve(&red.s, &red.g)?;
                Some((dc, cov.then_some(c), red.groups))
            }
            Solver::Sparse(p) => p.solve(lin, st, gauge, lambda, cov),
        }
    }
}

impl SparsePlan {
    /// The datum's basis of transmitter `j`'s kept columns (`None`: all six).
    fn basis(&self, j: usize, st: &St) -> Option<DMatrix<f64>> {
        if self.held != Some(j) {
            return None;
        }
        let mut p = DMatrix::<f64>::zeros(6, self.cols[j]);
        if self.tilt {
            let u: Vector3<f64> = st.r[j].column(2).into();
            let (b1, b2) = orthonormal_pair(&u);
            for (q, b) in [b1, b2].iter().enumerate() {
                for i in 0..3 {
                    p[(i, q)] = b[i];
                }
            }
        }
        Some(p)
    }

    fn solve(&self, lin: &Lin, st: &St, gauge: &Gauge, lambda: f64, cov: bool) -> Option<Solved> {
        use faer::prelude::Solve;
        let m = self.m;
        let groups = reduce_groups(lin, lambda)?;
        // The upper blocks S_jk (j ≤ k) and g.
        let mut blk = vec![Matrix6::<f64>::zeros(); self.blocks];
        let mut g = DVector::<f64>::zeros(6 * m);
        for j in 0..m {
            let mut aj = lin.a[j];
            for i in 0..6 {
                aj[(i, i)] += lambda * lin.a[j][(i, i)].max(1e-12);
            }
            blk[self.ix[j * m + j]] += aj;
            g.fixed_rows_mut::<6>(6 * j).copy_from(&lin.bc[j]);
        }
        for (gl, gr) in lin.groups.iter().zip(&groups) {
            let mut blocks = gr.s.iter();
            for (qa, &ja) in gl.txs.iter().enumerate() {
                let mut v = g.fixed_rows_mut::<6>(6 * ja);
                v -= gr.g.fixed_rows::<6>(6 * qa);
                for &jb in &gl.txs[qa..] {
                    let b = blocks.next()?;
                    if ja <= jb {
                        blk[*self.ix.get(ja * m + jb)?] -= b;
                    } else {
                        blk[*self.ix.get(jb * m + ja)?] -= b.transpose();
                    }
                }
            }
        }
        // The datum's blocks P_jᵀ S_jk P_k, Jacobi-scaled, into the pattern's values.
        let bases: Vec<Option<DMatrix<f64>>> = (0..m).map(|j| self.basis(j, st)).collect();
        let reduced = |j: usize, k: usize| -> DMatrix<f64> {
            let s = DMatrix::from_column_slice(6, 6, blk[self.ix[j * m + k]].as_slice());
            let s = match &bases[j] {
                Some(p) => p.transpose() * s,
                None => s,
            };
            match &bases[k] {
                Some(p) => s * p,
                None => s,
            }
        };
        let mut diag = DVector::<f64>::zeros(self.n);
        let mut rb: Vec<Option<DMatrix<f64>>> = vec![None; self.blocks];
        for k in 0..m {
            for &j in &self.upper[k] {
                let b = reduced(j, k);
                if j == k {
                    for c in 0..self.cols[k] {
                        let v = b[(c, c)];
                        if !(v > 0.0) || !v.is_finite() {
                            return None;
                        }
                        diag[self.off[k] + c] = 1.0 / v.sqrt();
                    }
                }
                rb[self.ix[j * m + k]] = Some(b);
            }
        }
        let mut val = Vec::with_capacity(self.row_idx.len());
        for k in 0..m {
            for c in 0..self.cols[k] {
                for &j in &self.upper[k] {
                    let b = rb[self.ix[j * m + k]].as_ref()?;
                    let rows = if j < k { self.cols[j] } else { c + 1 };
                    for r in 0..rows {
                        val.push(b[(r, c)] * diag[self.off[j] + r] * diag[self.off[k] + c]);
                    }
                }
            }
        }
        if val.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let sym = faer::sparse::SymbolicSparseColMatRef::new_checked(
            self.n,
            self.n,
            &self.col_ptr,
            None,
            &self.row_idx,
        );
        let mat = faer::sparse::SparseColMatRef::new(sym, &val);
        let llt = faer::sparse::linalg::solvers::Llt::try_new_with_symbolic(
            self.symbolic.clone(),
            mat,
            faer::Side::Upper,
        )
        .ok()?;
        // The reduced right-hand side Pᵀ g, scaled.
        let mut rhs = faer::Mat::<f64>::zeros(self.n, 1);
        for j in 0..m {
            let gj = g.fixed_rows::<6>(6 * j).clone_owned();
            let gr: DVector<f64> = match &bases[j] {
                Some(p) => p.transpose() * gj,
                None => DVector::from_column_slice(gj.as_slice()),
            };
            for c in 0..self.cols[j] {
                rhs[(self.off[j] + c, 0)] = gr[c] * diag[self.off[j] + c];
            }
        }
        let xs = llt.solve(&rhs);
        // Back to all pose parameters: Δc = −P D x.
        let lift = |v: &dyn Fn(usize) -> f64, j: usize| -> Vector6<f64> {
            let x = DVector::from_fn(self.cols[j], |c, _| {
                v(self.off[j] + c) * diag[self.off[j] + c]
            });
            match &bases[j] {
                Some(p) => Vector6::from_column_slice((p * x).as_slice()),
                None => Vector6::from_column_slice(x.as_slice()),
            }
        };
        let mut dc = DVector::<f64>::zeros(6 * m);
        for j in 0..m {
            let x = lift(&|i| -xs[(i, 0)], j);
            dc.fixed_rows_mut::<6>(6 * j).copy_from(&x);
        }
        if dc.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let mut c = None;
        if cov {
            // S_P⁻¹ column by column: the scaled inverse, its diagonal checked as the
            // dense path checks its pivots (a scaled pivot below 1e-12 ⇒ an entry of
            // the scaled inverse above 1e12).
            let inv = llt.solve(faer::Mat::<f64>::identity(self.n, self.n));
            for i in 0..self.n {
                if !(inv[(i, i)] < 1e12) {
                    return None;
                }
            }
            // P D inv D Pᵀ, block by block (6M × 6M).
            let mut full = DMatrix::<f64>::zeros(6 * m, 6 * m);
            let pmat = |j: usize| -> DMatrix<f64> {
                let d = DMatrix::from_fn(self.cols[j], self.cols[j], |r, q| {
                    if r == q {
                        diag[self.off[j] + r]
                    } else {
                        0.0
                    }
                });
                match &bases[j] {
                    Some(p) => p * d,
                    None => d,
                }
            };
            let ps: Vec<DMatrix<f64>> = (0..m).map(pmat).collect();
            for j in 0..m {
                for k in 0..m {
                    let sub = DMatrix::from_fn(self.cols[j], self.cols[k], |r, q| {
                        inv[(self.off[j] + r, self.off[k] + q)]
                    });
                    let b = &ps[j] * sub * ps[k].transpose();
                    if b.nrows() == 6 && b.ncols() == 6 {
                        full.fixed_view_mut::<6, 6>(6 * j, 6 * k).copy_from(&b);
                    }
                }
            }
            c = Some(full);
        }
        // Inner constraints: the minimum-norm solution and S⁺ are the held datum's
        // projected on the constraints, `Π = I − G Gᵀ` in the scaled coordinates
        // `x̃ = D x` (S̃ G = 0: any generalised inverse X gives S̃⁺ = Π X Π).
        if let Gauge::Inner { d, g: gg } = gauge {
            let xt = dc.component_mul(d);
            let xt = &xt - gg * (gg.transpose() * &xt);
            dc = xt.component_div(d);
            if let Some(cv) = c.as_mut() {
                let n6 = 6 * m;
                let mut t = cv.clone();
                for i in 0..n6 {
                    for j in 0..n6 {
                        t[(i, j)] *= d[i] * d[j];
                    }
                }
                let t = &t - gg * (gg.transpose() * &t);
                let t = &t - (&t * gg) * gg.transpose();
                let mut t = (&t + t.transpose()) * 0.5;
                for i in 0..n6 {
                    for j in 0..n6 {
                        t[(i, j)] /= d[i] * d[j];
                    }
                }
                *cv = t;
            }
        }
        Some((dc, c, groups))
    }
}
