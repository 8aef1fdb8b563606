//! Issue 18: the robot program switches the force-controlled axes and their
//! targets through Tech fields (`control.selection_source`: a bitmask, bit 0 =
//! X … bit 5 = C; `control.target_sources.<axis>`), as it writes the setpoint
//! today. Through the endpoint `serve` runs, telegrams as a KR C2 sends them:
//! a change of selection is bumpless (the switched-on axis holds its command
//! for a cycle and goes on from it; a switched-off one keeps its correction),
//! and a hostile value (1e308, a fraction, bits outside control.axes) is
//! refused for that cycle without stopping the robot.

use std::path::Path;

use forcegate::config::GatewayConfig;
use forcegate::cycle::endpoint::{Handled, RsiEndpoint, SIMULATED_CONTROLLER};
use forcegate::cycle::event::{EventKind, GatewayEvent};
use forcegate::cycle::{CycleOutput, SensorInput};
use forcegate::ft::Wrench;
use forcegate::rsi::config::RsiConfig;
use forcegate::time::Mono;

fn telegram(ipoc: u64, selection: &str, z_target: &str) -> String {
    format!(
        "<Rob TYPE=\"KUKA\"><RIst X=\"500.0\" Y=\"0.0\" Z=\"800.0\" A=\"0.0\" B=\"0.0\" C=\"180.0\"/>\
<Tech C11=\"0\" C12=\"1\" C14=\"{selection}\" C15=\"{z_target}\"/><IPOC>{ipoc}</IPOC></Rob>"
    )
}

struct Cell {
    e: RsiEndpoint,
    k: u64,
    out: Vec<u8>,
    /// 1 N·m about the tool's Y pressed on the part (the sensor, mounted as
    /// the tool, reads the reaction −1 N·m): B turns when selected; and the
    /// events the endpoint emits.
    io: (SensorInput, Vec<GatewayEvent>),
}

impl Cell {
    fn new() -> Self {
        let rsi = RsiConfig::load(Path::new("rsi_configs/krc2/ethernet_udp.xml")).unwrap();
        let cfg = GatewayConfig::load(
            Path::new("rsi_configs/gateway/align_flat_tool.toml"),
            &[
                "control.selection_source=\"Tech.C14\"".into(),
                "control.target_sources.Z=\"Tech.C15\"".into(),
                "control.turn_about=\"tcp\"".into(),
                "sensor.processing.tare.at_start=false".into(),
                "rsi.clock_check=false".into(),
            ],
        )
        .unwrap();
        Self {
            e: RsiEndpoint::new(&rsi, &cfg).unwrap(),
            k: 0,
            out: Vec::new(),
            io: (
                SensorInput {
                    wrench: Some(Wrench::from([0.0, 0.0, 0.0, 0.0, -1.0, 0.0])),
                    samples: 10,
                    usable: true,
                },
                Vec::new(),
            ),
        }
    }

    fn step(&mut self, selection: &str, z_target: &str) -> CycleOutput {
        let t = telegram(1_000 + 12 * self.k, selection, z_target);
        self.k += 1;
        let h = self.e.exchange(
            Mono::from_ns(0),
            SIMULATED_CONTROLLER,
            t.as_bytes(),
            &mut self.io,
            &mut self.out,
        );
        assert_eq!(h, Handled::Reply, "cycle {}", self.k);
        let out = self.e.last().1;
        assert_eq!(out.stop, None, "cycle {}", self.k);
        out
    }
}

#[test]
fn the_robot_program_selects_axes_and_targets_bumplessly_and_hostile_values_are_refused() {
    let mut c = Cell::new();
    // Z only (4): B and C hold zero, Z moves at Ẋ_d = 10 mm/s (from the config,
    // the telegram's Z target 10 is the same) along the tool's Z (base −Z).
    let mut last = CycleOutput::default();
    for _ in 0..5 {
        last = c.step("4", "10");
        assert!(!last.task_refused);
        assert_eq!(&last.absolute[3..], &[0.0; 3]);
    }
    let z = last.absolute[2];
    assert!(z < 0.0, "{z}");
    // Z and B (4 + 16): the first cycle holds B where it is (no step), then B turns.
    let first = c.step("20", "10");
    assert!(!first.task_refused);
    assert_eq!(
        &first.absolute[3..],
        &[0.0; 3],
        "bumpless: B holds for a cycle"
    );
    let turning = c.step("20", "10");
    assert!(turning.absolute[4] != 0.0, "{:?}", turning.absolute);
    // Hostile selections: refused, the selection in effect (Z + B) goes on.
    for bad in ["1e308", "2.5", "64", "-4", "1", "21"] {
        let before = c.e.last().1.absolute;
        let out = c.step(bad, "10");
        assert!(out.task_refused, "{bad} accepted");
        assert!(
            out.absolute[4] != before[4] && out.absolute[2] != before[2],
            "{bad}: Z and B stopped"
        );
    }
    // B switched off again: its correction stays where it is, no step back.
    let on = c.step("20", "10").absolute;
    let off = c.step("4", "10").absolute;
    assert_eq!(off[4], on[4], "B keeps its correction");
    assert_eq!(c.step("4", "10").absolute[4], on[4]);
    // Targets: 1e308 mm/s is refused (beyond control.limits.max_rate), 20 taken.
    let a = c.step("4", "1e308");
    assert!(a.task_refused);
    let b = c.step("4", "20");
    assert!(!b.task_refused);
    let c2 = c.step("4", "20");
    // Free space: Ẋ_d·d/d_free = 20·5/10 = 10 mm/s along −Z, 0.12 mm per cycle.
    assert!(
        ((b.absolute[2] - c2.absolute[2]) - 0.12).abs() < 1e-9,
        "{b:?} {c2:?}"
    );
    // The refusals are visible: every refused telegram counted (6 selections,
    // 1 target), one event when a run of refusals begins (IPOC 1 000 + 12·k of
    // its first telegram, with the selection it carried) and one when it ends.
    assert_eq!(c.e.stats().tasks_refused, 7);
    let mut refused = Vec::new();
    let mut accepted = Vec::new();
    for ev in &c.io.1 {
        match ev.kind {
            EventKind::TaskRefused { ipoc, selection } => {
                assert!(ev.kind.to_string().contains("tasks_refused"), "{}", ev.kind);
                refused.push((ipoc, selection));
            }
            EventKind::TaskAccepted { ipoc } => accepted.push(ipoc),
            _ => {}
        }
    }
    assert_eq!(refused, [(1_000 + 12 * 7, 1e308), (1_000 + 12 * 16, 4.0)]);
    assert_eq!(accepted, [1_000 + 12 * 13, 1_000 + 12 * 17]);
}

#[test]
fn selection_and_target_sources_need_per_axis_mode_and_a_declared_field() {
    let load = |sets: &[&str]| {
        GatewayConfig::load(
            Path::new("rsi_configs/gateway/damping.toml"),
            &sets.iter().map(|s| s.to_string()).collect::<Vec<_>>(),
        )
    };
    let e = load(&["control.selection_source=\"Tech.C14\""]).unwrap_err();
    assert!(e.to_string().contains("control.selection_source"), "{e}");
    let e = load(&[
        "control.axes=[false,false,true,false,true,false]",
        "control.approach.enabled=false",
        "control.per_axis.B.torque.d=0.1",
        "control.target_sources.B=\"Tech.C15\"",
    ])
    .unwrap_err();
    assert!(e.to_string().contains("max_torque"), "{e}");
    // A field the controller does not send is refused by the endpoint (serve, check-config).
    let rsi = RsiConfig::load(Path::new("rsi_configs/krc2/ethernet_udp.xml")).unwrap();
    let cfg = GatewayConfig::load(
        Path::new("rsi_configs/gateway/align_flat_tool.toml"),
        &["control.selection_source=\"Tech.C99\"".into()],
    )
    .unwrap();
    let e = RsiEndpoint::new(&rsi, &cfg).err().expect("refused");
    assert!(e.to_string().contains("Tech.C99"), "{e}");
}
