//! A hand-written CPU path for the SARL value network ([`crate::model::ValueNet`]): forward,
//! backward and Adam on plain `f32` buffers with the one-threaded `gemm` crate (the matrix kernels
//! candle itself uses, with their AVX-512 variants enabled and chosen at run time).
//!
//! Why: the matrices here are small (≤ 567 rows × 150 columns), so candle spends most of its time
//! in per-op overhead (allocating every intermediate, broadcasts, `cat`, the autograd graph)
//! rather than in arithmetic. Measured with candle on the 2-core machine we first ran on (Zen 1):
//! ~4 ms per decision (81 states × 7 pedestrians) and ~16 ms per learner update (batch 64 × 7).
//! This path does the same mathematics in place, in buffers that are reused from call to call,
//! and skips work that the structure makes unnecessary:
//!
//! * mlp1's first layer splits into W_robot·s (once per state) + W_human·o_i (per pedestrian), and
//!   the attention's first layer into W_e·e_i (per pedestrian) + W_m·m (once per state);
//! * only real pedestrians are packed into rows: padding costs nothing, and a state without
//!   pedestrians attends to exactly 0;
//! * mlp2's last layer is linear and Σ_i w_i = 1, so Σ_i w_i f_i = W (Σ_i w_i h_i) + b Σ_i w_i runs
//!   once per state instead of once per pedestrian.
//!
//! What remains is ~46k multiply-adds per pedestrian row (30M per decision, 95M per update at
//! default widths), all in the matrix kernel. Measured (`benches/fastnet.rs`, one thread, see
//! BENCHMARKS.md for the machine): a decision's forward ~0.6 ms, an update ~3 ms. `gemm` beat
//! `matrixmultiply` (AVX2 kernels only) by ~15–20 % on this AVX-512 core at these shapes.
//! The results equal candle's to float rounding (`tests/fastnet.rs` checks forward, every
//! gradient and five Adam steps against candle).
//!
//! The mask is read as binary (> 0.5 = a real pedestrian), as [`crate::features::StateBatch`]
//! writes it.
//!
//! The parts: `kernels` (the `gemm` call and the element-wise passes), `net` (the weights, the
//! scratch [`Workspace`] and the forward pass), `backward` (the gradients), `trainer` (TD
//! targets, loss, clipping, Adam, target and Polyak copies) and `error` ([`FastNetError`]).

mod backward;
mod error;
mod kernels;
mod net;
mod trainer;

pub use error::FastNetError;
pub use net::{FastNet, Workspace};
pub use trainer::{FastTrainer, TrainerConfig, TrainerState};
