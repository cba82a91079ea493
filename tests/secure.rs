//! The `secure` deployment on loopback: the real binary with the material that
//! `deploy/secure/make-certs.sh` makes (mutual TLS, user/password authentication, the router's
//! access-control file `deploy/secure/acl.json5`), on OS-chosen ports.
//!
//! 1. The whole cluster trains through the secured router: transitions reach the replay, the
//!    learner's weights reach the worker, the router counts the worker, the evaluator answers
//!    `socialstar query` sent with the operator's credentials — the ACL allows what must flow.
//! 2. Nobody unauthenticated gets in: a session without a password, without a client
//!    certificate, with a wrong password, with a certificate of another CA, or over plain TCP
//!    fails to open, while the same session built with the right material opens.
//! 3. The ACL is applied: weights published with the learner's credentials reach a subscriber,
//!    the same key published with a worker's credentials does not; transitions published with a
//!    worker's credentials reach the replay's subscriber, with the learner's they do not.

use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

mod common;
use common::{wait_for, write_config, Procs};
use socialstar_runtime::zenoh;
use socialstar_runtime::ZenohArgs;
use tokio::time::timeout;

const RUN: &str = "sectest";
/// A run no service of the cluster uses: the in-process ACL probes publish there.
const PROBE_RUN: &str = "aclprobe";
const OVERALL: Duration = Duration::from_secs(360);
const STEP: Duration = Duration::from_secs(120);
/// Bound on opening one in-process session (a refused one fails well within it).
const OPEN: Duration = Duration::from_secs(20);

// ---------------------------------------------------------------------------------------------
// processes

/// Sum of the samples of `name` in a Prometheus text body (any labels).
fn scrape(addr: SocketAddr, name: &str) -> Option<f64> {
    let mut s = TcpStream::connect_timeout(&addr, Duration::from_secs(5)).ok()?;
    s.set_read_timeout(Some(Duration::from_secs(10))).ok()?;
    s.write_all(format!("GET /metrics HTTP/1.0\r\nHost: {addr}\r\n\r\n").as_bytes()).ok()?;
    let mut body = String::new();
    s.read_to_string(&mut body).ok()?;
    let (head, body) = body.split_once("\r\n\r\n")?;
    if !head.lines().next()?.contains(" 200") {
        return None;
    }
    let mut total = None;
    for line in body.lines().filter(|l| !l.starts_with('#')) {
        let Some((series, value)) = line.rsplit_once(' ') else { continue };
        let base = series.split('{').next().unwrap_or(series);
        if base == name {
            *total.get_or_insert(0.0) += value.parse::<f64>().ok()?;
        }
    }
    total
}

// ---------------------------------------------------------------------------------------------
// material

fn make_certs(out: &Path) {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/deploy/secure/make-certs.sh");
    let o = Command::new("bash").arg(script).arg("--out").arg(out).output().expect("run make-certs.sh (bash)");
    assert!(
        o.status.success(),
        "make-certs.sh failed: {}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    for f in ["ca.pem", "router.json5", "credentials.txt", "worker.json5", "learner.json5", "operator.json5"] {
        assert!(out.join(f).is_file(), "make-certs.sh did not write {f}");
    }
    let ca_key =
        std::fs::read_dir(out).unwrap().flatten().any(|e| e.file_name().to_string_lossy().starts_with("ca-key"));
    assert!(!ca_key, "the CA's private key was left in {}", out.display());
}

fn password(dir: &Path, user: &str) -> String {
    let creds = std::fs::read_to_string(dir.join("credentials.txt")).expect("credentials.txt");
    creds
        .lines()
        .find_map(|l| l.strip_prefix(&format!("{user}:")))
        .unwrap_or_else(|| panic!("no password for {user}"))
        .to_owned()
}

/// A client-mode zenoh config written from parts, for the sessions that must be refused.
fn client_config(dir: &Path, name: &str, tls: &str, auth: Option<(&str, &str)>) -> PathBuf {
    let auth =
        auth.map_or(String::new(), |(u, p)| format!("auth: {{ usrpwd: {{ user: \"{u}\", password: \"{p}\" }} }},"));
    let text = format!("{{ mode: \"client\", transport: {{ link: {{ tls: {{ {tls} }} }}, {auth} }} }}");
    let path = dir.join(format!("{name}.json5"));
    std::fs::write(&path, text).expect("write a client config");
    path
}

async fn open(config: &Path, endpoint: &str) -> Result<zenoh::Session, String> {
    let args =
        ZenohArgs { connect: vec![endpoint.to_owned()], zenoh_config: Some(config.to_owned()), ..Default::default() };
    let config = socialstar_runtime::zenoh_config(&args).map_err(|e| format!("{e:#}"))?;
    match timeout(OPEN, zenoh::open(config)).await {
        Ok(Ok(session)) => Ok(session),
        Ok(Err(e)) => Err(e.to_string()),
        Err(_) => Err(format!("no answer within {OPEN:?}")),
    }
}

/// [`open`] for a session that must get in: a client makes one connection attempt, which a
/// router busy with the cluster on two cores can occasionally drop, so it is tried 3 times.
async fn open_admitted(config: &Path, endpoint: &str) -> zenoh::Session {
    let mut errors = Vec::new();
    for _ in 0..3 {
        match open(config, endpoint).await {
            Ok(session) => return session,
            Err(e) => errors.push(e),
        }
    }
    panic!("{} could not connect: {errors:?}", config.display())
}

/// Publishes `allowed-<i>` from `allowed` and `denied-<i>` from `denied` on `key`, a round every
/// 100 ms, until `sub` has received 5 `allowed` rounds after the first; returns what it got.
/// Each round sends the denied message first, so by the time the later allowed ones arrive
/// the denied ones would have too, had the router let them through.
async fn probe(sub: &zenoh::Session, allowed: &zenoh::Session, denied: &zenoh::Session, key: &str) -> Vec<String> {
    let subscriber = timeout(OPEN, sub.declare_subscriber(key)).await.expect("declare_subscriber timed out").unwrap();
    let got: Arc<Mutex<Vec<String>>> = Arc::default();
    let got2 = got.clone();
    let collector = tokio::spawn(async move {
        while let Ok(sample) = subscriber.recv_async().await {
            let text = String::from_utf8_lossy(&sample.payload().to_bytes()).into_owned();
            got2.lock().unwrap_or_else(|e| e.into_inner()).push(text);
        }
    });
    let publisher_denied = denied.declare_publisher(key.to_owned()).await.expect("declare the denied publisher");
    let publisher_allowed = allowed.declare_publisher(key.to_owned()).await.expect("declare the allowed publisher");
    let end = Instant::now() + STEP;
    let mut first: Option<usize> = None;
    for round in 0.. {
        assert!(Instant::now() < end, "probe on {key}: the allowed publisher never got through");
        // A denied put may fail locally or be dropped by the router; either is fine.
        let _ = timeout(OPEN, publisher_denied.put(format!("denied-{round}"))).await;
        timeout(OPEN, publisher_allowed.put(format!("allowed-{round}"))).await.expect("put timed out").unwrap();
        tokio::time::sleep(Duration::from_millis(100)).await;
        let received =
            got.lock().unwrap_or_else(|e| e.into_inner()).iter().filter(|m| m.starts_with("allowed")).count();
        if received > 0 && first.is_none() {
            first = Some(round);
        }
        if first.is_some_and(|f| round >= f + 5) && received >= 5 {
            break;
        }
    }
    collector.abort();
    let got = got.lock().unwrap_or_else(|e| e.into_inner()).clone();
    got
}

// ---------------------------------------------------------------------------------------------

#[test]
fn secured_cluster_trains_refuses_strangers_and_enforces_the_acl() {
    let t0 = Instant::now();
    let deadline = t0 + OVERALL;
    let tmp = tempfile::tempdir().unwrap();
    let sec = tmp.path().join("secure");
    make_certs(&sec);
    let other_ca = tmp.path().join("other");
    make_certs(&other_ca);
    let cfg = tmp.path().join("secure-test.toml");
    write_config(&cfg);
    let s = |p: &Path| p.to_str().expect("UTF-8 temp path").to_owned();
    let zcfg = |name: &str| s(&sec.join(format!("{name}.json5")));

    // --- 1. the secured cluster trains
    let mut procs = Procs::default();
    let router_args: Vec<String> =
        ["router", "--run", RUN, "--listen", "tls/127.0.0.1:0", "--metrics", "127.0.0.1:0", "--zenoh-config"]
            .iter()
            .map(|a| a.to_string())
            .chain([zcfg("router")])
            .collect();
    let (_, router) = procs.spawn_ready("router", &router_args, tmp.path(), Instant::now() + STEP);
    let router_metrics = router.metrics.expect("the router serves /metrics");
    let endpoint = router.endpoint("tls").expect("the router listens on loopback TLS");
    eprintln!("[secure test] router at {endpoint} ({:.1} s)", t0.elapsed().as_secs_f64());

    let service = |cmd: &str, name: &str, extra: &[&str]| -> Vec<String> {
        let mut a: Vec<String> = vec![cmd.into(), "--id".into(), name.into(), "--run".into(), RUN.into()];
        a.extend(["--connect".into(), endpoint.clone(), "--metrics".into(), "127.0.0.1:0".into()]);
        a.extend(["--config".into(), s(&cfg), "--zenoh-config".into(), zcfg(cmd)]);
        a.extend(extra.iter().map(|e| e.to_string()));
        a
    };
    let ckpt = s(&tmp.path().join("ckpt"));
    let specs = [
        ("replay", service("replay", "replay", &[])),
        ("learner", service("learner", "learner", &["--checkpoint-dir", &ckpt])),
        ("evaluator", service("evaluator", "evaluator", &[])),
        ("worker", service("worker", "w1", &[])),
    ];
    let mut addrs: BTreeMap<&str, SocketAddr> = BTreeMap::new();
    for (name, args) in &specs {
        let (_, ready) = procs.spawn_ready(name, args, tmp.path(), Instant::now() + STEP);
        addrs.insert(name, ready.metrics.expect("--metrics was given"));
    }
    let get = |name: &str, metric: &str| scrape(addrs[name], metric);

    wait_for("1a. the router counts the worker", STEP, deadline, || {
        (scrape(router_metrics, "socialstar_workers_alive")? == 1.0).then_some(())
    });
    wait_for("1b. transitions reach the replay", STEP, deadline, || {
        (get("replay", "socialstar_replay_inserted_total")? > 0.0).then_some(())
    });
    wait_for("1c. the learner publishes and the worker applies its weights", STEP, deadline, || {
        let learner = get("learner", "socialstar_learner_weights_version")?;
        let worker = get("worker", "socialstar_worker_weights_version")?;
        (learner >= 2.0 && worker >= 1.0).then_some(())
    });
    procs.assert_alive("1c");
    let query = |zenoh_config: &str, timeout_s: &str| {
        common::query(&endpoint, RUN, timeout_s, &["--zenoh-config", zenoh_config], "astar-follow")
    };
    let (ok, out, err) = query(&zcfg("operator"), "60");
    assert!(ok, "step 1d: the operator's query failed: {out} {err}");
    let reply: serde_json::Value =
        serde_json::from_str(out.trim()).unwrap_or_else(|e| panic!("1d: not JSON ({e}): {out}"));
    assert!(reply["success_rate"].is_number(), "step 1d: no success_rate in {reply}");
    eprintln!("[secure test] 1d. the operator's query answered ({:.1} s)", t0.elapsed().as_secs_f64());
    // A worker's credentials may not ask the evaluator: the query reaches nobody (the
    // operator's just got through the same router, so a few seconds are plenty).
    let (ok, out, err) = query(&zcfg("worker"), "5");
    // (It fails as "no evaluator answered" or with the querier's own timeout reply.)
    assert!(!ok && !out.contains("success_rate"), "step 1e: a worker's query was answered: {out} {err}");
    eprintln!("[secure test] 1e. a worker's query is not routed ({:.1} s)", t0.elapsed().as_secs_f64());

    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    rt.block_on(async {
        // --- 2. strangers cannot connect
        let ca = s(&sec.join("ca.pem"));
        let cert = |dir: &Path, name: &str| {
            format!(
                "root_ca_certificate: \"{ca}\", enable_mtls: true, connect_certificate: \"{}\", connect_private_key: \"{}\"",
                s(&dir.join(format!("{name}.pem"))),
                s(&dir.join(format!("{name}-key.pem")))
            )
        };
        let pw = password(&sec, "operator");
        let cases = [
            ("no password", client_config(tmp.path(), "no-password", &cert(&sec, "operator"), None)),
            (
                "no client certificate",
                client_config(
                    tmp.path(),
                    "no-cert",
                    &format!("root_ca_certificate: \"{ca}\""),
                    Some(("operator", &pw)),
                ),
            ),
            (
                "a wrong password",
                client_config(
                    tmp.path(),
                    "wrong-password",
                    &cert(&sec, "operator"),
                    Some(("operator", "0123456789abcdef")),
                ),
            ),
            (
                "another CA's certificate",
                client_config(tmp.path(), "other-ca", &cert(&other_ca, "operator"), Some(("operator", &pw))),
            ),
        ];
        // The control: the same construction with the right material opens.
        let control = client_config(tmp.path(), "control", &cert(&sec, "operator"), Some(("operator", &pw)));
        open_admitted(&control, &endpoint).await.close().await.unwrap();
        for (what, config) in &cases {
            if let Ok(session) = open(config, &endpoint).await {
                let _ = session.close().await;
                panic!("step 2: a session with {what} connected to the secured router");
            }
        }
        let plain = tmp.path().join("plain.json5");
        std::fs::write(&plain, "{ mode: \"client\" }").unwrap();
        let tcp = endpoint.replacen("tls/", "tcp/", 1);
        assert!(open(&plain, &tcp).await.is_err(), "step 2: a plain TCP session connected to the TLS port");
        eprintln!(
            "[secure test] 2. {} unauthenticated sessions refused ({:.1} s)",
            cases.len() + 1,
            t0.elapsed().as_secs_f64()
        );

        // --- 3. the ACL: who may publish what
        let as_user = |name: &'static str| {
            let path = sec.join(format!("{name}.json5"));
            let endpoint = endpoint.clone();
            async move { open_admitted(&path, &endpoint).await }
        };
        // Four sessions: a session's own subscriber would get its puts without the router.
        let (worker, learner) = (as_user("worker").await, as_user("learner").await);
        let (replay, evaluator) = (as_user("replay").await, as_user("evaluator").await);

        // Each key: the allowed sender's messages arrive, the other's are dropped by the router.
        let steps = [
            ("3a", "weights", &evaluator, &learner, &worker, "weights/policy"),
            // The Polyak average had no rule, so the evaluator silently ran the online weights.
            ("3b", "average weights", &evaluator, &learner, &worker, "weights/average"),
            ("3c", "transitions", &replay, &worker, &learner, "transitions/w9"),
        ];
        for (step, what, receiver, allowed, denied, key) in steps {
            let got = probe(receiver, allowed, denied, &format!("socialstar/{PROBE_RUN}/{key}")).await;
            assert!(got.iter().any(|m| m.starts_with("allowed")), "step {step}: no {what} arrived: {got:?}");
            assert!(
                !got.iter().any(|m| m.starts_with("denied")),
                "step {step}: {what} from the wrong credentials were delivered: {got:?}"
            );
            eprintln!("[secure test] {step}. {what}: delivered from the allowed sender only ({} received)", got.len());
        }
        for session in [worker, learner, replay, evaluator] {
            let _ = session.close().await;
        }
    });
    procs.assert_alive("3");
    eprintln!("[secure test] all checks passed in {:.1} s", t0.elapsed().as_secs_f64());
}
