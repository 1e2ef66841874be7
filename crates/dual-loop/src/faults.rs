//! Fault handling and fault injection: a fallback chain around any predictive controller,
//! seeded solver-failure injection, a hold-last-valid measurement guard and a burst
//! disturbance. All are opt-in layers; nothing here changes a run unless it is used.

use crate::Disturbance;
use control_core::rng::SplitMix64;
use control_core::{Policy, Predictive};
use nalgebra::SVector;

/// A last-resort input when a controller fails and no stored plan remains (e.g. the
/// terminal feedback K e clipped to the input polytope).
pub trait SafeInput<P: Policy> {
    /// The safe output for this observation and reference.
    fn safe(&mut self, obs: &P::Obs, reference: &P::Ref) -> P::Out;
}

impl<P: Policy, F: FnMut(&P::Obs, &P::Ref) -> P::Out> SafeInput<P> for F {
    fn safe(&mut self, obs: &P::Obs, reference: &P::Ref) -> P::Out {
        self(obs, reference)
    }
}

/// Counters of [`Fallback`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FallbackStats {
    /// Calls.
    pub calls: usize,
    /// Calls whose solve failed.
    pub failures: usize,
    /// Failures covered by the previous plan's next input.
    pub used_previous_plan: usize,
    /// Failures covered by the safe input.
    pub used_safe_input: usize,
}

/// The fallback chain around a predictive controller. A controller that returns `Ok` has
/// already chosen its best usable iterate (the NMPC returns its best iterate on a time or
/// iteration limit, with a status saying so); on `Err`:
/// 1. the next input of the previous plan, if it has one left;
/// 2. else the [`SafeInput`].
///
/// Both are counted in [`FallbackStats`]. The wrapper is itself [`Predictive`]; while it
/// replays, it reports the rest of the previous plan.
pub struct Fallback<P: Policy, S> {
    inner: P,
    safe: S,
    since: usize,
    stats: FallbackStats,
    last_failed: bool,
}

impl<P: Predictive, S: SafeInput<P>> Fallback<P, S>
where
    P::Out: Clone,
{
    /// Wraps `inner` with `safe` as the last resort.
    pub fn new(inner: P, safe: S) -> Self {
        Self {
            inner,
            safe,
            since: 0,
            stats: FallbackStats::default(),
            last_failed: false,
        }
    }

    /// The wrapped controller.
    pub fn inner(&self) -> &P {
        &self.inner
    }

    /// The wrapped controller, mutably.
    pub fn inner_mut(&mut self) -> &mut P {
        &mut self.inner
    }

    /// Counters so far.
    pub fn stats(&self) -> &FallbackStats {
        &self.stats
    }

    /// Whether the last call fell back.
    pub fn last_failed(&self) -> bool {
        self.last_failed
    }
}

impl<P: Predictive, S: SafeInput<P>> Policy for Fallback<P, S>
where
    P::Out: Clone,
{
    type Obs = P::Obs;
    type Ref = P::Ref;
    type Out = P::Out;
    type Error = core::convert::Infallible;

    fn act(&mut self, obs: &P::Obs, reference: &P::Ref) -> Result<P::Out, Self::Error> {
        self.stats.calls += 1;
        match self.inner.act(obs, reference) {
            Ok(u) => {
                self.since = 0;
                self.last_failed = false;
                Ok(u)
            }
            Err(_) => {
                self.stats.failures += 1;
                self.last_failed = true;
                self.since += 1;
                if let Some(u) = self.inner.planned_outputs().get(self.since) {
                    self.stats.used_previous_plan += 1;
                    Ok(u.clone())
                } else {
                    self.stats.used_safe_input += 1;
                    Ok(self.safe.safe(obs, reference))
                }
            }
        }
    }

    fn reset(&mut self) {
        self.inner.reset();
        self.since = 0;
        self.stats = FallbackStats::default();
        self.last_failed = false;
    }
}

impl<P: Predictive, S: SafeInput<P>> Predictive for Fallback<P, S>
where
    P::Out: Clone,
{
    fn planned_outputs(&self) -> &[P::Out] {
        let plan = self.inner.planned_outputs();
        &plan[self.since.min(plan.len())..]
    }
    fn planned_state(&self, i: usize) -> Option<&[f64]> {
        self.inner.planned_state(self.since + i)
    }
    fn separates_decision(&self) -> bool {
        self.inner.separates_decision()
    }
    /// The inner policy's decision output (shifted past the replayed part of its plan),
    /// or the safe input if recomputing its model term fails.
    fn decision_output(
        &mut self,
        obs: &P::Obs,
        reference: &P::Ref,
        i: usize,
    ) -> Option<Result<P::Out, Self::Error>> {
        match self.inner.decision_output(obs, reference, self.since + i)? {
            Ok(u) => Some(Ok(u)),
            Err(_) => Some(Ok(self.safe.safe(obs, reference))),
        }
    }
    fn resume_after(&mut self, samples: usize) {
        self.inner.resume_after(samples);
    }
}

/// Injects solver failures: on a seeded fraction of calls it returns an error instead of
/// calling the wrapped controller (whose stored plan therefore stays the previous one, as
/// after a real failed solve).
///
/// ```
/// use dual_loop::faults::InjectFailures;
/// use dual_loop::{DualLoopDesign, DualLoopSettings, Helix, Outer, PathMission};
/// use rov_alloc::ThrusterLayout;
/// use rov_model::Rov5Dof;
/// let design = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), DualLoopSettings::paper())?;
/// let mission = PathMission::builder("eq40", Rov5Dof::paper(), Helix::eq40()).sample_time(0.5).samples(20).build()?;
/// // 20 % of the loop's solves fail (seeded): each failed sample holds the last command.
/// let mut flaky = InjectFailures::new(design.nmpc_loop(Outer::Lmpc)?, 0.2, 5);
/// let trace = design.simulation(&mission, &mut flaky)?.run()?;
/// assert!(!trace.failures.is_empty() && trace.failures.len() < 20);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub struct InjectFailures<P> {
    inner: P,
    rate: f64,
    rng: SplitMix64,
    injected: usize,
}

impl<P> InjectFailures<P> {
    /// Fails a fraction `rate` (clamped to [0, 1]) of the calls, drawn from `seed`.
    pub fn new(inner: P, rate: f64, seed: u64) -> Self {
        Self {
            inner,
            rate: if rate.is_nan() {
                0.0
            } else {
                rate.clamp(0.0, 1.0)
            },
            rng: SplitMix64::new(seed),
            injected: 0,
        }
    }

    /// Failures injected so far.
    pub fn injected(&self) -> usize {
        self.injected
    }

    /// The wrapped controller.
    pub fn inner(&self) -> &P {
        &self.inner
    }

    /// The wrapped controller, mutable.
    pub fn inner_mut(&mut self) -> &mut P {
        &mut self.inner
    }
}

/// The error of an injected failure (or the wrapped controller's).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InjectedError<E> {
    /// A failure injected by [`InjectFailures`].
    #[error("injected solver failure")]
    Injected,
    /// The controller's own error.
    #[error(transparent)]
    Inner(E),
}

impl<P: Policy> Policy for InjectFailures<P> {
    type Obs = P::Obs;
    type Ref = P::Ref;
    type Out = P::Out;
    type Error = InjectedError<P::Error>;

    fn act(&mut self, obs: &P::Obs, reference: &P::Ref) -> Result<P::Out, Self::Error> {
        if self.rng.uniform() < self.rate {
            self.injected += 1;
            return Err(InjectedError::Injected);
        }
        self.inner.act(obs, reference).map_err(InjectedError::Inner)
    }

    fn reset(&mut self) {
        self.inner.reset();
        self.injected = 0;
    }
}

impl<P: Predictive> Predictive for InjectFailures<P> {
    fn planned_outputs(&self) -> &[P::Out] {
        self.inner.planned_outputs()
    }
    fn planned_state(&self, i: usize) -> Option<&[f64]> {
        self.inner.planned_state(i)
    }
    fn separates_decision(&self) -> bool {
        self.inner.separates_decision()
    }
    fn decision_output(
        &mut self,
        obs: &P::Obs,
        reference: &P::Ref,
        i: usize,
    ) -> Option<Result<P::Out, Self::Error>> {
        self.inner
            .decision_output(obs, reference, i)
            .map(|r| r.map_err(InjectedError::Inner))
    }
    fn resume_after(&mut self, samples: usize) {
        self.inner.resume_after(samples);
    }
}

/// Replaces non-finite measurement components by the last valid value of that component
/// (0 before any), counting the replaced samples.
///
/// ```
/// use dual_loop::faults::HoldLastValid;
/// use nalgebra::Vector2;
/// let mut hold = HoldLastValid::<2>::default();
/// let mut y = Vector2::new(1.0, 2.0);
/// assert!(!hold.filter(&mut y));                           // valid: kept, remembered
/// let mut y = Vector2::new(f64::NAN, 3.0);
/// assert!(hold.filter(&mut y));                            // a dropped component ...
/// assert_eq!(y, Vector2::new(1.0, 3.0));                   // ... takes its last valid value
/// assert_eq!(hold.replaced(), 1);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct HoldLastValid<const N: usize> {
    last: SVector<f64, N>,
    replaced: usize,
}

impl<const N: usize> Default for HoldLastValid<N> {
    fn default() -> Self {
        Self {
            last: SVector::zeros(),
            replaced: 0,
        }
    }
}

impl<const N: usize> HoldLastValid<N> {
    /// Filters one measurement in place; returns whether anything was replaced.
    pub fn filter(&mut self, x: &mut SVector<f64, N>) -> bool {
        let mut any = false;
        for i in 0..N {
            if x[i].is_finite() {
                self.last[i] = x[i];
            } else {
                x[i] = self.last[i];
                any = true;
            }
        }
        if any {
            self.replaced += 1;
        }
        any
    }

    /// Samples in which something was replaced.
    pub fn replaced(&self) -> usize {
        self.replaced
    }
}

/// Corrupts a seeded fraction of measurements: the selected components become NaN.
///
/// ```
/// use dual_loop::faults::MeasurementDropout;
/// use nalgebra::Vector3;
/// // Every sample drops component 2 (rate 1), seeded.
/// let mut drop = MeasurementDropout::new(1.0, &[2], 9);
/// let mut y = Vector3::new(1.0, 2.0, 3.0);
/// drop.apply(&mut y);
/// assert!(y[2].is_nan() && y[0] == 1.0);
/// assert_eq!(drop.dropped(), 1);
/// ```
#[derive(Debug, Clone)]
pub struct MeasurementDropout {
    rate: f64,
    components: Vec<usize>,
    rng: SplitMix64,
    dropped: usize,
}

impl MeasurementDropout {
    /// Drops `components` on a fraction `rate` of the samples.
    pub fn new(rate: f64, components: &[usize], seed: u64) -> Self {
        Self {
            rate: if rate.is_nan() {
                0.0
            } else {
                rate.clamp(0.0, 1.0)
            },
            components: components.to_vec(),
            rng: SplitMix64::new(seed),
            dropped: 0,
        }
    }

    /// Applies the dropout to one measurement.
    pub fn apply<const N: usize>(&mut self, x: &mut SVector<f64, N>) {
        if self.rng.uniform() < self.rate {
            self.dropped += 1;
            for &i in &self.components {
                if i < N {
                    x[i] = f64::NAN;
                }
            }
        }
    }

    /// Samples dropped so far.
    pub fn dropped(&self) -> usize {
        self.dropped
    }
}

/// A constant force burst on [start, end) seconds, added to any other disturbance.
///
/// ```
/// use dual_loop::faults::BurstDisturbance;
/// use dual_loop::{Disturbance, NoDisturbance};
/// use nalgebra::Vector5;
/// // A 500 N sway push from 20 s to 25 s on top of still water.
/// let mut push = BurstDisturbance { base: NoDisturbance, start: 20.0, end: 25.0, force: Vector5::new(0.0, 500.0, 0.0, 0.0, 0.0), active_samples: 0 };
/// assert_eq!(push.at(0, 10.0)[1], 0.0);
/// assert_eq!(push.at(42, 21.0)[1], 500.0);
/// assert_eq!(push.active_samples, 1);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct BurstDisturbance<const NU: usize, D> {
    /// The underlying disturbance.
    pub base: D,
    /// Burst start, s.
    pub start: f64,
    /// Burst end, s.
    pub end: f64,
    /// Burst force.
    pub force: SVector<f64, NU>,
    /// Samples with the burst active.
    pub active_samples: usize,
}

impl<const NU: usize, D: Disturbance<NU>> Disturbance<NU> for BurstDisturbance<NU, D> {
    fn at(&mut self, k: usize, t: f64) -> SVector<f64, NU> {
        let mut d = self.base.at(k, t);
        if t >= self.start && t < self.end {
            self.active_samples += 1;
            d += self.force;
        }
        d
    }
}
