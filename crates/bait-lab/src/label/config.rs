//! Settings of the pseudo-label optimisation (eq. pseudo_label): the prior weights, the
//! smoothness weights and the L-BFGS tolerances. A TOML file holds a `[label]` table with any
//! subset of the fields; unknown keys and invalid values are rejected with the field's dotted
//! name. The defaults and how they were chosen are in `docs/model.md` §10.

use bait::config::{Checker, ConfigError};
use serde::{Deserialize, Serialize};

/// The largest weight of eq. pseudo_label's terms a configuration accepts.
pub const MAX_WEIGHT: f64 = 1e12;

/// The most L-BFGS iterations per sequence a configuration accepts (the default: 3000).
pub const MAX_ITERS: u64 = 1_000_000;

/// Weights and solver settings of eq. pseudo_label.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LabelConfig {
    /// λ_z, weight of the coupling ‖ẑ − z_tgt(φ̂)‖²: a tie-breaker well below the actions'
    /// information about z, so the recorded actions decide ẑ where they are informative
    /// (the filter's own prior, 12.5, makes the labels copy the filter's coupling; see
    /// `docs/model.md` §10).
    pub lambda_z: f64,
    /// λ_φ, weight of the anchor (φ̂ − b_y)²: 1/(2σ²) for the filter's geometric likelihood
    /// σ = 0.1 (`filter.geo_sigma`).
    pub lambda_phi: f64,
    /// Weight of the φ smoothness Σ (φ̂^t − φ̂^{t−1})², across episode boundaries too:
    /// 1/(2 Var) of one step of the filter's Beta kernel at φ = 0.5 (κ = 50).
    pub smooth_phi: f64,
    /// Weight of the z smoothness Σ ‖ẑ^t − ẑ^{t−1}‖², within an episode only: 1/(2σ_z²) for
    /// the OU noise σ_z = 0.1.
    pub smooth_z: f64,
    /// L-BFGS history length.
    pub memory: usize,
    /// Iteration limit per sequence.
    pub max_iters: u64,
    /// Stop when the root-mean-square gradient per variable falls below this.
    pub tol_grad: f64,
    /// Stop when the objective changes by less than this per step of the sequence.
    pub tol_cost: f64,
}

impl Default for LabelConfig {
    fn default() -> Self {
        Self {
            lambda_z: 0.1,
            lambda_phi: 50.0,
            smooth_phi: 100.0,
            smooth_z: 50.0,
            memory: 10,
            max_iters: 3000,
            tol_grad: 1e-7,
            tol_cost: 1e-10,
        }
    }
}

/// The TOML document: a `[label]` table.
#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
struct LabelFile {
    label: LabelConfig,
}

impl LabelConfig {
    /// Parses a TOML document with a `[label]` table (missing keys take their defaults) and
    /// validates it. Errors name the offending key (`label.lambda_z`).
    pub fn from_toml_str(text: &str) -> Result<Self, String> {
        let de = toml::de::Deserializer::parse(text).map_err(|e| e.to_string())?;
        let file: LabelFile =
            serde_path_to_error::deserialize(de).map_err(|e| format!("at `{}`: {}", e.path(), e.inner()))?;
        file.label.validate().map_err(|e| e.to_string())?;
        Ok(file.label)
    }

    /// The settings as a TOML document with a `[label]` table.
    pub fn to_toml_string(&self) -> String {
        toml::to_string(&LabelFile { label: self.clone() }).unwrap_or_default()
    }

    /// Checks every field; the error names the first offending one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let c = Checker::new("label");
        // Sanity bounds on the weights (the defaults are 0.1 to 100): near f64::MAX the
        // objective overflows and the line search never ends.
        c.in_open_closed("lambda_z", self.lambda_z, 0.0, MAX_WEIGHT)?;
        c.in_open_closed("lambda_phi", self.lambda_phi, 0.0, MAX_WEIGHT)?;
        c.in_range("smooth_phi", self.smooth_phi, 0.0, MAX_WEIGHT)?;
        c.in_range("smooth_z", self.smooth_z, 0.0, MAX_WEIGHT)?;
        c.non_negative("tol_grad", self.tol_grad)?;
        c.non_negative("tol_cost", self.tol_cost)?;
        // L-BFGS keeps `memory` pairs of vectors as long as the sequence (typically 3–20).
        c.count_in("memory", self.memory, 1, 1000)?;
        // With zero tolerances a limit of 10^18 iterations runs for ever.
        c.count_in("max_iters", self.max_iters, 1, MAX_ITERS)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_round_trip() {
        let c = LabelConfig::default();
        c.validate().unwrap();
        assert_eq!(LabelConfig::from_toml_str(&c.to_toml_string()).unwrap(), c);
        assert_eq!(LabelConfig::from_toml_str("").unwrap(), c);
    }

    #[test]
    fn bad_values_and_unknown_keys_name_their_field() {
        let e = LabelConfig::from_toml_str("[label]\nlambda_z = 0\n").unwrap_err();
        assert!(e.contains("label.lambda_z"), "{e}");
        for (text, field) in [
            ("lambda_z = 1e308", "label.lambda_z"),
            ("smooth_phi = 1e308", "label.smooth_phi"),
            ("max_iters = 1000000000000000000", "label.max_iters"),
        ] {
            // Each once passed and then hung the labeller.
            let e = LabelConfig::from_toml_str(&format!("[label]\n{text}\n")).unwrap_err();
            assert!(e.contains(field), "{text}: {e}");
        }
        let e = LabelConfig::from_toml_str("[label]\nsmooth_z = -1\n").unwrap_err();
        assert!(e.contains("label.smooth_z"), "{e}");
        let e = LabelConfig::from_toml_str("[label]\nlambda_phi = nan\n").unwrap_err();
        assert!(e.contains("label.lambda_phi"), "{e}");
        let e = LabelConfig::from_toml_str("[label]\nlambda_zz = 1\n").unwrap_err();
        assert!(e.contains("label.lambda_zz"), "{e}");
        let e = LabelConfig::from_toml_str("[label]\nmemory = 0\n").unwrap_err();
        assert!(e.contains("label.memory"), "{e}");
        // Once a capacity overflow in the solver.
        let e = LabelConfig::from_toml_str("[label]\nmemory = 1000000000000000000\n").unwrap_err();
        assert!(e.contains("label.memory"), "{e}");
        LabelConfig::from_toml_str("[label]\nmemory = 1000\n").unwrap();
    }
}
