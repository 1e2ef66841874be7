//! # rov-alloc
//!
//! Thrust allocation for underwater vehicles: the map from the wrench tau that a controller
//! asks for to the forces of individual thrusters (the paper's eq. 37-38), and the set of
//! wrenches that the thrusters can actually deliver.
//!
//! Part of rov-control, built around the paper "Optimized Trajectory Tracking for ROVs
//! Using DNN + ENMPC Strategy" (equation, table and figure numbers below are the paper's;
//! the project's copy of the paper carries no author list, venue or year, so it is cited
//! by title). How the project reads the paper where it is silent or inconsistent is
//! `docs/reproduction.md` in the repository.
//!
//! - [`ThrusterLayout`]: configuration matrix B (tau = B f) from geometry
//!   ([`ThrusterLayout::from_geometry`]) or given directly, with per-thruster limits, a
//!   rank check and the precomputed pseudo-inverse B+. [`ThrusterLayout::paper`] is eq. 38
//!   in tau's order (its printed yaw and pitch rows swapped; see its docs).
//! - [`PseudoInverse`]: f = B+ tau with clipping or direction-preserving scaling.
//! - [`QpAllocator`]: min ||B f - tau||^2_W + lambda ||f||^2 s.t. limits (clarabel).
//! - [`ThrusterLayout::feasible_tau_polytope`]: { tau : lower <= B+ tau <= upper }, the input
//!   constraint the MPC layers use.
//! - Every allocation returns an [`Allocation`] with the realised and unrealised wrench and
//!   a [`SaturationReport`].
//!
//! Why a separate crate: controllers only need the polytope (a `control_core::Polytope`),
//! the simulator only needs an allocator; neither needs to know the other.
//!
//! ## Example
//! ```
//! use rov_alloc::{PseudoInverse, QpAllocator, QpAllocatorSettings, Saturation, ThrustAllocator, ThrusterLayout};
//! use nalgebra::Vector5;
//!
//! let layout = ThrusterLayout::paper();
//! let polytope = layout.feasible_tau_polytope().unwrap();
//! let tau = Vector5::new(2000.0, -500.0, 300.0, 100.0, 400.0);
//! assert!(polytope.contains(&tau, 0.0));
//!
//! let mut pinv = PseudoInverse::new(layout.clone(), Saturation::Clip);
//! let a = pinv.allocate(&tau).unwrap();
//! assert!(!a.saturation.any() && a.unrealised.amax() < 1e-9);
//!
//! // A request beyond the thrusters' reach: the QP realises as much as it can.
//! let mut qp = QpAllocator::new(layout, QpAllocatorSettings::default()).unwrap();
//! let big = qp.allocate(&Vector5::new(12_000.0, 0.0, 0.0, 0.0, 0.0)).unwrap();
//! assert!(big.saturation.any());
//! assert!(big.forces.iter().all(|f| f.abs() <= 3600.0));
//! ```
//!
//! ## Features
//! - `serde`: `Serialize`/`Deserialize` for [`Thruster`] and [`Dof`].
#![forbid(unsafe_code)]
#![cfg_attr(docsrs, feature(doc_cfg))]

mod allocators;
mod error;

/// Largest condition number sigma_max / sigma_min accepted for a configuration matrix B
/// (1e6; the paper's layout has 4.9, the BlueROV2 Heavy's 9.1, and 13 with any one
/// thruster disabled). Beyond it a DOF is only nominally actuated.
pub const MAX_CONDITION: f64 = 1e6;

/// Largest thrust magnitude a limit may have, N. Plausibility bound: the largest marine
/// thrusters deliver a few hundred kN, so a limit beyond 10 MN is a unit error (N vs mN,
/// or a missing limit written as 1e308), and such values make the QP and the terminal
/// set's scaling meaningless.
pub const MAX_THRUST: f64 = 1e7;
/// Smallest admissible thrust range `upper - lower`, N: a thruster that can deliver less
/// than a micronewton is absent, and should be disabled or removed rather than kept with a
/// range that makes the allocation ill-posed.
pub const MIN_THRUST_RANGE: f64 = 1e-6;
mod layout;

pub use allocators::{
    Allocation, PseudoInverse, QpAllocator, QpAllocatorSettings, Saturation, SaturationReport,
    ThrustAllocator,
};
pub use error::Error;
pub use layout::{Dof, Thruster, ThrusterLayout};

/// The README's examples, compiled and run as doctests (so the crate page on crates.io
/// never shows a snippet that does not build).
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
