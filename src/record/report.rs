//! `forcegate report`: recordings back into runs, with the experiments'
//! metrics (`analysis::metrics`) and the run's health.
//!
//! A run is one RSI session of one gateway process (`run_id` and `session`
//! of the file metadata and the messages), possibly spread over several
//! files by rotation. Its force trace is the pressing force F the law used
//! (`/control/state.force`) over robot time; segments follow the recorded
//! setpoint. Health is counted from the messages themselves, so a file cut
//! short by a crash reports what it holds.

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::Serialize;

use super::file::rfc3339;
use super::message::{
    ControlState, Dropped, Identification, Log, RsiCorrection, RsiState, Timing, WrenchStamped,
};
pub use super::reader::Cut;
use super::reader::{self, FileHealth, FileInfo, Message, ReadError, Visitor};
use super::schema::{
    CONTROL_STATE, FT_WRENCH, GATEWAY_LOG, GATEWAY_TIMING, RSI_CORRECTION, RSI_STATE,
};
use crate::analysis::metrics::{self, ExperimentMetrics, MetricsConfig, Trace};
use crate::cycle::turnaround::Turnaround;

/// One cycle as the plots and metrics need it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ControlRow {
    /// Unix ns.
    pub log_time: u64,
    /// Robot time, s.
    pub t: f64,
    /// Pressing force F, N (NaN when not recorded).
    pub force: f64,
    /// Setpoint in the law's unit.
    pub setpoint: f64,
    /// The law's target force, N (NaN where it has none).
    pub target_force: f64,
    /// Position along n from the session's first pose, mm (NaN without RIst).
    pub position: f64,
    /// Total correction along n, mm.
    pub correction: f64,
    /// In contact.
    pub contact: bool,
    /// The tool's measured position (RIst X Y Z), mm (NaN without RIst).
    pub tool: [f64; 3],
}

/// A safety stop as the recording shows it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SafetyStop {
    /// Robot time, s.
    pub t_s: f64,
    /// Wall-clock time (UTC).
    pub time: String,
    /// IPOC of the first reply carrying it.
    pub ipoc: u64,
    /// `sensor_stale` or `force_limit`.
    pub reason: String,
}

/// Turnaround statistics, µs: the same summary (and histogram) as the gateway's own.
pub use crate::cycle::turnaround::TurnaroundSummary as TurnaroundStats;

/// The sensor stream as recorded.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct SensorHealth {
    /// `/ft/wrench` messages.
    pub samples: u64,
    /// rdt_sequence gaps in the recorded stream (lost on the network, or
    /// dropped by a full recorder ring: see `recorder_dropped.samples`).
    pub sequence_gaps: u64,
    /// Samples those gaps miss.
    pub missing: u64,
    /// Samples the client did not accept or could not use.
    pub not_usable: u64,
    /// Cycles whose force was not usable (stale, flagged or missing), tare and
    /// latched safety stops (the law holds, the force is not read) excluded.
    pub cycles_without_force: u64,
    /// Episodes of unusable force (`sensor_unusable` events).
    pub outages: u64,
}

/// The run's health.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct RunHealth {
    /// What wrote it (`serve`, `demo`, `sim`, `experiment`).
    pub source: String,
    /// Session number in its gateway process (1 for the first).
    pub session: u64,
    /// RSI restarts (confirmed new sessions) before this one in the process.
    pub restarts: u64,
    /// First message (UTC).
    pub start: Option<String>,
    /// Last message (UTC).
    pub end: Option<String>,
    /// Last message, Unix ns.
    pub end_unix_ns: Option<u64>,
    /// Answered telegrams (`/rsi/state` messages).
    pub telegrams: u64,
    /// Late replies.
    pub late: u64,
    /// Jumps in the IPOCs answered: telegrams lost on the way, or skipped
    /// for a newer one queued behind them (those are also `backlog` events).
    pub gaps: u64,
    /// Telegrams the gaps leave out.
    pub missed: u64,
    /// Duplicate IPOCs answered.
    pub duplicates: u64,
    /// Stale IPOCs answered.
    pub stale: u64,
    /// Provisional (session candidate) replies.
    pub provisional: u64,
    /// Replies the OS refused to send.
    pub send_errors: u64,
    /// Receive → send.
    pub turnaround: TurnaroundStats,
    /// The sensor stream.
    pub sensor: SensorHealth,
    /// Safety stops, in order.
    pub safety_stops: Vec<SafetyStop>,
    /// Records the recorder's rings had no room for.
    pub recorder_dropped: Dropped,
    /// `/gateway/log` messages per name.
    pub events: BTreeMap<String, u64>,
    /// The files of the run.
    pub files: Vec<FileHealth>,
    /// What the reader skipped, and why.
    pub warnings: Vec<String>,
}

/// One run: the `experiment --json` metrics plus `health`.
#[derive(Debug, Clone, Serialize)]
pub struct RunReport {
    /// The shared experiment metrics (absent when the run has no force trace).
    #[serde(flatten)]
    pub metrics: Option<ExperimentMetrics>,
    /// Health.
    pub health: RunHealth,
    /// The online identification as the run's last `/control/state` recorded it
    /// (absent: the run did not identify).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub identification: Option<Identification>,
    /// The law.
    #[serde(skip)]
    pub law: String,
    /// Name (scenario or file stem).
    #[serde(skip)]
    pub name: String,
    /// The effective config (TOML) the run was recorded with.
    #[serde(skip)]
    pub config_toml: Option<String>,
    /// Per cycle, in cycle order.
    #[serde(skip)]
    pub rows: Vec<ControlRow>,
}

/// Everything read from the files given.
#[derive(Debug, Clone)]
pub struct Report {
    /// Runs, in time order.
    pub runs: Vec<RunReport>,
    /// Warnings that concern no single run.
    pub warnings: Vec<String>,
}

/// How long before (and after) the first cycle above the contact threshold
/// sensor samples are kept: more than the recorder's reordering between its
/// rings (a flush, 500 ms).
const CONTACT_KEEP_NS: u64 = 2_000_000_000;

/// The arrival times of the sensor samples around the first cycle whose force
/// is above the contact threshold — when that cycle's force was measured —
/// kept in bounded memory (no contact: the last 2 s).
#[derive(Debug, Default)]
struct ContactSamples {
    /// `log_time` of the earliest cycle above the threshold seen so far.
    first_contact: Option<u64>,
    /// Newest cycle `log_time` seen.
    newest_row: u64,
    /// Sample `log_time`s, unordered.
    samples: Vec<u64>,
    prune_at: usize,
}

impl ContactSamples {
    fn row(&mut self, log_time: u64, force: Option<f64>) {
        self.newest_row = self.newest_row.max(log_time);
        if force.is_some_and(|f| f > MetricsConfig::default().contact_threshold_n) {
            self.first_contact = Some(self.first_contact.map_or(log_time, |c| c.min(log_time)));
        }
    }

    fn sample(&mut self, log_time: u64) {
        if self
            .first_contact
            .is_some_and(|c| log_time > c.saturating_add(CONTACT_KEEP_NS))
        {
            return;
        }
        self.samples.push(log_time);
        if self.samples.len() >= self.prune_at.max(4096) {
            self.prune();
        }
    }

    fn prune(&mut self) {
        let around = self.first_contact.unwrap_or(self.newest_row);
        let lo = around.saturating_sub(CONTACT_KEEP_NS);
        let hi = self
            .first_contact
            .map_or(u64::MAX, |c| c.saturating_add(CONTACT_KEEP_NS));
        self.samples.retain(|&s| s >= lo && s <= hi);
        self.prune_at = self.samples.len() * 2;
    }

    fn merge(&mut self, b: ContactSamples) {
        self.first_contact = match (self.first_contact, b.first_contact) {
            (Some(x), Some(y)) => Some(x.min(y)),
            (x, y) => x.or(y),
        };
        self.newest_row = self.newest_row.max(b.newest_row);
        self.samples.extend(b.samples);
        self.prune();
    }

    /// The earliest sample that arrived in `(after, upto]`.
    fn first_in(&self, after: u64, upto: u64) -> Option<u64> {
        self.samples
            .iter()
            .copied()
            .filter(|&s| s > after && s <= upto)
            .min()
    }
}

#[derive(Debug, Default)]
struct Acc {
    contact: ContactSamples,
    source: String,
    name: String,
    law: String,
    config_toml: Option<String>,
    /// (log_time, cycle_index) of `/rsi/state`, in read order.
    states: Vec<(u64, u64)>,
    /// RIst X Y Z by IPOC, from `/rsi/state` (joined to the control rows).
    tool: BTreeMap<u64, [f64; 3]>,
    rows: Vec<(ControlRow, Option<String>, u64, bool, bool, bool)>,
    /// The newest `/control/state.identification` and its `log_time`.
    identification: Option<(u64, Identification)>,
    replies: BTreeMap<String, u64>,
    send_errors: u64,
    late: u64,
    turnaround: Turnaround,
    dropped: Dropped,
    samples: u64,
    prev_rdt: Option<u32>,
    sequence_gaps: u64,
    missing: u64,
    not_usable: u64,
    events: BTreeMap<String, u64>,
    first: Option<u64>,
    last: Option<u64>,
    files: Vec<FileHealth>,
    warnings: Vec<String>,
}

impl Acc {
    fn saw(&mut self, t: u64) {
        self.first = Some(self.first.map_or(t, |f| f.min(t)));
        self.last = Some(self.last.map_or(t, |l| l.max(t)));
    }
}

/// Collects one file's messages by session.
struct FileVisitor {
    default_session: u64,
    sessions: BTreeMap<u64, Acc>,
}

impl FileVisitor {
    fn acc(&mut self, session: u64) -> &mut Acc {
        self.sessions.entry(session).or_default()
    }
}

fn nan(v: Option<f64>) -> f64 {
    v.unwrap_or(f64::NAN)
}

impl Visitor for FileVisitor {
    fn message(&mut self, msg: &Message<'_>) -> Result<(), serde_json::Error> {
        let t = msg.log_time;
        match msg.topic.topic {
            x if x == RSI_STATE.topic => {
                let m: RsiState = serde_json::from_slice(msg.data)?;
                let a = self.acc(m.session);
                a.saw(t);
                a.states.push((t, m.cycle_index));
                if let Some(p) = m.actual {
                    a.tool.insert(m.ipoc, [p.x, p.y, p.z]);
                }
                self.default_session = m.session;
            }
            x if x == RSI_CORRECTION.topic => {
                let m: RsiCorrection = serde_json::from_slice(msg.data)?;
                let a = self.acc(m.session);
                a.saw(t);
                *a.replies.entry(m.reply).or_default() += 1;
                a.send_errors += u64::from(!m.sent);
            }
            x if x == CONTROL_STATE.topic => {
                let m: ControlState = serde_json::from_slice(msg.data)?;
                let a = self.acc(m.session);
                a.saw(t);
                if a.law.is_empty() {
                    a.law = m.law.clone();
                }
                a.contact.row(t, m.force);
                if let Some(id) = m.identification.clone()
                    && a.identification.as_ref().is_none_or(|(at, _)| *at <= t)
                {
                    a.identification = Some((t, id));
                }
                let row = ControlRow {
                    log_time: t,
                    t: nan(m.t),
                    force: nan(m.force),
                    setpoint: nan(m.setpoint),
                    target_force: nan(m.target_force),
                    position: nan(m.position),
                    correction: nan(m.correction),
                    contact: m.contact,
                    tool: [f64::NAN; 3],
                };
                a.rows.push((
                    row,
                    m.stop_reason,
                    m.ipoc,
                    m.usable,
                    m.taring,
                    m.law != "none",
                ));
            }
            x if x == GATEWAY_TIMING.topic => {
                let m: Timing = serde_json::from_slice(msg.data)?;
                let a = self.acc(m.session);
                a.saw(t);
                a.late += u64::from(m.late);
                if m.sent {
                    // 0: not measured (lockstep, the robot side of sim, an unsent reply).
                    if m.turnaround_ns > 0 {
                        a.turnaround
                            .record(crate::time::Nanos::from_ns(m.turnaround_ns));
                    }
                }
                let d = m.recorder_dropped;
                a.dropped = Dropped {
                    cycles: a.dropped.cycles.max(d.cycles),
                    samples: a.dropped.samples.max(d.samples),
                    events: a.dropped.events.max(d.events),
                };
            }
            x if x == FT_WRENCH.topic => {
                let m: WrenchStamped = serde_json::from_slice(msg.data)?;
                let session = self.default_session;
                let a = self.acc(session);
                a.saw(t);
                a.samples += 1;
                a.contact.sample(t);
                a.not_usable += u64::from(!m.usable);
                if let Some(prev) = a.prev_rdt
                    && m.rdt_sequence > prev.wrapping_add(1)
                    && m.rdt_sequence > prev
                {
                    a.sequence_gaps += 1;
                    a.missing += u64::from(m.rdt_sequence - prev - 1);
                }
                a.prev_rdt = Some(m.rdt_sequence);
            }
            x if x == GATEWAY_LOG.topic => {
                let m: Log = serde_json::from_slice(msg.data)?;
                let session = self.default_session;
                let a = self.acc(session);
                a.saw(t);
                *a.events.entry(m.name).or_default() += 1;
            }
            _ => {}
        }
        Ok(())
    }
}

/// Reads every file and groups their content into runs.
pub fn read(paths: &[PathBuf]) -> Result<Report, ReadError> {
    // (run id, session) → accumulated content.
    let mut runs: BTreeMap<(String, u64), Acc> = BTreeMap::new();
    let mut warnings = Vec::new();
    for path in paths {
        let file_session = 1;
        let mut v = FileVisitor {
            default_session: file_session,
            sessions: BTreeMap::new(),
        };
        let info: FileInfo = reader::read_file(path, &mut v)?;
        let fg = info.metadata.get("forcegate");
        let get = |k: &str| fg.and_then(|m| m.get(k)).cloned();
        let run_id = get("run_id").unwrap_or_else(|| path.display().to_string());
        let default_session = get("session")
            .and_then(|s| s.parse().ok())
            .unwrap_or(file_session);
        if let Some(v) = get("schema_version").and_then(|v| v.parse::<u32>().ok())
            && v > super::schema::SCHEMA_VERSION
        {
            warnings.push(format!(
                "{}: recorded with schema version {v}; this forcegate reads version {}: only the fields it knows are read",
                path.display(),
                super::schema::SCHEMA_VERSION
            ));
        }
        let health = info.file.clone();
        if v.sessions.is_empty() {
            v.sessions.insert(default_session, Acc::default());
        }
        let name = get("scenario").unwrap_or_else(|| {
            path.file_stem()
                .map_or_else(|| "recording".into(), |s| s.to_string_lossy().into_owned())
        });
        for (session, mut acc) in v.sessions {
            acc.source = get("source").unwrap_or_else(|| "unknown".into());
            acc.name = name.clone();
            if acc.law.is_empty() {
                acc.law = get("law").unwrap_or_default();
            }
            acc.config_toml = info
                .metadata
                .get("config")
                .and_then(|m| m.get("toml"))
                .cloned();
            if let Some(r) = info.metadata.get("recorder") {
                let n = |k: &str| r.get(k).and_then(|v| v.parse::<u64>().ok()).unwrap_or(0);
                acc.dropped.cycles = acc.dropped.cycles.max(n("dropped_cycles"));
                acc.dropped.samples = acc.dropped.samples.max(n("dropped_samples"));
                acc.dropped.events = acc.dropped.events.max(n("dropped_events"));
            }
            acc.files.push(health.clone());
            acc.warnings.extend(info.warnings.iter().cloned());
            let key = (run_id.clone(), session);
            match runs.get_mut(&key) {
                Some(existing) => merge(existing, acc),
                None => {
                    runs.insert(key, acc);
                }
            }
        }
    }
    let mut out: Vec<RunReport> = runs.into_iter().map(|((_, s), a)| finish(s, a)).collect();
    out.sort_by_key(|r| r.rows.first().map_or(0, |x| x.log_time));
    Ok(Report {
        runs: out,
        warnings,
    })
}

fn merge(a: &mut Acc, b: Acc) {
    a.contact.merge(b.contact);
    a.states.extend(b.states);
    a.rows.extend(b.rows);
    if let Some((t, id)) = b.identification
        && a.identification.as_ref().is_none_or(|(at, _)| *at <= t)
    {
        a.identification = Some((t, id));
    }
    for (k, v) in b.replies {
        *a.replies.entry(k).or_default() += v;
    }
    a.send_errors += b.send_errors;
    a.late += b.late;
    a.turnaround.merge(&b.turnaround);
    a.dropped = Dropped {
        cycles: a.dropped.cycles.max(b.dropped.cycles),
        samples: a.dropped.samples.max(b.dropped.samples),
        events: a.dropped.events.max(b.dropped.events),
    };
    a.samples += b.samples;
    a.sequence_gaps += b.sequence_gaps;
    a.missing += b.missing;
    a.not_usable += b.not_usable;
    for (k, v) in b.events {
        *a.events.entry(k).or_default() += v;
    }
    a.first = match (a.first, b.first) {
        (Some(x), Some(y)) => Some(x.min(y)),
        (x, y) => x.or(y),
    };
    a.last = a.last.max(b.last);
    a.files.extend(b.files);
    a.warnings.extend(b.warnings);
}

fn finish(session: u64, mut a: Acc) -> RunReport {
    // Arrival order decides gaps, as the gateway's session does.
    a.states.sort_by_key(|s| s.0);
    let (mut gaps, mut missed, mut max_index) = (0u64, 0u64, None::<u64>);
    for &(_, idx) in &a.states {
        if let Some(m) = max_index
            && idx > m + 1
        {
            gaps += 1;
            missed += idx - m - 1;
        }
        max_index = Some(max_index.map_or(idx, |m| m.max(idx)));
    }
    // Robot time orders the cycles (the metrics need it non-decreasing).
    a.rows.sort_by(|x, y| {
        x.0.t
            .total_cmp(&y.0.t)
            .then(x.0.log_time.cmp(&y.0.log_time))
    });
    let mut stops = Vec::new();
    let mut was: Option<String> = None;
    let mut cycles_without_force = 0;
    for (row, stop, ipoc, usable, taring, force_law) in &a.rows {
        if stop.is_some() && *stop != was {
            stops.push(SafetyStop {
                t_s: row.t,
                time: rfc3339(crate::time::UnixNs::from_ns(row.log_time)),
                ipoc: *ipoc,
                reason: stop.clone().unwrap_or_default(),
            });
        }
        was.clone_from(stop);
        if *force_law && !*usable && !*taring && stop.is_none() {
            cycles_without_force += 1;
        }
    }
    // While the start-up tare runs the law has no setpoint yet (0): those
    // cycles take the first setpoint after it, so they open no segment.
    let first_set = a
        .rows
        .iter()
        .find(|r| !r.4 && r.0.setpoint.is_finite())
        .map(|r| r.0.setpoint);
    let rows: Vec<ControlRow> = a
        .rows
        .iter()
        .map(|r| {
            let tool = a.tool.get(&r.2).copied().unwrap_or([f64::NAN; 3]);
            match (r.4, first_set) {
                (true, Some(setpoint)) => ControlRow {
                    setpoint,
                    tool,
                    ..r.0
                },
                _ => ControlRow { tool, ..r.0 },
            }
        })
        .filter(|r| r.t.is_finite())
        .collect();
    let turnaround = a.turnaround.summary();
    let mut warnings = a.warnings;
    warnings.dedup();
    let metrics = metrics_of(&a.name, &a.law, &rows)
        .map(|mut m| {
            m.time_to_contact_s = m
                .time_to_contact_s
                .map(|t| measured_contact(&rows, &a.contact).unwrap_or(t));
            m
        })
        .map_err(|e| {
            warnings.push(format!("no metrics: {e}"));
        });
    let reply = |k: &str| a.replies.get(k).copied().unwrap_or(0);
    let health = RunHealth {
        source: a.source,
        session,
        restarts: session.saturating_sub(1),
        start: a.first.map(|t| rfc3339(crate::time::UnixNs::from_ns(t))),
        end: a.last.map(|t| rfc3339(crate::time::UnixNs::from_ns(t))),
        end_unix_ns: a.last,
        telegrams: a.states.len() as u64,
        late: a.late,
        gaps,
        missed,
        duplicates: reply("duplicate"),
        stale: reply("stale"),
        provisional: reply("provisional"),
        send_errors: a.send_errors,
        turnaround,
        sensor: SensorHealth {
            samples: a.samples,
            sequence_gaps: a.sequence_gaps,
            missing: a.missing,
            not_usable: a.not_usable,
            cycles_without_force,
            outages: a
                .events
                .get("forcegate.sensor_unusable")
                .copied()
                .unwrap_or(0),
        },
        safety_stops: stops,
        recorder_dropped: a.dropped,
        events: a.events,
        files: a.files,
        warnings,
    };
    let mut run = RunReport {
        metrics: metrics.ok(),
        health,
        identification: a.identification.map(|(_, id)| id),
        law: a.law,
        name: a.name,
        config_toml: a.config_toml,
        rows,
    };
    let n = run.control().contact_direction;
    if let Some(m) = run.metrics.as_mut() {
        m.pass = pass_of(&run.rows, n);
    }
    run
}

/// The pass of a recorded run: the measured force against the recorded target force
/// while the tool moved along the surface ([`metrics::motion_interval`] of RIst
/// perpendicular to `n`, the recorded config's contact direction); `None` when the
/// tool did not move or the law has no target force.
fn pass_of(rows: &[ControlRow], n: [f64; 3]) -> Option<metrics::PassMetrics> {
    let used: Vec<&ControlRow> = rows.iter().filter(|r| r.force.is_finite()).collect();
    let t: Vec<f64> = used.iter().map(|r| r.t).collect();
    let tool: Vec<[f64; 3]> = used.iter().map(|r| r.tool).collect();
    let (from, to) = metrics::motion_interval(&t, &tool, n, metrics::MOTION_SPEED_MM_S)?;
    let force: Vec<f64> = used.iter().map(|r| r.force).collect();
    let target: Vec<f64> = used.iter().map(|r| r.target_force).collect();
    // A law without a target force (stiffness, impedance) has no pass.
    let untargeted = t
        .iter()
        .zip(&target)
        .any(|(t, f)| (from..=to).contains(t) && !f.is_finite());
    if untargeted {
        return None;
    }
    metrics::pass(
        &t,
        &force,
        &target,
        from,
        to,
        metrics::PASS_TOLERANCE_N,
        &MetricsConfig::default(),
    )
}

/// When the first force above the contact threshold was measured: the robot
/// time of the cycle in progress when the earliest sensor sample of that
/// cycle's reading arrived. The gateway's force at a cycle is the mean of the
/// samples since the previous one, so a live sensor's contact shows one cycle
/// after the cycle during which it was measured; a sample taken at the cycle's
/// own instant (lockstep, the robot side of `sim`) keeps the cycle's time.
/// `None` without samples in that window (`metrics_of`'s time stays).
fn measured_contact(rows: &[ControlRow], samples: &ContactSamples) -> Option<f64> {
    let threshold = MetricsConfig::default().contact_threshold_n;
    let j = rows
        .iter()
        .position(|r| r.force.is_finite() && r.force > threshold)?;
    let row = rows.get(j)?;
    let prev = j.checked_sub(1).and_then(|i| rows.get(i));
    let after = prev.map_or(0, |p| p.log_time);
    let first = samples.first_in(after, row.log_time)?;
    match prev {
        Some(p) if first < row.log_time => Some(p.t),
        _ => Some(row.t),
    }
}

/// The experiment metrics of a recorded force trace: segments where the
/// recorded setpoint changes.
pub fn metrics_of(
    name: &str,
    law: &str,
    rows: &[ControlRow],
) -> Result<ExperimentMetrics, metrics::MetricsError> {
    let used: Vec<&ControlRow> = rows.iter().filter(|r| r.force.is_finite()).collect();
    let t: Vec<f64> = used.iter().map(|r| r.t).collect();
    let force: Vec<f64> = used.iter().map(|r| r.force).collect();
    let setpoint: Vec<f64> = used
        .iter()
        .map(|r| {
            if r.setpoint.is_finite() {
                r.setpoint
            } else {
                0.0
            }
        })
        .collect();
    let mut segments = metrics::segments_from_setpoint(&t, &setpoint);
    // The last segment ends one cycle after the last sample, as in experiments.
    if let (Some(last), Some(&end)) = (segments.last_mut(), t.last()) {
        let cycle = t
            .windows(2)
            .filter_map(|w| w.get(1).zip(w.first()))
            .map(|(b, a)| b - a)
            .find(|d| *d > 0.0)
            .unwrap_or(0.0);
        last.end_s = end + cycle;
    }
    metrics::compute(
        name,
        law,
        &Trace {
            t: &t,
            force: &force,
        },
        &segments,
        &MetricsConfig::default(),
    )
}

impl RunReport {
    /// The law's section of the config the run was recorded with (the
    /// gateway config of `serve`/`demo`, the scenario of `experiment`); the
    /// law alone when the recording carries none that parses.
    pub fn control(&self) -> crate::control::ControlConfig {
        let parsed = self
            .config_toml
            .as_deref()
            .and_then(|t| t.parse::<toml::Table>().ok())
            .and_then(|t| t.get("control").cloned())
            .and_then(|c| c.try_into::<crate::control::ControlConfig>().ok());
        parsed.unwrap_or_else(|| {
            let law = toml::Value::String(self.law.clone())
                .try_into::<crate::control::LawKind>()
                .unwrap_or_default();
            crate::control::ControlConfig {
                law,
                ..crate::control::ControlConfig::default()
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    /// Cycles every 12 ms from 1 s (log_time), force 0 before cycle `contact`
    /// and 6 N from it on.
    fn rows(contact: usize) -> Vec<ControlRow> {
        (0..10)
            .map(|k| ControlRow {
                log_time: 1_000 * MS + k as u64 * 12 * MS,
                t: k as f64 * 0.012,
                force: if k >= contact { 6.0 } else { 0.0 },
                ..ControlRow::default()
            })
            .collect()
    }

    fn samples(times: impl IntoIterator<Item = u64>) -> ContactSamples {
        let mut s = ContactSamples::default();
        for t in times {
            s.sample(t);
        }
        s
    }

    #[test]
    fn contact_is_timed_by_when_its_samples_were_measured() {
        let r = rows(5);
        // Live: 1 kHz samples between the cycles; cycle 5's reading was
        // measured during cycle 4.
        let live = samples((0..130).map(|i| 1_000 * MS + i * MS + MS / 2));
        assert_eq!(measured_contact(&r, &live), Some(r[4].t));
        // Lockstep: one sample at each cycle's own instant.
        let lockstep = samples(r.iter().map(|x| x.log_time));
        assert_eq!(measured_contact(&r, &lockstep), Some(r[5].t));
        // No samples recorded: the cycle's time stands.
        assert_eq!(measured_contact(&r, &ContactSamples::default()), None);
        // Contact in the first cycle, no sample before it: its own time stands.
        assert_eq!(measured_contact(&rows(0), &live), None);
    }

    #[test]
    fn samples_are_kept_around_the_first_contact_only() {
        let mut s = ContactSamples::default();
        for k in 0..20_000u64 {
            let t = k * MS;
            s.row(t, Some(if k >= 15_000 { 5.0 } else { 0.0 }));
            s.sample(t + MS / 2);
        }
        s.prune();
        let (lo, hi) = (s.samples.iter().min(), s.samples.iter().max());
        assert!(s.samples.len() <= 4_001, "{}", s.samples.len());
        assert!(lo.is_some_and(|&t| t >= 13_000 * MS), "{lo:?}");
        assert!(hi.is_some_and(|&t| t <= 17_000 * MS), "{hi:?}");
        assert_eq!(
            s.first_in(14_999 * MS, 15_000 * MS),
            Some(14_999 * MS + MS / 2)
        );
    }
}
