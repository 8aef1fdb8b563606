//! `[robot]`: which arm the gateway and the mock controller compute with.
//!
//! ```toml
//! [robot]
//! model = "kr16_2"                 # or kr6_r700_sixx, kr6_r900_2, kr210_r3100_2, custom
//! tool = [0, 0, 250, 0, 0, 0]      # $TOOL: TCP in the flange frame, mm / deg
//! max_joint_rate = [30, 30, 30, 30, 30, 30]   # deg/s: bound of every AK reply step
//! model_tolerance = 5.0          # mm: FK(start axes) vs the controller's pose
//! [robot.singularity]
//! wrist = 2.0        # deg: |A5| (the wrist's bend) below this holds and stops
//! elbow = 2.0        # deg: the arm this close to stretched (or folded) holds and stops
//! shoulder = 20.0    # mm: the wrist centre this close to the A1 axis holds and stops
//! ```
//!
//! `model = "custom"` takes `[robot.opw]` (a1 a2 b c1 c2 c3 c4 in mm, `offsets` in deg,
//! `sign_corrections` ±1, as in a ROS-Industrial `opw_parameters_*.yaml` scaled to mm
//! and deg) and `joint_limits`; with a preset either may be given to replace the preset's.

use serde::{Deserialize, Serialize};

use super::presets::{OpwParams, RobotModel};

/// How close to a singular configuration a commanded pose may come.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SingularityConfig {
    /// Wrist: A4 and A6 aligned (A5 = 0° or ±180°); the smallest allowed bend, deg.
    pub wrist: f64,
    /// Elbow: upper arm and forearm aligned (stretched or folded); smallest angle, deg.
    pub elbow: f64,
    /// Shoulder: the wrist centre on the A1 axis; smallest distance, mm.
    pub shoulder: f64,
}

impl Default for SingularityConfig {
    fn default() -> Self {
        Self {
            wrist: 2.0,
            elbow: 2.0,
            shoulder: 20.0,
        }
    }
}

/// `[robot]` of a gateway config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    /// A built-in arm, or `custom` (then `opw` and `joint_limits` are required).
    pub model: RobotModel,
    /// OPW parameters replacing the preset's (mm, deg).
    pub opw: Option<OpwParams>,
    /// Software limits `[min, max]` per axis A1..A6 (deg), replacing the preset's.
    pub joint_limits: Option<[[f64; 2]; 6]>,
    /// `$TOOL`: the TCP in the flange frame, X Y Z (mm) A B C (deg). `RIst` is this
    /// TCP in the robot's base frame; it must match the controller's active tool for
    /// rotational corrections to turn about the right point.
    pub tool: [f64; 6],
    /// The largest change of each axis A1..A6 that AK replies may command per
    /// second, deg/s; every AK reply moves each axis by at most this times
    /// `DT_CAP_CYCLES` cycles.
    pub max_joint_rate: [f64; 6],
    /// How far (mm) the TCP the model computes from the start axes may be from
    /// the pose the controller reports (`RSol` / `RIst`) before the mapping
    /// refuses to move: a wrong `model`, `tool` or a `$BASE` other than the
    /// robot's root frame would send every axis correction the wrong way.
    pub model_tolerance: f64,
    /// Singularity proximity that holds the correction and stops RSI.
    pub singularity: SingularityConfig,
}

impl Default for RobotConfig {
    fn default() -> Self {
        Self {
            model: RobotModel::Kr16_2,
            opw: None,
            joint_limits: None,
            tool: [0.0; 6],
            max_joint_rate: [30.0; 6],
            model_tolerance: 5.0,
            singularity: SingularityConfig::default(),
        }
    }
}
