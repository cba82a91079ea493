//! The trajectory plots (the paper's Figs. 5, 7, 9 and 11): obstacles, the A* plan, each run's
//! robot path with discs and local goals at time marks, pedestrian paths coloured by time, and
//! the start and goal, in metres with one scale on both axes.

use std::path::Path;

use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};
use socialstar_sim::eval::{Frame, Trajectory};
use socialstar_sim::scenario::Scenario;
use socialstar_sim::Vec2;

use super::axes::{figure_size, render, Chart};
use super::map::{draw_goal, draw_marker_name, draw_pedestrian_start, obstacle_entry, MapFrame};
use super::{finite, pt};
use crate::error::ReportError;
use crate::geom::{clip_polyline, clip_segment, P};
use crate::style::*;

/// Writes a trajectory figure of `runs` (label, trajectory) in `scenario` to `path` (SVG).
///
/// Shows, in metres with an equal aspect ratio and zoomed to the content: obstacles (grey), the
/// A* plan at the start (dashed; one for all runs when they share it), each run's robot path in
/// its own colour with the robot disc and heading at regular time marks (a few labelled, e.g.
/// "4s", and the last one), the local goal at those marks, pedestrian paths coloured light →
/// dark by time with their discs at the labelled marks and their start numbered, and the start and
/// goal. The legend (on the right) lists each run by its label, which should carry the outcome.
pub fn trajectories_svg(
    path: &Path,
    title: &str,
    scenario: &Scenario,
    runs: &[(String, &Trajectory)],
) -> Result<(), ReportError> {
    let fig = TrajFigure::new(scenario, runs);
    render(path, fig.size, |root| fig.draw(root, title))
}

struct PedSet<'t> {
    frames: &'t [Frame],
    radii: &'t [f64],
    marks: Vec<usize>,
}

struct TrajFigure<'s> {
    scenario: &'s Scenario,
    runs: &'s [(String, &'s Trajectory)],
    start: P,
    goal: P,
    frame: MapFrame,
    size: (u32, u32),
    /// `None`: every run's own plan in its colour; `Some(i)`: run `i`'s plan, shared by all.
    shared_plan: Option<usize>,
    interval: f64,
    marks: Vec<Vec<usize>>,
    /// The marks with a time label (per run).
    labelled: Vec<Vec<usize>>,
    /// Every how many marks a label is written.
    every: usize,
    peds: Vec<PedSet<'s>>,
    t_lo: f64,
    t_hi: f64,
    legend: Vec<LegendEntry>,
}

fn same_path(a: &[Vec2], b: &[Vec2]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(p, q)| (p - q).norm() < 1e-6)
}

/// Whether `b`'s pedestrians move as `a`'s over `b`'s frames.
fn same_pedestrians(a: &[Frame], b: &[Frame]) -> bool {
    b.len() <= a.len()
        && a.iter().zip(b).all(|(f, g)| {
            f.humans.len() == g.humans.len() && f.humans.iter().zip(&g.humans).all(|(p, q)| (p - q).norm() < 1e-6)
        })
}

/// The time-mark interval (s) for episodes of `duration` s: at least 1 s and `min_interval`
/// (so that the robot discs do not pile up), at most ~12 marks.
pub(super) fn mark_interval(duration: f64, min_interval: f64) -> f64 {
    const STEPS: [f64; 11] = [1.0, 2.0, 3.0, 5.0, 10.0, 15.0, 20.0, 30.0, 60.0, 120.0, 300.0];
    let min_interval = if min_interval.is_finite() { min_interval } else { 0.0 };
    STEPS.into_iter().find(|&s| s >= min_interval && duration / s <= 12.0).unwrap_or(600.0)
}

/// The time (s) the robot needs, on average over `runs`, to move `2.4` radii.
fn disc_spacing_time(runs: &[(String, &Trajectory)]) -> f64 {
    let (mut len, mut dur, mut r) = (0.0, 0.0, 0.0f64);
    for (_, t) in runs {
        len += t.frames.windows(2).map(|w| (w[1].robot - w[0].robot).norm()).filter(|d| d.is_finite()).sum::<f64>();
        if let (Some(a), Some(b)) = (t.frames.first(), t.frames.last()) {
            dur += b.time - a.time;
        }
        if t.robot_radius.is_finite() {
            r = r.max(t.robot_radius);
        }
    }
    if len > 1e-9 && dur.is_finite() {
        2.4 * r * dur / len
    } else {
        0.0
    }
}

/// The marks that get a time label: every `every`-th after the first, and the last frame
/// (dropping a regular one just before it).
fn labelled_marks(frames: &[Frame], marks: &[usize], every: usize, interval: f64) -> Vec<usize> {
    let Some(&last) = marks.last() else {
        return Vec::new();
    };
    let t_last = frames[last].time;
    let mut out: Vec<usize> = marks
        .iter()
        .enumerate()
        .filter(|&(m, &k)| m > 0 && m % every == 0 && k != last && t_last - frames[k].time >= 0.6 * interval)
        .map(|(_, &k)| k)
        .collect();
    out.push(last);
    out
}

/// The anchor of a label pushed from its point along a unit direction whose component on the
/// axis is `n`: `ahead` past +0.35, `behind` past −0.35, else `centre` (the label straddles it).
fn anchor<T>(n: f64, ahead: T, behind: T, centre: T) -> T {
    if n > 0.35 {
        ahead
    } else if n < -0.35 {
        behind
    } else {
        centre
    }
}

/// Frames at every `interval` s from the first, and the last frame.
pub(super) fn mark_indices(frames: &[Frame], interval: f64) -> Vec<usize> {
    let Some(first) = frames.first() else {
        return Vec::new();
    };
    let t0 = first.time;
    let mut next = t0;
    let mut out = Vec::new();
    for (i, f) in frames.iter().enumerate() {
        if f.time.is_finite() && f.time >= next - 1e-6 {
            out.push(i);
            next = t0 + (((f.time - t0) / interval + 1e-6).floor() + 1.0) * interval;
        }
    }
    if out.last() != Some(&(frames.len() - 1)) {
        out.push(frames.len() - 1);
    }
    out
}

impl<'s> TrajFigure<'s> {
    fn new(scenario: &'s Scenario, runs: &'s [(String, &'s Trajectory)]) -> Self {
        let robot = &scenario.spec.robot;
        let (start, goal) = match runs.first() {
            Some((_, t)) => (pt(t.start), pt(t.goal)),
            None => ((robot.start[0], robot.start[1]), (robot.goal[0], robot.goal[1])),
        };

        // What must be seen.
        let mut content: Vec<P> = vec![start, goal];
        let mut max_r = robot.radius;
        for (_, t) in runs {
            content.extend(t.planned_path.iter().copied().map(pt));
            max_r = max_r.max(t.robot_radius);
            max_r = t.human_radii.iter().copied().filter(|r| r.is_finite()).fold(max_r, f64::max);
            for f in &t.frames {
                content.push(pt(f.robot));
                content.push(pt(f.local_goal));
                content.extend(f.humans.iter().copied().map(pt));
            }
        }
        let frame = MapFrame::new(scenario, content, max_r.clamp(0.0, 2.0));

        let shared_plan = match runs.first() {
            Some((_, first)) if runs.iter().all(|(_, t)| same_path(&first.planned_path, &t.planned_path)) => Some(0),
            _ => None,
        };

        let times = runs.iter().flat_map(|(_, t)| t.frames.iter().map(|f| f.time)).filter(|t| t.is_finite());
        let (t_lo, t_hi) = times.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), t| (lo.min(t), hi.max(t)));
        let (t_lo, t_hi) = if t_lo <= t_hi { (t_lo, t_hi) } else { (0.0, 0.0) };
        let interval = mark_interval(t_hi - t_lo, disc_spacing_time(runs));
        let marks: Vec<Vec<usize>> = runs.iter().map(|(_, t)| mark_indices(&t.frames, interval)).collect();
        let every = if marks.iter().any(|m| m.len() > 7) { 2 } else { 1 };
        let labelled: Vec<Vec<usize>> =
            runs.iter().zip(&marks).map(|((_, t), m)| labelled_marks(&t.frames, m, every, interval)).collect();

        // Pedestrians: each distinct crowd once, longest first.
        let mut order: Vec<usize> = (0..runs.len()).collect();
        order.sort_by_key(|&i| std::cmp::Reverse(runs[i].1.frames.len()));
        let mut peds: Vec<PedSet> = Vec::new();
        for i in order {
            let t = runs[i].1;
            if t.frames.iter().all(|f| f.humans.is_empty()) {
                continue;
            }
            if peds.iter().any(|p| same_pedestrians(p.frames, &t.frames)) {
                continue;
            }
            let mut ped_marks = vec![0];
            ped_marks.extend(labelled[i].iter().copied().filter(|&k| k != 0));
            peds.push(PedSet { frames: &t.frames, radii: &t.human_radii, marks: ped_marks });
        }

        let chart = frame.chart;
        let mut fig = TrajFigure {
            scenario,
            runs,
            start,
            goal,
            frame,
            size: (0, 0),
            shared_plan,
            interval,
            marks,
            labelled,
            every,
            peds,
            t_lo,
            t_hi,
            legend: Vec::new(),
        };
        fig.legend = fig.legend_entries();
        let (lw, lh) = legend_size(&fig.legend);
        let bar = if fig.peds.is_empty() { 0 } else { 44 };
        fig.size = figure_size(chart, (lw, lh + bar));
        fig
    }

    fn legend_entries(&self) -> Vec<LegendEntry> {
        let mut e = Vec::new();
        for (i, (label, _)) in self.runs.iter().enumerate() {
            e.push(LegendEntry::new(Swatch::Line(run_color(i), 3), label.clone()));
        }
        let has_plan = self.runs.iter().any(|(_, t)| t.planned_path.len() >= 2);
        if has_plan {
            let (c, s) = match (self.shared_plan, self.runs.len()) {
                (Some(_), _) => (PLAN, "A* plan at the start"),
                (None, _) => (MUTED, "A* plan at the start (run colour)"),
            };
            e.push(LegendEntry::new(Swatch::Dashed(c), s));
        }
        if self.runs.iter().any(|(_, t)| !t.frames.is_empty()) {
            let every = fmt_num(self.interval);
            e.push(LegendEntry::new(Swatch::Disc(MUTED), format!("robot and heading every {every} s")));
            e.push(LegendEntry::new(Swatch::Cross(MUTED), "local goal at those times"));
            let every = fmt_num(self.interval * self.every as f64);
            e.push(LegendEntry::new(Swatch::Label, format!("time (s), every {every} s and at the end")));
        }
        if !self.peds.is_empty() {
            e.push(LegendEntry::new(Swatch::Ramp, "pedestrian path"));
            let every = fmt_num(self.interval * self.every as f64);
            e.push(LegendEntry::new(Swatch::Ring(time_color(0.6)), format!("pedestrian every {every} s")));
            e.push(LegendEntry::new(Swatch::Dot(time_color(0.0), time_color(1.0)), "pedestrian start (number)"));
        }
        e.extend(obstacle_entry(self.scenario));
        e.push(LegendEntry::new(Swatch::Start, "start"));
        e.push(LegendEntry::new(Swatch::Goal, "goal"));
        if !self.peds.is_empty() {
            e.push(LegendEntry::note("pedestrian colour = time:"));
        }
        e
    }

    fn draw(&self, root: &Area<'_>, title: &str) -> Drawn {
        self.frame.draw(root, title, self.size.0, self.scenario, |chart, legend_area| {
            self.draw_plans(chart)?;
            self.draw_pedestrians(chart, root)?;
            self.draw_robots(chart, root)?;
            self.draw_start_goal(chart, root)?;

            draw_legend(legend_area, &self.legend, 4)?;
            if !self.peds.is_empty() {
                let (_, lh) = legend_size(&self.legend);
                draw_time_bar(legend_area, (16, 4 + lh as i32 - 8), 150, self.t_hi)?;
            }
            Ok(())
        })
    }

    fn draw_plans(&self, chart: &mut Chart<'_, '_>) -> Drawn {
        let plans: Vec<(RGBColor, &Trajectory)> = match self.shared_plan {
            Some(i) => vec![(PLAN, self.runs[i].1)],
            None => self.runs.iter().enumerate().map(|(i, (_, t))| (run_color(i), *t)).collect(),
        };
        for (color, t) in plans {
            let pts: Vec<P> = t.planned_path.iter().copied().map(pt).collect();
            for part in clip_polyline(&pts, &self.frame.view) {
                chart.draw_series(std::iter::once(DashedPathElement::new(part, 7, 5, color.stroke_width(2))))?;
            }
        }
        Ok(())
    }

    /// `m` metres in pixels (at least 1).
    fn px(&self, m: f64) -> i32 {
        ((m * self.frame.plot.0 as f64 / self.frame.view.width()).round() as i32).max(1)
    }

    fn time_frac(&self, t: f64) -> f64 {
        if self.t_hi > self.t_lo {
            (t - self.t_lo) / (self.t_hi - self.t_lo)
        } else {
            0.0
        }
    }

    fn draw_pedestrians(&self, chart: &mut Chart<'_, '_>, root: &Area<'_>) -> Drawn {
        for set in &self.peds {
            let n = set.frames.iter().map(|f| f.humans.len()).max().unwrap_or(0);
            // Paths, one segment per decision, coloured by time.
            for w in set.frames.windows(2) {
                let c = time_color(self.time_frac((w[0].time + w[1].time) / 2.0));
                for j in 0..n {
                    let (Some(a), Some(b)) = (w[0].humans.get(j), w[1].humans.get(j)) else {
                        continue;
                    };
                    if let Some((a, b)) = clip_segment(pt(*a), pt(*b), &self.frame.view) {
                        chart.draw_series(std::iter::once(PathElement::new(vec![a, b], c.stroke_width(2))))?;
                    }
                }
            }
            // Discs at the time marks.
            for &i in &set.marks {
                let f = &set.frames[i];
                let c = time_color(self.time_frac(f.time));
                for (j, h) in f.humans.iter().enumerate() {
                    let r = set.radii.get(j).copied().filter(|r| r.is_finite() && *r > 0.0).unwrap_or(0.3);
                    let p = pt(*h);
                    if finite(p) && self.frame.view.contains(p) {
                        chart.draw_series(std::iter::once(Circle::new(p, self.px(r), c.mix(0.85).stroke_width(1))))?;
                    }
                }
            }
            // Start: a dot with the pedestrian's number.
            if let Some(first) = set.frames.first() {
                for (j, h) in first.humans.iter().enumerate() {
                    let p = pt(*h);
                    if !finite(p) || !self.frame.view.contains(p) {
                        continue;
                    }
                    let (x, y) = chart.backend_coord(&p);
                    draw_pedestrian_start(root, (x, y))?;
                    let s = text_at(NOTE_SIZE, &time_color(1.0), HPos::Left, VPos::Bottom);
                    root.draw(&Text::new(format!("{}", j + 1), (x + 4, y - 3), s))?;
                }
            }
        }
        Ok(())
    }

    fn draw_robots(&self, chart: &mut Chart<'_, '_>, root: &Area<'_>) -> Drawn {
        let n_runs = self.runs.len();
        for (i, (_, t)) in self.runs.iter().enumerate() {
            let color = run_color(i);
            let marks = &self.marks[i];
            let r = if t.robot_radius.is_finite() && t.robot_radius > 0.0 { t.robot_radius } else { 0.3 };
            // Local goals at the marks.
            for &k in marks {
                let g = pt(t.frames[k].local_goal);
                if finite(g) && self.frame.view.contains(g) {
                    chart.draw_series(std::iter::once(Cross::new(g, 4, color.stroke_width(2))))?;
                }
            }
            // Discs and headings.
            let last = t.frames.len().saturating_sub(1);
            for &k in marks {
                let f = &t.frames[k];
                let p = pt(f.robot);
                if !finite(p) || !self.frame.view.contains(p) {
                    continue;
                }
                let w = if k == last { 2 } else { 1 };
                chart.draw_series(std::iter::once(Circle::new(p, self.px(r), color.mix(0.16).filled())))?;
                chart.draw_series(std::iter::once(Circle::new(p, self.px(r), color.stroke_width(w))))?;
                let tip = (p.0 + r * f.heading.cos(), p.1 + r * f.heading.sin());
                if let Some((a, b)) = clip_segment(p, tip, &self.frame.view) {
                    chart.draw_series(std::iter::once(PathElement::new(vec![a, b], color.stroke_width(2))))?;
                }
            }
            // The path.
            let pts: Vec<P> = t.frames.iter().map(|f| pt(f.robot)).collect();
            for part in clip_polyline(&pts, &self.frame.view) {
                chart.draw_series(std::iter::once(PathElement::new(part, color.stroke_width(3))))?;
            }
            // Time labels beside a few discs.
            for &k in &self.labelled[i] {
                let f = &t.frames[k];
                let p = pt(f.robot);
                if !finite(p) || !self.frame.view.contains(p) {
                    continue;
                }
                // Beside the disc, across the direction of travel (alternating sides per run).
                let side = if i % 2 == 0 { 1.0 } else { -1.0 };
                let (nx, ny) = (-f.heading.sin() * side, f.heading.cos() * side);
                let (nx, ny) = if nx.is_finite() && ny.is_finite() { (nx, ny) } else { (1.0, 0.0) };
                let (px, py) = chart.backend_coord(&p);
                let off = self.px(r) as f64 + 5.0;
                let (tx, ty) = (px + (nx * off).round() as i32, py - (ny * off).round() as i32);
                let h = anchor(nx, HPos::Left, HPos::Right, HPos::Center);
                let vpos = anchor(ny, VPos::Bottom, VPos::Top, VPos::Center);
                let label = format!("{}s", fmt_num(f.time));
                let ink = if n_runs > 1 { color } else { INK };
                draw_label(root, &label, (tx, ty), NOTE_SIZE, &ink, h, vpos)?;
            }
        }
        Ok(())
    }

    fn draw_start_goal(&self, chart: &Chart<'_, '_>, root: &Area<'_>) -> Drawn {
        let view = &self.frame.view;
        if finite(self.start) && view.contains(self.start) {
            let (x, y) = chart.backend_coord(&self.start);
            draw_start(root, (x, y))?;
            // The start's name below it, unless that leaves the plot.
            let bottom = chart.backend_coord(&(view.x0, view.y0)).1;
            draw_marker_name(root, "start", (x, y), bottom - y < 34)?;
        }
        draw_goal(chart, root, self.goal, view)
    }
}
