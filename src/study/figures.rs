//! PNG figures of one run (paper Figs. 2–6) and of a set of runs (Fig. 1), plus an
//! `index.html` listing them. Drawn with plotters' bitmap backend and an embedded DejaVu Sans
//! (assets/, freely licensed) so text renders on a machine without system fonts. Every axis
//! names its quantity and CGS unit; kinetic-theory predictions are drawn as dashed lines.

use std::collections::BTreeMap;
use std::f64::consts::{SQRT_2, TAU};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::colors::colormaps::ViridisRGB;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::{FontStyle, FontTransform};

use crate::io::runfile::RunFile;
use crate::study::analysis::run::RunAnalysis;
use crate::study::analysis::Map;

/// The embedded font (DejaVu Sans, see assets/DejaVuSans-LICENSE.txt).
pub const FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// Figure size, pixels.
pub const SIZE: (u32, u32) = (900, 600);

/// Register the embedded font as plotters' "sans-serif" (once per process).
pub fn register_font() -> Result<(), String> {
    static DONE: OnceLock<Result<(), String>> = OnceLock::new();
    DONE.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT)
            .map_err(|_| "cannot load the embedded font".to_string())
    })
    .clone()
}

/// One written figure.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// File name inside the output directory.
    pub file: String,
    /// Which paper figure it reproduces.
    pub paper: &'static str,
    /// One-line caption.
    pub caption: String,
}

const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

#[derive(Debug, Clone, Copy, PartialEq)]
enum Style {
    Line,
    /// Dashed: a prediction.
    Dashed,
    /// Markers, shape chosen by the index.
    Points(usize),
}

#[derive(Debug, Clone)]
struct Curve {
    label: String,
    pts: Vec<(f64, f64)>,
    color: RGBColor,
    style: Style,
}

fn curve(label: impl Into<String>, pts: Vec<(f64, f64)>, color: RGBColor, style: Style) -> Curve {
    Curve {
        label: label.into(),
        pts: pts
            .into_iter()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .collect(),
        color,
        style,
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Axes {
    LinLin,
    LinLog,
    LogLin,
    LogLog,
}

fn gerr(e: impl std::fmt::Display, path: &Path) -> String {
    format!("{}: cannot draw: {e}", path.display())
}

/// Tick label: four significant digits, trailing zeros dropped; exponent form outside
/// [1e-3, 1e5).
fn tick(v: &f64) -> String {
    let v = *v;
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        let s = format!("{v:.1e}");
        return s.replace(".0e", "e");
    }
    let decimals = (3 - a.log10().floor() as i32).clamp(0, 6) as usize;
    let s = format!("{v:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// Padded range of values (positive-only for log axes).
fn span(v: impl Iterator<Item = f64>, log: bool) -> (f64, f64) {
    let (lo, hi) = v
        .filter(|x| x.is_finite() && (!log || *x > 0.0))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        });
    if !lo.is_finite() {
        return if log { (0.1, 10.0) } else { (0.0, 1.0) };
    }
    if log {
        let (a, b) = if hi > lo {
            (lo, hi)
        } else {
            (lo / 2.0, hi * 2.0)
        };
        (a / 1.5, b * 1.5)
    } else {
        let pad = if hi > lo {
            0.05 * (hi - lo)
        } else {
            lo.abs().max(1.0) * 0.1
        };
        (lo - pad, hi + pad)
    }
}

/// Tick positions for a log axis over [lo, hi]: powers of ten where the range spans many
/// decades, 1-2-5 or every mantissa 1…9 where it spans few, and evenly spaced round values where it
/// spans less than a factor of about three — so that every curve has labelled ticks beside it
/// (plotters' own log ticks start at the first power of ten inside the range).
fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    if !(lo > 0.0 && hi > lo && lo.is_finite() && hi.is_finite()) {
        return Vec::new();
    }
    let (k0, k1) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
    let within = |m: &[f64], step: i32| -> Vec<f64> {
        (k0..=k1)
            .filter(|k| (k - k0) % step == 0)
            .flat_map(|k| m.iter().map(move |m| m * 10f64.powi(k)))
            .filter(|v| *v >= lo * (1.0 - 1e-9) && *v <= hi * (1.0 + 1e-9))
            .collect()
    };
    const MAX: usize = 10;
    for m in [
        &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0][..],
        &[1.0, 2.0, 5.0][..],
        &[1.0][..],
    ] {
        let t = within(m, 1);
        if t.len() <= MAX {
            if t.len() >= 3 {
                return t;
            }
            // Too narrow a range for mantissas: round values on a linear step.
            return linear_ticks(lo, hi);
        }
    }
    let step = ((k1 - k0) as usize).div_ceil(MAX) as i32;
    within(&[1.0], step.max(1))
}

/// Evenly spaced round ticks (step 1, 2 or 5 × 10^k) inside [lo, hi], 3 to about 8 of them.
fn linear_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let raw = (hi - lo) / 5.0;
    let p = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * p)
        .find(|s| (hi - lo) / s <= 8.0)
        .unwrap_or(10.0 * p);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).map(|i| i as f64 * step).collect()
}

/// Legend font size, pixels.
const LEGEND_FONT: u32 = 15;

/// The legend box's size in pixels, as plotters lays it out (text block + a 30 px sample column
/// + 10 px margins).
fn legend_px(curves: &[Curve]) -> Result<(u32, u32), String> {
    let font = ("sans-serif", LEGEND_FONT).into_font();
    let style: TextStyle = font.into();
    let mut text = MultiLineText::<_, &str>::new((0, 0), &style);
    for c in curves {
        text.push_line(c.label.as_str());
    }
    let (w, h) = text
        .estimate_dimension()
        .map_err(|e| format!("cannot measure the legend: {e:?}"))?;
    Ok((w as u32 + 30 + 20, h as u32 + 20))
}

/// A data value as a fraction of its axis, 0 at `lo`, 1 at `hi` (log or linear).
fn frac(v: f64, (lo, hi): (f64, f64), log: bool) -> f64 {
    if log {
        (v.ln() - lo.ln()) / (hi.ln() - lo.ln())
    } else {
        (v - lo) / (hi - lo)
    }
}

/// Where a legend of `size` pixels goes in a plotting area of `plot` pixels, and the y range to
/// draw: the first corner (upper right, upper left, lower right, lower left) whose box holds no
/// data — markers and the lines between them, with a marker's radius to spare — or, when every
/// corner holds some, the upper right with the y range raised so that all data lie below the box.
fn plan_legend(
    curves: &[Curve],
    x: (f64, f64),
    logx: bool,
    y: (f64, f64),
    logy: bool,
    plot: (u32, u32),
    size: (u32, u32),
) -> (SeriesLabelPosition, (f64, f64)) {
    // Box extent as fractions of the plot, with the 5 px inset plotters uses and 8 px to spare.
    let (bw, bh) = (
        (size.0 as f64 + 5.0 + 8.0) / plot.0.max(1) as f64,
        (size.1 as f64 + 5.0 + 8.0) / plot.1.max(1) as f64,
    );
    let mut pts: Vec<(f64, f64)> = Vec::new();
    for c in curves {
        let f: Vec<(f64, f64)> = c
            .pts
            .iter()
            .filter(|p| (!logx || p.0 > 0.0) && (!logy || p.1 > 0.0))
            .map(|p| (frac(p.0, x, logx), frac(p.1, y, logy)))
            .collect();
        pts.extend(f.iter().copied());
        if !matches!(c.style, Style::Points(_)) {
            for w in f.windows(2) {
                for k in 1..16 {
                    let t = k as f64 / 16.0;
                    pts.push((
                        w[0].0 + t * (w[1].0 - w[0].0),
                        w[0].1 + t * (w[1].1 - w[0].1),
                    ));
                }
            }
        }
    }
    let inside = |p: &&(f64, f64)| (0.0..=1.0).contains(&p.0) && (0.0..=1.0).contains(&p.1);
    let pts: Vec<(f64, f64)> = pts.iter().filter(inside).copied().collect();
    let corners = [
        (
            SeriesLabelPosition::UpperRight,
            (1.0 - bw, 1.0),
            (1.0 - bh, 1.0),
        ),
        (SeriesLabelPosition::UpperLeft, (0.0, bw), (1.0 - bh, 1.0)),
        (SeriesLabelPosition::LowerRight, (1.0 - bw, 1.0), (0.0, bh)),
        (SeriesLabelPosition::LowerLeft, (0.0, bw), (0.0, bh)),
    ];
    for (pos, (x0, x1), (y0, y1)) in corners {
        if !pts
            .iter()
            .any(|p| p.0 >= x0 && p.0 <= x1 && p.1 >= y0 && p.1 <= y1)
        {
            return (pos, y);
        }
    }
    // Raise the top so the highest datum sits at 1 − bh of the new range.
    let top = pts.iter().map(|p| p.1).fold(0.0, f64::max).max(1e-9);
    let scale = top / (1.0 - bh).max(0.2);
    let y1 = if logy {
        (y.0.ln() + scale * (y.1.ln() - y.0.ln())).exp()
    } else {
        y.0 + scale * (y.1 - y.0)
    };
    (SeriesLabelPosition::UpperRight, (y.0, y1))
}

/// Plotting-area size in pixels of a chart laid out on `area` with these label areas and
/// margin (independent of the ranges).
fn plot_px(
    area: &DrawingArea<BitMapBackend, Shift>,
    margin: u32,
    x_label: u32,
    y_label: u32,
    path: &Path,
) -> Result<(u32, u32), String> {
    let chart = ChartBuilder::on(area)
        .margin(margin)
        .x_label_area_size(x_label)
        .y_label_area_size(y_label)
        .build_cartesian_2d(0f64..1.0, 0f64..1.0)
        .map_err(|e| gerr(e, path))?;
    Ok(chart.plotting_area().dim_in_pixel())
}

macro_rules! draw_curves {
    ($chart:expr, $curves:expr, $path:expr, $pos:expr) => {{
        for c in $curves {
            let color = c.color;
            match c.style {
                Style::Line => {
                    $chart
                        .draw_series(LineSeries::new(
                            c.pts.iter().copied(),
                            color.stroke_width(2),
                        ))
                        .map_err(|e| gerr(e, $path))?
                        .label(c.label.clone())
                        .legend(move |(x, y)| {
                            PathElement::new([(x, y), (x + 20, y)], color.stroke_width(2))
                        });
                }
                Style::Dashed => {
                    $chart
                        .draw_series(DashedLineSeries::new(
                            c.pts.iter().copied(),
                            8,
                            5,
                            color.stroke_width(2),
                        ))
                        .map_err(|e| gerr(e, $path))?
                        .label(c.label.clone())
                        .legend(move |(x, y)| {
                            // Two dashes, as wide as a solid line's sample.
                            EmptyElement::at((x, y))
                                + PathElement::new([(0, 0), (8, 0)], color.stroke_width(2))
                                + PathElement::new([(12, 0), (20, 0)], color.stroke_width(2))
                        });
                }
                Style::Points(k) => {
                    let pts = c.pts.iter().copied();
                    let label = c.label.clone();
                    match k % 4 {
                        0 => {
                            $chart
                                .draw_series(pts.map(move |p| Circle::new(p, 5, color.filled())))
                                .map_err(|e| gerr(e, $path))?
                                .label(label)
                                .legend(move |(x, y)| Circle::new((x + 10, y), 5, color.filled()));
                        }
                        1 => {
                            $chart
                                .draw_series(
                                    pts.map(move |p| TriangleMarker::new(p, 6, color.filled())),
                                )
                                .map_err(|e| gerr(e, $path))?
                                .label(label)
                                .legend(move |(x, y)| {
                                    TriangleMarker::new((x + 10, y), 6, color.filled())
                                });
                        }
                        2 => {
                            $chart
                                .draw_series(
                                    pts.map(move |p| Cross::new(p, 5, color.stroke_width(2))),
                                )
                                .map_err(|e| gerr(e, $path))?
                                .label(label)
                                .legend(move |(x, y)| {
                                    Cross::new((x + 10, y), 5, color.stroke_width(2))
                                });
                        }
                        _ => {
                            $chart
                                .draw_series(
                                    pts.map(move |p| Circle::new(p, 5, color.stroke_width(2))),
                                )
                                .map_err(|e| gerr(e, $path))?
                                .label(label)
                                .legend(move |(x, y)| {
                                    Circle::new((x + 10, y), 5, color.stroke_width(2))
                                });
                        }
                    }
                }
            }
        }
        $chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 15))
            .position($pos)
            .draw()
            .map_err(|e| gerr(e, $path))?;
    }};
}

/// A line/marker figure with optional log axes; `xrange`/`yrange` fix an axis's range (else
/// padded from the data). The legend goes where no data are ([`plan_legend`]).
#[allow(clippy::too_many_arguments)]
fn line_figure(
    path: &Path,
    title: &str,
    xlabel: &str,
    ylabel: &str,
    curves: &[Curve],
    axes: Axes,
    xrange: Option<(f64, f64)>,
    yrange: Option<(f64, f64)>,
) -> Result<(), String> {
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(|e| gerr(e, path))?;
    let area = root
        .margin(8, 0, 0, 0)
        .titled(title, ("sans-serif", 22))
        .map_err(|e| gerr(e, path))?;
    let logx = matches!(axes, Axes::LogLin | Axes::LogLog);
    let logy = matches!(axes, Axes::LinLog | Axes::LogLog);
    let (x0, x1) =
        xrange.unwrap_or_else(|| span(curves.iter().flat_map(|c| c.pts.iter().map(|p| p.0)), logx));
    let y = yrange.unwrap_or_else(|| {
        span(
            curves
                .iter()
                .flat_map(|c| c.pts.iter().filter(|p| p.0 >= x0 && p.0 <= x1).map(|p| p.1)),
            logy,
        )
    });
    let (margin, xl, yl) = (15, 55, 90);
    let plot = plot_px(&area, margin, xl, yl, path)?;
    let (pos, (y0, y1)) = plan_legend(curves, (x0, x1), logx, y, logy, plot, legend_px(curves)?);
    let mut b = ChartBuilder::on(&area);
    b.margin(margin).x_label_area_size(xl).y_label_area_size(yl);
    macro_rules! finish {
        ($chart:expr) => {{
            let mut chart = $chart.map_err(|e| gerr(e, path))?;
            chart
                .configure_mesh()
                .x_desc(xlabel)
                .y_desc(ylabel)
                .axis_desc_style(("sans-serif", 18))
                .label_style(("sans-serif", 14))
                .light_line_style(WHITE.mix(0.0))
                .x_label_formatter(&tick)
                .y_label_formatter(&tick)
                .draw()
                .map_err(|e| gerr(e, path))?;
            draw_curves!(chart, curves, path, pos);
        }};
    }
    match axes {
        Axes::LinLin => finish!(b.build_cartesian_2d(x0..x1, y0..y1)),
        Axes::LinLog => finish!(b.build_cartesian_2d(
            x0..x1,
            (y0..y1).log_scale().with_key_points(log_ticks(y0, y1))
        )),
        Axes::LogLin => finish!(b.build_cartesian_2d(
            (x0..x1).log_scale().with_key_points(log_ticks(x0, x1)),
            y0..y1
        )),
        Axes::LogLog => finish!(b.build_cartesian_2d(
            (x0..x1).log_scale().with_key_points(log_ticks(x0, x1)),
            (y0..y1).log_scale().with_key_points(log_ticks(y0, y1))
        )),
    }
    root.present().map_err(|e| gerr(e, path))
}

/// Heatmap of a map over phase (x) and height (y), with a colour bar.
fn heatmap(path: &Path, title: &str, map: &Map, quantity: &str, y_top: f64) -> Result<(), String> {
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(|e| gerr(e, path))?;
    let (main, bar) = root.split_horizontally(SIZE.0 - 150);
    let (lo, hi) = map.range();
    let (lo, hi) = if lo.is_finite() && hi > lo {
        (lo, hi)
    } else {
        (0.0, 1.0)
    };
    let y0 = map.y_edges[0];
    let mut chart = ChartBuilder::on(&main)
        .caption(title, ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(55)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..TAU, y0..y_top)
        .map_err(|e| gerr(e, path))?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("drive phase φ (rad)")
        .y_desc("height y (cm)")
        .axis_desc_style(("sans-serif", 18))
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| gerr(e, path))?;
    let grey = RGBColor(220, 220, 220);
    let mut cells = Vec::new();
    for p in 0..map.phase_bins() {
        for y in 0..map.y_bins() {
            if map.y_edges[y] >= y_top {
                continue;
            }
            let v = map.get(p, y);
            let c = if v.is_finite() {
                ViridisRGB::get_color_normalized(v, lo, hi)
            } else {
                grey
            };
            cells.push(Rectangle::new(
                [
                    (map.phase_edges[p], map.y_edges[y]),
                    (map.phase_edges[p + 1], map.y_edges[y + 1].min(y_top)),
                ],
                c.filled(),
            ));
        }
    }
    chart.draw_series(cells).map_err(|e| gerr(e, path))?;
    colour_bar(&bar, lo, hi, quantity, path, &|v| {
        ViridisRGB::get_color_normalized(v, lo, hi)
    })?;
    root.present().map_err(|e| gerr(e, path))
}

/// A vertical colour bar from `lo` to `hi` in `area`, labelled with `quantity` (name and unit),
/// each value drawn in `colour(v)`. Drawn in pixels rather than as a chart so that the tick
/// labels sit to the right of the bar at a readable size and the quantity's label beside them,
/// never clipped by the bar.
pub(crate) fn colour_bar(
    area: &DrawingArea<BitMapBackend, Shift>,
    lo: f64,
    hi: f64,
    quantity: &str,
    path: &Path,
    colour: &dyn Fn(f64) -> RGBColor,
) -> Result<(), String> {
    let (w, h) = area.dim_in_pixel();
    let (w, h) = (w as i32, h as i32);
    let (top, bottom) = (50.min(h / 6), (h - 70.min(h / 5)).max(50.min(h / 6) + 10));
    let (x0, x1) = (8, 8 + 26.min(w / 5));
    let n = (bottom - top).max(1);
    let y_of = |v: f64| bottom - ((v - lo) / (hi - lo) * n as f64).round() as i32;
    for k in 0..n {
        let v = lo + (hi - lo) * (k as f64 + 0.5) / n as f64;
        area.draw(&Rectangle::new(
            [(x0, bottom - k - 1), (x1, bottom - k)],
            colour(v).filled(),
        ))
        .map_err(|e| gerr(e, path))?;
    }
    area.draw(&Rectangle::new([(x0, top), (x1, bottom)], BLACK))
        .map_err(|e| gerr(e, path))?;
    let font = ("sans-serif", 15)
        .into_font()
        .color(&BLACK)
        .pos(Pos::new(HPos::Left, VPos::Center));
    for v in linear_ticks(lo, hi) {
        let y = y_of(v);
        area.draw(&PathElement::new([(x1, y), (x1 + 5, y)], BLACK))
            .map_err(|e| gerr(e, path))?;
        area.draw_text(&tick(&v), &font, (x1 + 8, y))
            .map_err(|e| gerr(e, path))?;
    }
    let label = ("sans-serif", 16)
        .into_font()
        .transform(FontTransform::Rotate270)
        .color(&BLACK)
        .pos(Pos::new(HPos::Center, VPos::Center));
    area.draw_text(quantity, &label, (w - 18, (top + bottom) / 2))
        .map_err(|e| gerr(e, path))?;
    Ok(())
}

fn phase_pts(phase: &[f64], v: &[f64]) -> Vec<(f64, f64)> {
    phase.iter().copied().zip(v.iter().copied()).collect()
}

fn theory_pts(f: impl Fn(f64) -> f64) -> Vec<(f64, f64)> {
    (0..=200)
        .map(|k| {
            let p = TAU * k as f64 / 200.0;
            (p, f(p))
        })
        .collect()
}

/// Write the one-run figures (Figs. 2–6), the packing (when `run_file` has snapshots,
/// [`crate::study::movie::packing_figure`]) and `index.html` into `out`.
pub fn plot_run(
    a: &RunAnalysis,
    run_file: Option<&Path>,
    title: &str,
    out: &Path,
) -> Result<Vec<Figure>, String> {
    register_font()?;
    std::fs::create_dir_all(out).map_err(|e| format!("{}: cannot create: {e}", out.display()))?;
    let th = &a.theory;
    let tag = format!("A = {} cm, f = {} Hz", a.amplitude, a.frequency);
    let mut figs = Vec::new();
    let mut add = |file: &str, paper: &'static str, caption: String| {
        figs.push(Figure {
            file: file.into(),
            paper,
            caption,
        })
    };

    let p = out.join("fig2_spectrum.png");
    let fmax = (4.0 * a.frequency).min(*a.spectrum.frequency.last().unwrap_or(&1.0));
    let spec: Vec<(f64, f64)> = a
        .spectrum
        .frequency
        .iter()
        .zip(&a.spectrum.power)
        .skip(1)
        .map(|(f, p)| (*f, *p))
        .filter(|(f, _)| *f <= fmax)
        .collect();
    // The marker spans the whole y axis: the axis is fixed to the spectrum's range.
    let yr = span(spec.iter().map(|p| p.1), true);
    line_figure(
        &p,
        &format!("Fig. 2: power spectrum of y_exp − mean ({tag})"),
        "frequency (Hz)",
        "power spectral density (cm²/Hz)",
        &[
            // The marker first, so the spectrum is drawn over it.
            curve(
                format!("drive frequency {} Hz", a.frequency),
                vec![(a.frequency, yr.0), (a.frequency, yr.1)],
                RGBColor(255, 160, 160),
                Style::Dashed,
            ),
            curve(
                "y_exp spectrum (rectangular window)",
                spec,
                COLORS[0],
                Style::Line,
            ),
        ],
        Axes::LinLog,
        Some((0.0, fmax)),
        Some(yr),
    )?;
    add(
        "fig2_spectrum.png",
        "Fig. 2",
        format!(
            "one-sided PSD; dominant {:.2} Hz; power at f / strongest other peak = {:.3e}",
            a.dominant.0, a.drive_ratio.ratio
        ),
    );

    let p = out.join("fig3a_vy_phase.png");
    line_figure(
        &p,
        &format!("Fig. 3a: V_y over the cycle ({tag})"),
        "drive phase φ (rad)",
        "centre-of-mass velocity V_y (cm/s)",
        &[
            curve(
                "simulation (phase average)",
                phase_pts(&a.v_y_phase.phase, &a.v_y_phase.mean),
                COLORS[0],
                Style::Line,
            ),
            curve(
                "kinetic theory: v_w cos φ",
                theory_pts(|p| th.v_y(p)),
                COLORS[1],
                Style::Dashed,
            ),
        ],
        Axes::LinLin,
        Some((0.0, TAU)),
        None,
    )?;
    let (v, ph) = a.v_y_phase.max();
    add(
        "fig3a_vy_phase.png",
        "Fig. 3a",
        format!(
            "max V_y = {v:.3} cm/s at φ = {ph:.3} rad (theory {:.3} at 0)",
            th.max_v_y
        ),
    );

    let p = out.join("fig3b_po_phase.png");
    line_figure(
        &p,
        &format!("Fig. 3b: bottom pressure over the cycle ({tag})"),
        "drive phase φ (rad)",
        "bottom pressure p_o (dyn/cm)",
        &[
            curve(
                "simulation, interval average",
                phase_pts(&a.p_o_phase.phase, &a.p_o_phase.mean),
                COLORS[0],
                Style::Line,
            ),
            curve(
                "simulation, instantaneous",
                phase_pts(&a.p_o_inst_phase.phase, &a.p_o_inst_phase.mean),
                COLORS[2],
                Style::Line,
            ),
            curve(
                "kinetic theory: (Mg/W)(1 − Γ sin φ)",
                theory_pts(|p| th.p_o(p)),
                COLORS[1],
                Style::Dashed,
            ),
        ],
        Axes::LinLin,
        Some((0.0, TAU)),
        None,
    )?;
    let (pm, pph) = a.p_o_phase.max();
    add(
        "fig3b_po_phase.png",
        "Fig. 3b",
        format!(
            "max p_o = {pm:.1} dyn/cm at φ = {pph:.3} rad (theory {:.1} at 3π/2)",
            th.max_p_o
        ),
    );

    match &a.fields {
        None => {}
        Some(fa) => {
            // Crop the maps above the bed: the top of the highest bin holding particles + a bin.
            let m = &fa.maps;
            let dmax = fa
                .density_mean
                .iter()
                .copied()
                .filter(|v| v.is_finite())
                .fold(0.0, f64::max);
            let last = fa
                .density_mean
                .iter()
                .rposition(|d| *d > 0.01 * dmax)
                .unwrap_or(m.density.y_bins() - 1);
            let y_top = m.density.y_edges[(last + 2).min(m.density.y_bins())];
            for (file, paper, map, q, name) in [
                (
                    "fig4a_vy_map.png",
                    "Fig. 4a",
                    &m.v_y,
                    "v_y (cm/s)",
                    "v_y(y, φ)",
                ),
                (
                    "fig4b_T_map.png",
                    "Fig. 4b",
                    &m.temperature,
                    "T (cm²/s²)",
                    "T(y, φ)",
                ),
                (
                    "fig4c_density_map.png",
                    "Fig. 4c",
                    &m.density,
                    "area fraction ρ",
                    "ρ(y, φ)",
                ),
            ] {
                heatmap(
                    &out.join(file),
                    &format!("{paper}: {name} ({tag})"),
                    map,
                    q,
                    y_top,
                )?;
                let (lo, hi) = map.range();
                add(
                    file,
                    paper,
                    format!(
                        "phase-averaged {name}; range {lo:.3} … {hi:.3} {}",
                        q.split('(').nth(1).unwrap_or(")").trim_end_matches(')')
                    )
                    .trim_end()
                    .to_string(),
                );
            }

            let p = out.join("fig5_phase_of_max.png");
            let mut curves = vec![
                curve(
                    "φ_max of v_y",
                    phase_pts(&fa.v_y.front.y, &fa.v_y.front.phase),
                    COLORS[0],
                    Style::Points(0),
                ),
                curve(
                    "φ_max of T",
                    phase_pts(&fa.temperature.front.y, &fa.temperature.front.phase),
                    COLORS[2],
                    Style::Points(1),
                ),
            ];
            let mut cap = String::new();
            if let Some((lo, hi)) = fa.fit_range {
                for (n, ff, c) in [
                    ("v_y", &fa.v_y, COLORS[3]),
                    ("T", &fa.temperature, COLORS[4]),
                ] {
                    if let Some((speed, err, fit)) = ff.speed {
                        curves.push(curve(
                            format!("fit ({n}): {speed:.1} ± {err:.1} cm/s"),
                            vec![
                                (lo, fit.intercept + fit.slope * lo),
                                (hi, fit.intercept + fit.slope * hi),
                            ],
                            c,
                            Style::Line,
                        ));
                        cap.push_str(&format!("{n}: {speed:.1} ± {err:.1} cm/s; "));
                    }
                }
                cap.push_str(&format!("fit over y ∈ [{lo:.2}, {hi:.2}] cm"));
            }
            curves.push(curve(
                "kinetic theory: block, φ_max(v_y) = 0",
                vec![(fa.v_y.front.y[0], 0.0), (y_top, 0.0)],
                COLORS[1],
                Style::Dashed,
            ));
            line_figure(
                &p,
                &format!("Fig. 5: phase of the maximum ({tag})"),
                "height y (cm)",
                "phase of maximum φ_max (rad, unwrapped)",
                &curves,
                Axes::LinLin,
                Some((m.v_y.y_edges[0], y_top)),
                None,
            )?;
            add(
                "fig5_phase_of_max.png",
                "Fig. 5",
                format!("wave speed {cap}"),
            );

            // Fig. 6: two panels, v_y peak and T peak against y, log scale.
            let p = out.join("fig6_peak_decay.png");
            {
                let root = BitMapBackend::new(&p, (2 * SIZE.0 - 200, SIZE.1)).into_drawing_area();
                root.fill(&WHITE).map_err(|e| gerr(e, &p))?;
                let (left, right) = root.split_horizontally(SIZE.0 - 100);
                let panels = [
                    (
                        &left,
                        "Fig. 6a: peak v_y",
                        &fa.v_y,
                        "peak v_y(y, φ_max(y)) (cm/s)",
                        Some(th.v_w),
                    ),
                    (
                        &right,
                        "Fig. 6b: peak T",
                        &fa.temperature,
                        "peak T(y, φ_max(y)) (cm²/s²)",
                        None,
                    ),
                ];
                for (area, title, ff, ylabel, block) in panels {
                    let mut curves = vec![curve(
                        "simulation",
                        phase_pts(&ff.front.y, &ff.front.peak),
                        COLORS[0],
                        Style::Points(0),
                    )];
                    if let (Some((l, e, fit)), Some((lo, hi))) = (ff.decay, fa.fit_range) {
                        curves.push(curve(
                            format!("exp fit: decay length {l:.2} ± {e:.2} cm"),
                            (0..=20)
                                .map(|k| {
                                    let y = lo + (hi - lo) * k as f64 / 20.0;
                                    (y, (fit.intercept + fit.slope * y).exp())
                                })
                                .collect(),
                            COLORS[3],
                            Style::Line,
                        ));
                    }
                    if let Some(vw) = block {
                        curves.push(curve(
                            "kinetic theory: block, v_w",
                            vec![(m.v_y.y_edges[0], vw), (y_top, vw)],
                            COLORS[1],
                            Style::Dashed,
                        ));
                    } else {
                        curves.push(curve(
                            "time-mean T(y), simulation",
                            phase_pts(&ff.front.y, &fa.temperature_mean),
                            COLORS[2],
                            Style::Line,
                        ));
                        let t0: Vec<(f64, f64)> = (0..=100)
                            .filter_map(|k| {
                                let y = th.inputs.y_o * k as f64 / 100.0;
                                th.t0(y).map(|t| (y, t))
                            })
                            .collect();
                        if !t0.is_empty() {
                            curves.push(curve(
                                "kinetic theory: T0(y), time mean (L97 §3)",
                                t0,
                                COLORS[1],
                                Style::Dashed,
                            ));
                        }
                    }
                    // Range from the simulation's peaks: near-empty top bins (T → 0) would
                    // otherwise stretch the log axis over many decades.
                    let pmax = ff
                        .front
                        .peak
                        .iter()
                        .copied()
                        .filter(|v| v.is_finite())
                        .fold(0.0, f64::max);
                    let ys: Vec<f64> = curves
                        .iter()
                        .flat_map(|c| {
                            c.pts
                                .iter()
                                .filter(|p| p.0 <= y_top && p.1 > 1e-3 * pmax)
                                .map(|p| p.1)
                        })
                        .collect();
                    let y = span(ys.into_iter(), true);
                    let area = area
                        .margin(8, 0, 0, 0)
                        .titled(&format!("{title} ({tag})"), ("sans-serif", 20))
                        .map_err(|e| gerr(e, &p))?;
                    let plot = plot_px(&area, 15, 55, 90, &p)?;
                    let x = (m.v_y.y_edges[0], y_top);
                    let (pos, (y0, y1)) =
                        plan_legend(&curves, x, false, y, true, plot, legend_px(&curves)?);
                    let mut chart = ChartBuilder::on(&area)
                        .margin(15)
                        .x_label_area_size(55)
                        .y_label_area_size(90)
                        .build_cartesian_2d(
                            x.0..x.1,
                            (y0..y1).log_scale().with_key_points(log_ticks(y0, y1)),
                        )
                        .map_err(|e| gerr(e, &p))?;
                    chart
                        .configure_mesh()
                        .x_desc("height y (cm)")
                        .y_desc(ylabel)
                        .axis_desc_style(("sans-serif", 18))
                        .label_style(("sans-serif", 14))
                        .light_line_style(WHITE.mix(0.0))
                        .x_label_formatter(&tick)
                        .y_label_formatter(&tick)
                        .draw()
                        .map_err(|e| gerr(e, &p))?;
                    draw_curves!(chart, &curves, &p, pos);
                }
                root.present().map_err(|e| gerr(e, &p))?;
            }
            let d = |ff: &crate::study::analysis::run::FrontFit| {
                ff.decay
                    .map_or("no fit".into(), |(l, e, _)| format!("{l:.2} ± {e:.2} cm"))
            };
            add(
                "fig6_peak_decay.png",
                "Fig. 6",
                format!(
                    "decay length v_y: {}, T: {}",
                    d(&fa.v_y),
                    d(&fa.temperature)
                ),
            );
        }
    }
    if let Some(flow) = a.fields.as_ref().and_then(|fa| fa.maps.flow.as_ref()) {
        let rolls = a.rolls();
        crate::study::flow_figure::flow_figure(
            &out.join("flow.png"),
            &format!("Mean flow ({tag})"),
            flow,
            rolls,
            a.density,
        )?;
        add(
            "flow.png",
            "flow",
            match rolls {
                Some(r) => format!(
                    "time-mean velocity of the bed (arrows) over its area fraction: v_y {:.3} cm/s \
                     at the walls, {:.3} cm/s in the middle, roll speed {:.3} cm/s",
                    r.walls, r.middle, r.speed
                ),
                None => "time-mean velocity of the bed (arrows) over its area fraction".into(),
            },
        );
    }
    if let Some(b) = &a.intruder {
        let pts = |v: &[f64]| b.cycles.iter().copied().zip(v.iter().copied()).collect();
        line_figure(
            &out.join("intruder.png"),
            &format!("Intruder of radius {} cm ({tag})", b.radius),
            "drive cycles",
            "height above the bottom plate (cm)",
            &[
                curve(
                    "bed surface (90 % of the other disks' tops)",
                    pts(&b.surface),
                    COLORS[1],
                    Style::Line,
                ),
                curve("intruder's centre", pts(&b.height), COLORS[0], Style::Line),
            ],
            Axes::LinLin,
            None,
            None,
        )?;
        add(
            "intruder.png",
            "intruder",
            match b.surfaced {
                Some(c) => {
                    format!("the intruder's height in the bed; at the surface after {c:.0} cycles")
                }
                None => "the intruder's height in the bed; not at the surface yet".into(),
            },
        );
    }
    if !a.species.is_empty() {
        // Means over an even number of cycles (a bed that period-doubles alternates from one
        // cycle to the next), about 50 points in all.
        let cycles = a.species[0].per_cycle.len();
        let window = (cycles / 50).max(2).next_multiple_of(2).min(cycles).max(1);
        let curves: Vec<_> = a
            .species
            .iter()
            .enumerate()
            .map(|(k, h)| {
                let pts = h
                    .per_cycle
                    .chunks_exact(window)
                    .enumerate()
                    .map(|(b, y)| {
                        let mid = (b as f64 + 0.5) * y.len() as f64;
                        (mid, y.iter().sum::<f64>() / y.len() as f64)
                    })
                    .collect();
                curve(h.name.as_str(), pts, COLORS[k % COLORS.len()], Style::Line)
            })
            .collect();
        line_figure(
            &out.join("species.png"),
            &format!("Height of each species ({tag}), means over {window} cycles"),
            "measured drive cycles",
            "centre of mass above the bottom plate (cm)",
            &curves,
            Axes::LinLin,
            None,
            None,
        )?;
        add(
            "species.png",
            "species",
            format!(
                "each species' centre-of-mass height above the plate, means over {window} \
                 cycles: segregation shows as the curves parting"
            ),
        );
    }
    if let Some(c) = &a.compaction {
        let measured = c
            .taps
            .iter()
            .map(|n| 1.0 + n)
            .zip(c.phi.iter().copied())
            .collect();
        let mut curves = vec![curve(
            "packing fraction at rest, A/(2 W y_cm)",
            measured,
            COLORS[0],
            Style::Points(0),
        )];
        let fitted = c.fit.inspect(|l| {
            let last = c.taps[c.taps.len() - 1];
            let pts = (0..=200)
                .map(|k| (1.0 + last).powf(k as f64 / 200.0))
                .map(|x| (x, l.at(x - 1.0)))
                .collect();
            curves.push(curve(
                format!(
                    "phi_f - dphi/(1 + B ln(1 + n/tau)): phi_f {:.4}, dphi {:.4}, B {:.3}, tau {:.3}",
                    l.phi_f, l.delta, l.b, l.tau
                ),
                pts,
                COLORS[1],
                Style::Line,
            ));
        });
        line_figure(
            &out.join("compaction.png"),
            &format!("Compaction under taps ({tag})"),
            "1 + taps n",
            "packing fraction",
            &curves,
            Axes::LogLin,
            None,
            None,
        )?;
        add(
            "compaction.png",
            "compaction",
            match fitted {
                Some(l) => format!(
                    "packing fraction between taps with the logarithmic law of Knight et al. \
                     (1995): phi_f {:.4}, dphi {:.4}, B {:.3}, tau {:.3} taps; d phi / d ln(1 + n) {:.4}",
                    l.phi_f, l.delta, l.b, l.tau, c.log_slope
                ),
                None => format!(
                    "packing fraction between taps; d phi / d ln(1 + n) {:.4}",
                    c.log_slope
                ),
            },
        );
    }
    if let Some(fig) = run_file
        .map(|f| crate::study::movie::packing_figure(f, out))
        .transpose()?
        .flatten()
    {
        figs.push(fig);
    }
    write_index(
        out,
        title,
        &figs,
        &a.table(),
        &if a.fields.is_none() {
            "The file has no fields (run incomplete): Figs. 4–6 are not drawn.".to_string()
        } else {
            String::new()
        },
        &a.config,
    )?;
    Ok(figs)
}

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// Write `out/index.html`: the figures with captions, a preformatted block of key numbers and,
/// when `config` is not empty, the run's whole configuration (TOML).
pub fn write_index(
    out: &Path,
    title: &str,
    figs: &[Figure],
    numbers: &str,
    note: &str,
    config: &str,
) -> Result<(), String> {
    let mut h = String::new();
    h.push_str("<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>");
    h.push_str(&html_escape(title));
    h.push_str("</title></head>\n<body style=\"font-family: sans-serif\">\n<h1>");
    h.push_str(&html_escape(title));
    h.push_str("</h1>\n");
    if !note.is_empty() {
        h.push_str(&format!("<p><b>{}</b></p>\n", html_escape(note)));
    }
    h.push_str("<h2>Key numbers (CGS)</h2>\n<pre>");
    h.push_str(&html_escape(numbers));
    h.push_str("</pre>\n<h2>Figures</h2>\n<table border=\"1\" cellpadding=\"4\">\n<tr><th>file</th><th>paper</th><th>caption</th></tr>\n");
    for f in figs {
        h.push_str(&format!(
            "<tr><td><a href=\"{0}\">{0}</a></td><td>{1}</td><td>{2}</td></tr>\n",
            html_escape(&f.file),
            f.paper,
            html_escape(&f.caption)
        ));
    }
    h.push_str("</table>\n");
    for f in figs {
        h.push_str(&format!(
            "<h3>{} — {}</h3>\n<p>{}</p>\n<img src=\"{}\" style=\"max-width: 100%\">\n",
            f.paper,
            html_escape(&f.file),
            html_escape(&f.caption),
            html_escape(&f.file)
        ));
    }
    if !config.is_empty() {
        h.push_str("<h2>Configuration (every key, defaults included)</h2>\n<pre>");
        h.push_str(&html_escape(config));
        h.push_str("</pre>\n");
    }
    h.push_str("</body></html>\n");
    let p = out.join("index.html");
    std::fs::write(&p, h).map_err(|e| format!("{}: cannot write: {e}", p.display()))
}

/// One run's point in the scaling figure (Fig. 1).
#[derive(Debug, Clone, PartialEq)]
pub struct SweepPoint {
    /// The file.
    pub path: PathBuf,
    /// Drive amplitude A, cm.
    pub amplitude: f64,
    /// Drive frequency f, Hz.
    pub frequency: f64,
    /// Seed of the packing.
    pub seed: u64,
    /// δy_exp, cm.
    pub dy_exp: f64,
    /// δτ, cm²/s².
    pub dtau: f64,
    /// δV_y, cm/s.
    pub dv_y: f64,
    /// δp_o (interval-averaged), dyn/cm.
    pub dp_o: f64,
    /// Total mass M, g.
    pub total_mass: f64,
    /// Width W, cm.
    pub width: f64,
}

impl SweepPoint {
    /// x = Af, cm/s.
    pub fn af(&self) -> f64 {
        self.amplitude * self.frequency
    }
}

/// The `.h5` files of `dir` (sorted) read as sweep points, and a message for each file left out
/// (not HDF5, not grainbox, or complete = false). Non-`.h5` files are ignored silently.
pub fn sweep_points(dir: &Path) -> Result<(Vec<SweepPoint>, Vec<String>), String> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| format!("{}: cannot read directory: {e}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && p.extension().is_some_and(|e| e == "h5"))
        // A sweep's own summary.h5 sits beside its runs: not a run, and not worth a warning.
        .filter(|p| !crate::io::tables::is_tables_file(p))
        .collect();
    files.sort();
    let (mut pts, mut skipped) = (Vec::new(), Vec::new());
    for p in files {
        match RunFile::open(&p) {
            Err(e) => skipped.push(format!("skipped {e}")),
            Ok(r) if !r.complete => skipped.push(format!(
                "skipped {}: complete = false (run did not finish)",
                p.display()
            )),
            Ok(r) => {
                let g = |k: &str| r.summary.get(k).copied().unwrap_or(f64::NAN);
                pts.push(SweepPoint {
                    amplitude: r.scene.drive.amplitude,
                    frequency: r.scene.drive.frequency,
                    seed: r.scene.run.seed,
                    dy_exp: g("y_exp_std"),
                    dtau: g("tau_std"),
                    dv_y: g("v_y_std"),
                    dp_o: g("p_o_std"),
                    total_mass: g("total_mass"),
                    width: r.scene.geometry.width,
                    path: p,
                });
            }
        }
    }
    Ok((pts, skipped))
}

/// Write Fig. 1a–d (fluctuations against x = Af, one marker and colour per frequency) and an
/// `index.html` into `out`.
pub fn plot_sweep(points: &[SweepPoint], title: &str, out: &Path) -> Result<Vec<Figure>, String> {
    register_font()?;
    std::fs::create_dir_all(out).map_err(|e| format!("{}: cannot create: {e}", out.display()))?;
    let mut by_f: BTreeMap<u64, Vec<&SweepPoint>> = BTreeMap::new();
    for p in points {
        by_f.entry(p.frequency.to_bits()).or_default().push(p);
    }
    let (x0, x1) = span(points.iter().map(|p| p.af()), true);
    let xs: Vec<f64> = (0..=20)
        .map(|k| x0 * (x1 / x0).powf(k as f64 / 20.0))
        .collect();
    let mut figs = Vec::new();
    type Get = fn(&SweepPoint) -> f64;
    let specs: [(&str, &'static str, &str, &str, Get); 4] = [
        (
            "fig1a_dy_exp.png",
            "Fig. 1a",
            "δy_exp",
            "fluctuation of expansion δy_exp (cm)",
            |p| p.dy_exp,
        ),
        (
            "fig1b_dtau.png",
            "Fig. 1b",
            "δτ",
            "fluctuation of temperature δτ (cm²/s²)",
            |p| p.dtau,
        ),
        (
            "fig1c_dV_y.png",
            "Fig. 1c",
            "δV_y",
            "fluctuation of c.o.m. velocity δV_y (cm/s)",
            |p| p.dv_y,
        ),
        (
            "fig1d_dp_o.png",
            "Fig. 1d",
            "δp_o",
            "fluctuation of bottom pressure δp_o (dyn/cm)",
            |p| p.dp_o,
        ),
    ];
    for (k, (file, paper, name, ylabel, get)) in specs.into_iter().enumerate() {
        let mut curves = Vec::new();
        for (i, (fb, pts)) in by_f.iter().enumerate() {
            let f = f64::from_bits(*fb);
            let color = COLORS[i % COLORS.len()];
            curves.push(curve(
                format!("f = {f} Hz ({} runs)", pts.len()),
                pts.iter().map(|p| (p.af(), get(p))).collect(),
                color,
                Style::Points(i),
            ));
            if k == 3 {
                // Single block: δp_o = M A ω²/(√2 W) = M (2π)² f · Af/(√2 W): ∝ A f², one line per f.
                let m = pts.iter().map(|p| p.total_mass / p.width).sum::<f64>() / pts.len() as f64;
                curves.push(curve(
                    format!("theory f = {f} Hz: M(2π)²f·Af/(√2W)"),
                    xs.iter()
                        .map(|&x| (x, m * TAU * TAU * f * x / SQRT_2))
                        .collect(),
                    color,
                    Style::Dashed,
                ));
            }
        }
        if k == 2 {
            curves.push(curve(
                "theory: δV_y = 2π·Af/√2",
                xs.iter().map(|&x| (x, TAU * x / SQRT_2)).collect(),
                RGBColor(0, 0, 0),
                Style::Dashed,
            ));
        }
        line_figure(
            &out.join(file),
            &format!("{paper}: {name} against Af ({} runs)", points.len()),
            "x = A f (cm/s)",
            ylabel,
            &curves,
            Axes::LogLog,
            Some((x0, x1)),
            None,
        )?;
        figs.push(Figure {
            file: file.into(),
            paper,
            caption: format!("{name} against Af, one marker/colour per frequency"),
        });
    }
    let mut numbers = format!(
        "{:<40} {:>8} {:>8} {:>5} {:>12} {:>14} {:>12} {:>14}\n",
        "file",
        "A (cm)",
        "f (Hz)",
        "seed",
        "dy_exp (cm)",
        "dtau (cm²/s²)",
        "dV_y (cm/s)",
        "dp_o (dyn/cm)"
    );
    for p in points {
        numbers.push_str(&format!(
            "{:<40} {:>8} {:>8} {:>5} {:>12.5e} {:>14.5e} {:>12.5e} {:>14.5e}\n",
            p.path
                .file_name()
                .map(|s| s.to_string_lossy().to_string())
                .unwrap_or_default(),
            p.amplitude,
            p.frequency,
            p.seed,
            p.dy_exp,
            p.dtau,
            p.dv_y,
            p.dp_o
        ));
    }
    write_index(out, title, &figs, &numbers, "", "")?;
    Ok(figs)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn labelled_below(t: &[f64], v: f64) -> bool {
        t.iter().any(|x| *x <= v)
    }

    #[test]
    fn log_ticks_label_every_curve() {
        // Fig. 6b's case: a curve over 2–8 must have ticks below 10.
        let t = log_ticks(1.5, 12.0);
        assert!(labelled_below(&t, 3.0), "{t:?}");
        assert!(t.len() >= 3 && t.len() <= 10, "{t:?}");
        // Fig. 1d's case: all points 250–400, no power of ten inside.
        let t = log_ticks(250.0, 400.0);
        assert!(t.len() >= 3, "{t:?}");
        assert!(t.iter().all(|v| (250.0..=400.0).contains(v)), "{t:?}");
        // Many decades: powers of ten only, at most ten labels.
        let t = log_ticks(1e-13, 1e-5);
        assert!(t.len() <= 10 && t.len() >= 3, "{t:?}");
        for v in &t {
            let m = v / 10f64.powf(v.log10().floor());
            assert!((m - 1.0).abs() < 1e-9 || (m - 10.0).abs() < 1e-9, "{v}");
        }
        // Every tick is inside its range.
        for (lo, hi) in [(0.3, 0.9), (2.0, 8.0), (1e-3, 1e4), (37.0, 41.0)] {
            let t = log_ticks(lo, hi);
            assert!(t.len() >= 3, "{lo}..{hi}: {t:?}");
            assert!(t.iter().all(|v| *v >= lo * 0.999 && *v <= hi * 1.001));
        }
    }

    #[test]
    fn linear_ticks_are_round_and_inside() {
        let t = linear_ticks(0.0, 0.907);
        assert_eq!(t.first(), Some(&0.0));
        assert!(t.len() >= 3 && t.len() <= 9, "{t:?}");
        assert!(t.iter().all(|v| *v <= 0.907));
    }

    /// Does the legend box at `pos` (size in fractions) hold any of `pts`?
    fn covered(pos: &SeriesLabelPosition, pts: &[(f64, f64)], bw: f64, bh: f64) -> bool {
        let (x0, x1, y0, y1) = match pos {
            SeriesLabelPosition::UpperRight => (1.0 - bw, 1.0, 1.0 - bh, 1.0),
            SeriesLabelPosition::UpperLeft => (0.0, bw, 1.0 - bh, 1.0),
            SeriesLabelPosition::LowerRight => (1.0 - bw, 1.0, 0.0, bh),
            SeriesLabelPosition::LowerLeft => (0.0, bw, 0.0, bh),
            _ => unreachable!(),
        };
        pts.iter()
            .any(|p| p.0 >= x0 && p.0 <= x1 && p.1 >= y0 && p.1 <= y1)
    }

    #[test]
    fn legends_go_where_no_data_are() {
        let plot = (780, 480);
        let size = (300, 80);
        let (bw, bh) = (300.0 / 780.0, 80.0 / 480.0);
        // A rising line fills the upper right and lower left: the legend goes upper left.
        let rising = curve(
            "a",
            (0..=50).map(|k| (k as f64, k as f64)).collect(),
            COLORS[0],
            Style::Line,
        );
        let (pos, y) = plan_legend(
            std::slice::from_ref(&rising),
            (0.0, 50.0),
            false,
            (0.0, 50.0),
            false,
            plot,
            size,
        );
        assert_eq!(y, (0.0, 50.0));
        let f: Vec<(f64, f64)> = rising
            .pts
            .iter()
            .map(|p| (p.0 / 50.0, p.1 / 50.0))
            .collect();
        assert!(!covered(&pos, &f, bw, bh), "{pos:?}");
        // Fig. 3b's case: a curve through every corner: the y range is raised so that no datum
        // lies under the legend.
        let full = curve(
            "b",
            (0..=100)
                .map(|k| {
                    let x = k as f64 / 100.0 * TAU;
                    (x, x.cos())
                })
                .chain((0..=100).map(|k| {
                    let x = k as f64 / 100.0 * TAU;
                    (x, -x.cos())
                }))
                .collect(),
            COLORS[0],
            Style::Points(0),
        );
        let (pos, (y0, y1)) = plan_legend(
            std::slice::from_ref(&full),
            (0.0, TAU),
            false,
            (-1.0, 1.0),
            false,
            plot,
            size,
        );
        assert_eq!(y0, -1.0);
        assert!(y1 > 1.0);
        let f: Vec<(f64, f64)> = full
            .pts
            .iter()
            .map(|p| (p.0 / TAU, (p.1 - y0) / (y1 - y0)))
            .collect();
        assert!(!covered(&pos, &f, bw, bh), "{pos:?} y1 = {y1}");
        // The same on a log axis.
        let logc = curve(
            "c",
            (0..=40)
                .map(|k| (k as f64, 10f64.powf(((k % 2) as f64) * 3.0)))
                .collect(),
            COLORS[0],
            Style::Points(0),
        );
        let (pos, (y0, y1)) = plan_legend(
            std::slice::from_ref(&logc),
            (0.0, 40.0),
            false,
            (1.0, 1000.0),
            true,
            plot,
            size,
        );
        assert!(y1 > 1000.0 && y0 == 1.0);
        let f: Vec<(f64, f64)> = logc
            .pts
            .iter()
            .map(|p| (p.0 / 40.0, frac(p.1, (y0, y1), true)))
            .collect();
        assert!(!covered(&pos, &f, bw, bh));
    }
}
