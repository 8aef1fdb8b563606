//! Contact detection with hysteresis: the switch that gain scheduling hangs on (paper §V,
//! "switch the controller gains in dependence on the contact situation").
//!
//! Why hysteresis: a force hovering around one threshold would toggle the gains every cycle.

/// Contact state of one axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactDetector {
    force_on: f64,
    force_off: f64,
    in_contact: bool,
}

impl ContactDetector {
    /// Enter above `force_on`, leave below `force_off` (< `force_on`), N.
    pub fn new(force_on: f64, force_off: f64) -> Self {
        Self {
            force_on,
            force_off,
            in_contact: false,
        }
    }

    /// Updates with the pressing force `F` (N), returns the contact state.
    pub fn update(&mut self, force: f64) -> bool {
        if self.in_contact {
            if force < self.force_off {
                self.in_contact = false;
            }
        } else if force > self.force_on {
            self.in_contact = true;
        }
        self.in_contact
    }

    /// Current state.
    pub fn in_contact(&self) -> bool {
        self.in_contact
    }

    /// The state a resumed session was in (a restarted gateway, `cycle::restart`).
    pub fn set(&mut self, in_contact: bool) {
        self.in_contact = in_contact;
    }

    /// Back to "free space".
    pub fn reset(&mut self) {
        self.in_contact = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hysteresis_holds_between_thresholds() {
        let mut c = ContactDetector::new(5.0, 2.0);
        assert!(!c.update(4.9));
        assert!(c.update(5.1));
        assert!(c.update(3.0)); // between thresholds: stays in contact
        assert!(c.update(2.0));
        assert!(!c.update(1.9));
        assert!(!c.update(4.0)); // between thresholds: stays out
    }
}
