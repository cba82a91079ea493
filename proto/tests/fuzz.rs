//! Fuzzing the wire (issue 17): `decode` of random bytes and of mutated valid frames for every
//! message kind, and the eval queryable's JSON (requests, and replies such as metrics.json).
//! The properties live in fuzz/props/, shared with the coverage-guided targets of fuzz/;
//! `SOCIALSTAR_FUZZ_CASES` sets the cases per test (fuzz/props/cases.rs).

#[path = "../../fuzz/props/alloc.rs"]
mod alloc;
#[path = "../../fuzz/props/cases.rs"]
mod cases;
#[path = "../../fuzz/props/codec.rs"]
mod codec;
#[path = "../../fuzz/props/eval.rs"]
mod eval;
#[path = "../../fuzz/props/mutate_bytes.rs"]
mod mutate;

mod common;
use mutate::{apply_bytes, byte_mutation, varint, INTERESTING_U64};
use proptest::collection::vec;
use proptest::prelude::*;
use proptest::sample::{select, Index};
use proptest::strategy::ValueTree;
use socialstar_proto::{
    decode, encode, encode_eval_reply, DecodeError, EpisodeSummary, EvalReply, Message, PriorityUpdate, RolloutSegment,
    RolloutStep, SampleReply, SampleRequest, StreamDemand, Transition, TransitionBatch, TransitionItem, Weights,
    WeightsKind, HEADER_LEN, MESSAGE_KINDS, SCHEMA_VERSION,
};
use socialstar_sim::env::{JointState, Outcome};
use socialstar_sim::eval::{EpisodeRecord, MeanStd, Metrics};

#[global_allocator]
static ALLOC: alloc::PeakAlloc = alloc::PeakAlloc;

// ---- valid messages of every kind ----

fn float() -> impl Strategy<Value = f32> {
    prop_oneof![4 => -100.0f32..100.0, 1 => any::<f32>()]
}

fn name() -> impl Strategy<Value = String> {
    "[A-Za-z0-9_.-]{1,64}"
}

fn transition() -> impl Strategy<Value = Transition> {
    common::transition(float, 8)
}

fn outcome() -> impl Strategy<Value = Outcome> {
    select(vec![Outcome::Running, Outcome::Success, Outcome::Collision, Outcome::Timeout])
}

fn weights_kind() -> impl Strategy<Value = WeightsKind> {
    select(vec![WeightsKind::Policy, WeightsKind::Target, WeightsKind::Average])
}

fn weights() -> impl Strategy<Value = Weights> {
    (weights_kind(), any::<u64>(), any::<u64>(), any::<u64>(), vec(any::<u8>(), 0..600))
        .prop_map(|(kind, version, step, env_steps, bytes)| Weights::new(kind, version, step, env_steps, bytes))
}

/// A valid frame of any kind.
fn valid_frame() -> impl Strategy<Value = Vec<u8>> {
    let item = (any::<u64>(), any::<u32>(), transition()).prop_map(|(episode, step, transition)| TransitionItem {
        episode,
        step,
        transition,
    });
    let batch =
        (name(), any::<u64>(), float(), vec(item, 0..4)).prop_map(|(worker, policy_version, epsilon, items)| {
            encode(&TransitionBatch { worker, policy_version, epsilon, items })
        });
    let episode = (
        name(),
        any::<u64>(),
        outcome(),
        any::<f64>(),
        any::<f64>(),
        any::<u32>(),
        any::<u64>(),
        name(),
        any::<bool>(),
    )
        .prop_map(
            |(
                worker,
                episode,
                outcome,
                discounted_return,
                total_reward,
                steps,
                policy_version,
                scenario,
                demonstration,
            )| {
                encode(&EpisodeSummary {
                    worker,
                    episode,
                    outcome,
                    discounted_return,
                    total_reward,
                    steps,
                    policy_version,
                    scenario,
                    demonstration,
                })
            },
        );
    let reply = (vec(transition(), 0..4), any::<u64>(), any::<bool>()).prop_map(
        |(transitions, inserted_total, prioritized)| {
            let n = transitions.len();
            let (ids, weights) =
                if prioritized { ((0..n as u64).collect(), vec![0.5; n]) } else { (Vec::new(), Vec::new()) };
            encode(&SampleReply { transitions, policy_versions: vec![3; n], inserted_total, ids, weights })
        },
    );
    let priorities = vec((any::<u64>(), 0.0f32..1e6), 0..20).prop_map(|pairs| {
        let (ids, priorities) = pairs.into_iter().unzip();
        encode(&PriorityUpdate { ids, priorities })
    });
    let demand = (name(), any::<u32>(), any::<u64>())
        .prop_map(|(learner, n, wanted_total)| encode(&StreamDemand { learner, n, wanted_total }));
    let step = (vec(-1e3f32..1e3, 9), vec(-20f32..20.0, 0..12), any::<bool>(), any::<bool>(), -1e3f32..1e3).prop_map(
        |(robot, edges, start, done, x)| RolloutStep {
            robot,
            mask: vec![1.0; edges.len() / 2],
            edges: edges[..edges.len() / 2 * 2].to_vec(),
            start,
            action: [x, -x],
            log_prob: x / 10.0,
            value: x,
            reward: -x,
            done,
        },
    );
    let rollout = (name(), any::<u64>(), any::<u64>(), vec(-1f32..1.0, 0..8), step, 1usize..4).prop_map(
        |(worker, epoch, policy_version, hidden0, step, n)| {
            encode(&RolloutSegment { worker, epoch, policy_version, hidden0, steps: vec![step; n], bootstrap: 0.5 })
        },
    );
    prop_oneof![
        batch,
        episode,
        weights().prop_map(|w| encode(&w)),
        any::<u32>().prop_map(|n| encode(&SampleRequest { n })),
        reply,
        priorities,
        demand,
        rollout,
    ]
}

/// The kind byte's message decoded as its own type, through the same property.
fn check_own_kind(bytes: &[u8], kind: u8) -> Result<(), DecodeError> {
    match kind {
        TransitionBatch::KIND => codec::check_as::<TransitionBatch>(bytes).map(drop),
        EpisodeSummary::KIND => codec::check_as::<EpisodeSummary>(bytes).map(drop),
        Weights::KIND => codec::check_as::<Weights>(bytes).map(drop),
        SampleRequest::KIND => codec::check_as::<SampleRequest>(bytes).map(drop),
        SampleReply::KIND => codec::check_as::<SampleReply>(bytes).map(drop),
        PriorityUpdate::KIND => codec::check_as::<PriorityUpdate>(bytes).map(drop),
        StreamDemand::KIND => codec::check_as::<StreamDemand>(bytes).map(drop),
        RolloutSegment::KIND => codec::check_as::<RolloutSegment>(bytes).map(drop),
        k => panic!("kind {k} is in MESSAGE_KINDS but not here nor in fuzz/props/codec.rs"),
    }
}

#[test]
fn the_allocator_counts_and_every_kind_is_fuzzed() {
    alloc::assert_counting();
    // check_frame and check_own_kind list the eight kinds by type: a new kind must join them.
    let mut kinds = MESSAGE_KINDS.to_vec();
    kinds.sort_unstable();
    assert_eq!(kinds, (1..=8).collect::<Vec<u8>>());
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    let mut seen = [false; 9];
    for _ in 0..2000 {
        let frame = valid_frame().new_tree(&mut runner).map(|t| t.current()).unwrap_or_default();
        assert_eq!(codec::check_frame(&frame), 1, "a valid frame is accepted as exactly one kind");
        seen[frame[6] as usize] = true;
    }
    assert_eq!(seen, [false, true, true, true, true, true, true, true, true], "valid_frame draws every kind");
}

/// A string field whose length claims far more bytes than the frame holds must not make the
/// decoder allocate that much: this 13-byte frame allocated 64 MiB before messages.rs read
/// strings borrowed (bincode's `String` allocates the claimed length before reading it).
#[test]
fn a_forged_string_length_allocates_nothing_near_it() {
    alloc::assert_counting();
    let mut frame = encode(&StreamDemand { learner: "l".into(), n: 1, wanted_total: 1 });
    frame.truncate(HEADER_LEN);
    frame.extend_from_slice(&varint((64 << 20) - 64));
    frame.push(b'x');
    let (r, peak) = alloc::peak_during(|| decode::<StreamDemand>(&frame));
    assert_eq!(r.map_err(|e| e.reason()), Err("malformed"));
    assert!(peak <= codec::memory_bound(frame.len()), "a {}-byte frame allocated {peak} bytes", frame.len());
}

/// The memory bound holds for the largest frames too, where a sequence outgrows serde's 1 MiB
/// preallocation and doubles: a million one-byte varints (8 bytes each in memory), and big
/// batches of transitions and priorities.
#[test]
fn large_frames_stay_within_the_memory_bound() {
    alloc::assert_counting();
    let n = 1 << 20;
    let reply = SampleReply {
        transitions: Vec::new(),
        policy_versions: vec![7; n],
        inserted_total: 1,
        ids: (0..n as u64).map(|i| i % 200).collect(),
        weights: Vec::new(),
    };
    let priorities = PriorityUpdate { ids: vec![3; n], priorities: vec![0.5; n] };
    let state = JointState { robot: [0.5; 6], humans: vec![[0.25; 5]; 7] };
    let t = Transition {
        state: state.clone(),
        action: 1,
        reward: 0.0,
        next_state: state,
        terminated: false,
        truncated: false,
        dt: 0.25,
    };
    let items = (0..20_000).map(|i| TransitionItem { episode: 1, step: i, transition: t.clone() }).collect();
    let batch = TransitionBatch { worker: "w".into(), policy_version: 1, epsilon: 0.1, items };
    for frame in [encode(&reply), encode(&priorities), encode(&batch)] {
        // check_frame asserts the bound for each kind it decodes the frame as.
        assert_eq!(codec::check_frame(&frame), 1);
    }
}

proptest! {
    #![proptest_config(cases::config(3000))]

    /// Random bytes, bare or behind a valid header of any kind byte, as every kind.
    #[test]
    fn random_bytes(bytes in vec(any::<u8>(), 0..700), kind in prop_oneof![1u8..=7, any::<u8>()], framed in any::<bool>()) {
        let mut input = Vec::new();
        if framed {
            input.extend_from_slice(b"SSTR");
            input.extend_from_slice(&SCHEMA_VERSION.to_le_bytes());
            input.push(kind);
        }
        input.extend_from_slice(&bytes);
        codec::check_frame(&input);
    }

    /// Valid frames with up to four mutations (bit flips, bincode's special bytes, truncations,
    /// extensions, insertions, removals, forged varints — lengths, counts — and copied runs).
    #[test]
    fn mutated_frames(frame in valid_frame(), mutations in vec(byte_mutation(), 1..5)) {
        let mut bytes = frame;
        for m in &mutations {
            apply_bytes(&mut bytes, m);
        }
        codec::check_frame(&bytes);
    }

    /// Every strict prefix of a valid frame is refused as `short` or `malformed`.
    #[test]
    fn truncated_frames(frame in valid_frame(), at in any::<Index>()) {
        let len = at.index(frame.len());
        let expected = if len < HEADER_LEN { "short" } else { "malformed" };
        prop_assert_eq!(check_own_kind(&frame[..len], frame[6]).map_err(|e| e.reason()), Err(expected));
    }

    /// A valid frame with bytes after it is refused as `trailing`, counting them.
    #[test]
    fn extended_frames(frame in valid_frame(), extra in vec(any::<u8>(), 1..64)) {
        let mut bytes = frame.clone();
        bytes.extend_from_slice(&extra);
        prop_assert_eq!(check_own_kind(&bytes, frame[6]), Err(DecodeError::Trailing { extra: extra.len() }));
    }

    /// The first field of five kinds is a string's or a sequence's length: one longer than what
    /// is left of the frame is refused, without allocating for it.
    #[test]
    fn forged_first_length(frame in valid_frame(), extra in prop_oneof![select(INTERESTING_U64.to_vec()), any::<u64>()]) {
        let kind = frame[6];
        if kind == Weights::KIND || kind == SampleRequest::KIND {
            // Their first field is a number, not a length.
            return Ok(());
        }
        let rest = (frame.len() - HEADER_LEN) as u64;
        let mut bytes = frame[..HEADER_LEN].to_vec();
        bytes.extend_from_slice(&varint(rest.saturating_add(1).saturating_add(extra)));
        let old = frame[HEADER_LEN];
        let old_len = match old { 251 => 3, 252 => 5, 253 => 9, _ => 1 };
        bytes.extend_from_slice(&frame[HEADER_LEN + old_len..]);
        let reason = check_own_kind(&bytes, kind).map_err(|e| e.reason());
        prop_assert!(matches!(reason, Err("malformed" | "too_large")), "{:?}", reason);
    }

    /// Weights: a byte of the safetensors changed in flight, or a forged checksum, is refused
    /// as `checksum` with both sums; the checksum recomputed, the message decodes.
    #[test]
    fn weights_checksum(w in weights(), at in any::<Index>(), mask in 1u8.., forged in any::<u32>()) {
        prop_assume!(!w.safetensors.is_empty());
        let mut frame = encode(&w);
        let start = HEADER_LEN + 1
            + varint(w.epoch).len()
            + varint(w.version).len()
            + varint(w.learner_step).len()
            + varint(w.env_steps).len()
            + varint(w.safetensors.len() as u64).len();
        prop_assert_eq!(&frame[start..start + w.safetensors.len()], w.safetensors.as_slice());
        let i = at.index(w.safetensors.len());
        frame[start + i] ^= mask;
        let mut flipped = w.safetensors.clone();
        flipped[i] ^= mask;
        let actual = crc32(&flipped);
        prop_assert_eq!(codec::check_as::<Weights>(&frame), Err(DecodeError::Checksum { expected: w.checksum, actual }));

        let mut bad = w.clone();
        bad.checksum = forged;
        let r = codec::check_as::<Weights>(&encode(&bad));
        if forged == w.checksum {
            prop_assert_eq!(r, Ok(w.clone()));
        } else {
            prop_assert_eq!(r, Err(DecodeError::Checksum { expected: forged, actual: w.checksum }));
        }

        let fixed = Weights::new(w.kind, w.version, w.learner_step, w.env_steps, flipped);
        prop_assert_eq!(codec::check_as::<Weights>(&encode(&fixed)), Ok(fixed));
    }
}

fn crc32(bytes: &[u8]) -> u32 {
    Weights::new(WeightsKind::Policy, 0, 0, 0, bytes.to_vec()).checksum
}

// ---- the eval JSON ----

/// A JSON value for a request field: of the right type or not, at the edges.
fn json_value() -> impl Strategy<Value = String> {
    prop_oneof![
        select(vec![
            "null",
            "true",
            "0",
            "-1",
            "1",
            "1000",
            "1001",
            "18446744073709551615",
            "18446744073709551616",
            "1e400",
            "-0",
            "0.5",
            "\"\"",
            "\" \"",
            "\"paper_s3\"",
            "\"social-astar\"",
            "\"../x\"",
            "[]",
            "{}",
            "\"\\u0000\"",
            "\"\\ud800\"",
            "\"\\uD83D\\uDE00\"",
            "[[[[[[[[[[1]]]]]]]]]]",
        ])
        .prop_map(str::to_owned),
        "[a-z_ ]{0,12}".prop_map(|s| format!("{s:?}")),
        any::<i64>().prop_map(|x| x.to_string()),
        any::<f64>().prop_map(|x| if x.is_finite() { format!("{x:e}") } else { "1e999".to_owned() }),
        (1usize..3000).prop_map(|n| format!("{}0{}", "[".repeat(n), "]".repeat(n))),
        // A scenario file, valid or not: the evaluator parses it next (fuzz_scenario covers it).
        "[a-z=\\[\\]\\n .0-9\"]{0,60}".prop_map(|s| format!("{s:?}")),
    ]
}

const FIELDS: [&str; 9] =
    ["scenario", "scenario_toml", "policy", "episodes", "seed", "checkpoint", "weights_version", "episdoes", ""];

/// A request-like JSON object: some fields (known or not, perhaps twice) with any values, then
/// perhaps a few byte mutations.
fn request_text() -> impl Strategy<Value = Vec<u8>> {
    (vec((select(FIELDS.to_vec()), json_value()), 0..8), vec(byte_mutation(), 0..3)).prop_map(|(fields, mutations)| {
        let body: Vec<String> = fields.iter().map(|(k, v)| format!("{k:?}: {v}")).collect();
        let mut bytes = format!("{{{}}}", body.join(", ")).into_bytes();
        for m in &mutations {
            apply_bytes(&mut bytes, m);
        }
        bytes
    })
}

fn finite() -> impl Strategy<Value = f64> {
    prop_oneof![0.0f64..1.0, -1e4f64..1e4, any::<f64>().prop_filter("finite", |x| x.is_finite())]
}

fn mean_std() -> impl Strategy<Value = Option<MeanStd>> {
    proptest::option::of((finite(), finite()).prop_map(|(mean, std)| MeanStd { mean, std }))
}

fn record() -> impl Strategy<Value = EpisodeRecord> {
    (
        (any::<u64>(), outcome(), proptest::option::of(finite()), finite(), proptest::option::of(finite())),
        (proptest::option::of(finite()), any::<u32>(), any::<u32>(), finite(), finite(), finite(), finite()),
        (any::<u32>(), any::<u32>(), finite(), proptest::option::of(finite())),
    )
        .prop_map(
            |(
                (seed, outcome, nav, path, min_d),
                (min_c, steps, discomfort, ret, total, shortest, spl),
                (ps, stopped, stopped_s, irregularity),
            )| {
                EpisodeRecord {
                    seed,
                    outcome,
                    nav_time_s: nav,
                    path_length_m: path,
                    min_distance_m: min_d,
                    min_center_distance_m: min_c,
                    steps: steps as usize,
                    discomfort_steps: discomfort as usize,
                    discounted_return: ret,
                    total_reward: total,
                    shortest_path_m: shortest,
                    spl,
                    personal_space_steps: ps as usize,
                    stopped_steps: stopped as usize,
                    stopped_s,
                    path_irregularity: irregularity,
                    trajectory: None,
                }
            },
        )
}

fn metrics() -> impl Strategy<Value = Metrics> {
    (
        ("[ -~]{0,20}", "[ -~]{0,20}", any::<u32>(), any::<u64>(), finite(), finite(), finite()),
        (mean_std(), mean_std(), mean_std(), mean_std(), finite(), proptest::option::of(finite())),
        (finite(), finite(), finite(), mean_std(), mean_std(), vec(record(), 0..4)),
    )
        .prop_map(
            |(
                (scenario, policy, episodes, seed, success, collision, timeout),
                (nav, path, min_d, min_c, discomfort, ret),
                (spl, ps, stopped, stopped_s, irregularity, per_episode),
            )| {
                Metrics {
                    scenario,
                    policy,
                    episodes: episodes as usize,
                    seed,
                    success_rate: success,
                    collision_rate: collision,
                    timeout_rate: timeout,
                    nav_time_s: nav,
                    path_length_m: path,
                    min_distance_m: min_d,
                    min_center_distance_m: min_c,
                    discomfort_frequency: discomfort,
                    discounted_return: ret,
                    spl,
                    personal_space_compliance: ps,
                    stopped_share: stopped,
                    stopped_s,
                    path_irregularity: irregularity,
                    per_episode,
                }
            },
        )
}

proptest! {
    #![proptest_config(cases::config(3000))]

    #[test]
    fn eval_requests(bytes in prop_oneof![3 => request_text(), 1 => vec(any::<u8>(), 0..200)]) {
        eval::check_request(&bytes);
    }

    /// Replies: metrics.json of any finite figures round-trips exactly; mutated, it is refused
    /// with a position or parses to something that round-trips.
    #[test]
    fn eval_replies(m in metrics(), error in "[ -~\\u{e9}]{0,40}", mutations in vec(byte_mutation(), 0..3)) {
        let ok = encode_eval_reply(&EvalReply::Ok(m.clone()));
        prop_assert!(eval::check_reply(&ok), "metrics.json refused: {}", String::from_utf8_lossy(&ok));
        prop_assert_eq!(socialstar_proto::decode_eval_reply(&ok), Ok(EvalReply::Ok(m)));
        let err = encode_eval_reply(&EvalReply::error(error.clone()));
        prop_assert_eq!(socialstar_proto::decode_eval_reply(&err), Ok(EvalReply::error(error)));
        for mut bytes in [ok, err] {
            for mu in &mutations {
                apply_bytes(&mut bytes, mu);
            }
            eval::check_reply(&bytes);
        }
    }
}
