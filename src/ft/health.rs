//! Stream health of an RDT sensor: sequence accounting, ft_sequence watch, status decoding,
//! rate, age, and the single "is this sample usable" rule.
//!
//! Why: the existing drivers either drop this information or keep only a counter, and then
//! hand the last value to control as if it were fresh. Here every record is classified and a
//! sample is usable only when it is fresh, status-clean, finite and a new measurement.

// Fields of public items here are documented by the owners of the ongoing
// rewrite of this module (issue 7); the rest of the crate warns on missing docs.
#![allow(missing_docs)]
use super::Sample;
use super::rdt::Record;
use crate::time::{Mono, Nanos};

/// Which status bit map the sensor uses (config `sensor.model`: `"net_ft"` or `"axia"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SensorModel {
    /// ATI Net F/T box (and SCHUNK rebrands).
    #[default]
    NetFt,
    /// ATI Ethernet Axia.
    Axia,
}

/// Errors of this module.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum HealthError {
    /// `sensor.model` holds an unknown name.
    #[error("unknown sensor.model {found:?}, expected \"net_ft\" or \"axia\"")]
    UnknownModel { found: String },
}

impl std::str::FromStr for SensorModel {
    type Err = HealthError;
    fn from_str(s: &str) -> Result<Self, HealthError> {
        match s {
            "net_ft" | "netft" => Ok(SensorModel::NetFt),
            "axia" => Ok(SensorModel::Axia),
            _ => Err(HealthError::UnknownModel {
                found: s.to_owned(),
            }),
        }
    }
}

/// Net F/T status bits (manual §18.2 as decoded by netft-cpp `src/status.cpp`).
const NETFT_BITS: &[(u32, &str)] = &[
    (0x8000_0000, "error_summary"),
    (0x4000_0000, "cpu_ram_error"),
    (0x2000_0000, "digital_board_error"),
    (0x1000_0000, "analog_board_error"),
    (0x0800_0000, "serial_link_error"),
    (0x0400_0000, "program_memory_error"),
    (0x0200_0000, "halted_configuration_error"),
    (0x0100_0000, "settings_validation_error"),
    (0x0080_0000, "configuration_incompatible_with_calibration"),
    (0x0040_0000, "network_failure"),
    (0x0020_0000, "can_error"),
    (0x0010_0000, "rdt_error"),
    (0x0008_0000, "ethernet_ip_failure"),
    (0x0004_0000, "devicenet_failure"),
    (0x0002_0000, "saturation_or_adc_error"),
    (0x0001_0000, "monitor_condition_latched"),
    (0x0000_4000, "watchdog_timeout"),
    (0x0000_2000, "stack_check"),
    (0x0000_1000, "serial_eeprom"),
    (0x0000_0800, "serial_flash"),
    (0x0000_0400, "analog_board_watchdog"),
    (0x0000_0200, "excitation_current_high"),
    (0x0000_0100, "excitation_current_low"),
    (0x0000_0080, "artificial_ground_out_of_range"),
    (0x0000_0040, "analog_supply_high"),
    (0x0000_0020, "analog_supply_low"),
    (0x0000_0010, "serial_data_unavailable"),
    (0x0000_0008, "reference_voltage_or_power"),
    (0x0000_0004, "internal_temperature"),
    (0x0000_0002, "http_failure"),
];

/// Ethernet Axia status bits (Axia manual Table 8.4).
const AXIA_BITS: &[(u32, &str)] = &[
    (1 << 31, "any_error"),
    (1 << 30, "ft_out_of_range"),
    (1 << 29, "calibration_checksum_error"),
    (1 << 28, "simulated_error"),
    (1 << 27, "gage_out_of_range"),
    (1 << 7, "calibration_not_accessible"),
    (1 << 5, "other_error"),
    (1 << 3, "busy"),
    (1 << 2, "broken_gage"),
    (1 << 1, "supply_voltage"),
    (1 << 0, "temperature"),
];

/// Net F/T's "summary + monitor condition latched": a user threshold was crossed at some
/// time and latched; the measurement itself is still valid.
pub const NETFT_LATCHED_MONITOR: u32 = 0x8001_0000;
/// The status bits the Net F/T emulator sets on saturation.
pub const NETFT_SATURATION: u32 = 0x8002_0000;
/// The status bits the Axia sets on saturation ("F/T out of range" + "any error").
pub const AXIA_SATURATION: u32 = 0xC000_0000;

/// Iterator over the names of the set bits of a status word (no allocation).
#[derive(Debug, Clone)]
pub struct StatusFlags {
    table: &'static [(u32, &'static str)],
    status: u32,
}

impl Iterator for StatusFlags {
    type Item = &'static str;
    fn next(&mut self) -> Option<&'static str> {
        while let Some((&(mask, name), rest)) = self.table.split_first() {
            self.table = rest;
            if self.status & mask != 0 {
                return Some(name);
            }
        }
        None
    }
}

/// How bad a status word is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StatusClass {
    /// 0: all good.
    Clean,
    /// Net F/T 0x80010000 exactly (latched monitor condition).
    Warning,
    /// Anything else non-zero.
    Error,
}

impl SensorModel {
    /// The named flags set in `status` under this model's bit map; unnamed bits are skipped
    /// (they stay visible in the raw word).
    pub(crate) fn status_flags(self, status: u32) -> StatusFlags {
        let table = match self {
            SensorModel::NetFt => NETFT_BITS,
            SensorModel::Axia => AXIA_BITS,
        };
        StatusFlags { table, status }
    }

    /// Clean, warning or error. Only the Net F/T has a warning value (0x80010000, as
    /// netft-cpp and netft-docs treat it); any non-zero Axia status is an error.
    pub(crate) fn classify_status(self, status: u32) -> StatusClass {
        match (self, status) {
            (_, 0) => StatusClass::Clean,
            (SensorModel::NetFt, NETFT_LATCHED_MONITOR) => StatusClass::Warning,
            _ => StatusClass::Error,
        }
    }

    /// The status word a saturated channel produces.
    pub(crate) fn saturation_status(self) -> u32 {
        match self {
            SensorModel::NetFt => NETFT_SATURATION,
            SensorModel::Axia => AXIA_SATURATION,
        }
    }
}

/// Classification of one rdt_sequence step by the unsigned wrapping difference.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SequenceStep {
    /// Difference 0.
    Duplicate,
    /// Difference 1 (including 0xFFFF_FFFF → 0).
    Contiguous,
    /// Difference 2..2^31: `lost` = difference − 1 records never arrived.
    Gap { lost: u32 },
    /// Difference ≥ 2^31: an older record arriving late.
    OutOfOrder,
}

/// Classifies `cur` against the previous accepted `prev` (netft-cpp's rule).
pub(crate) fn classify_sequence(prev: u32, cur: u32) -> SequenceStep {
    match cur.wrapping_sub(prev) {
        0 => SequenceStep::Duplicate,
        1 => SequenceStep::Contiguous,
        d if d < 1 << 31 => SequenceStep::Gap { lost: d - 1 },
        _ => SequenceStep::OutOfOrder,
    }
}

/// What the tracker decided about one record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Verdict {
    /// The rdt_sequence step (first record of a stream: `Contiguous` or `Gap`).
    pub step: SequenceStep,
    /// False for duplicates, out-of-order and suspect records: do not use their values.
    pub accept: bool,
    /// A forward jump larger than the time since the previous accepted record allows
    /// (see [`HealthConfig::max_rate_hz`]): not counted as lost, not used, and the expected
    /// sequence does not move. `step` is the `Gap` the jump would have been.
    pub suspect: bool,
    /// False when ft_sequence did not advance (stall, or backward jump): the values are
    /// not a new measurement.
    pub new_measurement: bool,
    /// This record showed a device restart (ft_sequence fell to a low value).
    pub device_restart: bool,
}

/// Rules for [`usable`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UsabilityPolicy {
    /// Status bit map.
    pub model: SensorModel,
    /// A sample older than this is stale (default 20 ms: under two 12 ms RSI cycles).
    pub stale_after_ns: Nanos,
    /// Whether Net F/T 0x80010000 (latched monitor condition) is usable. Default true: the
    /// latch records that a *user-configured threshold* was crossed at some point; the
    /// gauges, ADC and calibration are fine, so the value is a valid measurement. forcegate
    /// has its own force limits, and the warning stays visible in `last_status`.
    pub accept_latched_monitor: bool,
}

impl Default for UsabilityPolicy {
    fn default() -> Self {
        UsabilityPolicy {
            model: SensorModel::NetFt,
            stale_after_ns: Nanos::from_millis(20),
            accept_latched_monitor: true,
        }
    }
}

impl UsabilityPolicy {
    /// Whether a record with this status may be used for control.
    pub(crate) fn status_ok(&self, status: u32) -> bool {
        match self.model.classify_status(status) {
            StatusClass::Clean => true,
            StatusClass::Warning => self.accept_latched_monitor,
            StatusClass::Error => false,
        }
    }
}

/// A sample is usable only when fresh (age ≤ `stale_after_ns` at `now`), status-clean
/// per the policy and all six values finite — the definition. An ft_sequence
/// stall (a frozen sensor, or a device or emulator that never advances ft_sequence)
/// is counted and shown (`ft_stalls`, `ft_stalled`) but does not by itself make the
/// value unusable: a robot at rest against a noise-free sensor reads constant values
/// too, and refusing them would stall the tare and the law for good.
pub fn usable(now: Mono, sample: &Sample, _ft_stalled: bool, policy: &UsabilityPolicy) -> bool {
    let age = now.saturating_since(sample.t_ns);
    age <= policy.stale_after_ns && policy.status_ok(sample.status) && sample.wrench.is_finite()
}

/// Stream health tracker settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HealthConfig {
    /// Usability rule (model, staleness).
    pub policy: UsabilityPolicy,
    /// Window of the rate estimate (default 250 ms).
    pub rate_window_ns: Nanos,
    /// The fastest any genuine stream can advance rdt_sequence, records/s (default
    /// [`DEFAULT_MAX_RATE_HZ`]: above the Net F/T's 7000 Hz and the Axia's 7912 Hz). A
    /// forward jump larger than `elapsed × max_rate_hz + suspect_margin` since the previous
    /// accepted record is *suspect*: one forged or corrupted record with a huge
    /// rdt_sequence must not make every genuine record after it "out of order".
    pub max_rate_hz: f64,
    /// Records a jump may exceed the time-based allowance by (default
    /// [`DEFAULT_SUSPECT_MARGIN`]). Why a margin: arrival times are taken when the client
    /// reads the socket, so the previous record may have waited in the receive queue
    /// (a descheduled task); 1000 records are 140 ms of queueing at 7 kHz.
    pub suspect_margin: u32,
}

/// Default of [`HealthConfig::max_rate_hz`].
pub const DEFAULT_MAX_RATE_HZ: f64 = 8000.0;
/// Default of [`HealthConfig::suspect_margin`].
pub const DEFAULT_SUSPECT_MARGIN: u32 = 1000;

impl Default for HealthConfig {
    fn default() -> Self {
        HealthConfig {
            policy: UsabilityPolicy::default(),
            rate_window_ns: Nanos::from_millis(250),
            max_rate_hz: DEFAULT_MAX_RATE_HZ,
            suspect_margin: DEFAULT_SUSPECT_MARGIN,
        }
    }
}

impl HealthConfig {
    /// The largest forward rdt_sequence step (records) that is plausible `elapsed_ns`
    /// after the previous accepted record.
    pub(crate) fn max_plausible_step(&self, elapsed: Nanos) -> u64 {
        let rate = if self.max_rate_hz.is_finite() && self.max_rate_hz > 0.0 {
            self.max_rate_hz
        } else {
            DEFAULT_MAX_RATE_HZ
        };
        // f64 → u64 saturates; a day at 8 kHz is 7e8, far inside both types.
        let by_time = (elapsed.as_ns() as f64 * rate / 1e9).ceil() as u64;
        by_time.saturating_add(u64::from(self.suspect_margin))
    }
}

/// A plain copy of the health counters at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct HealthSnapshot {
    /// Records decoded (including duplicates, out-of-order and suspect ones).
    pub received: u64,
    /// Records never received (sum of gap sizes).
    pub lost: u64,
    pub duplicates: u64,
    pub out_of_order: u64,
    /// Records whose forward rdt_sequence jump exceeded what the elapsed time allows
    /// (forged or corrupted): not used, not counted as lost.
    pub suspect: u64,
    /// Times a run of consecutive out-of-order / suspect records made the client reset
    /// its sequence tracking and restart the stream.
    pub resyncs: u64,
    /// Datagrams that did not decode.
    pub malformed: u64,
    /// Episodes of an unchanged ft_sequence.
    pub ft_stalls: u64,
    /// ft_sequence went backward (not to a low value).
    pub ft_backward: u64,
    /// ft_sequence jumped to a low value after a higher one (sensor rebooted).
    pub device_restarts: u64,
    /// Accepted records whose status was a warning / an error.
    pub status_warnings: u64,
    pub status_errors: u64,
    /// Status word of the newest accepted record.
    pub last_status: u32,
    /// True while the newest accepted record repeated the previous ft_sequence.
    pub ft_stalled: bool,
    /// Age of the newest accepted record at snapshot time; None before the first.
    pub age_ns: Option<Nanos>,
    /// Accepted records per second over the last rate window.
    pub rate_hz: f64,
    /// Times the client re-sent the start command after silence.
    pub reconnects: u64,
    /// Times a new stream was requested (start command sent).
    pub stream_restarts: u64,
    /// Datagrams from an address other than the sensor's (ignored). The gateway's client
    /// socket is connected to the sensor, so the kernel drops those before they are seen:
    /// this stays 0 there and is kept for the probe's JSON and as a defensive check.
    pub foreign: u64,
    /// Receive or send errors "connection refused" (ICMP port unreachable: nothing listens
    /// at the sensor address).
    pub refused: u64,
    /// Decoded records the recorder ring had no room for (dropped, never waited for).
    /// Filled in by the sensor task, which owns the ring.
    pub recorder_dropped: u64,
}

/// An ft_sequence below this after a backward jump counts as a device restart (≈9 s at
/// 7 kHz after power-up); a backward jump landing higher is just "backward".
pub const FT_RESTART_LOW: u32 = 1 << 16;
/// After a restart command, a first record with rdt_sequence ≤ this starts the new stream.
pub const NEW_STREAM_WINDOW: u32 = 4096;

/// The tracker. Feed it every decoded record and every malformed datagram.
#[derive(Debug, Clone)]
pub struct StreamHealth {
    config: HealthConfig,
    snap: HealthSnapshot,
    prev_rdt: Option<u32>,
    /// Start commands sent whose new stream has not been seen yet. A count, not a flag:
    /// a re-send can leave before the stream the previous one started is seen, and then
    /// two new streams (both from 1) follow each other.
    pending_restarts: u32,
    prev_ft: Option<u32>,
    last_rx_ns: Option<Mono>,
    window_start_ns: Option<Mono>,
    window_count: u64,
}

impl StreamHealth {
    /// A tracker with no history.
    pub fn new(config: HealthConfig) -> StreamHealth {
        StreamHealth {
            config,
            snap: HealthSnapshot::default(),
            prev_rdt: None,
            pending_restarts: 0,
            prev_ft: None,
            last_rx_ns: None,
            window_start_ns: None,
            window_count: 0,
        }
    }

    /// The settings.
    pub fn config(&self) -> &HealthConfig {
        &self.config
    }

    /// Call when a start command has been sent: the sensor restarts rdt_sequence at 1.
    /// The first record with rdt_sequence in 1..=[`NEW_STREAM_WINDOW`] and a newer
    /// ft_sequence (or a device restart) then starts the new stream (records before it in
    /// that stream count as lost). A record that instead continues the old stream (a late
    /// datagram, or the command was lost) is classified against the old stream, and so is
    /// a replayed old record (its ft_sequence is not new).
    pub fn on_stream_restart(&mut self) {
        self.pending_restarts = self.pending_restarts.saturating_add(1);
        self.snap.stream_restarts += 1;
    }

    /// Call when the start command was re-sent because the sensor went silent.
    pub fn on_reconnect(&mut self) {
        self.snap.reconnects += 1;
    }

    /// Call for every datagram from an address other than the sensor's.
    pub(crate) fn on_foreign(&mut self) {
        self.snap.foreign += 1;
    }

    /// Call for every datagram that did not decode.
    pub fn on_malformed(&mut self) {
        self.snap.malformed += 1;
    }

    /// Call for every "connection refused" from the socket.
    pub(crate) fn on_refused(&mut self) {
        self.snap.refused += 1;
    }

    /// Forgets the expected rdt_sequence (the ft_sequence watch and the counters stay):
    /// the next record is taken as the start of a stream. Called, with a re-sent start
    /// command, after a run of out-of-order or suspect records: whatever set the
    /// expectation (a forged record within the margin, a device that renumbered its
    /// stream) is no longer trusted.
    pub(crate) fn reset_sequence(&mut self) {
        self.prev_rdt = None;
        self.snap.resyncs += 1;
    }

    /// Classifies one record received at `now` and updates the counters.
    pub fn on_record(&mut self, now: Mono, rec: &Record) -> Verdict {
        self.snap.received += 1;
        let seq = rec.rdt_sequence;
        // After a restart command a small rdt_sequence may start the new stream, or be the
        // old stream going on (a datagram in flight, or the command was lost during an
        // outage). Take the reading that implies fewer lost records; ties go to the new
        // stream.
        let continues_old = self
            .prev_rdt
            .is_some_and(|p| match classify_sequence(p, seq) {
                SequenceStep::Contiguous => seq != 1,
                SequenceStep::Gap { lost } => lost < seq.saturating_sub(1),
                SequenceStep::Duplicate | SequenceStep::OutOfOrder => false,
            });
        // A new stream's records are new measurements: a replayed or duplicated old record
        // (same or older ft_sequence, and not a device restart) is not its start.
        let ft_fresh = self.prev_ft.is_none_or(|p| {
            let d = rec.ft_sequence.wrapping_sub(p);
            (d != 0 && d < 1 << 31) || rec.ft_sequence < FT_RESTART_LOW
        });
        let new_stream = (1..=NEW_STREAM_WINDOW).contains(&seq) && !continues_old && ft_fresh;
        let (step, compared) = match self.prev_rdt {
            Some(prev) if !(self.pending_restarts > 0 && new_stream) => {
                (classify_sequence(prev, seq), true)
            }
            // First record ever, or the first of a requested new stream.
            _ => {
                if new_stream {
                    self.pending_restarts = self.pending_restarts.saturating_sub(1);
                    (classify_sequence(0, seq), false)
                } else {
                    // Joined a stream in progress (no restart seen): nothing to compare.
                    (SequenceStep::Contiguous, false)
                }
            }
        };
        // Only a step measured against an accepted record can be implausible; the first
        // record of a new stream is bounded by NEW_STREAM_WINDOW already.
        let suspect = match (step, compared, self.last_rx_ns) {
            (SequenceStep::Gap { lost }, true, Some(t)) => {
                u64::from(lost) + 1 > self.config.max_plausible_step(now.saturating_since(t))
            }
            _ => false,
        };
        let accept = match step {
            _ if suspect => {
                self.snap.suspect += 1;
                false
            }
            SequenceStep::Duplicate => {
                self.snap.duplicates += 1;
                false
            }
            SequenceStep::OutOfOrder => {
                self.snap.out_of_order += 1;
                false
            }
            SequenceStep::Contiguous => true,
            SequenceStep::Gap { lost } => {
                self.snap.lost += u64::from(lost);
                true
            }
        };
        if !accept {
            return Verdict {
                step,
                accept,
                suspect,
                new_measurement: false,
                device_restart: false,
            };
        }
        self.prev_rdt = Some(seq);
        let restarts_before = self.snap.device_restarts;
        let new_measurement = self.track_ft(rec.ft_sequence);
        match self.config.policy.model.classify_status(rec.status) {
            StatusClass::Clean => {}
            StatusClass::Warning => self.snap.status_warnings += 1,
            StatusClass::Error => self.snap.status_errors += 1,
        }
        self.snap.last_status = rec.status;
        self.last_rx_ns = Some(now);
        self.count_rate(now);
        Verdict {
            step,
            accept,
            suspect: false,
            new_measurement,
            device_restart: self.snap.device_restarts != restarts_before,
        }
    }

    fn track_ft(&mut self, ft: u32) -> bool {
        let prev = self.prev_ft.replace(ft);
        let Some(prev) = prev else {
            return true;
        };
        let d = ft.wrapping_sub(prev);
        let was_stalled = self.snap.ft_stalled;
        self.snap.ft_stalled = d == 0;
        if d == 0 {
            if !was_stalled {
                self.snap.ft_stalls += 1;
            }
            false
        } else if d >= 1 << 31 {
            if ft < FT_RESTART_LOW {
                // Sensor rebooted: a new, valid measurement series.
                self.snap.device_restarts += 1;
                true
            } else {
                self.snap.ft_backward += 1;
                false
            }
        } else {
            true
        }
    }

    fn count_rate(&mut self, now: Mono) {
        let start = *self.window_start_ns.get_or_insert(now);
        self.window_count += 1;
        let elapsed = now.saturating_since(start);
        if elapsed >= self.config.rate_window_ns && elapsed > Nanos::ZERO {
            self.snap.rate_hz = self.window_count as f64 * 1e9 / elapsed.as_ns() as f64;
            self.window_start_ns = Some(now);
            self.window_count = 0;
        }
    }

    /// Time of the newest accepted record.
    pub fn last_rx_ns(&self) -> Option<Mono> {
        self.last_rx_ns
    }

    /// The counters at `now`; the rate decays towards 0 while nothing arrives.
    pub fn snapshot(&self, now: Mono) -> HealthSnapshot {
        let mut s = self.snap;
        s.age_ns = self.last_rx_ns.map(|t| now.saturating_since(t));
        if let Some(start) = self.window_start_ns {
            let elapsed = now.saturating_since(start);
            if elapsed >= self.config.rate_window_ns && elapsed > Nanos::ZERO {
                s.rate_hz = self.window_count as f64 * 1e9 / elapsed.as_ns() as f64;
            }
        }
        s
    }

    /// [`usable`] with this tracker's policy and current stall state.
    pub fn usable(&self, now: Mono, sample: &Sample) -> bool {
        usable(now, sample, self.snap.ft_stalled, &self.config.policy)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ft::Wrench;

    fn rec(rdt: u32, ft: u32) -> Record {
        Record {
            rdt_sequence: rdt,
            ft_sequence: ft,
            ..Record::default()
        }
    }

    fn feed(h: &mut StreamHealth, pairs: &[(u32, u32)]) -> Vec<Verdict> {
        pairs
            .iter()
            .enumerate()
            .map(|(i, &(r, f))| h.on_record(Mono::from_ns(i as u64 * 1_000_000), &rec(r, f)))
            .collect()
    }

    #[test]
    fn classification_boundaries() {
        assert_eq!(classify_sequence(5, 5), SequenceStep::Duplicate);
        assert_eq!(classify_sequence(5, 6), SequenceStep::Contiguous);
        assert_eq!(classify_sequence(5, 8), SequenceStep::Gap { lost: 2 });
        assert_eq!(classify_sequence(0xFFFF_FFFF, 0), SequenceStep::Contiguous);
        assert_eq!(
            classify_sequence(0xFFFF_FFFE, 1),
            SequenceStep::Gap { lost: 2 }
        );
        assert_eq!(classify_sequence(0, 0xFFFF_FFFF), SequenceStep::OutOfOrder);
        assert_eq!(classify_sequence(0, 1 << 31), SequenceStep::OutOfOrder);
        assert_eq!(
            classify_sequence(0, (1 << 31) - 1),
            SequenceStep::Gap {
                lost: (1 << 31) - 2
            }
        );
    }

    #[test]
    fn gap_dup_out_of_order() {
        let mut h = StreamHealth::new(HealthConfig::default());
        h.on_stream_restart();
        let v = feed(
            &mut h,
            &[(1, 10), (2, 11), (5, 14), (5, 14), (4, 13), (6, 15)],
        );
        assert!(v[0].accept && v[1].accept && v[2].accept);
        assert!(!v[3].accept && !v[4].accept && v[5].accept);
        let s = h.snapshot(Mono::from_ns(10_000_000));
        assert_eq!(
            (s.received, s.lost, s.duplicates, s.out_of_order),
            (6, 2, 1, 1)
        );
    }

    #[test]
    fn new_stream_counts_missing_first_records() {
        let mut h = StreamHealth::new(HealthConfig::default());
        h.on_stream_restart();
        feed(&mut h, &[(3, 100)]);
        assert_eq!(h.snapshot(Mono::from_ns(0)).lost, 2);
    }

    #[test]
    fn out_of_order_across_wrap() {
        let mut h = StreamHealth::new(HealthConfig::default());
        // join a stream in progress right before the wrap
        let v = feed(
            &mut h,
            &[
                (0xFFFF_FFFE, 1),
                (0xFFFF_FFFF, 2),
                (0, 3),
                (0xFFFF_FFFF, 2),
                (2, 5),
            ],
        );
        assert!(v[2].accept, "wrap to 0 is contiguous");
        assert!(!v[3].accept);
        let s = h.snapshot(Mono::from_ns(0));
        assert_eq!((s.out_of_order, s.lost, s.duplicates), (1, 1, 0));
    }

    #[test]
    fn restart_resets_expectation_and_late_old_record() {
        let mut h = StreamHealth::new(HealthConfig::default());
        h.on_stream_restart();
        feed(&mut h, &[(1, 10), (2, 11), (3, 12)]);
        h.on_stream_restart();
        // a late record of the old stream, then the new stream from 1
        let v = feed(&mut h, &[(4, 13), (1, 14), (2, 15)]);
        assert!(v.iter().all(|v| v.accept));
        let s = h.snapshot(Mono::from_ns(0));
        assert_eq!((s.lost, s.out_of_order, s.duplicates), (0, 0, 0));
        assert_eq!(s.stream_restarts, 2);
    }

    #[test]
    fn two_start_commands_in_flight_give_two_new_streams() {
        // A re-send left before the stream the first command started was seen: the device
        // streams 1, 2, 3 and then, for the second command, 1, 2, 3 again.
        let mut h = StreamHealth::new(HealthConfig::default());
        h.on_stream_restart();
        feed(&mut h, &[(1, 10), (2, 11), (3, 12)]);
        h.on_stream_restart();
        h.on_stream_restart();
        let v = feed(
            &mut h,
            &[(4, 13), (1, 14), (2, 15), (1, 16), (2, 17), (3, 18)],
        );
        assert!(v.iter().all(|v| v.accept), "{v:?}");
        let s = h.snapshot(Mono::from_ns(0));
        assert_eq!((s.out_of_order, s.duplicates, s.lost), (0, 0, 0));
    }

    #[test]
    fn outage_with_lost_restart_commands_counts_the_real_gap() {
        let mut h = StreamHealth::new(HealthConfig::default());
        h.on_stream_restart();
        feed(&mut h, &[(1, 10), (50, 59)]);
        h.on_stream_restart(); // re-sent during the outage, never arrived
        h.on_stream_restart();
        feed(&mut h, &[(450, 459), (451, 460)]);
        assert_eq!(h.snapshot(Mono::from_ns(0)).lost, 48 + 399);
        // the next real restart is still recognised
        h.on_stream_restart();
        let v = feed(&mut h, &[(1, 470)]);
        assert!(v[0].accept);
        assert_eq!(h.snapshot(Mono::from_ns(0)).lost, 48 + 399);
    }

    #[test]
    fn restart_command_lost_old_stream_continues() {
        let mut h = StreamHealth::new(HealthConfig::default());
        h.on_stream_restart();
        feed(&mut h, &[(5000, 10), (5001, 11)]);
        h.on_stream_restart();
        feed(&mut h, &[(5010, 20)]);
        assert_eq!(h.snapshot(Mono::from_ns(0)).lost, 8);
    }

    #[test]
    fn an_implausible_forward_jump_is_suspect_and_does_not_move_the_expectation() {
        let mut h = StreamHealth::new(HealthConfig::default());
        h.on_stream_restart();
        // 1 kHz; one record claims rdt_sequence 2^30 one millisecond after record 10.
        let t = |i: u64| i * 1_000_000;
        for i in 1..=10u32 {
            assert!(
                h.on_record(Mono::from_ns(t(u64::from(i))), &rec(i, i))
                    .accept
            );
        }
        let v = h.on_record(Mono::from_ns(t(11)), &rec(1 << 30, 11));
        assert!(v.suspect && !v.accept, "{v:?}");
        assert_eq!(
            v.step,
            SequenceStep::Gap {
                lost: (1 << 30) - 11
            }
        );
        for i in 11..=20u32 {
            let v = h.on_record(Mono::from_ns(t(u64::from(i) + 1)), &rec(i, i + 1));
            assert!(v.accept && v.step == SequenceStep::Contiguous, "{i}: {v:?}");
        }
        let s = h.snapshot(Mono::from_ns(t(21)));
        assert_eq!((s.suspect, s.out_of_order, s.lost), (1, 0, 0));
        assert_eq!(s.received, 21);
    }

    #[test]
    fn a_long_gap_after_a_long_silence_is_plausible() {
        let cfg = HealthConfig::default();
        let mut h = StreamHealth::new(cfg);
        h.on_stream_restart();
        h.on_record(Mono::from_ns(0), &rec(1, 1));
        // 1.2 s of silence at 1 kHz: 1,200 records lost, well inside 1.2 s × 8 kHz.
        let v = h.on_record(Mono::from_ns(1_200_000_000), &rec(1202, 1202));
        assert!(v.accept && !v.suspect, "{v:?}");
        assert_eq!(h.snapshot(Mono::from_ns(0)).lost, 1200);
        // The allowance is time × rate + margin, exactly.
        assert_eq!(
            cfg.max_plausible_step(Nanos::from_ns(0)),
            u64::from(DEFAULT_SUSPECT_MARGIN)
        );
        assert_eq!(
            cfg.max_plausible_step(Nanos::from_ns(1_000_000_000)),
            8000 + u64::from(DEFAULT_SUSPECT_MARGIN)
        );
        let mut h = StreamHealth::new(cfg);
        h.on_record(Mono::from_ns(0), &rec(1, 1));
        let limit = cfg.max_plausible_step(Nanos::from_ns(1_000_000)) as u32;
        assert!(
            h.on_record(Mono::from_ns(1_000_000), &rec(1 + limit, 2))
                .accept,
            "at the limit"
        );
        assert!(
            h.on_record(Mono::from_ns(1_000_000), &rec(1 + 2 * limit + 1, 3))
                .suspect,
            "one past it"
        );
    }

    #[test]
    fn reset_sequence_takes_the_next_record_as_a_stream_start() {
        let mut h = StreamHealth::new(HealthConfig::default());
        h.on_stream_restart();
        feed(&mut h, &[(1, 1), (2, 2), (900, 3)]); // 900: inside the margin, accepted
        assert!(
            !h.on_record(Mono::from_ns(0), &rec(3, 4)).accept,
            "genuine 3 now out of order"
        );
        h.reset_sequence();
        let v = h.on_record(Mono::from_ns(0), &rec(4, 5));
        assert!(v.accept, "{v:?}");
        assert!(h.on_record(Mono::from_ns(0), &rec(5, 6)).accept);
        assert_eq!(h.snapshot(Mono::from_ns(0)).resyncs, 1);
    }

    #[test]
    fn ft_stall_backward_and_device_restart() {
        let mut h = StreamHealth::new(HealthConfig::default());
        h.on_stream_restart();
        let v = feed(
            &mut h,
            &[
                (1, 1_000_000),
                (2, 1_000_000), // stall
                (3, 1_000_000), // same episode
                (4, 1_000_001),
                (5, 900_000), // backward (still high)
                (6, 900_001),
                (7, 12), // device restart
                (8, 13),
            ],
        );
        let nm: Vec<bool> = v.iter().map(|v| v.new_measurement).collect();
        assert_eq!(nm, [true, false, false, true, false, true, true, true]);
        let s = h.snapshot(Mono::from_ns(0));
        assert_eq!((s.ft_stalls, s.ft_backward, s.device_restarts), (1, 1, 1));
        assert!(!s.ft_stalled);
    }

    #[test]
    fn ft_wrap_is_not_backward() {
        let mut h = StreamHealth::new(HealthConfig::default());
        let v = feed(&mut h, &[(1, u32::MAX), (2, 0), (3, 1)]);
        assert!(v.iter().all(|v| v.new_measurement));
        let s = h.snapshot(Mono::from_ns(0));
        assert_eq!((s.ft_backward, s.device_restarts), (0, 0));
    }

    #[test]
    fn staleness_and_usable() {
        let policy = UsabilityPolicy::default();
        let mut s = Sample {
            t_ns: Mono::from_ns(1_000_000_000),
            ..Sample::default()
        };
        assert!(usable(Mono::from_ns(1_000_000_000), &s, false, &policy));
        assert!(usable(Mono::from_ns(1_020_000_000), &s, false, &policy));
        assert!(
            !usable(Mono::from_ns(1_020_000_001), &s, false, &policy),
            "stale"
        );
        // A stall is reported in the health, not a reason to refuse the value.
        assert!(
            usable(Mono::from_ns(1_000_000_000), &s, true, &policy),
            "ft stalled but fresh"
        );
        s.status = NETFT_LATCHED_MONITOR;
        assert!(
            usable(Mono::from_ns(1_000_000_000), &s, false, &policy),
            "warning accepted"
        );
        let strict = UsabilityPolicy {
            accept_latched_monitor: false,
            ..policy
        };
        assert!(!usable(Mono::from_ns(1_000_000_000), &s, false, &strict));
        s.status = 0x8002_0000;
        assert!(!usable(Mono::from_ns(1_000_000_000), &s, false, &policy));
        s.status = 0;
        s.wrench = Wrench::from([0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0]);
        assert!(!usable(Mono::from_ns(1_000_000_000), &s, false, &policy));
    }

    #[test]
    fn age_and_rate() {
        let mut h = StreamHealth::new(HealthConfig::default());
        assert_eq!(h.snapshot(Mono::from_ns(5)).age_ns, None);
        // 1 kHz for 0.5 s
        for i in 0..=500u32 {
            h.on_record(Mono::from_ns(u64::from(i) * 1_000_000), &rec(i + 1, i));
        }
        let s = h.snapshot(Mono::from_ns(500_000_000));
        assert_eq!(s.age_ns, Some(Nanos::from_ns(0)));
        assert!((s.rate_hz - 1000.0).abs() < 10.0, "{}", s.rate_hz);
        // silence: rate decays, age grows
        let s = h.snapshot(Mono::from_ns(2_000_000_000));
        assert_eq!(s.age_ns, Some(Nanos::from_ns(1_500_000_000)));
        assert!(s.rate_hz < 1.0, "{}", s.rate_hz);
    }

    #[test]
    fn netft_status_map() {
        let names: Vec<&str> = SensorModel::NetFt.status_flags(0x8001_0000).collect();
        assert_eq!(names, ["error_summary", "monitor_condition_latched"]);
        let names: Vec<&str> = SensorModel::NetFt.status_flags(0x8002_0004).collect();
        assert_eq!(
            names,
            [
                "error_summary",
                "saturation_or_adc_error",
                "internal_temperature"
            ]
        );
        assert_eq!(SensorModel::NetFt.status_flags(0).count(), 0);
        assert_eq!(SensorModel::NetFt.classify_status(0), StatusClass::Clean);
        assert_eq!(
            SensorModel::NetFt.classify_status(0x8001_0000),
            StatusClass::Warning
        );
        assert_eq!(
            SensorModel::NetFt.classify_status(0x8001_0004),
            StatusClass::Error
        );
    }

    #[test]
    fn axia_status_map() {
        // manual example: 0x80000005 = temperature + broken gage + any error
        let names: Vec<&str> = SensorModel::Axia.status_flags(0x8000_0005).collect();
        assert_eq!(names, ["any_error", "broken_gage", "temperature"]);
        assert_eq!(
            SensorModel::Axia.classify_status(0x8001_0000),
            StatusClass::Error,
            "no warning value on the Axia"
        );
        assert_eq!("axia".parse::<SensorModel>(), Ok(SensorModel::Axia));
        assert!("gamma".parse::<SensorModel>().is_err());
    }

    #[test]
    fn malformed_and_status_counters() {
        let mut h = StreamHealth::new(HealthConfig::default());
        h.on_malformed();
        h.on_record(
            Mono::ZERO,
            &Record {
                rdt_sequence: 1,
                status: 0x8002_0000,
                ..Record::default()
            },
        );
        let s = h.snapshot(Mono::from_ns(0));
        assert_eq!(
            (s.malformed, s.status_errors, s.last_status),
            (1, 1, 0x8002_0000)
        );
    }

    proptest::proptest! {
        #[test]
        fn arbitrary_streams_keep_accounts(
            recs in proptest::collection::vec((proptest::num::u32::ANY, proptest::num::u32::ANY, 0u8..8), 0..200)
        ) {
            let mut h = StreamHealth::new(HealthConfig::default());
            let mut accepted = 0u64;
            for (i, &(rdt, ft, op)) in recs.iter().enumerate() {
                match op {
                    0 => h.on_stream_restart(),
                    1 => h.on_malformed(),
                    _ => {}
                }
                if h.on_record(Mono::from_ns(i as u64), &rec(rdt, ft)).accept {
                    accepted += 1;
                }
            }
            let s = h.snapshot(Mono::from_ns(u64::MAX));
            proptest::prop_assert_eq!(s.received, recs.len() as u64);
            proptest::prop_assert_eq!(
                accepted + s.duplicates + s.out_of_order + s.suspect,
                s.received
            );
        }
    }
}
