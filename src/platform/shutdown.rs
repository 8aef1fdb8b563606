//! The one shutdown mechanism: a [`Shutdown`] token with the [`Reason`] it
//! was stopped for, which every thread and task of a process observes.
//!
//! A process makes one (`Shutdown::on_signals` in the CLI, the service's own
//! for `serve`); a part that can also be stopped on its own (the gateway's
//! cycle thread: a tool's `Gateway::request_stop`, or its socket failing)
//! takes a [`child`](Shutdown::child), which stops with its parent but does
//! not stop it. Threads poll [`is_stopped`](Shutdown::is_stopped) (the mock
//! controller and the emulator at their pace, through [`flag`](Shutdown::flag));
//! tasks await [`stopped`](Shutdown::stopped). The order a stop runs in is the
//! owner's (docs/architecture.md, "Shutdown").

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, PoisonError, Weak};

use tokio::sync::Notify;

/// Why a process (or a part of it) stops.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reason {
    /// Asked for by the code that owns the token (a tool's end, a test, a drop).
    Requested,
    /// A signal: SIGINT, SIGTERM or SIGHUP (the number).
    Signal(i32),
    /// The gateway's cycle thread ended on its own (its RSI socket failed).
    CycleEnded,
}

/// A reason is stored as a number (what a signal handler can store): 0
/// running, 1 requested, 2 the cycle thread ended, `SIGNAL_BASE + signo`.
const SIGNAL_BASE: usize = 100;

impl Reason {
    fn code(self) -> usize {
        match self {
            Reason::Requested => 1,
            Reason::CycleEnded => 2,
            Reason::Signal(n) => SIGNAL_BASE + usize::try_from(n).unwrap_or(0),
        }
    }

    fn from_code(code: usize) -> Option<Self> {
        match code {
            0 => None,
            2 => Some(Reason::CycleEnded),
            c if c >= SIGNAL_BASE => i32::try_from(c - SIGNAL_BASE).ok().map(Reason::Signal),
            _ => Some(Reason::Requested),
        }
    }
}

impl std::fmt::Display for Reason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Reason::Requested => f.write_str("stop requested"),
            Reason::CycleEnded => f.write_str("the RSI cycle thread ended"),
            Reason::Signal(n) if *n == signal_hook::consts::SIGINT => f.write_str("SIGINT"),
            Reason::Signal(n) if *n == signal_hook::consts::SIGTERM => f.write_str("SIGTERM"),
            Reason::Signal(n) if *n == signal_hook::consts::SIGHUP => f.write_str("SIGHUP"),
            Reason::Signal(n) => write!(f, "signal {n}"),
        }
    }
}

#[derive(Debug, Default)]
struct Inner {
    /// Set once stopped (also straight from a signal handler).
    flag: Arc<AtomicBool>,
    /// The reason's code (`RUNNING` while running).
    reason: Arc<AtomicUsize>,
    /// Wakes the tasks waiting in `stopped`.
    wake: Notify,
    /// The tokens stopped with this one.
    children: Mutex<Vec<Weak<Inner>>>,
    /// The token this one was made from (read by `is_stopped`: a signal
    /// handler sets the parent's flag alone).
    parent: Option<Arc<Inner>>,
}

impl Inner {
    fn stopped(&self) -> bool {
        self.flag.load(Ordering::Acquire) || self.parent.as_ref().is_some_and(|p| p.stopped())
    }

    fn reason(&self) -> Option<Reason> {
        Reason::from_code(self.reason.load(Ordering::Acquire))
            .or_else(|| self.parent.as_ref().and_then(|p| p.reason()))
    }

    fn stop(&self, reason: Reason) {
        // The first reason stays.
        let _ = self
            .reason
            .compare_exchange(0, reason.code(), Ordering::AcqRel, Ordering::Acquire);
        self.flag.store(true, Ordering::Release);
        self.wake.notify_waiters();
        let children =
            std::mem::take(&mut *self.children.lock().unwrap_or_else(PoisonError::into_inner));
        for child in children.iter().filter_map(Weak::upgrade) {
            child.stop(reason);
        }
    }
}

/// The shutdown token; clones observe and stop the same token.
#[derive(Debug, Clone, Default)]
pub struct Shutdown {
    inner: Arc<Inner>,
}

impl Shutdown {
    /// A running token of its own.
    pub fn new() -> Self {
        Self::default()
    }

    /// A running token stopped by SIGINT, SIGTERM and SIGHUP (a closed
    /// terminal stops cleanly too), with the signal as its reason. The
    /// handlers only store: threads see it at their next poll, tasks at
    /// their next wake-up.
    pub fn on_signals() -> std::io::Result<Self> {
        let s = Self::new();
        for sig in [
            signal_hook::consts::SIGINT,
            signal_hook::consts::SIGTERM,
            signal_hook::consts::SIGHUP,
        ] {
            let code = SIGNAL_BASE + usize::try_from(sig).unwrap_or(0);
            signal_hook::flag::register_usize(sig, s.inner.reason.clone(), code)?;
            signal_hook::flag::register(sig, s.inner.flag.clone())?;
        }
        Ok(s)
    }

    /// A token that stops when this one does; stopping it leaves this one running.
    pub fn child(&self) -> Self {
        let child = Arc::new(Inner {
            parent: Some(self.inner.clone()),
            ..Inner::default()
        });
        let mut children = self
            .inner
            .children
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        children.retain(|w| w.strong_count() > 0);
        children.push(Arc::downgrade(&child));
        drop(children);
        if self.inner.flag.load(Ordering::Acquire)
            && let Some(r) = self.inner.reason()
        {
            child.stop(r);
        }
        Self { inner: child }
    }

    /// Stops this token and its children; the first reason given is kept.
    pub fn stop(&self, reason: Reason) {
        self.inner.stop(reason);
    }

    /// Whether this token (or one it was made from) is stopped.
    pub fn is_stopped(&self) -> bool {
        self.inner.stopped()
    }

    /// Why it stopped (`None` while running).
    pub fn reason(&self) -> Option<Reason> {
        self.is_stopped()
            .then(|| self.inner.reason().unwrap_or(Reason::Requested))
    }

    /// This token's own flag, for loops that poll a plain `AtomicBool` (the
    /// harness's mock controller and emulator); it does not see a parent's stop.
    pub fn flag(&self) -> &Arc<AtomicBool> {
        &self.inner.flag
    }

    /// Completes once stopped through [`stop`](Self::stop) (of this token or
    /// a parent); a stop from a signal handler is seen by the caller's next
    /// poll of [`is_stopped`](Self::is_stopped).
    pub async fn stopped(&self) {
        loop {
            let notified = self.inner.wake.notified();
            tokio::pin!(notified);
            notified.as_mut().enable();
            if self.is_stopped() {
                return;
            }
            notified.await;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_reason_stays_and_a_child_stops_with_its_parent_only() {
        let parent = Shutdown::new();
        let child = parent.child();
        assert!(!child.is_stopped() && parent.reason().is_none());
        child.stop(Reason::CycleEnded);
        assert_eq!(child.reason(), Some(Reason::CycleEnded));
        assert!(
            !parent.is_stopped(),
            "a child's stop leaves the parent running"
        );
        let other = parent.child();
        parent.stop(Reason::Signal(signal_hook::consts::SIGTERM));
        parent.stop(Reason::Requested);
        assert_eq!(
            parent.reason(),
            Some(Reason::Signal(signal_hook::consts::SIGTERM))
        );
        assert_eq!(
            other.reason().map(|r| r.to_string()).as_deref(),
            Some("SIGTERM")
        );
        assert_eq!(child.reason(), Some(Reason::CycleEnded));
        // Made from a stopped token: stopped at once.
        assert!(parent.child().is_stopped());
    }

    #[test]
    fn a_flag_set_by_a_handler_stops_the_children_too() {
        let parent = Shutdown::new();
        let child = parent.child();
        parent.flag().store(true, Ordering::Release);
        assert!(child.is_stopped());
        assert_eq!(child.reason(), Some(Reason::Requested));
    }

    #[tokio::test]
    async fn waiting_tasks_wake_on_a_parents_stop() {
        let parent = Shutdown::new();
        let child = parent.child();
        let waiter = tokio::spawn({
            let child = child.clone();
            async move { child.stopped().await }
        });
        tokio::task::yield_now().await;
        parent.stop(Reason::Requested);
        waiter.await.unwrap();
        assert!(child.is_stopped());
    }
}
