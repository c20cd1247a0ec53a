//! The ROS 2 node: DDS subscriptions and publications around a [`Bridge`], ticking at the
//! control period.
//!
//! ros2-client and RustDDS provide the ROS 2 graph with no ROS installation. The node
//! subscribes to both odometries, the e-stop, its reset and the episode start (also offered
//! as `std_srvs/srv/Trigger` services), and publishes
//! every period an `AckermannDriveStamped` command, a `DiagnosticArray` and, with the
//! `pacmod3` adapter, PACMod 3 steering, accelerator and brake commands (every one with
//! `output.frame_id`). With `loopback_only` (the default) the DDS participant uses only the
//! loopback interface. Odometry is judged at its DDS reception time against the node's wall
//! clock ([`Bridge::set_clock`] at every read), so a message that waited in the reader's
//! queue is as old as it is.

use crate::bridge::{Bridge, Command, RunSummary};
use crate::config::{Adapter, Durability, Reliability, RosConfig, ServiceMapping, TopicConfig};
use crate::input::RoadFrame;
use crate::msg::{
    AckermannDrive, AckermannDriveStamped, Bool, DiagnosticArray, Header, Odometry, RosMessage, SteeringCmd,
    SystemCmdFloat, Time, TriggerRequest, TriggerResponse,
};
use bait::Config;
use ros2_client::{
    Context, Name, Node, NodeName, NodeOptions, Publisher, QosProfile, Server, ServiceTypeName, Subscription,
};
use std::net::{IpAddr, Ipv4Addr};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Why the node could not start or run.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    /// DDS refused to create an entity.
    #[error("DDS: {0}")]
    Dds(String),
    /// The bridge could not be made: the model's configuration does not validate, or the
    /// records folder is refused or cannot be written.
    #[error("{0}")]
    Bridge(#[from] crate::bridge::BridgeError),
    /// A name was refused by ros2-client.
    #[error("name `{name}`: {message}")]
    Name {
        /// The name.
        name: String,
        /// Why.
        message: String,
    },
}

fn dds_err(e: impl std::fmt::Debug) -> NodeError {
    NodeError::Dds(format!("{e:?}"))
}

/// A ros2-client context on `domain_id`; with `loopback_only`, DDS uses only 127.0.0.1 for
/// multicast and the unicast locators it announces.
pub fn context(domain_id: u16, loopback_only: bool) -> Result<Context, NodeError> {
    let mut builder = rustdds::DomainParticipantBuilder::new(domain_id);
    if loopback_only {
        builder = builder.with_only_networks([IpAddr::V4(Ipv4Addr::LOCALHOST)]);
    }
    let participant = builder.build().map_err(dds_err)?;
    Context::from_domain_participant(participant).map_err(dds_err)
}

/// A node named `name` in the root namespace.
pub fn new_node(ctx: &Context, name: &str) -> Result<Node, NodeError> {
    let node_name = NodeName::new("/", name).map_err(|e| NodeError::Name {
        name: name.to_string(),
        message: format!("{e:?}"),
    })?;
    ctx.new_node(node_name, NodeOptions::new().enable_rosout(false))
        .map_err(dds_err)
}

/// The ros2-client QoS of a topic configuration.
pub fn qos(t: &TopicConfig) -> QosProfile {
    let base =
        QosProfile::subscription_default().history(ros2_client::qos::History::KeepLast { depth: t.depth });
    let base = match t.reliability {
        Reliability::Reliable => base.reliability_reliable(ros2_client::qos::WhenFull::DEFAULT),
        Reliability::BestEffort => base.reliability_best_effort(),
    };
    base.durability(match t.durability {
        Durability::Volatile => ros2_client::qos::Durability::Volatile,
        Durability::TransientLocal => ros2_client::qos::Durability::TransientLocal,
    })
}

fn topic<M: RosMessage>(node: &mut Node, t: &TopicConfig) -> Result<rustdds::Topic, NodeError> {
    node.create_topic(&ros_name(t)?, M::type_name(), &qos(t))
        .map_err(dds_err)
}

/// A subscription to `t`.
pub fn subscribe<M: RosMessage>(node: &mut Node, t: &TopicConfig) -> Result<Subscription<M>, NodeError> {
    let tp = topic::<M>(node, t)?;
    node.create_subscription(&tp, None).map_err(dds_err)
}

/// A publisher on `t`.
pub fn advertise<M: RosMessage>(node: &mut Node, t: &TopicConfig) -> Result<Publisher<M>, NodeError> {
    let tp = topic::<M>(node, t)?;
    node.create_publisher(&tp, None).map_err(dds_err)
}

/// Every message waiting on `sub`, oldest first (read errors, e.g. an undecodable sample,
/// are counted and skipped), with the default limits of [`RosConfig::drain_limit`] and
/// [`RosConfig::drain_error_limit`].
pub fn drain<M: RosMessage>(sub: &Subscription<M>, errors: &mut u64) -> Vec<M> {
    let d = RosConfig::default();
    drain_timed(sub, errors, d.drain_limit, d.drain_error_limit)
        .into_iter()
        .map(|(m, _)| m)
        .collect()
}

/// The messages waiting on `sub`, oldest first, each with the wall-clock time (s since the
/// epoch) at which DDS received it, when known; at most `limit` messages, and at most
/// `error_limit` read errors (counted in `errors` and skipped) in one call.
pub fn drain_timed<M: RosMessage>(
    sub: &Subscription<M>,
    errors: &mut u64,
    limit: usize,
    error_limit: u64,
) -> Vec<(M, Option<f64>)> {
    let mut out = Vec::new();
    let mut failed = 0;
    while out.len() < limit {
        match sub.take() {
            Ok(Some((m, info))) => {
                let received = info.received_timestamp().map(|t| t.to_nanos() as f64 * 1e-9);
                out.push((m, received));
            }
            Ok(None) => break,
            Err(_) => {
                *errors += 1;
                failed += 1;
                if failed >= error_limit {
                    break;
                }
            }
        }
    }
    out
}

/// The node-clock instant at which a message received at the wall-clock time `received`
/// arrived, given the wall-clock time `wall` at `now`: `now` when unknown (or received after
/// `now`, a step of the wall clock), and at most `max_back` before `now` (an older message is
/// stale either way).
fn arrival(now: Instant, wall: f64, received: Option<f64>, max_back: Duration) -> Instant {
    let Some(ago) = received.map(|r| wall - r).filter(|a| a.is_finite() && *a >= 0.0) else {
        return now;
    };
    let ago = Duration::try_from_secs_f64(ago).map_or(max_back, |d| d.min(max_back));
    now.checked_sub(ago).unwrap_or(now)
}

/// The ros2-client mapping of a configured service mapping.
pub fn service_mapping(m: ServiceMapping) -> ros2_client::ServiceMapping {
    match m {
        ServiceMapping::Enhanced => ros2_client::ServiceMapping::Enhanced,
        ServiceMapping::Cyclone => ros2_client::ServiceMapping::Cyclone,
        ServiceMapping::Basic => ros2_client::ServiceMapping::Basic,
    }
}

/// The ROS 2 name of a service or topic configuration.
pub fn ros_name(t: &TopicConfig) -> Result<Name, NodeError> {
    let (ns, base) = t.split();
    Name::new(ns, base).map_err(|e| NodeError::Name {
        name: t.name.clone(),
        message: format!("{e:?}"),
    })
}

/// A `std_srvs/srv/Trigger` server on `t`.
pub fn trigger_server(
    node: &mut Node,
    t: &TopicConfig,
    mapping: ServiceMapping,
) -> Result<Server<TriggerRequest, TriggerResponse>, NodeError> {
    node.create_server(
        service_mapping(mapping),
        &ros_name(t)?,
        &ServiceTypeName::new("std_srvs", "Trigger"),
        qos(t),
        qos(t),
    )
    .map_err(dds_err)
}

struct Pacmod {
    steering: Publisher<SteeringCmd>,
    accel: Publisher<SystemCmdFloat>,
    brake: Publisher<SystemCmdFloat>,
}

/// The BAIT node.
pub struct BaitNode {
    cfg: RosConfig,
    bridge: Bridge,
    frame: RoadFrame,
    _node: Node,
    ego: Subscription<Odometry>,
    human: Subscription<Odometry>,
    estop: Subscription<Bool>,
    estop_reset: Subscription<Bool>,
    start: Subscription<Bool>,
    start_service: Server<TriggerRequest, TriggerResponse>,
    reset_service: Server<TriggerRequest, TriggerResponse>,
    command: Publisher<AckermannDriveStamped>,
    diagnostics: Publisher<DiagnosticArray>,
    pacmod: Option<Pacmod>,
    /// Samples that could not be read (malformed CDR).
    pub read_errors: u64,
    /// Messages that could not be published.
    pub publish_errors: u64,
}

impl std::fmt::Debug for BaitNode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BaitNode")
            .field("bridge", &self.bridge)
            .finish_non_exhaustive()
    }
}

impl BaitNode {
    /// Creates the node, its subscriptions and publications. `cfg` and `model` must be
    /// validated; records go to `out` when given.
    pub fn new(cfg: &RosConfig, model: &Config, out: Option<&Path>) -> Result<Self, NodeError> {
        Self::with_bridge(Bridge::new(cfg, model, out)?)
    }

    /// [`BaitNode::new`] around a bridge the caller built (e.g. with
    /// [`Bridge::with_controller`] to drive a controller of one's own), under the bridge's
    /// node configuration.
    pub fn with_bridge(bridge: Bridge) -> Result<Self, NodeError> {
        let cfg = bridge.config().clone();
        let ctx = context(cfg.domain_id, cfg.loopback_only)?;
        let mut node = new_node(&ctx, &cfg.node_name)?;
        let t = &cfg.topics;
        let pacmod = match cfg.output.adapter {
            Adapter::Ackermann => None,
            Adapter::Pacmod3 => Some(Pacmod {
                steering: advertise(&mut node, &t.pacmod_steering)?,
                accel: advertise(&mut node, &t.pacmod_accel)?,
                brake: advertise(&mut node, &t.pacmod_brake)?,
            }),
        };
        Ok(Self {
            bridge,
            frame: RoadFrame::new(cfg.road),
            ego: subscribe(&mut node, &t.ego_odom)?,
            human: subscribe(&mut node, &t.human_odom)?,
            estop: subscribe(&mut node, &t.estop)?,
            estop_reset: subscribe(&mut node, &t.estop_reset)?,
            start: subscribe(&mut node, &t.episode_start)?,
            start_service: trigger_server(&mut node, &cfg.services.episode_start, cfg.services.mapping)?,
            reset_service: trigger_server(&mut node, &cfg.services.estop_reset, cfg.services.mapping)?,
            command: advertise(&mut node, &t.command)?,
            diagnostics: advertise(&mut node, &t.diagnostics)?,
            pacmod,
            _node: node,
            cfg,
            read_errors: 0,
            publish_errors: 0,
        })
    }

    /// The bridge (records, counters, session).
    pub fn bridge(&self) -> &Bridge {
        &self.bridge
    }

    /// Mutable access to the bridge (e.g. to limit the episodes).
    pub fn bridge_mut(&mut self) -> &mut Bridge {
        &mut self.bridge
    }

    /// Reads everything that arrived. An odometry is judged at the time DDS received it (its
    /// reception timestamp), not at the time it is read; an e-stop sample that cannot be
    /// decoded latches the e-stop.
    pub fn receive(&mut self) {
        let now = Instant::now();
        let wall = Time::now().as_secs_f64();
        self.bridge.set_clock(now, wall);
        let (limit, error_limit) = (self.cfg.drain_limit, self.cfg.drain_error_limit);
        // A reception timestamp further back than twice the stale limit counts as that old:
        // stale at once either way, and an absurd timestamp cannot overflow the instant.
        let max_back = Duration::from_secs_f64(2.0 * self.cfg.stale_after());
        for (m, received) in drain_timed(&self.ego, &mut self.read_errors, limit, error_limit) {
            self.bridge.ego_odom(&m, arrival(now, wall, received, max_back));
        }
        for (m, received) in drain_timed(&self.human, &mut self.read_errors, limit, error_limit) {
            self.bridge.human_odom(&m, arrival(now, wall, received, max_back));
        }
        let errors_before = self.read_errors;
        for (m, _) in drain_timed(&self.estop, &mut self.read_errors, limit, error_limit) {
            self.bridge.estop(m.data, now);
        }
        if self.read_errors > errors_before {
            self.bridge.estop_unreadable();
        }
        for (m, _) in drain_timed(&self.estop_reset, &mut self.read_errors, limit, error_limit) {
            // Only a press (a change to true) resets; a refusal is logged (once per run of
            // refusals) by the bridge.
            let _ = self.bridge.estop_reset_input(m.data);
        }
        for (m, _) in drain_timed(&self.start, &mut self.read_errors, limit, error_limit) {
            if m.data {
                let _ = self.bridge.request_start();
            }
        }
        while let Ok(Some((id, _))) = self.start_service.receive_request() {
            let response = match self.bridge.request_start() {
                Ok(()) => TriggerResponse {
                    success: true,
                    message: format!(
                        "the episode starts at the next tick with fresh odometry, within {} s",
                        self.cfg.start_timeout()
                    ),
                },
                Err(why) => TriggerResponse {
                    success: false,
                    message: why.into(),
                },
            };
            if self.start_service.send_response(id, response).is_err() {
                self.publish_errors += 1;
            }
        }
        while let Ok(Some((id, _))) = self.reset_service.receive_request() {
            let reset = self.bridge.estop_reset();
            let message = match reset {
                Ok(()) => "released".to_string(),
                Err(why) => format!("refused: {why}"),
            };
            let response = TriggerResponse {
                success: reset.is_ok(),
                message,
            };
            if self.reset_service.send_response(id, response).is_err() {
                self.publish_errors += 1;
            }
        }
    }

    /// One control period's work: read, decide, publish. Returns the command sent.
    pub fn tick(&mut self) -> Command {
        self.receive();
        let now = Instant::now();
        let command = self.bridge.tick(now);
        self.publish(&command);
        command
    }

    fn publish(&mut self, command: &Command) {
        let header = Header {
            stamp: Time::now(),
            frame_id: self.cfg.output.frame_id.clone(),
        };
        let msg = ackermann(command, self.cfg.watchdog.stop_decel, &self.frame, header.clone());
        if self.command.publish(msg).is_err() {
            self.publish_errors += 1;
        }
        if let Some(p) = &self.pacmod {
            let (steer, accel, brake) = pacmod3(command, &self.cfg, header.clone());
            let ok = p.steering.publish(steer).is_ok()
                & p.accel.publish(accel).is_ok()
                & p.brake.publish(brake).is_ok();
            if !ok {
                self.publish_errors += 1;
            }
        }
        let diag = DiagnosticArray {
            header,
            status: vec![self.bridge.diagnostics(command)],
        };
        if self.diagnostics.publish(diag).is_err() {
            self.publish_errors += 1;
        }
    }

    /// Runs at the control period until `shutdown` is set or the bridge has finished its
    /// episodes, then publishes a stop for `final_stop_periods` more periods (on `shutdown`
    /// the bridge [shuts down](Bridge::shut_down) first: its open episode is closed, the
    /// records are written at once, and every command is a stop); returns the summary (the
    /// records are written at the end of every episode and once more here).
    pub fn run(&mut self, shutdown: &AtomicBool) -> RunSummary {
        self.run_until(shutdown, &AtomicBool::new(false))
    }

    /// [`BaitNode::run`], with the stop hold after `shutdown` ended early once `abort` is set
    /// (a second Ctrl-C or SIGTERM).
    pub fn run_until(&mut self, shutdown: &AtomicBool, abort: &AtomicBool) -> RunSummary {
        let period = Duration::from_secs_f64(self.cfg.period);
        let poll = Duration::from_secs_f64(self.cfg.poll_interval);
        let mut next = Instant::now() + period;
        while !shutdown.load(Ordering::Relaxed) && !self.bridge.finished() {
            self.receive();
            let now = Instant::now();
            if now >= next {
                self.tick();
                next += period;
                if next < now {
                    // A tick overran a whole period: keep the phase, skip the missed ticks (the
                    // bridge re-anchors the session after the gap, `watchdog.max_tick_gap`).
                    let behind = now.duration_since(next).as_secs_f64() / period.as_secs_f64();
                    next += period.mul_f64(behind.ceil());
                }
            } else {
                std::thread::sleep((next - now).min(poll));
            }
        }
        // All episodes done, or told to stop before: hold the car at a stop for
        // `final_stop_periods` more ticks, so the last command and the final diagnostics do
        // not rest on one sample that a busy machine may drop as the node's writers go away.
        // Told to stop mid-run, the bridge shuts down first (every tick a stop, whatever the
        // inputs) and the records are written before the hold; a second signal (`abort`)
        // ends the hold. Done, the hold ends early if the node is told to stop during it (the
        // demo stops its nodes together).
        let finished = self.bridge.finished();
        if !finished {
            self.bridge.shut_down();
            let _ = self.bridge.write_summary();
        }
        let end_hold = |shutdown: &AtomicBool| {
            abort.load(Ordering::Relaxed) || (finished && shutdown.load(Ordering::Relaxed))
        };
        'hold: for _ in 0..self.cfg.final_stop_periods {
            let due = Instant::now() + period;
            loop {
                if end_hold(shutdown) {
                    break 'hold;
                }
                let now = Instant::now();
                if now >= due {
                    break;
                }
                std::thread::sleep((due - now).min(poll));
            }
            self.tick();
        }
        let _ = self.bridge.write_summary();
        self.bridge.summary()
    }
}

/// The Ackermann command of a tick: a stop is zero steering, zero speed and −`stop_decel`.
pub fn ackermann(
    command: &Command,
    stop_decel: f64,
    frame: &RoadFrame,
    header: Header,
) -> AckermannDriveStamped {
    let drive = match *command {
        Command::Drive { control, speed } => {
            // Road-frame speed and acceleration back to map units (the steering angle is
            // the same in both frames).
            AckermannDrive {
                steering_angle: control.steer as f32,
                steering_angle_velocity: 0.0,
                speed: map_rate(frame, speed) as f32,
                acceleration: map_rate(frame, control.accel) as f32,
                jerk: 0.0,
            }
        }
        Command::Stop(_) => AckermannDrive {
            steering_angle: 0.0,
            steering_angle_velocity: 0.0,
            speed: 0.0,
            acceleration: -(stop_decel as f32),
            jerk: 0.0,
        },
    };
    AckermannDriveStamped { header, drive }
}

/// A road-frame speed (m/s) or acceleration (m/s²) in map units: both scale like a length.
fn map_rate(frame: &RoadFrame, v: f64) -> f64 {
    frame
        .to_map(&bait::sim::VehicleState {
            v,
            ..Default::default()
        })
        .3
}

/// The PACMod 3 commands of a tick: steering-wheel angle, accelerator and brake pedal
/// fractions (of the map-frame acceleration, as the car's pedals know real units); a stop is
/// zero steering, no throttle and full brake.
pub fn pacmod3(
    command: &Command,
    cfg: &RosConfig,
    header: Header,
) -> (SteeringCmd, SystemCmdFloat, SystemCmdFloat) {
    let o = &cfg.output;
    let (wheel, throttle, brake) = match *command {
        Command::Drive { control, .. } => {
            let accel = map_rate(&RoadFrame::new(cfg.road), control.accel);
            (
                control.steer * o.steering_ratio,
                (accel / o.accel_full).clamp(0.0, 1.0),
                (-accel / o.brake_full).clamp(0.0, 1.0),
            )
        }
        Command::Stop(_) => (0.0, 0.0, 1.0),
    };
    let system = |command: f64| SystemCmdFloat {
        header: header.clone(),
        enable: true,
        ignore_overrides: false,
        clear_override: false,
        command,
    };
    (
        SteeringCmd {
            header: header.clone(),
            enable: true,
            ignore_overrides: false,
            clear_override: false,
            command: wheel,
            rotation_rate: o.steering_rate,
        },
        system(throttle),
        system(brake),
    )
}

/// Whether an Ackermann command is the stop [`ackermann`] sends (zero steering and speed,
/// a deceleration of at least `stop_decel`).
pub fn is_stop(d: &AckermannDrive, stop_decel: f64) -> bool {
    d.steering_angle == 0.0 && d.speed == 0.0 && f64::from(d.acceleration) <= -stop_decel + 1e-6
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::RoadFrameConfig;

    #[test]
    fn a_message_arrives_when_dds_received_it() {
        let now = Instant::now();
        let back = Duration::from_secs(4);
        assert_eq!(arrival(now, 100.0, None, back), now);
        assert_eq!(arrival(now, 100.0, Some(101.0), back), now);
        assert_eq!(arrival(now, 100.0, Some(f64::NAN), back), now);
        assert_eq!(
            arrival(now, 100.0, Some(99.5), back),
            now - Duration::from_millis(500)
        );
        assert_eq!(arrival(now, 100.0, Some(-1e300), back), now - back);
    }

    #[test]
    fn a_drive_and_a_stop_are_encoded_field_by_field() {
        let frame = RoadFrame::new(RoadFrameConfig::default());
        let drive = Command::Drive {
            control: bait::sim::Control::new(0.2, -0.4),
            speed: 1.0,
        };
        let stop = Command::Stop(crate::bridge::StopReason::Watchdog);
        // Ackermann: the steering angle as the model's (its sign kept), speed and
        // acceleration in map units (the default frame is the model's).
        let a = ackermann(&drive, 3.0, &frame, Header::default()).drive;
        assert_eq!(
            (
                a.steering_angle,
                a.steering_angle_velocity,
                a.speed,
                a.acceleration,
                a.jerk
            ),
            (0.2, 0.0, 1.0, -0.4, 0.0)
        );
        let a = ackermann(&stop, 3.0, &frame, Header::default()).drive;
        assert_eq!((a.steering_angle, a.speed, a.acceleration), (0.0, 0.0, -3.0));
        assert!(is_stop(&a, 3.0));
        // PACMod: the wheel at the steering ratio, one pedal at its share of full travel, the
        // other released; a stop centres the wheel, releases the throttle and brakes fully.
        // Every command engages the system and lets the driver override it.
        let cfg = RosConfig::default();
        let o = &cfg.output;
        for (command, expected) in [
            (&drive, (0.2 * o.steering_ratio, 0.0, 0.4 / o.brake_full)),
            (&stop, (0.0, 0.0, 1.0)),
        ] {
            let (steer, throttle, brake) = pacmod3(command, &cfg, Header::default());
            assert_eq!(
                (steer.command, throttle.command, brake.command),
                expected,
                "{command:?}"
            );
            assert_eq!(steer.rotation_rate, o.steering_rate);
            assert!(steer.enable && !steer.ignore_overrides && !steer.clear_override);
            for pedal in [&throttle, &brake] {
                assert!(pedal.enable && !pedal.ignore_overrides && !pedal.clear_override);
            }
        }
        let accelerate = Command::Drive {
            control: bait::sim::Control::new(0.0, 0.5),
            speed: 1.0,
        };
        let (_, throttle, brake) = pacmod3(&accelerate, &cfg, Header::default());
        assert_eq!((throttle.command, brake.command), (0.5 / o.accel_full, 0.0));
        // Beyond a pedal's full travel the pedal is at 1, no further.
        let mut short = RosConfig::default();
        (short.output.accel_full, short.output.brake_full) = (0.25, 0.25);
        let brake_hard = Command::Drive {
            control: bait::sim::Control::new(0.0, -0.5),
            speed: 0.5,
        };
        let pedals = |c: &Command| {
            let (_, throttle, brake) = pacmod3(c, &short, Header::default());
            (throttle.command, brake.command)
        };
        assert_eq!(
            (pedals(&accelerate), pedals(&brake_hard)),
            ((1.0, 0.0), (0.0, 1.0))
        );
    }

    #[test]
    fn a_scaled_scene_converts_acceleration_like_speed() {
        // road.scale = 0.5 (the model's scene driven twice as large): the Ackermann speed is
        // converted to map m/s (model 1.0 → map 2.0), and so is the acceleration (model 0.5 →
        // map 1.0 m/s²); sent as is, the car was asked to reach twice the speed at half the
        // model's rate (and PACMod's pedal fraction, accel / accel_full, mixed units too).
        let frame = RoadFrame::new(RoadFrameConfig {
            scale: 0.5,
            ..RoadFrameConfig::default()
        });
        let command = Command::Drive {
            control: bait::sim::Control::new(0.0, 0.5),
            speed: 1.0,
        };
        let m = ackermann(&command, 3.0, &frame, Header::default());
        assert_eq!(m.drive.speed, 2.0);
        assert_eq!(
            m.drive.acceleration, 1.0,
            "model 0.5 m/s² sent as {} map m/s² while the speed was scaled ×2",
            m.drive.acceleration
        );
    }
}
