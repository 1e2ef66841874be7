//! # event-trigger
//!
//! Event-triggered control as a layer around any predictive controller: the controller
//! solves only when a trigger fires and its stored solution is held or replayed in between
//! (the paper's Algorithm 1, Sec. 3.2.2).
//!
//! Part of rov-control, built around the paper "Optimized Trajectory Tracking for ROVs
//! Using DNN + ENMPC Strategy" (equation, table and figure numbers below are the paper's;
//! the project's copy of the paper carries no author list, venue or year, so it is cited
//! by title). How the project reads the paper where it is silent or inconsistent is
//! `docs/reproduction.md` in the repository.
//!
//! - [`Trigger`] rules: [`VelocityDeviation`] (the paper's eq. 35-36), [`PredictionDeviation`]
//!   (the position rule of the paper's ref. 28), [`Periodic`], [`Always`], and the
//!   combinators [`AnyOf`] / [`AllOf`] (via [`TriggerExt::or`] / [`TriggerExt::and`]).
//! - [`EventTriggered`]: wraps any [`control_core::Predictive`] policy and is itself a
//!   [`control_core::Policy`]; [`HoldPolicy::HoldLast`] or [`HoldPolicy::ReplaySequence`]
//!   between events (both readings of "maintain the previous optimal solution"), an
//!   optional maximum inter-event time.
//! - [`TriggerStats`]: solves (the paper's iteration counter), the event series and
//!   inter-event times (Figs. 16, 21, 26, 29).
//!
//! Why a layer: the trigger never needs to know which controller it wraps, and the
//! controller never needs to know it is event-triggered.
//!
//! ## Example
//! ```
//! use control_core::{Policy, Predictive};
//! use event_trigger::{EventSettings, EventTriggered, HoldPolicy, Periodic, ReplayFallback};
//!
//! /// Plans the sequence [10, 11, 12] every time it is asked.
//! struct Planner(Vec<f64>, usize);
//! impl Policy for Planner {
//!     type Obs = [f64; 1];
//!     type Ref = [f64; 1];
//!     type Out = f64;
//!     type Error = std::convert::Infallible;
//!     fn act(&mut self, _y: &[f64; 1], _r: &[f64; 1]) -> Result<f64, Self::Error> {
//!         self.1 += 1;
//!         self.0 = vec![10.0, 11.0, 12.0];
//!         Ok(10.0)
//!     }
//! }
//! impl Predictive for Planner {
//!     fn planned_outputs(&self) -> &[f64] { &self.0 }
//!     fn planned_state(&self, _i: usize) -> Option<&[f64]> { None }
//! }
//! let settings = EventSettings {
//!     hold: HoldPolicy::ReplaySequence { fallback: ReplayFallback::ForceSolve },
//!     max_inter_event: None,
//!     ..Default::default()
//! };
//! let mut etc = EventTriggered::new(Planner(vec![], 0), Periodic::new(100).unwrap(), settings).unwrap();
//! let outs: Vec<f64> = (0..5).map(|_| etc.act(&[0.0], &[0.0]).unwrap()).collect();
//! assert_eq!(outs, vec![10.0, 11.0, 12.0, 10.0, 11.0]); // replayed, then re-solved when exhausted
//! assert_eq!(etc.stats().solves, 2);
//! ```
#![forbid(unsafe_code)]
#![cfg_attr(docsrs, feature(doc_cfg))]

mod error;
mod triggers;
mod wrapper;

pub use error::{Error, TriggeredError};
pub use triggers::{
    AllOf, Always, AnyOf, Periodic, PredictionDeviation, Trigger, TriggerExt, TriggerInput,
    VelocityDeviation,
};
pub use wrapper::{
    EventSettings, EventTriggered, HoldPolicy, ReplayFallback, SolveReason, TriggerStats,
};

/// The README's examples, compiled and run as doctests (so the crate page on crates.io
/// never shows a snippet that does not build).
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
