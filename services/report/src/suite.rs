//! The scenario-family benchmark: what `socialstar suite` runs and writes, and what
//! `socialstar report` summarises.
//!
//! Every available policy runs the same `seeds` test layouts of every family
//! ([`socialstar_sim::families`]): layout i of a family is drawn from the family's test split
//! and its episode uses seed i, so all policies meet the same walls and the same crowd (the
//! robot is invisible to it). From the episode records come, per family and policy, the
//! success, collision and timeout rates, time, path length, SPL, minimum distance, discomfort
//! frequency, personal-space compliance, time stopped and path irregularity
//! ([`socialstar_sim::eval::Metrics`]), and for `social-astar` its bars against the
//! non-learned baselines ([`bars`]).
//!
//! Written under `out`: `suite.md` (the bars, then one table per family), `suite.csv` (one row
//! per family and policy), `bars.csv`, `metrics/<family>/<policy>.json` and one trajectory
//! figure per family (`figures/suite-<family>.svg`: every policy on the first layout). As for the
//! report, the files depend only on the command, never on the thread count or the clock.

use std::path::PathBuf;

use socialstar_sim::env::{Env, EnvConfig};
use socialstar_sim::eval::{EpisodeRecord, Metrics, Trajectory};
use socialstar_sim::families::{Family, Split, Spread};
use socialstar_sim::scenario::Scenario;

use crate::comparison::{available, rate, run_label, slug, time_or_no_success, PolicyEntry, PolicyStatus};
use crate::error::ReportError;
use crate::jobs::{run_with_policies, PolicyCache};
use crate::table::{escape_stars, Table};
use crate::trajectories_svg;

/// Test layouts per family by default.
pub const DEFAULT_SEEDS: usize = 100;
/// The most layouts per family a suite runs.
pub const MAX_SEEDS: usize = 100_000;
/// The learned policy the bars judge.
pub const JUDGED: &str = "social-astar";
/// The non-learned baselines it is judged against.
pub const BASELINES: [&str; 3] = ["sfm", "orca", "astar-follow"];
/// Bar: success at least this on every family.
pub const MIN_SUCCESS: f64 = 0.95;
/// Bar: mean time at most this times the best baseline's…
pub const TIME_FACTOR: f64 = 1.15;
/// …where that baseline succeeds at least this often.
pub const TIME_BAR_SUCCESS: f64 = 0.9;
/// paper_s3: mean time at most this (s)…
pub const S3_MEAN_TIME: f64 = 22.0;
/// …and no trial longer than this (s).
pub const S3_MAX_TIME: f64 = 25.0;

/// What to run.
pub struct SuiteSpec<'a> {
    pub out: PathBuf,
    /// Test layouts per family (seeds 0 … seeds − 1 of the test split).
    pub seeds: usize,
    pub families: Vec<Family>,
    pub threads: usize,
    pub env: EnvConfig,
    pub policies: &'a [PolicyEntry],
    /// The command that makes the same suite, for suite.md.
    pub command: String,
}

/// One bar of one family.
#[derive(Debug, Clone, PartialEq)]
pub struct Bar {
    pub family: String,
    pub criterion: String,
    pub threshold: String,
    pub measured: String,
    pub met: bool,
}

/// What a suite run produced.
pub struct SuiteOutcome {
    /// Files written, relative to `out`.
    pub files: Vec<PathBuf>,
    /// Episodes run.
    pub episodes: usize,
    /// The bars of `social-astar` (empty when it did not run).
    pub bars: Vec<Bar>,
    /// Per family, the metrics of each policy in `spec.policies` order (`None`: not run).
    pub results: Vec<(Family, Vec<Option<Metrics>>)>,
    /// The bars as markdown, for the report's index.
    pub bars_markdown: String,
    /// One line per family, success (and time) of every policy, as markdown.
    pub summary_markdown: String,
}

/// One layout: every available policy runs it.
struct Job {
    family: usize,
    index: u64,
}

/// Runs the suite and writes its files.
pub fn run_suite(spec: &SuiteSpec<'_>) -> Result<SuiteOutcome, ReportError> {
    if spec.seeds == 0 || spec.seeds > MAX_SEEDS {
        return Err(ReportError::Invalid(format!("seeds per family must be in 1..={MAX_SEEDS}, got {}", spec.seeds)));
    }
    if spec.families.is_empty() {
        return Err(ReportError::Invalid("no family to run".into()));
    }
    let running = available(spec.policies);
    if running.is_empty() {
        return Err(ReportError::Invalid("no policy to run".into()));
    }
    let jobs: Vec<Job> = (0..spec.families.len())
        .flat_map(|family| (0..spec.seeds as u64).map(move |index| Job { family, index }))
        .collect();
    let per_layout = run_with_policies(spec.threads, &jobs, spec.policies, "suite", |job, policies| {
        run_layout(spec, &running, job, policies)
    })?;
    // Regroup: family → policy → records in seed order (jobs are in that order already).
    let mut results = Vec::new();
    let mut first_layouts = Vec::new();
    let mut records: Vec<Vec<Vec<EpisodeRecord>>> = vec![vec![Vec::new(); spec.policies.len()]; spec.families.len()];
    for (job, (scenario, recs)) in jobs.iter().zip(per_layout) {
        if job.index == 0 {
            first_layouts.push(scenario);
        }
        for (p, r) in running.iter().zip(recs) {
            records[job.family][*p].push(r);
        }
    }
    for (f, family) in spec.families.iter().enumerate() {
        let metrics = (0..spec.policies.len())
            .map(|p| {
                running
                    .contains(&p)
                    .then(|| Metrics::summarize(&family.name(), &spec.policies[p].name, 0, &records[f][p]))
            })
            .collect();
        results.push((*family, metrics));
    }
    let bars = bars(spec, &results);
    let mut w = Writer { spec, files: Vec::new() };
    w.write_metrics(&results)?;
    w.write_figures(&first_layouts, &records)?;
    let bars_markdown = bars_table(&bars).markdown();
    let summary_markdown = summary_table(spec, &results).markdown();
    w.write_tables(&results, &bars)?;
    Ok(SuiteOutcome {
        files: w.files,
        episodes: jobs.len() * running.len(),
        bars,
        results,
        bars_markdown,
        summary_markdown,
    })
}

/// Runs every available policy on one layout; keeps the trajectories of the first layout.
fn run_layout(
    spec: &SuiteSpec<'_>,
    running: &[usize],
    job: &Job,
    policies: &mut PolicyCache,
) -> Result<(Scenario, Vec<EpisodeRecord>), ReportError> {
    let family = spec.families[job.family];
    let name = family.name();
    let bad_scenario = |message: String| ReportError::Scenario { scenario: format!("{name} #{}", job.index), message };
    let scenario = family.scenario(Split::Test, job.index, Spread::Test).map_err(|e| bad_scenario(e.to_string()))?;
    let mut env = Env::new(scenario.clone(), spec.env).map_err(|e| bad_scenario(e.to_string()))?;
    let mut out = Vec::with_capacity(running.len());
    for &p in running {
        out.extend(policies.run_episode(spec.policies, p, &mut env, &name, job.index, job.index == 0)?);
    }
    Ok((scenario, out))
}

/// The best non-learned baseline of a family: the highest success, then the shortest time.
fn best_baseline<'m>(spec: &SuiteSpec<'_>, metrics: &'m [Option<Metrics>]) -> Option<(usize, &'m Metrics)> {
    let time = |m: &Metrics| m.nav_time_s.map_or(f64::INFINITY, |t| t.mean);
    spec.policies
        .iter()
        .enumerate()
        .filter(|(_, e)| BASELINES.contains(&e.name.as_str()))
        .filter_map(|(p, _)| Some((p, metrics[p].as_ref()?)))
        .min_by(|(_, a), (_, b)| b.success_rate.total_cmp(&a.success_rate).then(time(a).total_cmp(&time(b))))
}

/// The bars for `social-astar` on every family (none if it did not run).
pub fn bars(spec: &SuiteSpec<'_>, results: &[(Family, Vec<Option<Metrics>>)]) -> Vec<Bar> {
    let Some(judged) = spec.policies.iter().position(|e| e.name == JUDGED) else { return Vec::new() };
    let mut out = Vec::new();
    for (family, metrics) in results {
        let Some(ours) = metrics[judged].as_ref() else { continue };
        let family_name = family.name();
        let mut bar = |criterion: &str, threshold: String, measured: String, met: bool| {
            out.push(Bar { family: family_name.clone(), criterion: criterion.into(), threshold, measured, met });
        };
        bar("success", format!("≥ {MIN_SUCCESS:.2}"), rate(ours.success_rate), ours.success_rate >= MIN_SUCCESS);
        let time = |m: &Metrics| m.nav_time_s.map(|t| t.mean);
        if let Some((b, base)) = best_baseline(spec, metrics) {
            let label = &spec.policies[b].name;
            bar(
                "success ≥ the best baseline's",
                format!("≥ {} ({label})", rate(base.success_rate)),
                rate(ours.success_rate),
                ours.success_rate >= base.success_rate,
            );
            if base.success_rate >= TIME_BAR_SUCCESS {
                let limit = time(base).map(|t| t * TIME_FACTOR);
                bar(
                    "mean time",
                    limit.map_or("n/a".into(), |l| format!("≤ {l:.2} s ({TIME_FACTOR} × {label})")),
                    time_or_no_success(time(ours)),
                    matches!((time(ours), limit), (Some(t), Some(l)) if t <= l),
                );
            } else {
                bar(
                    "mean time",
                    format!("(not judged: {label} succeeds {} < {TIME_BAR_SUCCESS})", rate(base.success_rate)),
                    time_or_no_success(time(ours)),
                    true,
                );
            }
            let lowest = spec
                .policies
                .iter()
                .enumerate()
                .filter(|(_, e)| BASELINES.contains(&e.name.as_str()))
                .filter_map(|(p, e)| Some((e.name.as_str(), metrics[p].as_ref()?.discomfort_frequency)))
                .min_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((who, least)) = lowest {
                bar(
                    "discomfort frequency",
                    format!("≤ {} ({who}, the lowest baseline)", rate(least)),
                    rate(ours.discomfort_frequency),
                    ours.discomfort_frequency <= least,
                );
            }
        }
        if *family == Family::Paper(3) {
            let times: Vec<Option<f64>> = ours.per_episode.iter().map(|r| r.nav_time_s).collect();
            let longest = times.iter().try_fold(0.0f64, |m, t| t.map(|t| m.max(t)));
            bar(
                "mean time (paper_s3)",
                format!("≤ {S3_MEAN_TIME} s"),
                time_or_no_success(time(ours)),
                time(ours).is_some_and(|t| t <= S3_MEAN_TIME),
            );
            bar(
                "longest trial (paper_s3)",
                format!("≤ {S3_MAX_TIME} s, every trial a success"),
                longest.map_or("a trial failed".into(), |t| format!("{t:.2} s")),
                longest.is_some_and(|t| t <= S3_MAX_TIME),
            );
        }
    }
    out
}

fn opt(x: Option<f64>, digits: usize) -> String {
    x.map_or("n/a".into(), |v| format!("{v:.digits$}"))
}

/// Column header of the per-family tables and suite.csv (after family and policy).
pub const METRIC_COLUMNS: [&str; 13] = [
    "success",
    "collision",
    "timeout",
    "time (s)",
    "path (m)",
    "SPL",
    "min distance (m)",
    "discomfort",
    "personal space",
    "stopped (s)",
    "stopped share",
    "irregularity (rad/m)",
    "episodes",
];

fn metric_cells(m: &Metrics) -> Vec<String> {
    vec![
        rate(m.success_rate),
        rate(m.collision_rate),
        rate(m.timeout_rate),
        opt(m.nav_time_s.map(|t| t.mean), 2),
        opt(m.path_length_m.map(|t| t.mean), 2),
        rate(m.spl),
        opt(m.min_distance_m.map(|t| t.mean), 2),
        rate(m.discomfort_frequency),
        rate(m.personal_space_compliance),
        opt(m.stopped_s.map(|t| t.mean), 2),
        rate(m.stopped_share),
        opt(m.path_irregularity.map(|t| t.mean), 3),
        m.episodes.to_string(),
    ]
}

/// Success / mean time of every policy that ran, one row per family.
fn summary_table(spec: &SuiteSpec<'_>, results: &[(Family, Vec<Option<Metrics>>)]) -> Table {
    let ran: Vec<usize> = (0..spec.policies.len()).filter(|&p| results.iter().any(|(_, m)| m[p].is_some())).collect();
    let header = std::iter::once("family (success / time)".to_string())
        .chain(ran.iter().map(|&p| spec.policies[p].name.clone()));
    let mut t = Table::new("Success and mean time per family", header);
    for (family, metrics) in results {
        let cells = ran.iter().map(|&p| match &metrics[p] {
            Some(m) => format!("{} / {}", rate(m.success_rate), opt(m.nav_time_s.map(|t| t.mean), 1)),
            None => "—".into(),
        });
        t.push(std::iter::once(family.name()).chain(cells));
    }
    t
}

fn bars_table(bars: &[Bar]) -> Table {
    let mut t = Table::new(
        "Social A*'s bars on the scenario families",
        ["family", "criterion", "threshold", "measured", "result"],
    );
    t.left = 3;
    for b in bars {
        t.push([
            b.family.clone(),
            b.criterion.clone(),
            b.threshold.clone(),
            b.measured.clone(),
            if b.met { "met" } else { "NOT met" }.into(),
        ]);
    }
    t
}

struct Writer<'a> {
    spec: &'a SuiteSpec<'a>,
    files: Vec<PathBuf>,
}

impl Writer<'_> {
    /// Lists `rel` and returns its path under `out`, its directory made.
    fn path(&mut self, rel: &str) -> Result<PathBuf, ReportError> {
        let path = self.spec.out.join(rel);
        crate::files::create_parent(&path)?;
        self.files.push(PathBuf::from(rel));
        Ok(path)
    }

    fn write(&mut self, rel: &str, text: &str) -> Result<(), ReportError> {
        let path = self.path(rel)?;
        crate::files::write(&path, text)
    }

    fn write_metrics(&mut self, results: &[(Family, Vec<Option<Metrics>>)]) -> Result<(), ReportError> {
        for (family, metrics) in results {
            for (entry, m) in self.spec.policies.iter().zip(metrics) {
                let Some(m) = m else { continue };
                let json = serde_json::to_string_pretty(m).map_err(|e| ReportError::Invalid(e.to_string()))?;
                self.write(&format!("metrics/{}/{}.json", family.name(), slug(&entry.name)), &(json + "\n"))?;
            }
        }
        Ok(())
    }

    fn write_figures(&mut self, layouts: &[Scenario], records: &[Vec<Vec<EpisodeRecord>>]) -> Result<(), ReportError> {
        for (f, family) in self.spec.families.iter().enumerate() {
            let runs: Vec<(String, &Trajectory)> = self
                .spec
                .policies
                .iter()
                .zip(&records[f])
                .filter_map(|(e, recs)| {
                    let r = recs.first()?;
                    Some((run_label(&e.name, r), r.trajectory.as_ref()?))
                })
                .collect();
            let title = format!("{}: every policy on test layout 0", family.name());
            let path = self.path(&format!("figures/suite-{}.svg", family.name()))?;
            trajectories_svg(&path, &title, &layouts[f], &runs)?;
        }
        Ok(())
    }

    fn write_tables(&mut self, results: &[(Family, Vec<Option<Metrics>>)], bars: &[Bar]) -> Result<(), ReportError> {
        let mut all = Table::new("Every family and policy", ["family", "policy"].into_iter().chain(METRIC_COLUMNS));
        all.left = 2;
        let mut md = String::new();
        md.push_str("# Scenario families\n\n");
        md.push_str(&format!(
            "`{}`: {} test layouts per family (seeds 0–{} of each family's test split, disjoint from \
             training and validation), every policy on the same layouts and crowds. Time is the mean \
             over successful episodes; SPL is success weighted by the A* path length over the path \
             taken; discomfort is the share of steps closer than d_c = {} m; personal space the share \
             of steps with nobody within 0.5 m; stopped counts steps slower than 0.05 m/s; \
             irregularity is the turning beyond what the A* path needs, per metre.\n\n",
            self.spec.command,
            self.spec.seeds,
            self.spec.seeds - 1,
            self.spec.env.reward.discomfort_distance,
        ));
        if !bars.is_empty() {
            let met = bars.iter().filter(|b| b.met).count();
            md.push_str(&format!("## Bars ({met} of {} met)\n\n{}\n", bars.len(), bars_table(bars).markdown()));
            self.write("bars.csv", &bars_table(bars).csv()?)?;
        }
        for (family, metrics) in results {
            let mut t = Table::new(family.name(), ["policy"].into_iter().chain(METRIC_COLUMNS));
            for (entry, m) in self.spec.policies.iter().zip(metrics) {
                match m {
                    Some(m) => {
                        t.push(std::iter::once(entry.name.clone()).chain(metric_cells(m)));
                        all.push([family.name(), entry.name.clone()].into_iter().chain(metric_cells(m)));
                    }
                    None => {
                        let cell = match &entry.status {
                            PolicyStatus::Unavailable { cell, .. } => cell.clone(),
                            PolicyStatus::Available { .. } => "not run".into(),
                        };
                        t.push([entry.name.clone(), cell]);
                    }
                }
            }
            md.push_str(&format!(
                "## {}\n\n{}.\n\n{}\n![{}](figures/suite-{}.svg)\n\n",
                family.name(),
                family.description(),
                t.markdown(),
                family.name(),
                family.name()
            ));
        }
        self.write("suite.md", &escape_stars(&md))?;
        self.write("suite.csv", &all.csv()?)?;
        Ok(())
    }
}
