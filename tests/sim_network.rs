//! Simulated networks (`wmps::sim::network`, issue 13) through the public API: the
//! presets oriented by `wmps::orient` land within their σ of the truth (χ² of the pose
//! errors against the full pose covariance), with and without tilt sensors and from
//! control points; the writer round-trips through the reader; the same seed gives the
//! same file; bad settings are refused by name.

use nalgebra::{DMatrix, DVector, Vector3};
use wmps::io::{
    read_network, write_network, write_network_truth, write_network_with, NetworkFileExtras,
};
use wmps::orient::{orient, Datum, NetworkSolution, OrientOptions};
use wmps::sensors::SweepModel;
use wmps::sim::network::{simulate_network, NetworkConfig, NetworkTruth, SimulatedNetwork};
use wmps::stats::chi2_upper_quantile;

fn options() -> OrientOptions {
    let mut o = OrientOptions::default();
    o.full_covariance = true;
    o
}

/// χ² of the pose errors of transmitters `from..` against their joint covariance, and
/// its degrees of freedom. The error of a pose is `(δ, ε)`: `R = exp([δ]×) R_true`,
/// `t = t_true + ε`, the covariance's own parametrisation.
fn pose_chi2(sol: &NetworkSolution, truth: &NetworkTruth, from: usize) -> (f64, usize) {
    let m = sol.transmitters.len();
    let n = 6 * (m - from);
    let full = sol.pose_covariance.as_ref().expect("full covariance asked");
    let c = DMatrix::from_fn(n, n, |i, k| full[(6 * from + i, 6 * from + k)]);
    let mut e = DVector::zeros(n);
    for j in from..m {
        let est = &sol.transmitters[j].pose;
        let tru = &truth.poses[j];
        let r = est.rotation.matrix() * tru.rotation.matrix().transpose();
        let d = wmps::frames::Rotation::<wmps::frames::T, wmps::frames::T>::from_matrix(&r)
            .expect("a rotation")
            .log();
        let eps = est.translation - tru.translation;
        for i in 0..3 {
            e[6 * (j - from) + i] = d[i];
            e[6 * (j - from) + 3 + i] = eps[i];
        }
    }
    let chi2 = c
        .cholesky()
        .map(|ch| e.dot(&ch.solve(&e)))
        .expect("positive definite pose covariance");
    (chi2, n)
}

fn check(sim: &SimulatedNetwork, from: usize, what: &str) {
    let sol = orient(&sim.problem, &options()).expect("oriented");
    assert!(sol.fit.passed, "{what}: model test {}", sol.fit);
    assert!(sol.termination.converged(), "{what}: {}", sol.termination);
    let (chi2, dof) = pose_chi2(&sol, &sim.truth, from);
    // 0.1 % upper quantile: a correct σ fails once in a thousand seeds.
    let crit = chi2_upper_quantile(1e-3, dof as f64);
    assert!(
        chi2 < crit,
        "{what}: χ² {chi2:.1} over {dof} dof exceeds {crit:.1}"
    );
    // Not vacuous: the errors are not far below their σ either (χ² above its 0.1 %
    // lower quantile, i.e. the σ are not inflated).
    let low = wmps::stats::chi2_upper_quantile(0.999, dof as f64);
    assert!(
        chi2 > low,
        "{what}: χ² {chi2:.2} over {dof} dof below {low:.2}: σ too large"
    );
    // The points, too: each within 5σ of the truth (a 3-D error against its covariance).
    for (k, p) in sol.points.iter().enumerate() {
        let e = p.position.coords() - sim.truth.points[k];
        let q = p
            .covariance
            .cholesky()
            .map(|c| e.dot(&c.solve(&e)))
            .expect("point covariance");
        assert!(q < 35.0, "{what}: point {} off by {e} (χ² {q:.1})", p.id);
    }
}

#[test]
fn wmps_bar_from_the_bar_alone_lands_within_its_sigma() {
    for seed in [1, 2] {
        let sim = simulate_network(&NetworkConfig::wmps_bar().with_places(80), seed).unwrap();
        assert_eq!(sim.problem.points.len(), 160);
        assert_eq!(sim.problem.scale_bars.len(), 80);
        check(&sim, 1, &format!("wmps bar, seed {seed}"));
    }
}

#[test]
fn wmps_bar_with_tilt_sensors_lands_within_its_sigma_and_is_better_levelled() {
    let base = NetworkConfig::wmps_bar().with_places(80);
    let with = simulate_network(&base.clone().with_tilt(true), 5).unwrap();
    assert!(with.problem.transmitters.iter().all(|t| t.tilt.is_some()));
    // T1 is held only in position and heading: its two tilts are estimated, so the
    // χ² runs over transmitters 2.. (T1's covariance is singular).
    check(&with, 1, "wmps bar with tilt");
    // The tilt sensors add information: in one frame (control points, W), every
    // transmitter's roll and pitch σ (rotation about x_T, y_T) is smaller with them.
    let control = vec![
        Vector3::new(0.5, 0.5, 0.2),
        Vector3::new(9.5, 0.7, 0.4),
        Vector3::new(9.3, 5.5, 1.6),
        Vector3::new(0.6, 5.4, 0.9),
    ];
    let base = base.with_control(control, 20e-6).with_datum(Datum::Control);
    let a = orient(
        &simulate_network(&base.clone().with_tilt(true), 5)
            .unwrap()
            .problem,
        &options(),
    )
    .unwrap();
    let b = orient(&simulate_network(&base, 5).unwrap().problem, &options()).unwrap();
    for j in 0..a.transmitters.len() {
        let (ca, cb) = (&a.transmitters[j].covariance, &b.transmitters[j].covariance);
        for i in 0..2 {
            assert!(
                ca[(i, i)] < cb[(i, i)],
                "T{}: tilt σ² {} ≥ {}",
                j + 1,
                ca[(i, i)],
                cb[(i, i)]
            );
        }
    }
}

#[test]
fn wmps_bar_from_control_points_lands_within_its_sigma() {
    let control = vec![
        Vector3::new(0.5, 0.5, 0.2),
        Vector3::new(9.5, 0.7, 0.4),
        Vector3::new(9.3, 5.5, 1.6),
        Vector3::new(0.6, 5.4, 0.9),
    ];
    let config = NetworkConfig::wmps_bar()
        .with_places(60)
        .with_control(control, 20e-6)
        .with_datum(Datum::Control);
    let sim = simulate_network(&config, 11).unwrap();
    assert_eq!(sim.problem.control.len(), 4);
    assert!(sim.truth.frame.starts_with("W"));
    check(&sim, 0, "wmps bar, control");
}

#[test]
fn lighthouse_deck_as_bars_lands_within_its_sigma() {
    let sim = simulate_network(&NetworkConfig::lighthouse_deck(), 4).unwrap();
    assert_eq!(sim.problem.transmitters.len(), 4);
    assert_eq!(sim.problem.points.len(), 200);
    assert_eq!(sim.problem.scale_bars.len(), 300);
    assert_eq!(sim.probes.len(), 50);
    check(&sim, 1, "lighthouse deck");
    // Only reached angles are observed: every angle is what the station gives (within
    // 8σ) at the true point, and the station would refuse no observed fan.
    let sol_models = &sim.models;
    for (k, p) in sim.problem.points.iter().enumerate() {
        for o in &p.observations {
            let j = sim
                .truth
                .ids
                .iter()
                .position(|i| *i == o.transmitter)
                .unwrap();
            let pt = sim.truth.poses[j].transform(&sim.truth.points[k]);
            for (m, a) in o.angles.iter().enumerate() {
                let clean = sol_models[j].scan_angle(m, &pt);
                match (a, clean) {
                    (Some(a), Ok(c)) => {
                        let d = (a - c + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                            - std::f64::consts::PI;
                        assert!(d.abs() < 8.0 * sol_models[j].scan_angle_sigma());
                    }
                    (None, Err(_)) => {}
                    (a, c) => panic!("point {}, {}: {a:?} against {c:?}", p.id, o.transmitter),
                }
            }
        }
    }
}

#[test]
fn the_written_network_reads_back_to_the_same_problem() {
    for (name, config) in [
        (
            "wmps",
            NetworkConfig::wmps_bar().with_places(20).with_tilt(true),
        ),
        ("deck", NetworkConfig::lighthouse_deck().with_places(10)),
    ] {
        let sim = simulate_network(&config, 8).unwrap();
        let extras = NetworkFileExtras::default();
        let text = if name == "deck" {
            // The stations are not flat fans: without their file form the writer
            // refuses them by name.
            let e = write_network(&sim.problem).unwrap_err().to_string();
            assert!(
                e.starts_with("transmitter T1: its model is not flat fans"),
                "{e}"
            );
            let mut x = extras.clone();
            x.models = sim.models.iter().cloned().map(Some).collect();
            write_network_with(&sim.problem, &x).unwrap()
        } else {
            write_network(&sim.problem).unwrap()
        };
        let back = read_network(&text, None).unwrap();
        let p = &sim.problem;
        assert_eq!(back.datum, p.datum);
        assert_eq!(back.points, p.points, "{name}: points");
        assert_eq!(back.scale_bars, p.scale_bars);
        assert_eq!(back.control, p.control);
        assert_eq!(back.transmitters.len(), p.transmitters.len());
        for (a, b) in back.transmitters.iter().zip(&p.transmitters) {
            assert_eq!(a.id, b.id);
            assert_eq!(a.model.fan_count(), b.model.fan_count());
            assert_eq!(a.model.scan_angle_sigma(), b.model.scan_angle_sigma());
            // Same angles at the true points.
            let j = sim.truth.ids.iter().position(|i| *i == a.id).unwrap();
            for x in sim.truth.points.iter().take(8) {
                let pt = sim.truth.poses[j].transform(x);
                for m in 0..a.model.fan_count() {
                    match (a.model.scan_angle(m, &pt), b.model.scan_angle(m, &pt)) {
                        (Ok(u), Ok(v)) => assert!((u - v).abs() < 1e-14, "{name} {}", a.id),
                        (Err(_), Err(_)) => {}
                        (u, v) => panic!("{name} {}: {u:?} against {v:?}", a.id),
                    }
                }
            }
            match (&a.tilt, &b.tilt) {
                (None, None) => {}
                (Some(u), Some(v)) => {
                    assert!((u.up - v.up).norm() < 1e-14);
                    assert!((u.covariance - v.covariance).norm() < 1e-9 * v.covariance.norm());
                    assert_eq!(u.r_ts, v.r_ts);
                }
                _ => panic!("{name}: tilt lost"),
            }
        }
        // The written file's own σ are those of the problem: the same solution.
        let s1 = orient(p, &OrientOptions::default()).unwrap();
        let s2 = orient(&back, &OrientOptions::default()).unwrap();
        for (a, b) in s1.transmitters.iter().zip(&s2.transmitters) {
            assert!(
                (a.pose.translation - b.pose.translation).norm() < 1e-9,
                "{name}"
            );
        }
    }
}

#[test]
fn the_deck_written_as_probes_replaces_its_bars() {
    let sim = simulate_network(&NetworkConfig::lighthouse_deck().with_places(12), 2).unwrap();
    let mut x = NetworkFileExtras::default();
    x.models = sim.models.iter().cloned().map(Some).collect();
    x.probes = sim.probes.clone();
    let text = write_network_with(&sim.problem, &x).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["probes"].as_array().unwrap().len(), 12);
    assert_eq!(v["probes"][0]["points"].as_array().unwrap().len(), 4);
    assert_eq!(v["probes"][0]["offsets"][3][0], 0.015);
    assert!(
        v.get("scale_bars").is_none(),
        "the deck's bars are replaced by its probes"
    );
    assert_eq!(
        v["transmitters"][0]["transmitter"]["model"],
        "lighthouse-v2"
    );
}

#[test]
fn the_same_seed_gives_the_same_files() {
    let c = NetworkConfig::wmps_bar().with_places(15).with_tilt(true);
    let a = simulate_network(&c, 9).unwrap();
    let b = simulate_network(&c, 9).unwrap();
    let d = simulate_network(&c, 10).unwrap();
    assert_eq!(
        write_network(&a.problem).unwrap(),
        write_network(&b.problem).unwrap()
    );
    assert_eq!(
        write_network_truth(&a.truth).unwrap(),
        write_network_truth(&b.truth).unwrap()
    );
    assert_ne!(
        write_network(&a.problem).unwrap(),
        write_network(&d.problem).unwrap()
    );
    let t: serde_json::Value =
        serde_json::from_str(&write_network_truth(&a.truth).unwrap()).unwrap();
    assert_eq!(t["transmitters"].as_array().unwrap().len(), 4);
    assert_eq!(t["points"].as_array().unwrap().len(), 30);
    // With tilt sensors H is T1's levelled frame: T1's centre is the origin.
    let c0: Vec<f64> = serde_json::from_value(t["transmitters"][0]["centre"].clone()).unwrap();
    assert!(c0.iter().all(|x| x.abs() < 1e-12), "{c0:?}");
}

#[test]
fn bad_settings_are_refused_by_name() {
    let e = simulate_network(&NetworkConfig::wmps_bar().with_places(0), 1).unwrap_err();
    assert!(e.to_string().starts_with("network.places: 0"), "{e}");
    let e = NetworkConfig::wmps_bar().with_transmitters(9).unwrap_err();
    assert!(e.to_string().starts_with("network.transmitters: 9"), "{e}");
    // A workspace behind every Lighthouse station (above and outside the room).
    let mut c = NetworkConfig::lighthouse_deck();
    c.workspace = (
        Vector3::new(10.0, 10.0, 9.0),
        Vector3::new(11.0, 11.0, 10.0),
    );
    let e = simulate_network(&c, 1).unwrap_err();
    assert!(
        e.to_string().starts_with("network.workspace: no place"),
        "{e}"
    );
    let e =
        simulate_network(&NetworkConfig::wmps_bar().with_scan_angle_sigma(-1.0), 1).unwrap_err();
    assert!(e.to_string().starts_with("network.scan_angle_sigma"), "{e}");
}

#[test]
fn more_transmitters_are_laid_out_and_orient() {
    let c = NetworkConfig::wmps_bar()
        .with_transmitters(8)
        .unwrap()
        .with_places(40);
    let sim = simulate_network(&c, 3).unwrap();
    assert_eq!(sim.problem.transmitters.len(), 8);
    check(&sim, 1, "8 transmitters");
}

#[cfg(feature = "plot")]
#[test]
fn the_network_plot_is_written_as_png_and_svg_with_every_transmitter() {
    use wmps::sim::network::plot::{ellipse_k, plot_network, NetworkPlot};
    let sim = simulate_network(
        &NetworkConfig::wmps_bar().with_places(40).with_tilt(true),
        11,
    )
    .expect("simulated");
    let sol = orient(&sim.problem, &options()).expect("oriented");
    let dir = std::env::temp_dir().join(format!("wmps-sim-network-plot-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let (files, mag) = plot_network(
        &sol,
        Some(&sim.truth),
        &NetworkPlot::default(),
        &dir.join("net"),
    )
    .expect("plotted");
    assert_eq!(files, vec![dir.join("net.png"), dir.join("net.svg")]);
    let png = std::fs::read(&files[0]).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let svg = std::fs::read_to_string(&files[1]).unwrap();
    assert!(svg.starts_with("<svg") || svg.contains("<svg"));
    for t in &sim.problem.transmitters {
        assert!(
            svg.matches(&format!(">\n{}\n</text>", t.id)).count() == 2,
            "{} is not labelled",
            t.id
        );
    }
    // The magnification makes the largest ellipse visible: the 1-2-5 number at or above
    // 4 % of the span of the positions over the largest 95 % semi-axis (plan x–y and
    // elevation x–z), so that semi-axis is drawn at 4–10 % of the span.
    let m10 = mag.log10();
    let frac = m10 - m10.floor();
    assert!(
        [0.0, 2f64.log10(), 5f64.log10(), 1.0]
            .iter()
            .any(|f| (frac - f).abs() < 1e-9),
        "{mag}"
    );
    let covs: Vec<nalgebra::Matrix3<f64>> = sol
        .transmitters
        .iter()
        .map(|t| t.centre_covariance())
        .chain(sol.points.iter().map(|p| p.covariance))
        .collect();
    let centres: Vec<Vector3<f64>> = sol
        .transmitters
        .iter()
        .map(|t| t.centre())
        .chain(sol.points.iter().map(|p| *p.position.coords()))
        .collect();
    let largest = covs
        .iter()
        .flat_map(|c| {
            [(0, 1), (0, 2)].map(|(a, b)| {
                let m = nalgebra::Matrix2::new(c[(a, a)], c[(a, b)], c[(b, a)], c[(b, b)]);
                m.symmetric_eigenvalues().max()
            })
        })
        .fold(0.0, f64::max)
        .sqrt()
        * ellipse_k(0.95);
    let span = (0..3)
        .map(|i| {
            let v = centres.iter().map(|c| c[i]);
            v.clone().fold(f64::NEG_INFINITY, f64::max) - v.fold(f64::INFINITY, f64::min)
        })
        .fold(0.0, f64::max);
    let drawn = largest * mag / span;
    assert!(
        (0.04 - 1e-9..0.1 + 1e-9).contains(&drawn),
        "{largest} × {mag} over {span}"
    );
    // A fixed magnification is used as given; a bad level or a missing folder is refused
    // by name, and nothing is written.
    let (_, m) = plot_network(
        &sol,
        None,
        &NetworkPlot::default().with_magnification(500.0),
        &dir.join("fixed"),
    )
    .expect("plotted");
    assert_eq!(m, 500.0);
    let e = plot_network(
        &sol,
        None,
        &NetworkPlot::default().with_level(1.0),
        &dir.join("bad"),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("level") && e.contains("bad"), "{e}");
    let e = plot_network(
        &sol,
        None,
        &NetworkPlot::default(),
        &dir.join("missing/net"),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("the folder does not exist"), "{e}");
    assert!(!dir.join("bad.png").exists() && !dir.join("missing").exists());
    let _ = std::fs::remove_dir_all(&dir);
}
