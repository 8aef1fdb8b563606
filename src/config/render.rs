//! `check-config`'s listing: the effective values, each with the layer that wrote it,
//! and what each layer contributed. Meant for people; stable enough to grep.

use std::fmt::Write as _;

use super::layers::{Provenance, Source};
use super::validate::{Serving, display_value};
use super::{CorrectionMode, GatewayConfig};
use crate::rsi::config::{Protocol, RsiConfig};
use crate::rsi::correction::{self, CorrectionKind};
use crate::rsi::layout::{ElementShape, Layout};

/// One line per effective key: `key = value   source`.
pub fn values(doc: &toml::Table, p: &Provenance) -> String {
    let mut rows = Vec::new();
    flatten("", doc, &mut rows);
    let width = rows.iter().map(|(k, _)| k.len()).max().unwrap_or(0);
    let vwidth = rows
        .iter()
        .map(|(_, v)| v.chars().count())
        .filter(|w| *w <= 40)
        .max()
        .unwrap_or(0);
    let mut out = String::new();
    for (k, v) in rows {
        let src = match p.source(&k) {
            Source::Default => "(default)".to_string(),
            s => s.to_string(),
        };
        let _ = writeln!(out, "  {k:<width$} = {v:<vwidth$}  {src}");
    }
    out
}

fn flatten(prefix: &str, t: &toml::Table, rows: &mut Vec<(String, String)>) {
    for (k, v) in t {
        let key = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            toml::Value::Table(inner) => flatten(&key, inner, rows),
            toml::Value::Array(items)
                if items.iter().all(|i| i.is_table()) && !items.is_empty() =>
            {
                for (i, item) in items.iter().enumerate() {
                    if let toml::Value::Table(inner) = item {
                        flatten(&format!("{key}[{i}]"), inner, rows);
                    }
                }
            }
            other => rows.push((key, display_value(other))),
        }
    }
}

/// The layers in order, with what each wrote.
pub fn layers(p: &Provenance) -> String {
    let mut out = format!(
        "layers (later wins): defaults < {} ({} keys)",
        p.origin(),
        p.file_keys()
    );
    for (flag, s) in p.sets() {
        let _ = write!(out, " < {flag} {s}");
    }
    for (flag, key) in p.flags() {
        let _ = write!(out, " < {flag} ({key})");
    }
    out
}

/// The controller's Ethernet config in one line.
pub fn controller(rsi: &RsiConfig) -> String {
    let tags = |list: &[crate::rsi::config::ElementDecl]| {
        list.iter()
            .map(|e| e.tag.as_str())
            .collect::<Vec<_>>()
            .join(" ")
    };
    format!(
        "controller {}: {} to {}:{}, SENTYPE {}, SEND [{}], RECEIVE [{}]",
        rsi.origin,
        match rsi.protocol {
            Protocol::Udp => "UDP",
            Protocol::Tcp => "TCP",
        },
        rsi.ip,
        rsi.port,
        rsi.sentype,
        tags(&rsi.send),
        tags(&rsi.receive)
    )
}

/// A telegram layout in one line: `RIst.X..C RSol.X..C AIPos.A1..A6 Delay.D EStr`.
pub fn layout(l: &Layout) -> String {
    let mut parts = Vec::new();
    for e in l.elements() {
        match e.shape {
            ElementShape::Text => parts.push(e.name.to_string()),
            ElementShape::Attributes => {
                let attrs: Vec<&str> = (e.first_slot..e.first_slot + e.count)
                    .filter_map(|s| l.field(s).and_then(|f| f.attr))
                    .collect();
                let short = if attrs == correction::CARTESIAN {
                    "X..C".to_string()
                } else if attrs == correction::AXES {
                    "A1..A6".to_string()
                } else if attrs == correction::EXTERNAL {
                    "E1..E6".to_string()
                } else {
                    attrs.join(",")
                };
                parts.push(format!("{}.{short}", e.name));
            }
        }
    }
    parts.join(" ")
}

/// The telegram layouts and the correction element of a controller config, in
/// plain lines (`SEND …`, `RECEIVE …`, `correction: …`); `Err` with the refusal
/// when the RECEIVE list has no correction element `serve` could write.
pub fn telegrams(rsi: &RsiConfig, element: &str, mode: CorrectionMode) -> Result<String, String> {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "  SEND (robot → gateway):    {}",
        layout(&rsi.send_layout())
    );
    let _ = writeln!(
        out,
        "  RECEIVE (gateway → robot): {}",
        layout(&rsi.receive_layout())
    );
    let k = correction::resolve(&rsi.receive_layout(), element)
        .map_err(|e| format!("{}: {e}", rsi.origin))?;
    let mode = match mode {
        CorrectionMode::Absolute => "absolute",
        CorrectionMode::Relative => "relative",
    };
    let _ = write!(out, "correction: {}, {mode}", k.describe());
    if !k.external.is_empty() {
        let _ = write!(
            out,
            "; {} sent as zeros (external axes)",
            k.external.join(" ")
        );
    }
    out.push('\n');
    Ok(out)
}

/// What the law's setpoint means, in one line (`check-config` and `serve`
/// print it): `setpoint_source Tech.C11 → Ẋ_d (mm/s), valid -50..50 …`, or
/// where the setpoint comes from when no telegram field feeds it.
pub fn setpoint(c: &GatewayConfig) -> String {
    let law = c.control.law;
    let source = c.control.setpoint_source.as_deref();
    let Some(m) = law.setpoint().filter(|_| c.script.is_empty()) else {
        let why = if c.script.is_empty() {
            "law none has no setpoint"
        } else {
            "a scripted correction has no setpoint"
        };
        return match source {
            Some(f) => format!("setpoint_source {f} → none: {why} (the field is not used)"),
            None => format!("setpoint: none ({why})"),
        };
    };
    let bound = c.control.setpoint_bound();
    let valid = if bound < f64::MAX {
        let b = crate::units::number(bound);
        format!("valid -{b}..{b} ({} = {b})", m.bound_key)
    } else {
        format!("valid any finite value ({} is off)", m.bound_key)
    };
    let symbol = m.symbol;
    let unit = m.unit;
    let own = crate::units::number(c.control.default_setpoint());
    match source {
        Some(f) => format!(
            "setpoint_source {f} → {symbol} ({unit}), {valid}; outside: refused for that telegram, the last valid one held and counted (setpoints_refused); before the first: {own} {unit} ({})",
            m.config_key
        ),
        None => format!(
            "setpoint: {symbol} ({unit}) = {own} from {}{} (no control.setpoint_source: the robot program cannot change it)",
            m.config_key,
            if c.control.schedule.is_empty() {
                ""
            } else {
                ", then control.schedule"
            }
        ),
    }
}

/// Whether the controller's RECEIVE list takes axis corrections (`AK`).
fn axis_correction(s: &Serving) -> bool {
    correction::resolve(&s.rsi.receive_layout(), &s.config.rsi.correction_element)
        .is_ok_and(|k| k.kind == CorrectionKind::Axis)
}

/// What `serve` would do with `s`, in plain lines.
pub fn plan(s: &Serving) -> String {
    let c: &GatewayConfig = &s.config;
    let rsi = &s.rsi;
    let mut out = String::new();
    let listen = c.rsi.listen.map_or_else(
        || format!("{}:{}", rsi.ip, rsi.port),
        |a| {
            if a.port() == 0 {
                // The start-up line (`serving RSI … on ADDR`) names the bound port.
                format!("{a} (an ephemeral port)")
            } else {
                a.to_string()
            }
        },
    );
    let protocol = match rsi.protocol {
        Protocol::Udp => "UDP",
        Protocol::Tcp => "TCP",
    };
    let _ = writeln!(
        out,
        "serve would listen on {listen} over {protocol} and answer <Sen Type=\"{}\">",
        rsi.sentype
    );
    let port = c.rsi.listen.map_or(rsi.port, |a| a.port());
    let state = match &c.rsi.state_file {
        Some(p) if p.as_os_str().is_empty() => None,
        Some(p) => Some(p.clone()),
        None => crate::platform::state_file::default_path(&protocol.to_ascii_lowercase(), port),
    };
    let _ = match (state, port) {
        (_, 0) => writeln!(
            out,
            "restart-state file: none (an ephemeral port: no controller can be talking to it before the start)"
        ),
        (Some(p), _) if c.rsi.correction == CorrectionMode::Relative || axis_correction(s) => {
            writeln!(
                out,
                "restart-state file: {} (relative or axis corrections are never resumed: a restart during a session is fail-stop until the controller is silent for the restart gap)",
                p.display()
            )
        }
        (Some(p), _) => writeln!(
            out,
            "restart-state file: {} (a crash restarted within the restart gap resumes the session; otherwise a start is fail-stop until the controller is silent for the gap)",
            p.display()
        ),
        (None, _) => writeln!(
            out,
            "restart-state file: none (rsi.state_file): every start is fail-stop until the controller is silent for the restart gap"
        ),
    };
    match telegrams(rsi, &c.rsi.correction_element, c.rsi.correction) {
        Ok(t) => out.push_str(&t),
        Err(e) => {
            let _ = writeln!(out, "correction: none ({e})");
        }
    }
    let axis = correction::resolve(&rsi.receive_layout(), &c.rsi.correction_element)
        .is_ok_and(|k| k.kind == CorrectionKind::Axis);
    if axis {
        let r = &c.robot;
        let window = crate::control::config::DT_CAP_CYCLES as f64 * c.rsi.cycle.as_secs_f64();
        let step: Vec<String> = r
            .max_joint_rate
            .iter()
            .map(|v| format!("{:.3}", v * window))
            .collect();
        let _ = writeln!(
            out,
            "  through the kinematics of {} (tool {:?}); each AK reply moves A1..A6 by at most [{}] deg; a target beyond a software limit or within {}°/{}°/{} mm of the wrist/elbow/shoulder singularity holds and stops",
            r.model,
            r.tool,
            step.join(", "),
            r.singularity.wrist,
            r.singularity.elbow,
            r.singularity.shoulder
        );
    }
    let _ = writeln!(
        out,
        "cycle: {} (a reply later than {} counts as late)",
        crate::units::duration::format(c.rsi.cycle),
        crate::units::duration::format(c.rsi.late_after)
    );
    let law = toml::Value::try_from(c.control.law)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default();
    let law = if c.script.is_empty() {
        law
    } else {
        format!(
            "scripted correction ({} steps; law {law} not run)",
            c.script.len()
        )
    };
    let _ = writeln!(out, "law: {law}");
    let _ = writeln!(out, "{}", setpoint(c));
    let _ = match (c.sensor.address, &c.sensor.virtual_environment) {
        (None, Some(v)) => writeln!(
            out,
            "sensor: none — virtual environment {} (the wrench is computed from each telegram's RIst)",
            v.display()
        ),
        (Some(a), _) => writeln!(
            out,
            "sensor: {a} (RDT, {} counts/N, {} counts/N·m)",
            c.sensor.counts_per_force, c.sensor.counts_per_torque
        ),
        (None, None) => writeln!(out, "sensor: none"),
    };
    let stop = rsi.receive.iter().any(|e| e.tag == "Stop");
    let _ = writeln!(
        out,
        "stop: {}",
        if stop {
            "RECEIVE Stop: the gateway can stop RSI (reason in EStr)"
        } else {
            "no Stop in RECEIVE: the gateway can only hold its correction"
        }
    );
    out
}

/// The whole report `check-config` prints for a config `serve` would start.
pub fn serving(s: &Serving) -> String {
    let mut out = format!("{}: ok, serve would start\n", s.provenance.origin());
    let _ = writeln!(out, "{}", controller(&s.rsi));
    out.push_str(&plan(s));
    let _ = writeln!(out, "{}", layers(&s.provenance));
    let _ = writeln!(out, "effective values:");
    match toml::Table::try_from(&s.config) {
        Ok(doc) => out.push_str(&values(&doc, &s.provenance)),
        Err(e) => {
            let _ = writeln!(out, "  (cannot list: {e})");
        }
    }
    for w in &s.warnings {
        let _ = writeln!(out, "warning: {w}");
    }
    out
}
