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

use crate::vehicle::{
    DualLoopDesign, FeatureMap, Mission, OuterLmpc, TrackingReference, measured_velocity,
};
use crate::{DualLoop, Error, IncrementOnMeasured, NoDisturbance};
use control_core::Policy;
use nalgebra::{Const, SVector};
use nn_infer::train::{Dataset, EpochProgress, TrainReport, TrainSettings, train_observed};
use nn_infer::{Activation, Bounds, Mlp};
use rov_model::{FossenModel, StateSize, VehicleState};

/// Settings of [`train_outer_dnn`]. `Default` is the paper's network (4 hidden layers of
/// 30 ReLU, linear output; Adam, lr 1e-3, MSE) with our DAgger rounds and epochs.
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
        let label = match self.lmpc.increment(x, &r.poses) {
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
    design.check_mission(mission)?;
    let trace = match crate::vehicle::simulate_mission_keeping_trace(
        mission,
        design.vehicle(),
        mission.sample_count(),
        &mut policy,
        &mut design.actuator(),
        &mut NoDisturbance,
        design.reference(),
        |x, _k, obs| *obs = *x,
        |_| true,
    ) {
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
    Ok(Recorder {
        lmpc: design.outer_lmpc()?,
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

/// Trains a 4N -> `width` x `layers` (ReLU) -> N network on `data` and clips its output to
/// the teacher's increment box |dnu| <= `increment_limit` (the teacher never leaves it;
/// neither may the student).
///
/// # Errors
/// [`Error::Size`] for a data set whose widths are not 4N and N; network and training
/// errors.
pub fn train_network<const N: usize>(
    data: &Dataset,
    width: usize,
    layers: usize,
    init_seed: u64,
    settings: &TrainSettings,
    increment_limit: &SVector<f64, N>,
) -> Result<(Mlp, TrainReport), Error> {
    train_network_observed(
        data,
        width,
        layers,
        init_seed,
        settings,
        increment_limit,
        &mut |_| {},
    )
}

/// [`train_network`] with a per-epoch observer.
///
/// # Errors
/// As [`train_network`].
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
        train_network_observed(
            data,
            settings.hidden_width,
            settings.hidden_layers,
            settings.init_seed,
            &settings.train,
            &limit,
            &mut |p| observer(DaggerProgress::Epoch { fit, progress: *p }),
        )
    };
    let max_share = settings.max_teacher_failure_share;
    if !(0.0..=1.0).contains(&max_share) {
        return Err(Error::InvalidSetting {
            field: "max_teacher_failure_share",
            value: max_share,
            reason: "must be in [0, 1] (a share of a round's samples)",
        });
    }
    let check = |round: usize, counts: &DataRound| -> Result<(), Error> {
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
    };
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
        // A student may fail where the teacher would not (that is what DAgger corrects):
        // only the teacher's own failures are refused in the DAgger rounds.
        let teacher_only = DataRound {
            loop_failures: 0,
            ..counts.clone()
        };
        check(round + 1, &teacher_only)?;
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
