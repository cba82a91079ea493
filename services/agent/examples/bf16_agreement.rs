//! Would bf16 on the CPU's AMX units keep Social A\*'s decisions? AMX multiplies bf16 operands
//! and accumulates in f32, so this emulates exactly that numerics (every layer's input and
//! weights rounded to bf16, products and sums in f32, ReLU, softmax and the attention mean in
//! f32) and counts, over the decisions of real episodes driven by the f32 policy, how often the
//! emulated values choose another action. As a yardstick it also counts how often candle's f32
//! network, which only sums in another order than FastNet, disagrees with FastNet.
//!
//! ```sh
//! cargo run --release -p socialstar-agent --example bf16_agreement -- \
//!     configs/models/social-astar.safetensors circle_crossing 100
//! ```

mod common;

use candle_core::{DType, Device, Result, Tensor, D};
use socialstar_agent::features::StateBatch;
use socialstar_agent::model::{masked_softmax, Mlp, ValueNet};
use socialstar_agent::{checkpoint, registry};
use socialstar_sim::env::Env;
use socialstar_sim::scenario::Scenario;

/// A value rounded to the nearest bf16 (round to nearest even), kept in f32.
fn bf16(t: &Tensor) -> Result<Tensor> {
    t.to_dtype(DType::BF16)?.to_dtype(DType::F32)
}

fn mlp(m: &Mlp, x: &Tensor) -> Result<Tensor> {
    let mut x = x.clone();
    for (i, layer) in m.layers().iter().enumerate() {
        let y = bf16(&x)?.matmul(&bf16(layer.weight())?.t()?)?;
        x = match layer.bias() {
            Some(b) => y.broadcast_add(b)?,
            None => y,
        };
        if i + 1 < m.layers().len() || m.last_relu() {
            x = x.relu()?;
        }
    }
    Ok(x)
}

/// [`ValueNet::forward`] with every matrix product in AMX's bf16 × bf16 → f32.
fn values_bf16(net: &ValueNet, batch: &StateBatch) -> Result<Vec<f32>> {
    let dev = Device::Cpu;
    let (b, n) = (batch.len(), batch.slots());
    let robot = Tensor::from_slice(&batch.robot, (b, batch.robot_dim()), &dev)?;
    let humans = Tensor::from_slice(&batch.humans, (b, n, batch.human_dim()), &dev)?;
    let mask = Tensor::from_slice(&batch.mask, (b, n), &dev)?;
    let (e_dim, f_dim, rd) = (net.embed_dim(), net.feature_dim(), batch.robot_dim());
    let attended = if n == 0 {
        Tensor::zeros((b, f_dim), DType::F32, &dev)?
    } else {
        let s = robot.unsqueeze(1)?.broadcast_as((b, n, rd))?;
        let x = Tensor::cat(&[&s, &humans], 2)?.reshape((b * n, rd + batch.human_dim()))?;
        let e = mlp(&net.mlp1, &x)?;
        let f = mlp(&net.mlp2, &e)?.reshape((b, n, f_dim))?;
        let e = e.reshape((b, n, e_dim))?;
        let m = mask.unsqueeze(2)?;
        let count = mask.sum_keepdim(1)?.clamp(1.0, f64::INFINITY)?;
        let mean = e.broadcast_mul(&m)?.sum(1)?.broadcast_div(&count)?.unsqueeze(1)?.broadcast_as((b, n, e_dim))?;
        let att_in = Tensor::cat(&[&e, &mean], 2)?.reshape((b * n, 2 * e_dim))?;
        let scores = mlp(&net.attention, &att_in)?.reshape((b, n))?;
        masked_softmax(&scores, &mask)?.unsqueeze(2)?.broadcast_mul(&f)?.sum(1)?
    };
    let joint = Tensor::cat(&[&robot, &attended], 1)?;
    mlp(&net.head, &joint)?.squeeze(D::Minus1)?.to_vec1()
}

fn main() {
    // Display, not Debug: the message names the file and what is wrong with it.
    if let Err(e) = run() {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}

fn run() -> std::result::Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [path, scenario, episodes] = args.as_slice() else {
        return Err("usage: bf16_agreement CHECKPOINT SCENARIO EPISODES".into());
    };
    let episodes: u64 = episodes.parse().map_err(|e| format!("EPISODES `{episodes}`: {e}"))?;
    let (network, _) = checkpoint::load(path.as_ref(), &Device::Cpu)?;
    let (mut policy, env_cfg) = registry::load_as_trained(path.as_ref())?;
    let scale = policy.reward_scale();
    let mut env = Env::new(Scenario::load(scenario)?, env_cfg)?;
    let (mut decisions, mut bf16_differs, mut f32_differs, mut max_dv) = (0u64, 0u64, 0u64, 0f32);
    for seed in 0..episodes {
        common::episode(&mut env, &mut policy, seed, |policy, d| {
            let batch = policy.last_lookahead().batch.clone();
            if !batch.is_empty() {
                let low = values_bf16(&network.net, &batch)?;
                let candle: Vec<f32> = network.net.values(&batch, &Device::Cpu)?.to_vec1()?;
                let fast = policy.values(&batch);
                let la = policy.last_lookahead();
                decisions += 1;
                bf16_differs += u64::from(la.best(&low, scale, d.discount) != d.chosen);
                f32_differs += u64::from(la.best(&candle, scale, d.discount) != d.chosen);
                max_dv = low.iter().zip(&fast).map(|(a, b)| (a - b).abs()).fold(max_dv, f32::max);
            }
            Ok(())
        })?;
    }
    let pct = |k: u64| 100.0 * k as f64 / decisions.max(1) as f64;
    println!(
        "{scenario}, {episodes} episodes, {decisions} decisions: bf16 (AMX numerics) chooses another action in \
         {bf16_differs} ({:.2} %), largest |ΔV| {max_dv:.4}; candle f32 (another summation order) in {f32_differs} ({:.2} %)",
        pct(bf16_differs),
        pct(f32_differs)
    );
    Ok(())
}
