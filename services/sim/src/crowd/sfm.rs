//! Social Force Model (placeholder signature; being implemented).

use crate::crowd::Agent;
use crate::geometry::Vec2;
use crate::obstacles::ObstacleSet;
use serde::{Deserialize, Serialize};

/// Social-force parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SfmParams {
    /// Relaxation time toward the preferred velocity (s).
    pub relaxation_time: f64,
}

impl Default for SfmParams {
    fn default() -> Self {
        Self { relaxation_time: 0.5 }
    }
}

/// The social force model with its scratch buffers.
#[derive(Debug, Clone)]
pub struct SocialForce {
    params: SfmParams,
}

impl SocialForce {
    pub fn new(params: SfmParams) -> Self {
        Self { params }
    }

    /// Advances `agents` by one sub-step `dt`.
    pub fn step(
        &mut self,
        agents: &mut [Agent],
        preferred: &[Vec2],
        _groups: &[Option<u32>],
        _others: &[Agent],
        _obstacles: &ObstacleSet,
        dt: f64,
    ) {
        for (a, v) in agents.iter_mut().zip(preferred) {
            a.vel += (v - a.vel) * (dt / self.params.relaxation_time);
            a.pos += a.vel * dt;
        }
    }
}
