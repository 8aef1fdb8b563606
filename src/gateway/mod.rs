//! The production runtime: the RSI transports, the sensor client, the cycle
//! thread's real-time set-up and the process around them. The protocol and
//! control work it calls is sans-IO; the OS primitives are in `platform`.
//!
//! The control plane around the cycle thread: `telemetry` (the atomics the
//! cycle publishes), `events` (its event ring and the rate-limited logger),
//! `metrics` + `health` + `http` (`/metrics`, `/health`), `systemd`
//! (`READY`, `STATUS`, the heartbeat-gated watchdog, `STOPPING`).

pub mod control_plane;
pub mod cycle_thread;
pub mod sensor;
pub mod server;
