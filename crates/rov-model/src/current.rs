//! Ocean currents: body-frame velocities (the paper's eq. 42) and earth-fixed currents that
//! reach the body through the vehicle's attitude.

use crate::FossenModel;
use control_core::DofSet;
use control_core::Error as CoreError;
use nalgebra::{SMatrix, SVector, Vector3};

/// An earth-fixed (NED) current: the water's velocity over the ground at time t and depth
/// z (m, positive down, the pose's third component):
///
/// ```text
/// v_e(t, z) = velocity + shear * z + amplitude .* sin(omega t + phase)    (m/s, NED)
/// ```
///
/// It acts on the vehicle as the body-frame current nu_c = R(eta)^T v_e on the vehicle's
/// translations (no angular part), with R the block of the vehicle's J(eta) on its
/// translations ([`control_core::DofSet::linear`]): turning the vehicle turns the current
/// it feels, as in the sea. The depth z is the heave component of the pose; a vehicle
/// without heave (a surface vessel) feels the current at z = 0, and the components of
/// v_e along axes it has no DOF for (the vertical, for a surface vessel) do not act on it.
///
/// ```
/// use rov_model::EarthCurrent;
/// use nalgebra::Vector3;
/// // 0.2 m/s towards the east at the surface, 0.01 m/s weaker per metre of depth.
/// let c = EarthCurrent { shear: Vector3::new(0.0, -0.01, 0.0), ..EarthCurrent::uniform(Vector3::new(0.0, 0.2, 0.0)) };
/// assert!((c.at(0.0, 0.0)[1] - 0.2).abs() < 1e-12);
/// assert!((c.at(0.0, 10.0)[1] - 0.1).abs() < 1e-12);   // z = 10 m down
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EarthCurrent {
    /// Mean velocity at z = 0, m/s (NED).
    pub velocity: Vector3<f64>,
    /// Change of velocity per metre of depth, 1/s (a linear shear profile).
    pub shear: Vector3<f64>,
    /// Amplitudes of a sinusoidal (tidal, wave-induced) part, m/s.
    pub amplitude: Vector3<f64>,
    /// Its angular frequencies, rad/s.
    pub omega: Vector3<f64>,
    /// Its phases, rad.
    pub phase: Vector3<f64>,
}

impl EarthCurrent {
    /// A uniform, steady current of `velocity` m/s (NED).
    pub fn uniform(velocity: Vector3<f64>) -> Self {
        Self {
            velocity,
            ..Default::default()
        }
    }

    /// The current over the ground at time t and depth z, m/s (NED).
    ///
    /// ```
    /// use rov_model::EarthCurrent;
    /// use nalgebra::Vector3;
    /// // 0.1 m/s north at the surface, 1 cm/s less per metre of depth, plus a 2 cm/s
    /// // east oscillation of period 2 pi / 0.1 s.
    /// let c = EarthCurrent {
    ///     velocity: Vector3::new(0.1, 0.0, 0.0),
    ///     shear: Vector3::new(-0.01, 0.0, 0.0),
    ///     amplitude: Vector3::new(0.0, 0.02, 0.0),
    ///     omega: Vector3::new(0.0, 0.1, 0.0),
    ///     ..Default::default()
    /// };
    /// let v = c.at(5.0 * std::f64::consts::PI, 4.0); // a quarter period, 4 m deep
    /// assert!((v - Vector3::new(0.06, 0.02, 0.0)).amax() < 1e-15);
    /// assert_eq!(EarthCurrent::uniform(Vector3::new(0.1, 0.2, 0.0)).at(123.0, 50.0)[1], 0.2);
    /// ```
    // Called at every RK4 stage of an estimator; inlined into its AVX2 build.
    #[inline(always)]
    pub fn at(&self, t: f64, z: f64) -> Vector3<f64> {
        // A component without a swing costs no sine (a filter evaluates a uniform current
        // at every RK4 stage and finite-difference step).
        self.velocity
            + self.shear * z
            + Vector3::from_fn(|i, _| {
                if self.amplitude[i] == 0.0 {
                    0.0
                } else {
                    self.amplitude[i] * (self.omega[i] * t + self.phase[i]).sin()
                }
            })
    }
}

/// A current acting through the relative velocity nu_r = nu - nu_c (see
/// [`crate::FossenModel`]), given either in the body frame (the paper's eq. 42 reading) or
/// fixed in the earth frame.
///
/// ```
/// use rov_model::{EarthCurrent, OceanCurrent};
/// use nalgebra::{Vector3, Vector5};
/// let still: OceanCurrent<5> = OceanCurrent::default();
/// assert_eq!(still, OceanCurrent::None);
/// // The paper's eq. 42 reading: a body-frame current.
/// let body = OceanCurrent::Constant(Vector5::new(0.1, 0.05, 0.0, 0.0, 0.0));
/// // Fixed in the earth frame: what a real current is.
/// let earth: OceanCurrent<5> = OceanCurrent::EarthFixed(EarthCurrent::uniform(Vector3::new(0.1, 0.0, 0.0)));
/// # let _ = (body, earth);
/// ```
#[derive(Debug, Clone, PartialEq, Default)]
pub enum OceanCurrent<const N: usize> {
    /// Still water.
    #[default]
    None,
    /// A constant body-frame current nu_c (m/s, rad/s).
    Constant(SVector<f64, N>),
    /// Body frame: nu_c,i(t) = amplitude_i sin(omega_i t + phase_i) per degree of freedom.
    Sinusoidal {
        /// Amplitudes, m/s (rad/s for angular components).
        amplitude: SVector<f64, N>,
        /// Angular frequencies, rad/s.
        omega: SVector<f64, N>,
        /// Phases, rad.
        phase: SVector<f64, N>,
    },
    /// Earth-fixed (NED), possibly varying with depth and time; reaches the body through
    /// the attitude (see [`EarthCurrent`]). Needs a vehicle with at least one translation.
    EarthFixed(EarthCurrent),
}

impl<const N: usize> OceanCurrent<N> {
    /// Whether the body-frame current depends on the pose (earth-fixed currents do).
    pub fn depends_on_pose(&self) -> bool {
        matches!(self, Self::EarthFixed(_))
    }

    /// The body-frame current at time t of a body-frame current. An earth-fixed one acts
    /// through the vehicle's pose and DOFs, so it has no value here (zero is returned):
    /// use [`OceanCurrent::body_velocity`] for the value a vehicle feels.
    #[inline]
    pub fn velocity(&self, t: f64) -> SVector<f64, N> {
        match self {
            Self::None => SVector::zeros(),
            Self::Constant(v) => *v,
            Self::Sinusoidal {
                amplitude,
                omega,
                phase,
            } => SVector::from_fn(|i, _| {
                // A still degree of freedom costs no sine (0 * sin(..) is exactly 0).
                if amplitude[i] == 0.0 {
                    0.0
                } else {
                    amplitude[i] * (omega[i] * t + phase[i]).sin()
                }
            }),
            Self::EarthFixed(_) => SVector::zeros(),
        }
    }

    /// The body-frame current nu_c that `vehicle` feels at pose `eta` and time t: the
    /// body-frame variants as [`OceanCurrent::velocity`]; an earth-fixed one rotated into
    /// the body by the block R of J(eta) on the vehicle's translations: nu_c = R^T v_e(t,
    /// z) on the translations, 0 on the rotations (z: the heave component, 0 without
    /// one).
    ///
    /// # Errors
    /// The vehicle's kinematics errors (Euler-angle singularity) for earth-fixed currents.
    #[inline]
    pub fn body_velocity<V: FossenModel<N> + ?Sized>(
        &self,
        vehicle: &V,
        eta: &SVector<f64, N>,
        t: f64,
    ) -> Result<SVector<f64, N>, CoreError> {
        match self {
            Self::EarthFixed(_) => {
                let j = vehicle.kinematics(eta)?;
                Ok(self.body_velocity_at(&vehicle.dofs(), &j, eta, t))
            }
            _ => Ok(self.velocity(t)),
        }
    }

    /// [`OceanCurrent::body_velocity`] with the kinematics J(eta) already evaluated (a
    /// Jacobian that needs J anyway saves its sines and cosines): the same sums.
    #[inline(always)]
    pub(crate) fn body_velocity_at(
        &self,
        dofs: &DofSet<N>,
        j: &SMatrix<f64, N, N>,
        eta: &SVector<f64, N>,
        t: f64,
    ) -> SVector<f64, N> {
        match self {
            Self::EarthFixed(c) => {
                let z = dofs.depth().map_or(0.0, |i| eta[i]);
                rotate_into_body(dofs, j, &c.at(t, z))
            }
            _ => self.velocity(t),
        }
    }

    /// The derivative d nu_c / d eta of [`OceanCurrent::body_velocity`] (N x N; zero for
    /// the body-frame variants, which do not depend on the pose). For an earth-fixed current
    /// nu_c,i = sum over translations r of J_ri(eta) v_r(t, z), so
    /// d nu_c,i / d eta_k = sum_r (dJ_ri / d eta_k) v_r + [k = heave] sum_r J_ri shear_r:
    /// the first term from the vehicle's [`FossenModel::kinematics_transpose_jacobian`]
    /// (closed form for the 5-DOF ROV, the kinematics' Jacobian otherwise), the second from
    /// the current's linear shear. Exact where the kinematics' Jacobian is; it replaces
    /// central differences of `body_velocity` (2N evaluations of J(eta)) in the plant's
    /// Jacobian and the estimators' models.
    ///
    /// # Errors
    /// The vehicle's kinematics errors (Euler-angle singularity) for earth-fixed currents.
    ///
    /// ```
    /// use rov_model::{EarthCurrent, OceanCurrent, Rov5Dof};
    /// use nalgebra::{Vector3, Vector5};
    /// let vehicle = Rov5Dof::paper();
    /// let current = OceanCurrent::EarthFixed(EarthCurrent {
    ///     velocity: Vector3::new(0.2, -0.1, 0.05),
    ///     shear: Vector3::new(0.01, 0.0, 0.0),
    ///     ..Default::default()
    /// });
    /// let eta = Vector5::new(1.0, 2.0, 3.0, 0.2, 0.7);
    /// let d = current.body_velocity_jacobian(&vehicle, &eta, 0.0)?;
    /// // Against central differences of the body-frame current itself.
    /// for k in 0..5 {
    ///     let mut e = Vector5::zeros();
    ///     e[k] = 1e-6;
    ///     let fd = (current.body_velocity(&vehicle, &(eta + e), 0.0)?
    ///         - current.body_velocity(&vehicle, &(eta - e), 0.0)?) / 2e-6;
    ///     assert!((d.column(k) - fd).amax() < 1e-8);
    /// }
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    // Called at every RK4 stage of an estimator; inlined into its AVX2 build.
    #[inline(always)]
    pub fn body_velocity_jacobian<V: FossenModel<N> + ?Sized>(
        &self,
        vehicle: &V,
        eta: &SVector<f64, N>,
        t: f64,
    ) -> Result<SMatrix<f64, N, N>, CoreError> {
        let dofs = vehicle.dofs();
        let Some(v) = self.earth_velocity_rows(&dofs, eta, t) else {
            return Ok(SMatrix::zeros());
        };
        let djt = vehicle.kinematics_transpose_jacobian(eta, &v)?;
        self.body_velocity_jacobian_from(&dofs, &djt, || vehicle.kinematics(eta))
    }

    /// An earth-fixed current's velocity at depth and time on the translations' rows of
    /// an N-vector (0 on the rotations'): the v of d(J^T v)/d eta
    /// ([`FossenModel::kinematics_transpose_jacobian`]). None for the body-frame variants.
    #[inline(always)]
    pub(crate) fn earth_velocity_rows(
        &self,
        dofs: &DofSet<N>,
        eta: &SVector<f64, N>,
        t: f64,
    ) -> Option<SVector<f64, N>> {
        let Self::EarthFixed(c) = self else {
            return None;
        };
        let z = dofs.depth().map_or(0.0, |i| eta[i]);
        let v_e = c.at(t, z);
        let mut v = SVector::<f64, N>::zeros();
        for r in dofs.linear() {
            v[r] = v_e[dofs.get(r).index()];
        }
        Some(v)
    }

    /// [`OceanCurrent::body_velocity_jacobian`] from d(J^T v)/d eta at the current's
    /// `earth_velocity_rows` (`djt`) and, for a sheared current only, J(eta) (`kinematics`,
    /// called then): the same sums.
    #[inline(always)]
    pub(crate) fn body_velocity_jacobian_from(
        &self,
        dofs: &DofSet<N>,
        djt: &SMatrix<f64, N, N>,
        kinematics: impl FnOnce() -> Result<SMatrix<f64, N, N>, CoreError>,
    ) -> Result<SMatrix<f64, N, N>, CoreError> {
        let mut d = SMatrix::<f64, N, N>::zeros();
        let Self::EarthFixed(c) = self else {
            return Ok(d);
        };
        for i in dofs.linear() {
            for k in 0..N {
                d[(i, k)] = djt[(i, k)];
            }
        }
        if let Some(k) = dofs.depth()
            && c.shear != Vector3::zeros()
        {
            // The shear rotated into the body: R^T dv/dz.
            let shear = rotate_into_body(dofs, &kinematics()?, &c.shear);
            for i in dofs.linear() {
                d[(i, k)] += shear[i];
            }
        }
        Ok(d)
    }

    /// Checks that every number is finite and, for an earth-fixed current, that the
    /// vehicle of `dofs` has a translation for it to act on.
    ///
    /// # Errors
    /// [`control_core::Error::NonFinite`] naming the offending field;
    /// [`control_core::Error::DimensionMismatch`] for an earth-fixed current on a vehicle
    /// without translations.
    #[inline]
    pub fn validate_for(&self, dofs: &DofSet<N>) -> Result<(), control_core::Error> {
        if matches!(self, Self::EarthFixed(_)) && dofs.linear_count() == 0 {
            return Err(control_core::Error::DimensionMismatch {
                what: "earth-fixed current (needs a translation: surge, sway or heave)",
                expected: 1,
                got: 0,
            });
        }
        self.validate()
    }

    /// Checks that every number is finite (see [`OceanCurrent::validate_for`] for the
    /// check against a vehicle's DOFs).
    ///
    /// # Errors
    /// [`control_core::Error::NonFinite`] naming the offending field.
    pub fn validate(&self) -> Result<(), control_core::Error> {
        match self {
            Self::None => Ok(()),
            Self::Constant(v) => control_core::check_finite("constant current", v.as_slice()),
            Self::Sinusoidal {
                amplitude,
                omega,
                phase,
            } => {
                control_core::check_finite("current amplitude", amplitude.as_slice())?;
                control_core::check_finite("current omega", omega.as_slice())?;
                control_core::check_finite("current phase", phase.as_slice())
            }
            Self::EarthFixed(c) => {
                control_core::check_finite("earth current velocity", c.velocity.as_slice())?;
                control_core::check_finite("earth current shear", c.shear.as_slice())?;
                control_core::check_finite("earth current amplitude", c.amplitude.as_slice())?;
                control_core::check_finite("earth current omega", c.omega.as_slice())?;
                control_core::check_finite("earth current phase", c.phase.as_slice())
            }
        }
    }
}

impl OceanCurrent<5> {
    /// Eq. 42: nu_c = [0.1 sin 0.03t, 0.1 sin 0.04t, 0.05 sin 0.02t, 0, 0] (body frame, as
    /// docs/reproduction.md reads it).
    ///
    /// ```
    /// use rov_model::OceanCurrent;
    /// let c = OceanCurrent::paper_eq42();
    /// let t = 25.0;
    /// let v = c.velocity(t);
    /// assert!((v[0] - 0.1 * (0.03f64 * t).sin()).abs() < 1e-15);
    /// assert!((v[2] - 0.05 * (0.02f64 * t).sin()).abs() < 1e-15);
    /// assert_eq!((v[3], v[4]), (0.0, 0.0));
    /// assert!(!c.depends_on_pose()); // body-fixed: no pose enters
    /// ```
    pub fn paper_eq42() -> Self {
        Self::Sinusoidal {
            amplitude: SVector::<f64, 5>::new(0.1, 0.1, 0.05, 0.0, 0.0),
            omega: SVector::<f64, 5>::new(0.03, 0.04, 0.02, 0.0, 0.0),
            phase: SVector::zeros(),
        }
    }
}

/// nu_c = R^T v on the translations of `dofs` (R: the block of J on them), 0 on the
/// rotations: nu_c,i = sum over translations r of J_ri v(axis of r).
#[inline(always)]
pub(crate) fn rotate_into_body<const N: usize>(
    dofs: &DofSet<N>,
    j: &SMatrix<f64, N, N>,
    v: &Vector3<f64>,
) -> SVector<f64, N> {
    let mut nu_c = SVector::zeros();
    for i in dofs.linear() {
        nu_c[i] = dofs
            .linear()
            .map(|r| j[(r, i)] * v[dofs.get(r).index()])
            .sum();
    }
    nu_c
}
