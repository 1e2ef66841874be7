//! The paper's controllers as `control_core::Policy` implementations over the plant state
//! x = [eta; nu]: the 5-DOF instantiations of [`crate::vehicle`] with the paper's settings
//! ([`ControllerSettings::paper`]), plus the single-loop NMPC baseline.

use crate::PaperError;
use crate::config::{CheckedSettings, ControllerSettings};
use crate::vehicle::{
    VehicleFeatureMap, VehicleInnerNmpc, VehicleOuterDnn, VehicleOuterLmpc, VehicleOuterPolicy,
    VehicleReference, measured_velocity, qp_settings, terminal_at_rest,
};
use control_core::{Polytope, Predictive, Rk4};
use mpc_core::{Nmpc, NmpcConstraints, NmpcSettings, QpBackend, Reference, TerminalSet};
use nalgebra::{SMatrix, SVector, Vector5};
use nn_infer::Mlp;
use rov_alloc::ThrusterLayout;
use rov_model::{OceanCurrent, Rov5Dof, VehiclePlant};

pub use crate::vehicle::yaw_shift;

/// Plant state x = [eta; nu].
pub type State = SVector<f64, 10>;
/// The plant (no current inside the controllers' models).
pub type Plant = VehiclePlant<Rov5Dof, 5, 10>;
/// Outer LMPC horizon (interpretation.md: 10).
pub const N_OUTER: usize = 10;
/// Inner / single-loop NMPC horizon (the paper: N_p = N_c = 5).
pub const N_INNER: usize = 5;

/// The paper's settings checked for 5 DOFs.
pub fn paper_settings() -> CheckedSettings<5> {
    ControllerSettings::paper()
        .check::<5>()
        .expect("the paper's settings are valid for 5 DOFs")
}

/// Splits x into (eta, nu).
pub fn split(x: &State) -> (Vector5<f64>, Vector5<f64>) {
    Plant::split(x)
}

/// The measured body velocity nu of x: what the outer loop's increment is added to
/// (`dual_loop::IncrementOnMeasured`).
pub fn measured_nu(x: &State) -> Vector5<f64> {
    measured_velocity::<5, 10>(x)
}

/// The reference of the reproduction's controllers: poses over the outer horizon
/// (N_OUTER), states and feed-forward over the inner horizon (N_INNER).
pub type TrackingReference = VehicleReference<5, 10>;

impl Default for VehicleReference<5, 10> {
    fn default() -> Self {
        Self::new(N_OUTER, N_INNER)
    }
}

/// The input polytope of the paper's thrusters.
pub fn thruster_polytope() -> Polytope<5> {
    ThrusterLayout::paper()
        .feasible_tau_polytope()
        .expect("the paper's layout gives a valid polytope")
}

/// The outer LMPC (eq. 13-20) with the paper's settings: Q_o = 10 I, R_o = I, N = 10,
/// |dnu| <= (0.2, 0.2, 0.2, 0.1, 0.1), |nu| <= (0.6, 0.6, 0.6, 0.2, 0.2).
pub type OuterLmpc = VehicleOuterLmpc<Rov5Dof, 5, 10>;

impl VehicleOuterLmpc<Rov5Dof, 5, 10> {
    /// The outer LMPC for `vehicle` with the paper's settings (default QP backend).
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
        Self::with_settings(vehicle, &paper_settings(), backend)
    }
}

/// The DNN's 20 features for the paper's ROV (see [`VehicleFeatureMap`]).
pub type FeatureMap = VehicleFeatureMap<Rov5Dof, 5>;

impl Default for VehicleFeatureMap<Rov5Dof, 5> {
    fn default() -> Self {
        Self::new(Rov5Dof::paper())
    }
}

/// The outer DNN of the paper's ROV (20 -> ... -> 5).
pub type OuterDnn = VehicleOuterDnn<Rov5Dof, 5, 10>;

impl VehicleOuterDnn<Rov5Dof, 5, 10> {
    /// Wraps a 20 -> ... -> 5 network (the feature map uses the paper's kinematics, which
    /// the centre-of-mass shift does not change).
    ///
    /// # Errors
    /// [`PaperError::Setup`] when the network's widths are not 20 and 5.
    pub fn new(mlp: Mlp) -> Result<Self, PaperError> {
        Self::with_vehicle(Rov5Dof::paper(), mlp)
    }
}

/// Either outer policy of the paper's ROV.
pub type OuterPolicy = VehicleOuterPolicy<Rov5Dof, 5, 10>;

/// Terminal ingredients of the inner loop (Theorem 1; see the `terminal_set` example).
///
/// # Errors
/// Synthesis errors.
pub fn inner_terminal_set(vehicle: &Rov5Dof) -> Result<TerminalSet<5, 5>, PaperError> {
    crate::vehicle::inner_terminal_set(vehicle, &thruster_polytope(), &paper_settings())
}

/// The inner velocity NMPC (eq. 24-30) with the paper's settings: Q = 300 I, R = 0.01 I,
/// N = 5, the Theorem-1 terminal penalty and set, the thrust polytope. Output: tau.
pub type InnerNmpc = VehicleInnerNmpc<Rov5Dof, 5, 10>;

impl VehicleInnerNmpc<Rov5Dof, 5, 10> {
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
        Self::with_settings(
            vehicle,
            terminal,
            thruster_polytope(),
            &paper_settings(),
            backend,
        )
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
    terminal_at_rest(
        &model,
        &pose_weight(),
        &(SMatrix::<f64, 5, 5>::identity() * 0.01),
        &thruster_polytope(),
        100,
    )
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
