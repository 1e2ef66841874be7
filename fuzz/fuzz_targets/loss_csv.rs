//! The CSV reader of the loss file must return Ok or a typed error on any input, never panic. The body is in
//! `fuzz/harness.rs`, which `tests/fuzz_corpus.rs` also replays over the corpus on stable.
#![no_main]

#[path = "../harness.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::loss_csv(data));
