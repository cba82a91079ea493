//! The start-position sweep: success over a grid of robot starts in paper_s1, for the heat map
//! of [`crate::figures::start_sweep_svg`]. The paper reports that Social A*'s success "varied
//! between 71% and 96%" with the start; this measures the same spread on our implementation.
//!
//! Every cell (x, y) of the grid runs `layouts` episodes: episode i uses layout i of the
//! paper_s1 family's test split (the pedestrians' starts jittered by its seed) with the robot
//! moved to (x, y) and facing its goal, and episode seed i. So every cell and every policy meets
//! the same crowds (the robot is invisible to them), and the cells differ only in the start.
//! Episodes run on `threads` threads and are put back in job order, so the cells never depend
//! on the thread count.

use socialstar_sim::env::{Env, EnvConfig, Outcome};
use socialstar_sim::families::{Family, Split, Spread};
use socialstar_sim::scenario::{Scenario, ScenarioLimits};

use crate::comparison::{available, PolicyEntry};
use crate::error::ReportError;
use crate::jobs::{run_with_policies, PolicyCache};

/// Episodes per cell by default.
pub const DEFAULT_LAYOUTS: usize = 10;
/// The most episodes per cell a sweep runs.
pub const MAX_LAYOUTS: usize = 1000;
/// The family whose layouts the sweep moves the robot in.
const FAMILY: Family = Family::Paper(1);

/// What to run.
pub struct SweepSpec<'a> {
    pub policies: &'a [PolicyEntry],
    pub env: EnvConfig,
    pub threads: usize,
    /// Episodes per cell (layouts 0 … layouts − 1, seeds the same).
    pub layouts: usize,
    /// The grid's start x and y (m); every pair is a cell.
    pub xs: Vec<f64>,
    pub ys: Vec<f64>,
}

/// Spacing of the default grid (m), also the side of a heat-map cell.
pub const GRID_STEP: f64 = 1.5;

/// The default grid around paper_s1's start (0, 0), goal (0, −8), map x ∈ [−6, 6],
/// y ∈ [−11, 3]: 7 × 3 starts, [`GRID_STEP`] apart.
pub fn default_grid() -> (Vec<f64>, Vec<f64>) {
    (vec![-4.5, -3.0, -1.5, 0.0, 1.5, 3.0, 4.5], vec![-1.5, 0.0, 1.5])
}

/// What one policy did from one start.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepCell {
    pub x: f64,
    pub y: f64,
    pub episodes: usize,
    pub successes: usize,
    pub collisions: usize,
    /// Mean time to the goal over the successful episodes (s); `None` without one.
    pub mean_time_s: Option<f64>,
}

impl SweepCell {
    /// The share of successful episodes; `None` without an episode.
    pub fn success_rate(&self) -> Option<f64> {
        (self.episodes > 0).then(|| self.successes as f64 / self.episodes as f64)
    }
}

/// One start and layout: every available policy runs it.
struct Job {
    x: f64,
    y: f64,
    layout: u64,
}

/// What a cell keeps of one episode.
struct Tally {
    outcome: Outcome,
    time: Option<f64>,
}

/// Runs the sweep: for every available policy (its index in `spec.policies`) the cells in grid
/// order, y outer and x inner (`ys[0]` with every x first). Unavailable policies are left out,
/// so no available policy gives an empty list.
pub fn run_sweep(spec: &SweepSpec) -> Result<Vec<(usize, Vec<SweepCell>)>, ReportError> {
    if spec.layouts == 0 || spec.layouts > MAX_LAYOUTS {
        return Err(ReportError::Invalid(format!(
            "sweep layouts per start must be in 1..={MAX_LAYOUTS}, got {}",
            spec.layouts
        )));
    }
    if spec.xs.is_empty() || spec.ys.is_empty() {
        return Err(ReportError::Invalid(format!(
            "the sweep's start grid is empty ({} x values, {} y values)",
            spec.xs.len(),
            spec.ys.len()
        )));
    }
    for (axis, values) in [("x", &spec.xs), ("y", &spec.ys)] {
        if let Some((k, v)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(ReportError::Invalid(format!("the sweep's start {axis}[{k}] is not finite ({v})")));
        }
    }
    let running = available(spec.policies);
    if running.is_empty() {
        return Ok(Vec::new());
    }
    let jobs: Vec<Job> = spec
        .ys
        .iter()
        .flat_map(|&y| spec.xs.iter().map(move |&x| (x, y)))
        .flat_map(|(x, y)| (0..spec.layouts as u64).map(move |layout| Job { x, y, layout }))
        .collect();
    let per_job = run_with_policies(spec.threads, &jobs, spec.policies, "sweep", |job, policies| {
        run_job(spec, &running, job, policies)
    })?;
    // Jobs come cell by cell, `layouts` each, so each chunk is one cell.
    let mut out: Vec<(usize, Vec<SweepCell>)> = running.iter().map(|&p| (p, Vec::new())).collect();
    for (cell_jobs, tallies) in jobs.chunks(spec.layouts).zip(per_job.chunks(spec.layouts)) {
        for (k, (_, cells)) in out.iter_mut().enumerate() {
            let episodes: Vec<&Tally> = tallies.iter().map(|t| &t[k]).collect();
            let times: Vec<f64> = episodes.iter().filter_map(|t| t.time).collect();
            let count = |o: Outcome| episodes.iter().filter(|t| t.outcome == o).count();
            cells.push(SweepCell {
                x: cell_jobs[0].x,
                y: cell_jobs[0].y,
                episodes: episodes.len(),
                successes: count(Outcome::Success),
                collisions: count(Outcome::Collision),
                mean_time_s: (!times.is_empty()).then(|| times.iter().sum::<f64>() / times.len() as f64),
            });
        }
    }
    Ok(out)
}

/// Runs every available policy from one start on one layout.
fn run_job(
    spec: &SweepSpec<'_>,
    running: &[usize],
    job: &Job,
    policies: &mut PolicyCache,
) -> Result<Vec<Tally>, ReportError> {
    let name = format!("{}#{} from ({}, {})", FAMILY.name(), job.layout, job.x, job.y);
    let bad_scenario = |message: String| ReportError::Scenario { scenario: name.clone(), message };
    let layout = FAMILY.scenario(Split::Test, job.layout, Spread::Test).map_err(|e| bad_scenario(e.to_string()))?;
    let mut moved = layout.spec;
    moved.robot.start = [job.x, job.y];
    moved.robot.heading = None;
    let scenario =
        Scenario::from_spec(moved, &name, ScenarioLimits::default()).map_err(|e| bad_scenario(e.to_string()))?;
    let mut env = Env::new(scenario, spec.env).map_err(|e| bad_scenario(e.to_string()))?;
    let mut out = Vec::with_capacity(running.len());
    for &p in running {
        let record = policies.run_episode(spec.policies, p, &mut env, &name, job.layout, false)?;
        out.extend(record.map(|r| Tally { outcome: r.outcome, time: r.nav_time_s }));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::comparison::{PolicyFactory, PolicyStatus};
    use socialstar_sim::crowd::orca::OrcaParams;
    use socialstar_sim::crowd::sfm::SfmParams;
    use socialstar_sim::policy::baseline;

    fn entry(name: &'static str) -> PolicyEntry {
        let factory: PolicyFactory = Box::new(move || {
            baseline(name, OrcaParams::default(), SfmParams::default()).ok_or_else(|| format!("no baseline `{name}`"))
        });
        PolicyEntry { name: name.into(), label: name.into(), status: PolicyStatus::Available { factory, model: None } }
    }

    fn policies() -> Vec<PolicyEntry> {
        vec![
            entry("astar-follow"),
            PolicyEntry {
                name: "social-astar".into(),
                label: "Social A*".into(),
                status: PolicyStatus::Unavailable { cell: "not available".into(), reason: "not in this test".into() },
            },
            entry("sfm"),
        ]
    }

    fn spec(policies: &[PolicyEntry], threads: usize) -> SweepSpec<'_> {
        SweepSpec { policies, env: EnvConfig::default(), threads, layouts: 2, xs: vec![-1.5, 1.5], ys: vec![0.0] }
    }

    #[test]
    fn a_tiny_sweep_counts_every_episode_whatever_the_threads() {
        let policies = policies();
        let one = run_sweep(&spec(&policies, 1)).unwrap();
        assert_eq!(one.iter().map(|(p, _)| *p).collect::<Vec<_>>(), vec![0, 2]);
        for (_, cells) in &one {
            assert_eq!(cells.iter().map(|c| (c.x, c.y)).collect::<Vec<_>>(), vec![(-1.5, 0.0), (1.5, 0.0)]);
            for c in cells {
                assert_eq!(c.episodes, 2);
                assert!(c.successes + c.collisions <= c.episodes, "{c:?}");
                assert_eq!(c.mean_time_s.is_some(), c.successes > 0, "{c:?}");
                assert!(c.mean_time_s.is_none_or(|t| t.is_finite() && t > 0.0), "{c:?}");
            }
        }
        assert_eq!(run_sweep(&spec(&policies, 2)).unwrap(), one);
    }

    #[test]
    fn bad_settings_are_refused_by_name() {
        let policies = policies();
        let err = |f: fn(&mut SweepSpec)| {
            let mut s = spec(&policies, 1);
            f(&mut s);
            run_sweep(&s).unwrap_err().to_string()
        };
        assert!(err(|s| s.layouts = 0).contains("layouts"));
        assert!(err(|s| s.layouts = MAX_LAYOUTS + 1).contains("layouts"));
        assert!(err(|s| s.xs.clear()).contains("empty"));
        assert!(err(|s| s.ys.clear()).contains("empty"));
        assert!(err(|s| s.ys[0] = f64::NAN).contains("y[0]"));
        assert!(err(|s| s.xs[1] = f64::INFINITY).contains("x[1]"));
        let none: Vec<PolicyEntry> = policies.into_iter().filter(|e| e.name == "social-astar").collect();
        assert!(run_sweep(&spec(&none, 1)).unwrap().is_empty());
    }
}
