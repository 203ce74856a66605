//! The map of a network's predicted uncertainty ([`UncertaintyMap`]) as a heat map of
//! `σ_3d` with the transmitters drawn and a colour bar in µm, in PNG and SVG (feature
//! `plot`; `wmps plan network`).
//!
//! The colour scale is linear from the smallest `σ_3d` of the map to its 95th
//! percentile (larger values, near the lines through two transmitters, take the top
//! colour; the bar says so); points without a σ (seen by fewer than two transmitters)
//! are grey.

use super::network::UncertaintyMap;
use super::PlanningError;
use crate::sim::plot::{register_bundled_font, FONT_FAMILY};
use plotters::coord::Shift;
use plotters::drawing::DrawingAreaErrorKind;
use plotters::prelude::*;
use std::path::Path;

/// The figure's size, pixels.
pub const MAP_SIZE: (u32, u32) = (960, 720);

fn plain<E: std::error::Error + Send + Sync>(e: DrawingAreaErrorKind<E>) -> String {
    e.to_string()
}

fn perr(item: &str, reason: String) -> PlanningError {
    PlanningError::Network {
        item: item.to_string(),
        reason,
    }
}

/// Viridis at eight anchors, interpolated linearly.
const VIRIDIS: [(u8, u8, u8); 8] = [
    (68, 1, 84),
    (70, 50, 127),
    (54, 92, 141),
    (39, 127, 142),
    (31, 161, 135),
    (74, 194, 109),
    (159, 218, 58),
    (253, 231, 37),
];

fn colour(f: f64) -> RGBColor {
    let f = if f.is_finite() {
        f.clamp(0.0, 1.0)
    } else {
        1.0
    };
    let x = f * (VIRIDIS.len() - 1) as f64;
    let k = (x.floor() as usize).min(VIRIDIS.len() - 2);
    let t = x - k as f64;
    let (a, b) = (VIRIDIS[k], VIRIDIS[k + 1]);
    let mix = |u: u8, v: u8| (u as f64 + t * (v as f64 - u as f64)).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// The colour scale `(low, high)` of `σ_3d`, µm: the smallest and the 95th percentile.
pub fn colour_scale(map: &UncertaintyMap) -> Option<(f64, f64)> {
    let mut s: Vec<f64> = map
        .points
        .iter()
        .filter_map(|p| p.sigma_3d())
        .map(|x| x * 1e6)
        .filter(|x| x.is_finite())
        .collect();
    if s.is_empty() {
        return None;
    }
    s.sort_by(f64::total_cmp);
    let lo = s[0];
    let hi = s[((s.len() - 1) as f64 * 0.95).round() as usize];
    Some((lo, if hi > lo { hi } else { lo * 1.001 + 1e-9 }))
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    map: &UncertaintyMap,
    labels: &[String],
) -> Result<(), String> {
    root.fill(&WHITE).map_err(plain)?;
    let g = &map.grid;
    let title = format!(
        "Predicted 1σ positioning uncertainty σ_3d at z = {:.3} m",
        g.height
    );
    let root = root.titled(&title, (FONT_FAMILY, 22)).map_err(plain)?;
    let (w, _) = root.dim_in_pixel();
    let (main, bar) = root.split_horizontally(w.saturating_sub(130));
    let half = g.step / 2.0;
    let (x0, x1) = (g.x_min - half, g.x_max() + half);
    let (y0, y1) = (g.y_min - half, g.y_max() + half);
    let mut chart = ChartBuilder::on(&main)
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(plain)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .label_style((FONT_FAMILY, 14))
        .axis_desc_style((FONT_FAMILY, 16))
        .draw()
        .map_err(plain)?;
    let scale = colour_scale(map);
    let grey = RGBColor(190, 190, 190);
    chart
        .draw_series(map.points.iter().map(|p| {
            let c = match (p.sigma_3d(), scale) {
                (Some(s), Some((lo, hi))) => colour((s * 1e6 - lo) / (hi - lo)),
                _ => grey,
            };
            let q = p.position;
            Rectangle::new(
                [(q.x - half, q.y - half), (q.x + half, q.y + half)],
                c.filled(),
            )
        }))
        .map_err(plain)?;
    for (k, c) in map.centres.iter().enumerate() {
        let label = labels
            .get(k)
            .cloned()
            .unwrap_or_else(|| format!("T{}", k + 1));
        chart
            .draw_series(std::iter::once(TriangleMarker::new(
                (c.x, c.y),
                9,
                RED.filled(),
            )))
            .map_err(plain)?;
        chart
            .draw_series(std::iter::once(Text::new(
                label,
                (c.x, c.y),
                (FONT_FAMILY, 16).into_font().color(&BLACK),
            )))
            .map_err(plain)?;
    }
    // The colour bar.
    let (lo, hi) = scale.unwrap_or((0.0, 1.0));
    let mut cb = ChartBuilder::on(&bar)
        .margin_top(40)
        .margin_bottom(57)
        .margin_right(10)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..1.0, lo..hi)
        .map_err(plain)?;
    cb.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc("σ_3d (µm), top ≥ 95th pct.")
        .label_style((FONT_FAMILY, 13))
        .axis_desc_style((FONT_FAMILY, 14))
        .draw()
        .map_err(plain)?;
    let n = 128;
    cb.draw_series((0..n).map(|k| {
        let a = lo + (hi - lo) * k as f64 / n as f64;
        let b = lo + (hi - lo) * (k + 1) as f64 / n as f64;
        Rectangle::new(
            [(0.0, a), (1.0, b)],
            colour(k as f64 / (n - 1) as f64).filled(),
        )
    }))
    .map_err(plain)?;
    root.present().map_err(plain)
}

fn checked(map: &UncertaintyMap) -> Result<(), PlanningError> {
    if map.points.is_empty() {
        return Err(perr("map", "no points".into()));
    }
    register_bundled_font().map_err(|e| perr("map plot", e.to_string()))
}

/// Draws the map as a PNG into `path` (labels name the transmitters, `T1…` where
/// missing).
///
/// # Errors
/// [`PlanningError::Network`]: an empty map, the font, a drawing or write failure.
pub fn draw_map_png(
    map: &UncertaintyMap,
    labels: &[String],
    path: &Path,
) -> Result<(), PlanningError> {
    checked(map)?;
    draw(
        BitMapBackend::new(path, MAP_SIZE).into_drawing_area(),
        map,
        labels,
    )
    .map_err(|r| perr(&path.display().to_string(), r))
}

/// The map as SVG text (labels as for [`draw_map_png`]).
///
/// # Errors
/// As [`draw_map_png`].
pub fn map_svg(map: &UncertaintyMap, labels: &[String]) -> Result<String, PlanningError> {
    checked(map)?;
    let mut text = String::new();
    draw(
        SVGBackend::with_string(&mut text, MAP_SIZE).into_drawing_area(),
        map,
        labels,
    )
    .map_err(|r| perr("map svg", r))?;
    Ok(text)
}
