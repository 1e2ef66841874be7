//! Exact-length arrays for serde (feature `serde`): `#[serde(with =
//! "control_core::serde_exact")]` on a `[f64; N]` field refuses a list with more or fewer
//! entries than N. (Serde's own array impl stops after N elements, and some formats, TOML
//! among them, then drop the rest without a word: `inertia = [0.26, 0.23, 0.37, 999.0]`
//! parsed as three numbers.)

use alloc::vec::Vec;
use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// Deserialises exactly N numbers.
///
/// # Errors
/// The format's `invalid_length` error ("invalid length 4, expected an array of length
/// 3"), or its type error for an entry that is not a number.
pub fn deserialize<'de, D: Deserializer<'de>, const N: usize>(d: D) -> Result<[f64; N], D::Error> {
    let v = Vec::<f64>::deserialize(d)?;
    let len = v.len();
    v.try_into()
        .map_err(|_| D::Error::invalid_length(len, &ExpectedLength(N)))
}

/// Serialises the N numbers as a list.
///
/// # Errors
/// The format's serialisation errors.
pub fn serialize<S: Serializer, const N: usize>(a: &[f64; N], s: S) -> Result<S::Ok, S::Error> {
    a.as_slice().serialize(s)
}

struct ExpectedLength(usize);

impl serde::de::Expected for ExpectedLength {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "an array of length {}", self.0)
    }
}
