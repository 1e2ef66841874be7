//! # state-estimation
//!
//! Kalman filters for control: an extended ([`Ekf`]) and an unscented ([`Ukf`]) Kalman
//! filter over any model that implements control-core's dynamics traits, with readings
//! through control-core's [`MeasurementModel`] (each sensor its own noise, residual,
//! rate and latency). For a continuous model discretised by [`control_core::Rk4`] the
//! EKF's transition Jacobian is the exact derivative of the RK4 map; where that costs too
//! much, [`control_core::Rk4FirstOrder`] keeps RK4's step for the state and takes
//! I + h A per sub-step for the covariance (a third fewer instructions per cycle of the
//! 13-state ROV filter, equally consistent there; docs/performance.md in the repository).
//!
//! - Covariance kept symmetric positive definite: the Joseph-form update, symmetrised
//!   products, and a Cholesky check after every update; a matrix that is not positive
//!   definite is a typed error ([`Error::NotPositiveDefinite`]) naming it, never a NaN in
//!   the estimate. A failed call leaves the estimate as it was.
//! - Innovation gating: a reading whose normalised innovation squared exceeds the
//!   chi-square quantile of [`FilterSettings::gate_probability`] is rejected and counted
//!   ([`FilterStats::rejected`]); a NaN or infinite reading is an error.
//! - Delayed readings fused at their own time ([`Ekf::snapshot`] when the reading's
//!   instant passes, [`Ekf::update_delayed`] when it arrives): stochastic cloning, exact on
//!   linear models (tested against fusing in time order), several pending at once, out of
//!   order. (EKF only so far.)
//! - Disturbance states: [`InputDisturbance`] augments any model with an input bias (a
//!   random walk added to its input; for a vehicle, the generalised force its model does
//!   not have), the input-disturbance model of offset-free MPC.
//! - Fixed-size matrices throughout (the UKF's sigma points in a buffer sized at
//!   construction): nothing is allocated after construction.
//!
//! Part of rov-control, built around the paper "Optimized Trajectory Tracking for ROVs
//! Using DNN + ENMPC Strategy", which measures the state exactly; this crate is the step
//! towards real sensors: rov-model's `DisturbedVehicle` (an earth-fixed current and an
//! unmodelled force as states) and sensors (DVL, AHRS, depth, acoustic fix), and
//! dual-loop's offset-free loop (`dual_loop::vehicle::OffsetFreeLoop`), run these filters.
//! The project's reading of the paper is
//! `docs/reproduction.md` in the repository.
//!
//! ## Example: a scalar random walk, against the closed form
//! ```
//! use control_core::{DiscreteDynamics, Error, Linearize, MeasurementModel};
//! use nalgebra::{Matrix1, Vector1};
//! use state_estimation::{Ekf, FilterSettings, Prior};
//! /// x(k+1) = x(k).
//! struct Constant;
//! impl DiscreteDynamics<1, 1> for Constant {
//!     fn sample_time(&self) -> f64 { 1.0 }
//!     fn step(&self, x: &Vector1<f64>, _u: &Vector1<f64>, _k: usize) -> Result<Vector1<f64>, Error> { Ok(*x) }
//! }
//! impl Linearize<1, 1> for Constant {}
//! struct Direct;
//! impl MeasurementModel<1, 1> for Direct {
//!     fn measure(&self, x: &Vector1<f64>) -> Result<Vector1<f64>, Error> { Ok(*x) }
//!     fn noise(&self) -> Matrix1<f64> { Matrix1::new(4.0) }
//! }
//! let mut ekf = Ekf::from_prior(Constant, Prior::new(Vector1::new(0.0), Matrix1::new(1.0)), Matrix1::new(0.0),
//!     FilterSettings::default())?;
//! ekf.update(&Direct, &Vector1::new(1.0))?;
//! // Prior variance 1, noise 4: gain 1/5, posterior variance 4/5.
//! assert!((ekf.state()[0] - 0.2).abs() < 1e-12);
//! assert!((ekf.covariance()[(0, 0)] - 0.8).abs() < 1e-12);
//! # Ok::<(), state_estimation::Error>(())
//! ```
#![forbid(unsafe_code)]
#![cfg_attr(docsrs, feature(doc_cfg))]

mod chi2;
mod common;
mod disturbance;
mod ekf;
mod error;
mod sparse;
mod ukf;

pub use chi2::{chi2_cdf, chi2_quantile};
pub use common::{FilterSettings, FilterStats, Prior, UpdateOutcome};
pub use control_core::MeasurementModel;
pub use disturbance::InputDisturbance;
pub use ekf::{Ekf, Snapshot};
pub use error::Error;
pub use ukf::{Ukf, UnscentedSettings};

/// The README's examples, compiled and run as doctests.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
