//! Processor tests. Every expected value is derived by hand in the comments
//! (geometry of the specific angles, explicit cross products), never by calling
//! the code under test a second time.

use super::*;

/// 2 kg under standard gravity.
const W: f64 = 2.0 * 9.81; // 19.62 N
/// CoG (10, 20, 50) mm in the sensor frame, in m.
const R: [f64; 3] = [0.01, 0.02, 0.05];
const TOL: f64 = 1e-9;

fn loaded(mount_translation: [f64; 3], mount_abc: [f64; 3]) -> ProcessingConfig {
    ProcessingConfig {
        sensor_to_tool: MountingConfig {
            translation: mount_translation,
            abc: mount_abc,
        },
        tool_load: ToolLoadConfig {
            mass: 2.0,
            cog: [10.0, 20.0, 50.0],
        },
        ..ProcessingConfig::default()
    }
}

/// r × f written out component by component.
fn gravity_reading(f: [f64; 3]) -> Wrench {
    let [rx, ry, rz] = R;
    let [fx, fy, fz] = f;
    Wrench::from([
        fx,
        fy,
        fz,
        ry * fz - rz * fy,
        rz * fx - rx * fz,
        rx * fy - ry * fx,
    ])
}

fn assert_wrench(got: Wrench, want: [f64; 6], what: &str) {
    for (i, (g, w)) in got.to_array().iter().zip(want).enumerate() {
        assert!(
            (g - w).abs() < TOL,
            "{what}: component {i} = {g}, expected {w}"
        );
    }
}

fn assert_zero(p: &Processed, what: &str) {
    assert_wrench(p.base, [0.0; 6], what);
    assert_wrench(p.tool, [0.0; 6], what);
    assert!(
        p.contact_force.abs() < TOL,
        "{what}: F = {}",
        p.contact_force
    );
}

#[test]
fn gravity_readings_by_hand_in_90_degree_steps() {
    // Identity mounting, so sensor axes = tool axes; weight (0,0,−W) in base.
    let cases: [([f64; 3], [f64; 3], [f64; 6]); 8] = [
        // Upright: weight along sensor −z; τ = (0.02·(−W), −0.01·(−W), 0).
        (
            [0.0, 0.0, 0.0],
            [0.0, 0.0, -W],
            [0.0, 0.0, -W, -0.3924, 0.1962, 0.0],
        ),
        // A only turns about the gravity axis: nothing changes.
        (
            [90.0, 0.0, 0.0],
            [0.0, 0.0, -W],
            [0.0, 0.0, -W, -0.3924, 0.1962, 0.0],
        ),
        (
            [-135.0, 0.0, 0.0],
            [0.0, 0.0, -W],
            [0.0, 0.0, -W, -0.3924, 0.1962, 0.0],
        ),
        // B = 90°: tool x points to base −z, so the weight lies along sensor +x;
        // τ = (0, r_z·W, −r_y·W) = (0, 0.981, −0.3924).
        (
            [0.0, 90.0, 0.0],
            [W, 0.0, 0.0],
            [W, 0.0, 0.0, 0.0, 0.981, -0.3924],
        ),
        // B = −90°: tool x points up, weight along sensor −x.
        (
            [0.0, -90.0, 0.0],
            [-W, 0.0, 0.0],
            [-W, 0.0, 0.0, 0.0, -0.981, 0.3924],
        ),
        // C = 90°: tool y → base z, so base −z is sensor −y; τ = (r_z·W, 0, −r_x·W).
        (
            [0.0, 0.0, 90.0],
            [0.0, -W, 0.0],
            [0.0, -W, 0.0, 0.981, 0.0, -0.1962],
        ),
        // C = 180°: tool pointing down, weight along sensor +z.
        (
            [0.0, 0.0, 180.0],
            [0.0, 0.0, W],
            [0.0, 0.0, W, 0.3924, -0.1962, 0.0],
        ),
        // A = 90°, B = 90°: tool x → base −z again, weight along sensor +x.
        (
            [90.0, 90.0, 0.0],
            [W, 0.0, 0.0],
            [W, 0.0, 0.0, 0.0, 0.981, -0.3924],
        ),
    ];
    let mut p = WrenchProcessor::new(&loaded([0.0; 3], [0.0; 3])).unwrap();
    for (abc, force, numeric) in cases {
        // The two hand derivations (numbers and r × f) agree…
        assert_wrench(gravity_reading(force), numeric, "hand numbers");
        // …and feeding the physical reading in leaves nothing.
        let out = p.process(Wrench::from(numeric), abc, 0.012).unwrap();
        assert_zero(&out, &format!("abc {abc:?}"));
    }
}

#[test]
fn gravity_reading_at_arbitrary_angles() {
    // The weight in sensor coordinates is Rᵀ·(0,0,−W) = −W·(third row of R)
    // = W·(sB, −cB·sC, −cB·cC), independent of A (module docs of `pose`).
    let mut p = WrenchProcessor::new(&loaded([0.0, 0.0, 75.0], [0.0; 3])).unwrap();
    for abc in [
        [37.0, 25.0, -140.0],
        [-100.0, -61.0, 12.0],
        [170.0, 5.0, 95.0],
    ] {
        let (sb, cb) = f64::to_radians(abc[1]).sin_cos();
        let (sc, cc) = f64::to_radians(abc[2]).sin_cos();
        let reading = gravity_reading([W * sb, -W * cb * sc, -W * cb * cc]);
        let out = p.process(reading, abc, 0.012).unwrap();
        assert_zero(&out, &format!("abc {abc:?}"));
    }
}

#[test]
fn gravity_with_a_rotated_mounting() {
    // Sensor flipped about tool x (R_TS = Rx(180°)), 120 mm down the tool z:
    // the translation moves no weight. Robot upright: sensor z = base −z, so the
    // weight reads along sensor +z.
    let mut p = WrenchProcessor::new(&loaded([0.0, 0.0, 120.0], [0.0, 0.0, 180.0])).unwrap();
    let out = p
        .process(gravity_reading([0.0, 0.0, W]), [0.0; 3], 0.012)
        .unwrap();
    assert_zero(&out, "flipped mount, upright robot");
    // Robot C = 180° undoes the flip: the sensor hangs upright again.
    let out = p
        .process(gravity_reading([0.0, 0.0, -W]), [0.0, 0.0, 180.0], 0.012)
        .unwrap();
    assert_zero(&out, "flipped mount, robot C=180");

    // Sensor turned A = 90° in the tool (sensor x → tool y, sensor y → tool −x),
    // robot B = 90° (tool x → base −z). Base −z = tool x = sensor −y.
    let mut p = WrenchProcessor::new(&loaded([0.0; 3], [90.0, 0.0, 0.0])).unwrap();
    let reading = gravity_reading([0.0, -W, 0.0]);
    assert_wrench(reading, [0.0, -W, 0.0, 0.981, 0.0, -0.1962], "hand numbers");
    let out = p.process(reading, [0.0, 90.0, 0.0], 0.012).unwrap();
    assert_zero(&out, "mount A=90, robot B=90");
}

#[test]
fn expected_gravity_wrench_is_the_hand_value() {
    let p = WrenchProcessor::new(&loaded([0.0; 3], [0.0; 3])).unwrap();
    let g = p.expected_gravity_wrench([0.0, 90.0, 0.0]).unwrap();
    assert_wrench(g, [W, 0.0, 0.0, 0.0, 0.981, -0.3924], "B=90");
    assert!(p.expected_gravity_wrench([f64::NAN, 0.0, 0.0]).is_err());
}

#[test]
fn contact_with_gravity_compensation() {
    // CoG on the sensor axis (0,0,50) mm, so the weight makes no torque. Pressing
    // down with 30 N: the sensor reads the reaction +30 N plus the weight −19.62 N.
    let mut c = loaded([0.0; 3], [0.0; 3]);
    c.tool_load.cog = [0.0, 0.0, 50.0];
    let mut p = WrenchProcessor::new(&c).unwrap();
    let out = p
        .process(
            Wrench::from([0.0, 0.0, 30.0 - W, 0.0, 0.0, 0.0]),
            [0.0; 3],
            0.012,
        )
        .unwrap();
    assert_wrench(out.base, [0.0, 0.0, 30.0, 0.0, 0.0, 0.0], "base");
    assert!((out.contact_force - 30.0).abs() < TOL);
}

#[test]
fn tare_then_reorient_stays_zero() {
    // The sensor has an offset b; the load's weight comes on top of it.
    let b = [1.5, -2.0, 0.7, 0.05, -0.03, 0.02];
    let with_offset = |g: [f64; 6]| {
        let mut a = [0.0; 6];
        for i in 0..6 {
            a[i] = b[i] + g[i];
        }
        Wrench::from(a)
    };
    let upright = [0.0, 0.0, -W, -0.3924, 0.1962, 0.0];
    let b90 = [W, 0.0, 0.0, 0.0, 0.981, -0.3924];
    let c180 = [0.0, 0.0, W, 0.3924, -0.1962, 0.0];
    let c90 = [0.0, -W, 0.0, 0.981, 0.0, -0.1962];

    let mut p = WrenchProcessor::new(&loaded([0.0; 3], [0.0; 3])).unwrap();
    p.tare(with_offset(upright), [0.0; 3]).unwrap();
    assert_wrench(p.bias(), b, "bias excludes the weight");
    for (g, abc) in [
        (upright, [0.0; 3]),
        (b90, [0.0, 90.0, 0.0]),
        (c180, [0.0, 0.0, 180.0]),
    ] {
        let out = p.process(with_offset(g), abc, 0.012).unwrap();
        assert_zero(&out, &format!("after upright tare, abc {abc:?}"));
    }

    // Tared sideways, then brought upright.
    let mut p = WrenchProcessor::new(&loaded([0.0; 3], [0.0; 3])).unwrap();
    p.tare(with_offset(c90), [0.0, 0.0, 90.0]).unwrap();
    assert_wrench(p.bias(), b, "bias from C=90");
    let out = p.process(with_offset(upright), [0.0; 3], 0.012).unwrap();
    assert_zero(&out, "after C=90 tare, upright");
}

#[test]
fn tare_refuses_non_finite_and_keeps_the_old_bias() {
    let mut c = ProcessingConfig::default();
    c.tare.bias = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    let mut p = WrenchProcessor::new(&c).unwrap();
    assert_wrench(p.bias(), [1.0, 0.0, 0.0, 0.0, 0.0, 0.0], "configured bias");
    let bad = Wrench::from([f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0]);
    assert_eq!(
        p.tare(bad, [0.0; 3]),
        Err(ProcessingError::NonFinite { what: "mean_raw" })
    );
    assert!(p.tare(Wrench::ZERO, [0.0, f64::INFINITY, 0.0]).is_err());
    assert!(p.set_bias(bad).is_err());
    assert_wrench(p.bias(), [1.0, 0.0, 0.0, 0.0, 0.0, 0.0], "unchanged");
}

#[test]
fn known_wrench_through_a_known_mounting() {
    // Sensor turned 180° about tool z (R_TS = diag(−1,−1,1)), origin 100 mm up
    // the tool z axis (p = (0,0,0.1) m). Sensor wrench f = (1,2,3), τ = (0.1,0.2,0.3).
    // Tool: f_T = (−1,−2,3); R·τ = (−0.1,−0.2,0.3); p × f_T = (0.2,−0.1,0);
    // τ_T = (0.1,−0.3,0.3).
    let c = ProcessingConfig {
        sensor_to_tool: MountingConfig {
            translation: [0.0, 0.0, 100.0],
            abc: [180.0, 0.0, 0.0],
        },
        ..ProcessingConfig::default()
    };
    let raw = Wrench::from([1.0, 2.0, 3.0, 0.1, 0.2, 0.3]);
    let tool = [-1.0, -2.0, 3.0, 0.1, -0.3, 0.3];

    // Robot A = 90°: base = Rz(90°)·tool, (x,y,z) → (−y, x, z).
    let mut p = WrenchProcessor::new(&c).unwrap();
    let out = p.process(raw, [90.0, 0.0, 0.0], 0.012).unwrap();
    assert_wrench(out.tool, tool, "tool");
    assert_wrench(out.base, [2.0, -1.0, 3.0, 0.3, 0.1, 0.3], "base, A=90");
    // F = −(f_B·n) = −(3·(−1)) = 3.
    assert!((out.contact_force - 3.0).abs() < TOL);

    // Robot B = 90°: base = Ry(90°)·tool, (x,y,z) → (z, y, −x).
    let out = p.process(raw, [0.0, 90.0, 0.0], 0.012).unwrap();
    assert_wrench(out.tool, tool, "tool");
    assert_wrench(out.base, [3.0, -2.0, 1.0, 0.3, -0.3, -0.1], "base, B=90");
    // F = −(f_B·n) = −(1·(−1)) = +1.
    assert!((out.contact_force - 1.0).abs() < TOL);
}

#[test]
fn low_pass_step_response_through_the_processor() {
    let (tau, dt) = (0.05, 0.012);
    let by_time_constant = ProcessingConfig {
        low_pass: LowPassConfig {
            time_constant: Some(tau),
            cutoff_hz: None,
        },
        ..ProcessingConfig::default()
    };
    let by_cutoff = ProcessingConfig {
        low_pass: LowPassConfig {
            time_constant: None,
            cutoff_hz: Some(1.0 / (2.0 * core::f64::consts::PI * tau)),
        },
        ..ProcessingConfig::default()
    };
    for c in [by_time_constant, by_cutoff] {
        let mut p = WrenchProcessor::new(&c).unwrap();
        // First sample (zero) initialises the state; the step comes at t = 0.
        p.process(Wrench::ZERO, [0.0; 3], dt).unwrap();
        for k in 1..=100 {
            let out = p
                .process(Wrench::from([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]), [0.0; 3], dt)
                .unwrap();
            let want = 1.0 - (-(k as f64) * dt / tau).exp();
            assert!((out.base.force.z - want).abs() < TOL, "k={k}");
            assert!((out.contact_force - want).abs() < TOL, "k={k}");
        }
    }
}

#[test]
fn constant_contact_stays_constant_while_the_tool_turns() {
    // Filtering in the base frame: a 30 N reaction along base +z, tool upright
    // (sensor reads Fz = +30), then the tool turned C = 180° (sensor z now points
    // down, so it reads Fz = −30). The filtered base force must not move.
    let c = ProcessingConfig {
        low_pass: LowPassConfig {
            time_constant: Some(0.1),
            cutoff_hz: None,
        },
        ..ProcessingConfig::default()
    };
    let mut p = WrenchProcessor::new(&c).unwrap();
    let up = Wrench::from([0.0, 0.0, 30.0, 0.0, 0.0, 0.0]);
    let down = Wrench::from([0.0, 0.0, -30.0, 0.0, 0.0, 0.0]);
    for _ in 0..5 {
        let out = p.process(up, [0.0; 3], 0.012).unwrap();
        assert!((out.contact_force - 30.0).abs() < TOL);
    }
    for _ in 0..5 {
        let out = p.process(down, [0.0, 0.0, 180.0], 0.012).unwrap();
        assert!((out.contact_force - 30.0).abs() < TOL);
        assert_wrench(out.tool, [0.0, 0.0, -30.0, 0.0, 0.0, 0.0], "tool axes");
    }
}

#[test]
fn deadband_through_the_processor_is_continuous() {
    let c = ProcessingConfig {
        deadband: DeadbandConfig {
            force: 1.0,
            torque: 0.1,
        },
        ..ProcessingConfig::default()
    };
    let mut p = WrenchProcessor::new(&c).unwrap();
    let f = |p: &mut WrenchProcessor, fz: f64| {
        p.process(Wrench::from([0.0, 0.0, fz, 0.0, 0.0, 0.0]), [0.0; 3], 0.012)
            .unwrap()
            .contact_force
    };
    assert_eq!(f(&mut p, 0.8), 0.0);
    assert_eq!(f(&mut p, 1.0), 0.0);
    assert!((f(&mut p, 1.5) - 0.5).abs() < TOL);
    assert!((f(&mut p, -3.0) + 2.0).abs() < TOL);
    let just_out = f(&mut p, 1.0 + 1e-6);
    assert!(
        just_out > 0.0 && just_out < 2e-6,
        "no jump at the edge: {just_out}"
    );
    // Torque band: |(0.3, 0, 0)| = 0.3 → 0.2.
    let out = p
        .process(
            Wrench::from([0.0, 0.0, 0.0, 0.3, 0.0, 0.0]),
            [0.0; 3],
            0.012,
        )
        .unwrap();
    assert_wrench(out.base, [0.0, 0.0, 0.0, 0.2, 0.0, 0.0], "torque band");
}

#[test]
fn contact_force_sign_default_mounting() {
    // Identity mounting, robot A = B = C = 0, n = (0,0,−1): pressing down, the
    // surface pushes the tool up, the sensor reads Fz = +30 N ⇒ F = −(30·(−1)) = +30.
    let mut p = WrenchProcessor::new(&ProcessingConfig::default()).unwrap();
    let out = p
        .process(
            Wrench::from([0.0, 0.0, 30.0, 0.0, 0.0, 0.0]),
            [0.0; 3],
            0.012,
        )
        .unwrap();
    assert_eq!(out.base.force.z, 30.0);
    assert_eq!(out.contact_force, 30.0);
    // Lifting off against adhesion (reaction pulling down) is a negative force.
    let out = p
        .process(
            Wrench::from([0.0, 0.0, -5.0, 0.0, 0.0, 0.0]),
            [0.0; 3],
            0.012,
        )
        .unwrap();
    assert_eq!(out.contact_force, -5.0);
    // Tool pointing down (C = 180°): sensor z = base −z, so the same upward
    // reaction reads Fz = −30 N on the sensor, and F is still +30 N.
    let out = p
        .process(
            Wrench::from([0.0, 0.0, -30.0, 0.0, 0.0, 0.0]),
            [0.0, 0.0, 180.0],
            0.012,
        )
        .unwrap();
    assert!((out.contact_force - 30.0).abs() < TOL);
    assert!((out.base.force.z - 30.0).abs() < TOL);
}

#[test]
fn contact_force_sign_along_base_x() {
    // n = (1,0,0) (given unnormalised as (2,0,0)): pressing towards +x, the
    // surface pushes the tool towards −x, sensor Fx = −30 ⇒ F = −(−30·1) = +30.
    let c = ProcessingConfig {
        contact_direction: [2.0, 0.0, 0.0],
        ..ProcessingConfig::default()
    };
    let mut p = WrenchProcessor::new(&c).unwrap();
    assert_eq!(p.contact_direction(), Vector3::new(1.0, 0.0, 0.0));
    let out = p
        .process(
            Wrench::from([-30.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
            [0.0; 3],
            0.012,
        )
        .unwrap();
    assert_eq!(out.contact_force, 30.0);
    // A force along z does not count along x.
    let out = p
        .process(
            Wrench::from([0.0, 0.0, 30.0, 0.0, 0.0, 0.0]),
            [0.0; 3],
            0.012,
        )
        .unwrap();
    assert_eq!(out.contact_force, 0.0);
}

#[test]
fn bad_contact_direction_is_refused_by_name() {
    for n in [
        [0.0, 0.0, 0.0],
        [f64::NAN, 0.0, 1.0],
        [0.0, f64::INFINITY, 0.0],
    ] {
        let c = ProcessingConfig {
            contact_direction: n,
            ..ProcessingConfig::default()
        };
        let e = WrenchProcessor::new(&c).unwrap_err();
        assert!(matches!(
            e,
            ProcessingError::InvalidConfig {
                key: "contact_direction",
                ..
            }
        ));
        assert!(e.to_string().contains("contact_direction"), "{e}");
    }
}

#[test]
fn non_finite_input_is_refused_and_leaves_the_filter_alone() {
    let (tau, dt) = (0.05, 0.012);
    let c = ProcessingConfig {
        low_pass: LowPassConfig {
            time_constant: Some(tau),
            cutoff_hz: None,
        },
        ..ProcessingConfig::default()
    };
    let mut p = WrenchProcessor::new(&c).unwrap();
    let one = Wrench::from([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
    p.process(Wrench::ZERO, [0.0; 3], dt).unwrap();
    let nan = Wrench::from([0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0]);
    assert_eq!(
        p.process(nan, [0.0; 3], dt),
        Err(ProcessingError::NonFinite { what: "raw_sensor" })
    );
    assert_eq!(
        p.process(one, [0.0, f64::NAN, 0.0], dt),
        Err(ProcessingError::NonFinite {
            what: "robot_abc_deg"
        })
    );
    assert!(matches!(
        p.process(one, [0.0; 3], -0.001),
        Err(ProcessingError::InvalidDt { .. })
    ));
    assert!(matches!(
        p.process(one, [0.0; 3], f64::NAN),
        Err(ProcessingError::InvalidDt { .. })
    ));
    // Overflow: |(1e308, 1e308, 0)| = ∞ inside the deadband.
    let mut c2 = c.clone();
    c2.deadband.force = 1.0;
    let mut q = WrenchProcessor::new(&c2).unwrap();
    let huge = Wrench::from([1e308, 1e308, 0.0, 0.0, 0.0, 0.0]);
    assert!(matches!(
        q.process(huge, [0.0; 3], dt),
        Err(ProcessingError::NonFinite { .. })
    ));
    // The rejected samples never happened: one step of size dt from zero.
    let out = p.process(one, [0.0; 3], dt).unwrap();
    assert!((out.base.force.z - (1.0 - (-dt / tau).exp())).abs() < TOL);
}

#[test]
fn tare_resets_the_filter() {
    let c = ProcessingConfig {
        low_pass: LowPassConfig {
            time_constant: Some(1.0),
            cutoff_hz: None,
        },
        ..ProcessingConfig::default()
    };
    let mut p = WrenchProcessor::new(&c).unwrap();
    let offset = Wrench::from([0.0, 0.0, 4.0, 0.0, 0.0, 0.0]);
    p.process(offset, [0.0; 3], 0.012).unwrap();
    p.tare(offset, [0.0; 3]).unwrap();
    // Without the reset the output would decay slowly from 4 N towards 0.
    let out = p.process(offset, [0.0; 3], 0.012).unwrap();
    assert_eq!(out.base, Wrench::ZERO);
}
