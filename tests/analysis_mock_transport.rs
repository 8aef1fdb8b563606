//! The model's transport against the real mock KR C2 (`sim::mock_krc`): telegrams out,
//! replies in, the correction of reply k applied from tick k + 1. Damping d = 5 N·s/mm,
//! Ẋ_d = 10 mm/s, pressing down (n = [0, 0, −1]) on a linear spring at the start pose.

use forcegate::analysis::law_model::force_step_response;
use forcegate::analysis::{CellModel, LawParams};
use forcegate::control::{ControlConfig, ControlInput, Controller, LawKind};
use forcegate::rsi::config::RsiConfig;
use forcegate::sim::mock_krc::{MockKrc, MockParams, ReplyOutcome};

const ETHERNET: &str = include_str!("../rsi_configs/krc2/ethernet_udp.xml");

#[test]
fn mock_krc_loop_equals_discrete_model() {
    let cell = CellModel::default();
    let rsi = RsiConfig::parse(ETHERNET, "ethernet_udp.xml").unwrap();
    let mut mock = MockKrc::new(&rsi, MockParams::default()).unwrap();
    let z0 = mock.start_pose()[2];
    let mut cfg = ControlConfig {
        law: LawKind::Damping,
        ..Default::default()
    };
    cfg.limits.max_correction = 1e6;
    cfg.limits.max_rate = 1e9;
    let mut ctl = Controller::new(&cfg, cell.cycle).unwrap();
    let steps = 1500;
    let model = force_step_response(
        &cell,
        &LawParams::Damping {
            d: 5.0,
            velocity: 10.0,
        },
        steps,
    )
    .unwrap();
    let mut out = Vec::new();
    for (k, &(_, expected)) in model.iter().enumerate() {
        let ipoc = mock.tick(&mut out).unwrap();
        // X along n = [0, 0, −1]; the telegram's RIst has 4 decimals, the pose is exact.
        let x = -(mock.actual_pose()[2] - z0);
        let f = cell.c_e * x;
        assert!(
            (f - expected).abs() < 1e-9,
            "k = {k}: mock {f}, model {expected}"
        );
        let o = ctl.step(&ControlInput {
            t: k as f64 * cell.cycle,
            dt: cell.cycle,
            reaction_base: [0.0, 0.0, f, 0.0, 0.0, 0.0],
            contact_force: f,
            actual_offset: [0.0, 0.0, -x, 0.0, 0.0, 0.0],
            force_usable: true,
            external_setpoint: None,
        });
        let c = o.correction;
        let reply = format!(
            "<Sen Type=\"ImFree\"><EStr>ok</EStr><RKorr X=\"{}\" Y=\"{}\" Z=\"{}\" A=\"0\" B=\"0\" C=\"0\"/><Stop>0</Stop><IPOC>{ipoc}</IPOC></Sen>",
            c[0], c[1], c[2]
        );
        assert_eq!(mock.on_reply(reply.as_bytes()), ReplyOutcome::Applied);
    }
    assert_eq!(mock.stats().late, 0);
}
