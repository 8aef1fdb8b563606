//! The client with synthetic time: backoff, rejected datagrams, suspects, resync, restart.
use super::*;
use crate::ft::rdt::encode_records;
use crate::time::{Mono, Nanos};

const MS: u64 = 1_000_000;

/// ft_sequence of a device that has been up for a while (above `FT_RESTART_LOW`).
const FT0: u32 = 1_000_000;

/// A record with the given rdt_sequence and ft_sequence `FT0 + ft`.
fn rec(rdt: u32, ft: u32) -> Record {
    raw(rdt, FT0 + ft)
}

fn raw(rdt: u32, ft_sequence: u32) -> Record {
    Record {
        rdt_sequence: rdt,
        ft_sequence,
        status: 0,
        counts: [1000, -2000, 3000, 0, 0, 0],
    }
}

fn dgram(recs: &[Record]) -> Vec<u8> {
    let mut out = Vec::new();
    encode_records(recs, &mut out);
    out
}

fn is_start(r: &Request) -> bool {
    r.command == Command::StartRealtime
}

/// Steps `c` millisecond by millisecond over `[from, to)`, feeding `data(t)` when it gives a
/// datagram, and returns the times a start command was handed out.
fn run(
    c: &mut RdtClient,
    from: u64,
    to: u64,
    mut data: impl FnMut(u64) -> Option<Vec<u8>>,
) -> Vec<u64> {
    let mut starts = Vec::new();
    let mut t = from;
    while t < to {
        if let Some(d) = data(t) {
            c.handle_datagram(Mono::from_ns(t), &d).unwrap();
        }
        while let Some(r) = c.poll_transmit(Mono::from_ns(t)) {
            if is_start(&r) {
                starts.push(t);
            }
        }
        // poll_timeout is exact: nothing is due before it.
        if let Some(next) = c.poll_timeout() {
            assert!(
                next > Mono::from_ns(t),
                "due at {next:?} but not sent at {t}"
            );
        }
        t += MS;
    }
    starts
}

fn gaps(times: &[u64]) -> Vec<u64> {
    times.windows(2).map(|w| (w[1] - w[0]) / MS).collect()
}

#[test]
fn backoff_doubles_from_the_initial_interval_up_to_the_cap() {
    let mut c = RdtClient::new(ClientConfig::default());
    let starts = run(&mut c, 0, 1_000 * MS, |_| None);
    assert_eq!(starts.first(), Some(&0));
    // 50 ms, then 100 ms (the default cap) forever.
    let g = gaps(&starts);
    assert_eq!(g[0], 50);
    assert!(g[1..].iter().all(|&d| d == 100), "{g:?}");
    assert_eq!(
        c.snapshot(Mono::from_ns(0)).reconnects,
        starts.len() as u64 - 1
    );
}

#[test]
fn the_cap_is_a_quarter_of_max_hold_at_most() {
    let cfg = ClientConfig {
        backoff_max_ns: Nanos::from_ns(1_000 * MS),
        max_hold_ns: Some(Nanos::from_ns(500 * MS)),
        ..ClientConfig::default()
    };
    assert_eq!(cfg.backoff_cap_ns(), Nanos::from_ns(125 * MS));
    let mut c = RdtClient::new(cfg);
    let g = gaps(&run(&mut c, 0, 2_000 * MS, |_| None));
    assert_eq!(&g[..3], &[50, 100, 125]);
    assert!(g[2..].iter().all(|&d| d == 125), "{g:?}");
    // Never below the first interval, whatever max_hold says.
    let tight = ClientConfig {
        max_hold_ns: Some(Nanos::from_ns(40 * MS)),
        ..ClientConfig::default()
    };
    assert_eq!(tight.backoff_cap_ns(), DEFAULT_BACKOFF_INITIAL_NS);
    assert_eq!(
        ClientConfig::default().backoff_cap_ns(),
        DEFAULT_BACKOFF_MAX_NS
    );
}

#[test]
fn accepted_data_resets_the_backoff_and_postpones_the_resend() {
    let mut c = RdtClient::new(ClientConfig::default());
    // Silent for 400 ms (backoff grows to the cap), then a 1 kHz stream for 300 ms,
    // then silent again: the first re-send is 50 ms after the last datagram.
    let mut seq = 0;
    let starts = run(&mut c, 0, 1_000 * MS, |t| {
        (400 * MS..700 * MS).contains(&t).then(|| {
            seq += 1;
            dgram(&[rec(seq, seq)])
        })
    });
    let after: Vec<u64> = starts.iter().copied().filter(|&t| t >= 400 * MS).collect();
    assert_eq!(after.first(), Some(&(699 * MS + 50 * MS)), "{starts:?}");
    assert_eq!(gaps(&after)[0], 100);
}

#[test]
fn datagrams_with_only_rejected_records_never_reset_the_backoff() {
    // Resync off: this is about the backoff alone (the run rule would add its own
    // re-sends, tested below).
    let mut c = RdtClient::new(ClientConfig {
        restart_after_rejected: 0,
        ..ClientConfig::default()
    });
    // 20 genuine records, then every millisecond a datagram whose records are all
    // rejected: duplicates of the last one, an old one, and a suspect jump.
    let mut seq = 0;
    let starts = run(&mut c, 0, 600 * MS, |t| {
        if t < 20 * MS {
            seq += 1;
            return Some(dgram(&[rec(seq, seq)]));
        }
        Some(match (t / MS) % 3 {
            0 => dgram(&[rec(20, 20), rec(20, 20)]),
            1 => dgram(&[rec(5, 5)]),
            _ => dgram(&[rec(1 << 30, 21)]),
        })
    });
    // Without the rule the re-send would never come; with it the silence timeline is the
    // same as if nothing had arrived after record 20 (t = 19 ms): 69, 169, 269, ...
    let resends: Vec<u64> = starts.iter().copied().filter(|&t| t > 0).collect();
    assert!(resends.len() >= 4, "{starts:?}");
    assert_eq!(resends[0], 69 * MS);
    assert!(gaps(&resends).iter().all(|&d| d == 100), "{resends:?}");
    let h = c.snapshot(Mono::from_ns(600 * MS));
    assert!(
        h.duplicates > 0 && h.suspect > 0 && h.out_of_order > 0,
        "{h:?}"
    );
}

#[test]
fn a_suspect_jump_is_counted_not_used_and_keeps_the_expectation() {
    let mut c = RdtClient::new(ClientConfig::default());
    c.poll_transmit(Mono::from_ns(0));
    for i in 1..=10u32 {
        c.handle_datagram(Mono::from_ns(u64::from(i) * MS), &dgram(&[rec(i, i)]))
            .unwrap();
    }
    let mut forged = rec(1 << 30, 11);
    forged.counts = [0; 6];
    let mut seen = Vec::new();
    let s = c
        .handle_datagram_with(Mono::from_ns(11 * MS), &dgram(&[forged]), |r| seen.push(*r))
        .unwrap();
    assert_eq!(
        s,
        DatagramSummary {
            records: 1,
            accepted: 0
        }
    );
    assert_eq!(seen.len(), 1);
    assert_eq!(seen[0].fate, RecordFate::Suspect);
    assert!(!seen[0].usable);
    assert_eq!(
        c.latest().unwrap().rdt_sequence,
        10,
        "not the forged record"
    );
    for i in 11..=100u32 {
        let s = c
            .handle_datagram(
                Mono::from_ns(u64::from(i + 1) * MS),
                &dgram(&[rec(i, i + 1)]),
            )
            .unwrap();
        assert_eq!(s.accepted, 1, "genuine record {i}");
    }
    let h = c.snapshot(Mono::from_ns(101 * MS));
    assert_eq!((h.suspect, h.out_of_order, h.lost, h.resyncs), (1, 0, 0, 0));
    assert_eq!(c.latest().unwrap().rdt_sequence, 100);
    assert_eq!(c.latest().unwrap().wrench.force[0], 1000.0 / 1e6);
}

#[test]
fn a_run_of_out_of_order_records_restarts_the_stream() {
    let mut c = RdtClient::new(ClientConfig::default());
    assert!(
        c.poll_transmit(Mono::from_ns(0))
            .is_some_and(|r| is_start(&r))
    );
    for i in 1..=10u32 {
        c.handle_datagram(Mono::from_ns(u64::from(i) * MS), &dgram(&[rec(i, i)]))
            .unwrap();
    }
    // A forged record inside the plausibility margin moves the expectation ahead ...
    c.handle_datagram(Mono::from_ns(11 * MS), &dgram(&[rec(800, 11)]))
        .unwrap();
    // ... so the genuine stream is "out of order": 49 records are tolerated ...
    for i in 11..60u32 {
        let s = c.handle_datagram(
            Mono::from_ns(u64::from(i + 1) * MS),
            &dgram(&[rec(i, i + 1)]),
        );
        assert_eq!(s.unwrap().accepted, 0);
        assert_eq!(c.poll_transmit(Mono::from_ns(u64::from(i + 1) * MS)), None);
    }
    // ... the 50th resets the tracking and re-sends the start command at once.
    c.handle_datagram(Mono::from_ns(61 * MS), &dgram(&[rec(60, 61)]))
        .unwrap();
    assert_eq!(c.poll_timeout(), Some(Mono::ZERO));
    assert!(
        c.poll_transmit(Mono::from_ns(61 * MS))
            .is_some_and(|r| is_start(&r))
    );
    let h = c.snapshot(Mono::from_ns(61 * MS));
    assert_eq!((h.out_of_order, h.resyncs, h.stream_restarts), (50, 1, 2));
    // The genuine stream is accepted again: the device's new stream from 1 ...
    let mut answered = c.clone();
    for (i, t) in [(1, 62), (2, 63)] {
        let s = answered.handle_datagram(Mono::from_ns(t * MS), &dgram(&[rec(i, t as u32)]));
        assert_eq!(s.unwrap().accepted, 1);
    }
    // ... or, if the start command was lost, the old stream going on.
    for (i, t) in [(61, 62), (62, 63)] {
        let s = c.handle_datagram(Mono::from_ns(t * MS), &dgram(&[rec(i, t as u32)]));
        assert_eq!(s.unwrap().accepted, 1);
    }
}

#[test]
fn a_replayed_record_after_a_start_command_is_not_a_new_stream() {
    let mut c = RdtClient::new(ClientConfig::default());
    c.poll_transmit(Mono::from_ns(0));
    for i in 1..=20u32 {
        c.handle_datagram(Mono::from_ns(u64::from(i) * MS), &dgram(&[rec(i, i)]))
            .unwrap();
    }
    // A new session asks for a new stream; before the device answers, an old datagram
    // is replayed (same ft_sequence): it must not be taken as the new stream's start.
    c.restart_stream(Mono::from_ns(21 * MS));
    c.poll_transmit(Mono::from_ns(21 * MS));
    for old in [rec(20, 20), rec(7, 7)] {
        assert_eq!(
            c.handle_datagram(Mono::from_ns(21 * MS), &dgram(&[old]))
                .unwrap()
                .accepted,
            0
        );
    }
    // The device's new stream, with a newer ft_sequence, is.
    assert_eq!(
        c.handle_datagram(Mono::from_ns(22 * MS), &dgram(&[rec(1, 22)]))
            .unwrap()
            .accepted,
        1
    );
    assert_eq!(
        c.handle_datagram(Mono::from_ns(23 * MS), &dgram(&[rec(2, 23)]))
            .unwrap()
            .accepted,
        1
    );
    let h = c.snapshot(Mono::from_ns(23 * MS));
    assert_eq!((h.duplicates, h.out_of_order, h.lost), (1, 1, 0));
}

#[test]
fn duplicates_do_not_count_towards_the_run() {
    let cfg = ClientConfig {
        restart_after_rejected: 3,
        ..ClientConfig::default()
    };
    let mut c = RdtClient::new(cfg);
    c.poll_transmit(Mono::from_ns(0));
    c.handle_datagram(Mono::from_ns(MS), &dgram(&[rec(5, 5)]))
        .unwrap();
    for _ in 0..10 {
        c.handle_datagram(Mono::from_ns(MS), &dgram(&[rec(5, 5)]))
            .unwrap();
    }
    assert_eq!(c.poll_transmit(Mono::from_ns(MS)), None);
    c.handle_datagram(
        Mono::from_ns(MS),
        &dgram(&[rec(4, 4), rec(3, 3), rec(2, 2)]),
    )
    .unwrap();
    assert!(
        c.poll_transmit(Mono::from_ns(MS)).is_some(),
        "three out of order: resync"
    );
}

#[test]
fn restart_on_demand_sends_at_once_and_resets_the_backoff() {
    let mut c = RdtClient::new(ClientConfig::default());
    run(&mut c, 0, 500 * MS, |_| None);
    assert_eq!(c.backoff_ns(), DEFAULT_BACKOFF_MAX_NS);
    let before = c.snapshot(Mono::from_ns(0)).stream_restarts;
    c.restart_stream(Mono::from_ns(500 * MS));
    assert_eq!(c.poll_timeout(), Some(Mono::ZERO));
    assert!(
        c.poll_transmit(Mono::from_ns(500 * MS))
            .is_some_and(|r| is_start(&r))
    );
    assert_eq!(c.poll_transmit(Mono::from_ns(500 * MS)), None, "once");
    assert_eq!(c.snapshot(Mono::from_ns(0)).stream_restarts, before + 1);
    assert_eq!(c.backoff_ns(), DEFAULT_BACKOFF_INITIAL_NS);
    assert_eq!(c.poll_timeout(), Some(Mono::from_ns(550 * MS)));
}

#[test]
fn silent_for_1_2_s_then_back_and_a_new_session_restarts_at_once() {
    let cfg = ClientConfig {
        backoff_max_ns: Nanos::from_ns(1_000 * MS),
        max_hold_ns: Some(Nanos::from_ns(500 * MS)),
        ..ClientConfig::default()
    };
    let mut c = RdtClient::new(cfg);
    // 1 kHz for 1 s, silent 1.2 s (the device ignores requests), then the old stream
    // goes on with its numbering.
    let starts = run(&mut c, 0, 2_300 * MS, |t| {
        let silent = (1_000 * MS..2_200 * MS).contains(&t);
        let n = (t / MS) as u32 + 1;
        (!silent).then(|| dgram(&[rec(n, n)]))
    });
    let in_silence: Vec<u64> = starts
        .iter()
        .copied()
        .filter(|&t| (999 * MS..2_200 * MS).contains(&t))
        .collect();
    // First re-send 50 ms after the last record; never more than the cap apart; and the
    // last one within the cap of the sensor coming back.
    assert_eq!(in_silence.first(), Some(&(999 * MS + 50 * MS)));
    assert!(
        gaps(&in_silence).iter().all(|&d| d <= 125),
        "{in_silence:?}"
    );
    assert!(2_200 * MS - in_silence.last().unwrap() <= 125 * MS);
    assert!(
        starts
            .iter()
            .all(|&t| !(2_200 * MS..2_300 * MS).contains(&t)),
        "back: quiet"
    );
    let h = c.snapshot(Mono::from_ns(2_300 * MS));
    assert_eq!(h.lost, 1200, "the gap of the silence, not suspect: {h:?}");
    assert_eq!(h.suspect, 0);
    assert!(
        c.latest()
            .is_some_and(|s| s.t_ns == Mono::from_ns(2_299 * MS))
    );
    // A new RSI session: the start command goes out at once.
    c.restart_stream(Mono::from_ns(2_300 * MS));
    assert!(
        c.poll_transmit(Mono::from_ns(2_300 * MS))
            .is_some_and(|r| is_start(&r))
    );
}

#[test]
fn bias_goes_first_and_stop_is_final() {
    let mut c = RdtClient::new(ClientConfig {
        set_bias_first: true,
        ..ClientConfig::default()
    });
    assert_eq!(
        c.poll_transmit(Mono::from_ns(0)).map(|r| r.command),
        Some(Command::SetSoftwareBias)
    );
    assert_eq!(
        c.poll_transmit(Mono::from_ns(0)).map(|r| r.command),
        Some(Command::StartRealtime)
    );
    assert_eq!(c.poll_transmit(Mono::from_ns(0)), None);
    c.stop();
    assert_eq!(c.poll_timeout(), Some(Mono::ZERO));
    assert_eq!(
        c.poll_transmit(Mono::from_ns(0)).map(|r| r.command),
        Some(Command::Stop)
    );
    assert_eq!(c.poll_transmit(Mono::from_ns(10_000 * MS)), None);
    assert_eq!(c.poll_timeout(), None);
    c.restart_stream(Mono::from_ns(0));
    assert_eq!(
        c.poll_transmit(Mono::from_ns(0)),
        None,
        "stopped stays stopped"
    );
}

#[test]
fn a_device_restart_after_bias_latches_bias_lost() {
    let mut c = RdtClient::new(ClientConfig {
        set_bias_first: true,
        ..ClientConfig::default()
    });
    c.poll_transmit(Mono::from_ns(0));
    c.poll_transmit(Mono::from_ns(0));
    c.handle_datagram(Mono::from_ns(MS), &dgram(&[rec(1, 0), rec(2, 1)]))
        .unwrap();
    assert!(!c.bias_lost());
    c.handle_datagram(Mono::from_ns(2 * MS), &dgram(&[raw(3, 5)]))
        .unwrap();
    assert!(c.bias_lost());
    assert!(c.published(Mono::from_ns(2 * MS)).bias_lost);
}

#[test]
fn a_finite_request_is_not_restarted_once_it_streams() {
    let mut c = RdtClient::new(ClientConfig {
        sample_count: 5,
        ..ClientConfig::default()
    });
    assert_eq!(
        c.poll_transmit(Mono::from_ns(0)).map(|r| r.sample_count),
        Some(5)
    );
    c.handle_datagram(Mono::from_ns(MS), &dgram(&[rec(1, 1), rec(2, 2)]))
        .unwrap();
    assert_eq!(c.poll_timeout(), None);
    assert_eq!(c.poll_transmit(Mono::from_ns(10_000 * MS)), None);
    assert!(!c.complete());
    c.handle_datagram(Mono::from_ns(2 * MS), &dgram(&[rec(5, 5)]))
        .unwrap();
    assert!(c.complete());
    assert_eq!(c.snapshot(Mono::from_ns(0)).lost, 2);
}

#[test]
fn software_tare_from_good_samples() {
    let mut c = RdtClient::new(ClientConfig {
        tare_samples: 4,
        ..ClientConfig::default()
    });
    c.poll_transmit(Mono::from_ns(0));
    assert_eq!(c.tare(), None);
    let mut bad = rec(2, 2);
    bad.status = 0x8002_0000; // saturation: not a tare sample
    c.handle_datagram(
        Mono::from_ns(MS),
        &dgram(&[rec(1, 1), bad, rec(3, 3), rec(4, 4)]),
    )
    .unwrap();
    assert_eq!((c.tare(), c.tare_progress()), (None, 3));
    c.handle_datagram(Mono::from_ns(2 * MS), &dgram(&[rec(5, 5)]))
        .unwrap();
    let tare = c.tare().unwrap();
    assert_eq!(tare.force[0], 1000.0 / 1e6);
    assert_eq!(c.latest().unwrap().wrench, Wrench::ZERO, "latest is tared");
    let p = c.published(Mono::from_ns(2 * MS));
    assert_eq!((p.sum_count, p.sums[0], p.tare), (4, 4000, tare));
}

#[test]
fn malformed_datagrams_are_counted_and_reported() {
    let mut c = RdtClient::new(ClientConfig::default());
    assert!(matches!(
        c.handle_datagram(Mono::from_ns(0), &[0u8; 35]),
        Err(RdtError::DatagramLength { len: 35 })
    ));
    assert_eq!(c.snapshot(Mono::from_ns(0)).malformed, 1);
    assert!(!c.streaming());
}

proptest::proptest! {
    /// Whatever arrives, the client never panics, keeps its books, never lets the backoff
    /// pass its cap, and hands out at most one start command per call time unless asked.
    #[test]
    fn arbitrary_traffic_keeps_the_invariants(
        events in proptest::collection::vec(
            (0u64..30_000_000, proptest::collection::vec(proptest::num::u8::ANY, 0..80), 0u8..6),
            0..200,
        )
    ) {
        let mut c = RdtClient::new(ClientConfig::default());
        let mut t = 0u64;
        for (dt, bytes, op) in events {
            t += dt;
            match op {
                0 => c.restart_stream(Mono::from_ns(t)),
                1 => { let _ = c.handle_datagram(Mono::from_ns(t), &bytes); }
                _ => {
                    let len = bytes.len() / 36 * 36;
                    let _ = c.handle_datagram(Mono::from_ns(t), bytes.get(..len).unwrap_or(&[]));
                }
            }
            let mut starts = 0;
            while let Some(r) = c.poll_transmit(Mono::from_ns(t)) {
                starts += usize::from(r.command.starts_stream());
                proptest::prop_assert!(starts <= 1);
            }
            if let Some(next) = c.poll_timeout() {
                proptest::prop_assert!(next > Mono::from_ns(t));
            }
            let h = c.snapshot(Mono::from_ns(t));
            proptest::prop_assert!(h.duplicates + h.out_of_order + h.suspect <= h.received);
            proptest::prop_assert!(c.backoff_ns() <= c.config().backoff_cap_ns());
        }
    }
}
