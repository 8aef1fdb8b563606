use super::*;

fn telegram(ipoc: u64) -> Vec<u8> {
    format!("<Rob TYPE=\"KUKA\"><RIst X=\"1.0\"/><IPOC>{ipoc}</IPOC></Rob>").into_bytes()
}

/// What reached the gateway in one cycle: (source, IPOC, fault) per datagram.
type Cycle = Vec<(Source, Option<u64>, Option<Applied>)>;

/// Runs `cycles` cycles through a link built from `spec`; per cycle the
/// (source, IPOC, fault) of what reached the gateway.
fn run(spec: &str, cycles: u64) -> Vec<Cycle> {
    let spec: FaultSpec = spec.parse().unwrap();
    let mut link = Link::new(&spec, Nanos::from_ns(12_000_000));
    let mut out = Vec::new();
    (0..cycles)
        .map(|k| {
            out.clear();
            link.transmit(
                Mono::from_ns(k * 12_000_000),
                &telegram(1_000 + 12 * k),
                &mut out,
            );
            out.iter()
                .map(|d| (d.source, ipoc_of(&d.bytes), d.fault))
                .collect()
        })
        .collect()
}

fn ipocs(per_cycle: &[Cycle]) -> Vec<Vec<u64>> {
    per_cycle
        .iter()
        .map(|c| c.iter().filter_map(|(_, i, _)| *i).collect())
        .collect()
}

#[test]
fn the_example_spec_parses_and_round_trips() {
    let s: FaultSpec = "drop@2s:0.1,replay@3s,forge-ipoc@4s:+99,stranger-port@5s"
        .parse()
        .unwrap();
    assert_eq!(s.faults.len(), 4);
    assert_eq!(s.faults[0].kind, Kind::Drop);
    assert_eq!(s.faults[0].probability, 0.1);
    assert_eq!(s.faults[0].from, At::Ns(2_000_000_000));
    assert_eq!(s.faults[1].kind, Kind::Replay { back: 200 });
    assert_eq!(s.faults[2].kind, Kind::ForgeIpoc { cycles: 99 });
    assert_eq!(s.faults[3].kind, Kind::StrangerPort { cycles: 0 });
    let again: FaultSpec = s.to_string().parse().unwrap();
    assert_eq!(again, s);
    let all = "seed=9, reply-delay@1.5s..2s:2/0.5, corrupt@250c:3, flood@6s..7s:4/20, \
               stranger-ip@0s:-7, reorder:0.25, duplicate@100ms, reply-drop@1s..2s, forge-ipoc@1s:-500";
    let s: FaultSpec = all.parse().unwrap();
    assert_eq!(s.seed, 9);
    assert_eq!(s.faults[0].direction, Direction::ToRobot);
    assert_eq!(s.faults[0].kind, Kind::Delay { cycles: 2 });
    assert_eq!(s.faults[0].until, Some(At::Ns(2_000_000_000)));
    assert_eq!(s.faults[1].from, At::Cycles(250));
    assert_eq!(s.faults[7].kind, Kind::ForgeIpoc { cycles: -500 });
    assert_eq!(s.to_string().parse::<FaultSpec>().unwrap(), s);
    assert!("".parse::<FaultSpec>().unwrap().is_empty());
    assert!("none".parse::<FaultSpec>().unwrap().is_empty());
}

#[test]
fn spec_errors_name_the_item_and_its_offset() {
    let cases = [
        ("drop@2s:0.1,explode@3s", 12, "unknown fault \"explode\""),
        ("drop@2x", 0, "time \"2x\""),
        ("replay@3s..2s", 0, "ends before it starts"),
        ("drop:1.5", 0, "probability"),
        ("forge-ipoc@4s", 0, "IPOC jump"),
        ("forge-ipoc@4s:abc", 0, "whole number"),
        ("delay:0", 0, "count"),
        ("seed=x", 0, "seed"),
        ("drop:0.1/0.2", 0, "at most one argument"),
    ];
    for (text, offset, what) in cases {
        let e = text.parse::<FaultSpec>().unwrap_err().to_string();
        assert!(e.contains(what), "{text}: {e}");
        let at: usize = e
            .trim_start_matches("fault spec byte ")
            .split(':')
            .next()
            .and_then(|n| n.parse().ok())
            .unwrap();
        assert!(at >= offset && at <= text.len(), "{text}: {e}");
    }
}

#[test]
fn a_clean_link_delivers_each_telegram_once_in_its_cycle() {
    let got = run("", 5);
    for (k, c) in got.iter().enumerate() {
        assert_eq!(c, &vec![(Source::Robot, Some(1_000 + 12 * k as u64), None)]);
    }
}

#[test]
fn per_telegram_faults_in_their_window() {
    // Cycle 2..4 dropped, 5 duplicated, 6 reordered behind 7, 8 delayed by 2.
    let got = ipocs(&run(
        "drop@24ms..48ms,duplicate@5c..6c,reorder@6c..7c,delay@8c..9c:2",
        12,
    ));
    assert_eq!(
        got,
        vec![
            vec![1_000],
            vec![1_012],
            vec![],
            vec![],
            vec![1_048],
            vec![1_060, 1_060],
            vec![],
            vec![1_084, 1_072],
            vec![],
            vec![1_108],
            vec![1_096, 1_120],
            vec![1_132],
        ]
    );
}

#[test]
fn injections_come_before_the_cycles_own_telegram() {
    let got = run(
        "replay@10c:5,forge-ipoc@11c:+99,forge-ipoc@12c:-99,stranger-port@13c:+1,stranger-ip@14c",
        15,
    );
    let ipoc = |k: u64| 1_000 + 12 * k;
    assert_eq!(
        got[10],
        vec![
            (Source::Robot, Some(ipoc(5)), Some(Applied::Replayed)),
            (Source::Robot, Some(ipoc(10)), None)
        ]
    );
    assert_eq!(
        got[11][0],
        (Source::Robot, Some(ipoc(11 + 99)), Some(Applied::Forged))
    );
    // Backwards, clamped at 0.
    assert_eq!(got[12][0], (Source::Robot, Some(0), Some(Applied::Forged)));
    assert_eq!(
        got[13][0],
        (
            Source::StrangerPort,
            Some(ipoc(14)),
            Some(Applied::Stranger)
        )
    );
    assert_eq!(
        got[14][0],
        (Source::StrangerIp, Some(ipoc(14)), Some(Applied::Stranger))
    );
    for c in &got[..10] {
        assert_eq!(c.len(), 1);
    }
    // A replay further back than the run so far: the first telegram.
    let got = run("replay@3c", 4);
    assert_eq!(got[3][0].1, Some(1_000));
}

#[test]
fn a_flood_is_deterministic_per_seed() {
    let a = run("seed=4,flood@2c..4c:6/3", 5);
    let b = run("seed=4,flood@2c..4c:6/3", 5);
    let c = run("seed=5,flood@2c..4c:6/3", 5);
    assert_eq!(a, b);
    assert_ne!(a, c);
    assert_eq!(a[2].len(), 7);
    assert_eq!(a[4].len(), 1);
    for (k, cycle) in a.iter().enumerate() {
        for (s, ipoc, f) in cycle {
            if *f == Some(Applied::Flood) {
                assert_eq!(*s, Source::StrangerPort);
                let own = 1_000 + 12 * k as i64;
                let d = ipoc.unwrap() as i64 - own;
                assert!(d % 12 == 0 && d.abs() <= 36, "{d}");
            }
        }
    }
}

#[test]
fn probabilities_follow_the_seed() {
    let count = |spec: &str| run(spec, 1_000).iter().filter(|c| c.is_empty()).count();
    let n = count("seed=1,drop:0.1");
    assert!((60..140).contains(&n), "{n}");
    assert_eq!(n, count("seed=1,drop:0.1"));
    assert_eq!(count("drop:0"), 0);
}

#[test]
fn corruption_flips_bytes_of_a_copy() {
    let spec: FaultSpec = "corrupt@1c..2c:3".parse().unwrap();
    let mut link = Link::new(&spec, Nanos::from_ns(12_000_000));
    let mut out = Vec::new();
    link.transmit(Mono::from_ns(0), &telegram(5), &mut out);
    link.transmit(Mono::from_ns(12_000_000), &telegram(17), &mut out);
    assert_eq!(out[0].bytes, telegram(5));
    assert_ne!(out[1].bytes, telegram(17));
    assert_eq!(out[1].bytes.len(), telegram(17).len());
    assert_eq!(out[1].fault, Some(Applied::Corrupted));
}

#[test]
fn replies_to_strangers_vanish_and_reply_faults_apply() {
    let spec: FaultSpec = "reply-drop@1c..2c,reply-delay@2c..3c:2,reply-duplicate@3c..4c"
        .parse()
        .unwrap();
    let mut link = Link::new(&spec, Nanos::from_ns(12_000_000));
    let mut sent = Vec::new();
    let mut got = Vec::new();
    for k in 0..6u64 {
        sent.clear();
        link.transmit(Mono::from_ns(k * 12_000_000), &telegram(k), &mut sent);
        link.reply(Source::StrangerPort, b"<Sen>x</Sen>");
        link.reply(Source::Robot, format!("r{k}").as_bytes());
        let mut now = Vec::new();
        link.take_replies(&mut now);
        got.push(
            now.iter()
                .map(|r| String::from_utf8_lossy(r).into_owned())
                .collect::<Vec<_>>(),
        );
    }
    assert_eq!(
        got,
        vec![
            vec!["r0"],
            vec![],
            vec![],
            vec!["r3", "r3"],
            vec!["r2", "r4"],
            vec!["r5"],
        ]
    );
    let s = link.stats();
    assert_eq!(s.replies_to_strangers, 6);
    assert_eq!(s.replies_dropped, 1);
    assert_eq!(s.replies_delayed, 1);
    assert_eq!(s.replies_duplicated, 1);
}

#[test]
fn ipoc_helpers() {
    assert_eq!(ipoc_of(&telegram(42)), Some(42));
    assert_eq!(with_ipoc(&telegram(42), 7), Some(telegram(7)));
    assert_eq!(ipoc_of(b"<Rob><IPOC>x</IPOC></Rob>"), None);
    assert_eq!(with_ipoc(b"<Rob></Rob>", 1), None);
}

#[test]
fn a_scenario_carries_its_link_faults() {
    use crate::sim::scenario::Scenario;
    let s = Scenario::parse("[link]\nfaults = \"seed=3,replay@1s:50\"\n", "t.toml", &[]).unwrap();
    assert_eq!(s.link.faults.seed, 3);
    assert_eq!(s.link.faults.faults[0].kind, Kind::Replay { back: 50 });
    let s = Scenario::parse("", "t.toml", &["link.faults=\"drop:0.5\"".into()]).unwrap();
    assert_eq!(s.link.faults.faults[0].probability, 0.5);
    let e = Scenario::parse("[link]\nfaults = \"explode@1s\"\n", "t.toml", &[])
        .unwrap_err()
        .to_string();
    assert!(e.contains("t.toml") && e.contains("explode"), "{e}");
    assert!(
        Scenario::parse("", "t.toml", &[])
            .unwrap()
            .link
            .faults
            .is_empty()
    );
}
