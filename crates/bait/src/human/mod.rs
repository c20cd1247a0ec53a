//! The human side: cost features r̄, the Boltzmann policy (eq. boltzmann_policy), the latent
//! kernels (eq. z_ou, the mixture-Beta φ kernel, eq. belief_proxy), the simulated human and
//! the [`HumanAgent`] interface through which the runner drives any human.

pub mod agent;
mod config;
pub mod features;
pub mod latent;
pub mod policy;
pub mod simulated;

pub use agent::{EpisodeEnd, GroundTruth, HumanAgent, HumanView, SimulatedAgent};
pub use config::{
    HumanModelConfig, SimulatedHumanConfig, MAX_ACTIONS, MAX_ETA, MAX_FEATURE_WEIGHT, MAX_YIELD_GAIN,
    MAX_Z_WEIGHT, MIN_FEATURE_SCALE,
};
pub use features::{FeatureModel, Features, N_FEATURES};
pub use latent::{entropy_bits, BetaKernel, YieldProxy};
pub use simulated::SimulatedHuman;
