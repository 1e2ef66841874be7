//! # nn-infer
//!
//! Small dense neural networks for control loops, such as the paper's outer-loop DNN
//! (Sec. 3.1.1: 20 inputs, four hidden layers of 30 ReLU neurons, 5 linear outputs).
//!
//! Part of rov-control, built around the paper "Optimized Trajectory Tracking for ROVs
//! Using DNN + ENMPC Strategy" (equation, table and figure numbers below are the paper's;
//! the project's copy of the paper carries no author list, venue or year, so it is cited
//! by title). How the project reads the paper where it is silent or inconsistent is
//! `docs/reproduction.md` in the repository.
//!
//! - [`Mlp`] of [`Dense`] layers with [`Activation`]s (identity, ReLU, tanh, sigmoid),
//!   optional input/output normalisation ([`Affine`]) and output clipping ([`Bounds`]).
//!   [`Mlp::forward`] writes into buffers allocated at construction: **no heap allocation
//!   per call**. Inference is `no_std` + `alloc`.
//! - Weight I/O (feature `std`, default): the crate's JSON format ([`MlpFile`]) and
//!   **safetensors import** for PyTorch `nn.Sequential` models ([`Mlp::from_safetensors`]),
//!   plus export. Malformed files give typed errors.
//! - Training (feature `train`): MSE, Adam, mini-batches, seeded shuffling (bit-for-bit
//!   reproducible), a validation split, per-epoch loss history, early stopping
//!   (`train::train`; the module is documented when the feature is on, as on docs.rs).
//!
//! ## Example
//! ```
//! use nn_infer::{Activation, Mlp};
//! let mut net = Mlp::random(&[20, 30, 30, 30, 30, 5], Activation::Relu, Activation::Identity, 7).unwrap();
//! let x = [0.1; 20];
//! let mut y = [0.0; 5];
//! net.forward(&x, &mut y).unwrap();
//! assert!(y.iter().all(|v| v.is_finite()));
//! # #[cfg(feature = "std")] {
//! let text = net.to_json();
//! let mut back = Mlp::from_json(&text).unwrap();
//! let mut y2 = [0.0; 5];
//! back.forward(&x, &mut y2).unwrap();
//! assert_eq!(y, y2); // JSON round-trips every bit
//! # }
//! ```
//!
//! ## Features
//! - `std` (default): weight files (serde JSON, safetensors).
//! - `train`: training (implies `std`).
#![cfg_attr(not(feature = "std"), no_std)]
// One audited `unsafe` call: the run-time-dispatched AVX2/FMA forward kernel (mlp.rs).
#![deny(unsafe_code)]
#![cfg_attr(docsrs, feature(doc_cfg))]

extern crate alloc;

mod error;
#[cfg(feature = "std")]
mod io;
mod mlp;
/// The seeded generator used for initialisation and shuffling (from `control-core`).
pub use control_core::rng;
#[cfg(feature = "train")]
#[cfg_attr(docsrs, doc(cfg(feature = "train")))]
pub mod train;

pub use error::Error;
#[cfg(feature = "std")]
pub use io::{JSON_FORMAT, JSON_VERSION, LayerFile, MAX_WEIGHT_FILE_BYTES, MlpFile};
pub use mlp::{Activation, Affine, Bounds, Dense, MAX_LAYER_WEIGHTS, MAX_SCALE, MIN_SCALE, Mlp};

/// The README's examples, compiled and run as doctests (so the crate page on crates.io
/// never shows a snippet that does not build).
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
