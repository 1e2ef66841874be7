//! Figures as SVG and, beside each, the same figure as PNG (plotters, with the shipped
//! DejaVu Sans font so no system font library is needed).

use crate::PaperError;
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
static INIT: Once = Once::new();

fn init_font() {
    INIT.call_once(|| {
        // The bytes are a valid TrueType file shipped with the crate; a failure would only
        // drop text from the figures, which the next call reports as a drawing error.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// The paper's colours: NMPC green, ENMPC red, DNN + NMPC blue, DNN + ENMPC pink.
pub fn method_color(name: &str) -> RGBColor {
    match name {
        "NMPC" => RGBColor(0, 150, 0),
        "ENMPC" => RGBColor(220, 0, 0),
        "DNN+NMPC" => RGBColor(0, 70, 220),
        "DNN+ENMPC" => RGBColor(230, 60, 200),
        "LMPC+NMPC" => RGBColor(120, 120, 120),
        "LMPC+ENMPC" => RGBColor(60, 60, 60),
        "DNN+ENMPC (dtau hold)" => RGBColor(140, 0, 160),
        "LMPC+ENMPC (dtau hold)" => RGBColor(150, 110, 40),
        "desired" | "reference" => RGBColor(0, 0, 0),
        _ => RGBColor(255, 140, 0),
    }
}

/// One line of a chart.
pub struct Line {
    /// Legend label.
    pub name: String,
    /// Points.
    pub points: Vec<(f64, f64)>,
    /// Colour.
    pub color: RGBColor,
}

fn err<E: std::fmt::Display>(path: &Path) -> impl Fn(E) -> PaperError + '_ {
    move |e| PaperError::Setup(format!("figure {}: {e}", path.display()))
}

/// The largest magnitude an axis shows (linear and log alike): spans and pads stay finite.
const AXIS_LIMIT: f64 = 1e300;

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    // Values are clamped to +-1e300 so that the span and the pad stay finite, and the pad
    // is relative to the values' size so that a constant 1e12 still gets a range (an empty
    // or infinite axis range makes the plotting library's tick search run forever).
    for v in values
        .filter(|v| v.is_finite())
        .map(|v| v.clamp(-AXIS_LIMIT, AXIS_LIMIT))
    {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let scale = lo.abs().max(hi.abs()).max(1.0);
    let pad = ((hi - lo) * 0.05).max(scale * 1e-9);
    (lo - pad, hi + pad)
}

/// A 2D line chart with optional horizontal reference lines (e.g. thrust limits).
///
/// # Errors
/// Drawing or file errors.
pub fn line_chart(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    lines: &[Line],
    hlines: &[f64],
    log_y: bool,
) -> Result<(), PaperError> {
    init_font();
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(err(path))?;
    }
    let size = (900, 520);
    crate::report::replace_atomically(path, |tmp| {
        draw_line_chart(
            SVGBackend::new(tmp, size).into_drawing_area(),
            path,
            title,
            x_label,
            y_label,
            lines,
            hlines,
            log_y,
        )
    })?;
    // The same figure as PNG beside the SVG, for viewers that do not render SVG.
    let png = path.with_extension("png");
    crate::report::replace_atomically(&png, |tmp| {
        draw_line_chart(
            BitMapBackend::new(tmp, size).into_drawing_area(),
            &png,
            title,
            x_label,
            y_label,
            lines,
            hlines,
            log_y,
        )
    })
}

#[allow(clippy::too_many_arguments)]
fn draw_line_chart<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    lines: &[Line],
    hlines: &[f64],
    log_y: bool,
) -> Result<(), PaperError>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(err(path))?;
    let (x0, x1) = range(lines.iter().flat_map(|l| l.points.iter().map(|p| p.0)));
    let ys = lines
        .iter()
        .flat_map(|l| l.points.iter().map(|p| p.1))
        .chain(hlines.iter().copied());
    let (mut y0, y1) = range(ys);
    if log_y {
        let pos_min = lines
            .iter()
            .flat_map(|l| l.points.iter().map(|p| p.1))
            .filter(|v| *v > 0.0)
            .fold(f64::INFINITY, f64::min);
        // A finite range of at most 30 decades, never subnormal at the bottom: a subnormal
        // bottom (a loss of 5e-324 in a loss file) or an infinite top made the log axis's
        // tick search loop forever. Points outside are drawn on the range's edges.
        y0 = if pos_min.is_finite() {
            pos_min.min(AXIS_LIMIT) * 0.8
        } else {
            1e-6
        };
        let top = y1.clamp(f64::MIN_POSITIVE, AXIS_LIMIT);
        y0 = y0.max(top * 1e-30).max(1e-300);
        let y_top = top.max(y0 * 10.0);
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, (y0..y_top).log_scale())
            .map_err(err(path))?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .draw()
            .map_err(err(path))?;
        for l in lines {
            let c = l.color;
            chart
                .draw_series(LineSeries::new(
                    l.points
                        .iter()
                        .copied()
                        .filter(|p| p.0.is_finite() && p.1 > 0.0 && p.1.is_finite())
                        .map(|p| (p.0.clamp(x0, x1), p.1.clamp(y0, y_top))),
                    c.stroke_width(2),
                ))
                .map_err(err(path))?
                .label(l.name.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(err(path))?;
    } else {
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(err(path))?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .draw()
            .map_err(err(path))?;
        // Limits (thrust, thresholds) are dashed, as in the paper's figures.
        for h in hlines {
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(x0, h.clamp(y0, y1)), (x1, h.clamp(y0, y1))],
                    8,
                    6,
                    BLACK.stroke_width(1),
                ))
                .map_err(err(path))?;
        }
        for l in lines {
            let c = l.color;
            chart
                .draw_series(LineSeries::new(
                    // Inside the axes' range (which stops at +-1e300): a point at f64::MAX
                    // would overflow the backend's pixel coordinates.
                    l.points
                        .iter()
                        .filter(|p| p.0.is_finite() && p.1.is_finite())
                        .map(|p| (p.0.clamp(x0, x1), p.1.clamp(y0, y1))),
                    c.stroke_width(2),
                ))
                .map_err(err(path))?
                .label(l.name.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(err(path))?;
    }
    root.present().map_err(err(path))?;
    Ok(())
}

/// A named, coloured 3D polyline (xi, eta, zeta).
pub type Line3 = (String, Vec<(f64, f64, f64)>, RGBColor);

/// A 3D trajectory chart (xi, eta, zeta).
///
/// # Errors
/// Drawing or file errors.
pub fn trajectory_3d(path: &Path, title: &str, lines: &[Line3]) -> Result<(), PaperError> {
    init_font();
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(err(path))?;
    }
    let size = (800, 700);
    crate::report::replace_atomically(path, |tmp| {
        draw_trajectory_3d(
            SVGBackend::new(tmp, size).into_drawing_area(),
            path,
            title,
            lines,
        )
    })?;
    let png = path.with_extension("png");
    crate::report::replace_atomically(&png, |tmp| {
        draw_trajectory_3d(
            BitMapBackend::new(tmp, size).into_drawing_area(),
            &png,
            title,
            lines,
        )
    })
}

fn draw_trajectory_3d<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    path: &Path,
    title: &str,
    lines: &[Line3],
) -> Result<(), PaperError>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(err(path))?;
    let (x0, x1) = range(lines.iter().flat_map(|l| l.1.iter().map(|p| p.0)));
    let (y0, y1) = range(lines.iter().flat_map(|l| l.1.iter().map(|p| p.1)));
    let (z0, z1) = range(lines.iter().flat_map(|l| l.1.iter().map(|p| p.2)));
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(10)
        .build_cartesian_3d(x0..x1, z0..z1, y0..y1)
        .map_err(err(path))?;
    chart.with_projection(|mut p| {
        p.yaw = 0.6;
        p.pitch = 0.35;
        p.scale = 0.85;
        p.into_matrix()
    });
    chart.configure_axes().draw().map_err(err(path))?;
    // Axis titles at the axes' far ends (plotters' 3-D axes have no description field).
    // Chart coordinates are (north, down, east): the figure's vertical axis is depth.
    let label = ("sans-serif", 16).into_font().color(&BLACK);
    chart
        .draw_series([
            Text::new("x north (m)", (x1, z0, y0), label.clone()),
            Text::new("y east (m)", (x0, z0, y1), label.clone()),
            Text::new("z down (m)", (x0, z1, y0), label),
        ])
        .map_err(err(path))?;
    for (name, pts, c) in lines {
        let c = *c;
        chart
            .draw_series(LineSeries::new(
                pts.iter()
                    .filter(|p| p.0.is_finite() && p.1.is_finite() && p.2.is_finite())
                    .map(|p| (p.0.clamp(x0, x1), p.2.clamp(z0, z1), p.1.clamp(y0, y1))),
                c.stroke_width(2),
            ))
            .map_err(err(path))?
            .label(name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(err(path))?;
    root.present().map_err(err(path))?;
    Ok(())
}

#[cfg(test)]
mod atomic_tests {
    use super::*;

    #[test]
    fn a_figure_that_fails_half_way_leaves_the_previous_one_and_no_temporary_file() {
        let dir = std::env::temp_dir().join(format!("rov-paper-atomic-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("fig.svg");
        std::fs::write(&path, "previous figure").unwrap();
        let err = crate::report::replace_atomically(&path, |tmp| {
            std::fs::write(tmp, "<svg half-writ").unwrap(); // then the disk fills up
            Err(PaperError::Setup("no space left on device".into()))
        })
        .unwrap_err();
        assert!(err.to_string().contains("no space"), "{err}");
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "previous figure");
        let names: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, ["fig.svg"], "no temporary file left");
        // A real chart replaces it whole, and the PNG keeps its format.
        let line = Line {
            name: "a".into(),
            points: vec![(0.0, 1.0), (1.0, 2.0)],
            color: RED,
        };
        line_chart(&path, "t", "x", "y", &[line], &[], false).unwrap();
        assert!(std::fs::read_to_string(&path).unwrap().starts_with("<svg"));
        let png = std::fs::read(dir.join("fig.png")).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        let mut names: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        assert_eq!(names, ["fig.png", "fig.svg"]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn extreme_values_draw_instead_of_looping_or_overflowing() {
        // Each of these once hung the log axis's tick search (a subnormal or infinite
        // range) or overflowed the backend's pixel coordinates (a point at f64::MAX).
        let dir = std::env::temp_dir().join(format!("rov-paper-extreme-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("dnn_training")).unwrap();
        for v in ["5e-324", "1e-310", "1e-300", "1e300", "1.7e308", "0"] {
            std::fs::write(
                dir.join("dnn_training/loss.csv"),
                format!("m,epoch,train_loss,test_loss\n10,1,{v},0.5\n10,2,0.1,0.2\n"),
            )
            .unwrap();
            crate::report::loss_figures(&dir).unwrap();
            assert!(
                std::fs::read_to_string(dir.join("dnn_training/fig04_train_loss.svg"))
                    .unwrap()
                    .starts_with("<svg")
            );
        }
        let sets = [
            vec![(0.0, 1e300), (1.0, -1e300)],
            vec![(0.0, 1e12), (1.0, 1e12)],
            vec![(1e15, 1.0), (1e15, 1.0 + 1e-12)],
            vec![(0.0, 5e-324), (1.0, -5e-324)],
            vec![(f64::MAX, f64::MIN), (f64::MIN, f64::MAX)],
            vec![(0.0, f64::NAN), (1.0, f64::INFINITY), (2.0, 1.0)],
        ];
        for pts in sets {
            for log in [false, true] {
                let line = Line {
                    name: "a".into(),
                    color: RGBColor(0, 0, 0),
                    points: pts.clone(),
                };
                line_chart(&dir.join("x.svg"), "t", "x", "y", &[line], &[f64::MAX], log)
                    .unwrap_or_else(|e| panic!("{pts:?} (log {log}): {e}"));
            }
            let l3: Line3 = (
                "a".into(),
                pts.iter().map(|p| (p.0, p.1, -p.1)).collect(),
                RGBColor(0, 0, 0),
            );
            trajectory_3d(&dir.join("y.svg"), "t", &[l3])
                .unwrap_or_else(|e| panic!("{pts:?} (3-D): {e}"));
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
