//! Why a value is invalid: the typed reason of the crate's "bad setting" and "bad
//! input" errors (issue 11: no `String` errors in the library).
//!
//! An error names the item (a setting, a posture, a file key) in its own fields and
//! says why with an [`Invalid`]: a reason with its data, which a caller can match on and
//! whose [`Display`](std::fmt::Display) renders the sentence the error prints after the
//! item's name (`calibration setting noise.target: -1 is not a non-negative finite σ`).
//!
//! # For the other layers
//! Converted: `FrameError::DegenerateDirection`; `SensorError::{BadAttitude,
//! InvalidPlane, InvalidParameter, InvalidTiming}` (a `Box<Invalid>`, so that the
//! error stays small; `FanModel` keeps the model's own `SensorError` as its source);
//! `CompensationError::Setting` (boxed; the monitor's filter is
//! `CompensationError::Filter` with its `FilterError`); `TrackerError::{BadOption,
//! BadReference, BadSetup}`, and `TrackerError::NoSteadyState` with the typed
//! `tracking::NoSteadyState`; `PlanningError::Solver` carries the typed
//! `planning::SolverFailure` (with the solver's `ConicStatus`), `PlanningError::BadSetting`
//! a boxed `Invalid` (the tilt sensor's refusal is `PlanningError::TiltSensor`). The
//! simulator, planning's `BadCandidates` and `Network`, io (and orientation, owned
//! elsewhere) still carry a `reason: String` in some errors. Convert them by replacing
//! the field's type with [`Invalid`] (keep the field's name; box it where the error
//! must stay small) and each `format!` with the variant that says the same thing:
//!
//! - a value out of its domain: [`Invalid::NotFinite`], [`Invalid::NotPositive`],
//!   [`Invalid::Negative`], [`Invalid::NotSigma`], [`Invalid::NotPositiveFinite`],
//!   [`Invalid::NotProbability`], [`Invalid::OutOfRange`];
//! - a matrix: [`Invalid::NotSquare`], [`Invalid::WrongShape`],
//!   [`Invalid::NotSymmetric`], [`Invalid::NotPositiveSemidefinite`],
//!   [`Invalid::Singular`];
//! - a list: [`Invalid::WrongCount`], [`Invalid::NoSuchItem`],
//!   [`Invalid::NotPermutation`], [`Invalid::Duplicate`], [`Invalid::Empty`];
//! - a direction: [`Invalid::NotUnit`], [`Invalid::NotUnitWithin`],
//!   [`Invalid::Deviation`];
//! - a value with its unit, or a rule it breaks: [`Invalid::NotPositiveAndFinite`],
//!   [`Invalid::Breaks`], [`Invalid::Lacks`]; a count: [`Invalid::UnsupportedCount`],
//!   [`Invalid::CountGiven`], [`Invalid::TooManyComponents`];
//! - sensors and monitors: [`Invalid::UpsideDown`], [`Invalid::VerticalSweepPlane`],
//!   [`Invalid::FieldOfView`], [`Invalid::WrongReading`], [`Invalid::NoAttitude`],
//!   [`Invalid::ThresholdOrder`];
//! - settings that contradict each other: [`Invalid::Conflict`] with a fixed sentence;
//!   a domain no variant states: [`Invalid::Required`] with a fixed sentence;
//! - a reason about a part of something named at run time (a sensor's, a backend's):
//!   [`Invalid::Of`], which puts "the {owner} " before the inner reason; about one
//!   entry of a list: [`Invalid::Entry`].
//!
//! The enum is `#[non_exhaustive]`: add the variant a new check needs (with its data
//! and its sentence) rather than a free-form string. Subjects (`what`) are
//! `&'static str`s such as `"covariance"`; an empty `what` leaves the subject to the
//! item the error names ("horizontal tilt covariance: not finite").

use std::fmt;

/// Why a value is invalid (module docs). Its `Display` is the sentence an error prints
/// after the item's name.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Invalid {
    /// `{what} is not finite` (`not finite` when `what` is empty): NaN or infinite.
    NotFinite {
        /// The quantity ("covariance"), or empty.
        what: &'static str,
    },
    /// `{value} is not positive`.
    NotPositive {
        /// The value given.
        value: f64,
    },
    /// `{value} is negative`.
    Negative {
        /// The value given.
        value: f64,
    },
    /// `{value} is not a non-negative finite σ`: a standard deviation.
    NotSigma {
        /// The value given.
        value: f64,
    },
    /// `σ of {what} {index} is {value}, not a non-negative finite σ` (`index` from 1).
    NotSigmaOf {
        /// Of what ("parameter").
        what: &'static str,
        /// Which, from 1.
        index: usize,
        /// The value given.
        value: f64,
    },
    /// `{value} is not a positive finite {what}` (e.g. "penalty factor").
    NotPositiveFinite {
        /// The value given.
        value: f64,
        /// What it should be.
        what: &'static str,
    },
    /// `{value} is not a probability in (0, 1)`: a significance level or a power.
    NotProbability {
        /// The value given.
        value: f64,
    },
    /// `{value} is outside [{min}, {max}]`.
    OutOfRange {
        /// The smallest allowed value.
        min: f64,
        /// The largest allowed value.
        max: f64,
        /// The value given.
        value: f64,
    },
    /// `{found} {what} for {expected} {per}` (`{found} given for {expected} {per}` when
    /// `what` is empty): one per `per` is needed.
    WrongCount {
        /// What was counted ("sensitivities"), or empty.
        what: &'static str,
        /// How many were given.
        found: usize,
        /// How many are needed.
        expected: usize,
        /// What they are for ("postures").
        per: &'static str,
    },
    /// `{what} is {rows}×{cols}, not square`.
    NotSquare {
        /// The matrix ("covariance").
        what: &'static str,
        /// Its rows.
        rows: usize,
        /// Its columns.
        cols: usize,
    },
    /// A matrix of the wrong size or with non-finite entries, by the expected shape:
    /// `{what} is {rows}×{cols}, not {expected_rows}×{expected_cols} finite`, or
    /// `{what} is not a finite {expected_rows}×{expected_cols} matrix` when the actual
    /// size is not known (`rows`/`cols` `None`), or
    /// `{what} is {rows}×{cols}, not a finite square matrix` when any square size will
    /// do (`expected_rows`/`expected_cols` `None`).
    WrongShape {
        /// The matrix ("common-error sensitivity").
        what: &'static str,
        /// Its rows, if known.
        rows: Option<usize>,
        /// Its columns, if known.
        cols: Option<usize>,
        /// The rows needed (`None`: any square matrix).
        expected_rows: Option<usize>,
        /// The columns needed (`None`: any square matrix).
        expected_cols: Option<usize>,
    },
    /// `{what} is not symmetric (asymmetry {asymmetry:.3e})`.
    NotSymmetric {
        /// The matrix.
        what: &'static str,
        /// The largest `|C − Cᵀ|` entry.
        asymmetry: f64,
    },
    /// `{what} is not positive semidefinite`, with ` (eigenvalue {e:.3e})` when the
    /// offending eigenvalue is known (`C ⪰ 0` fails: `λ_min(C) < 0` beyond round-off).
    NotPositiveSemidefinite {
        /// The matrix.
        what: &'static str,
        /// Its smallest eigenvalue, if computed.
        eigenvalue: Option<f64>,
    },
    /// `not a symmetric positive semidefinite {size}×{size} matrix`.
    NotSymmetricPsd {
        /// The size needed.
        size: usize,
    },
    /// `{what} is singular`.
    Singular {
        /// The matrix ("the pair's covariance").
        what: &'static str,
    },
    /// `{index} is not one of the {count} {what}` (`index` counted from 1).
    NoSuchItem {
        /// The index given, from 1.
        index: usize,
        /// How many there are.
        count: usize,
        /// Of what ("postures").
        what: &'static str,
    },
    /// `not a permutation of the {what}`.
    NotPermutation {
        /// Of what ("postures").
        what: &'static str,
    },
    /// `{what} given more than once` (`given more than once` when `what` is empty).
    Duplicate {
        /// What is repeated, or empty.
        what: &'static str,
    },
    /// `{what} is empty` (`empty` when `what` is empty).
    Empty {
        /// What is empty, or empty.
        what: &'static str,
    },
    /// `{what} is not a unit vector (norm {norm})`.
    NotUnit {
        /// The direction.
        what: &'static str,
        /// Its norm.
        norm: f64,
    },
    /// A rule the value breaks, as a fixed sentence ("must lie in (0, 1)"): for a
    /// domain no other variant states (an open interval, "positive or infinite").
    Required(&'static str),
    /// Settings that contradict each other, or one that needs another: the fixed
    /// sentence given ("variance_floor and step_tolerance must be positive").
    Conflict(&'static str),
    /// `the {owner} {reason}`: a reason about a part of something named at run time
    /// ("the inclinometer" + "reading covariance is 2×3, not a finite square matrix").
    Of {
        /// The owner's name (a sensor's, a backend's).
        owner: &'static str,
        /// The reason about its part.
        reason: Box<Invalid>,
    },
    /// `{what} {index}'s {reason}` ("posture 3's" + "matrix is not finite"; `index`
    /// from 1): a reason about one entry of a list.
    Entry {
        /// The list's entries ("posture").
        what: &'static str,
        /// Which, from 1.
        index: usize,
        /// The reason about that entry.
        reason: Box<Invalid>,
    },
    /// `the {owner} gives a non-finite {what}` ("the inclinometer gives a non-finite
    /// up vector").
    NonFiniteOutput {
        /// Who computed it.
        owner: &'static str,
        /// What it computed.
        what: &'static str,
    },
    /// `{what} {value} {unit} is not positive and finite` (`what` and `unit` left out
    /// when empty): a scale, a period or a σ that must satisfy `0 < x < ∞`.
    NotPositiveAndFinite {
        /// The quantity ("revolution period"), or empty.
        what: &'static str,
        /// The value given.
        value: f64,
        /// Its unit ("g", "s"), or empty.
        unit: &'static str,
    },
    /// `{what} {value} {unit} is {rule}` (`what` and `unit` left out when empty): a
    /// value and the fixed rule it breaks ("not in (0, 1)", "not a positive number"),
    /// for a domain no other variant states with the value.
    Breaks {
        /// The quantity ("scan-angle σ"), or empty.
        what: &'static str,
        /// The value given.
        value: f64,
        /// Its unit, or empty.
        unit: &'static str,
        /// The rule broken, starting with "not".
        rule: &'static str,
    },
    /// `{found} {what} ({min} to {max} supported)`: a count outside `min..=max`.
    UnsupportedCount {
        /// How many were given.
        found: usize,
        /// Of what ("fans").
        what: &'static str,
        /// The fewest supported.
        min: usize,
        /// The most supported.
        max: usize,
    },
    /// `its reading has {found} components, at most {max} are supported`.
    TooManyComponents {
        /// The reading's components.
        found: usize,
        /// The most supported.
        max: usize,
    },
    /// `{rule}, {found} given` ("a base station has 2 sweeps, 3 given").
    CountGiven {
        /// The count needed, as a fixed sentence.
        rule: &'static str,
        /// How many were given.
        found: usize,
    },
    /// `{what} has length {norm:.12}, not 1 within {tolerance:e}`: `|‖v‖ − 1| > tol`.
    NotUnitWithin {
        /// The direction ("normal").
        what: &'static str,
        /// Its norm.
        norm: f64,
        /// The tolerance on `|‖v‖ − 1|`.
        tolerance: f64,
    },
    /// `{what} is not {rule} ({symbol} = {value:.3e})`: a component that should vanish
    /// ("fan direction is not horizontal (f_z = 1.000e-3)").
    Deviation {
        /// The vector.
        what: &'static str,
        /// The property it lacks ("horizontal").
        rule: &'static str,
        /// The component's symbol ("f_z").
        symbol: &'static str,
        /// The component's value.
        value: f64,
    },
    /// `the sensor is upside down or on its side (u_z = {u_z:.6})`: an attitude whose
    /// up vector has `u_z ≤ 0`.
    UpsideDown {
        /// The up vector's vertical component in the sensor frame.
        u_z: f64,
    },
    /// `{tilt:.6} rad turns the sweep plane to vertical (t − tilt = {t:.6} rad)`: a
    /// Lighthouse sweep's tilt with `|t − tilt| ≥ π/2`.
    VerticalSweepPlane {
        /// The calibration tilt, radians.
        tilt: f64,
        /// The resulting plane tilt `t − tilt`, radians.
        t: f64,
    },
    /// `half-widths ({half_azimuth}, {half_elevation}) rad must lie in (0, π] and (0, π/2]`.
    FieldOfView {
        /// Half-width in azimuth given, radians.
        half_azimuth: f64,
        /// Half-height in elevation given, radians.
        half_elevation: f64,
    },
    /// `an {given} reading was given`: a reading of another sensor model.
    WrongReading {
        /// The model whose reading was given ("accelerometer").
        given: &'static str,
    },
    /// `the {sensor} gives no attitude for it`: a reading the sensor cannot invert.
    NoAttitude {
        /// The sensor ("inclinometer").
        sensor: &'static str,
    },
    /// `{what} is not {property}` (`not {property}` when `what` is empty): a matrix or
    /// value without a property no other variant states with data ("symmetric",
    /// "positive definite").
    Lacks {
        /// The subject ("the propagated covariance"), or empty.
        what: &'static str,
        /// The property it lacks.
        property: &'static str,
    },
    /// `{found}: {rule}` ("1: at least 2 are needed for a spread"): a count below the
    /// fixed rule's minimum.
    CountBreaks {
        /// How many were given.
        found: usize,
        /// The rule, as a fixed sentence.
        rule: &'static str,
    },
    /// `{value} is not in 1..={count} ({what})`: a count or index beyond a list's length.
    NotInCount {
        /// The value given.
        value: usize,
        /// The list's length.
        count: usize,
        /// The list ("the candidates").
        what: &'static str,
    },
    /// `"{given}" is not {choices}`: a name that is none of the choices (the name
    /// echoed as given: it is data, not a reason).
    UnknownName {
        /// The name given.
        given: String,
        /// The choices ("yaw, a or d").
        choices: &'static str,
    },
    /// `({heading}, {position}) must be finite, ≥ 0 and not both zero`: a criterion's
    /// two weights.
    Weights {
        /// The heading weight given.
        heading: f64,
        /// The position weight given.
        position: f64,
    },
    /// `the stable threshold {stable:.3e} rad is not below the recalibration limit
    /// {limit:.3e} rad`: a monitor's thresholds out of order.
    ThresholdOrder {
        /// The stable threshold, radians.
        stable: f64,
        /// The recalibration limit, radians.
        limit: f64,
    },
}

impl Invalid {
    /// [`Invalid::Of`]: `reason` about a part of `owner`.
    pub fn of(owner: &'static str, reason: Invalid) -> Self {
        Invalid::Of {
            owner,
            reason: Box::new(reason),
        }
    }
}

/// `{what} is ` or nothing.
fn subject(f: &mut fmt::Formatter<'_>, what: &str) -> fmt::Result {
    if what.is_empty() {
        Ok(())
    } else {
        write!(f, "{what} is ")
    }
}

/// `{what} {value} {unit}`, leaving out an empty `what` or `unit`.
fn quantity(f: &mut fmt::Formatter<'_>, what: &str, value: f64, unit: &str) -> fmt::Result {
    if !what.is_empty() {
        write!(f, "{what} ")?;
    }
    write!(f, "{value}")?;
    if !unit.is_empty() {
        write!(f, " {unit}")?;
    }
    Ok(())
}

impl fmt::Display for Invalid {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Invalid::NotFinite { what } => {
                subject(f, what)?;
                f.write_str("not finite")
            }
            Invalid::NotPositive { value } => write!(f, "{value} is not positive"),
            Invalid::Negative { value } => write!(f, "{value} is negative"),
            Invalid::NotSigma { value } => write!(f, "{value} is not a non-negative finite σ"),
            Invalid::NotSigmaOf { what, index, value } => {
                write!(
                    f,
                    "σ of {what} {index} is {value}, not a non-negative finite σ"
                )
            }
            Invalid::NotPositiveFinite { value, what } => {
                write!(f, "{value} is not a positive finite {what}")
            }
            Invalid::NotProbability { value } => {
                write!(f, "{value} is not a probability in (0, 1)")
            }
            Invalid::OutOfRange { min, max, value } => {
                write!(f, "{value} is outside [{min}, {max}]")
            }
            Invalid::WrongCount {
                what,
                found,
                expected,
                per,
            } => {
                let what = if what.is_empty() { "given" } else { what };
                write!(f, "{found} {what} for {expected} {per}")
            }
            Invalid::NotSquare { what, rows, cols } => {
                write!(f, "{what} is {rows}×{cols}, not square")
            }
            Invalid::WrongShape {
                what,
                rows,
                cols,
                expected_rows,
                expected_cols,
            } => match ((rows, cols), (expected_rows, expected_cols)) {
                ((Some(r), Some(c)), (Some(er), Some(ec))) => {
                    write!(f, "{what} is {r}×{c}, not {er}×{ec} finite")
                }
                ((Some(r), Some(c)), _) => {
                    write!(f, "{what} is {r}×{c}, not a finite square matrix")
                }
                (_, (Some(er), Some(ec))) => {
                    write!(f, "{what} is not a finite {er}×{ec} matrix")
                }
                _ => write!(f, "{what} is not a finite square matrix"),
            },
            Invalid::NotSymmetric { what, asymmetry } => {
                write!(f, "{what} is not symmetric (asymmetry {asymmetry:.3e})")
            }
            Invalid::NotPositiveSemidefinite { what, eigenvalue } => {
                subject(f, what)?;
                f.write_str("not positive semidefinite")?;
                match eigenvalue {
                    Some(e) => write!(f, " (eigenvalue {e:.3e})"),
                    None => Ok(()),
                }
            }
            Invalid::NotSymmetricPsd { size } => {
                write!(
                    f,
                    "not a symmetric positive semidefinite {size}×{size} matrix"
                )
            }
            Invalid::Singular { what } => {
                subject(f, what)?;
                f.write_str("singular")
            }
            Invalid::NoSuchItem { index, count, what } => {
                write!(f, "{index} is not one of the {count} {what}")
            }
            Invalid::NotPermutation { what } => write!(f, "not a permutation of the {what}"),
            Invalid::Duplicate { what } => {
                if what.is_empty() {
                    f.write_str("given more than once")
                } else {
                    write!(f, "{what} given more than once")
                }
            }
            Invalid::Empty { what } => {
                subject(f, what)?;
                f.write_str("empty")
            }
            Invalid::NotUnit { what, norm } => {
                write!(f, "{what} is not a unit vector (norm {norm})")
            }
            Invalid::Required(s) | Invalid::Conflict(s) => f.write_str(s),
            Invalid::Of { owner, reason } => write!(f, "the {owner} {reason}"),
            Invalid::Entry {
                what,
                index,
                reason,
            } => write!(f, "{what} {index}'s {reason}"),
            Invalid::NonFiniteOutput { owner, what } => {
                write!(f, "the {owner} gives a non-finite {what}")
            }
            Invalid::NotPositiveAndFinite { what, value, unit } => {
                quantity(f, what, *value, unit)?;
                f.write_str(" is not positive and finite")
            }
            Invalid::Breaks {
                what,
                value,
                unit,
                rule,
            } => {
                quantity(f, what, *value, unit)?;
                write!(f, " is {rule}")
            }
            Invalid::UnsupportedCount {
                found,
                what,
                min,
                max,
            } => write!(f, "{found} {what} ({min} to {max} supported)"),
            Invalid::TooManyComponents { found, max } => write!(
                f,
                "its reading has {found} components, at most {max} are supported"
            ),
            Invalid::CountGiven { rule, found } => write!(f, "{rule}, {found} given"),
            Invalid::NotUnitWithin {
                what,
                norm,
                tolerance,
            } => write!(
                f,
                "{what} has length {norm:.12}, not 1 within {tolerance:e}"
            ),
            Invalid::Deviation {
                what,
                rule,
                symbol,
                value,
            } => write!(f, "{what} is not {rule} ({symbol} = {value:.3e})"),
            Invalid::UpsideDown { u_z } => write!(
                f,
                "the sensor is upside down or on its side (u_z = {u_z:.6})"
            ),
            Invalid::VerticalSweepPlane { tilt, t } => write!(
                f,
                "{tilt:.6} rad turns the sweep plane to vertical (t − tilt = {t:.6} rad)"
            ),
            Invalid::FieldOfView {
                half_azimuth,
                half_elevation,
            } => write!(
                f,
                "half-widths ({half_azimuth}, {half_elevation}) rad must lie in (0, π] and (0, π/2]"
            ),
            Invalid::WrongReading { given } => write!(f, "an {given} reading was given"),
            Invalid::NoAttitude { sensor } => write!(f, "the {sensor} gives no attitude for it"),
            Invalid::Lacks { what, property } => {
                subject(f, what)?;
                write!(f, "not {property}")
            }
            Invalid::CountBreaks { found, rule } => write!(f, "{found}: {rule}"),
            Invalid::NotInCount { value, count, what } => {
                write!(f, "{value} is not in 1..={count} ({what})")
            }
            Invalid::UnknownName { given, choices } => write!(f, "\"{given}\" is not {choices}"),
            Invalid::Weights { heading, position } => write!(
                f,
                "({heading}, {position}) must be finite, ≥ 0 and not both zero"
            ),
            Invalid::ThresholdOrder { stable, limit } => write!(
                f,
                "the stable threshold {stable:.3e} rad is not below the recalibration limit \
                 {limit:.3e} rad"
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sentences() {
        let cases: Vec<(Invalid, &str)> = vec![
            (Invalid::NotFinite { what: "" }, "not finite"),
            (
                Invalid::NotFinite { what: "covariance" },
                "covariance is not finite",
            ),
            (
                Invalid::NotSigma { value: -1.0 },
                "-1 is not a non-negative finite σ",
            ),
            (
                Invalid::WrongCount {
                    what: "sensitivities",
                    found: 3,
                    expected: 4,
                    per: "postures",
                },
                "3 sensitivities for 4 postures",
            ),
            (
                Invalid::WrongCount {
                    what: "",
                    found: 3,
                    expected: 4,
                    per: "postures",
                },
                "3 given for 4 postures",
            ),
            (
                Invalid::NotSquare {
                    what: "covariance",
                    rows: 2,
                    cols: 3,
                },
                "covariance is 2×3, not square",
            ),
            (
                Invalid::WrongShape {
                    what: "common-error sensitivity",
                    rows: Some(2),
                    cols: Some(4),
                    expected_rows: Some(3),
                    expected_cols: Some(4),
                },
                "common-error sensitivity is 2×4, not 3×4 finite",
            ),
            (
                Invalid::of(
                    "inclinometer",
                    Invalid::WrongShape {
                        what: "reading covariance",
                        rows: Some(2),
                        cols: Some(3),
                        expected_rows: None,
                        expected_cols: None,
                    },
                ),
                "the inclinometer reading covariance is 2×3, not a finite square matrix",
            ),
            (
                Invalid::NotPositiveSemidefinite {
                    what: "covariance",
                    eigenvalue: Some(-1e-3),
                },
                "covariance is not positive semidefinite (eigenvalue -1.000e-3)",
            ),
            (
                Invalid::NoSuchItem {
                    index: 9,
                    count: 8,
                    what: "postures",
                },
                "9 is not one of the 8 postures",
            ),
            (
                Invalid::NotSymmetricPsd { size: 2 },
                "not a symmetric positive semidefinite 2×2 matrix",
            ),
            (Invalid::NotPositive { value: 0.0 }, "0 is not positive"),
            (Invalid::Negative { value: -2.5 }, "-2.5 is negative"),
            (
                Invalid::NotSigmaOf {
                    what: "parameter",
                    index: 2,
                    value: f64::NAN,
                },
                "σ of parameter 2 is NaN, not a non-negative finite σ",
            ),
            (
                Invalid::NotPositiveFinite {
                    value: f64::INFINITY,
                    what: "penalty factor",
                },
                "inf is not a positive finite penalty factor",
            ),
            (
                Invalid::NotProbability { value: 1.5 },
                "1.5 is not a probability in (0, 1)",
            ),
            (
                Invalid::OutOfRange {
                    min: 0.0,
                    max: 1.0,
                    value: 3.0,
                },
                "3 is outside [0, 1]",
            ),
            (
                Invalid::WrongShape {
                    what: "up-vector Jacobian",
                    rows: None,
                    cols: None,
                    expected_rows: Some(3),
                    expected_cols: Some(2),
                },
                "up-vector Jacobian is not a finite 3×2 matrix",
            ),
            (
                Invalid::WrongShape {
                    what: "matrix",
                    rows: None,
                    cols: None,
                    expected_rows: None,
                    expected_cols: None,
                },
                "matrix is not a finite square matrix",
            ),
            (
                Invalid::NotSymmetric {
                    what: "covariance",
                    asymmetry: 0.25,
                },
                "covariance is not symmetric (asymmetry 2.500e-1)",
            ),
            (
                Invalid::NotPositiveSemidefinite {
                    what: "covariance",
                    eigenvalue: None,
                },
                "covariance is not positive semidefinite",
            ),
            (
                Invalid::Singular {
                    what: "the pair's covariance",
                },
                "the pair's covariance is singular",
            ),
            (
                Invalid::NotPermutation { what: "postures" },
                "not a permutation of the postures",
            ),
            (
                Invalid::Duplicate { what: "target 3" },
                "target 3 given more than once",
            ),
            (Invalid::Duplicate { what: "" }, "given more than once"),
            (Invalid::Empty { what: "list" }, "list is empty"),
            (Invalid::Empty { what: "" }, "empty"),
            (
                Invalid::NotUnit {
                    what: "axis",
                    norm: 2.0,
                },
                "axis is not a unit vector (norm 2)",
            ),
            (
                Invalid::Required("must lie in (0, 1)"),
                "must lie in (0, 1)",
            ),
            (Invalid::Conflict("a needs b"), "a needs b"),
            (
                Invalid::Entry {
                    what: "posture",
                    index: 3,
                    reason: Box::new(Invalid::NotFinite { what: "matrix" }),
                },
                "posture 3's matrix is not finite",
            ),
            (
                Invalid::NonFiniteOutput {
                    owner: "inclinometer",
                    what: "up vector",
                },
                "the inclinometer gives a non-finite up vector",
            ),
            (
                Invalid::NotPositiveAndFinite {
                    what: "revolution period",
                    value: -1.0,
                    unit: "s",
                },
                "revolution period -1 s is not positive and finite",
            ),
            (
                Invalid::NotPositiveAndFinite {
                    what: "",
                    value: 0.0,
                    unit: "",
                },
                "0 is not positive and finite",
            ),
            (
                Invalid::Breaks {
                    what: "",
                    value: 1.5,
                    unit: "",
                    rule: "not in (0, 1)",
                },
                "1.5 is not in (0, 1)",
            ),
            (
                Invalid::Breaks {
                    what: "dt =",
                    value: 0.0,
                    unit: "s",
                    rule: "not positive",
                },
                "dt = 0 s is not positive",
            ),
            (
                Invalid::UnsupportedCount {
                    found: 9,
                    what: "fans",
                    min: 1,
                    max: 8,
                },
                "9 fans (1 to 8 supported)",
            ),
            (
                Invalid::TooManyComponents { found: 9, max: 8 },
                "its reading has 9 components, at most 8 are supported",
            ),
            (
                Invalid::CountGiven {
                    rule: "a base station has 2 sweeps",
                    found: 3,
                },
                "a base station has 2 sweeps, 3 given",
            ),
            (
                Invalid::NotUnitWithin {
                    what: "normal",
                    norm: 1.5,
                    tolerance: 1e-9,
                },
                "normal has length 1.500000000000, not 1 within 1e-9",
            ),
            (
                Invalid::Deviation {
                    what: "fan direction",
                    rule: "horizontal",
                    symbol: "f_z",
                    value: 0.001,
                },
                "fan direction is not horizontal (f_z = 1.000e-3)",
            ),
            (
                Invalid::UpsideDown { u_z: -0.5 },
                "the sensor is upside down or on its side (u_z = -0.500000)",
            ),
            (
                Invalid::VerticalSweepPlane { tilt: 2.0, t: -1.5 },
                "2.000000 rad turns the sweep plane to vertical (t − tilt = -1.500000 rad)",
            ),
            (
                Invalid::FieldOfView {
                    half_azimuth: 4.0,
                    half_elevation: 0.5,
                },
                "half-widths (4, 0.5) rad must lie in (0, π] and (0, π/2]",
            ),
            (
                Invalid::WrongReading {
                    given: "accelerometer",
                },
                "an accelerometer reading was given",
            ),
            (
                Invalid::NoAttitude {
                    sensor: "inclinometer",
                },
                "the inclinometer gives no attitude for it",
            ),
            (
                Invalid::Lacks {
                    what: "the propagated covariance",
                    property: "positive definite",
                },
                "the propagated covariance is not positive definite",
            ),
            (
                Invalid::Lacks {
                    what: "",
                    property: "symmetric",
                },
                "not symmetric",
            ),
            (
                Invalid::CountBreaks {
                    found: 1,
                    rule: "at least 2 are needed for a spread",
                },
                "1: at least 2 are needed for a spread",
            ),
            (
                Invalid::NotInCount {
                    value: 7,
                    count: 5,
                    what: "the candidates",
                },
                "7 is not in 1..=5 (the candidates)",
            ),
            (
                Invalid::UnknownName {
                    given: "e".into(),
                    choices: "yaw, a or d",
                },
                "\"e\" is not yaw, a or d",
            ),
            (
                Invalid::Weights {
                    heading: -1.0,
                    position: 0.0,
                },
                "(-1, 0) must be finite, ≥ 0 and not both zero",
            ),
            (
                Invalid::ThresholdOrder {
                    stable: 2e-5,
                    limit: 1e-5,
                },
                "the stable threshold 2.000e-5 rad is not below the recalibration limit 1.000e-5 rad",
            ),
        ];
        let mut seen = [false; VARIANTS];
        for (r, s) in cases {
            assert_eq!(r.to_string(), s);
            seen[variant(&r)] = true;
        }
        assert!(seen.iter().all(|&b| b), "a variant has no case: {seen:?}");
    }

    const VARIANTS: usize = 43;

    /// The variant's number: an exhaustive match, so that a new variant must be added
    /// here (and then to the cases above, or the test fails).
    fn variant(r: &Invalid) -> usize {
        match r {
            Invalid::NotFinite { .. } => 0,
            Invalid::NotPositive { .. } => 1,
            Invalid::Negative { .. } => 2,
            Invalid::NotSigma { .. } => 3,
            Invalid::NotSigmaOf { .. } => 4,
            Invalid::NotPositiveFinite { .. } => 5,
            Invalid::NotProbability { .. } => 6,
            Invalid::OutOfRange { .. } => 7,
            Invalid::WrongCount { .. } => 8,
            Invalid::NotSquare { .. } => 9,
            Invalid::WrongShape { .. } => 10,
            Invalid::NotSymmetric { .. } => 11,
            Invalid::NotPositiveSemidefinite { .. } => 12,
            Invalid::NotSymmetricPsd { .. } => 13,
            Invalid::Singular { .. } => 14,
            Invalid::NoSuchItem { .. } => 15,
            Invalid::NotPermutation { .. } => 16,
            Invalid::Duplicate { .. } => 17,
            Invalid::Empty { .. } => 18,
            Invalid::NotUnit { .. } => 19,
            Invalid::Required(_) => 20,
            Invalid::Conflict(_) => 21,
            Invalid::Of { .. } => 22,
            Invalid::Entry { .. } => 23,
            Invalid::NonFiniteOutput { .. } => 24,
            Invalid::NotPositiveAndFinite { .. } => 25,
            Invalid::Breaks { .. } => 26,
            Invalid::UnsupportedCount { .. } => 27,
            Invalid::TooManyComponents { .. } => 28,
            Invalid::CountGiven { .. } => 29,
            Invalid::NotUnitWithin { .. } => 30,
            Invalid::Deviation { .. } => 31,
            Invalid::UpsideDown { .. } => 32,
            Invalid::VerticalSweepPlane { .. } => 33,
            Invalid::FieldOfView { .. } => 34,
            Invalid::WrongReading { .. } => 35,
            Invalid::NoAttitude { .. } => 36,
            Invalid::Lacks { .. } => 37,
            Invalid::ThresholdOrder { .. } => 38,
            Invalid::CountBreaks { .. } => 39,
            Invalid::NotInCount { .. } => 40,
            Invalid::Weights { .. } => 41,
            Invalid::UnknownName { .. } => 42,
        }
    }
}
