//! What the examples share: one episode of a learned policy, stopping at each decision to let
//! the example look at what the policy weighed before the step is taken.

use socialstar_agent::policy::ValuePolicy;
use socialstar_sim::env::{Env, Observation};
use socialstar_sim::policy::Policy;
use socialstar_sim::robot::Action;
use std::error::Error;

/// One decision of [`episode`]: the environment before the step, the observation the policy
/// chose on, the chosen action (index and action), and the per-step discount its lookahead
/// scored with.
#[allow(dead_code, reason = "each example reads the fields it needs, not all of them")]
pub struct Decision<'a> {
    pub env: &'a Env,
    pub obs: &'a Observation,
    pub chosen: usize,
    pub action: Action,
    pub discount: f64,
}

/// Runs episode `seed` of `env` with `policy` acting, calling `look` at every decision (with
/// the policy, whose last lookahead is that decision's); returns when the episode ends, `env`
/// then holding its outcome, or at the first error of `look`.
pub fn episode(
    env: &mut Env,
    policy: &mut ValuePolicy,
    seed: u64,
    mut look: impl FnMut(&mut ValuePolicy, Decision) -> Result<(), Box<dyn Error>>,
) -> Result<(), Box<dyn Error>> {
    env.reset(seed)?;
    policy.reset(seed, env.world());
    let discount = policy.step_discount(env.world());
    loop {
        let obs = env.observation().clone();
        let (chosen, action) = policy.select(&obs, env.world());
        look(policy, Decision { env, obs: &obs, chosen, action, discount })?;
        let step = env.step(action);
        if step.terminated || step.truncated {
            return Ok(());
        }
    }
}
