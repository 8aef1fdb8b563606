//! Identification stays honest through a long press that stands still (issue 16):
//! the demo's cell (82 N/mm, T_Rob 500 ms, T_d 36 ms) pressed by the demo's damping
//! law for 10 min in lockstep, with and without sensor noise. RIst carries 4 decimals
//! (0.1 µm), so once the press settles the positions stop telling anything about
//! c_E; every estimate, every cycle, must then be held (or not identified) — never
//! a wrong value with an uncertainty that excludes the truth.

mod lockstep_run;

use forcegate::ident::{CellEstimate, Estimated};
use lockstep_run::{run, scenario};

const DEMO: &str = "rsi_configs/scenarios/demo.toml";
const C_E: f64 = 82.0;
const T_ROB: f64 = 0.5;
const T_D: f64 = 0.036;

/// Within 10 % of the truth and within 4σ of it (to the rounding of an exact fit).
fn right(e: &Estimated, truth: f64) -> bool {
    let err = (e.value - truth).abs();
    err <= 0.1 * truth && err <= 4.0 * e.std + 1e-9 * truth
}

fn check(what: &str, k: usize, e: &CellEstimate) {
    for (name, v, truth) in [
        ("c_E", e.stiffness, C_E),
        ("T_Rob", e.time_constant, T_ROB),
        ("T_d", e.dead_time, T_D),
    ] {
        if let Some(v) = v {
            assert!(right(&v, truth), "{what}: cycle {k}: {name} {v:?}");
        }
    }
}

#[test]
fn a_ten_minute_press_holds_the_right_values_and_says_so() {
    for noise in ["0", "0.5"] {
        let s = scenario(
            DEMO,
            &[
                "duration=\"600s\"".into(),
                format!("sensor.noise_force={noise}"),
            ],
        );
        let r = run(&s);
        assert_eq!(r.stopped, None);
        assert_eq!(r.rec.t.len(), 50_000, "noise {noise}");
        let contact = r.contact().expect("contact");
        let mut held_from = None;
        for (k, (served, cycle)) in r.estimates.iter().zip(&r.cycle_estimates).enumerate() {
            let what = format!("noise {noise} N");
            check(&format!("{what}, served"), k, served);
            let cycle = cycle.expect("the cycle identifies (approach on)");
            check(&format!("{what}, cycle"), k, &cycle);
            if k > contact
                && held_from.is_none()
                && cycle.stiffness.is_some_and(|e| e.held_since.is_some())
            {
                held_from = Some(k);
            }
        }
        // Identified in the landing, then held for the rest of the still press.
        let last = r.cycle_estimates.last().copied().flatten().unwrap();
        let c = last.stiffness.expect("c_E identified in the landing");
        let since = c.held_since.expect("c_E held in the still press");
        assert!(since < 60.0, "noise {noise}: {c:?}");
        assert!((c.value - C_E).abs() < 0.03 * C_E, "noise {noise}: {c:?}");
        let t = last.time_constant.expect("T_Rob");
        assert!(
            (t.value - T_ROB).abs() < 0.05 * T_ROB,
            "noise {noise}: {t:?}"
        );
        eprintln!(
            "noise {noise} N: c_E {} (held from cycle {held_from:?}), T_Rob {}, T_d {}",
            c.describe(1.0, 2, "N/mm"),
            t.describe(1e3, 1, "ms"),
            last.dead_time.unwrap().describe(1e3, 1, "ms")
        );
        assert_eq!(
            r.estimates.last().unwrap().stiffness.map(|e| e.value),
            Some(c.value)
        );
    }
}

/// With `control.adaptive`, the contact gain is designed from the landing's estimate
/// and never re-designed in the still press (the held value does not move).
#[test]
fn the_adaptive_gain_stays_put_through_a_ten_minute_press() {
    for noise in ["0", "0.5"] {
        let s = scenario(
            DEMO,
            &[
                "duration=\"600s\"".into(),
                format!("sensor.noise_force={noise}"),
                "control.adaptive=true".into(),
            ],
        );
        let r = run(&s);
        assert_eq!(r.stopped, None);
        let i60 = (60.0 / 0.012) as usize;
        let g = r.gain[i60];
        assert!(g > 0.0, "noise {noise}: {g}");
        assert!(
            r.gain[i60..].iter().all(|x| *x == g),
            "noise {noise}: the gain moved after 60 s: {g} → {:?}",
            r.gain[i60..].iter().find(|x| **x != g)
        );
        let f = &r.rec.true_force[i60..];
        let worst = f.iter().map(|f| (f - 50.0).abs()).fold(0.0, f64::max);
        assert!(worst < 2.0, "noise {noise}: |F − 50 N| up to {worst}");
        eprintln!(
            "noise {noise} N: adaptive contact gain {g:.3} N·s/mm from 60 s to 600 s, |F − 50| ≤ {worst:.3} N"
        );
    }
}
