//! The wire protocol of the socialstar cluster (documented in `docs/wire.md`): the Zenoh key
//! expressions, the messages, and the one codec for them. Every service that talks to another
//! goes through this crate; architecture invariant: no other crate formats a key or frames a
//! payload.
//!
//! # Keys
//!
//! Built only by the functions of [`keys`], under the prefix `socialstar/<run>`:
//!
//! ```text
//! socialstar/<run>/transitions/<worker>     TransitionBatch   (binary)  worker → replay
//! socialstar/<run>/episodes/<worker>        EpisodeSummary    (binary)  worker → `socialstar train`, monitors
//! socialstar/<run>/rollouts/<worker>        RolloutSegment    (binary)  worker → learner (PPO)
//! socialstar/<run>/weights/policy           Weights           (binary)  learner → workers, evaluator
//! socialstar/<run>/weights/target           Weights           (binary)  learner → (no subscriber here)
//! socialstar/<run>/weights/average          Weights           (binary)  learner → evaluator (Polyak average)
//! socialstar/<run>/replay/sample            SampleRequest → SampleReply (binary queryable) learner → replay
//! socialstar/<run>/replay/priorities        PriorityUpdate    (binary)  learner → replay
//! socialstar/<run>/replay/demand            StreamDemand      (binary)  learner → replay
//! socialstar/<run>/replay/stream/<learner>  SampleReply       (binary)  replay → that learner
//! socialstar/<run>/eval                     EvalRequest → EvalReply     (JSON queryable) client → evaluator
//! socialstar/<run>/alive/<service>/<id>     liveliness tokens
//! ```
//!
//! `<run>`, `<worker>`, `<learner>`, `<service>` and `<id>` are names checked by
//! [`keys::check_name`] (1–64 bytes of `[A-Za-z0-9_.-]`, not `.` or `..`), once, where they enter
//! a service. [`keys::kind_of`] maps any received key to a bounded label for metrics.
//!
//! # Payloads
//!
//! Binary messages ([`Message`]: [`TransitionBatch`], [`EpisodeSummary`], [`Weights`],
//! [`SampleRequest`], [`SampleReply`], [`PriorityUpdate`], [`StreamDemand`], [`RolloutSegment`]) travel as one
//! frame made by [`encode`] / [`encode_into`] and read by [`decode`]:
//!
//! ```text
//! b"SSTR" | SCHEMA_VERSION: u16 LE | kind: u8 | bincode 2 (serde, standard config) payload
//! ```
//!
//! [`decode`] refuses — with a [`DecodeError`] whose [`DecodeError::reason`] is a bounded
//! label — a frame that is too short, has another magic, another version or another kind than
//! asked for, whose payload does not parse, that has bytes after the payload, that is over
//! [`MAX_PAYLOAD`], or (for [`Weights`]) whose CRC32 does not match the safetensors bytes. It
//! never panics: a receiver drops and counts what it refuses (`docs/wire.md`).
//!
//! The eval queryable speaks JSON instead, so that any Zenoh client can ask:
//! [`decode_eval_request`] parses an [`EvalRequest`] (unknown fields refused, 1 MiB at most),
//! [`EvalRequest::validate`] checks it against the evaluator's [`EvalLimits`], and
//! [`encode_eval_reply`] writes metrics.json or `{"error": "..."}`.
//!
//! # Versioning
//!
//! bincode carries no field names, so any change to a binary message — a field added, removed,
//! reordered or retyped, here or in the types it embeds (`socialstar_sim::env::JointState`,
//! `Outcome`) — changes the schema and must bump [`SCHEMA_VERSION`]. Peers of different
//! versions do not talk: each refuses the other's frames as `version` (the cluster is deployed
//! as a whole, so there is no negotiation). Kind bytes are never reused. The JSON eval messages
//! are versioned by their fields: new optional fields may be added; `deny_unknown_fields` makes
//! an old evaluator name a field it does not know rather than ignore it.

pub mod codec;
pub mod eval;
pub mod keys;
pub mod messages;

pub use codec::{
    decode, encode, encode_into, peek_kind, DecodeError, Message, DECODE_REASONS, HEADER_LEN, MAGIC, MAX_PAYLOAD,
    MESSAGE_KINDS, SCHEMA_VERSION,
};
pub use eval::{
    decode_eval_reply, decode_eval_request, encode_eval_reply, EvalLimits, EvalReply, EvalRequest,
    MAX_EVAL_REQUEST_BYTES,
};
pub use keys::{check_name, KeyError};
pub use messages::{
    unix_ns_now, EpisodeSummary, PriorityUpdate, RolloutSegment, RolloutStep, SampleReply, SampleRequest, StreamDemand,
    Transition, TransitionBatch, TransitionItem, Weights, WeightsKind, MAX_DT, MAX_HUMANS, MAX_REWARD_ABS,
    MAX_ROLLOUT_STEPS, MAX_ROLLOUT_WIDTH, MAX_STATE_ABS,
};
pub use socialstar_sim::env::{JointState, Outcome};
