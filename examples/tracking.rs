//! Sec. 4.2.1-4.2.3, Tables 2-4 and the series behind Figs. 12-26: NMPC, ENMPC, DNN + NMPC
//! and DNN + ENMPC (plus the LMPC teacher as extra rows) on the eq. 40 helix from
//! [-1, 7, 0, 0, 0] without disturbance, with Gaussian noise (eq. 41) and with the ocean
//! current (eq. 42).
//!
//! Writes `target/paper/table{2,3,4}.csv` (steady-state window [100, 400) s),
//! `table*_whole.csv`, `table*_with_teacher.csv` and per-run series in
//! `target/paper/tracking/`, and prints the tables.
//!
//! Run: `cargo run --release --example tracking`

#[path = "support/cli.rs"]
mod cli;

use clap::Parser;
use rov_paper::dnn::committed_network;
use rov_paper::report::{table_csv, tracking};

/// Tables 2-4 and Figs. 12-26 (Sec. 4.2): the four methods (and both hold readings and the
/// LMPC teacher) on the three scenarios.
#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    output: cli::Output,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // STATUS-tracking.txt says whether the files there are this run's (complete) or stale.
    cli::run_marked(&Cli::parse().output.out.join("tracking"), "tracking", work)
}

fn work() -> Result<(), Box<dyn std::error::Error>> {
    let dnn = committed_network()?;
    let cli = Cli::parse();
    let out = cli.output.out.as_path();
    let res = tracking(&dnn, out, &mut |m| eprintln!("{m}"))?;
    for (i, (name, rows)) in res.scenarios.iter().enumerate() {
        println!("Table {} ({name}), window [100, 400) s:", i + 2);
        let refs: Vec<_> = rows.iter().map(|(m, o)| (*m, o)).collect();
        print!("{}", table_csv(&refs, true));
        for (m, o) in rows {
            if let Err(e) = o {
                println!("  {} stopped: {e}", m.name());
            }
        }
    }
    Ok(())
}
