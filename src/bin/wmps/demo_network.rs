//! `wmps demo`, section 7: a simulated wMPS network oriented without a laser tracker
//! (issue 13) — four transmitters with inclinometers and a scale bar — its poses against
//! the truth with their σ, the same network without the inclinometers, and the plot of
//! the network with its error ellipses ([`wmps::sim::network::plot`]).

use crate::DemoArgs;
use std::path::PathBuf;
use std::time::Instant;
use wmps::orient::{orient, NetworkSolution, OrientOptions};
use wmps::sensors::ARCSEC;
use wmps::sim::network::plot::{plot_network, NetworkPlot};
use wmps::sim::network::{simulate_network, NetworkConfig, NetworkTruth};

/// The heading error of transmitter `j` against the truth (rad): the rotation error
/// `δ = log(R R_trueᵀ)` (the covariance's parametrisation) about `u_T = R e_z`.
fn heading_error(s: &NetworkSolution, truth: &NetworkTruth, j: usize) -> f64 {
    let r = s.transmitters[j].pose.rotation.matrix();
    let e = r * truth.poses[j].rotation.matrix().transpose();
    let d = nalgebra::Rotation3::from_matrix_unchecked(e).scaled_axis();
    d.dot(&r.column(2))
}

/// Runs the section; returns the plot files written.
pub fn run(args: &DemoArgs) -> Result<Vec<PathBuf>, String> {
    let err = |c: &'static str| move |e: String| format!("demo, network {c}: {e}");
    let places = 150;
    outln!("7. Network orientation without a laser tracker (issue 13): 4 wMPS transmitters with");
    outln!("   inclinometers on a 12 m × 8 m floor, a 1 m scale bar at {places} places, the datum T1 (z up)");
    let config = NetworkConfig::wmps_bar()
        .with_places(places)
        .with_tilt(true);
    let sim = simulate_network(&config, args.seed).map_err(|e| err("simulation")(e.to_string()))?;
    let t0 = Instant::now();
    let sol = orient(&sim.problem, &OrientOptions::default())
        .map_err(|e| err("orientation")(e.to_string()))?;
    let ms = t0.elapsed().as_secs_f64() * 1e3;
    let angles: usize = sim
        .problem
        .points
        .iter()
        .flat_map(|p| &p.observations)
        .map(|o| o.angles.iter().flatten().count())
        .sum();
    outln!(
        "   {} points, {angles} scan angles, {} bars: oriented in {ms:.0} ms, {} iterations; model test: {}",
        sim.problem.points.len(),
        sim.problem.scale_bars.len(),
        sol.iterations,
        sol.fit
    );
    outln!("   transmitter   centre error (µm)   σ (µm)   height error (µm)   σ (µm)   heading error (″)   σ (″)");
    for (j, t) in sol.transmitters.iter().enumerate().skip(1) {
        let e = t.centre() - sim.truth.centre(j);
        let c = t.centre_covariance();
        outln!(
            "   {:<11}   {:>17.1}   {:>6.1}   {:>17.1}   {:>6.1}   {:>17.2}   {:>5.2}",
            t.id,
            e.norm() * 1e6,
            c.trace().max(0.0).sqrt() * 1e6,
            e.z * 1e6,
            c[(2, 2)].max(0.0).sqrt() * 1e6,
            heading_error(&sol, &sim.truth, j) / ARCSEC,
            t.heading_sigma() / ARCSEC
        );
    }
    // The same network without the inclinometers: H is then T1's own frame (σ in it are
    // relative to T1's attitude, not to gravity); mean over T2…T4.
    let plain = simulate_network(&config.clone().with_tilt(false), args.seed)
        .map_err(|e| err("simulation")(e.to_string()))?;
    let plain_sol = orient(&plain.problem, &OrientOptions::default())
        .map_err(|e| err("orientation")(e.to_string()))?;
    let mean_sigma = |s: &NetworkSolution| {
        let n = (s.transmitters.len() - 1).max(1) as f64;
        let c: f64 = s
            .transmitters
            .iter()
            .skip(1)
            .map(|t| t.centre_covariance().trace().max(0.0).sqrt())
            .sum();
        let h: f64 = s
            .transmitters
            .iter()
            .skip(1)
            .map(|t| t.heading_sigma())
            .sum();
        (c / n, h / n)
    };
    let (c_tilt, h_tilt) = mean_sigma(&sol);
    let (c_plain, h_plain) = mean_sigma(&plain_sol);
    outln!(
        "   mean σ of a centre {:.1} µm and of a heading {:.2}″ in H (z along gravity: the inclinometers fix the vertical);",
        c_tilt * 1e6,
        h_tilt / ARCSEC
    );
    outln!(
        "   without them the frame is T1's own, its tilt against gravity unknown: {:.1} µm and {:.2}″ in it",
        c_plain * 1e6,
        h_plain / ARCSEC
    );
    let opts = NetworkPlot::default().with_title(format!(
        "Simulated wMPS network, oriented from a scale bar with inclinometers (seed {})",
        args.seed
    ));
    let (files, mag) = plot_network(&sol, Some(&sim.truth), &opts, &args.out.join("network"))
        .map_err(|e| format!("demo, network plot: {e}"))?;
    outln!("   plotted: transmitters, points and their 95 % error ellipses magnified ×{mag}\n");
    Ok(files)
}
