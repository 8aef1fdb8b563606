//! `serve --virtual-environment FILE`: commissioning against a virtual surface.
//! No force sensor; every answered telegram's wrench is computed from that same
//! telegram's `RIst` against the scenarios' contact model (`[environment]`, eq. 10,
//! [`crate::sim::world::World`]), so the force law runs on the real robot's dynamics
//! while nothing is touched.
//!
//! **Zero.** Positions are measured along `control.contact_direction` (n) from the
//! session's start pose — the pose the cycle measures its correction from
//! (`Cycle::start_pose`: the first answered telegram's `RIst` of the session, or the
//! resumed session's recorded start pose after a restart). `surface = 5` puts the
//! wall 5 mm ahead of that pose along n; a new RSI session re-bases it.
//!
//! The wrench is what a sensor mounted as `[sensor.processing]` says would measure:
//! the reaction in the sensor frame plus the configured tool load's weight, so the
//! gateway's own processing (tare, gravity, frames) undoes it exactly as for a real
//! sensor. Noise is off unless `[noise]` sets it. Sans-IO and allocation-free per
//! cycle: [`VirtualSensor::sense`] is a plain function of the telegram's state.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::config::{
    ConfigError, Finding, Findings, GatewayConfig, Layers, Loaded, Refusals, Source,
};
use crate::cycle::{DT_CAP_CYCLES, RobotState, SensorInput};
use crate::ft::processing::ProcessingError;
use crate::sim::environment::EnvironmentParams;
use crate::sim::world::{SensorModelParams, World};

/// A virtual environment file: `[environment]` as in a scenario, and optional noise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VirtualEnvironment {
    /// The contact model (`stiffness` N/mm, `surface` mm along n from the
    /// session's start pose, `damping` N·s/mm).
    pub environment: EnvironmentParams,
    /// Gaussian noise on the computed wrench (off by default).
    #[serde(default)]
    pub noise: VirtualNoise,
}

/// `[noise]` of a virtual environment file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VirtualNoise {
    /// σ per sample on each force channel, N (0: off).
    pub force: f64,
    /// σ per sample on each torque channel, N·m (0: off).
    pub torque: f64,
    /// Seed of the noise.
    pub seed: u64,
}

impl Default for VirtualNoise {
    fn default() -> Self {
        Self {
            force: 0.0,
            torque: 0.0,
            seed: 1,
        }
    }
}

impl VirtualEnvironment {
    /// Reads and validates `path`; every error names the file and line.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        Self::load_with_text(path).map(|(env, _)| env)
    }

    /// [`load`](Self::load), with the text it read (what a recording keeps): the
    /// file is read once.
    pub fn load_with_text(path: &Path) -> Result<(Self, String), ConfigError> {
        let text = crate::platform::fs::read_text(path).map_err(|source| ConfigError::Read {
            path: path.display().to_string(),
            source,
        })?;
        let base = path.parent().unwrap_or(Path::new("."));
        let env = Self::from_layers(Layers::text(&text, &path.display().to_string(), base)?)?;
        Ok((env, text))
    }

    /// Parses text (`origin` names it in errors).
    pub fn parse(text: &str, origin: &str) -> Result<Self, ConfigError> {
        Self::from_layers(Layers::text(text, origin, Path::new("."))?)
    }

    fn from_layers(layers: Layers) -> Result<Self, ConfigError> {
        let Loaded { value, provenance } = layers.load::<Self>()?;
        let mut f = Findings::default();
        let e = &value.environment;
        // A scenario's `[environment]` has defaults (82 N/mm, a wall at the
        // start pose); a wall the robot is commissioned against is written
        // out, and ahead of the start pose: the start-up tare is taken there,
        // and a wall at or behind it would be tared away (the law would see 0 N
        // while the virtual force is already c_E·|surface|).
        let written = |key: &str| !matches!(provenance.source(key), Source::Default);
        if !written("environment.stiffness") {
            f.push(Finding::refuse(
                "environment.stiffness",
                None,
                "missing: write the virtual wall's stiffness (N/mm, > 0), e.g. stiffness = 82.0",
            ));
        } else {
            f.require(
                "environment.stiffness",
                e.stiffness,
                e.stiffness.is_finite() && e.stiffness > 0.0,
                "must be > 0 (N/mm): a virtual wall",
            );
        }
        f.non_negative("environment.damping", e.damping);
        if !written("environment.surface") {
            f.push(Finding::refuse(
                "environment.surface",
                None,
                "missing: write where the wall is (mm along control.contact_direction from the session's start pose, > 0), e.g. surface = 5.0",
            ));
        } else {
            f.require(
                "environment.surface",
                e.surface,
                e.surface.is_finite() && e.surface > 0.0,
                "must be > 0 and finite (mm along control.contact_direction from the session's start pose): a wall at or behind the start pose would be in contact when the start-up tare is taken",
            );
        }
        e.check_shape(&mut f, None);
        f.non_negative("noise.force", value.noise.force);
        f.non_negative("noise.torque", value.noise.torque);
        let doc = toml::Table::try_from(&value).ok();
        f.attribute(&provenance, |k| {
            doc.as_ref()
                .and_then(|d| crate::config::validate::value_at(d, k))
        });
        let (refusals, _) = f.split();
        if refusals.is_empty() {
            Ok(value)
        } else {
            Err(ConfigError::Invalid(Refusals(refusals)))
        }
    }

    /// One line for the start-up log and the recording.
    pub fn describe(&self) -> String {
        let e = &self.environment;
        let noise = if self.noise.force > 0.0 || self.noise.torque > 0.0 {
            format!(
                "noise σ {} N / {} N·m (seed {})",
                self.noise.force, self.noise.torque, self.noise.seed
            )
        } else {
            "noise off".to_string()
        };
        format!(
            "a wall {} mm along control.contact_direction from the session's start pose, {} N/mm, damping {} N·s/mm, {noise}",
            e.surface, e.stiffness, e.damping
        )
    }
}

/// The virtual sensor the cycle thread reads instead of the RDT hand-over.
pub struct VirtualSensor {
    world: World,
    /// The start pose (X Y Z) the world is measured from.
    based: Option<[f64; 3]>,
    last_index: Option<u64>,
    cycle_s: f64,
}

impl VirtualSensor {
    /// The environment of `file`, seen by a sensor mounted as `cfg`'s
    /// `[sensor.processing]`, along `control.contact_direction`.
    pub fn new(file: &VirtualEnvironment, cfg: &GatewayConfig) -> Result<Self, ProcessingError> {
        let sensor = SensorModelParams {
            noise_force: file.noise.force,
            noise_torque: file.noise.torque,
            seed: file.noise.seed,
            processing: cfg.sensor.processing.clone(),
            ..SensorModelParams::default()
        };
        let world = World::new(
            file.environment,
            sensor,
            cfg.control.contact_direction,
            [0.0; 6],
        )?;
        Ok(Self {
            world,
            based: None,
            last_index: None,
            cycle_s: cfg.rsi.cycle.as_secs_f64(),
        })
    }

    /// The wrench for the telegram whose state is `state` (its `RIst`), measured
    /// from the session's start pose `start` (`None`: the session has none yet, so
    /// this telegram's `RIst` becomes it, as in the cycle). Without `RIst` there is
    /// no force: the input is unusable and the law holds, as on a stale sensor.
    pub fn sense(&mut self, state: &RobotState, start: Option<[f64; 6]>) -> SensorInput {
        let Some(pose) = state.actual else {
            return SensorInput::NONE;
        };
        let start = start.unwrap_or(pose);
        let xyz = [start[0], start[1], start[2]];
        if self.based != Some(xyz) {
            self.world.rebase(start);
            self.based = Some(xyz);
            self.last_index = None;
        }
        let cycles = self.last_index.map_or(1, |l| {
            state.cycle_index.saturating_sub(l).clamp(1, DT_CAP_CYCLES)
        });
        self.last_index = Some(state.cycle_index);
        self.world.sense(pose, cycles as f64 * self.cycle_s)
    }

    /// The true pressing force of the last [`sense`](Self::sense), N.
    pub fn true_force(&self) -> f64 {
        self.world.true_force()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ft::processing::WrenchProcessor;

    fn state(z: f64, cycle_index: u64) -> RobotState {
        RobotState {
            actual: Some([500.0, 0.0, z, 0.0, 0.0, 180.0]),
            cycle_index,
            ..RobotState::default()
        }
    }

    #[test]
    fn the_wall_is_measured_from_the_sessions_start_pose_along_n() {
        let file = VirtualEnvironment::parse(
            "[environment]\nstiffness = 82.0\nsurface = 5.0\n",
            "wall.toml",
        )
        .unwrap();
        let cfg = GatewayConfig::default();
        assert_eq!(cfg.control.contact_direction, [0.0, 0.0, -1.0]);
        let mut v = VirtualSensor::new(&file, &cfg).unwrap();
        // First telegram of the session: its RIst is the start, free space.
        let first = v.sense(&state(800.0, 0), None);
        assert!(first.usable);
        assert_eq!(v.true_force(), 0.0);
        let start = Some([500.0, 0.0, 800.0, 0.0, 0.0, 180.0]);
        // 4.9 mm down: still free; 5.5 mm down: 0.5 mm into the wall, 41 N.
        v.sense(&state(795.1, 1), start);
        assert_eq!(v.true_force(), 0.0);
        let pressed = v.sense(&state(794.5, 2), start);
        assert!((v.true_force() - 41.0).abs() < 1e-9, "{}", v.true_force());
        // What the gateway's processing makes of it: the same 41 N.
        // (The config loader aligns the processing's n with control's; so does this.)
        let mut processing = cfg.sensor.processing.clone();
        processing.contact_direction = cfg.control.contact_direction;
        let mut p = WrenchProcessor::new(&processing).unwrap();
        let abc = processing.tool_abc(Some([0.0, 0.0, 180.0]));
        let f = p
            .process(pressed.wrench.unwrap(), abc, 0.012)
            .unwrap()
            .contact_force;
        assert!((f - 41.0).abs() < 1e-9, "{f}");
        // A new session starting 2 mm lower moves the wall with it.
        v.sense(&state(794.5, 0), Some([500.0, 0.0, 798.0, 0.0, 0.0, 180.0]));
        assert!(
            (v.true_force() - 0.0).abs() < 1e-12,
            "3.5 mm from the new start"
        );
        // No RIst: no force.
        let none = v.sense(&RobotState::default(), start);
        assert!(!none.usable && none.wrench.is_none());
    }

    #[test]
    fn a_bad_file_names_file_line_and_key() {
        let e = VirtualEnvironment::parse(
            "[environment]\nstiffness = 82.0\nsurface = 5.0\ndamping = -1.0\n",
            "wall.toml",
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("wall.toml:4") && e.contains("environment.damping"),
            "{e}"
        );
        let e = VirtualEnvironment::parse("[environment]\nstiffness = 0\n", "wall.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("wall.toml:2") && e.contains("must be > 0"),
            "{e}"
        );
        let e = VirtualEnvironment::parse("[environment]\nstifness = 82.0\n", "wall.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("wall.toml:2") && e.contains("stifness"), "{e}");
        let e = VirtualEnvironment::parse(
            "[environment]\nstiffness = 82.0\n[environment.profile]\nkind = \"sinusoid\"\namplitude = 1.0\nwavelength = 0.0\n",
            "wall.toml",
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("wall.toml:6: environment.profile.wavelength = 0") && e.contains("> 0 mm"),
            "{e}"
        );
        // A wall at or behind the start pose, or one not written out, is refused.
        for (text, line, key) in [
            (
                "[environment]\nstiffness = 82.0\nsurface = -5.0\n",
                "wall.toml:3",
                "environment.surface",
            ),
            (
                "[environment]\nstiffness = 82.0\nsurface = 0.0\n",
                "wall.toml:3",
                "environment.surface",
            ),
            (
                "[environment]\nstiffness = 82.0\n",
                "wall.toml",
                "environment.surface",
            ),
            (
                "[environment]\nsurface = 5.0\n",
                "wall.toml",
                "environment.stiffness",
            ),
        ] {
            let e = VirtualEnvironment::parse(text, "wall.toml")
                .unwrap_err()
                .to_string();
            assert!(e.contains(line) && e.contains(key), "{text}: {e}");
        }
        let e = VirtualEnvironment::parse("[environment]\n", "wall.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("environment.stiffness") && e.contains("environment.surface"),
            "{e}"
        );
        let e = VirtualEnvironment::parse("[noise]\nforce = 1.0\n", "wall.toml")
            .unwrap_err()
            .to_string();
        // The file itself, not "its default", and no empty key.
        assert_eq!(e, "wall.toml: missing field `environment`");
    }
}
