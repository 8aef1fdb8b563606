//! `serve`'s final report as a person reads it: one table of what the run counted
//! (the JSON document, `serve --json`, carries every counter). A counter that was not
//! measured says "n/a", never 0.

use std::fmt::Write as _;

use forcegate::gateway::server::ServeReport;

/// The table, one `label  value` row a line, under a title line. `virtual_env`:
/// the `--virtual-environment` file, named in the sensor row (there was no F/T sensor).
pub fn table(r: &ServeReport, virtual_env: Option<&std::path::Path>) -> String {
    let mut out = String::new();
    let mut row = |label: &str, value: String| {
        let _ = writeln!(out, "  {label:<34} {value}");
    };
    let c = r.counters();
    let (s, e) = (&r.session, &r.endpoint);
    row(
        "controller",
        match (r.controller, r.peer) {
            (_, Some(p)) => p.to_string(),
            (Some(ip), None) => ip.to_string(),
            (None, None) => "none (no session began)".into(),
        },
    );
    row(
        "telegrams received / answered",
        format!("{} / {}", c.telegrams, c.answered),
    );
    row(
        "late replies",
        if c.answered == 0 {
            "n/a (nothing answered)".into()
        } else {
            format!(
                "{} ({:.2} %)",
                c.late,
                100.0 * c.late as f64 / c.answered as f64
            )
        },
    );
    row(
        "gaps (missed telegrams)",
        format!("{} ({})", c.gaps, c.missed),
    );
    row(
        "duplicates / stale / suspect",
        format!("{} / {} / {}", c.duplicates, c.stale, s.suspect),
    );
    row(
        "session restarts / resumed",
        format!("{} / {}", c.restarts, c.resumed),
    );
    let t = &r.turnaround;
    row(
        "turnaround p50 / p99 / max",
        if t.count == 0 {
            "n/a (no reply sent)".into()
        } else {
            format!(
                "{:.1} / {:.1} / {:.1} µs ({} replies)",
                t.p50_us, t.p99_us, t.max_us, t.count
            )
        },
    );
    row(
        "invalid / oversize / strangers",
        format!("{} / {} / {}", c.invalid, e.oversize, c.strangers),
    );
    row(
        "provisional / step-limited replies",
        format!("{} / {}", e.provisional, e.step_limited),
    );
    row("send errors", e.send_errors.to_string());
    row(
        "setpoints / tasks refused",
        format!("{} / {}", c.setpoints_refused, c.tasks_refused),
    );
    row("fail-stop telegrams", c.fail_stop.to_string());
    if let Some(tcp) = &r.tcp {
        row(
            "TCP connections / refused / lost",
            format!(
                "{} / {} / {}",
                tcp.connections, tcp.refused, tcp.disconnects
            ),
        );
    }
    match &r.sensor {
        Some(h) => {
            row(
                "sensor samples / lost",
                format!(
                    "{} / {} ({:.0} Hz at the end)",
                    h.received, h.lost, h.rate_hz
                ),
            );
            row(
                "sensor status warnings / errors",
                format!("{} / {}", h.status_warnings, h.status_errors),
            );
            row(
                "sensor reconnects / restarts",
                format!("{} / {}", h.reconnects, h.stream_restarts),
            );
        }
        None => row(
            "sensor",
            match virtual_env {
                Some(f) => format!("virtual environment {} (no F/T sensor)", f.display()),
                None => "n/a (no sensor used)".into(),
            },
        ),
    }
    row("last correction (mm, deg)", pose(&r.last_correction));
    row(
        "last actual pose (mm, deg)",
        r.last_pose
            .as_ref()
            .map_or("n/a (no telegram)".into(), pose),
    );
    row(
        "pre-flight",
        match r.preflight_stable {
            Some(true) => "stable".into(),
            Some(false) => "UNSTABLE (served with --allow-unstable)".into(),
            None => "n/a (not analysed)".into(),
        },
    );
    if let Some(c) = &r.cell_estimate {
        let v = |x: Option<forcegate::ident::Estimated>, scale: f64, unit: &str| {
            x.map_or("not identified".into(), |x| {
                format!("{:.1} ± {:.1} {unit}", x.value * scale, x.std * scale)
            })
        };
        row(
            "identified T_Rob, T_d, c_E",
            format!(
                "{}, {}, {}",
                v(c.time_constant, 1e3, "ms"),
                v(c.dead_time, 1e3, "ms"),
                v(c.stiffness, 1.0, "N/mm")
            ),
        );
    }
    match &r.recording {
        Some(rec) => {
            row(
                "recording",
                format!(
                    "{} files, {} bytes, {} cycles, {} samples, {} events",
                    rec.files.len(),
                    rec.bytes,
                    rec.cycles,
                    rec.samples,
                    rec.events
                ),
            );
            let d = &rec.dropped;
            if d.cycles + d.samples + d.events > 0 {
                row(
                    "recorder drops",
                    format!(
                        "{} cycle records, {} samples, {} events",
                        d.cycles, d.samples, d.events
                    ),
                );
            }
            if let Some(why) = &rec.failed {
                row("recording FAILED", why.clone());
            }
            for f in &rec.files {
                row("file", f.display().to_string());
            }
        }
        None => row("recording", "off (no record.dir)".into()),
    }
    if let Some(l) = &r.live {
        row(
            "live view",
            format!(
                "{} messages published, {} lost to full rings",
                l.published, l.ring_dropped
            ),
        );
    }
    if r.events_dropped > 0 {
        row("events dropped", r.events_dropped.to_string());
    }
    if let Some(err) = &r.last_error {
        row("last rejected telegram", err.clone());
    }
    for w in &r.warnings {
        row("warning", w.clone());
    }
    format!("forcegate serve — session report (serve --json: every counter as JSON)\n{out}")
}

fn pose(p: &[f64; 6]) -> String {
    format!(
        "X {:.3}  Y {:.3}  Z {:.3}  A {:.2}  B {:.2}  C {:.2}",
        p[0], p[1], p[2], p[3], p[4], p[5]
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_empty_run_says_na_not_zero() {
        let t = table(&ServeReport::default(), None);
        assert!(t.contains("none (no session began)"), "{t}");
        assert!(t.contains("late replies                       n/a"), "{t}");
        assert!(t.contains("turnaround p50 / p99 / max         n/a"), "{t}");
        assert!(t.contains("sensor                             n/a"), "{t}");
        assert!(!t.contains("0.0 / 0.0"), "{t}");
        assert!(!t.contains('{'), "a table, not JSON: {t}");
        // Under --virtual-environment the sensor row names the file.
        let t = table(
            &ServeReport::default(),
            Some(std::path::Path::new("wall_82.toml")),
        );
        assert!(
            t.contains("sensor                             virtual environment wall_82.toml (no F/T sensor)"),
            "{t}"
        );
    }

    #[test]
    fn a_served_run_shows_its_numbers() {
        let mut r = ServeReport::default();
        r.session.telegrams = 200;
        r.session.answered = 200;
        r.session.late = 1;
        r.endpoint.setpoints_refused = 3;
        r.endpoint.tasks_refused = 5;
        r.endpoint.fail_stop = 4;
        r.endpoint.resumed = 1;
        r.turnaround.count = 200;
        r.turnaround.p50_us = 41.25;
        r.turnaround.p99_us = 90.0;
        r.turnaround.max_us = 120.0;
        r.controller = Some("192.168.1.10".parse().unwrap());
        r.last_pose = Some([500.0, 0.0, 800.0, 0.0, 0.0, 180.0]);
        let t = table(&r, None);
        assert!(t.contains("200 / 200"), "{t}");
        assert!(t.contains("1 (0.50 %)"), "{t}");
        assert!(
            t.contains("setpoints / tasks refused          3 / 5"),
            "{t}"
        );
        assert!(t.contains("fail-stop telegrams                4"), "{t}");
        assert!(
            t.contains("session restarts / resumed         0 / 1"),
            "{t}"
        );
        assert!(t.contains("41.2 / 90.0 / 120.0 µs (200 replies)"), "{t}");
        assert!(t.contains("192.168.1.10"), "{t}");
        assert!(t.contains("Z 800.000"), "{t}");
        assert!(t.lines().count() < 30, "{t}");
    }
}
