//! IARL acting: the network's Gaussian over a velocity command `(v_x, v_y)` (world frame),
//! sampled while training and its mean at test time (the reference's `deterministic=True`),
//! clipped to v_pref as the reference's holonomic `clip_action` does. A unicycle robot turns
//! toward the command as far as its turn limit allows ([`Robot::propagate`]).
//!
//! Then the costmap check the Social A* paper describes for SARL* and IARL: a command whose pose
//! [`COSTMAP_HORIZON_S`] ahead lies in an inflated obstacle cell is replaced by a turn in place
//! (a holonomic robot stops). The check changes what the robot does, not what the network
//! learns from: a rollout records the sampled command.

use super::features::{GraphObs, Tracker};
use super::net::{log_prob, GraphBatch, IarlNet, ACTION_DIM};
use super::IarlNetConfig;
use crate::lookahead::robot_of;
use crate::sarl_star::{costmap_blocks, COSTMAP_HORIZON_S, ESCAPE_TURN};
use candle_core::{Device, Result, Tensor};
use rand::Rng;
use rand_distr::StandardNormal;
use socialstar_sim::env::{Observation, World};
use socialstar_sim::policy::Policy;
use socialstar_sim::robot::{Action, Robot};
use socialstar_sim::scenario::Kinematics;

/// What one decision produced, for a rollout.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    /// The command as sampled (what the log-probability is of).
    pub raw: [f32; ACTION_DIM],
    pub log_prob: f32,
    pub value: f32,
    /// What the robot does (clipped, and the costmap check applied).
    pub action: Action,
}

/// The environment command for a raw network command: (v_x, v_y) scaled down to v_pref if
/// faster; a non-finite command is a stop.
pub fn command(raw: [f32; ACTION_DIM], v_pref: f64) -> Action {
    let (vx, vy) = (raw[0] as f64, raw[1] as f64);
    if !(vx.is_finite() && vy.is_finite()) {
        return Action::STOP;
    }
    let norm = vx.hypot(vy);
    let scale = if norm > v_pref { v_pref / norm } else { 1.0 };
    Action::Xy { vx: vx * scale, vy: vy * scale }
}

/// The costmap check: `action` unless it leads into a wall within the horizon, else a turn in
/// place (unicycle) or a stop (holonomic).
pub fn costmap_checked(world: &World, robot: &Robot, action: Action) -> Action {
    if !costmap_blocks(world, robot, action, COSTMAP_HORIZON_S) {
        return action;
    }
    match robot.kinematics {
        Kinematics::Unicycle => Action::Rot { v: 0.0, rotation: ESCAPE_TURN },
        Kinematics::Holonomic => Action::STOP,
    }
}

/// One stream of decisions with its own GRU state and tracker.
pub struct IarlActor {
    tracker: Tracker,
    graph: GraphObs,
    hidden: Tensor,
    starting: bool,
    device: Device,
}

impl IarlActor {
    /// An actor for `net`'s configuration and decisions `dt` apart.
    pub fn new(cfg: &IarlNetConfig, dt: f64, net: &IarlNet, device: &Device) -> Result<Self> {
        Ok(Self {
            tracker: Tracker::new(cfg.clone(), dt),
            graph: GraphObs::default(),
            hidden: net.zero_hidden(1, device)?,
            starting: true,
            device: device.clone(),
        })
    }

    /// A new episode begins with the next decision.
    pub fn reset(&mut self) {
        self.tracker.reset();
        self.starting = true;
    }

    /// The GRU state the next decision starts from (before its reset, if it starts an episode).
    pub fn hidden(&self) -> Result<Vec<f32>> {
        self.hidden.flatten_all()?.to_vec1::<f32>()
    }

    /// Whether the next decision starts an episode.
    pub fn starting(&self) -> bool {
        self.starting
    }

    /// The graph observation of the last decision.
    pub fn graph(&self) -> &GraphObs {
        &self.graph
    }

    /// Builds the graph observation of `obs` into the actor (the next decision reads it).
    pub fn observe(&mut self, obs: &Observation) {
        self.tracker.observe(obs, &mut self.graph);
    }

    /// Decides on the observation last given to [`Self::observe`]: sampled from the Gaussian
    /// with `rng`, or its mean without.
    pub fn decide(
        &mut self,
        net: &IarlNet,
        obs: &Observation,
        world: &World,
        rng: Option<&mut dyn rand::RngCore>,
    ) -> Result<Decision> {
        let batch = self.batch(net)?;
        let start = Tensor::new(&[if self.starting { 1.0f32 } else { 0.0 }], &self.device)?;
        let out = net.step(&batch, &self.hidden, &start)?;
        // Detached: the weights are trainable variables, so the state carries its computation
        // graph, and kept across steps that graph would chain every step of the run (memory
        // without bound, and a stack overflow when it is finally dropped).
        self.hidden = out.hidden.detach();
        self.starting = false;
        let mean = out.mean.flatten_all()?.to_vec1::<f32>()?;
        let raw: [f32; ACTION_DIM] = match rng {
            Some(rng) => {
                let std = net.log_std().exp()?.to_vec1::<f32>()?;
                std::array::from_fn(|i| mean[i] + std[i] * rng.sample::<f32, _>(StandardNormal))
            }
            None => [mean[0], mean[1]],
        };
        let raw_t = Tensor::new(&[raw], &self.device)?;
        let lp = log_prob(&out.mean, net.log_std(), &raw_t)?.to_vec1::<f32>()?[0];
        let value = out.value.to_vec1::<f32>()?[0];
        let action = costmap_checked(world, &robot_of(obs, world), command(raw, obs.v_pref));
        Ok(Decision { raw, log_prob: lp, value, action })
    }

    /// The last observation as a batch of one, cut after its last readable slot (the same
    /// outputs as all slots, [`GraphBatch::of_slots`]; most decisions see few people).
    fn batch(&self, net: &IarlNet) -> Result<GraphBatch> {
        let readable = self.graph.mask.iter().rposition(|m| *m != 0.0).map_or(1, |i| i + 1);
        GraphBatch::of_slots(&[&self.graph], readable, net.config(), &self.device)
    }

    /// V of the observation last given to [`Self::observe`], from the current GRU state (a
    /// rollout's bootstrap); the state is left as it was.
    pub fn value(&self, net: &IarlNet) -> Result<f32> {
        let batch = self.batch(net)?;
        let start = Tensor::new(&[if self.starting { 1.0f32 } else { 0.0 }], &self.device)?;
        net.step(&batch, &self.hidden, &start)?.value.to_vec1::<f32>().map(|v| v[0])
    }
}

/// IARL as a [`Policy`] for evaluation: the Gaussian's mean, with the costmap check.
pub struct IarlPolicy {
    net: IarlNet,
    actor: IarlActor,
}

impl IarlPolicy {
    /// The policy of `net`; each episode's world gives the decision interval.
    pub fn new(net: IarlNet) -> Result<Self> {
        let actor = IarlActor::new(&net.config().clone(), 0.25, &net, &Device::Cpu)?;
        Ok(Self { net, actor })
    }
}

impl Policy for IarlPolicy {
    fn name(&self) -> &str {
        "iarl"
    }

    fn reset(&mut self, _seed: u64, world: &World) {
        self.actor.tracker = Tracker::new(self.net.config().clone(), world.dt);
        self.actor.reset();
    }

    fn act(&mut self, obs: &Observation, world: &World) -> Action {
        self.actor.observe(obs);
        // A network failure is a stop rather than a panic in an evaluation.
        self.actor.decide(&self.net, obs, world, None).map_or(Action::STOP, |d| d.action)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_gru_state_carries_no_graph_across_decisions() {
        let cfg = IarlNetConfig {
            self_attention: 8,
            heads: 2,
            hidden: 8,
            rnn: 4,
            attention: 4,
            embedding: 4,
            ..Default::default()
        };
        let net = IarlNet::new(&cfg, &Device::Cpu).unwrap();
        let scenario = socialstar_sim::scenario::Scenario::load("circle_crossing").unwrap();
        let mut env = socialstar_sim::env::Env::new(scenario, socialstar_sim::env::EnvConfig::default()).unwrap();
        env.reset(0).unwrap();
        let mut actor = IarlActor::new(&cfg, 0.25, &net, &Device::Cpu).unwrap();
        for _ in 0..3000 {
            let obs = env.observation().clone();
            actor.observe(&obs);
            actor.decide(&net, &obs, env.world(), None).unwrap();
        }
        // A chained graph of 3000 steps overflows a small stack when it is dropped.
        std::thread::Builder::new().stack_size(256 * 1024).spawn(move || drop(actor)).unwrap().join().unwrap();
    }

    #[test]
    fn commands_are_clipped_to_v_pref_and_non_finite_ones_stop() {
        let near = |a: Action, x: f64, y: f64| match a {
            Action::Xy { vx, vy } => (vx - x).abs() < 1e-6 && (vy - y).abs() < 1e-6,
            Action::Rot { .. } => false,
        };
        assert!(near(command([0.3, 0.4], 1.0), 0.3, 0.4), "slower than v_pref: unchanged");
        assert!(near(command([3.0, 4.0], 1.0), 0.6, 0.8), "faster: scaled to v_pref");
        assert_eq!(command([f32::NAN, 0.0], 1.0), Action::STOP);
    }
}
