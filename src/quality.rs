//! Model tests and gross errors: whether the data fit the model, and which item does
//! not — the surveyor's standard (Baarda 1968; Teunissen, *Testing Theory*, 2000).
//!
//! Every estimator of the crate (resection, calibration, …) is a weighted least-squares
//! fit of `n` observations with `u` unknowns. At its solution:
//!
//! - **The global model test.** `Ω = vᵀ W v` (the weighted residual sum, `W` the
//!   inverse of the declared observation covariance) is χ² with `r = n − u` degrees of
//!   freedom (the redundancy) when the model and the declared noise hold. The test at
//!   significance α rejects when `Ω > χ²_{r, 1−α}`; the p-value is `P(χ²_r ≥ Ω)`.
//!   `σ̂₀² = Ω / r` is the a-posteriori variance factor: the a-posteriori covariance is
//!   `σ̂₀²` times the a-priori one. See [`ModelTest`].
//! - **Data snooping (detection, identification, adaptation).** When the global test
//!   fails, each candidate gross error (one observation, or a group such as the two
//!   scan angles of a target or the two axes of a tilt reading, spanned by the columns
//!   of `C`) is tested by
//!   `T = (Cᵀ W v)ᵀ (Cᵀ W Q_v W C)⁻¹ (Cᵀ W v)`, `Q_v = W⁻¹ − J (Jᵀ W J)⁻¹ Jᵀ`, χ² with
//!   `q = rank C` degrees of freedom under the null (for `q = 1`, `w = ±√T` is Baarda's
//!   w-test statistic, standard normal). The largest statistic, if above its critical
//!   value, names the gross error; the estimate is recomputed without it and the
//!   global test repeated, one item at a time. The per-item significance is
//!   `α₀ = 1 − (1 − α)^{1/m}` for `m` candidates (Šidák), so the whole search keeps
//!   the stated α ([`item_critical`]).
//! - **Internal reliability.** The minimal detectable bias of an item with redundancy
//!   number `r_i = (Q_v W)_ii` is `∇_i = σ_i δ₀ / √r_i`, `δ₀ = z_{1−α₀/2} + z_{γ}`,
//!   `γ` the power (default 80 %): the smallest gross error the test finds with
//!   probability γ ([`minimal_detectable_bias`]).

use crate::stats::{chi2_sf, chi2_upper_quantile, normal_quantile};
use serde::{Deserialize, Serialize};
use std::fmt;

/// The default significance of the model tests: 0.1 %.
pub const DEFAULT_SIGNIFICANCE: f64 = 1e-3;

/// The default power for minimal detectable biases: 80 % (Baarda's B-method).
pub const DEFAULT_POWER: f64 = 0.8;

/// JSON has no NaN or ∞: serde_json writes them as `null`; read back as NaN (the
/// critical value of a test with no redundancy is then NaN rather than ∞, and its
/// `passed` is kept as written).
fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// The global model test of a weighted least-squares fit (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct ModelTest {
    /// `Ω = vᵀ W v`, the weighted residual sum under the declared (a-priori) noise.
    #[serde(deserialize_with = "nan_if_null")]
    pub weighted_sum: f64,
    /// `r = n − u`, the redundancy (degrees of freedom of `Ω`).
    pub redundancy: usize,
    /// `σ̂₀² = Ω / r`, the a-posteriori variance factor (1 when the declared noise is
    /// right); NaN when `r = 0`.
    #[serde(deserialize_with = "nan_if_null")]
    pub variance_factor: f64,
    /// `P(χ²_r ≥ Ω)`; 1 when `r = 0` (nothing to test).
    #[serde(deserialize_with = "nan_if_null")]
    pub p_value: f64,
    /// The significance α the test was made at.
    pub significance: f64,
    /// The critical value `χ²_{r, 1−α}` (∞ when `r = 0`).
    #[serde(deserialize_with = "nan_if_null")]
    pub critical: f64,
    /// `Ω ≤ critical`: the data fit the model at significance α.
    pub passed: bool,
}

impl ModelTest {
    /// The test of `weighted_sum` with `redundancy` degrees of freedom at
    /// `significance` (a value outside `(0, 1)` is taken as the default, 0.1 %; check
    /// user input with [`check_significance`]).
    pub fn new(weighted_sum: f64, redundancy: usize, significance: f64) -> Self {
        let alpha = if significance > 0.0 && significance < 1.0 {
            significance
        } else {
            DEFAULT_SIGNIFICANCE
        };
        if redundancy == 0 {
            return Self {
                weighted_sum,
                redundancy,
                variance_factor: f64::NAN,
                p_value: 1.0,
                significance: alpha,
                critical: f64::INFINITY,
                passed: weighted_sum.is_finite(),
            };
        }
        Self::with_critical(
            weighted_sum,
            redundancy,
            alpha,
            chi2_upper_quantile(alpha, redundancy as f64),
        )
    }

    /// The same test with its critical value `χ²_{r, 1−α}` already computed (an
    /// estimator repeated on data of one shape caches the quantile, which costs more
    /// than a small solve). `redundancy > 0` and `significance ∈ (0, 1)` are the
    /// caller's to ensure; [`new`](Self::new) is the checked entry.
    pub fn with_critical(
        weighted_sum: f64,
        redundancy: usize,
        significance: f64,
        critical: f64,
    ) -> Self {
        let r = redundancy as f64;
        let p_value = if weighted_sum.is_finite() {
            chi2_sf(weighted_sum.max(0.0), r)
        } else {
            0.0
        };
        Self {
            weighted_sum,
            redundancy,
            variance_factor: weighted_sum / r,
            p_value,
            significance,
            critical,
            passed: weighted_sum.is_finite() && weighted_sum <= critical,
        }
    }

    /// `σ̂₀ = √(Ω / r)`: the factor by which the residuals say the declared σ are off
    /// (NaN when `r = 0`).
    pub fn sigma_factor(&self) -> f64 {
        self.variance_factor.sqrt()
    }
}

impl fmt::Display for ModelTest {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "Ω = {:.3} with {} degrees of freedom (σ̂₀ = {:.3}), p = {:.3e}, {} at α = {}",
            self.weighted_sum,
            self.redundancy,
            self.sigma_factor(),
            self.p_value,
            if self.passed { "passed" } else { "failed" },
            self.significance
        )
    }
}

/// A value given as a probability (a significance level, a power) that is not one:
/// not in `(0, 1)`.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("{value} is not a probability in (0, 1)")]
#[non_exhaustive]
pub struct NotAProbability {
    /// The value given.
    pub value: f64,
}

/// Checks a significance level or a power given by a user: a number in `(0, 1)`.
///
/// # Errors
/// [`NotAProbability`], for the caller to wrap with the item's name.
pub fn check_significance(value: f64) -> Result<(), NotAProbability> {
    if value > 0.0 && value < 1.0 {
        Ok(())
    } else {
        Err(NotAProbability { value })
    }
}

/// The per-item significance `α₀ = 1 − (1 − α)^{1/m}` that keeps a search over `m`
/// candidates at overall significance α (Šidák).
pub fn item_significance(significance: f64, candidates: usize) -> f64 {
    let m = candidates.max(1) as f64;
    -((-significance).ln_1p() / m).exp_m1()
}

/// The critical value of an item test with `dof` degrees of freedom (χ², so for
/// `dof = 1` it is `w²`: compare `w² = T` with it) at the per-item significance of a
/// search over `candidates` items at overall `significance`.
pub fn item_critical(significance: f64, candidates: usize, dof: usize) -> f64 {
    chi2_upper_quantile(
        item_significance(significance, candidates),
        dof.max(1) as f64,
    )
}

/// The minimal detectable bias of a one-dimensional item: `σ δ₀ / √r_i`,
/// `δ₀ = z_{1−α₀/2} + z_γ` (α₀ the per-item significance, γ the power), `r_i` its
/// redundancy number in `(0, 1]`. Infinite when `r_i ≤ 0` (an item the fit cannot
/// check: a gross error there is invisible).
pub fn minimal_detectable_bias(sigma: f64, redundancy_number: f64, alpha0: f64, power: f64) -> f64 {
    if !(redundancy_number > 1e-12) {
        return f64::INFINITY;
    }
    let delta0 = normal_quantile(1.0 - alpha0 / 2.0) + normal_quantile(power);
    sigma * delta0 / redundancy_number.sqrt()
}

/// Settings of the model test and of data snooping, shared by the estimators.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct TestOptions {
    /// Significance α of the global test and of the whole search for gross errors.
    /// Default 0.1 % ([`DEFAULT_SIGNIFICANCE`]): one false alarm in a thousand clean
    /// runs.
    pub significance: f64,
    /// Power γ for the minimal detectable biases. Default 80 % ([`DEFAULT_POWER`]).
    pub power: f64,
    /// Whether gross errors found are removed and the estimate recomputed (default
    /// `true`); otherwise they are only named.
    pub reject: bool,
    /// The most items removed, one at a time (default 3: past that the data are not a
    /// few gross errors but a wrong model, and the estimator says so).
    pub max_rejections: usize,
}

impl Default for TestOptions {
    fn default() -> Self {
        Self {
            significance: DEFAULT_SIGNIFICANCE,
            power: DEFAULT_POWER,
            reject: true,
            max_rejections: 3,
        }
    }
}

impl TestOptions {
    /// Checks the settings.
    ///
    /// # Errors
    /// The name of the setting and the reason.
    pub fn validate(&self) -> Result<(), (&'static str, NotAProbability)> {
        check_significance(self.significance).map_err(|e| ("significance", e))?;
        check_significance(self.power).map_err(|e| ("power", e))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn model_test_basics() {
        let t = ModelTest::new(10.0, 10, 1e-3);
        assert!(t.passed);
        assert!((t.variance_factor - 1.0).abs() < 1e-15);
        assert!((t.p_value - 0.440_493_285_065).abs() < 1e-9);
        let bad = ModelTest::new(100.0, 10, 1e-3);
        assert!(!bad.passed && bad.p_value < 1e-15);
        let nan = ModelTest::new(f64::NAN, 10, 1e-3);
        assert!(!nan.passed);
        let zero = ModelTest::new(0.0, 0, 1e-3);
        assert!(zero.passed && zero.variance_factor.is_nan());
    }

    #[test]
    fn a_test_with_no_redundancy_survives_json() {
        let t = ModelTest::new(0.0, 0, 1e-3);
        let text = serde_json::to_string(&t).unwrap();
        let back: ModelTest = serde_json::from_str(&text).unwrap();
        assert!(back.critical.is_nan() && back.variance_factor.is_nan());
        assert_eq!((back.passed, back.redundancy), (t.passed, 0));
    }

    #[test]
    fn sidak_keeps_the_overall_level() {
        let a0 = item_significance(1e-3, 20);
        assert!(
            (1.0 - (1.0 - a0).powi(20) - 1e-3).abs() < 1e-15 * 20.0,
            "{a0}"
        );
        // A single 1-dof item at α = 5 %: w² against 3.84.
        assert!((item_critical(0.05, 1, 1) - 3.841_458_820_694_124).abs() < 1e-9);
        // Baarda's δ₀ for α₀ = 0.1 %, γ = 80 %: 4.13.
        let d = minimal_detectable_bias(1.0, 1.0, 1e-3, 0.8);
        assert!((d - 4.132_147).abs() < 1e-5, "{d}");
        assert!(minimal_detectable_bias(1.0, 0.0, 1e-3, 0.8).is_infinite());
    }
}
