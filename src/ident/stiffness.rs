//! The environment stiffness `c_E` (eq. 10) from the contact force and the position
//! along n: `F = c_E·(X − X_E)` while in contact, a straight line in `X`.
//!
//! Exponentially weighted least squares of `F` on `X` over the contact samples
//! (memory `window`). The sums are **centred** (a weighted Welford update of the
//! means and the co-moments), so a press that stands still at X ≈ 5.6 mm keeps
//! `Σw(X − X̄)²` exact down to zero instead of taking it as the difference of two
//! large raw sums (`ΣwX² − n·X̄²`, which cancels catastrophically under forgetting and
//! produced a slope of noise with zero uncertainty).
//!
//! The slope's uncertainty has two parts:
//! - the sensor noise (and everything else the line does not explain): the residual
//!   variance `s²` over `Σw(X − X̄)²` — with weights ≤ 1 this bounds the weighted
//!   least-squares variance from above;
//! - the quantisation of `RIst` (step `q`, the controller's decimals): each position
//!   carries an error `u` of variance `σ_u² = q²/12`, and the slope moves by
//!   `−c·Σw(X − X̄)u / Σw(X − X̄)²` (errors in the variables). Independent errors
//!   would only attenuate it by `c·σ_u²/v_X` (`v_X` the weighted variance of the
//!   measured positions), but a press standing still repeats *one* error for
//!   thousands of samples: with errors as correlated as they can be the slope's
//!   standard deviation is `c·σ_u/√v_X` (Cauchy–Schwarz), and that is the term added.
//!
//! An estimate is **trusted** with ≥ 5 samples, a relative standard error below 3 %
//! and positions spread over at least [`MIN_SPREAD_QUANTA`] steps of `q`; a trusted
//! fit less precise than the one before and agreeing with it does not replace it
//! (the excitation fading from memory keeps its best value). While the
//! data cannot support a trusted value (no excitation, out of contact) the last
//! trusted one is **held**; the sums restart after the contact was lost (a new
//! contact may meet the surface elsewhere). Allocation free.

/// Cycles below the contact threshold after which the sums restart.
const LOST_AFTER: u32 = 5;
/// Force-to-position lags searched, cycles (0 ..= MAX_LAG): a sensor stream that
/// reaches the cycle later than `RIst` pairs each force with an earlier position.
pub const MAX_LAG: usize = 3;
/// Least spread of the positions behind a trusted fit, in steps of the resolution.
pub const MIN_SPREAD_QUANTA: f64 = 10.0;
/// Largest relative standard error of a trusted fit.
pub const MAX_RELATIVE_STD: f64 = 0.03;
/// Fewest (effective) samples behind a trusted fit.
const MIN_SAMPLES: f64 = 5.0;

/// A stiffness estimate.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct StiffnessEstimate {
    /// `c_E`, N/mm.
    pub stiffness: f64,
    /// Its standard error, N/mm (sensor noise and the quantisation of `X`).
    pub stiffness_std: f64,
    /// `X_E`, mm along n (same frame as the positions fed).
    pub surface: f64,
    /// Effective number of samples.
    pub samples: f64,
    /// Spread of the positions, mm (√ of the weighted variance).
    pub spread: f64,
    /// Cycles by which the force lags the position (the best-fitting alignment).
    pub lag_cycles: usize,
}

/// A fitted line `F = c·(X − X_E)`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Line {
    c: f64,
    std: f64,
    surface: f64,
    /// Residual variance.
    variance: f64,
    spread: f64,
}

/// Centred, exponentially weighted sums of one alignment: the total weight, the
/// weighted means and the co-moments about them.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Sums {
    n: f64,
    mx: f64,
    mf: f64,
    cxx: f64,
    cxf: f64,
    cff: f64,
}

impl Sums {
    /// The old samples' weights times `l`, the new one's 1 (West's weighted update:
    /// `C' = l·C + (l·n/n')·δ_x·δ_f` with `δ` from the old means).
    fn add(&mut self, l: f64, x: f64, f: f64) {
        let old = self.n * l;
        let n = old + 1.0;
        let (dx, df) = (x - self.mx, f - self.mf);
        let k = old / n;
        self.mx += dx / n;
        self.mf += df / n;
        self.cxx = self.cxx * l + k * dx * dx;
        self.cxf = self.cxf * l + k * dx * df;
        self.cff = self.cff * l + k * df * df;
        self.n = n;
    }

    /// The line, with the position error variance `vu` (= q²/12) in its uncertainty.
    fn fit(&self, vu: f64) -> Option<Line> {
        if self.n < 3.0 || self.cxx.is_nan() || self.cxx <= 0.0 {
            return None;
        }
        let c = self.cxf / self.cxx;
        if !(c.is_finite() && c > 0.0) {
            return None;
        }
        let s2 = (self.cff - c * self.cxf).max(0.0) / (self.n - 2.0).max(1.0);
        let vx = self.cxx / self.n;
        // The errors in X, correlated as they can be (see the module docs).
        let eiv = c * (vu / vx).sqrt();
        Some(Line {
            c,
            std: (s2 / self.cxx + eiv * eiv).sqrt(),
            surface: self.mx - self.mf / c,
            variance: s2,
            spread: vx.sqrt(),
        })
    }
}

/// Whether a new trusted fit replaces the trusted one: unless it is less precise and
/// agrees with it (within 2σ of both), as the same data fading from memory do — the
/// more precise value is kept; a value that disagrees is a changed cell.
fn replaces(new: &StiffnessEstimate, old: &StiffnessEstimate) -> bool {
    new.stiffness_std <= old.stiffness_std
        || (new.stiffness - old.stiffness).abs() > 2.0 * new.stiffness_std.hypot(old.stiffness_std)
}

/// Recursive estimator of `c_E`.
#[derive(Debug, Clone, PartialEq)]
pub struct StiffnessEstimator {
    min_force: f64,
    forget: f64,
    /// Resolution of the positions, mm.
    quantum: f64,
    sums: [Sums; MAX_LAG + 1],
    /// Recent positions, newest first (for the lagged alignments).
    positions: [f64; MAX_LAG + 1],
    known: usize,
    below: u32,
    trusted: Option<StiffnessEstimate>,
    /// Whether the last sample's fit was trusted (else the estimate is held).
    supported: bool,
}

impl StiffnessEstimator {
    /// Samples count as contact above `min_force` (N); memory `window` (s) at cycle
    /// `h` (s); positions reported with resolution `quantum` (mm, 0: exact).
    pub fn new(min_force: f64, h: f64, window: f64, quantum: f64) -> Self {
        let forget = if h > 0.0 && window.is_finite() && window > 0.0 {
            (-h / window).exp()
        } else {
            1.0
        };
        Self {
            min_force: if min_force.is_finite() {
                min_force
            } else {
                0.0
            },
            forget,
            quantum: if quantum.is_finite() && quantum > 0.0 {
                quantum
            } else {
                0.0
            },
            sums: [Sums::default(); MAX_LAG + 1],
            positions: [0.0; MAX_LAG + 1],
            known: 0,
            below: 0,
            trusted: None,
            supported: false,
        }
    }

    /// One usable sample of consecutive cycles: position `x` (mm) and pressing force
    /// `f` (N). (A gap in the stream: call [`restart`](Self::restart).)
    pub fn push(&mut self, x: f64, f: f64) {
        self.supported = false;
        if !(x.is_finite() && f.is_finite()) {
            return;
        }
        self.positions.rotate_right(1);
        self.positions[0] = x;
        self.known = (self.known + 1).min(MAX_LAG + 1);
        if f <= self.min_force {
            self.below += 1;
            if self.below >= LOST_AFTER {
                self.clear_sums();
            }
            return;
        }
        self.below = 0;
        for lag in 0..self.known {
            if let (Some(s), Some(xl)) = (self.sums.get_mut(lag), self.positions.get(lag)) {
                s.add(self.forget, *xl, f);
            }
        }
        if let Some(e) = self.current()
            && self.trustworthy(&e)
        {
            if self.trusted.is_none_or(|t| replaces(&e, &t)) {
                self.trusted = Some(e);
            }
            self.supported = true;
        }
    }

    /// Whether a fit supports a value: enough samples, a small relative error, and
    /// positions spread over enough steps of the resolution.
    fn trustworthy(&self, e: &StiffnessEstimate) -> bool {
        e.samples >= MIN_SAMPLES
            && e.stiffness_std < MAX_RELATIVE_STD * e.stiffness
            && e.spread > 0.0
            && e.spread >= MIN_SPREAD_QUANTA * self.quantum
    }

    fn clear_sums(&mut self) {
        self.sums = [Sums::default(); MAX_LAG + 1];
    }

    /// The fit of the samples in memory, trusted or not: the alignment with the
    /// smallest residual.
    pub fn current(&self) -> Option<StiffnessEstimate> {
        let vu = self.quantum * self.quantum / 12.0;
        let n0 = self.sums.first().map_or(0.0, |s| s.n);
        let mut best: Option<(usize, Line)> = None;
        for (lag, s) in self.sums.iter().enumerate() {
            // Every alignment must have seen (almost) the same samples to compare.
            if s.n + 1.0 < n0 {
                continue;
            }
            if let Some(f) = s.fit(vu)
                && best.is_none_or(|(_, b)| f.variance < b.variance)
            {
                best = Some((lag, f));
            }
        }
        let (lag, l) = best?;
        Some(StiffnessEstimate {
            stiffness: l.c,
            stiffness_std: l.std,
            surface: l.surface,
            samples: self.sums.get(lag).map_or(0.0, |s| s.n),
            spread: l.spread,
            lag_cycles: lag,
        })
    }

    /// The last trusted estimate (see the module docs), held while the data do not
    /// support a new one.
    pub fn estimate(&self) -> Option<StiffnessEstimate> {
        self.trusted
    }

    /// Whether the last sample's data supported the estimate (`false`: it is held,
    /// or there is none).
    pub fn supported(&self) -> bool {
        self.supported
    }

    /// A gap in the stream, or a new contact elsewhere (a new session): the sums
    /// restart, the trusted value stays.
    pub fn restart(&mut self) {
        self.clear_sums();
        self.known = 0;
        self.below = 0;
        self.supported = false;
    }

    /// Forgets everything.
    pub fn reset(&mut self) {
        self.restart();
        self.trusted = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slope_of_eq_10_with_noise_and_held_without_excitation() {
        let mut e = StiffnessEstimator::new(5.0, 0.012, 2.0, 0.0);
        let mut noise = crate::sim::noise::Gaussian::new(3);
        // An impact: X rises 0.6 mm into a 200 N/mm surface at 4.0 mm.
        for k in 0..6 {
            let x = 4.0 + 0.1 * f64::from(k) + 0.05;
            e.push(x, 200.0 * (x - 4.0) + 0.15 * noise.normal());
        }
        let first = e.estimate().unwrap();
        assert!((first.stiffness - 200.0).abs() < 0.05 * 200.0, "{first:?}");
        assert!((first.surface - 4.0).abs() < 0.01, "{first:?}");
        // Standing still for 10 s: nothing new, and nothing wrong either.
        for _ in 0..800 {
            e.push(4.25, 50.0 + 0.15 * noise.normal());
        }
        let held = e.estimate().unwrap();
        assert!((held.stiffness - 200.0).abs() < 0.05 * 200.0, "{held:?}");
        assert_eq!(held.lag_cycles, 0);
        // Lifting off restarts the sums; the trusted value stays.
        for _ in 0..10 {
            e.push(3.0, 0.0);
        }
        assert!(e.current().is_none());
        assert_eq!(e.estimate(), Some(held));
        // A press that never moved cannot give a stiffness at all.
        let mut still = StiffnessEstimator::new(5.0, 0.012, 2.0, 0.0);
        for _ in 0..800 {
            still.push(4.25, 50.0 + 0.15 * noise.normal());
        }
        assert_eq!(still.estimate(), None);
    }

    #[test]
    fn a_force_one_cycle_late_is_aligned() {
        // The force of X[k−1] arrives with X[k] (a sensor stream a cycle behind RIst).
        let mut e = StiffnessEstimator::new(2.0, 0.012, 2.0, 0.0);
        let mut prev = 4.0f64;
        for k in 0..40 {
            // Into the surface at 4 mm at 0.1 mm/cycle, then coming to rest at 4.5 mm
            // (a landing): unaligned, the slope would be biased.
            let k = f64::from(k);
            let x = if k < 4.0 {
                4.0 + 0.1 * k
            } else {
                4.5 - 0.1 * (-(k - 4.0) / 1.0).exp()
            };
            e.push(x, 82.0 * (prev - 4.0).max(0.0));
            prev = x;
        }
        let est = e.estimate().unwrap();
        assert_eq!(est.lag_cycles, 1, "{est:?}");
        assert!((est.stiffness - 82.0).abs() < 1e-6, "{est:?}");
    }

    /// `x` as `RIst` reports it with 4 decimals.
    fn quantised(x: f64) -> f64 {
        (x / 1e-4).round() * 1e-4
    }

    /// An 82 N/mm surface at 5.0 mm, the demo's cell: `F` of the true position.
    fn spring(x: f64) -> f64 {
        82.0 * (x - 5.0).max(0.0)
    }

    /// Whether an estimate is right or honest: within 3σ of 82 N/mm.
    fn honest(e: &StiffnessEstimate) -> bool {
        (e.stiffness - 82.0).abs() <= 3.0 * e.stiffness_std
    }

    #[test]
    fn a_press_standing_still_on_quantised_positions_holds_or_says_it_cannot_tell() {
        for noise_n in [0.0, 0.05, 0.5] {
            let mut noise = crate::sim::noise::Gaussian::new(7);
            // The true position creeps within a step of the resolution, across the
            // boundary between two values RIst can show, for 10 min (the memory 2 s).
            let still = |k: usize| 5.609_76 + 0.6e-4 * (k as f64 * 0.003).sin();
            let mut never_moved = StiffnessEstimator::new(5.0, 0.012, 2.0, 1e-4);
            let mut landed = StiffnessEstimator::new(5.0, 0.012, 2.0, 1e-4);
            // The landing: 0.6 mm into the surface at 10 mm/s, then the still press.
            for k in 0..60 {
                let x = 5.0 + 0.01 * f64::from(k).min(61.0);
                landed.push(quantised(x), spring(x) + noise_n * noise.normal());
            }
            let first = landed.estimate().expect("identified in the landing");
            assert!(landed.supported() && honest(&first), "{noise_n}: {first:?}");
            let mut held_at = None;
            for k in 0..50_000 {
                let x = still(k);
                let f = spring(x) + noise_n * noise.normal();
                never_moved.push(quantised(x), f);
                landed.push(quantised(x), f);
                assert_eq!(never_moved.estimate(), None, "{noise_n}: cycle {k}");
                let e = landed.estimate().expect("held");
                assert!(honest(&e), "{noise_n}: cycle {k}: {e:?}");
                if !landed.supported() && held_at.is_none() {
                    held_at = Some(k);
                }
                if held_at.is_some() {
                    assert!(!landed.supported(), "{noise_n}: cycle {k}: {e:?}");
                }
            }
            // The landing's data are forgotten within a minute: held, not re-fitted.
            assert!(held_at.is_some_and(|k| k < 5_000), "{noise_n}: {held_at:?}");
            assert!((landed.estimate().unwrap().stiffness - 82.0).abs() < 0.03 * 82.0);
        }
    }

    #[test]
    fn an_excited_press_on_quantised_positions_identifies_within_a_few_percent() {
        let mut noise = crate::sim::noise::Gaussian::new(11);
        // Never landed: pressing at 5.6 mm with X chirped ±50 µm (0.2 … 3 Hz) or in
        // steps of ±40 µm, 0.5 N of sensor noise.
        for (name, x_of) in [
            (
                "chirp",
                Box::new(|t: f64| {
                    let phase = std::f64::consts::TAU * (0.2 * t + 2.8 * t * t / 40.0);
                    5.6 + 0.05 * phase.sin()
                }) as Box<dyn Fn(f64) -> f64>,
            ),
            (
                "steps",
                Box::new(|t: f64| {
                    5.6 + if (t / 0.5) as u64 % 2 == 0 {
                        0.04
                    } else {
                        -0.04
                    }
                }),
            ),
        ] {
            let mut e = StiffnessEstimator::new(5.0, 0.012, 2.0, 1e-4);
            for k in 0..1_700 {
                let x = x_of(k as f64 * 0.012);
                e.push(quantised(x), spring(x) + 0.5 * noise.normal());
                if k > 400 {
                    let est = e.estimate().unwrap_or_else(|| panic!("{name}: cycle {k}"));
                    assert!(e.supported(), "{name}: cycle {k}: {est:?}");
                    assert!(honest(&est), "{name}: cycle {k}: {est:?}");
                    assert!(
                        (est.stiffness - 82.0).abs() < 0.03 * 82.0,
                        "{name}: {est:?}"
                    );
                }
            }
        }
    }
}
