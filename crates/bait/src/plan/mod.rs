//! The belief-aware MPPI planner (paper §IV-B).

use crate::config::{Checker, ConfigError};
use serde::{Deserialize, Serialize};

/// Parameters of the MPPI planner and its cost terms.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlannerConfig {
    /// Sampled sequences K *[paper: 100]*.
    pub samples: usize,
    /// Horizon H (steps) *[paper: 5]*.
    pub horizon: usize,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self { samples: 100, horizon: 5 }
    }
}

impl PlannerConfig {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let c = Checker::new("planner");
        c.at_least("samples", self.samples, 1)?;
        c.at_least("horizon", self.horizon, 1)
    }
}
