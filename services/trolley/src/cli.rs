//! The `trolley` command line: the subcommands and their dispatch to `cmd/`.

use crate::cmd::{
    bench, calibrate, config, demo, echo, export, hz, link, pacmod_decode, plot, record, replay,
    sim, topics, tune, vn300_decode,
};
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use trolley_bus::process::{self, Shutdown};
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
    let result = match cli.command {
        Command::Echo(a) => echo::run(&config, a),
        Command::Hz(a) => hz::run(&config, a),
        Command::Topics(a) => topics::run(&config, a),
        Command::Link(LinkCommand::Config(a)) => link::config(&config, &a),
        Command::Link(LinkCommand::Run(a)) => link::run(&config, &a),
        Command::Vn300(Vn300Command::Decode(a)) => vn300_decode::run(a),
        Command::Pacmod(PacmodCommand::Decode(a)) => pacmod_decode::run(a),
        Command::Demo(a) => demo::run(&a),
        Command::Sim(a) => Shutdown::install()
            .map_err(anyhow::Error::from)
            .and_then(|s| sim::run(&a, &config.bus.domain(), &s)),
        Command::Replay(a) => replay(&config, &a),
        Command::Export(a) => export(&config, &a),
        Command::Tune(a) => match tune(&config, &a) {
            Ok(code) => return code,
            Err(e) => Err(e),
        },
        Command::Calibrate(CalibrateCommand::Steering(a)) => {
            match calibrate::run_steering(&a, &config) {
                Ok(code) => return code,
                Err(e) => Err(e),
            }
        }
        Command::Calibrate(CalibrateCommand::Vehicle(a)) => {
            match calibrate::run_vehicle(&a, &config, cli.config.as_deref()) {
                Ok(code) => return code,
                Err(e) => Err(e),
            }
        }
        Command::Calibrate(CalibrateCommand::Imu(a)) => match calibrate::run_imu(&a, &config) {
            Ok(code) => return code,
            Err(e) => Err(e),
        },
        Command::Bench(BenchCommand::Pipeline(a)) => bench::run_pipeline(&a).map(|r| {
            if a.json {
                println!("{}", serde_json::to_string(&r).unwrap());
            } else {
                bench::print(&r);
            }
        }),
        Command::Record(a) => record::run(&a, &config),
        Command::Plot(a) => plot::run(&a),
        Command::Config(ConfigCommand::Keys(a)) => config::run_keys(&config, &a),
        Command::BenchHop(a) => bench::hop_publisher(&a, &config.bus.domain()),
        Command::DemoConsumer(a) => demo::consume(&a, &config.bus.domain()),
        Command::Exec { .. } => unreachable!("handled before parsing"),
    };
    match result {
        Ok(()) => 0,
        Err(e) => process::report_failure("trolley", &e),
    }
}

/// The estimator's configuration with the `--mode` and `--dimensions` flags applied, checked
/// with the vehicle (errors name the flag or the key, as written).
fn fusion(
    config: &TrolleyConfig,
    mode: Option<&str>,
    dimensions: Option<u8>,
) -> anyhow::Result<trolley_fusion::FusionConfig> {
    let mut config = config.clone();
    config
        .estimator
        .apply_flags(mode, dimensions)
        .map_err(process::usage)?;
    config.validate_estimator().map_err(process::usage)?;
    Ok(config.estimator)
}

fn replay(config: &TrolleyConfig, a: &replay::ReplayArgs) -> anyhow::Result<()> {
    let fusion = fusion(config, a.mode.as_deref(), a.dimensions)?;
    replay::run(a, fusion, config.vehicle_config(), &config.bus.domain())
}

fn export(config: &TrolleyConfig, a: &export::ExportArgs) -> anyhow::Result<()> {
    let fusion = fusion(config, a.mode.as_deref(), None)?;
    export::run(a, fusion, config.vehicle_config())
}

fn tune(config: &TrolleyConfig, a: &tune::TuneArgs) -> anyhow::Result<i32> {
    let fusion = fusion(config, a.mode.as_deref(), a.dimensions)?;
    tune::run(a, fusion, config.vehicle_config())
}
