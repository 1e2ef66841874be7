//! The event-triggered wrapper and its statistics.

use crate::{Error, Trigger, TriggerInput, TriggeredError};
use control_core::{Policy, Predictive, Signal};

/// What to apply between events.
///
/// ```
/// use event_trigger::{EventSettings, HoldPolicy, ReplayFallback};
/// // The literal reading (default), the plan replayed, and the decision held in shifted
/// // coordinates (needs a policy that separates its decision, like dual_loop's InnerNmpc).
/// let literal = EventSettings::default();
/// assert_eq!(literal.hold, HoldPolicy::HoldLast);
/// let replay = EventSettings {
///     hold: HoldPolicy::ReplaySequence { fallback: ReplayFallback::ForceSolve },
///     ..Default::default()
/// };
/// let dtau = EventSettings { hold: HoldPolicy::HoldDecision, ..Default::default() };
/// assert!(dtau.hold.holds_decision() && !replay.hold.holds_decision());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum HoldPolicy {
    /// Zero-order hold of the last applied output ("maintain the previous optimal
    /// solution" read as: keep applying its first element).
    #[default]
    HoldLast,
    /// Apply the stored optimal sequence step by step (the other reading of Algorithm 1).
    ReplaySequence {
        /// What to do when the stored sequence runs out.
        fallback: ReplayFallback,
    },
    /// Hold the optimiser's *decision* (the first planned one) in shifted coordinates and
    /// recompute the model term every sample from the current reference: for the paper's
    /// inner NMPC, tau(k) = tau_ff(nu_d(k)) + dtau*_0 (docs/reproduction.md, reading (c)).
    /// Needs a policy that separates them ([`Predictive::separates_decision`]).
    HoldDecision,
    /// Replay the planned decisions step by step in shifted coordinates (as
    /// [`HoldPolicy::HoldDecision`], with dtau*_s at s samples after the solve).
    ReplayDecision {
        /// What to do when the stored sequence runs out.
        fallback: ReplayFallback,
    },
}

impl HoldPolicy {
    /// Whether the policy holds decisions in shifted coordinates.
    ///
    /// ```
    /// use event_trigger::{HoldPolicy, ReplayFallback};
    /// assert!(HoldPolicy::HoldDecision.holds_decision());
    /// assert!(!HoldPolicy::HoldLast.holds_decision());
    /// assert!(HoldPolicy::ReplayDecision { fallback: ReplayFallback::ForceSolve }.holds_decision());
    /// ```
    pub fn holds_decision(self) -> bool {
        matches!(self, Self::HoldDecision | Self::ReplayDecision { .. })
    }
}

/// What [`HoldPolicy::ReplaySequence`] does after the last stored element.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ReplayFallback {
    /// Keep applying the sequence's last element.
    #[default]
    HoldLastElement,
    /// Solve again, whatever the trigger says.
    ForceSolve,
}

/// Settings of [`EventTriggered`].
///
/// ```
/// use event_trigger::{EventSettings, HoldPolicy};
/// // Hold the optimiser's decision between events, and solve at least every 10 samples.
/// let settings = EventSettings { hold: HoldPolicy::HoldDecision, max_inter_event: Some(10), ..Default::default() };
/// assert!(settings.validate().is_ok());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EventSettings {
    /// Between events. Default [`HoldPolicy::HoldLast`] (the literal reading of "maintain
    /// the previous optimal solution").
    pub hold: HoldPolicy,
    /// Force a solve when this many samples have passed since the last one (None = never).
    /// Default `None` (the paper has no such limit).
    pub max_inter_event: Option<usize>,
    /// Keep the per-sample history in [`TriggerStats::events`] and
    /// [`TriggerStats::inter_event_times`] (default). It grows by one entry per sample, so
    /// a controller that runs indefinitely onboard switches it off: the counters are kept
    /// either way, and the step then never allocates. Default true.
    pub record_history: bool,
}

impl Default for EventSettings {
    fn default() -> Self {
        Self {
            hold: HoldPolicy::default(),
            max_inter_event: None,
            record_history: true,
        }
    }
}

impl EventSettings {
    /// Checks the settings.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] for a zero maximum inter-event time.
    ///
    /// ```
    /// use event_trigger::EventSettings;
    /// assert!(EventSettings::default().validate().is_ok());
    /// assert!(EventSettings { max_inter_event: Some(0), ..Default::default() }.validate().is_err());
    /// ```
    pub fn validate(&self) -> Result<(), Error> {
        if self.max_inter_event == Some(0) {
            return Err(Error::InvalidSetting {
                name: "max_inter_event",
                value: 0.0,
                reason: "must be at least 1 sample (None for no limit)",
            });
        }
        Ok(())
    }
}

/// Why a sample solved.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SolveReason {
    /// First sample (nothing stored yet).
    First,
    /// The trigger fired.
    Triggered,
    /// The maximum inter-event time was reached.
    MaxInterEvent,
    /// The replayed sequence ran out with [`ReplayFallback::ForceSolve`].
    SequenceExhausted,
}

/// Per-run trigger statistics (the paper's iteration counter and Figs. 16, 21, 26, 29).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TriggerStats {
    /// Samples seen.
    pub samples: usize,
    /// Solves (the paper's "iteration counter").
    pub solves: usize,
    /// Solves forced by the maximum inter-event time or an exhausted sequence.
    pub forced: usize,
    /// Per sample: whether it solved.
    pub events: Vec<bool>,
    /// Samples between consecutive solves (one entry per solve after the first).
    pub inter_event_times: Vec<usize>,
    last_solve: Option<usize>,
}

impl TriggerStats {
    fn record(&mut self, solved: Option<SolveReason>, history: bool) {
        let k = self.samples;
        self.samples += 1;
        if history {
            self.events.push(solved.is_some());
        }
        if let Some(reason) = solved {
            self.solves += 1;
            if matches!(
                reason,
                SolveReason::MaxInterEvent | SolveReason::SequenceExhausted
            ) {
                self.forced += 1;
            }
            if let Some(prev) = self.last_solve
                && history
            {
                self.inter_event_times.push(k - prev);
            }
            self.last_solve = Some(k);
        }
    }

    /// Samples that held instead of solving.
    ///
    /// ```
    /// # use control_core::{Policy, Predictive};
    /// # use event_trigger::{EventSettings, EventTriggered, Periodic};
    /// # struct Planner(Vec<f64>); // plans [10, 11, 12] whenever asked
    /// # impl Policy for Planner {
    /// #     type Obs = [f64; 1]; type Ref = [f64; 1]; type Out = f64; type Error = std::convert::Infallible;
    /// #     fn act(&mut self, _y: &[f64; 1], _r: &[f64; 1]) -> Result<f64, Self::Error> {
    /// #         self.0 = vec![10.0, 11.0, 12.0];
    /// #         Ok(10.0)
    /// #     }
    /// # }
    /// # impl Predictive for Planner {
    /// #     fn planned_outputs(&self) -> &[f64] { &self.0 }
    /// #     fn planned_state(&self, _i: usize) -> Option<&[f64]> { None }
    /// # }
    /// # let mut etc = EventTriggered::new(Planner(vec![]), Periodic::new(3)?, EventSettings::default())?;
    /// for _ in 0..6 {
    ///     etc.act(&[0.0], &[0.0])?;                   // solves at samples 0 and 3
    /// }
    /// assert_eq!((etc.stats().solves, etc.stats().holds()), (2, 4));
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn holds(&self) -> usize {
        self.samples - self.solves
    }

    /// Fraction of samples that solved.
    ///
    /// ```
    /// # use control_core::{Policy, Predictive};
    /// # use event_trigger::{EventSettings, EventTriggered, Periodic};
    /// # struct Planner(Vec<f64>); // plans [10, 11, 12] whenever asked
    /// # impl Policy for Planner {
    /// #     type Obs = [f64; 1]; type Ref = [f64; 1]; type Out = f64; type Error = std::convert::Infallible;
    /// #     fn act(&mut self, _y: &[f64; 1], _r: &[f64; 1]) -> Result<f64, Self::Error> {
    /// #         self.0 = vec![10.0, 11.0, 12.0];
    /// #         Ok(10.0)
    /// #     }
    /// # }
    /// # impl Predictive for Planner {
    /// #     fn planned_outputs(&self) -> &[f64] { &self.0 }
    /// #     fn planned_state(&self, _i: usize) -> Option<&[f64]> { None }
    /// # }
    /// # let mut etc = EventTriggered::new(Planner(vec![]), Periodic::new(3)?, EventSettings::default())?;
    /// for _ in 0..9 {
    ///     etc.act(&[0.0], &[0.0])?;
    /// }
    /// assert!((etc.stats().solve_ratio() - 1.0 / 3.0).abs() < 1e-12); // one in three
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn solve_ratio(&self) -> f64 {
        if self.samples == 0 {
            0.0
        } else {
            self.solves as f64 / self.samples as f64
        }
    }

    /// Mean inter-event time in samples (0 with fewer than two solves).
    ///
    /// ```
    /// # use control_core::{Policy, Predictive};
    /// # use event_trigger::{EventSettings, EventTriggered, Periodic};
    /// # struct Planner(Vec<f64>); // plans [10, 11, 12] whenever asked
    /// # impl Policy for Planner {
    /// #     type Obs = [f64; 1]; type Ref = [f64; 1]; type Out = f64; type Error = std::convert::Infallible;
    /// #     fn act(&mut self, _y: &[f64; 1], _r: &[f64; 1]) -> Result<f64, Self::Error> {
    /// #         self.0 = vec![10.0, 11.0, 12.0];
    /// #         Ok(10.0)
    /// #     }
    /// # }
    /// # impl Predictive for Planner {
    /// #     fn planned_outputs(&self) -> &[f64] { &self.0 }
    /// #     fn planned_state(&self, _i: usize) -> Option<&[f64]> { None }
    /// # }
    /// # let mut etc = EventTriggered::new(Planner(vec![]), Periodic::new(3)?, EventSettings::default())?;
    /// assert_eq!(etc.stats().mean_inter_event(), 0.0);
    /// for _ in 0..9 {
    ///     etc.act(&[0.0], &[0.0])?;
    /// }
    /// assert_eq!(etc.stats().mean_inter_event(), 3.0);  // a solve every third sample
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn mean_inter_event(&self) -> f64 {
        if self.inter_event_times.is_empty() {
            0.0
        } else {
            self.inter_event_times.iter().sum::<usize>() as f64
                / self.inter_event_times.len() as f64
        }
    }

    /// The paper's inter-event plot series: per sample, the samples since the previous
    /// solve if it solved (0 for the first solve), else 0.
    ///
    /// ```
    /// use control_core::{Policy, Predictive};
    /// use event_trigger::{EventSettings, EventTriggered, Periodic};
    /// # struct Zero(Vec<f64>);
    /// # impl Policy for Zero {
    /// #     type Obs = [f64; 1]; type Ref = [f64; 1]; type Out = f64; type Error = String;
    /// #     fn act(&mut self, _y: &[f64; 1], _r: &[f64; 1]) -> Result<f64, String> { self.0 = vec![0.0; 4]; Ok(0.0) }
    /// # }
    /// # impl Predictive for Zero {
    /// #     fn planned_outputs(&self) -> &[f64] { &self.0 }
    /// #     fn planned_state(&self, _i: usize) -> Option<&[f64]> { None }
    /// # }
    /// // A policy solved every third sample over seven samples (solves at 0, 3, 6).
    /// let mut etc = EventTriggered::new(Zero(vec![]), Periodic::new(3)?, EventSettings::default())?;
    /// for _ in 0..7 {
    ///     etc.act(&[0.0], &[0.0]).unwrap();
    /// }
    /// let stats = etc.stats();
    /// assert_eq!(stats.interval_series(), [0, 0, 0, 3, 0, 0, 3]);
    /// assert_eq!((stats.solves, stats.holds()), (3, 4));
    /// assert_eq!(stats.mean_inter_event(), 3.0);
    /// assert!((stats.solve_ratio() - 3.0 / 7.0).abs() < 1e-15);
    /// # Ok::<(), event_trigger::Error>(())
    /// ```
    pub fn interval_series(&self) -> Vec<usize> {
        let mut out = Vec::with_capacity(self.events.len());
        let mut last: Option<usize> = None;
        for (k, e) in self.events.iter().enumerate() {
            if *e {
                out.push(last.map_or(0, |l| k - l));
                last = Some(k);
            } else {
                out.push(0);
            }
        }
        out
    }
}

/// Wraps a predictive policy so that it solves only when a [`Trigger`] fires (or a forced
/// condition holds), and holds or replays its last plan in between. It is itself a
/// [`Policy`] (and [`Predictive`]), so it composes with everything else.
///
/// The trigger sees `obs.signal()` as the measurement, `reference.signal()` as the desired
/// value, and the wrapped policy's predicted state for the current sample.
///
/// ```
/// use control_core::{Policy, Predictive};
/// use event_trigger::{EventSettings, EventTriggered, VelocityDeviation};
///
/// /// A "planner" that outputs the error and plans nothing more.
/// struct Echo(Vec<f64>);
/// impl Policy for Echo {
///     type Obs = [f64; 3];
///     type Ref = [f64; 3];
///     type Out = f64;
///     type Error = std::convert::Infallible;
///     fn act(&mut self, y: &[f64; 3], r: &[f64; 3]) -> Result<f64, Self::Error> {
///         self.0 = vec![r[0] - y[0]];
///         Ok(self.0[0])
///     }
/// }
/// impl Predictive for Echo {
///     fn planned_outputs(&self) -> &[f64] { &self.0 }
///     fn planned_state(&self, _i: usize) -> Option<&[f64]> { None }
/// }
/// let mut etc = EventTriggered::new(Echo(vec![]), VelocityDeviation::new(0.5).unwrap(), EventSettings::default()).unwrap();
/// assert_eq!(etc.act(&[0.1, 0.0, 0.0], &[0.0; 3]).unwrap(), -0.1); // first sample solves
/// assert_eq!(etc.act(&[0.2, 0.0, 0.0], &[0.0; 3]).unwrap(), -0.1); // held: deviation 0.2 < 0.5
/// assert_eq!(etc.act(&[0.9, 0.0, 0.0], &[0.0; 3]).unwrap(), -0.9); // fired
/// assert_eq!(etc.stats().solves, 2);
/// ```
#[derive(Debug, Clone)]
pub struct EventTriggered<P: Predictive, T> {
    inner: P,
    trigger: T,
    settings: EventSettings,
    since: usize,
    held: Option<P::Out>,
    last_reason: Option<SolveReason>,
    stats: TriggerStats,
}

impl<P, T> EventTriggered<P, T>
where
    P: Predictive,
    P::Out: Clone,
    T: Trigger,
{
    /// Wraps `inner` with `trigger`.
    ///
    /// # Errors
    /// Invalid settings.
    ///
    /// ```
    /// # use control_core::{Policy, Predictive};
    /// # use event_trigger::{EventSettings, EventTriggered, Periodic};
    /// # struct Planner(Vec<f64>); // plans [10, 11, 12] whenever asked
    /// # impl Policy for Planner {
    /// #     type Obs = [f64; 1]; type Ref = [f64; 1]; type Out = f64; type Error = std::convert::Infallible;
    /// #     fn act(&mut self, _y: &[f64; 1], _r: &[f64; 1]) -> Result<f64, Self::Error> {
    /// #         self.0 = vec![10.0, 11.0, 12.0];
    /// #         Ok(10.0)
    /// #     }
    /// # }
    /// # impl Predictive for Planner {
    /// #     fn planned_outputs(&self) -> &[f64] { &self.0 }
    /// #     fn planned_state(&self, _i: usize) -> Option<&[f64]> { None }
    /// # }
    /// let mut etc = EventTriggered::new(Planner(vec![]), Periodic::new(3)?, EventSettings::default())?;
    /// // Solve every third sample, hold the last output in between (the default hold).
    /// let outs: Vec<f64> = (0..4).map(|_| etc.act(&[0.0], &[0.0])).collect::<Result<_, _>>()?;
    /// assert_eq!(outs, vec![10.0; 4]);
    /// assert_eq!(etc.stats().solves, 2);                 // samples 0 and 3
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn new(inner: P, trigger: T, settings: EventSettings) -> Result<Self, Error> {
        settings.validate()?;
        if settings.hold.holds_decision() && !inner.separates_decision() {
            return Err(Error::InvalidSetting {
                name: "hold",
                value: 0.0,
                reason: "a decision hold needs a policy that separates its decision from \
                         the recomputed model term (Predictive::decision_output)",
            });
        }
        Ok(Self {
            inner,
            trigger,
            settings,
            since: 0,
            held: None,
            last_reason: None,
            stats: TriggerStats::default(),
        })
    }

    /// The wrapped policy.
    ///
    /// ```
    /// # use control_core::{Policy, Predictive};
    /// # use event_trigger::{EventSettings, EventTriggered, Periodic};
    /// # struct Planner(Vec<f64>); // plans [10, 11, 12] whenever asked
    /// # impl Policy for Planner {
    /// #     type Obs = [f64; 1]; type Ref = [f64; 1]; type Out = f64; type Error = std::convert::Infallible;
    /// #     fn act(&mut self, _y: &[f64; 1], _r: &[f64; 1]) -> Result<f64, Self::Error> {
    /// #         self.0 = vec![10.0, 11.0, 12.0];
    /// #         Ok(10.0)
    /// #     }
    /// # }
    /// # impl Predictive for Planner {
    /// #     fn planned_outputs(&self) -> &[f64] { &self.0 }
    /// #     fn planned_state(&self, _i: usize) -> Option<&[f64]> { None }
    /// # }
    /// # let mut etc = EventTriggered::new(Planner(vec![]), Periodic::new(3)?, EventSettings::default())?;
    /// assert!(etc.inner().0.is_empty());               // nothing planned before the first act
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn inner(&self) -> &P {
        &self.inner
    }

    /// The wrapped policy, mutably (e.g. to move a model's operating point).
    ///
    /// ```
    /// # use control_core::{Policy, Predictive};
    /// # use event_trigger::{EventSettings, EventTriggered, Periodic};
    /// # struct Planner(Vec<f64>); // plans [10, 11, 12] whenever asked
    /// # impl Policy for Planner {
    /// #     type Obs = [f64; 1]; type Ref = [f64; 1]; type Out = f64; type Error = std::convert::Infallible;
    /// #     fn act(&mut self, _y: &[f64; 1], _r: &[f64; 1]) -> Result<f64, Self::Error> {
    /// #         self.0 = vec![10.0, 11.0, 12.0];
    /// #         Ok(10.0)
    /// #     }
    /// # }
    /// # impl Predictive for Planner {
    /// #     fn planned_outputs(&self) -> &[f64] { &self.0 }
    /// #     fn planned_state(&self, _i: usize) -> Option<&[f64]> { None }
    /// # }
    /// # let mut etc = EventTriggered::new(Planner(vec![]), Periodic::new(3)?, EventSettings::default())?;
    /// etc.inner_mut().0 = vec![5.0];                  // reach into the wrapped controller
    /// assert_eq!(etc.inner().0, vec![5.0]);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn inner_mut(&mut self) -> &mut P {
        &mut self.inner
    }

    /// The trigger.
    ///
    /// ```
    /// # use control_core::{Policy, Predictive};
    /// # use event_trigger::{EventSettings, EventTriggered, Periodic};
    /// # struct Planner(Vec<f64>); // plans [10, 11, 12] whenever asked
    /// # impl Policy for Planner {
    /// #     type Obs = [f64; 1]; type Ref = [f64; 1]; type Out = f64; type Error = std::convert::Infallible;
    /// #     fn act(&mut self, _y: &[f64; 1], _r: &[f64; 1]) -> Result<f64, Self::Error> {
    /// #         self.0 = vec![10.0, 11.0, 12.0];
    /// #         Ok(10.0)
    /// #     }
    /// # }
    /// # impl Predictive for Planner {
    /// #     fn planned_outputs(&self) -> &[f64] { &self.0 }
    /// #     fn planned_state(&self, _i: usize) -> Option<&[f64]> { None }
    /// # }
    /// # let mut etc = EventTriggered::new(Planner(vec![]), Periodic::new(3)?, EventSettings::default())?;
    /// assert_eq!(etc.trigger().period(), 3);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn trigger(&self) -> &T {
        &self.trigger
    }

    /// The trigger, to adjust between samples (e.g. its measurement floor,
    /// [`crate::Trigger::set_measurement_floor`], from an estimator's covariance).
    ///
    /// ```
    /// # use control_core::{Policy, Predictive};
    /// # use event_trigger::{EventSettings, EventTriggered, Trigger, VelocityDeviation};
    /// # struct Planner(Vec<f64>);
    /// # impl Policy for Planner {
    /// #     type Obs = [f64; 3]; type Ref = [f64; 3]; type Out = f64; type Error = std::convert::Infallible;
    /// #     fn act(&mut self, _y: &[f64; 3], _r: &[f64; 3]) -> Result<f64, Self::Error> { Ok(0.0) }
    /// # }
    /// # impl Predictive for Planner {
    /// #     fn planned_outputs(&self) -> &[f64] { &self.0 }
    /// #     fn planned_state(&self, _i: usize) -> Option<&[f64]> { None }
    /// # }
    /// let mut etc = EventTriggered::new(Planner(vec![]), VelocityDeviation::new(0.01)?, EventSettings::default())?;
    /// etc.trigger_mut().set_measurement_floor(&[0.02, 0.02, 0.01])?;
    /// assert!((etc.trigger().threshold() - 0.03).abs() < 1e-12);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn trigger_mut(&mut self) -> &mut T {
        &mut self.trigger
    }

    /// Statistics so far.
    ///
    /// ```
    /// # use control_core::{Policy, Predictive};
    /// # use event_trigger::{EventSettings, EventTriggered, Periodic};
    /// # struct Planner(Vec<f64>); // plans [10, 11, 12] whenever asked
    /// # impl Policy for Planner {
    /// #     type Obs = [f64; 1]; type Ref = [f64; 1]; type Out = f64; type Error = std::convert::Infallible;
    /// #     fn act(&mut self, _y: &[f64; 1], _r: &[f64; 1]) -> Result<f64, Self::Error> {
    /// #         self.0 = vec![10.0, 11.0, 12.0];
    /// #         Ok(10.0)
    /// #     }
    /// # }
    /// # impl Predictive for Planner {
    /// #     fn planned_outputs(&self) -> &[f64] { &self.0 }
    /// #     fn planned_state(&self, _i: usize) -> Option<&[f64]> { None }
    /// # }
    /// # let mut etc = EventTriggered::new(Planner(vec![]), Periodic::new(3)?, EventSettings::default())?;
    /// etc.act(&[0.0], &[0.0])?;
    /// etc.act(&[0.0], &[0.0])?;
    /// let s = etc.stats();
    /// assert_eq!((s.samples, s.solves, s.forced), (2, 1, 0));
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn stats(&self) -> &TriggerStats {
        &self.stats
    }

    /// Why the last sample solved (None if it held).
    ///
    /// ```
    /// # use control_core::{Policy, Predictive};
    /// # use event_trigger::{EventSettings, EventTriggered, Periodic};
    /// # struct Planner(Vec<f64>); // plans [10, 11, 12] whenever asked
    /// # impl Policy for Planner {
    /// #     type Obs = [f64; 1]; type Ref = [f64; 1]; type Out = f64; type Error = std::convert::Infallible;
    /// #     fn act(&mut self, _y: &[f64; 1], _r: &[f64; 1]) -> Result<f64, Self::Error> {
    /// #         self.0 = vec![10.0, 11.0, 12.0];
    /// #         Ok(10.0)
    /// #     }
    /// # }
    /// # impl Predictive for Planner {
    /// #     fn planned_outputs(&self) -> &[f64] { &self.0 }
    /// #     fn planned_state(&self, _i: usize) -> Option<&[f64]> { None }
    /// # }
    /// # let mut etc = EventTriggered::new(Planner(vec![]), Periodic::new(3)?, EventSettings::default())?;
    /// use event_trigger::SolveReason;
    /// etc.act(&[0.0], &[0.0])?;
    /// assert_eq!(etc.last_reason(), Some(SolveReason::First)); // the first sample always solves
    /// etc.act(&[0.0], &[0.0])?;
    /// assert_eq!(etc.last_reason(), None);                     // held
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn last_reason(&self) -> Option<SolveReason> {
        self.last_reason
    }

    /// Samples since the last solve (0 on a solving sample).
    ///
    /// ```
    /// # use control_core::{Policy, Predictive};
    /// # use event_trigger::{EventSettings, EventTriggered, Periodic};
    /// # struct Planner(Vec<f64>); // plans [10, 11, 12] whenever asked
    /// # impl Policy for Planner {
    /// #     type Obs = [f64; 1]; type Ref = [f64; 1]; type Out = f64; type Error = std::convert::Infallible;
    /// #     fn act(&mut self, _y: &[f64; 1], _r: &[f64; 1]) -> Result<f64, Self::Error> {
    /// #         self.0 = vec![10.0, 11.0, 12.0];
    /// #         Ok(10.0)
    /// #     }
    /// # }
    /// # impl Predictive for Planner {
    /// #     fn planned_outputs(&self) -> &[f64] { &self.0 }
    /// #     fn planned_state(&self, _i: usize) -> Option<&[f64]> { None }
    /// # }
    /// # let mut etc = EventTriggered::new(Planner(vec![]), Periodic::new(3)?, EventSettings::default())?;
    /// etc.act(&[0.0], &[0.0])?;
    /// assert_eq!(etc.samples_since_solve(), 0);
    /// etc.act(&[0.0], &[0.0])?;
    /// etc.act(&[0.0], &[0.0])?;
    /// assert_eq!(etc.samples_since_solve(), 2);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn samples_since_solve(&self) -> usize {
        self.since
    }

    /// The output held or replayed at offset `s` after the last solve, if any.
    fn hold_output(
        &mut self,
        s: usize,
        obs: &P::Obs,
        reference: &P::Ref,
    ) -> Result<Option<P::Out>, TriggeredError<P::Error>> {
        let plan_len = self.inner.planned_outputs().len();
        // Which planned element applies: None = the sequence ran out and must be re-solved.
        let replay_index = |fallback: ReplayFallback| match (s < plan_len, fallback) {
            (true, _) => Some(s),
            (false, ReplayFallback::HoldLastElement) => Some(plan_len.saturating_sub(1)),
            (false, ReplayFallback::ForceSolve) => None,
        };
        Ok(match self.settings.hold {
            HoldPolicy::HoldLast => self.held.clone(),
            HoldPolicy::ReplaySequence { fallback } => match replay_index(fallback) {
                Some(i) => self
                    .inner
                    .planned_outputs()
                    .get(i)
                    .cloned()
                    .or_else(|| self.held.clone()),
                None => None,
            },
            HoldPolicy::HoldDecision => self.decision(obs, reference, 0)?,
            HoldPolicy::ReplayDecision { fallback } => match replay_index(fallback) {
                Some(i) => self.decision(obs, reference, i)?,
                None => None,
            },
        })
    }

    fn decision(
        &mut self,
        obs: &P::Obs,
        reference: &P::Ref,
        i: usize,
    ) -> Result<Option<P::Out>, TriggeredError<P::Error>> {
        self.inner
            .decision_output(obs, reference, i)
            .transpose()
            .map_err(TriggeredError::Inner)
    }
}

impl<P, T> Policy for EventTriggered<P, T>
where
    P: Predictive,
    P::Obs: Signal,
    P::Ref: Signal,
    P::Out: Clone,
    T: Trigger,
{
    type Obs = P::Obs;
    type Ref = P::Ref;
    type Out = P::Out;
    type Error = TriggeredError<P::Error>;

    fn act(&mut self, obs: &P::Obs, reference: &P::Ref) -> Result<P::Out, Self::Error> {
        let s = self.since + 1;
        let candidate = if self.held.is_some() {
            self.hold_output(s, obs, reference)?
        } else {
            None
        };
        let reason = if self.held.is_none() {
            Some(SolveReason::First)
        } else if self.settings.max_inter_event.is_some_and(|m| s >= m) {
            Some(SolveReason::MaxInterEvent)
        } else if candidate.is_none() {
            Some(SolveReason::SequenceExhausted)
        } else {
            let input = TriggerInput {
                measured: obs.signal(),
                desired: reference.signal(),
                predicted: self.inner.planned_state(s),
                samples_since_solve: s,
            };
            self.trigger.fire(&input)?.then_some(SolveReason::Triggered)
        };
        let (out, reason) = match (reason, candidate) {
            (None, Some(u)) => {
                self.since = s;
                (u, None)
            }
            (reason, _) => {
                if self.held.is_some() {
                    // s samples have passed since the plan was made (held or replayed in
                    // between): a warm-started policy shifts its plan by as many.
                    self.inner.resume_after(s);
                }
                let u = self
                    .inner
                    .act(obs, reference)
                    .map_err(TriggeredError::Inner)?;
                self.since = 0;
                self.held = Some(u.clone());
                (u, Some(reason.unwrap_or(SolveReason::SequenceExhausted)))
            }
        };
        self.last_reason = reason;
        self.stats.record(reason, self.settings.record_history);
        Ok(out)
    }

    fn reset(&mut self) {
        self.inner.reset();
        self.trigger.reset();
        self.since = 0;
        self.held = None;
        self.last_reason = None;
        self.stats = TriggerStats::default();
    }
}

impl<P, T> Predictive for EventTriggered<P, T>
where
    P: Predictive,
    P::Obs: Signal,
    P::Ref: Signal,
    P::Out: Clone,
    T: Trigger,
{
    fn planned_outputs(&self) -> &[P::Out] {
        self.inner.planned_outputs()
    }
    fn planned_state(&self, i: usize) -> Option<&[f64]> {
        self.inner.planned_state(i)
    }
}
