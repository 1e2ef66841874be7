//! A Fossen model as a continuous-time plant with state x = [eta; nu] and input tau.

use crate::{Error, FossenModel, OceanCurrent};
use control_core::DofSet;
use control_core::{ContinuousDynamics, ContinuousJacobian, Error as CoreError, Linearization};
use nalgebra::{SMatrix, SVector, Vector3};

/// x = [eta; nu] (NX = 2 N states), u = tau (N inputs), with an ocean current.
///
/// Units and frames: eta in m (NED earth frame) and rad (Euler angles), nu in m/s and rad/s
/// (body frame), tau in N and N m (body frame), time in s.
///
/// This is what the closed-loop simulator integrates and what a single-loop NMPC predicts
/// with. `NX` must equal `2 * N` (checked by [`VehiclePlant::new`]; const generics cannot
/// express it in the type).
///
/// ```
/// use control_core::{DiscreteDynamics, Rk4};
/// use rov_model::{OceanCurrent, Rov5Dof, VehiclePlant};
/// use nalgebra::{SVector, Vector5};
/// let plant = VehiclePlant::<_, 5, 10>::new(Rov5Dof::paper(), OceanCurrent::None).unwrap();
/// let sim = Rk4::new(plant, 0.5, 10).unwrap();
/// let x = SVector::<f64, 10>::zeros();
/// let x1 = sim.step(&x, &Vector5::new(1000.0, 0.0, 0.0, 0.0, 0.0), 0).unwrap();
/// assert!(x1[5] > 0.0 && x1[0] > 0.0); // surging forward
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct VehiclePlant<V, const N: usize, const NX: usize> {
    vehicle: V,
    current: OceanCurrent<N>,
}

impl<V: FossenModel<N>, const N: usize, const NX: usize> VehiclePlant<V, N, NX> {
    /// Wraps a vehicle and a current.
    ///
    /// # Errors
    /// [`Error::StateDimension`] unless NX = 2 N; non-finite current parameters.
    pub fn new(vehicle: V, current: OceanCurrent<N>) -> Result<Self, Error> {
        if NX != 2 * N {
            return Err(Error::StateDimension { ndof: N, nx: NX });
        }
        current.validate_for(&vehicle.dofs())?;
        Ok(Self { vehicle, current })
    }

    /// The vehicle.
    pub fn vehicle(&self) -> &V {
        &self.vehicle
    }

    /// The current.
    pub fn current(&self) -> &OceanCurrent<N> {
        &self.current
    }

    /// Replaces the current.
    ///
    /// # Errors
    /// Non-finite current parameters.
    pub fn set_current(&mut self, current: OceanCurrent<N>) -> Result<(), Error> {
        current.validate_for(&self.vehicle.dofs())?;
        self.current = current;
        Ok(())
    }

    /// Splits a state into (eta, nu).
    pub fn split(x: &SVector<f64, NX>) -> (SVector<f64, N>, SVector<f64, N>) {
        (
            SVector::from_fn(|i, _| x[i]),
            SVector::from_fn(|i, _| x[N + i]),
        )
    }

    /// Joins (eta, nu) into a state.
    pub fn join(eta: &SVector<f64, N>, nu: &SVector<f64, N>) -> SVector<f64, NX> {
        SVector::from_fn(|i, _| if i < N { eta[i] } else { nu[i - N] })
    }
}

impl<V: FossenModel<N>, const N: usize, const NX: usize> ContinuousDynamics<NX, N>
    for VehiclePlant<V, N, NX>
{
    // Inlined into the integrators (and their AVX2 builds): the simulator's hot loop.
    #[inline(always)]
    fn derivative(
        &self,
        x: &SVector<f64, NX>,
        tau: &SVector<f64, N>,
        t: f64,
    ) -> Result<SVector<f64, NX>, CoreError> {
        let (eta, nu) = Self::split(x);
        let nu_c = self.current.body_velocity(&self.vehicle, &eta, t)?;
        let (eta_dot, nu_dot) = self.vehicle.state_rates(&eta, &nu, &nu_c, tau)?;
        Ok(Self::join(&eta_dot, &nu_dot))
    }
}

impl<V: FossenModel<N>, const N: usize, const NX: usize> ContinuousJacobian<NX, N>
    for VehiclePlant<V, N, NX>
{
    /// Analytic: d eta_dot / d eta = d(J nu)/d eta, d eta_dot / d nu = J,
    /// d nu_dot / d eta = -M^-1 dg/deta, d nu_dot / d nu = -M^-1 dh/dnu, d nu_dot / d tau = M^-1.
    /// An earth-fixed current adds -M^-1 (dh/dnu_c) (dnu_c/deta) to d nu_dot / d eta, with
    /// dnu_c/deta in closed form ([`OceanCurrent::body_velocity_jacobian`]: the current's
    /// dependence on attitude and depth). The pose terms come from one
    /// [`FossenModel::pose_terms`], and the value from the same J(eta), g(eta) and
    /// [`FossenModel::velocity_forces_with_jacobian`]: exactly the plant's derivative for
    /// a vehicle whose `state_rates` and `velocity_forces_with_jacobian` compute the
    /// generic sums (the shipped ones, tested); an override that reorders them differs
    /// from the derivative by rounding only.
    fn jacobian(
        &self,
        x: &SVector<f64, NX>,
        tau: &SVector<f64, N>,
        t: f64,
    ) -> Result<Linearization<NX, N>, CoreError> {
        Ok(self.jacobian_parts(x, tau, t)?.0)
    }
}

/// What the plant's Jacobian knows about an earth-fixed current, for a model that
/// estimates the current ([`crate::DisturbedVehicle`]): d nu_dot / d nu_c and J(eta).
pub(crate) struct CurrentSensitivity<const N: usize> {
    /// d nu_dot / d nu_c = M^-1 (dC_A + dD)/dnu_r at nu_r = nu - nu_c.
    pub(crate) nu_dot_nu_c: SMatrix<f64, N, N>,
    /// J(eta), whose block on the translations rotates an earth-fixed velocity.
    pub(crate) kinematics: SMatrix<f64, N, N>,
}

impl<const N: usize> CurrentSensitivity<N> {
    /// d nu_dot / d c for the first `nc` components of an earth-fixed current c (NED):
    /// (d nu_dot / d nu_c) R(eta)^T e_k, the current being linear in c (columns past `nc`
    /// are zero).
    #[inline(always)]
    pub(crate) fn current_columns(&self, dofs: &DofSet<N>, nc: usize) -> SMatrix<f64, N, 3> {
        let mut cols = SMatrix::<f64, N, 3>::zeros();
        for k in 0..nc {
            let unit = Vector3::from_fn(|i, _| f64::from(u8::from(i == k)));
            cols.set_column(
                k,
                &(self.nu_dot_nu_c
                    * crate::current::rotate_into_body(dofs, &self.kinematics, &unit)),
            );
        }
        cols
    }
}

impl<V: FossenModel<N>, const N: usize, const NX: usize> VehiclePlant<V, N, NX> {
    /// The Jacobian and, for an earth-fixed current, its [`CurrentSensitivity`]; the
    /// products an earth-fixed current needs are formed once (J(eta) and (dC_A + dD)/dnu_r
    /// are shared by the value, the pose derivative and the sensitivity). Inlined into the
    /// AVX2 builds of the sensitivity loops that call it.
    #[inline(always)]
    pub(crate) fn jacobian_parts(
        &self,
        x: &SVector<f64, NX>,
        tau: &SVector<f64, N>,
        t: f64,
    ) -> Result<(Linearization<NX, N>, Option<CurrentSensitivity<N>>), CoreError> {
        // The 5 x 5 products through control-core's always-inlined kernel (nalgebra's
        // product is a call, compiled without the callers' AVX2; the same sums in the
        // same order, so the same values).
        use control_core::kernels::mul;
        let (eta, nu) = Self::split(x);
        // The derivative from the terms the Jacobian needs anyway (J(eta), g(eta) and the
        // velocity forces, with the attitude's sines and cosines taken once by a vehicle
        // that overrides `pose_terms`): the same sums as `derivative`, so the same value.
        control_core::check_finite("pose eta", eta.as_slice())?;
        control_core::check_finite("velocity nu", nu.as_slice())?;
        control_core::check_finite("force tau", tau.as_slice())?;
        let dofs = self.vehicle.dofs();
        let earth = self.current.earth_velocity_rows(&dofs, &eta, t);
        let terms = self.vehicle.pose_terms(&eta, &nu, earth.as_ref())?;
        let j = terms.kinematics;
        let nu_c = self.current.body_velocity_at(&dofs, &j, &eta, t);
        control_core::check_finite("current nu_c", nu_c.as_slice())?;
        let (forces, forces_jacobian) = self.vehicle.velocity_forces_with_jacobian(&nu, &nu_c);
        let minv = self.vehicle.mass_inverse();
        let nu_dot = minv * (tau - forces - terms.restoring);
        control_core::check_finite("acceleration nu_dot", nu_dot.as_slice())?;
        let value = Self::join(&(j * nu), &nu_dot);
        let dj = terms.kinematics_jacobian;
        let mut dg = mul(&-minv, &terms.restoring_jacobian);
        let mut sensitivity = None;
        if self.current.depends_on_pose() {
            // h depends on nu_c through nu_r = nu - nu_c only: dh/dnu_c = -(dC_A + dD)/dnu_r,
            // so d nu_dot / d nu_c = M^-1 (dC_A + dD)/dnu_r.
            let nu_r = nu - nu_c;
            let nu_dot_nu_c = mul(
                minv,
                &(self.vehicle.coriolis_added_jacobian(&nu_r)
                    + self.vehicle.damping_jacobian(&nu_r)),
            );
            let dc = self.current.body_velocity_jacobian_from(
                &dofs,
                &terms.kinematics_transpose_jacobian,
                || Ok(j),
            )?;
            dg += mul(&nu_dot_nu_c, &dc);
            sensitivity = Some(CurrentSensitivity {
                nu_dot_nu_c,
                kinematics: j,
            });
        }
        let dh = mul(&-minv, &forces_jacobian);
        let mut a = SMatrix::<f64, NX, NX>::zeros();
        let mut b = SMatrix::<f64, NX, N>::zeros();
        for r in 0..N {
            for c in 0..N {
                a[(r, c)] = dj[(r, c)];
                a[(r, N + c)] = j[(r, c)];
                a[(N + r, c)] = dg[(r, c)];
                a[(N + r, N + c)] = dh[(r, c)];
                b[(N + r, c)] = minv[(r, c)];
            }
        }
        // A Jacobian the model could not form (its defaults return NaN rather than a
        // stand-in) is an error here, not a silently wrong linearisation.
        control_core::check_finite("plant linearisation A", a.as_slice())?;
        control_core::check_finite("plant linearisation B", b.as_slice())?;
        Ok((Linearization { value, a, b }, sensitivity))
    }
}
