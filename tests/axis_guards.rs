//! The guards of axis corrections, end to end through the real endpoint and the
//! mock KR C2: a correction that would pass a software limit or come near a
//! singularity is held and RSI stopped with the reason in `EStr`; the mock, when
//! the gateway is not the one guarding, stops RSI with the controller's message;
//! a RECEIVE list with no correction element is refused alike by `check-config`'s
//! validation path and by the endpoint, naming what it found and what is supported.

use std::path::Path;

use forcegate::config::{Ethernet, GatewayConfig, Layers, validate_serving};
use forcegate::cycle::SensorInput;
use forcegate::cycle::endpoint::RsiEndpoint;
use forcegate::cycle::event::{EventKind, GatewayEvent};
use forcegate::ft::Wrench;
use forcegate::kin::{Robot, RobotConfig};
use forcegate::rsi::config::RsiConfig;
use forcegate::sim::lockstep::{Delivered, Lockstep, Observer};
use forcegate::sim::mock_krc::{MockKrc, MockParams, ReplyOutcome, StopReason};
use forcegate::sim::scenario::Scenario;

/// The ROS-Industrial style KR C2 config with `DEF_EStr` and `Stop` added.
fn ak_with_stop() -> RsiConfig {
    let text = std::fs::read_to_string("rsi_configs/krc2/ros_rsi_ethernet_ak.xml").unwrap();
    let text = text.replace(
        "    </ELEMENTS>\n  </RECEIVE>",
        "      <ELEMENT TAG=\"DEF_EStr\" TYPE=\"STRING\" INDX=\"INTERNAL\" HOLDON=\"1\" />\n      <ELEMENT TAG=\"Stop\" TYPE=\"BOOL\" INDX=\"7\" HOLDON=\"0\" />\n    </ELEMENTS>\n  </RECEIVE>",
    );
    RsiConfig::parse(&text, "ak_with_stop.xml").unwrap()
}

const FREE: SensorInput = SensorInput {
    wrench: Some(Wrench::ZERO),
    samples: 10,
    usable: true,
};

/// The one lockstep driver with a synthetic reading every cycle: the replies
/// as the mock got them, what it made of them, and the endpoint's events.
struct Watch {
    sensor: SensorInput,
    replies: Vec<String>,
    outcomes: Vec<ReplyOutcome>,
    events: Vec<EventKind>,
}

impl Watch {
    fn new(sensor: SensorInput) -> Self {
        Self {
            sensor,
            replies: Vec::new(),
            outcomes: Vec::new(),
            events: Vec::new(),
        }
    }

    fn all_applied(&self) -> bool {
        self.outcomes.iter().all(|o| *o == ReplyOutcome::Applied)
    }
}

impl Observer for Watch {
    fn sense(&mut self, _cycle: u64, input: &mut SensorInput) {
        *input = self.sensor;
    }
    fn delivered(&mut self, d: &Delivered<'_>) {
        self.replies
            .push(String::from_utf8(d.reply.to_vec()).unwrap());
        self.outcomes.push(d.outcome.clone());
    }
    fn event(&mut self, event: &GatewayEvent) {
        self.events.push(event.kind);
    }
}

/// `cfg` on `rsi` against a mock with `mock`, for up to `cycles` cycles.
fn lockstep(
    rsi: &RsiConfig,
    cfg: &GatewayConfig,
    mock: MockParams,
    cycles: u64,
    watch: &mut Watch,
) -> Lockstep {
    let mut run = Lockstep::new(&Scenario::default(), rsi, cfg, mock).unwrap();
    for k in 0..cycles {
        if run.step(k, watch).unwrap().is_none() {
            break;
        }
    }
    run
}

fn damping(robot: &RobotConfig, sets: &[&str]) -> GatewayConfig {
    // The sensor is synthetic: no IPOC clock check either.
    let mut all: Vec<String> = vec![
        "sensor.processing.tare.at_start=false".into(),
        "rsi.clock_check=false".into(),
    ];
    all.extend(sets.iter().map(|s| s.to_string()));
    let mut cfg = GatewayConfig::load(Path::new("rsi_configs/gateway/damping.toml"), &all).unwrap();
    cfg.robot = robot.clone();
    cfg
}

/// The damping law's config for `rsi` whose model lets A3 open by 0.3° only
/// (the damping law moves down, which opens A3 on the mock's start pose; the
/// mock's own limits are the preset's), the mock's start axes and the
/// model's limits.
fn a3_nearly_at_its_limit(rsi: &RsiConfig) -> (GatewayConfig, [f64; 6], [[f64; 2]; 6]) {
    let start = MockKrc::new(rsi, MockParams::default())
        .unwrap()
        .start_axes();
    let mut limits = *Robot::new(&RobotConfig::default()).unwrap().joint_limits();
    limits[2][1] = start[2] + 0.3;
    let robot = RobotConfig {
        joint_limits: Some(limits),
        ..RobotConfig::default()
    };
    (damping(&robot, &[]), start, limits)
}

#[test]
fn a_correction_towards_a_software_limit_is_held_and_stops_rsi_with_the_reason() {
    let rsi = ak_with_stop();
    let (cfg, start, limits) = a3_nearly_at_its_limit(&rsi);
    let mut watch = Watch::new(FREE);
    let mock = lockstep(&rsi, &cfg, MockParams::default(), 1000, &mut watch).mock;
    assert!(watch.all_applied(), "{:?}", watch.outcomes);
    let replies = watch.replies;
    assert_eq!(mock.stop_reason(), Some(&StopReason::StopRequested));
    let last = replies.last().unwrap();
    assert!(last.contains("<Stop>1</Stop>"), "{last}");
    assert!(last.contains("upper limit of A3 (+A3)"), "{last}");
    assert!(replies[2].contains("<Stop>0</Stop>"), "{}", replies[2]);
    // The commanded A3 never passed the gateway's limit.
    assert!(
        mock.axes_commanded()[2] <= limits[2][1] + 1e-9,
        "{:?}",
        mock.axes_commanded()
    );
    assert!(
        mock.axes_commanded()[2] > start[2] + 0.2,
        "it did move first"
    );
}

#[test]
fn without_a_stop_element_the_stop_is_logged_as_a_hold_and_the_sensor_is_not_blamed() {
    // The shipped AK config has no Stop element: the gateway can only hold.
    let rsi = RsiConfig::load(Path::new("rsi_configs/krc2/ros_rsi_ethernet_ak.xml")).unwrap();
    let (cfg, ..) = a3_nearly_at_its_limit(&rsi);
    let mut watch = Watch::new(FREE);
    let mock = lockstep(&rsi, &cfg, MockParams::default(), 400, &mut watch).mock;
    assert!(watch.all_applied(), "{:?}", watch.outcomes);
    let events = watch.events;
    assert_eq!(mock.stop_reason(), None, "nothing can stop RSI");
    let stops: Vec<String> = events
        .iter()
        .filter(|k| matches!(k, EventKind::SafetyStop { .. }))
        .map(|k| k.to_string())
        .collect();
    assert_eq!(stops.len(), 1, "{events:?}");
    assert!(
        stops[0].contains("upper limit of A3 (+A3): holding the correction (the RSI config has no Stop element, RSI is not stopped)"),
        "{}",
        stops[0]
    );
    assert!(!stops[0].contains("- RSI stop"), "{}", stops[0]);
    assert!(
        !events
            .iter()
            .any(|k| matches!(k, EventKind::SensorUnusable { .. })),
        "the sensor read a usable force throughout: {events:?}"
    );
}

#[test]
fn the_mock_stops_at_its_software_limit_like_the_controller() {
    // The gateway's model believes in wider limits than the controller's.
    let rsi = ak_with_stop();
    let base = MockParams::default();
    let start = MockKrc::new(&rsi, base.clone()).unwrap().start_axes();
    let mut limits = *Robot::new(&RobotConfig::default()).unwrap().joint_limits();
    limits[2][1] = start[2] + 0.3;
    let controller = RobotConfig {
        joint_limits: Some(limits),
        ..RobotConfig::default()
    };
    let cfg = damping(&RobotConfig::default(), &[]);
    let params = MockParams {
        robot: controller,
        ..base
    };
    let mock = lockstep(&rsi, &cfg, params, 1000, &mut Watch::new(FREE)).mock;
    let reason = mock
        .stop_reason()
        .cloned()
        .expect("the controller stops RSI");
    assert!(
        matches!(
            reason,
            StopReason::SoftwareLimit {
                axis: 2,
                above: true,
                ..
            }
        ),
        "{reason:?}"
    );
    let text = reason.controller_messages().join(" / ");
    assert!(text.contains("Software limit switch +A3"), "{text}");
}

/// Why serving the `none` law against `rsi` is refused (it must be).
fn refusal(rsi: &RsiConfig) -> String {
    let loaded = GatewayConfig::layered(
        Layers::text("[control]\nlaw = \"none\"\n", "none.toml", Path::new(".")).unwrap(),
    )
    .unwrap();
    validate_serving(loaded, Ethernet::Given(rsi))
        .expect_err("refused")
        .to_string()
}

#[test]
fn a_receive_list_without_a_correction_element_is_refused_alike() {
    let text = std::fs::read_to_string("rsi_configs/krc2/ros_rsi_ethernet_ak.xml").unwrap();
    let start = text.find("<RECEIVE>").unwrap();
    let end = text.find("</RECEIVE>").unwrap();
    let none = format!(
        "{}<RECEIVE>\n    <ELEMENTS>\n      <ELEMENT TAG=\"DEF_EStr\" TYPE=\"STRING\" INDX=\"INTERNAL\" />\n      <ELEMENT TAG=\"Foo.X\" TYPE=\"DOUBLE\" INDX=\"1\" />\n    </ELEMENTS>\n  {}",
        &text[..start],
        &text[end..]
    );
    let rsi = RsiConfig::parse(&none, "no_correction.xml").unwrap();
    let refused = refusal(&rsi);
    assert!(
        refused.contains("rsi.correction_element = auto"),
        "{refused}"
    );
    assert!(refused.contains("found: EStr, Foo.X"), "{refused}");
    assert!(
        refused.contains("RKorr.X..C (Cartesian) or AK.A1..A6 / AKorr.A1..A6 (axis)"),
        "{refused}"
    );
    let cfg = GatewayConfig::default();
    let endpoint = RsiEndpoint::new(&rsi, &cfg).err().expect("refused");
    let chain = format!("{:#}", anyhow::Error::from(endpoint));
    assert!(
        chain.starts_with("no_correction.xml: RECEIVE declares no correction element"),
        "{chain}"
    );
    assert!(chain.contains("found: EStr, Foo.X"), "{chain}");

    // Axis corrections without the start axes in SEND: refused, with the reason.
    let no_axes = text
        .replace(
            "<ELEMENT TAG=\"DEF_AIPos\" TYPE=\"DOUBLE\" INDX=\"INTERNAL\" UNIT=\"0\" />",
            "",
        )
        .replace(
            "<ELEMENT TAG=\"DEF_ASPos\" TYPE=\"DOUBLE\" INDX=\"INTERNAL\" UNIT=\"0\" />",
            "",
        );
    let rsi = RsiConfig::parse(&no_axes, "no_axes.xml").unwrap();
    let refused = refusal(&rsi);
    assert!(
        refused.contains("need DEF_ASPos or DEF_AIPos in SEND"),
        "{refused}"
    );
    assert!(RsiEndpoint::new(&rsi, &cfg).is_err());
}

#[test]
fn an_invalid_robot_section_is_refused_with_its_key() {
    let loaded = GatewayConfig::layered(
        Layers::text(
            "[robot]\nmodel = \"custom\"\n",
            "custom.toml",
            Path::new("."),
        )
        .unwrap(),
    )
    .unwrap();
    let e = forcegate::config::validate(loaded)
        .expect_err("refused")
        .to_string();
    assert!(e.contains("robot.opw"), "{e}");
    let loaded = GatewayConfig::layered(
        Layers::text("[robot]\nmodel = \"kr17\"\n", "bad.toml", Path::new(".")).unwrap(),
    );
    let e = loaded.expect_err("unknown model").to_string();
    assert!(e.contains("kr16_2"), "lists the presets: {e}");
}

#[test]
fn the_cartesian_reply_guard_still_bounds_each_ak_step() {
    // A scripted 20 mm jump: the reply guard lets 3.6 mm through per reply
    // (100 mm/s · 3 cycles · 12 ms); the AK replies map exactly that.
    let rsi = ak_with_stop();
    let cfg = GatewayConfig::parse(
        // A scripted correction: no IPOC clock check either.
        "[rsi]\nclock_check = false\n[[script]]\nat = \"0s\"\ncorrection = [0.0, 0.0, -20.0, 0.0, 0.0, 0.0]\n",
        "script.toml",
        Path::new("."),
        &[],
    )
    .unwrap();
    let mut run = Lockstep::new(&Scenario::default(), &rsi, &cfg, MockParams::default()).unwrap();
    let bound = run.endpoint.max_step()[2];
    assert!((bound - 3.6).abs() < 1e-9, "{bound}");
    let axis_bound = run.endpoint.max_axis_step().unwrap();
    let mut watch = Watch::new(SensorInput::NONE);
    let mut last = run.mock.commanded_pose();
    let mut last_axes = run.mock.axes_commanded();
    let mut steps = 0;
    for k in 0..20 {
        run.step(k, &mut watch).unwrap().unwrap();
        assert!(watch.all_applied(), "{:?}", watch.outcomes);
        // The reply is applied at the next tick; compare commanded poses there.
        let p = run.mock.commanded_pose();
        let q = run.mock.axes_commanded();
        let step =
            ((p[0] - last[0]).powi(2) + (p[1] - last[1]).powi(2) + (p[2] - last[2]).powi(2)).sqrt();
        // AK goes out with 4 decimals: 0.00005° per axis is ≈ 1 µm per axis at
        // this reach, so the wire adds at most a few µm to the guarded step.
        assert!(step <= bound + 0.01, "Cartesian step {step} mm");
        for i in 0..6 {
            assert!((q[i] - last_axes[i]).abs() <= axis_bound[i] + 1e-4);
        }
        if step > 1e-9 {
            steps += 1;
        }
        (last, last_axes) = (p, q);
    }
    let start = run.mock.start_pose();
    assert!(
        (run.mock.commanded_pose()[2] - (start[2] - 20.0)).abs() < 0.01,
        "arrives: {:?}",
        run.mock.commanded_pose()
    );
    assert_eq!(steps, 6, "20 mm in steps of at most 3.6 mm");
}
