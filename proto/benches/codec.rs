//! The codec on the cluster's two heavy messages: a worker's batch of 64 transitions with 7
//! pedestrians each, and a 400 KB set of weights.
//!
//! `cargo bench -p socialstar-proto --bench codec -- --warm-up-time 1 --measurement-time 3`

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use socialstar_proto::{
    decode, encode, encode_into, Transition, TransitionBatch, TransitionItem, Weights, WeightsKind,
};
use socialstar_sim::env::JointState;
use std::hint::black_box;

const TRANSITIONS: usize = 64;
const HUMANS: usize = 7;
const WEIGHTS_BYTES: usize = 400_000;

fn state(k: f32) -> JointState {
    JointState {
        robot: [k, -0.5 * k, 0.8, -0.1, 0.3, 1.0],
        humans: (0..HUMANS).map(|h| [h as f32 - k, k * 0.5, -0.3, 0.2, 0.6]).collect(),
    }
}

fn batch() -> TransitionBatch {
    TransitionBatch {
        worker: "worker-3".into(),
        policy_version: 1234,
        epsilon: 0.05,
        items: (0..TRANSITIONS)
            .map(|i| TransitionItem {
                episode: 98_765,
                step: i as u32,
                transition: Transition {
                    state: state(i as f32 * 0.1),
                    action: (i * 7 % 81) as u16,
                    reward: -0.0125,
                    next_state: state(i as f32 * 0.1 + 0.1),
                    terminated: false,
                    truncated: false,
                    dt: 0.25,
                },
            })
            .collect(),
    }
}

fn weights() -> Weights {
    let bytes = (0..WEIGHTS_BYTES as u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 24) as u8).collect();
    Weights::new(WeightsKind::Policy, 42, 10_000, 1_000_000, bytes)
}

fn bench(c: &mut Criterion) {
    let b = batch();
    let frame = encode(&b);
    let mut g = c.benchmark_group("transition_batch_64x7h");
    g.throughput(Throughput::Elements(TRANSITIONS as u64));
    let mut buf = Vec::new();
    g.bench_function("encode_into", |bench| bench.iter(|| encode_into(black_box(&b), &mut buf)));
    g.bench_function("encode", |bench| bench.iter(|| encode(black_box(&b))));
    g.bench_function("decode", |bench| bench.iter(|| decode::<TransitionBatch>(black_box(&frame))));
    g.finish();

    let w = weights();
    let frame = encode(&w);
    let mut g = c.benchmark_group("weights_400kB");
    g.throughput(Throughput::Bytes(frame.len() as u64));
    let mut buf = Vec::new();
    g.bench_function("encode_into", |bench| bench.iter(|| encode_into(black_box(&w), &mut buf)));
    g.bench_function("decode", |bench| bench.iter(|| decode::<Weights>(black_box(&frame))));
    g.finish();

    println!("frame sizes: batch of {TRANSITIONS} = {} bytes, weights = {} bytes", encode(&b).len(), frame.len());
}

criterion_group!(benches, bench);
criterion_main!(benches);
