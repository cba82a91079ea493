//! What can go wrong on the fast path: weights that are not a SARL value network, a batch whose
//! buffers disagree with its own length, a network of another shape. Each variant names the
//! part at fault, so a caller can report it without knowing the layout of the flat buffers.

use crate::features::FeatureLayout;

/// An error of [`super::FastNet`] or [`super::FastTrainer`].
#[derive(Debug, thiserror::Error)]
pub enum FastNetError {
    #[error("fastnet: the value network's ReLUs are not where SARL puts them (after mlp1's last layer only)")]
    ReluPlacement,
    #[error("fastnet: linear layer `{0}` has no bias")]
    MissingBias(String),
    #[error("fastnet: {0} has no layer")]
    EmptyMlp(&'static str),
    #[error(
        "fastnet: the layers of {0} do not chain (an input width differs from the output before it, or a width is 0)"
    )]
    Unchained(&'static str),
    #[error("fastnet: {mlp}'s {side} width is {found}, the SARL value network needs {expected}")]
    Width { mlp: &'static str, side: &'static str, expected: usize, found: usize },
    #[error("fastnet: tensor `{tensor}` has shape {found:?}, expected {expected:?}")]
    Shape { tensor: String, expected: Vec<usize>, found: Vec<usize> },
    #[error("fastnet: the network has no variable `{0}`")]
    MissingWeight(String),
    #[error("fastnet: {mlp} has {found} layers in the network, {expected} in these weights")]
    LayerCount { mlp: &'static str, expected: usize, found: usize },
    #[error("fastnet: {0} differ in architecture")]
    Architecture(&'static str),
    #[error("fastnet: a {batch:?} state batch given to a {network:?} network")]
    Layout { batch: FeatureLayout, network: FeatureLayout },
    #[error("fastnet: state batch buffer `{buffer}` holds {found} floats, its length and slots make {expected}")]
    StateBuffer { buffer: &'static str, expected: usize, found: usize },
    #[error("fastnet: empty transition batch")]
    EmptyBatch,
    #[error("fastnet: transition batch part `{part}` has {found} entries, the batch has {expected} rewards")]
    BatchPart { part: &'static str, expected: usize, found: usize },
    /// The batch's loss or gradient is not finite: the update was not applied, so the weights
    /// and Adam's moments are as they were.
    #[error("fastnet: non-finite loss ({loss}) or gradient norm ({grad_norm}) at update {updates}: update skipped")]
    NonFinite { loss: f32, grad_norm: f64, updates: u64 },
    #[error("fastnet: the saved trainer state's `{part}` holds {found} parameters, the network has {expected}")]
    StateLength { part: &'static str, expected: usize, found: usize },
    #[error("fastnet: the saved trainer state's `{0}` holds a non-finite value")]
    NonFiniteState(&'static str),
    #[error("fastnet: poisoned weights lock")]
    PoisonedLock,
    /// Reading or writing the candle variables failed (a dtype or shape candle refused).
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
}
