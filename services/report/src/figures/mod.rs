//! The SVG figures: trajectories, distances to pedestrians over time, generic curves, and the
//! start-position sweep's heat map.
//!
//! Every figure is a chart on the left and a legend panel on the right, so the legend never
//! covers the data ([`axes`]). Trajectory plots and the heat map are map figures ([`map`]) and
//! keep one metre the same length on both axes.

mod axes;
mod heatmap;
mod lines;
mod map;
#[cfg(test)]
mod tests;
mod trajectory;

use socialstar_sim::Vec2;

use crate::geom::P;

pub use heatmap::start_sweep_svg;
pub use lines::{curve_svg, distances_svg};
pub use trajectory::trajectories_svg;

/// The discomfort distance d_c of the paper (m), drawn in [`distances_svg`].
pub const DISCOMFORT_DISTANCE: f64 = 0.5;

fn pt(v: Vec2) -> P {
    (v.x, v.y)
}

fn finite(p: P) -> bool {
    p.0.is_finite() && p.1.is_finite()
}
