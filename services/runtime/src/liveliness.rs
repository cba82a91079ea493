//! Counting live instances by their liveliness tokens (e.g. `socialstar_workers_alive`).

use std::collections::HashSet;
use std::sync::{Arc, Mutex, PoisonError};

use anyhow::anyhow;
use prometheus::IntGauge;
use zenoh::pubsub::Subscriber;
use zenoh::sample::SampleKind;
use zenoh::Session;

/// Keeps `gauge` equal to the number of live liveliness tokens matching `key_expr` (pass one
/// built by `socialstar-proto`, e.g. `keys::alive_service(run, "worker")`): tokens alive when
/// this is declared count at once (history), later ones as they appear and vanish. A token
/// whose session dies is dropped by zenoh itself, so a killed worker stops counting too.
///
/// The count lasts as long as the returned subscriber is held.
pub async fn count_liveliness(session: &Session, key_expr: String, gauge: IntGauge) -> anyhow::Result<Subscriber<()>> {
    let alive: Arc<Mutex<HashSet<String>>> = Arc::default();
    gauge.set(0);
    session
        .liveliness()
        .declare_subscriber(key_expr.clone())
        .history(true)
        .callback(move |sample| {
            let mut alive = alive.lock().unwrap_or_else(PoisonError::into_inner);
            let key = sample.key_expr().as_str().to_owned();
            match sample.kind() {
                SampleKind::Put => alive.insert(key),
                SampleKind::Delete => alive.remove(&key),
            };
            gauge.set(i64::try_from(alive.len()).unwrap_or(i64::MAX));
        })
        .await
        .map_err(|e| anyhow!("cannot subscribe to the liveliness tokens on {key_expr}: {e}"))
}
