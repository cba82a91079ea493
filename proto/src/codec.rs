//! The one binary codec: a 7-byte header, then the message in bincode 2.
//!
//! ```text
//! offset 0  4 bytes  magic b"SSTR"
//! offset 4  2 bytes  SCHEMA_VERSION, u16 little-endian
//! offset 6  1 byte   kind (Message::KIND)
//! offset 7  ...      payload: bincode 2 (serde), standard config (little-endian, varint
//!                    integers, f32/f64 as 4/8 raw bytes), exactly to the end of the frame
//! ```

use crate::messages::{
    EpisodeSummary, PriorityUpdate, RolloutSegment, SampleReply, SampleRequest, StreamDemand, TransitionBatch, Weights,
};
use bincode::config::{Configuration, LittleEndian, Varint};
use serde::de::DeserializeOwned;
use serde::Serialize;

/// The first four bytes of every binary payload.
pub const MAGIC: [u8; 4] = *b"SSTR";

/// The schema version every frame carries. Bump it on any change of a message's fields,
/// their order or their types; `decode` rejects every other version.
/// History: 1 first release; 2 `Weights::published_unix_ns`, prioritized replay (`SampleReply`
/// ids and weights, `PriorityUpdate`) and stream serving (`StreamDemand`); 3 `Weights::epoch`.
pub const SCHEMA_VERSION: u16 = 3;

/// Bytes before the payload: magic, version, kind.
pub const HEADER_LEN: usize = 7;

/// The largest payload `decode` accepts (and the bincode allocation limit), 64 MiB.
/// `encode` does not enforce it: a sender with a larger message must split it.
pub const MAX_PAYLOAD: usize = 64 << 20;

type Standard = Configuration<LittleEndian, Varint, bincode::config::Limit<MAX_PAYLOAD>>;

const fn config() -> Standard {
    bincode::config::standard().with_limit::<MAX_PAYLOAD>()
}

mod sealed {
    pub trait Sealed {}
}

/// A message of the binary codec. Implemented for exactly the messages of docs/wire.md, each with its
/// own kind byte; sealed, so that the kind bytes are assigned in this one place.
pub trait Message: Serialize + DeserializeOwned + sealed::Sealed {
    /// The kind byte of the frame header.
    const KIND: u8;

    /// Checks that hold beyond the shape, applied by `decode` after the payload parsed.
    fn check(&self) -> Result<(), DecodeError> {
        Ok(())
    }

    /// A guess of the payload size, so that `encode` allocates once.
    fn size_hint(&self) -> usize {
        0
    }
}

impl sealed::Sealed for TransitionBatch {}
impl Message for TransitionBatch {
    const KIND: u8 = 1;

    fn size_hint(&self) -> usize {
        32 + self.worker.len() + self.items.iter().map(|i| 24 + transition_size(&i.transition)).sum::<usize>()
    }
}

impl sealed::Sealed for EpisodeSummary {}
impl Message for EpisodeSummary {
    const KIND: u8 = 2;

    fn size_hint(&self) -> usize {
        64 + self.worker.len() + self.scenario.len()
    }
}

impl sealed::Sealed for RolloutSegment {}
impl Message for RolloutSegment {
    const KIND: u8 = 8;

    fn check(&self) -> Result<(), DecodeError> {
        match self.problem() {
            None => Ok(()),
            Some(detail) => Err(DecodeError::Malformed { detail }),
        }
    }

    fn size_hint(&self) -> usize {
        let step = self.steps.first().map_or(0, |s| 4 * (s.robot.len() + s.edges.len() + s.mask.len()) + 32);
        48 + self.worker.len() + 4 * self.hidden0.len() + self.steps.len() * step
    }
}

impl sealed::Sealed for Weights {}
impl Message for Weights {
    const KIND: u8 = 3;

    fn check(&self) -> Result<(), DecodeError> {
        let actual = self.actual_checksum();
        if actual == self.checksum {
            Ok(())
        } else {
            Err(DecodeError::Checksum { expected: self.checksum, actual })
        }
    }

    fn size_hint(&self) -> usize {
        48 + self.safetensors.len()
    }
}

impl sealed::Sealed for SampleRequest {}
impl Message for SampleRequest {
    const KIND: u8 = 4;
}

impl sealed::Sealed for SampleReply {}
impl Message for SampleReply {
    const KIND: u8 = 5;

    fn size_hint(&self) -> usize {
        8 + self.transitions.iter().map(transition_size).sum::<usize>()
    }
}

impl sealed::Sealed for PriorityUpdate {}
impl Message for PriorityUpdate {
    const KIND: u8 = 6;

    fn check(&self) -> Result<(), DecodeError> {
        if self.ids.len() == self.priorities.len() && self.priorities.iter().all(|p| p.is_finite() && *p >= 0.0) {
            Ok(())
        } else {
            Err(DecodeError::Malformed { detail: "priorities must pair with ids and be finite and ≥ 0".into() })
        }
    }

    fn size_hint(&self) -> usize {
        8 + 12 * self.ids.len()
    }
}

impl sealed::Sealed for StreamDemand {}
impl Message for StreamDemand {
    const KIND: u8 = 7;

    fn check(&self) -> Result<(), DecodeError> {
        if crate::keys::is_name(&self.learner) {
            Ok(())
        } else {
            Err(DecodeError::Malformed { detail: format!("learner id {:?} is not a valid name", self.learner) })
        }
    }
}

fn transition_size(t: &crate::Transition) -> usize {
    // Two states of 6 + 5·n floats, and the scalars.
    16 + 4 * (12 + 5 * (t.state.humans.len() + t.next_state.humans.len()))
}

/// Why a payload was refused. [`DecodeError::reason`] gives a bounded label for metrics.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    #[error("payload of {len} bytes is shorter than the {HEADER_LEN}-byte header")]
    Short { len: usize },
    #[error("bad magic {found:02x?}, expected {MAGIC:02x?} (\"SSTR\")")]
    Magic { found: [u8; 4] },
    #[error("schema version {found}, this build speaks only version {SCHEMA_VERSION}")]
    Version { found: u16 },
    #[error("message kind {found}, expected {expected}")]
    Kind { found: u8, expected: u8 },
    #[error("malformed payload: {detail}")]
    Malformed { detail: String },
    #[error("{extra} trailing bytes after the payload")]
    Trailing { extra: usize },
    #[error("weights checksum {expected:#010x} in the message, {actual:#010x} computed from its bytes")]
    Checksum { expected: u32, actual: u32 },
    #[error("payload of {len} bytes is over the {MAX_PAYLOAD}-byte limit")]
    TooLarge { len: usize },
}

impl DecodeError {
    /// A bounded label: `short`, `magic`, `version`, `kind`, `malformed`, `trailing`,
    /// `checksum` or `too_large`.
    pub fn reason(&self) -> &'static str {
        match self {
            Self::Short { .. } => "short",
            Self::Magic { .. } => "magic",
            Self::Version { .. } => "version",
            Self::Kind { .. } => "kind",
            Self::Malformed { .. } => "malformed",
            Self::Trailing { .. } => "trailing",
            Self::Checksum { .. } => "checksum",
            Self::TooLarge { .. } => "too_large",
        }
    }
}

/// Every label [`DecodeError::reason`] can return, e.g. to pre-register Prometheus label values.
pub const DECODE_REASONS: [&str; 8] =
    ["short", "magic", "version", "kind", "malformed", "trailing", "checksum", "too_large"];

/// Appends to a `Vec` without `std::io`'s indirection.
struct VecWriter<'a>(&'a mut Vec<u8>);

impl bincode::enc::write::Writer for VecWriter<'_> {
    #[inline]
    fn write(&mut self, bytes: &[u8]) -> Result<(), bincode::error::EncodeError> {
        self.0.extend_from_slice(bytes);
        Ok(())
    }
}

/// The frame of `msg`, in a new buffer. In a loop, prefer [`encode_into`] with one buffer.
pub fn encode<M: Message>(msg: &M) -> Vec<u8> {
    let mut buf = Vec::with_capacity(HEADER_LEN + msg.size_hint());
    encode_into(msg, &mut buf);
    buf
}

/// Replaces the contents of `buf` with the frame of `msg`, keeping its capacity.
pub fn encode_into<M: Message>(msg: &M, buf: &mut Vec<u8>) {
    buf.clear();
    buf.extend_from_slice(&MAGIC);
    buf.extend_from_slice(&SCHEMA_VERSION.to_le_bytes());
    buf.push(M::KIND);
    if let Err(e) = bincode::serde::encode_into_writer(msg, VecWriter(buf), config()) {
        // bincode fails only on sequences of unknown length and on errors raised by Serialize
        // impls; the messages are plain derived structs of fixed-length fields and Vecs, and
        // the writer cannot fail, so this is a bug in this crate, not something input can reach.
        unreachable!("encoding a {} cannot fail: {e}", std::any::type_name::<M>());
    }
}

/// The message in `bytes`, which must be exactly one frame of kind `M::KIND` and version
/// [`SCHEMA_VERSION`]. Never panics, whatever the bytes; a [`Weights`] whose checksum does not
/// match is refused.
pub fn decode<M: Message>(bytes: &[u8]) -> Result<M, DecodeError> {
    if bytes.len() > HEADER_LEN + MAX_PAYLOAD {
        return Err(DecodeError::TooLarge { len: bytes.len() - HEADER_LEN });
    }
    let kind = peek_kind(bytes)?;
    if kind != M::KIND {
        return Err(DecodeError::Kind { found: kind, expected: M::KIND });
    }
    let payload = &bytes[HEADER_LEN..];
    let (msg, read): (M, usize) = bincode::serde::decode_from_slice(payload, config()).map_err(|e| match e {
        bincode::error::DecodeError::LimitExceeded => DecodeError::TooLarge { len: payload.len() },
        e => DecodeError::Malformed { detail: e.to_string() },
    })?;
    if read != payload.len() {
        return Err(DecodeError::Trailing { extra: payload.len().saturating_sub(read) });
    }
    msg.check()?;
    Ok(msg)
}

/// The kind byte of a frame after checking its length, magic and version; [`decode`] starts
/// here, and a subscriber that gets several kinds on one key (none does in docs/wire.md, but a
/// recorder might) can dispatch on it.
pub fn peek_kind(bytes: &[u8]) -> Result<u8, DecodeError> {
    let header = bytes.get(..HEADER_LEN).ok_or(DecodeError::Short { len: bytes.len() })?;
    let found = [header[0], header[1], header[2], header[3]];
    if found != MAGIC {
        return Err(DecodeError::Magic { found });
    }
    let version = u16::from_le_bytes([header[4], header[5]]);
    if version != SCHEMA_VERSION {
        return Err(DecodeError::Version { found: version });
    }
    Ok(header[6])
}

/// Every message's kind byte, one per [`Message`] implementation. The kind bytes are part of
/// the schema: the check below keeps them distinct, at compile time.
pub const MESSAGE_KINDS: [u8; 8] = [
    TransitionBatch::KIND,
    EpisodeSummary::KIND,
    Weights::KIND,
    SampleRequest::KIND,
    SampleReply::KIND,
    PriorityUpdate::KIND,
    StreamDemand::KIND,
    RolloutSegment::KIND,
];

const _: () = {
    let kinds = MESSAGE_KINDS;
    let mut i = 0;
    while i < kinds.len() {
        let mut j = i + 1;
        while j < kinds.len() {
            assert!(kinds[i] != kinds[j], "two messages share a kind byte");
            j += 1;
        }
        i += 1;
    }
};

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::WeightsKind;

    #[test]
    fn header_layout() {
        let bytes = encode(&SampleRequest { n: 300 });
        assert_eq!(&bytes[..4], b"SSTR");
        assert_eq!(&bytes[4..6], &[3, 0]);
        assert_eq!(bytes[6], SampleRequest::KIND);
        // 300 as a bincode varint: 251 marks a u16 that follows, little-endian.
        assert_eq!(&bytes[7..], &[251, 44, 1]);
        assert_eq!(peek_kind(&bytes), Ok(SampleRequest::KIND));
        assert_eq!(decode::<SampleRequest>(&bytes), Ok(SampleRequest { n: 300 }));
    }

    #[test]
    fn encode_into_reuses_the_buffer() {
        let w = Weights::new(WeightsKind::Policy, 7, 1, 2, vec![9; 4096]);
        let mut buf = Vec::new();
        encode_into(&w, &mut buf);
        let first = buf.clone();
        let cap = buf.capacity();
        let ptr = buf.as_ptr();
        encode_into(&w, &mut buf);
        assert_eq!(buf, first);
        assert_eq!((buf.capacity(), buf.as_ptr()), (cap, ptr));
        assert_eq!(encode(&w), first);
    }

    #[test]
    fn oversized_input_is_too_large_before_parsing() {
        let big = vec![0u8; HEADER_LEN + MAX_PAYLOAD + 1];
        let err = decode::<Weights>(&big).err();
        assert_eq!(err.as_ref().map(DecodeError::reason), Some("too_large"));
    }

    #[test]
    fn forged_lengths_do_not_allocate_or_panic() {
        // A Weights header claiming a 2^60-byte safetensors field, then nothing.
        let mut bytes = encode(&Weights::new(WeightsKind::Policy, 0, 0, 0, Vec::new()));
        bytes.truncate(HEADER_LEN + 4); // kind, version, learner_step, env_steps (1 byte each)
        bytes.push(253); // u64 varint follows
        bytes.extend_from_slice(&(1u64 << 60).to_le_bytes());
        let err = decode::<Weights>(&bytes).err();
        assert!(matches!(err.as_ref().map(DecodeError::reason), Some("too_large" | "malformed")), "{err:?}");
    }
}
