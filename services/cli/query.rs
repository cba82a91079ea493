//! `socialstar query --connect EP eval ...`: asks a running evaluator and prints its reply.

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use socialstar_proto::{keys, EvalRequest};
use socialstar_runtime::ZenohArgs;
use std::time::{Duration, Instant};

#[derive(Debug, Args)]
pub struct QueryArgs {
    #[command(flatten)]
    zenoh: ZenohArgs,
    /// The run whose evaluator to ask.
    #[arg(long, default_value = "default")]
    run: String,
    /// Seconds to wait for the answer.
    #[arg(long, default_value_t = 300.0)]
    timeout: f64,
    #[command(subcommand)]
    what: What,
}

#[derive(Debug, Subcommand)]
enum What {
    /// Evaluate a policy on a scenario (reply: metrics.json).
    Eval {
        /// A shipped scenario's name, or a TOML file whose text is sent.
        #[arg(long)]
        scenario: String,
        #[arg(long)]
        policy: String,
        #[arg(long, default_value_t = 1)]
        episodes: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// A checkpoint of the run, by name: `latest`, or a kept `updates-N` (never a path).
        #[arg(long)]
        checkpoint: Option<String>,
        /// A weights version the evaluator holds.
        #[arg(long)]
        weights_version: Option<u64>,
    },
}

pub fn run(args: QueryArgs) -> Result<()> {
    socialstar_proto::check_name("run", &args.run)?;
    anyhow::ensure!(args.timeout.is_finite() && args.timeout > 0.0, "--timeout must be > 0");
    let What::Eval { scenario, policy, episodes, seed, checkpoint, weights_version } = args.what;
    let (scenario, scenario_toml) = if std::path::Path::new(&scenario).is_file() {
        (None, Some(std::fs::read_to_string(&scenario).with_context(|| format!("cannot read {scenario}"))?))
    } else {
        (Some(scenario), None)
    };
    let request = EvalRequest { scenario, scenario_toml, policy, episodes, seed, checkpoint, weights_version };
    let body = serde_json::to_vec(&request)?;
    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    let reply = runtime.block_on(async {
        let session = socialstar_runtime::open_session(&args.zenoh).await?;
        let deadline = Instant::now() + Duration::from_secs_f64(args.timeout);
        // Right after connecting, routes to the evaluator may not be known yet and a query
        // finds nobody: ask again until someone answers or the deadline passes.
        let text = loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let replies = session
                .get(keys::eval(&args.run))
                .payload(body.clone())
                .timeout(left.max(Duration::from_millis(100)))
                .await
                .map_err(|e| anyhow::anyhow!("sending the query: {e}"))?;
            if let Ok(r) = replies.recv_async().await {
                match r.result() {
                    Ok(sample) => break String::from_utf8_lossy(&sample.payload().to_bytes()).to_string(),
                    Err(e) => bail!("the evaluator replied with an error: {e:?}"),
                }
            }
            if Instant::now() >= deadline {
                bail!("no evaluator answered on {} within {} s", keys::eval(&args.run), args.timeout);
            }
            tokio::time::sleep(Duration::from_millis(200)).await;
        };
        let _ = session.close().await;
        Ok(text)
    })?;
    println!("{reply}");
    // The reply's shape, not a substring of it, says whether it is an error.
    match socialstar_proto::decode_eval_reply(reply.as_bytes()) {
        Ok(socialstar_proto::EvalReply::Ok(_)) => Ok(()),
        Ok(socialstar_proto::EvalReply::Error { error }) => bail!("the evaluator refused the query: {error}"),
        Err(e) => bail!("the evaluator's reply: {e}"),
    }
}
