//! Simulation scenarios (`rsi_configs/scenarios/*.toml`): the cell (robot
//! model, environment, sensor) plus the same `[control]` section as a gateway
//! config and a `[[schedule]]` of setpoints. Loaded by the same layered loader as
//! gateway configs (`--set KEY=VALUE` overrides any key; errors name the file line or
//! the `--set`), and validated by the scenario's own rules plus the gateway's
//! validation path on [`Scenario::gateway_config`].

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::analysis::CellModel;
use crate::config::{
    ConfigError, CorrectionMode, Findings, GatewayConfig, Layers, Loaded, Provenance, Refusals,
};
use crate::control::{ControlConfig, SchedulePoint};
use crate::ft::processing::ProcessingError;
use crate::sim::environment::EnvironmentParams;
use crate::sim::mock_krc::MockParams;
use crate::sim::plant::PlantParams;
use crate::sim::world::{SensorModelParams, World};

/// Why a scenario could not be used: the config loader's errors (file, `--set`,
/// line and key named), scenario values out of range included.
pub type ScenarioError = ConfigError;

/// `[robot]`: the mock controller's robot model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotParams {
    /// `T_Rob` (paper: 0.5 s).
    #[serde(with = "crate::units::duration::seconds")]
    pub time_constant: f64,
    /// `T_d` (paper: 36 ms = 3 cycles).
    #[serde(with = "crate::units::duration::seconds")]
    pub dead_time: f64,
    /// Interpolation cycle (KR C2: 12 ms), whole milliseconds.
    #[serde(with = "crate::units::duration::seconds")]
    pub cycle: f64,
    /// Position resolution of the actual pose, mm (0 = exact).
    pub quantum: f64,
    /// How corrections are applied.
    pub correction: CorrectionMode,
    /// Start pose X Y Z A B C (mm, deg).
    pub start_pose: [f64; 6],
    /// Correction limits ± X Y Z A B C (mm, deg) of the mock controller,
    /// POSCORR-style: saturate and count.
    pub limits: [f64; 6],
    /// `eERXmaxLatePackages` of the mock controller (real-time `sim` runs).
    pub max_late_consecutive: u32,
    /// `eERXmaxLateInPercent`.
    pub max_late_percent: f64,
    /// `eERXmaxFieldOfView`, telegrams.
    pub late_window: u32,
    /// The robot program's own motion (`[robot.path]`, a KRL LIN with speed
    /// ramps); none by default: the robot stands at the start pose.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub path: Option<crate::sim::mock_krc::PathParams>,
}

impl Default for RobotParams {
    /// The paper's robot ([`crate::analysis::CellModel::PAPER`]).
    fn default() -> Self {
        let plant = PlantParams::default();
        Self {
            time_constant: plant.time_constant,
            dead_time: plant.dead_time,
            cycle: plant.cycle,
            quantum: plant.quantum,
            correction: CorrectionMode::Absolute,
            start_pose: [500.0, 0.0, 800.0, 0.0, 0.0, 180.0],
            limits: [100.0, 100.0, 100.0, 10.0, 10.0, 10.0],
            max_late_consecutive: 10,
            max_late_percent: 20.0,
            late_window: 100,
            path: None,
        }
    }
}

/// `[tool]` of a scenario: the shape of the tool where it meets the surface.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ToolParams {
    /// `tool.face_radius`, mm: a flat disc perpendicular to the tool's Z axis,
    /// centred on the TCP, which carries a moment when it is not aligned with
    /// the surface ([`crate::sim::environment::face_contact`]); 0 (default):
    /// point contact at the TCP, no moment.
    pub face_radius: f64,
}

impl ToolParams {
    /// Point contact (the default; not written out, so a scenario without
    /// `[tool]` serialises as before).
    pub fn is_point(&self) -> bool {
        self.face_radius == 0.0
    }
}

/// A whole scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    /// Name in reports (default: the file stem).
    pub name: String,
    /// What it shows.
    pub description: String,
    /// Robot time to simulate.
    #[serde(with = "crate::units::duration::seconds")]
    pub duration: f64,
    /// The contact environment.
    pub environment: EnvironmentParams,
    /// The robot model.
    pub robot: RobotParams,
    /// The simulated sensor (and the gateway's processing of it).
    pub sensor: SensorModelParams,
    /// The tool's contact shape (default: point contact).
    #[serde(skip_serializing_if = "ToolParams::is_point")]
    pub tool: ToolParams,
    /// Setpoints over time (X_d mm, Ẋ_d mm/s or F_d N by law); copied into
    /// `control.schedule`.
    pub schedule: Vec<SchedulePoint>,
    /// The law under test, as in a gateway config.
    pub control: ControlConfig,
    /// Faults on the network between the mock controller and the gateway.
    pub link: crate::sim::link::LinkParams,
    /// What the gateway is told about the cell (`[cell]` of a gateway config: the
    /// prior of the approach's landing model and of `analyze`); default the paper's.
    pub cell: crate::analysis::CellModel,
}

impl Default for Scenario {
    fn default() -> Self {
        Self {
            name: String::new(),
            description: String::new(),
            duration: 5.0,
            environment: EnvironmentParams::default(),
            robot: RobotParams::default(),
            sensor: SensorModelParams::default(),
            tool: ToolParams::default(),
            schedule: Vec::new(),
            control: ControlConfig::default(),
            link: crate::sim::link::LinkParams::default(),
            cell: crate::analysis::CellModel::default(),
        }
    }
}

impl Scenario {
    /// The cell this scenario simulates (its world and robot), as `analyze`
    /// would describe it — not what the gateway is told (`cell`).
    pub fn world_cell(&self) -> CellModel {
        CellModel {
            c_e: self.environment.stiffness,
            t_rob: self.robot.time_constant,
            t_d: self.robot.dead_time,
            cycle: self.robot.cycle,
        }
    }

    /// The gateway config that serves this scenario's law: its `[control]`, its sensor
    /// processing, the robot's cycle and correction mode, and its cell. `experiment`
    /// runs the endpoint on it and `demo` serves it; a gateway config file's other
    /// sections keep their defaults. Its `[cell]` is the scenario's `cell` — the
    /// gateway's prior, not the simulated truth ([`Scenario::world_cell`]).
    pub fn gateway_config(&self) -> GatewayConfig {
        let mut gw = GatewayConfig::default();
        gw.rsi.correction = self.robot.correction;
        gw.rsi.cycle = std::time::Duration::from_secs_f64(self.robot.cycle);
        gw.rsi.decimals = 6;
        gw.control = self.control.clone();
        gw.sensor.processing = self.sensor.processing.clone();
        gw.sensor.processing.contact_direction = self.control.contact_direction;
        gw.cell = self.cell;
        gw
    }

    /// The mock KR C2 this scenario's robot is.
    pub fn mock_params(&self) -> MockParams {
        let r = &self.robot;
        let mut p = MockParams {
            cycle_ms: (r.cycle * 1000.0).round() as u64,
            correction: r.correction,
            start_pose: r.start_pose,
            limits: r.limits,
            max_late_consecutive: r.max_late_consecutive,
            max_late_percent: r.max_late_percent,
            window: r.late_window,
            path: r.path,
            ..MockParams::default()
        };
        p.plant.time_constant = r.time_constant;
        p.plant.dead_time = r.dead_time;
        p.plant.cycle = r.cycle;
        p.plant.quantum = r.quantum;
        p
    }

    /// The world (environment + sensor model) seen from the start pose.
    pub fn world(&self) -> Result<World, ProcessingError> {
        World::new(
            self.environment,
            self.sensor.clone(),
            self.control.contact_direction,
            self.robot.start_pose,
        )
        .map(|w| w.with_face_radius(self.tool.face_radius))
    }

    /// Loads a scenario file and applies `--set` overrides.
    pub fn load(path: &Path, sets: &[String]) -> Result<Self, ScenarioError> {
        Self::load_swept(path, sets, None)
    }

    /// [`load`](Self::load), then one value of a `--sweep`: `(spec, arg)` — the
    /// `KEY=A..B:N` as given (what errors name) and the `KEY=VALUE` it writes.
    pub fn load_swept(
        path: &Path,
        sets: &[String],
        sweep: Option<(&str, &str)>,
    ) -> Result<Self, ScenarioError> {
        let mut layers = Layers::file(path)?.set(sets)?;
        if let Some((spec, arg)) = sweep {
            layers = layers.set_as("--sweep", spec, arg)?;
        }
        let mut s = Self::from_layers(layers)?;
        if s.name.is_empty() {
            s.name = path
                .file_stem()
                .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
        }
        Ok(s)
    }

    /// Parses scenario text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str, sets: &[String]) -> Result<Self, ScenarioError> {
        Self::from_layers(Layers::text(text, origin, Path::new("."))?.set(sets)?)
    }

    /// Deserialises merged layers and validates the result.
    pub fn from_layers(layers: Layers) -> Result<Self, ScenarioError> {
        let Loaded {
            value: mut s,
            provenance,
        } = layers.load::<Scenario>()?;
        if !s.schedule.is_empty() {
            s.control.schedule = s.schedule.clone();
        }
        s.sensor.processing.contact_direction = s.control.contact_direction;
        s.validate(&provenance)?;
        Ok(s)
    }

    /// The scenario's own rules (robot, environment, simulated sensor), then the
    /// gateway's validation path on the config that serves it.
    fn validate(&self, provenance: &Provenance) -> Result<(), ScenarioError> {
        let mut f = Findings::default();
        self.check(&mut f);
        let doc = toml::Table::try_from(self).ok();
        f.attribute(provenance, |k| {
            doc.as_ref()
                .and_then(|d| crate::config::validate::value_at(d, k))
        });
        let (refusals, _) = f.split();
        if !refusals.is_empty() {
            return Err(ConfigError::Invalid(Refusals(refusals)));
        }
        let mut gw = self.gateway_config();
        // The cell is derived from [robot] and [environment], checked above by the
        // scenario's own ranges (a scenario may have no surface: stiffness 0).
        gw.cell = CellModel::default();
        let mut provenance = provenance.clone();
        if !self.schedule.is_empty() {
            // A scenario writes the schedule at the top level.
            for (i, _) in self.schedule.iter().enumerate() {
                for field in ["at", "setpoint"] {
                    let src = provenance.source(&format!("schedule[{i}].{field}"));
                    provenance.record(&format!("control.schedule[{i}].{field}"), src);
                }
            }
        }
        crate::config::validate(Loaded {
            value: gw,
            provenance,
        })
        .map(|_| ())
    }

    fn check(&self, f: &mut Findings) {
        let secs = crate::units::duration::format_seconds;
        let d = self.duration;
        f.require(
            "duration",
            secs(d),
            d.is_finite() && d > 0.0 && d <= 3600.0,
            "must be > 0s and ≤ 1h of robot time",
        );
        f.require(
            "tool.face_radius",
            self.tool.face_radius,
            self.tool.face_radius.is_finite() && (0.0..=500.0).contains(&self.tool.face_radius),
            "must be 0..=500 mm (0: point contact)",
        );
        f.non_negative("environment.stiffness", self.environment.stiffness);
        f.non_negative("environment.damping", self.environment.damping);
        self.environment
            .check_shape(f, Some(self.control.contact_direction));
        if let Some(p) = &self.robot.path {
            p.check(f);
        }
        f.require(
            "environment.surface",
            self.environment.surface,
            self.environment.surface.is_finite(),
            "must be finite",
        );
        let r = &self.robot;
        f.require(
            "robot.time_constant",
            secs(r.time_constant),
            r.time_constant.is_finite() && r.time_constant >= 0.0,
            "must be ≥ 0s",
        );
        f.require(
            "robot.dead_time",
            secs(r.dead_time),
            r.dead_time.is_finite() && r.dead_time >= 0.0,
            "must be ≥ 0s",
        );
        let ms = r.cycle * 1000.0;
        f.require(
            "robot.cycle",
            secs(r.cycle),
            ms.is_finite() && ms >= 1.0 && (ms - ms.round()).abs() < 1e-9,
            "must be whole milliseconds ≥ 1ms (the IPOC counts milliseconds)",
        );
        f.non_negative("robot.quantum", r.quantum);
        f.require(
            "robot.max_late_percent",
            r.max_late_percent,
            r.max_late_percent.is_finite() && (0.0..=100.0).contains(&r.max_late_percent),
            "must be 0..=100 (a share of robot.late_window)",
        );
        f.within(
            "robot.late_window",
            r.late_window,
            1,
            crate::sim::mock_krc::MAX_LATE_WINDOW,
        );
        f.non_negative("sensor.noise_force", self.sensor.noise_force);
        f.non_negative("sensor.noise_torque", self.sensor.noise_torque);
        f.require(
            "robot.limits",
            format!("{:?}", r.limits),
            r.limits.iter().all(|v| v.is_finite() && *v >= 0.0),
            "must be finite and ≥ 0",
        );
        f.require(
            "robot.start_pose",
            format!("{:?}", r.start_pose),
            r.start_pose.iter().all(|v| v.is_finite()),
            "must be finite",
        );
        f.require(
            "sensor.offset",
            format!("{:?}", self.sensor.offset),
            self.sensor.offset.iter().all(|v| v.is_finite()),
            "must be finite",
        );
        let max = crate::sim::plant::MAX_DELAY_CYCLES as f64;
        f.require(
            "robot.dead_time",
            secs(r.dead_time),
            r.cycle.is_nan() || r.cycle <= 0.0 || r.dead_time / r.cycle <= max + 1.0,
            "must be at most 250 cycles",
        );
    }
}
