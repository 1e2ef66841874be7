//! # control-core
//!
//! The shared vocabulary of the rov-control workspace. Every controller crate (MPC, event
//! triggers, neural policies, dual loops) and every vehicle crate speaks through these
//! traits, and none of them depends on another: a new vehicle implements the dynamics
//! traits and reuses every controller unchanged.
//!
//! Part of rov-control, built around the paper "Optimized Trajectory Tracking for ROVs
//! Using DNN + ENMPC Strategy" (equation, table and figure numbers below are the paper's;
//! the project's copy of the paper carries no author list, venue or year, so it is cited
//! by title). How the project reads the paper where it is silent or inconsistent is
//! `docs/reproduction.md` in the repository.
//!
//! - [`ContinuousDynamics`] (x_dot = f(x, u, t)) and [`DiscreteDynamics`] (x+ = F(x, u, k)),
//!   with const-generic dimensions so that vehicle-sized vectors live on the stack.
//! - [`ContinuousJacobian`] and [`Linearize`]: first-order expansions, central finite
//!   differences by default, overridable with analytic Jacobians, and vector-Jacobian
//!   products ([`ContinuousJacobian::derivative_adjoint`], [`Linearize::step_adjoint`]:
//!   what a reverse-mode gradient pushes back through a model), by default from the
//!   Jacobians.
//! - [`Rk4`]: wraps a continuous model into a discrete one with sub-steps; its
//!   linearisation is the exact derivative of the RK4 map, and its adjoint a reverse sweep
//!   through the stages with matrix-vector products only. [`Rk4FirstOrder`] keeps its
//!   step with first-order Jacobians (I + h A per sub-step), for a Kalman filter's
//!   covariance where the exact ones cost too much.
//! - [`Dof`] and [`DofSet`]: what each component of a vehicle's pose and velocity is
//!   (surge ... yaw), so that code over any vehicle asks instead of assuming an ordering.
//! - [`Policy`]: observation + reference -> output, the controller boundary.
//! - [`MeasurementModel`]: y = h(x) + v with its noise, Jacobian, rate and latency, the
//!   boundary between a vehicle's sensors and an estimator.
//! - [`Polytope`]: { z : H z <= h } with containment, margin and radial scaling.
//! - [`rng::SplitMix64`]: a tiny seeded generator for reproducible sampling and noise.
//! - [`files`] (with `std`): input files read with a size limit, regular files only (no
//!   FIFO or device can hang a reader), and lines from streams with a length limit.
//! - [`Error`]: one error type for model evaluation, shared by all crates that wrap it.
//! - [`avx2_fma`] and [`kernels`]: the run-time choice of the AVX2 builds of the hot loops
//!   (bit-identical to the portable code) and the small products inlined into them;
//!   [`all_finite`], the branch-free finiteness test those loops check results with.
//!
//! ## Example: discretise and linearise a pendulum
//! ```
//! use control_core::{ContinuousDynamics, ContinuousJacobian, DiscreteDynamics, Error, Linearize, Rk4};
//! use nalgebra::{Vector1, Vector2};
//!
//! /// theta_ddot = -sin(theta) + u
//! struct Pendulum;
//! impl ContinuousDynamics<2, 1> for Pendulum {
//!     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, Error> {
//!         Ok(Vector2::new(x[1], -x[0].sin() + u[0]))
//!     }
//! }
//! impl ContinuousJacobian<2, 1> for Pendulum {} // finite differences
//!
//! let model = Rk4::new(Pendulum, 0.05, 5).unwrap();
//! let x = Vector2::new(0.3, 0.0);
//! let u = Vector1::new(0.0);
//! let next = model.step(&x, &u, 0).unwrap();
//! let lin = model.linearize(&x, &u, 0).unwrap();
//! assert_eq!(lin.value, next);
//! assert!(lin.a[(0, 0)] > 0.99 && lin.b[(1, 0)] > 0.0);
//! ```
//!
//! ## Features
//! - `std` (default): links the standard library. Without it the crate is `no_std` + `alloc`
//!   (nalgebra's `libm` backs the float functions).
//! - `serde`: `Serialize`/`Deserialize` for [`Dof`]; `serde_exact` for fixed-size arrays
//!   that refuse extra or missing entries.
#![cfg_attr(not(feature = "std"), no_std)]
#![cfg_attr(docsrs, feature(doc_cfg))]

extern crate alloc;

mod dof;
mod dynamics;
mod error;
#[cfg(feature = "std")]
#[cfg_attr(docsrs, doc(cfg(feature = "std")))]
pub mod files;
pub mod kernels;
mod measurement;
mod policy;
mod polytope;
mod rk4;
pub mod rng;
#[cfg(feature = "serde")]
#[cfg_attr(docsrs, doc(cfg(feature = "serde")))]
pub mod serde_exact;
mod simd;

pub use dof::{Dof, DofSet};
pub use dynamics::{
    Adjoint, ContinuousDynamics, ContinuousJacobian, DiscreteDynamics, Expansion, Linearization,
    Linearize, StepTape, finite_difference, finite_difference_continuous,
    finite_difference_discrete,
};
pub use error::{Error, all_finite, check_finite, check_positive};
pub use measurement::{MeasurementModel, wrap_angle};
pub use policy::{Policy, Predictive, Signal};
pub use polytope::Polytope;
#[allow(deprecated)]
pub use rk4::{Rk4, Rk4FirstOrder, TimeStep, rk4, rk4_sensitivity_increment, rk4_step};
pub use simd::{avx2_fma, with_avx2_fma};

/// Re-export of nalgebra so that users name the same version of its types.
pub use nalgebra;

/// The README's examples, compiled and run as doctests (so the crate page on crates.io
/// never shows a snippet that does not build).
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
