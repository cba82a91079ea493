//! The SVG figures: trajectories, distances to pedestrians over time, generic curves, and the
//! start-position sweep's heat map.
//!
//! Every figure is a chart on the left and a legend panel on the right, so the legend never
//! covers the data. Trajectory plots keep one metre the same length on both axes.

use std::path::Path;

use plotters::coord::types::RangedCoordf64;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};
use socialstar_sim::eval::{Frame, Trajectory};
use socialstar_sim::scenario::Scenario;
use socialstar_sim::Vec2;

use crate::error::ReportError;
use crate::geom::{
    clip_polygon, clip_polyline, clip_segment, moving_average, nice_step, padded_range, tick_count, Rect, P,
};
use crate::style::*;
use crate::sweep::SweepCell;

/// The discomfort distance d_c of the paper (m), drawn in [`distances_svg`].
pub const DISCOMFORT_DISTANCE: f64 = 0.5;

/// Pixels of the longer side of a trajectory plot.
const TRAJ_PLOT_LONG: f64 = 640.0;
/// Plot size of line charts (px).
const LINE_PLOT: (u32, u32) = (660, 380);
const TITLE_H: u32 = 44;
const MARGIN: u32 = 8;
const MARGIN_RIGHT: u32 = 18;
const X_LABEL_AREA: u32 = 52;
const Y_LABEL_AREA: u32 = 66;
/// Series longer than this get a moving average.
const SMOOTH_FROM: usize = 30;

type Chart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

// ---------------------------------------------------------------------------------------------
// Output
// ---------------------------------------------------------------------------------------------

/// Draws into an SVG string with `draw`, then writes it to `path` (creating its directory).
fn render(path: &Path, size: (u32, u32), draw: impl FnOnce(&Area<'_>) -> Drawn) -> Result<(), ReportError> {
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, size).into_drawing_area();
        draw(&root)
            .and_then(|()| root.present().map_err(Into::into))
            .map_err(|e| ReportError::Draw { path: path.to_path_buf(), message: e.to_string() })?;
    }
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| ReportError::CreateDir {
            path: path.to_path_buf(),
            dir: dir.to_path_buf(),
            source,
        })?;
    }
    std::fs::write(path, buf).map_err(|source| ReportError::Write { path: path.to_path_buf(), source })
}

fn pt(v: Vec2) -> P {
    (v.x, v.y)
}

fn finite(p: P) -> bool {
    p.0.is_finite() && p.1.is_finite()
}

/// A tick label with the decimals the step needs (one spare, trailing zeros dropped).
fn tick_label(v: f64, step: f64) -> String {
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
fn ticks(lo: f64, hi: f64, max: usize) -> (usize, f64) {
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
fn chart_size(plot: (u32, u32)) -> (u32, u32) {
    (plot.0 + 2 * MARGIN + MARGIN_RIGHT - MARGIN + Y_LABEL_AREA, plot.1 + 2 * MARGIN + X_LABEL_AREA)
}

/// Splits the figure into the chart area (exactly `chart` px) and the legend area on its right.
fn layout<'b>(root: &Area<'b>, chart: (u32, u32)) -> (Area<'b>, Area<'b>) {
    let (_, body) = root.split_vertically(TITLE_H);
    let (left, legend) = body.split_horizontally(chart.0);
    let (chart_area, _) = left.split_vertically(chart.1);
    (chart_area, legend)
}

fn figure_size(chart: (u32, u32), legend: (u32, u32)) -> (u32, u32) {
    (chart.0 + legend.0 + 12, TITLE_H + chart.1.max(legend.1 + 8))
}

fn draw_mesh(chart: &mut Chart<'_, '_>, x_desc: &str, y_desc: &str, ticks: ((usize, f64), (usize, f64))) -> Drawn {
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

/// The map in metres: grey outside its bounds, the mesh every `tick` m, its border.
fn draw_map(chart: &mut Chart<'_, '_>, map: Option<Rect>, v: &Rect, tick: f64) -> Drawn {
    // Outside the map: light grey.
    if let Some(m) = map {
        chart.draw_series(std::iter::once(Rectangle::new([(v.x0, v.y0), (v.x1, v.y1)], OUTSIDE_MAP.filled())))?;
        if let Some(inside) = m.intersect(v) {
            chart.draw_series(std::iter::once(Rectangle::new(
                [(inside.x0, inside.y0), (inside.x1, inside.y1)],
                WHITE.filled(),
            )))?;
        }
    }
    let ticks = ((tick_count(v.x0, v.x1, tick), tick), (tick_count(v.y0, v.y1, tick), tick));
    draw_mesh(chart, "x (m)", "y (m)", ticks)?;
    if let Some(m) = map {
        let border = [(m.x0, m.y0), (m.x1, m.y0), (m.x1, m.y1), (m.x0, m.y1), (m.x0, m.y0)];
        for part in clip_polyline(&border, v) {
            chart.draw_series(std::iter::once(PathElement::new(part, MUTED.stroke_width(1))))?;
        }
    }
    Ok(())
}

/// The scenario's obstacles, clipped to the view.
fn draw_obstacles(chart: &mut Chart<'_, '_>, scenario: &Scenario, view: &Rect) -> Drawn {
    for poly in scenario.obstacles.polygons() {
        let pts: Vec<P> = poly.points().iter().copied().map(pt).collect();
        let clipped = clip_polygon(&pts, view);
        if clipped.len() < 3 {
            continue;
        }
        let mut closed = clipped.clone();
        closed.push(clipped[0]);
        chart.draw_series(std::iter::once(Polygon::new(clipped, OBSTACLE_FILL.filled())))?;
        chart.draw_series(std::iter::once(PathElement::new(closed, OBSTACLE_EDGE.stroke_width(1))))?;
    }
    Ok(())
}

/// The view of a map figure around `content`: a margin, cut to the map (plus ¼ m), no side
/// shorter than 3 m nor thinner than 1 : 2.2.
fn map_view(content: &[P], map: Option<Rect>, extra_margin: f64) -> Rect {
    let raw = Rect::around(content.iter().copied()).unwrap_or(Rect { x0: -5.0, x1: 5.0, y0: -5.0, y1: 5.0 });
    let margin = (0.06 * raw.width().max(raw.height())).max(0.5) + extra_margin;
    let grown = raw.grow(margin);
    map.and_then(|m| grown.intersect(&m.grow(0.25))).unwrap_or(grown).reshaped(3.0, 2.2)
}

/// The plot size (px) of `view` at one scale on both axes, the longer side [`TRAJ_PLOT_LONG`].
fn equal_aspect_plot(view: &Rect) -> (u32, u32) {
    let scale = TRAJ_PLOT_LONG / view.width().max(view.height());
    ((view.width() * scale).round() as u32, (view.height() * scale).round() as u32)
}

// ---------------------------------------------------------------------------------------------
// Trajectories
// ---------------------------------------------------------------------------------------------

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
    view: Rect,
    map: Option<Rect>,
    plot: (u32, u32),
    chart: (u32, u32),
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
    tick: f64,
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
fn mark_interval(duration: f64, min_interval: f64) -> f64 {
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

/// Frames at every `interval` s from the first, and the last frame.
fn mark_indices(frames: &[Frame], interval: f64) -> Vec<usize> {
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
        for poly in scenario.obstacles.polygons() {
            content.extend(poly.points().iter().copied().map(pt));
        }
        let map = Rect::from_bounds(scenario.spec.map.bounds);
        let view = map_view(&content, map, max_r.clamp(0.0, 2.0));
        let plot = equal_aspect_plot(&view);
        let chart = chart_size(plot);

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

        let tick = nice_step(view.width().max(view.height()), 8);
        let mut fig = TrajFigure {
            scenario,
            runs,
            start,
            goal,
            view,
            map,
            plot,
            chart,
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
            tick,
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
        if !self.scenario.obstacles.is_empty() {
            e.push(LegendEntry::new(Swatch::Square(OBSTACLE_FILL, OBSTACLE_EDGE), "obstacle"));
        }
        e.push(LegendEntry::new(Swatch::Start, "start"));
        e.push(LegendEntry::new(Swatch::Goal, "goal"));
        if !self.peds.is_empty() {
            e.push(LegendEntry::note("pedestrian colour = time:"));
        }
        e
    }

    fn draw(&self, root: &Area<'_>, title: &str) -> Drawn {
        root.fill(&WHITE)?;
        draw_title(root, title, self.size.0)?;
        let (chart_area, legend_area) = layout(root, self.chart);
        let v = self.view;
        let mut chart = build_chart(&chart_area, (v.x0, v.x1), (v.y0, v.y1))?;

        draw_map(&mut chart, self.map, &v, self.tick)?;
        draw_obstacles(&mut chart, self.scenario, &v)?;
        self.draw_plans(&mut chart)?;
        self.draw_pedestrians(&mut chart, root)?;
        self.draw_robots(&mut chart, root)?;
        self.draw_start_goal(&chart, root)?;

        draw_legend(&legend_area, &self.legend, 4)?;
        if !self.peds.is_empty() {
            let (_, lh) = legend_size(&self.legend);
            draw_time_bar(&legend_area, (16, 4 + lh as i32 - 8), 150, self.t_hi)?;
        }
        Ok(())
    }

    fn draw_plans(&self, chart: &mut Chart<'_, '_>) -> Drawn {
        let plans: Vec<(RGBColor, &Trajectory)> = match self.shared_plan {
            Some(i) => vec![(PLAN, self.runs[i].1)],
            None => self.runs.iter().enumerate().map(|(i, (_, t))| (run_color(i), *t)).collect(),
        };
        for (color, t) in plans {
            let pts: Vec<P> = t.planned_path.iter().copied().map(pt).collect();
            for part in clip_polyline(&pts, &self.view) {
                chart.draw_series(std::iter::once(DashedPathElement::new(part, 7, 5, color.stroke_width(2))))?;
            }
        }
        Ok(())
    }

    /// `m` metres in pixels (at least 1).
    fn px(&self, m: f64) -> i32 {
        ((m * self.plot.0 as f64 / self.view.width()).round() as i32).max(1)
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
                    if let Some((a, b)) = clip_segment(pt(*a), pt(*b), &self.view) {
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
                    if finite(p) && self.view.contains(p) {
                        chart.draw_series(std::iter::once(Circle::new(p, self.px(r), c.mix(0.85).stroke_width(1))))?;
                    }
                }
            }
            // Start: a dot with the pedestrian's number.
            if let Some(first) = set.frames.first() {
                for (j, h) in first.humans.iter().enumerate() {
                    let p = pt(*h);
                    if !finite(p) || !self.view.contains(p) {
                        continue;
                    }
                    let (x, y) = chart.backend_coord(&p);
                    root.draw(&Circle::new((x, y), 4, time_color(0.0).filled()))?;
                    root.draw(&Circle::new((x, y), 4, time_color(1.0).stroke_width(1)))?;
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
                if finite(g) && self.view.contains(g) {
                    chart.draw_series(std::iter::once(Cross::new(g, 4, color.stroke_width(2))))?;
                }
            }
            // Discs and headings.
            let last = t.frames.len().saturating_sub(1);
            for &k in marks {
                let f = &t.frames[k];
                let p = pt(f.robot);
                if !finite(p) || !self.view.contains(p) {
                    continue;
                }
                let w = if k == last { 2 } else { 1 };
                chart.draw_series(std::iter::once(Circle::new(p, self.px(r), color.mix(0.16).filled())))?;
                chart.draw_series(std::iter::once(Circle::new(p, self.px(r), color.stroke_width(w))))?;
                let tip = (p.0 + r * f.heading.cos(), p.1 + r * f.heading.sin());
                if let Some((a, b)) = clip_segment(p, tip, &self.view) {
                    chart.draw_series(std::iter::once(PathElement::new(vec![a, b], color.stroke_width(2))))?;
                }
            }
            // The path.
            let pts: Vec<P> = t.frames.iter().map(|f| pt(f.robot)).collect();
            for part in clip_polyline(&pts, &self.view) {
                chart.draw_series(std::iter::once(PathElement::new(part, color.stroke_width(3))))?;
            }
            // Time labels beside a few discs.
            for &k in &self.labelled[i] {
                let f = &t.frames[k];
                let p = pt(f.robot);
                if !finite(p) || !self.view.contains(p) {
                    continue;
                }
                // Beside the disc, across the direction of travel (alternating sides per run).
                let side = if i % 2 == 0 { 1.0 } else { -1.0 };
                let (nx, ny) = (-f.heading.sin() * side, f.heading.cos() * side);
                let (nx, ny) = if nx.is_finite() && ny.is_finite() { (nx, ny) } else { (1.0, 0.0) };
                let (px, py) = chart.backend_coord(&p);
                let off = self.px(r) as f64 + 5.0;
                let (tx, ty) = (px + (nx * off).round() as i32, py - (ny * off).round() as i32);
                let h = if nx > 0.35 {
                    HPos::Left
                } else if nx < -0.35 {
                    HPos::Right
                } else {
                    HPos::Center
                };
                let vpos = if ny > 0.35 {
                    VPos::Bottom
                } else if ny < -0.35 {
                    VPos::Top
                } else {
                    VPos::Center
                };
                let label = format!("{}s", fmt_num(f.time));
                let ink = if n_runs > 1 { color } else { INK };
                draw_label(root, &label, (tx, ty), NOTE_SIZE, &ink, h, vpos)?;
            }
        }
        Ok(())
    }

    fn draw_start_goal(&self, chart: &Chart<'_, '_>, root: &Area<'_>) -> Drawn {
        let top = chart.backend_coord(&(self.view.x0, self.view.y1)).1;
        let bottom = chart.backend_coord(&(self.view.x0, self.view.y0)).1;
        for (p, name) in [(self.start, "start"), (self.goal, "goal")] {
            if !finite(p) || !self.view.contains(p) {
                continue;
            }
            let (x, y) = chart.backend_coord(&p);
            if name == "start" {
                draw_start(root, (x, y))?;
            } else {
                draw_star(root, (x, y), 11.0)?;
            }
            // The goal's name above it, the start's below it (unless that leaves the plot).
            let above = if name == "goal" { y - top > 34 } else { bottom - y < 34 };
            let (ty, v) = if above { (y - 14, VPos::Bottom) } else { (y + 14, VPos::Top) };
            draw_label(root, name, (x, ty), LEGEND_SIZE, &INK, HPos::Center, v)?;
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// Start-position sweep
// ---------------------------------------------------------------------------------------------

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
    view: Rect,
    map: Option<Rect>,
    plot: (u32, u32),
    chart: (u32, u32),
    size: (u32, u32),
    legend: Vec<LegendEntry>,
    tick: f64,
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
        for poly in scenario.obstacles.polygons() {
            content.extend(poly.points().iter().copied().map(pt));
        }
        let map = Rect::from_bounds(scenario.spec.map.bounds);
        let view = map_view(&content, map, 0.0);
        let plot = equal_aspect_plot(&view);
        let chart = chart_size(plot);
        let tick = nice_step(view.width().max(view.height()), 8);
        let mut fig = SweepFigure {
            scenario,
            cells,
            half,
            goal,
            pedestrians,
            view,
            map,
            plot,
            chart,
            size: (0, 0),
            legend: Vec::new(),
            tick,
        };
        fig.legend = fig.legend_entries();
        fig.size = figure_size(chart, legend_size(&fig.legend));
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
        if !self.scenario.obstacles.is_empty() {
            e.push(LegendEntry::new(Swatch::Square(OBSTACLE_FILL, OBSTACLE_EDGE), "obstacle"));
        }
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
        root.fill(&WHITE)?;
        draw_title(root, title, self.size.0)?;
        let (chart_area, legend_area) = layout(root, self.chart);
        let v = self.view;
        let mut chart = build_chart(&chart_area, (v.x0, v.x1), (v.y0, v.y1))?;
        draw_map(&mut chart, self.map, &v, self.tick)?;
        draw_obstacles(&mut chart, self.scenario, &v)?;
        self.draw_cells(&mut chart)?;
        for &p in &self.pedestrians {
            if !v.contains(p) {
                continue;
            }
            let c = chart.backend_coord(&p);
            root.draw(&Circle::new(c, 4, time_color(0.0).filled()))?;
            root.draw(&Circle::new(c, 4, time_color(1.0).stroke_width(1)))?;
        }
        // The percentages last, so that no pedestrian start covers one.
        self.draw_cell_labels(&chart, root)?;
        if finite(self.goal) && v.contains(self.goal) {
            let (x, y) = chart.backend_coord(&self.goal);
            draw_star(root, (x, y), 11.0)?;
            let top = chart.backend_coord(&(v.x0, v.y1)).1;
            let (ty, vpos) = if y - top > 34 { (y - 14, VPos::Bottom) } else { (y + 14, VPos::Top) };
            draw_label(root, "goal", (x, ty), LEGEND_SIZE, &INK, HPos::Center, vpos)?;
        }
        if self.cells.is_empty() {
            let (cx, cy) = chart.backend_coord(&((v.x0 + v.x1) / 2.0, (v.y0 + v.y1) / 2.0));
            let s = text_at(LEGEND_SIZE, &MUTED, HPos::Center, VPos::Center);
            root.draw(&Text::new("no start position".to_string(), (cx, cy), s))?;
        }
        draw_legend(&legend_area, &self.legend, 4)?;
        Ok(())
    }

    /// The cell's fill: the success ramp, grey without episodes.
    fn fill(c: &SweepCell) -> RGBColor {
        c.success_rate().map_or(OUTSIDE_MAP, success_color)
    }

    /// The squares, clipped to the view, with a white edge between neighbours.
    fn draw_cells(&self, chart: &mut Chart<'_, '_>) -> Drawn {
        for c in &self.cells {
            let square = Rect { x0: c.x - self.half, x1: c.x + self.half, y0: c.y - self.half, y1: c.y + self.half };
            let Some(shown) = square.intersect(&self.view) else { continue };
            let corners = [(shown.x0, shown.y0), (shown.x1, shown.y1)];
            chart.draw_series(std::iter::once(Rectangle::new(corners, Self::fill(c).filled())))?;
            chart.draw_series(std::iter::once(Rectangle::new(corners, WHITE.stroke_width(1))))?;
        }
        Ok(())
    }

    /// Each cell's success in its middle, the text sized to the square.
    fn draw_cell_labels(&self, chart: &Chart<'_, '_>, root: &Area<'_>) -> Drawn {
        let side = (2.0 * self.half * self.plot.0 as f64 / self.view.width()).max(1.0);
        let size = (0.5 * side).clamp(8.0, LEGEND_SIZE);
        for c in self.cells.iter().filter(|c| self.view.contains((c.x, c.y))) {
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

// ---------------------------------------------------------------------------------------------
// Line charts
// ---------------------------------------------------------------------------------------------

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
            root.fill(&WHITE)?;
            draw_title(root, title, size.0)?;
            let (chart_area, legend_area) = layout(root, chart_px);
            let (x, y) = self.ranges();
            let mut chart = build_chart(&chart_area, x, y)?;
            if let Some((v, c)) = self.threshold {
                chart.draw_series(std::iter::once(Rectangle::new(
                    [(x.0, y.0), (x.1, v.min(y.1))],
                    c.mix(0.08).filled(),
                )))?;
            }
            draw_mesh(&mut chart, self.x_label, self.y_label, (ticks(x.0, x.1, 10), ticks(y.0, y.1, 8)))?;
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
                        chart.draw_series(std::iter::once(Circle::new(pts[0], 3, l.color.mix(l.alpha).filled())))?;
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
            draw_legend(&legend_area, &self.legend, 4)?;
            Ok(())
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

#[cfg(test)]
mod tests {
    use super::*;
    use socialstar_sim::eval::run_episode;
    use std::path::PathBuf;
    use std::sync::atomic::{AtomicUsize, Ordering};

    fn temp_dir(name: &str) -> PathBuf {
        static N: AtomicUsize = AtomicUsize::new(0);
        let dir = std::env::temp_dir().join(format!(
            "socialstar-report-{}-{}-{}",
            std::process::id(),
            name,
            N.fetch_add(1, Ordering::Relaxed)
        ));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    fn scenario() -> Scenario {
        Scenario::load("paper_s4").unwrap()
    }

    fn trajectory(scenario: &Scenario, seed: u64) -> Trajectory {
        let mut env = socialstar_sim::env::Env::new(scenario.clone(), Default::default()).unwrap();
        let mut p = socialstar_sim::policy::AStarFollow;
        let rec = run_episode(&mut env, &mut p, seed, true).unwrap();
        rec.trajectory.unwrap()
    }

    fn empty(t: &Trajectory) -> Trajectory {
        Trajectory { frames: Vec::new(), planned_path: Vec::new(), human_radii: Vec::new(), ..t.clone() }
    }

    fn without_pedestrians(t: &Trajectory) -> Trajectory {
        let mut t = t.clone();
        t.human_radii.clear();
        for f in &mut t.frames {
            f.humans.clear();
            f.distances.clear();
        }
        t
    }

    /// Reads `path` and checks it looks like a whole SVG document.
    fn read_svg(path: &Path) -> String {
        let s = std::fs::read_to_string(path).unwrap();
        let body = s.trim_start();
        let body = if body.starts_with("<?xml") { &body[body.find("?>").unwrap() + 2..] } else { body };
        assert!(body.trim_start().starts_with("<svg"), "{}", &s[..s.len().min(200)]);
        assert!(s.trim_end().ends_with("</svg>"));
        assert!(!s.contains("NaN"), "NaN in {}", path.display());
        s
    }

    #[test]
    fn trajectory_figure_has_legend_start_and_goal() {
        let sc = scenario();
        let t = trajectory(&sc, 0);
        assert!(!t.frames.is_empty());
        let dir = temp_dir("traj");
        let path = dir.join("nested").join("traj.svg");
        let runs = vec![("A* follow (success)".to_string(), &t)];
        trajectories_svg(&path, "paper_s4, seed 0", &sc, &runs).unwrap();
        let s = read_svg(&path);
        for needle in ["A* follow (success)", "\ngoal\n", "\nstart\n", "x (m)", "y (m)", "paper_s4, seed 0", "s\n"] {
            assert!(s.contains(needle), "missing {needle:?}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn several_runs_get_their_own_legend_entries() {
        let sc = scenario();
        let (a, b) = (trajectory(&sc, 0), trajectory(&sc, 1));
        let dir = temp_dir("multi");
        let runs = vec![("run one".to_string(), &a), ("run two".to_string(), &b)];
        let p = dir.join("t.svg");
        trajectories_svg(&p, "two runs", &sc, &runs).unwrap();
        let s = read_svg(&p);
        assert!(s.contains("run one") && s.contains("run two") && s.contains("goal"));
        let p = dir.join("d.svg");
        distances_svg(&p, "distances", &runs).unwrap();
        let s = read_svg(&p);
        assert!(s.contains("run one") && s.contains("run two") && s.contains("discomfort distance 0.5 m"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn distance_figure_has_one_line_per_pedestrian() {
        let sc = scenario();
        let t = trajectory(&sc, 0);
        let dir = temp_dir("dist");
        let p = dir.join("d.svg");
        distances_svg(&p, "distances", &[("seed 0".to_string(), &t)]).unwrap();
        let s = read_svg(&p);
        for j in 1..=t.human_radii.len() {
            assert!(s.contains(&format!("pedestrian {j}")));
        }
        assert!(s.contains("time (s)") && s.contains("distance to pedestrians (m)"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn empty_inputs_do_not_panic() {
        let sc = scenario();
        let t = trajectory(&sc, 0);
        let (e, np) = (empty(&t), without_pedestrians(&t));
        let mut bare = sc.clone();
        bare.obstacles = socialstar_sim::obstacles::ObstacleSet::new(Vec::new());
        let dir = temp_dir("empty");
        let cases: Vec<Vec<(String, &Trajectory)>> = vec![
            vec![],
            vec![("empty".to_string(), &e)],
            vec![("no pedestrians".to_string(), &np)],
            vec![("empty".to_string(), &e), ("full".to_string(), &t)],
        ];
        for (k, runs) in cases.iter().enumerate() {
            for (m, s) in [&sc, &bare].into_iter().enumerate() {
                let p = dir.join(format!("t{k}-{m}.svg"));
                trajectories_svg(&p, "empty", s, runs).unwrap();
                assert!(read_svg(&p).contains("goal"));
            }
            let p = dir.join(format!("d{k}.svg"));
            distances_svg(&p, "empty", runs).unwrap();
            read_svg(&p);
        }
        let p = dir.join("c0.svg");
        curve_svg(&p, "nothing", "x", "y", &[]).unwrap();
        read_svg(&p);
        let p = dir.join("c1.svg");
        let odd = vec![
            ("empty".to_string(), vec![]),
            ("one".to_string(), vec![(1.0, 1.0)]),
            ("nan".to_string(), vec![(f64::NAN, 1.0), (2.0, f64::INFINITY)]),
        ];
        curve_svg(&p, "odd", "x", "y", &odd).unwrap();
        read_svg(&p);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn curve_figure_smooths_long_series() {
        let dir = temp_dir("curve");
        let p = dir.join("c.svg");
        let long: Vec<(f64, f64)> =
            (0..500).map(|i| (i as f64, (i as f64 / 50.0).sin() + (i % 7) as f64 * 0.1)).collect();
        let short: Vec<(f64, f64)> = (0..10).map(|i| (i as f64 * 50.0, 0.5)).collect();
        let series = vec![("reward".to_string(), long), ("baseline".to_string(), short)];
        curve_svg(&p, "reward", "episode", "return", &series).unwrap();
        let s = read_svg(&p);
        assert!(
            s.contains("reward")
                && s.contains("baseline")
                && s.contains("moving average over")
                && s.contains("25 points")
        );
        assert!(s.contains("episode") && s.contains("return"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn start_sweep_figure_writes_each_cells_success() {
        let sc = Scenario::load("paper_s1").unwrap();
        let cell = |x: f64, y: f64, episodes: usize, successes: usize| SweepCell {
            x,
            y,
            episodes,
            successes,
            collisions: episodes - successes,
            mean_time_s: (successes > 0).then_some(14.0),
        };
        let cells = vec![cell(-1.5, 0.0, 10, 9), cell(0.0, 0.0, 3, 1), cell(1.5, 0.0, 0, 0), cell(f64::NAN, 0.0, 1, 1)];
        let dir = temp_dir("sweep");
        let p = dir.join("sweep.svg");
        start_sweep_svg(&p, "paper_s1: success by start", &sc, &cells, 1.5).unwrap();
        let s = read_svg(&p);
        for needle in ["90%", "33%", "n/a", "100%", "0%", "goal", "pedestrian start", "from that start", "x (m)"] {
            assert!(s.contains(needle), "missing {needle:?}");
        }
        assert!(s.contains("each cell: 0–10 episodes from that start"));
        let p = dir.join("empty.svg");
        start_sweep_svg(&p, "nothing", &sc, &[], 1.0).unwrap();
        assert!(read_svg(&p).contains("no start position"));
        let err = start_sweep_svg(&dir.join("bad.svg"), "bad", &sc, &cells, 0.0).unwrap_err();
        assert!(err.to_string().contains("bad.svg") && err.to_string().contains("cell size"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn errors_name_the_file() {
        let dir = temp_dir("err");
        std::fs::create_dir_all(&dir).unwrap();
        let blocker = dir.join("file");
        std::fs::write(&blocker, "x").unwrap();
        let p = blocker.join("c.svg");
        let err = curve_svg(&p, "t", "x", "y", &[]).unwrap_err();
        assert!(err.to_string().contains("c.svg"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn time_marks_cover_the_episode() {
        assert_eq!(mark_interval(20.0, 0.5), 2.0);
        assert_eq!(mark_interval(0.0, 0.0), 1.0);
        assert_eq!(mark_interval(4.0, 1.1), 2.0);
        assert_eq!(mark_interval(4.0, f64::NAN), 1.0);
        let sc = scenario();
        let t = trajectory(&sc, 0);
        let marks = mark_indices(&t.frames, 2.0);
        assert_eq!(marks[0], 0);
        assert_eq!(*marks.last().unwrap(), t.frames.len() - 1);
        assert!(mark_indices(&[], 2.0).is_empty());
        assert_eq!(tick_label(-0.0, 1.0), "0");
        assert_eq!(tick_label(-0.0001, 0.5), "0");
        assert_eq!(tick_label(2.5, 0.5), "2.5");
        assert_eq!(tick_label(0.30000000000000004, 0.1), "0.3");
        assert_eq!(tick_label(150.0, 50.0), "150");
    }
}
