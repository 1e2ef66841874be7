//! A randomised robustness campaign (docs/robustness.md): thousands of short missions of
//! the DNN / LMPC + ENMPC dual loop with the vehicle (Table 1 scaled 0.7-1.4 per parameter,
//! the centre of mass shifted, the plant differing from the model), the thrusters (limits
//! scaled, one disabled), sigma, the start, an earth-fixed current, force noise and
//! injected solver failures drawn at random; 12 % of the missions carry one implausible
//! input, which must be rejected with a typed error. Prints the counts and writes
//! `campaign.md` and `campaign.csv` (one row per mission) to `OUT/campaign/`.
//!
//! Run: `cargo run --release --example campaign [-- --missions N --samples N --seed S]`
//!
//! **On many processes** (a Slurm job array, a Kubernetes Indexed Job, or by hand): each
//! process runs one shard, `--shard K/N` (or, without `--shard`, the shard its Slurm array
//! task or Indexed Job pod is: `SLURM_ARRAY_TASK_ID` with `SLURM_ARRAY_TASK_MIN`/`MAX` or
//! `COUNT`, `JOB_COMPLETION_INDEX` with `JOB_COMPLETIONS`), and writes
//! `OUT/campaign/shards/shard-K-of-N.csv` and `.summary.toml` atomically; then
//! `campaign merge OUT` checks that every shard is there once and from the same settings
//! and writes `OUT/campaign/campaign.csv` and `campaign.md`, byte for byte those of one
//! process (the run-time line aside). Mission i is the same whatever the shard count (its
//! seed is `seed + i`). A shard whose complete output exists is skipped, so re-running a
//! job resumes it. `docs/deploy/` has the sbatch script and the Kubernetes manifest.

#[path = "support/cli.rs"]
mod cli;
#[path = "support/progress.rs"]
mod progress;

use clap::{Parser, Subcommand};
use dual_loop::shard::Shard;
use rov_paper::campaign::{CampaignSettings, merge_campaign, run_campaign, run_campaign_shard};
use std::fmt::Write as _;
use std::path::PathBuf;

/// Randomised missions through the dual loop; every outcome typed and counted.
#[derive(Parser)]
#[command(args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    output: cli::Output,
    #[command(flatten)]
    threads: cli::Threads,
    /// Missions to draw.
    #[arg(long, value_name = "N", default_value_t = 2000, value_parser = clap::value_parser!(u32).range(1..=1_000_000))]
    missions: u32,
    /// Samples of 0.5 s per mission.
    #[arg(long, value_name = "N", default_value_t = 60, value_parser = clap::value_parser!(u32).range(1..=2000))]
    samples: u32,
    /// Base seed (mission i uses seed + i).
    #[arg(long, value_name = "S", default_value_t = 2026)]
    seed: u64,
    /// Fly the offset-free dual loop (an estimator of the current and of the model's
    /// gaps in front of the paper's loop) instead of the paper's loop; the same draws.
    #[arg(long)]
    offset_free: bool,
    /// Run shard K of N only (missions in contiguous blocks), into OUT/campaign/shards/;
    /// without it, a Slurm array task or Kubernetes Indexed Job pod runs its own shard.
    #[arg(long, value_name = "K/N", value_parser = cli::parse_shard)]
    shard: Option<Shard>,
}

#[derive(Subcommand)]
enum Command {
    /// Merge the shards in DIR/campaign/shards/ into DIR/campaign/campaign.csv and
    /// campaign.md (every shard present once, from one campaign).
    Merge {
        /// The --out folder the shards were run with.
        dir: PathBuf,
    },
}

fn main() -> std::process::ExitCode {
    // The error's message, not its Debug form (a merge's "missing shard 2 of 4" is read by
    // people and by scripts).
    match run(Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("Error: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<(), Box<dyn std::error::Error>> {
    if let Some(Command::Merge { dir }) = &cli.command {
        let dir = dir.join("campaign");
        // Nothing is written (no STATUS, no lock) where there is no shard folder to merge.
        if !dir.join("shards").is_dir() {
            return Err(format!(
                "{}: no shard folder (run the shards with --shard K/N --out {} first)",
                dir.join("shards").display(),
                dir.parent().unwrap_or(&dir).display()
            )
            .into());
        }
        return cli::run_marked(&dir.clone(), "campaign", || merge(&dir));
    }
    match cli::shard_or_env("campaign", cli.shard)? {
        Some(s) => run_shard(&cli, s),
        // STATUS-campaign.txt says whether the files there are this run's (complete) or stale.
        None => cli::run_marked(&cli.output.out.join("campaign"), "campaign", || work(&cli)),
    }
}

fn settings(cli: &Cli) -> CampaignSettings {
    CampaignSettings {
        missions: cli.missions as usize,
        samples: cli.samples as usize,
        seed: cli.seed,
        threads: cli.threads.threads as usize,
        offset_free: cli.offset_free,
        ..Default::default()
    }
}

/// The failures that fail a campaign: a panic, an implausible input accepted.
fn check(panics: usize, accepted: usize) -> Result<(), Box<dyn std::error::Error>> {
    if panics > 0 || accepted > 0 {
        return Err(format!("{panics} panics, {accepted} implausible inputs accepted").into());
    }
    Ok(())
}

fn run_shard(cli: &Cli, shard: Shard) -> Result<(), Box<dyn std::error::Error>> {
    let settings = settings(cli);
    let dir = cli.output.out.join("campaign").join("shards");
    let range = shard.range(settings.missions);
    let start = std::time::Instant::now();
    let bar = std::sync::Mutex::new(progress::Progress::new(
        &format!("shard {shard}"),
        range.len() as u64,
    ));
    let run = run_campaign_shard(settings, shard, &dir, &|done| {
        if let Ok(mut b) = bar.lock() {
            b.inc();
            if done % 250 == 0 {
                b.step(&format!("{done} missions run"));
            }
        }
    })?;
    let what = if run.skipped {
        "complete output found, not run again".to_string()
    } else {
        format!("{:.1} s", start.elapsed().as_secs_f64())
    };
    if let Ok(b) = bar.into_inner() {
        b.finish(&format!(
            "shard {shard}: missions {}..{} ({what})",
            range.start, range.end
        ));
    }
    println!(
        "shard {shard}: {} missions ({} completed, {} rejected, {} stopped, {} panicked) -> {}",
        run.summary.missions,
        run.summary.completed,
        run.summary.rejected,
        run.summary.stopped,
        run.summary.panics,
        run.summary_file.display()
    );
    check(run.summary.panics, run.summary.implausible_accepted.len())
}

fn merge(dir: &std::path::Path) -> Result<(), Box<dyn std::error::Error>> {
    let start = std::time::Instant::now();
    let (summary, n) = merge_campaign(&dir.join("shards"), &dir.join("campaign.csv"))?;
    let mut md = summary.markdown();
    let _ = writeln!(
        md,
        "\nMerged from {n} shards in {:.1} s.",
        start.elapsed().as_secs_f64()
    );
    rov_paper::report::write(dir, "campaign.md", &md)?;
    println!("{md}");
    eprintln!(
        "merged {n} shards into {}",
        dir.join("campaign.csv").display()
    );
    check(summary.panics, summary.implausible_accepted.len())
}

fn work(cli: &Cli) -> Result<(), Box<dyn std::error::Error>> {
    let settings = settings(cli);
    let start = std::time::Instant::now();
    let bar = std::sync::Mutex::new(progress::Progress::new(
        "missions",
        settings.missions as u64,
    ));
    let report = run_campaign(settings, &|done| {
        if let Ok(mut b) = bar.lock() {
            b.inc();
            // One plain line per 250 missions where stderr is not a terminal.
            if done % 250 == 0 {
                b.step(&format!("{done} missions run"));
            }
        }
    })?;
    if let Ok(b) = bar.into_inner() {
        b.finish("campaign complete");
    }
    let mut md = report.markdown();
    let _ = writeln!(
        md,
        "\nRun time: {:.1} s on {} threads.",
        start.elapsed().as_secs_f64(),
        settings.threads
    );
    let csv = report.csv()?;
    let dir = cli.output.out.join("campaign");
    rov_paper::report::write(&dir, "campaign.md", &md)?;
    rov_paper::report::write(&dir, "campaign.csv", &csv)?;
    println!("{md}");
    check(report.panics(), report.implausible_accepted().len())
}
