//! The estimation crate's errors.

/// What can go wrong in a filter's construction, prediction or update. A failed call
/// leaves the filter's state and covariance as they were before it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The model or the measurement model failed (outside its domain, non-finite).
    #[error(transparent)]
    Model(#[from] control_core::Error),
    /// A measurement with a NaN or an infinity (never fused, never gated: refused).
    #[error("measurement component {index} is not finite ({value})")]
    NonFiniteMeasurement {
        /// The component.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// A matrix that must be symmetric positive definite is not (a covariance, a noise
    /// level, an innovation covariance).
    #[error("{what} is not symmetric positive definite{detail}")]
    NotPositiveDefinite {
        /// The matrix.
        what: &'static str,
        /// Where it fails, if known (e.g. ": diagonal entry 2 is -1e-3").
        detail: String,
    },
    /// Every delayed-reading slot holds a pending reading.
    #[error(
        "no free slot for a delayed reading ({slots} slots, all pending): drop a snapshot or build the filter with more (Ekf::with_delayed_slots)"
    )]
    NoFreeSlot {
        /// The filter's slots.
        slots: usize,
    },
    /// A snapshot that was already used or dropped (or is of another filter).
    #[error("snapshot of sample {sample} is not pending (already fused or dropped)")]
    UnknownSnapshot {
        /// The sample it was taken at.
        sample: usize,
    },
    /// A setting outside its admissible range.
    #[error("estimator setting `{field}` = {value}: {reason}")]
    InvalidSetting {
        /// The field.
        field: &'static str,
        /// Its value.
        value: f64,
        /// Why it is refused.
        reason: &'static str,
    },
}
