//! Averaging raw samples for a tare, allocation-free.

use crate::ft::Wrench;

/// Running mean of raw sensor samples for [`super::WrenchProcessor::tare`]: the
/// bias must be captured from a mean, not one sample, or the sensor noise of
/// that one sample becomes a permanent offset.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TareAccumulator {
    sum: Wrench,
    count: u32,
}

impl TareAccumulator {
    /// An empty accumulator.
    pub fn new() -> Self {
        Self::default()
    }

    /// Add one raw sample; non-finite samples are skipped (returns false).
    pub fn push(&mut self, raw: Wrench) -> bool {
        if !raw.is_finite() {
            return false;
        }
        self.sum += raw;
        self.count = self.count.saturating_add(1);
        true
    }

    /// Add the mean of `n` raw samples in one step (O(1) whatever `n`).
    pub(crate) fn push_mean(&mut self, mean: Wrench, n: u32) -> bool {
        if !mean.is_finite() || n == 0 {
            return false;
        }
        self.sum += mean * f64::from(n);
        self.count = self.count.saturating_add(n);
        true
    }

    /// Samples accumulated so far.
    pub fn count(&self) -> u32 {
        self.count
    }

    /// The mean, or `None` before the first sample.
    pub fn mean(&self) -> Option<Wrench> {
        (self.count > 0).then(|| self.sum * (1.0 / f64::from(self.count)))
    }

    /// Start over.
    pub fn clear(&mut self) {
        *self = Self::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_of_samples_skipping_non_finite() {
        let mut acc = TareAccumulator::new();
        assert_eq!(acc.mean(), None);
        assert!(acc.push(Wrench::from([1.0, 2.0, 3.0, 0.0, 0.0, 1.0])));
        assert!(!acc.push(Wrench::from([f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0])));
        assert!(acc.push(Wrench::from([3.0, 2.0, 1.0, 0.0, 0.0, -1.0])));
        assert_eq!(acc.count(), 2);
        assert_eq!(
            acc.mean().unwrap().to_array(),
            [2.0, 2.0, 2.0, 0.0, 0.0, 0.0]
        );
        acc.clear();
        assert_eq!(acc.count(), 0);
    }
}
