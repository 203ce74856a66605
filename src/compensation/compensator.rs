//! Eq. 15 and its heading gauges, the position correction about a pivot, and the
//! uncertainty of the compensated tilt.

use super::CompensationError;
use crate::frames::{skew, Point, Rotation, H, I, T};
use crate::sensors::{Inclinometer, SensorError, SensorReading, TiltReading, TiltSensorModel};
use crate::Invalid;
use nalgebra::{DMatrix, Matrix3, SymmetricEigen, Vector3};
use serde::{Deserialize, Serialize};

/// How the rotation about the vertical — which no tilt sensor sees — is fixed in the
/// compensated `R_HT,new` ([`doc::model`, "Compensation"](crate::doc::model#compensation)).
///
/// Both gauges give the same tilt: `u_T,new = R_HT,new e_z = R_TIᵀ u_I,new` whenever the
/// reference is consistent with the calibration (`R_TI u_T,old = u_I,old`), and both
/// leave `R_HT` unchanged when the reading does not change. They differ only in the
/// heading, by a second-order amount: of the order of the product of the two tilt
/// components, 0.2–2″ for a 0.5° tilt change depending on the geometry (measured in
/// this crate's tests; [`doc::model`](crate::doc::model#compensation) quotes ≈ 0.2″). Which heading is nearer the truth
/// depends on how the stand moves: for a stand that tilts about a horizontal hinge
/// without turning, [`NoTwist`](HeadingGauge::NoTwist) is exact (the whole `R_HT`, not
/// only its tilt).
///
/// Both are `R_HT,new = R_TIᵀ · ΔR_I · R_TI · R_HT,old` (paper eq. 15 in [`doc::model`](crate::doc::model#compensation)'s
/// form) with a different `ΔR_I` carrying `u_I,old` to `u_I,new`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[non_exhaustive]
pub enum HeadingGauge {
    /// Paper eq. 15: the old and new inclinometer attitudes share one heading ψ,
    /// `ΔR_I = R_HI,new(ψ) · R_HI,old(ψ)ᵀ` with `R_HI(ψ) = Ry(γ) Rx(θ) Rz(ψ)` (eq. 2–3);
    /// ψ cancels, so ψ = 0 is used. The default: it is the paper's method.
    #[default]
    SameHeading,
    /// No twist: `ΔR_I` is the smallest rotation carrying `u_I,old` to `u_I,new`,
    /// `ΔR_I = I + [v]× + [v]×² / (1 + c)`, `v = u_I,old × u_I,new`,
    /// `c = u_I,old · u_I,new`. Seen in H this is the smallest rotation of the body that
    /// produces the new tilt: `R_TH,new = Q · R_TH,old` with `Q` about a horizontal axis
    /// of H (the axis of `ΔR_I`, `∝ u_I,old × u_I,new`, is orthogonal to the up
    /// vector), i.e. the stand tilts about a horizontal hinge and does not turn.
    NoTwist,
}

/// The heading of a compensated orientation: never observed by the tilt sensor, so
/// fixed by a gauge. The report says so rather than pretending otherwise (paper
/// section 6: yaw is not compensated).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[non_exhaustive]
pub enum HeadingStatus {
    /// The heading is not observed; it is that of the reference, carried by `gauge`.
    NotObserved {
        /// The gauge that fixed it.
        gauge: HeadingGauge,
    },
}

/// The state at network calibration: the transmitter's orientation (from resection)
/// and the tilt-sensor reading taken then (paper section 4, `(C_T)_old`,
/// `α_old, β_old` for the inclinometer, the default reading type `R`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceState<R = TiltReading> {
    /// `R_HT,old`: `v_T = R_HT,old · v_H`.
    pub rotation: Rotation<H, T>,
    /// The reading then: `(α, β)_old` in radians for the inclinometer.
    pub reading: R,
    /// `t_HT,old` (metres), needed only for the position correction about a pivot.
    pub translation: Option<Vector3<f64>>,
}

/// Settings of a [`Compensator`] over the tilt sensor `S`. The defaults: the paper's
/// gauge, no position correction, the sensor's default (for the [`doc::model`](crate::doc::model#compensation) inclinometer
/// ±10°, σ = 2″).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CompensatorOptions<S = Inclinometer> {
    /// The heading gauge. Default [`HeadingGauge::SameHeading`] (eq. 15).
    pub gauge: HeadingGauge,
    /// The point of H the stand tilts about (the levelling base below the spin axis).
    /// `None` (the default): position correction off, the translation is not
    /// compensated. Needs [`ReferenceState::translation`].
    pub pivot: Option<Point<H>>,
    /// The tilt sensor: its checks ([`TiltSensorModel::validate`]) refuse readings,
    /// its attitude family gives eq. 14–15, its noise enters the uncertainty and the
    /// thresholds.
    pub sensor: S,
    /// 1σ of each component of the reference reading, in the reading's unit (radians
    /// for the inclinometer, g for the accelerometer). `None` (the default): the
    /// sensor's own noise, as for a single reading; use σ/√n for an average of n.
    pub reference_sigma: Option<f64>,
}

impl<S> CompensatorOptions<S> {
    /// The default settings (the paper's gauge, no position correction, the sensor's
    /// own noise for the reference reading) with this sensor.
    pub fn with_sensor(sensor: S) -> Self {
        Self {
            gauge: HeadingGauge::default(),
            pivot: None,
            sensor,
            reference_sigma: None,
        }
    }
}

/// One compensated orientation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Compensation {
    /// `R_HT,new` (eq. 15 in the chosen gauge).
    pub rotation: Rotation<H, T>,
    /// `t_HT,new` when the position correction is on:
    /// `t_HT,new = t_HT,old + (R_HT,old − R_HT,new) · c_H` (see [`Compensator`]).
    pub translation: Option<Vector3<f64>>,
    /// The tilt change: the angle (rad) between `u_I,old` and `u_I,new`.
    pub tilt_change: f64,
    /// The heading is not observed; the gauge used.
    pub heading: HeadingStatus,
}

/// The 1σ of the compensated tilt change, radians per axis (the rms over the two
/// directions orthogonal to the up vector), by first-order propagation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TiltUncertainty {
    /// From the noise of the new and the reference readings:
    /// `Σ = R_TIᵀ (J_new Σ_r J_newᵀ + J_old Σ_ref J_oldᵀ) R_TI` (the sensor's
    /// [`up_vector`](TiltSensorModel::up_vector) covariances).
    pub from_readings: f64,
    /// From the covariance `Σ_R` of `R_TI` (its left perturbation δ, in I), when known:
    /// `u_T,new = R_TIᵀ ΔR_I R_TI u_T,old` moves by `R_TIᵀ G δ`,
    /// `G = −[u_I,new]× (ΔR_I − I)`, so it grows in proportion to the tilt change.
    pub from_calibration: Option<f64>,
    /// Both combined, `√(from_readings² + from_calibration²)`.
    pub total: f64,
}

/// Online compensation of a transmitter's orientation from its tilt sensor `S` (paper
/// section 4, eq. 14–15; [`doc::model`, "Compensation"](crate::doc::model#compensation)), the inclinometer by default; any
/// [`TiltSensorModel`] plugs in (monomorphised).
///
/// Given the calibrated `R_TI` and the reference state `(R_HT,old, r_old)`, each new
/// reading `r_new` gives, with the sensor's attitude family `R_HI(ψ)`
/// ([`TiltSensorModel::attitude`]; eq. 2–3 for the inclinometer),
///
/// ```text
/// R_HT,new = R_TIᵀ · ΔR_I · R_TI · R_HT,old                              (eq. 15)
/// ΔR_I     = R_HI,new(ψ) · R_HI,old(ψ)ᵀ   (inclinometer: Ry(γ_new)Rx(θ_new) · (Ry(γ_old)Rx(θ_old))ᵀ)
/// ```
///
/// (eq. 14: `R_HI = R_TI · R_HT` before and after, with H fixed). ψ cancels. What the
/// sensor fixes exactly is the tilt, `u_T,new = R_HT,new e_z = R_TIᵀ u_I,new`; the
/// heading is a gauge ([`HeadingGauge`]) and the result says so
/// ([`HeadingStatus::NotObserved`]).
///
/// # Position about a pivot
/// When the stand tilts about a point `c` fixed in H (the levelling base), every point
/// of the body moves as `p_H ↦ c + Q (p_H − c)` with `Q = R_HT,newᵀ R_HT,old`. The
/// transmitter origin `o = −R_HT,oldᵀ t_HT,old` goes to `c + Q (o − c)`, and
/// `t_HT,new = −R_HT,new · (c + Q (o − c))` simplifies to
///
/// ```text
/// t_HT,new = t_HT,old + (R_HT,old − R_HT,new) · c
/// ```
///
/// (the pivot keeps its coordinates in T). Off when the pivot is unknown.
///
/// ```
/// use wmps::compensation::{Compensator, CompensatorOptions, ReferenceState};
/// use wmps::frames::{Rotation, H, T, I};
/// use wmps::sensors::{Inclinometer, TiltReading, TiltSensorModel, ARCSEC};
/// let r_ti: Rotation<T, I> = Rotation::from_euler_zyx(0.002, -0.001, 1.2);
/// let r_ht: Rotation<H, T> = Rotation::from_euler_zyx(0.003, 0.001, 0.4);
/// let inc = Inclinometer::default();
/// let old = inc.predict(&(r_ti * r_ht))?;
/// let reference = ReferenceState { rotation: r_ht, reading: old, translation: None };
/// let c = Compensator::new(r_ti, None, reference, CompensatorOptions::default())?;
/// // The stand tilts by 30″ about x_H.
/// let r_new = r_ht * Rotation::<H, H>::rx(30.0 * ARCSEC);
/// let out = c.compensate(&inc.predict(&(r_ti * r_new))?)?;
/// let err = (out.rotation.z_image() - r_new.z_image()).norm();
/// assert!(err < 1e-12);
/// assert!((out.tilt_change - 30.0 * ARCSEC).abs() < 1e-9);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Compensator<S: TiltSensorModel = Inclinometer> {
    r_ti: Rotation<T, I>,
    covariance: Option<Matrix3<f64>>,
    reference: ReferenceState<S::Reading>,
    options: CompensatorOptions<S>,
    // Precomputed: R_TIᵀ; K = R_HI,old(0)ᵀ R_TI R_HT,old (same-heading gauge);
    // W = R_TI R_HT,old; u_I,old and R_TIᵀ u_I,old (no-twist gauge); t_old + R_old c.
    r_it: Matrix3<f64>,
    k: Matrix3<f64>,
    w: Matrix3<f64>,
    u_old: Vector3<f64>,
    u_old_t: Vector3<f64>,
    pivot: Option<(Vector3<f64>, Vector3<f64>)>,
    // The covariances (in I) of a reading's up vector at the reference and of the
    // reference reading's up vector.
    up_cov: Matrix3<f64>,
    ref_cov: Matrix3<f64>,
}

fn check_covariance(c: &Matrix3<f64>) -> Result<(), CompensationError> {
    let bad = |reason: Invalid| CompensationError::Setting {
        item: "calibration covariance",
        reason: Box::new(reason),
    };
    if c.iter().any(|x| !x.is_finite()) {
        return Err(bad(Invalid::NotFinite { what: "" }));
    }
    if (c - c.transpose()).abs().max() > 1e-9 * c.abs().max() {
        return Err(bad(Invalid::Lacks {
            what: "",
            property: "symmetric",
        }));
    }
    let e = SymmetricEigen::new(*c).eigenvalues;
    if e.min() < -1e-12 * c.abs().max() {
        return Err(bad(Invalid::Lacks {
            what: "",
            property: "positive semi-definite",
        }));
    }
    Ok(())
}

impl Compensator {
    /// A compensator with the inclinometer of `options` (the default sensor) from the
    /// calibration `R_TI` (with the covariance of its left perturbation, rad² in I, if
    /// known) and the reference state. For another sensor:
    /// [`with_sensor`](Compensator::with_sensor).
    ///
    /// # Errors
    /// As [`with_sensor`](Compensator::with_sensor); an inclinometer σ that is not
    /// non-negative and finite.
    pub fn new(
        r_ti: Rotation<T, I>,
        covariance: Option<Matrix3<f64>>,
        reference: ReferenceState,
        options: CompensatorOptions,
    ) -> Result<Self, CompensationError> {
        let inc = options.sensor;
        if !(inc.sigma >= 0.0 && inc.sigma.is_finite()) {
            return Err(CompensationError::Setting {
                item: "inclinometer sigma",
                reason: Box::new(Invalid::Breaks {
                    what: "",
                    value: inc.sigma,
                    unit: "",
                    rule: "not a non-negative finite angle",
                }),
            });
        }
        Self::with_sensor(r_ti, covariance, reference, options)
    }
}

/// The covariance of the up vector at `reading` and of the reference reading's up
/// vector: the sensor's, or from `reference_sigma` per component.
fn reference_up_covariance<S: TiltSensorModel>(
    sensor: &S,
    reading: &S::Reading,
    reference_sigma: Option<f64>,
) -> Result<Matrix3<f64>, SensorError> {
    match reference_sigma {
        None => Ok(sensor.up_vector(reading)?.covariance),
        Some(s) => {
            let j = sensor.up_jacobian(reading)?;
            let n = j.ncols();
            let c = &j * DMatrix::<f64>::identity(n, n) * (s * s) * j.transpose();
            Ok(Matrix3::from_fn(|i, k| c[(i, k)]))
        }
    }
}

impl<S: TiltSensorModel> Compensator<S> {
    /// A compensator over the tilt sensor `options.sensor` from the calibration `R_TI`
    /// (with the covariance of its left perturbation, rad² in I, if known) and the
    /// reference state.
    ///
    /// # Errors
    /// An invalid reference reading (the sensor's [`TiltSensorModel::validate`]); a
    /// covariance that is not finite, symmetric and positive semi-definite; a
    /// non-finite reference translation or pivot; a pivot without a reference
    /// translation; a reference σ that is not non-negative and finite; a sensor whose
    /// up-vector covariance is not finite.
    pub fn with_sensor(
        r_ti: Rotation<T, I>,
        covariance: Option<Matrix3<f64>>,
        reference: ReferenceState<S::Reading>,
        options: CompensatorOptions<S>,
    ) -> Result<Self, CompensationError> {
        if let Some(s) = options.reference_sigma {
            if !(s >= 0.0 && s.is_finite()) {
                return Err(CompensationError::Setting {
                    item: "reference sigma",
                    reason: Box::new(Invalid::Breaks {
                        what: "",
                        value: s,
                        unit: "",
                        rule: "not non-negative and finite",
                    }),
                });
            }
        }
        let sensor = &options.sensor;
        let reading_err = |source| CompensationError::Reading {
            item: "reference reading",
            source,
        };
        sensor.validate(&reference.reading).map_err(reading_err)?;
        if S::Reading::AXES.len() > crate::sensors::MAX_READING_AXES {
            return Err(CompensationError::Setting {
                item: "tilt sensor",
                reason: Box::new(Invalid::TooManyComponents {
                    found: S::Reading::AXES.len(),
                    max: crate::sensors::MAX_READING_AXES,
                }),
            });
        }
        let up_cov = sensor
            .up_vector(&reference.reading)
            .map_err(reading_err)?
            .covariance;
        let ref_cov = reference_up_covariance(sensor, &reference.reading, options.reference_sigma)
            .map_err(reading_err)?;
        if up_cov.iter().chain(ref_cov.iter()).any(|x| !x.is_finite()) {
            return Err(CompensationError::Setting {
                item: "tilt sensor",
                reason: Box::new(Invalid::NotFinite {
                    what: "the covariance of its up vector",
                }),
            });
        }
        if let Some(c) = &covariance {
            check_covariance(c)?;
        }
        if let Some(t) = reference.translation {
            if t.iter().any(|x| !x.is_finite()) {
                return Err(CompensationError::Setting {
                    item: "reference translation",
                    reason: Box::new(Invalid::NotFinite { what: "" }),
                });
            }
        }
        let pivot = match (options.pivot, reference.translation) {
            (None, _) => None,
            (Some(p), _) if !p.is_finite() => {
                return Err(CompensationError::Setting {
                    item: "pivot",
                    reason: Box::new(Invalid::NotFinite { what: "" }),
                })
            }
            (Some(_), None) => {
                return Err(CompensationError::Setting {
                    item: "pivot",
                    reason: Box::new(Invalid::Conflict(
                        "the position correction needs the reference translation t_HT,old",
                    )),
                })
            }
            (Some(p), Some(t)) => {
                let c = *p.coords();
                Some((t + reference.rotation.matrix() * c, c))
            }
        };
        let (u_old, a_old) = options
            .sensor
            .up_and_attitude(&reference.reading)
            .ok_or_else(|| CompensationError::Setting {
                item: "reference reading",
                reason: Box::new(Invalid::NoAttitude { sensor: "sensor" }),
            })?;
        let w = r_ti.matrix() * reference.rotation.matrix();
        Ok(Self {
            r_ti,
            covariance,
            reference,
            options,
            r_it: r_ti.matrix().transpose(),
            k: a_old.transpose() * w,
            w,
            u_old,
            u_old_t: r_ti.matrix().transpose() * u_old,
            pivot,
            up_cov,
            ref_cov,
        })
    }

    /// `R_TI`.
    pub fn calibration(&self) -> &Rotation<T, I> {
        &self.r_ti
    }
    /// The covariance of `R_TI`, if given.
    pub fn covariance(&self) -> Option<&Matrix3<f64>> {
        self.covariance.as_ref()
    }
    /// The reference state.
    pub fn reference(&self) -> &ReferenceState<S::Reading> {
        &self.reference
    }
    /// The settings.
    pub fn options(&self) -> &CompensatorOptions<S> {
        &self.options
    }
    /// The tilt sensor.
    pub fn sensor(&self) -> &S {
        &self.options.sensor
    }
    /// The covariance (rad², in I) of the up vector of one reading at the reference
    /// attitude, `J Σ_r Jᵀ` ([`TiltSensorModel::up_vector`]).
    pub fn reading_up_covariance(&self) -> &Matrix3<f64> {
        &self.up_cov
    }
    /// The covariance (rad², in I) of the reference reading's up vector: as
    /// [`reading_up_covariance`](Self::reading_up_covariance), or from
    /// [`CompensatorOptions::reference_sigma`] per component.
    pub fn reference_up_covariance(&self) -> &Matrix3<f64> {
        &self.ref_cov
    }
    /// `u_I,old`, the up vector of the reference reading.
    pub fn reference_up(&self) -> &Vector3<f64> {
        &self.u_old
    }

    /// The calibration's misfit at the reference: the angle (rad) between
    /// `R_TI · u_T,old` and `u_I,old` (eq. 9 at the reference). Near the reading noise
    /// for a sound calibration; eq. 15's tilt is exact only where it is zero.
    pub fn reference_misfit(&self) -> f64 {
        let a = self.w.column(2).into_owned();
        a.cross(&self.u_old).norm().atan2(a.dot(&self.u_old))
    }

    /// The compensated orientation for a new reading (eq. 15 in the chosen gauge), with
    /// the translation when the position correction is on.
    ///
    /// # Errors
    /// A reading the sensor refuses (for the inclinometer: non-finite, outside its
    /// range or impossible).
    pub fn compensate(&self, reading: &S::Reading) -> Result<Compensation, CompensationError> {
        match self.compensate_fast(reading) {
            Some(c) => Ok(c),
            None => Err(CompensationError::Reading {
                item: "reading",
                source: self.options.sensor.validate(reading).err().unwrap_or(
                    SensorError::BadAttitude {
                        reason: Box::new(Invalid::NoAttitude {
                            sensor: S::Reading::SENSOR,
                        }),
                    },
                ),
            }),
        }
    }

    /// The allocation-free core of [`compensate`](Self::compensate): `None` for an
    /// unusable reading.
    #[inline]
    pub(crate) fn compensate_fast(&self, reading: &S::Reading) -> Option<Compensation> {
        let same = self.options.gauge == HeadingGauge::SameHeading;
        let (u, a) = if same {
            self.options.sensor.up_and_attitude(reading)?
        } else {
            (self.options.sensor.up_direction(reading)?, Matrix3::zeros())
        };
        let v = self.u_old.cross(&u);
        let c = self.u_old.dot(&u);
        let m = if same {
            self.r_it * (a * self.k)
        } else {
            // R_TIᵀ · P_I · R_TI = P_T, the smallest rotation in T from R_TIᵀ u_I,old to
            // R_TIᵀ u_I,new, and R_TIᵀ W = R_HT,old: so R_HT,new = P_T · R_HT,old, with
            // P_T x = x + v × x + v × (v × x) / (1 + c) applied column by column.
            let b = self.r_it * u;
            let vt = self.u_old_t.cross(&b);
            let s = 1.0 / (1.0 + self.u_old_t.dot(&b));
            let r = self.reference.rotation.matrix();
            let mut m = *r;
            for j in 0..3 {
                let col = r.column(j).into_owned();
                let x = vt.cross(&col);
                m.set_column(j, &(col + x + vt.cross(&x) * s));
            }
            m
        };
        let rotation = Rotation::from_matrix_unchecked(m);
        Some(Compensation {
            rotation,
            translation: self.pivot.map(|(a, c)| a - m * c),
            tilt_change: v.norm().atan2(c),
            heading: HeadingStatus::NotObserved {
                gauge: self.options.gauge,
            },
        })
    }

    /// The tilt change (rad) between the reference reading and `reading`, or `None` for
    /// an unusable reading.
    pub fn tilt_change(&self, reading: &S::Reading) -> Option<f64> {
        let u = self.options.sensor.up_direction(reading)?;
        Some(self.u_old.cross(&u).norm().atan2(self.u_old.dot(&u)))
    }

    /// 1σ per axis (rad) of the reference reading's up vector: the setting's σ for the
    /// inclinometer, in general the larger tangential σ of
    /// [`reference_up_covariance`](Self::reference_up_covariance).
    pub fn reference_sigma(&self) -> f64 {
        sigma_max(&self.ref_cov)
    }

    /// The uncertainty of the compensated tilt at `reading` ([`TiltUncertainty`]).
    ///
    /// # Errors
    /// An unusable reading.
    pub fn tilt_uncertainty(
        &self,
        reading: &S::Reading,
    ) -> Result<TiltUncertainty, CompensationError> {
        let err = |source| CompensationError::Reading {
            item: "reading",
            source,
        };
        let up_new = self.options.sensor.up_vector(reading).map_err(err)?;
        let rt = self.r_it;
        let s_read = rt * (up_new.covariance + self.ref_cov) * rt.transpose();
        let from_readings = (s_read.trace().max(0.0) / 2.0).sqrt();
        let from_calibration = self.covariance.map(|cov| {
            let comp = self
                .compensate_fast(reading)
                .map(|c| c.rotation)
                .unwrap_or(self.reference.rotation);
            // ΔR_I = R_TI R_HT,new R_HT,oldᵀ R_TIᵀ
            let d = self.r_ti.matrix()
                * comp.matrix()
                * self.reference.rotation.matrix().transpose()
                * rt;
            let g = -skew(&up_new.direction) * (d - Matrix3::identity());
            let s = rt * g * cov * g.transpose() * rt.transpose();
            (s.trace().max(0.0) / 2.0).sqrt()
        });
        let total = (from_readings.powi(2) + from_calibration.unwrap_or(0.0).powi(2)).sqrt();
        Ok(TiltUncertainty {
            from_readings,
            from_calibration,
            total,
        })
    }
}

/// `√λ_max` of a symmetric covariance (0 for a non-positive one).
pub(crate) fn sigma_max(c: &Matrix3<f64>) -> f64 {
    SymmetricEigen::new(*c).eigenvalues.max().max(0.0).sqrt()
}
