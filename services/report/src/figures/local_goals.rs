//! Fig. 1: the A* path with the local goals along it — obstacles, start and goal, the path, and
//! at points along it the robot, d_g and the local goal g^l it would be given there.

use std::path::Path;

use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};
use socialstar_sim::scenario::Scenario;

use super::axes::{figure_size, render, Chart};
use super::map::{draw_goal, draw_marker_name, obstacle_entry, MapFrame};
use super::{finite, pt};
use crate::error::ReportError;
use crate::geom::{clip_polyline, clip_segment, P};
use crate::method::LocalGoalPlan;
use crate::style::*;

/// The local goals' red, as the paper's small red stars.
const LOCAL_GOAL: RGBColor = RGBColor(214, 39, 40);
/// The robot discs at the sampled points.
const ROBOT: RGBColor = RGBColor(31, 119, 180);

/// Writes Fig. 1 to `path` (SVG): `scenario`'s map and obstacles, the A* path of `plan`
/// (dashed), and at each of its samples the robot's disc labelled with d_g, a line to the local
/// goal it would get there and that local goal (a small red star); start and goal.
pub fn local_goals_svg(path: &Path, title: &str, scenario: &Scenario, plan: &LocalGoalPlan) -> Result<(), ReportError> {
    let fig = LocalGoalFigure::new(scenario, plan);
    render(path, fig.size, |root| fig.draw(root, title))
}

struct LocalGoalFigure<'s> {
    scenario: &'s Scenario,
    plan: &'s LocalGoalPlan,
    frame: MapFrame,
    size: (u32, u32),
    legend: Vec<LegendEntry>,
}

impl<'s> LocalGoalFigure<'s> {
    fn new(scenario: &'s Scenario, plan: &'s LocalGoalPlan) -> Self {
        let mut content: Vec<P> = vec![pt(plan.start), pt(plan.goal)];
        content.extend(plan.path.iter().copied().map(pt));
        content.extend(plan.samples.iter().flat_map(|s| [pt(s.pos), pt(s.local_goal)]));
        let frame = MapFrame::new(scenario, content, plan.robot_radius);
        let spacing = match plan.samples.as_slice() {
            [a, b, ..] => format!("every {} m of the path", fmt_num(b.arc - a.arc)),
            _ => "on the path".to_string(),
        };
        let mut legend = vec![
            LegendEntry::new(Swatch::Dashed(PLAN), "A* path from the start"),
            LegendEntry::new(Swatch::Disc(ROBOT), format!("the robot {spacing}, with d_g")),
            LegendEntry::new(Swatch::Star(LOCAL_GOAL), "its local goal g^l"),
        ];
        legend.extend(obstacle_entry(scenario));
        legend.push(LegendEntry::new(Swatch::Start, "start"));
        legend.push(LegendEntry::new(Swatch::Goal, "goal"));
        legend.push(LegendEntry::note(format!(
            "g^l: the farthest point of the A* path within {} m (arc length) in line of sight",
            fmt_num(plan.lookahead)
        )));
        legend.push(LegendEntry::note("d_g: the A* path length to the goal"));
        let size = figure_size(frame.chart, legend_size(&legend));
        LocalGoalFigure { scenario, plan, frame, size, legend }
    }

    fn draw(&self, root: &Area<'_>, title: &str) -> Drawn {
        let v = self.frame.view;
        self.frame.draw(root, title, self.size.0, self.scenario, |chart, legend_area| {
            let path: Vec<P> = self.plan.path.iter().copied().map(pt).collect();
            for part in clip_polyline(&path, &v) {
                chart.draw_series(std::iter::once(DashedPathElement::new(part, 7, 5, PLAN.stroke_width(2))))?;
            }
            self.draw_samples(chart, root)?;
            let start = pt(self.plan.start);
            if finite(start) && v.contains(start) {
                let (x, y) = chart.backend_coord(&start);
                draw_start(root, (x, y))?;
                draw_marker_name(root, "start", (x, y), false)?;
            }
            draw_goal(chart, root, pt(self.plan.goal), &v)?;
            draw_legend(legend_area, &self.legend, 4)
        })
    }

    /// `m` metres in pixels (at least 1).
    fn px(&self, m: f64) -> i32 {
        ((m * self.frame.plot.0 as f64 / self.frame.view.width()).round() as i32).max(1)
    }

    fn draw_samples(&self, chart: &mut Chart<'_, '_>, root: &Area<'_>) -> Drawn {
        let v = self.frame.view;
        let r = self.px(self.plan.robot_radius);
        for s in &self.plan.samples {
            let (p, g) = (pt(s.pos), pt(s.local_goal));
            if let Some((a, b)) = clip_segment(p, g, &v) {
                chart.draw_series(std::iter::once(PathElement::new(vec![a, b], LOCAL_GOAL.stroke_width(2))))?;
            }
            if finite(p) && v.contains(p) {
                chart.draw_series(std::iter::once(Circle::new(p, r, ROBOT.mix(0.16).filled())))?;
                chart.draw_series(std::iter::once(Circle::new(p, r, ROBOT.stroke_width(1))))?;
                let (x, y) = chart.backend_coord(&p);
                let label = format!("d_g {} m", fmt_num(s.d_g));
                draw_label(root, &label, (x + r + 6, y), NOTE_SIZE, &INK, HPos::Left, VPos::Center)?;
            }
        }
        // The stars last, so that no disc covers one.
        for s in &self.plan.samples {
            let g = pt(s.local_goal);
            if finite(g) && v.contains(g) {
                draw_small_star(root, chart.backend_coord(&g), LOCAL_GOAL)?;
            }
        }
        Ok(())
    }
}
