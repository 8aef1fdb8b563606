//! Force/torque sensing: the wrench type, KUKA pose convention, frames and the
//! sans-IO wrench-processing path (bias, gravity, frames, filter, deadband).
//!
//! Nothing here touches a socket or a clock: samples, orientations and `dt`
//! come in as arguments, so the same code runs behind the real sensor thread
//! and inside the lockstep simulation.

pub mod frames;
pub mod pose;
pub mod processing;
mod wrench;

pub use wrench::Wrench;
