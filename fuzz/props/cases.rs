//! How many cases a proptest fuzz test runs: `SOCIALSTAR_FUZZ_CASES` if set (one number for
//! every fuzz test of the workspace, e.g. 100000 for a long run), else the test's own default,
//! chosen so that all of them together stay under a minute of `cargo test --release --workspace`
//! on 2 cores.

use proptest::test_runner::Config;

/// The environment variable that overrides every fuzz test's case count.
pub const CASES_VAR: &str = "SOCIALSTAR_FUZZ_CASES";

pub fn config(default_cases: u32) -> Config {
    let cases = match std::env::var(CASES_VAR) {
        Ok(v) => v.trim().parse().unwrap_or_else(|_| panic!("{CASES_VAR}={v:?} is not a whole number of cases")),
        Err(_) => default_cases,
    };
    // No regression files: the suites live outside src/, where proptest's file persistence
    // finds no root to keep them by. A failure prints its shrunk input; it becomes a named test.
    Config { cases, failure_persistence: None, ..Config::default() }
}
