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

use tracing_subscriber::layer::SubscriberExt;
use tracing_subscriber::util::SubscriberInitExt;
use tracing_subscriber::{EnvFilter, Layer};

use crate::record::control_log::ControlLogTap;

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
