//! Surface tracking (issue 18): the position `X_E` of the surface along n and its
//! rate `Ẋ_E`, estimated online while in contact, fed forward so that each law
//! keeps its force on a surface that moves under the tool (the robot's own path
//! carrying the tool over a slope or a curve).
//!
//! Every law of the paper assumes the surface stands still: on a surface moving at
//! rate `r` along n the damping law's steady error is `d·r` (eq. 8 with the robot
//! moving at `r`), the explicit I law's `r/k_i`, the stiffness law's `c·r·T`.
//!
//! Measurement: `z = X − F/c_E` (eq. 10 solved for `X_E`), with `X` the measured
//! position along n (RIst) and `c_E` the cell's stiffness (`[cell]`, refined by the
//! online identification through [`SurfaceTracker::set_cell`]). Only samples in
//! contact with `F ≥ force_on` are used: out of contact `X_E` is not observable.
//!
//! Estimator: the surface's height under the tool varies with where the tool is
//! across n, so its rate is the gradient times the tangential velocity,
//! `Ẋ_E = g·v_t` — and the robot's own path (RIst) gives `v_t` with no lag: a
//! speed ramp changes the rate at once, with no filter delay. The gradient `g`
//! (⟂ n) changes only with the shape, so it is estimated over distance, not time,
//! together with the curvature `κ` along the path (a cylinder's crest, a
//! curve: without it the gradient lags a curvature by ≈ `2κL`): per cycle with
//! the tangential step `Δp` (RIst) and `d = |Δp|`, predict
//! `x̂ += g·Δp + κd²/2`, `g += κ·Δp`, innovation `e = z − x̂`, then
//! `x̂ += k·e` with `k = min(1, dt/τ + 3·d/L)`, `g += (3d/L²)·e·Δp/d` and
//! `κ += (d/L³)·e` (a critically damped third-order observer in the distance
//! domain, a triple pole at `1/L`, length `L` = `control.tracking.length`).
//! `τ` (`control.tracking.time_constant`) and `L` trade noise (sensor, RIst
//! quantisation) against how fast a change of slope is seen. `|g·v_t| ≤
//! max_rate`.
//!
//! Stiffness: `c_E` from the online identification is taken only while the tool
//! stands still along its path (tangential speed ≤ 1 mm/s): the identification
//! assumes a surface at rest, and a surface moving under the tool biases it (a
//! 20 N/mm pad read as 16 N/mm during the pass), which the measurement `z` would
//! turn into a force feedback `(1 − c/ĉ)`.
//!
//! Feed-forward: the surface's travel since contact, `x̂ − x̂₀` (from the
//! measurement, so nothing drifts), plus the lead `r̂·(T_Rob + T_d)` with `r̂ = g·v_t` — the
//! same robot model the approach's landing predicts with: `x + T·ẋ` inverts the
//! first-order lag — is added to the law's command; the law itself runs in the
//! frame that moves with the surface (its anti-windup and landing re-base see the
//! command minus the feed-forward). Damping: the velocity setpoint gets `r̂` added;
//! stiffness and the explicit laws: their position reference follows the surface.
//! A wrong `c_E` feeds `(1 − c/ĉ)` of the force back: keep `ĉ` above half the
//! true stiffness (the identification refines it).
//!
//! Contact loss: the surface is dead-reckoned along the last gradient for
//! `control.tracking.hold`, then the gradient decays with `τ`; the approach logic
//! re-acquires the surface (its landing, no second impact). Allocation-free.

use serde::{Deserialize, Serialize};

/// `[control.tracking]`: surface tracking and rate feed-forward (off by default:
/// the paper's laws unchanged).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackingConfig {
    /// `control.tracking.enabled`.
    pub enabled: bool,
    /// `control.tracking.time_constant`: how fast the surface estimate follows
    /// the measurement with the tool at rest, `τ` (10 ms..=5 s).
    #[serde(with = "crate::units::duration::seconds")]
    pub time_constant: f64,
    /// `control.tracking.max_rate`, mm/s: the largest surface rate fed forward
    /// (> 0, ≤ `control.limits.max_rate`).
    pub max_rate: f64,
    /// `control.tracking.length`, mm: the distance over which the surface's
    /// gradient is estimated (0.5..=1000 mm).
    pub length: f64,
    /// `control.tracking.hold`: after a contact loss the rate is fed forward this
    /// long, then decays (0..=10 s).
    #[serde(with = "crate::units::duration::seconds")]
    pub hold: f64,
    /// `control.tracking.lead`: add `r̂·(T_Rob + T_d)` of the cell's robot model.
    pub lead: bool,
}

impl Default for TrackingConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            time_constant: 1.0,
            max_rate: 20.0,
            length: 1.5,
            hold: 1.0,
            lead: true,
        }
    }
}

/// The tracker of the contact direction.
#[derive(Debug, Clone, PartialEq)]
pub struct SurfaceTracker {
    cfg: TrackingConfig,
    force_on: f64,
    c_e: f64,
    /// `T_Rob + T_d`, s.
    lag: f64,
    x: f64,
    x0: f64,
    g: [f64; 3],
    r: f64,
    init: bool,
    prev: Option<[f64; 3]>,
    lost_for: f64,
    /// Whether the last update saw the tool move along its path.
    moving: bool,
    /// Curvature of the surface along the path, mm along n per mm² of travel.
    kappa: f64,
}

/// mm/s: above this tangential speed the tool moves along its path (the tracker
/// and the stiffness identification take `c_E` only below it).
pub(crate) const MOVING_SPEED: f64 = 1.0;

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

impl SurfaceTracker {
    /// A tracker using samples with `F ≥ force_on` and the stiffness prior `c_e`
    /// (N/mm), the robot model's `T_Rob + T_d` = `lag` (s).
    pub fn new(cfg: TrackingConfig, force_on: f64, c_e: f64, lag: f64) -> Self {
        Self {
            cfg,
            force_on,
            c_e,
            lag,
            x: 0.0,
            x0: 0.0,
            g: [0.0; 3],
            r: 0.0,
            init: false,
            prev: None,
            lost_for: 0.0,
            kappa: 0.0,
            moving: false,
        }
    }

    /// The cell the tracker uses: stiffness `c_e` (N/mm), `T_Rob`, `T_d` (s).
    /// Out-of-range values are ignored, and so is `c_e` while the tool moves along
    /// its path (the last update's tangential speed above 1 mm/s): the
    /// identification assumes a surface at rest.
    pub fn set_cell(&mut self, c_e: f64, t_rob: f64, t_d: f64) {
        if c_e.is_finite() && c_e > 0.0 && !self.moving {
            self.c_e = c_e;
        }
        let lag = t_rob + t_d;
        if lag.is_finite() && lag >= 0.0 {
            self.lag = lag;
        }
    }

    /// One cycle: the force `F` (N) and position `X` (mm) along n, the tool's
    /// tangential position (⟂ n, mm, from RIst), the contact state; returns the
    /// feed-forward to add to the law's command (mm).
    pub fn update(
        &mut self,
        force: f64,
        position: f64,
        tangential: [f64; 3],
        in_contact: bool,
        dt: f64,
    ) -> f64 {
        let step = match self.prev.replace(tangential) {
            Some(p) => [
                tangential[0] - p[0],
                tangential[1] - p[1],
                tangential[2] - p[2],
            ],
            None => [0.0; 3],
        };
        let d = dot(step, step).sqrt();
        self.moving = d > MOVING_SPEED * dt;
        let l = self.cfg.length;
        if in_contact && force >= self.force_on {
            let z = position - force / self.c_e;
            if self.init {
                // Predict along the path: height, gradient and curvature.
                self.x += dot(self.g, step) + 0.5 * self.kappa * d * d;
                for (g, s) in self.g.iter_mut().zip(step) {
                    *g += self.kappa * s;
                }
                // Correct: a triple pole at 1/L in the distance domain (gains
                // 3/L, 3/L², 1/L³ per mm of travel), plus the pull 1/τ at rest.
                let e = z - self.x;
                let k = (dt / self.cfg.time_constant + 3.0 * d / l).min(1.0);
                self.x += k * e;
                if d > 0.0 {
                    let kg = (3.0 * d / (l * l)).min(1.0 / d) * e / d;
                    for (g, s) in self.g.iter_mut().zip(step) {
                        *g += kg * s;
                    }
                    self.kappa += (d / (l * l * l)).min(1.0 / (d * d)) * e;
                }
            } else {
                self.x = z;
                self.x0 = z;
                self.init = true;
            }
            self.lost_for = 0.0;
        } else if self.init {
            self.lost_for += dt;
            if self.lost_for > self.cfg.hold {
                let decay = (-dt / self.cfg.time_constant).exp();
                self.g = self.g.map(|g| g * decay);
                self.kappa *= decay;
            }
            self.x += dot(self.g, step);
        }
        self.r = if dt > 0.0 {
            (dot(self.g, step) / dt).clamp(-self.cfg.max_rate, self.cfg.max_rate)
        } else {
            0.0
        };
        self.feed_forward()
    }

    /// What [`update`](Self::update) last returned: the travel plus the lead, mm.
    pub fn feed_forward(&self) -> f64 {
        if !self.init {
            return 0.0;
        }
        let lead = if self.cfg.lead {
            self.r * self.lag
        } else {
            0.0
        };
        self.x - self.x0 + lead
    }

    /// The estimated surface rate along n, mm/s.
    pub fn rate(&self) -> f64 {
        self.r
    }

    /// The estimated surface gradient (⟂ n, mm along n per mm across).
    pub fn gradient(&self) -> [f64; 3] {
        self.g
    }

    /// The estimated surface position along n, mm (`None` before the first contact).
    pub fn surface(&self) -> Option<f64> {
        self.init.then_some(self.x)
    }

    /// Back to the state at RSI start.
    pub fn reset(&mut self) {
        *self = Self::new(self.cfg, self.force_on, self.c_e, self.lag);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sloped_surface_is_tracked_along_the_path_and_fed_forward() {
        let cfg = TrackingConfig {
            enabled: true,
            lead: false,
            ..TrackingConfig::default()
        };
        let mut t = SurfaceTracker::new(cfg, 5.0, 20.0, 0.5);
        let dt = 0.012;
        let slope = 0.1;
        let mut ff = 0.0;
        let mut u = 0.0;
        for _ in 0..500 {
            u += 30.0 * dt;
            // The robot presses 50 N wherever the surface is.
            ff = t.update(50.0, 2.0 + slope * u + 2.5, [u, 0.0, 0.0], true, dt);
        }
        assert!((t.gradient()[0] - slope).abs() < 1e-6, "{:?}", t.gradient());
        assert!((t.rate() - 3.0).abs() < 1e-4, "{}", t.rate());
        // The feed-forward is the surface's travel since the first contact.
        assert!((ff - slope * (u - 0.36)).abs() < 1e-3, "{ff} {u}");
        // Out of contact: dead reckoning for `hold`, then the gradient decays.
        for _ in 0..(1.0 / dt) as usize {
            u += 30.0 * dt;
            t.update(0.0, 0.0, [u, 0.0, 0.0], false, dt);
        }
        assert!((t.rate() - 3.0).abs() < 1e-4);
        for _ in 0..1000 {
            u += 30.0 * dt;
            t.update(0.0, 0.0, [u, 0.0, 0.0], false, dt);
        }
        assert!(t.rate().abs() < 0.01, "{}", t.rate());
    }

    #[test]
    fn a_curved_surface_is_tracked_without_the_gradient_lagging_the_curvature() {
        let cfg = TrackingConfig {
            enabled: true,
            lead: false,
            ..TrackingConfig::default()
        };
        let mut t = SurfaceTracker::new(cfg, 5.0, 20.0, 0.5);
        let dt = 0.012;
        let kappa = 1.0 / 400.0; // a cylinder of R 400 mm, its crest at u = 40 mm
        let height = |u: f64| -0.5 * kappa * (u - 40.0) * (u - 40.0);
        let mut u = 0.0;
        for _ in 0..300 {
            u += 0.36; // 30 mm/s
            t.update(50.0, height(u) + 2.5, [u, 0.0, 0.0], true, dt);
        }
        // The true gradient at u; a second-order observer would miss it by 2κL ≈ 0.0075.
        let g = -kappa * (u - 40.0);
        assert!((t.gradient()[0] - g).abs() < 1e-4, "{:?} {g}", t.gradient());
        assert!((t.surface().unwrap() - height(u)).abs() < 1e-4);
        assert!((t.rate() - g * 30.0).abs() < 1e-2, "{}", t.rate());
    }

    #[test]
    fn the_stiffness_is_taken_only_while_the_tool_stands_still_along_its_path() {
        let cfg = TrackingConfig {
            enabled: true,
            ..TrackingConfig::default()
        };
        // 40 N at X = 3 mm: z = 3 − 40/20 = 1 with the prior.
        let start = |t: &mut SurfaceTracker| {
            t.update(40.0, 3.0, [0.0; 3], true, 0.012);
            t.update(40.0, 3.0, [0.36, 0.0, 0.0], true, 0.012); // 30 mm/s
        };
        let mut told = SurfaceTracker::new(cfg, 5.0, 20.0, 0.5);
        let mut untold = told.clone();
        start(&mut told);
        start(&mut untold);
        // Moving: the identification's 40 N/mm is ignored.
        told.set_cell(40.0, 0.5, 0.0);
        told.update(40.0, 3.0, [0.36, 0.0, 0.0], true, 0.012);
        untold.update(40.0, 3.0, [0.36, 0.0, 0.0], true, 0.012);
        assert_eq!(told, untold);
        // Standing still: taken, and z = 3 − 40/40 = 2 pulls the estimate up.
        let before = told.surface().unwrap();
        told.set_cell(40.0, 0.5, 0.0);
        told.update(40.0, 3.0, [0.36, 0.0, 0.0], true, 0.012);
        assert!(told.surface().unwrap() > before + 1e-3);
        untold.update(40.0, 3.0, [0.36, 0.0, 0.0], true, 0.012);
        assert!((untold.surface().unwrap() - before).abs() < 1e-9);
    }

    #[test]
    fn the_rate_is_bounded_and_reset_forgets() {
        let cfg = TrackingConfig {
            enabled: true,
            max_rate: 2.0,
            ..TrackingConfig::default()
        };
        let mut t = SurfaceTracker::new(cfg, 5.0, 20.0, 0.5);
        let mut u = 0.0;
        for _ in 0..500 {
            u += 0.6;
            t.update(40.0, u + 2.0, [u, 0.0, 0.0], true, 0.012);
        }
        assert_eq!(t.rate(), 2.0);
        let x = t.surface().unwrap();
        // The travel since the first contact (z = 0.6 there) plus rate × lag.
        assert!((t.feed_forward() - (x - 0.6 + 2.0 * 0.5)).abs() < 1e-9);
        t.reset();
        assert_eq!(t.surface(), None);
        assert_eq!(t.update(0.0, 0.0, [0.0; 3], false, 0.012), 0.0);
    }
}
