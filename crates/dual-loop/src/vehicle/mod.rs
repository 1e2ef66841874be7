//! The paper's dual loop for any vehicle in Fossen's form, wired by the library.
//!
//! [`DualLoopDesign`] takes a vehicle (`impl rov_model::FossenModel<N>`), its thruster
//! layout and [`DualLoopSettings`], synthesises the inner loop's Theorem-1 terminal
//! ingredients once, and builds every layer already connected: the outer LMPC
//! ([`OuterLmpc`]) or DNN ([`OuterDnn`] with its [`FeatureMap`]) adding its increment to the
//! measured velocity, the inner NMPC ([`InnerNmpc`]) on the velocity error with the
//! feed-forward shift and the terminal set, the velocity-deviation trigger around it, the
//! allocation in front of the plant ([`ThrusterActuator`]), and the reference
//! ([`TrackingReference`]) filled from a [`Mission`]. What a user never does by hand:
//! shift the input polytope by tau_ff, set P in two places, unwrap yaw, count the
//! trigger's observation offset, or write NX = 2N.
//!
//! Conventions (Fossen's ordering, on the DOFs the vehicle declares with
//! [`rov_model::FossenModel::dofs`]): eta = [positions (m, NED earth frame); Euler angles
//! (rad)], nu = [linear velocities (m/s, body); angular rates (rad/s, body)]; tau in N and
//! N m (body). A surface vessel is eta = [x, y, psi]; nothing here assumes which
//! component is which.

mod design;
mod estimated;
mod layers;
mod mission;
mod sensors;
mod settings;

#[allow(deprecated)]
pub use design::{
    DualLoopDesign, DualLoopDesign3, DualLoopDesign4, DualLoopDesign5, DualLoopDesign6,
    EnmpcDualLoop, FallbackCounts, MeasureFn, MissionResult, MissionSimulation, NmpcDualLoop,
    Outer, OuterLoop, SolvedLast, StoppedMission, simulate_mission, simulate_mission_keeping_trace,
};
pub use estimated::{
    DisturbanceInput, EstimateRecord, EstimatorSettings, NavigationModel, NavigationSolution,
    OffsetFreeError, OffsetFreeLoop,
};
pub use layers::{
    FeatureMap, InnerNmpc, InnerOutcome, OuterDnn, OuterLmpc, OuterPolicy, ThrusterActuator,
    TrackingReference, measured_velocity,
};
pub use mission::{
    Heading, Helix, HelixMission, HelixSampler, Mission, PREVIEW_SAMPLES, Path, PathMission,
    PathMissionBuilder, Setpoint, StationKeeping, StationKeepingBuilder, Waypoints,
};
pub use sensors::{
    Sensed, SensedError, SensorFaults, SensorReadings, SensorSimulator, SensorSuite,
};
pub use settings::{
    DERIVED_DRAG_SHARE, DERIVED_INCREMENT_SHARE, DualLoopSettings, InnerFallback, MAX_HORIZON,
    MAX_INNER_SUBSTEPS, MAX_TERMINAL_DIRECTIONS, PLAUSIBLE_SAMPLE_TIME, PLAUSIBLE_SPEED,
    PLAUSIBLE_WEIGHT,
};
