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
//! of the paper's random tilts. `--dataset` (planning for a dataset's own targets and
//! models) is not supported yet and is refused.

use crate::PlanPosturesArgs;
use serde_json::json;
use wmps::frames::EulerZyx;
use wmps::planning::{baseline_sigma, exact_sigma, plan, Criterion, PlanRequest, PostureModel};
use wmps::sim::RigConfig;

/// Seeded draws of the baseline's random tilts.
const BASELINE_DRAWS: usize = 32;

fn sigma_json(s: &EulerZyx) -> serde_json::Value {
    json!({ "roll": s.roll, "pitch": s.pitch, "yaw": s.yaw })
}

/// Runs `wmps plan postures`.
pub fn run_postures(args: &PlanPosturesArgs) -> Result<(), String> {
    if args.dataset.is_some() {
        return Err(
            "plan postures --dataset: not supported yet (plans use the built-in rig)".into(),
        );
    }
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
