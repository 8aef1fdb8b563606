//! `/health`: is the gateway doing its job right now? A pure function of a
//! telemetry snapshot and the time, so every rule is unit-tested without a
//! server, a clock or a cycle thread.
//!
//! Healthy (HTTP 200) means all of:
//! - the cycle thread is alive: it has beaten at least once and its latest
//!   heartbeat is at most [`HealthRules::stall_after`] old (it beats on every
//!   wake-up, at least every 100 ms, telegrams or not);
//! - no safety stop is latched for the current session. A stop stays latched
//!   until a new RSI session starts, whether or not the controller is still
//!   talking: after an outage longer than `sensor.max_hold` the cycle latches
//!   a `sensor_stale` stop, so the health stays 503 until RSI is restarted;
//! - during an RSI session, for a law that needs force, the sensor is fresh.
//!   An outage shorter than `sensor.max_hold` is 503 while it lasts and 200
//!   again as soon as force is usable.
//!
//! Outside a session a missing sensor is not a fault: nothing depends on it.

use std::time::Duration;

use serde::Serialize;

use crate::gateway::control_plane::telemetry::{
    Identity, TelemetryInfo, TelemetrySnapshot, stop_reason_label,
};
use crate::time::{Mono, Nanos};

/// Thresholds of the rules.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HealthRules {
    /// A heartbeat older than this means the cycle thread is hung.
    pub stall_after: Duration,
}

impl Default for HealthRules {
    /// One second: ten missed 100 ms wake-ups, far beyond scheduling noise.
    fn default() -> Self {
        Self {
            stall_after: Duration::from_secs(1),
        }
    }
}

/// The verdict and the JSON body served with it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Health {
    /// `"ok"` or `"unavailable"`.
    pub status: &'static str,
    /// The cycle thread beat recently.
    pub cycle_alive: bool,
    /// A controller session is active.
    pub session_active: bool,
    /// The cycle had usable force (meaningful during a session with a force law).
    pub sensor_fresh: bool,
    /// The latched safety stop's reason, if any.
    pub safety_stop: Option<&'static str>,
    /// The law being served.
    pub law: String,
    /// Where the wrench comes from: `"ati"`, `"virtual"` or `"none"`.
    pub sensor: &'static str,
    /// The wrench is computed from a virtual environment (`--virtual-environment`),
    /// not measured: the gateway is being commissioned, nothing is touched.
    pub virtual_environment: bool,
    /// Why it is unavailable (empty when ok).
    pub reasons: Vec<String>,
}

impl Health {
    /// With the gateway's wrench source (`sensor`, `virtual_environment`).
    pub fn with_identity(mut self, id: &Identity) -> Self {
        self.sensor = id.sensor;
        self.virtual_environment = id.sensor == "virtual";
        self
    }

    /// Whether the verdict is 200.
    pub fn is_ok(&self) -> bool {
        self.reasons.is_empty()
    }
}

/// Applies the rules (see the module doc). `now` is on the clock the
/// heartbeat was stamped with (`platform::clock::now`).
pub(crate) fn evaluate(
    now: Mono,
    info: &TelemetryInfo,
    snap: &TelemetrySnapshot,
    rules: &HealthRules,
) -> Health {
    let mut reasons = Vec::new();
    let stall_ns = Nanos::from_duration(rules.stall_after);
    let since_beat = now.saturating_since(snap.heartbeat_ns);
    let cycle_alive = snap.heartbeat > 0 && since_beat <= stall_ns;
    if snap.heartbeat == 0 {
        reasons.push("cycle thread has not started".to_string());
    } else if !cycle_alive {
        reasons.push(format!(
            "cycle thread heartbeat stalled for {:.3} s",
            since_beat.as_secs_f64()
        ));
    }
    if snap.fail_stop {
        reasons.push(
            "fail-stop: an RSI session this process did not see begin may be running; nothing is answered until the controller is silent for the restart gap".to_string(),
        );
    }
    let stop = snap.latched_stop();
    if let Some(reason) = stop {
        reasons.push(format!(
            "safety stop latched ({}) until a new RSI session",
            stop_reason_label(reason)
        ));
    }
    if snap.session_active && info.sensor_required && !snap.sensor.fresh {
        reasons.push(match snap.sensor.age_ns {
            Some(age) => format!(
                "sensor not fresh (newest sample {:.1} ms old)",
                age.as_ns() as f64 * 1e-6
            ),
            None => "sensor not fresh (no sample yet)".to_string(),
        });
    }
    Health {
        status: if reasons.is_empty() {
            "ok"
        } else {
            "unavailable"
        },
        cycle_alive,
        session_active: snap.session_active,
        sensor_fresh: snap.sensor.fresh,
        safety_stop: stop.map(stop_reason_label),
        law: info.law.clone(),
        sensor: "none",
        virtual_environment: false,
        reasons,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cycle::StopReason;
    use crate::gateway::control_plane::telemetry::{SensorTelemetry, Telemetry, test_telemetry};

    const MS: u64 = 1_000_000;

    fn check(t: &Telemetry, now_ns: u64) -> Health {
        evaluate(
            Mono::from_ns(now_ns),
            t.info(),
            &t.snapshot(),
            &HealthRules::default(),
        )
    }

    fn fresh(t: &Telemetry, fresh: bool) {
        t.store_sensor(&SensorTelemetry {
            samples: 1,
            age_ns: Some(Nanos::from_ns(if fresh { MS } else { 600 * MS })),
            fresh,
            ..SensorTelemetry::default()
        });
    }

    #[test]
    fn not_started_then_alive_then_stalled() {
        let t = test_telemetry("none", false);
        let h = check(&t, 5 * MS);
        assert!(!h.is_ok());
        assert_eq!(h.reasons, ["cycle thread has not started"]);
        t.beat(Mono::from_ns(10 * MS));
        let h = check(&t, 1_010 * MS);
        assert!(h.is_ok(), "{h:?}");
        assert_eq!(h.status, "ok");
        let h = check(&t, 1_011 * MS);
        assert!(!h.cycle_alive);
        assert!(h.reasons[0].contains("stalled"), "{h:?}");
    }

    #[test]
    fn short_outage_is_unhealthy_only_while_it_lasts() {
        let t = test_telemetry("damping", true);
        t.beat(Mono::from_ns(0));
        t.record_session_started();
        fresh(&t, true);
        assert!(check(&t, 0).is_ok());
        fresh(&t, false);
        let h = check(&t, 0);
        assert!(!h.is_ok());
        assert!(h.reasons[0].contains("sensor not fresh"), "{h:?}");
        fresh(&t, true);
        assert!(check(&t, 0).is_ok());
    }

    #[test]
    fn long_outage_latches_until_a_new_session() {
        let t = test_telemetry("damping", true);
        t.beat(Mono::from_ns(0));
        t.record_session_started();
        fresh(&t, false);
        // Past sensor.max_hold the cycle latches the stop.
        t.store_safety_stop(Some(StopReason::SensorStale));
        // The sensor comes back: still 503 …
        fresh(&t, true);
        let h = check(&t, 0);
        assert_eq!(h.safety_stop, Some("sensor_stale"));
        assert!(!h.is_ok());
        // … also after the controller stopped RSI (no session) …
        t.store_session_active(false);
        assert!(!check(&t, 0).is_ok());
        // … until a new session starts.
        t.record_session_started();
        let h = check(&t, 0);
        assert!(h.is_ok(), "{h:?}");
        assert_eq!(h.safety_stop, None);
    }

    #[test]
    fn sensor_only_matters_in_a_session_of_a_force_law() {
        let t = test_telemetry("damping", true);
        t.beat(Mono::from_ns(0));
        assert!(check(&t, 0).is_ok(), "no session: no sensor needed");
        let none = test_telemetry("none", false);
        none.beat(Mono::from_ns(0));
        none.record_session_started();
        assert!(check(&none, 0).is_ok(), "law none needs no sensor");
    }

    #[test]
    fn every_reason_is_listed() {
        let t = test_telemetry("damping", true);
        t.beat(Mono::from_ns(0));
        t.record_session_started();
        t.store_safety_stop(Some(StopReason::ForceLimit));
        let h = check(&t, 2_000 * MS);
        assert_eq!(h.reasons.len(), 3, "{h:?}");
        let json = serde_json::to_value(&h).unwrap();
        assert_eq!(json["status"], "unavailable");
        assert_eq!(json["safety_stop"], "force_limit");
    }
}
