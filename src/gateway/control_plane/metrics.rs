//! `/metrics`: the [`Telemetry`] as Prometheus text (format 0.0.4), written by
//! the `prometheus-client` crate's encoder.
//!
//! Why a custom [`Collector`] instead of registered `Counter`/`Gauge` handles
//! updated on scrape: the values already live in the cycle thread's atomics,
//! cumulative. `prometheus-client`'s `Counter` can only be incremented, so
//! mirroring would mean remembering the previous value per counter and
//! racing concurrent scrapes over the delta; a collector instead reads one
//! [`Telemetry::snapshot`] per scrape and encodes it with `ConstCounter` /
//! `ConstGauge` / the encoder's histogram writer — the crate's documented
//! way to export values maintained elsewhere. One source of truth, no state
//! in the HTTP side, and a scrape never writes anything the cycle reads.
//!
//! Counter names carry no `_total` here: the encoder appends it (and
//! `prometheus-client` 0.26 asserts against a doubled suffix). Units follow
//! Prometheus base units (seconds, meters, newtons); every name has the
//! prefix `forcegate_`. The list with meanings is in `docs/operations.md`.

use std::collections::HashMap;
use std::fmt;
use std::sync::Arc;

use prometheus_client::collector::Collector;
use prometheus_client::encoding::{DescriptorEncoder, EncodeMetric, NoLabelSet};
use prometheus_client::metrics::MetricType;
use prometheus_client::metrics::counter::ConstCounter;
use prometheus_client::metrics::exemplar::Exemplar;
use prometheus_client::metrics::gauge::ConstGauge;
use prometheus_client::metrics::info::Info;
use prometheus_client::registry::{Registry, Unit};

use crate::gateway::control_plane::telemetry::{
    STOP_REASONS, TURNAROUND_BOUNDS_NS, Telemetry, TelemetrySnapshot, stop_reason_label,
};
use crate::time::Mono;

/// The `Content-Type` of what [`Exporter::render`] returns.
pub const CONTENT_TYPE: &str = prometheus_client::encoding::prometheus_text::CONTENT_TYPE;

/// Why metrics could not be encoded (a formatting error inside the encoder).
#[derive(Debug, thiserror::Error)]
pub enum MetricsError {
    /// The encoder failed writing into its string.
    #[error("encoding the /metrics exposition failed")]
    Encode(#[source] fmt::Error),
}

/// The registry with the telemetry collector, built once per server.
#[derive(Debug)]
pub struct Exporter {
    registry: Registry,
}

impl Exporter {
    /// A registry (prefix `forcegate`) that collects from `telemetry` at every
    /// scrape; `now` is the clock the heartbeat is stamped with
    /// (`platform::clock::now`).
    pub fn new(telemetry: Arc<Telemetry>, now: fn() -> Mono) -> Self {
        // The root has no prefix, so the info metric is `forcegate_info` (the
        // Prometheus convention: `<namespace>_info`); everything else is
        // `forcegate_<name>` from the prefixed sub-registry.
        let mut registry = Registry::default();
        registry.register_collector(Box::new(InfoCollector {
            telemetry: telemetry.clone(),
        }));
        registry
            .sub_registry_with_prefix("forcegate")
            .register_collector(Box::new(TelemetryCollector { telemetry, now }));
        Self { registry }
    }

    /// The exposition text.
    pub fn render(&self) -> Result<String, MetricsError> {
        let mut out = String::with_capacity(8 * 1024);
        prometheus_client::encoding::prometheus_text::encode(&mut out, &self.registry)
            .map_err(MetricsError::Encode)?;
        Ok(out)
    }
}

/// `forcegate_info{version, law, robot_model, config_file, sensor} 1`.
#[derive(Debug)]
struct InfoCollector {
    telemetry: Arc<Telemetry>,
}

impl Collector for InfoCollector {
    fn encode(&self, mut enc: DescriptorEncoder) -> Result<(), fmt::Error> {
        let info = self.telemetry.info();
        let id = self.telemetry.identity();
        let i = Info::new(vec![
            ("version", env!("CARGO_PKG_VERSION")),
            ("law", info.law.as_str()),
            ("robot_model", id.robot_model.as_str()),
            ("config_file", id.config_file.as_str()),
            ("sensor", id.sensor),
        ]);
        i.encode(enc.encode_descriptor(
            "forcegate",
            "What this gateway is: version, law, robot model, config file and wrench source (sensor = ati | virtual | none).",
            None,
            i.metric_type(),
        )?)
    }
}

#[derive(Debug)]
struct TelemetryCollector {
    telemetry: Arc<Telemetry>,
    now: fn() -> Mono,
}

fn counter(enc: &mut DescriptorEncoder, name: &str, help: &str, v: u64) -> fmt::Result {
    let c = ConstCounter::new(v);
    c.encode(enc.encode_descriptor(name, help, None, c.metric_type())?)
}

fn gauge(
    enc: &mut DescriptorEncoder,
    name: &str,
    help: &str,
    unit: Option<&Unit>,
    v: f64,
) -> fmt::Result {
    let g = ConstGauge::new(v);
    g.encode(enc.encode_descriptor(name, help, unit, g.metric_type())?)
}

fn flag(enc: &mut DescriptorEncoder, name: &str, help: &str, v: bool) -> fmt::Result {
    let g = ConstGauge::new(i64::from(v));
    g.encode(enc.encode_descriptor(name, help, None, g.metric_type())?)
}

const NS: f64 = 1e-9;

impl TelemetryCollector {
    fn encode_snapshot(
        &self,
        now: Mono,
        s: &TelemetrySnapshot,
        enc: &mut DescriptorEncoder,
    ) -> fmt::Result {
        let info = self.telemetry.info();
        let i = Info::new(vec![
            ("law", info.law.as_str()),
            ("version", env!("CARGO_PKG_VERSION")),
        ]);
        i.encode(enc.encode_descriptor(
            "gateway",
            "The law being served and the forcegate version.",
            None,
            i.metric_type(),
        )?)?;
        gauge(
            enc,
            "rsi_cycle",
            "Configured RSI interpolation cycle (rsi.cycle).",
            Some(&Unit::Seconds),
            info.rsi_cycle.as_secs_f64(),
        )?;

        for (name, help, v) in s.rsi.metrics() {
            counter(enc, name, help, v)?;
        }
        flag(
            enc,
            "rsi_fail_stop",
            "1 while fail-stop: nothing is answered until the controller is silent for the restart gap.",
            s.fail_stop,
        )?;
        counter(
            enc,
            "rsi_sessions",
            "Controller sessions started (first, restarts, reconnects).",
            s.sessions,
        )?;
        flag(
            enc,
            "rsi_session_active",
            "1 while a controller session is active.",
            s.session_active,
        )?;

        let t = &s.turnaround;
        let buckets: Vec<(f64, u64)> = TURNAROUND_BOUNDS_NS
            .iter()
            .zip(t.buckets.iter())
            .map(|(&bound, &n)| (bound as f64 * NS, n))
            .collect();
        let mut h = enc.encode_descriptor(
            "rsi_turnaround",
            "Telegram received to reply sent.",
            Some(&Unit::Seconds),
            MetricType::Histogram,
        )?;
        h.encode_histogram::<NoLabelSet>(
            t.sum_ns.as_ns() as f64 * NS,
            t.count(),
            &buckets,
            None::<&HashMap<usize, Exemplar<NoLabelSet, f64>>>,
        )?;

        let sensor = &s.sensor;
        counter(
            enc,
            "sensor_samples",
            "Samples received from the sensor.",
            sensor.samples,
        )?;
        counter(
            enc,
            "sensor_lost",
            "Samples the sensor sent that never arrived.",
            sensor.lost,
        )?;
        counter(
            enc,
            "sensor_stale",
            "Cycles whose newest sample was not usable (stale or flagged).",
            sensor.stale,
        )?;
        gauge(
            enc,
            "sensor_sample_age",
            "Age of the newest sample when the cycle read it (NaN before the first).",
            Some(&Unit::Seconds),
            sensor.age_ns.map_or(f64::NAN, |a| a.as_ns() as f64 * NS),
        )?;
        flag(
            enc,
            "sensor_fresh",
            "1 while the cycle has usable force.",
            sensor.fresh,
        )?;

        let c = &s.control;
        gauge(
            enc,
            "force",
            "Pressing force along the contact direction n (NaN before the first reading).",
            Some(&Unit::Other("newtons".into())),
            c.force_n,
        )?;
        gauge(
            enc,
            "setpoint",
            "Active setpoint in the law's setpoint unit (N for force laws; NaN before the first cycle).",
            None,
            c.setpoint,
        )?;
        gauge(
            enc,
            "correction_norm",
            "Norm of the translational correction sent.",
            Some(&Unit::Meters),
            c.correction_norm_mm * 1e-3,
        )?;
        flag(
            enc,
            "law_enabled",
            "1 while the robot program has the law switched on.",
            s.law_enabled,
        )?;
        let stop = s.latched_stop();
        let g = ConstGauge::new(0i64);
        let mut m = enc.encode_descriptor(
            "safety_stop",
            "1 for the reason of the safety stop latched in this session, else 0.",
            None,
            g.metric_type(),
        )?;
        for reason in STOP_REASONS {
            let label = stop_reason_label(reason);
            let labels = [("reason", label)];
            let v = i64::from(stop.map(stop_reason_label) == Some(label));
            ConstGauge::new(v).encode(m.encode_family(&labels)?)?;
        }
        flag(
            enc,
            "preflight_stable",
            "1 when the pre-flight analysis called the law stable on the configured cell.",
            s.preflight_stable,
        )?;
        counter(
            enc,
            "event_queue_drops",
            "Gateway events dropped because the event ring was full.",
            s.event_drops,
        )?;
        counter(
            enc,
            "recorder_drops",
            "Records or events the recorder had to drop.",
            s.recorder_drops,
        )?;
        gauge(
            enc,
            "live_clients",
            "Live-view (Foxglove WebSocket) clients connected.",
            None,
            s.live.clients as f64,
        )?;
        counter(
            enc,
            "live_messages",
            "Messages the live view handed to its subscribed clients' queues.",
            s.live.published,
        )?;
        counter(
            enc,
            "live_ring_drops",
            "Records or events the live view lost because the recorder's rings were full.",
            s.live.ring_dropped,
        )?;
        counter(
            enc,
            "cycle_heartbeats",
            "Cycle-thread wake-ups.",
            s.heartbeat,
        )?;
        gauge(
            enc,
            "cycle_heartbeat_age",
            "Time since the cycle thread's latest wake-up (NaN before the first).",
            Some(&Unit::Seconds),
            if s.heartbeat == 0 {
                f64::NAN
            } else {
                now.saturating_since(s.heartbeat_ns).as_ns() as f64 * NS
            },
        )
    }
}

impl Collector for TelemetryCollector {
    fn encode(&self, mut encoder: DescriptorEncoder) -> Result<(), fmt::Error> {
        let snap = self.telemetry.snapshot();
        self.encode_snapshot((self.now)(), &snap, &mut encoder)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cycle::StopReason;
    use crate::gateway::control_plane::telemetry::{
        ControlTelemetry, test_counters, test_sensor, test_telemetry,
    };

    fn value(text: &str, series: &str) -> f64 {
        let line = text
            .lines()
            .find(|l| l.starts_with(series) && l[series.len()..].starts_with(' '))
            .unwrap_or_else(|| panic!("{series} missing in\n{text}"));
        line[series.len()..].trim().parse().unwrap()
    }

    /// The series names of `tools/grafana/forcegate.json`'s queries (the
    /// `forcegate_…` tokens), each of which `/metrics` must export.
    #[test]
    fn every_metric_the_dashboard_queries_is_exported() {
        let dashboard: serde_json::Value =
            serde_json::from_str(include_str!("../../../tools/grafana/forcegate.json")).unwrap();
        let mut exprs = Vec::new();
        for panel in dashboard["panels"].as_array().unwrap() {
            for t in panel["targets"].as_array().unwrap() {
                exprs.push(t["expr"].as_str().unwrap().to_string());
            }
        }
        exprs.push(
            dashboard["templating"]["list"][1]["definition"]
                .as_str()
                .unwrap()
                .to_string(),
        );
        let t = Arc::new(test_telemetry("damping", true));
        t.store_rsi(&test_counters());
        t.record_turnaround(crate::time::Nanos::from_ns(15_000));
        t.store_sensor(&test_sensor());
        t.store_safety_stop(Some(StopReason::ForceLimit));
        let text = Exporter::new(t, || Mono::from_ns(1)).render().unwrap();
        let exported: std::collections::BTreeSet<&str> = text
            .lines()
            .filter(|l| !l.starts_with('#'))
            .filter_map(|l| l.split(['{', ' ']).next())
            .collect();
        let mut names = Vec::new();
        for e in &exprs {
            let mut rest = e.as_str();
            while let Some(i) = rest.find("forcegate_") {
                let tail = &rest[i..];
                let end = tail
                    .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
                    .unwrap_or(tail.len());
                names.push(tail[..end].to_string());
                rest = &tail[end..];
            }
        }
        assert!(names.len() > 15, "{names:?}");
        let missing: Vec<_> = names
            .iter()
            .filter(|n| !exported.contains(n.as_str()))
            .collect();
        assert!(missing.is_empty(), "not exported: {missing:?}\n{text}");
    }

    #[test]
    fn every_metric_is_exported_with_its_value() {
        let t = Arc::new(test_telemetry("damping", true));
        t.store_rsi(&test_counters());
        t.record_session_started();
        t.record_turnaround(crate::time::Nanos::from_ns(15_000));
        t.record_turnaround(crate::time::Nanos::from_ns(11_000_000));
        t.record_turnaround(crate::time::Nanos::from_ns(60_000_000));
        t.store_sensor(&test_sensor());
        t.store_control(&ControlTelemetry {
            force_n: 49.8,
            setpoint: 50.0,
            correction_norm_mm: 1.5,
        });
        t.store_safety_stop(Some(StopReason::ForceLimit));
        t.store_event_drops(4);
        t.store_live(&crate::record::LiveStats {
            clients: 2,
            published: 1234,
            ring_dropped: 3,
        });
        t.beat(Mono::from_ns(1_000_000_000));
        let text = Exporter::new(t, || Mono::from_ns(1_250_000_000))
            .render()
            .unwrap();

        assert!(
            text.contains("forcegate_gateway_info{law=\"damping\",version="),
            "{text}"
        );
        assert_eq!(value(&text, "forcegate_rsi_cycle_seconds"), 0.012);
        for (name, v) in [
            ("rsi_telegrams", 10.0),
            ("rsi_answered", 9.0),
            ("rsi_late", 1.0),
            ("rsi_missed", 2.0),
            ("rsi_gaps", 1.0),
            ("rsi_duplicates", 3.0),
            ("rsi_stale", 4.0),
            ("rsi_restarts", 5.0),
            ("rsi_strangers", 6.0),
            ("rsi_invalid", 7.0),
            ("rsi_setpoints_refused", 8.0),
            ("rsi_tasks_refused", 13.0),
            ("rsi_fail_stop_telegrams", 11.0),
            ("rsi_resumed", 12.0),
            ("rsi_sessions", 1.0),
            ("sensor_samples", 100.0),
            ("sensor_lost", 2.0),
            ("sensor_stale", 3.0),
            ("event_queue_drops", 4.0),
            ("recorder_drops", 0.0),
            ("live_messages", 1234.0),
            ("live_ring_drops", 3.0),
            ("cycle_heartbeats", 1.0),
        ] {
            assert_eq!(
                value(&text, &format!("forcegate_{name}_total")),
                v,
                "{name}"
            );
            assert!(text.contains(&format!("# TYPE forcegate_{name}_total counter")));
        }
        assert_eq!(value(&text, "forcegate_rsi_session_active"), 1.0);
        assert_eq!(value(&text, "forcegate_live_clients"), 2.0);
        assert_eq!(value(&text, "forcegate_sensor_sample_age_seconds"), 0.0015);
        assert_eq!(value(&text, "forcegate_sensor_fresh"), 1.0);
        assert_eq!(value(&text, "forcegate_force_newtons"), 49.8);
        assert_eq!(value(&text, "forcegate_setpoint"), 50.0);
        assert_eq!(value(&text, "forcegate_correction_norm_meters"), 0.0015);
        assert_eq!(value(&text, "forcegate_law_enabled"), 1.0);
        assert_eq!(value(&text, "forcegate_preflight_stable"), 1.0);
        assert_eq!(
            value(&text, "forcegate_safety_stop{reason=\"force_limit\"}"),
            1.0
        );
        assert_eq!(
            value(&text, "forcegate_safety_stop{reason=\"sensor_stale\"}"),
            0.0
        );
        assert_eq!(value(&text, "forcegate_cycle_heartbeat_age_seconds"), 0.25);

        // The histogram: cumulative buckets in seconds, +Inf = count.
        assert!(text.contains("# TYPE forcegate_rsi_turnaround_seconds histogram"));
        let b = |le: &str| {
            value(
                &text,
                &format!("forcegate_rsi_turnaround_seconds_bucket{{le=\"{le}\"}}"),
            )
        };
        assert_eq!(b("1e-05"), 0.0);
        assert_eq!(b("2e-05"), 1.0);
        assert_eq!(b("0.01"), 1.0);
        assert_eq!(b("0.012"), 2.0);
        assert_eq!(b("0.05"), 2.0);
        assert_eq!(b("+Inf"), 3.0);
        assert_eq!(value(&text, "forcegate_rsi_turnaround_seconds_count"), 3.0);
        assert!((value(&text, "forcegate_rsi_turnaround_seconds_sum") - 0.071015).abs() < 1e-12);
        assert!(!text.contains("_total_total"));
    }

    #[test]
    fn the_info_metric_names_version_law_robot_config_and_sensor() {
        use crate::gateway::control_plane::telemetry::Identity;
        let t = test_telemetry("damping", true).with_identity(Identity {
            robot_model: "kr16_2".into(),
            config_file: "/etc/forcegate/robot1.toml".into(),
            sensor: "virtual",
        });
        let text = Exporter::new(Arc::new(t), || Mono::from_ns(1))
            .render()
            .unwrap();
        let want = format!(
            "forcegate_info{{version=\"{}\",law=\"damping\",robot_model=\"kr16_2\",config_file=\"/etc/forcegate/robot1.toml\",sensor=\"virtual\"}} 1",
            env!("CARGO_PKG_VERSION")
        );
        assert!(text.lines().any(|l| l == want), "{want}\n{text}");
        // Every other series keeps its prefix.
        assert!(
            text.contains("\nforcegate_rsi_telegrams_total 0\n"),
            "{text}"
        );
        // A tool's telemetry without an identity: empty labels, sensor none.
        let text = Exporter::new(Arc::new(test_telemetry("none", false)), || Mono::from_ns(1))
            .render()
            .unwrap();
        assert!(
            text.contains("robot_model=\"\",config_file=\"\",sensor=\"none\"} 1"),
            "{text}"
        );
    }

    #[test]
    fn fresh_telemetry_exports_nan_for_unknowns() {
        let t = Arc::new(test_telemetry("none", false));
        let text = Exporter::new(t, || Mono::from_ns(0)).render().unwrap();
        assert!(value(&text, "forcegate_force_newtons").is_nan());
        assert!(value(&text, "forcegate_sensor_sample_age_seconds").is_nan());
        assert!(value(&text, "forcegate_cycle_heartbeat_age_seconds").is_nan());
        assert_eq!(value(&text, "forcegate_rsi_turnaround_seconds_count"), 0.0);
    }
}
