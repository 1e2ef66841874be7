//! The paper's controllers: the 5-DOF instantiation of dual-loop's published vehicle
//! dual loop ([`dual_loop::DualLoopDesign`] with the paper's ROV, thrusters and settings),
//! plus the single-loop NMPC baseline of Sec. 4.2 (which is the paper's only).

use crate::PaperError;
use control_core::{Polytope, Predictive, Rk4};
use dual_loop::DualLoopSettings;
use mpc_core::{
    Nmpc, NmpcConstraints, NmpcSettings, QpBackend, QpSettings, Reference, TerminalSet,
    TerminalSettings,
};
use nalgebra::{SMatrix, SVector, Vector5};
use rov_alloc::ThrusterLayout;
use rov_model::{OceanCurrent, Rov5Dof, VehiclePlant, VehicleState, yaw_shift};

/// Plant state x = [eta; nu].
pub type State = SVector<f64, 10>;
/// The plant (no current inside the controllers' models).
pub type Plant = VehiclePlant<Rov5Dof, 5, 10>;
/// Outer LMPC horizon (docs/reproduction.md: 10).
pub const N_OUTER: usize = 10;
/// Inner / single-loop NMPC horizon (the paper: N_p = N_c = 5).
pub const N_INNER: usize = 5;

/// The design of the paper's dual loop: its ROV, its six thrusters (eq. 38), its settings.
pub type PaperDesign = dual_loop::DualLoopDesign<Rov5Dof, 5, 10, 6>;
/// The paper's reference: poses over the outer horizon, states and feed-forward over the inner.
pub type TrackingReference = dual_loop::TrackingReference<5, 10>;
/// The outer LMPC of the paper's ROV (eq. 13-20).
pub type OuterLmpc = dual_loop::OuterLmpc<Rov5Dof, 5, 10>;
/// The outer DNN of the paper's ROV (20 -> ... -> 5).
pub type OuterDnn = dual_loop::OuterDnn<Rov5Dof, 5, 10>;
/// Either outer policy of the paper's ROV.
pub type OuterPolicy = dual_loop::OuterPolicy<Rov5Dof, 5, 10>;
/// The DNN's 20 features for the paper's ROV.
pub type FeatureMap = dual_loop::FeatureMap<Rov5Dof, 5>;
/// The inner velocity NMPC of the paper's ROV (eq. 24-30).
pub type InnerNmpc = dual_loop::InnerNmpc<Rov5Dof, 5, 10>;

/// The paper's settings with the given QP backend.
pub fn paper_settings_with(backend: QpBackend) -> DualLoopSettings<5> {
    DualLoopSettings {
        backend,
        ..DualLoopSettings::paper()
    }
}

/// The paper's dual-loop design for `vehicle` (the plain ROV or its centre-of-mass-shift
/// variant) with `settings`.
///
/// # Errors
/// Terminal synthesis errors.
pub fn design_for(
    vehicle: Rov5Dof,
    settings: DualLoopSettings<5>,
) -> Result<PaperDesign, PaperError> {
    Ok(PaperDesign::new(
        vehicle,
        ThrusterLayout::paper(),
        settings,
    )?)
}

/// The paper's design: its ROV, thrusters and settings.
///
/// # Errors
/// Terminal synthesis errors.
pub fn paper_design() -> Result<PaperDesign, PaperError> {
    design_for(Rov5Dof::paper(), DualLoopSettings::paper())
}

/// A zero reference with the paper's horizons.
pub fn tracking_reference() -> TrackingReference {
    TrackingReference::new(N_OUTER, N_INNER)
}

/// Splits x into (eta, nu).
pub fn split(x: &State) -> (Vector5<f64>, Vector5<f64>) {
    let s = VehicleState::from_vector(x);
    (s.eta, s.nu)
}

/// The measured body velocity nu of x.
pub fn measured_nu(x: &State) -> Vector5<f64> {
    dual_loop::vehicle::measured_velocity::<5, 10>(x)
}

/// The input polytope of the paper's thrusters.
pub fn thruster_polytope() -> Polytope<5> {
    ThrusterLayout::paper()
        .feasible_tau_polytope()
        .expect("the paper's layout gives a valid polytope")
}

/// Terminal ingredients of the inner loop (Theorem 1; see the `terminal_set` example):
/// those of the paper's design for `vehicle`.
///
/// # Errors
/// Synthesis errors.
pub fn inner_terminal_set(vehicle: &Rov5Dof) -> Result<TerminalSet<5, 5>, PaperError> {
    Ok(design_for(vehicle.clone(), DualLoopSettings::paper())?
        .terminal()
        .clone())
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
    Ok(TerminalSet::builder(
        &model,
        &pose_weight(),
        &(SMatrix::<f64, 5, 5>::identity() * 0.01),
        &thruster_polytope(),
    )
    .settings(&TerminalSettings {
        directions: 100,
        ..Default::default()
    })
    .synthesize()?)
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
        let settings = NmpcSettings {
            horizon: N_INNER,
            qp: QpSettings {
                backend,
                ..Default::default()
            },
            ..Default::default()
        }
        .with_terminal_set(terminal);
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
    fn resume_after(&mut self, samples: usize) {
        self.nmpc.set_samples_since_solve(samples);
    }
}
