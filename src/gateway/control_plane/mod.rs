//! The control plane around the cycle thread: `service` (the main runtime of
//! `serve`), `telemetry` (the atomics the cycle publishes), `events` (the
//! rate-limited event logger), `logging`, `metrics` + `health` + `http`
//! (`/metrics`, `/health`), `systemd` (`READY`, `STATUS`, the heartbeat-gated
//! watchdog, `STOPPING`).

pub mod events;
pub mod health;
pub mod http;
pub mod logging;
pub mod metrics;
pub mod service;
pub mod systemd;
pub mod telemetry;
