//! Zenoh flags, config and session helpers.

use std::path::PathBuf;
use std::str::FromStr;

use anyhow::{anyhow, bail, Context as _};
use zenoh::config::EndPoint;
use zenoh::key_expr::KeyExpr;
use zenoh::pubsub::Publisher;
use zenoh::qos::{CongestionControl, Reliability};
use zenoh::{Config, Session};

/// Link protocols compiled into this build (see the `zenoh` features in the workspace
/// `Cargo.toml`); an endpoint naming another one is refused before zenoh ever sees it. `tls`
/// needs its certificates in a `--zenoh-config` file (`transport.link.tls`, see deploy/secure/).
pub const SUPPORTED_PROTOCOLS: &[&str] = &["tcp", "udp", "tls", "unixsock-stream"];

/// The role of this process in the Zenoh network.
#[derive(clap::ValueEnum, Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Mode {
    /// Talks to other peers directly (and to routers); the default.
    #[default]
    Peer,
    /// Talks only through one router.
    Client,
    /// Routes for clients and other routers.
    Router,
}

impl Mode {
    /// The name zenoh's config uses for this mode.
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Peer => "peer",
            Mode::Client => "client",
            Mode::Router => "router",
        }
    }
}

/// The Zenoh flags shared by every binary (flatten with `#[command(flatten)]`).
///
/// Order of precedence: zenoh's defaults, then `--zenoh-config FILE`, then these flags.
#[derive(clap::Args, Clone, Debug, Default, PartialEq, Eq)]
pub struct ZenohArgs {
    /// Zenoh endpoint to connect to, e.g. `tcp/10.0.0.2:7447` (repeatable). Turns multicast
    /// scouting off.
    #[arg(long = "connect", value_name = "EP")]
    pub connect: Vec<String>,
    /// Zenoh endpoint to listen on, e.g. `tcp/0.0.0.0:7447` or `tcp/127.0.0.1:0` (repeatable).
    #[arg(long = "listen", value_name = "EP")]
    pub listen: Vec<String>,
    /// Zenoh session mode [default: peer, or the mode in --zenoh-config].
    #[arg(long, value_enum, value_name = "MODE")]
    pub mode: Option<Mode>,
    /// Disable multicast scouting (always off when --connect is given).
    #[arg(long)]
    pub no_multicast_scouting: bool,
    /// A zenoh JSON5 config file, loaded first; the flags above override it.
    #[arg(long = "zenoh-config", value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
}

/// Checks one endpoint string: it must parse as a zenoh endpoint, use a protocol of this build
/// and, for `tcp`/`udp`/`tls`, have a `host:port` address with a numeric port.
pub fn validate_endpoint(endpoint: &str) -> anyhow::Result<EndPoint> {
    let parsed = EndPoint::from_str(endpoint)
        .map_err(|e| anyhow!("invalid zenoh endpoint `{endpoint}`: {e} (expected e.g. tcp/127.0.0.1:7447)"))?;
    let protocol = parsed.protocol();
    let protocol = protocol.as_str();
    if !SUPPORTED_PROTOCOLS.contains(&protocol) {
        bail!(
            "invalid zenoh endpoint `{endpoint}`: protocol `{protocol}` is not built in (expected one of {})",
            SUPPORTED_PROTOCOLS.join(", ")
        );
    }
    if matches!(protocol, "tcp" | "udp" | "tls") {
        let address = parsed.address();
        let address = address.as_str();
        let port_ok =
            address.rsplit_once(':').is_some_and(|(host, port)| !host.is_empty() && port.parse::<u16>().is_ok());
        if !port_ok {
            bail!(
                "invalid zenoh endpoint `{endpoint}`: expected `{protocol}/HOST:PORT`, e.g. {protocol}/127.0.0.1:7447"
            );
        }
    }
    Ok(parsed)
}

fn endpoint_list(flag: &str, endpoints: &[String]) -> anyhow::Result<String> {
    for endpoint in endpoints {
        validate_endpoint(endpoint).with_context(|| format!("in --{flag}"))?;
    }
    Ok(json_string_array(endpoints))
}

/// JSON array of strings, escaped by hand so this crate needs no JSON dependency.
fn json_string_array(items: &[String]) -> String {
    let quoted: Vec<String> = items.iter().map(|s| format!("{s:?}")).collect();
    format!("[{}]", quoted.join(","))
}

/// The largest message a session reassembles: the largest frame `socialstar-proto` accepts
/// (64 MiB of payload and its header; a test in the root package ties the two), where zenoh's
/// default would take in 1 GiB from anyone before any size check of ours.
pub const MAX_MESSAGE_BYTES: usize = (64 << 20) + 1024;

fn insert(config: &mut Config, key: &str, value: &str) -> anyhow::Result<()> {
    config.insert_json5(key, value).map_err(|e| anyhow!("zenoh config: cannot set `{key}` to {value}: {e}"))
}

/// Builds the zenoh config: zenoh defaults, then `--zenoh-config`, then the flags.
///
/// Multicast scouting is disabled when `--connect` is given or with `--no-multicast-scouting`
/// (docs/cli.md): a service told where to connect must not also wander off to whatever answers on
/// the LAN. Bad endpoints are refused with an error that quotes them.
pub fn zenoh_config(args: &ZenohArgs) -> anyhow::Result<Config> {
    let mut config = match &args.zenoh_config {
        Some(path) => {
            Config::from_file(path).map_err(|e| anyhow!("cannot load zenoh config file {}: {e}", path.display()))?
        }
        None => Config::default(),
    };
    if let Some(mode) = args.mode {
        insert(&mut config, "mode", &format!("{:?}", mode.as_str()))?;
    }
    if !args.connect.is_empty() {
        insert(&mut config, "connect/endpoints", &endpoint_list("connect", &args.connect)?)?;
    }
    if !args.listen.is_empty() {
        insert(&mut config, "listen/endpoints", &endpoint_list("listen", &args.listen)?)?;
    }
    if !args.connect.is_empty() || args.no_multicast_scouting {
        insert(&mut config, "scouting/multicast/enabled", "false")?;
    }
    // A `--zenoh-config` file may lower the limit; nothing raises it past ours.
    let key = "transport/link/rx/max_message_size";
    let set: usize = config.get_json(key).ok().and_then(|v| v.parse().ok()).unwrap_or(usize::MAX);
    if set > MAX_MESSAGE_BYTES {
        insert(&mut config, key, &MAX_MESSAGE_BYTES.to_string())?;
    }
    Ok(config)
}

/// Builds the config with [`zenoh_config`] and opens the session.
pub async fn open_session(args: &ZenohArgs) -> anyhow::Result<Session> {
    let config = zenoh_config(args)?;
    let session = zenoh::open(config).await.map_err(|e| {
        anyhow!("cannot open the zenoh session (connect {:?}, listen {:?}): {e}", args.connect, args.listen)
    })?;
    tracing::info!(zid = %session.zid(), "zenoh session open");
    Ok(session)
}

/// The locators this session actually listens on, e.g. `tcp/127.0.0.1:41234` after asking for
/// `tcp/127.0.0.1:0` (the OS-chosen port is filled in). Listeners on `0.0.0.0`/`[::]` are
/// expanded to the machine's non-loopback addresses, as zenoh advertises them.
///
/// Uses `SessionInfo::locators`, which zenoh 1.x gates behind its `unstable` feature; it is the
/// only API that reports the chosen port.
pub async fn listening_endpoints(session: &Session) -> Vec<String> {
    session.info().locators().await.iter().map(ToString::to_string).collect()
}

/// Declares a publisher for data that must not be lost: reliable, and blocking (rather than
/// dropping) when the link is congested. Transitions, episodes and weights use this.
pub async fn reliable_publisher<'b, K>(session: &Session, key: K) -> anyhow::Result<Publisher<'b>>
where
    K: TryInto<KeyExpr<'b>>,
    <K as TryInto<KeyExpr<'b>>>::Error: Into<zenoh::Error>,
{
    session
        .declare_publisher(key)
        .congestion_control(CongestionControl::Block)
        .reliability(Reliability::Reliable)
        .await
        .map_err(|e| anyhow!("cannot declare publisher: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with_connect(ep: &str) -> ZenohArgs {
        ZenohArgs { connect: vec![ep.to_owned()], ..ZenohArgs::default() }
    }

    fn multicast_enabled(config: &Config) -> Option<String> {
        config.get_json("scouting/multicast/enabled").ok()
    }

    #[test]
    fn malformed_endpoints_are_named_in_the_error() {
        for bad in ["tcp127.0.0.1:7447", "tcp/127.0.0.1", "tcp/127.0.0.1:notaport", "quic/127.0.0.1:7447", "tls/router"]
        {
            let err = zenoh_config(&with_connect(bad)).expect_err(bad);
            let text = format!("{err:#}");
            assert!(text.contains(bad), "error for {bad} does not quote it: {text}");
            assert!(text.contains("--connect"), "error for {bad} does not name the flag: {text}");
        }
        let err = zenoh_config(&ZenohArgs { listen: vec!["nonsense".into()], ..ZenohArgs::default() })
            .expect_err("bad listen");
        assert!(format!("{err:#}").contains("nonsense"));
    }

    #[test]
    fn connect_disables_multicast_scouting() {
        let config = zenoh_config(&with_connect("tcp/127.0.0.1:7447")).unwrap();
        assert_eq!(multicast_enabled(&config).as_deref(), Some("false"));
        let endpoints = config.get_json("connect/endpoints").unwrap();
        assert!(endpoints.contains("tcp/127.0.0.1:7447"), "{endpoints}");
    }

    #[test]
    fn multicast_stays_default_without_connect_and_flag_turns_it_off() {
        let default = zenoh_config(&ZenohArgs::default()).unwrap();
        assert_ne!(multicast_enabled(&default).as_deref(), Some("false"));
        let off = zenoh_config(&ZenohArgs { no_multicast_scouting: true, ..ZenohArgs::default() }).unwrap();
        assert_eq!(multicast_enabled(&off).as_deref(), Some("false"));
    }

    #[test]
    fn mode_and_listen_are_applied() {
        let args = ZenohArgs {
            mode: Some(Mode::Client),
            listen: vec!["tcp/127.0.0.1:0".into(), "udp/127.0.0.1:0".into()],
            ..ZenohArgs::default()
        };
        let config = zenoh_config(&args).unwrap();
        assert_eq!(config.get_json("mode").unwrap(), "\"client\"");
        let listen = config.get_json("listen/endpoints").unwrap();
        assert!(listen.contains("tcp/127.0.0.1:0") && listen.contains("udp/127.0.0.1:0"), "{listen}");
    }

    #[test]
    fn zenoh_config_file_is_loaded_then_overridden() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("zenoh.json5");
        std::fs::write(&path, "{ mode: \"router\", scouting: { multicast: { enabled: true } } }").unwrap();
        let args = ZenohArgs { zenoh_config: Some(path.clone()), ..ZenohArgs::default() };
        let config = zenoh_config(&args).unwrap();
        assert_eq!(config.get_json("mode").unwrap(), "\"router\"");
        assert_eq!(multicast_enabled(&config).as_deref(), Some("true"));

        let args = ZenohArgs { mode: Some(Mode::Peer), ..with_connect("tcp/127.0.0.1:7447") };
        let config = zenoh_config(&ZenohArgs { zenoh_config: Some(path), ..args }).unwrap();
        assert_eq!(config.get_json("mode").unwrap(), "\"peer\"");
        assert_eq!(multicast_enabled(&config).as_deref(), Some("false"));

        let missing = dir.path().join("missing.json5");
        let err = zenoh_config(&ZenohArgs { zenoh_config: Some(missing.clone()), ..ZenohArgs::default() })
            .expect_err("missing file");
        assert!(format!("{err:#}").contains(&missing.display().to_string()));
    }

    #[test]
    fn tls_endpoints_are_accepted() {
        for good in ["tls/router:7447", "tls/127.0.0.1:0", "tcp/[::1]:7447"] {
            validate_endpoint(good).unwrap_or_else(|e| panic!("{good}: {e:#}"));
        }
    }

    #[test]
    fn json_array_escapes_quotes() {
        assert_eq!(json_string_array(&["a\"b".into(), "c".into()]), r#"["a\"b","c"]"#);
    }
}
