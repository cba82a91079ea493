//! The binary codec: round trips of every message, and every way a frame is refused.

mod common;
use proptest::collection::vec;
use proptest::prelude::*;
use socialstar_proto::{
    decode, encode, encode_into, DecodeError, EpisodeSummary, Message, PriorityUpdate, RolloutSegment, RolloutStep,
    SampleReply, SampleRequest, StreamDemand, Transition, TransitionBatch, TransitionItem, Weights, WeightsKind,
    DECODE_REASONS, HEADER_LEN, MESSAGE_KINDS, SCHEMA_VERSION,
};
use socialstar_sim::env::{JointState, Outcome};

/// Any f32 but NaN (which would not compare equal to itself), negatives, infinities and
/// subnormals included.
fn float() -> impl Strategy<Value = f32> {
    use proptest::num::f32 as f;
    f::POSITIVE | f::NEGATIVE | f::NORMAL | f::SUBNORMAL | f::ZERO | f::INFINITE
}

fn float64() -> impl Strategy<Value = f64> {
    use proptest::num::f64 as f;
    f::POSITIVE | f::NEGATIVE | f::NORMAL | f::SUBNORMAL | f::ZERO | f::INFINITE
}

fn name() -> impl Strategy<Value = String> {
    "[a-z0-9-]{1,20}"
}

fn transition() -> impl Strategy<Value = Transition> {
    common::transition(float, 10)
}

fn batch() -> impl Strategy<Value = TransitionBatch> {
    let item = (any::<u64>(), any::<u32>(), transition()).prop_map(|(episode, step, transition)| TransitionItem {
        episode,
        step,
        transition,
    });
    (name(), any::<u64>(), float(), vec(item, 0..8))
        .prop_map(|(worker, policy_version, epsilon, items)| TransitionBatch { worker, policy_version, epsilon, items })
}

fn outcome() -> impl Strategy<Value = Outcome> {
    prop_oneof![Just(Outcome::Running), Just(Outcome::Success), Just(Outcome::Collision), Just(Outcome::Timeout)]
}

fn episode() -> impl Strategy<Value = EpisodeSummary> {
    (name(), any::<u64>(), outcome(), float64(), float64(), any::<u32>(), any::<u64>(), name(), any::<bool>()).prop_map(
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
        )| EpisodeSummary {
            worker,
            episode,
            outcome,
            discounted_return,
            total_reward,
            steps,
            policy_version,
            scenario,
            demonstration,
        },
    )
}

fn weights() -> impl Strategy<Value = Weights> {
    (
        prop_oneof![Just(WeightsKind::Policy), Just(WeightsKind::Target)],
        any::<u64>(),
        any::<u64>(),
        any::<u64>(),
        vec(any::<u8>(), 0..2048),
    )
        .prop_map(|(kind, version, learner_step, env_steps, bytes)| {
            Weights::new(kind, version, learner_step, env_steps, bytes)
        })
}

fn round_trip<M: Message + PartialEq + std::fmt::Debug>(msg: &M) -> Result<(), TestCaseError> {
    let bytes = encode(msg);
    let back: M = decode(&bytes).map_err(|e| TestCaseError::fail(e.to_string()))?;
    prop_assert_eq!(&back, msg);
    // A reused buffer, dirty and of any capacity, gives the same bytes.
    let mut buf = vec![0xAA; 3];
    encode_into(msg, &mut buf);
    prop_assert_eq!(buf, bytes);
    Ok(())
}

proptest! {
    #[test]
    fn transition_batch_round_trips(b in batch()) {
        round_trip(&b)?;
    }

    #[test]
    fn episode_summary_round_trips(e in episode()) {
        round_trip(&e)?;
    }

    #[test]
    fn weights_round_trip(w in weights()) {
        round_trip(&w)?;
    }

    #[test]
    fn sample_request_round_trips(n in any::<u32>()) {
        round_trip(&SampleRequest { n })?;
    }

    #[test]
    fn sample_reply_round_trips(transitions in vec(transition(), 0..6), inserted_total in any::<u64>(), prioritized in any::<bool>()) {
        let policy_versions = (0..transitions.len() as u64).collect();
        let (ids, weights) = if prioritized {
            ((0..transitions.len() as u64).map(|k| k * 7).collect(), vec![0.5; transitions.len()])
        } else {
            (Vec::new(), Vec::new())
        };
        round_trip(&SampleReply { transitions, policy_versions, inserted_total, ids, weights })?;
    }

    #[test]
    fn priority_update_round_trips(pairs in vec((any::<u64>(), 0.0f32..1e6), 0..40)) {
        let (ids, priorities) = pairs.into_iter().unzip();
        round_trip(&PriorityUpdate { ids, priorities })?;
    }

    #[test]
    fn stream_demand_round_trips(n in any::<u32>(), wanted_total in any::<u64>()) {
        round_trip(&StreamDemand { learner: "learner-1".into(), n, wanted_total })?;
    }

    /// Random bytes, and random bytes behind a valid header, are refused, never a panic.
    #[test]
    fn random_bytes_never_panic(bytes in vec(any::<u8>(), 0..512), kind in 1u8..=8) {
        let mut framed = b"SSTR".to_vec();
        framed.extend_from_slice(&SCHEMA_VERSION.to_le_bytes());
        framed.push(kind);
        framed.extend_from_slice(&bytes);
        for b in [&bytes, &framed] {
            check_reason(decode::<TransitionBatch>(b))?;
            check_reason(decode::<EpisodeSummary>(b))?;
            check_reason(decode::<Weights>(b))?;
            check_reason(decode::<SampleRequest>(b))?;
            check_reason(decode::<SampleReply>(b))?;
            check_reason(decode::<PriorityUpdate>(b))?;
            check_reason(decode::<StreamDemand>(b))?;
            check_reason(decode::<RolloutSegment>(b))?;
        }
    }

    /// Flipping any one byte of a valid frame is refused or decodes to something, never a panic.
    #[test]
    fn flipped_bytes_never_panic(b in batch(), at in any::<prop::sample::Index>(), mask in 1u8..) {
        let mut bytes = encode(&b);
        let i = at.index(bytes.len());
        bytes[i] ^= mask;
        check_reason(decode::<TransitionBatch>(&bytes))?;
    }
}

fn check_reason<M>(r: Result<M, DecodeError>) -> Result<(), TestCaseError> {
    if let Err(e) = r {
        prop_assert!(DECODE_REASONS.contains(&e.reason()), "{e}");
        prop_assert!(!e.to_string().is_empty());
    }
    Ok(())
}

fn reason<M: std::fmt::Debug>(r: Result<M, DecodeError>) -> &'static str {
    match r {
        Ok(m) => panic!("decoded {m:?}"),
        Err(e) => e.reason(),
    }
}

fn sample_batch() -> TransitionBatch {
    let state = |k: f32| JointState { robot: [k, -k, 0.5, -0.5, 0.3, 1.0], humans: vec![[k; 5], [-k; 5], [0.25; 5]] };
    TransitionBatch {
        worker: "w1".into(),
        policy_version: 12,
        epsilon: 0.1,
        items: (0..4)
            .map(|i| TransitionItem {
                episode: 7,
                step: i,
                transition: Transition {
                    state: state(i as f32),
                    action: 40,
                    reward: -0.01,
                    next_state: state(i as f32 + 1.0),
                    terminated: i == 3,
                    truncated: false,
                    dt: 0.25,
                },
            })
            .collect(),
    }
}

#[test]
fn every_truncation_is_refused() {
    let bytes = encode(&sample_batch());
    assert_eq!(decode::<TransitionBatch>(&bytes), Ok(sample_batch()));
    for len in 0..bytes.len() {
        let r = decode::<TransitionBatch>(&bytes[..len]);
        let expected = if len < HEADER_LEN { "short" } else { "malformed" };
        assert_eq!(reason(r), expected, "prefix of {len} of {} bytes", bytes.len());
    }
}

#[test]
fn other_version_is_refused() {
    let mut bytes = encode(&sample_batch());
    for v in [0u16, SCHEMA_VERSION + 1, u16::MAX] {
        bytes[4..6].copy_from_slice(&v.to_le_bytes());
        let r = decode::<TransitionBatch>(&bytes);
        assert_eq!(r, Err(DecodeError::Version { found: v }));
    }
}

#[test]
fn other_magic_is_refused() {
    let mut bytes = encode(&sample_batch());
    bytes[0] = b'X';
    assert_eq!(reason(decode::<TransitionBatch>(&bytes)), "magic");
    assert_eq!(reason(decode::<TransitionBatch>(b"{\"json\": true}")), "magic");
}

#[test]
fn other_kind_is_refused() {
    let w = encode(&Weights::new(WeightsKind::Policy, 1, 2, 3, vec![1, 2, 3]));
    assert_eq!(
        decode::<TransitionBatch>(&w),
        Err(DecodeError::Kind { found: Weights::KIND, expected: TransitionBatch::KIND })
    );
    let b = encode(&sample_batch());
    assert_eq!(reason(decode::<Weights>(&b)), "kind");
    assert_eq!(reason(decode::<SampleReply>(&encode(&SampleRequest { n: 3 }))), "kind");
}

#[test]
fn trailing_bytes_are_refused() {
    let mut bytes = encode(&sample_batch());
    bytes.push(0);
    assert_eq!(decode::<TransitionBatch>(&bytes), Err(DecodeError::Trailing { extra: 1 }));
    let mut bytes = encode(&SampleRequest { n: 1 });
    bytes.extend_from_slice(&encode(&SampleRequest { n: 2 }));
    assert_eq!(reason(decode::<SampleRequest>(&bytes)), "trailing");
}

#[test]
fn corrupt_weights_fail_the_checksum() {
    let bytes: Vec<u8> = (0..4096u32).map(|i| (i * 31 % 251) as u8).collect();
    let w = Weights::new(WeightsKind::Target, 3, 100, 5000, bytes);
    let mut frame = encode(&w);
    assert_eq!(decode::<Weights>(&frame).as_ref(), Ok(&w));
    let start = frame.windows(w.safetensors.len()).position(|s| s == w.safetensors.as_slice());
    let at = start.unwrap_or(0) + 100;
    assert!(start.is_some());
    frame[at] ^= 0x40;
    let err = decode::<Weights>(&frame).err();
    assert!(matches!(err, Some(DecodeError::Checksum { expected, .. }) if expected == w.checksum), "{err:?}");
    assert_eq!(err.map(|e| e.reason()), Some("checksum"));

    // A message built with a wrong checksum is refused too.
    let mut forged = w.clone();
    forged.checksum ^= 1;
    assert_eq!(reason(decode::<Weights>(&encode(&forged))), "checksum");
}

#[test]
fn inconsistent_priorities_and_bad_learner_ids_are_refused() {
    let bad = PriorityUpdate { ids: vec![1, 2], priorities: vec![0.5] };
    assert_eq!(reason(decode::<PriorityUpdate>(&encode(&bad))), "malformed");
    let nan = PriorityUpdate { ids: vec![1], priorities: vec![f32::NAN] };
    assert_eq!(reason(decode::<PriorityUpdate>(&encode(&nan))), "malformed");
    let hostile = StreamDemand { learner: "a/**".into(), n: 64, wanted_total: 1 };
    assert_eq!(reason(decode::<StreamDemand>(&encode(&hostile))), "malformed");
}

#[test]
fn garbage_payload_is_malformed() {
    let empty = SampleReply {
        transitions: Vec::new(),
        policy_versions: Vec::new(),
        inserted_total: 0,
        ids: Vec::new(),
        weights: Vec::new(),
    };
    let mut bytes = encode(&empty);
    bytes.truncate(HEADER_LEN);
    bytes.extend_from_slice(&[0xff; 16]);
    assert_eq!(reason(decode::<SampleReply>(&bytes)), "malformed");
    // A bool that is neither 0 nor 1.
    let mut bytes = encode(&sample_batch());
    let last_item_terminated = bytes.len() - 4 - 2;
    assert_eq!(bytes[last_item_terminated], 1);
    bytes[last_item_terminated] = 2;
    assert_eq!(reason(decode::<TransitionBatch>(&bytes)), "malformed");
}

#[test]
fn the_kind_bytes_are_one_to_eight_and_random_frames_test_them_all() {
    let mut kinds = MESSAGE_KINDS.to_vec();
    kinds.sort_unstable();
    // `random_bytes_never_panic` frames kinds 1..=8: a new message must widen it too.
    assert_eq!(kinds, (1..=8).collect::<Vec<u8>>());
}

#[test]
fn every_reason_has_a_label() {
    let errors = [
        DecodeError::Short { len: 0 },
        DecodeError::Magic { found: *b"JUNK" },
        DecodeError::Version { found: 9 },
        DecodeError::Kind { found: 1, expected: 2 },
        DecodeError::Malformed { detail: "x".into() },
        DecodeError::Trailing { extra: 1 },
        DecodeError::Checksum { expected: 1, actual: 2 },
        DecodeError::TooLarge { len: usize::MAX },
    ];
    let labels: Vec<&str> = errors.iter().map(DecodeError::reason).collect();
    assert_eq!(labels, DECODE_REASONS);
}

fn rollout() -> RolloutSegment {
    let step = RolloutStep {
        robot: vec![0.5; 9],
        edges: vec![1.0, -2.0, 15.0, 15.0],
        mask: vec![1.0, 0.0],
        start: true,
        action: [0.3, -0.1],
        log_prob: -1.2,
        value: 0.7,
        reward: -0.25,
        done: false,
    };
    RolloutSegment {
        worker: "worker-0".into(),
        epoch: 2,
        policy_version: 5,
        hidden0: vec![0.0; 4],
        steps: vec![step.clone(), RolloutStep { start: false, done: true, ..step }],
        bootstrap: 0.0,
    }
}

#[test]
fn a_rollout_segment_round_trips_and_an_untrainable_one_is_refused() {
    let seg = rollout();
    assert_eq!(decode::<RolloutSegment>(&encode(&seg)).unwrap(), seg);
    let mut empty = rollout();
    empty.steps.clear();
    let mut nan = rollout();
    nan.steps[1].reward = f32::NAN;
    let mut ragged = rollout();
    ragged.steps[1].edges.push(0.0);
    let mut mask = rollout();
    mask.steps[0].mask[1] = 0.5;
    let mut huge = rollout();
    huge.hidden0[0] = 1e9;
    for (bad, why) in [(empty, "no step"), (nan, "step 1"), (ragged, "widths"), (mask, "mask"), (huge, "GRU state")] {
        let e = decode::<RolloutSegment>(&encode(&bad)).unwrap_err();
        assert_eq!(e.reason(), "malformed");
        assert!(e.to_string().contains(why), "{e}");
    }
}
