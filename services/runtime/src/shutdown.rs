//! Shutdown: OS signals, and a broadcast so one process can stop many services.
//!
//! Services take their shutdown as a future (`run(cfg, session, shutdown)`, as mini-redis's
//! `server::run` does), so a binary passes [`shutdown_signal()`], the in-process cluster passes
//! one [`ShutdownListener`] clone per service, and a test passes whatever it likes.

use std::future::{Future, IntoFuture};
use std::pin::Pin;
use std::sync::Arc;

use tokio::sync::watch;

/// Completes on Ctrl-C (SIGINT) or, on Unix, SIGTERM (what `docker stop` sends).
///
/// The handlers are installed when the future is first polled. If a handler cannot be
/// installed, that signal is logged and ignored; the other still works.
pub async fn shutdown_signal() {
    let ctrl_c = async {
        match tokio::signal::ctrl_c().await {
            Ok(()) => tracing::info!("Ctrl-C received, shutting down"),
            Err(e) => {
                tracing::warn!(error = %e, "cannot listen for Ctrl-C");
                std::future::pending::<()>().await;
            }
        }
    };
    #[cfg(unix)]
    let terminate = async {
        use tokio::signal::unix::{signal, SignalKind};
        match signal(SignalKind::terminate()) {
            Ok(mut sigterm) => {
                sigterm.recv().await;
                tracing::info!("SIGTERM received, shutting down");
            }
            Err(e) => {
                tracing::warn!(error = %e, "cannot listen for SIGTERM");
                std::future::pending::<()>().await;
            }
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! {
        () = ctrl_c => {}
        () = terminate => {}
    }
}

/// A new shutdown broadcast: trigger it once, every listener wakes.
pub fn shutdown_channel() -> (ShutdownTrigger, ShutdownListener) {
    let (tx, rx) = watch::channel(false);
    (ShutdownTrigger { tx: Arc::new(tx) }, ShutdownListener { rx })
}

/// The sending side of a shutdown broadcast. Cloneable; dropping every clone also counts as
/// shutdown (nobody is left to say "keep going" — the mini-redis convention).
#[derive(Clone, Debug)]
pub struct ShutdownTrigger {
    tx: Arc<watch::Sender<bool>>,
}

impl ShutdownTrigger {
    /// Tells every listener to stop. Idempotent.
    pub fn trigger(&self) {
        self.tx.send_replace(true);
    }

    /// Whether [`trigger`](Self::trigger) has been called.
    pub fn is_triggered(&self) -> bool {
        *self.tx.borrow()
    }

    /// A new listener (also fine after triggering: it completes at once).
    pub fn listener(&self) -> ShutdownListener {
        ShutdownListener { rx: self.tx.subscribe() }
    }

    /// Spawns a task that triggers this broadcast on Ctrl-C or SIGTERM. Needs a tokio runtime.
    pub fn trigger_on_signal(&self) -> tokio::task::JoinHandle<()> {
        let trigger = self.clone();
        tokio::spawn(async move {
            shutdown_signal().await;
            trigger.trigger();
        })
    }
}

/// The receiving side of a shutdown broadcast. Clone one per service.
///
/// `listener.await` or [`listener.wait_owned()`](Self::wait_owned) (to pass it as the
/// `shutdown` future of a `run` function) completes once shutdown is triggered.
#[derive(Clone, Debug)]
pub struct ShutdownListener {
    rx: watch::Receiver<bool>,
}

impl ShutdownListener {
    /// Waits until shutdown is triggered (or every trigger is dropped). Cancel-safe: use it in
    /// a `select!` loop.
    pub async fn wait(&mut self) {
        // An error means every trigger was dropped: treat it as shutdown.
        let _ = self.rx.wait_for(|stop| *stop).await;
    }

    /// [`wait`](Self::wait), owning the listener: a `Send + 'static` future to pass as the
    /// `shutdown` argument of a `run` function or of [`serve_metrics`](crate::serve_metrics).
    pub async fn wait_owned(mut self) {
        self.wait().await;
    }

    /// Whether shutdown has been triggered, without waiting.
    pub fn is_triggered(&self) -> bool {
        *self.rx.borrow()
    }
}

impl IntoFuture for ShutdownListener {
    type Output = ();
    type IntoFuture = Pin<Box<dyn Future<Output = ()> + Send + 'static>>;

    fn into_future(self) -> Self::IntoFuture {
        Box::pin(self.wait_owned())
    }
}

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use tokio::time::timeout;

    use super::*;

    const T: Duration = Duration::from_secs(5);

    #[tokio::test]
    async fn trigger_wakes_every_listener() {
        let (trigger, listener) = shutdown_channel();
        let mut a = listener.clone();
        let b = trigger.listener();
        let waiters = tokio::spawn(async move {
            a.wait().await;
            b.await;
        });
        assert!(!listener.is_triggered() && !trigger.is_triggered());
        trigger.trigger();
        timeout(T, waiters).await.expect("listeners did not wake").unwrap();
        assert!(listener.is_triggered());
        // Late listeners and repeated waits complete at once.
        timeout(T, trigger.listener().wait_owned()).await.unwrap();
        let mut again = listener;
        timeout(T, again.wait()).await.unwrap();
    }

    #[test]
    fn shutdown_futures_are_send_and_static() {
        fn assert_send_static<F: Future<Output = ()> + Send + 'static>(_: F) {}
        assert_send_static(shutdown_signal());
        assert_send_static(shutdown_channel().1.wait_owned());
    }

    #[tokio::test]
    async fn dropping_all_triggers_counts_as_shutdown() {
        let (trigger, listener) = shutdown_channel();
        let clone = trigger.clone();
        drop(trigger);
        drop(clone);
        timeout(T, listener.into_future()).await.expect("listener did not see the dropped trigger");
    }
}
