//! # bait — Belief-Aware Influence and Trust
//!
//! The core library of the reference implementation of BAIT (Mun et al.): the repeated
//! two-lane merge world ([`sim`]), the human model and the simulated human ([`human`]), the
//! hierarchical particle filter ([`filter`]), the belief-aware MPPI planner ([`plan`]) and the
//! controllers ([`control`]), and the one closed loop that every driver (the batch runner, the
//! live study, the vehicle bridge) steps ([`session`]). It performs no file or terminal I/O; all randomness comes from
//! generators the caller seeds ([`rng`]).

pub mod config;
pub mod control;
pub mod filter;
pub mod human;
pub mod plan;
pub mod rng;
pub mod session;
pub mod sim;
mod validate;

pub use config::{Config, ConfigError};
