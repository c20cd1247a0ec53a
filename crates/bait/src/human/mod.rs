//! The human side: cost features r̄, the Boltzmann policy (eq. boltzmann_policy), the latent
//! kernels (eq. z_ou, the mixture-Beta φ kernel, eq. belief_proxy) and the simulated human.

pub mod features;
pub mod latent;
pub mod policy;
pub mod simulated;

pub use features::{FeatureModel, Features, N_FEATURES};
pub use latent::{entropy_bits, BetaKernel, YieldProxy};
pub use simulated::SimulatedHuman;
