//! The outer-loop DNN: training data from the LMPC teacher, training for m in {10, 20, 30,
//! 40} neurons per hidden layer (Figs. 4, 5), and the committed m = 30 network.

use crate::controllers::paper_settings;
use crate::vehicle::{
    DualLoopDesign, Mission, VehicleFeatureMap, VehicleOuterLmpc, VehicleReference,
    measured_velocity,
};
use crate::{DisturbanceKind, Helix, PaperError, Scenario};
use control_core::Policy;
use control_core::rng::SplitMix64;
use dual_loop::{DualLoop, IncrementOnMeasured, NoDisturbance};
use mpc_core::QpBackend;
use nalgebra::{SVector, Vector5};
pub use nn_infer::Mlp;
use nn_infer::train::{Dataset, TrainReport, TrainSettings, train};
use nn_infer::{Activation, Bounds};
use rov_alloc::ThrusterLayout;
use rov_model::{FossenModel, Rov5Dof, VehiclePlant};
use std::sync::{Arc, Mutex};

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

/// Records (features, LMPC increment) pairs. Without a student it acts as the LMPC; with
/// one (DAgger), the student acts and the LMPC only labels the states the student visits.
struct Recorder<V, const N: usize, const NX: usize> {
    lmpc: VehicleOuterLmpc<V, N, NX>,
    student: Option<(Mlp, SVector<f64, N>)>,
    map: VehicleFeatureMap<V, N>,
    samples: Arc<Mutex<(Vec<f64>, Vec<f64>)>>,
    /// Optional shadow network evaluated (not applied) on every input, with timings.
    shadow: Option<Shadow<N>>,
}

/// A network evaluated beside the teacher on the same inputs (Sec. 3.1.2's comparison).
struct Shadow<const N: usize> {
    mlp: Mlp,
    out: SVector<f64, N>,
    lmpc_time: Vec<f64>,
    dnn_time: Vec<f64>,
    outputs: Vec<([f64; N], [f64; N])>,
}

impl<V: FossenModel<N>, const N: usize, const NX: usize> Policy for Recorder<V, N, NX> {
    type Obs = SVector<f64, NX>;
    type Ref = VehicleReference<N, NX>;
    type Out = SVector<f64, N>;
    type Error = PaperError;
    fn act(
        &mut self,
        x: &SVector<f64, NX>,
        r: &VehicleReference<N, NX>,
    ) -> Result<SVector<f64, N>, PaperError> {
        let t0 = std::time::Instant::now();
        let label = self.lmpc.increment(x, &r.poses)?;
        let lmpc_time = t0.elapsed().as_secs_f64();
        let (eta, nu) = VehiclePlant::<V, N, NX>::split(x);
        let f = self.map.features(&eta, &nu, &r.poses[0])?;
        if let Some(sh) = &mut self.shadow {
            let t1 = std::time::Instant::now();
            sh.mlp.forward(f, sh.out.as_mut_slice())?;
            sh.dnn_time.push(t1.elapsed().as_secs_f64());
            sh.lmpc_time.push(lmpc_time);
            sh.outputs.push((label.into(), sh.out.into()));
        }
        if let Ok(mut s) = self.samples.lock() {
            s.0.extend_from_slice(f);
            s.1.extend_from_slice(label.as_slice());
        }
        match &mut self.student {
            None => Ok(label),
            Some((mlp, out)) => {
                mlp.forward(f, out.as_mut_slice())?;
                Ok(*out)
            }
        }
    }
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
        out.push(Scenario::new(
            &format!("random{i}"),
            helix,
            start,
            DisturbanceKind::None,
            false,
            400,
        ));
    }
    out
}

/// Runs the dual loop with `recorder` as the outer loop and the design's inner NMPC on
/// `mission`, and returns the recorder. A student's run that leaves the model's domain
/// ends early and keeps what it recorded.
fn record<Mi, V, const N: usize, const NX: usize, const M: usize>(
    mission: &Mi,
    design: &DualLoopDesign<V, N, NX, M>,
    recorder: Recorder<V, N, NX>,
) -> Result<Recorder<V, N, NX>, PaperError>
where
    Mi: Mission<N>,
    V: FossenModel<N> + Clone,
{
    let has_student = recorder.student.is_some();
    let outer = IncrementOnMeasured::new(
        recorder,
        measured_velocity::<N, NX> as fn(&SVector<f64, NX>) -> SVector<f64, N>,
    );
    let mut policy = DualLoop::new(outer, design.inner_nmpc()?);
    match design.simulate(
        mission,
        mission.sample_count(),
        &mut policy,
        &mut NoDisturbance,
        |_| true,
    ) {
        Ok(_) => {}
        Err(PaperError::Sim(dual_loop::SimError::Plant { .. })) if has_student => {}
        Err(e) => return Err(e),
    }
    Ok(policy.into_parts().0.into_inner())
}

/// A recorder for `design` (the LMPC teacher, the feature map, an optional student and an
/// optional shadow network) writing into `samples`.
fn recorder<V: FossenModel<N> + Clone, const N: usize, const NX: usize, const M: usize>(
    design: &DualLoopDesign<V, N, NX, M>,
    student: Option<&Mlp>,
    shadow: Option<&Mlp>,
    samples: &Arc<Mutex<(Vec<f64>, Vec<f64>)>>,
) -> Result<Recorder<V, N, NX>, PaperError> {
    Ok(Recorder {
        lmpc: design.outer_lmpc()?,
        student: student.map(|m| (m.clone(), SVector::zeros())),
        map: VehicleFeatureMap::new(design.vehicle.clone()),
        samples: Arc::clone(samples),
        shadow: shadow.map(|m| Shadow {
            mlp: m.clone(),
            out: SVector::zeros(),
            lmpc_time: Vec::new(),
            dnn_time: Vec::new(),
            outputs: Vec::new(),
        }),
    })
}

/// The paper's ROV with the paper's thrusters and settings.
///
/// # Errors
/// Terminal synthesis errors.
pub fn paper_design() -> Result<DualLoopDesign<Rov5Dof, 5, 10, 6>, PaperError> {
    DualLoopDesign::new(
        Rov5Dof::paper(),
        ThrusterLayout::paper(),
        paper_settings(),
        QpBackend::Auto,
    )
}

/// [`generate_dataset_for`] on the paper's ROV.
///
/// # Errors
/// Setup errors of a run.
pub fn generate_dataset(
    scenarios: &[Scenario],
    threads: usize,
    student: Option<&Mlp>,
) -> Result<Dataset, PaperError> {
    generate_dataset_for(&paper_design()?, scenarios, threads, student)
}

/// Runs the dual loop of `design` on every mission (on up to `threads` threads) and
/// collects the DNN's data set: features [nu(k-1), e(k-1), e(k), nu(k)] (4N) -> the LMPC's
/// dnu(k) (N).
///
/// With `student = None` the LMPC drives (plain imitation); with a network, the network
/// drives and the LMPC labels every visited state (DAgger: the student learns to recover
/// from its own mistakes). A run that leaves the model's domain (a diverging student) ends
/// early and keeps the samples recorded until then.
///
/// # Errors
/// Setup errors of a run.
pub fn generate_dataset_for<Mi, V, const N: usize, const NX: usize, const M: usize>(
    design: &DualLoopDesign<V, N, NX, M>,
    missions: &[Mi],
    threads: usize,
    student: Option<&Mlp>,
) -> Result<Dataset, PaperError>
where
    Mi: Mission<N> + Sync,
    V: FossenModel<N> + Clone + Send + Sync,
{
    let per_thread = missions.len().div_ceil(threads.max(1)).max(1);
    let results: Vec<Result<Vec<Entry>, PaperError>> = std::thread::scope(|scope| {
        let handles: Vec<_> = missions
            .chunks(per_thread)
            .map(|chunk| {
                scope.spawn(move || -> Result<Vec<Entry>, PaperError> {
                    let mut entries = Vec::with_capacity(chunk.len());
                    for mission in chunk {
                        let local = Arc::new(Mutex::new((Vec::new(), Vec::new())));
                        drop(record(
                            mission,
                            design,
                            recorder(design, student, None, &local)?,
                        )?);
                        let (x, y) = unshare(local)?;
                        entries.push(Entry { x, y });
                    }
                    Ok(entries)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err(PaperError::Setup("data thread panicked".into())))
            })
            .collect()
    });
    // Concatenate in mission order, whatever the threads' timing.
    let mut xs = Vec::new();
    let mut ys = Vec::new();
    for entries in results {
        for e in entries? {
            xs.extend(e.x);
            ys.extend(e.y);
        }
    }
    Ok(Dataset::new(xs, ys, 4 * N, N)?)
}

/// The recorded samples once the recorder is gone.
fn unshare(local: Arc<Mutex<(Vec<f64>, Vec<f64>)>>) -> Result<(Vec<f64>, Vec<f64>), PaperError> {
    Arc::try_unwrap(local)
        .map_err(|_| PaperError::Setup("recorder still shared".into()))?
        .into_inner()
        .map_err(|_| PaperError::Setup("recorder lock poisoned".into()))
}

/// One trajectory's samples.
struct Entry {
    x: Vec<f64>,
    y: Vec<f64>,
}

/// The training settings used for Figs. 4, 5 (Adam, lr 1e-3, MSE as the paper).
pub fn paper_train_settings() -> TrainSettings {
    TrainSettings {
        epochs: 60,
        batch_size: 64,
        learning_rate: 1e-3,
        validation_fraction: 0.2,
        seed: 2024,
        ..Default::default()
    }
}

/// Trains the 20 -> m x 4 (ReLU) -> 5 network of the paper's ROV.
///
/// # Errors
/// Training errors.
pub fn train_network(
    data: &Dataset,
    m: usize,
    settings: &TrainSettings,
) -> Result<(Mlp, TrainReport), PaperError> {
    train_network_for(data, m, settings, &paper_settings().increment_limit)
}

/// Trains a 4N -> m x 4 (ReLU) -> N network on `data` (widths from the data) and clips
/// its output to the teacher's increment box |dnu| <= `increment_limit` (N entries).
///
/// # Errors
/// A data set whose widths are not 4N and N, training errors.
pub fn train_network_for<const N: usize>(
    data: &Dataset,
    m: usize,
    settings: &TrainSettings,
    increment_limit: &SVector<f64, N>,
) -> Result<(Mlp, TrainReport), PaperError> {
    if data.input_dim != 4 * N || data.target_dim != N {
        return Err(PaperError::Setup(format!(
            "the outer DNN's data must map {} -> {N}, this set maps {} -> {}",
            4 * N,
            data.input_dim,
            data.target_dim
        )));
    }
    let mut mlp = Mlp::random(
        &[4 * N, m, m, m, m, N],
        Activation::Relu,
        Activation::Identity,
        7 + m as u64,
    )?;
    let report = train(&mut mlp, data, settings)?;
    // The teacher never leaves its increment box; neither may the student.
    let mlp = mlp.with_output_clip(Bounds {
        lower: increment_limit.iter().map(|v| -v).collect(),
        upper: increment_limit.iter().copied().collect(),
    })?;
    Ok((mlp, report))
}

/// Sec. 3.1.2's comparison: on each scenario the LMPC drives and labels, and `dnn` is
/// evaluated on the same inputs. Returns per scenario (LMPC solve times, DNN forward
/// times, (LMPC, DNN) output pairs). Runs on one thread so the timings are not disturbed.
///
/// # Errors
/// Setup or run errors.
pub fn compare_with_teacher(
    dnn: &Mlp,
    scenarios: &[Scenario],
) -> Result<Vec<TeacherComparison>, PaperError> {
    compare_with_teacher_for(&paper_design()?, dnn, scenarios)
}

/// [`compare_with_teacher`] for any design and missions.
///
/// # Errors
/// Setup or run errors.
pub fn compare_with_teacher_for<Mi, V, const N: usize, const NX: usize, const M: usize>(
    design: &DualLoopDesign<V, N, NX, M>,
    dnn: &Mlp,
    missions: &[Mi],
) -> Result<Vec<TeacherComparison<N>>, PaperError>
where
    Mi: Mission<N>,
    V: FossenModel<N> + Clone,
{
    let mut out = Vec::with_capacity(missions.len());
    for mission in missions {
        let local = Arc::new(Mutex::new((Vec::new(), Vec::new())));
        let mut rec = record(mission, design, recorder(design, None, Some(dnn), &local)?)?;
        let sh = rec
            .shadow
            .take()
            .ok_or_else(|| PaperError::Setup("shadow network missing".into()))?;
        out.push(TeacherComparison {
            scenario: mission.name().to_string(),
            lmpc_time: sh.lmpc_time,
            dnn_time: sh.dnn_time,
            outputs: sh.outputs,
        });
    }
    Ok(out)
}

/// One scenario of [`compare_with_teacher`].
#[derive(Debug, Clone, PartialEq)]
pub struct TeacherComparison<const N: usize = 5> {
    /// Scenario name.
    pub scenario: String,
    /// Wall-clock time of every LMPC solve, s.
    pub lmpc_time: Vec<f64>,
    /// Wall-clock time of every DNN forward pass, s.
    pub dnn_time: Vec<f64>,
    /// (LMPC output, DNN output) per sample.
    pub outputs: Vec<([f64; N], [f64; N])>,
}
