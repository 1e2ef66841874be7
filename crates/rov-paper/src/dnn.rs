//! The outer-loop DNN: training data from the LMPC teacher, training for m in {10, 20, 30,
//! 40} neurons per hidden layer (Figs. 4, 5), and the committed m = 30 network.

use crate::controllers::{
    FeatureMap, InnerNmpc, OuterLmpc, State, TrackingReference, inner_terminal_set, measured_nu,
};
use crate::experiment::simulate;
use crate::{DisturbanceKind, Helix, PaperError, Scenario};
use control_core::Policy;
use control_core::rng::SplitMix64;
use dual_loop::{DualLoop, IncrementOnMeasured, NoDisturbance};
use mpc_core::TerminalSet;
use nalgebra::Vector5;
pub use nn_infer::Mlp;
use nn_infer::train::{Dataset, TrainReport, TrainSettings, train};
use nn_infer::{Activation, Bounds};
use rov_model::Rov5Dof;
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
struct Recorder {
    lmpc: OuterLmpc,
    student: Option<(Mlp, [f64; 5])>,
    map: FeatureMap,
    samples: Arc<Mutex<(Vec<f64>, Vec<f64>)>>,
    /// Optional shadow network evaluated (not applied) on every input, with timings.
    shadow: Option<Shadow>,
}

/// A network evaluated beside the teacher on the same inputs (Sec. 3.1.2's comparison).
struct Shadow {
    mlp: Mlp,
    out: [f64; 5],
    lmpc_time: Vec<f64>,
    dnn_time: Vec<f64>,
    outputs: Vec<([f64; 5], [f64; 5])>,
}

impl Policy for Recorder {
    type Obs = State;
    type Ref = TrackingReference;
    type Out = Vector5<f64>;
    type Error = PaperError;
    fn act(&mut self, x: &State, r: &TrackingReference) -> Result<Vector5<f64>, PaperError> {
        let t0 = std::time::Instant::now();
        let label = self.lmpc.increment(x, &r.poses)?;
        let lmpc_time = t0.elapsed().as_secs_f64();
        let f = self.map.features(x, &r.poses[0]);
        if let Some(sh) = &mut self.shadow {
            let t1 = std::time::Instant::now();
            sh.mlp.forward(&f, &mut sh.out)?;
            sh.dnn_time.push(t1.elapsed().as_secs_f64());
            sh.lmpc_time.push(lmpc_time);
            let mut l = [0.0; 5];
            l.copy_from_slice(label.as_slice());
            sh.outputs.push((l, sh.out));
        }
        if let Ok(mut s) = self.samples.lock() {
            s.0.extend_from_slice(&f);
            s.1.extend_from_slice(label.as_slice());
        }
        match &mut self.student {
            None => Ok(label),
            Some((mlp, out)) => {
                mlp.forward(&f, out)?;
                Ok(Vector5::from(*out))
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

/// Runs LMPC + NMPC (or the student, see [`Recorder`]) with `recorder` as the outer loop on
/// `sc`, and returns the recorder. A student's run that leaves the model's domain ends
/// early and keeps what it recorded.
fn record(
    sc: &Scenario,
    vehicle: &Rov5Dof,
    ts: &TerminalSet<5, 5>,
    recorder: Recorder,
) -> Result<Recorder, PaperError> {
    let has_student = recorder.student.is_some();
    let outer = IncrementOnMeasured::new(recorder, measured_nu as fn(&State) -> Vector5<f64>);
    let mut policy = DualLoop::new(outer, InnerNmpc::new(vehicle.clone(), ts)?);
    match simulate(sc, sc.samples, &mut policy, &mut NoDisturbance, |_| true) {
        Ok(_) => {}
        Err(PaperError::Sim(dual_loop::SimError::Plant { .. })) if has_student => {}
        Err(e) => return Err(e),
    }
    Ok(policy.into_parts().0.into_inner())
}

/// Runs the dual loop on every scenario (on up to `threads` threads) and collects the
/// DNN's data set: features [nu(k-1), e(k-1), e(k), nu(k)] -> the LMPC's dnu(k).
///
/// With `student = None` the LMPC drives (plain imitation); with a network, the network
/// drives and the LMPC labels every visited state (DAgger: the student learns to recover
/// from its own mistakes). A run that leaves the model's domain (a diverging student) ends
/// early and keeps the samples recorded until then.
///
/// # Errors
/// Setup errors of a run.
pub fn generate_dataset(
    scenarios: &[Scenario],
    threads: usize,
    student: Option<&Mlp>,
) -> Result<Dataset, PaperError> {
    let vehicle = Rov5Dof::paper();
    let ts = inner_terminal_set(&vehicle)?;
    let per_thread = scenarios.len().div_ceil(threads.max(1)).max(1);
    let results: Vec<Result<Vec<Entry>, PaperError>> = std::thread::scope(|scope| {
        let handles: Vec<_> = scenarios
            .chunks(per_thread)
            .map(|chunk| {
                let vehicle = vehicle.clone();
                let ts = ts.clone();
                scope.spawn(move || -> Result<Vec<Entry>, PaperError> {
                    let mut entries = Vec::with_capacity(chunk.len());
                    for sc in chunk {
                        let local = Arc::new(Mutex::new((Vec::new(), Vec::new())));
                        let recorder = Recorder {
                            lmpc: OuterLmpc::new(vehicle.clone())?,
                            student: student.map(|m| (m.clone(), [0.0; 5])),
                            map: FeatureMap::default(),
                            samples: Arc::clone(&local),
                            shadow: None,
                        };
                        drop(record(sc, &vehicle, &ts, recorder)?);
                        let (x, y) = Arc::try_unwrap(local)
                            .map_err(|_| PaperError::Setup("recorder still shared".into()))?
                            .into_inner()
                            .map_err(|_| PaperError::Setup("recorder lock poisoned".into()))?;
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
    // Concatenate in scenario order, whatever the threads' timing.
    let mut xs = Vec::new();
    let mut ys = Vec::new();
    for entries in results {
        for e in entries? {
            xs.extend(e.x);
            ys.extend(e.y);
        }
    }
    Ok(Dataset::new(xs, ys, 20, 5)?)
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

/// Trains the 20 -> m x 4 (ReLU) -> 5 network.
///
/// # Errors
/// Training errors.
pub fn train_network(
    data: &Dataset,
    m: usize,
    settings: &TrainSettings,
) -> Result<(Mlp, TrainReport), PaperError> {
    let mut mlp = Mlp::random(
        &[20, m, m, m, m, 5],
        Activation::Relu,
        Activation::Identity,
        7 + m as u64,
    )?;
    let report = train(&mut mlp, data, settings)?;
    // The teacher never leaves its increment box; neither may the student.
    let lim = [0.2, 0.2, 0.2, 0.1, 0.1];
    let mlp = mlp.with_output_clip(Bounds {
        lower: lim.iter().map(|v| -v).collect(),
        upper: lim.to_vec(),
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
    let vehicle = Rov5Dof::paper();
    let ts = inner_terminal_set(&vehicle)?;
    let mut out = Vec::with_capacity(scenarios.len());
    for sc in scenarios {
        let local = Arc::new(Mutex::new((Vec::new(), Vec::new())));
        let recorder = Recorder {
            lmpc: OuterLmpc::new(vehicle.clone())?,
            student: None,
            map: FeatureMap::default(),
            samples: Arc::clone(&local),
            shadow: Some(Shadow {
                mlp: dnn.clone(),
                out: [0.0; 5],
                lmpc_time: Vec::new(),
                dnn_time: Vec::new(),
                outputs: Vec::new(),
            }),
        };
        let mut recorder = record(sc, &vehicle, &ts, recorder)?;
        let sh = recorder
            .shadow
            .take()
            .ok_or_else(|| PaperError::Setup("shadow network missing".into()))?;
        out.push(TeacherComparison {
            scenario: sc.name.clone(),
            lmpc_time: sh.lmpc_time,
            dnn_time: sh.dnn_time,
            outputs: sh.outputs,
        });
    }
    Ok(out)
}

/// One scenario of [`compare_with_teacher`].
#[derive(Debug, Clone, PartialEq)]
pub struct TeacherComparison {
    /// Scenario name.
    pub scenario: String,
    /// Wall-clock time of every LMPC solve, s.
    pub lmpc_time: Vec<f64>,
    /// Wall-clock time of every DNN forward pass, s.
    pub dnn_time: Vec<f64>,
    /// (LMPC output, DNN output) per sample.
    pub outputs: Vec<([f64; 5], [f64; 5])>,
}
