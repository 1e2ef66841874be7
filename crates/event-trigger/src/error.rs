//! Errors of the trigger layer.

/// Why a trigger could not be built or evaluated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A threshold is negative or not finite.
    #[error("trigger threshold sigma = {sigma} must be finite and >= 0")]
    InvalidThreshold {
        /// The rejected threshold.
        sigma: f64,
    },
    /// A trigger selects a component the signal does not have.
    #[error("trigger component {index} is out of range for a signal of length {len}")]
    ComponentOutOfRange {
        /// The selected index.
        index: usize,
        /// The signal's length.
        len: usize,
    },
    /// A setting is not admissible.
    #[error("trigger setting {name} = {value}: {reason}")]
    InvalidSetting {
        /// Setting name.
        name: &'static str,
        /// Its value.
        value: f64,
        /// Why it is rejected.
        reason: &'static str,
    },
}

/// The error of an [`crate::EventTriggered`] wrapper: the trigger's, or the wrapped policy's.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TriggeredError<E> {
    /// The trigger failed.
    #[error(transparent)]
    Trigger(#[from] Error),
    /// The wrapped policy failed when it was asked to solve.
    #[error("wrapped controller failed: {0}")]
    Inner(E),
}
