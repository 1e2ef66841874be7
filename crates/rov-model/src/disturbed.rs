//! A vehicle with disturbance states, for estimators: x = [eta; nu] augmented with an
//! earth-fixed current and/or an unmodelled body-frame force, both constant in the model
//! (random walks once the estimator adds its process noise).

use crate::{EarthCurrent, Error, FossenModel, OceanCurrent, VehiclePlant};
use control_core::{ContinuousDynamics, ContinuousJacobian, Error as CoreError, Linearization};
use nalgebra::{SMatrix, SVector, Vector3};

/// Which components of an earth-fixed current an estimator carries as states.
///
/// ```
/// use rov_model::CurrentStates;
/// assert_eq!(CurrentStates::None.len(), 0);
/// assert_eq!(CurrentStates::Horizontal.len(), 2);          // north, east
/// assert_eq!(CurrentStates::Full.len(), 3);                // and down
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum CurrentStates {
    /// No current state.
    #[default]
    None,
    /// North and east (2 states): a current in the horizontal plane, the usual case.
    Horizontal,
    /// North, east and down (3 states).
    Full,
}

impl CurrentStates {
    /// The number of states.
    pub fn len(self) -> usize {
        match self {
            Self::None => 0,
            Self::Horizontal => 2,
            Self::Full => 3,
        }
    }

    /// Whether there is none.
    pub fn is_empty(self) -> bool {
        self.len() == 0
    }
}

/// The disturbance states an estimator appends to x = [eta; nu]: z = [eta; nu; c; d] with
/// c the earth-fixed current ([`CurrentStates`]: 0, 2 or 3 components, m/s NED) and d an
/// unmodelled generalised force in the body frame (N components when `force`, N and N m).
///
/// ```
/// use rov_model::{CurrentStates, DisturbanceStates};
/// let both = DisturbanceStates::current_and_force();
/// assert_eq!(both.len(5), 2 + 5);                           // a horizontal current and a 5-DOF force
/// let force_only = DisturbanceStates { current: CurrentStates::None, force: true };
/// assert_eq!(force_only.len(3), 3);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct DisturbanceStates {
    /// The current's components.
    pub current: CurrentStates,
    /// Whether a body-frame force is estimated.
    pub force: bool,
}

impl DisturbanceStates {
    /// An earth-fixed current in the horizontal plane and a body force: what holds a
    /// vehicle on its path both in a current and with a model that is off.
    pub fn current_and_force() -> Self {
        Self {
            current: CurrentStates::Horizontal,
            force: true,
        }
    }

    /// The number of disturbance states for a vehicle with N degrees of freedom.
    pub fn len(&self, n: usize) -> usize {
        self.current.len() + if self.force { n } else { 0 }
    }

    /// Whether there is none.
    pub fn is_empty(&self) -> bool {
        self.current.is_empty() && !self.force
    }
}

/// A vehicle with disturbance states z = [eta; nu; c; d] (NZ = 2N + [`DisturbanceStates::len`]):
/// ```math
/// \dot\eta = J(\eta)\nu, \quad M\dot\nu = \tau + d - C_{RB}(\nu)\nu - (C_A(\nu_r) + D(\nu_r))\nu_r - g(\eta),
/// \quad \nu_r = \nu - R(\eta)^\top c, \quad \dot c = 0, \quad \dot d = 0
/// ```
/// A Kalman filter over this model ([`control_core::Rk4`] of it) with process noise on c
/// and d estimates the current and the model's gaps; a controller that predicts with them
/// holds its path with no steady offset (the offset-free dual loop of `dual-loop`).
/// The Jacobians are analytic in c and d and the vehicle plant's in (eta, nu).
///
/// ```
/// use control_core::ContinuousDynamics;
/// use rov_model::{CurrentStates, DisturbanceStates, DisturbedVehicle, EarthCurrent, OceanCurrent, Rov5Dof, VehiclePlant};
/// use nalgebra::{SVector, Vector3, Vector5};
/// let states = DisturbanceStates { current: CurrentStates::Horizontal, force: true };
/// let model = DisturbedVehicle::<_, 5, 10, 17>::new(Rov5Dof::paper(), states)?;
/// // With c = (0.2, 0.1) and d = 0 it is the plant in that earth-fixed current.
/// let plant = VehiclePlant::<_, 5, 10>::new(
///     Rov5Dof::paper(),
///     OceanCurrent::EarthFixed(EarthCurrent::uniform(Vector3::new(0.2, 0.1, 0.0))),
/// )?;
/// let x = SVector::<f64, 10>::from_fn(|i, _| 0.05 * i as f64);
/// let z = model.join(&x, &Vector3::new(0.2, 0.1, 0.0), &Vector5::zeros());
/// let tau = Vector5::new(100.0, 0.0, 50.0, 0.0, 0.0);
/// let dz = model.derivative(&z, &tau, 0.0)?;
/// let dx = plant.derivative(&x, &tau, 0.0)?;
/// assert!((dz.fixed_rows::<10>(0) - dx).amax() < 1e-12);
/// assert_eq!(dz.fixed_rows::<7>(10).amax(), 0.0); // the disturbances are constant
/// # Ok::<(), rov_model::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct DisturbedVehicle<V, const N: usize, const NX: usize, const NZ: usize> {
    vehicle: V,
    states: DisturbanceStates,
}

impl<V: FossenModel<N>, const N: usize, const NX: usize, const NZ: usize>
    DisturbedVehicle<V, N, NX, NZ>
{
    /// Wraps a vehicle.
    ///
    /// # Errors
    /// [`Error::StateDimension`] unless NX = 2N; [`Error::AugmentedDimension`] unless
    /// NZ = NX + the disturbance states' count; [`Error::Core`] (a dimension mismatch) for
    /// current states on a vehicle without translations.
    pub fn new(vehicle: V, states: DisturbanceStates) -> Result<Self, Error> {
        if NX != 2 * N {
            return Err(Error::StateDimension { ndof: N, nx: NX });
        }
        let expected = NX + states.len(N);
        if NZ != expected {
            return Err(Error::AugmentedDimension {
                nz: NZ,
                expected,
                current: states.current.len(),
                force: if states.force { N } else { 0 },
            });
        }
        if !states.current.is_empty() && vehicle.dofs().linear_count() == 0 {
            return Err(CoreError::DimensionMismatch {
                what: "current states (need a translation: surge, sway or heave)",
                expected: 1,
                got: 0,
            }
            .into());
        }
        Ok(Self { vehicle, states })
    }

    /// The vehicle.
    pub fn vehicle(&self) -> &V {
        &self.vehicle
    }

    /// The disturbance states.
    pub fn states(&self) -> DisturbanceStates {
        self.states
    }

    /// The vehicle's state x = [eta; nu] of z.
    pub fn vehicle_state(&self, z: &SVector<f64, NZ>) -> SVector<f64, NX> {
        SVector::from_fn(|i, _| z[i])
    }

    /// The earth-fixed current of z (m/s NED; zero where not estimated).
    pub fn earth_current(&self, z: &SVector<f64, NZ>) -> Vector3<f64> {
        Vector3::from_fn(|i, _| {
            if i < self.states.current.len() {
                z[NX + i]
            } else {
                0.0
            }
        })
    }

    /// The body-frame force of z (zero where not estimated).
    pub fn force(&self, z: &SVector<f64, NZ>) -> SVector<f64, N> {
        let at = NX + self.states.current.len();
        SVector::from_fn(|i, _| if self.states.force { z[at + i] } else { 0.0 })
    }

    /// The body-frame current nu_c = R(eta)^T c that the vehicle feels at pose eta.
    ///
    /// # Errors
    /// The kinematics' errors (Euler-angle singularity).
    pub fn body_current(
        &self,
        eta: &SVector<f64, N>,
        c: &Vector3<f64>,
    ) -> Result<SVector<f64, N>, CoreError> {
        if self.states.current.is_empty() {
            return Ok(SVector::zeros());
        }
        OceanCurrent::<N>::EarthFixed(EarthCurrent::uniform(*c)).body_velocity(
            &self.vehicle,
            eta,
            0.0,
        )
    }

    /// Joins x = [eta; nu], the current c (only its estimated components are used) and
    /// the force d (used when estimated) into z.
    pub fn join(
        &self,
        x: &SVector<f64, NX>,
        c: &Vector3<f64>,
        d: &SVector<f64, N>,
    ) -> SVector<f64, NZ> {
        let nc = self.states.current.len();
        SVector::from_fn(|i, _| {
            if i < NX {
                x[i]
            } else if i < NX + nc {
                c[i - NX]
            } else {
                d[i - NX - nc]
            }
        })
    }

    fn plant(&self, c: &Vector3<f64>) -> Result<VehiclePlant<&V, N, NX>, CoreError> {
        let current = if self.states.current.is_empty() {
            OceanCurrent::None
        } else {
            OceanCurrent::EarthFixed(EarthCurrent::uniform(*c))
        };
        VehiclePlant::new(&self.vehicle, current).map_err(|e| match e {
            Error::Core(c) => c,
            // NX = 2N was checked at construction; a current was checked finite by
            // the caller's state check.
            _ => CoreError::NonFinite {
                what: "estimated current",
                index: 0,
                value: f64::NAN,
            },
        })
    }
}

impl<V: FossenModel<N>, const N: usize, const NX: usize, const NZ: usize> ContinuousDynamics<NZ, N>
    for DisturbedVehicle<V, N, NX, NZ>
{
    // Inlined into `Rk4`'s AVX2 builds (an estimator's first-order transition evaluates
    // three stages by it), as the Jacobian is; the same operations either way.
    #[inline(always)]
    fn derivative(
        &self,
        z: &SVector<f64, NZ>,
        tau: &SVector<f64, N>,
        t: f64,
    ) -> Result<SVector<f64, NZ>, CoreError> {
        control_core::check_finite("augmented state z", z.as_slice())?;
        let x = self.vehicle_state(z);
        let c = self.earth_current(z);
        let d = self.force(z);
        let dx = self.plant(&c)?.derivative(&x, &(tau + d), t)?;
        Ok(SVector::from_fn(|i, _| if i < NX { dx[i] } else { 0.0 }))
    }
}

impl<V: FossenModel<N>, const N: usize, const NX: usize, const NZ: usize> ContinuousJacobian<NZ, N>
    for DisturbedVehicle<V, N, NX, NZ>
{
    /// The plant's analytic Jacobian in (eta, nu) at tau + d; d nu_dot / d d = M^-1;
    /// d nu_dot / d c = M^-1 (dC_A + dD)/dnu_r R(eta)^T (the current is linear in c).
    // Inlined into `Rk4`'s AVX2 build of its sensitivity loop (an estimator's model).
    #[inline(always)]
    fn jacobian(
        &self,
        z: &SVector<f64, NZ>,
        tau: &SVector<f64, N>,
        t: f64,
    ) -> Result<Linearization<NZ, N>, CoreError> {
        control_core::check_finite("augmented state z", z.as_slice())?;
        let x = self.vehicle_state(z);
        let c = self.earth_current(z);
        let d = self.force(z);
        let (lin, sensitivity) = self.plant(&c)?.jacobian_parts(&x, &(tau + d), t)?;
        let minv = self.vehicle.mass_inverse();
        let mut a = SMatrix::<f64, NZ, NZ>::zeros();
        let mut b = SMatrix::<f64, NZ, N>::zeros();
        for r in 0..NX {
            for col in 0..NX {
                a[(r, col)] = lin.a[(r, col)];
            }
            for col in 0..N {
                b[(r, col)] = lin.b[(r, col)];
            }
        }
        let nc = self.states.current.len();
        // Some exactly when a current is estimated (nc > 0): the plant has it then.
        if let Some(sens) = sensitivity {
            let cols = sens.current_columns(&self.vehicle.dofs(), nc);
            for k in 0..nc {
                for r in 0..N {
                    a[(N + r, NX + k)] = cols[(r, k)];
                }
            }
        }
        if self.states.force {
            for r in 0..N {
                for col in 0..N {
                    a[(N + r, NX + nc + col)] = minv[(r, col)];
                }
            }
        }
        control_core::check_finite("disturbed vehicle linearisation A", a.as_slice())?;
        let value = SVector::from_fn(|i, _| if i < NX { lin.value[i] } else { 0.0 });
        Ok(Linearization { value, a, b })
    }
}

/// One sample of a [`DisturbedVehicle`] for a discrete filter, linearised by blocks: the
/// vehicle's own RK4 step with c a parameter of the step and the force d entering as tau
/// does, its exact sensitivities in x, tau and c (the current's carried through the RK4
/// stages beside the others), and the identity on the disturbances. The same values and,
/// to rounding, the same Jacobian as `Rk4` over the whole augmented model (the
/// disturbances are constant over the step), at a fraction of the cost: the generic RK4
/// sensitivity propagates the full NZ x NZ Jacobian through every stage, this one the
/// vehicle's 2N x (2N + N + 3).
///
/// ```
/// use control_core::{DiscreteDynamics, Linearize, Rk4};
/// use rov_model::{DisturbanceStates, DisturbedVehicle, DisturbedVehicleStep, Rov5Dof};
/// use nalgebra::{SVector, Vector5};
/// let model = DisturbedVehicle::<_, 5, 10, 17>::new(Rov5Dof::paper(), DisturbanceStates::current_and_force())?;
/// let step = DisturbedVehicleStep::new(model.clone(), 0.5, 2)?;
/// let generic = Rk4::new(model, 0.5, 2)?;
/// let z = SVector::<f64, 17>::from_fn(|i, _| 0.02 * (i as f64 + 1.0));
/// let tau = Vector5::new(300.0, -100.0, 50.0, 0.0, 20.0);
/// let (a, b) = (step.linearize(&z, &tau, 0)?, generic.linearize(&z, &tau, 0)?);
/// assert!((a.value - b.value).amax() < 1e-12);
/// assert!((a.a - b.a).amax() < 1e-12 && (a.b - b.b).amax() < 1e-12);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct DisturbedVehicleStep<V, const N: usize, const NX: usize, const NZ: usize> {
    model: DisturbedVehicle<V, N, NX, NZ>,
    dt: f64,
    substeps: usize,
}

impl<V: FossenModel<N>, const N: usize, const NX: usize, const NZ: usize>
    DisturbedVehicleStep<V, N, NX, NZ>
{
    /// Steps of `dt` seconds, each `substeps` RK4 steps.
    ///
    /// # Errors
    /// A non-positive or non-finite `dt`, no sub-steps.
    pub fn new(
        model: DisturbedVehicle<V, N, NX, NZ>,
        dt: f64,
        substeps: usize,
    ) -> Result<Self, Error> {
        // Rk4::new's checks, once.
        control_core::Rk4::new((), dt, substeps)?;
        Ok(Self {
            model,
            dt,
            substeps,
        })
    }

    /// The continuous model.
    pub fn model(&self) -> &DisturbedVehicle<V, N, NX, NZ> {
        &self.model
    }

    fn step_in(
        &self,
        c: &Vector3<f64>,
    ) -> Result<control_core::Rk4<VehiclePlant<&V, N, NX>>, CoreError> {
        control_core::Rk4::new(self.model.plant(c)?, self.dt, self.substeps)
    }

    /// The vehicle's RK4 step over one sample with the current `c` held, and its exact
    /// sensitivities in the start state, the input and the current: the stage
    /// sensitivities k_i' = A_i (I + a_i h k_{i-1}') (+ B_i for the input, + F_i for the
    /// current, F_i = d f / d c at the stage), chained through the sub-steps, as
    /// `control_core::Rk4`'s linearisation does for x and u. The current's columns are
    /// the derivative of the same RK4 map (they were central differences of it, which
    /// cost 2 nc more steps and carried a truncation error of about 1e-9).
    fn vehicle_step_with_current(
        &self,
        x0: &SVector<f64, NX>,
        u: &SVector<f64, N>,
        c: &Vector3<f64>,
        k: usize,
    ) -> Result<StepSensitivities<N, NX>, CoreError> {
        let plant = self.model.plant(c)?;
        // The sensitivity loop and the stage Jacobians inlined into it, in their AVX2 build
        // where the CPU has it (bit-identical). The closure must be inlined into the AVX2
        // function for its body to be compiled for it, hence the attribute.
        control_core::with_avx2_fma(
            #[inline(always)]
            || self.rk4_sensitivities(&plant, u, x0, k),
        )
    }

    /// A stage of `vehicle_step_with_current`: f, A = df/dx, B = df/du and F = df/dc (nc
    /// columns; rows of nu only) at x, t.
    #[inline(always)]
    fn stage(
        &self,
        plant: &VehiclePlant<&V, N, NX>,
        u: &SVector<f64, N>,
        x: &SVector<f64, NX>,
        t: f64,
    ) -> Result<(Linearization<NX, N>, SMatrix<f64, NX, 3>), CoreError> {
        let (lin, sens) = plant.jacobian_parts(x, u, t)?;
        let mut f = SMatrix::<f64, NX, 3>::zeros();
        if let Some(sens) = sens {
            let nc = self.model.states.current.len();
            f.fixed_view_mut::<N, 3>(N, 0)
                .copy_from(&sens.current_columns(&self.model.vehicle.dofs(), nc));
        }
        Ok((lin, f))
    }

    /// The RK4 step of `vehicle_step_with_current` over its stages.
    #[inline(always)]
    fn rk4_sensitivities(
        &self,
        plant: &VehiclePlant<&V, N, NX>,
        u: &SVector<f64, N>,
        x0: &SVector<f64, NX>,
        k: usize,
    ) -> Result<StepSensitivities<N, NX>, CoreError> {
        use control_core::{kernels::gemm_acc, rk4_sensitivity_increment};
        let h = self.dt / self.substeps as f64;
        let t0 = k as f64 * self.dt;
        let mut x = *x0;
        let mut sx = SMatrix::<f64, NX, NX>::identity();
        let mut su = SMatrix::<f64, NX, N>::zeros();
        let mut sc = SMatrix::<f64, NX, 3>::zeros();
        for s in 0..self.substeps {
            let ts = t0 + s as f64 * h;
            let (l1, f1) = self.stage(plant, u, &x, ts)?;
            let x2 = x + l1.value * (h / 2.0);
            let (l2, f2) = self.stage(plant, u, &x2, ts + h / 2.0)?;
            let x3 = x + l2.value * (h / 2.0);
            let (l3, f3) = self.stage(plant, u, &x3, ts + h / 2.0)?;
            let x4 = x + l3.value * h;
            let (l4, f4) = self.stage(plant, u, &x4, ts + h)?;
            let stages = [&l2.a, &l3.a, &l4.a];
            let mut phi_x = rk4_sensitivity_increment(h, stages, [&l1.a, &l2.a, &l3.a, &l4.a]);
            for i in 0..NX {
                phi_x[(i, i)] += 1.0;
            }
            let phi_u = rk4_sensitivity_increment(h, stages, [&l1.b, &l2.b, &l3.b, &l4.b]);
            let phi_c = rk4_sensitivity_increment(h, stages, [&f1, &f2, &f3, &f4]);
            x += (l1.value + l2.value * 2.0 + l3.value * 2.0 + l4.value) * (h / 6.0);
            if s == 0 {
                (sx, su, sc) = (phi_x, phi_u, phi_c);
            } else {
                let mut su_next = phi_u;
                gemm_acc(&mut su_next, 1.0, &phi_x, &su);
                let mut sc_next = phi_c;
                gemm_acc(&mut sc_next, 1.0, &phi_x, &sc);
                (su, sc) = (su_next, sc_next);
                sx = phi_x * sx;
            }
        }
        control_core::check_finite("RK4 result", x.as_slice())?;
        Ok(StepSensitivities {
            value: x,
            a: sx,
            b: su,
            c: sc,
        })
    }
}

/// One sample of the vehicle with its sensitivities (see
/// `DisturbedVehicleStep::vehicle_step_with_current`).
struct StepSensitivities<const N: usize, const NX: usize> {
    value: SVector<f64, NX>,
    a: SMatrix<f64, NX, NX>,
    b: SMatrix<f64, NX, N>,
    /// d x(k+1) / d c (3 columns; those beyond the estimated components are zero).
    c: SMatrix<f64, NX, 3>,
}

impl<V: FossenModel<N>, const N: usize, const NX: usize, const NZ: usize>
    control_core::DiscreteDynamics<NZ, N> for DisturbedVehicleStep<V, N, NX, NZ>
{
    fn sample_time(&self) -> f64 {
        self.dt
    }

    fn step(
        &self,
        z: &SVector<f64, NZ>,
        tau: &SVector<f64, N>,
        k: usize,
    ) -> Result<SVector<f64, NZ>, CoreError> {
        control_core::check_finite("augmented state z", z.as_slice())?;
        let m = &self.model;
        let (x, c, d) = (m.vehicle_state(z), m.earth_current(z), m.force(z));
        let next = self.step_in(&c)?.step(&x, &(tau + d), k)?;
        Ok(SVector::from_fn(|i, _| if i < NX { next[i] } else { z[i] }))
    }
}

impl<V: FossenModel<N>, const N: usize, const NX: usize, const NZ: usize>
    control_core::Linearize<NZ, N> for DisturbedVehicleStep<V, N, NX, NZ>
{
    fn linearize(
        &self,
        z: &SVector<f64, NZ>,
        tau: &SVector<f64, N>,
        k: usize,
    ) -> Result<Linearization<NZ, N>, CoreError> {
        control_core::check_finite("augmented state z", z.as_slice())?;
        let m = &self.model;
        let (x, c, d) = (m.vehicle_state(z), m.earth_current(z), m.force(z));
        let u = tau + d;
        let lin = self.vehicle_step_with_current(&x, &u, &c, k)?;
        let mut a = SMatrix::<f64, NZ, NZ>::zeros();
        let mut b = SMatrix::<f64, NZ, N>::zeros();
        for r in 0..NX {
            for col in 0..NX {
                a[(r, col)] = lin.a[(r, col)];
            }
            for col in 0..N {
                b[(r, col)] = lin.b[(r, col)];
            }
        }
        for i in NX..NZ {
            a[(i, i)] = 1.0;
        }
        let nc = m.states.current.len();
        for j in 0..nc {
            for r in 0..NX {
                a[(r, NX + j)] = lin.c[(r, j)];
            }
        }
        if m.states.force {
            for r in 0..NX {
                for col in 0..N {
                    a[(r, NX + nc + col)] = lin.b[(r, col)];
                }
            }
        }
        control_core::check_finite("disturbed vehicle step Jacobian A", a.as_slice())?;
        let value = SVector::from_fn(|i, _| if i < NX { lin.value[i] } else { z[i] });
        Ok(Linearization { value, a, b })
    }
}
