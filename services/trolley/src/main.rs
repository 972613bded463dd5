//! `trolley`: the user's front door to the pipeline.

mod cli_config;
mod echo;
mod hz;
mod pacmod_decode;
mod topics;
mod vn300_decode;

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use trolley_bus::process::{self, EXIT_RUNTIME};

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

fn main() {
    let cli = Cli::parse();
    process::init_logging();
    let config = match cli_config::CliConfig::load(cli.config.as_deref()) {
        Ok(c) => c,
        Err(e) => process::exit_usage("trolley", e),
    };
    let result = match cli.command {
        Command::Echo(a) => echo::run(&config, a),
        Command::Hz(a) => hz::run(&config, a),
        Command::Topics(a) => topics::run(&config, a),
        Command::Vn300(Vn300Command::Decode(a)) => vn300_decode::run(a),
        Command::Pacmod(PacmodCommand::Decode(a)) => pacmod_decode::run(a),
    };
    if let Err(e) = result {
        eprintln!("trolley: {e}");
        std::process::exit(EXIT_RUNTIME);
    }
}
