//! The `plot` output: an SVG or PNG figure of the run (the only module that uses `plotters`).
//!
//! The upper panel shows the estimate (and the reference, when the config has one) in the x-y
//! plane, with the 95% covariance ellipse of the position every `ellipse_every` poses when the
//! estimate has covariances. With a reference the estimate is drawn after the same alignment as
//! the metrics (`se2` for planar runs, `se3` otherwise, or `align`), and a lower panel shows the
//! position error of each associated pose against time (the ATE's per-pose errors).
//!
//! # Ellipses
//! The covariance is in the tangent at the pose with right perturbations (`X · Exp(ξ)`), so to
//! first order the world position moves by `R ρ`: the world-frame position covariance is
//! `s² R Σ_ρρ Rᵀ` (`R` the aligned pose's rotation, `s` the alignment's scale), whose x-y block
//! `P` gives the ellipse `{ p : (p − μ)ᵀ P⁻¹ (p − μ) = χ²₂(0.95) = 5.991 }`.
//!
//! Text is drawn with the embedded DejaVu Sans (`assets/DejaVuSans.ttf`, Bitstream Vera licence
//! in `assets/LICENSE-DejaVuSans.txt`) through plotters' pure-Rust `ab_glyph` renderer, so no
//! system font library is needed.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use nalgebra::{Matrix2, Matrix3, SymmetricEigen};
use plotters::coord::Shift;
use plotters::prelude::*;
use serde::{Deserialize, Serialize};

use super::extract::{Extracted, extract_trajectory, reference_trajectory};
use crate::metrics::{Alignment, EvalOptions, align, evaluate_detailed};
use crate::{
    BuildContext, ConfigError, Output, OutputConfig, OutputReport, RunResult, Trajectory,
    WriteError, submit_plugin, write_atomic,
};

/// The embedded font (DejaVu Sans, Bitstream Vera licence: see `assets/LICENSE-DejaVuSans.txt`).
static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// The font family name the plots use (registered with `plotters::style::register_font`).
const FAMILY: &str = "sans-serif";

/// χ²₂(0.95): the squared Mahalanobis radius of the 95% ellipse of a 2-D Gaussian.
const CHI2_2_95: f64 = 5.991_464_547_107_979;

/// Registers the embedded font once per process.
fn register_font() -> Result<(), WriteError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED
        .get_or_init(|| plotters::style::register_font(FAMILY, FontStyle::Normal, FONT).is_ok());
    if ok {
        Ok(())
    } else {
        Err(WriteError::Failed(
            "plot: the embedded font could not be loaded".into(),
        ))
    }
}

/// Config of the `plot` output.
///
/// ```toml
/// [[outputs]]
/// type = "plot"
/// path = "out/trajectory.svg"   # .svg or .png
/// ellipse_every = 10            # a 95% covariance ellipse every 10 poses (0: none)
/// width = 1000                  # pixels
/// height = 800
/// # align = "se3"              # for the comparison with the reference; default as metrics_json
/// # title = "run 1"
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlotOutput {
    /// The file to write; its extension (`.svg` or `.png`) picks the format.
    pub path: PathBuf,
    /// Draw the covariance ellipse of every `ellipse_every`-th pose (0: none).
    #[serde(default = "default_ellipse_every")]
    pub ellipse_every: usize,
    /// The image width in pixels.
    #[serde(default = "default_width")]
    pub width: u32,
    /// The image height in pixels.
    #[serde(default = "default_height")]
    pub height: u32,
    /// The alignment of the estimate to the reference; `None`: `se2` for planar runs, `se3`
    /// otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub align: Option<Alignment>,
    /// The figure's title (default: the file name).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub title: Option<String>,
}

fn default_ellipse_every() -> usize {
    10
}
fn default_width() -> u32 {
    1000
}
fn default_height() -> u32 {
    800
}

/// The image format, from the path's extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Format {
    Svg,
    Png,
}

impl Format {
    fn of(path: &Path) -> Option<Self> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "svg" => Some(Format::Svg),
            "png" => Some(Format::Png),
            _ => None,
        }
    }
    fn name(self) -> &'static str {
        match self {
            Format::Svg => "svg",
            Format::Png => "png",
        }
    }
}

/// The runtime `plot` writer.
#[derive(Debug, Clone)]
struct PlotWriter {
    path: PathBuf,
    format: Format,
    ellipse_every: usize,
    size: (u32, u32),
    align: Option<Alignment>,
    title: String,
}

#[typetag::serde(name = "plot")]
impl OutputConfig for PlotOutput {
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn Output>, ConfigError> {
        let Some(format) = Format::of(&self.path) else {
            return Err(ctx.invalid(
                "path",
                format!(
                    "a file ending in .svg or .png, not `{}`",
                    self.path.display()
                ),
            ));
        };
        for (field, v) in [("width", self.width), ("height", self.height)] {
            if !(200..=8192).contains(&v) {
                return Err(ctx.invalid(field, format!("200 to 8192 pixels, not {v}")));
            }
        }
        let title = self.title.clone().unwrap_or_else(|| {
            self.path
                .file_name()
                .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
        });
        Ok(Box::new(PlotWriter {
            path: ctx.resolve(&self.path),
            format,
            ellipse_every: self.ellipse_every,
            size: (self.width, self.height),
            align: self.align,
            title,
        }))
    }
    fn clone_box(&self) -> Box<dyn OutputConfig> {
        Box::new(self.clone())
    }
}

/// What is drawn, in world (plot) coordinates.
#[derive(Debug, Default)]
struct Figure {
    title: String,
    estimate: Vec<(f64, f64)>,
    reference: Option<Vec<(f64, f64)>>,
    ellipses: Vec<Vec<(f64, f64)>>,
    /// `(t, error)` of the associated poses, and the alignment name.
    errors: Option<(Vec<(f64, f64)>, &'static str)>,
}

/// The 95% ellipse (as a closed polygon) of a 2×2 position covariance centred at `c`; `None`
/// when the covariance is not finite.
fn ellipse(c: (f64, f64), p: &Matrix2<f64>) -> Option<Vec<(f64, f64)>> {
    if !p.iter().all(|v| v.is_finite()) {
        return None;
    }
    let sym = 0.5 * (p + p.transpose());
    let eig = SymmetricEigen::new(sym);
    let radii = eig.eigenvalues.map(|l| (l.max(0.0) * CHI2_2_95).sqrt());
    let v = eig.eigenvectors;
    const N: usize = 48;
    Some(
        (0..=N)
            .map(|i| {
                let a = std::f64::consts::TAU * i as f64 / N as f64;
                let (u, w) = (radii[0] * a.cos(), radii[1] * a.sin());
                (
                    c.0 + v[(0, 0)] * u + v[(0, 1)] * w,
                    c.1 + v[(1, 0)] * u + v[(1, 1)] * w,
                )
            })
            .collect(),
    )
}

/// The x-y ellipses of every `every`-th pose of `traj` (drawn as `poses`, which may be aligned,
/// with the alignment's `scale`).
fn ellipses(
    traj: &Trajectory,
    poses: &[estimate_manifold::SE3],
    scale: f64,
    every: usize,
) -> Vec<Vec<(f64, f64)>> {
    let (Some(covs), true) = (&traj.covariances, every > 0) else {
        return Vec::new();
    };
    poses
        .iter()
        .zip(covs)
        .step_by(every)
        .filter_map(|(pose, cov)| {
            let r = pose.rotation().matrix();
            let rho: Matrix3<f64> = cov.fixed_view::<3, 3>(0, 0).into_owned();
            let world = r * rho * r.transpose() * (scale * scale);
            let t = pose.translation();
            ellipse((t.x, t.y), &world.fixed_view::<2, 2>(0, 0).into_owned())
        })
        .collect()
}

fn xy(poses: &[estimate_manifold::SE3]) -> Vec<(f64, f64)> {
    poses
        .iter()
        .map(|p| {
            let t = p.translation();
            (t.x, t.y)
        })
        .collect()
}

impl PlotWriter {
    fn figure(
        &self,
        extracted: &Extracted,
        reference: Option<&Trajectory>,
    ) -> Result<Figure, WriteError> {
        let est = &extracted.trajectory;
        let mut fig = Figure {
            title: self.title.clone(),
            ..Figure::default()
        };
        let Some(reference) = reference else {
            fig.estimate = xy(&est.poses);
            fig.ellipses = ellipses(est, &est.poses, 1.0, self.ellipse_every);
            return Ok(fig);
        };
        let align_mode = self.align.unwrap_or(if extracted.planar {
            Alignment::Se2
        } else {
            Alignment::Se3
        });
        let options = EvalOptions {
            align: align_mode,
            ..EvalOptions::default()
        };
        let report = evaluate_detailed(reference, est, &options)
            .map_err(|e| WriteError::Missing(format!("plot: comparing with the reference: {e}")))?;
        let aligned: Vec<_> = est
            .poses
            .iter()
            .map(|p| align::apply(&report.alignment, p))
            .collect();
        fig.estimate = xy(&aligned);
        fig.ellipses = ellipses(est, &aligned, report.alignment.scale, self.ellipse_every);
        fig.reference = Some(xy(&reference.poses));
        fig.errors = Some((
            report
                .reference
                .stamps
                .iter()
                .copied()
                .zip(report.ate.errors.iter().copied())
                .collect(),
            align_mode.name(),
        ));
        Ok(fig)
    }
}

/// `[lo, hi]` padded by 5% (and widened to at least `min` around the centre).
fn padded(lo: f64, hi: f64, min: f64) -> (f64, f64) {
    let span = (hi - lo).max(min);
    let mid = 0.5 * (lo + hi);
    (mid - 0.55 * span, mid + 0.55 * span)
}

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, fig: &Figure) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let (_, h) = root.dim_in_pixel();
    let (upper, lower) = if fig.errors.is_some() {
        let (a, b) = root.split_vertically((f64::from(h) * 0.68) as u32);
        (a, Some(b))
    } else {
        (root.clone(), None)
    };

    // The x-y panel, with equal scales on both axes.
    let all = fig
        .estimate
        .iter()
        .chain(fig.reference.iter().flatten())
        .chain(fig.ellipses.iter().flatten());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in all {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    let (x0, x1) = padded(x0, x1, 1e-3);
    let (y0, y1) = padded(y0, y1, 1e-3);
    let (uw, uh) = upper.dim_in_pixel();
    let (pw, ph) = (
        f64::from(uw.saturating_sub(100)).max(1.0),
        f64::from(uh.saturating_sub(100)).max(1.0),
    );
    let scale = ((x1 - x0) / pw).max((y1 - y0) / ph); // metres per pixel
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let (x0, x1) = (cx - 0.5 * scale * pw, cx + 0.5 * scale * pw);
    let (y0, y1) = (cy - 0.5 * scale * ph, cy + 0.5 * scale * ph);

    let mut chart = ChartBuilder::on(&upper)
        .caption(&fig.title, (FAMILY, 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .x_desc("x [m]")
        .y_desc("y [m]")
        .label_style((FAMILY, 14))
        .axis_desc_style((FAMILY, 15))
        .draw()?;
    let ref_color = RGBColor(40, 40, 40);
    let est_color = RGBColor(31, 119, 180);
    let ell_color = RGBColor(214, 39, 40);
    let err_color = RGBColor(148, 103, 189);
    if let Some(r) = &fig.reference {
        chart
            .draw_series(LineSeries::new(
                r.iter().copied(),
                ref_color.stroke_width(2),
            ))?
            .label("reference")
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], ref_color.stroke_width(2))
            });
    }
    chart
        .draw_series(LineSeries::new(
            fig.estimate.iter().copied(),
            est_color.stroke_width(2),
        ))?
        .label("estimate")
        .legend(move |(x, y)| {
            PathElement::new(vec![(x, y), (x + 20, y)], est_color.stroke_width(2))
        });
    if !fig.ellipses.is_empty() {
        chart
            .draw_series(
                fig.ellipses
                    .iter()
                    .map(|e| PathElement::new(e.clone(), ell_color.stroke_width(2))),
            )?
            .label("95% covariance")
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], ell_color.stroke_width(2))
            });
    }
    chart
        .configure_series_labels()
        .label_font((FAMILY, 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperLeft)
        .draw()?;

    // The error-vs-time panel.
    if let (Some(lower), Some((errors, align_name))) = (lower, &fig.errors) {
        let t0 = errors.first().map_or(0.0, |e| e.0);
        let t1 = errors.last().map_or(1.0, |e| e.0).max(t0 + 1e-6);
        let emax = errors.iter().map(|e| e.1).fold(0.0_f64, f64::max);
        let emax = if emax > 0.0 { emax * 1.1 } else { 1.0 };
        let mut chart = ChartBuilder::on(&lower)
            .caption(
                format!("position error after {align_name} alignment"),
                (FAMILY, 16),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(t0..t1, 0.0..emax)?;
        chart
            .configure_mesh()
            .x_desc("t [s]")
            .y_desc("error [m]")
            .label_style((FAMILY, 14))
            .axis_desc_style((FAMILY, 15))
            .draw()?;
        chart.draw_series(LineSeries::new(
            errors.iter().copied(),
            err_color.stroke_width(2),
        ))?;
    }
    root.present()
}

fn encode_png(rgb: &[u8], (w, h): (u32, u32)) -> Result<Vec<u8>, png::EncodingError> {
    let mut out = Vec::new();
    {
        let mut encoder = png::Encoder::new(&mut out, w, h);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header()?;
        writer.write_image_data(rgb)?;
        writer.finish()?;
    }
    Ok(out)
}

/// Renders `fig` in memory as an SVG document or PNG bytes.
fn render(fig: &Figure, format: Format, size: (u32, u32)) -> Result<Vec<u8>, WriteError> {
    register_font()?;
    let failed = |e: String| WriteError::Failed(format!("plot: drawing failed: {e}"));
    match format {
        Format::Svg => {
            let mut svg = String::new();
            {
                let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
                draw(&root, fig).map_err(|e| failed(e.to_string()))?;
            }
            Ok(svg.into_bytes())
        }
        Format::Png => {
            let mut rgb = vec![0_u8; size.0 as usize * size.1 as usize * 3];
            {
                let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
                draw(&root, fig).map_err(|e| failed(e.to_string()))?;
            }
            encode_png(&rgb, size).map_err(|e| failed(e.to_string()))
        }
    }
}

impl Output for PlotWriter {
    fn write(&self, result: &RunResult) -> Result<OutputReport, WriteError> {
        let extracted = extract_trajectory(result)?;
        let reference = reference_trajectory(result)?;
        let fig = self.figure(&extracted, reference.as_ref())?;
        let bytes = render(&fig, self.format, self.size)?;
        write_atomic(&self.path, |w| w.write_all(&bytes))?;
        let mut metrics = extracted.summary();
        metrics.insert("format".into(), self.format.name().into());
        metrics.insert("ellipses".into(), fig.ellipses.len().into());
        metrics.insert("bytes".into(), bytes.len().into());
        Ok(OutputReport {
            path: Some(self.path.clone()),
            metrics,
        })
    }
}

submit_plugin!(
    output,
    PlotOutput,
    "An SVG/PNG plot: estimate vs reference in x-y, 95% covariance ellipses, error vs time",
    example = PlotOutput {
        path: "out/trajectory.svg".into(),
        ellipse_every: 10,
        width: 1000,
        height: 800,
        align: None,
        title: None,
    }
);
