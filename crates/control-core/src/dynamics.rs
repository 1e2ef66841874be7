//! Dynamics and linearisation traits, and finite-difference Jacobians.
//!
//! Dimensions are const generics (`NX` states, `NU` inputs) so that vehicle-sized vectors
//! live on the stack and a model evaluation never allocates.

use crate::Error;
use nalgebra::{ComplexField, SMatrix, SVector};

/// A continuous-time model x_dot = f(x, u, t).
pub trait ContinuousDynamics<const NX: usize, const NU: usize> {
    /// Evaluates f(x, u, t).
    ///
    /// # Errors
    /// When (x, u, t) lies outside the model's domain (e.g. an Euler-angle singularity) or
    /// the result is not finite.
    fn derivative(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        t: f64,
    ) -> Result<SVector<f64, NX>, Error>;
}

/// A discrete-time model x(k+1) = F(x(k), u(k), k).
pub trait DiscreteDynamics<const NX: usize, const NU: usize> {
    /// The sample time the model advances per step, in seconds.
    fn sample_time(&self) -> f64;

    /// Evaluates F(x, u, k), k being the absolute sample index.
    ///
    /// # Errors
    /// When (x, u) lies outside the model's domain.
    fn step(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        k: usize,
    ) -> Result<SVector<f64, NX>, Error>;
}

/// A first-order expansion of a model at (x, u): `value` = f(x, u), `a` = df/dx, `b` = df/du.
///
/// For a continuous model `value` is x_dot; for a discrete one it is x(k+1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Linearization<const NX: usize, const NU: usize> {
    /// The model's value at the expansion point.
    pub value: SVector<f64, NX>,
    /// Jacobian with respect to the state.
    pub a: SMatrix<f64, NX, NX>,
    /// Jacobian with respect to the input.
    pub b: SMatrix<f64, NX, NU>,
}

/// Jacobians of a continuous model. The provided method uses central finite differences;
/// models with analytic derivatives override it.
///
/// Implementing the trait with an empty body opts into the finite-difference default:
/// ```
/// use control_core::{ContinuousDynamics, ContinuousJacobian, Error};
/// use nalgebra::{SVector, Vector1};
/// struct Decay;
/// impl ContinuousDynamics<1, 1> for Decay {
///     fn derivative(&self, x: &Vector1<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector1<f64>, Error> {
///         Ok(-x + u)
///     }
/// }
/// impl ContinuousJacobian<1, 1> for Decay {}
/// let lin = Decay.jacobian(&Vector1::new(1.0), &Vector1::new(0.0), 0.0).unwrap();
/// assert!((lin.a[(0, 0)] + 1.0).abs() < 1e-8);
/// assert!((lin.b[(0, 0)] - 1.0).abs() < 1e-8);
/// ```
pub trait ContinuousJacobian<const NX: usize, const NU: usize>: ContinuousDynamics<NX, NU> {
    /// Returns f(x, u, t) and its Jacobians.
    ///
    /// # Errors
    /// Whatever [`ContinuousDynamics::derivative`] reports at the point or its perturbations.
    fn jacobian(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        t: f64,
    ) -> Result<Linearization<NX, NU>, Error> {
        finite_difference_continuous(self, x, u, t)
    }

    /// Returns f(x, u, t), (df/dx)^T lambda and (df/du)^T lambda: the vector-Jacobian
    /// product a reverse-mode (adjoint) sweep pushes back through the model. The provided
    /// method forms the Jacobians ([`ContinuousJacobian::jacobian`]) and multiplies by their
    /// transposes; a model whose Jacobian has structure overrides it (the error dynamics:
    /// M^-T lambda, then one transpose product).
    ///
    /// # Errors
    /// As [`ContinuousJacobian::jacobian`].
    fn derivative_adjoint(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        t: f64,
        lambda: &SVector<f64, NX>,
    ) -> Result<Adjoint<NX, NU>, Error> {
        let l = self.jacobian(x, u, t)?;
        Ok(Adjoint {
            value: l.value,
            x: l.a.tr_mul(lambda),
            u: l.b.tr_mul(lambda),
        })
    }
}

/// Jacobians of a discrete model (the `A`, `B` that linear MPC and SQP use). The provided
/// method uses central finite differences; [`crate::Rk4`] overrides it with the exact
/// derivative of the RK4 map when its continuous model implements [`ContinuousJacobian`].
pub trait Linearize<const NX: usize, const NU: usize>: DiscreteDynamics<NX, NU> {
    /// Returns F(x, u, k) and its Jacobians.
    ///
    /// # Errors
    /// Whatever [`DiscreteDynamics::step`] reports at the point or its perturbations.
    fn linearize(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        k: usize,
    ) -> Result<Linearization<NX, NU>, Error> {
        finite_difference_discrete(self, x, u, k)
    }

    /// Returns F(x, u, k), (dF/dx)^T lambda and (dF/du)^T lambda: the step a reverse-mode
    /// (adjoint) gradient of a shooting cost needs per stage. The provided method forms the
    /// Jacobians ([`Linearize::linearize`]); [`crate::Rk4`] overrides it with a reverse
    /// sweep through its stages using its continuous model's
    /// [`ContinuousJacobian::derivative_adjoint`], which needs matrix-vector products only.
    ///
    /// # Errors
    /// As [`Linearize::linearize`].
    fn step_adjoint(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        k: usize,
        lambda: &SVector<f64, NX>,
    ) -> Result<Adjoint<NX, NU>, Error> {
        let l = self.linearize(x, u, k)?;
        Ok(Adjoint {
            value: l.value,
            x: l.a.tr_mul(lambda),
            u: l.b.tr_mul(lambda),
        })
    }

    /// [`DiscreteDynamics::step`] that also records in `tape` what
    /// [`Linearize::step_adjoint_taped`] needs to go back through the step without
    /// recomputing it: a shooting gradient's forward rollout. The provided method records
    /// nothing (`tape.recorded = false`); [`crate::Rk4`] with one sub-step records its
    /// first three stage derivatives.
    ///
    /// # Errors
    /// As [`DiscreteDynamics::step`].
    #[inline(always)]
    fn step_taped(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        k: usize,
        tape: &mut StepTape<NX>,
    ) -> Result<SVector<f64, NX>, Error> {
        tape.recorded = false;
        self.step(x, u, k)
    }

    /// [`Linearize::step_adjoint`] at the point a [`Linearize::step_taped`] call recorded
    /// `tape` at (the same `x`, `u`, `k`): the same values, without the forward
    /// recomputation where the tape holds it. The provided method ignores the tape.
    ///
    /// # Errors
    /// As [`Linearize::step_adjoint`].
    #[inline(always)]
    fn step_adjoint_taped(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        k: usize,
        lambda: &SVector<f64, NX>,
        tape: &StepTape<NX>,
    ) -> Result<Adjoint<NX, NU>, Error> {
        let _ = tape;
        self.step_adjoint(x, u, k, lambda)
    }
}

/// What a taped step ([`Linearize::step_taped`]) keeps for its reverse sweep: for an RK4
/// step, the stage derivatives k1, k2, k3 (the fourth comes back with the first
/// vector-Jacobian product). Fixed size, so a rollout's tapes live in a buffer allocated
/// once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepTape<const NX: usize> {
    /// The recorded vectors (their meaning is the recording model's).
    pub stages: [SVector<f64, NX>; 3],
    /// Whether the last `step_taped` recorded anything (a model without a tape, or an RK4
    /// with several sub-steps, does not).
    pub recorded: bool,
}

impl<const NX: usize> Default for StepTape<NX> {
    fn default() -> Self {
        Self {
            stages: [SVector::zeros(); 3],
            recorded: false,
        }
    }
}

/// A model's value with a vector-Jacobian product: for a co-vector `lambda` on the output,
/// `x = (df/dx)^T lambda` and `u = (df/du)^T lambda`. This is what reverse-mode
/// differentiation pushes back through a model (an adjoint sweep), at the cost of a few
/// model evaluations and matrix-vector products instead of whole Jacobians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Adjoint<const NX: usize, const NU: usize> {
    /// The model's value at the point.
    pub value: SVector<f64, NX>,
    /// (df/dx)^T lambda.
    pub x: SVector<f64, NX>,
    /// (df/du)^T lambda.
    pub u: SVector<f64, NU>,
}

/// Central-difference step for a coordinate of magnitude `x`: cbrt(machine eps) scaled by
/// max(1, |x|), which balances truncation (h^2) against round-off (eps / h).
fn fd_step(x: f64) -> f64 {
    let base = ComplexField::cbrt(f64::EPSILON);
    base * ComplexField::abs(x).max(1.0)
}

/// A first-order expansion (g(x, u), dg/dx, dg/du) of a function with NY outputs.
pub type Expansion<const NY: usize, const NX: usize, const NU: usize> =
    (SVector<f64, NY>, SMatrix<f64, NY, NX>, SMatrix<f64, NY, NU>);

/// Central finite differences of any vector function g(x, u) at (x, u).
///
/// # Errors
/// Whatever `g` reports at the point or a perturbed point.
pub fn finite_difference<const NX: usize, const NU: usize, const NY: usize, G>(
    g: G,
    x: &SVector<f64, NX>,
    u: &SVector<f64, NU>,
) -> Result<Expansion<NY, NX, NU>, Error>
where
    G: Fn(&SVector<f64, NX>, &SVector<f64, NU>) -> Result<SVector<f64, NY>, Error>,
{
    crate::check_finite("finite-difference state", x.as_slice())?;
    crate::check_finite("finite-difference input", u.as_slice())?;
    let value = g(x, u)?;
    let mut a = SMatrix::<f64, NY, NX>::zeros();
    let mut b = SMatrix::<f64, NY, NU>::zeros();
    let mut xp = *x;
    for j in 0..NX {
        let h = fd_step(x[j]);
        xp[j] = x[j] + h;
        let fp = g(&xp, u)?;
        xp[j] = x[j] - h;
        let fm = g(&xp, u)?;
        xp[j] = x[j];
        a.set_column(j, &((fp - fm) / (2.0 * h)));
    }
    let mut up = *u;
    for j in 0..NU {
        let h = fd_step(u[j]);
        up[j] = u[j] + h;
        let fp = g(x, &up)?;
        up[j] = u[j] - h;
        let fm = g(x, &up)?;
        up[j] = u[j];
        b.set_column(j, &((fp - fm) / (2.0 * h)));
    }
    Ok((value, a, b))
}

/// Central finite-difference Jacobians of a continuous model.
///
/// ```
/// use control_core::{ContinuousDynamics, Error, finite_difference_continuous};
/// use nalgebra::{Matrix2, Matrix2x1, Vector1, Vector2};
/// // A damped pendulum x = (angle, rate): df/dx = [0 1; -cos(angle) -0.5], df/du = [0; 1].
/// struct Pendulum;
/// impl ContinuousDynamics<2, 1> for Pendulum {
///     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, Error> {
///         Ok(Vector2::new(x[1], -x[0].sin() - 0.5 * x[1] + u[0]))
///     }
/// }
/// let x = Vector2::new(0.4, -0.2);
/// let l = finite_difference_continuous(&Pendulum, &x, &Vector1::new(0.3), 0.0)?;
/// let a = Matrix2::new(0.0, 1.0, -(0.4f64).cos(), -0.5);
/// assert!((l.a - a).amax() < 1e-9);
/// assert!((l.b - Matrix2x1::new(0.0, 1.0)).amax() < 1e-9);
/// # Ok::<(), Error>(())
/// ```
///
/// # Errors
/// Non-finite (x, u), or whatever the model reports.
pub fn finite_difference_continuous<M, const NX: usize, const NU: usize>(
    model: &M,
    x: &SVector<f64, NX>,
    u: &SVector<f64, NU>,
    t: f64,
) -> Result<Linearization<NX, NU>, Error>
where
    M: ContinuousDynamics<NX, NU> + ?Sized,
{
    let (value, a, b) = finite_difference(|x, u| model.derivative(x, u, t), x, u)?;
    Ok(Linearization { value, a, b })
}

/// Central finite-difference Jacobians of a discrete model.
///
/// # Errors
/// Non-finite (x, u), or whatever the model reports.
///
/// ```
/// use control_core::{DiscreteDynamics, Error, finite_difference_discrete};
/// use nalgebra::{Vector1, Vector2};
/// struct Pendulum; // x = [angle, rate], one explicit Euler step of 0.1 s
/// impl DiscreteDynamics<2, 1> for Pendulum {
///     fn sample_time(&self) -> f64 { 0.1 }
///     fn step(&self, x: &Vector2<f64>, u: &Vector1<f64>, _k: usize) -> Result<Vector2<f64>, Error> {
///         Ok(Vector2::new(x[0] + 0.1 * x[1], x[1] + 0.1 * (-x[0].sin() + u[0])))
///     }
/// }
/// let lin = finite_difference_discrete(&Pendulum, &Vector2::new(0.5, 0.0), &Vector1::zeros(), 0)?;
/// assert!((lin.a[(1, 0)] + 0.1 * 0.5f64.cos()).abs() < 1e-8); // d/dangle of -0.1 sin(angle)
/// assert!((lin.b[(1, 0)] - 0.1).abs() < 1e-8);
/// # Ok::<(), Error>(())
/// ```
pub fn finite_difference_discrete<M, const NX: usize, const NU: usize>(
    model: &M,
    x: &SVector<f64, NX>,
    u: &SVector<f64, NU>,
    k: usize,
) -> Result<Linearization<NX, NU>, Error>
where
    M: DiscreteDynamics<NX, NU> + ?Sized,
{
    let (value, a, b) = finite_difference(|x, u| model.step(x, u, k), x, u)?;
    Ok(Linearization { value, a, b })
}
