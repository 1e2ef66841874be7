//! `event-trigger`: reserved crate of the rov-control workspace.
//!
//! This crate compiles but has no public API yet; its contents are specified in
//! issue #4 of the project tracker (see `ARCHITECTURE.md` for its place in the workspace).
#![forbid(unsafe_code)]
