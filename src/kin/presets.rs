//! Built-in KUKA arms: their OPW parameters and software limits as published by
//! ROS-Industrial (`ros-industrial/kuka_experimental`), converted to mm and deg.
//!
//! | preset | OPW parameters | limits |
//! |---|---|---|
//! | `kr16_2` (KR 16-2, the KR C2 default) | `kuka_kr16_support/config/opw_parameters_kr16_2.yaml` | `kuka_kr16_support/urdf/kr16_2_macro.xacro` |
//! | `kr6_r700_sixx` (KR 6 R700 sixx, Agilus) | `kuka_kr6_support/config/opw_kinematics_kr6r700sixx.yaml` (also the crate's `Parameters::kuka_kr6_r700_sixx`) | `kuka_kr6_support/urdf/kr6r700sixx_macro.xacro` |
//! | `kr6_r900_2` (KR 6 R900-2, Agilus) | `kuka_kr6_support/config/opw_parameters_kr6r900_2.yaml` | `kuka_kr6_support/urdf/kr6r900_2_macro.xacro` |
//! | `kr210_r3100_2` (KR 210 R3100-2) | `kuka_kr210_support/config/opw_parameters_kr210_r3100-2.yaml` | `kuka_kr210_support/urdf/kr210_r3100-2_macro.xacro` |
//!
//! Every KUKA set shares the joint offsets `[0, −90°, 0, 0, 0, 0]` (OPW's zero has the
//! upper arm vertical, KUKA's A2 = −90°) and the sign corrections
//! `[−1, 1, 1, −1, 1, −1]` (A1, A4 and A6 turn left-handed about the OPW axes): the
//! angles are the controller's own (`AIPos`), as the ROS-Industrial drivers read them.

use serde::{Deserialize, Serialize};

/// OPW geometry (Brandstötter et al. 2014) in mm, joint offsets in deg, sign
/// corrections ±1: `q_opw = sign · A − offset`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OpwParams {
    /// Shoulder offset along x from the A1 axis, mm.
    pub a1: f64,
    /// Elbow offset (forearm axis from the A3 axis), mm.
    pub a2: f64,
    /// Lateral shoulder offset, mm.
    pub b: f64,
    /// Height of the A2 axis above the base, mm.
    pub c1: f64,
    /// Upper arm length (A2 → A3), mm.
    pub c2: f64,
    /// Forearm length (A3 → wrist centre), mm.
    pub c3: f64,
    /// Wrist centre → flange, mm.
    pub c4: f64,
    /// Joint offsets, deg.
    pub offsets: [f64; 6],
    /// Joint sign corrections, each −1 or 1.
    pub sign_corrections: [i8; 6],
}

/// The KUKA convention shared by every preset.
const KUKA_OFFSETS: [f64; 6] = [0.0, -90.0, 0.0, 0.0, 0.0, 0.0];
const KUKA_SIGNS: [i8; 6] = [-1, 1, 1, -1, 1, -1];

/// A built-in arm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum RobotModel {
    /// KUKA KR 16-2 (KR C2 generation).
    #[default]
    #[serde(rename = "kr16_2")]
    Kr16_2,
    /// KUKA KR 6 R700 sixx (Agilus).
    #[serde(rename = "kr6_r700_sixx")]
    Kr6R700Sixx,
    /// KUKA KR 6 R900-2 (Agilus).
    #[serde(rename = "kr6_r900_2")]
    Kr6R900_2,
    /// KUKA KR 210 R3100-2.
    #[serde(rename = "kr210_r3100_2")]
    Kr210R3100_2,
    /// Explicit `[robot.opw]` parameters and `robot.joint_limits`.
    #[serde(rename = "custom")]
    Custom,
}

impl RobotModel {
    /// Every preset (not `Custom`).
    pub const PRESETS: [RobotModel; 4] = [
        RobotModel::Kr16_2,
        RobotModel::Kr6R700Sixx,
        RobotModel::Kr6R900_2,
        RobotModel::Kr210R3100_2,
    ];

    /// The name in configs.
    pub fn name(self) -> &'static str {
        match self {
            RobotModel::Kr16_2 => "kr16_2",
            RobotModel::Kr6R700Sixx => "kr6_r700_sixx",
            RobotModel::Kr6R900_2 => "kr6_r900_2",
            RobotModel::Kr210R3100_2 => "kr210_r3100_2",
            RobotModel::Custom => "custom",
        }
    }

    /// The preset's OPW parameters (`None` for `Custom`).
    pub fn opw(self) -> Option<OpwParams> {
        let p = |a1, a2, c1, c2, c3, c4| OpwParams {
            a1,
            a2,
            b: 0.0,
            c1,
            c2,
            c3,
            c4,
            offsets: KUKA_OFFSETS,
            sign_corrections: KUKA_SIGNS,
        };
        match self {
            RobotModel::Kr16_2 => Some(p(260.0, 35.0, 675.0, 680.0, 670.0, 158.0)),
            RobotModel::Kr6R700Sixx => Some(p(25.0, -35.0, 400.0, 315.0, 365.0, 80.0)),
            RobotModel::Kr6R900_2 => Some(p(25.0, -25.0, 400.0, 455.0, 420.0, 90.0)),
            RobotModel::Kr210R3100_2 => Some(p(330.0, -115.0, 645.0, 1350.0, 1420.0, 240.0)),
            RobotModel::Custom => None,
        }
    }

    /// A start pose X Y Z A B C (mm, deg) of the flange (no tool) the preset reaches
    /// well inside its software limits and away from its singularities, tool pointing
    /// down: the mock controller's default when no start pose is given (`None` for
    /// `Custom`). The KR 16-2's is the paper's cell (X 500, Z 800).
    pub fn default_start_pose(self) -> Option<[f64; 6]> {
        let down = |x, z| Some([x, 0.0, z, 0.0, 0.0, 180.0]);
        match self {
            RobotModel::Kr16_2 | RobotModel::Kr6R900_2 => down(500.0, 800.0),
            RobotModel::Kr6R700Sixx => down(550.0, 450.0),
            RobotModel::Kr210R3100_2 => down(2000.0, 1100.0),
            RobotModel::Custom => None,
        }
    }

    /// The preset's software limits `[min, max]` per axis A1..A6, deg (`None` for `Custom`).
    pub fn joint_limits(self) -> Option<[[f64; 2]; 6]> {
        match self {
            RobotModel::Kr16_2 => Some([
                [-185.0, 185.0],
                [-155.0, 35.0],
                [-130.0, 154.0],
                [-350.0, 350.0],
                [-130.0, 130.0],
                [-350.0, 350.0],
            ]),
            RobotModel::Kr6R700Sixx | RobotModel::Kr6R900_2 => Some([
                [-170.0, 170.0],
                [-190.0, 45.0],
                [-120.0, 156.0],
                [-185.0, 185.0],
                [-120.0, 120.0],
                [-350.0, 350.0],
            ]),
            RobotModel::Kr210R3100_2 => Some([
                [-185.0, 185.0],
                [-140.0, -5.0],
                [-120.0, 168.0],
                [-350.0, 350.0],
                [-122.5, 122.5],
                [-350.0, 350.0],
            ]),
            RobotModel::Custom => None,
        }
    }
}

impl std::fmt::Display for RobotModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}
