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
use rov_paper::campaign::{CampaignSettings, MissionOutcome, run_campaign};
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
    let mut csv = String::from(
        "index,implausible,outer,disabled_thruster,model_mismatch,current_speed,noise_sigma,failure_rate,start_offset,outcome,detail,avg_error,max_error,final_error,samples_kept\n",
    );
    for (d, o) in &report.missions {
        let (outcome, detail, avg, max, fin, kept) = match o {
            MissionOutcome::Rejected { stage, reason, .. } => (
                "rejected",
                format!("{stage}: {reason}"),
                f64::NAN,
                f64::NAN,
                f64::NAN,
                0,
            ),
            MissionOutcome::Completed {
                avg_error,
                max_error,
                final_error,
                samples_kept,
                failures,
                ..
            } => (
                "completed",
                format!("{} controller failures", failures.values().sum::<usize>()),
                *avg_error,
                *max_error,
                *final_error,
                *samples_kept,
            ),
            MissionOutcome::Stopped {
                kind, samples_kept, ..
            } => (
                "stopped",
                kind.clone(),
                f64::NAN,
                f64::NAN,
                f64::NAN,
                *samples_kept,
            ),
            MissionOutcome::Panicked { message } => {
                ("panicked", message.clone(), f64::NAN, f64::NAN, f64::NAN, 0)
            }
        };
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{:.4},{:.2},{:.4},{:.4},{outcome},\"{}\",{avg:.6},{max:.6},{fin:.6},{kept}",
            d.index,
            d.implausible.unwrap_or(""),
            d.outer,
            d.disabled_thruster
                .map(|i| i.to_string())
                .unwrap_or_default(),
            d.model_mismatch,
            d.current_speed,
            d.noise_sigma,
            d.failure_rate,
            d.start_offset,
            detail.replace('"', "'"),
        );
    }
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
