//! "The learned baselines": how SARL* and IARL were trained, and each on its own published
//! setting beside the figures published there, so a reader can judge whether ours are fair
//! baselines before reading the comparison.

use std::fmt::Write;

use socialstar_sim::env::Outcome;
use socialstar_sim::eval::EpisodeRecord;

use super::format::{mean_path, mean_time, rate, time_or_no_success};
use super::runs::Runs;
use super::{PolicyStatus, ReportSpec, FIRST_REFERENCE, PAPER_SCENARIOS, REFERENCE_SETTINGS};
use crate::table::Table;

/// The SARL* floor of issue 5: success on circle_crossing at least this.
pub const SARL_STAR_FLOOR: f64 = 0.9;

/// IARL's reference logged test figures (CrowdNav_Prediction_AttnGraph's README and test log,
/// 20 people, 50 s): success, collision, navigation time (s), path length (m), intrusion ratio.
pub const IARL_PUBLISHED: (f64, f64, f64, f64, f64) = (0.92, 0.07, 15.4, 21.0, 0.042);

fn share(records: &[EpisodeRecord], outcome: Outcome) -> f64 {
    records.iter().filter(|r| r.outcome == outcome).count() as f64 / records.len().max(1) as f64
}

/// Share of steps with someone inside the discomfort distance: the nearest of our metrics to
/// the reference's intrusion ratio (steps inside a person's predicted positions).
fn discomfort(records: &[EpisodeRecord]) -> f64 {
    let steps: usize = records.iter().map(|r| r.steps).sum();
    records.iter().map(|r| r.discomfort_steps).sum::<usize>() as f64 / steps.max(1) as f64
}

/// The section, or nothing when neither learned baseline ran.
pub(super) fn section(spec: &ReportSpec, runs: &Runs) -> String {
    let mut md = String::new();
    let circle = PAPER_SCENARIOS.len();
    for (k, (name, setting)) in REFERENCE_SETTINGS.iter().enumerate() {
        let Some(p) = spec.policies.iter().position(|e| e.name == *name) else { continue };
        let entry = &spec.policies[p];
        let summary = match &entry.status {
            PolicyStatus::Available { model: Some(m), .. } => m.summary.clone().unwrap_or_default(),
            _ => continue,
        };
        let (Some(on_circle), Some(own)) = (runs.get(p, circle), runs.get(p, FIRST_REFERENCE + k)) else { continue };
        if md.is_empty() {
            let _ = writeln!(md, "## The learned baselines\n");
        }
        let success = share(on_circle, Outcome::Success);
        let mut t = Table::new(
            format!("{name}_reference"),
            ["Setting", "Episodes", "Success", "Collision", "Timeout", "Time", "Path (m)", "Discomfort"],
        );
        for (label, recs) in [("circle_crossing (ours)".to_string(), on_circle), (format!("{setting} (its own)"), own)]
        {
            t.push([
                label,
                recs.len().to_string(),
                rate(share(recs, Outcome::Success)),
                rate(share(recs, Outcome::Collision)),
                rate(share(recs, Outcome::Timeout)),
                time_or_no_success(mean_time(recs)),
                mean_path(recs).map_or_else(String::new, |m| format!("{m:.2}")),
                rate(discomfort(recs)),
            ]);
        }
        match *name {
            "sarl-star" => {
                // Bold ends after punctuation: the report escapes a `*` that follows a letter.
                let verdict = if success >= SARL_STAR_FLOOR { "meets (**met.**)" } else { "is below (**not met.**)" };
                let _ = writeln!(
                    md,
                    "### SARL*\n\nTrained by `socialstar train --config configs/sarl_star.toml` as CrowdNav trains SARL: \
                     imitation of ORCA demonstrations (Monte-Carlo returns) through the cluster's workers, then TD \
                     learning with CrowdNav's reward and rotated state, the A* local goal as its goal and the costmap \
                     check, within the environment steps of the run that made Social A*'s shipped model. Model: {summary}.\n\n\
                     Its circle_crossing success, {}, {verdict} the floor of {SARL_STAR_FLOOR} this project set, and \
                     below CrowdNav's published SARL (0.99–1.00 after 3 000 + 10 000 episodes, ~4× this budget). That \
                     figure is holonomic and noise-free; circle_crossing is unicycle with 5 cm of observation noise \
                     and Social-Force people. On `{setting}`, CrowdNav's own setting (holonomic, ORCA, exact \
                     observations):\n\n{}",
                    rate(success),
                    t.markdown()
                );
            }
            _ => {
                let (s, c, time, path, intrusion) = IARL_PUBLISHED;
                let _ = writeln!(
                    md,
                    "### IARL\n\nTrained by `socialstar train --config configs/iarl.toml`: PPO through the cluster \
                     (workers in rollout mode, the PPO learner) with the reference's network and hyperparameters, on \
                     the worlds Social A* trains in, its goal the A* local goal, with the costmap check at run time. \
                     Prediction is constant velocity from the observed displacement, the reference's `const_vel` \
                     option: its GST predictor is not ported. The reference trains 2·10⁷ steps (~48 h on a GPU box); \
                     this model had at most 2 hours on 2 cores. Model: {summary}. Its learning curve is with the \
                     others under \"Training reward curves\" below.\n\nOn `{setting}`, the reference's own setting \
                     as far as our scenarios reach (20 ORCA people, 50 s; its robot's start and goal are random and \
                     its people change goals, ours are not), beside the reference's logged test figures: success \
                     {s}, collision {c}, time {time} s, path {path} m, intrusion ratio {:.1} % (steps inside a \
                     person's predicted positions; our nearest metric is the discomfort frequency):\n\n{}",
                    intrusion * 100.0,
                    t.markdown()
                );
            }
        }
    }
    md
}
