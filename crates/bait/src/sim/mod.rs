//! The repeated two-lane merge world (SPEC §1): vehicles, collision, road and scenario.

pub mod collision;
pub mod vehicle;
pub mod world;

pub use collision::OrientedRect;
pub use vehicle::{Control, VehicleParams, VehicleState};
pub use world::{EpisodeOutcome, JointState, Road, StepEvent, World};
