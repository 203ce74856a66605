//! The plot of the tracking scenario ([`crate::sim::scenario`]): pose error and
//! receiver rms error over time for each method, log scale, PNG and SVG (feature
//! `plot`).

use crate::sensors::ARCSEC;
use crate::sim::plot::{register_bundled_font, FONT_FAMILY};
use crate::sim::scenario::{Method, ScenarioRun};
use crate::sim::SimError;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

const COLORS: [RGBColor; 5] = [
    RGBColor(0, 0, 0),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
];

/// One panel: a title, the y label and per method its points (time s, value > 0).
type PanelData = (String, String, Vec<(Method, Vec<(f64, f64)>)>);

fn panels(run: &ScenarioRun) -> Vec<PanelData> {
    let series = |f: &dyn Fn(&crate::sim::scenario::MethodEpoch) -> f64, skip_truth: bool| {
        Method::ALL
            .iter()
            .filter(|m| !(skip_truth && **m == Method::TruePoses))
            .map(|m| {
                let pts = run
                    .epochs
                    .iter()
                    .map(|e| (e.time, f(e.method(*m))))
                    .filter(|p| p.1.is_finite() && p.1 > 0.0)
                    .collect();
                (*m, pts)
            })
            .collect::<Vec<_>>()
    };
    let worst = |m: &crate::sim::scenario::MethodEpoch,
                 g: &dyn Fn(&crate::sim::scenario::PoseError) -> f64| {
        m.poses.iter().map(g).fold(0.0, f64::max)
    };
    vec![
        (
            "receiver rms error over the grid".into(),
            "µm".into(),
            series(&|m| m.receiver_rms * 1e6, false),
        ),
        (
            "heading error (worst transmitter)".into(),
            "arc-seconds".into(),
            series(&|m| worst(m, &|p| p.heading.abs()) / ARCSEC, true),
        ),
        (
            "position error (worst transmitter)".into(),
            "µm".into(),
            series(&|m| worst(m, &|p| p.position.norm()) * 1e6, true),
        ),
    ]
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    run: &ScenarioRun,
) -> Result<(), String> {
    let e = |x: plotters::drawing::DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let root = root
        .titled(
            "Tracking scenario (issue 12): four transmitters, drifting stands",
            (FONT_FAMILY, 24),
        )
        .map_err(e)?;
    let data = panels(run);
    let areas = root.split_evenly((1, data.len()));
    let t1 = run.epochs.last().map(|e| e.time).unwrap_or(1.0).max(1.0);
    for (area, (title, unit, series)) in areas.iter().zip(&data) {
        let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
        for (_, pts) in series {
            for p in pts {
                lo = lo.min(p.1);
                hi = hi.max(p.1);
            }
        }
        if !(lo.is_finite() && hi > 0.0) {
            lo = 1e-3;
            hi = 1.0;
        }
        let (lo, hi) = (lo / 1.5, hi * 1.5);
        let mut chart = ChartBuilder::on(area)
            .caption(title, (FONT_FAMILY, 18))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..t1, (lo..hi).log_scale())
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc("time (s)")
            .y_desc(unit.as_str())
            .label_style((FONT_FAMILY, 13))
            .axis_desc_style((FONT_FAMILY, 15))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(e)?;
        for (m, pts) in series {
            let k = Method::ALL.iter().position(|x| x == m).unwrap_or(0);
            let color = COLORS[k];
            chart
                .draw_series(LineSeries::new(pts.iter().copied(), color.stroke_width(2)))
                .map_err(e)?
                .label(m.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(3))
                });
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font((FONT_FAMILY, 13))
            .position(SeriesLabelPosition::LowerRight)
            .draw()
            .map_err(e)?;
    }
    root.present().map_err(e)
}

/// Plots a scenario run: three panels against time — the receivers' rms error over
/// the grid (µm), the worst transmitter's heading error (″) and position error (µm) —
/// one line per method, log scale. Writes `stem.png` and `stem.svg` and returns their
/// paths.
///
/// # Errors
/// [`SimError::Plot`] naming the file.
pub fn plot_scenario(run: &ScenarioRun, stem: &Path) -> Result<Vec<PathBuf>, SimError> {
    register_bundled_font()?;
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    let err = |p: &Path, reason: String| SimError::Plot {
        path: p.display().to_string(),
        reason,
    };
    let size = (1800, 560);
    draw(BitMapBackend::new(&png, size).into_drawing_area(), run).map_err(|r| err(&png, r))?;
    let mut text = String::new();
    draw(
        SVGBackend::with_string(&mut text, size).into_drawing_area(),
        run,
    )
    .map_err(|r| err(&svg, r))?;
    crate::io::write_file_atomic(&svg, text.as_bytes()).map_err(|e| err(&svg, e.to_string()))?;
    Ok(vec![png, svg])
}
