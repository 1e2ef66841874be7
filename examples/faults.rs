//! Robustness: DNN + ENMPC on the eq. 40 scenario under injected faults: 10 % failed
//! inner-loop solves; a dead horizontal thruster (thruster 1) from t = 100 s with the
//! allocator told; 5 % NaN velocity measurements (held at the last valid value); and a
//! 2 kN surge burst for 10 s. Prints one row per case and writes
//! `target/paper/faults/faults.csv`.
//!
//! Run: `cargo run --release --example faults`

#[path = "support/cli.rs"]
mod cli;

use clap::Parser;
use rov_paper::faults::{FaultOptions, run_with_faults};
use rov_paper::{DisturbanceKind, Scenario};
use std::fmt::Write as _;

/// DNN + ENMPC under injected faults: failed solves, a dead thruster (told or not), NaN
/// velocity measurements, a force burst.
#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    output: cli::Output,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // STATUS-faults.txt says whether the files there are this run's (complete) or stale.
    cli::run_marked(&Cli::parse().output.out.join("faults"), "faults", work)
}

fn work() -> Result<(), Box<dyn std::error::Error>> {
    let cli = Cli::parse();
    let dnn = rov_paper::dnn::committed_network()?;
    let sc = Scenario::sec42(DisturbanceKind::None);
    let cases = [
        ("none", FaultOptions::default()),
        (
            "10% failed solves",
            FaultOptions {
                solver_failure_rate: 0.1,
                seed: 1,
                ..Default::default()
            },
        ),
        (
            "dead thruster 1 from 100 s (told)",
            FaultOptions {
                dead_thruster: Some((0, 100.0, true)),
                ..Default::default()
            },
        ),
        (
            "dead thruster 1 from 100 s (not told)",
            FaultOptions {
                dead_thruster: Some((0, 100.0, false)),
                ..Default::default()
            },
        ),
        (
            "5% NaN velocity samples",
            FaultOptions {
                velocity_nan_rate: 0.05,
                seed: 2,
                ..Default::default()
            },
        ),
        (
            "500 N surge burst 150-160 s",
            FaultOptions {
                burst: Some((150.0, 160.0, [500.0, 0.0, 0.0, 0.0, 0.0])),
                ..Default::default()
            },
        ),
        (
            "1 kN surge burst 150-160 s",
            FaultOptions {
                burst: Some((150.0, 160.0, [1000.0, 0.0, 0.0, 0.0, 0.0])),
                ..Default::default()
            },
        ),
        (
            "2 kN surge burst 150-160 s",
            FaultOptions {
                burst: Some((150.0, 160.0, [2000.0, 0.0, 0.0, 0.0, 0.0])),
                ..Default::default()
            },
        ),
    ];
    let mut csv = String::from(
        "case,avg_m,max_m,rmse_m,solves,injected_failures,previous_plan,safe_input,measurements_held,dead_samples,max_unrealised,burst_samples\n",
    );
    println!("{csv}");
    for (name, f) in cases {
        let r = match run_with_faults(&sc, &dnn, &f) {
            Ok(r) => r,
            Err(e) => {
                let row = format!("{name},stopped: {}", e.to_string().replace(',', ";"));
                println!("{row}");
                writeln!(csv, "{row}")?;
                continue;
            }
        };
        let w = r.result.window.ok_or("empty window")?;
        let row = format!(
            "{name},{:.6},{:.6},{:.6},{},{},{},{},{},{},{:.1},{}",
            w.avg,
            w.max,
            w.rmse,
            r.result.solves,
            r.injected_failures,
            r.fallback.used_previous_plan,
            r.fallback.used_safe_input,
            r.measurements_held,
            r.dead_thruster_samples,
            r.max_unrealised,
            r.burst_samples
        );
        println!("{row}");
        writeln!(csv, "{row}")?;
    }
    rov_paper::report::write(&cli.output.out.join("faults"), "faults.csv", &csv)?;
    Ok(())
}
