//! The time-mean flow between sidewalls as a figure: one arrow per cell of the x–y grid
//! (`/fields/flow_*`, docs/physics.md §20) over the cell's mean area fraction in grey.

use std::path::Path;

use plotters::prelude::*;

use crate::io::runfile::FlowMaps;
use crate::study::analysis::flow::Rolls;
use crate::study::figures::{colour_bar, register_font, SIZE};

/// Cells holding less than this fraction of the fullest cell's mass get no arrow: their mean
/// velocity rests on a few passing disks.
const SPARSE: f64 = 0.2;

/// Draw `flow` to `path` (PNG): arrows scaled so that the 90th percentile of the cells' speeds
/// spans 0.8 of a cell (none longer than a cell; the scale is in the title),
/// the grey level the mean area fraction (disk mass / (ρ × cell area)), the title `title` with
/// the roll speed when known. `density` is the disks' areal density, g/cm².
pub fn flow_figure(
    path: &Path,
    title: &str,
    flow: &FlowMaps,
    rolls: Option<Rolls>,
    density: f64,
) -> Result<(), String> {
    register_font()?;
    let err = |e: &dyn std::fmt::Display| format!("{}: cannot draw: {e}", path.display());
    let (nx, ny) = (flow.x_edges.len() - 1, flow.y_edges.len() - 1);
    let full = flow.mass.iter().copied().fold(0.0, f64::max);
    // The bed's part of the grid: up to the highest row with a populated cell, and one more.
    let top_row = (0..ny)
        .rev()
        .find(|&r| (0..nx).any(|c| flow.mass[r * nx + c] > SPARSE * full))
        .map_or(ny, |r| (r + 2).min(ny));
    let (x0, x1) = (flow.x_edges[0], flow.x_edges[nx]);
    let (y0, y1) = (flow.y_edges[0], flow.y_edges[top_row]);
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let (main, bar) = root.split_horizontally(SIZE.0 - 150);
    let shown = |k: usize| flow.mass[k] > SPARSE * full && flow.v_x[k].is_finite();
    // The scale from the 90th percentile of the cells' speeds, so that a few fast cells at the
    // bed's dilute top do not shrink the rolls to dots; longer arrows are cut to one cell.
    let mut speeds: Vec<f64> = (0..nx * top_row)
        .filter(|&k| shown(k))
        .map(|k| flow.v_x[k].hypot(flow.v_y[k]))
        .collect();
    speeds.sort_by(f64::total_cmp);
    let v90 = speeds
        .get((speeds.len() * 9 / 10).min(speeds.len().saturating_sub(1)))
        .copied()
        .unwrap_or(0.0);
    let (dx, dy) = ((x1 - x0) / nx as f64, flow.y_edges[1] - flow.y_edges[0]);
    let cell = dx.min(dy);
    let scale = if v90 > 0.0 { 0.8 * cell / v90 } else { 0.0 };
    let per_cell = if scale > 0.0 {
        format!(", arrow of 1 cell = {:.2} cm/s", cell / scale)
    } else {
        String::new()
    };
    let caption = match rolls {
        Some(r) => format!("{title}: rolls {:.2} cm/s{per_cell}", r.speed),
        None => format!("{title}{per_cell}"),
    };
    let mut chart = ChartBuilder::on(&main)
        .caption(&caption, ("sans-serif", 19))
        .margin(15)
        .x_label_area_size(55)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("x (cm, sidewalls at the edges)")
        .y_desc("height y (cm)")
        .axis_desc_style(("sans-serif", 18))
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| err(&e))?;
    let cell_area = (x1 - x0) / nx as f64 * (flow.y_edges[1] - flow.y_edges[0]);
    let fraction = |m: f64| (m / (density * cell_area)).clamp(0.0, 1.0);
    let grey = |f: f64| {
        let g = (255.0 - 150.0 * f).round() as u8;
        RGBColor(g, g, g)
    };
    let mut cells = Vec::new();
    for r in 0..top_row {
        for c in 0..nx {
            cells.push(Rectangle::new(
                [
                    (flow.x_edges[c], flow.y_edges[r]),
                    (flow.x_edges[c + 1], flow.y_edges[r + 1]),
                ],
                grey(fraction(flow.mass[r * nx + c])).filled(),
            ));
        }
    }
    chart.draw_series(cells).map_err(|e| err(&e))?;
    let blue = RGBColor(31, 90, 180);
    for r in 0..top_row {
        for c in 0..nx {
            let k = r * nx + c;
            if !shown(k) {
                continue;
            }
            let (cx, cy) = (
                0.5 * (flow.x_edges[c] + flow.x_edges[c + 1]),
                0.5 * (flow.y_edges[r] + flow.y_edges[r + 1]),
            );
            let (mut u, mut v) = (flow.v_x[k] * scale, flow.v_y[k] * scale);
            let len = u.hypot(v);
            if len > cell {
                (u, v) = (u * cell / len, v * cell / len);
            }
            let (tx, ty) = (cx + 0.5 * u, cy + 0.5 * v);
            let (bx, by) = (cx - 0.5 * u, cy - 0.5 * v);
            // The head: two strokes at ±150° from the shaft, a third of its length.
            let head = |turn: f64| {
                let (s, co) = turn.sin_cos();
                let (hx, hy) = (-(u * co - v * s) / 3.0, -(u * s + v * co) / 3.0);
                PathElement::new(vec![(tx, ty), (tx + hx, ty + hy)], blue.stroke_width(2))
            };
            chart
                .draw_series([
                    PathElement::new(vec![(bx, by), (tx, ty)], blue.stroke_width(2)),
                    head(0.5),
                    head(-0.5),
                ])
                .map_err(|e| err(&e))?;
        }
    }
    colour_bar(&bar, 0.0, 1.0, "area fraction (1)", path, &|f| grey(f))?;
    root.present().map_err(|e| err(&e))
}
