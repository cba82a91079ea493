//! The simulation thread: K environments stepped in turn with the policy (or the demonstrator),
//! in three parts with one job each: the [`Throttle`] that keeps the policy's steps within
//! reach of the learner, the step of one environment ([`Slot::step`]), and the [`Outbox`]
//! that publishes transitions in batches.

use crate::{demonstration, Inbox, WorkerConfig, WorkerMetrics};
use anyhow::{Context, Result};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use socialstar_agent::dqn::Network;
use socialstar_agent::features::FeatureLayout;
use socialstar_agent::policy::ValuePolicy;
use socialstar_agent::procedural;
use socialstar_agent::replay::NStep;
use socialstar_proto::{self as proto, EpisodeSummary, TransitionBatch, TransitionItem};
use socialstar_sim::env::{Env, JointState};
use socialstar_sim::policy::{baseline, Policy};
use socialstar_sim::scenario::Scenario;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Where encoded messages go (a Zenoh publisher in the service, a vector in tests).
pub(crate) type Sink<'a> = &'a mut dyn FnMut(&[u8]) -> Result<()>;

/// At most `ratio` policy steps per learner update, counted from the first update this worker
/// hears of, in the learner's global step count, with `slack` steps of head start. Without it
/// the workers outrun the learner and a budget in environment steps buys few updates.
pub(crate) struct Throttle {
    ratio: f64,
    slack: f64,
    /// (global steps, learner updates) when this worker first heard of a learner update.
    origin: Option<(u64, u64)>,
}

impl Throttle {
    pub(crate) fn new(ratio: f64, slack: usize) -> Self {
        Self { ratio, slack: slack.max(1) as f64, origin: None }
    }

    /// The condition on the learner's update count that lets the next policy step go, `steps`
    /// global steps into the run with `updates` made so far. `None` while there is nothing to
    /// wait for: no ratio, or no update yet (the learner starts only once the replay holds
    /// `min_size` transitions, which the workers must first deliver).
    pub(crate) fn gate(&mut self, steps: u64, updates: u64) -> Option<impl Fn(u64) -> bool> {
        if self.ratio <= 0.0 || updates == 0 {
            return None;
        }
        let (s0, u0) = *self.origin.get_or_insert((steps, updates));
        let taken = steps.saturating_sub(s0) as f64;
        let (slack, ratio) = (self.slack, self.ratio);
        Some(move |u: u64| taken <= slack + ratio * u.saturating_sub(u0) as f64)
    }
}

/// Transitions waiting to be published, as one batch stamped with the policy version and ε that
/// acted when it began.
pub(crate) struct Outbox {
    batch: TransitionBatch,
    buf: Vec<u8>,
    limit: usize,
}

impl Outbox {
    pub(crate) fn new(worker: &str, limit: usize) -> Self {
        let batch = TransitionBatch { worker: worker.to_owned(), policy_version: 0, epsilon: 1.0, items: Vec::new() };
        Self { batch, buf: Vec::new(), limit }
    }

    /// Stamps an empty batch with what acts next; a batch begun keeps its stamp.
    pub(crate) fn stamp(&mut self, version: u64, epsilon: f64) {
        if self.batch.items.is_empty() {
            self.batch.policy_version = version;
            self.batch.epsilon = epsilon as f32;
        }
    }

    /// Publishes the batch when it is full, or at an episode's end when it holds anything;
    /// returns how many transitions went.
    pub(crate) fn flush(&mut self, episode_done: bool, sink: Sink) -> Result<usize> {
        let n = self.batch.items.len();
        if n < self.limit && !(episode_done && n > 0) {
            return Ok(0);
        }
        proto::encode_into(&self.batch, &mut self.buf);
        sink(&self.buf)?;
        self.batch.items.clear();
        Ok(n)
    }
}

/// A demonstration episode's transitions, each with its Monte-Carlo return G_t = r_t + γ G_{t+1}
/// (`discount` per step) as a terminal reward.
pub(crate) fn monte_carlo(demo: Vec<(JointState, f64, f32)>, discount: f64, episode: u64) -> Vec<TransitionItem> {
    let mut g = 0.0;
    let mut items: Vec<TransitionItem> = Vec::with_capacity(demo.len());
    for (t, (state, r, dt)) in demo.into_iter().enumerate().rev() {
        g = r + discount * g;
        items.push(TransitionItem { episode, step: t as u32, transition: demonstration(state, g, dt) });
    }
    items.reverse();
    items
}

/// One environment with its episode in progress.
struct Slot {
    env: Env,
    scenario_rng: ChaCha8Rng,
    fixed: bool,
    episode: u64,
    step: u32,
    discounted: f64,
    total: f64,
    weight: f64,
    /// Whether this episode is a demonstration.
    demonstrating: bool,
    /// Demonstrator mode: (J_t, r_t, Δt) of the episode so far.
    demo: Vec<(JointState, f64, f32)>,
    /// The episode's transitions made n-step (`agent.dqn.n_step`) before they are published.
    n_step: NStep,
}

/// What acts in a slot: the learned policy or the demonstrator, and how states are laid out.
struct Actors<'a> {
    policy: ValuePolicy,
    demonstrator: Box<dyn Policy>,
    layout: FeatureLayout,
    observed: usize,
    metrics: &'a WorkerMetrics,
    /// Reused state buffers (J_t and J_{t+1}).
    js: JointState,
    js_next: JointState,
}

impl Slot {
    /// One decision and environment step; its transitions go to `outbox` (n-step TD, or the
    /// whole demonstration with its returns when it ends). True when the episode ended.
    fn step(&mut self, actors: &mut Actors<'_>, outbox: &mut Outbox) -> bool {
        let env = &mut self.env;
        actors.layout.observe(env.observation(), env.world().kinematics, actors.observed, &mut actors.js);
        let started = Instant::now();
        let (index, action) = if self.demonstrating {
            (0, actors.demonstrator.act(env.observation(), env.world()))
        } else {
            actors.policy.select(env.observation(), env.world())
        };
        actors.metrics.decision_seconds.observe(started.elapsed().as_secs_f64());
        let step = env.step(action);
        actors.metrics.env_steps.inc();
        let dt = env.world().dt as f32;
        self.discounted += self.weight * step.reward;
        self.total += step.reward;
        self.weight *= env.world().step_discount();
        if self.demonstrating {
            self.demo.push((actors.js.clone(), step.reward, dt));
        } else {
            actors.layout.observe(env.observation(), env.world().kinematics, actors.observed, &mut actors.js_next);
            let transition = socialstar_agent::replay::transition(&actors.js, index, &step, &actors.js_next, dt as f64);
            let (episode, items) = (self.episode, &mut outbox.batch.items);
            self.n_step.push(self.step, transition, |step, transition| {
                items.push(TransitionItem { episode, step, transition })
            });
        }
        self.step += 1;
        let done = step.terminated || step.truncated;
        if done && self.demonstrating {
            let discount = env.world().step_discount();
            outbox.batch.items.extend(monte_carlo(std::mem::take(&mut self.demo), discount, self.episode));
        }
        done
    }

    /// [`Slot::step`], with a panic in the simulator or a policy caught: the episode in
    /// progress is abandoned (its pending n-step and demonstration transitions dropped; those
    /// already published were whole) and the panic's message returned, so one bad layout costs
    /// an episode, not the worker.
    fn step_guarded(&mut self, actors: &mut Actors<'_>, outbox: &mut Outbox) -> Result<bool, String> {
        // Unwind safety: on a panic everything the step touched mid-way is discarded or reset
        // before its next use (the slot's episode state here, the environment and the policy by
        // the next episode's reset); the batch holds only items pushed whole.
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| self.step(actors, outbox))).map_err(|cause| {
            self.n_step.clear();
            self.demo.clear();
            let text = cause
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| cause.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "a panic without a message".into());
            format!(
                "{text} (scenario {:?}, episode {}, step {})",
                self.env.scenario().spec.name,
                self.episode,
                self.step
            )
        })
    }

    /// The summary of the episode that just ended.
    fn summary(&self, worker: &str, policy_version: u64) -> EpisodeSummary {
        EpisodeSummary {
            worker: worker.to_owned(),
            episode: self.episode,
            outcome: self.env.outcome(),
            discounted_return: self.discounted,
            total_reward: self.total,
            steps: self.step,
            policy_version,
            scenario: self.env.scenario().spec.name.clone(),
            demonstration: self.demonstrating,
        }
    }
}

/// Abandoned episodes in a row after which the worker gives up (see [`Slot::step_guarded`]).
const MAX_PANICS_IN_A_ROW: u32 = 20;

/// The simulation loop of the blocking thread.
pub(crate) fn simulate(
    cfg: &WorkerConfig,
    inbox: &Inbox,
    stop: &AtomicBool,
    metrics: &WorkerMetrics,
    publish_transitions: Sink,
    publish_episode: Sink,
) -> Result<()> {
    let a = &cfg.agent;
    let n = cfg.env.observed_humans;
    let seed = crate::mix(cfg.seed, &cfg.id);
    let layout = a.network.layout;
    let scratch = Network::new(&a.network, &socialstar_agent::Device::Cpu, seed)?;
    let policy = ValuePolicy::from_network(layout.policy_name(), &scratch, a.actions.clone(), n, a.dqn.reward_scale)?;
    let demonstrator = baseline("orca", cfg.env.orca, cfg.env.sfm).context("the ORCA demonstrator")?;
    let mut actors = Actors {
        policy,
        demonstrator,
        layout,
        observed: n,
        metrics,
        js: JointState::default(),
        js_next: JointState::default(),
    };
    let demonstrates = |started: u64| cfg.settings.demonstrator || started < cfg.settings.demonstration_episodes;
    let fixed = cfg.settings.scenario.as_deref().map(Scenario::load).transpose()?;
    let mut slots = Vec::new();
    for k in 0..cfg.settings.envs {
        let mut scenario_rng = ChaCha8Rng::seed_from_u64(seed ^ (k as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15));
        let scenario = fixed.clone().unwrap_or_else(|| procedural::sample(&a.train.procedural, &mut scenario_rng));
        let mut env = Env::new(scenario, cfg.env)?;
        env.reset(seed.wrapping_add(k as u64))?;
        slots.push(Slot {
            env,
            scenario_rng,
            fixed: fixed.is_some(),
            episode: 0,
            step: 0,
            discounted: 0.0,
            total: 0.0,
            weight: 1.0,
            demonstrating: demonstrates(k as u64),
            demo: Vec::new(),
            n_step: NStep::new(a.dqn.n_step, cfg.env.gamma),
        });
    }
    let (mut version, mut global_steps, mut learner_updates) = (0u64, 0u64, 0u64);
    let mut throttle = Throttle::new(cfg.settings.steps_per_update(a.train.updates_per_step), a.train.warmup);
    let mut outbox = Outbox::new(&cfg.id, cfg.settings.publish_batch);
    let mut buf = Vec::new();
    let mut finished = 0u64;
    let mut next_episode = cfg.settings.envs as u64;
    let mut panics_in_a_row = 0u32;
    while !stop.load(Ordering::Relaxed) {
        for slot in slots.iter_mut() {
            if !slot.demonstrating {
                // Imitation then TD: the first policy episode waits for the learner's regression.
                if cfg.settings.demonstration_episodes > 0 {
                    let need = cfg.settings.demonstration_updates;
                    wait_for_learner(inbox, stop, metrics, &mut learner_updates, |u| u >= need);
                }
                if let Some(ready) = throttle.gate(global_steps, learner_updates) {
                    wait_for_learner(inbox, stop, metrics, &mut learner_updates, ready);
                }
                if stop.load(Ordering::Relaxed) {
                    break;
                }
            }
            if let Some(w) = inbox.weights.lock().ok().and_then(|mut s| s.take()) {
                actors.policy.set_weights(&w.net);
                version = w.header.version;
                global_steps = w.header.env_steps;
                learner_updates = learner_updates.max(w.header.learner_step);
                metrics.weights_version.set(version as i64);
                metrics.weights_epoch.set(w.header.epoch as i64);
                metrics.weights_latency_seconds.observe(w.header.age_seconds());
            }
            let epsilon = a.train.epsilon.at(global_steps);
            outbox.stamp(version, epsilon);
            actors.policy.epsilon = epsilon;
            actors.policy.safe_exploration = a.train.epsilon.safe;
            let stepped = slot.step_guarded(&mut actors, &mut outbox);
            metrics.heartbeat.beat();
            global_steps += 1;
            let done = *stepped.as_ref().unwrap_or(&true);
            let sent = outbox.flush(done, publish_transitions)?;
            metrics.transitions_published.inc_by(sent as u64);
            if !done {
                continue;
            }
            match stepped {
                Ok(_) => {
                    panics_in_a_row = 0;
                    let summary = slot.summary(&cfg.id, version);
                    metrics.episodes.with_label_values(&[summary.outcome.label()]).inc();
                    proto::encode_into(&summary, &mut buf);
                    publish_episode(&buf)?;
                }
                Err(why) => {
                    metrics.sim_panics.inc();
                    panics_in_a_row += 1;
                    tracing::error!(worker = %cfg.id, "episode abandoned: the simulation panicked: {why}");
                    // A panic on every layout is a broken build, not a bad layout: stop and say so.
                    anyhow::ensure!(
                        panics_in_a_row < MAX_PANICS_IN_A_ROW,
                        "the simulation panicked in {MAX_PANICS_IN_A_ROW} episodes in a row, the last: {why}"
                    );
                }
            }
            finished += 1;
            if cfg.settings.max_episodes > 0 && finished >= cfg.settings.max_episodes {
                return Ok(());
            }
            slot.episode = next_episode;
            slot.demonstrating = demonstrates(next_episode);
            next_episode += 1;
            if !slot.fixed {
                slot.env = Env::new(procedural::sample(&a.train.procedural, &mut slot.scenario_rng), cfg.env)?;
            }
            slot.env.reset(seed.wrapping_mul(31).wrapping_add(slot.episode))?;
            Policy::reset(&mut actors.policy, seed.wrapping_add(slot.episode), slot.env.world());
            (slot.step, slot.discounted, slot.total, slot.weight) = (0, 0.0, 0.0, 1.0);
        }
    }
    Ok(())
}

/// Blocks until `ready(learner updates)` or shutdown, reading the learner's update count from
/// the newest weights in the inbox (without taking them). Timed, so that a shutdown is noticed
/// while no weights arrive.
fn wait_for_learner(
    inbox: &Inbox,
    stop: &AtomicBool,
    metrics: &WorkerMetrics,
    updates: &mut u64,
    ready: impl Fn(u64) -> bool,
) {
    while !ready(*updates) && !stop.load(Ordering::Relaxed) {
        metrics.heartbeat.beat();
        let Ok(guard) = inbox.weights.lock() else { return };
        if let Some(w) = guard.as_ref() {
            *updates = (*updates).max(w.header.learner_step);
            if ready(*updates) {
                return;
            }
        }
        let _ = inbox.arrived.wait_timeout(guard, Duration::from_millis(200));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use socialstar_proto::TransitionBatch;
    use socialstar_sim::env::{Observation, World};
    use socialstar_sim::robot::Action;

    /// A demonstrator that panics on its `after`-th decision, as a simulator bug would.
    struct PanicsAt {
        after: u32,
        orca: Box<dyn Policy + Send>,
    }

    impl Policy for PanicsAt {
        fn name(&self) -> &str {
            "panics-at"
        }
        fn act(&mut self, obs: &Observation, world: &World) -> Action {
            self.after = self.after.checked_sub(1).expect("a bug in the simulation");
            self.orca.act(obs, world)
        }
    }

    #[test]
    fn a_panic_in_an_episode_abandons_it_and_the_slot_steps_on() {
        let a = socialstar_agent::train::AgentConfig::default();
        let env_cfg = socialstar_sim::env::EnvConfig::default();
        let net = Network::new(&a.network, &socialstar_agent::Device::Cpu, 1).unwrap();
        let policy = ValuePolicy::from_network("social-astar", &net, a.actions.clone(), 5, 1.0).unwrap();
        let metrics = WorkerMetrics::register(&prometheus::Registry::new()).unwrap();
        let orca = || baseline("orca", env_cfg.orca, env_cfg.sfm).unwrap();
        let mut actors = Actors {
            policy,
            demonstrator: Box::new(PanicsAt { after: 3, orca: orca() }),
            layout: a.network.layout,
            observed: 5,
            metrics: &metrics,
            js: JointState::default(),
            js_next: JointState::default(),
        };
        let mut env = Env::new(Scenario::load("circle_crossing").unwrap(), env_cfg).unwrap();
        env.reset(7).unwrap();
        let mut slot = Slot {
            env,
            scenario_rng: ChaCha8Rng::seed_from_u64(1),
            fixed: true,
            episode: 4,
            step: 0,
            discounted: 0.0,
            total: 0.0,
            weight: 1.0,
            demonstrating: true,
            demo: Vec::new(),
            n_step: NStep::new(1, 0.9),
        };
        let mut outbox = Outbox::new("w1", 100);
        for _ in 0..3 {
            assert_eq!(slot.step_guarded(&mut actors, &mut outbox), Ok(false));
        }
        assert_eq!(slot.demo.len(), 3);
        let why = slot.step_guarded(&mut actors, &mut outbox).unwrap_err();
        assert!(why.contains("a bug in the simulation") && why.contains("episode 4, step 3"), "{why}");
        assert!(slot.demo.is_empty(), "the abandoned episode's demonstration is dropped");
        // The next episode runs, with the policy and the environment reset.
        actors.demonstrator = orca();
        slot.env.reset(8).unwrap();
        slot.step = 0;
        assert_eq!(slot.step_guarded(&mut actors, &mut outbox), Ok(false));
    }

    #[test]
    fn the_throttle_waits_for_the_learner_only_once_it_has_started() {
        assert!(Throttle::new(0.0, 10).gate(500, 3).is_none(), "no ratio: never waits");
        let mut t = Throttle::new(2.0, 10);
        assert!(t.gate(100, 0).is_none(), "no update yet: the replay must first fill");
        assert!(t.gate(100, 5).is_some_and(|ready| ready(5)), "the first update fixes the origin");
        // 25 steps past the origin: 10 of slack plus 2 per update since update 5.
        let ready = t.gate(125, 5).unwrap();
        assert!(!ready(5) && !ready(12) && ready(13));
    }

    #[test]
    fn the_outbox_publishes_full_batches_and_what_an_episode_left() {
        let mut sent: Vec<TransitionBatch> = Vec::new();
        let mut sink = |bytes: &[u8]| -> Result<()> {
            sent.push(proto::decode(bytes)?);
            Ok(())
        };
        let mut outbox = Outbox::new("w1", 3);
        let item = || monte_carlo(vec![(JointState::default(), 1.0, 0.25)], 0.9, 0).remove(0);
        outbox.stamp(7, 0.5);
        outbox.batch.items.extend([item(), item()]);
        assert_eq!(outbox.flush(false, &mut sink).unwrap(), 0, "neither full nor at an episode's end");
        outbox.stamp(8, 0.4);
        outbox.batch.items.push(item());
        assert_eq!(outbox.flush(false, &mut sink).unwrap(), 3, "full");
        outbox.stamp(9, 0.3);
        outbox.batch.items.push(item());
        assert_eq!(outbox.flush(true, &mut sink).unwrap(), 1, "an episode's end sends what is left");
        assert_eq!(outbox.flush(true, &mut sink).unwrap(), 0, "nothing left, nothing sent");
        let stamps: Vec<(u64, usize)> = sent.iter().map(|b| (b.policy_version, b.items.len())).collect();
        assert_eq!(stamps, [(7, 3), (9, 1)], "a batch keeps the stamp of when it began");
        assert!(sent.iter().all(|b| b.worker == "w1"));
    }

    #[test]
    fn demonstrations_carry_their_monte_carlo_returns() {
        let demo: Vec<(JointState, f64, f32)> =
            [1.0, 2.0, 3.0].iter().map(|&r| (JointState::default(), r, 0.25)).collect();
        let items = monte_carlo(demo, 0.5, 4);
        let returns: Vec<f32> = items.iter().map(|i| i.transition.reward).collect();
        assert_eq!(returns, [2.75, 3.5, 3.0]);
        assert_eq!(items.iter().map(|i| i.step).collect::<Vec<_>>(), [0, 1, 2]);
        assert!(items.iter().all(|i| i.episode == 4 && i.transition.terminated));
    }
}
