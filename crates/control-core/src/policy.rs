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

/// A read-only view of a value as a flat slice of numbers, so that generic layers (event
/// triggers, loggers) can compare observations and references of any controller.
///
/// For a trajectory reference, the signal is its value at the current sample.
pub trait Signal {
    /// The numbers, in the value's natural order.
    fn signal(&self) -> &[f64];
}

impl Signal for [f64] {
    fn signal(&self) -> &[f64] {
        self
    }
}

impl Signal for alloc::vec::Vec<f64> {
    fn signal(&self) -> &[f64] {
        self
    }
}

impl<const N: usize> Signal for [f64; N] {
    fn signal(&self) -> &[f64] {
        self
    }
}

impl<const N: usize> Signal for nalgebra::SVector<f64, N> {
    fn signal(&self) -> &[f64] {
        self.as_slice()
    }
}

/// A sequence of vectors (e.g. an output reference over a horizon) signals its first one,
/// the value at the current sample.
impl<const N: usize> Signal for [nalgebra::SVector<f64, N>] {
    fn signal(&self) -> &[f64] {
        self.first().map_or(&[], |v| v.as_slice())
    }
}

/// A policy that plans ahead (an MPC): after each call it holds the output sequence it
/// planned and the states it predicted, which event-triggered wrappers replay or compare
/// against measurements between solves.
pub trait Predictive: Policy {
    /// The planned outputs of the last solve; element 0 is the one applied at that sample.
    fn planned_outputs(&self) -> &[Self::Out];

    /// The state predicted `i` samples after the last solve (i = 0 is the state it solved
    /// from), or `None` beyond the horizon or before the first solve.
    fn planned_state(&self, i: usize) -> Option<&[f64]>;

    /// Whether the output separates a model term recomputed every sample from the
    /// optimiser's decision (see [`Predictive::decision_output`]). Default: no.
    fn separates_decision(&self) -> bool {
        false
    }

    /// Holding in shifted coordinates: the output that applies the `i`-th planned
    /// *decision* of the last solve at the current observation and reference, with the
    /// model term recomputed now. For an NMPC on dtau = tau - tau_ff(nu_d) this is
    /// tau_ff(nu_d(k)) + dtau*_i, where the plain hold would keep tau_ff(nu_d at the solve).
    /// `None` when the policy does not separate them or `i` is beyond the plan.
    ///
    /// # Errors
    /// Whatever recomputing the model term reports.
    fn decision_output(
        &mut self,
        _obs: &Self::Obs,
        _reference: &Self::Ref,
        _i: usize,
    ) -> Option<Result<Self::Out, Self::Error>> {
        None
    }

    /// Tells the policy that its next call comes `samples` samples after its last one (1
    /// is the next sample, as without a wrapper): an event-triggered wrapper that held or
    /// replayed the plan in between calls it before solving again, so that a policy with a
    /// warm start can start from its plan shifted by the samples that really passed (and
    /// a sample counter stays on time). Default: ignored.
    fn resume_after(&mut self, _samples: usize) {}
}

impl<P: Predictive + ?Sized> Predictive for &mut P {
    fn planned_outputs(&self) -> &[Self::Out] {
        (**self).planned_outputs()
    }
    fn planned_state(&self, i: usize) -> Option<&[f64]> {
        (**self).planned_state(i)
    }
    fn separates_decision(&self) -> bool {
        (**self).separates_decision()
    }
    fn decision_output(
        &mut self,
        obs: &Self::Obs,
        reference: &Self::Ref,
        i: usize,
    ) -> Option<Result<Self::Out, Self::Error>> {
        (**self).decision_output(obs, reference, i)
    }
    fn resume_after(&mut self, samples: usize) {
        (**self).resume_after(samples);
    }
}
