//! Per-axis mode with 6-D parameters: two axes pressing with different laws'
//! parameters reach their own setpoints; an unselected axis gets no correction.

use forcegate::control::{ControlConfig, ControlInput, Controller, TaskInput};
use forcegate::kin::pose::{abc_from_rotation, rotation_from_abc};
use forcegate::sim::plant::{Plant, PlantParams};
use nalgebra::{Rotation3, Vector3};

#[test]
fn x_and_z_press_with_their_own_force_setpoints() {
    let cfg: ControlConfig = toml::from_str(
        r#"
        law = "explicit_i"
        axes = [true, false, true, false, false, false]
        [explicit_i]
        ki = 0.05
        force = 30.0
        [per_axis.X.explicit_i]
        ki = 0.1
        force = 10.0
        "#,
    )
    .unwrap();
    let dt = 0.012;
    let mut c = Controller::new(&cfg, dt).unwrap();
    let p = PlantParams::default();
    let mut plants = [
        Plant::new(p, 0.0).unwrap(),
        Plant::new(p, 0.0).unwrap(),
        Plant::new(p, 0.0).unwrap(),
    ];
    // Springs of 82 N/mm, 1 mm away along +X and +Z (the pressing direction of axis i is +e_i).
    let c_e = 82.0;
    let force = |x: f64| if x > 1.0 { c_e * (x - 1.0) } else { 0.0 };
    let mut pos = [0.0; 3];
    let mut last = [0.0; 6];
    for k in 0..2500 {
        let reaction = [
            -force(pos[0]),
            -force(pos[1]),
            -force(pos[2]),
            0.0,
            0.0,
            0.0,
        ];
        let out = c.step(&ControlInput {
            t: k as f64 * dt,
            dt,
            reaction_base: reaction,
            contact_force: 0.0,
            actual_offset: [pos[0], pos[1], pos[2], 0.0, 0.0, 0.0],
            force_usable: true,
            external_setpoint: None,
        });
        last = out.correction;
        for i in 0..3 {
            pos[i] = plants[i].step(out.correction[i]);
        }
    }
    assert!(
        (force(pos[0]) - 10.0).abs() < 0.05,
        "X presses {}",
        force(pos[0])
    );
    assert!(
        (force(pos[2]) - 30.0).abs() < 0.15,
        "Z presses {}",
        force(pos[2])
    );
    assert_eq!(last[1], 0.0, "unselected Y gets no correction");
}

#[test]
fn per_axis_errors_name_the_axis_and_need_per_axis_mode() {
    let bad: ControlConfig = toml::from_str(
        "law = \"damping\"\naxes = [false, false, true, false, false, false]\n[per_axis.Z.damping]\nd = -1.0\nvelocity = 5.0\n",
    )
    .unwrap();
    let e = bad.validate().unwrap_err().to_string();
    assert!(
        e.contains("control.per_axis.Z") && e.contains("damping.d"),
        "{e}"
    );
    let no_axes: ControlConfig =
        toml::from_str("law = \"damping\"\n[per_axis.Z.damping]\nd = 5.0\n").unwrap();
    assert!(
        no_axes
            .validate()
            .unwrap_err()
            .to_string()
            .contains("control.axes")
    );
    let bad_name: ControlConfig =
        toml::from_str("law = \"damping\"\naxes = [true, false, false, false, false, false]\n[per_axis.Q.damping]\nd = 5.0\n").unwrap();
    assert!(bad_name.validate().is_err());
}

fn input(reaction: [f64; 6], offset: [f64; 6]) -> ControlInput {
    ControlInput {
        t: 0.0,
        dt: 0.012,
        reaction_base: reaction,
        contact_force: 0.0,
        actual_offset: offset,
        force_usable: true,
        external_setpoint: None,
    }
}

/// Issue 18's task frame: with `frame = "tool"` a Z press on a tool tilted 30°
/// about base Y (and turned 40° about its axis) moves along the tool's Z —
/// RKorr X Y Z is that direction in the base frame — and the force the law
/// sees is the reaction along the tool's Z; in the base frame the same Z press
/// moves along base Z only.
#[test]
fn a_tool_frame_z_press_on_a_tilted_tool_presses_along_the_tool_axis() {
    let text = |frame: &str| {
        format!(
            "law = \"damping\"\nframe = \"{frame}\"\naxes = [false, false, true, false, false, false]\n[damping]\nd = 5.0\nvelocity = 10.0\n"
        )
    };
    let pose = [500.0, 0.0, 800.0, 40.0, 30.0, 180.0];
    let poses = TaskInput {
        actual: Some(pose),
        start: Some(pose),
        ..TaskInput::default()
    };
    let r = rotation_from_abc(pose[3], pose[4], pose[5]);
    let tool_z = r * Vector3::z();
    let cfg: ControlConfig = toml::from_str(&text("tool")).unwrap();
    let mut c = Controller::new(&cfg, 0.012).unwrap();
    // Free space: Ẋ_d = 10 mm/s along the tool's Z, 0.12 mm per cycle.
    let out = c.step_at(&input([0.0; 6], [0.0; 6]), &poses);
    let moved = Vector3::new(out.correction[0], out.correction[1], out.correction[2]);
    assert!(
        (moved - tool_z * 0.12).norm() < 1e-12,
        "{moved:?} vs {tool_z:?}"
    );
    assert_eq!(
        &out.correction[3..],
        &[0.0; 3],
        "no rotational axis selected"
    );
    // A reaction of 50 N against the tool's Z (the environment pushing back
    // along −z_tool) holds it: F = d·Ẋ_d, nothing moves further.
    let w = -tool_z * 50.0;
    let held = c.step_at(&input([w.x, w.y, w.z, 0.0, 0.0, 0.0], [0.0; 6]), &poses);
    assert!((held.correction[0] - out.correction[0]).abs() < 1e-12);
    assert!((held.correction[2] - out.correction[2]).abs() < 1e-12);
    // A 50 N reaction straight up (base +Z) is not along the tool's axis: in
    // the tool frame the law sees its projection, 50·cos 30° N, and moves on.
    let base_w = [0.0, 0.0, 50.0, 0.0, 0.0, 0.0];
    let mut c2 = Controller::new(&cfg, 0.012).unwrap();
    let o2 = c2.step_at(&input(base_w, [0.0; 6]), &poses);
    let along = Vector3::new(o2.correction[0], o2.correction[1], o2.correction[2]).dot(&tool_z);
    let expected = 0.012 * (50.0 - 50.0 * tool_z.z.abs()) / 5.0;
    assert!((along - expected).abs() < 1e-12, "{along} vs {expected}");
    // Base frame: the Z press moves along base Z, whatever the tool's tilt.
    let cfg: ControlConfig = toml::from_str(&text("base")).unwrap();
    let mut b = Controller::new(&cfg, 0.012).unwrap();
    let o = b.step_at(&input([0.0; 6], [0.0; 6]), &poses);
    assert_eq!([o.correction[0], o.correction[1]], [0.0, 0.0]);
    assert!((o.correction[2] - 0.12).abs() < 1e-12);
}

/// A rotational axis in the tool frame turns about the tool's own axis: a
/// pressing torque about the tool's X (axis C) with the torque law makes the
/// commanded orientation R_start·Rx(φ), φ = −τ·dt/d, and RKorr A B C is that
/// orientation's A B C minus the start's; in the base frame C turns about
/// base X: Rx(φ)·R_start.
#[test]
fn the_torque_law_turns_about_the_task_frame_s_axis() {
    let text = |frame: &str| {
        format!(
            "law = \"damping\"\nframe = \"{frame}\"\naxes = [false, false, false, false, false, true]\n[per_axis.C.torque]\nd = 0.1\n[limits]\nmax_rotation_rate = 1000.0\n"
        )
    };
    let start = [500.0, 0.0, 800.0, 20.0, 30.0, 170.0];
    let poses = TaskInput {
        actual: Some(start),
        start: Some(start),
        ..TaskInput::default()
    };
    let r0 = rotation_from_abc(start[3], start[4], start[5]);
    for frame in ["tool", "base"] {
        let cfg: ControlConfig = toml::from_str(&text(frame)).unwrap();
        let mut c = Controller::new(&cfg, 0.012).unwrap();
        // The tool presses 2 N·m about the task frame's X: the reaction is −2 N·m
        // about it, the law turns the other way at 2/0.1 = 20 deg/s.
        let x = if frame == "tool" {
            r0 * Vector3::x()
        } else {
            Vector3::x()
        };
        let t = -x * 2.0;
        let out = c.step_at(&input([0.0, 0.0, 0.0, t.x, t.y, t.z], [0.0; 6]), &poses);
        let phi = (-20.0f64 * 0.012).to_radians();
        let want = if frame == "tool" {
            r0 * Rotation3::from_axis_angle(&Vector3::x_axis(), phi)
        } else {
            Rotation3::from_axis_angle(&Vector3::x_axis(), phi) * r0
        };
        let abc = abc_from_rotation(&want);
        for i in 0..3 {
            let d = out.correction[3 + i] - (abc[i] - start[3 + i]);
            assert!(d.abs() < 1e-9, "{frame}: {:?} vs {abc:?}", out.correction);
        }
        assert_eq!(&out.correction[..3], &[0.0; 3], "{frame}");
    }
}

/// A restarted gateway resuming a per-axis session (tool frame, a turned
/// tool): the first step sends the correction in force again, bit for bit, and
/// the next moves on from it by one cycle's worth, never a jump.
#[test]
fn a_resumed_tool_frame_session_goes_on_from_the_correction_in_force() {
    let cfg: ControlConfig = toml::from_str(
        "law = \"damping\"\nframe = \"tool\"\naxes = [false, false, true, false, true, false]\n[damping]\nd = 5.0\nvelocity = 10.0\n[per_axis.B.torque]\nd = 0.1\n[limits]\nmax_rotation = 15.0\nmax_rotation_rate = 30.0\n",
    )
    .unwrap();
    let start = [500.0, 0.0, 800.0, 0.0, 0.0, 180.0];
    // 1 N·m pressed about the tool's Y (reaction −1 N·m about it, base frame).
    let r0 = rotation_from_abc(start[3], start[4], start[5]);
    let t = r0 * Vector3::new(0.0, -1.0, 0.0);
    let w = [0.0, 0.0, 0.0, t.x, t.y, t.z];
    let mut a = Controller::new(&cfg, 0.012).unwrap();
    let mut pose = start;
    let mut last = [0.0; 6];
    for _ in 0..50 {
        let out = a.step_at(
            &input(w, [0.0; 6]),
            &TaskInput {
                actual: Some(pose),
                start: Some(start),
                ..TaskInput::default()
            },
        );
        last = out.correction;
        // The robot follows at once (a plant-free check of the mapping).
        for i in 0..6 {
            pose[i] = start[i] + last[i];
        }
    }
    assert!(last[4].abs() > 1.0 && last[2] != 0.0, "{last:?}");
    let mut b = Controller::new(&cfg, 0.012).unwrap();
    b.resume(&last, false, 0.0, None);
    let poses = TaskInput {
        actual: Some(pose),
        start: Some(start),
        ..TaskInput::default()
    };
    let held = b.step_at(&input(w, [0.0; 6]), &poses).correction;
    assert_eq!(
        held, last,
        "the first resumed step sends the correction in force"
    );
    let next = b.step_at(&input(w, [0.0; 6]), &poses).correction;
    let dz = Vector3::new(next[0] - held[0], next[1] - held[1], next[2] - held[2]).norm();
    assert!(dz <= 10.0 * 0.012 + 1e-9, "{dz}");
    assert!(
        (next[4] - held[4]).abs() <= 30.0 * 0.012 + 1e-9,
        "{next:?} {held:?}"
    );
    assert!(next[4] != held[4], "the torque law goes on");
}
