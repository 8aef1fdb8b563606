//! Adaptive contact gains (issue 12): the contact gain chosen from the identified cell
//! for a phase margin of the **discrete** contact loop, the loop the lockstep
//! simulation and the real 12 ms cycle run.
//!
//! The loop is the one [`law_model`](super::law_model) derives from the control code,
//! `L(z) = P(z)·K(z)` with the exact ZOH plant `P(z) = (b₀z + b₁)/(z^{d+1}(z − a))`
//! ([`DiscretePlant`](super::discrete::DiscretePlant)) and `K(z) = c_E·Q(z) − S`. Here it
//! is evaluated on the unit circle `z = e^{jθ}`, `θ = ωh ∈ (0, π)`, factor by factor,
//! with no polynomial built: every factor `w·z + c` (`w > 0`) has `Im > 0` there, so its
//! argument is continuous in `(0, π)` and the sum of arguments is the unwrapped phase.
//! Nothing allocates, so the design may run on the cycle thread when the estimate
//! moves; `tests` check it against the polynomial model `analyze` uses.
//!
//! | law | `K(e^{jθ})` | designed gain |
//! |---|---|---|
//! | damping | `c_E·h·z/(d_c(z − 1))` | `d_c = |L₁(θ*)|` where `∠L₁(θ*) = −180° + PM` |
//! | explicit I | `c_E·K_i·h·z/(z − 1)` | `K_i = 1/|L₁(θ*)|` |
//! | explicit PI | `c_E((K_i h + K_p)z − K_p)/(z − 1)` | `K_i`, `K_p` scaled together |
//! | stiffness | `(c_E/c)·G₂(z)G₃(z)` | `c` by eq. (13) for the configured `c_C`, raised if the margin needs it |
//!
//! The gain scales `L` and not its phase (damping, I, PI at a fixed `K_p/K_i`), so the
//! frequency of the wanted phase is found first and the gain follows in closed form.

use serde::Serialize;

use super::cell::CellModel;
use super::loops::LawParams;
use crate::signal::zoh::Zoh;

const PI: f64 = std::f64::consts::PI;
/// Grid of the crossover search in `θ = ωh`.
const GRID: usize = 240;
const THETA_MIN: f64 = 1e-6;

/// The plant's ZOH coefficients (as `DiscretePlant::new`: [`Zoh`] within its bounds).
fn plant(cell: &CellModel) -> Option<(usize, f64, f64, f64)> {
    let (t, td, h) = (cell.t_rob, cell.t_d, cell.cycle);
    if !(t.is_finite() && td.is_finite() && h.is_finite() && t >= 0.0 && td >= 0.0 && h > 0.0) {
        return None;
    }
    let Zoh { delay, a, b1, b0 } = Zoh::new(t, td, h);
    if delay > super::discrete::MAX_DELAY_CYCLES {
        return None;
    }
    Some((delay, a, b1, b0))
}

/// `w·z + c` at `z = e^{jθ}`: magnitude and argument (continuous for `w > 0`).
fn linear(w: f64, c: f64, theta: f64) -> (f64, f64) {
    let re = w * theta.cos() + c;
    let im = w * theta.sin();
    (re.hypot(im), im.atan2(re))
}

/// `L(e^{jθ})` as magnitude and unwrapped phase (rad) of a law the design supports.
pub(crate) fn loop_response(cell: &CellModel, law: &LawParams, theta: f64) -> Option<(f64, f64)> {
    let (d, a, b1, b0) = plant(cell)?;
    let h = cell.cycle;
    let (pn_mag, pn_arg) = if b0 > 0.0 {
        linear(b0, b1, theta)
    } else {
        (b1.abs(), 0.0)
    };
    let (pd_mag, pd_arg) = linear(1.0, -a, theta);
    let p_mag = pn_mag / pd_mag;
    let p_arg = pn_arg - (d as f64 + 1.0) * theta - pd_arg;
    // z/(z − 1): |·| = 1/(2 sin(θ/2)), ∠ = θ − (π/2 + θ/2).
    let int_mag = 1.0 / (2.0 * (0.5 * theta).sin());
    let int_arg = 0.5 * theta - 0.5 * PI;
    let (k_mag, k_arg) = match *law {
        LawParams::Damping { d: dc, .. } => (cell.c_e * h / dc * int_mag, int_arg),
        LawParams::ExplicitI { ki, .. } => (cell.c_e * ki * h * int_mag, int_arg),
        LawParams::ExplicitPi { ki, kp, .. } => {
            let (m, g) = linear(ki * h + kp, -kp, theta);
            (
                cell.c_e * m / (2.0 * (0.5 * theta).sin()),
                g - (0.5 * PI + 0.5 * theta),
            )
        }
        LawParams::Stiffness { c, tf2, tf3, .. } => {
            let mut mag = cell.c_e / c;
            let mut arg = 0.0;
            for t in [tf2, tf3].into_iter().flatten() {
                let alpha = (-h / t).exp();
                let (m, g) = linear(1.0, -alpha, theta);
                mag *= (1.0 - alpha) / m;
                arg += theta - g;
            }
            (mag, arg)
        }
        LawParams::Impedance { .. } | LawParams::ExplicitP { .. } => return None,
    };
    Some((p_mag * k_mag, p_arg + k_arg))
}

/// Margins of the discrete contact loop.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DiscreteMargins {
    /// Phase margin at the first gain crossover, degrees (`None`: `|L| < 1` everywhere).
    pub phase_margin_deg: Option<f64>,
    /// The crossover frequency, rad/s.
    pub crossover_rad_s: Option<f64>,
    /// Gain margin at the first phase crossover (−180°), dB (`None`: no crossover below
    /// the Nyquist frequency).
    pub gain_margin_db: Option<f64>,
}

fn grid(i: usize) -> f64 {
    // Log-spaced from THETA_MIN to just below π.
    let s = i as f64 / (GRID - 1) as f64;
    THETA_MIN * ((PI * 0.999_999) / THETA_MIN).powf(s)
}

/// First `θ` in `(0, π)` where `f` changes sign from positive to ≤ 0 (bisection).
fn first_crossing(f: impl Fn(f64) -> Option<f64>) -> Option<f64> {
    let mut prev = (grid(0), f(grid(0))?);
    for i in 1..GRID {
        let th = grid(i);
        let v = f(th)?;
        if prev.1 > 0.0 && v <= 0.0 {
            let (mut a, mut b) = (prev.0, th);
            for _ in 0..60 {
                let m = 0.5 * (a + b);
                if f(m)? > 0.0 {
                    a = m;
                } else {
                    b = m;
                }
            }
            return Some(0.5 * (a + b));
        }
        prev = (th, v);
    }
    None
}

/// Phase and gain margins of the discrete loop (`None` for laws the design does not cover).
pub fn discrete_margins(cell: &CellModel, law: &LawParams) -> Option<DiscreteMargins> {
    loop_response(cell, law, 1.0)?;
    let h = cell.cycle;
    let wc = first_crossing(|th| loop_response(cell, law, th).map(|(m, _)| m - 1.0));
    let pm = wc.and_then(|th| loop_response(cell, law, th).map(|(_, p)| (p + PI).to_degrees()));
    let wp = first_crossing(|th| loop_response(cell, law, th).map(|(_, p)| p + PI));
    let gm = wp.and_then(|th| loop_response(cell, law, th).map(|(m, _)| -20.0 * m.log10()));
    Some(DiscreteMargins {
        phase_margin_deg: pm,
        crossover_rad_s: wc.map(|th| th / h),
        gain_margin_db: gm,
    })
}

/// The gain of `law` the design changes (d_contact, K_i, c) and a copy with it replaced.
fn gain_of(law: &LawParams) -> Option<f64> {
    match *law {
        LawParams::Damping { d, .. } => Some(d),
        LawParams::ExplicitI { ki, .. } | LawParams::ExplicitPi { ki, .. } => Some(ki),
        LawParams::Stiffness { c, .. } => Some(c),
        LawParams::Impedance { .. } | LawParams::ExplicitP { .. } => None,
    }
}

/// `law` with its designed gain set to `g` (explicit PI: `K_p` scales with `K_i`).
pub fn with_gain(law: &LawParams, g: f64) -> LawParams {
    let mut out = *law;
    match &mut out {
        LawParams::Damping { d, velocity } => {
            // Keep F = d·Ẋ' as analysed (Ẋ' = d_nominal·Ẋ_d/d_c).
            *velocity *= *d / g;
            *d = g;
        }
        LawParams::ExplicitI { ki, .. } => *ki = g,
        LawParams::ExplicitPi { ki, kp, .. } => {
            *kp *= g / *ki;
            *ki = g;
        }
        LawParams::Stiffness { c, .. } => *c = g,
        LawParams::Impedance { .. } | LawParams::ExplicitP { .. } => {}
    }
    out
}

/// What the design chose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GainDesign {
    /// The contact gain: d_contact (N·s/mm), ki_contact (mm/(N·s)) or c (N/mm).
    pub gain: f64,
    /// The discrete loop's phase margin with it, degrees (`None`: infinite).
    pub phase_margin_deg: Option<f64>,
    /// The bounds clipped the design (the margin is then not the one asked for), or
    /// eq. (13) has no solution (stiffness: `c_E ≤ c_C`, the surface is softer than
    /// the system stiffness asked for).
    pub limited: bool,
}

/// The contact gain for a phase margin of `pm_deg` on `cell`, within `bounds`.
/// Stiffness: `c` by eq. (13) for the system stiffness `c_target` (N/mm), raised to
/// the smallest `c` with the margin if eq. (13) gives less (or has no solution).
pub fn design(
    cell: &CellModel,
    law: &LawParams,
    pm_deg: f64,
    bounds: (f64, f64),
    c_target: Option<f64>,
) -> Option<GainDesign> {
    let (lo, hi) = bounds;
    if !(lo > 0.0 && hi >= lo && pm_deg.is_finite()) {
        return None;
    }
    let clip = |g: f64| -> (f64, bool) {
        let c = g.clamp(lo, hi);
        (c, c != g)
    };
    let pm_of = |l: &LawParams| discrete_margins(cell, l).and_then(|m| m.phase_margin_deg);
    let (gain, limited) = match *law {
        LawParams::Stiffness { .. } => {
            let c_c = c_target?;
            let feasible = cell.c_e > c_c;
            let eq13 = if feasible {
                cell.c_e * c_c / (cell.c_e - c_c)
            } else {
                hi
            };
            let (mut c, clipped) = clip(eq13);
            let mut limited = clipped || !feasible;
            let ok = |c: f64| pm_of(&with_gain(law, c)).is_none_or(|p| p >= pm_deg);
            if !ok(c) {
                // Smallest c with the margin (the margin grows with c).
                if ok(hi) {
                    let (mut a, mut b) = (c, hi);
                    for _ in 0..50 {
                        let m = (a * b).sqrt();
                        if ok(m) {
                            b = m;
                        } else {
                            a = m;
                        }
                    }
                    c = b;
                } else {
                    c = hi;
                    limited = true;
                }
            }
            (c, limited)
        }
        _ => {
            gain_of(law)?;
            // Unit-gain loop: the phase does not depend on the gain.
            let unit = with_gain(law, 1.0);
            let want = -PI + pm_deg.to_radians();
            let th = first_crossing(|th| loop_response(cell, &unit, th).map(|(_, p)| p - want))?;
            let (m1, _) = loop_response(cell, &unit, th)?;
            let g = match law {
                // L ∝ 1/d_c: |L| = 1 at θ* for d_c = |L₁|.
                LawParams::Damping { .. } => m1,
                // L ∝ K_i: K_i = 1/|L₁|.
                _ => 1.0 / m1,
            };
            if !(g.is_finite() && g > 0.0) {
                return None;
            }
            clip(g)
        }
    };
    Some(GainDesign {
        gain,
        phase_margin_deg: pm_of(&with_gain(law, gain)),
        limited,
    })
}

/// One standard deviation of each parameter of a [`CellModel`] as identified (0: a
/// value taken as exact, e.g. the configured prior).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct CellUncertainty {
    /// Of `c_E`, N/mm.
    pub c_e: f64,
    /// Of `T_Rob`, s.
    pub t_rob: f64,
    /// Of `T_d`, s.
    pub t_d: f64,
}

/// The adaptive gain on the cycle: re-designs when the cell moves by more than
/// `threshold`, then moves the gain there exponentially in log scale (time constant
/// `tau`): bumpless and rate limited. A move counts only when the estimate is
/// confident of it ([`update_within`](Adapter::update_within)): its standard
/// deviation below `threshold` of the value and the move beyond two of them, so a
/// re-design never rests on a value outside the estimate's confidence.
#[derive(Debug, Clone, PartialEq)]
pub struct Adapter {
    law: LawParams,
    pm_deg: f64,
    threshold: f64,
    tau: f64,
    bounds: (f64, f64),
    c_target: Option<f64>,
    designed_for: Option<CellModel>,
    target: f64,
    gain: f64,
    last: Option<GainDesign>,
}

impl Adapter {
    /// `law`: the contact law as analysed (its gain the configured one); `pm_deg`,
    /// `threshold` (relative), `tau` (s), `max_ratio` from `control.adaptation`;
    /// `c_target`: stiffness law's system stiffness (eq. 11) on the expected cell.
    pub fn new(
        law: LawParams,
        pm_deg: f64,
        threshold: f64,
        tau: f64,
        max_ratio: f64,
        c_target: Option<f64>,
    ) -> Option<Self> {
        let g = gain_of(&law)?;
        Some(Self {
            law,
            pm_deg,
            threshold,
            tau,
            bounds: (g / max_ratio, g * max_ratio),
            c_target,
            designed_for: None,
            target: g,
            gain: g,
            last: None,
        })
    }

    /// The gain now.
    pub fn gain(&self) -> f64 {
        self.gain
    }

    /// The last design (for reports).
    pub fn design(&self) -> Option<GainDesign> {
        self.last
    }

    fn moved(&self, cell: &CellModel, u: &CellUncertainty) -> bool {
        let Some(old) = &self.designed_for else {
            return true;
        };
        // Confident of the new value (σ < threshold of it) and of the move (> 2σ).
        let sure = |new: f64, old: f64, std: f64| {
            let std = if std.is_finite() {
                std.abs()
            } else {
                f64::INFINITY
            };
            std < self.threshold * new.abs() && (new - old).abs() > 2.0 * std
        };
        let rel = |a: f64, b: f64| (a - b).abs() > self.threshold * b.abs().max(1e-9);
        // The dead time counts in cycles: a change of one cycle always re-designs.
        (rel(cell.c_e, old.c_e) && sure(cell.c_e, old.c_e, u.c_e))
            || (rel(cell.t_rob, old.t_rob) && sure(cell.t_rob, old.t_rob, u.t_rob))
            || ((cell.t_d - old.t_d).abs() > (self.threshold * old.t_d).max(0.5 * cell.cycle)
                && (cell.t_d - old.t_d).abs() > 2.0 * u.t_d)
    }

    /// One cycle of `dt` with the cell as now known, taken as exact; returns the
    /// gain to use.
    pub fn update(&mut self, cell: &CellModel, dt: f64) -> f64 {
        self.update_within(cell, &CellUncertainty::default(), dt)
    }

    /// One cycle of `dt` with the cell as now estimated, `u` its standard
    /// deviations: a move the estimate is not confident of does not re-design.
    pub fn update_within(&mut self, cell: &CellModel, u: &CellUncertainty, dt: f64) -> f64 {
        if self.moved(cell, u)
            && let Some(d) = design(cell, &self.law, self.pm_deg, self.bounds, self.c_target)
        {
            self.designed_for = Some(*cell);
            self.target = d.gain;
            self.last = Some(d);
        }
        if self.gain != self.target {
            let k = if self.tau > 0.0 && dt > 0.0 {
                1.0 - (-dt / self.tau).exp()
            } else {
                1.0
            };
            let next = self.gain * (self.target / self.gain).powf(k);
            self.gain = if (next / self.target - 1.0).abs() < 1e-6 {
                self.target
            } else {
                next
            };
        }
        self.gain
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::discrete::DiscretePlant;
    use crate::analysis::law_model::discrete_controller;
    use nalgebra::Complex;

    fn cell(c_e: f64, t: f64, td: f64) -> CellModel {
        CellModel {
            c_e,
            t_rob: t,
            t_d: td,
            cycle: 0.012,
        }
    }

    /// The factor-by-factor response equals the polynomial model `analyze` uses.
    #[test]
    fn response_equals_the_polynomial_model() {
        let laws = [
            LawParams::Damping {
                d: 33.0,
                velocity: 1.0,
            },
            LawParams::ExplicitI {
                ki: 0.03,
                force: 50.0,
            },
            LawParams::ExplicitPi {
                ki: 0.03,
                kp: 0.002,
                force: 50.0,
            },
            LawParams::Stiffness {
                c: 128.0,
                tf1: Some(0.2),
                tf2: Some(0.05),
                tf3: None,
                x_d: 1.0,
            },
        ];
        for c in [cell(82.0, 0.5, 0.036), cell(200.0, 0.2, 0.030)] {
            let p = DiscretePlant::new(c.t_rob, c.t_d, c.cycle).unwrap();
            for law in &laws {
                let k = discrete_controller(&c, law).unwrap();
                let mut prev: Option<f64> = None;
                for i in 1..200 {
                    let th = PI * f64::from(i) / 200.0;
                    let z = Complex::from_polar(1.0, th);
                    let ev = |poly: &crate::analysis::polynomial::Polynomial| {
                        poly.coeffs()
                            .iter()
                            .rev()
                            .fold(Complex::new(0.0, 0.0), |acc, a| acc * z + *a)
                    };
                    let l = ev(&p.num) / ev(&p.den) * ev(&k.num) / ev(&k.den);
                    let (m, g) = loop_response(&c, law, th).unwrap();
                    assert!((l.norm() - m).abs() < 1e-9 * m.max(1.0), "{law:?} θ={th}");
                    let diff = (Complex::from_polar(1.0, g) / (l / l.norm())).arg();
                    assert!(diff.abs() < 1e-9, "{law:?} θ={th}: phase off by {diff}");
                    // Unwrapped: no jumps between neighbouring samples.
                    if let Some(p0) = prev {
                        assert!((g - p0).abs() < 0.5, "{law:?} θ={th}");
                    }
                    prev = Some(g);
                }
            }
        }
    }

    #[test]
    fn designed_damping_has_the_phase_margin_and_is_stable() {
        for c in [
            cell(20.0, 0.2, 0.024),
            cell(82.0, 0.5, 0.036),
            cell(200.0, 0.8, 0.072),
        ] {
            let law = LawParams::Damping {
                d: 33.0,
                velocity: 1.0,
            };
            let d = design(&c, &law, 45.0, (1e-3, 1e6), None).unwrap();
            let pm = d.phase_margin_deg.unwrap();
            assert!((pm - 45.0).abs() < 1e-6, "{c:?}: {pm}");
            assert!(
                crate::analysis::critical::discrete_stable(&c, &with_gain(&law, d.gain)).unwrap()
            );
            // Explicit I is the same loop with K_i = 1/d_c.
            let i = design(
                &c,
                &LawParams::ExplicitI {
                    ki: 0.03,
                    force: 50.0,
                },
                45.0,
                (1e-6, 1e3),
                None,
            )
            .unwrap();
            assert!((i.gain * d.gain - 1.0).abs() < 1e-9);
        }
    }

    #[test]
    fn critical_gain_from_a_zero_margin_matches_analyze() {
        // PM = 0 is the stability boundary: the critical d of `analyze` (paper cell: 2.92).
        let c = cell(82.0, 0.5, 0.036);
        let law = LawParams::Damping {
            d: 5.0,
            velocity: 10.0,
        };
        let d0 = design(&c, &law, 0.0, (1e-3, 1e6), None).unwrap().gain;
        let crit = crate::analysis::critical::critical_params(&c, &law).unwrap();
        let v = crit[0].value.unwrap();
        assert!((d0 - v).abs() < 1e-6 * v, "{d0} vs {v}");
    }

    #[test]
    fn stiffness_follows_eq_13() {
        // c_C = 50 N/mm on 82 N/mm: c = 82·50/32 = 128.125 N/mm.
        let law = LawParams::Stiffness {
            c: 128.0,
            tf1: Some(0.2),
            tf2: None,
            tf3: None,
            x_d: 1.0,
        };
        let d = design(&cell(82.0, 0.5, 0.036), &law, 45.0, (1.0, 1e4), Some(50.0)).unwrap();
        assert!((d.gain - 128.125).abs() < 1e-9, "{d:?}");
        let d = design(&cell(150.0, 0.5, 0.036), &law, 45.0, (1.0, 1e4), Some(50.0)).unwrap();
        assert!((d.gain - 75.0).abs() < 1e-9, "{d:?}");
    }

    #[test]
    fn adapter_redesigns_on_moves_and_slews() {
        let law = LawParams::Damping {
            d: 33.0,
            velocity: 1.0,
        };
        let mut a = Adapter::new(law, 45.0, 0.1, 0.3, 10.0, None).unwrap();
        let c = cell(200.0, 0.5, 0.036);
        let g1 = a.update(&c, 0.012);
        let target = a.design().unwrap().gain;
        assert!(g1 > 33.0 && g1 < target);
        let mut g = g1;
        for _ in 0..500 {
            g = a.update(&c, 0.012);
        }
        assert_eq!(g, target);
        // A 5 % move does not re-design; 20 % does.
        let before = a.design();
        a.update(&cell(210.0, 0.5, 0.036), 0.012);
        assert_eq!(a.design(), before);
        // 20 % that the estimate is not sure of does not either: the move (40 N/mm)
        // within 2σ (σ = 22 N/mm), or σ above the threshold (20 % of the value).
        let unsure = |c_e| CellUncertainty {
            c_e,
            ..CellUncertainty::default()
        };
        a.update_within(&cell(240.0, 0.5, 0.036), &unsure(22.0), 0.012);
        assert_eq!(a.design(), before);
        a.update_within(&cell(240.0, 0.5, 0.036), &unsure(48.0), 0.012);
        assert_eq!(a.design(), before);
        a.update_within(&cell(240.0, 0.5, 0.036), &unsure(2.0), 0.012);
        assert_ne!(a.design(), before);
    }
}
