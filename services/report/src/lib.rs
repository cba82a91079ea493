//! socialstar-report: figures (SVG) and tables for evaluations and training runs, and the
//! paper's whole evaluation (`socialstar report`).
//!
//! The figures are written with `plotters`' SVG backend, which emits `<text>` elements and never
//! loads a font, so they render anywhere (browser, `rsvg-convert`, Inkscape) and the crate needs no
//! system library:
//!
//! * [`trajectories_svg`] — the paper's trajectory plots: obstacles, the A* plan, the robot path of
//!   each run with discs at time marks and local goals, pedestrian paths coloured by time, start
//!   and goal, in metres with an equal aspect ratio.
//! * [`distances_svg`] — robot-to-pedestrian edge distance over time with the discomfort distance
//!   (the paper's Figs. 6 and 8).
//! * [`curve_svg`] — a generic line chart (reward curve, Fig. 4) with a moving average for long
//!   series.
//! * [`start_sweep_svg`] — the start-position sweep as a heat map: success from each start cell
//!   (red → yellow → green) over the map with the goal and the pedestrians' starts.
//! * [`local_goals_svg`] — Fig. 1: the A* path with d_g and the local goal g^l at points along
//!   it, from [`method::local_goal_plan`].
//! * [`reward_maps_svg`] — Fig. 2: the reward of a one-step move around the robot per FOV and
//!   local-goal direction, from [`method::reward_maps`].
//! * [`observed_pedestrians_svg`] — Fig. 5's noise: each pedestrian's true path beside the
//!   positions the policy observed.
//!
//! Every function creates the parent directories of its output and reports failures as a
//! [`ReportError`] naming the file. Empty inputs (no frame, no pedestrian, no obstacle, no
//! series) give an empty but valid figure, never a panic.
//!
//! The report itself:
//!
//! * [`comparison`] — runs every policy on the paper's scenarios and circle_crossing (episodes
//!   in parallel, outputs independent of the thread count) and writes Tables 2–5, the summary,
//!   the figures and `index.md`. Policies come in as factories, so this crate needs only the
//!   simulator's `Policy` trait, not the learning code.
//! * [`sweep`] — success over a grid of robot starts in paper_s1 (the paper's "varied between
//!   71% and 96%"), every policy on the same jittered crowds, independent of the thread count.
//! * [`method`] — the data of Figs. 1 and 2, computed with the simulator's planner and reward.
//! * [`paper`] — the paper's published figures (Tables 2–5), transcribed.
//! * [`table`] — a table as markdown and CSV.
//! * [`train_log`] — reading `train_log.csv` for the reward curve.
//!
//! `cargo run -p socialstar-report --example paper_s4 -- [scenario] [out_dir] [policies]` renders
//! all three figures for the non-learned baselines.

pub mod comparison;
mod error;
pub mod figures;
mod files;
mod geom;
mod jobs;
pub mod method;
pub mod paper;
mod style;
pub mod suite;
pub mod sweep;
pub mod table;
pub mod train_log;

pub use error::ReportError;
pub use figures::{
    curve_svg, distances_svg, local_goals_svg, observed_pedestrians_svg, reward_maps_svg, start_sweep_svg,
    trajectories_svg, DISCOMFORT_DISTANCE,
};
