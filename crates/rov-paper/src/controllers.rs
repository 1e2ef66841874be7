//! The paper's controllers as `control_core::Policy` implementations over the plant state
//! x = [eta; nu].

use crate::{PaperError, Scenario};
use control_core::{Polytope, Predictive, Rk4, Signal};
use mpc_core::{
    Lmpc, LmpcConstraints, LmpcSettings, Nmpc, NmpcConstraints, NmpcSettings, QpBackend,
    QpSettings, Reference, StateBox, TerminalConstraint, TerminalSet, TerminalSettings,
};
use nalgebra::{SMatrix, SVector, Vector5};
use nn_infer::Mlp;
use rov_alloc::ThrusterLayout;
use rov_model::{
    FossenModel, FrozenKinematics, OceanCurrent, OuterKinematicModel, Rov5Dof, VehiclePlant,
    VelocityErrorDynamics, pose_error,
};
use std::f64::consts::PI;

/// Plant state x = [eta; nu].
pub type State = SVector<f64, 10>;
/// The plant (no current inside the controllers' models).
pub type Plant = VehiclePlant<Rov5Dof, 5, 10>;
/// Outer LMPC horizon (interpretation.md: 10).
pub const N_OUTER: usize = 10;
/// Inner / single-loop NMPC horizon (the paper: N_p = N_c = 5).
pub const N_INNER: usize = 5;

/// Splits x into (eta, nu).
pub fn split(x: &State) -> (Vector5<f64>, Vector5<f64>) {
    Plant::split(x)
}

/// The measured body velocity nu of x: what the outer loop's increment is added to
/// (`dual_loop::IncrementOnMeasured`).
pub fn measured_nu(x: &State) -> Vector5<f64> {
    split(x).1
}

/// The reference every controller of the reproduction receives each sample: the desired
/// poses over the outer horizon and the desired states and feed-forward inputs over the
/// NMPC horizon.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackingReference {
    /// eta_d(k), ..., eta_d(k + N_OUTER).
    pub poses: Vec<Vector5<f64>>,
    /// [eta_d; nu_ref] and tau_ff(nu_ref) over k..k + N_INNER.
    pub states: Reference<10, 5>,
}

impl Default for TrackingReference {
    fn default() -> Self {
        Self {
            poses: vec![Vector5::zeros(); N_OUTER + 1],
            states: Reference::constant(SVector::zeros(), Vector5::zeros(), N_INNER),
        }
    }
}

impl Signal for TrackingReference {
    fn signal(&self) -> &[f64] {
        self.poses[0].as_slice()
    }
}

impl TrackingReference {
    /// Fills the reference for sample k of `scenario` (feed-forward from `vehicle`).
    pub fn fill(&mut self, scenario: &Scenario, vehicle: &Rov5Dof, k: usize) {
        for (i, p) in self.poses.iter_mut().enumerate() {
            *p = scenario.pose(k + i);
        }
        for i in 0..=N_INNER {
            let eta = scenario.pose(k + i);
            let nu = scenario.body_velocity(k + i);
            self.states.x[i] = Plant::join(&eta, &nu);
            if i < N_INNER {
                self.states.u[i] = vehicle.feed_forward(&eta, &nu, &Vector5::zeros());
            }
        }
    }
}

/// 2 pi multiple that brings a reference yaw next to the vehicle's (both unwrapped).
pub fn yaw_shift(psi: f64, psi_ref: f64) -> f64 {
    2.0 * PI * ((psi - psi_ref) / (2.0 * PI)).round()
}

/// Default QP settings with the given backend.
fn qp_settings(backend: QpBackend) -> QpSettings {
    QpSettings {
        backend,
        ..Default::default()
    }
}

/// The input polytope of the paper's thrusters.
pub fn thruster_polytope() -> Polytope<5> {
    ThrusterLayout::paper()
        .feasible_tau_polytope()
        .expect("the paper's layout gives a valid polytope")
}

/// The outer LMPC (eq. 13-20): x = [eta; nu(k-1)] with the measured nu as nu(k-1), input
/// dnu, J frozen at the current pose, cost sum ||eta - eta_d||^2_Qo + ||dnu||^2_Ro, limits
/// |dnu| <= (0.2, 0.2, 0.2, 0.1, 0.1) and |nu| <= (0.6, 0.6, 0.6, 0.2, 0.2).
pub struct OuterLmpc {
    lmpc: Lmpc<FrozenKinematics<5, 10>, 10, 5, 5>,
    kin: OuterKinematicModel<Rov5Dof, 5, 10>,
    y_ref: Vec<Vector5<f64>>,
}

impl OuterLmpc {
    /// The outer LMPC for `vehicle` with the project's defaults (default QP backend).
    ///
    /// # Errors
    /// Construction errors of the LMPC.
    pub fn new(vehicle: Rov5Dof) -> Result<Self, PaperError> {
        Self::with_backend(vehicle, QpBackend::Auto)
    }

    /// As [`OuterLmpc::new`] with a chosen QP backend.
    ///
    /// # Errors
    /// Construction errors of the LMPC.
    pub fn with_backend(vehicle: Rov5Dof, backend: QpBackend) -> Result<Self, PaperError> {
        let kin = OuterKinematicModel::<_, 5, 10>::new(vehicle, 0.5)?;
        let model = kin.frozen_at(&Vector5::zeros())?;
        let input = Polytope::symmetric_box(&Vector5::new(0.2, 0.2, 0.2, 0.1, 0.1))?;
        let nu_max = Vector5::new(0.6, 0.6, 0.6, 0.2, 0.2);
        let lower = SVector::<f64, 10>::from_fn(|i, _| {
            if i < 5 {
                f64::NEG_INFINITY
            } else {
                -nu_max[i - 5]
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
        let c = SMatrix::<f64, 5, 10>::from_fn(|r, c| if r == c { 1.0 } else { 0.0 });
        let settings = LmpcSettings {
            horizon: N_OUTER,
            qp: qp_settings(backend),
            ..Default::default()
        };
        Ok(Self {
            lmpc: Lmpc::new(model, c, settings, constraints)?,
            kin,
            y_ref: vec![Vector5::zeros(); N_OUTER],
        })
    }

    /// The wrapped LMPC.
    pub fn lmpc(&self) -> &Lmpc<FrozenKinematics<5, 10>, 10, 5, 5> {
        &self.lmpc
    }

    /// One LMPC solve: the velocity increment for state x and reference poses.
    ///
    /// # Errors
    /// Solver failures.
    pub fn increment(
        &mut self,
        x: &State,
        poses: &[Vector5<f64>],
    ) -> Result<Vector5<f64>, PaperError> {
        let (eta, nu) = split(x);
        *self.lmpc.model_mut() = self.kin.frozen_at(&eta)?;
        let shift = yaw_shift(eta[4], poses[0][4]);
        for (i, y) in self.y_ref.iter_mut().enumerate() {
            *y = poses[i + 1];
            y[4] += shift;
        }
        let x0 = OuterKinematicModel::<Rov5Dof, 5, 10>::state(&eta, &nu);
        self.lmpc.solve(&x0, 0, &self.y_ref)?;
        Ok(self.lmpc.predicted_inputs()[0])
    }
}

impl control_core::Policy for OuterLmpc {
    type Obs = State;
    type Ref = TrackingReference;
    type Out = Vector5<f64>;
    type Error = PaperError;
    fn act(&mut self, x: &State, r: &TrackingReference) -> Result<Vector5<f64>, PaperError> {
        self.increment(x, &r.poses)
    }
    fn reset(&mut self) {
        self.lmpc.reset();
    }
}

/// The DNN's input (Sec. 3.1.1): [nu(k-1), e(k-1), e(k), nu(k)].
///
/// e = eta - eta_d with the yaw error wrapped, and its **position part expressed in the
/// body frame** of the current attitude: e_p = J1(eta)^T (p - p_d). The paper leaves the
/// frame open; in the earth frame the map from error to body-velocity increment depends on
/// the heading, which is not an input, so a network trained on it cannot learn it (measured:
/// earth-frame features diverged in closed loop once the helix heading left the range the
/// data covered). docs/reproduction.md records the choice.
#[derive(Debug, Clone, Default)]
pub struct FeatureMap {
    prev: Option<(Vector5<f64>, Vector5<f64>)>,
}

impl FeatureMap {
    /// Features for state x and desired pose eta_d; remembers nu and the error for the next
    /// sample (on the first sample the previous values equal the current ones).
    pub fn features(&mut self, x: &State, eta_d: &Vector5<f64>) -> [f64; 20] {
        let (eta, nu) = split(x);
        let e = pose_error(&eta, eta_d);
        let (nu_prev, e_prev) = self.prev.unwrap_or((nu, e));
        self.prev = Some((nu, e));
        let to_body = |e: &Vector5<f64>| -> Vector5<f64> {
            let (st, ct) = eta[3].sin_cos();
            let (sp, cp) = eta[4].sin_cos();
            let r =
                nalgebra::Matrix3::new(ct * cp, -sp, st * cp, ct * sp, cp, st * sp, -st, 0.0, ct);
            let p = r.transpose() * nalgebra::Vector3::new(e[0], e[1], e[2]);
            Vector5::new(p[0], p[1], p[2], e[3], e[4])
        };
        let mut f = [0.0; 20];
        f[..5].copy_from_slice(nu_prev.as_slice());
        f[5..10].copy_from_slice(to_body(&e_prev).as_slice());
        f[10..15].copy_from_slice(to_body(&e).as_slice());
        f[15..].copy_from_slice(nu.as_slice());
        f
    }

    /// Forgets the previous sample.
    pub fn reset(&mut self) {
        self.prev = None;
    }
}

/// The outer DNN (Sec. 3.1.1): [`FeatureMap`] -> network -> dnu.
pub struct OuterDnn {
    mlp: Mlp,
    map: FeatureMap,
    out: [f64; 5],
}

impl OuterDnn {
    /// Wraps a 20 -> ... -> 5 network.
    ///
    /// # Errors
    /// [`PaperError::Setup`] when the network's widths are not 20 and 5.
    pub fn new(mlp: Mlp) -> Result<Self, PaperError> {
        if mlp.inputs() != 20 || mlp.outputs() != 5 {
            return Err(PaperError::Setup(format!(
                "the outer DNN must map 20 -> 5, this one maps {} -> {}",
                mlp.inputs(),
                mlp.outputs()
            )));
        }
        Ok(Self {
            mlp,
            map: FeatureMap::default(),
            out: [0.0; 5],
        })
    }
}

impl control_core::Policy for OuterDnn {
    type Obs = State;
    type Ref = TrackingReference;
    type Out = Vector5<f64>;
    type Error = PaperError;
    fn act(&mut self, x: &State, r: &TrackingReference) -> Result<Vector5<f64>, PaperError> {
        let f = self.map.features(x, &r.poses[0]);
        self.mlp.forward(&f, &mut self.out)?;
        Ok(Vector5::from(self.out))
    }
    fn reset(&mut self) {
        self.map.reset();
    }
}

/// Either outer policy.
pub enum OuterPolicy {
    /// LMPC (the DNN's teacher).
    Lmpc(Box<OuterLmpc>),
    /// The trained DNN.
    Dnn(Box<OuterDnn>),
}

impl control_core::Policy for OuterPolicy {
    type Obs = State;
    type Ref = TrackingReference;
    type Out = Vector5<f64>;
    type Error = PaperError;
    fn act(&mut self, x: &State, r: &TrackingReference) -> Result<Vector5<f64>, PaperError> {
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

/// Terminal ingredients of the inner loop (Theorem 1; see the `terminal_set` example).
///
/// # Errors
/// Synthesis errors.
pub fn inner_terminal_set(vehicle: &Rov5Dof) -> Result<TerminalSet<5, 5>, PaperError> {
    let err = VelocityErrorDynamics::new(vehicle.clone(), Vector5::zeros(), Vector5::zeros())?;
    terminal_at_rest(&Rk4::new(err, 0.5, 1)?, SMatrix::identity() * 300.0)
}

/// Theorem 1's ingredients at the origin with R = 0.01 I, the thrust polytope and 100
/// sampled directions (shared by the inner and single-loop NMPCs).
fn terminal_at_rest<M: control_core::Linearize<NX, 5>, const NX: usize>(
    model: &M,
    q: SMatrix<f64, NX, NX>,
) -> Result<TerminalSet<NX, 5>, PaperError> {
    let r = SMatrix::<f64, 5, 5>::identity() * 0.01;
    let settings = TerminalSettings {
        directions: 100,
        ..Default::default()
    };
    Ok(TerminalSet::synthesize(
        model,
        &SVector::zeros(),
        &Vector5::zeros(),
        &q,
        &r,
        &thruster_polytope(),
        None,
        &settings,
    )?)
}

/// The inner velocity NMPC (eq. 24-30, dtau reading): error dynamics about nu_d at the
/// measured pose, input dtau = tau - tau_ff(nu_d), Q = 300 I, R = 0.01 I, N = 5, the
/// Theorem-1 terminal penalty P and set { e^T P e <= alpha_verified }, thrust polytope on
/// the total force. Output: tau.
pub struct InnerNmpc {
    nmpc: Nmpc<Rk4<VelocityErrorDynamics<Rov5Dof, 5>>, 5, 5>,
    zero: Reference<5, 5>,
    planned: Vec<Vector5<f64>>,
}

impl InnerNmpc {
    /// Builds the inner loop for `vehicle` with its terminal set (default QP backend).
    ///
    /// # Errors
    /// Construction errors.
    pub fn new(vehicle: Rov5Dof, terminal: &TerminalSet<5, 5>) -> Result<Self, PaperError> {
        Self::with_backend(vehicle, terminal, QpBackend::Auto)
    }

    /// As [`InnerNmpc::new`] with a chosen QP backend.
    ///
    /// # Errors
    /// Construction errors.
    pub fn with_backend(
        vehicle: Rov5Dof,
        terminal: &TerminalSet<5, 5>,
        backend: QpBackend,
    ) -> Result<Self, PaperError> {
        let err = VelocityErrorDynamics::new(vehicle, Vector5::zeros(), Vector5::zeros())?;
        let model = Rk4::new(err, 0.5, 1)?;
        let settings = NmpcSettings {
            horizon: N_INNER,
            p: terminal.p,
            qp: qp_settings(backend),
            ..Default::default()
        };
        let constraints = NmpcConstraints {
            input: Some(thruster_polytope()),
            state_box: None,
            terminal: Some(TerminalConstraint {
                p: terminal.p,
                alpha: terminal.alpha_verified,
            }),
        };
        Ok(Self {
            nmpc: Nmpc::new(model, settings, constraints)?,
            zero: Reference::constant(Vector5::zeros(), Vector5::zeros(), N_INNER),
            planned: Vec::with_capacity(N_INNER),
        })
    }

    /// The wrapped NMPC.
    pub fn nmpc(&self) -> &Nmpc<Rk4<VelocityErrorDynamics<Rov5Dof, 5>>, 5, 5> {
        &self.nmpc
    }
}

impl control_core::Policy for InnerNmpc {
    type Obs = State;
    type Ref = Vector5<f64>;
    type Out = Vector5<f64>;
    type Error = PaperError;
    fn act(&mut self, x: &State, nu_d: &Vector5<f64>) -> Result<Vector5<f64>, PaperError> {
        let (eta, nu) = split(x);
        self.nmpc
            .model_mut()
            .model_mut()
            .set_operating_point(*nu_d, eta)?;
        let tau_ff = *self.nmpc.model().model().feed_forward();
        self.nmpc.set_input_shift(tau_ff)?;
        self.nmpc.solve(&(nu - nu_d), 0, &self.zero)?;
        self.planned.clear();
        self.planned
            .extend(self.nmpc.predicted_inputs().iter().map(|d| d + tau_ff));
        Ok(self.planned[0])
    }
    fn reset(&mut self) {
        self.nmpc.reset();
        self.planned.clear();
    }
}

impl Predictive for InnerNmpc {
    fn planned_outputs(&self) -> &[Vector5<f64>] {
        &self.planned
    }
    fn planned_state(&self, i: usize) -> Option<&[f64]> {
        self.nmpc.planned_state(i)
    }
}

/// The single-loop NMPC of Sec. 4.2 over [eta; nu]: pose cost Q = 300 I on the previewed
/// reference, R = 0.01 I on tau - tau_ff(reference), N = 5, terminal penalty P from
/// Theorem 1 for its own linearisation (at rest), thrust polytope.
///
/// The terminal *set* is not imposed: its verified level (alpha ~ 1, a pose radius of
/// about 8 mm) makes the OCP infeasible whenever the vehicle is more than a centimetre off
/// the reference 2.5 s ahead, which includes the paper's own 1.4 m initial offset (every
/// solve failed with it). docs/reproduction.md records this.
pub struct SingleLoopNmpc {
    nmpc: Nmpc<Rk4<Plant>, 10, 5>,
    reference: Reference<10, 5>,
}

/// The single loop's state weight: Q = 300 I on the pose, nothing on the velocity.
fn pose_weight() -> SMatrix<f64, 10, 10> {
    SMatrix::from_fn(|r, c| if r == c && r < 5 { 300.0 } else { 0.0 })
}

/// Terminal ingredients of the single-loop NMPC (linearised at rest, pose weights only).
///
/// # Errors
/// Synthesis errors.
pub fn single_loop_terminal_set(vehicle: &Rov5Dof) -> Result<TerminalSet<10, 5>, PaperError> {
    let model = Rk4::new(Plant::new(vehicle.clone(), OceanCurrent::None)?, 0.5, 1)?;
    terminal_at_rest(&model, pose_weight())
}

impl SingleLoopNmpc {
    /// Builds the single-loop NMPC (default QP backend).
    ///
    /// # Errors
    /// Construction errors.
    pub fn new(vehicle: Rov5Dof, terminal: &TerminalSet<10, 5>) -> Result<Self, PaperError> {
        Self::with_backend(vehicle, terminal, QpBackend::Auto)
    }

    /// As [`SingleLoopNmpc::new`] with a chosen QP backend.
    ///
    /// # Errors
    /// Construction errors.
    pub fn with_backend(
        vehicle: Rov5Dof,
        terminal: &TerminalSet<10, 5>,
        backend: QpBackend,
    ) -> Result<Self, PaperError> {
        let model = Rk4::new(Plant::new(vehicle, OceanCurrent::None)?, 0.5, 1)?;
        let q = pose_weight();
        let settings = NmpcSettings {
            horizon: N_INNER,
            q,
            p: terminal.p,
            qp: qp_settings(backend),
            ..Default::default()
        };
        let constraints = NmpcConstraints {
            input: Some(thruster_polytope()),
            state_box: None,
            terminal: None,
        };
        Ok(Self {
            nmpc: Nmpc::new(model, settings, constraints)?,
            reference: Reference::constant(SVector::zeros(), Vector5::zeros(), N_INNER),
        })
    }

    /// The wrapped NMPC.
    pub fn nmpc(&self) -> &Nmpc<Rk4<Plant>, 10, 5> {
        &self.nmpc
    }
}

impl control_core::Policy for SingleLoopNmpc {
    type Obs = State;
    type Ref = TrackingReference;
    type Out = Vector5<f64>;
    type Error = PaperError;
    fn act(&mut self, x: &State, r: &TrackingReference) -> Result<Vector5<f64>, PaperError> {
        let shift = yaw_shift(x[4], r.states.x[0][4]);
        self.reference.u.copy_from_slice(&r.states.u);
        for (dst, src) in self.reference.x.iter_mut().zip(&r.states.x) {
            *dst = *src;
            dst[4] += shift;
        }
        self.nmpc.solve(x, 0, &self.reference)?;
        Ok(self.nmpc.predicted_inputs()[0])
    }
    fn reset(&mut self) {
        self.nmpc.reset();
    }
}

impl Predictive for SingleLoopNmpc {
    fn planned_outputs(&self) -> &[Vector5<f64>] {
        self.nmpc.planned_outputs()
    }
    fn planned_state(&self, i: usize) -> Option<&[f64]> {
        self.nmpc.planned_state(i)
    }
}
