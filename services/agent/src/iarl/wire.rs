//! IARL's rollout segments on the wire ([`socialstar_proto::RolloutSegment`]): what a worker
//! in rollout mode publishes and the PPO learner trains on. `proto` checks a segment's numbers
//! and that its steps agree with each other; [`from_wire`] also checks its widths against the
//! network it is for, so that a segment from a differently configured worker is refused by
//! name instead of failing inside an update.

use super::features::{GraphObs, ROBOT_DIM};
use super::ppo::Segment;
use super::IarlNetConfig;
use socialstar_proto::{RolloutSegment, RolloutStep};

/// The message for `seg`, acted by policy (`epoch`, `seg.version`) on worker `worker`.
pub fn to_wire(seg: &Segment, worker: &str, epoch: u64) -> RolloutSegment {
    let steps = (0..seg.len())
        .map(|t| RolloutStep {
            robot: seg.obs[t].robot.clone(),
            edges: seg.obs[t].edges.clone(),
            mask: seg.obs[t].mask.clone(),
            start: seg.starts[t] != 0.0,
            action: seg.actions[t],
            log_prob: seg.log_probs[t],
            value: seg.values[t],
            reward: seg.rewards[t],
            done: seg.dones[t],
        })
        .collect();
    RolloutSegment {
        worker: worker.to_owned(),
        epoch,
        policy_version: seg.version,
        hidden0: seg.hidden0.clone(),
        steps,
        bootstrap: seg.bootstrap,
    }
}

/// The segment a message holds, if its widths are those of `cfg`'s network.
pub fn from_wire(msg: &RolloutSegment, cfg: &IarlNetConfig) -> Result<Segment, String> {
    if let Some(problem) = msg.problem() {
        return Err(problem);
    }
    let (edges, slots) = (cfg.max_humans * cfg.edge_dim(), cfg.max_humans);
    let first = &msg.steps[0];
    if (first.robot.len(), first.edges.len(), first.mask.len(), msg.hidden0.len()) != (ROBOT_DIM, edges, slots, cfg.rnn)
    {
        return Err(format!(
            "observation widths {} / {} / {} and GRU state {} do not fit the network ({ROBOT_DIM} / {edges} / {slots} and {})",
            first.robot.len(),
            first.edges.len(),
            first.mask.len(),
            msg.hidden0.len(),
            cfg.rnn
        ));
    }
    let obs = msg
        .steps
        .iter()
        .map(|s| GraphObs {
            robot: s.robot.clone(),
            edges: s.edges.clone(),
            mask: s.mask.clone(),
            reach: Vec::new(),
            detected: s.mask.iter().filter(|m| **m != 0.0).count(),
        })
        .collect();
    Ok(Segment {
        hidden0: msg.hidden0.clone(),
        obs,
        starts: msg.steps.iter().map(|s| if s.start { 1.0 } else { 0.0 }).collect(),
        actions: msg.steps.iter().map(|s| s.action).collect(),
        log_probs: msg.steps.iter().map(|s| s.log_prob).collect(),
        values: msg.steps.iter().map(|s| s.value).collect(),
        rewards: msg.steps.iter().map(|s| s.reward).collect(),
        dones: msg.steps.iter().map(|s| s.done).collect(),
        bootstrap: msg.bootstrap,
        version: msg.policy_version,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> IarlNetConfig {
        IarlNetConfig { max_humans: 2, predict_steps: 1, rnn: 3, ..IarlNetConfig::default() }
    }

    fn segment(c: &IarlNetConfig) -> Segment {
        let obs = GraphObs {
            robot: vec![0.1; ROBOT_DIM],
            edges: vec![1.0; c.max_humans * c.edge_dim()],
            mask: vec![1.0, 0.0],
            reach: vec![0.6, 0.0],
            detected: 1,
        };
        Segment {
            hidden0: vec![0.0, 0.5, -0.5],
            obs: vec![obs.clone(), obs],
            starts: vec![1.0, 0.0],
            actions: vec![[0.1, 0.2], [0.3, 0.4]],
            log_probs: vec![-1.0, -2.0],
            values: vec![0.5, 0.25],
            rewards: vec![0.1, -20.0],
            dones: vec![false, true],
            bootstrap: 0.0,
            version: 7,
        }
    }

    #[test]
    fn a_segment_crosses_the_wire_unchanged_but_for_the_reward_helper() {
        let c = cfg();
        let seg = segment(&c);
        let msg = to_wire(&seg, "worker-1", 3);
        assert_eq!((msg.epoch, msg.policy_version, msg.worker.as_str()), (3, 7, "worker-1"));
        let back = from_wire(&msg, &c).unwrap();
        // `reach` only serves the reward on the worker; the learner never reads it.
        let mut expected = seg;
        expected.obs.iter_mut().for_each(|o| o.reach.clear());
        assert_eq!(back, expected);
    }

    #[test]
    fn a_segment_for_another_network_is_refused_by_its_widths() {
        let msg = to_wire(&segment(&cfg()), "w", 0);
        let other = IarlNetConfig { max_humans: 3, ..cfg() };
        let e = from_wire(&msg, &other).unwrap_err();
        assert!(e.contains("do not fit the network"), "{e}");
    }
}
