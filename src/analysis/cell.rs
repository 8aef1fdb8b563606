//! The robot cell the analysis assumes: environment stiffness and robot model (eq. 9, 10).
//!
//! Read from the gateway config's `[cell]` section. Durations follow the control section's
//! convention (humantime strings such as `"36ms"`), but a bare number of seconds is accepted
//! too, because `time_constant = 0.5` is how the paper states it. Unknown keys are errors so
//! a typo cannot silently fall back to the paper's cell.

use serde::{Deserialize, Serialize};

/// The robot cell: environment and robot model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CellModel {
    /// `cell.stiffness`: environment stiffness `c_E`, N/mm (paper: 82).
    #[serde(rename = "stiffness")]
    pub c_e: f64,
    /// `cell.time_constant`: robot time constant `T_Rob`, s (paper: 0.5).
    #[serde(rename = "time_constant", with = "super::duration")]
    pub t_rob: f64,
    /// `cell.dead_time`: robot dead time `T_d`, s (paper: 36 ms).
    #[serde(rename = "dead_time", with = "super::duration")]
    pub t_d: f64,
    /// `cell.cycle`: interpolation cycle `h`, s (KR C2: 12 ms).
    #[serde(with = "super::duration")]
    pub cycle: f64,
}

impl Default for CellModel {
    fn default() -> Self {
        Self {
            c_e: 82.0,
            t_rob: 0.5,
            t_d: 0.036,
            cycle: 0.012,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn toml_keys_strings_numbers_and_defaults() {
        let c: CellModel =
            toml::from_str("stiffness = 40.0\ntime_constant = 0.25\ndead_time = \"24ms\"").unwrap();
        assert_eq!(c.c_e, 40.0);
        assert_eq!(c.t_rob, 0.25);
        assert!((c.t_d - 0.024).abs() < 1e-15);
        assert_eq!(c.cycle, 0.012);
        let c: CellModel = toml::from_str("cycle = \"4ms\"\ntime_constant = \"500ms\"").unwrap();
        assert!((c.cycle - 0.004).abs() < 1e-15 && (c.t_rob - 0.5).abs() < 1e-15);
        let d: CellModel = toml::from_str("").unwrap();
        assert_eq!(d, CellModel::default());
    }

    #[test]
    fn unknown_keys_and_bad_durations_are_errors() {
        let e = toml::from_str::<CellModel>("stifness = 82.0").unwrap_err();
        assert!(e.to_string().contains("stifness"), "{e}");
        let e = toml::from_str::<CellModel>("dead_time = \"36 parsecs\"").unwrap_err();
        assert!(e.to_string().contains("36 parsecs"), "{e}");
        assert!(toml::from_str::<CellModel>("cycle = -0.012").is_err());
    }

    #[test]
    fn round_trips_through_toml() {
        let c = CellModel::default();
        let s = toml::to_string(&c).unwrap();
        assert!(s.contains("dead_time = \"36ms\""), "{s}");
        assert_eq!(toml::from_str::<CellModel>(&s).unwrap(), c);
    }
}
