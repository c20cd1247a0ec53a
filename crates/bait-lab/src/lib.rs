//! Experiments for bait.
