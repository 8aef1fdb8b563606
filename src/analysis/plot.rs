//! Plot data for `forcegate analyze --plot DIR`: Nyquist and Nichols of the open loop
//! (continuous, as in the paper's Fig. 16, and discrete at the cycle, which the simulation
//! follows) and the discrete closed-loop force step response, as CSV plus simple SVG.
//!
//! The SVGs are drawn by `report::plot` (plotters' SVG backend). This is the only place in
//! `analysis` that writes files: it is report output, never on the cycle path.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use nalgebra::Complex;

use super::AnalysisError;
use super::cell::CellModel;
use super::discrete::DiscretePlant;
use super::law_model::{self, DiscreteLaw};
use super::loops::{self, LawParams};
use super::transfer::FrequencyResponse;
use crate::report::plot::{self, COLORS, Figure, Line, Panel, RGBColor, Stroke};

/// Frequencies of the plots: 0.01 rad/s up to the cycle's Nyquist frequency `π/h`.
pub fn frequency_grid(cell: &CellModel, points: usize) -> Vec<f64> {
    let lo: f64 = 1e-2;
    let hi = std::f64::consts::PI / cell.cycle;
    let n = points.max(2);
    (0..n)
        .map(|i| lo * (hi / lo).powf(i as f64 / (n - 1) as f64))
        .collect()
}

/// Discrete open loop `L(e^{jωh}) = c_E·Q·P/(1 − S·P)`: `1 + L = 0` are the closed-loop poles,
/// and for explicit P it is the sampled counterpart of `c_E K_p G/(1 − G)`.
pub fn discrete_open_loop(
    cell: &CellModel,
    law: &DiscreteLaw,
    plant: &DiscretePlant,
    omega: f64,
) -> Complex<f64> {
    let z = Complex::new(0.0, omega * cell.cycle).exp();
    let p = plant.num.eval_complex(z) / plant.den.eval_complex(z);
    let q = law.force_path.num.eval_complex(z) / law.force_path.den.eval_complex(z);
    q * p * cell.c_e / (Complex::new(1.0, 0.0) - p * law.position_feedback)
}

/// One frequency of the plots: `(ω, L_continuous, L_discrete)`; the continuous loop is
/// `None` where the model has none (explicit P with `T_Rob = 0`).
pub type FrequencyPoint = (f64, Option<Complex<f64>>, Complex<f64>);

/// Open-loop frequency responses on [`frequency_grid`].
pub fn frequency_response(
    cell: &CellModel,
    law: &LawParams,
    points: usize,
) -> Result<Vec<FrequencyPoint>, AnalysisError> {
    let dl = law_model::discrete_law(cell, law)?;
    let plant = DiscretePlant::new(cell.t_rob, cell.t_d, cell.cycle)?;
    let cont = match loops::open_loop(cell, law) {
        Ok(l) => Some(l),
        Err(AnalysisError::Unsupported { .. }) => None,
        Err(e) => return Err(e),
    };
    Ok(frequency_grid(cell, points)
        .into_iter()
        .map(|w| {
            (
                w,
                cont.as_ref().map(|l| l.response(w)),
                discrete_open_loop(cell, &dl, &plant, w),
            )
        })
        .collect())
}

/// Phase (unwrapped, degrees) and gain (dB) along a frequency sweep.
fn nichols(points: &[Complex<f64>]) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(points.len());
    let mut phase = points.first().map_or(0.0, |c| c.arg());
    let mut prev = points.first().copied().unwrap_or(Complex::new(1.0, 0.0));
    for &c in points {
        phase += (c / prev).arg();
        prev = c;
        out.push((phase.to_degrees(), 20.0 * c.norm().log10()));
    }
    out
}

fn cell_text(v: Option<f64>) -> String {
    v.map_or_else(String::new, |x| format!("{x:.9e}"))
}

/// Simulated length of the step response.
const STEP_SECONDS: f64 = 20.0;
/// Points of the frequency sweeps.
const SWEEP_POINTS: usize = 600;

struct Series<'a> {
    name: &'a str,
    color: RGBColor,
    points: Vec<(f64, f64)>,
}

struct Chart<'a> {
    title: &'a str,
    x_label: &'a str,
    y_label: &'a str,
    x_range: Option<(f64, f64)>,
    y_range: Option<(f64, f64)>,
    marker: Option<(f64, f64, &'a str)>,
    series: Vec<Series<'a>>,
    size: (u32, u32),
}

fn svg(chart: &Chart) -> Result<String, AnalysisError> {
    let columns: Vec<(Vec<f64>, Vec<f64>)> = chart
        .series
        .iter()
        .map(|s| s.points.iter().copied().unzip())
        .collect();
    let panel = Panel {
        title: String::new(),
        y_label: chart.y_label.to_string(),
        lines: chart
            .series
            .iter()
            .zip(&columns)
            .map(|(s, (x, y))| Line {
                label: s.name.to_string(),
                x,
                y,
                color: s.color,
                stroke: Stroke::Solid,
            })
            .collect(),
        y_range: chart.y_range,
        points: chart
            .marker
            .iter()
            .map(|(x, y, label)| (*x, *y, (*label).to_string()))
            .collect(),
    };
    let fig = Figure {
        title: chart.title.to_string(),
        x_label: chart.x_label.to_string(),
        x_range: chart.x_range,
        panels: vec![panel],
        markers: Vec::new(),
        size: Some(chart.size),
    };
    plot::svg(&fig).map_err(|e| AnalysisError::Write {
        path: chart.title.to_string(),
        why: e.to_string(),
    })
}

fn write(dir: &Path, name: &str, text: &str, out: &mut Vec<PathBuf>) -> Result<(), AnalysisError> {
    let path = dir.join(name);
    std::fs::write(&path, text).map_err(|e| AnalysisError::Write {
        path: path.display().to_string(),
        why: e.to_string(),
    })?;
    out.push(path);
    Ok(())
}

/// Writes `nyquist.csv`, `nichols.csv`, `step.csv` and an SVG of each into `dir` (created if
/// missing); returns the paths written.
pub fn write_plots(
    dir: &Path,
    cell: &CellModel,
    law: &LawParams,
) -> Result<Vec<PathBuf>, AnalysisError> {
    let freq = frequency_response(cell, law, SWEEP_POINTS)?;
    let steps = (STEP_SECONDS / cell.cycle).ceil().clamp(1.0, 1e6) as usize;
    let step = law_model::force_step_response(cell, law, steps)?;
    std::fs::create_dir_all(dir).map_err(|e| AnalysisError::Write {
        path: dir.display().to_string(),
        why: e.to_string(),
    })?;
    let mut out = Vec::new();

    let mut csv = String::from("omega_rad_s,re_continuous,im_continuous,re_discrete,im_discrete\n");
    for (w, c, d) in &freq {
        let _ = writeln!(
            csv,
            "{w:.9e},{},{},{:.9e},{:.9e}",
            cell_text(c.map(|c| c.re)),
            cell_text(c.map(|c| c.im)),
            d.re,
            d.im
        );
    }
    write(dir, "nyquist.csv", &csv, &mut out)?;

    let cont: Vec<Complex<f64>> = freq.iter().filter_map(|p| p.1).collect();
    let disc: Vec<Complex<f64>> = freq.iter().map(|p| p.2).collect();
    let nc = nichols(&cont);
    let nd = nichols(&disc);
    let mut csv = String::from(
        "omega_rad_s,phase_continuous_deg,gain_continuous_db,phase_discrete_deg,gain_discrete_db\n",
    );
    let mut ci = nc.iter();
    for ((w, c, _), d) in freq.iter().zip(&nd) {
        let cp = if c.is_some() { ci.next() } else { None };
        let _ = writeln!(
            csv,
            "{w:.9e},{},{},{:.9e},{:.9e}",
            cell_text(cp.map(|p| p.0)),
            cell_text(cp.map(|p| p.1)),
            d.0,
            d.1
        );
    }
    write(dir, "nichols.csv", &csv, &mut out)?;

    let mut csv = String::from("t_s,force_n\n");
    for (t, f) in &step {
        let _ = writeln!(csv, "{t:.6},{f:.9e}");
    }
    write(dir, "step.csv", &csv, &mut out)?;

    let title = format!(
        "{} on c_E = {} N/mm, T_Rob = {} s, T_d = {} ms, cycle {} ms",
        law.name(),
        crate::units::number(cell.c_e),
        crate::units::number(cell.t_rob),
        crate::units::number(cell.t_d * 1e3),
        crate::units::number(cell.cycle * 1e3)
    );
    let both = |c: Vec<(f64, f64)>, d: Vec<(f64, f64)>| {
        let mut v = Vec::new();
        if !c.is_empty() {
            v.push(Series {
                name: "continuous",
                color: COLORS[0],
                points: c,
            });
        }
        v.push(Series {
            name: "discrete (what the simulation runs)",
            color: COLORS[1],
            points: d,
        });
        v
    };
    let nyq = Chart {
        title: &title,
        x_label: "Re L (dimensionless)",
        y_label: "Im L",
        x_range: Some((-3.0, 1.0)),
        y_range: Some((-3.0, 1.0)),
        marker: Some((-1.0, 0.0, "critical point −1")),
        size: (760, 720),
        series: both(
            cont.iter().map(|c| (c.re, c.im)).collect(),
            disc.iter().map(|c| (c.re, c.im)).collect(),
        ),
    };
    write(dir, "nyquist.svg", &svg(&nyq)?, &mut out)?;
    let nic = Chart {
        title: &title,
        x_label: "phase of L / deg",
        y_label: "gain of L / dB",
        x_range: None,
        y_range: Some((-40.0, 40.0)),
        marker: Some((-180.0, 0.0, "critical point (−180°, 0 dB)")),
        size: (900, 600),
        series: both(nc, nd),
    };
    write(dir, "nichols.svg", &svg(&nic)?, &mut out)?;
    let st = Chart {
        title: &title,
        x_label: "t / s",
        y_label: "F / N (discrete closed loop)",
        x_range: None,
        y_range: None,
        marker: None,
        size: (900, 420),
        series: vec![Series {
            name: "F(t)",
            color: COLORS[2],
            points: step,
        }],
    };
    write(dir, "step.svg", &svg(&st)?, &mut out)?;
    Ok(out)
}
