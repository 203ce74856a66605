//! `wmps plan postures --max-tilt DEG --postures N [--criterion yaw|a|d] [--mechanical]`:
//! the N postures of an R_TI calibration that minimise the predicted σ
//! ([`wmps::planning`]), for the built-in rig; JSON on stdout (docs/formats.md):
//!
//! ```text
//! { "criterion": "yaw",
//!   "postures": [ { "tilt": t, "azimuth": a }, … ],          // radians
//!   "sigma": { "roll": s, "pitch": s, "yaw": s },            // predicted 1σ of R_TI, rad
//!   "baseline_sigma": { "roll": s, "pitch": s, "yaw": s },   // N tilts U[0.5°, max], azimuths evenly spread
//!   "proxy_sigma": { … }, "bound": b, "value": v, "gap": g } // the convex design's figures
//! ```
//!
//! `sigma` is the exact prediction (the Cramér–Rao bound of the calibration model with
//! the errors common to all postures); `proxy_sigma` the per-posture model the convex
//! design optimises; `gap` the optimality gap of the rounded design against the convex
//! bound (`value − bound`, relative). `baseline_sigma` is the rms over 32 seeded draws
//! of the paper's random tilts. With `--dataset DATASET` the model is the dataset's
//! (targets, transmitter, tilt sensor and noise; its postures are ignored, R_TI taken
//! from its calibration): `sigma` and `baseline_sigma` are then the proxy model's (the
//! exact prediction needs the simulated rig) and `"model": "proxy"` says so.
//!
//! `wmps plan network NETWORK.json --grid STEP --height Z --out DIR [--max-range M]`:
//! the predicted 1σ positioning uncertainty of a network ([`wmps::planning::network`])
//! over a grid at height Z covering the transmitters, written all or none to
//! `DIR/sigma.csv` and (feature `plot`) `DIR/sigma.png`, `DIR/sigma.svg`; a JSON summary
//! on stdout. NETWORK is a `wmps track` state (docs/formats.md).

use crate::{PlanNetworkArgs, PlanPosturesArgs};
use serde_json::json;
use std::path::Path;
use wmps::frames::EulerZyx;
use wmps::planning::network::{uncertainty_map, MapGrid, MapOptions, Station};
use wmps::planning::{
    baseline_postures, baseline_sigma, exact_sigma, plan, Criterion, PlanRequest, PostureModel,
};
use wmps::sim::RigConfig;

/// Seeded draws of the baseline's random tilts.
const BASELINE_DRAWS: usize = 32;

fn sigma_json(s: &EulerZyx) -> serde_json::Value {
    json!({ "roll": s.roll, "pitch": s.pitch, "yaw": s.yaw })
}

/// Runs `wmps plan postures`.
pub fn run_postures(args: &PlanPosturesArgs) -> Result<(), String> {
    if !(args.max_tilt.is_finite() && args.max_tilt > 0.0 && args.max_tilt < 90.0) {
        return Err(format!(
            "plan postures --max-tilt: {} degrees: need a finite tilt in (0, 90)",
            args.max_tilt
        ));
    }
    let criterion: Criterion = args
        .criterion
        .parse()
        .map_err(|e| format!("plan postures --criterion: {e}"))?;
    let max_tilt = args.max_tilt.to_radians();
    if let Some(path) = &args.dataset {
        return run_postures_dataset(args, path, criterion, max_tilt);
    }
    let rig = RigConfig::default();
    let model = PostureModel::from_rig(&rig).map_err(|e| format!("plan postures: {e}"))?;
    let mut req = PlanRequest::new(max_tilt, args.postures);
    req.criterion = criterion;
    req.mechanical = args.mechanical;
    let p = plan(&model, &req).map_err(|e| format!("plan postures: {e}"))?;
    let exact = exact_sigma(&rig, &p.postures, args.mechanical)
        .map_err(|e| format!("plan postures: the planned design: {e}"))?;
    let baseline = baseline_sigma(
        &rig,
        args.postures,
        max_tilt,
        args.mechanical,
        1,
        BASELINE_DRAWS,
    )
    .map_err(|e| format!("plan postures: the baseline: {e}"))?;
    let postures: Vec<_> = p
        .postures
        .iter()
        .map(|q| json!({ "tilt": q.tilt, "azimuth": q.azimuth }))
        .collect();
    let out = json!({
        "criterion": criterion.name(),
        "postures": postures,
        "sigma": sigma_json(&exact),
        "baseline_sigma": sigma_json(&baseline),
        "proxy_sigma": sigma_json(&p.proxy_sigma),
        "bound": p.bound,
        "value": p.value,
        "gap": p.gap,
    });
    let text = serde_json::to_string_pretty(&out).map_err(|e| format!("plan postures: {e}"))?;
    outln!("{text}");
    Ok(())
}

/// `wmps plan postures --dataset`: the posture model of a dataset (module docs).
fn run_postures_dataset(
    args: &PlanPosturesArgs,
    path: &Path,
    criterion: Criterion,
    max_tilt: f64,
) -> Result<(), String> {
    use wmps::calibration::{calibrate, CalibrationProblem, Optimal};
    use wmps::sensors::{Inclinometer, TiltSensorKind};
    let name = path.display().to_string();
    let ds = wmps::io::read_any_dataset_file(path).map_err(|e| format!("plan postures: {e}"))?;
    let problem =
        CalibrationProblem::from_dataset(&ds).map_err(|e| format!("plan postures: {name}: {e}"))?;
    let Some(first) = problem.postures().first() else {
        return Err(format!("plan postures: {name}: no postures"));
    };
    let rotation_covariance = first.estimate.covariance;
    let r_ti = calibrate(&problem, &Optimal::default())
        .map_err(|e| format!("plan postures: {name}: its R_TI: {e}"))?
        .rotation;
    let base = match ds.tilt_sensor {
        TiltSensorKind::Inclinometer(i) => i,
        _ => Inclinometer::default(),
    };
    let inclinometer = Inclinometer {
        sigma: problem.reading_sigma(),
        ..base
    };
    let model = PostureModel::new(
        r_ti,
        rotation_covariance,
        inclinometer,
        problem.noise().mechanical_adjustment,
    )
    .map_err(|e| format!("plan postures: {name}: {e}"))?;
    let mut req = PlanRequest::new(max_tilt, args.postures);
    req.criterion = criterion;
    req.mechanical = args.mechanical;
    let p = plan(&model, &req).map_err(|e| format!("plan postures: {e}"))?;
    let mut acc = [0.0; 3];
    for k in 0..BASELINE_DRAWS {
        let s = model
            .proxy_sigma(
                &baseline_postures(args.postures, max_tilt, 1 + k as u64),
                args.mechanical,
            )
            .map_err(|e| format!("plan postures: the baseline: {e}"))?;
        for (a, v) in acc.iter_mut().zip(s.to_array()) {
            *a += v * v;
        }
    }
    let baseline = EulerZyx::from_array(acc.map(|a| (a / BASELINE_DRAWS as f64).sqrt()));
    let postures: Vec<_> = p
        .postures
        .iter()
        .map(|q| json!({ "tilt": q.tilt, "azimuth": q.azimuth }))
        .collect();
    let out = json!({
        "criterion": criterion.name(),
        "model": "proxy",
        "postures": postures,
        "sigma": sigma_json(&p.proxy_sigma),
        "baseline_sigma": sigma_json(&baseline),
        "proxy_sigma": sigma_json(&p.proxy_sigma),
        "bound": p.bound,
        "value": p.value,
        "gap": p.gap,
    });
    let text = serde_json::to_string_pretty(&out).map_err(|e| format!("plan postures: {e}"))?;
    outln!("{text}");
    Ok(())
}

/// Runs `wmps plan network`.
pub fn run_network(args: &PlanNetworkArgs) -> Result<(), String> {
    let state = wmps::io::read_tracking_state_file(&args.network)
        .map_err(|e| format!("plan network: {}: {e}", args.network.display()))?;
    let stations: Vec<Station> = state
        .transmitters
        .iter()
        .map(|t| Station {
            pose_covariance: Some(t.covariance),
            ..Station::new(&t.model, t.pose)
        })
        .collect();
    let labels: Vec<String> = state.transmitters.iter().map(|t| t.id.clone()).collect();
    let err = |e: wmps::planning::PlanningError| format!("plan network: {e}");
    if !(args.grid > 0.0 && args.grid.is_finite()) {
        return Err(format!(
            "plan network --grid: {} m: need a positive finite step",
            args.grid
        ));
    }
    if !args.height.is_finite() {
        return Err(format!(
            "plan network --height: {}: not finite",
            args.height
        ));
    }
    let grid = MapGrid::around(&stations, args.grid, args.height).map_err(err)?;
    let options = MapOptions {
        max_range: args.max_range,
    };
    let map = uncertainty_map(&stations, &grid, &options).map_err(err)?;
    let dir = &args.out;
    if dir.exists() && !dir.is_dir() {
        return Err(format!(
            "plan network --out: {}: not a folder",
            dir.display()
        ));
    }
    std::fs::create_dir_all(dir)
        .map_err(|e| format!("plan network --out: {}: {e}", dir.display()))?;
    let csv_path = dir.join("sigma.csv");
    let csv = map.to_csv();
    let mut names = vec![csv_path.display().to_string()];
    let images = images(&map, &labels, dir)?;
    let mut files: Vec<(&str, &Path, &[u8])> = vec![("CSV", &csv_path, csv.as_bytes())];
    for (label, path, bytes) in &images {
        files.push((label, path, bytes));
        names.push(path.display().to_string());
    }
    wmps::io::write_files_atomic(&files).map_err(|e| format!("plan network: {e}"))?;
    let seen = map.points.iter().filter(|p| p.covariance.is_some()).count();
    let (lo, hi) = map.sigma_range().unwrap_or((f64::NAN, f64::NAN));
    let out = json!({
        "files": names,
        "grid": { "x_min": grid.x_min, "y_min": grid.y_min, "step": grid.step,
                  "nx": grid.nx, "ny": grid.ny, "height": grid.height },
        "points": map.points.len(),
        "points_with_sigma": seen,
        "sigma_3d": { "min": if lo.is_finite() { json!(lo) } else { json!(null) },
                      "max": if hi.is_finite() { json!(hi) } else { json!(null) } },
    });
    let text = serde_json::to_string_pretty(&out).map_err(|e| format!("plan network: {e}"))?;
    outln!("{text}");
    Ok(())
}

type Image = (&'static str, std::path::PathBuf, Vec<u8>);

/// The PNG and SVG of the map: the PNG drawn to a temporary file in DIR and read back,
/// so that all three files are then written together.
#[cfg(feature = "plot")]
fn images(
    map: &wmps::planning::network::UncertaintyMap,
    labels: &[String],
    dir: &Path,
) -> Result<Vec<Image>, String> {
    use wmps::planning::plot::{draw_map_png, map_svg};
    let png_path = dir.join("sigma.png");
    let svg_path = dir.join("sigma.svg");
    let scratch =
        wmps::io::AtomicFile::create(&png_path).map_err(|e| format!("plan network: {e}"))?;
    draw_map_png(map, labels, scratch.temp_path()).map_err(|e| format!("plan network: {e}"))?;
    let png = std::fs::read(scratch.temp_path())
        .map_err(|e| format!("plan network: {}: {e}", png_path.display()))?;
    drop(scratch);
    let svg = map_svg(map, labels).map_err(|e| format!("plan network: {e}"))?;
    Ok(vec![
        ("PNG", png_path, png),
        ("SVG", svg_path, svg.into_bytes()),
    ])
}

/// Without the `plot` feature: the CSV alone.
#[cfg(not(feature = "plot"))]
fn images(
    _map: &wmps::planning::network::UncertaintyMap,
    _labels: &[String],
    _dir: &Path,
) -> Result<Vec<Image>, String> {
    eprintln!("wmps: plan network: built without the plot feature: sigma.csv only");
    Ok(Vec::new())
}
