//! The scenario of issue 12: a network of four tracked transmitters over one simulated
//! hour, with the receiver positioning error of four ways of knowing the poses.
//!
//! # The scenario ([`TrackingScenario::issue12`])
//! Four transmitters stand outside the corners of a 10 m × 6 m floor (H: `x` along
//! the 10 m, `y` along the 6 m, `z` up; the floor is `z = 0`), each tilted by a few
//! tenths of a degree and turned towards the floor's centre. Each has three reference
//! receivers of its own at 3.5, 7.5 and 5 m, at −100°, +20° and +130° of azimuth from
//! the direction of the floor's centre, at heights 0.2, 2.5 and 1.8 m, surveyed exactly. The noise is the paper's (docs/model.md): 0.87″ per
//! scan angle ([`FanTransmitter::typical`]), 2″ per inclinometer axis
//! ([`Inclinometer::default`]). The stands drift by a random walk of 60″ (1σ) per
//! hour in tilt and in heading and 200 µm per hour in position
//! ([`StandMotion::from_drift`]; the tracker is given this motion model). Transmitter
//! `T2` is knocked at 35 % of the run by a rotation of 0.1° (about `(1, 1, 1)/√3` in H)
//! and 50 µm; reference `T3.R2` moves by 1 mm (horizontally, across its line of sight)
//! at 70 % of the run. Every transmitter's head turns at 50 rev/s: each revolution is
//! an epoch of the trackers, and every 50th (1 Hz) is an output epoch, at which a grid
//! of 8 × 5 receivers over the floor (heights 0.5 and 1.5 m alternating) is positioned
//! by [`locate`] from all four transmitters — one draw of scan-angle noise per
//! receiver, the same for every method, so the methods differ only by their poses.
//!
//! # The methods ([`Method`])
//! - *No compensation*: the initial poses (from resection at t = 0: the truth with an
//!   error drawn from σ = 1″ per rotation and 10 µm per coordinate, the trackers'
//!   initial covariance).
//! - *Tilt only*: eq. 15 through [`Compensator`] with the paper's gauge, the reference
//!   reading the mean of the first second's readings, each output epoch's reading the
//!   mean of that second's 50 readings, the translation corrected about the stand's
//!   origin (the stand turns about it: [`CompensatorOptions::pivot`]).
//! - *References only*: a [`Tracker`] fed the reference sweeps without the tilt
//!   readings.
//! - *Fused*: a [`Tracker`] fed both.
//! - *True poses*: the error the scan-angle noise alone gives.
//!
//! The run streams (memory bounded by the output table): [`run_tracking_scenario`].

use super::stand::{DriftingStand, Knock, ReferenceMove, StandScenario};
use super::SimError;
use crate::compensation::{Compensator, CompensatorOptions, ReferenceState};
use crate::frames::{Point, Pose, Rotation, H, T};
use crate::network::positioning::{locate, PositioningOptions, Sighting};
use crate::sensors::{FanTransmitter, Inclinometer, SweepModel, TiltReading, ARCSEC};
use crate::tracking::{
    InitialPose, ReferenceReceiver, StandMotion, TiltCalibration, TrackedPose, Tracker,
    TrackerOptions, TrackingStatus,
};
use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use std::f64::consts::TAU;
use std::io::Write;
use std::sync::Arc;

/// The five ways of knowing the poses, in table order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Method {
    /// The initial poses, never updated.
    NoCompensation,
    /// Eq. 15 from the tilt readings ([`Compensator`]).
    TiltOnly,
    /// The tracker without its tilt sensor.
    ReferencesOnly,
    /// The tracker with its tilt sensor and the references.
    Fused,
    /// The true poses (the error of the scan-angle noise alone).
    TruePoses,
}

impl Method {
    /// Every method, in table order.
    pub const ALL: [Method; 5] = [
        Method::NoCompensation,
        Method::TiltOnly,
        Method::ReferencesOnly,
        Method::Fused,
        Method::TruePoses,
    ];

    /// Its name in tables and CSV: `none`, `tilt-only`, `references-only`, `fused`,
    /// `true-poses`.
    pub fn as_str(self) -> &'static str {
        match self {
            Method::NoCompensation => "none",
            Method::TiltOnly => "tilt-only",
            Method::ReferencesOnly => "references-only",
            Method::Fused => "fused",
            Method::TruePoses => "true-poses",
        }
    }
}

/// The scenario's settings ([`TrackingScenario::issue12`] for the issue's).
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct TrackingScenario {
    /// Simulated time, s.
    pub duration: f64,
    /// Revolutions (tracker epochs) per second.
    pub rate: f64,
    /// Every how many epochs an output epoch is (50 at 50 rev/s: 1 Hz).
    pub output_every: usize,
    /// The stands' random walk (the trackers are given the same).
    pub motion: StandMotion,
    /// The knock: transmitter index (0-based), time (s), rotation vector in H (rad),
    /// shift (m, in H).
    pub knock: Option<(usize, f64, Vector3<f64>, Vector3<f64>)>,
    /// The moving reference: transmitter index, reference index (0-based, of that
    /// transmitter's three), time (s), size of the shift (m; horizontal, across the
    /// line of sight from the transmitter).
    pub moved_reference: Option<(usize, usize, f64, f64)>,
    /// Seconds after the knock excluded from the comparison with the true poses.
    pub settle: f64,
    /// The grid of receivers: points along `x` and along `y`.
    pub grid: (usize, usize),
    /// 1σ of the initial poses' error: per rotation (rad), per coordinate (m).
    pub initial_sigma: (f64, f64),
    /// The trackers' options.
    pub options: TrackerOptions,
    /// The seed of every draw.
    pub seed: u64,
}

impl TrackingScenario {
    /// The scenario of issue 12 (module docs): one hour at 50 rev/s, output at 1 Hz,
    /// seed 12.
    pub fn issue12() -> Self {
        Self::issue12_for(3600.0)
    }

    /// The same scenario over `duration` seconds (the knock at 35 %, the reference's
    /// move at 70 % of it, the motion densities those of the hour).
    pub fn issue12_for(duration: f64) -> Self {
        let deg = std::f64::consts::PI / 180.0;
        Self {
            duration,
            rate: 50.0,
            output_every: 50,
            motion: StandMotion::from_drift(60.0 * ARCSEC, 60.0 * ARCSEC, 200e-6, 3600.0),
            knock: Some((
                1,
                (0.35 * duration).round(),
                Vector3::new(1.0, 1.0, 1.0).normalize() * 0.1 * deg,
                Vector3::new(30e-6, -30e-6, 25e-6),
            )),
            moved_reference: Some((2, 1, (0.7 * duration).round() + 0.5, 1e-3)),
            settle: 5.0,
            grid: (8, 5),
            initial_sigma: (ARCSEC, 10e-6),
            options: TrackerOptions::default(),
            seed: 12,
        }
    }

    /// The expected false alarms per hour of the trackers' options for the whole
    /// network (four transmitters, four items each: three references and the tilt
    /// reading, at `rate` epochs per second; [`TrackerOptions::false_alarms_per_hour`]).
    pub fn false_alarms_per_hour(&self) -> f64 {
        4.0 * self.options.false_alarms_per_hour(4, self.rate)
    }
}

/// The error of one transmitter's pose by one method at an output epoch, in the
/// stand's terms (true ⊟ estimate: ω, Δo; [`TrackedPose::stand_error`]).
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct PoseError {
    /// `√(ω_x² + ω_y²)`, rad.
    pub tilt: f64,
    /// `ω_z`, rad (signed).
    pub heading: f64,
    /// `Δo` (the origin's error in H), m.
    pub position: Vector3<f64>,
    /// The reported 1σ of the heading, rad (trackers only).
    pub sigma_heading: Option<f64>,
    /// The reported 1σ of the position, `√(σ_x² + σ_y² + σ_z²)`, m (trackers only).
    pub sigma_position: Option<f64>,
    /// The tracker's status word at this epoch ([`TrackingStatus::as_str`]; trackers
    /// only).
    pub status: Option<&'static str>,
}

impl PoseError {
    fn of(est: &Pose<H, T>, truth: &Pose<H, T>) -> Self {
        let e: Vector6<f64> = crate::tracking::stand_error(est, truth);
        Self {
            tilt: e[0].hypot(e[1]),
            heading: e[2],
            position: Vector3::new(e[3], e[4], e[5]),
            sigma_heading: None,
            sigma_position: None,
            status: None,
        }
    }

    fn of_tracked(out: &TrackedPose, truth: &Pose<H, T>) -> Self {
        let s = out.sigma();
        Self {
            sigma_heading: Some(s.heading),
            sigma_position: Some(s.position.norm()),
            status: Some(out.status.as_str()),
            ..Self::of(&out.pose, truth)
        }
    }
}

/// One method at one output epoch.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct MethodEpoch {
    /// The method.
    pub method: Method,
    /// The rms over the grid of the receivers' position error, m.
    pub receiver_rms: f64,
    /// Receivers of the grid that could not be positioned (not in the rms).
    pub failed: usize,
    /// Each transmitter's pose error, in transmitter order.
    pub poses: Vec<PoseError>,
}

/// One output epoch: every method.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct ScenarioEpoch {
    /// Time, s.
    pub time: f64,
    /// The methods in [`Method::ALL`] order.
    pub methods: Vec<MethodEpoch>,
}

impl ScenarioEpoch {
    /// The row of `method`.
    pub fn method(&self, method: Method) -> &MethodEpoch {
        &self.methods[Method::ALL
            .iter()
            .position(|m| *m == method)
            .unwrap_or_default()]
    }
}

/// A status of a tracker other than tracking or degraded, at any epoch (not only the
/// output epochs), recorded where it changes.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct ScenarioEvent {
    /// Time, s.
    pub time: f64,
    /// The transmitter's index.
    pub transmitter: usize,
    /// [`Method::Fused`] or [`Method::ReferencesOnly`].
    pub method: Method,
    /// The status.
    pub status: TrackingStatus,
}

/// The run of a [`TrackingScenario`].
#[derive(Debug, Clone)]
#[non_exhaustive]
pub struct ScenarioRun {
    /// The settings.
    pub scenario: TrackingScenario,
    /// The transmitters' ids (`T1` … `T4`).
    pub transmitters: Vec<String>,
    /// The output epochs.
    pub epochs: Vec<ScenarioEpoch>,
    /// The trackers' events.
    pub events: Vec<ScenarioEvent>,
    /// The id of the reference that moves, if any.
    pub moved_id: Option<Arc<str>>,
    /// Each transmitter's steady-state 1σ of the fused tracker at t = 0 (heading rad,
    /// position `√(σ_x² + σ_y² + σ_z²)` m): the bound of the configuration.
    pub steady_state: Vec<(f64, f64)>,
}

/// The summary of a run against the issue's targets ([`ScenarioRun::summary`]).
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct ScenarioSummary {
    /// Per method ([`Method::ALL`] order): the rms over the output epochs of the
    /// receiver rms error, m.
    pub receiver_rms: Vec<(Method, f64)>,
    /// The largest ratio of the fused to the true-pose receiver rms error over the
    /// output epochs outside `[knock, knock + settle]`, and its time.
    pub worst_ratio: (f64, f64),
    /// Per transmitter, fused, over the output epochs outside the knock's window:
    /// `(rms heading error, rms reported heading σ, rms |Δo|, rms reported position σ)`.
    pub fused_spread: Vec<(f64, f64, f64, f64)>,
    /// Seconds from the reference's move to its declaration by the fused tracker.
    pub detection_delay: Option<f64>,
    /// Seconds from the knock to the fused tracker's re-initialisation.
    pub knock_delay: Option<f64>,
    /// Events of the fused trackers that are neither the declared move nor the knock's
    /// re-initialisation (and its settling window): false alarms.
    pub false_alarms: Vec<ScenarioEvent>,
    /// The expected false alarms of the options over the run (the network).
    pub expected_false_alarms: f64,
}

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    StandardNormal.sample(rng)
}

/// Geometry of the scenario: per transmitter its origin (H), its Euler angles
/// `R_TH = from_euler_zyx(roll, pitch, heading)`, and its three references.
fn geometry() -> Vec<(Vector3<f64>, [f64; 3], Vec<ReferenceReceiver>)> {
    let deg = std::f64::consts::PI / 180.0;
    let corners = [
        (Vector3::new(-1.0, -1.0, 1.0), [0.25, -0.15]),
        (Vector3::new(11.0, -1.0, 1.2), [-0.2, 0.3]),
        (Vector3::new(11.0, 7.0, 1.0), [0.1, 0.2]),
        (Vector3::new(-1.0, 7.0, 1.2), [-0.3, -0.1]),
    ];
    let centre = Vector3::<f64>::new(5.0, 3.0, 0.0);
    corners
        .iter()
        .enumerate()
        .map(|(j, (o, tilt))| {
            let to = centre - o;
            let az = to.y.atan2(to.x);
            let refs = [(-100.0, 3.5, 0.2), (20.0, 7.5, 2.5), (130.0, 5.0, 1.8)]
                .iter()
                .enumerate()
                .map(|(k, (a, d, z)): (usize, &(f64, f64, f64))| {
                    let a = az + a * deg;
                    let p = Point::new(o.x + d * a.cos(), o.y + d * a.sin(), *z);
                    ReferenceReceiver::new(format!("T{}.R{}", j + 1, k + 1), p, Matrix3::zeros())
                })
                .collect();
            // The head's x axis turned 20° off the centre direction.
            (*o, [tilt[0] * deg, tilt[1] * deg, az - 20.0 * deg], refs)
        })
        .collect()
}

/// The grid of receivers over the floor (H, m).
fn grid(nx: usize, ny: usize) -> Vec<Vector3<f64>> {
    let mut pts = Vec::with_capacity(nx * ny);
    for i in 0..nx {
        for k in 0..ny {
            let x = 1.0 + 8.0 * i as f64 / (nx.max(2) - 1) as f64;
            let y = 1.0 + 4.0 * k as f64 / (ny.max(2) - 1) as f64;
            let z = if (i + k) % 2 == 0 { 0.5 } else { 1.5 };
            pts.push(Vector3::new(x, y, z));
        }
    }
    pts
}

/// Runs the scenario (module docs) and returns its output table; `progress` is called
/// with the fraction done after every output epoch.
///
/// # Errors
/// [`SimError::BadConfig`] naming the setting refused (a duration, rate, grid or
/// index out of its domain, a tracker that refuses its setup or an epoch),
/// [`SimError::Sensor`] where a tilt reading cannot be drawn.
pub fn run_tracking_scenario(
    sc: &TrackingScenario,
    mut progress: impl FnMut(f64),
) -> Result<ScenarioRun, SimError> {
    let bad = |item: &str, reason: String| SimError::BadConfig {
        item: item.into(),
        reason,
    };
    if !(sc.duration > 0.0 && sc.duration.is_finite()) {
        return Err(bad("scenario.duration", format!("{} s", sc.duration)));
    }
    if !(sc.rate > 0.0 && sc.rate.is_finite()) {
        return Err(bad("scenario.rate", format!("{} rev/s", sc.rate)));
    }
    if sc.output_every == 0 {
        return Err(bad("scenario.output_every", "must be at least 1".into()));
    }
    if sc.grid.0 < 2 || sc.grid.1 < 2 {
        return Err(bad(
            "scenario.grid",
            format!("{:?}: at least 2 × 2", sc.grid),
        ));
    }
    let (s_r, s_t) = sc.initial_sigma;
    if !(s_r > 0.0 && s_t > 0.0 && s_r.is_finite() && s_t.is_finite()) {
        return Err(bad(
            "scenario.initial_sigma",
            format!("{:?}: must be positive", sc.initial_sigma),
        ));
    }
    let geo = geometry();
    let n_tx = geo.len();
    if let Some((j, ..)) = sc.knock {
        if j >= n_tx {
            return Err(bad("scenario.knock", format!("transmitter {j} of {n_tx}")));
        }
    }
    if let Some((j, k, _, _)) = sc.moved_reference {
        if j >= n_tx || k >= 3 {
            return Err(bad(
                "scenario.moved_reference",
                format!("transmitter {j}, reference {k}: out of range"),
            ));
        }
    }
    let tx = FanTransmitter::typical();
    let sensor = Inclinometer::default();
    let deg = std::f64::consts::PI / 180.0;
    let r_ts: Rotation<T, crate::frames::I> =
        Rotation::from_euler_zyx(0.4 * deg, -0.7 * deg, 12.0 * deg);
    let mut rng = ChaCha8Rng::seed_from_u64(sc.seed);
    let init_cov = Matrix6::from_diagonal(&Vector6::new(
        s_r * s_r,
        s_r * s_r,
        s_r * s_r,
        s_t * s_t,
        s_t * s_t,
        s_t * s_t,
    ));
    let tracker_err = |e: crate::tracking::TrackerError| bad("scenario.tracker", e.to_string());
    let mut stands = Vec::with_capacity(n_tx);
    let mut fused = Vec::with_capacity(n_tx);
    let mut refs_only = Vec::with_capacity(n_tx);
    let mut initial = Vec::with_capacity(n_tx);
    let mut moved_id = None;
    let mut steady_state = Vec::with_capacity(n_tx);
    for (j, (o, e, refs)) in geo.iter().enumerate() {
        let r_th: Rotation<T, H> = Rotation::from_euler_zyx(e[0], e[1], e[2]);
        let r_ht = r_th.inverse();
        let truth = Pose::new(r_ht, -(r_ht.transform(o)));
        let mut stand = StandScenario::new(
            tx.clone(),
            sensor,
            r_ts,
            refs.clone(),
            truth,
            sc.motion,
            sc.rate,
        );
        if let Some((kj, time, rotation, shift)) = sc.knock {
            if kj == j {
                stand.knock = Some(Knock {
                    time,
                    rotation,
                    shift,
                });
            }
        }
        if let Some((mj, mk, time, size)) = sc.moved_reference {
            if mj == j {
                let p = refs[mk].position.coords();
                let los = p - o;
                let across = Vector3::z().cross(&los).normalize() * size;
                moved_id = Some(refs[mk].id.clone());
                stand.moved_reference = Some(ReferenceMove {
                    id: refs[mk].id.clone(),
                    time,
                    shift: across,
                });
            }
        }
        stands.push(DriftingStand::new(
            stand,
            sc.seed.wrapping_mul(31).wrapping_add(j as u64),
        )?);
        let d = Vector3::new(normal(&mut rng), normal(&mut rng), normal(&mut rng)) * s_r;
        let ep = Vector3::new(normal(&mut rng), normal(&mut rng), normal(&mut rng)) * s_t;
        let est = Pose::new(truth.rotation.retract(&(-d)), truth.translation - ep);
        let start = InitialPose::new(est, init_cov, 0.0);
        let make = || {
            Tracker::new(
                tx.clone(),
                sensor,
                TiltCalibration::new(r_ts, Matrix3::zeros()),
                start,
                refs.clone(),
                sc.motion,
                sc.options,
            )
        };
        let f = make().map_err(tracker_err)?;
        let ss = f.steady_state(1.0 / sc.rate, true).map_err(tracker_err)?;
        let s = ss.sigma(&est);
        steady_state.push((s.heading, s.position.norm()));
        fused.push(f);
        refs_only.push(make().map_err(tracker_err)?);
        initial.push(est);
    }
    let points = grid(sc.grid.0, sc.grid.1);
    let sigma = tx.scan_angle_sigma();
    let steps = (sc.duration * sc.rate).round() as u64;
    let outputs = steps / sc.output_every as u64;
    let mut epochs = Vec::with_capacity(outputs as usize);
    let mut events = Vec::new();
    let mut last_status: Vec<[Option<TrackingStatus>; 2]> = vec![[None, None]; n_tx];
    let mut sums = vec![(0.0, 0.0, 0usize); n_tx];
    let mut compensators: Vec<Option<Compensator>> = vec![None; n_tx];
    let mut last_fused: Vec<Option<TrackedPose>> = vec![None; n_tx];
    let mut last_refs: Vec<Option<TrackedPose>> = vec![None; n_tx];
    let mut truths = initial.clone();
    let opts = PositioningOptions::default();
    for step in 1..=steps {
        for j in 0..n_tx {
            let (mut epoch, truth) = stands[j].next_epoch()?;
            truths[j] = truth;
            let time = epoch.time;
            let out = fused[j].update(&epoch).map_err(tracker_err)?;
            let tilt = epoch.tilt.take();
            let out_r = refs_only[j].update(&epoch).map_err(tracker_err)?;
            for (m, (o, method)) in [(&out, Method::Fused), (&out_r, Method::ReferencesOnly)]
                .into_iter()
                .enumerate()
            {
                let notable = !matches!(
                    o.status,
                    TrackingStatus::Tracking | TrackingStatus::Degraded
                );
                if notable && last_status[j][m].as_ref() != Some(&o.status) {
                    events.push(ScenarioEvent {
                        time,
                        transmitter: j,
                        method,
                        status: o.status.clone(),
                    });
                }
                last_status[j][m] = Some(o.status.clone());
            }
            if let Some(r) = tilt {
                sums[j].0 += r.alpha;
                sums[j].1 += r.beta;
                sums[j].2 += 1;
            }
            if step % sc.output_every as u64 == 0 {
                last_fused[j] = Some(out);
                last_refs[j] = Some(out_r);
            }
        }
        if step % sc.output_every as u64 != 0 {
            continue;
        }
        let time = step as f64 / sc.rate;
        // The tilt-only poses: eq. 15 from this second's mean reading.
        let mut tilt_only = Vec::with_capacity(n_tx);
        for j in 0..n_tx {
            let (a, b, n) = sums[j];
            sums[j] = (0.0, 0.0, 0);
            let reading = TiltReading::new(a / n.max(1) as f64, b / n.max(1) as f64);
            if compensators[j].is_none() {
                let est = &initial[j];
                let origin = -(est.rotation.inverse().transform(&est.translation));
                let options = CompensatorOptions {
                    pivot: Some(Point::new(origin.x, origin.y, origin.z)),
                    reference_sigma: Some(sensor.sigma / (n.max(1) as f64).sqrt()),
                    ..CompensatorOptions::default()
                };
                let reference = ReferenceState {
                    rotation: est.rotation,
                    reading,
                    translation: Some(est.translation),
                };
                compensators[j] = Some(
                    Compensator::new(r_ts, None, reference, options)
                        .map_err(|e| bad("scenario.compensator", e.to_string()))?,
                );
            }
            let pose = match compensators[j].as_ref().map(|c| c.compensate(&reading)) {
                Some(Ok(c)) => {
                    Pose::new(c.rotation, c.translation.unwrap_or(initial[j].translation))
                }
                _ => initial[j],
            };
            tilt_only.push(pose);
        }
        let (Some(fused_now), Some(refs_now)) = (
            last_fused.iter().cloned().collect::<Option<Vec<_>>>(),
            last_refs.iter().cloned().collect::<Option<Vec<_>>>(),
        ) else {
            continue;
        };
        let poses_of = |m: Method| -> Vec<Pose<H, T>> {
            match m {
                Method::NoCompensation => initial.clone(),
                Method::TiltOnly => tilt_only.clone(),
                Method::ReferencesOnly => refs_now.iter().map(|o| o.pose).collect(),
                Method::Fused => fused_now.iter().map(|o| o.pose).collect(),
                Method::TruePoses => truths.clone(),
            }
        };
        let all_poses: Vec<Vec<Pose<H, T>>> = Method::ALL.iter().map(|m| poses_of(*m)).collect();
        let mut sq = [0.0f64; 5];
        let mut count = [0usize; 5];
        for p in &points {
            let angles: Vec<[Option<f64>; 2]> = truths
                .iter()
                .map(|truth| {
                    let pt = truth.transform(p);
                    let mut a = [None, None];
                    for (f, slot) in a.iter_mut().enumerate() {
                        *slot = tx
                            .scan_angle(f, &pt)
                            .ok()
                            .map(|v| (v + sigma * normal(&mut rng)).rem_euclid(TAU));
                    }
                    a
                })
                .collect();
            for (m, poses) in all_poses.iter().enumerate() {
                let sightings: Vec<Sighting<'_>> = poses
                    .iter()
                    .zip(&angles)
                    .map(|(pose, a)| Sighting {
                        transmitter: &tx,
                        pose: *pose,
                        angles: *a,
                        pose_covariance: None,
                    })
                    .collect();
                if let Ok(rep) = locate(&sightings, &opts) {
                    sq[m] += (rep.position.coords() - p).norm_squared();
                    count[m] += 1;
                }
            }
        }
        let methods = Method::ALL
            .iter()
            .enumerate()
            .map(|(m, method)| {
                let poses = (0..n_tx)
                    .map(|j| match method {
                        Method::Fused => PoseError::of_tracked(&fused_now[j], &truths[j]),
                        Method::ReferencesOnly => PoseError::of_tracked(&refs_now[j], &truths[j]),
                        _ => PoseError::of(&all_poses[m][j], &truths[j]),
                    })
                    .collect();
                MethodEpoch {
                    method: *method,
                    receiver_rms: if count[m] > 0 {
                        (sq[m] / count[m] as f64).sqrt()
                    } else {
                        f64::NAN
                    },
                    failed: points.len() - count[m],
                    poses,
                }
            })
            .collect();
        epochs.push(ScenarioEpoch { time, methods });
        progress(step as f64 / steps as f64);
    }
    Ok(ScenarioRun {
        scenario: sc.clone(),
        transmitters: (1..=n_tx).map(|j| format!("T{j}")).collect(),
        epochs,
        events,
        moved_id,
        steady_state,
    })
}

impl ScenarioRun {
    /// Whether `time` lies in the knock's window `[knock, knock + settle]`.
    pub fn in_knock_window(&self, time: f64) -> bool {
        match self.scenario.knock {
            Some((_, k, _, _)) => time >= k && time <= k + self.scenario.settle,
            None => false,
        }
    }

    /// The figures of the run against the issue's targets.
    pub fn summary(&self) -> ScenarioSummary {
        let outside: Vec<&ScenarioEpoch> = self
            .epochs
            .iter()
            .filter(|e| !self.in_knock_window(e.time))
            .collect();
        let receiver_rms = Method::ALL
            .iter()
            .map(|m| {
                let v: Vec<f64> = self
                    .epochs
                    .iter()
                    .map(|e| e.method(*m).receiver_rms)
                    .collect();
                (*m, rms(&v))
            })
            .collect();
        let worst_ratio = outside
            .iter()
            .map(|e| {
                (
                    e.method(Method::Fused).receiver_rms / e.method(Method::TruePoses).receiver_rms,
                    e.time,
                )
            })
            .fold((0.0, f64::NAN), |a, b| if !(b.0 <= a.0) { b } else { a });
        let n_tx = self.transmitters.len();
        let fused_spread = (0..n_tx)
            .map(|j| {
                let get = |f: &dyn Fn(&PoseError) -> f64| -> f64 {
                    let v: Vec<f64> = outside
                        .iter()
                        .map(|e| f(&e.method(Method::Fused).poses[j]))
                        .collect();
                    rms(&v)
                };
                (
                    get(&|p| p.heading),
                    get(&|p| p.sigma_heading.unwrap_or(f64::NAN)),
                    get(&|p| p.position.norm()),
                    get(&|p| p.sigma_position.unwrap_or(f64::NAN)),
                )
            })
            .collect();
        let moved = self.scenario.moved_reference;
        let detection_delay = match (moved, &self.moved_id) {
            (Some((j, _, t, _)), Some(id)) => self
                .events
                .iter()
                .find(|e| {
                    e.method == Method::Fused
                        && e.transmitter == j
                        && e.time >= t
                        && matches!(&e.status, TrackingStatus::ReferenceMoved { id: i } if i == id)
                })
                .map(|e| e.time - t),
            _ => None,
        };
        let knock_delay = self.scenario.knock.and_then(|(j, t, _, _)| {
            self.events
                .iter()
                .find(|e| {
                    e.method == Method::Fused
                        && e.transmitter == j
                        && e.time >= t
                        && e.status == TrackingStatus::Reinitialised
                })
                .map(|e| e.time - t)
        });
        let false_alarms = self
            .events
            .iter()
            .filter(|e| e.method == Method::Fused)
            .filter(|e| {
                let knock = matches!(self.scenario.knock, Some((j, t, _, _))
                    if j == e.transmitter && e.time >= t && e.time <= t + self.scenario.settle);
                let moved = match (moved, &self.moved_id) {
                    (Some((j, _, t, _)), Some(id)) => {
                        j == e.transmitter
                            && e.time >= t
                            && matches!(&e.status, TrackingStatus::ReferenceMoved { id: i } if i == id)
                    }
                    _ => false,
                };
                !knock && !moved
            })
            .cloned()
            .collect();
        let hours = self.scenario.duration / 3600.0;
        ScenarioSummary {
            receiver_rms,
            worst_ratio,
            fused_spread,
            detection_delay,
            knock_delay,
            false_alarms,
            expected_false_alarms: self.scenario.false_alarms_per_hour() * hours,
        }
    }

    /// Writes the table as CSV: a header, then one row per output epoch, method and
    /// transmitter — `time_s,method,receiver_rms_m,failed,transmitter,tilt_error_rad,
    /// heading_error_rad,position_error_m,sigma_heading_rad,sigma_position_m,status`
    /// (the σ and status empty for the methods that have none; SI units).
    ///
    /// # Errors
    /// The writer's.
    pub fn write_csv<W: Write>(&self, mut w: W) -> std::io::Result<()> {
        writeln!(
            w,
            "time_s,method,receiver_rms_m,failed,transmitter,tilt_error_rad,heading_error_rad,position_error_m,sigma_heading_rad,sigma_position_m,status"
        )?;
        let opt = |v: Option<f64>| v.map(|x| format!("{x:e}")).unwrap_or_default();
        for e in &self.epochs {
            for m in &e.methods {
                for (j, p) in m.poses.iter().enumerate() {
                    writeln!(
                        w,
                        "{},{},{:e},{},{},{:e},{:e},{:e},{},{},{}",
                        e.time,
                        m.method.as_str(),
                        m.receiver_rms,
                        m.failed,
                        self.transmitters[j],
                        p.tilt,
                        p.heading,
                        p.position.norm(),
                        opt(p.sigma_heading),
                        opt(p.sigma_position),
                        p.status.unwrap_or("")
                    )?;
                }
            }
        }
        Ok(())
    }
}

/// The rms of the finite values (NaN if none).
fn rms(v: &[f64]) -> f64 {
    let f: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if f.is_empty() {
        f64::NAN
    } else {
        (f.iter().map(|x| x * x).sum::<f64>() / f.len() as f64).sqrt()
    }
}
