//! Start-up of the restart-state record (issue 16): where the file is, what
//! the predecessor left in it, and how the endpoint starts from that —
//! resume, fail-stop or normal (`cycle::restart::judge`). Runs once, before
//! the cycle thread answers anything; logs its decision.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use crate::config::GatewayConfig;
use crate::cycle::endpoint::RsiEndpoint;
use crate::cycle::restart::{self, FailStopReason, RECORD_LEN, RecordWriter, Startup};
use crate::gateway::cycle_thread::cycle_io::StateRecord;
use crate::platform::clock;
use crate::platform::state_file::{StateFile, boot_id};
use crate::rsi::config::Protocol;
use crate::time::{Mono, Nanos};

/// The state file for a gateway listening on `local` (`None`: none).
///
/// `rsi.state_file` wins (`""`: none). Unset, a fixed port gets
/// `forcegate-<udp|tcp>-<port>.state` in systemd's `$RUNTIME_DIRECTORY`, else
/// in `/dev/shm`: one file per socket, which only one process can hold. An
/// ephemeral port (0) gets none: a restarted process cannot get the port the
/// controller was talking to.
pub(crate) fn path_for(
    cfg: &GatewayConfig,
    protocol: Protocol,
    configured_port: u16,
) -> Option<PathBuf> {
    if let Some(p) = &cfg.rsi.state_file {
        return (!p.as_os_str().is_empty()).then(|| p.clone());
    }
    let proto = match protocol {
        Protocol::Udp => "udp",
        Protocol::Tcp => "tcp",
    };
    crate::platform::state_file::default_path(proto, configured_port)
}

/// Opens the record, decides how `endpoint` starts and tells it. Returns the
/// record the cycle thread keeps writing (`None`: no file).
pub fn start(
    cfg: &GatewayConfig,
    protocol: Protocol,
    configured: SocketAddr,
    endpoint: &mut RsiEndpoint,
) -> Option<StateRecord> {
    let gap =
        Nanos::from_duration(cfg.rsi.cycle).saturating_mul(u64::from(cfg.rsi.restart_gap_cycles));
    endpoint.bind_listen(configured);
    let path = path_for(cfg, protocol, configured.port());
    let opened = path.as_deref().map(|p| (p, StateFile::open(p, RECORD_LEN)));
    let now = clock::now();
    match opened {
        None if configured.port() == 0 => {
            tracing::debug!(
                "ephemeral listen port: no restart-state file (no controller can be talking to a port that did not exist)"
            );
            endpoint.start(now, Startup::Normal);
            None
        }
        None => {
            tracing::warn!(
                "no restart-state file (rsi.state_file): a restart of this gateway during a running RSI session cannot be resumed, so every start is fail-stop (nothing is answered until the controller has been silent for the restart gap)"
            );
            endpoint.start(now, Startup::FailStop(FailStopReason::NoStateFile));
            None
        }
        Some((p, Err(e))) => {
            tracing::warn!(
                "restart-state file {}: {e}: a restart during a running RSI session cannot be resumed; starting fail-stop",
                p.display()
            );
            endpoint.start(now, Startup::FailStop(FailStopReason::NoStateFile));
            None
        }
        Some((p, Ok(file))) => {
            let boot = boot_id();
            let startup = restart::judge(now, file.bytes(), boot, endpoint.config_hash(), gap);
            endpoint.start(now, startup.clone());
            // What the endpoint made of it (it refuses records it cannot resume).
            let decided = match (startup, endpoint.fail_stop_reason()) {
                (Startup::Resume(_), Some(reason)) => Startup::FailStop(reason),
                (s, _) => s,
            };
            log(now, p, &decided, file.bytes());
            Some(StateRecord {
                writer: RecordWriter::after(file.bytes()),
                file,
                boot_id: boot,
            })
        }
    }
}

fn log(now: Mono, path: &Path, startup: &Startup, bytes: &[u8]) {
    match startup {
        Startup::Normal => tracing::info!(
            "restart-state file {}: no session of this boot recorded ({})",
            path.display(),
            restart::read(bytes).map_or_else(|e| e.to_string(), |_| "another boot's".into())
        ),
        Startup::Resume(s) => tracing::warn!(
            "restart-state file {}: the previous process ran a session with {} (IPOC {}, RKorr {:?}, {} ms ago): resuming it if its next telegram continues the run",
            path.display(),
            s.peer,
            s.last_ipoc,
            s.correction,
            now.saturating_since(s.written_ns).as_ns() / 1_000_000
        ),
        Startup::FailStop(r) => tracing::warn!(
            "restart-state file {}: {} ({}): starting fail-stop (no telegram is answered until the controller has been silent for the restart gap; a robot program starting RSI later than that is answered)",
            path.display(),
            r.name(),
            r.describe()
        ),
    }
}
