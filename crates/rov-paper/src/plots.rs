//! Figures as SVG and, beside each, the same figure as PNG (plotters, with the shipped
//! DejaVu Sans font so no system font library is needed).

use crate::PaperError;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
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
#[derive(Debug, Clone, PartialEq)]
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

/// A horizontal reference line (a thrust limit, a threshold) and its label, written at the
/// line's right end.
pub type HLine<'a> = (f64, &'a str);

/// A 2D line chart with optional labelled horizontal reference lines (e.g. thrust
/// limits). A series that hides under an earlier one (within 0.5 % of the axis span, on a
/// log axis of its decades, at 95 % of the points or more) is drawn dashed, legend
/// included, so that both stay visible.
///
/// # Errors
/// Drawing or file errors.
pub fn line_chart(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    lines: &[Line],
    hlines: &[HLine<'_>],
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
    hlines: &[HLine<'_>],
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
        .chain(hlines.iter().map(|h| h.0));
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
        let decades = (y_top / y0).log10();
        let dashed = coinciding(lines, |a, b| {
            a > 0.0 && b > 0.0 && (a / b).log10().abs() <= 0.005 * decades
        });
        for (l, dashed) in lines.iter().zip(dashed) {
            let points: Vec<(f64, f64)> = l
                .points
                .iter()
                .copied()
                .filter(|p| p.0.is_finite() && p.1 > 0.0 && p.1.is_finite())
                .map(|p| (p.0.clamp(x0, x1), p.1.clamp(y0, y_top)))
                .collect();
            draw_series(&mut chart, points, l, dashed).map_err(err(path))?;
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
        // Limits (thrust, thresholds) are dashed, as in the paper's figures, and labelled
        // at their right ends.
        let tag = ("sans-serif", 13)
            .into_font()
            .color(&BLACK)
            .pos(Pos::new(HPos::Right, VPos::Bottom));
        for (h, name) in hlines {
            let h = h.clamp(y0, y1);
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(x0, h), (x1, h)],
                    8,
                    6,
                    BLACK.stroke_width(1),
                ))
                .map_err(err(path))?;
            chart
                .draw_series([Text::new(name.to_string(), (x1, h), tag.clone())])
                .map_err(err(path))?;
        }
        let span = y1 - y0;
        let dashed = coinciding(lines, |a, b| (a - b).abs() <= 0.005 * span);
        for (l, dashed) in lines.iter().zip(dashed) {
            // Inside the axes' range (which stops at +-1e300): a point at f64::MAX would
            // overflow the backend's pixel coordinates.
            let points: Vec<(f64, f64)> = l
                .points
                .iter()
                .filter(|p| p.0.is_finite() && p.1.is_finite())
                .map(|p| (p.0.clamp(x0, x1), p.1.clamp(y0, y1)))
                .collect();
            draw_series(&mut chart, points, l, dashed).map_err(err(path))?;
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

/// For each line, the earlier line it hides under, if any: the same abscissae, and
/// `close` ordinates (within a line's width on the axis) at 95 % of the points or more.
fn coinciding(lines: &[Line], close: impl Fn(f64, f64) -> bool) -> Vec<Option<&str>> {
    (0..lines.len())
        .map(|i| {
            let a = &lines[i].points;
            let under = lines[..i].iter().find(|earlier| {
                let b = &earlier.points;
                if a.is_empty() || a.len() != b.len() || a.iter().zip(b).any(|(p, q)| p.0 != q.0) {
                    return false;
                }
                let near = a.iter().zip(b).filter(|(p, q)| close(p.1, q.1)).count();
                near * 100 >= a.len() * 95
            });
            under.map(|l| l.name.as_str())
        })
        .collect()
}

/// One series with its legend entry: solid, or dashed over the earlier series `over` it
/// coincides with (named in its legend entry).
fn draw_series<'a, DB, X, Y>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    points: Vec<(f64, f64)>,
    line: &Line,
    over: Option<&str>,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>>
where
    DB: DrawingBackend + 'a,
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    let c = line.color;
    let style = c.stroke_width(2);
    let dashed = over.is_some();
    let series = if dashed {
        chart.draw_series(DashedLineSeries::new(points, 10, 8, style))?
    } else {
        chart.draw_series(LineSeries::new(points, style))?
    };
    let name = match over {
        Some(under) => format!("{} (dashed: on {under})", line.name),
        None => line.name.clone(),
    };
    series.label(name).legend(move |(x, y)| {
        if dashed {
            EmptyElement::at((x, y))
                + PathElement::new(vec![(0, 0), (6, 0)], style)
                + PathElement::new(vec![(12, 0), (18, 0)], style)
        } else {
            EmptyElement::at((x, y))
                + PathElement::new(vec![(0, 0), (20, 0)], style)
                + PathElement::new(vec![(0, 0), (0, 0)], style)
        }
    });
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
    // The vertical axis is the height h = -z (NED's z points down), so that down is drawn
    // down; its ticks are labelled with z itself.
    let (h0, h1) = range(lines.iter().flat_map(|l| l.1.iter().map(|p| -p.2)));
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(10)
        .build_cartesian_3d(x0..x1, h0..h1, y0..y1)
        .map_err(err(path))?;
    chart.with_projection(|mut p| {
        p.yaw = 0.6;
        p.pitch = 0.35;
        p.scale = 0.8;
        p.into_matrix()
    });
    let depth_ticks = |h: &f64| format!("{:.1}", -h + 0.0);
    chart
        .configure_axes()
        .y_formatter(&depth_ticks)
        .draw()
        .map_err(err(path))?;
    // Axis titles beyond the axes' far ends (plotters' 3-D axes have no description
    // field), clear of the tick labels. Chart coordinates are (north, height, east).
    let label = ("sans-serif", 16).into_font().color(&BLACK);
    // With this projection the north axis is drawn along the edge at east = y1 and the
    // east axis along the edge at north = x1: each title sits at its edge's middle,
    // pushed outwards past the tick labels.
    let (dx, dy) = ((x1 - x0) * 0.3, (y1 - y0) * 0.3);
    let (xm, ym) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    chart
        .draw_series([
            Text::new("x north (m)", (xm, h0, y1 + dy), label.clone()),
            Text::new("y east (m)", (x1 + dx, h0, ym), label.clone()),
            Text::new("z (m), positive down", (x0, h1, y0), label),
        ])
        .map_err(err(path))?;
    for (name, pts, c) in lines {
        let c = *c;
        chart
            .draw_series(LineSeries::new(
                pts.iter()
                    .filter(|p| p.0.is_finite() && p.1.is_finite() && p.2.is_finite())
                    .map(|p| (p.0.clamp(x0, x1), (-p.2).clamp(h0, h1), p.1.clamp(y0, y1))),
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
                line_chart(
                    &dir.join("x.svg"),
                    "t",
                    "x",
                    "y",
                    &[line],
                    &[(f64::MAX, "max")],
                    log,
                )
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

    /// A series that lies on an earlier one (as the DNN + NMPC and dtau-hold errors of
    /// Fig. 14 do) is found, naming the one it hides under; one that leaves it on more than
    /// 5 % of the points, or has other abscissae, is not.
    #[test]
    fn a_series_hidden_under_an_earlier_one_is_found() {
        let line = |name: &str, f: &dyn Fn(usize) -> f64| Line {
            name: name.into(),
            points: (0..100).map(|i| (i as f64, f(i))).collect(),
            color: BLACK,
        };
        let lines = [
            line("a", &|i| i as f64),
            line("b", &|i| 50.0 - i as f64),
            line("a again", &|i| i as f64 + if i < 4 { 30.0 } else { 0.1 }),
            line("a apart", &|i| i as f64 + if i >= 94 { 30.0 } else { 0.0 }),
        ];
        let close = |a: f64, b: f64| (a - b).abs() <= 0.5;
        assert_eq!(coinciding(&lines, close), vec![None, None, Some("a"), None]);
        let mut shifted = line("a shifted", &|i| i as f64);
        shifted.points.iter_mut().for_each(|p| p.0 += 0.5);
        assert_eq!(
            coinciding(&[lines[0].clone(), shifted], close),
            vec![None, None]
        );
    }
}
