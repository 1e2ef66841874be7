//! The layers of the vehicle dual loop: outer LMPC, outer DNN and its feature map, inner
//! NMPC, the thrusters in front of the plant, and the reference they all read.

use crate::error::velocity_name;
use crate::vehicle::mission::Mission;
use crate::vehicle::settings::DualLoopSettings;
use crate::{Actuator, Error};
use control_core::{DofSet, Policy, Polytope, Predictive, Rk4, Signal};
use mpc_core::{
    Lmpc, LmpcConstraints, LmpcSettings, Nmpc, NmpcConstraints, NmpcSettings, QpSettings,
    Reference, SolveStatus, StateBox, TerminalSet,
};
use nalgebra::{Const, SMatrix, SVector};
use nn_infer::Mlp;
use rov_alloc::ThrustAllocator;
use rov_model::{
    FossenModel, FrozenKinematics, OuterKinematicModel, StateSize, VehicleState,
    VelocityErrorDynamics, pose_error, yaw_shift,
};

/// The reference every layer receives each sample: the desired poses over the outer
/// horizon, and the desired states [eta_d; nu_d] with their feed-forward forces over the
/// inner horizon.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackingReference<const N: usize, const NX: usize> {
    /// eta_d(k), ..., eta_d(k + outer horizon).
    pub poses: Vec<SVector<f64, N>>,
    /// [eta_d; nu_ref] and tau_ff(nu_ref) over k..k + inner horizon.
    pub states: Reference<NX, N>,
}

impl<const N: usize, const NX: usize> Signal for TrackingReference<N, NX> {
    fn signal(&self) -> &[f64] {
        self.poses[0].as_slice()
    }
}

impl<const N: usize, const NX: usize> TrackingReference<N, NX>
where
    Const<N>: StateSize<NX>,
{
    /// A zero reference for the given horizons (at least 1 each).
    pub fn new(outer_horizon: usize, inner_horizon: usize) -> Self {
        Self {
            poses: vec![SVector::zeros(); outer_horizon.max(1) + 1],
            states: Reference::constant(SVector::zeros(), SVector::zeros(), inner_horizon.max(1)),
        }
    }

    /// Sized for `settings`' horizons.
    pub fn for_settings(settings: &DualLoopSettings<N>) -> Self {
        Self::new(settings.outer_horizon, settings.inner_horizon)
    }

    /// Fills the reference for sample k of `mission` (feed-forward from `vehicle`, the
    /// controllers' model, in still water).
    pub fn fill<M: Mission<N>, V: FossenModel<N>>(&mut self, mission: &M, vehicle: &V, k: usize) {
        for (i, p) in self.poses.iter_mut().enumerate() {
            *p = mission.desired_pose(k + i);
        }
        let n = self.states.u.len();
        for i in 0..=n {
            let eta = mission.desired_pose(k + i);
            let nu = mission.desired_body_velocity(k + i);
            self.states.x[i] = VehicleState::new(eta, nu).to_vector();
            if i < n {
                self.states.u[i] = vehicle.feed_forward(&eta, &nu, &SVector::zeros());
            }
        }
    }
}

/// QP settings with the settings' backend.
fn qp_settings<const N: usize>(settings: &DualLoopSettings<N>) -> QpSettings {
    QpSettings {
        backend: settings.backend,
        ..Default::default()
    }
}

/// The measured body velocity nu of x = [eta; nu]: what the outer loop's increment is
/// added to ([`crate::IncrementOnMeasured`]).
pub fn measured_velocity<const N: usize, const NX: usize>(x: &SVector<f64, NX>) -> SVector<f64, N>
where
    Const<N>: StateSize<NX>,
{
    VehicleState::<N>::from_vector(x).nu
}

/// The dual loop tracks positions: a vehicle needs at least one translation.
pub(crate) fn check_dofs<const N: usize>(dofs: &DofSet<N>) -> Result<(), Error> {
    if dofs.linear_count() > 0 {
        Ok(())
    } else {
        Err(Error::Dofs(format!(
            "{:?} has no translation (surge, sway or heave): the dual loop tracks positions",
            dofs.dofs()
        )))
    }
}

/// The outer LMPC (eq. 13-20 of the paper): x = [eta; nu(k-1)] with the *measured* nu as
/// nu(k-1), input dnu, J frozen at the current pose, cost sum ||eta - eta_d||^2_Qo +
/// ||dnu||^2_Ro, box limits on dnu and on nu. Every reference angle (the vehicle's
/// rotations, [`DofSet::angular`]) is shifted by whole turns next to the vehicle's
/// ([`yaw_shift`]), so an unwrapped heading never sends it around.
///
/// ```
/// use control_core::Policy;
/// use dual_loop::{DualLoopSettings, OuterLmpc, TrackingReference};
/// use rov_model::Rov5Dof;
/// use nalgebra::{SVector, Vector5};
/// let settings = DualLoopSettings::<5>::paper();
/// let mut outer: OuterLmpc<_, 5, 10> = OuterLmpc::new(Rov5Dof::paper(), &settings)?;
/// // At rest 1 m short of a reference that is ahead along surge: the LMPC asks for speed.
/// let mut reference = TrackingReference::<5, 10>::for_settings(&settings);
/// for pose in reference.poses.iter_mut() {
///     *pose = Vector5::new(1.0, 0.0, 0.0, 0.0, 0.0);
/// }
/// let nu_d = outer.act(&SVector::<f64, 10>::zeros(), &reference)?;
/// assert!(nu_d[0] > 0.0 && nu_d[0] <= settings.increment_limit[0] + 1e-9);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub struct OuterLmpc<V, const N: usize, const NX: usize> {
    lmpc: Lmpc<FrozenKinematics<N, NX>, NX, N, N>,
    kin: OuterKinematicModel<V, N, NX>,
    dofs: DofSet<N>,
    y_ref: Vec<SVector<f64, N>>,
}

impl<V: FossenModel<N>, const N: usize, const NX: usize> OuterLmpc<V, N, NX>
where
    Const<N>: StateSize<NX>,
{
    /// The outer LMPC for `vehicle` with `settings` (checked here).
    ///
    /// # Errors
    /// Invalid settings, a vehicle without translations, construction errors of the LMPC.
    pub fn new(vehicle: V, settings: &DualLoopSettings<N>) -> Result<Self, Error> {
        Self::with_qp(vehicle, settings, qp_settings(settings))
    }

    /// [`OuterLmpc::new`] with other QP settings (the tests stop the QP early).
    pub(crate) fn with_qp(
        vehicle: V,
        settings: &DualLoopSettings<N>,
        qp: QpSettings,
    ) -> Result<Self, Error> {
        settings.validate()?;
        let dofs = vehicle.dofs();
        check_dofs(&dofs)?;
        let kin = OuterKinematicModel::<_, N, NX>::new(vehicle, settings.sample_time)?;
        let model = kin.frozen_at(&SVector::zeros())?;
        let input = Polytope::symmetric_box(&settings.increment_limit)?;
        let nu_max = settings.velocity_limit;
        let lower = SVector::<f64, NX>::from_fn(|i, _| {
            if i < N {
                f64::NEG_INFINITY
            } else {
                -nu_max[i - N]
            }
        });
        let constraints = LmpcConstraints {
            input: Some(input),
            rate: None,
            state_box: Some(StateBox {
                lower,
                upper: -lower,
            }),
            state_box_penalty: settings.velocity_limit_penalty,
        };
        let c = SMatrix::<f64, N, NX>::from_fn(|r, c| if r == c { 1.0 } else { 0.0 });
        let lmpc_settings = LmpcSettings {
            horizon: settings.outer_horizon,
            qo: SMatrix::from_diagonal(&settings.pose_weight),
            ro: SMatrix::from_diagonal(&settings.increment_weight),
            qp,
            ..Default::default()
        };
        Ok(Self {
            lmpc: Lmpc::new(model, c, lmpc_settings, constraints)?,
            kin,
            dofs,
            y_ref: vec![SVector::zeros(); settings.outer_horizon],
        })
    }

    /// The wrapped LMPC (solve statistics, predictions).
    pub fn lmpc(&self) -> &Lmpc<FrozenKinematics<N, NX>, NX, N, N> {
        &self.lmpc
    }

    /// One LMPC solve: the velocity increment for state x and reference poses
    /// (`poses[0]` = now, then one per horizon step).
    ///
    /// # Errors
    /// Too few poses, kinematics and solver errors; [`Error::Infeasible`] where the limits
    /// cannot be met, [`Error::NotConverged`] where the QP stopped before converging.
    pub fn increment(
        &mut self,
        x: &SVector<f64, NX>,
        poses: &[SVector<f64, N>],
    ) -> Result<SVector<f64, N>, Error> {
        if poses.len() <= self.y_ref.len() {
            return Err(Error::Size {
                what: "outer LMPC reference poses",
                expected: self.y_ref.len() + 1,
                got: poses.len(),
            });
        }
        let VehicleState { eta, nu } = VehicleState::from_vector(x);
        *self.lmpc.model_mut() = self.kin.frozen_at(&eta)?;
        for (i, y) in self.y_ref.iter_mut().enumerate() {
            *y = poses[i + 1];
        }
        for a in self.dofs.angular() {
            let shift = yaw_shift(eta[a], poses[0][a]);
            for y in self.y_ref.iter_mut() {
                y[a] += shift;
            }
        }
        let x0 = OuterKinematicModel::<V, N, NX>::state(&eta, &nu);
        match self.lmpc.solve(&x0, 0, &self.y_ref) {
            Ok(info) if info.status == mpc_core::SolveStatus::Converged => {
                Ok(self.lmpc.predicted_inputs()[0])
            }
            // A QP stopped at its iteration limit is no plan (measured: an increment of
            // 1.5e9 m/s against a limit of 0.08, at a state a DAgger student drove to).
            Ok(info) => Err(Error::NotConverged {
                layer: "outer LMPC",
                status: info.status,
                qp_iterations: info.qp_iterations,
                violation: info.constraint_violation,
            }),
            Err(mpc_core::Error::InfeasibleConstraint { violation, .. }) => {
                // The state is [eta; nu(k-1)]: only the velocity half is boxed.
                let (constraint, measured) = match violation.family {
                    mpc_core::ConstraintFamily::StateBox if violation.index >= N => (
                        format!(
                            "velocity limit on {}",
                            velocity_name(&self.dofs, violation.index - N)
                        ),
                        Some(x0[violation.index]),
                    ),
                    mpc_core::ConstraintFamily::InputPolytope => {
                        ("velocity increment limits".to_string(), None)
                    }
                    f => (format!("{f} entry {}", violation.index), None),
                };
                Err(Error::Infeasible {
                    layer: "outer LMPC",
                    constraint,
                    violation,
                    measured,
                })
            }
            Err(e) => Err(e.into()),
        }
    }
}

impl<V: FossenModel<N>, const N: usize, const NX: usize> Policy for OuterLmpc<V, N, NX>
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
        self.increment(x, &r.poses)
    }
    fn reset(&mut self) {
        self.lmpc.reset();
    }
}

/// The DNN's input (Sec. 3.1.1 of the paper), 4N numbers: [nu(k-1), e(k-1), e(k), nu(k)].
///
/// e = eta - eta_d with the angles wrapped, and its **position part expressed in the body
/// frame** of the current attitude: e_p = J1(eta)^T (p - p_d), with J1 the block of the
/// vehicle's own J(eta) on its translations ([`DofSet::linear`]; the 3x3 rotation for a
/// vehicle with surge, sway and heave, the planar one for a surface vessel). Which
/// components are angles comes from the vehicle's [`DofSet`]. The paper leaves the frame
/// open; in the earth frame the map
/// from error to body-velocity increment depends on the heading, which is not an input
/// (measured on the paper's ROV: earth-frame features diverged in closed loop).
/// docs/reproduction.md records the choice.
#[derive(Debug, Clone)]
pub struct FeatureMap<V, const N: usize> {
    vehicle: V,
    dofs: DofSet<N>,
    prev: Option<(SVector<f64, N>, SVector<f64, N>)>,
    features: Vec<f64>,
}

impl<V: FossenModel<N>, const N: usize> FeatureMap<V, N> {
    /// The feature map of `vehicle` (only its kinematics J(eta) are used).
    pub fn new(vehicle: V) -> Self {
        Self {
            dofs: vehicle.dofs(),
            vehicle,
            prev: None,
            features: vec![0.0; 4 * N],
        }
    }

    /// Number of features, 4N.
    pub fn len(&self) -> usize {
        4 * N
    }

    /// Always false (there are 4N >= 4 features).
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Features for pose eta, velocity nu and desired pose eta_d; remembers nu and the
    /// error for the next sample (on the first sample the previous values equal the
    /// current ones).
    ///
    /// # Errors
    /// The vehicle's kinematics errors (Euler-angle singularity, non-finite pose).
    pub fn features(
        &mut self,
        eta: &SVector<f64, N>,
        nu: &SVector<f64, N>,
        eta_d: &SVector<f64, N>,
    ) -> Result<&[f64], Error> {
        let dofs = &self.dofs;
        let e = pose_error(dofs, eta, eta_d);
        let (nu_prev, e_prev) = self.prev.unwrap_or((*nu, e));
        self.prev = Some((*nu, e));
        let j = self.vehicle.kinematics(eta)?;
        // e_p,body = J1^T e_p with J1 = J on the translations (rows and columns).
        let to_body = |e: &SVector<f64, N>| -> SVector<f64, N> {
            let mut out = *e;
            for c in dofs.linear() {
                out[c] = dofs.linear().map(|r| j[(r, c)] * e[r]).sum();
            }
            out
        };
        let f = &mut self.features;
        f[..N].copy_from_slice(nu_prev.as_slice());
        f[N..2 * N].copy_from_slice(to_body(&e_prev).as_slice());
        f[2 * N..3 * N].copy_from_slice(to_body(&e).as_slice());
        f[3 * N..].copy_from_slice(nu.as_slice());
        Ok(&self.features)
    }

    /// Forgets the previous sample.
    pub fn reset(&mut self) {
        self.prev = None;
    }
}

/// The outer DNN (Sec. 3.1.1): [`FeatureMap`] -> network -> dnu, held to the same limits
/// as the LMPC it replaces: |dnu_i| <= `increment_limit_i`, and the next velocity nu + dnu
/// inside |nu_i| <= `velocity_limit_i` (approached at the increment rate when the measured
/// velocity is outside, the least violation a soft box would also choose). A non-finite
/// network output is an error, not a command. The LMPC's weights and horizon act on the
/// DNN through its teacher (training), not at run time.
pub struct OuterDnn<V, const N: usize, const NX: usize> {
    mlp: Mlp,
    map: FeatureMap<V, N>,
    out: SVector<f64, N>,
    increment_limit: SVector<f64, N>,
    velocity_limit: SVector<f64, N>,
}

impl<V: FossenModel<N>, const N: usize, const NX: usize> OuterDnn<V, N, NX>
where
    Const<N>: StateSize<NX>,
{
    /// Wraps a 4N -> ... -> N network for `vehicle`, limited by `settings`' increment and
    /// velocity limits.
    ///
    /// # Errors
    /// [`Error::Size`] when the network's widths are not 4N and N; [`Error::Dofs`] for a
    /// vehicle without translations; invalid settings.
    pub fn new(vehicle: V, mlp: Mlp, settings: &DualLoopSettings<N>) -> Result<Self, Error> {
        settings.validate()?;
        check_dofs(&vehicle.dofs())?;
        if mlp.inputs() != 4 * N {
            return Err(Error::Size {
                what: "outer DNN inputs (4 N)",
                expected: 4 * N,
                got: mlp.inputs(),
            });
        }
        if mlp.outputs() != N {
            return Err(Error::Size {
                what: "outer DNN outputs (N)",
                expected: N,
                got: mlp.outputs(),
            });
        }
        Ok(Self {
            mlp,
            map: FeatureMap::new(vehicle),
            out: SVector::zeros(),
            increment_limit: settings.increment_limit,
            velocity_limit: settings.velocity_limit,
        })
    }

    /// The network.
    pub fn network(&self) -> &Mlp {
        &self.mlp
    }
}

impl<V: FossenModel<N>, const N: usize, const NX: usize> Policy for OuterDnn<V, N, NX>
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
        let VehicleState { eta, nu } = VehicleState::from_vector(x);
        let f = self.map.features(&eta, &nu, &r.poses[0])?;
        self.mlp.forward(f, self.out.as_mut_slice())?;
        control_core::check_finite("outer DNN output", self.out.as_slice())?;
        for i in 0..N {
            let (dnu, v) = (self.increment_limit[i], self.velocity_limit[i]);
            let next = (nu[i] + self.out[i]).clamp(-v, v);
            self.out[i] = (next - nu[i]).clamp(-dnu, dnu);
        }
        Ok(self.out)
    }
    fn reset(&mut self) {
        self.map.reset();
    }
}

/// Either outer policy.
pub enum OuterPolicy<V, const N: usize, const NX: usize> {
    /// LMPC (the DNN's teacher).
    Lmpc(Box<OuterLmpc<V, N, NX>>),
    /// The trained DNN.
    Dnn(Box<OuterDnn<V, N, NX>>),
}

impl<V: FossenModel<N>, const N: usize, const NX: usize> Policy for OuterPolicy<V, N, NX>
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
        match self {
            Self::Lmpc(p) => p.act(x, r),
            Self::Dnn(p) => p.act(x, r),
        }
    }
    fn reset(&mut self) {
        match self {
            Self::Lmpc(p) => p.reset(),
            Self::Dnn(p) => p.reset(),
        }
    }
}

/// The inner loop's error model: RK4 (one step of Ts) over the velocity-error dynamics
/// (eq. 24), about rest until an operating point is set.
pub(crate) fn inner_model<V: FossenModel<N>, const N: usize>(
    vehicle: V,
    ts: f64,
    substeps: usize,
) -> Result<Rk4<VelocityErrorDynamics<V, N>>, Error> {
    let err = VelocityErrorDynamics::new(vehicle, SVector::zeros(), SVector::zeros())?;
    Ok(Rk4::new(err, ts, substeps)?)
}

/// How the inner loop produced its output at a sample (see [`InnerNmpc`]'s fallback
/// chain and [`crate::vehicle::InnerFallback`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum InnerOutcome {
    /// The full problem (terminal set included) was solved; the status says whether it
    /// converged or stopped at a limit with its best iterate.
    Solved(SolveStatus),
    /// The full problem failed and the problem without the terminal-set constraint (the
    /// terminal penalty P kept) was solved.
    WithoutTerminalSet(SolveStatus),
    /// Both failed: the terminal LQR gain on the error around the feed-forward, tau =
    /// tau_ff + s K (nu - nu_d), with s in [0, 1] the largest that keeps tau in the thrust
    /// polytope.
    TerminalGain,
}

impl InnerOutcome {
    /// Whether an optimisation was solved to convergence with every constraint.
    pub fn is_nominal(&self) -> bool {
        matches!(
            self,
            Self::Solved(SolveStatus::Converged | SolveStatus::RealTimeIteration)
        )
    }
}

/// Which problem the inner loop's last output came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Active {
    Full,
    Relaxed,
    Gain,
}

/// The inner velocity NMPC (eq. 24-30, dtau reading): error dynamics about nu_d at the
/// measured pose, input dtau = tau - tau_ff(nu_d) (the input polytope is shifted by tau_ff
/// every solve, so it bounds the total force), Q, R and P from the Theorem-1 terminal set
/// (one object, so they cannot drift apart) and optionally its level set. Output: tau.
///
/// A failed solve goes down the fallback chain of the settings' `inner_fallback`: the
/// problem without the terminal-set constraint, then the terminal gain K on the error;
/// only when every enabled level fails is the error returned (and the simulator holds the
/// last command). [`InnerNmpc::last_outcome`] says which level acted.
pub struct InnerNmpc<V, const N: usize, const NX: usize> {
    nmpc: Nmpc<Rk4<VelocityErrorDynamics<V, N>>, N, N>,
    /// The same problem without the terminal-set constraint (fallback level 1).
    relaxed: Option<Box<Nmpc<Rk4<VelocityErrorDynamics<V, N>>, N, N>>>,
    /// The terminal gain K for the last fallback level (`None`: disabled).
    gain: Option<SMatrix<f64, N, N>>,
    polytope: Polytope<N>,
    dofs: DofSet<N>,
    zero: Reference<N, N>,
    planned: Vec<SVector<f64, N>>,
    planned_dtau: Vec<SVector<f64, N>>,
    active: Active,
    last: Option<InnerOutcome>,
    /// The estimated body-frame current and unmodelled force the predictions use (zero
    /// unless an estimator sets them: [`InnerNmpc::set_estimated_disturbance`]).
    nu_c: SVector<f64, N>,
    tau_d: SVector<f64, N>,
}

impl<V: FossenModel<N>, const N: usize, const NX: usize> InnerNmpc<V, N, NX>
where
    Const<N>: StateSize<NX>,
{
    /// The inner loop for `vehicle` with its terminal set and thrust polytope; as a
    /// policy it observes the full state x = [eta; nu].
    ///
    /// # Errors
    /// Invalid settings, construction errors of the NMPC.
    ///
    /// ```
    /// use dual_loop::{DualLoopDesign, DualLoopSettings, InnerNmpc};
    /// use rov_alloc::ThrusterLayout;
    /// use rov_model::Rov5Dof;
    /// let design = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), DualLoopSettings::paper())?;
    /// // By hand, from the design's terminal set, polytope and settings (what design.inner_nmpc() does).
    /// let inner: InnerNmpc<Rov5Dof, 5, 10> =
    ///     InnerNmpc::new(Rov5Dof::paper(), design.terminal(), design.polytope().clone(), design.settings())?;
    /// # let _ = inner;
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn new(
        vehicle: V,
        terminal: &TerminalSet<N, N>,
        polytope: Polytope<N>,
        settings: &DualLoopSettings<N>,
    ) -> Result<Self, Error>
    where
        V: Clone,
    {
        settings.validate()?;
        let dofs = vehicle.dofs();
        let nmpc_settings = NmpcSettings {
            horizon: settings.inner_horizon,
            qp: qp_settings(settings),
            mode: settings.inner_mode,
            step_tolerance: settings.inner_step_tolerance,
            warm_start_feedback: settings.inner_warm_start_feedback,
            ..Default::default()
        }
        .with_terminal_set(terminal);
        let constraints = |with_terminal: bool| NmpcConstraints {
            input: Some(polytope.clone()),
            state_box: None,
            terminal: settings
                .terminal_constraint
                .filter(|_| with_terminal)
                .map(|level| terminal.constraint(level)),
        };
        let fallback = settings.inner_fallback;
        let relaxed = if fallback.without_terminal_set && settings.terminal_constraint.is_some() {
            let model = inner_model(
                vehicle.clone(),
                settings.sample_time,
                settings.inner_substeps,
            )?;
            Some(Box::new(Nmpc::new(
                model,
                nmpc_settings,
                constraints(false),
            )?))
        } else {
            None
        };
        let model = inner_model(vehicle, settings.sample_time, settings.inner_substeps)?;
        let n = settings.inner_horizon;
        Ok(Self {
            nmpc: Nmpc::new(model, nmpc_settings, constraints(true))?,
            relaxed,
            gain: fallback.terminal_gain.then_some(terminal.k),
            polytope,
            dofs,
            zero: Reference::constant(SVector::zeros(), SVector::zeros(), n),
            planned: Vec::with_capacity(n),
            planned_dtau: Vec::with_capacity(n),
            active: Active::Full,
            last: None,
            nu_c: SVector::zeros(),
            tau_d: SVector::zeros(),
        })
    }

    /// Sets the current nu_c (body frame) and the unmodelled force tau_d (body frame) that
    /// the next solves predict with (both NMPCs' error dynamics, the feed-forward and the
    /// recomputed feed-forward of held samples): what an estimator knows
    /// ([`crate::vehicle::OffsetFreeLoop`]). Zero by default, which is the paper's loop.
    ///
    /// # Errors
    /// A non-finite current or force.
    pub fn set_estimated_disturbance(
        &mut self,
        nu_c: &SVector<f64, N>,
        tau_d: &SVector<f64, N>,
    ) -> Result<(), Error> {
        self.nmpc
            .model_mut()
            .model_mut()
            .set_disturbance(*nu_c, *tau_d)?;
        if let Some(r) = self.relaxed.as_deref_mut() {
            r.model_mut().model_mut().set_disturbance(*nu_c, *tau_d)?;
        }
        self.nu_c = *nu_c;
        self.tau_d = *tau_d;
        Ok(())
    }

    /// The wrapped NMPC (solve statistics, predictions).
    pub fn nmpc(&self) -> &Nmpc<Rk4<VelocityErrorDynamics<V, N>>, N, N> {
        &self.nmpc
    }

    /// How the last call produced its output (`None` before the first call and after a
    /// call in which every level failed).
    pub fn last_outcome(&self) -> Option<InnerOutcome> {
        self.last
    }

    /// One solve: the force for pose eta, velocity nu and desired velocity nu_d, down the
    /// fallback chain if the full problem fails.
    ///
    /// # Errors
    /// Model and solver errors of the full problem, when every enabled fallback level
    /// failed too.
    pub fn force(
        &mut self,
        eta: &SVector<f64, N>,
        nu: &SVector<f64, N>,
        nu_d: &SVector<f64, N>,
    ) -> Result<SVector<f64, N>, Error> {
        self.last = None;
        let e = nu - nu_d;
        let full = solve_inner(&mut self.nmpc, &self.dofs, eta, nu_d, &e, &self.zero);
        let (tau_ff, _) = match full {
            Ok(v) => {
                self.active = Active::Full;
                self.last = Some(InnerOutcome::Solved(v.1));
                v
            }
            Err(err) => {
                let dofs = self.dofs;
                let relaxed = self
                    .relaxed
                    .as_deref_mut()
                    .map(|r| solve_inner(r, &dofs, eta, nu_d, &e, &self.zero));
                match relaxed {
                    Some(Ok(v)) => {
                        self.active = Active::Relaxed;
                        self.last = Some(InnerOutcome::WithoutTerminalSet(v.1));
                        v
                    }
                    _ => match self.gain {
                        Some(k) => {
                            let tau_ff = *self.nmpc.model().model().feed_forward();
                            // A gain output that cannot be formed is the chain's failure:
                            // the full problem's error is the one reported.
                            let Ok(tau) = self.gain_output(&tau_ff, &(k * e)) else {
                                return Err(err);
                            };
                            self.active = Active::Gain;
                            self.last = Some(InnerOutcome::TerminalGain);
                            self.planned.clear();
                            self.planned.push(tau);
                            self.planned_dtau.clear();
                            self.planned_dtau.push(tau - tau_ff);
                            return Ok(tau);
                        }
                        None => return Err(err),
                    },
                }
            }
        };
        let solver = match self.active {
            Active::Relaxed => self.relaxed.as_deref().unwrap_or(&self.nmpc),
            _ => &self.nmpc,
        };
        self.planned_dtau.clear();
        self.planned_dtau
            .extend_from_slice(solver.predicted_inputs());
        self.planned.clear();
        self.planned
            .extend(self.planned_dtau.iter().map(|d| d + tau_ff));
        Ok(self.planned[0])
    }

    /// tau_ff + s dtau with the largest s in [0, 1] inside the polytope; if tau_ff itself
    /// is outside, tau_ff scaled radially onto the polytope.
    ///
    /// # Errors
    /// A non-finite tau_ff or dtau (the radial scaling's error).
    fn gain_output(
        &self,
        tau_ff: &SVector<f64, N>,
        dtau: &SVector<f64, N>,
    ) -> Result<SVector<f64, N>, control_core::Error> {
        control_core::check_finite("terminal-gain fallback tau_ff", tau_ff.as_slice())?;
        control_core::check_finite("terminal-gain fallback dtau", dtau.as_slice())?;
        if self.polytope.margin(tau_ff) < 0.0 {
            let s = self.polytope.scaling(tau_ff)?.min(1.0);
            return Ok(tau_ff * s);
        }
        let s = self
            .polytope
            .faces()
            .filter_map(|(a, h)| {
                let ad = a.dot(dtau);
                (ad > 0.0).then(|| (h - a.dot(tau_ff)) / ad)
            })
            .fold(1.0, f64::min)
            .max(0.0);
        Ok(tau_ff + dtau * s)
    }
}

/// An inner NMPC's error in the vehicle's terms.
fn name_inner_error<const N: usize>(dofs: &DofSet<N>, e: mpc_core::Error) -> Error {
    {
        match e {
            mpc_core::Error::InfeasibleConstraint { violation, .. } => Error::Infeasible {
                layer: "inner NMPC",
                constraint: match violation.family {
                    mpc_core::ConstraintFamily::InputPolytope => "thrust polytope".into(),
                    mpc_core::ConstraintFamily::TerminalSet => {
                        "terminal set e^T P e <= alpha (Theorem 1)".into()
                    }
                    f => format!("{f} on {}", velocity_name(dofs, violation.index)),
                },
                violation,
                measured: None,
            },
            e => e.into(),
        }
    }
}

/// One solve of an inner NMPC at the operating point (nu_d, eta): returns tau_ff and the
/// solve's status.
fn solve_inner<V: FossenModel<N>, const N: usize>(
    nmpc: &mut Nmpc<Rk4<VelocityErrorDynamics<V, N>>, N, N>,
    dofs: &DofSet<N>,
    eta: &SVector<f64, N>,
    nu_d: &SVector<f64, N>,
    e: &SVector<f64, N>,
    zero: &Reference<N, N>,
) -> Result<(SVector<f64, N>, SolveStatus), Error> {
    nmpc.model_mut()
        .model_mut()
        .set_operating_point(*nu_d, *eta)?;
    let tau_ff = *nmpc.model().model().feed_forward();
    nmpc.set_input_shift(tau_ff)?;
    let info = nmpc
        .solve(e, 0, zero)
        .map_err(|err| name_inner_error(dofs, err))?;
    Ok((tau_ff, info.status))
}

impl<V: FossenModel<N>, const N: usize, const NX: usize> Policy for InnerNmpc<V, N, NX>
where
    Const<N>: StateSize<NX>,
{
    type Obs = SVector<f64, NX>;
    type Ref = SVector<f64, N>;
    type Out = SVector<f64, N>;
    type Error = Error;
    fn act(
        &mut self,
        x: &SVector<f64, NX>,
        nu_d: &SVector<f64, N>,
    ) -> Result<SVector<f64, N>, Error> {
        let VehicleState { eta, nu } = VehicleState::from_vector(x);
        self.force(&eta, &nu, nu_d)
    }
    fn reset(&mut self) {
        self.nmpc.reset();
        if let Some(r) = self.relaxed.as_deref_mut() {
            r.reset();
        }
        self.planned.clear();
        self.planned_dtau.clear();
        self.active = Active::Full;
        self.last = None;
    }
}

impl<V: FossenModel<N>, const N: usize, const NX: usize> Predictive for InnerNmpc<V, N, NX>
where
    Const<N>: StateSize<NX>,
{
    fn planned_outputs(&self) -> &[SVector<f64, N>] {
        &self.planned
    }
    fn planned_state(&self, i: usize) -> Option<&[f64]> {
        match self.active {
            Active::Full => self.nmpc.planned_state(i),
            Active::Relaxed => self.relaxed.as_deref()?.planned_state(i),
            Active::Gain => None,
        }
    }
    /// The output is tau = tau_ff(nu_d) + dtau: the decision is dtau.
    fn separates_decision(&self) -> bool {
        true
    }
    /// tau_ff(nu_d(k)) at the measured pose, plus the last solve's dtau*_i.
    fn decision_output(
        &mut self,
        x: &SVector<f64, NX>,
        nu_d: &SVector<f64, N>,
        i: usize,
    ) -> Option<Result<SVector<f64, N>, Error>> {
        let dtau = *self.planned_dtau.get(i)?;
        let eta = VehicleState::<N>::from_vector(x).eta;
        let vehicle = self.nmpc.model().model().vehicle();
        let tau_ff = vehicle.feed_forward(&eta, nu_d, &self.nu_c) - self.tau_d;
        Some(
            control_core::check_finite("recomputed feed-forward tau_ff", tau_ff.as_slice())
                .map(|()| tau_ff + dtau)
                .map_err(Error::from),
        )
    }
    /// Both NMPCs (the full problem and its relaxed fallback) shift their warm starts by
    /// the samples that passed ([`Nmpc::set_samples_since_solve`]).
    fn resume_after(&mut self, samples: usize) {
        self.nmpc.set_samples_since_solve(samples);
        if let Some(r) = self.relaxed.as_deref_mut() {
            r.set_samples_since_solve(samples);
        }
    }
}

/// Any thrust allocator of rov-alloc in front of the plant: the plant receives the wrench
/// B f of the allocated (limited) thruster forces f; the forces are recorded as the
/// actuator channels. Errors stay typed ([`rov_alloc::Error`]).
///
/// ```
/// use dual_loop::{Actuator, ThrusterActuator};
/// use rov_alloc::{PseudoInverse, Saturation, ThrusterLayout};
/// use nalgebra::Vector5;
/// // The paper's thrusters in front of the plant: B+ with clipping (eq. 37).
/// let mut thrusters = ThrusterActuator::new(PseudoInverse::new(ThrusterLayout::paper(), Saturation::Clip));
/// let mut forces = vec![0.0; thrusters.channels()];
/// let realised = thrusters.actuate(&Vector5::new(1000.0, 0.0, 0.0, 0.0, 0.0), &mut forces)?;
/// assert!((realised[0] - 1000.0).abs() < 1e-6 && forces.len() == 6);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct ThrusterActuator<A, const N: usize, const M: usize> {
    alloc: A,
}

impl<A: ThrustAllocator<N, M>, const N: usize, const M: usize> ThrusterActuator<A, N, M> {
    /// Wraps an allocator.
    pub fn new(alloc: A) -> Self {
        Self { alloc }
    }

    /// The allocator.
    pub fn allocator(&self) -> &A {
        &self.alloc
    }
}

impl<A: ThrustAllocator<N, M>, const N: usize, const M: usize> Actuator<N>
    for ThrusterActuator<A, N, M>
{
    type Error = rov_alloc::Error;
    fn channels(&self) -> usize {
        M
    }
    fn actuate(
        &mut self,
        tau: &SVector<f64, N>,
        channels: &mut [f64],
    ) -> Result<SVector<f64, N>, rov_alloc::Error> {
        let a = self.alloc.allocate(tau)?;
        channels.copy_from_slice(a.forces.as_slice());
        Ok(a.realised)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rov_model::Rov5Dof;

    #[test]
    fn an_outer_lmpc_whose_qp_stopped_early_is_an_error() {
        let settings = DualLoopSettings::<5>::paper();
        // 4 m ahead and 2 m aside: the increment limits are active, the QP needs more
        // than two interior-point iterations.
        let poses = vec![SVector::<f64, 5>::new(4.0, 2.0, 0.0, 0.0, 0.0); 11];
        let x = SVector::<f64, 10>::zeros();
        let mut full = OuterLmpc::<_, 5, 10>::new(Rov5Dof::paper(), &settings).unwrap();
        let dnu = full.increment(&x, &poses).unwrap();
        for (d, l) in dnu.iter().zip(settings.increment_limit.iter()) {
            assert!(d.abs() <= l * (1.0 + 1e-6), "{dnu}");
        }
        let info = *full.lmpc().last_info().unwrap();
        assert!(info.qp_iterations > 2, "{}", info.qp_iterations);
        let qp = QpSettings {
            backend: mpc_core::QpBackend::Clarabel,
            clarabel: mpc_core::ClarabelSettings {
                max_iter: 2,
                ..Default::default()
            },
            ..Default::default()
        };
        let mut short = OuterLmpc::<_, 5, 10>::with_qp(Rov5Dof::paper(), &settings, qp).unwrap();
        match short.increment(&x, &poses) {
            Err(Error::NotConverged {
                layer: "outer LMPC",
                status: SolveStatus::QpNotConverged,
                qp_iterations: 2,
                violation,
            }) => assert!(violation.is_finite()),
            other => panic!("expected NotConverged, got {other:?}"),
        }
    }
}
