//! Plots of the Monte Carlo study (paper figure 4) and the verification experiment
//! (paper figure 7), in PNG and SVG, with pure-Rust plotters.
//!
//! Bitmap text needs a font: the bundled DejaVu Sans (`assets/fonts/DejaVuSans.ttf`,
//! free licence) is registered with plotters under the family `"sans-serif"` before
//! anything is drawn, so no system font is needed.

use super::montecarlo::{MonteCarloTable, Rpy};
use super::verification::VerificationTable;
use super::SimError;
use crate::io::{AtomicFile, IoError};
use crate::sensors::ARCSEC;
use plotters::coord::Shift;
use plotters::drawing::DrawingAreaErrorKind;
use plotters::prelude::*;
use plotters::style::register_font;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The reason of a file error, without the path (the plot error names the file).
fn file_reason(e: IoError) -> String {
    match e {
        IoError::File { reason, .. } => reason,
        other => other.to_string(),
    }
}

/// The font family every plot uses.
pub const FONT_FAMILY: &str = "sans-serif";

static FONT_BYTES: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
static FONT_REGISTERED: OnceLock<bool> = OnceLock::new();

/// Registers the bundled font with plotters (once per process).
///
/// # Errors
/// [`SimError::Plot`] if the bundled font cannot be parsed.
pub fn register_bundled_font() -> Result<(), SimError> {
    let ok = *FONT_REGISTERED
        .get_or_init(|| register_font(FONT_FAMILY, FontStyle::Normal, FONT_BYTES).is_ok());
    if ok {
        Ok(())
    } else {
        Err(SimError::Plot {
            path: "assets/fonts/DejaVuSans.ttf".into(),
            reason: "the bundled font could not be registered".into(),
        })
    }
}

struct Series {
    label: String,
    points: Vec<(f64, f64)>,
    color: RGBColor,
    dashed: bool,
    /// Line width, pixels.
    width: u32,
}

struct Panel {
    title: String,
    x_desc: String,
    y_desc: String,
    series: Vec<Series>,
    /// Whether the y range starts at zero.
    from_zero: bool,
}

const COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

fn range(values: impl Iterator<Item = f64>, from_zero: bool) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() || !hi.is_finite() {
        return (0.0, 1.0);
    }
    if from_zero {
        lo = lo.min(0.0);
    }
    let span = (hi - lo).max(1e-9 * hi.abs().max(1.0)).max(1e-12);
    let pad = 0.08 * span;
    let lo = if from_zero && lo >= 0.0 {
        0.0
    } else {
        lo - pad
    };
    (lo, hi + pad)
}

/// Height (pixels) of one row of the shared legend below the panels.
const LEGEND_ROW: u32 = 26;
/// Width (pixels) of one legend entry.
const LEGEND_ENTRY: u32 = 400;

/// A drawing error as a plain sentence. plotters' own messages carry Rust debug text
/// (`backend error: Drawing backend error: ImageError(IoError(Os { … }))`): the
/// operating system's message is taken from it where there is one.
fn plain<E: std::error::Error + Send + Sync>(e: DrawingAreaErrorKind<E>) -> String {
    match e {
        DrawingAreaErrorKind::BackendError(inner) => {
            let text = inner.to_string();
            let text = text
                .strip_prefix("Drawing backend error: ")
                .unwrap_or(&text);
            plain_text(text, "the drawing backend failed")
        }
        DrawingAreaErrorKind::SharingError => "the drawing area was in use".into(),
        DrawingAreaErrorKind::LayoutError => "the plot layout does not fit the image".into(),
    }
}

/// `text` unless it is Rust debug text: then the `message: "…"` it holds (an operating
/// system error), or `fallback`.
fn plain_text(text: &str, fallback: &str) -> String {
    if let Some(k) = text.find("message: \"") {
        let rest = &text[k + 10..];
        if let Some(end) = rest.find('"') {
            return rest[..end].to_string();
        }
    }
    let debug = text.contains('{') || text.contains('(') || text.contains("::");
    if debug || text.trim().is_empty() {
        fallback.to_string()
    } else {
        text.to_string()
    }
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    title: &str,
    panels: &[Panel],
) -> Result<(), String> {
    root.fill(&WHITE).map_err(plain)?;
    let root = root.titled(title, (FONT_FAMILY, 24)).map_err(plain)?;
    // The legend is shared by the panels (they draw the same series) and sits below
    // them, so that it never hides a line.
    let mut entries: Vec<(&str, RGBColor, bool)> = Vec::new();
    for s in panels.iter().flat_map(|p| p.series.iter()) {
        if !entries.iter().any(|e| e.0 == s.label) {
            entries.push((s.label.as_str(), s.color, s.dashed));
        }
    }
    let (width, height) = root.dim_in_pixel();
    let per_row = (width / LEGEND_ENTRY).max(1) as usize;
    let rows = entries.len().div_ceil(per_row) as u32;
    let legend_h = (rows * LEGEND_ROW + 12).min(height / 2);
    let (top, legend) = root.split_vertically(height.saturating_sub(legend_h));
    let areas = top.split_evenly((1, panels.len().max(1)));
    for (area, panel) in areas.iter().zip(panels) {
        let xs = panel
            .series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.0));
        let (x0, x1) = range(xs, false);
        let ys = panel
            .series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.1));
        let (y0, y1) = range(ys, panel.from_zero);
        let mut chart = ChartBuilder::on(area)
            .caption(&panel.title, (FONT_FAMILY, 20))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(65)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(plain)?;
        let span = (x1 - x0).max(1.0);
        let x_fmt = |x: &f64| format!("{x:.0}");
        chart
            .configure_mesh()
            .x_labels((span as usize + 1).min(16))
            .x_label_formatter(&x_fmt)
            .x_desc(panel.x_desc.as_str())
            .y_desc(panel.y_desc.as_str())
            .label_style((FONT_FAMILY, 14))
            .axis_desc_style((FONT_FAMILY, 16))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(plain)?;
        for s in &panel.series {
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .copied()
                .filter(|p| p.0.is_finite() && p.1.is_finite())
                .collect();
            let color = s.color;
            let style = color.stroke_width(s.width);
            if s.dashed {
                chart
                    .draw_series(DashedLineSeries::new(pts, 8, 5, style))
                    .map_err(plain)?;
            } else {
                chart
                    .draw_series(LineSeries::new(pts.clone(), style))
                    .map_err(plain)?;
                chart
                    .draw_series(pts.iter().map(|&p| Circle::new(p, 3, color.filled())))
                    .map_err(plain)?;
            }
        }
    }
    for (i, (label, color, dashed)) in entries.iter().enumerate() {
        let col = (i % per_row) as i32;
        let row = (i / per_row) as i32;
        let x = 70 + col * LEGEND_ENTRY as i32;
        let y = 6 + row * LEGEND_ROW as i32 + LEGEND_ROW as i32 / 2;
        let st = color.stroke_width(3);
        if *dashed {
            for k in 0..3 {
                legend
                    .draw(&PathElement::new(
                        vec![(x + 12 * k, y), (x + 12 * k + 7, y)],
                        st,
                    ))
                    .map_err(plain)?;
            }
        } else {
            legend
                .draw(&PathElement::new(vec![(x, y), (x + 31, y)], st))
                .map_err(plain)?;
            legend
                .draw(&Circle::new((x + 15, y), 3, color.filled()))
                .map_err(plain)?;
        }
        legend
            .draw(&Text::new(
                label.to_string(),
                (x + 40, y - 8),
                (FONT_FAMILY, 15).into_font().color(&BLACK),
            ))
            .map_err(plain)?;
    }
    root.present().map_err(plain)
}

/// Draws the panels into `stem.png` and `stem.svg`.
fn render(
    stem: &Path,
    size: (u32, u32),
    title: &str,
    panels: &[Panel],
) -> Result<Vec<PathBuf>, SimError> {
    register_bundled_font()?;
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    let err = |p: &Path, reason: String| SimError::Plot {
        path: p.display().to_string(),
        reason,
    };
    if let Some(dir) = stem.parent() {
        if !dir.as_os_str().is_empty() && !dir.is_dir() {
            let why = if dir.exists() {
                "the folder is a file"
            } else {
                "the folder does not exist"
            };
            return Err(err(stem, why.into()));
        }
    }
    // Both files are drawn to temporary files beside their targets and renamed over
    // them only when both are complete (written completely or not at all).
    let png_file = AtomicFile::create(&png).map_err(|e| err(&png, file_reason(e)))?;
    let drawn = draw(
        BitMapBackend::new(png_file.temp_path(), size).into_drawing_area(),
        title,
        panels,
    );
    drawn.map_err(|r| err(&png, r))?;
    let mut text = String::new();
    draw(
        SVGBackend::with_string(&mut text, size).into_drawing_area(),
        title,
        panels,
    )
    .map_err(|r| err(&svg, r))?;
    let mut svg_file = AtomicFile::create(&svg).map_err(|e| err(&svg, file_reason(e)))?;
    std::io::Write::write_all(&mut svg_file, text.as_bytes())
        .map_err(|e| err(&svg, e.to_string()))?;
    let staged_png = png_file.stage().map_err(|e| err(&png, file_reason(e)))?;
    let staged_svg = svg_file.stage().map_err(|e| err(&svg, file_reason(e)))?;
    staged_png.commit().map_err(|e| err(&png, file_reason(e)))?;
    if let Err(e) = staged_svg.commit() {
        let _ = std::fs::remove_file(&png);
        return Err(err(&svg, file_reason(e)));
    }
    Ok(vec![png, svg])
}

/// Plots the Monte Carlo table (paper figure 4): three panels — roll, pitch, yaw of
/// R_TI — each the spread (1σ, arc-seconds) against the number of postures N, one line
/// per backend with and without the mechanical adjustment, and the Cramér–Rao bound
/// dashed. Writes `stem.png` and `stem.svg` (e.g. `DIR/montecarlo`), and returns their
/// paths.
///
/// # Errors
/// [`SimError::Plot`] naming the file: a missing folder, a write or drawing failure.
pub fn plot_montecarlo(table: &MonteCarloTable, stem: &Path) -> Result<Vec<PathBuf>, SimError> {
    let mut keys: Vec<(String, bool)> = Vec::new();
    for r in &table.rows {
        let k = (r.backend.name().to_string(), r.mechanical);
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    let mut mechs: Vec<bool> = Vec::new();
    for r in &table.rows {
        if !mechs.contains(&r.mechanical) {
            mechs.push(r.mechanical);
        }
    }
    let label = |m: bool| {
        if m {
            "with mech. adj."
        } else {
            "without mech. adj."
        }
    };
    let pick = |v: &Rpy, k: usize| v.to_array()[k] / ARCSEC;
    let names = ["roll", "pitch", "yaw"];
    let panels: Vec<Panel> = (0..3)
        .map(|k| {
            let mut series = Vec::new();
            for (i, (b, m)) in keys.iter().enumerate() {
                let pts = table
                    .rows
                    .iter()
                    .filter(|r| r.backend.name() == b && r.mechanical == *m)
                    .map(|r| (r.postures as f64, pick(&r.std, k)))
                    .collect();
                series.push(Series {
                    label: format!("{b}, {}", label(*m)),
                    points: pts,
                    color: COLORS[i % COLORS.len()],
                    dashed: false,
                    width: 2,
                });
            }
            for (j, m) in mechs.iter().enumerate() {
                let mut seen = Vec::new();
                let pts: Vec<(f64, f64)> = table
                    .rows
                    .iter()
                    .filter(|r| r.mechanical == *m && r.crlb.is_some())
                    .filter(|r| {
                        let new = !seen.contains(&r.postures);
                        seen.push(r.postures);
                        new
                    })
                    .filter_map(|r| r.crlb.map(|c| (r.postures as f64, pick(&c, k))))
                    .collect();
                if !pts.is_empty() {
                    series.push(Series {
                        label: format!("Cramér–Rao bound, {}", label(*m)),
                        points: pts,
                        color: if j == 0 {
                            RGBColor(0, 0, 0)
                        } else {
                            RGBColor(120, 120, 120)
                        },
                        dashed: true,
                        width: 2,
                    });
                }
            }
            Panel {
                title: format!("{} of R_TI", names[k]),
                x_desc: "number of postures N".into(),
                y_desc: format!("1σ spread of {} (arc-seconds)", names[k]),
                series,
                from_zero: true,
            }
        })
        .collect();
    let trials = table
        .rows
        .first()
        .map(|r| r.trials + r.failures)
        .unwrap_or(0);
    render(
        stem,
        (1650, 640),
        &format!(
            "Monte Carlo of the R_TI calibration ({trials} trials per point, seed {})",
            table.seed
        ),
        &panels,
    )
}

/// Plots the verification experiment (paper figure 7): three panels — roll, pitch,
/// yaw of R_HT — each against the posture index, as the change from the initial
/// posture (arc-seconds): the reference from resection, the compensation by eq. 15,
/// and the initial angle. Writes `stem.png` and `stem.svg`.
///
/// # Errors
/// [`SimError::Plot`] naming the file.
pub fn plot_verification(table: &VerificationTable, stem: &Path) -> Result<Vec<PathBuf>, SimError> {
    let init = [table.initial.roll, table.initial.pitch, table.initial.yaw];
    let names = ["roll", "pitch", "yaw"];
    let panels: Vec<Panel> = (0..3)
        .map(|k| {
            let get = |e: &crate::frames::EulerZyx| [e.roll, e.pitch, e.yaw][k];
            let rel = |v: f64| super::montecarlo::wrap_angle(v - init[k]) / ARCSEC;
            let reference = table
                .rows
                .iter()
                .map(|r| (r.step as f64, rel(get(&r.reference))))
                .collect();
            let compensated = table
                .rows
                .iter()
                .map(|r| (r.step as f64, rel(get(&r.compensated))))
                .collect();
            let initial = table.rows.iter().map(|r| (r.step as f64, 0.0)).collect();
            let no_twist: Vec<(f64, f64)> = table
                .rows
                .iter()
                .map(|r| (r.step as f64, rel(get(&r.compensated_no_twist))))
                .collect();
            Panel {
                title: format!("{} of R_HT", names[k]),
                x_desc: "posture".into(),
                y_desc: format!("{} − initial (arc-seconds)", names[k]),
                series: vec![
                    Series {
                        label: "compensated (eq. 15)".into(),
                        points: compensated,
                        color: RGBColor(120, 170, 230),
                        dashed: false,
                        width: 6,
                    },
                    Series {
                        label: "reference (resection)".into(),
                        points: reference,
                        color: RGBColor(214, 39, 40),
                        dashed: false,
                        width: 2,
                    },
                    Series {
                        label: "initial".into(),
                        points: initial,
                        color: RGBColor(0, 0, 0),
                        dashed: true,
                        width: 2,
                    },
                ]
                .into_iter()
                .chain((k == 2).then(|| Series {
                    label: "compensated, no-twist gauge".into(),
                    points: no_twist,
                    color: RGBColor(140, 86, 75),
                    dashed: true,
                    width: 2,
                }))
                .collect(),
                from_zero: false,
            }
        })
        .collect();
    let mut panels = panels;
    let dev = |k: usize| -> Vec<(f64, f64)> {
        table
            .rows
            .iter()
            .map(|r| (r.step as f64, r.deviation()[k] / ARCSEC))
            .collect()
    };
    panels.push(Panel {
        title: "compensated − reference".into(),
        x_desc: "posture".into(),
        y_desc: "deviation (arc-seconds)".into(),
        series: vec![
            Series {
                label: "roll deviation".into(),
                points: dev(0),
                color: RGBColor(255, 127, 14),
                dashed: false,
                width: 2,
            },
            Series {
                label: "pitch deviation".into(),
                points: dev(1),
                color: RGBColor(44, 160, 44),
                dashed: false,
                width: 2,
            },
            Series {
                label: "spin-axis direction error (tilt)".into(),
                points: table
                    .rows
                    .iter()
                    .map(|r| (r.step as f64, r.tilt_error / ARCSEC))
                    .collect(),
                color: RGBColor(148, 103, 189),
                dashed: false,
                width: 2,
            },
        ],
        from_zero: false,
    });
    render(
        stem,
        (2000, 600),
        "Verification: R_HT from resection vs compensation by the inclinometer",
        &panels,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibration::Backend;
    use crate::sim::montecarlo::MonteCarloRow;

    #[test]
    fn plots_a_synthetic_table_and_refuses_a_missing_folder() {
        let mut rows = Vec::new();
        for n in 4..=14 {
            for mech in [false, true] {
                let f = if mech { 0.7 } else { 1.0 };
                let s = |x: f64| x * ARCSEC * f / (n as f64).sqrt();
                rows.push(MonteCarloRow {
                    postures: n,
                    mechanical: mech,
                    backend: Backend::Optimal.into(),
                    trials: 100,
                    failures: 0,
                    first_failure: None,
                    mean: Rpy::default(),
                    std: Rpy::new(s(3.0), s(3.5), s(60.0)),
                    mean_sigma: None,
                    crlb: Some(Rpy::new(s(2.9), s(3.4), s(58.0))),
                });
            }
        }
        let table = MonteCarloTable { rows, seed: 1 };
        let dir = std::env::temp_dir().join(format!("wmps-plot-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let files = plot_montecarlo(&table, &dir.join("montecarlo")).unwrap();
        for f in &files {
            assert!(std::fs::metadata(f).unwrap().len() > 1000);
        }
        assert!(matches!(
            plot_montecarlo(&table, &dir.join("missing/montecarlo")),
            Err(SimError::Plot { .. })
        ));
        // The folder is a file; the target is a folder: one plain line each, and no
        // temporary file left behind.
        let file = dir.join("a-file");
        std::fs::write(&file, "x").unwrap();
        let e = plot_montecarlo(&table, &file.join("montecarlo"))
            .unwrap_err()
            .to_string();
        assert!(e.ends_with("the folder is a file"), "{e}");
        std::fs::create_dir_all(dir.join("busy.png")).unwrap();
        let e = plot_montecarlo(&table, &dir.join("busy"))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("plot ") && e.contains("busy.png"), "{e}");
        for debug in ["Os {", "Some(", "Error(", "kind:"] {
            assert!(!e.contains(debug), "{e}");
        }
        assert!(!dir.join("busy.svg").exists());
        let left: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().contains(".tmp"))
            .collect();
        assert!(left.is_empty(), "{left:?}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
