//! The design object: vehicle + thrusters + settings -> every layer, wired, and the runs.

use crate::metrics::{ErrorStats, distance_series, window_stats};
use crate::vehicle::layers::{
    InnerNmpc, InnerOutcome, OuterDnn, OuterLmpc, OuterPolicy, ThrusterActuator, TrackingReference,
    check_dofs, inner_model, measured_velocity,
};
use crate::vehicle::mission::Mission;
use crate::vehicle::settings::DualLoopSettings;
use crate::{
    Actuator, ClosedLoop, Disturbance, DualLoop, Error, IdealActuator, IncrementOnMeasured,
    NoDisturbance, SimSettings, StoppedRun, Trace,
};
use control_core::{Policy, Polytope};
use event_trigger::{EventTriggered, VelocityDeviation};
use mpc_core::{TerminalSet, TerminalSettings};
use nalgebra::{Const, SMatrix, SVector};
use nn_infer::Mlp;
use rov_alloc::{PseudoInverse, Saturation, ThrusterLayout};
use rov_model::{FossenModel, StateSize, VehiclePlant, VehicleState};

/// The outer loop as the inner loop sees it: the outer policy's increment added to the
/// measured velocity, nu_d = nu + dnu (Sec. 3.1 of the paper).
pub type OuterLoop<V, const N: usize, const NX: usize> =
    IncrementOnMeasured<OuterPolicy<V, N, NX>, fn(&SVector<f64, NX>) -> SVector<f64, N>>;

/// Outer loop + inner NMPC solved every sample (LMPC+NMPC, DNN+NMPC).
pub type NmpcDualLoop<V, const N: usize, const NX: usize> =
    DualLoop<OuterLoop<V, N, NX>, InnerNmpc<V, N, NX>>;

/// Outer loop + velocity-triggered inner NMPC (LMPC+ENMPC, the paper's DNN+ENMPC).
pub type EnmpcDualLoop<V, const N: usize, const NX: usize> =
    DualLoop<OuterLoop<V, N, NX>, EventTriggered<InnerNmpc<V, N, NX>, VelocityDeviation>>;

/// The design of a 3-DOF vehicle (a surface vessel) with M thrusters: the state size is
/// implied, so a user's function names `DualLoopDesign3<Ship, 3>`.
pub type DualLoopDesign3<V, const M: usize> = DualLoopDesign<V, 3, 6, M>;
/// The design of a 4-DOF vehicle with M thrusters.
pub type DualLoopDesign4<V, const M: usize> = DualLoopDesign<V, 4, 8, M>;
/// The design of a 5-DOF vehicle (the paper's ROV) with M thrusters.
pub type DualLoopDesign5<V, const M: usize> = DualLoopDesign<V, 5, 10, M>;
/// The design of a 6-DOF vehicle with M thrusters.
pub type DualLoopDesign6<V, const M: usize> = DualLoopDesign<V, 6, 12, M>;

/// Which outer policy a dual loop uses.
///
/// ```
/// use dual_loop::Outer;
/// use nn_infer::{Activation, Mlp};
/// let lmpc = Outer::Lmpc;                                       // the teacher
/// let net = Mlp::random(&[20, 30, 5], Activation::Relu, Activation::Identity, 1)?;
/// let dnn = Outer::dnn(net);                                    // a trained 4N -> N network
/// assert!(matches!(dnn, Outer::Dnn(_)) && matches!(lmpc, Outer::Lmpc));
/// # Ok::<(), nn_infer::Error>(())
/// ```
#[derive(Debug, Clone)]
pub enum Outer {
    /// The outer LMPC (eq. 13-20).
    Lmpc,
    /// A trained 4N -> ... -> N network (see `dual_loop::training`, feature `train`).
    Dnn(Box<Mlp>),
}

/// Says whether a controller solved an optimisation at its last sample (the paper's
/// iteration counter counts these) and, for the designed loops, how the inner loop
/// produced its output. The simulator asks it after every sample that did not fail.
pub trait SolvedLast {
    /// Whether the last `act` solved.
    fn solved_last(&self) -> bool;
    /// How the inner loop produced the last output, if it solved at this sample
    /// (`None`: held by a trigger, or a controller that does not report it). Default
    /// `None`.
    fn inner_outcome(&self) -> Option<InnerOutcome> {
        None
    }
}

impl<V, const N: usize, const NX: usize> SolvedLast for InnerNmpc<V, N, NX>
where
    V: FossenModel<N>,
    Const<N>: StateSize<NX>,
{
    /// An optimisation was solved (the full problem or the one without the terminal
    /// set); the terminal-gain fallback solves none.
    fn solved_last(&self) -> bool {
        !matches!(self.last_outcome(), Some(InnerOutcome::TerminalGain))
    }
    fn inner_outcome(&self) -> Option<InnerOutcome> {
        self.last_outcome()
    }
}

impl<P, T> SolvedLast for EventTriggered<P, T>
where
    P: control_core::Predictive + SolvedLast,
    P::Out: Clone,
    T: event_trigger::Trigger,
{
    fn solved_last(&self) -> bool {
        self.last_reason().is_some() && self.inner().solved_last()
    }
    fn inner_outcome(&self) -> Option<InnerOutcome> {
        self.last_reason().and(self.inner().inner_outcome())
    }
}

impl<O, I> SolvedLast for DualLoop<O, I>
where
    O: Policy,
    O::Out: Clone,
    I: Policy<Obs = O::Obs, Ref = O::Out> + SolvedLast,
{
    fn solved_last(&self) -> bool {
        self.inner().solved_last()
    }
    fn inner_outcome(&self) -> Option<InnerOutcome> {
        self.inner().inner_outcome()
    }
}

/// Everything the dual loop of one vehicle is built from: the controllers' model, the
/// thruster layout (its feasible-wrench polytope bounds the inner NMPC; its pseudo-inverse
/// allocation drives the plant), the settings, and the inner loop's Theorem-1 terminal
/// ingredients, synthesised once here from the settings' Q and R.
///
/// The number of DOFs N comes from the vehicle (`impl FossenModel<N>`), the thruster
/// count M from the layout, and the state size NX = 2N is inferred (see
/// [`rov_model::StateSize`]): a user writes none of them.
///
/// # Example
/// ```
/// use dual_loop::{DualLoopDesign, DualLoopSettings, Helix, Outer, PathMission};
/// use rov_alloc::ThrusterLayout;
/// use rov_model::{OceanCurrent, Rov5Dof};
/// use nalgebra::Vector5;
///
/// let design = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), DualLoopSettings::paper())?;
/// let mission = PathMission::builder("eq40", Rov5Dof::paper(), Helix::eq40())
///     .start(Vector5::new(-1.0, 7.0, 0.0, 0.0, 0.0))
///     .sample_time(0.5)
///     .samples(40)
///     .build()?;
/// let mut lmpc_enmpc = design.enmpc_loop(Outer::Lmpc)?;
/// let result = design.run(&mission, &mut lmpc_enmpc)?;
/// assert!(result.trace.failures.is_empty());
/// assert!(result.position_error[40] < result.position_error[0]); // closing in from 1.4 m
/// # Ok::<(), dual_loop::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct DualLoopDesign<V, const N: usize, const NX: usize, const M: usize> {
    vehicle: V,
    layout: ThrusterLayout<N, M>,
    polytope: Polytope<N>,
    settings: DualLoopSettings<N>,
    terminal: TerminalSet<N, N>,
}

impl<V, const N: usize, const NX: usize, const M: usize> DualLoopDesign<V, N, NX, M>
where
    V: FossenModel<N> + Clone,
    Const<N>: StateSize<NX>,
{
    /// Checks the settings, builds the thrusters' feasible-wrench polytope and synthesises
    /// the inner loop's terminal ingredients (linearisation of one RK4 step of the error
    /// dynamics at rest, LQR gain, eq. 32's P, the polytope level and the level verified on
    /// the nonlinear model).
    ///
    /// Then checks the design ([`DualLoopDesign::check`]).
    ///
    /// # Errors
    /// Invalid settings; [`Error::Dofs`] for a vehicle without translations or a layout
    /// whose DOFs are not the vehicle's; a vehicle whose inertia matrix M fails
    /// [`rov_model::check_spd`] (not symmetric positive definite, or ill-conditioned), a
    /// layout without a bounded polytope, terminal synthesis errors (e.g. an
    /// unstabilisable linearisation); the errors of [`DualLoopDesign::check`].
    pub fn new(
        vehicle: V,
        layout: ThrusterLayout<N, M>,
        settings: DualLoopSettings<N>,
    ) -> Result<Self, Error> {
        settings.validate()?;
        let dofs = vehicle.dofs();
        check_dofs(&dofs)?;
        if layout.dofs() != dofs.dofs() {
            return Err(Error::Dofs(format!(
                "the vehicle has {:?} but the thruster layout actuates {:?} (tau's order must \
                 be the vehicle's)",
                dofs.dofs(),
                layout.dofs()
            )));
        }
        // A user's model may hold any M: refuse a singular or ill-conditioned one here,
        // before it turns into a late "unstabilisable" or a NaN acceleration.
        rov_model::check_spd(vehicle.mass())?;
        // Causes that would otherwise surface late and under another name (an
        // "unstabilisable" linearisation, a terminal level of 0): the inner model's RK4
        // step must be stable for the vehicle's fastest velocity mode, and the thrusters
        // must hold the vehicle at rest.
        let model = inner_model(
            vehicle.clone(),
            settings.sample_time,
            settings.inner_substeps,
        )?;
        check_inner_step(&vehicle, model.dt(), model.substeps())?;
        let polytope = layout.feasible_tau_polytope()?;
        check_holds_at_rest(&vehicle, &polytope)?;
        let terminal = TerminalSet::builder(
            &model,
            &SMatrix::from_diagonal(&settings.velocity_weight),
            &SMatrix::from_diagonal(&settings.force_weight),
            &polytope,
        )
        .settings(&TerminalSettings {
            directions: settings.terminal_directions,
            ..Default::default()
        })
        .synthesize()?;
        let design = Self {
            vehicle,
            layout,
            polytope,
            settings,
            terminal,
        };
        design.check()?;
        Ok(design)
    }

    /// The design-time check: from rest at the zero pose, with the nominal feed-forward,
    /// the inner NMPC must be able to answer a step of the desired velocity by one full
    /// increment (`increment_limit[i]`, both signs, on every DOF): the first sample of any
    /// run asks exactly that. Settings under which it cannot (the terminal set smaller
    /// than what the thrusters can reach in the horizon, a feed-forward outside the thrust
    /// polytope) are refused here instead of failing every sample of a run.
    ///
    /// # Errors
    /// [`Error::Design`] naming the setting and the numbers.
    pub fn check(&self) -> Result<(), Error> {
        let dofs = self.vehicle.dofs();
        let s = &self.settings;
        // The full problem must be feasible: the fallback levels are for surprises.
        let mut inner = InnerNmpc::new(
            self.vehicle.clone(),
            &self.terminal,
            self.polytope.clone(),
            &DualLoopSettings {
                inner_fallback: crate::vehicle::InnerFallback::NONE,
                ..s.clone()
            },
        )?;
        let eta = SVector::<f64, N>::zeros();
        let nu = SVector::<f64, N>::zeros();
        for i in 0..N {
            for sign in [1.0, -1.0] {
                let mut nu_d = SVector::<f64, N>::zeros();
                nu_d[i] = sign * s.increment_limit[i];
                Policy::reset(&mut inner);
                if let Err(e) = inner.force(&eta, &nu, &nu_d) {
                    let step = format!(
                        "from rest, a desired-velocity step of {}{} on {} (one increment_limit) \
                         cannot be answered by the inner NMPC within inner_horizon = {} \
                         samples of {} s",
                        if sign < 0.0 { "-" } else { "" },
                        s.increment_limit[i],
                        dofs.get(i).velocity_name(),
                        s.inner_horizon,
                        s.sample_time
                    );
                    let terminal = matches!(
                        &e,
                        Error::Infeasible { violation, .. }
                            if violation.family == mpc_core::ConstraintFamily::TerminalSet
                    );
                    return Err(if terminal {
                        Error::Design {
                            field: "increment_limit",
                            reason: format!(
                                "{step}: {e}. The terminal set (alpha = {:.3e}) is smaller than \
                                 what the thrusters reach in the horizon: lower increment_limit, \
                                 raise force_weight (a larger terminal set), lengthen \
                                 inner_horizon, or start from DualLoopSettings::for_vehicle",
                                self.terminal.alpha_verified
                            ),
                        }
                    } else {
                        Error::Design {
                            field: "increment_limit",
                            reason: format!(
                                "{step}: {e}. Check the thrusters' limits against the vehicle's \
                                 restoring forces and the increment limit"
                            ),
                        }
                    });
                }
            }
        }
        Ok(())
    }

    /// Refuses a mission this design cannot run as given.
    ///
    /// Every sample's reference that a run uses (the samples and the controllers' preview
    /// beyond the last) is formed once ([`Mission::reference_at`]): a path that returns a
    /// NaN, or a pose at which the vehicle's J(eta_d) fails or is singular, is refused
    /// here with the sample and the cause instead of reaching the controllers.
    ///
    /// # Errors
    /// [`Error::SampleTimeMismatch`] when the mission's sample time is not the design's;
    /// [`Error::Reference`] for the first sample whose reference cannot be formed.
    pub fn check_mission<Mi: Mission<N>>(&self, mission: &Mi) -> Result<(), Error> {
        let (m, d) = (mission.sample_time(), self.settings.sample_time);
        if (m - d).abs() > 1e-9 * d {
            return Err(Error::SampleTimeMismatch {
                mission: mission.name().to_string(),
                mission_ts: m,
                design_ts: d,
            });
        }
        let preview = self.settings.outer_horizon.max(self.settings.inner_horizon) + 1;
        for k in 0..mission.sample_count().saturating_add(preview) {
            mission.reference_at(k).map_err(|reason| Error::Reference {
                mission: mission.name().to_string(),
                sample: k,
                reason,
            })?;
        }
        Ok(())
    }

    /// The same design with other settings; the terminal set is synthesised again only
    /// when a setting it depends on (sample time, Q, R, directions) changed.
    ///
    /// # Errors
    /// As [`DualLoopDesign::new`].
    pub fn with_settings(&self, settings: DualLoopSettings<N>) -> Result<Self, Error> {
        let s = &self.settings;
        let same_terminal = s.sample_time == settings.sample_time
            && s.velocity_weight == settings.velocity_weight
            && s.force_weight == settings.force_weight
            && s.terminal_directions == settings.terminal_directions;
        if same_terminal {
            settings.validate()?;
            let mut d = self.clone();
            d.settings = settings;
            d.check()?;
            Ok(d)
        } else {
            Self::new(self.vehicle.clone(), self.layout.clone(), settings)
        }
    }

    /// The controllers' vehicle model.
    pub fn vehicle(&self) -> &V {
        &self.vehicle
    }

    /// The thrusters.
    pub fn layout(&self) -> &ThrusterLayout<N, M> {
        &self.layout
    }

    /// The feasible-wrench polytope of the layout (the inner NMPC's input set).
    pub fn polytope(&self) -> &Polytope<N> {
        &self.polytope
    }

    /// The settings.
    pub fn settings(&self) -> &DualLoopSettings<N> {
        &self.settings
    }

    /// Theorem 1's terminal ingredients of the inner NMPC (Q, R, K, P, alpha).
    pub fn terminal(&self) -> &TerminalSet<N, N> {
        &self.terminal
    }

    /// A fresh outer LMPC.
    ///
    /// # Errors
    /// Construction errors.
    pub fn outer_lmpc(&self) -> Result<OuterLmpc<V, N, NX>, Error> {
        OuterLmpc::new(self.vehicle.clone(), &self.settings)
    }

    /// The outer DNN around `mlp`, held to the settings' increment and velocity limits.
    ///
    /// # Errors
    /// Width mismatch.
    pub fn outer_dnn(&self, mlp: Mlp) -> Result<OuterDnn<V, N, NX>, Error> {
        OuterDnn::new(self.vehicle.clone(), mlp, &self.settings)
    }

    /// The outer loop nu_d = nu + dnu around the chosen policy.
    ///
    /// # Errors
    /// Construction errors, a network of the wrong widths.
    pub fn outer(&self, outer: Outer) -> Result<OuterLoop<V, N, NX>, Error> {
        let policy = match outer {
            Outer::Lmpc => OuterPolicy::Lmpc(Box::new(self.outer_lmpc()?)),
            Outer::Dnn(mlp) => OuterPolicy::Dnn(Box::new(self.outer_dnn(*mlp)?)),
        };
        Ok(IncrementOnMeasured::new(
            policy,
            measured_velocity::<N, NX> as fn(&SVector<f64, NX>) -> SVector<f64, N>,
        ))
    }

    /// A fresh inner NMPC (weights and terminal set from [`DualLoopDesign::terminal`]).
    ///
    /// # Errors
    /// Construction errors.
    pub fn inner_nmpc(&self) -> Result<InnerNmpc<V, N, NX>, Error> {
        InnerNmpc::new(
            self.vehicle.clone(),
            &self.terminal,
            self.polytope.clone(),
            &self.settings,
        )
    }

    /// A fresh inner NMPC behind the paper's velocity-deviation trigger (eq. 35-36 on the
    /// linear velocities the vehicle has, surge, sway and heave for the paper's ROV, surge
    /// and sway for a surface vessel, and on every rate too with `trigger_on_rates`; the
    /// measured velocity against nu_d, threshold `sigma`, hold policy from the settings'
    /// `events`).
    ///
    /// # Errors
    /// Construction errors.
    pub fn triggered_inner_nmpc(
        &self,
    ) -> Result<EventTriggered<InnerNmpc<V, N, NX>, VelocityDeviation>, Error> {
        // The observation is x = [eta; nu]: the measured velocity starts at index N.
        let dofs = self.vehicle.dofs();
        let watched: Vec<usize> = if self.settings.trigger_on_rates {
            (0..N).collect()
        } else {
            dofs.linear().collect()
        };
        let trigger = VelocityDeviation::new(self.settings.sigma)?
            .with_measured_offset(N)
            .with_components(&watched);
        Ok(EventTriggered::new(
            self.inner_nmpc()?,
            trigger,
            self.settings.events,
        )?)
    }

    /// The dual loop with the inner NMPC solved every sample.
    ///
    /// # Errors
    /// Construction errors.
    pub fn nmpc_loop(&self, outer: Outer) -> Result<NmpcDualLoop<V, N, NX>, Error> {
        Ok(DualLoop::new(self.outer(outer)?, self.inner_nmpc()?))
    }

    /// The dual loop with the velocity-triggered inner NMPC (the paper's ENMPC).
    ///
    /// # Errors
    /// Construction errors.
    pub fn enmpc_loop(&self, outer: Outer) -> Result<EnmpcDualLoop<V, N, NX>, Error> {
        Ok(DualLoop::new(
            self.outer(outer)?,
            self.triggered_inner_nmpc()?,
        ))
    }

    /// The plant-side allocation on the layout: pseudo-inverse with clipping (eq. 37).
    pub fn actuator(&self) -> ThrusterActuator<PseudoInverse<N, M>, N, M> {
        ThrusterActuator::new(PseudoInverse::new(self.layout.clone(), Saturation::Clip))
    }

    /// A reference buffer sized for the settings' horizons.
    pub fn reference(&self) -> TrackingReference<N, NX> {
        TrackingReference::for_settings(&self.settings)
    }

    /// Runs `policy` on `mission` in still conditions (no input disturbance), the state
    /// measured exactly, and evaluates the tracking.
    ///
    /// # Errors
    /// [`Error::SampleTimeMismatch`] for a mission at another sample time; a run that had
    /// to stop (the plant left its domain); [`Error::RunFailed`] when the controller failed
    /// on more than the settings' `max_failure_share` of the samples (a failed sample
    /// holds the last command, so such a run is not a tracking result).
    /// [`DualLoopDesign::run_keeping_trace`] returns the trace with the error.
    pub fn run<Mi, P>(&self, mission: &Mi, policy: &mut P) -> Result<MissionResult<NX, N>, Error>
    where
        Mi: Mission<N>,
        P: Policy<Obs = SVector<f64, NX>, Ref = TrackingReference<N, NX>, Out = SVector<f64, N>>
            + SolvedLast,
        P::Error: core::fmt::Display,
    {
        self.run_keeping_trace(mission, policy)
            .map_err(|stopped| stopped.error)
    }

    /// [`DualLoopDesign::run`], keeping the record of a run that stopped or failed: the
    /// error comes with every sample recorded.
    ///
    /// # Errors
    /// As [`DualLoopDesign::run`], in a [`StoppedMission`] with the trace.
    pub fn run_keeping_trace<Mi, P>(
        &self,
        mission: &Mi,
        policy: &mut P,
    ) -> Result<MissionResult<NX, N>, Box<StoppedMission<NX, N>>>
    where
        Mi: Mission<N>,
        P: Policy<Obs = SVector<f64, NX>, Ref = TrackingReference<N, NX>, Out = SVector<f64, N>>
            + SolvedLast,
        P::Error: core::fmt::Display,
    {
        self.check_mission(mission).map_err(|error| {
            Box::new(StoppedMission {
                trace: Trace::default(),
                error,
            })
        })?;
        // The probe runs on every sample that did not fail, in order.
        let mut outcomes = Vec::with_capacity(mission.sample_count());
        let trace = MissionSimulation::new(mission, &self.vehicle, policy, self.reference())
            .actuator(self.actuator())
            .probe(|p: &P| {
                outcomes.push(p.inner_outcome());
                p.solved_last()
            })
            .run_keeping_trace()?;
        let mut result = MissionResult::evaluate(mission, trace);
        let mut reported = outcomes.into_iter();
        result.inner_outcomes = result
            .trace
            .steps
            .iter()
            .map(|step| {
                if step.failed {
                    None
                } else {
                    reported.next().flatten()
                }
            })
            .collect();
        let max_share = self.settings.max_failure_share;
        if result.failure_rate() > max_share {
            let (first_sample, first) = result.trace.failures[0].clone();
            return Err(Box::new(StoppedMission {
                error: Error::RunFailed {
                    failures: result.failure_count(),
                    samples: result.samples(),
                    max_share,
                    first_sample,
                    first,
                },
                trace: result.trace,
            }));
        }
        Ok(result)
    }

    /// Starts describing a run of `policy` on `mission` with this design's model (for the
    /// feed-forward), actuator and reference: for the mission's samples, no input
    /// disturbance, the state measured exactly and the probe "every sample solves", each
    /// replaceable by name on the returned [`MissionSimulation`] before its `run()`.
    ///
    /// # Errors
    /// [`Error::SampleTimeMismatch`] for a mission at another sample time.
    ///
    /// # Example
    /// The design's loop for 10 samples in the paper's Gaussian force noise, counting the
    /// samples on which the event-triggered inner loop solved:
    /// ```
    /// use dual_loop::{DualLoopDesign, DualLoopSettings, GaussianDisturbance, Helix, Outer, PathMission};
    /// use dual_loop::vehicle::SolvedLast;
    /// use rov_alloc::ThrusterLayout;
    /// use rov_model::Rov5Dof;
    /// use nalgebra::Vector5;
    /// let design = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), DualLoopSettings::paper())?;
    /// let mission = PathMission::builder("eq40", Rov5Dof::paper(), Helix::eq40())
    ///     .start(Vector5::new(0.0, 6.0, 0.0, 0.0, 0.0))
    ///     .sample_time(0.5)
    ///     .samples(40)
    ///     .build()?;
    /// let mut policy = design.enmpc_loop(Outer::Lmpc)?;
    /// let trace = design
    ///     .simulation(&mission, &mut policy)?
    ///     .samples(10)
    ///     .disturbance(GaussianDisturbance::new(Vector5::new(40.0, 40.0, 40.0, 0.0, 0.0), 41)?)
    ///     .probe(|p| p.solved_last())
    ///     .run()?;
    /// assert_eq!(trace.t.len(), 10);
    /// assert!(trace.solves() >= 1 && trace.solves() <= 10);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    #[allow(clippy::type_complexity)]
    pub fn simulation<'a, Mi, P>(
        &'a self,
        mission: &'a Mi,
        policy: &'a mut P,
    ) -> Result<
        MissionSimulation<
            'a,
            Mi,
            V,
            P,
            ThrusterActuator<PseudoInverse<N, M>, N, M>,
            NoDisturbance,
            MeasureFn<NX>,
            fn(&P) -> bool,
            N,
            NX,
        >,
        Error,
    >
    where
        Mi: Mission<N>,
        P: Policy<Obs = SVector<f64, NX>, Ref = TrackingReference<N, NX>, Out = SVector<f64, N>>,
    {
        self.check_mission(mission)?;
        Ok(
            MissionSimulation::new(mission, &self.vehicle, policy, self.reference())
                .actuator(self.actuator()),
        )
    }

    /// Runs `policy` on `mission` for `samples` samples with this design's actuator and
    /// reference, the given input disturbance and the state measured exactly; `probe`
    /// says whether the policy solved at a sample (five positional arguments;
    /// [`DualLoopDesign::simulation`] names them).
    ///
    /// # Errors
    /// [`Error::SampleTimeMismatch`] for a mission at another sample time; a run that had
    /// to stop.
    #[deprecated(
        since = "0.1.0",
        note = "use `design.simulation(&mission, &mut policy)?` with its named settings and `.run()`"
    )]
    pub fn simulate<Mi, P, D>(
        &self,
        mission: &Mi,
        samples: usize,
        policy: &mut P,
        disturbance: &mut D,
        probe: impl FnMut(&P) -> bool,
    ) -> Result<Trace<NX, N>, Error>
    where
        Mi: Mission<N>,
        P: Policy<Obs = SVector<f64, NX>, Ref = TrackingReference<N, NX>, Out = SVector<f64, N>>,
        P::Error: core::fmt::Display,
        D: Disturbance<N>,
    {
        self.simulation(mission, policy)?
            .samples(samples)
            .disturbance(disturbance)
            .probe(probe)
            .run()
    }
}

/// Runs `policy` on `mission` for `samples` samples: the plant with the mission's vehicle
/// and current, RK4 with 10 sub-steps per sample, `actuator` in front of it, the given
/// input disturbance, the state measured through `measure(x, k, obs)` and `reference`
/// filled each sample from the mission with `model`'s feed-forward (nine positional
/// arguments; [`MissionSimulation`] names them).
///
/// # Errors
/// A run that had to stop (the plant left its domain, an actuator failed).
#[deprecated(
    since = "0.1.0",
    note = "use `MissionSimulation::new(&mission, &model, &mut policy, reference)` (or `design.simulation`) with its named settings and `.run()`"
)]
#[allow(clippy::too_many_arguments)]
pub fn simulate_mission<Mi, V, P, A, D, const N: usize, const NX: usize>(
    mission: &Mi,
    model: &V,
    samples: usize,
    policy: &mut P,
    actuator: &mut A,
    disturbance: &mut D,
    reference: TrackingReference<N, NX>,
    measure: impl FnMut(&SVector<f64, NX>, usize, &mut SVector<f64, NX>),
    probe: impl FnMut(&P) -> bool,
) -> Result<Trace<NX, N>, Error>
where
    Mi: Mission<N>,
    V: FossenModel<N>,
    P: Policy<Obs = SVector<f64, NX>, Ref = TrackingReference<N, NX>, Out = SVector<f64, N>>,
    P::Error: core::fmt::Display,
    A: Actuator<N>,
    D: Disturbance<N>,
    Const<N>: StateSize<NX>,
{
    MissionSimulation::new(mission, model, policy, reference)
        .samples(samples)
        .actuator(actuator)
        .disturbance(disturbance)
        .measure(measure)
        .probe(probe)
        .run()
}

/// A mission run that could not finish: why, and every sample recorded before it (empty
/// when the run could not start, e.g. the mission's plant vehicle was rejected).
#[derive(Debug, Clone)]
pub struct StoppedMission<const NX: usize, const N: usize> {
    /// The samples before the failure.
    pub trace: Trace<NX, N>,
    /// Why the run stopped.
    pub error: Error,
}

/// [`simulate_mission`], keeping the samples recorded before a failure (nine positional
/// arguments; [`MissionSimulation::run_keeping_trace`] names them).
///
/// # Errors
/// [`StoppedMission`] with the partial trace.
#[deprecated(
    since = "0.1.0",
    note = "use `MissionSimulation::new(&mission, &model, &mut policy, reference)` with its named settings and `.run_keeping_trace()`"
)]
#[allow(clippy::too_many_arguments)]
pub fn simulate_mission_keeping_trace<Mi, V, P, A, D, const N: usize, const NX: usize>(
    mission: &Mi,
    model: &V,
    samples: usize,
    policy: &mut P,
    actuator: &mut A,
    disturbance: &mut D,
    reference: TrackingReference<N, NX>,
    measure: impl FnMut(&SVector<f64, NX>, usize, &mut SVector<f64, NX>),
    probe: impl FnMut(&P) -> bool,
) -> Result<Trace<NX, N>, Box<StoppedMission<NX, N>>>
where
    Mi: Mission<N>,
    V: FossenModel<N>,
    P: Policy<Obs = SVector<f64, NX>, Ref = TrackingReference<N, NX>, Out = SVector<f64, N>>,
    P::Error: core::fmt::Display,
    A: Actuator<N>,
    D: Disturbance<N>,
    Const<N>: StateSize<NX>,
{
    MissionSimulation::new(mission, model, policy, reference)
        .samples(samples)
        .actuator(actuator)
        .disturbance(disturbance)
        .measure(measure)
        .probe(probe)
        .run_keeping_trace()
}

/// How a [`MissionSimulation`] measures the state by default: exactly.
pub type MeasureFn<const NX: usize> = fn(&SVector<f64, NX>, usize, &mut SVector<f64, NX>);

fn measure_exactly<const NX: usize>(x: &SVector<f64, NX>, _k: usize, obs: &mut SVector<f64, NX>) {
    *obs = *x;
}

fn always_solved<P>(_: &P) -> bool {
    true
}

/// A run of a policy on a mission being described: the plant with the mission's vehicle
/// and current (RK4, 10 sub-steps per sample, the disturbance held per sample or per
/// sub-step as the mission says), the reference filled each sample from the mission with
/// `model`'s feed-forward. Every other setting is named, with a default: the mission's
/// sample count ([`MissionSimulation::samples`]), no actuator model
/// ([`MissionSimulation::actuator`]), no input disturbance
/// ([`MissionSimulation::disturbance`]), the state measured exactly
/// ([`MissionSimulation::measure`]), every sample counted as a solve
/// ([`MissionSimulation::probe`]). [`DualLoopDesign::simulation`] starts one with the
/// design's model, actuator and reference.
///
/// # Example
/// The design's loop with the QP allocator in front of the plant, the paper's Gaussian
/// noise on the forces and 1 cm/s of velocity noise on the measurement:
/// ```
/// use dual_loop::vehicle::MissionSimulation;
/// use dual_loop::{DualLoopDesign, DualLoopSettings, GaussianDisturbance, Helix, Outer, PathMission, ThrusterActuator};
/// use rov_alloc::{QpAllocator, ThrusterLayout};
/// use rov_model::Rov5Dof;
/// use nalgebra::Vector5;
/// let design = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), DualLoopSettings::paper())?;
/// let mission = PathMission::builder("eq40", Rov5Dof::paper(), Helix::eq40())
///     .start(Vector5::new(0.0, 6.0, 0.0, 0.0, 0.0))
///     .sample_time(0.5)
///     .samples(20)
///     .build()?;
/// let mut policy = design.enmpc_loop(Outer::Lmpc)?;
/// let mut rng = control_core::rng::SplitMix64::new(3);
/// // mission, the controllers' model (its feed-forward), the policy, the reference buffer
/// let trace = MissionSimulation::new(&mission, design.vehicle(), &mut policy, design.reference())
///     .actuator(ThrusterActuator::new(QpAllocator::new(ThrusterLayout::paper(), Default::default())?))
///     .disturbance(GaussianDisturbance::new(Vector5::new(40.0, 40.0, 40.0, 0.0, 0.0), 41)?)
///     .measure(|x, _k, obs| {
///         *obs = *x;
///         for i in 5..8 { obs[i] += 0.01 * rng.normal(); }  // noisy u, v, w
///     })
///     .run()?;
/// assert_eq!(trace.t.len(), 20);
/// assert!(trace.failures.is_empty());
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[must_use = "a simulation does nothing until `.run()`"]
pub struct MissionSimulation<'a, Mi, V, P, A, D, Fm, Pr, const N: usize, const NX: usize> {
    mission: &'a Mi,
    model: &'a V,
    policy: &'a mut P,
    reference: TrackingReference<N, NX>,
    samples: usize,
    actuator: A,
    disturbance: D,
    measure: Fm,
    probe: Pr,
}

impl<'a, Mi, V, P, const N: usize, const NX: usize>
    MissionSimulation<
        'a,
        Mi,
        V,
        P,
        IdealActuator,
        NoDisturbance,
        MeasureFn<NX>,
        fn(&P) -> bool,
        N,
        NX,
    >
where
    Mi: Mission<N>,
{
    /// A run of `policy` on `mission`, the reference (`reference`, a buffer sized for the
    /// policy's horizons, e.g. [`DualLoopDesign::reference`]) filled from the mission with
    /// `model`'s feed-forward; the other settings at their defaults (see the type).
    ///
    /// ```
    /// use dual_loop::vehicle::MissionSimulation;
    /// use dual_loop::{DualLoopDesign, DualLoopSettings, Helix, Outer, PathMission};
    /// use rov_alloc::ThrusterLayout;
    /// use rov_model::Rov5Dof;
    /// let design = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), DualLoopSettings::paper())?;
    /// let mission = PathMission::builder("eq40", Rov5Dof::paper(), Helix::eq40()).sample_time(0.5).samples(4).build()?;
    /// let mut policy = design.nmpc_loop(Outer::Lmpc)?;
    /// // Defaults: the mission's 4 samples, no actuator model, no disturbance, exact state.
    /// let trace = MissionSimulation::new(&mission, design.vehicle(), &mut policy, design.reference()).run()?;
    /// assert_eq!(trace.t.len(), 4);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn new(
        mission: &'a Mi,
        model: &'a V,
        policy: &'a mut P,
        reference: TrackingReference<N, NX>,
    ) -> Self {
        Self {
            mission,
            model,
            policy,
            reference,
            samples: mission.sample_count(),
            actuator: IdealActuator,
            disturbance: NoDisturbance,
            measure: measure_exactly::<NX>,
            probe: always_solved::<P>,
        }
    }
}

impl<'a, Mi, V, P, A, D, Fm, Pr, const N: usize, const NX: usize>
    MissionSimulation<'a, Mi, V, P, A, D, Fm, Pr, N, NX>
{
    /// Number of samples to run (default: the mission's [`Mission::sample_count`]).
    pub fn samples(mut self, samples: usize) -> Self {
        self.samples = samples;
        self
    }

    /// The actuator between the command and the plant (default [`IdealActuator`]); pass
    /// `&mut a` to read its state after the run.
    pub fn actuator<A2: Actuator<N>>(
        self,
        actuator: A2,
    ) -> MissionSimulation<'a, Mi, V, P, A2, D, Fm, Pr, N, NX> {
        MissionSimulation {
            mission: self.mission,
            model: self.model,
            policy: self.policy,
            reference: self.reference,
            samples: self.samples,
            actuator,
            disturbance: self.disturbance,
            measure: self.measure,
            probe: self.probe,
        }
    }

    /// The input disturbance added to the realised input (default [`NoDisturbance`]).
    pub fn disturbance<D2: Disturbance<N>>(
        self,
        disturbance: D2,
    ) -> MissionSimulation<'a, Mi, V, P, A, D2, Fm, Pr, N, NX> {
        MissionSimulation {
            mission: self.mission,
            model: self.model,
            policy: self.policy,
            reference: self.reference,
            samples: self.samples,
            actuator: self.actuator,
            disturbance,
            measure: self.measure,
            probe: self.probe,
        }
    }

    /// `measure(x, k, obs)` writes the policy's observation from the plant's state `x` at
    /// sample `k` (sensor noise, delays, a navigation filter's estimate); default: exactly.
    pub fn measure<Fm2>(self, measure: Fm2) -> MissionSimulation<'a, Mi, V, P, A, D, Fm2, Pr, N, NX>
    where
        Fm2: FnMut(&SVector<f64, NX>, usize, &mut SVector<f64, NX>),
    {
        MissionSimulation {
            mission: self.mission,
            model: self.model,
            policy: self.policy,
            reference: self.reference,
            samples: self.samples,
            actuator: self.actuator,
            disturbance: self.disturbance,
            measure,
            probe: self.probe,
        }
    }

    /// `probe(policy)` says whether the policy solved at a sample (e.g.
    /// [`SolvedLast::solved_last`]), for [`Trace::solves`]; default: every sample that
    /// returned a command counts as a solve.
    pub fn probe<Pr2: FnMut(&P) -> bool>(
        self,
        probe: Pr2,
    ) -> MissionSimulation<'a, Mi, V, P, A, D, Fm, Pr2, N, NX> {
        MissionSimulation {
            mission: self.mission,
            model: self.model,
            policy: self.policy,
            reference: self.reference,
            samples: self.samples,
            actuator: self.actuator,
            disturbance: self.disturbance,
            measure: self.measure,
            probe,
        }
    }
}

impl<Mi, V, P, A, D, Fm, Pr, const N: usize, const NX: usize>
    MissionSimulation<'_, Mi, V, P, A, D, Fm, Pr, N, NX>
where
    Mi: Mission<N>,
    V: FossenModel<N>,
    P: Policy<Obs = SVector<f64, NX>, Ref = TrackingReference<N, NX>, Out = SVector<f64, N>>,
    P::Error: core::fmt::Display,
    A: Actuator<N>,
    D: Disturbance<N>,
    Fm: FnMut(&SVector<f64, NX>, usize, &mut SVector<f64, NX>),
    Pr: FnMut(&P) -> bool,
    Const<N>: StateSize<NX>,
{
    /// Runs the mission.
    ///
    /// # Errors
    /// A run that had to stop (the mission's plant vehicle rejected, the plant left its
    /// domain, an actuator failed); a controller error at a sample is recorded in the
    /// trace's failures and the last command held.
    pub fn run(self) -> Result<Trace<NX, N>, Error> {
        self.run_keeping_trace().map_err(|stopped| stopped.error)
    }

    /// [`MissionSimulation::run`], keeping the samples recorded before a failure: a run
    /// that stops returns them with the error, so that the lead-up to the failure can be
    /// inspected and counted.
    ///
    /// # Errors
    /// [`StoppedMission`] with the partial trace (empty when the run could not start).
    pub fn run_keeping_trace(self) -> Result<Trace<NX, N>, Box<StoppedMission<NX, N>>> {
        let Self {
            mission,
            model,
            policy,
            reference,
            samples,
            actuator,
            disturbance,
            mut measure,
            probe,
        } = self;
        let not_started = |error: Error| {
            Box::new(StoppedMission {
                trace: Trace::default(),
                error,
            })
        };
        let plant = VehiclePlant::<_, N, NX>::new(mission.plant_vehicle(), mission.plant_current())
            .map_err(|e| not_started(e.into()))?;
        let sim = ClosedLoop::new(
            plant,
            SimSettings {
                dt: mission.sample_time(),
                substeps: 10,
                samples,
            },
        )
        .map_err(|e| not_started(e.into()))?
        .with_disturbance_per_substep(mission.disturbance_per_substep());
        let x0 = VehicleState::at_rest(mission.start_pose()).to_vector();
        sim.runner(x0, policy)
            .actuator(actuator)
            .disturbance(disturbance)
            .observe(SVector::zeros(), |x, k, _t, obs| measure(x, k, obs))
            .reference(reference, |k, _t, r| r.fill(mission, model, k))
            .probe(probe)
            .run_keeping_trace()
            .map_err(|stopped| {
                let StoppedRun { trace, error } = *stopped;
                Box::new(StoppedMission {
                    trace,
                    error: error.into(),
                })
            })
    }
}

/// The gain of one classical RK4 step on y' = lambda y: R(z) = 1 + z + z^2/2 + z^3/6 +
/// z^4/24 with z = h lambda.
fn rk4_gain(z: nalgebra::Complex<f64>) -> f64 {
    let one = nalgebra::Complex::new(1.0, 0.0);
    (one + z * (one + z * (one / 2.0 + z * (one / 6.0 + z / 24.0)))).norm()
}

/// The inner NMPC predicts the velocity error with one RK4 step per sample. A velocity
/// mode faster than that step (a tiny inertia beside its damping, or a long sample time)
/// makes the step's prediction grow without bound where the vehicle decays: the terminal
/// synthesis then fails as "unstabilisable". Checked on the continuous velocity dynamics
/// at rest, d nu_dot / d nu = -M^-1 dh/dnu (every eigenvalue lambda must give
/// |R(ts lambda)| <= 1), with the DOF, its rate and the longest sample time that works.
fn check_inner_step<V: FossenModel<N>, const N: usize>(
    vehicle: &V,
    ts: f64,
    substeps: usize,
) -> Result<(), Error> {
    let zero = SVector::<f64, N>::zeros();
    let a = -vehicle.mass_inverse() * vehicle.velocity_forces_jacobian(&zero, &zero);
    if !a.iter().all(|v| v.is_finite()) {
        return Err(Error::Design {
            field: "sample_time",
            reason: "the vehicle's velocity dynamics at rest (-M^-1 dh/dnu) are not finite".into(),
        });
    }
    // Only decaying modes: a mode that grows in continuous time is the vehicle's, not the
    // step's, and the terminal synthesis judges it.
    let eig: Vec<_> = mpc_core::linalg::eigenvalues(&a)
        .into_iter()
        .filter(|l| l.re <= 0.0)
        .collect();
    // The gain of one sample, `substeps` RK4 steps of ts / substeps.
    let gain = |ts: f64| {
        eig.iter()
            .map(|l| rk4_gain(*l * (ts / substeps as f64)).powi(substeps as i32))
            .fold(0.0, f64::max)
    };
    let unstable = |ts: f64| gain(ts) > 1.0 + 1e-9;
    if !unstable(ts) {
        return Ok(());
    }
    // The longest stable sample time (the stable interval of each ray from 0 in RK4's
    // stability region), by bisection.
    let (mut lo, mut hi) = (0.0, ts);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if unstable(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    let fastest = eig.iter().map(|l| l.norm()).fold(0.0, f64::max);
    // The DOF the fastest rate belongs to, by the diagonal of -M^-1 dh/dnu.
    let dofs = vehicle.dofs();
    let i = (0..N)
        .max_by(|&i, &j| a[(i, i)].abs().total_cmp(&a[(j, j)].abs()))
        .unwrap_or(0);
    Err(Error::Design {
        field: "sample_time",
        reason: format!(
            "the inner NMPC predicts with {} over sample_time = {ts} s, but the \
             vehicle's fastest velocity mode (mostly {}, rate {fastest:.4e} 1/s from its \
             inertia and damping, M and D) makes that step unstable (gain {:.3e} > 1): use \
             sample_time <= {lo:.4e} s (or more inner_substeps), or check the vehicle's \
             inertia and added mass on that DOF against its damping",
            if substeps == 1 {
                "one RK4 step".to_string()
            } else {
                format!("{substeps} RK4 steps (inner_substeps)")
            },
            dofs.dofs()[i].velocity_name(),
            gain(ts),
        ),
    })
}

/// The thrusters must hold the vehicle at rest at the zero pose: the inner loop's
/// feed-forward there is the restoring force g(0) (weight minus buoyancy, and the moments
/// of their centres), which must lie inside the thrust polytope.
fn check_holds_at_rest<V: FossenModel<N>, const N: usize>(
    vehicle: &V,
    polytope: &Polytope<N>,
) -> Result<(), Error> {
    let g = vehicle.restoring(&SVector::zeros());
    let margin = polytope.margin(&g);
    if margin.is_finite() && margin > 0.0 {
        return Ok(());
    }
    let dofs = vehicle.dofs();
    let i = g.iamax();
    Err(Error::Vehicle {
        quantity: "restoring forces (weight, buoyancy, centres of gravity and buoyancy) against the thrusters",
        reason: format!(
            "the thrusters cannot hold the vehicle at rest at the zero pose: that needs \
             tau = g(0) = {:?} (largest: {} {:.6e}), {} the thrust polytope{}",
            g.as_slice(),
            dofs.dofs()[i].force_name(),
            g[i],
            if margin.is_finite() {
                "outside"
            } else {
                "not comparable with"
            },
            if margin.is_finite() {
                format!(" by {:.6e}", -margin)
            } else {
                String::new()
            }
        ),
    })
}

/// A run and its tracking evaluation: the position error over the vehicle's translations,
/// the heading error (if it has a yaw), the solves and the failures. `Display` prints the
/// one-line summary every example prints, failures included. Exported with
/// [`MissionResult::to_csv`], and with serde under the `serde` feature.
#[derive(Debug, Clone)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct MissionResult<const NX: usize, const N: usize> {
    /// The mission's name.
    pub name: String,
    /// Every recorded signal.
    pub trace: Trace<NX, N>,
    /// Desired NED positions per sample (and one more at the end, for the final state); a
    /// translation the vehicle does not have is 0.
    pub desired: Vec<[f64; 3]>,
    /// Position error ||p - p_d|| over the vehicle's translations per recorded state
    /// (samples 0..=N), m.
    pub position_error: Vec<f64>,
    /// Heading error |psi - psi_d| wrapped to [0, pi] per recorded state, rad; empty for a
    /// vehicle without yaw.
    pub heading_error: Vec<f64>,
    /// Optimisations solved (the paper's iteration counter).
    pub solves: usize,
    /// Per sample, how the inner loop produced its output where it solved (`None`: held
    /// by the trigger, failed, or not reported); filled by [`DualLoopDesign::run`], empty
    /// from [`MissionResult::evaluate`].
    pub inner_outcomes: Vec<Option<InnerOutcome>>,
}

/// How often each fallback level acted in a run ([`MissionResult::fallbacks`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FallbackCounts {
    /// Full-problem solves that stopped at a limit (their best iterate was applied).
    pub not_converged: usize,
    /// Samples answered by the problem without the terminal set.
    pub without_terminal_set: usize,
    /// Samples answered by the terminal gain.
    pub terminal_gain: usize,
}

impl<const NX: usize, const N: usize> MissionResult<NX, N> {
    /// The run as CSV, one row per sample k (the final state has no command and is not a
    /// row): `t`, the state (`eta0` .. `eta{N-1}`, `nu0` .. `nu{N-1}`, in the vehicle's DOF
    /// order), the desired position (`xd, yd, zd`), the commanded and realised forces
    /// (`tau_cmd*`, `tau*`), `position_error`, `heading_error` (empty for a vehicle without
    /// yaw), `solved` and `failed` (0/1), through the csv crate's writer. Numbers are
    /// printed so that they read back to the same f64.
    ///
    /// # Errors
    /// [`Error::Sim`] with [`crate::SimError::Export`] if the writer fails (it writes to
    /// memory with rows of one width, so it does not in practice).
    ///
    /// # Example
    /// ```
    /// use dual_loop::{DualLoopDesign, DualLoopSettings, Helix, Outer, PathMission};
    /// use rov_alloc::ThrusterLayout;
    /// use rov_model::{OceanCurrent, Rov5Dof};
    /// use nalgebra::Vector5;
    /// let design = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), DualLoopSettings::paper())?;
    /// let mission = PathMission::builder("eq40", Rov5Dof::paper(), Helix::eq40())
    ///     .start(Vector5::new(-1.0, 7.0, 0.0, 0.0, 0.0))
    ///     .sample_time(0.5)
    ///     .samples(10)
    ///     .build()?;
    /// let run = design.run(&mission, &mut design.enmpc_loop(Outer::Lmpc)?)?;
    /// let csv = run.to_csv()?;
    /// let mut lines = csv.lines();
    /// assert!(lines.next().unwrap().starts_with("t,eta0,eta1,eta2,eta3,eta4,nu0,"));
    /// assert_eq!(lines.count(), 10); // one row per sample
    /// // std::fs::write("run.csv", csv)?; to keep it
    /// # Ok::<(), dual_loop::Error>(())
    /// ```
    pub fn to_csv(&self) -> Result<String, Error> {
        let n = N;
        let mut header = vec!["t".to_string()];
        header.extend((0..n).map(|i| format!("eta{i}")));
        header.extend((0..NX.saturating_sub(n)).map(|i| format!("nu{i}")));
        header.extend(["xd", "yd", "zd"].map(String::from));
        header.extend((0..n).map(|i| format!("tau_cmd{i}")));
        header.extend((0..n).map(|i| format!("tau{i}")));
        header.extend(["position_error", "heading_error", "solved", "failed"].map(String::from));
        let export = |message: String| Error::Sim(crate::SimError::Export { message });
        let mut w = csv::Writer::from_writer(Vec::new());
        w.write_record(&header).map_err(|e| export(e.to_string()))?;
        let rows = self
            .trace
            .t
            .len()
            .min(self.trace.commanded.len())
            .min(self.trace.realised.len());
        let mut row = Vec::with_capacity(header.len());
        for k in 0..rows {
            row.clear();
            row.push(format!("{:?}", self.trace.t[k]));
            match self.trace.x.get(k) {
                Some(x) => row.extend(x.iter().map(|v| format!("{v:?}"))),
                None => row.extend((0..NX).map(|_| String::new())),
            }
            let d = self.desired.get(k).copied().unwrap_or([f64::NAN; 3]);
            row.extend(d.iter().map(|v| format!("{v:?}")));
            row.extend(self.trace.commanded[k].iter().map(|v| format!("{v:?}")));
            row.extend(self.trace.realised[k].iter().map(|v| format!("{v:?}")));
            let e = self.position_error.get(k).copied().unwrap_or(f64::NAN);
            row.push(format!("{e:?}"));
            // Empty for a vehicle without yaw.
            row.push(
                self.heading_error
                    .get(k)
                    .map_or(String::new(), |h| format!("{h:?}")),
            );
            let step = self.trace.steps.get(k);
            row.push(u8::from(step.is_some_and(|s| s.solved)).to_string());
            row.push(u8::from(step.is_some_and(|s| s.failed)).to_string());
            w.write_record(&row).map_err(|e| export(e.to_string()))?;
        }
        let bytes = w.into_inner().map_err(|e| export(e.to_string()))?;
        String::from_utf8(bytes).map_err(|e| export(e.to_string()))
    }

    /// How often each fallback level acted.
    ///
    /// ```
    /// # use dual_loop::{DualLoopDesign, DualLoopSettings, Helix, Outer, PathMission};
    /// # use rov_alloc::ThrusterLayout;
    /// # use rov_model::Rov5Dof;
    /// # use nalgebra::Vector5;
    /// # let design = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), DualLoopSettings::paper())?;
    /// # // The eq. 40 helix from 6 m off its start, 20 samples (10 s) of LMPC + ENMPC.
    /// # let mission = PathMission::builder("eq40", Rov5Dof::paper(), Helix::eq40())
    /// #     .start(Vector5::new(0.0, 6.0, 0.0, 0.0, 0.0))
    /// #     .sample_time(0.5)
    /// #     .samples(20)
    /// #     .build()?;
    /// # let result = design.run(&mission, &mut design.enmpc_loop(Outer::Lmpc)?)?;
    /// let f = result.fallbacks();
    /// // Each fallback level is counted in the samples that used it (none needed its last
    /// // resort, the terminal gain, in this still-water run).
    /// assert!(f.not_converged + f.without_terminal_set + f.terminal_gain <= result.samples());
    /// assert_eq!(f.terminal_gain, 0);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn fallbacks(&self) -> FallbackCounts {
        let mut c = FallbackCounts::default();
        for o in self.inner_outcomes.iter().flatten() {
            match o {
                InnerOutcome::Solved(_) if o.is_nominal() => {}
                InnerOutcome::Solved(_) => c.not_converged += 1,
                InnerOutcome::WithoutTerminalSet(_) => c.without_terminal_set += 1,
                InnerOutcome::TerminalGain => c.terminal_gain += 1,
            }
        }
        c
    }

    /// Evaluates a trace of `mission` (what each component means comes from the mission's
    /// vehicle, [`rov_model::FossenModel::dofs`]).
    pub fn evaluate<Mi: Mission<N>>(mission: &Mi, trace: Trace<NX, N>) -> Self {
        let dofs = mission.plant_vehicle().dofs();
        let desired: Vec<[f64; 3]> = (0..trace.x.len())
            .map(|k| dofs.position(mission.desired_pose(k).as_slice()))
            .collect();
        let actual: Vec<[f64; 3]> = trace
            .x
            .iter()
            .map(|x| dofs.position(&x.as_slice()[..N]))
            .collect();
        let heading_error = match dofs.heading() {
            Some(h) => trace
                .x
                .iter()
                .enumerate()
                .map(|(k, x)| rov_model::wrap_angle(x[h] - mission.desired_pose(k)[h]).abs())
                .collect(),
            None => Vec::new(),
        };
        Self {
            name: mission.name().to_string(),
            position_error: distance_series(&actual, &desired),
            heading_error,
            solves: trace.solves(),
            inner_outcomes: Vec::new(),
            desired,
            trace,
        }
    }

    /// Avg / Max / Min / RMSE of the position error over the samples with t in [t0, t1).
    ///
    /// ```
    /// # use dual_loop::{DualLoopDesign, DualLoopSettings, Helix, Outer, PathMission};
    /// # use rov_alloc::ThrusterLayout;
    /// # use rov_model::Rov5Dof;
    /// # use nalgebra::Vector5;
    /// # let design = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), DualLoopSettings::paper())?;
    /// # // The eq. 40 helix from 6 m off its start, 20 samples (10 s) of LMPC + ENMPC.
    /// # let mission = PathMission::builder("eq40", Rov5Dof::paper(), Helix::eq40())
    /// #     .start(Vector5::new(0.0, 6.0, 0.0, 0.0, 0.0))
    /// #     .sample_time(0.5)
    /// #     .samples(20)
    /// #     .build()?;
    /// # let result = design.run(&mission, &mut design.enmpc_loop(Outer::Lmpc)?)?;
    /// let first = result.stats(0.0, 5.0).unwrap();       // the first 5 s
    /// let last = result.stats(5.0, 10.0).unwrap();
    /// assert!(last.avg < first.avg);                        // converging onto the helix
    /// assert!(first.min <= first.avg && first.avg <= first.max);
    /// assert!(result.stats(50.0, 60.0).is_none());          // an empty window
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn stats(&self, t0: f64, t1: f64) -> Option<ErrorStats> {
        window_stats(&self.trace.t, &self.position_error, t0, t1)
    }

    /// The same from t0 to the end of the run (the steady-state window).
    ///
    /// ```
    /// # use dual_loop::{DualLoopDesign, DualLoopSettings, Helix, Outer, PathMission};
    /// # use rov_alloc::ThrusterLayout;
    /// # use rov_model::Rov5Dof;
    /// # use nalgebra::Vector5;
    /// # let design = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), DualLoopSettings::paper())?;
    /// # // The eq. 40 helix from 6 m off its start, 20 samples (10 s) of LMPC + ENMPC.
    /// # let mission = PathMission::builder("eq40", Rov5Dof::paper(), Helix::eq40())
    /// #     .start(Vector5::new(0.0, 6.0, 0.0, 0.0, 0.0))
    /// #     .sample_time(0.5)
    /// #     .samples(20)
    /// #     .build()?;
    /// # let result = design.run(&mission, &mut design.enmpc_loop(Outer::Lmpc)?)?;
    /// let tail = result.stats_from(7.5).unwrap();
    /// assert_eq!(tail.count, 5);                            // samples at 7.5, 8, ..., 9.5 s
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn stats_from(&self, t0: f64) -> Option<ErrorStats> {
        self.stats(t0, f64::INFINITY)
    }

    /// Avg / Max / Min / RMSE of the heading error (rad) over t in [t0, t1); `None` for a
    /// vehicle without yaw or an empty window.
    ///
    /// ```
    /// # use dual_loop::{DualLoopDesign, DualLoopSettings, Helix, Outer, PathMission};
    /// # use rov_alloc::ThrusterLayout;
    /// # use rov_model::Rov5Dof;
    /// # use nalgebra::Vector5;
    /// # let design = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), DualLoopSettings::paper())?;
    /// # // The eq. 40 helix from 6 m off its start, 20 samples (10 s) of LMPC + ENMPC.
    /// # let mission = PathMission::builder("eq40", Rov5Dof::paper(), Helix::eq40())
    /// #     .start(Vector5::new(0.0, 6.0, 0.0, 0.0, 0.0))
    /// #     .sample_time(0.5)
    /// #     .samples(20)
    /// #     .build()?;
    /// # let result = design.run(&mission, &mut design.enmpc_loop(Outer::Lmpc)?)?;
    /// let h = result.heading_stats(0.0, 10.0).unwrap();    // the paper ROV has yaw
    /// assert!(h.max >= 0.0 && h.max < std::f64::consts::PI);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn heading_stats(&self, t0: f64, t1: f64) -> Option<ErrorStats> {
        window_stats(&self.trace.t, &self.heading_error, t0, t1)
    }

    /// The position error after the last sample, m.
    ///
    /// ```
    /// # use dual_loop::{DualLoopDesign, DualLoopSettings, Helix, Outer, PathMission};
    /// # use rov_alloc::ThrusterLayout;
    /// # use rov_model::Rov5Dof;
    /// # use nalgebra::Vector5;
    /// # let design = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), DualLoopSettings::paper())?;
    /// # // The eq. 40 helix from 6 m off its start, 20 samples (10 s) of LMPC + ENMPC.
    /// # let mission = PathMission::builder("eq40", Rov5Dof::paper(), Helix::eq40())
    /// #     .start(Vector5::new(0.0, 6.0, 0.0, 0.0, 0.0))
    /// #     .sample_time(0.5)
    /// #     .samples(20)
    /// #     .build()?;
    /// # let result = design.run(&mission, &mut design.enmpc_loop(Outer::Lmpc)?)?;
    /// assert!(result.final_error() < 6.0);                 // started 6 m off the path
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn final_error(&self) -> f64 {
        self.position_error.last().copied().unwrap_or(f64::NAN)
    }

    /// Samples run.
    ///
    /// ```
    /// # use dual_loop::{DualLoopDesign, DualLoopSettings, Helix, Outer, PathMission};
    /// # use rov_alloc::ThrusterLayout;
    /// # use rov_model::Rov5Dof;
    /// # use nalgebra::Vector5;
    /// # let design = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), DualLoopSettings::paper())?;
    /// # // The eq. 40 helix from 6 m off its start, 20 samples (10 s) of LMPC + ENMPC.
    /// # let mission = PathMission::builder("eq40", Rov5Dof::paper(), Helix::eq40())
    /// #     .start(Vector5::new(0.0, 6.0, 0.0, 0.0, 0.0))
    /// #     .sample_time(0.5)
    /// #     .samples(20)
    /// #     .build()?;
    /// # let result = design.run(&mission, &mut design.enmpc_loop(Outer::Lmpc)?)?;
    /// assert_eq!(result.samples(), 20);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn samples(&self) -> usize {
        self.trace.t.len()
    }

    /// Samples on which the controller failed (the previous command was held).
    ///
    /// ```
    /// # use dual_loop::{DualLoopDesign, DualLoopSettings, Helix, Outer, PathMission};
    /// # use rov_alloc::ThrusterLayout;
    /// # use rov_model::Rov5Dof;
    /// # use nalgebra::Vector5;
    /// # let design = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), DualLoopSettings::paper())?;
    /// # // The eq. 40 helix from 6 m off its start, 20 samples (10 s) of LMPC + ENMPC.
    /// # let mission = PathMission::builder("eq40", Rov5Dof::paper(), Helix::eq40())
    /// #     .start(Vector5::new(0.0, 6.0, 0.0, 0.0, 0.0))
    /// #     .sample_time(0.5)
    /// #     .samples(20)
    /// #     .build()?;
    /// # let result = design.run(&mission, &mut design.enmpc_loop(Outer::Lmpc)?)?;
    /// assert_eq!(result.failure_count(), 0);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn failure_count(&self) -> usize {
        self.trace.failures.len()
    }

    /// Failed samples over samples run (0 for an empty run).
    ///
    /// ```
    /// # use dual_loop::{DualLoopDesign, DualLoopSettings, Helix, Outer, PathMission};
    /// # use rov_alloc::ThrusterLayout;
    /// # use rov_model::Rov5Dof;
    /// # use nalgebra::Vector5;
    /// # let design = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), DualLoopSettings::paper())?;
    /// # // The eq. 40 helix from 6 m off its start, 20 samples (10 s) of LMPC + ENMPC.
    /// # let mission = PathMission::builder("eq40", Rov5Dof::paper(), Helix::eq40())
    /// #     .start(Vector5::new(0.0, 6.0, 0.0, 0.0, 0.0))
    /// #     .sample_time(0.5)
    /// #     .samples(20)
    /// #     .build()?;
    /// # let result = design.run(&mission, &mut design.enmpc_loop(Outer::Lmpc)?)?;
    /// assert_eq!(result.failure_rate(), 0.0);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn failure_rate(&self) -> f64 {
        self.failure_count() as f64 / self.samples().max(1) as f64
    }

    /// Largest magnitude of any actuator channel (thruster force) over the run.
    ///
    /// ```
    /// # use dual_loop::{DualLoopDesign, DualLoopSettings, Helix, Outer, PathMission};
    /// # use rov_alloc::ThrusterLayout;
    /// # use rov_model::Rov5Dof;
    /// # use nalgebra::Vector5;
    /// # let design = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), DualLoopSettings::paper())?;
    /// # // The eq. 40 helix from 6 m off its start, 20 samples (10 s) of LMPC + ENMPC.
    /// # let mission = PathMission::builder("eq40", Rov5Dof::paper(), Helix::eq40())
    /// #     .start(Vector5::new(0.0, 6.0, 0.0, 0.0, 0.0))
    /// #     .sample_time(0.5)
    /// #     .samples(20)
    /// #     .build()?;
    /// # let result = design.run(&mission, &mut design.enmpc_loop(Outer::Lmpc)?)?;
    /// // The design's thrusters: never beyond the paper's 3600 N limit.
    /// assert!(result.max_actuator() <= 3600.0 + 1e-6);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn max_actuator(&self) -> f64 {
        self.trace
            .actuators
            .iter()
            .flatten()
            .fold(0.0, |m: f64, v| m.max(v.abs()))
    }
}

impl<const NX: usize, const N: usize> core::fmt::Display for MissionResult<NX, N> {
    /// `helix: position error avg 0.0123 m, max 0.4567 m, final 0.0100 m; heading max 1.2
    /// deg; 340/800 solves; 0 failures (0.0 %); max thrust 12.3`.
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{}: position error ", self.name)?;
        match self.stats(f64::NEG_INFINITY, f64::INFINITY) {
            Some(s) => write!(f, "avg {:.4} m, max {:.4} m", s.avg, s.max)?,
            None => write!(f, "not finite")?,
        }
        write!(f, ", final {:.4} m", self.final_error())?;
        if let Some(h) = self.heading_stats(f64::NEG_INFINITY, f64::INFINITY) {
            write!(f, "; heading max {:.2} deg", h.max.to_degrees())?;
        }
        write!(
            f,
            "; {}/{} solves; {} failures ({:.1} %)",
            self.solves,
            self.samples(),
            self.failure_count(),
            100.0 * self.failure_rate(),
        )?;
        let fb = self.fallbacks();
        if fb != FallbackCounts::default() {
            write!(
                f,
                "; fallbacks: {} without terminal set, {} terminal gain, {} not converged",
                fb.without_terminal_set, fb.terminal_gain, fb.not_converged
            )?;
        }
        write!(f, "; max thrust {:.3}", self.max_actuator())
    }
}

impl Outer {
    /// The DNN outer policy around `mlp`.
    pub fn dnn(mlp: Mlp) -> Self {
        Self::Dnn(Box::new(mlp))
    }
}
