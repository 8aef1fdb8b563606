//! Online identification of the cell (issue 12): the robot's lag `T_Rob` and dead
//! time `T_d` (eq. 9) from the commands sent against the positions reported (`RIst`),
//! and the environment stiffness `c_E` (eq. 10) from force against position in
//! contact.
//!
//! Sans-IO and allocation free: one [`Sample`] per answered telegram in, an
//! [`CellEstimate`] out. The same estimator runs inside the cycle (lockstep
//! experiments and the adaptive gains) and, fed cycle records through
//! `cycle::record_estimator::RecordEstimator`, on the control plane of `serve`
//! and in `forcegate identify`.

pub mod direction;
pub mod lag;
pub mod payload;
pub mod stiffness;

pub use lag::{LagEstimate, LagEstimator};
pub use stiffness::{StiffnessEstimate, StiffnessEstimator};

use serde::Serialize;

use crate::control::IdentificationConfig;

/// One cycle's data along the contact direction n.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Controller cycles since the session's first telegram (gaps detected from it).
    pub cycle_index: u64,
    /// Actual position along n from the start pose (`RIst`), mm.
    pub position: f64,
    /// The absolute correction along n sent in reply to this telegram, mm.
    pub command: f64,
    /// Pressing force F along n, N.
    pub force: f64,
    /// Whether `force` is a usable measurement.
    pub force_usable: bool,
    /// The tool's position perpendicular to n from the start pose (`RIst` X Y Z),
    /// mm. While it moves along the surface faster than
    /// `control::tracking::MOVING_SPEED` (1 mm/s) the stiffness fit
    /// takes no sample and restarts: the surface under the tool moves (a slope, a
    /// curve), `X_E` is not one constant and `F` against `X` no line — on a 20 N/mm
    /// pad rising 5° it read 17.3 ± 0.3 N/mm. The value trusted before stays.
    pub tangential: [f64; 3],
}

impl Sample {
    /// The sample of one cycle from the pose `offset` from the start pose (X Y Z A B
    /// C, mm and deg) and the unit direction `n` (`ident::direction`): the position
    /// along n and the translation perpendicular to it.
    pub fn along(
        n: &[f64; 6],
        cycle_index: u64,
        offset: &[f64; 6],
        command: f64,
        force: f64,
        force_usable: bool,
    ) -> Self {
        let position: f64 = (0..6).map(|i| offset[i] * n[i]).sum();
        let along_xyz: f64 = (0..3).map(|i| offset[i] * n[i]).sum();
        Self {
            cycle_index,
            position,
            command,
            force,
            force_usable,
            tangential: std::array::from_fn(|i| offset[i] - along_xyz * n[i]),
        }
    }
}

/// A value with its standard deviation, and whether the data in memory still
/// support it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Estimated {
    /// The estimate.
    pub value: f64,
    /// One standard deviation.
    pub std: f64,
    /// `None`: identified, the data in memory support it now. `Some(t)`: **held**,
    /// the last value the data supported, at `t` (s of the session, from its first
    /// telegram; a held value may come from an earlier session): since then there
    /// was no excitation (a press standing still, free space) to tell a new one.
    pub held_since: Option<f64>,
}

impl Estimated {
    /// `"81.99 ± 0.02 N/mm"` (identified) or `"… (held since t = 21.3 s)"`, the
    /// value and std times `scale` with `decimals` decimals.
    /// (A std too small for `decimals` is shown with one significant digit.)
    pub fn describe(&self, scale: f64, decimals: usize, unit: &str) -> String {
        let std = self.std * scale;
        let tiny = 0.5 * 10f64.powi(-i32::try_from(decimals).unwrap_or(0));
        let std = if std > 0.0 && std < tiny {
            format!("{std:.0e}")
        } else {
            format!("{std:.decimals$}")
        };
        let v = format!("{:.decimals$} ± {std} {unit}", self.value * scale);
        match self.held_since {
            None => v,
            Some(t) => format!("{v} (held since t = {t:.1} s)"),
        }
    }

    /// `"identified"`, `"held"` (see [`held_since`](Self::held_since)).
    pub fn status(&self) -> &'static str {
        if self.held_since.is_some() {
            "held"
        } else {
            "identified"
        }
    }
}

/// [`Estimated::describe`], or `"not identified"`.
pub fn describe(e: Option<Estimated>, scale: f64, decimals: usize, unit: &str) -> String {
    e.map_or_else(
        || "not identified".into(),
        |e| e.describe(scale, decimals, unit),
    )
}

/// The status word of an estimate: `identified`, `held` or `not identified`.
pub fn status(e: Option<Estimated>) -> &'static str {
    e.map_or("not identified", |e| e.status())
}

/// What the cell looks like so far. `None`: not (yet) identified with confidence;
/// a value is held (see [`Estimated::held_since`]) while the data cannot support a
/// new one.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct CellEstimate {
    /// `T_Rob`, s.
    pub time_constant: Option<Estimated>,
    /// `T_d`, s.
    pub dead_time: Option<Estimated>,
    /// Whole cycles of `T_d`, and how much better than the next-best cycle it fits
    /// (ratio of residuals).
    pub delay_cycles: Option<usize>,
    /// Ratio of the second-best dead time's residual to the best one's.
    pub delay_ratio: Option<f64>,
    /// `c_E`, N/mm.
    pub stiffness: Option<Estimated>,
    /// `X_E`, mm along n from the start pose, of the last trusted stiffness fit.
    pub surface: Option<f64>,
    /// Cycles by which the force lags `RIst` (the alignment the stiffness fit chose).
    pub force_lag_cycles: Option<usize>,
    /// Samples behind the lag fit (effective, weighted).
    pub lag_samples: f64,
    /// Samples behind the stiffness fit (effective, weighted).
    pub contact_samples: f64,
}

impl CellEstimate {
    /// `(c_E, T_Rob, T_d)` with each unidentified value taken from the prior.
    pub fn values_or(&self, c_e: f64, t_rob: f64, t_d: f64) -> (f64, f64, f64) {
        (
            self.stiffness.map_or(c_e, |e| e.value),
            self.time_constant.map_or(t_rob, |e| e.value),
            self.dead_time.map_or(t_d, |e| e.value),
        )
    }
}

/// Whether a new trusted lag fit replaces the trusted one: unless it is less precise
/// and agrees with it (`T_Rob` and `T_d` within 2σ of both, the same whole cycles).
fn lag_replaces(new: &LagEstimate, old: &LagEstimate) -> bool {
    let agree = |a: f64, sa: f64, b: f64, sb: f64| (a - b).abs() <= 2.0 * sa.hypot(sb);
    new.time_constant_std <= old.time_constant_std
        || new.delay_cycles != old.delay_cycles
        || !agree(
            new.time_constant,
            new.time_constant_std,
            old.time_constant,
            old.time_constant_std,
        )
        || !agree(
            new.dead_time,
            new.dead_time_std,
            old.dead_time,
            old.dead_time_std,
        )
}

/// The estimator of the whole cell.
#[derive(Debug, Clone, PartialEq)]
pub struct CellEstimator {
    lag: LagEstimator,
    stiffness: StiffnessEstimator,
    last_index: Option<u64>,
    h: f64,
    trusted_lag: Option<LagEstimate>,
    /// When the lag fit was last trusted (s of the session), and whether it was at
    /// the last sample.
    lag_at: f64,
    lag_now: bool,
    /// The same for the stiffness fit.
    stiffness_at: f64,
    stiffness_now: bool,
    /// The previous sample's tangential position (consecutive cycles only).
    tangential: Option<[f64; 3]>,
}

impl CellEstimator {
    /// For the controller cycle `h` (s); contact above `min_force` (N).
    pub fn new(cfg: &IdentificationConfig, h: f64, min_force: f64) -> Self {
        let q = cfg.position_resolution;
        Self {
            lag: LagEstimator::new(h, cfg.max_dead_time, cfg.window, q),
            stiffness: StiffnessEstimator::new(min_force, h, cfg.stiffness_window, q),
            last_index: None,
            h: if h.is_finite() && h > 0.0 { h } else { 0.0 },
            trusted_lag: None,
            lag_at: 0.0,
            lag_now: false,
            stiffness_at: 0.0,
            stiffness_now: false,
            tangential: None,
        }
    }

    /// One answered telegram's data. A repeated or older `cycle_index` is ignored; a
    /// gap restarts the lag fit's alignment.
    pub fn push(&mut self, s: &Sample) {
        match self.last_index {
            Some(last) if s.cycle_index <= last => return,
            Some(last) if s.cycle_index != last + 1 => {
                self.lag.restart();
                self.stiffness.restart();
                self.tangential = None;
            }
            _ => {}
        }
        self.last_index = Some(s.cycle_index);
        let t = s.cycle_index as f64 * self.h;
        self.lag.observe(s.position);
        self.lag.command(s.command);
        let step = self.tangential.replace(s.tangential).map_or(0.0, |p| {
            let d: [f64; 3] = std::array::from_fn(|i| s.tangential[i] - p[i]);
            (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
        });
        // NaN (no RIst) counts as moving: no sample without a position.
        let still = step <= crate::control::tracking::MOVING_SPEED * self.h;
        if !still {
            self.stiffness.restart();
        } else if s.force_usable {
            self.stiffness.push(s.position, s.force);
        } else {
            self.stiffness.restart();
        }
        self.stiffness_now = self.stiffness.supported();
        if self.stiffness_now {
            self.stiffness_at = t;
        }
        self.lag_now = false;
        if let Some(e) = self.lag.estimate().filter(|e| e.excited) {
            if self.trusted_lag.is_none_or(|old| lag_replaces(&e, &old)) {
                self.trusted_lag = Some(e);
            }
            self.lag_now = true;
            self.lag_at = t;
        }
    }

    /// A new RSI session: positions are relative to a new start pose.
    pub(crate) fn new_session(&mut self) {
        self.last_index = None;
        self.tangential = None;
        self.lag.session_start();
        self.stiffness.restart();
        self.lag_now = false;
        self.stiffness_now = false;
    }

    /// The current estimate: each part only once it is trusted, then held.
    pub fn estimate(&self) -> CellEstimate {
        let lag = self.trusted_lag;
        let st = self.stiffness.estimate();
        let held = |now: bool, at: f64| if now { None } else { Some(at) };
        let lag_held = held(self.lag_now, self.lag_at);
        CellEstimate {
            time_constant: lag.map(|l| Estimated {
                value: l.time_constant,
                std: l.time_constant_std,
                held_since: lag_held,
            }),
            dead_time: lag.map(|l| Estimated {
                value: l.dead_time,
                std: l.dead_time_std,
                held_since: lag_held,
            }),
            delay_cycles: lag.map(|l| l.delay_cycles),
            delay_ratio: lag.map(|l| l.delay_ratio),
            stiffness: st.map(|s| Estimated {
                value: s.stiffness,
                std: s.stiffness_std,
                held_since: held(self.stiffness_now, self.stiffness_at),
            }),
            surface: st.map(|s| s.surface),
            force_lag_cycles: st.map(|s| s.lag_cycles),
            lag_samples: lag.map_or(0.0, |l| l.samples),
            contact_samples: st.map_or(0.0, |s| s.samples),
        }
    }

    /// The lag fit as it stands, trusted or not (diagnostics).
    pub(crate) fn lag_fit(&self) -> Option<LagEstimate> {
        self.lag.estimate()
    }

    /// Forgets everything.
    pub fn reset(&mut self) {
        self.lag.reset();
        self.stiffness.reset();
        self.last_index = None;
        self.trusted_lag = None;
        self.lag_now = false;
        self.stiffness_now = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::plant::{Plant, PlantParams};

    /// The demo's robot (T_Rob 500 ms, T_d 36 ms) on RIst with 4 decimals, pressing an
    /// 82 N/mm surface at 5 mm from the start: `command(k)` for `cycles` cycles, with
    /// the estimate after each.
    fn run(command: impl Fn(usize) -> f64, cycles: usize) -> Vec<CellEstimate> {
        let h = 0.012;
        let params = PlantParams {
            time_constant: 0.5,
            dead_time: 0.036,
            cycle: h,
            quantum: 1e-4,
        };
        let mut plant = Plant::new(params, 0.0).unwrap();
        let mut est = CellEstimator::new(&IdentificationConfig::default(), h, 5.0);
        let mut x = plant.output();
        let mut out = Vec::new();
        for k in 0..cycles {
            let u = command(k);
            est.push(&Sample {
                cycle_index: k as u64,
                position: x,
                command: u,
                force: 82.0 * (x - 5.0).max(0.0),
                force_usable: true,
                tangential: [0.0; 3],
            });
            out.push(est.estimate());
            x = plant.step(u);
        }
        out
    }

    #[test]
    fn rest_is_not_identified_and_a_step_then_rest_is_held_with_its_time() {
        let rest = run(|_| 0.0, 2_000);
        assert!(rest.iter().all(|e| *e == CellEstimate::default()));
        // A 2 mm step at 0.12 s, then 10 min at rest.
        let step = run(|k| if k >= 10 { 2.0 } else { 0.0 }, 50_000);
        let identified = step[200].time_constant.expect("identified");
        assert_eq!(identified.held_since, None);
        let last = step.last().unwrap();
        let t = last.time_constant.expect("held");
        let since = t.held_since.expect("held, not identified from rest");
        assert!(since > 2.0 && since < 120.0, "{t:?}");
        assert!((t.value - 0.5).abs() <= 3.0 * t.std + 1e-9, "{t:?}");
        assert!((t.value - 0.5).abs() < 0.01 * 0.5, "{t:?}");
        let d = last.dead_time.unwrap();
        assert_eq!(d.held_since, Some(since));
        assert!((d.value - 0.036).abs() < 0.5 * 0.012, "{d:?}");
        assert_eq!(last.stiffness, None, "never in contact");
        // Every value on the way was right within its own uncertainty.
        for e in &step {
            if let Some(t) = e.time_constant {
                assert!((t.value - 0.5).abs() <= 3.0 * t.std + 1e-9, "{t:?}");
            }
        }
        assert_eq!(status(last.stiffness), "not identified");
        assert!(
            t.describe(1e3, 1, "ms")
                .ends_with(&format!("(held since t = {since:.1} s)"))
        );
    }
}
