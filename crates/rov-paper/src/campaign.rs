//! A randomised robustness campaign: thousands of short DNN/LMPC + ENMPC missions with the
//! vehicle, thrusters, settings, start, current, noise and solver failures drawn at random,
//! some of them deliberately outside plausible bounds. Every mission ends in one of four
//! counted outcomes (rejected with a typed error, completed, stopped with its partial
//! trace, panicked) and the report gives the figures of docs/robustness.md.
//!
//! Each mission is drawn from its own seed (`seed + index`), so any mission of a campaign
//! can be replayed alone with [`run_mission`], and the figures do not depend on the
//! number of threads.

use crate::PaperError;
use control_core::Policy;
use control_core::rng::SplitMix64;
use dual_loop::ThrusterActuator;
use dual_loop::faults::InjectFailures;
use dual_loop::shard::{AtomicFile, Fingerprint, Shard, check_complete_in};
use dual_loop::vehicle::{EstimatorSettings, MissionSimulation, SolvedLast};
use dual_loop::{
    DualLoopDesign, DualLoopSettings, GaussianDisturbance, Helix, MissionResult, Outer, PathMission,
};
use nalgebra::{SVector, Vector3, Vector5};
use nn_infer::Mlp;
use rayon::prelude::*;
use rov_alloc::{PseudoInverse, Saturation, ThrusterLayout};
use rov_model::{EarthCurrent, OceanCurrent, Rov5Dof, Rov5DofParams};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// How many missions, how long, from which seed, on how many threads.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CampaignSettings {
    /// Missions drawn. Default 2000.
    pub missions: usize,
    /// Samples of 0.5 s per mission. Default 60 (30 s: the approach to the helix, where
    /// the start offsets, currents and faults bite).
    pub samples: usize,
    /// Base seed; mission i uses `seed + i`. Default 2026.
    pub seed: u64,
    /// Worker threads. Default 2.
    pub threads: usize,
    /// Fraction of missions drawn with one deliberately implausible input (which must be
    /// rejected). Default 0.12.
    pub implausible_fraction: f64,
    /// Fly every mission with the offset-free dual loop (an extended Kalman filter with a
    /// horizontal earth-fixed current and a body force as states in front of the same
    /// loop, `dual_loop::vehicle::OffsetFreeLoop` with `EstimatorSettings::default()`)
    /// instead of the paper's loop. The draws are the same. Default false.
    pub offset_free: bool,
}

impl Default for CampaignSettings {
    fn default() -> Self {
        Self {
            missions: 2000,
            samples: 60,
            seed: 2026,
            threads: 2,
            implausible_fraction: 0.12,
            offset_free: false,
        }
    }
}

/// A completed mission whose final position error exceeds this (m) lost the path.
pub const LOST: f64 = 1.0;

/// The deliberately implausible inputs a mission may carry (each must be rejected).
const IMPLAUSIBLE: [&str; 10] = [
    "mass 1e308 kg",
    "mass 5e-324 kg",
    "NaN damping",
    "ill-conditioned inertia (I_y 1e-6, no added inertia)",
    "thruster limit 1e308 N",
    "thruster range 2e-9 N",
    "sigma 1e308 m/s",
    "increment limit 1e-300",
    "velocity limit 1e308",
    "inner horizon 1e12",
];

/// What one mission was drawn with (enough to read a worst case; replay it with
/// [`run_mission`] and its index).
#[derive(Debug, Clone, PartialEq)]
pub struct MissionDraw {
    /// Index in the campaign (its seed is `seed + index`).
    pub index: usize,
    /// The implausible input, if any (one of a fixed list).
    pub implausible: Option<&'static str>,
    /// Outer loop: `"LMPC"` or `"DNN"`.
    pub outer: &'static str,
    /// Thruster disabled from the start, if any.
    pub disabled_thruster: Option<usize>,
    /// Whether the plant's parameters differ from the controllers' model (by up to 10 %).
    pub model_mismatch: bool,
    /// Current speed at the surface, m/s (0: none).
    pub current_speed: f64,
    /// Force noise standard deviation on X, Y, Z, N.
    pub noise_sigma: f64,
    /// Fraction of solves failed on purpose.
    pub failure_rate: f64,
    /// Start offset from the path, m.
    pub start_offset: f64,
}

/// How a mission ended.
#[derive(Debug, Clone, PartialEq)]
pub enum MissionOutcome {
    /// An input was refused before the run, with a typed error.
    Rejected {
        /// Which constructor refused it: `vehicle`, `layout` or `design`.
        stage: &'static str,
        /// The error's kind (variant and field), for counting.
        reason: String,
        /// The full message.
        message: String,
    },
    /// The run finished every sample.
    Completed {
        /// Mean position error over the mission, m.
        avg_error: f64,
        /// Largest position error, m.
        max_error: f64,
        /// Position error at the end, m.
        final_error: f64,
        /// Samples that solved.
        solves: usize,
        /// Controller failures by kind (each held the previous command).
        failures: BTreeMap<String, usize>,
        /// Samples recorded.
        samples_kept: usize,
    },
    /// The run had to stop; the samples before it are kept.
    Stopped {
        /// The stop's kind.
        kind: String,
        /// The full message.
        message: String,
        /// Samples recorded before the stop.
        samples_kept: usize,
        /// Controller failures before the stop, by kind.
        failures: BTreeMap<String, usize>,
    },
    /// Something panicked (a defect: the campaign asserts there are none).
    Panicked {
        /// The panic message.
        message: String,
    },
}

/// The campaign's missions and outcomes, with the counts of docs/robustness.md.
#[derive(Debug, Clone)]
pub struct CampaignReport {
    /// The settings it ran with.
    pub settings: CampaignSettings,
    /// One entry per mission, in index order.
    pub missions: Vec<(MissionDraw, MissionOutcome)>,
}

impl CampaignReport {
    /// `campaign.csv`: one row per mission, written by a CSV writer (a field with a comma,
    /// a quote or a line break is quoted), every row with the header's 15 fields.
    ///
    /// # Errors
    /// [`PaperError::Io`] if the writer fails (it writes to memory).
    pub fn csv(&self) -> Result<String, PaperError> {
        let mut w = csv_writer(Vec::new());
        let io = |e: csv::Error| PaperError::Io(format!("campaign.csv: {e}"));
        w.write_record(CSV_HEADER).map_err(io)?;
        for (d, o) in &self.missions {
            w.write_record(csv_record(d, o)).map_err(io)?;
        }
        let bytes = w
            .into_inner()
            .map_err(|e| PaperError::Io(format!("campaign.csv: {e}")))?;
        String::from_utf8(bytes).map_err(|e| PaperError::Io(format!("campaign.csv: {e}")))
    }

    /// The figures of [`CampaignReport::markdown`] as a mergeable summary (the counts by
    /// reason, kind and outer loop, the worst mission: [`CampaignSummary`]'s fields).
    pub fn summary(&self) -> CampaignSummary {
        let mut s = CampaignSummary::new(self.settings);
        for (d, o) in &self.missions {
            s.add(d, o);
        }
        s
    }

    /// Missions that panicked.
    pub fn panics(&self) -> usize {
        self.count(|o| matches!(o, MissionOutcome::Panicked { .. }))
    }

    /// Missions that completed.
    pub fn completed(&self) -> usize {
        self.count(|o| matches!(o, MissionOutcome::Completed { .. }))
    }

    /// Missions that were rejected.
    pub fn rejected(&self) -> usize {
        self.count(|o| matches!(o, MissionOutcome::Rejected { .. }))
    }

    /// Missions that stopped.
    pub fn stopped(&self) -> usize {
        self.count(|o| matches!(o, MissionOutcome::Stopped { .. }))
    }

    fn count(&self, f: impl Fn(&MissionOutcome) -> bool) -> usize {
        self.missions.iter().filter(|(_, o)| f(o)).count()
    }

    /// Implausible draws that were not rejected (must be empty).
    pub fn implausible_accepted(&self) -> Vec<&MissionDraw> {
        self.missions
            .iter()
            .filter(|(d, o)| {
                d.implausible.is_some() && !matches!(o, MissionOutcome::Rejected { .. })
            })
            .map(|(d, _)| d)
            .collect()
    }

    /// The figures as a markdown section ([`CampaignSummary::markdown`]).
    pub fn markdown(&self) -> String {
        self.summary().markdown()
    }
}

/// `campaign.csv`'s header (15 fields).
const CSV_HEADER: [&str; 15] = [
    "index",
    "implausible",
    "outer",
    "disabled_thruster",
    "model_mismatch",
    "current_speed",
    "noise_sigma",
    "failure_rate",
    "start_offset",
    "outcome",
    "detail",
    "avg_error",
    "max_error",
    "final_error",
    "samples_kept",
];

/// A CSV writer that quotes a field only where it must (a comma, a quote, a line break).
fn csv_writer<W: std::io::Write>(w: W) -> csv::Writer<W> {
    csv::WriterBuilder::new()
        .quote_style(csv::QuoteStyle::Necessary)
        .from_writer(w)
}

/// One mission's row of `campaign.csv`.
fn csv_record(d: &MissionDraw, o: &MissionOutcome) -> [String; 15] {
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
    [
        d.index.to_string(),
        d.implausible.unwrap_or("").to_string(),
        d.outer.to_string(),
        d.disabled_thruster
            .map(|i| i.to_string())
            .unwrap_or_default(),
        d.model_mismatch.to_string(),
        format!("{:.4}", d.current_speed),
        format!("{:.2}", d.noise_sigma),
        format!("{:.4}", d.failure_rate),
        format!("{:.4}", d.start_offset),
        outcome.to_string(),
        detail,
        format!("{avg:.6}"),
        format!("{max:.6}"),
        format!("{fin:.6}"),
        kept.to_string(),
    ]
}

/// The completed mission with the largest final error (the last of equal ones in index
/// order, as `Iterator::max_by` picks).
#[derive(Debug, Clone, PartialEq)]
pub struct WorstMission {
    /// Its draw.
    pub draw: MissionDraw,
    /// Its final position error, m.
    pub final_error: f64,
    /// Its largest position error, m.
    pub max_error: f64,
}

/// Everything the campaign's markdown report needs, accumulated mission by mission and
/// mergeable: the summary of shards 1..N merged in order is the summary of the whole
/// campaign, exactly (counts add, the final errors behind the percentiles are kept at full
/// precision, the worst mission is the last maximum in index order).
#[derive(Debug, Clone, PartialEq)]
pub struct CampaignSummary {
    /// The campaign's settings (`threads` is not part of the figures).
    pub settings: CampaignSettings,
    /// Missions summarised.
    pub missions: usize,
    /// Missions that completed.
    pub completed: usize,
    /// Missions rejected with a typed error.
    pub rejected: usize,
    /// Missions stopped (partial trace kept).
    pub stopped: usize,
    /// Missions that panicked (a defect).
    pub panics: usize,
    /// Indices of the implausible draws that were not rejected (must be empty).
    pub implausible_accepted: Vec<usize>,
    /// Rejections by stage and reason.
    pub rejected_by_reason: BTreeMap<String, usize>,
    /// Stops by kind.
    pub stopped_by_kind: BTreeMap<String, usize>,
    /// Controller failures inside accepted runs, by kind.
    pub failures_by_kind: BTreeMap<String, usize>,
    /// Samples recorded in the kept traces (completed and stopped runs).
    pub samples_kept: usize,
    /// Final errors of the completed missions, LMPC outer loop then DNN, in index order.
    pub final_errors: [Vec<f64>; 2],
    /// (lost, completed) for plant = model in still water, plant = model in a current,
    /// plant differing from the model.
    pub lost: [(usize, usize); 3],
    /// (lost, completed) for plant = model in a current, by its mean speed:
    /// [`CURRENT_BINS`].
    pub lost_by_current: [(usize, usize); 4],
    /// The completed mission with the largest final error.
    pub worst: Option<WorstMission>,
}

const OUTERS: [&str; 2] = ["LMPC", "DNN"];

/// The current-speed bins of [`CampaignSummary::lost_by_current`], m/s: [lower, upper).
pub const CURRENT_BINS: [(f64, f64); 4] =
    [(0.0, 0.05), (0.05, 0.1), (0.1, 0.15), (0.15, f64::INFINITY)];

impl CampaignSummary {
    /// An empty summary.
    pub fn new(settings: CampaignSettings) -> Self {
        Self {
            settings,
            missions: 0,
            completed: 0,
            rejected: 0,
            stopped: 0,
            panics: 0,
            implausible_accepted: Vec::new(),
            rejected_by_reason: BTreeMap::new(),
            stopped_by_kind: BTreeMap::new(),
            failures_by_kind: BTreeMap::new(),
            samples_kept: 0,
            final_errors: [Vec::new(), Vec::new()],
            lost: [(0, 0); 3],
            lost_by_current: [(0, 0); 4],
            worst: None,
        }
    }

    /// Adds one mission (in index order).
    pub fn add(&mut self, d: &MissionDraw, o: &MissionOutcome) {
        self.missions += 1;
        if d.implausible.is_some() && !matches!(o, MissionOutcome::Rejected { .. }) {
            self.implausible_accepted.push(d.index);
        }
        let mut failures = |f: &BTreeMap<String, usize>| {
            for (k, n) in f {
                *self.failures_by_kind.entry(k.clone()).or_insert(0) += n;
            }
        };
        match o {
            MissionOutcome::Rejected { stage, reason, .. } => {
                self.rejected += 1;
                *self
                    .rejected_by_reason
                    .entry(format!("{stage}: {reason}"))
                    .or_insert(0) += 1;
            }
            MissionOutcome::Stopped {
                kind,
                samples_kept,
                failures: f,
                ..
            } => {
                failures(f);
                self.stopped += 1;
                self.samples_kept += samples_kept;
                *self.stopped_by_kind.entry(kind.clone()).or_insert(0) += 1;
            }
            MissionOutcome::Completed {
                final_error,
                max_error,
                samples_kept,
                failures: f,
                ..
            } => {
                failures(f);
                self.completed += 1;
                self.samples_kept += samples_kept;
                if let Some(i) = OUTERS.iter().position(|o| *o == d.outer) {
                    self.final_errors[i].push(*final_error);
                }
                let class = if d.model_mismatch {
                    2
                } else if d.current_speed > 0.0 {
                    1
                } else {
                    0
                };
                self.lost[class].1 += 1;
                if *final_error > LOST {
                    self.lost[class].0 += 1;
                }
                if class == 1
                    && let Some(b) = CURRENT_BINS
                        .iter()
                        .position(|(lo, hi)| d.current_speed >= *lo && d.current_speed < *hi)
                {
                    self.lost_by_current[b].1 += 1;
                    if *final_error > LOST {
                        self.lost_by_current[b].0 += 1;
                    }
                }
                if self
                    .worst
                    .as_ref()
                    .is_none_or(|w| final_error.total_cmp(&w.final_error).is_ge())
                {
                    self.worst = Some(WorstMission {
                        draw: d.clone(),
                        final_error: *final_error,
                        max_error: *max_error,
                    });
                }
            }
            MissionOutcome::Panicked { .. } => self.panics += 1,
        }
    }

    /// Appends the summary of the missions that follow this one's (the next shard).
    pub fn merge(&mut self, other: CampaignSummary) {
        self.missions += other.missions;
        self.completed += other.completed;
        self.rejected += other.rejected;
        self.stopped += other.stopped;
        self.panics += other.panics;
        self.implausible_accepted.extend(other.implausible_accepted);
        for (mine, theirs) in [
            (&mut self.rejected_by_reason, other.rejected_by_reason),
            (&mut self.stopped_by_kind, other.stopped_by_kind),
            (&mut self.failures_by_kind, other.failures_by_kind),
        ] {
            for (k, n) in theirs {
                *mine.entry(k).or_insert(0) += n;
            }
        }
        self.samples_kept += other.samples_kept;
        for (mine, theirs) in self.final_errors.iter_mut().zip(other.final_errors) {
            mine.extend(theirs);
        }
        for (mine, theirs) in self.lost_by_current.iter_mut().zip(other.lost_by_current) {
            mine.0 += theirs.0;
            mine.1 += theirs.1;
        }
        for (mine, theirs) in self.lost.iter_mut().zip(other.lost) {
            mine.0 += theirs.0;
            mine.1 += theirs.1;
        }
        if let Some(w) = other.worst
            && self
                .worst
                .as_ref()
                .is_none_or(|m| w.final_error.total_cmp(&m.final_error).is_ge())
        {
            self.worst = Some(w);
        }
    }

    /// The figures as a markdown section (docs/robustness.md).
    pub fn markdown(&self) -> String {
        let s = &self.settings;
        let mut md = String::new();
        let _ = writeln!(
            md,
            "Campaign: {} missions of {} samples (seed {}), {:.0} % drawn with one implausible input.\n",
            self.missions,
            s.samples,
            s.seed,
            100.0 * s.implausible_fraction
        );
        if s.offset_free {
            let _ = writeln!(
                md,
                "Flown with the offset-free dual loop (an extended Kalman filter with a horizontal earth-fixed current and a body force as states in front of the paper's loop).\n"
            );
        }
        let _ = writeln!(md, "| outcome | missions |\n|---|---|");
        let _ = writeln!(md, "| completed | {} |", self.completed);
        let _ = writeln!(md, "| rejected with a typed error | {} |", self.rejected);
        let _ = writeln!(md, "| stopped (partial trace kept) | {} |", self.stopped);
        let _ = writeln!(md, "| panicked | {} |", self.panics);
        let _ = writeln!(
            md,
            "| implausible input accepted | {} |\n",
            self.implausible_accepted.len()
        );
        let table = |md: &mut String, title: &str, m: &BTreeMap<String, usize>| {
            let _ = writeln!(md, "| {title} | count |\n|---|---|");
            if m.is_empty() {
                let _ = writeln!(md, "| (none) | 0 |");
            }
            for (k, n) in m {
                let _ = writeln!(md, "| {} | {n} |", k.replace('|', "/"));
            }
            md.push('\n');
        };
        table(&mut md, "rejected: reason", &self.rejected_by_reason);
        table(&mut md, "stopped: kind", &self.stopped_by_kind);
        table(
            &mut md,
            "controller failures inside runs (command held)",
            &self.failures_by_kind,
        );
        let _ = writeln!(
            md,
            "Samples recorded in the kept traces: {}.\n",
            self.samples_kept
        );
        let _ = writeln!(
            md,
            "| outer loop | completed | median final error (m) | 95th percentile (m) | worst (m) | lost (final error > {LOST} m) |\n|---|---|---|---|---|---|"
        );
        for (outer, errors) in OUTERS.iter().zip(&self.final_errors) {
            let mut v = errors.clone();
            v.sort_by(f64::total_cmp);
            if let Some(w) = v.last() {
                let q = |p: f64| v[((p * (v.len() - 1) as f64).round() as usize).min(v.len() - 1)];
                let _ = writeln!(
                    md,
                    "| {outer} | {} | {:.3} | {:.3} | {w:.3} | {} |",
                    v.len(),
                    q(0.5),
                    q(0.95),
                    v.iter().filter(|e| **e > LOST).count()
                );
            }
        }
        md.push('\n');
        let lost = |(n, of): (usize, usize)| format!("{n} of {of}");
        let _ = writeln!(
            md,
            "Lost (final error > {LOST} m) among completed missions: plant = model, still water {}; plant = model, current {}; plant differs from the model {}.\n",
            lost(self.lost[0]),
            lost(self.lost[1]),
            lost(self.lost[2]),
        );
        let _ = writeln!(
            md,
            "| current speed (plant = model) | lost / completed |\n|---|---|"
        );
        for ((lo, hi), n) in CURRENT_BINS.iter().zip(self.lost_by_current) {
            let range = if hi.is_finite() {
                format!("{lo:.2}-{hi:.2} m/s")
            } else {
                format!(">= {lo:.2} m/s")
            };
            let _ = writeln!(md, "| {range} | {} |", lost(n));
        }
        md.push('\n');
        if let Some(WorstMission {
            draw: d,
            final_error: fin,
            max_error: max,
        }) = &self.worst
        {
            let _ = writeln!(
                md,
                "Worst completed mission (largest final error): #{} ({} outer loop, start {:.2} m off, current {:.2} m/s, noise {:.0} N, {:.0} % failed solves, disabled thruster {:?}, model mismatch {}): final error {fin:.3} m, maximum {max:.3} m.",
                d.index,
                d.outer,
                d.start_offset,
                d.current_speed,
                d.noise_sigma,
                100.0 * d.failure_rate,
                d.disabled_thruster,
                d.model_mismatch
            );
        }
        md
    }
}

/// Runs the campaign; `progress(done)` is called after each mission (from worker threads).
///
/// # Errors
/// The committed network cannot be loaded, or the thread pool cannot be built. Mission
/// failures are outcomes, not errors.
pub fn run_campaign(
    settings: CampaignSettings,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<CampaignReport, PaperError> {
    let dnn = crate::dnn::committed_network()?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(settings.threads.max(1))
        .build()
        .map_err(|e| PaperError::Setup(format!("thread pool: {e}")))?;
    let done = std::sync::atomic::AtomicUsize::new(0);
    let missions = pool.install(|| {
        (0..settings.missions)
            .into_par_iter()
            .map(|i| {
                let r = run_mission(&settings, i, &dnn);
                progress(done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1);
                r
            })
            .collect()
    });
    Ok(CampaignReport { settings, missions })
}

/// The settings that make two campaigns differ, hashed: missions, samples, seed, the
/// implausible fraction, the committed network and the crate version (not the thread
/// count, which does not change a figure). Written in every shard file; a merge refuses
/// shards whose fingerprints differ.
pub fn campaign_fingerprint(settings: &CampaignSettings) -> u64 {
    Fingerprint::new()
        .str("rov-paper campaign")
        .str(env!("CARGO_PKG_VERSION"))
        .u64(settings.missions as u64)
        .u64(settings.samples as u64)
        .u64(settings.seed)
        .f64s(&[settings.implausible_fraction])
        .u64(u64::from(settings.offset_free))
        .str(crate::dnn::COMMITTED_WEIGHTS)
        .finish()
}

const SHARD_FORMAT: &str = "rov-paper campaign shard 1";

/// A float written exactly (its bits in hex): the percentiles of a merge are those of one
/// process only if the shards' final errors are.
fn hex(v: f64) -> String {
    format!("{:016x}", v.to_bits())
}

fn unhex(s: &str) -> Option<f64> {
    u64::from_str_radix(s, 16).ok().map(f64::from_bits)
}

#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct WorstFile {
    index: usize,
    implausible: Option<String>,
    outer: String,
    disabled_thruster: Option<usize>,
    model_mismatch: bool,
    current_speed: String,
    noise_sigma: String,
    failure_rate: String,
    start_offset: String,
    final_error: String,
    max_error: String,
}

/// A shard's summary file (TOML): which shard of which campaign, its rows file's checksum,
/// and its [`CampaignSummary`] with every float exact.
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct SummaryFile {
    format: String,
    shard: String,
    fingerprint: String,
    missions_total: usize,
    samples: usize,
    seed: String,
    implausible_fraction: String,
    /// Absent in the shards of the paper's loop (written before the option existed).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    offset_free: bool,
    first_mission: usize,
    end_mission: usize,
    rows_file: String,
    rows_checksum: String,
    rows_bytes: u64,
    missions: usize,
    completed: usize,
    rejected: usize,
    stopped: usize,
    panics: usize,
    samples_kept: usize,
    implausible_accepted: Vec<usize>,
    lost: Vec<[usize; 2]>,
    lost_by_current: Vec<[usize; 2]>,
    errors_file: String,
    errors_checksum: String,
    errors_bytes: u64,
    rejected_by_reason: BTreeMap<String, usize>,
    stopped_by_kind: BTreeMap<String, usize>,
    failures_by_kind: BTreeMap<String, usize>,
    worst: Option<WorstFile>,
}

/// A shard file read back: the shard, its fingerprint, its rows and final-errors files
/// (name, checksum, bytes) and its summary (the final errors read by [`read_errors`]).
struct ShardSummary {
    shard: Shard,
    fingerprint: u64,
    rows: CheckedFile,
    errors: CheckedFile,
    summary: CampaignSummary,
}

/// A file of a shard with the checksum and length its summary recorded.
struct CheckedFile {
    name: String,
    checksum: u64,
    bytes: u64,
}

impl SummaryFile {
    fn new(
        shard: Shard,
        (rows_file, rows): (String, (u64, u64)),
        (errors_file, errors): (String, (u64, u64)),
        s: &CampaignSummary,
    ) -> Self {
        let range = shard.range(s.settings.missions);
        Self {
            format: SHARD_FORMAT.into(),
            shard: shard.to_string(),
            fingerprint: format!("{:016x}", campaign_fingerprint(&s.settings)),
            missions_total: s.settings.missions,
            samples: s.settings.samples,
            seed: s.settings.seed.to_string(),
            implausible_fraction: hex(s.settings.implausible_fraction),
            offset_free: s.settings.offset_free,
            first_mission: range.start,
            end_mission: range.end,
            rows_file,
            rows_checksum: format!("{:016x}", rows.0),
            rows_bytes: rows.1,
            missions: s.missions,
            completed: s.completed,
            rejected: s.rejected,
            stopped: s.stopped,
            panics: s.panics,
            samples_kept: s.samples_kept,
            implausible_accepted: s.implausible_accepted.clone(),
            lost: s.lost.iter().map(|&(a, b)| [a, b]).collect(),
            lost_by_current: s.lost_by_current.iter().map(|&(a, b)| [a, b]).collect(),
            errors_file,
            errors_checksum: format!("{:016x}", errors.0),
            errors_bytes: errors.1,
            rejected_by_reason: s.rejected_by_reason.clone(),
            stopped_by_kind: s.stopped_by_kind.clone(),
            failures_by_kind: s.failures_by_kind.clone(),
            worst: s.worst.as_ref().map(|w| WorstFile {
                index: w.draw.index,
                implausible: w.draw.implausible.map(str::to_string),
                outer: w.draw.outer.to_string(),
                disabled_thruster: w.draw.disabled_thruster,
                model_mismatch: w.draw.model_mismatch,
                current_speed: hex(w.draw.current_speed),
                noise_sigma: hex(w.draw.noise_sigma),
                failure_rate: hex(w.draw.failure_rate),
                start_offset: hex(w.draw.start_offset),
                final_error: hex(w.final_error),
                max_error: hex(w.max_error),
            }),
        }
    }

    fn into_summary(self, file: &str) -> Result<ShardSummary, PaperError> {
        let bad = |what: &str| {
            PaperError::Io(format!(
                "{file}: {what} (a damaged or edited shard file; remove it and run the shard again)"
            ))
        };
        if self.format != SHARD_FORMAT {
            return Err(bad(&format!(
                "format `{}`, expected `{SHARD_FORMAT}`",
                self.format
            )));
        }
        let shard = Shard::parse(&self.shard).map_err(|e| bad(&e.to_string()))?;
        let fingerprint =
            u64::from_str_radix(&self.fingerprint, 16).map_err(|_| bad("fingerprint"))?;
        let settings = CampaignSettings {
            missions: self.missions_total,
            samples: self.samples,
            seed: self.seed.parse().map_err(|_| bad("seed"))?,
            threads: CampaignSettings::default().threads,
            implausible_fraction: unhex(&self.implausible_fraction)
                .ok_or_else(|| bad("implausible_fraction"))?,
            offset_free: self.offset_free,
        };
        if campaign_fingerprint(&settings) != fingerprint {
            return Err(bad("its settings do not hash to its fingerprint"));
        }
        let range = shard.range(settings.missions);
        if (self.first_mission, self.end_mission) != (range.start, range.end)
            || self.missions != range.len()
        {
            return Err(bad("its missions are not its shard's block"));
        }
        let lost: [(usize, usize); 3] = match self.lost.as_slice() {
            [a, b, c] => [(a[0], a[1]), (b[0], b[1]), (c[0], c[1])],
            _ => return Err(bad("lost must have 3 entries")),
        };
        let lost_by_current: [(usize, usize); 4] = match self.lost_by_current.as_slice() {
            [a, b, c, e] => [(a[0], a[1]), (b[0], b[1]), (c[0], c[1]), (e[0], e[1])],
            _ => return Err(bad("lost_by_current must have 4 entries")),
        };
        let worst = match self.worst {
            None => None,
            Some(w) => Some(WorstMission {
                draw: MissionDraw {
                    index: w.index,
                    implausible: match w.implausible {
                        None => None,
                        Some(l) => Some(
                            *IMPLAUSIBLE
                                .iter()
                                .find(|k| **k == l)
                                .ok_or_else(|| bad("worst.implausible"))?,
                        ),
                    },
                    outer: OUTERS
                        .iter()
                        .find(|o| **o == w.outer)
                        .ok_or_else(|| bad("worst.outer"))?,
                    disabled_thruster: w.disabled_thruster,
                    model_mismatch: w.model_mismatch,
                    current_speed: unhex(&w.current_speed).ok_or_else(|| bad("worst"))?,
                    noise_sigma: unhex(&w.noise_sigma).ok_or_else(|| bad("worst"))?,
                    failure_rate: unhex(&w.failure_rate).ok_or_else(|| bad("worst"))?,
                    start_offset: unhex(&w.start_offset).ok_or_else(|| bad("worst"))?,
                },
                final_error: unhex(&w.final_error).ok_or_else(|| bad("worst"))?,
                max_error: unhex(&w.max_error).ok_or_else(|| bad("worst"))?,
            }),
        };
        Ok(ShardSummary {
            shard,
            fingerprint,
            rows: CheckedFile {
                checksum: u64::from_str_radix(&self.rows_checksum, 16)
                    .map_err(|_| bad("rows_checksum"))?,
                bytes: self.rows_bytes,
                name: self.rows_file,
            },
            errors: CheckedFile {
                checksum: u64::from_str_radix(&self.errors_checksum, 16)
                    .map_err(|_| bad("errors_checksum"))?,
                bytes: self.errors_bytes,
                name: self.errors_file,
            },
            summary: CampaignSummary {
                settings,
                missions: self.missions,
                completed: self.completed,
                rejected: self.rejected,
                stopped: self.stopped,
                panics: self.panics,
                implausible_accepted: self.implausible_accepted,
                rejected_by_reason: self.rejected_by_reason,
                stopped_by_kind: self.stopped_by_kind,
                failures_by_kind: self.failures_by_kind,
                samples_kept: self.samples_kept,
                final_errors: [Vec::new(), Vec::new()],
                lost,
                lost_by_current,
                worst,
            },
        })
    }
}

fn read_shard_summary(path: &Path) -> Result<ShardSummary, PaperError> {
    let file = path.display().to_string();
    // A summary holds ~20 bytes per completed mission; 1 GiB is far above any shard.
    let text = control_core::files::read_text_bounded(path, 1 << 30)
        .map_err(|e| PaperError::Io(format!("{file}: {e}")))?;
    let raw: SummaryFile = toml::from_str(&text)
        .map_err(|e| PaperError::Io(format!("{file}: not a campaign shard summary: {e}")))?;
    raw.into_summary(&file)
}

/// Checks a file of a shard against the checksum and length its summary recorded, and
/// returns its bytes.
fn read_checked(dir: &Path, shard: Shard, f: &CheckedFile) -> Result<Vec<u8>, PaperError> {
    let path = dir.join(&f.name);
    let bytes =
        std::fs::read(&path).map_err(|e| PaperError::Io(format!("{}: {e}", path.display())))?;
    let sum = Fingerprint::new().bytes(&bytes).finish();
    if bytes.len() as u64 != f.bytes || sum != f.checksum {
        return Err(PaperError::Io(format!(
            "{}: {} bytes with checksum {sum:016x}, its summary recorded {} bytes with {:016x} (damaged, or from another run of shard {shard}); remove the shard's files and run it again",
            path.display(),
            bytes.len(),
            f.bytes,
            f.checksum,
        )));
    }
    Ok(bytes)
}

/// One record of a final-errors file: the outer loop (0 LMPC, 1 DNN) and the completed
/// mission's final error, exact (little-endian f64), in mission order. The shard streams
/// them to disk with its rows, so that it holds no per-mission data; the merge needs them
/// for the exact percentiles.
const ERROR_RECORD: usize = 9;

/// Reads a shard's final-errors file (checked): LMPC's then DNN's, in mission order.
fn read_errors(dir: &Path, s: &ShardSummary) -> Result<[Vec<f64>; 2], PaperError> {
    let bytes = read_checked(dir, s.shard, &s.errors)?;
    let file = || dir.join(&s.errors.name).display().to_string();
    if bytes.len() % ERROR_RECORD != 0 {
        return Err(PaperError::Io(format!(
            "{}: not whole records of {ERROR_RECORD} bytes",
            file()
        )));
    }
    let mut errors: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
    for r in bytes.chunks_exact(ERROR_RECORD) {
        let mut v = [0u8; 8];
        v.copy_from_slice(&r[1..]);
        match r[0] {
            t @ (0 | 1) => errors[t as usize].push(f64::from_le_bytes(v)),
            t => {
                return Err(PaperError::Io(format!(
                    "{}: outer-loop tag {t} (0 or 1 expected)",
                    file()
                )));
            }
        }
    }
    let n: usize = errors.iter().map(Vec::len).sum();
    if n != s.summary.completed {
        return Err(PaperError::Io(format!(
            "{}: {n} final errors for {} completed missions",
            file(),
            s.summary.completed
        )));
    }
    Ok(errors)
}

/// What [`run_campaign_shard`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct CampaignShard {
    /// The shard.
    pub shard: Shard,
    /// Its missions' summary.
    pub summary: CampaignSummary,
    /// Whether a complete output of this shard was found and kept (nothing was run).
    pub skipped: bool,
    /// Its rows file (campaign.csv's header and the shard's rows).
    pub rows: PathBuf,
    /// Its summary file (written last: the shard's completion mark).
    pub summary_file: PathBuf,
}

/// Missions run in parallel per block: a block's rows are written before the next starts,
/// so a shard holds one block of outcomes, never its whole share.
const BLOCK: usize = 128;

/// Runs one shard of a campaign (missions [`Shard::range`] of `settings.missions`) and
/// writes into `dir` its rows, `shard-K-of-N.csv` (`campaign.csv`'s header and rows) and
/// its completed missions' exact final errors, `shard-K-of-N.errors`, both streamed block
/// by block (the shard holds no per-mission data), then its summary
/// `shard-K-of-N.summary.toml` with both files' checksums, each atomically and the summary
/// last: a shard killed half-way leaves no summary, so no merge takes it
/// (its temporaries are removed by the next run). A shard whose complete output (summary
/// and checksummed rows of the same campaign) is already in `dir` is not run again
/// (`skipped`). `progress(done)` is called after each mission.
///
/// # Errors
/// `dir` holds this shard of another campaign (its fingerprint differs); a file cannot be
/// written; the network cannot be loaded or the thread pool built.
pub fn run_campaign_shard(
    settings: CampaignSettings,
    shard: Shard,
    dir: &Path,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<CampaignShard, PaperError> {
    let stem = shard.file_stem();
    let rows = dir.join(format!("{stem}.csv"));
    let summary_file = dir.join(format!("{stem}.summary.toml"));
    let fingerprint = campaign_fingerprint(&settings);
    if summary_file.exists() {
        match read_shard_summary(&summary_file) {
            Ok(s) if s.fingerprint != fingerprint => {
                return Err(PaperError::Setup(format!(
                    "{} is shard {} of another campaign (fingerprint {:016x}, this one {fingerprint:016x}): use another --out, or remove the folder's shards",
                    summary_file.display(),
                    s.shard,
                    s.fingerprint
                )));
            }
            // Complete and intact: kept.
            Ok(s) if s.shard == shard && read_checked(dir, shard, &s.rows).is_ok() => {
                if let Ok(final_errors) = read_errors(dir, &s) {
                    return Ok(CampaignShard {
                        shard,
                        summary: CampaignSummary {
                            final_errors,
                            ..s.summary
                        },
                        skipped: true,
                        rows,
                        summary_file,
                    });
                }
            }
            // Damaged or incomplete: run again (the files are replaced atomically).
            _ => {}
        }
    }
    dual_loop::shard::remove_stale_temporaries(dir, &stem)?;
    let dnn = crate::dnn::committed_network()?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(settings.threads.max(1))
        .build()
        .map_err(|e| PaperError::Setup(format!("thread pool: {e}")))?;
    let io = |e: csv::Error| PaperError::Io(format!("{}: {e}", rows.display()));
    let errors_name = format!("{stem}.errors");
    let mut out = AtomicFile::create(&rows)?;
    let mut errors = AtomicFile::create(dir.join(&errors_name))?;
    let mut w = csv_writer(Vec::new());
    w.write_record(CSV_HEADER).map_err(io)?;
    let mut summary = CampaignSummary::new(settings);
    let done = std::sync::atomic::AtomicUsize::new(0);
    let range = shard.range(settings.missions);
    let mut start = range.start;
    while start < range.end {
        let end = (start + BLOCK * settings.threads.max(1)).min(range.end);
        let block: Vec<(MissionDraw, MissionOutcome)> = pool.install(|| {
            (start..end)
                .into_par_iter()
                .map(|i| {
                    let r = run_mission(&settings, i, &dnn);
                    progress(done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1);
                    r
                })
                .collect()
        });
        let mut records = Vec::with_capacity(ERROR_RECORD * block.len());
        for (d, o) in &block {
            summary.add(d, o);
            w.write_record(csv_record(d, o)).map_err(io)?;
            if let (MissionOutcome::Completed { final_error, .. }, Some(t)) =
                (o, OUTERS.iter().position(|x| *x == d.outer))
            {
                records.push(t as u8);
                records.extend_from_slice(&final_error.to_le_bytes());
            }
        }
        errors.write(&records)?;
        // Written: the shard keeps no per-mission data (the merge reads them back).
        summary.final_errors.iter_mut().for_each(Vec::clear);
        w.flush()
            .map_err(|e| PaperError::Io(format!("{}: {e}", rows.display())))?;
        out.write(w.get_ref())?;
        w = csv_writer(Vec::new());
        start = end;
    }
    // A shard with no mission (more shards than missions) still writes its header.
    w.flush()
        .map_err(|e| PaperError::Io(format!("{}: {e}", rows.display())))?;
    out.write(w.get_ref())?;
    let checksum = out.commit()?;
    let errors_sum = errors.commit()?;
    let file = SummaryFile::new(
        shard,
        (format!("{stem}.csv"), checksum),
        (errors_name, errors_sum),
        &summary,
    );
    let text = toml::to_string(&file)
        .map_err(|e| PaperError::Io(format!("{}: {e}", summary_file.display())))?;
    let mut f = AtomicFile::create(&summary_file)?;
    f.write(text.as_bytes())?;
    f.commit()?;
    Ok(CampaignShard {
        shard,
        summary,
        skipped: false,
        rows,
        summary_file,
    })
}

/// Merges the shards in `dir` (every `shard-*.summary.toml` there; temporaries of killed
/// shards are not looked at): checks that they are shards 1..N of one campaign, each once
/// (missing and duplicate shards are named by index), and each rows file against its
/// checksum; writes `csv_out` (atomically) and returns the merged summary with N. The
/// file and the summary's markdown are byte for byte those of the campaign run in one
/// process.
///
/// # Errors
/// Missing, duplicate or foreign shards ([`PaperError::Dual`] with a shard error),
/// damaged files, files that cannot be read or written.
pub fn merge_campaign(dir: &Path, csv_out: &Path) -> Result<(CampaignSummary, usize), PaperError> {
    let entries =
        std::fs::read_dir(dir).map_err(|e| PaperError::Io(format!("{}: {e}", dir.display())))?;
    let mut paths: Vec<PathBuf> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .map(|n| n.to_string_lossy())
                .is_some_and(|n| n.starts_with("shard-") && n.ends_with(".summary.toml"))
        })
        .collect();
    paths.sort();
    let mut shards = Vec::with_capacity(paths.len());
    for p in &paths {
        shards.push(read_shard_summary(p)?);
    }
    let found: Vec<(Shard, u64)> = shards.iter().map(|s| (s.shard, s.fingerprint)).collect();
    let names: Vec<String> = paths.iter().map(|p| p.display().to_string()).collect();
    let n = check_complete_in(
        &found,
        &names,
        &format!("{} (files shard-*.summary.toml)", dir.display()),
    )
    .map_err(dual_loop::Error::from)?;
    shards.sort_by_key(|s| s.shard);
    let header = {
        let mut w = csv_writer(Vec::new());
        w.write_record(CSV_HEADER)
            .map_err(|e| PaperError::Io(format!("campaign.csv: {e}")))?;
        w.into_inner()
            .map_err(|e| PaperError::Io(format!("campaign.csv: {e}")))?
    };
    let mut out = AtomicFile::create(csv_out)?;
    out.write(&header)?;
    let mut merged: Option<CampaignSummary> = None;
    for mut s in shards {
        let bytes = read_checked(dir, s.shard, &s.rows)?;
        s.summary.final_errors = read_errors(dir, &s)?;
        let body = bytes.strip_prefix(header.as_slice()).ok_or_else(|| {
            PaperError::Io(format!(
                "{}: does not start with campaign.csv's header",
                dir.join(&s.rows.name).display()
            ))
        })?;
        out.write(body)?;
        match &mut merged {
            None => merged = Some(s.summary),
            Some(m) => m.merge(s.summary),
        }
    }
    out.commit()?;
    let summary = merged.ok_or_else(|| PaperError::Io(format!("{}: no shard", dir.display())))?;
    Ok((summary, n))
}

/// Draws and runs mission `index` of a campaign (replayable alone). A panic inside is
/// caught and returned as [`MissionOutcome::Panicked`].
pub fn run_mission(
    settings: &CampaignSettings,
    index: usize,
    dnn: &Mlp,
) -> (MissionDraw, MissionOutcome) {
    let mut rng = SplitMix64::new(settings.seed.wrapping_add(index as u64));
    let draw = draw_mission(settings, index, &mut rng);
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        fly(settings, &draw, &mut rng, dnn)
    }))
    .unwrap_or_else(|p| MissionOutcome::Panicked {
        message: panic_message(p.as_ref()),
    });
    (draw, outcome)
}

/// The message of a caught panic (`String` or `&str` payloads; others named as such).
pub(crate) fn panic_message(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<String>()
        .cloned()
        .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
        .unwrap_or_else(|| "non-string panic".into())
}

fn draw_mission(settings: &CampaignSettings, index: usize, rng: &mut SplitMix64) -> MissionDraw {
    let implausible = (rng.uniform() < settings.implausible_fraction)
        .then(|| IMPLAUSIBLE[(rng.uniform() * IMPLAUSIBLE.len() as f64) as usize % 10]);
    MissionDraw {
        index,
        implausible,
        outer: if rng.uniform() < 0.5 { "LMPC" } else { "DNN" },
        disabled_thruster: (rng.uniform() < 0.15).then(|| (rng.uniform() * 6.0) as usize % 6),
        model_mismatch: rng.uniform() < 0.3,
        current_speed: if rng.uniform() < 0.4 {
            0.0
        } else {
            rng.uniform_in(0.0, 0.2)
        },
        noise_sigma: rng.uniform_in(0.0, 40.0),
        failure_rate: if rng.uniform() < 0.5 {
            0.0
        } else {
            rng.uniform_in(0.0, 0.2)
        },
        start_offset: rng.uniform_in(0.0, 1.0),
    }
}

/// The kind of an error, for counting: its first two clauses, every number (signs,
/// decimals and exponents included) replaced by `#`, at most 80 characters.
fn kind_of(message: &str) -> String {
    let head = message.split(": ").take(2).collect::<Vec<_>>().join(": ");
    let chars: Vec<char> = head.chars().collect();
    let mut out = String::new();
    let mut i = 0;
    while i < chars.len() {
        let starts_number = chars[i].is_ascii_digit()
            || ((chars[i] == '-' || chars[i] == '+')
                && chars.get(i + 1).is_some_and(|c| c.is_ascii_digit()));
        if starts_number {
            i += 1;
            while i < chars.len()
                && (chars[i].is_ascii_digit()
                    || chars[i] == '.'
                    || ((chars[i] == 'e' || chars[i] == 'E')
                        && chars
                            .get(i + 1)
                            .is_some_and(|c| c.is_ascii_digit() || *c == '-' || *c == '+'))
                    || ((chars[i] == '-' || chars[i] == '+') && matches!(chars[i - 1], 'e' | 'E')))
            {
                i += 1;
            }
            out.push('#');
        } else {
            out.push(chars[i]);
            i += 1;
        }
    }
    out.chars()
        .take(80)
        .collect::<String>()
        .trim_end()
        .to_string()
}

fn failure_kinds(failures: &[(usize, String)]) -> BTreeMap<String, usize> {
    let mut m = BTreeMap::new();
    for (_, msg) in failures {
        *m.entry(kind_of(msg)).or_insert(0) += 1;
    }
    m
}

fn scaled(p: &Rov5DofParams, rng: &mut SplitMix64, lo: f64, hi: f64) -> Rov5DofParams {
    let mut f = || rng.uniform_in(lo, hi);
    let mut q = p.clone();
    q.mass *= f();
    q.iy *= f();
    q.iz *= f();
    q.xu_dot *= f();
    q.yv_dot *= f();
    q.zw_dot *= f();
    q.mq_dot *= f();
    q.nr_dot *= f();
    for i in 0..5 {
        q.linear_damping[i] *= f();
        q.quadratic_damping[i] *= f();
    }
    q.weight = q.mass * 9.81;
    q.buoyancy = q.weight * f().clamp(0.99, 1.01);
    q
}

fn fly(
    settings: &CampaignSettings,
    d: &MissionDraw,
    rng: &mut SplitMix64,
    dnn: &Mlp,
) -> MissionOutcome {
    let rejected = |stage, e: &dyn std::fmt::Display| MissionOutcome::Rejected {
        stage,
        reason: kind_of(&e.to_string()),
        message: e.to_string(),
    };
    // The controllers' vehicle: Table 1 scaled by 0.7-1.4 per parameter, the centre of
    // mass shifted by up to 5 cm.
    let mut params = scaled(&Rov5DofParams::paper(), rng, 0.7, 1.4);
    params.x_g = rng.uniform_in(-0.05, 0.05);
    params.z_g = rng.uniform_in(-0.05, 0.05);
    match d.implausible {
        Some("mass 1e308 kg") => params.mass = 1e308,
        Some("mass 5e-324 kg") => params.mass = 5e-324,
        Some("NaN damping") => params.linear_damping[2] = f64::NAN,
        Some("ill-conditioned inertia (I_y 1e-6, no added inertia)") => {
            params.iy = 1e-6;
            params.mq_dot = 0.0;
            params.x_g = 0.0;
            params.z_g = 0.0;
        }
        _ => {}
    }
    let vehicle = match Rov5Dof::new(params.clone()) {
        Ok(v) => v,
        Err(e) => return rejected("vehicle", &e),
    };
    // The plant: the same vehicle, or one whose parameters differ by up to 10 %.
    let plant = if d.model_mismatch {
        let mut p = scaled(&params, rng, 0.9, 1.1);
        p.x_g = params.x_g;
        p.z_g = params.z_g;
        match Rov5Dof::new(p) {
            Ok(v) => v,
            Err(e) => return rejected("vehicle", &e),
        }
    } else {
        vehicle.clone()
    };
    // Thrusters: the paper's layout, limits scaled by 0.7-1.3, perhaps one disabled.
    let paper = ThrusterLayout::<5, 6>::paper();
    let scale = SVector::<f64, 6>::from_fn(|_, _| rng.uniform_in(0.7, 1.3));
    let mut lower = paper.lower().component_mul(&scale);
    let mut upper = paper.upper().component_mul(&scale);
    match d.implausible {
        Some("thruster limit 1e308 N") => upper[0] = 1e308,
        Some("thruster range 2e-9 N") => {
            lower[5] = -1e-9;
            upper[5] = 1e-9;
        }
        _ => {}
    }
    let layout = match ThrusterLayout::from_matrix(*paper.matrix(), lower, upper, *paper.dofs()) {
        Ok(l) => l,
        Err(e) => return rejected("layout", &e),
    };
    // A thruster dead from the start, the allocator told: the controllers keep the design
    // of the whole layout (its polytope and terminal set), the allocation re-distributes
    // over the others. Losing a vertical thruster leaves heave and pitch on one thruster:
    // the re-allocation is refused (rank deficient), a typed rejection.
    let allocation = match d.disabled_thruster {
        Some(i) => match layout.with_disabled(i) {
            Ok(l) => l,
            Err(e) => return rejected("layout", &e),
        },
        None => layout.clone(),
    };
    let mut s = DualLoopSettings::<5>::paper();
    s.sigma = rng.uniform_in(0.002, 0.05);
    match d.implausible {
        Some("sigma 1e308 m/s") => s.sigma = 1e308,
        Some("increment limit 1e-300") => s.increment_limit[0] = 1e-300,
        Some("velocity limit 1e308") => s.velocity_limit[1] = 1e308,
        Some("inner horizon 1e12") => s.inner_horizon = 1_000_000_000_000,
        _ => {}
    }
    let design = match DualLoopDesign::new(vehicle, layout, s) {
        Ok(d) => d,
        Err(e) => return rejected("design", &e),
    };
    // The mission: the paper's helix (eq. 40) from a start up to 1 m off, in a current
    // with depth shear and a tidal swing, or in still water.
    let helix = Helix::eq40();
    let p0 = helix.position(0.0);
    let dir = rng.uniform_in(0.0, std::f64::consts::TAU);
    let start = Vector5::new(
        p0[0] + d.start_offset * dir.cos(),
        p0[1] + d.start_offset * dir.sin(),
        p0[2] + rng.uniform_in(-0.5, 0.5),
        rng.uniform_in(-0.05, 0.05),
        rng.uniform_in(-0.3, 0.3),
    );
    let current = if d.current_speed > 0.0 {
        let heading = rng.uniform_in(0.0, std::f64::consts::TAU);
        OceanCurrent::EarthFixed(EarthCurrent {
            velocity: Vector3::new(
                d.current_speed * heading.cos(),
                d.current_speed * heading.sin(),
                0.0,
            ),
            shear: Vector3::new(rng.uniform_in(-0.01, 0.01), 0.0, 0.0),
            // A tidal swing along the mean direction, up to half the mean speed.
            amplitude: {
                let a = rng.uniform_in(0.0, 0.5 * d.current_speed);
                Vector3::new(a * heading.cos(), a * heading.sin(), 0.0)
            },
            omega: Vector3::repeat(rng.uniform_in(0.01, 0.1)),
            phase: Vector3::repeat(rng.uniform_in(0.0, std::f64::consts::TAU)),
        })
    } else {
        OceanCurrent::None
    };
    let mission = match PathMission::builder(&format!("campaign{}", d.index), plant, helix)
        .start(start)
        .current(current)
        .sample_time(design.settings().sample_time)
        .samples(settings.samples)
        .build()
    {
        Ok(m) => m,
        Err(e) => return rejected("design", &e),
    };
    let outer = if d.outer == "DNN" {
        Outer::dnn(dnn.clone())
    } else {
        Outer::Lmpc
    };
    let controller = match design.enmpc_loop(outer) {
        Ok(c) => c,
        Err(e) => return rejected("design", &e),
    };
    // Drawn in this order (failures, then noise) since the campaign's first runs.
    let failure_seed = rng.next_u64();
    let sigma = d.noise_sigma;
    let noise = match GaussianDisturbance::new(
        SVector::from([sigma, sigma, sigma, 0.0, sigma]),
        rng.next_u64(),
    ) {
        Ok(n) => n,
        Err(e) => return rejected("design", &e),
    };
    let actuator = ThrusterActuator::new(PseudoInverse::new(allocation, Saturation::Clip));
    let mut policy = InjectFailures::new(controller, d.failure_rate, failure_seed);
    if settings.offset_free {
        // The same draws: the estimator takes nothing from the mission's random stream.
        // It runs every sample; the injected failures fail the solver's call inside it.
        let mut policy = match design.offset_free::<_, 17>(policy, &EstimatorSettings::default()) {
            Ok(p) => p,
            Err(e) => return rejected("design", &e),
        };
        fly_policy(settings, &design, &mission, &mut policy, actuator, noise)
    } else {
        fly_policy(settings, &design, &mission, &mut policy, actuator, noise)
    }
}

/// Runs one drawn mission with `policy` (the paper's loop or its offset-free version,
/// behind the failure injection) and evaluates it.
fn fly_policy<P>(
    settings: &CampaignSettings,
    design: &DualLoopDesign<Rov5Dof, 5, 10, 6>,
    mission: &PathMission<Rov5Dof, Helix, 5>,
    policy: &mut P,
    mut actuator: ThrusterActuator<PseudoInverse<5, 6>, 5, 6>,
    mut noise: GaussianDisturbance<5>,
) -> MissionOutcome
where
    P: Policy<
            Obs = SVector<f64, 10>,
            Ref = dual_loop::TrackingReference<5, 10>,
            Out = SVector<f64, 5>,
        > + SolvedLast,
    P::Error: std::fmt::Display,
{
    let result = MissionSimulation::new(mission, design.vehicle(), policy, design.reference())
        .samples(settings.samples)
        .actuator(&mut actuator)
        .disturbance(&mut noise)
        .probe(|p| p.solved_last())
        .run_keeping_trace();
    match result {
        Ok(trace) => {
            let failures = failure_kinds(&trace.failures);
            let solves = trace.solves();
            let samples_kept = trace.t.len();
            let r = MissionResult::evaluate(mission, trace);
            let e = &r.position_error;
            MissionOutcome::Completed {
                avg_error: e.iter().sum::<f64>() / e.len().max(1) as f64,
                max_error: e.iter().copied().fold(0.0, f64::max),
                final_error: r.final_error(),
                solves,
                failures,
                samples_kept,
            }
        }
        Err(stopped) => MissionOutcome::Stopped {
            kind: kind_of(&stopped.error.to_string()),
            message: stopped.error.to_string(),
            samples_kept: stopped.trace.t.len(),
            failures: failure_kinds(&stopped.trace.failures),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::kind_of;

    #[test]
    fn kinds_replace_every_number() {
        assert_eq!(
            kind_of("plant failed at sample 335 (t = 167.5 s): pitch theta = -1.57e0 is outside"),
            "plant failed at sample # (t = # s): pitch theta = # is outside"
        );
        assert_eq!(kind_of("limits [-1e308, 3600]"), "limits [#, #]");
    }
}
