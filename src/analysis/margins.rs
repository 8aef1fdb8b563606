//! Nyquist criterion, gain/phase/delay margins and plot data for loops with
//! dead time, where no finite characteristic polynomial exists.
//!
//! Stability: the winding number of `1 + L(jω)` around the origin along the
//! whole Nyquist contour (the jω axis indented to the right around the
//! integrators at `s = 0`, closed at infinity where every loop here rolls
//! off). With no open-loop poles in the right half-plane (true for every law
//! of the paper with positive parameters) the closed loop has `Z = −W`
//! right-half-plane poles, `W` the counter-clockwise winding. The phase of
//! `1 + L` is accumulated on a grid that is refined wherever it turns by more
//! than 0.3 rad between samples, so close passes near −1 are not missed.

use nalgebra::Complex;
use serde::Serialize;

use super::transfer::FrequencyResponse;

/// Lowest frequency of the contour (rad/s); below it the integrator
/// asymptote `K/s^N` is used for the indentation.
pub const OMEGA_MIN: f64 = 1e-4;
/// Highest frequency examined (rad/s); ≈ 1.6 kHz, far above the 12 ms
/// cycle's Nyquist frequency (262 rad/s).
pub const OMEGA_MAX: f64 = 1e4;

/// Result of the Nyquist analysis of one open loop.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Margins {
    /// Closed loop has no right-half-plane poles (and does not pass through −1).
    pub stable: bool,
    /// Closed-loop right-half-plane poles `Z` by the Nyquist criterion.
    pub unstable_poles: i64,
    /// Gain margin, dB, at the phase crossover with the largest `|L|`;
    /// `None` if the locus never crosses the negative real axis.
    pub gain_margin_db: Option<f64>,
    /// Frequency of that phase crossover, rad/s.
    pub phase_crossover_rad_s: Option<f64>,
    /// Smallest phase margin over all gain crossovers (`|L| = 1`), degrees
    /// in (−180, 180]; `None` if `|L|` never reaches 1.
    pub phase_margin_deg: Option<f64>,
    /// Frequency of that gain crossover, rad/s.
    pub gain_crossover_rad_s: Option<f64>,
    /// Extra dead time that would destabilise the loop, s: the minimum over
    /// gain crossovers of `((∠L + π) mod 2π)/ω`; `Some(0)` when the loop is
    /// already unstable; `None` if `|L|` never reaches 1 (infinite).
    pub delay_margin_s: Option<f64>,
    /// `|L(j·OMEGA_MAX)| ≥ 1`: the loop does not roll off inside the examined
    /// band, the verdict may be incomplete.
    pub no_roll_off: bool,
}

/// Samples of `L(jω)` on the refined contour grid.
fn sample(l: &dyn FrequencyResponse) -> Vec<(f64, Complex<f64>)> {
    let ratio = 10f64.powf(1.0 / 100.0);
    let mut coarse = Vec::new();
    let mut w = OMEGA_MIN;
    while w < OMEGA_MAX {
        coarse.push(w);
        w = (w * ratio).min(w + 0.5);
    }
    coarse.push(OMEGA_MAX);
    let mut out: Vec<(f64, Complex<f64>)> = Vec::with_capacity(coarse.len() * 2);
    for pair in coarse.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        let la = l.response(a);
        if out.is_empty() {
            out.push((a, la));
        }
        refine(l, a, la, b, l.response(b), 0, &mut out);
    }
    out
}

/// Pushes points in (a, b] so that `arg(1 + L)` turns < 0.3 rad per step.
fn refine(
    l: &dyn FrequencyResponse,
    a: f64,
    la: Complex<f64>,
    b: f64,
    lb: Complex<f64>,
    depth: u32,
    out: &mut Vec<(f64, Complex<f64>)>,
) {
    let turn = ((lb + 1.0) / (la + 1.0)).arg().abs();
    let mag_jump = (lb - la).norm() > 0.2 * (la + 1.0).norm().min((lb + 1.0).norm()).max(1e-3);
    if (turn > 0.3 || mag_jump) && depth < 24 {
        let m = 0.5 * (a + b);
        let lm = l.response(m);
        refine(l, a, la, m, lm, depth + 1, out);
        refine(l, m, lm, b, lb, depth + 1, out);
    } else {
        out.push((b, lb));
    }
}

/// Bisection for the root of `f` between `a` and `b` (sign change assumed).
fn bisect(f: impl Fn(f64) -> f64, mut a: f64, mut b: f64) -> f64 {
    let fa0 = f(a);
    for _ in 0..60 {
        let m = 0.5 * (a + b);
        if (f(m) > 0.0) == (fa0 > 0.0) {
            a = m;
        } else {
            b = m;
        }
    }
    0.5 * (a + b)
}

/// Nyquist stability and margins of the unity negative-feedback loop `L`.
pub fn analyze(l: &dyn FrequencyResponse) -> Margins {
    let pts = sample(l);
    let n_int = l.integrators() as f64;
    // Phase change of 1 + L along ω ∈ (OMEGA_MIN, OMEGA_MAX).
    let mut phase = 0.0;
    let mut closest = f64::INFINITY;
    for w in pts.windows(2) {
        phase += ((w[1].1 + 1.0) / (w[0].1 + 1.0)).arg();
        closest = closest.min((w[1].1 + 1.0).norm());
    }
    // Indentation around s = 0: the image turns by −N·π; the exact endpoint
    // phases pick the branch.
    let start = pts
        .first()
        .map(|p| p.1 + 1.0)
        .unwrap_or(Complex::new(1.0, 0.0));
    let theta = start.arg();
    let arc = {
        let raw = 2.0 * theta;
        let target = -n_int * std::f64::consts::PI;
        let k = ((target - raw) / std::f64::consts::TAU).round();
        raw + k * std::f64::consts::TAU
    };
    let total = 2.0 * phase + arc;
    let winding = total / std::f64::consts::TAU;
    let unstable_poles = (-winding).round() as i64;
    let marginal = closest < 1e-9;

    let mut gain_x: Vec<f64> = Vec::new();
    let mut phase_x: Vec<(f64, f64)> = Vec::new();
    for w in pts.windows(2) {
        let ((wa, la), (wb, lb)) = (w[0], w[1]);
        if (la.norm() - 1.0) * (lb.norm() - 1.0) < 0.0 {
            gain_x.push(bisect(|x| l.response(x).norm() - 1.0, wa, wb));
        }
        if la.im * lb.im < 0.0 {
            let wx = bisect(|x| l.response(x).im, wa, wb);
            let lx = l.response(wx);
            if lx.re < 0.0 {
                phase_x.push((wx, lx.norm()));
            }
        }
    }
    let gm = phase_x.iter().copied().max_by(|a, b| a.1.total_cmp(&b.1));
    let mut pm: Option<(f64, f64)> = None;
    let mut dm: Option<f64> = None;
    for &wc in &gain_x {
        let arg = l.response(wc).arg();
        let mut p = arg + std::f64::consts::PI; // (0, 2π]
        if p > std::f64::consts::PI {
            p -= std::f64::consts::TAU;
        }
        if pm.is_none_or(|(best, _)| p.to_degrees() < best) {
            pm = Some((p.to_degrees(), wc));
        }
        let rot = (arg + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU);
        let d = rot / wc;
        dm = Some(dm.map_or(d, |m: f64| m.min(d)));
    }
    let stable = unstable_poles == 0 && !marginal;
    Margins {
        stable,
        unstable_poles,
        gain_margin_db: gm.map(|(_, mag)| -20.0 * mag.log10()),
        phase_crossover_rad_s: gm.map(|(w, _)| w),
        phase_margin_deg: pm.map(|(p, _)| p),
        gain_crossover_rad_s: pm.map(|(_, w)| w),
        delay_margin_s: if stable { dm } else { dm.map(|_| 0.0) },
        no_roll_off: l.response(OMEGA_MAX).norm() >= 1.0,
    }
}

/// Nyquist plot points `(Re L, Im L)` for ω on the analysis grid (ω > 0).
pub(crate) fn nyquist_points(l: &dyn FrequencyResponse) -> Vec<(f64, f64)> {
    sample(l).into_iter().map(|(_, c)| (c.re, c.im)).collect()
}

/// Nichols chart points `(phase °, unwrapped, gain dB)` for ω on the grid,
/// the presentation of the paper's Fig. 16.
pub(crate) fn nichols_points(l: &dyn FrequencyResponse) -> Vec<(f64, f64)> {
    let pts = sample(l);
    let mut out = Vec::with_capacity(pts.len());
    let mut phase = pts.first().map(|p| p.1.arg()).unwrap_or(0.0);
    let mut prev = pts.first().map(|p| p.1).unwrap_or(Complex::new(1.0, 0.0));
    for (_, c) in pts {
        phase += (c / prev).arg();
        prev = c;
        out.push((phase.to_degrees(), 20.0 * c.norm().log10()));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::polynomial::Polynomial;
    use crate::analysis::transfer::TransferFunction;

    /// `K e^{-sT}/s`.
    fn integrator_with_delay(k: f64, t: f64) -> TransferFunction {
        TransferFunction::rational(Polynomial::constant(k), Polynomial::new(vec![0.0, 1.0]))
            .with_dead_time(t)
    }

    #[test]
    fn integrator_with_dead_time_textbook_margins() {
        // |L| = K/ω ⇒ ω_c = K; ∠L = −90° − ωT ⇒ PM = 90° − K·T·180/π;
        // delay margin = (π/2)/K − T; phase crossover at ωT = π/2,
        // |L| = 2KT/π ⇒ GM = π/(2KT).
        let (k, t) = (2.0, 0.1);
        let m = analyze(&integrator_with_delay(k, t));
        assert!(m.stable);
        assert!((m.gain_crossover_rad_s.unwrap() - k).abs() < 1e-9);
        let pm = 90.0 - k * t * 180.0 / std::f64::consts::PI;
        assert!((m.phase_margin_deg.unwrap() - pm).abs() < 1e-7);
        let dm = std::f64::consts::FRAC_PI_2 / k - t;
        assert!((m.delay_margin_s.unwrap() - dm).abs() < 1e-9);
        let gm = 20.0 * (std::f64::consts::PI / (2.0 * k * t)).log10();
        assert!((m.gain_margin_db.unwrap() - gm).abs() < 1e-7);
    }

    #[test]
    fn pure_integrator_delay_margin() {
        // T = 0: PM = 90°, delay margin (π/2)/K, no phase crossover.
        let m = analyze(&integrator_with_delay(4.0, 0.0));
        assert!(m.stable);
        assert!((m.phase_margin_deg.unwrap() - 90.0).abs() < 1e-9);
        assert!((m.delay_margin_s.unwrap() - std::f64::consts::FRAC_PI_2 / 4.0).abs() < 1e-9);
        assert!(m.gain_margin_db.is_none());
    }

    #[test]
    fn integrator_with_too_much_delay_is_unstable() {
        // K·T > π/2 ⇒ unstable (GM < 0); Nyquist counts two RHP poles.
        let m = analyze(&integrator_with_delay(2.0, 1.0));
        assert!(!m.stable);
        assert_eq!(m.unstable_poles, 2);
        assert!(m.gain_margin_db.unwrap() < 0.0);
    }

    #[test]
    fn type_zero_first_order_with_delay() {
        // K e^{-sT}/(1 + τ s) with K < 1 is stable for any delay; K = 10,
        // τ = 1, T = 0.5: phase crossover where atan(ω) + 0.5ω = π, |L| > 1 ⇒ unstable.
        let weak = TransferFunction::first_order(0.5, 1.0).with_dead_time(0.5);
        assert!(analyze(&weak).stable);
        let strong = TransferFunction::first_order(10.0, 1.0).with_dead_time(0.5);
        assert!(!analyze(&strong).stable);
    }
}
