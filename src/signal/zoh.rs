//! The zero-order-hold discretisation of a first-order lag with dead time,
//! shared by the plant model, the approach's lag model and the analysis.

/// The exact zero-order-hold discretisation of `e^{−sT_d}/(1 + T·s)` at the cycle `h`
/// (eq. 9, see the module docs): `y[k+1] = a·y[k] + b₁·u[k−d−1] + b₀·u[k−d]`. The one
/// computation behind `analysis::discrete::DiscretePlant`, `sim::plant`, the approach's lag model and the
/// adaptive design.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Zoh {
    /// Whole cycles of dead time `d` (saturating at `usize::MAX`).
    pub delay: usize,
    /// `e^{−h/T}` (0 for `T = 0`).
    pub a: f64,
    /// Weight of `u[k−d−1]` (the fractional dead time `τ`).
    pub b1: f64,
    /// Weight of `u[k−d]`.
    pub b0: f64,
}

impl Zoh {
    /// The coefficients for a finite `time_constant ≥ 0`, `dead_time ≥ 0` and
    /// `cycle > 0`, all in seconds: the caller checks them, and bounds `delay`. A dead
    /// time within 1e-9 cycles of a whole number of cycles is that number.
    pub fn new(time_constant: f64, dead_time: f64, cycle: f64) -> Self {
        let cycles = dead_time / cycle;
        // Snap dead times that are a whole number of cycles up to float noise.
        let snapped = cycles.round();
        let (d, tau) = if (cycles - snapped).abs() < 1e-9 {
            (snapped, 0.0)
        } else {
            (cycles.floor(), (cycles - cycles.floor()) * cycle)
        };
        let (a, b1, b0) = if time_constant == 0.0 {
            // With T = 0 the output follows the delayed input at once; the split
            // at τ then only matters as "which input holds at the sample instant".
            if tau > 0.0 {
                (0.0, 1.0, 0.0)
            } else {
                (0.0, 0.0, 1.0)
            }
        } else {
            let a = (-cycle / time_constant).exp();
            let a_tau = (-(cycle - tau) / time_constant).exp();
            (a, a_tau - a, 1.0 - a_tau)
        };
        Self {
            delay: d as usize,
            a,
            b1,
            b0,
        }
    }
}
