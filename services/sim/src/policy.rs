//! The robot's policy interface and the non-learned policies: `astar-follow` (the A* local goal
//! at v_pref, no social awareness), `orca` and `sfm` (the robot driven by a crowd model toward
//! the local goal). Learned policies (in the agent crate) implement the same trait.

use crate::crowd::orca::{Orca, OrcaParams};
use crate::crowd::sfm::{SfmParams, SocialForce};
use crate::crowd::{Agent, MAX_SUBSTEP};
use crate::env::{Observation, World};
use crate::geometry::{wrap_angle, Vec2};
use crate::grid::DistanceField;
use crate::robot::Action;
use crate::scenario::Kinematics;
use std::sync::Arc;

/// Chooses the robot's action from what it observes.
pub trait Policy {
    /// The policy's name as the command line knows it.
    fn name(&self) -> &str;
    /// Called at the start of every episode with the episode seed.
    fn reset(&mut self, _seed: u64, _world: &World) {}
    /// The action for this decision.
    fn act(&mut self, obs: &Observation, world: &World) -> Action;
}

/// The non-learned policies by name.
pub const BASELINES: [&str; 3] = ["astar-follow", "orca", "sfm"];

/// A non-learned policy by its command-line name.
pub fn baseline(name: &str, orca: OrcaParams, sfm: SfmParams) -> Option<Box<dyn Policy + Send>> {
    match name {
        "astar-follow" => Some(Box::new(AStarFollow)),
        "orca" => Some(Box::new(OrcaPolicy::new(orca))),
        "sfm" => Some(Box::new(SfmPolicy::new(sfm))),
        _ => None,
    }
}

/// The preferred velocity toward the local goal at v_pref, slowing for the final goal so the
/// robot does not overshoot it within one step.
fn preferred_velocity(obs: &Observation, world: &World) -> Vec2 {
    let to = obs.local_goal - obs.pos;
    let dist = to.norm();
    if dist < 1e-9 {
        return Vec2::zeros();
    }
    let speed = obs.v_pref.min(obs.d_g / world.dt).min(obs.v_pref);
    to / dist * speed
}

/// Drives toward `velocity`: a holonomic robot takes it as is; a unicycle turns toward it (as
/// far as one step allows) and drives only when roughly facing it.
fn steer(velocity: Vec2, obs: &Observation, world: &World) -> Action {
    let speed = velocity.norm();
    match world.kinematics {
        Kinematics::Holonomic => Action::Xy { vx: velocity.x, vy: velocity.y },
        Kinematics::Unicycle => {
            if speed < 1e-9 {
                return Action::STOP;
            }
            let err = wrap_angle(velocity.y.atan2(velocity.x) - obs.heading);
            let turn = err.clamp(-world.max_rotation, world.max_rotation);
            Action::Rot { v: speed * (err - turn).cos().max(0.0), rotation: turn }
        }
    }
}

/// Follows the A* local goal at v_pref with no regard for people.
#[derive(Debug, Clone, Copy, Default)]
pub struct AStarFollow;

impl Policy for AStarFollow {
    fn name(&self) -> &str {
        "astar-follow"
    }

    fn act(&mut self, obs: &Observation, world: &World) -> Action {
        steer(preferred_velocity(obs, world), obs, world)
    }
}

fn observed_agents(obs: &Observation, out: &mut Vec<Agent>) {
    out.clear();
    out.extend(obs.humans.iter().map(|h| Agent { pos: h.pos, vel: h.vel, radius: h.radius, v_pref: h.vel.norm() }));
}

/// The robot as an ORCA agent heading for the local goal among the observed pedestrians.
#[derive(Debug, Clone)]
pub struct OrcaPolicy {
    params: OrcaParams,
    /// ORCA with the obstacles of the map whose field it holds. Holding the field, not its
    /// address: a freed field's address can come back for the next layout's, which then ran
    /// among the last layout's walls.
    orca: Option<(Arc<DistanceField>, Orca)>,
    neighbours: Vec<Agent>,
}

impl OrcaPolicy {
    pub fn new(params: OrcaParams) -> Self {
        Self { params, orca: None, neighbours: Vec::new() }
    }
}

impl Policy for OrcaPolicy {
    fn name(&self) -> &str {
        "orca"
    }

    fn act(&mut self, obs: &Observation, world: &World) -> Action {
        // ORCA's obstacle data are built once per map (the field is shared by its episodes).
        if self.orca.as_ref().is_none_or(|(field, _)| !Arc::ptr_eq(field, &world.field)) {
            self.orca = Some((world.field.clone(), Orca::new(self.params, &world.obstacles)));
        }
        let Some((_, orca)) = self.orca.as_mut() else { return Action::STOP };
        observed_agents(obs, &mut self.neighbours);
        let me = Agent { pos: obs.pos, vel: obs.vel, radius: obs.radius, v_pref: obs.v_pref };
        let v = orca.velocity(&me, preferred_velocity(obs, world), &self.neighbours, world.dt);
        steer(v, obs, world)
    }
}

/// The robot moved by the social force toward the local goal, integrated over the step with
/// the pedestrians extrapolated at constant velocity.
#[derive(Debug, Clone)]
pub struct SfmPolicy {
    model: SocialForce,
    neighbours: Vec<Agent>,
}

impl SfmPolicy {
    pub fn new(params: SfmParams) -> Self {
        Self { model: SocialForce::new(params), neighbours: Vec::new() }
    }
}

impl Policy for SfmPolicy {
    fn name(&self) -> &str {
        "sfm"
    }

    fn act(&mut self, obs: &Observation, world: &World) -> Action {
        observed_agents(obs, &mut self.neighbours);
        let preferred = preferred_velocity(obs, world);
        let substeps = (world.dt / MAX_SUBSTEP - 1e-9).ceil().max(1.0) as usize;
        let h = world.dt / substeps as f64;
        let mut me = Agent { pos: obs.pos, vel: obs.vel, radius: obs.radius, v_pref: obs.v_pref };
        for _ in 0..substeps {
            let f = self.model.force(&me, preferred, &self.neighbours, &world.obstacles);
            me.vel += f * h;
            let speed = me.vel.norm();
            if speed > obs.v_pref {
                me.vel *= obs.v_pref / speed;
            }
            me.pos += me.vel * h;
            for n in &mut self.neighbours {
                n.pos += n.vel * h;
            }
        }
        if !me.vel.iter().all(|x| x.is_finite()) {
            return Action::STOP;
        }
        steer(me.vel, obs, world)
    }
}
