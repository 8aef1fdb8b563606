//! The one validation path: a table of bad configs and flags, each refused with the
//! message that names key, value, valid range and source — through the library
//! function `serve` and `check-config` share, and for a few cases through both real
//! commands, which must print the same line (and `serve` must not start). Plus the
//! exact texts of representative errors and the rule that no message repeats its
//! cause.

use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use forcegate::config::{ConfigError, ServeInputs};
use forcegate::gateway::server::Gateway;

/// A scratch directory of this test binary (removed and re-created per name).
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "forcegate-config-validation-{}-{name}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

fn xml_text() -> String {
    std::fs::read_to_string(repo("rsi_configs/krc2/ethernet_udp.xml")).expect("xml")
}

/// The base config: valid, served with a sensor. Line numbers matter below.
fn base(xml: &Path) -> String {
    format!(
        "[rsi]
ethernet_config = {xml:?}
cycle = \"12ms\"
decimals = 4

[sensor]
address = \"192.168.1.1:49152\"
counts_per_force = 1000000.0

[control]
law = \"damping\"

[control.damping]
d = 5.0
velocity = 10.0

[control.limits]
max_force = 1000.0
"
    )
}

/// The serve inputs every case starts from: the controller's IP named
/// (`--allow 127.0.0.1`), as a force law requires.
fn served() -> ServeInputs {
    ServeInputs {
        allow: vec!["127.0.0.1".parse().expect("ip")],
        ..ServeInputs::default()
    }
}

struct Env {
    dir: PathBuf,
    gw: PathBuf,
    port0: PathBuf,
    nostop: PathBuf,
}

fn env(name: &str) -> Env {
    let dir = scratch(name);
    let xml = dir.join("ethernet.xml");
    std::fs::write(&xml, xml_text()).expect("xml");
    let port0 = dir.join("port0.xml");
    std::fs::write(
        &port0,
        xml_text().replace("<PORT>49152</PORT>", "<PORT>0</PORT>"),
    )
    .expect("xml");
    let nostop = dir.join("nostop.xml");
    let text: String = xml_text()
        .lines()
        .filter(|l| !l.contains("TAG=\"Stop\""))
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(&nostop, text).expect("xml");
    let gw = dir.join("gw.toml");
    std::fs::write(&gw, base(&xml)).expect("toml");
    Env {
        dir,
        gw,
        port0,
        nostop,
    }
}

/// A case: how the file differs from the base, the arguments, the expected message.
struct Case {
    /// Replace this line of the base (1-based) with the text ("" deletes it), or
    /// append the text (line 0).
    edit: Option<(usize, &'static str)>,
    sets: &'static [&'static str],
    sensor: Option<&'static str>,
    listen: Option<&'static str>,
    /// `--rsi-config`: "port0", "nostop" or a path.
    rsi_config: Option<&'static str>,
    /// The whole message, `{F}` = the config file, `{D}` = the scratch dir; a
    /// trailing `…` means "starts with".
    expect: &'static str,
    /// Leave out `--allow 127.0.0.1`.
    no_allow: bool,
    /// Listen where the XML's IP_NUMBER says (the process test adds no
    /// `--listen 127.0.0.1:0`).
    xml_listen: bool,
}

const C: Case = Case {
    edit: None,
    sets: &[],
    sensor: None,
    listen: None,
    rsi_config: None,
    expect: "",
    no_allow: false,
    xml_listen: false,
};

fn cases() -> Vec<Case> {
    vec![
        // The refusal names rsi.allow where it is (or is not) written, not control.law.
        Case {
            no_allow: true,
            expect: "{F} (default): rsi.allow = []: a force law needs the controller's IP (rsi.allow or --allow IP), or --latch-first to trust the first sender",
            ..C
        },
        Case {
            no_allow: true,
            edit: Some((4, "decimals = 4\nallow = []")),
            expect: "{F}:5: rsi.allow = []: a force law needs the controller's IP (rsi.allow or --allow IP), or --latch-first to trust the first sender",
            ..C
        },
        Case {
            no_allow: true,
            sets: &["rsi.allow=[\"0.0.0.0\"]"],
            expect: "--set: rsi.allow = 0.0.0.0: must be the controller's unicast IP: the unspecified address is no sender's (an allow list of it matches nothing; leave rsi.allow empty and use --latch-first to accept the first sender)",
            ..C
        },
        Case {
            no_allow: true,
            sets: &["rsi.allow=[\"127.0.0.1\", \"::\"]"],
            expect: "--set: rsi.allow = ::: must be the controller's unicast IP: the unspecified address is no sender's …",
            ..C
        },
        Case {
            no_allow: true,
            sets: &["rsi.allow=[\"224.0.0.1\"]"],
            expect: "--set: rsi.allow = 224.0.0.1: must be the controller's unicast IP: a multicast address is no sender's",
            ..C
        },
        Case {
            no_allow: true,
            sets: &["rsi.allow=[\"255.255.255.255\"]"],
            expect: "--set: rsi.allow = 255.255.255.255: must be the controller's unicast IP: the broadcast address is no sender's",
            ..C
        },
        // A loopback listen the allowed (remote) controller can never reach:
        // refused naming the line to change — the XML's IP_NUMBER, or the flag.
        Case {
            no_allow: true,
            xml_listen: true,
            sets: &["rsi.allow=[\"192.168.1.10\"]"],
            expect: "{D}/ethernet.xml:13: rsi.listen = 127.0.0.1:49152 (IP_NUMBER): the gateway would listen on loopback only, where the controller at 192.168.1.10 (rsi.allow) can never reach it (on the robot: an ERX timeout): set IP_NUMBER on this line to the cell PC's address on the robot network, or pass --listen 0.0.0.0:49152 (rsi.listen = \"0.0.0.0:49152\")",
            ..C
        },
        Case {
            no_allow: true,
            listen: Some("127.0.0.1:0"),
            sets: &["rsi.allow=[\"127.0.0.1\", \"10.0.0.7\"]"],
            expect: "--listen: rsi.listen = 127.0.0.1:0: the gateway would listen on loopback only, where the controller at 10.0.0.7 (rsi.allow) can never reach it (on the robot: an ERX timeout): listen on the cell PC's address on the robot network, or on all of them (--listen 0.0.0.0:0 or rsi.listen = \"0.0.0.0:0\")",
            ..C
        },
        // A force law without a force limit (0 = off, the default) is not served.
        Case {
            edit: Some((18, "")),
            expect: "{F} (default): control.limits.max_force = 0: is off, and control.law = damping is a force law: set control.limits.max_force to the largest force (N) the tool, sensor and part may take — above it the gateway stops RSI (the shipped configs use 1000)",
            ..C
        },
        Case {
            edit: Some((18, "max_force = 0.0")),
            expect: "{F}:18: control.limits.max_force = 0: is off, and control.law = damping is a force law: …",
            ..C
        },
        // Findings in file order, not in check order: [control] (line 14) is
        // checked before [sensor] (line 8) and [rsi] (line 4); the flag last.
        Case {
            edit: Some((
                18,
                "max_force = -5.0\n\n[rsi.realtime]\nfifo_priority = 120",
            )),
            sets: &["sensor.counts_per_force=0"],
            expect: "3 invalid values:\n  {F}:18: control.limits.max_force = -5: must be ≥ 0 (0 = off)\n  {F}:21: rsi.realtime.fifo_priority = 120: must be 0..=99\n  --set: sensor.counts_per_force = 0: must be > 0",
            ..C
        },
        Case {
            sets: &["rsi.confirmations=0"],
            expect: "--set: rsi.confirmations = 0: must be 1..=10",
            ..C
        },
        Case {
            sets: &["rsi.peer_timeout_cycles=0"],
            expect: "--set: rsi.peer_timeout_cycles = 0: must be 1..=100000",
            ..C
        },
        Case {
            sets: &["rsi.restart_gap_cycles=2"],
            expect: "--set: rsi.restart_gap_cycles = 2: must be 10..=100000",
            ..C
        },
        Case {
            sets: &["control.damping.d=2", "cell.dead_time=\"60ms\""],
            expect: "--set: control.damping.d = 2: the pre-flight finds the law unstable on [cell] …",
            ..C
        },
        Case {
            // Beyond what the analysis models: not served as if it were stable.
            sets: &["cell.dead_time=\"3100ms\""],
            expect: "--set: cell.dead_time = 3s 100ms: the pre-flight cannot analyse the law on [cell]: …",
            ..C
        },
        Case {
            // check-config said ok where serve refused (review finding).
            sets: &["control.reset_source=\"Tech.C99\""],
            expect: "--set: control.reset_source = Tech.C99: not in the SEND list of …",
            ..C
        },
        Case {
            sets: &[
                "control.setpoint_source=\"Tech.C11\"",
                "control.reset_source=\"Tech.C11\"",
            ],
            expect: "--set: control.reset_source = Tech.C11: is also control.setpoint_source: each needs its own field",
            ..C
        },
        Case {
            // Per-axis mode's selection and targets: check-config said ok
            // where serve refused (review 18b finding).
            sets: &[
                "control.axes=[false,false,true,false,false,false]",
                "control.selection_source=\"Tech.C99\"",
            ],
            expect: "--set: control.selection_source = Tech.C99: not in the SEND list of …",
            ..C
        },
        Case {
            sets: &[
                "control.axes=[false,false,true,false,false,false]",
                "control.target_sources.Z=\"Tech.C98\"",
            ],
            expect: "--set: control.target_sources.Z = Tech.C98: not in the SEND list of …",
            ..C
        },
        Case {
            sets: &[
                "control.axes=[false,false,true,false,false,false]",
                "control.setpoint_source=\"Tech.C11\"",
                "control.selection_source=\"Tech.C11\"",
            ],
            expect: "--set: control.selection_source = Tech.C11: is also control.setpoint_source: each needs its own field",
            ..C
        },
        Case {
            sets: &[
                "sensor.address=\"127.0.0.1:49152\"",
                "rsi.listen=\"127.0.0.1:49152\"",
            ],
            expect: "--set: sensor.address = 127.0.0.1:49152: is the gateway's own RSI address …",
            ..C
        },
        Case {
            sets: &["record.dir=\"/etc/passwd\""],
            expect: "--set: record.dir = /etc/passwd: cannot be written: /etc/passwd is not a directory",
            ..C
        },
        Case {
            sets: &["record.dir=\"\""],
            expect: "--set: record.dir = : is empty (a directory, or --no-record)",
            ..C
        },
        // No filesystem has 8 EiB free: refused whatever this machine has.
        Case {
            sets: &[
                "record.dir=\".\"",
                "record.min_free_space=9223372036854775807",
            ],
            expect: "--set: record.min_free_space = 9223372036854775807: is more than the filesystem of . has free (`df -B1 .`): free space, lower it (0 = no check) or --no-record",
            ..C
        },
        Case {
            sets: &["control.damping.d=-3"],
            expect: "--set: control.damping.d = -3: must be > 0",
            ..C
        },
        Case {
            sets: &["sensor.counts_per_force=-1e6"],
            expect: "--set: sensor.counts_per_force = -1000000: must be > 0",
            ..C
        },
        Case {
            sets: &["sensor.counts_per_force=0"],
            expect: "--set: sensor.counts_per_force = 0: must be > 0",
            ..C
        },
        Case {
            sets: &["sensor.counts_per_torque=nan"],
            expect: "--set: sensor.counts_per_torque = NaN: must be > 0",
            ..C
        },
        Case {
            sets: &["sensor.stale_after=0s"],
            expect: "--set: sensor.stale_after = 0s: must be ≥ 1ms and ≤ 1s",
            ..C
        },
        Case {
            sets: &["sensor.max_hold=0s"],
            expect: "--set: sensor.max_hold = 0s: must be ≥ 1ms and ≤ 1h",
            ..C
        },
        Case {
            sets: &["control.limits.max_force=-5"],
            expect: "--set: control.limits.max_force = -5: must be ≥ 0 (0 = off)",
            ..C
        },
        Case {
            sets: &["control.limits.max_correction=0"],
            expect: "--set: control.limits.max_correction = 0: must be > 0",
            ..C
        },
        // Issue 18's task frame and torque laws.
        Case {
            sets: &["control.frame=\"tool\""],
            expect: "--set: control.frame = tool: the tool frame is a per-axis mode (set control.axes)",
            ..C
        },
        Case {
            sets: &["control.turn_about=\"contact\""],
            expect: "--set: control.turn_about = contact: turning about the contact needs a rotational axis (A, B or C) in control.axes",
            ..C
        },
        Case {
            sets: &[
                "control.axes=[false,false,true,false,true,false]",
                "control.approach.enabled=false",
            ],
            expect: "{F} (default): control.per_axis.B.torque: a selected rotational axis runs the torque law: set its d (N·m·s/deg) and torque (N·m)",
            ..C
        },
        Case {
            sets: &[
                "control.axes=[false,false,true,false,true,false]",
                "control.approach.enabled=false",
                "control.per_axis.B.torque.d=0",
            ],
            expect: "--set: control.per_axis.B.torque.d = 0: must be > 0 and ≤ 1e6 N·m·s/deg",
            ..C
        },
        // A finite 1e308 τ_d made u = τ_d/d inf and the cycle panicked in the
        // rate limit (review 18b finding); d and stiffness bounded alike.
        Case {
            sets: &[
                "control.axes=[false,false,true,false,true,false]",
                "control.approach.enabled=false",
                "control.per_axis.B.torque.d=0.1",
                "control.per_axis.B.torque.torque=1e308",
            ],
            expect: "--set: control.per_axis.B.torque.torque = 1e308: must be within ±10000 N·m",
            ..C
        },
        Case {
            sets: &[
                "control.axes=[false,false,true,false,true,false]",
                "control.approach.enabled=false",
                "control.per_axis.B.torque.d=1e308",
            ],
            expect: "--set: control.per_axis.B.torque.d = 1e308: must be > 0 and ≤ 1e6 N·m·s/deg",
            ..C
        },
        Case {
            sets: &[
                "control.axes=[false,false,true,false,true,false]",
                "control.approach.enabled=false",
                "control.per_axis.B.torque.d=0.1",
                "control.per_axis.B.torque.stiffness=1e308",
            ],
            expect: "--set: control.per_axis.B.torque.stiffness = 1e308: must be > 0 and ≤ 1e6 N·m/deg",
            ..C
        },
        Case {
            sets: &[
                "control.axes=[false,false,true,false,true,false]",
                "control.approach.enabled=false",
                "control.per_axis.B.torque.lead=\"9s\"",
            ],
            expect: "--set: control.per_axis.B.torque.lead = 9s: must be 0s..=5s",
            ..C
        },
        Case {
            sets: &[
                "control.axes=[false,false,true,false,false,false]",
                "control.approach.enabled=false",
                "control.per_axis.Z.torque.d=1",
            ],
            expect: "--set: control.per_axis.Z.torque = …",
            ..C
        },
        Case {
            sets: &["control.selection_source=\"Tech.C14\""],
            expect: "--set: control.selection_source = Tech.C14: a run-time selection is per-axis mode's (set control.axes: the axes it may select)",
            ..C
        },
        Case {
            sets: &[
                "control.axes=[false,false,true,false,true,false]",
                "control.per_axis.B.torque.d=0.1",
                "control.target_sources.B=\"Tech.C15\"",
            ],
            expect: "--set: control.target_sources = …",
            ..C
        },
        Case {
            sets: &["control.limits.per_axis.Z.max_force=50"],
            expect: "--set: control.limits.per_axis = { Z = { max_force = 50.0 } }: per-axis limits need per-axis mode (set control.axes)",
            ..C
        },
        Case {
            sets: &[
                "control.axes=[false,false,true,false,true,false]",
                "control.per_axis.B.torque.d=0.1",
                "control.limits.per_axis.Z.max_rate=150",
            ],
            expect: "--set: control.limits.per_axis.Z.max_rate = 150: must be > 0 and ≤ control.limits.max_rate (mm/s)",
            ..C
        },
        Case {
            sets: &[
                "control.axes=[false,false,true,false,true,false]",
                "control.per_axis.B.torque.d=0.1",
                "control.limits.per_axis.B.max_force=8",
            ],
            expect: "--set: control.limits.per_axis.B.max_force = 8: max_force is for X, Y, Z (N); max_torque for A, B, C (N·m)",
            ..C
        },
        Case {
            sets: &[
                "control.axes=[false,false,true,false,true,false]",
                "control.per_axis.B.torque.d=0.1",
                "control.limits.per_axis.B.max_torque=0",
            ],
            expect: "--set: control.limits.per_axis.B.max_torque = 0: must be > 0 and ≤ 10000 N·m: a larger limit is no limit for a robot",
            ..C
        },
        Case {
            // It bounds the telegram's torque target: 1e308 let one overflow.
            sets: &[
                "control.axes=[false,false,true,false,true,false]",
                "control.per_axis.B.torque.d=0.1",
                "control.limits.per_axis.B.max_torque=1e308",
            ],
            expect: "--set: control.limits.per_axis.B.max_torque = 1e308: must be > 0 and ≤ 10000 N·m: …",
            ..C
        },
        Case {
            sets: &["control.tracking.time_constant=\"0s\""],
            expect: "--set: control.tracking.time_constant = 0s: must be 10ms..=5s",
            ..C
        },
        Case {
            sets: &[
                "control.tracking.enabled=true",
                "control.tracking.max_rate=1000",
            ],
            expect: "--set: control.tracking.max_rate = 1000: must be > 0 and ≤ control.limits.max_rate (mm/s)",
            ..C
        },
        Case {
            sets: &["control.tracking.length=0"],
            expect: "--set: control.tracking.length = 0: must be 0.5..=1000 mm",
            ..C
        },
        Case {
            sets: &["control.tracking.hold=\"20s\""],
            expect: "--set: control.tracking.hold = 20s: must be 0s..=10s",
            ..C
        },
        Case {
            sets: &["control.limits.max_rate=-1"],
            expect: "--set: control.limits.max_rate = -1: must be > 0",
            ..C
        },
        Case {
            sets: &["rsi.cycle=0s"],
            expect: "--set: rsi.cycle = 0s: must be ≥ 1ms and ≤ 1s",
            ..C
        },
        Case {
            sets: &["rsi.cycle=2s"],
            expect: "--set: rsi.cycle = 2s: must be ≥ 1ms and ≤ 1s",
            ..C
        },
        Case {
            sets: &["rsi.cycle=12500us"],
            expect: "--set: rsi.cycle = 12ms 500us: must be whole milliseconds (the IPOC counts milliseconds)",
            ..C
        },
        Case {
            sets: &["rsi.late_after=0s"],
            expect: "--set: rsi.late_after = 0s: must be ≥ 1ms and ≤ 1s",
            ..C
        },
        Case {
            sets: &["rsi.decimals=12"],
            expect: "--set: rsi.decimals = 12: must be 0..=9",
            ..C
        },
        Case {
            sets: &["rsi.realtime.fifo_priority=120"],
            expect: "--set: rsi.realtime.fifo_priority = 120: must be 0..=99",
            ..C
        },
        Case {
            sets: &["cell.stiffness=0"],
            expect: "--set: cell.stiffness = 0: must be > 0",
            ..C
        },
        // Huge values in exponent notation, durations with their unit, an empty path named.
        Case {
            sets: &["cell.stiffness=-1e308"],
            expect: "--set: cell.stiffness = -1e308: must be > 0",
            ..C
        },
        Case {
            sets: &["cell.stiffness=1e308"],
            expect: "{F}:11: control.law = damping: the pre-flight finds the law unstable on [cell] (c_E = 1e308 N/mm, T_Rob = 500ms, T_d = 36ms): …",
            ..C
        },
        Case {
            sets: &["control.identification.duration=\"1ms\""],
            expect: "--set: control.identification.duration = 1ms: must be 0.5 s ..= 10 min",
            ..C
        },
        Case {
            edit: Some((2, "ethernet_config = \"\"")),
            expect: "{F}:2: rsi.ethernet_config = \"\": is empty: set it to the controller's Ethernet config (KUKA XML), or leave it out and pass --rsi-config",
            ..C
        },
        Case {
            sets: &["control.gain_switching.force_on=1"],
            expect: "--set: control.gain_switching.force_on = 1: must be > control.gain_switching.force_off",
            ..C
        },
        Case {
            sets: &["sensor.processing.tool_load.mass=-1"],
            expect: "--set: sensor.processing.tool_load.mass = -1: must be finite and ≥ 0",
            ..C
        },
        Case {
            // Issue 18's tool load: a hostile 1e300 kg was accepted, and its weight
            // swamped every contact force in rounding (the law pressed blind).
            sets: &["sensor.processing.tool_load.mass=1e300"],
            expect: "--set: sensor.processing.tool_load.mass = 1e300: must be ≤ 10000 kg (no robot carries more; a larger weight drowns the contact force in rounding)",
            ..C
        },
        Case {
            sets: &["sensor.processing.tool_load.cog=[0, 0, 1e9]"],
            expect: "--set: sensor.processing.tool_load.cog = [0.0, 0.0, 1000000000.0]: every component must be within ±10000 mm of the sensor",
            ..C
        },
        Case {
            // A finite 1e300 turned every processed wrench into inf or NaN.
            sets: &["sensor.processing.gravity=[0, 0, -1e6]"],
            expect: "--set: sensor.processing.gravity = [0.0, 0.0, -1000000.0]: its magnitude must be ≤ 20 m/s² (Earth's is 9.81)",
            ..C
        },
        Case {
            sets: &[
                "sensor.processing.gravity=[0, 0, 0]",
                "sensor.processing.tool_load.mass=2",
            ],
            expect: "--set: sensor.processing.gravity = [0.0, 0.0, 0.0]: its magnitude must be ≥ 1 m/s² with a tool_load.mass (Earth's is 9.81; without it the load is not compensated)",
            ..C
        },
        Case {
            sets: &["sensor.processing.sensor_to_tool.abc=[0, 1e6, 0]"],
            expect: "--set: sensor.processing.sensor_to_tool.abc = [0.0, 1000000.0, 0.0]: every angle must be within ±360°",
            ..C
        },
        Case {
            sets: &["sensor.processing.tare.bias=[0, 0, 1e6, 0, 0, 0]"],
            expect: "--set: sensor.processing.tare.bias = [0.0, 0.0, 1000000.0, 0.0, 0.0, 0.0]: every component must be within ±100000 N (N·m): beyond any sensor's range",
            ..C
        },
        Case {
            sets: &["rsi.decimals=12", "sensor.stale_after=5s"],
            expect: "2 invalid values:\n  --set: rsi.decimals = 12: must be 0..=9\n  --set: sensor.stale_after = 5s: must be ≥ 1ms and ≤ 1s",
            ..C
        },
        // Unknown keys, wrong types, bad durations, --set typos.
        Case {
            sets: &["rsi.cycl=4ms"],
            expect: "--set rsi.cycl=4ms: rsi.cycl: unknown field `cycl`, expected one of …",
            ..C
        },
        // A typo in a table the override created is the override's, not the file's.
        Case {
            sets: &["nope.key=1"],
            expect: "--set nope.key=1: nope: unknown field `nope`, expected one of …",
            ..C
        },
        Case {
            sets: &["control.dampng.d=5"],
            expect: "--set control.dampng.d=5: control.dampng: unknown field `dampng`, expected one of …",
            ..C
        },
        Case {
            sets: &["robot.tool.0=5"],
            expect: "--set robot.tool.0=5: `0` indexes an array, which --set cannot do: set the whole array, e.g. --set 'robot.tool=[…]'",
            ..C
        },
        Case {
            sets: &["control.schedule[0].at=1s"],
            expect: "--set control.schedule[0].at=1s: `schedule[0]` indexes an array, which --set cannot do: set the whole array, e.g. --set 'control.schedule=[…]'",
            ..C
        },
        Case {
            sets: &["rsi.cycle=4"],
            expect: "--set rsi.cycle=4: rsi.cycle: invalid duration 4: a bare number is not a duration; write it with its unit, e.g. \"4ms\" (or \"4s\" if seconds were meant)",
            ..C
        },
        // A bare number on a cycle-scale key hints milliseconds, elsewhere seconds.
        Case {
            edit: Some((3, "cycle = 12")),
            expect: "{F}:3: rsi.cycle: invalid duration 12: a bare number is not a duration; write it with its unit, e.g. \"12ms\" (or \"12s\" if seconds were meant)",
            ..C
        },
        Case {
            sets: &["record.max_duration=60"],
            expect: "--set record.max_duration=60: record.max_duration: invalid duration 60: a bare number is not a duration; write it with its unit, e.g. \"60s\" or \"500ms\"",
            ..C
        },
        Case {
            sets: &["rsi.cycle=fast"],
            expect: "--set rsi.cycle=fast: rsi.cycle: invalid duration \"fast\": …",
            ..C
        },
        Case {
            sets: &["control.law=dampng"],
            expect: "--set control.law=dampng: control.law: unknown variant `dampng`, expected one of …",
            ..C
        },
        Case {
            sets: &["rsi.decimals=six"],
            expect: "--set rsi.decimals=six: rsi.decimals: invalid type: string \"six\", expected u8",
            ..C
        },
        Case {
            sets: &["novalue"],
            expect: "--set \"novalue\": expected KEY=VALUE with a dotted KEY (e.g. control.damping.d=5)",
            ..C
        },
        Case {
            sets: &["control.law.x=1"],
            expect: "--set control.law.x=1: `control.law` is not a table",
            ..C
        },
        // The file: unknown key, syntax, type, range — with its line.
        Case {
            edit: Some((0, "\n[sensor.processing]\nmas = 2\n")),
            expect: "{F}:21: sensor.processing.mas: unknown field `mas`, expected one of …",
            ..C
        },
        Case {
            edit: Some((14, "d = ")),
            expect: "{F}:14:5: …",
            ..C
        },
        Case {
            edit: Some((4, "decimals = \"four\"")),
            expect: "{F}:4: rsi.decimals: invalid type: string \"four\", expected u8",
            ..C
        },
        Case {
            edit: Some((8, "counts_per_force = 0.0")),
            expect: "{F}:8: sensor.counts_per_force = 0: must be > 0",
            ..C
        },
        Case {
            edit: Some((3, "cycle = 0.012")),
            expect: "{F}:3: rsi.cycle: invalid duration 0.012: a bare number is not a duration; write it with its unit, e.g. \"0.012s\" or \"500ms\"",
            ..C
        },
        // What serve refuses before it binds.
        Case {
            edit: Some((7, "")),
            expect: "{F}:11: control.law = damping: needs a force sensor: set sensor.address or pass --sensor (or commission against a virtual surface: --virtual-environment FILE)",
            ..C
        },
        Case {
            edit: Some((2, "")),
            expect: "{F} (default): rsi.ethernet_config: not set: set it to the controller's Ethernet config (KUKA XML) or pass --rsi-config",
            ..C
        },
        Case {
            sets: &["sensor.virtual_environment=\"/nonexistent/wall.toml\""],
            expect: "--set: sensor.virtual_environment = /nonexistent/wall.toml: cannot be used together with sensor.address = 192.168.1.1:49152 (the config's [sensor] address or --sensor): the virtual environment replaces the F/T sensor; remove one of them",
            ..C
        },
        Case {
            sensor: Some("127.0.0.1:0"),
            expect: "--sensor: sensor.address = 127.0.0.1:0: must be the sensor's IP and port (port 1..65535, not 0.0.0.0)",
            ..C
        },
        Case {
            rsi_config: Some("port0"),
            listen: Some("127.0.0.1:0"),
            expect: "{D}/port0.xml:15: <PORT> value \"0\" is invalid: expected a port number 1..65535",
            ..C
        },
        Case {
            rsi_config: Some("{D}/missing.xml"),
            expect: "--rsi-config: rsi.ethernet_config = {D}/missing.xml: cannot read the controller's Ethernet config: No such file or directory (os error 2) (a relative path written in a config file is taken against its directory)",
            ..C
        },
        Case {
            rsi_config: Some("nostop"),
            sets: &["rsi.require_stop=true"],
            expect: "--set: rsi.require_stop = true: the controller's RECEIVE list ({D}/nostop.xml) has no Stop element, so the gateway cannot stop RSI for control.law = damping (max_force, max_hold)",
            ..C
        },
        // A limit that is no limit, and a configured setpoint beyond the
        // range a telegram's must keep (the new-user review, issue 20).
        Case {
            sets: &["control.limits.max_rate=1e9"],
            expect: "--set: control.limits.max_rate = 1e9: must be ≤ 1000 mm/s: a larger limit is no limit for a robot",
            ..C
        },
        Case {
            sets: &["control.damping.velocity=1e6"],
            expect: "--set: control.damping.velocity = 1000000: must be within ±…",
            ..C
        },
        Case {
            edit: Some((0, "\n[live]\nlisten = \"0.0.0.0:8765\"\n")),
            expect: "{F}:21: live.listen = 0.0.0.0:8765: must be a loopback address …",
            ..C
        },
        Case {
            sets: &["live.listen=\"192.0.2.7:8765\""],
            expect: "--set: live.listen = 192.0.2.7:8765: must be a loopback address (127.0.0.1:8765, [::1]:8765): the live view has no authentication; set live.allow_remote = true to serve it on another address",
            ..C
        },
        // Two TCP listeners of one process on one port: serve would fail to
        // bind the second after check-config said ok (the issue 19 review).
        Case {
            sets: &[
                "live.listen=\"127.0.0.1:8765\"",
                "metrics.listen=\"127.0.0.1:8765\"",
            ],
            expect: "--set: live.listen = 127.0.0.1:8765: the same TCP port as metrics.listen = 127.0.0.1:8765: give the live view a port of its own",
            ..C
        },
    ]
}

impl Case {
    fn file(&self, e: &Env) -> PathBuf {
        let Some((line, text)) = self.edit else {
            return e.gw.clone();
        };
        let base = std::fs::read_to_string(&e.gw).expect("base");
        let edited = if line == 0 {
            format!("{base}{text}")
        } else {
            base.lines()
                .enumerate()
                .map(|(i, l)| if i + 1 == line { text } else { l })
                .map(|l| format!("{l}\n"))
                .collect()
        };
        let p = e.dir.join(format!("edit{line}.toml"));
        std::fs::write(&p, edited).expect("edited");
        p
    }

    fn rsi(&self, e: &Env) -> Option<PathBuf> {
        self.rsi_config.map(|r| match r {
            "port0" => e.port0.clone(),
            "nostop" => e.nostop.clone(),
            other => PathBuf::from(other.replace("{D}", &e.dir.display().to_string())),
        })
    }

    fn inputs(&self, e: &Env) -> ServeInputs {
        ServeInputs {
            sets: self.sets.iter().map(|s| s.to_string()).collect(),
            listen: self.listen.map(|a| a.parse().expect("addr")),
            sensor: self.sensor.map(|a| a.parse().expect("addr")),
            rsi_config: self.rsi(e),
            allow: if self.no_allow {
                vec![]
            } else {
                served().allow
            },
            ..ServeInputs::default()
        }
    }

    /// The command-line arguments after the file.
    fn args(&self, e: &Env) -> Vec<String> {
        let mut a = Vec::new();
        for s in self.sets {
            a.push("--set".to_string());
            a.push(s.to_string());
        }
        if let Some(x) = self.sensor {
            a.extend(["--sensor".to_string(), x.to_string()]);
        }
        if let Some(x) = self.listen {
            a.extend(["--listen".to_string(), x.to_string()]);
        }
        if let Some(p) = self.rsi(e) {
            a.extend(["--rsi-config".to_string(), p.display().to_string()]);
        }
        if !self.no_allow {
            a.extend(["--allow".to_string(), "127.0.0.1".to_string()]);
        }
        a
    }

    fn check(&self, e: &Env, file: &Path, message: &str) {
        let want = self
            .expect
            .replace("{F}", &file.display().to_string())
            .replace("{D}", &e.dir.display().to_string());
        match want.strip_suffix('…') {
            Some(prefix) => assert!(message.starts_with(prefix), "{message:?}\nwanted {want:?}"),
            None => assert_eq!(message, want),
        }
    }
}

/// What `main` prints: the error and its causes, once each.
fn chain(e: ConfigError) -> String {
    format!("{:#}", anyhow::Error::from(e))
}

/// Every cause appears once in the printed chain (thiserror messages that
/// interpolate their `source` would print it twice).
fn assert_causes_once(e: &(dyn std::error::Error + 'static), printed: &str) {
    let mut cause = e.source();
    while let Some(c) = cause {
        let text = c.to_string();
        assert_eq!(
            printed.matches(&text).count(),
            1,
            "cause {text:?} not exactly once in {printed:?}"
        );
        cause = c.source();
    }
}

#[test]
fn every_bad_config_is_refused_naming_key_value_range_and_source() {
    let e = env("table");
    let cases = cases();
    assert!(cases.len() >= 25, "{} cases", cases.len());
    // The base itself passes.
    served().serving(&e.gw).expect("base config is valid");
    let docs = std::fs::read_to_string(repo("docs/configuration.md")).expect("docs");
    for case in &cases {
        let file = case.file(&e);
        let err = case
            .inputs(&e)
            .serving(&file)
            .err()
            .unwrap_or_else(|| panic!("accepted: {:?} {:?}", case.edit, case.sets));
        if let ConfigError::Invalid(r) = &err {
            for f in &r.0 {
                let key = f.key.split('[').next().unwrap_or(&f.key);
                assert!(
                    docs.contains(&format!("`{key}`")),
                    "{key} not in docs/configuration.md"
                );
            }
        }
        let any = anyhow::Error::from(err);
        let printed = format!("{any:#}");
        assert_causes_once(any.as_ref(), &printed);
        case.check(&e, &file, &printed);
    }
}

/// `record.min_free_space` is a start check of the recording directory: what
/// the filesystem has free passes, and without `record.dir` nothing is checked.
#[test]
fn record_min_free_space_refuses_only_what_the_disk_lacks() {
    let e = env("free-space");
    let dir = e.dir.join("recordings");
    let serving = |sets: Vec<String>| ServeInputs { sets, ..served() }.serving(&e.gw);
    let at = |min: u64| {
        vec![
            format!("record.dir={:?}", dir.display().to_string()),
            format!("record.min_free_space={min}"),
        ]
    };
    serving(at(1)).expect("one byte is free");
    serving(at(0)).expect("0 is no check");
    serving(vec!["record.min_free_space=9223372036854775807".into()])
        .expect("no record.dir, no check");
    // A directory still to be created is measured on the existing parent.
    let err = serving(at(u64::MAX >> 1)).expect_err("8 EiB");
    let printed = chain(err);
    assert!(
        printed.starts_with(&format!(
            "--set: record.min_free_space = {}: is more than the filesystem of {} has free",
            u64::MAX >> 1,
            e.dir.display()
        )),
        "{printed}"
    );
    assert!(!dir.exists(), "validation creates nothing");
}

/// Issue 16: a duplicate key named with its table; a malformed controller XML's
/// cause printed once.
fn named_once_cases() -> Vec<Case> {
    vec![
        Case {
            edit: Some((3, "decimals = 5")),
            expect: "{F}:4: rsi.decimals: duplicate key",
            ..C
        },
        Case {
            edit: Some((0, "[rsi]\ncycle = \"4ms\"\n")),
            expect: "{F}:19: rsi: duplicate key",
            ..C
        },
        Case {
            rsi_config: Some("{D}/malformed.xml"),
            expect: "{D}/malformed.xml:24: malformed XML in <SENTYPE>: ill-formed document: expected `</SENTYPE>`, but `</CONFIG>` was found",
            ..C
        },
    ]
}

#[test]
fn a_duplicate_key_is_named_and_an_xml_cause_printed_once() {
    let e = env("named_once");
    std::fs::write(
        e.dir.join("malformed.xml"),
        xml_text().replacen("</SENTYPE>", "", 1),
    )
    .expect("xml");
    for case in &named_once_cases() {
        let file = case.file(&e);
        let err = case
            .inputs(&e)
            .serving(&file)
            .err()
            .unwrap_or_else(|| panic!("accepted: {:?} {:?}", case.edit, case.sets));
        let any = anyhow::Error::from(err);
        let printed = format!("{any:#}");
        assert_causes_once(any.as_ref(), &printed);
        case.check(&e, &file, &printed);
    }
}

#[test]
fn warnings_do_not_refuse_and_name_their_source() {
    let e = env("warnings");
    let s = ServeInputs {
        rsi_config: Some(e.nostop.clone()),
        ..served()
    }
    .serving(&e.gw)
    .expect("a missing Stop only warns by default");
    let w: Vec<String> = s.warnings.iter().map(|w| w.to_string()).collect();
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(
        w[0].starts_with(&format!(
            "{}: rsi.require_stop = false: the controller's RECEIVE list",
            e.nostop.display()
        )),
        "{w:?}"
    );
    assert!(
        w[0].contains("set rsi.require_stop = true to refuse"),
        "{w:?}"
    );
    // A scripted profile or law none needs neither a sensor nor Stop.
    let s = ServeInputs {
        rsi_config: Some(e.nostop.clone()),
        sets: vec![
            "control.law=none".into(),
            "sensor.address=\"127.0.0.1:9\"".into(),
        ],
        ..served()
    }
    .serving(&e.gw)
    .expect("law none");
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
}

#[test]
fn provenance_names_file_lines_sets_and_flags() {
    let e = env("provenance");
    let s = ServeInputs {
        sets: vec!["control.damping.d=8".into()],
        listen: Some("127.0.0.1:0".parse().expect("addr")),
        ..served()
    }
    .serving(&e.gw)
    .expect("valid");
    let p = &s.provenance;
    let f = e.gw.display().to_string();
    assert_eq!(p.source("rsi.cycle").to_string(), format!("{f}:3"));
    assert_eq!(p.source("control.damping.d").to_string(), "--set");
    assert_eq!(p.source("rsi.listen").to_string(), "--listen");
    assert_eq!(p.source("sensor.max_hold").to_string(), "default");
    assert_eq!(s.config.control.damping.d, 8.0);
    let listing = forcegate::config::render::serving(&s);
    assert!(
        listing.contains("< --set control.damping.d=8 < --listen (rsi.listen)"),
        "{listing}"
    );
    let d = listing
        .lines()
        .find(|l| l.trim_start().starts_with("control.damping.d "))
        .expect("listed");
    assert!(d.contains("= 8") && d.trim_end().ends_with("--set"), "{d}");
    assert!(
        listing.contains("serve would listen on 127.0.0.1:0 (an ephemeral port) over UDP"),
        "{listing}"
    );
    assert!(
        !listing.contains("GatewayConfig {"),
        "no Debug dump: {listing}"
    );
}

#[test]
fn exact_texts_of_representative_errors() {
    let e = env("texts");
    let missing = e.dir.join("nope.toml");
    let err = ServeInputs::default()
        .serving(&missing)
        .expect_err("missing");
    assert_eq!(
        chain(err),
        format!(
            "cannot read {}: No such file or directory (os error 2)",
            missing.display()
        )
    );
    let typo = e.dir.join("typo.toml");
    std::fs::write(&typo, "[rsi]\ncycle = \"12ms\"\ndecimal = 4\n").expect("typo");
    let err = ServeInputs::default().serving(&typo).expect_err("typo");
    assert_eq!(
        chain(err),
        format!(
            "{}:3: rsi.decimal: unknown field `decimal`, expected one of `ethernet_config`, `listen`, `allow`, `latch_first`, `confirmations`, `peer_timeout_cycles`, `clock_check`, `restart_gap_cycles`, `correction`, `decimals`, `cycle`, `late_after`, `correction_element`, `require_stop`, `realtime`, `state_file`, `status`",
            typo.display()
        )
    );
    // A --set typo is blamed on --set, not on a line of the file.
    let err = ServeInputs {
        sets: vec!["rsi.cycl=4ms".into()],
        ..served()
    }
    .serving(&e.gw)
    .expect_err("set typo");
    assert!(chain(err).starts_with("--set rsi.cycl=4ms: rsi.cycl: unknown field `cycl`"));
    // XML error with its line.
    let bad = e.dir.join("bad.xml");
    std::fs::write(&bad, xml_text().replace("</CONFIG>", "</CONFG>")).expect("xml");
    let err = forcegate::rsi::config::RsiConfig::load(&bad).expect_err("bad xml");
    let text = format!("{:#}", anyhow::Error::from(err));
    assert!(text.starts_with(&format!("{}:", bad.display())), "{text}");
    assert!(
        text.split(':')
            .nth(1)
            .is_some_and(|l| l.parse::<usize>().is_ok()),
        "{text}"
    );
    // Port in use: what serve says when the bind fails.
    let squatter = UdpSocket::bind("127.0.0.1:0").expect("squat");
    let taken = squatter.local_addr().expect("addr");
    let s = ServeInputs {
        listen: Some(taken),
        sets: vec![
            "rsi.realtime.fifo_priority=0".into(),
            "rsi.realtime.lock_memory=false".into(),
            "control.law=none".into(),
        ],
        ..served()
    }
    .serving(&e.gw)
    .expect("valid");
    let err = Gateway::start(&s.config, &s.rsi, None)
        .err()
        .expect("port in use");
    let text = format!("{:#}", anyhow::Error::from(err));
    assert_eq!(
        text,
        format!("cannot bind the RSI UDP socket to {taken}: Address already in use (os error 98)")
    );
    // Value out of range, from the file with its line.
    let range = e.dir.join("range.toml");
    std::fs::write(
        &range,
        std::fs::read_to_string(&e.gw)
            .expect("gw")
            .replace("d = 5.0", "d = -3.0"),
    )
    .expect("range");
    let err = ServeInputs::default().serving(&range).expect_err("range");
    assert_eq!(
        chain(err),
        format!(
            "{}:14: control.damping.d = -3: must be > 0",
            range.display()
        )
    );
}

fn run_bounded(args: &[String]) -> (Option<i32>, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_forcegate"))
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("forcegate runs");
    // A refused config ends at once; a started gateway would run until killed.
    let deadline = Instant::now() + Duration::from_secs(30);
    let status = loop {
        if let Some(s) = child.try_wait().expect("wait") {
            break Some(s);
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut err = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = std::io::Read::read_to_string(&mut e, &mut err);
    }
    (status.and_then(|s| s.code()), err)
}

#[test]
fn check_config_and_serve_processes_refuse_alike_and_serve_does_not_start() {
    let e = env("processes");
    let all = cases();
    let picked = [
        "control.damping.d = -3",
        "rsi.cycl",
        "needs a force sensor",
        "<PORT>",
        // issue 20: a listen the controller cannot reach, no force limit, the
        // rsi.allow line, findings in file order.
        "(IP_NUMBER)",
        "--listen: rsi.listen = 127.0.0.1:0",
        "(default): control.limits.max_force",
        "{F}:5: rsi.allow",
        "3 invalid values",
        "record.min_free_space",
    ];
    for needle in picked {
        let case = all
            .iter()
            .find(|c| c.expect.contains(needle))
            .expect("picked case");
        let file = case.file(&e).display().to_string();
        let mut args = case.args(&e);
        if case.listen.is_none() && !case.xml_listen {
            args.extend(["--listen".into(), "127.0.0.1:0".into()]);
        }
        let check: Vec<String> = ["check-config".to_string(), file.clone()]
            .into_iter()
            .chain(args.iter().cloned())
            .collect();
        let serve: Vec<String> = ["serve".to_string(), "--config".into(), file.clone()]
            .into_iter()
            .chain(args.iter().cloned())
            .collect();
        let (code_c, err_c) = run_bounded(&check);
        let (code_s, err_s) = run_bounded(&serve);
        assert_eq!(code_c, Some(1), "check-config {check:?}: {err_c}");
        assert_eq!(
            code_s,
            Some(2),
            "serve {serve:?} must refuse, not start: {err_s}"
        );
        assert_eq!(err_c, err_s, "same message");
        assert!(err_c.starts_with("forcegate: error: "), "{err_c}");
        assert_eq!(
            err_c.lines().count(),
            case.expect.lines().count(),
            "{err_c}"
        );
        assert!(!err_s.contains("serving RSI"), "{err_s}");
        case.check(
            &e,
            Path::new(&file),
            err_c.trim_end().trim_start_matches("forcegate: error: "),
        );
    }
    // And a config serve would start passes check-config, listing its values.
    let (code, err) = run_bounded(&[
        "check-config".into(),
        e.gw.display().to_string(),
        "--listen".into(),
        "127.0.0.1:0".into(),
        "--allow".into(),
        "127.0.0.1".into(),
    ]);
    assert_eq!(code, Some(0), "{err}");
}

#[test]
fn an_unknown_log_format_is_a_usage_error() {
    let (code, err) = run_bounded(&["demo".into(), "--log-format".into(), "xml".into()]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("invalid value 'xml' for '--log-format"),
        "{err}"
    );
}

#[test]
fn the_demo_serves_the_shipped_damping_law() {
    let demo =
        forcegate::sim::scenario::Scenario::load(&repo("rsi_configs/scenarios/demo.toml"), &[])
            .expect("demo scenario");
    let shipped =
        forcegate::config::GatewayConfig::load(&repo("rsi_configs/gateway/damping.toml"), &[])
            .expect("damping.toml");
    assert_eq!(demo.gateway_config().control, shipped.control);
    assert_eq!(demo.world_cell(), shipped.cell);
    assert_eq!(demo.gateway_config().cell, shipped.cell);
}

#[test]
fn scenario_errors_name_their_line_and_key() {
    let dir = scratch("scenario");
    let text = std::fs::read_to_string(repo("rsi_configs/scenarios/fig10_stiffness_steps.toml"))
        .expect("scenario")
        .replace("at = \"6s\"", "at = \"1s\"");
    let line = text
        .lines()
        .position(|l| l == "at = \"1s\"")
        .expect("edited")
        + 1;
    let p = dir.join("sched.toml");
    std::fs::write(&p, text).expect("write");
    let err = forcegate::sim::scenario::Scenario::load(&p, &[]).expect_err("out of order");
    assert_eq!(
        chain(err),
        format!(
            "{}:{line}: control.schedule[2].at = 1s: must be ≥ the previous entry's time",
            p.display()
        )
    );
    let err = forcegate::sim::scenario::Scenario::load(&p, &["robot.cycle=12500us".into()])
        .expect_err("cycle");
    assert_eq!(
        chain(err),
        "--set: robot.cycle = 12ms 500us: must be whole milliseconds ≥ 1ms (the IPOC counts milliseconds)"
    );
    for (set, want) in [
        (
            "robot.max_late_percent=500.0",
            "--set: robot.max_late_percent = 500: must be 0..=100 (a share of robot.late_window)",
        ),
        (
            "robot.late_window=0",
            "--set: robot.late_window = 0: must be 1..=100000",
        ),
    ] {
        let err = forcegate::sim::scenario::Scenario::load(&p, &[set.into()]).expect_err(set);
        assert_eq!(chain(err), want);
    }
}

/// A scenario `--set` or `--sweep` that writes an unknown table is blamed on
/// that argument as given, not on the scenario file's defaults.
#[test]
fn scenario_override_typos_name_the_argument() {
    use forcegate::sim::scenario::Scenario;
    let demo = repo("rsi_configs/scenarios/demo.toml");
    let err = Scenario::load(&demo, &["nope.key=1".into()]).expect_err("unknown");
    let text = chain(err);
    assert!(
        text.starts_with("--set nope.key=1: nope: unknown field `nope`"),
        "{text}"
    );
    let err = Scenario::load_swept(&demo, &[], Some(("nope.key=1..2:2", "nope.key=1")))
        .expect_err("unknown");
    let text = chain(err);
    assert!(
        text.starts_with("--sweep nope.key=1..2:2: nope: unknown field `nope`"),
        "{text}"
    );
    let err = Scenario::load_swept(
        &demo,
        &[],
        Some(("control.damping.d=-3..-1:3", "control.damping.d=-3")),
    )
    .expect_err("range");
    assert_eq!(chain(err), "--sweep: control.damping.d = -3: must be > 0");
}

/// A config `serve` starts but warns about, or whose setpoint it names: what
/// the library returns, what `check-config` prints (exit 0) and what `serve`
/// logs at start must be the same lines.
struct Printed {
    sets: &'static [&'static str],
    /// `--rsi-config` relative to the repository.
    rsi_config: Option<&'static str>,
    /// The warnings, in order (`{F}` = the config file).
    warnings: &'static [&'static str],
    /// The setpoint line.
    setpoint: &'static str,
}

fn printed_cases() -> Vec<Printed> {
    let damping = "setpoint: Ẋ_d (mm/s) = 10 from control.damping.velocity (no control.setpoint_source: the robot program cannot change it)";
    vec![
        // The unit of the run-time setpoint, and its range (max_rate defaults to 100 mm/s).
        Printed {
            sets: &["control.setpoint_source=\"Tech.C11\""],
            rsi_config: None,
            warnings: &[],
            setpoint: "setpoint_source Tech.C11 → Ẋ_d (mm/s), valid -100..100 (control.limits.max_rate = 100); outside: refused for that telegram, the last valid one held and counted (setpoints_refused); before the first: 10 mm/s (control.damping.velocity)",
        },
        Printed {
            sets: &[
                "control.law=\"explicit_p\"",
                "control.setpoint_source=\"Tech.C11\"",
            ],
            rsi_config: None,
            warnings: &[],
            setpoint: "setpoint_source Tech.C11 → F_d (N), valid -1000..1000 (control.limits.max_force = 1000); …",
        },
        // rsi.late_after not below rsi.cycle.
        Printed {
            sets: &["rsi.late_after=\"12ms\""],
            rsi_config: None,
            warnings: &[
                "--set: rsi.late_after = 12ms: is not shorter than rsi.cycle = 12ms: a reply that late has already missed the next telegram, yet is not counted late; set rsi.late_after below the cycle (KR C2: 10ms of 12ms)",
            ],
            setpoint: damping,
        },
        // rsi.cycle ≠ cell.cycle (a KR C4 XML at 4 ms).
        Printed {
            sets: &["rsi.cycle=\"4ms\"", "rsi.late_after=\"3ms\""],
            rsi_config: Some("rsi_configs/krc4/ethernet.xml"),
            warnings: &[
                "--set: rsi.cycle = 4ms: differs from cell.cycle = 12ms: the pre-flight (forcegate analyze) models the law at the cell's cycle, not the one served; set cell.cycle = \"4ms\" (or rsi.cycle to the controller's)",
            ],
            setpoint: damping,
        },
        // A KR C2 XML with a cycle other than 12 ms.
        Printed {
            sets: &[
                "rsi.cycle=\"4ms\"",
                "rsi.late_after=\"3ms\"",
                "cell.cycle=\"4ms\"",
            ],
            rsi_config: None,
            warnings: &[
                "--set: rsi.cycle = 4ms: the controller XML {X} is a KR C2 one (RSI 2.x: PROTOCOL / UNIT), and a KR C2 runs RSI at 12ms only: set rsi.cycle = \"12ms\", or use a KR C4/C5 XML",
            ],
            setpoint: damping,
        },
    ]
}

fn matches(line: &str, want: &str) -> bool {
    match want.strip_suffix('…') {
        Some(prefix) => line.starts_with(prefix),
        None => line == want,
    }
}

#[test]
fn setpoint_units_and_cycle_warnings_are_printed_alike_by_library_check_config_and_serve() {
    let e = env("printed");
    let xml = e.dir.join("ethernet.xml").display().to_string();
    // A sensor address on loopback that never streams: serve gets as far as
    // its start-up lines and waits for the sensor; it is killed then.
    let sensor = UdpSocket::bind("127.0.0.1:0").expect("sensor stand-in");
    let sensor = sensor.local_addr().expect("addr").to_string();
    for case in printed_cases() {
        let rsi_config = case.rsi_config.map(repo);
        let warnings: Vec<String> = case
            .warnings
            .iter()
            .map(|w| w.replace("{X}", &xml))
            .collect();
        // The library.
        let s = ServeInputs {
            sets: case.sets.iter().map(|s| s.to_string()).collect(),
            rsi_config: rsi_config.clone(),
            ..served()
        }
        .serving(&e.gw)
        .unwrap_or_else(|err| panic!("{:?}: {err:#}", case.sets));
        let got: Vec<String> = s.warnings.iter().map(|w| w.to_string()).collect();
        assert_eq!(got, warnings, "{:?}", case.sets);
        let line = forcegate::config::render::setpoint(&s.config);
        assert!(
            matches(&line, case.setpoint),
            "{line:?}\nwanted {:?}",
            case.setpoint
        );
        // Both commands.
        let mut args: Vec<String> = Vec::new();
        for set in case.sets {
            args.extend(["--set".to_string(), set.to_string()]);
        }
        if let Some(p) = &rsi_config {
            args.extend(["--rsi-config".to_string(), p.display().to_string()]);
        }
        args.extend(
            [
                "--listen",
                "127.0.0.1:0",
                "--allow",
                "127.0.0.1",
                "--sensor",
                &sensor,
            ]
            .map(String::from),
        );
        let check = Command::new(env!("CARGO_BIN_EXE_forcegate"))
            .arg("check-config")
            .arg(&e.gw)
            .args(&args)
            .stdin(Stdio::null())
            .output()
            .expect("check-config runs");
        let stdout = String::from_utf8_lossy(&check.stdout);
        assert_eq!(check.status.code(), Some(0), "{stdout}");
        let printed: Vec<&str> = stdout
            .lines()
            .filter_map(|l| l.strip_prefix("warning: "))
            .collect();
        assert_eq!(printed, warnings, "check-config {args:?}");
        assert!(
            stdout.lines().any(|l| matches(l, case.setpoint)),
            "check-config {args:?}: no {:?} in\n{stdout}",
            case.setpoint
        );
        let logged = serve_start_lines(&e.gw, &args, case.setpoint);
        for w in &warnings {
            assert!(
                logged
                    .iter()
                    .any(|l| l.contains("WARN") && l.ends_with(w.as_str())),
                "serve {args:?}: no warning {w:?} in {logged:#?}"
            );
        }
        assert_eq!(
            logged.iter().filter(|l| l.contains("WARN")).count(),
            warnings.len(),
            "serve {args:?}: {logged:#?}"
        );
    }
}

/// `serve`'s stderr up to and including the line that ends with the setpoint
/// line `until` (logged after the warnings, before the gateway starts);
/// then the process is killed.
fn serve_start_lines(config: &Path, args: &[String], until: &str) -> Vec<String> {
    use std::io::BufRead;
    let mut child = Command::new(env!("CARGO_BIN_EXE_forcegate"))
        .args(["serve", "--config"])
        .arg(config)
        .args(args)
        .args([
            "--no-record",
            "--set",
            "rsi.realtime.fifo_priority=0",
            "--set",
            "rsi.realtime.lock_memory=false",
            "--log-format",
            "text",
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("serve runs");
    let stderr = child.stderr.take().expect("stderr");
    let (tx, rx) = std::sync::mpsc::channel();
    let reader = std::thread::spawn(move || {
        for line in std::io::BufReader::new(stderr).lines() {
            let Ok(line) = line else { break };
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let mut lines = Vec::new();
    let found = loop {
        // A bound, not a synchronisation: the line normally comes at once.
        match rx.recv_timeout(Duration::from_secs(30)) {
            Ok(line) => {
                let plain = strip_ansi(&line);
                let done = plain.contains("setpoint")
                    && plain
                        .split_once("setpoint")
                        .is_some_and(|(_, rest)| matches(&format!("setpoint{rest}"), until));
                lines.push(plain);
                if done {
                    break true;
                }
            }
            Err(_) => break false,
        }
    };
    let _ = child.kill();
    let _ = child.wait();
    let _ = reader.join();
    assert!(found, "serve never logged {until:?}: {lines:#?}");
    lines
}

fn strip_ansi(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    let mut chars = s.chars();
    while let Some(c) = chars.next() {
        if c == '\u{1b}' {
            for c in chars.by_ref() {
                if c.is_ascii_alphabetic() {
                    break;
                }
            }
        } else {
            out.push(c);
        }
    }
    out
}

/// `[live]`: loopback by default; another address only with `live.allow_remote`;
/// `--live` writes `live.listen` and is named as its source.
#[test]
fn the_live_view_binds_loopback_unless_allowed_remote() {
    let e = env("live");
    let s = ServeInputs {
        live: Some("127.0.0.1:8765".parse().expect("addr")),
        ..served()
    }
    .serving(&e.gw)
    .expect("loopback is fine");
    assert_eq!(
        s.config.live.listen,
        Some("127.0.0.1:8765".parse().expect("addr"))
    );
    let err = ServeInputs {
        live: Some("0.0.0.0:8765".parse().expect("addr")),
        ..served()
    }
    .serving(&e.gw)
    .expect_err("not loopback")
    .to_string();
    assert!(
        err.contains("--live: live.listen = 0.0.0.0:8765: must be a loopback address"),
        "{err}"
    );
    let s = ServeInputs {
        live: Some("0.0.0.0:8765".parse().expect("addr")),
        sets: vec!["live.allow_remote=true".into()],
        ..served()
    }
    .serving(&e.gw)
    .expect("allowed explicitly");
    assert!(s.config.live.allow_remote);
}
