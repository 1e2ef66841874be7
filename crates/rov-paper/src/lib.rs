//! # rov-paper (unpublished)
//!
//! Everything specific to "Optimized Trajectory Tracking for ROVs Using DNN + ENMPC
//! Strategy": its scenarios (eq. 39-42, Sec. 4.2.4), its controllers assembled from the
//! reusable crates (outer LMPC of eq. 13-20, outer DNN with the Sec. 3.1.1 feature map,
//! inner NMPC of eq. 24-30 with its Theorem-1 terminal ingredients, the single-loop NMPC
//! and ENMPC baselines), and the experiment runner behind Tables 2-4.
//!
//! The dual loop itself is the published `dual-loop` crate's, generic over the vehicle
//! ([`dual_loop::DualLoopDesign`]): the paper's controllers ([`controllers`]) are its 5-DOF
//! instantiation, and [`bluerov2`] runs the same published API on a BlueROV2 Heavy (6 DOF,
//! eight thrusters) loaded from a TOML vehicle file ([`dual_loop::config`]). Nothing here is
//! needed to build the dual loop for another vehicle.
//!
//! ```
//! use rov_paper::bluerov2::{HeavyMethod, design, mission, run};
//! // The BlueROV2 Heavy from examples/vehicles/bluerov2_heavy.toml, 20 s of its helix in
//! // the current with the outer LMPC and the velocity-triggered inner NMPC.
//! let design = design().unwrap();
//! let m = mission(design.vehicle(), true, 40).unwrap();
//! let r = run(&design, HeavyMethod::LmpcEnmpc, &m, None).unwrap();
//! assert!(r.trace.failures.is_empty());
//! // It closes in on the path from 0.7 m off.
//! assert!(r.final_error < r.position_error[0]);
//! ```
#![forbid(unsafe_code)]

pub mod bluerov2;
pub mod campaign;
pub mod controllers;
pub mod dnn;
pub mod experiment;
pub mod faults;
pub mod hostile;
pub mod plots;
pub mod report;
mod scenario;

pub use dual_loop::{Heading, Helix, HelixMission};
pub use experiment::{Method, RunOptions, RunResult, run};
pub use scenario::{DisturbanceKind, Scenario};

/// Errors of the reproduction layer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PaperError {
    /// A model error.
    #[error(transparent)]
    Model(#[from] rov_model::Error),
    /// A core error.
    #[error(transparent)]
    Core(#[from] control_core::Error),
    /// An allocation error.
    #[error(transparent)]
    Alloc(#[from] rov_alloc::Error),
    /// An MPC error.
    #[error(transparent)]
    Mpc(#[from] mpc_core::Error),
    /// A trigger error.
    #[error(transparent)]
    Trigger(#[from] event_trigger::Error),
    /// A network error.
    #[error(transparent)]
    Network(#[from] nn_infer::Error),
    /// A simulation error.
    #[error(transparent)]
    Sim(#[from] dual_loop::SimError),
    /// An error of the published dual loop (design, layers, missions, training).
    #[error(transparent)]
    Dual(#[from] dual_loop::Error),
    /// An unknown method name.
    #[error(
        "unknown method {0:?} (expected NMPC, ENMPC, DNN+NMPC, DNN+ENMPC, LMPC+NMPC or LMPC+ENMPC; the last two also as \"... (dtau hold)\")"
    )]
    UnknownMethod(String),
    /// An unknown scenario name.
    #[error("unknown scenario {0:?}")]
    UnknownScenario(String),
    /// A vehicle or settings file that cannot be used.
    #[error(transparent)]
    Config(#[from] dual_loop::config::ConfigError),
    /// Anything else that prevents setting up a run.
    #[error("setup: {0}")]
    Setup(String),
    /// Writing an output (a CSV writer's failure).
    #[error("output: {0}")]
    Io(String),
}

impl From<dual_loop::shard::ShardError> for PaperError {
    fn from(e: dual_loop::shard::ShardError) -> Self {
        PaperError::Dual(e.into())
    }
}
