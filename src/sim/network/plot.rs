//! The plan and elevation of an oriented network with its error ellipses (PNG and SVG).
//!
//! [`plot_network`] draws two panels of an oriented network
//! ([`NetworkSolution`]): the plan (`x_H`, `y_H`) and the elevation (`x_H`, `z_H`),
//! with the transmitters (triangles, labelled), the points (dots) and the confidence
//! ellipse of each, scaled up by a stated factor so that it shows at the scale of the
//! room. With a truth ([`NetworkTruth`]) the true transmitter centres are drawn as
//! crosses at their place (their error scaled up by the same factor).
//!
//! # The ellipses
//! For the 2×2 block `C` of a position's covariance in the panel's plane (a
//! transmitter's centre: [`TransmitterSolution::centre_covariance`]; a point: its
//! [`PointSolution::covariance`](crate::orient::PointSolution)) the ellipse is
//! `{ x : xᵀ C⁻¹ x = k² }`, `k² = χ²₂(p) = −2 ln(1 − p)` (`p` = [`NetworkPlot::level`],
//! default 95 %: `k = 2.448`); with the eigen-decomposition `C = V diag(λ₁, λ₂) Vᵀ` its
//! semi-axes are `k √λᵢ` along the columns of `V`. Drawn magnified by
//! [`NetworkPlot::magnification`] (default: the 1-2-5 number that makes the largest
//! semi-axis 4 % of the panel's span) about the estimate.

use super::NetworkTruth;
use crate::io::{AtomicFile, IoError};
use crate::orient::{NetworkSolution, TransmitterSolution};
use crate::sim::plot::{register_bundled_font, FONT_FAMILY};
use crate::sim::SimError;
use nalgebra::{Matrix2, Matrix3, SymmetricEigen, Vector2, Vector3};
use plotters::coord::Shift;
use plotters::drawing::DrawingAreaErrorKind;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// What [`plot_network`] draws beyond the solution.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct NetworkPlot {
    /// The confidence level of the ellipses, in (0, 1) (default 0.95).
    pub level: f64,
    /// The factor the ellipses (and truth offsets) are scaled up by; `None` (default)
    /// picks it (module docs).
    pub magnification: Option<f64>,
    /// The title above the panels.
    pub title: String,
}

impl Default for NetworkPlot {
    fn default() -> Self {
        Self {
            level: 0.95,
            magnification: None,
            title: "Oriented network".into(),
        }
    }
}

impl NetworkPlot {
    /// The same with this title.
    pub fn with_title(mut self, title: impl Into<String>) -> Self {
        self.title = title.into();
        self
    }

    /// The same with the ellipses at confidence `level` (in (0, 1); 0.3935 is 1σ).
    pub fn with_level(mut self, level: f64) -> Self {
        self.level = level;
        self
    }

    /// The same with a fixed magnification of the ellipses.
    pub fn with_magnification(mut self, magnification: f64) -> Self {
        self.magnification = Some(magnification);
        self
    }
}

/// The axes of a panel: indices into `(x, y, z)`.
const PANELS: [(&str, usize, usize, &str, &str); 2] = [
    ("plan", 0, 1, "x_H (m)", "y_H (m)"),
    ("elevation", 0, 2, "x_H (m)", "z_H (m)"),
];

const TX_COLOR: RGBColor = RGBColor(214, 39, 40);
const POINT_COLOR: RGBColor = RGBColor(31, 119, 180);
const TRUTH_COLOR: RGBColor = RGBColor(44, 160, 44);

/// The semi-axes (`k √λᵢ`, m) and their directions of the ellipse of `c` (module docs).
/// Negative eigenvalues (round-off of a singular covariance) count as zero.
pub fn ellipse_axes(c: &Matrix2<f64>, k: f64) -> [(f64, Vector2<f64>); 2] {
    let sym = (c + c.transpose()) * 0.5;
    let e = SymmetricEigen::new(sym);
    let mut out = [(0.0, Vector2::x()), (0.0, Vector2::y())];
    for (i, o) in out.iter_mut().enumerate() {
        let l = e.eigenvalues[i];
        let l = if l.is_finite() { l.max(0.0) } else { 0.0 };
        *o = (k * l.sqrt(), e.eigenvectors.column(i).into());
    }
    out
}

/// `k` of the ellipse at confidence `p`: `√(−2 ln(1 − p))`.
pub fn ellipse_k(p: f64) -> f64 {
    (-2.0 * (1.0 - p).ln()).sqrt()
}

fn block(c: &Matrix3<f64>, a: usize, b: usize) -> Matrix2<f64> {
    Matrix2::new(c[(a, a)], c[(a, b)], c[(b, a)], c[(b, b)])
}

/// The smallest 1-2-5 number ≥ `x` (x > 0).
fn nice_up(x: f64) -> f64 {
    if !(x.is_finite() && x > 0.0) {
        return 1.0;
    }
    let e = 10f64.powf(x.log10().floor());
    for m in [1.0, 2.0, 5.0, 10.0] {
        if m * e >= x * (1.0 - 1e-12) {
            return m * e;
        }
    }
    10.0 * e
}

struct Item {
    centre: Vector3<f64>,
    cov: Matrix3<f64>,
}

struct Scene {
    transmitters: Vec<(String, Item)>,
    points: Vec<Item>,
    truth: Vec<Vector3<f64>>,
    k: f64,
    magnification: f64,
}

fn scene(
    solution: &NetworkSolution,
    truth: Option<&NetworkTruth>,
    opts: &NetworkPlot,
) -> Result<Scene, String> {
    if !(opts.level > 0.0 && opts.level < 1.0) {
        return Err(format!(
            "the ellipses' level {} is not in (0, 1)",
            opts.level
        ));
    }
    if let Some(m) = opts.magnification {
        if !(m > 0.0 && m.is_finite()) {
            return Err(format!(
                "the magnification {m} is not a positive finite number"
            ));
        }
    }
    let tx = |t: &TransmitterSolution| Item {
        centre: t.centre(),
        cov: t.centre_covariance(),
    };
    let transmitters: Vec<(String, Item)> = solution
        .transmitters
        .iter()
        .map(|t| (t.id.clone(), tx(t)))
        .collect();
    let points: Vec<Item> = solution
        .points
        .iter()
        .map(|p| Item {
            centre: *p.position.coords(),
            cov: p.covariance,
        })
        .collect();
    let all = transmitters.iter().map(|t| &t.1).chain(&points);
    if let Some(bad) = all
        .clone()
        .find(|i| !(i.centre.iter().all(|x| x.is_finite()) && i.cov.iter().all(|x| x.is_finite())))
    {
        return Err(format!(
            "a position or covariance is not finite (at {:?})",
            bad.centre.as_slice()
        ));
    }
    let truth: Vec<Vector3<f64>> = match truth {
        Some(t) => {
            if t.ids.len() != solution.transmitters.len() {
                return Err(format!(
                    "the truth has {} transmitters, the solution {}",
                    t.ids.len(),
                    solution.transmitters.len()
                ));
            }
            (0..t.ids.len()).map(|j| t.centre(j)).collect()
        }
        None => Vec::new(),
    };
    let k = ellipse_k(opts.level);
    let magnification = match opts.magnification {
        Some(m) => m,
        None => {
            let span = PANELS
                .iter()
                .map(|&(_, a, b, _, _)| {
                    let (lo, hi) = bounds(all.clone().map(|i| &i.centre), a, b);
                    (hi - lo).max()
                })
                .fold(0.0, f64::max);
            let largest = all
                .clone()
                .flat_map(|i| {
                    PANELS.iter().map(move |&(_, a, b, _, _)| {
                        let [(s1, _), (s2, _)] = ellipse_axes(&block(&i.cov, a, b), k);
                        s1.max(s2)
                    })
                })
                .fold(0.0, f64::max);
            if largest > 0.0 && span > 0.0 {
                nice_up(0.04 * span / largest)
            } else {
                1.0
            }
        }
    };
    Ok(Scene {
        transmitters,
        points,
        truth,
        k,
        magnification,
    })
}

/// The bounding box of the centres in the plane `(a, b)`.
fn bounds<'a>(
    centres: impl Iterator<Item = &'a Vector3<f64>>,
    a: usize,
    b: usize,
) -> (Vector2<f64>, Vector2<f64>) {
    let mut lo = Vector2::repeat(f64::INFINITY);
    let mut hi = Vector2::repeat(f64::NEG_INFINITY);
    for c in centres {
        let v = Vector2::new(c[a], c[b]);
        lo = lo.inf(&v);
        hi = hi.sup(&v);
    }
    if !(lo.iter().chain(hi.iter()).all(|x| x.is_finite())) {
        return (Vector2::zeros(), Vector2::repeat(1.0));
    }
    (lo, hi)
}

fn ellipse_path(
    c: &Vector3<f64>,
    cov: &Matrix3<f64>,
    a: usize,
    b: usize,
    k: f64,
    mag: f64,
) -> Vec<(f64, f64)> {
    let [(s1, v1), (s2, v2)] = ellipse_axes(&block(cov, a, b), k);
    (0..=48)
        .map(|i| {
            let t = std::f64::consts::TAU * i as f64 / 48.0;
            let d = (v1 * (s1 * t.cos()) + v2 * (s2 * t.sin())) * mag;
            (c[a] + d.x, c[b] + d.y)
        })
        .collect()
}

/// A drawing error as a plain sentence (the operating system's message where there is
/// one; plotters' own text carries Rust debug output).
fn plain<E: std::error::Error + Send + Sync>(e: DrawingAreaErrorKind<E>) -> String {
    match e {
        DrawingAreaErrorKind::BackendError(inner) => {
            let text = inner.to_string();
            if let Some(k) = text.find("message: \"") {
                let rest = &text[k + 10..];
                if let Some(end) = rest.find('"') {
                    return rest[..end].to_string();
                }
            }
            "the drawing backend failed".into()
        }
        DrawingAreaErrorKind::SharingError => "the drawing area was in use".into(),
        DrawingAreaErrorKind::LayoutError => "the plot layout does not fit the image".into(),
    }
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    s: &Scene,
    title: &str,
) -> Result<(), String> {
    root.fill(&WHITE).map_err(plain)?;
    let root = root.titled(title, (FONT_FAMILY, 24)).map_err(plain)?;
    let (width, height) = root.dim_in_pixel();
    let (top, legend) = root.split_vertically(height.saturating_sub(40));
    let areas = top.split_evenly((1, PANELS.len()));
    for (area, &(name, a, b, xd, yd)) in areas.iter().zip(&PANELS) {
        let centres = s
            .transmitters
            .iter()
            .map(|t| &t.1.centre)
            .chain(s.points.iter().map(|p| &p.centre));
        let (lo, hi) = bounds(centres, a, b);
        // Equal scales on both axes: widen the shorter span to the panel's aspect.
        let (pw, ph) = area.dim_in_pixel();
        let aspect =
            f64::from(pw.saturating_sub(110).max(1)) / f64::from(ph.saturating_sub(100).max(1));
        let mid = (lo + hi) * 0.5;
        let mut half = (hi - lo) * 0.5 * 1.12 + Vector2::repeat(0.2);
        if half.x < half.y * aspect {
            half.x = half.y * aspect;
        } else {
            half.y = half.x / aspect;
        }
        let (x0, x1, y0, y1) = (
            mid.x - half.x,
            mid.x + half.x,
            mid.y - half.y,
            mid.y + half.y,
        );
        let mut chart = ChartBuilder::on(area)
            .caption(
                format!(
                    "{name}: {:.0} % ellipses ×{}",
                    100.0 * (1.0 - (-0.5 * s.k * s.k).exp()),
                    fmt_mag(s.magnification)
                ),
                (FONT_FAMILY, 18),
            )
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(65)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(plain)?;
        chart
            .configure_mesh()
            .x_desc(xd)
            .y_desc(yd)
            .label_style((FONT_FAMILY, 14))
            .axis_desc_style((FONT_FAMILY, 16))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(plain)?;
        for p in &s.points {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    ellipse_path(&p.centre, &p.cov, a, b, s.k, s.magnification),
                    POINT_COLOR.mix(0.6).stroke_width(1),
                )))
                .map_err(plain)?;
            chart
                .draw_series(std::iter::once(Circle::new(
                    (p.centre[a], p.centre[b]),
                    2,
                    POINT_COLOR.filled(),
                )))
                .map_err(plain)?;
        }
        for (j, (id, t)) in s.transmitters.iter().enumerate() {
            if let Some(tr) = s.truth.get(j) {
                // The true centre, its offset from the estimate scaled up like the ellipse.
                let d = (tr - t.centre) * s.magnification + t.centre;
                chart
                    .draw_series(std::iter::once(Cross::new(
                        (d[a], d[b]),
                        6,
                        TRUTH_COLOR.stroke_width(2),
                    )))
                    .map_err(plain)?;
            }
            chart
                .draw_series(std::iter::once(PathElement::new(
                    ellipse_path(&t.centre, &t.cov, a, b, s.k, s.magnification),
                    TX_COLOR.stroke_width(2),
                )))
                .map_err(plain)?;
            chart
                .draw_series(std::iter::once(TriangleMarker::new(
                    (t.centre[a], t.centre[b]),
                    7,
                    TX_COLOR.filled(),
                )))
                .map_err(plain)?;
            chart
                .draw_series(std::iter::once(
                    EmptyElement::at((t.centre[a], t.centre[b]))
                        + Text::new(
                            id.clone(),
                            (9, -18),
                            (FONT_FAMILY, 15).into_font().color(&BLACK),
                        ),
                ))
                .map_err(plain)?;
        }
    }
    let y = 20;
    let entries: [(&str, RGBColor); 3] = [
        ("transmitter centre and its ellipse", TX_COLOR),
        ("point and its ellipse", POINT_COLOR),
        ("true centre (offset magnified alike)", TRUTH_COLOR),
    ];
    let per = (width / 3).max(1) as i32;
    for (i, (label, color)) in entries.iter().enumerate() {
        if i == 2 && s.truth.is_empty() {
            continue;
        }
        let x = 40 + i as i32 * per;
        legend
            .draw(&Circle::new((x, y), 5, color.filled()))
            .map_err(plain)?;
        legend
            .draw(&Text::new(
                label.to_string(),
                (x + 14, y - 8),
                (FONT_FAMILY, 15).into_font().color(&BLACK),
            ))
            .map_err(plain)?;
    }
    root.present().map_err(plain)
}

fn fmt_mag(m: f64) -> String {
    if m >= 1.0 {
        format!("{m:.0}")
    } else {
        format!("{m}")
    }
}

fn file_reason(e: IoError) -> String {
    match e {
        IoError::File { reason, .. } => reason,
        other => other.to_string(),
    }
}

/// Plots an oriented network (module docs): writes `stem.png` and `stem.svg` (both or
/// neither) and returns their paths and the magnification used.
///
/// # Errors
/// [`SimError::Plot`] naming the file: a missing folder, a level outside (0, 1), a
/// magnification that is not positive, a non-finite position or covariance, a truth of
/// another size, a write or drawing failure.
pub fn plot_network(
    solution: &NetworkSolution,
    truth: Option<&NetworkTruth>,
    opts: &NetworkPlot,
    stem: &Path,
) -> Result<(Vec<PathBuf>, f64), SimError> {
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    let err = |p: &Path, reason: String| SimError::Plot {
        path: p.display().to_string(),
        reason,
    };
    let s = scene(solution, truth, opts).map_err(|r| err(stem, r))?;
    register_bundled_font()?;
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
    let size = (1400, 760);
    let png_file = AtomicFile::create(&png).map_err(|e| err(&png, file_reason(e)))?;
    draw(
        BitMapBackend::new(png_file.temp_path(), size).into_drawing_area(),
        &s,
        &opts.title,
    )
    .map_err(|r| err(&png, r))?;
    let mut text = String::new();
    draw(
        SVGBackend::with_string(&mut text, size).into_drawing_area(),
        &s,
        &opts.title,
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
    Ok((vec![png, svg], s.magnification))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ellipse_axes_are_the_eigen_decomposition() {
        // C = R diag(4, 1) Rᵀ, R a rotation by 30°.
        let (s, c) = 30f64.to_radians().sin_cos();
        let r = Matrix2::new(c, -s, s, c);
        let cov = r * Matrix2::new(4.0, 0.0, 0.0, 1.0) * r.transpose();
        let k = ellipse_k(0.95);
        assert!((k - 2.447_746_830_680_816).abs() < 1e-12);
        let [(a, u), (b, v)] = ellipse_axes(&cov, k);
        let (small, big) = if a < b {
            ((a, u), (b, v))
        } else {
            ((b, v), (a, u))
        };
        assert!((big.0 - 2.0 * k).abs() < 1e-12 && (small.0 - k).abs() < 1e-12);
        assert!((big.1.dot(&Vector2::new(c, s)).abs() - 1.0).abs() < 1e-12);
        // A point on the ellipse has xᵀ C⁻¹ x = k².
        let x = big.1 * big.0;
        let q = x.dot(&(cov.try_inverse().unwrap() * x));
        assert!((q - k * k).abs() < 1e-9);
    }

    #[test]
    fn nice_up_is_the_next_1_2_5_number() {
        for (x, want) in [
            (0.3, 0.5),
            (1.0, 1.0),
            (1.01, 2.0),
            (2.2, 5.0),
            (7.0, 10.0),
            (4.1e4, 5e4),
        ] {
            assert!(
                (nice_up(x) - want).abs() < 1e-9 * want,
                "{x}: {}",
                nice_up(x)
            );
        }
        assert_eq!(nice_up(f64::NAN), 1.0);
    }
}
