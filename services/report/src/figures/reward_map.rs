//! Fig. 2: the reward's distribution around the robot — a polar heat map per FOV (rows) and
//! local-goal direction (columns) of the reward of a one-step move in each direction at each
//! speed, with the local goal's direction and the FOV on either side of it.

use std::f64::consts::{FRAC_PI_3, FRAC_PI_6};
use std::path::Path;

use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};

use super::axes::{render, tick_label, Chart, TITLE_H};
use crate::error::ReportError;
use crate::method::{RewardMaps, RewardPanel};
use crate::style::*;

/// Pixels of each panel's square plot.
const PANEL_PLOT: u32 = 210;
const PANEL_MARGIN: u32 = 6;
const PANEL_CAPTION: u32 = 28;
const PANEL_X_LABELS: u32 = 26;
const PANEL_Y_LABELS: u32 = 40;
/// The local goal's red, as in Fig. 1.
const LOCAL_GOAL: RGBColor = RGBColor(214, 39, 40);

/// Writes Fig. 2 to `path` (SVG): one polar heat map per panel of `maps`, FOV by FOV in rows
/// and local-goal direction in columns, on one colour scale (blue: punishment, yellow: reward).
pub fn reward_maps_svg(path: &Path, title: &str, maps: &RewardMaps) -> Result<(), ReportError> {
    let fig = RewardFigure::new(maps);
    render(path, fig.size, |root| fig.draw(root, title))
}

/// An angle as the paper writes it: π/6, π/3, else radians ("−2 rad").
pub(crate) fn angle_label(a: f64) -> String {
    if (a - FRAC_PI_6).abs() < 1e-12 {
        "π/6".into()
    } else if (a - FRAC_PI_3).abs() < 1e-12 {
        "π/3".into()
    } else {
        format!("{} rad", fmt_num(a)).replace('-', "−")
    }
}

struct RewardFigure<'m> {
    maps: &'m RewardMaps,
    columns: usize,
    /// The colour scale's ends: the lowest (≤ 0) and highest (≥ 0) reward over every panel.
    lo: f64,
    hi: f64,
    panel: (u32, u32),
    size: (u32, u32),
    legend: Vec<LegendEntry>,
}

impl<'m> RewardFigure<'m> {
    fn new(maps: &'m RewardMaps) -> Self {
        let rewards = maps.panels.iter().flat_map(|p| &p.cells).map(|c| c.reward).filter(|r| r.is_finite());
        let (lo, hi) = rewards.fold((0.0f64, 0.0f64), |(lo, hi), r| (lo.min(r), hi.max(r)));
        let columns = maps.panels.iter().filter(|p| p.fov == maps.panels[0].fov).count().max(1);
        let rows = maps.panels.len().div_ceil(columns).max(1);
        let panel = (
            PANEL_PLOT + PANEL_Y_LABELS + 2 * PANEL_MARGIN,
            PANEL_PLOT + PANEL_X_LABELS + PANEL_CAPTION + 2 * PANEL_MARGIN,
        );
        let mut fig = RewardFigure { maps, columns, lo, hi, panel, size: (0, 0), legend: Vec::new() };
        fig.legend = fig.legend_entries();
        let (lw, lh) = legend_size(&fig.legend);
        let grid = (panel.0 * columns as u32, panel.1 * rows as u32);
        fig.size = (grid.0 + lw + 12, TITLE_H + grid.1.max(lh + 8));
        fig
    }

    /// `r` on the colour ramp: negative rewards on the blue half scaled to the lowest, positive
    /// on the yellow half scaled to the highest, so that each half uses its whole range.
    fn t(&self, r: f64) -> f64 {
        if r >= 0.0 {
            if self.hi > 0.0 {
                0.5 + 0.5 * r / self.hi
            } else {
                0.5
            }
        } else if self.lo < 0.0 {
            0.5 - 0.5 * r / self.lo
        } else {
            0.5
        }
    }

    fn legend_entries(&self) -> Vec<LegendEntry> {
        let m = self.maps;
        let mut e = vec![LegendEntry::new(Swatch::None, "reward of the step (Eq. 9)")];
        for (r, what) in
            [(self.hi, " (reward)"), (self.hi / 2.0, ""), (0.0, ""), (self.lo / 2.0, ""), (self.lo, " (punishment)")]
        {
            let label = format!("{}{what}", tick_label(r, 0.1)).replace('-', "−");
            e.push(LegendEntry::new(Swatch::Square(reward_color(self.t(r)), MUTED), label));
        }
        e.push(LegendEntry::new(Swatch::Star(LOCAL_GOAL), "direction of the local goal g^l"));
        e.push(LegendEntry::new(Swatch::Dashed(INK), "that direction ± FOV"));
        e.push(LegendEntry::note(format!(
            "Each cell: the reward of one step of Δt = {} s in that direction at that speed (0 to v_pref = {} m/s), \
             ending facing its direction of motion, with g^l {} m away, no pedestrian near and the goal far",
            m.dt,
            m.v_pref,
            fmt_num(m.goal_distance)
        )));
        e.push(LegendEntry::note(
            "The robot is at the centre facing right; the axes are the step's velocity in its frame (m/s)",
        ));
        e.push(LegendEntry::note(format!(
            "α = {}, T = {} s",
            fmt_num(m.reward.alpha),
            fmt_num(m.reward.progress_time)
        )));
        e
    }

    fn draw(&self, root: &Area<'_>, title: &str) -> Drawn {
        root.fill(&WHITE)?;
        draw_title(root, title, self.size.0)?;
        let (_, body) = root.split_vertically(TITLE_H);
        let (grid, legend_area) = body.split_horizontally(self.panel.0 * self.columns as u32);
        for (k, panel) in self.maps.panels.iter().enumerate() {
            let (row, col) = (k / self.columns, k % self.columns);
            let (x, y) = ((col as u32 * self.panel.0) as i32, (row as u32 * self.panel.1) as i32);
            let area = grid.clone().shrink((x, y), self.panel);
            let letter = (b'a' + row as u8) as char;
            self.draw_panel(root, &area, panel, letter)?;
        }
        if self.maps.panels.is_empty() {
            let s = text_at(LEGEND_SIZE, &MUTED, HPos::Center, VPos::Center);
            grid.draw(&Text::new("no panel".to_string(), (self.panel.0 as i32 / 2, 60), s))?;
        }
        draw_legend(&legend_area, &self.legend, 4)
    }

    /// Draws `panel` in `area`; marks in pixels go on `root`, which `backend_coord` is relative to.
    fn draw_panel(&self, root: &Area<'_>, area: &Area<'_>, panel: &RewardPanel, letter: char) -> Drawn {
        let v = self.maps.v_pref;
        let span = 1.12 * v;
        let caption = format!("({letter}) FOV {}, g^l at {}", angle_label(panel.fov), angle_label(panel.goal_angle));
        let mut chart = ChartBuilder::on(area)
            .caption(caption, text(LEGEND_SIZE, &INK))
            .margin(PANEL_MARGIN)
            .x_label_area_size(PANEL_X_LABELS)
            .y_label_area_size(PANEL_Y_LABELS)
            .build_cartesian_2d(-span..span, -span..span)?;
        let step = crate::geom::nice_step(2.0 * v, 4);
        let n = crate::geom::tick_count(-span, span, step);
        let fmt = move |x: &f64| tick_label(*x, step);
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(n)
            .y_labels(n)
            .x_label_formatter(&fmt)
            .y_label_formatter(&fmt)
            .label_style(text(NOTE_SIZE, &INK))
            .axis_style(MUTED.stroke_width(1))
            .draw()?;
        self.draw_cells(&mut chart, panel)?;
        let polar = |d: f64, s: f64| (s * d.cos(), s * d.sin());
        let rim: Vec<(f64, f64)> = (0..=96).map(|k| polar(k as f64 * std::f64::consts::TAU / 96.0, v)).collect();
        chart.draw_series(std::iter::once(PathElement::new(rim, MUTED.stroke_width(1))))?;
        for side in [-1.0, 1.0] {
            let ray = vec![(0.0, 0.0), polar(panel.goal_angle + side * panel.fov, 1.06 * v)];
            chart.draw_series(std::iter::once(DashedPathElement::new(ray, 5, 4, INK.stroke_width(2))))?;
        }
        let tip = polar(panel.goal_angle, 1.06 * v);
        chart.draw_series(std::iter::once(PathElement::new(vec![(0.0, 0.0), tip], LOCAL_GOAL.stroke_width(2))))?;
        draw_small_star(root, chart.backend_coord(&tip), LOCAL_GOAL)?;
        // The robot and its heading (+x).
        let centre = chart.backend_coord(&(0.0, 0.0));
        root.draw(&Circle::new(centre, 4, INK.filled()))?;
        let ahead = chart.backend_coord(&(0.35 * v, 0.0));
        root.draw(&PathElement::new(vec![centre, ahead], INK.stroke_width(2)))?;
        Ok(())
    }

    /// The cells as polygons (5° chords make the arcs), each coloured by its reward.
    fn draw_cells(&self, chart: &mut Chart<'_, '_>, panel: &RewardPanel) -> Drawn {
        let polar = |d: f64, s: f64| (s * d.cos(), s * d.sin());
        let cells = panel.cells.iter().filter(|c| c.reward.is_finite()).map(|c| {
            let corners = vec![polar(c.dir0, c.v0), polar(c.dir0, c.v1), polar(c.dir1, c.v1), polar(c.dir1, c.v0)];
            Polygon::new(corners, reward_color(self.t(c.reward)).filled())
        });
        chart.draw_series(cells)?;
        Ok(())
    }
}
