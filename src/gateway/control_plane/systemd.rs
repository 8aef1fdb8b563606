//! systemd `Type=notify` integration through the `sd-notify` crate: `READY=1`,
//! `STATUS=`, a watchdog that only pings while the cycle thread is alive, and
//! `STOPPING=1`.
//!
//! The watchdog is the point: systemd restarts the service when `WATCHDOG=1`
//! stops arriving, so the pings must prove the *cycle thread* works, not
//! just the control plane. The cycle thread advances the telemetry heartbeat
//! on every wake-up (at least every 100 ms, telegrams or not); the notifier
//! pings at half of `WATCHDOG_USEC` and only if the heartbeat advanced since
//! its previous ping. A hung cycle thread therefore stops the pings within
//! one watchdog period, while a service that merely waits for the controller
//! keeps pinging.
//!
//! Without `NOTIFY_SOCKET` (not started by systemd) every call is a no-op.
//! The environment is read once, in [`Notifier::from_env`]. Tokio timers pace
//! the pings and the status: they are not a cycle clock.

use std::future::Future;
use std::sync::Arc;
use std::time::Duration;

use sd_notify::NotifyState;
use tokio::time::Instant;

use crate::gateway::control_plane::telemetry::{
    Telemetry, TelemetryInfo, TelemetrySnapshot, stop_reason_label,
};

/// How often `STATUS=` is refreshed (systemd's own limit is generous; an
/// operator reading `systemctl status` needs no more).
pub const STATUS_PERIOD: Duration = Duration::from_secs(1);

/// Why a notification could not be sent.
#[derive(Debug, thiserror::Error)]
pub enum SystemdError {
    /// The datagram to `NOTIFY_SOCKET` failed.
    #[error("systemd notification {what} to NOTIFY_SOCKET failed")]
    Notify {
        /// Which notification (`READY=1`, `WATCHDOG=1`, …).
        what: &'static str,
        /// The socket error.
        #[source]
        source: std::io::Error,
    },
}

/// The service-manager side of `serve`.
#[derive(Debug)]
pub struct Notifier {
    active: bool,
    watchdog: Option<Duration>,
    telemetry: Arc<Telemetry>,
    last_ping_heartbeat: u64,
    rate: TelegramRate,
    warned: bool,
}

impl Notifier {
    /// Reads `NOTIFY_SOCKET` and `WATCHDOG_USEC`/`WATCHDOG_PID` once.
    pub fn from_env(telemetry: Arc<Telemetry>) -> Self {
        let active = std::env::var_os("NOTIFY_SOCKET").is_some();
        let watchdog = if active {
            sd_notify::watchdog_enabled()
        } else {
            None
        };
        Self::with(active, watchdog, telemetry)
    }

    /// A notifier that never sends anything (not under systemd).
    pub fn disabled(telemetry: Arc<Telemetry>) -> Self {
        Self::with(false, None, telemetry)
    }

    fn with(active: bool, watchdog: Option<Duration>, telemetry: Arc<Telemetry>) -> Self {
        let last_ping_heartbeat = telemetry.heartbeat();
        Self {
            active,
            watchdog,
            telemetry,
            last_ping_heartbeat,
            rate: TelegramRate::default(),
            warned: false,
        }
    }

    /// Whether systemd is listening.
    pub fn is_active(&self) -> bool {
        self.active
    }

    /// The ping period: half of `WATCHDOG_USEC`, if the watchdog is on.
    pub fn watchdog_period(&self) -> Option<Duration> {
        self.watchdog.map(|d| d / 2)
    }

    fn send(&self, what: &'static str, states: &[NotifyState]) -> Result<(), SystemdError> {
        if !self.active {
            return Ok(());
        }
        sd_notify::notify(states).map_err(|source| SystemdError::Notify { what, source })
    }

    /// `READY=1`. The caller decides when: after the RSI socket is bound, the
    /// config validated, the pre-flight passed and, for a force law, the
    /// sensor streams.
    pub fn ready(&mut self) -> Result<(), SystemdError> {
        self.send("READY=1", &[NotifyState::Ready])
    }

    /// `STOPPING=1`, at the start of shutdown.
    pub fn stopping(&mut self) -> Result<(), SystemdError> {
        self.send("STOPPING=1", &[NotifyState::Stopping])
    }

    /// `WATCHDOG=1` if, and only if, the cycle thread's heartbeat advanced
    /// since the previous ping; returns whether it pinged.
    pub fn watchdog_tick(&mut self) -> Result<bool, SystemdError> {
        let heartbeat = self.telemetry.heartbeat();
        if heartbeat == self.last_ping_heartbeat {
            return Ok(false);
        }
        self.last_ping_heartbeat = heartbeat;
        self.send("WATCHDOG=1", &[NotifyState::Watchdog])?;
        Ok(true)
    }

    /// `STATUS=` from the telemetry, the rate measured since the previous
    /// call; returns the text.
    pub fn status(&mut self, now: Instant) -> Result<String, SystemdError> {
        let snap = self.telemetry.snapshot();
        let rate = self.rate.update(snap.rsi.telegrams, now);
        let text = status_line(self.telemetry.info(), &snap, rate);
        self.send("STATUS=", &[NotifyState::Status(&text)])?;
        Ok(text)
    }

    fn warn_once(&mut self, e: &SystemdError) {
        if !self.warned {
            self.warned = true;
            tracing::warn!(error = %e, source = ?std::error::Error::source(e), "systemd notification failed");
        }
    }

    /// Refreshes `STATUS=` every [`STATUS_PERIOD`] and runs the watchdog
    /// until `shutdown` resolves, then sends `STOPPING=1`. Failures are
    /// logged once and do not stop the loop. Does nothing but wait when
    /// systemd is not listening.
    pub async fn run(mut self, shutdown: impl Future<Output = ()>) {
        tokio::pin!(shutdown);
        if !self.active {
            shutdown.await;
            return;
        }
        if self
            .watchdog_period()
            .is_some_and(|p| p < Duration::from_millis(100))
        {
            tracing::warn!(
                "WatchdogSec is below 200 ms: the cycle thread beats only every 100 ms when idle, \
                 pings may be missed"
            );
        }
        let mut status = tokio::time::interval(STATUS_PERIOD);
        status.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        // Without a watchdog the second timer never fires.
        let period = self.watchdog_period().unwrap_or(Duration::from_secs(3600));
        let mut watchdog = tokio::time::interval_at(Instant::now() + period, period);
        watchdog.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        loop {
            tokio::select! {
                _ = &mut shutdown => break,
                now = status.tick() => {
                    if let Err(e) = self.status(now) {
                        self.warn_once(&e);
                    }
                }
                _ = watchdog.tick(), if self.watchdog.is_some() => {
                    if let Err(e) = self.watchdog_tick() {
                        self.warn_once(&e);
                    }
                }
            }
        }
        if let Err(e) = self.stopping() {
            self.warn_once(&e);
        }
    }
}

/// Telegrams per second between two status updates.
#[derive(Debug, Default, Clone, Copy)]
struct TelegramRate {
    last: Option<(u64, Instant)>,
}

impl TelegramRate {
    fn update(&mut self, telegrams: u64, now: Instant) -> Option<f64> {
        let rate = self.last.and_then(|(n, t)| {
            let dt = now.checked_duration_since(t)?.as_secs_f64();
            (dt > 0.0).then(|| telegrams.saturating_sub(n) as f64 / dt)
        });
        self.last = Some((telegrams, now));
        rate
    }
}

/// The `STATUS=` text: "serving damping, 83.3 Hz, 0 late, F 49.8 N" during a
/// session, what the gateway waits for otherwise. `rate_hz` is the measured
/// telegram rate (`None` before two measurements).
pub(crate) fn status_line(
    info: &TelemetryInfo,
    s: &TelemetrySnapshot,
    rate_hz: Option<f64>,
) -> String {
    let law = &info.law;
    let mut text = if s.session_active {
        let rate = rate_hz.map_or_else(|| "? Hz".to_string(), |r| format!("{r:.1} Hz"));
        let force = if s.control.force_n.is_finite() {
            format!("F {:.1} N", s.control.force_n)
        } else {
            "F – N".to_string()
        };
        format!("serving {law}, {rate}, {} late, {force}", s.rsi.late)
    } else {
        format!(
            "waiting for the controller ({law}), {} telegrams so far, {} late",
            s.rsi.telegrams, s.rsi.late
        )
    };
    if s.session_active && info.sensor_required && !s.sensor.fresh {
        text.push_str(", sensor not fresh");
    }
    if !s.law_enabled {
        text.push_str(", law off (hold)");
    }
    if let Some(reason) = s.latched_stop() {
        text.push_str(", SAFETY STOP (");
        text.push_str(stop_reason_label(reason));
        text.push_str(") until a new RSI session");
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cycle::StopReason;
    use crate::cycle::counters::RsiCounters;
    use crate::gateway::control_plane::telemetry::{
        ControlTelemetry, SensorTelemetry, test_telemetry,
    };

    #[test]
    fn status_during_a_session() {
        let t = test_telemetry("damping", true);
        t.record_session_started();
        t.store_rsi(&RsiCounters {
            telegrams: 1000,
            ..RsiCounters::default()
        });
        t.store_sensor(&SensorTelemetry {
            fresh: true,
            ..SensorTelemetry::default()
        });
        t.store_control(&ControlTelemetry {
            force_n: 49.83,
            setpoint: 50.0,
            correction_norm_mm: 0.0,
        });
        assert_eq!(
            status_line(t.info(), &t.snapshot(), Some(83.333)),
            "serving damping, 83.3 Hz, 0 late, F 49.8 N"
        );
        t.store_safety_stop(Some(StopReason::SensorStale));
        t.store_sensor(&SensorTelemetry::default());
        assert_eq!(
            status_line(t.info(), &t.snapshot(), None),
            "serving damping, ? Hz, 0 late, F 49.8 N, sensor not fresh, \
             SAFETY STOP (sensor_stale) until a new RSI session"
        );
    }

    #[test]
    fn status_while_waiting() {
        let t = test_telemetry("none", false);
        assert_eq!(
            status_line(t.info(), &t.snapshot(), Some(0.0)),
            "waiting for the controller (none), 0 telegrams so far, 0 late"
        );
    }

    #[test]
    fn the_rate_is_measured_between_updates() {
        let mut r = TelegramRate::default();
        let t0 = Instant::now();
        assert_eq!(r.update(0, t0), None);
        let rate = r.update(250, t0 + Duration::from_secs(3)).unwrap();
        assert!((rate - 83.333).abs() < 0.01, "{rate}");
        assert_eq!(r.update(250, t0 + Duration::from_secs(3)), None, "dt = 0");
    }

    #[test]
    fn watchdog_pings_only_after_a_heartbeat() {
        let t = Arc::new(test_telemetry("none", false));
        // Disabled: nothing is sent, but the gate still works.
        let mut n = Notifier::disabled(t.clone());
        assert!(!n.is_active());
        assert_eq!(n.watchdog_period(), None);
        assert!(!n.watchdog_tick().unwrap());
        t.beat(crate::time::Mono::from_ns(1));
        assert!(n.watchdog_tick().unwrap());
        assert!(!n.watchdog_tick().unwrap(), "stalled: no second ping");
        t.beat(crate::time::Mono::from_ns(2));
        t.beat(crate::time::Mono::from_ns(3));
        assert!(n.watchdog_tick().unwrap());
        n.ready().unwrap();
        n.stopping().unwrap();
        assert!(n.status(Instant::now()).unwrap().starts_with("waiting"));
    }
}
