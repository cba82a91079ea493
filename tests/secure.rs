//! The `secure` deployment on loopback: the real binary with the material that
//! `deploy/secure/make-certs.sh` makes (mutual TLS, user/password authentication, the router's
//! access-control file `deploy/secure/acl.json5`), on OS-chosen ports.
//!
//! 0. The material: one folder per identity (router, replay, learner, evaluator, each worker
//!    identity `worker-<k>`, operator) holding only that identity's key, certificate, password
//!    and config (the router's also the password dictionary), each config naming only files of
//!    its own folder — what lets a container mount its own folder alone.
//! 1. The whole cluster trains through the secured router: transitions reach the replay, the
//!    learner's weights reach the worker, the router counts the worker, the evaluator answers
//!    `socialstar query` sent with the operator's credentials — the ACL allows what must flow.
//! 2. Nobody unauthenticated gets in: a session without a password, without a client
//!    certificate, with a wrong password, with a certificate of another CA, or over plain TCP
//!    fails to open, while the same session built with the right material opens.
//! 3. The ACL, walked over `proto::keys::FAMILIES` (every key family and who uses it how): on
//!    every family, each identity puts, subscribes, queries, answers, declares and watches
//!    tokens, and exactly the uses the table lists get through — so a key some service uses
//!    without an ACL rule fails here, and so does a rule that lets anyone else in (a worker
//!    identity publishing under another worker's id included).

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

mod common;
use common::{metric_sum as scrape, wait_for, write_config, Procs};
use socialstar_proto::keys::{Access, KeyFamily, Role, FAMILIES};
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
// material

/// The worker identities the test makes (`make-certs.sh --workers 2`).
const WORKERS: [&str; 2] = ["worker-1", "worker-2"];

fn make_certs(out: &Path) {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/deploy/secure/make-certs.sh");
    let o = Command::new("bash")
        .arg(script)
        .arg("--out")
        .arg(out)
        .args(["--workers", &WORKERS.len().to_string()])
        .output()
        .expect("run make-certs.sh (bash)");
    assert!(
        o.status.success(),
        "make-certs.sh failed: {}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    // Each identity's folder holds its own material only.
    let identities: Vec<&str> =
        ["router", "replay", "learner", "evaluator"].into_iter().chain(WORKERS).chain(["operator"]).collect();
    let names = |dir: &Path| -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(dir)
            .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    };
    let mut top: Vec<String> = identities.iter().map(|n| n.to_string()).chain(["compose.workers.yml".into()]).collect();
    top.sort();
    assert_eq!(names(out), top, "make-certs.sh's output: one folder per identity and compose.workers.yml");
    let passwords: Vec<(String, String)> = std::fs::read_to_string(out.join("router/credentials.txt"))
        .expect("router/credentials.txt")
        .lines()
        .filter_map(|l| l.split_once(':').map(|(u, p)| (u.to_owned(), p.to_owned())))
        .collect();
    assert_eq!(passwords.len(), identities.len() - 1, "a password for every identity but the router");
    for name in &identities {
        let dir = out.join(name);
        let mut want =
            vec!["ca.pem".to_owned(), format!("{name}-key.pem"), format!("{name}.json5"), format!("{name}.pem")];
        if *name == "router" {
            want.push("credentials.txt".into());
        }
        want.sort();
        assert_eq!(names(&dir), want, "{name}'s folder");
        let config = std::fs::read_to_string(dir.join(format!("{name}.json5"))).unwrap();
        // Every file the config names is in its own folder (a container mounts only that).
        let own = format!("{}/", dir.display());
        // (the quoted strings: every other piece between quotes; the comments hold none)
        for path in config.split('"').skip(1).step_by(2).filter(|t| t.starts_with('/')) {
            assert!(path.starts_with(&own), "{name}.json5 names {path}, outside {own}");
        }
        // Its password is in its own config and the router's dictionary, nowhere else.
        for (user, pw) in &passwords {
            let here = config.contains(pw.as_str());
            assert_eq!(here, user == name, "{name}.json5 and {user}'s password");
        }
    }
    let compose = std::fs::read_to_string(out.join("compose.workers.yml")).unwrap();
    for (k, w) in WORKERS.iter().enumerate() {
        assert!(compose.contains(&format!("worker-secure-{}:", k + 1)), "no compose service for {w}: {compose}");
        assert!(compose.contains(&format!("/{w}:/etc/socialstar/secure:ro")), "{w}'s service mounts its folder");
    }
    let ca_key = identities.iter().any(|n| names(&out.join(n)).iter().any(|f| f.starts_with("ca-key")));
    assert!(!ca_key, "the CA's private key was left in {}", out.display());
}

/// Where identity `name`'s zenoh config is.
fn config_of(dir: &Path, name: &str) -> PathBuf {
    dir.join(name).join(format!("{name}.json5"))
}

fn password(dir: &Path, user: &str) -> String {
    let creds = std::fs::read_to_string(dir.join("router/credentials.txt")).expect("credentials.txt");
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

// ---------------------------------------------------------------------------------------------
// the ACL walk

/// One identity of the secure material, with two sessions: `tx` sends (puts, queries, tokens)
/// and `rx` receives (subscribers, queryables, token watchers), so that no message reaches a
/// subscriber of the same session without passing the router.
struct Identity {
    name: &'static str,
    role: Role,
    tx: zenoh::Session,
    rx: zenoh::Session,
}

type Log = Arc<Mutex<Vec<String>>>;

fn lock(log: &Log) -> std::sync::MutexGuard<'_, Vec<String>> {
    log.lock().unwrap_or_else(|e| e.into_inner())
}

/// Whether `sender` may put (or declare a token) on `family` under the name `name`.
fn may_send(family: &KeyFamily, access: Access, sender: &Identity, name: &str) -> bool {
    family.allows(sender.role, access) && (!family.own_name || name == sender.name)
}

/// The name a family's key is probed under: a worker identity's own for the families whose
/// variable level is the publisher's id, else any.
fn probe_name(family: &KeyFamily) -> &'static str {
    if family.own_name {
        WORKERS[0]
    } else {
        "probe"
    }
}

/// Puts on one family's key from every identity and subscribes to it from every identity, a
/// round every 100 ms, until every allowed receiver has had every allowed sender's message and
/// 5 more rounds have passed; then checks that nothing else got through. Each round sends the
/// denied messages first, so by the time the later allowed ones have arrived the denied ones
/// would have too, had the router let them through.
async fn walk_puts(family: &KeyFamily, ids: &[Identity]) {
    let name = probe_name(family);
    let key = (family.key)(PROBE_RUN, name);
    let mut logs: Vec<Log> = Vec::new();
    let mut collectors = Vec::new();
    for id in ids {
        let log: Log = Arc::default();
        let may = family.allows(id.role, Access::Subscribe);
        match timeout(OPEN, id.rx.declare_subscriber(key.clone())).await {
            Ok(Ok(subscriber)) => {
                let log2 = log.clone();
                collectors.push(tokio::spawn(async move {
                    while let Ok(sample) = subscriber.recv_async().await {
                        lock(&log2).push(String::from_utf8_lossy(&sample.payload().to_bytes()).into_owned());
                    }
                }));
            }
            Ok(Err(e)) => assert!(!may, "{key}: {} could not subscribe: {e}", id.name),
            Err(_) => assert!(!may, "{key}: {} subscribing timed out", id.name),
        }
        logs.push(log);
    }
    let mut publishers = Vec::new();
    for id in ids {
        let publisher = timeout(OPEN, id.tx.declare_publisher(key.clone())).await;
        let publisher = publisher.unwrap_or_else(|_| panic!("{key}: {} declaring a publisher timed out", id.name));
        publishers.push(publisher.unwrap_or_else(|e| panic!("{key}: {} cannot declare a publisher: {e}", id.name)));
    }
    let allowed_sender = |i: usize| may_send(family, Access::Put, &ids[i], name);
    let allowed_receiver = |i: usize| family.allows(ids[i].role, Access::Subscribe);
    let order: Vec<usize> =
        (0..ids.len()).filter(|&i| !allowed_sender(i)).chain((0..ids.len()).filter(|&i| allowed_sender(i))).collect();
    let end = Instant::now() + STEP;
    let mut complete: Option<usize> = None;
    for round in 0.. {
        assert!(
            Instant::now() < end,
            "{key}: the allowed messages did not all arrive within {STEP:?}: {:?}",
            snapshot(ids, &logs)
        );
        for &i in &order {
            // A denied put may fail locally or be dropped by the router; either is fine.
            let sent = timeout(OPEN, publishers[i].put(format!("{}/{round}", ids[i].name))).await;
            if allowed_sender(i) {
                sent.unwrap_or_else(|_| panic!("{key}: a put from {} timed out", ids[i].name)).unwrap();
            }
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
        let all_in = (0..ids.len()).filter(|&r| allowed_receiver(r)).all(|r| {
            let log = lock(&logs[r]);
            (0..ids.len())
                .filter(|&s| allowed_sender(s))
                .all(|s| log.iter().any(|m| m.starts_with(&format!("{}/", ids[s].name))))
        });
        if all_in && complete.is_none() {
            complete = Some(round);
        }
        if complete.is_some_and(|c| round >= c + 5) {
            break;
        }
    }
    for c in collectors {
        c.abort();
    }
    for (r, log) in logs.iter().enumerate() {
        for m in lock(log).iter() {
            let sender = m.split('/').next().unwrap_or_default();
            let s = ids.iter().position(|id| id.name == sender).unwrap_or_else(|| panic!("{key}: stray message {m}"));
            assert!(
                allowed_sender(s) && allowed_receiver(r),
                "{key}: {}'s put reached {}; keys::FAMILIES allows only {:?} (under {name})",
                ids[s].name,
                ids[r].name,
                family.uses
            );
        }
    }
    let received: usize = logs.iter().map(|l| lock(l).len()).sum();
    eprintln!("[secure test] 3. {}: puts delivered as the table says ({received} received)", family.layout);
}

fn snapshot(ids: &[Identity], logs: &[Log]) -> Vec<(&'static str, usize)> {
    ids.iter().zip(logs).map(|(id, l)| (id.name, lock(l).len())).collect()
}

/// Declares a queryable on one family's key from every identity (each answers with its name)
/// and queries it from every identity, round after round, until every allowed querier has had
/// every allowed answerer's reply in one round; then checks that no other pair ever met.
async fn walk_queries(family: &KeyFamily, ids: &[Identity]) {
    let key = (family.key)(PROBE_RUN, probe_name(family));
    let mut answerers = Vec::new();
    for id in ids {
        let may = family.allows(id.role, Access::Answer);
        match timeout(OPEN, id.rx.declare_queryable(key.clone())).await {
            Ok(Ok(queryable)) => {
                let name = id.name;
                answerers.push(tokio::spawn(async move {
                    while let Ok(query) = queryable.recv_async().await {
                        let _ = timeout(OPEN, query.reply(query.key_expr().clone(), name)).await;
                    }
                }));
            }
            Ok(Err(e)) => assert!(!may, "{key}: {} could not declare a queryable: {e}", id.name),
            Err(_) => assert!(!may, "{key}: {} declaring a queryable timed out", id.name),
        }
    }
    let allowed_querier = |i: usize| family.allows(ids[i].role, Access::Query);
    let allowed_answerer = |name: &str| ids.iter().any(|id| id.name == name && family.allows(id.role, Access::Answer));
    let want: Vec<&str> = ids.iter().filter(|id| family.allows(id.role, Access::Answer)).map(|id| id.name).collect();
    let end = Instant::now() + STEP;
    let mut met: Vec<(usize, String)> = Vec::new();
    let mut rounds = 0;
    loop {
        assert!(Instant::now() < end, "{key}: the allowed queriers never had every allowed answer: {met:?}");
        rounds += 1;
        // Every identity asks at once: a denied query waits out its timeout.
        let asks: Vec<_> = ids
            .iter()
            .map(|id| {
                let (session, key) = (id.tx.clone(), key.clone());
                tokio::spawn(async move {
                    let mut got = Vec::new();
                    let get = session
                        .get(key)
                        .target(zenoh::query::QueryTarget::All)
                        .consolidation(zenoh::query::ConsolidationMode::None)
                        .timeout(Duration::from_secs(2));
                    if let Ok(Ok(replies)) = timeout(OPEN, get).await {
                        while let Ok(Ok(reply)) = timeout(OPEN, replies.recv_async()).await {
                            if let Ok(sample) = reply.result() {
                                got.push(String::from_utf8_lossy(&sample.payload().to_bytes()).into_owned());
                            }
                        }
                    }
                    got
                })
            })
            .collect();
        let mut answers = Vec::new();
        for ask in asks {
            answers.push(ask.await.expect("a query task"));
        }
        let done = answers
            .iter()
            .enumerate()
            .filter(|(q, _)| allowed_querier(*q))
            .all(|(_, got)| want.iter().all(|w| got.iter().any(|g| g == w)));
        met.extend(answers.into_iter().enumerate().flat_map(|(q, got)| got.into_iter().map(move |g| (q, g))));
        if done {
            break;
        }
    }
    for a in answerers {
        a.abort();
    }
    for (q, answerer) in &met {
        assert!(
            allowed_querier(*q) && allowed_answerer(answerer),
            "{key}: {}'s query was answered by {answerer}; keys::FAMILIES allows only {:?}",
            ids[*q].name,
            family.uses
        );
    }
    eprintln!("[secure test] 3. {}: queries answered as the table says ({rounds} rounds)", family.layout);
}

/// The liveliness tokens every identity declares on every `alive` family: under its own name,
/// and a worker identity also under a name not its own. Kept alive while held.
struct Tokens {
    /// key → (declaring identity, allowed)
    declared: BTreeMap<String, (&'static str, bool)>,
    _held: Vec<zenoh::liveliness::LivelinessToken>,
    /// what each identity's watcher saw appear (index as `ids`)
    seen: Vec<Log>,
    _watchers: Vec<zenoh::pubsub::Subscriber<()>>,
}

/// Starts the token walk: watchers on every identity, then every identity's tokens, the ones
/// the table denies first. [`check_tokens`] ends it, once the other walks have made every
/// sender's later traffic pass the router (a session's messages are handled in order, so by
/// then the router has decided on its denied declarations too).
async fn declare_tokens(families: &[&KeyFamily], ids: &[Identity]) -> Tokens {
    let all = format!("socialstar/{PROBE_RUN}/alive/**");
    let mut seen = Vec::new();
    let mut watchers = Vec::new();
    for id in ids {
        let log: Log = Arc::default();
        let log2 = log.clone();
        let watcher = id.rx.liveliness().declare_subscriber(all.clone()).history(true).callback(move |sample| {
            if sample.kind() == zenoh::sample::SampleKind::Put {
                lock(&log2).push(sample.key_expr().as_str().to_owned());
            }
        });
        let may = families.iter().any(|f| f.allows(id.role, Access::WatchTokens));
        match timeout(OPEN, watcher).await {
            Ok(Ok(w)) => watchers.push(w),
            Ok(Err(e)) => assert!(!may, "{}: cannot watch tokens: {e}", id.name),
            Err(_) => assert!(!may, "{}: watching tokens timed out", id.name),
        }
        seen.push(log);
    }
    let mut declared = BTreeMap::new();
    let mut held = Vec::new();
    for id in ids {
        let mut mine: Vec<(String, bool)> = Vec::new();
        for f in families {
            let names: Vec<String> = if f.own_name && id.role == Role::Worker {
                vec![id.name.to_owned(), format!("not-{}", id.name)]
            } else {
                vec![id.name.to_owned()]
            };
            for n in names {
                mine.push(((f.key)(PROBE_RUN, &n), may_send(f, Access::Token, id, &n)));
            }
        }
        mine.sort_by_key(|(_, allowed)| *allowed);
        for (key, allowed) in mine {
            match timeout(OPEN, id.tx.liveliness().declare_token(key.clone())).await {
                Ok(Ok(token)) => held.push(token),
                Ok(Err(e)) => assert!(!allowed, "{}: cannot declare {key}: {e}", id.name),
                Err(_) => assert!(!allowed, "{}: declaring {key} timed out", id.name),
            }
            declared.insert(key, (id.name, allowed));
        }
    }
    Tokens { declared, _held: held, seen, _watchers: watchers }
}

async fn check_tokens(families: &[&KeyFamily], ids: &[Identity], tokens: Tokens) {
    let family_of = |key: &str| {
        families.iter().find(|f| {
            f.layout.split('/').zip(key.split('/')).all(|(l, k)| l.starts_with('<') || l == k)
                && f.layout.split('/').count() == key.split('/').count()
        })
    };
    let watches = |r: usize, key: &str| family_of(key).is_some_and(|f| f.allows(ids[r].role, Access::WatchTokens));
    let end = Instant::now() + STEP;
    loop {
        let missing: Vec<(&str, &String)> = (0..ids.len())
            .flat_map(|r| {
                tokens.declared.iter().filter(move |(k, (_, ok))| *ok && watches(r, k)).map(move |(k, _)| (r, k))
            })
            .filter(|(r, k)| !lock(&tokens.seen[*r]).contains(k))
            .map(|(r, k)| (ids[r].name, k))
            .collect();
        if missing.is_empty() {
            break;
        }
        assert!(Instant::now() < end, "allowed tokens never seen by their watchers: {missing:?}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    for (r, seen) in tokens.seen.iter().enumerate() {
        for key in lock(seen).iter() {
            let (sender, allowed) = tokens.declared.get(key).copied().unwrap_or_else(|| panic!("stray token {key}"));
            assert!(
                allowed && watches(r, key),
                "{sender}'s token {key} was seen by {}; keys::FAMILIES allows {:?}",
                ids[r].name,
                family_of(key).map(|f| f.uses)
            );
        }
    }
    let seen: usize = tokens.seen.iter().map(|l| lock(l).len()).sum();
    eprintln!(
        "[secure test] 3. alive/*: {} tokens declared, {seen} sightings, all as the table says",
        tokens.declared.len()
    );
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
    let zcfg = |name: &str| s(&config_of(&sec, name));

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

    // `name` is the service's id and its identity: a worker's id must be its identity's name,
    // the only one its ACL rules let it publish under.
    let service = |cmd: &str, name: &str, extra: &[&str]| -> Vec<String> {
        let mut a: Vec<String> = vec![cmd.into(), "--id".into(), name.into(), "--run".into(), RUN.into()];
        a.extend(["--connect".into(), endpoint.clone(), "--metrics".into(), "127.0.0.1:0".into()]);
        a.extend(["--config".into(), s(&cfg), "--zenoh-config".into(), zcfg(name)]);
        a.extend(extra.iter().map(|e| e.to_string()));
        a
    };
    let ckpt = s(&tmp.path().join("ckpt"));
    let specs = [
        ("replay", service("replay", "replay", &[])),
        ("learner", service("learner", "learner", &["--checkpoint-dir", &ckpt])),
        ("evaluator", service("evaluator", "evaluator", &[])),
        ("worker", service("worker", WORKERS[0], &[])),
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
    let (ok, out, err) = query(&zcfg(WORKERS[0]), "5");
    // (It fails as "no evaluator answered" or with the querier's own timeout reply.)
    assert!(!ok && !out.contains("success_rate"), "step 1e: a worker's query was answered: {out} {err}");
    eprintln!("[secure test] 1e. a worker's query is not routed ({:.1} s)", t0.elapsed().as_secs_f64());

    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    rt.block_on(async {
        // --- 2. strangers cannot connect
        let ca = s(&sec.join("operator/ca.pem"));
        let cert = |dir: &Path, name: &str| {
            format!(
                "root_ca_certificate: \"{ca}\", enable_mtls: true, connect_certificate: \"{}\", connect_private_key: \"{}\"",
                s(&dir.join(name).join(format!("{name}.pem"))),
                s(&dir.join(name).join(format!("{name}-key.pem")))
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

        // --- 3. the ACL, walked over every key family and every identity
        let mut ids = Vec::new();
        let roles = [(Role::Worker, WORKERS[0]), (Role::Worker, WORKERS[1])]
            .into_iter()
            .chain([Role::Learner, Role::Replay, Role::Evaluator, Role::Operator].map(|r| (r, r.name())));
        for (role, name) in roles {
            let path = config_of(&sec, name);
            let (tx, rx) = (open_admitted(&path, &endpoint).await, open_admitted(&path, &endpoint).await);
            ids.push(Identity { name, role, tx, rx });
        }
        // Every role of the table has an identity here, but the router's own session (which
        // its ACL does not filter; step 1a saw it count the worker's token).
        for family in FAMILIES {
            for (role, _) in family.uses {
                assert!(
                    *role == Role::Router || ids.iter().any(|id| id.role == *role),
                    "{}: no identity of role {role:?} to probe",
                    family.layout
                );
            }
        }
        let alive: Vec<&KeyFamily> = FAMILIES.iter().filter(|f| f.uses.iter().any(|(_, a)| *a == Access::Token)).collect();
        let tokens = declare_tokens(&alive, &ids).await;
        for family in FAMILIES.iter().filter(|f| f.uses.iter().any(|(_, a)| *a == Access::Put)) {
            walk_puts(family, &ids).await;
        }
        for family in FAMILIES.iter().filter(|f| f.uses.iter().any(|(_, a)| *a == Access::Answer)) {
            walk_queries(family, &ids).await;
        }
        check_tokens(&alive, &ids, tokens).await;
        let walked = FAMILIES.iter().filter(|f| f.uses.iter().any(|(_, a)| matches!(a, Access::Put | Access::Answer | Access::Token)));
        assert_eq!(walked.count(), FAMILIES.len(), "a family with no sender was not walked");
        eprintln!(
            "[secure test] 3. the ACL matches keys::FAMILIES on all {} key families ({:.1} s)",
            FAMILIES.len(),
            t0.elapsed().as_secs_f64()
        );
        for id in ids {
            let _ = id.tx.close().await;
            let _ = id.rx.close().await;
        }
    });
    procs.assert_alive("3");
    eprintln!("[secure test] all checks passed in {:.1} s", t0.elapsed().as_secs_f64());
}
