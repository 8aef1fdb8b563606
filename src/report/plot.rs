//! Figures as SVG, drawn with `plotters` (its SVG backend: no fonts, no
//! system libraries; the viewer renders the text).
//!
//! A [`Figure`] is one or more panels stacked over a shared x range, each
//! with its unit on the axis, ticks on 1-2-5 steps over a range rounded out
//! to whole ticks, reference lines (setpoints, target forces) dashed, and
//! event markers (contact, safety stops) as vertical lines through every
//! panel. Long traces are thinned per pixel column to their minimum and
//! maximum, so peaks survive and files stay small.

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

pub use plotters::style::RGBColor;
use thiserror::Error;

/// Why a figure could not be written.
#[derive(Debug, Error)]
pub enum PlotError {
    /// plotters refused to draw.
    #[error("drawing the figure {what}")]
    Draw {
        /// The figure's title.
        what: String,
        /// plotters' error.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// The file could not be written.
    #[error("cannot write {path}")]
    Write {
        /// The file.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
}

/// How a line is drawn (its legend sample is drawn the same way).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stroke {
    /// A data trace.
    Solid,
    /// A reference (setpoint, target).
    Dashed,
    /// A data trace drawn wide and pale, under a [`Stroke::Solid`] one it may coincide
    /// with (e.g. the continuous loop under the discrete one): both stay visible.
    Wide,
    /// A thin solid line (margins, construction lines).
    Thin,
}

impl Stroke {
    fn style(self, color: RGBColor) -> ShapeStyle {
        match self {
            Stroke::Solid => ShapeStyle::from(&color).stroke_width(2),
            Stroke::Dashed | Stroke::Thin => ShapeStyle::from(&color).stroke_width(1),
            Stroke::Wide => ShapeStyle::from(&color.mix(0.45)).stroke_width(7),
        }
    }
}

/// Dash and gap of dashed lines and of marker lines, px.
const DASH: (u32, u32) = (8, 5);
const MARKER_DASH: (u32, u32) = (4, 3);

/// The four pieces of a 22 px legend sample, dashed as the line is (`dash` = None:
/// solid); unused pieces are empty (zero length) at the sample's end.
fn legend_pieces(dash: Option<(u32, u32)>) -> [(i32, i32); 4] {
    const LEN: i32 = 22;
    let (on, off) = dash.map_or((LEN, 0), |(a, b)| (a as i32, b as i32));
    let mut out = [(LEN, LEN); 4];
    let mut x = 0;
    for piece in &mut out {
        if x >= LEN {
            break;
        }
        *piece = (x, (x + on).min(LEN));
        x += on + off;
    }
    out
}

/// The legend sample at `(px, py)`: `style`, dashed as `dash` says (an expression, so
/// plotters infers the composed element's type at each use).
macro_rules! legend_sample {
    ($at:expr, $style:expr, $dash:expr) => {{
        let (px, py) = $at;
        let style = $style;
        let [a, b, c, d] = legend_pieces($dash);
        let piece = move |(x0, x1): (i32, i32)| PathElement::new(vec![(x0, 0), (x1, 0)], style);
        EmptyElement::at((px, py)) + piece(a) + piece(b) + piece(c) + piece(d)
    }};
}

/// One line of a panel.
#[derive(Debug, Clone)]
pub struct Line<'a> {
    /// Legend text.
    pub label: String,
    /// X values.
    pub x: &'a [f64],
    /// Y values (as many as `x`; non-finite values break the line).
    pub y: &'a [f64],
    /// Colour.
    pub color: RGBColor,
    /// Solid or dashed.
    pub stroke: Stroke,
}

/// One panel.
#[derive(Debug, Clone, Default)]
pub struct Panel<'a> {
    /// Title above the panel.
    pub title: String,
    /// Y axis label with unit.
    pub y_label: String,
    /// Lines.
    pub lines: Vec<Line<'a>>,
    /// Fixed y range instead of the data's.
    pub y_range: Option<(f64, f64)>,
    /// Points marked with a circle (e.g. the critical point −1 of a Nyquist plot).
    pub points: Vec<(f64, f64, String)>,
    /// Where the legend goes (a corner the data leaves free).
    pub legend: LegendAt,
}

/// A legend's corner.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LegendAt {
    /// Upper right (the default).
    #[default]
    UpperRight,
    /// Lower right.
    LowerRight,
    /// Upper left.
    UpperLeft,
}

/// A vertical marker through every panel.
#[derive(Debug, Clone)]
pub struct Marker {
    /// Where.
    pub x: f64,
    /// Legend text.
    pub label: String,
    /// Colour.
    pub color: RGBColor,
}

/// A figure: panels over a shared x axis.
#[derive(Debug, Clone, Default)]
pub struct Figure<'a> {
    /// Title over the figure.
    pub title: String,
    /// X axis label with unit.
    pub x_label: String,
    /// Fixed x range instead of the data's.
    pub x_range: Option<(f64, f64)>,
    /// Panels, top to bottom.
    pub panels: Vec<Panel<'a>>,
    /// Markers through all panels.
    pub markers: Vec<Marker>,
    /// Width and height in pixels instead of the default (960 wide, 280 per panel).
    pub size: Option<(u32, u32)>,
}

/// Colours for data lines, in order.
pub const COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];
/// Reference lines.
pub const REFERENCE: RGBColor = RGBColor(90, 90, 90);
/// Contact marker.
pub const CONTACT: RGBColor = RGBColor(44, 160, 44);
/// Safety-stop marker.
pub const STOP: RGBColor = RGBColor(200, 0, 0);

const WIDTH: u32 = 960;
const PANEL_HEIGHT: u32 = 280;
const TITLE_HEIGHT: u32 = 36;
/// Points per line at most (two per pixel column).
const MAX_POINTS: usize = 2 * WIDTH as usize;

/// A tick step of the 1-2-5 series giving about `target` intervals over `span`.
pub(crate) fn nice_step(span: f64, target: f64) -> f64 {
    if !(span.is_finite() && span > 0.0) {
        return 1.0;
    }
    let raw = span / target.max(1.0);
    let mag = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw * (1.0 - 1e-9))
        .unwrap_or(10.0 * mag)
}

/// `(lo, hi)` rounded out to whole ticks of a 1-2-5 step, with the step.
pub(crate) fn nice_range(lo: f64, hi: f64, target: f64) -> (f64, f64, f64) {
    let (mut lo, mut hi) = if lo.is_finite() && hi.is_finite() && lo <= hi {
        (lo, hi)
    } else {
        (0.0, 1.0)
    };
    if hi - lo < 1e-12 * lo.abs().max(1.0) {
        let pad = if lo.abs() > 1e-9 { lo.abs() * 0.1 } else { 1.0 };
        lo -= pad;
        hi += pad;
    }
    let step = nice_step(hi - lo, target);
    let lo = (lo / step + 1e-9).floor() * step;
    let hi = (hi / step - 1e-9).ceil() * step;
    (lo, hi, step)
}

/// A tick label with as many decimals as the step needs (never `-0`).
pub(crate) fn tick_label(v: f64, step: f64) -> String {
    let decimals = if step > 0.0 && step.is_finite() {
        (-step.log10().floor()).max(0.0) as usize
    } else {
        0
    };
    let s = format!("{v:.decimals$}");
    if s.trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        s.trim_start_matches('-').to_string()
    } else {
        s
    }
}

fn extent(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// Runs of finite points inside the plot's ranges (a point outside breaks
/// the line: plotters would otherwise draw it on the border), thinned to at
/// most [`MAX_POINTS`] per line (the minimum and maximum of each bucket, in
/// order).
fn segments(x: &[f64], y: &[f64], range: (f64, f64), y_range: (f64, f64)) -> Vec<Vec<(f64, f64)>> {
    let n = x.len().min(y.len());
    let bucket = n.div_ceil(MAX_POINTS / 2).max(1);
    let mut out: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut current: Vec<(f64, f64)> = Vec::new();
    let pts: Vec<(f64, f64)> = x.iter().copied().zip(y.iter().copied()).collect();
    for chunk in pts.chunks(bucket) {
        let finite: Vec<(f64, f64)> = chunk
            .iter()
            .copied()
            .filter(|(a, b)| {
                a.is_finite()
                    && b.is_finite()
                    && (range.0..=range.1).contains(a)
                    && (y_range.0..=y_range.1).contains(b)
            })
            .collect();
        if finite.is_empty() {
            if !current.is_empty() {
                out.push(std::mem::take(&mut current));
            }
            continue;
        }
        if bucket == 1 {
            current.extend(finite);
            continue;
        }
        let lo = finite.iter().copied().min_by(|a, b| a.1.total_cmp(&b.1));
        let hi = finite.iter().copied().max_by(|a, b| a.1.total_cmp(&b.1));
        if let (Some(lo), Some(hi)) = (lo, hi) {
            if lo.0 <= hi.0 {
                current.extend([lo, hi]);
            } else {
                current.extend([hi, lo]);
            }
        }
    }
    if !current.is_empty() {
        out.push(current);
    }
    out
}

fn draw_err<E: std::error::Error + Send + Sync + 'static>(
    title: &str,
) -> impl FnOnce(E) -> PlotError + '_ {
    move |e| PlotError::Draw {
        what: title.to_string(),
        source: Box::new(e),
    }
}

/// Renders `fig` as an SVG document.
pub fn svg(fig: &Figure<'_>) -> Result<String, PlotError> {
    let mut text = String::new();
    let panels = fig.panels.len().max(1) as u32;
    let size = fig
        .size
        .unwrap_or((WIDTH, TITLE_HEIGHT + PANEL_HEIGHT * panels));
    {
        let root = SVGBackend::with_string(&mut text, size).into_drawing_area();
        let e = || draw_err(&fig.title);
        root.fill(&WHITE).map_err(e())?;
        let body = root
            .titled(&fig.title, ("sans-serif", 18).into_font())
            .map_err(e())?;
        let x_data = extent(
            fig.panels
                .iter()
                .flat_map(|p| p.lines.iter().flat_map(|l| l.x.iter().copied())),
        );
        let (x_lo, x_hi) = fig.x_range.or(x_data).unwrap_or((0.0, 1.0));
        let x = if fig.x_range.is_some() {
            (x_lo, x_hi, nice_step(x_hi - x_lo, 10.0))
        } else {
            nice_range(x_lo, x_hi, 10.0)
        };
        let areas = body.split_evenly((fig.panels.len().max(1), 1));
        for (i, (panel, area)) in fig.panels.iter().zip(areas.iter()).enumerate() {
            let last = i + 1 == fig.panels.len();
            draw_panel(fig, panel, area, x, last)?;
        }
        root.present().map_err(e())?;
    }
    Ok(text)
}

fn draw_panel(
    fig: &Figure<'_>,
    panel: &Panel<'_>,
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    x: (f64, f64, f64),
    last: bool,
) -> Result<(), PlotError> {
    let e = || draw_err(&fig.title);
    let (x_lo, x_hi, x_step) = x;
    let y_data = extent(panel.lines.iter().flat_map(|l| {
        l.x.iter()
            .zip(l.y.iter())
            .filter(move |(a, _)| **a >= x_lo && **a <= x_hi)
            .map(|(_, b)| *b)
    }))
    .or_else(|| extent(panel.points.iter().map(|p| p.1)));
    let (y_lo, y_hi, y_step) = match panel.y_range {
        Some((lo, hi)) => (lo, hi, nice_step(hi - lo, 6.0)),
        None => {
            let (lo, hi) = y_data.unwrap_or((0.0, 1.0));
            nice_range(lo, hi, 6.0)
        }
    };
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, ("sans-serif", 15).into_font())
        .margin_left(12)
        .margin_right(24)
        .margin_top(6)
        .margin_bottom(6)
        .x_label_area_size(if last { 44 } else { 26 })
        .y_label_area_size(72)
        .build_cartesian_2d(x_lo..x_hi, y_lo..y_hi)
        .map_err(e())?;
    let nx = ((x_hi - x_lo) / x_step).round().clamp(1.0, 40.0) as usize + 1;
    let ny = ((y_hi - y_lo) / y_step).round().clamp(1.0, 40.0) as usize + 1;
    let fx = |v: &f64| tick_label(*v, x_step);
    let fy = |v: &f64| tick_label(*v, y_step);
    let mut mesh = chart.configure_mesh();
    mesh.x_labels(nx)
        .y_labels(ny)
        .x_label_formatter(&fx)
        .y_label_formatter(&fy)
        .y_desc(&panel.y_label)
        .light_line_style(RGBColor(238, 238, 238))
        .bold_line_style(RGBColor(215, 215, 215))
        .axis_desc_style(("sans-serif", 14).into_font())
        .label_style(("sans-serif", 12).into_font());
    if last {
        mesh.x_desc(&fig.x_label);
    }
    mesh.draw().map_err(e())?;
    let mut labelled = false;
    for line in &panel.lines {
        let style = line.stroke.style(line.color);
        let dash = (line.stroke == Stroke::Dashed).then_some(DASH);
        for (k, seg) in segments(line.x, line.y, (x_lo, x_hi), (y_lo, y_hi))
            .into_iter()
            .enumerate()
        {
            let series = match dash {
                None => chart
                    .draw_series(LineSeries::new(seg, style))
                    .map_err(e())?,
                Some((on, off)) => chart
                    .draw_series(DashedLineSeries::new(seg, on, off, style))
                    .map_err(e())?,
            };
            if k == 0 && !line.label.is_empty() {
                labelled = true;
                series
                    .label(line.label.clone())
                    .legend(move |at| legend_sample!(at, style, dash));
            }
        }
    }
    for (k, m) in fig.markers.iter().enumerate() {
        if !(m.x.is_finite() && m.x >= x_lo && m.x <= x_hi) {
            continue;
        }
        let style = ShapeStyle::from(&m.color).stroke_width(1);
        let series = chart
            .draw_series(DashedLineSeries::new(
                vec![(m.x, y_lo), (m.x, y_hi)],
                MARKER_DASH.0,
                MARKER_DASH.1,
                style,
            ))
            .map_err(e())?;
        // Markers of the same label are named once.
        let first = fig.markers.iter().position(|o| o.label == m.label) == Some(k);
        if first {
            labelled = true;
            series
                .label(m.label.clone())
                .legend(move |at| legend_sample!(at, style, Some(MARKER_DASH)));
        }
    }
    for (px, py, label) in &panel.points {
        let series = chart
            .draw_series(std::iter::once(Circle::new((*px, *py), 4, STOP.filled())))
            .map_err(e())?;
        if !label.is_empty() {
            labelled = true;
            series
                .label(label.clone())
                .legend(|(x, y)| Circle::new((x + 11, y), 4, STOP.filled()));
        }
    }
    if labelled {
        chart
            .configure_series_labels()
            .position(match panel.legend {
                LegendAt::UpperRight => SeriesLabelPosition::UpperRight,
                LegendAt::LowerRight => SeriesLabelPosition::LowerRight,
                LegendAt::UpperLeft => SeriesLabelPosition::UpperLeft,
            })
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(180, 180, 180))
            .label_font(("sans-serif", 12).into_font())
            .draw()
            .map_err(e())?;
    }
    Ok(())
}

/// Writes `fig` to `path`.
pub fn write(path: &Path, fig: &Figure<'_>) -> Result<(), PlotError> {
    let text = svg(fig)?;
    std::fs::write(path, text).map_err(|source| PlotError::Write {
        path: path.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_one_two_five() {
        assert_eq!(nice_step(10.0, 10.0), 1.0);
        assert_eq!(nice_step(9.996, 10.0), 1.0);
        assert_eq!(nice_step(175.0, 6.0), 50.0);
        assert_eq!(nice_step(12.5, 6.0), 5.0);
        assert_eq!(nice_step(0.9, 6.0), 0.2);
        let (lo, hi, step) = nice_range(-7.993, 167.861, 6.0);
        assert_eq!((lo, hi, step), (-50.0, 200.0, 50.0));
        let (lo, hi, step) = nice_range(0.0, 4.498, 6.0);
        assert_eq!((lo, hi, step), (0.0, 5.0, 1.0));
        assert_eq!(tick_label(-0.0, 1.0), "0");
        assert_eq!(tick_label(0.2, 0.2), "0.2");
        assert_eq!(tick_label(150.0, 50.0), "150");
    }

    #[test]
    fn legend_samples_are_dashed_as_their_lines() {
        // Solid: one piece over the whole sample (the rest empty at its end).
        assert_eq!(legend_pieces(None), [(0, 22), (22, 22), (22, 22), (22, 22)]);
        // A dashed line's sample: 8 on, 5 off, as the line.
        assert_eq!(
            legend_pieces(Some(DASH)),
            [(0, 8), (13, 21), (22, 22), (22, 22)]
        );
        // A marker's 4/3 dash.
        assert_eq!(
            legend_pieces(Some(MARKER_DASH)),
            [(0, 4), (7, 11), (14, 18), (21, 22)]
        );
    }

    #[test]
    fn an_svg_with_panels_markers_and_gaps() {
        let t: Vec<f64> = (0..5000).map(|i| f64::from(i) * 0.002).collect();
        let f: Vec<f64> = t
            .iter()
            .map(|&x| {
                if (4.0..4.1).contains(&x) {
                    f64::NAN
                } else {
                    50.0 * (1.0 - (-x).exp())
                }
            })
            .collect();
        let r = vec![50.0; t.len()];
        let fig = Figure {
            title: "test".into(),
            x_label: "t / s".into(),
            panels: vec![
                Panel {
                    title: "force".into(),
                    y_label: "F / N".into(),
                    lines: vec![
                        Line {
                            label: "F".into(),
                            x: &t,
                            y: &f,
                            color: COLORS[0],
                            stroke: Stroke::Solid,
                        },
                        Line {
                            label: "target".into(),
                            x: &t,
                            y: &r,
                            color: REFERENCE,
                            stroke: Stroke::Dashed,
                        },
                    ],
                    ..Panel::default()
                },
                Panel {
                    title: "empty".into(),
                    y_label: "X / mm".into(),
                    ..Panel::default()
                },
            ],
            markers: vec![Marker {
                x: 1.5,
                label: "contact".into(),
                color: CONTACT,
            }],
            ..Figure::default()
        };
        let s = svg(&fig).unwrap();
        assert!(s.starts_with("<svg"), "{}", &s[..40]);
        assert!(s.contains("F / N") && s.contains("contact") && s.contains("target"));
        assert!(s.len() < 400_000, "{} bytes", s.len());
    }
}
