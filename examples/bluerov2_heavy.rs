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
//! - `--samples N`: run length in 0.5 s samples (default 600);
//! - `--network FILE`: fly a network trained elsewhere (JSON), e.g. by the sharded job:
//!
//! The retraining as a sharded job (Slurm array tasks or processes by hand; the steps are
//! `dual_loop::training::dagger_data_shard` and `dagger_merge`, the result the network
//! `--retrain` trains, bit for bit):
//! ```text
//! bluerov2_heavy train-data --round R --shard K/N --out OUT   # R = 0, 1, 2; all K
//! bluerov2_heavy train-merge --round R OUT                    # after each round
//! bluerov2_heavy --network OUT/bluerov2_heavy/shards/network.json
//! ```

#[path = "support/cli.rs"]
mod cli;
#[path = "support/progress.rs"]
mod progress;

use clap::{Parser, Subcommand};
use dual_loop::config::VehicleFile;
use dual_loop::shard::Fingerprint;
use dual_loop::training::{DaggerJob, DaggerStep};
use rov_paper::bluerov2::{
    HeavyMethod, committed_network, dagger_settings, design_from, mission, run, train,
    training_missions, write_outputs,
};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The BlueROV2 Heavy (6 DOF, 8 thrusters) through the same LMPC / DNN + ENMPC dual loops
/// as the paper's ROV, on a 2 m helix in still water and in a current.
#[derive(Parser)]
#[command(args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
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
    /// Fly this network (nn-infer JSON) instead of the committed one.
    #[arg(long, value_name = "FILE", conflicts_with = "retrain")]
    network: Option<PathBuf>,
}

#[derive(Subcommand)]
enum Command {
    /// One shard of one data round of the retraining, into OUT/bluerov2_heavy/shards/.
    TrainData {
        #[command(flatten)]
        output: cli::Output,
        #[command(flatten)]
        threads: cli::Threads,
        /// Vehicle file.
        #[arg(long, value_name = "FILE", default_value = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/vehicles/bluerov2_heavy.toml"))]
        vehicle: PathBuf,
        #[command(flatten)]
        data: cli::DataShard,
    },
    /// Merges data rounds 0..=R: fits the next round's student, or after round 2 the
    /// network (OUT/bluerov2_heavy/shards/network.json).
    TrainMerge {
        /// Vehicle file.
        #[arg(long, value_name = "FILE", default_value = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/vehicles/bluerov2_heavy.toml"))]
        vehicle: PathBuf,
        /// The data round merged last.
        #[arg(long, value_name = "R", value_parser = clap::value_parser!(u8).range(0..=2))]
        round: u8,
        /// After round 2: also replace the committed network.
        #[arg(long)]
        write_weights: bool,
        /// The --out folder of the data shards.
        dir: PathBuf,
    },
}

/// DAgger rounds of the retraining (one process or sharded).
const DAGGER_ROUNDS: usize = 2;

/// The training missions' count and seed (with the two typical ones).
const TRAINING_MISSIONS: (usize, u64) = (30, 17);

/// The job: the vehicle file's text and the missions' count and seed.
fn job(vehicle: &Path) -> Result<u64, Box<dyn std::error::Error>> {
    let text = control_core::files::read_text_bounded(vehicle, 1 << 20)?;
    Ok(Fingerprint::new()
        .str("rov-paper bluerov2_heavy training")
        .str(&text)
        .u64(TRAINING_MISSIONS.0 as u64)
        .u64(TRAINING_MISSIONS.1)
        .finish())
}

fn shard_dir(out: &Path) -> PathBuf {
    out.join("bluerov2_heavy").join("shards")
}

fn train_data(
    out: &Path,
    threads: usize,
    vehicle: &Path,
    data: &cli::DataShard,
) -> Result<(), Box<dyn std::error::Error>> {
    let shard = data.resolve("bluerov2_heavy")?;
    let round = data.round as usize;
    let design = design_from(&VehicleFile::load(vehicle)?, Default::default())?;
    let missions = training_missions(design.vehicle(), TRAINING_MISSIONS.0, TRAINING_MISSIONS.1)?;
    let t = Instant::now();
    let run = DaggerJob {
        settings: &dagger_settings(DAGGER_ROUNDS, threads),
        dir: &shard_dir(out),
        fingerprint: job(vehicle)?,
    }
    .data_shard(&design, &missions, round, shard)?;
    println!(
        "round {round}, shard {shard}: {} samples run, {} labelled ({}) -> {}",
        run.counts.samples,
        run.counts.labelled,
        if run.skipped {
            "complete output found, not run again".to_string()
        } else {
            format!("{:.1} s", t.elapsed().as_secs_f64())
        },
        run.path.display()
    );
    Ok(())
}

fn train_merge(
    dir: &Path,
    vehicle: &Path,
    round: usize,
    write: bool,
) -> Result<(), Box<dyn std::error::Error>> {
    let design = design_from(&VehicleFile::load(vehicle)?, Default::default())?;
    let missions =
        training_missions(design.vehicle(), TRAINING_MISSIONS.0, TRAINING_MISSIONS.1)?.len();
    match (DaggerJob {
        settings: &dagger_settings(DAGGER_ROUNDS, 2),
        dir: &shard_dir(dir),
        fingerprint: job(vehicle)?,
    })
    .merge(&design, missions, round)?
    {
        DaggerStep::Student {
            round,
            path,
            samples,
        } => println!(
            "{samples} samples; student of round {round} written to {}",
            path.display()
        ),
        DaggerStep::Trained { mlp, report } => {
            let path = shard_dir(dir).join("network.json");
            rov_paper::report::write(&shard_dir(dir), "network.json", &mlp.to_json())?;
            println!(
                "{} samples; network written to {} (fly it with --network)",
                report.samples,
                path.display()
            );
            if write {
                let data = Path::new(concat!(
                    env!("CARGO_MANIFEST_DIR"),
                    "/crates/rov-paper/data"
                ));
                rov_paper::report::write(data, "bluerov2_heavy_m30.json", &mlp.to_json())?;
                println!("wrote {}", data.join("bluerov2_heavy_m30.json").display());
            }
        }
    }
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    match Cli::parse().command {
        Some(Command::TrainData {
            output,
            threads,
            vehicle,
            data,
        }) => {
            return train_data(&output.out, threads.threads as usize, &vehicle, &data);
        }
        Some(Command::TrainMerge {
            vehicle,
            round,
            write_weights,
            dir,
        }) => {
            if !shard_dir(&dir).is_dir() {
                return Err(format!("{}: no shard folder", shard_dir(&dir).display()).into());
            }
            return train_merge(&dir, &vehicle, round as usize, write_weights);
        }
        None => {}
    }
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
        let missions =
            training_missions(design.vehicle(), TRAINING_MISSIONS.0, TRAINING_MISSIONS.1)?;
        // 3 fits (2 DAgger students + the final network) of 60 epochs each.
        let epochs = dual_loop::training::DaggerSettings::default().train.epochs as u64;
        let mut bar = progress::Progress::new("training epochs", 3 * epochs);
        let mlp = train(
            &design,
            &missions,
            DAGGER_ROUNDS,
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
    } else if let Some(path) = &cli.network {
        progress(&format!("network {}", path.display()));
        nn_infer::Mlp::load_json(path)?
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
