//! The outer-loop DNN of the paper's ROV: its training missions, the training for m in
//! {10, 20, 30, 40} neurons per hidden layer (Figs. 4, 5), and the committed m = 30
//! network. The pipeline itself is the published one ([`dual_loop::training`]).

use crate::controllers::paper_design;
use crate::{DisturbanceKind, Helix, PaperError, Scenario};
use control_core::rng::SplitMix64;
use dual_loop::training::{self, DaggerSettings};
use nalgebra::Vector5;
pub use nn_infer::Mlp;
use nn_infer::train::{Dataset, TrainReport, TrainSettings};

pub use dual_loop::training::TeacherComparison;

/// The committed network (m = 30, trained by `cargo run --release --example dnn_training --
/// --write-weights`), in nn-infer's JSON format.
pub const COMMITTED_WEIGHTS: &str = include_str!("../data/dnn_m30.json");

/// Loads the committed m = 30 network.
///
/// # Errors
/// A malformed file (it is checked by a test).
pub fn committed_network() -> Result<Mlp, PaperError> {
    Ok(Mlp::from_json(COMMITTED_WEIGHTS)?)
}

/// The trajectories of the training set: "typical" (eq. 39 and 40 from their starts and
/// varied helices) and "random" (random helix parameters and start offsets), seeded.
pub fn training_scenarios(count_random: usize, seed: u64) -> Vec<Scenario> {
    let mut out = vec![
        Scenario::sec42(DisturbanceKind::None),
        Scenario::sec41(0).expect("x1"),
        Scenario::sec41(3).expect("x4"),
    ];
    let mut rng = SplitMix64::new(seed);
    for i in 0..count_random {
        let helix = Helix {
            ax: rng.uniform_in(3.0, 8.0),
            wx: rng.uniform_in(0.01, 0.03),
            ay: rng.uniform_in(3.0, 8.0),
            wy: rng.uniform_in(0.004, 0.03),
            vz: rng.uniform_in(0.0, 0.06),
        };
        let p0 = helix.position(0.0);
        let start = Vector5::new(
            p0[0] + rng.uniform_in(-2.0, 2.0),
            p0[1] + rng.uniform_in(-2.0, 2.0),
            p0[2] + rng.uniform_in(-1.5, 1.5),
            // Pitch and yaw offsets, so that the teacher demonstrates the attitude
            // corrections too (without them the network never sees a pitch error and
            // drifts in pitch, which nothing restores when GM_L = 0).
            rng.uniform_in(-0.3, 0.3),
            rng.uniform_in(-0.8, 0.8),
        );
        out.push(
            Scenario::new(
                &format!("random{i}"),
                helix,
                start,
                DisturbanceKind::None,
                false,
                400,
            )
            .expect("400 samples of 0.5 s from a finite start"),
        );
    }
    out
}

/// [`dual_loop::training::generate_dataset`] on the paper's design.
///
/// # Errors
/// Setup errors of a run.
pub fn generate_dataset(
    scenarios: &[Scenario],
    threads: usize,
    student: Option<&Mlp>,
) -> Result<Dataset, PaperError> {
    Ok(training::generate_dataset(
        &paper_design()?,
        scenarios,
        threads,
        student,
    )?)
}

/// The fingerprint of the paper's training job for sharded runs
/// ([`dual_loop::training::dagger_data_shard`]): the design is the paper's, the missions
/// are [`training_scenarios`] with these arguments.
pub fn training_job(count_random: usize, seed: u64) -> u64 {
    dual_loop::shard::Fingerprint::new()
        .str("rov-paper dnn_training")
        .u64(count_random as u64)
        .u64(seed)
        .finish()
}

/// The training settings used for Figs. 4, 5 (Adam, lr 1e-3, MSE as the paper): those of
/// [`DaggerSettings::default`].
pub fn paper_train_settings() -> TrainSettings {
    DaggerSettings::default().train
}

/// Trains the 20 -> m x 4 (ReLU) -> 5 network of the paper's ROV (initial weights seeded
/// by 7 + m), its output clipped to the outer increment box.
///
/// # Errors
/// Training errors.
pub fn train_network(
    data: &Dataset,
    m: usize,
    settings: &TrainSettings,
) -> Result<(Mlp, TrainReport), PaperError> {
    let limit = dual_loop::DualLoopSettings::<5>::paper().increment_limit;
    Ok(training::fit_outer_dnn(
        data,
        &paper_fit(m, settings),
        &limit,
    )?)
}

/// The reproduction's fit of width m: four hidden layers, initial weights seeded by 7 + m.
fn paper_fit(m: usize, train: &TrainSettings) -> training::DaggerSettings {
    training::DaggerSettings {
        hidden_width: m,
        hidden_layers: 4,
        init_seed: 7 + m as u64,
        train: *train,
        ..Default::default()
    }
}

/// Sec. 3.1.2's comparison on the paper's design (see
/// [`dual_loop::training::compare_with_teacher`]).
///
/// # Errors
/// Setup or run errors.
pub fn compare_with_teacher(
    dnn: &Mlp,
    scenarios: &[Scenario],
) -> Result<Vec<TeacherComparison<5>>, PaperError> {
    Ok(training::compare_with_teacher(
        &paper_design()?,
        dnn,
        scenarios,
    )?)
}

/// Per width m: (m, final training MSE, final test MSE).
pub type LossSummary = Vec<(usize, f64, f64)>;

/// Figs. 4, 5: trains the 20 -> m x 4 -> 5 network for m in {10, 20, 30, 40} on `data` and
/// writes the per-epoch training and test losses to `out/dnn_training/loss.csv`; returns
/// (m, final training MSE, final test MSE) per width and the m = 30 network.
///
/// # Errors
/// Training or file errors.
pub fn loss_curves(
    data: &Dataset,
    out: &std::path::Path,
) -> Result<(LossSummary, Mlp), PaperError> {
    loss_curves_observed(data, out, &|_, _| {})
}

/// [`loss_curves`] with `on_epoch(done, total)` called after every epoch of every width
/// (from the training threads: the widths train in parallel). The work is counted in
/// epochs weighted by m^2 (an epoch's cost grows with the square of the width), so that
/// `done / total` is the share of the training done.
///
/// # Errors
/// As [`loss_curves`].
pub fn loss_curves_observed(
    data: &Dataset,
    out: &std::path::Path,
    on_epoch: &(dyn Fn(usize, usize) + Sync),
) -> Result<(LossSummary, Mlp), PaperError> {
    use rayon::prelude::*;
    use std::fmt::Write as _;
    let settings = paper_train_settings();
    let widths = [10usize, 20, 30, 40];
    let total = widths.iter().map(|m| m * m).sum::<usize>() * settings.epochs;
    let done = std::sync::atomic::AtomicUsize::new(0);
    let limit = dual_loop::DualLoopSettings::<5>::paper().increment_limit;
    // The four widths train independently (own seeds) on the current rayon pool; the
    // same fits as `train_network`'s, observed.
    let fits: Vec<Result<(usize, Mlp, TrainReport), PaperError>> = widths
        .into_par_iter()
        .map(|m| {
            let mut tick = |_: &nn_infer::train::EpochProgress| {
                let d = done.fetch_add(m * m, std::sync::atomic::Ordering::Relaxed) + m * m;
                on_epoch(d, total);
            };
            training::fit_outer_dnn_observed(data, &paper_fit(m, &settings), &limit, &mut tick)
                .map(|(mlp, r)| (m, mlp, r))
                .map_err(PaperError::from)
        })
        .collect();
    let mut csv = String::from("m,epoch,train_loss,test_loss\n");
    let mut summary = Vec::new();
    let mut m30 = None;
    for fit in fits {
        let (m, mlp, report) = fit?;
        for (e, (tr, te)) in report
            .train_loss
            .iter()
            .zip(&report.validation_loss)
            .enumerate()
        {
            let _ = writeln!(csv, "{m},{},{tr:e},{te:e}", e + 1);
        }
        summary.push((
            m,
            report.train_loss.last().copied().unwrap_or(f64::NAN),
            report.validation_loss.last().copied().unwrap_or(f64::NAN),
        ));
        if m == 30 {
            m30 = Some(mlp);
        }
    }
    crate::report::write(&out.join("dnn_training"), "loss.csv", &csv)?;
    crate::report::loss_figures(out)?;
    let m30 = m30.ok_or_else(|| PaperError::Setup("no m = 30 network".into()))?;
    Ok((summary, m30))
}

/// The data set behind Figs. 4, 5 in the main command: the LMPC teacher on the training
/// trajectories, plus one DAgger round in which `student` (the committed network) drives
/// and the teacher labels (the full pipeline, `examples/dnn_training.rs`, repeats the
/// rounds from scratch).
///
/// # Errors
/// Setup errors of a run.
pub fn loss_curve_data(student: &Mlp, threads: usize) -> Result<Dataset, PaperError> {
    let scenarios = training_scenarios(29, 11);
    let mut data = generate_dataset(&scenarios, threads, None)?;
    let extra = generate_dataset(&scenarios, threads, Some(student))?;
    data.inputs.extend(extra.inputs);
    data.targets.extend(extra.targets);
    Ok(data)
}
