//! ORCA (placeholder signature; being implemented).

use crate::crowd::Agent;
use crate::geometry::Vec2;
use crate::obstacles::ObstacleSet;
use serde::{Deserialize, Serialize};

/// ORCA parameters (CrowdNav's values by default).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OrcaParams {
    pub neighbor_dist: f64,
    pub max_neighbors: usize,
    pub time_horizon: f64,
    pub time_horizon_obst: f64,
}

impl Default for OrcaParams {
    fn default() -> Self {
        Self { neighbor_dist: 10.0, max_neighbors: 10, time_horizon: 5.0, time_horizon_obst: 5.0 }
    }
}

/// ORCA with its obstacle data and scratch buffers.
#[derive(Debug, Clone)]
pub struct Orca {
    params: OrcaParams,
}

impl Orca {
    pub fn new(params: OrcaParams, _obstacles: &ObstacleSet) -> Self {
        Self { params }
    }

    /// Plans a new velocity for every agent and moves it by `dt`.
    pub fn step(&mut self, agents: &mut [Agent], preferred: &[Vec2], _others: &[Agent], dt: f64) {
        let _ = self.params;
        for (a, v) in agents.iter_mut().zip(preferred) {
            a.vel = *v;
            a.pos += a.vel * dt;
        }
    }
}
