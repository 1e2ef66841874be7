//! # dual-loop
//!
//! The paper's DNN + ENMPC dual loop for **any** vehicle in Fossen's form, wired by the
//! library, and the cascade composition and closed-loop simulator it is built from.
//!
//! ```
//! use dual_loop::{DualLoopDesign, DualLoopSettings, Helix, Outer, PathMission};
//! use rov_alloc::ThrusterLayout;
//! use rov_model::{OceanCurrent, Rov5Dof};
//! use nalgebra::Vector5;
//! // Vehicle + thrusters + settings -> every layer, the terminal set synthesised once.
//! let design = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), DualLoopSettings::paper())?;
//! let mission = PathMission::builder("eq40", Rov5Dof::paper(), Helix::eq40())
//!     .start(Vector5::new(-1.0, 7.0, 0.0, 0.0, 0.0))
//!     .sample_time(0.5)
//!     .samples(60)
//!     .build()?;
//! let result = design.run(&mission, &mut design.enmpc_loop(Outer::Lmpc)?)?;
//! assert!(result.final_error() < result.position_error[0]);
//! # Ok::<(), dual_loop::Error>(())
//! ```
//!
//! **The inner problem** (eq. 24-30, the dtau reading of docs/reproduction.md; rendered
//! with KaTeX on docs.rs): at each solve, about the desired velocity $`\nu_d`$ from the
//! outer loop and the measured pose $`\eta`$, with the velocity error $`e = \nu - \nu_d`$
//! and the feed-forward $`\tau_{ff}(\nu_d, \eta)`$ that holds $`\nu_d`$,
//! ```math
//! \min_{\Delta\tau_0, \dots, \Delta\tau_{N-1}} \sum_{k=0}^{N-1} \left( e_k^\top Q e_k + \Delta\tau_k^\top R \Delta\tau_k \right) + e_N^\top P e_N
//! ```
//! ```math
//! \text{s.t.} \quad e_{k+1} = F(e_k, \Delta\tau_k), \qquad \tau_{ff} + \Delta\tau_k \in \mathcal{T} = \lbrace B f : f_{\min} \le f \le f_{\max} \rbrace, \qquad e_N^\top P e_N \le \alpha
//! ```
//! and the force applied is $`\tau = \tau_{ff} + \Delta\tau_0`$; F is one RK4 step of the
//! error dynamics, and Q, R, P, alpha come from one Theorem-1 terminal set
//! ([`mpc_core::TerminalSet`]). The event trigger solves only when
//! $`\lVert (u, v, w) - (u_d, v_d, w_d) \rVert_2 \ge \sigma`$ (eq. 35-36).
//!
//! Part of rov-control, built around the paper "Optimized Trajectory Tracking for ROVs
//! Using DNN + ENMPC Strategy" (equation, table and figure numbers below are the paper's;
//! the project's copy of the paper carries no author list, venue or year, so it is cited
//! by title). How the project reads the paper where it is silent or inconsistent is
//! `docs/reproduction.md` in the repository.
//!
//! - [`vehicle`]: [`DualLoopDesign`] (vehicle + [`rov_alloc::ThrusterLayout`] +
//!   [`DualLoopSettings`]) builds the outer [`OuterLmpc`] or [`OuterDnn`] (with its
//!   [`FeatureMap`]), the inner [`InnerNmpc`] with its Theorem-1 terminal set, the
//!   velocity-deviation trigger around it, the [`ThrusterActuator`] in front of the plant,
//!   and runs [`Mission`]s ([`PathMission`] over a [`Helix`], [`Waypoints`] or your own
//!   [`Path`]); N and the state size are inferred from the vehicle.
//! - `training` (feature `train`): the DNN's teacher data, DAgger and fit.
//! - `config` (feature `files`): vehicle and settings files (TOML) with field-path errors.
//! - [`DualLoop`]: the outer policy's output is the inner policy's reference; the
//!   composition is itself a [`control_core::Policy`]. [`IncrementOnMeasured`] is the
//!   paper's adapter nu_d = nu + dnu (Sec. 3.1).
//! - [`ClosedLoop`]: plant integrated with RK4 sub-steps and a zero-order hold, an
//!   [`Actuator`] before it (e.g. thrust allocation with limits), an additive
//!   [`Disturbance`] (e.g. [`GaussianDisturbance`], the paper's eq. 41), measurement and
//!   reference hooks, and a [`Trace`] of every signal, solve flag, controller time and
//!   failure. A failed controller call holds the previous command and is counted.
//! - [`faults`]: a fallback chain around any predictive controller (previous plan, then a
//!   safe input), seeded solver-failure and measurement-dropout injection, a hold-last-valid
//!   measurement guard and a burst disturbance.
//! - [`shard`]: one shard of a job per process (Slurm job arrays, Kubernetes Indexed
//!   Jobs, `--shard K/N`), atomic shard files and a checked merge.
//! - [`metrics`]: windowed Avg / Max / Min / RMSE (Tables 2-4), total variation, effort,
//!   inter-event times.
//!
//! The walk-through from open loop to the closed dual loop, layer by layer, is the
//! `guide` module of the `rov-control` facade crate.
//!
//! ## Features
//! - `train` (default): [`training`] (needs `nn-infer/train`).
//! - `files` (default): [`config`] (toml, serde_path_to_error).
//!
//! ## Example: a cascade on a double integrator
//! ```
//! use control_core::{ContinuousDynamics, Error, Policy};
//! use dual_loop::{ClosedLoop, DualLoop, SimSettings};
//! use nalgebra::{Vector1, Vector2};
//!
//! struct DoubleIntegrator;
//! impl ContinuousDynamics<2, 1> for DoubleIntegrator {
//!     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, Error> {
//!         Ok(Vector2::new(x[1], u[0]))
//!     }
//! }
//! /// Outer: position -> velocity reference. Inner: velocity reference -> acceleration.
//! struct Outer;
//! impl Policy for Outer {
//!     type Obs = Vector2<f64>; type Ref = f64; type Out = f64; type Error = std::convert::Infallible;
//!     fn act(&mut self, x: &Vector2<f64>, r: &f64) -> Result<f64, Self::Error> { Ok(0.5 * (r - x[0])) }
//! }
//! struct Inner;
//! impl Policy for Inner {
//!     type Obs = Vector2<f64>; type Ref = f64; type Out = Vector1<f64>; type Error = std::convert::Infallible;
//!     fn act(&mut self, x: &Vector2<f64>, v: &f64) -> Result<Vector1<f64>, Self::Error> { Ok(Vector1::new(2.0 * (v - x[1]))) }
//! }
//! let sim = ClosedLoop::new(DoubleIntegrator, SimSettings { dt: 0.1, substeps: 5, samples: 200 }).unwrap();
//! let mut cascade = DualLoop::new(Outer, Inner);
//! let trace = sim
//!     .runner(Vector2::zeros(), &mut cascade)            // x0, the controller
//!     .observe(Vector2::zeros(), |x, _k, _t, obs| *obs = *x) // measured exactly
//!     .reference(0.0, |_k, _t, r| *r = 1.0)              // a unit position step
//!     .run()                                             // no actuator model, no disturbance
//!     .unwrap();
//! assert!((trace.x.last().unwrap()[0] - 1.0).abs() < 1e-3);
//! ```
#![forbid(unsafe_code)]
#![cfg_attr(docsrs, feature(doc_cfg))]

mod compose;
#[cfg(feature = "files")]
#[cfg_attr(docsrs, doc(cfg(feature = "files")))]
pub mod config;
mod error;
pub mod faults;
pub mod metrics;
pub mod shard;
mod sim;
#[cfg(feature = "train")]
#[cfg_attr(docsrs, doc(cfg(feature = "train")))]
pub mod training;
pub mod vehicle;

pub use compose::{DualLoop, DualLoopError, IncrementOnMeasured};
pub use error::Error;
pub use sim::{
    Actuator, ClosedLoop, Disturbance, Filled, GaussianDisturbance, IdealActuator, MAX_SAMPLES,
    MAX_SUBSTEPS, NoDisturbance, Run, SimError, SimSettings, StepRecord, StoppedRun, Trace, Unset,
};
// Inlined: the main types are listed under Structs / Traits / Enums of the crate's page,
// not only as re-exports of `vehicle`.
#[doc(inline)]
pub use vehicle::{
    DualLoopDesign, DualLoopDesign3, DualLoopDesign4, DualLoopDesign5, DualLoopDesign6,
    DualLoopSettings, EnmpcDualLoop, FallbackCounts, FeatureMap, Heading, Helix, HelixMission,
    HelixSampler, InnerFallback, InnerNmpc, InnerOutcome, Mission, MissionResult,
    MissionSimulation, NmpcDualLoop, Outer, OuterDnn, OuterLmpc, OuterLoop, OuterPolicy, Path,
    PathMission, PathMissionBuilder, Setpoint, SolvedLast, StationKeeping, StationKeepingBuilder,
    StoppedMission, ThrusterActuator, TrackingReference, Waypoints,
};

/// The model-evaluation error a [`FossenModel`] returns (control-core's).
pub use control_core::Error as CoreError;
/// The types a user names in [`DualLoopSettings`], [`training::DaggerSettings`] and a
/// vehicle model, re-exported so that a project depending on `dual-loop` alone needs no
/// other crate of the workspace to configure a loop.
#[doc(inline)]
pub use control_core::{Dof, DofSet};
#[doc(inline)]
pub use event_trigger::{EventSettings, HoldPolicy, ReplayFallback};
#[doc(inline)]
pub use mpc_core::{QpBackend, SqpMode, TerminalLevel, TerminalSet, WarmStartFeedback};
#[cfg(feature = "train")]
#[doc(inline)]
pub use nn_infer::train::TrainSettings;
#[doc(inline)]
pub use rov_alloc::{Thruster, ThrusterLayout};
#[doc(inline)]
pub use rov_model::{EarthCurrent, FossenModel, OceanCurrent};

/// The README's examples, compiled and run as doctests (so the crate page on crates.io
/// never shows a snippet that does not build).
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
