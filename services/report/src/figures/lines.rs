//! The line charts: distance to the pedestrians over time (the paper's Figs. 6 and 8) and a
//! generic curve with a moving average for long series (the reward curve, Fig. 4).

use std::path::Path;

use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};
use socialstar_sim::eval::Trajectory;

use super::axes::{chart_size, draw_frame, draw_mesh, figure_size, render, ticks};
use super::{finite, DISCOMFORT_DISTANCE};
use crate::error::ReportError;
use crate::geom::{moving_average, padded_range, P};
use crate::style::*;

/// Plot size of line charts (px).
const LINE_PLOT: (u32, u32) = (660, 380);
/// Series longer than this get a moving average.
const SMOOTH_FROM: usize = 30;

struct Line {
    pts: Vec<P>,
    color: RGBColor,
    alpha: f64,
    width: u32,
}

struct LineChart<'a> {
    x_label: &'a str,
    y_label: &'a str,
    lines: Vec<Line>,
    /// A dashed horizontal line at this value, with a light band below it.
    threshold: Option<(f64, RGBColor)>,
    legend: Vec<LegendEntry>,
    /// Written in the middle of the plot when there is nothing to draw.
    empty_note: &'a str,
}

impl LineChart<'_> {
    fn ranges(&self) -> ((f64, f64), (f64, f64)) {
        let xs = self.lines.iter().flat_map(|l| l.pts.iter().map(|p| p.0));
        let x = padded_range(xs, 0.0);
        let ys = self.lines.iter().flat_map(|l| l.pts.iter().map(|p| p.1));
        let extra = self.threshold.map(|(v, _)| [v, 0.0]);
        let y = padded_range(ys.chain(extra.into_iter().flatten()), 0.05);
        (x, y)
    }

    fn write(&self, path: &Path, title: &str) -> Result<(), ReportError> {
        let chart_px = chart_size(LINE_PLOT);
        let size = figure_size(chart_px, legend_size(&self.legend));
        render(path, size, |root| {
            let (x, y) = self.ranges();
            draw_frame(root, title, size.0, chart_px, (x, y), |chart, legend_area| {
                if let Some((v, c)) = self.threshold {
                    chart.draw_series(std::iter::once(Rectangle::new(
                        [(x.0, y.0), (x.1, v.min(y.1))],
                        c.mix(0.08).filled(),
                    )))?;
                }
                draw_mesh(chart, self.x_label, self.y_label, (ticks(x.0, x.1, 10), ticks(y.0, y.1, 8)))?;
                if let Some((v, c)) = self.threshold {
                    chart.draw_series(std::iter::once(DashedPathElement::new(
                        vec![(x.0, v), (x.1, v)],
                        8,
                        5,
                        c.stroke_width(2),
                    )))?;
                }
                let mut any = false;
                for l in &self.lines {
                    let pts: Vec<P> = l.pts.iter().copied().filter(|&p| finite(p)).collect();
                    match pts.len() {
                        0 => {}
                        1 => {
                            any = true;
                            chart.draw_series(std::iter::once(Circle::new(
                                pts[0],
                                3,
                                l.color.mix(l.alpha).filled(),
                            )))?;
                        }
                        _ => {
                            any = true;
                            chart.draw_series(std::iter::once(PathElement::new(
                                pts,
                                l.color.mix(l.alpha).stroke_width(l.width),
                            )))?;
                        }
                    }
                }
                if !any {
                    let (cx, cy) = chart.backend_coord(&((x.0 + x.1) / 2.0, (y.0 + y.1) / 2.0));
                    let s = text_at(LEGEND_SIZE, &MUTED, HPos::Center, VPos::Center);
                    root.draw(&Text::new(self.empty_note.to_string(), (cx, cy), s))?;
                }
                draw_legend(legend_area, &self.legend, 4)
            })
        })
    }
}

/// Writes robot-to-pedestrian edge distance over time to `path` (SVG), as in the paper's Figs. 6
/// and 8: one line per pedestrian for a single run, or the minimum over pedestrians per run for
/// several runs, with the discomfort distance ([`DISCOMFORT_DISTANCE`]) dashed.
pub fn distances_svg(path: &Path, title: &str, runs: &[(String, &Trajectory)]) -> Result<(), ReportError> {
    let mut lines = Vec::new();
    let mut legend = Vec::new();
    if let [(label, t)] = runs {
        let n = t.frames.iter().map(|f| f.distances.len()).max().unwrap_or(0);
        for j in 0..n {
            let pts = t.frames.iter().filter_map(|f| f.distances.get(j).map(|d| (f.time, *d))).collect();
            let color = series_color(j);
            lines.push(Line { pts, color, alpha: 1.0, width: 2 });
            legend.push(LegendEntry::new(Swatch::Line(color, 2), format!("pedestrian {}", j + 1)));
        }
        if !label.is_empty() {
            legend.insert(0, LegendEntry::note(label.clone()));
        }
    } else {
        for (i, (label, t)) in runs.iter().enumerate() {
            let pts = t
                .frames
                .iter()
                .filter_map(|f| {
                    let d = f.distances.iter().copied().filter(|d| d.is_finite()).fold(f64::INFINITY, f64::min);
                    d.is_finite().then_some((f.time, d))
                })
                .collect();
            let color = run_color(i);
            lines.push(Line { pts, color, alpha: 1.0, width: 2 });
            legend.push(LegendEntry::new(Swatch::Line(color, 2), label.clone()));
        }
        if !runs.is_empty() {
            legend.push(LegendEntry::note("distance to the nearest pedestrian"));
        }
    }
    legend.push(LegendEntry::new(
        Swatch::Dashed(DISCOMFORT),
        format!("discomfort distance {} m", fmt_num(DISCOMFORT_DISTANCE)),
    ));
    legend.push(LegendEntry::new(Swatch::Band(DISCOMFORT), "closer: discomfort (below 0: contact)"));
    LineChart {
        x_label: "time (s)",
        y_label: "distance to pedestrians (m)",
        lines,
        threshold: Some((DISCOMFORT_DISTANCE, DISCOMFORT)),
        legend,
        empty_note: "no pedestrians",
    }
    .write(path, title)
}

/// Writes a line chart of `series` (label, points) to `path` (SVG); a series longer than 30
/// points is drawn faded with a centred moving average over ~5 % of its points on top.
pub fn curve_svg(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[(String, Vec<(f64, f64)>)],
) -> Result<(), ReportError> {
    let mut lines = Vec::new();
    let mut legend = Vec::new();
    let mut windows = Vec::new();
    for (i, (label, pts)) in series.iter().enumerate() {
        let pts: Vec<P> = pts.iter().copied().filter(|&p| finite(p)).collect();
        let color = series_color(i);
        if pts.len() > SMOOTH_FROM {
            let window = (pts.len() / 20).clamp(5, 500);
            windows.push(window);
            let smooth = moving_average(&pts, window);
            lines.push(Line { pts, color, alpha: 0.3, width: 1 });
            lines.push(Line { pts: smooth, color, alpha: 1.0, width: 3 });
            legend.push(LegendEntry::new(Swatch::RawAndSmooth(color), label.clone()));
        } else {
            lines.push(Line { pts, color, alpha: 1.0, width: 2 });
            legend.push(LegendEntry::new(Swatch::Line(color, 2), label.clone()));
        }
    }
    if let Some(&w) = windows.first() {
        let note = if windows.iter().all(|&x| x == w) {
            format!("faded: raw; solid: moving average over {w} points")
        } else {
            "faded: raw; solid: moving average over ~5% of the points".to_string()
        };
        legend.push(LegendEntry::note(note));
    }
    LineChart { x_label, y_label, lines, threshold: None, legend, empty_note: "no data" }.write(path, title)
}
