//! The flags every service subcommand takes (docs/cli.md), and the service's identity. Run
//! names and ids become key levels, so they are checked by the one rule that builds keys,
//! `proto::keys::check_name`, when the flags are parsed.

use socialstar_proto::keys::{self, DEFAULT_RUN};
use socialstar_runtime::ZenohArgs;
use std::net::SocketAddr;
use std::path::PathBuf;
use zenoh::Session;

fn parse_run(name: &str) -> Result<String, keys::KeyError> {
    keys::check_name("run", name).map(|()| name.to_owned())
}

fn parse_id(name: &str) -> Result<String, keys::KeyError> {
    keys::check_name("id", name).map(|()| name.to_owned())
}

/// The flags every service binary takes; flatten with `#[command(flatten)]`.
#[derive(clap::Args, Clone, Debug, PartialEq, Eq)]
pub struct ServiceArgs {
    /// TOML config file; without it the embedded defaults are used.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Run name: every key of this run starts `socialstar/<NAME>`.
    #[arg(long, value_name = "NAME", default_value = DEFAULT_RUN, value_parser = parse_run)]
    pub run: String,
    /// Service id [default: the Zenoh session id, unique per process].
    #[arg(long, value_name = "ID", value_parser = parse_id)]
    pub id: Option<String>,
    /// Serve Prometheus `/metrics` on this address, e.g. 127.0.0.1:9100 (port 0: OS-chosen).
    #[arg(long, value_name = "ADDR")]
    pub metrics: Option<SocketAddr>,
    /// Write the addresses this service bound (Zenoh endpoints, /metrics) to FILE as one JSON
    /// object once it is up, for scripts and tests that start it on port 0.
    #[arg(long, value_name = "FILE")]
    pub ready_file: Option<PathBuf>,
    /// Zenoh flags.
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

impl Default for ServiceArgs {
    fn default() -> Self {
        ServiceArgs {
            config: None,
            run: DEFAULT_RUN.to_owned(),
            id: None,
            metrics: None,
            ready_file: None,
            zenoh: ZenohArgs::default(),
        }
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
            "--ready-file",
            "up.json",
        ])
        .unwrap();
        let s = cli.service;
        assert_eq!((s.run.as_str(), s.id.as_deref()), ("exp1", Some("w0")));
        assert_eq!(s.metrics, Some("127.0.0.1:0".parse().unwrap()));
        assert_eq!(s.zenoh.connect, ["tcp/127.0.0.1:7447", "tcp/127.0.0.1:7448"]);
        assert_eq!(s.zenoh.listen, ["tcp/127.0.0.1:0"]);
        assert_eq!(s.zenoh.mode, Some(socialstar_runtime::Mode::Client));
        assert!(s.zenoh.no_multicast_scouting);
        assert_eq!(s.config.as_deref(), Some(std::path::Path::new("c.toml")));
        assert_eq!(s.ready_file.as_deref(), Some(std::path::Path::new("up.json")));
    }

    #[test]
    fn bad_run_and_id_are_refused_by_the_parser_with_the_key_rule() {
        for (flag, bad) in [("--run", "a/b"), ("--run", ".."), ("--run", "**"), ("--id", ""), ("--id", "é")] {
            let err = Cli::try_parse_from(["svc", flag, bad]).unwrap_err().to_string();
            assert!(err.contains(flag), "{flag} {bad:?}: {err}");
        }
        let long = "x".repeat(keys::MAX_NAME_LEN + 1);
        assert!(Cli::try_parse_from(["svc", "--run", &long]).is_err());
        assert!(Cli::try_parse_from(["svc", "--run", &long[1..]]).is_ok());
    }
}
