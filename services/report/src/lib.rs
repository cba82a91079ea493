//! socialstar-report: figures (SVG) and tables for evaluations and training runs.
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
//!
//! Every function creates the parent directories of its output and reports failures as a
//! [`ReportError`] naming the file. Empty inputs (no frame, no pedestrian, no obstacle, no
//! series) give an empty but valid figure, never a panic.
//!
//! `cargo run -p socialstar-report --example paper_s4 -- [scenario] [out_dir] [policies]` renders
//! all three for the non-learned baselines.

mod error;
pub mod figures;
mod geom;
mod style;

pub use error::ReportError;
pub use figures::{curve_svg, distances_svg, trajectories_svg, DISCOMFORT_DISTANCE};
