//! The offset-free dual loop beside the paper's loop: an extended Kalman filter with an
//! earth-fixed current and an unmodelled body force as states in front of the designed
//! loop, whose inner NMPC predicts with the estimates (`dual_loop::vehicle::OffsetFreeLoop`).
//!
//! Runs, each with the paper's loop and the offset-free loop:
//! - the paper's ROV in its current scenario (eq. 42, Sec. 4.2), LMPC+ENMPC and DNN+ENMPC;
//! - the paper's ROV on the eq. 40 helix in earth-fixed currents of 0.1 and 0.2 m/s, and
//!   with a plant 10 % off the model;
//! - the BlueROV2 Heavy from its shipped file, station keeping and its helix for 300 s in
//!   earth-fixed currents of 0.1, 0.2 and 0.3 m/s and with a plant 10 % off the model.
//!
//! Each also on sensors (a DVL, an AHRS, a depth cell and an acoustic fix once a second,
//! 1 s late, 5 % outliers: `dual_loop::vehicle::Sensed`), with the paper's trigger
//! threshold and with the trigger's floor at 3 standard deviations of the estimate
//! (`EstimatorSettings::trigger_std_gain`).
//!
//! Writes `target/paper/offset_free/summary.md` and prints it.
//!
//! Run: `cargo run --release --example offset_free [-- --out DIR]`

use clap::Parser;
use dual_loop::vehicle::{
    EstimatorSettings, Mission, Sensed, SensorFaults, SensorSimulator, SensorSuite,
};
use dual_loop::{
    DualLoopDesign, EarthCurrent, FossenModel, Helix, HoldPolicy, MissionResult, OceanCurrent,
    Outer, PathMission, Setpoint, StationKeeping,
};
use nalgebra::{SVector, Vector3, Vector5};
use rov_model::{Rov5Dof, Rov5DofParams, Rov6Dof, Rov6DofParams};
use std::fmt::Write as _;
use std::path::PathBuf;

#[derive(Parser)]
#[command(about = "The offset-free dual loop beside the paper's loop (currents, model mismatch)")]
struct Args {
    /// Output folder.
    #[arg(long, default_value = "target/paper")]
    out: PathBuf,
    /// Run length of the BlueROV2 missions, samples of 0.5 s.
    #[arg(long, default_value_t = 600)]
    samples: usize,
    /// The estimator's current random walk, m/s per sqrt(s) (default: the library's).
    #[arg(long)]
    current_walk: Option<f64>,
    /// The estimator's force random walk, share of capacity per sqrt(s).
    #[arg(long)]
    force_walk: Option<f64>,
    /// RK4 sub-steps of the BlueROV2's inner NMPC model (default: the file's).
    #[arg(long)]
    heavy_inner_substeps: Option<usize>,
    /// Between events hold `last` (the last force), `decision` (the NMPC's dtau* with
    /// tau_ff recomputed every sample, docs/reproduction.md's reading (c)) or `both` (two
    /// tables), in both loops.
    #[arg(long, default_value = "both", value_parser = ["last", "decision", "both"])]
    hold: String,
    /// Only the missions whose name contains this.
    #[arg(long)]
    only: Option<String>,
}

/// One row: the mission, the loop, the mean and final position error, the solves.
struct Row {
    mission: String,
    loop_name: &'static str,
    outcome: Result<(f64, f64, f64, usize, usize), String>,
}

fn summarise<const NX: usize, const N: usize>(
    r: &MissionResult<NX, N>,
    from: f64,
) -> (f64, f64, f64, usize, usize) {
    let stats = r.stats_from(from);
    (
        stats.map_or(f64::NAN, |s| s.avg),
        stats.map_or(f64::NAN, |s| s.max),
        r.final_error(),
        r.solves,
        r.samples(),
    )
}

/// What every run shares.
struct Ctx {
    dir: PathBuf,
    estimator: EstimatorSettings,
    only: Option<String>,
    /// Distinguishes the CSV files of the two hold policies.
    tag: &'static str,
}

/// A file name from a row's mission and loop.
fn slug(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '_'
            }
        })
        .collect::<String>()
        .split('_')
        .filter(|p| !p.is_empty())
        .collect::<Vec<_>>()
        .join("_")
}

/// Runs `mission` with the design's loop (outer `outer`) and its offset-free version;
/// writes each run's CSV (the trace of a run that failed) into `dir`.
#[allow(clippy::too_many_arguments)]
fn both<
    V,
    Mi,
    const N: usize,
    const NX: usize,
    const M: usize,
    const NZ: usize,
    const NV: usize,
    const NA: usize,
    const NP: usize,
>(
    design: &DualLoopDesign<V, N, NX, M>,
    mission: &Mi,
    outer: &Outer,
    name: &str,
    from: f64,
    ctx: &Ctx,
    rows: &mut Vec<Row>,
) -> Result<(), Box<dyn std::error::Error>>
where
    V: FossenModel<N> + Clone,
    Mi: Mission<N>,
    nalgebra::Const<N>: rov_model::StateSize<NX>,
{
    if ctx.only.as_deref().is_some_and(|o| !name.contains(o)) {
        return Ok(());
    }
    let dir = &ctx.dir;
    let keep =
        |label: &str, run: Result<MissionResult<NX, N>, Box<dual_loop::StoppedMission<NX, N>>>| {
            let file = dir.join(format!(
                "{}.csv",
                slug(&format!("{name} {label} {}", ctx.tag))
            ));
            match run {
                Ok(r) => {
                    if let Ok(csv) = r.to_csv() {
                        let _ = std::fs::write(file, csv);
                    }
                    Ok(summarise(&r, from))
                }
                Err(stopped) => {
                    let r = MissionResult::evaluate(mission, stopped.trace);
                    if let Ok(csv) = r.to_csv() {
                        let _ = std::fs::write(file, csv);
                    }
                    Err(stopped.error.to_string())
                }
            }
        };
    let plain = keep(
        "plain",
        design.run_keeping_trace(mission, &mut design.enmpc_loop(outer.clone())?),
    );
    rows.push(Row {
        mission: name.to_string(),
        loop_name: "paper's loop",
        outcome: plain,
    });
    let mut offset_free = design
        .offset_free::<_, NZ>(design.enmpc_loop(outer.clone())?, &ctx.estimator)?
        .with_record(mission.sample_count());
    let of = keep(
        "offset free",
        design.run_keeping_trace(mission, &mut offset_free),
    );
    // The estimate beside the truth's time axis: z = [eta; nu; current; force] and the
    // standard deviations.
    let mut csv = String::from("k");
    for i in 0..NZ {
        csv += &format!(",z{i}");
    }
    for i in 0..NZ {
        csv += &format!(",std{i}");
    }
    csv += ",fused\n";
    for (k, r) in offset_free.record().iter().enumerate() {
        csv += &k.to_string();
        for v in r.state.iter() {
            csv += &format!(",{v}");
        }
        for v in r.variance.iter() {
            csv += &format!(",{}", v.sqrt());
        }
        csv += &format!(",{}\n", u8::from(r.fused));
    }
    std::fs::write(
        dir.join(format!(
            "{}_estimate.csv",
            slug(&format!("{name} offset free {}", ctx.tag))
        )),
        csv,
    )?;
    rows.push(Row {
        mission: name.to_string(),
        loop_name: "offset-free",
        outcome: of,
    });
    // The same loop on sensors (DVL, AHRS, depth, a 0.3 m fix once a second, 1 s late, 5 %
    // outliers of 10 m; data-sheet noise, rov_model's sensor docs), seeded.
    let suite = SensorSuite::<N, NV, NA, NP>::defaults(design.vehicle())?;
    let latency = suite.fix_latency_samples(mission.sample_time());
    let sim = SensorSimulator::new(suite, SensorFaults::default(), mission.sample_time(), 7)?;
    let inner = design
        .offset_free::<_, NZ>(design.enmpc_loop(outer.clone())?, &ctx.estimator)?
        .with_sensors(latency);
    let mut sensed = Sensed::new(inner, sim);
    let on_sensors = keep("on sensors", design.run_keeping_trace(mission, &mut sensed));
    rows.push(Row {
        mission: name.to_string(),
        loop_name: "offset-free on sensors",
        outcome: on_sensors,
    });
    // The same, the trigger's threshold at least 3 standard deviations of the estimated
    // velocity (EstimatorSettings::trigger_std_gain): the DVL's noise no longer fires it.
    let floored = EstimatorSettings {
        trigger_std_gain: 3.0,
        ..ctx.estimator
    };
    let suite = SensorSuite::<N, NV, NA, NP>::defaults(design.vehicle())?;
    let sim = SensorSimulator::new(suite, SensorFaults::default(), mission.sample_time(), 7)?;
    let inner = design
        .offset_free::<_, NZ>(design.enmpc_loop(outer.clone())?, &floored)?
        .with_sensors(latency);
    let mut sensed = Sensed::new(inner, sim);
    let on_sensors = keep(
        "on sensors trigger floor",
        design.run_keeping_trace(mission, &mut sensed),
    );
    rows.push(Row {
        mission: name.to_string(),
        loop_name: "offset-free on sensors, trigger floor 3 std",
        outcome: on_sensors,
    });
    Ok(())
}

/// The plant 10 % off the model: inertia, added mass and damping 10 % larger, and 1 %
/// negatively buoyant (the model is neutral where the file is).
fn scaled5(p: &Rov5DofParams) -> Rov5DofParams {
    let mut q = p.clone();
    for v in [
        &mut q.mass,
        &mut q.iy,
        &mut q.iz,
        &mut q.xu_dot,
        &mut q.yv_dot,
        &mut q.zw_dot,
        &mut q.mq_dot,
        &mut q.nr_dot,
    ] {
        *v *= 1.1;
    }
    q.linear_damping = q.linear_damping.map(|v| v * 1.1);
    q.quadratic_damping = q.quadratic_damping.map(|v| v * 1.1);
    q.buoyancy = 0.99 * q.weight;
    q
}

/// As [`scaled5`] for the 6-DOF vehicle.
fn scaled6(p: &Rov6DofParams) -> Rov6DofParams {
    let mut q = p.clone();
    q.mass *= 1.1;
    q.inertia = q.inertia.map(|v| v * 1.1);
    q.added_mass = q.added_mass.map(|v| v * 1.1);
    q.linear_damping = q.linear_damping.map(|v| v * 1.1);
    q.quadratic_damping = q.quadratic_damping.map(|v| v * 1.1);
    q.buoyancy -= 0.01 * q.weight;
    q
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    let dir = args.out.join("offset_free");
    std::fs::create_dir_all(&dir)?;
    let mut estimator = EstimatorSettings::default();
    if let Some(w) = args.current_walk {
        estimator.current_walk = w;
    }
    if let Some(w) = args.force_walk {
        estimator.force_walk = w;
    }
    estimator.validate()?;
    let ctx = Ctx {
        dir: dir.clone(),
        estimator,
        only: args.only.clone(),
        tag: "",
    };
    let holds = match args.hold.as_str() {
        "last" => vec![(
            HoldPolicy::HoldLast,
            "the last force (the paper's literal reading)",
        )],
        "decision" => vec![(HoldPolicy::HoldDecision, "the decision dtau* (reading (c))")],
        _ => vec![
            (
                HoldPolicy::HoldLast,
                "the last force (the paper's literal reading)",
            ),
            (HoldPolicy::HoldDecision, "the decision dtau* (reading (c))"),
        ],
    };
    let mut md = String::from(
        "# The offset-free dual loop beside the paper's loop\n\n\
         Mean and maximum position error over t >= 100 s, final error, NMPC solves. Written by \
         `cargo run --release --example offset_free`; the estimator's settings are \
         `EstimatorSettings::default()` unless given on the command line.\n",
    );
    for (hold, title) in holds {
        let rows = run_all(&args, &ctx, hold)?;
        writeln!(md, "\n## Between events: {title}\n")?;
        md += "| mission | loop | mean error (m) | max error (m) | final error (m) | NMPC solves / samples |\n|---|---|---|---|---|---|\n";
        for r in &rows {
            match &r.outcome {
                Ok((avg, max, fin, solves, samples)) => writeln!(
                    md,
                    "| {} | {} | {avg:.4} | {max:.4} | {fin:.4} | {solves} / {samples} |",
                    r.mission, r.loop_name
                )?,
                Err(e) => writeln!(md, "| {} | {} | lost: {e} | | | |", r.mission, r.loop_name)?,
            }
        }
    }
    std::fs::write(dir.join("summary.md"), &md)?;
    print!("{md}");
    Ok(())
}

/// Every mission, both loops, with `hold` between events.
fn run_all(
    args: &Args,
    ctx: &Ctx,
    hold: HoldPolicy,
) -> Result<Vec<Row>, Box<dyn std::error::Error>> {
    let mut rows = Vec::new();
    let ctx = &Ctx {
        dir: ctx.dir.clone(),
        estimator: ctx.estimator,
        only: ctx.only.clone(),
        tag: if hold == HoldPolicy::HoldDecision {
            "dtau_hold"
        } else {
            "last_hold"
        },
    };
    // The paper's ROV.
    let mut design = rov_paper::controllers::paper_design()?;
    let mut s = design.settings().clone();
    s.events.hold = hold;
    design = design.with_settings(s)?;
    let dnn = rov_paper::dnn::committed_network()?;
    let scenario = rov_paper::Scenario::by_name("ocean_current")?;
    for (outer, label) in [
        (Outer::Lmpc, "LMPC+ENMPC"),
        (Outer::dnn(dnn.clone()), "DNN+ENMPC"),
    ] {
        both::<_, _, 5, 10, 6, 17, 3, 4, 2>(
            &design,
            &scenario,
            &outer,
            &format!("paper ROV, eq. 42 current, {label}"),
            100.0,
            ctx,
            &mut rows,
        )?;
    }
    let helix = |name: &str, vehicle: Rov5Dof, current: OceanCurrent<5>| {
        PathMission::builder(name, vehicle, Helix::eq40())
            .start(Vector5::new(0.0, 6.0, 0.0, 0.0, 0.0))
            .sample_time(0.5)
            .samples(800)
            .current(current)
            .build()
    };
    for speed in [0.1, 0.2] {
        let c = OceanCurrent::EarthFixed(EarthCurrent::uniform(Vector3::new(0.0, speed, 0.0)));
        let m = helix("eq40", Rov5Dof::paper(), c)?;
        both::<_, _, 5, 10, 6, 17, 3, 4, 2>(
            &design,
            &m,
            &Outer::Lmpc,
            &format!("paper ROV, eq. 40 helix, {speed} m/s east current"),
            100.0,
            ctx,
            &mut rows,
        )?;
    }
    let off = Rov5Dof::new(scaled5(&Rov5DofParams::paper()))?;
    let c = OceanCurrent::EarthFixed(EarthCurrent::uniform(Vector3::new(0.1, 0.0, 0.0)));
    let m = helix("eq40 mismatch", off, c)?;
    both::<_, _, 5, 10, 6, 17, 3, 4, 2>(
        &design,
        &m,
        &Outer::Lmpc,
        "paper ROV, eq. 40 helix, plant +10 %, 0.1 m/s north current",
        100.0,
        ctx,
        &mut rows,
    )?;

    // The BlueROV2 Heavy from its shipped file.
    let mut heavy = rov_paper::bluerov2::design()?;
    if let Some(n) = args.heavy_inner_substeps {
        let mut s = heavy.settings().clone();
        s.inner_substeps = n;
        heavy = heavy.with_settings(s)?;
    }
    let mut s = heavy.settings().clone();
    s.events.hold = hold;
    heavy = heavy.with_settings(s)?;
    let vehicle = heavy.vehicle().clone();
    let station = SVector::<f64, 6>::new(0.0, 0.0, 2.0, 0.0, 0.0, 0.0);
    let cases: [(f64, bool); 4] = [(0.1, false), (0.2, false), (0.3, false), (0.1, true)];
    for (speed, mismatch) in cases {
        let c = OceanCurrent::EarthFixed(EarthCurrent::uniform(Vector3::new(speed, 0.0, 0.0)));
        let plant = if mismatch {
            Rov6Dof::new(scaled6(&Rov6DofParams::bluerov2_heavy()))?
        } else {
            vehicle.clone()
        };
        let what = if mismatch {
            format!("plant +10 %, {speed} m/s")
        } else {
            format!("{speed} m/s")
        };
        let sk = StationKeeping::builder(
            "station",
            plant.clone(),
            vec![Setpoint {
                position: [station[0], station[1], station[2]],
                heading: 0.0,
                move_time: 1.0,
                hold_time: args.samples as f64 * 0.5,
            }],
        )
        .start(station)
        .current(c.clone())
        .sample_time(0.5)
        .build()?;
        both::<_, _, 6, 12, 8, 20, 3, 6, 2>(
            &heavy,
            &sk,
            &Outer::Lmpc,
            &format!("BlueROV2 Heavy, station keeping, {what}"),
            100.0,
            ctx,
            &mut rows,
        )?;
        let h = rov_paper::bluerov2::helix();
        let p0 = h.position(0.0);
        let hm = PathMission::builder("helix", plant, h)
            .start(SVector::<f64, 6>::new(
                p0[0] - 0.5,
                p0[1] + 0.5,
                p0[2],
                0.0,
                0.0,
                0.0,
            ))
            .current(c)
            .sample_time(0.5)
            .samples(args.samples)
            .build()?;
        both::<_, _, 6, 12, 8, 20, 3, 6, 2>(
            &heavy,
            &hm,
            &Outer::Lmpc,
            &format!("BlueROV2 Heavy, helix, {what}"),
            100.0,
            ctx,
            &mut rows,
        )?;
    }

    Ok(rows)
}
