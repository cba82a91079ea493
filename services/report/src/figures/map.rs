//! The map figures' common ground, shared by the trajectory plots and the start sweep's heat map:
//! the view zoomed to what must be seen at one scale on both axes, the map with its mesh and
//! border, the obstacles, and the goal and pedestrian-start markers.

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};
use socialstar_sim::scenario::Scenario;

use super::axes::{chart_size, draw_frame, draw_mesh, Chart};
use super::{finite, pt};
use crate::geom::{clip_polygon, clip_polyline, nice_step, tick_count, Rect, P};
use crate::style::*;

/// Pixels of the longer side of a map plot.
const MAP_PLOT_LONG: f64 = 640.0;

/// Where a map figure looks and how large it draws it.
pub(super) struct MapFrame {
    pub view: Rect,
    /// The scenario's map bounds, when it has valid ones.
    pub map: Option<Rect>,
    /// The plot in px, one scale on both axes.
    pub plot: (u32, u32),
    /// The chart area in px (plot and axes).
    pub chart: (u32, u32),
    /// The mesh step (m).
    pub tick: f64,
}

impl MapFrame {
    /// The frame around `content` and `scenario`'s obstacles, with `extra_margin` m beyond the
    /// usual margin.
    pub fn new(scenario: &Scenario, mut content: Vec<P>, extra_margin: f64) -> Self {
        for poly in scenario.obstacles.polygons() {
            content.extend(poly.points().iter().copied().map(pt));
        }
        let map = Rect::from_bounds(scenario.spec.map.bounds);
        let view = map_view(&content, map, extra_margin);
        let plot = equal_aspect_plot(&view);
        let chart = chart_size(plot);
        let tick = nice_step(view.width().max(view.height()), 8);
        MapFrame { view, map, plot, chart, tick }
    }

    /// Draws the figure's frame, the map and `scenario`'s obstacles, then hands the chart and
    /// the legend area to `body` for what goes on top.
    pub fn draw<'b>(
        &self,
        root: &Area<'b>,
        title: &str,
        width: u32,
        scenario: &Scenario,
        body: impl FnOnce(&mut Chart<'_, 'b>, &Area<'b>) -> Drawn,
    ) -> Drawn {
        let v = self.view;
        draw_frame(root, title, width, self.chart, ((v.x0, v.x1), (v.y0, v.y1)), |chart, legend_area| {
            draw_map(chart, self.map, &v, self.tick)?;
            draw_obstacles(chart, scenario, &v)?;
            body(chart, legend_area)
        })
    }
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

/// The plot size (px) of `view` at one scale on both axes, the longer side [`MAP_PLOT_LONG`].
fn equal_aspect_plot(view: &Rect) -> (u32, u32) {
    let scale = MAP_PLOT_LONG / view.width().max(view.height());
    ((view.width() * scale).round() as u32, (view.height() * scale).round() as u32)
}

/// A marker's name centred above `(x, y)` (pixels) or below it.
pub(super) fn draw_marker_name(root: &Area<'_>, name: &str, (x, y): (i32, i32), above: bool) -> Drawn {
    let (ty, v) = if above { (y - 14, VPos::Bottom) } else { (y + 14, VPos::Top) };
    draw_label(root, name, (x, ty), LEGEND_SIZE, &INK, HPos::Center, v)
}

/// The goal star with its name above it (below it when the plot's top is too close), if the
/// goal is in view.
pub(super) fn draw_goal(chart: &Chart<'_, '_>, root: &Area<'_>, goal: P, view: &Rect) -> Drawn {
    if !finite(goal) || !view.contains(goal) {
        return Ok(());
    }
    let (x, y) = chart.backend_coord(&goal);
    draw_star(root, (x, y), 11.0)?;
    let top = chart.backend_coord(&(view.x0, view.y1)).1;
    draw_marker_name(root, "goal", (x, y), y - top > 34)
}

/// The legend's obstacle row, for a scenario that has obstacles.
pub(super) fn obstacle_entry(scenario: &Scenario) -> Option<LegendEntry> {
    (!scenario.obstacles.is_empty()).then(|| LegendEntry::new(Swatch::Square(OBSTACLE_FILL, OBSTACLE_EDGE), "obstacle"))
}

/// A pedestrian's start: a light dot with a dark ring (pixels).
pub(super) fn draw_pedestrian_start(root: &Area<'_>, c: (i32, i32)) -> Drawn {
    root.draw(&Circle::new(c, 4, time_color(0.0).filled()))?;
    root.draw(&Circle::new(c, 4, time_color(1.0).stroke_width(1)))?;
    Ok(())
}
