//! Logging setup.

use tracing_subscriber::EnvFilter;

/// The filter used when `RUST_LOG` is unset: our own info, and only zenoh's warnings (zenoh
/// logs every link at info).
pub const DEFAULT_LOG_FILTER: &str = "info,zenoh=warn";

/// Installs a `tracing` subscriber writing to stderr, filtered by `RUST_LOG` (default
/// [`DEFAULT_LOG_FILTER`]). Safe to call more than once (tests, several services in one
/// process): later calls leave the first subscriber in place.
pub fn init_tracing() {
    let (filter, bad_env) = match std::env::var("RUST_LOG") {
        Ok(spec) if !spec.trim().is_empty() => match EnvFilter::try_new(&spec) {
            Ok(filter) => (filter, None),
            Err(e) => (EnvFilter::new(DEFAULT_LOG_FILTER), Some(format!("{spec:?}: {e}"))),
        },
        _ => (EnvFilter::new(DEFAULT_LOG_FILTER), None),
    };
    let installed = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).try_init().is_ok();
    if let (true, Some(why)) = (installed, bad_env) {
        tracing::warn!("ignoring invalid RUST_LOG {why}; using {DEFAULT_LOG_FILTER:?}");
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn init_twice_is_harmless() {
        super::init_tracing();
        super::init_tracing();
        tracing::info!("still alive");
    }
}
