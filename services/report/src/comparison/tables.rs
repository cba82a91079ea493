//! The report's tables: Tables 2–5 in the paper's rows and columns with the paper's figure beside
//! each of ours, the circle_crossing summary, and every episode at full precision.

use socialstar_sim::eval::Metrics;

use super::format::{f2, mean_path, mean_time, paper_column, pf, position, rate, successes};
use super::runs::Runs;
use super::{PolicyEntry, PolicyStatus, ReportSpec, CIRCLE, PAPER_SCENARIOS};
use crate::paper::{self, SummaryTable, TrialTable, SOCIAL_ASTAR, TRIALS};
use crate::table::Table;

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
pub(super) fn summary_table(paper: &SummaryTable, scenario: usize, spec: &ReportSpec, runs: &Runs) -> Table {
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
pub(super) fn group_of(t: &Table, group: &str, notes: bool) -> Table {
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
pub(super) fn trial_table(paper: &TrialTable, scenario: usize, spec: &ReportSpec, runs: &Runs) -> Table {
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
                            Some(rec) if time => rec.nav_time_s.map_or_else(|| rec.outcome.label().into(), f2),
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

pub(super) fn circle_table(spec: &ReportSpec, runs: &Runs) -> Table {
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
pub(super) fn episodes_table(spec: &ReportSpec, runs: &Runs) -> Table {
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
                r.outcome.label().to_string(),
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
