//! The outer DNN's training pipeline: data from the LMPC teacher on a set of missions,
//! DAgger rounds in which the student drives and the teacher labels, and the fit.
//!
//! The paper trains its network "offline on LMPC data from random and typical
//! trajectories" (Sec. 3.1.1). Plain imitation of the teacher's own runs never shows the
//! network the states its own mistakes lead to; DAgger (Ross et al., 2011) adds them, and
//! that is what made the paper's ROV and the BlueROV2 Heavy track (docs/reproduction.md).
//!
//! Missions run on up to `threads` threads; each mission's samples are kept in mission
//! order, so the data set (and the trained network) does not depend on the thread count.

use crate::shard::{AtomicFile, Fingerprint, Shard, ShardError, check_complete_in};
use crate::vehicle::{
    DualLoopDesign, FeatureMap, Mission, OuterLmpc, TrackingReference, measured_velocity,
};
use crate::{DualLoop, DualLoopSettings, Error, IncrementOnMeasured};
use control_core::Policy;
use nalgebra::{Const, SVector};
use nn_infer::train::{Dataset, EpochProgress, TrainReport, TrainSettings, train_observed};
use nn_infer::{Activation, Bounds, Mlp};
use rov_model::{FossenModel, StateSize, VehicleState};

/// Settings of [`train_outer_dnn`]. `Default` is the paper's network (4 hidden layers of
/// 30 ReLU, linear output; Adam, lr 1e-3, MSE) with our DAgger rounds and epochs.
///
/// ```
/// use dual_loop::training::DaggerSettings;
/// use nn_infer::train::TrainSettings;
/// // A smaller network than the paper's, three DAgger rounds, 200 epochs per fit.
/// let settings = DaggerSettings {
///     hidden_width: 16,
///     hidden_layers: 3,
///     rounds: 3,
///     train: TrainSettings { epochs: 200, ..DaggerSettings::default().train },
///     ..Default::default()
/// };
/// assert_eq!(DaggerSettings::default().hidden_width, 30); // the paper's m
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct DaggerSettings {
    /// Width of every hidden layer (the paper's m). Default 30 (the paper, Figs. 4-5).
    pub hidden_width: usize,
    /// Number of hidden layers. Default 4 (the paper).
    pub hidden_layers: usize,
    /// DAgger rounds after the plain-imitation data. Default 2 (our choice).
    pub rounds: usize,
    /// Worker threads for the missions. Default 2.
    pub threads: usize,
    /// Seed of the network's initial weights. Default 37 (= 7 + m, the reproduction's).
    pub init_seed: u64,
    /// Optimiser settings. Default: Adam, lr 1e-3, 60 epochs, batch 64, 20 % validation,
    /// seed 2024 (the paper's optimiser and loss; epochs and batch are our choice).
    pub train: TrainSettings,
    /// Largest share of a round's samples on which the teacher (the outer LMPC) or the
    /// loop it drives may fail before training is refused with [`Error::TeacherFailed`]:
    /// labels from a failing teacher teach a failing controller. Default 0.05.
    pub max_teacher_failure_share: f64,
}

impl Default for DaggerSettings {
    fn default() -> Self {
        Self {
            hidden_width: 30,
            hidden_layers: 4,
            rounds: 2,
            threads: 2,
            init_seed: 37,
            train: TrainSettings {
                epochs: 60,
                batch_size: 64,
                learning_rate: 1e-3,
                validation_fraction: 0.2,
                seed: 2024,
                ..Default::default()
            },
            max_teacher_failure_share: 0.05,
        }
    }
}

/// What [`train_outer_dnn`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct DaggerReport {
    /// Samples in the final data set.
    pub samples: usize,
    /// Samples added by each DAgger round.
    pub round_samples: Vec<usize>,
    /// Per data round (0: plain imitation, then one per DAgger round): the samples run,
    /// the teacher's failed solves (their labels are not in the data) and the loop's
    /// other failures.
    pub rounds: Vec<DataRound>,
    /// The final fit's report (losses per epoch).
    pub train: TrainReport,
}

/// One round of teacher data: what ran and what failed.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct DataRound {
    /// Samples run over the round's missions.
    pub samples: usize,
    /// Samples labelled (the teacher solved): the rows added to the data set.
    pub labelled: usize,
    /// Samples whose teacher solve failed (no label recorded).
    pub teacher_failures: usize,
    /// Samples labelled by the teacher with its velocity limits soft
    /// ([`crate::DualLoopSettings::teacher_velocity_limit_penalty`]) because the solve with
    /// the hard limits was infeasible there (a student beyond a limit) or did not converge;
    /// included in `labelled`.
    pub relaxed_labels: usize,
    /// Samples on which the loop (inner NMPC, or the student) failed otherwise.
    pub loop_failures: usize,
    /// The first failure's message, if any.
    pub first_failure: Option<String>,
}

impl DataRound {
    /// Failed samples (teacher or loop) over samples run.
    pub fn failure_share(&self) -> f64 {
        (self.teacher_failures + self.loop_failures) as f64 / self.samples.max(1) as f64
    }

    fn add(&mut self, other: DataRound) {
        self.samples += other.samples;
        self.labelled += other.labelled;
        self.teacher_failures += other.teacher_failures;
        self.relaxed_labels += other.relaxed_labels;
        self.loop_failures += other.loop_failures;
        if self.first_failure.is_none() {
            self.first_failure = other.first_failure;
        }
    }
}

/// Records (features, LMPC increment) pairs. Without a student it acts as the LMPC; with
/// one (DAgger), the student acts and the LMPC only labels the states the student visits.
/// With a shadow network it also evaluates that network on every input (not applied) and
/// times both.
struct Recorder<V, const N: usize, const NX: usize> {
    lmpc: OuterLmpc<V, N, NX>,
    /// The teacher with soft velocity limits, asked where `lmpc` with its hard ones is
    /// infeasible or does not converge (`teacher_velocity_limit_penalty`; None when unset,
    /// when `lmpc`'s limits are soft already, or without a student).
    relaxed: Option<OuterLmpc<V, N, NX>>,
    relaxed_labels: usize,
    student: Option<(Mlp, SVector<f64, N>)>,
    map: FeatureMap<V, N>,
    inputs: Vec<f64>,
    targets: Vec<f64>,
    shadow: Option<Shadow<N>>,
    teacher_failures: usize,
    first_failure: Option<String>,
}

struct Shadow<const N: usize> {
    mlp: Mlp,
    out: SVector<f64, N>,
    comparison: TeacherComparison<N>,
}

impl<V: FossenModel<N>, const N: usize, const NX: usize> Policy for Recorder<V, N, NX>
where
    Const<N>: StateSize<NX>,
{
    type Obs = SVector<f64, NX>;
    type Ref = TrackingReference<N, NX>;
    type Out = SVector<f64, N>;
    type Error = Error;
    fn act(
        &mut self,
        x: &SVector<f64, NX>,
        r: &TrackingReference<N, NX>,
    ) -> Result<SVector<f64, N>, Error> {
        let t0 = std::time::Instant::now();
        let mut label = self.lmpc.increment(x, &r.poses);
        if let (Err(Error::Infeasible { .. } | Error::NotConverged { .. }), Some(relaxed)) =
            (&label, &mut self.relaxed)
        {
            // A state beyond the hard box (the student drove there), or one where the hard
            // QP stopped early (measured at such states): label it with the soft box's
            // least-violation plan, so that the network learns to come back. Where the hard
            // box is feasible the exact penalty gives the hard plan.
            if let Ok(soft) = relaxed.increment(x, &r.poses) {
                self.relaxed_labels += 1;
                label = Ok(soft);
            }
        }
        let label = match label {
            Ok(label) => label,
            Err(e) => {
                // No label from a failed solve. Without a student the failure is the loop's
                // (the simulator holds the last command); with one, the student drives on.
                self.teacher_failures += 1;
                if self.first_failure.is_none() {
                    self.first_failure = Some(format!("teacher (outer LMPC): {e}"));
                }
                let Some((mlp, out)) = &mut self.student else {
                    return Err(e);
                };
                let VehicleState { eta, nu } = VehicleState::from_vector(x);
                let f = self.map.features(&eta, &nu, &r.poses[0])?;
                mlp.forward(f, out.as_mut_slice())?;
                control_core::check_finite("student network output", out.as_slice())?;
                return Ok(*out);
            }
        };
        let lmpc_time = t0.elapsed().as_secs_f64();
        let VehicleState { eta, nu } = VehicleState::from_vector(x);
        let f = self.map.features(&eta, &nu, &r.poses[0])?;
        if let Some(sh) = &mut self.shadow {
            let t1 = std::time::Instant::now();
            sh.mlp.forward(f, sh.out.as_mut_slice())?;
            sh.comparison.dnn_time.push(t1.elapsed().as_secs_f64());
            sh.comparison.lmpc_time.push(lmpc_time);
            sh.comparison.outputs.push((label.into(), sh.out.into()));
        }
        self.inputs.extend_from_slice(f);
        self.targets.extend_from_slice(label.as_slice());
        match &mut self.student {
            None => Ok(label),
            Some((mlp, out)) => {
                mlp.forward(f, out.as_mut_slice())?;
                control_core::check_finite("student network output", out.as_slice())?;
                Ok(*out)
            }
        }
    }
}

/// Runs the dual loop with `recorder` as the outer loop and the design's inner NMPC on
/// `mission`, and returns the recorder with the round's counts. A student's run that
/// leaves the model's domain ends early and keeps what it recorded.
fn record<Mi, V, const N: usize, const NX: usize, const M: usize>(
    mission: &Mi,
    design: &DualLoopDesign<V, N, NX, M>,
    recorder: Recorder<V, N, NX>,
) -> Result<(Recorder<V, N, NX>, DataRound), Error>
where
    Mi: Mission<N>,
    V: FossenModel<N> + Clone,
    Const<N>: StateSize<NX>,
{
    let has_student = recorder.student.is_some();
    let outer = IncrementOnMeasured::new(
        recorder,
        measured_velocity::<N, NX> as fn(&SVector<f64, NX>) -> SVector<f64, N>,
    );
    let mut policy = DualLoop::new(outer, design.inner_nmpc()?);
    let trace = match design.simulation(mission, &mut policy)?.run_keeping_trace() {
        Ok(trace) => trace,
        Err(stopped) => match stopped.error {
            Error::Sim(crate::SimError::Plant { .. }) if has_student => stopped.trace,
            e => return Err(e),
        },
    };
    let rec = policy.into_parts().0.into_inner();
    // Without a student a teacher failure is also a failed loop sample: count it once.
    let teacher_in_trace = if has_student { 0 } else { rec.teacher_failures };
    let round = DataRound {
        samples: trace.t.len(),
        labelled: rec.targets.len() / N,
        teacher_failures: rec.teacher_failures,
        relaxed_labels: rec.relaxed_labels,
        loop_failures: trace.failures.len().saturating_sub(teacher_in_trace),
        first_failure: rec.first_failure.clone().or_else(|| {
            trace
                .failures
                .first()
                .map(|(k, m)| format!("sample {k}: {m}"))
        }),
    };
    Ok((rec, round))
}

fn recorder<V: FossenModel<N> + Clone, const N: usize, const NX: usize, const M: usize>(
    design: &DualLoopDesign<V, N, NX, M>,
    student: Option<&Mlp>,
    shadow: Option<(&Mlp, &str)>,
) -> Result<Recorder<V, N, NX>, Error>
where
    Const<N>: StateSize<NX>,
{
    let settings = design.settings();
    // Only a student's states are relaxed: beyond the limits in the imitation round, the
    // teacher itself cannot hold them (a current too strong for the vehicle), a failure.
    let relaxed = match (
        settings.velocity_limit_penalty,
        settings.teacher_velocity_limit_penalty,
    ) {
        (None, Some(rho)) if student.is_some() => {
            let soft = DualLoopSettings {
                velocity_limit_penalty: Some(rho),
                ..settings.clone()
            };
            Some(OuterLmpc::new(design.vehicle().clone(), &soft)?)
        }
        _ => None,
    };
    Ok(Recorder {
        lmpc: design.outer_lmpc()?,
        relaxed,
        relaxed_labels: 0,
        student: student.map(|m| (m.clone(), SVector::zeros())),
        map: FeatureMap::new(design.vehicle().clone()),
        inputs: Vec::new(),
        targets: Vec::new(),
        teacher_failures: 0,
        first_failure: None,
        shadow: shadow.map(|(m, name)| Shadow {
            mlp: m.clone(),
            out: SVector::zeros(),
            comparison: TeacherComparison {
                mission: name.to_string(),
                lmpc_time: Vec::new(),
                dnn_time: Vec::new(),
                outputs: Vec::new(),
            },
        }),
    })
}

/// One mission's (inputs, targets), row-major, and its counts.
type Samples = (Vec<f64>, Vec<f64>, DataRound);

/// Runs the dual loop of `design` on every mission (on up to `threads` threads) and
/// collects the DNN's data set: features [nu(k-1), e(k-1), e(k), nu(k)] (4N) -> the LMPC's
/// dnu(k) (N), in mission order. Samples whose teacher solve failed carry no label.
///
/// With `student = None` the LMPC drives (plain imitation); with a network, the network
/// drives and the LMPC labels every visited state (DAgger). A run that leaves the model's
/// domain (a diverging student) ends early and keeps the samples recorded until then.
///
/// # Errors
/// Setup errors of a run; [`Error::Worker`] if a thread panicked.
///
/// ```
/// # use dual_loop::{DualLoopDesign, DualLoopSettings, HelixSampler};
/// # use rov_alloc::ThrusterLayout;
/// # use rov_model::Rov5Dof;
/// # let design = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), DualLoopSettings::paper())?;
/// # let missions = HelixSampler { samples: 6, ..Default::default() }.missions(design.vehicle(), 2, 1); // 2 short helices
/// use dual_loop::training::generate_dataset;
/// // The LMPC teacher drives (no student), on 2 threads: features 4N = 20 -> labels N = 5.
/// let data = generate_dataset(&design, &missions, 2, None)?;
/// assert_eq!((data.input_dim, data.target_dim), (20, 5));
/// assert!(data.len() > 0 && data.len() <= 2 * 6);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn generate_dataset<Mi, V, const N: usize, const NX: usize, const M: usize>(
    design: &DualLoopDesign<V, N, NX, M>,
    missions: &[Mi],
    threads: usize,
    student: Option<&Mlp>,
) -> Result<Dataset, Error>
where
    Mi: Mission<N> + Sync,
    V: FossenModel<N> + Clone + Send + Sync,
    Const<N>: StateSize<NX>,
{
    generate_dataset_counted(design, missions, threads, student).map(|(data, _)| data)
}

/// [`generate_dataset`] with the round's counts: samples run, labelled, and the teacher's
/// and the loop's failures.
///
/// # Errors
/// As [`generate_dataset`].
///
/// ```
/// # use dual_loop::{DualLoopDesign, DualLoopSettings, HelixSampler};
/// # use rov_alloc::ThrusterLayout;
/// # use rov_model::Rov5Dof;
/// # let design = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), DualLoopSettings::paper())?;
/// # let missions = HelixSampler { samples: 6, ..Default::default() }.missions(design.vehicle(), 2, 1); // 2 short helices
/// use dual_loop::training::generate_dataset_counted;
/// let (data, counts) = generate_dataset_counted(&design, &missions, 1, None)?;
/// assert_eq!(counts.labelled, data.len());            // one row per labelled sample
/// assert!(counts.samples >= counts.labelled);
/// assert_eq!(counts.teacher_failures, 0);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn generate_dataset_counted<Mi, V, const N: usize, const NX: usize, const M: usize>(
    design: &DualLoopDesign<V, N, NX, M>,
    missions: &[Mi],
    threads: usize,
    student: Option<&Mlp>,
) -> Result<(Dataset, DataRound), Error>
where
    Mi: Mission<N> + Sync,
    V: FossenModel<N> + Clone + Send + Sync,
    Const<N>: StateSize<NX>,
{
    let per_thread = missions.len().div_ceil(threads.max(1)).max(1);
    let results: Vec<Result<Vec<Samples>, Error>> = std::thread::scope(|scope| {
        let handles: Vec<_> = missions
            .chunks(per_thread)
            .map(|chunk| {
                scope.spawn(move || -> Result<Vec<Samples>, Error> {
                    let mut entries = Vec::with_capacity(chunk.len());
                    for mission in chunk {
                        let (r, round) = record(mission, design, recorder(design, student, None)?)?;
                        entries.push((r.inputs, r.targets, round));
                    }
                    Ok(entries)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or(Err(Error::Worker("data generation"))))
            .collect()
    });
    let mut xs = Vec::new();
    let mut ys = Vec::new();
    let mut counts = DataRound::default();
    for entries in results {
        for (x, y, round) in entries? {
            xs.extend(x);
            ys.extend(y);
            counts.add(round);
        }
    }
    Ok((Dataset::new(xs, ys, 4 * N, N)?, counts))
}

/// Fits the outer DNN to `data`: a 4N -> `settings.hidden_width` x `settings.hidden_layers`
/// (ReLU) -> N network, initialised from `settings.init_seed` and trained with
/// `settings.train`, its output clipped to the teacher's increment box |dnu| <=
/// `increment_limit` (the teacher never leaves it; neither may the student). The fit
/// [`train_outer_dnn`] makes after its data rounds, for a data set of your own.
///
/// # Errors
/// [`Error::Size`] for a data set whose widths are not 4N and N;
/// [`Error::LabelOutsideLimits`] for a label outside the increment box (beyond a relative
/// 1e-6); network and training errors.
///
/// # Example
/// Fitting a small network to 200 labelled samples of a 3-DOF vehicle (features
/// [nu(k-1), e(k-1), e(k), nu(k)], 12 numbers; here a proportional teacher dnu = 0.1 e(k)
/// saturated at the increment limits, as the LMPC's labels are):
/// ```
/// use dual_loop::training::{DaggerSettings, fit_outer_dnn};
/// use nalgebra::Vector3;
/// use nn_infer::train::{Dataset, TrainSettings};
/// let limit = Vector3::new(0.05, 0.05, 0.02);          // |dnu| <= limit, per DOF
/// let (mut xs, mut ys) = (Vec::new(), Vec::new());
/// let mut rng = control_core::rng::SplitMix64::new(5);
/// for _ in 0..200 {
///     let f: Vec<f64> = (0..12).map(|_| rng.normal()).collect();
///     ys.extend(f[6..9].iter().zip(&limit).map(|(e, l)| (0.1 * e).clamp(-l, *l)));
///     xs.extend(f);
/// }
/// let data = Dataset::new(xs, ys, 12, 3)?;
/// let settings = DaggerSettings {
///     hidden_width: 16,
///     hidden_layers: 2,
///     train: TrainSettings { epochs: 40, ..DaggerSettings::default().train },
///     ..Default::default()
/// };
/// let (mut mlp, report) = fit_outer_dnn(&data, &settings, &limit)?;
/// assert!(report.train_loss.last() < report.train_loss.first()); // it learned
/// let mut out = [0.0; 3];
/// mlp.forward(&[3.0; 12], &mut out)?;               // a large error: the clip holds
/// assert!(out.iter().zip(limit.iter()).all(|(o, l)| o.abs() <= *l + 1e-12));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn fit_outer_dnn<const N: usize>(
    data: &Dataset,
    settings: &DaggerSettings,
    increment_limit: &SVector<f64, N>,
) -> Result<(Mlp, TrainReport), Error> {
    fit_outer_dnn_observed(data, settings, increment_limit, &mut |_| {})
}

/// [`fit_outer_dnn`] with a per-epoch observer (`on_epoch` sees every epoch's losses).
///
/// # Errors
/// As [`fit_outer_dnn`].
///
/// ```
/// # use dual_loop::{DualLoopDesign, DualLoopSettings, HelixSampler};
/// # use rov_alloc::ThrusterLayout;
/// # use rov_model::Rov5Dof;
/// # let design = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), DualLoopSettings::paper())?;
/// # let missions = HelixSampler { samples: 6, ..Default::default() }.missions(design.vehicle(), 2, 1); // 2 short helices
/// use dual_loop::training::{DaggerSettings, fit_outer_dnn_observed, generate_dataset};
/// use nn_infer::train::TrainSettings;
/// let data = generate_dataset(&design, &missions, 1, None)?;
/// let settings = DaggerSettings {
///     hidden_width: 8,
///     hidden_layers: 2,
///     train: TrainSettings { epochs: 5, validation_fraction: 0.0, ..DaggerSettings::default().train },
///     ..Default::default()
/// };
/// let mut epochs = Vec::new();
/// let (_mlp, report) = fit_outer_dnn_observed(&data, &settings, &design.settings().increment_limit, &mut |p| {
///     epochs.push(p.epoch)                             // a progress bar would tick here
/// })?;
/// assert_eq!(epochs.len(), report.train_loss.len());
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn fit_outer_dnn_observed<const N: usize>(
    data: &Dataset,
    settings: &DaggerSettings,
    increment_limit: &SVector<f64, N>,
    on_epoch: &mut dyn FnMut(&EpochProgress),
) -> Result<(Mlp, TrainReport), Error> {
    fit_network(
        data,
        settings.hidden_width,
        settings.hidden_layers,
        settings.init_seed,
        &settings.train,
        increment_limit,
        on_epoch,
    )
}

/// Trains a 4N -> `width` x `layers` (ReLU) -> N network on `data` and clips its output to
/// the teacher's increment box (six positional arguments; [`fit_outer_dnn`] takes them
/// from [`DaggerSettings`]).
///
/// # Errors
/// As [`fit_outer_dnn`].
#[deprecated(
    since = "0.1.0",
    note = "use `fit_outer_dnn(data, &DaggerSettings { hidden_width, hidden_layers, init_seed, train, .. }, increment_limit)`"
)]
pub fn train_network<const N: usize>(
    data: &Dataset,
    width: usize,
    layers: usize,
    init_seed: u64,
    settings: &TrainSettings,
    increment_limit: &SVector<f64, N>,
) -> Result<(Mlp, TrainReport), Error> {
    fit_network(
        data,
        width,
        layers,
        init_seed,
        settings,
        increment_limit,
        &mut |_| {},
    )
}

/// [`train_network`] with a per-epoch observer (seven positional arguments;
/// [`fit_outer_dnn_observed`] takes them from [`DaggerSettings`]).
///
/// # Errors
/// As [`fit_outer_dnn`].
#[deprecated(
    since = "0.1.0",
    note = "use `fit_outer_dnn_observed(data, &DaggerSettings { .. }, increment_limit, on_epoch)`"
)]
#[allow(clippy::too_many_arguments)]
pub fn train_network_observed<const N: usize>(
    data: &Dataset,
    width: usize,
    layers: usize,
    init_seed: u64,
    settings: &TrainSettings,
    increment_limit: &SVector<f64, N>,
    on_epoch: &mut dyn FnMut(&EpochProgress),
) -> Result<(Mlp, TrainReport), Error> {
    fit_network(
        data,
        width,
        layers,
        init_seed,
        settings,
        increment_limit,
        on_epoch,
    )
}

// The one fit behind the public forms.
#[allow(clippy::too_many_arguments)]
fn fit_network<const N: usize>(
    data: &Dataset,
    width: usize,
    layers: usize,
    init_seed: u64,
    settings: &TrainSettings,
    increment_limit: &SVector<f64, N>,
    on_epoch: &mut dyn FnMut(&EpochProgress),
) -> Result<(Mlp, TrainReport), Error> {
    if data.input_dim != 4 * N {
        return Err(Error::Size {
            what: "outer DNN data inputs (4 N)",
            expected: 4 * N,
            got: data.input_dim,
        });
    }
    if data.target_dim != N {
        return Err(Error::Size {
            what: "outer DNN data targets (N)",
            expected: N,
            got: data.target_dim,
        });
    }
    // A label outside the box would also skew the normalisation the fit learns (one
    // label of 1.5e9 once made every other one zero in normalised units).
    for (row, label) in data.targets.chunks_exact(N).enumerate() {
        for (dof, (&value, &limit)) in label.iter().zip(increment_limit.iter()).enumerate() {
            // Written so that a NaN label is outside too.
            let inside = value.abs() <= limit * (1.0 + 1e-6);
            if !inside {
                return Err(Error::LabelOutsideLimits {
                    row,
                    dof,
                    value,
                    limit,
                });
            }
        }
    }
    let mut widths = vec![4 * N];
    widths.extend(std::iter::repeat_n(width, layers));
    widths.push(N);
    let mut mlp = Mlp::random(&widths, Activation::Relu, Activation::Identity, init_seed)?;
    let report = train_observed(&mut mlp, data, settings, on_epoch)?;
    let mlp = mlp.with_output_clip(Bounds {
        lower: increment_limit.iter().map(|v| -v).collect(),
        upper: increment_limit.iter().copied().collect(),
    })?;
    Ok((mlp, report))
}

/// The whole pipeline: imitation data from the LMPC teacher on `missions`, then
/// `settings.rounds` DAgger rounds (fit, let the student drive, let the teacher label,
/// add), then the final fit.
///
/// # Errors
/// Data generation and training errors.
///
/// # Example
/// A small run (two short missions, a narrow network, a few epochs) to show the calls; the
/// paper's network is `DaggerSettings::default()` on a few dozen missions.
/// ```
/// use dual_loop::training::{DaggerSettings, train_outer_dnn};
/// use dual_loop::{DualLoopDesign, DualLoopSettings, HelixSampler, Outer};
/// use nn_infer::train::TrainSettings;
/// use rov_alloc::ThrusterLayout;
/// use rov_model::Rov5Dof;
/// let design = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), DualLoopSettings::paper())?;
/// let missions = HelixSampler { samples: 20, ..Default::default() }.missions(design.vehicle(), 2, 1);
/// let settings = DaggerSettings {
///     hidden_width: 8, hidden_layers: 2, rounds: 1,
///     train: TrainSettings { epochs: 3, ..DaggerSettings::default().train },
///     ..Default::default()
/// };
/// let (mlp, report) = train_outer_dnn(&design, &missions, &settings)?;
/// assert_eq!((mlp.inputs(), mlp.outputs()), (20, 5));
/// assert_eq!(report.samples, 2 * 20 + report.round_samples[0]);
/// let _dnn_enmpc = design.enmpc_loop(Outer::dnn(mlp))?;
/// # Ok::<(), dual_loop::Error>(())
/// ```
pub fn train_outer_dnn<Mi, V, const N: usize, const NX: usize, const M: usize>(
    design: &DualLoopDesign<V, N, NX, M>,
    missions: &[Mi],
    settings: &DaggerSettings,
) -> Result<(Mlp, DaggerReport), Error>
where
    Mi: Mission<N> + Sync,
    V: FossenModel<N> + Clone + Send + Sync,
    Const<N>: StateSize<NX>,
{
    train_outer_dnn_observed(design, missions, settings, &mut |_| {})
}

/// Where [`train_outer_dnn_observed`] is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DaggerProgress {
    /// Teacher data of a round collected (round 0 = plain imitation).
    Data {
        /// The round.
        round: usize,
        /// Rounds after the imitation data.
        rounds: usize,
        /// Samples in the data set now.
        samples: usize,
    },
    /// An epoch of a fit finished (fit `rounds` is the final one).
    Epoch {
        /// Which fit (0..=rounds).
        fit: usize,
        /// The epoch's losses.
        progress: EpochProgress,
    },
}

/// [`train_outer_dnn`] with an observer of the data rounds and of every epoch (progress
/// bars in the examples; the library prints nothing itself).
///
/// # Errors
/// As [`train_outer_dnn`].
///
/// ```
/// use dual_loop::training::{DaggerProgress, DaggerSettings, train_outer_dnn_observed};
/// use dual_loop::{DualLoopDesign, DualLoopSettings, HelixSampler};
/// use nn_infer::train::TrainSettings;
/// use rov_alloc::ThrusterLayout;
/// use rov_model::Rov5Dof;
/// let design = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), DualLoopSettings::paper())?;
/// let missions = HelixSampler { samples: 6, ..Default::default() }.missions(design.vehicle(), 2, 1);
/// let settings = DaggerSettings {
///     hidden_width: 8, hidden_layers: 2, rounds: 1,
///     train: TrainSettings { epochs: 2, ..DaggerSettings::default().train },
///     ..Default::default()
/// };
/// let (mut rounds, mut epochs) = (0, 0);
/// train_outer_dnn_observed(&design, &missions, &settings, &mut |p| match p {
///     DaggerProgress::Data { .. } => rounds += 1,      // imitation data, then each DAgger round
///     DaggerProgress::Epoch { .. } => epochs += 1,
/// })?;
/// assert_eq!(rounds, 2);
/// assert!(epochs >= 2);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn train_outer_dnn_observed<Mi, V, const N: usize, const NX: usize, const M: usize>(
    design: &DualLoopDesign<V, N, NX, M>,
    missions: &[Mi],
    settings: &DaggerSettings,
    observer: &mut dyn FnMut(DaggerProgress),
) -> Result<(Mlp, DaggerReport), Error>
where
    Mi: Mission<N> + Sync,
    V: FossenModel<N> + Clone + Send + Sync,
    Const<N>: StateSize<NX>,
{
    let limit = design.settings().increment_limit;
    let rounds = settings.rounds;
    let fit = |data: &Dataset, fit: usize, observer: &mut dyn FnMut(DaggerProgress)| {
        fit_outer_dnn_observed(data, settings, &limit, &mut |p| {
            observer(DaggerProgress::Epoch { fit, progress: *p })
        })
    };
    let max_share = checked_share(settings)?;
    let check = |round: usize, counts: &DataRound| check_round(round, counts, max_share);
    let (mut data, counts) = generate_dataset_counted(design, missions, settings.threads, None)?;
    check(0, &counts)?;
    let mut round_counts = vec![counts];
    observer(DaggerProgress::Data {
        round: 0,
        rounds,
        samples: data.len(),
    });
    let mut round_samples = Vec::with_capacity(rounds);
    for round in 0..rounds {
        let (student, _) = fit(&data, round, observer)?;
        let (extra, counts) =
            generate_dataset_counted(design, missions, settings.threads, Some(&student))?;
        check(round + 1, &teacher_only(round + 1, &counts))?;
        round_counts.push(counts);
        round_samples.push(extra.len());
        data.inputs.extend(extra.inputs);
        data.targets.extend(extra.targets);
        observer(DaggerProgress::Data {
            round: round + 1,
            rounds,
            samples: data.len(),
        });
    }
    let (mlp, train) = fit(&data, rounds, observer)?;
    Ok((
        mlp,
        DaggerReport {
            samples: data.len(),
            round_samples,
            rounds: round_counts,
            train,
        },
    ))
}

/// `settings.max_teacher_failure_share`, checked to be a share.
fn checked_share(settings: &DaggerSettings) -> Result<f64, Error> {
    let max_share = settings.max_teacher_failure_share;
    if !(0.0..=1.0).contains(&max_share) {
        return Err(Error::InvalidSetting {
            field: "max_teacher_failure_share",
            value: max_share,
            reason: "must be in [0, 1] (a share of a round's samples)",
        });
    }
    Ok(max_share)
}

/// Refuses a data round whose teacher (or loop) failed on more than `max_share` of its
/// samples, or that labelled nothing.
fn check_round(round: usize, counts: &DataRound, max_share: f64) -> Result<(), Error> {
    if counts.failure_share() > max_share || counts.labelled == 0 {
        return Err(Error::TeacherFailed {
            round,
            failures: counts.teacher_failures + counts.loop_failures,
            samples: counts.samples,
            max_share,
            first: counts
                .first_failure
                .clone()
                .unwrap_or_else(|| "no sample was labelled".into()),
        });
    }
    Ok(())
}

/// A DAgger round's counts as the round check sees them: in the rounds after the first
/// a student may fail where the teacher would not (that is what DAgger corrects), so only
/// the teacher's own failures count.
fn teacher_only(round: usize, counts: &DataRound) -> DataRound {
    if round == 0 {
        counts.clone()
    } else {
        DataRound {
            loop_failures: 0,
            ..counts.clone()
        }
    }
}

/// One mission of [`compare_with_teacher`].
#[derive(Debug, Clone, PartialEq)]
pub struct TeacherComparison<const N: usize> {
    /// Mission name.
    pub mission: String,
    /// Wall-clock time of every LMPC solve, s.
    pub lmpc_time: Vec<f64>,
    /// Wall-clock time of every DNN forward pass, s.
    pub dnn_time: Vec<f64>,
    /// (LMPC output, DNN output) per sample.
    pub outputs: Vec<([f64; N], [f64; N])>,
}

/// The paper's Sec. 3.1.2 comparison: on each mission the LMPC drives and labels, and
/// `dnn` is evaluated on the same inputs; both are timed. Runs on one thread so that the
/// timings are not disturbed.
///
/// # Errors
/// Setup or run errors.
pub fn compare_with_teacher<Mi, V, const N: usize, const NX: usize, const M: usize>(
    design: &DualLoopDesign<V, N, NX, M>,
    dnn: &Mlp,
    missions: &[Mi],
) -> Result<Vec<TeacherComparison<N>>, Error>
where
    Mi: Mission<N>,
    V: FossenModel<N> + Clone,
    Const<N>: StateSize<NX>,
{
    let mut out = Vec::with_capacity(missions.len());
    for mission in missions {
        let (mut rec, _) = record(
            mission,
            design,
            recorder(design, None, Some((dnn, mission.name())))?,
        )?;
        if let Some(sh) = rec.shadow.take() {
            out.push(sh.comparison);
        }
    }
    Ok(out)
}

/// [`generate_dataset_counted`] on one shard of `missions` (the block
/// [`Shard::range`] gives; five positional arguments, `generate_dataset_counted(design,
/// shard.of(missions), threads, student)` is the same): the data a Slurm array task or a Kubernetes pod makes of its
/// part of a data round. Concatenated in shard order (what [`merge_dataset_shards`]
/// does), the shards' data sets and counts are exactly those of one process on all the
/// missions: each mission's samples depend on that mission alone.
///
/// # Errors
/// As [`generate_dataset`].
///
/// # Example
/// Three shards of four short missions, merged, against one process:
/// ```
/// use dual_loop::shard::Shard;
/// use dual_loop::training::generate_dataset_counted;
/// use dual_loop::{DualLoopDesign, DualLoopSettings, HelixSampler};
/// use rov_alloc::ThrusterLayout;
/// use rov_model::Rov5Dof;
/// let design = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), DualLoopSettings::paper())?;
/// let missions = HelixSampler { samples: 6, ..Default::default() }.missions(design.vehicle(), 4, 1);
/// let (whole, counts) = generate_dataset_counted(&design, &missions, 1, None)?;
/// let mut inputs = Vec::new();
/// let mut samples = 0;
/// for k in 1..=3 {
///     let (part, c) = generate_dataset_counted(&design, Shard::new(k, 3)?.of(&missions), 1, None)?;
///     inputs.extend(part.inputs);
///     samples += c.samples;
/// }
/// assert_eq!(inputs, whole.inputs);
/// assert_eq!(samples, counts.samples);
/// # Ok::<(), dual_loop::Error>(())
/// ```
#[deprecated(
    since = "0.1.0",
    note = "use `generate_dataset_counted(&design, shard.of(&missions), threads, student)`"
)]
pub fn generate_dataset_shard<Mi, V, const N: usize, const NX: usize, const M: usize>(
    design: &DualLoopDesign<V, N, NX, M>,
    missions: &[Mi],
    shard: Shard,
    threads: usize,
    student: Option<&Mlp>,
) -> Result<(Dataset, DataRound), Error>
where
    Mi: Mission<N> + Sync,
    V: FossenModel<N> + Clone + Send + Sync,
    Const<N>: StateSize<NX>,
{
    // More shards than missions gives an empty block: an empty, valid data set.
    generate_dataset_counted(
        design,
        &missions[shard.range(missions.len())],
        threads,
        student,
    )
}

/// What a shard file says about its place in a job ([`write_shard_file`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ShardHeader {
    /// Which shard of the job.
    pub shard: Shard,
    /// The job's settings fingerprint ([`Fingerprint`] of what makes two jobs differ).
    pub fingerprint: u64,
    /// The job's missions in all (the shard ran its [`Shard::range`] of them).
    pub total_missions: usize,
}

/// Writes one shard's data set and counts (six positional arguments; [`write_shard_file`]
/// names the shard, fingerprint and mission count in a [`ShardHeader`]).
///
/// # Errors
/// As [`write_shard_file`].
#[deprecated(
    since = "0.1.0",
    note = "use `write_shard_file(path, &ShardHeader { shard, fingerprint, total_missions }, data, counts)`"
)]
pub fn write_dataset_shard(
    path: &std::path::Path,
    shard: Shard,
    fingerprint: u64,
    total_missions: usize,
    data: &Dataset,
    counts: &DataRound,
) -> Result<(), Error> {
    write_shard_file(
        path,
        &ShardHeader {
            shard,
            fingerprint,
            total_missions,
        },
        data,
        counts,
    )
}

/// One shard's data as read from its file ([`read_dataset_shard`]).
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetShard {
    /// Which shard of the job.
    pub shard: Shard,
    /// The job's settings fingerprint (the caller's, see [`write_shard_file`]).
    pub fingerprint: u64,
    /// The missions this shard ran (indices into the job's missions).
    pub missions: std::ops::Range<usize>,
    /// The job's missions in all.
    pub total_missions: usize,
    /// The samples.
    pub data: Dataset,
    /// The shard's counts.
    pub counts: DataRound,
}

const DATASET_MAGIC: &str = "rov-control dataset shard 1";
/// A shard file's header is a few hundred bytes; 64 KiB leaves room for a long message.
const DATASET_HEADER_LIMIT: usize = 64 * 1024;

/// Escapes a message onto one header line (`\` and line breaks).
fn escape_line(s: &str) -> String {
    s.replace('\\', "\\\\")
        .replace('\n', "\\n")
        .replace('\r', "\\r")
}

fn unescape_line(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    let mut it = s.chars();
    while let Some(c) = it.next() {
        if c == '\\' {
            match it.next() {
                Some('n') => out.push('\n'),
                Some('r') => out.push('\r'),
                Some(o) => out.push(o),
                None => out.push('\\'),
            }
        } else {
            out.push(c);
        }
    }
    out
}

/// Writes one shard's data set and counts to `path` under `header` (which shard, the
/// job's fingerprint, its missions in all), atomically ([`AtomicFile`]): a text
/// header (shard, `fingerprint`, missions, widths, counts, a checksum of the data) and
/// the values as little-endian f64, exact. The fingerprint identifies the job: build it
/// with [`Fingerprint`] from whatever makes two jobs differ (the design's settings, the
/// missions, the student's weights, the round); a merge refuses shards whose fingerprints
/// differ. The file name is the caller's; [`merge_dataset_shards`] takes every file of a
/// folder that starts with a prefix and ends in `.bin`, e.g. `round0-shard-0003-of-0008.bin`
/// from `format!("round0-{}.bin", shard.file_stem())`.
///
/// # Errors
/// [`Error::Size`] if the data's widths disagree with its buffers; [`Error::Shard`] for
/// a file that cannot be written.
///
/// ```
/// use dual_loop::shard::{Fingerprint, Shard};
/// use dual_loop::training::{DataRound, ShardHeader, read_dataset_shard, write_shard_file};
/// use nn_infer::train::Dataset;
/// let data = Dataset::new(vec![1.0, 2.0, 3.0, 4.0], vec![0.5, 0.25], 2, 1)?; // 2 rows
/// let counts = DataRound { samples: 2, labelled: 2, ..Default::default() };
/// let header = ShardHeader { shard: Shard::new(2, 4)?, fingerprint: Fingerprint::new().u64(1).finish(), total_missions: 8 };
/// let path = std::env::temp_dir().join(format!("shard-doc-{}.bin", std::process::id()));
/// write_shard_file(&path, &header, &data, &counts)?;
/// let back = read_dataset_shard(&path)?;
/// assert_eq!((back.shard, back.missions.clone(), back.data), (header.shard, 2..4, data));
/// std::fs::remove_file(&path)?;
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn write_shard_file(
    path: &std::path::Path,
    header: &ShardHeader,
    data: &Dataset,
    counts: &DataRound,
) -> Result<(), Error> {
    let ShardHeader {
        shard,
        fingerprint,
        total_missions,
    } = *header;
    let rows = data.len();
    if data.inputs.len() != rows * data.input_dim || data.targets.len() != rows * data.target_dim {
        return Err(Error::Size {
            what: "data set targets (rows x target width)",
            expected: rows * data.target_dim,
            got: data.targets.len(),
        });
    }
    let range = shard.range(total_missions);
    let body = Fingerprint::new()
        .f64s(&data.inputs)
        .f64s(&data.targets)
        .finish();
    let header = format!(
        "{DATASET_MAGIC}\nshard {shard}\nfingerprint {fingerprint:016x}\nmissions {}..{} of {total_missions}\n\
         input_dim {}\ntarget_dim {}\nrows {rows}\nsamples {}\nlabelled {}\nteacher_failures {}\n\
         relaxed_labels {}\nloop_failures {}\nfirst_failure {}\ndata_checksum {body:016x}\nend\n",
        range.start,
        range.end,
        data.input_dim,
        data.target_dim,
        counts.samples,
        counts.labelled,
        counts.teacher_failures,
        counts.relaxed_labels,
        counts.loop_failures,
        counts
            .first_failure
            .as_deref()
            .map_or_else(|| "-".to_string(), |m| format!("+{}", escape_line(m))),
    );
    let mut f = AtomicFile::create(path)?;
    f.write(header.as_bytes())?;
    let mut buf = Vec::with_capacity(8 * 1024);
    for v in data.inputs.iter().chain(&data.targets) {
        buf.extend_from_slice(&v.to_le_bytes());
        if buf.len() >= 8 * 1024 {
            f.write(&buf)?;
            buf.clear();
        }
    }
    f.write(&buf)?;
    f.commit()?;
    Ok(())
}

/// Reads a file written by [`write_shard_file`], checking its header, its length and
/// its data checksum.
///
/// # Errors
/// [`Error::Shard`] ([`ShardError::Corrupt`]) for a file that is not a complete shard file
/// (another format, truncated, edited), [`ShardError::Io`] if it cannot be read;
/// [`Error::Network`] for non-finite values.
pub fn read_dataset_shard(path: &std::path::Path) -> Result<DatasetShard, Error> {
    let file = path.display().to_string();
    let corrupt = |reason: String| {
        Error::Shard(ShardError::Corrupt {
            file: file.clone(),
            reason,
        })
    };
    let bytes = std::fs::read(path).map_err(|e| {
        Error::Shard(ShardError::Io {
            path: file.clone(),
            message: e.to_string(),
        })
    })?;
    let head_end = bytes
        .windows(5)
        .take(DATASET_HEADER_LIMIT)
        .position(|w| w == b"\nend\n")
        .ok_or_else(|| corrupt("no header (not a dataset shard file, or truncated)".into()))?
        + 5;
    let header = std::str::from_utf8(&bytes[..head_end])
        .map_err(|_| corrupt("header is not UTF-8".into()))?;
    let mut lines = header.lines().peekable();
    if lines.next() != Some(DATASET_MAGIC) {
        return Err(corrupt(format!("first line is not `{DATASET_MAGIC}`")));
    }
    // A field with a default may be missing (a line added to the format later): the
    // default is taken and the line is left for the next field.
    let mut field = |name: &str, default: Option<&str>| -> Result<String, Error> {
        let line = *lines
            .peek()
            .ok_or_else(|| corrupt(format!("header ends before `{name}`")))?;
        match (
            line.strip_prefix(name).and_then(|r| r.strip_prefix(' ')),
            default,
        ) {
            (Some(v), _) => {
                lines.next();
                Ok(v.to_string())
            }
            (None, Some(d)) => Ok(d.to_string()),
            (None, None) => Err(corrupt(format!("expected `{name} ...`, found `{line}`"))),
        }
    };
    let int = |name: &str, v: &str| -> Result<usize, Error> {
        v.parse()
            .map_err(|_| corrupt(format!("`{name}` is not an integer: `{v}`")))
    };
    let shard = Shard::parse(&field("shard", None)?).map_err(|e| corrupt(e.to_string()))?;
    let fp = field("fingerprint", None)?;
    let fingerprint =
        u64::from_str_radix(&fp, 16).map_err(|_| corrupt(format!("fingerprint `{fp}`")))?;
    let m = field("missions", None)?;
    let (range, total) = m
        .split_once(" of ")
        .and_then(|(r, t)| {
            let (a, b) = r.split_once("..")?;
            Some((
                a.parse::<usize>().ok()?..b.parse::<usize>().ok()?,
                t.parse::<usize>().ok()?,
            ))
        })
        .ok_or_else(|| corrupt(format!("missions `{m}`")))?;
    if shard.range(total) != range {
        return Err(corrupt(format!(
            "missions {range:?} are not shard {shard}'s block of {total}"
        )));
    }
    let v = field("input_dim", None)?;
    let input_dim = int("input_dim", &v)?;
    let v = field("target_dim", None)?;
    let target_dim = int("target_dim", &v)?;
    let v = field("rows", None)?;
    let rows = int("rows", &v)?;
    let mut counts = DataRound::default();
    // `relaxed_labels` came with the soft teacher: a shard written before it relaxed
    // nothing.
    for (name, slot, default) in [
        ("samples", &mut counts.samples, None),
        ("labelled", &mut counts.labelled, None),
        ("teacher_failures", &mut counts.teacher_failures, None),
        ("relaxed_labels", &mut counts.relaxed_labels, Some("0")),
        ("loop_failures", &mut counts.loop_failures, None),
    ] {
        let v = field(name, default)?;
        *slot = int(name, &v)?;
    }
    let ff = field("first_failure", None)?;
    counts.first_failure = match ff.as_str() {
        "-" => None,
        s => Some(unescape_line(
            s.strip_prefix('+')
                .ok_or_else(|| corrupt(format!("first_failure `{s}`")))?,
        )),
    };
    let cs = field("data_checksum", None)?;
    let checksum =
        u64::from_str_radix(&cs, 16).map_err(|_| corrupt(format!("data_checksum `{cs}`")))?;
    let width = input_dim
        .checked_add(target_dim)
        .and_then(|w| w.checked_mul(rows))
        .and_then(|v| v.checked_mul(8))
        .ok_or_else(|| corrupt("rows x widths overflow".into()))?;
    let body = &bytes[head_end..];
    if body.len() != width {
        return Err(corrupt(format!(
            "{} data bytes, the header says {rows} rows of {} values ({width} bytes): truncated or edited",
            body.len(),
            input_dim + target_dim
        )));
    }
    let values: Vec<f64> = body
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8])))
        .collect();
    let (inputs, targets) = values.split_at(rows * input_dim);
    if Fingerprint::new().f64s(inputs).f64s(targets).finish() != checksum {
        return Err(corrupt(
            "data checksum does not match: edited or damaged".into(),
        ));
    }
    let data = Dataset::new(inputs.to_vec(), targets.to_vec(), input_dim, target_dim)?;
    Ok(DatasetShard {
        shard,
        fingerprint,
        missions: range,
        total_missions: total,
        data,
        counts,
    })
}

/// Reads every complete shard file in `dir` whose name starts with `prefix` and ends in
/// `.bin` (temporaries of killed shards are ignored), checks that they are the shards 1..N
/// of one job (one fingerprint, one count, each index once: [`check_complete_in`]) and
/// concatenates them in shard order: the data set and counts one process makes of all the
/// missions. Returns them with the shard count and the job's fingerprint.
///
/// # Errors
/// [`Error::Shard`] for missing, duplicate or mismatched shards (named by index), corrupt
/// files, or a folder that cannot be read; [`Error::Size`] for shards of different widths.
pub fn merge_dataset_shards(dir: &std::path::Path, prefix: &str) -> Result<MergedDataset, Error> {
    let entries = std::fs::read_dir(dir).map_err(|e| {
        Error::Shard(ShardError::Io {
            path: dir.display().to_string(),
            message: e.to_string(),
        })
    })?;
    let mut paths: Vec<std::path::PathBuf> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .map(|n| n.to_string_lossy())
                .is_some_and(|n| n.starts_with(prefix) && n.ends_with(".bin"))
        })
        .collect();
    paths.sort();
    let mut shards = Vec::with_capacity(paths.len());
    for p in &paths {
        shards.push(read_dataset_shard(p)?);
    }
    let found: Vec<(Shard, u64)> = shards.iter().map(|s| (s.shard, s.fingerprint)).collect();
    let names: Vec<String> = paths.iter().map(|p| p.display().to_string()).collect();
    let n = check_complete_in(
        &found,
        &names,
        &format!("{} (files {prefix}*.bin)", dir.display()),
    )?;
    shards.sort_by_key(|s| s.shard);
    let fp = shards[0].fingerprint;
    let (input_dim, target_dim) = (shards[0].data.input_dim, shards[0].data.target_dim);
    let total = shards[0].total_missions;
    let mut counts = DataRound::default();
    let mut inputs = Vec::new();
    let mut targets = Vec::new();
    for s in shards {
        if s.data.input_dim != input_dim || s.data.target_dim != target_dim {
            return Err(Error::Size {
                what: "shard data widths (inputs + targets)",
                expected: input_dim + target_dim,
                got: s.data.input_dim + s.data.target_dim,
            });
        }
        if s.total_missions != total {
            return Err(Error::Shard(ShardError::Mismatch {
                index: s.shard.index(),
                count: s.shard.count(),
                what: "mission count",
                expected: total.to_string(),
                found: s.total_missions.to_string(),
            }));
        }
        inputs.extend(s.data.inputs);
        targets.extend(s.data.targets);
        counts.add(s.counts);
    }
    Ok(MergedDataset {
        data: Dataset {
            inputs,
            targets,
            input_dim,
            target_dim,
        },
        counts,
        shards: n,
        fingerprint: fp,
    })
}

/// What [`merge_dataset_shards`] returns.
#[derive(Debug, Clone, PartialEq)]
pub struct MergedDataset {
    /// The shards' samples, in shard order.
    pub data: Dataset,
    /// Their counts, added in shard order.
    pub counts: DataRound,
    /// The job's shard count.
    pub shards: usize,
    /// The job's settings fingerprint (every shard's).
    pub fingerprint: u64,
}

/// The student that drives data round `round` of a sharded DAgger job in `dir`
/// (`student-round{round}.json`, written by [`dagger_merge`] of the round before).
pub fn dagger_student_path(dir: &std::path::Path, round: usize) -> std::path::PathBuf {
    dir.join(format!("student-round{round}.json"))
}

/// The student of `round` and its JSON text, or none for round 0.
fn dagger_student(dir: &std::path::Path, round: usize) -> Result<Option<(Mlp, String)>, Error> {
    if round == 0 {
        return Ok(None);
    }
    let path = dagger_student_path(dir, round);
    let text = control_core::files::read_text_bounded(&path, 1 << 28).map_err(|e| {
        Error::Shard(ShardError::Io {
            path: path.display().to_string(),
            message: format!(
                "{e}: the student of round {round} is written by the merge of round {}",
                round - 1
            ),
        })
    })?;
    Ok(Some((Mlp::from_json(&text)?, text)))
}

/// The fingerprint of a round's shards: the caller's job (the design and missions), the
/// number of missions, the round and the student that drove it (its JSON, which
/// round-trips every bit), and this crate's version.
fn dagger_round_fingerprint(job: u64, missions: usize, round: usize, student: Option<&str>) -> u64 {
    Fingerprint::new()
        .str("dual-loop DAgger data")
        .str(env!("CARGO_PKG_VERSION"))
        .u64(job)
        .u64(missions as u64)
        .u64(round as u64)
        .str(student.unwrap_or(""))
        .finish()
}

/// What [`dagger_data_shard`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct DaggerShard {
    /// The shard's file.
    pub path: std::path::PathBuf,
    /// Whether its complete file was already there (nothing was run).
    pub skipped: bool,
    /// The shard's counts.
    pub counts: DataRound,
}

/// One shard of one data round of [`train_outer_dnn`], run as its own process (a Slurm
/// array task, a Kubernetes pod): round 0 is the teacher's imitation data, round r >= 1 is
/// driven by the student [`dagger_merge`] of round r-1 wrote to `dir`. Writes
/// `dir/round{r}-shard-K-of-N.bin` atomically ([`write_shard_file`]); a complete file
/// of the same job is kept (`skipped`), so re-running a job resumes it. `job` is the
/// caller's [`Fingerprint`] of what the data depend on (the design and the missions);
/// the student and the round are added to it.
///
/// A job is: for r in 0..=rounds, every shard of round r, then `dagger_merge(r)`. The last
/// merge returns the network and report [`train_outer_dnn`] returns for the same design,
/// missions and settings, bit for bit (tested).
///
/// # Errors
/// A `round` beyond `settings.rounds` ([`Error::InvalidSetting`]); the student of the
/// round missing; a shard file of another job in its place ([`ShardError::Mismatch`]);
/// data generation and file errors.
#[allow(clippy::too_many_arguments)]
#[deprecated(
    since = "0.1.0",
    note = "use `DaggerJob { settings, dir, fingerprint: job }.data_shard(design, missions, round, shard)`"
)]
pub fn dagger_data_shard<Mi, V, const N: usize, const NX: usize, const M: usize>(
    design: &DualLoopDesign<V, N, NX, M>,
    missions: &[Mi],
    settings: &DaggerSettings,
    round: usize,
    shard: Shard,
    dir: &std::path::Path,
    job: u64,
) -> Result<DaggerShard, Error>
where
    Mi: Mission<N> + Sync,
    V: FossenModel<N> + Clone + Send + Sync,
    Const<N>: StateSize<NX>,
{
    DaggerJob {
        settings,
        dir,
        fingerprint: job,
    }
    .data_shard(design, missions, round, shard)
}

fn check_dagger_round(settings: &DaggerSettings, round: usize) -> Result<(), Error> {
    if round > settings.rounds {
        return Err(Error::InvalidSetting {
            field: "round",
            value: round as f64,
            reason: "beyond DaggerSettings::rounds (data rounds are 0..=rounds)",
        });
    }
    Ok(())
}

/// The data of rounds `0..=last` of a sharded DAgger job in `dir`, each round merged
/// ([`merge_dataset_shards`]: every shard once, one job) and checked as
/// [`train_outer_dnn`] checks it (the teacher's failure share), concatenated in round
/// order; with each round's counts and the samples each DAgger round added.
///
/// # Errors
/// Missing, duplicate or foreign shards (a round driven by another student than the one
/// in `dir` is foreign); [`Error::TeacherFailed`]; file errors.
#[deprecated(
    since = "0.1.0",
    note = "use `DaggerJob { settings, dir, fingerprint: job }.merged_data(missions, last)`"
)]
pub fn dagger_merged_data(
    dir: &std::path::Path,
    settings: &DaggerSettings,
    missions: usize,
    last: usize,
    job: u64,
) -> Result<(Dataset, Vec<DataRound>, Vec<usize>), Error> {
    DaggerJob {
        settings,
        dir,
        fingerprint: job,
    }
    .merged_data(missions, last)
}

/// What [`dagger_merge`] made.
#[derive(Debug, Clone, PartialEq)]
#[allow(clippy::large_enum_variant)]
pub enum DaggerStep {
    /// The student of the next round, written to `path` (run that round's shards next).
    Student {
        /// The round it drives.
        round: usize,
        /// Its file.
        path: std::path::PathBuf,
        /// Samples in the data it was fitted on.
        samples: usize,
    },
    /// The last round merged: the trained network and the report, as [`train_outer_dnn`]
    /// returns them.
    Trained {
        /// The network.
        mlp: Mlp,
        /// The report.
        report: DaggerReport,
    },
}

/// Merges data rounds `0..=round` of a sharded DAgger job ([`dagger_merged_data`]) and
/// fits: below `settings.rounds` the student of round `round + 1` (written to `dir`,
/// [`dagger_student_path`]), at `settings.rounds` the final network, returned with its
/// [`DaggerReport`]. The fits are [`train_outer_dnn`]'s.
///
/// # Errors
/// As [`dagger_merged_data`]; training errors; the student cannot be written.
#[deprecated(
    since = "0.1.0",
    note = "use `DaggerJob { settings, dir, fingerprint: job }.merge(design, missions, round)`"
)]
pub fn dagger_merge<V, const N: usize, const NX: usize, const M: usize>(
    design: &DualLoopDesign<V, N, NX, M>,
    settings: &DaggerSettings,
    missions: usize,
    round: usize,
    dir: &std::path::Path,
    job: u64,
) -> Result<DaggerStep, Error>
where
    V: FossenModel<N> + Clone,
    Const<N>: StateSize<NX>,
{
    DaggerJob {
        settings,
        dir,
        fingerprint: job,
    }
    .merge(design, missions, round)
}

/// A sharded DAgger job of [`train_outer_dnn`]: its settings, the folder its shard files
/// and students live in, and `fingerprint`, the caller's [`Fingerprint`] of what the data
/// depend on (the design and the missions; the student and the round are added to it).
///
/// A job is: for r in 0..=rounds, every shard of round r ([`DaggerJob::data_shard`], one
/// process each), then [`DaggerJob::merge`] of round r. The last merge returns the network
/// and report [`train_outer_dnn`] returns for the same design, missions and settings, bit
/// for bit (tested).
///
/// # Example
/// Two shards per round, one DAgger round, a small network, in a temporary folder:
/// ```
/// use dual_loop::shard::{Fingerprint, Shard};
/// use dual_loop::training::{DaggerJob, DaggerSettings, DaggerStep};
/// use dual_loop::{DualLoopDesign, DualLoopSettings, HelixSampler};
/// use nn_infer::train::TrainSettings;
/// use rov_alloc::ThrusterLayout;
/// use rov_model::Rov5Dof;
/// let design = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), DualLoopSettings::paper())?;
/// let missions = HelixSampler { samples: 6, ..Default::default() }.missions(design.vehicle(), 2, 1);
/// let settings = DaggerSettings {
///     hidden_width: 8,
///     hidden_layers: 2,
///     rounds: 1,
///     train: TrainSettings { epochs: 3, ..DaggerSettings::default().train },
///     ..Default::default()
/// };
/// let dir = std::env::temp_dir().join(format!("dagger-job-doc-{}", std::process::id()));
/// std::fs::create_dir_all(&dir)?;
/// let job = DaggerJob { settings: &settings, dir: &dir, fingerprint: Fingerprint::new().u64(7).finish() };
/// let mut last = None;
/// for round in 0..=settings.rounds {
///     for k in 1..=2 {
///         job.data_shard(&design, &missions, round, Shard::new(k, 2)?)?; // one process each
///     }
///     last = Some(job.merge(&design, missions.len(), round)?);
/// }
/// assert!(matches!(last, Some(DaggerStep::Trained { .. })));
/// std::fs::remove_dir_all(&dir)?;
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, Copy)]
pub struct DaggerJob<'a> {
    /// The pipeline's settings (rounds, network, optimiser, failure share, threads).
    pub settings: &'a DaggerSettings,
    /// The folder of the job's shard files and students.
    pub dir: &'a std::path::Path,
    /// The caller's fingerprint of what the data depend on.
    pub fingerprint: u64,
}

impl DaggerJob<'_> {
    /// One shard of one data round, run as its own process (a Slurm array task, a
    /// Kubernetes pod): round 0 is the teacher's imitation data, round r >= 1 is driven by
    /// the student [`DaggerJob::merge`] of round r-1 wrote to the job's folder. Writes
    /// `dir/round{r}-shard-K-of-N.bin` atomically ([`write_shard_file`]); a complete file
    /// of the same job is kept (`skipped`), so re-running a job resumes it.
    ///
    /// # Errors
    /// A `round` beyond `settings.rounds` ([`Error::InvalidSetting`]); the student of the
    /// round missing; a shard file of another job in its place ([`ShardError::Mismatch`]);
    /// data generation and file errors.
    ///
    /// ```
    /// use dual_loop::shard::{Fingerprint, Shard};
    /// use dual_loop::training::{DaggerJob, DaggerSettings};
    /// use dual_loop::{DualLoopDesign, DualLoopSettings, HelixSampler};
    /// use rov_alloc::ThrusterLayout;
    /// use rov_model::Rov5Dof;
    /// let design = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), DualLoopSettings::paper())?;
    /// let missions = HelixSampler { samples: 4, ..Default::default() }.missions(design.vehicle(), 2, 1);
    /// let dir = std::env::temp_dir().join(format!("dagger-shard-doc-{}", std::process::id()));
    /// std::fs::create_dir_all(&dir)?;
    /// let settings = DaggerSettings::default();
    /// let job = DaggerJob { settings: &settings, dir: &dir, fingerprint: Fingerprint::new().u64(3).finish() };
    /// let first = job.data_shard(&design, &missions, 0, Shard::new(1, 2)?)?; // round 0, shard 1 of 2
    /// assert!(!first.skipped && first.path.exists());
    /// assert!(job.data_shard(&design, &missions, 0, Shard::new(1, 2)?)?.skipped); // resumed, not re-run
    /// std::fs::remove_dir_all(&dir)?;
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn data_shard<Mi, V, const N: usize, const NX: usize, const M: usize>(
        &self,
        design: &DualLoopDesign<V, N, NX, M>,
        missions: &[Mi],
        round: usize,
        shard: Shard,
    ) -> Result<DaggerShard, Error>
    where
        Mi: Mission<N> + Sync,
        V: FossenModel<N> + Clone + Send + Sync,
        Const<N>: StateSize<NX>,
    {
        let (settings, dir, job) = (self.settings, self.dir, self.fingerprint);
        check_dagger_round(settings, round)?;
        let student = dagger_student(dir, round)?;
        let fp = dagger_round_fingerprint(
            job,
            missions.len(),
            round,
            student.as_ref().map(|(_, j)| j.as_str()),
        );
        let stem = format!("round{round}-{}", shard.file_stem());
        let path = dir.join(format!("{stem}.bin"));
        if path.exists() {
            match read_dataset_shard(&path) {
                Ok(done) if done.fingerprint == fp && done.shard == shard => {
                    return Ok(DaggerShard {
                        path,
                        skipped: true,
                        counts: done.counts,
                    });
                }
                Ok(done) if done.fingerprint != fp => {
                    return Err(Error::Shard(ShardError::Mismatch {
                        index: shard.index(),
                        count: shard.count(),
                        what: "settings fingerprint",
                        expected: format!("{fp:016x} (this job)"),
                        found: format!("{:016x} in {}", done.fingerprint, path.display()),
                    }));
                }
                // Damaged: made again.
                _ => {}
            }
        }
        crate::shard::remove_stale_temporaries(dir, &stem)?;
        let (data, counts) = generate_dataset_counted(
            design,
            shard.of(missions),
            settings.threads,
            student.as_ref().map(|(m, _)| m),
        )?;
        let header = ShardHeader {
            shard,
            fingerprint: fp,
            total_missions: missions.len(),
        };
        write_shard_file(&path, &header, &data, &counts)?;
        Ok(DaggerShard {
            path,
            skipped: false,
            counts,
        })
    }

    /// The data of rounds `0..=last` of the job, each round merged
    /// ([`merge_dataset_shards`]: every shard once, one job) and checked as
    /// [`train_outer_dnn`] checks it (the teacher's failure share), concatenated in round
    /// order; with each round's counts and the samples each DAgger round added. `missions`
    /// is the job's mission count.
    ///
    /// # Errors
    /// Missing, duplicate or foreign shards (a round driven by another student than the
    /// one in the folder is foreign); [`Error::TeacherFailed`]; file errors.
    pub fn merged_data(
        &self,
        missions: usize,
        last: usize,
    ) -> Result<(Dataset, Vec<DataRound>, Vec<usize>), Error> {
        let (settings, dir, job) = (self.settings, self.dir, self.fingerprint);
        check_dagger_round(settings, last)?;
        let max_share = checked_share(settings)?;
        let mut data: Option<Dataset> = None;
        let mut rounds = Vec::with_capacity(last + 1);
        let mut round_samples = Vec::with_capacity(last);
        for round in 0..=last {
            let merged = merge_dataset_shards(dir, &format!("round{round}-"))?;
            let student = dagger_student(dir, round)?;
            let expected = dagger_round_fingerprint(
                job,
                missions,
                round,
                student.as_ref().map(|(_, j)| j.as_str()),
            );
            if merged.fingerprint != expected {
                return Err(Error::Shard(ShardError::Mismatch {
                    index: 1,
                    count: merged.shards,
                    what: "settings fingerprint",
                    expected: format!("{expected:016x} (this job, round {round}'s student)"),
                    found: format!("{:016x}", merged.fingerprint),
                }));
            }
            check_round(round, &teacher_only(round, &merged.counts), max_share)?;
            if round > 0 {
                round_samples.push(merged.data.len());
            }
            rounds.push(merged.counts);
            data = Some(match data {
                None => merged.data,
                Some(mut d) => {
                    d.inputs.extend(merged.data.inputs);
                    d.targets.extend(merged.data.targets);
                    d
                }
            });
        }
        let data = data.ok_or(Error::Shard(ShardError::Empty(dir.display().to_string())))?;
        Ok((data, rounds, round_samples))
    }

    /// Merges data rounds `0..=round` of the job ([`DaggerJob::merged_data`]) and fits:
    /// below `settings.rounds` the student of round `round + 1` (written to the folder,
    /// [`dagger_student_path`]), at `settings.rounds` the final network, returned with its
    /// [`DaggerReport`]. The fits are [`train_outer_dnn`]'s.
    ///
    /// # Errors
    /// As [`DaggerJob::merged_data`]; training errors; the student cannot be written.
    pub fn merge<V, const N: usize, const NX: usize, const M: usize>(
        &self,
        design: &DualLoopDesign<V, N, NX, M>,
        missions: usize,
        round: usize,
    ) -> Result<DaggerStep, Error>
    where
        V: FossenModel<N> + Clone,
        Const<N>: StateSize<NX>,
    {
        let (settings, dir) = (self.settings, self.dir);
        let (data, rounds, round_samples) = self.merged_data(missions, round)?;
        let (mlp, train) = fit_outer_dnn(&data, settings, &design.settings().increment_limit)?;
        if round < settings.rounds {
            let path = dagger_student_path(dir, round + 1);
            let mut f = AtomicFile::create(&path)?;
            f.write(mlp.to_json().as_bytes())?;
            f.commit()?;
            return Ok(DaggerStep::Student {
                round: round + 1,
                path,
                samples: data.len(),
            });
        }
        Ok(DaggerStep::Trained {
            mlp,
            report: DaggerReport {
                samples: data.len(),
                round_samples,
                rounds,
                train,
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::Vector5;
    use rov_alloc::ThrusterLayout;
    use rov_model::Rov5Dof;

    fn design(teacher: Option<f64>) -> DualLoopDesign<Rov5Dof, 5, 10, 6> {
        let settings = DualLoopSettings {
            teacher_velocity_limit_penalty: teacher,
            ..DualLoopSettings::paper()
        };
        DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), settings).unwrap()
    }

    /// A student drove the yaw rate to 0.35 rad/s: the hard limit is 0.2 and one increment
    /// sheds at most 0.1, so the teacher's box is infeasible at this state.
    fn beyond_the_yaw_rate_limit(
        recorder: &mut Recorder<Rov5Dof, 5, 10>,
    ) -> Result<SVector<f64, 5>, Error> {
        let mut r = TrackingReference::<5, 10>::new(10, 5);
        for (i, p) in r.poses.iter_mut().enumerate() {
            p[0] = 0.2 * i as f64;
        }
        let x =
            VehicleState::new(SVector::zeros(), Vector5::new(0.1, 0.0, 0.0, 0.0, 0.35)).to_vector();
        recorder.act(&x, &r)
    }

    #[test]
    fn the_teacher_labels_a_state_beyond_its_velocity_limits_with_the_soft_box() {
        let student = Mlp::random(&[20, 4, 5], Activation::Relu, Activation::Identity, 3).unwrap();
        let d = design(Some(1e3));
        let mut rec = recorder(&d, Some(&student), None).unwrap();
        beyond_the_yaw_rate_limit(&mut rec).unwrap();
        assert_eq!((rec.relaxed_labels, rec.teacher_failures), (1, 0));
        let label = SVector::<f64, 5>::from_column_slice(&rec.targets);
        // The least-violation plan: the yaw rate shed as fast as the increment limit
        // allows, every label inside the increment box.
        assert_relative_eq!(label[4], -0.1, epsilon = 1e-5);
        for (v, l) in label.iter().zip(d.settings().increment_limit.iter()) {
            assert!(v.abs() <= l * (1.0 + 1e-6), "{label}");
        }

        // Without the soft teacher the state has no label (a teacher failure), and the
        // student drives on.
        let d = design(None);
        let mut rec = recorder(&d, Some(&student), None).unwrap();
        beyond_the_yaw_rate_limit(&mut rec).unwrap();
        assert_eq!((rec.relaxed_labels, rec.teacher_failures), (0, 1));
        assert!(rec.targets.is_empty());
        assert!(
            rec.first_failure
                .unwrap()
                .contains("velocity limit on yaw rate r")
        );

        // Without a student (the imitation round) the teacher drove there itself: a
        // failure, not relaxed.
        let d = design(Some(1e3));
        let mut rec = recorder(&d, None, None).unwrap();
        assert!(rec.relaxed.is_none());
        assert!(beyond_the_yaw_rate_limit(&mut rec).is_err());
        assert_eq!((rec.relaxed_labels, rec.teacher_failures), (0, 1));

        // Limits soft already: the teacher itself labels the state, nothing is relaxed.
        let mut s = design(Some(1e3)).settings().clone();
        s.velocity_limit_penalty = Some(1e3);
        let d = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), s).unwrap();
        let mut rec = recorder(&d, Some(&student), None).unwrap();
        assert!(rec.relaxed.is_none());
        beyond_the_yaw_rate_limit(&mut rec).unwrap();
        assert_eq!((rec.relaxed_labels, rec.teacher_failures), (0, 0));
        assert_eq!(rec.targets.len(), 5);
    }
}
