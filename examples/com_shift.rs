//! Sec. 4.2.4, Figs. 27-29: DNN + ENMPC on eq. 40 with and without the centre-of-mass
//! shift (x_g = 0.05 m, z_g = 0.1 m), under both hold readings (the literal hold of tau and
//! the dtau hold). Writes the series to `target/paper/com_shift/`.
//!
//! Run: `cargo run --release --example com_shift`

#[path = "support/cli.rs"]
mod cli;

use clap::Parser;
/// Sec. 4.2.4, Figs. 27-29: DNN + ENMPC with and without the centre-of-mass shift, both holds.
#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    output: cli::Output,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // STATUS-com_shift.txt says whether the files there are this run's (complete) or stale.
    cli::run_marked(
        &Cli::parse().output.out.join("com_shift"),
        "com_shift",
        work,
    )
}

fn work() -> Result<(), Box<dyn std::error::Error>> {
    let dnn = rov_paper::dnn::committed_network()?;
    let res = rov_paper::report::com_shift(&dnn, &Cli::parse().output.out)?;
    println!("case,method,avg_m,max_m,min_m,rmse_m,iterations,mean_abs_vertical_thrust_n");
    for (shift, method, o) in res {
        let name = format!(
            "{},{}",
            if shift { "com_shift" } else { "no_com_shift" },
            method.name()
        );
        match o {
            Ok(r) => {
                let w = r.window.ok_or("empty window")?;
                let effort = dual_loop::metrics::mean_abs(&r.trace.actuators)?;
                println!(
                    "{name},{:.6},{:.6},{:.6},{:.6},{},{:.1}",
                    w.avg,
                    w.max,
                    w.min,
                    w.rmse,
                    r.solves,
                    (effort[4] + effort[5]) / 2.0
                );
            }
            Err(e) => println!("{name},stopped: {e}"),
        }
    }
    Ok(())
}
