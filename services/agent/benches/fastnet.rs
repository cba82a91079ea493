//! The hand-written network path (`fastnet`) against candle on one core, 7 pedestrians per
//! state: a decision's forward (81 and 80 states) and a learner update at batch 64. Run with
//! `RAYON_NUM_THREADS=1 cargo bench -p socialstar-agent --bench fastnet`.

use candle_core::Device;
use criterion::{criterion_group, criterion_main, Criterion};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use socialstar_agent::dqn::{DqnConfig, Learner, Network};
use socialstar_agent::fastnet::{FastNet, FastTrainer, Workspace};
use socialstar_agent::features::StateBatch;
use socialstar_agent::model::NetworkConfig;
use socialstar_agent::replay::TransitionBatch;
use std::hint::black_box;

const HUMANS: usize = 7;

/// `len` states with all 7 pedestrians real, features in the ranges the simulator produces.
fn states(len: usize, rng: &mut ChaCha8Rng) -> StateBatch {
    let mut b = StateBatch::new(HUMANS);
    for _ in 0..len {
        let robot = [
            rng.random_range(0.0..8.0),
            rng.random_range(-3.1..3.1),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            0.3,
            1.0,
        ];
        let humans: Vec<[f32; 5]> = (0..HUMANS)
            .map(|_| {
                [
                    rng.random_range(-5.0..5.0),
                    rng.random_range(-5.0..5.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    0.6,
                ]
            })
            .collect();
        b.push_parts(&robot, &humans);
    }
    b
}

fn forward(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let net = Network::new(&NetworkConfig::default(), &Device::Cpu, 0).expect("network");
    let fast = FastNet::from_network(&net).expect("fastnet");
    let mut group = c.benchmark_group("forward_7_humans");
    for len in [81, 80] {
        let batch = states(len, &mut rng);
        let (mut ws, mut out) = (Workspace::new(), Vec::new());
        group.bench_function(format!("fastnet_{len}_states"), |b| {
            b.iter(|| {
                fast.forward(black_box(&batch), &mut ws, &mut out).expect("forward");
                black_box(out[0])
            })
        });
        group.bench_function(format!("candle_{len}_states"), |b| {
            b.iter(|| black_box(net.net.values(black_box(&batch), &Device::Cpu).expect("values")))
        });
    }
    group.finish();
}

fn update(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut batch = TransitionBatch::new(HUMANS);
    batch.states = states(64, &mut rng);
    batch.next_states = states(64, &mut rng);
    batch.rewards = (0..64).map(|_| rng.random_range(-0.25..1.0)).collect();
    batch.discounts = (0..64).map(|i| if i % 10 == 0 { 0.0 } else { 0.9975 }).collect();
    let mut learner = Learner::new(&NetworkConfig::default(), DqnConfig::default(), &Device::Cpu, 0).expect("learner");
    let mut trainer = FastTrainer::from_learner(&learner).expect("trainer");
    let mut group = c.benchmark_group("update_batch64_7_humans");
    group.bench_function("fastnet", |b| b.iter(|| black_box(trainer.update(black_box(&batch)).expect("update"))));
    group.bench_function("candle", |b| b.iter(|| black_box(learner.update(black_box(&batch)).expect("update"))));
    group.finish();
}

criterion_group!(benches, forward, update);
criterion_main!(benches);
