//! The contact environment of the paper (eq. 10): a spring surface along the
//! contact direction `n`, `F = c_E·(X − X_E)` for `X > X_E`, else 0, with
//! an optional damper (`F += d_E·Ẋ` while in contact, never pulling: F ≥ 0).
//!
//! `X` is the tool position along `n` measured from the pose at RSI start, so
//! `surface = 0` means "in contact at start" and `surface = 5` means the
//! surface is 5 mm ahead along `n`. Sans-IO; `dt` comes in.

use serde::{Deserialize, Serialize};

/// `[environment]` of a scenario.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvironmentParams {
    /// `c_E`, N/mm (paper: 82 N/mm, including robot and sensor compliance).
    pub stiffness: f64,
    /// `X_E`: surface position along n from the start pose, mm.
    pub surface: f64,
    /// Optional contact damping `d_E`, N·s/mm.
    pub damping: f64,
}

impl Default for EnvironmentParams {
    fn default() -> Self {
        Self {
            stiffness: crate::analysis::CellModel::PAPER.c_e,
            surface: 0.0,
            damping: 0.0,
        }
    }
}

/// The environment's state (for the damper's velocity).
#[derive(Debug, Clone)]
pub struct Environment {
    p: EnvironmentParams,
    n: [f64; 3],
    start: [f64; 3],
    prev_x: Option<f64>,
}

impl Environment {
    /// An environment seen from `start` (X Y Z, mm) along unit `n`.
    pub fn new(p: EnvironmentParams, n: [f64; 3], start: [f64; 3]) -> Self {
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        let n = if len > 0.0 {
            [n[0] / len, n[1] / len, n[2] / len]
        } else {
            [0.0, 0.0, -1.0]
        };
        Self {
            p,
            n,
            start,
            prev_x: None,
        }
    }

    /// Tool position along n from the start pose, mm.
    pub fn position(&self, xyz: [f64; 3]) -> f64 {
        (0..3).map(|i| (xyz[i] - self.start[i]) * self.n[i]).sum()
    }

    /// The contact direction (unit).
    pub fn direction(&self) -> [f64; 3] {
        self.n
    }

    /// Measures from `start` (X Y Z, mm) from now on (a new session's start
    /// pose); the damper forgets the previous position.
    pub fn rebase(&mut self, start: [f64; 3]) {
        self.start = start;
        self.prev_x = None;
    }

    /// The pose positions are measured from (X Y Z, mm).
    pub fn start(&self) -> [f64; 3] {
        self.start
    }

    /// Pressing force F ≥ 0 at the tool position `xyz` after a step of `dt`.
    pub fn force(&mut self, xyz: [f64; 3], dt: f64) -> f64 {
        let x = self.position(xyz);
        let v = match self.prev_x {
            Some(px) if dt > 0.0 => (x - px) / dt,
            _ => 0.0,
        };
        self.prev_x = Some(x);
        let pen = x - self.p.surface;
        if pen <= 0.0 {
            return 0.0;
        }
        (self.p.stiffness * pen + self.p.damping * v).max(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spring_of_eq_10() {
        let p = EnvironmentParams {
            stiffness: 82.0,
            surface: 2.0,
            damping: 0.0,
        };
        let mut e = Environment::new(p, [0.0, 0.0, -1.0], [0.0, 0.0, 100.0]);
        // 1 mm down: still 1 mm short of the surface.
        assert_eq!(e.force([0.0, 0.0, 99.0], 0.012), 0.0);
        // 2.5 mm down: 0.5 mm into it.
        assert!((e.force([0.0, 0.0, 97.5], 0.012) - 41.0).abs() < 1e-12);
    }

    #[test]
    fn damper_never_pulls() {
        let p = EnvironmentParams {
            stiffness: 10.0,
            surface: 0.0,
            damping: 100.0,
        };
        let mut e = Environment::new(p, [1.0, 0.0, 0.0], [0.0; 3]);
        e.force([1.0, 0.0, 0.0], 0.01);
        // Withdrawing fast: the damper would pull; contact force stays ≥ 0.
        assert_eq!(e.force([0.5, 0.0, 0.0], 0.01), 0.0);
    }
}
