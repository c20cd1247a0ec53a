//! The standard ROS 2 messages the node speaks, with their exact ROS 2 names and CDR layouts.
//!
//! Each struct lists its fields in the order of the package's `.msg` definition, with the
//! rosidl primitive types mapped to Rust (`float64` → `f64`, `float32` → `f32`, `int32` →
//! `i32`, `uint32` → `u32`, `byte`/`uint8` → `u8`, `bool` → `bool`, `string` → `String`,
//! `T[N]` → `[T; N]`, `T[]` → `Vec<T>`), so serde drives the classic (XCDR1) CDR encoding
//! that ROS 2's DDS middlewares put on the wire. [`RosMessage::TYPE`] gives the
//! `package/msg/Name` of each type, from which [`RosMessage::type_name`] builds the DDS type
//! name (`package::msg::dds_::Name_`).
//!
//! Sources of the layouts: `builtin_interfaces`, `std_msgs`, `geometry_msgs`, `nav_msgs`,
//! `diagnostic_msgs` as in ROS 2 `common_interfaces`/`rcl_interfaces` (Humble–Jazzy, unchanged
//! since Foxy); `ackermann_msgs` 2.x (`ros-drivers/ackermann_msgs`); `pacmod3_msgs` 1.x
//! (`astuff/pacmod3_msgs`, the ROS 2 messages of the PACMod 3 driver), whose command messages
//! carry `header, enable, ignore_overrides, clear_override` followed by the command fields
//! (`float64`, as in the package's 1.0.0 `msg/SystemCmdFloat.msg` and `msg/SteeringCmd.msg`).
//! The crate's tests check each layout byte for byte against Eclipse Cyclone DDS's Python
//! binding (an independent CDR implementation).

use ros2_client::{Message, MessageTypeName};
use serde::{Deserialize, Serialize};
use serde_big_array::BigArray;

/// A ROS 2 message type with its interface name.
pub trait RosMessage: Message + Clone + Send + 'static {
    /// `package/msg/Name`.
    const TYPE: &'static str;

    /// The ROS 2 type name of the message (`package`, `Name`), as ros2-client registers it.
    fn type_name() -> MessageTypeName {
        let mut parts = Self::TYPE.split('/');
        let package = parts.next().unwrap_or_default();
        let name = parts.nth(1).unwrap_or_default();
        MessageTypeName::new(package, name)
    }
}

macro_rules! ros_message {
    ($t:ty, $name:literal) => {
        impl Message for $t {}
        impl RosMessage for $t {
            const TYPE: &'static str = $name;
        }
    };
}

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Default, Serialize, Deserialize)]
pub struct Time {
    /// Seconds (`int32 sec`).
    pub sec: i32,
    /// Nanoseconds within the second (`uint32 nanosec`).
    pub nanosec: u32,
}

impl Time {
    /// A time from seconds since the epoch (saturating at the limits of `int32 sec`; NaN gives
    /// zero).
    pub fn from_secs_f64(t: f64) -> Self {
        if !t.is_finite() {
            return Self::default();
        }
        let sec = t.floor().clamp(f64::from(i32::MIN), f64::from(i32::MAX));
        let nanosec = ((t - sec) * 1e9).round().clamp(0.0, 999_999_999.0) as u32;
        Self {
            sec: sec as i32,
            nanosec,
        }
    }

    /// Seconds since the epoch.
    pub fn as_secs_f64(&self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }

    /// The wall-clock time now.
    pub fn now() -> Self {
        let since = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap_or_default();
        Self {
            sec: i32::try_from(since.as_secs()).unwrap_or(i32::MAX),
            nanosec: since.subsec_nanos(),
        }
    }
}

ros_message!(Time, "builtin_interfaces/msg/Time");

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Header {
    /// `builtin_interfaces/Time stamp`.
    pub stamp: Time,
    /// `string frame_id`.
    pub frame_id: String,
}

ros_message!(Header, "std_msgs/msg/Header");

/// `std_msgs/msg/Bool`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Bool {
    /// `bool data`.
    pub data: bool,
}

ros_message!(Bool, "std_msgs/msg/Bool");

/// `geometry_msgs/msg/Point`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Point {
    /// `float64 x`.
    pub x: f64,
    /// `float64 y`.
    pub y: f64,
    /// `float64 z`.
    pub z: f64,
}

ros_message!(Point, "geometry_msgs/msg/Point");

/// `geometry_msgs/msg/Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// `float64 x`.
    pub x: f64,
    /// `float64 y`.
    pub y: f64,
    /// `float64 z`.
    pub z: f64,
    /// `float64 w` (1 by default, as in the `.msg`).
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Self::from_yaw(0.0)
    }
}

impl Quaternion {
    /// The rotation by `yaw` about +z.
    pub fn from_yaw(yaw: f64) -> Self {
        let (s, c) = (0.5 * yaw).sin_cos();
        Self {
            x: 0.0,
            y: 0.0,
            z: s,
            w: c,
        }
    }

    /// The yaw (rotation about +z) of the quaternion, ZYX convention. Both arguments of the
    /// atan2 scale with |q|², so a quaternion that is not normalised gives the yaw of its
    /// normalised rotation (for a unit one, w² + x² − y² − z² = 1 − 2(y² + z²)).
    pub fn yaw(&self) -> f64 {
        let Self { x, y, z, w } = *self;
        (2.0 * (w * z + x * y)).atan2(w * w + x * x - y * y - z * z)
    }
}

ros_message!(Quaternion, "geometry_msgs/msg/Quaternion");

/// `geometry_msgs/msg/Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose {
    /// `Point position`.
    pub position: Point,
    /// `Quaternion orientation`.
    pub orientation: Quaternion,
}

ros_message!(Pose, "geometry_msgs/msg/Pose");

/// `geometry_msgs/msg/PoseWithCovariance`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    /// `Pose pose`.
    pub pose: Pose,
    /// `float64[36] covariance`, row-major (x, y, z, rot x, rot y, rot z).
    #[serde(with = "BigArray")]
    pub covariance: [f64; 36],
}

impl Default for PoseWithCovariance {
    fn default() -> Self {
        Self {
            pose: Pose::default(),
            covariance: [0.0; 36],
        }
    }
}

ros_message!(PoseWithCovariance, "geometry_msgs/msg/PoseWithCovariance");

/// `geometry_msgs/msg/Vector3`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Vector3 {
    /// `float64 x`.
    pub x: f64,
    /// `float64 y`.
    pub y: f64,
    /// `float64 z`.
    pub z: f64,
}

ros_message!(Vector3, "geometry_msgs/msg/Vector3");

/// `geometry_msgs/msg/Twist`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Twist {
    /// `Vector3 linear`.
    pub linear: Vector3,
    /// `Vector3 angular`.
    pub angular: Vector3,
}

ros_message!(Twist, "geometry_msgs/msg/Twist");

/// `geometry_msgs/msg/TwistWithCovariance`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    /// `Twist twist`.
    pub twist: Twist,
    /// `float64[36] covariance`.
    #[serde(with = "BigArray")]
    pub covariance: [f64; 36],
}

impl Default for TwistWithCovariance {
    fn default() -> Self {
        Self {
            twist: Twist::default(),
            covariance: [0.0; 36],
        }
    }
}

ros_message!(TwistWithCovariance, "geometry_msgs/msg/TwistWithCovariance");

/// `nav_msgs/msg/Odometry`: the pose in `header.frame_id`, the twist in `child_frame_id`
/// (the body frame, so `twist.linear.x` is the forward speed).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Odometry {
    /// `std_msgs/Header header`.
    pub header: Header,
    /// `string child_frame_id`.
    pub child_frame_id: String,
    /// `geometry_msgs/PoseWithCovariance pose`.
    pub pose: PoseWithCovariance,
    /// `geometry_msgs/TwistWithCovariance twist`.
    pub twist: TwistWithCovariance,
}

ros_message!(Odometry, "nav_msgs/msg/Odometry");

/// `ackermann_msgs/msg/AckermannDrive`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct AckermannDrive {
    /// `float32 steering_angle` (rad, positive to the left).
    pub steering_angle: f32,
    /// `float32 steering_angle_velocity` (rad/s, 0 = as fast as possible).
    pub steering_angle_velocity: f32,
    /// `float32 speed` (m/s).
    pub speed: f32,
    /// `float32 acceleration` (m/s²).
    pub acceleration: f32,
    /// `float32 jerk` (m/s³, 0 = as fast as possible).
    pub jerk: f32,
}

ros_message!(AckermannDrive, "ackermann_msgs/msg/AckermannDrive");

/// `ackermann_msgs/msg/AckermannDriveStamped`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct AckermannDriveStamped {
    /// `std_msgs/Header header`.
    pub header: Header,
    /// `AckermannDrive drive`.
    pub drive: AckermannDrive,
}

ros_message!(AckermannDriveStamped, "ackermann_msgs/msg/AckermannDriveStamped");

/// `diagnostic_msgs/msg/KeyValue`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct KeyValue {
    /// `string key`.
    pub key: String,
    /// `string value`.
    pub value: String,
}

ros_message!(KeyValue, "diagnostic_msgs/msg/KeyValue");

/// `diagnostic_msgs/msg/DiagnosticStatus`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct DiagnosticStatus {
    /// `byte level`: [`DiagnosticStatus::OK`], `WARN`, `ERROR` or `STALE`.
    pub level: u8,
    /// `string name`.
    pub name: String,
    /// `string message`.
    pub message: String,
    /// `string hardware_id`.
    pub hardware_id: String,
    /// `KeyValue[] values`.
    pub values: Vec<KeyValue>,
}

impl DiagnosticStatus {
    /// `byte OK=0`.
    pub const OK: u8 = 0;
    /// `byte WARN=1`.
    pub const WARN: u8 = 1;
    /// `byte ERROR=2`.
    pub const ERROR: u8 = 2;
    /// `byte STALE=3`.
    pub const STALE: u8 = 3;

    /// The value of `key`, if present.
    pub fn value(&self, key: &str) -> Option<&str> {
        self.values
            .iter()
            .find(|kv| kv.key == key)
            .map(|kv| kv.value.as_str())
    }
}

ros_message!(DiagnosticStatus, "diagnostic_msgs/msg/DiagnosticStatus");

/// `diagnostic_msgs/msg/DiagnosticArray`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct DiagnosticArray {
    /// `std_msgs/Header header`.
    pub header: Header,
    /// `DiagnosticStatus[] status`.
    pub status: Vec<DiagnosticStatus>,
}

ros_message!(DiagnosticArray, "diagnostic_msgs/msg/DiagnosticArray");

/// `pacmod3_msgs/msg/SystemCmdFloat`: the accelerator (pedal fraction 0–1) and brake (0–1)
/// commands of PACMod 3.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct SystemCmdFloat {
    /// `std_msgs/Header header`.
    pub header: Header,
    /// `bool enable`.
    pub enable: bool,
    /// `bool ignore_overrides`.
    pub ignore_overrides: bool,
    /// `bool clear_override`.
    pub clear_override: bool,
    /// `float64 command`.
    pub command: f64,
}

ros_message!(SystemCmdFloat, "pacmod3_msgs/msg/SystemCmdFloat");

/// `pacmod3_msgs/msg/SteeringCmd`: the steering-wheel angle command of PACMod 3.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct SteeringCmd {
    /// `std_msgs/Header header`.
    pub header: Header,
    /// `bool enable`.
    pub enable: bool,
    /// `bool ignore_overrides`.
    pub ignore_overrides: bool,
    /// `bool clear_override`.
    pub clear_override: bool,
    /// `float64 command`: steering-wheel angle (rad).
    pub command: f64,
    /// `float64 rotation_rate`: steering-wheel rate limit (rad/s).
    pub rotation_rate: f64,
}

ros_message!(SteeringCmd, "pacmod3_msgs/msg/SteeringCmd");

/// `std_srvs/srv/Trigger` request (empty: rosidl gives an empty request its placeholder
/// `uint8 structure_needs_at_least_one_member`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct TriggerRequest {
    /// The placeholder byte.
    pub structure_needs_at_least_one_member: u8,
}

impl Message for TriggerRequest {}

/// `std_srvs/srv/Trigger` response.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct TriggerResponse {
    /// `bool success`.
    pub success: bool,
    /// `string message`.
    pub message: String,
}

impl Message for TriggerResponse {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaw_round_trips_through_the_quaternion() {
        for yaw in [-3.0, -1.0, 0.0, 0.3, 1.5, 3.1] {
            assert!((Quaternion::from_yaw(yaw).yaw() - yaw).abs() < 1e-12);
        }
    }

    #[test]
    fn time_converts_both_ways() {
        let t = Time::from_secs_f64(12.25);
        assert_eq!(
            t,
            Time {
                sec: 12,
                nanosec: 250_000_000
            }
        );
        assert_eq!(t.as_secs_f64(), 12.25);
        assert_eq!(Time::from_secs_f64(f64::NAN), Time::default());
    }

    #[test]
    fn type_names_follow_the_package_layout() {
        // Every type the node sends or takes, by the name a ROS 2 peer registers it under (a
        // misspelt one never matches: the car would get no command of that type). The DDS
        // tests use these types on both sides, so only this table catches a wrong name.
        fn dds<M: RosMessage>() -> String {
            M::type_name().dds_msg_type()
        }
        let names = [
            (dds::<Time>(), "builtin_interfaces::msg::dds_::Time_"),
            (dds::<Header>(), "std_msgs::msg::dds_::Header_"),
            (dds::<Bool>(), "std_msgs::msg::dds_::Bool_"),
            (dds::<Point>(), "geometry_msgs::msg::dds_::Point_"),
            (dds::<Quaternion>(), "geometry_msgs::msg::dds_::Quaternion_"),
            (dds::<Pose>(), "geometry_msgs::msg::dds_::Pose_"),
            (
                dds::<PoseWithCovariance>(),
                "geometry_msgs::msg::dds_::PoseWithCovariance_",
            ),
            (dds::<Vector3>(), "geometry_msgs::msg::dds_::Vector3_"),
            (dds::<Twist>(), "geometry_msgs::msg::dds_::Twist_"),
            (
                dds::<TwistWithCovariance>(),
                "geometry_msgs::msg::dds_::TwistWithCovariance_",
            ),
            (dds::<Odometry>(), "nav_msgs::msg::dds_::Odometry_"),
            (
                dds::<AckermannDrive>(),
                "ackermann_msgs::msg::dds_::AckermannDrive_",
            ),
            (
                dds::<AckermannDriveStamped>(),
                "ackermann_msgs::msg::dds_::AckermannDriveStamped_",
            ),
            (dds::<KeyValue>(), "diagnostic_msgs::msg::dds_::KeyValue_"),
            (
                dds::<DiagnosticStatus>(),
                "diagnostic_msgs::msg::dds_::DiagnosticStatus_",
            ),
            (
                dds::<DiagnosticArray>(),
                "diagnostic_msgs::msg::dds_::DiagnosticArray_",
            ),
            (
                dds::<SystemCmdFloat>(),
                "pacmod3_msgs::msg::dds_::SystemCmdFloat_",
            ),
            (dds::<SteeringCmd>(), "pacmod3_msgs::msg::dds_::SteeringCmd_"),
        ];
        for (got, want) in names {
            assert_eq!(got, want);
        }
    }
}
