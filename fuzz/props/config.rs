//! The CLI's configuration file: `Config::parse` (services/cli/config.rs), given here as a
//! function so that this file does not depend on the binary crate that owns it.

use super::alloc::peak_during;
use serde::Serialize;
use std::fmt::Debug;

/// The name the properties give the text; every error must start with it.
pub const SOURCE: &str = "fuzz.toml";

/// The most parsing `len` bytes may allocate at once, as for scenarios (the configuration's
/// own defaults are allocated whatever the text).
pub fn memory_bound(len: usize) -> usize {
    128 * len + (1 << 20)
}

/// `parse(text, SOURCE)`: never a panic, memory within [`memory_bound`]; a refusal names the
/// source and either where the TOML is wrong (line and column) or the key whose value is not
/// allowed (in backticks); an accepted configuration round-trips through its TOML (so it holds
/// no NaN either). Returns what was accepted.
pub fn check_text<C: Serialize + PartialEq + Debug>(
    text: &str,
    parse: impl Fn(&str, &str) -> anyhow::Result<C>,
) -> Option<C> {
    let (result, peak) = peak_during(|| parse(text, SOURCE));
    let bound = memory_bound(text.len());
    assert!(peak <= bound, "parsing {} bytes allocated {peak} bytes, over {bound}", text.len());
    let config = match result {
        Ok(c) => c,
        Err(e) => {
            let message = format!("{e:#}");
            assert!(message.starts_with(SOURCE), "the error does not name its source: {message}");
            let located = message.contains("TOML parse error at line ") || message.contains('`');
            assert!(located, "the error says neither where nor which key: {message}");
            return None;
        }
    };
    let again = toml::to_string(&config).unwrap_or_else(|e| panic!("{config:?} does not serialise: {e}"));
    let back =
        parse(&again, SOURCE).unwrap_or_else(|e| panic!("an accepted config's own TOML is refused: {e:#}\n{again}"));
    assert_eq!(back, config, "changed on a round trip through\n{again}");
    Some(config)
}
