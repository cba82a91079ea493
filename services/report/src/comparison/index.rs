//! Writing the report: every table as markdown and CSV, episodes.csv, the metrics.json files,
//! the suite's run, and `index.md`, which puts it all in reading order.

use std::fmt::Write as _;
use std::path::PathBuf;

use socialstar_sim::eval::Metrics;

use super::format::slug;
use super::runs::Runs;
use super::tables::{circle_table, episodes_table, group_of, summary_table, trial_table, PATH_GROUP, TIME_GROUP};
use super::verdicts::{quality_bar, quality_table, verdict};
use super::{PolicyStatus, QualityCheck, ReportOutcome, ReportSpec, PAPER_SCENARIOS};
use crate::error::ReportError;
use crate::paper::{self, TRIALS};
use crate::table::{escape_stars, Table};

/// What the report has written so far, and the records it writes from.
pub(super) struct Writer<'a> {
    pub spec: &'a ReportSpec,
    pub runs: &'a Runs,
    /// Written so far, relative to the output folder, in writing order.
    pub files: Vec<PathBuf>,
    pub warnings: Vec<String>,
}

/// A figure for index.md: file (relative), caption, and whether index.md shows it (else links it).
pub(super) struct Fig {
    pub file: String,
    pub caption: String,
    pub embed: bool,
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

impl<'a> Writer<'a> {
    pub fn new(spec: &'a ReportSpec, runs: &'a Runs) -> Self {
        Writer { spec, runs, files: Vec::new(), warnings: Vec::new() }
    }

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

    /// Writes `text` to `rel` under the output folder and lists it.
    pub fn write(&mut self, rel: &str, text: &str) -> Result<(), ReportError> {
        crate::files::write(&self.spec.out.join(rel), text)?;
        self.files.push(PathBuf::from(rel));
        Ok(())
    }

    /// Writes `stem.md` (the table's title as its heading over `body`) and `stem.csv`.
    fn write_md_and_csv(&mut self, stem: &str, table: &Table, body: &str) -> Result<(), ReportError> {
        self.write(&format!("{stem}.md"), &escape_stars(&format!("# {}\n\n{body}", table.title)))?;
        self.write(&format!("{stem}.csv"), &table.csv()?)
    }

    /// Writes `stem.md` and `stem.csv`; returns the markdown body (without the heading).
    fn write_table(&mut self, stem: &str, table: &Table) -> Result<String, ReportError> {
        let body = table.markdown();
        self.write_md_and_csv(stem, table, &body)?;
        Ok(body)
    }

    /// Tables 4 and 5: one CSV as the paper's table (time, then path length), and in markdown
    /// the two groups as two tables, which stay readable at eleven columns each.
    fn write_trial_table(&mut self, stem: &str, table: &Table) -> Result<String, ReportError> {
        let time = group_of(table, TIME_GROUP, false);
        let path = group_of(table, PATH_GROUP, true);
        let body = format!("Navigation time (s):\n\n{}\nPath length (m):\n\n{}", time.markdown(), path.markdown());
        self.write_md_and_csv(stem, table, &body)?;
        Ok(body)
    }

    /// Lists the figure `rel` and returns where to draw it.
    pub fn figure_path(&mut self, rel: &str) -> PathBuf {
        self.files.push(PathBuf::from(rel));
        self.spec.out.join(rel)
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

    pub fn write_all(mut self, episodes: usize) -> Result<ReportOutcome, ReportError> {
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
        let method_figs = self.method_figures()?;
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
             scenarios in Gazebo with its own pedestrians; ours are reconstructions from its text (see \
             `docs/scenarios.md`), so its \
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
        let iarl_runs = spec.policies.iter().any(|e| e.name == "iarl" && e.is_available());
        let _ = writeln!(
            md,
            "\n`orca` and `sfm` drive the robot with a crowd model toward the A* local goal; `astar-follow` follows \
             the A* path with no social awareness.{}\n",
            if iarl_runs { "" } else { " IARL's columns in Tables 4–5 show the paper's figures only." }
        );
        md.push_str(&super::baselines::section(spec, runs));
        let _ = writeln!(md, "## Does Social A* beat SARL* on scenario 4 (the wall)?\n\n{verdict}\n");
        let families: Vec<(String, Vec<Option<socialstar_sim::eval::Metrics>>)> =
            suite.as_ref().map(|s| s.results.iter().map(|(f, m)| (f.name(), m.clone())).collect()).unwrap_or_default();
        if let Some(tv) = super::verdicts::versus_table(spec, runs, &families) {
            let mdv = self.write_table("versus", &tv)?;
            let _ = writeln!(
                md,
                "## Does Social A* beat SARL* and IARL?\n\nThe paper's claim: Social A* \"surpasses SARL* and IARL\" \
                 and handles static obstacles better. Its own tables are more mixed: on scenario 3 (Table 4) \
                 \"IARL shows marginally better performance in terms of navigation time and path length in several \
                 trials\", and on scenario 4 (Table 5) Social A* is the quickest in every trial. Ours, in the \
                 paper's order (success first, then the mean time of the successful episodes), on paper_s3, \
                 paper_s4 and every family of the suite; where a cell says no, ours disagrees with the paper's \
                 claim:\n\n{mdv}\n([versus.md](versus.md), [versus.csv](versus.csv))\n"
            );
        }
        let _ = writeln!(md, "## {}\n\n{mdq}", tq.title);
        let _ = writeln!(
            md,
            "The thresholds are the bars this implementation of Social A* is held to. The paper's per-scenario \
             figures are shown for reference: our scenarios are reconstructions from its text, so they anchor the \
             comparison but are not each a bar.\n"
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
        let _ = writeln!(
            md,
            "## The method: the local goal and the reward (Figs. 1 and 2)\n\nThe local goal g^l the robot steers by \
             and the reward it learned from, computed by the simulator's own planner and reward function.\n"
        );
        write_figures(&mut md, &method_figs);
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
        write_figures(&mut md, std::slice::from_ref(&circle_fig));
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
        write_figures(&mut md, &curves);
        for n in &curve_notes {
            let _ = writeln!(md, "- {n}");
        }
        if !curve_notes.is_empty() {
            md.push('\n');
        }
        let _ = writeln!(
            md,
            "The learned policies are trained on different rewards (Social A*: Eq. 9; SARL*: CrowdNav's; IARL: \
             its reference's, per step with γ 0.99), so their curves are drawn apart and their scales are not \
             comparable.\n"
        );
        let _ = writeln!(md, "## Files\n");
        let _ = writeln!(
            md,
            "- `table2` … `table5`, `circle_crossing`, `quality_bar`: each table as `.md` and `.csv`.\n\
             - `episodes.csv`: every episode at full precision.\n\
             - `metrics/<scenario>/<policy>.json`: metrics.json (see `docs/metrics.md`) of each policy on each scenario, as \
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
