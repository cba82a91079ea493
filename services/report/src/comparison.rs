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
//! * the figures (`figures/*.svg`): trajectories (Figs. 5, 7, 9, 11), distances over time
//!   (Figs. 6, 8) and each model's training reward curve (Fig. 4) from its train_log.csv;
//! * `index.md`, which reads top to bottom: the policies, the verdict on scenario 4, the
//!   issue's quality bar, then each table with its figures.
//!
//! A policy that cannot be run (no model shipped, not built) is a column that says so; nothing
//! is filled in for it. Episodes run on `threads` threads; each episode depends only on its seed
//! (the policy is reset with it and the robot is invisible to the crowd), results are put back
//! in job order, and no file holds a time of day or a wall time, so the outputs are
//! byte-identical for a fixed seed whatever the thread count.

use std::collections::BTreeMap;
use std::fmt::Write as _;
#[cfg(test)]
use std::path::Path;
use std::path::PathBuf;

use socialstar_sim::env::{Env, EnvConfig, Outcome};
use socialstar_sim::eval::{run_episode, EpisodeRecord, Metrics, Trajectory};
use socialstar_sim::policy::Policy;
use socialstar_sim::scenario::Scenario;

use crate::error::ReportError;
use crate::paper::{self, SummaryTable, TrialTable, IARL, SARL_STAR, SOCIAL_ASTAR, TRIALS};
use crate::table::{escape_stars, Table};
use crate::{curve_svg, distances_svg, train_log, trajectories_svg};

/// The paper's four scenarios, in order (Tables 2, 3, 4, 5).
pub const PAPER_SCENARIOS: [&str; 4] = ["paper_s1", "paper_s2", "paper_s3", "paper_s4"];
/// The scenario of the summary table.
pub const CIRCLE: &str = "circle_crossing";
/// Episodes of the summary table by default (CrowdNav's 500 test episodes).
pub const DEFAULT_CIRCLE_EPISODES: usize = 500;
/// The most circle_crossing episodes a report runs.
pub const MAX_CIRCLE_EPISODES: usize = 100_000;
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

/// One thread's policies, each built from its factory when first needed and kept for the
/// thread's later jobs (the report, the suite and the sweep all run this way).
pub(crate) struct PolicyCache(Vec<Option<Box<dyn Policy + Send>>>);

impl PolicyCache {
    /// Room for every policy of `entries`, none built yet.
    pub(crate) fn new(entries: &[PolicyEntry]) -> Self {
        Self(entries.iter().map(|_| None).collect())
    }

    /// Policy `p` of `entries`, built on first use; `None` when it is not available.
    pub(crate) fn get(
        &mut self,
        entries: &[PolicyEntry],
        p: usize,
    ) -> Result<Option<&mut (dyn Policy + Send + 'static)>, ReportError> {
        let entry = &entries[p];
        let policy = match &mut self.0[p] {
            Some(policy) => policy,
            slot => {
                let PolicyStatus::Available { factory, .. } = &entry.status else { return Ok(None) };
                slot.insert(factory().map_err(|message| ReportError::Policy { policy: entry.name.clone(), message })?)
            }
        };
        Ok(Some(policy.as_mut()))
    }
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

/// One line of the issue's quality bar.
#[derive(Debug, Clone, PartialEq)]
pub struct QualityCheck {
    pub scenario: String,
    pub criterion: String,
    pub threshold: String,
    pub measured: String,
    /// `None`: shown for reference, not a criterion.
    pub met: Option<bool>,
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

/// One episode to run.
#[derive(Debug, Clone, Copy)]
struct Job {
    policy: usize,
    scenario: usize,
    seed: u64,
    record: bool,
}

/// The records of every available policy on every scenario.
struct Runs {
    scenarios: Vec<Scenario>,
    /// (policy, scenario) → records in seed order.
    records: BTreeMap<(usize, usize), Vec<EpisodeRecord>>,
}

impl Runs {
    fn get(&self, policy: usize, scenario: usize) -> Option<&[EpisodeRecord]> {
        self.records.get(&(policy, scenario)).map(Vec::as_slice)
    }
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
    for name in PAPER_SCENARIOS.iter().chain(std::iter::once(&CIRCLE)) {
        scenarios.push(
            Scenario::load(name)
                .map_err(|e| ReportError::Scenario { scenario: name.to_string(), message: e.to_string() })?,
        );
    }
    let mut jobs = Vec::new();
    // Learned policies first: their episodes are the slow ones, and starting them first keeps
    // the threads busy to the end.
    let mut order: Vec<usize> = (0..spec.policies.len()).collect();
    order.sort_by_key(|&p| !matches!(&spec.policies[p].status, PolicyStatus::Available { model: Some(_), .. }));
    for &p in &order {
        if !matches!(spec.policies[p].status, PolicyStatus::Available { .. }) {
            continue;
        }
        for s in 0..PAPER_SCENARIOS.len() {
            for i in 0..TRIALS {
                jobs.push(Job { policy: p, scenario: s, seed: spec.seed.wrapping_add(i as u64), record: true });
            }
        }
        for i in 0..spec.circle_episodes {
            let seed = spec.seed.wrapping_add(i as u64);
            jobs.push(Job { policy: p, scenario: PAPER_SCENARIOS.len(), seed, record: i == 0 });
        }
    }
    let records = run_jobs(spec, &scenarios, &jobs)?;
    let mut runs = Runs { scenarios, records: BTreeMap::new() };
    for (job, record) in jobs.iter().zip(records) {
        runs.records.entry((job.policy, job.scenario)).or_default().push(record);
    }
    for list in runs.records.values_mut() {
        // Jobs were pushed in seed order per (policy, scenario); keep it explicit all the same.
        list.sort_by_key(|r| r.seed.wrapping_sub(spec.seed));
    }
    Writer { spec, runs: &runs, files: Vec::new(), warnings: Vec::new() }.write_all(jobs.len())
}

/// Runs `jobs` on `spec.threads` threads; the records come back in job order.
fn run_jobs(spec: &ReportSpec, scenarios: &[Scenario], jobs: &[Job]) -> Result<Vec<EpisodeRecord>, ReportError> {
    type Cache = (Vec<Option<Env>>, PolicyCache);
    let init = || -> Cache { ((0..scenarios.len()).map(|_| None).collect(), PolicyCache::new(&spec.policies)) };
    crate::jobs::run_in_order(
        spec.threads,
        jobs,
        init,
        |job, (envs, policies): &mut Cache| run_job(spec, scenarios, job, envs, policies),
        || ReportError::Invalid("an episode thread panicked".into()),
    )
}

fn run_job(
    spec: &ReportSpec,
    scenarios: &[Scenario],
    job: &Job,
    envs: &mut [Option<Env>],
    policies: &mut PolicyCache,
) -> Result<EpisodeRecord, ReportError> {
    let entry = &spec.policies[job.policy];
    let scenario = &scenarios[job.scenario];
    let env = match &mut envs[job.scenario] {
        Some(env) => env,
        slot => slot.insert(
            Env::new(scenario.clone(), spec.env)
                .map_err(|e| ReportError::Scenario { scenario: scenario.spec.name.clone(), message: e.to_string() })?,
        ),
    };
    let Some(policy) = policies.get(&spec.policies, job.policy)? else {
        return Err(ReportError::Policy { policy: entry.name.clone(), message: "not available".into() });
    };
    run_episode(env, policy, job.seed, job.record).map_err(|e| ReportError::Episode {
        policy: entry.name.clone(),
        scenario: scenario.spec.name.clone(),
        seed: job.seed,
        message: e.to_string(),
    })
}

// ---------------------------------------------------------------------------------------------
// Formatting (one place decides the decimals, so markdown and CSV agree)
// ---------------------------------------------------------------------------------------------

fn f2(x: f64) -> String {
    format!("{x:.2}")
}

/// The paper's figure as printed there: two decimals, one when the second is 0 (1.1, 26.0, 19.75).
fn pf(x: f64) -> String {
    let s = format!("{x:.2}");
    match s.strip_suffix('0') {
        Some(t) => t.to_string(),
        None => s,
    }
}

fn rate(x: f64) -> String {
    format!("{x:.3}")
}

fn position(p: (f64, f64)) -> String {
    format!("({:.1}, {:.1})", p.0, p.1)
}

fn outcome_word(o: Outcome) -> &'static str {
    match o {
        Outcome::Success => "success",
        Outcome::Collision => "collision",
        Outcome::Timeout => "timeout",
        Outcome::Running => "running",
    }
}

fn successes(records: &[EpisodeRecord]) -> usize {
    records.iter().filter(|r| r.outcome == Outcome::Success).count()
}

/// Mean navigation time over the successful records.
fn mean_time(records: &[EpisodeRecord]) -> Option<f64> {
    let t: Vec<f64> = records.iter().filter_map(|r| r.nav_time_s).collect();
    (!t.is_empty()).then(|| t.iter().sum::<f64>() / t.len() as f64)
}

fn mean_path(records: &[EpisodeRecord]) -> Option<f64> {
    (!records.is_empty()).then(|| records.iter().map(|r| r.path_length_m).sum::<f64>() / records.len() as f64)
}

/// A run's legend label: its outcome and time.
pub(crate) fn run_label(prefix: &str, r: &EpisodeRecord) -> String {
    match r.nav_time_s {
        Some(t) => format!("{prefix}: success, {t:.1} s"),
        None => {
            let end = r.trajectory.as_ref().and_then(|t| t.frames.last()).map_or(0.0, |f| f.time);
            format!("{prefix}: {} at {end:.1} s", outcome_word(r.outcome))
        }
    }
}

/// File-name form of a policy name.
pub(crate) fn slug(name: &str) -> String {
    name.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' }).collect()
}

/// The paper's column index for a policy name.
fn paper_column(name: &str) -> Option<usize> {
    match name {
        "social-astar" => Some(SOCIAL_ASTAR),
        "sarl-star" => Some(SARL_STAR),
        "iarl" => Some(IARL),
        _ => None,
    }
}

// ---------------------------------------------------------------------------------------------
// Tables
// ---------------------------------------------------------------------------------------------

/// The rows of Tables 2 and 3, in the paper's order, then ours.
pub const SUMMARY_ROWS: [&str; 8] = [
    "Number of humans",
    "Starting position x_0",
    "Destination x_g",
    "Minimum distance to pedestrians (meters), edge to edge",
    "Minimum distance to pedestrians (meters), centre to centre",
    "Path length (meters)",
    "Navigation time (seconds)",
    "Successful trials (not in the paper)",
];

/// Tables 2 and 3: our column per policy (IARL is not in these tables), the paper's beside
/// Social A* and SARL*.
fn summary_table(paper: &SummaryTable, scenario: usize, spec: &ReportSpec, runs: &Runs) -> Table {
    let sc = &runs.scenarios[scenario];
    let title = format!(
        "Table {}: average performance over {TRIALS} trials in scenario {} ({})",
        paper.table, paper.scenario, paper.scenario_name
    );
    let entries: Vec<(usize, &PolicyEntry)> =
        spec.policies.iter().enumerate().filter(|(_, e)| e.name != "iarl").collect();
    let mut header = vec!["Metric".to_string()];
    for (_, e) in &entries {
        header.push(e.label.clone());
        if paper_column(&e.name).is_some() {
            header.push(format!("{} (paper)", e.label));
        }
    }
    let mut table = Table::new(title, header);
    let humans = sc.spec.crowd.humans.len() + sc.spec.crowd.generator.as_ref().map_or(0, |g| g.count);
    let start = (sc.spec.robot.start[0], sc.spec.robot.start[1]);
    let goal = (sc.spec.robot.goal[0], sc.spec.robot.goal[1]);
    for (row, name) in SUMMARY_ROWS.iter().enumerate() {
        let mut cells = vec![name.to_string()];
        for &(p, e) in &entries {
            let ours = match (&e.status, runs.get(p, scenario)) {
                (PolicyStatus::Available { .. }, Some(recs)) => {
                    let m = Metrics::summarize(&sc.spec.name, &e.name, spec.seed, recs);
                    let na = || "n/a".to_string();
                    match row {
                        0 => humans.to_string(),
                        1 => position(start),
                        2 => position(goal),
                        3 => m.min_distance_m.map_or_else(na, |d| f2(d.mean)),
                        4 => m.min_center_distance_m.map_or_else(na, |d| f2(d.mean)),
                        5 => m.path_length_m.map_or_else(na, |d| f2(d.mean)),
                        6 => m.nav_time_s.map_or_else(|| "no success".to_string(), |d| f2(d.mean)),
                        _ => format!("{}/{}", successes(recs), recs.len()),
                    }
                }
                (PolicyStatus::Unavailable { cell, .. }, _) => cell.clone(),
                _ => String::new(),
            };
            cells.push(ours);
            if let Some(c) = paper_column(&e.name) {
                let col = if c == SOCIAL_ASTAR { &paper.social_astar } else { &paper.sarl_star };
                cells.push(match row {
                    0 => paper.humans.to_string(),
                    1 => position(paper.start),
                    2 => position(paper.goal),
                    3 | 4 => pf(col.min_distance_m),
                    5 => pf(col.path_length_m),
                    6 => pf(col.nav_time_s),
                    _ => "—".to_string(),
                });
            }
        }
        table.push(cells);
    }
    table.notes.push(format!(
        "Ours: the mean over trials 1–{TRIALS} (seeds {}–{}); navigation time over the successful trials, \
         path length and minimum distance over all.",
        spec.seed,
        spec.seed.wrapping_add(TRIALS as u64 - 1)
    ));
    table.notes.push(
        "The paper does not say whether its minimum distance is edge to edge or centre to centre, so its figure \
         stands beside both of ours."
            .into(),
    );
    add_unavailable_notes(&mut table, spec);
    table
}

/// The rows of Tables 4 and 5 after the five trials.
pub const TRIAL_EXTRA_ROWS: [&str; 2] = ["Mean", "Successes (not in the paper)"];
/// The column groups of Tables 4 and 5 (CSV headers are `<group>: <policy>`).
pub const TIME_GROUP: &str = "Time (s)";
pub const PATH_GROUP: &str = "Path length (m)";

/// The Trial and Seed columns and the columns of `group` of a trial table, named by policy
/// alone; `notes` keeps the table's notes. Rows with nothing in the group are dropped (the
/// Successes row has no path lengths).
fn group_of(t: &Table, group: &str, notes: bool) -> Table {
    let prefix = format!("{group}: ");
    let keep: Vec<usize> = (0..t.header.len()).filter(|&i| i < 2 || t.header[i].starts_with(&prefix)).collect();
    let name = |h: &str| h.strip_prefix(&prefix).unwrap_or(h).to_string();
    let mut out = Table::new(format!("{} — {group}", t.title), keep.iter().map(|&i| name(&t.header[i])));
    for row in &t.rows {
        if keep.iter().skip(2).any(|&i| row.get(i).is_some_and(|c| !c.is_empty())) {
            out.push(keep.iter().map(|&i| row.get(i).cloned().unwrap_or_default()));
        }
    }
    if notes {
        out.notes = t.notes.clone();
    }
    out
}

/// Tables 4 and 5: per trial, time then path length, each policy beside the paper's figure.
fn trial_table(paper: &TrialTable, scenario: usize, spec: &ReportSpec, runs: &Runs) -> Table {
    let title = format!(
        "Table {}: navigation time and path length per trial in scenario {} ({})",
        paper.table, paper.scenario, paper.scenario_name
    );
    let mut header = vec!["Trial".to_string(), "Seed".to_string()];
    for group in [TIME_GROUP, PATH_GROUP] {
        for e in &spec.policies {
            header.push(format!("{group}: {}", e.label));
            if paper_column(&e.name).is_some() {
                header.push(format!("{group}: {} (paper)", e.label));
            }
        }
    }
    let mut table = Table::new(title, header);
    for row in 0..TRIALS + TRIAL_EXTRA_ROWS.len() {
        let mut cells = match row {
            r if r < TRIALS => vec![(r + 1).to_string(), spec.seed.wrapping_add(r as u64).to_string()],
            r => vec![TRIAL_EXTRA_ROWS[r - TRIALS].to_string(), String::new()],
        };
        for time in [true, false] {
            for (p, e) in spec.policies.iter().enumerate() {
                if row == TRIALS + 1 && !time {
                    // Successes are counted once, under the times.
                    cells.push(String::new());
                    if paper_column(&e.name).is_some() {
                        cells.push(String::new());
                    }
                    continue;
                }
                let ours = match (&e.status, runs.get(p, scenario)) {
                    (PolicyStatus::Available { .. }, Some(recs)) => match row {
                        r if r < TRIALS => match recs.get(r) {
                            Some(rec) if time => rec.nav_time_s.map_or_else(|| outcome_word(rec.outcome).into(), f2),
                            Some(rec) => f2(rec.path_length_m),
                            None => String::new(),
                        },
                        r if r == TRIALS && time => mean_time(recs).map_or_else(|| "no success".into(), f2),
                        r if r == TRIALS => mean_path(recs).map_or_else(String::new, f2),
                        _ if time => format!("{}/{}", successes(recs), recs.len()),
                        _ => String::new(),
                    },
                    (PolicyStatus::Unavailable { cell, .. }, _) => cell.clone(),
                    _ => String::new(),
                };
                cells.push(ours);
                if let Some(c) = paper_column(&e.name) {
                    let values = if time { &paper.time_s[c] } else { &paper.path_m[c] };
                    cells.push(match row {
                        r if r < TRIALS => f2(values[r]),
                        r if r == TRIALS => f2(paper::mean(values)),
                        _ => "—".to_string(),
                    });
                }
            }
        }
        table.push(cells);
    }
    table.notes.push(format!(
        "Trial i uses seed {} + i − 1. A trial that did not reach the goal shows its outcome instead of a time; \
         its path length is the distance driven until it ended. Mean: the time over the successful trials, the \
         path length over all.",
        spec.seed
    ));
    table.notes.push(
        "The paper's trials are its own Gazebo runs, not our seeds: compare columns, not trial numbers. \
         Its mean row is computed from its five trials."
            .into(),
    );
    add_unavailable_notes(&mut table, spec);
    table
}

fn add_unavailable_notes(table: &mut Table, spec: &ReportSpec) {
    for e in &spec.policies {
        if let PolicyStatus::Unavailable { reason, .. } = &e.status {
            let shown = table.header.iter().any(|h| h == &e.label || h.ends_with(&format!(": {}", e.label)));
            if shown {
                table.notes.push(format!("{} (`{}`): {reason}.", e.label, e.name));
            }
        }
    }
}

/// The header of the circle_crossing summary.
pub const CIRCLE_HEADER: [&str; 10] = [
    "Policy",
    "Episodes",
    "Success",
    "Collision",
    "Timeout",
    "Navigation time (s)",
    "Path length (m)",
    "Minimum distance (m), edge to edge",
    "Minimum distance (m), centre to centre",
    "Discomfort frequency",
];

fn circle_table(spec: &ReportSpec, runs: &Runs) -> Table {
    let s = PAPER_SCENARIOS.len();
    let title = format!(
        "circle_crossing: {} episodes (seeds {}–{}), every policy",
        spec.circle_episodes,
        spec.seed,
        spec.seed.wrapping_add(spec.circle_episodes as u64 - 1)
    );
    let mut table = Table::new(title, CIRCLE_HEADER);
    for (p, e) in spec.policies.iter().enumerate() {
        let mut cells = vec![e.label.clone()];
        match (&e.status, runs.get(p, s)) {
            (PolicyStatus::Available { .. }, Some(recs)) => {
                let m = Metrics::summarize(CIRCLE, &e.name, spec.seed, recs);
                let na = || "n/a".to_string();
                cells.extend([
                    m.episodes.to_string(),
                    rate(m.success_rate),
                    rate(m.collision_rate),
                    rate(m.timeout_rate),
                    m.nav_time_s.map_or_else(|| "no success".into(), |d| f2(d.mean)),
                    m.path_length_m.map_or_else(na, |d| f2(d.mean)),
                    m.min_distance_m.map_or_else(na, |d| f2(d.mean)),
                    m.min_center_distance_m.map_or_else(na, |d| f2(d.mean)),
                    rate(m.discomfort_frequency),
                ]);
            }
            (PolicyStatus::Unavailable { cell, .. }, _) => cells.extend((1..CIRCLE_HEADER.len()).map(|_| cell.clone())),
            _ => {}
        }
        table.push(cells);
    }
    table.notes.push(
        "Rates over all episodes; navigation time over the successful ones; path length and minimum distance \
         (the closest approach of each episode, averaged) over all; discomfort frequency = steps closer than \
         d_c over all steps (CrowdNav's definition)."
            .into(),
    );
    table.notes.push("The paper has no such table: this is CrowdNav's test protocol on our circle_crossing.".into());
    add_unavailable_notes(&mut table, spec);
    table
}

/// Every episode, one row each, at full precision.
fn episodes_table(spec: &ReportSpec, runs: &Runs) -> Table {
    let mut table = Table::new(
        "every episode",
        [
            "policy",
            "scenario",
            "seed",
            "outcome",
            "nav_time_s",
            "path_length_m",
            "min_distance_m",
            "min_center_distance_m",
            "steps",
            "discomfort_steps",
            "discounted_return",
        ],
    );
    for ((p, s), recs) in &runs.records {
        for r in recs {
            let opt = |x: Option<f64>| x.map_or_else(String::new, |v| v.to_string());
            table.push([
                spec.policies[*p].name.clone(),
                runs.scenarios[*s].spec.name.clone(),
                r.seed.to_string(),
                outcome_word(r.outcome).to_string(),
                opt(r.nav_time_s),
                r.path_length_m.to_string(),
                opt(r.min_distance_m),
                opt(r.min_center_distance_m),
                r.steps.to_string(),
                r.discomfort_steps.to_string(),
                r.discounted_return.to_string(),
            ]);
        }
    }
    table
}

// ---------------------------------------------------------------------------------------------
// The issue's quality bar and the verdict on scenario 4
// ---------------------------------------------------------------------------------------------

fn social_astar(spec: &ReportSpec) -> Option<usize> {
    spec.policies.iter().position(|e| e.name == "social-astar" && matches!(e.status, PolicyStatus::Available { .. }))
}

/// Issue 7's bars on the shipped scenarios: circle_crossing's success and collisions, every
/// paper trial a success, paper_s3 fast. The paper's own per-scenario figures follow as
/// reference rows: our scenarios are reconstructions, so they anchor but do not judge.
fn quality_bar(spec: &ReportSpec, runs: &Runs) -> Vec<QualityCheck> {
    let mut out = Vec::new();
    let Some(p) = social_astar(spec) else {
        out.push(QualityCheck {
            scenario: "all".into(),
            criterion: "Social A* runs".into(),
            threshold: "available".into(),
            measured: "not available".into(),
            met: Some(false),
        });
        return out;
    };
    let check = |scenario: &str, criterion: &str, threshold: String, measured: String, met: Option<bool>| {
        QualityCheck { scenario: scenario.into(), criterion: criterion.into(), threshold, measured, met }
    };
    let circle = runs.get(p, PAPER_SCENARIOS.len()).unwrap_or(&[]);
    let m = Metrics::summarize(CIRCLE, "social-astar", spec.seed, circle);
    out.push(check(
        CIRCLE,
        &format!("success over {} episodes", circle.len()),
        format!("≥ {CIRCLE_MIN_SUCCESS:.2}"),
        rate(m.success_rate),
        Some(m.success_rate >= CIRCLE_MIN_SUCCESS),
    ));
    out.push(check(
        CIRCLE,
        "collision rate",
        format!("≤ {CIRCLE_MAX_COLLISION:.2}"),
        rate(m.collision_rate),
        Some(m.collision_rate <= CIRCLE_MAX_COLLISION),
    ));
    for (s, name) in PAPER_SCENARIOS.iter().enumerate() {
        let recs = runs.get(p, s).unwrap_or(&[]);
        let k = successes(recs);
        out.push(check(
            name,
            "every trial succeeds",
            format!("{TRIALS} of {TRIALS}"),
            format!("{k} of {}", recs.len()),
            Some(k == TRIALS && recs.len() == TRIALS),
        ));
    }
    let s3 = runs.get(p, 2).unwrap_or(&[]);
    let t = mean_time(s3);
    out.push(check(
        "paper_s3",
        "mean time",
        format!("≤ {} s", crate::suite::S3_MEAN_TIME),
        t.map_or_else(|| "no success".into(), |t| format!("{t:.2} s")),
        Some(successes(s3) == s3.len() && t.is_some_and(|t| t <= crate::suite::S3_MEAN_TIME)),
    ));
    let longest = s3.iter().try_fold(0.0f64, |m, r| r.nav_time_s.map(|t| m.max(t)));
    out.push(check(
        "paper_s3",
        "longest trial",
        format!("≤ {} s", crate::suite::S3_MAX_TIME),
        longest.map_or_else(|| "a trial failed".into(), |t| format!("{t:.2} s")),
        Some(longest.is_some_and(|t| t <= crate::suite::S3_MAX_TIME)),
    ));
    // The paper's figures, for reference.
    for (s, table) in [(0, paper::TABLE_2), (1, paper::TABLE_3)] {
        let recs = runs.get(p, s).unwrap_or(&[]);
        let m = Metrics::summarize(table.scenario_name, "social-astar", spec.seed, recs);
        let name = table.scenario_name;
        let d = m.min_distance_m.map(|d| d.mean);
        let c = m.min_center_distance_m.map(|d| d.mean);
        out.push(check(
            name,
            "minimum distance, edge to edge / centre to centre (paper)",
            format!("{} m", pf(table.social_astar.min_distance_m)),
            format!(
                "{} / {}",
                d.map_or_else(|| "n/a".into(), |d| format!("{d:.2} m")),
                c.map_or_else(|| "n/a".into(), |d| format!("{d:.2} m"))
            ),
            None,
        ));
        let l = m.path_length_m.map(|d| d.mean);
        out.push(check(
            name,
            "path length (paper)",
            format!("{} m", pf(table.social_astar.path_length_m)),
            l.map_or_else(|| "n/a".into(), |l| format!("{l:.2} m")),
            None,
        ));
        let t = m.nav_time_s.map(|d| d.mean);
        out.push(check(
            name,
            "navigation time (paper)",
            format!("{} s", pf(table.social_astar.nav_time_s)),
            t.map_or_else(|| "no success".into(), |t| format!("{t:.2} s")),
            None,
        ));
    }
    for (s, table) in [(2, paper::TABLE_4), (3, paper::TABLE_5)] {
        let recs = runs.get(p, s).unwrap_or(&[]);
        let paper_mean = paper::mean(&table.time_s[SOCIAL_ASTAR]);
        let t = mean_time(recs);
        out.push(check(
            table.scenario_name,
            &format!("mean time (Table {}'s Social A*)", table.table),
            format!("{paper_mean:.2} s"),
            t.map_or_else(|| "no success".into(), |t| format!("{t:.2} s")),
            None,
        ));
    }
    out
}

fn quality_table(checks: &[QualityCheck]) -> Table {
    let mut t = Table::new(
        "Quality bar (issue 7): Social A* on the shipped scenarios, the paper's figures for reference",
        ["Scenario", "Criterion", "Threshold", "Social A* (ours)", "Result"],
    );
    t.left = t.header.len();
    for c in checks {
        let result = match c.met {
            Some(true) => "met",
            Some(false) => "NOT met",
            None => "—",
        };
        t.push([c.scenario.clone(), c.criterion.clone(), c.threshold.clone(), c.measured.clone(), result.into()]);
    }
    t
}

/// The plain answer to "does Social A* beat SARL* on scenario 4 in time and success?".
fn verdict(spec: &ReportSpec, runs: &Runs) -> String {
    let s4 = 3;
    let sa = spec.policies.iter().position(|e| e.name == "social-astar");
    let sarl = spec.policies.iter().position(|e| e.name == "sarl-star");
    let reason = |i: Option<usize>| match i.map(|i| &spec.policies[i].status) {
        Some(PolicyStatus::Unavailable { reason, .. }) => reason.clone(),
        Some(PolicyStatus::Available { .. }) => "available".into(),
        None => "not in this report".into(),
    };
    let paper_sa = paper::mean(&paper::TABLE_5.time_s[SOCIAL_ASTAR]);
    let paper_sarl = paper::mean(&paper::TABLE_5.time_s[SARL_STAR]);
    let paper_claim = format!(
        "The paper's claim (Table 5): Social A* is quicker in every trial, {paper_sa:.2} s against SARL*'s \
         {paper_sarl:.2} s on average, and both finish all five trials."
    );
    let records = |i: Option<usize>| i.and_then(|i| runs.get(i, s4));
    let (ra, rb) = match (records(sa), records(sarl)) {
        (Some(ra), Some(rb)) => (ra, rb),
        (None, None) => {
            return format!(
                "**Not decided: Social A* is {}, SARL* is {}.** {paper_claim} This report does not check it.",
                reason(sa),
                reason(sarl)
            )
        }
        (Some(_), None) => {
            return format!("**Not decided: SARL* is {}.** {paper_claim} This report does not check it.", reason(sarl))
        }
        (None, Some(_)) => {
            return format!(
                "**Not decided: Social A* is {}.** {paper_claim} This report does not check it.",
                reason(sa)
            )
        }
    };
    let (ka, kb) = (successes(ra), successes(rb));
    let (ta, tb) = (mean_time(ra), mean_time(rb));
    let both: Vec<(f64, f64)> = ra.iter().zip(rb).filter_map(|(x, y)| Some((x.nav_time_s?, y.nav_time_s?))).collect();
    let paired = both.iter().filter(|(p, q)| p < q).count();
    let faster = match (ta, tb) {
        (Some(p), Some(q)) => p < q,
        (Some(_), None) => true,
        _ => false,
    };
    let time_text = match (ta, tb) {
        (Some(p), Some(q)) => format!(
            "mean navigation time {p:.2} s against {q:.2} s over the successful trials; quicker in {paired} of the {} \
             seeds both finished",
            both.len()
        ),
        (Some(p), None) => format!("{p:.2} s against no successful SARL* trial"),
        (None, Some(q)) => format!("no successful Social A* trial against SARL*'s {q:.2} s"),
        (None, None) => "neither reached the goal".into(),
    };
    let success_text = format!("{ka}/{} against {kb}/{} successful trials", ra.len(), rb.len());
    let answer = match (faster, ka.cmp(&kb)) {
        (true, std::cmp::Ordering::Greater) => "**Yes: Social A* beats SARL* on scenario 4 in time and success.**",
        (true, std::cmp::Ordering::Equal) => {
            "**Yes in time; a tie in success: Social A* is quicker than SARL* on scenario 4 and succeeds as often.**"
        }
        (true, std::cmp::Ordering::Less) => {
            "**No: Social A* is quicker than SARL* on scenario 4 but succeeds less often.**"
        }
        (false, std::cmp::Ordering::Less) => "**No: SARL* beats Social A* on scenario 4 in time and success.**",
        (false, _) => "**No: Social A* is not quicker than SARL* on scenario 4.**",
    };
    format!("{answer} Ours: {time_text}; {success_text}. {paper_claim}")
}

// ---------------------------------------------------------------------------------------------
// Writing
// ---------------------------------------------------------------------------------------------

/// The policies that run, with their index.
fn available(spec: &ReportSpec) -> Vec<(usize, &PolicyEntry)> {
    spec.policies.iter().enumerate().filter(|(_, e)| matches!(e.status, PolicyStatus::Available { .. })).collect()
}

struct Writer<'a> {
    spec: &'a ReportSpec,
    runs: &'a Runs,
    files: Vec<PathBuf>,
    warnings: Vec<String>,
}

/// A figure for index.md: file (relative), caption, and whether index.md shows it (else links it).
struct Fig {
    file: String,
    caption: String,
    embed: bool,
}

/// Writes `figs` into index.md: the embedded ones as images, the rest as one line of links.
fn write_figures(md: &mut String, figs: &[Fig]) {
    for f in figs.iter().filter(|f| f.embed) {
        let _ = writeln!(md, "![{}]({})\n\n{}\n", f.caption, f.file, f.caption);
    }
    let links: Vec<String> = figs.iter().filter(|f| !f.embed).map(|f| format!("[{}]({})", f.caption, f.file)).collect();
    if !links.is_empty() {
        let _ = writeln!(md, "More figures: {}.\n", links.join("; "));
    }
}

impl Writer<'_> {
    /// The report's run of the scenario-family suite, under `suite/`.
    fn run_suite(&mut self) -> Result<Option<crate::suite::SuiteOutcome>, ReportError> {
        let spec = self.spec;
        if spec.suite_seeds == 0 {
            return Ok(None);
        }
        let suite = crate::suite::SuiteSpec {
            out: spec.out.join("suite"),
            seeds: spec.suite_seeds,
            families: socialstar_sim::families::ALL.to_vec(),
            threads: spec.threads,
            env: spec.env,
            policies: &spec.policies,
            command: format!("socialstar suite --seeds {} (run by `{}`)", spec.suite_seeds, spec.command),
        };
        let outcome = crate::suite::run_suite(&suite)?;
        self.files.extend(outcome.files.iter().map(|f| PathBuf::from("suite").join(f)));
        Ok(Some(outcome))
    }

    fn write(&mut self, rel: &str, text: &str) -> Result<(), ReportError> {
        let path = self.spec.out.join(rel);
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|source| ReportError::CreateDir {
                path: path.clone(),
                dir: dir.to_path_buf(),
                source,
            })?;
        }
        std::fs::write(&path, text).map_err(|source| ReportError::Write { path, source })?;
        self.files.push(PathBuf::from(rel));
        Ok(())
    }

    /// Writes `stem.md` and `stem.csv`; returns the markdown body (without the heading).
    fn write_table(&mut self, stem: &str, table: &Table) -> Result<String, ReportError> {
        let body = table.markdown();
        self.write(&format!("{stem}.md"), &escape_stars(&format!("# {}\n\n{body}", table.title)))?;
        self.write(&format!("{stem}.csv"), &table.csv()?)?;
        Ok(body)
    }

    /// Tables 4 and 5: one CSV as the paper's table (time, then path length), and in markdown
    /// the two groups as two tables, which stay readable at eleven columns each.
    fn write_trial_table(&mut self, stem: &str, table: &Table) -> Result<String, ReportError> {
        let time = group_of(table, TIME_GROUP, false);
        let path = group_of(table, PATH_GROUP, true);
        let body = format!("Navigation time (s):\n\n{}\nPath length (m):\n\n{}", time.markdown(), path.markdown());
        self.write(&format!("{stem}.md"), &escape_stars(&format!("# {}\n\n{body}", table.title)))?;
        self.write(&format!("{stem}.csv"), &table.csv()?)?;
        Ok(body)
    }

    fn figure_path(&mut self, rel: &str) -> PathBuf {
        self.files.push(PathBuf::from(rel));
        self.spec.out.join(rel)
    }

    /// The trajectory and distance figures of one paper scenario.
    fn scenario_figures(&mut self, s: usize) -> Result<Vec<Fig>, ReportError> {
        let runs = self.runs;
        let sc = &runs.scenarios[s];
        let name = sc.spec.name.clone();
        let (traj_fig, dist_fig) = paper::figures_of(&name);
        let prefix = |n: Option<u8>| n.map_or_else(String::new, |n| format!("fig{n}-"));
        let fig_word = |n: Option<u8>| n.map_or_else(String::new, |n| format!("Fig. {n} — "));
        let mut figs = Vec::new();
        let available = available(self.spec);
        // Every policy, trial 1.
        let first: Vec<(String, &Trajectory)> = available
            .iter()
            .filter_map(|&(p, e)| {
                let r = runs.get(p, s)?.first()?;
                Some((run_label(&e.label, r), r.trajectory.as_ref()?))
            })
            .collect();
        let file = format!("figures/{}{name}-trajectories.svg", prefix(traj_fig));
        let caption = format!(
            "{}{name}: every policy, trial 1 (seed {}): robot paths with discs and local goals (×) at the time \
             marks, the A* plan (dashed), pedestrians coloured by time",
            fig_word(traj_fig),
            self.spec.seed
        );
        let title = format!("{}{name}: every policy, trial 1 (seed {})", fig_word(traj_fig), self.spec.seed);
        trajectories_svg(&self.figure_path(&file), &title, sc, &first)?;
        figs.push(Fig { file, caption, embed: true });
        // index.md shows what the paper shows (every trial of Social A* and SARL* in Figs. 9 and 11,
        // their distances in Figs. 6 and 8) and links the rest, so that it stays readable.
        let papers = |e: &PolicyEntry| paper_column(&e.name).is_some();
        // Each policy's five trials.
        for &(p, e) in &available {
            let Some(recs) = runs.get(p, s) else { continue };
            let trials: Vec<(String, &Trajectory)> = recs
                .iter()
                .enumerate()
                .filter_map(|(i, r)| {
                    Some((run_label(&format!("trial {} (seed {})", i + 1, r.seed), r), r.trajectory.as_ref()?))
                })
                .collect();
            let file = format!("figures/{}{name}-{}-trials.svg", prefix(traj_fig), slug(&e.name));
            let caption = format!("{}{name}: {}, all {} trials", fig_word(traj_fig), e.label, trials.len());
            trajectories_svg(&self.figure_path(&file), &caption, sc, &trials)?;
            figs.push(Fig { file, caption, embed: traj_fig.is_some() && dist_fig.is_none() && papers(e) });
        }
        // Distances over time: each policy alone (one line per pedestrian, as Figs. 6a/6b), then
        // the nearest pedestrian for every policy.
        for &(p, e) in &available {
            let Some(r) = runs.get(p, s).and_then(|r| r.first()) else { continue };
            let Some(t) = r.trajectory.as_ref() else { continue };
            let file = format!("figures/{}{name}-distances-{}.svg", prefix(dist_fig), slug(&e.name));
            let caption =
                format!("{}{name}: {}, distance to each pedestrian over time, trial 1", fig_word(dist_fig), e.label);
            distances_svg(&self.figure_path(&file), &caption, &[(run_label(&e.label, r), t)])?;
            figs.push(Fig { file, caption, embed: dist_fig.is_some() && papers(e) });
        }
        let file = format!("figures/{name}-nearest-distance.svg");
        let caption = format!("{name}: distance to the nearest pedestrian over time, every policy, trial 1");
        distances_svg(&self.figure_path(&file), &caption, &first)?;
        figs.push(Fig { file, caption, embed: true });
        Ok(figs)
    }

    /// The start-position sweep on paper_s1: per policy a heat map, and one table of the range
    /// of success over the grid (with every cell in the CSV).
    fn start_sweep(&mut self) -> Result<Option<(Table, Vec<Fig>)>, ReportError> {
        let spec = self.spec;
        if spec.sweep_layouts == 0 {
            return Ok(None);
        }
        let (xs, ys) = crate::sweep::default_grid();
        let sweep = crate::sweep::SweepSpec {
            policies: &spec.policies,
            env: spec.env,
            threads: spec.threads,
            layouts: spec.sweep_layouts,
            xs,
            ys,
        };
        let results = crate::sweep::run_sweep(&sweep)?;
        let mut summary = Table::new(
            "Success over the start grid of paper_s1",
            ["Policy", "Lowest cell", "Highest cell", "Mean over cells", "Mean time (s)", "Paper (Social A*)"],
        );
        let mut cells_csv = Table::new(
            "start sweep cells",
            ["policy", "x", "y", "episodes", "successes", "collisions", "mean time (s)"],
        );
        let mut figs = Vec::new();
        let scenario = &self.runs.scenarios[0];
        for (p, cells) in &results {
            let e = &spec.policies[*p];
            let rates: Vec<f64> = cells.iter().filter_map(|c| c.success_rate()).collect();
            let (lo, hi) = rates.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), r| (l.min(*r), h.max(*r)));
            let mean = paper::mean(&rates);
            let times: Vec<f64> = cells.iter().filter_map(|c| c.mean_time_s).collect();
            let time = if times.is_empty() {
                "n/a".into()
            } else {
                let (a, b) = times.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), t| (l.min(*t), h.max(*t)));
                format!("{a:.1}–{b:.1}")
            };
            let pct = |x: f64| if x.is_finite() { format!("{:.0}%", 100.0 * x) } else { "n/a".into() };
            let paper = if e.name == "social-astar" { "71%–96%, 18–28 s" } else { "" };
            summary.push([e.label.clone(), pct(lo), pct(hi), pct(mean), time, paper.into()]);
            for c in cells {
                cells_csv.push([
                    e.name.clone(),
                    format!("{:.2}", c.x),
                    format!("{:.2}", c.y),
                    c.episodes.to_string(),
                    c.successes.to_string(),
                    c.collisions.to_string(),
                    c.mean_time_s.map_or("".into(), |t| format!("{t:.2}")),
                ]);
            }
            let file = format!("figures/paper_s1-start-sweep-{}.svg", slug(&e.name));
            let caption = format!("paper_s1: {}'s success from each start position", e.label);
            crate::start_sweep_svg(&self.figure_path(&file), &caption, scenario, cells, crate::sweep::GRID_STEP)?;
            figs.push(Fig { file, caption, embed: e.name == "social-astar" || e.name == "sfm" });
        }
        self.write("start_sweep.md", &escape_stars(&format!("# {}\n\n{}", summary.title, summary.markdown())))?;
        self.write("start_sweep.csv", &cells_csv.csv()?)?;
        Ok(Some((summary, figs)))
    }

    fn circle_figure(&mut self) -> Result<Fig, ReportError> {
        let runs = self.runs;
        let s = PAPER_SCENARIOS.len();
        let first: Vec<(String, &Trajectory)> = available(self.spec)
            .iter()
            .filter_map(|&(p, e)| {
                let r = runs.get(p, s)?.first()?;
                Some((run_label(&e.label, r), r.trajectory.as_ref()?))
            })
            .collect();
        let file = "figures/circle_crossing-trajectories.svg".to_string();
        let caption = format!("circle_crossing: every policy, seed {}", self.spec.seed);
        trajectories_svg(&self.figure_path(&file), &caption, &runs.scenarios[s], &first)?;
        Ok(Fig { file, caption, embed: true })
    }

    /// Fig. 4 for each available learned policy whose training log is beside its model.
    fn reward_curves(&mut self) -> Result<(Vec<Fig>, Vec<String>), ReportError> {
        let mut figs = Vec::new();
        let mut notes = Vec::new();
        let learned: Vec<(String, String, ModelInfo)> = self
            .spec
            .policies
            .iter()
            .filter_map(|e| match &e.status {
                PolicyStatus::Available { model: Some(m), .. } => Some((e.name.clone(), e.label.clone(), m.clone())),
                _ => None,
            })
            .collect();
        for (name, label, model) in learned {
            let Some((path, shown)) = &model.train_log else {
                notes.push(format!("{label}: no train_log.csv beside {}, so no reward curve.", model.shown));
                continue;
            };
            let rows = match train_log::read(path) {
                Ok(rows) => rows,
                Err(e) => {
                    let msg = format!("{label}: the training log {shown} could not be read ({e}), so no reward curve.");
                    self.warnings.push(msg.clone());
                    notes.push(msg);
                    continue;
                }
            };
            let pts: Vec<(f64, f64)> = rows.iter().map(|r| (r.episodes as f64, r.mean_return)).collect();
            let file = format!("figures/fig4-reward-curve-{}.svg", slug(&name));
            let caption =
                format!("Fig. 4 — {label}: training reward curve (mean return over the log window) from {shown}");
            curve_svg(
                &self.figure_path(&file),
                &format!("Fig. 4 — {label}: training reward curve"),
                "episode",
                "mean return (log window)",
                &[(format!("{label}, {}", model.shown), pts)],
            )?;
            figs.push(Fig { file, caption, embed: true });
        }
        Ok((figs, notes))
    }

    fn write_metrics(&mut self) -> Result<(), ReportError> {
        let runs = self.runs;
        for ((p, s), recs) in &runs.records {
            let e = &self.spec.policies[*p];
            let sc = &runs.scenarios[*s].spec.name;
            let m = Metrics::summarize(sc, &e.name, self.spec.seed, recs);
            let json = serde_json::to_string_pretty(&m).map_err(|err| ReportError::Table {
                table: format!("metrics of {} on {sc}", e.name),
                message: err.to_string(),
            })?;
            self.write(&format!("metrics/{sc}/{}.json", slug(&e.name)), &(json + "\n"))?;
        }
        Ok(())
    }

    fn write_all(mut self, episodes: usize) -> Result<ReportOutcome, ReportError> {
        let spec = self.spec;
        let runs = self.runs;
        let t2 = summary_table(&paper::TABLE_2, 0, spec, runs);
        let t3 = summary_table(&paper::TABLE_3, 1, spec, runs);
        let t4 = trial_table(&paper::TABLE_4, 2, spec, runs);
        let t5 = trial_table(&paper::TABLE_5, 3, spec, runs);
        let tc = circle_table(spec, runs);
        let mut quality = quality_bar(spec, runs);
        let suite = self.run_suite()?;
        if let Some(s) = suite.as_ref().filter(|s| !s.bars.is_empty()) {
            let met = s.bars.iter().filter(|b| b.met).count();
            quality.insert(
                0,
                QualityCheck {
                    scenario: "scenario families".into(),
                    criterion: "every bar of the suite (suite/suite.md)".into(),
                    threshold: format!("{} of {}", s.bars.len(), s.bars.len()),
                    measured: format!("{met} of {}", s.bars.len()),
                    met: Some(met == s.bars.len()),
                },
            );
        }
        let tq = quality_table(&quality);
        let verdict = verdict(spec, runs);

        let md2 = self.write_table("table2", &t2)?;
        let md3 = self.write_table("table3", &t3)?;
        let md4 = self.write_trial_table("table4", &t4)?;
        let md5 = self.write_trial_table("table5", &t5)?;
        let mdc = self.write_table("circle_crossing", &tc)?;
        let mdq = self.write_table("quality_bar", &tq)?;
        let episodes_csv = episodes_table(spec, runs).csv()?;
        self.write("episodes.csv", &episodes_csv)?;
        self.write_metrics()?;
        let mut scenario_figs = Vec::new();
        for s in 0..PAPER_SCENARIOS.len() {
            scenario_figs.push(self.scenario_figures(s)?);
        }
        let circle_fig = self.circle_figure()?;
        let sweep = self.start_sweep()?;
        let (curves, curve_notes) = self.reward_curves()?;

        let mut md = String::new();
        let _ = writeln!(md, "# The paper's evaluation, on our implementations\n");
        let _ = writeln!(
            md,
            "Social A* (§5 of the paper, Tables 2–5 and Figs. 4–11) against its baselines, each of our figures \
             beside the paper's. Made by\n\n```sh\n{}\n```\n",
            spec.command
        );
        let last = spec.seed.wrapping_add(TRIALS as u64 - 1);
        let _ = writeln!(
            md,
            "Every policy ran {TRIALS} trials (seeds {}–{last}) on each of `paper_s1` … `paper_s4` and {} episodes \
             (seeds {}–{}) on `circle_crossing`. The same command and seed write the same bytes. The paper ran its \
             scenarios in Gazebo with its own pedestrians; ours are reconstructions from its text (SPEC §3), so its \
             figures are an anchor, not a target to match exactly.\n",
            spec.seed,
            spec.circle_episodes,
            spec.seed,
            spec.seed.wrapping_add(spec.circle_episodes as u64 - 1)
        );
        let _ = writeln!(md, "## Policies\n");
        let mut tp = Table::new("policies", ["Policy", "Name", "Status", "Model"]);
        tp.left = tp.header.len();
        for e in &spec.policies {
            let (status, model) = match &e.status {
                PolicyStatus::Available { model: Some(m), .. } => (
                    "runs".to_string(),
                    match &m.summary {
                        Some(s) => format!("{} ({s})", m.shown),
                        None => m.shown.clone(),
                    },
                ),
                PolicyStatus::Available { model: None, .. } => ("runs".to_string(), "— (not learned)".to_string()),
                PolicyStatus::Unavailable { reason, .. } => (reason.clone(), "—".to_string()),
            };
            tp.push([e.label.clone(), format!("`{}`", e.name), status, model]);
        }
        md.push_str(&tp.markdown());
        let _ = writeln!(
            md,
            "\n`orca` and `sfm` drive the robot with a crowd model toward the A* local goal; `astar-follow` follows \
             the A* path with no social awareness. IARL's columns in Tables 4–5 show the paper's figures only.\n"
        );
        let _ = writeln!(md, "## Does Social A* beat SARL* on scenario 4 (the wall)?\n\n{verdict}\n");
        let _ = writeln!(md, "## {}\n\n{mdq}", tq.title);
        let _ = writeln!(
            md,
            "Bars from issue 7. The paper's per-scenario figures are shown for reference: our scenarios are \
             reconstructions from its text, so they anchor the comparison but are not each a bar.\n"
        );
        if let Some(s) = &suite {
            let _ = writeln!(
                md,
                "## Scenario families (`socialstar suite`)\n\n{} test layouts per family, every policy on the same \
                 layouts; the full tables, every metric and a trajectory figure per family are in \
                 [suite/suite.md](suite/suite.md).\n\n{}\n{}",
                spec.suite_seeds, s.summary_markdown, s.bars_markdown
            );
        }
        let _ = writeln!(md, "## How to read the figures\n");
        let _ = writeln!(
            md,
            "- Minimum distance: the closest approach in an episode, robot edge to pedestrian edge (`min_distance_m`) \
             and centre to centre (`min_center_distance_m`), averaged over the trials.\n\
             - Navigation time: over the trials that reached the goal; a trial that did not shows its outcome.\n\
             - Trajectory figures: each robot path in its own colour, with the robot disc and heading at the time \
             marks and the local goal (×) there; the A* plan at the start dashed; pedestrians light → dark with \
             time; obstacles grey.\n"
        );
        let tables = [(&t2, md2), (&t3, md3), (&t4, md4), (&t5, md5)];
        for (s, ((t, tmd), figs)) in tables.into_iter().zip(&scenario_figs).enumerate() {
            let stem = format!("table{}", s + 2);
            let _ = writeln!(md, "## {}\n\n{tmd}\n([{stem}.md]({stem}.md), [{stem}.csv]({stem}.csv))\n", t.title);
            write_figures(&mut md, figs);
        }
        let _ = writeln!(
            md,
            "## {}\n\n{mdc}\n([circle_crossing.md](circle_crossing.md), [circle_crossing.csv](circle_crossing.csv))\n",
            tc.title
        );
        let _ = writeln!(md, "![{}]({})\n\n{}\n", circle_fig.caption, circle_fig.file, circle_fig.caption);
        if let Some((table, figs)) = &sweep {
            let _ = writeln!(
                md,
                "## Start-position sweep (paper_s1)\n\nThe paper reports that Social A*'s success \"varied between 71% \
                 and 96%\" with the robot's starting position. Here every policy starts from each point of a grid \
                 around paper_s1's start (facing its goal at (0, −8)), {} episodes per point on the jittered paper_s1 \
                 layouts of the suite.\n\n{}\n([start_sweep.md](start_sweep.md), [start_sweep.csv](start_sweep.csv))\n",
                spec.sweep_layouts,
                table.markdown()
            );
            write_figures(&mut md, figs);
        }
        let _ = writeln!(md, "## Training reward curves (Fig. 4)\n");
        if curves.is_empty() && curve_notes.is_empty() {
            let _ = writeln!(md, "No learned policy ran, so there is no training log to draw.\n");
        }
        for f in &curves {
            let _ = writeln!(md, "![{}]({})\n\n{}\n", f.caption, f.file, f.caption);
        }
        for n in &curve_notes {
            let _ = writeln!(md, "- {n}");
        }
        if !curve_notes.is_empty() {
            md.push('\n');
        }
        let _ = writeln!(
            md,
            "The two learned policies are trained on different rewards (Social A*: Eq. 9; SARL*: CrowdNav's), \
             so their curves are drawn apart and their scales are not comparable.\n"
        );
        let _ = writeln!(md, "## Files\n");
        let _ = writeln!(
            md,
            "- `table2` … `table5`, `circle_crossing`, `quality_bar`: each table as `.md` and `.csv`.\n\
             - `episodes.csv`: every episode at full precision.\n\
             - `metrics/<scenario>/<policy>.json`: metrics.json (SPEC §5) of each policy on each scenario, as \
             `socialstar eval` writes it for the same seeds.\n\
             - `figures/`: every figure above, as SVG.\n\
             \nAsk one row of a running cluster's evaluator, e.g. `socialstar query --connect EP eval --scenario \
             paper_s4 --policy social-astar --episodes {TRIALS} --seed {}`.",
            spec.seed
        );
        self.write("index.md", &escape_stars(&md))?;
        let files = std::mem::take(&mut self.files);
        Ok(ReportOutcome { files, episodes, verdict, quality, warnings: self.warnings })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use socialstar_sim::policy::baseline;

    /// The baselines, with the learned policies shown as unavailable (this crate cannot load
    /// them; tests/report.rs runs the binary with the shipped models).
    fn spec(out: &Path, threads: usize) -> ReportSpec {
        let env = EnvConfig::default();
        let unavailable = |name: &str, label: &str, cell: &str, reason: &str| PolicyEntry {
            name: name.into(),
            label: label.into(),
            status: PolicyStatus::Unavailable { cell: cell.into(), reason: reason.into() },
        };
        let mut policies = vec![
            unavailable("social-astar", "Social A*", "not available", "not available (test)"),
            unavailable("sarl-star", "SARL*", "not available", "not available (no model shipped)"),
            unavailable("iarl", "IARL", "not built", "reserved, not built in this version"),
        ];
        for (name, label) in [("orca", "ORCA"), ("sfm", "SFM"), ("astar-follow", "A* follow")] {
            let factory: PolicyFactory =
                Box::new(move || baseline(name, env.orca, env.sfm).ok_or_else(|| format!("no baseline `{name}`")));
            policies.push(PolicyEntry {
                name: name.into(),
                label: label.into(),
                status: PolicyStatus::Available { factory, model: None },
            });
        }
        ReportSpec {
            out: out.to_path_buf(),
            seed: 0,
            circle_episodes: 3,
            threads,
            env,
            policies,
            suite_seeds: 2,
            sweep_layouts: 0,
            command: "socialstar report --circle-episodes 3".into(),
        }
    }

    fn read_all(dir: &Path, files: &[PathBuf]) -> Vec<(PathBuf, Vec<u8>)> {
        files.iter().map(|f| (f.clone(), std::fs::read(dir.join(f)).unwrap())).collect()
    }

    #[test]
    fn report_has_the_papers_layout_and_does_not_depend_on_threads() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("a"), dir.path().join("b"));
        let one = write_report(&spec(&a, 1)).unwrap();
        let two = write_report(&spec(&b, 2)).unwrap();
        assert_eq!(one.files, two.files);
        assert_eq!(read_all(&a, &one.files), read_all(&b, &two.files));
        assert_eq!(one.episodes, 3 * (4 * TRIALS + 3));

        let table2 = std::fs::read_to_string(a.join("table2.csv")).unwrap();
        assert!(table2.starts_with("Metric,Social A*,Social A* (paper),SARL*,SARL* (paper),ORCA,SFM,A* follow\n"));
        let mut reader = csv::Reader::from_reader(table2.as_bytes());
        let rows: Vec<String> = reader.records().map(|r| r.unwrap()[0].to_string()).collect();
        assert_eq!(rows, SUMMARY_ROWS);
        assert!(table2.contains(
            "\"Minimum distance to pedestrians (meters), edge to edge\",not available,1.1,not available,0.87,"
        ));
        let table5 = std::fs::read_to_string(a.join("table5.csv")).unwrap();
        let header = table5.lines().next().unwrap();
        assert!(header.starts_with("Trial,Seed,Time (s): Social A*,Time (s): Social A* (paper),Time (s): SARL*,"));
        assert!(
            header.contains("Time (s): IARL,Time (s): IARL (paper),Time (s): ORCA,Time (s): SFM,Time (s): A* follow,")
        );
        assert!(header.ends_with("Path length (m): ORCA,Path length (m): SFM,Path length (m): A* follow"));
        assert!(table5.contains("\n1,0,not available,19.20,not available,24.10,not built,60.52,"));
        let index = std::fs::read_to_string(a.join("index.md")).unwrap();
        assert!(index.contains("not available (no model shipped)"), "{index}");
        assert!(index.contains("reserved, not built in this version"));
        assert!(
            index.contains(
                "**Not decided: Social A\\* is not available (test), SARL\\* is not available (no model shipped).**"
            ),
            "{index}"
        );
        assert!(!index.contains(&dir.path().display().to_string()), "the output folder leaks into index.md");
        for f in &one.files {
            let rel = f.display().to_string();
            if rel.starts_with("figures/") {
                assert!(index.contains(&rel), "{rel} is not in index.md");
            }
        }
    }

    fn record(seed: u64, time: Option<f64>) -> EpisodeRecord {
        EpisodeRecord {
            seed,
            outcome: if time.is_some() { Outcome::Success } else { Outcome::Collision },
            nav_time_s: time,
            path_length_m: 8.0,
            min_distance_m: Some(0.5),
            min_center_distance_m: Some(1.1),
            steps: 80,
            discomfort_steps: 0,
            discounted_return: 0.0,
            total_reward: 0.0,
            shortest_path_m: 8.0,
            spl: if time.is_some() { 1.0 } else { 0.0 },
            personal_space_steps: 80,
            stopped_steps: 0,
            stopped_s: 0.0,
            path_irregularity: Some(0.0),
            trajectory: None,
        }
    }

    /// The verdict on scenario 4 for Social A* and SARL* trials with these times (None: failed).
    fn verdict_for(sa: [Option<f64>; 5], sarl: [Option<f64>; 5]) -> String {
        let dir = tempfile::tempdir().unwrap();
        let mut spec = spec(dir.path(), 1);
        for e in &mut spec.policies[..2] {
            let factory: PolicyFactory = Box::new(|| Err("not run in this test".into()));
            e.status = PolicyStatus::Available { factory, model: None };
        }
        let mut runs = Runs { scenarios: Vec::new(), records: BTreeMap::new() };
        for (p, times) in [(0, sa), (1, sarl)] {
            runs.records.insert((p, 3), times.iter().enumerate().map(|(i, t)| record(i as u64, *t)).collect());
        }
        verdict(&spec, &runs)
    }

    #[test]
    fn the_verdict_says_plainly_who_wins_on_scenario_4() {
        let all = |t: f64| [Some(t); 5];
        let v = verdict_for(all(18.0), all(30.0));
        assert!(v.starts_with("**Yes in time; a tie in success"), "{v}");
        assert!(v.contains("18.00 s against 30.00 s") && v.contains("quicker in 5 of the 5 seeds"), "{v}");
        let v = verdict_for(all(18.0), [Some(30.0), None, None, Some(25.0), None]);
        assert!(v.starts_with("**Yes: Social A* beats SARL* on scenario 4 in time and success.**"), "{v}");
        assert!(v.contains("5/5 against 2/5"), "{v}");
        let v = verdict_for(all(30.0), all(18.0));
        assert!(v.starts_with("**No: Social A* is not quicker"), "{v}");
        let v = verdict_for([Some(30.0), None, None, None, None], all(18.0));
        assert!(v.starts_with("**No: SARL* beats Social A*"), "{v}");
        let v = verdict_for([Some(10.0), None, None, None, None], all(18.0));
        assert!(v.starts_with("**No: Social A* is quicker than SARL* on scenario 4 but succeeds less often"), "{v}");
        let v = verdict_for([None; 5], [None; 5]);
        assert!(v.starts_with("**No") && v.contains("neither reached the goal"), "{v}");
    }

    #[test]
    fn the_quality_bar_compares_with_the_issues_thresholds() {
        let dir = tempfile::tempdir().unwrap();
        let mut spec = spec(dir.path(), 1);
        let factory: PolicyFactory = Box::new(|| Err("not run in this test".into()));
        spec.policies[0].status = PolicyStatus::Available { factory, model: None };
        let mut runs = Runs { scenarios: Vec::new(), records: BTreeMap::new() };
        for s in 0..4 {
            let mut recs: Vec<EpisodeRecord> = (0..5).map(|i| record(i, Some(17.0))).collect();
            if s == 2 {
                recs[1].nav_time_s = Some(26.0); // one paper_s3 trial over 25 s
            }
            if s == 3 {
                recs[4] = record(4, None); // one paper_s4 trial fails
            }
            runs.records.insert((0, s), recs);
        }
        // circle_crossing: 96 of 100 succeed, 3 collide.
        let circle: Vec<EpisodeRecord> = (0..100).map(|i| record(i, (i >= 4).then_some(12.0))).collect();
        let mut circle = circle;
        circle[3].outcome = Outcome::Timeout;
        runs.records.insert((0, 4), circle);
        let q = quality_bar(&spec, &runs);
        let met = |scenario: &str, criterion: &str| {
            q.iter().find(|c| c.scenario == scenario && c.criterion.starts_with(criterion)).and_then(|c| c.met)
        };
        assert_eq!(met("circle_crossing", "success"), Some(true), "0.96 ≥ 0.95");
        assert_eq!(met("circle_crossing", "collision"), Some(true), "0.03 ≤ 0.03");
        assert_eq!(met("paper_s1", "every trial"), Some(true));
        assert_eq!(met("paper_s4", "every trial"), Some(false));
        assert_eq!(met("paper_s3", "mean time"), Some(true), "18.8 s ≤ 22 s");
        assert_eq!(met("paper_s3", "longest trial"), Some(false), "26 s > 25 s");
        // The paper's figures are references, never bars.
        assert_eq!(met("paper_s1", "minimum distance"), None);
        assert_eq!(met("paper_s1", "path length (paper)"), None);
        let table = quality_table(&q).markdown();
        assert!(table.contains("| NOT met |") && table.contains("| met |"), "{table}");
    }

    #[test]
    fn paper_figures_print_as_in_the_paper() {
        assert_eq!(pf(1.1), "1.1");
        assert_eq!(pf(26.0), "26.0");
        assert_eq!(pf(19.75), "19.75");
        assert_eq!(pf(0.87), "0.87");
        assert_eq!(f2(18.9), "18.90");
        assert_eq!(slug("a/b c"), "a_b_c");
        assert_eq!(position((0.0, -8.0)), "(0.0, -8.0)");
    }
}
