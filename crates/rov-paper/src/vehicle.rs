//! The paper's dual loop for any vehicle in Fossen's form: outer LMPC or DNN on the pose,
//! inner velocity NMPC with its Theorem-1 terminal ingredients, the velocity-deviation
//! trigger, and the closed-loop run, generic over the vehicle `V: FossenModel<N>` and its
//! number of DOFs N (state [eta; nu] of size NX = 2N; stable Rust cannot write `2 * N` in a
//! type, so both sizes are parameters and the constructors check NX = 2N).
//!
//! Conventions (Fossen's ordering): eta = [positions (3); Euler angles], nu = [linear (3);
//! angular], yaw last. The paper's 5-DOF ROV ([`crate::controllers`]) and the BlueROV2
//! Heavy (`examples/bluerov2_heavy.rs`) are two instantiations of this module.
//!
//! ```no_run
//! use rov_paper::config::ControllerSettings;
//! use rov_paper::vehicle::{VehicleInnerNmpc, VehicleOuterLmpc, inner_terminal_set};
//! use rov_alloc::ThrusterLayout;
//! use rov_model::Rov6Dof;
//!
//! let vehicle = Rov6Dof::bluerov2_heavy();
//! let polytope = ThrusterLayout::bluerov2_heavy().feasible_tau_polytope().unwrap();
//! let mut settings = ControllerSettings::paper();
//! settings.outer.pose_weight = vec![10.0; 6];
//! // ... one entry per DOF for every list (see examples/vehicles/bluerov2_heavy.toml)
//! let checked = settings.check::<6>().unwrap();
//! let ts = inner_terminal_set(&vehicle, &polytope, &checked).unwrap();
//! let inner = VehicleInnerNmpc::<_, 6, 12>::with_settings(vehicle.clone(), &ts, polytope, &checked, Default::default());
//! let outer = VehicleOuterLmpc::<_, 6, 12>::with_settings(vehicle, &checked, Default::default());
//! ```

use crate::PaperError;
use crate::config::CheckedSettings;
use control_core::{Policy, Polytope, Predictive, Rk4, Signal};
use dual_loop::{Actuator, ClosedLoop, Disturbance, SimSettings, Trace};
use mpc_core::{
    Lmpc, LmpcConstraints, LmpcSettings, Nmpc, NmpcConstraints, NmpcSettings, QpBackend,
    QpSettings, Reference, StateBox, TerminalConstraint, TerminalSet, TerminalSettings,
};
use nalgebra::{SMatrix, SVector, Vector3};
use nn_infer::Mlp;
use rov_alloc::{PseudoInverse, Saturation, ThrustAllocator, ThrusterLayout};
use rov_model::{
    FossenModel, FrozenKinematics, OceanCurrent, OuterKinematicModel, VehiclePlant,
    VelocityErrorDynamics, pose_error,
};
use std::f64::consts::PI;

/// What a tracking run needs to know about its task: the plant's vehicle and current, the
/// start, the sample grid and the desired pose and body velocity per sample.
pub trait Mission<const N: usize> {
    /// The plant's vehicle type.
    type Vehicle: FossenModel<N> + Clone;
    /// Short name (file names).
    fn name(&self) -> &str;
    /// The vehicle simulated as the plant.
    fn plant_vehicle(&self) -> Self::Vehicle;
    /// The plant's ocean current.
    fn plant_current(&self) -> OceanCurrent<N>;
    /// Initial pose (the vehicle starts at rest).
    fn start_pose(&self) -> SVector<f64, N>;
    /// Sample time, s.
    fn sample_time(&self) -> f64;
    /// Samples of the run.
    fn sample_count(&self) -> usize;
    /// Desired pose at sample k (yaw unwrapped).
    fn desired_pose(&self, k: usize) -> SVector<f64, N>;
    /// Desired body velocity at sample k, J(eta_d)^-1 eta_d_dot.
    fn desired_body_velocity(&self, k: usize) -> SVector<f64, N>;
}

fn check_state_size<const N: usize, const NX: usize>() -> Result<(), PaperError> {
    if NX == 2 * N && N >= 4 {
        Ok(())
    } else {
        Err(PaperError::Setup(format!(
            "the dual loop needs N >= 4 DOFs (3 positions + yaw) and a state of 2N; got N = {N}, NX = {NX}"
        )))
    }
}

/// The reference every controller receives each sample: the desired poses over the outer
/// horizon, and the desired states [eta_d; nu_d] and feed-forward forces over the inner
/// horizon.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleReference<const N: usize, const NX: usize> {
    /// eta_d(k), ..., eta_d(k + outer horizon).
    pub poses: Vec<SVector<f64, N>>,
    /// [eta_d; nu_ref] and tau_ff(nu_ref) over k..k + inner horizon.
    pub states: Reference<NX, N>,
}

impl<const N: usize, const NX: usize> Signal for VehicleReference<N, NX> {
    fn signal(&self) -> &[f64] {
        self.poses[0].as_slice()
    }
}

impl<const N: usize, const NX: usize> VehicleReference<N, NX> {
    /// A zero reference for the given horizons (at least 1 each).
    pub fn new(outer_horizon: usize, inner_horizon: usize) -> Self {
        Self {
            poses: vec![SVector::zeros(); outer_horizon.max(1) + 1],
            states: Reference::constant(SVector::zeros(), SVector::zeros(), inner_horizon.max(1)),
        }
    }

    /// Sized for `settings`.
    pub fn for_settings(settings: &CheckedSettings<N>) -> Self {
        Self::new(settings.outer_horizon, settings.inner_horizon)
    }

    /// Fills the reference for sample k of `mission` (feed-forward from `vehicle`, the
    /// controllers' model).
    pub fn fill<M: Mission<N>, V: FossenModel<N>>(&mut self, mission: &M, vehicle: &V, k: usize) {
        for (i, p) in self.poses.iter_mut().enumerate() {
            *p = mission.desired_pose(k + i);
        }
        let n = self.states.u.len();
        for i in 0..=n {
            let eta = mission.desired_pose(k + i);
            let nu = mission.desired_body_velocity(k + i);
            self.states.x[i] = VehiclePlant::<V, N, NX>::join(&eta, &nu);
            if i < n {
                self.states.u[i] = vehicle.feed_forward(&eta, &nu, &SVector::zeros());
            }
        }
    }
}

/// 2 pi multiple that brings a reference yaw next to the vehicle's (both unwrapped).
pub fn yaw_shift(psi: f64, psi_ref: f64) -> f64 {
    2.0 * PI * ((psi - psi_ref) / (2.0 * PI)).round()
}

/// QP settings with the given backend.
pub(crate) fn qp_settings(backend: QpBackend) -> QpSettings {
    QpSettings {
        backend,
        ..Default::default()
    }
}

/// The outer LMPC (eq. 13-20): x = [eta; nu(k-1)] with the measured nu as nu(k-1), input
/// dnu, J frozen at the current pose, cost sum ||eta - eta_d||^2_Qo + ||dnu||^2_Ro, box
/// limits on dnu and on nu.
pub struct VehicleOuterLmpc<V, const N: usize, const NX: usize> {
    lmpc: Lmpc<FrozenKinematics<N, NX>, NX, N, N>,
    kin: OuterKinematicModel<V, N, NX>,
    y_ref: Vec<SVector<f64, N>>,
}

impl<V: FossenModel<N>, const N: usize, const NX: usize> VehicleOuterLmpc<V, N, NX> {
    /// The outer LMPC for `vehicle` with `settings`.
    ///
    /// # Errors
    /// NX != 2N, construction errors of the LMPC.
    pub fn with_settings(
        vehicle: V,
        settings: &CheckedSettings<N>,
        backend: QpBackend,
    ) -> Result<Self, PaperError> {
        check_state_size::<N, NX>()?;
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
        };
        let c = SMatrix::<f64, N, NX>::from_fn(|r, c| if r == c { 1.0 } else { 0.0 });
        let lmpc_settings = LmpcSettings {
            horizon: settings.outer_horizon,
            qo: SMatrix::from_diagonal(&settings.pose_weight),
            ro: SMatrix::from_diagonal(&settings.increment_weight),
            qp: qp_settings(backend),
            ..Default::default()
        };
        Ok(Self {
            lmpc: Lmpc::new(model, c, lmpc_settings, constraints)?,
            kin,
            y_ref: vec![SVector::zeros(); settings.outer_horizon],
        })
    }

    /// The wrapped LMPC.
    pub fn lmpc(&self) -> &Lmpc<FrozenKinematics<N, NX>, NX, N, N> {
        &self.lmpc
    }

    /// One LMPC solve: the velocity increment for state x and reference poses
    /// (`poses[0]` = now, then one per horizon step).
    ///
    /// # Errors
    /// Too few poses, solver failures.
    pub fn increment(
        &mut self,
        x: &SVector<f64, NX>,
        poses: &[SVector<f64, N>],
    ) -> Result<SVector<f64, N>, PaperError> {
        if poses.len() <= self.y_ref.len() {
            return Err(PaperError::Setup(format!(
                "the outer LMPC needs {} reference poses, got {}",
                self.y_ref.len() + 1,
                poses.len()
            )));
        }
        let (eta, nu) = VehiclePlant::<V, N, NX>::split(x);
        *self.lmpc.model_mut() = self.kin.frozen_at(&eta)?;
        let shift = yaw_shift(eta[N - 1], poses[0][N - 1]);
        for (i, y) in self.y_ref.iter_mut().enumerate() {
            *y = poses[i + 1];
            y[N - 1] += shift;
        }
        let x0 = OuterKinematicModel::<V, N, NX>::state(&eta, &nu);
        self.lmpc.solve(&x0, 0, &self.y_ref)?;
        Ok(self.lmpc.predicted_inputs()[0])
    }
}

impl<V: FossenModel<N>, const N: usize, const NX: usize> Policy for VehicleOuterLmpc<V, N, NX> {
    type Obs = SVector<f64, NX>;
    type Ref = VehicleReference<N, NX>;
    type Out = SVector<f64, N>;
    type Error = PaperError;
    fn act(
        &mut self,
        x: &SVector<f64, NX>,
        r: &VehicleReference<N, NX>,
    ) -> Result<SVector<f64, N>, PaperError> {
        self.increment(x, &r.poses)
    }
    fn reset(&mut self) {
        self.lmpc.reset();
    }
}

/// The DNN's input (Sec. 3.1.1), 4N numbers: [nu(k-1), e(k-1), e(k), nu(k)].
///
/// e = eta - eta_d with the angles wrapped, and its **position part expressed in the body
/// frame** of the current attitude: e_p = J1(eta)^T (p - p_d), with J1 the position block
/// of the vehicle's own J(eta). The paper leaves the frame open; in the earth frame the map
/// from error to body-velocity increment depends on the heading, which is not an input
/// (measured on the paper's ROV: earth-frame features diverged in closed loop).
/// docs/reproduction.md records the choice.
#[derive(Debug, Clone)]
pub struct VehicleFeatureMap<V, const N: usize> {
    vehicle: V,
    prev: Option<(SVector<f64, N>, SVector<f64, N>)>,
    features: Vec<f64>,
}

impl<V: FossenModel<N>, const N: usize> VehicleFeatureMap<V, N> {
    /// The feature map of `vehicle` (only its kinematics J(eta) are used).
    pub fn new(vehicle: V) -> Self {
        Self {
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
    ) -> Result<&[f64], PaperError> {
        let e = pose_error(eta, eta_d);
        let (nu_prev, e_prev) = self.prev.unwrap_or((*nu, e));
        self.prev = Some((*nu, e));
        let j = self.vehicle.kinematics(eta)?;
        let r = j.fixed_view::<3, 3>(0, 0).into_owned();
        let to_body = |e: &SVector<f64, N>| -> SVector<f64, N> {
            let p = r.transpose() * Vector3::new(e[0], e[1], e[2]);
            let mut out = *e;
            out[0] = p[0];
            out[1] = p[1];
            out[2] = p[2];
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

/// The outer DNN (Sec. 3.1.1): [`VehicleFeatureMap`] -> network -> dnu.
pub struct VehicleOuterDnn<V, const N: usize, const NX: usize> {
    mlp: Mlp,
    map: VehicleFeatureMap<V, N>,
    out: SVector<f64, N>,
}

impl<V: FossenModel<N>, const N: usize, const NX: usize> VehicleOuterDnn<V, N, NX> {
    /// Wraps a 4N -> ... -> N network for `vehicle`.
    ///
    /// # Errors
    /// [`PaperError::Setup`] when the network's widths are not 4N and N, or NX != 2N.
    pub fn with_vehicle(vehicle: V, mlp: Mlp) -> Result<Self, PaperError> {
        check_state_size::<N, NX>()?;
        if mlp.inputs() != 4 * N || mlp.outputs() != N {
            return Err(PaperError::Setup(format!(
                "the outer DNN must map {} -> {N}, this one maps {} -> {}",
                4 * N,
                mlp.inputs(),
                mlp.outputs()
            )));
        }
        Ok(Self {
            mlp,
            map: VehicleFeatureMap::new(vehicle),
            out: SVector::zeros(),
        })
    }

    /// The network.
    pub fn network(&self) -> &Mlp {
        &self.mlp
    }
}

impl<V: FossenModel<N>, const N: usize, const NX: usize> Policy for VehicleOuterDnn<V, N, NX> {
    type Obs = SVector<f64, NX>;
    type Ref = VehicleReference<N, NX>;
    type Out = SVector<f64, N>;
    type Error = PaperError;
    fn act(
        &mut self,
        x: &SVector<f64, NX>,
        r: &VehicleReference<N, NX>,
    ) -> Result<SVector<f64, N>, PaperError> {
        let (eta, nu) = VehiclePlant::<V, N, NX>::split(x);
        let f = self.map.features(&eta, &nu, &r.poses[0])?;
        self.mlp.forward(f, self.out.as_mut_slice())?;
        Ok(self.out)
    }
    fn reset(&mut self) {
        self.map.reset();
    }
}

/// Either outer policy.
pub enum VehicleOuterPolicy<V, const N: usize, const NX: usize> {
    /// LMPC (the DNN's teacher).
    Lmpc(Box<VehicleOuterLmpc<V, N, NX>>),
    /// The trained DNN.
    Dnn(Box<VehicleOuterDnn<V, N, NX>>),
}

impl<V: FossenModel<N>, const N: usize, const NX: usize> Policy for VehicleOuterPolicy<V, N, NX> {
    type Obs = SVector<f64, NX>;
    type Ref = VehicleReference<N, NX>;
    type Out = SVector<f64, N>;
    type Error = PaperError;
    fn act(
        &mut self,
        x: &SVector<f64, NX>,
        r: &VehicleReference<N, NX>,
    ) -> Result<SVector<f64, N>, PaperError> {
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

/// Theorem 1's ingredients at the origin for the state weight `q`, force weight `r`, the
/// thrust polytope and `directions` sampled directions.
///
/// # Errors
/// Synthesis errors (e.g. an unstabilisable linearisation).
pub fn terminal_at_rest<M: control_core::Linearize<NX, NU>, const NX: usize, const NU: usize>(
    model: &M,
    q: &SMatrix<f64, NX, NX>,
    r: &SMatrix<f64, NU, NU>,
    polytope: &Polytope<NU>,
    directions: usize,
) -> Result<TerminalSet<NX, NU>, PaperError> {
    let settings = TerminalSettings {
        directions,
        ..Default::default()
    };
    Ok(TerminalSet::synthesize(
        model,
        &SVector::zeros(),
        &SVector::zeros(),
        q,
        r,
        polytope,
        None,
        &settings,
    )?)
}

/// The inner loop's error model: RK4 over the velocity-error dynamics at rest.
fn inner_model<V: FossenModel<N>, const N: usize>(
    vehicle: V,
    ts: f64,
) -> Result<Rk4<VelocityErrorDynamics<V, N>>, PaperError> {
    let err = VelocityErrorDynamics::new(vehicle, SVector::zeros(), SVector::zeros())?;
    Ok(Rk4::new(err, ts, 1)?)
}

/// Terminal ingredients of the inner loop (Theorem 1) for `vehicle` and its thrust
/// polytope, with the settings' Q and R.
///
/// # Errors
/// Synthesis errors.
pub fn inner_terminal_set<V: FossenModel<N> + Clone, const N: usize>(
    vehicle: &V,
    polytope: &Polytope<N>,
    settings: &CheckedSettings<N>,
) -> Result<TerminalSet<N, N>, PaperError> {
    let model = inner_model(vehicle.clone(), settings.sample_time)?;
    terminal_at_rest(
        &model,
        &SMatrix::from_diagonal(&settings.velocity_weight),
        &SMatrix::from_diagonal(&settings.force_weight),
        polytope,
        settings.terminal_directions,
    )
}

/// The inner velocity NMPC (eq. 24-30, dtau reading): error dynamics about nu_d at the
/// measured pose, input dtau = tau - tau_ff(nu_d), the settings' Q and R, the Theorem-1
/// terminal penalty P (and, when the settings say so, the set { e^T P e <= alpha_verified }),
/// the thrust polytope on the total force. Output: tau.
pub struct VehicleInnerNmpc<V, const N: usize, const NX: usize> {
    nmpc: Nmpc<Rk4<VelocityErrorDynamics<V, N>>, N, N>,
    zero: Reference<N, N>,
    planned: Vec<SVector<f64, N>>,
}

impl<V: FossenModel<N>, const N: usize, const NX: usize> VehicleInnerNmpc<V, N, NX> {
    /// Builds the inner loop for `vehicle` with its terminal set and thrust polytope; as a
    /// policy it observes the full state x = [eta; nu] of size NX.
    ///
    /// # Errors
    /// NX != 2N, construction errors.
    pub fn with_settings(
        vehicle: V,
        terminal: &TerminalSet<N, N>,
        polytope: Polytope<N>,
        settings: &CheckedSettings<N>,
        backend: QpBackend,
    ) -> Result<Self, PaperError> {
        check_state_size::<N, NX>()?;
        let model = inner_model(vehicle, settings.sample_time)?;
        let nmpc_settings = NmpcSettings {
            horizon: settings.inner_horizon,
            q: SMatrix::from_diagonal(&settings.velocity_weight),
            r: SMatrix::from_diagonal(&settings.force_weight),
            p: terminal.p,
            qp: qp_settings(backend),
            ..Default::default()
        };
        let constraints = NmpcConstraints {
            input: Some(polytope),
            state_box: None,
            terminal: settings.terminal_constraint.then_some(TerminalConstraint {
                p: terminal.p,
                alpha: terminal.alpha_verified,
            }),
        };
        let n = settings.inner_horizon;
        Ok(Self {
            nmpc: Nmpc::new(model, nmpc_settings, constraints)?,
            zero: Reference::constant(SVector::zeros(), SVector::zeros(), n),
            planned: Vec::with_capacity(n),
        })
    }

    /// The wrapped NMPC.
    pub fn nmpc(&self) -> &Nmpc<Rk4<VelocityErrorDynamics<V, N>>, N, N> {
        &self.nmpc
    }

    /// One solve: the force for pose eta, velocity nu and desired velocity nu_d.
    ///
    /// # Errors
    /// Model and solver errors.
    pub fn force(
        &mut self,
        eta: &SVector<f64, N>,
        nu: &SVector<f64, N>,
        nu_d: &SVector<f64, N>,
    ) -> Result<SVector<f64, N>, PaperError> {
        self.nmpc
            .model_mut()
            .model_mut()
            .set_operating_point(*nu_d, *eta)?;
        let tau_ff = *self.nmpc.model().model().feed_forward();
        self.nmpc.set_input_shift(tau_ff)?;
        self.nmpc.solve(&(nu - nu_d), 0, &self.zero)?;
        self.planned.clear();
        self.planned
            .extend(self.nmpc.predicted_inputs().iter().map(|d| d + tau_ff));
        Ok(self.planned[0])
    }
}

impl<V: FossenModel<N>, const N: usize, const NX: usize> Policy for VehicleInnerNmpc<V, N, NX> {
    type Obs = SVector<f64, NX>;
    type Ref = SVector<f64, N>;
    type Out = SVector<f64, N>;
    type Error = PaperError;
    fn act(
        &mut self,
        x: &SVector<f64, NX>,
        nu_d: &SVector<f64, N>,
    ) -> Result<SVector<f64, N>, PaperError> {
        let (eta, nu) = VehiclePlant::<V, N, NX>::split(x);
        self.force(&eta, &nu, nu_d)
    }
    fn reset(&mut self) {
        self.nmpc.reset();
        self.planned.clear();
    }
}

impl<V: FossenModel<N>, const N: usize, const NX: usize> Predictive for VehicleInnerNmpc<V, N, NX> {
    fn planned_outputs(&self) -> &[SVector<f64, N>] {
        &self.planned
    }
    fn planned_state(&self, i: usize) -> Option<&[f64]> {
        self.nmpc.planned_state(i)
    }
}

/// The measured body velocity nu of x = [eta; nu] (what the outer loop's increment is
/// added to, `dual_loop::IncrementOnMeasured`).
pub fn measured_velocity<const N: usize, const NX: usize>(x: &SVector<f64, NX>) -> SVector<f64, N> {
    SVector::from_fn(|i, _| x[N + i])
}

/// Pseudo-inverse allocation with clipping in front of the plant: the plant receives
/// B f of the limited thruster forces; the forces are recorded as the actuator channels.
pub struct LayoutActuator<const N: usize, const M: usize> {
    alloc: PseudoInverse<N, M>,
}

impl<const N: usize, const M: usize> LayoutActuator<N, M> {
    /// Allocation on `layout`.
    pub fn new(layout: ThrusterLayout<N, M>) -> Self {
        Self {
            alloc: PseudoInverse::new(layout, Saturation::Clip),
        }
    }
}

impl<const N: usize, const M: usize> Actuator<N> for LayoutActuator<N, M> {
    fn channels(&self) -> usize {
        M
    }
    fn actuate(
        &mut self,
        tau: &SVector<f64, N>,
        channels: &mut [f64],
    ) -> Result<SVector<f64, N>, String> {
        let a = self.alloc.allocate(tau).map_err(|e| e.to_string())?;
        channels.copy_from_slice(a.forces.as_slice());
        Ok(a.realised)
    }
}

/// Runs `policy` on `mission` for `samples` samples: the plant with the mission's vehicle
/// and current, RK4 with 10 sub-steps per sample, `actuator` in front of it, the given
/// input disturbance, the state measured through `measure` and `reference` filled each
/// sample from the mission with `model`'s feed-forward.
///
/// # Errors
/// A run that had to stop (the plant left its domain).
#[allow(clippy::too_many_arguments)]
pub fn simulate_mission<M, V, P, A, D, const N: usize, const NX: usize>(
    mission: &M,
    model: &V,
    samples: usize,
    policy: &mut P,
    actuator: &mut A,
    disturbance: &mut D,
    reference: VehicleReference<N, NX>,
    mut measure: impl FnMut(&SVector<f64, NX>, usize, &mut SVector<f64, NX>),
    probe: impl FnMut(&P) -> bool,
) -> Result<Trace<NX, N>, PaperError>
where
    M: Mission<N>,
    V: FossenModel<N>,
    P: Policy<Obs = SVector<f64, NX>, Ref = VehicleReference<N, NX>, Out = SVector<f64, N>>,
    P::Error: core::fmt::Display,
    A: Actuator<N>,
    D: Disturbance<N>,
{
    let plant = VehiclePlant::<_, N, NX>::new(mission.plant_vehicle(), mission.plant_current())?;
    let sim = ClosedLoop::new(
        plant,
        SimSettings {
            dt: mission.sample_time(),
            substeps: 10,
            samples,
        },
    )?;
    let x0 = VehiclePlant::<M::Vehicle, N, NX>::join(&mission.start_pose(), &SVector::zeros());
    Ok(sim.run(
        x0,
        policy,
        actuator,
        disturbance,
        SVector::zeros(),
        reference,
        |x, k, _t, obs| measure(x, k, obs),
        |k, _t, r| r.fill(mission, model, k),
        probe,
    )?)
}

/// Everything the dual loop of one vehicle is built from: the controllers' model, the
/// thruster layout (its feasible-wrench polytope bounds the inner NMPC; its pseudo-inverse
/// allocation drives the plant), the checked settings, the inner loop's Theorem-1 terminal
/// ingredients (synthesised once here) and the QP backend.
#[derive(Debug, Clone)]
pub struct DualLoopDesign<V, const N: usize, const NX: usize, const M: usize> {
    /// The controllers' vehicle model.
    pub vehicle: V,
    /// The thrusters.
    pub layout: ThrusterLayout<N, M>,
    /// The feasible-wrench polytope of `layout`.
    pub polytope: Polytope<N>,
    /// Checked controller settings.
    pub settings: CheckedSettings<N>,
    /// Theorem 1's terminal penalty and set of the inner NMPC.
    pub terminal: TerminalSet<N, N>,
    /// QP backend of both MPC layers.
    pub backend: QpBackend,
}

impl<V: FossenModel<N> + Clone, const N: usize, const NX: usize, const M: usize>
    DualLoopDesign<V, N, NX, M>
{
    /// Checks the sizes, builds the polytope and synthesises the terminal ingredients.
    ///
    /// # Errors
    /// NX != 2N, a layout without a bounded polytope, terminal synthesis errors.
    pub fn new(
        vehicle: V,
        layout: ThrusterLayout<N, M>,
        settings: CheckedSettings<N>,
        backend: QpBackend,
    ) -> Result<Self, PaperError> {
        check_state_size::<N, NX>()?;
        let polytope = layout.feasible_tau_polytope()?;
        let terminal = inner_terminal_set(&vehicle, &polytope, &settings)?;
        Ok(Self {
            vehicle,
            layout,
            polytope,
            settings,
            terminal,
            backend,
        })
    }

    /// A fresh outer LMPC.
    ///
    /// # Errors
    /// Construction errors.
    pub fn outer_lmpc(&self) -> Result<VehicleOuterLmpc<V, N, NX>, PaperError> {
        VehicleOuterLmpc::with_settings(self.vehicle.clone(), &self.settings, self.backend)
    }

    /// The outer DNN around `mlp`.
    ///
    /// # Errors
    /// Width mismatch.
    pub fn outer_dnn(&self, mlp: Mlp) -> Result<VehicleOuterDnn<V, N, NX>, PaperError> {
        VehicleOuterDnn::with_vehicle(self.vehicle.clone(), mlp)
    }

    /// A fresh inner NMPC.
    ///
    /// # Errors
    /// Construction errors.
    pub fn inner_nmpc(&self) -> Result<VehicleInnerNmpc<V, N, NX>, PaperError> {
        VehicleInnerNmpc::with_settings(
            self.vehicle.clone(),
            &self.terminal,
            self.polytope.clone(),
            &self.settings,
            self.backend,
        )
    }

    /// A fresh inner NMPC behind the paper's velocity-deviation trigger (eq. 35-36 on
    /// surge, sway and heave of the measured velocity, threshold from the settings).
    ///
    /// # Errors
    /// Construction errors.
    pub fn triggered_inner_nmpc(
        &self,
        events: event_trigger::EventSettings,
    ) -> Result<
        event_trigger::EventTriggered<VehicleInnerNmpc<V, N, NX>, event_trigger::VelocityDeviation>,
        PaperError,
    > {
        let trigger =
            event_trigger::VelocityDeviation::new(self.settings.sigma)?.with_measured_offset(N);
        Ok(event_trigger::EventTriggered::new(
            self.inner_nmpc()?,
            trigger,
            events,
        )?)
    }

    /// The plant-side allocation on this layout.
    pub fn actuator(&self) -> LayoutActuator<N, M> {
        LayoutActuator::new(self.layout.clone())
    }

    /// A reference buffer sized for the settings' horizons.
    pub fn reference(&self) -> VehicleReference<N, NX> {
        VehicleReference::for_settings(&self.settings)
    }

    /// Runs `policy` on `mission` with this design's actuator and reference (the state
    /// measured exactly); see [`simulate_mission`].
    ///
    /// # Errors
    /// A run that had to stop.
    pub fn simulate<Mi, P, D>(
        &self,
        mission: &Mi,
        samples: usize,
        policy: &mut P,
        disturbance: &mut D,
        probe: impl FnMut(&P) -> bool,
    ) -> Result<Trace<NX, N>, PaperError>
    where
        Mi: Mission<N>,
        P: Policy<Obs = SVector<f64, NX>, Ref = VehicleReference<N, NX>, Out = SVector<f64, N>>,
        P::Error: core::fmt::Display,
        D: Disturbance<N>,
    {
        simulate_mission(
            mission,
            &self.vehicle,
            samples,
            policy,
            &mut self.actuator(),
            disturbance,
            self.reference(),
            |x, _k, obs| *obs = *x,
            probe,
        )
    }
}
