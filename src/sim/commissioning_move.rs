//! The commissioning move of `forcegate identify`: a small correction along n in free
//! space, served as the gateway's `[[script]]` (absolute corrections, one step each
//! cycle for a chirp), that excites the robot's lag for [`CellEstimator`].
//!
//! `steps`: rest for 100 ms, `amplitude` along n, back to 0 at half time. `chirp`:
//! `amplitude·sin(φ(t))` with the frequency swept linearly from 0.2 Hz to 3 Hz. Both
//! stay within `amplitude`; the reply guard splits a step larger than
//! `max_rate × 3 cycles` into several replies (the estimator uses what was sent).
//!
//! [`CellEstimator`]: crate::ident::CellEstimator

use std::time::Duration;

use crate::config::ScriptStep;
use crate::control::{IdentificationConfig, MoveShape};

/// Rest before the move starts, s.
pub const LEAD_IN: f64 = 0.1;

/// The move as script steps for the direction weights `n` (X..C) at cycle `h` (s).
pub fn script(cfg: &IdentificationConfig, n: [f64; 6], h: f64) -> Vec<ScriptStep> {
    let a = cfg.amplitude;
    let along = |v: f64| -> [f64; 6] { n.map(|w| v * w) };
    let at = |t: f64| Duration::from_secs_f64(t.max(0.0));
    match cfg.shape {
        MoveShape::Steps => vec![
            ScriptStep {
                at: at(LEAD_IN),
                correction: along(a),
            },
            ScriptStep {
                at: at(LEAD_IN + 0.5 * (cfg.duration - LEAD_IN)),
                correction: along(0.0),
            },
        ],
        MoveShape::Chirp => {
            let (f0, f1) = (0.2, 3.0);
            let span = (cfg.duration - LEAD_IN).max(h);
            let cycles = (span / h).ceil() as usize;
            (0..=cycles)
                .map(|k| {
                    let t = k as f64 * h;
                    // φ(t) = 2π(f0·t + (f1 − f0)·t²/(2·span))
                    let phase = std::f64::consts::TAU * (f0 * t + (f1 - f0) * t * t / (2.0 * span));
                    let v = if k == cycles { 0.0 } else { a * phase.sin() };
                    ScriptStep {
                        at: at(LEAD_IN + t),
                        correction: along(v),
                    }
                })
                .collect()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_and_chirp_stay_within_the_amplitude() {
        let mut cfg = IdentificationConfig::default();
        let n = [0.0, 0.0, -1.0, 0.0, 0.0, 0.0];
        let s = script(&cfg, n, 0.012);
        assert_eq!(s.len(), 2);
        assert_eq!(s[0].correction[2], 2.0);
        assert_eq!(s[1].correction[2], 0.0);
        cfg.shape = MoveShape::Chirp;
        let s = script(&cfg, n, 0.012);
        assert!(s.len() > 150);
        assert!(s.iter().all(|x| x.correction[2].abs() <= 2.0));
        assert!(s.windows(2).all(|w| w[0].at <= w[1].at));
        assert_eq!(s.last().unwrap().correction[2], 0.0);
    }
}
