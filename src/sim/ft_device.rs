//! Sans-IO model of an ATI Net F/T (or Axia) box speaking RDT, for the emulator and tests.
//!
//! Modelled after the manuals: one client at a time (a start command from anyone takes the
//! stream over), real-time (one record per datagram) and buffered (N per datagram) modes,
//! sample_count, stop, software bias, threshold-latch reset, rdt_sequence from 1 per
//! request, ft_sequence at the internal rate from power-up (never reset by requests),
//! saturation at a count limit, seeded Gaussian noise, an offset, and injectable faults.
//!
//! Assumption (not confirmed by the manuals): "any new command overrides the previous
//! ones" is taken literally, so 0x0041 and 0x0042 end a running stream. A client that
//! restarts streaming after biasing (as netft-cpp does) works either way.
//!
//! The true wrench comes from outside through a closure because a simulated world drives it.
use crate::ft::Wrench;
use crate::ft::health::{NETFT_LATCHED_MONITOR, SensorModel};
use crate::ft::rdt::{Calibration, Command, MAX_RECORDS_PER_DATAGRAM, RdtError, Record, Request};
use crate::sim::noise::Gaussian;
use crate::time::{Mono, Nanos};

/// Errors of the device model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DeviceError {
    /// Configuration values are out of range: every one of them, in key order.
    #[error("ft device config: {}", .0.iter().map(ToString::to_string).collect::<Vec<_>>().join("; "))]
    BadConfig(Vec<OutOfRange>),
}

/// One configuration value out of its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("`{key}` = {value} is out of range ({expected})")]
pub struct OutOfRange {
    /// Parameter name.
    pub key: &'static str,
    /// The rejected value.
    pub value: f64,
    /// What is allowed.
    pub expected: &'static str,
}

/// Emulated device settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeviceConfig {
    /// Status bit map used for saturation and the monitor latch.
    pub model: SensorModel,
    /// Counts per N and per N·m.
    pub calibration: Calibration,
    /// RDT output rate, 1..=7000 Hz.
    pub output_rate_hz: u32,
    /// Internal sample rate driving ft_sequence (7000 Hz on the Net F/T).
    pub internal_rate_hz: u32,
    /// Records per datagram in buffered mode (RDT buffer size), 1..=40.
    pub records_per_packet: u32,
    /// Standard deviation of the Gaussian noise on each force channel, N.
    pub noise_force_n: f64,
    /// Standard deviation of the Gaussian noise on each torque channel, N·m.
    pub noise_torque_nm: f64,
    /// Constant offset added to the true wrench (an unbiased sensor never reads zero).
    pub offset: Wrench,
    /// Largest magnitude in counts a raw channel can report; beyond it the value is clamped
    /// and the saturation status bit set.
    pub count_limit: i32,
    /// ft_sequence at power-up (lets tests start right before the 2^32 wrap).
    pub initial_ft_sequence: u32,
}

impl Default for DeviceConfig {
    fn default() -> Self {
        DeviceConfig {
            model: SensorModel::NetFt,
            calibration: Calibration::default(),
            output_rate_hz: 1000,
            internal_rate_hz: 7000,
            records_per_packet: 10,
            noise_force_n: 0.0,
            noise_torque_nm: 0.0,
            offset: Wrench::ZERO,
            count_limit: i32::MAX,
            initial_ft_sequence: 0,
        }
    }
}

impl DeviceConfig {
    /// Checks every range; the error lists every value out of its range.
    pub fn validate(&self) -> Result<(), DeviceError> {
        let mut found = Vec::new();
        let mut bad = |key, value: f64, expected| {
            found.push(OutOfRange {
                key,
                value,
                expected,
            })
        };
        if !(1..=7000).contains(&self.output_rate_hz) {
            bad("output_rate_hz", self.output_rate_hz.into(), "1..=7000");
        }
        if self.internal_rate_hz == 0 {
            bad("internal_rate_hz", 0.0, "> 0");
        }
        if !(1..=MAX_RECORDS_PER_DATAGRAM as u32).contains(&self.records_per_packet) {
            bad(
                "records_per_packet",
                self.records_per_packet.into(),
                "1..=40",
            );
        }
        for (key, v) in [
            ("noise_force_n", self.noise_force_n),
            ("noise_torque_nm", self.noise_torque_nm),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                bad(key, v, "finite, >= 0");
            }
        }
        if Calibration::new(
            self.calibration.counts_per_force,
            self.calibration.counts_per_torque,
        )
        .is_err()
        {
            bad(
                "calibration",
                self.calibration
                    .counts_per_force
                    .min(self.calibration.counts_per_torque),
                "positive, finite",
            );
        }
        if !self.offset.is_finite() {
            bad("offset", f64::NAN, "finite");
        }
        if self.count_limit <= 0 {
            bad("count_limit", self.count_limit.into(), "> 0");
        }
        if found.is_empty() {
            Ok(())
        } else {
            Err(DeviceError::BadConfig(found))
        }
    }
}

/// Faults the emulator can be told to show; durations start at injection time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fault {
    /// Drop this fraction (0..=1) of records from now on (0 ends it). rdt_sequence still
    /// advances for dropped records, as on a lossy link.
    DropFraction(f64),
    /// Link down: send nothing and ignore requests; the stream keeps counting internally.
    Silence {
        /// How long.
        duration_ns: Nanos,
    },
    /// OR `status` into every record's status word.
    StatusError {
        /// Status word reported meanwhile.
        status: u32,
        /// How long.
        duration_ns: Nanos,
    },
    /// ft_sequence and values stop changing (records keep coming with new rdt_sequence).
    Freeze {
        /// How long.
        duration_ns: Nanos,
    },
    /// Device reboot: ft_sequence restarts from 0, bias and latch are lost, the stream
    /// stops until a new start command.
    Restart,
    /// A monitor condition trips and latches (Net F/T 0x80010000) until 0x0041.
    LatchMonitor,
}

/// Counters of what the device did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct DeviceStats {
    /// Requests received.
    pub requests: u64,
    /// Requests that did not decode.
    pub rejected_requests: u64,
    /// Requests ignored because the link was down (silence fault).
    pub ignored_requests: u64,
    /// Records generated.
    pub records_generated: u64,
    /// Records dropped by a fault.
    pub records_dropped: u64,
    /// Datagrams sent.
    pub datagrams: u64,
}

#[derive(Debug, Clone, Copy)]
struct Stream<P> {
    peer: P,
    per_packet: u32,
    sample_count: u32,
    base_ns: Mono,
    base_index: u64,
    next_index: u64,
    rdt_next: u32,
}

/// If the I/O loop fell further behind than this, the schedule restarts at `now` instead of
/// bursting out the backlog (the rdt_sequence stays contiguous).
const MAX_CATCH_UP_NS: Nanos = Nanos::from_millis(1_000);

/// The device; `P` is the peer address type (a `SocketAddr` in the gateway, anything
/// `Copy + Eq` in tests).
#[derive(Debug, Clone)]
pub struct FtDevice<P> {
    config: DeviceConfig,
    rng: Gaussian,
    stream: Option<Stream<P>>,
    epoch_ns: Mono,
    ft_base: u32,
    bias: [i64; 6],
    pending_bias: bool,
    latched: bool,
    drop_fraction: f64,
    silent_until: Mono,
    status_fault: Option<(u32, Mono)>,
    freeze_until: Mono,
    frozen: Option<(u32, [i32; 6])>,
    stats: DeviceStats,
}

impl<P: Copy + Eq> FtDevice<P> {
    /// A device powered up at t = 0 ns; `seed` makes noise and drops reproducible.
    pub fn new(config: DeviceConfig, seed: u64) -> Result<FtDevice<P>, DeviceError> {
        config.validate()?;
        Ok(FtDevice {
            config,
            rng: Gaussian::new(seed),
            stream: None,
            epoch_ns: Mono::ZERO,
            ft_base: config.initial_ft_sequence,
            bias: [0; 6],
            pending_bias: false,
            latched: false,
            drop_fraction: 0.0,
            silent_until: Mono::ZERO,
            status_fault: None,
            freeze_until: Mono::ZERO,
            frozen: None,
            stats: DeviceStats::default(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &DeviceConfig {
        &self.config
    }

    /// What the device did so far.
    pub fn stats(&self) -> DeviceStats {
        self.stats
    }

    /// The client currently streamed to.
    #[cfg(test)]
    pub(crate) fn streaming_to(&self) -> Option<P> {
        self.stream.map(|s| s.peer)
    }

    /// Handles one received request. `Ok(None)`: ignored (link down); `Err`: malformed.
    pub(crate) fn on_request(
        &mut self,
        now: Mono,
        from: P,
        bytes: &[u8],
    ) -> Result<Option<Command>, RdtError> {
        self.stats.requests += 1;
        if now < self.silent_until {
            self.stats.ignored_requests += 1;
            return Ok(None);
        }
        let req = Request::decode(bytes).inspect_err(|_| self.stats.rejected_requests += 1)?;
        self.stream = None; // any new command overrides the previous one
        match req.command {
            Command::Stop => {}
            Command::ResetThresholdLatch => self.latched = false,
            Command::SetSoftwareBias => self.pending_bias = true,
            cmd => {
                let per_packet = if cmd == Command::StartBuffered {
                    self.config.records_per_packet
                } else {
                    1
                };
                self.stream = Some(Stream {
                    peer: from,
                    per_packet,
                    sample_count: req.sample_count,
                    base_ns: now,
                    base_index: 0,
                    next_index: 0,
                    rdt_next: 1,
                });
            }
        }
        Ok(Some(req.command))
    }

    /// Applies a fault at `now`.
    pub fn inject(&mut self, now: Mono, fault: Fault) {
        match fault {
            Fault::DropFraction(f) => self.drop_fraction = if f.is_nan() { 0.0 } else { f },
            Fault::Silence { duration_ns } => self.silent_until = now.saturating_add(duration_ns),
            Fault::StatusError {
                status,
                duration_ns,
            } => self.status_fault = Some((status, now.saturating_add(duration_ns))),
            Fault::Freeze { duration_ns } => {
                self.freeze_until = now.saturating_add(duration_ns);
                self.frozen = None;
            }
            Fault::Restart => {
                self.epoch_ns = now;
                self.ft_base = 0;
                self.stream = None;
                self.bias = [0; 6];
                self.pending_bias = false;
                self.latched = false;
                self.frozen = None;
                self.freeze_until = Mono::ZERO;
            }
            Fault::LatchMonitor => self.latched = true,
        }
    }

    fn record_time(&self, s: &Stream<P>, index: u64) -> Mono {
        let k = u128::from(index.saturating_sub(s.base_index));
        let dt = k * 1_000_000_000 / u128::from(self.config.output_rate_hz);
        s.base_ns
            .saturating_add(Nanos::from_ns(u64::try_from(dt).unwrap_or(u64::MAX)))
    }

    fn group_len(s: &Stream<P>) -> u64 {
        let per = u64::from(s.per_packet);
        if s.sample_count == 0 {
            per
        } else {
            per.min(u64::from(s.sample_count).saturating_sub(s.next_index))
        }
    }

    /// Absolute time the next datagram is due, for the I/O loop to sleep to.
    pub(crate) fn next_deadline(&self) -> Option<Mono> {
        let s = self.stream.as_ref()?;
        let n = Self::group_len(s).max(1);
        Some(self.record_time(s, s.next_index + n - 1))
    }

    /// Writes the next datagram due at `now` into `out` (cleared first) and returns its
    /// destination and length; `None` when nothing is due. Call until `None`.
    /// `wrench_source(t)` gives the true wrench at a record's sampling time.
    pub fn poll(
        &mut self,
        now: Mono,
        mut wrench_source: impl FnMut(Mono) -> Wrench,
        out: &mut Vec<u8>,
    ) -> Option<(P, usize)> {
        out.clear();
        loop {
            let mut s = self.stream?;
            let n = Self::group_len(&s);
            if n == 0 {
                self.stream = None;
                return None;
            }
            let due = self.record_time(&s, s.next_index + n - 1);
            if due > now {
                return None;
            }
            if now.saturating_since(due) > MAX_CATCH_UP_NS {
                s.base_ns = now;
                s.base_index = s.next_index;
            }
            let mut kept = 0;
            for _ in 0..n {
                let t = self.record_time(&s, s.next_index);
                let rec = self.sample(t, s.rdt_next, &mut wrench_source);
                s.next_index += 1;
                s.rdt_next = s.rdt_next.wrapping_add(1);
                self.stats.records_generated += 1;
                let silent = t < self.silent_until || now < self.silent_until;
                let dropped = silent || self.rng.uniform() < self.drop_fraction;
                if dropped {
                    self.stats.records_dropped += 1;
                } else {
                    out.extend_from_slice(&rec.encode());
                    kept += 1;
                }
            }
            let finished = s.sample_count != 0 && s.next_index >= u64::from(s.sample_count);
            self.stream = if finished { None } else { Some(s) };
            if kept > 0 {
                self.stats.datagrams += 1;
                return Some((s.peer, out.len()));
            }
        }
    }

    fn ft_at(&self, t_ns: Mono) -> u32 {
        let ticks = u128::from(t_ns.saturating_since(self.epoch_ns).as_ns())
            * u128::from(self.config.internal_rate_hz)
            / 1_000_000_000;
        self.ft_base.wrapping_add(ticks as u32)
    }

    fn sample(
        &mut self,
        t_ns: Mono,
        rdt_sequence: u32,
        wrench_source: &mut impl FnMut(Mono) -> Wrench,
    ) -> Record {
        let mut status = 0;
        if self.latched {
            status |= NETFT_LATCHED_MONITOR;
        }
        if let Some((word, until)) = self.status_fault {
            if t_ns < until {
                status |= word;
            } else {
                self.status_fault = None;
            }
        }
        if t_ns < self.freeze_until {
            if let Some((ft_sequence, counts)) = self.frozen {
                return Record {
                    rdt_sequence,
                    ft_sequence,
                    status,
                    counts,
                };
            }
        } else {
            self.frozen = None;
        }
        let truth = wrench_source(t_ns) + self.config.offset;
        let mut counts_f = self.config.calibration.to_counts(&truth);
        let cal = self.config.calibration;
        for (i, c) in counts_f.iter_mut().enumerate() {
            let (std, cpu) = if i < 3 {
                (self.config.noise_force_n, cal.counts_per_force)
            } else {
                (self.config.noise_torque_nm, cal.counts_per_torque)
            };
            if std > 0.0 {
                *c += self.rng.normal() * std * cpu;
            }
        }
        let limit = i64::from(self.config.count_limit);
        let mut saturated = false;
        let raw: [i64; 6] = counts_f.map(|c| {
            // `as` saturates for huge values and maps NaN to 0 (a broken source reads 0).
            let r = c.round() as i64;
            if r.abs() > limit {
                saturated = true;
            }
            r.clamp(-limit, limit)
        });
        if self.pending_bias {
            self.bias = raw;
            self.pending_bias = false;
        }
        let counts: [i32; 6] = std::array::from_fn(|i| {
            let v = raw[i] - self.bias[i];
            i32::try_from(v).unwrap_or_else(|_| {
                saturated = true;
                if v < 0 { i32::MIN } else { i32::MAX }
            })
        });
        if saturated {
            status |= self.config.model.saturation_status();
        }
        let ft_sequence = self.ft_at(t_ns);
        if t_ns < self.freeze_until {
            self.frozen = Some((ft_sequence, counts));
        }
        Record {
            rdt_sequence,
            ft_sequence,
            status,
            counts,
        }
    }
}

#[cfg(test)]
mod tests;
