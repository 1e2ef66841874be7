//! Sec. 4.1, Figs. 8 and 9: DNN + NMPC tracking the eq. 39 helix from the four starts
//! x1..x4 (nu0 = 0, 400 s). Writes the series to `target/paper/multi_start/` and prints
//! the steady-state error statistics.
//!
//! Run: `cargo run --release --example multi_start`

#[path = "support/cli.rs"]
mod cli;

use clap::Parser;
/// Sec. 4.1, Figs. 8-9: DNN + NMPC on eq. 39 from the four starts x1..x4.
#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    output: cli::Output,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // STATUS-multi_start.txt says whether the files there are this run's (complete) or stale.
    cli::run_marked(
        &Cli::parse().output.out.join("multi_start"),
        "multi_start",
        work,
    )
}

fn work() -> Result<(), Box<dyn std::error::Error>> {
    let dnn = rov_paper::dnn::committed_network()?;
    let res = rov_paper::report::multi_start(&dnn, &Cli::parse().output.out)?;
    println!("start,avg_m,max_m,min_m,rmse_m,iterations");
    for (name, o) in res {
        match o {
            Ok(r) => {
                let w = r.window.ok_or("empty window")?;
                println!(
                    "{name},{:.6},{:.6},{:.6},{:.6},{}",
                    w.avg, w.max, w.min, w.rmse, r.solves
                );
            }
            Err(e) => println!("{name},stopped: {e}"),
        }
    }
    Ok(())
}
