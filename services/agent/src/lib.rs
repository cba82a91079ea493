//! socialstar-agent: the learning core of Social A* (no network, no async).
//!
//! The SARL attention value network over the joint state J_t, the discrete action sets, the
//! batched one-step lookahead (Eq. 5), the paper's "Double DQN" on a state-value function (TD(0)
//! with a target network), the replay memory, checkpoints, and a single-process training loop.
//! The same parts, with CrowdNav's state and reward and a costmap check, make the SARL*
//! baseline ([`sarl_star`]).

/// Where networks live. Re-exported so that the services name it without depending on candle,
/// which stays behind this crate's API; everything here runs on the CPU.
pub use candle_core::Device;

pub mod actions;
pub mod checkpoint;
pub mod dqn;
pub mod fastnet;
pub mod features;
pub mod iarl;
pub mod lookahead;
pub mod model;
pub mod policy;
pub mod procedural;
pub mod registry;
pub mod replay;
pub mod sarl_star;
pub mod train;
