//! The sans-IO RDT client: one state machine for everything that keeps an ATI RDT stream
//! alive, shared by the gateway's sensor task and `ft-probe` (quinn-proto style: no
//! socket, no clock; `now` comes in as an argument, requests come out).
//!
//! - [`RdtClient::poll_transmit`] hands out the requests to send: optional set-bias, the
//!   start command, re-sends of it while the sensor is silent (exponential backoff,
//!   capped well below `sensor.max_hold`), stop.
//! - [`RdtClient::handle_datagram`] decodes a datagram, classifies every record
//!   ([`StreamHealth`]), keeps the newest accepted sample, the running sums the cycle's mean is
//!   taken from, and the software tare.
//! - [`RdtClient::poll_timeout`] says when the I/O loop must call `poll_transmit` again.
//!
//! Why these rules (issue 7):
//! - only a datagram with at least one *accepted* record counts as "the sensor is alive":
//!   duplicates, out-of-order and suspect records (a replay, a forged stream) never reset
//!   the backoff nor postpone the next re-send;
//! - the backoff cap is at most a quarter of `max_hold`, so a sensor that comes back is
//!   asked to stream again long before the cycle gives up on it;
//! - a run of consecutive out-of-order / suspect records (by default
//!   [`DEFAULT_RESTART_AFTER_REJECTED`]) means the expected sequence itself is wrong: the
//!   tracking is reset and the stream restarted;
//! - [`RdtClient::restart_stream`] re-sends the start command at once (a new RSI session).
use super::health::{HealthConfig, HealthSnapshot, SequenceStep, StreamHealth};
use super::rdt::{Calibration, Command, RdtError, Record, Request, decode_datagram};
use super::{Sample, Wrench};
use crate::time::{Mono, Nanos};

/// Default first re-send interval: 50 ms of silence. It must exceed the datagram period
/// (buffered mode: records per datagram / output rate, e.g. 40 ms for 40 records at 1 kHz),
/// or a healthy stream is restarted over and over.
pub const DEFAULT_BACKOFF_INITIAL_NS: Nanos = Nanos::from_millis(50);
/// Default longest re-send interval: 100 ms (below `max_hold / 4` = 125 ms for the shipped
/// 500 ms).
pub const DEFAULT_BACKOFF_MAX_NS: Nanos = Nanos::from_millis(100);
/// Consecutive out-of-order / suspect records that make the client resync (≈ 50 ms at
/// 1 kHz): long enough not to react to a few late datagrams, short enough to be well
/// inside `max_hold`.
pub const DEFAULT_RESTART_AFTER_REJECTED: u32 = 50;

/// Settings of the client.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClientConfig {
    /// Counts per N / N·m.
    pub calibration: Calibration,
    /// Usability, rate window and the suspect-jump rule.
    pub health: HealthConfig,
    /// Start command: `StartRealtime` (0x0002) or `StartBuffered` (0x0003).
    pub stream_command: Command,
    /// Records to request; 0 streams until stopped. A finite request (the probe) is
    /// re-sent only while nothing has arrived: once it streams, its tail losses are
    /// reported rather than hidden by a restart from rdt_sequence 1.
    pub sample_count: u32,
    /// Send 0x0042 (device-side bias) before the first start command. A device restart
    /// then makes every later reading offset by the lost bias ([`RdtClient::bias_lost`]).
    pub set_bias_first: bool,
    /// First re-send interval, ns (see [`DEFAULT_BACKOFF_INITIAL_NS`]).
    pub backoff_initial_ns: Nanos,
    /// Configured longest re-send interval, ns; the effective cap is
    /// [`ClientConfig::backoff_cap_ns`].
    pub backoff_max_ns: Nanos,
    /// `sensor.max_hold` of the cycle that reads this sensor, ns, if any: the cap is at
    /// most a quarter of it.
    pub max_hold_ns: Option<Nanos>,
    /// Consecutive out-of-order / suspect records that trigger a resync (0 = never).
    pub restart_after_rejected: u32,
    /// Good samples averaged into the software tare (0 = no tare).
    pub tare_samples: u32,
}

impl Default for ClientConfig {
    fn default() -> Self {
        ClientConfig {
            calibration: Calibration::default(),
            health: HealthConfig::default(),
            stream_command: Command::StartRealtime,
            sample_count: 0,
            set_bias_first: false,
            backoff_initial_ns: DEFAULT_BACKOFF_INITIAL_NS,
            backoff_max_ns: DEFAULT_BACKOFF_MAX_NS,
            max_hold_ns: None,
            restart_after_rejected: DEFAULT_RESTART_AFTER_REJECTED,
            tare_samples: 0,
        }
    }
}

impl ClientConfig {
    /// The first re-send interval actually used (at least 1 ms, so a zero cannot spin).
    pub fn backoff_initial(&self) -> Nanos {
        self.backoff_initial_ns.max(Nanos::from_millis(1))
    }

    /// The longest re-send interval: `min(backoff_max, max_hold / 4)`, never below the
    /// initial interval.
    pub fn backoff_cap_ns(&self) -> Nanos {
        let by_hold = self.max_hold_ns.map_or(Nanos::MAX, |h| h / 4);
        self.backoff_max_ns.min(by_hold).max(self.backoff_initial())
    }
}

/// What happened to one decoded record.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RecordFate {
    /// In sequence (or after a gap): its values are the newest sample.
    Accepted,
    /// Same rdt_sequence as the previous accepted record.
    Duplicate,
    /// Older than the previous accepted record.
    OutOfOrder,
    /// A forward jump the elapsed time cannot explain (forged or corrupted).
    Suspect,
}

/// One decoded record as the recorder keeps it: every record, whatever its fate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleRecord {
    /// Arrival time on the monotonic gateway clock.
    pub t_ns: Mono,
    /// The record's RDT sequence number (per record sent by the device).
    pub rdt_sequence: u32,
    /// The device's internal sample number (advances per measurement).
    pub ft_sequence: u32,
    /// The status word as sent.
    pub status: u32,
    /// Calibrated wrench (N, N·m), sensor frame, *before* the software tare.
    pub wrench: Wrench,
    /// Accepted or why not.
    pub fate: RecordFate,
    /// Accepted, status acceptable under the policy and finite: a value the cycle may use
    /// (it still ages; the cycle checks freshness at its own `now`).
    pub usable: bool,
}

/// Counts of one datagram's records.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DatagramSummary {
    /// Records in the datagram.
    pub records: u32,
    /// Records accepted.
    pub accepted: u32,
}

/// The state the RSI cycle needs, as one plain value (what the sensor task publishes).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Published {
    /// Newest accepted sample, tare subtracted.
    pub latest: Option<Sample>,
    /// Wrapping sums of the raw counts of every good sample (accepted, new measurement,
    /// status acceptable): the reader's mean is the difference of two publications.
    pub sums: [i64; 6],
    /// Number of samples in `sums` (wrapping).
    pub sum_count: u64,
    /// Health counters; `age_ns` as of the publication.
    pub health: HealthSnapshot,
    /// Arrival time of the newest accepted record.
    pub last_rx_ns: Option<Mono>,
    /// The device restarted after `set_bias_first`: latched (see `RdtClient::bias_lost`).
    pub bias_lost: bool,
    /// The software tare subtracted from `latest` (zero when none was asked or not yet
    /// complete).
    pub tare: Wrench,
}

/// Where the client is in its life.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    /// Streaming is wanted: start, re-send on silence.
    Running,
    /// Stop requested: send Stop once, then nothing.
    Stopping,
    /// Stop sent.
    Stopped,
}

/// The RDT client state machine.
#[derive(Debug, Clone)]
pub struct RdtClient {
    config: ClientConfig,
    health: StreamHealth,
    phase: Phase,
    pending_bias: bool,
    pending_start: bool,
    /// Time of the last start command handed out.
    last_send_ns: Option<Mono>,
    /// Time of the last datagram with at least one accepted record.
    last_data_ns: Option<Mono>,
    backoff_ns: Nanos,
    rejected_run: u32,
    requests: u32,
    latest: Option<Sample>,
    sums: [i64; 6],
    sum_count: u64,
    tare: Option<Wrench>,
    tare_acc: ([f64; 6], u32),
    bias_lost: bool,
    /// Accepted records since the client was created.
    accepted: u64,
    /// A finite request got its last record.
    complete: bool,
}

impl RdtClient {
    /// A client that wants to stream: the first `poll_transmit` hands out set-bias (if
    /// configured) and the start command.
    pub fn new(config: ClientConfig) -> RdtClient {
        RdtClient {
            config,
            health: StreamHealth::new(config.health),
            phase: Phase::Running,
            pending_bias: config.set_bias_first,
            pending_start: true,
            last_send_ns: None,
            last_data_ns: None,
            backoff_ns: config.backoff_initial(),
            rejected_run: 0,
            requests: 0,
            latest: None,
            sums: [0; 6],
            sum_count: 0,
            tare: (config.tare_samples == 0).then_some(Wrench::ZERO),
            tare_acc: ([0.0; 6], 0),
            bias_lost: false,
            accepted: 0,
            complete: false,
        }
    }

    /// The settings.
    pub fn config(&self) -> &ClientConfig {
        &self.config
    }

    /// The next request to send at `now`, if any; call until `None`, then again at
    /// [`RdtClient::poll_timeout`]. A returned start command counts as sent at `now`
    /// (a failed send is retried by the backoff like a lost one).
    pub fn poll_transmit(&mut self, now: Mono) -> Option<Request> {
        match self.phase {
            Phase::Stopped => return None,
            Phase::Stopping => {
                self.phase = Phase::Stopped;
                return Some(Request::new(Command::Stop, 0));
            }
            Phase::Running => {}
        }
        if self.pending_bias {
            self.pending_bias = false;
            return Some(Request::new(Command::SetSoftwareBias, 0));
        }
        if !self.pending_start && self.resend_due(now) {
            // Silence: ask again, and wait longer next time (up to the cap).
            self.health.on_reconnect();
            self.backoff_ns = self
                .backoff_ns
                .saturating_mul(2)
                .min(self.config.backoff_cap_ns());
            self.pending_start = true;
        }
        if !self.pending_start {
            return None;
        }
        self.pending_start = false;
        self.health.on_stream_restart();
        self.last_send_ns = Some(now);
        self.rejected_run = 0;
        self.requests = self.requests.saturating_add(1);
        Some(Request::new(
            self.config.stream_command,
            self.config.sample_count,
        ))
    }

    /// When `poll_transmit` has something to send next (absolute ns); `None` when nothing
    /// is pending and nothing will be by time alone (stopped, or a finite request that
    /// streams or is complete).
    pub fn poll_timeout(&self) -> Option<Mono> {
        match self.phase {
            Phase::Stopped => None,
            Phase::Stopping => Some(Mono::ZERO),
            Phase::Running if self.pending_bias || self.pending_start => Some(Mono::ZERO),
            Phase::Running => self.resend_at(),
        }
    }

    fn resend_at(&self) -> Option<Mono> {
        if self.complete || (self.config.sample_count != 0 && self.accepted > 0) {
            return None;
        }
        let quiet_since = self.last_data_ns.max(self.last_send_ns)?;
        Some(quiet_since.saturating_add(self.backoff_ns))
    }

    fn resend_due(&self, now: Mono) -> bool {
        self.resend_at().is_some_and(|t| now >= t)
    }

    /// Re-sends the start command at the next `poll_transmit` (at once), with the backoff
    /// back at its first interval. Why: a new RSI session must not wait for a backoff
    /// that grew while nobody needed the sensor.
    pub fn restart_stream(&mut self, _now: Mono) {
        if self.phase == Phase::Running {
            self.pending_start = true;
            self.backoff_ns = self.config.backoff_initial();
        }
    }

    /// Sends Stop at the next `poll_transmit`; nothing is re-sent after it.
    pub fn stop(&mut self) {
        if self.phase == Phase::Running {
            self.phase = Phase::Stopping;
        }
    }

    /// Call for a "connection refused" from the socket (nothing listens at the sensor).
    pub(crate) fn on_refused(&mut self) {
        self.health.on_refused();
    }

    /// Call for a datagram from another address than the sensor's (the socket should be
    /// connected, so this is a defensive count).
    pub(crate) fn on_foreign(&mut self) {
        self.health.on_foreign();
    }

    /// [`RdtClient::handle_datagram_with`] without looking at the records.
    pub fn handle_datagram(
        &mut self,
        now: Mono,
        bytes: &[u8],
    ) -> Result<DatagramSummary, RdtError> {
        self.handle_datagram_with(now, bytes, |_| {})
    }

    /// Decodes one datagram received at `now` and classifies its records; `each` sees
    /// every decoded record (for the recorder). A malformed datagram is counted and
    /// returned as the error. Allocates nothing.
    pub fn handle_datagram_with(
        &mut self,
        now: Mono,
        bytes: &[u8],
        mut each: impl FnMut(&SampleRecord),
    ) -> Result<DatagramSummary, RdtError> {
        let records = decode_datagram(bytes).inspect_err(|_| self.health.on_malformed())?;
        let mut summary = DatagramSummary::default();
        for r in records {
            summary.records = summary.records.saturating_add(1);
            let rec = self.on_record(now, &r);
            if rec.fate == RecordFate::Accepted {
                summary.accepted = summary.accepted.saturating_add(1);
            }
            each(&rec);
        }
        if summary.accepted > 0 {
            // Only accepted data proves the sensor streams to us.
            self.last_data_ns = Some(now);
            self.backoff_ns = self.config.backoff_initial();
        }
        Ok(summary)
    }

    fn on_record(&mut self, now: Mono, r: &Record) -> SampleRecord {
        let v = self.health.on_record(now, r);
        let raw = r.wrench(&self.config.calibration);
        let fate = match (v.accept, v.suspect, v.step) {
            (true, _, _) => RecordFate::Accepted,
            (false, true, _) => RecordFate::Suspect,
            (false, false, SequenceStep::Duplicate) => RecordFate::Duplicate,
            (false, false, _) => RecordFate::OutOfOrder,
        };
        let policy = &self.config.health.policy;
        let status_ok = policy.status_ok(r.status);
        let record = SampleRecord {
            t_ns: now,
            rdt_sequence: r.rdt_sequence,
            ft_sequence: r.ft_sequence,
            status: r.status,
            wrench: raw,
            fate,
            usable: v.accept && status_ok && raw.is_finite(),
        };
        match fate {
            RecordFate::Accepted => self.rejected_run = 0,
            RecordFate::Duplicate => {}
            RecordFate::OutOfOrder | RecordFate::Suspect => {
                self.rejected_run = self.rejected_run.saturating_add(1);
                let limit = self.config.restart_after_rejected;
                if limit != 0 && self.rejected_run >= limit {
                    self.resync();
                }
            }
        }
        if !v.accept {
            return record;
        }
        self.accepted = self.accepted.saturating_add(1);
        self.bias_lost |= v.device_restart && self.config.set_bias_first;
        if self.config.sample_count != 0 && r.rdt_sequence >= self.config.sample_count {
            self.complete = true;
        }
        let tare = self.tare.unwrap_or(Wrench::ZERO);
        self.latest = Some(Sample {
            t_ns: now,
            rdt_sequence: r.rdt_sequence,
            ft_sequence: r.ft_sequence,
            status: r.status,
            wrench: raw - tare,
        });
        if v.new_measurement && status_ok {
            for (s, &c) in self.sums.iter_mut().zip(&r.counts) {
                *s = s.wrapping_add(i64::from(c));
            }
            self.sum_count = self.sum_count.wrapping_add(1);
            self.take_tare_sample(&raw);
        }
        record
    }

    fn take_tare_sample(&mut self, raw: &Wrench) {
        if self.tare.is_some() {
            return;
        }
        let (acc, n) = &mut self.tare_acc;
        for (a, x) in acc.iter_mut().zip(raw.to_array()) {
            *a += x;
        }
        *n += 1;
        if *n >= self.config.tare_samples {
            let count = f64::from(*n);
            let tare = Wrench::from(acc.map(|a| a / count));
            self.tare = Some(tare);
            // Samples taken before the tare must not leak into what follows.
            if let Some(s) = self.latest.as_mut() {
                s.wrench -= tare;
            }
        }
    }

    /// The expectation itself is wrong (every record is "out of order" or "suspect"):
    /// forget it and ask the device for a fresh stream.
    fn resync(&mut self) {
        self.rejected_run = 0;
        self.health.reset_sequence();
        if self.phase == Phase::Running && !self.complete {
            self.pending_start = true;
        }
    }

    /// The newest accepted sample, tare subtracted.
    pub fn latest(&self) -> Option<Sample> {
        self.latest
    }

    /// The software tare: `Some` once taken (zero when none was asked), `None` while it is
    /// still being collected.
    pub fn tare(&self) -> Option<Wrench> {
        self.tare
    }

    /// Good samples collected so far for a tare that is not complete yet.
    pub(crate) fn tare_progress(&self) -> u32 {
        self.tare_acc.1
    }

    /// Latched: the device restarted after `set_bias_first`, so its bias is gone and every
    /// value is offset by it. Re-biasing automatically could zero a real contact force, so
    /// this needs a deliberate restart of the client.
    pub fn bias_lost(&self) -> bool {
        self.bias_lost
    }

    /// At least one record was accepted since the client was created.
    pub fn streaming(&self) -> bool {
        self.accepted > 0
    }

    /// Accepted records since the client was created.
    pub fn accepted(&self) -> u64 {
        self.accepted
    }

    /// A finite request (`sample_count` > 0) received its last record.
    pub fn complete(&self) -> bool {
        self.complete
    }

    /// Start commands handed out so far.
    pub fn requests(&self) -> u32 {
        self.requests
    }

    /// The current re-send interval, ns.
    #[cfg(test)]
    pub(crate) fn backoff_ns(&self) -> Nanos {
        self.backoff_ns
    }

    /// The stream health tracker.
    pub fn health(&self) -> &StreamHealth {
        &self.health
    }

    /// The health counters at `now`.
    pub fn snapshot(&self, now: Mono) -> HealthSnapshot {
        self.health.snapshot(now)
    }

    /// Everything the cycle needs, as of `now`.
    pub fn published(&self, now: Mono) -> Published {
        Published {
            latest: self.latest,
            sums: self.sums,
            sum_count: self.sum_count,
            health: self.health.snapshot(now),
            last_rx_ns: self.health.last_rx_ns(),
            bias_lost: self.bias_lost,
            tare: self.tare.unwrap_or(Wrench::ZERO),
        }
    }
}

#[cfg(test)]
mod tests;
