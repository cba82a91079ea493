//! The CLI's configuration file (fuzz/props/config.rs): `Config::parse` of the bytes (when
//! they are UTF-8), compiled in from services/cli/config.rs (the binary crate has no library to
//! depend on). No panic, allocation within `config_props::memory_bound`, errors that name the
//! source and where or which key, and a round trip through the TOML of what is accepted.
//! Needs the `cli` feature (candle and zenoh, through the services' settings).
#![no_main]

#[path = "../props/alloc.rs"]
mod alloc;
#[path = "../../services/cli/config.rs"]
#[allow(dead_code, reason = "only Config::parse is fuzzed; the per-service builders go unused here")]
mod config;
#[path = "../props/config.rs"]
mod config_props;

/// What services/cli/config.rs names of the CLI's router module (its `Config::router`).
mod router {
    #[derive(Debug, Clone)]
    pub struct RouterConfig {
        #[allow(dead_code, reason = "built by Config::router, read by the CLI's router only")]
        pub run: String,
    }
}

use libfuzzer_sys::fuzz_target;

#[global_allocator]
static ALLOC: alloc::PeakAlloc = alloc::PeakAlloc;

fuzz_target!(init: alloc::assert_counting(), |data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    config_props::check_text(text, config::Config::parse);
});
