//! The figures' tests: each writes a whole SVG document, names what it shows, and survives
//! empty inputs.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use socialstar_sim::eval::{run_episode, Trajectory};
use socialstar_sim::scenario::Scenario;

use super::axes::tick_label;
use super::trajectory::{mark_indices, mark_interval};
use super::*;
use crate::method::{local_goal_plan, reward_maps, FIG2_FOVS, FIG2_GOAL_ANGLES, REWARD_RINGS, REWARD_SECTORS};
use crate::sweep::SweepCell;

fn temp_dir(name: &str) -> PathBuf {
    static N: AtomicUsize = AtomicUsize::new(0);
    let dir = std::env::temp_dir().join(format!(
        "socialstar-report-{}-{}-{}",
        std::process::id(),
        name,
        N.fetch_add(1, Ordering::Relaxed)
    ));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn scenario() -> Scenario {
    Scenario::load("paper_s4").unwrap()
}

fn trajectory(scenario: &Scenario, seed: u64) -> Trajectory {
    let mut env = socialstar_sim::env::Env::new(scenario.clone(), Default::default()).unwrap();
    let mut p = socialstar_sim::policy::AStarFollow;
    let rec = run_episode(&mut env, &mut p, seed, true).unwrap();
    rec.trajectory.unwrap()
}

fn empty(t: &Trajectory) -> Trajectory {
    Trajectory { frames: Vec::new(), planned_path: Vec::new(), human_radii: Vec::new(), ..t.clone() }
}

fn without_pedestrians(t: &Trajectory) -> Trajectory {
    let mut t = t.clone();
    t.human_radii.clear();
    for f in &mut t.frames {
        f.humans.clear();
        f.observed_humans.clear();
        f.distances.clear();
    }
    t
}

/// Reads `path` and checks it looks like a whole SVG document.
fn read_svg(path: &Path) -> String {
    let s = std::fs::read_to_string(path).unwrap();
    let body = s.trim_start();
    let body = if body.starts_with("<?xml") { &body[body.find("?>").unwrap() + 2..] } else { body };
    assert!(body.trim_start().starts_with("<svg"), "{}", &s[..s.len().min(200)]);
    assert!(s.trim_end().ends_with("</svg>"));
    assert!(!s.contains("NaN"), "NaN in {}", path.display());
    s
}

#[test]
fn trajectory_figure_has_legend_start_and_goal() {
    let sc = scenario();
    let t = trajectory(&sc, 0);
    assert!(!t.frames.is_empty());
    let dir = temp_dir("traj");
    let path = dir.join("nested").join("traj.svg");
    let runs = vec![("A* follow (success)".to_string(), &t)];
    trajectories_svg(&path, "paper_s4, seed 0", &sc, &runs).unwrap();
    let s = read_svg(&path);
    for needle in ["A* follow (success)", "\ngoal\n", "\nstart\n", "x (m)", "y (m)", "paper_s4, seed 0", "s\n"] {
        assert!(s.contains(needle), "missing {needle:?}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn several_runs_get_their_own_legend_entries() {
    let sc = scenario();
    let (a, b) = (trajectory(&sc, 0), trajectory(&sc, 1));
    let dir = temp_dir("multi");
    let runs = vec![("run one".to_string(), &a), ("run two".to_string(), &b)];
    let p = dir.join("t.svg");
    trajectories_svg(&p, "two runs", &sc, &runs).unwrap();
    let s = read_svg(&p);
    assert!(s.contains("run one") && s.contains("run two") && s.contains("goal"));
    let p = dir.join("d.svg");
    distances_svg(&p, "distances", &runs).unwrap();
    let s = read_svg(&p);
    assert!(s.contains("run one") && s.contains("run two") && s.contains("discomfort distance 0.5 m"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn distance_figure_has_one_line_per_pedestrian() {
    let sc = scenario();
    let t = trajectory(&sc, 0);
    let dir = temp_dir("dist");
    let p = dir.join("d.svg");
    distances_svg(&p, "distances", &[("seed 0".to_string(), &t)]).unwrap();
    let s = read_svg(&p);
    for j in 1..=t.human_radii.len() {
        assert!(s.contains(&format!("pedestrian {j}")));
    }
    assert!(s.contains("time (s)") && s.contains("distance to pedestrians (m)"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn empty_inputs_do_not_panic() {
    let sc = scenario();
    let t = trajectory(&sc, 0);
    let (e, np) = (empty(&t), without_pedestrians(&t));
    let mut bare = sc.clone();
    bare.obstacles = socialstar_sim::obstacles::ObstacleSet::new(Vec::new());
    let dir = temp_dir("empty");
    let cases: Vec<Vec<(String, &Trajectory)>> = vec![
        vec![],
        vec![("empty".to_string(), &e)],
        vec![("no pedestrians".to_string(), &np)],
        vec![("empty".to_string(), &e), ("full".to_string(), &t)],
    ];
    for (k, runs) in cases.iter().enumerate() {
        for (m, s) in [&sc, &bare].into_iter().enumerate() {
            let p = dir.join(format!("t{k}-{m}.svg"));
            trajectories_svg(&p, "empty", s, runs).unwrap();
            assert!(read_svg(&p).contains("goal"));
        }
        let p = dir.join(format!("d{k}.svg"));
        distances_svg(&p, "empty", runs).unwrap();
        read_svg(&p);
    }
    let p = dir.join("c0.svg");
    curve_svg(&p, "nothing", "x", "y", &[]).unwrap();
    read_svg(&p);
    let p = dir.join("c1.svg");
    let odd = vec![
        ("empty".to_string(), vec![]),
        ("one".to_string(), vec![(1.0, 1.0)]),
        ("nan".to_string(), vec![(f64::NAN, 1.0), (2.0, f64::INFINITY)]),
    ];
    curve_svg(&p, "odd", "x", "y", &odd).unwrap();
    read_svg(&p);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn curve_figure_smooths_long_series() {
    let dir = temp_dir("curve");
    let p = dir.join("c.svg");
    let long: Vec<(f64, f64)> = (0..500).map(|i| (i as f64, (i as f64 / 50.0).sin() + (i % 7) as f64 * 0.1)).collect();
    let short: Vec<(f64, f64)> = (0..10).map(|i| (i as f64 * 50.0, 0.5)).collect();
    let series = vec![("reward".to_string(), long), ("baseline".to_string(), short)];
    curve_svg(&p, "reward", "episode", "return", &series).unwrap();
    let s = read_svg(&p);
    assert!(
        s.contains("reward") && s.contains("baseline") && s.contains("moving average over") && s.contains("25 points")
    );
    assert!(s.contains("episode") && s.contains("return"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn start_sweep_figure_writes_each_cells_success() {
    let sc = Scenario::load("paper_s1").unwrap();
    let cell = |x: f64, y: f64, episodes: usize, successes: usize| SweepCell {
        x,
        y,
        episodes,
        successes,
        collisions: episodes - successes,
        mean_time_s: (successes > 0).then_some(14.0),
    };
    let cells = vec![cell(-1.5, 0.0, 10, 9), cell(0.0, 0.0, 3, 1), cell(1.5, 0.0, 0, 0), cell(f64::NAN, 0.0, 1, 1)];
    let dir = temp_dir("sweep");
    let p = dir.join("sweep.svg");
    start_sweep_svg(&p, "paper_s1: success by start", &sc, &cells, 1.5).unwrap();
    let s = read_svg(&p);
    for needle in ["90%", "33%", "n/a", "100%", "0%", "goal", "pedestrian start", "from that start", "x (m)"] {
        assert!(s.contains(needle), "missing {needle:?}");
    }
    assert!(s.contains("each cell: 0–10 episodes from that start"));
    let p = dir.join("empty.svg");
    start_sweep_svg(&p, "nothing", &sc, &[], 1.0).unwrap();
    assert!(read_svg(&p).contains("no start position"));
    let err = start_sweep_svg(&dir.join("bad.svg"), "bad", &sc, &cells, 0.0).unwrap_err();
    assert!(err.to_string().contains("bad.svg") && err.to_string().contains("cell size"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn errors_name_the_file() {
    let dir = temp_dir("err");
    std::fs::create_dir_all(&dir).unwrap();
    let blocker = dir.join("file");
    std::fs::write(&blocker, "x").unwrap();
    let p = blocker.join("c.svg");
    let err = curve_svg(&p, "t", "x", "y", &[]).unwrap_err();
    assert!(err.to_string().contains("c.svg"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn time_marks_cover_the_episode() {
    assert_eq!(mark_interval(20.0, 0.5), 2.0);
    assert_eq!(mark_interval(0.0, 0.0), 1.0);
    assert_eq!(mark_interval(4.0, 1.1), 2.0);
    assert_eq!(mark_interval(4.0, f64::NAN), 1.0);
    let sc = scenario();
    let t = trajectory(&sc, 0);
    let marks = mark_indices(&t.frames, 2.0);
    assert_eq!(marks[0], 0);
    assert_eq!(*marks.last().unwrap(), t.frames.len() - 1);
    assert!(mark_indices(&[], 2.0).is_empty());
    assert_eq!(tick_label(-0.0, 1.0), "0");
    assert_eq!(tick_label(-0.0001, 0.5), "0");
    assert_eq!(tick_label(2.5, 0.5), "2.5");
    assert_eq!(tick_label(0.30000000000000004, 0.1), "0.3");
    assert_eq!(tick_label(150.0, 50.0), "150");
}

#[test]
fn local_goal_figure_labels_every_point_of_the_path() {
    let sc = scenario();
    let plan = local_goal_plan(&sc, &Default::default(), 2.0).unwrap();
    let dir = temp_dir("fig1");
    let p = dir.join("fig1.svg");
    local_goals_svg(&p, "Fig. 1 — paper_s4", &sc, &plan).unwrap();
    let s = read_svg(&p);
    for needle in ["A* path from the start", "its local goal g^l", "every 2 m of the path", "obstacle", "\nstart\n"] {
        assert!(s.contains(needle), "missing {needle:?}");
    }
    let labels = s.match_indices("d_g ").filter(|(i, _)| s[i + 4..].starts_with(|c: char| c.is_ascii_digit()));
    assert_eq!(labels.count(), plan.samples.len(), "one d_g label per point");
    for sample in &plan.samples {
        assert!(s.contains(&format!("d_g {} m", crate::style::fmt_num(sample.d_g))));
    }
    let bare = crate::method::LocalGoalPlan { samples: Vec::new(), path: Vec::new(), ..plan };
    let p = dir.join("bare.svg");
    local_goals_svg(&p, "nothing", &sc, &bare).unwrap();
    assert!(read_svg(&p).contains("goal"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn reward_figure_has_a_panel_per_fov_and_local_goal_direction() {
    let sc = Scenario::load("paper_s1").unwrap();
    let maps = reward_maps(&sc, &Default::default(), Default::default());
    let dir = temp_dir("fig2");
    let p = dir.join("fig2.svg");
    reward_maps_svg(&p, "Fig. 2", &maps).unwrap();
    let s = read_svg(&p);
    for (row, fov) in ["(a) FOV π/6", "(b) FOV π/3"].iter().zip(FIG2_FOVS) {
        for angle in FIG2_GOAL_ANGLES {
            let caption = format!("{row}, g^l at {}", super::reward_map::angle_label(angle));
            assert!(s.contains(&caption), "missing {caption:?} (FOV {fov})");
        }
    }
    assert!(s.contains("g^l at −2 rad") && s.contains("g^l at 1 rad"));
    let cells = FIG2_FOVS.len() * FIG2_GOAL_ANGLES.len() * REWARD_SECTORS * REWARD_RINGS;
    assert!(s.matches("<polygon").count() >= cells, "every cell is drawn");
    // The scale's ends are the extreme cells, a little short of Eq. 9's extremes at v_pref
    // straight at g^l with FOV π/3 and straight away from it with FOV π/6.
    let rewards = || maps.panels.iter().flat_map(|p| &p.cells).map(|c| c.reward);
    let (lo, hi) = (rewards().fold(f64::INFINITY, f64::min), rewards().fold(f64::NEG_INFINITY, f64::max));
    let pi = std::f64::consts::PI;
    let (best, worst) = (pi / 3.0 * 25.0 * 0.25, (pi / 6.0 - pi) * 25.0 * 0.25);
    assert!(hi < best && hi > 0.85 * best && lo > worst && lo < 0.85 * worst, "{lo} … {hi}");
    for (end, what) in [(hi, "(reward)"), (lo, "(punishment)")] {
        let label = format!("{} {what}", tick_label(end, 0.1)).replace('-', "−");
        assert!(s.contains(&label), "missing {label:?}");
    }
    let empty = crate::method::RewardMaps { panels: Vec::new(), ..maps };
    let p = dir.join("empty.svg");
    reward_maps_svg(&p, "nothing", &empty).unwrap();
    assert!(read_svg(&p).contains("no panel"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn observed_pedestrians_differ_from_the_truth_by_the_observation_noise() {
    let sc = Scenario::load("paper_s1").unwrap();
    let sigma = sc.spec.crowd.observation_noise;
    assert!(sigma > 0.0);
    let t = trajectory(&sc, 0);
    let mut errors = Vec::new();
    for f in &t.frames {
        assert_eq!(f.observed_humans.len(), f.humans.len());
        for (seen, truth) in f.observed_humans.iter().zip(&f.humans) {
            errors.extend([seen.x - truth.x, seen.y - truth.y]);
        }
    }
    // Gaussian noise has no hard bound; beyond 6σ is a one-in-10⁹ event, so this is the bound.
    assert!(errors.iter().all(|e| e.abs() <= 6.0 * sigma), "{:?}", errors.iter().fold(0.0f64, |m, e| m.max(e.abs())));
    let n = errors.len() as f64;
    let std = (errors.iter().map(|e| e * e).sum::<f64>() / n).sqrt();
    assert!(n > 200.0 && (0.8 * sigma..1.2 * sigma).contains(&std), "σ measured {std} over {n} values");
    let dir = temp_dir("fig5");
    let p = dir.join("fig5.svg");
    observed_pedestrians_svg(&p, "Fig. 5", &sc, "A* follow", &t, sigma).unwrap();
    let s = read_svg(&p);
    for j in 1..=t.human_radii.len() {
        assert!(s.contains(&format!("pedestrian {j}: true path")));
    }
    assert!(s.contains("observed, one dot per decision") && s.contains("σ = 0.05 m") && s.contains("robot: A* follow"));
    let observations: usize = t.frames.iter().map(|f| f.observed_humans.len()).sum();
    assert!(s.matches("<circle").count() >= observations, "a dot per observation");
    for (k, case) in [empty(&t), without_pedestrians(&t)].iter().enumerate() {
        let p = dir.join(format!("e{k}.svg"));
        observed_pedestrians_svg(&p, "nothing", &sc, "none", case, sigma).unwrap();
        read_svg(&p);
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
