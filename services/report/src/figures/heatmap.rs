//! The start-position sweep's heat map: each start a square coloured by its success, over the
//! map with its obstacles, the goal and the pedestrians' starts.

use std::path::Path;

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};
use socialstar_sim::scenario::Scenario;

use super::axes::{figure_size, render, Chart};
use super::finite;
use super::map::{draw_goal, draw_pedestrian_start, obstacle_entry, MapFrame};
use crate::error::ReportError;
use crate::geom::{Rect, P};
use crate::style::*;
use crate::sweep::SweepCell;

/// The success rates the sweep's legend shows a swatch of.
const SWEEP_LEGEND_RATES: [f64; 5] = [0.0, 0.25, 0.5, 0.75, 1.0];

/// Writes the start-position sweep's heat map to `path` (SVG): each cell a square of side
/// `cell_size` m centred on its start, coloured red (0 %) → yellow → green (100 %) by its success
/// rate and labelled with it, over `scenario`'s map with its obstacles, the goal (a star) and
/// the pedestrians' starts, in metres with an equal aspect ratio. A cell without episodes is
/// grey and says "n/a"; cells with non-finite coordinates are left out.
pub fn start_sweep_svg(
    path: &Path,
    title: &str,
    scenario: &Scenario,
    cells: &[SweepCell],
    cell_size: f64,
) -> Result<(), ReportError> {
    if !(cell_size.is_finite() && cell_size > 0.0) {
        let message = format!("the sweep's cell size must be a length > 0 m, got {cell_size}");
        return Err(ReportError::Draw { path: path.to_path_buf(), message });
    }
    let fig = SweepFigure::new(scenario, cells, cell_size);
    render(path, fig.size, |root| fig.draw(root, title))
}

struct SweepFigure<'s> {
    scenario: &'s Scenario,
    /// The drawn cells: finite centres only.
    cells: Vec<&'s SweepCell>,
    half: f64,
    goal: P,
    pedestrians: Vec<P>,
    frame: MapFrame,
    size: (u32, u32),
    legend: Vec<LegendEntry>,
}

impl<'s> SweepFigure<'s> {
    fn new(scenario: &'s Scenario, cells: &'s [SweepCell], cell_size: f64) -> Self {
        let half = cell_size / 2.0;
        let cells: Vec<&SweepCell> = cells.iter().filter(|c| finite((c.x, c.y))).collect();
        let robot = &scenario.spec.robot;
        let goal = (robot.goal[0], robot.goal[1]);
        let pedestrians: Vec<P> =
            scenario.spec.crowd.humans.iter().map(|h| (h.start[0], h.start[1])).filter(|&p| finite(p)).collect();
        let mut content: Vec<P> = vec![goal];
        content.extend(cells.iter().flat_map(|c| [(c.x - half, c.y - half), (c.x + half, c.y + half)]));
        content.extend(pedestrians.iter().copied());
        let frame = MapFrame::new(scenario, content, 0.0);
        let mut fig = SweepFigure { scenario, cells, half, goal, pedestrians, frame, size: (0, 0), legend: Vec::new() };
        fig.legend = fig.legend_entries();
        fig.size = figure_size(fig.frame.chart, legend_size(&fig.legend));
        fig
    }

    fn legend_entries(&self) -> Vec<LegendEntry> {
        let mut e = vec![LegendEntry::new(Swatch::None, "success from each start")];
        for rate in SWEEP_LEGEND_RATES {
            e.push(LegendEntry::new(Swatch::Square(success_color(rate), MUTED), percent(rate)));
        }
        if self.cells.iter().any(|c| c.episodes == 0) {
            e.push(LegendEntry::new(Swatch::Square(OUTSIDE_MAP, MUTED), "no episode (n/a)"));
        }
        if !self.pedestrians.is_empty() {
            e.push(LegendEntry::new(Swatch::Dot(time_color(0.0), time_color(1.0)), "pedestrian start"));
        }
        e.extend(obstacle_entry(self.scenario));
        e.push(LegendEntry::new(Swatch::Goal, "goal"));
        let lo = self.cells.iter().map(|c| c.episodes).min();
        let hi = self.cells.iter().map(|c| c.episodes).max();
        let note = match (lo, hi) {
            (Some(lo), Some(hi)) if lo == hi => {
                format!("each cell: {lo} episode{} from that start", if lo == 1 { "" } else { "s" })
            }
            (Some(lo), Some(hi)) => format!("each cell: {lo}–{hi} episodes from that start"),
            _ => "no start position".to_string(),
        };
        e.push(LegendEntry::note(note));
        e.push(LegendEntry::note("the robot starts facing the goal"));
        e
    }

    fn draw(&self, root: &Area<'_>, title: &str) -> Drawn {
        let v = self.frame.view;
        self.frame.draw(root, title, self.size.0, self.scenario, |chart, legend_area| {
            self.draw_cells(chart)?;
            for &p in &self.pedestrians {
                if !v.contains(p) {
                    continue;
                }
                draw_pedestrian_start(root, chart.backend_coord(&p))?;
            }
            // The percentages last, so that no pedestrian start covers one.
            self.draw_cell_labels(chart, root)?;
            draw_goal(chart, root, self.goal, &v)?;
            if self.cells.is_empty() {
                let (cx, cy) = chart.backend_coord(&((v.x0 + v.x1) / 2.0, (v.y0 + v.y1) / 2.0));
                let s = text_at(LEGEND_SIZE, &MUTED, HPos::Center, VPos::Center);
                root.draw(&Text::new("no start position".to_string(), (cx, cy), s))?;
            }
            draw_legend(legend_area, &self.legend, 4)
        })
    }

    /// The cell's fill: the success ramp, grey without episodes.
    fn fill(c: &SweepCell) -> RGBColor {
        c.success_rate().map_or(OUTSIDE_MAP, success_color)
    }

    /// The squares, clipped to the view, with a white edge between neighbours.
    fn draw_cells(&self, chart: &mut Chart<'_, '_>) -> Drawn {
        for c in &self.cells {
            let square = Rect { x0: c.x - self.half, x1: c.x + self.half, y0: c.y - self.half, y1: c.y + self.half };
            let Some(shown) = square.intersect(&self.frame.view) else { continue };
            let corners = [(shown.x0, shown.y0), (shown.x1, shown.y1)];
            chart.draw_series(std::iter::once(Rectangle::new(corners, Self::fill(c).filled())))?;
            chart.draw_series(std::iter::once(Rectangle::new(corners, WHITE.stroke_width(1))))?;
        }
        Ok(())
    }

    /// Each cell's success in its middle, the text sized to the square.
    fn draw_cell_labels(&self, chart: &Chart<'_, '_>, root: &Area<'_>) -> Drawn {
        let side = (2.0 * self.half * self.frame.plot.0 as f64 / self.frame.view.width()).max(1.0);
        let size = (0.5 * side).clamp(8.0, LEGEND_SIZE);
        for c in self.cells.iter().filter(|c| self.frame.view.contains((c.x, c.y))) {
            let label = c.success_rate().map_or("n/a".to_string(), percent);
            let s = text_at(size, &ink_on(&Self::fill(c)), HPos::Center, VPos::Center);
            root.draw(&Text::new(label, chart.backend_coord(&(c.x, c.y)), s))?;
        }
        Ok(())
    }
}

/// A rate as a whole percentage ("71%").
fn percent(rate: f64) -> String {
    format!("{:.0}%", 100.0 * rate)
}
