//! ATI RDT (Raw Data Transfer) codec: the 8-byte request and the 36-byte record, both
//! big-endian and packed (Net F/T manual §10, Ethernet Axia manual §12.1).
//!
//! Unlike the ROS drivers, a datagram may hold any positive number of records (buffered /
//! multi-block mode packs 1..40), and `sample_count` is written as the full 32-bit value.
//! Nothing here panics on input: malformed bytes are an [`RdtError`] the caller counts.
use super::Wrench;

/// Every request starts with this header.
pub const HEADER: u16 = 0x1234;
/// Length of a request in bytes.
pub const REQUEST_LEN: usize = 8;
/// Length of one record in bytes.
pub const RECORD_LEN: usize = 36;
/// The largest RDT buffer size (records per datagram) the Net F/T allows.
pub const MAX_RECORDS_PER_DATAGRAM: usize = 40;

/// Errors of the RDT codec; each names the offending length, byte offset or value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RdtError {
    /// A request is exactly 8 bytes.
    #[error("RDT request is {len} bytes, expected exactly {REQUEST_LEN}")]
    RequestLength {
        /// Length received, bytes.
        len: usize,
    },
    /// Bytes 0..2 of a request must be 0x1234.
    #[error("RDT request header at byte 0 is 0x{found:04X}, expected 0x{HEADER:04X}")]
    BadHeader {
        /// The header found.
        found: u16,
    },
    /// Bytes 2..4 of a request hold a command code this codec does not know.
    #[error("RDT request command at byte 2 is unknown code 0x{code:04X}")]
    UnknownCommand {
        /// The command code.
        code: u16,
    },
    /// A record datagram must be a positive multiple of 36 bytes.
    #[error(
        "RDT datagram is {len} bytes, not a positive multiple of {RECORD_LEN} \
         ({} trailing bytes from offset {})", len % RECORD_LEN, len - len % RECORD_LEN
    )]
    DatagramLength {
        /// Length received, bytes.
        len: usize,
    },
    /// Counts per unit must be positive and finite.
    #[error("calibration {field} is {value}, must be positive and finite")]
    BadCalibration {
        /// Which factor.
        field: &'static str,
        /// The rejected value.
        value: f64,
    },
}

/// RDT command codes (Net F/T Table 10.1, Axia Table 12.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Command {
    /// 0x0000: stop streaming (no reply).
    Stop,
    /// 0x0001: Axia "start single-block" (one record per datagram).
    StartSingleBlock,
    /// 0x0002: Net F/T high-speed real-time streaming (one record per datagram); also
    /// accepted by the Axia in practice.
    StartRealtime,
    /// 0x0003: buffered (Net F/T) / multi-block (Axia) streaming: several records per datagram.
    StartBuffered,
    /// 0x0004: Net F/T multi-unit (synchronised) streaming.
    StartMultiUnit,
    /// 0x0041: reset the threshold (monitor condition) latch (no reply).
    ResetThresholdLatch,
    /// 0x0042: set software bias: subsequent output is relative to the current reading.
    SetSoftwareBias,
}

impl Command {
    /// The wire code.
    pub fn code(self) -> u16 {
        match self {
            Command::Stop => 0x0000,
            Command::StartSingleBlock => 0x0001,
            Command::StartRealtime => 0x0002,
            Command::StartBuffered => 0x0003,
            Command::StartMultiUnit => 0x0004,
            Command::ResetThresholdLatch => 0x0041,
            Command::SetSoftwareBias => 0x0042,
        }
    }

    /// The command for a wire code, if known.
    pub(crate) fn from_code(code: u16) -> Option<Command> {
        Some(match code {
            0x0000 => Command::Stop,
            0x0001 => Command::StartSingleBlock,
            0x0002 => Command::StartRealtime,
            0x0003 => Command::StartBuffered,
            0x0004 => Command::StartMultiUnit,
            0x0041 => Command::ResetThresholdLatch,
            0x0042 => Command::SetSoftwareBias,
            _ => return None,
        })
    }

    /// True for the commands that start a new stream (rdt_sequence restarts at 1).
    pub fn starts_stream(self) -> bool {
        matches!(
            self,
            Command::StartSingleBlock
                | Command::StartRealtime
                | Command::StartBuffered
                | Command::StartMultiUnit
        )
    }
}

/// An RDT request: header 0x1234, command, sample_count (0 = until stopped).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Request {
    /// The command.
    pub command: Command,
    /// Number of records to send, then stop; 0 streams until a new command.
    pub sample_count: u32,
}

impl Request {
    /// A request with the given command and count.
    pub fn new(command: Command, sample_count: u32) -> Request {
        Request {
            command,
            sample_count,
        }
    }

    /// Big-endian wire form: u16 header, u16 command, u32 sample_count.
    pub fn encode(&self) -> [u8; REQUEST_LEN] {
        let mut b = [0u8; REQUEST_LEN];
        b[0..2].copy_from_slice(&HEADER.to_be_bytes());
        b[2..4].copy_from_slice(&self.command.code().to_be_bytes());
        b[4..8].copy_from_slice(&self.sample_count.to_be_bytes());
        b
    }

    /// Parses a request; any length other than 8, a wrong header or an unknown command is
    /// an error.
    pub fn decode(bytes: &[u8]) -> Result<Request, RdtError> {
        let b: &[u8; REQUEST_LEN] = bytes
            .try_into()
            .map_err(|_| RdtError::RequestLength { len: bytes.len() })?;
        let header = u16::from_be_bytes([b[0], b[1]]);
        if header != HEADER {
            return Err(RdtError::BadHeader { found: header });
        }
        let code = u16::from_be_bytes([b[2], b[3]]);
        let command = Command::from_code(code).ok_or(RdtError::UnknownCommand { code })?;
        let sample_count = u32::from_be_bytes([b[4], b[5], b[6], b[7]]);
        Ok(Request {
            command,
            sample_count,
        })
    }
}

/// One RDT record: sequences, status and the six channels in counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Record {
    /// Position in the current request's stream; starts at 1, wraps to 0 after 2^32−1.
    pub rdt_sequence: u32,
    /// Internal sample number since power-up; not reset by requests; wraps.
    pub ft_sequence: u32,
    /// System status word (bit map depends on the sensor family).
    pub status: u32,
    /// Fx Fy Fz Tx Ty Tz in counts.
    pub counts: [i32; 6],
}

fn be_u32(b: &[u8; RECORD_LEN], at: usize) -> u32 {
    // `at` is one of the constant field offsets below, all ≤ 32, so `get` never misses;
    // the fallback only keeps this free of panicking indexing.
    b.get(at..at + 4)
        .and_then(|s| <[u8; 4]>::try_from(s).ok())
        .map_or(0, u32::from_be_bytes)
}

impl Record {
    /// Parses the 36 bytes of one record.
    pub fn from_bytes(b: &[u8; RECORD_LEN]) -> Record {
        Record {
            rdt_sequence: be_u32(b, 0),
            ft_sequence: be_u32(b, 4),
            status: be_u32(b, 8),
            counts: std::array::from_fn(|i| be_u32(b, 12 + 4 * i) as i32),
        }
    }

    /// Big-endian wire form of one record.
    pub fn encode(&self) -> [u8; RECORD_LEN] {
        let mut b = [0u8; RECORD_LEN];
        let words = [self.rdt_sequence, self.ft_sequence, self.status]
            .into_iter()
            .chain(self.counts.iter().map(|&c| c as u32));
        for (chunk, w) in b.chunks_exact_mut(4).zip(words) {
            chunk.copy_from_slice(&w.to_be_bytes());
        }
        b
    }

    /// Force = counts / counts_per_force (N), torque = counts / counts_per_torque (N·m).
    pub fn wrench(&self, cal: &Calibration) -> Wrench {
        let c = self.counts.map(f64::from);
        Wrench {
            force: [c[0], c[1], c[2]].map(|v| v / cal.counts_per_force).into(),
            torque: [c[3], c[4], c[5]].map(|v| v / cal.counts_per_torque).into(),
        }
    }
}

/// Iterator over the records of one datagram (see [`decode_datagram`]).
#[derive(Debug, Clone)]
pub struct Records<'a> {
    chunks: std::slice::ChunksExact<'a, u8>,
}

impl Iterator for Records<'_> {
    type Item = Record;
    fn next(&mut self) -> Option<Record> {
        let chunk = self.chunks.next()?;
        <&[u8; RECORD_LEN]>::try_from(chunk)
            .ok()
            .map(Record::from_bytes)
    }
    fn size_hint(&self) -> (usize, Option<usize>) {
        self.chunks.size_hint()
    }
}

impl ExactSizeIterator for Records<'_> {}

/// Splits a received datagram into records. Its length must be a positive multiple of 36
/// (one record in real-time mode, up to 40 in buffered mode; more are accepted too).
pub fn decode_datagram(bytes: &[u8]) -> Result<Records<'_>, RdtError> {
    if bytes.is_empty() || bytes.len() % RECORD_LEN != 0 {
        return Err(RdtError::DatagramLength { len: bytes.len() });
    }
    Ok(Records {
        chunks: bytes.chunks_exact(RECORD_LEN),
    })
}

/// Appends the wire form of `records` to `out` (one datagram; the emulator's side).
pub fn encode_records(records: &[Record], out: &mut Vec<u8>) {
    for r in records {
        out.extend_from_slice(&r.encode());
    }
}

/// Counts per unit, from the sensor's calibration (`cfgcpf` / `cfgcpt` in netftapi2.xml).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Calibration {
    /// Counts per N.
    pub counts_per_force: f64,
    /// Counts per N·m.
    pub counts_per_torque: f64,
}

impl Default for Calibration {
    /// 1,000,000 counts per unit: ATI's factory default and every driver's fallback.
    fn default() -> Self {
        Calibration {
            counts_per_force: 1_000_000.0,
            counts_per_torque: 1_000_000.0,
        }
    }
}

impl Calibration {
    /// A validated calibration (both factors positive and finite).
    pub fn new(counts_per_force: f64, counts_per_torque: f64) -> Result<Calibration, RdtError> {
        for (field, value) in [
            ("counts_per_force", counts_per_force),
            ("counts_per_torque", counts_per_torque),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(RdtError::BadCalibration { field, value });
            }
        }
        Ok(Calibration {
            counts_per_force,
            counts_per_torque,
        })
    }

    /// The wrench expressed in (fractional) counts, Fx..Tz; the emulator rounds these.
    pub(crate) fn to_counts(self, w: &Wrench) -> [f64; 6] {
        let [fx, fy, fz]: [f64; 3] = w.force.map(|v| v * self.counts_per_force).into();
        let [tx, ty, tz]: [f64; 3] = w.torque.map(|v| v * self.counts_per_torque).into();
        [fx, fy, fz, tx, ty, tz]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn request_start_realtime_until_stopped() {
        // header 12 34, command 00 02, count 00 00 00 00
        let r = Request::new(Command::StartRealtime, 0);
        assert_eq!(r.encode(), [0x12, 0x34, 0x00, 0x02, 0, 0, 0, 0]);
    }

    #[test]
    fn request_full_32_bit_count() {
        // The ROS drivers' bug: count 0x0001_0002 must not become 0x0002_0002.
        let r = Request::new(Command::StartBuffered, 0x0001_0002);
        let b = [0x12, 0x34, 0x00, 0x03, 0x00, 0x01, 0x00, 0x02];
        assert_eq!(r.encode(), b);
        assert_eq!(Request::decode(&b).unwrap(), r);
    }

    #[test]
    fn request_all_codes() {
        let codes = [
            (0x0000, Command::Stop),
            (0x0001, Command::StartSingleBlock),
            (0x0002, Command::StartRealtime),
            (0x0003, Command::StartBuffered),
            (0x0004, Command::StartMultiUnit),
            (0x0041, Command::ResetThresholdLatch),
            (0x0042, Command::SetSoftwareBias),
        ];
        for (code, cmd) in codes {
            let b = [
                0x12,
                0x34,
                (code >> 8) as u8,
                code as u8,
                0xFF,
                0xFF,
                0xFF,
                0xFF,
            ];
            let r = Request::decode(&b).unwrap();
            assert_eq!(r.command, cmd);
            assert_eq!(r.sample_count, u32::MAX);
            assert_eq!(r.encode(), b);
        }
    }

    #[test]
    fn request_errors() {
        assert_eq!(
            Request::decode(&[0x12, 0x34, 0, 2, 0, 0, 0]),
            Err(RdtError::RequestLength { len: 7 })
        );
        assert_eq!(
            Request::decode(&[0x34, 0x12, 0, 2, 0, 0, 0, 0]),
            Err(RdtError::BadHeader { found: 0x3412 })
        );
        assert_eq!(
            Request::decode(&[0x12, 0x34, 0, 0x99, 0, 0, 0, 0]),
            Err(RdtError::UnknownCommand { code: 0x0099 })
        );
        let msg = RdtError::UnknownCommand { code: 0x99 }.to_string();
        assert!(msg.contains("0x0099") && msg.contains("byte 2"), "{msg}");
    }

    /// One record written by hand from the manual's layout.
    fn record_bytes() -> [u8; 36] {
        [
            0x00, 0x00, 0x00, 0x01, // rdt_sequence 1
            0x00, 0x01, 0x00, 0x00, // ft_sequence 65536
            0x80, 0x01, 0x00, 0x00, // status 0x80010000
            0x00, 0x0F, 0x42, 0x40, // Fx 1_000_000
            0xFF, 0xF0, 0xBD, 0xC0, // Fy -1_000_000
            0x00, 0x00, 0x00, 0x00, // Fz 0
            0x7F, 0xFF, 0xFF, 0xFF, // Tx i32::MAX
            0x80, 0x00, 0x00, 0x00, // Ty i32::MIN
            0xFF, 0xFF, 0xFF, 0xFF, // Tz -1
        ]
    }

    #[test]
    fn single_record_decodes_with_negative_counts() {
        let b = record_bytes();
        let recs: Vec<Record> = decode_datagram(&b).unwrap().collect();
        assert_eq!(
            recs,
            vec![Record {
                rdt_sequence: 1,
                ft_sequence: 65536,
                status: 0x8001_0000,
                counts: [1_000_000, -1_000_000, 0, i32::MAX, i32::MIN, -1],
            }]
        );
        assert_eq!(recs[0].encode(), b);
        let w = recs[0].wrench(&Calibration::default());
        assert_eq!(w.force, Vector3::new(1.0, -1.0, 0.0));
        assert_eq!(w.torque[2], -1e-6);
    }

    #[test]
    fn multi_record_datagram_with_wrap() {
        let mut b = Vec::new();
        b.extend_from_slice(&[0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF]);
        b.extend_from_slice(&[0; 28]);
        b.extend_from_slice(&[0, 0, 0, 0, 0, 0, 0, 0]); // wrapped to 0
        b.extend_from_slice(&[0; 28]);
        b.extend_from_slice(&[0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0x2A]);
        b.extend_from_slice(&[0; 20]);
        let recs: Vec<Record> = decode_datagram(&b).unwrap().collect();
        assert_eq!(recs.len(), 3);
        assert_eq!(recs[0].rdt_sequence, u32::MAX);
        assert_eq!(recs[0].ft_sequence, u32::MAX);
        assert_eq!(recs[1].rdt_sequence, 0);
        assert_eq!(recs[2].rdt_sequence, 1);
        assert_eq!(recs[2].counts[0], 42);
        let mut again = Vec::new();
        encode_records(&recs, &mut again);
        assert_eq!(again, b);
    }

    #[test]
    fn malformed_lengths_are_errors() {
        for len in [0usize, 1, 35, 37, 71, 73] {
            let b = vec![0u8; len];
            let err = decode_datagram(&b).err().unwrap();
            assert_eq!(err, RdtError::DatagramLength { len });
            assert!(err.to_string().contains(&len.to_string()));
        }
        assert_eq!(decode_datagram(&[0u8; 40 * 36]).unwrap().len(), 40);
    }

    #[test]
    fn calibration_scales_and_validates() {
        let cal = Calibration::new(1_000.0, 2_000.0).unwrap();
        let r = Record {
            counts: [1500, -2500, 0, 1000, -3000, 1],
            ..Record::default()
        };
        let w = r.wrench(&cal);
        assert_eq!(w.force, Vector3::new(1.5, -2.5, 0.0));
        assert_eq!(w.torque, Vector3::new(0.5, -1.5, 0.0005));
        assert!(Calibration::new(0.0, 1.0).is_err());
        assert!(Calibration::new(1.0, f64::NAN).is_err());
    }

    proptest::proptest! {
        #[test]
        fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..400)) {
            let _ = Request::decode(&bytes);
            match decode_datagram(&bytes) {
                Ok(recs) => {
                    let recs: Vec<Record> = recs.collect();
                    proptest::prop_assert_eq!(recs.len() * RECORD_LEN, bytes.len());
                    let mut again = Vec::new();
                    encode_records(&recs, &mut again);
                    proptest::prop_assert_eq!(again, bytes);
                }
                Err(e) => proptest::prop_assert_eq!(e, RdtError::DatagramLength { len: bytes.len() }),
            }
        }
    }
}
