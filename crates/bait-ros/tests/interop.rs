//! Interoperability with an independent DDS implementation, Eclipse Cyclone DDS through its
//! Python binding (`pip install cyclonedds`; `.ci/run` installs it; `BAIT_ROS_PYTHON` picks
//! the interpreter, `python3` by default):
//!
//! - every message type serialises to exactly the CDR bytes Cyclone produces for the same
//!   values, and Cyclone's bytes deserialise back to the same value;
//! - a Cyclone publisher of `nav_msgs/Odometry` drives the bridge over real DDS, and Cyclone
//!   reads the bridge's `AckermannDriveStamped` commands back (inside a network namespace the
//!   test creates).

use bait_ros::msg::*;
use bait_ros::netns::isolate_test;
use bait_ros::node::{is_stop, BaitNode};
use bait_ros::RosConfig;
use byteorder::LittleEndian;
use serde::{de::DeserializeOwned, Serialize};
use std::fmt::Debug;
use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};

fn python() -> String {
    std::env::var("BAIT_ROS_PYTHON").unwrap_or_else(|_| "python3".to_string())
}

fn peer_script() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/cyclone_peer.py")
}

fn run_peer(args: &[&str]) -> std::process::Child {
    Command::new(python())
        .arg(peer_script())
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("running the Cyclone DDS peer (python3 with `pip install cyclonedds`)")
}

fn peer_output(child: std::process::Child) -> serde_json::Value {
    let out = child.wait_with_output().expect("the Cyclone DDS peer");
    assert!(
        out.status.success(),
        "the Cyclone DDS peer failed (is `cyclonedds` installed for {}? `pip install cyclonedds`): {}",
        python(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("the peer prints JSON")
}

fn header(frame: &str) -> Header {
    Header {
        stamp: Time {
            sec: 1_700_000_000,
            nanosec: 123_456_789,
        },
        frame_id: frame.to_string(),
    }
}

/// The CDR payload of a Cyclone sample (after the 4-byte encapsulation header, which must
/// say CDR little-endian), without the padding the header's options declare.
fn payload(hex: &str) -> Vec<u8> {
    let bytes: Vec<u8> = (0..hex.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap())
        .collect();
    assert_eq!(&bytes[..2], &[0x00, 0x01], "encapsulation CDR_LE");
    let padding = usize::from(bytes[3] & 0x03);
    bytes[4..bytes.len() - padding].to_vec()
}

fn check<T: Serialize + DeserializeOwned + PartialEq + Debug>(
    name: &str,
    ours: &T,
    theirs: &serde_json::Value,
) {
    let cyclone = payload(
        theirs[name]
            .as_str()
            .unwrap_or_else(|| panic!("no sample `{name}`")),
    );
    let mine = rustdds::serialization::to_vec::<T, LittleEndian>(ours).unwrap();
    assert_eq!(mine, cyclone, "`{name}`: our CDR bytes differ from Cyclone DDS's");
    let (back, used) = rustdds::serialization::from_bytes::<T, LittleEndian>(&cyclone).unwrap();
    assert_eq!(
        &back, ours,
        "`{name}`: Cyclone's bytes decode to a different value"
    );
    assert_eq!(used, cyclone.len(), "`{name}`: bytes left over");
}

#[test]
fn message_layouts_match_cyclone_dds_byte_for_byte() {
    let theirs = peer_output(run_peer(&["layouts"]));
    check(
        "time",
        &Time {
            sec: -5,
            nanosec: 999_999_999,
        },
        &theirs,
    );
    check("header", &header("map"), &theirs);
    check("bool", &Bool { data: true }, &theirs);

    let cov: [f64; 36] = std::array::from_fn(|i| i as f64 * 0.5);
    let mut odom = Odometry {
        header: header("map"),
        child_frame_id: "base_link".into(),
        ..Odometry::default()
    };
    odom.pose.pose.position = Point {
        x: 3.5,
        y: -2.25,
        z: 0.0,
    };
    // Python computes the quaternion with its own libm: compare through its decoded value.
    let (decoded, _) = rustdds::serialization::from_bytes::<Odometry, LittleEndian>(&payload(
        theirs["odometry"].as_str().unwrap(),
    ))
    .unwrap();
    odom.pose.pose.orientation = decoded.pose.pose.orientation;
    assert!((odom.pose.pose.orientation.yaw() - 0.3).abs() < 1e-12);
    odom.pose.covariance = cov;
    odom.twist.covariance = cov.map(|c| -c);
    odom.twist.twist.linear.x = 1.5;
    odom.twist.twist.angular.z = 0.125;
    check("odometry", &odom, &theirs);

    check(
        "ackermann_drive_stamped",
        &AckermannDriveStamped {
            header: header("base_link"),
            drive: AckermannDrive {
                steering_angle: -0.25,
                steering_angle_velocity: 0.125,
                speed: 1.75,
                acceleration: 0.5,
                jerk: -2.0,
            },
        },
        &theirs,
    );
    check(
        "quaternion",
        &Quaternion {
            x: 0.125,
            y: -0.25,
            z: 0.5,
            w: 0.75,
        },
        &theirs,
    );
    let kv = |k: &str, v: &str| KeyValue {
        key: k.into(),
        value: v.into(),
    };
    check(
        "diagnostic_array",
        &DiagnosticArray {
            header: header(""),
            status: vec![
                DiagnosticStatus {
                    level: DiagnosticStatus::WARN,
                    name: "bait: bait".into(),
                    message: "driving".into(),
                    hardware_id: "bait-adapt".into(),
                    values: vec![kv("phi_hat", "0.5"), kv("b_y", "")],
                },
                DiagnosticStatus {
                    level: DiagnosticStatus::ERROR,
                    name: "x".into(),
                    ..DiagnosticStatus::default()
                },
            ],
        },
        &theirs,
    );
    // One flag set in each sample, so that every order of the three flags shows.
    let system = |enable, ignore_overrides, command| SystemCmdFloat {
        header: header("pacmod"),
        enable,
        ignore_overrides,
        clear_override: false,
        command,
    };
    check("system_cmd_float", &system(true, false, 0.75), &theirs);
    check("system_cmd_float_2", &system(false, true, -0.5), &theirs);
    let steering = |enable, ignore_overrides, command, rotation_rate| SteeringCmd {
        header: header("pacmod"),
        enable,
        ignore_overrides,
        clear_override: false,
        command,
        rotation_rate,
    };
    check("steering_cmd", &steering(true, false, -4.0, 3.25), &theirs);
    check("steering_cmd_2", &steering(false, true, 2.5, -1.5), &theirs);
}

/// A node at a 0.1 s period (the default configuration otherwise) ticking for 7 s against the
/// Cyclone peer run with `args`: the configuration, the node and what the peer reports.
fn drive_against_peer(args: &[&str]) -> (RosConfig, BaitNode, serde_json::Value) {
    let cfg = RosConfig {
        period: 0.1,
        ..RosConfig::default()
    };
    let mut model = bait::Config::default();
    model.experiment.steps = 1000;
    let mut node = BaitNode::new(&cfg, &model, None).unwrap();
    let peer = run_peer(args);
    let period = Duration::from_secs_f64(cfg.period);
    let t0 = Instant::now();
    let mut next = t0 + period;
    while t0.elapsed() < Duration::from_secs(7) {
        if Instant::now() >= next {
            node.tick();
            next += period;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    (cfg, node, peer_output(peer))
}

#[test]
fn a_cyclone_dds_peer_drives_the_bridge_and_reads_its_commands() {
    if !isolate_test("a_cyclone_dds_peer_drives_the_bridge_and_reads_its_commands") {
        return;
    }
    let (cfg, node, result) = drive_against_peer(&["drive", "6"]);
    let commands = result["commands"].as_array().unwrap();
    let drives: Vec<&serde_json::Value> = commands
        .iter()
        .filter(|c| {
            let d = AckermannDrive {
                steering_angle: c["steer"].as_f64().unwrap() as f32,
                speed: c["speed"].as_f64().unwrap() as f32,
                acceleration: c["accel"].as_f64().unwrap() as f32,
                ..AckermannDrive::default()
            };
            !is_stop(&d, cfg.watchdog.stop_decel)
        })
        .collect();
    let summary = node.bridge().summary();
    eprintln!(
        "interop: Cyclone sent {} odometry pairs; the bridge took {} steps and published {} commands; \
         Cyclone read {} commands back ({} driving, the first at {:.2} s, the episode started at {:.2} s)",
        result["odometry_sent"],
        summary.steps,
        summary.commands_published,
        commands.len(),
        drives.len(),
        drives.first().map_or(f64::NAN, |c| c["t"].as_f64().unwrap()),
        result["started_at"].as_f64().unwrap()
    );
    // The bridge heard Cyclone's odometry (it drives only with both fresh) and its episode start.
    assert!(summary.steps >= 10, "the bridge stepped {} times", summary.steps);
    assert_eq!(summary.rejected_ego.values().sum::<u64>(), 0);
    // Cyclone heard the commands, stops before the start and driving after it.
    assert!(commands.len() >= 30, "Cyclone read {} commands", commands.len());
    assert!(
        drives.len() >= 10,
        "Cyclone read {} driving commands",
        drives.len()
    );
    assert!(commands.iter().all(|c| c["frame"] == "base_link"));
    let first_drive = drives[0]["t"].as_f64().unwrap();
    assert!(first_drive >= result["started_at"].as_f64().unwrap());
    // The bridge's records hold the state Cyclone sent: the robot starts at x = 13.
    let first = &node.bridge().steps()[0];
    assert!((first.robot_y - 10.0).abs() < 1e-9 && first.robot_x >= 13.0);
}

/// Review finding: the default subscriptions are RELIABLE, which a BEST_EFFORT writer cannot
/// match (DDS request/offered rule). Odometry published with ROS 2's standard sensor-data
/// profile (`rclcpp::SensorDataQoS`, `qos_profile_sensor_data`, what many GNSS/INS and
/// localisation drivers use) never reaches the node: it sits in "startup" stops for ever.
#[test]
fn a_sensor_data_qos_odometry_publisher_is_heard_with_the_default_config() {
    if !isolate_test("a_sensor_data_qos_odometry_publisher_is_heard_with_the_default_config") {
        return;
    }
    let (_cfg, node, result) = drive_against_peer(&["drive", "6", "sensor_data"]);
    let commands = result["commands"].as_array().unwrap();
    let summary = node.bridge().summary();
    let health = node.bridge().diagnostics(&bait_ros::bridge::Command::Stop(
        bait_ros::bridge::StopReason::Idle,
    ));
    eprintln!(
        "sensor-data QoS: Cyclone sent {} odometry pairs and read {} commands; the bridge took {} steps; ego_odom = {:?}",
        result["odometry_sent"],
        commands.len(),
        summary.steps,
        health.value("ego_odom")
    );
    assert!(
        !commands.is_empty(),
        "the Cyclone reader did not hear the node at all"
    );
    assert!(
        summary.steps >= 10,
        "the bridge stepped {} times: it never heard the odometry",
        summary.steps
    );
}
