//! The node's configuration: DDS domain, topics and their QoS, the map → road transform, the
//! control period, the watchdog, the output adapter and the episode protocol.
//!
//! Loaded from TOML (missing keys take the defaults below, unknown keys are refused) and
//! validated; every error names the dotted path of the offending field, like the model's
//! [`bait::Config`]. `bait ros config` prints the defaults.

use bait::config::{Checker, ConfigError};
use serde::{Deserialize, Serialize};

/// DDS reliability of a topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Reliability {
    /// Retransmitted until acknowledged (ROS 2's default).
    Reliable,
    /// Sent once (ROS 2's sensor-data profile).
    BestEffort,
}

/// DDS durability of a topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Durability {
    /// Late joiners get nothing old.
    Volatile,
    /// Late joiners get the last `depth` samples.
    TransientLocal,
}

/// One topic: its ROS 2 name and QoS.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TopicConfig {
    /// Absolute ROS 2 topic name, e.g. `/bait/ego/odom`.
    pub name: String,
    /// Reliability.
    pub reliability: Reliability,
    /// Durability.
    pub durability: Durability,
    /// History depth (KEEP_LAST).
    pub depth: usize,
}

/// A topic's table as a file gives it: any subset of [`TopicConfig`]'s keys, the rest from
/// that topic's default (each topic has its own, so the type has none).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TopicPatch {
    name: Option<String>,
    reliability: Option<Reliability>,
    durability: Option<Durability>,
    depth: Option<usize>,
}

bait::over_field_default!(TopicPatch => TopicConfig {
    ego_odom_topic = Topics.ego_odom,
    human_odom_topic = Topics.human_odom,
    estop_topic = Topics.estop,
    estop_reset_topic = Topics.estop_reset,
    episode_start_topic = Topics.episode_start,
    command_topic = Topics.command,
    diagnostics_topic = Topics.diagnostics,
    pacmod_steering_topic = Topics.pacmod_steering,
    pacmod_accel_topic = Topics.pacmod_accel,
    pacmod_brake_topic = Topics.pacmod_brake,
    episode_start_service = Services.episode_start,
    estop_reset_service = Services.estop_reset,
});

impl TopicConfig {
    /// `self` with the keys `patch` gives.
    fn patched(self, patch: TopicPatch) -> Self {
        Self {
            name: patch.name.unwrap_or(self.name),
            reliability: patch.reliability.unwrap_or(self.reliability),
            durability: patch.durability.unwrap_or(self.durability),
            depth: patch.depth.unwrap_or(self.depth),
        }
    }

    fn new(name: &str, reliability: Reliability) -> Self {
        Self {
            name: name.to_string(),
            reliability,
            durability: Durability::Volatile,
            depth: 10,
        }
    }

    /// The topic name split into (namespace, base name), as ros2-client wants it.
    pub fn split(&self) -> (&str, &str) {
        match self.name.rfind('/') {
            Some(0) => ("/", &self.name[1..]),
            Some(i) => (&self.name[..i], &self.name[i + 1..]),
            None => ("/", &self.name),
        }
    }

    fn validate(&self, field: &str) -> Result<(), ConfigError> {
        let c = Checker::new(field);
        let name_ok = self.name.starts_with('/')
            && self.name.len() > 1
            && !self.name.ends_with('/')
            && !self.name.contains("//")
            && self.name[1..].split('/').all(|part| {
                part.chars()
                    .next()
                    .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
                    && part.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
            });
        c.require(
            "name",
            name_ok,
            &format!(
                "`{}` is not an absolute ROS 2 topic name (/a/b_c: letters, digits, \
                     underscores; each part starting with a letter or underscore)",
                self.name
            ),
        )?;
        c.count_in("depth", self.depth, 1, 1000)
    }
}

/// Every topic the node uses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Topics {
    /// Ego (robot car) odometry in, `nav_msgs/msg/Odometry` (best effort by default, so that
    /// a publisher with ROS 2's sensor-data profile matches).
    #[serde(deserialize_with = "ego_odom_topic")]
    pub ego_odom: TopicConfig,
    /// Human-car odometry in, `nav_msgs/msg/Odometry` (best effort by default).
    #[serde(deserialize_with = "human_odom_topic")]
    pub human_odom: TopicConfig,
    /// Emergency stop in, `std_msgs/msg/Bool` (true latches the stop).
    #[serde(deserialize_with = "estop_topic")]
    pub estop: TopicConfig,
    /// Emergency-stop reset in, `std_msgs/msg/Bool` (true releases a latched stop once the
    /// e-stop input itself reads false).
    #[serde(deserialize_with = "estop_reset_topic")]
    pub estop_reset: TopicConfig,
    /// Episode start in, `std_msgs/msg/Bool` (true starts the next episode).
    #[serde(deserialize_with = "episode_start_topic")]
    pub episode_start: TopicConfig,
    /// Robot command out, `ackermann_msgs/msg/AckermannDriveStamped`.
    #[serde(deserialize_with = "command_topic")]
    pub command: TopicConfig,
    /// Diagnostics out, `diagnostic_msgs/msg/DiagnosticArray`.
    #[serde(deserialize_with = "diagnostics_topic")]
    pub diagnostics: TopicConfig,
    /// PACMod 3 steering out, `pacmod3_msgs/msg/SteeringCmd`.
    #[serde(deserialize_with = "pacmod_steering_topic")]
    pub pacmod_steering: TopicConfig,
    /// PACMod 3 accelerator out, `pacmod3_msgs/msg/SystemCmdFloat`.
    #[serde(deserialize_with = "pacmod_accel_topic")]
    pub pacmod_accel: TopicConfig,
    /// PACMod 3 brake out, `pacmod3_msgs/msg/SystemCmdFloat`.
    #[serde(deserialize_with = "pacmod_brake_topic")]
    pub pacmod_brake: TopicConfig,
}

impl Default for Topics {
    fn default() -> Self {
        use Reliability::{BestEffort, Reliable};
        Self {
            // Best effort: a best-effort reader matches both a reliable writer and one with
            // ROS 2's sensor-data profile (best effort), which a reliable reader cannot; a lost
            // odometry sample is superseded by the next one anyway.
            ego_odom: TopicConfig::new("/bait/ego/odom", BestEffort),
            human_odom: TopicConfig::new("/bait/human/odom", BestEffort),
            estop: TopicConfig::new("/bait/estop", Reliable),
            estop_reset: TopicConfig::new("/bait/estop_reset", Reliable),
            episode_start: TopicConfig::new("/bait/episode_start", Reliable),
            command: TopicConfig::new("/bait/cmd", Reliable),
            diagnostics: TopicConfig::new("/diagnostics", Reliable),
            pacmod_steering: TopicConfig::new("/pacmod/steering_cmd", Reliable),
            pacmod_accel: TopicConfig::new("/pacmod/accel_cmd", Reliable),
            pacmod_brake: TopicConfig::new("/pacmod/brake_cmd", Reliable),
        }
    }
}

impl Topics {
    fn validate(&self) -> Result<(), ConfigError> {
        let all = [
            ("topics.ego_odom", &self.ego_odom),
            ("topics.human_odom", &self.human_odom),
            ("topics.estop", &self.estop),
            ("topics.estop_reset", &self.estop_reset),
            ("topics.episode_start", &self.episode_start),
            ("topics.command", &self.command),
            ("topics.diagnostics", &self.diagnostics),
            ("topics.pacmod_steering", &self.pacmod_steering),
            ("topics.pacmod_accel", &self.pacmod_accel),
            ("topics.pacmod_brake", &self.pacmod_brake),
        ];
        for (field, t) in all {
            t.validate(field)?;
        }
        for (i, (field, t)) in all.iter().enumerate() {
            if let Some((other, _)) = all[..i].iter().find(|(_, u)| u.name == t.name) {
                return Err(
                    Checker::new(field).err("name", format!("`{}` is already the name of `{other}`", t.name))
                );
            }
        }
        Ok(())
    }
}

/// How ROS 2 services map onto DDS topics; it must match the RMW of the ROS 2 graph.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ServiceMapping {
    /// RPC over DDS "enhanced" (rmw_fastrtps, the default RMW of Humble and Jazzy).
    Enhanced,
    /// The mapping of rmw_cyclonedds.
    Cyclone,
    /// RPC over DDS "basic".
    Basic,
}

/// The node's ROS 2 services (`std_srvs/srv/Trigger`), alternatives to the start and reset
/// topics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Services {
    /// Starts the next episode (refused while one is open or all are done).
    #[serde(deserialize_with = "episode_start_service")]
    pub episode_start: TopicConfig,
    /// Releases a latched emergency stop (refused while the e-stop input reads true).
    #[serde(deserialize_with = "estop_reset_service")]
    pub estop_reset: TopicConfig,
    /// Service mapping of the ROS 2 graph.
    pub mapping: ServiceMapping,
}

impl Default for Services {
    fn default() -> Self {
        Self {
            episode_start: TopicConfig::new("/bait/start_episode", Reliability::Reliable),
            estop_reset: TopicConfig::new("/bait/reset_estop", Reliability::Reliable),
            mapping: ServiceMapping::Enhanced,
        }
    }
}

/// The map → road transform: where the merge lane's frame sits in the map (UTM or local)
/// frame. A map point p becomes the road point R(−heading)·(p − origin)·scale, a map yaw ψ
/// becomes θ = ψ − heading, and a speed v becomes v·scale.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RoadFrameConfig {
    /// Map x of the road origin (m; e.g. a UTM easting).
    pub origin_x: f64,
    /// Map y of the road origin (m; e.g. a UTM northing).
    pub origin_y: f64,
    /// Map yaw of the road's +x axis, the merge lane's direction (rad, counter-clockwise
    /// from map +x).
    pub heading: f64,
    /// Model metres per map metre (1 on a full-size scene; < 1 when a scaled-down scene is
    /// driven on a larger lot, or > 1 the other way round).
    pub scale: f64,
}

impl Default for RoadFrameConfig {
    fn default() -> Self {
        Self {
            origin_x: 0.0,
            origin_y: 0.0,
            heading: 0.0,
            scale: 1.0,
        }
    }
}

/// The safety layer's limits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WatchdogConfig {
    /// An odometry is stale once its last accepted message (each accepted message carries a
    /// newer stamp than the one before) arrived more than this many control periods ago, or
    /// its stamp is older than that (plus `max_clock_skew`) by the node's clock; 1 to 60.
    pub stale_periods: f64,
    /// Largest plausible offset between a publisher's clock and the node's (s, 0 to 60): a
    /// message stamped further ahead of the node's clock is invalid (`future`), one stamped
    /// more than `stale_periods` periods plus this behind is invalid (`late`).
    pub max_clock_skew: f64,
    /// Whether stamps are compared with the node's wall clock at all (`max_clock_skew`);
    /// false for publishers that stamp with another clock (a simulator's `/clock`, a bag
    /// replayed with its own time), which then go stale only by arrival time and repeated
    /// stamps.
    pub check_stamp_clock: bool,
    /// Largest plausible distance between consecutive odometry messages of one car (road
    /// frame, m); a larger jump is invalid.
    pub max_jump: f64,
    /// Largest plausible speed (road frame, m/s); a faster odometry is invalid, and so is a
    /// car that moved farther between two session steps than this speed allows over the time
    /// between their stamps (plus `max_jump`).
    pub max_speed: f64,
    /// How far (m/s, road frame, 0 to 100) a car's measured speed may lie outside its
    /// model's range, [min(0, v_min), v_max] of `world.robot` / `world.human`, before the
    /// odometry is out of the model: the planner would predict a car its dynamics clamp to
    /// v_max, so the node stops instead (at rest is always in range). The default, 1 m/s,
    /// lets a driver or a speed controller overshoot briefly (a stop brakes hard) and stops
    /// for a car the prediction would misplace by more than a metre per decision step.
    pub speed_margin: f64,
    /// Deceleration the stop command asks for (m/s², > 0): the Ackermann `acceleration` of a
    /// stop is −stop_decel.
    pub stop_decel: f64,
    /// Whether a plan that is the planner's fallback (every rollout broke the hard task
    /// constraint, or none had a finite cost, or the input could not be planned from) stops the
    /// car instead of driving the least-violating rollout, as a simulated run does. Off by
    /// default: every rollout is gated mostly with a human close behind after the merge, where
    /// braking is what the worst-case pursuer term warns against (docs/model.md §6). Either
    /// way such plans are counted and logged (`no_safe_plan`).
    pub stop_without_safe_plan: bool,
    /// Planning overruns when the step (filter + plan) takes longer than this fraction of the
    /// control period, in [0.01, 1]; the last safe plan's next action is used instead.
    pub plan_budget: f64,
    /// Overruns in a row after which the node stops the car (1 to 100): the last safe plan
    /// grows older with every overrun. A stop also comes once that plan is used up.
    pub max_overruns: u32,
    /// A tick more than this many periods after the session's last step (a stall, skipped
    /// ticks) re-anchors the session ([`bait::session::Session::resync`]) instead of stepping
    /// it across the gap; in (1, 10].
    pub max_tick_gap: f64,
    /// Accepted deviation of an orientation quaternion's norm from 1, in (0, 0.9]; the yaw is
    /// read without assuming a unit quaternion, so this screens out garbage only.
    pub quaternion_tolerance: f64,
    /// With a value > 0, the e-stop topic must deliver a message at least every this many
    /// periods (a heartbeat, true or false): until the first one the node keeps the car
    /// stopped, and a heartbeat that stops latches the e-stop (reset once it is back);
    /// 0 (the default) does not require one. Otherwise 2 to 60.
    pub estop_heartbeat_periods: f64,
}

impl Default for WatchdogConfig {
    fn default() -> Self {
        Self {
            stale_periods: 2.0,
            max_clock_skew: 0.5,
            check_stamp_clock: true,
            max_jump: 5.0,
            max_speed: 10.0,
            speed_margin: 1.0,
            stop_decel: 3.0,
            stop_without_safe_plan: false,
            plan_budget: 1.0,
            max_overruns: 3,
            max_tick_gap: 1.5,
            quaternion_tolerance: 0.5,
            estop_heartbeat_periods: 0.0,
        }
    }
}

/// Which low-level command the node sends besides the Ackermann command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Adapter {
    /// Only `ackermann_msgs/msg/AckermannDriveStamped`.
    Ackermann,
    /// Also PACMod 3 steering, accelerator and brake commands.
    Pacmod3,
}

/// The largest `output.steering_ratio` (steering-wheel angle per road-wheel angle).
pub const MAX_STEERING_RATIO: f64 = 1000.0;

/// The range of `output.accel_full` and `output.brake_full` (m/s² at full pedal): a road car
/// gives a few m/s²; near 0 any command would be a full pedal (the pedal is the acceleration
/// over this, clamped to 1).
pub const PEDAL_FULL_RANGE: (f64, f64) = (0.1, 100.0);

/// The range of `output.steering_rate` (rad/s of the steering wheel): a wheel turns at a few
/// rad/s; near 0 the car could not steer.
pub const STEERING_RATE_RANGE: (f64, f64) = (0.01, 100.0);

/// The output adapter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputConfig {
    /// `ackermann` or `pacmod3`.
    pub adapter: Adapter,
    /// `header.frame_id` of every message the node publishes (the car's body frame).
    pub frame_id: String,
    /// Steering-wheel angle per road-wheel angle (PACMod steers the wheel).
    pub steering_ratio: f64,
    /// Steering-wheel rate limit sent to PACMod (rad/s).
    pub steering_rate: f64,
    /// Acceleration (m/s²) at full accelerator pedal (command 1.0).
    pub accel_full: f64,
    /// Deceleration (m/s²) at full brake (command 1.0).
    pub brake_full: f64,
}

impl Default for OutputConfig {
    fn default() -> Self {
        Self {
            adapter: Adapter::Ackermann,
            frame_id: "base_link".to_string(),
            steering_ratio: 16.0,
            steering_rate: 3.3,
            accel_full: 2.0,
            brake_full: 3.0,
        }
    }
}

/// The whole node.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RosConfig {
    /// DDS domain id (ROS_DOMAIN_ID), 0–232.
    pub domain_id: u16,
    /// ROS 2 node name.
    pub node_name: String,
    /// Controller that drives the car (see `bait controllers`).
    pub controller: String,
    /// Trial index: picks the controller's and the filter's random streams, as in `bait run`.
    pub trial: usize,
    /// Control period Δt (s); on a vehicle it should equal the model's `world.dt`.
    pub period: f64,
    /// `header.frame_id` that odometry must carry (the map frame).
    pub frame_id: String,
    /// End an episode as soon as the robot has merged (as well as on its step count).
    pub end_on_merge: bool,
    /// A start request (topic or service) that has not started an episode within this many
    /// control periods (the odometry is down or stale meanwhile) expires; 1 to 3600, at most
    /// an hour. An emergency stop clears a pending request too.
    pub start_timeout_periods: f64,
    /// Longest sleep of the node's loop between two reads of its subscriptions (s, 0.1 ms to
    /// 0.1 s): how late a message can be read after it arrived.
    pub poll_interval: f64,
    /// Most messages read from one subscription in one read (1 to 1 000 000); the rest wait
    /// for the next read, so a flood cannot hold the loop.
    pub drain_limit: usize,
    /// Read errors (undecodable samples) of one subscription after which one read gives up
    /// (1 to 1 000 000).
    pub drain_error_limit: u64,
    /// Control periods for which a node whose episodes are all done, or that was told to stop
    /// (Ctrl-C, SIGTERM), keeps publishing a stop (and its diagnostics) before it exits: the
    /// car is left commanded to stop, and the final diagnostics (`episodes_done`) are sent more
    /// than once, so a subscriber that misses one sample still sees the end. 0 exits at once;
    /// at most 60 s in all (`final_stop_periods` × `period`). A second signal ends the hold.
    pub final_stop_periods: u32,
    /// Only the loopback interface carries DDS (discovery and data); turn off to reach other
    /// machines of the vehicle's network.
    pub loopback_only: bool,
    /// Topics and QoS.
    pub topics: Topics,
    /// Services.
    pub services: Services,
    /// Map → road transform.
    pub road: RoadFrameConfig,
    /// Safety limits.
    pub watchdog: WatchdogConfig,
    /// Output adapter.
    pub output: OutputConfig,
}

impl Default for RosConfig {
    fn default() -> Self {
        Self {
            domain_id: 0,
            node_name: "bait".to_string(),
            controller: "bait-adapt".to_string(),
            trial: 0,
            period: 1.0,
            frame_id: "map".to_string(),
            end_on_merge: true,
            start_timeout_periods: 10.0,
            poll_interval: 0.002,
            drain_limit: 10_000,
            drain_error_limit: 1000,
            final_stop_periods: 5,
            loopback_only: true,
            topics: Topics::default(),
            services: Services::default(),
            road: RoadFrameConfig::default(),
            watchdog: WatchdogConfig::default(),
            output: OutputConfig::default(),
        }
    }
}

/// The largest magnitude of the road frame's origin in the map frame (m): `road.origin_x`,
/// `road.origin_y`.
pub const MAX_ORIGIN: f64 = 1e9;

/// The shortest control period a node accepts (s).
pub const MIN_PERIOD: f64 = 1e-3;
/// The longest control period a node accepts (s).
pub const MAX_PERIOD: f64 = 60.0;
/// The longest time an odometry may stay fresh, `watchdog.stale_periods` × `period` (s).
pub const MAX_STALE_AFTER: f64 = 3600.0;
/// The longest stop hold before a node exits, `final_stop_periods` × `period` (s).
pub const MAX_FINAL_STOP: f64 = 60.0;
/// The longest a start request may wait, `start_timeout_periods` × `period` (s).
pub const MAX_START_TIMEOUT: f64 = 3600.0;

/// Why a node configuration could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum RosConfigError {
    /// The TOML did not parse or named an unknown key.
    #[error("{0}")]
    Parse(String),
    /// A value is out of range.
    #[error("{0}")]
    Invalid(#[from] ConfigError),
}

impl RosConfig {
    /// Parses a TOML document (missing keys take their defaults) and validates it.
    pub fn from_toml_str(text: &str) -> Result<Self, RosConfigError> {
        let de = toml::de::Deserializer::parse(text).map_err(|e| RosConfigError::Parse(e.to_string()))?;
        let cfg: RosConfig = serde_path_to_error::deserialize(de)
            .map_err(|e| RosConfigError::Parse(format!("at `{}`: {}", e.path(), e.inner())))?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// The configuration as TOML.
    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }

    /// Checks every field; the error names the first offending one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let c = Checker::new("");
        c.count_in("domain_id", self.domain_id, 0, 232)?;
        let node_ok = self
            .node_name
            .chars()
            .next()
            .is_some_and(|c| c.is_ascii_alphabetic())
            && self
                .node_name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_');
        c.require(
            "node_name",
            node_ok,
            &format!(
                "`{}` is not a ROS 2 node name (a letter, then letters, digits, underscores)",
                self.node_name
            ),
        )?;
        c.require(
            "controller",
            bait::control::ControllerKind::from_name(&self.controller).is_some(),
            &format!("unknown controller `{}`", self.controller),
        )?;
        // From 1 ms (a shorter period rounds to a zero-length tick) to a minute.
        c.in_range("period", self.period, MIN_PERIOD, MAX_PERIOD)?;
        c.require("frame_id", !self.frame_id.is_empty(), "must not be empty")?;
        self.topics.validate()?;
        self.services.episode_start.validate("services.episode_start")?;
        self.services.estop_reset.validate("services.estop_reset")?;
        Checker::new("services.estop_reset").require(
            "name",
            self.services.episode_start.name != self.services.estop_reset.name,
            "must differ from services.episode_start.name",
        )?;
        let road = Checker::new("road");
        // A map is at most planet-sized (UTM northings are below 1e7 m): beyond, a pose's
        // offset from the origin times the scale overflowed, and every odometry was refused.
        road.in_range("origin_x", self.road.origin_x, -MAX_ORIGIN, MAX_ORIGIN)?;
        road.in_range("origin_y", self.road.origin_y, -MAX_ORIGIN, MAX_ORIGIN)?;
        road.finite("heading", self.road.heading)?;
        // Bounded so that a map speed (model speed / scale) stays finite as a message's f32.
        road.in_range("scale", self.road.scale, 1e-3, 1e3)?;
        let (w, watchdog) = (&self.watchdog, Checker::new("watchdog"));
        // At least a period (below, an odometry sampled at the control period, the slowest
        // the loop can use, would be stale between samples); at most 60 (older data is not
        // the "current" state of a car the loop steers once a period).
        watchdog.in_range("stale_periods", w.stale_periods, 1.0, 60.0)?;
        watchdog.require(
            "stale_periods",
            self.stale_after() <= MAX_STALE_AFTER,
            &format!(
                "stale_periods × period = {} s; an odometry may stay fresh at most {MAX_STALE_AFTER} s",
                self.stale_after()
            ),
        )?;
        watchdog.in_range("max_clock_skew", w.max_clock_skew, 0.0, 60.0)?;
        watchdog.positive("max_jump", w.max_jump)?;
        watchdog.positive("max_speed", w.max_speed)?;
        watchdog.in_range("speed_margin", w.speed_margin, 0.0, 100.0)?;
        // m/s²: a car brakes at about 10.
        watchdog.in_open_closed("stop_decel", w.stop_decel, 0.0, 100.0)?;
        // A step longer than the period is late for the next tick; a budget below 1 % of it
        // would call every step an overrun.
        watchdog.in_range("plan_budget", w.plan_budget, 0.01, 1.0)?;
        watchdog.count_in("max_overruns", w.max_overruns, 1, 100)?;
        // Above one period (a tick is never early), at most 10.
        watchdog.in_open_closed("max_tick_gap", w.max_tick_gap, 1.0, 10.0)?;
        watchdog.in_open_closed("quaternion_tolerance", w.quaternion_tolerance, 0.0, 0.9)?;
        watchdog.in_range("estop_heartbeat_periods", w.estop_heartbeat_periods, 0.0, 60.0)?;
        watchdog.require(
            "estop_heartbeat_periods",
            w.estop_heartbeat_periods == 0.0 || w.estop_heartbeat_periods >= 2.0,
            &format!(
                "must be 0 (no heartbeat) or at least 2 periods (a silence that long latches the e-stop, \
                 which one late message must not), got {}",
                w.estop_heartbeat_periods
            ),
        )?;
        let (o, output) = (&self.output, Checker::new("output"));
        output.require("frame_id", !o.frame_id.is_empty(), "must not be empty")?;
        // Road cars steer at 10–25 wheel turns per road-wheel turn; a ratio near the largest
        // float made a steering-wheel command of +∞.
        output.in_open_closed("steering_ratio", o.steering_ratio, 0.0, MAX_STEERING_RATIO)?;
        let ((p_lo, p_hi), (s_lo, s_hi)) = (PEDAL_FULL_RANGE, STEERING_RATE_RANGE);
        output.in_range("steering_rate", o.steering_rate, s_lo, s_hi)?;
        output.in_range("accel_full", o.accel_full, p_lo, p_hi)?;
        output.in_range("brake_full", o.brake_full, p_lo, p_hi)?;
        // Durations in periods, checked last: a long period is refused by the field it makes
        // too long, once the fields checked above are known to be valid.
        c.in_range("start_timeout_periods", self.start_timeout_periods, 1.0, 3600.0)?;
        c.require(
            "start_timeout_periods",
            self.start_timeout() <= MAX_START_TIMEOUT,
            &format!(
                "start_timeout_periods × period = {} s; a start request may wait at most {MAX_START_TIMEOUT} s",
                self.start_timeout()
            ),
        )?;
        let final_stop = f64::from(self.final_stop_periods) * self.period;
        c.require(
            "final_stop_periods",
            final_stop <= MAX_FINAL_STOP,
            &format!(
                "final_stop_periods × period = {final_stop} s; the stop hold before exit may last at most {MAX_FINAL_STOP} s"
            ),
        )?;
        c.in_range("poll_interval", self.poll_interval, 1e-4, 0.1)?;
        c.count_in("drain_limit", self.drain_limit, 1, 1_000_000)?;
        c.count_in("drain_error_limit", self.drain_error_limit, 1, 1_000_000)?;
        Ok(())
    }

    /// How long an odometry stays fresh (s).
    pub fn stale_after(&self) -> f64 {
        self.watchdog.stale_periods * self.period
    }

    /// How long a start request waits for fresh odometry (s).
    pub fn start_timeout(&self) -> f64 {
        self.start_timeout_periods * self.period
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The field a refused configuration names (or the parse error's message).
    fn field(text: &str) -> String {
        match RosConfig::from_toml_str(text).unwrap_err() {
            RosConfigError::Invalid(e) => e.field,
            RosConfigError::Parse(m) => m,
        }
    }

    #[test]
    fn defaults_round_trip_and_validate() {
        let cfg = RosConfig::default();
        cfg.validate().unwrap();
        assert_eq!(RosConfig::from_toml_str(&cfg.to_toml_string()).unwrap(), cfg);
    }

    #[test]
    fn a_topic_table_may_be_given_in_part() {
        // Renaming one topic to the vehicle's once meant copying its QoS keys too.
        let cfg = RosConfig::from_toml_str(
            "[topics.ego_odom]\nname = \"/vehicle/odom\"\n[topics.command]\ndepth = 3\n\
             [services.estop_reset]\nname = \"/vehicle/reset\"\n",
        )
        .unwrap();
        let d = RosConfig::default();
        let mut expected = d.clone();
        expected.topics.ego_odom.name = "/vehicle/odom".into();
        expected.topics.command.depth = 3;
        expected.services.estop_reset.name = "/vehicle/reset".into();
        assert_eq!(cfg, expected);
        // The rest is that topic's own default: the odometry stays best effort, the command
        // reliable.
        assert_ne!(d.topics.ego_odom.reliability, d.topics.command.reliability);
        assert_eq!(cfg.topics.ego_odom.reliability, d.topics.ego_odom.reliability);
        assert_eq!(cfg.topics.command.name, d.topics.command.name);
        assert!(field("[topics.estop]\ndepthh = 3").contains("topics.estop"));
        assert_eq!(field("[topics.estop]\ndepth = 0"), "topics.estop.depth");
    }

    #[test]
    fn errors_name_the_field() {
        assert_eq!(field("period = -1.0"), "period");
        assert_eq!(field("[watchdog]\nstale_periods = nan"), "watchdog.stale_periods");
        assert_eq!(field("[road]\nscale = 0.0"), "road.scale");
        assert_eq!(field("[topics.ego_odom]\nname = \"odom\"\nreliability = \"reliable\"\ndurability = \"volatile\"\ndepth = 5"), "topics.ego_odom.name");
        assert_eq!(field("[topics.command]\nname = \"/bait/ego/odom\"\nreliability = \"reliable\"\ndurability = \"volatile\"\ndepth = 5"), "topics.command.name");
        assert_eq!(field("controller = \"nope\""), "controller");
        assert!(field("[output]\nadapter = \"can\"").contains("output.adapter"));
        assert!(field("[watchdog]\nstale = 1.0").contains("watchdog"));
        assert!(field("final_stop_periods = -1").contains("final_stop_periods"));
        assert_eq!(field("domain_id = 233"), "domain_id");
    }

    #[test]
    fn values_that_would_overflow_a_duration_or_a_message_are_refused() {
        // Each of these once passed validation and then panicked or published infinities.
        assert_eq!(field("period = 1e-10"), "period");
        assert_eq!(
            field("[watchdog]\nstale_periods = 1e20"),
            "watchdog.stale_periods"
        );
        assert_eq!(
            field("period = 60.0\n[watchdog]\nstale_periods = 61.0"),
            "watchdog.stale_periods"
        );
        assert_eq!(field("[watchdog]\nstop_decel = 1e39"), "watchdog.stop_decel");
        assert_eq!(field("[road]\nscale = 1e-300"), "road.scale");
        // A far origin made every pose's road-frame offset infinite (every odometry refused).
        assert_eq!(field("[road]\norigin_x = 1e308"), "road.origin_x");
        assert_eq!(field("[road]\norigin_y = -1e10"), "road.origin_y");
        RosConfig::from_toml_str("[road]\norigin_x = 5e6\norigin_y = -1e9").unwrap();
        let edge = "period = 0.001\n[road]\nscale = 0.001\n[watchdog]\nstop_decel = 100.0";
        RosConfig::from_toml_str(edge).unwrap();
        let slow = "period = 60.0\nfinal_stop_periods = 1\n[watchdog]\nstale_periods = 60.0";
        RosConfig::from_toml_str(slow).unwrap();
    }

    #[test]
    fn errors_read_like_the_model_configs() {
        let shown = |text: &str| RosConfig::from_toml_str(text).unwrap_err().to_string();
        assert_eq!(
            shown("period = 120.0"),
            "invalid value for `period`: must lie in [0.001, 60], got 120"
        );
        assert_eq!(
            shown("[watchdog]\nmax_speed = -2.5e-300"),
            "invalid value for `watchdog.max_speed`: must be > 0, got -2.5e-300"
        );
        assert_eq!(
            shown("[topics.command]\nname = \"/bait/cmd\"\nreliability = \"reliable\"\ndurability = \"volatile\"\ndepth = 0"),
            "invalid value for `topics.command.depth`: must be in 1..=1000, got 0"
        );
    }

    #[test]
    fn topic_names_split_into_namespace_and_base() {
        let t = TopicConfig::new("/bait/ego/odom", Reliability::Reliable);
        assert_eq!(t.split(), ("/bait/ego", "odom"));
        let t = TopicConfig::new("/diagnostics", Reliability::Reliable);
        assert_eq!(t.split(), ("/", "diagnostics"));
    }

    #[test]
    fn values_that_break_the_loop_are_refused() {
        let accepted: Vec<&str> = [
            // Ctrl-C/SIGTERM then held the node for 136 years (the hold ignored the signal
            // unless the episodes were all done, and a second Ctrl-C did nothing).
            "final_stop_periods = 4294967295",
            // An odometry was stale 1 ns after it arrived: the car never drove, and nothing
            // said why beyond "stale (0 ms old)".
            "[watchdog]\nstale_periods = 1e-9",
            // Odometry an hour old still drove the car.
            "[watchdog]\nstale_periods = 3600.0",
            // Every step "overran": the car drove open loop on an old plan for ever (see
            // bridge::tests::planning_that_always_overruns_ends_in_a_stop).
            "[watchdog]\nplan_budget = 1e-300",
        ]
        .into_iter()
        .filter(|text| RosConfig::from_toml_str(text).is_ok())
        .collect();
        assert!(accepted.is_empty(), "accepted: {accepted:?}");
    }

    #[test]
    fn the_new_limits_name_their_fields() {
        assert_eq!(field("final_stop_periods = 61"), "final_stop_periods");
        assert_eq!(
            field("period = 0.1\nfinal_stop_periods = 601"),
            "final_stop_periods"
        );
        RosConfig::from_toml_str("period = 0.1\nfinal_stop_periods = 600").unwrap();
        assert_eq!(field("[watchdog]\nplan_budget = 1.5"), "watchdog.plan_budget");
        assert_eq!(field("[watchdog]\nmax_overruns = 0"), "watchdog.max_overruns");
        assert_eq!(field("[watchdog]\nmax_tick_gap = 1.0"), "watchdog.max_tick_gap");
        assert_eq!(
            field("[watchdog]\nmax_clock_skew = -1.0"),
            "watchdog.max_clock_skew"
        );
        assert_eq!(
            field("[watchdog]\nquaternion_tolerance = 1.0"),
            "watchdog.quaternion_tolerance"
        );
        assert_eq!(
            field("[watchdog]\nestop_heartbeat_periods = 0.5"),
            "watchdog.estop_heartbeat_periods"
        );
        assert_eq!(
            field("[watchdog]\nestop_heartbeat_periods = 1.5"),
            "watchdog.estop_heartbeat_periods"
        );
        assert_eq!(field("start_timeout_periods = 0.5"), "start_timeout_periods");
        assert_eq!(
            field("period = 60.0\nfinal_stop_periods = 1\nstart_timeout_periods = 61.0"),
            "start_timeout_periods"
        );
        assert_eq!(field("poll_interval = 1.0"), "poll_interval");
        assert_eq!(field("drain_limit = 0"), "drain_limit");
        assert_eq!(field("drain_error_limit = 0"), "drain_error_limit");
        assert_eq!(field("[output]\nframe_id = \"\""), "output.frame_id");
        assert_eq!(
            field("[output]\nsteering_ratio = 1.7e308"),
            "output.steering_ratio"
        );
        assert_eq!(
            field("[output]\nsteering_ratio = 1000.5"),
            "output.steering_ratio"
        );
        // Near 0, any acceleration was a full pedal.
        assert_eq!(field("[output]\naccel_full = 1e-300"), "output.accel_full");
        assert_eq!(field("[output]\nbrake_full = 1e-3"), "output.brake_full");
        assert_eq!(field("[output]\nsteering_rate = 1e-9"), "output.steering_rate");
        assert_eq!(field("[output]\naccel_full = 1e9"), "output.accel_full");
        let mut at_bound = RosConfig::default();
        at_bound.output.steering_ratio = MAX_STEERING_RATIO;
        at_bound.output.accel_full = PEDAL_FULL_RANGE.0;
        at_bound.output.brake_full = PEDAL_FULL_RANGE.1;
        at_bound.output.steering_rate = STEERING_RATE_RANGE.0;
        at_bound.validate().unwrap();
    }

    #[test]
    fn odometry_is_read_best_effort_and_the_safety_topics_reliably_by_default() {
        let t = Topics::default();
        assert_eq!(t.ego_odom.reliability, Reliability::BestEffort);
        assert_eq!(t.human_odom.reliability, Reliability::BestEffort);
        for topic in [&t.estop, &t.estop_reset, &t.episode_start, &t.command] {
            assert_eq!(topic.reliability, Reliability::Reliable, "{}", topic.name);
        }
    }
}
