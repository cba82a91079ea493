//! Logging setup.

use tracing_subscriber::EnvFilter;

/// The filter used when `RUST_LOG` is unset: our own info, and only zenoh's warnings (zenoh
/// logs every link at info).
pub const DEFAULT_LOG_FILTER: &str = "info,zenoh=warn";

/// The filter for a `RUST_LOG` value: it, or [`DEFAULT_LOG_FILTER`] when it is unset, blank or
/// invalid, with why an invalid one was ignored.
fn filter(rust_log: Option<&str>) -> (EnvFilter, Option<String>) {
    match rust_log {
        Some(spec) if !spec.trim().is_empty() => match EnvFilter::try_new(spec) {
            Ok(filter) => (filter, None),
            Err(e) => (EnvFilter::new(DEFAULT_LOG_FILTER), Some(format!("{spec:?}: {e}"))),
        },
        _ => (EnvFilter::new(DEFAULT_LOG_FILTER), None),
    }
}

/// Installs a `tracing` subscriber writing to stderr, filtered by `RUST_LOG` (default
/// [`DEFAULT_LOG_FILTER`]). Safe to call more than once (tests, several services in one
/// process): later calls leave the first subscriber in place. Returns whether this call
/// installed it.
pub fn init_tracing() -> bool {
    let (filter, bad_env) = filter(std::env::var("RUST_LOG").ok().as_deref());
    let installed = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).try_init().is_ok();
    if let (true, Some(why)) = (installed, bad_env) {
        tracing::warn!("ignoring invalid RUST_LOG {why}; using {DEFAULT_LOG_FILTER:?}");
    }
    installed
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_init_leaves_the_first_subscriber() {
        init_tracing();
        assert!(tracing::dispatcher::has_been_set(), "a subscriber is installed");
        assert!(!init_tracing(), "a second call installs nothing");
    }

    #[test]
    fn an_invalid_rust_log_falls_back_to_the_default_and_says_why() {
        assert!(filter(Some("info,zenoh=warn")).1.is_none());
        assert!(filter(None).1.is_none() && filter(Some("  ")).1.is_none());
        let (used, why) = filter(Some("zenoh=notalevel"));
        assert_eq!(used.to_string(), EnvFilter::new(DEFAULT_LOG_FILTER).to_string());
        assert!(why.is_some_and(|w| w.contains("zenoh=notalevel")));
    }
}
