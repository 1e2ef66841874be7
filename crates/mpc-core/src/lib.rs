//! # rov-mpc (library `mpc_core`)
//!
//! Generic model predictive control over the `control-core` traits: nothing here knows
//! about a particular vehicle.
//!
//! Part of rov-control, built around the paper "Optimized Trajectory Tracking for ROVs
//! Using DNN + ENMPC Strategy" (equation, table and figure numbers below are the paper's;
//! the project's copy of the paper carries no author list, venue or year, so it is cited
//! by title). How the project reads the paper where it is silent or inconsistent is
//! `docs/reproduction.md` in the repository.
//!
//! - [`Lmpc`]: linear (time-varying) MPC with output tracking, input polytope, rate and
//!   state-box limits, one QP per sample (the paper's outer loop, eq. 13-20, is one instance).
//! - [`Nmpc`]: Gauss-Newton SQP with multiple shooting for any [`control_core::Linearize`]
//!   model, with input polytope, state box and terminal ellipsoid (a second-order cone),
//!   warm start, iteration and time limits, and a real-time-iteration mode (the paper's
//!   inner velocity loop, eq. 24-30, and its single-loop baseline are instances).
//! - [`TerminalSet`]: Theorem 1's terminal ingredients for any model: linearisation, LQR
//!   gain, the discrete Lyapunov P of eq. 32, the polytope level alpha and a nonlinear
//!   decrease check that shrinks it by bisection.
//! - [`linalg`]: `dlyap` (Kronecker form for small n, doubling above), `dlqr` (doubling
//!   DARE), stabilisability.
//! - [`qp`]: the OCP-structured QP, the [`qp::OcpQpSolver`] trait, its clarabel backend
//!   (sparsity pattern built once from the structure, values updated in place) and the
//!   default dispatcher [`OcpSolver`].
//! - [`riccati`]: the structure-exploiting backend, a Riccati-recursion interior point
//!   (the default wherever the QP has no rate limits; clarabel is its reference in tests).
//!
//! Both controllers implement [`control_core::Policy`] and expose their predicted
//! trajectories (`predicted_states`, `predicted_inputs`) for event triggers.
//!
//! ## Example: LQR-like regulation of a double integrator
//! ```
//! use control_core::Polytope;
//! use mpc_core::{Nmpc, NmpcConstraints, NmpcSettings, Reference, SolveStatus};
//! use nalgebra::{Matrix2, SMatrix, Vector1, Vector2};
//!
//! // x+ = A x + B u, a linear model written as a control-core discrete model.
//! #[derive(Clone)]
//! struct DoubleIntegrator;
//! impl control_core::DiscreteDynamics<2, 1> for DoubleIntegrator {
//!     fn sample_time(&self) -> f64 { 0.1 }
//!     fn step(&self, x: &Vector2<f64>, u: &Vector1<f64>, _k: usize) -> Result<Vector2<f64>, control_core::Error> {
//!         Ok(Vector2::new(x[0] + 0.1 * x[1], x[1] + 0.1 * u[0]))
//!     }
//! }
//! impl control_core::Linearize<2, 1> for DoubleIntegrator {}
//!
//! let settings = NmpcSettings { horizon: 20, q: Matrix2::identity(), r: SMatrix::<f64, 1, 1>::identity() * 0.1,
//!     p: Matrix2::identity() * 10.0, ..Default::default() };
//! let input = Polytope::symmetric_box(&Vector1::new(1.0)).unwrap();
//! let mut mpc = Nmpc::new(DoubleIntegrator, settings, NmpcConstraints { input: Some(input), ..Default::default() }).unwrap();
//! let reference = Reference::constant(Vector2::zeros(), Vector1::zeros(), 20);
//! let info = mpc.solve(&Vector2::new(1.0, 0.0), 0, &reference).unwrap();
//! assert_eq!(info.status, SolveStatus::Converged);
//! let u0 = mpc.predicted_inputs()[0][0];
//! assert!(u0 < 0.0 && u0 >= -1.0 - 1e-7);
//! ```
// `unsafe` only where the AVX2 builds of the QP solve and the SQP loop are called, after
// the CPU check (`control_core::avx2_fma`).
#![deny(unsafe_code)]
#![cfg_attr(docsrs, feature(doc_cfg))]

mod common;
mod error;
pub mod linalg;
mod lmpc;
mod nmpc;
pub mod qp;
pub mod riccati;
mod terminal;

pub use common::{
    ConstraintFamily, ConstraintViolation, MAX_HORIZON, Reference, SolveInfo, SolveStatus,
    StateBox, TerminalConstraint,
};
pub use error::Error;
#[doc(inline)]
pub use linalg::{KRONECKER_MAX_N, LqrSolution, dlqr, dlyap, dlyap_doubling, dlyap_kronecker};
pub use lmpc::{LinearizationMode, Lmpc, LmpcConstraints, LmpcSettings};
pub use nmpc::{Nmpc, NmpcConstraints, NmpcSettings, SqpMode, WarmStartFeedback};
#[doc(inline)]
pub use qp::{ClarabelOcpSolver, ClarabelSettings, OcpSolver, QpBackend, QpSettings};
#[doc(inline)]
pub use riccati::{RiccatiOcpSolver, RiccatiSettings};
pub use terminal::{TerminalLevel, TerminalSet, TerminalSettings, TerminalSynthesis};

/// The README's examples, compiled and run as doctests (so the crate page on crates.io
/// never shows a snippet that does not build).
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
