//! The SVG figures: trajectories, distances to pedestrians over time, generic curves, the
//! start-position sweep's heat map, and the paper's method figures: the local goals along the
//! A* path (Fig. 1), the reward around the robot (Fig. 2) and the pedestrians as observed
//! (Fig. 5's noise).
//!
//! Every figure is a chart on the left and a legend panel on the right, so the legend never
//! covers the data ([`axes`]). Trajectory plots and the heat map are map figures ([`map`]) and
//! keep one metre the same length on both axes.

mod axes;
mod heatmap;
mod lines;
mod local_goals;
mod map;
mod observed;
mod reward_map;
#[cfg(test)]
mod tests;
mod trajectory;

use socialstar_sim::Vec2;

use crate::geom::P;

pub use heatmap::start_sweep_svg;
pub use lines::{curve_svg, distances_svg};
pub use local_goals::local_goals_svg;
pub use observed::observed_pedestrians_svg;
pub use reward_map::reward_maps_svg;
pub use trajectory::trajectories_svg;

/// The discomfort distance d_c of the paper (m), drawn in [`distances_svg`].
pub const DISCOMFORT_DISTANCE: f64 = 0.5;

fn pt(v: Vec2) -> P {
    (v.x, v.y)
}

fn finite(p: P) -> bool {
    p.0.is_finite() && p.1.is_finite()
}
