//! TOML config loading: defaults, then a file (or the embedded default text); and the range
//! checks of the services' `validate()`, whose messages name the key.

use std::fmt::Display;
use std::ops::RangeInclusive;
use std::path::Path;

use anyhow::{anyhow, Context as _};
use serde::de::DeserializeOwned;

/// Loads a service's config.
///
/// With `path`, reads and parses that file; without, parses `embedded_default` (the text of
/// the shipped default config, usually `include_str!`-ed), which errors name `source_name`.
/// Empty text gives `T::default()`. Fields missing from the text take their defaults when `T`
/// uses `#[serde(default)]`; with `#[serde(deny_unknown_fields)]` a misspelt key is an error.
///
/// Errors name the file and carry toml's message, which names the key, its line and what was
/// expected. Never panics on bad input.
pub fn load_toml<T: DeserializeOwned + Default>(
    path: Option<&Path>,
    embedded_default: &str,
    source_name: &str,
) -> anyhow::Result<T> {
    let (text, name) = match path {
        Some(path) => {
            let text =
                std::fs::read_to_string(path).with_context(|| format!("cannot read config file {}", path.display()))?;
            (text, path.display().to_string())
        }
        None => (embedded_default.to_owned(), source_name.to_owned()),
    };
    if text.trim().is_empty() {
        return Ok(T::default());
    }
    toml::from_str(&text).map_err(|e| anyhow!("invalid config {name}: {e}"))
}

/// Checks one setting: `Err` names `key`, the range and the value. NaN is never in range.
pub fn check_range<T: PartialOrd + Display>(key: &str, value: T, range: RangeInclusive<T>) -> Result<(), String> {
    if range.contains(&value) {
        Ok(())
    } else {
        Err(format!("`{key}` must be in {}..={}, got {value}", range.start(), range.end()))
    }
}

/// Checks a period in seconds where 0 means off: otherwise finite and at least a millisecond,
/// so that it never becomes a zero or unrepresentable `Duration` (which would panic a timer).
pub fn check_period(key: &str, seconds: f64) -> Result<(), String> {
    if seconds == 0.0 || (1e-3..=1e9).contains(&seconds) {
        Ok(())
    } else {
        Err(format!("`{key}` must be 0 (off) or between 0.001 and 1e9 s, got {seconds}"))
    }
}

#[cfg(test)]
mod tests {
    use serde::Deserialize;

    use super::*;

    #[derive(Debug, Deserialize, PartialEq)]
    #[serde(deny_unknown_fields, default)]
    struct Cfg {
        /// Batch size.
        batch: u32,
        name: String,
        inner: Inner,
    }

    #[derive(Debug, Deserialize, PartialEq)]
    #[serde(deny_unknown_fields, default)]
    struct Inner {
        rate: f64,
    }

    impl Default for Cfg {
        fn default() -> Self {
            Cfg { batch: 64, name: "x".into(), inner: Inner::default() }
        }
    }

    impl Default for Inner {
        fn default() -> Self {
            Inner { rate: 0.5 }
        }
    }

    const EMBEDDED: &str = "batch = 32\n";

    #[test]
    fn range_checks_name_the_key() {
        assert_eq!(check_range("envs", 3usize, 1..=64), Ok(()));
        assert_eq!(check_range("envs", 0usize, 1..=64), Err("`envs` must be in 1..=64, got 0".into()));
        assert!(check_range("rate", f64::NAN, 0.0..=1.0).unwrap_err().contains("NaN"));
        for ok in [0.0, 0.001, 60.0] {
            assert_eq!(check_period("every_s", ok), Ok(()));
        }
        for bad in [f64::INFINITY, f64::NAN, -1.0, 1e-12, 1e10] {
            assert!(check_period("every_s", bad).unwrap_err().starts_with("`every_s` must be 0 (off)"), "{bad}");
        }
    }

    #[test]
    fn embedded_default_then_struct_defaults() {
        let cfg: Cfg = load_toml(None, EMBEDDED, "configs/default.toml").unwrap();
        assert_eq!(cfg, Cfg { batch: 32, ..Cfg::default() });
        let cfg: Cfg = load_toml(None, "", "nothing").unwrap();
        assert_eq!(cfg, Cfg::default());
    }

    #[test]
    fn file_overrides() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("svc.toml");
        std::fs::write(&path, "name = \"y\"\n[inner]\nrate = 0.25\n").unwrap();
        let cfg: Cfg = load_toml(Some(&path), EMBEDDED, "embedded").unwrap();
        assert_eq!(cfg, Cfg { batch: 64, name: "y".into(), inner: Inner { rate: 0.25 } });
    }

    #[test]
    fn unknown_key_is_named_with_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.toml");
        std::fs::write(&path, "batch = 1\n[inner]\nraet = 2.0\n").unwrap();
        let err = load_toml::<Cfg>(Some(&path), EMBEDDED, "embedded").unwrap_err();
        let text = format!("{err:#}");
        assert!(text.contains("raet"), "{text}");
        assert!(text.contains(&path.display().to_string()), "{text}");
    }

    #[test]
    fn wrong_type_is_named() {
        let err = load_toml::<Cfg>(None, "batch = \"many\"\n", "configs/default.toml").unwrap_err();
        let text = format!("{err:#}");
        assert!(text.contains("configs/default.toml") && text.contains("batch"), "{text}");
    }

    #[test]
    fn missing_file_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("does-not-exist.toml");
        let err = load_toml::<Cfg>(Some(&path), EMBEDDED, "embedded").unwrap_err();
        let text = format!("{err:#}");
        assert!(text.contains("does-not-exist.toml"), "{text}");
    }
}
