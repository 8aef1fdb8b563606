//! The paper's cell (c_E = 82 N/mm, T_Rob = 0.5 s, T_d = 36 ms, 12 ms cycle):
//! critical parameters against hand derivations, and the discrete verdicts
//! against a lockstep simulation with `sim::plant` (exact ZOH + linear spring).

use forcegate::analysis::critical::{self, Side};
use forcegate::analysis::loops::KG_TO_N_S2_PER_MM;
use forcegate::analysis::polynomial::Polynomial;
use forcegate::analysis::{CellModel, LawParams, preflight};
use forcegate::sim::plant::{Plant, PlantParams};

const C_E: f64 = 82.0;
const H: f64 = 0.012;

fn cell() -> CellModel {
    CellModel::default()
}

fn no_delay() -> CellModel {
    CellModel { t_d: 0.0, ..cell() }
}

fn mass_damper(m: f64, d: f64) -> LawParams {
    LawParams::Impedance {
        m,
        d,
        c: 0.0,
        x_d: 0.0,
        velocity: 0.0,
    }
}

/// Critical mass of eq. (19) by hand: a₃s³ + a₂s² + a₁s + a₀ with
/// a₃ = T m, a₂ = T d + m, a₁ = d, a₀ = c_E is stable iff a₂a₁ > a₃a₀ ⇔
/// m < T d²/(T c_E − d) (m in N·s²/mm); ×1000 for kg.
#[test]
fn critical_mass_reproduces_routh_51_3_kg() {
    let (t, d) = (0.5, 2.0);
    let by_hand_kg = t * d * d / (t * C_E - d) / KG_TO_N_S2_PER_MM;
    assert!((by_hand_kg - 51.282).abs() < 1e-3);
    let crit = critical::critical_params(&no_delay(), &mass_damper(10.0, d)).unwrap();
    let m = crit
        .iter()
        .find(|c| c.name == "control.impedance.m")
        .unwrap();
    assert_eq!(m.direction, Side::StableBelow);
    assert!(
        (m.continuous.unwrap() - 51.3).abs() < 0.1,
        "{:?}",
        m.continuous
    );
    // The wrong conversion (m in kg used as N·s²/mm) would put it at 0.0513 "kg".
    assert!(m.continuous.unwrap() > 1.0);
}

/// Root locus of eq. (19) in m: the largest real part of the poles crosses
/// zero at the Routh value, where the crossing pair sits at ω² = a₁/a₃.
#[test]
fn root_locus_crossing_agrees_with_routh() {
    let (t, d) = (0.5, 2.0);
    let max_re = |m_kg: f64| {
        let m = m_kg * KG_TO_N_S2_PER_MM;
        let p = Polynomial::from_descending(&[t * m, t * d + m, d, C_E]);
        p.roots()
            .unwrap()
            .iter()
            .map(|r| r.re)
            .fold(f64::NEG_INFINITY, f64::max)
    };
    let (mut lo, mut hi) = (1.0, 1000.0);
    assert!(max_re(lo) < 0.0 && max_re(hi) > 0.0);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if max_re(mid) < 0.0 {
            lo = mid
        } else {
            hi = mid
        }
    }
    assert!((lo - 51.282).abs() < 0.01, "{lo}");
    let m = lo * KG_TO_N_S2_PER_MM;
    let w = (d / (t * m)).sqrt();
    let p = Polynomial::from_descending(&[t * m, t * d + m, d, C_E]);
    assert!(
        p.roots()
            .unwrap()
            .iter()
            .any(|r| (r.im.abs() - w).abs() < 1e-3 && r.re.abs() < 1e-3)
    );
}

/// Damping control continuous critical d with dead time, by hand: the phase
/// crossover solves atan(T ω) + ω T_d = π/2, there |L| = c_E/(d ω √(1+T²ω²)) = 1.
fn damping_critical_by_hand() -> f64 {
    let (t, td) = (0.5f64, 0.036f64);
    let (mut lo, mut hi) = (0.1f64, 40.0f64);
    for _ in 0..100 {
        let w = 0.5 * (lo + hi);
        if (t * w).atan() + w * td < std::f64::consts::FRAC_PI_2 {
            lo = w
        } else {
            hi = w
        }
    }
    C_E / (lo * (1.0 + t * t * lo * lo).sqrt())
}

/// Runs the homogeneous loop (all references zero, linear spring F = c_E X)
/// from X = 0.1 mm for `steps` cycles with the real plant model and returns
/// the ratio of the late to the early oscillation amplitude of ΔX.
fn growth(mut law: impl FnMut(f64) -> f64, steps: usize) -> f64 {
    let p = PlantParams {
        time_constant: 0.5,
        dead_time: 0.036,
        cycle: H,
        quantum: 0.0,
    };
    let mut plant = Plant::new(p, 0.1).unwrap();
    let mut x = plant.output();
    let mut dx = Vec::with_capacity(steps);
    for _ in 0..steps {
        let u = law(x);
        let nx = plant.step(u);
        dx.push((nx - x).abs());
        x = nx;
    }
    let early = dx[steps / 8..steps / 4]
        .iter()
        .fold(0.0f64, |a, &b| a.max(b));
    let late = dx[steps - steps / 8..]
        .iter()
        .fold(0.0f64, |a, &b| a.max(b));
    late / early
}

fn damping_sim(d: f64) -> f64 {
    let mut u = 0.1;
    growth(
        move |x| {
            u += H * (0.0 - C_E * x / d);
            u
        },
        4000,
    )
}

#[test]
fn damping_discrete_verdicts_and_critical_value() {
    let d5 = LawParams::Damping {
        d: 5.0,
        velocity: 10.0,
    };
    assert!(critical::discrete_stable(&cell(), &d5).unwrap());
    assert!(
        !critical::discrete_stable(
            &cell(),
            &LawParams::Damping {
                d: 0.5,
                velocity: 10.0
            }
        )
        .unwrap()
    );
    let crit = critical::critical_params(&cell(), &d5).unwrap();
    let d = &crit[0];
    assert_eq!(
        (d.name, d.direction),
        ("control.damping.d", Side::StableAbove)
    );
    let dc = d.value.unwrap();
    // bracketed: stable just above, unstable just below
    assert!(
        critical::discrete_stable(
            &cell(),
            &LawParams::Damping {
                d: dc * 1.001,
                velocity: 0.0
            }
        )
        .unwrap()
    );
    assert!(
        !critical::discrete_stable(
            &cell(),
            &LawParams::Damping {
                d: dc * 0.999,
                velocity: 0.0
            }
        )
        .unwrap()
    );
    // continuous (Nyquist) against the hand solution, and close to the discrete one
    let by_hand = damping_critical_by_hand();
    assert!(
        (d.continuous.unwrap() - by_hand).abs() < 1e-4 * by_hand,
        "{:?} vs {by_hand}",
        d.continuous
    );
    assert!((dc - by_hand).abs() < 0.02 * by_hand);
    // the lockstep simulation agrees: decays above, grows below
    assert!(damping_sim(dc * 1.03) < 1.0);
    assert!(damping_sim(dc * 0.97) > 1.0);
    assert!(damping_sim(5.0) < 1e-3);
}

#[test]
fn explicit_i_critical_gain_is_inverse_damping() {
    // L = c_E K_i e^{-sT_d}/(s(1+Ts)) ≡ damping with d = 1/K_i.
    let law = LawParams::ExplicitI {
        ki: 0.1,
        force: 50.0,
    };
    let crit = critical::critical_params(&cell(), &law).unwrap();
    let k = &crit[0];
    assert_eq!(k.direction, Side::StableBelow);
    assert!((k.continuous.unwrap() - 1.0 / damping_critical_by_hand()).abs() < 1e-6);
    let kc = k.value.unwrap();
    let sim = |ki: f64| {
        let mut u = 0.1;
        growth(
            move |x| {
                u += H * ki * (0.0 - C_E * x);
                u
            },
            4000,
        )
    };
    assert!(sim(kc * 0.97) < 1.0);
    assert!(sim(kc * 1.03) > 1.0);
}

#[test]
fn explicit_p_critical_gain_matches_simulation() {
    let law = LawParams::ExplicitP {
        kp: 0.005,
        force: 50.0,
    };
    let crit = critical::critical_params(&cell(), &law).unwrap();
    let kc = crit[0].value.unwrap();
    let sim = |kp: f64| growth(move |x| x + kp * (0.0 - C_E * x), 4000);
    assert!(sim(kc * 0.97) < 1.0);
    assert!(sim(kc * 1.03) > 1.0);
    // Without dead time the continuous loop is c_E K_p/(T s): stable for every K_p.
    let nd = critical::critical_params(&no_delay(), &law).unwrap();
    assert_eq!(nd[0].continuous, None);
}

#[test]
fn stiffness_with_gain_0_64_is_stable_with_dead_time() {
    // c = 128 N/mm (c_C = 50 N/mm, eq. 13), loop gain c_E/c = 0.64 < 1:
    // no gain crossover; phase crossover where atan(Tω) + ωT_d = π.
    let law = LawParams::Stiffness {
        c: 128.0,
        tf1: None,
        tf2: None,
        tf3: None,
        x_d: 1.0,
    };
    let p = preflight(&cell(), &law).unwrap();
    assert!(p.stable_continuous && p.stable_discrete);
    assert_eq!(p.phase_margin_deg, None);
    let (mut lo, mut hi) = (1.0f64, 100.0f64);
    for _ in 0..100 {
        let w = 0.5 * (lo + hi);
        if (0.5 * w).atan() + w * 0.036 < std::f64::consts::PI {
            lo = w
        } else {
            hi = w
        }
    }
    let mag = (C_E / 128.0) / (1.0 + 0.25 * lo * lo).sqrt();
    assert!((p.gain_margin_db.unwrap() + 20.0 * mag.log10()).abs() < 1e-6);
    let c = &p.critical[0];
    // critical c = c_E·|1 + jTω_pc|⁻¹·… i.e. c_E/c_crit = √(1+T²ω²)
    assert!((c.continuous.unwrap() - C_E / (1.0 + 0.25 * lo * lo).sqrt()).abs() < 1e-4);
    let cc = c.value.unwrap();
    let sim = |c: f64| growth(move |x| -C_E * x / c, 4000);
    assert!(sim(cc * 1.03) < 1.0);
    assert!(sim(cc * 0.97) > 1.0);
}

#[test]
fn mass_damper_discrete_critical_mass_matches_simulation() {
    // d = 5 N·s/mm keeps the damping part stable with the dead time.
    let law = mass_damper(10.0, 5.0);
    let crit = critical::critical_params(&cell(), &law).unwrap();
    let mc = crit
        .iter()
        .find(|c| c.name == "control.impedance.m")
        .unwrap()
        .value
        .unwrap();
    let sim = |m_kg: f64| {
        let (m, d) = (m_kg * KG_TO_N_S2_PER_MM, 5.0);
        let (mut x1, mut x2) = (-0.1, -0.1); // x_imp = −u at rest
        growth(
            move |x| {
                // backward Euler of m ẍ + d ẋ = F
                let f = C_E * x;
                let xi = (f + m * (2.0 * x1 - x2) / (H * H) + d * x1 / H) / (m / (H * H) + d / H);
                x2 = x1;
                x1 = xi;
                -xi
            },
            6000,
        )
    };
    assert!(sim(mc * 0.97) < 1.0);
    assert!(sim(mc * 1.03) > 1.0);
}

#[test]
fn paper_mass_damper_with_dead_time_is_unstable_for_every_mass() {
    // The paper neglects T_d for eq. (19); with 36 ms, d = 2 N·s/mm is below
    // the damping limit (≈ 2.92 N·s/mm) even at m = 0.
    let law = mass_damper(10.0, 2.0);
    let p = preflight(&cell(), &law).unwrap();
    assert!(!p.stable_discrete && !p.stable_continuous);
    let m = p
        .critical
        .iter()
        .find(|c| c.name == "control.impedance.m")
        .unwrap();
    assert_eq!(m.value, None);
    assert!(!p.warnings.is_empty());
}

#[test]
fn preflight_serialises() {
    let p = preflight(
        &cell(),
        &LawParams::Damping {
            d: 5.0,
            velocity: 10.0,
        },
    )
    .unwrap();
    let v = serde_json::to_value(&p).unwrap();
    assert_eq!(v["law"], "damping");
    assert_eq!(v["critical"][0]["direction"], "stable above");
    assert_eq!(v["steady_state_force"], 50.0);
    assert!(v["poles"][0]["magnitude"].as_f64().unwrap() < 1.0);
    let plots =
        forcegate::analysis::preflight::plot_data(&cell(), &mass_damper(10.0, 2.0)).unwrap();
    assert!(plots.nichols.len() > 100);
    // Discrete controller for a law can be had on its own for the control module's tests.
    assert!(
        forcegate::analysis::law_model::discrete_controller(&cell(), &mass_damper(10.0, 2.0))
            .is_ok()
    );
}
