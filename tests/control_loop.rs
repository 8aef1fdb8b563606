//! Closed loop against the paper: controller → robot plant (eq. 9, exact ZOH, T_Rob = 0.5 s,
//! T_d = 36 ms, 12 ms cycle) → spring environment (eq. 10, c_E = 82 N/mm) → back.
//! Expected values come from the paper's formulas, not from the code.

use forcegate::control::{ControlConfig, ControlInput, Controller, LawKind, SchedulePoint};
use forcegate::sim::plant::{Plant, PlantParams};

const DT: f64 = 0.012;
const C_E: f64 = 82.0;

struct Trace {
    force: Vec<f64>,
    corr: Vec<f64>,
    contact: Vec<bool>,
    saturated: Vec<bool>,
}

/// Runs `seconds` with the surface at `x_e` (mm along n from the start pose).
fn run_with(
    cfg: &ControlConfig,
    x_e: f64,
    seconds: f64,
    p: PlantParams,
    usable: impl Fn(usize) -> bool,
) -> Trace {
    let mut ctl = Controller::new(cfg, DT).unwrap();
    let mut plant = Plant::new(p, 0.0).unwrap();
    let n = cfg.contact_direction;
    let steps = (seconds / DT).round() as usize;
    let mut tr = Trace {
        force: vec![],
        corr: vec![],
        contact: vec![],
        saturated: vec![],
    };
    for k in 0..steps {
        let x = plant.output();
        let f = if x > x_e { C_E * (x - x_e) } else { 0.0 };
        let reaction = [-f * n[0], -f * n[1], -f * n[2], 0.0, 0.0, 0.0];
        let input = ControlInput {
            t: k as f64 * DT,
            dt: DT,
            reaction_base: reaction,
            contact_force: f,
            actual_offset: [x * n[0], x * n[1], x * n[2], 0.0, 0.0, 0.0],
            force_usable: usable(k),
            external_setpoint: None,
        };
        let out = ctl.step(&input);
        // RKorr = ΔX·n; the robot's position along n is RKorr·n.
        let along: f64 = (0..3).map(|i| out.correction[i] * n[i]).sum();
        assert!((along - out.along_n).abs() < 1e-12);
        plant.step(along);
        tr.force.push(f);
        tr.corr.push(along);
        tr.contact.push(out.in_contact);
        tr.saturated.push(out.saturated);
    }
    tr
}

fn run(cfg: &ControlConfig, x_e: f64, seconds: f64) -> Trace {
    run_with(cfg, x_e, seconds, PlantParams::default(), |_| true)
}

fn last(v: &[f64]) -> f64 {
    *v.last().unwrap()
}

fn max(v: &[f64]) -> f64 {
    v.iter().cloned().fold(f64::MIN, f64::max)
}

fn within(actual: f64, expected: f64, rel: f64) {
    assert!(
        (actual - expected).abs() <= rel * expected.abs(),
        "{actual} vs {expected}"
    );
}

fn stiffness(xd: f64, f1: Option<f64>) -> ControlConfig {
    let mut c = ControlConfig {
        law: LawKind::Stiffness,
        ..Default::default()
    };
    c.stiffness.c = 128.0;
    c.stiffness.position = xd;
    c.stiffness.filter_f1 = f1;
    c
}

#[test]
fn stiffness_steady_state_is_eq6_with_and_without_gf1() {
    let c_c = C_E * 128.0 / (C_E + 128.0); // 49.98 N/mm
    for xd in [0.2, 0.4, 1.0] {
        for f1 in [Some(0.2), None] {
            let tr = run(&stiffness(xd, f1), 0.0, 10.0);
            within(last(&tr.force), c_c * xd, 0.005);
            let overshoot = max(&tr.force) / (c_c * xd) - 1.0;
            eprintln!(
                "stiffness X_d={xd} G_F1={f1:?}: F_end={:.3} N overshoot {:.1} %",
                last(&tr.force),
                overshoot * 100.0
            );
            if f1.is_some() {
                assert!(overshoot < 0.01, "G_F1 gives a smooth approach");
            }
        }
    }
}

#[test]
fn unfiltered_stiffness_with_dead_time_is_stable_by_small_gain() {
    // |L(jω)| = (c_E/c)·|G_Rob| ≤ c_E/c = 0.64 < 1 for every ω and every dead time, so the
    // linear loop cannot go unstable; check the force error decays for T_d = 36 ms and 120 ms.
    for td in [0.036, 0.120] {
        let p = PlantParams {
            dead_time: td,
            ..PlantParams::default()
        };
        let tr = run_with(&stiffness(1.0, None), 0.0, 10.0, p, |_| true);
        let target = C_E * 128.0 / (C_E + 128.0);
        let n = tr.force.len();
        let early = tr.force[n / 10..n / 5]
            .iter()
            .map(|f| (f - target).abs())
            .fold(0.0, f64::max);
        let late = tr.force[n * 4 / 5..]
            .iter()
            .map(|f| (f - target).abs())
            .fold(0.0, f64::max);
        eprintln!(
            "unfiltered T_d={td}: overshoot {:.1} %, late error {late:.2e}",
            (max(&tr.force) / target - 1.0) * 100.0
        );
        assert!(late < early.max(1e-9) && late < 0.005 * target);
    }
}

#[test]
fn damping_steady_state_is_eq8_from_free_space() {
    for (d, v) in [(5.0, 10.0), (10.0, 5.0), (5.0, 4.0), (8.0, 5.0)] {
        let mut cfg = ControlConfig {
            law: LawKind::Damping,
            ..Default::default()
        };
        cfg.damping.d = d;
        cfg.damping.velocity = v;
        let tr = run(&cfg, 2.0, 60.0);
        assert!(
            tr.force[0] == 0.0 && tr.contact.iter().any(|c| *c),
            "contact established from free space"
        );
        within(last(&tr.force), d * v, 0.005);
        eprintln!(
            "damping d={d} v={v}: F_end={:.3} N, peak {:.1} N",
            last(&tr.force),
            max(&tr.force)
        );
    }
}

fn explicit_p(kp: f64) -> ControlConfig {
    let mut cfg = ControlConfig {
        law: LawKind::ExplicitP,
        ..Default::default()
    };
    cfg.explicit_p.kp = kp;
    cfg.explicit_p.force = 50.0;
    cfg.limits.max_correction = 1e6;
    cfg.limits.max_rate = 1e6;
    cfg
}

#[test]
fn explicit_p_reaches_force_setpoint_from_free_space() {
    // Free space: X_cmd − X = K_p·F_d, so T_Rob·Ẋ = K_p·F_d − T_d·Ẋ, v = K_p·F_d/(T_Rob + T_d);
    // sampled exactly: v = K_p·F_d/(h/(1 − e^{−h/T_Rob}) + T_d) = K_p·F_d/0.54203 s.
    let kp = 0.06;
    let tr = run(&explicit_p(kp), 40.0, 40.0);
    within(last(&tr.force), 50.0, 0.005);
    let a = (-DT / 0.5f64).exp();
    let v = kp * 50.0 / (DT / (1.0 - a) + 0.036);
    let speed = (tr.corr[500] - tr.corr[499]) / DT;
    within(speed, v, 0.005);
    assert!(speed >= 5.0, "approach speed {speed}");
    eprintln!(
        "explicit P kp={kp}: approach {speed:.3} mm/s, peak {:.1} N",
        max(&tr.force)
    );
}

/// Stability bound of the sampled P loop in contact, from its characteristic equation
/// x[k+1] = a·x[k] + (1 − a)(1 − K)·x[k−3] (K = K_p·c_E), by bisection on growth.
fn p_loop_grows(k_gain: f64) -> bool {
    let a = (-DT / 0.5f64).exp();
    let mut h = [1.0f64, 0.0, 0.0, 0.0];
    for _ in 0..40_000 {
        let next = a * h[0] + (1.0 - a) * (1.0 - k_gain) * h[3];
        h = [next, h[0], h[1], h[2]];
        if next.abs() > 1e3 {
            return true;
        }
    }
    false
}

#[test]
fn explicit_p_stability_bound() {
    let (mut lo, mut hi) = (0.5, 100.0);
    assert!(!p_loop_grows(lo) && p_loop_grows(hi));
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if p_loop_grows(mid) {
            hi = mid
        } else {
            lo = mid
        }
    }
    let kp_crit = lo / C_E;
    eprintln!("sampled P loop: K_crit = {lo:.3}, K_p,crit = {kp_crit:.4} mm/N on c_E = 82 N/mm");
    // The controller in the loop agrees: stable at 0.9·K_p,crit, unstable at 1.1·K_p,crit.
    let settle = |kp: f64| {
        let tr = run(&explicit_p(kp), -0.5, 40.0);
        let n = tr.force.len();
        tr.force[n - 200..]
            .iter()
            .map(|f| (f - 50.0).abs())
            .fold(0.0, f64::max)
    };
    assert!(settle(0.9 * kp_crit) < 0.25);
    assert!(settle(1.1 * kp_crit) > 5.0);
}

#[test]
fn explicit_i_reaches_force_setpoint_with_stable_press() {
    let mut cfg = ControlConfig {
        law: LawKind::ExplicitI,
        ..Default::default()
    };
    cfg.explicit_i.ki = 0.1;
    cfg.explicit_i.force = 50.0;
    let tr = run(&cfg, 2.0, 30.0);
    let speed = (tr.corr[50] - tr.corr[49]) / DT;
    within(speed, 5.0, 1e-9); // K_i·F_d
    within(last(&tr.force), 50.0, 0.005);
    eprintln!("explicit I ki=0.1: peak {:.1} N", max(&tr.force));
    // PI variant with anti-windup clamp.
    cfg.explicit_i.kp = 0.01;
    cfg.explicit_i.integral_limit = Some(10.0);
    let tr = run(&cfg, 2.0, 30.0);
    within(last(&tr.force), 50.0, 0.005);
}

#[test]
fn impedance_steady_state_is_eq6() {
    let mut cfg = ControlConfig {
        law: LawKind::Impedance,
        ..Default::default()
    };
    cfg.impedance.m = 10.0;
    cfg.impedance.d = 2.0;
    cfg.impedance.c = 128.0;
    cfg.impedance.position = 1.0;
    let tr = run(&cfg, 0.0, 10.0);
    within(last(&tr.force), C_E * 128.0 / (C_E + 128.0), 0.005);
}

#[test]
fn impedance_critical_mass_matches_routh_hurwitz() {
    // Eq. (19) denominator ·c_E: T·m·s³ + (T·d + m)·s² + d·s + c_E; Hurwitz: (T·d + m)·d > T·m·c_E.
    let (t, d) = (0.5, 2.0);
    let m_crit = t * d * d / (t * C_E - d); // N·s²/mm
    let m_kg = m_crit / forcegate::control::impedance::KG_TO_NS2_PER_MM;
    eprintln!("critical mass {m_crit:.5} N·s²/mm = {m_kg:.2} kg");
    assert!((m_kg - 51.5).abs() < 0.5, "paper: about 51.5 kg");
    // The mass–damper in the loop (T_d = 0 as in eq. 18), X_d ramp 10 mm/s → F = d·Ẋ_d = 20 N.
    let spread = |m: f64| {
        let mut cfg = ControlConfig {
            law: LawKind::Impedance,
            ..Default::default()
        };
        cfg.impedance.m = m;
        cfg.impedance.d = d;
        cfg.impedance.c = 0.0;
        cfg.schedule = vec![SchedulePoint {
            at: 100.0,
            setpoint: 1000.0,
            ramp: true,
        }];
        cfg.limits.max_correction = 1e6;
        cfg.limits.max_rate = 1e6;
        let p = PlantParams {
            dead_time: 0.0,
            ..PlantParams::default()
        };
        let tr = run_with(&cfg, 0.0, 30.0, p, |_| true);
        let n = tr.force.len();
        let tail = &tr.force[n - 300..];
        eprintln!("m={m} kg: F_end {:.2}", last(&tr.force));
        max(tail) - tail.iter().cloned().fold(f64::MAX, f64::min)
    };
    assert!(spread(0.5 * m_kg) < 0.2, "stable well below m_crit");
    assert!(spread(2.0 * m_kg) > 5.0, "unstable well above m_crit");
}

fn jumps_at_switch(tr: &Trace) -> (usize, f64, f64) {
    let k = tr.contact.iter().position(|c| *c).unwrap();
    let jump = (tr.corr[k] - tr.corr[k - 1]).abs();
    let before = (tr.corr[k - 1] - tr.corr[k - 2]).abs();
    (k, jump, before)
}

#[test]
fn gain_switching_is_bumpless_and_keeps_steady_state() {
    // Damping: d_free = 2.5 (approach d·Ẋ_d/d_free = 20 mm/s), d_contact = 10. The command
    // leads the robot by v·T_Rob at impact, so the force overshoots and the tool bounces a
    // few times before it settles (the dilemma the paper describes) — steady state is still eq. 8.
    let mut cfg = ControlConfig {
        law: LawKind::Damping,
        ..Default::default()
    };
    cfg.damping.d_free = Some(2.5);
    cfg.damping.d_contact = Some(10.0);
    let tr = run(&cfg, 5.0, 30.0);
    let (_, jump, before) = jumps_at_switch(&tr);
    assert!(jump <= before * 1.01, "damping jump {jump} vs {before}");
    within(last(&tr.force), 50.0, 0.005);
    // Explicit I: ki_free = 0.2 (10 mm/s), ki_contact = 0.02.
    let mut cfg = ControlConfig {
        law: LawKind::ExplicitI,
        ..Default::default()
    };
    cfg.explicit_i.ki_free = Some(0.2);
    cfg.explicit_i.ki_contact = Some(0.02);
    let tr = run(&cfg, 5.0, 30.0);
    let (k, jump, before) = jumps_at_switch(&tr);
    assert!(jump <= before * 1.01, "I jump {jump} vs {before}");
    within(last(&tr.force), 50.0, 0.005);
    assert_eq!(
        tr.contact[k..].iter().filter(|c| !**c).count(),
        0,
        "hysteresis holds contact"
    );
    // Explicit P: kp_free = 0.1, kp_contact = 0.02; a naive switch would jump 0.08·(F_d − F).
    let mut cfg = explicit_p(0.05);
    cfg.explicit_p.kp_free = Some(0.1);
    cfg.explicit_p.kp_contact = Some(0.02);
    let tr = run(&cfg, 5.0, 30.0);
    let (k, jump, before) = jumps_at_switch(&tr);
    assert_eq!(
        tr.contact[k..].iter().filter(|c| !**c).count(),
        0,
        "hysteresis holds contact"
    );
    let naive = 0.08 * (50.0 - tr.force[k]);
    // Bumpless: at the switch the command equals what the free gain alone would send now.
    let free_only = run(&explicit_p(0.1), 5.0, 30.0);
    assert!(
        (tr.corr[k] - free_only.corr[k]).abs() < 1e-9 && naive > 1.0,
        "P jump {jump} (naive {naive}, before {before})"
    );
    within(last(&tr.force), 50.0, 0.005);
}

#[test]
fn limits_saturate_and_flag() {
    // Damping pushing towards a surface 20 mm away with a 1 mm correction limit.
    let mut cfg = ControlConfig {
        law: LawKind::Damping,
        ..Default::default()
    };
    cfg.limits.max_correction = 1.0;
    let tr = run(&cfg, 20.0, 3.0);
    assert!(tr.corr.iter().all(|c| c.abs() <= 1.0 + 1e-12));
    assert!(*tr.saturated.last().unwrap());
    // Rate limit: a 10 mm stiffness step with 10 mm/s allowed.
    let mut cfg = stiffness(10.0, None);
    cfg.limits.max_rate = 10.0;
    let tr = run(&cfg, 50.0, 0.5);
    for w in tr.corr.windows(2) {
        assert!((w[1] - w[0]).abs() <= 10.0 * DT + 1e-12);
    }
    assert!(tr.saturated[1]);
    // Damping recovers at once after a clipped approach (anti-windup by tracking).
    let mut cfg = ControlConfig {
        law: LawKind::Damping,
        ..Default::default()
    };
    cfg.limits.max_correction = 3.0;
    let tr = run(&cfg, 2.0, 40.0);
    within(last(&tr.force), 50.0, 0.005);
}

#[test]
fn unusable_force_holds_the_correction() {
    let cfg = ControlConfig {
        law: LawKind::Damping,
        ..Default::default()
    };
    let tr = run_with(&cfg, 2.0, 20.0, PlantParams::default(), |k| {
        !(500..600).contains(&k)
    });
    let held = tr.corr[499];
    assert!(tr.corr[500..600].iter().all(|c| *c == held));
    assert!(!tr.saturated[550]);
    within(last(&tr.force), 50.0, 0.005);
}

#[test]
fn external_setpoint_overrides_schedule() {
    let mut cfg = ControlConfig {
        law: LawKind::ExplicitP,
        ..Default::default()
    };
    cfg.schedule = vec![SchedulePoint {
        at: 0.0,
        setpoint: 30.0,
        ramp: false,
    }];
    let mut ctl = Controller::new(&cfg, DT).unwrap();
    let mut input = ControlInput {
        t: 1.0,
        dt: DT,
        reaction_base: [0.0; 6],
        contact_force: 0.0,
        actual_offset: [0.0; 6],
        force_usable: true,
        external_setpoint: None,
    };
    assert_eq!(ctl.step(&input).setpoint, 30.0);
    input.external_setpoint = Some(42.0);
    let out = ctl.step(&input);
    assert_eq!(out.setpoint, 42.0);
    // n = [0,0,−1]: RKorr.Z = −ΔX.
    assert!((out.correction[2] + 0.05 * 42.0).abs() < 1e-12 && out.along_n > 0.0);
    ctl.reset();
}

#[test]
fn axes_mode_controls_selected_axes_only() {
    let mut cfg = ControlConfig {
        law: LawKind::ExplicitI,
        ..Default::default()
    };
    cfg.axes = Some([false, true, false, false, false, false]);
    let mut ctl = Controller::new(&cfg, DT).unwrap();
    let input = ControlInput {
        t: 0.0,
        dt: DT,
        reaction_base: [-10.0, -10.0, -10.0, 0.0, 0.0, 0.0],
        contact_force: 0.0,
        actual_offset: [0.0; 6],
        force_usable: true,
        external_setpoint: None,
    };
    let out = ctl.step(&input);
    // Pressing force on Y is −reaction_y = 10 N; ΔX_y = dt·K_i·(50 − 10).
    assert!((out.correction[1] - DT * 0.1 * 40.0).abs() < 1e-12);
    assert_eq!([out.correction[0], out.correction[2]], [0.0, 0.0]);
}
