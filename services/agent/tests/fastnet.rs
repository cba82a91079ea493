//! The hand-written network path against candle: forward values, every gradient, Adam steps
//! with target resets, NaN-freedom and the weight round trip. Run in release:
//! `cargo test --release -p socialstar-agent --test fastnet`.

use candle_core::{Device, Tensor};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use socialstar_agent::dqn::{DqnConfig, Learner, Loss, Network};
use socialstar_agent::fastnet::{FastNet, FastNetError, FastTrainer, TrainerConfig, Workspace};
use socialstar_agent::features::StateBatch;
use socialstar_agent::model::NetworkConfig;
use socialstar_agent::replay::TransitionBatch;

/// The default widths and some odd ones, including single-layer mlp1, mlp2, attention and head.
fn configs() -> Vec<NetworkConfig> {
    vec![
        NetworkConfig::default(),
        NetworkConfig {
            embed: vec![33, 17],
            feature: vec![9],
            attention: vec![],
            head: vec![13],
            ..NetworkConfig::default()
        },
        NetworkConfig {
            embed: vec![24],
            feature: vec![19, 12, 7],
            attention: vec![11, 5],
            head: vec![],
            ..NetworkConfig::default()
        },
    ]
}

/// `len` states of `slots` slots; pedestrian counts vary over 0..=slots (the first state has
/// none, the second is full), padded slots hold garbage that the mask must hide.
fn states(len: usize, slots: usize, scale: f32, rng: &mut ChaCha8Rng) -> StateBatch {
    let mut b = StateBatch::new(slots);
    for k in 0..len {
        let robot = [
            rng.random_range(0.0..8.0) * scale,
            rng.random_range(-3.1..3.1),
            rng.random_range(-1.0..1.0) * scale,
            rng.random_range(-1.0..1.0),
            0.3,
            1.0,
        ];
        let count = match k {
            0 => 0,
            1 => slots,
            _ => rng.random_range(0..=slots),
        };
        let humans: Vec<[f32; 5]> = (0..count)
            .map(|_| {
                [
                    rng.random_range(-5.0..5.0) * scale,
                    rng.random_range(-5.0..5.0) * scale,
                    rng.random_range(-1.0..1.0) * scale,
                    rng.random_range(-1.0..1.0),
                    rng.random_range(0.4..0.9),
                ]
            })
            .collect();
        b.push_parts(&robot, &humans);
    }
    for (x, m) in b.humans.iter_mut().zip(b.mask.iter().flat_map(|m| [*m; 5])) {
        if m == 0.0 {
            *x = 1e3;
        }
    }
    b
}

fn transitions(len: usize, slots: usize, rng: &mut ChaCha8Rng) -> TransitionBatch {
    let mut t = TransitionBatch::new(slots);
    t.states = states(len, slots, 1.0, rng);
    t.next_states = states(len, slots, 1.0, rng);
    t.rewards = (0..len).map(|_| rng.random_range(-3.0..3.0)).collect();
    t.discounts = (0..len).map(|i| if i % 5 == 0 { 0.0 } else { 0.9975 }).collect();
    t
}

fn candle_values(net: &Network, batch: &StateBatch) -> Vec<f32> {
    net.net.values(batch, &Device::Cpu).unwrap().to_vec1::<f32>().unwrap()
}

fn var(net: &Network, name: &str) -> Tensor {
    net.vars.data().lock().unwrap().get(name).unwrap().as_tensor().clone()
}

fn flat(t: &Tensor) -> Vec<f32> {
    t.flatten_all().unwrap().to_vec1::<f32>().unwrap()
}

fn max_abs(x: &[f32]) -> f32 {
    x.iter().fold(0.0, |a, b| a.max(b.abs()))
}

fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).fold(0.0, |m, (a, b)| m.max((a - b).abs()))
}

#[test]
fn forward_matches_candle() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    // One workspace for every case: stale contents from a bigger batch must not leak.
    let (mut ws, mut out) = (Workspace::new(), Vec::new());
    for (c, cfg) in configs().iter().enumerate() {
        let net = Network::new(cfg, &Device::Cpu, 100 + c as u64).unwrap();
        let fast = FastNet::from_network(&net).unwrap();
        for (len, slots) in [(81, 7), (5, 3), (17, 1), (9, 0), (1, 7), (40, 12)] {
            let batch = states(len, slots, 1.0, &mut rng);
            fast.forward(&batch, &mut ws, &mut out).unwrap();
            let want = candle_values(&net, &batch);
            assert_eq!(out.len(), want.len());
            for (i, (a, b)) in out.iter().zip(&want).enumerate() {
                let tol = 1e-4 * b.abs().max(1e-2);
                assert!((a - b).abs() <= tol, "cfg {c}, {len}×{slots}, state {i}: fastnet {a} vs candle {b}");
            }
        }
    }
    // An empty batch gives no values.
    let fast = FastNet::from_network(&Network::new(&NetworkConfig::default(), &Device::Cpu, 1).unwrap()).unwrap();
    fast.forward(&StateBatch::new(7), &mut ws, &mut out).unwrap();
    assert!(out.is_empty());
}

#[test]
fn malformed_batch_is_an_error() {
    let fast = FastNet::from_network(&Network::new(&NetworkConfig::default(), &Device::Cpu, 1).unwrap()).unwrap();
    let mut batch = states(3, 7, 1.0, &mut ChaCha8Rng::seed_from_u64(1));
    batch.mask.pop();
    assert!(fast.forward(&batch, &mut Workspace::new(), &mut Vec::new()).is_err());
}

#[test]
fn a_non_finite_batch_is_refused_and_leaves_the_weights_as_they_were() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let net = Network::new(&NetworkConfig::default(), &Device::Cpu, 2).unwrap();
    let mut trainer =
        FastTrainer::new(FastNet::from_network(&net).unwrap(), TrainerConfig::from(&DqnConfig::default()));
    let good = transitions(16, 7, &mut rng);
    trainer.update(&good).unwrap();
    let before = trainer.online().params().to_vec();
    // Finite on the wire, but its squared TD error overflows f32: the loss is infinite.
    let mut huge = transitions(16, 7, &mut rng);
    huge.rewards[3] = 1e30;
    let err = trainer.update(&huge).unwrap_err();
    assert!(matches!(err, FastNetError::NonFinite { updates: 1, .. }), "{err}");
    assert_eq!(trainer.online().params(), &before[..], "a refused update changed the weights");
    assert_eq!(trainer.updates(), 1, "a refused update was counted");
    // And the trainer goes on.
    assert!(trainer.update(&good).unwrap().is_finite());
}

/// The candle loss of `Learner::update` on `batch`, built the same way.
fn candle_loss(learner: &Learner, batch: &TransitionBatch, loss: Loss) -> Tensor {
    let y = learner.targets(batch).unwrap();
    let v = learner.online.net.values(&batch.states, &Device::Cpu).unwrap();
    let diff = (v - y).unwrap();
    match loss {
        Loss::Mse => diff.sqr().unwrap().mean_all().unwrap(),
        Loss::Huber => {
            let a = diff.abs().unwrap();
            let quad = a.clamp(0.0, 1.0).unwrap();
            let lin = (&a - &quad).unwrap();
            ((quad.sqr().unwrap() * 0.5).unwrap() + lin).unwrap().mean_all().unwrap()
        }
    }
}

#[test]
fn gradients_match_candle_autograd() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    for (c, cfg) in configs().iter().enumerate() {
        for loss in [Loss::Mse, Loss::Huber] {
            let dqn = DqnConfig { loss, reward_scale: 1.5, ..DqnConfig::default() };
            let mut learner = Learner::new(cfg, dqn, &Device::Cpu, 200 + c as u64).unwrap();
            // A target different from the online net, so the TD target is not trivial.
            learner.target = Network::new(cfg, &Device::Cpu, 300 + c as u64).unwrap();
            let mut trainer = FastTrainer::from_learner(&learner).unwrap();
            let batch = transitions(64, 7, &mut rng);
            let fast_loss = trainer.compute_gradients(&batch).unwrap();
            let l = candle_loss(&learner, &batch, loss);
            let want_loss = l.to_scalar::<f32>().unwrap();
            assert!((fast_loss - want_loss).abs() <= 1e-4 * want_loss.abs(), "loss {fast_loss} vs {want_loss}");
            let grads = l.backward().unwrap();
            let scale = max_abs(trainer.grads());
            for (name, range) in trainer.online().named_ranges() {
                let want = flat(grads.get(&var(&learner.online, &name)).unwrap());
                let got = &trainer.grads()[range];
                // The score's bias has zero gradient in exact arithmetic (softmax ignores a
                // shift): both sides hold rounding noise only.
                if name == format!("attention.{}.bias", cfg.attention.len()) {
                    assert!(max_abs(got).max(max_abs(&want)) <= 1e-5 * scale, "{name}: {got:?} vs {want:?}");
                    continue;
                }
                let err = max_diff(got, &want) / max_abs(&want).max(1e-12);
                assert!(err <= 1e-3, "cfg {c} {loss:?} {name}: relative gradient error {err}");
            }
        }
    }
}

#[test]
fn updates_match_the_candle_learner() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let cases = [
        DqnConfig { learning_rate: 1e-3, target_update: 3, ..DqnConfig::default() },
        DqnConfig { learning_rate: 1e-3, loss: Loss::Huber, grad_clip: 0.5, reward_scale: 2.0, ..DqnConfig::default() },
    ];
    for (c, dqn) in cases.into_iter().enumerate() {
        for (k, cfg) in configs().iter().enumerate() {
            let mut learner = Learner::new(cfg, dqn, &Device::Cpu, 400 + k as u64).unwrap();
            let mut trainer = FastTrainer::from_learner(&learner).unwrap();
            for step in 0..5 {
                let batch = transitions(32, 7, &mut rng);
                let want = learner.update(&batch).unwrap();
                let got = trainer.update(&batch).unwrap();
                assert!(
                    (got - want).abs() <= 1e-4 * want.abs().max(1e-3),
                    "case {c} cfg {k} step {step}: {got} vs {want}"
                );
            }
            assert_eq!(trainer.updates(), learner.updates());
            for (which, fast, net) in
                [("online", trainer.online(), &learner.online), ("target", trainer.target(), &learner.target)]
            {
                let want = FastNet::from_network(net).unwrap();
                for (name, r) in want.named_ranges() {
                    // The score's bias has zero gradient in exact arithmetic (softmax ignores a
                    // shift), so both sides feed Adam rounding noise, which it scales to ±lr.
                    if name == format!("attention.{}.bias", cfg.attention.len()) {
                        continue;
                    }
                    let err = max_diff(&fast.params()[r.clone()], &want.params()[r]);
                    assert!(err <= 1e-4, "case {c} cfg {k}: {which} {name} differs by {err}");
                }
            }
            // The weights did move (a no-op trainer would pass the check above only by luck).
            let start = FastNet::from_network(&Network::new(cfg, &Device::Cpu, 400 + k as u64).unwrap()).unwrap();
            assert!(max_diff(trainer.online().params(), start.params()) > 1e-3);
        }
    }
}

#[test]
fn no_nan_from_finite_input() {
    let mut rng = ChaCha8Rng::seed_from_u64(14);
    let (mut ws, mut out) = (Workspace::new(), Vec::new());
    for (k, cfg) in configs().iter().enumerate() {
        let learner = Learner::new(cfg, DqnConfig::default(), &Device::Cpu, 500 + k as u64).unwrap();
        let mut trainer = FastTrainer::from_learner(&learner).unwrap();
        for (slots, scale) in [(7, 1.0), (7, 100.0), (0, 1.0), (2, 1e4)] {
            let batch = states(30, slots, scale, &mut rng);
            trainer.online().forward(&batch, &mut ws, &mut out).unwrap();
            assert!(out.iter().all(|v| v.is_finite()), "cfg {k} slots {slots} scale {scale}: {out:?}");
            let mut t = transitions(30, slots, &mut rng);
            t.states = batch;
            for _ in 0..3 {
                let loss = trainer.update(&t).unwrap();
                assert!(loss.is_finite(), "cfg {k} slots {slots} scale {scale}: loss {loss}");
            }
            assert!(trainer.grads().iter().all(|g| g.is_finite()));
            assert!(trainer.online().params().iter().all(|p| p.is_finite()));
        }
    }
    // A batch of only empty states.
    let fast = FastNet::from_network(&Network::new(&NetworkConfig::default(), &Device::Cpu, 1).unwrap()).unwrap();
    let mut empty = StateBatch::new(7);
    empty.push_parts(&[1.0, 0.5, 0.0, 0.0, 0.3, 1.0], &[]);
    fast.forward(&empty, &mut ws, &mut out).unwrap();
    assert!(out[0].is_finite());
}

#[test]
fn weights_round_trip_exactly() {
    for cfg in configs() {
        let a = Network::new(&cfg, &Device::Cpu, 1).unwrap();
        let b = Network::new(&cfg, &Device::Cpu, 2).unwrap();
        let fast = FastNet::from_network(&a).unwrap();
        fast.write_into(&b).unwrap();
        for (name, _) in fast.named_ranges() {
            assert_eq!(flat(&var(&a, &name)), flat(&var(&b, &name)), "{name}");
        }
        assert_eq!(FastNet::from_network(&b).unwrap(), fast);
        // copy_from gives an equal net.
        let mut other = FastNet::from_network(&Network::new(&cfg, &Device::Cpu, 3).unwrap()).unwrap();
        assert_ne!(other, fast);
        other.copy_from(&fast);
        assert_eq!(other, fast);
    }
    // Another architecture is refused.
    let fast = FastNet::from_network(&Network::new(&NetworkConfig::default(), &Device::Cpu, 1).unwrap()).unwrap();
    let small = Network::new(&configs()[1], &Device::Cpu, 1).unwrap();
    assert!(fast.write_into(&small).is_err());
}

#[test]
fn polyak_average_follows_the_online_weights_by_tau() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let cfg = NetworkConfig::default();
    let start = FastNet::from_network(&Network::new(&cfg, &Device::Cpu, 3).unwrap()).unwrap();
    let dqn = DqnConfig { polyak: 0.25, ..DqnConfig::default() };
    let mut trainer = FastTrainer::new(start.clone(), TrainerConfig::from(&dqn));
    let mut off = FastTrainer::new(start.clone(), TrainerConfig::from(&DqnConfig::default()));
    let batch = transitions(16, 7, &mut rng);
    let mut want = start.params().to_vec();
    for _ in 0..3 {
        trainer.update(&batch).unwrap();
        off.update(&batch).unwrap();
        // θ̄ ← θ̄ + τ(θ − θ̄), in f32 as the trainer does it.
        want.iter_mut().zip(trainer.online().params()).for_each(|(a, t)| *a += 0.25 * (t - *a));
    }
    assert_eq!(trainer.averaged().params(), &want[..]);
    // The average lags: it is neither the start nor the online weights.
    assert!(max_diff(trainer.averaged().params(), trainer.online().params()) > 1e-6);
    assert!(max_diff(trainer.averaged().params(), start.params()) > 1e-6);
    // Off (τ = 0), the weights judged are the online ones, and the updates are unchanged.
    assert_eq!(off.averaged().params(), off.online().params());
    assert_eq!(off.online().params(), trainer.online().params());
}

#[test]
fn a_restored_trainer_goes_on_exactly_as_the_one_that_saved() {
    let mut rng = ChaCha8Rng::seed_from_u64(33);
    let start = FastNet::from_network(&Network::new(&NetworkConfig::default(), &Device::Cpu, 4).unwrap()).unwrap();
    let dqn = DqnConfig { polyak: 0.1, target_update: 3, ..DqnConfig::default() };
    let batches: Vec<TransitionBatch> = (0..8).map(|_| transitions(16, 7, &mut rng)).collect();
    let mut through = FastTrainer::new(start.clone(), TrainerConfig::from(&dqn));
    for b in &batches[..5] {
        through.update(b).unwrap();
    }
    let saved = through.state();
    // A fresh trainer (another seed's weights) takes the state back, then both go on alike:
    // the online, target and average weights, Adam's moments and the update count agree.
    let other = FastNet::from_network(&Network::new(&NetworkConfig::default(), &Device::Cpu, 9).unwrap()).unwrap();
    let mut resumed = FastTrainer::new(other, TrainerConfig::from(&dqn));
    resumed.restore(saved.clone()).unwrap();
    for b in &batches[5..] {
        assert_eq!(through.update(b).unwrap(), resumed.update(b).unwrap());
    }
    assert_eq!(through.state(), resumed.state());
    // Resuming the weights alone (what a checkpoint holds) is not the same run.
    let mut weights_only = FastTrainer::new(start, TrainerConfig::from(&dqn));
    weights_only
        .set_online(&FastNet::from_network(&Network::new(&NetworkConfig::default(), &Device::Cpu, 4).unwrap()).unwrap())
        .unwrap();
    assert_ne!(weights_only.state(), through.state());
    // A state of the wrong size or with a NaN is refused, and nothing changes.
    let before = resumed.state();
    let mut short = saved.clone();
    short.adam_v.pop();
    let e = resumed.restore(short).unwrap_err().to_string();
    assert!(e.contains("adam_v"), "{e}");
    let mut nan = saved;
    nan.target[0] = f32::NAN;
    let e = resumed.restore(nan).unwrap_err().to_string();
    assert!(e.contains("target"), "{e}");
    assert_eq!(resumed.state(), before);
}
