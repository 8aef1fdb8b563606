//! Force-control core: the laws of Winkler & Suchý (implicit stiffness, damping, impedance)
//! and the explicit P / I controllers they compare with, plus filters, trajectory
//! generation, contact-based gain switching, the lead-compensated approach (`approach`),
//! surface tracking with rate feed-forward (`tracking`),
//! setpoint schedules and safety limits.
//!
//! Pure: every law is a plain struct stepped with an explicit `dt`; nothing here reads a
//! clock, touches I/O or allocates in `step`. Corrections are ABSOLUTE offsets from the
//! pose at RSI start (mm, deg); the gateway converts to relative mode if configured.

pub mod approach;
pub mod axis;
pub mod config;
pub mod contact;
pub mod controller;
pub mod damping;
pub mod error;
pub mod explicit_i;
pub mod explicit_p;

pub mod impedance;
pub mod limits;
pub mod schedule;
pub mod stiffness;
pub mod task_space;
pub mod torque;
pub mod tracking;
pub mod trajectory;

pub use config::{
    AdaptationConfig, ApproachConfig, AxisLimitsConfig, ControlConfig, DampingConfig,
    ExplicitIConfig, ExplicitPConfig, GainSwitchingConfig, IdentificationConfig, ImpedanceConfig,
    LandingMode, LawKind, LimitsConfig, MoveShape, SchedulePoint, SetpointMeaning, StiffnessConfig,
    TaskFrame, TorqueConfig, TrajectoryConfig, TurnAbout,
};
pub use controller::{ControlInput, ControlOutput, Controller, TaskInput};
pub use error::ControlError;
pub use task_space::TaskSpace;
pub use tracking::TrackingConfig;
