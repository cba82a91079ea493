//! IARL's numerics against hand-computed values and finite differences.

use super::features::{GraphObs, ROBOT_DIM};
use super::net::{entropy, log_prob, GraphBatch, IarlNet};
use super::ppo::{clip_grad_norm, gae, losses, Ppo, Segment};
use super::{IarlNetConfig, PpoConfig};
use candle_core::{DType, Device, Tensor};

fn small() -> IarlNetConfig {
    IarlNetConfig {
        max_humans: 4,
        predict_steps: 2,
        sensor_range: 5.0,
        self_attention: 8,
        heads: 2,
        attention: 4,
        rnn: 6,
        hidden: 8,
        embedding: 3,
    }
}

/// A graph observation with `people` real slots, the rest padding filled with `pad`.
fn graph(cfg: &IarlNetConfig, people: usize, seed: f32, pad: f32) -> GraphObs {
    let e = cfg.edge_dim();
    let value = |i: usize| ((i as f32 + 1.0) * 0.37 + seed).sin();
    let mut edges = vec![pad; cfg.max_humans * e];
    for (i, v) in edges.iter_mut().enumerate().take(people * e) {
        *v = 2.0 * value(i);
    }
    let mut mask = vec![0.0; cfg.max_humans];
    mask[..people].fill(1.0);
    GraphObs {
        robot: (0..ROBOT_DIM).map(|i| value(100 + i)).collect(),
        edges,
        mask,
        reach: vec![0.6; cfg.max_humans],
        detected: people,
    }
}

fn f64_batch(obs: &[&GraphObs], cfg: &IarlNetConfig) -> GraphBatch {
    let b = GraphBatch::of(obs, cfg, &Device::Cpu).unwrap();
    GraphBatch {
        robot: b.robot.to_dtype(DType::F64).unwrap(),
        edges: b.edges.to_dtype(DType::F64).unwrap(),
        mask: b.mask.to_dtype(DType::F64).unwrap(),
    }
}

#[test]
fn gae_matches_a_hand_computation() {
    // γ = 0.9, λ = 0.8; the episode ends after step 1, so step 0 bootstraps from V_1 and
    // step 1 from nothing.
    let (adv, ret) = gae(&[1.0, 0.0, 2.0], &[0.5, 0.4, 0.3], &[false, true, false], 0.2, 0.9, 0.8);
    // δ_2 = 2 + 0.9·0.2 − 0.3 = 1.88; δ_1 = 0 − 0.4; δ_0 = 1 + 0.9·0.4 − 0.5 = 0.86,
    // A_0 = 0.86 + 0.9·0.8·(−0.4) = 0.572.
    let want_adv = [0.572f32, -0.4, 1.88];
    let want_ret = [1.072f32, 0.0, 2.18];
    for i in 0..3 {
        assert!((adv[i] - want_adv[i]).abs() < 1e-6, "A_{i} = {}", adv[i]);
        assert!((ret[i] - want_ret[i]).abs() < 1e-6, "R_{i} = {}", ret[i]);
    }
}

#[test]
fn clipped_losses_match_a_hand_computation() {
    let d = &Device::Cpu;
    let t = |v: &[f32]| Tensor::new(v, d).unwrap();
    let cfg = PpoConfig { clip: 0.2, value_coef: 0.5, entropy_coef: 0.01, ..PpoConfig::default() };
    // Ratios 1.5 and 0.5 with advantages 1 and −1: min(1.5, 1.2) = 1.2 and min(−0.5, −0.8) = −0.8.
    let new_lp = t(&[1.5f32.ln(), 0.5f32.ln()]);
    let l = losses(
        &new_lp,
        &t(&[0.0, 0.0]),
        &t(&[1.0, -1.0]),
        &t(&[1.0, 0.0]),
        &t(&[0.5, 0.5]),
        &t(&[2.0, 0.0]),
        &Tensor::new(1.0f32, d).unwrap(),
        &cfg,
    )
    .unwrap();
    let s = |x: &Tensor| x.to_scalar::<f32>().unwrap();
    assert!((s(&l.policy) + 0.2).abs() < 1e-6, "{}", s(&l.policy));
    // Values clip to 0.7 and 0.3: max(1.0, 1.69) and max(0.0, 0.09); ½·mean = 0.445.
    assert!((s(&l.value) - 0.445).abs() < 1e-6, "{}", s(&l.value));
    assert!((s(&l.total) - (0.5 * 0.445 - 0.2 - 0.01)).abs() < 1e-6, "{}", s(&l.total));
}

#[test]
fn gaussian_log_prob_and_entropy_match_the_formula() {
    let d = &Device::Cpu;
    let mean = Tensor::new(&[[0.0f64, 1.0]], d).unwrap();
    let log_std = Tensor::new(&[0.0f64, (2.0f64).ln()], d).unwrap();
    let a = Tensor::new(&[[1.0f64, 1.0]], d).unwrap();
    let lp = log_prob(&mean, &log_std, &a).unwrap().to_vec1::<f64>().unwrap()[0];
    let c = 0.5 * (2.0 * std::f64::consts::PI).ln();
    assert!((lp - (-0.5 - c - 2f64.ln() - c)).abs() < 1e-12, "{lp}");
    let h = entropy(&log_std).unwrap().to_scalar::<f64>().unwrap();
    assert!((h - (2.0 * (0.5 + c) + 2f64.ln())).abs() < 1e-12, "{h}");
}

#[test]
fn what_padding_holds_changes_nothing() {
    let cfg = small();
    let net = IarlNet::new(&cfg, &Device::Cpu).unwrap();
    let hidden = net.zero_hidden(1, &Device::Cpu).unwrap();
    let starts = Tensor::new(&[1.0f32], &Device::Cpu).unwrap();
    let out = |g: &GraphObs| {
        let b = GraphBatch::of(&[g], &cfg, &Device::Cpu).unwrap();
        let o = net.step(&b, &hidden, &starts).unwrap();
        let mut v = o.value.to_vec1::<f32>().unwrap();
        v.extend(o.mean.flatten_all().unwrap().to_vec1::<f32>().unwrap());
        v.extend(o.hidden.flatten_all().unwrap().to_vec1::<f32>().unwrap());
        v
    };
    let base = out(&graph(&cfg, 2, 0.0, 15.0));
    for pad in [0.0, -3.0, 1e3] {
        let other = out(&graph(&cfg, 2, 0.0, pad));
        for (a, b) in base.iter().zip(&other) {
            assert!((a - b).abs() < 1e-5, "padding {pad} changed an output: {a} vs {b}");
        }
    }
    // Cutting the padded slots off changes nothing either: decisions pay only for real people.
    let g = graph(&cfg, 2, 0.0, 15.0);
    let cut = GraphBatch::of_slots(&[&g], 2, &cfg, &Device::Cpu).unwrap();
    assert_eq!(cut.edges.dims(), &[1, 2, cfg.edge_dim()]);
    let o = net.step(&cut, &hidden, &starts).unwrap();
    let mut short = o.value.to_vec1::<f32>().unwrap();
    short.extend(o.mean.flatten_all().unwrap().to_vec1::<f32>().unwrap());
    short.extend(o.hidden.flatten_all().unwrap().to_vec1::<f32>().unwrap());
    for (a, b) in base.iter().zip(&short) {
        assert!((a - b).abs() < 1e-5, "cutting the padding changed an output: {a} vs {b}");
    }
    // A real person does change it (the test can fail).
    let more = out(&graph(&cfg, 3, 0.0, 15.0));
    assert!(base.iter().zip(&more).any(|(a, b)| (a - b).abs() > 1e-5));
}

/// A scalar of a short rollout that reaches every parameter: Σ V + Σ μ·c + Σ log π(a).
fn rollout_loss(net: &IarlNet, batch: &GraphBatch, h0: &Tensor, starts: &Tensor, actions: &Tensor) -> Tensor {
    let out = net.unroll(batch, h0, starts).unwrap();
    let lp = log_prob(&out.mean, net.log_std(), actions).unwrap();
    let weights = Tensor::new(&[0.7f64, -1.3], &Device::Cpu).unwrap();
    let mean_term = out.mean.broadcast_mul(&weights).unwrap().sum_all().unwrap();
    ((out.value.sum_all().unwrap() + mean_term).unwrap() + lp.sum_all().unwrap()).unwrap()
}

#[test]
fn gradients_match_finite_differences() {
    let cfg = small();
    let d = &Device::Cpu;
    let net = IarlNet::with_dtype(&cfg, DType::F64, d).unwrap();
    // T = 3 steps of N = 2 streams, time-major; the second stream's episode restarts at step 2.
    let obs: Vec<GraphObs> = (0..6).map(|i| graph(&cfg, 1 + i % 3, i as f32 * 0.3, 15.0)).collect();
    let refs: Vec<&GraphObs> = obs.iter().collect();
    let batch = f64_batch(&refs, &cfg);
    let h0 = Tensor::new(&[[0.1f64, -0.2, 0.3, 0.0, 0.5, -0.1], [0.2, 0.1, -0.3, 0.4, 0.0, 0.2]], d).unwrap();
    let starts = Tensor::new(&[[0.0f64, 1.0], [0.0, 0.0], [0.0, 1.0]], d).unwrap();
    let actions =
        Tensor::new(&[[0.1f64, 0.2], [0.3, -0.1], [0.0, 0.5], [-0.2, 0.2], [0.4, 0.1], [0.2, -0.3]], d).unwrap();
    let grads = rollout_loss(&net, &batch, &h0, &starts, &actions).backward().unwrap();
    let data = net.vars().data().lock().unwrap().clone();
    let mut checked = 0;
    let mut names: Vec<_> = data.keys().cloned().collect();
    names.sort();
    for name in names {
        let var = &data[&name];
        let g = grads.get(var.as_tensor()).unwrap_or_else(|| panic!("no gradient for {name}"));
        let g = g.flatten_all().unwrap().to_vec1::<f64>().unwrap();
        let original = var.as_tensor().copy().unwrap();
        let flat = original.flatten_all().unwrap().to_vec1::<f64>().unwrap();
        // Two entries of every variable: the first and one in the middle.
        for j in [0, flat.len() / 2] {
            let eps = 1e-6;
            let at = |delta: f64| {
                let mut v = flat.clone();
                v[j] += delta;
                var.set(&Tensor::from_vec(v, original.shape(), d).unwrap()).unwrap();
                rollout_loss(&net, &batch, &h0, &starts, &actions).to_scalar::<f64>().unwrap()
            };
            let numeric = (at(eps) - at(-eps)) / (2.0 * eps);
            var.set(&original).unwrap();
            let tol = 1e-5 * (1.0 + numeric.abs());
            assert!((numeric - g[j]).abs() < tol, "{name}[{j}]: backprop {} vs finite difference {numeric}", g[j]);
            checked += 1;
        }
    }
    assert!(checked >= 40, "only {checked} entries checked");
}

#[test]
fn gradient_norm_clipping_scales_to_the_bound() {
    let d = &Device::Cpu;
    let a = candle_core::Var::new(&[1.0f32, 2.0], d).unwrap();
    let b = candle_core::Var::new(&[3.0f32], d).unwrap();
    // loss = 3a₀ + 4a₁ + 12b: gradient (3, 4, 12), norm 13.
    let w = Tensor::new(&[3.0f32, 4.0], d).unwrap();
    let loss = ((a.as_tensor() * &w).unwrap().sum_all().unwrap() + (b.as_tensor() * 12.0).unwrap().sum_all().unwrap())
        .unwrap();
    let mut grads = loss.backward().unwrap();
    let norm = clip_grad_norm(&mut grads, &[a.clone(), b.clone()], 1.3).unwrap();
    assert!((norm - 13.0).abs() < 1e-4);
    let ga = grads.get(a.as_tensor()).unwrap().to_vec1::<f32>().unwrap();
    let gb = grads.get(b.as_tensor()).unwrap().to_vec1::<f32>().unwrap();
    assert!((ga[0] - 0.3).abs() < 1e-4 && (ga[1] - 0.4).abs() < 1e-4 && (gb[0] - 1.2).abs() < 1e-4);
}

#[test]
fn an_update_raises_the_probability_of_an_advantaged_action() {
    let cfg = small();
    let d = &Device::Cpu;
    let net = IarlNet::new(&cfg, d).unwrap();
    let obs = graph(&cfg, 2, 0.0, 15.0);
    let batch = GraphBatch::of(&[&obs], &cfg, d).unwrap();
    let h = net.zero_hidden(1, d).unwrap();
    let one = Tensor::new(&[1.0f32], d).unwrap();
    let out = net.step(&batch, &h, &one).unwrap();
    let mean = out.mean.to_vec2::<f32>().unwrap()[0].clone();
    // Two segments of the same single state: the action +0.5 along x paid, −0.5 did not.
    let segment = |dx: f32, reward: f32| {
        let a = [mean[0] + dx, mean[1]];
        let lp =
            log_prob(&out.mean, net.log_std(), &Tensor::new(&[a], d).unwrap()).unwrap().to_vec1::<f32>().unwrap()[0];
        Segment {
            hidden0: vec![0.0; cfg.rnn],
            obs: vec![obs.clone()],
            starts: vec![1.0],
            actions: vec![a],
            log_probs: vec![lp],
            values: vec![out.value.to_vec1::<f32>().unwrap()[0]],
            rewards: vec![reward],
            dones: vec![true],
            bootstrap: 0.0,
            version: 0,
        }
    };
    let good = segment(0.5, 1.0);
    let bad = segment(-0.5, -1.0);
    let mut ppo = Ppo::new(net, PpoConfig { learning_rate: 1e-2, envs: 2, ..PpoConfig::default() }, 0, d).unwrap();
    let before = good.log_probs[0];
    let stats = ppo.update(&[good.clone(), bad]).unwrap();
    assert_eq!(stats.samples, 2);
    let out = ppo.net.step(&batch, &h, &one).unwrap();
    let after = log_prob(&out.mean, ppo.net.log_std(), &Tensor::new(&[good.actions[0]], d).unwrap())
        .unwrap()
        .to_vec1::<f32>()
        .unwrap()[0];
    assert!(after > before, "log π(good) {before} → {after}");
}
