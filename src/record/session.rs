//! The recording logic shared by the recorder thread and the lockstep
//! recorder: which file is open, when a new one starts (new RSI session,
//! rotation, a long silence), what goes into it, and what happens when the
//! disk fails (recording stops, counted; the caller goes on).

use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use serde::Serialize;

use super::file::{self, McapFile};
use super::live::LiveFeed;
use super::message::{self, Dropped, MessageBuilder};
use super::schema::{SCHEMA_VERSION, TOPICS};
use super::{FLUSH_PERIOD, RecordError};
use crate::config::{GatewayConfig, WrenchRecording};
use crate::control::ControlConfig;
use crate::cycle::event::GatewayEvent;
use crate::cycle::record::CycleRecord;
use crate::ft::SampleRecord;
use crate::record::control_log::ControlLog;
use crate::time::{Mono, Nanos, UnixNs};

/// Index of each topic in [`TOPICS`].
const STATE: usize = 0;
const CORRECTION: usize = 1;
const WRENCH: usize = 2;
const CONTROL: usize = 3;
const TIMING: usize = 4;
const LOG: usize = 5;

/// Without a telegram for this long the session's file is closed (with its
/// summary); the next telegram opens a new one.
pub const IDLE_CLOSE: Duration = Duration::from_secs(5);

/// Sensor samples and events kept while no file is open (before a
/// session's first telegram), to write those that belong to it.
const PENDING_SAMPLES: usize = 8192;
const PENDING_EVENTS: usize = 256;

/// Where recordings go.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Target {
    /// `serve`: one file per RSI session in this directory, rotated, with retention.
    Dir(PathBuf),
    /// `demo`/`sim`/`experiment --record FILE`: everything into one file.
    File(PathBuf),
    /// No file: the messages go to the live view only (`--live` without a recording).
    LiveOnly,
}

/// What and where to record.
#[derive(Debug, Clone)]
pub struct RecorderConfig {
    /// Directory or single file.
    pub target: Target,
    /// Rotation size, bytes (directory target).
    pub max_file_size: u64,
    /// Rotation duration (directory target).
    pub max_duration: Duration,
    /// Retention cap over the directory's forcegate files, bytes (0: none).
    pub max_total_size: u64,
    /// Every sensor sample, or one per cycle.
    pub wrench: WrenchRecording,
    /// The law (names, gains, target force, contact direction).
    pub control: ControlConfig,
    /// The controller's interpolation cycle (robot time from the IPOC).
    pub cycle: Duration,
    /// A file target may replace an existing file (`--force`); without it an
    /// existing file is refused before the run.
    pub overwrite: bool,
}

impl RecorderConfig {
    /// `serve`'s recorder from `[record]`; `None` when `record.dir` is unset.
    pub fn from_gateway(cfg: &GatewayConfig) -> Option<Self> {
        let dir = cfg.record.dir.clone()?;
        Some(Self::new(Target::Dir(dir), cfg))
    }

    /// A recorder writing everything into `path` (`--record FILE`).
    pub fn to_file(path: PathBuf, cfg: &GatewayConfig) -> Self {
        Self::new(Target::File(path), cfg)
    }

    /// A single-file recorder for a simulated run of `control` at `cycle`
    /// (`experiment --record FILE`).
    pub fn for_simulation(path: PathBuf, control: &ControlConfig, cycle: Duration) -> Self {
        let defaults = crate::config::RecordSection::default();
        Self {
            target: Target::File(path),
            max_file_size: defaults.max_file_size,
            max_duration: defaults.max_duration,
            max_total_size: 0,
            wrench: WrenchRecording::All,
            control: control.clone(),
            cycle,
            overwrite: false,
        }
    }

    /// The messages of `cfg`'s runs without a file: the live view alone.
    pub fn live_view(cfg: &GatewayConfig) -> Self {
        Self::new(Target::LiveOnly, cfg)
    }

    fn new(target: Target, cfg: &GatewayConfig) -> Self {
        Self {
            target,
            max_file_size: cfg.record.max_file_size,
            max_duration: cfg.record.max_duration,
            max_total_size: cfg.record.max_total_size,
            wrench: cfg.record.wrench,
            control: cfg.control.clone(),
            cycle: cfg.rsi.cycle,
            overwrite: false,
        }
    }

    /// The same messages without a file: for the live view alone.
    pub fn live_only(mut self) -> Self {
        self.target = Target::LiveOnly;
        self
    }

    /// Lets a file target replace an existing file (`--force`).
    pub fn overwriting(mut self, overwrite: bool) -> Self {
        self.overwrite = overwrite;
        self
    }
}

/// What a recording says about where it came from (MCAP metadata records,
/// repeated in every file).
#[derive(Debug, Clone, Default)]
pub struct Metadata {
    /// `serve`, `demo`, `sim` or `experiment`.
    pub source: String,
    /// The effective gateway config as TOML.
    pub config_toml: String,
    /// The controller's Ethernet config (KUKA XML), as loaded.
    pub ethernet_xml: String,
    /// The pre-flight verdict (`forcegate analyze`), if one was made.
    pub preflight: Option<String>,
    /// Host name.
    pub host: String,
    /// forcegate's version.
    pub version: String,
    /// The scenario, for simulated runs.
    pub scenario: Option<String>,
    /// When the process started recording, Unix ns.
    pub started_unix_ns: UnixNs,
    /// Where the wrench came from: `"ati"`, `"virtual"` or `"none"`.
    pub sensor: String,
    /// The virtual environment (`serve --virtual-environment`): its file, its
    /// text and a one-line description; recorded as the `virtual_environment`
    /// metadata record.
    pub virtual_environment: Option<VirtualEnvironmentInfo>,
}

/// The `virtual_environment` metadata record of a recording.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct VirtualEnvironmentInfo {
    /// The file as configured.
    pub file: String,
    /// Its TOML text as read at start.
    pub toml: String,
    /// What it models, in one line.
    pub description: String,
}

impl Metadata {
    /// Metadata of a run of `source` with `config` and the controller's XML.
    pub fn new(source: &str, config: &GatewayConfig, ethernet_xml: &str) -> Self {
        Self {
            source: source.to_string(),
            config_toml: toml::to_string(config).unwrap_or_default(),
            ethernet_xml: ethernet_xml.to_string(),
            preflight: None,
            host: host_name(),
            version: env!("CARGO_PKG_VERSION").to_string(),
            scenario: None,
            started_unix_ns: crate::platform::clock::unix_now(),
            sensor: if config.sensor.virtual_environment.is_some() {
                "virtual"
            } else if config.sensor.address.is_some() {
                "ati"
            } else {
                "none"
            }
            .to_string(),
            virtual_environment: None,
        }
    }

    /// With the virtual environment the wrench was computed from.
    pub fn with_virtual_environment(mut self, v: VirtualEnvironmentInfo) -> Self {
        self.virtual_environment = Some(v);
        self
    }

    /// With the pre-flight verdict.
    pub fn with_preflight(mut self, verdict: impl Into<String>) -> Self {
        self.preflight = Some(verdict.into());
        self
    }
}

fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_else(|| "unknown".into())
}

/// What the recorder did, for metrics and the session report.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct RecorderStats {
    /// Files written (finished or still open), oldest first.
    pub files: Vec<PathBuf>,
    /// The file being written.
    pub current_file: Option<PathBuf>,
    /// Files deleted by retention.
    pub files_deleted: u64,
    /// Bytes written into all files.
    pub bytes: u64,
    /// Messages written per topic.
    pub messages: BTreeMap<String, u64>,
    /// Cycle records recorded (one per answered telegram).
    pub cycles: u64,
    /// Sensor samples recorded.
    pub samples: u64,
    /// Sensor samples received before their session's first telegram (not recorded by design).
    pub samples_before_session: u64,
    /// Sensor samples left out by `record.wrench = "per_cycle"`.
    pub samples_decimated: u64,
    /// Events recorded.
    pub events: u64,
    /// Control-plane warnings and errors recorded (`/gateway/log`).
    pub control_logs: u64,
    /// Control-plane warnings and errors lost (the tap's queue was full or
    /// they came before the first session's file and did not fit).
    pub control_logs_dropped: u64,
    /// Records the rings had no room for.
    pub dropped: Dropped,
    /// Records received after recording failed (not written).
    pub discarded: u64,
    /// Write failures (recording stops at the first).
    pub errors: u64,
    /// Why recording stopped, if it failed.
    pub failed: Option<String>,
}

/// Counters the recorder thread updates and any thread may read.
#[derive(Debug, Default)]
pub(crate) struct Shared {
    pub cycle_dropped: Arc<AtomicU64>,
    pub event_dropped: Arc<AtomicU64>,
    pub sample_dropped: AtomicU64,
    stats: Mutex<RecorderStats>,
}

impl Shared {
    pub fn new(cycle_dropped: Arc<AtomicU64>, event_dropped: Arc<AtomicU64>) -> Self {
        Self {
            cycle_dropped,
            event_dropped,
            ..Self::default()
        }
    }

    pub fn dropped(&self) -> Dropped {
        Dropped {
            cycles: self.cycle_dropped.load(Relaxed),
            samples: self.sample_dropped.load(Relaxed),
            events: self.event_dropped.load(Relaxed),
        }
    }

    pub fn snapshot(&self) -> RecorderStats {
        let mut s = match self.stats.lock() {
            Ok(g) => g.clone(),
            Err(p) => p.into_inner().clone(),
        };
        s.dropped = self.dropped();
        s
    }

    fn update(&self, f: impl FnOnce(&mut RecorderStats)) {
        match self.stats.lock() {
            Ok(mut g) => f(&mut g),
            Err(p) => f(&mut p.into_inner()),
        }
    }
}

/// The recording state machine.
pub(crate) struct Sessions {
    cfg: RecorderConfig,
    meta: Metadata,
    /// Unix ns = monotonic ns + offset.
    offset_ns: i128,
    builder: MessageBuilder,
    file: Option<McapFile>,
    /// Session of the open file.
    session: Option<u64>,
    /// publish_time = base + cycle_index × cycle.
    publish_base_ns: UnixNs,
    part: u32,
    last_cycle_ns: Option<Mono>,
    last_flush_ns: Option<Mono>,
    pending_samples: VecDeque<SampleRecord>,
    pending_events: VecDeque<GatewayEvent>,
    pending_logs: VecDeque<ControlLog>,
    latest_sample: Option<SampleRecord>,
    first_error: Option<RecordError>,
    noted: Dropped,
    last_note_ns: Mono,
    shared: Arc<Shared>,
    /// Bytes of the files already finished.
    closed_bytes: u64,
    buf: Vec<u8>,
    /// The live view's channels: every message built here goes to them too,
    /// as the same JSON bytes the file gets.
    live: Option<LiveFeed>,
    /// Writing what was kept before the file opened: the live view saw it then.
    replaying: bool,
}

impl Sessions {
    /// A recorder whose `log_time` is `monotonic + offset_ns`.
    pub fn new(cfg: RecorderConfig, meta: Metadata, offset_ns: i128, shared: Arc<Shared>) -> Self {
        Self {
            builder: MessageBuilder::new(&cfg.control),
            cfg,
            meta,
            offset_ns,
            file: None,
            session: None,
            publish_base_ns: UnixNs::EPOCH,
            part: 0,
            last_cycle_ns: None,
            last_flush_ns: None,
            pending_samples: VecDeque::with_capacity(PENDING_SAMPLES),
            pending_events: VecDeque::with_capacity(PENDING_EVENTS),
            pending_logs: VecDeque::new(),
            latest_sample: None,
            first_error: None,
            noted: Dropped::default(),
            last_note_ns: Mono::ZERO,
            shared,
            closed_bytes: 0,
            buf: Vec::with_capacity(2048),
            live: None,
            replaying: false,
        }
    }

    /// Every message also goes to `live` (the same bytes, the same log time).
    pub(crate) fn with_live(mut self, live: Option<LiveFeed>) -> Self {
        self.live = live;
        self
    }

    /// Records kept for a file not open yet (not for the live view alone).
    fn keeps_pending(&self) -> bool {
        !matches!(self.cfg.target, Target::LiveOnly) && !self.failed()
    }

    fn unix(&self, mono: Mono) -> UnixNs {
        UnixNs::from_ns(
            u64::try_from((i128::from(mono.as_ns()) + self.offset_ns).max(0)).unwrap_or(u64::MAX),
        )
    }

    fn failed(&self) -> bool {
        self.first_error.is_some()
    }

    fn cycle_ns(&self) -> Nanos {
        Nanos::from_duration(self.cfg.cycle)
    }

    /// One answered telegram.
    pub(crate) fn on_cycle(&mut self, r: &CycleRecord) {
        if self.failed() {
            self.shared.update(|s| s.discarded += 1);
            if self.live.is_none() {
                return;
            }
        }
        let log = self.unix(r.rx_ns);
        let new_session = self.session != Some(r.session);
        match &self.cfg.target {
            _ if self.failed() => {}
            Target::LiveOnly => {}
            Target::Dir(_) => {
                if self.file.is_none() || new_session {
                    self.part = 1;
                    self.open(r, log);
                } else if self.rotation_due(log) {
                    self.part += 1;
                    self.open(r, log);
                }
            }
            Target::File(_) => {
                if self.file.is_none() {
                    self.part = 1;
                    self.open(r, log);
                } else if new_session {
                    self.start_session(r, log);
                }
            }
        }
        if self.session != Some(r.session) {
            // No file opened it (live view alone, or recording failed).
            self.start_session(r, log);
        }
        if self.file.is_none() && self.live.is_none() {
            return;
        }
        if let Some(s) = self.latest_sample.take() {
            self.write_sample(&s);
        }
        let publish = self
            .publish_base_ns
            .saturating_add(self.cycle_ns().saturating_mul(r.state.cycle_index));
        let dropped = self.shared.dropped();
        let (state, correction, control, timing) = self.builder.cycle(r, log, dropped);
        self.write_json(STATE, log, publish, &state);
        self.write_json(CORRECTION, log, publish, &correction);
        self.write_json(CONTROL, log, publish, &control);
        self.write_json(TIMING, log, publish, &timing);
        self.last_cycle_ns = Some(r.rx_ns);
        if self.file.is_some() {
            self.shared.update(|s| s.cycles += 1);
        }
    }

    /// One sensor sample.
    pub(crate) fn on_sample(&mut self, s: &SampleRecord) {
        if self.failed() {
            self.shared.update(|st| st.discarded += 1);
        }
        if self.file.is_none() {
            if self.keeps_pending() {
                if self.pending_samples.len() >= PENDING_SAMPLES {
                    self.pending_samples.pop_front();
                    self.shared.update(|st| st.samples_before_session += 1);
                }
                self.pending_samples.push_back(*s);
            }
            if self.live.is_none() {
                return;
            }
        }
        match self.cfg.wrench {
            WrenchRecording::All => self.write_sample(s),
            WrenchRecording::PerCycle => {
                if self.latest_sample.replace(*s).is_some() && self.file.is_some() {
                    self.shared.update(|st| st.samples_decimated += 1);
                }
            }
        }
    }

    /// One gateway event.
    pub(crate) fn on_event(&mut self, e: &GatewayEvent) {
        if self.failed() {
            self.shared.update(|st| st.discarded += 1);
        }
        if self.file.is_none() {
            if self.keeps_pending() {
                if self.pending_events.len() >= PENDING_EVENTS {
                    self.pending_events.pop_front();
                }
                self.pending_events.push_back(*e);
            }
            if self.live.is_none() {
                return;
            }
        }
        self.write_event(e);
    }

    /// A control-plane warning or error (from the logging tap); kept until
    /// the first session's file opens.
    pub(crate) fn on_control_log(&mut self, l: ControlLog) {
        if self.failed() {
            self.shared.update(|st| st.discarded += 1);
        }
        if self.file.is_none() {
            if self.live.is_some() {
                self.write_control_log(&l);
            }
            if self.keeps_pending() {
                if self.pending_logs.len() >= PENDING_EVENTS {
                    self.pending_logs.pop_front();
                    self.shared.update(|st| st.control_logs_dropped += 1);
                }
                self.pending_logs.push_back(l);
            }
            return;
        }
        self.write_control_log(&l);
    }

    /// Counts control-plane log lines the tap could not keep.
    pub(crate) fn note_control_logs_dropped(&mut self, dropped: u64) {
        if dropped > 0 {
            self.shared.update(|st| st.control_logs_dropped += dropped);
        }
    }

    /// Housekeeping at monotonic `now`: flush the open chunk when due,
    /// close a file whose session went silent, note new ring drops.
    pub fn tick(&mut self, now: Mono) {
        if self.failed() || self.file.is_none() {
            return;
        }
        let dropped = self.shared.dropped();
        if dropped != self.noted
            && now.saturating_since(self.last_note_ns) >= Nanos::from_millis(1_000)
        {
            let text = format!(
                "recorder: rings full, dropped so far: {} cycle records, {} sensor samples, {} events",
                dropped.cycles, dropped.samples, dropped.events
            );
            self.noted = dropped;
            self.last_note_ns = now;
            let log = self.unix(now);
            self.write_json(LOG, log, log, &message::recorder_log(3, text, log));
        }
        let idle = matches!(self.cfg.target, Target::Dir(_))
            && self
                .last_cycle_ns
                .is_some_and(|t| now.saturating_since(t) >= Nanos::from_duration(IDLE_CLOSE));
        if idle {
            self.close();
            self.session = None;
            return;
        }
        let period = Nanos::from_duration(FLUSH_PERIOD);
        match self.last_flush_ns {
            Some(t) if now.saturating_since(t) < period => {}
            _ => {
                self.last_flush_ns = Some(now);
                if let Some(f) = self.file.as_mut() {
                    let r = f.flush();
                    self.check(r);
                }
                self.publish_bytes();
            }
        }
    }

    /// Closes the open file (with its summary); the state the caller reads after.
    pub fn finish(&mut self) -> RecorderStats {
        self.close();
        self.shared.snapshot()
    }

    /// The first write error, once (the lockstep recorder returns it).
    pub(crate) fn take_error(&mut self) -> Option<RecordError> {
        self.first_error.take()
    }

    fn rotation_due(&self, log: UnixNs) -> bool {
        let Some(f) = &self.file else { return false };
        let max = Nanos::from_duration(self.cfg.max_duration);
        f.bytes() >= self.cfg.max_file_size || log.saturating_since(f.start_ns) >= max
    }

    fn start_session(&mut self, r: &CycleRecord, log: UnixNs) {
        self.session = Some(r.session);
        self.publish_base_ns =
            log.saturating_sub(self.cycle_ns().saturating_mul(r.state.cycle_index));
    }

    fn metadata(&self, session: u64, start: UnixNs) -> BTreeMap<String, BTreeMap<String, String>> {
        let m = &self.meta;
        let mut info = BTreeMap::from([
            ("version".to_string(), m.version.clone()),
            ("schema_version".into(), SCHEMA_VERSION.to_string()),
            ("source".into(), m.source.clone()),
            ("host".into(), m.host.clone()),
            ("law".into(), self.cfg.control.law.name().into()),
            ("started".into(), file::rfc3339(m.started_unix_ns)),
            ("run_id".into(), m.started_unix_ns.as_ns().to_string()),
            ("file_start".into(), file::rfc3339(start)),
            ("session".into(), session.to_string()),
            ("part".into(), self.part.to_string()),
            ("cycle_ns".into(), self.cycle_ns().as_ns().to_string()),
            (
                "wrench".into(),
                match self.cfg.wrench {
                    WrenchRecording::All => "all",
                    WrenchRecording::PerCycle => "per_cycle",
                }
                .into(),
            ),
        ]);
        if let Some(s) = &m.scenario {
            info.insert("scenario".into(), s.clone());
        }
        if !m.sensor.is_empty() {
            info.insert("sensor".into(), m.sensor.clone());
        }
        let mut out = BTreeMap::from([("forcegate".to_string(), info)]);
        if !m.config_toml.is_empty() {
            out.insert(
                "config".into(),
                BTreeMap::from([("toml".to_string(), m.config_toml.clone())]),
            );
        }
        if !m.ethernet_xml.is_empty() {
            out.insert(
                "controller".into(),
                BTreeMap::from([("ethernet_xml".to_string(), m.ethernet_xml.clone())]),
            );
        }
        if let Some(v) = &m.virtual_environment {
            out.insert(
                "virtual_environment".into(),
                BTreeMap::from([
                    ("file".to_string(), v.file.clone()),
                    ("toml".to_string(), v.toml.clone()),
                    ("description".to_string(), v.description.clone()),
                ]),
            );
        }
        if let Some(v) = &m.preflight {
            out.insert(
                "preflight".into(),
                BTreeMap::from([("verdict".to_string(), v.clone())]),
            );
        }
        out
    }

    fn open(&mut self, r: &CycleRecord, log: UnixNs) {
        let rotated = self.file.is_some() && self.session == Some(r.session);
        self.close();
        if self.failed() {
            return;
        }
        let path = match &self.cfg.target {
            Target::Dir(dir) => file::session_path(dir, log, self.cfg.control.law.name()),
            Target::File(p) => p.clone(),
            Target::LiveOnly => return,
        };
        let meta = self.metadata(r.session, log);
        match McapFile::create(&path, log, &meta) {
            Ok(f) => self.file = Some(f),
            Err(e) => {
                self.fail(e);
                return;
            }
        }
        self.start_session(r, log);
        self.last_flush_ns = Some(r.rx_ns);
        self.shared.update(|s| {
            s.files.push(path.clone());
            s.current_file = Some(path.clone());
        });
        tracing::info!(
            "recording session {} to {}{}",
            r.session,
            path.display(),
            if rotated { " (continued)" } else { "" }
        );
        if rotated {
            let text = format!(
                "recorder: session {} continues in this file (part {})",
                r.session, self.part
            );
            self.write_json(LOG, log, log, &message::recorder_log(2, text, log));
        }
        // The live view saw these when they came.
        self.replaying = true;
        let events: Vec<GatewayEvent> = self.pending_events.drain(..).collect();
        for e in &events {
            self.write_event(e);
        }
        let logs: Vec<ControlLog> = self.pending_logs.drain(..).collect();
        for l in &logs {
            self.write_control_log(l);
        }
        let samples: Vec<SampleRecord> = self.pending_samples.drain(..).collect();
        let mut before = 0;
        for s in &samples {
            if s.t_ns >= r.rx_ns {
                self.on_sample(s);
            } else {
                before += 1;
            }
        }
        self.replaying = false;
        self.shared.update(|st| st.samples_before_session += before);
        self.retain(Some(&path));
    }

    fn retain(&mut self, keep: Option<&Path>) {
        let Target::Dir(dir) = &self.cfg.target else {
            return;
        };
        match file::enforce_retention(dir, self.cfg.max_total_size, keep) {
            Ok(deleted) => {
                for p in &deleted {
                    tracing::info!("retention: deleted the old recording {}", p.display());
                }
                let n = deleted.len() as u64;
                self.shared.update(|s| s.files_deleted += n);
            }
            Err(e) => tracing::warn!("recorder: {}", crate::error_chain(&e)),
        }
    }

    fn close(&mut self) {
        let Some(mut f) = self.file.take() else {
            return;
        };
        let mut summary = BTreeMap::new();
        for (t, n) in TOPICS.iter().zip(f.counts) {
            summary.insert(format!("messages{}", t.topic), n.to_string());
        }
        let d = self.shared.dropped();
        summary.insert("dropped_cycles".into(), d.cycles.to_string());
        summary.insert("dropped_samples".into(), d.samples.to_string());
        summary.insert("dropped_events".into(), d.events.to_string());
        let result = f.metadata("recorder", summary).and_then(|()| f.finish());
        match result {
            Ok(len) => {
                self.closed_bytes += len;
                let total = self.closed_bytes;
                self.shared.update(|s| {
                    s.current_file = None;
                    s.bytes = total;
                });
            }
            Err(e) => self.fail(e),
        }
        self.latest_sample = None;
    }

    fn publish_bytes(&self) {
        let total = self.closed_bytes + self.file.as_ref().map_or(0, McapFile::bytes);
        self.shared.update(|s| s.bytes = total);
    }

    fn check(&mut self, r: Result<(), RecordError>) {
        if let Err(e) = r {
            self.fail(e);
        }
    }

    fn fail(&mut self, e: RecordError) {
        let text = crate::error_chain(&e);
        tracing::error!("recording stopped (the gateway goes on): {text}");
        if let Some(f) = self.file.take() {
            f.abandon();
        }
        self.shared.update(|s| {
            s.errors += 1;
            s.failed = Some(text);
            s.current_file = None;
        });
        if self.first_error.is_none() {
            self.first_error = Some(e);
        }
    }

    fn write_sample(&mut self, s: &SampleRecord) {
        let log = self.unix(s.t_ns);
        let msg = message::wrench(s, log);
        self.write_json(WRENCH, log, log, &msg);
        if self.file.is_some() {
            self.shared.update(|st| st.samples += 1);
        }
    }

    fn write_event(&mut self, e: &GatewayEvent) {
        let log = self.unix(e.at_ns);
        let msg = message::event_log(e, log);
        self.write_json(LOG, log, log, &msg);
        if self.file.is_some() {
            self.shared.update(|st| st.events += 1);
        }
    }

    fn write_control_log(&mut self, l: &ControlLog) {
        let msg = message::control_log(l);
        let log = l.unix_ns;
        self.write_json(LOG, log, log, &msg);
        if self.file.is_some() {
            self.shared.update(|st| st.control_logs += 1);
        }
    }

    /// One message, serialised once: into the open file and to the live view.
    fn write_json(&mut self, topic: usize, log: UnixNs, publish: UnixNs, value: &impl Serialize) {
        let live = self.live.as_ref().filter(|_| !self.replaying);
        let to_file = !self.failed() && self.file.is_some();
        if !to_file && live.is_none() {
            return;
        }
        self.buf.clear();
        if serde_json::to_writer(&mut self.buf, value).is_err() {
            return;
        }
        if let Some(live) = live {
            live.publish(topic, log, &self.buf);
        }
        if !to_file {
            return;
        }
        let Some(f) = self.file.as_mut() else { return };
        let r = f.write(topic, log, publish, &self.buf);
        if r.is_ok() {
            let name = TOPICS.get(topic).map_or("", |t| t.topic);
            self.shared
                .update(|s| *s.messages.entry(name.to_string()).or_default() += 1);
        }
        self.check(r);
    }
}
