//! Fig. 5's observation noise: over one episode, each pedestrian's true path (a line) beside
//! the positions the policy observed at each decision (dots of the same colour), with the
//! robot's path, start and goal.

use std::path::Path;

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};
use socialstar_sim::eval::Trajectory;
use socialstar_sim::scenario::Scenario;

use super::axes::{figure_size, render, Chart};
use super::map::{draw_goal, obstacle_entry, MapFrame};
use super::{finite, pt};
use crate::error::ReportError;
use crate::geom::{clip_polyline, P};
use crate::style::*;

/// Writes the observed-versus-true pedestrian figure of `trajectory` (an episode of `scenario`
/// run by `robot_label`) to `path` (SVG). `noise_std` is the scenario's observation noise σ (m),
/// for the legend.
pub fn observed_pedestrians_svg(
    path: &Path,
    title: &str,
    scenario: &Scenario,
    robot_label: &str,
    trajectory: &Trajectory,
    noise_std: f64,
) -> Result<(), ReportError> {
    let fig = ObservedFigure::new(scenario, robot_label, trajectory, noise_std);
    render(path, fig.size, |root| fig.draw(root, title))
}

struct ObservedFigure<'s> {
    scenario: &'s Scenario,
    t: &'s Trajectory,
    /// The pedestrians drawn: as many as the frames hold.
    pedestrians: usize,
    frame: MapFrame,
    size: (u32, u32),
    legend: Vec<LegendEntry>,
}

impl<'s> ObservedFigure<'s> {
    fn new(scenario: &'s Scenario, robot_label: &str, t: &'s Trajectory, noise_std: f64) -> Self {
        let pedestrians = t.frames.iter().map(|f| f.humans.len().max(f.observed_humans.len())).max().unwrap_or(0);
        let mut content: Vec<P> = vec![pt(t.start), pt(t.goal)];
        for f in &t.frames {
            content.push(pt(f.robot));
            content.extend(f.humans.iter().chain(&f.observed_humans).copied().map(pt));
        }
        let frame = MapFrame::new(scenario, content, 0.0);
        let mut legend = vec![LegendEntry::new(Swatch::Line(PLAN, 2), format!("robot: {robot_label}"))];
        for j in 0..pedestrians {
            legend.push(LegendEntry::new(Swatch::Line(series_color(j), 2), format!("pedestrian {}: true path", j + 1)));
        }
        if pedestrians > 0 {
            legend.push(LegendEntry::new(Swatch::Dot(MUTED, INK), "observed, one dot per decision"));
        }
        legend.extend(obstacle_entry(scenario));
        legend.push(LegendEntry::new(Swatch::Start, "start"));
        legend.push(LegendEntry::new(Swatch::Goal, "goal"));
        legend.push(LegendEntry::note(format!(
            "observation noise σ = {noise_std} m: each dot is what the policy got, the true x and y each plus \
             N(0, σ²) noise"
        )));
        let size = figure_size(frame.chart, legend_size(&legend));
        ObservedFigure { scenario, t, pedestrians, frame, size, legend }
    }

    fn draw(&self, root: &Area<'_>, title: &str) -> Drawn {
        let v = self.frame.view;
        self.frame.draw(root, title, self.size.0, self.scenario, |chart, legend_area| {
            let robot: Vec<P> = self.t.frames.iter().map(|f| pt(f.robot)).collect();
            for part in clip_polyline(&robot, &v) {
                chart.draw_series(std::iter::once(PathElement::new(part, PLAN.stroke_width(2))))?;
            }
            self.draw_pedestrians(chart, root)?;
            let start = pt(self.t.start);
            if finite(start) && v.contains(start) {
                draw_start(root, chart.backend_coord(&start))?;
            }
            draw_goal(chart, root, pt(self.t.goal), &v)?;
            if self.t.frames.is_empty() {
                let (cx, cy) = chart.backend_coord(&((v.x0 + v.x1) / 2.0, (v.y0 + v.y1) / 2.0));
                let s = text_at(LEGEND_SIZE, &MUTED, HPos::Center, VPos::Center);
                root.draw(&Text::new("no frame".to_string(), (cx, cy), s))?;
            }
            draw_legend(legend_area, &self.legend, 4)
        })
    }

    /// Each pedestrian's true path, then its observed positions on top, then its number at its
    /// first true position.
    fn draw_pedestrians(&self, chart: &mut Chart<'_, '_>, root: &Area<'_>) -> Drawn {
        let v = self.frame.view;
        for j in 0..self.pedestrians {
            let color = series_color(j);
            let truth: Vec<P> = self.t.frames.iter().filter_map(|f| f.humans.get(j)).copied().map(pt).collect();
            for part in clip_polyline(&truth, &v) {
                chart.draw_series(std::iter::once(PathElement::new(part, color.stroke_width(2))))?;
            }
            let seen = self.t.frames.iter().filter_map(|f| f.observed_humans.get(j)).copied().map(pt);
            let dots =
                seen.filter(|&p| finite(p) && v.contains(p)).map(|p| Circle::new(p, 2, color.mix(0.75).filled()));
            chart.draw_series(dots)?;
            if let Some(&first) = truth.first().filter(|&&p| finite(p) && v.contains(p)) {
                let (x, y) = chart.backend_coord(&first);
                let s = text_at(NOTE_SIZE, &color, HPos::Left, VPos::Bottom);
                root.draw(&Text::new(format!("{}", j + 1), (x + 4, y - 3), s))?;
            }
        }
        Ok(())
    }
}
