//! The inner loop's velocity-error dynamics (eq. 24) and the feed-forward force.

use crate::FossenModel;
use control_core::{
    Adjoint, ContinuousDynamics, ContinuousJacobian, Error as CoreError, Linearization,
};
use nalgebra::{SMatrix, SVector};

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
/// M e_dot = tau + tau_d - C_RB(nu) nu - (C_A(nu_r) + D(nu_r)) nu_r - g(eta),  nu = e + nu_d, nu_r = nu - nu_c,
/// (tau_d: an estimated unmodelled force, zero unless set), which is the paper's M e_dot + C(nu) e + D(nu) e + g(eta) + (C(nu) + D(nu)) nu_d = tau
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
    /// An estimated generalised force the model does not have (body frame, added to tau).
    tau_d: SVector<f64, N>,
    input: ErrorInput,
    tau_ff: SVector<f64, N>,
    /// g(eta) - tau_d at the frozen pose: constant over a sample, so it is evaluated once
    /// per operating point instead of at every stage (g costs a `sin_cos`). With tau_d = 0
    /// it is g(eta) exactly.
    g_eta: SVector<f64, N>,
    /// The diagonal of M^-1 when M is diagonal (centre of mass at the body origin, no
    /// off-diagonal added mass): A = -M^-1 dh/dnu is then a row scaling, not a product.
    minv_diagonal: Option<SVector<f64, N>>,
}

/// The diagonal of `m` if every off-diagonal entry is exactly zero.
fn exact_diagonal<const N: usize>(m: &SMatrix<f64, N, N>) -> Option<SVector<f64, N>> {
    let off_zero = (0..N).all(|j| (0..N).all(|i| i == j || m[(i, j)] == 0.0));
    off_zero.then(|| m.diagonal())
}

impl<V: FossenModel<N>, const N: usize> VelocityErrorDynamics<V, N> {
    /// Error dynamics about the desired velocity `nu_d` at pose `eta`, still water,
    /// input = deviation from the feed-forward force.
    ///
    /// ```
    /// use control_core::ContinuousDynamics;
    /// use rov_model::{FossenModel, Rov5Dof, VelocityErrorDynamics};
    /// use nalgebra::Vector5;
    /// let rov = Rov5Dof::paper();
    /// let nu_d = Vector5::new(0.2, 0.0, 0.05, 0.0, 0.01);
    /// let eta = Vector5::new(0.0, 0.0, 3.0, 0.1, 0.5);
    /// let err = VelocityErrorDynamics::new(rov.clone(), nu_d, eta)?;
    /// // The feed-forward holds nu_d: zero error and zero deviation stay at rest.
    /// assert_eq!(err.feed_forward(), &rov.feed_forward(&eta, &nu_d, &Vector5::zeros()));
    /// let rate = err.derivative(&Vector5::zeros(), &Vector5::zeros(), 0.0)?;
    /// assert!(rate.amax() < 1e-12);
    /// // A deviation dtau accelerates the error by M^-1 dtau at e = 0.
    /// let dtau = Vector5::new(100.0, 0.0, 0.0, 0.0, 0.0);
    /// let rate = err.derivative(&Vector5::zeros(), &dtau, 0.0)?;
    /// assert!((rate - rov.mass_inverse() * dtau).amax() < 1e-12);
    /// # Ok::<(), control_core::Error>(())
    /// ```
    ///
    /// # Errors
    /// [`CoreError::NonFinite`] for non-finite `nu_d` or `eta`.
    pub fn new(vehicle: V, nu_d: SVector<f64, N>, eta: SVector<f64, N>) -> Result<Self, CoreError> {
        let mut s = Self {
            vehicle,
            nu_d: SVector::zeros(),
            eta: SVector::zeros(),
            nu_c: SVector::zeros(),
            tau_d: SVector::zeros(),
            input: ErrorInput::default(),
            tau_ff: SVector::zeros(),
            g_eta: SVector::zeros(),
            minv_diagonal: None,
        };
        s.minv_diagonal = exact_diagonal(s.vehicle.mass_inverse());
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
        self.tau_ff = self.vehicle.feed_forward(&self.eta, &self.nu_d, &self.nu_c) - self.tau_d;
        Ok(self)
    }

    /// Sets what an estimator knows of the water and the model's gaps, for the next
    /// solves: the body-frame current `nu_c` (the drag acts on nu_r = nu - nu_c) and a
    /// generalised force `tau_d` the model does not have (body frame, added to tau). The
    /// feed-forward then holds nu_d against both, tau_ff = C_RB(nu_d) nu_d + (C_A + D)(nu_dr)
    /// nu_dr + g(eta) - tau_d, and the predictions include them: this is what makes an
    /// inner loop offset-free (docs/reproduction.md, "Offset-free dual loop").
    ///
    /// ```
    /// use control_core::ContinuousDynamics;
    /// use rov_model::{FossenModel, Rov5Dof, VelocityErrorDynamics};
    /// use nalgebra::Vector5;
    /// let rov = Rov5Dof::paper();
    /// let nu_d = Vector5::new(0.2, 0.0, 0.0, 0.0, 0.0);
    /// let mut err = VelocityErrorDynamics::new(rov.clone(), nu_d, Vector5::zeros())?;
    /// let nu_c = Vector5::new(0.0, 0.1, 0.0, 0.0, 0.0);
    /// let tau_d = Vector5::new(-30.0, 0.0, 0.0, 0.0, 0.0);
    /// err.set_disturbance(nu_c, tau_d)?;
    /// // The plant's acceleration with tau_ff + tau_d applied at nu = nu_d is zero:
    /// let tau = err.feed_forward() + tau_d;
    /// let a = rov.acceleration(&Vector5::zeros(), &nu_d, &nu_c, &tau)?;
    /// assert!(a.amax() < 1e-12);
    /// // and so is the error dynamics' rate at (e, dtau) = (0, 0).
    /// assert!(err.derivative(&Vector5::zeros(), &Vector5::zeros(), 0.0)?.amax() < 1e-12);
    /// # Ok::<(), control_core::Error>(())
    /// ```
    ///
    /// # Errors
    /// [`CoreError::NonFinite`] for a non-finite current or force.
    pub fn set_disturbance(
        &mut self,
        nu_c: SVector<f64, N>,
        tau_d: SVector<f64, N>,
    ) -> Result<(), CoreError> {
        control_core::check_finite("current nu_c", nu_c.as_slice())?;
        control_core::check_finite("disturbance force tau_d", tau_d.as_slice())?;
        self.nu_c = nu_c;
        self.tau_d = tau_d;
        self.g_eta = self.vehicle.restoring(&self.eta) - tau_d;
        self.tau_ff = self.vehicle.feed_forward(&self.eta, &self.nu_d, &nu_c) - tau_d;
        Ok(())
    }

    /// The current the predictions use (body frame).
    pub fn current(&self) -> &SVector<f64, N> {
        &self.nu_c
    }

    /// The unmodelled force the predictions use (body frame).
    pub fn disturbance_force(&self) -> &SVector<f64, N> {
        &self.tau_d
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
        self.g_eta = self.vehicle.restoring(&eta) - self.tau_d;
        self.tau_ff = self.vehicle.feed_forward(&eta, &nu_d, &self.nu_c) - self.tau_d;
        Ok(())
    }

    /// M^-1 v (a component-wise product when M is diagonal; bit-identical either way,
    /// since the skipped terms are exact zeros).
    #[inline]
    fn mass_inverse_mul(&self, v: &SVector<f64, N>) -> SVector<f64, N> {
        match &self.minv_diagonal {
            Some(d) => d.component_mul(v),
            None => self.vehicle.mass_inverse() * v,
        }
    }

    /// e_dot = M^-1 (tau - h - g(eta)) for the force that `u` stands for and the velocity
    /// forces `h` at nu = e + nu_d.
    #[inline(always)]
    fn rate(&self, u: &SVector<f64, N>, h: &SVector<f64, N>) -> SVector<f64, N> {
        self.mass_inverse_mul(&(self.force(u) - h - self.g_eta))
    }

    /// Ok when every result is finite; else the error of the first non-finite one, in the
    /// order given, with its cause named by `diagnose`.
    #[inline(always)]
    fn check_results<const K: usize>(
        &self,
        e: &SVector<f64, N>,
        u: &SVector<f64, N>,
        results: [(&'static str, &[f64]); K],
    ) -> Result<(), CoreError> {
        match results.iter().find(|(_, r)| !control_core::all_finite(r)) {
            None => Ok(()),
            Some((what, r)) => Err(self.diagnose(e, u, what, r)),
        }
    }

    /// The error of a non-finite result (`what`, `result`): the input that caused it,
    /// named as [`FossenModel::acceleration`] names it, else the first bad entry of the
    /// result. Only called off the hot path, once a result is known to be non-finite.
    fn diagnose(
        &self,
        e: &SVector<f64, N>,
        u: &SVector<f64, N>,
        what: &'static str,
        result: &[f64],
    ) -> CoreError {
        let named = control_core::check_finite("error e", e.as_slice())
            .and_then(|()| control_core::check_finite("input u", u.as_slice()))
            .and_then(|()| {
                self.vehicle
                    .acceleration(
                        &self.eta,
                        &(e + self.nu_d),
                        &self.nu_c,
                        &(self.force(u) + self.tau_d),
                    )
                    .map(|_| ())
            });
        match named {
            Err(err) => err,
            Ok(()) => {
                let index = result.iter().position(|v| !v.is_finite()).unwrap_or(0);
                CoreError::NonFinite {
                    what,
                    index,
                    value: result.get(index).copied().unwrap_or(f64::NAN),
                }
            }
        }
    }

    /// The feed-forward force tau_ff = C_RB(nu_d) nu_d + (C_A + D)(nu_d - nu_c) (nu_d - nu_c) + g(eta)
    /// - tau_d (tau_d: [`VelocityErrorDynamics::set_disturbance`], zero by default).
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

// The three evaluations below are eq. 5 written out, M^-1 (tau - h(nu, nu_c) - g(eta)),
// with g(eta) cached per operating point; the same terms, in the same order, as
// `FossenModel::acceleration`. Their inputs are checked through their outputs: a NaN or
// infinity in e, u (or an overflow) makes the result non-finite, and only then is the
// culprit named (`diagnose`), so the hot path pays one finiteness check per result.
impl<V: FossenModel<N>, const N: usize> ContinuousDynamics<N, N> for VelocityErrorDynamics<V, N> {
    #[inline(always)]
    fn derivative(
        &self,
        e: &SVector<f64, N>,
        u: &SVector<f64, N>,
        _t: f64,
    ) -> Result<SVector<f64, N>, CoreError> {
        let nu = e + self.nu_d;
        let value = self.rate(u, &self.vehicle.velocity_forces(&nu, &self.nu_c));
        self.check_results(e, u, [("acceleration nu_dot", value.as_slice())])?;
        Ok(value)
    }
}

impl<V: FossenModel<N>, const N: usize> ContinuousJacobian<N, N> for VelocityErrorDynamics<V, N> {
    /// Analytic: A = -M^-1 dh/dnu at nu = e + nu_d, B = M^-1.
    // Always inlined into the RK4 chain rule: its result (two N x N matrices) was
    // otherwise returned through memory by `memcpy` at every stage.
    #[inline(always)]
    fn jacobian(
        &self,
        e: &SVector<f64, N>,
        u: &SVector<f64, N>,
        _t: f64,
    ) -> Result<Linearization<N, N>, CoreError> {
        let nu = e + self.nu_d;
        let (h, dh) = self.vehicle.velocity_forces_with_jacobian(&nu, &self.nu_c);
        let value = self.rate(u, &h);
        let minv = self.vehicle.mass_inverse();
        let a = match &self.minv_diagonal {
            Some(d) => SMatrix::from_fn(|i, j| -(d[i] * dh[(i, j)])),
            None => -(minv * dh),
        };
        self.check_results(
            e,
            u,
            [
                ("acceleration nu_dot", value.as_slice()),
                ("error dynamics Jacobian A", a.as_slice()),
            ],
        )?;
        Ok(Linearization { value, a, b: *minv })
    }

    /// Analytic: with w = M^-T lambda, (df/de)^T lambda = -(dh/dnu)^T w and
    /// (df/du)^T lambda = w (no N x N x N product).
    #[inline(always)]
    fn derivative_adjoint(
        &self,
        e: &SVector<f64, N>,
        u: &SVector<f64, N>,
        _t: f64,
        lambda: &SVector<f64, N>,
    ) -> Result<Adjoint<N, N>, CoreError> {
        let nu = e + self.nu_d;
        let (h, dh) = self.vehicle.velocity_forces_with_jacobian(&nu, &self.nu_c);
        let value = self.rate(u, &h);
        let w = match &self.minv_diagonal {
            Some(d) => d.component_mul(lambda),
            None => self.vehicle.mass_inverse().tr_mul(lambda),
        };
        let x = -dh.tr_mul(&w);
        self.check_results(
            e,
            u,
            [
                ("acceleration nu_dot", value.as_slice()),
                ("error dynamics adjoint", w.as_slice()),
                ("error dynamics adjoint", x.as_slice()),
            ],
        )?;
        Ok(Adjoint { value, x, u: w })
    }
}
