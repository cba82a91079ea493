//! Rollouts: one environment stream that acts with the sampling IARL policy and cuts its
//! experience into fixed-length [`Segment`]s, episodes running on across segment boundaries
//! (the GRU state carries over, and each segment records the state it began with).

use super::features::GraphObs;
use super::net::IarlNet;
use super::policy::IarlActor;
use super::ppo::Segment;
use super::reward::{IarlReward, StepOutcome};
use crate::procedural::{self, ProceduralConfig};
use candle_core::{Device, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use socialstar_sim::env::{Env, EnvConfig, Outcome};
use socialstar_sim::scenario::Scenario;

/// Where a stream's episodes come from.
#[derive(Debug, Clone)]
pub enum Source {
    /// A fresh world of the procedural mix for every episode (training split).
    Procedural(ProceduralConfig),
    /// One scenario, a new seed every episode.
    Fixed(Box<Scenario>),
}

/// How an episode ended, for the training log and the cluster's episode summaries.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeEnd {
    pub outcome: Outcome,
    /// Undiscounted sum of IARL's rewards.
    pub reward: f64,
    /// Σ γ^t r_t with PPO's per-step γ.
    pub discounted: f64,
    pub steps: usize,
    pub scenario: String,
}

/// One environment stream.
pub struct Stream {
    env: Env,
    env_cfg: EnvConfig,
    source: Source,
    rng: ChaCha8Rng,
    actor: IarlActor,
    reward: IarlReward,
    predict_steps: usize,
    gamma: f64,
    episode_reward: f64,
    episode_discounted: f64,
    episode_steps: usize,
    /// Episodes finished since the caller last drained this.
    pub finished: Vec<EpisodeEnd>,
}

impl Stream {
    /// A stream seeded by `seed`, on its first episode; `gamma` discounts the episode returns
    /// it reports.
    pub fn new(
        source: Source,
        env_cfg: EnvConfig,
        net: &IarlNet,
        gamma: f64,
        seed: u64,
    ) -> std::result::Result<Self, String> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let env = Self::episode(&source, env_cfg, &mut rng)?;
        let actor = IarlActor::new(net.config(), env.world().dt, net, &Device::Cpu).map_err(|e| e.to_string())?;
        let mut stream = Self {
            env,
            env_cfg,
            source,
            rng,
            actor,
            reward: IarlReward::default(),
            predict_steps: net.config().predict_steps,
            gamma,
            episode_reward: 0.0,
            episode_discounted: 0.0,
            episode_steps: 0,
            finished: Vec::new(),
        };
        stream.actor.reset();
        stream.actor.observe(stream.env.observation());
        Ok(stream)
    }

    fn episode(source: &Source, cfg: EnvConfig, rng: &mut ChaCha8Rng) -> std::result::Result<Env, String> {
        let scenario = match source {
            Source::Procedural(p) => procedural::sample(p, rng),
            Source::Fixed(s) => (**s).clone(),
        };
        let mut env = Env::new(scenario, cfg).map_err(|e| e.to_string())?;
        env.reset(rng.random()).map_err(|e| e.to_string())?;
        Ok(env)
    }

    /// The next `steps` steps under `net` (policy `version`) as a segment.
    pub fn segment(&mut self, net: &IarlNet, steps: usize, version: u64) -> Result<Segment> {
        let mut seg = Segment {
            hidden0: self.actor.hidden()?,
            obs: Vec::with_capacity(steps),
            starts: Vec::with_capacity(steps),
            actions: Vec::with_capacity(steps),
            log_probs: Vec::with_capacity(steps),
            values: Vec::with_capacity(steps),
            rewards: Vec::with_capacity(steps),
            dones: Vec::with_capacity(steps),
            bootstrap: 0.0,
            version,
        };
        for _ in 0..steps {
            seg.starts.push(if self.actor.starting() { 1.0 } else { 0.0 });
            seg.obs.push(self.actor.graph().clone());
            let obs = self.env.observation().clone();
            let decision = self.actor.decide(net, &obs, self.env.world(), Some(&mut self.rng))?;
            let result = self.env.step(decision.action);
            self.actor.observe(self.env.observation());
            let step = StepOutcome {
                outcome: result.info.outcome,
                d_min: result.info.d_min,
                from: obs.pos,
                to: self.env.robot().pos,
                goal: obs.local_goal,
                dt: self.env.world().dt,
            };
            let reward = self.reward.reward(&step, self.actor.graph(), self.predict_steps);
            let done = result.terminated || result.truncated;
            seg.actions.push(decision.raw);
            seg.log_probs.push(decision.log_prob);
            seg.values.push(decision.value);
            seg.rewards.push(reward as f32);
            seg.dones.push(done);
            self.episode_reward += reward;
            self.episode_discounted += self.gamma.powi(self.episode_steps as i32) * reward;
            self.episode_steps += 1;
            if done {
                self.finished.push(EpisodeEnd {
                    outcome: result.info.outcome,
                    reward: self.episode_reward,
                    discounted: self.episode_discounted,
                    steps: self.episode_steps,
                    scenario: self.env.scenario().spec.name.clone(),
                });
                self.episode_reward = 0.0;
                self.episode_discounted = 0.0;
                self.episode_steps = 0;
                self.env = Self::episode(&self.source, self.env_cfg, &mut self.rng).map_err(candle_core::Error::Msg)?;
                self.actor.reset();
                self.actor.observe(self.env.observation());
            }
        }
        if !seg.dones.last().copied().unwrap_or(true) {
            seg.bootstrap = self.actor.value(net)?;
        }
        Ok(seg)
    }

    /// The graph observation the next decision reads.
    pub fn graph(&self) -> &GraphObs {
        self.actor.graph()
    }
}
