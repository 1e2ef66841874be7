//! Errors of the vehicle dual loop (design, layers, missions, training, files).

/// Why a vehicle dual loop could not be designed, built, run or trained.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A vehicle-model error (parameters, kinematic singularity, non-finite state).
    #[error(transparent)]
    Model(#[from] rov_model::Error),
    /// A core error (dimensions, non-finite values, model domain).
    #[error(transparent)]
    Core(#[from] control_core::Error),
    /// A thrust-allocation error (layout, limits, allocator solve).
    #[error(transparent)]
    Alloc(#[from] rov_alloc::Error),
    /// An MPC error (settings, infeasible or failed solve, terminal synthesis).
    #[error(transparent)]
    Mpc(#[from] mpc_core::Error),
    /// A trigger error.
    #[error(transparent)]
    Trigger(#[from] event_trigger::Error),
    /// A network error (shape, weights, training).
    #[error(transparent)]
    Network(#[from] nn_infer::Error),
    /// An estimator error (settings, a covariance no longer positive definite).
    #[error(transparent)]
    Estimation(#[from] state_estimation::Error),
    /// A simulation error (the plant left its domain, an actuator failed).
    #[error(transparent)]
    Sim(#[from] crate::SimError),
    /// Splitting, writing or merging shards of a job ([`crate::shard`]).
    #[error(transparent)]
    Shard(#[from] crate::shard::ShardError),
    /// A vehicle or settings file that cannot be used (names the field).
    #[cfg(feature = "files")]
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    /// A size that does not fit the vehicle (network widths, data set widths, reference
    /// lengths, a vehicle with too few DOFs).
    #[error("{what}: expected {expected}, got {got}")]
    Size {
        /// What was sized.
        what: &'static str,
        /// The size needed.
        expected: usize,
        /// The size given.
        got: usize,
    },
    /// A setting of [`crate::DualLoopSettings`] that is not admissible.
    #[error("dual-loop setting `{field}` = {value}: {reason}")]
    InvalidSetting {
        /// The field, as named in the settings struct (and in a vehicle file under
        /// `controller.`).
        field: &'static str,
        /// Its value (the offending entry for vectors).
        value: f64,
        /// Why.
        reason: &'static str,
    },
    /// A layer's optimisation is infeasible; the constraint is named in the vehicle's
    /// terms (which limit, on which velocity, measured value, value reached, bound).
    #[error(
        "{layer} is infeasible: {constraint} at stage {}{}",
        .violation.stage,
        describe(.violation, *.measured)
    )]
    Infeasible {
        /// The layer (`"outer LMPC"`, `"inner NMPC"`).
        layer: &'static str,
        /// The constraint in the vehicle's terms, e.g. `"velocity limit on yaw rate r"`.
        constraint: String,
        /// Family, stage, entry, value and bound as the MPC layer found them.
        violation: mpc_core::ConstraintViolation,
        /// The measured value of the limited quantity, where it is measured (the outer
        /// loop's velocity limits bound the measured velocity's successors).
        measured: Option<f64>,
    },
    /// A layer's optimisation stopped before it converged (the QP's iteration limit, a
    /// stall): its plan is not a solution (it may violate its own limits by orders of
    /// magnitude) and is not applied.
    #[error(
        "{layer} did not converge: {status:?} after {qp_iterations} QP iterations, its plan \
         violating its constraints by {violation:e}; the plan is not applied"
    )]
    NotConverged {
        /// The layer (`"outer LMPC"`).
        layer: &'static str,
        /// Why the solve stopped.
        status: mpc_core::SolveStatus,
        /// QP iterations used.
        qp_iterations: u32,
        /// Largest constraint violation of the plan the solver stopped at.
        violation: f64,
    },
    /// A training label lies outside the teacher's increment box |dnu_i| <=
    /// `increment_limit_i`: no converged teacher solve gives one, and the network's output
    /// is clipped to the box, so such a label (a corrupted data set) is refused.
    #[error(
        "training data row {row}: label {dof} = {value:e} is outside the increment limit \
         +-{limit:e} (not a converged teacher solve)"
    )]
    LabelOutsideLimits {
        /// Row of the data set.
        row: usize,
        /// Label component (DOF index).
        dof: usize,
        /// Its value.
        value: f64,
        /// The limit.
        limit: f64,
    },
    /// The vehicle's degrees of freedom do not fit the dual loop: no translation to
    /// track, or a thruster layout that actuates other DOFs than the vehicle has.
    #[error("vehicle DOFs: {0}")]
    Dofs(String),
    /// A mission whose sample time is not the design's (the controllers' models are
    /// discretised at the design's sample time).
    #[error(
        "mission `{mission}` samples every {mission_ts} s but the design's sample_time is \
         {design_ts} s: build the mission with the design's sample time"
    )]
    SampleTimeMismatch {
        /// The mission's name.
        mission: String,
        /// The mission's sample time, s.
        mission_ts: f64,
        /// The design's `sample_time`, s.
        design_ts: f64,
    },
    /// A mission whose reference cannot be formed at some sample: a non-finite pose or
    /// rate, or a pose where the vehicle's kinematics J(eta_d) fails or is singular (so
    /// that the desired body velocity J(eta_d)^-1 eta_d_dot does not exist).
    #[error("mission `{mission}`, reference at sample {sample}: {reason}")]
    Reference {
        /// The mission's name.
        mission: String,
        /// The first sample whose reference cannot be formed.
        sample: usize,
        /// Why.
        reason: String,
    },
    /// A vehicle (model and thrusters) that the dual loop cannot control under any
    /// settings, found at design time: names the vehicle's quantity and the numbers.
    #[error("vehicle {quantity}: {reason}")]
    Vehicle {
        /// The vehicle's quantity at fault.
        quantity: &'static str,
        /// What was found, with the numbers.
        reason: String,
    },
    /// A design-time check found settings under which a layer cannot work for this
    /// vehicle (names the setting and the numbers).
    #[error("dual-loop setting `{field}`: {reason}")]
    Design {
        /// The setting to change, as named in [`crate::DualLoopSettings`].
        field: &'static str,
        /// What was found, with the numbers.
        reason: String,
    },
    /// A run in which the controller failed on more samples than the settings'
    /// `max_failure_share` allows ([`crate::DualLoopDesign::run_keeping_trace`] keeps the
    /// trace of such a run).
    #[error(
        "{failures} of {samples} samples failed (more than the allowed share {max_share}); \
         first at sample {first_sample}: {first}"
    )]
    RunFailed {
        /// Failed samples.
        failures: usize,
        /// Samples run.
        samples: usize,
        /// The allowed share.
        max_share: f64,
        /// The first failed sample.
        first_sample: usize,
        /// Its message.
        first: String,
    },
    /// The DAgger teacher (the outer LMPC) failed on more of a round's samples than
    /// allowed: its labels would teach the network a failing controller.
    #[error(
        "DAgger round {round}: the teacher failed on {failures} of {samples} samples (more \
         than the allowed share {max_share}); first: {first}"
    )]
    TeacherFailed {
        /// The round (0: plain imitation).
        round: usize,
        /// Samples whose teacher solve failed.
        failures: usize,
        /// Samples the round ran.
        samples: usize,
        /// The allowed share.
        max_share: f64,
        /// The first failure's message.
        first: String,
    },
    /// A parallel worker failed without an error of its own (a panicking thread).
    #[error("worker thread failed: {0}")]
    Worker(&'static str),
}

fn describe(v: &mpc_core::ConstraintViolation, measured: Option<f64>) -> String {
    let mut out = String::new();
    if let Some(m) = measured {
        out += &format!(": measured {m:.6}");
    }
    match (v.value, v.bound) {
        (Some(x), Some(b)) => out += &format!(", reachable {x:.6} vs bound {b:.6}"),
        _ => out += ": no admissible input (empty or incompatible set)",
    }
    out
}

/// Name of body-velocity component `i` of a vehicle with `dofs` (e.g. `"yaw rate r"`).
pub(crate) fn velocity_name<const N: usize>(dofs: &control_core::DofSet<N>, i: usize) -> String {
    dofs.dofs().get(i).map_or_else(
        || format!("velocity {i}"),
        |d| d.velocity_name().to_string(),
    )
}
