//! The frame every figure shares: the SVG file, the title, the chart on the left and the legend
//! panel on its right, and the chart's axes and tick labels.

use std::path::Path;

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::error::ReportError;
use crate::geom::{nice_step, tick_count};
use crate::style::*;

pub(super) const TITLE_H: u32 = 44;
const MARGIN: u32 = 8;
const MARGIN_RIGHT: u32 = 18;
const X_LABEL_AREA: u32 = 52;
const Y_LABEL_AREA: u32 = 66;

pub(super) type Chart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Draws into an SVG string with `draw`, then writes it to `path` (creating its directory).
pub(super) fn render(path: &Path, size: (u32, u32), draw: impl FnOnce(&Area<'_>) -> Drawn) -> Result<(), ReportError> {
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, size).into_drawing_area();
        draw(&root)
            .and_then(|()| root.present().map_err(Into::into))
            .map_err(|e| ReportError::Draw { path: path.to_path_buf(), message: e.to_string() })?;
    }
    crate::files::write(path, buf)
}

/// Draws the figure's white ground and `title`, builds the chart (`chart` px, spanning `x` × `y`)
/// on the left and hands it to `body` with the legend area on its right.
pub(super) fn draw_frame<'b>(
    root: &Area<'b>,
    title: &str,
    width: u32,
    chart: (u32, u32),
    (x, y): ((f64, f64), (f64, f64)),
    body: impl FnOnce(&mut Chart<'_, 'b>, &Area<'b>) -> Drawn,
) -> Drawn {
    root.fill(&WHITE)?;
    draw_title(root, title, width)?;
    let (chart_area, legend_area) = layout(root, chart);
    let mut chart = build_chart(&chart_area, x, y)?;
    body(&mut chart, &legend_area)
}

/// A tick label with the decimals the step needs (one spare, trailing zeros dropped).
pub(super) fn tick_label(v: f64, step: f64) -> String {
    let decimals = if step >= 1.0 || !step.is_finite() || step <= 0.0 {
        0
    } else {
        ((-step.log10().floor()) as usize + 1).min(12)
    };
    let mut s = format!("{:.*}", decimals, v);
    if s.contains('.') {
        s = s.trim_end_matches('0').trim_end_matches('.').to_string();
    }
    if s == "-0" {
        s = "0".to_string();
    }
    s
}

/// Tick count and step for plotters' mesh on `[lo, hi]` (up to ~`max` ticks).
pub(super) fn ticks(lo: f64, hi: f64, max: usize) -> (usize, f64) {
    let step = nice_step(hi - lo, max);
    (tick_count(lo, hi, step), step)
}

/// Builds the chart in `area` with the shared margins.
fn build_chart<'a, 'b>(area: &'a Area<'b>, x: (f64, f64), y: (f64, f64)) -> Drawn<Chart<'a, 'b>> {
    Ok(ChartBuilder::on(area)
        .margin_top(MARGIN)
        .margin_left(MARGIN)
        .margin_bottom(MARGIN)
        .margin_right(MARGIN_RIGHT)
        .x_label_area_size(X_LABEL_AREA)
        .y_label_area_size(Y_LABEL_AREA)
        .build_cartesian_2d(x.0..x.1, y.0..y.1)?)
}

/// The chart area size for a plot of `plot` px.
pub(super) fn chart_size(plot: (u32, u32)) -> (u32, u32) {
    (plot.0 + 2 * MARGIN + MARGIN_RIGHT - MARGIN + Y_LABEL_AREA, plot.1 + 2 * MARGIN + X_LABEL_AREA)
}

/// Splits the figure into the chart area (exactly `chart` px) and the legend area on its right.
fn layout<'b>(root: &Area<'b>, chart: (u32, u32)) -> (Area<'b>, Area<'b>) {
    let (_, body) = root.split_vertically(TITLE_H);
    let (left, legend) = body.split_horizontally(chart.0);
    let (chart_area, _) = left.split_vertically(chart.1);
    (chart_area, legend)
}

pub(super) fn figure_size(chart: (u32, u32), legend: (u32, u32)) -> (u32, u32) {
    (chart.0 + legend.0 + 12, TITLE_H + chart.1.max(legend.1 + 8))
}

pub(super) fn draw_mesh(
    chart: &mut Chart<'_, '_>,
    x_desc: &str,
    y_desc: &str,
    ticks: ((usize, f64), (usize, f64)),
) -> Drawn {
    let ((nx, sx), (ny, sy)) = ticks;
    let fx = move |v: &f64| tick_label(*v, sx);
    let fy = move |v: &f64| tick_label(*v, sy);
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(x_desc)
        .y_desc(y_desc)
        .axis_desc_style(text(AXIS_DESC_SIZE, &INK))
        .label_style(text(TICK_SIZE, &INK))
        .bold_line_style(GRID.stroke_width(1))
        .light_line_style(GRID_LIGHT.stroke_width(1))
        .axis_style(MUTED.stroke_width(1))
        .max_light_lines(1);
    mesh.x_labels(nx).y_labels(ny).x_label_formatter(&fx).y_label_formatter(&fy);
    mesh.draw()?;
    Ok(())
}
