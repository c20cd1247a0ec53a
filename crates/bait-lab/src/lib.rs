//! # bait-lab — experiments for bait
//!
//! The runner (trials × episodes × controllers, in parallel), the per-step and per-episode
//! records, the estimation metrics of Table I, the statistics, figures and report.

#[cfg(test)]
mod at_once;
pub mod bench;
pub mod budget;
pub mod experiment;
pub mod label;
pub mod metrics;
pub mod paper;
pub mod plot;
pub mod records;
pub mod report;
pub mod reproduce;
pub mod runner;
pub mod stats;
pub mod study;
pub mod summary;
pub mod sweep;
