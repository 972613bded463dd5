//! The calibration plots: panels of time series stacked vertically, each autoscaled. No text
//! (plotters' text needs system fonts); the colours are fixed: reference black, before
//! calibration red, after green.

use plotters::prelude::*;
use std::path::Path;

/// The reference (INS, gyro).
pub const REFERENCE: RGBColor = BLACK;
/// The model before calibration.
pub const BEFORE: RGBColor = RED;
/// The model after calibration.
pub const AFTER: RGBColor = RGBColor(0, 160, 0);

/// One curve: (x, y) points and a colour.
pub type Curve = (Vec<(f64, f64)>, RGBColor);

/// Draws `panels` (each a set of curves) into a PNG at `path`.
pub fn panels(path: &Path, panels: &[&[Curve]]) -> anyhow::Result<()> {
    draw(path, panels).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

fn draw(path: &Path, panels: &[&[Curve]]) -> Result<(), Box<dyn std::error::Error>> {
    let root =
        BitMapBackend::new(path, (1200, 400 * panels.len().max(1) as u32)).into_drawing_area();
    root.fill(&WHITE)?;
    for (area, curves) in root
        .split_evenly((panels.len().max(1), 1))
        .iter()
        .zip(panels)
    {
        let pts = || curves.iter().flat_map(|c| c.0.iter());
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for &(x, y) in pts().filter(|p| p.0.is_finite() && p.1.is_finite()) {
            (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
        }
        if x0 > x1 {
            continue;
        }
        let pad = ((y1 - y0) * 0.05).max(1e-6);
        let mut chart = ChartBuilder::on(area)
            .margin(15)
            .build_cartesian_2d(x0..x1.max(x0 + 1e-6), y0 - pad..y1 + pad)?;
        chart.draw_series(LineSeries::new([(x0, 0.0), (x1, 0.0)], BLACK.mix(0.2)))?;
        for (points, colour) in curves.iter() {
            chart.draw_series(LineSeries::new(
                points.iter().copied(),
                colour.stroke_width(2),
            ))?;
        }
    }
    root.present()?;
    Ok(())
}
