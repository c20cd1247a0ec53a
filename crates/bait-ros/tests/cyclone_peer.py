"""An independent ROS 2 peer for bait-ros's interoperability tests, on Eclipse Cyclone DDS.

The message types are written here from the ROS 2 .msg definitions as pycdr2 IdlStructs with
the DDS names rosidl gives them (package::msg::dds_::Name_), so nothing is shared with the
Rust side but the wire.

  python3 cyclone_peer.py layouts     print the CDR bytes of one sample of each type (JSON)
  python3 cyclone_peer.py drive SECS  publish ego and human-car odometry and an episode start
                                      as a ROS 2 node would, read the bridge's Ackermann
                                      commands back, print a JSON summary
"""

import json
import math
import sys
import time
from dataclasses import dataclass, field

from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
import cyclonedds.idl.types as t
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.core import Qos, Policy
from cyclonedds.util import duration


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: t.int32
    nanosec: t.uint32


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


@dataclass
class Bool(IdlStruct, typename="std_msgs::msg::dds_::Bool_"):
    data: bool


@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: t.float64
    y: t.float64
    z: t.float64


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: t.float64
    y: t.float64
    z: t.float64
    w: t.float64


@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point
    orientation: Quaternion


@dataclass
class PoseWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovariance_"):
    pose: Pose
    covariance: t.array[t.float64, 36]


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: t.float64
    y: t.float64
    z: t.float64


@dataclass
class Twist(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
    linear: Vector3
    angular: Vector3


@dataclass
class TwistWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::TwistWithCovariance_"):
    twist: Twist
    covariance: t.array[t.float64, 36]


@dataclass
class Odometry(IdlStruct, typename="nav_msgs::msg::dds_::Odometry_"):
    header: Header
    child_frame_id: str
    pose: PoseWithCovariance
    twist: TwistWithCovariance


@dataclass
class AckermannDrive(IdlStruct, typename="ackermann_msgs::msg::dds_::AckermannDrive_"):
    steering_angle: t.float32
    steering_angle_velocity: t.float32
    speed: t.float32
    acceleration: t.float32
    jerk: t.float32


@dataclass
class AckermannDriveStamped(IdlStruct, typename="ackermann_msgs::msg::dds_::AckermannDriveStamped_"):
    header: Header
    drive: AckermannDrive


@dataclass
class KeyValue(IdlStruct, typename="diagnostic_msgs::msg::dds_::KeyValue_"):
    key: str
    value: str


@dataclass
class DiagnosticStatus(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticStatus_"):
    level: t.uint8
    name: str
    message: str
    hardware_id: str
    values: t.sequence[KeyValue]


@dataclass
class DiagnosticArray(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticArray_"):
    header: Header
    status: t.sequence[DiagnosticStatus]


@dataclass
class SystemCmdFloat(IdlStruct, typename="pacmod3_msgs::msg::dds_::SystemCmdFloat_"):
    header: Header
    enable: bool
    ignore_overrides: bool
    clear_override: bool
    command: t.float64


@dataclass
class SteeringCmd(IdlStruct, typename="pacmod3_msgs::msg::dds_::SteeringCmd_"):
    header: Header
    enable: bool
    ignore_overrides: bool
    clear_override: bool
    command: t.float64
    rotation_rate: t.float64


def header(frame="map", sec=1700000000, nanosec=123456789):
    return Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=frame)


def odometry(x, y, yaw, v, frame="map", child="base_link", stamp=None):
    if stamp is None:
        now = time.time()
        sec = int(now)
        stamp = Time(sec=sec, nanosec=int((now - sec) * 1e9))
    cov = [0.0] * 36
    return Odometry(
        header=Header(stamp=stamp, frame_id=frame),
        child_frame_id=child,
        pose=PoseWithCovariance(
            pose=Pose(
                position=Point(x=x, y=y, z=0.0),
                orientation=Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)),
            ),
            covariance=cov,
        ),
        twist=TwistWithCovariance(
            twist=Twist(linear=Vector3(x=v, y=0.0, z=0.0), angular=Vector3(x=0.0, y=0.0, z=0.0)),
            covariance=cov,
        ),
    )


def samples():
    """One sample of each type; the Rust test builds the same values."""
    cov = [float(i) * 0.5 for i in range(36)]
    odom = odometry(3.5, -2.25, 0.3, 1.5, frame="map", child="base_link",
                    stamp=Time(sec=1700000000, nanosec=123456789))
    odom.pose.covariance = cov
    odom.twist.covariance = [-c for c in cov]
    odom.twist.twist.angular.z = 0.125
    return {
        "time": Time(sec=-5, nanosec=999999999),
        "header": header(),
        "bool": Bool(data=True),
        "odometry": odom,
        "ackermann_drive_stamped": AckermannDriveStamped(
            header=header("base_link"),
            drive=AckermannDrive(steering_angle=-0.25, steering_angle_velocity=0.125, speed=1.75,
                                 acceleration=0.5, jerk=-2.0),
        ),
        # Every field distinct, so that two fields swapped in a layout show.
        "quaternion": Quaternion(x=0.125, y=-0.25, z=0.5, w=0.75),
        "diagnostic_array": DiagnosticArray(
            header=header(""),
            status=[
                DiagnosticStatus(level=1, name="bait: bait", message="driving", hardware_id="bait-adapt",
                                 values=[KeyValue(key="phi_hat", value="0.5"), KeyValue(key="b_y", value="")]),
                DiagnosticStatus(level=2, name="x", message="", hardware_id="", values=[]),
            ],
        ),
        # One flag set in each sample: two samples tell every order of the three flags apart.
        "system_cmd_float": SystemCmdFloat(header=header("pacmod"), enable=True, ignore_overrides=False,
                                           clear_override=False, command=0.75),
        "system_cmd_float_2": SystemCmdFloat(header=header("pacmod"), enable=False, ignore_overrides=True,
                                             clear_override=False, command=-0.5),
        "steering_cmd": SteeringCmd(header=header("pacmod"), enable=True, ignore_overrides=False,
                                    clear_override=False, command=-4.0, rotation_rate=3.25),
        "steering_cmd_2": SteeringCmd(header=header("pacmod"), enable=False, ignore_overrides=True,
                                      clear_override=False, command=2.5, rotation_rate=-1.5),
    }


def layouts():
    print(json.dumps({name: s.serialize().hex() for name, s in samples().items()}))


def drive(seconds, odom_qos="reliable"):
    dp = DomainParticipant(0)
    qos = Qos(Policy.Reliability.Reliable(duration(seconds=1)), Policy.History.KeepLast(10))
    # rclcpp's SensorDataQoS / rclpy's qos_profile_sensor_data: best effort, keep last 5.
    sensor = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(5))
    oq = sensor if odom_qos == "sensor_data" else qos
    ego_w = DataWriter(dp, Topic(dp, "rt/bait/ego/odom", Odometry), qos=oq)
    human_w = DataWriter(dp, Topic(dp, "rt/bait/human/odom", Odometry), qos=oq)
    start_w = DataWriter(dp, Topic(dp, "rt/bait/episode_start", Bool), qos=qos)
    cmd_r = DataReader(dp, Topic(dp, "rt/bait/cmd", AckermannDriveStamped), qos=qos)
    commands = []
    sent = 0
    started = None
    last_start = 0.0
    t0 = time.time()
    # The scene's start poses (road frame = map frame in the test), both cars at 1.5 m/s.
    ego, human = [13.0, 10.0], [0.0, 0.0]
    v = 1.5
    last = t0
    while time.time() - t0 < seconds:
        now = time.time()
        dt = now - last
        last = now
        if started is not None:
            ego[0] += v * dt * 10.0  # the bridge runs at a 0.1 s period for a 1 s model step
            human[0] += v * dt * 10.0
        ego_w.write(odometry(ego[0], ego[1], 0.0, v))
        human_w.write(odometry(human[0], human[1], 0.0, v))
        sent += 1
        # Ask for the episode every half second (a start sent before discovery matched the
        # bridge's reader is lost; the bridge ignores starts while an episode is open).
        if now - t0 > 1.0 and (started is None or now - last_start > 0.5):
            start_w.write(Bool(data=True))
            last_start = now
            if started is None:
                started = now
        for s in cmd_r.take(N=100):
            if isinstance(s, AckermannDriveStamped):
                d = s.drive
                commands.append({"t": time.time() - t0, "steer": d.steering_angle, "speed": d.speed,
                                 "accel": d.acceleration, "frame": s.header.frame_id})
        time.sleep(0.02)
    print(json.dumps({"odometry_sent": sent, "started_at": (started or 0) - t0, "commands": commands}))


if __name__ == "__main__":
    if sys.argv[1] == "layouts":
        layouts()
    elif sys.argv[1] == "drive":
        drive(float(sys.argv[2]), sys.argv[3] if len(sys.argv) > 3 else "reliable")
    else:
        sys.exit("usage: cyclone_peer.py layouts | drive SECONDS")
