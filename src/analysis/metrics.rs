//! Experiment metrics from sampled force traces.
//!
//! # Experiment metrics (definitions)
//!
//! Inputs: samples `(t_i, F_i)` (s, N; `t` non-decreasing) and segments
//! `[start_s, end_s)` of the setpoint schedule, each with its setpoint. A
//! sample belongs to a segment if `start_s ≤ t < end_s` (the last segment
//! also takes `t = end_s`). Defaults of [`MetricsConfig`] in brackets.
//!
//! Per segment:
//! - **`steady_state_force_n`** — mean force over the *steady-state window*,
//!   the last 20 % of the segment's duration (`t ≥ end − 0.2·(end − start)`)
//!   [`steady_window_fraction = 0.2`]; if no sample falls in it, the last sample.
//! - **`overshoot_pct`** — with `initial` the force at the segment start (the
//!   last sample at or before `start_s`, else the first sample of the segment),
//!   `final` = steady-state force and `dir = sign(final − initial)`:
//!   `max(0, max_i dir·(F_i − final)) / |final − initial| · 100`.
//!   0 when `|final − initial|` is below the settling band floor (no step to
//!   speak of), and 0 when the excursion is not larger than half the
//!   steady-state window's peak-to-peak (a residual slow approach or ripple
//!   around the window mean is not an overshoot).
//! - **`settling_time_s`** — time after `start_s` from which the force stays
//!   within `final ± max(2 %·|final|, 0.5 N)` [`settle_band_fraction = 0.02`,
//!   `settle_band_min_n = 0.5`] until the segment end; the exit from the band
//!   is interpolated linearly between samples. 0 if it never leaves the band;
//!   `null` if the last sample is still outside.
//! - **`oscillation_pp_n`** — `max F − min F` over the steady-state window.
//!
//! Whole run:
//! - **`time_to_contact_s`** — first `t` (trace time) with `F > 1 N`
//!   [`MetricsConfig::contact_threshold_n`]; `null` if never.
//! - **`peak_force_n`** — largest force sample; **`final_force_n`** — the last sample.
//! - **`stable`** — true iff (a) every force sample is finite and
//!   `|F| ≤ 10⁴ N` [`MetricsConfig::force_bound_n`], and (b) in the *final window* (the
//!   steady-state window of the last segment, or the last 20 % of the trace
//!   without segments) the peak-to-peak force is at most
//!   `max(10 %·|mean|, 1 N)` [`stable_pp_fraction`, `stable_pp_min_n`], **or**
//!   the oscillation is dying out: its peak-to-peak is at most half
//!   [`decay_ratio = 0.5`] of that in the window of equal length just before.
//!   A sustained limit cycle (e.g. a loop that went unstable and now bounces
//!   off the surface) is therefore *not* stable, even though it is bounded.
//!
//! A pass (the robot's own path moving the tool, [`pass`]): over the samples
//! with `from ≤ t ≤ to` (motion start to stop, ramps included), with the
//! target force `F_d` of each sample:
//! - **`rms_error_n`** — `√(mean (F − F_d)²)`; **`max_error_n`** — `max |F − F_d|`.
//! - **`contact_losses`** — runs of consecutive samples with `F ≤ 1 N`
//!   [`MetricsConfig::contact_threshold_n`] after the first sample above it;
//!   **`longest_loss_s`** — the longest such run (samples × their spacing).
//! - **`outside_tolerance_s`** — total time with `|F − F_d| > tolerance_n`.

use serde::Serialize;
use thiserror::Error;

/// Why metrics could not be computed.
#[derive(Debug, Error, PartialEq)]
pub enum MetricsError {
    /// `t` and `force` differ in length.
    #[error("metrics: trace has {t} time stamps but {force} force samples")]
    LengthMismatch {
        /// Number of time stamps.
        t: usize,
        /// Number of force samples.
        force: usize,
    },
    /// No samples at all.
    #[error("metrics: the trace is empty")]
    Empty,
    /// A time stamp is not finite or goes backwards.
    #[error("metrics: time stamp at sample {index} is not finite or decreases")]
    BadTime {
        /// Sample index.
        index: usize,
    },
    /// A segment has a non-finite or empty interval.
    #[error("metrics: segment {index} [{start_s}, {end_s}) is not a valid interval")]
    BadSegment {
        /// Segment index.
        index: usize,
        /// Start, s.
        start_s: f64,
        /// End, s.
        end_s: f64,
    },
    /// A segment contains no sample.
    #[error("metrics: segment {index} [{start_s}, {end_s}) contains no sample")]
    EmptySegment {
        /// Segment index.
        index: usize,
        /// Start, s.
        start_s: f64,
        /// End, s.
        end_s: f64,
    },
}

/// Thresholds of the definitions (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MetricsConfig {
    /// Fraction of a segment at its end that is the steady-state window.
    pub steady_window_fraction: f64,
    /// Settling band relative to the steady-state force.
    pub settle_band_fraction: f64,
    /// Smallest settling band, N.
    pub settle_band_min_n: f64,
    /// Force above which the tool is in contact, N.
    pub contact_threshold_n: f64,
    /// Allowed final peak-to-peak relative to the final mean force.
    pub stable_pp_fraction: f64,
    /// Allowed final peak-to-peak at least, N.
    pub stable_pp_min_n: f64,
    /// A final peak-to-peak at most this fraction of the previous window's counts as decaying.
    pub decay_ratio: f64,
    /// Largest plausible force, N.
    pub force_bound_n: f64,
}

impl Default for MetricsConfig {
    fn default() -> Self {
        Self {
            steady_window_fraction: 0.2,
            settle_band_fraction: 0.02,
            settle_band_min_n: 0.5,
            contact_threshold_n: 1.0,
            stable_pp_fraction: 0.1,
            stable_pp_min_n: 1.0,
            decay_ratio: 0.5,
            force_bound_n: 1e4,
        }
    }
}

/// A sampled force trace.
#[derive(Debug, Clone, Copy)]
pub struct Trace<'a> {
    /// Time stamps, s, non-decreasing.
    pub t: &'a [f64],
    /// Contact force, N.
    pub force: &'a [f64],
}

/// One segment of the setpoint schedule.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SegmentSpec {
    /// Start, s.
    pub start_s: f64,
    /// End, s.
    pub end_s: f64,
    /// Setpoint during the segment (force N, or the law's reference).
    pub setpoint: f64,
}

/// Metrics of one segment.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SegmentMetrics {
    /// Start, s.
    pub start_s: f64,
    /// End, s.
    pub end_s: f64,
    /// Setpoint.
    pub setpoint: f64,
    /// Mean force over the steady-state window, N.
    pub steady_state_force_n: f64,
    /// Overshoot in the step direction, %.
    pub overshoot_pct: f64,
    /// Settling time after the segment start, s; `None` if never settled.
    pub settling_time_s: Option<f64>,
    /// Peak-to-peak force over the steady-state window, N.
    pub oscillation_pp_n: f64,
}

/// Metrics of one experiment run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExperimentMetrics {
    /// Scenario name.
    pub scenario: String,
    /// Law name.
    pub law: String,
    /// See the module documentation.
    pub stable: bool,
    /// First time the force exceeds the contact threshold, s.
    pub time_to_contact_s: Option<f64>,
    /// Largest force, N.
    pub peak_force_n: f64,
    /// Last force sample, N.
    pub final_force_n: f64,
    /// Per-segment metrics.
    pub segments: Vec<SegmentMetrics>,
    /// The pass of the robot's own path (`[robot.path]`), if it has one and
    /// the law's target is a force.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pass: Option<PassMetrics>,
}

/// The force error over a pass (see the module documentation).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PassMetrics {
    /// Motion start, s.
    pub from_s: f64,
    /// Motion stop, s.
    pub to_s: f64,
    /// Samples in the pass.
    pub samples: usize,
    /// RMS of `F − F_d`, N.
    pub rms_error_n: f64,
    /// Largest `|F − F_d|`, N.
    pub max_error_n: f64,
    /// Times the contact was lost.
    pub contact_losses: u32,
    /// Longest loss, s.
    pub longest_loss_s: f64,
    /// The tolerance `outside_tolerance_s` counts against, N.
    pub tolerance_n: f64,
    /// Time with `|F − F_d| > tolerance_n`, s.
    pub outside_tolerance_s: f64,
}

impl PassMetrics {
    /// One line for the text outputs (`experiment`, `sim`).
    pub fn summary(&self) -> String {
        format!(
            "pass {:.2}–{:.2} s ({} samples): force error RMS {:.2} N, max {:.2} N; contact lost {} × (longest {:.3} s); outside ±{} N for {:.3} s",
            self.from_s,
            self.to_s,
            self.samples,
            self.rms_error_n,
            self.max_error_n,
            self.contact_losses,
            self.longest_loss_s,
            self.tolerance_n,
            self.outside_tolerance_s
        )
    }
}

/// The metrics of a pass over `from_s ≤ t ≤ to_s`: `force[i]` against
/// `target[i]` (N). `None` when no sample falls in the interval.
pub fn pass(
    t: &[f64],
    force: &[f64],
    target: &[f64],
    from_s: f64,
    to_s: f64,
    tolerance_n: f64,
    cfg: &MetricsConfig,
) -> Option<PassMetrics> {
    let idx: Vec<usize> = (0..t.len().min(force.len()).min(target.len()))
        .filter(|&i| t[i] >= from_s && t[i] <= to_s)
        .collect();
    if idx.is_empty() {
        return None;
    }
    let dt = if idx.len() > 1 {
        (t[idx[idx.len() - 1]] - t[idx[0]]) / (idx.len() - 1) as f64
    } else {
        0.0
    };
    let (mut sq, mut max, mut outside) = (0.0, 0.0f64, 0usize);
    let (mut losses, mut run, mut longest) = (0u32, 0usize, 0usize);
    let mut touched = force[..idx[0]].iter().any(|v| *v > cfg.contact_threshold_n);
    for &i in &idx {
        let e = force[i] - target[i];
        sq += e * e;
        max = max.max(e.abs());
        if e.abs() > tolerance_n {
            outside += 1;
        }
        if force[i] > cfg.contact_threshold_n {
            touched = true;
            run = 0;
        } else if touched {
            if run == 0 {
                losses += 1;
            }
            run += 1;
            longest = longest.max(run);
        }
    }
    Some(PassMetrics {
        from_s,
        to_s,
        samples: idx.len(),
        rms_error_n: (sq / idx.len() as f64).sqrt(),
        max_error_n: max,
        contact_losses: losses,
        longest_loss_s: longest as f64 * dt,
        tolerance_n,
        outside_tolerance_s: outside as f64 * dt,
    })
}

/// The tolerance of a pass's `outside_tolerance_s`, N (issue 18's bound on
/// the largest error).
pub const PASS_TOLERANCE_N: f64 = 10.0;

/// The tangential speed above which the tool counts as moving along the
/// surface, mm/s: well above RIst's quantisation over a [`MOTION_HALF_WINDOW`]
/// difference (0.001 mm over 72 ms ≈ 0.014 mm/s), well below any path speed.
pub const MOTION_SPEED_MM_S: f64 = 1.0;

/// Half the window of the central difference [`motion_interval`] takes, samples.
pub const MOTION_HALF_WINDOW: usize = 3;

/// When the tool moved along the surface: from the first to the last sample whose
/// speed perpendicular to the contact direction `n` (a central difference of the
/// positions over ±[`MOTION_HALF_WINDOW`] samples) exceeds `min_speed` (mm/s). A
/// recording has no programmed motion start and stop, so `report` takes the measured
/// motion (RIst): it starts later and ends later than the program's by the robot's
/// lag. `None` when the tool never moves (NaN positions never count as moving).
pub fn motion_interval(
    t: &[f64],
    position: &[[f64; 3]],
    n: [f64; 3],
    min_speed: f64,
) -> Option<(f64, f64)> {
    let n = nalgebra::Vector3::from(n);
    let n = n.try_normalize(1e-12)?;
    let len = t.len().min(position.len());
    let h = MOTION_HALF_WINDOW;
    let moving = |i: usize| {
        let (a, b) = (i.checked_sub(h)?, i + h);
        if b >= len {
            return None;
        }
        let d = nalgebra::Vector3::from(position[b]) - nalgebra::Vector3::from(position[a]);
        let tangential = d - n * d.dot(&n);
        let dt = t[b] - t[a];
        (dt > 0.0 && tangential.norm() / dt > min_speed).then_some(t[i])
    };
    let from = (0..len).find_map(moving)?;
    let to = (0..len).rev().find_map(moving)?;
    Some((from, to))
}

/// Segments from a schedule of `(start time s, setpoint)` steps, the last
/// ending at `end_s`. Steps at or after `end_s` are dropped.
pub(crate) fn segments_from_schedule(steps: &[(f64, f64)], end_s: f64) -> Vec<SegmentSpec> {
    let mut out = Vec::with_capacity(steps.len());
    for (i, &(start_s, setpoint)) in steps.iter().enumerate() {
        let end = steps.get(i + 1).map_or(end_s, |n| n.0.min(end_s));
        if start_s < end {
            out.push(SegmentSpec {
                start_s,
                end_s: end,
                setpoint,
            });
        }
    }
    out
}

/// Segments from a sampled setpoint trace: a new segment wherever the setpoint changes.
pub(crate) fn segments_from_setpoint(t: &[f64], setpoint: &[f64]) -> Vec<SegmentSpec> {
    let mut steps: Vec<(f64, f64)> = Vec::new();
    for (&ti, &si) in t.iter().zip(setpoint) {
        if steps.last().is_none_or(|l| l.1 != si) {
            steps.push((ti, si));
        }
    }
    segments_from_schedule(&steps, t.last().copied().unwrap_or(0.0))
}

/// Index range of the samples in `[start, end)` (`[start, end]` if `last`).
fn range(t: &[f64], start: f64, end: f64, last: bool) -> (usize, usize) {
    let lo = t.partition_point(|&x| x < start);
    let hi = if last {
        t.partition_point(|&x| x <= end)
    } else {
        t.partition_point(|&x| x < end)
    };
    (lo, hi.max(lo))
}

fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len().max(1) as f64
}

fn peak_to_peak(x: &[f64]) -> f64 {
    let (lo, hi) = x
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    if x.is_empty() { 0.0 } else { hi - lo }
}

/// Computes all metrics of one run.
pub fn compute(
    scenario: &str,
    law: &str,
    trace: &Trace<'_>,
    segments: &[SegmentSpec],
    cfg: &MetricsConfig,
) -> Result<ExperimentMetrics, MetricsError> {
    let (t, f) = (trace.t, trace.force);
    if t.len() != f.len() {
        return Err(MetricsError::LengthMismatch {
            t: t.len(),
            force: f.len(),
        });
    }
    if t.is_empty() {
        return Err(MetricsError::Empty);
    }
    for (i, w) in t.windows(2).enumerate() {
        if !w[1].is_finite() || w[1] < w[0] {
            return Err(MetricsError::BadTime { index: i + 1 });
        }
    }
    if !t[0].is_finite() {
        return Err(MetricsError::BadTime { index: 0 });
    }

    let mut out = Vec::with_capacity(segments.len());
    for (index, s) in segments.iter().enumerate() {
        if !(s.start_s.is_finite() && s.end_s.is_finite() && s.start_s < s.end_s) {
            return Err(MetricsError::BadSegment {
                index,
                start_s: s.start_s,
                end_s: s.end_s,
            });
        }
        let last = index + 1 == segments.len();
        let (lo, hi) = range(t, s.start_s, s.end_s, last);
        if lo >= hi {
            return Err(MetricsError::EmptySegment {
                index,
                start_s: s.start_s,
                end_s: s.end_s,
            });
        }
        out.push(segment(t, f, lo, hi, s, cfg));
    }

    let finite = f.iter().all(|v| v.is_finite());
    let bounded = finite && f.iter().all(|v| v.abs() <= cfg.force_bound_n);
    let (w_lo, w_hi, w_start) = match segments.last() {
        Some(s) => {
            let ws = s.end_s - cfg.steady_window_fraction * (s.end_s - s.start_s);
            let (lo, hi) = range(t, ws, s.end_s, true);
            (lo, hi, ws)
        }
        None => {
            let (t0, t1) = (t[0], t[t.len() - 1]);
            let ws = t1 - cfg.steady_window_fraction * (t1 - t0);
            let (lo, hi) = range(t, ws, t1, true);
            (lo, hi, ws)
        }
    };
    let window = f.get(w_lo..w_hi).unwrap_or(&[]);
    let pp_last = peak_to_peak(window);
    let calm = pp_last <= (cfg.stable_pp_fraction * mean(window).abs()).max(cfg.stable_pp_min_n);
    let len = t.get(w_hi.saturating_sub(1)).copied().unwrap_or(w_start) - w_start;
    let (p_lo, p_hi) = range(t, w_start - len.max(0.0), w_start, false);
    let prev = f.get(p_lo..p_hi).unwrap_or(&[]);
    let decaying = !prev.is_empty() && pp_last <= cfg.decay_ratio * peak_to_peak(prev);
    let stable = bounded && (calm || decaying);

    let time_to_contact_s = t
        .iter()
        .zip(f)
        .find(|(_, v)| **v > cfg.contact_threshold_n)
        .map(|(ti, _)| *ti);
    let peak_force_n = f.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    Ok(ExperimentMetrics {
        scenario: scenario.to_owned(),
        law: law.to_owned(),
        stable,
        time_to_contact_s,
        peak_force_n,
        final_force_n: f[f.len() - 1],
        segments: out,
        pass: None,
    })
}

/// Metrics of the samples `lo..hi` (non-empty) of one segment.
fn segment(
    t: &[f64],
    f: &[f64],
    lo: usize,
    hi: usize,
    s: &SegmentSpec,
    cfg: &MetricsConfig,
) -> SegmentMetrics {
    let (ts, fs) = (&t[lo..hi], &f[lo..hi]);
    let ws = s.end_s - cfg.steady_window_fraction * (s.end_s - s.start_s);
    let k = ts.partition_point(|&x| x < ws).min(fs.len() - 1);
    let window = &fs[k..];
    let final_ = mean(window);

    // Force at the step: last sample at or before the start, else the first one.
    let at_start = t.partition_point(|&x| x <= s.start_s);
    let initial = if at_start > 0 { f[at_start - 1] } else { fs[0] };
    let step = final_ - initial;
    let overshoot_pct = if step.abs() < cfg.settle_band_min_n {
        0.0
    } else {
        let dir = step.signum();
        let excess = fs.iter().map(|v| dir * (v - final_)).fold(0.0, f64::max);
        if excess > 0.5 * peak_to_peak(window) {
            excess / step.abs() * 100.0
        } else {
            0.0
        }
    };

    let band = (cfg.settle_band_fraction * final_.abs()).max(cfg.settle_band_min_n);
    let outside = |v: f64| (v - final_).abs() > band;
    let settling_time_s = match fs.iter().rposition(|&v| outside(v)) {
        None => Some(0.0),
        Some(j) if j + 1 >= fs.len() => None,
        Some(j) => {
            let (fa, fb) = (fs[j], fs[j + 1]);
            let edge = final_ + (fa - final_).signum() * band;
            let frac = if fa != fb {
                ((fa - edge) / (fa - fb)).clamp(0.0, 1.0)
            } else {
                1.0
            };
            Some((ts[j] + frac * (ts[j + 1] - ts[j]) - s.start_s).max(0.0))
        }
    };

    SegmentMetrics {
        start_s: s.start_s,
        end_s: s.end_s,
        setpoint: s.setpoint,
        steady_state_force_n: final_,
        overshoot_pct,
        settling_time_s,
        oscillation_pp_n: peak_to_peak(window),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(t_end: f64, dt: f64) -> Vec<f64> {
        (0..=((t_end / dt).round() as usize))
            .map(|i| i as f64 * dt)
            .collect()
    }

    #[test]
    fn first_order_step_has_no_overshoot_and_settles_at_tau_ln_50() {
        let tau = 0.1;
        let t = grid(3.0, 1e-4);
        let f: Vec<f64> = t.iter().map(|&x| 50.0 * (1.0 - (-x / tau).exp())).collect();
        let seg = [SegmentSpec {
            start_s: 0.0,
            end_s: 3.0,
            setpoint: 50.0,
        }];
        let m = compute(
            "step",
            "test",
            &Trace { t: &t, force: &f },
            &seg,
            &MetricsConfig::default(),
        )
        .unwrap();
        let s = &m.segments[0];
        assert_eq!(s.overshoot_pct, 0.0);
        assert!((s.steady_state_force_n - 50.0).abs() < 1e-9);
        // band = 2 % of 50 N = 1 N ⇒ 50 e^{−t/τ} = 1 ⇒ t = τ ln 50
        assert!((s.settling_time_s.unwrap() - tau * 50f64.ln()).abs() < 1e-6);
        assert!(s.oscillation_pp_n < 1e-8);
        assert!(m.stable);
        // F > 1 N first when 1 − e^{−t/τ} > 0.02
        assert!((m.time_to_contact_s.unwrap() - tau * (1.0f64 / 0.98).ln()).abs() < 2e-4);
        assert!((m.final_force_n - 50.0).abs() < 1e-9);
    }

    #[test]
    fn underdamped_second_order_overshoot() {
        // y = 1 − e^{−ζωt}(cos ω_d t + ζ/√(1−ζ²) sin ω_d t): overshoot e^{−ζπ/√(1−ζ²)}.
        let (zeta, wn) = (0.3f64, 10.0f64);
        let wd = wn * (1.0 - zeta * zeta).sqrt();
        let t = grid(6.0, 1e-4);
        let f: Vec<f64> = t
            .iter()
            .map(|&x| {
                let e = (-zeta * wn * x).exp();
                20.0 + 30.0
                    * (1.0
                        - e * ((wd * x).cos() + zeta / (1.0 - zeta * zeta).sqrt() * (wd * x).sin()))
            })
            .collect();
        let seg = [SegmentSpec {
            start_s: 0.0,
            end_s: 6.0,
            setpoint: 50.0,
        }];
        let m = compute(
            "step",
            "test",
            &Trace { t: &t, force: &f },
            &seg,
            &MetricsConfig::default(),
        )
        .unwrap();
        let want = 100.0 * (-zeta * std::f64::consts::PI / (1.0 - zeta * zeta).sqrt()).exp();
        assert!(
            (m.segments[0].overshoot_pct - want).abs() < 1e-3,
            "{} vs {want}",
            m.segments[0].overshoot_pct
        );
        assert!((m.peak_force_n - (50.0 + 0.3 * want)).abs() < 1e-3);
        assert!(m.stable);
    }

    #[test]
    fn downward_step_and_segments_from_schedule() {
        // 50 → 20 N at t = 1 s with τ = 0.2 s.
        let t = grid(5.0, 1e-3);
        let f: Vec<f64> = t
            .iter()
            .map(|&x| {
                if x <= 1.0 {
                    50.0
                } else {
                    20.0 + 30.0 * (-(x - 1.0) / 0.2).exp()
                }
            })
            .collect();
        let segs = segments_from_schedule(&[(0.0, 50.0), (1.0, 20.0)], 5.0);
        assert_eq!(segs.len(), 2);
        let m = compute(
            "down",
            "test",
            &Trace { t: &t, force: &f },
            &segs,
            &MetricsConfig::default(),
        )
        .unwrap();
        let s = &m.segments[1];
        assert_eq!(s.overshoot_pct, 0.0);
        // band = max(0.4, 0.5) = 0.5 N ⇒ 30 e^{−t/0.2} = 0.5
        assert!((s.settling_time_s.unwrap() - 0.2 * 60f64.ln()).abs() < 1e-4);
        assert_eq!(m.segments[0].settling_time_s, Some(0.0));
    }

    #[test]
    fn growing_oscillation_is_unstable_and_never_settles() {
        let t = grid(10.0, 1e-3);
        let f: Vec<f64> = t
            .iter()
            .map(|&x| 50.0 + 0.1 * (0.5 * x).exp() * (20.0 * x).sin())
            .collect();
        let seg = [SegmentSpec {
            start_s: 0.0,
            end_s: 10.0,
            setpoint: 50.0,
        }];
        let m = compute(
            "grow",
            "test",
            &Trace { t: &t, force: &f },
            &seg,
            &MetricsConfig::default(),
        )
        .unwrap();
        assert!(!m.stable);
        assert_eq!(m.segments[0].settling_time_s, None);
    }

    #[test]
    fn no_contact_and_sustained_limit_cycle() {
        let t = grid(4.0, 1e-3);
        let f: Vec<f64> = t
            .iter()
            .map(|&x| (30.0 * (8.0 * x).sin()).max(0.0))
            .collect();
        let m = compute(
            "bounce",
            "test",
            &Trace { t: &t, force: &f },
            &[],
            &MetricsConfig::default(),
        )
        .unwrap();
        assert!(!m.stable);
        let zero = vec![0.0; t.len()];
        let m = compute(
            "free",
            "test",
            &Trace {
                t: &t,
                force: &zero,
            },
            &[],
            &MetricsConfig::default(),
        )
        .unwrap();
        assert_eq!(m.time_to_contact_s, None);
        assert!(m.stable);
    }

    /// 12 ms samples; the tool moves at 10 mm/s along X from 1 s to 2 s while it
    /// presses along Z at 50 mm/s the whole time (motion along n is not motion along
    /// the surface); NaN positions never count.
    #[test]
    fn motion_interval_takes_the_tangential_speed_only() {
        let t: Vec<f64> = (0..300).map(|k| k as f64 * 0.012).collect();
        let x = |t: f64| 10.0 * (t.clamp(1.0, 2.0) - 1.0);
        let pos: Vec<[f64; 3]> = t.iter().map(|&t| [x(t), 0.0, -50.0 * t]).collect();
        let (from, to) = motion_interval(&t, &pos, [0.0, 0.0, -1.0], 1.0).unwrap();
        // The ±3-sample difference sees the start 3 samples early at most (its window
        // reaches into the motion: 10 mm/s over 1 of 6 samples ≈ 1.7 mm/s > 1 mm/s).
        assert!((0.95..=1.0).contains(&from), "{from}");
        assert!((2.0..=2.05).contains(&to), "{to}");
        let pressing: Vec<[f64; 3]> = t.iter().map(|&t| [0.0, 0.0, -50.0 * t]).collect();
        assert_eq!(motion_interval(&t, &pressing, [0.0, 0.0, 1.0], 1.0), None);
        let unknown = vec![[f64::NAN; 3]; t.len()];
        assert_eq!(motion_interval(&t, &unknown, [0.0, 0.0, 1.0], 1.0), None);
        assert_eq!(motion_interval(&t, &pos, [0.0, 0.0, 0.0], 1.0), None);
    }

    #[test]
    fn rejects_bad_input() {
        let cfg = MetricsConfig::default();
        assert!(
            compute(
                "x",
                "y",
                &Trace {
                    t: &[0.0, 1.0],
                    force: &[0.0]
                },
                &[],
                &cfg
            )
            .is_err()
        );
        assert!(
            compute(
                "x",
                "y",
                &Trace {
                    t: &[1.0, 0.0],
                    force: &[0.0, 0.0]
                },
                &[],
                &cfg
            )
            .is_err()
        );
        let seg = [SegmentSpec {
            start_s: 5.0,
            end_s: 6.0,
            setpoint: 1.0,
        }];
        assert!(matches!(
            compute(
                "x",
                "y",
                &Trace {
                    t: &[0.0, 1.0],
                    force: &[0.0, 0.0]
                },
                &seg,
                &cfg
            ),
            Err(MetricsError::EmptySegment { index: 0, .. })
        ));
    }

    #[test]
    fn json_field_names() {
        let t = grid(1.0, 0.1);
        let f = vec![0.0; t.len()];
        let seg = segments_from_setpoint(&t, &vec![10.0; t.len()]);
        let m = compute(
            "s",
            "damping",
            &Trace { t: &t, force: &f },
            &seg,
            &MetricsConfig::default(),
        )
        .unwrap();
        let v = serde_json::to_value(&m).unwrap();
        for k in [
            "scenario",
            "law",
            "stable",
            "time_to_contact_s",
            "peak_force_n",
            "final_force_n",
            "segments",
        ] {
            assert!(v.get(k).is_some(), "{k}");
        }
        assert!(v["time_to_contact_s"].is_null());
        let s = &v["segments"][0];
        for k in [
            "start_s",
            "end_s",
            "setpoint",
            "steady_state_force_n",
            "overshoot_pct",
            "settling_time_s",
            "oscillation_pp_n",
        ] {
            assert!(s.get(k).is_some(), "{k}");
        }
    }
}
