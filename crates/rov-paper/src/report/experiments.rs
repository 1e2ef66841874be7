//! Running the paper's experiments: the Sec. 4.2 comparison, the four starts, the threshold
//! sweep, the centre-of-mass shift and the LMPC-vs-DNN timing, each writing its CSV and figures.

use super::figures::rgb;
use super::*;
use crate::plots::{Line, line_chart, method_color, trajectory_3d};
use crate::{DisturbanceKind, Method, PaperError, RunOptions, RunResult, Scenario, run};
use nn_infer::Mlp;
use plotters::style::{Color, RGBColor};
use std::fmt::Write as _;
use std::path::Path;

/// Runs independent (method, scenario, options) jobs on the current rayon pool; the
/// outcomes come back in job order and each run is deterministic (seeded noise, no shared
/// state), so the results do not depend on the number of threads (tested).
pub fn par_runs(dnn: &Mlp, jobs: Vec<(Method, Scenario, RunOptions)>) -> Vec<Outcome> {
    use rayon::prelude::*;
    jobs.into_par_iter()
        .map(|(m, sc, opts)| run(m, &sc, Some(dnn), &opts))
        .collect()
}

/// Runs `f` with the sweeps on `threads` worker threads (1 = sequential).
///
/// # Errors
/// [`PaperError::Setup`] if the thread pool cannot be built.
pub fn with_threads<R: Send>(
    threads: usize,
    f: impl FnOnce() -> R + Send,
) -> Result<R, PaperError> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build()
        .map_err(|e| PaperError::Setup(format!("thread pool: {e}")))?;
    Ok(pool.install(f))
}

/// Sets the number of worker threads of every later sweep in this process (the global
/// rayon pool; call it once, before the first sweep).
///
/// # Errors
/// [`PaperError::Setup`] if the pool was already built.
pub fn use_threads(threads: usize) -> Result<(), PaperError> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build_global()
        .map_err(|e| PaperError::Setup(format!("thread pool: {e}")))
}

/// Results of the Sec. 4.2 comparison: per scenario, per method.
pub struct TrackingResults {
    /// (scenario name, [(method, outcome)]).
    pub scenarios: Vec<(String, Vec<(Method, Outcome)>)>,
    /// Figure files written (relative to the output folder).
    pub figures: Vec<String>,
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
    let mut figures: Vec<String> = Vec::new();
    let methods: Vec<Method> = Method::TABLE_WITH_HOLDS
        .into_iter()
        .chain([Method::LmpcNmpc, Method::LmpcEnmpc, Method::LmpcEnmpcDtau])
        .collect();
    for (i, sc) in table_scenarios().iter().enumerate() {
        progress(&format!(
            "tracking: {} ({} methods in parallel)",
            sc.name,
            methods.len()
        ));
        let jobs: Vec<_> = methods
            .iter()
            .map(|m| (*m, sc.clone(), RunOptions::default()))
            .collect();
        let outcomes = par_runs(dnn, jobs);
        let mut rows = Vec::new();
        for (m, o) in methods.iter().copied().zip(outcomes) {
            if let Ok(r) = &o {
                write(
                    &out.join("tracking"),
                    &format!("{}_{}.csv", sc.name, super::figures::file_tag(m)),
                    &series_csv(r),
                )?;
            }
            rows.push((m, o));
        }
        let table: Vec<(Method, &Outcome)> = rows
            .iter()
            .filter(|(m, _)| Method::TABLE_WITH_HOLDS.contains(m))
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
        figures.extend(tracking_figures(out, [12, 17, 22][i], &sc.name, &rows)?);
        all.push((sc.name.clone(), rows));
    }
    Ok(TrackingResults {
        scenarios: all,
        figures,
    })
}

/// Sec. 4.1: DNN + NMPC from x1..x4 on eq. 39 (Figs. 8, 9).
///
/// # Errors
/// File errors.
pub fn multi_start(dnn: &Mlp, out: &Path) -> Result<Vec<(String, Outcome)>, PaperError> {
    let mut res = Vec::new();
    let scenarios = (0..4)
        .map(|i| {
            Scenario::sec41(i).ok_or_else(|| PaperError::UnknownScenario(format!("x{}", i + 1)))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let jobs = scenarios
        .iter()
        .map(|sc| (Method::DnnNmpc, sc.clone(), RunOptions::default()))
        .collect();
    for (sc, o) in scenarios.iter().zip(par_runs(dnn, jobs)) {
        if let Ok(r) = &o {
            write(
                &out.join("multi_start"),
                &format!("{}.csv", sc.name),
                &series_csv(r),
            )?;
        }
        res.push((sc.name.clone(), o));
    }
    let ok: Vec<&RunResult> = res.iter().filter_map(|(_, o)| o.as_ref().ok()).collect();
    if let Some(first) = ok.first() {
        let mut l3 = vec![(
            "desired".to_string(),
            first
                .desired
                .iter()
                .map(|p| (p[0], p[1], p[2]))
                .collect::<Vec<_>>(),
            method_color("desired"),
        )];
        let colors = [
            RGBColor(0, 70, 220),
            RGBColor(220, 0, 0),
            RGBColor(0, 150, 0),
            RGBColor(230, 60, 200),
        ];
        let mut errs = Vec::new();
        for (i, r) in ok.iter().enumerate() {
            l3.push((
                format!("x{}", i + 1),
                r.trace
                    .x
                    .iter()
                    .take(r.desired.len())
                    .map(|x| (x[0], x[1], x[2]))
                    .collect(),
                colors[i % 4],
            ));
            errs.push(Line {
                name: format!("x{}", i + 1),
                color: colors[i % 4],
                points: r
                    .trace
                    .t
                    .iter()
                    .copied()
                    .zip(r.position_error.iter().copied())
                    .collect(),
            });
        }
        trajectory_3d(
            &out.join("multi_start/fig08_multi_start.svg"),
            "Fig. 8: DNN + NMPC from four starts",
            &l3,
        )?;
        line_chart(
            &out.join("multi_start/fig09_multi_start_errors.svg"),
            "Fig. 9: position errors, DNN + NMPC",
            "t (s)",
            "error (m)",
            &errs,
            &[],
            true,
        )?;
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
) -> Result<Vec<(f64, Method, Outcome)>, PaperError> {
    let sc = Scenario::sec42(DisturbanceKind::None);
    let mut csv = String::from(
        "sigma,hold,solves,avg_m,max_m,rmse_m,whole_max_m,mean_increment_m_s,status\n",
    );
    let mut res = Vec::new();
    let grid: Vec<(Method, f64)> = [Method::DnnEnmpc, Method::DnnEnmpcDtau]
        .into_iter()
        .flat_map(|m| sigmas.iter().map(move |s| (m, *s)))
        .collect();
    let jobs = grid
        .iter()
        .map(|(m, s)| (*m, sc.clone(), RunOptions::with_sigma(*s)))
        .collect();
    let mut outcomes = par_runs(dnn, jobs).into_iter();
    for method in [Method::DnnEnmpc, Method::DnnEnmpcDtau] {
        let hold = if method.holds_decision() {
            "dtau"
        } else {
            "last tau"
        };
        for &s in sigmas {
            let o = outcomes
                .next()
                .ok_or_else(|| PaperError::Setup("sweep: missing outcome".into()))?;
            match &o {
                Ok(r) => {
                    let w = r
                        .window
                        .map_or((f64::NAN, f64::NAN, f64::NAN), |w| (w.avg, w.max, w.rmse));
                    let wm = r.whole.map_or(f64::NAN, |w| w.max);
                    let _ = writeln!(
                        csv,
                        "{s},{hold},{},{:.6},{:.6},{:.6},{:.6},{:.6},ok",
                        r.solves,
                        w.0,
                        w.1,
                        w.2,
                        wm,
                        steady_mean(r, &r.increment_norm)
                    );
                }
                Err(e) => {
                    let _ = writeln!(
                        csv,
                        "{s},{hold},0,nan,nan,nan,nan,nan,\"{}\"",
                        e.to_string().replace('"', "'")
                    );
                }
            }
            res.push((s, method, o));
        }
    }
    write(&out.join("threshold_sweep"), "sweep.csv", &csv)?;
    let pts = |m: Method, f: &dyn Fn(&RunResult) -> f64| {
        res.iter()
            .filter(|(_, mm, _)| *mm == m)
            .filter_map(|(s, _, o)| o.as_ref().ok().map(|r| (*s, f(r))))
            .collect::<Vec<_>>()
    };
    let both = [Method::DnnEnmpc, Method::DnnEnmpcDtau];
    let solves: Vec<Line> = both
        .iter()
        .map(|m| Line {
            name: m.name().into(),
            color: method_color(m.name()),
            points: pts(*m, &|r| r.solves as f64),
        })
        .collect();
    line_chart(
        &out.join("threshold_sweep/fig10_threshold_solves.svg"),
        "Fig. 10: solves against the threshold",
        "sigma (m/s)",
        "solves in 800 samples",
        &solves,
        &[],
        false,
    )?;
    let mut errors = Vec::new();
    for m in both {
        errors.push(Line {
            name: format!("{} avg", m.name()),
            color: method_color(m.name()),
            points: pts(m, &|r| r.window.map_or(f64::NAN, |w| w.avg)),
        });
        errors.push(Line {
            name: format!("{} max", m.name()),
            color: rgb(method_color(m.name()).mix(0.5).rgb()),
            points: pts(m, &|r| r.window.map_or(f64::NAN, |w| w.max)),
        });
    }
    line_chart(
        &out.join("threshold_sweep/fig11_threshold_error.svg"),
        "Fig. 11: position error against the threshold",
        "sigma (m/s)",
        "error in [100, 400) s (m)",
        &errors,
        &[],
        false,
    )?;
    Ok(res)
}

/// The mean of a per-sample series over the run's steady-state window (NaN if empty).
pub fn steady_mean(r: &RunResult, series: &[f64]) -> f64 {
    let first = r.trace.t.partition_point(|t| *t < r.window_start);
    let tail = series.get(first..).unwrap_or(&[]);
    if tail.is_empty() {
        f64::NAN
    } else {
        tail.iter().sum::<f64>() / tail.len() as f64
    }
}

/// The fraction of steady-state samples whose value is below `bound`.
pub fn steady_fraction_below(r: &RunResult, series: &[f64], bound: f64) -> f64 {
    let first = r.trace.t.partition_point(|t| *t < r.window_start);
    let tail = series.get(first..).unwrap_or(&[]);
    tail.iter().filter(|v| **v < bound).count() as f64 / tail.len().max(1) as f64
}

/// One labelled row of the sensitivity study: what was changed, the method, the outcome.
pub type SensitivityRow = (String, Method, Outcome);

/// Sensitivity rows where the paper is silent (each labelled so in the report):
/// eq. 41's noise redrawn every 0.05 s plant sub-step instead of every sample (Table 3);
/// lower outer-LMPC weights (R_o = 0.1 instead of 1) in the ocean current; the single-loop
/// NMPC without its Theorem-1 terminal penalty (P = Q). The unknown centre-of-mass shift is
/// in [`com_shift`].
///
/// # Errors
/// File errors.
pub fn sensitivity(dnn: &Mlp, out: &Path) -> Result<Vec<SensitivityRow>, PaperError> {
    // (case, method, scenario, options), run in parallel, reported in this order.
    let mut cases: Vec<(String, Method, Scenario, RunOptions)> = Vec::new();
    let substep = Scenario::sec42(DisturbanceKind::GaussianNoisePerSubstep { seed: NOISE_SEED });
    for m in [
        Method::Nmpc,
        Method::DnnNmpc,
        Method::DnnEnmpc,
        Method::DnnEnmpcDtau,
    ] {
        cases.push((
            "noise redrawn every 0.05 s sub-step (Table 3)".to_string(),
            m,
            substep.clone(),
            RunOptions::default(),
        ));
    }
    let current = Scenario::sec42(DisturbanceKind::OceanCurrent);
    let mut low = RunOptions::default();
    low.settings.increment_weight *= 0.1;
    for m in [Method::LmpcNmpc, Method::LmpcEnmpc, Method::LmpcEnmpcDtau] {
        cases.push((
            "ocean current, outer R_o = 0.1 (R_o/Q_o 10x lower)".to_string(),
            m,
            current.clone(),
            low.clone(),
        ));
    }
    // The inner NMPC in real-time iteration (one Gauss-Newton step per solve, warm-started
    // from the shifted plan) next to the full SQP's rows of Tables 2-4.
    let mut rti = RunOptions::default();
    rti.settings.inner_mode = mpc_core::SqpMode::RealTimeIteration;
    for kind in [
        DisturbanceKind::None,
        DisturbanceKind::GaussianNoise { seed: NOISE_SEED },
        DisturbanceKind::OceanCurrent,
    ] {
        let sc = Scenario::sec42(kind);
        for m in [Method::DnnNmpc, Method::DnnEnmpcDtau] {
            cases.push((
                format!(
                    "{}, inner NMPC real-time iteration (1 SQP step per solve)",
                    sc.name.replace('_', " ")
                ),
                m,
                sc.clone(),
                rti.clone(),
            ));
        }
    }
    let no_p = RunOptions {
        single_loop_terminal_penalty: false,
        ..Default::default()
    };
    for sc in [Scenario::sec42(DisturbanceKind::None), current] {
        cases.push((
            format!(
                "{}, single loop without terminal P (P = Q)",
                sc.name.replace('_', " ")
            ),
            Method::Nmpc,
            sc,
            no_p.clone(),
        ));
    }
    let jobs = cases
        .iter()
        .map(|(_, m, sc, o)| (*m, sc.clone(), o.clone()))
        .collect();
    let rows: Vec<SensitivityRow> = cases
        .into_iter()
        .zip(par_runs(dnn, jobs))
        .map(|((case, m, _, _), o)| (case, m, o))
        .collect();
    let mut csv = String::from("case,method,avg_m,max_m,min_m,rmse_m,iterations\n");
    for (case, m, o) in &rows {
        let line = table_csv(&[(*m, o)], true);
        if let Some(row) = line.lines().nth(1) {
            let _ = writeln!(csv, "\"{case}\",{row}");
        }
    }
    write(&out.join("sensitivity"), "sensitivity.csv", &csv)?;
    Ok(rows)
}

/// Sec. 4.2.4 as a sensitivity row: the plant has the centre-of-mass shift, the
/// controllers do not know it (the paper's text implies the degradation of an unmodelled
/// shift; its controllers' model is not stated). DNN + ENMPC under both holds.
///
/// # Errors
/// File errors.
pub fn com_shift_unknown(dnn: &Mlp, out: &Path) -> Result<Vec<SensitivityRow>, PaperError> {
    let sc = Scenario::sec424(true);
    let opts = RunOptions {
        com_shift_known: false,
        ..Default::default()
    };
    let mut rows = Vec::new();
    for m in [Method::DnnEnmpc, Method::DnnEnmpcDtau] {
        let o = run(m, &sc, Some(dnn), &opts);
        if let Ok(r) = &o {
            write(
                &out.join("com_shift"),
                &format!("com_shift_unknown_{}.csv", super::figures::file_tag(m)),
                &series_csv(r),
            )?;
        }
        rows.push((
            "centre-of-mass shift unknown to the controllers".to_string(),
            m,
            o,
        ));
    }
    Ok(rows)
}

/// Sec. 4.2.4: DNN + ENMPC with and without the centre-of-mass shift (known to the
/// controllers), under both hold readings; Figs. 27-29 show the literal hold (the paper's
/// figures have one method).
///
/// # Errors
/// File errors.
pub fn com_shift(dnn: &Mlp, out: &Path) -> Result<Vec<(bool, Method, Outcome)>, PaperError> {
    let mut res = Vec::new();
    let cases: Vec<(Method, bool)> = [Method::DnnEnmpc, Method::DnnEnmpcDtau]
        .into_iter()
        .flat_map(|m| [(m, false), (m, true)])
        .collect();
    let jobs = cases
        .iter()
        .map(|(m, s)| (*m, Scenario::sec424(*s), RunOptions::default()))
        .collect();
    let mut outcomes = par_runs(dnn, jobs).into_iter();
    for m in [Method::DnnEnmpc, Method::DnnEnmpcDtau] {
        for shift in [false, true] {
            let sc = Scenario::sec424(shift);
            let o = outcomes
                .next()
                .ok_or_else(|| PaperError::Setup("CoM shift: missing outcome".into()))?;
            if let Ok(r) = &o {
                let tag = if m.holds_decision() { "_dtau_hold" } else { "" };
                write(
                    &out.join("com_shift"),
                    &format!("{}{tag}.csv", sc.name),
                    &series_csv(r),
                )?;
            }
            res.push((shift, m, o));
        }
    }
    let ok: Vec<(bool, &RunResult)> = res
        .iter()
        .filter(|(_, m, _)| *m == Method::DnnEnmpc)
        .filter_map(|(s, _, o)| o.as_ref().ok().map(|r| (*s, r)))
        .collect();
    let label = |s: bool| if s { "CoM shift" } else { "no shift" };
    let color = |s: bool| {
        if s {
            RGBColor(220, 0, 0)
        } else {
            RGBColor(0, 70, 220)
        }
    };
    let errs: Vec<Line> = ok
        .iter()
        .map(|(s, r)| Line {
            name: label(*s).into(),
            color: color(*s),
            points: r
                .trace
                .t
                .iter()
                .copied()
                .zip(r.position_error.iter().copied())
                .collect(),
        })
        .collect();
    line_chart(
        &out.join("com_shift/fig27_com_errors.svg"),
        "Fig. 27: 3D position error, DNN + ENMPC",
        "t (s)",
        "error (m)",
        &errs,
        &[],
        true,
    )?;
    let mut thrust = Vec::new();
    for (s, r) in &ok {
        for i in 4..6 {
            thrust.push(Line {
                name: format!("{} f{}", label(*s), i + 1),
                color: if i == 4 {
                    color(*s)
                } else {
                    rgb(color(*s).mix(0.5).rgb())
                },
                points: r
                    .trace
                    .t
                    .iter()
                    .zip(&r.trace.actuators)
                    .map(|(t, f)| (*t, f[i]))
                    .collect(),
            });
        }
    }
    line_chart(
        &out.join("com_shift/fig28_com_vertical_thrust.svg"),
        "Fig. 28: vertical thruster forces",
        "t (s)",
        "force (N)",
        &thrust,
        &[(2600.0, "limit +2600 N"), (-2600.0, "limit -2600 N")],
        false,
    )?;
    let iv: Vec<Line> = ok
        .iter()
        .map(|(s, r)| Line {
            name: label(*s).into(),
            color: color(*s),
            points: interval_series(r),
        })
        .collect();
    line_chart(
        &out.join("com_shift/fig29_com_intervals.svg"),
        "Fig. 29: inter-event times",
        "t (s)",
        "interval (s)",
        &iv,
        &[],
        false,
    )?;
    Ok(res)
}

/// Sec. 3.1.2's timing and Fig. 6: LMPC and DNN on the same inputs, `sets` sets of 800
/// inputs (the eq. 40 run and random helices).
#[derive(Debug, Clone, PartialEq)]
pub struct TimingSummary {
    /// Sets compared.
    pub sets: usize,
    /// Inputs per set.
    pub inputs_per_set: usize,
    /// Per set: (LMPC total s, DNN total s).
    pub per_set: Vec<(f64, f64)>,
    /// RMS difference of the outputs over all sets, per channel.
    pub rms_difference: [f64; 5],
}

/// Runs the comparison and writes `lmpc_vs_dnn/fig6.csv` and `lmpc_vs_dnn/timing.csv`.
///
/// # Errors
/// Run or file errors.
pub fn lmpc_vs_dnn(dnn: &Mlp, sets: usize, out: &Path) -> Result<TimingSummary, PaperError> {
    let mut scenarios = vec![Scenario::sec42(DisturbanceKind::None)];
    for mut s in crate::dnn::training_scenarios(sets.saturating_sub(1), 4242)
        .into_iter()
        .skip(3)
    {
        s.samples = 800;
        scenarios.push(s);
    }
    let cmp = crate::dnn::compare_with_teacher(dnn, &scenarios)?;
    let mut fig6 = String::from(
        "t,lmpc_du,lmpc_dv,lmpc_dw,lmpc_dq,lmpc_dr,dnn_du,dnn_dv,dnn_dw,dnn_dq,dnn_dr\n",
    );
    if let Some(first) = cmp.first() {
        for (k, (l, d)) in first.outputs.iter().enumerate() {
            let _ = write!(fig6, "{}", k as f64 * 0.5);
            for v in l.iter().chain(d.iter()) {
                let _ = write!(fig6, ",{v:.9}");
            }
            fig6.push('\n');
        }
    }
    let mut timing = String::from(
        "set,scenario,inputs,lmpc_total_s,dnn_total_s,lmpc_per_call_us,dnn_per_call_us\n",
    );
    let mut per_set = Vec::new();
    let mut se = [0.0; 5];
    let mut n = 0usize;
    for (i, c) in cmp.iter().enumerate() {
        let (lt, dt): (f64, f64) = (c.lmpc_time.iter().sum(), c.dnn_time.iter().sum());
        let m = c.lmpc_time.len().max(1) as f64;
        let _ = writeln!(
            timing,
            "{i},{},{},{lt:.6},{dt:.6},{:.2},{:.3}",
            c.mission,
            c.lmpc_time.len(),
            lt / m * 1e6,
            dt / m * 1e6
        );
        per_set.push((lt, dt));
        for (l, d) in &c.outputs {
            for j in 0..5 {
                se[j] += (l[j] - d[j]).powi(2);
            }
            n += 1;
        }
    }
    let dir = out.join("lmpc_vs_dnn");
    write(&dir, "fig6.csv", &fig6)?;
    if let Some(first) = cmp.first() {
        for (j, ch) in ["du", "dv", "dw", "dq", "dr"].iter().enumerate() {
            let pts = |which: usize| {
                first
                    .outputs
                    .iter()
                    .enumerate()
                    .map(|(k, o)| (k as f64 * 0.5, if which == 0 { o.0[j] } else { o.1[j] }))
                    .collect::<Vec<_>>()
            };
            let lines = vec![
                Line {
                    name: "LMPC".into(),
                    color: RGBColor(0, 0, 0),
                    points: pts(0),
                },
                Line {
                    name: "DNN".into(),
                    color: RGBColor(230, 60, 200),
                    points: pts(1),
                },
            ];
            line_chart(
                &out.join(format!("lmpc_vs_dnn/fig06_{ch}.svg")),
                &format!("Fig. 6: LMPC vs DNN, {ch}"),
                "t (s)",
                ch,
                &lines,
                &[],
                false,
            )?;
        }
    }
    write(&dir, "timing.csv", &timing)?;
    Ok(TimingSummary {
        sets: cmp.len(),
        inputs_per_set: cmp.first().map_or(0, |c| c.outputs.len()),
        per_set,
        rms_difference: se.map(|s| (s / n.max(1) as f64).sqrt()),
    })
}
