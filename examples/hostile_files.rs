//! A randomised campaign of hostile vehicle and settings files (issue #28,
//! docs/robustness.md): mutations of the two shipped vehicle files (lengths, types,
//! magnitudes across the plausibility bounds, special values, removed and unknown keys),
//! each read, designed and flown on a short helix with LMPC + ENMPC as a user would. Prints
//! the counts by outcome and writes `hostile_files.md`, `hostile_files.csv` (one row per
//! file, replayable by index) and the text of any defect file to
//! `target/paper/hostile_files/`. Fails (exit status 1) on any panic, any refusal without
//! a field, or any accepted file whose run failed every solve.
//!
//! Run: `cargo run --release --example hostile_files [-- --files N --seed S]`

#[path = "support/cli.rs"]
mod cli;

use clap::Parser;
use rov_paper::hostile::{csv, run_files, summarise};
use std::fmt::Write as _;

/// Hostile vehicle and settings files through the library; every outcome counted.
#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    output: cli::Output,
    #[command(flatten)]
    threads: cli::Threads,
    /// Files to draw.
    #[arg(long, value_name = "N", default_value_t = 10_000, value_parser = clap::value_parser!(u32).range(1..=10_000_000))]
    files: u32,
    /// Base seed (file i uses seed + i).
    #[arg(long, value_name = "S", default_value_t = 2028)]
    seed: u64,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    cli::run_marked(
        &Cli::parse().output.out.join("hostile_files"),
        "hostile_files",
        work,
    )
}

fn work() -> Result<(), Box<dyn std::error::Error>> {
    let cli = Cli::parse();
    let start = std::time::Instant::now();
    // The library's panics (there should be none) are caught per file and listed in the
    // summary; the default hook would print each one's backtrace note as well.
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let results = run_files(cli.seed, cli.files as usize, cli.threads.threads as usize);
    std::panic::set_hook(hook);
    let results = results?;
    let summary = summarise(&results);
    let mut md = format!(
        "# Hostile vehicle and settings files\n\n{} files (seed {}), mutations of \
         examples/vehicles/*.toml, each read, designed and flown for {} samples.\n\n{summary}",
        summary.files,
        cli.seed,
        rov_paper::hostile::RUN_SAMPLES
    );
    let _ = writeln!(
        md,
        "\nRun time: {:.1} s on {} threads.",
        start.elapsed().as_secs_f64(),
        cli.threads.threads
    );
    let dir = cli.output.out.join("hostile_files");
    rov_paper::report::write(&dir, "hostile_files.md", &md)?;
    rov_paper::report::write(&dir, "hostile_files.csv", &csv(&results)?)?;
    for d in &summary.defects {
        rov_paper::report::write(&dir, &format!("defect_{}.toml", d.index), &d.text)?;
    }
    println!("{md}");
    if summary.defects.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "{} defect files (panics, refusals without a field, runs that failed every \
             solve): see {}",
            summary.defects.len(),
            dir.display()
        )
        .into())
    }
}
