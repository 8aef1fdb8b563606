//! Issue 18, the task frame and the torque law: a flat tool face (disc r 25 mm,
//! `[tool] face_radius`) pressed on an 82 N/mm plate tilted 10°
//! (rsi_configs/scenarios/tilted_plate_10deg.toml), served by
//! rsi_configs/gateway/align_flat_tool.toml in lockstep (the real endpoint, the
//! mock KR C2 applying RKorr A B C, seeded noise; no sockets, no clock). Done
//! when: the face aligns within 1° in 2 s of contact while pressing 50 N, and
//! no Stop. Control cases: the same plate without the torque law (the face
//! stays 10° off), and a level plate (nothing to turn).

use std::path::{Path, PathBuf};

use forcegate::config::GatewayConfig;
use forcegate::rsi::config::RsiConfig;
use forcegate::sim::experiment::{self, ETHERNET_CONFIG};
use forcegate::sim::lockstep::Lockstep;
use forcegate::sim::scenario::Scenario;

fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

/// One lockstep run, cycle by cycle.
#[derive(Debug, Default)]
struct Trace {
    t: Vec<f64>,
    /// The face's angle to the plate under the TCP, deg (the world's truth).
    misalignment: Vec<f64>,
    /// True force along n, N.
    force: Vec<f64>,
    /// The pressing force along the tool's Z as the gateway measured it, N.
    tool_force: Vec<f64>,
    in_contact: Vec<bool>,
    stop: bool,
    mock_stopped: bool,
    /// The A B C correction sent, deg.
    abc: Vec<[f64; 3]>,
}

impl Trace {
    /// The first cycle the gateway detects contact (`gain_switching.force_on`).
    fn contact(&self) -> usize {
        self.in_contact
            .iter()
            .position(|c| *c)
            .expect("the tool reaches the plate")
    }

    /// The largest misalignment from `t0 + after` s on.
    fn worst_after(&self, after: f64) -> f64 {
        let t0 = self.t[self.contact()];
        self.t
            .iter()
            .zip(&self.misalignment)
            .filter(|(t, _)| **t >= t0 + after)
            .map(|(_, m)| *m)
            .fold(0.0, f64::max)
    }

    fn mean_tool_force_over_last(&self, seconds: f64) -> f64 {
        let end = *self.t.last().unwrap();
        let v: Vec<f64> = self
            .t
            .iter()
            .zip(&self.tool_force)
            .filter(|(t, _)| **t >= end - seconds)
            .map(|(_, f)| *f)
            .collect();
        v.iter().sum::<f64>() / v.len() as f64
    }

    fn summary(&self) -> String {
        let i = self.contact();
        let at = |dt: f64| {
            let k = self
                .t
                .iter()
                .position(|t| *t >= self.t[i] + dt)
                .unwrap_or(self.t.len() - 1);
            format!("{:.2}°/{:.1} N", self.misalignment[k], self.tool_force[k])
        };
        // From when on the face stays within 1° of the plate, after contact.
        let within = match self.misalignment.iter().rposition(|m| *m > 1.0) {
            None => "0 s".to_string(),
            Some(k) if k + 1 == self.t.len() => "never".to_string(),
            Some(k) => format!("{:.3} s", self.t[k + 1] - self.t[i]),
        };
        let peak = self.force.iter().copied().fold(0.0, f64::max);
        format!(
            "contact at {:.3} s; within 1° from {within} after it; peak {peak:.1} N; after 0.5 s {}, 1 s {}, 1.5 s {}, 2 s {}, end {}; worst after 2 s {:.3}°",
            self.t[i],
            at(0.5),
            at(1.0),
            at(1.5),
            at(2.0),
            at(99.0),
            self.worst_after(2.0)
        )
    }
}

fn run(sets: &[&str], config: Option<&str>) -> Trace {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let mut s = Scenario::load(
        &repo("rsi_configs/scenarios/tilted_plate_10deg.toml"),
        &sets,
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let gw = match config {
        Some(c) => {
            let gw = GatewayConfig::load(&repo(c), &[]).unwrap_or_else(|e| panic!("{c}: {e}"));
            experiment::own_gateway(&mut s, gw).0
        }
        None => s.gateway_config(),
    };
    let rsi = RsiConfig::parse(ETHERNET_CONFIG, "krc2").unwrap();
    let mut ls = Lockstep::new(&s, &rsi, &gw, s.mock_params()).unwrap();
    let cycles = (s.duration / s.robot.cycle).round() as u64;
    let mut tr = Trace::default();
    for k in 0..cycles {
        let Some(pose) = ls.step(k, &mut ()).unwrap() else {
            tr.mock_stopped = true;
            break;
        };
        let (_, out) = ls.endpoint.last();
        tr.t.push(out.t);
        tr.misalignment
            .push(ls.world.misalignment(pose).expect("a plate under the tool"));
        tr.force.push(ls.world.true_force());
        // The reaction seen along the tool's Z (pressing positive).
        let r = forcegate::kin::pose::rotation_from_abc(pose[3], pose[4], pose[5]);
        let w = out.reaction_base;
        let f = r.inverse_transform_vector(&nalgebra::Vector3::new(w[0], w[1], w[2]));
        tr.tool_force.push(-f.z);
        tr.stop |= out.stop.is_some();
        tr.in_contact.push(out.in_contact);
        tr.abc
            .push([out.absolute[3], out.absolute[4], out.absolute[5]]);
    }
    tr
}

const CONFIG: &str = "rsi_configs/gateway/align_flat_tool.toml";

#[test]
fn the_torque_law_aligns_a_flat_tool_on_a_10_degree_plate_within_1_degree_in_2_s_pressing_50_n() {
    let tr = run(&[], Some(CONFIG));
    let line = tr.summary();
    eprintln!("{line}");
    if std::env::var_os("TRACE").is_some() {
        for k in (0..tr.t.len()).step_by(10) {
            eprintln!(
                "{:.2} mis {:.2} F {:.1} Ft {:.1} abc {:?}",
                tr.t[k], tr.misalignment[k], tr.force[k], tr.tool_force[k], tr.abc[k]
            );
        }
    }
    assert!(!tr.stop && !tr.mock_stopped, "{line}: stopped");
    // Before contact the face is 10° off the plate.
    assert!((tr.misalignment[0] - 10.0).abs() < 1e-6, "{line}");
    assert!(tr.worst_after(2.0) <= 1.0, "{line}");
    let f = tr.mean_tool_force_over_last(1.0);
    assert!((f - 50.0).abs() <= 1.0, "{line}: pressing {f:.2} N");
    // No impact while the face seats (the config's lead-compensated approach:
    // without it the force peaked at 152.7 N).
    let peak = tr.force.iter().copied().fold(0.0, f64::max);
    assert!(peak <= 1.25 * 50.0, "{line}: peak {peak:.1} N");
    // It turned about the tool's Y only (the plate rises along X): B moves, A and C stay.
    let last = tr.abc.last().unwrap();
    assert!((last[1].abs() - 10.0).abs() < 1.0, "{line}: {last:?}");
    assert!(
        last[0].abs() < 0.5 && last[2].abs() < 0.5,
        "{line}: {last:?}"
    );
}

#[test]
fn without_the_torque_law_the_face_stays_off_and_on_a_level_plate_nothing_turns() {
    // The scenario's own [control]: Z pressed along the tool, no rotational axis.
    let tr = run(&[], None);
    let line = tr.summary();
    eprintln!("no torque law: {line}");
    assert!(!tr.stop, "{line}");
    assert!(tr.worst_after(2.0) > 9.9, "{line}");
    assert!(tr.abc.iter().all(|a| *a == [0.0; 3]), "{line}");
    // A level plate with the torque law: the face is aligned from the start
    // and stays so (only noise turns it), pressing 50 N.
    let tr = run(
        &["environment.profile.slope=0.0", "environment.surface=1.0"],
        Some(CONFIG),
    );
    let line = tr.summary();
    eprintln!("level plate: {line}");
    assert!(!tr.stop, "{line}");
    assert!(tr.misalignment[0] < 1e-9, "{line}");
    assert!(tr.worst_after(0.0) < 0.1, "{line}");
    let f = tr.mean_tool_force_over_last(1.0);
    assert!((f - 50.0).abs() <= 1.0, "{line}: pressing {f:.2} N");
}
