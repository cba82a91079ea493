//! The judgements of the report: the quality bar (Social A* against fixed thresholds on the
//! shipped scenarios, with the paper's figures as reference rows) and the plain answer to
//! whether Social A* beats SARL* on scenario 4.

use socialstar_sim::eval::Metrics;

use super::format::{mean_time, pf, rate, successes, time_or_no_success};
use super::runs::Runs;
use super::{PolicyStatus, ReportSpec, CIRCLE, CIRCLE_MAX_COLLISION, CIRCLE_MIN_SUCCESS, PAPER_SCENARIOS};
use crate::paper::{self, SARL_STAR, SOCIAL_ASTAR, TRIALS};
use crate::table::Table;

/// One line of the quality bar.
#[derive(Debug, Clone, PartialEq)]
pub struct QualityCheck {
    pub scenario: String,
    pub criterion: String,
    pub threshold: String,
    pub measured: String,
    /// `None`: shown for reference, not a criterion.
    pub met: Option<bool>,
}

fn social_astar(spec: &ReportSpec) -> Option<usize> {
    spec.policies.iter().position(|e| e.name == "social-astar" && e.is_available())
}

/// The bars on the shipped scenarios: circle_crossing's success and collisions, every paper
/// trial a success, paper_s3 fast. The paper's own per-scenario figures follow as reference
/// rows: our scenarios are reconstructions, so they anchor but do not judge.
pub(super) fn quality_bar(spec: &ReportSpec, runs: &Runs) -> Vec<QualityCheck> {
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
        time_or_no_success(t),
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
        let paper = &table.social_astar;
        for (criterion, theirs, ours, unit, missing) in [
            ("path length (paper)", paper.path_length_m, m.path_length_m, "m", "n/a"),
            ("navigation time (paper)", paper.nav_time_s, m.nav_time_s, "s", "no success"),
        ] {
            let measured = ours.map_or_else(|| missing.into(), |d| format!("{:.2} {unit}", d.mean));
            out.push(check(name, criterion, format!("{} {unit}", pf(theirs)), measured, None));
        }
    }
    for (s, table) in [(2, paper::TABLE_4), (3, paper::TABLE_5)] {
        let recs = runs.get(p, s).unwrap_or(&[]);
        let paper_mean = paper::mean(&table.time_s[SOCIAL_ASTAR]);
        let t = mean_time(recs);
        out.push(check(
            table.scenario_name,
            &format!("mean time (Table {}'s Social A*)", table.table),
            format!("{paper_mean:.2} s"),
            time_or_no_success(t),
            None,
        ));
    }
    out
}

pub(super) fn quality_table(checks: &[QualityCheck]) -> Table {
    let mut t = Table::new(
        "Quality bar: Social A* on the shipped scenarios, the paper's figures for reference",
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
pub(super) fn verdict(spec: &ReportSpec, runs: &Runs) -> String {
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

/// (success rate, mean time over successes) of one policy on one row.
type Standing = (f64, Option<f64>);

/// Whether `a` beats `b` in the paper's order: success first, then time. (The bold ends after
/// punctuation: the report escapes a `*` that follows a letter.)
fn beats(a: Standing, b: Standing) -> &'static str {
    const TIE: f64 = 1e-9;
    if a.0 > b.0 + TIE {
        return "**yes.**";
    }
    if a.0 + TIE < b.0 {
        return "no";
    }
    match (a.1, b.1) {
        (Some(x), Some(y)) if x < y => "**yes:** same success, quicker",
        (Some(x), Some(y)) if x > y => "no (same success, slower)",
        (None, None) => "tie (neither succeeds)",
        _ => "tie",
    }
}

fn standing(s: Standing) -> String {
    format!("{} / {}", rate(s.0), time_or_no_success(s.1))
}

/// "Does Social A* beat SARL* and IARL?": on paper_s3 and paper_s4 (the paper's Tables 4–5)
/// and on every family of the suite, each cell the answer and the two policies' success rate /
/// mean time. `suite` is each family's metrics per policy in `spec.policies` order. Empty when
/// Social A* or both baselines did not run.
pub(super) fn versus_table(spec: &ReportSpec, runs: &Runs, suite: &[(String, Vec<Option<Metrics>>)]) -> Option<Table> {
    let sa = social_astar(spec)?;
    let rivals: Vec<(usize, &str)> = ["sarl-star", "iarl"]
        .iter()
        .filter_map(|n| spec.policies.iter().position(|e| e.name == *n && e.is_available()).map(|p| (p, *n)))
        .collect();
    if rivals.is_empty() {
        return None;
    }
    let mut header = vec!["Where".to_string(), "Social A*: success / time".to_string()];
    for (p, _) in &rivals {
        let label = &spec.policies[*p].label;
        header.push(format!("{label}: success / time"));
        header.push(format!("Social A* beats {label}?"));
    }
    let mut t = Table::new("Does Social A* beat SARL* and IARL?", header);
    let from_runs = |p: usize, s: usize| -> Option<Standing> {
        let recs = runs.get(p, s)?;
        Some((successes(recs) as f64 / recs.len().max(1) as f64, mean_time(recs)))
    };
    let mut rows: Vec<(String, Option<Standing>, Vec<Option<Standing>>)> = Vec::new();
    for s in [2usize, 3] {
        rows.push((
            format!("`{}` ({} trials)", PAPER_SCENARIOS[s], TRIALS),
            from_runs(sa, s),
            rivals.iter().map(|(p, _)| from_runs(*p, s)).collect(),
        ));
    }
    for (family, metrics) in suite {
        let of = |p: usize| metrics.get(p).cloned().flatten().map(|m| (m.success_rate, m.nav_time_s.map(|t| t.mean)));
        rows.push((format!("family `{family}`"), of(sa), rivals.iter().map(|(p, _)| of(*p)).collect()));
    }
    for (label, ours, theirs) in rows {
        let Some(ours) = ours else { continue };
        let mut row = vec![label, standing(ours)];
        for other in theirs {
            match other {
                Some(o) => {
                    row.push(standing(o));
                    row.push(beats(ours, o).to_string());
                }
                None => row.extend(["—".to_string(), "—".to_string()]),
            }
        }
        t.push(row);
    }
    Some(t)
}

#[cfg(test)]
mod versus_tests {
    use super::beats;

    #[test]
    fn success_comes_before_time() {
        assert_eq!(beats((1.0, Some(30.0)), (0.9, Some(10.0))), "**yes.**", "more successes win however slow");
        assert_eq!(beats((0.8, Some(10.0)), (0.9, Some(30.0))), "no");
        assert_eq!(beats((0.9, Some(12.0)), (0.9, Some(13.0))), "**yes:** same success, quicker");
        assert_eq!(beats((0.9, Some(14.0)), (0.9, Some(13.0))), "no (same success, slower)");
        assert_eq!(beats((0.0, None), (0.0, None)), "tie (neither succeeds)");
    }
}
