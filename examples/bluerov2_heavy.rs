//! A second vehicle through the same controllers: the BlueROV2 Heavy (6-DOF, eight T200
//! thrusters), loaded from `examples/vehicles/bluerov2_heavy.toml`, tracking a 2 m helix at
//! 0.1 m/s in still water and in an ocean current with
//!
//! - LMPC + ENMPC (the paper's outer LMPC and velocity-triggered inner NMPC), and
//! - DNN + ENMPC, the network trained by the paper's pipeline (LMPC teacher, imitation and
//!   two DAgger rounds, 24 -> 30 x 4 -> 6).
//!
//! Writes CSV series, SVG figures and `summary.md` to `target/paper/bluerov2_heavy/`.
//!
//! Run: `cargo run --release --example bluerov2_heavy [-- OPTIONS]`
//!
//! - `--vehicle FILE`: another 6-DOF, 8-thruster vehicle file;
//! - `--retrain`: train the network now instead of using the committed one;
//! - `--write-weights`: with `--retrain`, store it as the committed network;
//! - `--samples N`: run length in 0.5 s samples (default 600).

#[path = "support/cli.rs"]
mod cli;
#[path = "support/progress.rs"]
mod progress;

use clap::Parser;
use dual_loop::config::VehicleFile;
use rov_paper::bluerov2::{
    HeavyMethod, committed_network, design_from, mission, run, train, training_missions,
    write_outputs,
};
use std::time::Instant;

/// The BlueROV2 Heavy (6 DOF, 8 thrusters) through the same LMPC / DNN + ENMPC dual loops
/// as the paper's ROV, on a 2 m helix in still water and in a current.
#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    output: cli::Output,
    #[command(flatten)]
    threads: cli::Threads,
    /// Vehicle file (TOML: model, thrusters, controller settings).
    #[arg(long, value_name = "FILE", default_value = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/vehicles/bluerov2_heavy.toml"))]
    vehicle: std::path::PathBuf,
    /// Samples of 0.5 s per run (at most 100000).
    #[arg(long, value_name = "N", default_value_t = 600, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    samples: u32,
    /// Retrain the DNN (imitation + 2 DAgger rounds, ~80 s) instead of the committed one.
    #[arg(long)]
    retrain: bool,
    /// With --retrain: replace the committed network.
    #[arg(long, requires = "retrain")]
    write_weights: bool,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // STATUS-bluerov2_heavy.txt says whether the files there are this run's (complete) or stale.
    cli::run_marked(
        &Cli::parse().output.out.join("bluerov2_heavy"),
        "bluerov2_heavy",
        work,
    )
}

fn work() -> Result<(), Box<dyn std::error::Error>> {
    let start = Instant::now();
    let cli = Cli::parse();
    let samples = cli.samples as usize;
    let file = VehicleFile::load(&cli.vehicle)?;
    let design = design_from(&file, Default::default())?;
    let progress = |m: &str| eprintln!("[{:6.1} s] {m}", start.elapsed().as_secs_f64());
    progress(&format!(
        "{}: terminal set alpha = {:.3e}, A+BK radius {:.4}",
        file.display_name(),
        design.terminal().alpha_verified,
        design.terminal().closed_loop_radius
    ));
    let dnn = if cli.retrain {
        progress("training the DNN (imitation + 2 DAgger rounds)");
        let missions = training_missions(design.vehicle(), 30, 17)?;
        // 3 fits (2 DAgger students + the final network) of 60 epochs each.
        let epochs = dual_loop::training::DaggerSettings::default().train.epochs as u64;
        let mut bar = progress::Progress::new("training epochs", 3 * epochs);
        let mlp = train(
            &design,
            &missions,
            2,
            cli.threads.threads as usize,
            &mut |p| match p {
                dual_loop::training::DaggerProgress::Data { round, samples, .. } => {
                    bar.step(&format!("data round {round}: {samples} samples"))
                }
                dual_loop::training::DaggerProgress::Epoch { fit, progress } => {
                    if progress.epoch % 10 == 0 {
                        bar.step(&format!(
                            "fit {fit}, validation MSE {:.3e}",
                            progress.validation_loss
                        ));
                    }
                    bar.inc();
                }
            },
        )?;
        bar.finish("trained");
        if cli.write_weights {
            let dir = std::path::Path::new(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/crates/rov-paper/data"
            ));
            // Atomically: a killed run never leaves a truncated committed network.
            rov_paper::report::write(dir, "bluerov2_heavy_m30.json", &mlp.to_json())?;
            progress(&format!(
                "wrote {}",
                dir.join("bluerov2_heavy_m30.json").display()
            ));
        }
        mlp
    } else {
        committed_network()?
    };
    let mut runs = Vec::new();
    for with_current in [false, true] {
        let m = mission(design.vehicle(), with_current, samples)?;
        for method in [HeavyMethod::LmpcEnmpc, HeavyMethod::DnnEnmpc] {
            progress(&format!("{} on {}", method.name(), m.name));
            runs.push(run(&design, method, &m, Some(&dnn))?);
        }
    }
    let out = cli.output.out.join("bluerov2_heavy");
    let summary = write_outputs(&out, &runs)?;
    println!("{summary}");
    progress(&format!("wrote {}", out.display()));
    Ok(())
}
