//! `[control]` section of the gateway config: law choice, parameters, schedule, limits.
//!
//! Units (DESIGN.md): mm, deg, N, s, N/mm, N·s/mm, kg. Durations are humantime strings
//! (`"200ms"`); a zero duration switches an optional filter off (TOML has no null).
//! Every struct denies unknown keys so a typo is an error, not a silently ignored value.

use super::error::{ControlError, require};
use serde::{Deserialize, Serialize};

/// The longest time step a law integrates in one telegram, and the window of
/// the reply guard's bound, in cycles: no reply moves the correction by more
/// than `max_rate` over this many cycles (and a landing step, which may take
/// all of it, is never clipped).
pub const DT_CAP_CYCLES: u64 = 3;

/// Which law runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LawKind {
    /// Zero correction (no sensor needed).
    #[default]
    None,
    /// Implicit stiffness control (paper eq. 5, Figs. 4, 8, 9).
    Stiffness,
    /// Implicit damping control, position based (eq. 7, Fig. 11).
    Damping,
    /// Implicit impedance control (eq. 3, Fig. 14).
    Impedance,
    /// Explicit P control with positive feedback of the actual position (paper ref. \[6\]).
    ExplicitP,
    /// Explicit I (or PI) control (paper ref. \[6\]).
    ExplicitI,
}

impl LawKind {
    /// The law's name as written in configs (`law = "explicit_p"`), in logs, reports,
    /// file names and recordings: the one spelling (a unit test holds it equal to serde's).
    pub fn name(self) -> &'static str {
        match self {
            LawKind::None => "none",
            LawKind::Stiffness => "stiffness",
            LawKind::Damping => "damping",
            LawKind::Impedance => "impedance",
            LawKind::ExplicitP => "explicit_p",
            LawKind::ExplicitI => "explicit_i",
        }
    }
}

/// What a law's run-time setpoint (`control.setpoint_source`, `control.schedule`)
/// means: the one place that names it and its unit. The check-config listing, the
/// start-up line of `serve`, the XML comments and the KRL templates say the same.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SetpointMeaning {
    /// The paper's symbol: `Ẋ_d`, `X_d` or `F_d`.
    pub symbol: &'static str,
    /// Its unit: `mm/s`, `mm` or `N`.
    pub unit: &'static str,
    /// What it is, in words.
    pub quantity: &'static str,
    /// The key whose value bounds a setpoint from the telegram (`|value| ≤ it`).
    pub bound_key: &'static str,
    /// The key of the law's own constant setpoint (before the first schedule
    /// entry, without a run-time setpoint).
    pub config_key: &'static str,
}

impl LawKind {
    /// The law's run-time setpoint and its unit; `None` for `none` (no setpoint).
    pub fn setpoint(self) -> Option<SetpointMeaning> {
        match self {
            LawKind::None => None,
            LawKind::Damping => Some(SetpointMeaning {
                symbol: "Ẋ_d",
                unit: "mm/s",
                quantity: "velocity along n until the force d·Ẋ_d holds the robot (eq. 8)",
                bound_key: "control.limits.max_rate",
                config_key: "control.damping.velocity",
            }),
            LawKind::Stiffness => Some(SetpointMeaning {
                symbol: "X_d",
                unit: "mm",
                quantity: "position along n from the start pose",
                bound_key: "control.limits.max_correction",
                config_key: "control.stiffness.position",
            }),
            LawKind::Impedance => Some(SetpointMeaning {
                symbol: "X_d",
                unit: "mm",
                quantity: "position along n from the start pose",
                bound_key: "control.limits.max_correction",
                config_key: "control.impedance.position",
            }),
            LawKind::ExplicitP => Some(SetpointMeaning {
                symbol: "F_d",
                unit: "N",
                quantity: "pressing force along n",
                bound_key: "control.limits.max_force",
                config_key: "control.explicit_p.force",
            }),
            LawKind::ExplicitI => Some(SetpointMeaning {
                symbol: "F_d",
                unit: "N",
                quantity: "pressing force along n",
                bound_key: "control.limits.max_force",
                config_key: "control.explicit_i.force",
            }),
        }
    }
}

/// Whole control section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControlConfig {
    /// `control.law`.
    pub law: LawKind,
    /// `control.contact_direction`: unit vector n in the base frame (default pressing down).
    pub contact_direction: [f64; 3],
    /// `control.axes`: if set, per-axis mode (X Y Z A B C) instead of the contact direction.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub axes: Option<[bool; 6]>,
    /// `control.frame`: the task frame of per-axis mode — `base` (default) or
    /// `tool` (the selection, targets, the measured wrench and the correction
    /// in the current tool frame, its rotation from `RIst` every cycle).
    #[serde(skip_serializing_if = "TaskFrame::is_base")]
    pub frame: TaskFrame,
    /// `control.turn_about`: where the rotational axes' torque laws turn the
    /// tool — `tcp` (default: the orientation correction alone) or `contact`
    /// (the centre of pressure, from the measured wrench: the selected
    /// translational axes also move by what the turn would lift the contact
    /// point, so the face rolls onto the surface instead of lifting its edge).
    #[serde(skip_serializing_if = "TurnAbout::is_tcp")]
    pub turn_about: TurnAbout,
    /// `control.stiffness`.
    pub stiffness: StiffnessConfig,
    /// `control.damping`.
    pub damping: DampingConfig,
    /// `control.impedance`.
    pub impedance: ImpedanceConfig,
    /// `control.explicit_p`.
    pub explicit_p: ExplicitPConfig,
    /// `control.explicit_i`.
    pub explicit_i: ExplicitIConfig,
    /// `control.gain_switching`: contact detection thresholds.
    pub gain_switching: GainSwitchingConfig,
    /// `control.schedule`: setpoint over time, in the active law's setpoint unit.
    pub schedule: Vec<SchedulePoint>,
    /// `control.limits`.
    pub limits: LimitsConfig,
    /// `control.per_axis.<X|Y|Z|A|B|C>`: in per-axis mode (`control.axes`), that axis's
    /// own law parameters (any of the law sections); its setpoint is then that
    /// section's constant (`force`, `velocity`, `position`), while axes without an
    /// override follow the schedule / run-time setpoint.
    #[serde(skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub per_axis: std::collections::BTreeMap<String, AxisOverride>,
    /// `control.enable_source`: a telegram field (e.g. `Tech.C12`) the robot program
    /// writes to switch the law on (≥ 0.5) or off (< 0.5: the correction is held and
    /// nothing integrates). Unset: the law always runs.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub enable_source: Option<String>,
    /// `control.setpoint_source`: name of the telegram field the gateway reads the run-time
    /// setpoint from (opaque to the control core, which only sees the number).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub setpoint_source: Option<String>,
    /// `control.selection_source`: a telegram field (e.g. `Tech.C14`) the robot
    /// program writes to choose the force-controlled axes in per-axis mode: a
    /// bitmask, bit 0 = X (1), Y (2), Z (4), A (8), B (16), C (32), a subset of
    /// `control.axes`; unset: `control.axes` all the time.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub selection_source: Option<String>,
    /// `control.target_sources.<axis>`: telegram fields with per-axis targets
    /// (X Y Z: the law's setpoint unit, bounded as `control.setpoint_source`;
    /// A B C: τ_d in N·m, bounded by `control.limits.per_axis.<axis>.max_torque`).
    #[serde(skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub target_sources: std::collections::BTreeMap<String, String>,
    /// `control.reset_source`: a telegram field (e.g. `Tech.C13`) the robot program
    /// sets (≥ 0.5) to clear a latched safety stop within the session, once its
    /// condition is gone (operator acknowledgement). Unset: only a confirmed new
    /// RSI session clears a stop.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reset_source: Option<String>,
    /// `control.approach`: lead-compensated approach (contact detection, landing, re-arm).
    pub approach: ApproachConfig,
    /// `control.tracking`: surface tracking and rate feed-forward (pressing while
    /// the robot moves, `control::tracking`).
    pub tracking: super::tracking::TrackingConfig,
    /// `control.adaptive`: choose the contact gain from the identified cell
    /// (`control.adaptation`); `false` keeps the configured gains.
    pub adaptive: bool,
    /// `control.adaptation`: how the adaptive contact gain is designed and changed.
    pub adaptation: AdaptationConfig,
    /// `control.identification`: the online estimator of the cell and the
    /// commissioning move of `forcegate identify`.
    pub identification: IdentificationConfig,
}

impl Default for ControlConfig {
    fn default() -> Self {
        Self {
            law: LawKind::None,
            contact_direction: [0.0, 0.0, -1.0],
            axes: None,
            frame: TaskFrame::Base,
            turn_about: TurnAbout::Tcp,
            stiffness: StiffnessConfig::default(),
            damping: DampingConfig::default(),
            impedance: ImpedanceConfig::default(),
            explicit_p: ExplicitPConfig::default(),
            explicit_i: ExplicitIConfig::default(),
            gain_switching: GainSwitchingConfig::default(),
            schedule: Vec::new(),
            limits: LimitsConfig::default(),
            per_axis: std::collections::BTreeMap::new(),
            enable_source: None,
            selection_source: None,
            target_sources: std::collections::BTreeMap::new(),
            setpoint_source: None,
            reset_source: None,
            approach: ApproachConfig::default(),
            tracking: super::tracking::TrackingConfig::default(),
            adaptive: false,
            adaptation: AdaptationConfig::default(),
            identification: IdentificationConfig::default(),
        }
    }
}

/// What the command along n is reset to when contact is detected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LandingMode {
    /// Model-predicted landing: the robot's lag model (eq. 9) predicts where the
    /// commands already sent will take it; the command steps back so that the robot
    /// comes to rest where the law's target force holds.
    #[default]
    Planned,
    /// Lead cancellation to the robot's actual position (`RIst` at detection).
    Actual,
}

/// `[control.approach]`: lead-compensated approach for every force law.
///
/// Contact thresholds are `control.gain_switching.force_on` / `force_off`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ApproachConfig {
    /// `control.approach.enabled`: `false` is exactly the behaviour without it.
    pub enabled: bool,
    /// `control.approach.confirm_cycles`: consecutive cycles above `force_on` (or
    /// of a rising force above `force_off`, see `rate_on`) before contact counts (2..=50).
    pub confirm_cycles: u32,
    /// `control.approach.rate_on`, N/s: a force above `force_off` rising faster
    /// than this for `confirm_cycles` cycles is contact too (0 = off).
    pub rate_on: f64,
    /// `control.approach.release_cycles`: cycles below `force_off` before the
    /// approach re-arms (1..=100000); until then the contact gains stay.
    pub release_cycles: u32,
    /// `control.approach.landing`: `planned` (default) or `actual`.
    pub landing: LandingMode,
    /// `control.approach.max_step`, mm: the largest step of the command per reply
    /// while landing (default: what the reply guard allows, `max_rate` × 3 cycles).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_step: Option<f64>,
    /// `control.approach.hold_max`: the longest the landed command is held (and
    /// the longest a planned landing waits) before the contact law takes over.
    #[serde(with = "crate::units::duration::seconds")]
    pub hold_max: f64,
    /// `control.approach.settle_band`: the law takes over once the predicted force
    /// is within this fraction of its target (0 < band ≤ 1).
    pub settle_band: f64,
    /// `control.approach.expected_surface_mm`: where the surface is expected along
    /// n from the start pose, mm; enables approach-velocity shaping.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub expected_surface_mm: Option<f64>,
    /// `control.approach.slow_band_mm`: width of the slow-down band before it, mm.
    pub slow_band_mm: f64,
    /// `control.approach.slow_velocity`: approach speed inside the band, mm/s.
    pub slow_velocity: f64,
}

impl Default for ApproachConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            confirm_cycles: 2,
            rate_on: 150.0,
            release_cycles: 25,
            landing: LandingMode::Planned,
            max_step: None,
            hold_max: 3.0,
            settle_band: 0.05,
            expected_surface_mm: None,
            slow_band_mm: 2.0,
            slow_velocity: 2.0,
        }
    }
}

/// `[control.adaptation]`: the adaptive contact gain (`control.adaptive = true`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdaptationConfig {
    /// `control.adaptation.phase_margin`, degrees: the contact loop's phase margin
    /// at the cycle the gain is designed for (20..=80).
    pub phase_margin: f64,
    /// `control.adaptation.threshold`: relative change of an identified parameter
    /// that triggers a new design (0.01..=1).
    pub threshold: f64,
    /// `control.adaptation.time_constant`: the gain moves to a new design with
    /// this time constant (in log scale: bumpless and rate limited).
    #[serde(with = "crate::units::duration::seconds")]
    pub time_constant: f64,
    /// `control.adaptation.max_ratio`: the adapted gain stays within this factor
    /// of the configured contact gain (1..=1000).
    pub max_ratio: f64,
}

impl Default for AdaptationConfig {
    fn default() -> Self {
        Self {
            phase_margin: 45.0,
            threshold: 0.1,
            time_constant: 0.3,
            max_ratio: 10.0,
        }
    }
}

/// Shape of the commissioning move of `forcegate identify`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MoveShape {
    /// A step of `amplitude` along n and back (two steps).
    #[default]
    Steps,
    /// A chirp (sine sweep) of `amplitude` along n.
    Chirp,
}

/// `[control.identification]`: the online identification of the cell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IdentificationConfig {
    /// `control.identification.amplitude`, mm: commissioning move along n (−n is
    /// away from the surface: a negative amplitude moves away).
    pub amplitude: f64,
    /// `control.identification.duration`: length of the commissioning move.
    #[serde(with = "crate::units::duration::seconds")]
    pub duration: f64,
    /// `control.identification.shape`: `steps` or `chirp`.
    pub shape: MoveShape,
    /// `control.identification.max_dead_time`: the dead-time search covers
    /// 0 ..= this (at most 40 cycles).
    #[serde(with = "crate::units::duration::seconds")]
    pub max_dead_time: f64,
    /// `control.identification.window`: memory of the robot-lag estimator.
    #[serde(with = "crate::units::duration::seconds")]
    pub window: f64,
    /// `control.identification.stiffness_window`: memory of the c_E estimator.
    #[serde(with = "crate::units::duration::seconds")]
    pub stiffness_window: f64,
    /// `control.identification.position_resolution`, mm: the step of the positions
    /// the controller reports (`RIst` with the ETHERNET object's `Precision`
    /// decimals: 4 → 0.0001 mm). The estimators count its quantisation error
    /// (variance q²/12 per sample) in their uncertainty; 0: exact positions.
    pub position_resolution: f64,
}

impl Default for IdentificationConfig {
    fn default() -> Self {
        Self {
            amplitude: -2.0,
            duration: 2.0,
            shape: MoveShape::Steps,
            max_dead_time: 0.3,
            window: 10.0,
            stiffness_window: 2.0,
            position_resolution: 1e-4,
        }
    }
}

/// The task frame of per-axis mode (`control.frame`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TaskFrame {
    /// The robot's base frame (`RKorr`'s frame): axis X is base X, A turns about base Z.
    #[default]
    Base,
    /// The current tool frame (`RIst`'s A B C each cycle): axis Z is the tool's Z.
    Tool,
}

impl TaskFrame {
    /// The default (`base`): not written out.
    pub fn is_base(&self) -> bool {
        *self == TaskFrame::Base
    }
}

/// Where the torque laws turn the tool (`control.turn_about`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TurnAbout {
    /// About the TCP: only A B C change.
    #[default]
    Tcp,
    /// About the centre of pressure: the selected X Y Z follow the contact point.
    Contact,
}

impl TurnAbout {
    /// The default (`tcp`): not written out.
    pub fn is_tcp(&self) -> bool {
        *self == TurnAbout::Tcp
    }
}

/// `control.per_axis.<A|B|C>.torque`: the torque law of a rotational axis
/// ([`super::torque`]): `φ̇ = (τ_d − τ)/d`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TorqueConfig {
    /// `…torque.d`, N·m·s/deg: the rotational damping (1/d is deg/s per N·m).
    pub d: f64,
    /// `…torque.torque`, N·m: the torque target τ_d (0: align with the surface).
    pub torque: f64,
    /// `…torque.lead`: T_L, the law's lead (`φ = ∫u + T_L·u`); the robot's
    /// lag T_Rob cancels its pole (0: plain damping form).
    #[serde(with = "crate::units::duration::seconds")]
    pub lead: f64,
    /// `…torque.stiffness`, N·m/deg: the rotational stiffness the contact is
    /// expected to have (a flat face of radius r fully on a surface of c_E:
    /// `c_E·r²/4`), for the pre-flight (`forcegate analyze`) only; unset: the
    /// axis is not analysed (a warning says so).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stiffness: Option<f64>,
}

impl Default for TorqueConfig {
    fn default() -> Self {
        Self {
            d: 0.05,
            torque: 0.0,
            lead: 0.0,
            stiffness: None,
        }
    }
}

/// One axis's own parameters in per-axis mode: any law section present replaces
/// the common one for that axis.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AxisOverride {
    /// Stiffness parameters for this axis.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stiffness: Option<StiffnessConfig>,
    /// Damping parameters for this axis.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub damping: Option<DampingConfig>,
    /// Impedance parameters for this axis.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub impedance: Option<ImpedanceConfig>,
    /// Explicit P parameters for this axis.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub explicit_p: Option<ExplicitPConfig>,
    /// Explicit I parameters for this axis.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub explicit_i: Option<ExplicitIConfig>,
    /// The torque law of a rotational axis (A, B, C only; required there).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub torque: Option<TorqueConfig>,
}

/// Axis names of `control.axes` and `control.per_axis`.
pub const AXIS_NAMES: [&str; 6] = ["X", "Y", "Z", "A", "B", "C"];

impl ControlConfig {
    /// The force the law drives to at `setpoint`, where it defines one: damping
    /// `d·Ẋ_d` (eq. 8), explicit P / I `F_d`; none for stiffness and impedance (it
    /// depends on the surface) or a setpoint that gives no finite force.
    pub fn target_force(&self, setpoint: f64) -> Option<f64> {
        let f = match self.law {
            LawKind::Damping => self.damping.d * setpoint,
            LawKind::ExplicitP | LawKind::ExplicitI => setpoint,
            LawKind::None | LawKind::Stiffness | LawKind::Impedance => return None,
        };
        f.is_finite().then_some(f)
    }

    /// The configuration axis `k` runs with: the common one with that axis's
    /// overrides applied, and whether it has its own setpoint.
    pub(crate) fn for_axis(&self, k: usize) -> (ControlConfig, bool) {
        let mut c = self.clone();
        let Some(o) = AXIS_NAMES.get(k).and_then(|n| self.per_axis.get(*n)) else {
            return (c, false);
        };
        let mut own = false;
        if let Some(v) = &o.stiffness {
            c.stiffness = v.clone();
            own |= c.law == LawKind::Stiffness;
        }
        if let Some(v) = &o.damping {
            c.damping = v.clone();
            own |= c.law == LawKind::Damping;
        }
        if let Some(v) = &o.impedance {
            c.impedance = v.clone();
            own |= c.law == LawKind::Impedance;
        }
        if let Some(v) = &o.explicit_p {
            c.explicit_p = v.clone();
            own |= c.law == LawKind::ExplicitP;
        }
        if let Some(v) = &o.explicit_i {
            c.explicit_i = v.clone();
            own |= c.law == LawKind::ExplicitI;
        }
        (c, own)
    }
}

/// Stiffness control; setpoint is X_d (or the target X_t with a trajectory), mm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StiffnessConfig {
    /// `control.stiffness.c`, N/mm (paper: 128 for c_C = 50 N/mm on c_E = 82 N/mm, eq. 13).
    pub c: f64,
    /// `control.stiffness.position`: X_d (mm) when no schedule / external setpoint applies.
    pub position: f64,
    /// `control.stiffness.filter_f1`: G_F1 on X_d (Fig. 8); paper: 200 ms, the recommended one.
    #[serde(with = "crate::units::duration::optional_seconds")]
    pub filter_f1: Option<f64>,
    /// `control.stiffness.filter_f2`: G_F2 on the measured force (adds lag inside the loop).
    #[serde(with = "crate::units::duration::optional_seconds")]
    pub filter_f2: Option<f64>,
    /// `control.stiffness.filter_f3`: G_F3 on the command X_d − ΔX_d (inside the loop too).
    #[serde(with = "crate::units::duration::optional_seconds")]
    pub filter_f3: Option<f64>,
    /// `control.stiffness.trajectory`: Fig. 9 trajectory generator from X_t.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trajectory: Option<TrajectoryConfig>,
}

impl Default for StiffnessConfig {
    fn default() -> Self {
        Self {
            c: 128.0,
            position: 0.0,
            filter_f1: Some(0.2),
            filter_f2: None,
            filter_f3: None,
            trajectory: None,
        }
    }
}

/// Trapezoidal velocity profile limits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectoryConfig {
    /// `…trajectory.max_velocity`, mm/s.
    pub max_velocity: f64,
    /// `…trajectory.max_acceleration`, mm/s².
    pub max_acceleration: f64,
}

/// Damping control; setpoint is Ẋ_d, mm/s.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DampingConfig {
    /// `control.damping.d`, N·s/mm (paper: 5).
    pub d: f64,
    /// `control.damping.velocity`: Ẋ_d, mm/s (paper: 10 → 50 N by eq. 8).
    pub velocity: f64,
    /// `control.damping.d_free`: damping used out of contact (gain switching).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub d_free: Option<f64>,
    /// `control.damping.d_contact`: damping used in contact (gain switching).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub d_contact: Option<f64>,
}

impl Default for DampingConfig {
    fn default() -> Self {
        Self {
            d: 5.0,
            velocity: 10.0,
            d_free: None,
            d_contact: None,
        }
    }
}

/// Impedance control; setpoint is X_d, mm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImpedanceConfig {
    /// `control.impedance.m`, kg (converted to N·s²/mm = 1000 kg internally).
    pub m: f64,
    /// `control.impedance.d`, N·s/mm.
    pub d: f64,
    /// `control.impedance.c`, N/mm (0: mass–damper).
    pub c: f64,
    /// `control.impedance.position`: X_d (mm) when no schedule / external setpoint applies.
    pub position: f64,
}

impl Default for ImpedanceConfig {
    fn default() -> Self {
        Self {
            m: 10.0,
            d: 2.0,
            c: 128.0,
            position: 0.0,
        }
    }
}

/// Explicit P control; setpoint is F_d, N.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExplicitPConfig {
    /// `control.explicit_p.kp`, mm/N.
    pub kp: f64,
    /// `control.explicit_p.force`: F_d, N.
    pub force: f64,
    /// `control.explicit_p.kp_free`, mm/N (gain switching).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kp_free: Option<f64>,
    /// `control.explicit_p.kp_contact`, mm/N (gain switching).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kp_contact: Option<f64>,
}

impl Default for ExplicitPConfig {
    fn default() -> Self {
        Self {
            kp: 0.05,
            force: 50.0,
            kp_free: None,
            kp_contact: None,
        }
    }
}

/// Explicit I / PI control; setpoint is F_d, N.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExplicitIConfig {
    /// `control.explicit_i.ki`, mm/(N·s).
    pub ki: f64,
    /// `control.explicit_i.force`: F_d, N.
    pub force: f64,
    /// `control.explicit_i.ki_free`, mm/(N·s) (gain switching).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ki_free: Option<f64>,
    /// `control.explicit_i.ki_contact`, mm/(N·s) (gain switching).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ki_contact: Option<f64>,
    /// `control.explicit_i.kp`, mm/N: proportional part of a PI (0 = pure I).
    pub kp: f64,
    /// `control.explicit_i.integral_limit`, mm: clamp of the integrator state (anti-windup).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub integral_limit: Option<f64>,
}

impl Default for ExplicitIConfig {
    fn default() -> Self {
        Self {
            ki: 0.1,
            force: 50.0,
            ki_free: None,
            ki_contact: None,
            kp: 0.0,
            integral_limit: None,
        }
    }
}

/// Contact detection with hysteresis, used for `in_contact` and gain switching.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GainSwitchingConfig {
    /// `control.gain_switching.force_on`, N: enter contact above this.
    pub force_on: f64,
    /// `control.gain_switching.force_off`, N: leave contact below this (< force_on).
    pub force_off: f64,
    /// `control.gain_switching.blend`: time constant with which the P law's re-basing
    /// offset decays after a switch (only explicit P needs it).
    #[serde(with = "crate::units::duration::seconds")]
    pub blend: f64,
}

impl Default for GainSwitchingConfig {
    fn default() -> Self {
        Self {
            force_on: 5.0,
            force_off: 2.0,
            blend: 0.2,
        }
    }
}

/// One schedule entry: from `at` on the setpoint is `setpoint` (step), or, with
/// `ramp = true`, it ramps linearly from the previous entry and reaches `setpoint` at `at`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SchedulePoint {
    /// Time since RSI start (humantime, e.g. `"2s"`).
    #[serde(with = "crate::units::duration::seconds")]
    pub at: f64,
    /// Setpoint in the law's unit (X_d mm, Ẋ_d mm/s, or F_d N).
    pub setpoint: f64,
    /// Ramp into this value instead of stepping.
    #[serde(default)]
    pub ramp: bool,
}

/// Safety limits on the correction sent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LimitsConfig {
    /// `control.limits.max_correction`, mm: max |offset| per translational axis / along n.
    pub max_correction: f64,
    /// `control.limits.max_rate`, mm/s: max change of the offset per second.
    pub max_rate: f64,
    /// `control.limits.max_rotation`, deg (per-axis mode, axes A B C).
    pub max_rotation: f64,
    /// `control.limits.max_rotation_rate`, deg/s.
    pub max_rotation_rate: f64,
    /// `control.limits.max_force`, N: a pressing force above this stops RSI
    /// (RECEIVE `Stop` = 1, reason in `EStr`); 0 = off. Enforced by the cycle.
    pub max_force: f64,
    /// `control.limits.per_axis.<X..C>`: per-axis mode's own limits, in the
    /// task frame (`control.frame`). They tighten the scalar ones above, which
    /// stay in force (the reply guard bounds every reply by them).
    #[serde(skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub per_axis: std::collections::BTreeMap<String, AxisLimitsConfig>,
}

/// The keys of `control.limits.per_axis.<axis>`: `max_force`, `max_torque`,
/// `max_correction`, `max_rate` of each axis (errors name them as written).
const AXIS_LIMIT_KEYS: [[&str; 4]; 6] = [
    [
        "control.limits.per_axis.X.max_force",
        "control.limits.per_axis.X.max_torque",
        "control.limits.per_axis.X.max_correction",
        "control.limits.per_axis.X.max_rate",
    ],
    [
        "control.limits.per_axis.Y.max_force",
        "control.limits.per_axis.Y.max_torque",
        "control.limits.per_axis.Y.max_correction",
        "control.limits.per_axis.Y.max_rate",
    ],
    [
        "control.limits.per_axis.Z.max_force",
        "control.limits.per_axis.Z.max_torque",
        "control.limits.per_axis.Z.max_correction",
        "control.limits.per_axis.Z.max_rate",
    ],
    [
        "control.limits.per_axis.A.max_force",
        "control.limits.per_axis.A.max_torque",
        "control.limits.per_axis.A.max_correction",
        "control.limits.per_axis.A.max_rate",
    ],
    [
        "control.limits.per_axis.B.max_force",
        "control.limits.per_axis.B.max_torque",
        "control.limits.per_axis.B.max_correction",
        "control.limits.per_axis.B.max_rate",
    ],
    [
        "control.limits.per_axis.C.max_force",
        "control.limits.per_axis.C.max_torque",
        "control.limits.per_axis.C.max_correction",
        "control.limits.per_axis.C.max_rate",
    ],
];

/// `control.limits.per_axis.<axis>`: one axis's limits (unset: the scalar one).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AxisLimitsConfig {
    /// `…max_force`, N (X Y Z): the magnitude of the force along the axis
    /// above which the cycle stops RSI, naming the axis.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_force: Option<f64>,
    /// `…max_torque`, N·m (A B C): the same for the torque about the axis.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_torque: Option<f64>,
    /// `…max_correction`, mm (X Y Z) or deg (A B C): the axis's largest
    /// correction (≤ `max_correction` / `max_rotation`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_correction: Option<f64>,
    /// `…max_rate`, mm/s or deg/s: the axis's correction speed (≤ `max_rate`
    /// / `max_rotation_rate`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_rate: Option<f64>,
}

impl LimitsConfig {
    /// Axis `k`'s (0 = X … 5 = C) limits on the correction: (largest
    /// magnitude, largest rate) — its own where set, else the scalar ones.
    pub fn axis_correction(&self, k: usize) -> (f64, f64) {
        let own = AXIS_NAMES.get(k).and_then(|n| self.per_axis.get(*n));
        let (abs, rate) = if k < 3 {
            (self.max_correction, self.max_rate)
        } else {
            (self.max_rotation, self.max_rotation_rate)
        };
        (
            own.and_then(|o| o.max_correction).unwrap_or(abs),
            own.and_then(|o| o.max_rate).unwrap_or(rate),
        )
    }

    /// Axis `k`'s force (X Y Z, N) or torque (A B C, N·m) limit, if set.
    pub fn axis_load(&self, k: usize) -> Option<f64> {
        let own = AXIS_NAMES.get(k).and_then(|n| self.per_axis.get(*n))?;
        if k < 3 { own.max_force } else { own.max_torque }
    }
}

impl Default for LimitsConfig {
    fn default() -> Self {
        Self {
            max_correction: 50.0,
            max_rate: 100.0,
            max_rotation: 5.0,
            max_rotation_rate: 10.0,
            max_force: 0.0,
            per_axis: std::collections::BTreeMap::new(),
        }
    }
}

/// The problems found so far (every check runs; none stops the others).
#[derive(Default)]
struct Problems(Vec<ControlError>);

impl Problems {
    fn add(&mut self, r: Result<(), ControlError>) {
        if let Err(e) = r {
            self.0.push(e);
        }
    }

    fn push(&mut self, e: ControlError) {
        self.0.push(e);
    }
}

/// The largest `control.limits.per_axis.<X|Y|Z>.max_force`, N (as the scalar
/// `control.limits.max_force`).
const MAX_AXIS_FORCE: f64 = 50_000.0;
/// The largest `control.limits.per_axis.<A|B|C>.max_torque` and torque
/// target τ_d, N·m.
const MAX_AXIS_TORQUE: f64 = 10_000.0;

fn positive(key: &'static str, v: f64) -> Result<(), ControlError> {
    require(key, v, v > 0.0, "must be > 0")
}
fn non_negative(key: &'static str, v: f64) -> Result<(), ControlError> {
    require(key, v, v >= 0.0, "must be ≥ 0")
}
fn opt_positive(key: &'static str, v: Option<f64>) -> Result<(), ControlError> {
    v.map_or(Ok(()), |x| positive(key, x))
}

impl ControlConfig {
    /// Checks every value; only the active law's section is checked strictly, so a file may
    /// carry parameters of other laws. Errors name the key, e.g.
    /// `control.damping.d = -1: must be > 0`. The first of [`problems`](Self::problems).
    pub fn validate(&self) -> Result<(), ControlError> {
        match self.problems().into_iter().next() {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    /// Every problem of the section at once, in the order of the keys (check-config
    /// and serve print them all, not one per run).
    pub fn problems(&self) -> Vec<ControlError> {
        let mut out = Problems::default();
        let n = self.contact_direction;
        if let Some(bad) = n.iter().find(|v| !v.is_finite()) {
            out.add(require(
                "control.contact_direction",
                *bad,
                false,
                "components must be finite",
            ));
        } else {
            let norm = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            out.add(require(
                "control.contact_direction",
                norm,
                (norm - 1.0).abs() < 1e-3,
                "must be a unit vector (this is its length)",
            ));
        }
        if let Some(axes) = self.axes
            && !axes.iter().any(|a| *a)
        {
            out.push(ControlError::Structure {
                key: "control.axes",
                why: "select at least one axis",
            });
        }
        if !self.per_axis.is_empty() {
            if self.axes.is_none() {
                out.push(ControlError::Structure {
                    key: "control.per_axis",
                    why: "per-axis parameters need per-axis mode (set control.axes)",
                });
            } else if self
                .per_axis
                .keys()
                .any(|k| !AXIS_NAMES.contains(&k.as_str()))
            {
                out.push(ControlError::Structure {
                    key: "control.per_axis",
                    why: "axis names are X, Y, Z, A, B, C",
                });
            } else {
                for (k, axis) in AXIS_NAMES.iter().enumerate() {
                    if self.per_axis.contains_key(*axis) {
                        let (mut c, _) = self.for_axis(k);
                        c.per_axis.clear();
                        // The selection and frame are checked once, above.
                        c.axes = None;
                        c.frame = TaskFrame::Base;
                        c.turn_about = TurnAbout::Tcp;
                        c.limits.per_axis.clear();
                        c.selection_source = None;
                        c.target_sources.clear();
                        for e in c.problems() {
                            out.push(ControlError::PerAxis {
                                axis,
                                error: Box::new(e),
                            });
                        }
                    }
                }
            }
        }
        self.task_frame_problems(&mut out);
        match self.law {
            LawKind::None => {}
            LawKind::Stiffness => {
                let s = &self.stiffness;
                out.add(positive("control.stiffness.c", s.c));
                out.add(require(
                    "control.stiffness.position",
                    s.position,
                    true,
                    "must be finite",
                ));
                out.add(opt_positive("control.stiffness.filter_f1", s.filter_f1));
                out.add(opt_positive("control.stiffness.filter_f2", s.filter_f2));
                out.add(opt_positive("control.stiffness.filter_f3", s.filter_f3));
                if let Some(t) = s.trajectory {
                    out.add(positive(
                        "control.stiffness.trajectory.max_velocity",
                        t.max_velocity,
                    ));
                    out.add(positive(
                        "control.stiffness.trajectory.max_acceleration",
                        t.max_acceleration,
                    ));
                }
            }
            LawKind::Damping => {
                let d = &self.damping;
                out.add(positive("control.damping.d", d.d));
                out.add(require(
                    "control.damping.velocity",
                    d.velocity,
                    true,
                    "must be finite",
                ));
                out.add(opt_positive("control.damping.d_free", d.d_free));
                out.add(opt_positive("control.damping.d_contact", d.d_contact));
            }
            LawKind::Impedance => {
                let i = &self.impedance;
                out.add(non_negative("control.impedance.m", i.m));
                out.add(non_negative("control.impedance.d", i.d));
                out.add(non_negative("control.impedance.c", i.c));
                out.add(require(
                    "control.impedance.position",
                    i.position,
                    true,
                    "must be finite",
                ));
                if i.m == 0.0 && i.d == 0.0 {
                    out.add(positive("control.impedance.c", i.c));
                }
                if i.m > 0.0 && i.d == 0.0 && i.c == 0.0 {
                    out.push(ControlError::Structure {
                        key: "control.impedance",
                        why: "m > 0 with d = 0 and c = 0 is a free double integrator: set d or c",
                    });
                }
            }
            LawKind::ExplicitP => {
                let p = &self.explicit_p;
                out.add(positive("control.explicit_p.kp", p.kp));
                out.add(require(
                    "control.explicit_p.force",
                    p.force,
                    true,
                    "must be finite",
                ));
                out.add(opt_positive("control.explicit_p.kp_free", p.kp_free));
                out.add(opt_positive("control.explicit_p.kp_contact", p.kp_contact));
            }
            LawKind::ExplicitI => {
                let i = &self.explicit_i;
                out.add(positive("control.explicit_i.ki", i.ki));
                out.add(require(
                    "control.explicit_i.force",
                    i.force,
                    true,
                    "must be finite",
                ));
                out.add(opt_positive("control.explicit_i.ki_free", i.ki_free));
                out.add(opt_positive("control.explicit_i.ki_contact", i.ki_contact));
                out.add(non_negative("control.explicit_i.kp", i.kp));
                out.add(opt_positive(
                    "control.explicit_i.integral_limit",
                    i.integral_limit,
                ));
            }
        }
        let g = &self.gain_switching;
        out.add(non_negative(
            "control.gain_switching.force_off",
            g.force_off,
        ));
        out.add(require(
            "control.gain_switching.force_on",
            g.force_on,
            g.force_on > g.force_off,
            "must be > control.gain_switching.force_off",
        ));
        out.add(positive("control.gain_switching.blend", g.blend));
        let mut prev = 0.0;
        for (index, p) in self.schedule.iter().enumerate() {
            if !(p.at.is_finite() && p.at >= prev) {
                out.push(ControlError::Schedule {
                    index,
                    field: "at",
                    value: p.at,
                    why: "must be ≥ the previous entry's time",
                });
            }
            if !p.setpoint.is_finite() {
                out.push(ControlError::Schedule {
                    index,
                    field: "setpoint",
                    value: p.setpoint,
                    why: "must be finite",
                });
            }
            if p.at.is_finite() && p.at >= prev {
                prev = p.at;
            }
        }
        let l = &self.limits;
        out.add(positive("control.limits.max_correction", l.max_correction));
        out.add(positive("control.limits.max_rate", l.max_rate));
        out.add(positive("control.limits.max_rotation", l.max_rotation));
        out.add(positive(
            "control.limits.max_rotation_rate",
            l.max_rotation_rate,
        ));
        out.add(require(
            "control.limits.max_force",
            l.max_force,
            l.max_force >= 0.0,
            "must be ≥ 0 (0 = off)",
        ));
        self.axis_limit_problems(&mut out);
        self.approach_problems(&mut out);
        self.tracking_problems(&mut out);
        self.adaptation_problems(&mut out);
        out.0
    }

    /// `control.limits.per_axis`: in per-axis mode, known axes, each value > 0
    /// and no looser than the scalar limit it tightens.
    fn axis_limit_problems(&self, out: &mut Problems) {
        let l = &self.limits;
        if l.per_axis.is_empty() {
            return;
        }
        if self.axes.is_none() {
            out.push(ControlError::Structure {
                key: "control.limits.per_axis",
                why: "per-axis limits need per-axis mode (set control.axes)",
            });
            return;
        }
        if l.per_axis.keys().any(|k| !AXIS_NAMES.contains(&k.as_str())) {
            out.push(ControlError::Structure {
                key: "control.limits.per_axis",
                why: "axis names are X, Y, Z, A, B, C",
            });
        }
        for (k, axis) in AXIS_NAMES.iter().enumerate() {
            let Some(o) = l.per_axis.get(*axis) else {
                continue;
            };
            let [k_force, k_torque, k_abs, k_rate] = AXIS_LIMIT_KEYS[k];
            let (load_key, wrong) = if k < 3 {
                (k_force, o.max_torque.map(|_| k_torque))
            } else {
                (k_torque, o.max_force.map(|_| k_force))
            };
            if let Some(key) = wrong {
                out.push(ControlError::Structure {
                    key,
                    why: "max_force is for X, Y, Z (N); max_torque for A, B, C (N·m)",
                });
            }
            let load = if k < 3 { o.max_force } else { o.max_torque };
            if let Some(v) = load {
                // Bounded: a torque target from the telegram is bounded by
                // max_torque (a finite 1e308 let τ_d/d overflow to inf).
                let (hi, why) = if k < 3 {
                    (
                        MAX_AXIS_FORCE,
                        "must be > 0 and ≤ 50000 N: a larger limit is no limit for a robot",
                    )
                } else {
                    (
                        MAX_AXIS_TORQUE,
                        "must be > 0 and ≤ 10000 N·m: a larger limit is no limit for a robot",
                    )
                };
                out.add(require(load_key, v, v > 0.0 && v <= hi, why));
            }
            let (abs, rate, why_abs, why_rate) = if k < 3 {
                (
                    l.max_correction,
                    l.max_rate,
                    "must be > 0 and ≤ control.limits.max_correction (mm)",
                    "must be > 0 and ≤ control.limits.max_rate (mm/s)",
                )
            } else {
                (
                    l.max_rotation,
                    l.max_rotation_rate,
                    "must be > 0 and ≤ control.limits.max_rotation (deg)",
                    "must be > 0 and ≤ control.limits.max_rotation_rate (deg/s)",
                )
            };
            let within = |v: f64, bound: f64| v > 0.0 && (bound.is_nan() || v <= bound);
            if let Some(v) = o.max_correction {
                out.add(require(k_abs, v, within(v, abs), why_abs));
            }
            if let Some(v) = o.max_rate {
                out.add(require(k_rate, v, within(v, rate), why_rate));
            }
        }
    }

    /// `control.frame` and the torque laws of the rotational axes.
    fn task_frame_problems(&self, out: &mut Problems) {
        if self.frame == TaskFrame::Tool && self.axes.is_none() {
            out.push(ControlError::Structure {
                key: "control.frame",
                why: "the tool frame is a per-axis mode (set control.axes)",
            });
        }
        if self.turn_about == TurnAbout::Contact
            && !self.axes.is_some_and(|s| s[3..].iter().any(|a| *a))
        {
            out.push(ControlError::Structure {
                key: "control.turn_about",
                why: "turning about the contact needs a rotational axis (A, B or C) in control.axes",
            });
        }
        if self.axes.is_none() && self.selection_source.is_some() {
            out.push(ControlError::Structure {
                key: "control.selection_source",
                why: "a run-time selection is per-axis mode's (set control.axes: the axes it may select)",
            });
        }
        if !self.target_sources.is_empty() {
            let sel = self.axes.unwrap_or([false; 6]);
            for name in self.target_sources.keys() {
                match AXIS_NAMES.iter().position(|a| a == name) {
                    None => out.push(ControlError::Structure {
                        key: "control.target_sources",
                        why: "axis names are X, Y, Z, A, B, C",
                    }),
                    Some(k) if !sel[k] => out.push(ControlError::Structure {
                        key: "control.target_sources",
                        why: "a target source needs its axis in control.axes",
                    }),
                    Some(k) if k >= 3 && self.limits.axis_load(k).is_none() => {
                        out.push(ControlError::Structure {
                            key: "control.target_sources",
                            why: "a torque target from the telegram is bounded by control.limits.per_axis.<A|B|C>.max_torque: set it",
                        })
                    }
                    Some(_) => {}
                }
            }
        }
        let Some(sel) = self.axes else {
            return;
        };
        for (k, axis) in AXIS_NAMES.iter().enumerate() {
            let torque = self.per_axis.get(*axis).and_then(|o| o.torque.as_ref());
            match (k < 3, torque) {
                (true, Some(_)) => out.push(ControlError::PerAxis {
                    axis,
                    error: Box::new(ControlError::Structure {
                        key: "control.torque",
                        why: "a torque law is for a rotational axis (A, B, C); X, Y, Z run control.law",
                    }),
                }),
                (false, None) if sel[k] && self.law != LawKind::None => {
                    out.push(ControlError::PerAxis {
                        axis,
                        error: Box::new(ControlError::Structure {
                            key: "control.torque",
                            why: "a selected rotational axis runs the torque law: set its d (N·m·s/deg) and torque (N·m)",
                        }),
                    })
                }
                (false, Some(t)) => {
                    for e in [
                        require(
                            "control.torque.d",
                            t.d,
                            t.d > 0.0 && t.d <= 1e6,
                            "must be > 0 and ≤ 1e6 N·m·s/deg",
                        ),
                        require(
                            "control.torque.torque",
                            t.torque,
                            t.torque.abs() <= MAX_AXIS_TORQUE,
                            "must be within ±10000 N·m",
                        ),
                        t.stiffness.map_or(Ok(()), |k| {
                            require(
                                "control.torque.stiffness",
                                k,
                                k > 0.0 && k <= 1e6,
                                "must be > 0 and ≤ 1e6 N·m/deg",
                            )
                        }),
                        require(
                            "control.torque.lead",
                            t.lead,
                            (0.0..=5.0).contains(&t.lead),
                            "must be 0s..=5s",
                        ),
                    ]
                    .into_iter()
                    .filter_map(Result::err)
                    {
                        out.push(ControlError::PerAxis {
                            axis,
                            error: Box::new(e),
                        });
                    }
                }
                _ => {}
            }
        }
    }

    fn approach_problems(&self, out: &mut Problems) {
        let a = &self.approach;
        let cycles = |key, v: u32, lo: u32, hi: u32, why| {
            require(key, f64::from(v), (lo..=hi).contains(&v), why)
        };
        out.add(cycles(
            "control.approach.confirm_cycles",
            a.confirm_cycles,
            2,
            50,
            "must be 2..=50",
        ));
        out.add(cycles(
            "control.approach.release_cycles",
            a.release_cycles,
            1,
            100_000,
            "must be 1..=100000",
        ));
        out.add(non_negative("control.approach.rate_on", a.rate_on));
        out.add(opt_positive("control.approach.max_step", a.max_step));
        out.add(require(
            "control.approach.hold_max",
            a.hold_max,
            a.hold_max > 0.0 && a.hold_max <= 60.0,
            "must be > 0 and ≤ 60 s",
        ));
        out.add(require(
            "control.approach.settle_band",
            a.settle_band,
            a.settle_band > 0.0 && a.settle_band <= 1.0,
            "must be in (0, 1]",
        ));
        if let Some(x) = a.expected_surface_mm {
            out.add(require(
                "control.approach.expected_surface_mm",
                x,
                true,
                "must be finite",
            ));
        }
        out.add(non_negative(
            "control.approach.slow_band_mm",
            a.slow_band_mm,
        ));
        out.add(positive("control.approach.slow_velocity", a.slow_velocity));
    }

    fn tracking_problems(&self, out: &mut Problems) {
        let t = &self.tracking;
        out.add(require(
            "control.tracking.time_constant",
            t.time_constant,
            (0.01..=5.0).contains(&t.time_constant),
            "must be 10ms..=5s",
        ));
        out.add(require(
            "control.tracking.max_rate",
            t.max_rate,
            t.max_rate > 0.0
                && (!t.enabled
                    || self.limits.max_rate.is_nan()
                    || self.limits.max_rate <= 0.0
                    || t.max_rate <= self.limits.max_rate),
            "must be > 0 and ≤ control.limits.max_rate (mm/s)",
        ));
        out.add(require(
            "control.tracking.length",
            t.length,
            (0.5..=1000.0).contains(&t.length),
            "must be 0.5..=1000 mm",
        ));
        out.add(require(
            "control.tracking.hold",
            t.hold,
            (0.0..=10.0).contains(&t.hold),
            "must be 0s..=10s",
        ));
        if t.enabled && self.axes.is_some() {
            out.push(ControlError::Structure {
                key: "control.tracking.enabled",
                why: "surface tracking works along the contact direction (remove control.axes)",
            });
        }
        if t.enabled && self.law == LawKind::Impedance {
            out.push(ControlError::Structure {
                key: "control.tracking.enabled",
                why: "surface tracking feeds a force law (stiffness, damping, explicit_p, explicit_i); impedance has no force target",
            });
        }
    }

    fn adaptation_problems(&self, out: &mut Problems) {
        let a = &self.adaptation;
        out.add(require(
            "control.adaptation.phase_margin",
            a.phase_margin,
            (20.0..=80.0).contains(&a.phase_margin),
            "must be 20..=80 degrees",
        ));
        out.add(require(
            "control.adaptation.threshold",
            a.threshold,
            (0.01..=1.0).contains(&a.threshold),
            "must be 0.01..=1",
        ));
        out.add(require(
            "control.adaptation.time_constant",
            a.time_constant,
            a.time_constant > 0.0 && a.time_constant <= 60.0,
            "must be > 0 and ≤ 60 s",
        ));
        out.add(require(
            "control.adaptation.max_ratio",
            a.max_ratio,
            (1.0..=1000.0).contains(&a.max_ratio),
            "must be 1..=1000",
        ));
        let i = &self.identification;
        out.add(require(
            "control.identification.amplitude",
            i.amplitude,
            i.amplitude != 0.0 && i.amplitude.abs() <= 50.0,
            "must be non-zero and within ±50 mm (and within ±control.limits.max_correction to be used)",
        ));
        out.add(require(
            "control.identification.duration",
            i.duration,
            i.duration >= 0.5 && i.duration <= 600.0,
            "must be 0.5 s ..= 10 min",
        ));
        out.add(require(
            "control.identification.max_dead_time",
            i.max_dead_time,
            i.max_dead_time > 0.0 && i.max_dead_time <= 1.0,
            "must be > 0 and ≤ 1 s (and at most 40 cycles)",
        ));
        out.add(require(
            "control.identification.window",
            i.window,
            i.window >= 0.1 && i.window <= 3600.0,
            "must be 0.1 s ..= 1 h",
        ));
        out.add(require(
            "control.identification.stiffness_window",
            i.stiffness_window,
            i.stiffness_window >= 0.05 && i.stiffness_window <= 3600.0,
            "must be 50 ms ..= 1 h",
        ));
        out.add(require(
            "control.identification.position_resolution",
            i.position_resolution,
            (0.0..=0.1).contains(&i.position_resolution),
            "must be 0 ..= 0.1 mm (the step of RIst: 0.0001 for 4 decimals)",
        ));
        if self.adaptive
            && !matches!(
                self.law,
                LawKind::Damping | LawKind::ExplicitI | LawKind::Stiffness
            )
        {
            out.push(ControlError::Structure {
                key: "control.adaptive",
                why: "adapts damping (d_contact), explicit I (ki_contact) and stiffness (c, eq. 13) only",
            });
        }
    }

    /// The largest magnitude a run-time setpoint from the telegram
    /// (`control.setpoint_source`) may have, in the law's unit: the value of
    /// [`SetpointMeaning::bound_key`] — a velocity Ẋ_d (damping) up to
    /// `max_rate`, a position X_d (stiffness, impedance) up to
    /// `max_correction`, a force F_d (explicit P / I) up to `max_force` when
    /// that is on. `f64::MAX` where nothing bounds it (law `none`, or an
    /// explicit law with `max_force` off). A telegram value beyond it is refused
    /// for that cycle: the last setpoint inside the bound stays in effect.
    pub fn setpoint_bound(&self) -> f64 {
        let l = &self.limits;
        match self.law {
            LawKind::Damping => l.max_rate,
            LawKind::Stiffness | LawKind::Impedance => l.max_correction,
            LawKind::ExplicitP | LawKind::ExplicitI if l.max_force > 0.0 => l.max_force,
            _ => f64::MAX,
        }
    }

    /// The active law's own setpoint (used before the first schedule entry).
    pub(crate) fn default_setpoint(&self) -> f64 {
        match self.law {
            LawKind::None => 0.0,
            LawKind::Stiffness => self.stiffness.position,
            LawKind::Damping => self.damping.velocity,
            LawKind::Impedance => self.impedance.position,
            LawKind::ExplicitP => self.explicit_p.force,
            LawKind::ExplicitI => self.explicit_i.force,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{ControlConfig, ControlError, LawKind};

    #[test]
    fn every_problem_is_reported_at_once() {
        let mut c = ControlConfig {
            law: LawKind::Damping,
            ..ControlConfig::default()
        };
        c.damping.d = -1.0;
        c.limits.max_rate = 0.0;
        c.approach.confirm_cycles = 1;
        let keys: Vec<&str> = c
            .problems()
            .iter()
            .map(|e| match e {
                ControlError::Invalid { key, .. } | ControlError::Structure { key, .. } => *key,
                other => panic!("unexpected {other:?}"),
            })
            .collect();
        assert_eq!(
            keys,
            [
                "control.damping.d",
                "control.limits.max_rate",
                "control.approach.confirm_cycles"
            ]
        );
        let first = c.validate().unwrap_err();
        assert!(first.to_string().contains("control.damping.d"), "{first}");
    }

    #[test]
    fn the_name_is_the_config_spelling() {
        for law in [
            LawKind::None,
            LawKind::Stiffness,
            LawKind::Damping,
            LawKind::Impedance,
            LawKind::ExplicitP,
            LawKind::ExplicitI,
        ] {
            let serde = toml::Value::try_from(law).expect("a law serialises");
            assert_eq!(serde.as_str(), Some(law.name()), "{law:?}");
        }
    }
}
