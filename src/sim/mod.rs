//! Simulation models (sans-IO): the robot plant, the mock controller's
//! logic, and (later) the environment and sensor emulator.

pub mod ft_device;
pub mod mock_krc;
pub mod plant;
