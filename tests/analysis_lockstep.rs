//! The discrete pre-flight model against the loop the lockstep simulation runs:
//! `control::Controller` → `sim::plant::Plant` (exact ZOH, dead time) → linear spring →
//! back, with the mock KR C2's transport (the reply to telegram k is applied from tick
//! k + 1 on: `sim::mock_krc::MockKrc::tick` applies the correction, then steps the plant,
//! then reports the new pose). Critical values come from the analysis; the verdicts on
//! either side come from the simulation.

use forcegate::analysis::critical::{self, Side};
use forcegate::analysis::law_model::force_step_response;
use forcegate::analysis::{CellModel, LawParams, preflight};
use forcegate::control::{ControlConfig, ControlInput, Controller, LawKind};
use forcegate::sim::plant::{Plant, PlantParams};

fn paper() -> CellModel {
    CellModel::default()
}

/// Forces `F[k]` seen in telegrams 1..=steps. The surface is at `x_e` (mm along n from the
/// start pose), the spring is linear (`F = c_E (X − X_E)` also when negative) so the loop
/// is exactly the linear model.
fn lockstep(cfg: &ControlConfig, cell: &CellModel, x_e: f64, steps: usize) -> Vec<f64> {
    let mut cfg = cfg.clone();
    cfg.limits.max_correction = 1e9;
    cfg.limits.max_rate = 1e12;
    let mut ctl = Controller::new(&cfg, cell.cycle).unwrap();
    let mut plant = Plant::new(
        PlantParams {
            time_constant: cell.t_rob,
            dead_time: cell.t_d,
            cycle: cell.cycle,
            quantum: 0.0,
        },
        0.0,
    )
    .unwrap();
    let n = cfg.contact_direction;
    let mut correction = 0.0;
    let mut forces = Vec::with_capacity(steps);
    for k in 0..steps {
        // tick k+1: the last reply's correction drives the robot for one cycle, then RIst.
        let x = plant.step(correction);
        let f = cell.c_e * (x - x_e);
        let out = ctl.step(&ControlInput {
            t: k as f64 * cell.cycle,
            dt: cell.cycle,
            reaction_base: [-f * n[0], -f * n[1], -f * n[2], 0.0, 0.0, 0.0],
            contact_force: f,
            actual_offset: [x * n[0], x * n[1], x * n[2], 0.0, 0.0, 0.0],
            force_usable: true,
            external_setpoint: None,
        });
        correction = out.along_n;
        forces.push(f);
    }
    forces
}

/// Late over early amplitude of the cycle-to-cycle force change (0 in any settled loop).
fn growth(forces: &[f64]) -> f64 {
    let d: Vec<f64> = forces.windows(2).map(|w| (w[1] - w[0]).abs()).collect();
    let n = d.len();
    let early = d[n / 8..n / 4].iter().fold(0.0f64, |a, &b| a.max(b));
    let late = d[n - n / 8..].iter().fold(0.0f64, |a, &b| a.max(b));
    late / early
}

fn law(kind: LawKind) -> ControlConfig {
    ControlConfig {
        law: kind,
        ..Default::default()
    }
}

/// Finds the discrete critical value of `key`, then runs the simulation at
/// `(1 ∓ margin)·value` and checks decay on the stable side and growth on the other.
fn check_critical(
    cell: &CellModel,
    model: &LawParams,
    key: &str,
    cfg_at: impl Fn(f64) -> ControlConfig,
    margin: f64,
    steps: usize,
) -> f64 {
    let crit = critical::critical_params(cell, model).unwrap();
    let c = crit.iter().find(|c| c.name == key).unwrap();
    let v = c
        .value
        .unwrap_or_else(|| panic!("{key}: no discrete critical value"));
    let (stable_at, unstable_at) = match c.direction {
        Side::StableAbove => (v * (1.0 + margin), v * (1.0 - margin)),
        Side::StableBelow => (v * (1.0 - margin), v * (1.0 + margin)),
    };
    let x_e = -0.1; // start pressed 0.1 mm into the part
    let gs = growth(&lockstep(&cfg_at(stable_at), cell, x_e, steps));
    let gu = growth(&lockstep(&cfg_at(unstable_at), cell, x_e, steps));
    eprintln!(
        "{key}: discrete critical {v:.6} ({:?}, continuous {:?}); growth {gs:.3e} at {stable_at:.6}, {gu:.3e} at {unstable_at:.6}",
        c.direction, c.continuous
    );
    assert!(gs < 1.0, "{key} = {stable_at}: should decay, growth {gs}");
    assert!(gu > 1.0, "{key} = {unstable_at}: should grow, growth {gu}");
    v
}

#[test]
fn stiffness_critical_c_with_and_without_loop_filters() {
    for (tf2, tf3) in [(None, None), (Some(0.05), None), (None, Some(0.1))] {
        let model = LawParams::Stiffness {
            c: 128.0,
            tf1: Some(0.2),
            tf2,
            tf3,
            x_d: 0.0,
        };
        check_critical(
            &paper(),
            &model,
            "control.stiffness.c",
            |c| {
                let mut cfg = law(LawKind::Stiffness);
                cfg.stiffness.c = c;
                cfg.stiffness.filter_f1 = Some(0.2);
                cfg.stiffness.filter_f2 = tf2;
                cfg.stiffness.filter_f3 = tf3;
                cfg
            },
            0.02,
            6000,
        );
    }
}

#[test]
fn damping_critical_d() {
    let model = LawParams::Damping {
        d: 5.0,
        velocity: 0.0,
    };
    check_critical(
        &paper(),
        &model,
        "control.damping.d",
        |d| {
            let mut cfg = law(LawKind::Damping);
            cfg.damping.d = d;
            cfg.damping.velocity = 0.0;
            cfg
        },
        0.02,
        8000,
    );
}

#[test]
fn explicit_p_critical_kp() {
    let model = LawParams::ExplicitP {
        kp: 0.005,
        force: 0.0,
    };
    let kc = check_critical(
        &paper(),
        &model,
        "control.explicit_p.kp",
        |kp| {
            let mut cfg = law(LawKind::ExplicitP);
            cfg.explicit_p.kp = kp;
            cfg.explicit_p.force = 0.0;
            cfg
        },
        0.02,
        8000,
    );
    // By hand: x[k+1] = a x[k] + (1 − a)(1 − K) x[k−3], K = K_p c_E; the boundary is where
    // z³(z − a) = (1 − a)(1 − K) has a root on the unit circle.
    let a = (-0.024f64).exp();
    let char_at = |k: f64| {
        forcegate::analysis::polynomial::Polynomial::new(vec![
            -(1.0 - a) * (1.0 - k),
            0.0,
            0.0,
            -a,
            1.0,
        ])
        .roots()
        .unwrap()
        .iter()
        .map(|r| r.norm())
        .fold(0.0, f64::max)
    };
    assert!(char_at(kc * 82.0 * 0.999) < 1.0 && char_at(kc * 82.0 * 1.001) > 1.0);
}

#[test]
fn explicit_i_and_pi_critical_ki() {
    for kp in [0.0, 0.002] {
        let model = if kp > 0.0 {
            LawParams::ExplicitPi {
                ki: 0.1,
                kp,
                force: 0.0,
            }
        } else {
            LawParams::ExplicitI {
                ki: 0.1,
                force: 0.0,
            }
        };
        check_critical(
            &paper(),
            &model,
            "control.explicit_i.ki",
            |ki| {
                let mut cfg = law(LawKind::ExplicitI);
                cfg.explicit_i.ki = ki;
                cfg.explicit_i.kp = kp;
                cfg.explicit_i.force = 0.0;
                cfg
            },
            0.02,
            8000,
        );
    }
}

fn impedance_cfg(m: f64, d: f64, c: f64) -> ControlConfig {
    let mut cfg = law(LawKind::Impedance);
    cfg.impedance.m = m;
    cfg.impedance.d = d;
    cfg.impedance.c = c;
    cfg.impedance.position = 0.0;
    cfg
}

#[test]
fn paper_impedance_example_critical_mass_without_dead_time() {
    // Eq. (19): d = 2 N·s/mm, c = 0, T_d neglected; continuous critical mass 51.3 kg.
    let cell = CellModel {
        t_d: 0.0,
        ..paper()
    };
    let model = LawParams::Impedance {
        m: 10.0,
        d: 2.0,
        c: 0.0,
        x_d: 0.0,
        velocity: 0.0,
    };
    let m = check_critical(
        &cell,
        &model,
        "control.impedance.m",
        |m| impedance_cfg(m, 2.0, 0.0),
        0.02,
        8000,
    );
    eprintln!("paper impedance example at 12 ms, one-cycle transport: m_crit = {m:.3} kg");
    assert!(
        m > 1.0 && m < 51.3,
        "sampling lowers the critical mass: {m}"
    );
}

#[test]
fn impedance_with_dead_time_critical_mass() {
    let model = LawParams::Impedance {
        m: 10.0,
        d: 5.0,
        c: 0.0,
        x_d: 0.0,
        velocity: 0.0,
    };
    check_critical(
        &paper(),
        &model,
        "control.impedance.m",
        |m| impedance_cfg(m, 5.0, 0.0),
        0.03,
        8000,
    );
    let model = LawParams::Impedance {
        m: 10.0,
        d: 5.0,
        c: 40.0,
        x_d: 0.0,
        velocity: 0.0,
    };
    // With a spring (c > 0) the virtual mass is limited too; d has no lower bound there.
    check_critical(
        &paper(),
        &model,
        "control.impedance.m",
        |m| impedance_cfg(m, 5.0, 40.0),
        0.03,
        8000,
    );
    let crit = critical::critical_params(&paper(), &model).unwrap();
    let d = crit
        .iter()
        .find(|c| c.name == "control.impedance.d")
        .unwrap();
    assert_eq!(d.value, None);
}

/// The model's closed-loop force response equals the simulated one sample by sample.
fn same_step_response(cfg: &ControlConfig, model: &LawParams) {
    let cell = paper();
    let steps = 2500;
    let sim = lockstep(cfg, &cell, 0.0, steps);
    let lin = force_step_response(&cell, model, steps).unwrap();
    for (k, (f, (t, g))) in sim.iter().zip(&lin).enumerate() {
        assert!((t - k as f64 * cell.cycle).abs() < 1e-12);
        assert!((f - g).abs() < 1e-9, "k = {k}: simulated {f}, model {g}");
    }
    assert!(sim[steps - 1] > 49.0 && sim[steps - 1] < 51.0);
}

#[test]
fn step_response_matches_simulation_damping_d5() {
    let cfg = law(LawKind::Damping); // d = 5 N·s/mm, Ẋ_d = 10 mm/s
    same_step_response(
        &cfg,
        &LawParams::Damping {
            d: 5.0,
            velocity: 10.0,
        },
    );
}

#[test]
fn step_response_matches_simulation_explicit_i() {
    let cfg = law(LawKind::ExplicitI); // K_i = 0.1, F_d = 50 N
    same_step_response(
        &cfg,
        &LawParams::ExplicitI {
            ki: 0.1,
            force: 50.0,
        },
    );
}

#[test]
fn shipped_damping_and_explicit_i_are_stable_on_the_paper_cell() {
    for cfg in [law(LawKind::Damping), law(LawKind::ExplicitI)] {
        let p = forcegate::analysis::report::analyze(&cfg, &paper()).unwrap();
        assert!(p.stable_discrete && p.stable_continuous, "{p:?}");
        assert_eq!(p.steady_state_force, Some(50.0));
        eprintln!("{}", forcegate::analysis::report::render_text(&p));
    }
    let p = preflight(
        &paper(),
        &LawParams::Damping {
            d: 5.0,
            velocity: 10.0,
        },
    )
    .unwrap();
    assert!(p.spectral_radius < 1.0);
}
