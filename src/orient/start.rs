//! The start without a guess: relative orientation of two transmitters (an essential
//! matrix of the bearings the fan planes give), the scale, intersection and resection
//! outward, then the datum (see the module docs of [`orient`](super)).

use super::adjust::St;
use super::problem::{DatumIx, Net};
use super::OrientError;
use crate::calibration::{Observation, Target};
use crate::frames::{Point, Pose, Rotation, H, T};
use crate::network::{locate, resect, PositioningOptions, ResectionOptions, Sighting};
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// The fewest points common to the two transmitters of the relative orientation
/// (eight-point algorithm).
pub const MIN_COMMON_POINTS: usize = 8;

/// The relative orientation is refused when `√(λ₂/λ_max)` of its 9×9 moment matrix
/// (λ₂ the second-smallest eigenvalue) is below this: coplanar points, coincident
/// transmitters or too few points in general position make λ₂ vanish (to the noise's
/// level, ~1e-5 at σ_θ = 1″), while a room of points at different heights gives 1e-2.
pub const MIN_RELATIVE_CONDITIONING: f64 = 1e-3;

/// The levelled relative orientation (two transmitters with tilt sensors) is refused
/// when the median parallax of the common points, `|R_z(ψ) a_k × b_k|` (radians, the
/// angle between the two levelled bearings of a point for the heading ψ that best maps
/// one set onto the other, `ψ = atan2(Σ (a × b)_z, Σ a_xy · b_xy)`), is below this: coincident
/// transmitters leave only the noise (~σ_θ) there, and the baseline's direction, hence
/// the whole start, undetermined; a room of points metres away from transmitters
/// metres apart gives 0.1–1.
pub const MIN_PARALLAX: f64 = 1e-3;

/// The scan angles of each point, per transmitter: `(tx, angles per fan)`.
fn observations(net: &Net<'_>) -> Vec<Vec<(usize, Vec<Option<f64>>)>> {
    let mut out: Vec<Vec<(usize, Vec<Option<f64>>)>> = vec![Vec::new(); net.pt_ids.len()];
    for a in &net.angles {
        let list = &mut out[a.pt];
        let i = match list.iter().position(|(j, _)| *j == a.tx) {
            Some(i) => i,
            None => {
                list.push((a.tx, vec![None; net.models[a.tx].fan_count()]));
                list.len() - 1
            }
        };
        list[i].1[a.fan] = Some(a.theta);
    }
    out
}

/// The bearing of a point from a transmitter (in T): the intersection line of two of
/// its swept planes, on the side of the fans (the plane offsets, millimetres, ignored).
fn bearing(net: &Net<'_>, tx: usize, angles: &[Option<f64>]) -> Option<Vector3<f64>> {
    let mut planes = Vec::new();
    for (m, a) in angles.iter().enumerate() {
        if let Some(theta) = a {
            if let Ok(Some(p)) = net.models[tx].local_plane(m, *theta) {
                planes.push(p);
            }
        }
    }
    // The best-conditioned pair of planes.
    let mut best: Option<(f64, Vector3<f64>, usize)> = None;
    for i in 0..planes.len() {
        for k in i + 1..planes.len() {
            let c = planes[i].normal.cross(&planes[k].normal);
            let n = c.norm();
            if best.as_ref().is_none_or(|b| n > b.0) {
                best = Some((n, c, i));
            }
        }
    }
    let (n, c, i) = best?;
    if !(n > 1e-3) {
        return None;
    }
    let mut b = c / n;
    if planes[i].fan.dot(&b) < 0.0 {
        b = -b;
    }
    Some(b)
}

fn pose_of(st: &St, j: usize) -> Pose<H, T> {
    Pose::new(Rotation::from_matrix_unchecked(st.r[j]), st.t[j])
}

/// Relative orientation of transmitters `i` (the working frame) and `j` from common
/// bearings: `b_jᵀ [t]× R b_i = 0`, `p_j = R p_i + t`, `‖t‖ = 1`.
fn relative(
    bi: &[Vector3<f64>],
    bj: &[Vector3<f64>],
    names: (&str, &str),
) -> Result<(Matrix3<f64>, Vector3<f64>), OrientError> {
    let mut mm = SMatrix::<f64, 9, 9>::zeros();
    for (a, b) in bi.iter().zip(bj) {
        let row = SVector::<f64, 9>::from_fn(|k, _| b[k / 3] * a[k % 3]);
        mm += row * row.transpose();
    }
    let eig = mm.symmetric_eigen();
    let mut idx: Vec<usize> = (0..9).collect();
    idx.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let lmax = eig.eigenvalues[idx[8]];
    let l2 = eig.eigenvalues[idx[1]].max(0.0);
    let kappa = if lmax > 0.0 { (l2 / lmax).sqrt() } else { 0.0 };
    if !(kappa >= MIN_RELATIVE_CONDITIONING) {
        return Err(OrientError::Start {
            reason: format!(
                "the relative orientation of {} and {} is too weak (conditioning {kappa:.2e} \
                 below {MIN_RELATIVE_CONDITIONING:.0e}): the common points lie (nearly) in a \
                 plane, or the transmitters (nearly) coincide",
                names.0, names.1
            ),
        });
    }
    let e = eig.eigenvectors.column(idx[0]);
    let em = Matrix3::from_fn(|r, c| e[3 * r + c]);
    let svd = em.svd(true, true);
    let (Some(mut u), Some(mut vt)) = (svd.u, svd.v_t) else {
        return Err(OrientError::Start {
            reason: "the essential matrix cannot be decomposed".into(),
        });
    };
    if u.determinant() < 0.0 {
        u = -u;
    }
    if vt.determinant() < 0.0 {
        vt = -vt;
    }
    let w = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
    let t0: Vector3<f64> = u.column(2).into();
    let mut best: Option<(usize, Matrix3<f64>, Vector3<f64>)> = None;
    for r in [u * w * vt, u * w.transpose() * vt] {
        for t in [t0, -t0] {
            let mut good = 0;
            for (a, b) in bi.iter().zip(bj) {
                if let Some((li, lj)) = depths(&r, &t, a, b) {
                    if li > 0.0 && lj > 0.0 {
                        good += 1;
                    }
                }
            }
            if best.as_ref().is_none_or(|x| good > x.0) {
                best = Some((good, r, t));
            }
        }
    }
    let Some((good, r, t)) = best else {
        unreachable_start()?
    };
    if good * 10 < bi.len() * 9 {
        return Err(OrientError::Start {
            reason: format!(
                "no relative orientation of {} and {} puts the common points in front of \
                 both ({good} of {})",
                names.0,
                names.1,
                bi.len()
            ),
        });
    }
    Ok((r, t))
}

/// A rotation `L` taking the up vector `v` (in T) to `e_z` (rows: a horizontal x, y,
/// `v`).
fn levelling(v: &Vector3<f64>) -> Matrix3<f64> {
    let z = v.normalize();
    let (x, y) = super::adjust::orthonormal_pair(&z);
    Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()])
}

/// Relative orientation with gravity: both transmitters' up vectors `v_i`, `v_j` (in
/// their frames, from their tilt readings) are known, so in the levelled frames
/// `p_Lj = R_z(ψ) p_Li + t_L` leaves three unknowns (the heading ψ and the direction of
/// the baseline). For a given ψ the epipolar constraint `t_L · (R_z(ψ) b_i × b_j) = 0`
/// is linear in `t_L`: `t_L` is the smallest eigenvector of `M(ψ) = Σ n nᵀ`,
/// `n = R_z(ψ) b_i × b_j`, and ψ minimises its eigenvalue (a scan of 720 headings,
/// each local minimum refined by golden section; of the candidates and `±t_L` the one
/// that puts the points in front of both). Well conditioned for (nearly) planar points,
/// where the eight-point algorithm is not.
fn relative_levelled(
    bi: &[Vector3<f64>],
    bj: &[Vector3<f64>],
    vi: &Vector3<f64>,
    vj: &Vector3<f64>,
    names: (&str, &str),
) -> Result<(Matrix3<f64>, Vector3<f64>), OrientError> {
    let (li, lj) = (levelling(vi), levelling(vj));
    let ai: Vec<Vector3<f64>> = bi.iter().map(|b| li * b).collect();
    let aj: Vec<Vector3<f64>> = bj.iter().map(|b| lj * b).collect();
    let rz = |psi: f64| {
        let (s, c) = psi.sin_cos();
        Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
    };
    let moment = |psi: f64| {
        let r = rz(psi);
        let mut m = Matrix3::<f64>::zeros();
        for (a, b) in ai.iter().zip(&aj) {
            let n = (r * a).cross(b);
            m += n * n.transpose();
        }
        m
    };
    let cost = |psi: f64| {
        let m = moment(psi);
        let tr = m.trace();
        let ev = m.symmetric_eigenvalues();
        let l = ev.iter().copied().fold(f64::INFINITY, f64::min);
        if tr > 0.0 {
            l / tr
        } else {
            f64::INFINITY
        }
    };
    // Coincident transmitters: one heading (closed form, maximising Σ b·R_z(ψ) a) maps
    // every bearing onto its partner to within the noise; the baseline is undetermined.
    let (cs, sn) = ai.iter().zip(&aj).fold((0.0, 0.0), |(cs, sn), (a, b)| {
        (cs + a.x * b.x + a.y * b.y, sn + a.x * b.y - a.y * b.x)
    });
    let rot = rz(sn.atan2(cs));
    let mut parallax: Vec<f64> = ai
        .iter()
        .zip(&aj)
        .map(|(a, b)| (rot * a).normalize().cross(&b.normalize()).norm())
        .collect();
    parallax.sort_by(f64::total_cmp);
    let median = parallax.get(parallax.len() / 2).copied().unwrap_or(0.0);
    if !(median >= MIN_PARALLAX) {
        return Err(OrientError::Start {
            reason: format!(
                "the levelled relative orientation of {} and {} is too weak (median \
                 parallax {median:.2e} rad below {MIN_PARALLAX:.0e}): the transmitters \
                 (nearly) coincide",
                names.0, names.1
            ),
        });
    }
    const N: usize = 720;
    let h = std::f64::consts::TAU / N as f64;
    let f: Vec<f64> = (0..N).map(|k| cost(k as f64 * h)).collect();
    let mut minima: Vec<(f64, usize)> = (0..N)
        .filter(|&k| f[k] <= f[(k + N - 1) % N] && f[k] <= f[(k + 1) % N])
        .map(|k| (f[k], k))
        .collect();
    minima.sort_by(|a, b| a.0.total_cmp(&b.0));
    minima.truncate(4);
    // (points in front of both, conditioning, R_z(ψ), t_L)
    type Candidate = (usize, f64, Matrix3<f64>, Vector3<f64>);
    let mut best: Option<Candidate> = None;
    for &(_, k) in &minima {
        // Golden section on [ψ_k − h, ψ_k + h].
        let (mut a, mut b) = (k as f64 * h - h, k as f64 * h + h);
        let g = 0.5 * (5f64.sqrt() - 1.0);
        let (mut c, mut d) = (b - g * (b - a), a + g * (b - a));
        let (mut fc, mut fd) = (cost(c), cost(d));
        for _ in 0..60 {
            if fc < fd {
                b = d;
                d = c;
                fd = fc;
                c = b - g * (b - a);
                fc = cost(c);
            } else {
                a = c;
                c = d;
                fc = fd;
                d = a + g * (b - a);
                fd = cost(d);
            }
        }
        let psi = 0.5 * (a + b);
        let m = moment(psi);
        let eig = m.symmetric_eigen();
        let mut idx = [0usize, 1, 2];
        idx.sort_by(|&x, &y| eig.eigenvalues[x].total_cmp(&eig.eigenvalues[y]));
        let l2 = eig.eigenvalues[idx[1]].max(0.0);
        let lmax = eig.eigenvalues[idx[2]];
        let kappa = if lmax > 0.0 { (l2 / lmax).sqrt() } else { 0.0 };
        let t0: Vector3<f64> = eig.eigenvectors.column(idx[0]).into();
        let r = rz(psi);
        for t in [t0, -t0] {
            let good = ai
                .iter()
                .zip(&aj)
                .filter(|(a, b)| depths(&r, &t, a, b).is_some_and(|(x, y)| x > 0.0 && y > 0.0))
                .count();
            if best.as_ref().is_none_or(|x| good > x.0) {
                best = Some((good, kappa, r, t));
            }
        }
    }
    let Some((good, kappa, r, t)) = best else {
        unreachable_start()?
    };
    if !(kappa >= MIN_RELATIVE_CONDITIONING) {
        return Err(OrientError::Start {
            reason: format!(
                "the levelled relative orientation of {} and {} is too weak (conditioning \
                 {kappa:.2e} below {MIN_RELATIVE_CONDITIONING:.0e}): the transmitters \
                 (nearly) coincide or the points lie on their baseline",
                names.0, names.1
            ),
        });
    }
    if good * 10 < bi.len() * 9 {
        return Err(OrientError::Start {
            reason: format!(
                "no levelled relative orientation of {} and {} puts the common points in \
                 front of both ({good} of {})",
                names.0,
                names.1,
                bi.len()
            ),
        });
    }
    // p_Tj = L_jᵀ R_z L_i p_Ti + L_jᵀ t_L.
    Ok((lj.transpose() * r * li, lj.transpose() * t))
}

fn unreachable_start<X>() -> Result<X, OrientError> {
    Err(OrientError::Start {
        reason: "no candidate relative orientation".into(),
    })
}

/// Depths `(λ_i, λ_j)` with `λ_j b_j ≈ R λ_i b_i + t` (least squares).
fn depths(
    r: &Matrix3<f64>,
    t: &Vector3<f64>,
    bi: &Vector3<f64>,
    bj: &Vector3<f64>,
) -> Option<(f64, f64)> {
    let a = r * bi;
    // [−a, b_j] (λ_i, λ_j)ᵀ = t
    let m11 = a.dot(&a);
    let m12 = -a.dot(bj);
    let m22 = bj.dot(bj);
    let det = m11 * m22 - m12 * m12;
    if !(det.abs() > 1e-12) {
        return None;
    }
    let r1 = -a.dot(t);
    let r2 = bj.dot(t);
    let li = (m22 * r1 - m12 * r2) / det;
    let lj = (m11 * r2 - m12 * r1) / det;
    Some((li, lj))
}

/// Umeyama's similarity `b ≈ s Q a + c` (`None` for fewer than three points or
/// collinear ones).
fn similarity(a: &[Vector3<f64>], b: &[Vector3<f64>]) -> Option<(Matrix3<f64>, f64, Vector3<f64>)> {
    let n = a.len();
    if n < 3 {
        return None;
    }
    let ca: Vector3<f64> = a.iter().sum::<Vector3<f64>>() / n as f64;
    let cb: Vector3<f64> = b.iter().sum::<Vector3<f64>>() / n as f64;
    let mut cov = Matrix3::zeros();
    let mut va = 0.0;
    for (p, q) in a.iter().zip(b) {
        cov += (q - cb) * (p - ca).transpose();
        va += (p - ca).norm_squared();
    }
    cov /= n as f64;
    va /= n as f64;
    let svd = cov.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let sv = svd.singular_values;
    if !(sv[1] > 1e-9 * sv[0].max(1e-300)) || !(va > 0.0) {
        return None;
    }
    let sgn = if (u.determinant() * vt.determinant()) < 0.0 {
        -1.0
    } else {
        1.0
    };
    let d = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, sgn));
    let q = u * d * vt;
    let s = (sv[0] + sv[1] + sgn * sv[2]) / va;
    let c = cb - q * ca * s;
    Some((q, s, c))
}

/// The start (module docs of [`orient`](super)).
pub(crate) fn start(net: &Net<'_>, sigma: Option<f64>) -> Result<St, OrientError> {
    let m = net.models.len();
    let np = net.pt_ids.len();
    let obs = observations(net);
    // Bearings per transmitter and point.
    let mut bear: Vec<Vec<Option<Vector3<f64>>>> = vec![vec![None; np]; m];
    for (k, list) in obs.iter().enumerate() {
        for (j, angles) in list {
            bear[*j][k] = bearing(net, *j, angles);
        }
    }
    // The pair with the most common bearings (the datum transmitter's pairs first).
    let mut best: Option<(usize, usize, usize)> = None;
    for i in 0..m {
        for j in i + 1..m {
            let n = (0..np)
                .filter(|&k| bear[i][k].is_some() && bear[j][k].is_some())
                .count();
            if best.is_none_or(|b| n > b.2) {
                best = Some((i, j, n));
            }
        }
    }
    let Some((i, j, n)) = best else {
        return Err(OrientError::TooFewTransmitters { got: m });
    };
    if n < MIN_COMMON_POINTS {
        return Err(OrientError::Start {
            reason: format!(
                "no two transmitters see {MIN_COMMON_POINTS} common points with two fans each \
                 (the best pair, {} and {}, sees {n})",
                net.tx_ids[i], net.tx_ids[j]
            ),
        });
    }
    let common: Vec<usize> = (0..np)
        .filter(|&k| bear[i][k].is_some() && bear[j][k].is_some())
        .collect();
    let bi: Vec<Vector3<f64>> = common.iter().filter_map(|&k| bear[i][k]).collect();
    let bj: Vec<Vector3<f64>> = common.iter().filter_map(|&k| bear[j][k]).collect();
    let names = (net.tx_ids[i], net.tx_ids[j]);
    // With tilt sensors on both: the relative orientation with gravity (3 unknowns),
    // the eight-point algorithm where that fails; without: the eight-point algorithm.
    let up = |k: usize| net.tilt[k].as_ref().map(|tw| tw.r_ts.transpose() * tw.up);
    let (r, t) = match (up(i), up(j)) {
        (Some(vi), Some(vj)) => relative_levelled(&bi, &bj, &vi, &vj, names)
            .or_else(|e| relative(&bi, &bj, names).map_err(|_| e))?,
        _ => relative(&bi, &bj, names)?,
    };
    let mut st = St {
        r: vec![Matrix3::identity(); m],
        t: vec![Vector3::zeros(); m],
        p: vec![Vector3::zeros(); np],
        probe: Vec::new(),
    };
    st.r[j] = r;
    st.t[j] = t;
    let mut oriented = vec![false; m];
    oriented[i] = true;
    oriented[j] = true;
    let mut located = vec![false; np];
    let popt = PositioningOptions {
        scan_angle_sigma: sigma,
        ..PositioningOptions::default()
    };
    let locate_new = |st: &mut St, oriented: &[bool], located: &mut [bool]| {
        for k in 0..np {
            if located[k] {
                continue;
            }
            let sightings: Vec<Sighting<'_, &[Option<f64>]>> = obs[k]
                .iter()
                .filter(|(tx, _)| oriented[*tx])
                .map(|(tx, a)| Sighting {
                    transmitter: net.models[*tx],
                    pose: pose_of(st, *tx),
                    angles: a.as_slice(),
                    pose_covariance: None,
                })
                .collect();
            if sightings.len() < 2 {
                continue;
            }
            if let Ok(rep) = locate(&sightings, &popt) {
                st.p[k] = *rep.position.coords();
                located[k] = true;
            }
        }
    };
    locate_new(&mut st, &oriented, &mut located);
    let mut scaled = false;
    let rescale = |st: &mut St, located: &[bool]| -> bool {
        let mut ratios: Vec<f64> = net
            .bars
            .iter()
            .filter(|b| located[b.a] && located[b.b])
            .map(|b| b.length / (st.p[b.a] - st.p[b.b]).norm())
            .filter(|r| r.is_finite() && *r > 0.0)
            .collect();
        // A probe's receivers are bars of known length too.
        for pr in &net.probes {
            for (x, (&ka, oa)) in pr.points.iter().zip(&pr.offsets).enumerate() {
                for (&kb, ob) in pr.points.iter().zip(&pr.offsets).skip(x + 1) {
                    if located[ka] && located[kb] {
                        let r = (oa - ob).norm() / (st.p[ka] - st.p[kb]).norm();
                        if r.is_finite() && r > 0.0 {
                            ratios.push(r);
                        }
                    }
                }
            }
        }
        if ratios.is_empty() {
            return false;
        }
        ratios.sort_by(f64::total_cmp);
        let s = ratios[ratios.len() / 2];
        st.transform(&Matrix3::identity(), s, &Vector3::zeros());
        true
    };
    let control_similarity = |st: &St, located: &[bool]| {
        let mut a = Vec::new();
        let mut b = Vec::new();
        for (k, _) in located.iter().enumerate().filter(|x| *x.1) {
            let mut pos = [None; 3];
            for c in net.ctrl.iter().filter(|c| c.pt == k) {
                pos[c.axis] = Some(c.value);
            }
            if let [Some(x), Some(y), Some(z)] = pos {
                a.push(st.p[k]);
                b.push(Vector3::new(x, y, z));
            }
        }
        similarity(&a, &b)
    };
    if rescale(&mut st, &located) {
        scaled = true;
    } else if let Some((q, s, c)) = control_similarity(&st, &located) {
        st.transform(&q, s, &c);
        scaled = true;
    }
    // Resection outward.
    let ropt_for = |tx: usize| ResectionOptions {
        scan_angle_sigma: sigma.unwrap_or(net.models[tx].scan_angle_sigma()),
        ..ResectionOptions::default()
    };
    loop {
        let next = (0..m)
            .filter(|&tx| !oriented[tx])
            .map(|tx| {
                let n = obs
                    .iter()
                    .enumerate()
                    .filter(|(k, l)| located[*k] && l.iter().any(|(t, _)| *t == tx))
                    .count();
                (tx, n)
            })
            .max_by_key(|x| x.1);
        let Some((tx, _)) = next else { break };
        let mut targets = Vec::new();
        let mut o = Vec::new();
        for (k, l) in obs.iter().enumerate() {
            if !located[k] {
                continue;
            }
            if let Some((_, a)) = l.iter().find(|(t, _)| *t == tx) {
                o.push(Observation {
                    target: targets.len(),
                    angles: a.clone(),
                });
                targets.push(Target {
                    id: net.pt_ids[k].to_string(),
                    position: Point::from_nalgebra(st.p[k]),
                });
            }
        }
        let rep = resect(net.models[tx], &targets, &o, &ropt_for(tx)).map_err(|e| {
            OrientError::Start {
                reason: format!(
                    "transmitter {} cannot be resected from the {} points located so far: {e}",
                    net.tx_ids[tx],
                    targets.len()
                ),
            }
        })?;
        st.r[tx] = *rep.pose.rotation.matrix();
        st.t[tx] = rep.pose.translation;
        oriented[tx] = true;
        locate_new(&mut st, &oriented, &mut located);
        if !scaled {
            if rescale(&mut st, &located) {
                scaled = true;
            } else if let Some((q, s, c)) = control_similarity(&st, &located) {
                st.transform(&q, s, &c);
                scaled = true;
            }
        }
    }
    if let Some(k) = (0..np).find(|&k| !located[k] && net.probe_of[k].is_none()) {
        // A point fixed by control alone starts at its control position.
        let mut pos = [None; 3];
        for c in net.ctrl.iter().filter(|c| c.pt == k) {
            pos[c.axis] = Some(c.value);
        }
        if !(net.datum == DatumIx::Control && pos.iter().all(Option::is_some)) {
            return Err(OrientError::PointUndetermined {
                point: net.pt_ids[k].to_string(),
                reason: "it cannot be intersected from the oriented transmitters (seen by \
                         fewer than two, or along their baseline)"
                    .into(),
            });
        }
    }
    if !scaled {
        return Err(OrientError::Datum {
            reason: "no scale bar joins two located points and no three control points \
                     with all coordinates were located: nothing gives the scale"
                .into(),
        });
    }
    // The datum.
    match net.datum {
        DatumIx::Control => {
            let (q, s, c) =
                control_similarity(&st, &located).ok_or_else(|| OrientError::Start {
                    reason: "the control datum's start needs three located control points with \
                         all three coordinates, not collinear"
                        .into(),
                })?;
            st.transform(&q, s, &c);
            for c in net.ctrl.iter().filter(|c| !located[c.pt]) {
                st.p[c.pt][c.axis] = c.value;
            }
        }
        DatumIx::Transmitter(d) => {
            let (q, c) = (st.r[d], st.t[d]);
            st.transform(&q, 1.0, &c);
            st.r[d] = Matrix3::identity();
            st.t[d] = Vector3::zeros();
            level(net, &mut st);
        }
        DatumIx::Free => {
            level(net, &mut st);
        }
    }
    fit_probes(net, &mut st, &located)?;
    Ok(st)
}

/// Kabsch: the rotation and translation `b ≈ Q a + c` (no scale; `None` for fewer
/// than three points or collinear ones).
pub(crate) fn rigid(
    a: &[Vector3<f64>],
    b: &[Vector3<f64>],
) -> Option<(Matrix3<f64>, Vector3<f64>)> {
    let (q, _, _) = similarity(a, b)?;
    let n = a.len() as f64;
    let ca: Vector3<f64> = a.iter().sum::<Vector3<f64>>() / n;
    let cb: Vector3<f64> = b.iter().sum::<Vector3<f64>>() / n;
    Some((q, cb - q * ca))
}

/// Each probe's pose from its located receivers fitted rigidly to its offsets; its
/// points then put on the rigid body.
pub(crate) fn fit_probes(net: &Net<'_>, st: &mut St, located: &[bool]) -> Result<(), OrientError> {
    st.probe.clear();
    for (i, pr) in net.probes.iter().enumerate() {
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for (&k, o) in pr.points.iter().zip(&pr.offsets) {
            if located[k] {
                a.push(*o);
                b.push(st.p[k]);
            }
        }
        let pose = rigid(&a, &b).ok_or_else(|| OrientError::PointUndetermined {
            point: net.pt_ids[pr.points[0]].to_string(),
            reason: format!(
                "{} receivers of its probe ({}) could be intersected, not on a line (at \
                 least three needed for the start)",
                a.len(),
                i + 1
            ),
        })?;
        st.probe.push(pose);
    }
    st.place_probes(net);
    Ok(())
}

/// With tilt sensors: rotates the working frame (a transmitter's) so that z is up (the
/// mean vertical the tilt readings give) and x the horizontal direction of the working
/// frame's x axis.
fn level(net: &Net<'_>, st: &mut St) {
    if !net.has_tilt {
        return;
    }
    let mut v = Vector3::zeros();
    for (j, tw) in net.tilt.iter().enumerate() {
        if let Some(tw) = tw {
            let ut = tw.r_ts.transpose() * tw.up;
            v += st.r[j].transpose() * ut;
        }
    }
    let n = v.norm();
    if !(n > 0.0) {
        return;
    }
    let z = v / n;
    let ex = Vector3::x();
    let x0 = ex - z * z.dot(&ex);
    let x = if x0.norm() > 1e-6 {
        x0.normalize()
    } else {
        super::adjust::orthonormal_pair(&z).0
    };
    let y = z.cross(&x);
    let q = Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
    let origin = Vector3::zeros();
    st.transform(&q, 1.0, &origin);
}
