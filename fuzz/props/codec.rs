//! The codec's properties: `proto::decode` of any bytes as any message kind.

use super::alloc::peak_during;
use socialstar_proto::{
    decode, encode, DecodeError, EpisodeSummary, Message, PriorityUpdate, RolloutSegment, SampleReply, SampleRequest,
    StreamDemand, TransitionBatch, Weights, DECODE_REASONS, HEADER_LEN, MAGIC, MAX_PAYLOAD, SCHEMA_VERSION,
};
use std::fmt::Debug;

/// The most one decode of `len` bytes may allocate at once. A decoded message holds at most 8
/// bytes per input byte (a `u64` varint takes one byte); a `Vec` that grows by doubling
/// briefly holds its old and new buffer (×3 at worst); and serde preallocates at most 1 MiB for
/// a sequence whatever length it claims, three sequences deep at most (a `SampleReply`'s
/// transitions, their states' pedestrians). A decode that allocates for a length before it has
/// the bytes breaks this for short inputs.
pub fn memory_bound(len: usize) -> usize {
    24 * len + (4 << 20)
}

/// The reason the header alone gives for refusing `bytes` as `M`, or `None` when the payload
/// decides.
pub fn header_verdict<M: Message>(bytes: &[u8]) -> Option<&'static str> {
    if bytes.len() > HEADER_LEN + MAX_PAYLOAD {
        Some("too_large")
    } else if bytes.len() < HEADER_LEN {
        Some("short")
    } else if bytes[..4] != MAGIC {
        Some("magic")
    } else if bytes[4..6] != SCHEMA_VERSION.to_le_bytes() {
        Some("version")
    } else if bytes[6] != M::KIND {
        Some("kind")
    } else {
        None
    }
}

/// `decode::<M>(bytes)`: never panics, allocates within [`memory_bound`], refuses with the
/// reason the header gives or a payload reason, and what it accepts re-encodes to a frame that
/// decodes to the same message (compared as bytes, so NaNs compare too). Returns the result.
pub fn check_as<M: Message + Debug>(bytes: &[u8]) -> Result<M, DecodeError> {
    let (result, peak) = peak_during(|| decode::<M>(bytes));
    let bound = memory_bound(bytes.len());
    assert!(
        peak <= bound,
        "decoding {} bytes as kind {} allocated {peak} bytes at once, over the bound of {bound}",
        bytes.len(),
        M::KIND
    );
    match (header_verdict::<M>(bytes), &result) {
        (Some(reason), Err(e)) => assert_eq!(e.reason(), reason, "{e}"),
        (Some(reason), Ok(m)) => panic!("a frame whose header says `{reason}` decoded to {m:?}"),
        (None, Err(e)) => assert!(
            matches!(e.reason(), "malformed" | "trailing" | "checksum" | "too_large"),
            "a frame with a valid header refused as `{}`: {e}",
            e.reason()
        ),
        (None, Ok(m)) => {
            let again = encode(m);
            let back: M = decode(&again).unwrap_or_else(|e| panic!("{m:?} decoded, but its re-encoding does not: {e}"));
            assert_eq!(encode(&back), again, "{m:?} changed on a round trip");
        }
    }
    if let Err(e) = &result {
        assert!(DECODE_REASONS.contains(&e.reason()), "unlisted reason {}", e.reason());
        let text = e.to_string();
        assert!(!text.is_empty() && text.len() < 4096, "an unhelpful or unbounded message: {text:?}");
    }
    result
}

/// [`check_as`] for every message kind (`proto::MESSAGE_KINDS`); returns how many accepted.
pub fn check_frame(bytes: &[u8]) -> usize {
    [
        check_as::<TransitionBatch>(bytes).is_ok(),
        check_as::<EpisodeSummary>(bytes).is_ok(),
        check_as::<Weights>(bytes).is_ok(),
        check_as::<SampleRequest>(bytes).is_ok(),
        check_as::<SampleReply>(bytes).is_ok(),
        check_as::<PriorityUpdate>(bytes).is_ok(),
        check_as::<StreamDemand>(bytes).is_ok(),
        check_as::<RolloutSegment>(bytes).is_ok(),
    ]
    .into_iter()
    .filter(|&ok| ok)
    .count()
}
