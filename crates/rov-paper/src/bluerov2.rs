//! The second vehicle: the BlueROV2 Heavy (6-DOF, eight thrusters) through the same dual
//! loop as the paper's ROV ([`dual_loop::DualLoopDesign`]), tracking a helix scaled to it (radius 2 m
//! at 0.1 m/s) in an ocean current. Only the vehicle file and this scenario are new; the
//! controllers, the trigger, the DNN pipeline and the simulator are the paper's.

use crate::{Helix, HelixMission, PaperError};
use control_core::rng::SplitMix64;
use dual_loop::config::VehicleFile;
use dual_loop::metrics::ErrorStats;
use dual_loop::training::{DaggerProgress, DaggerSettings, train_outer_dnn_observed};
use dual_loop::{DualLoopDesign, MissionResult, Outer, Trace};
use mpc_core::QpBackend;
use nalgebra::SVector;
use nn_infer::Mlp;
use nn_infer::train::TrainSettings;
use rov_model::{OceanCurrent, Rov6Dof};
use std::fmt::Write as _;
use std::path::Path;

/// The shipped vehicle file (`examples/vehicles/bluerov2_heavy.toml`).
pub const VEHICLE_FILE: &str = include_str!("../../../examples/vehicles/bluerov2_heavy.toml");

/// The committed outer network for the BlueROV2 Heavy (24 -> 30 x 4 -> 6), trained by
/// `cargo run --release --example bluerov2_heavy -- --retrain --write-weights`.
pub const COMMITTED_WEIGHTS: &str = include_str!("../data/bluerov2_heavy_m30.json");

/// The design of the BlueROV2 Heavy's dual loop.
pub type HeavyDesign = DualLoopDesign<Rov6Dof, 6, 12, 8>;

/// The mission type of the BlueROV2 Heavy.
pub type HeavyMission = HelixMission<Rov6Dof, 6>;

/// The dual-loop design from a parsed vehicle file.
///
/// # Errors
/// [`PaperError::Config`] naming the field for a file that does not describe a 6-DOF
/// vehicle with eight thrusters and valid settings; synthesis errors.
pub fn design_from(file: &VehicleFile, backend: QpBackend) -> Result<HeavyDesign, PaperError> {
    // Through the file's design, so that every failure names its field in the file.
    let design = file.six_dof_design::<8>().map_err(|e| match e {
        dual_loop::Error::Config(c) => PaperError::Config(c),
        other => other.into(),
    })?;
    let mut settings = design.settings().clone();
    settings.backend = backend;
    Ok(design.with_settings(settings)?)
}

/// The design from the shipped file.
///
/// # Errors
/// As [`design_from`].
pub fn design() -> Result<HeavyDesign, PaperError> {
    design_from(&VehicleFile::from_toml(VEHICLE_FILE)?, QpBackend::Auto)
}

/// The helix scaled to the vehicle: radius 2 m, 0.05 rad/s (0.1 m/s along the circle),
/// descending 0.02 m/s.
pub fn helix() -> Helix {
    Helix {
        ax: 2.0,
        wx: 0.05,
        ay: 2.0,
        wy: 0.05,
        vz: 0.02,
    }
}

/// The body-frame current, eq. 42's form at half the paper's amplitude:
/// nu_c = [0.05 sin 0.03t, 0.05 sin 0.04t, 0.025 sin 0.02t, 0, 0, 0] m/s (up to half the
/// vehicle's path speed).
pub fn current() -> OceanCurrent<6> {
    OceanCurrent::Sinusoidal {
        amplitude: SVector::<f64, 6>::new(0.05, 0.05, 0.025, 0.0, 0.0, 0.0),
        omega: SVector::<f64, 6>::new(0.03, 0.04, 0.02, 0.0, 0.0, 0.0),
        phase: SVector::zeros(),
    }
}

/// The evaluation mission: the helix from 0.5 m off its start, at rest, level, facing
/// along the path, `samples` samples of 0.5 s, with or without the current.
pub fn mission(
    vehicle: &Rov6Dof,
    with_current: bool,
    samples: usize,
) -> Result<HeavyMission, PaperError> {
    let h = helix();
    let p0 = h.position(0.0);
    let start = SVector::<f64, 6>::new(p0[0] - 0.5, p0[1] + 0.5, p0[2], 0.0, 0.0, 0.0);
    let name = if with_current {
        "helix_current"
    } else {
        "helix"
    };
    let current = if with_current {
        current()
    } else {
        OceanCurrent::None
    };
    Ok(HelixMission::builder(name, vehicle.clone(), h)
        .start(start)
        .current(current)
        .sample_time(0.5)
        .samples(samples)
        .build()?)
}

/// The DNN's training missions: the evaluation helix (still water and current) and
/// `count` random helices of the vehicle's scale with random start offsets, attitudes and
/// currents, seeded.
pub fn training_missions(
    vehicle: &Rov6Dof,
    count: usize,
    seed: u64,
) -> Result<Vec<HeavyMission>, PaperError> {
    let mut out = vec![mission(vehicle, false, 600)?, mission(vehicle, true, 600)?];
    let mut rng = SplitMix64::new(seed);
    for i in 0..count {
        let helix = Helix {
            ax: rng.uniform_in(1.0, 3.0),
            wx: rng.uniform_in(0.03, 0.08),
            ay: rng.uniform_in(1.0, 3.0),
            wy: rng.uniform_in(0.02, 0.08),
            vz: rng.uniform_in(0.0, 0.04),
        };
        let p0 = helix.position(0.0);
        let start = SVector::<f64, 6>::new(
            p0[0] + rng.uniform_in(-1.0, 1.0),
            p0[1] + rng.uniform_in(-1.0, 1.0),
            p0[2] + rng.uniform_in(-0.5, 0.5),
            // Roll, pitch and yaw offsets: the teacher demonstrates attitude corrections.
            rng.uniform_in(-0.2, 0.2),
            rng.uniform_in(-0.2, 0.2),
            rng.uniform_in(-0.8, 0.8),
        );
        let amp = rng.uniform_in(0.0, 0.06);
        let current = OceanCurrent::Sinusoidal {
            amplitude: SVector::<f64, 6>::new(amp, amp, 0.5 * amp, 0.0, 0.0, 0.0),
            omega: SVector::<f64, 6>::new(0.03, 0.04, 0.02, 0.0, 0.0, 0.0),
            phase: SVector::<f64, 6>::new(
                rng.uniform_in(0.0, std::f64::consts::TAU),
                rng.uniform_in(0.0, std::f64::consts::TAU),
                rng.uniform_in(0.0, std::f64::consts::TAU),
                0.0,
                0.0,
                0.0,
            ),
        };
        out.push(
            HelixMission::builder(&format!("random{i}"), vehicle.clone(), helix)
                .start(start)
                .current(current)
                .sample_time(0.5)
                .samples(400)
                .build()?,
        );
    }
    Ok(out)
}

/// The training settings (the paper's: Adam, lr 1e-3, MSE, batch 64, 20 % validation).
pub fn train_settings() -> TrainSettings {
    DaggerSettings::default().train
}

/// The DAgger settings of [`train`]: the paper's network and optimiser
/// ([`DaggerSettings::default`]) with `dagger_rounds` rounds on `threads` threads (also
/// those of the example's sharded retraining).
pub fn dagger_settings(dagger_rounds: usize, threads: usize) -> DaggerSettings {
    DaggerSettings {
        rounds: dagger_rounds,
        threads,
        ..DaggerSettings::default()
    }
}

/// The same pipeline as the paper's network: imitation of the LMPC teacher on the
/// training missions, then `dagger_rounds` rounds in which the student drives and the
/// teacher labels, then the final fit (m = 30 neurons per hidden layer); `observer` sees
/// every data round and epoch.
///
/// # Errors
/// Data generation or training errors.
pub fn train(
    design: &HeavyDesign,
    missions: &[HeavyMission],
    dagger_rounds: usize,
    threads: usize,
    observer: &mut dyn FnMut(DaggerProgress),
) -> Result<Mlp, PaperError> {
    let settings = dagger_settings(dagger_rounds, threads);
    Ok(train_outer_dnn_observed(design, missions, &settings, observer)?.0)
}

/// The committed network.
///
/// # Errors
/// A malformed file (checked by a test).
pub fn committed_network() -> Result<Mlp, PaperError> {
    Ok(Mlp::from_json(COMMITTED_WEIGHTS)?)
}

/// The two dual loops the example compares.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HeavyMethod {
    /// LMPC outer loop + velocity-triggered NMPC inner loop.
    LmpcEnmpc,
    /// DNN outer loop + velocity-triggered NMPC inner loop.
    DnnEnmpc,
}

impl HeavyMethod {
    /// Name as printed.
    pub fn name(self) -> &'static str {
        match self {
            Self::LmpcEnmpc => "LMPC+ENMPC",
            Self::DnnEnmpc => "DNN+ENMPC",
        }
    }
}

/// One run of the BlueROV2 Heavy.
#[derive(Debug, Clone)]
pub struct HeavyRun {
    /// Method.
    pub method: HeavyMethod,
    /// Mission name.
    pub mission: String,
    /// Every recorded signal.
    pub trace: Trace<12, 6>,
    /// Desired positions per sample.
    pub desired: Vec<[f64; 3]>,
    /// 3D position error per sample, m.
    pub position_error: Vec<f64>,
    /// Error statistics from `window_start` to the end.
    pub window: Option<ErrorStats>,
    /// Start of the steady-state window, s.
    pub window_start: f64,
    /// Inner-loop NMPC solves.
    pub solves: usize,
    /// Position error at the last sample, m.
    pub final_error: f64,
    /// Largest |roll| and |pitch| over the run, rad.
    pub max_roll_pitch: (f64, f64),
}

/// Runs `method` on `mission` (a DNN method needs `dnn`).
///
/// # Errors
/// Setup errors, a run that had to stop.
pub fn run(
    design: &HeavyDesign,
    method: HeavyMethod,
    mission: &HeavyMission,
    dnn: Option<&Mlp>,
) -> Result<HeavyRun, PaperError> {
    let outer = match method {
        HeavyMethod::LmpcEnmpc => Outer::Lmpc,
        HeavyMethod::DnnEnmpc => Outer::dnn(
            dnn.ok_or_else(|| PaperError::Setup("DNN+ENMPC needs a network".into()))?
                .clone(),
        ),
    };
    let mut policy = design.enmpc_loop(outer)?;
    Ok(evaluate(method, design.run(mission, &mut policy)?, 100.0))
}

fn evaluate(method: HeavyMethod, r: MissionResult<12, 6>, window_start: f64) -> HeavyRun {
    let n = r.trace.t.len();
    let max_roll_pitch = r.trace.x.iter().fold((0.0f64, 0.0f64), |(a, b), x| {
        (a.max(x[3].abs()), b.max(x[4].abs()))
    });
    HeavyRun {
        method,
        mission: r.name.clone(),
        window: r.stats_from(window_start),
        window_start,
        solves: r.solves,
        final_error: r.position_error[n.saturating_sub(1)],
        max_roll_pitch,
        desired: r.desired[..n].to_vec(),
        position_error: r.position_error[..n].to_vec(),
        trace: r.trace,
    }
}

/// The run as CSV: time, pose, velocity, desired position, error, realised wrench, the
/// eight thruster forces and whether the inner NMPC solved.
pub fn series_csv(r: &HeavyRun) -> String {
    crate::report::trace_csv(
        "t,x,y,z,phi,theta,psi,u,v,w,p,q,r,x_d,y_d,z_d,error_m,tau_x,tau_y,tau_z,tau_k,tau_m,tau_n,f1,f2,f3,f4,f5,f6,f7,f8,solved",
        &r.trace,
        &r.desired,
        &r.position_error,
    )
}

/// Writes each run's CSV, the figures (3-D path, position error, thruster forces, attitude)
/// and a summary table into `out`.
///
/// # Errors
/// File or drawing errors.
pub fn write_outputs(out: &Path, runs: &[HeavyRun]) -> Result<String, PaperError> {
    use crate::plots::{Line, Line3, line_chart, method_color, trajectory_3d};
    let mut summary = String::from(
        "| method | mission | avg error (t >= 100 s), m | max, m | RMSE, m | final, m | NMPC solves / samples | failed solves | max roll, deg | max pitch, deg |\n|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in runs {
        let tag = format!(
            "{}_{}",
            r.method.name().to_lowercase().replace('+', "_"),
            r.mission
        );
        crate::report::write(out, &format!("{tag}.csv"), &series_csv(r))?;
        let w = r.window;
        let _ = writeln!(
            summary,
            "| {} | {} | {:.4} | {:.4} | {:.4} | {:.4} | {} / {} | {} | {:.2} | {:.2} |",
            r.method.name(),
            r.mission,
            w.map_or(f64::NAN, |s| s.avg),
            w.map_or(f64::NAN, |s| s.max),
            w.map_or(f64::NAN, |s| s.rmse),
            r.final_error,
            r.solves,
            r.trace.t.len(),
            r.trace.failures.len(),
            r.max_roll_pitch.0.to_degrees(),
            r.max_roll_pitch.1.to_degrees(),
        );
    }
    for mission in ["helix", "helix_current"] {
        let sel: Vec<&HeavyRun> = runs.iter().filter(|r| r.mission == mission).collect();
        let Some(first) = sel.first() else { continue };
        let mut lines3: Vec<Line3> = vec![(
            "desired".into(),
            first.desired.iter().map(|p| (p[0], p[1], p[2])).collect(),
            method_color("desired"),
        )];
        let mut errors = Vec::new();
        let mut attitude = Vec::new();
        for r in &sel {
            let name = r.method.name();
            lines3.push((
                name.into(),
                r.trace.x.iter().map(|x| (x[0], x[1], x[2])).collect(),
                method_color(name),
            ));
            errors.push(Line {
                name: name.into(),
                points: r
                    .trace
                    .t
                    .iter()
                    .copied()
                    .zip(r.position_error.iter().copied())
                    .collect(),
                color: method_color(name),
            });
            for (idx, label) in [(3usize, "roll"), (4, "pitch")] {
                attitude.push(Line {
                    name: format!("{name} {label}"),
                    points: r
                        .trace
                        .t
                        .iter()
                        .zip(&r.trace.x)
                        .map(|(t, x)| (*t, x[idx].to_degrees()))
                        .collect(),
                    color: if idx == 3 {
                        method_color(name)
                    } else {
                        method_color("other")
                    },
                });
            }
            let forces: Vec<Line> = (0..8)
                .map(|j| Line {
                    name: format!("f{}", j + 1),
                    points: r
                        .trace
                        .t
                        .iter()
                        .zip(&r.trace.actuators)
                        .map(|(t, f)| (*t, f[j]))
                        .collect(),
                    color: THRUSTER_COLORS[j],
                })
                .collect();
            let tag = name.to_lowercase().replace('+', "_");
            line_chart(
                &out.join(format!("{tag}_{mission}_thrusters.svg")),
                &format!("BlueROV2 Heavy {name}, {mission}: thruster forces"),
                "t (s)",
                "f (N)",
                &forces,
                &[
                    (51.4849125, "forward limit 51.5 N"),
                    (-40.207265, "reverse limit -40.2 N"),
                ],
                false,
            )?;
        }
        trajectory_3d(
            &out.join(format!("{mission}_path.svg")),
            &format!("BlueROV2 Heavy, {mission}: 3-D path"),
            &lines3,
        )?;
        line_chart(
            &out.join(format!("{mission}_error.svg")),
            &format!("BlueROV2 Heavy, {mission}: position error"),
            "t (s)",
            "error (m)",
            &errors,
            &[],
            false,
        )?;
        line_chart(
            &out.join(format!("{mission}_attitude.svg")),
            &format!("BlueROV2 Heavy, {mission}: roll and pitch"),
            "t (s)",
            "angle (deg)",
            &attitude,
            &[],
            false,
        )?;
    }
    crate::report::write(out, "summary.md", &summary)?;
    Ok(summary)
}

/// One colour per thruster in the force figures.
const THRUSTER_COLORS: [plotters::style::RGBColor; 8] = [
    plotters::style::RGBColor(31, 119, 180),
    plotters::style::RGBColor(255, 127, 14),
    plotters::style::RGBColor(44, 160, 44),
    plotters::style::RGBColor(214, 39, 40),
    plotters::style::RGBColor(148, 103, 189),
    plotters::style::RGBColor(140, 86, 75),
    plotters::style::RGBColor(227, 119, 194),
    plotters::style::RGBColor(127, 127, 127),
];

/// The reference type of the BlueROV2 Heavy's controllers.
pub type HeavyReference = dual_loop::TrackingReference<6, 12>;
