//! Micro-benchmarks of the per-telegram path (divan): parse, encode, the
//! endpoint's `exchange` (law none, and damping with a synthetic
//! sensor reading; with and without the `[rsi.status]` fields) and
//! `Cycle::step`.
//!
//!     cargo bench --bench hot_path
//!
//! Only `cargo bench` (and clippy `--all-targets`) compiles this file; timing
//! goals live here and in `tools/bench`, never in tests.

use std::hint::black_box;
use std::path::Path;

use divan::Bencher;
use forcegate::config::GatewayConfig;
use forcegate::cycle::endpoint::{CycleIo, Handled, RsiEndpoint, SIMULATED_CONTROLLER};
use forcegate::cycle::{Cycle, RobotState, SensorInput};
use forcegate::ft::Wrench;
use forcegate::rsi::{RsiConfig, TelegramEncoder, TelegramParser};
use forcegate::time::Mono;

/// The KR C2 layout the shipped configs use.
const KRC2: &str = include_str!("../rsi_configs/krc2/ethernet_udp.xml");

/// The same layout with the four `[rsi.status]` elements in RECEIVE (`Fg`).
const KRC2_STATUS: &str = include_str!("../rsi_configs/krc2/ethernet_udp_status.xml");

/// A real KR C2 telegram: RIst, RSol, AIPos, ASPos, Delay, Tech (12-digit IPOC).
const TELEGRAM: &str = include_str!("../src/rsi/fixtures/rob_krc2_full.xml");

const CYCLE_NS: u64 = 12_000_000;

fn main() {
    divan::main();
}

fn rsi() -> RsiConfig {
    RsiConfig::parse(KRC2, "ethernet_udp.xml").expect("the shipped KR C2 config parses")
}

fn gateway_config(law: &str) -> GatewayConfig {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("rsi_configs/gateway")
        .join(format!("{law}.toml"));
    GatewayConfig::load(&path, &[]).expect("the shipped gateway config loads")
}

/// The telegram with its IPOC advanced in place (digits overwritten, no
/// allocation), as a controller would send it cycle after cycle.
struct Stream {
    bytes: Vec<u8>,
    digits: std::ops::Range<usize>,
    ipoc: u64,
}

impl Stream {
    fn new() -> Self {
        let start = TELEGRAM.find("<IPOC>").expect("<IPOC>") + "<IPOC>".len();
        let end = TELEGRAM.find("</IPOC>").expect("</IPOC>");
        Stream {
            bytes: TELEGRAM.as_bytes().to_vec(),
            digits: start..end,
            ipoc: TELEGRAM[start..end].parse().expect("IPOC digits"),
        }
    }

    fn next(&mut self) -> &[u8] {
        self.ipoc += 12;
        let mut n = self.ipoc;
        for d in self.bytes[self.digits.clone()].iter_mut().rev() {
            *d = b'0' + (n % 10) as u8;
            n /= 10;
        }
        &self.bytes
    }
}

/// An endpoint fed the advancing telegram stream of the simulated controller, one
/// cycle apart: the set-up every `exchange` bench shares.
struct Driven {
    endpoint: RsiEndpoint,
    stream: Stream,
    out: Vec<u8>,
    now: u64,
}

impl Driven {
    fn new(rsi: &RsiConfig, cfg: &GatewayConfig) -> Self {
        Self {
            endpoint: RsiEndpoint::new(rsi, cfg).expect("endpoint"),
            stream: Stream::new(),
            out: Vec::with_capacity(4096),
            now: 0,
        }
    }

    /// The next telegram, one cycle later.
    fn next<I: CycleIo + ?Sized>(&mut self, io: &mut I) -> Handled {
        self.now += CYCLE_NS;
        self.endpoint.exchange(
            Mono::from_ns(self.now),
            SIMULATED_CONTROLLER,
            black_box(self.stream.next()),
            io,
            &mut self.out,
        )
    }

    /// 201 telegrams — session confirmed, tare done: the steady state; what the
    /// last one got.
    fn steady<I: CycleIo + ?Sized>(&mut self, io: &mut I) -> Handled {
        for _ in 0..200 {
            self.next(io);
        }
        self.next(io)
    }

    fn bench<I: CycleIo + ?Sized>(mut self, b: Bencher, io: &mut I) {
        b.bench_local(|| black_box(self.next(io)));
    }
}

#[divan::bench]
fn parse(b: Bencher) {
    let mut parser = TelegramParser::new(rsi().send_layout(), "Rob");
    let bytes = TELEGRAM.as_bytes();
    b.bench_local(|| {
        let t = parser.parse(black_box(bytes)).expect("fixture parses");
        black_box(t.ipoc())
    });
}

/// Every value changes from one telegram to the next (a robot in motion):
/// two telegrams whose every value differs, alternately.
#[divan::bench]
fn parse_moving(b: Bencher) {
    let mut parser = TelegramParser::new(rsi().send_layout(), "Rob");
    let moved = TELEGRAM.replace("0\"", "1\"");
    let telegrams = [TELEGRAM.as_bytes(), moved.as_bytes()];
    let mut k = 0usize;
    b.bench_local(|| {
        k += 1;
        let t = parser
            .parse(black_box(telegrams[k % 2]))
            .expect("fixture parses");
        black_box(t.ipoc())
    });
}

#[divan::bench]
fn encode(b: Bencher) {
    let rsi = rsi();
    let layout = rsi.receive_layout();
    let mut encoder = TelegramEncoder::new(layout.clone(), "Sen", "Type", &rsi.sentype, 4);
    if let Some(slot) = layout.slot("EStr", None) {
        encoder.set_text(slot, "forcegate");
    }
    let mut values = vec![0.0; layout.slots()];
    for (i, axis) in ["X", "Y", "Z", "A", "B", "C"].iter().enumerate() {
        if let Some(slot) = layout.slot("RKorr", Some(axis)) {
            values[slot] = 0.123_456_7 * (i as f64 + 1.0) - 0.3;
        }
    }
    let mut out = Vec::with_capacity(4096);
    b.bench_local(|| {
        encoder.encode(black_box(b"123645634563"), black_box(&values), &mut out);
        black_box(out.len())
    });
}

/// A synthetic sensor: 20 N pressing along the contact direction (Fz).
fn pressing() -> SensorInput {
    SensorInput {
        wrench: Some(Wrench::from_arrays([0.3, -0.2, 20.0], [0.01, 0.02, 0.0])),
        samples: 7,
        usable: true,
    }
}

/// `follow_surface` (issue 18: the surface tracker) and `align_flat_tool` (the tool
/// frame, Z pressed and the B C torque law) beside the paper's damping law: the
/// cost of pressing while moving and of the task frame per telegram.
#[divan::bench(args = ["none", "damping", "follow_surface", "align_flat_tool"])]
fn handle_datagram(b: Bencher, law: &str) {
    let mut d = Driven::new(&rsi(), &gateway_config(law));
    let mut sensor = if law == "none" {
        SensorInput::NONE
    } else {
        pressing()
    };
    let handled = d.steady(&mut sensor);
    assert_eq!(handled, Handled::Reply, "steady state answers with the law");
    d.bench(b, &mut sensor);
}

/// The cost of `[rsi.status]` (issue 18) per telegram, law damping, the
/// synthetic 20 N reading: `plain` is `handle_datagram/damping` (the shipped
/// `ethernet_udp.xml`); `unmapped` the status XML (`Fg` Contact Tol Law Code
/// in RECEIVE, written as 0) with no `[rsi.status]`; `status` the same XML
/// with all four fields mapped, computed and written every reply. Compare
/// the three in one run.
#[divan::bench(args = ["plain", "unmapped", "status"])]
fn handle_datagram_status(b: Bencher, variant: &str) {
    let mut cfg = gateway_config("damping");
    let rsi = match variant {
        "plain" => rsi(),
        _ => RsiConfig::parse(KRC2_STATUS, "ethernet_udp_status.xml")
            .expect("the shipped KR C2 status config parses"),
    };
    if variant == "status" {
        cfg.rsi.status = forcegate::config::StatusSection {
            in_contact: Some("Fg.Contact".into()),
            in_tolerance: Some("Fg.Tol".into()),
            law_active: Some("Fg.Law".into()),
            stop_code: Some("Fg.Code".into()),
            tolerance: 5.0,
        };
    }
    let mut d = Driven::new(&rsi, &cfg);
    let mut sensor = pressing();
    let handled = d.steady(&mut sensor);
    assert_eq!(handled, Handled::Reply, "steady state answers with the law");
    let reply = String::from_utf8_lossy(&d.out).into_owned();
    assert_eq!(
        reply.contains("<Fg "),
        variant != "plain",
        "{variant}: the reply carries Fg exactly with the status XML: {reply}"
    );
    assert_eq!(
        reply.contains("Law=\"1\""),
        variant == "status",
        "{variant}: the law's status written only when mapped: {reply}"
    );
    d.bench(b, &mut sensor);
}

/// `handle_datagram` plus what `serve` adds after every reply for a restart
/// (issue 16): the snapshot and the in-place write of the state record.
/// Compare with `handle_datagram` of the same law in the same run.
#[divan::bench(args = ["damping"])]
fn handle_datagram_with_state_record(b: Bencher, law: &str) {
    use forcegate::cycle::restart::{RECORD_LEN, RecordWriter, Snapshot};
    /// `serve`'s state record: written by the endpoint's flow before each reply.
    struct StateRecord {
        sensor: SensorInput,
        state: Vec<u8>,
        writer: RecordWriter,
    }
    impl CycleIo for StateRecord {
        fn sensor(
            &mut self,
            _now: Mono,
            _pending: Option<&forcegate::cycle::endpoint::Pending>,
        ) -> SensorInput {
            self.sensor
        }
        fn state_boot(&self) -> Option<u64> {
            Some(1)
        }
        fn persist(&mut self, snapshot: &Snapshot) {
            self.writer.write(&mut self.state, snapshot);
        }
    }
    let mut d = Driven::new(&rsi(), &gateway_config(law));
    let mut io = StateRecord {
        sensor: pressing(),
        state: vec![0u8; RECORD_LEN],
        writer: RecordWriter::default(),
    };
    d.steady(&mut io);
    assert!(
        d.endpoint.snapshot(Mono::from_ns(d.now), 1).is_some(),
        "a session to record"
    );
    d.bench(b, &mut io);
}

#[divan::bench(args = ["none", "damping", "follow_surface", "align_flat_tool"])]
fn cycle_step(b: Bencher, law: &str) {
    let cfg = gateway_config(law);
    let mut cycle = Cycle::new(&cfg).expect("cycle");
    let sensor = if law == "none" {
        SensorInput::NONE
    } else {
        pressing()
    };
    let mut state = RobotState {
        ipoc: 123_645_634_563,
        actual: Some([445.2, -12.5, 780.0, 180.0, 0.0, 90.0]),
        programmed: Some([445.0, -12.5, 781.0, 180.0, 0.0, 90.0]),
        axes_actual: Some([0.1, -90.2, 90.3, 0.4, 45.5, 0.6]),
        axes_programmed: Some([0.1, -90.0, 90.0, 0.4, 45.0, 0.6]),
        delay: Some(0.0),
        ..RobotState::default()
    };
    let mut now = 0u64;
    for _ in 0..200 {
        now += CYCLE_NS;
        state.ipoc += 12;
        state.cycle_index += 1;
        cycle.step(Mono::from_ns(now), &state, &sensor);
    }
    b.bench_local(|| {
        now += CYCLE_NS;
        state.ipoc += 12;
        state.cycle_index += 1;
        black_box(cycle.step(Mono::from_ns(now), black_box(&state), &sensor))
    });
}
