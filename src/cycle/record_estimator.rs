//! The estimator fed the served data stream: one [`CycleRecord`] per answered
//! telegram, from the endpoint's `CycleIo::record` in lockstep or the gateway's
//! `Attachments::cycle_records` ring in `serve` (the control plane drains the ring
//! and calls [`RecordEstimator::feed`]; nothing here runs on the cycle thread).
//!
//! The position along n is `RIst` minus the session's start pose (the first answered
//! telegram of the session, as the cycle takes it), the command is the absolute
//! correction that went on the wire (after the reply guard), the force the cycle's.

use crate::control::ControlConfig;
use crate::cycle::record::{CycleRecord, ReplyKind};
use crate::ident::direction::direction;
use crate::ident::{CellEstimate, CellEstimator, Sample};

/// A [`CellEstimator`] fed [`CycleRecord`]s.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordEstimator {
    inner: CellEstimator,
    n: [f64; 6],
    session: Option<u64>,
    start: Option<[f64; 6]>,
    last_command: f64,
    records: u64,
}

impl RecordEstimator {
    /// For the control section `cfg` (direction n, identification settings) at the
    /// controller cycle `h` (s).
    pub fn new(cfg: &ControlConfig, h: f64) -> Self {
        Self {
            inner: CellEstimator::new(&cfg.identification, h, cfg.gain_switching.force_on),
            n: direction(cfg),
            session: None,
            start: None,
            last_command: 0.0,
            records: 0,
        }
    }

    /// One record. Duplicates, stale and provisional replies carry no new cycle.
    pub fn feed(&mut self, r: &CycleRecord) {
        if r.reply != ReplyKind::Law {
            return;
        }
        if self.session != Some(r.session) {
            self.session = Some(r.session);
            self.start = r.state.actual;
            self.last_command = 0.0;
            self.inner.new_session();
        }
        let (Some(actual), Some(start)) = (r.state.actual, self.start) else {
            return;
        };
        let offset: [f64; 6] = std::array::from_fn(|i| actual[i] - start[i]);
        let command = if r.sent {
            (0..6).map(|i| r.output.absolute[i] * self.n[i]).sum()
        } else {
            self.last_command
        };
        self.last_command = command;
        self.records += 1;
        self.inner.push(&Sample::along(
            &self.n,
            r.state.cycle_index,
            &offset,
            command,
            r.output.force,
            r.output.force_usable,
        ));
    }

    /// The current estimate.
    pub fn estimate(&self) -> CellEstimate {
        self.inner.estimate()
    }

    /// Records used so far.
    pub fn records(&self) -> u64 {
        self.records
    }

    /// The estimator behind it.
    pub fn estimator(&self) -> &CellEstimator {
        &self.inner
    }
}
