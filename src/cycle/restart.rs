//! The restart-state record: what a restarted gateway needs to go on answering
//! a running RSI session with exactly the correction the robot applies, as a
//! fixed-size byte record the cycle rewrites in place after every reply
//! (`platform::state_file` maps it from a tmpfs; lockstep keeps it in a `Vec`).
//!
//! Layout: a header (magic, format version) and, at bytes 64 and 512, two slots written in turn,
//! each a seqlock counter (odd while being written), a CRC-32 over counter and payload, and
//! the payload. A process killed in the middle of a write leaves one torn slot
//! (odd counter or bad CRC) and the other, one reply older, intact. The
//! reader takes the newest consistent slot.
//!
//! What decides at start ([`judge`]): no record (the first start after boot;
//! a clean stop clears the record once the controller has been silent for the
//! restart gap) or one of another boot → a normal start; a fresh record of the
//! same config → resume from it; anything else — a record older than the
//! restart gap (a crash or a watchdog kill after a stall: the controller may
//! still be running if its late limit is long), of another config, or
//! unreadable → **fail-stop**: answer nothing until the
//! controller has been silent for the restart gap (its own late limit stops
//! RSI first — the robot stops, it does not move). A first session after
//! such a start costs only that: the robot must begin it after the gap of
//! silence. Sans-IO: bytes and `now` in, a decision out.

use std::net::{IpAddr, Ipv6Addr, SocketAddr};
use std::sync::atomic::{Ordering, fence};

use crate::cycle::StopReason;
use crate::kin::Singularity;
use crate::time::{Mono, Nanos};

/// Bytes of a whole record (header and both slots).
pub const RECORD_LEN: usize = 1024;
const MAGIC: &[u8; 8] = b"FGSTATE\0";
const VERSION: u32 = 2;
const SLOT: usize = 448;
const SLOT_OFFSETS: [usize; 2] = [64, 64 + SLOT];
/// Slot header: seqlock counter (u64), payload CRC (u32), payload length (u32).
const SLOT_HEADER: usize = 16;

/// What a reply of a running session leaves behind for a successor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Snapshot {
    /// Hash of the effective config, controller XML and forcegate version.
    pub config_hash: u64,
    /// The boot it was written in (`platform::state_file::boot_id`).
    pub boot_id: u64,
    /// When it was written (`CLOCK_MONOTONIC`, shared by all processes).
    pub written_ns: Mono,
    /// When the last telegram that continued the run came.
    pub last_rx_ns: Mono,
    /// The controller: IP and port (UDP), or the connection's address (TCP).
    pub peer: SocketAddr,
    /// TCP: a reconnect from the peer's IP continues the session.
    pub tcp: bool,
    /// IPOC of the answered telegram and the run's IPOC step.
    pub last_ipoc: u64,
    /// The run's IPOC step (learnt).
    pub step: u64,
    /// Controller cycles since the session's first telegram.
    pub cycle_index: u64,
    /// The correction in force: the absolute offset of the last reply, X..C.
    pub correction: [f64; 6],
    /// RIst at the session's first telegram.
    pub start_pose: Option<[f64; 6]>,
    /// The sensor bias taken at RSI start (`None`: not tared yet).
    pub bias: Option<[f64; 6]>,
    /// A latched stop.
    pub stop: Option<StopReason>,
    /// The law's contact state.
    pub in_contact: bool,
    /// The law's contact gain in effect (adaptive gains), 0 if none.
    pub gain: f64,
    /// The last run-time setpoint from the telegram.
    pub setpoint: Option<f64>,
    /// The cell the law used — `[c_E N/mm, T_Rob s, T_d s]`, the online
    /// identification's where it had identified them, else the config's — when
    /// it identifies online: a successor goes on with them, since the path may
    /// never stand still again to relearn `c_E` (a resumed surface tracker on the
    /// config's 82 N/mm against a 20 N/mm pad retracted 27 mm and lost contact).
    pub cell: Option<[f64; 3]>,
}

/// Why a record cannot be used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum RecordError {
    /// All zero: never written (a new file).
    #[error("empty")]
    Empty,
    /// Not a forcegate state record, or of another format version.
    #[error("not a forcegate state record (magic or version)")]
    Foreign,
    /// Neither slot is consistent (counter or checksum).
    #[error("no consistent slot (torn or damaged)")]
    Corrupt,
}

/// How a gateway starts, from what its predecessor left.
#[derive(Debug, Clone, PartialEq)]
pub enum Startup {
    /// No session can be running that this process did not see begin.
    Normal,
    /// Continue the recorded session if its controller's next telegram
    /// continues its IPOC; otherwise fail-stop.
    Resume(Box<Snapshot>),
    /// A session may be running that cannot be resumed: answer no telegram
    /// until the controller has been silent for the restart gap.
    FailStop(FailStopReason),
}

/// Why a start is fail-stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FailStopReason {
    /// The state file exists but holds no consistent record.
    Corrupt,

    /// A fresh record of another config (or forcegate version).
    OtherConfig,
    /// A record older than the restart gap: its session may still be running
    /// (a controller with a long late limit), and it cannot be resumed.
    Stale,
    /// A fresh record of a session this config never resumes (relative or
    /// axis corrections, a scripted correction).
    NotResumable,
    /// A fresh record whose next telegram did not continue its IPOC.
    NotContinued,
    /// There is no state file on a fixed port: a restart cannot be told from
    /// a first start.
    NoStateFile,
}

impl FailStopReason {
    /// Why, in words (logs).
    pub fn describe(self) -> &'static str {
        match self {
            FailStopReason::Corrupt => {
                "the state file holds no consistent record (torn, damaged, from the future or beyond this config's limits)"
            }
            FailStopReason::OtherConfig => {
                "its state record is of another config, listen address or forcegate version"
            }
            FailStopReason::Stale => "its state record is older than the restart gap",
            FailStopReason::NotResumable => {
                "a session was running that is never resumed (relative or axis corrections: a HOLDON robot re-applies the last increment while unanswered; a scripted move of identify or identify-payload: its script would start again from its beginning)"
            }
            FailStopReason::NotContinued => {
                "the first telegram after the restart did not continue the recorded session (another source, a new RSI run or an IPOC that does not follow)"
            }
            FailStopReason::NoStateFile => {
                "there is no usable state file (rsi.state_file) to resume from"
            }
        }
    }

    /// A stable name (logs, metrics, recordings).
    pub fn name(self) -> &'static str {
        match self {
            FailStopReason::Corrupt => "corrupt_state",
            FailStopReason::OtherConfig => "other_config",
            FailStopReason::Stale => "stale_state",
            FailStopReason::NotResumable => "not_resumable",
            FailStopReason::NotContinued => "not_continued",
            FailStopReason::NoStateFile => "no_state_file",
        }
    }
}

/// Decides how to start at `now` from the bytes of the state file (empty: no
/// file), boot and config; a record `gap` old or older is stale.
pub fn judge(now: Mono, bytes: &[u8], boot_id: u64, config_hash: u64, gap: Nanos) -> Startup {
    match read(bytes) {
        Err(RecordError::Empty) => Startup::Normal,
        Err(RecordError::Foreign | RecordError::Corrupt) => {
            Startup::FailStop(FailStopReason::Corrupt)
        }
        Ok(s) if s.boot_id != boot_id => Startup::Normal,
        // Written "in the future" of this boot's clock: not trustworthy.
        Ok(s) if s.written_ns > now => Startup::FailStop(FailStopReason::Corrupt),
        Ok(s) if now.saturating_since(s.written_ns) >= gap => {
            Startup::FailStop(FailStopReason::Stale)
        }
        Ok(s) if s.config_hash != config_hash => Startup::FailStop(FailStopReason::OtherConfig),
        Ok(s) => Startup::Resume(Box::new(s)),
    }
}

/// Writes snapshots into a record, alternating its slots.
#[derive(Debug, Clone, Copy, Default)]
pub struct RecordWriter {
    seq: u64,
}

impl RecordWriter {
    /// A writer that continues after the newest slot in `bytes` (so its first
    /// write never overwrites the newest consistent slot).
    pub fn after(bytes: &[u8]) -> Self {
        let newest = SLOT_OFFSETS
            .iter()
            .filter_map(|&o| slot_seq(bytes, o))
            .max()
            .unwrap_or(0);
        Self {
            seq: newest.wrapping_add(1) | 1,
        }
    }

    /// Writes `snap` into `record` (at least [`RECORD_LEN`] bytes) in place.
    /// No allocation; a torn write leaves the other slot consistent.
    pub fn write(&mut self, record: &mut [u8], snap: &Snapshot) {
        let Some(record) = record.get_mut(..RECORD_LEN) else {
            return;
        };
        if record.get(..8) != Some(&MAGIC[..]) {
            record[..8].copy_from_slice(MAGIC);
            record[8..12].copy_from_slice(&VERSION.to_le_bytes());
        }
        // Odd while writing, the next even value when done (the counter is
        // read from a file: it may be anything, so it wraps, never panics).
        let writing = self.seq | 1;
        let done = writing.wrapping_add(1).max(2);
        let offset = SLOT_OFFSETS[((writing >> 1) & 1) as usize];
        let slot = &mut record[offset..offset + SLOT];
        slot[..8].copy_from_slice(&writing.to_le_bytes());
        fence(Ordering::Release);
        let mut payload = [0u8; SLOT - SLOT_HEADER];
        let len = encode(snap, &mut payload);
        slot[SLOT_HEADER..SLOT_HEADER + len].copy_from_slice(&payload[..len]);
        slot[8..12].copy_from_slice(&checksum(done, &payload[..len]).to_le_bytes());
        slot[12..16].copy_from_slice(&(len as u32).to_le_bytes());
        fence(Ordering::Release);
        slot[..8].copy_from_slice(&done.to_le_bytes());
        self.seq = done.wrapping_add(1);
    }
}

/// The newest consistent snapshot in `bytes`.
pub fn read(bytes: &[u8]) -> Result<Snapshot, RecordError> {
    let Some(record) = bytes.get(..RECORD_LEN) else {
        return if bytes.iter().all(|&b| b == 0) {
            Err(RecordError::Empty)
        } else {
            Err(RecordError::Foreign)
        };
    };
    if record.iter().all(|&b| b == 0) {
        return Err(RecordError::Empty);
    }
    if &record[..8] != MAGIC || record[8..12] != VERSION.to_le_bytes() {
        return Err(RecordError::Foreign);
    }
    SLOT_OFFSETS
        .iter()
        .filter_map(|&o| {
            let seq = slot_seq(record, o)?;
            let slot = record.get(o..o + SLOT)?;
            let crc = u32::from_le_bytes(slot[8..12].try_into().ok()?);
            let len = u32::from_le_bytes(slot[12..16].try_into().ok()?) as usize;
            let payload = slot.get(SLOT_HEADER..SLOT_HEADER.checked_add(len)?)?;
            (checksum(seq, payload) == crc)
                .then(|| decode(payload))
                .flatten()
                .map(|s| (seq, s))
        })
        .max_by_key(|(seq, _)| *seq)
        .map(|(_, s)| s)
        .ok_or(RecordError::Corrupt)
}

/// CRC-32 over a slot's counter and payload: a counter changed on its own is
/// as torn as a payload.
fn checksum(seq: u64, payload: &[u8]) -> u32 {
    let mut h = crc32fast::Hasher::new();
    h.update(&seq.to_le_bytes());
    h.update(payload);
    h.finalize()
}

/// A slot's counter when it is complete (even, non-zero).
fn slot_seq(record: &[u8], offset: usize) -> Option<u64> {
    let seq = u64::from_le_bytes(record.get(offset..offset + 8)?.try_into().ok()?);
    (seq != 0 && seq % 2 == 0).then_some(seq)
}

struct Writer<'a> {
    buf: &'a mut [u8],
    at: usize,
}

impl Writer<'_> {
    fn put(&mut self, bytes: &[u8]) {
        if let Some(dst) = self.buf.get_mut(self.at..self.at + bytes.len()) {
            dst.copy_from_slice(bytes);
        }
        self.at += bytes.len();
    }
    fn u8(&mut self, v: u8) {
        self.put(&[v]);
    }
    fn u64(&mut self, v: u64) {
        self.put(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.put(&v.to_le_bytes());
    }
    fn six(&mut self, v: &[f64; 6]) {
        for x in v {
            self.f64(*x);
        }
    }
    fn opt_six(&mut self, v: &Option<[f64; 6]>) {
        self.u8(u8::from(v.is_some()));
        self.six(&v.unwrap_or_default());
    }
}

struct Reader<'a> {
    buf: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take<const N: usize>(&mut self) -> Option<[u8; N]> {
        let b = self.buf.get(self.at..self.at + N)?.try_into().ok()?;
        self.at += N;
        Some(b)
    }
    fn u8(&mut self) -> Option<u8> {
        self.take::<1>().map(|b| b[0])
    }
    fn flag(&mut self) -> Option<bool> {
        match self.u8()? {
            0 => Some(false),
            1 => Some(true),
            _ => None,
        }
    }
    fn u64(&mut self) -> Option<u64> {
        self.take::<8>().map(u64::from_le_bytes)
    }
    fn f64(&mut self) -> Option<f64> {
        self.take::<8>()
            .map(f64::from_le_bytes)
            .filter(|v| v.is_finite())
    }
    fn six(&mut self) -> Option<[f64; 6]> {
        let mut v = [0.0; 6];
        for x in &mut v {
            *x = self.f64()?;
        }
        Some(v)
    }
    fn opt_six(&mut self) -> Option<Option<[f64; 6]>> {
        let present = self.flag()?;
        let v = self.six()?;
        Some(present.then_some(v))
    }
}

fn encode(s: &Snapshot, buf: &mut [u8]) -> usize {
    let mut w = Writer { buf, at: 0 };
    w.u64(s.config_hash);
    w.u64(s.boot_id);
    w.u64(s.written_ns.as_ns());
    w.u64(s.last_rx_ns.as_ns());
    let ip = match s.peer.ip() {
        IpAddr::V4(v4) => v4.to_ipv6_mapped(),
        IpAddr::V6(v6) => v6,
    };
    w.put(&ip.octets());
    w.put(&s.peer.port().to_le_bytes());
    w.u8(u8::from(s.tcp));
    w.u64(s.last_ipoc);
    w.u64(s.step);
    w.u64(s.cycle_index);
    w.six(&s.correction);
    w.opt_six(&s.start_pose);
    w.opt_six(&s.bias);
    let (code, axis, above) = stop_code(s.stop);
    w.put(&[code, axis, above]);
    w.u8(u8::from(s.in_contact));
    w.f64(s.gain);
    w.u8(u8::from(s.setpoint.is_some()));
    w.f64(s.setpoint.unwrap_or(0.0));
    w.u8(u8::from(s.cell.is_some()));
    for v in s.cell.unwrap_or_default() {
        w.f64(v);
    }
    w.at
}

fn decode(buf: &[u8]) -> Option<Snapshot> {
    let mut r = Reader { buf, at: 0 };
    let config_hash = r.u64()?;
    let boot_id = r.u64()?;
    let written_ns = Mono::from_ns(r.u64()?);
    let last_rx_ns = Mono::from_ns(r.u64()?);
    let v6 = Ipv6Addr::from(r.take::<16>()?);
    let port = u16::from_le_bytes(r.take::<2>()?);
    let ip = v6.to_ipv4_mapped().map_or(IpAddr::V6(v6), IpAddr::V4);
    let tcp = r.flag()?;
    let last_ipoc = r.u64()?;
    let step = r.u64()?;
    let cycle_index = r.u64()?;
    let correction = r.six()?;
    let start_pose = r.opt_six()?;
    let bias = r.opt_six()?;
    let [code, axis, above] = r.take::<3>()?;
    let stop = stop_from_code(code, axis, above)?;
    let in_contact = r.flag()?;
    let gain = r.f64()?;
    let has_setpoint = r.flag()?;
    let setpoint = r.f64()?;
    let has_cell = r.flag()?;
    let cell = [r.f64()?, r.f64()?, r.f64()?];
    (r.at == buf.len() && step > 0 && port != 0).then_some(Snapshot {
        config_hash,
        boot_id,
        written_ns,
        last_rx_ns,
        peer: SocketAddr::new(ip, port),
        tcp,
        last_ipoc,
        step,
        cycle_index,
        correction,
        start_pose,
        bias,
        stop,
        in_contact,
        gain,
        setpoint: has_setpoint.then_some(setpoint),
        cell: has_cell.then_some(cell),
    })
}

fn stop_code(stop: Option<StopReason>) -> (u8, u8, u8) {
    match stop {
        None => (0, 0, 0),
        Some(StopReason::SensorStale) => (1, 0, 0),
        Some(StopReason::ForceLimit) => (2, 0, 0),
        Some(StopReason::JointLimit { axis, above }) => (3, axis, u8::from(above)),
        Some(StopReason::Singularity(Singularity::Wrist)) => (4, 0, 0),
        Some(StopReason::Singularity(Singularity::Elbow)) => (4, 1, 0),
        Some(StopReason::Singularity(Singularity::Shoulder)) => (4, 2, 0),
        Some(StopReason::Kinematics) => (5, 0, 0),
        Some(StopReason::ModelMismatch) => (6, 0, 0),
        Some(StopReason::AxisLimit { axis }) => (7, axis, 0),
    }
}

fn stop_from_code(code: u8, axis: u8, above: u8) -> Option<Option<StopReason>> {
    Some(match (code, axis, above) {
        (0, 0, 0) => None,
        (1, 0, 0) => Some(StopReason::SensorStale),
        (2, 0, 0) => Some(StopReason::ForceLimit),
        (3, a @ 0..=5, b @ 0..=1) => Some(StopReason::JointLimit {
            axis: a,
            above: b == 1,
        }),
        (4, 0, 0) => Some(StopReason::Singularity(Singularity::Wrist)),
        (4, 1, 0) => Some(StopReason::Singularity(Singularity::Elbow)),
        (4, 2, 0) => Some(StopReason::Singularity(Singularity::Shoulder)),
        (5, 0, 0) => Some(StopReason::Kinematics),
        (6, 0, 0) => Some(StopReason::ModelMismatch),
        (7, a @ 0..=5, 0) => Some(StopReason::AxisLimit { axis: a }),
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn not_resumable_names_every_session_it_covers() {
        // A killed identify-payload's successor logged "relative or axis
        // corrections" for a session of absolute corrections that was a script.
        let why = FailStopReason::NotResumable.describe();
        for what in ["relative", "axis", "identify-payload"] {
            assert!(why.contains(what), "{what}: {why}");
        }
    }

    const GAP: Nanos = Nanos::from_ns(1_200_000_000);

    fn snap() -> Snapshot {
        Snapshot {
            config_hash: 7,
            boot_id: 9,
            written_ns: Mono::from_ns(10_000_000_000),
            last_rx_ns: Mono::from_ns(9_999_000_000),
            peer: "192.0.2.10:6008".parse().unwrap(),
            tcp: false,
            last_ipoc: 123_456,
            step: 12,
            cycle_index: 800,
            correction: [0.0, 0.0, -3.61, 0.0, 0.0, 0.0],
            start_pose: Some([500.0, 0.0, 300.0, 0.0, 90.0, 0.0]),
            bias: Some([0.1, -0.2, 0.3, 0.0, 0.0, 0.0]),
            stop: Some(StopReason::JointLimit {
                axis: 2,
                above: true,
            }),
            in_contact: true,
            gain: 33.0,
            setpoint: Some(1.5),
            cell: Some([20.0, 0.5, 0.036]),
        }
    }

    fn written(s: &Snapshot) -> Vec<u8> {
        let mut buf = vec![0u8; RECORD_LEN];
        RecordWriter::after(&buf).write(&mut buf, s);
        buf
    }

    #[test]
    fn a_written_snapshot_reads_back_exactly() {
        let s = snap();
        assert_eq!(read(&written(&s)), Ok(s));
        let mut buf = written(&s);
        let mut w = RecordWriter::after(&buf);
        let mut later = s;
        later.last_ipoc += 12;
        later.stop = None;
        later.setpoint = None;
        w.write(&mut buf, &later);
        assert_eq!(read(&buf), Ok(later));
    }

    #[test]
    fn the_fresh_record_of_the_same_config_resumes() {
        let s = snap();
        let now = s.written_ns + Nanos::from_ns(150_000_000);
        assert_eq!(
            judge(now, &written(&s), 9, 7, GAP),
            Startup::Resume(Box::new(s))
        );
    }

    #[test]
    fn empty_and_other_boot_records_start_normally_a_stale_one_is_fail_stop() {
        let s = snap();
        assert_eq!(
            judge(Mono::ZERO, &[0u8; RECORD_LEN], 9, 7, GAP),
            Startup::Normal
        );
        assert_eq!(judge(Mono::ZERO, &[], 9, 7, GAP), Startup::Normal);
        let stale = s.written_ns + GAP;
        assert_eq!(
            judge(stale, &written(&s), 9, 7, GAP),
            Startup::FailStop(FailStopReason::Stale)
        );
        let now = s.written_ns + Nanos::from_ns(1);
        assert_eq!(judge(now, &written(&s), 8, 7, GAP), Startup::Normal);
    }

    #[test]
    fn a_foreign_config_or_a_damaged_record_is_fail_stop() {
        let s = snap();
        let now = s.written_ns + Nanos::from_ns(1);
        assert_eq!(
            judge(now, &written(&s), 9, 8, GAP),
            Startup::FailStop(FailStopReason::OtherConfig)
        );
        // Flip one payload byte in each slot: no consistent slot is left.
        let mut buf = written(&s);
        RecordWriter::after(&buf).write(&mut buf, &s);
        for o in SLOT_OFFSETS {
            buf[o + SLOT_HEADER + 40] ^= 0x5a;
        }
        assert_eq!(
            judge(now, &buf, 9, 7, GAP),
            Startup::FailStop(FailStopReason::Corrupt)
        );
        // Not a record at all.
        let junk = vec![0xa5u8; RECORD_LEN];
        assert_eq!(
            judge(now, &junk, 9, 7, GAP),
            Startup::FailStop(FailStopReason::Corrupt)
        );
        // Written after "now": the clock says it cannot be this boot's.
        assert_eq!(
            judge(s.written_ns - Nanos::from_ns(1), &written(&s), 9, 7, GAP),
            Startup::FailStop(FailStopReason::Corrupt)
        );
    }

    #[test]
    fn a_counter_changed_alone_or_at_its_limit_neither_resumes_nor_panics() {
        let s = snap();
        let mut buf = written(&s);
        // Both slots' counters at the top of the range, checksums not matching.
        for o in SLOT_OFFSETS {
            buf[o..o + 8].copy_from_slice(&(u64::MAX - 1).to_le_bytes());
        }
        assert_eq!(read(&buf), Err(RecordError::Corrupt));
        // A writer continuing after such a counter wraps, and its record reads.
        let mut w = RecordWriter::after(&buf);
        w.write(&mut buf, &s);
        w.write(&mut buf, &s);
        assert_eq!(read(&buf), Ok(s));
    }

    #[test]
    fn a_torn_write_leaves_the_previous_slot() {
        let first = snap();
        let mut buf = written(&first);
        let mut w = RecordWriter::after(&buf);
        let mut second = first;
        second.last_ipoc += 12;
        w.write(&mut buf, &second);
        // The third write is cut after its counter went odd.
        let mut third = second;
        third.last_ipoc += 12;
        let mut torn = buf.clone();
        w.write(&mut torn, &third);
        let offset = SLOT_OFFSETS[(((w.seq - 2) >> 1) & 1) as usize];
        torn[offset..offset + 8].copy_from_slice(&(w.seq - 2).to_le_bytes());
        assert_eq!(read(&torn), Ok(second));
    }

    #[test]
    fn a_writer_never_overwrites_the_newest_slot_first() {
        let s = snap();
        let buf = written(&s);
        let mut copy = buf.clone();
        let mut next = s;
        next.last_ipoc += 12;
        let mut w = RecordWriter::after(&copy);
        // Cut the new writer's first write right after its counter: the
        // predecessor's slot is untouched.
        w.write(&mut copy, &next);
        let offset = SLOT_OFFSETS[(((w.seq - 2) >> 1) & 1) as usize];
        copy[offset..offset + 8].copy_from_slice(&(w.seq - 2).to_le_bytes());
        assert_eq!(read(&copy), Ok(s));
    }
}
