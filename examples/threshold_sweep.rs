//! Figs. 10 and 11: DNN + ENMPC on eq. 40 without disturbance for a range of trigger
//! thresholds sigma: solves (the paper's output occurrences) and position error, and where
//! the vehicle destabilises. Writes `target/paper/threshold_sweep/sweep.csv`.
//!
//! Run: `cargo run --release --example threshold_sweep`

#[path = "support/cli.rs"]
mod cli;

use clap::Parser;
/// Figs. 10-11: DNN + ENMPC against the trigger threshold sigma, both hold readings.
#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    output: cli::Output,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // STATUS-threshold_sweep.txt says whether the files there are this run's (complete) or stale.
    cli::run_marked(
        &Cli::parse().output.out.join("threshold_sweep"),
        "threshold_sweep",
        work,
    )
}

fn work() -> Result<(), Box<dyn std::error::Error>> {
    let cli = Cli::parse();
    let dnn = rov_paper::dnn::committed_network()?;
    let sigmas = [
        0.0, 0.002, 0.004, 0.006, 0.008, 0.01, 0.012, 0.014, 0.016, 0.018, 0.02, 0.03, 0.05, 0.1,
    ];
    rov_paper::report::threshold_sweep(&dnn, &sigmas, &cli.output.out)?;
    print!(
        "{}",
        rov_paper::report::read_text(&cli.output.out.join("threshold_sweep/sweep.csv"))?
    );
    Ok(())
}
