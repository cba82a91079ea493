//! In-process tests over loopback: two Zenoh sessions, and the `/metrics` server.
//!
//! Only `127.0.0.1` with OS-chosen ports, multicast scouting off, a timeout on every await.
//! zenoh needs tokio's multi-thread scheduler (it uses `block_in_place`).

use std::time::Duration;

use prometheus::{IntCounter, IntGauge, Registry};
use socialstar_runtime::{
    count_liveliness, listening_endpoints, open_session, register, rejected_messages, reliable_publisher,
    serve_metrics, shutdown_channel, ZenohArgs, MAX_MESSAGE_BYTES,
};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tokio::time::timeout;
use zenoh::sample::SampleKind;

const T: Duration = Duration::from_secs(10);

fn loopback_args(connect: Option<String>) -> ZenohArgs {
    ZenohArgs {
        connect: connect.into_iter().collect(),
        // Listen on loopback too, so gossip advertises only 127.0.0.1 locators.
        listen: vec!["tcp/127.0.0.1:0".into()],
        no_multicast_scouting: true,
        ..ZenohArgs::default()
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_sessions_exchange_reliable_messages_queries_and_liveliness() {
    let a = timeout(T, open_session(&loopback_args(None))).await.expect("open a timed out").unwrap();
    let endpoints = timeout(T, listening_endpoints(&a)).await.unwrap();
    let endpoint = endpoints
        .iter()
        .find(|e| e.starts_with("tcp/127.0.0.1:") && !e.ends_with(":0"))
        .unwrap_or_else(|| panic!("no OS-chosen loopback port in {endpoints:?}"))
        .clone();
    let b = timeout(T, open_session(&loopback_args(Some(endpoint)))).await.expect("open b timed out").unwrap();
    assert_ne!(a.zid(), b.zid());

    // Declared in this order on one link, so once b sees the subscriber it has seen the rest.
    let _token = timeout(T, a.liveliness().declare_token("socialstar/test/alive/worker/a")).await.unwrap().unwrap();
    let queryable = timeout(T, a.declare_queryable("socialstar/test/q")).await.unwrap().unwrap();
    let subscriber = timeout(T, a.declare_subscriber("socialstar/test/t")).await.unwrap().unwrap();

    let publisher = timeout(T, reliable_publisher(&b, "socialstar/test/t")).await.unwrap().unwrap();
    let matching = timeout(T, publisher.matching_listener()).await.unwrap().unwrap();
    if !timeout(T, publisher.matching_status()).await.unwrap().unwrap().matching() {
        loop {
            let status = timeout(T, matching.recv_async()).await.expect("subscriber never matched").unwrap();
            if status.matching() {
                break;
            }
        }
    }

    const N: u32 = 200;
    for i in 0..N {
        timeout(T, publisher.put(i.to_le_bytes().to_vec())).await.unwrap().unwrap();
    }
    for i in 0..N {
        let sample = timeout(T, subscriber.recv_async()).await.expect("message lost").unwrap();
        assert_eq!(sample.key_expr().as_str(), "socialstar/test/t");
        assert_eq!(sample.payload().to_bytes().as_ref(), i.to_le_bytes(), "message {i} out of order");
    }

    let answer = tokio::spawn(async move {
        let query = timeout(T, queryable.recv_async()).await.expect("no query arrived").unwrap();
        let request = query.payload().map(|p| p.to_bytes().to_vec()).unwrap_or_default();
        let mut reply = b"echo:".to_vec();
        reply.extend_from_slice(&request);
        timeout(T, query.reply(query.key_expr().clone(), reply)).await.unwrap().unwrap();
    });
    let replies = timeout(T, b.get("socialstar/test/q").payload(b"hi".to_vec())).await.unwrap().unwrap();
    let reply = timeout(T, replies.recv_async()).await.expect("no reply").unwrap();
    let sample = reply.result().expect("queryable answered with an error");
    assert_eq!(sample.payload().to_bytes().as_ref(), b"echo:hi");
    timeout(T, answer).await.unwrap().unwrap();

    let tokens = timeout(T, b.liveliness().get("socialstar/test/alive/**")).await.unwrap().unwrap();
    let token = timeout(T, tokens.recv_async()).await.expect("no liveliness token").unwrap();
    let token = token.result().expect("liveliness error");
    assert_eq!(token.key_expr().as_str(), "socialstar/test/alive/worker/a");
    assert_eq!(token.kind(), SampleKind::Put);

    timeout(T, b.close()).await.unwrap().unwrap();
    timeout(T, a.close()).await.unwrap().unwrap();
}

/// A minimal HTTP/1.1 client: one request, `Connection: close`, returns (status, headers, body).
async fn http_get(addr: std::net::SocketAddr, path: &str) -> (u16, String, String) {
    let mut stream = timeout(T, TcpStream::connect(addr)).await.expect("connect timed out").unwrap();
    let request = format!("GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n");
    timeout(T, stream.write_all(request.as_bytes())).await.unwrap().unwrap();
    let mut raw = Vec::new();
    timeout(T, stream.read_to_end(&mut raw)).await.expect("read timed out").unwrap();
    let raw = String::from_utf8(raw).unwrap();
    let (head, body) = raw.split_once("\r\n\r\n").expect("no header/body separator");
    let status = head.split(' ').nth(1).and_then(|s| s.parse().ok()).expect("no status code");
    (status, head.to_ascii_lowercase(), body.to_owned())
}

/// Parses Prometheus text exposition: every sample line is `name[{labels}] value`.
fn parse_samples(text: &str) -> Vec<(String, f64)> {
    text.lines()
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(|l| {
            let (series, value) = l.rsplit_once(' ').unwrap_or_else(|| panic!("bad sample line {l:?}"));
            (series.to_owned(), value.parse().unwrap_or_else(|_| panic!("bad value in {l:?}")))
        })
        .collect()
}

#[tokio::test]
async fn metrics_server_serves_counters_health_and_stops_on_shutdown() {
    let registry = Registry::new();
    let steps =
        register(&registry, IntCounter::new("socialstar_worker_env_steps_total", "Env steps.").unwrap()).unwrap();
    let rejected = rejected_messages(&registry).unwrap();
    steps.inc_by(41);
    steps.inc();
    rejected.with_label_values(&["transitions", "bad_magic"]).inc_by(3);

    let (trigger, listener) = shutdown_channel();
    let (addr, task) = timeout(T, serve_metrics("127.0.0.1:0".parse().unwrap(), registry, listener.wait_owned()))
        .await
        .unwrap()
        .unwrap();
    assert!(addr.ip().is_loopback() && addr.port() != 0, "{addr}");

    let (status, head, body) = http_get(addr, "/metrics").await;
    assert_eq!(status, 200, "{head}");
    assert!(head.contains("content-type: text/plain; version=0.0.4"), "{head}");
    let samples = parse_samples(&body);
    assert!(samples.contains(&("socialstar_worker_env_steps_total".into(), 42.0)), "{body}");
    assert!(
        samples.contains(&(r#"socialstar_rejected_messages_total{kind="transitions",reason="bad_magic"}"#.into(), 3.0)),
        "{body}"
    );
    assert!(body.contains("# TYPE socialstar_worker_env_steps_total counter"), "{body}");

    let (status, _, body) = http_get(addr, "/healthz").await;
    assert_eq!((status, body.as_str()), (200, "ok\n"));
    let (status, _, _) = http_get(addr, "/nope").await;
    assert_eq!(status, 404);

    trigger.trigger();
    timeout(T, task).await.expect("server did not stop on shutdown").unwrap();
    let refused = timeout(T, TcpStream::connect(addr)).await.expect("connect timed out");
    assert!(refused.is_err(), "server still accepting after shutdown");
}

/// Polls `gauge` until it reads `want` (a timeout, not a sleep, bounds the wait).
async fn gauge_reaches(gauge: &IntGauge, want: i64, what: &str) {
    let polled = timeout(T, async {
        while gauge.get() != want {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    })
    .await;
    assert!(polled.is_ok(), "{what}: the gauge stayed at {} (expected {want})", gauge.get());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn liveliness_count_follows_tokens_of_one_service() {
    let a = timeout(T, open_session(&loopback_args(None))).await.expect("open a timed out").unwrap();
    let endpoints = timeout(T, listening_endpoints(&a)).await.unwrap();
    let endpoint = endpoints.iter().find(|e| e.starts_with("tcp/127.0.0.1:") && !e.ends_with(":0")).unwrap().clone();
    let gauge = IntGauge::new("socialstar_workers_alive", "Live workers.").unwrap();

    // A token that exists before the count starts is counted (history).
    let early = timeout(T, a.liveliness().declare_token("socialstar/test/alive/worker/early")).await.unwrap().unwrap();
    let _counting = timeout(T, count_liveliness(&a, "socialstar/test/alive/worker/*".into(), gauge.clone()))
        .await
        .unwrap()
        .unwrap();
    gauge_reaches(&gauge, 1, "the token declared before").await;

    let b = timeout(T, open_session(&loopback_args(Some(endpoint)))).await.expect("open b timed out").unwrap();
    let w1 = timeout(T, b.liveliness().declare_token("socialstar/test/alive/worker/w1")).await.unwrap().unwrap();
    let _w2 = timeout(T, b.liveliness().declare_token("socialstar/test/alive/worker/w2")).await.unwrap().unwrap();
    let _other = timeout(T, b.liveliness().declare_token("socialstar/test/alive/learner/l")).await.unwrap().unwrap();
    gauge_reaches(&gauge, 3, "two remote workers joined (the learner does not count)").await;

    timeout(T, w1.undeclare()).await.unwrap().unwrap();
    gauge_reaches(&gauge, 2, "w1 left").await;
    timeout(T, early.undeclare()).await.unwrap().unwrap();
    gauge_reaches(&gauge, 1, "the early one left").await;
    // A session that goes away takes its tokens with it.
    timeout(T, b.close()).await.unwrap().unwrap();
    gauge_reaches(&gauge, 0, "b's session closed").await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_message_over_the_size_limit_is_dropped_before_it_is_reassembled() {
    let a = timeout(T, open_session(&loopback_args(None))).await.unwrap().unwrap();
    let endpoint = timeout(T, listening_endpoints(&a))
        .await
        .unwrap()
        .into_iter()
        .find(|e| e.starts_with("tcp/127.0.0.1:") && !e.ends_with(":0"))
        .expect("a loopback port");
    let b = timeout(T, open_session(&loopback_args(Some(endpoint)))).await.unwrap().unwrap();
    let subscriber = timeout(T, a.declare_subscriber("socialstar/test/big")).await.unwrap().unwrap();
    let publisher = timeout(T, reliable_publisher(&b, "socialstar/test/big")).await.unwrap().unwrap();
    while !timeout(T, publisher.matching_status()).await.unwrap().unwrap().matching() {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    // Zenoh's default limit, 1 GiB, would let this one through.
    timeout(T, publisher.put(vec![1u8; MAX_MESSAGE_BYTES + (1 << 20)])).await.unwrap().unwrap();
    timeout(T, publisher.put(vec![2u8; 1 << 20])).await.unwrap().unwrap();
    let first = timeout(T, subscriber.recv_async()).await.expect("the small message never came").unwrap();
    assert_eq!(first.payload().len(), 1 << 20, "the oversized message was delivered");
}
