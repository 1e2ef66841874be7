//! The Fossen-form vehicle trait: M nu_dot + C(nu) nu + D(nu) nu + g(eta) = tau (eq. 5).

use control_core::{DofSet, Error as CoreError, finite_difference};
use nalgebra::{SMatrix, SVector};

/// Jacobian of a one-argument vector function by central differences (no input part).
fn fd_jacobian<const N: usize, const M: usize>(
    f: impl Fn(&SVector<f64, N>) -> Result<SVector<f64, M>, CoreError>,
    x: &SVector<f64, N>,
) -> Result<SMatrix<f64, M, N>, CoreError> {
    let (_, a, _) = finite_difference(|x, _u: &SVector<f64, 0>| f(x), x, &SVector::zeros())?;
    Ok(a)
}

/// The pose-dependent terms of the plant's linearisation at one pose, from one set-up
/// ([`FossenModel::pose_terms`]): J(eta), g(eta) and their derivatives share the attitude's
/// sines and cosines, which a closed form takes once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseTerms<const N: usize> {
    /// J(eta), as [`FossenModel::kinematics`].
    pub kinematics: SMatrix<f64, N, N>,
    /// d(J(eta) nu)/d eta at the given nu, as [`FossenModel::kinematics_jacobian`].
    pub kinematics_jacobian: SMatrix<f64, N, N>,
    /// g(eta), as [`FossenModel::restoring`].
    pub restoring: SVector<f64, N>,
    /// dg/d eta, as [`FossenModel::restoring_jacobian`].
    pub restoring_jacobian: SMatrix<f64, N, N>,
    /// d(J(eta)^T v)/d eta at the given v, as [`FossenModel::kinematics_transpose_jacobian`]
    /// (zero when no v was given).
    pub kinematics_transpose_jacobian: SMatrix<f64, N, N>,
}

/// A marine vehicle in Fossen's matrix-vector form with `N` degrees of freedom (eq. 1 and
/// eq. 5 with a current; rendered with KaTeX on docs.rs):
///
/// ```math
/// \dot\eta = J(\eta)\, \nu
/// ```
/// ```math
/// M \dot\nu + C_{RB}(\nu)\, \nu + C_A(\nu_r)\, \nu_r + D(\nu_r)\, \nu_r + g(\eta) = \tau, \qquad \nu_r = \nu - \nu_c
/// ```
///
/// where nu_c is the velocity of a (slowly varying) current in the body frame: the
/// hydrodynamic terms (added-mass Coriolis, damping) act on nu_r and the rigid-body terms
/// and kinematics on nu (Fossen 2011, Sec. 10.3). With nu_c = 0 this is exactly eq. 5 with
/// C = C_RB + C_A.
///
/// Units and frames: eta = [x, y, z (m, earth-fixed NED); Euler angles (rad)], nu = [u, v,
/// w (m/s, body); angular rates (rad/s, body)], tau in N and N m in the body frame; J's
/// top-left 3x3 block is the body-to-NED rotation, and yaw is the last component.
///
/// Implementors provide the matrices; the trait provides the accelerations, the
/// feed-forward force and Jacobians. The Coriolis Jacobians use the fact that Fossen's
/// C_RB(nu) and C_A(nu) are linear in nu, which makes them exact; damping, restoring and
/// kinematic Jacobians default to central finite differences and should be overridden
/// with closed forms where available (the paper's ROV does).
///
/// Which DOFs the vehicle has is declared by [`FossenModel::dofs`], in Fossen's order
/// (positions first, then Euler angles): a 3-DOF surface vessel is (surge, sway, yaw) with
/// eta = [x, y, psi], the paper's ROV drops roll, a 6-DOF one has all. Code over any
/// vehicle (currents, errors, controllers, metrics) asks the set what a component means.
/// J's block on the translations (rows and columns of [`control_core::DofSet::linear`]) is
/// the body-to-NED rotation restricted to them.
///
/// # Example: your own vehicle
/// A 4-DOF vehicle (surge, sway, heave, yaw), neutrally buoyant, with diagonal mass and
/// linear damping; the plant, the error dynamics and every controller of the workspace
/// follow from these seven methods.
/// ```
/// use control_core::{DofSet, Error};
/// use nalgebra::{Matrix4, Vector4};
/// use rov_model::FossenModel;
/// struct Skid { m: Matrix4<f64>, m_inv: Matrix4<f64> }
/// impl FossenModel<4> for Skid {
///     fn dofs(&self) -> DofSet<4> { DofSet::XYZ_YAW }
///     fn mass(&self) -> &Matrix4<f64> { &self.m }
///     fn mass_inverse(&self) -> &Matrix4<f64> { &self.m_inv }
///     fn coriolis_rigid(&self, nu: &Vector4<f64>) -> Matrix4<f64> {
///         let (mu, mv) = (self.m[(0, 0)], self.m[(1, 1)]);
///         let mut c = Matrix4::zeros();
///         (c[(0, 3)], c[(1, 3)], c[(3, 0)], c[(3, 1)]) = (-mv * nu[1], mu * nu[0], mv * nu[1], -mu * nu[0]);
///         c
///     }
///     fn coriolis_added(&self, _nu_r: &Vector4<f64>) -> Matrix4<f64> { Matrix4::zeros() }
///     fn damping(&self, _nu_r: &Vector4<f64>) -> Matrix4<f64> { Matrix4::from_diagonal(&Vector4::new(60.0, 90.0, 120.0, 25.0)) }
///     fn restoring(&self, _eta: &Vector4<f64>) -> Vector4<f64> { Vector4::zeros() }
///     fn kinematics(&self, eta: &Vector4<f64>) -> Result<Matrix4<f64>, Error> {
///         let (s, c) = eta[3].sin_cos();
///         Ok(Matrix4::new(c, -s, 0.0, 0.0, s, c, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0))
///     }
/// }
/// let m = Matrix4::from_diagonal(&Vector4::new(160.0, 200.0, 210.0, 23.0));
/// let skid = Skid { m, m_inv: m.try_inverse().unwrap() };
/// // Feed-forward that holds 0.2 m/s of surge: the damping force 60 * 0.2 = 12 N.
/// let tau = skid.feed_forward(&Vector4::zeros(), &Vector4::new(0.2, 0.0, 0.0, 0.0), &Vector4::zeros());
/// assert!((tau[0] - 12.0).abs() < 1e-12);
/// // Coriolis does no work (C_RB skew-symmetric).
/// let nu = Vector4::new(0.2, 0.1, 0.0, 0.3);
/// assert!((nu.transpose() * skid.coriolis(&nu) * nu)[0].abs() < 1e-12);
/// ```
pub trait FossenModel<const N: usize> {
    /// What each component of eta and nu is (surge ... yaw), in Fossen's order.
    fn dofs(&self) -> DofSet<N>;
    /// M = M_RB + M_A, symmetric positive definite.
    fn mass(&self) -> &SMatrix<f64, N, N>;
    /// M^-1, cached by the implementation.
    fn mass_inverse(&self) -> &SMatrix<f64, N, N>;
    /// Rigid-body Coriolis and centripetal matrix C_RB(nu), skew-symmetric.
    fn coriolis_rigid(&self, nu: &SVector<f64, N>) -> SMatrix<f64, N, N>;
    /// Added-mass Coriolis matrix C_A(nu_r), skew-symmetric.
    fn coriolis_added(&self, nu_r: &SVector<f64, N>) -> SMatrix<f64, N, N>;
    /// Damping matrix D(nu_r), positive (semi)definite.
    fn damping(&self, nu_r: &SVector<f64, N>) -> SMatrix<f64, N, N>;
    /// Restoring forces and moments g(eta) (left-hand side of eq. 5).
    fn restoring(&self, eta: &SVector<f64, N>) -> SVector<f64, N>;
    /// Kinematic transformation J(eta) (body velocity -> pose rate).
    ///
    /// # Errors
    /// [`CoreError::OutOfDomain`] at the Euler-angle singularity.
    fn kinematics(&self, eta: &SVector<f64, N>) -> Result<SMatrix<f64, N, N>, CoreError>;

    /// C(nu) = C_RB(nu) + C_A(nu) (eq. 6 + eq. 7 for the paper's ROV).
    fn coriolis(&self, nu: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        self.coriolis_rigid(nu) + self.coriolis_added(nu)
    }

    /// The velocity-dependent hydrodynamic and rigid-body forces
    /// h = C_RB(nu) nu + C_A(nu_r) nu_r + D(nu_r) nu_r, nu_r = nu - nu_c.
    #[inline]
    fn velocity_forces(&self, nu: &SVector<f64, N>, nu_c: &SVector<f64, N>) -> SVector<f64, N> {
        let nu_r = nu - nu_c;
        self.coriolis_rigid(nu) * nu + (self.coriolis_added(&nu_r) + self.damping(&nu_r)) * nu_r
    }

    /// Body acceleration nu_dot = M^-1 (tau - h(nu, nu_c) - g(eta)).
    ///
    /// # Errors
    /// [`CoreError::NonFinite`] when an input or the result is not finite.
    #[inline(always)]
    fn acceleration(
        &self,
        eta: &SVector<f64, N>,
        nu: &SVector<f64, N>,
        nu_c: &SVector<f64, N>,
        tau: &SVector<f64, N>,
    ) -> Result<SVector<f64, N>, CoreError> {
        control_core::check_finite("pose eta", eta.as_slice())?;
        control_core::check_finite("velocity nu", nu.as_slice())?;
        control_core::check_finite("current nu_c", nu_c.as_slice())?;
        control_core::check_finite("force tau", tau.as_slice())?;
        let rhs = tau - self.velocity_forces(nu, nu_c) - self.restoring(eta);
        let nu_dot = self.mass_inverse() * rhs;
        control_core::check_finite("acceleration nu_dot", nu_dot.as_slice())?;
        Ok(nu_dot)
    }

    /// Pose rate eta_dot = J(eta) nu (eq. 1).
    ///
    /// # Errors
    /// As [`FossenModel::kinematics`].
    #[inline(always)]
    fn pose_rate(
        &self,
        eta: &SVector<f64, N>,
        nu: &SVector<f64, N>,
    ) -> Result<SVector<f64, N>, CoreError> {
        Ok(self.kinematics(eta)? * nu)
    }

    /// Both halves of the state derivative at once, (eta_dot, nu_dot) =
    /// ([`FossenModel::pose_rate`], [`FossenModel::acceleration`]): the simulator's hot
    /// path ([`crate::VehiclePlant`] calls it at every RK4 stage). The default calls the
    /// two; a vehicle whose J(eta) and g(eta) share terms (the attitude's sines and
    /// cosines) overrides it to compute them once, with the same values and errors.
    ///
    /// # Errors
    /// As [`FossenModel::acceleration`] (checked first), then as
    /// [`FossenModel::kinematics`].
    #[inline(always)]
    fn state_rates(
        &self,
        eta: &SVector<f64, N>,
        nu: &SVector<f64, N>,
        nu_c: &SVector<f64, N>,
        tau: &SVector<f64, N>,
    ) -> Result<(SVector<f64, N>, SVector<f64, N>), CoreError> {
        let nu_dot = self.acceleration(eta, nu, nu_c, tau)?;
        Ok((self.pose_rate(eta, nu)?, nu_dot))
    }

    /// The body velocity that gives the pose rate eta_dot at pose eta,
    /// nu = J(eta)^-1 eta_dot (the inverse of [`FossenModel::pose_rate`]; a mission's
    /// desired body velocity from its path). The default solves J(eta) nu = eta_dot by LU
    /// with partial pivoting; a vehicle whose J has a closed-form inverse (a rotation
    /// block, whose inverse is its transpose) overrides it.
    ///
    /// ```
    /// use rov_model::{FossenModel, Rov5Dof};
    /// use nalgebra::Vector5;
    /// let rov = Rov5Dof::paper();
    /// let eta = Vector5::new(1.0, 2.0, 3.0, 0.2, 0.7);
    /// let eta_dot = Vector5::new(0.3, -0.1, 0.05, 0.01, 0.02);
    /// let nu = rov.body_velocity(&eta, &eta_dot)?;
    /// let back = rov.pose_rate(&eta, &nu)?;
    /// assert!((back - eta_dot).amax() < 1e-15);
    /// # Ok::<(), control_core::Error>(())
    /// ```
    ///
    /// # Errors
    /// [`CoreError::NonFinite`] for a non-finite eta_dot (or result); as
    /// [`FossenModel::kinematics`]; [`CoreError::Singular`] when J(eta) cannot be inverted.
    fn body_velocity(
        &self,
        eta: &SVector<f64, N>,
        eta_dot: &SVector<f64, N>,
    ) -> Result<SVector<f64, N>, CoreError> {
        control_core::check_finite("pose rate eta_dot", eta_dot.as_slice())?;
        let j = self.kinematics(eta)?;
        // nalgebra's LU solve needs type-level dimension bounds a generic N does not carry;
        // its inverse (LU with partial pivoting too) does not.
        let nu = j.try_inverse().ok_or(CoreError::Singular {
            what: "kinematics J(eta)",
        })? * eta_dot;
        // LU reports only exact zero pivots: a nearly singular J shows as a non-finite nu.
        control_core::check_finite("body velocity J(eta)^-1 eta_dot", nu.as_slice())?;
        Ok(nu)
    }

    /// Feed-forward force that holds nu = nu_d at pose eta in a current nu_c:
    /// tau_ff = C_RB(nu_d) nu_d + (C_A(nu_dr) + D(nu_dr)) nu_dr + g(eta), nu_dr = nu_d - nu_c.
    /// With nu_c = 0 this is docs/reproduction.md's tau_ff = (C(nu_d) + D(nu_d)) nu_d + g(eta).
    #[inline]
    fn feed_forward(
        &self,
        eta: &SVector<f64, N>,
        nu_d: &SVector<f64, N>,
        nu_c: &SVector<f64, N>,
    ) -> SVector<f64, N> {
        self.velocity_forces(nu_d, nu_c) + self.restoring(eta)
    }

    /// d(C_RB(nu) nu)/dnu. Exact for any C_RB linear in nu (Fossen's is):
    /// column j = C_RB(nu) e_j + C_RB(e_j) nu.
    fn coriolis_rigid_jacobian(&self, nu: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        linear_coriolis_jacobian(|v| self.coriolis_rigid(v), nu)
    }

    /// d(C_A(nu_r) nu_r)/dnu_r, exact for C_A linear in nu_r.
    fn coriolis_added_jacobian(&self, nu_r: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        linear_coriolis_jacobian(|v| self.coriolis_added(v), nu_r)
    }

    /// d(D(nu_r) nu_r)/dnu_r. Default: central finite differences; where the damping is not
    /// finite around nu_r the result is all NaN (never a stand-in matrix), which the
    /// plant's linearisation refuses with [`CoreError::NonFinite`].
    fn damping_jacobian(&self, nu_r: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        fd_jacobian(|v| Ok(self.damping(v) * v), nu_r).unwrap_or_else(|_| SMatrix::repeat(f64::NAN))
    }

    /// dg/deta. Default: central finite differences; all NaN where g is not finite around
    /// eta (see [`FossenModel::damping_jacobian`]).
    fn restoring_jacobian(&self, eta: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        fd_jacobian(|e| Ok(self.restoring(e)), eta).unwrap_or_else(|_| SMatrix::repeat(f64::NAN))
    }

    /// d(J(eta) nu)/deta at fixed nu. Default: central finite differences.
    ///
    /// # Errors
    /// As [`FossenModel::kinematics`] (at the point or a perturbed point).
    fn kinematics_jacobian(
        &self,
        eta: &SVector<f64, N>,
        nu: &SVector<f64, N>,
    ) -> Result<SMatrix<f64, N, N>, CoreError> {
        fd_jacobian(|e| Ok(self.kinematics(e)? * nu), eta)
    }

    /// d(J(eta)^T v)/deta at fixed v: how a velocity fixed in the earth frame (a current)
    /// looks in the body frame as the pose changes. Default: column i of the result's
    /// rows from [`FossenModel::kinematics_jacobian`] at the unit velocity e_i (N calls);
    /// the 5-DOF ROV has a closed form.
    ///
    /// # Errors
    /// As [`FossenModel::kinematics`].
    ///
    /// ```
    /// use rov_model::{FossenModel, Rov6Dof};
    /// use nalgebra::Vector6;
    /// let rov = Rov6Dof::bluerov2_heavy();
    /// let (eta, v) = (Vector6::new(0.0, 0.0, 2.0, 0.1, -0.2, 0.9), Vector6::new(0.3, -0.1, 0.0, 0.0, 0.0, 0.0));
    /// let d = rov.kinematics_transpose_jacobian(&eta, &v)?;
    /// let mut e = Vector6::zeros();
    /// e[5] = 1e-6; // against central differences in yaw
    /// let fd = (rov.kinematics(&(eta + e))?.transpose() * v - rov.kinematics(&(eta - e))?.transpose() * v) / 2e-6;
    /// assert!((d.column(5) - fd).amax() < 1e-8);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    fn kinematics_transpose_jacobian(
        &self,
        eta: &SVector<f64, N>,
        v: &SVector<f64, N>,
    ) -> Result<SMatrix<f64, N, N>, CoreError> {
        let mut d = SMatrix::<f64, N, N>::zeros();
        for i in 0..N {
            // dJ_ri / d eta_k for every r, k: the kinematics' Jacobian at nu = e_i.
            let mut unit = SVector::<f64, N>::zeros();
            unit[i] = 1.0;
            let dj = self.kinematics_jacobian(eta, &unit)?;
            for k in 0..N {
                d[(i, k)] = (0..N).map(|r| dj[(r, k)] * v[r]).sum();
            }
        }
        Ok(d)
    }

    /// The pose-dependent terms of a linearisation at (eta, nu), and d(J^T v)/d eta when
    /// a `v` is given (an earth-fixed current's velocity on the translations' rows), in one
    /// call: the plant's Jacobian ([`crate::VehiclePlant`], every RK4 stage of an NMPC or
    /// a filter) needs them all at the same pose. Provided: the five methods, in the order
    /// kinematics, kinematics' Jacobian, restoring, its Jacobian, transposed kinematics'
    /// Jacobian. A vehicle overrides it to take the attitude's sines and cosines once (the
    /// 5- and 6-DOF ROVs do); an override must return the same values and errors as the
    /// methods.
    ///
    /// # Errors
    /// As [`FossenModel::kinematics`], [`FossenModel::kinematics_jacobian`] and
    /// [`FossenModel::kinematics_transpose_jacobian`].
    ///
    /// ```
    /// use rov_model::{FossenModel, Rov5Dof, Rov6Dof};
    /// use nalgebra::{Vector5, Vector6};
    /// let rov = Rov5Dof::paper();
    /// let (eta, nu, v) = (
    ///     Vector5::new(1.0, 2.0, 3.0, 0.2, 0.7),
    ///     Vector5::new(0.3, -0.1, 0.05, 0.01, 0.02),
    ///     Vector5::new(0.2, 0.1, 0.0, 0.0, 0.0),
    /// );
    /// let terms = rov.pose_terms(&eta, &nu, Some(&v))?;
    /// assert_eq!(terms.kinematics, rov.kinematics(&eta)?);
    /// assert_eq!(terms.restoring_jacobian, rov.restoring_jacobian(&eta));
    /// assert_eq!(terms.kinematics_transpose_jacobian, rov.kinematics_transpose_jacobian(&eta, &v)?);
    /// // The 6-DOF ROV's override agrees with its methods too.
    /// let big = Rov6Dof::bluerov2_heavy();
    /// let eta6 = Vector6::new(0.0, 0.0, 2.0, 0.1, -0.2, 0.9);
    /// let nu6 = Vector6::new(0.3, -0.1, 0.0, 0.02, 0.0, 0.1);
    /// assert_eq!(big.pose_terms(&eta6, &nu6, None)?.kinematics_jacobian, big.kinematics_jacobian(&eta6, &nu6)?);
    /// # Ok::<(), control_core::Error>(())
    /// ```
    #[inline(always)]
    fn pose_terms(
        &self,
        eta: &SVector<f64, N>,
        nu: &SVector<f64, N>,
        v: Option<&SVector<f64, N>>,
    ) -> Result<PoseTerms<N>, CoreError> {
        Ok(PoseTerms {
            kinematics: self.kinematics(eta)?,
            kinematics_jacobian: self.kinematics_jacobian(eta, nu)?,
            restoring: self.restoring(eta),
            restoring_jacobian: self.restoring_jacobian(eta),
            kinematics_transpose_jacobian: match v {
                Some(v) => self.kinematics_transpose_jacobian(eta, v)?,
                None => SMatrix::zeros(),
            },
        })
    }

    /// d(h)/dnu for h = [`FossenModel::velocity_forces`] at fixed nu_c.
    fn velocity_forces_jacobian(
        &self,
        nu: &SVector<f64, N>,
        nu_c: &SVector<f64, N>,
    ) -> SMatrix<f64, N, N> {
        let nu_r = nu - nu_c;
        self.coriolis_rigid_jacobian(nu)
            + self.coriolis_added_jacobian(&nu_r)
            + self.damping_jacobian(&nu_r)
    }

    /// [`FossenModel::velocity_forces`] and [`FossenModel::velocity_forces_jacobian`] at
    /// the same point, in one call: the linearisation of every NMPC stage needs both, and a
    /// closed form shares their set-up. Provided: the two methods.
    fn velocity_forces_with_jacobian(
        &self,
        nu: &SVector<f64, N>,
        nu_c: &SVector<f64, N>,
    ) -> (SVector<f64, N>, SMatrix<f64, N, N>) {
        (
            self.velocity_forces(nu, nu_c),
            self.velocity_forces_jacobian(nu, nu_c),
        )
    }
}

/// d(C(v) v)/dv for a matrix function C linear in v: column j is C(v) e_j + C(e_j) v.
fn linear_coriolis_jacobian<const N: usize>(
    c: impl Fn(&SVector<f64, N>) -> SMatrix<f64, N, N>,
    v: &SVector<f64, N>,
) -> SMatrix<f64, N, N> {
    let cv = c(v);
    let mut jac = cv;
    for j in 0..N {
        let mut e = SVector::<f64, N>::zeros();
        e[j] = 1.0;
        let col = c(&e) * v;
        let mut cj = jac.column_mut(j);
        cj += col;
    }
    jac
}

impl<V: FossenModel<N> + ?Sized, const N: usize> FossenModel<N> for &V {
    #[inline]
    fn dofs(&self) -> DofSet<N> {
        (**self).dofs()
    }
    #[inline]
    fn mass(&self) -> &SMatrix<f64, N, N> {
        (**self).mass()
    }
    #[inline]
    fn mass_inverse(&self) -> &SMatrix<f64, N, N> {
        (**self).mass_inverse()
    }
    #[inline]
    fn coriolis_rigid(&self, nu: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        (**self).coriolis_rigid(nu)
    }
    #[inline]
    fn coriolis_added(&self, nu_r: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        (**self).coriolis_added(nu_r)
    }
    #[inline]
    fn damping(&self, nu_r: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        (**self).damping(nu_r)
    }
    #[inline]
    fn restoring(&self, eta: &SVector<f64, N>) -> SVector<f64, N> {
        (**self).restoring(eta)
    }
    #[inline]
    fn kinematics(&self, eta: &SVector<f64, N>) -> Result<SMatrix<f64, N, N>, CoreError> {
        (**self).kinematics(eta)
    }
    #[inline]
    fn coriolis_rigid_jacobian(&self, nu: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        (**self).coriolis_rigid_jacobian(nu)
    }
    #[inline]
    fn coriolis_added_jacobian(&self, nu_r: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        (**self).coriolis_added_jacobian(nu_r)
    }
    #[inline]
    fn damping_jacobian(&self, nu_r: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        (**self).damping_jacobian(nu_r)
    }
    #[inline]
    fn restoring_jacobian(&self, eta: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        (**self).restoring_jacobian(eta)
    }
    #[inline]
    fn kinematics_jacobian(
        &self,
        eta: &SVector<f64, N>,
        nu: &SVector<f64, N>,
    ) -> Result<SMatrix<f64, N, N>, CoreError> {
        (**self).kinematics_jacobian(eta, nu)
    }
    #[inline(always)]
    fn kinematics_transpose_jacobian(
        &self,
        eta: &SVector<f64, N>,
        v: &SVector<f64, N>,
    ) -> Result<SMatrix<f64, N, N>, CoreError> {
        (**self).kinematics_transpose_jacobian(eta, v)
    }
    // The provided methods are forwarded too, so that a model's closed forms (Rov5Dof's
    // velocity forces and their Jacobian) are used through a reference as well.
    #[inline]
    fn coriolis(&self, nu: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        (**self).coriolis(nu)
    }
    #[inline]
    fn velocity_forces(&self, nu: &SVector<f64, N>, nu_c: &SVector<f64, N>) -> SVector<f64, N> {
        (**self).velocity_forces(nu, nu_c)
    }
    #[inline]
    fn acceleration(
        &self,
        eta: &SVector<f64, N>,
        nu: &SVector<f64, N>,
        nu_c: &SVector<f64, N>,
        tau: &SVector<f64, N>,
    ) -> Result<SVector<f64, N>, CoreError> {
        (**self).acceleration(eta, nu, nu_c, tau)
    }
    #[inline]
    fn pose_rate(
        &self,
        eta: &SVector<f64, N>,
        nu: &SVector<f64, N>,
    ) -> Result<SVector<f64, N>, CoreError> {
        (**self).pose_rate(eta, nu)
    }
    #[inline(always)]
    fn state_rates(
        &self,
        eta: &SVector<f64, N>,
        nu: &SVector<f64, N>,
        nu_c: &SVector<f64, N>,
        tau: &SVector<f64, N>,
    ) -> Result<(SVector<f64, N>, SVector<f64, N>), CoreError> {
        (**self).state_rates(eta, nu, nu_c, tau)
    }
    #[inline]
    fn body_velocity(
        &self,
        eta: &SVector<f64, N>,
        eta_dot: &SVector<f64, N>,
    ) -> Result<SVector<f64, N>, CoreError> {
        (**self).body_velocity(eta, eta_dot)
    }
    #[inline]
    fn feed_forward(
        &self,
        eta: &SVector<f64, N>,
        nu: &SVector<f64, N>,
        nu_c: &SVector<f64, N>,
    ) -> SVector<f64, N> {
        (**self).feed_forward(eta, nu, nu_c)
    }
    #[inline(always)]
    fn pose_terms(
        &self,
        eta: &SVector<f64, N>,
        nu: &SVector<f64, N>,
        v: Option<&SVector<f64, N>>,
    ) -> Result<PoseTerms<N>, CoreError> {
        (**self).pose_terms(eta, nu, v)
    }
    #[inline]
    fn velocity_forces_jacobian(
        &self,
        nu: &SVector<f64, N>,
        nu_c: &SVector<f64, N>,
    ) -> SMatrix<f64, N, N> {
        (**self).velocity_forces_jacobian(nu, nu_c)
    }
    #[inline]
    fn velocity_forces_with_jacobian(
        &self,
        nu: &SVector<f64, N>,
        nu_c: &SVector<f64, N>,
    ) -> (SVector<f64, N>, SMatrix<f64, N, N>) {
        (**self).velocity_forces_with_jacobian(nu, nu_c)
    }
}
