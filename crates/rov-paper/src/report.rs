//! The experiments behind Tables 2-4 and Figs. 8-29, their CSV files and the report.

use crate::{DisturbanceKind, Method, PaperError, RunOptions, RunResult, Scenario, run};
use dual_loop::metrics::ErrorStats;
use nn_infer::Mlp;
use std::fmt::Write as _;
use std::path::Path;

/// One row of the paper's tables: (method, avg, max, min, rmse, iterations).
pub type PaperRow = (&'static str, f64, f64, f64, f64, usize);

/// The paper's Tables 2-4, per scenario.
pub const PAPER_TABLES: [(&str, [PaperRow; 4]); 3] = [
    (
        "no_disturbance",
        [
            ("NMPC", 0.05, 0.0529, 0.0467, 0.0499, 800),
            ("ENMPC", 0.0538, 0.1667, 0.0183, 0.0571, 731),
            ("DNN+NMPC", 0.0038, 0.0039, 0.0037, 0.0038, 800),
            ("DNN+ENMPC", 0.0039, 0.0045, 0.0033, 0.0040, 479),
        ],
    ),
    (
        "gaussian_noise",
        [
            ("NMPC", 0.05, 0.0539, 0.0455, 0.0499, 800),
            ("ENMPC", 0.0542, 0.1946, 0.0174, 0.0579, 732),
            ("DNN+NMPC", 0.0039, 0.0051, 0.0023, 0.0039, 800),
            ("DNN+ENMPC", 0.0041, 0.0099, 0.0012, 0.0042, 481),
        ],
    ),
    (
        "ocean_current",
        [
            ("NMPC", 0.0524, 0.0612, 0.0336, 0.0529, 800),
            ("ENMPC", 0.0627, 0.1957, 0.0218, 0.0689, 718),
            ("DNN+NMPC", 0.0492, 0.0671, 0.0034, 0.0509, 800),
            ("DNN+ENMPC", 0.0495, 0.0676, 0.0039, 0.0512, 546),
        ],
    ),
];

/// Eq. 41's noise seed used by the reproduction.
pub const NOISE_SEED: u64 = 41;

/// The three Sec. 4.2 scenarios in table order.
pub fn table_scenarios() -> [Scenario; 3] {
    [
        Scenario::sec42(DisturbanceKind::None),
        Scenario::sec42(DisturbanceKind::GaussianNoise { seed: NOISE_SEED }),
        Scenario::sec42(DisturbanceKind::OceanCurrent),
    ]
}

/// A run that finished, or the reason it stopped (a diverged run is a result too).
pub type Outcome = Result<RunResult, PaperError>;

/// `method,avg_m,max_m,min_m,rmse_m,iterations` rows; `window` picks the statistics.
pub fn table_csv(rows: &[(Method, &Outcome)], window: bool) -> String {
    let mut s = String::from("method,avg_m,max_m,min_m,rmse_m,iterations\n");
    for (m, o) in rows {
        match o {
            Ok(r) => match if window { r.window } else { r.whole } {
                Some(st) => {
                    let _ = writeln!(
                        s,
                        "{},{:.6},{:.6},{:.6},{:.6},{}",
                        m.name(),
                        st.avg,
                        st.max,
                        st.min,
                        st.rmse,
                        r.solves
                    );
                }
                None => {
                    let _ = writeln!(s, "{},nan,nan,nan,nan,{}", m.name(), r.solves);
                }
            },
            Err(_) => {
                let _ = writeln!(s, "{},nan,nan,nan,nan,0", m.name());
            }
        }
    }
    s
}

/// Per-sample series of a run: time, position, desired position, error, commanded and
/// realised tau, thruster forces, whether the controller solved.
pub fn series_csv(r: &RunResult) -> String {
    let mut s = String::from(
        "t,xi,eta,zeta,theta,psi,u,v,w,q,r,xi_d,eta_d,zeta_d,error_m,tau_x,tau_y,tau_z,tau_m,tau_n,f1,f2,f3,f4,f5,f6,solved\n",
    );
    for k in 0..r.trace.t.len() {
        let x = &r.trace.x[k];
        let _ = write!(s, "{}", r.trace.t[k]);
        for v in x.iter() {
            let _ = write!(s, ",{v:.9}");
        }
        for v in r.desired[k] {
            let _ = write!(s, ",{v:.9}");
        }
        let _ = write!(s, ",{:.9}", r.position_error[k]);
        for v in r.trace.realised[k].iter() {
            let _ = write!(s, ",{v:.6}");
        }
        for v in &r.trace.actuators[k] {
            let _ = write!(s, ",{v:.6}");
        }
        let _ = writeln!(s, ",{}", u8::from(r.trace.steps[k].solved));
    }
    s
}

/// Writes `text` to `dir/name`, creating `dir`.
///
/// # Errors
/// [`PaperError::Setup`] with the path when the file cannot be written.
pub fn write(dir: &Path, name: &str, text: &str) -> Result<(), PaperError> {
    std::fs::create_dir_all(dir)
        .map_err(|e| PaperError::Setup(format!("{}: {e}", dir.display())))?;
    let p = dir.join(name);
    std::fs::write(&p, text).map_err(|e| PaperError::Setup(format!("{}: {e}", p.display())))
}

fn fmt_stats(st: Option<ErrorStats>) -> String {
    match st {
        Some(s) => format!("{:.4} | {:.4} | {:.4} | {:.4}", s.avg, s.max, s.min, s.rmse),
        None => "- | - | - | -".into(),
    }
}

/// Results of the Sec. 4.2 comparison: per scenario, per method.
pub struct TrackingResults {
    /// (scenario name, [(method, outcome)]).
    pub scenarios: Vec<(String, Vec<(Method, Outcome)>)>,
}

/// Runs the four table methods (and the LMPC teacher rows) on the three scenarios,
/// writing tables and series under `out`.
///
/// # Errors
/// File errors; failed runs are recorded as outcomes, not raised.
pub fn tracking(
    dnn: &Mlp,
    out: &Path,
    progress: &mut dyn FnMut(&str),
) -> Result<TrackingResults, PaperError> {
    let mut all = Vec::new();
    for (i, sc) in table_scenarios().iter().enumerate() {
        let mut rows = Vec::new();
        for m in Method::TABLE
            .into_iter()
            .chain([Method::LmpcNmpc, Method::LmpcEnmpc])
        {
            progress(&format!("tracking: {} / {}", sc.name, m.name()));
            let o = run(m, sc, Some(dnn), &RunOptions::default());
            if let Ok(r) = &o {
                write(
                    &out.join("tracking"),
                    &format!("{}_{}.csv", sc.name, m.name().replace('+', "_")),
                    &series_csv(r),
                )?;
            }
            rows.push((m, o));
        }
        let table: Vec<(Method, &Outcome)> = rows
            .iter()
            .filter(|(m, _)| Method::TABLE.contains(m))
            .map(|(m, o)| (*m, o))
            .collect();
        write(
            out,
            &format!("table{}.csv", i + 2),
            &table_csv(&table, true),
        )?;
        write(
            out,
            &format!("table{}_whole.csv", i + 2),
            &table_csv(&table, false),
        )?;
        let extra: Vec<(Method, &Outcome)> = rows.iter().map(|(m, o)| (*m, o)).collect();
        write(
            out,
            &format!("table{}_with_teacher.csv", i + 2),
            &table_csv(&extra, true),
        )?;
        all.push((sc.name.clone(), rows));
    }
    Ok(TrackingResults { scenarios: all })
}

/// Sec. 4.1: DNN + NMPC from x1..x4 on eq. 39 (Figs. 8, 9).
///
/// # Errors
/// File errors.
pub fn multi_start(dnn: &Mlp, out: &Path) -> Result<Vec<(String, Outcome)>, PaperError> {
    let mut res = Vec::new();
    for i in 0..4 {
        let sc =
            Scenario::sec41(i).ok_or_else(|| PaperError::UnknownScenario(format!("x{}", i + 1)))?;
        let o = run(Method::DnnNmpc, &sc, Some(dnn), &RunOptions::default());
        if let Ok(r) = &o {
            write(
                &out.join("multi_start"),
                &format!("{}.csv", sc.name),
                &series_csv(r),
            )?;
        }
        res.push((sc.name.clone(), o));
    }
    Ok(res)
}

/// Figs. 10, 11: DNN + ENMPC solves and error against the trigger threshold.
///
/// # Errors
/// File errors.
pub fn threshold_sweep(
    dnn: &Mlp,
    sigmas: &[f64],
    out: &Path,
) -> Result<Vec<(f64, Outcome)>, PaperError> {
    let sc = Scenario::sec42(DisturbanceKind::None);
    let mut csv = String::from("sigma,solves,avg_m,max_m,rmse_m,whole_max_m,status\n");
    let mut res = Vec::new();
    for &s in sigmas {
        let opts = RunOptions {
            sigma_velocity: s,
            ..Default::default()
        };
        let o = run(Method::DnnEnmpc, &sc, Some(dnn), &opts);
        match &o {
            Ok(r) => {
                let w = r
                    .window
                    .map_or((f64::NAN, f64::NAN, f64::NAN), |w| (w.avg, w.max, w.rmse));
                let wm = r.whole.map_or(f64::NAN, |w| w.max);
                let _ = writeln!(
                    csv,
                    "{s},{},{:.6},{:.6},{:.6},{:.6},ok",
                    r.solves, w.0, w.1, w.2, wm
                );
            }
            Err(e) => {
                let _ = writeln!(
                    csv,
                    "{s},0,nan,nan,nan,nan,\"{}\"",
                    e.to_string().replace('"', "'")
                );
            }
        }
        res.push((s, o));
    }
    write(&out.join("threshold_sweep"), "sweep.csv", &csv)?;
    Ok(res)
}

/// Sec. 4.2.4: DNN + ENMPC with and without the centre-of-mass shift (Figs. 27-29).
///
/// # Errors
/// File errors.
pub fn com_shift(dnn: &Mlp, out: &Path) -> Result<Vec<(bool, Outcome)>, PaperError> {
    let mut res = Vec::new();
    for shift in [false, true] {
        let sc = Scenario::sec424(shift);
        let o = run(Method::DnnEnmpc, &sc, Some(dnn), &RunOptions::default());
        if let Ok(r) = &o {
            write(
                &out.join("com_shift"),
                &format!("{}.csv", sc.name),
                &series_csv(r),
            )?;
        }
        res.push((shift, o));
    }
    Ok(res)
}

fn outcome_line(o: &Outcome) -> String {
    match o {
        Ok(r) => format!(
            "{} | {} | {}",
            fmt_stats(r.window),
            r.solves,
            r.failures.len()
        ),
        Err(e) => format!("stopped: {e} | - | -"),
    }
}

/// The markdown report: every table beside the paper's, the other experiments, and the
/// paper's claims marked reproduced or not.
pub fn render_report(
    tracking: &TrackingResults,
    multi: &[(String, Outcome)],
    sweep: &[(f64, Outcome)],
    com: &[(bool, Outcome)],
    dnn_losses: Option<&str>,
) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Reproduction report: DNN + ENMPC for a 5-DOF ROV\n");
    let _ = writeln!(
        s,
        "Generated by `cargo run --release --example paper`. Statistics of the 3D position error over the steady-state window t in [100, 400) s (the paper's Max of 0.0039 m for DNN + NMPC is far below the 1.41 m initial offset, so its statistics must exclude the transient; interpretation.md). Whole-run statistics are in `table*_whole.csv`. Iterations = inner-loop (or single-loop) optimisations solved.\n"
    );
    for (i, (name, rows)) in tracking.scenarios.iter().enumerate() {
        let _ = writeln!(s, "## Table {}: {}\n", i + 2, name.replace('_', " "));
        let _ = writeln!(
            s,
            "| method | ours avg | max | min | rmse | iterations | failed solves | paper avg | max | min | rmse | iterations |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|---|");
        for (m, o) in rows {
            let paper = PAPER_TABLES[i].1.iter().find(|p| p.0 == m.name());
            let p = paper.map_or("- | - | - | - | -".to_string(), |p| {
                format!("{} | {} | {} | {} | {}", p.1, p.2, p.3, p.4, p.5)
            });
            let label = if Method::TABLE.contains(m) {
                m.name().to_string()
            } else {
                format!("{} (extra: the DNN's teacher)", m.name())
            };
            let _ = writeln!(s, "| {label} | {} | {p} |", outcome_line(o));
        }
        let _ = writeln!(s);
    }
    let _ = writeln!(s, "## Sec. 4.1: DNN + NMPC from four starts (eq. 39)\n");
    let _ = writeln!(
        s,
        "| start | avg | max | min | rmse | iterations | failed solves |\n|---|---|---|---|---|---|---|"
    );
    for (n, o) in multi {
        let _ = writeln!(s, "| {n} | {} |", outcome_line(o));
    }
    let _ = writeln!(
        s,
        "\n## Figs. 10, 11: DNN + ENMPC against the trigger threshold (eq. 40, no disturbance)\n"
    );
    let _ = writeln!(
        s,
        "| sigma | avg | max | min | rmse | iterations | failed solves |\n|---|---|---|---|---|---|---|"
    );
    for (sig, o) in sweep {
        let _ = writeln!(s, "| {sig} | {} |", outcome_line(o));
    }
    let _ = writeln!(s, "\n## Sec. 4.2.4: centre-of-mass shift (DNN + ENMPC)\n");
    let _ = writeln!(
        s,
        "| case | avg | max | min | rmse | iterations | failed solves |\n|---|---|---|---|---|---|---|"
    );
    for (shift, o) in com {
        let _ = writeln!(
            s,
            "| {} | {} |",
            if *shift {
                "x_g = 0.05 m, z_g = 0.1 m"
            } else {
                "no shift"
            },
            outcome_line(o)
        );
    }
    if let Some(l) = dnn_losses {
        let _ = writeln!(
            s,
            "\n## Figs. 4, 5: DNN training (final epoch)\n\n```\n{l}```"
        );
    }
    s.push_str(&claims(tracking, com));
    s
}

fn stat(t: &TrackingResults, scen: usize, m: Method) -> Option<(f64, usize)> {
    t.scenarios
        .get(scen)?
        .1
        .iter()
        .find(|(mm, _)| *mm == m)
        .and_then(|(_, o)| o.as_ref().ok())
        .and_then(|r| r.window.map(|w| (w.avg, r.solves)))
}

fn tv(t: &TrackingResults, scen: usize, m: Method) -> Option<f64> {
    t.scenarios
        .get(scen)?
        .1
        .iter()
        .find(|(mm, _)| *mm == m)
        .and_then(|(_, o)| o.as_ref().ok())
        .map(|r| r.thruster_variation.iter().sum())
}

fn claims(t: &TrackingResults, com: &[(bool, Outcome)]) -> String {
    let mut s =
        String::from("\n## The paper's claims\n\n| claim | verdict | evidence |\n|---|---|---|\n");
    let mut better = Vec::new();
    let mut fewer = Vec::new();
    let mut smoother = Vec::new();
    for i in 0..3 {
        if let (Some(d), Some(n), Some(e)) = (
            stat(t, i, Method::DnnEnmpc),
            stat(t, i, Method::Nmpc),
            stat(t, i, Method::Enmpc),
        ) {
            better.push((i, d.0 < n.0 && d.0 < e.0, d.0, n.0, e.0));
            fewer.push((i, d.1 < e.1, d.1, e.1));
        }
        if let (Some(a), Some(b)) = (tv(t, i, Method::DnnEnmpc), tv(t, i, Method::Enmpc)) {
            smoother.push((i, a < b, a, b));
        }
    }
    let names = ["no disturbance", "Gaussian noise", "ocean current"];
    let ev = |v: &[(usize, bool, f64, f64, f64)]| {
        v.iter()
            .map(|(i, _, d, n, e)| {
                format!(
                    "{}: DNN+ENMPC {d:.4} m vs NMPC {n:.4} m, ENMPC {e:.4} m",
                    names[*i]
                )
            })
            .collect::<Vec<_>>()
            .join("; ")
    };
    let all = |v: &[bool]| !v.is_empty() && v.iter().all(|b| *b);
    let _ = writeln!(
        s,
        "| DNN + ENMPC tracks better than the single-loop NMPC and ENMPC | {} | {} |",
        if all(&better.iter().map(|b| b.1).collect::<Vec<_>>()) {
            "reproduced"
        } else {
            "not reproduced"
        },
        ev(&better)
    );
    let _ = writeln!(
        s,
        "| DNN + ENMPC needs fewer optimisations than ENMPC | {} | {} |",
        if all(&fewer.iter().map(|b| b.1).collect::<Vec<_>>()) {
            "reproduced"
        } else {
            "not reproduced"
        },
        fewer
            .iter()
            .map(|(i, _, d, e)| format!("{}: {d} vs {e}", names[*i]))
            .collect::<Vec<_>>()
            .join("; ")
    );
    let _ = writeln!(
        s,
        "| DNN + ENMPC reduces thruster oscillation compared with ENMPC | {} | total variation of the six thruster forces, N: {} |",
        if all(&smoother.iter().map(|b| b.1).collect::<Vec<_>>()) {
            "reproduced"
        } else {
            "not reproduced"
        },
        smoother
            .iter()
            .map(|(i, _, a, b)| format!("{}: {a:.0} vs {b:.0}", names[*i]))
            .collect::<Vec<_>>()
            .join("; ")
    );
    if let (Some(d), Some(l)) = (stat(t, 0, Method::DnnNmpc), stat(t, 0, Method::LmpcNmpc)) {
        let _ = writeln!(
            s,
            "| the DNN replaces the outer LMPC with little loss | {} | DNN+NMPC {:.4} m vs LMPC+NMPC {:.4} m (no disturbance) |",
            if d.0 < 3.0 * l.0 + 0.005 {
                "reproduced"
            } else {
                "not reproduced"
            },
            d.0,
            l.0
        );
    }
    if let [(false, Ok(a)), (true, Ok(b))] = com {
        let (ea, eb) = (
            a.window.map_or(f64::NAN, |w| w.max),
            b.window.map_or(f64::NAN, |w| w.max),
        );
        let _ = writeln!(
            s,
            "| with the CoM shift the error stays below 0.02 m but is larger, and more triggers are needed | {} | max error {ea:.4} vs {eb:.4} m; solves {} vs {} |",
            if eb < 0.02 && eb >= ea && b.solves >= a.solves {
                "reproduced"
            } else {
                "not reproduced"
            },
            a.solves,
            b.solves
        );
    }
    s
}
