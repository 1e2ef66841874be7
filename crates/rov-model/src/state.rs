//! The vehicle state x = [eta; nu] and its size.
//!
//! Stable Rust cannot write `2 * N` in a type, so code over a vehicle with N DOFs that
//! stores its state as `SVector<f64, NX>` carries a second size NX. [`StateSize`] ties the
//! two: it is implemented for `nalgebra::Const<N>` with NX = 2N only (N = 1..=12), and a
//! generic item bounded by `Const<N>: StateSize<NX>` lets the compiler infer NX from N. A
//! user names the DOF count once, in `impl FossenModel<N> for MyVehicle`, and never writes
//! NX: `DualLoopDesign::new(my_vehicle, layout, settings)` infers both.

use nalgebra::{Const, SVector};

/// `Const<N>: StateSize<NX>` holds exactly when NX = 2N (for N = 1..=12): the size of the
/// state [eta; nu] of a vehicle with N degrees of freedom. See the module docs.
pub trait StateSize<const NX: usize> {}

macro_rules! state_sizes {
    ($($n:literal => $nx:literal),* $(,)?) => {
        $(impl StateSize<$nx> for Const<$n> {})*
    };
}
state_sizes!(
    1 => 2, 2 => 4, 3 => 6, 4 => 8, 5 => 10, 6 => 12,
    7 => 14, 8 => 16, 9 => 18, 10 => 20, 11 => 22, 12 => 24,
);

/// Pose and body velocity of a vehicle with N DOFs: the two halves of x = [eta; nu].
///
/// eta = [x, y, z (m, earth-fixed NED); Euler angles (rad)], nu = [u, v, w (m/s, body);
/// angular rates (rad/s, body)], in Fossen's ordering.
///
/// ```
/// use rov_model::VehicleState;
/// use nalgebra::{SVector, Vector4};
/// let s = VehicleState::new(Vector4::new(1.0, 2.0, 3.0, 0.5), Vector4::new(0.1, 0.0, 0.0, 0.0));
/// let x: SVector<f64, 8> = s.to_vector();
/// assert_eq!(x[0], 1.0);
/// assert_eq!(x[4], 0.1);
/// assert_eq!(VehicleState::from_vector(&x), s);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleState<const N: usize> {
    /// Pose eta (earth frame: positions in m, Euler angles in rad).
    pub eta: SVector<f64, N>,
    /// Body velocity nu (m/s and rad/s).
    pub nu: SVector<f64, N>,
}

impl<const N: usize> VehicleState<N> {
    /// A state from its halves.
    pub fn new(eta: SVector<f64, N>, nu: SVector<f64, N>) -> Self {
        Self { eta, nu }
    }

    /// At rest at pose `eta`.
    pub fn at_rest(eta: SVector<f64, N>) -> Self {
        Self {
            eta,
            nu: SVector::zeros(),
        }
    }

    /// Splits x = [eta; nu] (NX = 2N, enforced by the bound).
    ///
    /// ```
    /// use rov_model::VehicleState;
    /// use nalgebra::{Vector3, Vector6};
    /// // A surface vessel: eta = [x, y, psi], nu = [u, v, r], x = [eta; nu] (N = 3 fixes NX = 6).
    /// let x = Vector6::new(1.0, 2.0, 0.3, 0.5, 0.0, 0.01);
    /// let s = VehicleState::<3>::from_vector(&x);
    /// assert_eq!((s.eta, s.nu), (Vector3::new(1.0, 2.0, 0.3), Vector3::new(0.5, 0.0, 0.01)));
    /// assert_eq!(s.to_vector(), x);
    /// assert_eq!(VehicleState::at_rest(s.eta).nu, Vector3::zeros());
    /// ```
    pub fn from_vector<const NX: usize>(x: &SVector<f64, NX>) -> Self
    where
        Const<N>: StateSize<NX>,
    {
        Self {
            eta: SVector::from_fn(|i, _| x[i]),
            nu: SVector::from_fn(|i, _| x[N + i]),
        }
    }

    /// Joins into x = [eta; nu].
    pub fn to_vector<const NX: usize>(&self) -> SVector<f64, NX>
    where
        Const<N>: StateSize<NX>,
    {
        SVector::from_fn(|i, _| if i < N { self.eta[i] } else { self.nu[i - N] })
    }
}
