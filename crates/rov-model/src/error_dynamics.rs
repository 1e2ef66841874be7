//! The inner loop's velocity-error dynamics (eq. 24) and the feed-forward force.

use crate::FossenModel;
use control_core::{
    Adjoint, ContinuousAdjoint, ContinuousDynamics, ContinuousJacobian, Error as CoreError,
    Linearization,
};
use nalgebra::SVector;

/// What the input of [`VelocityErrorDynamics`] means.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ErrorInput {
    /// u = dtau = tau - tau_ff(nu_d): the deviation from the feed-forward force
    /// (docs/reproduction.md's reading; (e, dtau) = (0, 0) is an equilibrium for any nu_d).
    #[default]
    FeedForwardDeviation,
    /// u = tau, the paper's literal eq. 24-27 ((0, 0) is an equilibrium only for nu_d = 0).
    Force,
}

/// Eq. 24: with e = nu - nu_d and nu_d held constant,
/// M e_dot = tau - C_RB(nu) nu - (C_A(nu_r) + D(nu_r)) nu_r - g(eta),  nu = e + nu_d, nu_r = nu - nu_c,
/// which is the paper's M e_dot + C(nu) e + D(nu) e + g(eta) + (C(nu) + D(nu)) nu_d = tau
/// when nu_c = 0.
///
/// The pose eta (for g) and the current nu_c are frozen at what the controller knows at the
/// sample; the discrete model of eq. 25 is this wrapped in [`control_core::Rk4`] over Ts.
///
/// ```
/// use control_core::{ContinuousDynamics, ContinuousJacobian};
/// use rov_model::{FossenModel, Rov5Dof, VelocityErrorDynamics};
/// use nalgebra::Vector5;
/// let rov = Rov5Dof::paper();
/// let nu_d = Vector5::new(0.13, 0.0, -0.04, 0.0, -0.02);
/// let err = VelocityErrorDynamics::new(&rov, nu_d, Vector5::zeros()).unwrap();
/// // With dtau = 0 the feed-forward holds nu = nu_d: e = 0 is an equilibrium.
/// let e_dot = err.derivative(&Vector5::zeros(), &Vector5::zeros(), 0.0).unwrap();
/// assert!(e_dot.amax() < 1e-12);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct VelocityErrorDynamics<V, const N: usize> {
    vehicle: V,
    nu_d: SVector<f64, N>,
    eta: SVector<f64, N>,
    nu_c: SVector<f64, N>,
    input: ErrorInput,
    tau_ff: SVector<f64, N>,
}

impl<V: FossenModel<N>, const N: usize> VelocityErrorDynamics<V, N> {
    /// Error dynamics about the desired velocity `nu_d` at pose `eta`, still water,
    /// input = deviation from the feed-forward force.
    ///
    /// # Errors
    /// [`CoreError::NonFinite`] for non-finite `nu_d` or `eta`.
    pub fn new(vehicle: V, nu_d: SVector<f64, N>, eta: SVector<f64, N>) -> Result<Self, CoreError> {
        let mut s = Self {
            vehicle,
            nu_d: SVector::zeros(),
            eta: SVector::zeros(),
            nu_c: SVector::zeros(),
            input: ErrorInput::default(),
            tau_ff: SVector::zeros(),
        };
        s.set_operating_point(nu_d, eta)?;
        Ok(s)
    }

    /// Chooses what the input means (builder style).
    pub fn with_input(mut self, input: ErrorInput) -> Self {
        self.input = input;
        self
    }

    /// Sets a known current (builder style).
    ///
    /// # Errors
    /// Non-finite current.
    pub fn with_current(mut self, nu_c: SVector<f64, N>) -> Result<Self, CoreError> {
        control_core::check_finite("current nu_c", nu_c.as_slice())?;
        self.nu_c = nu_c;
        self.tau_ff = self.vehicle.feed_forward(&self.eta, &self.nu_d, &self.nu_c);
        Ok(self)
    }

    /// Moves the operating point (the per-sample update of an inner-loop controller).
    ///
    /// # Errors
    /// [`CoreError::NonFinite`] for non-finite `nu_d` or `eta`.
    pub fn set_operating_point(
        &mut self,
        nu_d: SVector<f64, N>,
        eta: SVector<f64, N>,
    ) -> Result<(), CoreError> {
        control_core::check_finite("desired velocity nu_d", nu_d.as_slice())?;
        control_core::check_finite("pose eta", eta.as_slice())?;
        self.nu_d = nu_d;
        self.eta = eta;
        self.tau_ff = self.vehicle.feed_forward(&eta, &nu_d, &self.nu_c);
        Ok(())
    }

    /// The feed-forward force tau_ff = C_RB(nu_d) nu_d + (C_A + D)(nu_d - nu_c) (nu_d - nu_c) + g(eta).
    pub fn feed_forward(&self) -> &SVector<f64, N> {
        &self.tau_ff
    }

    /// The desired velocity.
    pub fn nu_d(&self) -> &SVector<f64, N> {
        &self.nu_d
    }

    /// The vehicle.
    pub fn vehicle(&self) -> &V {
        &self.vehicle
    }

    /// The input convention.
    pub fn input(&self) -> ErrorInput {
        self.input
    }

    /// The force tau that an input value u stands for.
    pub fn force(&self, u: &SVector<f64, N>) -> SVector<f64, N> {
        match self.input {
            ErrorInput::FeedForwardDeviation => self.tau_ff + u,
            ErrorInput::Force => *u,
        }
    }
}

impl<V: FossenModel<N>, const N: usize> ContinuousDynamics<N, N> for VelocityErrorDynamics<V, N> {
    fn derivative(
        &self,
        e: &SVector<f64, N>,
        u: &SVector<f64, N>,
        _t: f64,
    ) -> Result<SVector<f64, N>, CoreError> {
        let nu = e + self.nu_d;
        self.vehicle
            .acceleration(&self.eta, &nu, &self.nu_c, &self.force(u))
    }
}

impl<V: FossenModel<N>, const N: usize> ContinuousJacobian<N, N> for VelocityErrorDynamics<V, N> {
    /// Analytic: A = -M^-1 dh/dnu at nu = e + nu_d, B = M^-1.
    fn jacobian(
        &self,
        e: &SVector<f64, N>,
        u: &SVector<f64, N>,
        t: f64,
    ) -> Result<Linearization<N, N>, CoreError> {
        let value = self.derivative(e, u, t)?;
        let nu = e + self.nu_d;
        let minv = self.vehicle.mass_inverse();
        let a = -minv * self.vehicle.velocity_forces_jacobian(&nu, &self.nu_c);
        Ok(Linearization { value, a, b: *minv })
    }
}

impl<V: FossenModel<N>, const N: usize> ContinuousAdjoint<N, N> for VelocityErrorDynamics<V, N> {
    /// Analytic: with w = M^-T lambda, (df/de)^T lambda = -(dh/dnu)^T w and
    /// (df/du)^T lambda = w (no N x N x N product).
    fn derivative_adjoint(
        &self,
        e: &SVector<f64, N>,
        u: &SVector<f64, N>,
        t: f64,
        lambda: &SVector<f64, N>,
    ) -> Result<Adjoint<N, N>, CoreError> {
        let value = self.derivative(e, u, t)?;
        let nu = e + self.nu_d;
        let w = self.vehicle.mass_inverse().tr_mul(lambda);
        let x = -self
            .vehicle
            .velocity_forces_jacobian(&nu, &self.nu_c)
            .tr_mul(&w);
        Ok(Adjoint { value, x, u: w })
    }
}
