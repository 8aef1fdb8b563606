//! Why a controller could not be built from its configuration.

use thiserror::Error;

/// Configuration errors; each names the dotted config key so a user can find it.
#[derive(Debug, Error, PartialEq)]
pub enum ControlError {
    /// A numeric parameter is out of range or not finite.
    #[error("{key} = {}: {why}", crate::units::value(key, *value))]
    Invalid {
        /// Dotted key, e.g. `control.damping.d`.
        key: &'static str,
        /// The rejected value.
        value: f64,
        /// What is allowed.
        why: &'static str,
    },
    /// A schedule entry is out of order or not finite.
    #[error("control.schedule[{index}].{field} = {}: {why}", crate::units::value(field, *value))]
    Schedule {
        /// Index of the entry in `control.schedule`.
        index: usize,
        /// `at` or `setpoint`.
        field: &'static str,
        /// The rejected value.
        value: f64,
        /// What is allowed.
        why: &'static str,
    },
    /// An error inside `control.per_axis.<axis>` (the inner key names the section).
    #[error("control.per_axis.{axis}: {error}")]
    PerAxis {
        /// Axis name (X Y Z A B C).
        axis: &'static str,
        /// The error of that axis's parameters.
        error: Box<ControlError>,
    },
    /// A structural problem (e.g. no axis selected).
    #[error("{key}: {why}")]
    Structure {
        /// Dotted key.
        key: &'static str,
        /// What is wrong.
        why: &'static str,
    },
}

/// Checks `ok` for a finite `value`; the error names `key`.
pub(crate) fn require(
    key: &'static str,
    value: f64,
    ok: bool,
    why: &'static str,
) -> Result<(), ControlError> {
    if value.is_finite() && ok {
        Ok(())
    } else {
        Err(ControlError::Invalid { key, value, why })
    }
}
