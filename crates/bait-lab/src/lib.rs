//! # bait-lab — experiments for bait
//!
//! The runner (trials × episodes × controllers, in parallel), the per-step and per-episode
//! records, the estimation metrics of Table I, the statistics, figures and report.

pub mod stats;
