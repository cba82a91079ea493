//! The paper's published figures, transcribed from Tables 2–5 of its §5 ("Socializing A*
//! Algorithm For Crowd- and Socially-Aware Navigation", the Social A* paper this project
//! implements), on which the report's comparison and quality bar are built.
//!
//! The paper ran its scenarios in Gazebo with its own pedestrian placements; our `paper_s1` …
//! `paper_s4` are reconstructions (scenarios 1–2 from the stated start and goal, 3–4 from the
//! text alone), so these figures are an anchor to compare with, not a value to reproduce exactly.

/// Tables 2 and 3: one averaged column per policy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SummaryTable {
    /// The paper's table number.
    pub table: u8,
    /// The paper's scenario number (1 or 2).
    pub scenario: u8,
    /// Our scenario file.
    pub scenario_name: &'static str,
    pub humans: usize,
    pub start: (f64, f64),
    pub goal: (f64, f64),
    pub social_astar: SummaryColumn,
    pub sarl_star: SummaryColumn,
}

/// One column of Table 2 or 3.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SummaryColumn {
    /// "Minimum distance to pedestrians (meters)": the paper does not say edge or centre.
    pub min_distance_m: f64,
    pub path_length_m: f64,
    pub nav_time_s: f64,
}

/// Tables 4 and 5: five trials, time and path length, for Social A*, SARL* and IARL.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrialTable {
    pub table: u8,
    pub scenario: u8,
    pub scenario_name: &'static str,
    /// Time (s) per trial: Social A*, SARL*, IARL.
    pub time_s: [[f64; 5]; 3],
    /// Path length (m) per trial: Social A*, SARL*, IARL.
    pub path_m: [[f64; 5]; 3],
}

/// Column index of Social A* in [`TrialTable`]'s arrays.
pub const SOCIAL_ASTAR: usize = 0;
/// Column index of SARL*.
pub const SARL_STAR: usize = 1;
/// Column index of IARL.
pub const IARL: usize = 2;

/// Table 2: "Average performance for multiple trials of Social A* and SARL* in scenario 1."
pub const TABLE_2: SummaryTable = SummaryTable {
    table: 2,
    scenario: 1,
    scenario_name: "paper_s1",
    humans: 7,
    start: (0.0, 0.0),
    goal: (0.0, -8.0),
    social_astar: SummaryColumn { min_distance_m: 1.1, path_length_m: 10.2, nav_time_s: 26.0 },
    sarl_star: SummaryColumn { min_distance_m: 0.87, path_length_m: 8.79, nav_time_s: 24.0 },
};

/// Table 3: the same for scenario 2.
pub const TABLE_3: SummaryTable = SummaryTable {
    table: 3,
    scenario: 2,
    scenario_name: "paper_s2",
    humans: 7,
    start: (-3.0, -1.6),
    goal: (3.6, -6.6),
    social_astar: SummaryColumn { min_distance_m: 0.89, path_length_m: 9.8, nav_time_s: 19.75 },
    sarl_star: SummaryColumn { min_distance_m: 0.88, path_length_m: 9.24, nav_time_s: 22.0 },
};

/// Table 4: "Navigation time and path length for scenario 3".
pub const TABLE_4: TrialTable = TrialTable {
    table: 4,
    scenario: 3,
    scenario_name: "paper_s3",
    time_s: [
        [18.90, 17.80, 19.21, 20.70, 18.76],
        [20.97, 19.95, 20.30, 19.00, 20.90],
        [20.12, 16.20, 19.05, 16.91, 17.42],
    ],
    path_m: [[9.11, 10.95, 8.55, 8.69, 8.71], [11.05, 8.65, 11.19, 11.14, 10.42], [8.10, 8.69, 9.78, 10.90, 7.85]],
};

/// Table 5: "Navigation time and path length for scenario 4 (with an obstacle)".
pub const TABLE_5: TrialTable = TrialTable {
    table: 5,
    scenario: 4,
    scenario_name: "paper_s4",
    time_s: [
        [19.20, 18.00, 25.70, 19.90, 24.50],
        [24.10, 32.10, 36.80, 33.50, 29.70],
        [60.52, 46.24, 50.30, 37.04, 18.74],
    ],
    path_m: [[8.01, 7.73, 10.01, 8.09, 10.78], [12.03, 8.36, 8.42, 12.14, 15.79], [28.95, 18.43, 12.28, 14.31, 8.16]],
};

/// The paper's trial count in Tables 4 and 5 (and the report's trials per scenario).
pub const TRIALS: usize = 5;

/// The figure numbers of the paper for a scenario: (trajectories, distances over time).
pub fn figures_of(scenario_name: &str) -> (Option<u8>, Option<u8>) {
    match scenario_name {
        "paper_s1" => (Some(5), Some(6)),
        "paper_s2" => (Some(7), Some(8)),
        "paper_s3" => (Some(9), None),
        "paper_s4" => (Some(11), None),
        _ => (None, None),
    }
}

/// Mean of a row of the paper's figures.
pub fn mean(values: &[f64]) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    values.iter().sum::<f64>() / values.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Spot checks against the paper's text (§5.1–5.4), which quotes some cells again.
    #[test]
    fn transcription_matches_the_text() {
        assert_eq!(TABLE_2.social_astar.min_distance_m, 1.1);
        assert_eq!(TABLE_2.sarl_star.min_distance_m, 0.87);
        assert_eq!(TABLE_3.social_astar.path_length_m, 9.8);
        assert_eq!(TABLE_3.sarl_star.path_length_m, 9.24);
        assert_eq!(TABLE_3.social_astar.nav_time_s, 19.75);
        assert_eq!(TABLE_3.sarl_star.nav_time_s, 22.0);
        // "IARL ... prolonged times in Trials 1, 2, and 3"; "Trial 1 ... excessive ... path length".
        assert!(TABLE_5.time_s[IARL][..3].iter().all(|&t| t > 45.0));
        assert_eq!(TABLE_5.path_m[IARL][0], 28.95);
        // "Social A* demonstrates consistently quicker completion times across all trials" than SARL*.
        assert!((0..TRIALS).all(|i| TABLE_5.time_s[SOCIAL_ASTAR][i] < TABLE_5.time_s[SARL_STAR][i]));
        assert!((mean(&TABLE_4.time_s[SOCIAL_ASTAR]) - 19.074).abs() < 1e-9);
        assert!(mean(&[]).is_nan());
    }
}
