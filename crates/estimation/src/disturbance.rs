//! Disturbance states for offset-free estimation: the model's state augmented with an
//! unknown input bias that the filter estimates.

use control_core::{DiscreteDynamics, Error as CoreError, Linearization, Linearize};
use nalgebra::{SMatrix, SVector};

/// A model with an input disturbance: the state z = [x; d] (NA = NX + NU components), the
/// bias d added to the input and modelled as a random walk,
/// ```math
/// x(k+1) = F(x(k), u(k) + d(k), k), \qquad d(k+1) = d(k) + w_d(k)
/// ```
/// the input-disturbance model of offset-free MPC (B_d = B; Pannocchia and Rawlings,
/// 2003). For a vehicle whose input is the body-frame generalised force, d is the force
/// the model does not have (a current's drag, a wrong damping, a tether): a filter over
/// this model estimates it, and a controller that adds it to its prediction leaves no
/// steady offset. The Jacobians are the model's, in block form:
/// ```math
/// \frac{\partial z^+}{\partial z} = \begin{bmatrix} A & B \\ 0 & I \end{bmatrix}, \qquad
/// \frac{\partial z^+}{\partial u} = \begin{bmatrix} B \\ 0 \end{bmatrix}
/// ```
/// so an EKF over an RK4 model keeps its exact sensitivities.
///
/// # Example
/// A cart pushed by an unknown constant force of 0.3: the filter finds it.
/// ```
/// use control_core::{ContinuousDynamics, ContinuousJacobian, Error, MeasurementModel, Rk4};
/// use nalgebra::{Matrix1, Matrix3, SVector, Vector1, Vector2, Vector3};
/// use state_estimation::{Ekf, FilterSettings, InputDisturbance, Prior};
/// struct Cart;
/// impl ContinuousDynamics<2, 1> for Cart {
///     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, Error> {
///         Ok(Vector2::new(x[1], u[0] - 0.5 * x[1]))
///     }
/// }
/// impl ContinuousJacobian<2, 1> for Cart {}
/// struct Position;
/// impl MeasurementModel<3, 1> for Position {
///     fn measure(&self, z: &Vector3<f64>) -> Result<Vector1<f64>, Error> { Ok(Vector1::new(z[0])) }
///     fn noise(&self) -> Matrix1<f64> { Matrix1::new(1e-4) }
/// }
/// let plant = Rk4::new(Cart, 0.1, 1).unwrap();
/// let model = InputDisturbance::<_, 2, 1, 3>::new(Rk4::new(Cart, 0.1, 1).unwrap())?;
/// let q = Matrix3::from_diagonal(&Vector3::new(1e-8, 1e-8, 1e-5));
/// let mut ekf = Ekf::from_prior(model, Prior::new(Vector3::zeros(), Matrix3::identity()), q, FilterSettings::default())?;
/// let mut x = Vector2::zeros();
/// for _ in 0..400 {
///     use control_core::DiscreteDynamics;
///     x = plant.step(&x, &Vector1::new(0.3), 0).unwrap(); // the true push
///     ekf.predict(&Vector1::zeros())?;                    // the filter's model has none
///     ekf.update(&Position, &Vector1::new(x[0]))?;
/// }
/// assert!((ekf.state()[2] - 0.3).abs() < 0.01, "{}", ekf.state()[2]);
/// # Ok::<(), state_estimation::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct InputDisturbance<M, const NX: usize, const NU: usize, const NA: usize> {
    model: M,
}

impl<M, const NX: usize, const NU: usize, const NA: usize> InputDisturbance<M, NX, NU, NA> {
    /// Wraps `model`.
    ///
    /// # Errors
    /// [`crate::Error::InvalidSetting`] unless NA = NX + NU (the augmented size is a type
    /// parameter: Rust cannot add const generics yet).
    pub fn new(model: M) -> Result<Self, crate::Error> {
        if NA != NX + NU {
            return Err(crate::Error::InvalidSetting {
                field: "NA (augmented state size)",
                value: NA as f64,
                reason: "must equal NX + NU: the state followed by one bias per input",
            });
        }
        Ok(Self { model })
    }

    /// The wrapped model.
    pub fn model(&self) -> &M {
        &self.model
    }

    /// Splits z into (x, d).
    pub fn split(z: &SVector<f64, NA>) -> (SVector<f64, NX>, SVector<f64, NU>) {
        (
            SVector::from_fn(|i, _| z[i]),
            SVector::from_fn(|i, _| z[NX + i]),
        )
    }

    /// Joins (x, d) into z.
    pub fn join(x: &SVector<f64, NX>, d: &SVector<f64, NU>) -> SVector<f64, NA> {
        SVector::from_fn(|i, _| if i < NX { x[i] } else { d[i - NX] })
    }

    /// The augmented process noise: `q_x` on the state, `q_d` (per sample: the bias's
    /// random-walk variance, how fast it may drift) on the bias.
    pub fn process_noise(
        q_x: &SMatrix<f64, NX, NX>,
        q_d: &SMatrix<f64, NU, NU>,
    ) -> SMatrix<f64, NA, NA> {
        SMatrix::from_fn(|i, j| match (i < NX, j < NX) {
            (true, true) => q_x[(i, j)],
            (false, false) => q_d[(i - NX, j - NX)],
            _ => 0.0,
        })
    }
}

impl<M, const NX: usize, const NU: usize, const NA: usize> DiscreteDynamics<NA, NU>
    for InputDisturbance<M, NX, NU, NA>
where
    M: DiscreteDynamics<NX, NU>,
{
    fn sample_time(&self) -> f64 {
        self.model.sample_time()
    }

    fn step(
        &self,
        z: &SVector<f64, NA>,
        u: &SVector<f64, NU>,
        k: usize,
    ) -> Result<SVector<f64, NA>, CoreError> {
        let (x, d) = Self::split(z);
        let next = self.model.step(&x, &(u + d), k)?;
        Ok(Self::join(&next, &d))
    }
}

impl<M, const NX: usize, const NU: usize, const NA: usize> Linearize<NA, NU>
    for InputDisturbance<M, NX, NU, NA>
where
    M: Linearize<NX, NU>,
{
    fn linearize(
        &self,
        z: &SVector<f64, NA>,
        u: &SVector<f64, NU>,
        k: usize,
    ) -> Result<Linearization<NA, NU>, CoreError> {
        let (x, d) = Self::split(z);
        let lin = self.model.linearize(&x, &(u + d), k)?;
        let a = SMatrix::<f64, NA, NA>::from_fn(|i, j| match (i < NX, j < NX) {
            (true, true) => lin.a[(i, j)],
            (true, false) => lin.b[(i, j - NX)],
            (false, false) => f64::from(u8::from(i == j)),
            (false, true) => 0.0,
        });
        let b = SMatrix::<f64, NA, NU>::from_fn(|i, j| if i < NX { lin.b[(i, j)] } else { 0.0 });
        Ok(Linearization {
            value: Self::join(&lin.value, &d),
            a,
            b,
        })
    }
}
