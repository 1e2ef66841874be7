//! # rov-model
//!
//! Underwater vehicle models in Fossen's matrix-vector form, and the paper's 5-DOF ROV
//! ("Optimized Trajectory Tracking for ROVs Using DNN + ENMPC Strategy", Sec. 2).
//!
//! Part of rov-control, built around the paper "Optimized Trajectory Tracking for ROVs
//! Using DNN + ENMPC Strategy" (equation, table and figure numbers below are the paper's;
//! the project's copy of the paper carries no author list, venue or year, so it is cited
//! by title). How the project reads the paper where it is silent or inconsistent is
//! `docs/reproduction.md` in the repository.
//!
//! - [`FossenModel`]: M, C_RB(nu), C_A(nu_r), D(nu_r), g(eta), J(eta) for any number of
//!   degrees of freedom, with provided accelerations, feed-forward force and Jacobians.
//! - [`Rov5Dof`]: the paper's ROV (Table 1 via [`Rov5DofParams::paper`]) and its
//!   centre-of-mass-shift variant (Sec. 4.2.4).
//! - [`Rov6Dof`]: a 6-DOF vehicle (roll included, W != B allowed) and the BlueROV2 Heavy
//!   preset ([`Rov6DofParams::bluerov2_heavy`], von Benzon et al. 2022).
//! - [`OceanCurrent`]: currents acting on the relative velocity, in the body frame (eq. 42)
//!   or fixed in the earth frame and varying with depth ([`EarthCurrent`]).
//! - [`VehicleState`] (eta, nu) and [`StateSize`], which ties the state size 2N to N so
//!   generic code infers it.
//! - [`VehiclePlant`]: x = [eta; nu], u = tau, as a `control_core` continuous model with
//!   analytic Jacobians, for simulation and single-loop NMPC.
//! - [`VelocityErrorDynamics`]: the inner loop's error dynamics (eq. 24) with the
//!   feed-forward tau_ff(nu_d).
//! - [`DisturbedVehicle`]: x = [eta; nu] with an earth-fixed current and/or an unmodelled
//!   body force as states ([`DisturbanceStates`]), the model an estimator runs to make
//!   the dual loop offset-free.
//! - Sensors as measurement models over any state starting with [eta; nu]: [`Dvl`],
//!   [`Ahrs`], [`DepthSensor`], [`AcousticFix`] (USBL/LBL), with data-sheet noise.
//! - [`OuterKinematicModel`] / [`FrozenKinematics`]: the outer loop's eq. 13-20.
//! - [`wrap_angle`], [`pose_error`], [`yaw_shift`]: yaw errors wrapped to (-pi, pi], and
//!   the 2 pi shift that brings an unwrapped reference next to the vehicle's yaw.
//!
//! Why a trait: the controllers in the workspace never name this ROV. A 6-DOF vehicle
//! implements [`FossenModel`] for N = 6 and gets the same plant, error dynamics and
//! kinematic model, hence the same MPC and dual-loop code.
//!
//! ## Example: surge under a constant force
//! ```
//! use control_core::{DiscreteDynamics, Rk4};
//! use rov_model::{OceanCurrent, Rov5Dof, VehiclePlant};
//! use nalgebra::{SVector, Vector5};
//!
//! let plant = VehiclePlant::<_, 5, 10>::new(Rov5Dof::paper(), OceanCurrent::None).unwrap();
//! let sim = Rk4::new(plant, 0.5, 10).unwrap();
//! let tau = Vector5::new(1000.0, 0.0, 0.0, 0.0, 0.0);
//! let mut x = SVector::<f64, 10>::zeros();
//! for k in 0..400 {
//!     x = sim.step(&x, &tau, k).unwrap();
//! }
//! // Terminal surge speed solves X = d_L u + d_N u |u|: 3610 u + 952 u^2 = 1000.
//! let u_inf = (-3610.0 + (3610.0f64.powi(2) + 4.0 * 952.0 * 1000.0).sqrt()) / (2.0 * 952.0);
//! assert!((x[5] - u_inf).abs() < 1e-6);
//! ```
//!
//! ## Features
//! - `serde`: `Serialize`/`Deserialize` for [`Rov5DofParams`] and [`Rov6DofParams`].
#![forbid(unsafe_code)]
#![cfg_attr(docsrs, feature(doc_cfg))]

mod angles;
mod current;
mod disturbed;
mod error;
mod error_dynamics;
mod fossen;
mod kinematic;
mod plant;
mod rov5;
mod rov6;
mod sensors;
mod state;

pub use angles::{pose_error, wrap_angle, yaw_shift};
pub use current::{EarthCurrent, OceanCurrent};
pub use disturbed::{CurrentStates, DisturbanceStates, DisturbedVehicle, DisturbedVehicleStep};
pub use error::Error;
pub use error_dynamics::{ErrorInput, VelocityErrorDynamics};
pub use fossen::{FossenModel, PoseTerms};
pub use kinematic::{FrozenKinematics, OuterKinematicModel};
pub use plant::VehiclePlant;
pub use rov5::{
    MAX_MASS_CONDITION, PLAUSIBLE_GRAVITY, PLAUSIBLE_LENGTH, PLAUSIBLE_MASS, Rov5Dof,
    Rov5DofParams, check_spd,
};
pub use rov6::{Rov6Dof, Rov6DofParams};
pub use sensors::{AcousticFix, Ahrs, DepthSensor, Dvl};
pub use state::{StateSize, VehicleState};

/// The README's examples, compiled and run as doctests (so the crate page on crates.io
/// never shows a snippet that does not build).
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
