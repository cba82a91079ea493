//! socialstar-evaluator: the evaluation service of the cluster.
//!
//! It answers `…/eval` queries — JSON in (a shipped scenario's name or a whole scenario file,
//! a policy, episodes, seed, optionally a checkpoint or a weights version), metrics.json out, or
//! `{"error": "..."}` naming what was wrong — within limits that keep a query from exhausting it.
//! It takes every shipped scenario and every policy the command line takes (the baselines, and
//! a learned policy with its shipped model or a checkpoint), so any row of `socialstar report`
//! can be asked remotely with the same seeds and gets the same figures.
//! It keeps the last few policy weights broadcast by the learner, so a query can name a version,
//! and the newest Polyak average the learner sends with each checkpoint (`…/weights/average`):
//! what a checkpoint holds, so a query without a version or checkpoint runs it, and so does the
//! periodic evaluation (Prometheus and an evaluation log). Without an average (the learner does
//! not average) both take the newest online weights.
//! Broadcast weights are those of the policy the cluster trains (`trained_policy`, by default
//! the policy of the configured network layout): only that policy is ever run with them; any
//! other learned policy uses its own model.

use anyhow::Result;
use prometheus::{GaugeVec, IntCounterVec, Opts, Registry};
use serde::{Deserialize, Serialize};
use socialstar_agent::checkpoint;
use socialstar_agent::registry;
use socialstar_agent::train::AgentConfig;
use socialstar_proto::{self as proto, keys, EvalLimits, EvalReply, EvalRequest, Weights, WeightsKind};
use socialstar_runtime::{check_period, check_range, Heartbeat, ShutdownListener};
use socialstar_sim::env::{Env, EnvConfig};
use socialstar_sim::eval::{evaluate, Metrics};
use socialstar_sim::policy::Policy;
use socialstar_sim::scenario::{Scenario, ScenarioLimits, SHIPPED};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use zenoh::Session;

/// `[cluster.evaluator]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvaluatorSettings {
    /// Seconds between evaluations of the newest weights, the average if any (0 = off).
    pub periodic_every_s: f64,
    /// Scenario of the periodic evaluation.
    pub periodic_scenario: String,
    /// Episodes of the periodic evaluation (seeds from 1 000 000, apart from the test seeds).
    pub periodic_episodes: usize,
    /// Append periodic results to this CSV file.
    pub log_path: Option<PathBuf>,
    /// Policy weight versions kept for queries that name one.
    pub keep_versions: usize,
    /// The learned policy whose weights the learner broadcasts (default: the policy of
    /// `agent.network.layout`, as the learner names its checkpoints): queries for it without a
    /// checkpoint use the newest weights received; other learned policies are never run with
    /// those weights (they would not fit, or would mean another policy).
    pub trained_policy: Option<String>,
    pub limits: EvalLimits,
}

impl EvaluatorSettings {
    /// Checks every key; messages name it.
    pub fn validate(&self) -> std::result::Result<(), String> {
        check_period("periodic_every_s", self.periodic_every_s)?;
        check_range("limits.max_episodes", self.limits.max_episodes, 1..=1_000_000)?;
        check_range("limits.max_concurrent", self.limits.max_concurrent, 1..=64)?;
        check_range("limits.max_seconds", self.limits.max_seconds, 1..=86_400)?;
        check_range("periodic_episodes", self.periodic_episodes, 1..=self.limits.max_episodes)?;
        check_range("keep_versions", self.keep_versions, 1..=1024)?;
        if self.periodic_scenario.trim().is_empty() {
            return Err("`periodic_scenario` is empty".into());
        }
        Ok(())
    }
}

impl Default for EvaluatorSettings {
    fn default() -> Self {
        Self {
            periodic_every_s: 0.0,
            periodic_scenario: "circle_crossing".into(),
            periodic_episodes: 20,
            log_path: None,
            keep_versions: 8,
            trained_policy: None,
            limits: EvalLimits::default(),
        }
    }
}

/// Everything the evaluator runs with.
#[derive(Debug, Clone)]
pub struct EvaluatorConfig {
    pub run: String,
    /// This evaluator's name in its liveliness token.
    pub id: String,
    pub env: EnvConfig,
    pub agent: AgentConfig,
    /// IARL's network, for `trained_policy = "iarl"` (the weights a PPO learner broadcasts).
    pub iarl_network: socialstar_agent::iarl::IarlNetConfig,
    pub settings: EvaluatorSettings,
    /// The learner's checkpoint folder: a query's `checkpoint` names a checkpoint in it (or in
    /// its `kept/`), never a path.
    pub checkpoint_dir: PathBuf,
}

impl EvaluatorConfig {
    /// The policy the broadcast weights belong to.
    pub fn trained_policy(&self) -> &str {
        self.settings.trained_policy.as_deref().unwrap_or(self.agent.network.layout.policy_name())
    }
}

/// The evaluator's metrics (docs/prometheus.md).
#[derive(Clone)]
pub struct EvaluatorMetrics {
    pub requests: IntCounterVec,
    pub success_rate: GaugeVec,
    pub rejected: IntCounterVec,
    /// Beaten by the main loop (its /healthz).
    pub heartbeat: Heartbeat,
}

impl EvaluatorMetrics {
    pub fn register(registry: &Registry) -> Result<Self> {
        let m = Self {
            requests: IntCounterVec::new(
                Opts::new("socialstar_evaluator_requests_total", "Eval queries by status"),
                &["status"],
            )?,
            success_rate: GaugeVec::new(
                Opts::new("socialstar_evaluator_success_rate", "Success rate of the latest evaluation"),
                &["scenario", "policy"],
            )?,
            rejected: socialstar_runtime::rejected_messages(registry)?,
            heartbeat: Heartbeat::register(registry)?,
        };
        registry.register(Box::new(m.requests.clone()))?;
        registry.register(Box::new(m.success_rate.clone()))?;
        Ok(m)
    }
}

/// Weights received from the learner, all of its newest run epoch: the last few online
/// versions (what the workers act with, named by `weights_version`), and the newest Polyak
/// average with the policy version it was taken at (what the checkpoints hold; only when the
/// learner averages).
#[derive(Debug, Default)]
pub struct Received {
    /// The learner's run epoch these are of (`Weights::epoch`).
    pub epoch: u64,
    pub online: BTreeMap<u64, Arc<Vec<u8>>>,
    pub average: Option<(u64, Arc<Vec<u8>>)>,
}

impl Received {
    /// The weights a query without a version or checkpoint runs: the average if one came
    /// (`WeightsKind::Average`), else the newest online version (`WeightsKind::Policy`).
    pub fn newest(&self) -> Option<(WeightsKind, u64, Arc<Vec<u8>>)> {
        match &self.average {
            Some((v, bytes)) => Some((WeightsKind::Average, *v, bytes.clone())),
            None => self.online.iter().next_back().map(|(v, bytes)| (WeightsKind::Policy, *v, bytes.clone())),
        }
    }

    /// Stores received weights of `kind` (the kind the key carries); the online versions keep
    /// the newest `keep`. A newer epoch (a restarted learner) replaces everything held, whatever
    /// its versions. `Err` with the rejection reason: weights of another kind, or of an older
    /// epoch than those held (a learner that has been replaced).
    fn store(&mut self, kind: WeightsKind, w: Weights, keep: usize) -> Result<(), &'static str> {
        if kind != w.kind || kind == WeightsKind::Target {
            return Err("wrong_kind");
        }
        if w.epoch < self.epoch {
            return Err("stale_epoch");
        }
        if w.epoch > self.epoch {
            *self = Self { epoch: w.epoch, ..Self::default() };
        }
        match (kind, w.kind) {
            (WeightsKind::Policy, WeightsKind::Policy) => {
                self.online.insert(w.version, Arc::new(w.safetensors));
                while self.online.len() > keep {
                    self.online.pop_first();
                }
            }
            (WeightsKind::Average, WeightsKind::Average) => {
                if self.average.as_ref().is_none_or(|(v, _)| w.version >= *v) {
                    self.average = Some((w.version, Arc::new(w.safetensors)));
                }
            }
            _ => return Err("wrong_kind"),
        }
        Ok(())
    }
}

type Versions = Arc<Mutex<Received>>;

/// The checkpoint a query names: `latest`, or a kept one such as `updates-000100000`, in the
/// learner's folder. A name is one key-level name (`proto::keys::check_name`: no `/`, not `..`),
/// so a query cannot reach another file; and the answer does not say which files exist
/// elsewhere.
fn named_checkpoint(dir: &Path, name: &str) -> Result<PathBuf, String> {
    keys::check_name("checkpoint", name).map_err(|e| format!("{e}: name a checkpoint of this run, not a path"))?;
    let file = format!("{name}.safetensors");
    [dir.join(&file), checkpoint::kept_dir(dir).join(&file)]
        .into_iter()
        .find(|p| p.is_file())
        .ok_or_else(|| format!("this run has no checkpoint named `{name}` (`latest`, or a kept `updates-N`)"))
}

/// One evaluation as a query asks for it, after validation.
pub fn answer(cfg: &EvaluatorConfig, versions: &Versions, request: &EvalRequest) -> Result<Metrics, String> {
    let limits = &cfg.settings.limits;
    request.validate(limits)?;
    let scenario_limits = ScenarioLimits { max_humans: limits.max_humans, max_grid_cells: limits.max_grid_cells };
    let scenario = match (&request.scenario, &request.scenario_toml) {
        (Some(name), None) => {
            // Only shipped names: a query must not read the evaluator's files by path.
            if !SHIPPED.iter().any(|(n, _)| n == name) {
                let names: Vec<&str> = SHIPPED.iter().map(|(n, _)| *n).collect();
                return Err(format!(
                    "unknown scenario `{name}`; shipped: {} (send a file as scenario_toml)",
                    names.join(", ")
                ));
            }
            Scenario::load_with(name, scenario_limits).map_err(|e| e.to_string())?
        }
        (None, Some(text)) => Scenario::from_toml(text, "scenario_toml", scenario_limits).map_err(|e| e.to_string())?,
        _ => return Err("give exactly one of `scenario` and `scenario_toml`".into()),
    };
    let crowd = &scenario.spec.crowd;
    let humans = crowd.humans.len() + crowd.generator.as_ref().map_or(0, |g| g.count);
    limits.check_work(request.episodes, (scenario.spec.time_limit / scenario.spec.time_step).ceil(), humans)?;
    let opts = registry::PolicyOptions::of(&cfg.agent);
    let trained = cfg.trained_policy();
    let mut policy: Box<dyn Policy + Send> = match (request.weights_version, &request.checkpoint) {
        (Some(v), _) => {
            registry::check_name(&request.policy).map_err(|e| e.to_string())?;
            if !registry::is_learned(&request.policy) {
                return Err(format!("`weights_version` needs a learned policy, not `{}`", request.policy));
            }
            if request.policy != trained {
                return Err(format!(
                    "`weights_version` names weights of `{trained}` (the policy this cluster trains), not of `{}`; \
                     give a `checkpoint` or no version for it",
                    request.policy
                ));
            }
            let bytes = versions.lock().map_err(|_| "weights store poisoned".to_string())?.online.get(&v).cloned();
            let bytes = bytes.ok_or_else(|| {
                format!("weights version {v} is not held (the evaluator keeps the last {})", cfg.settings.keep_versions)
            })?;
            from_bytes(cfg, &request.policy, &bytes, opts)?
        }
        (None, Some(name)) => {
            let path = named_checkpoint(&cfg.checkpoint_dir, name)?;
            registry::by_name(&request.policy, Some(&path), &cfg.env, opts).map_err(|e| e.to_string())?
        }
        (None, None) => {
            let newest = versions.lock().ok().and_then(|v| v.newest());
            match newest {
                Some((_, _, bytes)) if request.policy == trained && registry::is_learned(&request.policy) => {
                    from_bytes(cfg, &request.policy, &bytes, opts)?
                }
                _ => registry::by_name(&request.policy, None, &cfg.env, opts).map_err(|e| e.to_string())?,
            }
        }
    };
    let mut env = Env::new(scenario.clone(), cfg.env).map_err(|e| e.to_string())?;
    let records = evaluate(&mut env, policy.as_mut(), request.episodes, request.seed, 0).map_err(|e| e.to_string())?;
    Ok(Metrics::summarize(&scenario.spec.name, &request.policy, request.seed, &records))
}

/// The learned policy `name` from broadcast weights: IARL's network for `iarl`, the value
/// network of `[agent]` for the others.
fn from_bytes(
    cfg: &EvaluatorConfig,
    name: &str,
    bytes: &[u8],
    opts: registry::PolicyOptions,
) -> Result<Box<dyn Policy + Send>, String> {
    if name == "iarl" {
        return Ok(Box::new(registry::iarl_from_bytes(bytes, &cfg.iarl_network).map_err(|e| e.to_string())?));
    }
    let policy = registry::from_bytes(name, bytes, &cfg.agent.network, &cfg.agent.actions, &cfg.env, opts);
    Ok(Box::new(policy.map_err(|e| e.to_string())?))
}

/// Runs the evaluator until `shutdown` fires.
pub async fn run(
    cfg: EvaluatorConfig,
    session: Session,
    metrics: EvaluatorMetrics,
    mut shutdown: ShutdownListener,
) -> Result<()> {
    keys::check_name("run", &cfg.run)?;
    keys::check_name("id", &cfg.id)?;
    cfg.settings.validate().map_err(|m| anyhow::anyhow!("[cluster.evaluator]: {m}"))?;
    let versions: Versions = Arc::new(Mutex::new(Received::default()));
    let keep = cfg.settings.keep_versions;
    let mut subscribers = Vec::new();
    for (kind, key) in
        [(WeightsKind::Policy, keys::weights_policy(&cfg.run)), (WeightsKind::Average, keys::weights_average(&cfg.run))]
    {
        let (store, rejected) = (versions.clone(), metrics.rejected.clone());
        let subscriber = session
            .declare_subscriber(&key)
            .callback(move |sample| match proto::decode::<Weights>(&sample.payload().to_bytes()) {
                Ok(w) => {
                    // (A poisoned store is no fault of the message.)
                    if let Err(reason) = store.lock().map_or(Ok(()), |mut received| received.store(kind, w, keep)) {
                        rejected.with_label_values(&["weights", reason]).inc();
                    }
                }
                Err(e) => rejected.with_label_values(&["weights", e.reason()]).inc(),
            })
            .await
            .map_err(|e| anyhow::anyhow!("declaring the subscriber of {key}: {e}"))?;
        subscribers.push(subscriber);
    }
    let queryable = session
        .declare_queryable(keys::eval(&cfg.run))
        .await
        .map_err(|e| anyhow::anyhow!("declaring the eval queryable: {e}"))?;
    let _token = session
        .liveliness()
        .declare_token(keys::alive(&cfg.run, "evaluator", &cfg.id))
        .await
        .map_err(|e| anyhow::anyhow!("declaring the liveliness token: {e}"))?;
    tracing::info!(run = %cfg.run, "evaluator started");
    let cfg = Arc::new(cfg);
    let period = (cfg.settings.periodic_every_s > 0.0).then(|| Duration::from_secs_f64(cfg.settings.periodic_every_s));
    let mut ticker = tokio::time::interval(period.unwrap_or(Duration::from_secs(3600)));
    ticker.tick().await;
    let started = Instant::now();
    let mut last_periodic = None;
    // Each query runs in its own task, at most `max_concurrent` at once, so that shutdown and
    // the periodic evaluation never wait behind one; the work is bounded by `max_agent_steps`.
    let permits = Arc::new(tokio::sync::Semaphore::new(cfg.settings.limits.max_concurrent));
    let mut queries = tokio::task::JoinSet::new();
    // The periodic evaluation runs in its own task too, one at a time.
    let mut periodic: Option<tokio::task::JoinHandle<()>> = None;
    let mut pulse = tokio::time::interval(Duration::from_secs(1));
    loop {
        metrics.heartbeat.beat();
        tokio::select! {
            _ = shutdown.wait() => break,
            _ = pulse.tick() => {}
            Some(_) = queries.join_next(), if !queries.is_empty() => {}
            query = queryable.recv_async() => {
                let Ok(query) = query else { break };
                let Ok(permit) = permits.clone().try_acquire_owned() else {
                    let busy = EvalReply::error(format!(
                        "busy: {} queries are being evaluated; ask again later",
                        cfg.settings.limits.max_concurrent
                    ));
                    reply_to(&query, &busy, &metrics).await;
                    continue;
                };
                let (c, v, m) = (cfg.clone(), versions.clone(), metrics.clone());
                queries.spawn(async move {
                    let bytes = query.payload().map(|p| p.to_bytes().to_vec()).unwrap_or_default();
                    let reply = match proto::decode_eval_request(&bytes) {
                        Err(e) => EvalReply::error(e),
                        Ok(request) => {
                            let limit = Duration::from_secs(c.settings.limits.max_seconds);
                            // The permit goes with the work, which outlives a timed-out reply.
                            let work = tokio::task::spawn_blocking(move || {
                                let _permit = permit;
                                answer(&c, &v, &request)
                            });
                            match tokio::time::timeout(limit, work).await {
                                Ok(Ok(Ok(metrics))) => EvalReply::Ok(metrics),
                                Ok(Ok(Err(e))) => EvalReply::error(e),
                                Ok(Err(_)) => EvalReply::error("the evaluation failed unexpectedly"),
                                Err(_) => EvalReply::error(format!("the evaluation took over {} s", limit.as_secs())),
                            }
                        }
                    };
                    reply_to(&query, &reply, &m).await;
                });
            }
            _ = ticker.tick(), if period.is_some() => {
                if periodic.as_ref().is_some_and(|task| !task.is_finished()) {
                    continue;
                }
                // What a checkpoint would hold now: the average if the learner sends one.
                let newest = versions.lock().ok().and_then(|v| v.newest());
                let Some((which, version, _)) = newest else { continue };
                if last_periodic == Some((which, version)) {
                    continue;
                }
                last_periodic = Some((which, version));
                let request = EvalRequest {
                    scenario: Some(cfg.settings.periodic_scenario.clone()),
                    scenario_toml: None,
                    policy: cfg.trained_policy().to_string(),
                    episodes: cfg.settings.periodic_episodes,
                    seed: 1_000_000,
                    checkpoint: None,
                    weights_version: (which == WeightsKind::Policy).then_some(version),
                };
                let (c, v, success) = (cfg.clone(), versions.clone(), metrics.success_rate.clone());
                periodic = Some(tokio::task::spawn_blocking(move || {
                    let Ok(m) = answer(&c, &v, &request) else { return };
                    success.with_label_values(&[&m.scenario, &m.policy]).set(m.success_rate);
                    if let Some(path) = &c.settings.log_path {
                        if let Err(e) = append_log(path, started.elapsed().as_secs_f64(), version, which, &m) {
                            tracing::warn!(error = %e, "could not write the evaluation log");
                        }
                    }
                }));
            }
        }
    }
    Ok(())
}

/// Answers `query` with `reply` and counts it.
async fn reply_to(query: &zenoh::query::Query, reply: &EvalReply, metrics: &EvaluatorMetrics) {
    let status = if matches!(reply, EvalReply::Ok(_)) { "ok" } else { "error" };
    metrics.requests.with_label_values(&[status]).inc();
    if let Err(e) = query.reply(query.key_expr().clone(), proto::encode_eval_reply(reply)).await {
        tracing::warn!(error = %e, "could not answer an eval query");
    }
}

/// One row of the evaluation log: wall_s, weights_version, scenario, episodes, success,
/// collision, timeout, nav time, and which weights (`average` or `online`).
fn append_log(path: &Path, wall_s: f64, version: u64, which: WeightsKind, m: &Metrics) -> std::io::Result<()> {
    let which = if which == WeightsKind::Average { "average" } else { "online" };
    let new = !path.exists();
    let mut f = std::fs::OpenOptions::new().create(true).append(true).open(path)?;
    if new {
        writeln!(
            f,
            "wall_s,weights_version,scenario,episodes,success_rate,collision_rate,timeout_rate,nav_time_s,weights"
        )?;
    }
    let nav = m.nav_time_s.map_or(String::new(), |n| format!("{:.3}", n.mean));
    writeln!(
        f,
        "{wall_s:.1},{version},{},{},{},{},{},{nav},{which}",
        m.scenario, m.episodes, m.success_rate, m.collision_rate, m.timeout_rate
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use socialstar_sim::policy::BASELINES;

    fn config() -> EvaluatorConfig {
        EvaluatorConfig {
            run: "test".into(),
            id: "evaluator".into(),
            env: EnvConfig::default(),
            agent: AgentConfig::default(),
            iarl_network: Default::default(),
            settings: EvaluatorSettings::default(),
            checkpoint_dir: PathBuf::from("/nonexistent"),
        }
    }

    fn request(scenario: &str, policy: &str) -> EvalRequest {
        EvalRequest {
            scenario: Some(scenario.into()),
            scenario_toml: None,
            policy: policy.into(),
            episodes: 1,
            seed: 0,
            checkpoint: None,
            weights_version: None,
        }
    }

    fn no_weights() -> Versions {
        Arc::new(Mutex::new(Received::default()))
    }

    /// What `socialstar report` runs can be asked remotely: every shipped scenario with every
    /// baseline and the shipped Social A*.
    #[test]
    fn every_shipped_scenario_and_every_cli_policy_is_answered() {
        let (cfg, v) = (config(), no_weights());
        for (scenario, _) in SHIPPED {
            for policy in BASELINES.iter().copied().chain(["social-astar"]) {
                let m = answer(&cfg, &v, &request(scenario, policy))
                    .unwrap_or_else(|e| panic!("{policy} on {scenario}: {e}"));
                assert_eq!((m.scenario.as_str(), m.policy.as_str(), m.episodes), (scenario, policy, 1));
            }
        }
    }

    #[test]
    fn policies_that_cannot_run_are_refused_by_name() {
        let (cfg, v) = (config(), no_weights());
        // sarl-star runs once it is built and its model is shipped; until then the reply says why.
        let runs = registry::check_name("sarl-star").is_ok() && registry::shipped_model("sarl-star").is_some();
        match answer(&cfg, &v, &request("paper_s4", "sarl-star")) {
            Ok(m) => assert!(runs && m.policy == "sarl-star"),
            Err(e) => assert!(!runs && e.contains("sarl-star"), "{e}"),
        }
        let runs = registry::shipped_model("iarl").is_some();
        match answer(&cfg, &v, &request("paper_s4", "iarl")) {
            Ok(m) => assert!(runs && m.policy == "iarl"),
            Err(e) => assert!(!runs && e.contains("iarl"), "{e}"),
        }
        let e = answer(&cfg, &v, &request("paper_s4", "nope")).unwrap_err();
        assert!(e.contains("unknown policy `nope`"), "{e}");
        let e = answer(&cfg, &v, &request("paper_s9", "orca")).unwrap_err();
        assert!(e.contains("unknown scenario `paper_s9`") && e.contains("paper_s4"), "{e}");
    }

    #[test]
    fn broadcast_weights_serve_only_the_trained_policy() {
        // Bytes that fit no network: a policy run with them fails, which shows who used them.
        let junk = Arc::new(b"not safetensors".to_vec());
        let v: Versions =
            Arc::new(Mutex::new(Received { online: BTreeMap::from([(7, junk.clone())]), ..Received::default() }));
        let cfg = config();
        assert_eq!(cfg.trained_policy(), "social-astar", "the default layout's policy");
        let e = answer(&cfg, &v, &request("paper_s1", "social-astar")).unwrap_err();
        assert!(e.contains("received weights"), "{e}");
        // A cluster training another policy: social-astar keeps its shipped model.
        let mut other = config();
        other.settings.trained_policy = Some("sarl-star".into());
        let m = answer(&other, &v, &request("paper_s1", "social-astar")).unwrap();
        assert_eq!(m.policy, "social-astar");
        let versioned = |policy: &str| EvalRequest { weights_version: Some(7), ..request("paper_s1", policy) };
        let e = answer(&other, &v, &versioned("social-astar")).unwrap_err();
        assert!(e.contains("not of `social-astar`"), "{e}");
        let e = answer(&cfg, &v, &versioned("orca")).unwrap_err();
        assert!(e.contains("needs a learned policy"), "{e}");
    }

    #[test]
    fn a_ppo_cluster_serves_iarl_from_its_broadcast_weights() {
        // A small IARL network's weights, as the PPO learner broadcasts them.
        let net_cfg = socialstar_agent::iarl::IarlNetConfig {
            self_attention: 16,
            heads: 2,
            hidden: 16,
            rnn: 8,
            attention: 8,
            embedding: 8,
            ..Default::default()
        };
        let net = socialstar_agent::iarl::net::IarlNet::new(&net_cfg, &socialstar_agent::Device::Cpu).unwrap();
        let bytes = Arc::new(socialstar_agent::checkpoint::vars_to_bytes(net.vars()).unwrap());
        let v: Versions =
            Arc::new(Mutex::new(Received { online: BTreeMap::from([(3, bytes)]), ..Received::default() }));
        let mut cfg = config();
        cfg.iarl_network = net_cfg.clone();
        cfg.settings.trained_policy = Some("iarl".into());
        let m = answer(&cfg, &v, &EvalRequest { weights_version: Some(3), ..request("paper_s1", "iarl") }).unwrap();
        assert_eq!((m.policy.as_str(), m.episodes), ("iarl", 1));
        // Weights of another IARL network are refused by name, not run.
        cfg.iarl_network = socialstar_agent::iarl::IarlNetConfig { hidden: 32, ..net_cfg };
        let e = answer(&cfg, &v, &request("paper_s1", "iarl")).unwrap_err();
        assert!(e.contains("received weights"), "{e}");
    }

    #[test]
    fn each_key_stores_only_its_kind_and_the_online_versions_are_bounded() {
        let w = |kind, version| Weights::new(kind, version, 0, 0, vec![version as u8]).in_epoch(10);
        let mut r = Received::default();
        for v in 1..=5 {
            r.store(WeightsKind::Policy, w(WeightsKind::Policy, v), 3).unwrap();
        }
        assert_eq!(r.online.keys().copied().collect::<Vec<_>>(), [3, 4, 5]);
        assert_eq!(r.store(WeightsKind::Policy, w(WeightsKind::Target, 9), 3), Err("wrong_kind"));
        assert_eq!(r.store(WeightsKind::Policy, w(WeightsKind::Average, 9), 3), Err("wrong_kind"));
        assert_eq!(r.store(WeightsKind::Average, w(WeightsKind::Policy, 9), 3), Err("wrong_kind"));
        assert_eq!((r.online.len(), r.average.is_none()), (3, true));
        r.store(WeightsKind::Average, w(WeightsKind::Average, 8), 3).unwrap();
        // Within an epoch, an average arriving late does not replace a newer one.
        r.store(WeightsKind::Average, w(WeightsKind::Average, 2), 3).unwrap();
        assert_eq!(r.newest().map(|(_, v, _)| v), Some(8));
    }

    #[test]
    fn a_restarted_learner_replaces_what_was_held_and_a_replaced_one_is_refused() {
        let w = |kind, epoch, version| Weights::new(kind, version, 0, 0, vec![version as u8]).in_epoch(epoch);
        let mut r = Received::default();
        for v in 1835..=1841 {
            r.store(WeightsKind::Policy, w(WeightsKind::Policy, 1, v), 3).unwrap();
        }
        r.store(WeightsKind::Average, w(WeightsKind::Average, 1, 1840), 3).unwrap();
        // The learner resumed from its 1500th version's checkpoint, in a new epoch: its lower
        // versions are the newest weights, not stale ones to evict.
        r.store(WeightsKind::Policy, w(WeightsKind::Policy, 2, 1500), 3).unwrap();
        assert_eq!((r.epoch, r.online.keys().copied().collect::<Vec<_>>()), (2, vec![1500]));
        assert!(r.average.is_none(), "the old learner's average is gone with it");
        assert_eq!(r.newest().map(|(k, v, _)| (k, v)), Some((WeightsKind::Policy, 1500)));
        // The old learner (a partitioned zombie) is refused.
        assert_eq!(r.store(WeightsKind::Policy, w(WeightsKind::Policy, 1, 1842), 3), Err("stale_epoch"));
        assert_eq!(r.online.keys().copied().collect::<Vec<_>>(), [1500]);
    }

    #[test]
    fn a_query_past_the_step_budget_is_refused_before_it_runs() {
        let mut cfg = config();
        let v: Versions = Arc::default();
        let ten = EvalRequest { episodes: 10, ..request("circle_crossing", "sfm") };
        assert!(answer(&cfg, &v, &ten).is_ok());
        cfg.settings.limits.max_agent_steps = 1000;
        let e = answer(&cfg, &v, &ten).unwrap_err();
        assert!(e.contains("agent-steps") && e.contains("1000 allowed"), "{e}");
    }

    #[test]
    fn a_query_names_a_checkpoint_of_the_run_and_never_reaches_a_file_by_path() {
        let dir = tempfile::tempdir().unwrap();
        let shipped = registry::shipped_model("social-astar").expect("the shipped model");
        let kept = checkpoint::kept_dir(dir.path());
        std::fs::create_dir_all(&kept).unwrap();
        let to = kept.join("updates-000000007.safetensors");
        std::fs::copy(&shipped, &to).unwrap();
        std::fs::copy(checkpoint::record_path(&shipped), checkpoint::record_path(&to)).unwrap();
        let cfg = EvaluatorConfig { checkpoint_dir: dir.path().to_path_buf(), ..config() };
        let v: Versions = Arc::default();
        let named = |c: &str| EvalRequest { checkpoint: Some(c.into()), ..request("paper_s1", "social-astar") };
        assert_eq!(answer(&cfg, &v, &named("updates-000000007")).unwrap().policy, "social-astar");
        // Paths, even to a real checkpoint, are refused before any file is touched.
        let real = shipped.display().to_string();
        for bad in [real.as_str(), "../kept/updates-000000007", "..", "/etc/passwd", "kept/updates-000000007"] {
            let e = answer(&cfg, &v, &named(bad)).unwrap_err();
            assert!(e.contains("not a path"), "{bad}: {e}");
        }
        // A missing name says only that this run has none by that name.
        let e = answer(&cfg, &v, &named("latest")).unwrap_err();
        assert!(e.contains("no checkpoint named `latest`"), "{e}");
    }

    #[test]
    fn without_a_version_the_average_is_run_and_versions_name_online_weights() {
        let shipped = registry::shipped_model("social-astar").expect("the shipped model");
        let model = std::fs::read(&shipped).unwrap();
        let (good, junk) = (Arc::new(model), Arc::new(b"not safetensors".to_vec()));
        // A cluster whose learner trains the shipped model's network.
        let mut cfg = config();
        let record = socialstar_agent::checkpoint::load_record(&shipped).unwrap();
        (cfg.agent.network, cfg.agent.actions) = (record.network, record.actions);
        // Online weights that run, an average that cannot: the default query takes the average.
        let v: Versions = Arc::new(Mutex::new(Received {
            online: BTreeMap::from([(7, good.clone())]),
            average: Some((7, junk.clone())),
            epoch: 0,
        }));
        assert_eq!(v.lock().unwrap().newest().map(|(w, n, _)| (w, n)), Some((WeightsKind::Average, 7)));
        let e = answer(&cfg, &v, &request("paper_s1", "social-astar")).unwrap_err();
        assert!(e.contains("received weights"), "{e}");
        let versioned = EvalRequest { weights_version: Some(7), ..request("paper_s1", "social-astar") };
        assert_eq!(answer(&cfg, &v, &versioned).unwrap().policy, "social-astar");
        // The other way round, and with no average the newest online version.
        let v: Versions =
            Arc::new(Mutex::new(Received { online: BTreeMap::from([(7, junk)]), average: Some((7, good)), epoch: 0 }));
        assert_eq!(answer(&cfg, &v, &request("paper_s1", "social-astar")).unwrap().policy, "social-astar");
        v.lock().unwrap().average = None;
        assert_eq!(v.lock().unwrap().newest().map(|(w, n, _)| (w, n)), Some((WeightsKind::Policy, 7)));
        assert!(answer(&cfg, &v, &request("paper_s1", "social-astar")).is_err());
    }
}
