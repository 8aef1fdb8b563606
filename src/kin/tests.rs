//! Kinematics checked against published references, not against itself: hand-computed
//! home poses from the ROS-Industrial URDF dimensions, an independent forward chain
//! built literally from those URDFs (joint origins and axes), the crate's own KUKA
//! preset, and finite differences for the Jacobian.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use super::*;

/// SplitMix64 → uniform [0, 1): deterministic samples of the workspace.
struct Uniform(u64);

impl Uniform {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }

    fn within(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

/// One URDF joint: origin (mm) in the parent link and the axis in the child link.
struct UrdfJoint {
    origin: [f64; 3],
    axis: [f64; 3],
}

/// The ROS-Industrial URDF of a preset (`kuka_experimental/*/urdf/*_macro.xacro`),
/// transcribed: joint_a1..a6 origins and axes, and `tool0` (the KUKA $FLANGE):
/// a translation along link_6 x and `rpy = (0, 90°, 0)`.
fn urdf(model: RobotModel) -> ([UrdfJoint; 6], [f64; 3]) {
    let j = |origin, axis| UrdfJoint { origin, axis };
    let (z_down, y, x_back) = ([0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]);
    match model {
        RobotModel::Kr16_2 => (
            [
                j([0.0, 0.0, 675.0], z_down),
                j([260.0, 0.0, 0.0], y),
                j([680.0, 0.0, 0.0], y),
                j([670.0, 0.0, -35.0], x_back),
                j([0.0, 0.0, 0.0], y),
                j([0.0, 0.0, 0.0], x_back),
            ],
            [158.0, 0.0, 0.0],
        ),
        RobotModel::Kr6R700Sixx => (
            [
                j([0.0, 0.0, 400.0], z_down),
                j([25.0, 0.0, 0.0], y),
                j([315.0, 0.0, 0.0], y),
                j([0.0, 0.0, 35.0], x_back),
                j([365.0, 0.0, 0.0], y),
                j([80.0, 0.0, 0.0], x_back),
            ],
            [0.0; 3],
        ),
        RobotModel::Kr6R900_2 => (
            [
                j([0.0, 0.0, 400.0], z_down),
                j([25.0, 0.0, 0.0], y),
                j([455.0, 0.0, 0.0], y),
                j([0.0, 0.0, 25.0], x_back),
                j([420.0, 0.0, 0.0], y),
                j([90.0, 0.0, 0.0], x_back),
            ],
            [0.0; 3],
        ),
        RobotModel::Kr210R3100_2 | RobotModel::Custom => (
            [
                j([0.0, 0.0, 645.0], z_down),
                j([330.0, 0.0, 0.0], y),
                j([1350.0, 0.0, 0.0], y),
                j([1420.0, 0.0, 115.0], x_back),
                j([0.0, 0.0, 0.0], y),
                j([240.0, 0.0, 0.0], x_back),
            ],
            [0.0; 3],
        ),
    }
}

/// The flange by composing the URDF's joint transforms (ROS joint values are the
/// controller's axis angles).
fn urdf_fk(model: RobotModel, axes: &Axes) -> Isometry3<f64> {
    let (joints, tool0) = urdf(model);
    let mut t = Isometry3::identity();
    for (j, a) in joints.iter().zip(axes) {
        let axis = nalgebra::Unit::new_normalize(Vector3::from(j.axis));
        t *= Isometry3::from_parts(
            Translation3::from(Vector3::from(j.origin)),
            UnitQuaternion::from_axis_angle(&axis, a.to_radians()),
        );
    }
    t * Isometry3::from_parts(
        Translation3::from(Vector3::from(tool0)),
        UnitQuaternion::from_euler_angles(0.0, 90f64.to_radians(), 0.0),
    )
}

fn angle_between(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
    (a.rotation * b.rotation.inverse()).angle()
}

fn robot(model: RobotModel) -> Robot {
    Robot::preset(model).unwrap()
}

/// Samples of each preset's workspace: within the software limits, away from the
/// singularities (where the branch is not unique).
fn samples(r: &Robot, n: usize, seed: u64) -> Vec<Axes> {
    let mut u = Uniform(seed);
    let lim = *r.joint_limits();
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let q: Axes = std::array::from_fn(|i| {
            // Wrist axes within ±170 so the branch is not a full turn away.
            let [lo, hi] = lim[i];
            u.within(lo.max(-170.0), hi.min(170.0))
        });
        let m = r.singularity_measures(&q);
        if m.wrist_deg > 5.0 && m.elbow_deg > 5.0 && m.shoulder_mm > 50.0 {
            out.push(q);
        }
    }
    out
}

#[test]
fn home_poses_match_the_published_dimensions() {
    // A2 = −90° (upper arm up), A3 = +90° (forearm forward): the flange sits at
    // x = a1 + forearm + flange, z = base + upper arm + the forearm's offset, and
    // points forward (KUKA's A 0, B 90, C 0). Numbers from the URDFs.
    let home = [0.0, -90.0, 90.0, 0.0, 0.0, 0.0];
    for (model, x, z) in [
        (
            RobotModel::Kr16_2,
            260.0 + 670.0 + 158.0,
            675.0 + 680.0 - 35.0,
        ),
        (
            RobotModel::Kr6R700Sixx,
            25.0 + 365.0 + 80.0,
            400.0 + 315.0 + 35.0,
        ),
        (
            RobotModel::Kr6R900_2,
            25.0 + 420.0 + 90.0,
            400.0 + 455.0 + 25.0,
        ),
        (
            RobotModel::Kr210R3100_2,
            330.0 + 1420.0 + 240.0,
            645.0 + 1350.0 + 115.0,
        ),
    ] {
        let p = robot(model).fk(&home).unwrap();
        let want = [x, 0.0, z, 0.0, 90.0, 0.0];
        for (g, w) in p.iter().zip(want) {
            assert!((g - w).abs() < 1e-9, "{model}: {p:?} vs {want:?}");
        }
    }
    // KR 16-2 at home: the RIst a KR C2 shows with $TOOL = $NULLFRAME.
    let p = robot(RobotModel::Kr16_2).fk(&home).unwrap();
    assert!((p[0] - 1088.0).abs() < 1e-9 && (p[2] - 1320.0).abs() < 1e-9);
    // A1 = +30° turns about −z (the URDF's axis): the arm swings to −y.
    let p = robot(RobotModel::Kr16_2)
        .fk(&[30.0, -90.0, 90.0, 0.0, 0.0, 0.0])
        .unwrap();
    assert!((p[1] + 1088.0 * 0.5).abs() < 1e-9, "{p:?}");
}

#[test]
fn forward_kinematics_matches_the_urdf_chain_of_every_preset() {
    for model in RobotModel::PRESETS {
        let r = robot(model);
        let mut worst = (0.0f64, 0.0f64);
        for q in samples(&r, 300, 7) {
            let opw = r.fk_iso(&q).unwrap();
            let chain = urdf_fk(model, &q);
            let dp = (opw.translation.vector - chain.translation.vector).norm();
            let dr = angle_between(&opw, &chain);
            worst = (worst.0.max(dp), worst.1.max(dr));
        }
        eprintln!(
            "{model}: FK vs URDF chain worst position {:.2e} mm, rotation {:.2e} rad",
            worst.0, worst.1
        );
        assert!(
            worst.0 < 1e-9 && worst.1 < 1e-12,
            "{model}: worst position {:.3e} mm, rotation {:.3e} rad",
            worst.0,
            worst.1
        );
    }
}

#[test]
fn the_kr6_r700_sixx_preset_is_the_crates_own() {
    let crate_preset = Parameters::kuka_kr6_r700_sixx();
    let ours = RobotModel::Kr6R700Sixx.opw().unwrap();
    for (a, b) in [
        (ours.a1, crate_preset.a1),
        (ours.a2, crate_preset.a2),
        (ours.b, crate_preset.b),
        (ours.c1, crate_preset.c1),
        (ours.c2, crate_preset.c2),
        (ours.c3, crate_preset.c3),
        (ours.c4, crate_preset.c4),
    ] {
        assert!((a - 1000.0 * b).abs() < 1e-9, "{a} vs {b} m");
    }
    assert_eq!(ours.sign_corrections, crate_preset.sign_corrections);
    for (o, c) in ours.offsets.iter().zip(crate_preset.offsets) {
        assert!((o.to_radians() - c).abs() < 1e-12);
    }
}

#[test]
fn fk_ik_round_trips_over_the_workspace_of_every_preset() {
    let tools = [[0.0; 6], [10.0, -20.0, 250.0, 15.0, -30.0, 5.0]];
    for model in RobotModel::PRESETS {
        for tool in tools {
            let r = Robot::new(&RobotConfig {
                model,
                tool,
                ..RobotConfig::default()
            })
            .unwrap();
            let mut u = Uniform(11);
            let (mut pose_err, mut rot_err, mut joint_err) = (0.0f64, 0.0f64, 0.0f64);
            for q in samples(&r, 400, 3) {
                let pose = r.fk(&q).unwrap();
                // A seed a few degrees off: the branch nearest it is q's.
                let seed: Axes = std::array::from_fn(|i| q[i] + u.within(-3.0, 3.0));
                let back = r.ik(&pose, &seed).unwrap();
                let a = r.fk_iso(&back).unwrap();
                let b = iso_from_pose(&pose);
                pose_err = pose_err.max((a.translation.vector - b.translation.vector).norm());
                rot_err = rot_err.max(angle_between(&a, &b));
                for (x, y) in back.iter().zip(q) {
                    joint_err = joint_err.max((x - y).abs());
                }
            }
            eprintln!(
                "{model} tool {tool:?}: worst FK∘IK position {pose_err:.2e} mm, rotation {rot_err:.2e} rad, axes {joint_err:.2e} deg"
            );
            assert!(
                pose_err <= 1e-9 && rot_err <= 1e-9 && joint_err <= 1e-9,
                "{model} tool {tool:?}: position {pose_err:.2e} mm, rotation {rot_err:.2e} rad, axes {joint_err:.2e} deg"
            );
        }
    }
}

#[test]
fn ik_near_continues_from_the_seed_without_allocating_a_solution_set() {
    let r = robot(RobotModel::Kr16_2);
    let q = [10.0, -80.0, 100.0, 20.0, 35.0, -40.0];
    let start = r.fk_iso(&q).unwrap();
    // 2 mm down and 0.5° about z: what one cycle of correction asks at most.
    let target = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, -2.0),
        UnitQuaternion::from_euler_angles(0.0, 0.0, 0.5f64.to_radians()),
    ) * start;
    let near = r.ik_near(&target, &q).unwrap();
    let analytic = r.ik(&pose_from_iso(&target), &q).unwrap();
    for (a, b) in near.iter().zip(analytic) {
        assert!((a - b).abs() < 1e-9, "{near:?} vs {analytic:?}");
    }
    let reached = r.fk_iso(&near).unwrap();
    assert!((reached.translation.vector - target.translation.vector).norm() < 1e-9);
}

/// The follower (the mock's ASPos/AIPos, cycle by cycle) lands where `ik_near`
/// does, within the IK tolerances, along a creeping path, a fast one and back
/// at rest — with the kept Jacobian or a fresh one.
#[test]
fn follower_tracks_a_path_within_the_ik_tolerances() {
    let r = robot(RobotModel::Kr16_2);
    let q = [10.0, -80.0, 100.0, 20.0, 35.0, -40.0];
    let start = r.fk_iso(&q).unwrap();
    let mut f = Follower::new(&r, &q).unwrap();
    assert_eq!(f.axes(), q);
    assert_eq!(f.follow(&r, &start).unwrap(), q, "at rest: the same answer");
    let mut seed = q;
    // Creeping (1e-7 mm per cycle), then up to 2 mm and 0.5° per cycle, then at rest.
    let steps = (0..50)
        .map(|k| (k as f64 * 1e-7, 0.0))
        .chain((0..50).map(|k| (k as f64 * 2.0, k as f64 * 0.5)))
        .chain(std::iter::repeat_n((98.0, 24.5), 3));
    for (i, (dz, rz)) in steps.enumerate() {
        let target = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, -dz),
            UnitQuaternion::from_euler_angles(0.0, 0.0, rz.to_radians()),
        ) * start;
        let axes = f.follow(&r, &target).unwrap();
        let near = r.ik_near(&target, &seed).unwrap();
        for (a, b) in axes.iter().zip(near) {
            assert!((a - b).abs() < 1e-9, "step {i}: {axes:?} vs {near:?}");
        }
        let reached = r.fk_iso(&axes).unwrap();
        assert!(
            (reached.translation.vector - target.translation.vector).norm() < 1e-8,
            "step {i}"
        );
        assert!(angle_between(&reached, &target) < 1e-11, "step {i}");
        assert_eq!(f.axes(), axes);
        seed = axes;
    }
    // A target out of reach is an error that leaves the follower where it was.
    let before = f.axes();
    let far =
        Isometry3::from_parts(Translation3::new(0.0, 0.0, 1e5), UnitQuaternion::identity()) * start;
    assert!(f.follow(&r, &far).is_err());
    assert_eq!(f.axes(), before);
}

#[test]
fn jacobian_matches_central_differences_of_the_forward_kinematics() {
    for model in RobotModel::PRESETS {
        let r = Robot::new(&RobotConfig {
            model,
            tool: [5.0, 10.0, 200.0, 0.0, 20.0, 0.0],
            ..RobotConfig::default()
        })
        .unwrap();
        for q in samples(&r, 50, 5) {
            let j = r.jacobian(&q).unwrap();
            let h = 1e-4; // deg
            for c in 0..6 {
                let (mut lo, mut hi) = (q, q);
                lo[c] -= h;
                hi[c] += h;
                let (a, b) = (r.fk_iso(&lo).unwrap(), r.fk_iso(&hi).unwrap());
                let dv = (b.translation.vector - a.translation.vector) / (2.0 * h);
                let dw = (b.rotation * a.rotation.inverse())
                    .scaled_axis()
                    .map(f64::to_degrees)
                    / (2.0 * h);
                for k in 0..3 {
                    let scale = 1.0 + j.column(c).norm();
                    assert!(
                        (j[(k, c)] - dv[k]).abs() < 1e-6 * scale,
                        "{model} {q:?} column {c} row {k}: {} vs {}",
                        j[(k, c)],
                        dv[k]
                    );
                    assert!(
                        (j[(k + 3, c)] - dw[k]).abs() < 1e-6,
                        "{model} {q:?} column {c} row {}: {} vs {}",
                        k + 3,
                        j[(k + 3, c)],
                        dw[k]
                    );
                }
            }
        }
    }
}

#[test]
fn singularities_and_limits_are_named() {
    let r = robot(RobotModel::Kr16_2);
    // Home: A5 = 0 aligns A4 and A6.
    assert_eq!(
        r.singularity(&[0.0, -90.0, 90.0, 0.0, 0.0, 0.0]),
        Some(Singularity::Wrist)
    );
    assert_eq!(r.singularity(&[0.0, -90.0, 90.0, 0.0, 30.0, 0.0]), None);
    // Stretched arm: the forearm's wrist line continues the upper arm
    // (q3 + atan2(a2, c3) = 0, i.e. A3 = −atan2(35, 670)).
    let stretched = -(35f64).atan2(670.0).to_degrees();
    assert_eq!(
        r.singularity(&[0.0, -45.0, stretched + 1.0, 0.0, 30.0, 0.0]),
        Some(Singularity::Elbow)
    );
    assert!(
        (r.singularity_measures(&[0.0, -45.0, stretched, 0.0, 30.0, 0.0])
            .elbow_deg)
            .abs()
            < 1e-9
    );
    // Wrist centre above the A1 axis: upper arm vertical, forearm tilted back over
    // the base (A3 ≈ −26°).
    let mut q = [0.0; 6];
    let mut best = f64::MAX;
    for k in 0..=4000 {
        let a3 = -60.0 + f64::from(k) * 0.01;
        let c = [0.0, -90.0, a3, 0.0, 30.0, 0.0];
        let m = r.singularity_measures(&c);
        if m.shoulder_mm < best {
            best = m.shoulder_mm;
            q = c;
        }
    }
    assert!(best < 1.0, "{best}");
    assert_eq!(r.singularity(&q), Some(Singularity::Shoulder));
    // The wrist centre really is on the A1 axis (independent: the URDF chain).
    let flange = urdf_fk(RobotModel::Kr16_2, &q);
    let wrist = flange.translation.vector - flange.rotation * Vector3::new(0.0, 0.0, 158.0);
    assert!(wrist.x.hypot(wrist.y) < 1.0, "{wrist:?}");

    assert_eq!(
        r.check_limits(&[0.0, 40.0, 90.0, 0.0, 0.0, 0.0]),
        Err(LimitViolation {
            axis: 1,
            above: true,
            value: 40.0
        })
    );
    assert!(matches!(
        r.guard(&[0.0, -90.0, -131.0, 0.0, 30.0, 0.0]),
        Err(Violation::Limit(LimitViolation {
            axis: 2,
            above: false,
            ..
        }))
    ));
}

#[test]
fn invalid_robot_sections_name_the_key() {
    let custom = RobotConfig {
        model: RobotModel::Custom,
        ..RobotConfig::default()
    };
    let e = Robot::new(&custom).unwrap_err().to_string();
    assert!(e.contains("robot.opw"), "{e}");
    let mut bad = RobotConfig {
        opw: RobotModel::Kr16_2.opw(),
        ..RobotConfig::default()
    };
    if let Some(p) = bad.opw.as_mut() {
        p.c2 = 0.0;
        p.sign_corrections[3] = 2;
    }
    let e = Robot::new(&bad).unwrap_err().to_string();
    assert!(e.contains("robot.opw.c2"), "{e}");
    let bad = RobotConfig {
        joint_limits: Some([[10.0, -10.0]; 6]),
        ..RobotConfig::default()
    };
    assert!(
        Robot::new(&bad)
            .unwrap_err()
            .to_string()
            .contains("robot.joint_limits[0]")
    );
    let mut bad = RobotConfig::default();
    bad.max_joint_rate[5] = 0.0;
    assert!(
        Robot::new(&bad)
            .unwrap_err()
            .to_string()
            .contains("max_joint_rate[5]")
    );
    // Offsets beyond ±360° would panic inside the crate: refused first.
    let mut bad = RobotConfig {
        opw: RobotModel::Kr16_2.opw(),
        ..RobotConfig::default()
    };
    if let Some(p) = bad.opw.as_mut() {
        p.offsets[1] = 400.0;
    }
    assert!(
        Robot::new(&bad)
            .unwrap_err()
            .to_string()
            .contains("offsets[1]")
    );
    assert_eq!(
        robot(RobotModel::Kr16_2).fk(&[f64::NAN; 6]),
        Err(KinError::NonFinite)
    );
    assert!(matches!(
        robot(RobotModel::Kr16_2).ik(&[5000.0, 0.0, 0.0, 0.0, 0.0, 0.0], &[0.0; 6]),
        Err(KinError::Unreachable(_))
    ));
}

#[test]
fn every_preset_reaches_its_default_start_pose_clear_of_limits_and_singularities() {
    for model in RobotModel::PRESETS {
        let r = robot(model);
        let pose = model.default_start_pose().unwrap();
        let axes = r.ik(&pose, &[0.0, -90.0, 90.0, 0.0, 45.0, 0.0]).unwrap();
        for (i, (a, [lo, hi])) in axes.iter().zip(r.joint_limits()).enumerate() {
            assert!(a - lo > 5.0 && hi - a > 5.0, "{model} A{}: {a}", i + 1);
        }
        let m = r.singularity_measures(&axes);
        assert!(
            m.wrist_deg > 30.0 && m.elbow_deg > 10.0 && m.shoulder_mm > 300.0,
            "{model}: {m:?}"
        );
    }
    assert_eq!(RobotModel::Custom.default_start_pose(), None);
}
