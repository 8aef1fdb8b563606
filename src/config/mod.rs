//! The gateway's own configuration (`rsi_configs/gateway/*.toml`).
//!
//! Files are TOML, every table `deny_unknown_fields` so a typo is an error
//! naming the key and line instead of a silently ignored setting. Paths inside
//! a file are relative to that file. Precedence: defaults < file < `--set` <
//! dedicated CLI flags. Durations are strings (`"12ms"`).

pub mod check;
pub mod layers;
pub mod overrides;
pub mod render;
pub mod validate;

use std::net::{IpAddr, SocketAddr};
use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::{Deserialize, Serialize};
use thiserror::Error;

pub use check::{Finding, Findings, Refusals, Severity};
pub use layers::{Layers, Loaded, Provenance, Source};
pub use validate::{Ethernet, ServeInputs, Serving, Validated, validate, validate_serving};

/// `key: `, or nothing for the document itself (a missing top-level table).
fn key_prefix(key: &str) -> String {
    if key.is_empty() {
        String::new()
    } else {
        format!("{key}: ")
    }
}

/// Why a gateway config (or scenario) could not be used. Messages name the source
/// first (`file:line`, `--set`, the flag) and never repeat their cause: the OS error
/// of [`ConfigError::Read`] is its `source()`, printed once by `main`.
#[derive(Debug, Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read {path}")]
    Read {
        /// File path.
        path: String,
        /// OS error.
        source: std::io::Error,
    },
    /// Not TOML.
    #[error("{origin}:{line}:{column}: {message}")]
    Syntax {
        /// File path (or label of embedded text).
        origin: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// The parser's message.
        message: String,
    },
    /// A key (or table) written twice in one file.
    #[error("{origin}:{line}: {key}: duplicate key")]
    DuplicateKey {
        /// File path (or label of embedded text).
        origin: String,
        /// 1-based line of the second one.
        line: usize,
        /// Dotted key.
        key: String,
    },
    /// A malformed `--set`.
    #[error(transparent)]
    Override(#[from] overrides::OverrideError),
    /// A key the schema does not know, a wrong type or an unparsable value.
    #[error("{}: {}{message}", at.with_arg(), key_prefix(key))]
    Value {
        /// The layer that wrote the key.
        at: Source,
        /// Dotted key.
        key: String,
        /// What is wrong.
        message: String,
    },
    /// Values out of their valid range, or a start `serve` refuses.
    #[error("{0}")]
    Invalid(Refusals),
    /// The controller's Ethernet config (KUKA XML) is unusable.
    #[error(transparent)]
    Ethernet(#[from] crate::rsi::config::ConfigError),
}

/// How corrections are sent; must match the robot program (`#ABSOLUTE` /
/// `ST_SETPARAM(…, 1, 0)` vs `#RELATIVE`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum CorrectionMode {
    /// Total offset from the pose at RSI start (the default).
    #[default]
    Absolute,
    /// Increment per cycle; the controller accumulates.
    Relative,
}

/// `[rsi]`: the controller side.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RsiSection {
    /// Controller-side Ethernet config (KUKA XML) describing the telegrams.
    pub ethernet_config: Option<PathBuf>,
    /// Address to bind; default `IP_NUMBER:PORT` of the Ethernet config.
    pub listen: Option<SocketAddr>,
    /// Controller addresses allowed to talk to us; empty = the first sender
    /// starts the session (a force law then needs `latch_first = true`).
    pub allow: Vec<IpAddr>,
    /// Serve a force law with an empty `allow` list: the first sender of a
    /// valid telegram becomes the controller (`--latch-first`).
    pub latch_first: bool,
    /// Telegrams that confirm a session before another source is shut out,
    /// and that a takeover or an RSI restart needs before it is acted on (1..=10).
    pub confirmations: u32,
    /// A confirmed controller that has been silent this many cycles may be
    /// replaced by another source (after confirmation) (1..=100000; default
    /// 100, the restart gap).
    pub peer_timeout_cycles: u32,
    /// Whether the controller's IPOC clock is checked against ours (a burst
    /// of forged "next" telegrams cannot run the law ahead). Off only for a
    /// mock controller that runs faster than real time (`mock-krc --lockstep`).
    pub clock_check: bool,
    /// Silence, in cycles, after which an IPOC jump of the controller's own
    /// address may be an RSI restart (10..=100000; default 100).
    pub restart_gap_cycles: u32,
    /// Absolute or relative corrections.
    pub correction: CorrectionMode,
    /// Decimals written in replies.
    pub decimals: u8,
    /// Interpolation cycle of the controller.
    #[serde(with = "crate::units::duration::std_duration")]
    pub cycle: Duration,
    /// A reply slower than this counts as late (KR C2: about 10 ms of 12).
    #[serde(with = "crate::units::duration::std_duration")]
    pub late_after: Duration,
    /// RECEIVE element carrying the correction: `auto` finds `RKorr` (Cartesian) or
    /// `AK` / `AKorr` (axis) in the RECEIVE list; a name demands that element (its
    /// kind follows from its attributes, X..C or A1..A6).
    pub correction_element: String,
    /// Refuse to serve a force law when the controller's RECEIVE list has no `Stop`
    /// element (without one the gateway cannot stop RSI); false: warn at start.
    pub require_stop: bool,
    /// Best-effort real-time settings for the RSI thread.
    pub realtime: RealtimeSection,
    /// The restart-state record (a file on a tmpfs, memory-mapped): a
    /// restarted gateway resumes a running session from it, or answers
    /// nothing of it (fail-stop). Unset: `$RUNTIME_DIRECTORY/forcegate-<proto>-<port>.state`
    /// under systemd, else `/dev/shm/forcegate-<proto>-<port>.state`, for a
    /// fixed listen port (an ephemeral port cannot be restarted onto); `""`:
    /// no file — every start on a fixed port is then fail-stop.
    pub state_file: Option<PathBuf>,
    /// `[rsi.status]`: RECEIVE elements the gateway writes for the robot program
    /// every reply (in contact, force within tolerance, law active, stop code).
    pub status: StatusSection,
}

/// `[rsi.status]`: which RECEIVE field carries which status for KRL, named as
/// `control.setpoint_source` names a SEND field (`Fg.Contact`: attribute
/// `Contact` of element `Fg`; `FgCode`: a text element). Unset: not written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StatusSection {
    /// 1 while the law's contact detection says "in contact", else 0.
    pub in_contact: Option<String>,
    /// 1 while the law runs and the pressing force is within `tolerance` of the
    /// setpoint's target force (damping d·Ẋ_d, explicit P / I F_d), else 0
    /// (always 0 for laws without a target force: stiffness, impedance, none).
    pub in_tolerance: Option<String>,
    /// 1 while the force law is in charge of the correction (configured, switched
    /// on, tared, not stopped, not a script), else 0.
    pub law_active: Option<String>,
    /// The stop reason as a number: 0 none, 1 sensor stale, 2 force limit,
    /// 3 joint limit, 4 singularity, 5 kinematics, 6 model mismatch, 7 per-axis load limit.
    pub stop_code: Option<String>,
    /// Band of `in_tolerance`, N.
    pub tolerance: f64,
}

impl Default for StatusSection {
    fn default() -> Self {
        Self {
            in_contact: None,
            in_tolerance: None,
            law_active: None,
            stop_code: None,
            tolerance: 5.0,
        }
    }
}

impl StatusSection {
    /// The configured fields with their keys, in a fixed order.
    pub fn fields(&self) -> [(&'static str, Option<&str>); 4] {
        [
            ("rsi.status.in_contact", self.in_contact.as_deref()),
            ("rsi.status.in_tolerance", self.in_tolerance.as_deref()),
            ("rsi.status.law_active", self.law_active.as_deref()),
            ("rsi.status.stop_code", self.stop_code.as_deref()),
        ]
    }
}

impl Default for RsiSection {
    fn default() -> Self {
        Self {
            ethernet_config: None,
            listen: None,
            allow: Vec::new(),
            latch_first: false,
            confirmations: 3,
            peer_timeout_cycles: 100,
            clock_check: true,
            restart_gap_cycles: 100,
            correction: CorrectionMode::Absolute,
            decimals: 4,
            cycle: Duration::from_millis(12),
            late_after: Duration::from_millis(10),
            correction_element: "auto".into(),
            require_stop: false,
            realtime: RealtimeSection::default(),
            state_file: None,
            status: StatusSection::default(),
        }
    }
}

/// Best-effort real-time treatment of the cycle thread; refused requests warn once.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RealtimeSection {
    /// SCHED_FIFO priority (1–99); 0 leaves the normal scheduler.
    pub fifo_priority: u8,
    /// `mlockall` the process.
    pub lock_memory: bool,
    /// Pin the cycle thread to this CPU.
    pub cpu: Option<usize>,
}

impl Default for RealtimeSection {
    fn default() -> Self {
        Self {
            fifo_priority: 80,
            lock_memory: true,
            cpu: None,
        }
    }
}

/// One step of a scripted correction profile (tests, demo, commissioning).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ScriptStep {
    /// Time since the first telegram.
    #[serde(with = "crate::units::duration::std_duration")]
    pub at: Duration,
    /// Absolute correction X Y Z A B C (mm, deg) from then on.
    pub correction: [f64; 6],
}

/// `[record]`: MCAP recording (`record`: one file per RSI session).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecordSection {
    /// Directory for recordings; none = do not record.
    pub dir: Option<PathBuf>,
    /// A file reaching this size is closed and the session goes on in a new one (bytes).
    pub max_file_size: u64,
    /// A file spanning this long is closed and the session goes on in a new one.
    #[serde(with = "crate::units::duration::std_duration")]
    pub max_duration: Duration,
    /// The oldest `forcegate-*.mcap` files in `dir` are deleted above this total
    /// (bytes, default 10 GiB; 0 = keep all). Other files are never touched.
    pub max_total_size: u64,
    /// `serve` (and `check-config`) refuse to start when the filesystem holding
    /// `dir` has less free space than this (bytes; 0 = no check). Checked once
    /// at start: a disk that fills later stops the recording, not the gateway.
    pub min_free_space: u64,
    /// Every sensor sample (`"all"`), or the newest one per answered telegram (`"per_cycle"`).
    pub wrench: WrenchRecording,
}

impl Default for RecordSection {
    fn default() -> Self {
        Self {
            dir: None,
            max_file_size: 512 << 20,
            max_duration: Duration::from_secs(3600),
            max_total_size: 10 << 30,
            min_free_space: 0,
            wrench: WrenchRecording::All,
        }
    }
}

/// `record.wrench`: which sensor samples go to `/ft/wrench`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WrenchRecording {
    /// Every decoded RDT record (1–7 kHz).
    #[default]
    All,
    /// The newest sample per answered telegram.
    PerCycle,
}

/// `[metrics]`: the `/metrics` and `/health` HTTP endpoint (`gateway::control_plane::http`).
#[derive(Debug, Clone, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct MetricsSection {
    /// Address to serve on, e.g. `"127.0.0.1:9464"`; absent = no endpoint. Any
    /// address written here (or given as `--metrics`) is served as written: a
    /// non-loopback one is the operator's explicit choice to expose it.
    pub listen: Option<SocketAddr>,
}

/// `[live]`: the live view (`serve --live`), a Foxglove WebSocket server of the
/// recording's topics (`record::live`). Off unless `listen` is set.
#[derive(Debug, Clone, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct LiveSection {
    /// Address to serve on, e.g. `"127.0.0.1:8765"` (`--live` overrides); absent =
    /// no live view. A non-loopback address is refused unless `allow_remote`.
    pub listen: Option<SocketAddr>,
    /// Serve `listen` although it is not a loopback address: anyone who reaches
    /// the port sees the live data (read-only, no authentication).
    pub allow_remote: bool,
}

pub use crate::ft::health::SensorModel;

/// `[sensor]`: the force/torque sensor and the wrench processing.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorSection {
    /// RDT address of the sensor (`--sensor` overrides); none = no sensor.
    pub address: Option<SocketAddr>,
    /// A virtual environment file (`--virtual-environment FILE`; `[environment]` as in
    /// a scenario): no sensor, the wrench is computed every cycle from the telegram's
    /// `RIst` (`sim::virtual_env`). Excludes `address`. Relative to this file.
    pub virtual_environment: Option<PathBuf>,
    /// Status-word bit map.
    pub model: SensorModel,
    /// Counts per N (the sensor's calibration; `cfgcpf` on its web page).
    pub counts_per_force: f64,
    /// Counts per N·m (`cfgcpt`).
    pub counts_per_torque: f64,
    /// A sample older than this is not used for control.
    #[serde(with = "crate::units::duration::std_duration")]
    pub stale_after: Duration,
    /// Send the device's set-bias command (0x0042) before streaming.
    pub hardware_bias: bool,
    /// How long `serve` waits at start for a force law's sensor to stream before it
    /// gives up (exit 2, never READY); it logs a line every 10 s while it waits. Long
    /// by default, so a sensor (or the emulator) started by hand after `serve` is met.
    #[serde(with = "crate::units::duration::std_duration")]
    pub startup_wait: Duration,
    /// How long a force law may hold its correction on unusable force (stale,
    /// status error, non-finite, or no data for the start-up tare) before the
    /// gateway stops RSI (RECEIVE `Stop` = 1, reason in `EStr`).
    #[serde(with = "crate::units::duration::std_duration")]
    pub max_hold: Duration,
    /// Frames, tool load, tare, filter, deadband.
    pub processing: crate::ft::processing::ProcessingConfig,
}

impl Default for SensorSection {
    fn default() -> Self {
        Self {
            address: None,
            virtual_environment: None,
            model: SensorModel::NetFt,
            counts_per_force: 1_000_000.0,
            counts_per_torque: 1_000_000.0,
            stale_after: Duration::from_millis(20),
            hardware_bias: false,
            startup_wait: Duration::from_secs(300),
            max_hold: Duration::from_millis(500),
            processing: crate::ft::processing::ProcessingConfig::default(),
        }
    }
}

/// The whole gateway config.
#[derive(Debug, Clone, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct GatewayConfig {
    /// Controller side.
    pub rsi: RsiSection,
    /// Force/torque sensor.
    pub sensor: SensorSection,
    /// The force-control law.
    pub control: crate::control::ControlConfig,
    /// The arm (kinematics): maps the law's Cartesian correction to axis
    /// corrections when the controller's RECEIVE list declares `AK`.
    pub robot: crate::kin::RobotConfig,
    /// The cell the law is expected to meet (`forcegate analyze`): environment
    /// stiffness, robot lag and dead time; defaults are the paper's cell.
    pub cell: crate::analysis::CellModel,
    /// Scripted correction profile; when non-empty it replaces the control law.
    pub script: Vec<ScriptStep>,
    /// Recording.
    pub record: RecordSection,
    /// Metrics and health endpoint.
    pub metrics: MetricsSection,
    /// The live view (Foxglove WebSocket).
    pub live: LiveSection,
    /// What `serve` does with the pre-flight verdict.
    pub preflight: PreflightSection,
}

/// `[preflight]`: `serve` runs the same stability analysis as `analyze` on
/// `[cell]` before it binds, and refuses an unstable law.
#[derive(Debug, Clone, Serialize, Deserialize, Default, PartialEq, Eq)]
#[serde(deny_unknown_fields, default)]
pub struct PreflightSection {
    /// Serve a law the pre-flight calls unstable (`--allow-unstable`): it is
    /// warned about, and the metric and the session report say so.
    pub allow_unstable: bool,
}

impl GatewayConfig {
    /// Loads a file, applies `--set` overrides and validates for offline use;
    /// relative paths in the file resolve against its directory.
    pub fn load(path: &Path, sets: &[String]) -> Result<Self, ConfigError> {
        Ok(validate(Self::layered(Layers::file(path)?.set(sets)?)?)?.config)
    }

    /// Parses config text (`origin` names it in errors, `base` resolves its paths),
    /// applies `--set` overrides and validates for offline use.
    pub fn parse(
        text: &str,
        origin: &str,
        base: &Path,
        sets: &[String],
    ) -> Result<Self, ConfigError> {
        Ok(validate(Self::layered(Layers::text(text, origin, base)?.set(sets)?)?)?.config)
    }

    /// Deserialises merged layers into a gateway config (file-relative paths
    /// resolved), not yet validated: pass it to [`validate()`] or [`validate_serving`].
    pub fn layered(layers: Layers) -> Result<Loaded<Self>, ConfigError> {
        let mut loaded = layers.load::<Self>()?;
        validate::resolve_paths(&mut loaded);
        Ok(loaded)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sensor_wait_is_long_enough_to_start_a_sensor_by_hand() {
        // Issue 20: 5 s was not enough to type the emulator's command line.
        assert!(SensorSection::default().startup_wait >= Duration::from_secs(60));
    }

    #[test]
    fn defaults_and_overrides() {
        let cfg = GatewayConfig::parse(
            "[rsi]\ndecimals = 6\n",
            "t.toml",
            Path::new("/x"),
            &["rsi.cycle=\"4ms\"".into()],
        )
        .unwrap();
        assert_eq!(cfg.rsi.decimals, 6);
        assert_eq!(cfg.rsi.cycle, Duration::from_millis(4));
        assert_eq!(cfg.rsi.correction, CorrectionMode::Absolute);
    }

    #[test]
    fn unknown_key_names_key_and_line() {
        let err = GatewayConfig::parse("[rsi]\n\ndecimal = 6\n", "cell.toml", Path::new("."), &[])
            .unwrap_err()
            .to_string();
        assert!(err.contains("cell.toml"), "{err}");
        assert!(err.contains("decimal"), "{err}");
        assert!(err.contains('3'), "line number missing: {err}");
    }

    #[test]
    fn relative_paths_resolve_against_file() {
        let cfg = GatewayConfig::parse(
            "[rsi]\nethernet_config = \"../krc2/a.xml\"\n",
            "g.toml",
            Path::new("/etc/fg/gateway"),
            &[],
        )
        .unwrap();
        assert_eq!(
            cfg.rsi.ethernet_config.unwrap(),
            Path::new("/etc/fg/gateway/../krc2/a.xml")
        );
    }

    #[test]
    fn invalid_values_are_named() {
        let err = GatewayConfig::parse("[rsi]\ndecimals = 12\n", "g.toml", Path::new("."), &[])
            .unwrap_err()
            .to_string();
        assert!(err.contains("rsi.decimals"), "{err}");
    }
}
