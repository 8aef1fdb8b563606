//! The operating-system layer shared by the production runtime (`gateway`) and
//! the test and commissioning tools (`harness`): the process's monotonic clock,
//! absolute-deadline sleeps, readiness polling, real-time system calls (the one
//! module with `unsafe`) and lock-free hand-over cells. Sans-IO modules never
//! use it; they receive `now` as an argument.

pub mod clock;
pub mod fs;
pub mod handover;
pub mod shutdown;
pub mod state_file;
pub mod sys;
