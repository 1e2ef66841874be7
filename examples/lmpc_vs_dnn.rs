//! Sec. 3.1.2 and Fig. 6: the outer LMPC and the DNN on the same inputs, 20 sets of 800
//! (the eq. 40 run and random helices; the LMPC drives, the DNN is evaluated beside it).
//! Writes `target/paper/lmpc_vs_dnn/{fig6,timing}.csv` and prints the totals.
//!
//! Run: `cargo run --release --example lmpc_vs_dnn`

#[path = "support/cli.rs"]
mod cli;

use clap::Parser;
/// Sec. 3.1.2, Fig. 6: the LMPC teacher and the DNN timed on the same inputs.
#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    output: cli::Output,
    /// Sets of 800 inputs to time.
    #[arg(long, value_name = "N", default_value_t = 20)]
    sets: usize,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // STATUS-lmpc_vs_dnn.txt says whether the files there are this run's (complete) or stale.
    cli::run_marked(
        &Cli::parse().output.out.join("lmpc_vs_dnn"),
        "lmpc_vs_dnn",
        work,
    )
}

fn work() -> Result<(), Box<dyn std::error::Error>> {
    let cli = Cli::parse();
    let dnn = rov_paper::dnn::committed_network()?;
    let t = rov_paper::report::lmpc_vs_dnn(&dnn, cli.sets, &cli.output.out)?;
    print!(
        "{}",
        rov_paper::report::read_text(&cli.output.out.join("lmpc_vs_dnn/timing.csv"))?
    );
    println!("RMS difference per channel: {:?}", t.rms_difference);
    Ok(())
}
