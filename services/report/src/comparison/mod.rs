//! The paper's evaluation (§5) on our implementations, side by side with its published figures:
//! what `socialstar report` writes.
//!
//! Every policy runs 5 trials (seeds S … S+4) on `paper_s1` … `paper_s4` and `circle_episodes`
//! episodes (seeds S …) on `circle_crossing`. From the episode records come
//!
//! * Tables 2–5 in the paper's rows and columns, each of our columns beside the paper's figure
//!   (`tableN.md`, `tableN.csv`), the minimum distance both edge to edge and centre to centre
//!   (the paper does not say which it measured);
//! * the circle_crossing summary (`circle_crossing.md`, `.csv`), every episode
//!   (`episodes.csv`) and metrics.json per policy and scenario (`metrics/<scenario>/<policy>.json`,
//!   the same bytes `socialstar eval` writes for the same seeds);
//! * the figures (`figures/*.svg`): the local goals along the A* path (Fig. 1), the reward
//!   around the robot (Fig. 2), trajectories (Figs. 5, 7, 9, 11), the pedestrians as observed
//!   beside their true paths (Fig. 5's noise), distances over time (Figs. 6, 8) and each model's
//!   training reward curve (Fig. 4) from its train_log.csv;
//! * `index.md`, which reads top to bottom: the policies, the verdict on scenario 4, the
//!   quality bar, then each table with its figures.
//!
//! A policy that cannot be run (no model shipped, not built) is a column that says so; nothing
//! is filled in for it. Episodes run on `threads` threads; each episode depends only on its seed
//! (the policy is reset with it and the robot is invisible to the crowd), results are put back
//! in job order, and no file holds a time of day or a wall time, so the outputs are
//! byte-identical for a fixed seed whatever the thread count.
//!
//! The parts: `runs` plans and runs the episodes, `tables` builds Tables 2–5 and the
//! summaries, `verdicts` the quality bar and the answer on scenario 4, `figures` draws the SVGs,
//! and `index` writes every file and `index.md`; `format` prints every number, in one place so
//! that the markdown, the CSV and the suite agree.

mod baselines;
mod figures;
mod format;
mod index;
mod runs;
mod tables;
#[cfg(test)]
mod tests;
mod verdicts;

use std::path::PathBuf;

use socialstar_sim::env::EnvConfig;
use socialstar_sim::policy::Policy;
use socialstar_sim::scenario::Scenario;

use crate::error::ReportError;

pub(crate) use format::{rate, run_label, slug, time_or_no_success};
pub use tables::{CIRCLE_HEADER, PATH_GROUP, SUMMARY_ROWS, TIME_GROUP, TRIAL_EXTRA_ROWS};
pub use verdicts::QualityCheck;

/// The paper's four scenarios, in order (Tables 2, 3, 4, 5).
pub const PAPER_SCENARIOS: [&str; 4] = ["paper_s1", "paper_s2", "paper_s3", "paper_s4"];
/// The scenario of the summary table.
pub const CIRCLE: &str = "circle_crossing";
/// Episodes of the summary table by default (CrowdNav's 500 test episodes).
pub const DEFAULT_CIRCLE_EPISODES: usize = 500;
/// The most circle_crossing episodes a report runs.
pub const MAX_CIRCLE_EPISODES: usize = 100_000;
/// Each learned baseline's own published setting, run beside circle_crossing so the report can
/// show it next to the published figures: SARL on CrowdNav's circle, IARL on its reference's.
pub const REFERENCE_SETTINGS: [(&str, &str); 2] = [("sarl-star", "crowdnav_circle"), ("iarl", "iarl_reference")];
/// Episodes on a reference setting: as many as on circle_crossing, at most this many (IARL's
/// setting has 20 people and 50 s episodes).
pub const MAX_REFERENCE_EPISODES: usize = 100;
/// Where the scenarios of [`REFERENCE_SETTINGS`] sit among the report's scenarios (after the
/// paper's four and circle_crossing).
pub(crate) const FIRST_REFERENCE: usize = PAPER_SCENARIOS.len() + 1;

/// The bar on circle_crossing: success at least this…
pub const CIRCLE_MIN_SUCCESS: f64 = 0.95;
/// …and collisions at most this.
pub const CIRCLE_MAX_COLLISION: f64 = 0.03;

/// Builds a fresh instance of a policy (one per thread).
pub type PolicyFactory = Box<dyn Fn() -> Result<Box<dyn Policy + Send>, String> + Send + Sync>;

/// A policy as the report shows it.
pub struct PolicyEntry {
    /// The command-line name (`social-astar`).
    pub name: String,
    /// The paper's name (`Social A*`).
    pub label: String,
    pub status: PolicyStatus,
}

/// Whether a policy runs in this report.
pub enum PolicyStatus {
    /// It runs; a learned one names its model.
    Available { factory: PolicyFactory, model: Option<ModelInfo> },
    /// It does not: `cell` is what its table cells say ("not available"), `reason` the sentence
    /// that explains it ("not available (no model shipped)").
    Unavailable { cell: String, reason: String },
}

impl PolicyEntry {
    /// Whether it runs in this report.
    pub(crate) fn is_available(&self) -> bool {
        matches!(self.status, PolicyStatus::Available { .. })
    }
}

/// The indices of the policies of `policies` that run, in order.
pub(crate) fn available(policies: &[PolicyEntry]) -> Vec<usize> {
    (0..policies.len()).filter(|&p| policies[p].is_available()).collect()
}

/// The model a learned policy runs with.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ModelInfo {
    /// How the report names the weights (as given on the command line, or the shipped path).
    pub shown: String,
    /// The training log beside the model (path to read, how to name it), for Fig. 4.
    pub train_log: Option<(PathBuf, String)>,
    /// One line about its training, from its JSON record (env steps, episodes, seed).
    pub summary: Option<String>,
}

/// What to run and where to write it.
pub struct ReportSpec {
    pub out: PathBuf,
    /// First episode seed; trial i uses seed + i.
    pub seed: u64,
    /// Episodes on circle_crossing.
    pub circle_episodes: usize,
    /// Threads running episodes (the outputs do not depend on it).
    pub threads: usize,
    pub env: EnvConfig,
    /// Every policy, in the order of the table columns.
    pub policies: Vec<PolicyEntry>,
    /// Test layouts per scenario family for the report's run of the suite (0: no suite).
    pub suite_seeds: usize,
    /// Episodes per start position of the paper_s1 start sweep (0: no sweep).
    pub sweep_layouts: usize,
    /// The command that reproduces the report, for index.md (no output folder, no thread
    /// count: two runs that differ only in those write the same bytes).
    pub command: String,
}

/// What a report run produced.
#[derive(Debug, Clone, PartialEq)]
pub struct ReportOutcome {
    /// The files written, relative to the output folder, in writing order.
    pub files: Vec<PathBuf>,
    pub episodes: usize,
    /// The sentence on Social A* vs SARL* on scenario 4.
    pub verdict: String,
    pub quality: Vec<QualityCheck>,
    /// Things the reader should know that did not stop the report (an unreadable training log).
    pub warnings: Vec<String>,
}

/// Runs every episode, writes every table, figure and index.md under `spec.out`.
pub fn write_report(spec: &ReportSpec) -> Result<ReportOutcome, ReportError> {
    if spec.circle_episodes == 0 || spec.circle_episodes > MAX_CIRCLE_EPISODES {
        return Err(ReportError::Invalid(format!(
            "circle_crossing episodes must be in 1..={MAX_CIRCLE_EPISODES}, got {}",
            spec.circle_episodes
        )));
    }
    if spec.policies.is_empty() {
        return Err(ReportError::Invalid("no policy to report on".into()));
    }
    let mut scenarios = Vec::new();
    let references = REFERENCE_SETTINGS.iter().map(|(_, s)| s);
    for name in PAPER_SCENARIOS.iter().chain(std::iter::once(&CIRCLE)).chain(references) {
        scenarios.push(
            Scenario::load(name)
                .map_err(|e| ReportError::Scenario { scenario: name.to_string(), message: e.to_string() })?,
        );
    }
    let (runs, episodes) = runs::run_all(spec, scenarios)?;
    index::Writer::new(spec, &runs).write_all(episodes)
}
