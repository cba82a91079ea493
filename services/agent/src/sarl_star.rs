//! The SARL* baseline (LeeKeyu/sarl_star: CrowdNav's SARL on a ROS robot) as the Social A*
//! paper compared it: CrowdNav's SARL value
//! network over CrowdNav's robot-centric rotated state with the goal replaced by the A* local goal
//! ([`FeatureLayout::SarlStar`]), trained on CrowdNav's reward
//! ([`socialstar_sim::env::RewardVariant::Crowdnav`]) — imitation of ORCA demonstrations first,
//! then TD learning — and, at run time, the costmap check: an action whose pose
//! [`COSTMAP_HORIZON_S`] ahead lies in an inflated obstacle cell is dropped, and when every action
//! is dropped the robot rotates in place.
//!
//! Everything else is shared with Social A*: the network code, the lookahead (Eq. 5 with the
//! same reward function, here with CrowdNav's constants), the action sets, the learner and the
//! cluster. `configs/sarl_star.toml` holds the training configuration.
//!
//! [`FeatureLayout::SarlStar`]: crate::features::FeatureLayout::SarlStar

use crate::actions::ActionSet;
use socialstar_sim::env::World;
use socialstar_sim::robot::{Action, Robot};
use socialstar_sim::scenario::Kinematics;

/// How far ahead the costmap check looks (s): sarl_star tests the pose two 0.25 s steps ahead.
pub const COSTMAP_HORIZON_S: f64 = 0.5;

/// sarl_star's escape when every action is dropped: turn in place by 0.78 rad.
pub const ESCAPE_TURN: f64 = 0.78;

/// Whether the costmap check drops `action` for `robot`: the pose reached by holding the action
/// for `horizon` seconds (a unicycle turns once, then drives) lies in an occupied cell of the
/// world's grid, which is inflated by the robot's radius — i.e. the robot's disc there would touch
/// a static obstacle. Off the map nothing is known, so nothing is dropped there.
pub fn costmap_blocks(world: &World, robot: &Robot, action: Action, horizon: f64) -> bool {
    let ahead = robot.propagate(action, horizon);
    let grid = world.field.grid();
    grid.cell_of(ahead.pos).is_some_and(|c| grid.is_occupied(c))
}

/// Fills `out` with [`costmap_blocks`] of every action of `set`.
pub fn costmap_mask(world: &World, robot: &Robot, set: &ActionSet, axis: f64, horizon: f64, out: &mut Vec<bool>) {
    out.clear();
    out.extend((0..set.len()).map(|i| costmap_blocks(world, robot, set.action(i, robot.v_pref, axis), horizon)));
}

/// What a trapped robot does: a unicycle turns in place toward +[`ESCAPE_TURN`] (the set's
/// in-place turn nearest to it, so the transition names a real action; the exact turn when the
/// set has none), a holonomic robot — which has no heading to turn — stops. Returns the action's
/// index in `set` (0, "stop", when the exact turn is not in the set) and the action.
pub fn escape(set: &ActionSet, v_pref: f64, axis: f64) -> (usize, Action) {
    match set.kinematics() {
        Kinematics::Holonomic => (0, set.action(0, v_pref, axis)),
        Kinematics::Unicycle => {
            let in_place = (0..set.len())
                .filter(|&i| set.spec(i).speed_fraction == 0.0 && set.spec(i).angle > 0.0)
                .min_by(|&a, &b| {
                    let d = |i: usize| (set.spec(i).angle - ESCAPE_TURN).abs();
                    d(a).total_cmp(&d(b))
                });
            match in_place {
                Some(i) => (i, set.action(i, v_pref, axis)),
                None => (0, Action::Rot { v: 0.0, rotation: ESCAPE_TURN }),
            }
        }
    }
}

/// Monte-Carlo returns G_t = Σ_k γ_s^k r_{t+k} of one episode's rewards, the imitation
/// targets of CrowdNav's IL phase (the demonstration workers publish the same).
pub fn monte_carlo_returns(rewards: &[f64], discount: f64) -> Vec<f64> {
    let mut out = vec![0.0; rewards.len()];
    let mut g = 0.0;
    for (o, r) in out.iter_mut().zip(rewards).rev() {
        g = r + discount * g;
        *o = g;
    }
    out
}
