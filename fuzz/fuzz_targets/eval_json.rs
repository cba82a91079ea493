//! The eval queryable's JSON (fuzz/props/eval.rs): the bytes as a request
//! (`decode_eval_request`, then `EvalRequest::validate`) and as a reply (`decode_eval_reply`:
//! metrics.json or `{"error": ...}`). No panic, allocation within `eval::memory_bound`, refusals
//! that say where or which field, and what parses round-trips.
#![no_main]

#[path = "../props/alloc.rs"]
mod alloc;
#[path = "../props/eval.rs"]
mod eval;

use libfuzzer_sys::fuzz_target;

#[global_allocator]
static ALLOC: alloc::PeakAlloc = alloc::PeakAlloc;

fuzz_target!(init: alloc::assert_counting(), |data: &[u8]| {
    eval::check_request(data);
    eval::check_reply(data);
});
