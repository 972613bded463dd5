//! The `trolley` command line: the subcommands and their dispatch to `cmd/`.

use crate::cmd::{
    bench, calibrate, config, demo, echo, export, hz, link, pacmod_decode, plot, record, replay,
    sim, topics, tune, vn300_decode,
};
use crate::context::Context;
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use trolley_bus::process;
use trolley_config::TrolleyConfig;

/// trolley — localization for a drive-by-wire golf cart (VN-300 + PacMOD over iceoryx2).
#[derive(Parser, Debug)]
#[command(name = "trolley", version, about, propagate_version = true)]
struct Cli {
    /// TOML configuration (every key optional; see deploy/config/).
    #[arg(long, global = true, value_name = "FILE")]
    config: Option<PathBuf>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Print each sample of a topic as one JSON line.
    Echo(echo::Args),
    /// Measure a topic's rate, period statistics and sample age, once a second.
    Hz(hz::Args),
    /// List the services that exist, with publisher and subscriber counts.
    Topics(topics::Args),
    /// VN-300 tools.
    #[command(subcommand)]
    Vn300(Vn300Command),
    /// PacMOD tools.
    #[command(subcommand)]
    Pacmod(PacmodCommand),
    /// Run the whole pipeline against the simulated golf cart and compare with the truth.
    Demo(demo::DemoArgs),
    /// The simulated golf cart on the real wire formats (pty + unix CAN socket).
    Sim(sim::SimArgs),
    /// Calibrate the vehicle model from recorded captures.
    #[command(subcommand)]
    Calibrate(CalibrateCommand),
    /// Run the estimator over recorded captures (offline, deterministic).
    Replay(replay::ReplayArgs),
    /// Write recorded captures as MCAP (Foxglove schemas and the raw inputs, or ROS 2 CDR).
    Export(export::ExportArgs),
    /// Fit the estimator's noise parameters to a recorded drive (no truth needed).
    Tune(tune::TuneArgs),
    /// Run a trolley service (trolley-vn300, trolley-pacmod, trolley-estimator) in this process.
    #[command(hide = true, trailing_var_arg = true)]
    Exec {
        /// Service name.
        service: String,
        /// Its arguments.
        #[arg(allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// The demo's pose consumer.
    #[command(hide = true, name = "demo-consumer")]
    DemoConsumer(demo::ConsumerArgs),
    /// Record the live bus (inputs and pose instants) for `trolley replay --record`.
    Record(record::RecordArgs),
    /// Plot a poses.csv (with the truth and the sensors when given) as a PNG map.
    Plot(plot::PlotArgs),
    /// Benchmarks across the real processes.
    #[command(subcommand)]
    Bench(BenchCommand),
    /// The bus across hosts: iceoryx2's Zenoh link set up for this domain.
    #[command(subcommand)]
    Link(LinkCommand),
    /// The configuration's key table (units, ranges, defaults, docs; the values of --config).
    #[command(subcommand)]
    Config(ConfigCommand),
    /// The single-hop publisher of `trolley bench pipeline`.
    #[command(hide = true, name = "bench-hop")]
    BenchHop(bench::HopArgs),
}

#[derive(Subcommand, Debug)]
enum ConfigCommand {
    /// Every estimator and vehicle key: unit, range, default, doc, and the value of --config.
    Keys(config::KeysArgs),
}

#[derive(Subcommand, Debug)]
enum BenchCommand {
    /// End-to-end latency driver → estimator → consumer, the iceoryx2 single hop, CPU and RSS.
    Pipeline(bench::PipelineArgs),
}

#[derive(Subcommand, Debug)]
enum LinkCommand {
    /// Print (or --out) the link's iceoryx2 configuration for this domain.
    Config(link::ConfigArgs),
    /// Start the link for this domain (exec): allow list, wake sources, iceoryx2 configuration.
    Run(link::RunArgs),
}

#[derive(Subcommand, Debug)]
enum CalibrateCommand {
    /// Steering ratio, steering-wheel offset and report latency (exit 3 when the data cannot tell).
    Steering(calibrate::SteeringArgs),
    /// Gyro bias, accelerometer bias and scale/misalignment (exit 3 when the data cannot tell).
    Imu(calibrate::ImuArgs),
    /// The mounts, the wheel-speed scale and latency, the steering map, from a drive with
    /// turns (exit 3 when the drive tells nothing).
    Vehicle(calibrate::VehicleArgs),
}

#[derive(Subcommand, Debug)]
enum PacmodCommand {
    /// Decode a candump -L log to JSON Lines (physical units).
    Decode(pacmod_decode::Args),
}

#[derive(Subcommand, Debug)]
enum Vn300Command {
    /// Decode a serial capture or raw binary file to JSON Lines (wire units).
    Decode(vn300_decode::Args),
}

/// The command line's definition (for `--help`, and for tests that sweep every flag).
pub fn command() -> clap::Command {
    <Cli as clap::CommandFactory>::command()
}

/// Runs `trolley` with `argv` (program name first); returns the exit code.
pub fn main(argv: Vec<String>) -> i32 {
    // `trolley exec SERVICE ARGS…` hands the whole command line to the service (it parses its
    // own flags, logs and exit codes).
    if argv.get(1).map(String::as_str) == Some("exec") {
        let rest = argv.iter().skip(3).cloned();
        let code = match argv.get(2).map(String::as_str) {
            Some(name @ "trolley-vn300") => {
                trolley_vn300::cli::main(std::iter::once(name.to_string()).chain(rest))
            }
            Some(name @ "trolley-pacmod") => {
                trolley_pacmod::cli::main(std::iter::once(name.to_string()).chain(rest))
            }
            Some(name @ "trolley-estimator") => {
                trolley_estimator::cli::main(std::iter::once(name.to_string()).chain(rest))
            }
            other => process::exit_usage(
                "trolley",
                format!(
                    "exec: unknown service {other:?} (trolley-vn300, trolley-pacmod, trolley-estimator)"
                ),
            ),
        };
        return code;
    }
    let cli: Cli = process::parse_args("trolley", argv);
    process::init_logging();
    let config = match TrolleyConfig::load(cli.config.as_deref()) {
        Ok(c) => c,
        Err(e) => process::exit_usage("trolley", format_args!("--config {e}")),
    };
    let ctx = &Context {
        config,
        config_path: cli.config.clone(),
    };
    let result = match &cli.command {
        Command::Echo(a) => echo::run(ctx, a),
        Command::Hz(a) => hz::run(ctx, a),
        Command::Topics(a) => topics::run(ctx, a),
        Command::Link(LinkCommand::Config(a)) => link::config(ctx, a),
        Command::Link(LinkCommand::Run(a)) => link::run(ctx, a),
        Command::Vn300(Vn300Command::Decode(a)) => vn300_decode::run(ctx, a),
        Command::Pacmod(PacmodCommand::Decode(a)) => pacmod_decode::run(ctx, a),
        Command::Demo(a) => demo::run(ctx, a),
        Command::Sim(a) => sim::run(ctx, a),
        Command::Replay(a) => replay::run(ctx, a),
        Command::Export(a) => export::run(ctx, a),
        Command::Tune(a) => tune::run(ctx, a),
        Command::Calibrate(CalibrateCommand::Steering(a)) => calibrate::steering::run(ctx, a),
        Command::Calibrate(CalibrateCommand::Vehicle(a)) => calibrate::vehicle::run(ctx, a),
        Command::Calibrate(CalibrateCommand::Imu(a)) => calibrate::imu::run(ctx, a),
        Command::Bench(BenchCommand::Pipeline(a)) => bench::pipeline(ctx, a),
        Command::Record(a) => record::run(ctx, a),
        Command::Plot(a) => plot::run(ctx, a),
        Command::Config(ConfigCommand::Keys(a)) => config::keys(ctx, a),
        Command::BenchHop(a) => bench::hop_publisher(ctx, a),
        Command::DemoConsumer(a) => demo::consume(ctx, a),
        Command::Exec { .. } => unreachable!("handled before parsing"),
    };
    match result {
        Ok(code) => code,
        Err(e) => process::report_failure("trolley", &e),
    }
}
