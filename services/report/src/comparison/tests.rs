//! The report's tests: its layout and bytes whatever the threads, the verdict on scenario 4, the
//! quality bar, and how figures print.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use socialstar_sim::env::{EnvConfig, Outcome};
use socialstar_sim::eval::EpisodeRecord;
use socialstar_sim::policy::baseline;

use super::format::{f2, pf, position, slug};
use super::runs::Runs;
use super::verdicts::{quality_bar, quality_table, verdict};
use super::*;
use crate::paper::TRIALS;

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
    assert!(table2
        .contains("\"Minimum distance to pedestrians (meters), edge to edge\",not available,1.1,not available,0.87,"));
    let table5 = std::fs::read_to_string(a.join("table5.csv")).unwrap();
    let header = table5.lines().next().unwrap();
    assert!(header.starts_with("Trial,Seed,Time (s): Social A*,Time (s): Social A* (paper),Time (s): SARL*,"));
    assert!(header.contains("Time (s): IARL,Time (s): IARL (paper),Time (s): ORCA,Time (s): SFM,Time (s): A* follow,"));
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
    // A standalone document: no tracker's issue numbers, no spec section numbers.
    assert!(!index.contains("issue") && !index.contains("SPEC"), "{index}");
    // The method's figures and Fig. 5's noise are shown with their captions; Social A* does not
    // run here, so Fig. 5 is the first policy's (ORCA) episode.
    assert!(index.contains("## The method: the local goal and the reward (Figs. 1 and 2)"), "{index}");
    for (fig, caption) in [
        ("figures/fig1-paper_s4-local-goals.svg", "Fig. 1 — paper_s4: the A\\* path (dashed)"),
        ("figures/fig2-reward-distribution.svg", "Fig. 2 — the reward of Eq. 9"),
        ("figures/fig5-paper_s1-observed-pedestrians-orca.svg", "Fig. 5 — paper_s1: the pedestrians as ORCA observed"),
    ] {
        assert!(index.contains(&format!("]({fig})\n\n{caption}")), "{fig} is not shown with {caption:?}");
    }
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
