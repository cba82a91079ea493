//! socialstar-sim: the simulated world of Social A*.
//!
//! A synchronous, seeded library (no network, no async): disc agents, Social-Force and ORCA
//! pedestrians, a unicycle or holonomic robot, static obstacles, an inflated occupancy grid with
//! A* and a goal-rooted distance field, the observation and reward of the paper, and scenario
//! files. The same scenario, policy and seed always give the same trajectory.

pub mod crowd;
pub mod geometry;
pub mod obstacles;

pub use geometry::Vec2;
pub mod env;
pub mod eval;
pub mod families;
pub mod grid;
pub mod policy;
pub mod robot;
pub mod scenario;
