//! The `[processing]` configuration of the wrench path, with its validation.
//!
//! Every key is optional: the defaults describe a sensor mounted with its axes
//! and origin on the tool frame, no tool load, standard gravity along −Z, no
//! bias, no filter, no deadband and contact direction "pressing down" `[0,0,−1]`.
//! Error messages name keys relative to this section (`tool_load.mass`, …).

use serde::{Deserialize, Serialize};

use super::ProcessingError;

/// Standard gravity, m/s².
pub const STANDARD_GRAVITY: f64 = 9.81;

/// The wrench-processing configuration (sensor mounting, tool load, gravity,
/// tare, filter, deadband, contact direction).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProcessingConfig {
    /// Gravitational acceleration in the robot base frame, m/s². The weight of a
    /// load of mass m is `m·gravity` N. Default `[0, 0, −9.81]` (base Z up).
    pub gravity: [f64; 3],
    /// Contact direction `n` in the base frame (normalised on load; must be
    /// finite and non-zero). The pressing force is `F = −(reaction · n)`.
    /// Default `[0, 0, −1]`: pressing down. Not a key of its own: the gateway
    /// sets it from `control.contact_direction`, the one place users write it.
    #[serde(skip)]
    pub contact_direction: [f64; 3],
    /// Where the tool's orientation (tool → base rotation) comes from:
    /// `fixed` (default) uses `fixed_abc`, so the sensor → base rotation is
    /// purely configured, as DESIGN.md's sign convention states ("with the
    /// default identity mounting, pressing down reads Fz = +F"); `robot` uses
    /// the actual A B C of every telegram (`RIst`), for tools that reorient
    /// during the task, and makes gravity compensation follow the robot.
    pub orientation: OrientationSource,
    /// Tool orientation `[A, B, C]` (deg, KUKA Z-Y-X) when `orientation = "fixed"`.
    pub fixed_abc: [f64; 3],
    /// Pose of the sensor frame in the tool frame.
    pub sensor_to_tool: MountingConfig,
    /// What hangs below the sensor's measuring plate.
    pub tool_load: ToolLoadConfig,
    /// Software bias.
    pub tare: TareConfig,
    /// First-order low-pass on the base-frame wrench.
    pub low_pass: LowPassConfig,
    /// Radial deadband on the base-frame force and torque.
    pub deadband: DeadbandConfig,
}

impl Default for ProcessingConfig {
    fn default() -> Self {
        ProcessingConfig {
            gravity: [0.0, 0.0, -STANDARD_GRAVITY],
            contact_direction: [0.0, 0.0, -1.0],
            orientation: OrientationSource::Fixed,
            fixed_abc: [0.0; 3],
            sensor_to_tool: MountingConfig::default(),
            tool_load: ToolLoadConfig::default(),
            tare: TareConfig::default(),
            low_pass: LowPassConfig::default(),
            deadband: DeadbandConfig::default(),
        }
    }
}

/// Source of the tool → base rotation used by the wrench path.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OrientationSource {
    /// The configured `fixed_abc`.
    #[default]
    Fixed,
    /// The robot's actual A B C from each telegram.
    Robot,
}

impl ProcessingConfig {
    /// The tool orientation to use, given the robot's actual A B C (if sent).
    pub(crate) fn tool_abc(&self, robot_abc: Option<[f64; 3]>) -> [f64; 3] {
        match self.orientation {
            OrientationSource::Fixed => self.fixed_abc,
            OrientationSource::Robot => robot_abc.unwrap_or(self.fixed_abc),
        }
    }
}

/// Where the sensor sits on the tool, in KUKA's own `$TOOL` notation: sensor
/// origin in tool coordinates (mm) and sensor axes as A B C (deg), so that
/// `v_tool = Rz(A)·Ry(B)·Rx(C)·v_sensor`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MountingConfig {
    /// Sensor origin in the tool frame, mm.
    pub translation: [f64; 3],
    /// Sensor orientation in the tool frame, `[A, B, C]` deg.
    pub abc: [f64; 3],
}

/// The load the sensor carries (everything on its tool side).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ToolLoadConfig {
    /// kg, ≥ 0. Zero disables gravity compensation.
    pub mass: f64,
    /// Centre of gravity in the *sensor* frame, mm (where a scale-and-lever
    /// identification on the sensor naturally puts it).
    pub cog: [f64; 3],
}

/// Software bias (tare). The bias lives in the sensor frame and excludes the
/// tool's weight, see `WrenchProcessor::tare`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TareConfig {
    /// Initial bias `[Fx, Fy, Fz, Tx, Ty, Tz]` (N, N·m, sensor frame), e.g. one
    /// recorded at commissioning; replaced by every tare.
    pub bias: [f64; 6],
    /// How many samples a tare averages (≥ 1); used by `TareAccumulator`.
    pub samples: u32,
    /// Tare at the start of every RSI session, before the law runs (the
    /// robot must be out of contact then: a tare in contact zeroes the
    /// contact force). Off: the configured `bias` is used as it is.
    pub at_start: bool,
}

impl Default for TareConfig {
    fn default() -> Self {
        TareConfig {
            bias: [0.0; 6],
            samples: 100,
            at_start: true,
        }
    }
}

/// First-order low-pass `T·ẏ + y = x`. Give at most one of the two keys;
/// absent or 0 means off.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LowPassConfig {
    /// Time constant T, a duration (`"20ms"`); stored in s.
    #[serde(
        with = "crate::units::duration::present_seconds",
        skip_serializing_if = "Option::is_none"
    )]
    pub time_constant: Option<f64>,
    /// Cut-off (−3 dB) frequency in Hz, `T = 1 / (2π·f_c)`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cutoff_hz: Option<f64>,
}

impl LowPassConfig {
    /// The effective time constant in s (0 = off), or the offending key.
    pub(crate) fn time_constant_s(&self) -> Result<f64, ProcessingError> {
        match (self.time_constant, self.cutoff_hz) {
            (Some(_), Some(_)) => Err(ProcessingError::ConflictingKeys {
                first: "low_pass.time_constant",
                second: "low_pass.cutoff_hz",
            }),
            (Some(t), None) => {
                non_negative("low_pass.time_constant", t)?;
                Ok(t)
            }
            (None, Some(f)) => {
                non_negative("low_pass.cutoff_hz", f)?;
                if f == 0.0 {
                    Ok(0.0)
                } else {
                    Ok(1.0 / (2.0 * core::f64::consts::PI * f))
                }
            }
            (None, None) => Ok(0.0),
        }
    }
}

/// Radial deadband: magnitudes up to the band become zero, larger ones are
/// shortened by the band (direction kept), so the output is continuous.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DeadbandConfig {
    /// N, ≥ 0.
    pub force: f64,
    /// N·m, ≥ 0.
    pub torque: f64,
}

impl ProcessingConfig {
    /// Checks every key; the first problem found, with its key ([`problems`](Self::problems)
    /// gives them all).
    pub fn validate(&self) -> Result<(), ProcessingError> {
        match self.problems().into_iter().next() {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    /// Every problem at once, in the order of the keys.
    pub fn problems(&self) -> Vec<ProcessingError> {
        let g = self.gravity.iter().map(|v| v * v).sum::<f64>().sqrt();
        let checks = [
            finite3("gravity", &self.gravity),
            if g > MAX_GRAVITY {
                Err(invalid(
                    "gravity",
                    "its magnitude must be ≤ 20 m/s² (Earth's is 9.81)",
                ))
            } else if self.tool_load.mass > 0.0 && g < MIN_GRAVITY {
                Err(invalid(
                    "gravity",
                    "its magnitude must be ≥ 1 m/s² with a tool_load.mass (Earth's is 9.81; without it the load is not compensated)",
                ))
            } else {
                Ok(())
            },
            finite3(
                "sensor_to_tool.translation",
                &self.sensor_to_tool.translation,
            ),
            within3(
                "sensor_to_tool.translation",
                &self.sensor_to_tool.translation,
                MAX_TOOL_COG_MM,
                "every component must be within ±10000 mm",
            ),
            finite3("sensor_to_tool.abc", &self.sensor_to_tool.abc),
            within3(
                "sensor_to_tool.abc",
                &self.sensor_to_tool.abc,
                360.0,
                "every angle must be within ±360°",
            ),
            non_negative("tool_load.mass", self.tool_load.mass),
            if self.tool_load.mass > MAX_TOOL_MASS_KG {
                Err(invalid(
                    "tool_load.mass",
                    "must be ≤ 10000 kg (no robot carries more; a larger weight drowns the contact force in rounding)",
                ))
            } else {
                Ok(())
            },
            finite3("tool_load.cog", &self.tool_load.cog),
            if self.tool_load.cog.iter().any(|c| c.abs() > MAX_TOOL_COG_MM) {
                Err(invalid(
                    "tool_load.cog",
                    "every component must be within ±10000 mm of the sensor",
                ))
            } else {
                Ok(())
            },
            finite3("fixed_abc", &self.fixed_abc),
            within3(
                "fixed_abc",
                &self.fixed_abc,
                360.0,
                "every angle must be within ±360°",
            ),
            if !self.tare.bias.iter().all(|v| v.is_finite()) {
                Err(invalid("tare.bias", "every component must be finite"))
            } else if self.tare.bias.iter().any(|v| v.abs() > MAX_BIAS) {
                Err(invalid(
                    "tare.bias",
                    "every component must be within ±100000 N (N·m): beyond any sensor's range",
                ))
            } else {
                Ok(())
            },
            if self.tare.samples == 0 {
                Err(invalid("tare.samples", "must be at least 1"))
            } else {
                Ok(())
            },
            self.low_pass.time_constant_s().map(|_| ()),
            non_negative("deadband.force", self.deadband.force),
            non_negative("deadband.torque", self.deadband.torque),
            self.unit_contact_direction().map(|_| ()),
        ];
        checks.into_iter().filter_map(Result::err).collect()
    }

    /// `contact_direction` scaled to unit length.
    pub(crate) fn unit_contact_direction(&self) -> Result<[f64; 3], ProcessingError> {
        const KEY: &str = "contact_direction";
        finite3(KEY, &self.contact_direction)?;
        let [x, y, z] = self.contact_direction;
        let norm = (x * x + y * y + z * z).sqrt();
        // Anything this short is a typo, not a direction.
        if !norm.is_finite() || norm <= 1e-9 {
            return Err(invalid(KEY, "must be a non-zero vector"));
        }
        Ok([x / norm, y / norm, z / norm])
    }
}

/// The heaviest tool load accepted, kg: beyond any robot's payload (the largest
/// carry about 1.3 t), well before the weight `m·g` swamps a contact force of a
/// few newtons in rounding (at 1e300 kg the compensated force is 0 whatever
/// the tool touches).
const MAX_TOOL_MASS_KG: f64 = 10_000.0;

/// The farthest centre of gravity accepted, mm from the sensor, per component.
const MAX_TOOL_COG_MM: f64 = 10_000.0;

fn invalid(key: &'static str, reason: &'static str) -> ProcessingError {
    ProcessingError::InvalidConfig { key, reason }
}

fn finite3(key: &'static str, v: &[f64; 3]) -> Result<(), ProcessingError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(invalid(key, "every component must be finite"))
    }
}

/// Every component within ±`max` (a finite value beyond it is a typo, and one such
/// as 1e300 turns every wrench into inf or NaN).
fn within3(
    key: &'static str,
    v: &[f64; 3],
    max: f64,
    reason: &'static str,
) -> Result<(), ProcessingError> {
    if v.iter().any(|x| x.abs() > max) {
        Err(invalid(key, reason))
    } else {
        Ok(())
    }
}

/// Largest magnitude of `gravity`, m/s².
const MAX_GRAVITY: f64 = 20.0;
/// Smallest magnitude of `gravity` with a tool load, m/s².
const MIN_GRAVITY: f64 = 1.0;
/// Largest magnitude of a `tare.bias` component, N or N·m.
const MAX_BIAS: f64 = 100_000.0;

fn non_negative(key: &'static str, v: f64) -> Result<(), ProcessingError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(invalid(key, "must be finite and ≥ 0"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> ProcessingConfig {
        toml::from_str(text).unwrap()
    }

    #[test]
    fn empty_section_gives_the_documented_defaults() {
        let c = parse("");
        assert_eq!(c, ProcessingConfig::default());
        assert_eq!(c.gravity, [0.0, 0.0, -9.81]);
        assert_eq!(c.contact_direction, [0.0, 0.0, -1.0]);
        assert_eq!(c.low_pass.time_constant_s().unwrap(), 0.0);
        c.validate().unwrap();
    }

    #[test]
    fn full_section_parses_with_integers_and_duration_strings() {
        let c = parse(
            r#"
            gravity = [0, 0, -9.80665]
            [sensor_to_tool]
            translation = [0, 0, 100]
            abc = [180, 0, 0]
            [tool_load]
            mass = 2
            cog = [10, 20, 50]
            [tare]
            bias = [1, 2, 3, 0.1, 0.2, 0.3]
            samples = 20
            [low_pass]
            time_constant = "20ms"
            [deadband]
            force = 0.5
            torque = 0.05
            "#,
        );
        let mut c = c;
        c.contact_direction = [0.0, 0.0, -2.0];
        c.validate().unwrap();
        assert!((c.low_pass.time_constant_s().unwrap() - 0.02).abs() < 1e-15);
        assert_eq!(c.unit_contact_direction().unwrap(), [0.0, 0.0, -1.0]);
        assert_eq!(c.tool_load.cog, [10.0, 20.0, 50.0]);
        // Printing the effective values and reading them back gives the same.
        let mut again: ProcessingConfig = toml::from_str(&toml::to_string(&c).unwrap()).unwrap();
        again.contact_direction = c.contact_direction;
        assert_eq!(again, c);
    }

    #[test]
    fn unknown_keys_are_rejected_with_their_name() {
        let e = toml::from_str::<ProcessingConfig>("[tool_load]\nmas = 2\n").unwrap_err();
        assert!(e.to_string().contains("mas"), "{e}");
        let e = toml::from_str::<ProcessingConfig>("gravty = [0, 0, 1]\n").unwrap_err();
        assert!(e.to_string().contains("gravty"), "{e}");
    }

    #[test]
    fn cutoff_gives_the_matching_time_constant() {
        let c = parse("[low_pass]\ncutoff_hz = 10\n");
        let t = c.low_pass.time_constant_s().unwrap();
        assert!((t - 1.0 / (20.0 * core::f64::consts::PI)).abs() < 1e-15);
        assert_eq!(
            parse("[low_pass]\ncutoff_hz = 0\n")
                .low_pass
                .time_constant_s()
                .unwrap(),
            0.0
        );
    }

    #[test]
    fn both_filter_keys_conflict() {
        let c = parse("[low_pass]\ncutoff_hz = 10\ntime_constant = \"100ms\"\n");
        let e = c.validate().unwrap_err();
        assert_eq!(
            e,
            ProcessingError::ConflictingKeys {
                first: "low_pass.time_constant",
                second: "low_pass.cutoff_hz"
            }
        );
        assert!(e.to_string().contains("low_pass.cutoff_hz"));
    }

    #[test]
    fn bad_values_name_their_key() {
        let cases = [
            ("gravity = [0, nan, 1]\n", "gravity"),
            ("[tool_load]\nmass = -1\n", "tool_load.mass"),
            ("[tool_load]\ncog = [0, inf, 0]\n", "tool_load.cog"),
            ("[tool_load]\nmass = 1e300\n", "tool_load.mass"),
            ("[tool_load]\nmass = 10000.1\n", "tool_load.mass"),
            ("[tool_load]\ncog = [0, 0, -1e300]\n", "tool_load.cog"),
            (
                "[sensor_to_tool]\nabc = [nan, 0, 0]\n",
                "sensor_to_tool.abc",
            ),
            (
                "[sensor_to_tool]\ntranslation = [0, 0, inf]\n",
                "sensor_to_tool.translation",
            ),
            ("[tare]\nsamples = 0\n", "tare.samples"),
            ("[tare]\nbias = [0, 0, nan, 0, 0, 0]\n", "tare.bias"),
            ("[low_pass]\ncutoff_hz = nan\n", "low_pass.cutoff_hz"),
            ("[deadband]\nforce = -1\n", "deadband.force"),
            ("[deadband]\ntorque = inf\n", "deadband.torque"),
        ];
        for (text, key) in cases {
            let e = parse(text).validate().unwrap_err();
            assert!(e.to_string().contains(key), "{text:?}: {e}");
        }
    }

    #[test]
    fn malformed_duration_is_a_parse_error() {
        let e = toml::from_str::<ProcessingConfig>("[low_pass]\ntime_constant = \"fast\"\n")
            .unwrap_err();
        assert!(e.to_string().contains("time_constant"), "{e}");
        // One duration rule: no bare numbers, no negative durations.
        for bad in ["0.1", "-0.1", "\"-100ms\""] {
            let text = format!("[low_pass]\ntime_constant = {bad}\n");
            let e = toml::from_str::<ProcessingConfig>(&text).unwrap_err();
            assert!(e.to_string().contains("invalid duration"), "{bad}: {e}");
        }
    }
}
