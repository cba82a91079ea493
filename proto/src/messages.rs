//! The binary messages (docs/wire.md). They travel framed by [`crate::encode`] / [`crate::decode`];
//! every one implements [`crate::Message`].

use serde::{Deserialize, Serialize};
use socialstar_sim::env::{JointState, Outcome};

/// One environment step as the learner needs it: (J_t, a_t, r_t, J_{t+1}, flags).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Transition {
    pub state: JointState,
    pub action: u16,
    /// The environment's reward (unscaled).
    pub reward: f32,
    pub next_state: JointState,
    /// The episode ended in success or collision.
    pub terminated: bool,
    /// The time limit passed.
    pub truncated: bool,
    /// The decision step Δt (s), for the per-step discount γ^Δt.
    pub dt: f32,
}

/// The largest magnitude of a state number on the wire: distances in m, speeds in m/s and
/// angles in rad never come near it, while a value past it would swamp the network's inputs.
pub const MAX_STATE_ABS: f32 = 1e4;
/// The largest magnitude of a transition's reward (unscaled, n-step and Monte-Carlo returns
/// included: with the shipped rewards they stay below 10⁵). Past it the squared TD error of
/// one sample overflows the loss.
pub const MAX_REWARD_ABS: f32 = 1e6;
/// The longest Δt of a transition (s): n decision steps of an n-step transition.
pub const MAX_DT: f32 = 60.0;
/// The most pedestrians a state may carry.
pub const MAX_HUMANS: usize = 64;

impl Transition {
    /// Whether every number is finite and within the wire's bounds ([`MAX_STATE_ABS`],
    /// [`MAX_REWARD_ABS`], 0 < Δt ≤ [`MAX_DT`]) and the crowd fits [`MAX_HUMANS`]. The replay
    /// stores only such transitions, so no one message can overflow the learner's loss.
    pub fn is_plausible(&self) -> bool {
        let bounded = |x: &f32| x.is_finite() && x.abs() <= MAX_STATE_ABS;
        let state = |s: &JointState| {
            s.robot.iter().all(bounded) && s.humans.len() <= MAX_HUMANS && s.humans.iter().flatten().all(bounded)
        };
        state(&self.state)
            && state(&self.next_state)
            && self.reward.is_finite()
            && self.reward.abs() <= MAX_REWARD_ABS
            && self.dt > 0.0
            && self.dt <= MAX_DT
    }

    /// The discount the TD target applies to V̂(J_{t+1}): 0 when the episode ended (a timeout
    /// counts as an end only if `timeout_terminal`), else γ^Δt.
    pub fn discount(&self, gamma: f64, timeout_terminal: bool) -> f32 {
        if self.terminated || (self.truncated && timeout_terminal) {
            0.0
        } else {
            gamma.powf(self.dt as f64) as f32
        }
    }
}

/// A transition with where it came from in its worker's stream.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TransitionItem {
    /// The worker's episode counter.
    pub episode: u64,
    /// The decision step within the episode, from 0.
    pub step: u32,
    pub transition: Transition,
}

/// What a worker publishes on `keys::transitions(run, worker)`: consecutive transitions, all
/// acted by the same policy version with the same ε, so that the learner can measure the
/// policy lag and drop what is too stale.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TransitionBatch {
    /// The worker id (as in the key).
    #[serde(deserialize_with = "text::deserialize")]
    pub worker: String,
    /// `Weights::version` of the policy that chose the actions.
    pub policy_version: u64,
    /// The exploration rate ε the actions were chosen with.
    pub epsilon: f32,
    pub items: Vec<TransitionItem>,
}

/// What a worker publishes on `keys::episodes(run, worker)` when an episode ends.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeSummary {
    #[serde(deserialize_with = "text::deserialize")]
    pub worker: String,
    /// The worker's episode counter, as in `TransitionItem::episode`.
    pub episode: u64,
    /// How the episode ended (never `Running`, unless the worker was stopped mid-episode).
    pub outcome: Outcome,
    /// Σ γ^(t·Δt) r_t over the episode.
    pub discounted_return: f64,
    /// Σ r_t, undiscounted.
    pub total_reward: f64,
    /// Decision steps taken.
    pub steps: u32,
    /// `Weights::version` of the policy that acted (at the episode's end).
    pub policy_version: u64,
    /// The scenario name.
    #[serde(deserialize_with = "text::deserialize")]
    pub scenario: String,
    /// The episode was acted by a demonstrator (imitation-learning warm-up), not by the policy.
    pub demonstration: bool,
}

/// One decision of a PPO rollout: the policy's graph observation (flat, as IARL's network
/// reads it), what it did and what it got.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RolloutStep {
    /// The robot node and temporal edge.
    pub robot: Vec<f32>,
    /// Per-person edges, slots × edge width, nearest first.
    pub edges: Vec<f32>,
    /// 1 for a slot the attention reads, 0 for padding (one value per slot).
    pub mask: Vec<f32>,
    /// An episode begins at this step (the GRU state is reset before it).
    pub start: bool,
    /// The command as sampled, and its log-probability under the acting policy.
    pub action: [f32; 2],
    pub log_prob: f32,
    /// V of this step's observation.
    pub value: f32,
    pub reward: f32,
    /// The episode ended with this step (success, collision or timeout).
    pub done: bool,
}

/// The most steps a rollout segment may hold.
pub const MAX_ROLLOUT_STEPS: usize = 4096;
/// The most values of one observation part, or of a GRU state, in a rollout segment.
pub const MAX_ROLLOUT_WIDTH: usize = 8192;

/// What a worker in rollout mode publishes on `keys::rollouts(run, worker)`: a fixed-length
/// stretch of one environment's experience, all acted by one policy version (PPO's unit of
/// on-policy data). The learner drops it if that version is no longer current.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RolloutSegment {
    #[serde(deserialize_with = "text::deserialize")]
    pub worker: String,
    /// `Weights::epoch` and `Weights::version` of the policy that acted.
    pub epoch: u64,
    pub policy_version: u64,
    /// The GRU state before the first step.
    pub hidden0: Vec<f32>,
    pub steps: Vec<RolloutStep>,
    /// V of the observation after the last step (unused if that step ended an episode).
    pub bootstrap: f32,
}

impl RolloutSegment {
    /// Why the segment cannot be trained on, if it cannot: no step or too many, parts of
    /// different widths from step to step, a mask value other than 0 or 1, or a number that is
    /// not finite or beyond the wire's bounds ([`MAX_STATE_ABS`], [`MAX_REWARD_ABS`]).
    pub fn problem(&self) -> Option<String> {
        let Some(first) = self.steps.first() else { return Some("a rollout segment with no step".into()) };
        if self.steps.len() > MAX_ROLLOUT_STEPS {
            return Some(format!("{} steps, at most {MAX_ROLLOUT_STEPS}", self.steps.len()));
        }
        let widths = (first.robot.len(), first.edges.len(), first.mask.len());
        if [widths.0, widths.1, widths.2, self.hidden0.len()].iter().any(|w| *w > MAX_ROLLOUT_WIDTH) {
            return Some(format!("a part wider than {MAX_ROLLOUT_WIDTH} values"));
        }
        let bounded = |x: &f32| x.is_finite() && x.abs() <= MAX_STATE_ABS;
        if !self.hidden0.iter().all(bounded) || !self.bootstrap.is_finite() || self.bootstrap.abs() > MAX_REWARD_ABS {
            return Some("a non-finite or out-of-bounds GRU state or bootstrap value".into());
        }
        for (i, s) in self.steps.iter().enumerate() {
            if (s.robot.len(), s.edges.len(), s.mask.len()) != widths {
                return Some(format!("step {i}'s observation has other widths than step 0's"));
            }
            let numbers = s.robot.iter().chain(&s.edges).chain(&s.action).chain([&s.log_prob]);
            let returns = [s.value, s.reward].iter().all(|x| x.is_finite() && x.abs() <= MAX_REWARD_ABS);
            if !numbers.clone().all(bounded) || !returns {
                return Some(format!("step {i} holds a non-finite or out-of-bounds number"));
            }
            if !s.mask.iter().all(|m| *m == 0.0 || *m == 1.0) {
                return Some(format!("step {i}'s mask holds a value other than 0 or 1"));
            }
        }
        None
    }
}

/// Which network a [`Weights`] message holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum WeightsKind {
    /// The online network V̂, which the workers act with.
    Policy,
    /// The target network V̂′ of the TD targets.
    Target,
    /// The Polyak average of the online network, which checkpoints hold (published with each
    /// checkpoint when `agent.dqn.polyak` > 0); its version is the policy version it was taken at.
    Average,
}

/// A network's parameters as the learner publishes them on `keys::weights_policy(run)`,
/// `keys::weights_target(run)` or `keys::weights_average(run)`. Build one with
/// [`Weights::new`], which computes the checksum; `decode` rejects a message whose checksum does
/// not match its bytes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Weights {
    pub kind: WeightsKind,
    /// The learner's run epoch: it rises at every learner start (resumed or not), so that
    /// receivers take a restarted learner's weights whatever their version; within an epoch the
    /// version orders them. Receivers keep the newest (epoch, version).
    pub epoch: u64,
    /// Increases with every publication of this kind; workers tag their batches with it.
    pub version: u64,
    /// Learner (gradient) steps done when the weights were taken.
    pub learner_step: u64,
    /// The global environment step count, which drives the ε schedule of the workers.
    pub env_steps: u64,
    /// The parameters, a safetensors file.
    #[serde(with = "bytes")]
    pub safetensors: Vec<u8>,
    /// CRC32 (IEEE) of `safetensors`.
    pub checksum: u32,
    /// When the learner published them (ns since the Unix epoch, its wall clock): receivers
    /// measure publish-to-applied latency from it (exact on one host; across hosts it includes
    /// the clocks' offset).
    pub published_unix_ns: u64,
}

impl Weights {
    /// Weights of epoch 0 with the checksum of `safetensors` filled in.
    pub fn new(kind: WeightsKind, version: u64, learner_step: u64, env_steps: u64, safetensors: Vec<u8>) -> Self {
        let checksum = crc32fast::hash(&safetensors);
        let published_unix_ns = unix_ns_now();
        Self { kind, epoch: 0, version, learner_step, env_steps, safetensors, checksum, published_unix_ns }
    }

    /// The same weights in run epoch `epoch`.
    pub fn in_epoch(self, epoch: u64) -> Self {
        Self { epoch, ..self }
    }

    /// The order receivers keep weights by: epoch, then version.
    pub fn order(&self) -> (u64, u64) {
        (self.epoch, self.version)
    }

    /// Seconds from publication to now on this host's clock (0 if the clock runs behind).
    pub fn age_seconds(&self) -> f64 {
        unix_ns_now().saturating_sub(self.published_unix_ns) as f64 * 1e-9
    }

    /// The CRC32 of the bytes as they are, to compare with `checksum`.
    pub fn actual_checksum(&self) -> u32 {
        crc32fast::hash(&self.safetensors)
    }

    /// Whether `checksum` matches the bytes.
    pub fn verify(&self) -> bool {
        self.actual_checksum() == self.checksum
    }
}

/// A query on `keys::replay_sample(run)`: `n` transitions drawn uniformly from the replay
/// memory.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct SampleRequest {
    pub n: u32,
}

/// The reply to a [`SampleRequest`]: `n` transitions, or none while the memory is below its
/// minimum size or the samples-per-insert limiter holds the learner back.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleReply {
    pub transitions: Vec<Transition>,
    /// The policy version that acted, per transition (for the learner's policy-lag measure).
    pub policy_versions: Vec<u64>,
    /// Transitions the replay has accepted since it started: the global environment step
    /// count that drives the ε schedule.
    pub inserted_total: u64,
    /// Prioritized sampling: each transition's id (to send its new priority back in a
    /// [`PriorityUpdate`]) and its importance-sampling weight. Both empty when sampling is uniform.
    pub ids: Vec<u64>,
    pub weights: Vec<f32>,
}

/// The learner's new priorities (|TD error|) for sampled transitions, on
/// `keys::replay_priorities(run)`. Ids the replay has overwritten since are ignored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PriorityUpdate {
    pub ids: Vec<u64>,
    pub priorities: Vec<f32>,
}

/// Stream serving: a learner's demand on `keys::replay_demand(run)`. `wanted_total` counts the
/// batches of `n` transitions it has asked for since it started; the replay publishes batches
/// on `keys::replay_stream(run, learner)` until it has served that many, as its limiter allows.
/// A cumulative count, so a repeated demand never over-serves.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct StreamDemand {
    #[serde(deserialize_with = "text::deserialize")]
    pub learner: String,
    pub n: u32,
    pub wanted_total: u64,
}

/// `Vec<u8>` as one byte string instead of a sequence of `u8`: one copy each way, and on
/// decode the bytes are borrowed from the input, so a forged length cannot allocate more than
/// the input holds.
mod bytes {
    use serde::de::{Deserializer, Error, SeqAccess, Visitor};
    use serde::Serializer;
    use std::fmt;

    pub fn serialize<S: Serializer>(bytes: &[u8], s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(bytes)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u8>, D::Error> {
        d.deserialize_bytes(BytesVisitor)
    }

    struct BytesVisitor;

    impl<'de> Visitor<'de> for BytesVisitor {
        type Value = Vec<u8>;

        fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
            f.write_str("a byte string")
        }

        fn visit_bytes<E: Error>(self, v: &[u8]) -> Result<Vec<u8>, E> {
            Ok(v.to_vec())
        }

        fn visit_byte_buf<E: Error>(self, v: Vec<u8>) -> Result<Vec<u8>, E> {
            Ok(v)
        }

        // Formats without byte strings (JSON) give a sequence of numbers.
        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Vec<u8>, A::Error> {
            let mut out = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(1 << 16));
            while let Some(b) = seq.next_element()? {
                out.push(b);
            }
            Ok(out)
        }
    }
}

/// A `String` read borrowed from the input, and copied only once its bytes are there. bincode's
/// own `String` allocates the length a frame claims before it reads a byte, so a 13-byte frame
/// claiming a 64 MiB name made the decoder allocate 64 MiB (found by fuzzing; the wire format
/// is unchanged).
mod text {
    use serde::de::{Deserializer, Error, Visitor};
    use std::fmt;

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<String, D::Error> {
        d.deserialize_str(TextVisitor)
    }

    struct TextVisitor;

    impl Visitor<'_> for TextVisitor {
        type Value = String;

        fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
            f.write_str("a string")
        }

        fn visit_str<E: Error>(self, v: &str) -> Result<String, E> {
            Ok(v.to_owned())
        }

        fn visit_string<E: Error>(self, v: String) -> Result<String, E> {
            Ok(v)
        }
    }
}

/// Nanoseconds since the Unix epoch on this host's wall clock (0 if it is set before 1970).
pub fn unix_ns_now() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn transition(terminated: bool, truncated: bool) -> Transition {
        Transition {
            state: JointState::default(),
            action: 3,
            reward: -0.25,
            next_state: JointState::default(),
            terminated,
            truncated,
            dt: 0.25,
        }
    }

    #[test]
    fn implausible_transitions_are_refused() {
        let mut bad = transition(false, false);
        bad.state.robot[2] = f32::NAN;
        assert!(!bad.is_plausible());
        assert!(transition(false, false).is_plausible());
        // Finite but huge: one such reward made the learner's MSE loss infinite for good.
        let mut huge = transition(false, false);
        huge.reward = 1e30;
        assert!(!huge.is_plausible(), "a reward of 1e30 passed");
        let mut far = transition(false, false);
        far.next_state.humans = vec![[1e20, 0.0, 0.0, 0.0, 0.3]];
        assert!(!far.is_plausible(), "a pedestrian 1e20 m away passed");
        let mut long = transition(false, false);
        long.dt = 1e9;
        assert!(!long.is_plausible(), "a Δt of 1e9 s passed");
    }

    #[test]
    fn discount_is_zero_at_the_end_else_gamma_to_dt() {
        assert_eq!(transition(true, false).discount(0.9, false), 0.0);
        assert_eq!(transition(false, true).discount(0.9, true), 0.0);
        let d = transition(false, true).discount(0.9, false);
        assert!((d - 0.9f64.powf(0.25) as f32).abs() < 1e-7, "{d}");
        let d = transition(false, false).discount(0.9, true);
        assert!((d - 0.9f64.powf(0.25) as f32).abs() < 1e-7, "{d}");
    }

    #[test]
    fn weights_checksum_is_crc32_of_the_bytes() {
        // CRC-32/ISO-HDLC check value of "123456789".
        let w = Weights::new(WeightsKind::Policy, 1, 2, 3, b"123456789".to_vec());
        assert_eq!(w.checksum, 0xCBF4_3926);
        assert!(w.verify());
        let mut bad = w.clone();
        bad.safetensors[0] ^= 1;
        assert!(!bad.verify());
    }

    #[test]
    fn weights_bytes_survive_json_as_numbers() -> Result<(), serde_json::Error> {
        let w = Weights::new(WeightsKind::Target, 1, 2, 3, vec![0, 1, 255]);
        let json = serde_json::to_string(&w)?;
        assert!(json.contains("\"safetensors\":[0,1,255]"), "{json}");
        assert_eq!(serde_json::from_str::<Weights>(&json)?, w);
        Ok(())
    }
}
