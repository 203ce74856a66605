//! The distributions the model tests need: the standard normal and the χ², each with
//! its upper tail and its quantile, accurate to about 1e-12 relative (checked against
//! tabulated values in the tests).
//!
//! - `Φ(x) = ½ erfc(−x / √2)`; `erfc` by its continued fraction / series
//!   (W. J. Cody's rational approximations are not needed at this accuracy);
//! - `P(χ²_ν ≥ x) = Q(ν/2, x/2)`, the regularised upper incomplete gamma function, by
//!   its series for `x < a + 1` and its Lentz continued fraction otherwise (Numerical
//!   Recipes §6.2);
//! - quantiles by safeguarded Newton iteration on the tail (bisection where Newton
//!   leaves the bracket), from Acklam's rational start for the normal and the
//!   Wilson–Hilferty start for the χ².
//!
//! Every function is total: a probability outside `(0, 1)` or a non-positive degree of
//! freedom gives NaN, which callers check once where the argument comes from a user
//! (a significance level).

use std::f64::consts::{FRAC_1_SQRT_2, PI};

/// `ln Γ(x)` for `x > 0` (Lanczos, g = 7, n = 9; relative error below 1e-14).
pub fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection: Γ(x) Γ(1 − x) = π / sin(πx).
        return (PI / (PI * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = C[0];
    let t = x + G + 0.5;
    for (i, c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// The regularised lower and upper incomplete gamma functions `(P(a, x), Q(a, x))`,
/// `P + Q = 1`, each computed directly where it is the small one (no cancellation).
fn incomplete_gamma(a: f64, x: f64) -> (f64, f64) {
    if !(a > 0.0) || x.is_nan() {
        return (f64::NAN, f64::NAN);
    }
    if x <= 0.0 {
        return (0.0, 1.0);
    }
    if x == f64::INFINITY {
        return (1.0, 0.0);
    }
    let ln_front = a * x.ln() - x - ln_gamma(a);
    if x < a + 1.0 {
        // Series: P = e^{−x} x^a / Γ(a + 1) Σ x^n / ((a+1)…(a+n)).
        let mut sum = 1.0 / a;
        let mut term = sum;
        let mut ap = a;
        for _ in 0..10_000 {
            ap += 1.0;
            term *= x / ap;
            sum += term;
            if term.abs() < sum.abs() * 1e-17 {
                break;
            }
        }
        let p = (ln_front.exp() * sum).min(1.0);
        (p, 1.0 - p)
    } else {
        // Continued fraction for Q (modified Lentz).
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..10_000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let delta = d * c;
            h *= delta;
            if (delta - 1.0).abs() < 1e-16 {
                break;
            }
        }
        let q = (ln_front.exp() * h).min(1.0);
        (1.0 - q, q)
    }
}

/// `erfc(x)`, the complementary error function, to about 1e-15 relative.
pub fn erfc(x: f64) -> f64 {
    if x.is_nan() {
        return f64::NAN;
    }
    if x < 0.0 {
        return 2.0 - erfc(-x);
    }
    // erfc(x) = Q(1/2, x²) for x ≥ 0.
    incomplete_gamma(0.5, x * x).1
}

/// The standard normal distribution function `Φ(x) = P(Z ≤ x)`.
pub fn normal_cdf(x: f64) -> f64 {
    0.5 * erfc(-x * FRAC_1_SQRT_2)
}

/// The upper tail `P(Z ≥ x) = 1 − Φ(x)`, accurate where it is tiny.
pub fn normal_sf(x: f64) -> f64 {
    0.5 * erfc(x * FRAC_1_SQRT_2)
}

/// The standard normal quantile `z` with `Φ(z) = p`, `p ∈ (0, 1)` (NaN outside).
pub fn normal_quantile(p: f64) -> f64 {
    if !(p > 0.0 && p < 1.0) {
        return f64::NAN;
    }
    // Acklam's rational approximation (relative error 1.15e-9) ...
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    let lo = 0.02425;
    let x = if p < lo {
        let q = (-2.0 * p.ln()).sqrt();
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    } else if p <= 1.0 - lo {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        let q = (-2.0 * (1.0 - p).ln()).sqrt();
        -(((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    // ... then one Halley step on the exact Φ brings it to round-off.
    let e = if x < 0.0 {
        normal_cdf(x) - p
    } else {
        (1.0 - p) - normal_sf(x)
    };
    let u = e * (2.0 * PI).sqrt() * (x * x / 2.0).exp();
    x - u / (1.0 + x * u / 2.0)
}

/// The χ² distribution's upper tail `P(χ²_ν ≥ x)`: the p-value of a model test whose
/// weighted residual sum is `x` with redundancy `ν` (NaN for `ν ≤ 0`).
pub fn chi2_sf(x: f64, dof: f64) -> f64 {
    incomplete_gamma(dof / 2.0, x / 2.0).1
}

/// The χ² distribution function `P(χ²_ν ≤ x)`.
pub fn chi2_cdf(x: f64, dof: f64) -> f64 {
    incomplete_gamma(dof / 2.0, x / 2.0).0
}

/// The χ² quantile: the `x` with `P(χ²_ν ≥ x) = upper` (the critical value of a model
/// test at significance `upper`), `upper ∈ (0, 1)`, `ν > 0` (NaN otherwise).
pub fn chi2_upper_quantile(upper: f64, dof: f64) -> f64 {
    if !(upper > 0.0 && upper < 1.0 && dof > 0.0 && dof.is_finite()) {
        return f64::NAN;
    }
    // Wilson–Hilferty start.
    let z = normal_quantile(1.0 - upper);
    let h = 2.0 / (9.0 * dof);
    let mut x = (dof * (1.0 - h + z * h.sqrt()).powi(3)).max(1e-8);
    // Bracket and safeguarded Newton on f(x) = sf(x) − upper (decreasing in x).
    let (mut lo, mut hi) = (0.0f64, f64::INFINITY);
    for _ in 0..200 {
        let f = chi2_sf(x, dof) - upper;
        if f > 0.0 {
            lo = x;
        } else {
            hi = x;
        }
        // density of χ²_ν at x
        let k = dof / 2.0;
        let ln_pdf = (k - 1.0) * x.ln() - x / 2.0 - k * 2f64.ln() - ln_gamma(k);
        let pdf = ln_pdf.exp();
        let mut next = x + f / pdf;
        if !(next > lo && next < hi && next.is_finite()) {
            next = if hi.is_finite() {
                0.5 * (lo + hi)
            } else {
                2.0 * x.max(1.0)
            };
        }
        if (next - x).abs() <= 1e-14 * x.abs().max(1e-300) {
            return next;
        }
        x = next;
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, rel: f64) -> bool {
        (a - b).abs() <= rel * b.abs()
    }

    #[test]
    fn normal_against_tables() {
        // scipy.stats.norm (cdf, sf, ppf).
        assert!(close(normal_cdf(1.0), 0.841_344_746_068_542_9, 1e-13));
        assert!(close(normal_sf(3.0), 1.349_898_031_630_094_6e-3, 1e-12));
        assert!(close(normal_sf(10.0), 7.619_853_024_160_527e-24, 1e-10));
        assert!(close(normal_quantile(0.975), 1.959_963_984_540_054, 1e-13));
        assert!(close(
            normal_quantile(1.0 - 0.0005),
            3.290_526_731_491_926,
            1e-12
        ));
        assert!(close(normal_quantile(1e-10), -6.361_340_902_404_056, 1e-11));
        assert!(normal_quantile(0.0).is_nan() && normal_quantile(1.5).is_nan());
        for p in [1e-12, 1e-5, 0.01, 0.3, 0.5, 0.77, 0.999] {
            assert!(close(normal_cdf(normal_quantile(p)), p, 1e-12), "{p}");
        }
    }

    #[test]
    fn chi2_against_tables() {
        // Critical values of χ² (scipy.stats.chi2.isf, SciPy 1.x).
        let cases = [
            (0.05, 1.0, 3.841_458_820_694_124),
            (0.001, 1.0, 10.827_566_170_662_733),
            (0.05, 2.0, 5.991_464_547_107_979),
            (0.001, 2.0, 13.815_510_557_964_274),
            (0.001, 14.0, 36.123_273_680_398_29),
            (0.001, 25.0, 52.619_655_776_172_83),
            (0.01, 100.0, 135.806_723_171_026_76),
            (0.5, 7.0, 6.345_811_195_521_515),
        ];
        for (upper, dof, x) in cases {
            let q = chi2_upper_quantile(upper, dof);
            assert!(close(q, x, 1e-10), "χ²({dof}) at {upper}: {q} vs {x}");
            assert!(close(chi2_sf(x, dof), upper, 1e-10));
            assert!(close(chi2_cdf(x, dof) + chi2_sf(x, dof), 1.0, 1e-15));
        }
        // ν = 2: the tail is exp(−x/2) exactly.
        for x in [0.1, 1.0, 10.0, 100.0, 700.0] {
            assert!(close(chi2_sf(x, 2.0), (-x / 2.0f64).exp(), 1e-12), "{x}");
        }
        assert!(chi2_sf(1.0, 0.0).is_nan() && chi2_upper_quantile(0.0, 3.0).is_nan());
        assert_eq!(chi2_sf(0.0, 3.0), 1.0);
        assert_eq!(chi2_sf(f64::INFINITY, 3.0), 0.0);
    }
}
