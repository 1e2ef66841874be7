//! Trigger rules: decide, each sample, whether the wrapped controller solves again.

use crate::Error;

/// What a trigger sees at a sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TriggerInput<'a> {
    /// The measurement (the wrapped policy's observation as a signal).
    pub measured: &'a [f64],
    /// The desired value (the reference's current value as a signal).
    pub desired: &'a [f64],
    /// The state the last solve predicted for this sample, if within its horizon.
    pub predicted: Option<&'a [f64]>,
    /// Samples since the last solve (1 on the sample after a solve).
    pub samples_since_solve: usize,
}

/// A rule that decides whether to re-solve. `fire` is called on samples where the wrapper
/// has a stored solution to fall back on; the first sample always solves.
///
/// # Example: a trigger of your own
/// Re-solve when the first component (say, the depth) has moved more than 5 cm from its
/// desired value, or after 10 samples without a solve, whichever comes first:
/// ```
/// use event_trigger::{Error, Trigger, TriggerInput};
///
/// struct DepthOrAge { band: f64, max_age: usize }
///
/// impl Trigger for DepthOrAge {
///     fn fire(&mut self, input: &TriggerInput<'_>) -> Result<bool, Error> {
///         let (Some(z), Some(zd)) = (input.measured.first(), input.desired.first()) else {
///             // Name the missing component instead of guessing (the wrapper reports it).
///             return Err(Error::ComponentOutOfRange { index: 0, len: input.measured.len() });
///         };
///         Ok((z - zd).abs() > self.band || input.samples_since_solve >= self.max_age)
///     }
/// }
///
/// let mut t = DepthOrAge { band: 0.05, max_age: 10 };
/// let mut at = |z: f64, age: usize| {
///     let input = TriggerInput { measured: &[z], desired: &[0.0], predicted: None, samples_since_solve: age };
///     t.fire(&input).unwrap()
/// };
/// assert!(!at(0.01, 3)); // inside the band, recently solved: hold
/// assert!(at(0.08, 3));  // out of the band: solve
/// assert!(at(0.0, 10));  // too long without a solve: solve
/// ```
/// Wrap any controller with it through [`crate::EventTriggered::new`], and combine it with
/// the provided rules through [`TriggerExt::or`] / [`TriggerExt::and`].
pub trait Trigger {
    /// Whether the controller must solve at this sample.
    ///
    /// # Errors
    /// A selected component missing from the signals.
    fn fire(&mut self, input: &TriggerInput<'_>) -> Result<bool, Error>;

    /// Forgets internal state before a new run.
    fn reset(&mut self) {}

    /// Tells the rule how far apart two measurements can be for noise alone: `floor[i]` is
    /// a deviation of measured component `i` (same indexing as [`TriggerInput::measured`])
    /// that the measurement cannot resolve, e.g. k standard deviations of a state
    /// estimate's error. A rule that compares measured components may then refuse to fire
    /// on a deviation below it, so that an estimate's own noise does not solve every
    /// sample; it applies from the next [`Trigger::fire`] until set again. The default
    /// ignores it (rules that do not compare measurements, such as [`Periodic`]).
    ///
    /// # Errors
    /// A negative or non-finite floor, or one shorter than a component the rule reads
    /// (the rules of this crate; the default accepts anything).
    fn set_measurement_floor(&mut self, floor: &[f64]) -> Result<(), Error> {
        let _ = floor;
        Ok(())
    }
}

impl<T: Trigger + ?Sized> Trigger for Box<T> {
    fn fire(&mut self, input: &TriggerInput<'_>) -> Result<bool, Error> {
        (**self).fire(input)
    }
    fn reset(&mut self) {
        (**self).reset();
    }
    fn set_measurement_floor(&mut self, floor: &[f64]) -> Result<(), Error> {
        (**self).set_measurement_floor(floor)
    }
}

fn check_sigma(sigma: f64) -> Result<f64, Error> {
    if !sigma.is_finite() || sigma < 0.0 {
        return Err(Error::InvalidThreshold { sigma });
    }
    Ok(sigma)
}

/// Euclidean norm of floor[offset + i] over the selected components i (the deviation that
/// noise alone reaches when each component may move by its floor), after checking that
/// every floor is finite and >= 0.
fn floor_norm(floor: &[f64], components: &[usize], offset: usize) -> Result<f64, Error> {
    let mut s = 0.0;
    for &i in components {
        let Some(&f) = floor.get(offset + i) else {
            return Err(Error::ComponentOutOfRange {
                index: offset + i,
                len: floor.len(),
            });
        };
        if !(f.is_finite() && f >= 0.0) {
            return Err(Error::InvalidSetting {
                name: "measurement floor",
                value: f,
                reason: "must be finite and >= 0",
            });
        }
        s += f * f;
    }
    Ok(s.sqrt())
}

/// Euclidean norm of a[offset + i] - b[i] over the selected components i; NaN propagates.
fn deviation(a: &[f64], b: &[f64], components: &[usize], offset: usize) -> Result<f64, Error> {
    let mut s = 0.0;
    for &i in components {
        if offset + i >= a.len() {
            return Err(Error::ComponentOutOfRange {
                index: offset + i,
                len: a.len(),
            });
        }
        if i >= b.len() {
            return Err(Error::ComponentOutOfRange {
                index: i,
                len: b.len(),
            });
        }
        let d = a[offset + i] - b[i];
        s += d * d;
    }
    Ok(s.sqrt())
}

/// The paper's rule (eq. 35-36; rendered with KaTeX on docs.rs):
/// ```math
/// \text{solve at sample } k \iff \left\lVert (u, v, w)_k - (u_d, v_d, w_d)_k \right\rVert_2 \ge \sigma
/// ```
/// that is, fire when ||(u, v, w) - (u_d, v_d, w_d)||_2 >= sigma,
/// i.e. the Euclidean norm of the selected components of measured - desired reaches the
/// threshold. Default components 0, 1, 2 (surge, sway, heave velocities when the
/// measurement is nu = [u, v, w, q, r]); sigma = 0.01 for DNN + ENMPC.
///
/// A NaN deviation fires (a broken measurement should reach the controller, not be held
/// silently).
///
/// ```
/// use event_trigger::{Trigger, TriggerInput, VelocityDeviation};
/// let mut t = VelocityDeviation::new(0.01).unwrap();
/// let input = |m: &'static [f64]| TriggerInput { measured: m, desired: &[0.0; 5], predicted: None, samples_since_solve: 1 };
/// assert!(!t.fire(&input(&[0.005, 0.005, 0.0, 9.0, 9.0])).unwrap()); // angular rates ignored
/// assert!(t.fire(&input(&[0.008, 0.006, 0.0, 0.0, 0.0])).unwrap()); // norm 0.01
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct VelocityDeviation {
    sigma: f64,
    components: Vec<usize>,
    measured_offset: usize,
    /// The norm of the measurement floor over the components (0 until one is set).
    floor: f64,
}

impl VelocityDeviation {
    /// The rule with threshold `sigma` on components 0, 1, 2.
    ///
    /// ```
    /// use event_trigger::{Error, VelocityDeviation};
    /// assert_eq!(VelocityDeviation::new(0.02)?.sigma(), 0.02);
    /// assert!(VelocityDeviation::new(0.0).is_ok()); // solves every sample (eq. 36's >=)
    /// for bad in [-0.01, f64::NAN, f64::INFINITY] {
    ///     assert!(matches!(VelocityDeviation::new(bad), Err(Error::InvalidThreshold { .. })));
    /// }
    /// # Ok::<(), Error>(())
    /// ```
    ///
    /// # Errors
    /// [`Error::InvalidThreshold`] for a negative or non-finite sigma.
    pub fn new(sigma: f64) -> Result<Self, Error> {
        Ok(Self {
            sigma: check_sigma(sigma)?,
            components: vec![0, 1, 2],
            measured_offset: 0,
            floor: 0.0,
        })
    }

    /// The paper's DNN + ENMPC threshold, sigma = 0.01.
    ///
    /// ```
    /// use event_trigger::VelocityDeviation;
    /// assert_eq!(VelocityDeviation::paper().sigma(), 0.01);
    /// ```
    pub fn paper() -> Self {
        Self {
            sigma: 0.01,
            components: vec![0, 1, 2],
            measured_offset: 0,
            floor: 0.0,
        }
    }

    /// Reads measured component `offset + i` against desired component `i` (e.g. offset 5
    /// when the measurement is the full state [eta; nu] and the reference is nu_d).
    ///
    /// ```
    /// use event_trigger::{Trigger, TriggerInput, VelocityDeviation};
    /// // x = [eta (5); nu (5)] of the paper's ROV against nu_d: u sits at index 5.
    /// let mut t = VelocityDeviation::paper().with_measured_offset(5);
    /// let mut x = [0.0; 10];
    /// x[0] = 100.0; // a position: not read
    /// let nu_d = [0.0; 5];
    /// let input = |x: &'static [f64]| TriggerInput {
    ///     measured: x, desired: &[0.0; 5], predicted: None, samples_since_solve: 1,
    /// };
    /// assert!(!t.fire(&input(&[100.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]))?);
    /// x[5] = 0.02; // 2 cm/s of surge error
    /// let held = TriggerInput { measured: &x, desired: &nu_d, predicted: None, samples_since_solve: 1 };
    /// assert!(t.fire(&held)?);
    /// # Ok::<(), event_trigger::Error>(())
    /// ```
    pub fn with_measured_offset(mut self, offset: usize) -> Self {
        self.measured_offset = offset;
        self
    }

    /// Selects other components.
    ///
    /// ```
    /// use event_trigger::{Trigger, TriggerInput, VelocityDeviation};
    /// // A surface vessel's nu = [u, v, r]: only surge and sway count.
    /// let mut t = VelocityDeviation::new(0.01)?.with_components(&[0, 1]);
    /// let input = |m: &'static [f64]| TriggerInput {
    ///     measured: m, desired: &[0.0; 3], predicted: None, samples_since_solve: 1,
    /// };
    /// assert!(!t.fire(&input(&[0.0, 0.0, 0.5]))?); // a yaw-rate error alone: held
    /// assert!(t.fire(&input(&[0.006, 0.008, 0.0]))?); // norm 0.01
    /// # Ok::<(), event_trigger::Error>(())
    /// ```
    pub fn with_components(mut self, components: &[usize]) -> Self {
        self.components = components.to_vec();
        self
    }

    /// The threshold.
    pub fn sigma(&self) -> f64 {
        self.sigma
    }

    /// The threshold in force: sigma, or the norm of the measurement floor over the
    /// components where that is larger ([`Trigger::set_measurement_floor`]).
    ///
    /// ```
    /// use event_trigger::{Trigger, TriggerInput, VelocityDeviation};
    /// let mut t = VelocityDeviation::new(0.01)?;
    /// assert_eq!(t.threshold(), 0.01);
    /// // An estimate whose velocity error is 1 cm/s (1 sigma) per axis, floor at 3 sigma:
    /// t.set_measurement_floor(&[0.03, 0.03, 0.03])?;
    /// assert!((t.threshold() - 0.03 * 3f64.sqrt()).abs() < 1e-12);
    /// let input = TriggerInput { measured: &[0.04, 0.0, 0.0], desired: &[0.0; 3], predicted: None, samples_since_solve: 1 };
    /// assert!(!t.fire(&input)?); // 4 cm/s: within what the estimate's noise reaches
    /// # Ok::<(), event_trigger::Error>(())
    /// ```
    pub fn threshold(&self) -> f64 {
        // max keeps sigma bit for bit while no floor is set (floor 0 <= sigma).
        self.sigma.max(self.floor)
    }
}

impl Trigger for VelocityDeviation {
    fn fire(&mut self, input: &TriggerInput<'_>) -> Result<bool, Error> {
        let d = deviation(
            input.measured,
            input.desired,
            &self.components,
            self.measured_offset,
        )?;
        Ok(d.is_nan() || d >= self.threshold())
    }

    /// Fires only at deviations of at least ||floor over the components||_2 as well as
    /// sigma. A floor that is rejected leaves the one in force unchanged.
    fn set_measurement_floor(&mut self, floor: &[f64]) -> Result<(), Error> {
        self.floor = floor_norm(floor, &self.components, self.measured_offset)?;
        Ok(())
    }

    /// Forgets the measurement floor (a new run sets its own).
    fn reset(&mut self) {
        self.floor = 0.0;
    }
}

/// The position-deviation rule of the paper's ref. 28 (Zhang et al., an event-triggered
/// NMPC for a 5-DOF underwater robot; the paper's reference list is not part of the
/// project's copy, so the entry cannot be completed here): fire when the
/// measured position deviates from the position the last solve predicted for this sample
/// by >= sigma (0.012 for the single-loop ENMPC). Default components 0, 1, 2 (xi, eta,
/// zeta in x = [eta; nu]). Fires when there is no prediction for this sample (the horizon
/// ran out) or the deviation is NaN.
///
/// ```
/// use event_trigger::PredictionDeviation;
/// // The single-loop ENMPC rule on the position components 0, 1 (a surface vessel: x, y).
/// let t = PredictionDeviation::new(0.05)?.with_components(&[0, 1]);
/// assert_eq!(t.sigma(), 0.05);
/// # Ok::<(), event_trigger::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct PredictionDeviation {
    sigma: f64,
    components: Vec<usize>,
}

impl PredictionDeviation {
    /// The rule with threshold `sigma` on components 0, 1, 2.
    ///
    /// ```
    /// use event_trigger::{PredictionDeviation, Trigger, TriggerInput};
    /// let mut t = PredictionDeviation::new(0.012)?;
    /// let input = |m: &'static [f64], p: Option<&'static [f64]>| TriggerInput {
    ///     measured: m, desired: &[], predicted: p, samples_since_solve: 3,
    /// };
    /// let planned: &[f64] = &[1.0, 2.0, 3.0];
    /// assert!(!t.fire(&input(&[1.005, 2.0, 3.0], Some(planned)))?); // 5 mm off the plan
    /// assert!(t.fire(&input(&[1.0, 2.0, 3.02], Some(planned)))?);   // 2 cm off
    /// assert!(t.fire(&input(&[1.0, 2.0, 3.0], None))?);             // beyond the horizon
    /// # Ok::<(), event_trigger::Error>(())
    /// ```
    ///
    /// # Errors
    /// [`Error::InvalidThreshold`] for a negative or non-finite sigma.
    pub fn new(sigma: f64) -> Result<Self, Error> {
        Ok(Self {
            sigma: check_sigma(sigma)?,
            components: vec![0, 1, 2],
        })
    }

    /// The single-loop ENMPC threshold of Sec. 4.2, sigma = 0.012.
    ///
    /// ```
    /// use event_trigger::PredictionDeviation;
    /// assert_eq!(PredictionDeviation::paper().sigma(), 0.012);
    /// ```
    pub fn paper() -> Self {
        Self {
            sigma: 0.012,
            components: vec![0, 1, 2],
        }
    }

    /// Selects other components.
    pub fn with_components(mut self, components: &[usize]) -> Self {
        self.components = components.to_vec();
        self
    }

    /// The threshold.
    pub fn sigma(&self) -> f64 {
        self.sigma
    }
}

impl Trigger for PredictionDeviation {
    fn fire(&mut self, input: &TriggerInput<'_>) -> Result<bool, Error> {
        match input.predicted {
            None => Ok(true),
            Some(p) => {
                let d = deviation(input.measured, p, &self.components, 0)?;
                Ok(d.is_nan() || d >= self.sigma)
            }
        }
    }
}

/// Fire every `period` samples (period 1 = every sample).
///
/// ```
/// use event_trigger::{EventSettings, Periodic};
/// // A solve every 4th sample: the plain periodic baseline to compare an event trigger with.
/// let t = Periodic::new(4)?;
/// assert_eq!(t.period(), 4);
/// # let _ = EventSettings::default();
/// # Ok::<(), event_trigger::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Periodic {
    period: usize,
}

impl Periodic {
    /// Every `period` samples.
    ///
    /// ```
    /// use event_trigger::{Periodic, Trigger, TriggerInput};
    /// let mut every_third = Periodic::new(3)?;
    /// let at = |s| TriggerInput { measured: &[], desired: &[], predicted: None, samples_since_solve: s };
    /// let fired: Vec<bool> = (1..=4).map(|s| every_third.fire(&at(s)).unwrap()).collect();
    /// assert_eq!(fired, [false, false, true, true]);
    /// assert!(Periodic::new(0).is_err());
    /// # Ok::<(), event_trigger::Error>(())
    /// ```
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] for period 0.
    pub fn new(period: usize) -> Result<Self, Error> {
        if period == 0 {
            return Err(Error::InvalidSetting {
                name: "period",
                value: 0.0,
                reason: "must be at least 1",
            });
        }
        Ok(Self { period })
    }

    /// The period in samples.
    ///
    /// ```
    /// use event_trigger::Periodic;
    /// assert_eq!(Periodic::new(4)?.period(), 4);
    /// # Ok::<(), event_trigger::Error>(())
    /// ```
    pub fn period(&self) -> usize {
        self.period
    }
}

impl Trigger for Periodic {
    fn fire(&mut self, input: &TriggerInput<'_>) -> Result<bool, Error> {
        Ok(input.samples_since_solve >= self.period)
    }
}

/// Fire on every sample (the time-triggered controller, e.g. plain NMPC).
///
/// ```
/// use event_trigger::{Always, Trigger, TriggerInput};
/// let mut t = Always;                                      // a time-triggered controller
/// let input = TriggerInput { measured: &[], desired: &[], predicted: None, samples_since_solve: 1 };
/// assert!(t.fire(&input)?);
/// # Ok::<(), event_trigger::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Always;

impl Trigger for Always {
    fn fire(&mut self, _input: &TriggerInput<'_>) -> Result<bool, Error> {
        Ok(true)
    }
}

/// Fires when any of its triggers fires (all are evaluated, so stateful ones stay in step).
///
/// ```
/// use event_trigger::{AnyOf, Periodic, Trigger, TriggerInput, VelocityDeviation};
/// // Fire on a velocity deviation of 1 cm/s, and in any case every 20 samples.
/// let mut t = AnyOf(VelocityDeviation::new(0.01)?, Periodic::new(20)?);
/// let input = TriggerInput { measured: &[0.5, 0.0, 0.0], desired: &[0.5, 0.0, 0.0], predicted: None, samples_since_solve: 20 };
/// assert!(t.fire(&input)?);                            // no deviation, but 20 samples passed
/// # Ok::<(), event_trigger::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct AnyOf<A, B>(pub A, pub B);

impl<A: Trigger, B: Trigger> Trigger for AnyOf<A, B> {
    fn fire(&mut self, input: &TriggerInput<'_>) -> Result<bool, Error> {
        let a = self.0.fire(input)?;
        let b = self.1.fire(input)?;
        Ok(a || b)
    }
    fn reset(&mut self) {
        self.0.reset();
        self.1.reset();
    }
    fn set_measurement_floor(&mut self, floor: &[f64]) -> Result<(), Error> {
        self.0.set_measurement_floor(floor)?;
        self.1.set_measurement_floor(floor)
    }
}

/// Fires when all of its triggers fire.
///
/// ```
/// use event_trigger::{AllOf, Periodic, Trigger, TriggerInput, VelocityDeviation};
/// // Fire on a 1 cm/s deviation, but at most every 4 samples.
/// let mut t = AllOf(VelocityDeviation::new(0.01)?, Periodic::new(4)?);
/// let at = |s| TriggerInput { measured: &[0.52, 0.0, 0.0], desired: &[0.5, 0.0, 0.0], predicted: None, samples_since_solve: s };
/// assert!(!t.fire(&at(2))?);                               // deviated, but too soon
/// assert!(t.fire(&at(4))?);
/// # Ok::<(), event_trigger::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct AllOf<A, B>(pub A, pub B);

impl<A: Trigger, B: Trigger> Trigger for AllOf<A, B> {
    fn fire(&mut self, input: &TriggerInput<'_>) -> Result<bool, Error> {
        let a = self.0.fire(input)?;
        let b = self.1.fire(input)?;
        Ok(a && b)
    }
    fn reset(&mut self) {
        self.0.reset();
        self.1.reset();
    }
    fn set_measurement_floor(&mut self, floor: &[f64]) -> Result<(), Error> {
        self.0.set_measurement_floor(floor)?;
        self.1.set_measurement_floor(floor)
    }
}

/// Combinator methods for every trigger.
pub trait TriggerExt: Trigger + Sized {
    /// Fires when either fires.
    fn or<B: Trigger>(self, other: B) -> AnyOf<Self, B> {
        AnyOf(self, other)
    }
    /// Fires when both fire.
    fn and<B: Trigger>(self, other: B) -> AllOf<Self, B> {
        AllOf(self, other)
    }
}

impl<T: Trigger> TriggerExt for T {}
