//! Data snooping and internal reliability of a resection (see the parent module's
//! docs, "Model test, data snooping and reliability"): per-target 2×2 blocks of
//! `W Q_v W`, computed from `N⁻¹ = (JᵀWJ)⁻¹` without any n×n matrix.

use super::{Obs, TargetTerms};
use crate::quality::item_critical;
use crate::sensors::ARCSEC;
use nalgebra::{Matrix6, SMatrix, SVector};
use std::fmt;

/// An item below this fraction of its own weight in `W Q_v W` (a redundancy number
/// below 1e-10) is not checked by the fit: it is no candidate (its test statistic
/// would be rounding noise), and its minimal detectable bias is infinite.
const UNTESTABLE: f64 = 1e-10;

/// A gross error found by data snooping in a resection (parent module docs): one scan
/// angle (`fan: Some(m)`), or a whole target — all its observed angles, as when the
/// receiver moved off its nest or the target's position is wrong (`fan: None`).
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct GrossError {
    /// Index of the target in the slice given to [`resect`](super::resect).
    pub target: usize,
    /// The target's id.
    pub id: String,
    /// The fan (0-based) for a single scan angle; `None` for the whole target.
    pub fan: Option<usize>,
    /// The test statistic `T = (CᵀWv)ᵀ (CᵀW Q_v W C)⁻¹ (CᵀWv)`, χ² with
    /// [`dof`](Self::dof) degrees of freedom when the item is sound (for a single scan
    /// angle `T = w²`, Baarda's w-test statistic squared).
    pub statistic: f64,
    /// Degrees of freedom `q` of the statistic: 1 for a scan angle, the number of the
    /// target's observed angles for a whole target.
    pub dof: usize,
    /// The Šidák critical value the statistic is compared with,
    /// [`item_critical`](crate::quality::item_critical)`(α, m, q)` for the `m`
    /// candidates of that search.
    pub critical: f64,
    /// The estimated error `∇̂ = (CᵀW Q_v W C)⁻¹ CᵀWv` of the scan angles of fans 1
    /// and 2, radians, in the sense `θ_observed − θ_true` (`None` for a fan not in the
    /// item); every fan's in [`biases`](Self::biases).
    pub bias: [Option<f64>; 2],
    /// The estimated error of every fan's scan angle, in fan order (as
    /// [`bias`](Self::bias), for transmitters of any number of fans; `None` past the
    /// last fan).
    pub biases: Vec<Option<f64>>,
    /// The scale guard `s = min(σ̂₀²(−i), ŝ²(−i))`: two estimates of the variance
    /// factor with the item removed — `σ̂₀²(−i) = (Ω − T) / (r − q)` (exact for the
    /// linearised fit; efficient, but inflated by any other gross error) and the
    /// robust `ŝ²(−i) = (1.4826 · median_j |w_j(−i)|)²` over the other targets'
    /// angles (unmoved by a few gross errors, but noisy). Both are ≈ 1 when the
    /// declared σ hold once the item is gone; both are large when the declared σ are
    /// too small, and then no single item is to blame. The item is significant only
    /// when `T > critical · max(1, s)` (module docs, "Scale guard").
    pub scale: f64,
    /// Whether the item was removed and the pose re-estimated without it.
    pub removed: bool,
}

impl GrossError {
    /// `statistic / critical`: the search names the candidate with the largest ratio.
    pub fn ratio(&self) -> f64 {
        self.statistic / self.critical
    }

    /// Whether the statistic exceeds its critical value times the scale guard,
    /// `T > critical · max(1, ŝ²)` ([`scale`](Self::scale)).
    pub fn is_significant(&self) -> bool {
        self.statistic > self.critical * self.scale.max(1.0)
    }

    /// `w = ∇̂ √(cᵀW Q_v W c)`, Baarda's standardised w-test statistic (standard
    /// normal when the angle is sound), for a single scan angle; `None` for a target.
    pub fn w(&self) -> Option<f64> {
        let m = self.fan?;
        let b = self.biases.get(m).copied().flatten()?;
        Some(self.statistic.sqrt().copysign(b))
    }
}

impl fmt::Display for GrossError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let cmp = if self.is_significant() { ">" } else { "≤" };
        match self.fan {
            Some(m) => write!(
                f,
                "scan angle of fan {} on target {} (no. {}): w = {:.2} (w² = {:.1} {cmp} {:.1}), estimated error {:.2}″",
                m + 1,
                self.id,
                self.target + 1,
                self.w().unwrap_or(f64::NAN),
                self.statistic,
                self.critical,
                self.biases.get(m).copied().flatten().unwrap_or(f64::NAN) / ARCSEC
            )?,
            None => {
                write!(
                    f,
                    "target {} (no. {}), {} scan angle{}: T = {:.1} {cmp} {:.1} (χ² with {} dof), estimated error",
                    self.id,
                    self.target + 1,
                    self.dof,
                    if self.dof == 1 { "" } else { "s" },
                    self.statistic,
                    self.critical,
                    self.dof
                )?;
                let mut sep = " ";
                for (m, b) in self.biases.iter().enumerate() {
                    if let Some(b) = b {
                        write!(f, "{sep}{:.2}″ (fan {})", b / ARCSEC, m + 1)?;
                        sep = ", ";
                    }
                }
            }
        }
        if self.scale > 1.0 {
            write!(
                f,
                " (critical value × {:.2}, the variance factor without the item)",
                self.scale
            )?;
        }
        if self.removed {
            write!(f, ", removed")
        } else {
            write!(f, ", not removed")
        }
    }
}

/// One target's blocks at the solution: `g = W_k r_k` (the target's part of `Wv`),
/// `A = W_k − W_k H W_k` (its block of `W Q_v W`, `H = J_k N⁻¹ J_kᵀ`) and
/// `HW = H W_k` (so that the redundancy numbers are `1 − (HW)_mm`).
#[derive(Debug, Clone, Copy)]
pub(super) struct Blocks<const F: usize> {
    pub g: SVector<f64, F>,
    pub a: SMatrix<f64, F, F>,
    pub hw: SMatrix<f64, F, F>,
}

/// The blocks of one target (zero rows and columns for a fan not seen).
#[inline]
pub(super) fn blocks<const F: usize>(tt: &TargetTerms<F>, n_inv: &Matrix6<f64>) -> Blocks<F> {
    blocks_and_gain(tt, n_inv).0
}

/// [`blocks`] and `K = N⁻¹ J_kᵀ` (6×F, row-major), from which `H = J_k K` is formed
/// and the target's sensitivity `−K W_k G_k R` follows. Fixed-size loops (inlined;
/// the generic products do not inline for these shapes).
#[inline]
pub(super) fn blocks_and_gain<const F: usize>(
    tt: &TargetTerms<F>,
    n_inv: &Matrix6<f64>,
) -> (Blocks<F>, [[f64; F]; 6]) {
    let mut k = [[0.0f64; F]; 6];
    for i in 0..6 {
        for m in 0..F {
            let mut s = 0.0;
            for l in 0..6 {
                s += n_inv[(i, l)] * tt.j[(m, l)];
            }
            k[i][m] = s;
        }
    }
    // H = J K (symmetric: the upper triangle, mirrored).
    let mut h = SMatrix::<f64, F, F>::zeros();
    for m in 0..F {
        for q in m..F {
            let mut s = 0.0;
            for l in 0..6 {
                s += tt.j[(m, l)] * k[l][q];
            }
            h[(m, q)] = s;
            h[(q, m)] = s;
        }
    }
    let hw = h * tt.w;
    let a = tt.w - tt.w * hw;
    (
        Blocks {
            g: tt.w * tt.r,
            a: (a + a.transpose()) * 0.5,
            hw,
        },
        k,
    )
}

/// Whether the angle of fan `m` of a target with blocks `b` and weight `w` is checked
/// by the fit (its redundancy number is above [`UNTESTABLE`]).
#[inline]
pub(super) fn testable<const F: usize>(b: &Blocks<F>, tt: &TargetTerms<F>, m: usize) -> bool {
    b.a[(m, m)] > UNTESTABLE * tt.w[(m, m)]
}

/// The seen and testable fans of a target, and their number.
fn testable_fans<const F: usize>(
    o: &Obs<F>,
    b: &Blocks<F>,
    tt: &TargetTerms<F>,
) -> ([bool; F], usize) {
    let mut ok = [false; F];
    let mut k = 0;
    for f in 0..F {
        ok[f] = o.seen[f] && testable(b, tt, f);
        k += usize::from(ok[f]);
    }
    (ok, k)
}

/// The candidates one target adds to a search ([`count_candidates`]).
#[inline]
pub(super) fn target_candidates<const F: usize>(
    o: &Obs<F>,
    b: &Blocks<F>,
    tt: &TargetTerms<F>,
) -> usize {
    let (_, k) = testable_fans(o, b, tt);
    k + usize::from(k >= 2)
}

/// The number of candidates of a search from the targets' blocks: every testable
/// scan angle, and every target with two or more testable angles (a target with one
/// angle is the same item as that angle).
pub(super) fn count_candidates<const F: usize>(
    obs: &[Obs<F>],
    terms: &[TargetTerms<F>],
    blocks: &[Blocks<F>],
) -> usize {
    obs.iter()
        .zip(terms)
        .zip(blocks)
        .map(|((o, tt), b)| target_candidates(o, b, tt))
        .sum()
}

/// The robust part of the scale guard, `ŝ²(−i) = (1.4826 · median_j |w_j(−i)|)²`: the w-statistics of every
/// testable angle of the other targets after removing the candidate `i` (target at
/// `pos`, estimated errors `bias`), by the exact deletion update of the linearised
/// fit, `v(−i) = v − Q_v W C ∇̂ = v − C ∇̂ + J N⁻¹ JᵀW C ∇̂` (the `(W Q_v W)_jj` are
/// kept). With the candidate gone a single gross error no longer spreads into the
/// others' residuals, and the median ignores a few more; what is left is the spread
/// of the w's, 1 when the declared σ hold. 1 when there are too few angles.
fn robust_scale<const F: usize>(
    obs: &[Obs<F>],
    terms: &[TargetTerms<F>],
    blocks: &[Blocks<F>],
    n_inv: &Matrix6<f64>,
    pos: usize,
    bias: &[Option<f64>; F],
) -> f64 {
    let tk = &terms[pos];
    let nabla = SVector::<f64, F>::from_fn(|i, _| bias[i].unwrap_or(0.0));
    let shift = n_inv * (tk.j.transpose() * (tk.w * nabla));
    let mut abs_w = Vec::with_capacity(F * obs.len());
    for (j, ((o, tt), b)) in obs.iter().zip(terms).zip(blocks).enumerate() {
        if j == pos {
            continue;
        }
        let g = tt.w * (tt.r + tt.j * shift);
        for f in 0..F {
            if o.seen[f] && testable(b, tt, f) {
                abs_w.push(g[f].abs() / b.a[(f, f)].sqrt());
            }
        }
    }
    if abs_w.len() < 7 {
        return 1.0;
    }
    let mid = abs_w.len() / 2;
    let (_, median, _) = abs_w.select_nth_unstable_by(mid, f64::total_cmp);
    (1.4826 * *median).powi(2)
}

/// A candidate of the search: its target's position in obs, the fan (`None`: the
/// whole target), `T`, its degrees of freedom and `∇̂`.
#[derive(Debug, Clone, Copy)]
struct Candidate<const F: usize> {
    pos: usize,
    fan: Option<usize>,
    t: f64,
    q: usize,
    bias: [Option<f64>; F],
}

/// The candidate with the largest `T / critical` among every scan angle and every
/// target with two or more testable angles: `(its position in obs, the item)`
/// (`removed: false`), or `None` when nothing is testable.
pub(super) fn worst_item<const F: usize>(
    obs: &[Obs<F>],
    terms: &[TargetTerms<F>],
    n_inv: &Matrix6<f64>,
    significance: f64,
    ids: impl Fn(usize) -> String,
) -> Option<(usize, GrossError)> {
    let blocks: Vec<Blocks<F>> = terms.iter().map(|tt| blocks(tt, n_inv)).collect();
    let m = count_candidates(obs, terms, &blocks);
    if m == 0 {
        return None;
    }
    // crit[q − 1] for q = 1 … F degrees of freedom.
    let mut crit = [f64::NAN; F];
    for (q, c) in crit.iter_mut().enumerate() {
        *c = item_critical(significance, m, q + 1);
    }
    let mut best: Option<Candidate<F>> = None;
    let mut consider = |cand: Candidate<F>| {
        let ratio = cand.t / crit[cand.q - 1];
        if ratio.is_finite() && best.is_none_or(|b| ratio > b.t / crit[b.q - 1]) {
            best = Some(cand);
        }
    };
    for (pos, ((o, tt), b)) in obs.iter().zip(terms).zip(&blocks).enumerate() {
        let (ok, k) = testable_fans(o, b, tt);
        for f in 0..F {
            if ok[f] {
                let a = b.a[(f, f)];
                let t = b.g[f] * b.g[f] / a;
                let mut bias = [None; F];
                bias[f] = Some(b.g[f] / a);
                consider(Candidate {
                    pos,
                    fan: Some(f),
                    t,
                    q: 1,
                    bias,
                });
            }
        }
        if k >= 2 {
            // The block of the testable fans, the unit diagonal elsewhere.
            let mut a = b.a;
            let mut g = b.g;
            for f in 0..F {
                if !ok[f] {
                    a.row_mut(f).fill(0.0);
                    a.column_mut(f).fill(0.0);
                    a[(f, f)] = 1.0;
                    g[f] = 0.0;
                }
            }
            if let Some(ai) = a.try_inverse() {
                let nabla = ai * g;
                let t = g.dot(&nabla);
                if t >= 0.0 {
                    let mut bias = [None; F];
                    for f in 0..F {
                        if ok[f] {
                            bias[f] = Some(nabla[f]);
                        }
                    }
                    consider(Candidate {
                        pos,
                        fan: None,
                        t,
                        q: k,
                        bias,
                    });
                }
            }
        }
    }
    let Candidate {
        pos,
        fan,
        t,
        q,
        bias,
    } = best?;
    let (omega, n) = super::weighted_sum(obs, terms);
    let left = n.saturating_sub(6 + q);
    let loo = if left > 0 {
        (omega - t).max(0.0) / left as f64
    } else {
        1.0
    };
    let scale = loo.min(robust_scale(obs, terms, &blocks, n_inv, pos, &bias));
    let biases: Vec<Option<f64>> = bias.to_vec();
    Some((
        pos,
        GrossError {
            target: obs[pos].target,
            id: ids(obs[pos].target),
            fan,
            statistic: t,
            dof: q,
            critical: crit[q - 1],
            bias: [bias[0], bias.get(1).copied().flatten()],
            biases,
            scale,
            removed: false,
        },
    ))
}
