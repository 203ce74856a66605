//! The calibration problem: what every backend solves.

use super::data::{CalibrationDataset, NoiseModel};
use super::error::CalibrationError;
use super::misfit::{ml_outcome, MlOutcome};
use super::resection::{resect, ResectionOptions, ResectionReport};
use crate::frames::{skew, Rotation, H, T};
use crate::invalid::Invalid;
use crate::linalg::sym3_eigenvalues;
use crate::network::kernel::FanAngles as ObservedAngles;
use crate::quality::TestOptions;
use crate::sensors::SweepModel;
use crate::sensors::{Inclinometer, TiltSensorModel, UpVector};
use nalgebra::{DMatrix, Matrix3, Vector3};
use std::sync::{Arc, OnceLock};

/// A tilt sensor the calibration can use: any [`TiltSensorModel`] that is `Clone`,
/// `Debug` and `'static` (a problem is cloned when a posture is removed). Implemented
/// for every such type.
pub trait CalibrationSensor: TiltSensorModel + Clone + std::fmt::Debug + 'static {}
impl<S: TiltSensorModel + Clone + std::fmt::Debug + 'static> CalibrationSensor for S {}

/// One posture as the calibration sees it: `R_HT` with the 3×3 covariance of its
/// rotation (left perturbation `R ← exp([δ]×) R`, δ in T) and the tilt sensor's reading
/// taken there (`S::Reading`; `(α, β)` for the default inclinometer).
pub struct PostureEstimate<S: TiltSensorModel = Inclinometer> {
    /// `R_HT,n`, typically from resection.
    pub r_ht: Rotation<H, T>,
    /// Covariance of δ (rad²), the part independent between postures.
    pub covariance: Matrix3<f64>,
    /// The tilt sensor's reading (the inclinometer's `(α_n, β_n)`).
    pub reading: S::Reading,
}

impl<S: TiltSensorModel> Clone for PostureEstimate<S> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<S: TiltSensorModel> Copy for PostureEstimate<S> {}
impl<S: TiltSensorModel> PartialEq for PostureEstimate<S> {
    fn eq(&self, o: &Self) -> bool {
        self.r_ht == o.r_ht && self.covariance == o.covariance && self.reading == o.reading
    }
}
impl<S: TiltSensorModel> std::fmt::Debug for PostureEstimate<S> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PostureEstimate")
            .field("r_ht", &self.r_ht)
            .field("covariance", &self.covariance)
            .field("reading", &self.reading)
            .finish()
    }
}

/// Errors shared by all postures (the targets' positions, the tilt of H): a vector `e`
/// of `m` parameters with covariance `Σ_e`, and for each posture the sensitivity
/// `S_n = ∂δ_n / ∂e` (3 × m).
///
/// They cannot be averaged away by more postures; they enter the covariance of the
/// result (and, in the `optimal` backend, its weights).
///
/// # Representation
/// Only the products `S_n L` are kept, `L` a square root of the covariance
/// (`Σ_e = L Lᵀ`): every use needs `S_n Σ_e S_kᵀ = (S_n L)(S_k L)ᵀ`, so neither `Σ_e`
/// (m × m) nor any m × m product is ever formed, and memory and time are linear in
/// the number of parameters and of postures. Parameters that no posture observes (a
/// zero column in every `S_n`, e.g. a target no posture saw) are dropped when they are
/// independent of the others ([`independent`](Self::independent), or a diagonal
/// covariance given to [`new`](Self::new)).
///
/// Build it from a dense covariance with [`new`](Self::new), from independent
/// parameters (the usual `σ_p² I` of target coordinates) with
/// [`independent`](Self::independent), or from the products directly with
/// [`from_square_root`](Self::from_square_root).
#[derive(Debug, Clone, PartialEq)]
pub struct CommonErrors {
    /// `S_n L`, one 3 × m matrix per posture, in posture order.
    weighted: Vec<DMatrix<f64>>,
}

impl CommonErrors {
    /// From a dense covariance `Σ_e` (m × m, symmetric positive semidefinite) and the
    /// sensitivities `S_n` (3 × m each). `L` is the element-wise root of a diagonal
    /// `Σ_e` (whose unobserved parameters are then dropped), else its Cholesky factor,
    /// else `V √Λ` from its eigen-decomposition. This factorises `Σ_e` once (O(m³)):
    /// for many independent parameters use [`independent`](Self::independent).
    ///
    /// # Errors
    /// Dimensions that do not match, a non-finite entry, an asymmetric or indefinite
    /// covariance.
    pub fn new(
        covariance: DMatrix<f64>,
        sensitivities: Vec<DMatrix<f64>>,
    ) -> Result<Self, CalibrationError> {
        let m = covariance.nrows();
        if covariance.ncols() != m {
            return Err(CalibrationError::BadSetting {
                item: "common errors",
                reason: Invalid::NotSquare {
                    what: "covariance",
                    rows: m,
                    cols: covariance.ncols(),
                },
            });
        }
        check_sensitivities(&sensitivities, m)?;
        let c = &covariance;
        if c.iter().any(|x| !x.is_finite()) {
            return Err(CalibrationError::BadSetting {
                item: "common errors",
                reason: Invalid::NotFinite { what: "covariance" },
            });
        }
        let asym = (c - c.transpose()).amax();
        let scale = c.amax().max(f64::MIN_POSITIVE);
        if asym > 1e-9 * scale {
            return Err(CalibrationError::BadSetting {
                item: "common errors",
                reason: Invalid::NotSymmetric {
                    what: "covariance",
                    asymmetry: asym,
                },
            });
        }
        let diagonal = (0..m).all(|i| (0..m).all(|j| i == j || c[(i, j)] == 0.0));
        if diagonal {
            if (0..m).any(|i| c[(i, i)] < 0.0) {
                return Err(CalibrationError::BadSetting {
                    item: "common errors",
                    reason: Invalid::NotPositiveSemidefinite {
                        what: "covariance",
                        eigenvalue: None,
                    },
                });
            }
            let sigmas: Vec<f64> = (0..m).map(|i| c[(i, i)].sqrt()).collect();
            return Self::independent(&sigmas, sensitivities);
        }
        if m > 0
            && (c + DMatrix::identity(m, m) * (1e-12 * scale))
                .cholesky()
                .is_none()
        {
            return Err(CalibrationError::BadSetting {
                item: "common errors",
                reason: Invalid::NotPositiveSemidefinite {
                    what: "covariance",
                    eigenvalue: None,
                },
            });
        }
        let l = sqrt_factor(c);
        Ok(Self {
            weighted: sensitivities.iter().map(|s| s * &l).collect(),
        })
    }

    /// From independent parameters: `Σ_e = diag(σ_1², …, σ_m²)`, so `S_n L` is `S_n`
    /// with column `j` scaled by `σ_j`. Parameters with `σ_j = 0` or that no posture
    /// observes are dropped. O(N m) time and memory.
    ///
    /// # Errors
    /// Dimensions that do not match, a negative or non-finite σ or entry.
    pub fn independent(
        sigmas: &[f64],
        sensitivities: Vec<DMatrix<f64>>,
    ) -> Result<Self, CalibrationError> {
        let m = sigmas.len();
        if let Some((j, s)) = sigmas
            .iter()
            .enumerate()
            .find(|(_, s)| !(**s >= 0.0) || !s.is_finite())
        {
            return Err(CalibrationError::BadSetting {
                item: "common errors",
                reason: Invalid::NotSigmaOf {
                    what: "parameter",
                    index: j + 1,
                    value: *s,
                },
            });
        }
        check_sensitivities(&sensitivities, m)?;
        let keep: Vec<usize> = (0..m)
            .filter(|&j| {
                sigmas[j] > 0.0
                    && sensitivities
                        .iter()
                        .any(|s| s.column(j).iter().any(|x| *x != 0.0))
            })
            .collect();
        let weighted = if keep.len() == m {
            // every parameter kept: scale the columns in place
            let mut v = sensitivities;
            for s in &mut v {
                for (col, sigma) in s.as_mut_slice().chunks_exact_mut(3).zip(sigmas) {
                    for x in col {
                        *x *= sigma;
                    }
                }
            }
            v
        } else {
            sensitivities
                .iter()
                .map(|s| DMatrix::from_fn(3, keep.len(), |i, k| s[(i, keep[k])] * sigmas[keep[k]]))
                .collect()
        };
        Ok(Self { weighted })
    }

    /// From the products `S_n L` directly (3 × m each, for any square root `L` of
    /// `Σ_e`).
    ///
    /// # Errors
    /// Dimensions that do not agree, a non-finite entry.
    pub fn from_square_root(weighted: Vec<DMatrix<f64>>) -> Result<Self, CalibrationError> {
        let m = weighted.first().map_or(0, |w| w.ncols());
        check_sensitivities(&weighted, m)?;
        Ok(Self { weighted })
    }

    /// The number `m` of parameters kept.
    pub fn len(&self) -> usize {
        self.weighted.first().map_or(0, |w| w.ncols())
    }

    /// Whether no parameter is kept.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// `S_n L` of posture `n` (0-based), 3 × m.
    pub fn square_root_sensitivity(&self, n: usize) -> Option<&DMatrix<f64>> {
        self.weighted.get(n)
    }

    /// The covariance `S_n Σ_e S_kᵀ` (3 × 3) that postures `n` and `k` share.
    pub fn cross_covariance(&self, n: usize, k: usize) -> Option<Matrix3<f64>> {
        let (a, b) = (self.weighted.get(n)?, self.weighted.get(k)?);
        let c = a * b.transpose();
        Some(Matrix3::from_fn(|i, j| c[(i, j)]))
    }

    /// The number of postures.
    pub(crate) fn postures(&self) -> usize {
        self.weighted.len()
    }

    /// All `S_n L`.
    pub(crate) fn weighted(&self) -> &[DMatrix<f64>] {
        &self.weighted
    }

    /// The same with more parameters appended: `extra[n]` (3 × k) for posture `n`.
    fn appended(&self, extra: &[DMatrix<f64>]) -> Self {
        let m = self.len();
        Self {
            weighted: self
                .weighted
                .iter()
                .zip(extra)
                .map(|(w, e)| {
                    // both 3 rows, column-major: the columns one after the other
                    let mut data = Vec::with_capacity(3 * (m + e.ncols()));
                    data.extend_from_slice(w.as_slice());
                    data.extend_from_slice(e.as_slice());
                    DMatrix::from_vec(3, m + e.ncols(), data)
                })
                .collect(),
        }
    }

    /// The same for a subset (or reordering) of the postures.
    fn select(&self, order: &[usize]) -> Self {
        Self {
            weighted: order.iter().map(|&i| self.weighted[i].clone()).collect(),
        }
    }
}

fn check_sensitivities(s: &[DMatrix<f64>], m: usize) -> Result<(), CalibrationError> {
    for (n, s) in s.iter().enumerate() {
        if s.nrows() != 3 || s.ncols() != m || s.iter().any(|x| !x.is_finite()) {
            return Err(CalibrationError::BadPosture {
                posture: n,
                reason: Invalid::WrongShape {
                    what: "common-error sensitivity",
                    rows: Some(s.nrows()),
                    cols: Some(s.ncols()),
                    expected_rows: Some(3),
                    expected_cols: Some(m),
                },
            });
        }
    }
    Ok(())
}

/// A posture with its derived quantities.
pub struct PostureData<S: TiltSensorModel = Inclinometer> {
    /// The input.
    pub estimate: PostureEstimate<S>,
    /// `u_T,n = R_HT,n e_z` (paper eq. 9's left factor).
    pub u_t: Vector3<f64>,
    /// Covariance of `u_T,n`: `[u_T]× Σ_δ [u_T]×ᵀ`.
    pub u_t_covariance: Matrix3<f64>,
    /// `u_I` from the reading (`u_I(α_n, β_n)` for the inclinometer) with its
    /// covariance `J Σ_r Jᵀ`.
    pub u_i: UpVector,
}

impl<S: TiltSensorModel> Clone for PostureData<S> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<S: TiltSensorModel> Copy for PostureData<S> {}
impl<S: TiltSensorModel> PartialEq for PostureData<S> {
    fn eq(&self, o: &Self) -> bool {
        self.estimate == o.estimate
            && self.u_t == o.u_t
            && self.u_t_covariance == o.u_t_covariance
            && self.u_i == o.u_i
    }
}
impl<S: TiltSensorModel> std::fmt::Debug for PostureData<S> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PostureData")
            .field("estimate", &self.estimate)
            .field("u_t", &self.u_t)
            .field("u_t_covariance", &self.u_t_covariance)
            .field("u_i", &self.u_i)
            .finish()
    }
}

/// How well the postures determine R_TI, computed from the tilts alone.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observability {
    /// The rms angle (rad) of the postures' spin axes `u_T,n` about their mean
    /// direction: the tilt spread that determines the rotation about the vertical.
    pub tilt_spread: f64,
    /// The smaller and larger principal rms spreads (rad) of `u_T,n`.
    pub principal_spreads: [f64; 2],
    /// Condition number of `Σ (I − u_T,n u_T,nᵀ)` (with the mechanical pair if any):
    /// the Fisher information of R_TI up to the noise scale. Near 1/spread² for small
    /// tilts (smallest eigenvalue `N s²`, the others ≈ N).
    pub condition: f64,
    /// The yaw 1σ (rad) that the tilt sensor's noise alone implies with this geometry,
    /// `σ_I / √λ_min`.
    pub yaw_sigma_floor: f64,
}

/// Below this rms tilt spread (rad, ≈ 20″) the postures are "all at one tilt" and the
/// rotation about the vertical is not determined: refused.
pub const MIN_TILT_SPREAD: f64 = 1e-4;

/// Below this rms tilt spread (rad, 0.25°) the report warns that yaw is poorly
/// determined.
pub const WARN_TILT_SPREAD: f64 = 0.25 * std::f64::consts::PI / 180.0;

/// The calibration problem: postures (each `R_HT` with covariance and a reading), the
/// optional mechanical-adjustment reading, and the noise model. It owns the data; a
/// backend owns only its settings.
///
/// Generic over the tilt sensor `S` (default the inclinometer): its readings give the
/// up vectors `u_I,n` with covariance `J Σ_r Jᵀ`; every backend is monomorphised over it.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationProblem<S: TiltSensorModel = Inclinometer> {
    postures: Vec<PostureData<S>>,
    mechanical: Option<UpVector>,
    mechanical_reading: Option<S::Reading>,
    sensor: S,
    /// The σ of one reading axis, `√(tr Σ_r / k)` (the inclinometer's is
    /// `noise.inclinometer`).
    reading_sigma: f64,
    noise: NoiseModel,
    common: Option<CommonErrors>,
    resection: Vec<ResectionReport>,
    /// For each posture, its index in the problem as first built (messages and
    /// reports name postures by it, whatever was removed since).
    labels: Vec<usize>,
    tests: TestOptions,
    /// The critical values of the tests for this problem's size, computed when it
    /// changes (they cost microseconds each: more than a calibration).
    constants: TestConstants,
    /// The maximum-likelihood solution and its diagnostics, computed on first use.
    ml: MlCache,
}

/// The maximum-likelihood solution of a problem (default `optimal` settings, weighted
/// Wahba start) with its model test and item tests, computed once: every backend's
/// report needs it, and the `optimal` backend is it. Empty again after any change to the
/// problem, and in a clone (which is then changed, e.g. a posture removed); ignored by
/// `==`.
#[derive(Default)]
struct MlCache(OnceLock<Result<Arc<MlOutcome>, CalibrationError>>);

impl Clone for MlCache {
    fn clone(&self) -> Self {
        Self::default()
    }
}

impl PartialEq for MlCache {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl std::fmt::Debug for MlCache {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.0.get().is_some() {
            "MlCache(computed)"
        } else {
            "MlCache(empty)"
        })
    }
}

/// The constants of the model test and of data snooping for one problem size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct TestConstants {
    /// `χ²_{r, 1−α}`, `r = 2 pairs − 3`.
    pub global_critical: f64,
    /// The per-item significance α₀ (Šidák over postures + mechanical).
    pub alpha0: f64,
    /// The 2-dof item critical value `−2 ln α₀`.
    pub item_critical: f64,
    /// Baarda's `δ₀ = z_{1−α₀/2} + z_γ`.
    pub delta0: f64,
    /// `χ²_{3, 1−α}`, for the agreement of a backend with the ML estimate.
    pub agreement_critical: f64,
}

impl TestConstants {
    /// The constants for this size, remembered per thread for the last few sizes (a
    /// Monte Carlo run builds thousands of problems of one size; the quantiles cost
    /// more than the calibration).
    fn new(tests: &TestOptions, postures: usize, mechanical: bool) -> Self {
        type Key = (u64, u64, usize, bool);
        thread_local! {
            static MEMO: std::cell::RefCell<Vec<(Key, TestConstants)>> =
                const { std::cell::RefCell::new(Vec::new()) };
        }
        let key = (
            tests.significance.to_bits(),
            tests.power.to_bits(),
            postures,
            mechanical,
        );
        if let Some(c) = MEMO.with(|m| m.borrow().iter().find(|(k, _)| *k == key).map(|e| e.1)) {
            return c;
        }
        let c = Self::compute(tests, postures, mechanical);
        MEMO.with(|m| {
            let mut m = m.borrow_mut();
            if m.len() >= 8 {
                m.remove(0);
            }
            m.push((key, c));
        });
        c
    }

    fn compute(tests: &TestOptions, postures: usize, mechanical: bool) -> Self {
        let pairs = postures + usize::from(mechanical);
        let r = (2 * pairs).saturating_sub(3);
        let global_critical = if r == 0 {
            f64::INFINITY
        } else {
            crate::stats::chi2_upper_quantile(tests.significance, r as f64)
        };
        let alpha0 = crate::quality::item_significance(tests.significance, pairs);
        Self {
            global_critical,
            alpha0,
            // χ²₂'s upper tail is exp(−x/2)
            item_critical: -2.0 * alpha0.ln(),
            delta0: crate::quality::minimal_detectable_bias(1.0, 1.0, alpha0, tests.power),
            agreement_critical: crate::stats::chi2_upper_quantile(tests.significance, 3.0),
        }
    }
}

impl CalibrationProblem {
    /// A problem from postures a caller already has.
    ///
    /// `inclinometer` gives the reading range; its σ is `noise.inclinometer`;
    /// `noise.mechanical_adjustment` the σ of the mechanical reading.
    ///
    /// # Errors
    /// A reading outside the inclinometer's range or non-finite (naming the posture); a
    /// non-finite or negative covariance.
    pub fn new(
        postures: Vec<PostureEstimate>,
        mechanical_adjustment: Option<crate::sensors::TiltReading>,
        inclinometer: Inclinometer,
        noise: NoiseModel,
    ) -> Result<Self, CalibrationError> {
        check_noise(&noise)?;
        let mut inc = inclinometer;
        inc.sigma = noise.inclinometer;
        Self::with_sensor(postures, mechanical_adjustment, inc, noise)
    }

    /// The inclinometer model (range, and σ from the noise model).
    pub fn inclinometer(&self) -> &Inclinometer {
        &self.sensor
    }
}

fn check_noise(noise: &NoiseModel) -> Result<(), CalibrationError> {
    for (name, v) in [
        ("noise.inclinometer", noise.inclinometer),
        ("noise.mechanical_adjustment", noise.mechanical_adjustment),
        ("noise.scan_angle", noise.scan_angle),
        ("noise.target", noise.target),
    ] {
        if !(v >= 0.0) || !v.is_finite() {
            return Err(CalibrationError::BadSetting {
                item: name,
                reason: Invalid::NotSigma { value: v },
            });
        }
    }
    Ok(())
}

/// `J Σ Jᵀ` for a 3 × k Jacobian and a k × k covariance.
fn propagate(j: &nalgebra::Matrix3xX<f64>, c: &DMatrix<f64>) -> Option<Matrix3<f64>> {
    if j.ncols() != c.nrows() || c.ncols() != c.nrows() {
        return None;
    }
    let m = j * c * j.transpose();
    let m = Matrix3::from_fn(|a, b| m[(a, b)]);
    m.iter().all(|x| x.is_finite()).then_some(m)
}

impl<S: CalibrationSensor> CalibrationProblem<S> {
    /// A problem from postures a caller already has, for any tilt sensor: each reading
    /// gives `u_I,n` through the sensor ([`TiltSensorModel::up_vector`], covariance
    /// `J Σ_r Jᵀ` with the sensor's own `Σ_r`); the mechanical reading's covariance is
    /// `J (σ_ca² I) Jᵀ`, `σ_ca = noise.mechanical_adjustment` in the reading's unit.
    /// (For the inclinometer, [`new`](CalibrationProblem::new) sets its σ from
    /// `noise.inclinometer` first.)
    ///
    /// # Errors
    /// A reading the sensor refuses (naming the posture); a non-finite or negative
    /// covariance or σ.
    pub fn with_sensor(
        postures: Vec<PostureEstimate<S>>,
        mechanical_adjustment: Option<S::Reading>,
        sensor: S,
        noise: NoiseModel,
    ) -> Result<Self, CalibrationError> {
        check_noise(&noise)?;
        let sigma_r = sensor.reading_covariance();
        let k = sigma_r.nrows();
        if k == 0 || sigma_r.ncols() != k || sigma_r.iter().any(|x| !x.is_finite()) {
            return Err(CalibrationError::BadSetting {
                item: "tilt sensor",
                reason: Invalid::of(
                    sensor.name(),
                    Invalid::WrongShape {
                        what: "reading covariance",
                        rows: Some(sigma_r.nrows()),
                        cols: Some(sigma_r.ncols()),
                        expected_rows: None,
                        expected_cols: None,
                    },
                ),
            });
        }
        let reading_sigma = (sigma_r.trace().max(0.0) / k as f64).sqrt();
        let postures_len = postures.len();
        let mut data = Vec::with_capacity(postures_len);
        for (n, p) in postures.into_iter().enumerate() {
            if p.r_ht.matrix().iter().any(|x| !x.is_finite()) {
                return Err(CalibrationError::BadPosture {
                    posture: n,
                    reason: Invalid::NotFinite { what: "R_HT" },
                });
            }
            check_covariance3(&p.covariance)
                .map_err(|reason| CalibrationError::BadPosture { posture: n, reason })?;
            let u_i = sensor
                .up_vector(&p.reading)
                .map_err(|source| CalibrationError::Reading { posture: n, source })?;
            if u_i
                .direction
                .iter()
                .chain(u_i.covariance.iter())
                .any(|x| !x.is_finite())
            {
                return Err(CalibrationError::BadPosture {
                    posture: n,
                    reason: Invalid::NonFiniteOutput {
                        owner: sensor.name(),
                        what: "up vector",
                    },
                });
            }
            let u_t = p.r_ht.z_image();
            let kx = skew(&u_t);
            data.push(PostureData {
                estimate: p,
                u_t,
                u_t_covariance: kx * p.covariance * kx.transpose(),
                u_i,
            });
        }
        let (mechanical, mechanical_reading) = match mechanical_adjustment {
            None => (None, None),
            Some(r) => {
                let u = sensor
                    .up_vector(&r)
                    .map_err(CalibrationError::MechanicalReading)?;
                let j = sensor
                    .up_jacobian(&r)
                    .map_err(CalibrationError::MechanicalReading)?;
                let s2 = noise.mechanical_adjustment.powi(2);
                let covariance =
                    propagate(&j, &(DMatrix::identity(k, k) * s2)).ok_or_else(|| {
                        CalibrationError::BadSetting {
                            item: "mechanical adjustment",
                            reason: Invalid::of(
                                sensor.name(),
                                Invalid::WrongShape {
                                    what: "up-vector Jacobian",
                                    rows: None,
                                    cols: None,
                                    expected_rows: Some(3),
                                    expected_cols: Some(k),
                                },
                            ),
                        }
                    })?;
                (
                    Some(UpVector {
                        direction: u.direction,
                        covariance,
                    }),
                    Some(r),
                )
            }
        };
        Ok(Self {
            postures: data,
            mechanical,
            mechanical_reading,
            sensor,
            reading_sigma,
            noise,
            common: None,
            resection: Vec::new(),
            labels: (0..postures_len).collect(),
            tests: TestOptions::default(),
            constants: TestConstants::new(
                &TestOptions::default(),
                postures_len,
                mechanical.is_some(),
            ),
            ml: MlCache::default(),
        })
    }

    /// Sets the errors common to all postures (e.g. target positions), which then
    /// enter the covariance of the result; replaces any set before (the tilt of H
    /// included: add it after, with [`with_horizontal_tilt`](Self::with_horizontal_tilt)).
    ///
    /// # Errors
    /// A number of sensitivities that does not match the postures.
    pub fn with_common_errors(mut self, common: CommonErrors) -> Result<Self, CalibrationError> {
        if common.postures() != self.postures.len() {
            return Err(CalibrationError::BadSetting {
                item: "common errors",
                reason: Invalid::WrongCount {
                    what: "sensitivities",
                    found: common.postures(),
                    expected: self.postures.len(),
                    per: "postures",
                },
            });
        }
        self.common = Some(common);
        self.refresh();
        Ok(self)
    }

    /// Adds a tilt error of H common to all postures (the levelled plane's error,
    /// [`doc::model`](crate::doc::model#rotation-between-transmitter-and-inclinometer)): if the H used is rotated from the true one by a small `ε`
    /// (`p_Ĥ = exp([ε]×) p_H`), every posture's rotation is off by `δ_n = −R_HT,n ε`.
    /// `covariance` is the 2×2 covariance of `(ε_x, ε_y)` (rotation about the vertical
    /// does not affect the calibration).
    ///
    /// # Errors
    /// A non-finite covariance.
    pub fn with_horizontal_tilt(
        self,
        covariance: &nalgebra::Matrix2<f64>,
    ) -> Result<Self, CalibrationError> {
        if covariance.iter().any(|x| !x.is_finite()) {
            return Err(CalibrationError::BadSetting {
                item: "horizontal tilt covariance",
                reason: Invalid::NotFinite { what: "" },
            });
        }
        // The existing common errors were checked when added and the sum is block
        // diagonal: only the new 2×2 block needs checking.
        let scale = covariance.amax();
        let asym = (covariance[(0, 1)] - covariance[(1, 0)]).abs();
        if asym > 1e-9 * scale
            || covariance[(0, 0)] < 0.0
            || covariance[(1, 1)] < 0.0
            || covariance.determinant() < -1e-12 * scale * scale
        {
            return Err(CalibrationError::BadSetting {
                item: "horizontal tilt covariance",
                reason: Invalid::NotSymmetricPsd { size: 2 },
            });
        }
        let block = DMatrix::from_column_slice(2, 2, covariance.as_slice());
        let l = sqrt_factor(&block);
        let l = nalgebra::Matrix2::from_fn(|i, j| l[(i, j)]);
        let extra: Vec<DMatrix<f64>> = self
            .postures
            .iter()
            .map(|p| {
                // S_n = −R_HT,n [e_x e_y], times L
                let s = -(p.estimate.r_ht.matrix().fixed_columns::<2>(0) * l);
                DMatrix::from_column_slice(3, 2, s.as_slice())
            })
            .collect();
        let mut p = self;
        let base = p.common.take().unwrap_or(CommonErrors {
            weighted: vec![DMatrix::zeros(3, 0); p.postures.len()],
        });
        p.common = Some(base.appended(&extra));
        p.refresh();
        Ok(p)
    }

    /// A problem from a dataset: resection of every posture (with the dataset's noise),
    /// then the postures' rotations with their covariances. The targets' position
    /// errors, common to all postures, are carried as [`CommonErrors`].
    ///
    /// The tilt of H itself (the levelled plane's error, common to every posture) enters
    /// when the dataset declares it (`noise.horizontal_frame`, σ about each horizontal
    /// axis, through [`with_horizontal_tilt`](Self::with_horizontal_tilt)); a dataset
    /// that does not declare it gets a covariance optimistic by that much.
    ///
    /// Any transmitter model `M` (resection through
    /// [`resect`](crate::network::resection::resect)) and tilt sensor `S`: the readings
    /// are checked and turned into up vectors by the dataset's sensor
    /// ([`with_sensor`](Self::with_sensor)); an inclinometer reading `(α, β)` has the σ
    /// `noise.inclinometer` (as in [`new`](CalibrationProblem::new)), any other sensor
    /// its own.
    ///
    /// # Errors
    /// The first posture whose resection fails, or whose reading is unusable.
    pub fn from_dataset<M, A>(
        dataset: &CalibrationDataset<M, S, A>,
    ) -> Result<Self, CalibrationError>
    where
        M: SweepModel,
        crate::calibration::Observation<A>: ObservedAngles,
    {
        #[allow(clippy::needless_update)]
        let opts = ResectionOptions {
            scan_angle_sigma: dataset.noise.scan_angle,
            target_sigma: dataset.noise.target,
            ..ResectionOptions::default()
        };
        let mut reports = Vec::with_capacity(dataset.postures.len());
        for (n, p) in dataset.postures.iter().enumerate() {
            let r = resect(
                &dataset.transmitter,
                &dataset.targets,
                &p.observations,
                &opts,
            )
            .map_err(|source| CalibrationError::Resection { posture: n, source })?;
            reports.push(r);
        }
        let estimates = reports
            .iter()
            .zip(&dataset.postures)
            .map(|(r, p)| PostureEstimate {
                r_ht: r.pose.rotation,
                covariance: r.covariance_scan.fixed_view::<3, 3>(0, 0).into_owned(),
                reading: p.inclinometer,
            })
            .collect();
        let mut problem = Self::with_sensor(
            estimates,
            dataset.mechanical_adjustment,
            inclinometer_sigma(dataset.tilt_sensor.clone(), &dataset.noise),
            dataset.noise,
        )?;
        // The targets' coordinates: independent, σ_p each; only the targets some
        // posture observed (the others' columns are zero).
        let mut seen = vec![false; dataset.targets.len()];
        for p in &dataset.postures {
            for o in &p.observations {
                if let Some(s) = seen.get_mut(o.target) {
                    *s = true;
                }
            }
        }
        let cols: Vec<usize> = (0..dataset.targets.len())
            .filter(|&k| seen[k])
            .flat_map(|k| 3 * k..3 * k + 3)
            .collect();
        if dataset.noise.target > 0.0 && !cols.is_empty() {
            let all = cols.len() == 3 * dataset.targets.len();
            let sens = reports
                .iter()
                .map(|r| {
                    let t = &r.target_sensitivity;
                    if all && t.nrows() >= 3 && t.ncols() == cols.len() {
                        // every target seen: the rotation rows (δ) of each column
                        let rows = t.nrows();
                        let mut data = Vec::with_capacity(3 * cols.len());
                        for col in t.as_slice().chunks_exact(rows) {
                            data.extend_from_slice(&col[..3]);
                        }
                        return DMatrix::from_vec(3, cols.len(), data);
                    }
                    DMatrix::from_fn(3, cols.len(), |i, j| {
                        r.target_sensitivity
                            .get((i, cols[j]))
                            .copied()
                            .unwrap_or(0.0)
                    })
                })
                .collect();
            let sigmas = vec![dataset.noise.target; cols.len()];
            problem = problem.with_common_errors(CommonErrors::independent(&sigmas, sens)?)?;
        }
        // The tilt of H, when the dataset declares it: σ² about each horizontal axis.
        let h = dataset.noise.horizontal_frame;
        if h > 0.0 {
            problem = problem.with_horizontal_tilt(&(nalgebra::Matrix2::identity() * (h * h)))?;
        }
        problem.resection = reports;
        Ok(problem)
    }

    /// The postures.
    pub fn postures(&self) -> &[PostureData<S>] {
        &self.postures
    }
    /// The mechanical-adjustment up vector `u_I(α_ca, β_ca)` with its covariance.
    pub fn mechanical(&self) -> Option<&UpVector> {
        self.mechanical.as_ref()
    }
    /// The mechanical-adjustment reading.
    pub fn mechanical_reading(&self) -> Option<S::Reading> {
        self.mechanical_reading
    }
    /// The same problem without the mechanical adjustment.
    pub fn without_mechanical(&self) -> Self {
        let mut p = self.clone();
        p.mechanical = None;
        p.mechanical_reading = None;
        p.refresh();
        p
    }
    /// The tilt sensor model (for the inclinometer, its σ is `noise.inclinometer`).
    pub fn sensor(&self) -> &S {
        &self.sensor
    }
    /// The σ of one reading axis, `√(tr Σ_r / k)` for the sensor's `k × k` reading
    /// covariance `Σ_r` (for the inclinometer, `noise.inclinometer`): the reading noise
    /// in the mechanical weight and the yaw-σ floor.
    pub fn reading_sigma(&self) -> f64 {
        self.reading_sigma
    }
    /// The noise model.
    pub fn noise(&self) -> &NoiseModel {
        &self.noise
    }
    /// The common errors, if any.
    pub fn common_errors(&self) -> Option<&CommonErrors> {
        self.common.as_ref()
    }
    /// For posture `k` (0-based, of this problem), its index in the problem as first
    /// built: postures removed by [`without_posture`](Self::without_posture) keep the
    /// others' numbers. Messages count from 1.
    pub fn posture_label(&self, k: usize) -> usize {
        self.labels.get(k).copied().unwrap_or(k)
    }
    /// The settings of the model test and of data snooping that
    /// [`calibrate`](crate::calibration::calibrate) applies (default
    /// [`TestOptions::default`]: α = 0.1 %, rejection on, at most 3).
    pub fn tests(&self) -> &TestOptions {
        &self.tests
    }
    /// The same problem with other test settings.
    ///
    /// # Errors
    /// A significance or power outside (0, 1).
    pub fn with_tests(mut self, tests: TestOptions) -> Result<Self, CalibrationError> {
        tests
            .validate()
            .map_err(|(item, reason)| CalibrationError::BadSetting {
                item: match item {
                    "significance" => "tests.significance",
                    _ => "tests.power",
                },
                reason: Invalid::NotProbability {
                    value: reason.value,
                },
            })?;
        self.tests = tests;
        self.refresh();
        Ok(self)
    }
    /// The same problem without posture `k` (0-based, of this problem); the others
    /// keep their [`posture_label`](Self::posture_label).
    ///
    /// # Errors
    /// `k` out of range.
    pub fn without_posture(&self, k: usize) -> Result<Self, CalibrationError> {
        if k >= self.postures.len() {
            return Err(CalibrationError::BadSetting {
                item: "posture",
                reason: Invalid::NoSuchItem {
                    index: k + 1,
                    count: self.postures.len(),
                    what: "postures",
                },
            });
        }
        let order: Vec<usize> = (0..self.postures.len()).filter(|&i| i != k).collect();
        Ok(self.subset(&order))
    }
    fn subset(&self, order: &[usize]) -> Self {
        let mut p = self.clone();
        p.postures = order.iter().map(|&i| self.postures[i]).collect();
        p.labels = order.iter().map(|&i| self.labels[i]).collect();
        if let Some(c) = &self.common {
            p.common = Some(c.select(order));
        }
        if !self.resection.is_empty() {
            p.resection = order.iter().map(|&i| self.resection[i].clone()).collect();
        }
        p.refresh();
        p
    }
    fn refresh(&mut self) {
        self.constants =
            TestConstants::new(&self.tests, self.postures.len(), self.mechanical.is_some());
        self.ml = MlCache::default();
    }
    /// The maximum-likelihood solution of the problem and its diagnostics ([`MlCache`]),
    /// computed on the first call.
    pub(crate) fn ml(&self) -> Result<Arc<MlOutcome>, CalibrationError> {
        self.ml
            .0
            .get_or_init(|| {
                ml_outcome(
                    self,
                    None,
                    &crate::calibration::backends::optimal::Optimal::default().settings(),
                )
                .map(Arc::new)
            })
            .clone()
    }
    pub(crate) fn test_constants(&self) -> &TestConstants {
        &self.constants
    }
    /// The resection reports, when built by [`from_dataset`](Self::from_dataset).
    pub fn resection_reports(&self) -> &[ResectionReport] {
        &self.resection
    }
    /// The same problem with its postures in another order (`order[k]` is the old index
    /// of the new k-th posture); used to check order independence.
    pub fn reordered(&self, order: &[usize]) -> Result<Self, CalibrationError> {
        let n = self.postures.len();
        let mut seen = vec![false; n];
        if order.len() != n
            || order
                .iter()
                .any(|&i| i >= n || std::mem::replace(&mut seen[i], true))
        {
            return Err(CalibrationError::BadSetting {
                item: "order",
                reason: Invalid::NotPermutation { what: "postures" },
            });
        }
        Ok(self.subset(order))
    }

    /// The weight of the mechanical pair relative to one posture's reading,
    /// `σ_I² / σ_ca²`, each variance floored at 1e-24 rad² (σ = 1e-12 rad) so that a
    /// zero σ means "nearly exact", never a division by zero.
    pub fn mechanical_weight(&self) -> f64 {
        let floor = 1e-24;
        (self.reading_sigma.powi(2) + floor) / (self.noise.mechanical_adjustment.powi(2) + floor)
    }

    /// The tilt geometry ([`Observability`]).
    pub fn observability(&self) -> Observability {
        let n = self.postures.len().max(1) as f64;
        let mean = self
            .postures
            .iter()
            .fold(Vector3::zeros(), |a, p| a + p.u_t)
            .try_normalize(0.0)
            .unwrap_or_else(Vector3::z);
        let mut scatter = Matrix3::zeros();
        let mut sum_sq = 0.0;
        let mut info = Matrix3::zeros();
        for p in &self.postures {
            let d = p.u_t - mean * mean.dot(&p.u_t);
            scatter += d * d.transpose();
            sum_sq += d.norm_squared();
            info += Matrix3::identity() - p.u_t * p.u_t.transpose();
        }
        if self.mechanical.is_some() {
            // The mechanical pair carries u_T = e_z with weight σ_I² / σ_ca².
            let w = self.mechanical_weight();
            let e = Vector3::z();
            info += (Matrix3::identity() - e * e.transpose()) * w;
        }
        let ev = sym3_eigenvalues(&scatter);
        let e = [(ev[2].max(0.0) / n).sqrt(), (ev[1].max(0.0) / n).sqrt()];
        let iev = sym3_eigenvalues(&info);
        let lmax = iev[2];
        let lmin = iev[0].max(0.0);
        let condition = if lmin > 0.0 {
            lmax / lmin
        } else {
            f64::INFINITY
        };
        let yaw_sigma_floor = if lmin > 0.0 {
            self.reading_sigma / lmin.sqrt()
        } else {
            f64::INFINITY
        };
        Observability {
            tilt_spread: (sum_sq / n).sqrt(),
            principal_spreads: [e[1], e[0]],
            condition,
            yaw_sigma_floor,
        }
    }

    /// Refuses problems whose postures cannot determine R_TI at all.
    pub(crate) fn check_common(
        &self,
        backend: &'static str,
        needed: usize,
    ) -> Result<Observability, CalibrationError> {
        if self.postures.len() < needed {
            return Err(CalibrationError::TooFewPostures {
                backend,
                needed,
                got: self.postures.len(),
            });
        }
        let obs = self.observability();
        if !(obs.tilt_spread >= MIN_TILT_SPREAD) {
            return Err(CalibrationError::Degenerate(
                super::warning::DegeneracyReason::OneTilt {
                    spread: obs.tilt_spread,
                    threshold: MIN_TILT_SPREAD,
                },
            ));
        }
        Ok(obs)
    }
}

/// The dataset's sensor, with the σ of an inclinometer reading `(α, β)` set to
/// `noise.inclinometer` (the noise model's σ of that reading); any other sensor as it is.
fn inclinometer_sigma<S: CalibrationSensor>(sensor: S, noise: &NoiseModel) -> S {
    let mut s = sensor;
    let any: &mut dyn std::any::Any = &mut s;
    if let Some(inc) = any.downcast_mut::<Inclinometer>() {
        inc.sigma = noise.inclinometer;
    } else if let Some(crate::sensors::TiltSensorKind::Inclinometer(inc)) =
        any.downcast_mut::<crate::sensors::TiltSensorKind>()
    {
        inc.sigma = noise.inclinometer;
    }
    s
}

/// Checks a 3×3 covariance: finite, symmetric, positive semidefinite (to round-off).
fn check_covariance3(c: &Matrix3<f64>) -> Result<(), Invalid> {
    if c.iter().any(|x| !x.is_finite()) {
        return Err(Invalid::NotFinite { what: "covariance" });
    }
    let scale = c.amax();
    let asym = (c - c.transpose()).amax();
    if asym > 1e-9 * scale.max(f64::MIN_POSITIVE) {
        return Err(Invalid::NotSymmetric {
            what: "covariance",
            asymmetry: asym,
        });
    }
    let e = sym3_eigenvalues(&((c + c.transpose()) * 0.5));
    if e[0] < -1e-12 * scale {
        return Err(Invalid::NotPositiveSemidefinite {
            what: "covariance",
            eigenvalue: Some(e[0]),
        });
    }
    Ok(())
}

/// A square root `L` of a covariance (`Σ = L Lᵀ`): the element-wise root of a diagonal
/// one, else its Cholesky factor (with a jitter of 1e-14 of its scale for a singular
/// one), else `V √Λ` from its eigen-decomposition.
fn sqrt_factor(c: &DMatrix<f64>) -> DMatrix<f64> {
    let m = c.nrows();
    let diagonal = (0..m).all(|i| (0..m).all(|j| i == j || c[(i, j)] == 0.0));
    if diagonal {
        return DMatrix::from_fn(m, m, |i, j| {
            if i == j {
                c[(i, i)].max(0.0).sqrt()
            } else {
                0.0
            }
        });
    }
    let scale = c.amax();
    if let Some(ch) = (c + DMatrix::identity(m, m) * (1e-14 * scale)).cholesky() {
        return ch.l();
    }
    let e = nalgebra::SymmetricEigen::new(c.clone());
    let mut v = e.eigenvectors;
    for (j, lam) in e.eigenvalues.iter().enumerate() {
        let r = lam.max(0.0).sqrt();
        for i in 0..m {
            v[(i, j)] *= r;
        }
    }
    v
}
