//! `trolley calibrate steering --vn300 CAPTURE --can CANDUMP`: steering ratio, offset, latency
//! and map ([`trolley_calib::steering`]), printed as a table and TOML snippets or JSON.

use super::{load_series, plot, refuse};
use crate::context::{Context, ExitCode};
use trolley_calib::steering;

/// Arguments of `trolley calibrate steering`.
#[derive(clap::Args, Debug, Clone)]
pub struct SteeringArgs {
    /// VN-300 capture (IMU).
    #[arg(long, value_name = "CAPTURE")]
    pub vn300: std::path::PathBuf,
    /// PacMOD candump log (speed, steering-wheel angle).
    #[arg(long, value_name = "CANDUMP")]
    pub can: std::path::PathBuf,
    /// Wheelbase, m (default: `vehicle.wheelbase_m`).
    #[arg(long)]
    pub wheelbase: Option<f64>,
    /// One JSON object on stdout instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Draw the yaw rate and the integrated heading, model vs reference, before and after.
    #[arg(long, value_name = "FILE.png")]
    pub plot: Option<std::path::PathBuf>,
    /// The ratio assumed before calibration (for the plot and the heading check).
    #[arg(long, default_value_t = 21.5)]
    pub prior_ratio: f64,
    /// How to read the captures.
    #[command(flatten)]
    pub read: crate::captures::ReadArgs,
}

/// Runs the command with the configuration's vehicle; exit code 3 when the data cannot
/// support the estimate.
pub fn run(ctx: &Context, args: &SteeringArgs) -> anyhow::Result<ExitCode> {
    let config = &ctx.config;

    use crate::flags::within;
    let wheelbase = args.wheelbase.unwrap_or(config.vehicle().wheelbase_m);
    within("--wheelbase", wheelbase, 0.5, 10.0, "m")?;
    within("--prior-ratio", args.prior_ratio, 1.0, 100.0, "")?;
    let s = load_series(
        &args.vn300,
        Some(&args.can),
        &args.read,
        config.vehicle_config(),
    )?;
    let report = match steering::calibrate(&s, wheelbase, args.prior_ratio) {
        Ok(r) => r,
        Err(refusal) => return Ok(refuse("steering", &refusal.0, args.json)),
    };
    let f = &report.fit;
    if args.json {
        println!("{}", serde_json::to_string(&report).unwrap());
    } else {
        println!(
            " steering ratio      {:.3} ± {:.3}",
            f.steering_ratio, f.steering_ratio_std
        );
        println!(
            " steering offset     {:.4} ± {:.4} rad ({:.2}°)",
            f.steering_offset_rad,
            f.steering_offset_std_rad,
            f.steering_offset_rad.to_degrees()
        );
        println!(" report latency      {:.3} s", f.latency_s);
        println!(
            " yaw-rate residual   {:.4} rad/s over {} samples (gyro bias {:.5} rad/s removed)",
            f.residual_rad_s, f.samples, f.gyro_bias_rad_s
        );
        match report.wheel_speed_scale {
            Some(k) => println!(" wheel-speed scale   {k:.4} (PacMOD / INS forward speed)"),
            None => println!(" wheel-speed scale   – (no INS in the capture: PacMOD speed used)"),
        }
        if let (Some(r), Some([b, a])) = (
            report.steering_ratio_heading,
            report.final_heading_error_rad,
        ) {
            println!(
                " heading criterion   ratio {r:.3} (running heading error minimised); heading error at the end of the drive {:.1}° with ratio {:.2} → {:.1}° fitted",
                b.to_degrees(),
                args.prior_ratio,
                a.to_degrees()
            );
        }
        if let Some([before, after]) = report.heading_rms_rad {
            println!(
                " heading, 10 s model runs vs INS: RMS {:.2}° with ratio {:.2} → {:.2}° fitted",
                before.to_degrees(),
                args.prior_ratio,
                after.to_degrees()
            );
        }
        println!("\n# for deploy/config/trolley-pacmod.toml and trolley-estimator.toml");
        println!(
            "[vehicle]\nsteering_map = \"ratio\"\nsteering_ratio = {:.3}\nsteering_offset_rad = {:.4}\n",
            f.steering_ratio, f.steering_offset_rad
        );
        println!("[estimator.latency]\nsteering_s = {:.3}", f.latency_s);
        if let Some(m) = report.steering_map_quadratic {
            println!(
                "\n# or the steering map (hand-wheel° = a2·δ°·|δ°| + a1·δ°; a1 {:.3} ± {:.3}, a2 {:.5} ± {:.5} /°, δ up to {:.1}°)",
                m.a1, m.a1_std, m.a2, m.a2_std, m.max_road_deg
            );
            println!(
                "[vehicle]\nsteering_map = \"quadratic\"\nsteering_a1 = {:.3}\nsteering_a2 = {:.5}\nsteering_offset_rad = {:.4}",
                m.a1, m.a2, f.steering_offset_rad
            );
        }
    }
    if let Some(path) = &args.plot {
        let [reference, before, after] =
            steering::yaw_rate_curves(&s, wheelbase, args.prior_ratio, f);
        plot::panels(
            path,
            &[&[
                (reference, plot::REFERENCE),
                (before, plot::BEFORE),
                (after, plot::AFTER),
            ]],
        )?;
    }
    Ok(0)
}
