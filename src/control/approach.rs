//! Lead-compensated approach: contact without the impact (issue 12).
//!
//! Why the impact happens (paper §V, eq. 9): in free space every force law commands a
//! position that runs ahead of the robot. With `G_Rob = e^{−sT_d}/(1 + T_Rob·s)` a ramp at
//! `v` leads the actual position by `v·(T_Rob + T_d)` (5.4 mm at 10 mm/s on the paper's
//! cell); after contact the robot keeps following that lead into the surface, and the
//! force peaks at several times the target however the law's gains are switched.
//!
//! What this does, per axis, on top of any law:
//! 1. **Detection** — `F > force_on` for `confirm_cycles` consecutive cycles, or a force
//!    above `force_off` rising faster than `rate_on` for as many cycles.
//! 2. **Landing** — the surface is located from the contact samples (`F = c_E·(X − X_E)`,
//!    eq. 10, fitted by least squares; the prior `c_E` if they do not span enough), and
//!    the position where the law's own steady state holds is computed: `X* = X_E + F*/c_E`
//!    (damping `F* = d·Ẋ_d`, eq. 8; explicit `F* = F_d`; stiffness and impedance
//!    `X* = X_E + c/(c_E + c)·(X_d − X_E)`, eq. 6). `planned` landing predicts with the lag
//!    model where the commands already sent take the robot, keeps the law's approach
//!    command while that still ends short of `X*`, and otherwise steps the command back
//!    (at most `max_step` per reply, the reply guard's bound) so that the robot comes to
//!    rest at `X*`. `actual` landing resets the command to the robot's actual position
//!    (`RIst`) at detection: the plain lead cancellation.
//! 3. **Hold, then hand-over** — the landed command is held until the model predicts the
//!    force within `settle_band` of its target (at least the dead time, at most
//!    `hold_max`); the law's state was re-based to every command sent
//!    ([`AxisLaw`](super::controller) `rebase`), so it takes over bumplessly with its
//!    contact gains.
//! 4. **Re-arm** — only after `release_cycles` cycles below `force_off`. A bounce
//!    shorter than that keeps the contact gains, so the law cannot build up a free-space
//!    lead (a second impact); after re-arming, the next contact is landed again.
//!
//! Optional approach-velocity shaping: inside `slow_band_mm` before
//! `expected_surface_mm` the lead is capped at `slow_velocity·(T_Rob + T_d)`, so the
//! robot arrives at `slow_velocity`.
//!
//! Pure and allocation free: fixed-size history, no clock.

use crate::signal::zoh::Zoh;

use super::config::{ApproachConfig, LandingMode};

/// Longest dead time the landing model handles, cycles (40 cycles = 480 ms at 12 ms).
pub const MAX_MODEL_DELAY: usize = 40;
const HISTORY: usize = MAX_MODEL_DELAY + 2;
/// Prediction horizon cap, cycles.
const HORIZON: usize = 400;
/// Longest force-to-position lag the surface fit aligns, cycles.
pub const MAX_FORCE_LAG: usize = 3;

/// The robot's lag at the cycle (eq. 9, exact zero-order hold, the discretisation of
/// `sim::plant` and `analysis::discrete`): `X[k+1] = a·X[k] + b₁·u[k−d−1] + b₀·u[k−d]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LagModel {
    /// Whole cycles of dead time `d`.
    pub delay: usize,
    /// `e^{−h/T}`.
    pub a: f64,
    /// Weight of `u[k−d−1]` (fractional dead time).
    pub b1: f64,
    /// Weight of `u[k−d]`.
    pub b0: f64,
    /// `T_Rob + T_d`, s: how far a ramp's command leads the robot, per mm/s.
    pub lag_s: f64,
}

impl LagModel {
    /// Discretises `e^{−sT_d}/(1 + T·s)` at `cycle`; `None` if out of range.
    pub fn new(time_constant: f64, dead_time: f64, cycle: f64) -> Option<Self> {
        let finite = time_constant.is_finite() && dead_time.is_finite() && cycle.is_finite();
        if !(finite && time_constant >= 0.0 && dead_time >= 0.0 && cycle > 0.0) {
            return None;
        }
        let Zoh { delay, a, b1, b0 } = Zoh::new(time_constant, dead_time, cycle);
        if delay > MAX_MODEL_DELAY {
            return None;
        }
        Some(Self {
            delay,
            a,
            b1,
            b0,
            lag_s: time_constant + dead_time,
        })
    }
}

/// Where the active law settles, for the landing target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Target {
    /// At this force whatever the surface (damping `d·Ẋ_d`, explicit `F_d`), N.
    Force(f64),
    /// Where `X = X_d − F/c` (stiffness, impedance with `c > 0`), `c` N/mm, `X_d` mm.
    Spring {
        /// The law's stiffness.
        c: f64,
        /// The commanded position.
        x_d: f64,
    },
    /// No steady force of its own (mass–damper): at the surface.
    Surface,
}

/// What the approach sees of one cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ApproachInput {
    /// Pressing force F, N.
    pub force: f64,
    /// Actual position X along the axis, mm.
    pub position: f64,
    /// The law's command this cycle (before limits), mm.
    pub law_command: f64,
    /// The command sent last cycle, mm.
    pub previous: f64,
    /// Where the law settles.
    pub target: Target,
    /// The law's own per-cycle step limit (`max_rate·dt`), mm.
    pub law_step: f64,
}

/// State of the approach.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// Free space: the law approaches with its free gains; watching for contact.
    Armed,
    /// Contact detected; the law's approach command continues while the robot would
    /// still come to rest short of the landing target.
    Waiting,
    /// Stepping the command back to the landing target.
    Descending,
    /// Holding the landing target until the robot has arrived.
    Holding,
    /// The law in contact with its contact gains.
    Contact,
}

/// Least-squares line `F = c·X + b` over the samples since the contact began.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct LineFit {
    n: f64,
    sx: f64,
    sf: f64,
    sxx: f64,
    sxf: f64,
    x_min: f64,
    x_max: f64,
}

impl LineFit {
    fn push(&mut self, x: f64, f: f64) {
        if self.n == 0.0 {
            self.x_min = x;
            self.x_max = x;
        }
        self.n += 1.0;
        self.sx += x;
        self.sf += f;
        self.sxx += x * x;
        self.sxf += x * f;
        self.x_min = self.x_min.min(x);
        self.x_max = self.x_max.max(x);
    }

    /// `(c_E, X_E)` if the samples span at least `min_span` mm.
    fn surface(&self, min_span: f64) -> Option<(f64, f64)> {
        if self.n < 2.0 || self.x_max - self.x_min < min_span {
            return None;
        }
        let mx = self.sx / self.n;
        let mf = self.sf / self.n;
        let vxx = self.sxx / self.n - mx * mx;
        let vxf = self.sxf / self.n - mx * mf;
        if vxx <= 0.0 {
            return None;
        }
        let c = vxf / vxx;
        let xe = mx - mf / c;
        (c.is_finite() && c > 0.0 && xe.is_finite()).then_some((c, xe))
    }
}

/// The smallest position span of the contact samples a stiffness is fitted from, mm.
const MIN_FIT_SPAN: f64 = 0.005;

/// The approach logic of one axis.
#[derive(Debug, Clone, PartialEq)]
pub struct Approach {
    force_on: f64,
    force_off: f64,
    confirm: u32,
    rate_on: f64,
    release: u32,
    landing: LandingMode,
    max_step: f64,
    hold_max_cycles: u32,
    settle_band: f64,
    shaping: Option<(f64, f64, f64)>,
    model: LagModel,
    stiffness_prior: f64,
    history: [f64; HISTORY],
    head: usize,
    phase: Phase,
    above: u32,
    rising: u32,
    below: u32,
    phase_cycles: u32,
    last_force: Option<f64>,
    fit: LineFit,
    /// Recent positions, newest first: the force of cycle k belongs to `X[k − lag]`.
    positions: [f64; MAX_FORCE_LAG + 1],
    force_lag: usize,
    target_x: f64,
    target_f: f64,
    surface: (f64, f64),
    landings: u64,
}

impl Approach {
    /// The approach for `cfg` with the contact thresholds `force_on` > `force_off` (N),
    /// the landing step `max_step` (mm per reply), the nominal cycle `dt` (s), the
    /// prior lag `model` and the prior environment stiffness (N/mm).
    pub fn new(
        cfg: &ApproachConfig,
        force_on: f64,
        force_off: f64,
        max_step: f64,
        dt: f64,
        model: LagModel,
        stiffness_prior: f64,
    ) -> Self {
        let hold = (cfg.hold_max / dt).ceil();
        Self {
            force_on,
            force_off,
            confirm: cfg.confirm_cycles.max(1),
            rate_on: cfg.rate_on,
            release: cfg.release_cycles.max(1),
            landing: cfg.landing,
            max_step,
            hold_max_cycles: if hold.is_finite() && hold >= 1.0 {
                hold.min(f64::from(u32::MAX)) as u32
            } else {
                1
            },
            settle_band: cfg.settle_band,
            shaping: cfg
                .expected_surface_mm
                .map(|x| (x, cfg.slow_band_mm, cfg.slow_velocity)),
            model,
            stiffness_prior,
            history: [0.0; HISTORY],
            head: 0,
            phase: Phase::Armed,
            above: 0,
            rising: 0,
            below: 0,
            phase_cycles: 0,
            last_force: None,
            fit: LineFit::default(),
            positions: [0.0; MAX_FORCE_LAG + 1],
            force_lag: 0,
            target_x: 0.0,
            target_f: 0.0,
            surface: (stiffness_prior, 0.0),
            landings: 0,
        }
    }

    /// A new lag model (identified, or the prior); ignored mid-landing.
    pub(crate) fn set_model(&mut self, model: LagModel) {
        if matches!(self.phase, Phase::Armed | Phase::Contact) {
            self.model = model;
        }
    }

    /// A new environment stiffness prior, N/mm (> 0).
    pub(crate) fn set_stiffness_prior(&mut self, c: f64) {
        if c.is_finite() && c > 0.0 {
            self.stiffness_prior = c;
        }
    }

    /// Cycles by which the force lags `RIst` (identified from earlier contacts);
    /// the surface fit pairs each force with the position it belongs to.
    pub(crate) fn set_force_lag(&mut self, cycles: usize) {
        self.force_lag = cycles.min(MAX_FORCE_LAG);
    }

    /// The lag model in use.
    pub fn model(&self) -> LagModel {
        self.model
    }

    /// Current phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The surface `(c_E, X_E)` of the last landing, N/mm and mm.
    pub fn surface(&self) -> (f64, f64) {
        self.surface
    }

    /// Whether the law should run with its contact gains.
    pub(crate) fn contact_gains(&self) -> bool {
        matches!(
            self.phase,
            Phase::Descending | Phase::Holding | Phase::Contact
        )
    }

    /// Whether the axis counts as in contact (for reports).
    pub fn in_contact(&self) -> bool {
        self.phase != Phase::Armed
    }

    fn enter(&mut self, phase: Phase) {
        self.phase = phase;
        self.phase_cycles = 0;
    }

    /// Detection and release from this cycle's measurement (before the law steps).
    /// Returns whether the law runs with its contact gains.
    pub fn observe(&mut self, force: f64, position: f64, dt: f64) -> bool {
        let rate = match self.last_force {
            Some(f0) if dt > 0.0 => (force - f0) / dt,
            _ => 0.0,
        };
        self.last_force = Some(force);
        self.phase_cycles = self.phase_cycles.saturating_add(1);
        self.positions.rotate_right(1);
        self.positions[0] = position;
        let at_force = self
            .positions
            .get(self.force_lag)
            .copied()
            .unwrap_or(position);
        match self.phase {
            Phase::Armed => {
                self.above = if force > self.force_on {
                    self.above + 1
                } else {
                    0
                };
                self.rising = if self.rate_on > 0.0 && force > self.force_off && rate > self.rate_on
                {
                    self.rising + 1
                } else {
                    0
                };
                if force > self.force_off {
                    self.fit.push(at_force, force);
                } else {
                    self.fit = LineFit::default();
                }
                if self.above >= self.confirm || self.rising >= self.confirm {
                    self.landings += 1;
                    self.below = 0;
                    self.enter(Phase::Waiting);
                }
            }
            Phase::Waiting => {
                if force > self.force_off {
                    self.fit.push(at_force, force);
                    self.below = 0;
                } else {
                    self.below += 1;
                    if self.below >= self.release {
                        self.rearm();
                    }
                }
            }
            Phase::Descending | Phase::Holding => {}
            Phase::Contact => {
                if force < self.force_off {
                    self.below += 1;
                    if self.below >= self.release {
                        self.rearm();
                    }
                } else {
                    self.below = 0;
                }
            }
        }
        self.contact_gains()
    }

    fn rearm(&mut self) {
        self.enter(Phase::Armed);
        self.above = 0;
        self.rising = 0;
        self.below = 0;
        self.fit = LineFit::default();
    }

    /// The command to send instead of the law's (`Some`), after the law stepped.
    /// The caller limits it to `max_step` per reply and re-bases the law to what it
    /// sends; `None` lets the law's command through its normal limits.
    pub fn command(&mut self, i: &ApproachInput) -> Option<f64> {
        match self.phase {
            Phase::Armed => self.shape(i),
            Phase::Waiting => self.plan(i),
            Phase::Descending => {
                let u = toward(i.previous, self.target_x, self.max_step);
                if u == self.target_x {
                    self.enter(Phase::Holding);
                }
                Some(u)
            }
            Phase::Holding => {
                let lifted = i.force < self.force_off;
                let min_hold = self.model.delay as u32 + 2;
                let settled = match self.landing {
                    LandingMode::Actual => true,
                    LandingMode::Planned => self.predicted_settled(i.position),
                };
                if lifted
                    || (self.phase_cycles >= min_hold && settled)
                    || self.phase_cycles >= self.hold_max_cycles
                {
                    self.enter(Phase::Contact);
                    None
                } else {
                    Some(self.target_x)
                }
            }
            Phase::Contact => None,
        }
    }

    /// Records the command that was sent this cycle (after every limit).
    pub fn sent(&mut self, u: f64) {
        self.head = (self.head + HISTORY - 1) % HISTORY;
        if let Some(slot) = self.history.get_mut(self.head) {
            *slot = u;
        }
    }

    /// Continues a session a restarted gateway resumed: every past command was
    /// `u` (the correction in force), and the phase is contact or armed.
    pub fn resume(&mut self, u: f64, in_contact: bool) {
        self.reset();
        self.history = [u; HISTORY];
        if in_contact {
            self.enter(Phase::Contact);
        }
    }

    /// Back to free space with an empty history (a new session).
    pub fn reset(&mut self) {
        self.history = [0.0; HISTORY];
        self.head = 0;
        self.positions = [0.0; MAX_FORCE_LAG + 1];
        self.last_force = None;
        self.rearm();
    }

    /// `u[k−1−i]`, the command sent `i + 1` cycles ago.
    fn past(&self, i: usize) -> f64 {
        self.history
            .get((self.head + i) % HISTORY)
            .copied()
            .unwrap_or(0.0)
    }

    /// `(c_E, X_E)` from the contact samples, or the prior through the newest sample.
    fn locate(&self, force: f64) -> (f64, f64) {
        self.fit.surface(MIN_FIT_SPAN).unwrap_or_else(|| {
            let c = self.stiffness_prior;
            let x = self.positions.get(self.force_lag).copied().unwrap_or(0.0);
            (c, x - force / c)
        })
    }

    /// Landing position and force for the law's target on the surface `(c_E, X_E)`.
    fn landing_point(target: Target, c_e: f64, x_e: f64) -> (f64, f64) {
        match target {
            Target::Force(f) => (x_e + f.max(0.0) / c_e, f.max(0.0)),
            Target::Spring { c, x_d } => {
                let pen = (x_d - x_e).max(0.0);
                let x = x_e + c / (c_e + c) * pen;
                (x, c_e * (x - x_e))
            }
            Target::Surface => (x_e, 0.0),
        }
    }

    fn plan(&mut self, i: &ApproachInput) -> Option<f64> {
        let (c_e, x_e) = self.locate(i.force);
        let (x_star, f_star) = Self::landing_point(i.target, c_e, x_e);
        self.surface = (c_e, x_e);
        self.target_f = f_star;
        if self.landing == LandingMode::Actual {
            self.target_x = i.position;
            return Some(self.descend_from(i.previous));
        }
        // The law's own command this cycle, as its limiter would pass it.
        let hi = i
            .law_command
            .clamp(i.previous - i.law_step, i.previous + i.law_step);
        let overdue = self.phase_cycles >= self.hold_max_cycles;
        if hi <= x_star || !x_star.is_finite() {
            // The law does not lead beyond the target: it lands by itself.
            if overdue {
                self.enter(Phase::Contact);
            }
            return None;
        }
        self.target_x = x_star;
        let lo = (i.previous - self.max_step).max(x_star);
        let short = self.arrival_error(i.position, hi, x_star) < 0.0;
        if short && !overdue && i.force < f_star {
            return None;
        }
        let u = if short || self.arrival_error(i.position, lo, x_star) >= 0.0 {
            lo
        } else {
            let (mut a, mut b) = (lo, hi);
            for _ in 0..50 {
                let m = 0.5 * (a + b);
                if self.arrival_error(i.position, m, x_star) >= 0.0 {
                    b = m;
                } else {
                    a = m;
                }
            }
            0.5 * (a + b)
        };
        self.enter(if u <= x_star {
            Phase::Holding
        } else {
            Phase::Descending
        });
        Some(u)
    }

    fn descend_from(&mut self, previous: f64) -> f64 {
        let u = toward(previous, self.target_x, self.max_step);
        self.enter(if u == self.target_x {
            Phase::Holding
        } else {
            Phase::Descending
        });
        u
    }

    /// Predicted `X − X*` at the end of the first cycle in which the command `X*`
    /// acts, if `first` is sent now and the command then steps to `X*` at `max_step`
    /// per cycle: > 0 the robot overshoots `X*`, < 0 it stops short.
    fn arrival_error(&self, position: f64, first: f64, x_star: f64) -> f64 {
        let m = self.model;
        let step = self.max_step.max(f64::MIN_POSITIVE);
        // The command reaches X* at j = arrival (u[k+j], j ≥ 0, is `replay`).
        let arrival = (0..HORIZON)
            .find(|&j| replay(first, x_star, step, j) == x_star)
            .unwrap_or(HORIZON);
        let cmd = |j: usize, back: usize| -> f64 {
            if j >= back {
                replay(first, x_star, step, j - back)
            } else {
                self.past(back - j - 1)
            }
        };
        let mut x = position;
        for j in 0..HORIZON {
            // X[k+j+1] = a·X[k+j] + b₁·u[k+j−d−1] + b₀·u[k+j−d]
            x = m.a * x + m.b1 * cmd(j, m.delay + 1) + m.b0 * cmd(j, m.delay);
            if j >= arrival + m.delay {
                break;
            }
        }
        x - x_star
    }

    /// Whether the robot, holding `X*` from now, is predicted to reach the target
    /// force within `settle_band` by the time a new command would act.
    fn predicted_settled(&self, position: f64) -> bool {
        let m = self.model;
        let mut x = position;
        for j in 0..=m.delay {
            let cmd = |back: usize| -> f64 {
                if j >= back {
                    self.target_x
                } else {
                    self.past(back - j - 1)
                }
            };
            x = m.a * x + m.b1 * cmd(m.delay + 1) + m.b0 * cmd(m.delay);
        }
        let (c_e, _) = self.surface;
        let band = self.settle_band * self.target_f.max(self.force_on);
        (c_e * (x - self.target_x)).abs() <= band
    }

    /// Velocity shaping near an expected surface: caps the lead.
    fn shape(&mut self, i: &ApproachInput) -> Option<f64> {
        let (surface, band, v) = self.shaping?;
        if i.position < surface - band {
            return None;
        }
        let cap = i.position + v * self.model.lag_s;
        (i.law_command > cap).then(|| cap.clamp(i.previous - i.law_step, i.previous + i.law_step))
    }
}

/// One step from `from` towards `to`, at most `step`.
fn toward(from: f64, to: f64, step: f64) -> f64 {
    if from > to {
        (from - step).max(to)
    } else {
        (from + step).min(to)
    }
}

/// The `j`-th command of a descent that starts with `first` and steps to `x_star`.
fn replay(first: f64, x_star: f64, step: f64, j: usize) -> f64 {
    if j == 0 || first == x_star {
        return first;
    }
    let n = j as f64;
    if first > x_star {
        (first - n * step).max(x_star)
    } else {
        (first + n * step).min(x_star)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> ApproachConfig {
        ApproachConfig {
            enabled: true,
            ..ApproachConfig::default()
        }
    }

    fn paper_model() -> LagModel {
        LagModel::new(0.5, 0.036, 0.012).unwrap()
    }

    #[test]
    fn lag_model_matches_the_plant_discretisation() {
        let m = LagModel::new(0.5, 0.030, 0.012).unwrap();
        let mut p = crate::sim::plant::Plant::new(
            crate::sim::plant::PlantParams {
                time_constant: 0.5,
                dead_time: 0.030,
                cycle: 0.012,
                quantum: 0.0,
            },
            0.0,
        )
        .unwrap();
        let mut hist = [0.0f64; 8];
        let mut x = 0.0;
        for k in 0..100 {
            let u = if k > 3 { 1.0 + 0.01 * k as f64 } else { 0.0 };
            hist.rotate_right(1);
            hist[0] = u;
            // X[k+1] = a X[k] + b1 u[k−d−1] + b0 u[k−d]
            x = m.a * x + m.b1 * hist[m.delay + 1] + m.b0 * hist[m.delay];
            let y = p.step(u);
            assert!((x - y).abs() < 1e-12, "k={k}: {x} vs {y}");
        }
    }

    #[test]
    fn detection_needs_consecutive_cycles_and_rate_detects_too() {
        let mut a = Approach::new(&cfg(), 5.0, 2.0, 1.8, 0.012, paper_model(), 82.0);
        assert!(!a.observe(6.0, 0.0, 0.012));
        assert_eq!(a.phase(), Phase::Armed);
        a.observe(1.0, 0.0, 0.012); // back below: the count restarts
        a.observe(6.0, 0.0, 0.012);
        assert_eq!(a.phase(), Phase::Armed);
        a.observe(7.0, 0.0, 0.012);
        assert_eq!(a.phase(), Phase::Waiting);
        // Rate: 2.5 and 4 N (below force_on) rising at 125 N/s > 100 N/s.
        let c = ApproachConfig {
            rate_on: 100.0,
            ..cfg()
        };
        let mut b = Approach::new(&c, 5.0, 2.0, 1.8, 0.012, paper_model(), 82.0);
        b.observe(1.0, 0.0, 0.012);
        b.observe(2.5, 0.01, 0.012);
        assert_eq!(b.phase(), Phase::Armed);
        b.observe(4.0, 0.02, 0.012);
        assert_eq!(b.phase(), Phase::Waiting);
    }

    #[test]
    fn rearms_only_after_release_cycles() {
        let c = ApproachConfig {
            release_cycles: 3,
            ..cfg()
        };
        let mut a = Approach::new(&c, 5.0, 2.0, 1.8, 0.012, paper_model(), 82.0);
        a.enter(Phase::Contact);
        a.observe(0.0, 0.0, 0.012);
        a.observe(0.0, 0.0, 0.012);
        assert!(a.contact_gains(), "a short bounce keeps the contact gains");
        a.observe(10.0, 0.0, 0.012);
        a.observe(0.0, 0.0, 0.012);
        a.observe(0.0, 0.0, 0.012);
        assert_eq!(a.phase(), Phase::Contact);
        a.observe(0.0, 0.0, 0.012);
        assert_eq!(a.phase(), Phase::Armed);
    }

    #[test]
    fn surface_fit_recovers_eq_10() {
        let mut f = LineFit::default();
        for k in 0..4 {
            let x = 5.0 + 0.12 * k as f64;
            f.push(x, 82.0 * (x - 4.95));
        }
        let (c, xe) = f.surface(MIN_FIT_SPAN).unwrap();
        assert!((c - 82.0).abs() < 1e-9 && (xe - 4.95).abs() < 1e-9);
        assert_eq!(LineFit::default().surface(MIN_FIT_SPAN), None);
    }

    #[test]
    fn landing_points_follow_the_laws_steady_states() {
        let (x, f) = Approach::landing_point(Target::Force(50.0), 82.0, 5.0);
        assert!((x - (5.0 + 50.0 / 82.0)).abs() < 1e-12 && f == 50.0);
        // Stiffness: X* = X_d − F/c with F = c_E c/(c_E + c)(X_d − X_E) (eq. 6).
        let (x, f) = Approach::landing_point(Target::Spring { c: 128.0, x_d: 1.0 }, 82.0, 0.0);
        let f6 = 82.0 * 128.0 / 210.0;
        assert!((f - f6).abs() < 1e-9 && (x - (1.0 - f6 / 128.0)).abs() < 1e-12);
        assert_eq!(
            Approach::landing_point(Target::Surface, 82.0, 3.0),
            (3.0, 0.0)
        );
    }

    #[test]
    fn replay_and_toward() {
        assert_eq!(toward(5.0, 1.0, 1.8), 3.2);
        assert_eq!(toward(1.5, 1.0, 1.8), 1.0);
        assert_eq!(toward(0.0, 1.0, 0.3), 0.3);
        assert_eq!(replay(5.0, 1.0, 1.8, 0), 5.0);
        assert!((replay(5.0, 1.0, 1.8, 2) - 1.4).abs() < 1e-12);
        assert_eq!(replay(5.0, 1.0, 1.8, 3), 1.0);
    }
}
