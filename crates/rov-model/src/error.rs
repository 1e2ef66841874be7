//! Errors of the vehicle models.

/// Why a vehicle model could not be built or evaluated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A lower-level error (non-finite input, Euler-angle singularity, ...).
    #[error(transparent)]
    Core(#[from] control_core::Error),
    /// A physical parameter is not admissible.
    #[error("vehicle parameter {name} = {value}: {reason}")]
    InvalidParameter {
        /// The parameter (named as in the paper's Table 1 where it appears there).
        name: &'static str,
        /// Its value.
        value: f64,
        /// Why it is rejected.
        reason: &'static str,
    },
    /// The inertia matrix M (rigid body + added mass) is not symmetric.
    #[error("inertia matrix M is not symmetric: largest |M - M^T| entry is {asymmetry}")]
    MassNotSymmetric {
        /// max |M_ij - M_ji|.
        asymmetry: f64,
    },
    /// The inertia matrix M is not positive definite (Cholesky failed).
    #[error("inertia matrix M is not positive definite (smallest eigenvalue {min_eigenvalue})")]
    MassNotPositiveDefinite {
        /// Smallest eigenvalue of the symmetric part of M.
        min_eigenvalue: f64,
    },
    /// The inertia matrix M is positive definite but so ill-conditioned that M^-1 tau has no
    /// digits left (see [`crate::MAX_MASS_CONDITION`]).
    #[error(
        "inertia matrix M is ill-conditioned: condition number {condition:.3e} > {max:.0e} \
         (check the masses and inertias for a unit error)"
    )]
    MassIllConditioned {
        /// Largest over smallest eigenvalue of M.
        condition: f64,
        /// The bound.
        max: f64,
    },
    /// The state vector's size does not match twice the number of degrees of freedom.
    #[error("state dimension {nx} must be twice the number of degrees of freedom {ndof}")]
    StateDimension {
        /// Degrees of freedom N.
        ndof: usize,
        /// State dimension given.
        nx: usize,
    },
    /// An augmented state's size does not match the vehicle's state and its disturbance
    /// states ([`crate::DisturbedVehicle`]).
    #[error(
        "augmented state dimension {nz} must be {expected}: the vehicle's state, {current} \
         current component(s) and {force} force component(s)"
    )]
    AugmentedDimension {
        /// NZ given.
        nz: usize,
        /// 2N + current + force.
        expected: usize,
        /// Current states.
        current: usize,
        /// Force states.
        force: usize,
    },
}
