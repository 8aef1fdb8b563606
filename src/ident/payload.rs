//! Tool-load identification: the mass, the centre of gravity and the sensor's own
//! bias from the raw wrench the sensor reads while the robot holds the tool still in
//! a few orientations (no contact), by linear least squares.
//!
//! In the sensor frame S, with `u_S` the unit-mass weight (gravity, N/kg) rotated into
//! S by the robot's orientation (`RIst` A B C → R_BT) and the sensor's mounting
//! (`sensor_to_tool.abc` → R_TS), a still tool reads
//!
//! ```text
//! F = b_F + m·u_S
//! T = b_T + c × (m·u_S) = b_T − [u_S]× (m·c)
//! ```
//!
//! — linear in the ten unknowns `b_F` (3), `b_T` (3), `m` and `m·c` (3) (the model of
//! `ft::processing::WrenchProcessor::gravity_in_sensor`, which compensates with the
//! result). Each held orientation gives six rows. The mass and the bias separate only
//! when `u_S` changes between orientations, and all three components of `m·c` only
//! when it points along at least two independent directions: the fit refuses a set of
//! orientations that does not determine them (the smallest singular value of the
//! normalised design matrix against the largest), instead of returning a number.
//!
//! Sans-IO, pure: orientations and wrenches in, a [`Payload`] out.

use nalgebra::{DMatrix, DVector, Rotation3, Vector3};
use serde::Serialize;

use crate::ft::Wrench;
use crate::ft::frames::WrenchTransform;
use crate::kin::pose::rotation_from_abc;

/// The fewest distinct held orientations a fit takes (three independent tilts
/// determine all ten unknowns; fewer never do).
pub const MIN_ORIENTATIONS: usize = 3;

/// Below this ratio of the smallest to the largest singular value (of the design
/// matrix with its columns scaled to unit length) the orientations do not determine
/// the load: the tilts are too alike.
pub const MIN_CONDITION: f64 = 0.02;

/// One held orientation: the robot's `RIst` A B C (deg) and the mean raw sensor
/// wrench (sensor frame, N and N·m) while it was held.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Still {
    /// `RIst` A B C, deg.
    pub abc_deg: [f64; 3],
    /// Mean raw wrench, sensor frame.
    pub raw: Wrench,
}

/// The identified load.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Payload {
    /// kg.
    pub mass: f64,
    /// Centre of gravity in the sensor frame, mm (`sensor.processing.tool_load.cog`).
    pub cog_mm: [f64; 3],
    /// The sensor's bias without the load, sensor frame: force N, torque N·m
    /// (`sensor.processing.tare.bias`).
    pub bias: [f64; 6],
    /// RMS of the force residuals, N: how well one rigid load explains the readings.
    pub residual_force: f64,
    /// RMS of the torque residuals, N·m.
    pub residual_torque: f64,
    /// One standard deviation of the mass, kg (from the residuals).
    pub mass_sigma: f64,
    /// One standard deviation of each centre-of-gravity component, mm.
    pub cog_sigma_mm: [f64; 3],
    /// Held orientations used.
    pub orientations: usize,
    /// Smallest over largest singular value of the normalised design (≥ [`MIN_CONDITION`]).
    pub condition: f64,
}

/// Why no load could be identified.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PayloadError {
    /// Too few held orientations.
    #[error(
        "{got} held orientation(s); the tool load needs at least {MIN_ORIENTATIONS} distinct tilts (hold each still for a moment)"
    )]
    TooFew {
        /// Orientations given.
        got: usize,
    },
    /// The orientations do not determine the load.
    #[error(
        "the held orientations are too alike to separate mass, centre of gravity and bias (condition {condition:.4} < {MIN_CONDITION}): tilt the tool about two different axes by 30° or more"
    )]
    Degenerate {
        /// The condition found.
        condition: f64,
    },
    /// A value was not finite.
    #[error("held orientation {index}: a non-finite orientation or wrench")]
    NonFinite {
        /// Its index.
        index: usize,
    },
    /// The mass came out negative: the gravity direction or the mounting is wrong.
    #[error(
        "the fit gives a negative mass ({mass:.3} kg): check sensor.processing.gravity and sensor_to_tool.abc"
    )]
    NegativeMass {
        /// The fitted mass, kg.
        mass: f64,
    },
}

/// Fits the load to `stills`. `mounting` is `sensor.processing.sensor_to_tool`
/// (translation mm, A B C deg), `gravity` `sensor.processing.gravity` (m/s², base frame).
pub fn fit(
    stills: &[Still],
    mounting: ([f64; 3], [f64; 3]),
    gravity: [f64; 3],
) -> Result<Payload, PayloadError> {
    if stills.len() < MIN_ORIENTATIONS {
        return Err(PayloadError::TooFew { got: stills.len() });
    }
    let r_ts = *WrenchTransform::from_kuka(mounting.0, mounting.1).rotation();
    let g = Vector3::from(gravity);
    let rows = 6 * stills.len();
    let mut a = DMatrix::<f64>::zeros(rows, 10);
    let mut y = DVector::<f64>::zeros(rows);
    for (i, s) in stills.iter().enumerate() {
        let finite = s.abc_deg.iter().all(|v| v.is_finite()) && s.raw.is_finite();
        if !finite {
            return Err(PayloadError::NonFinite { index: i });
        }
        let u = unit_weight_in_sensor(s.abc_deg, &r_ts, &g);
        let r = 6 * i;
        for k in 0..3 {
            a[(r + k, k)] = 1.0; // b_F
            a[(r + k, 6)] = u[k]; // m
            a[(r + 3 + k, 3 + k)] = 1.0; // b_T
            y[r + k] = s.raw.force[k];
            y[r + 3 + k] = s.raw.torque[k];
        }
        // −[u]× (m·c): rows of the negated cross-product matrix.
        let neg_cross = [[0.0, u.z, -u.y], [-u.z, 0.0, u.x], [u.y, -u.x, 0.0]];
        for (k, row) in neg_cross.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                a[(r + 3 + k, 7 + j)] = *v;
            }
        }
    }
    // Scale the columns to unit length so the condition compares like with like.
    let scale: Vec<f64> = (0..10)
        .map(|j| a.column(j).norm().max(f64::MIN_POSITIVE))
        .collect();
    let mut an = a.clone();
    for (j, s) in scale.iter().enumerate() {
        an.column_mut(j).scale_mut(1.0 / s);
    }
    let svd = an.clone().svd(true, true);
    let sv = &svd.singular_values;
    let (max, min) = (sv.max(), sv.min());
    let condition = if max > 0.0 { min / max } else { 0.0 };
    if condition.is_nan() || condition < MIN_CONDITION {
        return Err(PayloadError::Degenerate { condition });
    }
    let xn = svd
        .solve(&y, f64::EPSILON * max)
        .map_err(|_| PayloadError::Degenerate { condition })?;
    let x: Vec<f64> = (0..10).map(|j| xn[j] / scale[j]).collect();
    let mass = x[6];
    if mass < 0.0 {
        return Err(PayloadError::NegativeMass { mass });
    }
    let residual = &y - &a * DVector::from_column_slice(&x);
    let rms = |off: usize| {
        let (mut sum, mut n) = (0.0, 0.0);
        for i in 0..stills.len() {
            for k in 0..3 {
                sum += residual[6 * i + off + k].powi(2);
                n += 1.0;
            }
        }
        (sum / n).sqrt()
    };
    // Parameter covariance σ²·(AᵀA)⁻¹ with σ² from the residuals (rows − unknowns
    // degrees of freedom; zero when the data are exact).
    let dof = (rows as f64 - 10.0).max(1.0);
    let sigma2 = residual.norm_squared() / dof;
    let cov_n = (an.transpose() * &an)
        .try_inverse()
        .unwrap_or_else(|| DMatrix::zeros(10, 10));
    let var = |j: usize| sigma2 * cov_n[(j, j)] / (scale[j] * scale[j]);
    let mc = Vector3::new(x[7], x[8], x[9]);
    let cog_m = if mass > 0.0 {
        mc / mass
    } else {
        Vector3::zeros()
    };
    // σ of c = (m·c)/m, first order: (σ_mc/m)² + (c·σ_m/m)².
    let mass_sigma = var(6).max(0.0).sqrt();
    let cog_sigma_mm = [0, 1, 2].map(|k| {
        if mass > 0.0 {
            let s = (var(7 + k).max(0.0) / (mass * mass) + (cog_m[k] * mass_sigma / mass).powi(2))
                .sqrt();
            s * 1000.0
        } else {
            0.0
        }
    });
    Ok(Payload {
        mass,
        cog_mm: [cog_m.x * 1000.0, cog_m.y * 1000.0, cog_m.z * 1000.0],
        bias: [x[0], x[1], x[2], x[3], x[4], x[5]],
        residual_force: rms(0),
        residual_torque: rms(3),
        mass_sigma,
        cog_sigma_mm,
        orientations: stills.len(),
        condition,
    })
}

/// Gravity per kg (N/kg) in the sensor frame when the tool has orientation `abc_deg`.
fn unit_weight_in_sensor(
    abc_deg: [f64; 3],
    r_ts: &Rotation3<f64>,
    g: &Vector3<f64>,
) -> Vector3<f64> {
    let [a, b, c] = abc_deg;
    let in_tool = rotation_from_abc(a, b, c).inverse_transform_vector(g);
    r_ts.inverse_transform_vector(&in_tool)
}

impl Payload {
    /// The config lines that make `serve` compensate this load (TOML).
    pub fn snippet(&self) -> String {
        let n = crate::units::number;
        let [cx, cy, cz] = self.cog_mm.map(|v| (v * 100.0).round() / 100.0);
        let b = self.bias.map(|v| (v * 10_000.0).round() / 10_000.0);
        format!(
            "# Merge into the config's [sensor.processing] tables (each key once).\n[sensor.processing]\n# The weight is compensated at RIst's A B C every cycle (the default \"fixed\"\n# uses fixed_abc: a tool that tilts would read its own weight as contact force).\norientation = \"robot\"\n\n[sensor.processing.tool_load]\nmass = {}\ncog = [{}, {}, {}]   # mm, sensor frame\n\n[sensor.processing.tare]\n# the sensor's own offset without the load (N, N·m); a start-up tare replaces it\nbias = [{}, {}, {}, {}, {}, {}]\n",
            n((self.mass * 10_000.0).round() / 10_000.0),
            n(cx),
            n(cy),
            n(cz),
            n(b[0]),
            n(b[1]),
            n(b[2]),
            n(b[3]),
            n(b[4]),
            n(b[5]),
        )
    }
}

/// How [`HoldDetector`] tells a held orientation from a moving robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HoldConfig {
    /// Cycles the robot must stay within the tolerances before the orientation
    /// counts as held (hold time / controller cycle).
    pub min_cycles: usize,
    /// Cycles at the start of a hold left out of the mean (the tool's ringing and
    /// the sensor's filter settle).
    pub settle_cycles: usize,
    /// Largest change of any of X Y Z from where the hold started, mm.
    pub position_tol: f64,
    /// Largest change of any of A B C from where the hold started, deg.
    pub angle_tol: f64,
    /// Two holds closer than this (largest A B C difference, deg) are one
    /// orientation: the second replaces neither, it is left out.
    pub distinct_deg: f64,
}

impl HoldConfig {
    /// Holds of at least `hold_s` seconds at a controller cycle of `cycle_s`
    /// seconds, a quarter of them settling; 0.05 mm / 0.02° tolerances (the
    /// resolution RIst reports with a few decimals).
    pub fn for_hold(hold_s: f64, cycle_s: f64) -> Self {
        let min_cycles = ((hold_s / cycle_s.max(1e-6)).ceil() as usize).max(4);
        Self {
            min_cycles,
            settle_cycles: min_cycles / 4,
            position_tol: 0.05,
            angle_tol: 0.02,
            distinct_deg: 5.0,
        }
    }
}

/// Finds the held orientations in a stream of cycles: `RIst` and the raw sensor
/// wrench (sensor frame) of each. A hold is a run of at least
/// [`HoldConfig::min_cycles`] cycles in which the pose stays within the tolerances
/// of the run's first pose; its [`Still`] is the pose's A B C and the mean raw
/// wrench after the settling cycles. Pure code; cycles without a wrench end
/// nothing and add nothing.
#[derive(Debug, Clone)]
pub struct HoldDetector {
    cfg: HoldConfig,
    anchor: Option<[f64; 6]>,
    cycles: usize,
    sum: [f64; 6],
    summed: usize,
    found: Vec<Still>,
}

impl HoldDetector {
    /// An empty detector.
    pub fn new(cfg: HoldConfig) -> Self {
        Self {
            cfg,
            anchor: None,
            cycles: 0,
            sum: [0.0; 6],
            summed: 0,
            found: Vec::new(),
        }
    }

    /// One cycle: the robot's `RIst` X Y Z A B C (mm, deg) and the raw wrench
    /// read with it (`None`: no usable reading this cycle).
    pub fn push(&mut self, pose: [f64; 6], raw: Option<Wrench>) {
        if !pose.iter().all(|v| v.is_finite()) {
            self.close();
            return;
        }
        let still = self.anchor.is_some_and(|a| {
            (0..3).all(|i| (pose[i] - a[i]).abs() <= self.cfg.position_tol)
                && (3..6).all(|i| angle_diff(pose[i], a[i]) <= self.cfg.angle_tol)
        });
        if !still {
            self.close();
            self.anchor = Some(pose);
        }
        self.cycles += 1;
        if let Some(w) = raw.filter(Wrench::is_finite)
            && self.cycles > self.cfg.settle_cycles
        {
            let v: [f64; 6] = w.into();
            for (s, x) in self.sum.iter_mut().zip(v) {
                *s += x;
            }
            self.summed += 1;
        }
    }

    /// Ends the current run (the stream ended): a long enough one is kept.
    pub fn close(&mut self) {
        if let Some(a) = self.anchor.take()
            && self.cycles >= self.cfg.min_cycles
            && self.summed > 0
        {
            let abc = [a[3], a[4], a[5]];
            let new = self.found.iter().all(|s| {
                (0..3)
                    .map(|i| angle_diff(s.abc_deg[i], abc[i]))
                    .fold(0.0, f64::max)
                    >= self.cfg.distinct_deg
            });
            if new {
                let n = self.summed as f64;
                let m = self.sum.map(|v| v / n);
                self.found.push(Still {
                    abc_deg: abc,
                    raw: Wrench::from(m),
                });
            }
        }
        self.cycles = 0;
        self.sum = [0.0; 6];
        self.summed = 0;
    }

    /// The held orientations found so far (the current run only once closed).
    pub fn stills(&self) -> &[Still] {
        &self.found
    }
}

/// |a − b| in degrees, wrapped to [0, 180] (A and C jump at ±180°).
fn angle_diff(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(360.0);
    d.min(360.0 - d)
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)] // component k of two arrays side by side
mod tests {
    use super::*;

    const G: [f64; 3] = [0.0, 0.0, -9.81];

    /// What the sensor reads from a load (mass kg, cog mm in S) plus a bias, written
    /// out from the physics (not from the fit's design matrix).
    fn reading(
        abc: [f64; 3],
        mount_abc: [f64; 3],
        mass: f64,
        cog_mm: [f64; 3],
        bias: [f64; 6],
    ) -> Wrench {
        let r_bt = rotation_from_abc(abc[0], abc[1], abc[2]);
        let r_ts = rotation_from_abc(mount_abc[0], mount_abc[1], mount_abc[2]);
        // Weight in base → tool → sensor.
        let w_b = Vector3::from(G) * mass;
        let w_s = r_ts.inverse() * (r_bt.inverse() * w_b);
        let c = Vector3::from(cog_mm) / 1000.0;
        let t_s = c.cross(&w_s);
        Wrench {
            force: w_s + Vector3::new(bias[0], bias[1], bias[2]),
            torque: t_s + Vector3::new(bias[3], bias[4], bias[5]),
        }
    }

    fn tilts() -> Vec<[f64; 3]> {
        vec![
            [0.0, 0.0, 180.0],
            [0.0, 30.0, 180.0],
            [0.0, -30.0, 180.0],
            [90.0, 30.0, 160.0],
            [0.0, 0.0, 145.0],
            [45.0, 20.0, -150.0],
        ]
    }

    #[test]
    fn recovers_mass_centre_of_gravity_and_bias_exactly() {
        let (mass, cog, bias) = (1.8, [4.0, -7.5, 62.0], [3.0, -1.5, 12.0, 0.2, -0.1, 0.05]);
        let mount = [30.0, 0.0, 0.0];
        let stills: Vec<Still> = tilts()
            .into_iter()
            .map(|abc| Still {
                abc_deg: abc,
                raw: reading(abc, mount, mass, cog, bias),
            })
            .collect();
        let p = fit(&stills, ([0.0, 0.0, 80.0], mount), G).unwrap();
        assert!((p.mass - mass).abs() < 1e-9, "{p:?}");
        for k in 0..3 {
            assert!((p.cog_mm[k] - cog[k]).abs() < 1e-6, "{p:?}");
        }
        for k in 0..6 {
            assert!((p.bias[k] - bias[k]).abs() < 1e-9, "{p:?}");
        }
        assert!(p.residual_force < 1e-9 && p.residual_torque < 1e-9);
        assert!(p.condition >= MIN_CONDITION);
    }

    #[test]
    fn noisy_readings_stay_within_two_percent_and_two_millimetres() {
        // Net F/T noise levels, deterministic pseudo-noise.
        let (mass, cog, bias) = (2.0, [5.0, -3.0, 60.0], [1.0, 2.0, -4.0, 0.1, 0.0, -0.02]);
        let mut x = 0x2545_f491_4f6c_dd1du64;
        let mut noise = |sigma: f64| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (((x >> 11) as f64 / (1u64 << 53) as f64) - 0.5) * 2.0 * sigma
        };
        let stills: Vec<Still> = tilts()
            .into_iter()
            .map(|abc| {
                let mut w = reading(abc, [0.0; 3], mass, cog, bias);
                for k in 0..3 {
                    w.force[k] += noise(0.05);
                    w.torque[k] += noise(0.002);
                }
                Still {
                    abc_deg: abc,
                    raw: w,
                }
            })
            .collect();
        let p = fit(&stills, ([0.0; 3], [0.0; 3]), G).unwrap();
        assert!((p.mass - mass).abs() / mass < 0.02, "{p:?}");
        for k in 0..3 {
            assert!((p.cog_mm[k] - cog[k]).abs() < 2.0, "{p:?}");
        }
        assert!(p.mass_sigma > 0.0 && p.mass_sigma < 0.02, "{p:?}");
    }

    #[test]
    fn alike_orientations_are_refused_not_guessed() {
        let stills: Vec<Still> = [[0.0, 0.0, 180.0], [0.0, 0.5, 180.0], [0.0, 0.0, 179.5]]
            .into_iter()
            .map(|abc| Still {
                abc_deg: abc,
                raw: reading(abc, [0.0; 3], 1.0, [0.0, 0.0, 50.0], [0.0; 6]),
            })
            .collect();
        assert!(matches!(
            fit(&stills, ([0.0; 3], [0.0; 3]), G),
            Err(PayloadError::Degenerate { .. })
        ));
        assert_eq!(
            fit(&stills[..2], ([0.0; 3], [0.0; 3]), G),
            Err(PayloadError::TooFew { got: 2 })
        );
    }

    #[test]
    fn the_snippet_parses_as_the_config_it_names() {
        let stills: Vec<Still> = tilts()
            .into_iter()
            .map(|abc| Still {
                abc_deg: abc,
                raw: reading(abc, [0.0; 3], 1.25, [1.0, 2.0, 40.0], [0.5; 6]),
            })
            .collect();
        let p = fit(&stills, ([0.0; 3], [0.0; 3]), G).unwrap();
        let doc: toml::Table = toml::from_str(&p.snippet()).unwrap();
        assert_eq!(
            doc["sensor"]["processing"]["orientation"].as_str(),
            Some("robot")
        );
        let load = &doc["sensor"]["processing"]["tool_load"];
        assert_eq!(load["mass"].as_float(), Some(1.25));
        let cfg: crate::ft::processing::ToolLoadConfig =
            load.clone().try_into().expect("a valid tool_load section");
        assert!((cfg.cog[2] - 40.0).abs() < 0.01);
    }

    #[test]
    fn holds_are_found_moves_and_short_pauses_are_not() {
        let cfg = HoldConfig {
            min_cycles: 20,
            settle_cycles: 5,
            position_tol: 0.05,
            angle_tol: 0.02,
            distinct_deg: 5.0,
        };
        let mut d = HoldDetector::new(cfg);
        let w = |f: f64| Wrench::from([f, 0.0, -f, 0.0, 0.0, 0.0]);
        let pose = |b: f64, c: f64| [500.0, 0.0, 800.0, 0.0, b, c];
        // Held at B = 0 for 30 cycles; the first 5 (settling) read something else.
        for k in 0..30 {
            d.push(pose(0.0, 180.0), Some(w(if k < 5 { 99.0 } else { 2.0 })));
        }
        // A ramp to B = 30 (moving: no hold), then a pause of 10 cycles (too short).
        for k in 1..=60 {
            d.push(pose(f64::from(k) * 0.5, 180.0), Some(w(7.0)));
        }
        for _ in 0..10 {
            d.push(pose(30.0, 180.0), Some(w(7.0)));
        }
        // C crosses ±180°: −179.99 is within 0.02° of 180.
        for k in 0..25 {
            let c = if k % 2 == 0 { 180.0 } else { -179.99 };
            d.push(pose(-20.0, c), Some(w(3.0)));
        }
        // Back near the first orientation (not distinct): left out.
        for _ in 0..25 {
            d.push(pose(1.0, 180.0), Some(w(4.0)));
        }
        d.close();
        let s = d.stills();
        assert_eq!(s.len(), 2, "{s:?}");
        assert_eq!(s[0].abc_deg, [0.0, 0.0, 180.0]);
        assert!((s[0].raw.force[0] - 2.0).abs() < 1e-12, "settling left out");
        assert_eq!(s[1].abc_deg, [0.0, -20.0, 180.0]);
        assert!((s[1].raw.force[2] + 3.0).abs() < 1e-12);
    }

    #[test]
    fn a_slow_drift_is_not_a_hold() {
        let mut d = HoldDetector::new(HoldConfig::for_hold(0.5, 0.012));
        for k in 0..400 {
            // 0.01° per cycle: within the tolerance cycle to cycle, never for long.
            let p = [500.0, 0.0, 800.0, 0.0, f64::from(k) * 0.01, 180.0];
            d.push(p, Some(Wrench::ZERO));
        }
        d.close();
        assert!(d.stills().is_empty(), "{:?}", d.stills());
    }
}
