//! `trolley calibrate imu --vn300 CAPTURE [--can CANDUMP]`: gyro bias, accelerometer bias and
//! scale/misalignment ([`trolley_calib::imu`]), printed as a table and a TOML snippet or JSON.

use super::{load_series, plot, refuse};
use crate::context::{Context, ExitCode};
use trolley_calib::{ImuFit, imu};

/// Arguments of `trolley calibrate imu`.
#[derive(clap::Args, Debug, Clone)]
pub struct ImuArgs {
    /// VN-300 capture with IMU and INS (attitude, velocity) packets.
    #[arg(long, value_name = "CAPTURE")]
    pub vn300: std::path::PathBuf,
    /// PacMOD candump log: wheel speed confirms the standstill segments.
    #[arg(long, value_name = "CANDUMP")]
    pub can: Option<std::path::PathBuf>,
    /// Length of one velocity-error window, s.
    #[arg(long, default_value_t = 1.0)]
    pub window: f64,
    /// One JSON object on stdout instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Draw the velocity error per window and the forward speed, before and after.
    #[arg(long, value_name = "FILE.png")]
    pub plot: Option<std::path::PathBuf>,
    /// How to read the captures.
    #[command(flatten)]
    pub read: crate::captures::ReadArgs,
}

fn print_table(f: &ImuFit, window_s: f64) {
    let v3 = |x: &[f64; 3], scale: f64| {
        format!(
            "{:>9.4} {:>9.4} {:>9.4}",
            x[0] * scale,
            x[1] * scale,
            x[2] * scale
        )
    };
    println!(
        " gyro bias           {} °/s",
        v3(&f.gyro_bias, 57.29577951308232)
    );
    println!(
        " ± (1σ)              {} °/s",
        v3(&f.gyro_bias_std, 57.29577951308232)
    );
    println!(" accel bias          {} m/s²", v3(&f.accel_bias, 1.0));
    println!(" ± (1σ)              {} m/s²", v3(&f.accel_bias_std, 1.0));
    for (r, (row, sd)) in f.misalignment.iter().zip(&f.misalignment_std).enumerate() {
        println!(
            " A row {r}             {}   ± {}",
            v3(row, 1.0),
            v3(sd, 1.0)
        );
    }
    println!(" (third column fixed: not separable from the bias on the ground)");
    println!(" IMU → INS offset    {:.3} s", f.time_offset_s);
    println!(
        " Δv error per {window_s} s window and axis: {:.4} m/s → {:.4} m/s after ({} windows, {:.1} s standstill)",
        f.residual_before_mps, f.residual_mps, f.windows, f.stationary_s
    );
}

/// Runs the command with the configuration's vehicle; exit code 3 when the data cannot
/// support the estimate.
pub fn run(ctx: &Context, args: &ImuArgs) -> anyhow::Result<ExitCode> {
    let config = &ctx.config;

    crate::flags::within("--window", args.window, 0.1, 30.0, "s")?;
    let s = load_series(
        &args.vn300,
        args.can.as_deref(),
        &args.read,
        config.vehicle_config(),
    )?;
    let f = match imu::fit(&s, args.window) {
        Ok(f) => f,
        Err(refusal) => return Ok(refuse("imu", &refusal.0, args.json)),
    };
    if args.json {
        println!("{}", serde_json::to_string(&f).unwrap());
    } else {
        print_table(&f, args.window);
        println!("\n# for deploy/config/trolley-estimator.toml\n{}", f.toml());
    }
    if let Some(path) = &args.plot {
        let ([err_before, err_after], [reference, speed_before, speed_after]) =
            imu::plot_curves(&s, &f, args.window);
        plot::panels(
            path,
            &[
                &[(err_before, plot::BEFORE), (err_after, plot::AFTER)],
                &[
                    (reference, plot::REFERENCE),
                    (speed_before, plot::BEFORE),
                    (speed_after, plot::AFTER),
                ],
            ],
        )?;
    }
    Ok(0)
}
