//! The `forcegate` command line: parses the arguments and dispatches to the
//! commands in `cli/`, each of which owns its `Args` struct.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod cli;

#[derive(Parser)]
#[command(
    name = "forcegate",
    version,
    about = "Force-control gateway between a KUKA RSI controller and an ATI Net F/T sensor"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the gateway: answer the controller's RSI telegrams every cycle.
    ///
    /// A force law first waits for its sensor to stream, up to `sensor.startup_wait`
    /// (default 5min; a line every 10 s; e.g. --set sensor.startup_wait=30s), so the
    /// sensor or `forcegate ft-emulator` may be started after `serve`; past it, exit 2.
    /// At exit the session report is printed as a table on stdout (--json: JSON).
    /// With --virtual-environment FILE there is no sensor (and no wait): every cycle's
    /// force is computed from the telegram's RIst against FILE's [environment].
    ///
    /// Crash and restart: on a fixed port the session state is kept in a
    /// memory-mapped file (`rsi.state_file`; default
    /// $RUNTIME_DIRECTORY/forcegate-udp-PORT.state, else /dev/shm/…; check-config
    /// names it; one per gateway: a file another running gateway holds is not used,
    /// that start is fail-stop). A restart within the
    /// restart gap (1.2 s at 12 ms) resumes a running session with the correction in
    /// force; any other start answers nothing until the controller has been silent
    /// for the gap (fail-stop). docs/operations.md, "Crash and restart".
    Serve(cli::serve::ServeArgs),
    /// Run gateway, mock KR C2 and sensor emulator over loopback with the embedded default.
    Demo(cli::demo::DemoArgs),
    /// Mock KR C2: send the telegrams a KR C2 would and move a simulated robot.
    MockKrc(cli::mock_krc::MockKrcArgs),
    /// ATI Net F/T RDT emulator (UDP).
    FtEmulator(cli::sensor::FtEmulatorArgs),
    /// Read a real or emulated sensor and print samples and stream health.
    FtProbe(cli::sensor::FtProbeArgs),
    /// Mock KR C2 + sensor emulator sharing one simulated world, against a gateway.
    ///
    /// sim plays only the robot and the sensor: the law that runs is the gateway's, from
    /// the config the gateway was started with. The scenario's [control] and --set
    /// control.* are ignored (a warning says so); only control.contact_direction (the
    /// world's pressing direction) is used. `experiment --config FILE SCENARIO` runs your
    /// gateway config on the scenario in lockstep.
    Sim(cli::sim::SimArgs),
    /// Lockstep simulation of a scenario with the gateway's own cycle, with metrics.
    ///
    /// The law is the scenario's [control], or with --config FILE your gateway config's
    /// (its law, limits, [cell], sensor processing). Lockstep answers every telegram at
    /// once and samples the sensor at the cycle's instant, with no network or scheduling
    /// delay, so its numbers differ from a live run (`serve` + `sim`, or the robot), which
    /// has real latency and OS jitter.
    Experiment(cli::experiment::ExperimentArgs),
    /// Pre-flight stability analysis of a config's law on its `[cell]` (exit 1 if unstable).
    Analyze(cli::analyze::AnalyzeArgs),
    /// Validate a config exactly as `serve` would (exit 1 where it would refuse) and
    /// print the effective values with their sources.
    CheckConfig(cli::check_config::CheckConfigArgs),
    /// Metrics and health of recorded runs (MCAP), also of files a crash cut short.
    Report(cli::report::ReportCmdArgs),
    /// Commissioning move: fit the robot's T_Rob and T_d (eq. 9) and print a `[cell]` snippet.
    Identify(cli::identify::IdentifyArgs),
    /// Tool load: mass, centre of gravity and sensor bias from a few held orientations,
    /// printed with σ and as a `[sensor.processing]` snippet.
    IdentifyPayload(cli::identify_payload::IdentifyPayloadArgs),
}

fn main() -> ExitCode {
    forcegate::platform::sys::default_sigpipe();
    let result = match Cli::parse().command {
        Command::Serve(a) => cli::serve::run(a),
        Command::Demo(a) => cli::demo::run(a),
        Command::MockKrc(a) => cli::mock_krc::run(a),
        Command::FtEmulator(a) => cli::sensor::emulator(a),
        Command::FtProbe(a) => cli::sensor::probe(a),
        Command::Sim(a) => cli::sim::run(a),
        Command::Experiment(a) => cli::experiment::run(a),
        Command::Analyze(a) => cli::analyze::run(a),
        Command::CheckConfig(a) => cli::check_config::run(a),
        Command::Report(a) => cli::report::run(a),
        Command::Identify(a) => cli::identify::run_cmd(a),
        Command::IdentifyPayload(a) => cli::identify_payload::run(a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("{}", cli::error_line(&e));
            ExitCode::from(2)
        }
    }
}
