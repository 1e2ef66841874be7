//! The outer loop's discrete kinematic model (eq. 13-20).

use crate::{Error, FossenModel};
use control_core::{DiscreteDynamics, Error as CoreError, Linearization, Linearize};
use nalgebra::{SMatrix, SVector};

/// The state-space matrices of eq. 18-20 with J frozen at one pose:
/// `A = [[I, J Ts], [0, I]]`, `B = [[J Ts], [I]]`, `C = [I, 0]`.
///
/// With x = [eta(k); nu(k-1)] and input dnu = nu(k) - nu(k-1) (eq. 16, 17), x(k+1) = A x + B dnu
/// reproduces eta(k+1) = eta(k) + J nu(k) Ts (eq. 13). It implements [`DiscreteDynamics`]
/// and [`Linearize`] (exactly, being linear), so linear MPC runs on it directly.
///
/// ```
/// use rov_model::{OuterKinematicModel, Rov5Dof};
/// use nalgebra::Vector5;
/// let model: OuterKinematicModel<_, 5, 10> = OuterKinematicModel::new(Rov5Dof::paper(), 0.5)?;
/// // J frozen at a 90 degree heading: surge now moves the vehicle east.
/// let frozen = model.frozen_at(&Vector5::new(0.0, 0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2))?;
/// assert!((frozen.b[(1, 0)] - 0.5).abs() < 1e-12);        // d east / d surge = Ts
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrozenKinematics<const N: usize, const NX: usize> {
    /// A_eta (eq. 18).
    pub a: SMatrix<f64, NX, NX>,
    /// B_eta (eq. 19).
    pub b: SMatrix<f64, NX, N>,
    /// C_eta (eq. 20).
    pub c: SMatrix<f64, N, NX>,
    /// Sample time Ts.
    pub ts: f64,
}

impl<const N: usize, const NX: usize> DiscreteDynamics<NX, N> for FrozenKinematics<N, NX> {
    fn sample_time(&self) -> f64 {
        self.ts
    }
    fn step(
        &self,
        x: &SVector<f64, NX>,
        dnu: &SVector<f64, N>,
        _k: usize,
    ) -> Result<SVector<f64, NX>, CoreError> {
        control_core::check_finite("kinematic state", x.as_slice())?;
        control_core::check_finite("velocity increment dnu", dnu.as_slice())?;
        Ok(self.a * x + self.b * dnu)
    }
}

impl<const N: usize, const NX: usize> Linearize<NX, N> for FrozenKinematics<N, NX> {
    fn linearize(
        &self,
        x: &SVector<f64, NX>,
        dnu: &SVector<f64, N>,
        k: usize,
    ) -> Result<Linearization<NX, N>, CoreError> {
        Ok(Linearization {
            value: self.step(x, dnu, k)?,
            a: self.a,
            b: self.b,
        })
    }
}

/// The outer loop's kinematic model: x = [eta; nu(k-1)] (NX = 2 N), input dnu.
///
/// As a [`DiscreteDynamics`] it steps eq. 13 with J evaluated at each step's own pose (the
/// nonlinear kinematics); [`OuterKinematicModel::frozen_at`] gives eq. 14-20 with J frozen
/// at the current pose, as the paper's LMPC uses over its horizon.
///
/// ```
/// use control_core::{DiscreteDynamics, Linearize};
/// use rov_model::{OuterKinematicModel, Rov5Dof};
/// use nalgebra::{SVector, Vector5};
/// // The outer loop's prediction model eta(k+1) = eta(k) + Ts J(eta) nu at Ts = 0.5 s.
/// let model: OuterKinematicModel<_, 5, 10> = OuterKinematicModel::new(Rov5Dof::paper(), 0.5)?;
/// let x = OuterKinematicModel::<Rov5Dof, 5, 10>::state(&Vector5::zeros(), &Vector5::zeros());
/// let next = model.step(&x, &Vector5::new(0.2, 0.0, 0.0, 0.0, 0.0), 0)?; // +0.2 m/s surge
/// assert!((next[0] - 0.1).abs() < 1e-12);                 // 0.1 m ahead after one sample
/// # let _: SVector<f64, 10> = next;
/// # let _ = model.linearize(&x, &Vector5::zeros(), 0)?;
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct OuterKinematicModel<V, const N: usize, const NX: usize> {
    vehicle: V,
    ts: f64,
}

impl<V: FossenModel<N>, const N: usize, const NX: usize> OuterKinematicModel<V, N, NX> {
    /// The kinematic model of `vehicle` with sample time `ts`.
    ///
    /// # Errors
    /// [`Error::StateDimension`] unless NX = 2 N; a non-positive `ts`.
    pub fn new(vehicle: V, ts: f64) -> Result<Self, Error> {
        if NX != 2 * N {
            return Err(Error::StateDimension { ndof: N, nx: NX });
        }
        control_core::check_positive("sample time Ts", ts)?;
        Ok(Self { vehicle, ts })
    }

    /// Sample time Ts.
    pub fn ts(&self) -> f64 {
        self.ts
    }

    /// The state x = [eta(k); nu(k-1)] (eq. 16).
    pub fn state(eta: &SVector<f64, N>, nu_prev: &SVector<f64, N>) -> SVector<f64, NX> {
        SVector::from_fn(|i, _| if i < N { eta[i] } else { nu_prev[i - N] })
    }

    /// Eq. 18-20 with J = J(eta).
    ///
    /// # Errors
    /// As [`FossenModel::kinematics`] (Euler-angle singularity, non-finite pose).
    pub fn frozen_at(&self, eta: &SVector<f64, N>) -> Result<FrozenKinematics<N, NX>, CoreError> {
        let jts = self.vehicle.kinematics(eta)? * self.ts;
        let mut a = SMatrix::<f64, NX, NX>::identity();
        let mut b = SMatrix::<f64, NX, N>::zeros();
        let mut c = SMatrix::<f64, N, NX>::zeros();
        for r in 0..N {
            for col in 0..N {
                a[(r, N + col)] = jts[(r, col)];
                b[(r, col)] = jts[(r, col)];
            }
            b[(N + r, r)] = 1.0;
            c[(r, r)] = 1.0;
        }
        Ok(FrozenKinematics {
            a,
            b,
            c,
            ts: self.ts,
        })
    }
}

impl<V: FossenModel<N>, const N: usize, const NX: usize> DiscreteDynamics<NX, N>
    for OuterKinematicModel<V, N, NX>
{
    fn sample_time(&self) -> f64 {
        self.ts
    }
    fn step(
        &self,
        x: &SVector<f64, NX>,
        dnu: &SVector<f64, N>,
        k: usize,
    ) -> Result<SVector<f64, NX>, CoreError> {
        let eta = SVector::<f64, N>::from_fn(|i, _| x[i]);
        self.frozen_at(&eta)?.step(x, dnu, k)
    }
}

impl<V: FossenModel<N>, const N: usize, const NX: usize> Linearize<NX, N>
    for OuterKinematicModel<V, N, NX>
{
}
