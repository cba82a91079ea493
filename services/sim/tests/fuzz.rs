//! Fuzzing scenario files (issue 17): the shipped scenarios and one layout of every family,
//! mutated (values at and past the edges of their ranges, wrong types, lines deleted,
//! duplicated, swapped or inserted, keys misspelt, text cut or inserted, arrays nested deep),
//! through `Scenario::from_toml` and, where accepted, a few steps of an environment. The
//! properties live in fuzz/props/scenario.rs, shared with the cargo-fuzz target
//! `scenario`; `SOCIALSTAR_FUZZ_CASES` sets the cases per test (fuzz/props/cases.rs).

#[path = "../../../fuzz/props/alloc.rs"]
mod alloc;
#[path = "../../../fuzz/props/cases.rs"]
mod cases;
#[path = "../../../fuzz/props/mutate_toml.rs"]
mod mutate;
#[path = "../../../fuzz/props/scenario.rs"]
mod scenario;

use proptest::collection::vec;
use proptest::prelude::*;
use proptest::sample::select;
use socialstar_sim::families::{Split, Spread, ALL};
use socialstar_sim::scenario::SHIPPED;
use std::sync::OnceLock;

#[global_allocator]
static ALLOC: alloc::PeakAlloc = alloc::PeakAlloc;

/// The seed texts: every shipped scenario, and test layout 0 of every family as TOML.
fn seeds() -> &'static [String] {
    static SEEDS: OnceLock<Vec<String>> = OnceLock::new();
    SEEDS.get_or_init(|| {
        let mut texts: Vec<String> = SHIPPED.iter().map(|(_, t)| t.to_string()).collect();
        for family in ALL {
            let s = family.scenario(Split::Test, 0, Spread::Wide).unwrap_or_else(|e| panic!("{}: {e}", family.name()));
            texts.push(toml::to_string(&s.spec).unwrap_or_else(|e| panic!("{}: {e}", family.name())));
        }
        texts
    })
}

fn keys_and_headers() -> (Vec<String>, Vec<String>) {
    let texts: Vec<&str> = seeds().iter().map(String::as_str).collect();
    mutate::keys_and_headers(&texts)
}

#[test]
fn the_allocator_counts_and_the_seeds_run() {
    alloc::assert_counting();
    for text in seeds() {
        let s = scenario::check_text(text).unwrap_or_else(|| panic!("a seed is refused:\n{text}"));
        assert!(scenario::check_runs(s, 4), "a seed did not run:\n{text}");
    }
}

/// The first long run of `mutated_scenarios` hung in `Human::preferred_velocity` on a loop
/// walker whose waypoints all lay within its reach, going round them for ever; here paper_s4's
/// first walker loops between two points 0.1 m apart. `Env::step` never returned.
#[test]
fn a_loop_of_waypoints_within_reach_runs() {
    let text = SHIPPED[6].1.replace(
        "waypoints = [[0.7, -0.5], [0.261, 0.561], [-0.8, 1.0], [-1.861, 0.561], [-2.3, -0.5], [-1.861, -1.561], [-0.8, -2.0], [0.261, -1.561]]",
        "waypoints = [[0.7, -0.5], [0.7, -0.4]]",
    );
    assert_ne!(text, SHIPPED[6].1);
    let s = scenario::check_text(&text).expect("accepted");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(scenario::check_runs(s, 8));
    });
    assert_eq!(rx.recv_timeout(std::time::Duration::from_secs(20)), Ok(true), "the episode did not end");
}

proptest! {
    #![proptest_config(cases::config(1500))]

    /// A seed with one to four mutations.
    #[test]
    fn mutated_scenarios(
        seed in select(seeds()),
        mutations in {
            let (keys, headers) = keys_and_headers();
            vec(mutate::text_mutation(keys, headers), 1..5)
        },
    ) {
        let mut text = seed.clone();
        for m in &mutations {
            text = mutate::apply_text(&text, m);
        }
        if let Some(s) = scenario::check_text(&text) {
            scenario::check_runs(s, 8);
        }
    }

    /// A seed with numbers scaled and shifted only: mostly valid files with other values, so
    /// that most cases reach the environment.
    #[test]
    fn rescaled_scenarios(
        seed in select(seeds()),
        changes in vec((any::<proptest::sample::Index>(), -0.5f64..3.0, prop_oneof![Just(0.0), -1.0f64..1.0]), 1..8),
    ) {
        let mut text = seed.clone();
        for (at, factor, offset) in changes {
            text = mutate::apply_text(&text, &mutate::TextMutation::Scale(at, factor, offset));
        }
        if let Some(s) = scenario::check_text(&text) {
            scenario::check_runs(s, 8);
        }
    }

    /// Every family's layouts, test and wide, as valid values: accepted, and unchanged by a
    /// round trip through their TOML.
    #[test]
    fn family_layouts_round_trip(family in select(ALL.to_vec()), index in 0u64..10_000, wide in any::<bool>()) {
        let spread = if wide { Spread::Wide } else { Spread::Test };
        let s = family.scenario(Split::Test, index, spread).map_err(|e| TestCaseError::fail(e.to_string()))?;
        let text = toml::to_string(&s.spec).map_err(|e| TestCaseError::fail(e.to_string()))?;
        let back = scenario::check_text(&text);
        prop_assert!(back.is_some_and(|b| b.spec == s.spec), "{} #{index} does not round-trip:\n{text}", family.name());
    }

    /// Text of TOML's own characters, and arbitrary text.
    #[test]
    fn random_text(text in prop_oneof!["[a-z_.=\\[\\]{}\",0-9 \\n#-]{0,300}", any::<String>()]) {
        scenario::check_text(&text);
    }
}
