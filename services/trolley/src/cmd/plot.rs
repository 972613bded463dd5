//! `trolley plot --poses CSV [--truth CSV] [--sensors CSV] --out PNG`: the demo's map and error
//! plot for any `poses.csv`.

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
    /// The PNG to write.
    #[arg(long, value_name = "FILE.png")]
    pub out: std::path::PathBuf,
}

/// Runs the command.
pub fn run(a: &PlotArgs) -> anyhow::Result<()> {
    crate::report::plot_files(&a.poses, a.truth.as_deref(), a.sensors.as_deref(), &a.out)
}
