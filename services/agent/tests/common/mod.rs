//! Helpers more than one of the agent's test files use (each file is its own crate, so they
//! share them as a module).

use socialstar_agent::actions::ActionConfig;
use socialstar_agent::checkpoint::CheckpointRecord;
use socialstar_agent::model::NetworkConfig;

/// A checkpoint record for `policy` over `network` with `config`; its counters are 1 to 5, all
/// different and none the serde default, so a round trip that dropped or swapped one would show.
pub fn record(policy: &str, network: NetworkConfig, config: serde_json::Value) -> CheckpointRecord {
    CheckpointRecord {
        policy: policy.into(),
        network,
        actions: ActionConfig::default(),
        git_commit: None,
        config,
        seed: 1,
        env_steps: 2,
        episodes: 3,
        updates: 4,
        wall_time_s: 5.0,
        evaluation: serde_json::Value::Null,
        weights_crc32: None,
    }
}
