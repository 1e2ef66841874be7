//! The paper reproduction in one command: Tables 2-4 (Sec. 4.2), Sec. 4.1's four starts,
//! the trigger-threshold sweep (Figs. 10, 11) under both hold readings, the centre-of-mass
//! shift (Sec. 4.2.4, known and unknown to the controllers), sensitivity rows where the
//! paper is silent, the DNN's loss curves (Figs. 4, 5) and the LMPC-vs-DNN timing of
//! Sec. 3.1.2; writes `target/paper/report.md` with the paper's numbers beside ours.
//!
//! Uses the committed m = 30 network; `--retrain` regenerates the data and weights first
//! (about two minutes).
//!
//! Run: `cargo run --release --example paper [-- --retrain]`

#[path = "support/cli.rs"]
mod cli;
#[path = "support/progress.rs"]
mod progress;

use clap::Parser;
use rov_paper::dnn::{
    committed_network, generate_dataset, paper_train_settings, train_network, training_scenarios,
};
use rov_paper::report::{
    com_shift, com_shift_unknown, lmpc_vs_dnn, multi_start, render_report, sensitivity,
    threshold_sweep, tracking, write,
};
use std::time::Instant;

/// Runs the BlueROV2 Heavy's two dual loops (committed network) on its helix, in still
/// water and in the current, writes `target/paper/bluerov2_heavy/` and returns the report's
/// section.
fn bluerov2_section(out: &std::path::Path) -> Result<String, Box<dyn std::error::Error>> {
    use rov_paper::bluerov2::{
        HeavyMethod, committed_network, design, mission, run, write_outputs,
    };
    let design = design()?;
    let dnn = committed_network()?;
    let mut runs = Vec::new();
    for with_current in [false, true] {
        let m = mission(design.vehicle(), with_current, 600)?;
        for method in [HeavyMethod::LmpcEnmpc, HeavyMethod::DnnEnmpc] {
            runs.push(run(&design, method, &m, Some(&dnn))?);
        }
    }
    let table = write_outputs(&out.join("bluerov2_heavy"), &runs)?;
    Ok(format!(
        "## Second vehicle: BlueROV2 Heavy (6-DOF, 8 thrusters)\n\n\
         The same outer LMPC / DNN and velocity-triggered inner NMPC on the vehicle of \
         `examples/vehicles/bluerov2_heavy.toml`, tracking a 2 m helix at 0.1 m/s (300 s) \
         from 0.7 m off, in still water and in a body-frame current of up to 0.05 m/s. \
         Series and figures: `bluerov2_heavy/`; docs/own-vehicle.md explains the set-up.\n\n{table}"
    ))
}

/// The paper reproduction in one command: Tables 2-4, Figs. 4-29, the report.
#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    output: cli::Output,
    #[command(flatten)]
    threads: cli::Threads,
    /// Regenerate the DNN's data and weights first (imitation + 2 DAgger rounds, about
    /// two minutes) instead of using the committed network.
    #[arg(long)]
    retrain: bool,
    /// Print the whole report (about 250 lines) to stdout, not only the paper's claims.
    #[arg(long)]
    print_report: bool,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // STATUS-paper.txt says whether the files there are this run's (complete) or stale.
    cli::run_marked(&Cli::parse().output.out, "paper", work)
}

fn work() -> Result<(), Box<dyn std::error::Error>> {
    let start = Instant::now();
    let cli = Cli::parse();
    let out = cli.output.out.as_path();
    let threads = cli.threads.threads as usize;
    let retrain = cli.retrain;
    rov_paper::report::use_threads(threads)?;
    let dnn = if retrain {
        let mut steps = progress::Progress::new("retraining", 6);
        let scenarios = training_scenarios(29, 11);
        steps.step("imitation data");
        let mut data = generate_dataset(&scenarios, threads, None)?;
        steps.inc();
        for round in 1..=2 {
            steps.step(&format!("DAgger round {round}: fit the student"));
            let (student, _) = train_network(&data, 30, &paper_train_settings())?;
            steps.inc();
            steps.step(&format!(
                "DAgger round {round}: the student drives, the teacher labels"
            ));
            let extra = generate_dataset(&scenarios, threads, Some(&student))?;
            data.inputs.extend_from_slice(&extra.inputs);
            data.targets.extend_from_slice(&extra.targets);
            steps.inc();
        }
        steps.step("final fit");
        let mlp = train_network(&data, 30, &paper_train_settings())?.0;
        steps.inc();
        steps.finish(&format!("{} samples", data.len()));
        mlp
    } else {
        committed_network()?
    };
    // Eight stages, weighted by their measured share of the run (0.1 s units on this
    // 2-core machine: the DAgger step is most of it), so that the time left is honest;
    // the bar (or, off a terminal, one line per stage) shows it.
    let mut stages = progress::Progress::weighted("paper", &[6, 1, 1, 1, 2, 185, 9, 2]);
    stages.step("Tables 2-4: 3 scenarios x 8 methods");
    let t = tracking(&dnn, out, &mut |_| {})?;
    stages.inc();
    stages.step("Sec. 4.1: four starts");
    let multi = multi_start(&dnn, out)?;
    stages.inc();
    stages.step("threshold sweep, both holds");
    let sigmas = [
        0.002, 0.004, 0.006, 0.008, 0.01, 0.012, 0.014, 0.016, 0.018, 0.02, 0.03, 0.05, 0.1,
    ];
    let sweep = threshold_sweep(&dnn, &sigmas, out)?;
    stages.inc();
    stages.step("centre-of-mass shift (known, and unknown to the controllers)");
    let com = com_shift(&dnn, out)?;
    let mut sens = com_shift_unknown(&dnn, out)?;
    stages.inc();
    stages.step("sensitivity rows");
    sens.extend(sensitivity(&dnn, out)?);
    stages.inc();
    let what = "Figs. 4-5: teacher data + one DAgger round, widths 10-40";
    stages.step(what);
    // Inside the step: the data is about a tenth of it, the four fits the rest (per epoch).
    let within = stages.within_step(what);
    let data = rov_paper::dnn::loss_curve_data(&dnn, threads)?;
    within.set(0.1);
    rov_paper::dnn::loss_curves_observed(&data, out, &|done, total| {
        within.set(0.1 + 0.9 * done as f64 / total as f64);
    })?;
    stages.inc();
    stages.step("LMPC vs DNN on 20 sets x 800 inputs (one thread)");
    let timing = lmpc_vs_dnn(&dnn, 20, out)?;
    stages.inc();
    // Figs. 4, 5: the loss history written above.
    let losses = rov_paper::report::read_text(&out.join("dnn_training/loss.csv"))
        .ok()
        .map(|csv| {
            // Last epoch per m.
            let mut last = std::collections::BTreeMap::new();
            for line in csv.lines().skip(1) {
                let f: Vec<&str> = line.split(',').collect();
                if f.len() == 4 {
                    last.insert(
                        f[0].parse::<usize>().unwrap_or(0),
                        (f[1].to_string(), f[2].to_string(), f[3].to_string()),
                    );
                }
            }
            let mut s = String::from("m, epochs, train MSE, test MSE (normalised outputs)\n");
            for (m, (e, tr, te)) in last {
                s.push_str(&format!("{m}, {e}, {tr}, {te}\n"));
            }
            s
        });
    let report = render_report(
        &t,
        &multi,
        &sweep,
        &com,
        &sens,
        losses.as_deref(),
        Some(&timing),
        out,
    );
    // The second vehicle through the same controllers (examples/bluerov2_heavy.rs).
    stages.step("second vehicle: BlueROV2 Heavy");
    let heavy = bluerov2_section(out)?;
    stages.inc();
    stages.finish(&format!("{:.1} s", start.elapsed().as_secs_f64()));
    let report = format!("{report}\n{heavy}");
    write(out, "report.md", &report)?;
    if Cli::parse().print_report {
        println!("{report}");
    } else {
        // The verdicts only; the tables are in the file.
        let claims: String = report
            .split("\n## ")
            .find(|s| s.starts_with("The paper's claims"))
            .map(|s| format!("## {s}"))
            .unwrap_or_default();
        println!(
            "{}\nThe whole report ({} lines, every table): {} (or --print-report)",
            claims.trim_end(),
            report.lines().count(),
            out.join("report.md").display()
        );
    }
    eprintln!(
        "[{:5.1} s] wrote {}",
        start.elapsed().as_secs_f64(),
        out.join("report.md").display()
    );
    Ok(())
}
