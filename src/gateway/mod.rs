//! The production runtime: the RSI transports, the sensor client, the cycle
//! thread's real-time set-up and the process around them. The protocol and
//! control work it calls is sans-IO; the OS primitives are in `platform`.
//!
//! The control plane around the cycle thread: `telemetry` (the atomics the
//! cycle publishes), `events` (its event ring and the rate-limited logger),
//! `metrics` + `health` + `http` (`/metrics`, `/health`), `systemd`
//! (`READY`, `STATUS`, the heartbeat-gated watchdog, `STOPPING`).

pub mod cycle_io;
pub mod events;
pub mod health;
pub mod http;
pub mod logging;
pub mod metrics;
pub mod realtime;
pub mod restart_state;
pub mod rsi_tcp;
pub mod rsi_udp;
pub mod sensor;
pub mod sensor_source;
pub mod server;
pub mod service;
pub mod stop;
pub mod systemd;
pub mod telemetry;
