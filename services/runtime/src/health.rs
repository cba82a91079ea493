//! Liveness: a service's main loop beats a [`Heartbeat`] each time round, and `/healthz`
//! answers 503 once the last beat is older than [`Heartbeat::STALE`], so that a hung service
//! (a deadlock, a loop stuck on one message) fails its healthcheck instead of reporting healthy.

use prometheus::{Gauge, Registry};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The pulse of one service's main loop; clones share it.
#[derive(Clone, Debug)]
pub struct Heartbeat {
    origin: Instant,
    /// Milliseconds from `origin` to the last beat.
    last_ms: Arc<AtomicU64>,
    /// `socialstar_heartbeat_timestamp_seconds`: the wall clock of the last beat, for alerts.
    gauge: Gauge,
}

impl Heartbeat {
    /// A main loop silent this long is hung: every loop wakes at least once a second (a
    /// timer arm), and its longest single piece of work (a checkpoint, a batch of episodes) is
    /// far shorter.
    pub const STALE: Duration = Duration::from_secs(30);

    /// A heartbeat, beaten now, with its gauge registered in `registry`.
    pub fn register(registry: &Registry) -> anyhow::Result<Self> {
        let gauge = Gauge::new(
            "socialstar_heartbeat_timestamp_seconds",
            "Unix time at which the service's main loop last went round",
        )?;
        let beat = Self { origin: Instant::now(), last_ms: Arc::default(), gauge: crate::register(registry, gauge)? };
        beat.beat();
        Ok(beat)
    }

    /// The main loop went round.
    pub fn beat(&self) {
        let ms = self.origin.elapsed().as_millis() as u64;
        // At most one store and one clock read of the wall per 100 ms: hot loops beat freely.
        if ms >= self.last_ms.load(Ordering::Relaxed) + 100 || ms == 0 {
            self.last_ms.store(ms, Ordering::Relaxed);
            let wall = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap_or_default();
            self.gauge.set(wall.as_secs_f64());
        }
    }

    /// How long since the last beat.
    pub fn age(&self) -> Duration {
        let now = self.origin.elapsed().as_millis() as u64;
        Duration::from_millis(now.saturating_sub(self.last_ms.load(Ordering::Relaxed)))
    }

    /// Whether the main loop has gone round within [`Self::STALE`].
    pub fn is_alive(&self) -> bool {
        self.age() <= Self::STALE
    }

    /// A heartbeat whose loop last went round STALE + 1 s ago.
    #[cfg(test)]
    pub(crate) fn stalled() -> Self {
        let beat = Self::register(&Registry::new()).expect("a fresh registry");
        let stale = Self { origin: Instant::now() - Self::STALE - Duration::from_secs(1), ..beat };
        stale.last_ms.store(0, Ordering::Relaxed);
        stale
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_loop_that_stops_beating_goes_stale() {
        let beat = Heartbeat::register(&Registry::new()).unwrap();
        assert!(beat.is_alive());
        let stale = Heartbeat::stalled();
        assert!(!stale.is_alive(), "{:?}", stale.age());
        stale.beat();
        assert!(stale.is_alive(), "one beat and it is alive again");
    }
}
