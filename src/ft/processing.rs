//! The per-cycle wrench path: raw sensor wrench + robot orientation + `dt` in,
//! compensated base- and tool-frame wrench and the pressing force out.
//!
//! # Frames and the sign of what the sensor reports
//! - *sensor* S: the sensor's own axes and origin (what RDT reports);
//! - *tool* T: the KUKA tool frame whose orientation `RIst` A B C reports; the
//!   sensor sits in it at `sensor_to_tool` (`v_T = R_TS·v_S`, origin `p_TS` mm);
//! - *base* B: the robot base frame (`v_B = R_BT(A,B,C)·v_T`), where gravity and
//!   the contact direction `n` are configured.
//!
//! The sensor reports the external wrench acting on its tool side: the
//! environment's reaction on the tool plus the weight of the tool load. Pressing
//! a tool down onto a surface, the surface pushes the tool up, so with identity
//! mounting and A = B = C = 0 the sensor reads `Fz = +F`; a 2 kg tool hanging
//! below it reads `Fz = −19.62 N` (its weight pulls it down). The pressing force
//! is `F = −(reaction_B · n)`: with n = (0,0,−1) and reaction (0,0,+30 N),
//! F = −(30·(−1)) = +30 N.
//!
//! # Steps, in this order, and why
//! 1. **Bias** `raw − bias` (sensor frame): strain-gauge offsets belong to the
//!    sensor, are the same in every orientation, so they are removed in the
//!    frame they live in, before anything rotates.
//! 2. **Gravity** `− G_S(A,B,C)`: the load's weight `m·g` is known in the base
//!    frame; rotated into the sensor frame with `(R_BT·R_TS)ᵀ` it gives the
//!    force the sensor sees, and `r_cog × force` the torque. It is subtracted
//!    before filtering because it is an exact, instantaneous prediction: a
//!    filter in front of it would let reorientations leak through as transients.
//! 3. **Frames** sensor → tool (rotate, and move the torque's reference point to
//!    the tool origin: `τ_T = R_TS·τ_S + p_TS × (R_TS·f_S)`), then tool → base
//!    (rotation `R_BT` only: the torque stays about the tool origin, expressed
//!    in base axes — a torque about the robot base origin means nothing to a
//!    tool in contact).
//! 4. **Low-pass** on the base-frame wrench with the explicit `dt`: the control
//!    acts along `n` in the base frame; filtering there means a constant contact
//!    force stays constant while the tool turns (filtered sensor-frame
//!    components rotated afterwards would lag the rotation).
//! 5. **Deadband** (radial, see [`filter::radial_deadband`]) after the filter,
//!    so the band only has to cover the filtered noise and the filter stays
//!    linear (its step response stays exact).
//! 6. **Contact force** `F = −(base.force · n)` from the final base force.
//!
//! The `tool` output is the final base wrench rotated back into the current tool
//! axes (`R_BTᵀ`), i.e. the same filtered, deadbanded wrench in tool coordinates.
//!
//! # Failure
//! Nothing allocates or panics. A non-finite raw wrench, orientation or `dt`, or
//! a result that overflows, returns an error and leaves the state (filter, bias)
//! untouched: the caller treats that cycle as "no usable force" (hold or go to a
//! safe state) and the next good sample continues where the last one left off.

mod config;
pub mod filter;
mod tare;

use nalgebra::{Rotation3, Unit, Vector3};

pub use config::{
    DeadbandConfig, LowPassConfig, MountingConfig, OrientationSource, ProcessingConfig,
    STANDARD_GRAVITY, TareConfig, ToolLoadConfig,
};
pub use tare::TareAccumulator;

use super::Wrench;
use super::frames::{WrenchTransform, rotate_wrench, unrotate_wrench};
use crate::kin::pose::rotation_from_abc;
use crate::signal::filter::FirstOrder;
use filter::deadband_wrench;

/// mm → m, for lever arms.
const M_PER_MM: f64 = 1e-3;

/// What went wrong in configuring or running the wrench path.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ProcessingError {
    /// A config key holds an unusable value (key relative to the processing section).
    #[error("processing config `{key}`: {reason}")]
    InvalidConfig {
        /// Key, relative to the processing section.
        key: &'static str,
        /// What is required.
        reason: &'static str,
    },
    /// Two keys that exclude each other are both given.
    #[error("processing config: `{first}` and `{second}` are both set; give at most one")]
    ConflictingKeys {
        /// The first key.
        first: &'static str,
        /// The second key.
        second: &'static str,
    },
    /// A per-cycle input (or the result) is NaN or infinite.
    #[error("non-finite {what}; sample not used")]
    NonFinite {
        /// Which input.
        what: &'static str,
    },
    /// `dt` is negative or not finite.
    #[error("dt = {dt} s must be finite and ≥ 0")]
    InvalidDt {
        /// The rejected step, s.
        dt: f64,
    },
}

/// One processed sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Processed {
    /// Reaction wrench on the tool, base axes, torque about the tool origin;
    /// after bias, gravity compensation, low-pass and deadband. N, N·m.
    pub base: Wrench,
    /// The same wrench in the current tool axes. N, N·m.
    pub tool: Wrench,
    /// Pressing force `F = −(base.force · n)`, N (positive when pressing).
    pub contact_force: f64,
}

/// The stateful wrench path (bias and filter state); see the module docs.
#[derive(Debug, Clone, PartialEq)]
pub struct WrenchProcessor {
    sensor_to_tool: WrenchTransform,
    /// `m·g` in the base frame, N.
    load_weight_base: Vector3<f64>,
    /// Load centre of gravity in the sensor frame, m.
    cog_sensor_m: Vector3<f64>,
    /// Sensor-frame bias, without the load's weight.
    bias: Wrench,
    low_pass: FirstOrder<Wrench>,
    deadband_force: f64,
    deadband_torque: f64,
    contact_direction: Unit<Vector3<f64>>,
}

impl WrenchProcessor {
    /// Validates `config` (errors name the key) and builds the processor with
    /// the configured initial bias and an empty filter.
    pub fn new(config: &ProcessingConfig) -> Result<Self, ProcessingError> {
        config.validate()?;
        let [nx, ny, nz] = config.unit_contact_direction()?;
        let [gx, gy, gz] = config.gravity;
        let [cx, cy, cz] = config.tool_load.cog;
        Ok(WrenchProcessor {
            sensor_to_tool: WrenchTransform::from_kuka(
                config.sensor_to_tool.translation,
                config.sensor_to_tool.abc,
            ),
            load_weight_base: Vector3::new(gx, gy, gz) * config.tool_load.mass,
            cog_sensor_m: Vector3::new(cx, cy, cz) * M_PER_MM,
            bias: Wrench::from(config.tare.bias),
            low_pass: FirstOrder::new(config.low_pass.time_constant_s()?),
            deadband_force: config.deadband.force,
            deadband_torque: config.deadband.torque,
            contact_direction: Unit::new_normalize(Vector3::new(nx, ny, nz)),
        })
    }

    /// Processes one raw sensor wrench (sensor frame, N and N·m) taken while the
    /// tool had orientation `robot_abc_deg` (`RIst` A B C), `dt` s after the
    /// previous call. See the module docs for the steps; on error the state is
    /// unchanged.
    pub fn process(
        &mut self,
        raw_sensor: Wrench,
        robot_abc_deg: [f64; 3],
        dt: f64,
    ) -> Result<Processed, ProcessingError> {
        let (out, filtered) = self.evaluate(raw_sensor, robot_abc_deg, dt)?;
        self.low_pass.accept(filtered);
        Ok(out)
    }

    /// What [`process`](Self::process) would return, without changing any
    /// state: the cycle checks its limits this way on telegrams that must not
    /// advance the filter (duplicates, stale IPOCs).
    pub fn peek(
        &self,
        raw_sensor: Wrench,
        robot_abc_deg: [f64; 3],
        dt: f64,
    ) -> Result<Processed, ProcessingError> {
        self.evaluate(raw_sensor, robot_abc_deg, dt)
            .map(|(out, _)| out)
    }

    fn evaluate(
        &self,
        raw_sensor: Wrench,
        robot_abc_deg: [f64; 3],
        dt: f64,
    ) -> Result<(Processed, Wrench), ProcessingError> {
        if !(dt.is_finite() && dt >= 0.0) {
            return Err(ProcessingError::InvalidDt { dt });
        }
        if !raw_sensor.is_finite() {
            return Err(ProcessingError::NonFinite { what: "raw_sensor" });
        }
        let [a, b, c] = robot_abc_deg;
        if !(a.is_finite() && b.is_finite() && c.is_finite()) {
            return Err(ProcessingError::NonFinite {
                what: "robot_abc_deg",
            });
        }
        // R_BT: tool-frame vectors → base frame.
        let r_bt = rotation_from_abc(a, b, c);
        let compensated = raw_sensor - self.bias - self.gravity_in_sensor(&r_bt);
        let tool = self.sensor_to_tool.to_parent(compensated);
        let filtered = self.low_pass.peek(rotate_wrench(&r_bt, tool), dt);
        let base = deadband_wrench(filtered, self.deadband_force, self.deadband_torque);
        let out = Processed {
            base,
            tool: unrotate_wrench(&r_bt, base),
            contact_force: -base.force.dot(&self.contact_direction),
        };
        // Finite inputs can still overflow (|F| > ~1e154 N squares to ∞ in the
        // deadband); such a sample must not reach the filter state either.
        let usable = filtered.is_finite()
            && out.tool.is_finite()
            && out.base.is_finite()
            && out.contact_force.is_finite();
        if !usable {
            return Err(ProcessingError::NonFinite {
                what: "processed wrench (overflow)",
            });
        }
        Ok((out, filtered))
    }

    /// Software tare: `mean_raw` (sensor frame) was averaged while the robot held
    /// orientation `robot_abc_deg` out of contact. The bias becomes
    /// `mean_raw − G_S(orientation)`, i.e. the sensor offset *without* the load's
    /// weight, so gravity compensation stays right after the robot reorients.
    /// (With `tool_load.mass = 0` the weight ends up in the bias and is only
    /// right in the tare orientation.) Resets the low-pass, whose history is in
    /// the old bias. On error nothing changes.
    pub fn tare(
        &mut self,
        mean_raw: Wrench,
        robot_abc_deg: [f64; 3],
    ) -> Result<(), ProcessingError> {
        if !mean_raw.is_finite() {
            return Err(ProcessingError::NonFinite { what: "mean_raw" });
        }
        let expected = self.expected_gravity_wrench(robot_abc_deg)?;
        let bias = mean_raw - expected;
        if !bias.is_finite() {
            return Err(ProcessingError::NonFinite { what: "tare bias" });
        }
        self.bias = bias;
        self.low_pass.reset();
        Ok(())
    }

    /// What the sensor reads from the tool load alone at orientation
    /// `robot_abc_deg`: force `(R_BT·R_TS)ᵀ·m·g` N and torque `r_cog × force`
    /// N·m about the sensor origin, sensor frame. Also what a sensor emulator
    /// should add to the contact wrench.
    pub(crate) fn expected_gravity_wrench(
        &self,
        robot_abc_deg: [f64; 3],
    ) -> Result<Wrench, ProcessingError> {
        let [a, b, c] = robot_abc_deg;
        if !(a.is_finite() && b.is_finite() && c.is_finite()) {
            return Err(ProcessingError::NonFinite {
                what: "robot_abc_deg",
            });
        }
        Ok(self.gravity_in_sensor(&rotation_from_abc(a, b, c)))
    }

    /// The load's wrench in the sensor frame for tool orientation `r_bt` (R_BT).
    fn gravity_in_sensor(&self, r_bt: &Rotation3<f64>) -> Wrench {
        let weight_tool = r_bt.inverse_transform_vector(&self.load_weight_base);
        let force = self
            .sensor_to_tool
            .rotation()
            .inverse_transform_vector(&weight_tool);
        Wrench {
            force,
            torque: self.cog_sensor_m.cross(&force),
        }
    }

    /// The current sensor-frame bias (N, N·m).
    pub fn bias(&self) -> Wrench {
        self.bias
    }

    /// Replace the bias (e.g. restore a stored one); resets the low-pass.
    /// Non-finite values are refused.
    pub(crate) fn set_bias(&mut self, bias: Wrench) -> Result<(), ProcessingError> {
        if !bias.is_finite() {
            return Err(ProcessingError::NonFinite { what: "bias" });
        }
        self.bias = bias;
        self.low_pass.reset();
        Ok(())
    }

    /// The unit contact direction `n` in the base frame.
    pub fn contact_direction(&self) -> Vector3<f64> {
        self.contact_direction.into_inner()
    }
}

#[cfg(test)]
mod tests;
