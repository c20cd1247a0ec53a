//! BAIT on a vehicle over ROS 2, in pure Rust (ros2-client + RustDDS, no ROS installation).
//!
//! The node ([`node::BaitNode`]) subscribes to the ego and human-car odometry
//! (`nav_msgs/msg/Odometry`) and an emergency stop (`std_msgs/msg/Bool`), turns map poses
//! into the model's road frame ([`input::RoadFrame`]), drives the one closed loop of
//! [`bait::session::Session`] at the control period ([`bridge::Bridge`]), and publishes an
//! `ackermann_msgs/msg/AckermannDriveStamped` command, a `diagnostic_msgs/msg/DiagnosticArray`
//! and, when configured, PACMod 3 commands. A watchdog, an e-stop latch and a planning
//! fallback keep it safe; every step goes to the same records as `bait run`.
//!
//! [`demo`] runs the node against a simulated vehicle and a simulated human-car node
//! ([`sim`]) over DDS inside a network namespace of its own ([`netns`]).

pub mod bridge;
pub mod config;
pub mod demo;
pub mod input;
pub mod msg;
pub mod netns;
pub mod node;
pub mod sim;

pub use config::RosConfig;
