//! The controller boundary: anything that maps an observation and a reference to an output.

/// A feedback policy: observation + reference -> output, one call per sample.
///
/// Every controller of the workspace (LMPC, NMPC, a neural network, an event-triggered
/// wrapper, a dual loop) implements this trait, which is what lets them be composed and run
/// by the same closed-loop simulator. The associated types keep it free of any particular
/// vehicle: an inner velocity loop has `Ref` = desired velocity and `Out` = force, an
/// outer loop has `Ref` = desired pose and `Out` = velocity command.
///
/// ```
/// use control_core::Policy;
/// use nalgebra::Vector2;
///
/// /// Proportional control u = k (r - y).
/// struct Proportional(f64);
/// impl Policy for Proportional {
///     type Obs = Vector2<f64>;
///     type Ref = Vector2<f64>;
///     type Out = Vector2<f64>;
///     type Error = core::convert::Infallible;
///     fn act(&mut self, y: &Vector2<f64>, r: &Vector2<f64>) -> Result<Vector2<f64>, Self::Error> {
///         Ok((r - y) * self.0)
///     }
/// }
/// let mut p = Proportional(2.0);
/// let u = p.act(&Vector2::new(1.0, 0.0), &Vector2::new(0.0, 0.0)).unwrap();
/// assert_eq!(u, Vector2::new(-2.0, 0.0));
/// ```
pub trait Policy {
    /// What the controller measures each sample (state, time, ...).
    type Obs: ?Sized;
    /// What it is asked to track.
    type Ref: ?Sized;
    /// What it commands.
    type Out;
    /// Why a call can fail.
    type Error;

    /// Computes the output for one sample.
    ///
    /// # Errors
    /// Whatever the implementation reports (failed solve, bad input, ...).
    fn act(&mut self, obs: &Self::Obs, reference: &Self::Ref) -> Result<Self::Out, Self::Error>;

    /// Forgets internal state (warm starts, held inputs, statistics) before a new run.
    fn reset(&mut self) {}
}

impl<P: Policy + ?Sized> Policy for &mut P {
    type Obs = P::Obs;
    type Ref = P::Ref;
    type Out = P::Out;
    type Error = P::Error;
    fn act(&mut self, obs: &Self::Obs, reference: &Self::Ref) -> Result<Self::Out, Self::Error> {
        (**self).act(obs, reference)
    }
    fn reset(&mut self) {
        (**self).reset();
    }
}

impl<P: Policy + ?Sized> Policy for alloc::boxed::Box<P> {
    type Obs = P::Obs;
    type Ref = P::Ref;
    type Out = P::Out;
    type Error = P::Error;
    fn act(&mut self, obs: &Self::Obs, reference: &Self::Ref) -> Result<Self::Out, Self::Error> {
        (**self).act(obs, reference)
    }
    fn reset(&mut self) {
        (**self).reset();
    }
}
