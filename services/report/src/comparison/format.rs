//! How the report prints its figures: one place decides the decimals, so the markdown, the CSV
//! and the suite agree; the counts and means the tables and verdicts are made of; and which of
//! the paper's columns a policy has.

use socialstar_sim::env::Outcome;
use socialstar_sim::eval::EpisodeRecord;

use crate::paper::{IARL, SARL_STAR, SOCIAL_ASTAR};

/// Ours: two decimals.
pub(super) fn f2(x: f64) -> String {
    format!("{x:.2}")
}

/// The paper's figure as printed there: two decimals, one when the second is 0 (1.1, 26.0, 19.75).
pub(super) fn pf(x: f64) -> String {
    let s = format!("{x:.2}");
    match s.strip_suffix('0') {
        Some(t) => t.to_string(),
        None => s,
    }
}

/// A rate: three decimals.
pub(crate) fn rate(x: f64) -> String {
    format!("{x:.3}")
}

/// A time in seconds at two decimals, "no success" without one.
pub(crate) fn time_or_no_success(t: Option<f64>) -> String {
    t.map_or_else(|| "no success".into(), |t| format!("{t:.2} s"))
}

/// A position as the paper prints it, "(0.0, -8.0)".
pub(super) fn position(p: (f64, f64)) -> String {
    format!("({:.1}, {:.1})", p.0, p.1)
}

/// How many of the records reached the goal.
pub(super) fn successes(records: &[EpisodeRecord]) -> usize {
    records.iter().filter(|r| r.outcome == Outcome::Success).count()
}

/// Mean navigation time over the successful records.
pub(super) fn mean_time(records: &[EpisodeRecord]) -> Option<f64> {
    let t: Vec<f64> = records.iter().filter_map(|r| r.nav_time_s).collect();
    (!t.is_empty()).then(|| t.iter().sum::<f64>() / t.len() as f64)
}

/// Mean path length over all the records.
pub(super) fn mean_path(records: &[EpisodeRecord]) -> Option<f64> {
    (!records.is_empty()).then(|| records.iter().map(|r| r.path_length_m).sum::<f64>() / records.len() as f64)
}

/// A run's legend label: its outcome and time.
pub(crate) fn run_label(prefix: &str, r: &EpisodeRecord) -> String {
    match r.nav_time_s {
        Some(t) => format!("{prefix}: success, {t:.1} s"),
        None => {
            let end = r.trajectory.as_ref().and_then(|t| t.frames.last()).map_or(0.0, |f| f.time);
            format!("{prefix}: {} at {end:.1} s", r.outcome.label())
        }
    }
}

/// File-name form of a policy name.
pub(crate) fn slug(name: &str) -> String {
    name.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' }).collect()
}

/// The paper's column index for a policy name.
pub(super) fn paper_column(name: &str) -> Option<usize> {
    match name {
        "social-astar" => Some(SOCIAL_ASTAR),
        "sarl-star" => Some(SARL_STAR),
        "iarl" => Some(IARL),
        _ => None,
    }
}
