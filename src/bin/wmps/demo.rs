//! `wmps demo`: the whole pipeline on the built-in rig, as a readable report.
//!
//! The horizontal frame, resection of every posture, calibration by every backend side
//! by side (result, σ, error, time), compensation of a tilting stand with the monitor,
//! the verification experiment (paper section 6), a short Monte Carlo (paper
//! section 5), a simulated network oriented with its error ellipses (issue 13;
//! `demo_network`) and the tracking scenario of issue 12 (`demo_tracking`), with the
//! plots written to the folder given by `--out`.

use crate::DemoArgs;
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::time::Instant;
use wmps::calibration::{calibrate, Backend, CalibrationProblem, CalibrationReport};
use wmps::compensation::{
    Compensator, CompensatorOptions, Monitor, MonitorSettings, ReferenceState, Status,
};
use wmps::frames::{Rotation, H, T};
use wmps::sensors::{Inclinometer, TiltReading, TiltSensorModel, ARCSEC};
use wmps::sim::montecarlo::{self, MonteCarloConfig, NamedBackend};
use wmps::sim::plot::{plot_montecarlo, plot_verification};
use wmps::sim::rig::{simulate, RigConfig};
use wmps::sim::verification::{verification, VerificationConfig};

fn err<E: std::fmt::Display>(context: &'static str) -> impl Fn(E) -> String {
    move |e| format!("demo, {context}: {e}")
}

/// Runs the subcommand.
pub fn run(args: &DemoArgs) -> Result<(), String> {
    let start = Instant::now();
    std::fs::create_dir_all(&args.out).map_err(|e| format!("--out {}: {e}", args.out.display()))?;
    outln!("wmps demo — rotary-laser transmitter with an inclinometer, after Guo et al. (2017)");
    outln!("seed {}; plots in {}/\n", args.seed, args.out.display());

    // ── 1. the simulated rig and the horizontal frame ────────────────────────────
    let rig = RigConfig::default().with_postures(14).with_mechanical(true);
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed);
    let sim = simulate(&rig, &mut rng).map_err(err("simulation"))?;
    let ds = &sim.dataset;
    outln!("1. Horizontal reference frame (paper section 3.3)");
    outln!(
        "   {} targets measured by the laser tracker; H built from the levelled ones by a least-squares plane.",
        ds.targets.len()
    );
    let cov = sim.horizontal_tilt_covariance;
    outln!(
        "   tilt of the built H against the true one: ({:+.2}, {:+.2})″, predicted 1σ ({:.2}, {:.2})″ — common to every posture\n",
        sim.horizontal_tilt.x / ARCSEC,
        sim.horizontal_tilt.y / ARCSEC,
        cov[(0, 0)].sqrt() / ARCSEC,
        cov[(1, 1)].sqrt() / ARCSEC
    );

    // ── 2. resection of every posture ────────────────────────────────────────────
    let t_res = Instant::now();
    let problem = CalibrationProblem::from_dataset(ds)
        .and_then(|p| p.with_horizontal_tilt(&cov))
        .map_err(err("resection"))?;
    let res_time = t_res.elapsed().as_secs_f64() * 1e6 / ds.postures.len() as f64;
    outln!("2. Space resection of every posture (section 3.3; maximum likelihood on SE(3))");
    outln!("   posture   tilt (°)   rms residual (″)   rotation error (″)   position error (µm)");
    for (n, (rep, truth)) in problem
        .resection_reports()
        .iter()
        .zip(&sim.truth.postures)
        .enumerate()
    {
        let tilt = rep.pose.rotation.z_image().z.clamp(-1.0, 1.0).acos();
        outln!(
            "   {:>7}   {:>8.3}   {:>16.2}   {:>18.2}   {:>19.1}",
            n + 1,
            tilt.to_degrees(),
            rep.rms_residual / ARCSEC,
            rep.pose.rotation.angle_to(&truth.rotation) / ARCSEC,
            (rep.pose.translation - truth.translation).norm() * 1e6
        );
    }
    outln!(
        "   ({:.1} µs per posture; errors include the common tilt of H and the target errors)\n",
        res_time
    );

    // ── 3. calibration by every backend ──────────────────────────────────────────
    let truth = sim.truth.r_ti.euler_zyx();
    outln!("3. Calibration of R_TI (sections 3.1–3.4), every backend on the same data");
    outln!(
        "   truth: roll {:+.5}°, pitch {:+.5}°, yaw {:+.5}°",
        truth.roll.to_degrees(),
        truth.pitch.to_degrees(),
        truth.yaw.to_degrees()
    );
    let obs = problem.observability();
    outln!(
        "   tilt spread of the postures {:.2}° (rms); condition {:.0}; yaw σ floor from the inclinometer alone {:.1}″",
        obs.tilt_spread.to_degrees(),
        obs.condition,
        obs.yaw_sigma_floor / ARCSEC
    );
    // The backends compared, as the Monte Carlo of section 6 takes them: any
    // `CalibrationBackend` can join this list (`NamedBackend::new`).
    let compared: Vec<NamedBackend> = Backend::ALL.map(NamedBackend::from).to_vec();
    let mut optimal: Option<CalibrationReport> = None;
    let mut warnings: Vec<String> = Vec::new();
    for (label, p) in [
        ("with the mechanical adjustment", problem.clone()),
        ("without it", problem.without_mechanical()),
    ] {
        outln!("   {label}:");
        outln!("     backend        σ roll  σ pitch   σ yaw (″)   error roll  pitch    yaw (″)   time (µs)");
        for nb in &compared {
            let (b, backend) = (nb.id(), nb.backend());
            let rep = calibrate(&p, backend).map_err(err("calibration"))?;
            // Each run on a fresh clone (not timed): the problem caches its
            // maximum-likelihood solve, which every backend's report uses.
            let micros = {
                let mut t: Vec<f64> = (0..101)
                    .map(|_| {
                        let fresh = p.clone();
                        let s = Instant::now();
                        let _ = calibrate(&fresh, backend);
                        s.elapsed().as_secs_f64() * 1e6
                    })
                    .collect();
                t.sort_by(f64::total_cmp);
                t[t.len() / 2]
            };
            let e = rep.euler;
            let s = rep.sigma.map(|s| [s.roll, s.pitch, s.yaw]);
            let fmt_s =
                |k: usize| s.map_or("     -".to_string(), |s| format!("{:>6.2}", s[k] / ARCSEC));
            outln!(
                "     {:<12} {}   {}    {}      {:>+7.2} {:>+6.2} {:>+7.2}   {:>9.1}",
                b.name(),
                fmt_s(0),
                fmt_s(1),
                fmt_s(2),
                montecarlo::wrap_angle(e.roll - truth.roll) / ARCSEC,
                montecarlo::wrap_angle(e.pitch - truth.pitch) / ARCSEC,
                montecarlo::wrap_angle(e.yaw - truth.yaw) / ARCSEC,
                micros
            );
            for w in &rep.warnings {
                let w = format!("{}: {w}", b.name());
                if !warnings.contains(&w) {
                    warnings.push(w);
                }
            }
            if b == Backend::Optimal {
                // The model test of the data and the least reliable reading.
                let weakest = rep
                    .posture_tests
                    .iter()
                    .filter_map(|t| {
                        let m = t.mdb[0].max(t.mdb[1]);
                        m.is_finite().then_some((t.item, m))
                    })
                    .max_by(|a, b| a.1.total_cmp(&b.1));
                outln!("       model test: {}", rep.fit);
                if let Some((item, m)) = weakest {
                    outln!(
                        "       minimal detectable bias (80 % power) {:.1}″, in {item}'s reading, the least reliable; gross errors found: {}",
                        m / ARCSEC,
                        rep.rejections.len()
                    );
                }
            }
            if b == Backend::Optimal && p.mechanical().is_some() {
                optimal = Some(rep);
            }
        }
    }
    for w in &warnings {
        outln!("   note — {w}");
    }
    let optimal = optimal.ok_or("demo: no optimal calibration")?;
    outln!();

    // ── 4. compensation of a tilting stand ───────────────────────────────────────
    outln!("4. Online compensation (section 4, eq. 15) and the monitor (section 2)");
    let inc = Inclinometer::default();
    let r_ti_true = sim.truth.r_ti;
    let r_ht0: Rotation<H, T> = problem.resection_reports()[0].pose.rotation;
    let reading0 = ds.postures[0].inclinometer;
    let reference = ReferenceState {
        rotation: r_ht0,
        reading: reading0,
        translation: None,
    };
    let comp = Compensator::new(
        optimal.rotation,
        optimal.covariance,
        reference,
        CompensatorOptions::default(),
    )
    .map_err(err("compensator"))?;
    let mut monitor = Monitor::new(comp, MonitorSettings::default()).map_err(err("monitor"))?;
    let th = monitor.thresholds();
    outln!(
        "   thresholds: stable ≤ {:.1}″ (false-alarm rate {:.0e}), recalibrate > {:.0}″",
        th.stable / ARCSEC,
        MonitorSettings::default().false_alarm_rate,
        th.limit / ARCSEC
    );
    // The stand creeps: a tilt about a horizontal axis growing to 120″ over 60 s, read
    // at 5 Hz with the inclinometer's noise; a spike at 20 s and a dropped reading at 30 s.
    let true_r_ht0 = sim.truth.postures[0].rotation;
    let axis = Vector3::new(0.6, 0.8, 0.0);
    let noise = rand_distr::Normal::new(0.0, inc.sigma).map_err(err("noise"))?;
    use rand_distr::Distribution;
    outln!("   time (s)   true tilt (″)   status        tilt seen (″)   spin axis after compensation − truth (″)");
    for k in 0..=300 {
        let t = k as f64 * 0.2;
        let tilt = 120.0 * ARCSEC * (t / 60.0);
        let r_ht: Rotation<H, T> = true_r_ht0 * Rotation::<H, H>::from_axis_angle(&axis, tilt);
        let mut reading = inc.predict(&(r_ti_true * r_ht)).map_err(err("reading"))?;
        reading.alpha += noise.sample(&mut rng);
        reading.beta += noise.sample(&mut rng);
        if k == 100 {
            reading.alpha += 300.0 * ARCSEC; // a spike
        }
        if k == 150 {
            reading = TiltReading::new(f64::NAN, reading.beta); // a dropped reading
        }
        let u = monitor.update(t, &reading);
        if k % 25 == 0 || k == 100 || k == 150 {
            let axis_err = u.rotation.map(|r| {
                let a = r.inverse().z_image();
                let b = r_ht.inverse().z_image();
                a.cross(&b).norm().atan2(a.dot(&b)) / ARCSEC
            });
            outln!(
                "   {:>8.1}   {:>13.1}   {:<12}  {:>13}   {}",
                t,
                tilt / ARCSEC,
                u.status.name(),
                u.tilt_change
                    .map_or("-".into(), |c| format!("{:.1}", c / ARCSEC)),
                match (u.status, axis_err) {
                    (Status::Fault, _) =>
                        format!("fault: {}", u.fault.map_or("?".into(), |f| f.to_string())),
                    (_, Some(e)) => format!("{e:.2}"),
                    (_, None) => "-".into(),
                }
            );
        }
    }
    outln!("   (the default filter — median of 5, then a low-pass of τ = 1 s — trails a stand moving 2″/s by about 3″;");
    outln!("    each reading has 2″ of noise per axis; yaw is not observed by a tilt sensor: the heading stays the reference's)\n");

    // ── 5. the verification experiment ───────────────────────────────────────────
    outln!("5. Verification experiment (section 6, figure 7), on a rig and calibration of its own: resection as the");
    outln!("   reference, compensation beside it; the stand is tilted and turned a little (yaw cannot be compensated)");
    let vt = verification(&VerificationConfig {
        seed: args.seed,
        ..VerificationConfig::default()
    })
    .map_err(err("verification"))?;
    for line in vt.to_text().lines() {
        outln!("   {line}");
    }
    let vplots = plot_verification(&vt, &args.out.join("verification")).map_err(err("plot"))?;
    outln!();

    // ── 6. a short Monte Carlo ───────────────────────────────────────────────────
    let mc = MonteCarloConfig {
        trials: 500,
        seed: args.seed,
        backends: Vec::new(),
        custom_backends: [Backend::Optimal, Backend::Linear]
            .iter()
            .filter_map(|&b| compared.iter().find(|c| c.id() == b).cloned())
            .collect(),
        ..MonteCarloConfig::default()
    };
    outln!(
        "6. Monte Carlo (section 5, figure 4): {} trials per cell, N = 4..14, with and without the adjustment",
        mc.trials
    );
    let t_mc = Instant::now();
    let table = montecarlo::run(&mc, &|_, _| {}).map_err(err("Monte Carlo"))?;
    let mc_secs = t_mc.elapsed().as_secs_f64();
    for line in table.to_text().lines() {
        outln!("   {line}");
    }
    let cells = mc.postures.len() * mc.mechanical.len() * mc.trials;
    outln!(
        "   {} trials in {:.1} s ({:.0} trials/s, every backend on each trial)",
        cells,
        mc_secs,
        cells as f64 / mc_secs
    );
    if let Some(f) = table.findings(Backend::Optimal) {
        outln!("   the paper's findings (optimal): {f}");
    }
    let csv = args.out.join("montecarlo.csv");
    wmps::io::write_file_atomic(&csv, table.to_csv().as_bytes()).map_err(|e| e.to_string())?;
    let mplots = plot_montecarlo(&table, &args.out.join("montecarlo")).map_err(err("plot"))?;
    outln!();
    let nplots = crate::demo_network::run(args)?;

    outln!("\nWritten:");
    outln!("   {}", csv.display());
    for p in vplots.iter().chain(&mplots).chain(&nplots) {
        outln!("   {}", p.display());
    }
    crate::demo_tracking::run(args)?;
    outln!("\ndone in {:.1} s", start.elapsed().as_secs_f64());
    Ok(())
}
