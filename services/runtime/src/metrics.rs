//! Prometheus: metric helpers and the `/metrics` HTTP server.
//!
//! The server is plain hyper 1.x (`http1` + `hyper-util`'s graceful shutdown): two fixed
//! routes need no router framework.

use std::convert::Infallible;
use std::future::Future;
use std::net::SocketAddr;
use std::time::Duration;

use anyhow::{anyhow, Context as _};
use http_body_util::Full;
use hyper::body::{Bytes, Incoming};
use hyper::header::{HeaderValue, ALLOW, CONTENT_TYPE};
use hyper::server::conn::http1;
use hyper::service::service_fn;
use hyper::{Method, Request, Response, StatusCode};
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::server::graceful::GracefulShutdown;
use prometheus::core::Collector;
use prometheus::{Encoder as _, IntCounterVec, Opts, Registry, TextEncoder};
use tokio::net::TcpListener;
use tokio::task::JoinHandle;

use crate::Heartbeat;

/// Name of the counter of dropped messages (docs/prometheus.md).
pub const REJECTED_MESSAGES: &str = "socialstar_rejected_messages_total";

/// How long open connections get to finish once shutdown is asked for.
const DRAIN_TIMEOUT: Duration = Duration::from_secs(5);
/// A client that has not sent its request headers by then is dropped.
const HEADER_READ_TIMEOUT: Duration = Duration::from_secs(10);

/// Registers `collector` in `registry` and hands it back, with an error naming the metric
/// (e.g. when the same name is registered twice).
pub fn register<C: Collector + Clone + 'static>(registry: &Registry, collector: C) -> anyhow::Result<C> {
    let names: Vec<String> = collector.desc().iter().map(|d| d.fq_name.clone()).collect();
    registry.register(Box::new(collector.clone())).with_context(|| format!("cannot register metric {names:?}"))?;
    Ok(collector)
}

/// Creates and registers `socialstar_rejected_messages_total{kind,reason}` (docs/prometheus.md): messages
/// dropped because they did not decode, carried another version or failed their checksum.
///
/// `kind` **must be bounded**: the key's kind as `socialstar-proto` names it (`transitions`,
/// `weights`, …, its `kind_of`), never the raw key — keys come from the network, and a hostile
/// sender must not be able to create label values without bound. `reason` likewise comes from
/// a fixed set (the decode error's kind, not its message).
///
/// Register it once per registry; a second call on the same registry is an error. Services in
/// one process that share a registry share the returned counter (it is a cheap `Clone`).
pub fn rejected_messages(registry: &Registry) -> anyhow::Result<IntCounterVec> {
    let opts = Opts::new(REJECTED_MESSAGES, "Received messages dropped as invalid, by key kind and reason.");
    let counter = IntCounterVec::new(opts, &["kind", "reason"])?;
    register(registry, counter)
}

/// A running `/metrics` server.
#[derive(Debug)]
pub struct MetricsServer {
    local_addr: SocketAddr,
    task: JoinHandle<()>,
}

impl MetricsServer {
    /// Binds `addr` (port 0: the OS picks) and serves `registry` until `shutdown` completes:
    /// `GET /metrics` (Prometheus text format 0.0.4), `GET /healthz` (`ok`, or 503 once
    /// `health` has gone stale: the service's main loop has stopped going round), 404 otherwise.
    pub async fn start(
        addr: SocketAddr,
        registry: Registry,
        health: Option<Heartbeat>,
        shutdown: impl Future<Output = ()> + Send + 'static,
    ) -> anyhow::Result<Self> {
        let listener =
            TcpListener::bind(addr).await.with_context(|| format!("cannot bind the metrics server to {addr}"))?;
        let local_addr = listener.local_addr().context("metrics server has no local address")?;
        tracing::info!(addr = %local_addr, "serving Prometheus metrics on http://{local_addr}/metrics");
        let task = tokio::spawn(accept_loop(listener, registry, health, shutdown));
        Ok(MetricsServer { local_addr, task })
    }

    /// The address actually bound (with the OS-chosen port).
    pub fn local_addr(&self) -> SocketAddr {
        self.local_addr
    }

    /// Waits for the server to stop (after its shutdown future completed and connections
    /// drained, at most a few seconds).
    pub async fn join(self) -> anyhow::Result<()> {
        self.task.await.map_err(|e| anyhow!("metrics server task failed: {e}"))
    }

    /// The bound address and the server task.
    pub fn into_parts(self) -> (SocketAddr, JoinHandle<()>) {
        (self.local_addr, self.task)
    }
}

/// [`MetricsServer::start`] without a heartbeat, returning the actually bound address and the
/// server task.
pub async fn serve_metrics(
    addr: SocketAddr,
    registry: Registry,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> anyhow::Result<(SocketAddr, JoinHandle<()>)> {
    Ok(MetricsServer::start(addr, registry, None, shutdown).await?.into_parts())
}

async fn accept_loop(
    listener: TcpListener,
    registry: Registry,
    health: Option<Heartbeat>,
    shutdown: impl Future<Output = ()> + Send,
) {
    let graceful = GracefulShutdown::new();
    let mut http = http1::Builder::new();
    http.timer(TokioTimer::new()).header_read_timeout(HEADER_READ_TIMEOUT);
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok((stream, _peer)) => {
                    let (registry, health) = (registry.clone(), health.clone());
                    let service = service_fn(move |request| {
                        let response = respond(&request, &registry, health.as_ref());
                        async move { Ok::<_, Infallible>(response) }
                    });
                    let connection = graceful.watch(http.serve_connection(TokioIo::new(stream), service));
                    tokio::spawn(async move {
                        if let Err(e) = connection.await {
                            tracing::debug!(error = %e, "metrics connection ended with an error");
                        }
                    });
                }
                Err(e) => {
                    // Out of file descriptors and the like: back off instead of spinning.
                    tracing::warn!(error = %e, "metrics server cannot accept");
                    tokio::time::sleep(Duration::from_millis(100)).await;
                }
            },
            () = &mut shutdown => break,
        }
    }
    drop(listener);
    if tokio::time::timeout(DRAIN_TIMEOUT, graceful.shutdown()).await.is_err() {
        tracing::warn!("metrics connections still open after {DRAIN_TIMEOUT:?}; dropping them");
    }
    tracing::debug!("metrics server stopped");
}

fn respond(request: &Request<Incoming>, registry: &Registry, health: Option<&Heartbeat>) -> Response<Full<Bytes>> {
    match (request.method(), request.uri().path()) {
        (&Method::GET, "/metrics") => {
            let encoder = TextEncoder::new();
            let mut body = Vec::new();
            match encoder.encode(&registry.gather(), &mut body) {
                Ok(()) => text(StatusCode::OK, body, encoder.format_type()),
                Err(e) => {
                    tracing::warn!(error = %e, "cannot encode metrics");
                    text(StatusCode::INTERNAL_SERVER_ERROR, format!("cannot encode metrics: {e}\n"), "text/plain")
                }
            }
        }
        (&Method::GET, "/healthz") => match health {
            Some(beat) if !beat.is_alive() => {
                let stalled = format!("stalled: the main loop last went round {:.0} s ago\n", beat.age().as_secs_f64());
                text(StatusCode::SERVICE_UNAVAILABLE, stalled, "text/plain")
            }
            _ => text(StatusCode::OK, "ok\n", "text/plain"),
        },
        (_, "/metrics" | "/healthz") => {
            let mut response = text(StatusCode::METHOD_NOT_ALLOWED, "method not allowed\n", "text/plain");
            response.headers_mut().insert(ALLOW, HeaderValue::from_static("GET"));
            response
        }
        _ => text(StatusCode::NOT_FOUND, "not found; try /metrics or /healthz\n", "text/plain"),
    }
}

fn text(status: StatusCode, body: impl Into<Bytes>, content_type: &str) -> Response<Full<Bytes>> {
    let mut response = Response::new(Full::new(body.into()));
    *response.status_mut() = status;
    let content_type = HeaderValue::from_str(content_type).unwrap_or(HeaderValue::from_static("text/plain"));
    response.headers_mut().insert(CONTENT_TYPE, content_type);
    response
}

#[cfg(test)]
mod tests {
    use prometheus::IntCounter;

    use super::*;

    #[test]
    fn rejected_messages_has_the_spec_name_and_labels() {
        let registry = Registry::new();
        let rejected = rejected_messages(&registry).unwrap();
        rejected.with_label_values(&["weights", "bad_checksum"]).inc();
        let text = TextEncoder::new().encode_to_string(&registry.gather()).unwrap();
        assert!(
            text.contains(r#"socialstar_rejected_messages_total{kind="weights",reason="bad_checksum"} 1"#),
            "{text}"
        );
        let again = rejected_messages(&registry).unwrap_err();
        assert!(format!("{again:#}").contains(REJECTED_MESSAGES), "{again:#}");
    }

    /// GET `path` on `addr`: the status line and the body.
    async fn get(addr: SocketAddr, path: &str) -> (String, String) {
        let request = format!("GET {path} HTTP/1.0\r\nHost: x\r\n\r\n");
        let out = tokio::task::spawn_blocking(move || {
            use std::io::{Read, Write};
            let mut s = std::net::TcpStream::connect(addr).unwrap();
            s.write_all(request.as_bytes()).unwrap();
            let mut out = String::new();
            s.read_to_string(&mut out).unwrap();
            out
        })
        .await
        .unwrap();
        let (head, body) = out.split_once("\r\n\r\n").unwrap();
        (head.lines().next().unwrap().to_string(), body.to_string())
    }

    #[tokio::test]
    async fn healthz_fails_once_the_main_loop_stops_going_round() {
        let registry = Registry::new();
        let (live, stalled) = (Heartbeat::register(&registry).unwrap(), Heartbeat::stalled());
        let (_stop, listener) = crate::shutdown_channel();
        let any = "127.0.0.1:0".parse().unwrap();
        let ok = MetricsServer::start(any, registry.clone(), Some(live), listener.clone().wait_owned()).await.unwrap();
        let hung = MetricsServer::start(any, registry, Some(stalled), listener.wait_owned()).await.unwrap();
        assert_eq!(get(ok.local_addr(), "/healthz").await, ("HTTP/1.0 200 OK".into(), "ok\n".into()));
        let (status, body) = get(hung.local_addr(), "/healthz").await;
        assert!(status.contains("503") && body.starts_with("stalled"), "{status} {body}");
        // /metrics still answers (what the hung service last counted).
        let (status, body) = get(hung.local_addr(), "/metrics").await;
        assert!(status.contains("200") && body.contains("socialstar_heartbeat_timestamp_seconds"), "{status} {body}");
    }

    #[test]
    fn register_hands_back_a_shared_counter() {
        let registry = Registry::new();
        let c = register(&registry, IntCounter::new("socialstar_test_total", "test").unwrap()).unwrap();
        c.inc_by(2);
        let text = TextEncoder::new().encode_to_string(&registry.gather()).unwrap();
        assert!(text.contains("socialstar_test_total 2"), "{text}");
    }
}
