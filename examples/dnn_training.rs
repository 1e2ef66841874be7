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
//!
//! **Data on many processes** (Slurm job arrays, Kubernetes Indexed Jobs, or by hand): the
//! three data rounds run as shards, each round merged before the next (a DAgger round's
//! student is fitted on the data before it), with `OUT` the same folder throughout:
//! ```text
//! dnn_training data --round 0 --shard K/N --out OUT   # N processes (or from the scheduler)
//! dnn_training merge --round 0 OUT                    # checks round 0, fits student-round1
//! dnn_training data --round 1 --shard K/N --out OUT
//! dnn_training merge --round 1 OUT                    # fits student-round2
//! dnn_training data --round 2 --shard K/N --out OUT
//! dnn_training merge --round 2 OUT                    # the widths, as one process does
//! ```
//! Shards and students go to `OUT/dnn_training/shards/`; the last merge writes what the
//! one-process run writes (loss.csv, byte for byte: each mission's samples depend on that
//! mission alone, and the students travel as JSON, which round-trips every bit). A shard
//! whose file exists is not run again. The steps are the library's
//! (`dual_loop::training::dagger_data_shard`, `dagger_merge`); `docs/deploy/` has a
//! Slurm script that chains them.

#[path = "support/cli.rs"]
mod cli;
#[path = "support/progress.rs"]
mod progress;

use clap::{Parser, Subcommand};
use dual_loop::training::{DaggerJob, DaggerSettings, DaggerStep};
use nn_infer::train::Dataset;
use rov_paper::controllers::paper_design;
use rov_paper::dnn::{
    generate_dataset, paper_train_settings, train_network, training_job, training_scenarios,
};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The random training trajectories and their seed (with the three typical ones).
const RANDOM_SCENARIOS: usize = 29;
const SCENARIO_SEED: u64 = 11;
/// DAgger rounds after the imitation data.
const ROUNDS: usize = 2;

/// Figs. 4-5: the DNN's whole training pipeline from scratch (teacher data, two DAgger
/// rounds, widths m = 10, 20, 30, 40).
#[derive(Parser)]
#[command(args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    output: cli::Output,
    #[command(flatten)]
    threads: cli::Threads,
    /// Replace the committed m = 30 network (crates/rov-paper/data/dnn_m30.json).
    #[arg(long)]
    write_weights: bool,
}

#[derive(Subcommand)]
enum Command {
    /// One shard of one data round into OUT/dnn_training/shards/ (round R > 0 needs the
    /// student that `merge --round R-1` wrote there).
    Data {
        #[command(flatten)]
        output: cli::Output,
        #[command(flatten)]
        threads: cli::Threads,
        #[command(flatten)]
        data: cli::DataShard,
    },
    /// Merges rounds 0..=R (each complete, of one job): fits the next round's student, or
    /// after round 2 trains the widths and writes what the one-process run writes.
    Merge {
        /// The data round merged last.
        #[arg(long, value_name = "R", value_parser = clap::value_parser!(u8).range(0..=2))]
        round: u8,
        /// Replace the committed m = 30 network (after round 2).
        #[arg(long)]
        write_weights: bool,
        /// The --out folder of the data shards.
        dir: PathBuf,
    },
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    match Cli::parse().command {
        Some(Command::Data {
            output,
            threads,
            data,
        }) => {
            return data_shard(&output.out, threads.threads as usize, &data);
        }
        Some(Command::Merge {
            round,
            write_weights,
            dir,
        }) => {
            if !shard_dir(&dir).is_dir() {
                return Err(format!("{}: no shard folder", shard_dir(&dir).display()).into());
            }
            let out = dir.join("dnn_training");
            return cli::run_marked(&out, "dnn_training", || {
                merge(&dir, round as usize, write_weights)
            });
        }
        None => {}
    }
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
    let scenarios = training_scenarios(RANDOM_SCENARIOS, SCENARIO_SEED);
    // Stages: imitation data, 2 x (student fit, DAgger data), the four widths.
    let mut stages = progress::Progress::new("dnn_training", 6);
    stages.step(&format!(
        "imitation data: LMPC on {} trajectories",
        scenarios.len()
    ));
    let mut data = generate_dataset(&scenarios, threads, None)?;
    stages.inc();
    let settings = paper_train_settings();
    for round in 1..=ROUNDS {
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
    widths(&data, &cli.output.out, write)?;
    stages.inc();
    stages.finish(&format!(
        "{} samples, {:.1} s",
        data.len(),
        t.elapsed().as_secs_f64()
    ));
    Ok(())
}

/// The last stage, the same for one process and for a merge: the four widths on the final
/// data, loss.csv, the summary on stdout, and the committed network if asked.
fn widths(data: &Dataset, out: &Path, write: bool) -> Result<(), Box<dyn std::error::Error>> {
    let (summary, m30) = rov_paper::dnn::loss_curves(data, out)?;
    if write {
        m30.save_json("crates/rov-paper/data/dnn_m30.json")?;
        eprintln!("  wrote crates/rov-paper/data/dnn_m30.json");
    }
    println!("m,final_train_mse,final_test_mse");
    for (m, tr, te) in summary {
        println!("{m},{tr:.4e},{te:.4e}");
    }
    println!(
        "wrote {}",
        out.join("dnn_training").join("loss.csv").display()
    );
    Ok(())
}

fn shard_dir(out: &Path) -> PathBuf {
    out.join("dnn_training").join("shards")
}

/// The DAgger settings of the sharded job: the library's defaults (the paper's network
/// and optimiser, which the one-process pipeline above uses too) with its `ROUNDS`.
fn dagger_settings(threads: usize) -> DaggerSettings {
    DaggerSettings {
        rounds: ROUNDS,
        threads,
        ..Default::default()
    }
}

fn data_shard(
    out: &Path,
    threads: usize,
    data: &cli::DataShard,
) -> Result<(), Box<dyn std::error::Error>> {
    let shard = data.resolve("dnn_training")?;
    let round = data.round as usize;
    let scenarios = training_scenarios(RANDOM_SCENARIOS, SCENARIO_SEED);
    let range = shard.range(scenarios.len());
    let t = Instant::now();
    eprintln!(
        "round {round}, shard {shard}: missions {}..{} of {}",
        range.start,
        range.end,
        scenarios.len()
    );
    let run = DaggerJob {
        settings: &dagger_settings(threads),
        dir: &shard_dir(out),
        fingerprint: training_job(RANDOM_SCENARIOS, SCENARIO_SEED),
    }
    .data_shard(&paper_design()?, &scenarios, round, shard)?;
    let c = &run.counts;
    let what = if run.skipped {
        "complete output found, not run again".to_string()
    } else {
        format!("{:.1} s", t.elapsed().as_secs_f64())
    };
    println!(
        "round {round}, shard {shard}: {} samples run, {} labelled ({} with the velocity limits soft), {} teacher failures ({what}) -> {}",
        c.samples,
        c.labelled,
        c.relaxed_labels,
        c.teacher_failures,
        run.path.display()
    );
    Ok(())
}

fn merge(out: &Path, last: usize, write: bool) -> Result<(), Box<dyn std::error::Error>> {
    let dir = shard_dir(out);
    let job = training_job(RANDOM_SCENARIOS, SCENARIO_SEED);
    let missions = training_scenarios(RANDOM_SCENARIOS, SCENARIO_SEED).len();
    let settings = dagger_settings(2);
    if last < ROUNDS {
        match (DaggerJob {
            settings: &settings,
            dir: &dir,
            fingerprint: job,
        })
        .merge(&paper_design()?, missions, last)?
        {
            DaggerStep::Student {
                round,
                path,
                samples,
            } => {
                println!(
                    "rounds 0..={last}: {samples} samples; student of round {round} written to {}; next: `dnn_training data --round {round} --shard K/N --out {}`",
                    path.display(),
                    out.display()
                );
                return Ok(());
            }
            DaggerStep::Trained { .. } => {
                return Err("a merge below the last round trained the final network".into());
            }
        }
    }
    // The last round: the paper's four widths on the whole data, as one process does.
    let (data, rounds, _) = DaggerJob {
        settings: &settings,
        dir: &dir,
        fingerprint: job,
    }
    .merged_data(missions, last)?;
    for (r, c) in rounds.iter().enumerate() {
        eprintln!(
            "round {r}: {} samples run, {} labelled",
            c.samples, c.labelled
        );
    }
    widths(&data, out, write)
}
