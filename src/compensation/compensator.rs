//! Eq. 15 and its heading gauges, the position correction about a pivot, and the
//! uncertainty of the compensated tilt.

use super::CompensationError;
use crate::frames::{skew, Point, Rotation, H, I, T};
use crate::sensors::{Inclinometer, TiltReading, TiltSensor};
use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use serde::{Deserialize, Serialize};

/// How the rotation about the vertical — which no tilt sensor sees — is fixed in the
/// compensated `R_HT,new` (MODEL.md, "Compensation").
///
/// Both gauges give the same tilt: `u_T,new = R_HT,new e_z = R_TIᵀ u_I,new` whenever the
/// reference is consistent with the calibration (`R_TI u_T,old = u_I,old`), and both
/// leave `R_HT` unchanged when the reading does not change. They differ only in the
/// heading, by a second-order amount: of the order of the product of the two tilt
/// components, 0.2–2″ for a 0.5° tilt change depending on the geometry (measured in
/// this crate's tests; MODEL.md quotes ≈ 0.2″). Which heading is nearer the truth
/// depends on how the stand moves: for a stand that tilts about a horizontal hinge
/// without turning, [`NoTwist`](HeadingGauge::NoTwist) is exact (the whole `R_HT`, not
/// only its tilt).
///
/// Both are `R_HT,new = R_TIᵀ · ΔR_I · R_TI · R_HT,old` (paper eq. 15 in MODEL.md's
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
/// and the inclinometer reading taken then (paper section 4, `(C_T)_old`,
/// `α_old, β_old`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceState {
    /// `R_HT,old`: `v_T = R_HT,old · v_H`.
    pub rotation: Rotation<H, T>,
    /// `(α, β)_old`, radians.
    pub reading: TiltReading,
    /// `t_HT,old` (metres), needed only for the position correction about a pivot.
    pub translation: Option<Vector3<f64>>,
}

/// Settings of a [`Compensator`]. The defaults: the paper's gauge, no position
/// correction, the MODEL.md inclinometer (±10°, σ = 2″).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CompensatorOptions {
    /// The heading gauge. Default [`HeadingGauge::SameHeading`] (eq. 15).
    pub gauge: HeadingGauge,
    /// The point of H the stand tilts about (the levelling base below the spin axis).
    /// `None` (the default): position correction off, the translation is not
    /// compensated. Needs [`ReferenceState::translation`].
    pub pivot: Option<Point<H>>,
    /// The inclinometer: its range refuses readings, its σ enters the uncertainty.
    pub inclinometer: Inclinometer,
    /// 1σ of each axis of the reference reading, radians. `None` (the default): the
    /// inclinometer's σ, as for a single reading; use σ/√n for an average of n.
    pub reference_sigma: Option<f64>,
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
    /// `Σ = R_TIᵀ (J_new Σ_αβ J_newᵀ + J_old Σ_ref J_oldᵀ) R_TI`.
    pub from_readings: f64,
    /// From the covariance `Σ_R` of `R_TI` (its left perturbation δ, in I), when known:
    /// `u_T,new = R_TIᵀ ΔR_I R_TI u_T,old` moves by `R_TIᵀ G δ`,
    /// `G = −[u_I,new]× (ΔR_I − I)`, so it grows in proportion to the tilt change.
    pub from_calibration: Option<f64>,
    /// Both combined, `√(from_readings² + from_calibration²)`.
    pub total: f64,
}

/// Online compensation of a transmitter's orientation from its inclinometer (paper
/// section 4, eq. 14–15; MODEL.md, "Compensation").
///
/// Given the calibrated `R_TI` and the reference state `(R_HT,old, (α, β)_old)`, each new
/// reading `(α, β)_new` gives
///
/// ```text
/// R_HT,new = R_TIᵀ · ΔR_I · R_TI · R_HT,old                              (eq. 15)
/// ΔR_I     = R_HI,new(ψ) · R_HI,old(ψ)ᵀ = Ry(γ_new)Rx(θ_new) · (Ry(γ_old)Rx(θ_old))ᵀ
/// ```
///
/// (eq. 14: `R_HI = R_TI · R_HT` before and after, with H fixed). ψ cancels. What the
/// inclinometer fixes exactly is the tilt, `u_T,new = R_HT,new e_z = R_TIᵀ u_I,new`; the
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
/// use wmps::sensors::{Inclinometer, TiltReading, TiltSensor, ARCSEC};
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
pub struct Compensator {
    r_ti: Rotation<T, I>,
    covariance: Option<Matrix3<f64>>,
    reference: ReferenceState,
    options: CompensatorOptions,
    // Precomputed: R_TIᵀ; K = R_HI,old(0)ᵀ R_TI R_HT,old (same-heading gauge);
    // W = R_TI R_HT,old; u_I,old and R_TIᵀ u_I,old (no-twist gauge); t_old + R_old c.
    r_it: Matrix3<f64>,
    k: Matrix3<f64>,
    w: Matrix3<f64>,
    u_old: Vector3<f64>,
    u_old_t: Vector3<f64>,
    pivot: Option<(Vector3<f64>, Vector3<f64>)>,
}

/// Whether a reading is usable (finite, within ±`range`, `sin²α + sin²β < 1`), without
/// trigonometry when the range is below 45° (then the last condition always holds).
#[inline]
pub(crate) fn usable(r: &TiltReading, range: f64) -> bool {
    if !(r.alpha.abs() <= range && r.beta.abs() <= range) {
        return false; // also catches NaN
    }
    range < std::f64::consts::FRAC_PI_4 || r.alpha.sin().powi(2) + r.beta.sin().powi(2) < 1.0
}

/// The reading's up vector and eq. 2–3 attitude `Ry(γ)Rx(θ)` without allocation; `None`
/// when the reading is unusable (the caller then asks the sensor for the reason).
#[inline]
pub(crate) fn up_and_attitude(
    r: &TiltReading,
    range: f64,
    need_attitude: bool,
) -> Option<(Vector3<f64>, Matrix3<f64>)> {
    if !(r.alpha.abs() <= range && r.beta.abs() <= range) {
        return None; // also catches NaN
    }
    let sa = r.alpha.sin();
    let (sb, cb) = r.beta.sin_cos();
    let z2 = 1.0 - sa * sa - sb * sb;
    if z2.is_nan() || z2 <= 0.0 {
        return None;
    }
    let uz = z2.sqrt();
    let u = Vector3::new(sa, sb, uz);
    if !need_attitude {
        return Some((u, Matrix3::zeros()));
    }
    // R_HI(0) = Ry(γ) Rx(θ), θ = −β, sin γ = sin α / cos β (MODEL.md).
    let sg = (sa / cb).clamp(-1.0, 1.0);
    let cg = (1.0 - sg * sg).sqrt();
    let (st, ct) = (-sb, cb);
    let a = Matrix3::new(cg, sg * st, sg * ct, 0.0, ct, -st, -sg, cg * st, cg * ct);
    Some((u, a))
}

fn check_covariance(c: &Matrix3<f64>) -> Result<(), CompensationError> {
    let bad = |reason: &str| CompensationError::Setting {
        item: "calibration covariance",
        reason: reason.into(),
    };
    if c.iter().any(|x| !x.is_finite()) {
        return Err(bad("not finite"));
    }
    if (c - c.transpose()).abs().max() > 1e-9 * c.abs().max() {
        return Err(bad("not symmetric"));
    }
    let e = SymmetricEigen::new(*c).eigenvalues;
    if e.min() < -1e-12 * c.abs().max() {
        return Err(bad("not positive semi-definite"));
    }
    Ok(())
}

impl Compensator {
    /// A compensator from the calibration `R_TI` (with the covariance of its left
    /// perturbation, rad² in I, if known) and the reference state.
    ///
    /// # Errors
    /// An invalid reference reading (non-finite, outside the inclinometer's range); a
    /// covariance that is not finite, symmetric and positive semi-definite; a
    /// non-finite reference translation or pivot; a pivot without a reference
    /// translation; an invalid inclinometer or reference σ.
    pub fn new(
        r_ti: Rotation<T, I>,
        covariance: Option<Matrix3<f64>>,
        reference: ReferenceState,
        options: CompensatorOptions,
    ) -> Result<Self, CompensationError> {
        let inc = options.inclinometer;
        if !(inc.sigma >= 0.0 && inc.sigma.is_finite()) {
            return Err(CompensationError::Setting {
                item: "inclinometer sigma",
                reason: format!("{} is not a non-negative finite angle", inc.sigma),
            });
        }
        if let Some(s) = options.reference_sigma {
            if !(s >= 0.0 && s.is_finite()) {
                return Err(CompensationError::Setting {
                    item: "reference sigma",
                    reason: format!("{s} is not a non-negative finite angle"),
                });
            }
        }
        inc.validate(&reference.reading)
            .map_err(|source| CompensationError::Reading {
                item: "reference reading",
                source,
            })?;
        if let Some(c) = &covariance {
            check_covariance(c)?;
        }
        if let Some(t) = reference.translation {
            if t.iter().any(|x| !x.is_finite()) {
                return Err(CompensationError::Setting {
                    item: "reference translation",
                    reason: "not finite".into(),
                });
            }
        }
        let pivot = match (options.pivot, reference.translation) {
            (None, _) => None,
            (Some(p), _) if !p.is_finite() => {
                return Err(CompensationError::Setting {
                    item: "pivot",
                    reason: "not finite".into(),
                })
            }
            (Some(_), None) => {
                return Err(CompensationError::Setting {
                    item: "pivot",
                    reason: "the position correction needs the reference translation t_HT,old"
                        .into(),
                })
            }
            (Some(p), Some(t)) => {
                let c = *p.coords();
                Some((t + reference.rotation.matrix() * c, c))
            }
        };
        let (u_old, a_old) =
            up_and_attitude(&reference.reading, inc.range, true).ok_or_else(|| {
                CompensationError::Setting {
                    item: "reference reading",
                    reason: "unusable".into(),
                }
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
    pub fn reference(&self) -> &ReferenceState {
        &self.reference
    }
    /// The settings.
    pub fn options(&self) -> &CompensatorOptions {
        &self.options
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
    /// A reading that is non-finite, outside the inclinometer's range or impossible.
    pub fn compensate(&self, reading: &TiltReading) -> Result<Compensation, CompensationError> {
        match self.compensate_fast(reading) {
            Some(c) => Ok(c),
            None => Err(CompensationError::Reading {
                item: "reading",
                source: self.options.inclinometer.validate(reading).err().unwrap_or(
                    crate::sensors::SensorError::NonFinite {
                        item: "inclinometer reading".into(),
                    },
                ),
            }),
        }
    }

    /// The allocation-free core of [`compensate`](Self::compensate): `None` for an
    /// unusable reading.
    #[inline]
    pub(crate) fn compensate_fast(&self, reading: &TiltReading) -> Option<Compensation> {
        let same = self.options.gauge == HeadingGauge::SameHeading;
        let (u, a) = up_and_attitude(reading, self.options.inclinometer.range, same)?;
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
    pub fn tilt_change(&self, reading: &TiltReading) -> Option<f64> {
        let (u, _) = up_and_attitude(reading, self.options.inclinometer.range, false)?;
        Some(self.u_old.cross(&u).norm().atan2(self.u_old.dot(&u)))
    }

    /// 1σ of the reference reading per axis (the setting, or the inclinometer's σ).
    pub fn reference_sigma(&self) -> f64 {
        self.options
            .reference_sigma
            .unwrap_or(self.options.inclinometer.sigma)
    }

    /// The uncertainty of the compensated tilt at `reading` ([`TiltUncertainty`]).
    ///
    /// # Errors
    /// An unusable reading.
    pub fn tilt_uncertainty(
        &self,
        reading: &TiltReading,
    ) -> Result<TiltUncertainty, CompensationError> {
        let inc = &self.options.inclinometer;
        let err = |source| CompensationError::Reading {
            item: "reading",
            source,
        };
        let up_new = inc.up_vector(reading).map_err(err)?;
        let mut ref_inc = *inc;
        ref_inc.sigma = self.reference_sigma();
        let up_old = ref_inc.up_vector(&self.reference.reading).map_err(err)?;
        let rt = self.r_it;
        let s_read = rt * (up_new.covariance + up_old.covariance) * rt.transpose();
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
