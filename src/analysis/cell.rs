//! The robot cell the analysis assumes: environment stiffness and robot model (eq. 9, 10).
//!
//! Read from the gateway config's `[cell]` section; a scenario's `[robot]` and
//! `[environment]` describe the same cell ([`crate::sim::scenario::Scenario::cell`]).
//! [`CellModel::PAPER`] is the one definition of the paper's cell: every default
//! (the analysis, the simulated robot and environment) starts from it. Durations are
//! strings (`"36ms"`, see [`crate::units::duration`]). Unknown keys are errors so a typo cannot
//! silently fall back to the paper's cell.

use serde::{Deserialize, Serialize};

/// The robot cell: environment and robot model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CellModel {
    /// `cell.stiffness`: environment stiffness `c_E`, N/mm (paper: 82).
    #[serde(rename = "stiffness")]
    pub c_e: f64,
    /// `cell.time_constant`: robot time constant `T_Rob`, s (paper: 0.5).
    #[serde(rename = "time_constant", with = "crate::units::duration::seconds")]
    pub t_rob: f64,
    /// `cell.dead_time`: robot dead time `T_d`, s (paper: 36 ms).
    #[serde(rename = "dead_time", with = "crate::units::duration::seconds")]
    pub t_d: f64,
    /// `cell.cycle`: interpolation cycle `h`, s (KR C2: 12 ms).
    #[serde(with = "crate::units::duration::seconds")]
    pub cycle: f64,
}

impl CellModel {
    /// The paper's cell: c_E = 82 N/mm (wrist and robot compliance included),
    /// T_Rob = 0.5 s, T_d = 36 ms (3 cycles), h = 12 ms (KR C2).
    pub const PAPER: CellModel = CellModel {
        c_e: 82.0,
        t_rob: 0.5,
        t_d: 0.036,
        cycle: 0.012,
    };
}

impl Default for CellModel {
    fn default() -> Self {
        Self::PAPER
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn toml_keys_durations_and_defaults() {
        let c: CellModel =
            toml::from_str("stiffness = 40.0\ntime_constant = \"250ms\"\ndead_time = \"24ms\"")
                .unwrap();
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
        // One duration rule: a bare number is refused with a hint.
        let e = toml::from_str::<CellModel>("time_constant = 0.5").unwrap_err();
        assert!(e.to_string().contains("\"0.5s\""), "{e}");
    }

    #[test]
    fn round_trips_through_toml() {
        let c = CellModel::default();
        let s = toml::to_string(&c).unwrap();
        assert!(s.contains("dead_time = \"36ms\""), "{s}");
        assert_eq!(toml::from_str::<CellModel>(&s).unwrap(), c);
    }
}
