//! The error type shared by every model and helper in `control-core`.

/// Errors raised by models, integrators, Jacobians and polytopes.
///
/// Every variant names the quantity it is about (`what`) and, where there is one, the
/// offending value, so that a message reads on its own: `"pitch theta = 1.6 is outside its
/// domain: |theta| must stay below pi/2 (Euler-angle singularity)"`.
///
/// The strings are `&'static str` so that the type needs no allocator.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// Two sizes that must agree do not.
    #[error("{what}: expected dimension {expected}, got {got}")]
    DimensionMismatch {
        /// What was being sized.
        what: &'static str,
        /// The size that was required.
        expected: usize,
        /// The size that was given.
        got: usize,
    },
    /// A NaN or an infinity was found where a finite number is required.
    #[error("{what}: non-finite value {value} at index {index}")]
    NonFinite {
        /// Which input held the value.
        what: &'static str,
        /// Position of the value inside that input.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// A state or input lies outside the set where the model is defined.
    #[error("{what} = {value} is outside its domain: {reason}")]
    OutOfDomain {
        /// The quantity that left its domain.
        what: &'static str,
        /// Its value.
        value: f64,
        /// Why the value is not allowed.
        reason: &'static str,
    },
    /// A parameter or setting is not admissible.
    #[error("invalid parameter {what} = {value}: {reason}")]
    InvalidParameter {
        /// The parameter's name.
        what: &'static str,
        /// Its value.
        value: f64,
        /// Why the value is not allowed.
        reason: &'static str,
    },
    /// A matrix that must be invertible is (numerically) singular.
    #[error("{what} is singular or not invertible")]
    Singular {
        /// The matrix.
        what: &'static str,
    },
    /// A polytope has no points.
    #[error("polytope is empty: {reason}")]
    EmptyPolytope {
        /// Which faces contradict each other.
        reason: &'static str,
    },
}

/// Returns an error naming the first non-finite entry of `values`.
///
/// # Errors
/// [`Error::NonFinite`] with `what`, the index and the value of the first NaN or infinity.
///
/// ```
/// use control_core::{check_finite, Error};
/// assert!(check_finite("x", &[1.0, 2.0]).is_ok());
/// assert!(matches!(check_finite("x", &[1.0, f64::NAN]), Err(Error::NonFinite { index: 1, .. })));
/// ```
#[inline]
pub fn check_finite(what: &'static str, values: &[f64]) -> Result<(), Error> {
    if all_finite(values) {
        return Ok(());
    }
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(Error::NonFinite {
            what,
            index,
            value: values[index],
        }),
        None => Ok(()),
    }
}

/// Whether every value is finite (no NaN, no infinity).
///
/// Branch-free, so the compiler vectorises it (an early-exit search does not vectorise);
/// the hot paths (every model evaluation, every QP) check with it and look for the
/// offending entry only when it fails.
///
/// ```
/// use control_core::all_finite;
/// assert!(all_finite(&[1.0, -2.0, 1e300]));
/// assert!(!all_finite(&[1.0, f64::INFINITY]));
/// assert!(!all_finite(&[f64::NAN; 7]));
/// assert!(all_finite(&[]));
/// ```
#[inline]
pub fn all_finite(values: &[f64]) -> bool {
    // v * 0 is 0 for a finite v and NaN otherwise; the comparisons are AND-ed without
    // short-circuit (a packed compare per two or four values).
    values.iter().fold(true, |ok, v| ok & (v * 0.0 == 0.0))
}

/// Returns an error unless `value` is finite and strictly positive.
///
/// # Errors
/// [`Error::NonFinite`] for NaN or infinity, [`Error::InvalidParameter`] for `value <= 0`.
pub fn check_positive(what: &'static str, value: f64) -> Result<(), Error> {
    check_finite(what, &[value])?;
    if value <= 0.0 {
        return Err(Error::InvalidParameter {
            what,
            value,
            reason: "must be strictly positive",
        });
    }
    Ok(())
}
