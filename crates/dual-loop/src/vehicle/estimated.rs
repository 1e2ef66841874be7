//! The offset-free dual loop: a Kalman filter over the vehicle with disturbance states
//! (an earth-fixed current, an unmodelled body force) in front of any designed loop, whose
//! inner NMPC predicts with the estimated disturbance.

use super::{DualLoopDesign, InnerNmpc, SolvedLast, TrackingReference};
use crate::{DualLoop, Error, InnerOutcome};
use control_core::{DofSet, MeasurementModel, Policy};
use event_trigger::EventTriggered;
use nalgebra::{Const, SMatrix, SVector, Vector3};
use rov_model::{
    DisturbanceStates, DisturbedVehicle, DisturbedVehicleStep, FossenModel, StateSize, VehicleState,
};
use state_estimation::{Ekf, FilterSettings, FilterStats, Prior, UpdateOutcome};

/// A controller whose predictions take an estimated disturbance: the body-frame current
/// nu_c the vehicle feels and a body-frame force tau_d its model does not have. The
/// designed loops implement it (the inner NMPC, its triggered wrapper, the dual loop
/// around it); [`OffsetFreeLoop`] sets it before every sample.
pub trait DisturbanceInput<const N: usize> {
    /// Sets the disturbance for the next call.
    ///
    /// # Errors
    /// A non-finite current or force.
    fn set_disturbance(
        &mut self,
        nu_c: &SVector<f64, N>,
        tau_d: &SVector<f64, N>,
    ) -> Result<(), Error>;

    /// Sets how far the next observation x = [eta; nu] may be off for the estimate's noise
    /// alone, per component (`floor[i]`: k standard deviations of the estimate's error in
    /// x_i, [`EstimatorSettings::trigger_std_gain`]). An event-triggered loop passes it to
    /// its trigger ([`event_trigger::Trigger::set_measurement_floor`]), so that it does not
    /// solve on deviations the estimate cannot resolve; a loop without a trigger ignores it
    /// (the default).
    ///
    /// # Errors
    /// A floor the trigger refuses (negative, non-finite, too short).
    fn set_measurement_floor(&mut self, floor: &[f64]) -> Result<(), Error> {
        let _ = floor;
        Ok(())
    }
}

impl<V, const N: usize, const NX: usize> DisturbanceInput<N> for InnerNmpc<V, N, NX>
where
    V: FossenModel<N>,
    Const<N>: StateSize<NX>,
{
    fn set_disturbance(
        &mut self,
        nu_c: &SVector<f64, N>,
        tau_d: &SVector<f64, N>,
    ) -> Result<(), Error> {
        self.set_estimated_disturbance(nu_c, tau_d)
    }
}

impl<P, T, const N: usize> DisturbanceInput<N> for EventTriggered<P, T>
where
    P: control_core::Predictive + DisturbanceInput<N>,
    P::Out: Clone,
    T: event_trigger::Trigger,
{
    fn set_disturbance(
        &mut self,
        nu_c: &SVector<f64, N>,
        tau_d: &SVector<f64, N>,
    ) -> Result<(), Error> {
        self.inner_mut().set_disturbance(nu_c, tau_d)
    }

    fn set_measurement_floor(&mut self, floor: &[f64]) -> Result<(), Error> {
        self.trigger_mut()
            .set_measurement_floor(floor)
            .map_err(Error::from)
    }
}

impl<O, I, const N: usize> DisturbanceInput<N> for DualLoop<O, I>
where
    O: Policy,
    O::Out: Clone,
    I: Policy<Obs = O::Obs, Ref = O::Out> + DisturbanceInput<N>,
{
    fn set_disturbance(
        &mut self,
        nu_c: &SVector<f64, N>,
        tau_d: &SVector<f64, N>,
    ) -> Result<(), Error> {
        self.inner_mut().set_disturbance(nu_c, tau_d)
    }

    fn set_measurement_floor(&mut self, floor: &[f64]) -> Result<(), Error> {
        self.inner_mut().set_measurement_floor(floor)
    }
}

/// Failure injection around a designed loop passes the disturbance through (the
/// estimator runs every sample; only the solver's call is failed).
impl<P: DisturbanceInput<N>, const N: usize> DisturbanceInput<N>
    for crate::faults::InjectFailures<P>
{
    fn set_disturbance(
        &mut self,
        nu_c: &SVector<f64, N>,
        tau_d: &SVector<f64, N>,
    ) -> Result<(), Error> {
        self.inner_mut().set_disturbance(nu_c, tau_d)
    }

    fn set_measurement_floor(&mut self, floor: &[f64]) -> Result<(), Error> {
        self.inner_mut().set_measurement_floor(floor)
    }
}

impl<P: SolvedLast> SolvedLast for crate::faults::InjectFailures<P> {
    /// The wrapped controller's (the simulator asks only after calls that did not fail).
    fn solved_last(&self) -> bool {
        self.inner().solved_last()
    }
    fn inner_outcome(&self) -> Option<InnerOutcome> {
        self.inner().inner_outcome()
    }
}

/// Settings of the offset-free loop's estimator. The defaults suit a navigation solution
/// of survey grade (centimetre positions, millimetre-per-second velocities); set the
/// measurement standard deviations to what your sensors deliver (docs/own-vehicle.md,
/// "Estimation").
///
/// ```
/// use dual_loop::vehicle::EstimatorSettings;
/// // A noisier navigation solution and a faster-changing force than the defaults.
/// let settings = EstimatorSettings { position_std: 0.3, force_walk: 0.1, ..Default::default() };
/// assert!(settings.validate().is_ok());
/// assert!(EstimatorSettings { substeps: 0, ..Default::default() }.validate().is_err());
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "files", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "files", serde(default, deny_unknown_fields))]
pub struct EstimatorSettings {
    /// Which disturbances are estimated. Default: a horizontal earth-fixed current and a
    /// body force ([`DisturbanceStates::current_and_force`]).
    pub disturbances: DisturbanceStates,
    /// Standard deviation of a measured position, m. Default 0.02.
    pub position_std: f64,
    /// Of a measured Euler angle, rad. Default 0.005 (0.3 deg).
    pub angle_std: f64,
    /// Of a measured linear velocity, m/s. Default 0.005.
    pub velocity_std: f64,
    /// Of a measured angular rate, rad/s. Default 0.002.
    pub rate_std: f64,
    /// The model's uncertainty as an acceleration, m/s^2 (process noise on the linear
    /// velocities, white over a sample). Default 0.01.
    pub acceleration_std: f64,
    /// Likewise on the angular rates, rad/s^2. Default 0.01.
    pub angular_acceleration_std: f64,
    /// How fast the current may drift: random-walk intensity, m/s per sqrt(s). Default
    /// 0.005.
    pub current_walk: f64,
    /// How fast the unmodelled force may drift, as a share of each DOF's thrust capacity
    /// per sqrt(s) (the capacity: the largest force the thrusters give along that DOF).
    /// Default 0.02 (a body-frame current of eq. 42's form, 0.1 m/s varying over minutes,
    /// is followed to 2-3 mm; 0.002 leaves 15 mm, docs/robustness.md).
    pub force_walk: f64,
    /// The current's standard deviation at the start, m/s. Default 0.3.
    pub initial_current_std: f64,
    /// The force's at the start, as a share of each DOF's capacity. Default 0.1.
    pub initial_force_share: f64,
    /// RK4 sub-steps of the filter's model per sample. Default 2.
    pub substeps: usize,
    /// The innovation gate (see [`FilterSettings`]). Default `Some(0.9999)`.
    pub gate_probability: Option<f64>,
    /// After this many readings in a row rejected by the gate, the filter restarts its
    /// vehicle state from the reading (keeping the disturbance estimate): a gate that
    /// rejects everything has lost the vehicle (a jump, a wrong model), and would never
    /// take it back. Counted in [`OffsetFreeLoop::restarts`]. Default 10 (5 s at the
    /// paper's 0.5 s samples); must be at least 1.
    pub restart_after_rejections: usize,
    /// The event trigger's noise floor, in standard deviations of the estimate: before
    /// every sample the loop sets the trigger's measurement floor to this many standard
    /// deviations of each estimated state component
    /// ([`DisturbanceInput::set_measurement_floor`]), so that the velocity trigger fires
    /// only at deviations of at least max(sigma, k sqrt(sum of the watched velocities'
    /// variances)). 0 (the default) leaves sigma alone, as the paper's loop has it. On
    /// sensors, where the estimated velocity is no better than the DVL's noise, sigma
    /// below it fires on nearly every sample; 3 there cut the paper ROV's solves from
    /// 758-768 to 214-321 of 800 with the same tracking, dtau* held (docs/robustness.md).
    /// Finite and >= 0.
    pub trigger_std_gain: f64,
}

impl Default for EstimatorSettings {
    fn default() -> Self {
        Self {
            disturbances: DisturbanceStates::current_and_force(),
            position_std: 0.02,
            angle_std: 0.005,
            velocity_std: 0.005,
            rate_std: 0.002,
            acceleration_std: 0.01,
            angular_acceleration_std: 0.01,
            current_walk: 0.005,
            force_walk: 0.02,
            initial_current_std: 0.3,
            initial_force_share: 0.1,
            substeps: 2,
            gate_probability: FilterSettings::default().gate_probability,
            restart_after_rejections: 10,
            trigger_std_gain: 0.0,
        }
    }
}

impl EstimatorSettings {
    /// Checks every field.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] naming the field (as `estimator.<field>`) for a standard
    /// deviation or walk that is not positive and finite, no sub-steps, a gate outside
    /// (0, 1), or a negative or non-finite trigger gain.
    pub fn validate(&self) -> Result<(), Error> {
        let positive = [
            ("estimator.position_std", self.position_std),
            ("estimator.angle_std", self.angle_std),
            ("estimator.velocity_std", self.velocity_std),
            ("estimator.rate_std", self.rate_std),
            ("estimator.acceleration_std", self.acceleration_std),
            (
                "estimator.angular_acceleration_std",
                self.angular_acceleration_std,
            ),
            ("estimator.current_walk", self.current_walk),
            ("estimator.force_walk", self.force_walk),
            ("estimator.initial_current_std", self.initial_current_std),
            ("estimator.initial_force_share", self.initial_force_share),
        ];
        for (field, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(Error::InvalidSetting {
                    field,
                    value,
                    reason: "must be positive and finite (a standard deviation or drift rate)",
                });
            }
        }
        if !(self.trigger_std_gain.is_finite() && self.trigger_std_gain >= 0.0) {
            return Err(Error::InvalidSetting {
                field: "estimator.trigger_std_gain",
                value: self.trigger_std_gain,
                reason: "must be finite and >= 0 (standard deviations of the estimate)",
            });
        }
        if self.restart_after_rejections == 0 {
            return Err(Error::InvalidSetting {
                field: "estimator.restart_after_rejections",
                value: 0.0,
                reason: "must be at least 1",
            });
        }
        if self.substeps == 0 || self.substeps > crate::MAX_SUBSTEPS {
            return Err(Error::InvalidSetting {
                field: "estimator.substeps",
                value: self.substeps as f64,
                reason: "must be at least 1 and at most MAX_SUBSTEPS",
            });
        }
        FilterSettings {
            gate_probability: self.gate_probability,
        }
        .validate()
        .map_err(|_| Error::InvalidSetting {
            field: "estimator.gate_probability",
            value: self.gate_probability.unwrap_or(f64::NAN),
            reason: "must be in (0, 1)",
        })
    }
}

/// The full state x = [eta; nu] read from a navigation solution, y = x + v: what the
/// simulator's measurement hook hands the controller. Angles' residuals are wrapped to
/// (-pi, pi]. Its noise is diagonal, per DOF kind, from [`EstimatorSettings`].
#[derive(Debug, Clone)]
pub struct NavigationSolution<const N: usize, const NX: usize, const NZ: usize> {
    variance: SVector<f64, NX>,
    angular: [bool; N],
}

impl<const N: usize, const NX: usize, const NZ: usize> NavigationSolution<N, NX, NZ> {
    /// The reading of a vehicle with `dofs` with the settings' standard deviations.
    pub fn new(dofs: &DofSet<N>, settings: &EstimatorSettings) -> Self {
        let angular: [bool; N] = core::array::from_fn(|i| dofs.dofs()[i].is_angular());
        let variance = SVector::from_fn(|i, _| {
            let std = match (i < N, angular[i % N]) {
                (true, false) => settings.position_std,
                (true, true) => settings.angle_std,
                (false, false) => settings.velocity_std,
                (false, true) => settings.rate_std,
            };
            std * std
        });
        Self { variance, angular }
    }
}

impl<const N: usize, const NX: usize, const NZ: usize> NavigationSolution<N, NX, NZ> {
    /// Whether DOF `i` is a rotation.
    pub(crate) fn is_angular(&self, i: usize) -> bool {
        self.angular.get(i).copied().unwrap_or(false)
    }
}

impl<const N: usize, const NX: usize, const NZ: usize> MeasurementModel<NZ, NX>
    for NavigationSolution<N, NX, NZ>
{
    fn measure(&self, z: &SVector<f64, NZ>) -> Result<SVector<f64, NX>, control_core::Error> {
        Ok(SVector::from_fn(|i, _| z[i]))
    }
    fn noise(&self) -> SMatrix<f64, NX, NX> {
        SMatrix::from_diagonal(&self.variance)
    }
    fn jacobian(
        &self,
        z: &SVector<f64, NZ>,
    ) -> Result<(SVector<f64, NX>, SMatrix<f64, NX, NZ>), control_core::Error> {
        Ok((
            self.measure(z)?,
            SMatrix::from_fn(|i, j| f64::from(u8::from(i == j))),
        ))
    }
    fn residual(&self, y: &SVector<f64, NX>, predicted: &SVector<f64, NX>) -> SVector<f64, NX> {
        SVector::from_fn(|i, _| {
            let r = y[i] - predicted[i];
            if i < N && self.angular[i] {
                control_core::wrap_angle(r)
            } else {
                r
            }
        })
    }
}

/// The estimate at one sample: the filter's state z = [eta; nu; c; d] after the reading
/// of that sample was fused, and the diagonal of its covariance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimateRecord<const NZ: usize> {
    /// The estimate.
    pub state: SVector<f64, NZ>,
    /// Its variances.
    pub variance: SVector<f64, NZ>,
    /// Whether the sample's reading was fused (false: gated out, or the first sample).
    pub fused: bool,
}

/// Why the offset-free loop could not produce a command.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OffsetFreeError<E> {
    /// The estimator failed (non-finite reading, covariance no longer positive definite).
    #[error("estimator: {0}")]
    Estimator(#[from] state_estimation::Error),
    /// Setting the estimated disturbance on the loop failed.
    #[error("offset-free loop: {0}")]
    Disturbance(Error),
    /// The wrapped loop failed.
    #[error("{0}")]
    Loop(E),
}

/// The offset-free dual loop: an extended Kalman filter over the vehicle with disturbance
/// states ([`DisturbedVehicle`]: an earth-fixed current, an unmodelled body force) reads
/// the measured state, and the wrapped loop runs on the estimate with the estimated
/// current and force in its inner NMPC's predictions and feed-forward, so that a constant
/// unmodelled force or current leaves no steady error and the event trigger, comparing
/// the vehicle against predictions that include the disturbance, does not fire on it.
///
/// The filter predicts with the command the loop issued (an actuator that clips it shows
/// in the force estimate). Built by [`DualLoopDesign::offset_free`]; NZ is the filter's
/// state size, 2N plus the disturbance states (2N + 2 + N by default).
///
/// # Example
/// The paper's ROV on its helix in an earth-fixed current of 0.15 m/s it does not know:
/// ```
/// use dual_loop::vehicle::EstimatorSettings;
/// use dual_loop::{DualLoopDesign, DualLoopSettings, EarthCurrent, Helix, OceanCurrent, Outer, PathMission};
/// use rov_alloc::ThrusterLayout;
/// use rov_model::Rov5Dof;
/// use nalgebra::{Vector3, Vector5};
/// let design = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), DualLoopSettings::paper())?;
/// let current = OceanCurrent::EarthFixed(EarthCurrent::uniform(Vector3::new(0.0, 0.15, 0.0)));
/// let mission = PathMission::builder("eq40 in a current", Rov5Dof::paper(), Helix::eq40())
///     .start(Vector5::new(0.0, 6.0, 0.0, 0.0, 0.0))
///     .sample_time(0.5)
///     .samples(200)
///     .current(current)
///     .build()?;
/// let plain = design.run(&mission, &mut design.enmpc_loop(Outer::Lmpc)?)?;
/// let mut offset_free = design.offset_free::<_, 17>(design.enmpc_loop(Outer::Lmpc)?, &EstimatorSettings::default())?;
/// let result = design.run(&mission, &mut offset_free)?;
/// assert!(result.final_error() < 0.5 * plain.final_error());
/// // What it estimated: the current (north, east, m/s) and the body force. With both as
/// // states only their combined drag is observable until the heading has turned far;
/// // the controller needs only that.
/// let (c, f) = (offset_free.earth_current(), offset_free.force());
/// assert!(c.iter().chain(f.iter()).all(|v| v.is_finite()));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub struct OffsetFreeLoop<L, V, const N: usize, const NX: usize, const NZ: usize> {
    inner: L,
    ekf: Ekf<DisturbedVehicleStep<V, N, NX, NZ>, NZ, N>,
    sensor: NavigationSolution<N, NX, NZ>,
    p0: SMatrix<f64, NZ, NZ>,
    started: bool,
    last_command: Option<SVector<f64, N>>,
    record: Option<Vec<EstimateRecord<NZ>>>,
    restart_after: usize,
    rejected_in_a_row: usize,
    restarts: usize,
    /// [`EstimatorSettings::trigger_std_gain`].
    trigger_std_gain: f64,
    /// Snapshots of the last samples (a ring), for late acoustic fixes.
    snapshots: Vec<Option<state_estimation::Snapshot>>,
    snapshot_next: usize,
}

/// What the offset-free loop's filter needs of the vehicle
/// ([`OffsetFreeLoop::with_model`]): the controllers' model, the thrust capacity along each
/// DOF (it scales the random walk of the estimated force) and the sample time.
///
/// ```
/// use dual_loop::vehicle::NavigationModel;
/// use dual_loop::{DualLoopDesign, DualLoopSettings};
/// use rov_alloc::ThrusterLayout;
/// use rov_model::Rov5Dof;
/// let design = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), DualLoopSettings::paper())?;
/// let model = NavigationModel {
///     vehicle: design.vehicle().clone(),
///     thrust_capacity: design.thrust_capacity(),
///     sample_time: design.settings().sample_time,
/// };
/// assert!(model.thrust_capacity.iter().all(|c| *c > 0.0));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct NavigationModel<V, const N: usize> {
    /// The controllers' vehicle model.
    pub vehicle: V,
    /// The largest force (moment) the thrusters give along each DOF, N (N m).
    pub thrust_capacity: SVector<f64, N>,
    /// The sample time, s.
    pub sample_time: f64,
}

impl<L, V, const N: usize, const NX: usize, const NZ: usize> OffsetFreeLoop<L, V, N, NX, NZ>
where
    V: FossenModel<N>,
{
    /// The loop around `inner` for `model` (the controllers' vehicle, its thrust capacity
    /// per DOF and the sample time), with the estimator's `settings`.
    /// [`DualLoopDesign::offset_free`](crate::DualLoopDesign::offset_free) builds it from
    /// a design.
    ///
    /// # Errors
    /// Invalid settings; NZ not 2N + the disturbance states; a sample time that is not
    /// positive.
    pub fn with_model(
        inner: L,
        model: NavigationModel<V, N>,
        settings: &EstimatorSettings,
    ) -> Result<Self, Error> {
        let NavigationModel {
            vehicle,
            thrust_capacity,
            sample_time,
        } = model;
        Self::build(inner, vehicle, &thrust_capacity, sample_time, settings)
    }

    /// The loop around `inner` for `vehicle` (five positional arguments;
    /// [`OffsetFreeLoop::with_model`] names them in a [`NavigationModel`]).
    ///
    /// # Errors
    /// As [`OffsetFreeLoop::with_model`].
    #[deprecated(
        since = "0.1.0",
        note = "use `OffsetFreeLoop::with_model(inner, NavigationModel { vehicle, thrust_capacity, sample_time }, &settings)`"
    )]
    pub fn new(
        inner: L,
        vehicle: V,
        capacity: &SVector<f64, N>,
        sample_time: f64,
        settings: &EstimatorSettings,
    ) -> Result<Self, Error> {
        Self::build(inner, vehicle, capacity, sample_time, settings)
    }

    fn build(
        inner: L,
        vehicle: V,
        capacity: &SVector<f64, N>,
        sample_time: f64,
        settings: &EstimatorSettings,
    ) -> Result<Self, Error> {
        settings.validate()?;
        let states = settings.disturbances;
        let dofs = vehicle.dofs();
        let model = DisturbedVehicle::<V, N, NX, NZ>::new(vehicle, states)?;
        let model = DisturbedVehicleStep::new(model, sample_time, settings.substeps)?;
        let angular: [bool; N] = core::array::from_fn(|i| dofs.dofs()[i].is_angular());
        let nc = states.current.len();
        let sensor = NavigationSolution::new(&dofs, settings);
        let ts = sample_time;
        // Process noise per sample: the velocities' as white acceleration over a sample
        // (and its integral on the pose), the disturbances' as random walks.
        let mut q = SMatrix::<f64, NZ, NZ>::zeros();
        let mut p0 = SMatrix::<f64, NZ, NZ>::zeros();
        let r = sensor.noise();
        for i in 0..N {
            let acc = if angular[i] {
                settings.angular_acceleration_std
            } else {
                settings.acceleration_std
            };
            let s2 = acc * acc;
            // The discrete white-noise-acceleration model of one DOF (pose, velocity).
            q[(i, i)] = s2 * ts.powi(4) / 4.0;
            q[(i, N + i)] = s2 * ts.powi(3) / 2.0;
            q[(N + i, i)] = q[(i, N + i)];
            q[(N + i, N + i)] = s2 * ts * ts;
            p0[(i, i)] = r[(i, i)];
            p0[(N + i, N + i)] = r[(N + i, N + i)];
        }
        for k in 0..nc {
            q[(NX + k, NX + k)] = settings.current_walk.powi(2) * ts;
            p0[(NX + k, NX + k)] = settings.initial_current_std.powi(2);
        }
        if states.force {
            for i in 0..N {
                let j = NX + nc + i;
                let c = capacity[i];
                if !(c.is_finite() && c > 0.0) {
                    return Err(Error::InvalidSetting {
                        field: "estimator (thrust capacity of a DOF)",
                        value: c,
                        reason: "every DOF needs a positive, finite thrust capacity to scale \
                                 the force estimate's noise",
                    });
                }
                q[(j, j)] = (settings.force_walk * c).powi(2) * ts;
                p0[(j, j)] = (settings.initial_force_share * c).powi(2);
            }
        }
        let ekf = Ekf::from_prior(
            model,
            Prior::new(SVector::zeros(), p0),
            q,
            FilterSettings {
                gate_probability: settings.gate_probability,
            },
        )?;
        Ok(Self {
            inner,
            ekf,
            sensor,
            p0,
            started: false,
            last_command: None,
            record: None,
            restart_after: settings.restart_after_rejections,
            rejected_in_a_row: 0,
            restarts: 0,
            trigger_std_gain: settings.trigger_std_gain,
            snapshots: Vec::new(),
            snapshot_next: 0,
        })
    }

    /// Prepares the loop for [`OffsetFreeLoop::act_on_readings`] with readings up to
    /// `latency_samples` samples late (an acoustic fix's latency over the sample time,
    /// rounded up): the filter keeps that many snapshots of its past (stochastic clones).
    #[must_use]
    pub fn with_sensors(mut self, latency_samples: usize) -> Self {
        self.ekf = self.ekf.with_delayed_slots(latency_samples);
        self.snapshots = vec![None; latency_samples];
        self.snapshot_next = 0;
        self
    }

    /// Keeps an [`EstimateRecord`] per sample (room for `samples` reserved now, so a run
    /// of that length does not allocate in its loop).
    #[must_use]
    pub fn with_record(mut self, samples: usize) -> Self {
        self.record = Some(Vec::with_capacity(samples));
        self
    }

    /// The per-sample estimates (empty without [`OffsetFreeLoop::with_record`]).
    pub fn record(&self) -> &[EstimateRecord<NZ>] {
        self.record.as_deref().unwrap_or(&[])
    }

    /// The wrapped loop.
    pub fn inner(&self) -> &L {
        &self.inner
    }

    /// The wrapped loop, mutable.
    pub fn inner_mut(&mut self) -> &mut L {
        &mut self.inner
    }

    /// The filter's model.
    pub fn model(&self) -> &DisturbedVehicle<V, N, NX, NZ> {
        self.ekf.model().model()
    }

    /// The filter's state z = [eta; nu; c; d].
    pub fn estimate(&self) -> &SVector<f64, NZ> {
        self.ekf.state()
    }

    /// Its covariance.
    pub fn covariance(&self) -> &SMatrix<f64, NZ, NZ> {
        self.ekf.covariance()
    }

    /// The estimated vehicle state x = [eta; nu].
    pub fn vehicle_state(&self) -> SVector<f64, NX> {
        self.model().vehicle_state(self.ekf.state())
    }

    /// The estimated earth-fixed current, m/s NED (zero where not estimated).
    pub fn earth_current(&self) -> Vector3<f64> {
        self.model().earth_current(self.ekf.state())
    }

    /// The estimated unmodelled body force (zero where not estimated).
    pub fn force(&self) -> SVector<f64, N> {
        self.model().force(self.ekf.state())
    }

    /// Counts of fused and gated readings.
    pub fn filter_stats(&self) -> &FilterStats {
        self.ekf.stats()
    }

    /// How often the filter restarted from a reading after
    /// [`EstimatorSettings::restart_after_rejections`] rejections in a row.
    pub fn restarts(&self) -> usize {
        self.restarts
    }

    /// The filter's state from reading `y` with the disturbance estimate `z`'s (zero at
    /// the start), the vehicle state's covariance that of the reading and the
    /// disturbance's the start's.
    fn restart(
        &mut self,
        y: &SVector<f64, NX>,
        z: &SVector<f64, NZ>,
    ) -> Result<(), state_estimation::Error> {
        let mut z0 = *z;
        z0.fixed_rows_mut::<NX>(0).copy_from(y);
        let mut p = self.p0;
        // Once running, keep what the filter knew of the disturbances.
        if self.started {
            for i in NX..NZ {
                for j in NX..NZ {
                    p[(i, j)] = self.ekf.covariance()[(i, j)];
                }
            }
        }
        self.ekf.reset(z0, p)
    }
}

impl<L, V, const N: usize, const NX: usize, const NZ: usize> Policy
    for OffsetFreeLoop<L, V, N, NX, NZ>
where
    V: FossenModel<N>,
    L: Policy<Obs = SVector<f64, NX>, Ref = TrackingReference<N, NX>, Out = SVector<f64, N>>
        + DisturbanceInput<N>,
    Const<N>: StateSize<NX>,
{
    type Obs = SVector<f64, NX>;
    type Ref = TrackingReference<N, NX>;
    type Out = SVector<f64, N>;
    type Error = OffsetFreeError<L::Error>;

    fn act(
        &mut self,
        y: &SVector<f64, NX>,
        reference: &TrackingReference<N, NX>,
    ) -> Result<SVector<f64, N>, Self::Error> {
        let fused = if self.started {
            if let Some(u) = self.last_command {
                self.ekf.predict(&u)?;
            }
            let accepted = matches!(
                self.ekf.update(&self.sensor, y)?,
                UpdateOutcome::Accepted { .. }
            );
            self.rejected_in_a_row = if accepted {
                0
            } else {
                self.rejected_in_a_row + 1
            };
            if self.rejected_in_a_row >= self.restart_after {
                let z = *self.ekf.state();
                self.restart(y, &z)?;
                self.restarts += 1;
                self.rejected_in_a_row = 0;
            }
            accepted
        } else {
            control_core::check_finite("first reading", y.as_slice())
                .map_err(state_estimation::Error::from)?;
            self.restart(y, &SVector::zeros())?;
            self.started = true;
            false
        };
        self.control(fused, reference)
    }

    fn reset(&mut self) {
        self.inner.reset();
        self.started = false;
        self.last_command = None;
        self.rejected_in_a_row = 0;
        self.restarts = 0;
        self.clear_snapshots();
        if let Some(r) = self.record.as_mut() {
            r.clear();
        }
    }
}

impl<L, V, const N: usize, const NX: usize, const NZ: usize> OffsetFreeLoop<L, V, N, NX, NZ>
where
    V: FossenModel<N>,
    L: Policy<Obs = SVector<f64, NX>, Ref = TrackingReference<N, NX>, Out = SVector<f64, N>>
        + DisturbanceInput<N>,
    Const<N>: StateSize<NX>,
{
    /// The sample's command from the filter's present estimate: record it, hand the
    /// disturbance to the loop, run the loop on the estimated state.
    fn control(
        &mut self,
        fused: bool,
        reference: &TrackingReference<N, NX>,
    ) -> Result<SVector<f64, N>, OffsetFreeError<L::Error>> {
        let z = *self.ekf.state();
        if let Some(record) = self.record.as_mut() {
            record.push(EstimateRecord {
                state: z,
                variance: self.ekf.covariance().diagonal(),
                fused,
            });
        }
        let model = self.model();
        let x = model.vehicle_state(&z);
        let eta = VehicleState::<N>::from_vector(&x).eta;
        let nu_c = model
            .body_current(&eta, &model.earth_current(&z))
            .map_err(|e| OffsetFreeError::Disturbance(e.into()))?;
        let tau_d = model.force(&z);
        self.inner
            .set_disturbance(&nu_c, &tau_d)
            .map_err(OffsetFreeError::Disturbance)?;
        if self.trigger_std_gain > 0.0 {
            // k standard deviations of each component of x = [eta; nu] (gain 0 never calls:
            // the trigger keeps sigma exactly).
            let p = self.ekf.covariance();
            let k = self.trigger_std_gain;
            let floor = SVector::<f64, NX>::from_fn(|i, _| k * p[(i, i)].max(0.0).sqrt());
            self.inner
                .set_measurement_floor(floor.as_slice())
                .map_err(OffsetFreeError::Disturbance)?;
        }
        let u = self
            .inner
            .act(&x, reference)
            .map_err(OffsetFreeError::Loop)?;
        self.last_command = Some(u);
        Ok(u)
    }

    /// One sample on sensor readings instead of the measured state: predict with the last
    /// command, fuse every reading that arrived (a late acoustic fix at the instant it was
    /// taken, through the filter's snapshots), then command. The first call starts the
    /// filter from a wide prior on the vehicle state (100 m, 1 rad, 1 m/s, 1 rad/s), which
    /// the first readings narrow; a position stays wide until the first fix. Gated
    /// readings are counted ([`OffsetFreeLoop::filter_stats`]); after
    /// [`EstimatorSettings::restart_after_rejections`] samples in a row whose every reading
    /// was gated, the vehicle state's covariance is widened back to the prior, so the next
    /// readings are taken.
    ///
    /// # Errors
    /// A non-finite reading (the estimator's typed error; the estimate is unchanged by it),
    /// a fix older than the snapshots kept ([`OffsetFreeLoop::with_sensors`]), the loop's
    /// errors.
    pub fn act_on_readings<const NV: usize, const NA: usize, const NP: usize>(
        &mut self,
        suite: &super::SensorSuite<N, NV, NA, NP>,
        readings: &super::SensorReadings<NV, NA, NP>,
        reference: &TrackingReference<N, NX>,
    ) -> Result<SVector<f64, N>, OffsetFreeError<L::Error>> {
        if self.started {
            if let Some(u) = self.last_command {
                self.ekf.predict(&u)?;
            }
        } else {
            let z0 = SVector::zeros();
            let p = self.wide_prior();
            self.ekf.reset(z0, p)?;
            self.started = true;
        }
        let mut offered = 0;
        let mut accepted = 0;
        let mut take = |o: UpdateOutcome| {
            offered += 1;
            if matches!(o, UpdateOutcome::Accepted { .. }) {
                accepted += 1;
            }
        };
        if let Some(y) = &readings.ahrs {
            take(self.ekf.update(&suite.ahrs, y)?);
        }
        if let Some(y) = &readings.dvl {
            take(self.ekf.update(&suite.dvl, y)?);
        }
        if let (Some(d), Some(y)) = (&suite.depth, readings.depth) {
            take(self.ekf.update(d, &nalgebra::Vector1::new(y))?);
        }
        if let Some((y, age)) = &readings.fix {
            if *age == 0 {
                take(self.ekf.update(&suite.fix, y)?);
            } else {
                let n = self.snapshots.len();
                let snap = (*age <= n)
                    .then(|| self.snapshots[(self.snapshot_next + n - age) % n].take())
                    .flatten()
                    .ok_or_else(|| {
                        OffsetFreeError::Estimator(state_estimation::Error::InvalidSetting {
                            field: "acoustic fix age (samples)",
                            value: *age as f64,
                            reason: "older than the snapshots kept: build with \
                                     with_sensors(latency in samples)",
                        })
                    })?;
                take(self.ekf.update_delayed(snap, &suite.fix, y)?);
            }
        }
        // The snapshot of this sample, for a fix taken now and delivered later; the
        // oldest one is dropped first.
        let n = self.snapshots.len();
        if n > 0 {
            if let Some(old) = self.snapshots[self.snapshot_next].take() {
                self.ekf.drop_snapshot(old)?;
            }
            self.snapshots[self.snapshot_next] = Some(self.ekf.snapshot()?);
            self.snapshot_next = (self.snapshot_next + 1) % n;
        }
        if offered > 0 && accepted == 0 {
            self.rejected_in_a_row += 1;
        } else if accepted > 0 {
            self.rejected_in_a_row = 0;
        }
        if self.rejected_in_a_row >= self.restart_after {
            // Widen the vehicle state's covariance back to the prior; keep the estimate
            // and what is known of the disturbances.
            let mut p = *self.ekf.covariance();
            let wide = self.wide_prior();
            for i in 0..NZ {
                for j in 0..NZ {
                    if i < NX || j < NX {
                        p[(i, j)] = if i == j { wide[(i, j)] } else { 0.0 };
                    }
                }
            }
            let z = *self.ekf.state();
            self.ekf.reset(z, p)?;
            self.restarts += 1;
            self.rejected_in_a_row = 0;
            self.clear_snapshots();
        }
        self.control(accepted > 0, reference)
    }

    /// The prior on the vehicle state before any reading: 100 m, 1 rad, 1 m/s, 1 rad/s
    /// (standard deviations); the disturbances' from the settings.
    fn wide_prior(&self) -> SMatrix<f64, NZ, NZ> {
        let mut p = self.p0;
        for i in 0..NX {
            let angular = self.sensor.is_angular(i % N);
            p[(i, i)] = match (i < N, angular) {
                (true, false) => 1e4,
                _ => 1.0,
            };
        }
        p
    }

    fn clear_snapshots(&mut self) {
        for s in &mut self.snapshots {
            if let Some(snap) = s.take() {
                // A snapshot of the filter is always known to it; dropping cannot fail.
                let _ = self.ekf.drop_snapshot(snap);
            }
        }
        self.snapshot_next = 0;
    }
}

impl<L: SolvedLast, V, const N: usize, const NX: usize, const NZ: usize> SolvedLast
    for OffsetFreeLoop<L, V, N, NX, NZ>
{
    fn solved_last(&self) -> bool {
        self.inner.solved_last()
    }
    fn inner_outcome(&self) -> Option<InnerOutcome> {
        self.inner.inner_outcome()
    }
}

impl<V, const N: usize, const NX: usize, const M: usize> DualLoopDesign<V, N, NX, M>
where
    V: FossenModel<N> + Clone,
    Const<N>: StateSize<NX>,
{
    /// The offset-free version of a designed loop (`design.enmpc_loop(..)`,
    /// `design.nmpc_loop(..)`, or any loop implementing [`DisturbanceInput`]): an
    /// estimator with the disturbance states of `settings` in front of it. NZ = 2N + the
    /// disturbance states (17 for a 5-DOF vehicle with the default horizontal current and
    /// body force; 20 for a 6-DOF one).
    ///
    /// # Errors
    /// Invalid settings; [`Error::Model`] when NZ does not match the disturbance states.
    pub fn offset_free<L, const NZ: usize>(
        &self,
        inner: L,
        settings: &EstimatorSettings,
    ) -> Result<OffsetFreeLoop<L, V, N, NX, NZ>, Error> {
        OffsetFreeLoop::with_model(
            inner,
            NavigationModel {
                vehicle: self.vehicle().clone(),
                thrust_capacity: self.thrust_capacity(),
                sample_time: self.settings().sample_time,
            },
            settings,
        )
    }

    /// The largest force (moment) the thrusters give along each DOF alone:
    /// sum over thrusters of |B_ij| max(|f_min,j|, |f_max,j|).
    pub fn thrust_capacity(&self) -> SVector<f64, N> {
        let layout = self.layout();
        let b = layout.matrix();
        SVector::from_fn(|i, _| {
            (0..M)
                .map(|j| b[(i, j)].abs() * layout.lower()[j].abs().max(layout.upper()[j].abs()))
                .sum()
        })
    }
}
