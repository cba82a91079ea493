//! Renders the figures of the non-learned baselines on a scenario (seed 0):
//! `cargo run -p socialstar-report --example paper_s4 -- [scenario] [out_dir] [policy,policy,…]`
//! writes `fig.svg` (trajectories), `dist.svg` (distances) and `curve.svg` (a synthetic curve).

use std::path::PathBuf;

use socialstar_report::{curve_svg, distances_svg, trajectories_svg};
use socialstar_sim::{env::Env, eval::run_episode, policy::baseline, scenario::Scenario};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let name = args.next().unwrap_or_else(|| "paper_s4".to_string());
    let out = PathBuf::from(args.next().unwrap_or_else(|| "/tmp".to_string()));
    let policies = args.next().unwrap_or_else(|| "astar-follow,orca,sfm".to_string());
    let scenario = Scenario::load(&name)?;
    let mut env = Env::new(scenario.clone(), Default::default())?;
    let mut records = Vec::new();
    for policy in policies.split(',') {
        let cfg = *env.config();
        let mut p = baseline(policy, cfg.orca, cfg.sfm).ok_or(format!("unknown policy {policy}"))?;
        let r = run_episode(&mut env, p.as_mut(), 0, true)?;
        let outcome = format!("{:?}", r.outcome).to_lowercase();
        let time = r.trajectory.as_ref().and_then(|t| t.frames.last()).map_or(0.0, |f| f.time);
        records.push((format!("{policy}: {outcome}, {time:.1} s"), r));
    }
    let runs: Vec<(String, &_)> =
        records.iter().map(|(label, r)| (label.clone(), r.trajectory.as_ref().expect("recorded"))).collect();
    trajectories_svg(&out.join("fig.svg"), &format!("{name}, seed 0"), &scenario, &runs)?;
    distances_svg(&out.join("dist.svg"), &format!("{name}: distance to pedestrians"), &runs)?;
    distances_svg(&out.join("dist1.svg"), &format!("{name}: {}", runs[0].0), &runs[..1])?;
    let curve: Vec<(f64, f64)> = (0..400)
        .map(|i| (i as f64, 1.0 - (-(i as f64) / 80.0).exp() + 0.2 * ((i * 7919) % 13) as f64 / 13.0))
        .collect();
    curve_svg(
        &out.join("curve.svg"),
        "training reward (synthetic)",
        "episode",
        "return",
        &[("SAC".to_string(), curve)],
    )?;
    Ok(())
}
