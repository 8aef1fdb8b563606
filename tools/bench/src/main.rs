//! forcegate-bench: loopback round-trip time and CPU time per telegram of
//! `forcegate serve` (one or more gateway binaries) against a bare blocking
//! UDP echo, **in the same run, interleaved**: every cycle the same KR C2
//! telegram (IPOC + 12 each cycle) goes to every target in turn (the order
//! rotates each cycle), paced by absolute-deadline sleeps
//! (`clock_nanosleep(TIMER_ABSTIME)`) at 12 ms or 4 ms, or back to back.
//!
//! Absolute times on a shared VM vary from run to run; the claims are the
//! ratios gateway / echo (and old / new) measured in one run.
//!
//! Run `forcegate-bench --help` for the options; `tools/bench.sh` builds
//! everything and runs the standard table.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::fs;
use std::io::{self, Read as _};
use std::net::{SocketAddr, UdpSocket};
use std::os::unix::process::CommandExt as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

use serde_json::{Value, json};

/// The real KR C2 telegram (RIst, RSol, AIPos, ASPos, Delay, Tech) the
/// gateway's own tests parse.
const TELEGRAM: &str = include_str!("../../../src/rsi/fixtures/rob_krc2_full.xml");

/// IPOC advance per cycle (the KR C2's millisecond counter at 12 ms).
const IPOC_STEP: u64 = 12;

/// Longest wait for one reply before it counts as lost.
const REPLY_TIMEOUT: Duration = Duration::from_millis(200);

const USAGE: &str = "\
forcegate-bench: forcegate serve vs a bare UDP echo over loopback, interleaved in one run

USAGE:
    forcegate-bench [OPTIONS] --gateway NAME=PATH [--gateway NAME=PATH ...]
    forcegate-bench echo [--listen ADDR]      (the bare echo; started by the bench itself)

OPTIONS:
    --gateway NAME=PATH   a forcegate binary to benchmark (repeatable: old and new in one run)
    --cycles N            measured telegrams per target and mode (default 5000)
    --warmup N            telegrams per target before measuring (default 100)
    --modes LIST          comma-separated: 12ms, 4ms, b2b (or any Nms / Nus period) [12ms,4ms,b2b]
    --fifo off|on|both    gateway SCHED_FIFO via [rsi.realtime] fifo_priority 0 / 80;
                          both = both variants as separate targets in the same run (default off)
    --fifo-priority P     the priority used for 'on' (default 80)
    --lock-memory on|off  [rsi.realtime] lock_memory of the gateway (default on)
    --config FILE         base gateway config (default rsi_configs/gateway/none.toml)
    --gateway-cpu N       pin the gateway processes to CPU N (sched_setaffinity before exec)
    --echo-cpu N          pin the echo to CPU N
    --client-cpu N        pin the bench's client thread to CPU N
    --client-fifo P       run the client thread at SCHED_FIFO P (default: normal)
    --json FILE           also write the results as one JSON document (- for stdout)
    --record NAME         run the gateway NAME with recording on (`--record DIR`, a temp
                          directory) instead of --no-record (repeatable; e.g. the same
                          binary twice, --gateway off=P --gateway rec=P --record rec)
    --gateway-set K=V     pass `--set K=V` to every gateway (repeatable). Back to back
                          (b2b) outruns the controller clock a real RSI run has: give
                          builds that check it `--gateway-set rsi.clock_check=false`
    --keep                keep the temporary configs and gateway logs
    -h, --help            this text
";

#[derive(Debug, Clone)]
struct Options {
    gateways: Vec<(String, PathBuf)>,
    cycles: usize,
    warmup: usize,
    modes: Vec<Mode>,
    fifo: Vec<u32>,
    lock_memory: bool,
    config: PathBuf,
    gateway_cpu: Option<usize>,
    echo_cpu: Option<usize>,
    client_cpu: Option<usize>,
    client_fifo: Option<i32>,
    json: Option<String>,
    keep: bool,
    record: Vec<String>,
    gateway_set: Vec<String>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Mode {
    Period(Duration),
    BackToBack,
}

impl Mode {
    fn name(&self) -> String {
        match self {
            Mode::BackToBack => "b2b".into(),
            Mode::Period(d) if d.subsec_nanos() % 1_000_000 == 0 => format!("{}ms", d.as_millis()),
            Mode::Period(d) => format!("{}us", d.as_micros()),
        }
    }

    fn parse(s: &str) -> Result<Mode, String> {
        let s = s.trim();
        if s == "b2b" || s == "back-to-back" {
            return Ok(Mode::BackToBack);
        }
        let (num, unit) = if let Some(n) = s.strip_suffix("ms") {
            (n, 1_000_000)
        } else if let Some(n) = s.strip_suffix("us") {
            (n, 1_000)
        } else {
            return Err(format!("mode {s:?}: expected b2b, Nms or Nus"));
        };
        let n: u64 = num
            .parse()
            .map_err(|_| format!("mode {s:?}: {num:?} is not a whole number"))?;
        if n == 0 {
            return Err(format!("mode {s:?}: the period must be positive"));
        }
        Ok(Mode::Period(Duration::from_nanos(n * unit)))
    }
}

fn parse_args(args: &[String]) -> Result<Options, String> {
    let mut o = Options {
        gateways: Vec::new(),
        cycles: 5000,
        warmup: 100,
        modes: vec![
            Mode::Period(Duration::from_millis(12)),
            Mode::Period(Duration::from_millis(4)),
            Mode::BackToBack,
        ],
        fifo: vec![0],
        lock_memory: true,
        config: PathBuf::from("rsi_configs/gateway/none.toml"),
        gateway_cpu: None,
        echo_cpu: None,
        client_cpu: None,
        client_fifo: None,
        json: None,
        keep: false,
        record: Vec::new(),
        gateway_set: Vec::new(),
    };
    let mut fifo_mode = "off".to_string();
    let mut fifo_priority = 80u32;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let mut value = |name: &str| {
            it.next()
                .cloned()
                .ok_or_else(|| format!("{name} needs a value"))
        };
        let num = |name: &str, v: String| -> Result<usize, String> {
            v.parse()
                .map_err(|_| format!("{name} {v:?}: not a whole number"))
        };
        match a.as_str() {
            "-h" | "--help" => return Err(String::new()),
            "--gateway" => {
                let v = value(a)?;
                let (name, path) = v
                    .split_once('=')
                    .ok_or_else(|| format!("--gateway {v:?}: expected NAME=PATH"))?;
                let path = PathBuf::from(path);
                if !path.is_file() {
                    return Err(format!(
                        "--gateway {name}: {} is not a file (build it first: cargo build --release --bin forcegate)",
                        path.display()
                    ));
                }
                o.gateways.push((name.to_string(), path));
            }
            "--cycles" => o.cycles = num(a, value(a)?)?.max(1),
            "--warmup" => o.warmup = num(a, value(a)?)?,
            "--modes" => {
                o.modes = value(a)?
                    .split(',')
                    .map(Mode::parse)
                    .collect::<Result<_, _>>()?
            }
            "--fifo" => fifo_mode = value(a)?,
            "--fifo-priority" => {
                fifo_priority = u32::try_from(num(a, value(a)?)?).map_err(|e| e.to_string())?
            }
            "--lock-memory" => {
                o.lock_memory = match value(a)?.as_str() {
                    "on" | "true" | "1" => true,
                    "off" | "false" | "0" => false,
                    v => return Err(format!("--lock-memory {v:?}: expected on or off")),
                }
            }
            "--config" => o.config = PathBuf::from(value(a)?),
            "--gateway-cpu" => o.gateway_cpu = Some(num(a, value(a)?)?),
            "--echo-cpu" => o.echo_cpu = Some(num(a, value(a)?)?),
            "--client-cpu" => o.client_cpu = Some(num(a, value(a)?)?),
            "--client-fifo" => {
                o.client_fifo = Some(i32::try_from(num(a, value(a)?)?).map_err(|e| e.to_string())?)
            }
            "--json" => o.json = Some(value(a)?),
            "--keep" => o.keep = true,
            "--record" => o.record.push(value(a)?),
            "--gateway-set" => o.gateway_set.push(value(a)?),
            other => return Err(format!("unknown argument {other:?}")),
        }
    }
    o.fifo = match fifo_mode.as_str() {
        "off" => vec![0],
        "on" => vec![fifo_priority],
        "both" => vec![0, fifo_priority],
        v => return Err(format!("--fifo {v:?}: expected off, on or both")),
    };
    if o.gateways.is_empty() {
        return Err("at least one --gateway NAME=PATH is needed".into());
    }
    if !o.config.is_file() {
        return Err(format!(
            "--config {}: not a file (run from the repository root or pass --config)",
            o.config.display()
        ));
    }
    Ok(o)
}

// ---------------------------------------------------------------- clock, OS

fn now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid timespec to write into.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until the CLOCK_MONOTONIC deadline (absolute, so no drift).
fn sleep_until(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: valid timespec; no remainder is needed with TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if rc != libc::EINTR {
            return;
        }
    }
}

fn pin_current(cpu: usize) -> io::Result<()> {
    // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU_SET stays in bounds
    // for cpu < CPU_SETSIZE, checked first.
    unsafe {
        if cpu >= libc::CPU_SETSIZE as usize {
            return Err(io::Error::other(format!("CPU {cpu} out of range")));
        }
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
            return Err(io::Error::last_os_error());
        }
    }
    Ok(())
}

fn set_fifo_current(priority: i32) -> io::Result<()> {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: valid sched_param.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } != 0 {
        return Err(io::Error::last_os_error());
    }
    Ok(())
}

fn pinned(cmd: &mut Command, cpu: Option<usize>) {
    if let Some(cpu) = cpu {
        // SAFETY: sched_setaffinity is async-signal-safe; nothing else runs
        // between fork and exec.
        unsafe {
            cmd.pre_exec(move || pin_current(cpu));
        }
    }
}

/// On-CPU time of all threads of `pid`, ns (schedstat: exact, not ticks).
fn cpu_ns(pid: u32) -> u64 {
    let Ok(tasks) = fs::read_dir(format!("/proc/{pid}/task")) else {
        return 0;
    };
    tasks
        .flatten()
        .filter_map(|t| fs::read_to_string(t.path().join("schedstat")).ok())
        .filter_map(|s| s.split_whitespace().next()?.parse::<u64>().ok())
        .sum()
}

/// (utime, stime) of `pid` from /proc/<pid>/stat, in clock ticks.
fn stat_user_system(pid: u32) -> (u64, u64) {
    let Ok(s) = fs::read_to_string(format!("/proc/{pid}/stat")) else {
        return (0, 0);
    };
    // Fields after the ")" of comm: state is field 3, utime 14, stime 15.
    let rest = s.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = rest.split_whitespace().collect();
    let get = |i: usize| {
        f.get(i - 3)
            .and_then(|v| v.parse::<u64>().ok())
            .unwrap_or(0)
    };
    (get(14), get(15))
}

/// Migrations and context switches of all threads of `pid` (from
/// /proc/<pid>/task/*/sched): where the scheduler put the threads.
fn sched_counts(pid: u32) -> (u64, u64, u64) {
    let Ok(tasks) = fs::read_dir(format!("/proc/{pid}/task")) else {
        return (0, 0, 0);
    };
    let mut total = (0, 0, 0);
    for t in tasks.flatten() {
        let text = fs::read_to_string(t.path().join("sched")).unwrap_or_default();
        for line in text.lines() {
            let mut kv = line.splitn(2, ':');
            let (Some(k), Some(v)) = (kv.next(), kv.next()) else {
                continue;
            };
            let v: u64 = v.trim().parse().unwrap_or(0);
            match k.trim() {
                "se.nr_migrations" => total.0 += v,
                "nr_voluntary_switches" => total.1 += v,
                "nr_involuntary_switches" => total.2 += v,
                _ => {}
            }
        }
    }
    total
}

/// Voluntary context switches (the times a thread went to sleep, so its
/// wake-ups) and on-CPU ns of each thread of `pid`, summed by thread name (`comm`).
fn wakeups_by_thread(pid: u32) -> BTreeMap<String, (u64, u64)> {
    let mut by = BTreeMap::new();
    let Ok(tasks) = fs::read_dir(format!("/proc/{pid}/task")) else {
        return by;
    };
    for t in tasks.flatten() {
        let comm = fs::read_to_string(t.path().join("comm")).unwrap_or_default();
        let status = fs::read_to_string(t.path().join("status")).unwrap_or_default();
        let n = status
            .lines()
            .find_map(|l| l.strip_prefix("voluntary_ctxt_switches:"))
            .and_then(|v| v.trim().parse::<u64>().ok())
            .unwrap_or(0);
        let cpu = fs::read_to_string(t.path().join("schedstat"))
            .ok()
            .and_then(|s| s.split_whitespace().next()?.parse::<u64>().ok())
            .unwrap_or(0);
        let e = by.entry(comm.trim().to_string()).or_insert((0, 0));
        e.0 += n;
        e.1 += cpu;
    }
    by
}

fn clock_ticks_per_s() -> u64 {
    // SAFETY: sysconf has no memory-safety preconditions.
    let t = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    if t > 0 { t as u64 } else { 100 }
}

/// The scheduling policy of the thread named `rsi-cycle` (the gateway's cycle thread).
fn cycle_thread_policy(pid: u32) -> Option<String> {
    for t in fs::read_dir(format!("/proc/{pid}/task")).ok()?.flatten() {
        let comm = fs::read_to_string(t.path().join("comm")).unwrap_or_default();
        if comm.trim() == "rsi-cycle" {
            let tid: i32 = t.file_name().to_str()?.parse().ok()?;
            // SAFETY: plain syscall on a thread id.
            let policy = unsafe { libc::sched_getscheduler(tid) };
            let mut param = libc::sched_param { sched_priority: 0 };
            // SAFETY: valid out-pointer.
            unsafe { libc::sched_getparam(tid, &mut param) };
            return Some(match policy {
                libc::SCHED_FIFO => format!("FIFO {}", param.sched_priority),
                libc::SCHED_RR => format!("RR {}", param.sched_priority),
                libc::SCHED_OTHER => "OTHER".into(),
                p => format!("policy {p}"),
            });
        }
    }
    None
}

fn loadavg() -> String {
    fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_default()
}

fn free_udp_port() -> io::Result<u16> {
    Ok(UdpSocket::bind("127.0.0.1:0")?.local_addr()?.port())
}

// ---------------------------------------------------------------- the echo

/// The bare echo: blocking `recv_from` / `send_to`, nothing else.
fn echo_main(args: &[String]) -> ExitCode {
    let listen = match args {
        [flag, a] if flag == "--listen" => a.clone(),
        [] => "127.0.0.1:0".into(),
        _ => {
            eprintln!("usage: forcegate-bench echo [--listen ADDR]");
            return ExitCode::from(2);
        }
    };
    let socket = match UdpSocket::bind(&listen) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("forcegate-bench echo: cannot bind {listen}: {e}");
            return ExitCode::FAILURE;
        }
    };
    match socket.local_addr() {
        Ok(a) => println!("{a}"),
        Err(e) => {
            eprintln!("forcegate-bench echo: {e}");
            return ExitCode::FAILURE;
        }
    }
    let mut buf = vec![0u8; 65536];
    loop {
        match socket.recv_from(&mut buf) {
            Ok((n, from)) => {
                let _ = socket.send_to(&buf[..n], from);
            }
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(_) => {}
        }
    }
}

// ---------------------------------------------------------------- targets

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Echo,
    Gateway,
}

struct Target {
    name: String,
    kind: Kind,
    child: Child,
    socket: UdpSocket,
    config: Option<PathBuf>,
    log: Option<PathBuf>,
    fifo: u32,
}

impl Target {
    fn pid(&self) -> u32 {
        self.child.id()
    }
}

impl Drop for Target {
    /// A target the bench gives up on (an error in another one, say) does not
    /// outlive it; one stopped and reaped already is left alone.
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

fn client_socket(to: SocketAddr) -> io::Result<UdpSocket> {
    let s = UdpSocket::bind("127.0.0.1:0")?;
    s.connect(to)?;
    s.set_read_timeout(Some(REPLY_TIMEOUT))?;
    Ok(s)
}

fn spawn_echo(opts: &Options) -> Result<Target, String> {
    let exe = std::env::current_exe().map_err(|e| format!("current_exe: {e}"))?;
    let mut cmd = Command::new(exe);
    cmd.args(["echo", "--listen", "127.0.0.1:0"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit());
    pinned(&mut cmd, opts.echo_cpu);
    let mut child = cmd.spawn().map_err(|e| format!("starting the echo: {e}"))?;
    let mut line = Vec::new();
    let mut out = child.stdout.take().ok_or("echo: no stdout")?;
    let mut byte = [0u8; 1];
    while out.read(&mut byte).map_err(|e| format!("echo: {e}"))? == 1 && byte[0] != b'\n' {
        line.push(byte[0]);
    }
    let addr: SocketAddr = String::from_utf8_lossy(&line)
        .trim()
        .parse()
        .map_err(|_| format!("echo printed {:?}, not its address", line))?;
    Ok(Target {
        name: "echo".into(),
        kind: Kind::Echo,
        child,
        socket: client_socket(addr).map_err(|e| format!("echo socket: {e}"))?,
        config: None,
        log: None,
        fifo: 0,
    })
}

/// The base config with `[rsi.realtime]` replaced and the controller config
/// made absolute (the variant lives in the temp dir).
fn config_variant(base: &Path, fifo: u32, lock_memory: bool) -> Result<String, String> {
    let text = fs::read_to_string(base).map_err(|e| format!("reading {}: {e}", base.display()))?;
    let dir = base
        .parent()
        .unwrap_or(Path::new("."))
        .canonicalize()
        .map_err(|e| format!("{}: {e}", base.display()))?;
    let mut out = String::new();
    let mut section = String::new();
    let mut wrote_rt = false;
    let realtime = format!("fifo_priority = {fifo}\nlock_memory = {lock_memory}\n");
    for line in text.lines() {
        let t = line.trim();
        if t.starts_with('[') {
            if section == "[rsi.realtime]" && !wrote_rt {
                out.push_str(&realtime);
                wrote_rt = true;
            }
            section = t.to_string();
        }
        if section == "[rsi.realtime]"
            && (t.starts_with("fifo_priority") || t.starts_with("lock_memory"))
        {
            continue;
        }
        if let Some(v) = t.strip_prefix("ethernet_config") {
            let path = v
                .trim_start()
                .trim_start_matches('=')
                .trim()
                .trim_matches('"');
            let abs = dir.join(path);
            let _ = writeln!(out, "ethernet_config = {:?}", abs.display().to_string());
            continue;
        }
        out.push_str(line);
        out.push('\n');
    }
    if !wrote_rt {
        if section != "[rsi.realtime]" {
            out.push_str("\n[rsi.realtime]\n");
        }
        out.push_str(&realtime);
    }
    Ok(out)
}

fn spawn_gateway(
    opts: &Options,
    name: &str,
    bin: &Path,
    fifo: u32,
    tmp: &Path,
    tag: &str,
) -> Result<Target, String> {
    let config = tmp.join(format!("{tag}.toml"));
    fs::write(
        &config,
        config_variant(&opts.config, fifo, opts.lock_memory)?,
    )
    .map_err(|e| format!("writing {}: {e}", config.display()))?;
    let log = tmp.join(format!("{tag}.stderr"));
    let port = free_udp_port().map_err(|e| format!("free port: {e}"))?;
    let listen = format!("127.0.0.1:{port}");
    let mut cmd = Command::new(bin);
    // `--json`: the report at exit as one JSON document (the default is a table).
    cmd.arg("serve")
        .arg("--config")
        .arg(&config)
        .args(["--listen", &listen, "--json"]);
    if opts
        .record
        .iter()
        .any(|r| r == name.trim_end_matches("+fifo"))
    {
        let dir = tmp.join(format!("{tag}-recordings"));
        cmd.arg("--record").arg(dir);
    } else {
        cmd.arg("--no-record");
    }
    for kv in &opts.gateway_set {
        cmd.arg("--set").arg(kv);
    }
    cmd.stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(fs::File::create(&log).map_err(|e| format!("{}: {e}", log.display()))?);
    pinned(&mut cmd, opts.gateway_cpu);
    let child = cmd
        .spawn()
        .map_err(|e| format!("starting {}: {e}", bin.display()))?;
    let addr: SocketAddr = listen.parse().map_err(|e| format!("{listen}: {e}"))?;
    Ok(Target {
        name: name.to_string(),
        kind: Kind::Gateway,
        child,
        socket: client_socket(addr).map_err(|e| format!("client socket: {e}"))?,
        config: Some(config),
        log: Some(log),
        fifo,
    })
}

/// SIGINT, then the JSON report the gateway prints on stdout.
fn stop_gateway(mut t: Target, keep: bool) -> Result<Value, String> {
    // SAFETY: signalling our own child by its pid.
    unsafe { libc::kill(t.pid() as i32, libc::SIGINT) };
    let started = Instant::now();
    loop {
        match t.child.try_wait() {
            Ok(Some(_)) => break,
            Ok(None) if started.elapsed() > Duration::from_secs(5) => {
                let _ = t.child.kill();
                let _ = t.child.wait();
                return Err(format!("{}: did not stop within 5 s of SIGINT", t.name));
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(20)),
            Err(e) => return Err(format!("{}: {e}", t.name)),
        }
    }
    let mut out = String::new();
    if let Some(mut s) = t.child.stdout.take() {
        let _ = s.read_to_string(&mut out);
    }
    let log = t
        .log
        .as_ref()
        .and_then(|l| fs::read_to_string(l).ok())
        .unwrap_or_default();
    if !keep {
        for p in [&t.config, &t.log].into_iter().flatten() {
            let _ = fs::remove_file(p);
        }
    }
    let start = out.find('{').unwrap_or(0);
    serde_json::from_str(out.get(start..).unwrap_or_default()).map_err(|e| {
        format!(
            "{}: no JSON report on stdout ({e}); stderr:\n{}",
            t.name,
            log.trim_end()
        )
    })
}

// ---------------------------------------------------------------- measuring

struct Telegram {
    head: Vec<u8>,
    tail: Vec<u8>,
    ipoc: u64,
    buf: Vec<u8>,
}

impl Telegram {
    fn new() -> Result<Self, String> {
        let (head, rest) = TELEGRAM
            .split_once("<IPOC>")
            .ok_or("fixture without <IPOC>")?;
        let (ipoc, tail) = rest
            .split_once("</IPOC>")
            .ok_or("fixture without </IPOC>")?;
        Ok(Self {
            head: format!("{head}<IPOC>").into_bytes(),
            tail: format!("</IPOC>{tail}").into_bytes(),
            ipoc: ipoc.trim().parse().map_err(|_| "fixture IPOC")?,
            buf: Vec::with_capacity(1024),
        })
    }

    /// The next telegram (IPOC advanced by [`IPOC_STEP`]).
    fn advance(&mut self) {
        self.ipoc += IPOC_STEP;
        self.buf.clear();
        self.buf.extend_from_slice(&self.head);
        self.buf.extend_from_slice(self.ipoc.to_string().as_bytes());
        self.buf.extend_from_slice(&self.tail);
    }
}

/// Whether `reply` answers the telegram with IPOC `ipoc` (echo: the same bytes).
fn answers(kind: Kind, request: &[u8], reply: &[u8], ipoc: u64) -> bool {
    match kind {
        Kind::Echo => reply == request,
        Kind::Gateway => {
            let text = String::from_utf8_lossy(reply);
            text.split_once("<IPOC>")
                .and_then(|(_, r)| r.split_once("</IPOC>"))
                .and_then(|(d, _)| d.trim().parse::<u64>().ok())
                == Some(ipoc)
        }
    }
}

#[derive(Default)]
struct Samples {
    rtt_ns: Vec<u64>,
    lost: u64,
    cpu_ns: u64,
    ticks: u64,
    user_ticks: u64,
    /// Migrations, voluntary and involuntary switches of the target's threads.
    sched: (u64, u64, u64),
    /// Wake-ups (voluntary switches) and on-CPU ns by thread name.
    wakeups: BTreeMap<String, (u64, u64)>,
}

/// What is read from /proc before and after a mode.
#[derive(Default, Clone)]
struct Proc {
    cpu_ns: u64,
    user: u64,
    system: u64,
    sched: (u64, u64, u64),
    wakeups: BTreeMap<String, (u64, u64)>,
}

impl Proc {
    fn read(pid: u32) -> Self {
        let (user, system) = stat_user_system(pid);
        Proc {
            cpu_ns: cpu_ns(pid),
            user,
            system,
            sched: sched_counts(pid),
            wakeups: wakeups_by_thread(pid),
        }
    }
}

/// One round trip: `Some(rtt)` or `None` (timeout / error); a late reply to
/// an earlier telegram is read and skipped.
fn round_trip(t: &Target, tg: &Telegram, rx: &mut [u8]) -> Option<u64> {
    let t0 = now_ns();
    if t.socket.send(&tg.buf).is_err() {
        // ECONNREFUSED from an earlier ICMP: try once more.
        t.socket.send(&tg.buf).ok()?;
    }
    loop {
        let n = t.socket.recv(rx).ok()?;
        let t1 = now_ns();
        if answers(t.kind, &tg.buf, &rx[..n], tg.ipoc) {
            return Some(t1 - t0);
        }
        if t1 - t0 > REPLY_TIMEOUT.as_nanos() as u64 {
            return None;
        }
    }
}

/// Waits until the gateway answers (it binds after start-up).
fn wait_ready(t: &Target, tg: &mut Telegram, rx: &mut [u8]) -> Result<(), String> {
    let started = Instant::now();
    while started.elapsed() < Duration::from_secs(10) {
        tg.advance();
        if round_trip(t, tg, rx).is_some() {
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    Err(format!("{}: no reply within 10 s of start", t.name))
}

fn run_mode(opts: &Options, mode: Mode, targets: &[&Target], tg: &mut Telegram) -> Vec<Samples> {
    let n = targets.len();
    let mut samples: Vec<Samples> = (0..n)
        .map(|_| Samples {
            rtt_ns: Vec::with_capacity(opts.cycles),
            ..Samples::default()
        })
        .collect();
    let mut rx = vec![0u8; 65536];
    let mut before = vec![Proc::default(); n];
    let period = match mode {
        Mode::Period(d) => Some(d.as_nanos() as u64),
        Mode::BackToBack => None,
    };
    let mut deadline = now_ns();
    for c in 0..opts.warmup + opts.cycles {
        if c == opts.warmup {
            for (b, t) in before.iter_mut().zip(targets) {
                *b = Proc::read(t.pid());
            }
        }
        tg.advance();
        if let Some(p) = period {
            deadline += p;
            let now = now_ns();
            while deadline + p < now {
                deadline += p; // fell behind (a stall): skip, do not burst
            }
            sleep_until(deadline);
        }
        for k in 0..n {
            let i = (c + k) % n;
            let rtt = round_trip(targets[i], tg, &mut rx);
            if c >= opts.warmup {
                match rtt {
                    Some(ns) => samples[i].rtt_ns.push(ns),
                    None => samples[i].lost += 1,
                }
            }
        }
    }
    for ((s, b), t) in samples.iter_mut().zip(&before).zip(targets) {
        let a = Proc::read(t.pid());
        s.cpu_ns = a.cpu_ns.saturating_sub(b.cpu_ns);
        s.user_ticks = a.user.saturating_sub(b.user);
        s.ticks = s.user_ticks + a.system.saturating_sub(b.system);
        s.sched = (
            a.sched.0.saturating_sub(b.sched.0),
            a.sched.1.saturating_sub(b.sched.1),
            a.sched.2.saturating_sub(b.sched.2),
        );
        s.wakeups = a
            .wakeups
            .iter()
            .map(|(k, v)| {
                let was = b.wakeups.get(k).copied().unwrap_or((0, 0));
                (
                    k.clone(),
                    (v.0.saturating_sub(was.0), v.1.saturating_sub(was.1)),
                )
            })
            .collect();
    }
    samples
}

fn percentile(sorted: &[u64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let rank = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[rank - 1] as f64 / 1000.0
}

fn summary(s: &mut Samples, telegrams: usize, hz: u64) -> Value {
    s.rtt_ns.sort_unstable();
    let r = &s.rtt_ns;
    let mean = if r.is_empty() {
        f64::NAN
    } else {
        r.iter().sum::<u64>() as f64 / r.len() as f64 / 1000.0
    };
    json!({
        "replies": r.len(),
        "lost": s.lost,
        "p50_us": percentile(r, 0.50),
        "p99_us": percentile(r, 0.99),
        "p999_us": percentile(r, 0.999),
        "max_us": percentile(r, 1.0),
        "mean_us": mean,
        "cpu_us_per_telegram": s.cpu_ns as f64 / 1000.0 / telegrams as f64,
        "cpu_us_per_telegram_stat": s.ticks as f64 * 1e6 / hz as f64 / telegrams as f64,
        "user_share": if s.ticks > 0 { s.user_ticks as f64 / s.ticks as f64 } else { f64::NAN },
        "migrations_per_telegram": s.sched.0 as f64 / telegrams as f64,
        "switches_per_telegram": (s.sched.1 + s.sched.2) as f64 / telegrams as f64,
        "involuntary_switches": s.sched.2,
        "wakeups_per_telegram": s.sched.1 as f64 / telegrams as f64,
        "wakeups_per_telegram_by_thread": s
            .wakeups
            .iter()
            .map(|(k, v)| (k.clone(), json!(v.0 as f64 / telegrams as f64)))
            .collect::<serde_json::Map<String, Value>>(),
        "cpu_us_per_telegram_by_thread": s
            .wakeups
            .iter()
            .map(|(k, v)| (k.clone(), json!(v.1 as f64 / 1000.0 / telegrams as f64)))
            .collect::<serde_json::Map<String, Value>>(),
    })
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

fn print_mode(mode: &Value, err: bool) {
    let out = |line: String| {
        if err {
            eprintln!("{line}");
        } else {
            println!("{line}");
        }
    };
    out(format!(
        "\n== {} ({} telegrams per target; load {} -> {}; client migrations per round trip {:.3})",
        mode["mode"].as_str().unwrap_or(""),
        mode["cycles"],
        mode["load_before"].as_str().unwrap_or(""),
        mode["load_after"].as_str().unwrap_or(""),
        f(&mode["client_migrations_per_round_trip"]),
    ));
    out(format!(
        "{:<14} {:>7} {:>5} {:>8} {:>8} {:>8} {:>8} {:>9} {:>5}   {:>24}  {:>6} {:>5} {:>6} {:>7}",
        "target",
        "replies",
        "lost",
        "p50 µs",
        "p99 µs",
        "p99.9 µs",
        "max µs",
        "CPU µs/tg",
        "late",
        "ratio p50/p99/p99.9/max",
        "CPU ×",
        "usr%",
        "mig/tg",
        "wake/tg"
    ));
    let targets = mode["targets"].as_array().cloned().unwrap_or_default();
    for t in &targets {
        let ratio = |k: &str| f(&t["vs_echo"][k]);
        out(format!(
            "{:<14} {:>7} {:>5} {:>8.1} {:>8.1} {:>8.1} {:>8.1} {:>9.2} {:>5}   {:>24}  {:>6} {:>5.0} {:>6.3} {:>7.3}",
            t["name"].as_str().unwrap_or(""),
            t["replies"].as_u64().unwrap_or(0),
            t["lost"].as_u64().unwrap_or(0),
            f(&t["p50_us"]),
            f(&t["p99_us"]),
            f(&t["p999_us"]),
            f(&t["max_us"]),
            f(&t["cpu_us_per_telegram"]),
            t["late"].as_u64().map_or("-".into(), |l| l.to_string()),
            if t["name"] == "echo" {
                "-".into()
            } else {
                format!(
                    "{:.2}/{:.2}/{:.2}/{:.2}",
                    ratio("p50"),
                    ratio("p99"),
                    ratio("p999"),
                    ratio("max")
                )
            },
            if t["name"] == "echo" {
                "-".into()
            } else {
                format!("{:.2}", ratio("cpu"))
            },
            100.0 * f(&t["user_share"]),
            f(&t["migrations_per_telegram"]),
            f(&t["wakeups_per_telegram"]),
        ));
    }
    // Where the wake-ups and the CPU are: per thread name (the echo has one thread).
    for t in &targets {
        if let (Some(by), Some(cpu)) = (
            t["wakeups_per_telegram_by_thread"].as_object(),
            t["cpu_us_per_telegram_by_thread"].as_object(),
        ) {
            let parts: Vec<String> = by
                .iter()
                .map(|(k, v)| format!("{k} {:.3} ({:.1} µs)", f(v), f(&cpu[k])))
                .collect();
            out(format!(
                "  wake-ups (CPU) per telegram, {}: {}",
                t["name"].as_str().unwrap_or(""),
                parts.join(", ")
            ));
        }
    }
}

fn machine() -> Value {
    let read = |p: &str| fs::read_to_string(p).map(|s| s.trim().to_string()).ok();
    json!({
        "nproc": std::thread::available_parallelism().map(|n| n.get()).unwrap_or(0),
        "kernel": read("/proc/sys/kernel/osrelease"),
        "sched_rt_runtime_us": read("/proc/sys/kernel/sched_rt_runtime_us"),
        "sched_rt_period_us": read("/proc/sys/kernel/sched_rt_period_us"),
        "cpuidle_driver": read("/sys/devices/system/cpu/cpuidle/current_driver"),
        "guest_halt_poll_ns": read("/sys/module/haltpoll/parameters/guest_halt_poll_ns"),
    })
}

fn run(opts: &Options) -> Result<Value, String> {
    if let Some(cpu) = opts.client_cpu {
        pin_current(cpu).map_err(|e| format!("--client-cpu {cpu}: {e}"))?;
    }
    if let Some(p) = opts.client_fifo {
        set_fifo_current(p).map_err(|e| format!("--client-fifo {p}: {e}"))?;
    }
    let tmp = std::env::temp_dir().join(format!("forcegate-bench-{}", std::process::id()));
    fs::create_dir_all(&tmp).map_err(|e| format!("{}: {e}", tmp.display()))?;
    let hz = clock_ticks_per_s();
    let mut echo = spawn_echo(opts)?;
    let mut tg = Telegram::new()?;
    let mut rx = vec![0u8; 65536];
    let mut modes = Vec::new();
    let result = (|| -> Result<(), String> {
        for &mode in &opts.modes {
            // Fresh gateways per mode: their session, late count and
            // turnaround summary then belong to this mode alone.
            let mut gateways = Vec::new();
            for (name, bin) in &opts.gateways {
                for &fifo in &opts.fifo {
                    let label = if fifo > 0 {
                        format!("{name}+fifo")
                    } else {
                        name.clone()
                    };
                    let tag = format!("{}-{label}", mode.name()).replace('+', "-");
                    gateways.push(spawn_gateway(opts, &label, bin, fifo, &tmp, &tag)?);
                }
            }
            for g in &gateways {
                wait_ready(g, &mut tg, &mut rx)?;
            }
            let policies: Vec<Option<String>> = gateways
                .iter()
                .map(|g| cycle_thread_policy(g.pid()))
                .collect();
            let gateways_n = gateways.len();
            let mut targets: Vec<&Target> = vec![&echo];
            targets.extend(gateways.iter());
            let load_before = loadavg();
            let client_before = Proc::read(std::process::id());
            eprintln!(
                "forcegate-bench: {} x {} telegrams to {} (load {load_before})",
                mode.name(),
                opts.cycles,
                targets
                    .iter()
                    .map(|t| t.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
            let mut samples = run_mode(opts, mode, &targets, &mut tg);
            let load_after = loadavg();
            let client_after = Proc::read(std::process::id());
            let mut rows: Vec<Value> = targets
                .iter()
                .zip(samples.iter_mut())
                .map(|(t, s)| {
                    let mut v = summary(s, opts.cycles, hz);
                    v["name"] = json!(t.name);
                    v["fifo_priority"] = json!(t.fifo);
                    v
                })
                .collect();
            drop(targets);
            for ((g, row), policy) in gateways
                .into_iter()
                .zip(rows.iter_mut().skip(1))
                .zip(policies)
            {
                let name = g.name.clone();
                let report = stop_gateway(g, opts.keep)?;
                row["cycle_thread_policy"] = json!(policy);
                row["late"] = report["session"]["late"].clone();
                row["answered"] = report["session"]["answered"].clone();
                row["gateway_turnaround"] = report["turnaround"].clone();
                row["warnings"] = report["warnings"].clone();
                if let Some(w) = report["warnings"].as_array().filter(|w| !w.is_empty()) {
                    eprintln!("forcegate-bench: {name}: {w:?}");
                }
            }
            let echo_row = rows[0].clone();
            for row in rows.iter_mut().skip(1) {
                let r = |k: &str| f(&row[k]) / f(&echo_row[k]);
                row["vs_echo"] = json!({
                    "p50": r("p50_us"), "p99": r("p99_us"), "p999": r("p999_us"),
                    "max": r("max_us"), "cpu": r("cpu_us_per_telegram"),
                });
            }
            let v = json!({
                "mode": mode.name(),
                "cycles": opts.cycles,
                "load_before": load_before,
                "load_after": load_after,
                "client_migrations_per_round_trip": (client_after.sched.0 - client_before.sched.0) as f64
                    / (opts.cycles * (gateways_n + 1)) as f64,
                "targets": rows,
            });
            print_mode(&v, opts.json.as_deref() == Some("-"));
            modes.push(v);
        }
        Ok(())
    })();
    let _ = echo.child.kill();
    let _ = echo.child.wait();
    if !opts.keep {
        let _ = fs::remove_dir_all(&tmp);
    }
    result?;
    Ok(json!({
        "machine": machine(),
        "options": {
            "gateways": opts.gateways.iter().map(|(n, p)| json!({"name": n, "path": p})).collect::<Vec<_>>(),
            "cycles": opts.cycles,
            "warmup": opts.warmup,
            "fifo_priorities": opts.fifo,
            "lock_memory": opts.lock_memory,
            "config": opts.config,
            "gateway_cpu": opts.gateway_cpu,
            "echo_cpu": opts.echo_cpu,
            "client_cpu": opts.client_cpu,
            "client_fifo": opts.client_fifo,
            "telegram_bytes": TELEGRAM.len(),
            "ipoc_step": IPOC_STEP,
        },
        "modes": modes,
    }))
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().is_some_and(|a| a == "echo") {
        return echo_main(&args[1..]);
    }
    let opts = match parse_args(&args) {
        Ok(o) => o,
        Err(e) if e.is_empty() => {
            print!("{USAGE}");
            return ExitCode::SUCCESS;
        }
        Err(e) => {
            eprintln!("forcegate-bench: {e}\n\n{USAGE}");
            return ExitCode::from(2);
        }
    };
    match run(&opts) {
        Ok(v) => {
            if let Some(path) = &opts.json {
                let text = serde_json::to_string_pretty(&v).unwrap_or_default();
                if path == "-" {
                    println!("{text}");
                } else if let Err(e) = fs::write(path, text + "\n") {
                    eprintln!("forcegate-bench: writing {path}: {e}");
                    return ExitCode::FAILURE;
                }
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("forcegate-bench: {e}");
            ExitCode::FAILURE
        }
    }
}
