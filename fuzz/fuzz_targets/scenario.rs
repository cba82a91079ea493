//! Scenario files (fuzz/props/scenario.rs): `Scenario::from_toml` of the bytes (when they are
//! UTF-8: a scenario reaches the evaluator as a JSON string), with no panic, allocation within
//! `scenario::memory_bound`, errors that name the source and key, and a round trip through the
//! TOML of what is accepted; then two episodes of up to 8 steps of an environment built from it,
//! with finite observations and rewards.
#![no_main]

#[path = "../props/alloc.rs"]
mod alloc;
#[path = "../props/scenario.rs"]
mod scenario;

use libfuzzer_sys::fuzz_target;

#[global_allocator]
static ALLOC: alloc::PeakAlloc = alloc::PeakAlloc;

fuzz_target!(init: alloc::assert_counting(), |data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Some(s) = scenario::check_text(text) {
        scenario::check_runs(s, 8);
    }
});
