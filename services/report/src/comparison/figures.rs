//! The report's figures: per paper scenario the trajectories of every policy and of each
//! policy's trials and the distances over time (on paper_s1 also the pedestrians as observed,
//! Fig. 5's noise), circle_crossing's trajectories, the method's Figs. 1 and 2, the start sweep's
//! heat maps (with its table), and each learned policy's reward curve; each with the caption
//! index.md gives it and whether index.md shows it or links it.

use socialstar_sim::env::{RewardConfig, RewardVariant};
use socialstar_sim::eval::Trajectory;

use super::format::{paper_column, run_label, slug};
use super::index::{Fig, Writer};
use super::runs::Runs;
use super::{available, ModelInfo, PolicyEntry, PolicyStatus, ReportSpec, PAPER_SCENARIOS};
use crate::error::ReportError;
use crate::paper;
use crate::table::{escape_stars, Table};
use crate::{curve_svg, distances_svg, method, train_log, trajectories_svg};

/// The scenario of Fig. 1: paper_s4, whose wall bends the A* path (paper_s1's is a straight
/// line, on which the local goal would only ever be the lookahead ahead).
const FIG1_SCENARIO: usize = 3;
/// Metres along the A* path between the points of Fig. 1.
const FIG1_SPACING: f64 = 2.0;

/// The policies that run, with their index.
fn available_entries(spec: &ReportSpec) -> Vec<(usize, &PolicyEntry)> {
    available(&spec.policies).into_iter().map(|p| (p, &spec.policies[p])).collect()
}

/// Every policy's first episode on scenario `s` (trial 1), labelled with its outcome, for the
/// figures that put all policies side by side.
fn first_runs<'r>(spec: &ReportSpec, runs: &'r Runs, s: usize) -> Vec<(String, &'r Trajectory)> {
    available_entries(spec)
        .iter()
        .filter_map(|&(p, e)| {
            let r = runs.get(p, s)?.first()?;
            Some((run_label(&e.label, r), r.trajectory.as_ref()?))
        })
        .collect()
}

impl Writer<'_> {
    /// The trajectory and distance figures of one paper scenario.
    pub(super) fn scenario_figures(&mut self, s: usize) -> Result<Vec<Fig>, ReportError> {
        let runs = self.runs;
        let sc = &runs.scenarios[s];
        let name = sc.spec.name.clone();
        let (traj_fig, dist_fig) = paper::figures_of(&name);
        let prefix = |n: Option<u8>| n.map_or_else(String::new, |n| format!("fig{n}-"));
        let fig_word = |n: Option<u8>| n.map_or_else(String::new, |n| format!("Fig. {n} — "));
        let mut figs = Vec::new();
        let available = available_entries(self.spec);
        let first = first_runs(self.spec, runs, s);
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
        if traj_fig == Some(5) {
            figs.extend(self.observed_figure(s)?);
        }
        let file = format!("figures/{name}-nearest-distance.svg");
        let caption = format!("{name}: distance to the nearest pedestrian over time, every policy, trial 1");
        distances_svg(&self.figure_path(&file), &caption, &first)?;
        figs.push(Fig { file, caption, embed: true });
        Ok(figs)
    }

    /// The start-position sweep on paper_s1: per policy a heat map, and one table of the range
    /// of success over the grid (with every cell in the CSV).
    pub(super) fn start_sweep(&mut self) -> Result<Option<(Table, Vec<Fig>)>, ReportError> {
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

    /// Fig. 5's noise on scenario `s`: the pedestrians of trial 1 as the policy observed them,
    /// beside their true paths; Social A*'s episode as in the paper, else the first policy's.
    fn observed_figure(&mut self, s: usize) -> Result<Option<Fig>, ReportError> {
        let runs = self.runs;
        let sc = &runs.scenarios[s];
        let name = &sc.spec.name;
        let available = available_entries(self.spec);
        let chosen = available.iter().find(|(_, e)| e.name == "social-astar").or(available.first());
        let Some(&(p, e)) = chosen else { return Ok(None) };
        let Some(r) = runs.get(p, s).and_then(|r| r.first()) else { return Ok(None) };
        let Some(t) = r.trajectory.as_ref() else { return Ok(None) };
        let noise = sc.spec.crowd.observation_noise;
        let file = format!("figures/fig5-{name}-observed-pedestrians-{}.svg", slug(&e.name));
        let caption = format!(
            "Fig. 5 — {name}: the pedestrians as {} observed them (dots, σ = {noise} m noise) beside their true \
             paths (lines), trial 1 (seed {}): the noise the paper's Fig. 5 shows as scattered pedestrian paths",
            e.label, r.seed
        );
        let title = format!("Fig. 5 — {name}: pedestrians as {} observed them, trial 1 (seed {})", e.label, r.seed);
        crate::observed_pedestrians_svg(&self.figure_path(&file), &title, sc, &run_label(&e.label, r), t, noise)?;
        Ok(Some(Fig { file, caption, embed: true }))
    }

    /// Figs. 1 and 2, which illustrate the method rather than measure it: the local goals along
    /// paper_s4's A* path, and the reward around paper_s1's robot for two FOVs and four
    /// local-goal directions.
    pub(super) fn method_figures(&mut self) -> Result<Vec<Fig>, ReportError> {
        let spec = self.spec;
        let runs = self.runs;
        let sc = &runs.scenarios[FIG1_SCENARIO];
        let name = &sc.spec.name;
        let plan = method::local_goal_plan(sc, &spec.env, FIG1_SPACING)?;
        let file = format!("figures/fig1-{name}-local-goals.svg");
        let caption = format!(
            "Fig. 1 — {name}: the A* path (dashed) and, every {FIG1_SPACING} m along it, d_g and the local goal g^l \
             (red star) the simulator gives the robot there: the paper's Fig. 1, the local goal on the A* path"
        );
        let title = format!("Fig. 1 — {name}: the local goal g^l along the A* path");
        crate::local_goals_svg(&self.figure_path(&file), &title, sc, &plan)?;
        let mut figs = vec![Fig { file, caption, embed: true }];

        // Eq. 9 even when the run's reward is another variant: Fig. 2 is the paper's reward.
        let reward =
            if spec.env.reward.variant == RewardVariant::Paper { spec.env.reward } else { RewardConfig::default() };
        let robot_scenario = &runs.scenarios[0];
        let maps = method::reward_maps(robot_scenario, &spec.env, reward);
        let file = "figures/fig2-reward-distribution.svg".to_string();
        let caption = format!(
            "Fig. 2 — the reward of Eq. 9 (α (FOV − |θ_g^l|) T Δt v*) of a one-step move in each direction and at \
             each speed around {}'s robot, for FOV π/6 (a) and π/3 (b) and the local goal at −2, −1, 1 and 2 rad: \
             the paper's Figs. 2a and 2b",
            robot_scenario.spec.name
        );
        let title = "Fig. 2 — the reward around the robot, by FOV and local-goal direction";
        crate::reward_maps_svg(&self.figure_path(&file), title, &maps)?;
        figs.push(Fig { file, caption, embed: true });
        Ok(figs)
    }

    pub(super) fn circle_figure(&mut self) -> Result<Fig, ReportError> {
        let runs = self.runs;
        let s = PAPER_SCENARIOS.len();
        let first = first_runs(self.spec, runs, s);
        let file = "figures/circle_crossing-trajectories.svg".to_string();
        let caption = format!("circle_crossing: every policy, seed {}", self.spec.seed);
        trajectories_svg(&self.figure_path(&file), &caption, &runs.scenarios[s], &first)?;
        Ok(Fig { file, caption, embed: true })
    }

    /// Fig. 4 for each available learned policy whose training log is beside its model.
    pub(super) fn reward_curves(&mut self) -> Result<(Vec<Fig>, Vec<String>), ReportError> {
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
}
