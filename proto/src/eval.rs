//! The evaluator's queryable (`keys::eval(run)`), in JSON so that any Zenoh client in any
//! language can ask: an [`EvalRequest`] in, an [`EvalReply`] (metrics.json or
//! `{"error": "..."}`) out.

use serde::{Deserialize, Serialize};
use socialstar_sim::eval::Metrics;

/// The largest request [`decode_eval_request`] parses, 1 MiB (an inline scenario included).
pub const MAX_EVAL_REQUEST_BYTES: usize = 1 << 20;

/// A query on `keys::eval(run)`, e.g.
/// `{"scenario": "paper_s3", "policy": "social-astar", "episodes": 20, "seed": 7}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvalRequest {
    /// A scenario by name, as the CLI's `--scenario`. Exactly one of `scenario` and
    /// `scenario_toml` is given.
    #[serde(default)]
    pub scenario: Option<String>,
    /// A scenario file's contents, inline.
    #[serde(default)]
    pub scenario_toml: Option<String>,
    /// The policy to evaluate, as the CLI's `--policy`.
    pub policy: String,
    /// Episodes to run, default 1, at most `EvalLimits::max_episodes`.
    #[serde(default = "one")]
    pub episodes: usize,
    /// The first episode's seed, default 0; episode i uses `seed + i`.
    #[serde(default)]
    pub seed: u64,
    /// A checkpoint to load the policy's weights from (at most one of `checkpoint` and
    /// `weights_version`; neither: the newest Polyak average the learner sent, else its newest
    /// online weights).
    #[serde(default)]
    pub checkpoint: Option<String>,
    /// The `Weights::version` to evaluate; the evaluator answers with an error if it does not
    /// hold that version.
    #[serde(default)]
    pub weights_version: Option<u64>,
}

fn one() -> usize {
    1
}

impl EvalRequest {
    /// Checks what can be checked before loading the scenario: exactly one of `scenario` and
    /// `scenario_toml`, neither empty; a non-empty `policy`; `episodes` in
    /// `1..=limits.max_episodes`; not both `checkpoint` and `weights_version`. The message
    /// names the field and what it must be. The scenario's size is checked once loaded, with
    /// [`EvalLimits::check_scenario`].
    pub fn validate(&self, limits: &EvalLimits) -> Result<(), String> {
        match (&self.scenario, &self.scenario_toml) {
            (Some(_), Some(_)) => return Err("both `scenario` and `scenario_toml` given; give exactly one".into()),
            (None, None) => return Err("neither `scenario` nor `scenario_toml` given; give exactly one".into()),
            (Some(s), None) if s.trim().is_empty() => return Err("`scenario` is empty".into()),
            (None, Some(t)) if t.trim().is_empty() => return Err("`scenario_toml` is empty".into()),
            _ => {}
        }
        if self.policy.trim().is_empty() {
            return Err("`policy` is empty".into());
        }
        if !(1..=limits.max_episodes).contains(&self.episodes) {
            return Err(format!("`episodes` is {}; it must be between 1 and {}", self.episodes, limits.max_episodes));
        }
        if self.checkpoint.is_some() && self.weights_version.is_some() {
            return Err("both `checkpoint` and `weights_version` given; give at most one".into());
        }
        Ok(())
    }
}

/// What one eval query may cost (docs/wire.md); the evaluator's configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvalLimits {
    /// Episodes per query, default 1000.
    pub max_episodes: usize,
    /// Pedestrians in the scenario, default 200.
    pub max_humans: usize,
    /// Cells of the scenario's occupancy grid, default 4 000 000.
    pub max_grid_cells: usize,
    /// Agent-steps one query may ask for (episodes × decision steps within the time limit ×
    /// (pedestrians + robot)), default 5 × 10⁷: about a minute of simulation here.
    pub max_agent_steps: u64,
    /// Queries evaluated at once, default 2; more are answered "busy" at once.
    pub max_concurrent: usize,
    /// Seconds a query may take before it is answered with an error, default 300.
    pub max_seconds: u64,
}

impl Default for EvalLimits {
    fn default() -> Self {
        Self {
            max_episodes: 1000,
            max_humans: 200,
            max_grid_cells: 4_000_000,
            max_agent_steps: 50_000_000,
            max_concurrent: 2,
            max_seconds: 300,
        }
    }
}

impl EvalLimits {
    /// Checks the work a query asks for: `episodes` of at most `steps` decisions among
    /// `humans` pedestrians.
    pub fn check_work(&self, episodes: usize, steps: f64, humans: usize) -> Result<(), String> {
        let work = episodes as f64 * steps.max(1.0) * (humans as f64 + 1.0);
        if work > self.max_agent_steps as f64 {
            return Err(format!(
                "the query asks for up to {work:.3e} agent-steps ({episodes} episodes × {steps:.0} decisions × {} agents), \
                 more than the {} allowed",
                humans + 1,
                self.max_agent_steps
            ));
        }
        Ok(())
    }

    /// Checks a loaded scenario's size: `humans` pedestrians, a grid of `grid_cells` cells.
    pub fn check_scenario(&self, humans: usize, grid_cells: usize) -> Result<(), String> {
        if humans > self.max_humans {
            return Err(format!("the scenario has {humans} pedestrians, more than the {} allowed", self.max_humans));
        }
        if grid_cells > self.max_grid_cells {
            return Err(format!(
                "the scenario's grid has {grid_cells} cells, more than the {} allowed",
                self.max_grid_cells
            ));
        }
        Ok(())
    }
}

/// The evaluator's answer: metrics.json as the CLI writes it, or `{"error": "..."}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
#[allow(clippy::large_enum_variant, reason = "one reply per query, built and sent at once; boxing buys nothing")]
pub enum EvalReply {
    Ok(Metrics),
    Error { error: String },
}

impl EvalReply {
    /// `{"error": message}`.
    pub fn error(message: impl Into<String>) -> Self {
        Self::Error { error: message.into() }
    }
}

/// Parses a query's payload. Does not [`EvalRequest::validate`] it: the limits are the
/// evaluator's.
pub fn decode_eval_request(bytes: &[u8]) -> Result<EvalRequest, String> {
    if bytes.len() > MAX_EVAL_REQUEST_BYTES {
        return Err(format!("eval request of {} bytes is over the {MAX_EVAL_REQUEST_BYTES}-byte limit", bytes.len()));
    }
    serde_json::from_slice(bytes).map_err(|e| format!("invalid eval request: {e}"))
}

/// The reply's JSON.
pub fn encode_eval_reply(reply: &EvalReply) -> Vec<u8> {
    match serde_json::to_vec(reply) {
        Ok(bytes) => bytes,
        // serde_json fails only on non-string map keys and on errors raised by Serialize impls,
        // neither of which Metrics has; answer with an error rather than nothing all the same.
        Err(e) => serde_json::to_vec(&EvalReply::error(format!("cannot encode the reply: {e}")))
            .unwrap_or_else(|_| br#"{"error":"cannot encode the reply"}"#.to_vec()),
    }
}

/// Parses a reply, for clients of the queryable: metrics.json, else `{"error": "..."}` (what
/// [`EvalReply`]'s untagged `Deserialize` accepts, tried in the same order). A refusal gives
/// both parsers' errors, with their line and column; the untagged enum's own error says only
/// that no variant matched.
pub fn decode_eval_reply(bytes: &[u8]) -> Result<EvalReply, String> {
    #[derive(Deserialize)]
    struct ErrorReply {
        error: String,
    }
    let metrics_error = match serde_json::from_slice::<Metrics>(bytes) {
        Ok(m) => return Ok(EvalReply::Ok(m)),
        Err(e) => e,
    };
    match serde_json::from_slice::<ErrorReply>(bytes) {
        Ok(ErrorReply { error }) => Ok(EvalReply::Error { error }),
        Err(e) => Err(format!("invalid eval reply: not metrics.json ({metrics_error}) nor an error object ({e})")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use socialstar_sim::env::Outcome;
    use socialstar_sim::eval::{EpisodeRecord, MeanStd};

    fn request(json: &str) -> Result<EvalRequest, String> {
        decode_eval_request(json.as_bytes())
    }

    fn valid(json: &str) -> Result<EvalRequest, String> {
        let r = request(json)?;
        r.validate(&EvalLimits::default())?;
        Ok(r)
    }

    #[test]
    fn defaults_are_applied() -> Result<(), String> {
        let r = valid(r#"{"scenario": "corridor", "policy": "social-astar"}"#)?;
        assert_eq!(
            r,
            EvalRequest {
                scenario: Some("corridor".into()),
                scenario_toml: None,
                policy: "social-astar".into(),
                episodes: 1,
                seed: 0,
                checkpoint: None,
                weights_version: None,
            }
        );
        let r = valid(
            r#"{"scenario_toml": "[world]\n", "policy": "dqn", "episodes": 1000, "seed": 9, "weights_version": 4}"#,
        )?;
        assert_eq!((r.episodes, r.seed, r.weights_version), (1000, 9, Some(4)));
        Ok(())
    }

    #[test]
    fn unknown_key_is_named() {
        let err = request(r#"{"scenario": "a", "policy": "p", "episdoes": 3}"#).err().unwrap_or_default();
        assert!(err.contains("unknown field `episdoes`"), "{err}");
    }

    #[test]
    fn bad_requests_are_refused_with_the_field_named() {
        for (json, needle) in [
            (r#"{"scenario": "a", "scenario_toml": "b", "policy": "p"}"#, "both `scenario` and `scenario_toml`"),
            (r#"{"policy": "p"}"#, "neither `scenario` nor `scenario_toml`"),
            (r#"{"scenario": "", "policy": "p"}"#, "`scenario` is empty"),
            (r#"{"scenario": "a", "policy": " "}"#, "`policy` is empty"),
            (r#"{"scenario": "a", "policy": "p", "episodes": 0}"#, "`episodes` is 0"),
            (r#"{"scenario": "a", "policy": "p", "episodes": 1001}"#, "`episodes` is 1001"),
            (r#"{"scenario": "a", "policy": "p", "checkpoint": "c", "weights_version": 1}"#, "`checkpoint` and"),
            (r#"{"scenario": "a"}"#, "missing field `policy`"),
            (r#"{"scenario": "a", "policy": "p", "episodes": -1}"#, "invalid value"),
            (r#"{"scenario": 3, "policy": "p"}"#, "invalid type"),
            (r#"{"scenario": "a", "policy": "p"} x"#, "trailing characters"),
            (r#"["scenario"]"#, "invalid eval request"),
            ("", "EOF"),
        ] {
            let err = valid(json).err().unwrap_or_default();
            assert!(err.contains(needle), "{json}: {err}");
        }
        let err = decode_eval_request(&[0xff, 0xfe]).err().unwrap_or_default();
        assert!(err.starts_with("invalid eval request"), "{err}");
    }

    #[test]
    fn limits_are_configurable_and_bound_the_size() -> Result<(), String> {
        let tight = EvalLimits { max_episodes: 5, ..EvalLimits::default() };
        let r = request(r#"{"scenario": "a", "policy": "p", "episodes": 6}"#)?;
        let err = r.validate(&tight).err().unwrap_or_default();
        assert!(err.contains("between 1 and 5"), "{err}");
        let huge = format!(r#"{{"scenario_toml": "{}", "policy": "p"}}"#, "x".repeat(MAX_EVAL_REQUEST_BYTES));
        let err = request(&huge).err().unwrap_or_default();
        assert!(err.contains("over the 1048576-byte limit"), "{err}");
        let limits: EvalLimits = serde_json::from_str(r#"{"max_humans": 10}"#).map_err(|e| e.to_string())?;
        assert_eq!(limits, EvalLimits { max_humans: 10, ..EvalLimits::default() });
        assert!(serde_json::from_str::<EvalLimits>(r#"{"max_human": 10}"#).is_err());
        assert_eq!(EvalLimits::default().check_scenario(200, 4_000_000), Ok(()));
        let err = EvalLimits::default().check_scenario(201, 1).err().unwrap_or_default();
        assert!(err.contains("201 pedestrians"), "{err}");
        let err = EvalLimits::default().check_scenario(1, 4_000_001).err().unwrap_or_default();
        assert!(err.contains("4000001 cells"), "{err}");
        Ok(())
    }

    #[test]
    fn a_bad_reply_is_refused_saying_where() {
        // The untagged enum's own error said only "data did not match any variant".
        for (json, needle) in [
            (r#"{"scenario": "a"}"#, "missing field `policy` at line 1 column 17"),
            (r#"{"error": 3}"#, "invalid type: integer `3`, expected a string at line 1 column 11"),
            ("{\"error\": \"x\"", "EOF while parsing an object at line 1 column 13"),
        ] {
            let err = decode_eval_reply(json.as_bytes()).err().unwrap_or_default();
            assert!(err.starts_with("invalid eval reply: not metrics.json (") && err.contains(needle), "{json}: {err}");
        }
    }

    fn metrics() -> Metrics {
        Metrics {
            scenario: "corridor".into(),
            policy: "social-astar".into(),
            episodes: 1,
            seed: 3,
            success_rate: 1.0,
            collision_rate: 0.0,
            timeout_rate: 0.0,
            nav_time_s: Some(MeanStd { mean: 12.5, std: 0.0 }),
            path_length_m: Some(MeanStd { mean: 14.0, std: 0.0 }),
            min_distance_m: None,
            min_center_distance_m: None,
            discomfort_frequency: 0.0,
            discounted_return: Some(0.5),
            spl: 12.0 / 14.0,
            personal_space_compliance: 1.0,
            stopped_share: 0.0,
            stopped_s: Some(MeanStd { mean: 0.0, std: 0.0 }),
            path_irregularity: Some(MeanStd { mean: 0.1, std: 0.0 }),
            per_episode: vec![EpisodeRecord {
                seed: 3,
                outcome: Outcome::Success,
                nav_time_s: Some(12.5),
                path_length_m: 14.0,
                min_distance_m: None,
                min_center_distance_m: None,
                steps: 50,
                discomfort_steps: 0,
                discounted_return: 0.5,
                total_reward: 1500.0,
                shortest_path_m: 12.0,
                spl: 12.0 / 14.0,
                personal_space_steps: 50,
                stopped_steps: 0,
                stopped_s: 0.0,
                path_irregularity: Some(0.1),
                trajectory: None,
            }],
        }
    }

    #[test]
    fn reply_is_metrics_json_or_an_error_object() -> Result<(), String> {
        let ok = EvalReply::Ok(metrics());
        let bytes = encode_eval_reply(&ok);
        let as_metrics: Metrics = serde_json::from_slice(&bytes).map_err(|e| e.to_string())?;
        assert_eq!(as_metrics, metrics());
        assert_eq!(decode_eval_reply(&bytes)?, ok);
        let as_value: serde_json::Value = serde_json::from_slice(&bytes).map_err(|e| e.to_string())?;
        assert_eq!(as_value, serde_json::to_value(metrics()).map_err(|e| e.to_string())?);

        // 17 significant digits that serde_json's default float parser read one ulp off.
        let mut m = metrics();
        m.per_episode[0].spl = 0.18523016410479054;
        m.spl = 1941.6093441583034;
        let exact = EvalReply::Ok(m);
        assert_eq!(decode_eval_reply(&encode_eval_reply(&exact))?, exact);

        let err = EvalReply::error("`episodes` is 0");
        let bytes = encode_eval_reply(&err);
        assert_eq!(bytes, br#"{"error":"`episodes` is 0"}"#);
        assert_eq!(decode_eval_reply(&bytes)?, err);
        Ok(())
    }
}
