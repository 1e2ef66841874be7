//! The closed-loop simulator.

use control_core::rng::SplitMix64;
use control_core::{ContinuousDynamics, Policy, Rk4};
use nalgebra::SVector;
use std::time::{Duration, Instant};

/// Why a simulation could not run or had to stop.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// A setting is not admissible.
    #[error("simulation setting {name} = {value}: {reason}")]
    InvalidSetting {
        /// Setting.
        name: &'static str,
        /// Value.
        value: f64,
        /// Why.
        reason: &'static str,
    },
    /// The plant could not be integrated (model domain, non-finite state).
    #[error("plant failed at sample {sample} (t = {t} s): {source}")]
    Plant {
        /// Sample index.
        sample: usize,
        /// Time.
        t: f64,
        /// The model's error.
        source: control_core::Error,
    },
    /// The actuator model failed.
    #[error("actuator failed at sample {sample}: {message}")]
    Actuator {
        /// Sample index.
        sample: usize,
        /// What it reported.
        message: String,
    },
    /// A trace could not be exported ([`Trace::to_csv`]).
    #[error("trace export failed: {message}")]
    Export {
        /// What the writer reported.
        message: String,
    },
    /// A command or disturbance was not finite.
    #[error("non-finite {what} at sample {sample} (t = {t} s)")]
    NonFinite {
        /// Which signal.
        what: &'static str,
        /// Sample index.
        sample: usize,
        /// Time.
        t: f64,
    },
}

/// Largest number of samples [`ClosedLoop::new`] accepts: the trace holds every sample in
/// memory (a few hundred bytes each), so more than this is a unit error, not a run (at
/// 0.5 s it is 58 days of simulated time).
pub const MAX_SAMPLES: usize = 10_000_000;
/// Largest number of RK4 sub-steps per sample [`ClosedLoop::new`] accepts.
pub const MAX_SUBSTEPS: usize = 10_000;

/// Settings of a closed-loop run.
///
/// ```
/// use dual_loop::SimSettings;
/// // 10 minutes at 0.5 s, the plant integrated in 0.05 s RK4 steps (the defaults but the length).
/// let settings = SimSettings { samples: 1200, ..Default::default() };
/// assert_eq!((settings.dt, settings.substeps), (0.5, 10));
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimSettings {
    /// Sample time Ts, s. Default 0.5 (the paper).
    pub dt: f64,
    /// RK4 sub-steps per sample for the plant. Default 10 (0.05 s steps, the project's
    /// reading).
    pub substeps: usize,
    /// Number of samples. Default 800 (400 s, the paper).
    pub samples: usize,
}

impl Default for SimSettings {
    fn default() -> Self {
        Self {
            dt: 0.5,
            substeps: 10,
            samples: 800,
        }
    }
}

/// Turns a commanded input into what reaches the plant, e.g. a thrust allocator with
/// limits ([`crate::ThrusterActuator`] wraps any `rov_alloc::ThrustAllocator`). It may also
/// report per-actuator values (thruster forces) for the record.
pub trait Actuator<const NU: usize> {
    /// Why a command could not be actuated (the simulator reports it in
    /// [`SimError::Actuator`] with the sample).
    type Error: core::fmt::Display;

    /// Number of per-actuator channels written by [`Actuator::actuate`].
    fn channels(&self) -> usize;

    /// Returns the realised input and writes the actuator channels into `channels`
    /// (length [`Actuator::channels`]).
    ///
    /// # Errors
    /// Why the command could not be actuated.
    fn actuate(
        &mut self,
        command: &SVector<f64, NU>,
        channels: &mut [f64],
    ) -> Result<SVector<f64, NU>, Self::Error>;
}

/// Applies the command unchanged (no actuator model).
///
/// ```
/// use dual_loop::{Actuator, IdealActuator};
/// use nalgebra::Vector2;
/// let mut a = IdealActuator;
/// assert_eq!(Actuator::<2>::actuate(&mut a, &Vector2::new(1.0, -2.0), &mut [])?, Vector2::new(1.0, -2.0));
/// # Ok::<(), std::convert::Infallible>(())
/// ```
#[derive(Debug, Clone, Copy, Default)]
pub struct IdealActuator;

impl<const NU: usize> Actuator<NU> for IdealActuator {
    type Error = core::convert::Infallible;
    fn channels(&self) -> usize {
        0
    }
    fn actuate(
        &mut self,
        command: &SVector<f64, NU>,
        _channels: &mut [f64],
    ) -> Result<SVector<f64, NU>, Self::Error> {
        Ok(*command)
    }
}

/// An input disturbance added to the realised input, held over each sample.
pub trait Disturbance<const NU: usize> {
    /// The disturbance for sample k (time t).
    fn at(&mut self, k: usize, t: f64) -> SVector<f64, NU>;
}

impl<const NU: usize, D: Disturbance<NU> + ?Sized> Disturbance<NU> for Box<D> {
    fn at(&mut self, k: usize, t: f64) -> SVector<f64, NU> {
        (**self).at(k, t)
    }
}

impl<const NU: usize, A: Actuator<NU> + ?Sized> Actuator<NU> for Box<A> {
    type Error = A::Error;
    fn channels(&self) -> usize {
        (**self).channels()
    }
    fn actuate(
        &mut self,
        command: &SVector<f64, NU>,
        channels: &mut [f64],
    ) -> Result<SVector<f64, NU>, A::Error> {
        (**self).actuate(command, channels)
    }
}

// A borrowed actuator or disturbance is one too, so that a run can take either by value
// (the defaults) or a caller's own by `&mut` (to read its state after the run).
impl<const NU: usize, D: Disturbance<NU> + ?Sized> Disturbance<NU> for &mut D {
    fn at(&mut self, k: usize, t: f64) -> SVector<f64, NU> {
        (**self).at(k, t)
    }
}

impl<const NU: usize, A: Actuator<NU> + ?Sized> Actuator<NU> for &mut A {
    type Error = A::Error;
    fn channels(&self) -> usize {
        (**self).channels()
    }
    fn actuate(
        &mut self,
        command: &SVector<f64, NU>,
        channels: &mut [f64],
    ) -> Result<SVector<f64, NU>, A::Error> {
        (**self).actuate(command, channels)
    }
}

/// No disturbance.
///
/// ```
/// use dual_loop::{Disturbance, NoDisturbance};
/// use nalgebra::Vector3;
/// let d: Vector3<f64> = NoDisturbance.at(7, 3.5);
/// assert_eq!(d, Vector3::zeros());
/// ```
#[derive(Debug, Clone, Copy, Default)]
pub struct NoDisturbance;

impl<const NU: usize> Disturbance<NU> for NoDisturbance {
    fn at(&mut self, _k: usize, _t: f64) -> SVector<f64, NU> {
        SVector::zeros()
    }
}

/// Zero-mean Gaussian input noise, redrawn every sample: sigma_i * N(0, 1) on channel i
/// (the paper's eq. 41 is sigma = 40 N on the three force axes), seeded.
///
/// ```
/// use dual_loop::{Disturbance, GaussianDisturbance};
/// use nalgebra::Vector5;
/// // The paper's eq. 41: 40 N on the three forces, none on the moments, seeded.
/// let mut noise = GaussianDisturbance::new(Vector5::new(40.0, 40.0, 40.0, 0.0, 0.0), 7)?;
/// let d = noise.at(0, 0.0);
/// assert_eq!((d[3], d[4]), (0.0, 0.0));
/// assert!(GaussianDisturbance::new(Vector5::new(-1.0, 0.0, 0.0, 0.0, 0.0), 7).is_err());
/// # Ok::<(), dual_loop::SimError>(())
/// ```
#[derive(Debug, Clone)]
pub struct GaussianDisturbance<const NU: usize> {
    sigma: SVector<f64, NU>,
    rng: SplitMix64,
}

impl<const NU: usize> GaussianDisturbance<NU> {
    /// Noise with per-channel standard deviations `sigma` from `seed`.
    ///
    /// # Errors
    /// [`SimError::InvalidSetting`] for a negative or non-finite sigma.
    pub fn new(sigma: SVector<f64, NU>, seed: u64) -> Result<Self, SimError> {
        if let Some(s) = sigma.iter().find(|s| !s.is_finite() || **s < 0.0) {
            return Err(SimError::InvalidSetting {
                name: "noise sigma",
                value: *s,
                reason: "must be finite and >= 0",
            });
        }
        Ok(Self {
            sigma,
            rng: SplitMix64::new(seed),
        })
    }
}

impl<const NU: usize> Disturbance<NU> for GaussianDisturbance<NU> {
    fn at(&mut self, _k: usize, _t: f64) -> SVector<f64, NU> {
        SVector::from_fn(|i, _| {
            // Draw for every channel so the sequence does not depend on which are zero.
            let n = self.rng.normal();
            self.sigma[i] * n
        })
    }
}

/// What happened at one sample, beyond the signals (filled by the runner and the probe).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct StepRecord {
    /// Whether the controller solved an optimisation at this sample (from the probe).
    pub solved: bool,
    /// Wall-clock time of the controller's `act`.
    pub controller_time: Duration,
    /// Whether `act` failed and the fallback input was applied.
    pub failed: bool,
}

/// The recorded time series of a run (samples 0..N; states also at N). Exported with
/// [`Trace::to_csv`], and with serde under the `serde` feature.
#[derive(Debug, Clone, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Trace<const NX: usize, const NU: usize> {
    /// Sample times t_k.
    pub t: Vec<f64>,
    /// Plant states x_0..x_N.
    pub x: Vec<SVector<f64, NX>>,
    /// Commands from the controller (or the fallback).
    pub commanded: Vec<SVector<f64, NU>>,
    /// What the actuators realised.
    pub realised: Vec<SVector<f64, NU>>,
    /// Disturbance added on top.
    pub disturbance: Vec<SVector<f64, NU>>,
    /// Per-actuator channels (e.g. thruster forces), one row per sample.
    pub actuators: Vec<Vec<f64>>,
    /// Per-sample controller record.
    pub steps: Vec<StepRecord>,
    /// Controller failures: (sample, message).
    pub failures: Vec<(usize, String)>,
}

impl<const NX: usize, const NU: usize> Trace<NX, NU> {
    /// Number of samples that solved.
    pub fn solves(&self) -> usize {
        self.steps.iter().filter(|s| s.solved).count()
    }

    /// Per-sample solve flags.
    pub fn solved(&self) -> Vec<bool> {
        self.steps.iter().map(|s| s.solved).collect()
    }

    /// The trace as CSV (through the csv crate's writer), one row per sample k: `t`, the
    /// state `x0` .. `x{NX-1}` at the sample, `cmd*`, `u*` (realised), `d*` (disturbance),
    /// the actuator channels `act*`, `solved`, `failed` (0/1) and `controller_us` (the
    /// controller's wall-clock time, microseconds). The final state x_N has no command and
    /// is not a row. Numbers are printed so that they read back to the same f64.
    ///
    /// ```
    /// use control_core::{ContinuousDynamics, Error, Policy};
    /// use dual_loop::{ClosedLoop, SimSettings};
    /// use nalgebra::Vector1;
    /// struct Decay;
    /// impl ContinuousDynamics<1, 1> for Decay {
    ///     fn derivative(&self, x: &Vector1<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector1<f64>, Error> {
    ///         Ok(u - x)
    ///     }
    /// }
    /// struct Gain;
    /// impl Policy for Gain {
    ///     type Obs = f64; type Ref = f64; type Out = Vector1<f64>; type Error = std::convert::Infallible;
    ///     fn act(&mut self, y: &f64, r: &f64) -> Result<Vector1<f64>, Self::Error> { Ok(Vector1::new(2.0 * (r - y))) }
    /// }
    /// let sim = ClosedLoop::new(Decay, SimSettings { dt: 0.1, substeps: 2, samples: 5 })?;
    /// let trace = sim.runner(Vector1::zeros(), &mut Gain)
    ///     .observe(0.0, |x, _k, _t, y| *y = x[0])
    ///     .reference(1.0, |_k, _t, _r| {})
    ///     .run()?;
    /// let csv = trace.to_csv()?;
    /// let mut lines = csv.lines();
    /// assert_eq!(lines.next(), Some("t,x0,cmd0,u0,d0,solved,failed,controller_us"));
    /// assert_eq!(lines.count(), 5);
    /// // std::fs::write("run.csv", csv)?; to keep it
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    ///
    /// # Errors
    /// [`SimError::Export`] if the writer fails (it writes to memory; a ragged actuator
    /// record is the only way).
    pub fn to_csv(&self) -> Result<String, SimError> {
        let channels = self.actuators.first().map_or(0, Vec::len);
        let mut header = vec!["t".to_string()];
        header.extend((0..NX).map(|i| format!("x{i}")));
        header.extend((0..NU).map(|i| format!("cmd{i}")));
        header.extend((0..NU).map(|i| format!("u{i}")));
        header.extend((0..NU).map(|i| format!("d{i}")));
        header.extend((0..channels).map(|i| format!("act{i}")));
        header.extend(["solved", "failed", "controller_us"].map(String::from));
        let export = |e: csv::Error| SimError::Export {
            message: e.to_string(),
        };
        let mut w = csv::Writer::from_writer(Vec::new());
        w.write_record(&header).map_err(export)?;
        let rows = self
            .t
            .len()
            .min(self.commanded.len())
            .min(self.realised.len())
            .min(self.disturbance.len());
        let mut row = Vec::with_capacity(header.len());
        for k in 0..rows {
            row.clear();
            row.push(format!("{:?}", self.t[k]));
            if let Some(x) = self.x.get(k) {
                row.extend(x.iter().map(|v| format!("{v:?}")));
            }
            row.extend(self.commanded[k].iter().map(|v| format!("{v:?}")));
            row.extend(self.realised[k].iter().map(|v| format!("{v:?}")));
            row.extend(self.disturbance[k].iter().map(|v| format!("{v:?}")));
            if let Some(a) = self.actuators.get(k) {
                row.extend(a.iter().map(|v| format!("{v:?}")));
            }
            let step = self.steps.get(k).copied().unwrap_or_default();
            row.push(u8::from(step.solved).to_string());
            row.push(u8::from(step.failed).to_string());
            row.push(format!("{:?}", step.controller_time.as_secs_f64() * 1e6));
            w.write_record(&row).map_err(export)?;
        }
        let bytes = w.into_inner().map_err(|e| SimError::Export {
            message: e.to_string(),
        })?;
        String::from_utf8(bytes).map_err(|e| SimError::Export {
            message: e.to_string(),
        })
    }
}

/// A run that had to stop: why, and everything recorded before it
/// ([`ClosedLoop::run_keeping_trace`]).
#[derive(Debug, Clone, PartialEq)]
pub struct StoppedRun<const NX: usize, const NU: usize> {
    /// The samples before the failure.
    pub trace: Trace<NX, NU>,
    /// Why the run stopped.
    pub error: SimError,
}

/// A closed-loop simulation: the plant (any continuous model, RK4 with sub-steps, input
/// held over each sample), an actuator model before it, an additive input disturbance,
/// and a controller observed through a measurement function.
///
/// Each sample k: measure -> reference -> `act` (timed) -> actuate -> add disturbance ->
/// integrate one sample. If `act` fails, the previous command is held (zero before the
/// first success), the failure is recorded with its message, and the run goes on; a plant
/// failure or a non-finite command stops the run with an error naming the sample.
///
/// ```
/// use control_core::{ContinuousDynamics, Error};
/// use dual_loop::{ClosedLoop, SimSettings};
/// use nalgebra::Vector1;
/// struct Tank; // a leaking tank: level' = inflow - 0.1 level
/// impl ContinuousDynamics<1, 1> for Tank {
///     fn derivative(&self, x: &Vector1<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector1<f64>, Error> {
///         Ok(u - x * 0.1)
///     }
/// }
/// let sim = ClosedLoop::new(Tank, SimSettings { dt: 1.0, substeps: 4, samples: 60 })?;
/// assert_eq!(sim.settings().samples, 60);
/// assert!(ClosedLoop::new(Tank, SimSettings { dt: -1.0, substeps: 4, samples: 60 }).is_err());
/// # Ok::<(), dual_loop::SimError>(())
/// ```
pub struct ClosedLoop<M, const NX: usize, const NU: usize> {
    plant: Rk4<M>,
    settings: SimSettings,
    disturbance_per_substep: bool,
}

impl<M, const NX: usize, const NU: usize> ClosedLoop<M, NX, NU>
where
    M: ContinuousDynamics<NX, NU>,
{
    /// A simulation of `plant`.
    ///
    /// # Errors
    /// A non-positive sample time, zero sub-steps or zero samples, more than
    /// [`MAX_SAMPLES`] samples or [`MAX_SUBSTEPS`] sub-steps.
    pub fn new(plant: M, settings: SimSettings) -> Result<Self, SimError> {
        if settings.samples == 0 || settings.samples > MAX_SAMPLES {
            return Err(SimError::InvalidSetting {
                name: "samples",
                value: settings.samples as f64,
                reason: "at least one sample and at most MAX_SAMPLES = 1e7",
            });
        }
        if settings.substeps > MAX_SUBSTEPS {
            return Err(SimError::InvalidSetting {
                name: "substeps",
                value: settings.substeps as f64,
                reason: "at most MAX_SUBSTEPS = 1e4 RK4 sub-steps per sample",
            });
        }
        let plant = Rk4::new(plant, settings.dt, settings.substeps).map_err(|_| {
            SimError::InvalidSetting {
                name: "dt / substeps",
                value: settings.dt,
                reason: "dt must be finite and > 0, substeps >= 1",
            }
        })?;
        Ok(Self {
            plant,
            settings,
            disturbance_per_substep: false,
        })
    }

    /// Draws the disturbance at every RK4 sub-step (time `t` of the sub-step) instead of
    /// once per sample (the default, a zero-order hold like the input's). The trace then
    /// records the mean of the sub-step draws.
    pub fn with_disturbance_per_substep(mut self, on: bool) -> Self {
        self.disturbance_per_substep = on;
        self
    }

    /// The plant model.
    pub fn plant(&self) -> &M {
        self.plant.model()
    }

    /// The settings.
    pub fn settings(&self) -> &SimSettings {
        &self.settings
    }

    /// Starts describing a run of `policy` from `x0`; [`Run::observe`] and
    /// [`Run::reference`] say how the controller's observation and reference are filled each
    /// sample (both required), the rest has defaults: [`IdealActuator`], [`NoDisturbance`],
    /// and every sample counted as a solve (see [`Run`]). [`Run::run`] then runs it.
    ///
    /// # Example
    /// A first-order plant x' = -x + u under a proportional controller, with noisy
    /// measurements added in `observe` and a step reference from `reference`:
    /// ```
    /// use control_core::{ContinuousDynamics, Error, Policy};
    /// use dual_loop::{ClosedLoop, SimSettings};
    /// use nalgebra::Vector1;
    /// struct Decay;
    /// impl ContinuousDynamics<1, 1> for Decay {
    ///     fn derivative(&self, x: &Vector1<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector1<f64>, Error> {
    ///         Ok(u - x)
    ///     }
    /// }
    /// struct Gain;
    /// impl Policy for Gain {
    ///     type Obs = f64; type Ref = f64; type Out = Vector1<f64>; type Error = std::convert::Infallible;
    ///     fn act(&mut self, y: &f64, r: &f64) -> Result<Vector1<f64>, Self::Error> { Ok(Vector1::new(4.0 * (r - y) + r)) }
    /// }
    /// let sim = ClosedLoop::new(Decay, SimSettings { dt: 0.1, substeps: 4, samples: 100 })?;
    /// let trace = sim
    ///     .runner(Vector1::zeros(), &mut Gain)
    ///     // the observation buffer and the sensor writing it (x, sample k, time t, y)
    ///     .observe(0.0, |x, k, _t, y| *y = x[0] + if k % 2 == 0 { 1e-3 } else { -1e-3 })
    ///     // the reference buffer and what fills it (sample k, time t, r): a step at 1 s
    ///     .reference(0.0, |_k, t, r| *r = if t >= 1.0 { 1.0 } else { 0.0 })
    ///     .run()?;
    /// assert_eq!(trace.t.len(), 100);
    /// assert!((trace.x[100][0] - 1.0).abs() < 0.01);     // settled on the step
    /// assert_eq!(trace.solves(), 100);                   // default probe: every sample solves
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    #[allow(clippy::type_complexity)]
    pub fn runner<'a, P>(
        &'a self,
        x0: SVector<f64, NX>,
        policy: &'a mut P,
    ) -> Run<'a, M, P, IdealActuator, NoDisturbance, Unset, Unset, fn(&P) -> bool, NX, NU>
    where
        P: Policy<Out = SVector<f64, NU>>,
    {
        Run {
            sim: self,
            x0,
            policy,
            actuator: IdealActuator,
            disturbance: NoDisturbance,
            observe: Unset,
            reference: Unset,
            probe: always_solved::<P>,
        }
    }

    /// Runs the loop from `x0` (nine positional arguments; [`ClosedLoop::runner`] names
    /// them).
    ///
    /// - `observe(x, k, t, obs)` writes the controller's observation (add sensor noise or
    ///   delays here);
    /// - `reference(k, t, r)` writes its reference (a previewed trajectory, a setpoint);
    /// - `probe(policy)` says whether the controller solved this sample (e.g. from its
    ///   trigger statistics); pass `|_| true` for time-triggered controllers.
    ///
    /// # Errors
    /// See the type-level docs.
    #[deprecated(
        since = "0.1.0",
        note = "use `ClosedLoop::runner(x0, policy)` with its named settings and `.run()`"
    )]
    #[allow(clippy::too_many_arguments)]
    pub fn run<P, A, D>(
        &self,
        x0: SVector<f64, NX>,
        policy: &mut P,
        actuator: &mut A,
        disturbance: &mut D,
        obs: P::Obs,
        reference_buf: P::Ref,
        observe: impl FnMut(&SVector<f64, NX>, usize, f64, &mut P::Obs),
        reference: impl FnMut(usize, f64, &mut P::Ref),
        probe: impl FnMut(&P) -> bool,
    ) -> Result<Trace<NX, NU>, SimError>
    where
        P: Policy<Out = SVector<f64, NU>>,
        P::Obs: Sized,
        P::Ref: Sized,
        P::Error: core::fmt::Display,
        A: Actuator<NU>,
        D: Disturbance<NU>,
    {
        self.run_inner(
            x0,
            policy,
            actuator,
            disturbance,
            obs,
            reference_buf,
            observe,
            reference,
            probe,
        )
        .map_err(|stopped| stopped.error)
    }

    /// [`ClosedLoop::run`] that keeps the record of a run that had to stop (nine positional
    /// arguments; [`ClosedLoop::runner`] and [`Run::run_keeping_trace`] name them).
    ///
    /// # Errors
    /// A [`StoppedRun`]: the error and the partial trace.
    #[deprecated(
        since = "0.1.0",
        note = "use `ClosedLoop::runner(x0, policy)` with its named settings and `.run_keeping_trace()`"
    )]
    #[allow(clippy::too_many_arguments)]
    pub fn run_keeping_trace<P, A, D>(
        &self,
        x0: SVector<f64, NX>,
        policy: &mut P,
        actuator: &mut A,
        disturbance: &mut D,
        obs: P::Obs,
        reference_buf: P::Ref,
        observe: impl FnMut(&SVector<f64, NX>, usize, f64, &mut P::Obs),
        reference: impl FnMut(usize, f64, &mut P::Ref),
        probe: impl FnMut(&P) -> bool,
    ) -> Result<Trace<NX, NU>, Box<StoppedRun<NX, NU>>>
    where
        P: Policy<Out = SVector<f64, NU>>,
        P::Obs: Sized,
        P::Ref: Sized,
        P::Error: core::fmt::Display,
        A: Actuator<NU>,
        D: Disturbance<NU>,
    {
        self.run_inner(
            x0,
            policy,
            actuator,
            disturbance,
            obs,
            reference_buf,
            observe,
            reference,
            probe,
        )
    }

    // The one implementation behind the runner and the deprecated positional forms.
    #[allow(clippy::too_many_arguments)]
    fn run_inner<P, A, D>(
        &self,
        x0: SVector<f64, NX>,
        policy: &mut P,
        mut actuator: A,
        mut disturbance: D,
        mut obs: P::Obs,
        mut reference_buf: P::Ref,
        mut observe: impl FnMut(&SVector<f64, NX>, usize, f64, &mut P::Obs),
        mut reference: impl FnMut(usize, f64, &mut P::Ref),
        mut probe: impl FnMut(&P) -> bool,
    ) -> Result<Trace<NX, NU>, Box<StoppedRun<NX, NU>>>
    where
        P: Policy<Out = SVector<f64, NU>>,
        P::Obs: Sized,
        P::Ref: Sized,
        P::Error: core::fmt::Display,
        A: Actuator<NU>,
        D: Disturbance<NU>,
    {
        let n = self.settings.samples;
        let mut trace = Trace {
            t: Vec::with_capacity(n),
            x: Vec::with_capacity(n + 1),
            commanded: Vec::with_capacity(n),
            realised: Vec::with_capacity(n),
            disturbance: Vec::with_capacity(n),
            actuators: Vec::with_capacity(n),
            steps: Vec::with_capacity(n),
            failures: Vec::new(),
        };
        let mut channels = vec![0.0; actuator.channels()];
        let mut last_command = SVector::<f64, NU>::zeros();
        let mut x = x0;
        trace.x.push(x);
        for k in 0..n {
            let t = self.plant.time_of(k);
            observe(&x, k, t, &mut obs);
            reference(k, t, &mut reference_buf);
            let start = Instant::now();
            let result = policy.act(&obs, &reference_buf);
            let controller_time = start.elapsed();
            let (command, failed) = match result {
                Ok(u) if u.iter().all(|v| v.is_finite()) => (u, false),
                Ok(_) => {
                    trace
                        .failures
                        .push((k, "controller returned a non-finite command".into()));
                    (last_command, true)
                }
                Err(e) => {
                    trace.failures.push((k, e.to_string()));
                    (last_command, true)
                }
            };
            let solved = !failed && probe(policy);
            last_command = command;
            // Actuation, disturbance and integration: a failure stops the run and hands back
            // everything recorded up to this sample.
            let step = (|| -> Result<_, SimError> {
                let realised =
                    actuator
                        .actuate(&command, &mut channels)
                        .map_err(|e| SimError::Actuator {
                            sample: k,
                            message: e.to_string(),
                        })?;
                if !realised.iter().all(|v| v.is_finite()) {
                    return Err(SimError::NonFinite {
                        what: "actuator output",
                        sample: k,
                        t,
                    });
                }
                let plant_error = |source| SimError::Plant {
                    sample: k,
                    t,
                    source,
                };
                let non_finite = || SimError::NonFinite {
                    what: "disturbance",
                    sample: k,
                    t,
                };
                let mut xn = x;
                let d = if self.disturbance_per_substep {
                    let m = self.plant.substeps();
                    let h = self.plant.dt() / m as f64;
                    let mut mean = SVector::<f64, NU>::zeros();
                    for j in 0..m {
                        let tj = t + j as f64 * h;
                        let dj = disturbance.at(k, tj);
                        if !dj.iter().all(|v| v.is_finite()) {
                            return Err(non_finite());
                        }
                        xn = control_core::rk4(
                            self.plant.model(),
                            &xn,
                            &(realised + dj),
                            control_core::TimeStep { t: tj, h },
                        )
                        .map_err(plant_error)?;
                        mean += dj / m as f64;
                    }
                    // The same finiteness check as the per-sample branch's integrate.
                    control_core::check_finite("RK4 result", xn.as_slice()).map_err(plant_error)?;
                    mean
                } else {
                    let d = disturbance.at(k, t);
                    if !d.iter().all(|v| v.is_finite()) {
                        return Err(non_finite());
                    }
                    xn = self
                        .plant
                        .integrate(&xn, &(realised + d), t)
                        .map_err(plant_error)?;
                    d
                };
                Ok((realised, d, xn))
            })();
            let (realised, d, xn) = match step {
                Ok(v) => v,
                Err(error) => return Err(Box::new(StoppedRun { trace, error })),
            };
            x = xn;
            trace.t.push(t);
            trace.x.push(x);
            trace.commanded.push(command);
            trace.realised.push(realised);
            trace.disturbance.push(d);
            trace.actuators.push(channels.clone());
            trace.steps.push(StepRecord {
                solved,
                controller_time,
                failed,
            });
        }
        Ok(trace)
    }
}

fn always_solved<P>(_: &P) -> bool {
    true
}

/// Marks a part of a [`Run`] not given yet ([`Run::observe`], [`Run::reference`]).
#[derive(Debug, Clone, Copy, Default)]
pub struct Unset;

/// A signal buffer of a [`Run`] and the closure that fills it each sample (from
/// [`Run::observe`] or [`Run::reference`]).
#[derive(Debug, Clone, Copy)]
pub struct Filled<T, F> {
    buffer: T,
    fill: F,
}

/// A closed-loop run being described, from [`ClosedLoop::runner`]: each setting named,
/// the actuator, disturbance and probe with defaults. Ends with [`Run::run`] or
/// [`Run::run_keeping_trace`], available once the observation and the reference are given.
#[must_use = "a run does nothing until `.run()`"]
pub struct Run<'a, M, P, A, D, O, R, Pr, const NX: usize, const NU: usize> {
    sim: &'a ClosedLoop<M, NX, NU>,
    x0: SVector<f64, NX>,
    policy: &'a mut P,
    actuator: A,
    disturbance: D,
    observe: O,
    reference: R,
    probe: Pr,
}

impl<'a, M, P, A, D, O, R, Pr, const NX: usize, const NU: usize>
    Run<'a, M, P, A, D, O, R, Pr, NX, NU>
where
    P: Policy<Out = SVector<f64, NU>>,
{
    /// The actuator between the command and the plant (default [`IdealActuator`]); pass
    /// `&mut a` to read its state after the run.
    pub fn actuator<A2: Actuator<NU>>(
        self,
        actuator: A2,
    ) -> Run<'a, M, P, A2, D, O, R, Pr, NX, NU> {
        Run {
            sim: self.sim,
            x0: self.x0,
            policy: self.policy,
            actuator,
            disturbance: self.disturbance,
            observe: self.observe,
            reference: self.reference,
            probe: self.probe,
        }
    }

    /// The input disturbance added to the realised input (default [`NoDisturbance`]).
    pub fn disturbance<D2: Disturbance<NU>>(
        self,
        disturbance: D2,
    ) -> Run<'a, M, P, A, D2, O, R, Pr, NX, NU> {
        Run {
            sim: self.sim,
            x0: self.x0,
            policy: self.policy,
            actuator: self.actuator,
            disturbance,
            observe: self.observe,
            reference: self.reference,
            probe: self.probe,
        }
    }

    /// The controller's observation: its buffer and `fill(x, k, t, obs)`, which writes it
    /// from the plant's state `x` at sample `k`, time `t` (add sensor noise or delays here).
    pub fn observe<F>(
        self,
        buffer: P::Obs,
        fill: F,
    ) -> Run<'a, M, P, A, D, Filled<P::Obs, F>, R, Pr, NX, NU>
    where
        P::Obs: Sized,
        F: FnMut(&SVector<f64, NX>, usize, f64, &mut P::Obs),
    {
        Run {
            sim: self.sim,
            x0: self.x0,
            policy: self.policy,
            actuator: self.actuator,
            disturbance: self.disturbance,
            observe: Filled { buffer, fill },
            reference: self.reference,
            probe: self.probe,
        }
    }

    /// The controller's reference: its buffer and `fill(k, t, r)`, which writes it at
    /// sample `k`, time `t` (a previewed trajectory, a set point).
    pub fn reference<F>(
        self,
        buffer: P::Ref,
        fill: F,
    ) -> Run<'a, M, P, A, D, O, Filled<P::Ref, F>, Pr, NX, NU>
    where
        P::Ref: Sized,
        F: FnMut(usize, f64, &mut P::Ref),
    {
        Run {
            sim: self.sim,
            x0: self.x0,
            policy: self.policy,
            actuator: self.actuator,
            disturbance: self.disturbance,
            observe: self.observe,
            reference: Filled { buffer, fill },
            probe: self.probe,
        }
    }

    /// `probe(policy)` says whether the controller solved at this sample (e.g. from its
    /// trigger's statistics), for [`Trace::solves`]; default: every sample that returned a
    /// command counts as a solve (a time-triggered controller).
    pub fn probe<Pr2: FnMut(&P) -> bool>(
        self,
        probe: Pr2,
    ) -> Run<'a, M, P, A, D, O, R, Pr2, NX, NU> {
        Run {
            sim: self.sim,
            x0: self.x0,
            policy: self.policy,
            actuator: self.actuator,
            disturbance: self.disturbance,
            observe: self.observe,
            reference: self.reference,
            probe,
        }
    }
}

impl<M, P, A, D, FO, FR, Pr, const NX: usize, const NU: usize>
    Run<'_, M, P, A, D, Filled<P::Obs, FO>, Filled<P::Ref, FR>, Pr, NX, NU>
where
    M: ContinuousDynamics<NX, NU>,
    P: Policy<Out = SVector<f64, NU>>,
    P::Obs: Sized,
    P::Ref: Sized,
    P::Error: core::fmt::Display,
    A: Actuator<NU>,
    D: Disturbance<NU>,
    FO: FnMut(&SVector<f64, NX>, usize, f64, &mut P::Obs),
    FR: FnMut(usize, f64, &mut P::Ref),
    Pr: FnMut(&P) -> bool,
{
    /// Runs the loop for the simulator's samples.
    ///
    /// # Errors
    /// A plant, actuator or non-finite-signal failure ([`SimError`]); a controller error at
    /// a sample is recorded in [`Trace::failures`] and the last command held.
    pub fn run(self) -> Result<Trace<NX, NU>, SimError> {
        self.run_keeping_trace().map_err(|stopped| stopped.error)
    }

    /// [`Run::run`] that keeps the record of a run that had to stop: on a plant, actuator
    /// or non-finite-signal failure it returns the error together with the trace of every
    /// sample before it (nothing recorded is lost).
    ///
    /// # Errors
    /// A [`StoppedRun`]: the error and the partial trace (states x_0..x_k for a failure at
    /// sample k).
    pub fn run_keeping_trace(self) -> Result<Trace<NX, NU>, Box<StoppedRun<NX, NU>>> {
        self.sim.run_inner(
            self.x0,
            self.policy,
            self.actuator,
            self.disturbance,
            self.observe.buffer,
            self.reference.buffer,
            self.observe.fill,
            self.reference.fill,
            self.probe,
        )
    }
}
