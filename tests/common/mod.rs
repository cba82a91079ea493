//! What the end-to-end tests share: the `socialstar` processes they start (stderr captured,
//! killed on drop, their logs' tails printed when a test fails), waiting on log lines and
//! conditions, and the test configuration (configs/default.toml with small overrides).

// Each test binary uses a different part of this module.
#![allow(dead_code)]

use std::ffi::OsStr;
use std::io::{BufRead, BufReader};
use std::net::SocketAddr;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{channel, Receiver, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

pub const POLL: Duration = Duration::from_millis(250);

/// Only what differs from configs/default.toml: learn from the start.
pub const OVERRIDES: &str = r#"
[agent.train]
warmup = 64
[agent.dqn]
batch_size = 32
[cluster.replay]
min_size = 64
[cluster.learner]
publish_every = 5
checkpoint_every = 0
poll_ms = 20
[cluster.worker]
publish_batch = 16
"#;

struct Proc {
    name: String,
    child: Child,
    log: Arc<Mutex<Vec<String>>>,
    lines: Receiver<String>,
}

/// The processes of one test. Kills every child on drop (also when the test panics), and then
/// prints their logs' tails.
#[derive(Default)]
pub struct Procs(Vec<Proc>);

impl Drop for Procs {
    fn drop(&mut self) {
        for p in &mut self.0 {
            let _ = p.child.kill();
        }
        for p in &mut self.0 {
            let _ = p.child.wait();
        }
        if std::thread::panicking() {
            for p in &self.0 {
                let log = p.log.lock().unwrap_or_else(|e| e.into_inner());
                eprintln!("----- last stderr lines of {} -----", p.name);
                for l in &log[log.len().saturating_sub(30)..] {
                    eprintln!("  {l}");
                }
            }
        }
    }
}

impl Procs {
    /// Starts `socialstar ARGS…` as `name`; returns its index.
    pub fn spawn<S: AsRef<OsStr>>(&mut self, name: &str, args: &[S]) -> usize {
        let mut child = Command::new(env!("CARGO_BIN_EXE_socialstar"))
            .args(args)
            .env("NO_COLOR", "1")
            .env("RUST_LOG", "info")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {name}: {e}"));
        let stderr = child.stderr.take().expect("piped stderr");
        let log = Arc::new(Mutex::new(Vec::new()));
        let (tx, rx) = channel();
        let log2 = log.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines() {
                let Ok(line) = line else { break };
                let line = strip_ansi(&line);
                log2.lock().unwrap_or_else(|e| e.into_inner()).push(line.clone());
                let _ = tx.send(line);
            }
        });
        self.0.push(Proc { name: name.to_owned(), child, log, lines: rx });
        self.0.len() - 1
    }

    /// Waits until `end` for a stderr line of process `i` from which `pick` extracts something.
    pub fn wait_line<T>(&mut self, i: usize, what: &str, end: Instant, pick: impl Fn(&str) -> Option<T>) -> T {
        let p = &mut self.0[i];
        loop {
            let left = end.saturating_duration_since(Instant::now());
            assert!(!left.is_zero(), "step `{}: {what}` timed out", p.name);
            match p.lines.recv_timeout(left.min(POLL)) {
                Ok(line) => {
                    if let Some(v) = pick(&line) {
                        return v;
                    }
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => {
                    panic!("step `{}: {what}`: stderr closed (exit status {:?})", p.name, p.child.try_wait())
                }
            }
        }
    }

    /// Panics naming every process that is no longer running.
    pub fn assert_alive(&mut self, step: &str) {
        for p in &mut self.0 {
            if let Ok(Some(status)) = p.child.try_wait() {
                panic!("step `{step}`: {} exited with {status}", p.name);
            }
        }
    }
}

/// The line without its ANSI escape sequences.
pub fn strip_ansi(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    let mut chars = s.chars();
    while let Some(c) = chars.next() {
        if c == '\u{1b}' {
            for d in chars.by_ref() {
                if d.is_ascii_alphabetic() {
                    break;
                }
            }
        } else {
            out.push(c);
        }
    }
    out
}

/// The address of a service's `serving Prometheus metrics on http://ADDR/metrics` line.
pub fn metrics_addr(line: &str) -> Option<SocketAddr> {
    const AT: &str = "serving Prometheus metrics on http://";
    let rest = &line[line.find(AT)? + AT.len()..];
    rest[..rest.find("/metrics")?].parse().ok()
}

/// The router's loopback endpoint of `scheme` (`tcp`, `tls`) from its `router up` line.
pub fn router_endpoint(line: &str, scheme: &str) -> Option<String> {
    if !line.contains("router up") {
        return None;
    }
    let prefix = format!("{scheme}/127.0.0.1:");
    let at = line.find(&prefix)? + prefix.len();
    let port: String = line[at..].chars().take_while(char::is_ascii_digit).collect();
    let port: u16 = port.parse().ok()?;
    (port != 0).then(|| format!("{prefix}{port}"))
}

/// Polls `f` every [`POLL`] until it returns `Some`, up to `limit` (and `deadline`).
pub fn wait_for<T>(step: &str, limit: Duration, deadline: Instant, mut f: impl FnMut() -> Option<T>) -> T {
    let start = Instant::now();
    let end = (start + limit).min(deadline);
    loop {
        if let Some(v) = f() {
            eprintln!("[test] {step}: ok after {:.1} s", start.elapsed().as_secs_f64());
            return v;
        }
        assert!(Instant::now() < end, "step `{step}` timed out after {:.1} s", start.elapsed().as_secs_f64());
        std::thread::sleep(POLL);
    }
}

/// Writes configs/default.toml with [`OVERRIDES`] merged into its tables to `path`.
pub fn write_config(path: &Path) {
    fn merge(base: &mut toml::Table, over: toml::Table) {
        for (k, v) in over {
            match (base.get_mut(&k), v) {
                (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
                (_, v) => {
                    base.insert(k, v);
                }
            }
        }
    }
    let mut base: toml::Table =
        toml::from_str(include_str!("../../configs/default.toml")).expect("default.toml parses");
    merge(&mut base, toml::from_str(OVERRIDES).expect("overrides parse"));
    std::fs::write(path, toml::to_string(&base).expect("config serialises")).expect("write the config");
}
