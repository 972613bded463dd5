//! `trolley plot --poses CSV [--truth CSV] [--sensors CSV] --out FILE.svg|FILE.png`: the demo's
//! map and error plot for any `poses.csv` — SVG with title, axes and legend, or PNG without
//! text.

use crate::context::{Context, ExitCode, SUCCESS};
/// Arguments of `trolley plot`.
#[derive(clap::Args, Debug, Clone)]
pub struct PlotArgs {
    /// Fused poses (`poses.csv` of `trolley replay` or `trolley demo`).
    #[arg(long, value_name = "CSV")]
    pub poses: std::path::PathBuf,
    /// The truth (`truth.csv` of the simulator): drawn black, and the error beneath.
    #[arg(long, value_name = "CSV")]
    pub truth: Option<std::path::PathBuf>,
    /// What GNSS and the INS said (`sensors.csv` of the simulator): red dots, blue line.
    #[arg(long, value_name = "CSV")]
    pub sensors: Option<std::path::PathBuf>,
    /// The figure to write: `.svg` (title, axes with units, legend) or `.png` (no text).
    #[arg(long, value_name = "FILE.svg|FILE.png")]
    pub out: std::path::PathBuf,
}

/// Runs the command: the inputs are checked first (bad usage, naming the flag), and the figure
/// is written whole or not at all, never over an input.
pub fn run(_: &Context, a: &PlotArgs) -> anyhow::Result<ExitCode> {
    let inputs = [("--poses", Some(&a.poses)), ("--truth", a.truth.as_ref())];
    for (flag, path) in inputs
        .into_iter()
        .chain([("--sensors", a.sensors.as_ref())])
    {
        if let Some(p) = path {
            crate::inputs::open_input(flag, p)?;
        }
    }
    crate::report::plot_files(&a.poses, a.truth.as_deref(), a.sensors.as_deref(), &a.out)?;
    Ok(SUCCESS)
}
