//! IPOC session tracking (sans-IO).
//!
//! The controller owns the clock: every telegram carries an `IPOC` that, on real
//! hardware, is a millisecond timestamp advancing by the cycle (+12 on a KR C2 at
//! 12 ms, +4 on a KR C4 at `#IPO_FAST`). Simulators that step by 1 exist too, so
//! the step is *learned* from the stream, never assumed +1: it starts at the
//! configured cycle in milliseconds (what real controllers do) and changes only
//! when another difference is seen three times in a row — so one stray
//! telegram cannot make every later one look like a gap. With the step known the session classifies every telegram as
//! fresh (possibly after a gap), a duplicate, or stale (older than one already
//! answered), and it keeps the per-session statistics an integrator needs to see
//! why a controller stopped RSI.
//!
//! Time comes in as `now_ns` (monotonic nanoseconds); nothing here reads a clock.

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
    /// Older than one already seen: answering it could only be late.
    Stale,
    /// IPOC jumped more than [`RESTART_STEPS`] cycles back or ahead: RSI was
    /// stopped and started again (a live controller stops RSI after a handful
    /// of late replies, so such a gap cannot happen inside one RSI run). A new
    /// session begins: the start pose and the law's state must be forgotten,
    /// because the robot's absolute correction now refers to the new start.
    Restarted,
}

impl Verdict {
    /// Whether this telegram advances the control law. Duplicates and stale
    /// telegrams are still answered (a peer that waits for every reply gets
    /// one; a real controller discards a reply whose IPOC it has moved past),
    /// but with the correction already decided, so no law integrates twice.
    pub fn advances(self) -> bool {
        matches!(
            self,
            Verdict::First | Verdict::Fresh { .. } | Verdict::Restarted
        )
    }
}

/// An IPOC distance, in learned steps, beyond which a jump is a restart.
/// 100 cycles is 1.2 s on a KR C2: far more than any controller's late-reply
/// tolerance (`eERXmaxLatePackages`, `Timeout`) lets a live RSI run miss.
pub const RESTART_STEPS: u64 = 100;

/// Per-session counters, all monotonic within a session.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct SessionStats {
    /// Telegrams accepted into the session (any verdict).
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
    /// Telegrams dropped unanswered because a newer one was already queued.
    pub backlog_skipped: u64,
    /// IPOC-only telegrams (RSI 2.2 start-up quirk).
    pub ipoc_only: u64,
    /// Session restarts detected from the IPOC.
    pub restarts: u64,
    /// Worst turnaround seen, ns.
    pub max_turnaround_ns: u64,
}

/// Tracks one controller's IPOC stream.
#[derive(Debug, Clone)]
pub struct Session {
    last_ipoc: Option<u64>,
    step: u64,
    prior_step: u64,
    candidate: Option<(u64, u32)>,
    late_after_ns: u64,
    stats: SessionStats,
    rx_ns: u64,
}

impl Session {
    /// A new session; a reply slower than `late_after_ns` counts as late.
    /// `prior_step` is the expected IPOC step (the cycle in ms).
    pub fn new(late_after_ns: u64, prior_step: u64) -> Self {
        let prior_step = prior_step.max(1);
        Self {
            last_ipoc: None,
            step: prior_step,
            prior_step,
            candidate: None,
            late_after_ns,
            stats: SessionStats::default(),
            rx_ns: 0,
        }
    }

    /// The IPOC step in use (the prior until another one is confirmed).
    pub fn step(&self) -> u64 {
        self.step
    }

    /// Counters of this session.
    pub fn stats(&self) -> SessionStats {
        self.stats
    }

    /// Last IPOC accepted as fresh.
    pub fn last_ipoc(&self) -> Option<u64> {
        self.last_ipoc
    }

    /// Classifies a telegram received at `now_ns`.
    pub fn on_telegram(&mut self, ipoc: u64, now_ns: u64) -> Verdict {
        self.stats.telegrams += 1;
        let verdict = match self.last_ipoc {
            None => Verdict::First,
            Some(last) if ipoc == last => Verdict::Duplicate,
            Some(last) if ipoc < last => {
                let back = last - ipoc;
                if self.beyond_restart(back) {
                    Verdict::Restarted
                } else {
                    Verdict::Stale
                }
            }
            Some(last) => {
                let delta = ipoc - last;
                if self.beyond_restart(delta) {
                    Verdict::Restarted
                } else {
                    self.learn(delta);
                    Verdict::Fresh {
                        missed: (delta / self.step).saturating_sub(1),
                    }
                }
            }
        };
        match verdict {
            Verdict::First => self.last_ipoc = Some(ipoc),
            Verdict::Fresh { missed } => {
                if missed > 0 {
                    self.stats.gaps += 1;
                    self.stats.missed += missed;
                }
                self.last_ipoc = Some(ipoc);
            }
            Verdict::Restarted => {
                self.stats.restarts += 1;
                self.step = self.prior_step;
                self.candidate = None;
                self.last_ipoc = Some(ipoc);
            }
            Verdict::Duplicate => self.stats.duplicates += 1,
            Verdict::Stale => self.stats.stale += 1,
        }
        self.rx_ns = now_ns;
        verdict
    }

    /// Continues the counters of a previous session (after a reconnect), so
    /// totals stay cumulative; counts the reconnect as a restart.
    pub fn carry(&mut self, previous: SessionStats) {
        self.stats = previous;
        self.stats.restarts += 1;
    }

    /// Counts an IPOC-only telegram (answered like any other, but noted).
    pub fn note_ipoc_only(&mut self) {
        self.stats.ipoc_only += 1;
    }

    /// Counts telegrams that were queued behind a newer one and left unanswered.
    pub fn note_backlog(&mut self, skipped: u64) {
        self.stats.backlog_skipped += skipped;
    }

    /// Records that the reply to the last accepted telegram left at `now_ns`;
    /// returns the turnaround in ns and whether it was late.
    pub fn on_reply(&mut self, now_ns: u64) -> (u64, bool) {
        let turnaround = now_ns.saturating_sub(self.rx_ns);
        self.stats.answered += 1;
        self.stats.max_turnaround_ns = self.stats.max_turnaround_ns.max(turnaround);
        let late = turnaround > self.late_after_ns;
        if late {
            self.stats.late += 1;
        }
        (turnaround, late)
    }

    /// Adopts a new step once the same difference was seen three times in a row.
    fn learn(&mut self, delta: u64) {
        let count = match self.candidate {
            Some((d, n)) if d == delta => n + 1,
            _ => 1,
        };
        self.candidate = Some((delta, count));
        if count >= 3 {
            self.step = delta;
        }
    }

    fn beyond_restart(&self, distance: u64) -> bool {
        distance > self.step.saturating_mul(RESTART_STEPS)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn millisecond_step_and_gaps() {
        let mut s = Session::new(10_000_000, 12);
        assert_eq!(s.on_telegram(1_000, 0), Verdict::First);
        assert_eq!(s.on_telegram(1_012, 1), Verdict::Fresh { missed: 0 });
        assert_eq!(s.step(), 12);
        assert_eq!(s.on_telegram(1_048, 2), Verdict::Fresh { missed: 2 });
        assert_eq!(s.stats().missed, 2);
        assert_eq!(s.stats().gaps, 1);
    }

    #[test]
    fn a_different_step_is_learned_after_three_confirmations() {
        // Configured for 12 ms, the controller runs at 4 ms (KR C4 #IPO_FAST).
        let mut s = Session::new(10_000_000, 12);
        s.on_telegram(100, 0);
        for k in 1..=3u64 {
            assert_eq!(s.on_telegram(100 + 4 * k, 0), Verdict::Fresh { missed: 0 });
        }
        assert_eq!(s.step(), 4);
        assert_eq!(s.on_telegram(124, 0), Verdict::Fresh { missed: 2 });
    }

    #[test]
    fn step_of_one_works_too() {
        let mut s = Session::new(1, 12);
        for i in 0..100u64 {
            let v = s.on_telegram(i, i);
            assert!(v.advances());
        }
        assert_eq!(s.step(), 1);
        assert_eq!(s.stats().missed, 0);
    }

    #[test]
    fn one_stray_telegram_does_not_change_the_step() {
        let mut s = Session::new(10, 12);
        s.on_telegram(1_000, 0);
        s.on_telegram(1_012, 0);
        // An extra telegram one ms later (a duplicate sender, a test tool)...
        assert_eq!(s.on_telegram(1_013, 0), Verdict::Fresh { missed: 0 });
        // ...and the real ones keep their 12 ms step: no phantom gaps.
        assert_eq!(s.on_telegram(1_024, 0), Verdict::Fresh { missed: 0 });
        assert_eq!(s.on_telegram(1_036, 0), Verdict::Fresh { missed: 0 });
        assert_eq!(s.step(), 12);
        assert_eq!(s.stats().missed, 0);
    }

    #[test]
    fn duplicates_and_stale_do_not_advance() {
        let mut s = Session::new(10, 12);
        s.on_telegram(24, 0);
        s.on_telegram(36, 0);
        assert_eq!(s.on_telegram(36, 0), Verdict::Duplicate);
        assert_eq!(s.on_telegram(24, 0), Verdict::Stale);
        assert!(!Verdict::Duplicate.advances());
        assert!(!Verdict::Stale.advances());
        assert_eq!(s.stats().duplicates, 1);
        assert_eq!(s.stats().stale, 1);
        assert_eq!(s.last_ipoc(), Some(36));
    }

    #[test]
    fn large_jump_backwards_is_a_restart() {
        let mut s = Session::new(10, 12);
        s.on_telegram(5_000_000, 0);
        s.on_telegram(5_000_012, 0);
        assert_eq!(s.on_telegram(12, 0), Verdict::Restarted);
        assert_eq!(s.stats().restarts, 1);
        assert_eq!(s.on_telegram(24, 0), Verdict::Fresh { missed: 0 });
    }

    #[test]
    fn a_long_silence_is_a_restart_not_a_gap() {
        let mut s = Session::new(10, 12);
        s.on_telegram(1_000, 0);
        s.on_telegram(1_012, 0);
        // 90 missed cycles: still the same run (a burst of losses).
        assert_eq!(
            s.on_telegram(1_012 + 91 * 12, 0),
            Verdict::Fresh { missed: 90 }
        );
        // 5 s of silence: RSI was restarted.
        assert_eq!(
            s.on_telegram(1_012 + 91 * 12 + 5_000, 0),
            Verdict::Restarted
        );
    }

    #[test]
    fn turnaround_and_late_accounting() {
        let mut s = Session::new(1_000, 12);
        s.on_telegram(1, 10_000);
        assert_eq!(s.on_reply(10_500), (500, false));
        s.on_telegram(13, 20_000);
        assert_eq!(s.on_reply(21_500), (1_500, true));
        assert_eq!(s.stats().late, 1);
        assert_eq!(s.stats().answered, 2);
        assert_eq!(s.stats().max_turnaround_ns, 1_500);
    }
}
