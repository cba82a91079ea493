//! `proto::decode` of arbitrary bytes as every message kind (fuzz/props/codec.rs): no panic,
//! allocation within `codec::memory_bound`, refusals with the header's reason or a payload
//! reason, and whatever decodes re-encodes to a frame that decodes to the same message.
#![no_main]

#[path = "../props/alloc.rs"]
mod alloc;
#[path = "../props/codec.rs"]
mod codec;

use libfuzzer_sys::fuzz_target;

#[global_allocator]
static ALLOC: alloc::PeakAlloc = alloc::PeakAlloc;

fuzz_target!(init: alloc::assert_counting(), |data: &[u8]| {
    codec::check_frame(data);
});
