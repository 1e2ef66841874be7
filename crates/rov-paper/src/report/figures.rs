//! The figures of the tracking experiments and the DNN's loss curves (SVG).

use super::*;
use crate::plots::{Line, line_chart, method_color, trajectory_3d};
use crate::{Method, PaperError, RunResult};
use plotters::style::{Color, Palette, Palette99, RGBColor};
use std::path::Path;

/// Per sample: seconds since the previous solve at a solving sample, 0 elsewhere (the
/// paper's inter-event plots).
pub fn interval_series(r: &RunResult) -> Vec<(f64, f64)> {
    let mut last: Option<usize> = None;
    let mut out = Vec::with_capacity(r.trace.t.len());
    for (k, s) in r.trace.steps.iter().enumerate() {
        let v = if s.solved {
            let v = last.map_or(0.0, |l| (k - l) as f64 * 0.5);
            last = Some(k);
            v
        } else {
            0.0
        };
        out.push((r.trace.t[k], v));
    }
    out
}

pub(crate) fn line(name: &str, points: Vec<(f64, f64)>) -> Line {
    Line {
        name: name.to_string(),
        color: method_color(name),
        points,
    }
}

/// Figures of one tracking scenario (Figs. 12-16, 17-21 or 22-26); returns the files
/// written, relative to `out`.
///
/// # Errors
/// Drawing errors.
pub fn tracking_figures(
    out: &Path,
    first_fig: usize,
    scenario: &str,
    rows: &[(Method, Outcome)],
) -> Result<Vec<String>, PaperError> {
    let runs: Vec<&RunResult> = rows
        .iter()
        .filter(|(m, _)| Method::TABLE_WITH_HOLDS.contains(m))
        .filter_map(|(_, o)| o.as_ref().ok())
        .collect();
    let mut files = Vec::new();
    let Some(first) = runs.first() else {
        return Ok(files);
    };
    let name = |n: usize, suffix: &str| format!("tracking/fig{n:02}_{scenario}{suffix}.svg");
    // 3D trajectories.
    let mut l3 = vec![(
        "desired".to_string(),
        first
            .desired
            .iter()
            .map(|p| (p[0], p[1], p[2]))
            .collect::<Vec<_>>(),
        method_color("desired"),
    )];
    for r in &runs {
        l3.push((
            r.method.name().to_string(),
            r.trace
                .x
                .iter()
                .take(r.desired.len())
                .map(|x| (x[0], x[1], x[2]))
                .collect(),
            method_color(r.method.name()),
        ));
    }
    let f = name(first_fig, "");
    trajectory_3d(
        &out.join(&f),
        &format!(
            "Fig. {first_fig}: 3D tracking ({})",
            scenario.replace('_', " ")
        ),
        &l3,
    )?;
    files.push(f);
    // Position tracking per axis.
    for (axis, label) in ["xi", "eta", "zeta"].iter().enumerate() {
        let mut lines = vec![line(
            "desired",
            first
                .desired
                .iter()
                .zip(&first.trace.t)
                .map(|(p, t)| (*t, p[axis]))
                .collect(),
        )];
        for r in &runs {
            lines.push(line(
                r.method.name(),
                r.trace
                    .t
                    .iter()
                    .zip(&r.trace.x)
                    .map(|(t, x)| (*t, x[axis]))
                    .collect(),
            ));
        }
        let f = name(first_fig + 1, &format!("_{label}"));
        line_chart(
            &out.join(&f),
            &format!("Fig. {}: {label} tracking", first_fig + 1),
            "t (s)",
            &format!("{label} (m)"),
            &lines,
            &[],
            false,
        )?;
        files.push(f);
    }
    // Errors (log scale shows both the transient and the millimetre steady state).
    let lines: Vec<Line> = runs
        .iter()
        .map(|r| {
            line(
                r.method.name(),
                r.trace
                    .t
                    .iter()
                    .copied()
                    .zip(r.position_error.iter().copied())
                    .collect(),
            )
        })
        .collect();
    let f = name(first_fig + 2, "");
    line_chart(
        &out.join(&f),
        &format!("Fig. {}: 3D position error", first_fig + 2),
        "t (s)",
        "error (m)",
        &lines,
        &[],
        true,
    )?;
    files.push(f);
    // Thruster forces with their limits.
    for r in &runs {
        let lines: Vec<Line> = (0..6)
            .map(|i| Line {
                name: format!("f{}", i + 1),
                color: rgb(Palette99::pick(i).to_rgba().rgb()),
                points: r
                    .trace
                    .t
                    .iter()
                    .zip(&r.trace.actuators)
                    .map(|(t, f)| (*t, f[i]))
                    .collect(),
            })
            .collect();
        let f = name(first_fig + 3, &format!("_{}", file_tag(r.method)));
        line_chart(
            &out.join(&f),
            &format!(
                "Fig. {}: thruster forces, {}",
                first_fig + 3,
                r.method.name()
            ),
            "t (s)",
            "force (N)",
            &lines,
            &[
                (3600.0, "f1-f4 limit +3600 N"),
                (-3600.0, "f1-f4 limit -3600 N"),
                (2600.0, "f5, f6 limit +2600 N"),
                (-2600.0, "f5, f6 limit -2600 N"),
            ],
            false,
        )?;
        files.push(f);
    }
    // Trigger intervals.
    let lines: Vec<Line> = runs
        .iter()
        .filter(|r| {
            matches!(
                r.method,
                Method::Enmpc | Method::DnnEnmpc | Method::DnnEnmpcDtau
            )
        })
        .map(|r| line(r.method.name(), interval_series(r)))
        .collect();
    let f = name(first_fig + 4, "");
    line_chart(
        &out.join(&f),
        &format!("Fig. {}: triggering interval", first_fig + 4),
        "t (s)",
        "interval (s)",
        &lines,
        &[],
        false,
    )?;
    files.push(f);
    Ok(files)
}

/// A method's name as a file-name fragment (`DNN_ENMPC`, `DNN_ENMPC_dtau_hold`).
pub fn file_tag(m: Method) -> String {
    m.name()
        .replace('+', "_")
        .replace(" (", "_")
        .replace(')', "")
        .replace(' ', "_")
}

/// An RGB triple as a plotters colour.
pub(crate) fn rgb((r, g, b): (u8, u8, u8)) -> RGBColor {
    RGBColor(r, g, b)
}

/// One network width's loss curve from `loss.csv`: `m`, then (epoch, train loss, test
/// loss) per row in file order.
pub type LossCurve = (String, Vec<(f64, f64, f64)>);

/// Parses the loss file `dnn_training/loss.csv` (header `m,epoch,train_loss,test_loss`,
/// then one row per epoch, grouped by m).
///
/// # Errors
/// [`PaperError::Setup`] naming the line for a wrong header, a row without 4 columns, a
/// number that does not parse, a non-finite or negative loss, or an epoch that is not a
/// positive integer below 10^9.
pub fn parse_loss_csv(text: &str) -> Result<Vec<LossCurve>, PaperError> {
    let mut lines = text.lines();
    let bad =
        |line: usize, what: String| PaperError::Setup(format!("loss.csv line {line}: {what}"));
    match lines.next() {
        Some(h) if h.trim() == "m,epoch,train_loss,test_loss" => {}
        other => {
            return Err(bad(
                1,
                format!("expected the header m,epoch,train_loss,test_loss, found {other:?}"),
            ));
        }
    }
    let mut curves: Vec<LossCurve> = Vec::new();
    for (n, l) in lines.enumerate() {
        let line = n + 2;
        if l.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = l.split(',').map(str::trim).collect();
        if f.len() != 4 {
            return Err(bad(line, format!("expected 4 columns, found {}", f.len())));
        }
        let number = |s: &str| {
            s.parse::<f64>()
                .map_err(|_| bad(line, format!("{:?} is not a number", printable(s))))
        };
        let epoch = f[1]
            .parse::<u32>()
            .ok()
            .filter(|e| (1..1_000_000_000).contains(e))
            .ok_or_else(|| {
                bad(
                    line,
                    format!("epoch {:?} is not a positive integer", printable(f[1])),
                )
            })?;
        let (tr, te) = (number(f[2])?, number(f[3])?);
        if !(tr.is_finite() && te.is_finite() && tr >= 0.0 && te >= 0.0) {
            return Err(bad(
                line,
                format!("losses must be finite and >= 0, found {tr}, {te}"),
            ));
        }
        let m = printable(f[0]);
        if curves.last().is_none_or(|c| c.0 != m) {
            curves.push((m, Vec::new()));
        }
        if let Some(c) = curves.last_mut() {
            c.1.push((f64::from(epoch), tr, te));
        }
    }
    Ok(curves)
}

/// Control characters escaped (a file's text goes into error messages and legends).
fn printable(s: &str) -> String {
    dual_loop::config::printable(s)
}

/// Figs. 4 and 5 from `dnn_training/loss.csv` (training and test loss per epoch, per m).
///
/// # Errors
/// A missing or malformed loss file ([`parse_loss_csv`]), drawing errors.
pub fn loss_figures(out: &Path) -> Result<(), PaperError> {
    let path = out.join("dnn_training/loss.csv");
    let text = crate::report::read_text(&path)?;
    let curves =
        parse_loss_csv(&text).map_err(|e| PaperError::Setup(format!("{}: {e}", path.display())))?;
    let colors = [
        RGBColor(0, 150, 0),
        RGBColor(0, 70, 220),
        RGBColor(230, 60, 200),
        RGBColor(220, 0, 0),
    ];
    let mut train: Vec<Line> = Vec::new();
    let mut test: Vec<Line> = Vec::new();
    for (i, (m, rows)) in curves.iter().enumerate() {
        let color = colors[i % 4];
        train.push(Line {
            name: format!("m = {m}"),
            color,
            points: rows.iter().map(|r| (r.0, r.1)).collect(),
        });
        test.push(Line {
            name: format!("m = {m}"),
            color,
            points: rows.iter().map(|r| (r.0, r.2)).collect(),
        });
    }
    line_chart(
        &out.join("dnn_training/fig04_train_loss.svg"),
        "Fig. 4: training loss",
        "epoch",
        "MSE (normalised)",
        &train,
        &[],
        true,
    )?;
    line_chart(
        &out.join("dnn_training/fig05_test_loss.svg"),
        "Fig. 5: test loss",
        "epoch",
        "MSE (normalised)",
        &test,
        &[],
        true,
    )?;
    Ok(())
}
