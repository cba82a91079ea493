//! The eval queryable's JSON: requests (`proto::decode_eval_request`, then
//! `EvalRequest::validate`) and replies, metrics.json among them (`proto::decode_eval_reply`).

use super::alloc::peak_during;
use socialstar_proto::{
    decode_eval_reply, decode_eval_request, encode_eval_reply, EvalLimits, EvalRequest, MAX_EVAL_REQUEST_BYTES,
};

/// The most parsing `len` bytes of JSON may allocate at once: the strings it holds (no longer
/// than their text), a `Vec` doubling (×3 while it moves), and metrics' per-episode records
/// (a record of ~150 bytes in memory takes at least ~230 bytes of JSON with its field names).
pub fn memory_bound(len: usize) -> usize {
    8 * len + (64 << 10)
}

/// The fields of a request, as `validate`'s messages name them.
const REQUEST_FIELDS: [&str; 7] =
    ["`scenario`", "`scenario_toml`", "`policy`", "`episodes`", "`seed`", "`checkpoint`", "`weights_version`"];

/// A request's bytes: never a panic, memory within [`memory_bound`]; a refusal names where
/// the JSON is wrong (its line and column) or the size limit; an accepted request round-trips
/// through its JSON, and `validate` either accepts it or names the field at fault.
pub fn check_request(bytes: &[u8]) -> Option<EvalRequest> {
    let (result, peak) = peak_during(|| decode_eval_request(bytes));
    let bound = memory_bound(bytes.len());
    assert!(peak <= bound, "parsing a {}-byte request allocated {peak} bytes, over {bound}", bytes.len());
    let request = match result {
        Ok(r) => r,
        Err(e) => {
            if bytes.len() > MAX_EVAL_REQUEST_BYTES {
                assert!(e.contains("over the 1048576-byte limit"), "{e}");
            } else {
                assert!(e.starts_with("invalid eval request: ") && e.contains(" at line "), "{e}");
            }
            return None;
        }
    };
    let json = serde_json::to_vec(&request).unwrap_or_else(|e| panic!("{request:?} does not serialise: {e}"));
    if json.len() <= MAX_EVAL_REQUEST_BYTES {
        let back = decode_eval_request(&json).unwrap_or_else(|e| panic!("{request:?} does not parse back: {e}"));
        assert_eq!(back, request);
    }
    for limits in [EvalLimits::default(), EvalLimits { max_episodes: 5, ..EvalLimits::default() }] {
        if let Err(m) = request.validate(&limits) {
            assert!(REQUEST_FIELDS.iter().any(|f| m.contains(f)), "a refusal that names no field: {m}");
        }
    }
    Some(request)
}

/// A reply's bytes (metrics.json or `{"error": ...}`): never a panic, memory within
/// [`memory_bound`]; a refusal says where; an accepted reply round-trips through
/// `encode_eval_reply` exactly.
pub fn check_reply(bytes: &[u8]) -> bool {
    let (result, peak) = peak_during(|| decode_eval_reply(bytes));
    let bound = memory_bound(bytes.len());
    assert!(peak <= bound, "parsing a {}-byte reply allocated {peak} bytes, over {bound}", bytes.len());
    match result {
        Err(e) => {
            assert!(e.starts_with("invalid eval reply: ") && e.contains(" at line "), "{e}");
            false
        }
        Ok(reply) => {
            let json = encode_eval_reply(&reply);
            let back = decode_eval_reply(&json).unwrap_or_else(|e| panic!("{reply:?} does not parse back: {e}"));
            assert_eq!(back, reply, "changed on a round trip through {}", String::from_utf8_lossy(&json));
            true
        }
    }
}
