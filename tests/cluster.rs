//! End-to-end test of the training cluster: router, replay, learner, evaluator and two workers
//! as separate `socialstar` processes on loopback (OS-chosen ports), checked through their
//! /metrics, the `query` command and a stream of malformed messages sent from the test.

use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};

mod common;
use common::{wait_for, write_config, Procs};
use socialstar_proto::{keys, JointState, Transition, TransitionBatch, TransitionItem, Weights, WeightsKind};

const RUN: &str = "itest";
/// The whole test must finish within this.
const OVERALL: Duration = Duration::from_secs(420);
/// One step's default bound.
const STEP: Duration = Duration::from_secs(90);

/// The end of a step that starts now: [`STEP`] from now, or the overall deadline.
fn step_end(deadline: Instant) -> Instant {
    (Instant::now() + STEP).min(deadline)
}

// ---------------------------------------------------------------------------------------------
// metrics

fn http_get(addr: SocketAddr) -> Result<String, String> {
    let mut s = TcpStream::connect_timeout(&addr, Duration::from_secs(5)).map_err(|e| format!("connect: {e}"))?;
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    s.write_all(format!("GET /metrics HTTP/1.0\r\nHost: {addr}\r\n\r\n").as_bytes()).map_err(|e| e.to_string())?;
    let mut buf = Vec::new();
    s.read_to_end(&mut buf).map_err(|e| format!("read: {e}"))?;
    let text = String::from_utf8(buf).map_err(|e| format!("not UTF-8: {e}"))?;
    let (head, body) = text.split_once("\r\n\r\n").ok_or("no header/body separator")?;
    let status = head.lines().next().unwrap_or("");
    if !status.contains(" 200") {
        return Err(format!("status line `{status}`"));
    }
    Ok(body.to_string())
}

#[derive(Debug, Clone)]
struct Sample {
    name: String,
    labels: BTreeMap<String, String>,
    value: f64,
}

fn valid_name(n: &str) -> bool {
    let mut cs = n.chars();
    matches!(cs.next(), Some(c) if c.is_ascii_alphabetic() || c == '_' || c == ':')
        && cs.all(|c| c.is_ascii_alphanumeric() || c == '_' || c == ':')
}

fn parse_labels(s: &str) -> Result<BTreeMap<String, String>, String> {
    let mut out = BTreeMap::new();
    let mut rest = s.trim();
    while !rest.is_empty() {
        let eq = rest.find('=').ok_or_else(|| format!("label without `=` in `{s}`"))?;
        let key = rest[..eq].trim();
        if !valid_name(key) {
            return Err(format!("bad label name `{key}`"));
        }
        let after = &rest[eq + 1..];
        if !after.starts_with('"') {
            return Err(format!("unquoted label value in `{s}`"));
        }
        let mut value = String::new();
        let mut end = None;
        let mut chars = after[1..].char_indices();
        while let Some((i, c)) = chars.next() {
            match c {
                '\\' => {
                    if let Some((_, e)) = chars.next() {
                        value.push(match e {
                            'n' => '\n',
                            other => other,
                        });
                    }
                }
                '"' => {
                    end = Some(i + 2);
                    break;
                }
                c => value.push(c),
            }
        }
        let end = end.ok_or_else(|| format!("unterminated label value in `{s}`"))?;
        out.insert(key.to_string(), value);
        rest = after[end..].trim_start();
        rest = rest.strip_prefix(',').unwrap_or(rest).trim_start();
    }
    Ok(out)
}

/// A tiny Prometheus text-format parser: `name{labels} value` or `name value` per sample line.
fn parse_prometheus(body: &str) -> Result<Vec<Sample>, String> {
    let mut out = Vec::new();
    for line in body.lines() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let (name, labels, value) = if let Some(open) = line.find('{') {
            let close = line.rfind('}').ok_or_else(|| format!("unclosed `{{` in `{line}`"))?;
            (&line[..open], parse_labels(&line[open + 1..close])?, line[close + 1..].trim())
        } else {
            let mut parts = line.split_whitespace();
            let name = parts.next().unwrap();
            let value = parts.next().ok_or_else(|| format!("no value in `{line}`"))?;
            if parts.next().is_some() {
                return Err(format!("trailing fields in `{line}`"));
            }
            (name, BTreeMap::new(), value)
        };
        if !valid_name(name) {
            return Err(format!("bad metric name `{name}` in `{line}`"));
        }
        if value.split_whitespace().count() != 1 {
            return Err(format!("expected one value in `{line}`"));
        }
        let value: f64 = value.parse().map_err(|e| format!("value `{value}` in `{line}`: {e}"))?;
        out.push(Sample { name: name.to_string(), labels, value });
    }
    Ok(out)
}

fn scrape(addr: SocketAddr) -> Result<Vec<Sample>, String> {
    let body = http_get(addr)?;
    parse_prometheus(&body).map_err(|e| format!("unparsable /metrics from {addr}: {e}"))
}

/// Sum of the samples named `name` whose labels include every pair of `labels`.
fn metric(samples: &[Sample], name: &str, labels: &[(&str, &str)]) -> f64 {
    samples
        .iter()
        .filter(|s| s.name == name && labels.iter().all(|(k, v)| s.labels.get(*k).map(String::as_str) == Some(*v)))
        .map(|s| s.value)
        .sum()
}

// ---------------------------------------------------------------------------------------------
// malformed messages

fn sample_batch() -> TransitionBatch {
    let state = JointState { robot: [1.0, 0.5, 0.0, 0.0, 0.3, 1.0], humans: vec![[1.0, 1.0, 0.0, 0.0, 0.6]; 3] };
    let t = Transition {
        state: state.clone(),
        action: 3,
        reward: -1.0,
        next_state: state,
        terminated: false,
        truncated: false,
        dt: 0.25,
    };
    TransitionBatch {
        worker: "w9".into(),
        policy_version: 0,
        epsilon: 1.0,
        items: (0..4).map(|step| TransitionItem { episode: 0, step, transition: t.clone() }).collect(),
    }
}

fn wrong_version(mut frame: Vec<u8>) -> Vec<u8> {
    frame[4..6].copy_from_slice(&99u16.to_le_bytes());
    frame
}

/// The malformed payloads sent on each key.
fn garbage_payloads() -> Vec<(String, Vec<Vec<u8>>)> {
    let batch = socialstar_proto::encode(&sample_batch());
    let weights =
        socialstar_proto::encode(&Weights::new(WeightsKind::Policy, 1_000_000, 1, 1, b"not safetensors".to_vec()));
    // Well-formed weights of the wrong kind for the key they are sent on.
    let target =
        socialstar_proto::encode(&Weights::new(WeightsKind::Target, 1_000_001, 1, 1, b"not safetensors".to_vec()));
    let junk = b"\x00\xffnot a frame at all \x13\x37".to_vec();
    let cut = |f: &Vec<u8>| f[..f.len() / 2].to_vec();
    vec![
        (keys::transitions(RUN, "w9"), vec![junk.clone(), cut(&batch), wrong_version(batch.clone()), Vec::new()]),
        (
            keys::weights_policy(RUN),
            vec![junk.clone(), cut(&weights), wrong_version(weights.clone()), cut(&batch), target.clone()],
        ),
        (keys::weights_average(RUN), vec![junk.clone(), cut(&weights), weights.clone(), target]),
        (keys::episodes(RUN, "w9"), vec![junk.clone(), cut(&batch), wrong_version(batch.clone())]),
    ]
}

// ---------------------------------------------------------------------------------------------

fn query(endpoint: &str, policy: &str) -> (bool, String, String) {
    common::query(endpoint, RUN, "60", &[], policy)
}

#[test]
fn cluster_trains_answers_and_survives_garbage() {
    let t0 = Instant::now();
    let deadline = t0 + OVERALL;
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("itest.toml");
    write_config(&cfg);
    let cfg = cfg.to_str().unwrap().to_string();
    let ckpt = tmp.path().join("ckpt");
    let ckpt = ckpt.to_str().unwrap().to_string();

    let mut cluster = Procs::default();

    // --- the router
    let args = ["router", "--listen", "tcp/127.0.0.1:0", "--metrics", "127.0.0.1:0"].map(String::from);
    let (_, router) = cluster.spawn_ready("router", &args, tmp.path(), step_end(deadline));
    let router_metrics = router.metrics.expect("the router serves /metrics");
    let endpoint = router.endpoint("tcp").expect("the router listens on loopback TCP");
    eprintln!("[cluster test] router at {endpoint}, metrics {router_metrics} ({:.1} s)", t0.elapsed().as_secs_f64());

    // --- the services
    let common = ["--connect", endpoint.as_str(), "--run", RUN, "--metrics", "127.0.0.1:0", "--config", cfg.as_str()];
    let with = |extra: &[&str]| -> Vec<String> { extra.iter().chain(common.iter()).map(|s| s.to_string()).collect() };
    let specs: Vec<(&str, Vec<String>)> = vec![
        ("replay", with(&["replay", "--id", "replay"])),
        ("learner", with(&["learner", "--id", "learner", "--checkpoint-dir", ckpt.as_str()])),
        ("evaluator", with(&["evaluator", "--id", "evaluator"])),
        ("w1", with(&["worker", "--id", "w1"])),
        ("w2", with(&["worker", "--id", "w2"])),
    ];
    let mut addrs: BTreeMap<String, SocketAddr> = BTreeMap::new();
    addrs.insert("router".into(), router_metrics);
    for (name, args) in &specs {
        let (_, ready) = cluster.spawn_ready(name, args, tmp.path(), step_end(deadline));
        addrs.insert(name.to_string(), ready.metrics.expect("--metrics was given"));
    }
    eprintln!("[cluster test] all services up ({:.1} s): {addrs:?}", t0.elapsed().as_secs_f64());
    let get = |name: &str| -> Option<Vec<Sample>> { scrape(addrs[name]).ok() };

    // --- 1. transitions flow: both workers publish, the replay inserts
    wait_for("1. replay inserts, both workers publish", STEP, deadline, || {
        let inserted = metric(&get("replay")?, "socialstar_replay_inserted_total", &[]);
        let p1 = metric(&get("w1")?, "socialstar_worker_transitions_published_total", &[]);
        let p2 = metric(&get("w2")?, "socialstar_worker_transitions_published_total", &[]);
        (inserted > 0.0 && p1 > 0.0 && p2 > 0.0).then_some(())
    });
    cluster.assert_alive("1");

    // --- 2. the learner publishes weights, the workers apply them
    wait_for("2a. learner weights version >= 2", Duration::from_secs(180), deadline, || {
        (metric(&get("learner")?, "socialstar_learner_weights_version", &[]) >= 2.0).then_some(())
    });
    wait_for("2b. every worker applied weights", STEP, deadline, || {
        let v1 = metric(&get("w1")?, "socialstar_worker_weights_version", &[]);
        let v2 = metric(&get("w2")?, "socialstar_worker_weights_version", &[]);
        (v1 >= 1.0 && v2 >= 1.0).then_some(())
    });
    cluster.assert_alive("2");
    for (name, metric_name) in [
        ("replay", "socialstar_replay_inserted_total"),
        ("learner", "socialstar_learner_updates_total"),
        ("learner", "socialstar_learner_weights_version"),
        ("w1", "socialstar_worker_transitions_published_total"),
        ("w2", "socialstar_worker_transitions_published_total"),
        ("w1", "socialstar_worker_weights_version"),
        ("w2", "socialstar_worker_weights_version"),
    ] {
        let v = get(name).map(|s| metric(&s, metric_name, &[]));
        eprintln!("[cluster test] after step 2: {name} {metric_name} = {v:?}");
    }

    // --- 3. the evaluator answers queries
    let reply = wait_for("3a. evaluator answers a good query", STEP, deadline, || {
        let (ok, out, err) = query(&endpoint, "astar-follow");
        if !ok {
            eprintln!("[cluster test] query not answered yet: {}", err.trim());
            return None;
        }
        Some(out)
    });
    let json: serde_json::Value =
        serde_json::from_str(reply.trim()).unwrap_or_else(|e| panic!("step 3a: reply is not JSON ({e}): {reply}"));
    let sr = json["success_rate"].as_f64().unwrap_or_else(|| panic!("step 3a: no success_rate in {json}"));
    assert!((0.0..=1.0).contains(&sr), "step 3a: success_rate {sr}");
    assert_eq!(json["per_episode"].as_array().map(Vec::len), Some(1), "step 3a: per_episode in {json}");
    // `socialstar query` can miss the evaluator's queryable right after opening its session
    // (it then fails at once with "no evaluator answered"), so that outcome is retried.
    let (ok, out, err) = wait_for("3b. evaluator refuses a bad query", STEP, deadline, || {
        let r = query(&endpoint, "teleport");
        (!r.2.contains("no evaluator answered")).then_some(r)
    });
    assert!(!ok, "step 3b: a query for policy `teleport` succeeded: {out}");
    assert!(
        format!("{out}{err}").contains("unknown policy"),
        "step 3b: the refusal does not say `unknown policy`: stdout {out} stderr {err}"
    );
    cluster.assert_alive("3");

    // --- 4. every /metrics body is valid Prometheus text
    for (name, addr) in &addrs {
        let body = http_get(*addr).unwrap_or_else(|e| panic!("step 4: {name} /metrics: {e}"));
        let samples = parse_prometheus(&body).unwrap_or_else(|e| panic!("step 4: {name} /metrics: {e}"));
        if name != "router" {
            assert!(!samples.is_empty(), "step 4: {name} /metrics has no samples");
        }
    }

    // --- 5. garbage is counted and dropped, nobody dies
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    let zargs = socialstar_runtime::ZenohArgs {
        connect: vec![endpoint.clone()],
        no_multicast_scouting: true,
        ..Default::default()
    };
    let session = rt.block_on(socialstar_runtime::open_session(&zargs)).expect("step 5: open a zenoh session");
    let rejected = |name: &str, kind: &str| -> Option<f64> {
        Some(metric(&get(name)?, "socialstar_rejected_messages_total", &[("kind", kind)]))
    };
    let base_replay = rejected("replay", "transitions").expect("step 5: replay /metrics");
    let base_w1 = rejected("w1", "weights").expect("step 5: w1 /metrics");
    let base_eval = rejected("evaluator", "weights").expect("step 5: evaluator /metrics");
    let wrong_kind = |name: &str| -> Option<f64> {
        Some(metric(
            &get(name)?,
            "socialstar_rejected_messages_total",
            &[("kind", "weights"), ("reason", "wrong_kind")],
        ))
    };
    let payloads = garbage_payloads();
    let send_garbage = || {
        rt.block_on(async {
            for (key, frames) in &payloads {
                for f in frames {
                    session.put(key.as_str(), f.clone()).await.expect("step 5: put");
                }
            }
            // A garbage sample query: whatever comes back (an error or nothing), the replay lives.
            if let Ok(replies) = session
                .get(keys::replay_sample(RUN))
                .payload(b"\x01garbage query".to_vec())
                .timeout(Duration::from_secs(2))
                .await
            {
                while let Ok(Ok(_)) = tokio::time::timeout(Duration::from_secs(3), replies.recv_async()).await {}
            }
        })
    };
    // Re-sent each poll: a put that raced the session's route declarations may be lost.
    wait_for(
        "5a. rejected transitions counted by replay, rejected weights by w1 and the evaluator",
        STEP,
        deadline,
        || {
            send_garbage();
            let r = rejected("replay", "transitions")?;
            let w = rejected("w1", "weights")?;
            let e = rejected("evaluator", "weights")?;
            // Weights of the wrong kind decode, and are still refused, by the worker and the evaluator.
            let kinds = wrong_kind("w1")? > 0.0 && wrong_kind("evaluator")? > 0.0;
            (r > base_replay && w > base_w1 && e > base_eval && kinds).then_some(())
        },
    );
    let w2 = rejected("w2", "weights").unwrap_or(0.0);
    eprintln!("[cluster test] w2 rejected weights: {w2}");
    // Give the services a moment of garbage-free running, bounded by a metric poll on each.
    wait_for("5b. every service still serves /metrics", Duration::from_secs(30), deadline, || {
        addrs.keys().all(|n| get(n).is_some()).then_some(())
    });
    cluster.assert_alive("5b");
    // Training continues after the garbage: the learner's version keeps rising.
    let v = metric(&get("learner").expect("learner /metrics"), "socialstar_learner_weights_version", &[]);
    wait_for("5c. learner still publishing after garbage", STEP, deadline, || {
        (metric(&get("learner")?, "socialstar_learner_weights_version", &[]) > v).then_some(())
    });
    cluster.assert_alive("5c");
    rt.block_on(async {
        let _ = session.close().await;
    });
    eprintln!("[cluster test] all checks passed in {:.1} s", t0.elapsed().as_secs_f64());
}
