//! Receiver positioning from several transmitters of known pose: the calculation engine
//! of a wMPS network ([`doc::model`, "Rotary-laser transmitter"](crate::doc::model#rotary-laser-transmitter); paper eq. 6).
//!
//! A receiver at `p_H` is swept by fan `m` of transmitter `j` (pose `p_T = R_j p_H +
//! t_j`) at the scan angle `θ_jm`. The plane of that fan at that angle, seen in H, is
//!
//! ```text
//! n_H · p_H + e = 0,   n_H = R_jᵀ Rz(θ_jm) n_m,   e = (Rz(θ_jm) n_m) · t_j + d_m
//! ```
//!
//! (paper eq. 6 carried from T to H). [`locate`] intersects these planes by linear
//! least squares (three or more planes from two or more transmitters), then refines
//! the position by maximum likelihood: Gauss–Newton on the three coordinates,
//! minimising `Σ (θ_jm − θ̂_jm(p_H))² / σ_j²` with the angle residuals wrapped to
//! (−π, π] and the analytic gradient `∂θ̂/∂p_H = R_jᵀ ∂θ/∂p_T`.
//!
//! Each transmitter is any [`SweepModel`]: the planes of the linear intersection are its
//! [`local_plane`](SweepModel::local_plane)s at the observed angles (fitted to its swept
//! surface where it has none; for a curved sweep the start is approximate and
//! Gauss–Newton corrects it), and the refinement uses
//! [`scan_angle_with_gradient`](SweepModel::scan_angle_with_gradient) — or the flat-fan
//! kernel for a model that declares its fans flat ([`SweepModel::flat_fans`]). Any
//! number of fans per transmitter (the angles of a [`Sighting`] are any
//! `AsRef<[Option<f64>]>`).
//! The report carries the 3×3 covariance `(JᵀWJ)⁻¹` (scan-angle noise; the
//! transmitters' poses are taken as exact).
//!
//! The refinement runs on the crate's least-squares engine ([`crate::lsq`]), with the
//! same results to the bit as the hand-rolled loop it replaced. One receiver from four
//! transmitters takes about 9.0 thousand instructions (callgrind on
//! `benches/resection_profile.rs`, mode `pos`; `cargo bench --bench resection` for the
//! time): with flat fans the inner loop computes no transcendental function (the small
//! residuals are wrapped by the `atan` series).
//!
//! ```
//! use wmps::frames::{Pose, Rotation, H, T};
//! use wmps::positioning::{locate, PositioningOptions, Sighting};
//! use wmps::sensors::{FanTransmitter, SweepModel};
//! let tx = FanTransmitter::typical();
//! let poses: Vec<Pose<H, T>> = [(0.0, 0.0, 0.3), (6.0, 0.0, 2.0), (0.0, 6.0, -1.5)]
//!     .iter()
//!     .map(|&(x, y, yaw)| {
//!         let r: Rotation<H, T> = Rotation::from_euler_zyx(0.0, 0.0, yaw);
//!         Pose::new(r, -(r.matrix() * nalgebra::Vector3::new(x, y, 0.0)))
//!     })
//!     .collect();
//! let receiver = nalgebra::Vector3::new(2.5, 3.0, 0.8);
//! let sightings: Vec<Sighting> = poses
//!     .iter()
//!     .map(|pose| {
//!         let p_t = pose.transform(&receiver);
//!         Sighting {
//!             transmitter: &tx,
//!             pose: *pose,
//!             angles: [tx.scan_angle(0, &p_t).ok(), tx.scan_angle(1, &p_t).ok()],
//!             pose_covariance: None,
//!         }
//!     })
//!     .collect();
//! let report = locate(&sightings, &PositioningOptions::default())?;
//! assert!((report.position.coords() - receiver).norm() < 1e-9);
//! # Ok::<(), wmps::positioning::PositioningError>(())
//! ```

// `!(x > 0.0)` rejects NaN as well as non-positive values: on purpose throughout.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::kernel::{model_plane, model_residual, name_fan, Fan, Seen};
use crate::frames::{Point, Pose, H, T};
use crate::lsq;
use crate::lsq::dense::Cholesky;
use crate::sensors::{SensorError, SweepModel};
use crate::termination::Termination;
use nalgebra::{Matrix3, Matrix6, Vector3};
use std::f64::consts::TAU;
use std::ops::ControlFlow;
use thiserror::Error;

/// The fewest transmitters: the planes of one transmitter all pass (nearly) through
/// its centre, so they cannot fix a point along the line to it.
pub const MIN_TRANSMITTERS: usize = 2;

/// The fewest planes: three coordinates.
pub const MIN_PLANES: usize = 3;

/// Errors of positioning: the solve could not run. Each names the item and the reason.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum PositioningError {
    /// Fewer transmitters with at least one angle than needed.
    #[error("positioning: {got} transmitters saw the receiver, at least {needed} needed")]
    TooFewTransmitters {
        /// Needed ([`MIN_TRANSMITTERS`]).
        needed: usize,
        /// Given.
        got: usize,
    },
    /// Fewer planes (scan angles) than needed.
    #[error("positioning: {got} swept planes, at least {needed} needed")]
    TooFewPlanes {
        /// Needed ([`MIN_PLANES`]).
        needed: usize,
        /// Given.
        got: usize,
    },
    /// The planes are nearly parallel: they do not fix the point.
    #[error("positioning: the swept planes are nearly parallel (condition number {condition:.3e} exceeds {threshold:.1e})")]
    NearParallelPlanes {
        /// The condition number of the stacked plane normals, `√(λ_max / λ_min)` of
        /// `Σ n nᵀ`.
        condition: f64,
        /// The threshold ([`PositioningOptions::max_condition`]).
        threshold: f64,
    },
    /// A value is NaN or infinite.
    #[error("positioning: {item} is not a finite number")]
    NonFinite {
        /// What (e.g. "scan angle of fan 1 of transmitter 2").
        item: String,
    },
    /// A scan angle outside `[0, 2π)`.
    #[error("positioning: transmitter {}, fan {}: scan angle {angle} rad is outside [0, 2π)", .transmitter + 1, .fan + 1)]
    AngleOutOfRange {
        /// Index of the sighting (0-based; messages count from 1).
        transmitter: usize,
        /// The fan (0-based).
        fan: usize,
        /// The angle.
        angle: f64,
    },
    /// At an iterate a fan cannot reach the receiver, or the transmitter lacks a fan.
    #[error("positioning: transmitter {}: {source}", .transmitter + 1)]
    Sensor {
        /// Index of the sighting (0-based; messages count from 1).
        transmitter: usize,
        /// The sensor model's error.
        #[source]
        source: SensorError,
    },
    /// An option that cannot be used.
    #[error("positioning: option {option} = {value} is invalid: {reason}")]
    InvalidOptions {
        /// The option's name.
        option: &'static str,
        /// Its value.
        value: f64,
        /// Why.
        reason: &'static str,
    },
}

/// What one transmitter saw of the receiver.
///
/// The transmitter is any [`SweepModel`] (`dyn`, so that one network can mix models;
/// a model with flat fans is evaluated by the flat-fan kernel, without a virtual call
/// in the iterations). Generic over the container of its scan angles `A`: by default
/// the first two fans' `[Option<f64>; 2]`; any `AsRef<[Option<f64>]>`, e.g.
/// `[Option<f64>; 3]` or a `Vec`, for more fans.
pub struct Sighting<'a, A = [Option<f64>; 2]> {
    /// The transmitter's model.
    pub transmitter: &'a dyn SweepModel,
    /// Its pose, `p_T = R_HT p_H + t_HT` (from resection).
    pub pose: Pose<H, T>,
    /// The scan angle of each of its fans in fan order, radians in `[0, 2π)`; `None`
    /// where that fan was not seen.
    pub angles: A,
    /// The 6×6 covariance of the pose, `(δ, ε)` with `R ← exp([δ]×) R` (δ in T) and
    /// `t ← t + ε` — as [`ResectionReport::covariance`](crate::calibration::ResectionReport)
    /// gives it; `None` treats the pose as exact.
    pub pose_covariance: Option<Matrix6<f64>>,
}

impl<A: Clone> Clone for Sighting<'_, A> {
    fn clone(&self) -> Self {
        Self {
            transmitter: self.transmitter,
            pose: self.pose,
            angles: self.angles.clone(),
            pose_covariance: self.pose_covariance,
        }
    }
}

impl<A: Copy> Copy for Sighting<'_, A> {}

impl<A: std::fmt::Debug> std::fmt::Debug for Sighting<'_, A> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Sighting")
            .field("pose", &self.pose)
            .field("angles", &self.angles)
            .finish_non_exhaustive()
    }
}

/// Settings of [`locate`]. Every default is documented with its reason.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositioningOptions {
    /// 1σ of a scan angle, radians, for every transmitter; `None` (the default) takes
    /// each transmitter's own
    /// [`scan_angle_sigma`](SweepModel::scan_angle_sigma).
    pub scan_angle_sigma: Option<f64>,
    /// Iteration limit of Gauss–Newton. Default 20: from the linear intersection it
    /// converges in 2–3 iterations.
    pub max_iterations: usize,
    /// Gauss–Newton stops when a step is shorter than this, metres. Default 1e-10 m
    /// (0.1 nm, far below any receiver's resolution).
    pub step_tolerance: f64,
    /// The largest condition number `√(λ_max / λ_min)` of `Σ n nᵀ` (unit plane normals)
    /// accepted. Default 1e6: the position error is about the condition number times
    /// the plane noise (~20 µm at 5 m), so beyond it the point is lost along the weak
    /// direction (and `Σ n nᵀ` has lost 12 of its 16 digits).
    pub max_condition: f64,
}

impl Default for PositioningOptions {
    fn default() -> Self {
        Self {
            scan_angle_sigma: None,
            max_iterations: 20,
            step_tolerance: 1e-10,
            max_condition: 1e6,
        }
    }
}

impl PositioningOptions {
    fn validate(&self) -> Result<(), PositioningError> {
        let bad = |option, value, reason| {
            Err(PositioningError::InvalidOptions {
                option,
                value,
                reason,
            })
        };
        if let Some(s) = self.scan_angle_sigma {
            if !(s > 0.0 && s.is_finite()) {
                return bad("scan_angle_sigma", s, "must be positive and finite");
            }
        }
        if self.max_iterations == 0 {
            return bad("max_iterations", 0.0, "must be at least 1");
        }
        if !(self.step_tolerance > 0.0 && self.step_tolerance.is_finite()) {
            return bad(
                "step_tolerance",
                self.step_tolerance,
                "must be positive and finite",
            );
        }
        if !(self.max_condition >= 1.0) {
            return bad("max_condition", self.max_condition, "must be at least 1");
        }
        Ok(())
    }
}

/// The residual of one scan angle at the solved position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneResidual {
    /// Index of the sighting.
    pub transmitter: usize,
    /// The fan (0-based).
    pub fan: usize,
    /// `wrap(θ_obs − θ̂)`, radians in (−π, π].
    pub angle: f64,
    /// The signed distance of the position from the swept plane,
    /// `(Rz(θ_obs) n_m) · p_T + d_m`, metres (paper eq. 6): from the model's local
    /// plane at the observed angle (a fitted one where it has none; NaN where none
    /// could be had).
    pub distance: f64,
}

/// The result of [`locate`].
#[derive(Debug, Clone, PartialEq)]
pub struct PositionReport {
    /// The receiver's position in H.
    pub position: Point<H>,
    /// Its 3×3 covariance, m²: the scan-angle part `(JᵀWJ)⁻¹` plus, for every
    /// sighting with a pose covariance, `A_j Σ_pose,j A_jᵀ` with
    /// `A_j = −(JᵀWJ)⁻¹ Σ w ∂θ̂/∂p (∂θ̂/∂pose_j)` — first order.
    pub covariance: Matrix3<f64>,
    /// The scan-angle part alone, `(JᵀWJ)⁻¹`.
    pub covariance_scan: Matrix3<f64>,
    /// The position of the linear intersection of the planes (the start).
    pub linear: Point<H>,
    /// The condition number of the planes, `√(λ_max / λ_min)` of `Σ n nᵀ`.
    pub condition: f64,
    /// Every scan angle's residual, in the order given.
    pub residuals: Vec<PlaneResidual>,
    /// Rms of the angle residuals, radians.
    pub rms_residual: f64,
    /// Gauss–Newton iterations.
    pub iterations: usize,
    /// How Gauss–Newton ended.
    pub termination: Termination,
}

/// How a plane's scan angle is computed: the fast flat-fan kernel where the model
/// declares its fans flat ([`SweepModel::flat_fans`]), else the model itself.
enum Sweep<'a> {
    Flat(Fan<'a>),
    Model(&'a dyn SweepModel),
}

/// One swept plane, validated.
struct Plane<'a> {
    transmitter: usize,
    fan_index: usize,
    sweep: Sweep<'a>,
    r: Matrix3<f64>,
    t: Vector3<f64>,
    /// The observed angle with its cosine and sine.
    seen: Seen,
    /// The plane `(n, d)` of the fan at the observed angle, in T, where there is one.
    local: Option<(Vector3<f64>, f64)>,
    weight: f64,
    /// Residual and gradient `∂θ̂/∂p_H` at the last evaluation.
    res: f64,
    grad: Vector3<f64>,
}

impl Plane<'_> {
    /// `wrap(θ_obs − θ̂)` and `∂θ̂/∂p_T` at `p_T`.
    #[inline]
    fn residual(&self, p_t: &Vector3<f64>) -> Result<(f64, Vector3<f64>), SensorError> {
        match &self.sweep {
            Sweep::Flat(fan) => fan.residual(self.fan_index, &self.seen, p_t),
            Sweep::Model(tx) => model_residual(*tx, self.fan_index, &self.seen, p_t),
        }
        .map_err(|e| name_fan(self.fan_index, p_t, e))
    }
}

use crate::linalg::sym3_eigenvalues;

/// The settings of positioning's Gauss–Newton on the engine: λ = 0 throughout (an
/// accepted step keeps it at 0), every step that can be evaluated taken
/// ([`lsq::Acceptance::Always`]), a step shorter than `step_tolerance` (strictly: the
/// engine's test is `≤`, so its tolerance is the largest double below) is convergence
/// and is applied without a new evaluation.
#[inline]
fn gn_options(options: &PositioningOptions) -> lsq::Options {
    lsq::Options {
        max_iterations: options.max_iterations,
        initial_damping: 0.0,
        damping_update: lsq::DampingUpdate::Factors {
            decrease: 0.5,
            increase: 10.0,
            min: 0.0,
            restart: 1.0,
        },
        acceptance: lsq::Acceptance::Always,
        scaling: lsq::Scaling::Identity,
        step_tolerance: f64::from_bits(options.step_tolerance.to_bits() - 1),
        apply_converged_step: true,
        ..lsq::Options::default()
    }
}

/// Positioning's Gauss–Newton as a problem of the engine. Its residuals are `−r` with
/// `r = wrap(θ_obs − θ̂)` and Jacobian `J = ∂θ̂/∂p_H`, so the engine's `g = −JᵀWr` and
/// its step `−N⁻¹ g` is the step `N⁻¹ JᵀWr` of the normal equations (negation is exact:
/// the same bits). Every evaluation is accepted, so the planes' residuals and gradients
/// are always the current point's. A sensor error is stored (`error`) and the solve is
/// stopped by the observer; the evaluation at the point reached by the last iteration
/// (`limit`, the start's being the first) is not made (`at_limit`): `locate` applies
/// that step itself, keeping the previous normal matrix.
struct GaussNewton<'p, 'a> {
    planes: &'p mut [Plane<'a>],
    evaluations: usize,
    limit: usize,
    at_limit: bool,
    error: Option<PositioningError>,
}

impl lsq::LeastSquares<3> for GaussNewton<'_, '_> {
    type Param = Vector3<f64>;

    // Out of line (callgrind: inlined into `locate`, its plane kernel was not).
    #[inline(never)]
    fn normal_equations(&mut self, p: &Vector3<f64>) -> Option<lsq::NormalEquations<3>> {
        self.evaluations += 1;
        if self.evaluations == self.limit {
            self.at_limit = true;
            return None;
        }
        // The upper triangle of n (xx, xy, xz, yy, yz, zz), mirrored below.
        let mut nu = [0.0f64; 6];
        let mut b = Vector3::zeros();
        let mut cost = 0.0;
        for pl in self.planes.iter_mut() {
            let p_t = pl.r * p + pl.t;
            let (res, g_t) = match pl.residual(&p_t) {
                Ok(x) => x,
                Err(source) => {
                    self.error = Some(PositioningError::Sensor {
                        transmitter: pl.transmitter,
                        source,
                    });
                    return None;
                }
            };
            pl.res = res;
            let g = pl.r.tr_mul(&g_t);
            pl.grad = g;
            let wg = g * pl.weight;
            nu[0] += wg.x * g.x;
            nu[1] += wg.x * g.y;
            nu[2] += wg.x * g.z;
            nu[3] += wg.y * g.y;
            nu[4] += wg.y * g.z;
            nu[5] += wg.z * g.z;
            b += wg * res;
            cost += pl.weight * res * res;
        }
        let n = Matrix3::new(
            nu[0], nu[1], nu[2], nu[1], nu[3], nu[4], nu[2], nu[4], nu[5],
        );
        Some(lsq::NormalEquations::new(n, -b, cost))
    }

    /// The converged step applied without a new evaluation: the residuals follow to
    /// first order (`r ← r − g·dx`, exact to `O(dx²)`); the gradients are kept.
    #[inline]
    fn apply_first_order(&mut self, dx: &Vector3<f64>) {
        for pl in self.planes.iter_mut() {
            pl.res -= pl.grad.dot(dx);
        }
    }
}

/// The position of a receiver in H from its scan angles on two or more transmitters of
/// known pose: linear intersection of the swept planes, then maximum likelihood
/// (module docs).
///
/// # Requirements
/// At least [`MIN_TRANSMITTERS`] sightings with an angle and [`MIN_PLANES`] angles in
/// all, from planes that are not nearly parallel.
///
/// # Reference
/// Paper eq. 6 (the swept plane); [`doc::model`, "Rotary-laser transmitter"](crate::doc::model#rotary-laser-transmitter).
///
/// # Errors
/// Invalid options; a non-finite pose or angle; an angle outside `[0, 2π)`; an angle
/// for a fan the transmitter lacks; too few transmitters or planes; nearly parallel
/// planes (the condition number and its threshold); a fan that cannot reach an
/// iterate.
pub fn locate<A: AsRef<[Option<f64>]>>(
    sightings: &[Sighting<'_, A>],
    options: &PositioningOptions,
) -> Result<PositionReport, PositioningError> {
    options.validate()?;
    let mut planes: Vec<Plane<'_>> = Vec::with_capacity(2 * sightings.len());
    let mut transmitters = 0;
    for (j, s) in sightings.iter().enumerate() {
        let r = *s.pose.rotation.matrix();
        let t = s.pose.translation;
        if r.iter().chain(t.iter()).any(|x| !x.is_finite()) {
            return Err(PositioningError::NonFinite {
                item: format!("pose of transmitter {j}"),
            });
        }
        let sigma = match options.scan_angle_sigma {
            Some(x) => x,
            None => s.transmitter.scan_angle_sigma(),
        };
        let mut any = false;
        let nf = s.transmitter.fan_count();
        let flat = s.transmitter.flat_fans().filter(|f| f.len() == nf);
        for (m, angle) in s.angles.as_ref().iter().enumerate() {
            let Some(a) = *angle else { continue };
            if !a.is_finite() {
                return Err(PositioningError::NonFinite {
                    item: format!("scan angle of fan {m} of transmitter {j}"),
                });
            }
            if !(0.0..TAU).contains(&a) {
                return Err(PositioningError::AngleOutOfRange {
                    transmitter: j,
                    fan: m,
                    angle: a,
                });
            }
            if !(sigma > 0.0 && sigma.is_finite()) {
                return Err(PositioningError::InvalidOptions {
                    option: "scan_angle_sigma (of the transmitter)",
                    value: sigma,
                    reason: "must be positive and finite",
                });
            }
            if m >= nf {
                return Err(PositioningError::Sensor {
                    transmitter: j,
                    source: SensorError::NoSuchFan { fan: m, count: nf },
                });
            }
            // The cosine and sine of the angle only where the flat kernel reads them.
            let (seen, sweep, local) = match flat {
                Some(fans) => {
                    let seen = Seen::new(a);
                    let fan = Fan::new(&fans[m]);
                    (
                        seen,
                        Sweep::Flat(fan),
                        Some((fan.normal_at(seen.cs), fan.d)),
                    )
                }
                None => (
                    Seen::angle_only(a),
                    Sweep::Model(s.transmitter),
                    model_plane(s.transmitter, m, a),
                ),
            };
            planes.push(Plane {
                transmitter: j,
                fan_index: m,
                sweep,
                r,
                t,
                seen,
                local,
                weight: 1.0 / (sigma * sigma),
                res: 0.0,
                grad: Vector3::zeros(),
            });
            any = true;
        }
        transmitters += usize::from(any);
    }
    if transmitters < MIN_TRANSMITTERS {
        return Err(PositioningError::TooFewTransmitters {
            needed: MIN_TRANSMITTERS,
            got: transmitters,
        });
    }
    if planes.len() < MIN_PLANES {
        return Err(PositioningError::TooFewPlanes {
            needed: MIN_PLANES,
            got: planes.len(),
        });
    }
    // Linear intersection: n_H · p + e = 0.
    let mut ata = Matrix3::zeros();
    let mut atb = Vector3::zeros();
    for pl in &planes {
        let Some((a_t, d)) = pl.local else { continue };
        let n_h = pl.r.tr_mul(&a_t);
        let e = a_t.dot(&pl.t) + d;
        ata += n_h * n_h.transpose();
        atb -= n_h * e;
    }
    let ev = sym3_eigenvalues(&ata);
    let condition = if ev[0] > 0.0 {
        (ev[2] / ev[0]).sqrt()
    } else {
        f64::INFINITY
    };
    if !(condition <= options.max_condition) {
        return Err(PositioningError::NearParallelPlanes {
            condition,
            threshold: options.max_condition,
        });
    }
    let Some(ch) = Cholesky::new(&ata) else {
        return Err(PositioningError::NearParallelPlanes {
            condition: f64::INFINITY,
            threshold: options.max_condition,
        });
    };
    let linear = ch.solve(&atb);
    // Gauss–Newton on the three coordinates, on the crate's engine (see `GaussNewton`).
    let mut gn = GaussNewton {
        planes: &mut planes,
        evaluations: 0,
        limit: options.max_iterations.saturating_add(1),
        at_limit: false,
        error: None,
    };
    let mut failed = false;
    let solved = lsq::solve_inlined(&mut gn, linear, &gn_options(options), |it| {
        // A rejected step is a failed evaluation or factorisation: stop there.
        if it.accepted {
            ControlFlow::Continue(())
        } else {
            failed = true;
            ControlFlow::Break(())
        }
    });
    let (at_limit, error) = (gn.at_limit, gn.error.take());
    let near_parallel = || PositioningError::NearParallelPlanes {
        condition: f64::INFINITY,
        threshold: options.max_condition,
    };
    let sol = match solved {
        Ok(sol) => sol,
        Err(_) => return Err(error.unwrap_or_else(near_parallel)),
    };
    let n = sol.normal.hessian;
    let mut p = sol.x;
    // The step `locate` applies itself (at the iteration limit), if any.
    let mut last_step = None;
    let mut iterations = sol.iterations;
    let mut termination = sol.termination;
    if let Termination::StepSmall { step, .. } = termination {
        // The threshold as given (the engine's is the largest double below it).
        termination = Termination::StepSmall {
            step,
            threshold: options.step_tolerance,
        };
    }
    if failed {
        if at_limit {
            // The last iteration's step, applied without the evaluation the engine would
            // make at it: the normal matrix stays the previous point's and the residuals
            // follow to first order (as below), as Gauss–Newton did before the engine.
            let Some(chn) = Cholesky::new(&n) else {
                return Err(near_parallel());
            };
            let dx = chn.solve(&(-sol.normal.gradient));
            p += dx;
            last_step = Some(dx);
            iterations = options.max_iterations;
            termination = Termination::MaxIterations {
                limit: options.max_iterations,
            };
        } else {
            return Err(error.unwrap_or_else(near_parallel));
        }
    }
    let covariance_scan = n
        .try_inverse()
        .unwrap_or(Matrix3::from_element(f64::INFINITY));
    let covariance_scan = (covariance_scan + covariance_scan.transpose()) * 0.5;
    // Transmitter-pose uncertainty: ∂θ̂/∂(δ, ε) = g_Tᵀ [−[R p]×, I] for each plane.
    let mut covariance = covariance_scan;
    for (j, sg) in sightings.iter().enumerate() {
        let Some(cp) = sg.pose_covariance else {
            continue;
        };
        if cp.iter().any(|x| !x.is_finite()) {
            return Err(PositioningError::NonFinite {
                item: format!("pose covariance of transmitter {j}"),
            });
        }
        let mut acc = nalgebra::Matrix3x6::<f64>::zeros();
        for pl in planes.iter().filter(|pl| pl.transmitter == j) {
            let rp = pl.r * p;
            let g_t = pl.r * pl.grad; // back to T
            let d_delta = -(crate::frames::skew(&rp).transpose() * g_t);
            let mut jp = nalgebra::RowVector6::<f64>::zeros();
            for k in 0..3 {
                jp[k] = d_delta[k];
                jp[3 + k] = g_t[k];
            }
            acc += pl.grad * jp * pl.weight;
        }
        let a = -(covariance_scan * acc);
        covariance += a * cp * a.transpose();
    }
    let covariance = (covariance + covariance.transpose()) * 0.5;
    // Residuals at the final position: the last step (below tolerance, or the last
    // iteration's) is applied to them to first order, `r − g·dx`, exact to its square
    // (by `GaussNewton::apply_first_order` for a converged step, here for the last
    // iteration's).
    let mut sumsq = 0.0;
    let residuals: Vec<PlaneResidual> = planes
        .iter()
        .map(|pl| {
            let angle = match &last_step {
                Some(dx) => pl.res - pl.grad.dot(dx),
                None => pl.res,
            };
            sumsq += angle * angle;
            let p_t = pl.r * p + pl.t;
            PlaneResidual {
                transmitter: pl.transmitter,
                fan: pl.fan_index,
                angle,
                distance: pl.local.map_or(f64::NAN, |(n, d)| n.dot(&p_t) + d),
            }
        })
        .collect();
    Ok(PositionReport {
        position: Point::from_nalgebra(p),
        covariance,
        covariance_scan,
        linear: Point::from_nalgebra(linear),
        condition,
        rms_residual: (sumsq / planes.len() as f64).sqrt(),
        residuals,
        iterations,
        termination,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn gradient_matches_finite_differences() {
        use crate::frames::Rotation;
        use crate::sensors::FanTransmitter;
        let tx = FanTransmitter::typical();
        let pose: Pose<H, T> = Pose::new(
            Rotation::from_euler_zyx(0.01, 0.02, 0.4),
            Vector3::new(0.5, -1.0, 0.1),
        );
        let p = Vector3::new(3.0, 2.0, 0.5);
        for m in 0..2 {
            let fan = Fan::new(&tx.fan_planes()[m]);
            use crate::sensors::SweepModel;
            let r = *pose.rotation.matrix();
            let cs = fan.sweep(&pose.transform(&p)).unwrap();
            let g = r.tr_mul(&fan.gradient(cs, &pose.transform(&p)));
            let h = 1e-6;
            for k in 0..3 {
                let mut d = Vector3::zeros();
                d[k] = h;
                let a = tx.scan_angle(m, &pose.transform(&(p + d))).unwrap();
                let b = tx.scan_angle(m, &pose.transform(&(p - d))).unwrap();
                assert_relative_eq!((a - b) / (2.0 * h), g[k], epsilon = 1e-7);
            }
        }
    }
}
