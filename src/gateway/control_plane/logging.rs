//! Process-wide diagnostics: `tracing` events to stderr, as text for people or
//! as JSON lines for journald and log shippers. The filter comes from
//! `--log-level` (a `RUST_LOG`-style directive such as `debug` or
//! `forcegate=debug,warn`), else from `RUST_LOG`, else `info`.
//!
//! Only control-plane code logs. The cycle thread pushes fixed-size events into
//! a ring that a control-plane task turns into these log lines, so formatting
//! never costs a cycle its deadline.
//!
//! The control plane's own warnings and errors (sensor silent, systemd or
//! metrics failures, real-time set-up refused, …) also go to every running
//! recorder's `/gateway/log`, through `record::control_log::ControlLogTap`: a
//! `tracing` layer that, while a recorder is subscribed, keeps the last few
//! hundred of them in a bounded queue per recorder, which its thread drains. The cycle's
//! events are recorded from their own ring (and the recorder's notes by the
//! recorder), so their log lines are not taken twice.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use tracing::Metadata;
use tracing::subscriber::Interest;
use tracing_subscriber::filter::FilterExt;
use tracing_subscriber::layer::{Context, Filter, SubscriberExt};
use tracing_subscriber::util::SubscriberInitExt;
use tracing_subscriber::{EnvFilter, Layer};

use crate::record::control_log::ControlLogTap;

/// Lines of the libraries whose log volume a network peer decides (targets
/// starting with these): the live view's WebSocket server (`foxglove`, with
/// its `tungstenite`) writes an `ERROR` for every message it fails to send to
/// a client that vanished — hundreds per client, tens of thousands when a few
/// hundred stalled viewers go away at once (measured: 41 112 lines from 150).
const PEER_DRIVEN: [&str; 2] = ["foxglove", "tungstenite"];

/// At most this many `PEER_DRIVEN` lines per [`PEER_WINDOW_MS`]; the rest
/// are dropped and counted ([`peer_lines_dropped`]).
pub const PEER_LINES_PER_WINDOW: u64 = 20;
/// The window of [`PEER_LINES_PER_WINDOW`], ms.
pub const PEER_WINDOW_MS: u64 = 10_000;

/// A fixed-window line budget: lock-free, a pure function of the `now_ms`
/// it is given.
#[derive(Debug)]
struct LineBudget {
    /// The current window's index (`now_ms / PEER_WINDOW_MS`) + 1; 0: none yet.
    window: AtomicU64,
    /// Lines admitted in it.
    used: AtomicU64,
    /// Lines refused so far.
    dropped: AtomicU64,
}

impl LineBudget {
    const fn new() -> Self {
        Self {
            window: AtomicU64::new(0),
            used: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
        }
    }

    /// Whether one more line may be written at `now_ms`.
    fn admit(&self, now_ms: u64) -> bool {
        let w = now_ms / PEER_WINDOW_MS + 1;
        let seen = self.window.load(Ordering::Relaxed);
        if w > seen
            && self
                .window
                .compare_exchange(seen, w, Ordering::Relaxed, Ordering::Relaxed)
                .is_ok()
        {
            self.used.store(0, Ordering::Relaxed);
        }
        if self.used.fetch_add(1, Ordering::Relaxed) < PEER_LINES_PER_WINDOW {
            true
        } else {
            self.dropped.fetch_add(1, Ordering::Relaxed);
            false
        }
    }
}

static PEER_BUDGET: LineBudget = LineBudget::new();

/// `PEER_DRIVEN` lines dropped so far (more than [`PEER_LINES_PER_WINDOW`]
/// in a window); `serve` names the count at exit.
pub fn peer_lines_dropped() -> u64 {
    PEER_BUDGET.dropped.load(Ordering::Relaxed)
}

/// The stderr filter that applies [`PEER_BUDGET`] to `PEER_DRIVEN` targets
/// and lets every other line through.
struct PeerBudget {
    epoch: Instant,
}

fn peer_driven(meta: &Metadata<'_>) -> bool {
    PEER_DRIVEN.iter().any(|t| meta.target().starts_with(t))
}

impl<S> Filter<S> for PeerBudget {
    fn enabled(&self, meta: &Metadata<'_>, _: &Context<'_, S>) -> bool {
        if !meta.is_event() || !peer_driven(meta) {
            return true;
        }
        let ms = u64::try_from(self.epoch.elapsed().as_millis()).unwrap_or(u64::MAX);
        PEER_BUDGET.admit(ms)
    }

    fn callsite_enabled(&self, meta: &'static Metadata<'static>) -> Interest {
        if peer_driven(meta) {
            Interest::sometimes()
        } else {
            Interest::always()
        }
    }
}

/// How log lines are written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum LogFormat {
    /// Human-readable lines.
    #[default]
    Text,
    /// One JSON object per line (journald, Loki, …).
    Json,
}

/// Why logging could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum LoggingError {
    /// The filter directive does not parse.
    #[error(
        "--log-level {directive:?} is not a valid filter (e.g. info, debug, forcegate=debug,warn): {reason}"
    )]
    Filter {
        /// The directive as given.
        directive: String,
        /// The parser's complaint (kept as text: its error repeats its own source).
        reason: String,
    },
}

/// The first comma-separated part of `directive` that is a bare word but no
/// level and no `forcegate` target (a typo like `warnn`).
fn bare_unknown(directive: &str) -> Option<&str> {
    const LEVELS: [&str; 6] = ["error", "warn", "info", "debug", "trace", "off"];
    directive.split(',').map(str::trim).find(|p| {
        !p.is_empty()
            && !p.contains('=')
            && !p.contains('[')
            && !LEVELS.contains(&p.to_ascii_lowercase().as_str())
            && !p.starts_with("forcegate")
    })
}

/// Installs the global subscriber: stderr lines filtered by `level`, and
/// the [`ControlLogTap`] (warnings and errors, whatever `level` says). A
/// second call (tests, in-process tools) is a no-op.
pub fn init(level: Option<&str>, format: LogFormat) -> Result<(), LoggingError> {
    let filter = match level {
        Some(directive) => {
            if let Some(part) = bare_unknown(directive) {
                // `bogus` parses as "everything of a target named bogus": every
                // line, warnings and errors included, would be silenced.
                return Err(LoggingError::Filter {
                    directive: directive.to_string(),
                    reason: format!(
                        "{part:?} is neither a level (error, warn, info, debug, trace, off) nor a forcegate target; write TARGET=LEVEL for another target"
                    ),
                });
            }
            EnvFilter::try_new(directive).map_err(|e| LoggingError::Filter {
                directive: directive.to_string(),
                reason: e.to_string(),
            })?
        }
        None => EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info")),
    };
    // The filter first: a line it drops never spends the budget.
    let filter = filter.and(PeerBudget {
        epoch: Instant::now(),
    });
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let stderr: Box<dyn Layer<_> + Send + Sync> = match format {
        LogFormat::Text => tracing_subscriber::fmt::layer()
            .with_ansi(ansi)
            .with_writer(std::io::stderr)
            .with_target(false)
            .with_filter(filter)
            .boxed(),
        LogFormat::Json => tracing_subscriber::fmt::layer()
            .json()
            .flatten_event(true)
            .with_current_span(true)
            .with_writer(std::io::stderr)
            .with_filter(filter)
            .boxed(),
    };
    // An already installed subscriber (a test harness, a second command in one
    // process) keeps its place: that is not an error for the caller.
    let _ = tracing_subscriber::registry()
        .with(stderr)
        .with(ControlLogTap)
        .try_init();
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn peer_driven_lines_have_a_budget_per_window() {
        let b = LineBudget::new();
        let admitted = (0..100).filter(|_| b.admit(5)).count();
        assert_eq!(admitted as u64, PEER_LINES_PER_WINDOW);
        assert_eq!(
            b.dropped.load(Ordering::Relaxed),
            100 - PEER_LINES_PER_WINDOW
        );
        // Still the same window: nothing more.
        assert!(!b.admit(PEER_WINDOW_MS - 1));
        // The next window has a fresh budget; an earlier `now` never resets it.
        assert!(b.admit(PEER_WINDOW_MS));
        let more = (0..100).filter(|_| b.admit(PEER_WINDOW_MS + 1)).count();
        assert_eq!(more as u64, PEER_LINES_PER_WINDOW - 1);
        assert!(!b.admit(3));
    }

    #[test]
    fn a_bare_word_that_is_no_level_is_refused() {
        let e = init(Some("warnn"), LogFormat::Text).unwrap_err();
        assert!(
            e.to_string().contains("\"warnn\" is neither a level"),
            "{e}"
        );
        assert_eq!(bare_unknown("info,forcegate::gateway=debug"), None);
        assert_eq!(bare_unknown("WARN"), None);
        assert_eq!(bare_unknown("debug,bogus"), Some("bogus"));
    }

    #[test]
    fn a_bad_directive_is_named() {
        let e = init(Some("forcegate=loud"), LogFormat::Text).unwrap_err();
        assert!(e.to_string().contains("\"forcegate=loud\""), "{e}");
    }
}
