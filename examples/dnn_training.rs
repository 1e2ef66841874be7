//! Sec. 3.1.2, Figs. 4 and 5: training the outer-loop DNN on data from its LMPC teacher.
//!
//! 1. Imitation data: LMPC + NMPC closed loops on typical helices (eq. 39, 40) and random
//!    ones (random helix parameters, position and attitude offsets), two threads.
//! 2. Two DAgger rounds: the m = 30 student drives, the LMPC labels the states it visits,
//!    the data are aggregated (plain imitation alone drifts off the teacher's states and
//!    diverges in closed loop; see docs/reproduction.md).
//! 3. 20 -> m x 4 (ReLU) -> 5 networks for m in {10, 20, 30, 40} trained on the final data
//!    with Adam (lr 1e-3) on the MSE; per-epoch training and test (validation) losses go to
//!    `target/paper/dnn_training/loss.csv` (Figs. 4, 5).
//!
//! With `--write-weights` it replaces the committed m = 30 network
//! `crates/rov-paper/data/dnn_m30.json`.
//!
//! Run: `cargo run --release --example dnn_training [-- --write-weights]`

#[path = "support/cli.rs"]
mod cli;
#[path = "support/progress.rs"]
mod progress;

use clap::Parser;
use rov_paper::dnn::{generate_dataset, paper_train_settings, train_network, training_scenarios};
use std::time::Instant;

/// Figs. 4-5: the DNN's whole training pipeline from scratch (teacher data, two DAgger
/// rounds, widths m = 10, 20, 30, 40).
#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    output: cli::Output,
    #[command(flatten)]
    threads: cli::Threads,
    /// Replace the committed m = 30 network (crates/rov-paper/data/dnn_m30.json).
    #[arg(long)]
    write_weights: bool,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // STATUS-dnn_training.txt says whether the files there are this run's (complete) or stale.
    cli::run_marked(
        &Cli::parse().output.out.join("dnn_training"),
        "dnn_training",
        work,
    )
}

fn work() -> Result<(), Box<dyn std::error::Error>> {
    let cli = Cli::parse();
    let write = cli.write_weights;
    let threads = cli.threads.threads as usize;
    let out = cli.output.out.join("dnn_training");
    std::fs::create_dir_all(&out)?;
    let t = Instant::now();
    let scenarios = training_scenarios(29, 11);
    // Stages: imitation data, 2 x (student fit, DAgger data), the four widths.
    let mut stages = progress::Progress::new("dnn_training", 6);
    stages.step(&format!(
        "imitation data: LMPC on {} trajectories",
        scenarios.len()
    ));
    let mut data = generate_dataset(&scenarios, threads, None)?;
    stages.inc();
    let settings = paper_train_settings();
    for round in 1..=2 {
        stages.step(&format!("DAgger round {round}: fit the student"));
        let (student, _) = train_network(&data, 30, &settings)?;
        stages.inc();
        stages.step(&format!(
            "DAgger round {round}: the student drives ({} samples so far)",
            data.len()
        ));
        let extra = generate_dataset(&scenarios, threads, Some(&student))?;
        data.inputs.extend_from_slice(&extra.inputs);
        data.targets.extend_from_slice(&extra.targets);
        stages.inc();
    }
    stages.step("widths m = 10, 20, 30, 40 (in parallel)");
    let (summary, m30) = rov_paper::dnn::loss_curves(&data, &cli.output.out)?;
    stages.inc();
    stages.finish(&format!(
        "{} samples, {:.1} s",
        data.len(),
        t.elapsed().as_secs_f64()
    ));
    if write {
        m30.save_json("crates/rov-paper/data/dnn_m30.json")?;
        eprintln!("  wrote crates/rov-paper/data/dnn_m30.json");
    }
    println!("m,final_train_mse,final_test_mse");
    for (m, tr, te) in summary {
        println!("{m},{tr:.4e},{te:.4e}");
    }
    println!("wrote {}", out.join("loss.csv").display());
    Ok(())
}
