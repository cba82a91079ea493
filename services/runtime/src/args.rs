//! The service flags of SPEC §4 and the service's identity.

use std::net::SocketAddr;
use std::path::PathBuf;

use zenoh::Session;

use crate::net::ZenohArgs;

/// The run name used when `--run` is not given (SPEC §6: keys start `socialstar/default`).
pub const DEFAULT_RUN: &str = "default";

/// Longest run name or service id accepted.
pub const MAX_NAME_LEN: usize = 64;

/// Why a run name or service id was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NameError {
    /// The name was empty.
    #[error("a name must not be empty")]
    Empty,
    /// The name was longer than [`MAX_NAME_LEN`] bytes.
    #[error("`{name}` is {len} characters long; at most {MAX_NAME_LEN} are allowed")]
    TooLong {
        /// The refused name.
        name: String,
        /// Its length in bytes.
        len: usize,
    },
    /// The name held a character outside `[A-Za-z0-9_.-]`.
    #[error("`{name}` contains {bad:?}; only letters, digits, `_`, `.` and `-` are allowed")]
    BadChar {
        /// The refused name.
        name: String,
        /// The first offending character.
        bad: char,
    },
}

/// Checks a run name or service id: non-empty, at most [`MAX_NAME_LEN`] characters, only
/// `[A-Za-z0-9_.-]`. These become one key-expression chunk, so `/`, `*`, `$`, `?` and `#` must
/// never get in (`socialstar-proto` checks again when it builds a key).
pub fn validate_name(name: &str) -> Result<&str, NameError> {
    if name.is_empty() {
        return Err(NameError::Empty);
    }
    if let Some(bad) = name.chars().find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '_' | '.' | '-'))) {
        return Err(NameError::BadChar { name: name.to_owned(), bad });
    }
    if name.len() > MAX_NAME_LEN {
        return Err(NameError::TooLong { name: name.to_owned(), len: name.len() });
    }
    Ok(name)
}

fn parse_name(name: &str) -> Result<String, NameError> {
    validate_name(name).map(str::to_owned)
}

/// The flags every service binary takes (SPEC §4); flatten with `#[command(flatten)]`.
#[derive(clap::Args, Clone, Debug, PartialEq, Eq)]
pub struct ServiceArgs {
    /// TOML config file; without it the embedded defaults are used.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Run name: every key of this run starts `socialstar/<NAME>`.
    #[arg(long, value_name = "NAME", default_value = DEFAULT_RUN, value_parser = parse_name)]
    pub run: String,
    /// Service id [default: the Zenoh session id, unique per process].
    #[arg(long, value_name = "ID", value_parser = parse_name)]
    pub id: Option<String>,
    /// Serve Prometheus `/metrics` on this address, e.g. 127.0.0.1:9100 (port 0: OS-chosen).
    #[arg(long, value_name = "ADDR")]
    pub metrics: Option<SocketAddr>,
    /// Zenoh flags.
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

impl Default for ServiceArgs {
    fn default() -> Self {
        ServiceArgs { config: None, run: DEFAULT_RUN.to_owned(), id: None, metrics: None, zenoh: ZenohArgs::default() }
    }
}

/// This service's id: `--id` if given, else the Zenoh session id (hex, unique per session).
pub fn service_id(args: &ServiceArgs, session: &Session) -> String {
    match &args.id {
        Some(id) => id.clone(),
        None => session.zid().to_string(),
    }
}

#[cfg(test)]
mod tests {
    use clap::Parser;

    use super::*;

    #[derive(Parser, Debug)]
    struct Cli {
        #[command(flatten)]
        service: ServiceArgs,
    }

    #[test]
    fn names_are_validated() {
        assert_eq!(validate_name("worker-3.a_b"), Ok("worker-3.a_b"));
        assert_eq!(validate_name(""), Err(NameError::Empty));
        assert!(matches!(validate_name("a/b"), Err(NameError::BadChar { bad: '/', .. })));
        assert!(matches!(validate_name("**"), Err(NameError::BadChar { bad: '*', .. })));
        assert!(matches!(validate_name("é"), Err(NameError::BadChar { bad: 'é', .. })));
        assert!(validate_name(&"x".repeat(MAX_NAME_LEN)).is_ok());
        assert!(matches!(validate_name(&"x".repeat(MAX_NAME_LEN + 1)), Err(NameError::TooLong { len: 65, .. })));
    }

    #[test]
    fn flags_parse_with_defaults() {
        let cli = Cli::try_parse_from(["svc"]).unwrap();
        assert_eq!(cli.service, ServiceArgs::default());

        let cli = Cli::try_parse_from([
            "svc",
            "--run",
            "exp1",
            "--id",
            "w0",
            "--metrics",
            "127.0.0.1:0",
            "--connect",
            "tcp/127.0.0.1:7447",
            "--connect",
            "tcp/127.0.0.1:7448",
            "--listen",
            "tcp/127.0.0.1:0",
            "--mode",
            "client",
            "--no-multicast-scouting",
            "--config",
            "c.toml",
        ])
        .unwrap();
        let s = cli.service;
        assert_eq!((s.run.as_str(), s.id.as_deref()), ("exp1", Some("w0")));
        assert_eq!(s.metrics, Some("127.0.0.1:0".parse().unwrap()));
        assert_eq!(s.zenoh.connect, ["tcp/127.0.0.1:7447", "tcp/127.0.0.1:7448"]);
        assert_eq!(s.zenoh.listen, ["tcp/127.0.0.1:0"]);
        assert_eq!(s.zenoh.mode, Some(crate::Mode::Client));
        assert!(s.zenoh.no_multicast_scouting);
        assert_eq!(s.config.as_deref(), Some(std::path::Path::new("c.toml")));
    }

    #[test]
    fn bad_run_and_id_are_refused_by_the_parser() {
        let err = Cli::try_parse_from(["svc", "--run", "a/b"]).unwrap_err().to_string();
        assert!(err.contains("--run") && err.contains("a/b"), "{err}");
        let err = Cli::try_parse_from(["svc", "--id", ""]).unwrap_err().to_string();
        assert!(err.contains("--id"), "{err}");
    }
}
