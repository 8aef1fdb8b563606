//! IPOC session tracking (sans-IO): one controller peer's telegram stream.
//!
//! The controller owns the clock: every telegram carries an `IPOC` that, on real
//! hardware, is a millisecond timestamp advancing by the cycle (+12 on a KR C2 at
//! 12 ms, +4 on a KR C4 at `#IPO_FAST`). Simulators that step by 1 exist too, so
//! the step is *learned* from the stream, never assumed +1: it starts at the
//! configured cycle in milliseconds (what real controllers do) and changes only
//! when another difference is seen three times in a row, each arriving within
//! about one cycle of our own time (a link that regularly loses two of three
//! telegrams does not teach a triple step), and only during the first
//! [`LEARN_FRESH`] fresh telegrams of the session. After that the step is fixed
//! and an IPOC that is not a whole number of steps past the last one is not
//! part of the run (a real controller's IPOC advances by exactly the cycle in
//! milliseconds): three forged telegrams at IPOC + 1, + 2, + 3 can neither
//! integrate the law nor teach a step of 1 that would make every genuine
//! telegram after them look ahead of time.
//!
//! With the step known, every telegram of the session's peer is classified:
//! fresh (possibly after a gap), a duplicate, stale (older than one already
//! answered, inside the reorder window), or not part of this run at all. A
//! forward jump is accepted as a gap only when the time that passed on our
//! side allows it (a forged IPOC + 99 arriving one millisecond after the last
//! telegram does not); after a silence of at least the restart gap, a jump in
//! either direction is the possible start of a new RSI run, which the endpoint
//! confirms before acting on it. Nothing here can reset the session: that is
//! the endpoint's decision, after confirmation.
//!
//! Every fresh IPOC must also fit the session's clock as a whole: counted in
//! cycles since the session's first telegram, the run may lead our elapsed
//! time by at most the jitter tolerance (3 cycles) more than it usually does
//! (the *usual lead*, which follows the accepted telegrams by at most 0.1 %
//! of a cycle per telegram, so clock drift is followed and forgeries are
//! not). A burst of forged "next" telegrams (IPOC + 12, + 24, … sent within
//! a millisecond) therefore runs the law ahead by at most 3 cycles, not by
//! the length of the burst; delayed telegrams and our own stalls only make
//! the lead smaller. If the reference itself was late (the session's first
//! telegram read from a backlog), the stream that follows leads it for good:
//! [`PACED_TO_ADOPT`] consecutive telegrams, each the next IPOC and each at
//! least 0.9 cycles after the one before, make their lead the usual one —
//! only while the session is new (its first [`LEARN_FRESH`] fresh
//! telegrams), when a late anchor shows. A burst cannot do that; later, a
//! paced forger cannot either: the law never runs more than 3 cycles ahead
//! of the session's clock.
//!
//! Time comes in as `now` (a [`Mono`] instant, first argument); nothing here reads a clock.

use crate::time::{Mono, Nanos};

/// How a telegram relates to the ones before it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// First telegram of a session.
    First,
    /// Newer than the last one; `missed` telegrams were skipped in between
    /// (0 for the expected next IPOC).
    Fresh {
        /// Telegrams the controller sent that never reached us (by the learned step).
        missed: u64,
    },
    /// The same IPOC again (a network duplicate): it was answered already.
    Duplicate,
    /// Older than one already seen, inside the reorder window: answering it
    /// can only be late.
    Stale,
    /// Not part of this run: an IPOC ahead of what the elapsed time allows
    /// (forged, or replayed from another run), or far behind the window while
    /// the session is alive (a replay). Not answered, nothing changes.
    Suspect,
    /// After a silence of at least the restart gap, an IPOC that does not
    /// continue the run: possibly the controller restarted RSI. Not answered;
    /// the endpoint starts a new session only after confirmation.
    Restart,
}

impl Verdict {
    /// Whether this telegram advances the control law. Duplicates and stale
    /// telegrams are still answered (a peer that waits for every reply gets
    /// one; a real controller discards a reply whose IPOC it has moved past),
    /// but with the correction already decided, so no law integrates twice.
    pub fn advances(self) -> bool {
        matches!(self, Verdict::First | Verdict::Fresh { .. })
    }

    /// Whether the telegram is answered in this session (with the law's or
    /// the decided correction).
    pub fn answered(self) -> bool {
        !matches!(self, Verdict::Suspect | Verdict::Restart)
    }
}

/// How far back (in learned steps) an IPOC still counts as stale rather than
/// as not belonging to the run, and how far a jump may go before it needs
/// the restart gap of silence to be anything but suspect.
pub const WINDOW_STEPS: u64 = 100;

/// A forward step of up to this many IPOC steps is taken as it comes (the
/// next telegram, or one or two lost); larger jumps must fit the elapsed time.
pub const PLAUSIBLE_WITHOUT_TIME: u64 = 3;

/// Consecutive paced telegrams ahead of the usual lead that make it the new
/// usual lead (see the module docs).
pub const PACED_TO_ADOPT: u32 = 3;

/// Fresh telegrams at the start of a session during which the IPOC step may
/// still be learned; afterwards it is fixed for the session (a new RSI run
/// is a new session and learns again).
pub const LEARN_FRESH: u32 = 16;

/// Session timing in nanoseconds, from the gateway config.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SessionTiming {
    /// The controller's cycle.
    pub cycle_ns: Nanos,
    /// A reply slower than this counts as late.
    pub late_after_ns: Nanos,
    /// Silence after which a jump may be an RSI restart (default 100 cycles:
    /// longer than any controller's late-reply tolerance lets a live run miss).
    pub restart_gap_ns: Nanos,
    /// How far an IPOC may run ahead of our own elapsed time (network jitter).
    pub ahead_tolerance_ns: Nanos,
    /// Whether fresh IPOCs must fit the session's clock (`rsi.clock_check`).
    pub clock_check: bool,
}

impl SessionTiming {
    /// Defaults for a controller cycle: restart gap 100 cycles, tolerance 3 cycles.
    pub(crate) fn for_cycle(cycle_ns: Nanos, late_after_ns: Nanos) -> Self {
        let cycle_ns = cycle_ns.max(Nanos::from_ns(1));
        Self {
            cycle_ns,
            late_after_ns,
            restart_gap_ns: cycle_ns.saturating_mul(WINDOW_STEPS),
            ahead_tolerance_ns: cycle_ns.saturating_mul(3),
            clock_check: true,
        }
    }

    /// The expected IPOC step: the cycle in milliseconds (at least 1).
    pub(crate) fn prior_step(&self) -> u64 {
        (self.cycle_ns.as_ns() / 1_000_000).max(1)
    }
}

/// Per-session counters, all monotonic (cumulative across sessions).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct SessionStats {
    /// Telegrams of the session's peer (any verdict).
    pub telegrams: u64,
    /// Replies sent.
    pub answered: u64,
    /// Replies whose turnaround exceeded the late budget.
    pub late: u64,
    /// Telegrams the controller sent that we never saw (IPOC gaps).
    pub missed: u64,
    /// Gap events (each may cover several missed telegrams).
    pub gaps: u64,
    /// Duplicate IPOCs (answered with the correction already sent).
    pub duplicates: u64,
    /// Telegrams older than one already seen (answered with the current correction).
    pub stale: u64,
    /// Telegrams that do not belong to the run (forged jumps, replays): not answered.
    pub suspect: u64,
    /// Telegrams left unanswered because a newer one was already queued.
    pub backlog_skipped: u64,
    /// IPOC-only telegrams (RSI 2.2 start-up quirk).
    pub ipoc_only: u64,
    /// New sessions after the first one (confirmed restarts and takeovers).
    pub restarts: u64,
    /// Worst turnaround seen.
    pub max_turnaround_ns: Nanos,
}

/// Tracks one controller peer's IPOC stream.
#[derive(Debug, Clone)]
pub struct Session {
    timing: SessionTiming,
    last_ipoc: Option<u64>,
    /// Receive time of the last telegram that continued the run.
    last_rx_ns: Mono,
    step: u64,
    candidate: Option<(u64, u32)>,
    /// Fresh telegrams so far (saturating at [`LEARN_FRESH`]).
    fresh_seen: u32,
    /// The session's clock reference: the first telegram (or the one at
    /// which the step was learned), IPOC and receive time.
    anchor: Option<(u64, Mono)>,
    /// The usual lead of the run's clock over ours since the anchor, ns.
    usual_lead_ns: i128,
    /// Consecutive paced telegrams ahead of the usual lead: the last one's
    /// IPOC and receive time, and how many.
    ahead_run: Option<(u64, Mono, u32)>,
    /// The last suspect telegram led the session's clock.
    suspect_ahead: bool,
    stats: SessionStats,
    rx_ns: Mono,
}

impl Session {
    /// A new session with the given timing.
    pub fn new(timing: SessionTiming) -> Self {
        Self {
            step: timing.prior_step(),
            timing,
            last_ipoc: None,
            last_rx_ns: Mono::ZERO,
            candidate: None,
            fresh_seen: 0,
            anchor: None,
            usual_lead_ns: 0,
            ahead_run: None,
            suspect_ahead: false,
            stats: SessionStats::default(),
            rx_ns: Mono::ZERO,
        }
    }

    /// The session a previous gateway process ran, as its state record left
    /// it (`cycle::restart`): the run's last IPOC, its learnt step and when it
    /// was last continued (monotonic ns, shared by all processes). The step
    /// is not learnt again, and the clock check is anchored on that telegram:
    /// the next one must continue the run by the time that passed.
    pub fn resumed(timing: SessionTiming, last_ipoc: u64, step: u64, last_rx_ns: Mono) -> Self {
        Self {
            step: step.max(1),
            last_ipoc: Some(last_ipoc),
            last_rx_ns,
            fresh_seen: LEARN_FRESH,
            anchor: Some((last_ipoc, last_rx_ns)),
            ..Self::new(timing)
        }
    }

    /// The IPOC step in use (the prior until another one is confirmed).
    pub fn step(&self) -> u64 {
        self.step
    }

    /// Whether the step may still change (the first [`LEARN_FRESH`] fresh
    /// telegrams of the session).
    pub fn learning(&self) -> bool {
        self.fresh_seen < LEARN_FRESH
    }

    /// Counters (cumulative).
    pub fn stats(&self) -> SessionStats {
        self.stats
    }

    /// Last IPOC that continued the run.
    pub fn last_ipoc(&self) -> Option<u64> {
        self.last_ipoc
    }

    /// When the run was last continued.
    pub fn last_rx_ns(&self) -> Mono {
        self.last_rx_ns
    }

    /// Whether the run has been silent for at least `span` at `now`.
    pub(crate) fn silent_for(&self, now: Mono, span: Nanos) -> bool {
        now.saturating_since(self.last_rx_ns) >= span
    }

    /// Classifies a telegram of the session's peer received at `now`;
    /// fresh ones continue the run.
    pub(crate) fn on_telegram(&mut self, now: Mono, ipoc: u64) -> Verdict {
        self.stats.telegrams += 1;
        let verdict = self.classify(now, ipoc);
        match verdict {
            Verdict::First => {
                self.anchor = Some((ipoc, now));
                self.usual_lead_ns = 0;
                self.continue_run(now, ipoc);
            }
            Verdict::Fresh { missed } => {
                let step = self.step;
                if let Some(last) = self.last_ipoc
                    && self.learning()
                {
                    self.learn(ipoc - last, now.saturating_since(self.last_rx_ns));
                }
                if self.step != step {
                    // Leads counted in the old step mean nothing now.
                    self.anchor = Some((ipoc, now));
                    self.usual_lead_ns = 0;
                } else if self.ahead_of_usual(now, ipoc) {
                    // A paced run ahead of the usual lead: adopted.
                    self.usual_lead_ns = self.lead_ns(now, ipoc);
                } else {
                    let lead = self.lead_ns(now, ipoc);
                    let follow = i128::from((self.timing.cycle_ns.as_ns() / 1000).max(1));
                    self.usual_lead_ns =
                        lead.clamp(self.usual_lead_ns - follow, self.usual_lead_ns + follow);
                }
                self.ahead_run = None;
                self.fresh_seen = self.fresh_seen.saturating_add(1).min(LEARN_FRESH);
                if missed > 0 {
                    self.stats.gaps += 1;
                    self.stats.missed += missed;
                }
                self.continue_run(now, ipoc);
            }
            Verdict::Duplicate => self.stats.duplicates += 1,
            Verdict::Stale => self.stats.stale += 1,
            Verdict::Suspect | Verdict::Restart => {
                self.stats.suspect += 1;
                self.suspect_ahead = verdict == Verdict::Suspect && self.ahead_of_usual(now, ipoc);
                if self.suspect_ahead {
                    let n = self.paced_ahead_run(now, ipoc);
                    self.ahead_run = Some((ipoc, now, n + 1));
                }
            }
        }
        if verdict.answered() {
            self.rx_ns = now;
        }
        verdict
    }

    /// What `ipoc` at `now` would be, without changing anything.
    pub fn classify(&self, now: Mono, ipoc: u64) -> Verdict {
        let Some(last) = self.last_ipoc else {
            return Verdict::First;
        };
        let window = self.step.saturating_mul(WINDOW_STEPS);
        let silent = self.silent_for(now, self.timing.restart_gap_ns);
        if ipoc == last {
            return Verdict::Duplicate;
        }
        if ipoc < last {
            return match (last - ipoc <= window, silent) {
                (true, _) => Verdict::Stale,
                (false, true) => Verdict::Restart,
                (false, false) => Verdict::Suspect,
            };
        }
        let delta = ipoc - last;
        // Between two IPOCs of the run: not the controller's clock.
        let between_steps = !self.learning() && delta % self.step != 0;
        let far = delta > self.step.saturating_mul(PLAUSIBLE_WITHOUT_TIME);
        if silent && (far || between_steps) {
            // Nothing continued the run for the restart gap: whatever comes
            // now may be a new run (confirmed by the endpoint). This is also
            // how a session whose step was taught wrong gets out again.
            return Verdict::Restart;
        }
        if between_steps {
            return Verdict::Suspect;
        }
        if self.ahead_of_usual(now, ipoc)
            && !(self.learning() && self.paced_ahead_run(now, ipoc) + 1 >= PACED_TO_ADOPT)
        {
            // Ahead of the session's clock: a burst of forged "next" IPOCs.
            return Verdict::Suspect;
        }
        if far {
            // The run's clock may not get ahead of ours (beyond jitter).
            let ipoc_ns = self.timing.cycle_ns.saturating_mul(delta / self.step);
            let elapsed = now.saturating_since(self.last_rx_ns);
            if ipoc_ns > elapsed.saturating_add(self.timing.ahead_tolerance_ns) {
                return Verdict::Suspect;
            }
        }
        Verdict::Fresh {
            missed: (delta / self.step).saturating_sub(1),
        }
    }

    /// How far `ipoc`, counted in cycles since the anchor, leads the time
    /// that passed on our side since then (negative: it lags), ns.
    fn lead_ns(&self, now: Mono, ipoc: u64) -> i128 {
        let Some((ipoc0, t0)) = self.anchor else {
            return 0;
        };
        let cycles = (i128::from(ipoc) - i128::from(ipoc0)) / i128::from(self.step.max(1));
        cycles * i128::from(self.timing.cycle_ns.as_ns())
            - (i128::from(now.as_ns()) - i128::from(t0.as_ns()))
    }

    /// Whether the last suspect telegram was suspect for leading the
    /// session's clock (rather than for its IPOC alone).
    pub(crate) fn suspect_ahead_of_clock(&self) -> bool {
        self.suspect_ahead
    }

    /// Whether `ipoc` at `now` leads our clock by more than the usual
    /// lead plus the jitter tolerance.
    fn ahead_of_usual(&self, now: Mono, ipoc: u64) -> bool {
        self.timing.clock_check
            && self.lead_ns(now, ipoc)
                > self.usual_lead_ns + i128::from(self.timing.ahead_tolerance_ns.as_ns())
    }

    /// How many paced telegrams ahead of the usual lead `ipoc` at `now`
    /// would continue (0: it starts a new run of them).
    fn paced_ahead_run(&self, now: Mono, ipoc: u64) -> u32 {
        match self.ahead_run {
            Some((last, at, n))
                if ipoc.checked_sub(last) == Some(self.step)
                    && now.saturating_since(at) >= self.timing.cycle_ns / 10 * 9 =>
            {
                n
            }
            _ => 0,
        }
    }

    /// Continues the counters of a previous session, so totals stay
    /// cumulative; counts the new session as a restart.
    pub fn carry(&mut self, previous: SessionStats) {
        self.stats = previous;
        self.stats.restarts += 1;
    }

    /// Counts an IPOC-only telegram (answered like any other, but noted).
    pub(crate) fn note_ipoc_only(&mut self) {
        self.stats.ipoc_only += 1;
    }

    /// Counts telegrams that were queued behind a newer one and left unanswered.
    pub(crate) fn note_backlog(&mut self, skipped: u64) {
        self.stats.backlog_skipped += skipped;
    }

    /// The telegram that will be answered next was received at `rx`.
    pub fn answering(&mut self, rx: Mono) {
        self.rx_ns = rx;
    }

    /// Records that the reply to the telegram being answered left at `now`;
    /// returns the turnaround and whether it was late.
    pub fn on_reply(&mut self, now: Mono) -> (Nanos, bool) {
        let turnaround = now.saturating_since(self.rx_ns);
        self.stats.answered += 1;
        self.stats.max_turnaround_ns = self.stats.max_turnaround_ns.max(turnaround);
        let late = turnaround > self.timing.late_after_ns;
        if late {
            self.stats.late += 1;
        }
        (turnaround, late)
    }

    fn continue_run(&mut self, now: Mono, ipoc: u64) {
        self.last_ipoc = Some(ipoc);
        self.last_rx_ns = now;
    }

    /// Adopts a new step once the same difference was seen three times in a
    /// row, each within about one cycle of our time since the one before (a
    /// difference that took several cycles to arrive is a gap, not a step).
    fn learn(&mut self, delta: u64, elapsed: Nanos) {
        let one_cycle = self
            .timing
            .cycle_ns
            .saturating_add(self.timing.cycle_ns / 2);
        if elapsed > one_cycle {
            self.candidate = None;
            return;
        }
        let count = match self.candidate {
            Some((d, n)) if d == delta => n + 1,
            _ => 1,
        };
        self.candidate = Some((delta, count));
        if count >= 3 {
            self.step = delta;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn krc2() -> Session {
        Session::new(SessionTiming::for_cycle(
            Nanos::from_ns(12 * MS),
            Nanos::from_ns(10 * MS),
        ))
    }

    #[test]
    fn millisecond_step_and_gaps() {
        let mut s = krc2();
        assert_eq!(s.on_telegram(Mono::from_ns(0), 1_000), Verdict::First);
        assert_eq!(
            s.on_telegram(Mono::from_ns(12 * MS), 1_012),
            Verdict::Fresh { missed: 0 }
        );
        assert_eq!(s.step(), 12);
        // Two lost telegrams: 36 ms later on both clocks.
        assert_eq!(
            s.on_telegram(Mono::from_ns(48 * MS), 1_048),
            Verdict::Fresh { missed: 2 }
        );
        assert_eq!(s.stats().missed, 2);
        assert_eq!(s.stats().gaps, 1);
    }

    #[test]
    fn a_different_step_is_learned_after_three_confirmations() {
        // Configured for 12 ms, the controller runs at 4 ms (KR C4 #IPO_FAST).
        let mut s = krc2();
        s.on_telegram(Mono::from_ns(0), 100);
        for k in 1..=3u64 {
            assert_eq!(
                s.on_telegram(Mono::from_ns(4 * k * MS), 100 + 4 * k),
                Verdict::Fresh { missed: 0 }
            );
        }
        assert_eq!(s.step(), 4);
        assert_eq!(
            s.on_telegram(Mono::from_ns(24 * MS), 124),
            Verdict::Fresh { missed: 2 }
        );
    }

    #[test]
    fn step_of_one_works_too() {
        let mut s = Session::new(SessionTiming::for_cycle(
            Nanos::from_ns(12 * MS),
            Nanos::from_ns(1),
        ));
        for i in 0..100u64 {
            let v = s.on_telegram(Mono::from_ns(i * 12 * MS), i);
            assert!(v.advances());
        }
        assert_eq!(s.step(), 1);
        assert_eq!(s.stats().missed, 0);
    }

    #[test]
    fn one_stray_telegram_does_not_change_the_step() {
        let mut s = krc2();
        s.on_telegram(Mono::from_ns(0), 1_000);
        s.on_telegram(Mono::from_ns(12 * MS), 1_012);
        // An extra telegram one ms later (a duplicate sender, a test tool)...
        assert_eq!(
            s.on_telegram(Mono::from_ns(13 * MS), 1_013),
            Verdict::Fresh { missed: 0 }
        );
        // ...and the real ones keep their 12 ms step: no phantom gaps.
        assert_eq!(
            s.on_telegram(Mono::from_ns(24 * MS), 1_024),
            Verdict::Fresh { missed: 0 }
        );
        assert_eq!(
            s.on_telegram(Mono::from_ns(36 * MS), 1_036),
            Verdict::Fresh { missed: 0 }
        );
        assert_eq!(s.step(), 12);
        assert_eq!(s.stats().missed, 0);
    }

    /// A KR C2 session past its learning phase (12 ms, IPOC step 12).
    fn settled_krc2() -> (Session, u64, u64) {
        let mut s = krc2();
        let (mut ipoc, mut t) = (81_000_000, 0);
        for _ in 0..=LEARN_FRESH {
            assert!(s.on_telegram(Mono::from_ns(t), ipoc).advances());
            ipoc += 12;
            t += 12 * MS;
        }
        assert!(!s.learning());
        (s, ipoc - 12, t - 12 * MS)
    }

    #[test]
    fn forged_telegrams_between_two_ipocs_neither_advance_nor_teach_a_step() {
        // The review's attack: IPOC last + 1, + 2, + 3 from the controller's
        // socket, a millisecond apart. Before the step was fixed they taught
        // step 1, and every genuine +12 after them was "ahead of time".
        let (mut s, last, t) = settled_krc2();
        for d in 1..=3u64 {
            assert_eq!(
                s.on_telegram(Mono::from_ns(t + d * MS), last + d),
                Verdict::Suspect
            );
        }
        assert_eq!(s.step(), 12);
        assert_eq!(s.last_ipoc(), Some(last));
        for k in 1..=50u64 {
            assert_eq!(
                s.on_telegram(Mono::from_ns(t + 12 * k * MS), last + 12 * k),
                Verdict::Fresh { missed: 0 }
            );
        }
        assert_eq!(s.stats().suspect, 3);
    }

    #[test]
    fn a_link_that_loses_two_of_three_telegrams_does_not_teach_a_triple_step() {
        let mut s = krc2();
        s.on_telegram(Mono::from_ns(0), 1_000);
        for k in 1..=10u64 {
            // Every third telegram arrives: +36 IPOC, 36 ms later.
            assert_eq!(
                s.on_telegram(Mono::from_ns(36 * k * MS), 1_000 + 36 * k),
                Verdict::Fresh { missed: 2 }
            );
        }
        assert_eq!(s.step(), 12);
        assert_eq!(s.stats().missed, 20);
    }

    #[test]
    fn the_step_is_fixed_after_the_learning_phase() {
        let (mut s, last, t) = settled_krc2();
        // Three equal differences of 24 arriving a cycle apart are gaps now.
        for k in 1..=3u64 {
            assert_eq!(
                s.on_telegram(Mono::from_ns(t + 12 * k * MS), last + 24 * k),
                Verdict::Fresh { missed: 1 }
            );
        }
        assert_eq!(s.step(), 12);
    }

    #[test]
    fn a_step_taught_wrong_while_learning_ends_in_a_restart_candidate() {
        // The residual: forged IPOC + 1, + 2, + 3 inside the learning phase
        // teach step 1; the genuine +12 telegrams then look ahead of time.
        let mut s = krc2();
        s.on_telegram(Mono::from_ns(0), 1_000);
        for d in 1..=3u64 {
            assert!(s.on_telegram(Mono::from_ns(d * MS), 1_000 + d).advances());
        }
        assert_eq!(s.step(), 1);
        let mut verdicts = Vec::new();
        for k in 1..=120u64 {
            verdicts.push(s.on_telegram(Mono::from_ns(12 * k * MS), 1_000 + 12 * k));
        }
        // Unanswered (suspect) until the restart gap passed, then the
        // robot's telegrams are a restart candidate the endpoint can confirm.
        assert!(verdicts[..99].iter().all(|v| *v == Verdict::Suspect));
        assert!(verdicts[100..].iter().all(|v| *v == Verdict::Restart));
    }

    #[test]
    fn a_burst_of_forged_next_ipocs_runs_the_session_at_most_three_cycles_ahead() {
        // The review's chain: IPOC + 12, + 24, … from the controller's socket,
        // all within a millisecond after a genuine telegram.
        let (mut s, last, t) = settled_krc2();
        let accepted = (1..=40u64)
            .filter(|&j| {
                s.on_telegram(Mono::from_ns(t + j * 25_000), last + 12 * j)
                    .advances()
            })
            .count();
        assert_eq!(accepted, 3);
        // The genuine telegrams: the three forged IPOCs were "answered" already
        // (duplicates, not integrated again), then the run goes on.
        assert_eq!(
            s.on_telegram(Mono::from_ns(t + 12 * MS), last + 12),
            Verdict::Stale
        );
        assert_eq!(
            s.on_telegram(Mono::from_ns(t + 36 * MS), last + 36),
            Verdict::Duplicate
        );
        assert_eq!(
            s.on_telegram(Mono::from_ns(t + 48 * MS), last + 48),
            Verdict::Fresh { missed: 0 }
        );
    }

    #[test]
    fn delays_and_stalls_on_our_side_do_not_make_the_genuine_stream_suspect() {
        let (mut s, mut ipoc, mut t) = settled_krc2();
        // A 62 ms stall of the gateway: five telegrams read at once, then on time.
        for k in 1..=5u64 {
            assert!(
                s.on_telegram(Mono::from_ns(t + 62 * MS + k), ipoc + 12 * k)
                    .advances()
            );
        }
        ipoc += 60;
        t += 60 * MS;
        for k in 1..=2_000u64 {
            // Network jitter of up to 2 ms either way, now and then 30 ms late.
            let jitter = if k % 97 == 0 {
                30 * MS
            } else {
                (k % 5) * MS / 2
            };
            let v = s.on_telegram(Mono::from_ns(t + 12 * k * MS + jitter), ipoc + 12 * k);
            assert!(v.advances(), "telegram {k}: {v:?}");
        }
        // A controller clock 100 ppm fast for 4 minutes (20,000 cycles).
        let (mut s, ipoc, t) = settled_krc2();
        for k in 1..=20_000u64 {
            let rx = t + 12 * k * MS - 12 * k * MS / 10_000;
            assert!(
                s.on_telegram(Mono::from_ns(rx), ipoc + 12 * k).advances(),
                "telegram {k}"
            );
        }
    }

    #[test]
    fn a_session_that_starts_from_a_backlog_takes_the_stream_s_lead_when_it_is_paced() {
        // Five telegrams were queued when the gateway read the first: all at
        // t = 0. The first is the anchor, the fifth leads it by 4 cycles.
        let mut s = krc2();
        let verdicts: Vec<Verdict> = (0..5u64)
            .map(|k| s.on_telegram(Mono::from_ns(0), 1_000 + 12 * k))
            .collect();
        assert!(verdicts[..4].iter().all(|v| v.advances()), "{verdicts:?}");
        assert_eq!(verdicts[4], Verdict::Suspect);
        // The controller goes on at its pace, 4 cycles ahead of the anchor:
        // the third paced telegram in a row makes that lead the usual one.
        assert_eq!(
            s.on_telegram(Mono::from_ns(12 * MS), 1_060),
            Verdict::Suspect
        );
        assert_eq!(
            s.on_telegram(Mono::from_ns(24 * MS), 1_072),
            Verdict::Fresh { missed: 2 }
        );
        for k in 1..=100u64 {
            assert_eq!(
                s.on_telegram(Mono::from_ns((24 + 12 * k) * MS), 1_072 + 12 * k),
                Verdict::Fresh { missed: 0 }
            );
        }
    }

    #[test]
    fn a_paced_forger_stays_within_three_cycles_of_the_clock() {
        // Review finding: a forged "next" IPOC every 6 ms beside the genuine
        // 12 ms stream had its lead adopted again and again (2.4 mm applied
        // in one genuine reply against a 1.8 mm bound). Every 11 ms it would
        // have crept ahead for good; only a new session adopts a lead.
        for spacing_ms in [6u64, 11] {
            let (mut s, last, t) = settled_krc2();
            let (mut top, mut forged, mut robot) = (last, last, last);
            let mut next_robot_ms = 12;
            for k in 1..=1_000u64 {
                let now_ms = k * spacing_ms;
                // The robot's telegrams due by now, then the forger's.
                while next_robot_ms <= now_ms {
                    robot += 12;
                    if s.on_telegram(Mono::from_ns(t + next_robot_ms * MS), robot)
                        .advances()
                    {
                        top = top.max(robot);
                    }
                    next_robot_ms += 12;
                }
                forged += 12;
                if s.on_telegram(Mono::from_ns(t + now_ms * MS), forged)
                    .advances()
                {
                    top = top.max(forged);
                }
                let clock = last + 12 * (now_ms / 12);
                assert!(
                    top <= clock + 36,
                    "{spacing_ms} ms forger, at {now_ms} ms: {top} vs clock {clock}"
                );
            }
        }
    }

    #[test]
    fn duplicates_and_stale_do_not_advance() {
        let mut s = krc2();
        s.on_telegram(Mono::from_ns(0), 24);
        s.on_telegram(Mono::from_ns(0), 36);
        assert_eq!(s.on_telegram(Mono::from_ns(0), 36), Verdict::Duplicate);
        assert_eq!(s.on_telegram(Mono::from_ns(0), 24), Verdict::Stale);
        assert!(!Verdict::Duplicate.advances());
        assert!(!Verdict::Stale.advances());
        assert_eq!(s.stats().duplicates, 1);
        assert_eq!(s.stats().stale, 1);
        assert_eq!(s.last_ipoc(), Some(36));
    }

    #[test]
    fn a_forged_jump_ahead_of_time_is_suspect_and_changes_nothing() {
        let mut s = krc2();
        s.on_telegram(Mono::from_ns(0), 1_000);
        s.on_telegram(Mono::from_ns(12 * MS), 1_012);
        // IPOC + 99 cycles one millisecond later: the run cannot be 1.2 s ahead.
        assert_eq!(
            s.on_telegram(Mono::from_ns(13 * MS), 1_012 + 99 * 12),
            Verdict::Suspect
        );
        assert_eq!(s.last_ipoc(), Some(1_012));
        // The genuine stream goes on as if nothing happened.
        assert_eq!(
            s.on_telegram(Mono::from_ns(24 * MS), 1_024),
            Verdict::Fresh { missed: 0 }
        );
        assert_eq!(s.stats().suspect, 1);
        assert_eq!(s.stats().gaps, 0);
    }

    #[test]
    fn a_replay_from_far_back_is_suspect_while_the_run_is_alive() {
        let mut s = krc2();
        s.on_telegram(Mono::from_ns(0), 5_000_000);
        s.on_telegram(Mono::from_ns(12 * MS), 5_000_012);
        assert_eq!(s.on_telegram(Mono::from_ns(13 * MS), 12), Verdict::Suspect);
        assert_eq!(
            s.on_telegram(Mono::from_ns(24 * MS), 5_000_024),
            Verdict::Fresh { missed: 0 }
        );
    }

    #[test]
    fn a_real_gap_is_a_gap_and_a_long_silence_a_restart_candidate() {
        let mut s = krc2();
        s.on_telegram(Mono::from_ns(0), 1_000);
        s.on_telegram(Mono::from_ns(12 * MS), 1_012);
        // 90 cycles lost, and 90 cycles of time passed: still the same run.
        let t = 12 * MS + 91 * 12 * MS;
        assert_eq!(
            s.on_telegram(Mono::from_ns(t), 1_012 + 91 * 12),
            Verdict::Fresh { missed: 90 }
        );
        // 5 s of silence, then a jump: maybe RSI was restarted (confirmed elsewhere).
        let later = t + 5_000 * MS;
        assert_eq!(
            s.on_telegram(Mono::from_ns(later), 1_012 + 91 * 12 + 5_000),
            Verdict::Restart
        );
        assert_eq!(s.on_telegram(Mono::from_ns(later), 12), Verdict::Restart);
        // Neither moved the run.
        assert_eq!(s.last_ipoc(), Some(1_012 + 91 * 12));
    }

    #[test]
    fn turnaround_and_late_accounting() {
        let mut s = Session::new(SessionTiming::for_cycle(
            Nanos::from_ns(12 * MS),
            Nanos::from_ns(1_000),
        ));
        s.on_telegram(Mono::from_ns(10_000), 1);
        assert_eq!(
            s.on_reply(Mono::from_ns(10_500)),
            (Nanos::from_ns(500), false)
        );
        s.on_telegram(Mono::from_ns(20_000), 13);
        assert_eq!(
            s.on_reply(Mono::from_ns(21_500)),
            (Nanos::from_ns(1_500), true)
        );
        assert_eq!(s.stats().late, 1);
        assert_eq!(s.stats().answered, 2);
        assert_eq!(s.stats().max_turnaround_ns, Nanos::from_ns(1_500));
    }
}
