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
//! Shards go to `OUT/dnn_training/shards/`; each merge writes the round's merged data set
//! `data-roundR.bin` there; the last writes what the one-process run writes (loss.csv,
//! byte for byte: each mission's samples depend on that mission alone, and the students
//! travel as JSON, which round-trips every bit). A shard whose file exists is not run
//! again. `docs/deploy/` has a Slurm script that chains the six steps.

#[path = "support/cli.rs"]
mod cli;
#[path = "support/progress.rs"]
mod progress;

use clap::{Parser, Subcommand};
use dual_loop::shard::Shard;
use dual_loop::training::{merge_dataset_shards, write_dataset_shard};
use nn_infer::Mlp;
use nn_infer::train::Dataset;
use rov_paper::dnn::{
    dataset_fingerprint, generate_dataset, generate_dataset_shard, paper_train_settings,
    train_network, training_scenarios,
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
        /// The data round: 0 (the teacher drives), 1 or 2 (DAgger: the student drives).
        #[arg(long, value_name = "R", value_parser = clap::value_parser!(u8).range(0..=2))]
        round: u8,
        /// Shard K of N of the round's missions; without it, the shard of the Slurm array
        /// task or Kubernetes Indexed Job pod, or else all of them (1/1).
        #[arg(long, value_name = "K/N", value_parser = parse_shard)]
        shard: Option<Shard>,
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

fn parse_shard(s: &str) -> Result<Shard, String> {
    Shard::parse(s).map_err(|e| e.to_string())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    match Cli::parse().command {
        Some(Command::Data {
            output,
            threads,
            round,
            shard,
        }) => {
            return data_shard(&output.out, threads.threads as usize, round as usize, shard);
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

fn student_path(out: &Path, round: usize) -> PathBuf {
    shard_dir(out).join(format!("student-round{round}.json"))
}

/// The student of `round` (none for round 0) and its JSON text (part of the round's
/// fingerprint: shards of a round driven by another student do not merge).
fn student(
    out: &Path,
    round: usize,
) -> Result<(Option<Mlp>, Option<String>), Box<dyn std::error::Error>> {
    if round == 0 {
        return Ok((None, None));
    }
    let path = student_path(out, round);
    let text = std::fs::read_to_string(&path).map_err(|e| {
        format!(
            "{}: {e} (run `dnn_training merge --round {} {}` first)",
            path.display(),
            round - 1,
            out.display()
        )
    })?;
    Ok((Some(Mlp::from_json(&text)?), Some(text)))
}

fn data_shard(
    out: &Path,
    threads: usize,
    round: usize,
    shard: Option<Shard>,
) -> Result<(), Box<dyn std::error::Error>> {
    let shard = match shard {
        Some(s) => s,
        None => match Shard::from_env()? {
            Some(s) => {
                eprintln!("dnn_training: shard {s} from the scheduler's environment");
                s
            }
            None => Shard::WHOLE,
        },
    };
    let scenarios = training_scenarios(RANDOM_SCENARIOS, SCENARIO_SEED);
    let (student, json) = student(out, round)?;
    let fingerprint = dataset_fingerprint(round, RANDOM_SCENARIOS, SCENARIO_SEED, json.as_deref());
    let path = shard_dir(out).join(format!("round{round}-{}.bin", shard.file_stem()));
    if let Ok(done) = dual_loop::training::read_dataset_shard(&path) {
        if done.fingerprint == fingerprint && done.shard == shard {
            println!(
                "round {round}, shard {shard}: complete output found, not run again ({})",
                path.display()
            );
            return Ok(());
        }
        if done.fingerprint != fingerprint {
            return Err(format!(
                "{}: a shard of another job (another student or version); remove the folder's round {round} shards",
                path.display()
            )
            .into());
        }
    }
    dual_loop::shard::remove_stale_temporaries(&shard_dir(out), &format!("round{round}-"))?;
    let range = shard.range(scenarios.len());
    let t = Instant::now();
    eprintln!(
        "round {round}, shard {shard}: missions {}..{} of {}",
        range.start,
        range.end,
        scenarios.len()
    );
    let (data, counts) = generate_dataset_shard(&scenarios, shard, threads, student.as_ref())?;
    write_dataset_shard(&path, shard, fingerprint, scenarios.len(), &data, &counts)?;
    println!(
        "round {round}, shard {shard}: {} samples run, {} labelled, {} teacher failures, {:.1} s -> {}",
        counts.samples,
        counts.labelled,
        counts.teacher_failures,
        t.elapsed().as_secs_f64(),
        path.display()
    );
    Ok(())
}

fn merge(out: &Path, last: usize, write: bool) -> Result<(), Box<dyn std::error::Error>> {
    let dir = shard_dir(out);
    let mut data: Option<Dataset> = None;
    for round in 0..=last {
        let (merged, counts, n) = merge_dataset_shards(&dir, &format!("round{round}-"))?;
        // Every round's shards were driven by the student now in the folder.
        let (_, json) = student(out, round)?;
        let expect = dataset_fingerprint(round, RANDOM_SCENARIOS, SCENARIO_SEED, json.as_deref());
        let found = dual_loop::training::read_dataset_shard(&dir.join(format!(
            "round{round}-{}.bin",
            Shard::new(1, n)?.file_stem()
        )))?
        .fingerprint;
        if found != expect {
            return Err(format!(
                "round {round}: its shards are of another job (fingerprint {found:016x}, expected {expect:016x}: another student or version)"
            )
            .into());
        }
        eprintln!(
            "round {round}: {n} shards, {} samples run, {} labelled",
            counts.samples, counts.labelled
        );
        data = Some(match data {
            None => merged,
            Some(mut d) => {
                d.inputs.extend(merged.inputs);
                d.targets.extend(merged.targets);
                d
            }
        });
    }
    let data = data.ok_or("no round merged")?;
    write_dataset_shard(
        &dir.join(format!("data-round{last}.bin")),
        Shard::WHOLE,
        dataset_fingerprint(last, RANDOM_SCENARIOS, SCENARIO_SEED, None),
        1,
        &data,
        &Default::default(),
    )?;
    if last < ROUNDS {
        let (next, _) = train_network(&data, 30, &paper_train_settings())?;
        next.save_json(student_path(out, last + 1))?;
        println!(
            "rounds 0..={last}: {} samples; student of round {} written to {}; next: `dnn_training data --round {} --shard K/N --out {}`",
            data.len(),
            last + 1,
            student_path(out, last + 1).display(),
            last + 1,
            out.display()
        );
        return Ok(());
    }
    widths(&data, out, write)
}
