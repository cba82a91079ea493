//! Strategies the codec tests and the fuzz tests share: wire values built from a float
//! strategy of the caller's (the codec's round trips avoid NaN; the fuzz tests mostly stay in
//! range), with at most `humans` pedestrians a state.

use proptest::collection::vec;
use proptest::prelude::*;
use socialstar_proto::Transition;
use socialstar_sim::env::JointState;

pub fn joint_state<S: Strategy<Value = f32>>(float: fn() -> S, humans: usize) -> impl Strategy<Value = JointState> {
    (proptest::array::uniform6(float()), vec(proptest::array::uniform5(float()), 0..humans))
        .prop_map(|(robot, humans)| JointState { robot, humans })
}

pub fn transition<S: Strategy<Value = f32>>(float: fn() -> S, humans: usize) -> impl Strategy<Value = Transition> {
    let state = || joint_state(float, humans);
    (state(), any::<u16>(), float(), state(), any::<bool>(), any::<bool>(), float()).prop_map(
        |(state, action, reward, next_state, terminated, truncated, dt)| Transition {
            state,
            action,
            reward,
            next_state,
            terminated,
            truncated,
            dt,
        },
    )
}
