//! Where the cycle thread gets its wrench: nothing (law `none`), the RDT
//! sensor client's lock-free hand-over, or a virtual environment evaluated on
//! the answered telegram's own `RIst` (`serve --virtual-environment`,
//! `sim::virtual_env`). Reading never blocks or allocates.

use std::net::SocketAddr;
use std::time::Duration;

use crate::config::SensorSection;
use crate::cycle::SensorInput;
use crate::cycle::endpoint::Pending;
use crate::ft::SampleRecord;
use crate::ft::health::{HealthConfig, HealthSnapshot, UsabilityPolicy};
use crate::ft::rdt::Calibration;
use crate::gateway::sensor::{SensorClient, SensorConfig, SensorError, SensorHandle};
use crate::time::{Mono, Nanos};

/// The cycle's view of the sensor.
pub enum SensorSource {
    /// No sensor configured.
    None,
    /// An ATI RDT sensor behind the client thread.
    Rdt(SensorHandle),
    /// No sensor: the wrench of a virtual environment at the telegram's pose.
    Virtual(Box<crate::sim::virtual_env::VirtualSensor>),
}

impl SensorSource {
    /// This cycle's contribution: the mean of the samples since the previous
    /// cycle (or the newest sample when none arrived), with its usability.
    /// A virtual environment has no reading without a telegram: see [`read_for`](Self::read_for).
    pub fn read(&mut self, now: Mono) -> (SensorInput, Option<HealthSnapshot>) {
        match self {
            SensorSource::None | SensorSource::Virtual(_) => (SensorInput::NONE, None),
            SensorSource::Rdt(h) => {
                let r = h.read(now);
                let wrench = r.mean.or(r.latest.map(|s| s.wrench));
                (
                    SensorInput {
                        wrench,
                        samples: r.count,
                        usable: r.usable,
                    },
                    Some(r.health),
                )
            }
        }
    }

    /// This cycle's contribution for the telegram about to be answered
    /// (`pending`, from the endpoint's sensor-read point): the virtual environment
    /// is evaluated on that telegram's `RIst`; the other sources read as
    /// [`read`](Self::read).
    pub fn read_for(
        &mut self,
        now: Mono,
        pending: Option<&Pending>,
    ) -> (SensorInput, Option<HealthSnapshot>) {
        match (self, pending) {
            (SensorSource::Virtual(v), Some(p)) => (v.sense(&p.state, p.start_pose), None),
            (s, _) => s.read(now),
        }
    }

    /// A new RSI session was confirmed: have the sensor task re-send the start command at
    /// once instead of waiting for its backoff. Allocation-free; call once per session.
    pub fn request_restart(&self) {
        if let SensorSource::Rdt(h) = self {
            h.request_restart();
        }
    }
}

/// Starts the sensor client for `[sensor]` at `address` as a task on `runtime`;
/// `recorder` receives every decoded record (see [`SensorClient::start`]).
pub fn start(
    address: SocketAddr,
    s: &SensorSection,
    runtime: &tokio::runtime::Handle,
    recorder: Option<rtrb::Producer<SampleRecord>>,
) -> Result<(SensorClient, SensorHandle), SensorError> {
    let calibration = Calibration {
        counts_per_force: s.counts_per_force,
        counts_per_torque: s.counts_per_torque,
    };
    let policy = UsabilityPolicy {
        model: s.model,
        stale_after_ns: Nanos::from_duration(s.stale_after),
        ..UsabilityPolicy::default()
    };
    let config = SensorConfig {
        calibration,
        health: HealthConfig {
            policy,
            ..HealthConfig::default()
        },
        hardware_bias: s.hardware_bias,
        // The backoff cap stays at most max_hold / 4, so a sensor that comes back is asked
        // to stream again long before the cycle gives up on it.
        max_hold: Some(s.max_hold),
        // The tare is taken by the cycle (`sensor.processing.tare`), which knows
        // the robot's orientation and so keeps the tool's weight out of the bias.
        tare_samples: 0,
        startup_timeout: Duration::from_secs(2),
        ..SensorConfig::new(address)
    };
    SensorClient::start(config, runtime, recorder)
}
