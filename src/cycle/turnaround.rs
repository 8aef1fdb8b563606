//! Turnaround (telegram received → reply sent) statistics in a fixed-size
//! histogram: recording never allocates, so it can sit on the cycle path.

use hdrhistogram::Histogram;

use crate::time::Nanos;

/// Turnaround histogram in nanoseconds, 1 ns … 10 s, 3 significant digits.
#[derive(Debug, Clone)]
pub struct Turnaround {
    hist: Histogram<u64>,
}

/// Summary for tables and JSON.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct TurnaroundSummary {
    /// Samples recorded.
    pub count: u64,
    /// Median, µs.
    pub p50_us: f64,
    /// 99th percentile, µs.
    pub p99_us: f64,
    /// Maximum, µs.
    pub max_us: f64,
}

impl Default for Turnaround {
    fn default() -> Self {
        Self::new()
    }
}

impl Turnaround {
    /// An empty histogram (allocated once, here).
    pub fn new() -> Self {
        // Constant, valid bounds: this cannot fail.
        let hist =
            Histogram::new_with_bounds(1, 10_000_000_000, 3).expect("valid histogram bounds");
        Self { hist }
    }

    /// Records one turnaround; values beyond the bounds saturate.
    pub fn record(&mut self, turnaround: Nanos) {
        self.hist.saturating_record(turnaround.as_ns().max(1));
    }

    /// Merges another histogram (e.g. per-connection into the process total).
    pub fn merge(&mut self, other: &Turnaround) {
        let _ = self.hist.add(&other.hist);
    }

    /// p50/p99/max.
    pub fn summary(&self) -> TurnaroundSummary {
        if self.hist.is_empty() {
            return TurnaroundSummary::default();
        }
        let us = |v: u64| v as f64 / 1_000.0;
        TurnaroundSummary {
            count: self.hist.len(),
            p50_us: us(self.hist.value_at_quantile(0.5)),
            p99_us: us(self.hist.value_at_quantile(0.99)),
            max_us: us(self.hist.max()),
        }
    }
}
