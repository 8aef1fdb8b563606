//! Robot kinematics of 6-axis KUKA arms (OPW: ortho-parallel base, spherical wrist):
//! forward and inverse kinematics and the Jacobian, in the controller's own terms —
//! axis angles A1..A6 in degrees as `AIPos` reports them (KUKA's sign convention, A2 =
//! −90° with the upper arm vertical), poses as `RIst` reports them (the TCP of `$TOOL`
//! in the base frame, X Y Z in mm, A B C in degrees, [`crate::kin::pose`]).
//!
//! The analytic solutions are the `rs-opw-kinematics` crate's; this module adds the
//! KUKA presets ([`RobotModel`], ROS-Industrial's published parameter sets), the tool,
//! the units, the geometric Jacobian from the crate's joint frames, an allocation-free
//! Newton refinement ([`Robot::ik_near`]) for the per-cycle AK mapping, software limits
//! and the three singularities of the OPW geometry (wrist, elbow, shoulder).
//!
//! Sans-IO: no clock, no socket; every function is pure.

mod config;
pub mod pose;
mod presets;
#[cfg(test)]
mod tests;

pub use config::{RobotConfig, SingularityConfig};
pub use presets::{OpwParams, RobotModel};

use nalgebra::{
    Isometry3, LU, Matrix6, Quaternion, Translation3, U6, UnitQuaternion, Vector3, Vector6,
};
use rs_opw_kinematics::glam::{DQuat, DVec3};
use rs_opw_kinematics::kinematic_traits::{Kinematics, Pose as OpwPose};
use rs_opw_kinematics::kinematics_impl::OPWKinematics;
use rs_opw_kinematics::parameters::opw_kinematics::Parameters;
use serde::Serialize;

use pose::{Pose, rotation_from_abc};

/// Axis angles A1..A6, deg.
pub type Axes = [f64; 6];

/// The axis names as the controller writes them.
pub const AXIS_NAMES: [&str; 6] = ["A1", "A2", "A3", "A4", "A5", "A6"];

/// Newton steps [`Robot::ik_near`] takes at most (it converges quadratically: two or
/// three suffice for one cycle's correction).
const NEWTON_STEPS: usize = 12;
/// Position tolerance of the inverse kinematics, mm.
pub const IK_POSITION_TOLERANCE: f64 = 1e-9;
/// Orientation tolerance of the inverse kinematics, rad.
pub const IK_ROTATION_TOLERANCE: f64 = 1e-12;

/// A pose coordinate in an error: 3 decimals, exponent notation when huge.
fn fixed(x: f64) -> String {
    crate::units::fixed(x, 3)
}

/// Why a robot model cannot be built, or a kinematic computation failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum KinError {
    /// A `[robot]` value is out of range.
    #[error("{key} = {value}: {why}")]
    Invalid {
        /// Dotted config key (`robot.opw.c2`).
        key: String,
        /// The value as written.
        value: String,
        /// What is allowed.
        why: &'static str,
    },
    /// An axis angle or pose value is not finite.
    #[error("axis angles or pose not finite")]
    NonFinite,
    /// No configuration of the arm reaches the pose.
    #[error("pose X {} Y {} Z {} A {} B {} C {} is out of reach", fixed(.0[0]), fixed(.0[1]), fixed(.0[2]), fixed(.0[3]), fixed(.0[4]), fixed(.0[5]))]
    Unreachable([f64; 6]),
    /// The Jacobian is singular where the refinement stands.
    #[error("the Jacobian is singular")]
    Singular,
    /// The refinement did not reach the tolerance.
    #[error("the inverse kinematics did not converge")]
    NoConvergence,
}

/// A singular configuration of the OPW geometry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Singularity {
    /// A4 and A6 aligned (A5 near 0° or ±180°).
    Wrist,
    /// Upper arm and forearm aligned (stretched or folded).
    Elbow,
    /// The wrist centre on the A1 axis.
    Shoulder,
}

/// How far a configuration is from each singularity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SingularityMeasures {
    /// Wrist bend: the angle between the A4 and A6 axes, 0..=90 deg.
    pub wrist_deg: f64,
    /// Elbow: angle between upper arm and the forearm's wrist line, 0..=90 deg.
    pub elbow_deg: f64,
    /// Distance of the wrist centre from the A1 axis in the arm plane, mm.
    pub shoulder_mm: f64,
}

/// An axis beyond its software limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LimitViolation {
    /// 0-based axis index (0 = A1).
    pub axis: usize,
    /// Beyond the upper limit (`+A3`) rather than the lower (`−A3`).
    pub above: bool,
    /// The commanded angle, deg.
    pub value: f64,
}

/// What a commanded configuration runs into ([`Robot::guard`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Violation {
    /// A software limit.
    Limit(LimitViolation),
    /// Too close to a singularity.
    Singular(Singularity),
}

/// A 6-axis arm: geometry, software limits, tool, and the guards' thresholds.
#[derive(Debug, Clone)]
pub struct Robot {
    model: RobotModel,
    params: OpwParams,
    opw: OPWKinematics,
    limits: [[f64; 2]; 6],
    tool: Isometry3<f64>,
    max_joint_rate: [f64; 6],
    model_tolerance: f64,
    singularity: SingularityConfig,
    /// What the guard needs of the geometry, computed once.
    bends: Bends,
}

/// The constants of [`Robot::singularity_measures`] and the guard's shortcut:
/// `psi3 = atan2(a2, c3)`, `k = hypot(a2, c3)` (the same bits as computed per
/// call), and per bend threshold (wrist, elbow) a sine above which the bend is
/// certainly not below it, so [`Robot::singularity`] needs no `asin` there.
#[derive(Debug, Clone, Copy)]
struct Bends {
    psi3: f64,
    k: f64,
    clear_above: [f64; 2],
}

impl Bends {
    fn new(p: &OpwParams, s: &SingularityConfig) -> Self {
        // bend(a) = asin(x).to_degrees() with x = |sin a| (≤ 1). asin is
        // increasing with slope ≥ 1 and asin(x) ≤ x·π/2, so x > sin(t)·(1 + ε)
        // puts asin(x) at least ε·2/π (relative) above t in exact arithmetic:
        // with ε = 1e-9, far beyond the few ulps of error of sin, asin and the
        // degree conversions. Thresholds are in [0, 90) (checked in `new`).
        let clear = |deg: f64| (deg.to_radians().sin() * (1.0 + 1e-9)).min(1.0);
        Self {
            psi3: p.a2.atan2(p.c3),
            k: p.a2.hypot(p.c3),
            clear_above: [clear(s.wrist), clear(s.elbow)],
        }
    }
}

/// The pose `[X, Y, Z, A, B, C]` (mm, deg) as a rigid transform.
pub(crate) fn iso_from_pose(p: &[f64; 6]) -> Isometry3<f64> {
    let r = rotation_from_abc(p[3], p[4], p[5]);
    Isometry3::from_parts(
        Translation3::new(p[0], p[1], p[2]),
        UnitQuaternion::from_rotation_matrix(&r),
    )
}

/// A rigid transform as `[X, Y, Z, A, B, C]` (mm, deg; A B C in the ranges of
/// [`crate::kin::pose::abc_from_rotation`]).
pub(crate) fn pose_from_iso(iso: &Isometry3<f64>) -> [f64; 6] {
    let t = iso.translation.vector;
    let p = Pose::from_rotation(t, &iso.rotation.to_rotation_matrix());
    [p.x, p.y, p.z, p.a, p.b, p.c]
}

fn iso_from_opw(p: &OpwPose) -> Isometry3<f64> {
    let (t, r) = (p.translation, p.rotation);
    Isometry3::from_parts(
        Translation3::new(t.x, t.y, t.z),
        UnitQuaternion::from_quaternion(Quaternion::new(r.w, r.x, r.y, r.z)),
    )
}

fn opw_from_iso(iso: &Isometry3<f64>) -> Result<OpwPose, KinError> {
    let t = iso.translation.vector;
    let q = iso.rotation.quaternion();
    OpwPose::try_from_parts(
        DVec3::new(t.x, t.y, t.z),
        DQuat::from_xyzw(q.i, q.j, q.k, q.w),
    )
    .map_err(|_| KinError::NonFinite)
}

fn invalid(key: &str, value: impl std::fmt::Display, why: &'static str) -> KinError {
    KinError::Invalid {
        key: key.to_string(),
        value: value.to_string(),
        why,
    }
}

fn finite_all(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl Robot {
    /// Builds the arm of `[robot]`, checking every value.
    pub fn new(cfg: &RobotConfig) -> Result<Self, KinError> {
        let params = match (cfg.opw, cfg.model.opw()) {
            (Some(p), _) | (None, Some(p)) => p,
            (None, None) => {
                return Err(invalid(
                    "robot.opw",
                    "(not set)",
                    "model = \"custom\" needs [robot.opw] (a1 a2 b c1 c2 c3 c4 in mm, offsets in deg, sign_corrections ±1)",
                ));
            }
        };
        let limits = match (cfg.joint_limits, cfg.model.joint_limits()) {
            (Some(l), _) | (None, Some(l)) => l,
            (None, None) => {
                return Err(invalid(
                    "robot.joint_limits",
                    "(not set)",
                    "model = \"custom\" needs joint_limits = [[min, max] × 6] in deg",
                ));
            }
        };
        check_opw(&params)?;
        for (i, [lo, hi]) in limits.iter().enumerate() {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(invalid(
                    &format!("robot.joint_limits[{i}]"),
                    format!("[{lo}, {hi}]"),
                    "must be finite with min < max",
                ));
            }
        }
        if !finite_all(&cfg.tool) {
            return Err(invalid(
                "robot.tool",
                format!("{:?}", cfg.tool),
                "must be six finite values X Y Z (mm) A B C (deg)",
            ));
        }
        for (i, r) in cfg.max_joint_rate.iter().enumerate() {
            if !(r.is_finite() && *r > 0.0) {
                return Err(invalid(
                    &format!("robot.max_joint_rate[{i}]"),
                    r,
                    "must be > 0 (deg/s)",
                ));
            }
        }
        if !(cfg.model_tolerance.is_finite() && cfg.model_tolerance > 0.0) {
            return Err(invalid(
                "robot.model_tolerance",
                cfg.model_tolerance,
                "must be > 0 (mm)",
            ));
        }
        let s = &cfg.singularity;
        for (key, v, hi) in [
            ("robot.singularity.wrist", s.wrist, 90.0),
            ("robot.singularity.elbow", s.elbow, 90.0),
            ("robot.singularity.shoulder", s.shoulder, f64::INFINITY),
        ] {
            if !(v.is_finite() && v >= 0.0 && v < hi) {
                return Err(invalid(
                    key,
                    v,
                    "must be ≥ 0 (0 = off); wrist and elbow < 90 deg",
                ));
            }
        }
        let opw = OPWKinematics::new(Parameters {
            a1: params.a1,
            a2: params.a2,
            b: params.b,
            c1: params.c1,
            c2: params.c2,
            c3: params.c3,
            c4: params.c4,
            offsets: params.offsets.map(f64::to_radians),
            sign_corrections: params.sign_corrections,
            dof: 6,
        });
        Ok(Self {
            model: cfg.model,
            params,
            opw,
            limits,
            tool: iso_from_pose(&cfg.tool),
            max_joint_rate: cfg.max_joint_rate,
            model_tolerance: cfg.model_tolerance,
            singularity: cfg.singularity,
            bends: Bends::new(&params, &cfg.singularity),
        })
    }

    /// A built-in arm with no tool and the default guards.
    pub fn preset(model: RobotModel) -> Result<Self, KinError> {
        Self::new(&RobotConfig {
            model,
            ..RobotConfig::default()
        })
    }

    /// Which arm.
    pub fn model(&self) -> RobotModel {
        self.model
    }

    /// Software limits `[min, max]` per axis, deg.
    pub fn joint_limits(&self) -> &[[f64; 2]; 6] {
        &self.limits
    }

    /// `robot.model_tolerance`, mm.
    pub fn model_tolerance(&self) -> f64 {
        self.model_tolerance
    }

    /// `robot.max_joint_rate`, deg/s per axis.
    pub fn max_joint_rate(&self) -> [f64; 6] {
        self.max_joint_rate
    }

    /// The tool (flange → TCP).
    pub fn tool(&self) -> &Isometry3<f64> {
        &self.tool
    }

    fn to_rad(axes: &Axes) -> Result<[f64; 6], KinError> {
        if finite_all(axes) {
            Ok(axes.map(f64::to_radians))
        } else {
            Err(KinError::NonFinite)
        }
    }

    fn flange_rad(&self, q: &[f64; 6]) -> Result<Isometry3<f64>, KinError> {
        let p = self.opw.try_forward(q).map_err(|_| KinError::NonFinite)?;
        Ok(iso_from_opw(&p))
    }

    /// The TCP in the base frame at axis angles `axes` (deg), as a transform (mm).
    pub(crate) fn fk_iso(&self, axes: &Axes) -> Result<Isometry3<f64>, KinError> {
        Ok(self.flange_rad(&Self::to_rad(axes)?)? * self.tool)
    }

    /// Forward kinematics: the pose `RIst` reports at `axes`, `[X, Y, Z, A, B, C]`.
    pub fn fk(&self, axes: &Axes) -> Result<[f64; 6], KinError> {
        Ok(pose_from_iso(&self.fk_iso(axes)?))
    }

    /// Inverse kinematics of `pose` (`[X, Y, Z, A, B, C]`, mm / deg) on the branch
    /// nearest `seed` (deg): the analytic solutions of the OPW crate, the one closest
    /// to the seed, refined to [`IK_POSITION_TOLERANCE`]. Allocates (the solution set).
    pub(crate) fn ik(&self, pose: &[f64; 6], seed: &Axes) -> Result<Axes, KinError> {
        if !finite_all(pose) {
            return Err(KinError::NonFinite);
        }
        let target = iso_from_pose(pose);
        let seed_rad = Self::to_rad(seed)?;
        let flange = opw_from_iso(&(target * self.tool.inverse()))?;
        let solutions = self.opw.inverse_continuing(&flange, &seed_rad);
        let best = solutions
            .first()
            .ok_or(KinError::Unreachable(*pose))?
            .map(f64::to_degrees);
        // The analytic solution is accurate to ~1e-12 of the arm's size; a Newton step
        // makes the round trip exact to the tolerance (and cannot change the branch).
        Ok(self.ik_near(&target, &best).unwrap_or(best))
    }

    /// Inverse kinematics by Newton's method from `seed` (deg): the configuration
    /// that continues the seed's, for targets a cycle's correction away. No
    /// allocation (the per-telegram AK mapping uses it).
    pub fn ik_near(&self, target: &Isometry3<f64>, seed: &Axes) -> Result<Axes, KinError> {
        let mut q = Self::to_rad(seed)?;
        for step in 0..=NEWTON_STEPS {
            // The Jacobian's columns only when a step is taken: the last turn
            // only checks the TCP (the same frames either way, so the same bits).
            let (frames, tcp) = self.frames_rad(&q)?;
            let Some(e) = pose_error(target, &tcp)? else {
                return Ok(q.map(f64::to_degrees));
            };
            if step == NEWTON_STEPS {
                break;
            }
            let j = self.jacobian_of(&frames, &tcp);
            let dq = j.lu().solve(&e).ok_or(KinError::Singular)?;
            if !dq.iter().all(|v| v.is_finite()) {
                return Err(KinError::Singular);
            }
            for (qi, d) in q.iter_mut().zip(dq.iter()) {
                *qi += d;
            }
        }
        Err(KinError::NoConvergence)
    }

    /// The geometric Jacobian at `q` (rad) and the TCP there: columns per axis
    /// (controller sign), rows `[v (mm/rad); ω (rad/rad)]` in the base frame.
    fn jacobian_rad(&self, q: &[f64; 6]) -> Result<(Matrix6<f64>, Isometry3<f64>), KinError> {
        let (frames, tcp) = self.frames_rad(q)?;
        Ok((self.jacobian_of(&frames, &tcp), tcp))
    }

    /// The TCP at `q` (rad), by the crate's closed-form forward kinematics.
    fn tcp_rad(&self, q: &[f64; 6]) -> Result<Isometry3<f64>, KinError> {
        Ok(self.flange_rad(q)? * self.tool)
    }

    /// The crate's six joint frames at `q` (rad) and the TCP there.
    fn frames_rad(&self, q: &[f64; 6]) -> Result<([OpwPose; 6], Isometry3<f64>), KinError> {
        if !finite_all(q) {
            return Err(KinError::NonFinite);
        }
        let frames = self.opw.forward_with_joint_poses(q);
        let flange = iso_from_opw(&frames[5]);
        let tcp = flange * self.tool;
        if !tcp.translation.vector.iter().all(|v| v.is_finite()) {
            return Err(KinError::NonFinite);
        }
        Ok((frames, tcp))
    }

    /// The geometric Jacobian from the joint frames and the TCP of [`Self::frames_rad`].
    fn jacobian_of(&self, frames: &[OpwPose; 6], tcp: &Isometry3<f64>) -> Matrix6<f64> {
        // Joint i turns about this axis of the crate's i-th joint frame (see
        // `forward_with_joint_poses`: Rz(q1), Ry(q2), Ry(q3), Rz(q4), Ry(q5), Rz(q6)).
        const LOCAL: [Vector3<f64>; 6] = [
            Vector3::new(0.0, 0.0, 1.0),
            Vector3::new(0.0, 1.0, 0.0),
            Vector3::new(0.0, 1.0, 0.0),
            Vector3::new(0.0, 0.0, 1.0),
            Vector3::new(0.0, 1.0, 0.0),
            Vector3::new(0.0, 0.0, 1.0),
        ];
        let p = tcp.translation.vector;
        let mut j = Matrix6::zeros();
        for (i, (frame, local)) in frames.iter().zip(LOCAL.iter()).enumerate() {
            let f = iso_from_opw(frame);
            let sign = f64::from(self.params.sign_corrections[i]);
            let w = (f.rotation * local) * sign;
            let v = w.cross(&(p - f.translation.vector));
            j.fixed_view_mut::<3, 1>(0, i).copy_from(&v);
            j.fixed_view_mut::<3, 1>(3, i).copy_from(&w);
        }
        j
    }

    /// The Jacobian at `axes` (deg): column i is the TCP's twist per degree of Ai,
    /// rows `[vx vy vz` (mm/deg) `ωx ωy ωz` (deg/deg)`]` in the base frame.
    pub fn jacobian(&self, axes: &Axes) -> Result<Matrix6<f64>, KinError> {
        let (mut j, _) = self.jacobian_rad(&Self::to_rad(axes)?)?;
        let per_deg = 1f64.to_radians();
        for c in 0..6 {
            for r in 0..3 {
                j[(r, c)] *= per_deg;
            }
        }
        Ok(j)
    }

    /// The first axis beyond its software limit, if any.
    pub(crate) fn check_limits(&self, axes: &Axes) -> Result<(), LimitViolation> {
        for (axis, (&value, [lo, hi])) in axes.iter().zip(self.limits.iter()).enumerate() {
            if value > *hi || value.is_nan() {
                return Err(LimitViolation {
                    axis,
                    above: true,
                    value,
                });
            }
            if value < *lo {
                return Err(LimitViolation {
                    axis,
                    above: false,
                    value,
                });
            }
        }
        Ok(())
    }

    /// `axes` (deg) in the frame of the singularity measures, rad.
    fn singular_frame(&self, axes: &Axes) -> [f64; 6] {
        let p = &self.params;
        std::array::from_fn(|i| {
            axes[i].to_radians() * f64::from(p.sign_corrections[i]) - p.offsets[i].to_radians()
        })
    }

    /// Distance of the wrist centre from the A1 axis at `q` (of [`Self::singular_frame`]), mm.
    fn shoulder_mm(&self, q: &[f64; 6]) -> f64 {
        let (p, b) = (&self.params, &self.bends);
        (p.c2 * q[1].sin() + b.k * (q[1] + q[2] + b.psi3).sin() + p.a1).abs()
    }

    /// How far `axes` is from each singularity.
    pub(crate) fn singularity_measures(&self, axes: &Axes) -> SingularityMeasures {
        let q = self.singular_frame(axes);
        SingularityMeasures {
            wrist_deg: bend(q[4]),
            elbow_deg: bend(q[2] + self.bends.psi3),
            shoulder_mm: self.shoulder_mm(&q),
        }
    }

    /// The singularity `axes` is too close to (per `robot.singularity`), if any:
    /// the verdict of [`Self::singularity_measures`] against the thresholds, with
    /// a bend's `asin` only when its sine is near or below the threshold's.
    pub fn singularity(&self, axes: &Axes) -> Option<Singularity> {
        let q = self.singular_frame(axes);
        let s = &self.singularity;
        let [wrist, elbow] = self.bends.clear_above;
        let below = |a: f64, clear: f64, threshold: f64| {
            a.sin().abs().min(1.0) <= clear && bend(a) < threshold
        };
        if below(q[4], wrist, s.wrist) {
            Some(Singularity::Wrist)
        } else if below(q[2] + self.bends.psi3, elbow, s.elbow) {
            Some(Singularity::Elbow)
        } else if self.shoulder_mm(&q) < s.shoulder {
            Some(Singularity::Shoulder)
        } else {
            None
        }
    }

    /// Limits, then singularities: what a controller would refuse to move to.
    pub fn guard(&self, axes: &Axes) -> Result<(), Violation> {
        self.check_limits(axes).map_err(Violation::Limit)?;
        match self.singularity(axes) {
            Some(s) => Err(Violation::Singular(s)),
            None => Ok(()),
        }
    }
}

/// The bend of a joint angle `a` (rad) from its singular position, 0..=90 deg.
fn bend(a: f64) -> f64 {
    a.sin().abs().min(1.0).asin().to_degrees()
}

/// What is left between `tcp` and `target`: `None` within the IK's tolerances,
/// else `[position (mm); rotation vector (rad)]`.
fn pose_error(
    target: &Isometry3<f64>,
    tcp: &Isometry3<f64>,
) -> Result<Option<Vector6<f64>>, KinError> {
    let e_p = target.translation.vector - tcp.translation.vector;
    let r = target.rotation * tcp.rotation.inverse();
    // Within for certain, without the angle's `atan2`: the angle is
    // 2·atan2(n, w) ≤ 2·n / w, and the margin covers the rounding of both ways
    // (a NaN fails the comparisons and takes the full path below).
    let (n, w) = (r.imag().norm(), r.scalar().abs());
    if e_p.norm() <= IK_POSITION_TOLERANCE && 2.0 * n * (1.0 + 1e-9) <= IK_ROTATION_TOLERANCE * w {
        return Ok(None);
    }
    let e_r = r.scaled_axis();
    if !(e_p.norm().is_finite() && e_r.norm().is_finite()) {
        return Err(KinError::NonFinite);
    }
    if e_p.norm() <= IK_POSITION_TOLERANCE && e_r.norm() <= IK_ROTATION_TOLERANCE {
        return Ok(None);
    }
    Ok(Some(Vector6::new(e_p.x, e_p.y, e_p.z, e_r.x, e_r.y, e_r.z)))
}

/// A configuration followed from one cycle to the next (the mock controller's
/// ASPos and AIPos): Newton's method as in [`Robot::ik_near`], started from the
/// last answer with the TCP there and the factorised Jacobian of the last step
/// kept. A target that did not move costs no kinematics at all; one that moved a
/// little costs one chord step with the kept Jacobian and one forward
/// kinematics to check it; when that step does not land within the tolerances,
/// Newton goes on with a fresh Jacobian at every step, as `ik_near` does. Every
/// answer meets `ik_near`'s tolerances ([`IK_POSITION_TOLERANCE`],
/// [`IK_ROTATION_TOLERANCE`]) and continues the followed branch. No allocation.
#[derive(Debug, Clone)]
pub struct Follower {
    /// The followed configuration, rad, and as it was answered, deg.
    q: [f64; 6],
    axes: Axes,
    /// The TCP at `q`.
    tcp: Isometry3<f64>,
    /// The factorised Jacobian of the last Newton step taken.
    lu: Option<LU<f64, U6, U6>>,
}

impl Follower {
    /// Follows `robot` from `axes` (deg).
    pub fn new(robot: &Robot, axes: &Axes) -> Result<Self, KinError> {
        let q = Robot::to_rad(axes)?;
        let (_, tcp) = robot.frames_rad(&q)?;
        Ok(Self {
            q,
            axes: *axes,
            tcp,
            lu: None,
        })
    }

    /// The followed configuration, deg.
    pub fn axes(&self) -> Axes {
        self.axes
    }

    /// The configuration of `target` that continues the followed one, which it
    /// becomes. On an error nothing changes.
    pub fn follow(&mut self, robot: &Robot, target: &Isometry3<f64>) -> Result<Axes, KinError> {
        let Some(mut e) = pose_error(target, &self.tcp)? else {
            return Ok(self.axes);
        };
        let mut q = self.q;
        let mut frames = None;
        let mut lu = self.lu;
        // One step more than `ik_near` allows: the chord step may not converge.
        for _ in 0..=NEWTON_STEPS {
            let factors = match (lu.take(), frames.take()) {
                // The first step from the kept Jacobian, if there is one.
                (Some(kept), None) => kept,
                (_, frames) => {
                    let (f, tcp) = match frames {
                        Some(f) => f,
                        None => robot.frames_rad(&q)?,
                    };
                    robot.jacobian_of(&f, &tcp).lu()
                }
            };
            let dq = factors.solve(&e).ok_or(KinError::Singular)?;
            if !dq.iter().all(|v| v.is_finite()) {
                return Err(KinError::Singular);
            }
            for (qi, d) in q.iter_mut().zip(dq.iter()) {
                *qi += d;
            }
            // The check needs the TCP only (the closed-form forward
            // kinematics); the joint frames only if another step is taken.
            let tcp = robot.tcp_rad(&q)?;
            match pose_error(target, &tcp)? {
                None => {
                    self.q = q;
                    self.axes = q.map(f64::to_degrees);
                    self.tcp = tcp;
                    self.lu = Some(factors);
                    return Ok(self.axes);
                }
                Some(left) => {
                    e = left;
                    frames = Some(robot.frames_rad(&q)?);
                }
            }
        }
        Err(KinError::NoConvergence)
    }
}

fn check_opw(p: &OpwParams) -> Result<(), KinError> {
    for (key, v) in [
        ("robot.opw.a1", p.a1),
        ("robot.opw.a2", p.a2),
        ("robot.opw.b", p.b),
        ("robot.opw.c1", p.c1),
        ("robot.opw.c4", p.c4),
    ] {
        if !v.is_finite() {
            return Err(invalid(key, v, "must be finite (mm)"));
        }
    }
    for (key, v) in [("robot.opw.c2", p.c2), ("robot.opw.c3", p.c3)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(invalid(key, v, "must be > 0 (mm)"));
        }
    }
    for (i, o) in p.offsets.iter().enumerate() {
        if !(o.is_finite() && (-360.0..=360.0).contains(o)) {
            return Err(invalid(
                &format!("robot.opw.offsets[{i}]"),
                o,
                "must be within ±360 (deg)",
            ));
        }
    }
    for (i, s) in p.sign_corrections.iter().enumerate() {
        if !matches!(s, -1 | 1) {
            return Err(invalid(
                &format!("robot.opw.sign_corrections[{i}]"),
                s,
                "must be -1 or 1",
            ));
        }
    }
    Ok(())
}
