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
use control_core::rng::SplitMix64;
use dual_loop::ThrusterActuator;
use dual_loop::faults::InjectFailures;
use dual_loop::vehicle::{SolvedLast, simulate_mission_keeping_trace};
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
}

impl Default for CampaignSettings {
    fn default() -> Self {
        Self {
            missions: 2000,
            samples: 60,
            seed: 2026,
            threads: 2,
            implausible_fraction: 0.12,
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
        let mut w = csv::WriterBuilder::new()
            .quote_style(csv::QuoteStyle::Necessary)
            .from_writer(Vec::new());
        let io = |e: csv::Error| PaperError::Io(format!("campaign.csv: {e}"));
        w.write_record([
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
        ])
        .map_err(io)?;
        for (d, o) in &self.missions {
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
            w.write_record([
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
            ])
            .map_err(io)?;
        }
        let bytes = w
            .into_inner()
            .map_err(|e| PaperError::Io(format!("campaign.csv: {e}")))?;
        String::from_utf8(bytes).map_err(|e| PaperError::Io(format!("campaign.csv: {e}")))
    }
    /// Missions rejected, by stage and reason.
    pub fn rejected_by_reason(&self) -> BTreeMap<String, usize> {
        let mut m = BTreeMap::new();
        for (_, o) in &self.missions {
            if let MissionOutcome::Rejected { stage, reason, .. } = o {
                *m.entry(format!("{stage}: {reason}")).or_insert(0) += 1;
            }
        }
        m
    }

    /// Missions stopped, by kind.
    pub fn stopped_by_kind(&self) -> BTreeMap<String, usize> {
        let mut m = BTreeMap::new();
        for (_, o) in &self.missions {
            if let MissionOutcome::Stopped { kind, .. } = o {
                *m.entry(kind.clone()).or_insert(0) += 1;
            }
        }
        m
    }

    /// Controller failures inside accepted runs (completed or stopped), by kind.
    pub fn failures_by_kind(&self) -> BTreeMap<String, usize> {
        let mut m = BTreeMap::new();
        for (_, o) in &self.missions {
            if let MissionOutcome::Completed { failures, .. }
            | MissionOutcome::Stopped { failures, .. } = o
            {
                for (k, n) in failures {
                    *m.entry(k.clone()).or_insert(0) += n;
                }
            }
        }
        m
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

    /// Final position errors of the completed missions with the given outer loop
    /// (`"LMPC"` or `"DNN"`), sorted ascending.
    pub fn final_errors(&self, outer: &str) -> Vec<f64> {
        let mut v: Vec<f64> = self
            .missions
            .iter()
            .filter(|(d, _)| d.outer == outer)
            .filter_map(|(_, o)| match o {
                MissionOutcome::Completed { final_error, .. } => Some(*final_error),
                _ => None,
            })
            .collect();
        v.sort_by(f64::total_cmp);
        v
    }

    /// The completed mission with the largest final position error, with that error and
    /// its maximum over the run.
    pub fn worst_completed(&self) -> Option<(&MissionDraw, f64, f64)> {
        self.missions
            .iter()
            .filter_map(|(d, o)| match o {
                MissionOutcome::Completed {
                    final_error,
                    max_error,
                    ..
                } => Some((d, *final_error, *max_error)),
                _ => None,
            })
            .max_by(|a, b| a.1.total_cmp(&b.1))
    }

    /// The figures as a markdown section.
    pub fn markdown(&self) -> String {
        let s = &self.settings;
        let mut md = String::new();
        let _ = writeln!(
            md,
            "Campaign: {} missions of {} samples (seed {}), {:.0} % drawn with one implausible input.\n",
            self.missions.len(),
            s.samples,
            s.seed,
            100.0 * s.implausible_fraction
        );
        let _ = writeln!(md, "| outcome | missions |\n|---|---|");
        let _ = writeln!(md, "| completed | {} |", self.completed());
        let _ = writeln!(md, "| rejected with a typed error | {} |", self.rejected());
        let _ = writeln!(md, "| stopped (partial trace kept) | {} |", self.stopped());
        let _ = writeln!(md, "| panicked | {} |", self.panics());
        let _ = writeln!(
            md,
            "| implausible input accepted | {} |\n",
            self.implausible_accepted().len()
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
        table(&mut md, "rejected: reason", &self.rejected_by_reason());
        table(&mut md, "stopped: kind", &self.stopped_by_kind());
        table(
            &mut md,
            "controller failures inside runs (command held)",
            &self.failures_by_kind(),
        );
        let kept: usize = self
            .missions
            .iter()
            .map(|(_, o)| match o {
                MissionOutcome::Stopped { samples_kept, .. }
                | MissionOutcome::Completed { samples_kept, .. } => *samples_kept,
                _ => 0,
            })
            .sum();
        let _ = writeln!(md, "Samples recorded in the kept traces: {kept}.\n");
        let _ = writeln!(
            md,
            "| outer loop | completed | median final error (m) | 95th percentile (m) | worst (m) | lost (final error > {LOST} m) |\n|---|---|---|---|---|---|"
        );
        for outer in ["LMPC", "DNN"] {
            let v = self.final_errors(outer);
            if let (Some(w), false) = (v.last(), v.is_empty()) {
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
        let lost = |f: &dyn Fn(&MissionDraw) -> bool| {
            let all: Vec<f64> = self
                .missions
                .iter()
                .filter(|(d, _)| f(d))
                .filter_map(|(_, o)| match o {
                    MissionOutcome::Completed { final_error, .. } => Some(*final_error),
                    _ => None,
                })
                .collect();
            let n = all.iter().filter(|e| **e > LOST).count();
            format!("{n} of {}", all.len())
        };
        let _ = writeln!(
            md,
            "Lost (final error > {LOST} m) among completed missions: plant = model, still water {}; plant = model, current {}; plant differs from the model {}.\n",
            lost(&|d| !d.model_mismatch && d.current_speed == 0.0),
            lost(&|d| !d.model_mismatch && d.current_speed > 0.0),
            lost(&|d| d.model_mismatch),
        );
        if let Some((d, fin, max)) = self.worst_completed() {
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
    let mut policy = InjectFailures::new(controller, d.failure_rate, rng.next_u64());
    let sigma = d.noise_sigma;
    let mut noise = match GaussianDisturbance::new(
        SVector::from([sigma, sigma, sigma, 0.0, sigma]),
        rng.next_u64(),
    ) {
        Ok(n) => n,
        Err(e) => return rejected("design", &e),
    };
    let result = simulate_mission_keeping_trace(
        &mission,
        design.vehicle(),
        settings.samples,
        &mut policy,
        &mut ThrusterActuator::new(PseudoInverse::new(allocation, Saturation::Clip)),
        &mut noise,
        design.reference(),
        |x, _k, obs| *obs = *x,
        |p| p.inner().solved_last(),
    );
    match result {
        Ok(trace) => {
            let failures = failure_kinds(&trace.failures);
            let solves = trace.solves();
            let samples_kept = trace.t.len();
            let r = MissionResult::evaluate(&mission, trace);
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
