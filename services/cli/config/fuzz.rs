//! Fuzzing the configuration file (issue 17): the shipped configs (default, paper, sarl_star)
//! and the whole default configuration written out, mutated (values at and past the edges of
//! their ranges, wrong types, lines deleted, duplicated, swapped or inserted, keys misspelt,
//! text cut or inserted, arrays nested deep), through `Config::parse`. The properties live in
//! fuzz/props/config.rs, shared with the cargo-fuzz target `config`; `SOCIALSTAR_FUZZ_CASES`
//! sets the cases per test (fuzz/props/cases.rs).

#[path = "../../../fuzz/props/alloc.rs"]
mod alloc;
#[path = "../../../fuzz/props/cases.rs"]
mod cases;
#[path = "../../../fuzz/props/config.rs"]
mod config_props;
#[path = "../../../fuzz/props/mutate_toml.rs"]
mod mutate;

use super::Config;
use proptest::collection::vec;
use proptest::prelude::*;
use proptest::sample::select;
use std::sync::OnceLock;

#[global_allocator]
static ALLOC: alloc::PeakAlloc = alloc::PeakAlloc;

fn check(text: &str) -> Option<Config> {
    config_props::check_text(text, Config::parse)
}

/// The seed texts: the shipped configs, and every key of the default configuration.
fn seeds() -> &'static [String] {
    static SEEDS: OnceLock<Vec<String>> = OnceLock::new();
    SEEDS.get_or_init(|| {
        let every_key = toml::to_string(&Config::default()).unwrap_or_else(|e| panic!("{e}"));
        vec![
            super::DEFAULT_TOML.to_owned(),
            include_str!("../../../configs/paper.toml").to_owned(),
            include_str!("../../../configs/sarl_star.toml").to_owned(),
            every_key,
        ]
    })
}

#[test]
fn the_allocator_counts_and_the_seeds_parse() {
    alloc::assert_counting();
    for text in seeds() {
        assert!(check(text).is_some(), "a seed is refused:\n{text}");
    }
}

proptest! {
    #![proptest_config(cases::config(1500))]

    /// A seed with one to four mutations.
    #[test]
    fn mutated_configs(
        seed in select(seeds()),
        mutations in {
            let texts: Vec<&str> = seeds().iter().map(String::as_str).collect();
            let (keys, headers) = mutate::keys_and_headers(&texts);
            vec(mutate::text_mutation(keys, headers), 1..5)
        },
    ) {
        let mut text = seed.clone();
        for m in &mutations {
            text = mutate::apply_text(&text, m);
        }
        check(&text);
    }

    /// A seed with numbers scaled and shifted only: mostly valid configurations with other values.
    #[test]
    fn rescaled_configs(
        seed in select(seeds()),
        changes in vec((any::<proptest::sample::Index>(), -0.5f64..3.0, prop_oneof![Just(0.0), -1.0f64..1.0]), 1..8),
    ) {
        let mut text = seed.clone();
        for (at, factor, offset) in changes {
            text = mutate::apply_text(&text, &mutate::TextMutation::Scale(at, factor, offset));
        }
        check(&text);
    }

    /// Text of TOML's own characters, and arbitrary text.
    #[test]
    fn random_text(text in prop_oneof!["[a-z_.=\\[\\]{}\",0-9 \\n#-]{0,300}", any::<String>()]) {
        check(&text);
    }
}
