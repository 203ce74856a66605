//! # wmps — rotary-laser scanning measurement systems
//!
//! A library for networks of rotary-laser transmitters (wMPS, iGPS and their kin):
//! typed coordinate frames, sensor models, space resection, receiver positioning,
//! calibration of the transmitter-to-inclinometer rotation, and online compensation of
//! a transmitter's orientation from its inclinometer — the method of Guo et al.,
//! *Meas. Sci. Technol.* **28** 115007 (2017), "Application of a self-compensation
//! mechanism to a rotary-laser scanning measurement system", and beyond it.
//!
//! # The measurement model
//!
//! All quantities are SI: metres, seconds, radians (arc-seconds only in reports; see
//! [`sensors::ARCSEC`]). Where the paper's printed equations mix conventions, the
//! conventions below rule; the whole model, with every equation, is [`doc::model`].
//!
//! # Documentation pages
//! - [`doc::model`] — the measurement model: frames, the fan-plane and Lighthouse v2
//!   sweep models, the inclinometer and the accelerometer, resection, calibration and
//!   compensation, with the paper's equation numbers;
//! - [`doc::formats`] — the files (datasets, calibration output, reference state,
//!   readings stream) and the `wmps` command line;
//! - [`doc::guide`] — from a dataset to a compensated network, with commands and code.
//!
//! # Features
//! The default build is the whole tool. With `default-features = false` the library is
//! the core — frames, sensors, network geometry, calibration, compensation, io and the
//! simulator — on nalgebra, faer, clarabel, thiserror, serde and rand.
//! - `cli` — the `wmps` binary (clap, indicatif; implies `plot`);
//! - `plot` — PNG and SVG figures, `sim::plot` (plotters);
//! - `parallel` — Monte Carlo trials on all cores (rayon); without it the same trials
//!   run in order, with the same figures to the bit.
//!
//! Every layer's error converts into [`Error`], for code that wants one `?`.
//!
//! ## Frames and rotations ([`frames`])
//! - `H`: horizontal reference frame, `z_H` up (against gravity);
//!   `T`: transmitter, `z_T` the spin axis, `x_T` laser module 1's optical axis at head
//!   angle 0; `I`: inclinometer, `x_I`, `y_I` its sensitive axes; `L`: the laser tracker.
//! - `R_ab` maps coordinates from `a` to `b`: `v_b = R_ab v_a`, so `R_ac = R_bc R_ab`
//!   (the paper's `R_a^b`). A pose is `p_b = R_ab p_a + t_ab`. In code
//!   [`frames::Rotation<A, B>`] carries both frames, and `R_TI * R_HT` is `R_HI` — paper
//!   eq. 1 — checked by the compiler.
//! - Elementary rotations are active and right-handed; Euler angles are ZYX:
//!   `R = Rz(yaw) Ry(pitch) Rx(roll)`.
//! - The up vector: `u_H = e_z`, `u_T = R_HT e_z`, `u_I = R_HI e_z`.
//!
//! ## Two-axis inclinometer (paper eq. 2–3; [`sensors::Inclinometer`])
//! The readings `(α, β)` are the inclinations of `x_I`, `y_I` above the horizontal:
//!
//! ```text
//!   sin α = e_x · u_I,   sin β = e_y · u_I,   u_I = (sin α, sin β, √(1 − sin²α − sin²β))
//!   R_HI(ψ) = Ry(γ) Rx(θ) Rz(ψ),   θ = −β,   γ = asin(sin α / cos β)
//! ```
//!
//! The heading ψ is unobservable. Default noise σ = 2″ per axis; range ±10°.
//!
//! ## Rotary-laser transmitter (paper eq. 6; [`sensors::FanTransmitter`])
//! Fan `m` at head angle 0 is the half-plane `{p : n_m · p + d_m = 0, f_m · p > 0}`; the
//! head turns counter-clockwise about `+z_T`, and a receiver at `p_T` is swept at the
//! scan angle θ solving `n_m · (Rz(−θ) p_T) + d_m = 0` with `f_m · (Rz(−θ) p_T) > 0`.
//! Timing: `θ = 2π (t − t_sync) / T_rev mod 2π`. Default σ_θ = 2.6″/3.
//!
//! ## Space resection (paper section 3.3; [`network::resection`])
//! `(Rz(θ) n_m) · (R_HT p_H + t_HT) = −d_m` for every target and fan: linear in
//! `(vec R, t)` for the start, then the maximum-likelihood pose.
//!
//! ## Rotation between transmitter and inclinometer (paper sections 3.1–3.4; [`calibration`])
//! For postures `n = 1..N`: `u_I(α_n, β_n) = R_TI u_T,n` (paper eq. 9); with the spin
//! axis made plumb, `R_TI e_z = u_I(α_ca, β_ca)` (eq. 5, 12). Headings do not matter;
//! only the spread of tilts does — rotation about the vertical (mostly yaw) is
//! determined as `1 / tilt spread`. Four backends behind one trait: `linear` (eq. 9),
//! `penalty-lm` (eq. 13), `constrained` (eq. 11–12 held exactly, Clarabel), `optimal`
//! (maximum likelihood).
//!
//! ## Compensation (paper section 4, eq. 14–15; [`compensation`])
//! ```text
//!   R_HT,new = R_TIᵀ ΔR_I R_TI R_HT,old,   ΔR_I = R_HI,new(ψ) R_HI,old(ψ)ᵀ
//! ```
//! The tilt (`u_T`) is compensated exactly; the heading is a gauge choice.
//!
//! # Layout
//! Data flows one way: [`frames`] (knows nothing of sensors) → [`sensors`] (the
//! traits [`sensors::SweepModel`] and [`sensors::TiltSensorModel`], with the fan-plane
//! transmitter, the Lighthouse v2 base station, the inclinometer and the accelerometer
//! behind them) → [`network`] (space resection and receiver positioning, generic over
//! the transmitter model) → [`calibration`] (the calibration problem and its backends) →
//! [`compensation`] (generic over the tilt sensor); [`sim`] (simulated rig of any
//! model, Monte Carlo, plots) and [`io`] (the file formats, every model) sit on top. The
//! old paths `calibration::resection` and [`positioning`] re-export the [`network`]
//! modules. Nothing below `sim`
//! prints. Every fallible call returns an error that names the item and the reason;
//! nothing panics on any input.
//!
//! # Example
//! ```
//! use wmps::frames::{Rotation, H, I, T};
//! use wmps::sensors::{Inclinometer, TiltSensorModel, ARCSEC};
//!
//! let r_ti: Rotation<T, I> = Rotation::from_euler_zyx(0.4f64.to_radians(), -0.2f64.to_radians(), 1.4);
//! let r_ht: Rotation<H, T> = Rotation::rx(1f64.to_radians());
//! let inc = Inclinometer::default();
//! let reading = inc.predict(&(r_ti * r_ht))?;   // what the inclinometer reads
//! assert!(reading.alpha.abs() < 2f64.to_radians());
//! # let _ = ARCSEC;
//! # Ok::<(), wmps::sensors::SensorError>(())
//! ```

// `!(x > 0.0)` is how this crate refuses NaN together with the out-of-domain values;
// clippy's suggestion (partial_cmp) would hide that intent.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
#![warn(missing_docs)]

pub mod calibration;
pub mod compensation;
pub mod doc;
mod error;
pub mod frames;
pub mod invalid;
pub mod io;
pub use invalid::Invalid;
mod linalg;
pub mod lsq;
pub mod network;
pub mod orient;
mod par;
pub use network::positioning;
pub mod planning;
pub mod quality;
pub mod sensors;
pub mod sim;
pub mod stats;
pub mod termination;
pub mod tracking;

pub use error::Error;
pub use termination::{SolverStatus, Termination};

/// The nalgebra this crate's API speaks (`Vector3`, `Matrix3`, …): use it to match the
/// version without guessing.
pub use nalgebra;
