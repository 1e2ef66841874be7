//! # rov-control
//!
//! Reusable control libraries for underwater vehicles, built around the paper
//! "Optimized Trajectory Tracking for ROVs Using DNN + ENMPC Strategy". This facade crate
//! re-exports the workspace's crates under short names; it contains no logic.
//!
//! | module | crate | what |
//! |---|---|---|
//! | [`core`] | `control-core` | dynamics / linearisation / policy / measurement-model traits, RK4, polytopes |
//! | [`model`] | `rov-model` | Fossen-form vehicles, the paper's 5-DOF ROV, currents, error dynamics |
//! | [`alloc`] | `rov-alloc` | thruster layouts, pseudo-inverse and QP allocation, feasible-wrench polytope |
//! | [`mpc`] | `rov-mpc` (library `mpc_core`) | generic LMPC / NMPC and terminal-set synthesis |
//! | [`trigger`] | `event-trigger` | event-triggering policies around any controller |
//! | [`nn`] | `nn-infer` | MLP inference, weight import, training |
//! | [`estimation`] | `state-estimation` | extended and unscented Kalman filters over the dynamics and measurement-model traits, gated readings |
//! | [`dual`] | `dual-loop` | the dual loop for any Fossen vehicle (design object, layers, missions, DAgger training, files), composition, simulator, metrics |
//!
//! Start with the [`guide`]: from the vehicle in open loop to a closed dual loop, every
//! step a doctest.
//!
//! ## Example
//! ```
//! use rov_control::prelude::*;
//! use nalgebra::{SVector, Vector5};
//!
//! // The paper's ROV as a plant, discretised with RK4 (0.5 s samples, 10 sub-steps).
//! let plant = VehiclePlant::<_, 5, 10>::new(Rov5Dof::paper(), OceanCurrent::paper_eq42()).unwrap();
//! let sim = Rk4::new(plant, 0.5, 10).unwrap();
//! // The thrusters decide what wrench is reachable.
//! let layout = ThrusterLayout::paper();
//! let mut alloc = PseudoInverse::new(layout, Saturation::ScaleDirection);
//! let a = alloc.allocate(&Vector5::new(1000.0, 0.0, 0.0, 0.0, 0.0)).unwrap();
//! let x1 = sim.step(&SVector::<f64, 10>::zeros(), &a.realised, 0).unwrap();
//! assert!(x1[5] > 0.0);
//! ```
//!
//! ## Example: the paper's dual loop, wired by the design object
//! ```
//! use rov_control::prelude::*;
//! use nalgebra::Vector5;
//!
//! let design = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), DualLoopSettings::paper())?;
//! let mission = PathMission::builder("eq40", Rov5Dof::paper(), Helix::eq40())
//!     .start(Vector5::new(-1.0, 7.0, 0.0, 0.0, 0.0))
//!     .current(OceanCurrent::paper_eq42())
//!     .sample_time(0.5)
//!     .samples(20)
//!     .build()?;
//! let mut lmpc_enmpc = design.enmpc_loop(Outer::Lmpc)?;
//! let run = design.run(&mission, &mut lmpc_enmpc)?;
//! assert_eq!(run.trace.t.len(), 20);
//! assert!(run.final_error() < run.position_error[0]);
//! # Ok::<(), rov_control::dual::Error>(())
//! ```
#![forbid(unsafe_code)]

pub mod guide;

pub use control_core as core;
pub use dual_loop as dual;
pub use event_trigger as trigger;
pub use mpc_core as mpc;
pub use nn_infer as nn;
pub use rov_alloc as alloc;
pub use rov_model as model;
pub use state_estimation as estimation;

/// The most used items of every crate, for `use rov_control::prelude::*`: the traits, the
/// vehicles, the allocators, the controllers, the triggers, the network, and the design
/// object that wires them into the dual loop.
pub mod prelude {
    pub use control_core::{
        ContinuousDynamics, ContinuousJacobian, DiscreteDynamics, Linearization, Linearize, Policy,
        Polytope, Predictive, Rk4,
    };
    pub use dual_loop::training::{DaggerSettings, train_outer_dnn};
    pub use dual_loop::{
        ClosedLoop, DualLoop, DualLoopDesign, DualLoopSettings, Helix, HelixSampler,
        IncrementOnMeasured, Mission, MissionResult, Outer, Path, PathMission, SimSettings,
        ThrusterActuator, Waypoints,
    };
    pub use event_trigger::{
        EventSettings, EventTriggered, HoldPolicy, Periodic, PredictionDeviation, Trigger,
        VelocityDeviation,
    };
    pub use mpc_core::{
        Lmpc, LmpcConstraints, LmpcSettings, Nmpc, NmpcConstraints, NmpcSettings, QpBackend,
        Reference, SolveInfo, SolveStatus, TerminalLevel, TerminalSet, TerminalSettings,
    };
    pub use nn_infer::{Activation, Mlp};
    pub use rov_alloc::{
        Dof, PseudoInverse, QpAllocator, QpAllocatorSettings, Saturation, ThrustAllocator,
        Thruster, ThrusterLayout,
    };
    pub use rov_model::{
        EarthCurrent, ErrorInput, FossenModel, OceanCurrent, OuterKinematicModel, Rov5Dof,
        Rov5DofParams, Rov6Dof, Rov6DofParams, VehiclePlant, VehicleState, VelocityErrorDynamics,
        pose_error, wrap_angle, yaw_shift,
    };
}
