//! What the end-to-end tests share: the `socialstar` processes they start (stderr captured,
//! killed on drop, their logs' tails printed when a test fails), what each reports in its
//! `--ready-file`, waiting on conditions, eval queries, and the test configuration
//! (configs/default.toml with small overrides).

// Each test binary uses a different part of this module.
#![allow(dead_code, reason = "each test binary uses a different part of this module")]

use std::ffi::OsStr;
use std::io::{BufRead, BufReader};
use std::net::SocketAddr;
use std::path::Path;
use std::process::{Child, Command, Stdio};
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
        let log2 = log.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines() {
                let Ok(line) = line else { break };
                let line = strip_ansi(&line);
                log2.lock().unwrap_or_else(|e| e.into_inner()).push(line);
            }
        });
        self.0.push(Proc { name: name.to_owned(), child, log });
        self.0.len() - 1
    }

    /// Kills process `i` with SIGKILL (no shutdown, no flush: a crash) and waits for it.
    pub fn kill(&mut self, i: usize) {
        let p = &mut self.0[i];
        p.child.kill().unwrap_or_else(|e| panic!("cannot kill {}: {e}", p.name));
        let _ = p.child.wait();
        p.name = format!("{} (killed)", p.name);
    }

    /// Sends process `i` the signal `name` (`STOP`, `CONT`, …) with kill(1).
    pub fn signal(&mut self, i: usize, name: &str) {
        let pid = self.0[i].child.id().to_string();
        let ok = Command::new("kill").args(["-s", name, &pid]).status().is_ok_and(|s| s.success());
        assert!(ok, "kill -s {name} {} failed", self.0[i].name);
    }

    /// The resident memory of process `i` in KiB (Linux /proc), if it is running.
    pub fn rss_kib(&self, i: usize) -> Option<u64> {
        let status = std::fs::read_to_string(format!("/proc/{}/status", self.0[i].child.id())).ok()?;
        status
            .lines()
            .find_map(|l| l.strip_prefix("VmRSS:"))
            .and_then(|v| v.trim().trim_end_matches(" kB").trim().parse().ok())
    }

    /// Panics naming every process that is no longer running.
    pub fn assert_alive(&mut self, step: &str) {
        for p in self.0.iter_mut().filter(|p| !p.name.ends_with("(killed)")) {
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

/// What a service wrote to its `--ready-file`: the addresses it bound.
#[derive(Debug, Clone)]
pub struct Ready {
    /// Its Zenoh endpoints, with the ports it really got.
    pub zenoh: Vec<String>,
    /// Where it serves /metrics.
    pub metrics: Option<SocketAddr>,
}

impl Ready {
    /// The loopback endpoint of `scheme` (`tcp`, `tls`).
    pub fn endpoint(&self, scheme: &str) -> Option<String> {
        let prefix = format!("{scheme}/127.0.0.1:");
        self.zenoh.iter().find(|e| e.starts_with(&prefix)).cloned()
    }
}

impl Procs {
    /// Starts `socialstar ARGS… --ready-file DIR/NAME.ready.json` and waits until `end` for the
    /// file, which the service writes once it has bound its ports.
    pub fn spawn_ready(&mut self, name: &str, args: &[String], dir: &Path, end: Instant) -> (usize, Ready) {
        let file = dir.join(format!("{name}.ready.json"));
        // A restarted service's old file must not pass for its new one.
        let _ = std::fs::remove_file(&file);
        let mut args = args.to_vec();
        args.extend(["--ready-file".to_owned(), file.to_str().expect("a UTF-8 temp path").to_owned()]);
        let i = self.spawn(name, &args);
        loop {
            if let Ok(text) = std::fs::read_to_string(&file) {
                let v: serde_json::Value =
                    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{name}'s ready file ({e}): {text}"));
                let zenoh = v["zenoh"]
                    .as_array()
                    .map_or_else(Vec::new, |a| a.iter().filter_map(|e| e.as_str().map(str::to_owned)).collect());
                let metrics = v["metrics"].as_str().map(|a| a.parse().expect("a socket address"));
                return (i, Ready { zenoh, metrics });
            }
            self.assert_alive(&format!("{name}: ready file"));
            assert!(Instant::now() < end, "{name} wrote no ready file in time");
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

/// Sum of the samples of `name` (any labels) on `addr`'s /metrics; `None` while it does not
/// answer or has no such sample.
pub fn metric_sum(addr: SocketAddr, name: &str) -> Option<f64> {
    use std::io::{Read, Write};
    let mut s = std::net::TcpStream::connect_timeout(&addr, Duration::from_secs(5)).ok()?;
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
        if series.split('{').next() == Some(name) {
            *total.get_or_insert(0.0) += value.parse::<f64>().ok()?;
        }
    }
    total
}

/// `socialstar query --connect ENDPOINT --run RUN --timeout T [EXTRA…] eval` for one episode of
/// `policy` on paper_s1: (exit status ok, stdout, stderr).
pub fn query(endpoint: &str, run: &str, timeout_s: &str, extra: &[&str], policy: &str) -> (bool, String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_socialstar"))
        .args(["query", "--connect", endpoint, "--run", run, "--timeout", timeout_s])
        .args(extra)
        .args(["eval", "--scenario", "paper_s1", "--policy", policy, "--episodes", "1"])
        .env("NO_COLOR", "1")
        .output()
        .expect("run socialstar query");
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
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
    write_config_with(path, "");
}

/// [`write_config`] with `extra` (TOML) merged in after [`OVERRIDES`].
pub fn write_config_with(path: &Path, extra: &str) {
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
    merge(&mut base, toml::from_str(extra).expect("the extra overrides parse"));
    std::fs::write(path, toml::to_string(&base).expect("config serialises")).expect("write the config");
}
