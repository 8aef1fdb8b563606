//! Simulation models (sans-IO): the robot plant, the mock controller's logic,
//! the contact environment, the sensor emulator and model, one shared world,
//! scenarios, lockstep experiments and the deterministic link faults between
//! the mock controller and the gateway.

pub mod commissioning;
pub mod commissioning_move;
pub mod environment;
pub mod experiment;
pub mod ft_device;
pub mod link;
pub mod lockstep;
pub mod mock_krc;
pub mod noise;
pub mod payload;
pub mod plant;
pub mod scenario;
pub mod virtual_env;
pub mod world;
