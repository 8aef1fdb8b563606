//! The robot's lag, first order plus dead time (the paper's eq. 9), from the commands
//! sent and the positions the robot reports (`RIst`).
//!
//! Model, exact for a zero-order-hold command (the discretisation `sim::plant` runs):
//! `X[k+1] = a·X[k] + b₁·u[k−d−1] + b₀·u[k−d]` with `a = e^{−h/T}`, `T_d = d·h + τ`,
//! `b₁ = e^{−(h−τ)/T} − a`, `b₀ = 1 − e^{−(h−τ)/T}`. Its static gain is 1
//! (`a + b₀ + b₁ = 1`), so with `e_i = u[k−d−i] − X[k]` it is linear in two parameters:
//! `X[k+1] − X[k] = b₀·e₀ + b₁·e₁`. For every whole-cycle dead time `d = 0..=D` a
//! least-squares fit of `(b₀, b₁)` runs on exponentially weighted sums (memory
//! `window`); the `d` with the smallest residual wins, and its fit gives
//! `T = −h/ln(1 − b₀ − b₁)` and the fractional part `τ = h + T·ln(1 − b₀)`.
//!
//! Confidence: the residual variance and the inverse normal matrix give the
//! parameters' covariance, propagated to `T` and `T_d` to first order; the dead time's
//! cycle is trusted when the second-best `d` leaves a clearly larger residual.
//! The positions are quantised (step `q`, error variance `σ_u² = q²/12` per sample):
//! `X[k−1]` enters both regressors and the response, so the least-squares fit is
//! biased by `n·σ_u²·a·N⁻¹·(1, 1)ᵀ` (`N` the normal matrix, `a = 1 − b₀ − b₁`); that
//! bias is added to the parameters' covariance, so a fit on positions that barely
//! leave one step of `q` cannot look confident.
//! Allocation free: fixed arrays sized for [`MAX_DELAY`] cycles.

/// Longest dead time searched, cycles.
pub const MAX_DELAY: usize = 40;
const RING: usize = MAX_DELAY + 2;

/// Normal equations of one candidate dead time.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Sums {
    s00: f64,
    s01: f64,
    s11: f64,
    r0: f64,
    r1: f64,
    q: f64,
}

impl Sums {
    fn decay(&mut self, l: f64) {
        self.s00 *= l;
        self.s01 *= l;
        self.s11 *= l;
        self.r0 *= l;
        self.r1 *= l;
        self.q *= l;
    }

    fn add(&mut self, e0: f64, e1: f64, y: f64) {
        self.s00 += e0 * e0;
        self.s01 += e0 * e1;
        self.s11 += e1 * e1;
        self.r0 += e0 * y;
        self.r1 += e1 * y;
        self.q += y * y;
    }

    /// The fit, `b₁ ≥ 0`.
    fn solve(&self) -> Option<Fit> {
        let det = self.s00 * self.s11 - self.s01 * self.s01;
        let scale = self.s00 * self.s11;
        if scale > 0.0 && det > 1e-9 * scale {
            let b0 = (self.s11 * self.r0 - self.s01 * self.r1) / det;
            let b1 = (self.s00 * self.r1 - self.s01 * self.r0) / det;
            if b1 >= 0.0 && b0 > 0.0 {
                let rss = self.q - b0 * self.r0 - b1 * self.r1;
                let inv = [self.s11 / det, -self.s01 / det, self.s00 / det];
                return Some(Fit {
                    b0,
                    b1,
                    rss: rss.max(0.0),
                    inv,
                });
            }
        }
        // One parameter (integer dead time): b₁ = 0. How well the data pin b₁ to 0
        // (the two-parameter fit's variance of b₁, when it exists) stays in the
        // covariance: a fractional dead time the data cannot exclude is uncertainty.
        if self.s00 > 0.0 {
            let b0 = self.r0 / self.s00;
            if b0 > 0.0 {
                let rss = self.q - b0 * self.r0;
                let i11 = if scale > 0.0 && det > 1e-9 * scale {
                    self.s00 / det
                } else {
                    0.0
                };
                return Some(Fit {
                    b0,
                    b1: 0.0,
                    rss: rss.max(0.0),
                    inv: [1.0 / self.s00, 0.0, i11],
                });
            }
        }
        None
    }
}

/// One candidate's least-squares fit.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Fit {
    b0: f64,
    b1: f64,
    /// Residual sum of squares.
    rss: f64,
    /// Inverse normal matrix `[i00, i01, i11]`.
    inv: [f64; 3],
}

/// The lag estimate.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct LagEstimate {
    /// `T_Rob`, s.
    pub time_constant: f64,
    /// Standard deviation of `T_Rob`, s.
    pub time_constant_std: f64,
    /// `T_d`, s.
    pub dead_time: f64,
    /// Standard deviation of `T_d` within the chosen cycle, s.
    pub dead_time_std: f64,
    /// The whole cycles of `T_d`.
    pub delay_cycles: usize,
    /// Residual of the second-best dead time over the best one (≥ 1; large: sure).
    pub delay_ratio: f64,
    /// Effective number of samples in the fit.
    pub samples: f64,
    /// Trusted: enough samples, relative error of `T_Rob` < 5 %, `T_d` within half a
    /// cycle, and the dead time's cycle clearly the best.
    pub excited: bool,
}

/// Recursive (exponentially weighted) least-squares estimator of `T_Rob` and `T_d`.
#[derive(Debug, Clone, PartialEq)]
pub struct LagEstimator {
    h: f64,
    max_delay: usize,
    forget: f64,
    ring: [f64; RING],
    head: usize,
    filled: usize,
    last_x: Option<f64>,
    sums: [Sums; MAX_DELAY + 1],
    n: f64,
    /// `σ_u²` of a position, mm².
    position_variance: f64,
}

impl LagEstimator {
    /// For cycle `h` (s), dead times up to `max_dead_time` (s, capped at
    /// [`MAX_DELAY`] cycles), a memory of `window` (s) and positions reported with
    /// resolution `quantum` (mm, 0: exact).
    pub fn new(h: f64, max_dead_time: f64, window: f64, quantum: f64) -> Self {
        let h = if h.is_finite() && h > 0.0 { h } else { 0.012 };
        let d = (max_dead_time / h).ceil();
        let max_delay = if d.is_finite() && d >= 0.0 {
            (d as usize).min(MAX_DELAY)
        } else {
            MAX_DELAY
        };
        let forget = if window.is_finite() && window > 0.0 {
            (-h / window).exp()
        } else {
            1.0
        };
        Self {
            h,
            max_delay,
            forget,
            ring: [0.0; RING],
            head: 0,
            filled: RING,
            last_x: None,
            sums: [Sums::default(); MAX_DELAY + 1],
            n: 0.0,
            position_variance: if quantum.is_finite() && quantum > 0.0 {
                quantum * quantum / 12.0
            } else {
                0.0
            },
        }
    }

    /// `u[k−1−i]`.
    fn past(&self, i: usize) -> f64 {
        self.ring
            .get((self.head + i) % RING)
            .copied()
            .unwrap_or(0.0)
    }

    /// The position `X[k]` reported this cycle (call before [`command`](Self::command)).
    pub fn observe(&mut self, x: f64) {
        if !x.is_finite() {
            self.restart();
            return;
        }
        if let Some(x0) = self.last_x
            && self.filled >= self.max_delay + 2
        {
            let y = x - x0;
            self.n = self.n * self.forget + 1.0;
            for d in 0..=self.max_delay {
                // u[k−1−d] and u[k−2−d] relative to X[k−1]: the step k−1 → k.
                let e0 = self.past(d) - x0;
                let e1 = self.past(d + 1) - x0;
                if let Some(s) = self.sums.get_mut(d) {
                    s.decay(self.forget);
                    s.add(e0, e1, y);
                }
            }
        }
        self.last_x = Some(x);
    }

    /// The command `u[k]` sent this cycle (absolute, along n, mm).
    pub fn command(&mut self, u: f64) {
        if !u.is_finite() {
            self.restart();
            return;
        }
        self.head = (self.head + RING - 1) % RING;
        if let Some(slot) = self.ring.get_mut(self.head) {
            *slot = u;
        }
        self.filled = (self.filled + 1).min(RING);
    }

    /// A gap in the stream (lost cycles, a new session): the alignment of commands and
    /// positions restarts; what was learnt is kept.
    pub fn restart(&mut self) {
        self.filled = 0;
        self.last_x = None;
    }

    /// A new session: the robot was at rest at the start pose with zero correction,
    /// so the history is known (zeros) and the first cycles' onset is used.
    pub(crate) fn session_start(&mut self) {
        self.ring = [0.0; RING];
        self.head = 0;
        self.filled = RING;
        self.last_x = None;
    }

    /// Forgets everything (a new session follows).
    pub fn reset(&mut self) {
        self.session_start();
        self.sums = [Sums::default(); MAX_DELAY + 1];
        self.n = 0.0;
    }

    /// The current estimate (`None` before any informative data).
    pub fn estimate(&self) -> Option<LagEstimate> {
        let h = self.h;
        // Each candidate's fit and the total dead time it stands for (d·h + τ).
        let fit = |d: usize| -> Option<(Fit, f64)> {
            let f = self.sums.get(d)?.solve()?;
            let a = 1.0 - f.b0 - f.b1;
            if !(a > 0.0 && a < 1.0) {
                return None;
            }
            let t = -h / a.ln();
            let tau = (h + t * (1.0 - f.b0).ln()).clamp(0.0, h);
            Some((f, d as f64 * h + tau))
        };
        let mut best: Option<(usize, Fit, f64)> = None;
        for d in 0..=self.max_delay {
            if let Some((f, td)) = fit(d)
                && best.is_none_or(|(_, b, _)| f.rss < b.rss)
            {
                best = Some((d, f, td));
            }
        }
        let (_, _, best_td) = best?;
        // The runner-up is the best fit of a clearly different dead time: d − 1 with
        // τ → h is the same model as d with τ = 0.
        let second = (0..=self.max_delay)
            .filter_map(fit)
            .filter(|(_, td)| (td - best_td).abs() > 0.5 * h)
            .map(|(f, _)| f.rss)
            .fold(f64::INFINITY, f64::min);
        let (d, Fit { b0, b1, rss, inv }, _) = best?;
        let a = 1.0 - b0 - b1;
        let la = a.ln();
        let t = -h / la;
        let a_tau = 1.0 - b0;
        let tau = (h + t * a_tau.ln()).clamp(0.0, h);
        // Whole cycles of the total (a fractional part within 2 % of a full cycle is
        // the next whole cycle).
        let delay = ((d as f64 * h + tau) / h + 0.02).floor().max(0.0) as usize;
        let dof = (self.n - 2.0).max(1.0);
        let sigma2 = rss / dof;
        // The errors-in-variables bias of the quantised positions, as an error.
        let k = self.n * self.position_variance * a;
        let (e0, e1) = (k * (inv[0] + inv[1]), k * (inv[1] + inv[2]));
        let (v00, v01, v11) = (
            sigma2 * inv[0] + e0 * e0,
            sigma2 * inv[1] + e0 * e1,
            sigma2 * inv[2] + e1 * e1,
        );
        // ∂T/∂b₀ = ∂T/∂b₁ = −h/(a·ln²a).
        let dt_db = -h / (a * la * la);
        let var_t = dt_db * dt_db * (v00 + v11 + 2.0 * v01);
        // τ = h + T·ln(1 − b₀): ∂τ/∂b₀ = ∂T/∂b₀·ln(1 − b₀) − T/(1 − b₀), ∂τ/∂b₁ = ∂T/∂b₁·ln(1 − b₀).
        let g0 = dt_db * a_tau.ln() - t / a_tau;
        let g1 = dt_db * a_tau.ln();
        let var_tau = g0 * g0 * v00 + 2.0 * g0 * g1 * v01 + g1 * g1 * v11;
        let time_constant_std = var_t.max(0.0).sqrt();
        let dead_time_std = var_tau.max(0.0).sqrt();
        let delay_ratio = if rss > 0.0 {
            second / rss
        } else if second > 0.0 {
            f64::INFINITY
        } else {
            1.0
        };
        let excited = self.n >= 50.0
            && t.is_finite()
            && time_constant_std < 0.05 * t
            && dead_time_std < 0.5 * h
            && delay_ratio >= 4.0;
        Some(LagEstimate {
            time_constant: t,
            time_constant_std,
            dead_time: d as f64 * h + tau,
            dead_time_std,
            delay_cycles: delay,
            delay_ratio,
            samples: self.n,
            excited,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::plant::{Plant, PlantParams};

    fn identify(t: f64, td: f64, input: impl Fn(usize) -> f64, cycles: usize) -> LagEstimate {
        let h = 0.012;
        let mut plant = Plant::new(
            PlantParams {
                time_constant: t,
                dead_time: td,
                cycle: h,
                quantum: 0.0,
            },
            0.0,
        )
        .unwrap();
        let mut est = LagEstimator::new(h, 0.3, 10.0, 0.0);
        let mut x = plant.output();
        for k in 0..cycles {
            est.observe(x);
            let u = input(k);
            est.command(u);
            x = plant.step(u);
        }
        est.estimate().unwrap()
    }

    #[test]
    fn step_response_of_the_exact_plant_gives_t_rob_and_t_d() {
        for (t, td) in [(0.5, 0.036), (0.2, 0.024), (0.8, 0.072), (0.35, 0.030)] {
            let e = identify(t, td, |k| if k >= 10 { 2.0 } else { 0.0 }, 170);
            assert!(e.excited, "{t} {td}: {e:?}");
            assert!((e.time_constant - t).abs() < 1e-6 * t, "{t} {td}: {e:?}");
            assert!((e.dead_time - td).abs() < 1e-6, "{t} {td}: {e:?}");
        }
    }

    #[test]
    fn a_ramp_from_rest_identifies_too_and_rest_alone_does_not() {
        let e = identify(0.5, 0.036, |k| 0.12 * k.saturating_sub(10) as f64, 90);
        assert!(
            (e.time_constant - 0.5).abs() < 1e-6 && e.delay_cycles == 3,
            "{e:?}"
        );
        let mut est = LagEstimator::new(0.012, 0.3, 10.0, 0.0);
        for _ in 0..100 {
            est.observe(0.0);
            est.command(0.0);
        }
        assert!(est.estimate().is_none());
    }
}
