//! The shared service runtime of socialstar: everything a service needs around its own logic.
//!
//! Every service (`router`, `replay`, `learner`, `worker`, `evaluator`) is a library function
//! `async fn run(config, session, metrics, shutdown)` plus a thin `main` in the CLI. This crate
//! is the glue that those `main`s and the in-process cluster (`socialstar train`) share:
//!
//! - [`ZenohArgs`] — the Zenoh flags (`[--connect EP]... [--listen EP]... [--mode M]`), one
//!   struct flattened into every service's flags, as zenoh's own examples do with their
//!   `CommonArgs` (the rest of the service flags, which name runs, live in the CLI).
//! - [`zenoh_config`] / [`open_session`] — flags → validated [`zenoh::Config`] → session.
//!   Multicast scouting is off whenever `--connect` is given.
//! - [`load_toml`] — defaults → TOML file (or the embedded default), errors that name the file
//!   and the key; [`check_range`] / [`check_period`] — the checks of the services' `validate()`.
//! - [`init_tracing`] — `tracing` to stderr, filtered by `RUST_LOG` (default `info,zenoh=warn`).
//! - [`serve_metrics`] / [`MetricsServer`] — Prometheus text on `GET /metrics`, `GET /healthz`
//!   (503 once the service's [`Heartbeat`] is stale: its main loop has not gone round).
//! - [`count_liveliness`] — a gauge of live liveliness tokens (the router's `workers_alive`).
//! - [`shutdown_signal`], [`ShutdownTrigger`] / [`ShutdownListener`] — one process can stop many
//!   services, and tests pass their own shutdown.
//!
//! Architecture invariant: only this crate and the services know about zenoh, tokio and HTTP;
//! `sim` and `agent` stay synchronous libraries. Key expressions are *not* built here: they come
//! from `socialstar-proto`.

mod config;
mod files;
mod health;
mod liveliness;
mod metrics;
mod net;
mod priority;
mod shutdown;
mod telemetry;

pub use config::{check_period, check_range, load_toml};
pub use files::try_lock_exclusive;
pub use health::Heartbeat;
pub use liveliness::count_liveliness;
pub use metrics::{register, rejected_messages, serve_metrics, MetricsServer, REJECTED_MESSAGES};
pub use net::{
    listening_endpoints, open_session, reliable_publisher, validate_endpoint, zenoh_config, Mode, ZenohArgs,
    MAX_MESSAGE_BYTES, SUPPORTED_PROTOCOLS,
};
pub use priority::lower_thread_priority;
pub use shutdown::{shutdown_channel, shutdown_signal, ShutdownListener, ShutdownTrigger};
pub use telemetry::{init_tracing, DEFAULT_LOG_FILTER};

/// Re-exported so services name the exact versions this crate was built against.
pub use prometheus;
/// Re-exported so services name the exact versions this crate was built against.
pub use zenoh;
