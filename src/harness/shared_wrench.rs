//! The simulated world's true wrench, handed from the thread that moves the
//! world to the sensor emulator and its calibration port without a lock.

use crate::ft::Wrench;
use crate::platform::handover::SeqCell;

/// The true wrench of the simulated world, shared between the thread that moves the world
/// and the emulator (a seqlock over six f64 words; `get` never waits for a lock).
pub struct SharedWrench {
    cell: SeqCell<6>,
}

impl SharedWrench {
    /// A cell holding `w`.
    pub fn new(w: Wrench) -> SharedWrench {
        SharedWrench {
            cell: SeqCell::new(w.to_array().map(f64::to_bits)),
        }
    }

    /// Replaces the wrench.
    pub fn set(&self, w: Wrench) {
        self.cell.set(&w.to_array().map(f64::to_bits));
    }

    /// The current wrench.
    pub fn get(&self) -> Wrench {
        Wrench::from(self.cell.get().map(f64::from_bits))
    }
}

impl Default for SharedWrench {
    fn default() -> Self {
        SharedWrench::new(Wrench::ZERO)
    }
}
