//! Force/torque sensing: the ATI RDT wire codec and stream-health tracking,
//! the wrench type, KUKA pose convention, frames and the sans-IO
//! wrench-processing path (bias, gravity, frames, filter, deadband).
//!
//! Nothing here touches a socket or a clock: samples, orientations and `dt`
//! come in as arguments, so the same code runs behind the real sensor thread
//! and inside the lockstep simulation.

pub mod calibration;
pub mod client;
pub mod frames;
pub mod health;

pub mod processing;
pub mod rdt;
mod wrench;

pub use client::SampleRecord;
pub use wrench::Wrench;

use crate::time::Mono;

/// One decoded RDT record with the time it arrived (monotonic ns), converted to N / N·m
/// (after the software tare, when a client applies one).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sample {
    /// Arrival time on the monotonic gateway clock.
    pub t_ns: Mono,
    /// Position in the current request's stream (starts at 1).
    pub rdt_sequence: u32,
    /// The sensor's internal sample number (7000/s, not reset by requests).
    pub ft_sequence: u32,
    /// The raw status word of the record.
    pub status: u32,
    /// The measured wrench, sensor frame.
    pub wrench: Wrench,
}
