//! TOML config loading: defaults, then a file (or the embedded default text).

use std::path::Path;

use anyhow::{anyhow, Context as _};
use serde::de::DeserializeOwned;

/// Loads a service's config.
///
/// With `path`, reads and parses that file; without, parses `embedded_default` (the text of
/// the shipped default config, usually `include_str!`-ed), which errors name `source_name`.
/// Empty text gives `T::default()`. Fields missing from the text take their defaults when `T`
/// uses `#[serde(default)]`; with `#[serde(deny_unknown_fields)]` a misspelt key is an error
/// (STYLE.md habit 5).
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
