//! # rov-paper (unpublished)
//!
//! Everything specific to "Optimized Trajectory Tracking for ROVs Using DNN + ENMPC
//! Strategy": its scenarios (eq. 39-42, Sec. 4.2.4), its controllers assembled from the
//! reusable crates (outer LMPC of eq. 13-20, outer DNN with the Sec. 3.1.1 feature map,
//! inner NMPC of eq. 24-30 with its Theorem-1 terminal ingredients, the single-loop NMPC
//! and ENMPC baselines), and the experiment runner behind Tables 2-4.
//!
//! This is the only crate (with the examples) that knows both the ROV and the controllers.
#![forbid(unsafe_code)]

pub mod bluerov2;
pub mod config;
pub mod controllers;
pub mod dnn;
pub mod experiment;
pub mod faults;
pub mod plots;
pub mod report;
mod scenario;
pub mod vehicle;

pub use experiment::{Method, RunOptions, RunResult, run};
pub use scenario::{DisturbanceKind, Heading, Helix, HelixMission, Scenario};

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
    /// An unknown method name.
    #[error(
        "unknown method {0:?} (expected NMPC, ENMPC, DNN+NMPC, DNN+ENMPC, LMPC+NMPC or LMPC+ENMPC)"
    )]
    UnknownMethod(String),
    /// An unknown scenario name.
    #[error("unknown scenario {0:?}")]
    UnknownScenario(String),
    /// A vehicle or settings file that cannot be used.
    #[error(transparent)]
    Config(#[from] config::ConfigError),
    /// Anything else that prevents setting up a run.
    #[error("setup: {0}")]
    Setup(String),
}
