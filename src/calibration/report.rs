//! The result of a rotation calibration, common to all backends.

use super::misfit::{model_test, Diagnostics, ItemStats, MlOutcome};
use super::problem::{CalibrationProblem, CalibrationSensor, Observability, WARN_TILT_SPREAD};
use super::warning::Warning;
use crate::frames::{EulerZyx, Rotation, I, T};
use crate::linalg::angle_between;
use crate::quality::ModelTest;
use crate::sensors::ARCSEC;
use crate::stats::chi2_sf;
use crate::termination::Termination;
use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};
use std::fmt;

/// The report warns when the yaw σ that the tilt sensor's noise alone implies exceeds
/// this (rad): one arc-minute, ten times the roll/pitch σ of a good calibration.
pub const WARN_YAW_SIGMA: f64 = 60.0 * ARCSEC;

/// 1σ of the ZYX Euler angles of R_TI, radians.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EulerSigma {
    /// σ of roll.
    pub roll: f64,
    /// σ of pitch.
    pub pitch: f64,
    /// σ of yaw.
    pub yaw: f64,
}

impl EulerSigma {
    /// The σ of the Euler angles of `r` from the 3×3 covariance of its left
    /// perturbation δ (in I): `J Σ Jᵀ` with `J = ∂(roll, pitch, yaw)/∂δ`. `None` at
    /// gimbal lock or for a non-finite covariance.
    pub fn from_covariance(r: &Rotation<T, I>, covariance: &Matrix3<f64>) -> Option<Self> {
        let j = r.euler_zyx().jacobian_left()?;
        let c = j * covariance * j.transpose();
        let s = |k: usize| {
            let v = c[(k, k)];
            (v >= 0.0 && v.is_finite()).then(|| v.sqrt())
        };
        Some(Self {
            roll: s(0)?,
            pitch: s(1)?,
            yaw: s(2)?,
        })
    }
}

/// An item that data snooping tests for a gross error.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[non_exhaustive]
pub enum TestedItem {
    /// Posture `n` (0-based index in the problem as first built,
    /// [`CalibrationProblem::posture_label`]): its tilt reading — or its `u_T`, which
    /// enters the same misfit.
    Posture(usize),
    /// The mechanical-adjustment reading.
    MechanicalAdjustment,
}

impl fmt::Display for TestedItem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TestedItem::Posture(n) => write!(f, "posture {}", n + 1),
            TestedItem::MechanicalAdjustment => f.write_str("the mechanical adjustment"),
        }
    }
}

/// The test of one item for a gross error, at the maximum-likelihood solution of the
/// data (quality.rs's method; Baarda 1968, Teunissen 2000).
///
/// With `v` the stacked misfits at the solution, `W` their weights, `Q_v` their
/// cofactor (`C − J H⁻¹ Jᵀ`) and `E` the rows of the item's 2-vector misfit:
///
/// ```text
///   T = (Eᵀ W v)ᵀ (Eᵀ W Q_v W E)⁻¹ (Eᵀ W v)        χ²_dof under the null
///   w_a = cᵀ W v / √(cᵀ W Q_v W c),   c = ∂ρ / ∂(reading axis a)   (N(0, 1))
///   r_a = σ_a² cᵀ W Q_v W c,           ∇_a = σ_a δ₀ / √r_a        (MDB, rad)
/// ```
///
/// `δ₀ = z_{1−α₀/2} + z_γ` with the per-item Šidák significance α₀ over all candidates
/// ([`crate::quality::minimal_detectable_bias`]); axis 0 is α, axis 1 is β (for
/// another sensor, its first two axes: ax, ay of an accelerometer). Every axis of the
/// reading — an accelerometer's az too — is tested in [`axes`](Self::axes).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct ItemTest {
    /// The item.
    pub item: TestedItem,
    /// `T`, the grouped (2-dof) statistic.
    pub statistic: f64,
    /// Its degrees of freedom (2; fewer where the fit cannot check a direction).
    pub dof: usize,
    /// `P(χ²_dof ≥ T)`.
    pub p_value: f64,
    /// Baarda's w of each reading axis (α, β): which axis a gross error is in.
    pub w: [f64; 2],
    /// Redundancy number of each reading axis, in [0, 1]: the share of an error in it
    /// that shows in the misfits.
    pub redundancy: [f64; 2],
    /// Minimal detectable bias of each reading axis, radians of reading.
    pub mdb: [f64; 2],
    /// `w`, redundancy and MDB of every axis of the reading, by name (the first two
    /// are [`w`](Self::w), [`redundancy`](Self::redundancy), [`mdb`](Self::mdb)).
    #[serde(default)]
    pub axes: AxisTests,
}

/// The per-axis tests of one item for every component of its reading (in the order
/// of [`SensorReading::AXES`](crate::sensors::SensorReading::AXES), at most
/// [`MAX_READING_AXES`](crate::sensors::MAX_READING_AXES)); entries from
/// [`count`](Self::count) on are unused. The formulas are [`ItemTest`]'s, with `c`
/// the column of the axis in `∂u_I/∂r`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct AxisTests {
    /// How many axes the reading has.
    pub count: usize,
    /// Baarda's w of each axis (NaN where the fit cannot check it).
    pub w: [f64; crate::sensors::MAX_READING_AXES],
    /// Redundancy number of each axis, in [0, 1].
    pub redundancy: [f64; crate::sensors::MAX_READING_AXES],
    /// Minimal detectable bias of each axis, in the reading's unit (rad, g).
    pub mdb: [f64; crate::sensors::MAX_READING_AXES],
    /// The axes' names ([`SensorReading::AXES`](crate::sensors::SensorReading::AXES));
    /// empty for a test read back from a file.
    #[serde(skip)]
    pub names: &'static [&'static str],
}

impl Default for AxisTests {
    fn default() -> Self {
        Self::untested(&[], 0)
    }
}

impl AxisTests {
    /// No axis tested yet: w NaN, redundancy 0, MDB infinite, for `count` axes named
    /// `names` (or unnamed).
    pub(crate) fn untested(names: &'static [&'static str], count: usize) -> Self {
        const N: usize = crate::sensors::MAX_READING_AXES;
        Self {
            count: count.min(N),
            w: [f64::NAN; N],
            redundancy: [0.0; N],
            mdb: [f64::INFINITY; N],
            names,
        }
    }

    /// The axis a gross error is most likely in, when one stands out: its index, the
    /// axis of the largest `|w|` when it exceeds every other tested axis's by 25 %.
    /// (With three axes behind a two-dimensional misfit their w are correlated — a
    /// bias in one moves the others' w too — so the margin is smaller than the
    /// factor 2 used between an inclinometer's two; where two axes' effects on the
    /// misfit are nearly parallel no axis is named.)
    pub fn dominant(&self) -> Option<usize> {
        let w = &self.w[..self.count];
        let (k, top) = w
            .iter()
            .enumerate()
            .filter(|(_, x)| x.is_finite())
            .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))?;
        w.iter()
            .enumerate()
            .filter(|&(j, x)| j != k && x.is_finite())
            .all(|(_, x)| top.abs() > 1.25 * x.abs())
            .then_some(k)
    }
}

impl ItemTest {
    fn from_stats(item: TestedItem, s: &ItemStats) -> Self {
        let p_value = match s.dof {
            0 => 1.0,
            2 => (-s.statistic.max(0.0) / 2.0).exp(),
            d => chi2_sf(s.statistic.max(0.0), d as f64),
        };
        Self {
            item,
            statistic: s.statistic,
            dof: s.dof,
            p_value,
            w: s.w,
            redundancy: s.redundancy,
            mdb: s.mdb,
            axes: s.axes,
        }
    }

    /// The reading axis the misfit points at, when one dominates (`|w|` twice every
    /// other's): `Some("α")` or `Some("β")` for an inclinometer (or a test without
    /// axis names); for another sensor, over every axis of its reading
    /// ([`AxisTests::dominant`]), the axis's name
    /// ([`SensorReading::AXES`](crate::sensors::SensorReading::AXES), e.g. "az").
    pub fn dominant_axis(&self) -> Option<&'static str> {
        let names = self.axes.names;
        if !names.is_empty() && names != ["alpha", "beta"] {
            return self.axes.dominant().and_then(|k| names.get(k).copied());
        }
        let (a, b) = (self.w[0].abs(), self.w[1].abs());
        if a > 2.0 * b {
            Some("α")
        } else if b > 2.0 * a {
            Some("β")
        } else {
            None
        }
    }
}

/// A gross error found by data snooping.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct Rejection {
    /// The item's test when it was found (before its removal).
    pub test: ItemTest,
    /// The Šidák critical value `T` exceeded ([`crate::quality::item_critical`]).
    pub critical: f64,
    /// The global test that failed.
    pub fit: ModelTest,
    /// Whether it was removed and the backend re-run ([`TestOptions::reject`](crate::quality::TestOptions));
    /// otherwise only named.
    pub removed: bool,
    /// Whether rejection was on ([`TestOptions::reject`](crate::quality::TestOptions)):
    /// with `removed` false, it was on but the calibration could not be made without
    /// the item.
    #[serde(default = "yes")]
    pub rejection_on: bool,
}

fn yes() -> bool {
    true
}

impl Rejection {
    /// The sentence for the user (1-based posture numbers): the `Display` of the
    /// rejection.
    pub fn message(&self) -> String {
        self.to_string()
    }
}

impl fmt::Display for Rejection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let test = &self.test;
        f.write_str("gross error in ")?;
        match test.item {
            TestedItem::Posture(_) => write!(f, "{}'s tilt reading (or its u_T)", test.item)?,
            TestedItem::MechanicalAdjustment => {
                f.write_str("the reading of the mechanical adjustment")?
            }
        }
        if let (TestedItem::Posture(_), Some(a)) = (test.item, test.dominant_axis()) {
            write!(f, ", mostly in {a}")?;
        }
        write!(
            f,
            ": T = {:.1} above {:.1} (w_α = {:.1}, w_β = {:.1}, model test {}){}",
            test.statistic,
            self.critical,
            test.w[0],
            test.w[1],
            self.fit,
            if self.removed {
                " — removed, calibration repeated"
            } else if self.rejection_on {
                " — not removed: without it the calibration cannot be made"
            } else {
                " — not removed (rejection off)"
            }
        )
    }
}

/// A calibration of the transmitter-to-inclinometer rotation.
///
/// Built only by the backends; every one carries its model test
/// ([`fit`](Self::fit)), its a-posteriori σ and the item tests of data snooping.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct CalibrationReport {
    /// The backend that produced it.
    pub backend: &'static str,
    /// `R_TI`: `p_I = R_TI · p_T`.
    pub rotation: Rotation<T, I>,
    /// Its ZYX Euler angles.
    pub euler: EulerZyx,
    /// Covariance of the left perturbation δ (in I) of R_TI, rad², where the backend
    /// has one: a priori, from the declared noise.
    pub covariance: Option<Matrix3<f64>>,
    /// 1σ of roll, pitch, yaw from [`covariance`](Self::covariance) (a priori).
    pub sigma: Option<EulerSigma>,
    /// The global model test of the data: `Ω = ρᵀ C⁻¹ ρ` of the stacked misfits
    /// `ρ_n = B_nᵀ (R u_T,n − u_I,n)` (and the mechanical pair), `C` their covariance
    /// under the declared noise (readings, resection, mechanical σ and the common
    /// errors' `G Σ_e Gᵀ`), at the maximum-likelihood rotation of the data (the
    /// `optimal` backend's, computed once per problem and shared by every backend's
    /// report); redundancy `2N (+2 with the mechanical adjustment) − 3`.
    /// For the `optimal` backend that rotation is its own estimate; another backend's
    /// estimate differs from it by its inefficiency, which is not a misfit of the data
    /// and is checked by [`ml_agreement`](Self::ml_agreement) instead.
    pub fit: ModelTest,
    /// The backend's estimate against the maximum-likelihood one of the same data:
    /// `d = log(R_b R_MLᵀ)` against `Cov(d) = Σ_b − Σ_ML` (Gauss–Markov: the ML estimate
    /// is uncorrelated with its difference from any other linear unbiased one), each
    /// principal variance floored at 0.1 of `Σ_ML`'s (see `AGREEMENT_FLOOR` in the source) so that a backend near the ML
    /// one tests `d` against round-off: `dᵀ Cov(d)⁻¹ d`, χ²₃ (conservatively).
    pub ml_agreement: ModelTest,
    /// `σ̂₀² Σ`: the a-posteriori covariance, [`covariance`](Self::covariance) scaled by
    /// the variance factor `σ̂₀² = Ω / r` of [`fit`](Self::fit).
    pub posterior_covariance: Option<Matrix3<f64>>,
    /// 1σ of roll, pitch, yaw from [`posterior_covariance`](Self::posterior_covariance):
    /// `σ̂₀ ×` [`sigma`](Self::sigma).
    pub posterior_sigma: Option<EulerSigma>,
    /// Per posture (in this problem's order), the test of its tilt reading for a
    /// gross error, its redundancy numbers and minimal detectable biases.
    pub posture_tests: Vec<ItemTest>,
    /// The same for the mechanical adjustment.
    pub mechanical_test: Option<ItemTest>,
    /// The critical value of the 2-dof item tests (Šidák over all candidates).
    pub item_critical: f64,
    /// Gross errors found by data snooping in [`calibrate`](crate::calibration::calibrate),
    /// in the order found (each removed, the backend re-run, unless rejection is off).
    pub rejections: Vec<Rejection>,
    /// Per posture, the angle (rad) between `R_TI u_T,n` and `u_I,n` (eq. 9's misfit).
    pub posture_residuals: Vec<f64>,
    /// For each posture of this report, its index in the problem as first built (the
    /// postures rejected are missing).
    pub posture_labels: Vec<usize>,
    /// The same for the mechanical-adjustment pair (`R_TI e_z` against `u_I,ca`).
    pub mechanical_residual: Option<f64>,
    /// Iterations of the backend (0 for a closed form).
    pub iterations: usize,
    /// The backend's final cost (its own objective).
    pub cost: f64,
    /// How the backend ended.
    pub termination: Termination,
    /// How well the postures' tilts determine the rotation.
    pub observability: Observability,
    /// Warnings a user should read (poorly determined yaw, a hard constraint that pins
    /// roll and pitch, a failed model test, a gross error found, …), typed; each one's
    /// `Display` is the sentence the CLI prints.
    pub warnings: Vec<Warning>,
    /// The optimality certificate, for a backend that gives one (`constrained`): whether
    /// the result is the global optimum of its cost, with the relaxation's gap.
    pub certificate: Option<crate::calibration::backends::Certificate>,
}

/// Below this the `ml_agreement` floors a principal variance of `Σ_b − Σ_ML` (relative
/// to `Σ_ML`'s): 0.1, so a backend within about 0.3 σ_ML of the ML estimate always
/// passes. A near-efficient robust backend (the Huber cost of `constrained`, 95 %
/// efficient: `Σ_b − Σ_ML ≈ 0.05 Σ_ML`) is nonlinear enough in its data that its
/// difference from ML is not described by so small a covariance (at the old floor of
/// 1e-4 it failed 12 % of clean runs at α = 5 %); a difference below 0.3 σ_ML is never
/// a confident wrong answer. Backends far from efficient (linear, a hard mechanical
/// constraint) have `Σ_b − Σ_ML` well above the floor and are tested as before.
const AGREEMENT_FLOOR: f64 = 0.1;

fn agreement(
    rotation: &Rotation<T, I>,
    covariance: Option<&Matrix3<f64>>,
    d: &Diagnostics,
    significance: f64,
    critical: f64,
) -> ModelTest {
    let (Some(cb), Some(cm)) = (covariance, d.ml_covariance.as_ref()) else {
        return ModelTest::new(0.0, 0, significance);
    };
    if d.ml_rotation == *rotation {
        // the ML estimate itself
        return model_test(0.0, 3, significance, critical);
    }
    let delta = d.ml_rotation.local(rotation);
    // Whiten by Σ_ML: z = L⁻¹ d, K = L⁻¹ Σ_b L⁻ᵀ − I.
    let Some(ch) = cm.cholesky() else {
        return ModelTest::new(f64::INFINITY, 3, significance);
    };
    let l = ch.l();
    let Some(li) = l.try_inverse() else {
        return ModelTest::new(f64::INFINITY, 3, significance);
    };
    let z = li * delta;
    let k = li * cb * li.transpose() - Matrix3::identity();
    let e = ((k + k.transpose()) * 0.5).symmetric_eigen();
    let mut t = 0.0;
    for i in 0..3 {
        let v = e.eigenvalues[i].max(AGREEMENT_FLOOR);
        t += e.eigenvectors.column(i).dot(&z).powi(2) / v;
    }
    model_test(t, 3, significance, critical)
}

impl CalibrationReport {
    /// Assembles a report: computes Euler angles, σ, residuals, the model test at the
    /// problem's maximum-likelihood rotation, the item tests, and the
    /// warnings the geometry and the tests call for.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn assemble<S: CalibrationSensor>(
        backend: &'static str,
        problem: &CalibrationProblem<S>,
        rotation: Rotation<T, I>,
        covariance: Option<Matrix3<f64>>,
        iterations: usize,
        cost: f64,
        termination: Termination,
        observability: Observability,
    ) -> Self {
        let ml = problem
            .ml()
            .ok()
            .filter(|ml| ml.solution.termination.converged());
        Self::build(
            backend,
            problem,
            rotation,
            covariance,
            iterations,
            cost,
            termination,
            observability,
            ml.as_ref().map(|ml| &ml.diagnostics),
        )
    }

    /// Assembles the report of the maximum-likelihood solution itself.
    pub(crate) fn assemble_ml<S: CalibrationSensor>(
        backend: &'static str,
        problem: &CalibrationProblem<S>,
        ml: &MlOutcome,
        covariance: Option<Matrix3<f64>>,
        observability: Observability,
    ) -> Self {
        let sol = &ml.solution;
        Self::build(
            backend,
            problem,
            sol.rotation,
            covariance,
            sol.iterations,
            sol.cost,
            sol.termination,
            observability,
            Some(&ml.diagnostics),
        )
    }

    #[allow(clippy::too_many_arguments)]
    fn build<S: CalibrationSensor>(
        backend: &'static str,
        problem: &CalibrationProblem<S>,
        rotation: Rotation<T, I>,
        covariance: Option<Matrix3<f64>>,
        iterations: usize,
        cost: f64,
        termination: Termination,
        observability: Observability,
        d: Option<&Diagnostics>,
    ) -> Self {
        let r = rotation.matrix();
        let posture_residuals = problem
            .postures()
            .iter()
            .map(|p| angle_between(&(r * p.u_t), &p.u_i.direction))
            .collect();
        let mechanical_residual = problem
            .mechanical()
            .map(|m| angle_between(&r.column(2).into_owned(), &m.direction));
        let sigma = covariance.and_then(|c| EulerSigma::from_covariance(&rotation, &c));
        let alpha = problem.tests().significance;
        let mut warnings = Vec::new();
        if observability.tilt_spread < WARN_TILT_SPREAD {
            warnings.push(Warning::SmallTiltSpread {
                spread: observability.tilt_spread,
                threshold: WARN_TILT_SPREAD,
            });
        }
        if observability.tilt_spread >= WARN_TILT_SPREAD
            && observability.yaw_sigma_floor > WARN_YAW_SIGMA
        {
            warnings.push(Warning::PoorlyDeterminedYaw {
                sigma_yaw: observability.yaw_sigma_floor,
                threshold: WARN_YAW_SIGMA,
                sensor: problem.sensor().name(),
            });
        }
        if !termination.converged() {
            warnings.push(Warning::NotConverged {
                backend,
                termination,
            });
        }
        let (fit, ml_agreement, posture_tests, mechanical_test, item_critical) = match d {
            Some(d) => (
                d.fit,
                agreement(
                    &rotation,
                    covariance.as_ref(),
                    d,
                    alpha,
                    problem.test_constants().agreement_critical,
                ),
                d.items
                    .iter()
                    .enumerate()
                    .map(|(k, s)| {
                        ItemTest::from_stats(TestedItem::Posture(problem.posture_label(k)), s)
                    })
                    .collect(),
                d.mechanical
                    .as_ref()
                    .map(|s| ItemTest::from_stats(TestedItem::MechanicalAdjustment, s)),
                d.critical,
            ),
            None => {
                warnings.push(Warning::NoModelTest);
                (
                    ModelTest::new(f64::NAN, 0, alpha),
                    // not made: reported as failed, never as a pass
                    ModelTest::new(f64::NAN, 0, alpha),
                    Vec::new(),
                    None,
                    f64::NAN,
                )
            }
        };
        if !fit.passed && d.is_some() {
            warnings.push(Warning::ModelTestFailed(fit));
        }
        if !ml_agreement.passed {
            warnings.push(Warning::MlDisagreement {
                backend,
                angle: d.map_or(f64::NAN, |d| d.ml_rotation.angle_to(&rotation)),
                test: ml_agreement,
            });
        }
        let factor = fit.variance_factor;
        let posterior_covariance = covariance
            .filter(|_| factor.is_finite())
            .map(|c| c * factor);
        let posterior_sigma =
            posterior_covariance.and_then(|c| EulerSigma::from_covariance(&rotation, &c));
        Self {
            backend,
            rotation,
            euler: rotation.euler_zyx(),
            covariance,
            sigma,
            fit,
            ml_agreement,
            posterior_covariance,
            posterior_sigma,
            posture_tests,
            mechanical_test,
            item_critical,
            rejections: Vec::new(),
            posture_residuals,
            posture_labels: (0..problem.postures().len())
                .map(|k| problem.posture_label(k))
                .collect(),
            mechanical_residual,
            iterations,
            cost,
            termination,
            observability,
            warnings,
            certificate: None,
        }
    }
}
