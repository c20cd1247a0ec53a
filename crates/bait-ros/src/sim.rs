//! Simulated nodes for `bait ros demo` and the tests: a vehicle that integrates the kinematic
//! bicycle from the published Ackermann commands, and a human-driven car that is the
//! simulated human of the experiments ([`bait_lab::runner::simulated_subject`]). Both publish
//! `nav_msgs/msg/Odometry` in the map frame and talk to the BAIT node only over DDS.
//!
//! Both integrate in small sub-steps (a tenth of the control period) with model time running
//! at `world.dt / period` model seconds per wall second, so a demo at a short period is a
//! faster-than-real-time replay of the same scene. A `std_msgs/Bool` on [`RESET_TOPIC`] puts
//! both cars back at the scene's start poses and holds them there until the first driving
//! command after the next episode start; the human car chooses a new grid action whenever a
//! new robot command arrives (the start of a decision step), seeing the robot's previous
//! command as a_R^{t−1}.

use crate::config::{Reliability, RosConfig, TopicConfig};
use crate::input::RoadFrame;
use crate::msg::{AckermannDriveStamped, Bool, Header, Odometry, Quaternion, Time};
use crate::node::{advertise, context, drain, is_stop, new_node, subscribe, NodeError};
use bait::control::ControllerKind;
use bait::human::{EpisodeEnd, FeatureModel, HumanAgent, HumanView};
use bait::sim::{Control, EpisodeOutcome, JointState, VehicleParams, VehicleState, World};
use bait::Config;
use ros2_client::{Node, Publisher, Subscription};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// The topic that resets the simulated cars (`std_msgs/msg/Bool`, true).
pub const RESET_TOPIC: &str = "/bait_sim/reset";

/// The reset topic's configuration.
pub fn reset_topic() -> TopicConfig {
    TopicConfig {
        name: RESET_TOPIC.to_string(),
        reliability: Reliability::Reliable,
        durability: crate::config::Durability::Volatile,
        depth: 10,
    }
}

/// The odometry of a road-frame state, in the map frame of `cfg`.
pub fn odometry(frame: &RoadFrame, cfg: &RosConfig, s: &VehicleState, child: &str) -> Odometry {
    let (x, y, yaw, v) = frame.to_map(s);
    let mut m = Odometry {
        header: Header {
            stamp: Time::now(),
            frame_id: cfg.frame_id.clone(),
        },
        child_frame_id: child.to_string(),
        ..Odometry::default()
    };
    m.pose.pose.position.x = x;
    m.pose.pose.position.y = y;
    m.pose.pose.orientation = Quaternion::from_yaw(yaw);
    m.twist.twist.linear.x = v;
    m
}

/// The physics of one car, with a real brake (speed down to zero).
fn physics(p: &VehicleParams) -> VehicleParams {
    VehicleParams { v_min: 0.0, ..*p }
}

/// Common clock and reset handling of the simulated cars.
struct SimClock {
    tick: Duration,
    model_per_wall: f64,
}

impl SimClock {
    fn new(cfg: &RosConfig, model: &Config) -> Self {
        Self {
            tick: Duration::from_secs_f64(cfg.period / 10.0).max(Duration::from_millis(5)),
            model_per_wall: model.world.dt / cfg.period,
        }
    }

    /// Advances a simulated car's `state` under `control` by the model time that passed
    /// since `last` (a `held` car stays where it is).
    fn advance(
        &self,
        last: &mut Instant,
        params: &VehicleParams,
        state: &mut VehicleState,
        control: Control,
        held: bool,
    ) {
        let now = Instant::now();
        let h = now.duration_since(*last).as_secs_f64() * self.model_per_wall;
        *last = now;
        if !held {
            *state = params.step(*state, control, h);
        }
    }
}

/// The simulated robot car.
pub struct VehicleSim {
    cfg: RosConfig,
    frame: RoadFrame,
    params: VehicleParams,
    start: VehicleState,
    clock: SimClock,
    _node: Node,
    commands: Subscription<AckermannDriveStamped>,
    reset: Subscription<Bool>,
    start_sub: Subscription<Bool>,
    odom: Publisher<Odometry>,
}

impl VehicleSim {
    /// A vehicle on the topics of `cfg` with the robot car of `model`.
    pub fn new(cfg: &RosConfig, model: &Config) -> Result<Self, NodeError> {
        let ctx = context(cfg.domain_id, cfg.loopback_only)?;
        let mut node = new_node(&ctx, "sim_vehicle")?;
        let world = World::new(&model.world);
        Ok(Self {
            frame: RoadFrame::new(cfg.road),
            params: physics(&world.robot),
            start: world.reset().robot,
            clock: SimClock::new(cfg, model),
            commands: subscribe(&mut node, &cfg.topics.command)?,
            reset: subscribe(&mut node, &reset_topic())?,
            start_sub: subscribe(&mut node, &cfg.topics.episode_start)?,
            odom: advertise(&mut node, &cfg.topics.ego_odom)?,
            _node: node,
            cfg: cfg.clone(),
        })
    }

    /// Runs until `shutdown`.
    pub fn run(&mut self, shutdown: &AtomicBool) {
        let mut state = self.start;
        let mut control = Control::default();
        let (mut held, mut armed) = (true, false);
        let mut errors = 0;
        let mut last = Instant::now();
        while !shutdown.load(Ordering::Relaxed) {
            if drain(&self.reset, &mut errors).iter().any(|b| b.data) {
                state = self.start;
                control = Control::default();
                (held, armed) = (true, false);
            }
            if drain(&self.start_sub, &mut errors).iter().any(|b| b.data) {
                armed = true;
            }
            for c in drain(&self.commands, &mut errors) {
                let stop = is_stop(&c.drive, self.cfg.watchdog.stop_decel);
                if armed && !stop {
                    held = false;
                }
                control = Control::new(f64::from(c.drive.steering_angle), f64::from(c.drive.acceleration));
            }
            self.clock
                .advance(&mut last, &self.params, &mut state, control, held);
            let _ = self
                .odom
                .publish(odometry(&self.frame, &self.cfg, &state, "base_link"));
            std::thread::sleep(self.clock.tick);
        }
    }
}

/// The simulated human-driven car.
pub struct HumanCarSim {
    cfg: RosConfig,
    frame: RoadFrame,
    world: World,
    features: FeatureModel,
    params: VehicleParams,
    clock: SimClock,
    human: Box<dyn HumanAgent>,
    _node: Node,
    commands: Subscription<AckermannDriveStamped>,
    ego: Subscription<Odometry>,
    reset: Subscription<Bool>,
    start_sub: Subscription<Bool>,
    odom: Publisher<Odometry>,
    /// Grid actions chosen, in order.
    pub actions: Vec<usize>,
}

impl HumanCarSim {
    /// The simulated human of `bait run`'s trial `cfg.trial` under `cfg.controller`, driving
    /// the human car of `model` on the topics of `cfg`.
    pub fn new(cfg: &RosConfig, model: &Config) -> Result<Self, NodeError> {
        let kind = ControllerKind::from_name(&cfg.controller).unwrap_or(ControllerKind::BaitAdapt);
        let ctx = context(cfg.domain_id, cfg.loopback_only)?;
        let mut node = new_node(&ctx, "sim_human_car")?;
        let world = World::new(&model.world);
        Ok(Self {
            frame: RoadFrame::new(cfg.road),
            features: FeatureModel::new(&world, &model.human),
            params: physics(&world.human),
            clock: SimClock::new(cfg, model),
            human: Box::new(bait_lab::runner::simulated_subject(model, kind, cfg.trial)),
            commands: subscribe(&mut node, &cfg.topics.command)?,
            ego: subscribe(&mut node, &cfg.topics.ego_odom)?,
            reset: subscribe(&mut node, &reset_topic())?,
            start_sub: subscribe(&mut node, &cfg.topics.episode_start)?,
            odom: advertise(&mut node, &cfg.topics.human_odom)?,
            world,
            _node: node,
            cfg: cfg.clone(),
            actions: Vec::new(),
        })
    }

    /// Runs until `shutdown`.
    pub fn run(&mut self, shutdown: &AtomicBool) {
        let start = self.world.reset();
        let mut state = start.human;
        let mut robot = start.robot;
        let mut prev = start;
        let mut control = Control::default();
        let mut robot_held = Control::default();
        let (mut held, mut armed, mut in_episode) = (true, false, false);
        // What the simulated driver is told at the episode's end.
        let mut outcome = EpisodeOutcome::start(&start);
        let mut errors = 0;
        let mut last = Instant::now();
        while !shutdown.load(Ordering::Relaxed) {
            if drain(&self.reset, &mut errors).iter().any(|b| b.data) {
                if in_episode {
                    let last = JointState { robot, human: state };
                    outcome.finish(&self.world, &last);
                    self.human.end_episode(&EpisodeEnd::new(last, &outcome));
                }
                state = start.human;
                control = Control::default();
                robot_held = Control::default();
                (held, armed, in_episode) = (true, false, false);
            }
            if drain(&self.start_sub, &mut errors).iter().any(|b| b.data) {
                armed = true;
            }
            if let Some(o) = drain(&self.ego, &mut errors).last() {
                let p = &o.pose.pose;
                robot = self.frame.to_road(
                    p.position.x,
                    p.position.y,
                    p.orientation.yaw(),
                    o.twist.twist.linear.x,
                );
            }
            for c in drain(&self.commands, &mut errors) {
                let stop = is_stop(&c.drive, self.cfg.watchdog.stop_decel);
                if armed && !stop && held {
                    held = false;
                    in_episode = true;
                    self.human.begin_episode();
                    prev = JointState { robot, human: state };
                    outcome = EpisodeOutcome::start(&prev);
                }
                if held {
                    continue;
                }
                // A new decision step: the human chooses a_H^t seeing a_R^{t-1}.
                let now_state = JointState { robot, human: state };
                outcome.record(&self.world.event(&prev, &now_state));
                let a = self.human.act(&HumanView {
                    features: &self.features,
                    prev: &prev,
                    state: &now_state,
                    robot_held,
                    interacting: self.world.interacting(&now_state),
                });
                self.actions.push(a);
                control = self.features.actions().get(a).copied().unwrap_or_default();
                robot_held = Control::new(f64::from(c.drive.steering_angle), f64::from(c.drive.acceleration));
                prev = now_state;
            }
            self.clock
                .advance(&mut last, &self.params, &mut state, control, held);
            let _ = self
                .odom
                .publish(odometry(&self.frame, &self.cfg, &state, "human_base_link"));
            std::thread::sleep(self.clock.tick);
        }
    }
}
