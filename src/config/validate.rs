//! The one validation path. Every command that uses a gateway config — `serve`,
//! `check-config`, `demo` (as served) and `analyze`, `experiment`, `sim` (offline) —
//! runs [`CHECKS`] on the whole effective config; `check-config` therefore refuses
//! exactly what `serve` refuses, with the same message.
//!
//! A check is a plain function that appends [`Finding`]s (key, value, valid range);
//! the path attributes each to the layer that wrote it. To add a rule, write
//!
//! ```ignore
//! fn record_section(cx: &Context<'_>, f: &mut Findings) {
//!     let r = &cx.config.record;
//!     f.require("record.max_file_size", r.max_file_size, r.max_file_size >= 1 << 20,
//!               "must be ≥ 1 MiB (1048576)");
//! }
//! ```
//!
//! and add `record_section` to [`CHECKS`] (checks that need the controller XML or only apply
//! to a start look at [`Context::serving`] and [`Context::rsi`]). Document the range
//! in `docs/configuration.md`.

use std::net::{IpAddr, SocketAddr};
use std::path::{Path, PathBuf};
use std::time::Duration;

use super::check::{Finding, Findings, Refusals};
use super::layers::{Layers, Loaded, Provenance, Source};
use super::{ConfigError, GatewayConfig};
use crate::analysis::AnalysisError;
use crate::control::{ControlError, LawKind};
use crate::ft::processing::ProcessingError;
use crate::rsi::config::RsiConfig;

/// What the checks see.
#[derive(Debug, Clone, Copy)]
pub struct Context<'a> {
    /// The effective config.
    pub config: &'a GatewayConfig,
    /// The controller's Ethernet config, when serving.
    pub rsi: Option<&'a RsiConfig>,
    /// Whether the config is about to be served (`serve`, `check-config`, `demo`)
    /// rather than analysed or simulated offline.
    pub serving: bool,
}

/// A check: appends what is wrong.
pub type Check = fn(&Context<'_>, &mut Findings);

/// The checks. Their findings are reported in file order (by the line of the
/// key each names; then the controller XML, `--set` in the order given, the
/// flags, and keys left at their defaults), not in this order. Append new ones here.
pub const CHECKS: &[Check] = &[
    rsi_section,
    sensor_section,
    processing_section,
    control_section,
    cell_section,
    record_section,
    live_section,
    script_section,
    robot_section,
    serve_controller,
    serve_correction,
    serve_fields,
    serve_status,
    serve_record_dir,
    serve_record_space,
    serve_state_file,
    serve_sensor,
    serve_allow,
    serve_reachable,
    serve_force_limit,
    serve_limit_bounds,
    serve_cycle,
    serve_preflight,
    serve_strict_xml,
];

/// A config that passed the value checks (offline use: `analyze`, `experiment`).
#[derive(Debug, Clone)]
pub struct Validated {
    /// The effective config.
    pub config: GatewayConfig,
    /// Which layer wrote which key.
    pub provenance: Provenance,
    /// Findings that do not refuse, with their sources.
    pub warnings: Vec<Finding>,
}

/// A config that `serve` may start: every check passed, the controller's Ethernet
/// config is loaded. The one thing `serve` (and `demo`) consume; `check-config`
/// prints it.
#[derive(Debug, Clone)]
pub struct Serving {
    /// The effective config (flags folded in: `--listen` is `rsi.listen`, …).
    pub config: GatewayConfig,
    /// The controller's Ethernet config.
    pub rsi: RsiConfig,
    /// Where the Ethernet config came from.
    pub rsi_source: Source,
    /// Which layer wrote which key.
    pub provenance: Provenance,
    /// Reported once at start; not a reason to refuse.
    pub warnings: Vec<Finding>,
}

/// Where `serve` takes the controller's Ethernet config from.
#[derive(Debug, Clone, Copy)]
pub enum Ethernet<'a> {
    /// `rsi.ethernet_config` (or `--rsi-config`, folded into it).
    FromConfig,
    /// Already parsed (e.g. embedded in the binary), labelled for messages.
    Given(&'a RsiConfig),
}

/// What `serve` is given besides its config file (the command line's `--set` and
/// flags). `serve` and `check-config` both validate through
/// [`ServeInputs::serving`], so they refuse the same things with the same words.
/// A flag is the last layer and writes one key.
#[derive(Debug, Clone, Default)]
pub struct ServeInputs {
    /// `--set KEY=VALUE`, in order.
    pub sets: Vec<String>,
    /// `--listen` → `rsi.listen`.
    pub listen: Option<SocketAddr>,
    /// `--rsi-config` → `rsi.ethernet_config`.
    pub rsi_config: Option<PathBuf>,
    /// `--sensor` → `sensor.address`.
    pub sensor: Option<SocketAddr>,
    /// `--virtual-environment FILE` → `sensor.virtual_environment`.
    pub virtual_environment: Option<PathBuf>,
    /// `--record` → `record.dir`.
    pub record: Option<PathBuf>,
    /// `--no-record` removes `record.dir`.
    pub no_record: bool,
    /// `--allow IP` (repeatable) → `rsi.allow`.
    pub allow: Vec<std::net::IpAddr>,
    /// `--latch-first` → `rsi.latch_first`.
    pub latch_first: bool,
    /// `--metrics ADDR` → `metrics.listen`.
    pub metrics: Option<SocketAddr>,
    /// `--allow-unstable` → `preflight.allow_unstable`.
    pub allow_unstable: bool,
    /// `--live ADDR` → `live.listen`.
    pub live: Option<SocketAddr>,
}

impl ServeInputs {
    /// The layers: `file`, then `--set`, then the flags.
    pub fn layers(&self, file: &Path) -> Result<Layers, ConfigError> {
        let text = |v: String| toml::Value::String(v);
        let mut l = Layers::file(file)?.set(&self.sets)?;
        if let Some(a) = self.listen {
            l = l.flag("--listen", "rsi.listen", text(a.to_string()))?;
        }
        if let Some(p) = &self.rsi_config {
            let p = text(p.display().to_string());
            l = l.flag("--rsi-config", "rsi.ethernet_config", p)?;
        }
        if let Some(a) = self.sensor {
            l = l.flag("--sensor", "sensor.address", text(a.to_string()))?;
        }
        if let Some(p) = &self.virtual_environment {
            let p = text(p.display().to_string());
            l = l.flag("--virtual-environment", "sensor.virtual_environment", p)?;
        }
        if let Some(d) = &self.record {
            l = l.flag("--record", "record.dir", text(d.display().to_string()))?;
        }
        if self.no_record {
            l = l.unset("--no-record", "record.dir");
        }
        if !self.allow.is_empty() {
            let ips = self.allow.iter().map(|ip| text(ip.to_string())).collect();
            l = l.flag("--allow", "rsi.allow", toml::Value::Array(ips))?;
        }
        if self.latch_first {
            l = l.flag(
                "--latch-first",
                "rsi.latch_first",
                toml::Value::Boolean(true),
            )?;
        }
        if let Some(a) = self.metrics {
            l = l.flag("--metrics", "metrics.listen", text(a.to_string()))?;
        }
        if let Some(a) = self.live {
            l = l.flag("--live", "live.listen", text(a.to_string()))?;
        }
        if self.allow_unstable {
            let yes = toml::Value::Boolean(true);
            l = l.flag("--allow-unstable", "preflight.allow_unstable", yes)?;
        }
        Ok(l)
    }

    /// The one validation path of `serve` and `check-config`.
    pub fn serving(&self, file: &Path) -> Result<Serving, ConfigError> {
        validate_serving(
            GatewayConfig::layered(self.layers(file)?)?,
            Ethernet::FromConfig,
        )
    }
}

fn run(cx: &Context<'_>, provenance: &Provenance) -> Result<Vec<Finding>, ConfigError> {
    let mut f = Findings::default();
    for check in CHECKS {
        check(cx, &mut f);
    }
    let doc = toml::Table::try_from(cx.config).ok();
    f.attribute(provenance, |key| {
        doc.as_ref().and_then(|d| value_at(d, key))
    });
    f.sort_by_source(|s| file_order(s, provenance));
    let (refusals, warnings) = f.split();
    if refusals.is_empty() {
        Ok(warnings)
    } else {
        Err(ConfigError::Invalid(Refusals(refusals)))
    }
}

/// Where a finding goes in the report: the config file by line, then the
/// controller XML by line, then `--set` in the order given, then the flags,
/// then keys left at their defaults.
fn file_order(source: Option<&Source>, p: &Provenance) -> (u8, usize) {
    let at = |l: &Option<usize>| l.unwrap_or(usize::MAX);
    match source {
        Some(Source::File { line, .. }) => (0, at(line)),
        Some(Source::Xml { line, .. }) => (1, at(line)),
        Some(Source::Set { flag, arg }) => (
            2,
            p.sets()
                .iter()
                .position(|(f, a)| f == flag && a == arg)
                .unwrap_or(usize::MAX),
        ),
        Some(Source::Flag(name)) => (
            3,
            p.flags()
                .iter()
                .position(|(f, _)| f == name)
                .unwrap_or(usize::MAX),
        ),
        Some(Source::Unwritten { .. } | Source::Default) | None => (4, 0),
    }
}

/// Validates for offline use (no controller XML, no start-up refusals).
pub fn validate(loaded: Loaded<GatewayConfig>) -> Result<Validated, ConfigError> {
    let cx = Context {
        config: &loaded.value,
        rsi: None,
        serving: false,
    };
    let warnings = run(&cx, &loaded.provenance)?;
    Ok(Validated {
        config: loaded.value,
        provenance: loaded.provenance,
        warnings,
    })
}

/// Validates for a start: the value checks, the controller's Ethernet config and
/// every refusal `serve` makes before it binds a socket.
pub fn validate_serving(
    loaded: Loaded<GatewayConfig>,
    ethernet: Ethernet<'_>,
) -> Result<Serving, ConfigError> {
    // The values first: a broken value is reported even when the XML is missing.
    let offline = validate(loaded)?;
    let (rsi, rsi_source) = match ethernet {
        Ethernet::Given(rsi) => (
            rsi.clone(),
            Source::Xml {
                path: rsi.origin.clone(),
                line: None,
            },
        ),
        Ethernet::FromConfig => {
            let Some(path) = offline.config.rsi.ethernet_config.as_ref() else {
                let mut f = Finding::refuse(
                    "rsi.ethernet_config",
                    None,
                    "not set: set it to the controller's Ethernet config (KUKA XML) or pass --rsi-config",
                );
                f.source = Some(offline.provenance.attributed("rsi.ethernet_config"));
                return Err(ConfigError::Invalid(Refusals(vec![f])));
            };
            let rsi = match RsiConfig::load(path) {
                Ok(rsi) => rsi,
                Err(crate::rsi::config::ConfigError::Io { source, .. }) => {
                    // Name the key and where it was written, not only the path
                    // (a relative path resolves against the config file's directory).
                    let mut f = Finding::refuse(
                        "rsi.ethernet_config",
                        Some(path.display().to_string()),
                        format!(
                            "cannot read the controller's Ethernet config: {source} (a relative path written in a config file is taken against its directory)"
                        ),
                    );
                    f.source = Some(offline.provenance.attributed("rsi.ethernet_config"));
                    return Err(ConfigError::Invalid(Refusals(vec![f])));
                }
                Err(e) => return Err(e.into()),
            };
            (rsi, offline.provenance.source("rsi.ethernet_config"))
        }
    };
    let cx = Context {
        config: &offline.config,
        rsi: Some(&rsi),
        serving: true,
    };
    let warnings = run(&cx, &offline.provenance)?;
    Ok(Serving {
        config: offline.config,
        rsi,
        rsi_source,
        provenance: offline.provenance,
        warnings,
    })
}

/// The value at dotted `key` of the effective config, as TOML writes it.
pub(crate) fn value_at(doc: &toml::Table, key: &str) -> Option<String> {
    let mut parts = key.split('.');
    let first = parts.next()?;
    let mut v = lookup(doc, first)?;
    for p in parts {
        v = match v {
            toml::Value::Table(t) => lookup(t, p)?,
            _ => return None,
        };
    }
    Some(display_value(v))
}

fn lookup<'a>(t: &'a toml::Table, part: &str) -> Option<&'a toml::Value> {
    match part.split_once('[') {
        None => t.get(part),
        Some((name, rest)) => {
            let i: usize = rest.trim_end_matches(']').parse().ok()?;
            t.get(name)?.as_array()?.get(i)
        }
    }
}

/// A value as a person reads it: strings without quotes, the rest as TOML.
pub(crate) fn display_value(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        toml::Value::Float(x) => crate::units::number(*x),
        other => other.to_string(),
    }
}

/// Why `ip` cannot be a controller's address in `rsi.allow` (no telegram comes
/// from it, and as a wildcard it would read as "everyone").
fn allow_entry_problem(ip: IpAddr) -> Option<&'static str> {
    let ip = canonical(ip);
    if ip.is_unspecified() {
        Some(
            "the unspecified address is no sender's (an allow list of it matches nothing; leave rsi.allow empty and use --latch-first to accept the first sender)",
        )
    } else if ip.is_multicast() {
        Some("a multicast address is no sender's")
    } else if matches!(ip, IpAddr::V4(v4) if v4.is_broadcast()) {
        Some("the broadcast address is no sender's")
    } else {
        None
    }
}

/// A force law runs (not `none`, not replaced by a `[[script]]`).
fn force_law(c: &GatewayConfig) -> bool {
    c.control.law != LawKind::None && c.script.is_empty()
}

const MS: Duration = Duration::from_millis(1);
const SECOND: Duration = Duration::from_secs(1);

fn rsi_section(cx: &Context<'_>, f: &mut Findings) {
    let r = &cx.config.rsi;
    if r.ethernet_config
        .as_ref()
        .is_some_and(|p| p.as_os_str().is_empty())
    {
        f.require(
            "rsi.ethernet_config",
            "\"\"",
            false,
            "is empty: set it to the controller's Ethernet config (KUKA XML), or leave it out and pass --rsi-config",
        );
    }
    f.within("rsi.decimals", r.decimals, 0, 9);
    f.duration_within("rsi.cycle", r.cycle, MS, SECOND);
    f.require(
        "rsi.cycle",
        crate::units::duration::format(r.cycle),
        r.cycle.subsec_nanos() % 1_000_000 == 0,
        "must be whole milliseconds (the IPOC counts milliseconds)",
    );
    for ip in &r.allow {
        let why = allow_entry_problem(*ip);
        if let Some(why) = why {
            f.require(
                "rsi.allow",
                ip,
                false,
                &format!("must be the controller's unicast IP: {why}"),
            );
        }
    }
    f.duration_within("rsi.late_after", r.late_after, MS, SECOND);
    rsi_status(&r.status, f);
    f.within("rsi.confirmations", r.confirmations, 1, 10);
    f.within("rsi.peer_timeout_cycles", r.peer_timeout_cycles, 1, 100_000);
    f.within("rsi.restart_gap_cycles", r.restart_gap_cycles, 10, 100_000);
    f.within(
        "rsi.realtime.fifo_priority",
        r.realtime.fifo_priority,
        0,
        99,
    );
    let name_ok = r
        .correction_element
        .chars()
        .next()
        .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
        && r.correction_element
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_');
    f.require(
        "rsi.correction_element",
        &r.correction_element,
        name_ok,
        "must be auto or an element name ([A-Za-z_][A-Za-z0-9_]*, e.g. RKorr, AK)",
    );
    if let Some(a) = r.listen {
        f.require(
            "rsi.listen",
            a,
            !a.ip().is_multicast(),
            "must be a unicast address",
        );
    }
}

fn sensor_section(cx: &Context<'_>, f: &mut Findings) {
    let s = &cx.config.sensor;
    f.positive("sensor.counts_per_force", s.counts_per_force);
    f.positive("sensor.counts_per_torque", s.counts_per_torque);
    f.duration_within("sensor.stale_after", s.stale_after, MS, SECOND);
    f.duration_within("sensor.max_hold", s.max_hold, MS, 3600 * SECOND);
    f.duration_within(
        "sensor.startup_wait",
        s.startup_wait,
        SECOND,
        24 * 3600 * SECOND,
    );
    if s.max_hold > 2 * SECOND && force_law(cx.config) {
        f.push(Finding::warn(
            "sensor.max_hold",
            Some(crate::units::duration::format(s.max_hold)),
            "longer than 2s: a force law holds its correction that long without usable force before RSI is stopped",
        ));
    }
    if let Some(a) = s.address {
        f.require(
            "sensor.address",
            a,
            a.port() != 0 && !a.ip().is_unspecified(),
            "must be the sensor's IP and port (port 1..65535, not 0.0.0.0)",
        );
    }
}

fn processing_section(cx: &Context<'_>, f: &mut Findings) {
    for e in cx.config.sensor.processing.problems() {
        processing_finding(e, f);
    }
}

fn processing_finding(e: ProcessingError, f: &mut Findings) {
    match e {
        ProcessingError::InvalidConfig { key, reason } => {
            let key = match key {
                "contact_direction" => "control.contact_direction".to_string(),
                k => format!("sensor.processing.{k}"),
            };
            f.push(Finding::refuse(key, None, reason));
        }
        ProcessingError::ConflictingKeys { first, second } => f.push(Finding::refuse(
            format!("sensor.processing.{first}"),
            None,
            format!("conflicts with sensor.processing.{second}: give at most one"),
        )),
        e => f.push(Finding::refuse("sensor.processing", None, e.to_string())),
    }
}

/// A control-section error as a finding (keys of `control.per_axis.<axis>` rewritten
/// to where the user wrote them).
pub(crate) fn control_finding(e: &ControlError) -> Finding {
    // Durations are shown as written (`"0s"`), not as the seconds the law keeps.
    let shown = crate::units::value;
    match e {
        ControlError::Invalid { key, value, why } => {
            Finding::refuse(*key, Some(shown(key, *value)), *why)
        }
        ControlError::Schedule {
            index,
            field,
            value,
            why,
        } => Finding::refuse(
            format!("control.schedule[{index}].{field}"),
            Some(shown(field, *value)),
            *why,
        ),
        ControlError::PerAxis { axis, error } => {
            let mut inner = control_finding(error);
            if let Some(rest) = inner.key.strip_prefix("control.") {
                inner.key = format!("control.per_axis.{axis}.{rest}");
            }
            inner
        }
        ControlError::Structure { key, why } => Finding::refuse(*key, None, *why),
    }
}

fn control_section(cx: &Context<'_>, f: &mut Findings) {
    for e in cx.config.control.problems() {
        f.push(control_finding(&e));
    }
}

fn cell_section(cx: &Context<'_>, f: &mut Findings) {
    match crate::analysis::loops::check_cell(&cx.config.cell) {
        Ok(()) => {}
        Err(AnalysisError::Invalid { name, value, why }) => {
            let shown = crate::units::value(name, value);
            f.push(Finding::refuse(name, Some(shown), why));
        }
        Err(e) => f.push(Finding::refuse("cell", None, e.to_string())),
    }
}

fn record_section(cx: &Context<'_>, f: &mut Findings) {
    let r = &cx.config.record;
    f.require(
        "record.max_file_size",
        r.max_file_size,
        r.max_file_size >= 1 << 20,
        "must be ≥ 1 MiB (1048576)",
    );
    f.duration_within(
        "record.max_duration",
        r.max_duration,
        SECOND,
        Duration::from_secs(7 * 24 * 3600),
    );
}

/// `[live]`: loopback unless the operator opted in to exposing it.
fn live_section(cx: &Context<'_>, f: &mut Findings) {
    let l = &cx.config.live;
    if let Some(addr) = l.listen {
        f.require(
            "live.listen",
            addr,
            l.allow_remote || canonical(addr.ip()).is_loopback(),
            "must be a loopback address (127.0.0.1:8765, [::1]:8765): the live view has no \
             authentication; set live.allow_remote = true to serve it on another address",
        );
        // Both are TCP listeners of this process: one of them could not be bound.
        if let Some(m) = cx.config.metrics.listen
            && m.port() != 0
            && m.port() == addr.port()
            && (canonical(m.ip()) == canonical(addr.ip())
                || m.ip().is_unspecified()
                || addr.ip().is_unspecified())
        {
            f.require(
                "live.listen",
                addr,
                false,
                &format!(
                    "the same TCP port as metrics.listen = {m}: give the live view a port of its own"
                ),
            );
        }
    }
}

fn script_section(cx: &Context<'_>, f: &mut Findings) {
    let script = &cx.config.script;
    for (i, s) in script.iter().enumerate() {
        f.require(
            &format!("script[{i}].correction"),
            format!("{:?}", s.correction),
            s.correction.iter().all(|v| v.is_finite()),
            "must be finite",
        );
        if let Some(prev) = i.checked_sub(1).and_then(|p| script.get(p)) {
            f.require(
                &format!("script[{i}].at"),
                crate::units::duration::format(s.at),
                s.at >= prev.at,
                "must be ≥ the previous step's time",
            );
        }
    }
}

/// `[robot]`: the arm the axis-correction mapping computes with.
fn robot_section(cx: &Context<'_>, f: &mut Findings) {
    match crate::kin::Robot::new(&cx.config.robot) {
        Ok(_) => {}
        Err(crate::kin::KinError::Invalid { key, value, why }) => {
            f.push(Finding::refuse(key, Some(value), why));
        }
        Err(e) => f.push(Finding::refuse("robot", None, e.to_string())),
    }
}

/// The correction element `serve` would write: found in the controller's RECEIVE
/// list exactly as the endpoint looks for it; axis corrections also need the
/// start axes in SEND.
fn serve_correction(cx: &Context<'_>, f: &mut Findings) {
    let Some(rsi) = cx.rsi else {
        return;
    };
    let xml = || Source::Xml {
        path: rsi.origin.clone(),
        line: None,
    };
    let c = &cx.config.rsi;
    match crate::rsi::correction::resolve(&rsi.receive_layout(), &c.correction_element) {
        Err(e) => f.push(
            Finding::refuse(
                "rsi.correction_element",
                Some(c.correction_element.clone()),
                format!("{}: {e}", rsi.origin),
            )
            .sourced(xml()),
        ),
        Ok(k) if k.kind == crate::rsi::correction::CorrectionKind::Axis => {
            let send = rsi.send_layout();
            let has = |e: &str| {
                crate::rsi::correction::AXES
                    .iter()
                    .all(|a| send.slot(e, Some(a)).is_some())
            };
            if !(has("ASPos") || has("AIPos")) {
                f.push(
                    Finding::refuse(
                        "rsi.correction_element",
                        Some(c.correction_element.clone()),
                        format!(
                            "{}: axis corrections ({}) need DEF_ASPos or DEF_AIPos in SEND (the start axes they are added to)",
                            rsi.origin,
                            k.describe()
                        ),
                    )
                    .sourced(xml()),
                );
            }
        }
        Ok(_) => {}
    }
}

/// `[rsi.status]` on its own: a positive tolerance, non-empty names, one field each.
fn rsi_status(st: &crate::config::StatusSection, f: &mut Findings) {
    f.positive("rsi.status.tolerance", st.tolerance);
    let fields = st.fields();
    for (i, (key, field)) in fields.iter().enumerate() {
        let Some(field) = field else { continue };
        if field.trim().is_empty() {
            f.push(Finding::refuse(
                *key,
                Some(format!("{field:?}")),
                "is empty: name a RECEIVE field such as Fg.Contact, or leave the key out",
            ));
        }
        if let Some((other, _)) = fields.iter().take(i).find(|(_, s)| s == &Some(*field)) {
            f.push(Finding::refuse(
                *key,
                Some((*field).to_string()),
                format!("is also {other}: each status needs its own RECEIVE field"),
            ));
        }
    }
}

/// `[rsi.status]` against the controller's RECEIVE list, as the endpoint looks
/// the fields up: each must be declared, and none may be the correction, `Stop`
/// or `EStr` (the gateway writes those itself).
fn serve_status(cx: &Context<'_>, f: &mut Findings) {
    let Some(rsi) = cx.rsi else {
        return;
    };
    let recv = rsi.receive_layout();
    let correction = crate::rsi::correction::resolve(&recv, &cx.config.rsi.correction_element)
        .map(|c| c.slots)
        .ok();
    let own = [recv.slot("Stop", None), recv.slot("EStr", None)];
    // The suggestion for a missing field: the next free output channels, one each,
    // BOOL for the flags and LONG for the stop code (as the shipped status XML).
    let mut next_channel = 1 + rsi
        .receive
        .iter()
        .filter_map(|e| match e.index {
            crate::rsi::layout::Index::Channel(c) => Some(u32::from(c)),
            crate::rsi::layout::Index::Internal => None,
        })
        .max()
        .unwrap_or(0);
    for (key, field) in cx.config.rsi.status.fields() {
        let Some(field) = field else { continue };
        match recv.slot_named(field) {
            None => {
                let ty = if key.ends_with("stop_code") {
                    "LONG"
                } else {
                    "BOOL"
                };
                f.push(Finding::refuse(
                    key,
                    Some(field.to_string()),
                    format!(
                        "not in the RECEIVE list of {} (declare it there, e.g. <ELEMENT TAG=\"{field}\" TYPE=\"{ty}\" INDX=\"{next_channel}\" HOLDON=\"1\"/>, and link its output in the robot's RSI context)",
                        rsi.origin
                    ),
                ));
                next_channel += 1;
            }
            Some(slot) => {
                let taken =
                    correction.is_some_and(|c| c.contains(&slot)) || own.contains(&Some(slot));
                if taken {
                    f.push(Finding::refuse(
                        key,
                        Some(field.to_string()),
                        "is a field the gateway writes itself (the correction, Stop or EStr): give the status its own RECEIVE field",
                    ));
                }
            }
        }
    }
}

/// The telegram fields the law reads its setpoint, switch and reset from (and
/// per-axis mode its selection and targets) must be in the controller's SEND
/// list, exactly as the endpoint looks them up, each in its own field.
fn serve_fields(cx: &Context<'_>, f: &mut Findings) {
    let Some(rsi) = cx.rsi else {
        return;
    };
    let send = rsi.send_layout();
    let c = &cx.config.control;
    let mut sources: Vec<(String, &String)> = [
        ("control.setpoint_source", &c.setpoint_source),
        ("control.enable_source", &c.enable_source),
        ("control.reset_source", &c.reset_source),
        ("control.selection_source", &c.selection_source),
    ]
    .into_iter()
    .filter_map(|(key, source)| source.as_ref().map(|s| (key.to_string(), s)))
    .collect();
    sources.extend(
        c.target_sources
            .iter()
            .map(|(axis, field)| (format!("control.target_sources.{axis}"), field)),
    );
    for (i, (key, field)) in sources.iter().enumerate() {
        if let Some((other, _)) = sources.iter().take(i).find(|(_, s)| *s == *field) {
            f.push(Finding::refuse(
                key.clone(),
                Some((*field).clone()),
                format!("is also {other}: each needs its own field"),
            ));
        }
    }
    for (key, field) in &sources {
        if send.slot_named(field).is_none() {
            f.push(Finding::refuse(
                key.clone(),
                Some((*field).clone()),
                format!(
                    "not in the SEND list of {} (a field such as Tech.C11 that the controller sends)",
                    rsi.origin
                ),
            ));
        }
    }
}

/// The recording directory `serve` would write into: it must be (or become,
/// under an existing writable directory) a writable directory. Checked
/// without creating anything; `serve` creates it before READY.
fn serve_record_dir(cx: &Context<'_>, f: &mut Findings) {
    if !cx.serving {
        return;
    }
    let Some(dir) = &cx.config.record.dir else {
        return;
    };
    let value = Some(dir.display().to_string());
    if dir.as_os_str().is_empty() {
        f.push(Finding::refuse(
            "record.dir",
            value,
            "is empty (a directory, or --no-record)",
        ));
        return;
    }
    let existing = existing_ancestor(dir);
    let why = if !existing.is_dir() {
        Some(format!("{} is not a directory", existing.display()))
    } else {
        crate::platform::fs::probe_writable(existing)
            .err()
            .map(|e| format!("{}: {e}", existing.display()))
    };
    if let Some(why) = why {
        f.push(Finding::refuse(
            "record.dir",
            value,
            format!("cannot be written: {why}"),
        ));
    }
}

/// `dir` itself, or the nearest ancestor that exists (`serve` creates the rest).
fn existing_ancestor(dir: &Path) -> &Path {
    let mut existing = dir;
    while !existing.exists() {
        match existing.parent() {
            Some(p) if !p.as_os_str().is_empty() => existing = p,
            _ => return Path::new("."),
        }
    }
    existing
}

/// `record.min_free_space`: the filesystem `serve` would record on has at
/// least that much free (for a non-root writer) at start.
fn serve_record_space(cx: &Context<'_>, f: &mut Findings) {
    let min = cx.config.record.min_free_space;
    let Some(dir) = cx.config.record.dir.as_deref() else {
        return;
    };
    if !cx.serving || min == 0 || dir.as_os_str().is_empty() {
        return;
    }
    let existing = existing_ancestor(dir);
    let why = match crate::platform::sys::available_bytes(existing) {
        Ok(free) if free >= min => return,
        // The amount free is not printed: it changes from one call to the
        // next, and check-config must print what serve prints.
        Ok(_) => format!(
            "is more than the filesystem of {} has free (`df -B1 {0}`): free space, \
             lower it (0 = no check) or --no-record",
            existing.display()
        ),
        Err(e) => format!(
            "the free space of {} cannot be read: {e}",
            existing.display()
        ),
    };
    f.push(Finding::refuse(
        "record.min_free_space",
        Some(min.to_string()),
        why,
    ));
}

/// What `serve` refuses as no limit at all (analysis and lockstep tests may
/// lift the limits; a gateway facing a robot may not), and a configured
/// setpoint outside the range a telegram's must keep.
fn serve_limit_bounds(cx: &Context<'_>, f: &mut Findings) {
    if !cx.serving {
        return;
    }
    let c = &cx.config.control;
    let l = &c.limits;
    for (key, v, hi, unit) in [
        (
            "control.limits.max_correction",
            l.max_correction,
            500.0,
            "mm",
        ),
        ("control.limits.max_rate", l.max_rate, 1000.0, "mm/s"),
        ("control.limits.max_rotation", l.max_rotation, 90.0, "deg"),
        (
            "control.limits.max_rotation_rate",
            l.max_rotation_rate,
            360.0,
            "deg/s",
        ),
        ("control.limits.max_force", l.max_force, 50_000.0, "N"),
    ] {
        if v > hi {
            f.push(Finding::refuse(
                key,
                Some(crate::units::number(v)),
                format!(
                    "must be ≤ {} {unit}: a larger limit is no limit for a robot",
                    crate::units::number(hi)
                ),
            ));
        }
    }
    if c.law == LawKind::None {
        return;
    }
    let (key, bound_key) = match c.law {
        LawKind::Stiffness => (
            "control.stiffness.position",
            "control.limits.max_correction",
        ),
        LawKind::Damping => ("control.damping.velocity", "control.limits.max_rate"),
        LawKind::Impedance => (
            "control.impedance.position",
            "control.limits.max_correction",
        ),
        LawKind::ExplicitP => ("control.explicit_p.force", "control.limits.max_force"),
        LawKind::ExplicitI | LawKind::None => {
            ("control.explicit_i.force", "control.limits.max_force")
        }
    };
    let sp = c.default_setpoint();
    let bound = c.setpoint_bound();
    if sp.abs() > bound {
        f.push(Finding::refuse(
            key,
            Some(crate::units::number(sp)),
            format!(
                "must be within ±{} ({bound_key}): the range a telegram's setpoint must keep",
                crate::units::number(bound)
            ),
        ));
    }
}

/// `rsi.state_file`: its directory must exist and be writable (the file is
/// created at start); `""` is allowed and warned about (every start on a fixed
/// port is then fail-stop).
fn serve_state_file(cx: &Context<'_>, f: &mut Findings) {
    if !cx.serving {
        return;
    }
    let Some(path) = &cx.config.rsi.state_file else {
        return;
    };
    let value = Some(path.display().to_string());
    if path.as_os_str().is_empty() {
        f.push(Finding::warn(
            "rsi.state_file",
            value,
            "is empty: no restart-state record, so a restart cannot resume a running session and every start on a fixed port is fail-stop (nothing answered until the controller is silent for the restart gap)",
        ));
        return;
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    use std::os::unix::fs::MetadataExt;
    let existing = std::fs::symlink_metadata(path).ok();
    let why = if !dir.is_dir() {
        Some(format!("{} is not an existing directory", dir.display()))
    } else if existing
        .as_ref()
        .is_some_and(|m| m.file_type().is_symlink())
    {
        Some(format!(
            "{} is a symbolic link (never followed)",
            path.display()
        ))
    } else if existing.as_ref().is_some_and(|m| !m.is_file()) {
        Some(format!("{} is not a regular file", path.display()))
    } else if existing.as_ref().is_some_and(|m| m.mode() & 0o022 != 0) {
        Some(format!(
            "{} is writable by group or others (chmod 600 it)",
            path.display()
        ))
    } else {
        crate::platform::fs::probe_writable(dir)
            .err()
            .map(|e| format!("{}: {e}", dir.display()))
    };
    let shared_dir =
        std::fs::metadata(dir).is_ok_and(|m| m.mode() & 0o002 != 0 && m.mode() & 0o1000 == 0);
    if why.is_none() && shared_dir {
        f.push(Finding::warn(
            "rsi.state_file",
            value.clone(),
            format!(
                "{} is writable by everyone without the sticky bit: anyone could remove the record, and the next restart could not know a session was running",
                dir.display()
            ),
        ));
    }
    if let Some(why) = why {
        f.push(Finding::refuse(
            "rsi.state_file",
            value,
            format!("cannot be created: {why} (a file on a tmpfs, e.g. /run/forcegate/cell.state)"),
        ));
    }
}

fn serve_controller(cx: &Context<'_>, f: &mut Findings) {
    let (Some(rsi), true) = (cx.rsi, cx.serving) else {
        return;
    };
    let c = cx.config;
    if force_law(c) && !rsi.receive.iter().any(|e| e.tag == "Stop") {
        let law = c.control.law.name();
        let why = format!(
            "the controller's RECEIVE list ({}) has no Stop element, so the gateway cannot stop RSI for control.law = {law} (max_force, max_hold)",
            rsi.origin
        );
        if c.rsi.require_stop {
            f.push(Finding::refuse(
                "rsi.require_stop",
                Some("true".into()),
                why,
            ));
        } else {
            f.push(
                Finding::warn(
                    "rsi.require_stop",
                    Some("false".into()),
                    format!("{why}; add <ELEMENT TAG=\"Stop\" TYPE=\"BOOL\" …/> to RECEIVE, or set rsi.require_stop = true to refuse"),
                )
                .sourced(Source::Xml {
                    path: rsi.origin.clone(),
                    line: None,
                }),
            );
        }
    }
}

fn serve_sensor(cx: &Context<'_>, f: &mut Findings) {
    let c = cx.config;
    if cx.serving
        && force_law(c)
        && c.sensor.address.is_none()
        && c.sensor.virtual_environment.is_none()
    {
        f.push(Finding::refuse(
            "control.law",
            Some(c.control.law.name().into()),
            "needs a force sensor: set sensor.address or pass --sensor (or commission against a virtual surface: --virtual-environment FILE)",
        ));
    }
    if let (Some(v), Some(a)) = (&c.sensor.virtual_environment, c.sensor.address) {
        f.push(Finding::refuse(
            "sensor.virtual_environment",
            Some(v.display().to_string()),
            format!(
                "cannot be used together with sensor.address = {a} (the config's [sensor] address or --sensor): the virtual environment replaces the F/T sensor; remove one of them"
            ),
        ));
    }
    if c.sensor
        .virtual_environment
        .as_ref()
        .is_some_and(|p| p.as_os_str().is_empty())
    {
        f.push(Finding::refuse(
            "sensor.virtual_environment",
            Some("\"\"".into()),
            "must name a file with an [environment] table (or be left out)",
        ));
    }
    // The sensor is a device of its own: its address cannot be ours.
    let listen = c.rsi.listen.or_else(|| {
        cx.rsi
            .map(|r| SocketAddr::new(std::net::IpAddr::V4(r.ip), r.port))
            .filter(|a| a.port() != 0)
    });
    if let (true, Some(sensor), Some(listen)) = (cx.serving, c.sensor.address, listen)
        && sensor.port() == listen.port()
        // A wildcard listen is ours on every address of this PC; a sensor on
        // another host (its factory 192.168.1.1:49152) shares only the port number.
        && (sensor.ip() == listen.ip() || (listen.ip().is_unspecified() && sensor.ip().is_loopback()))
    {
        f.push(Finding::refuse(
            "sensor.address",
            Some(sensor.to_string()),
            format!("is the gateway's own RSI address ({listen}): the sensor's RDT address (port 49152 on the sensor)"),
        ));
    }
}

/// A force law answers only its controller: with no `rsi.allow` list the first
/// sender would be trusted, which `--latch-first` has to say explicitly.
fn serve_allow(cx: &Context<'_>, f: &mut Findings) {
    let c = cx.config;
    if cx.serving && force_law(c) && c.rsi.allow.is_empty() && !c.rsi.latch_first {
        f.push(
            Finding::refuse(
                "rsi.allow",
                Some("[]".into()),
                "a force law needs the controller's IP (rsi.allow or --allow IP), or --latch-first to trust the first sender",
            ),
        );
    }
}

/// IPv4-mapped IPv6 as IPv4.
fn canonical(ip: IpAddr) -> IpAddr {
    match ip {
        IpAddr::V6(v6) => v6.to_ipv4_mapped().map_or(ip, IpAddr::V4),
        v4 => v4,
    }
}

/// A listen address the allowed controller can reach: a loopback listen
/// (`rsi.listen` / `--listen`, else the XML's `IP_NUMBER`) only ever hears
/// senders on this machine, so a non-loopback `rsi.allow` entry would never
/// get an answer — on the robot that shows only as an ERX timeout. Refused,
/// naming the line to change.
fn serve_reachable(cx: &Context<'_>, f: &mut Findings) {
    let (Some(rsi), true) = (cx.rsi, cx.serving) else {
        return;
    };
    let c = cx.config;
    let listen = c
        .rsi
        .listen
        .unwrap_or_else(|| SocketAddr::new(IpAddr::V4(rsi.ip), rsi.port));
    if !crate::platform::fs::is_local_ip(listen.ip()) {
        // Not refused: check-config may run before the cell network is up.
        f.push(Finding::warn(
            "rsi.listen",
            Some(listen.to_string()),
            "is not an address of this PC (now): serve could not bind it; give this PC that address on the robot network, or listen on 0.0.0.0",
        ));
    }
    if !canonical(listen.ip()).is_loopback() {
        return;
    }
    let remote: Vec<String> = c
        .rsi
        .allow
        .iter()
        .filter(|ip| !canonical(**ip).is_loopback())
        .map(ToString::to_string)
        .collect();
    if remote.is_empty() {
        return;
    }
    let port = listen.port();
    let controllers = remote.join(", ");
    let why = format!(
        "the gateway would listen on loopback only, where the controller at {controllers} (rsi.allow) can never reach it (on the robot: an ERX timeout)"
    );
    if c.rsi.listen.is_some() {
        f.push(Finding::refuse(
            "rsi.listen",
            Some(listen.to_string()),
            format!(
                "{why}: listen on the cell PC's address on the robot network, or on all of them (--listen 0.0.0.0:{port} or rsi.listen = \"0.0.0.0:{port}\")"
            ),
        ));
    } else {
        f.push(
            Finding::refuse(
                "rsi.listen",
                Some(format!("{listen} (IP_NUMBER)")),
                format!(
                    "{why}: set IP_NUMBER on this line to the cell PC's address on the robot network, or pass --listen 0.0.0.0:{port} (rsi.listen = \"0.0.0.0:{port}\")"
                ),
            )
            .sourced(Source::Xml {
                path: rsi.origin.clone(),
                line: Some(rsi.ip_line),
            }),
        );
    }
}

/// A force law is served only with a force limit: `control.limits.max_force`
/// = 0 (off, the default) would let a runaway press on without a stop.
fn serve_force_limit(cx: &Context<'_>, f: &mut Findings) {
    let c = cx.config;
    if cx.serving && force_law(c) && c.control.limits.max_force == 0.0 {
        f.push(Finding::refuse(
            "control.limits.max_force",
            Some("0".into()),
            format!(
                "is off, and control.law = {} is a force law: set control.limits.max_force to the largest force (N) the tool, sensor and part may take — above it the gateway stops RSI (the shipped configs use 1000)",
                c.control.law.name()
            ),
        ));
    }
}

/// Cycle settings that disagree with each other or with the controller:
/// warnings (the gateway runs, but its late count or pre-flight is off).
fn serve_cycle(cx: &Context<'_>, f: &mut Findings) {
    let r = &cx.config.rsi;
    let fmt = crate::units::duration::format;
    if r.late_after >= r.cycle {
        f.push(Finding::warn(
            "rsi.late_after",
            Some(fmt(r.late_after)),
            format!(
                "is not shorter than rsi.cycle = {}: a reply that late has already missed the next telegram, yet is not counted late; set rsi.late_after below the cycle (KR C2: 10ms of 12ms)",
                fmt(r.cycle)
            ),
        ));
    }
    let cell = cx.config.cell.cycle;
    if (cell - r.cycle.as_secs_f64()).abs() > 1e-9 {
        f.push(Finding::warn(
            "rsi.cycle",
            Some(fmt(r.cycle)),
            format!(
                "differs from cell.cycle = {}: the pre-flight (forcegate analyze) models the law at the cell's cycle, not the one served; set cell.cycle = \"{}\" (or rsi.cycle to the controller's)",
                crate::units::duration::format_seconds(cell),
                fmt(r.cycle)
            ),
        ));
    }
    if let Some(rsi) = cx.rsi
        && rsi.is_krc2()
        && r.cycle != 12 * MS
    {
        f.push(
            Finding::warn(
                "rsi.cycle",
                Some(fmt(r.cycle)),
                format!(
                    "the controller XML {} is a KR C2 one (RSI 2.x: PROTOCOL / UNIT), and a KR C2 runs RSI at 12ms only: set rsi.cycle = \"12ms\", or use a KR C4/C5 XML",
                    rsi.origin
                ),
            ),
        );
    }
}

/// The same pre-flight as `forcegate analyze`: an unstable law on `[cell]`
/// is refused unless `preflight.allow_unstable` (`--allow-unstable`).
fn serve_preflight(cx: &Context<'_>, f: &mut Findings) {
    let c = cx.config;
    if !(cx.serving && force_law(c)) {
        return;
    }
    let p = match crate::analysis::report::analyze(&c.control, &c.cell) {
        Ok(p) => p,
        Err(e) => {
            // A law whose stability cannot be shown is not served as if it
            // had been (a dead time of 3100 ms on a 12 ms cycle is beyond
            // what the analysis models): the same rule as an unstable one.
            let why = format!(
                "the pre-flight cannot analyse the law on [cell]: {}",
                crate::error_chain(&e)
            );
            if c.preflight.allow_unstable {
                f.push(Finding::warn(
                    "cell.dead_time",
                    None,
                    format!("{why} (served anyway: --allow-unstable)"),
                ));
            } else {
                f.push(Finding::refuse(
                    "cell.dead_time",
                    None,
                    format!("{why} (--allow-unstable serves it anyway)"),
                ));
            }
            return;
        }
    };
    if p.stable_discrete {
        return;
    }
    let cell = &p.cell;
    let mut why = format!(
        "the pre-flight finds the law unstable on [cell] (c_E = {} N/mm, T_Rob = {}, T_d = {}): largest pole |z| = {}",
        crate::units::number(cell.c_e),
        crate::units::duration::format_seconds(cell.t_rob),
        crate::units::duration::format_seconds(cell.t_d),
        crate::units::fixed(p.spectral_radius, 4)
    );
    let critical = p.critical.iter().find(|k| k.value.is_some());
    if let Some(k) = critical {
        let side = match k.direction {
            crate::analysis::critical::Side::StableAbove => "stable above",
            crate::analysis::critical::Side::StableBelow => "stable below",
        };
        let bound = k.value.unwrap_or(f64::NAN);
        why.push_str(&format!(
            "; {} = {} {} is {side} {bound:.4} {}",
            k.name, k.current, k.unit, k.unit
        ));
    }
    let key = critical.map_or("control.law", |k| k.name);
    let value = critical.map(|k| k.current.to_string());
    if c.preflight.allow_unstable {
        f.push(Finding::warn(
            key,
            value,
            format!("{why} (served anyway: --allow-unstable)"),
        ));
    } else {
        f.push(Finding::refuse(
            key,
            value,
            format!(
                "{why} (forcegate analyze shows the details; --allow-unstable serves it anyway)"
            ),
        ));
    }
}

/// What a strict XML 1.0 parser would reject in the controller's Ethernet
/// config (forcegate reads it, the controller or another tool may not): a
/// warning with the file and line, so the user learns it before the robot does.
fn serve_strict_xml(cx: &Context<'_>, f: &mut Findings) {
    let Some(rsi) = cx.rsi else {
        return;
    };
    for w in &rsi.warnings {
        f.push(
            Finding::warn(
                "rsi.ethernet_config",
                None,
                format!("a strict XML 1.0 parser rejects this: {}", w.issue),
            )
            .sourced(Source::Xml {
                path: w.origin.clone(),
                line: Some(w.line),
            }),
        );
    }
}

/// Resolves the file-relative paths of a loaded gateway config.
pub(super) fn resolve_paths(loaded: &mut Loaded<GatewayConfig>) {
    let mut e: Option<PathBuf> = loaded.value.rsi.ethernet_config.take();
    // An empty value stays empty (refused by its check), not the file's directory.
    if let Some(p) = e.as_mut().filter(|p| !p.as_os_str().is_empty()) {
        loaded.resolve("rsi.ethernet_config", p);
    }
    loaded.value.rsi.ethernet_config = e;
    let mut d: Option<PathBuf> = loaded.value.record.dir.take();
    if let Some(p) = d.as_mut() {
        loaded.resolve("record.dir", p);
    }
    loaded.value.record.dir = d;
    let mut st: Option<PathBuf> = loaded.value.rsi.state_file.take();
    // `""` (no file) stays empty.
    if let Some(p) = st.as_mut().filter(|p| !p.as_os_str().is_empty()) {
        loaded.resolve("rsi.state_file", p);
    }
    loaded.value.rsi.state_file = st;
    let mut v: Option<PathBuf> = loaded.value.sensor.virtual_environment.take();
    if let Some(p) = v.as_mut().filter(|p| !p.as_os_str().is_empty()) {
        loaded.resolve("sensor.virtual_environment", p);
    }
    loaded.value.sensor.virtual_environment = v;
    loaded.value.sensor.processing.contact_direction = loaded.value.control.contact_direction;
}
