//! Errors of network construction, evaluation and weight files.

use alloc::string::String;

/// Why a network could not be built, evaluated or loaded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A size does not match.
    #[error("{what}: expected {expected}, got {got}")]
    Shape {
        /// What was being sized (e.g. "layer 2 weights (rows = outputs)").
        what: String,
        /// Expected size.
        expected: usize,
        /// Given size.
        got: usize,
    },
    /// A NaN or infinity in weights, normalisation or input.
    #[error("{what}: non-finite value {value} at index {index}")]
    NonFinite {
        /// Where.
        what: String,
        /// Index in that array.
        index: usize,
        /// The value.
        value: f64,
    },
    /// A parameter that must be positive or ordered is not.
    #[error("invalid {what}: {reason}")]
    Invalid {
        /// What.
        what: String,
        /// Why.
        reason: String,
    },
    /// A weight file could not be parsed.
    #[error("malformed weight file: {0}")]
    Format(String),
    /// A tensor the network needs is missing from the file.
    #[error("weight file lacks tensor {0:?}")]
    MissingTensor(String),
    /// A tensor has an element type the importer does not read.
    #[error("tensor {name:?} has dtype {dtype}; only F32 and F64 are supported")]
    WrongDtype {
        /// Tensor name.
        name: String,
        /// Its dtype as the file names it.
        dtype: String,
    },
}

pub(crate) fn check_finite(what: &str, values: &[f64]) -> Result<(), Error> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(Error::NonFinite {
            what: what.into(),
            index,
            value: values[index],
        }),
        None => Ok(()),
    }
}
