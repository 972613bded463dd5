//! The demo's and `trolley plot`'s figures: the map (ENU, m) with the truth, the GNSS fixes, the
//! VN-300 INS and the fused track; error against time; latency distributions. SVG carries
//! titles, axis labels with units and legends as text that any browser renders, so a fresh
//! machine needs no fonts; PNG (no fonts either) is the same picture without text.

use plotters::coord::Shift;
use plotters::prelude::*;
use std::error::Error;
use std::path::Path;

/// One labelled line.
pub struct Series {
    /// Legend text.
    pub name: String,
    /// Colour.
    pub color: RGBColor,
    /// Width, px.
    pub width: u32,
    /// Points (x, y).
    pub points: Vec<(f64, f64)>,
    /// Drawn as dots instead of a line.
    pub dots: bool,
}

impl Series {
    /// A line.
    pub fn line(name: &str, color: RGBColor, width: u32, points: Vec<(f64, f64)>) -> Self {
        Series {
            name: name.into(),
            color,
            width,
            points,
            dots: false,
        }
    }

    /// Dots.
    pub fn dots(name: &str, color: RGBColor, points: Vec<(f64, f64)>) -> Self {
        Series {
            dots: true,
            ..Series::line(name, color, 1, points)
        }
    }
}

/// Colours of the sources, the same in every figure.
pub mod colors {
    use plotters::style::RGBColor;
    /// The truth.
    pub const TRUTH: RGBColor = RGBColor(0, 0, 0);
    /// Raw GNSS fixes.
    pub const GNSS: RGBColor = RGBColor(220, 40, 40);
    /// The VN-300 INS.
    pub const INS: RGBColor = RGBColor(40, 90, 220);
    /// The fused pose.
    pub const FUSED: RGBColor = RGBColor(20, 160, 60);
    /// Other series (latency of the vehicle input, …).
    pub const OTHER: RGBColor = RGBColor(150, 80, 180);
}

/// Axis titles and the figure's title.
pub struct Labels<'a> {
    /// Figure title.
    pub title: &'a str,
    /// x-axis title with unit.
    pub x: &'a str,
    /// y-axis title with unit.
    pub y: &'a str,
}

type Res = Result<(), Box<dyn Error>>;

/// The largest coordinate a figure's range takes in (m, s).
const MAX_COORDINATE: f64 = 1e9;

fn bounds(series: &[Series]) -> (f64, f64, f64, f64) {
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for (x, y) in series.iter().flat_map(|s| s.points.iter()) {
        // A point beyond any drive (a broken file's ±1.7e308) is not drawn: its span would
        // overflow and the axis ticks never end.
        if x.abs() <= MAX_COORDINATE && y.abs() <= MAX_COORDINATE {
            (x0, x1, y0, y1) = (x0.min(*x), x1.max(*x), y0.min(*y), y1.max(*y));
        }
    }
    if x0 > x1 {
        return (0.0, 1.0, 0.0, 1.0);
    }
    (x0, x1.max(x0 + 1e-9), y0, y1.max(y0 + 1e-9))
}

/// Draws `series` on `area` in the ranges given; with `text`, the caption, the axes' labels
/// and the legend too.
fn chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    text: Option<&Labels<'_>>,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
    series: &[Series],
) -> Res
where
    DB::ErrorType: 'static,
{
    let mut b = ChartBuilder::on(area);
    b.margin(20);
    if let Some(l) = text {
        b.caption(l.title, ("sans-serif", 24))
            .x_label_area_size(45)
            .y_label_area_size(60);
    }
    let mut c = b.build_cartesian_2d(x, y)?;
    if let Some(l) = text {
        c.configure_mesh()
            .x_desc(l.x)
            .y_desc(l.y)
            .label_style(("sans-serif", 14))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
    }
    for s in series {
        let style = ShapeStyle::from(&s.color).stroke_width(s.width);
        let drawn = if s.dots {
            c.draw_series(
                s.points
                    .iter()
                    .map(|p| Circle::new(*p, 2, s.color.filled())),
            )?
        } else {
            c.draw_series(LineSeries::new(s.points.iter().copied(), style))?
        };
        if text.is_some() {
            let color = s.color;
            drawn.label(s.name.clone()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(3))
            });
        }
    }
    if text.is_some() {
        c.configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(180, 180, 180))
            .label_font(("sans-serif", 14))
            .position(SeriesLabelPosition::UpperRight)
            .draw()?;
    }
    Ok(())
}

/// The map (equal scale in east and north, around `map`'s points) above the error against
/// time.
fn trajectory_on<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    text: bool,
    map: &[Series],
    errors: &[Series],
) -> Res
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let (top, bottom) = root.split_vertically(800);
    let (x0, x1, y0, y1) = bounds(map);
    let span = (x1 - x0).max(y1 - y0).max(10.0) * 0.55;
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let map_labels = Labels {
        title: "Trajectory (ENU about the datum)",
        x: "east [m]",
        y: "north [m]",
    };
    chart(
        &top,
        text.then_some(&map_labels),
        cx - span..cx + span,
        cy - span * 0.8..cy + span * 0.8,
        map,
    )?;
    let (ex0, ex1, _, ey1) = bounds(errors);
    let err_labels = Labels {
        title: "Horizontal error against the truth",
        x: "time [s]",
        y: "error [m]",
    };
    chart(
        &bottom,
        text.then_some(&err_labels),
        ex0..ex1,
        0.0..ey1.max(0.5) * 1.05,
        errors,
    )?;
    root.present()?;
    Ok(())
}

/// Writes the trajectory figure: SVG (with text) or PNG, by the file's extension.
pub fn trajectory(path: &Path, map: &[Series], errors: &[Series]) -> Res {
    let size = (1000, 1100);
    if is_svg(path) {
        trajectory_on(
            SVGBackend::new(path, size).into_drawing_area(),
            true,
            map,
            errors,
        )
    } else {
        trajectory_on(
            BitMapBackend::new(path, size).into_drawing_area(),
            false,
            map,
            errors,
        )
    }
}

/// Writes one chart of `series` as SVG, ranges from the data (y from 0 when `y_from_zero`),
/// x logarithmic when `log_x`.
pub fn lines_svg(
    path: &Path,
    labels: &Labels<'_>,
    series: &[Series],
    y_from_zero: bool,
    log_x: bool,
) -> Res {
    let root = SVGBackend::new(path, (1000, 600)).into_drawing_area();
    root.fill(&WHITE)?;
    let (x0, x1, y0, y1) = bounds(series);
    let y0 = if y_from_zero { 0.0 } else { y0 };
    if log_x {
        let mut c = ChartBuilder::on(&root)
            .margin(20)
            .caption(labels.title, ("sans-serif", 24))
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d((x0.max(1e-9)..x1).log_scale(), y0..y1 * 1.02)?;
        c.configure_mesh()
            .x_labels(6)
            .x_label_formatter(&|v| format!("{v:.0}"))
            .x_desc(labels.x)
            .y_desc(labels.y)
            .label_style(("sans-serif", 14))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        for s in series {
            let color = s.color;
            c.draw_series(LineSeries::new(
                s.points.iter().copied(),
                color.stroke_width(s.width),
            ))?
            .label(s.name.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(3))
            });
        }
        c.configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(180, 180, 180))
            .label_font(("sans-serif", 14))
            .position(SeriesLabelPosition::LowerRight)
            .draw()?;
    } else {
        chart(&root, Some(labels), x0..x1, y0..y1 * 1.05, series)?;
    }
    root.present()?;
    Ok(())
}

/// The empirical distribution of `values` as (value, fraction ≤ value) points.
pub fn cdf(values: &[f64]) -> Vec<(f64, f64)> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    let n = v.len() as f64;
    v.iter()
        .enumerate()
        .map(|(i, x)| (*x, (i + 1) as f64 / n))
        .collect()
}

fn is_svg(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("svg"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_svg_has_its_title_axes_and_legend_as_text() {
        let dir = std::env::temp_dir().join(format!("trolley-fig-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.svg");
        let map = [
            Series::line("truth", colors::TRUTH, 3, vec![(0.0, 0.0), (10.0, 5.0)]),
            Series::dots("GNSS fixes", colors::GNSS, vec![(1.0, 1.0)]),
        ];
        let err = [Series::line(
            "fused",
            colors::FUSED,
            2,
            vec![(0.0, 0.1), (1.0, 0.2)],
        )];
        trajectory(&path, &map, &err).unwrap();
        let svg = std::fs::read_to_string(&path).unwrap();
        for text in [
            "Trajectory",
            "east [m]",
            "north [m]",
            "time [s]",
            "error [m]",
            "truth",
            "GNSS fixes",
            "fused",
        ] {
            assert!(svg.contains(text), "{text} missing");
        }
        let png = dir.join("t.png");
        trajectory(&png, &map, &err).unwrap();
        assert_eq!(&std::fs::read(&png).unwrap()[1..4], b"PNG");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_cdf_ends_at_one() {
        let c = cdf(&[3.0, 1.0, f64::NAN, 2.0]);
        assert_eq!(c, vec![(1.0, 1.0 / 3.0), (2.0, 2.0 / 3.0), (3.0, 1.0)]);
    }
}
