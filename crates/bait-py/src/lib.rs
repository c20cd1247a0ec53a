//! # bait-py — the `bait` Python package
//!
//! The Rust side of the Python bindings (built by maturin from `pyproject.toml`): the
//! configuration, the filter, the planner, the step API ([`bait::session::Session`]), batch
//! runs, sweeps and the repeated-merge environment behind `bait.gym.RepeatedMergeEnv`
//! ([`env`](mod@env)). The plain-Rust parts live here and are tested with `cargo test`; the pyo3
//! layer (`python`) is compiled only with the `extension-module` feature, which maturin
//! turns on, so a workspace build needs no Python.

pub mod columns;
pub mod env;

#[cfg(feature = "extension-module")]
mod python;
