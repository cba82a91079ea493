//! IARL's graph observation (the reference's `CrowdSimPred` with `predict_method =
//! 'const_vel'`): the robot node and temporal edge `[p_x, p_y, r, g_x, g_y, v_pref, θ, v_x, v_y]`
//! in the world frame, and per observed person a spatial edge holding its current and predicted
//! positions relative to the robot, `[Δx_0, Δy_0, …, Δx_K, Δy_K]`.
//!
//! As in the reference: people are sorted by distance, empty slots hold 15 (far away) and are
//! masked out, a velocity is the observed displacement over the last step (not the observed
//! velocity, so that const-vel is a predictor and not an oracle), and with nobody in range
//! one dummy slot is unmasked so that the attention always has a key.

use super::IarlNetConfig;
use socialstar_sim::env::Observation;
use socialstar_sim::geometry::Vec2;

/// Robot node (7) plus temporal edge (2).
pub const ROBOT_DIM: usize = 9;

/// What an empty slot holds (the reference's value for an unobserved person).
pub const EMPTY_SLOT: f32 = 15.0;

/// One decision's graph observation, flat so that batches are cheap to build.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GraphObs {
    /// [`ROBOT_DIM`] values.
    pub robot: Vec<f32>,
    /// `max_humans × edge_dim` values, nearest person first.
    pub edges: Vec<f32>,
    /// 1 for a slot that attention may read, 0 for padding; `max_humans` values.
    pub mask: Vec<f32>,
    /// Robot radius plus the person's (m) per slot (0 for padding): what the reward's
    /// predicted-intrusion test compares with. Not fed to the network.
    pub reach: Vec<f32>,
    /// People in sensor range.
    pub detected: usize,
}

/// Turns observations into [`GraphObs`], remembering last step's observed positions for the
/// displacement velocities. One per episode stream; [`Tracker::reset`] at every reset.
#[derive(Debug, Clone)]
pub struct Tracker {
    cfg: IarlNetConfig,
    dt: f64,
    previous: Vec<Vec2>,
    order: Vec<(f64, usize)>,
}

impl Tracker {
    /// A tracker for decisions `dt` seconds apart.
    pub fn new(cfg: IarlNetConfig, dt: f64) -> Self {
        Self { cfg, dt, previous: Vec::new(), order: Vec::new() }
    }

    /// Forgets the last positions (a new episode: everyone starts at velocity 0).
    pub fn reset(&mut self) {
        self.previous.clear();
    }

    /// The graph observation of `obs`, whose goal for IARL is `obs.local_goal`.
    pub fn observe(&mut self, obs: &Observation, out: &mut GraphObs) {
        let (slots, k, edge) = (self.cfg.max_humans, self.cfg.predict_steps, self.cfg.edge_dim());
        out.robot.clear();
        out.robot.extend(
            [
                obs.pos.x,
                obs.pos.y,
                obs.radius,
                obs.local_goal.x,
                obs.local_goal.y,
                obs.v_pref,
                obs.heading,
                obs.vel.x,
                obs.vel.y,
            ]
            .map(|v| v as f32),
        );
        // Velocities from displacement; a person not seen last step (or a changed crowd) is at rest.
        let same_crowd = self.previous.len() == obs.humans.len();
        self.order.clear();
        for (i, h) in obs.humans.iter().enumerate() {
            let d = (h.pos - obs.pos).norm();
            if d <= self.cfg.sensor_range {
                self.order.push((d, i));
            }
        }
        self.order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        self.order.truncate(slots);
        out.edges.clear();
        out.edges.resize(slots * edge, EMPTY_SLOT);
        out.mask.clear();
        out.mask.resize(slots, 0.0);
        out.reach.clear();
        out.reach.resize(slots, 0.0);
        for (slot, &(_, i)) in self.order.iter().enumerate() {
            let h = &obs.humans[i];
            let vel = if same_crowd { (h.pos - self.previous[i]) / self.dt } else { Vec2::zeros() };
            let row = &mut out.edges[slot * edge..(slot + 1) * edge];
            for step in 0..=k {
                let rel = h.pos + vel * (step as f64 * self.dt) - obs.pos;
                row[2 * step] = rel.x as f32;
                row[2 * step + 1] = rel.y as f32;
            }
            out.mask[slot] = 1.0;
            out.reach[slot] = (h.radius + obs.radius) as f32;
        }
        out.detected = self.order.len();
        if out.detected == 0 && slots > 0 {
            out.mask[0] = 1.0;
        }
        self.previous.clear();
        self.previous.extend(obs.humans.iter().map(|h| h.pos));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use socialstar_sim::env::HumanObs;

    fn observation(humans: &[(f64, f64)]) -> Observation {
        Observation {
            pos: Vec2::new(1.0, 2.0),
            vel: Vec2::new(0.5, 0.0),
            heading: 0.0,
            radius: 0.3,
            v_pref: 1.0,
            goal: Vec2::new(10.0, 2.0),
            local_goal: Vec2::new(3.0, 2.0),
            d_g: 9.0,
            theta_gl: 0.0,
            time: 0.0,
            humans: humans
                .iter()
                .map(|&(x, y)| HumanObs { pos: Vec2::new(x, y), vel: Vec2::zeros(), radius: 0.3 })
                .collect(),
        }
    }

    #[test]
    fn people_are_sorted_predicted_from_displacement_and_padded() {
        let cfg = IarlNetConfig { max_humans: 3, predict_steps: 2, ..IarlNetConfig::default() };
        let mut t = Tracker::new(cfg, 0.25);
        let mut g = GraphObs::default();
        // Far (out of range), near, middle.
        t.observe(&observation(&[(20.0, 2.0), (2.0, 2.0), (1.0, 5.0)]), &mut g);
        assert_eq!(g.detected, 2);
        assert_eq!(g.mask, [1.0, 1.0, 0.0]);
        // First step: at rest, so every prediction is the current position.
        assert_eq!(&g.edges[0..6], &[1.0, 0.0, 1.0, 0.0, 1.0, 0.0]);
        assert_eq!(&g.edges[6..8], &[0.0, 3.0]);
        assert!(g.edges[12..].iter().all(|v| *v == EMPTY_SLOT));
        assert_eq!(g.reach, [0.6f32, 0.6, 0.0]);
        // The near person moves +0.25 m in x per step: 1 m/s, predicted 0.25 m further per step.
        t.observe(&observation(&[(20.0, 2.0), (2.25, 2.0), (1.0, 5.0)]), &mut g);
        let expect = [1.25f32, 0.0, 1.5, 0.0, 1.75, 0.0];
        assert!(g.edges[0..6].iter().zip(expect).all(|(a, b)| (a - b).abs() < 1e-6), "{:?}", &g.edges[0..6]);
        assert_eq!(&g.robot[..], &[1.0f32, 2.0, 0.3, 3.0, 2.0, 1.0, 0.0, 0.5, 0.0]);
    }

    #[test]
    fn with_nobody_in_range_one_dummy_slot_is_readable() {
        let mut t = Tracker::new(IarlNetConfig::default(), 0.25);
        let mut g = GraphObs::default();
        t.observe(&observation(&[(40.0, 40.0)]), &mut g);
        assert_eq!(g.detected, 0);
        assert_eq!(g.mask.iter().sum::<f32>(), 1.0);
        assert_eq!(g.mask[0], 1.0);
        assert!(g.edges.iter().all(|v| *v == EMPTY_SLOT));
    }
}
