//! The repeated two-lane merge world (SPEC §1): vehicles, collision, road and scenario.

pub mod collision;
mod config;
pub mod trig;
pub mod vehicle;
pub mod world;

pub use collision::OrientedRect;
pub use config::{
    CarConfig, WorldConfig, CAR_SIZE_RANGE, MAX_PENALTY, MAX_STEER, MAX_SUBSTEPS, MIN_DT, MIN_SPEED_MAX,
    MIN_STEER_MAX,
};
pub use vehicle::{Control, VehicleParams, VehicleState};
pub use world::{EpisodeOutcome, JointState, Road, StepEvent, Transition, World};
