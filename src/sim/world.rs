//! One simulated world shared by the mock controller and the sensor: the
//! robot pose (from the mock's plant) drives the environment, and the sensor
//! model turns the contact force into what the sensor would measure in its
//! own frame — the reaction on the tool plus the tool's weight, offset and
//! noise. The gateway must undo all of it (frames, gravity, tare) to see F.
//!
//! Contact acts at the tool origin (TCP): the reaction is `−F·n` in the base
//! frame with no moment about the TCP — or, with a flat tool face
//! ([`World::with_face_radius`], a scenario's `[tool] face_radius`), a disc on
//! the surface that also carries a moment about the TCP when it is not aligned
//! with the surface ([`crate::sim::environment::face_contact`]). Sans-IO.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::cycle::SensorInput;
use crate::ft::Wrench;
use crate::ft::frames::WrenchTransform;
use crate::ft::processing::{ProcessingConfig, ProcessingError, WrenchProcessor};
use crate::sim::environment::{Environment, EnvironmentParams};
use crate::sim::noise::Gaussian;

/// `[sensor]` of a scenario: what the simulated sensor adds to the truth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorModelParams {
    /// Gaussian noise per sample on each force channel, N (σ).
    pub noise_force: f64,
    /// Gaussian noise per sample on each torque channel, N·m (σ).
    pub noise_torque: f64,
    /// Constant offset of the raw reading (Fx..Tz), sensor frame.
    pub offset: [f64; 6],
    /// Samples per controller cycle (RDT rate × cycle); the gateway averages them.
    pub samples_per_cycle: u32,
    /// Seed of the noise.
    pub seed: u64,
    /// Sensor mounting, tool load, tare, filter, deadband — the gateway uses the
    /// same section (`[sensor.processing]`), so compensation matches the truth.
    pub processing: ProcessingConfig,
}

impl Default for SensorModelParams {
    fn default() -> Self {
        Self {
            noise_force: 0.0,
            noise_torque: 0.0,
            offset: [0.0; 6],
            samples_per_cycle: 12,
            seed: 1,
            processing: ProcessingConfig::default(),
        }
    }
}

/// The world: environment + sensor model.
pub struct World {
    env: Environment,
    mounting: WrenchTransform,
    gravity: WrenchProcessor,
    params: SensorModelParams,
    noise: Gaussian,
    last_force: f64,
    /// Radius of the flat tool face, mm (0: point contact).
    face_radius: f64,
    /// The contact's moment on the tool about the TCP at the last `sense`, base frame, N·m.
    last_torque: [f64; 3],
}

impl World {
    /// A world seen from the robot's start pose along `n`.
    pub fn new(
        env: EnvironmentParams,
        sensor: SensorModelParams,
        n: [f64; 3],
        start_pose: [f64; 6],
    ) -> Result<Self, ProcessingError> {
        let mut processing = sensor.processing.clone();
        processing.contact_direction = n;
        let p = &processing.sensor_to_tool;
        Ok(Self {
            env: Environment::new(env, n, [start_pose[0], start_pose[1], start_pose[2]]),
            mounting: WrenchTransform::from_kuka(p.translation, p.abc),
            gravity: WrenchProcessor::new(&processing)?,
            noise: Gaussian::new(sensor.seed),
            params: sensor,
            last_force: 0.0,
            face_radius: 0.0,
            last_torque: [0.0; 3],
        })
    }

    /// A flat tool face of radius `r` mm perpendicular to the tool's Z axis,
    /// centred on the TCP (0: point contact, the default).
    pub fn with_face_radius(mut self, r: f64) -> Self {
        self.face_radius = if r.is_finite() && r > 0.0 { r } else { 0.0 };
        self
    }

    /// The tool's Z axis in the base frame at `pose` (the face's normal).
    fn face_normal(pose: [f64; 6]) -> [f64; 3] {
        let r = crate::kin::pose::rotation_from_abc(pose[3], pose[4], pose[5]);
        let z = r * Vector3::z();
        [z.x, z.y, z.z]
    }

    /// The angle between the tool face (perpendicular to the tool's Z axis) at
    /// `pose` and the surface under the TCP, deg; `None` without a surface there.
    pub fn misalignment(&self, pose: [f64; 6]) -> Option<f64> {
        self.env
            .face_misalignment([pose[0], pose[1], pose[2]], Self::face_normal(pose))
    }

    /// The contact's true moment on the tool about the TCP at the last
    /// `sense`, base frame, N·m (zero for point contact).
    pub fn true_torque(&self) -> [f64; 3] {
        self.last_torque
    }

    /// True pressing force at the last `sense`, N.
    pub fn true_force(&self) -> f64 {
        self.last_force
    }

    /// Measures the environment from `start_pose` from now on (see
    /// [`Environment::rebase`]); allocation-free.
    pub fn rebase(&mut self, start_pose: [f64; 6]) {
        self.env
            .rebase([start_pose[0], start_pose[1], start_pose[2]]);
    }

    /// The pose the environment is measured from (X Y Z, mm).
    pub fn start(&self) -> [f64; 3] {
        self.env.start()
    }

    /// Tool position along n from the start pose, mm.
    pub fn position(&self, pose: [f64; 6]) -> f64 {
        self.env.position([pose[0], pose[1], pose[2]])
    }

    /// The raw sensor-frame wrench (noise-free) for a pressing force `f` at `pose`.
    pub fn raw_wrench(&self, f: f64, pose: [f64; 6]) -> Wrench {
        self.raw_wrench_with(f, [0.0; 3], pose)
    }

    /// [`raw_wrench`](Self::raw_wrench) with a tangential friction force
    /// `friction` (base frame, N) on the tool as well.
    pub fn raw_wrench_with(&self, f: f64, friction: [f64; 3], pose: [f64; 6]) -> Wrench {
        self.raw_wrench_full(f, friction, [0.0; 3], pose)
    }

    /// [`raw_wrench_with`](Self::raw_wrench_with) with a moment `torque` of the
    /// contact on the tool about the TCP (base frame, N·m) as well.
    pub fn raw_wrench_full(
        &self,
        f: f64,
        friction: [f64; 3],
        torque: [f64; 3],
        pose: [f64; 6],
    ) -> Wrench {
        let n = self.env.direction();
        let reaction_base = Vector3::new(
            -f * n[0] + friction[0],
            -f * n[1] + friction[1],
            -f * n[2] + friction[2],
        );
        let [a, b, c] = self
            .params
            .processing
            .tool_abc(Some([pose[3], pose[4], pose[5]]));
        let r_bt = self.gravity.tool_rotation([a, b, c]);
        let f_tool = r_bt.inverse() * reaction_base;
        // Tool frame: force at the TCP, no moment about it. Into the sensor
        // frame (child of the tool): f_s = Rᵀ·f_t, τ_s = −Rᵀ·(p × f_t).
        let r_ts = self.mounting.rotation().inverse();
        let p = self.mounting.origin_m();
        let mut contact = Wrench {
            force: r_ts * f_tool,
            torque: -(r_ts * p.cross(&f_tool)),
        };
        if torque != [0.0; 3] {
            contact.torque += r_ts * (r_bt.inverse() * Vector3::from(torque));
        }
        let weight = self
            .gravity
            .expected_gravity_wrench([pose[3], pose[4], pose[5]])
            .unwrap_or(Wrench::ZERO);
        contact + weight + Wrench::from(self.params.offset)
    }

    /// Advances the world to `pose` after `dt`; returns the noise-free raw
    /// sensor-frame wrench (for the RDT emulator, which adds its own noise).
    pub fn update(&mut self, pose: [f64; 6], dt: f64) -> Wrench {
        let xyz = [pose[0], pose[1], pose[2]];
        if self.face_radius > 0.0 {
            let face = Some((Self::face_normal(pose), self.face_radius));
            let (f, torque) = self.env.force_face(xyz, dt, face);
            self.last_force = f;
            self.last_torque = torque;
            return self.raw_wrench_full(f, self.env.friction(), torque, pose);
        }
        let f = self.env.force(xyz, dt);
        self.last_force = f;
        self.raw_wrench_with(f, self.env.friction(), pose)
    }

    /// Advances the world to `pose` after `dt` and returns what the gateway's
    /// sensor path would deliver this cycle: the mean of the cycle's samples.
    pub fn sense(&mut self, pose: [f64; 6], dt: f64) -> SensorInput {
        let truth = self.update(pose, dt);
        let n = self.params.samples_per_cycle.max(1);
        let mut mean = truth;
        if self.params.noise_force > 0.0 || self.params.noise_torque > 0.0 {
            let mut sum = [0.0; 6];
            for _ in 0..n {
                for (i, s) in sum.iter_mut().enumerate() {
                    let sigma = if i < 3 {
                        self.params.noise_force
                    } else {
                        self.params.noise_torque
                    };
                    *s += sigma * self.noise.normal();
                }
            }
            mean = truth + Wrench::from(sum.map(|v| v / f64::from(n)));
        }
        SensorInput {
            wrench: Some(mean),
            samples: n,
            usable: true,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ft::processing::ToolLoadConfig;

    #[test]
    fn gateway_processing_recovers_the_true_force_through_frames_and_gravity() {
        let mut sensor = SensorModelParams::default();
        sensor.processing.tool_load = ToolLoadConfig {
            mass: 2.0,
            cog: [5.0, -3.0, 60.0],
        };
        sensor.processing.sensor_to_tool.translation = [0.0, 0.0, 80.0];
        sensor.processing.sensor_to_tool.abc = [30.0, 0.0, 0.0];
        let env = EnvironmentParams {
            stiffness: 82.0,
            surface: 0.0,
            damping: 0.0,
            ..Default::default()
        };
        sensor.processing.orientation = crate::ft::processing::OrientationSource::Robot;
        let start = [500.0, 0.0, 800.0, 10.0, 20.0, 170.0];
        let n = [0.0, 0.0, -1.0];
        let mut world = World::new(env, sensor.clone(), n, start).unwrap();
        let mut processing = sensor.processing.clone();
        processing.contact_direction = n;
        let mut gw = WrenchProcessor::new(&processing).unwrap();
        // 0.5 mm into the surface: 41 N.
        let pose = [500.0, 0.0, 799.5, 10.0, 20.0, 170.0];
        let input = world.sense(pose, 0.012);
        assert!((world.true_force() - 41.0).abs() < 1e-9);
        let p = gw
            .process(input.wrench.unwrap(), [10.0, 20.0, 170.0], 0.012)
            .unwrap();
        assert!((p.contact_force - 41.0).abs() < 1e-9, "{}", p.contact_force);
    }
}
