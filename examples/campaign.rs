//! A randomised robustness campaign (docs/robustness.md): thousands of short missions of
//! the DNN / LMPC + ENMPC dual loop with the vehicle (Table 1 scaled 0.7-1.4 per parameter,
//! the centre of mass shifted, the plant differing from the model), the thrusters (limits
//! scaled, one disabled), sigma, the start, an earth-fixed current, force noise and
//! injected solver failures drawn at random; 12 % of the missions carry one implausible
//! input, which must be rejected with a typed error. Prints the counts and writes
//! `campaign.md` and `campaign.csv` (one row per mission) to `target/paper/campaign/`.
//!
//! Run: `cargo run --release --example campaign [-- --missions N --samples N --seed S]`

#[path = "support/cli.rs"]
mod cli;
#[path = "support/progress.rs"]
mod progress;

use clap::Parser;
use rov_paper::campaign::{CampaignSettings, run_campaign};
use std::fmt::Write as _;

/// Randomised missions through the dual loop; every outcome typed and counted.
#[derive(Parser)]
struct Cli {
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
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // STATUS-campaign.txt says whether the files there are this run's (complete) or stale.
    cli::run_marked(&Cli::parse().output.out.join("campaign"), "campaign", work)
}

fn work() -> Result<(), Box<dyn std::error::Error>> {
    let cli = Cli::parse();
    let settings = CampaignSettings {
        missions: cli.missions as usize,
        samples: cli.samples as usize,
        seed: cli.seed,
        threads: cli.threads.threads as usize,
        ..Default::default()
    };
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
    if report.panics() > 0 || !report.implausible_accepted().is_empty() {
        return Err(format!(
            "{} panics, {} implausible inputs accepted",
            report.panics(),
            report.implausible_accepted().len()
        )
        .into());
    }
    Ok(())
}
