//! Plot data for `forcegate analyze --plot DIR`: Nyquist and Nichols of the open loop
//! (continuous, as in the paper's Fig. 16, and discrete at the cycle, which the simulation
//! follows) and the discrete closed-loop force step response, as CSV plus simple SVG.
//!
//! The SVGs are drawn by `report::plot` (plotters' SVG backend). Report output, never on
//! the cycle path; `analysis` itself writes no files.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use nalgebra::Complex;

use super::plot::{self, COLORS, Figure, LegendAt, Line, Panel, RGBColor, Stroke};
use crate::analysis::AnalysisError;
use crate::analysis::cell::CellModel;
use crate::analysis::discrete::DiscretePlant;
use crate::analysis::law_model::{self, DiscreteLaw};
use crate::analysis::loops::{self, LawParams};
use crate::analysis::transfer::FrequencyResponse;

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
pub(crate) fn discrete_open_loop(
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
pub(crate) fn frequency_response(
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

struct Series {
    name: String,
    color: RGBColor,
    stroke: Stroke,
    points: Vec<(f64, f64)>,
}

impl Series {
    fn new(
        name: impl Into<String>,
        color: RGBColor,
        stroke: Stroke,
        points: Vec<(f64, f64)>,
    ) -> Self {
        Self {
            name: name.into(),
            color,
            stroke,
            points,
        }
    }
}

/// Where a sampled curve crosses `level` in its `k`-th coordinate first (linear
/// interpolation between samples), going in sweep order: the point on the curve.
fn first_crossing(points: &[(f64, f64)], k: usize, level: f64) -> Option<(f64, f64)> {
    let at = |p: &(f64, f64)| if k == 0 { p.0 } else { p.1 };
    points.windows(2).find_map(|w| {
        let (a, b) = (w[0], w[1]);
        let (va, vb) = (at(&a) - level, at(&b) - level);
        if !(va.is_finite() && vb.is_finite())
            || va == vb
            || va.signum() == vb.signum() && va != 0.0
        {
            return None;
        }
        let s = va / (va - vb);
        Some((a.0 + s * (b.0 - a.0), a.1 + s * (b.1 - a.1)))
    })
}

/// A margin and where it is read: `(margin, phase in °)` for the phase margin,
/// `(margin in dB, gain in dB)` for the gain margin.
type Margin = (f64, f64);

/// Stability margins read off a Nichols curve (unwrapped phase in degrees, gain in
/// dB) as drawn: the phase margin at the first 0 dB crossing (phase + 180°, the
/// crossing's phase) and the gain margin at the first −180° crossing (−gain, the
/// crossing's gain). The phase crossing is the odd multiple of 180° nearest below 0.
fn margins_on(nichols: &[(f64, f64)]) -> (Option<Margin>, Option<Margin>) {
    let pm = first_crossing(nichols, 1, 0.0).map(|(phase, _)| (phase + 180.0, phase));
    let gm = first_crossing(nichols, 0, -180.0).map(|(_, gain)| (-gain, gain));
    (pm, gm)
}

struct Chart<'a> {
    title: &'a str,
    x_label: &'a str,
    y_label: &'a str,
    x_range: Option<(f64, f64)>,
    y_range: Option<(f64, f64)>,
    marker: Option<(f64, f64, &'a str)>,
    series: Vec<Series>,
    legend: LegendAt,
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
                label: s.name.clone(),
                x,
                y,
                color: s.color,
                stroke: s.stroke,
            })
            .collect(),
        y_range: chart.y_range,
        points: chart
            .marker
            .iter()
            .map(|(x, y, label)| (*x, *y, (*label).to_string()))
            .collect(),
        legend: chart.legend,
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
    // The continuous loop wide and pale under the discrete one: where they coincide
    // both stay visible (the discrete line runs inside the wide band).
    let both = |c: Vec<(f64, f64)>, d: Vec<(f64, f64)>| {
        let mut v = Vec::new();
        if !c.is_empty() {
            v.push(Series::new(
                "continuous (paper, Fig. 16): wide, pale",
                COLORS[0],
                Stroke::Wide,
                c,
            ));
        }
        v.push(Series::new(
            "discrete (what the simulation runs)",
            COLORS[1],
            Stroke::Solid,
            d,
        ));
        v
    };
    let margin_color = RGBColor(60, 60, 60);
    let (pm, gm) = margins_on(&nd);
    // The numbers `analyze` prints where it computes discrete margins for this law (the
    // same crossings, found by bisection); else the ones read off the drawn curve.
    let printed = crate::analysis::adaptive::discrete_margins(cell, law);
    let how = if printed.is_some() {
        "discrete"
    } else {
        "discrete, read off the curve"
    };
    let pm = pm.map(|(m, at)| (printed.and_then(|p| p.phase_margin_deg).unwrap_or(m), at));
    let gm = gm.map(|(m, at)| (printed.and_then(|p| p.gain_margin_db).unwrap_or(m), at));
    // Nyquist: the unit circle, and the margins of the discrete loop where they are read.
    let disc_xy: Vec<(f64, f64)> = disc.iter().map(|c| (c.re, c.im)).collect();
    let mut nyq_series = both(cont.iter().map(|c| (c.re, c.im)).collect(), disc_xy.clone());
    nyq_series.push(Series::new(
        "|L| = 1",
        margin_color,
        Stroke::Dashed,
        (0..=180)
            .map(|k| {
                let a = f64::from(k) * std::f64::consts::TAU / 180.0;
                (a.cos(), a.sin())
            })
            .collect(),
    ));
    if let Some((margin, phase)) = pm {
        let r = phase.to_radians();
        nyq_series.push(Series::new(
            format!("phase margin {margin:.1}° ({how})"),
            COLORS[2],
            Stroke::Thin,
            vec![(0.0, 0.0), (r.cos(), r.sin())],
        ));
    }
    if let Some((margin, _)) = gm
        && let Some(cross) = first_crossing(&disc_xy, 1, 0.0).filter(|p| p.0 < 0.0)
    {
        nyq_series.push(Series::new(
            format!(
                "gain margin {margin:.1} dB ({how}): L crosses the real axis at {:.3}",
                cross.0
            ),
            COLORS[4],
            Stroke::Solid,
            vec![cross, (-1.0, 0.0)],
        ));
    }
    let nyq = Chart {
        title: &title,
        x_label: "Re L (dimensionless)",
        y_label: "Im L",
        x_range: Some((-3.0, 1.0)),
        y_range: Some((-3.0, 1.0)),
        marker: Some((-1.0, 0.0, "critical point −1")),
        size: (760, 720),
        series: nyq_series,
        legend: LegendAt::LowerRight,
    };
    write(dir, "nyquist.svg", &svg(&nyq)?, &mut out)?;
    // Nichols: the phase axis fitted to the curves within the gain range drawn
    // (and the critical point), the margins drawn where they are read.
    let gain_range = (-40.0, 40.0);
    let in_range = |p: &&(f64, f64)| (gain_range.0..=gain_range.1).contains(&p.1);
    let phases = nc
        .iter()
        .filter(in_range)
        .chain(nd.iter().filter(in_range))
        .map(|p| p.0);
    let (lo, hi) = phases.fold((-180.0f64, -180.0f64), |(lo, hi), p| {
        if p.is_finite() {
            (lo.min(p), hi.max(p))
        } else {
            (lo, hi)
        }
    });
    let phase_range = (
        (lo / 30.0).floor() * 30.0 - 30.0,
        (hi / 30.0).ceil() * 30.0 + 30.0,
    );
    let mut nic_series = both(nc, nd);
    // A margin the curve does not have is said in the legend (a one-point, invisible line).
    let absent = |label: &str| {
        Series::new(
            label,
            RGBColor(120, 120, 120),
            Stroke::Thin,
            vec![(-180.0, 0.0)],
        )
    };
    if pm.is_none() {
        nic_series.push(absent(
            "phase margin: none to read (|L| never crosses 0 dB)",
        ));
    }
    if gm.is_none() {
        nic_series.push(absent(
            "gain margin: none to read (the phase never crosses −180°)",
        ));
    }
    if let Some((margin, phase)) = pm {
        nic_series.push(Series::new(
            format!("phase margin {margin:.1}° ({how})"),
            COLORS[2],
            Stroke::Solid,
            vec![(-180.0, 0.0), (phase, 0.0)],
        ));
    }
    if let Some((margin, gain)) = gm {
        nic_series.push(Series::new(
            format!("gain margin {margin:.1} dB ({how})"),
            COLORS[4],
            Stroke::Solid,
            vec![(-180.0, gain), (-180.0, 0.0)],
        ));
    }
    let nic = Chart {
        title: &title,
        x_label: "phase of L / deg",
        y_label: "gain of L / dB",
        x_range: Some(phase_range),
        y_range: Some(gain_range),
        marker: Some((-180.0, 0.0, "critical point (−180°, 0 dB)")),
        size: (900, 600),
        series: nic_series,
        // Low phase at high gain: where a loop's Nichols curve does not go.
        legend: LegendAt::UpperLeft,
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
        series: vec![Series::new("F(t)", COLORS[2], Stroke::Solid, step)],
        legend: LegendAt::LowerRight,
    };
    write(dir, "step.svg", &svg(&st)?, &mut out)?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn margins_are_read_where_the_curve_crosses() {
        // Gain falls through 0 dB at −135° and the phase through −180° at −20 dB.
        let curve = [
            (-90.0, 20.0),
            (-135.0, 0.0),
            (-180.0, -20.0),
            (-225.0, -40.0),
        ];
        let (pm, gm) = margins_on(&curve);
        let (pm, gm) = (pm.unwrap(), gm.unwrap());
        assert!(
            (pm.0 - 45.0).abs() < 1e-9 && (pm.1 + 135.0).abs() < 1e-9,
            "{pm:?}"
        );
        assert!(
            (gm.0 - 20.0).abs() < 1e-9 && (gm.1 + 20.0).abs() < 1e-9,
            "{gm:?}"
        );
        // Never above 0 dB: no phase margin to draw.
        let low = [(-90.0, -5.0), (-200.0, -30.0)];
        assert_eq!(margins_on(&low).0, None);
    }
}
