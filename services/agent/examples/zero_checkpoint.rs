//! Writes a checkpoint whose network is all zeros (V ≡ 0), so the lookahead scores actions by
//! their reward alone — the "untrained" baseline of BENCHMARKS.md:
//!
//! ```sh
//! cargo run --release -p socialstar-agent --example zero_checkpoint -- runs/zero.safetensors
//! socialstar eval --scenario circle_crossing --policy social-astar --checkpoint runs/zero.safetensors --episodes 500
//! ```

use candle_core::{Device, Tensor};
use socialstar_agent::actions::ActionConfig;
use socialstar_agent::checkpoint::{self, CheckpointRecord};
use socialstar_agent::dqn::Network;
use socialstar_agent::model::NetworkConfig;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args().nth(1).unwrap_or_else(|| "zero.safetensors".into());
    let net = Network::new(&NetworkConfig::default(), &Device::Cpu, 0)?;
    let zeros: Vec<(String, Tensor)> = {
        let vars = net.vars.data().lock().map_err(|_| "poisoned")?;
        vars.iter().map(|(k, v)| Ok((k.clone(), v.as_tensor().zeros_like()?))).collect::<candle_core::Result<_>>()?
    };
    net.vars.clone().set(zeros.iter().map(|(k, t)| (k, t)))?;
    let record = CheckpointRecord {
        policy: "social-astar".into(),
        network: NetworkConfig::default(),
        actions: ActionConfig::default(),
        git_commit: None,
        config: serde_json::json!({ "note": "all-zero network: V = 0, the lookahead's reward alone" }),
        seed: 0,
        env_steps: 0,
        episodes: 0,
        updates: 0,
        wall_time_s: 0.0,
        evaluation: serde_json::Value::Null,
        weights_crc32: None,
    };
    checkpoint::save(std::path::Path::new(&path), &net, &record)?;
    println!("wrote {path}");
    Ok(())
}
