//! A stress test of zenoh's TLS link (ignored by default; minutes of CPU): the `secure`
//! profile's router in-process, a worker and a learner that keep both directions of their TLS
//! links busy (the worker publishes transitions and receives the learner's weights, as the
//! cluster does), and strangers with a wrong password knocking all the while.
//!
//! zenoh-link-tls 1.10.2 reads and writes one `TlsStream` from two tasks at once through an
//! `UnsafeCell` (eclipse-zenoh/zenoh#2557). rustls does not support that: its reader takes the
//! connection's state out (`mem::replace`) while the writer reads it. With the unpatched crate
//! this test aborted within seconds (2 cores, 2026-12-12) on `memory allocation of
//! <pointer-sized> bytes failed` in rustls's `check_error` under zenoh's TX task, the abort that
//! tests/secure.rs used to see; a write that merely sees the placeholder state fails instead and
//! drops the link, which the loss check below would catch. With the patched crate
//! (vendor/zenoh-link-tls) it runs clean.
//!
//! `cargo test --release --locked --test tls_stress -- --ignored --nocapture`
//! (TLS_STRESS_SECS sets the duration, default 60).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use socialstar_runtime::zenoh;
use socialstar_runtime::ZenohArgs;
use tokio::time::timeout;

fn make_certs(out: &Path) {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/deploy/secure/make-certs.sh");
    let o = Command::new("bash").arg(script).arg("--out").arg(out).output().expect("run make-certs.sh");
    assert!(o.status.success(), "make-certs.sh failed: {}", String::from_utf8_lossy(&o.stderr));
}

async fn open(config: &Path, connect: Option<&str>, listen: Option<&str>) -> zenoh::Result<zenoh::Session> {
    let args = ZenohArgs {
        connect: connect.map(str::to_owned).into_iter().collect(),
        listen: listen.map(str::to_owned).into_iter().collect(),
        no_multicast_scouting: true,
        zenoh_config: Some(config.to_owned()),
        ..Default::default()
    };
    let config = socialstar_runtime::zenoh_config(&args).expect("zenoh config");
    zenoh::open(config).await
}

#[test]
#[ignore = "a stress test of minutes; run it by name"]
fn tls_links_survive_full_duplex_traffic_and_strangers() {
    let secs: u64 = std::env::var("TLS_STRESS_SECS").ok().and_then(|s| s.parse().ok()).unwrap_or(60);
    let tmp = tempfile::tempdir().unwrap();
    let sec = tmp.path().join("secure");
    make_certs(&sec);
    let cfg = |name: &str| -> PathBuf { sec.join(name).join(format!("{name}.json5")) };
    let stranger = tmp.path().join("stranger.json5");
    let ca = sec.join("operator/ca.pem");
    let tls = format!(
        "root_ca_certificate: {:?}, enable_mtls: true, connect_certificate: {:?}, connect_private_key: {:?}",
        ca,
        sec.join("operator/operator.pem"),
        sec.join("operator/operator-key.pem")
    );
    std::fs::write(
        &stranger,
        format!(
            "{{ mode: \"client\", transport: {{ link: {{ tls: {{ {tls} }} }}, \
             auth: {{ usrpwd: {{ user: \"operator\", password: \"0123456789abcdef\" }} }} }} }}"
        ),
    )
    .unwrap();

    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    rt.block_on(async {
        let router = open(&cfg("router"), None, Some("tls/127.0.0.1:0")).await.expect("router");
        let endpoint = socialstar_runtime::listening_endpoints(&router)
            .await
            .into_iter()
            .find(|e| e.starts_with("tls/127.0.0.1:"))
            .expect("a TLS endpoint");
        eprintln!("[tls stress] router at {endpoint}, {secs} s");
        let worker = open(&cfg("worker-1"), Some(&endpoint), None).await.expect("worker");
        let learner = open(&cfg("learner"), Some(&endpoint), None).await.expect("learner");
        let replay = open(&cfg("replay"), Some(&endpoint), None).await.expect("replay");

        let (to_worker, to_replay) = (Arc::new(AtomicU64::new(0)), Arc::new(AtomicU64::new(0)));
        let weights = "socialstar/stress/weights/policy";
        // (worker-1's identity may publish under its own id only)
        let transitions = "socialstar/stress/transitions/worker-1";
        let c = to_worker.clone();
        let _s1 = worker
            .declare_subscriber(weights)
            .callback(move |_| {
                c.fetch_add(1, Ordering::Relaxed);
            })
            .await
            .unwrap();
        let c = to_replay.clone();
        let _s2 = replay
            .declare_subscriber(transitions)
            .callback(move |_| {
                c.fetch_add(1, Ordering::Relaxed);
            })
            .await
            .unwrap();
        let end = Instant::now() + Duration::from_secs(secs);
        let pump = |session: zenoh::Session, key: &'static str, size: usize| async move {
            let publisher = socialstar_runtime::reliable_publisher(&session, key).await.unwrap();
            let payload = vec![0x5a_u8; size];
            let mut sent = 0u64;
            while Instant::now() < end {
                if timeout(Duration::from_secs(10), publisher.put(payload.clone())).await.is_err() {
                    panic!("a put on {key} blocked for 10 s: the link is stuck");
                }
                sent += 1;
                if sent % 64 == 0 {
                    tokio::task::yield_now().await;
                }
            }
            sent
        };
        let p1 = tokio::spawn(pump(worker.clone(), transitions, 3000));
        let p2 = tokio::spawn(pump(learner.clone(), weights, 20_000));
        let knock = tokio::spawn({
            let endpoint = endpoint.clone();
            async move {
                let mut refused = 0u64;
                while Instant::now() < end {
                    match timeout(Duration::from_secs(20), open(&stranger, Some(&endpoint), None)).await {
                        Ok(Ok(s)) => panic!("a stranger got in: {}", s.zid()),
                        _ => refused += 1,
                    }
                }
                refused
            }
        });
        let (sent1, sent2, refused) = (p1.await.unwrap(), p2.await.unwrap(), knock.await.unwrap());
        tokio::time::sleep(Duration::from_secs(1)).await;
        let (got_replay, got_worker) = (to_replay.load(Ordering::Relaxed), to_worker.load(Ordering::Relaxed));
        eprintln!(
            "[tls stress] transitions {sent1} sent / {got_replay} received, weights {sent2} sent / {got_worker} \
             received, {refused} strangers refused"
        );
        // Reliable + blocking: a sample lost means a link was dropped underneath.
        assert_eq!(got_replay, sent1, "transitions were lost: a TLS link was dropped");
        assert_eq!(got_worker, sent2, "weights were lost: a TLS link was dropped");
        for s in [worker, learner, replay, router] {
            let _ = s.close().await;
        }
    });
}
