//! The BAIT node over real DDS (RustDDS participants on the loopback of a network namespace
//! each test creates): odometry in, commands out at the period; the watchdog; the e-stop
//! latch and reset; bad messages; the PACMod 3 adapter; the stop hold at the end, and a second
//! signal ending it.
//!
//! A test rig plays the vehicle: its own ROS 2 node publishes both odometries (the scene's
//! start poses moving along the road) and the e-stop/start topics, and subscribes to the
//! node's command, PACMod and diagnostics topics. The rig and the node share one thread, so
//! the timeline (when odometry stops, when the first stop command arrives) is exact.

use bait::sim::{JointState, World};
use bait_ros::bridge::Bridge;
use bait_ros::config::Adapter;
use bait_ros::input::RoadFrame;
use bait_ros::msg::{
    AckermannDriveStamped, Bool, DiagnosticArray, Odometry, SystemCmdFloat, Time, TriggerRequest,
    TriggerResponse,
};
use bait_ros::netns::isolate_test;
use bait_ros::node::{
    advertise, context, drain, is_stop, new_node, qos, ros_name, service_mapping, subscribe, BaitNode,
};
use bait_ros::sim::odometry;
use bait_ros::RosConfig;
use ros2_client::{Client, Node, Publisher, ServiceTypeName, Subscription};
use std::time::{Duration, Instant};

const PERIOD: f64 = 0.1;

struct Rig {
    cfg: RosConfig,
    node: BaitNode,
    frame: RoadFrame,
    test_node: Node,
    ego: Publisher<Odometry>,
    human: Publisher<Odometry>,
    estop: Publisher<Bool>,
    estop_reset: Publisher<Bool>,
    start: Publisher<Bool>,
    commands: Subscription<AckermannDriveStamped>,
    brake: Subscription<SystemCmdFloat>,
    diagnostics: Subscription<DiagnosticArray>,
    t0: Instant,
    next_tick: Instant,
    last_odom: Instant,
    scene: JointState,
    /// Odometry is published while true.
    feeding: bool,
    /// (time since t0, command) as received over DDS.
    received: Vec<(f64, AckermannDriveStamped)>,
    brakes: Vec<f64>,
    /// (time since t0, the command was a stop) of every tick, as the node decided it.
    ticks: Vec<(f64, bool)>,
    diags: Vec<DiagnosticArray>,
    errors: u64,
    /// Time of the last odometry published.
    last_published: f64,
}

impl Rig {
    fn new(adapter: Adapter) -> Self {
        Self::configured(adapter, |_| {})
    }

    /// [`Rig::new`] with the node's configuration changed by `tweak` first.
    fn configured(adapter: Adapter, tweak: impl FnOnce(&mut RosConfig)) -> Self {
        Self::driving(adapter, tweak, |cfg, model| {
            BaitNode::new(cfg, model, None).unwrap()
        })
    }

    /// [`Rig::configured`] with the node `node` makes from the configuration and the model.
    fn driving(
        adapter: Adapter,
        tweak: impl FnOnce(&mut RosConfig),
        node: impl FnOnce(&RosConfig, &bait::Config) -> BaitNode,
    ) -> Self {
        let mut cfg = RosConfig {
            period: PERIOD,
            ..RosConfig::default()
        };
        cfg.output.adapter = adapter;
        tweak(&mut cfg);
        // A map frame away from the road frame: UTM-like origin, lane heading north-east.
        cfg.road.origin_x = 500_000.0;
        cfg.road.origin_y = 4_400_000.0;
        cfg.road.heading = 0.7;
        let mut model = bait::Config::default();
        model.experiment.steps = 10_000;
        // A lighter planner: the tests time the loop, not the planner.
        model.planner.samples = 64;
        let node = node(&cfg, &model);
        let ctx = context(cfg.domain_id, true).unwrap();
        let mut test_node = new_node(&ctx, "vehicle_rig").unwrap();
        let t = &cfg.topics;
        let now = Instant::now();
        Self {
            ego: advertise(&mut test_node, &t.ego_odom).unwrap(),
            human: advertise(&mut test_node, &t.human_odom).unwrap(),
            estop: advertise(&mut test_node, &t.estop).unwrap(),
            estop_reset: advertise(&mut test_node, &t.estop_reset).unwrap(),
            start: advertise(&mut test_node, &t.episode_start).unwrap(),
            commands: subscribe(&mut test_node, &t.command).unwrap(),
            brake: subscribe(&mut test_node, &t.pacmod_brake).unwrap(),
            diagnostics: subscribe(&mut test_node, &t.diagnostics).unwrap(),
            test_node,
            frame: RoadFrame::new(cfg.road),
            scene: World::new(&model.world).reset(),
            node,
            cfg,
            t0: now,
            next_tick: now,
            last_odom: now,
            feeding: false,
            received: Vec::new(),
            brakes: Vec::new(),
            ticks: Vec::new(),
            diags: Vec::new(),
            errors: 0,
            last_published: f64::NAN,
        }
    }

    fn now(&self) -> f64 {
        self.t0.elapsed().as_secs_f64()
    }

    /// Runs the node and the rig for `secs`; `bad` may replace the ego odometry message.
    fn run_with(&mut self, secs: f64, bad: impl FnMut(&mut Odometry)) {
        self.run_publishing(secs, bad, |_| None);
    }

    /// Runs the node and the rig for `secs`; after each ego odometry, `extra` may publish
    /// another message of its making.
    fn run_with_extra(&mut self, secs: f64, extra: impl FnMut(&Odometry) -> Option<Odometry>) {
        self.run_publishing(secs, |_| {}, extra);
    }

    fn run_publishing(
        &mut self,
        secs: f64,
        mut bad: impl FnMut(&mut Odometry),
        mut extra: impl FnMut(&Odometry) -> Option<Odometry>,
    ) {
        let end = Instant::now() + Duration::from_secs_f64(secs);
        while Instant::now() < end {
            let now = Instant::now();
            if self.feeding && now.duration_since(self.last_odom) >= Duration::from_millis(20) {
                // Both cars move along the road at their speed (model time = wall time × 10).
                let dt = now.duration_since(self.last_odom).as_secs_f64() * 10.0;
                self.scene.robot.x += self.scene.robot.v * dt;
                self.scene.human.x += self.scene.human.v * dt;
                self.last_odom = now;
                let mut ego = odometry(&self.frame, &self.cfg, &self.scene.robot, "base_link");
                bad(&mut ego);
                let also = extra(&ego);
                let _ = self.ego.publish(ego);
                if let Some(m) = also {
                    let _ = self.ego.publish(m);
                }
                let _ = self.human.publish(odometry(
                    &self.frame,
                    &self.cfg,
                    &self.scene.human,
                    "human_base_link",
                ));
                self.last_published = self.now();
            }
            // The node reads its subscriptions continuously and ticks at the period, as
            // `BaitNode::run` does.
            self.node.receive();
            if now >= self.next_tick {
                let command = self.node.tick();
                self.ticks.push((self.now(), command.is_stop()));
                self.next_tick += Duration::from_secs_f64(PERIOD);
            }
            let t = self.now();
            for c in drain(&self.commands, &mut self.errors) {
                self.received.push((t, c));
            }
            self.brakes
                .extend(drain(&self.brake, &mut self.errors).iter().map(|b| b.command));
            self.diags.extend(drain(&self.diagnostics, &mut self.errors));
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    fn run(&mut self, secs: f64) {
        self.run_with(secs, |_| {});
    }

    /// Feeds odometry and asks for an episode until the node drives (a start published
    /// before discovery matched the node's reader would be lost).
    fn start_episode(&mut self) {
        self.last_odom = Instant::now();
        self.feeding = true;
        self.run(0.3);
        let deadline = Instant::now() + Duration::from_secs(10);
        while self.ticks.last().is_none_or(|(_, stop)| *stop) {
            assert!(Instant::now() < deadline, "the episode did not start");
            self.start.publish(Bool { data: true }).unwrap();
            self.run(0.3);
        }
        self.run(0.3);
    }

    fn is_stop(&self, c: &AckermannDriveStamped) -> bool {
        is_stop(&c.drive, self.cfg.watchdog.stop_decel)
    }

    /// Commands received after `t`.
    fn since(&self, t: f64) -> impl Iterator<Item = &(f64, AckermannDriveStamped)> {
        self.received.iter().filter(move |(at, _)| *at > t)
    }

    /// Waits (running) until every participant has matched: the rig hears the node's
    /// commands, and the node hears the rig (an e-stop reset is harmless before any e-stop).
    fn discover(&mut self) {
        let deadline = Instant::now() + Duration::from_secs(20);
        while self.received.is_empty() {
            assert!(Instant::now() < deadline, "DDS discovery did not complete");
            self.run(0.05);
        }
        self.run(0.3);
    }
}

#[test]
fn bridge_takes_odometry_and_commands_at_the_period_over_dds() {
    if !isolate_test("bridge_takes_odometry_and_commands_at_the_period_over_dds") {
        return;
    }
    let mut rig = Rig::new(Adapter::Pacmod3);
    rig.discover();
    // Startup: without odometry every command is a stop, and PACMod brakes fully.
    rig.run(0.5);
    assert!(rig.received.len() >= 4);
    assert!(rig.received.iter().all(|(_, c)| rig.is_stop(c)));
    assert!(!rig.brakes.is_empty() && rig.brakes.iter().all(|&b| b == 1.0));
    // Odometry alone does not start an episode: still stops.
    rig.last_odom = Instant::now();
    rig.feeding = true;
    let before_start = rig.now();
    rig.run(0.4);
    assert!(rig.since(before_start).all(|(_, c)| rig.is_stop(c)));
    // (Repeated if it was published before discovery matched the node's reader.)
    let deadline = Instant::now() + Duration::from_secs(10);
    let started = loop {
        rig.start.publish(Bool { data: true }).unwrap();
        let at = rig.now();
        rig.run(0.3);
        if rig.ticks.iter().any(|(t, stop)| *t > at && !stop) {
            break at;
        }
        assert!(Instant::now() < deadline, "the episode did not start");
    };
    rig.run(1.7);
    let driving: Vec<f64> = rig
        .since(started)
        .filter(|(_, c)| !rig.is_stop(c))
        .map(|(t, _)| *t)
        .collect();
    assert!(driving.len() >= 15, "{} driving commands in 2 s", driving.len());
    assert!(
        driving[0] - started < 3.0 * PERIOD,
        "first drive {:.3} s after the start",
        driving[0] - started
    );
    // Commands arrive at the control period (median gap within half a period of it).
    let mut gaps: Vec<f64> = driving.windows(2).map(|w| w[1] - w[0]).collect();
    gaps.sort_by(f64::total_cmp);
    let median = gaps[gaps.len() / 2];
    assert!((median - PERIOD).abs() < 0.5 * PERIOD, "median gap {median:.3} s");
    // Driving commands carry the controller's control within the car's bounds, in base_link.
    let world = World::new(&bait::Config::default().world);
    for (_, c) in rig.since(started).filter(|(_, c)| !rig.is_stop(c)) {
        assert!(f64::from(c.drive.steering_angle.abs()) <= world.robot.steer_max + 1e-6);
        assert!(f64::from(c.drive.acceleration.abs()) <= world.robot.accel_max + 1e-6);
        assert_eq!(c.header.frame_id, "base_link");
    }
    // PACMod gets commands too, no longer full brake.
    assert!(rig.brakes.iter().any(|&b| b < 1.0));
    // The session heard the steps, in the road frame (start poses back from the UTM frame).
    let b = rig.node.bridge();
    assert!(b.stats.steps >= 15);
    let first = &b.steps()[0];
    assert!((first.robot_y - 10.0).abs() < 1e-6 && (first.human_y).abs() < 1e-6);
    assert!(first.robot_x >= 13.0 - 1e-6 && first.robot_theta.abs() < 1e-9);
    // Diagnostics carry the posterior, β, cost terms, gate and timing.
    let last = rig.diags.last().unwrap();
    let status = &last.status[0];
    for key in [
        "phi_hat",
        "z_hat",
        "b_y",
        "beta",
        "costs",
        "gated",
        "gated_fraction",
        "step_ms",
        "overrun",
    ] {
        assert!(status.value(key).is_some(), "diagnostics lack `{key}`");
    }
    let phi: f64 = status.value("phi_hat").unwrap().parse().unwrap();
    assert!(phi > 0.0 && phi < 1.0);
    assert!(status.value("costs").unwrap().contains("task.lane="));
}

#[test]
fn watchdog_stops_on_stale_odometry_and_resumes_with_fresh_data() {
    if !isolate_test("watchdog_stops_on_stale_odometry_and_resumes_with_fresh_data") {
        return;
    }
    let mut rig = Rig::new(Adapter::Ackermann);
    rig.discover();
    rig.start_episode();
    rig.run(0.5);
    assert!(rig.received.iter().rev().take(3).all(|(_, c)| !rig.is_stop(c)));
    let steps_before = rig.node.bridge().stats.steps;
    // The odometry publisher stops.
    rig.feeding = false;
    let last_odom = rig.last_published;
    rig.run(0.6);
    let first_stop = rig
        .since(last_odom)
        .find(|(_, c)| rig.is_stop(c))
        .map(|(t, _)| *t)
        .expect("a stop command after the odometry stopped");
    let stale_after = rig.cfg.stale_after();
    // The first tick with no odometry newer than the last step's stops the car: a state the
    // session has already taken is not stepped on again, so the stop comes at most two ticks
    // after the last message (the first may still step on it), before the data is even stale
    // (ticks come every period; a slow machine may delay one).
    let first_stop_tick = rig
        .ticks
        .iter()
        .find(|(t, stop)| *t > last_odom && *stop)
        .map(|(t, _)| *t)
        .unwrap();
    assert!(
        first_stop_tick - last_odom <= 3.0 * PERIOD,
        "first stop {:.3} s after the last odometry",
        first_stop_tick - last_odom
    );
    let why = rig
        .node
        .bridge()
        .events()
        .iter()
        .rev()
        .find(|e| e.event == "watchdog_stop")
        .map(|e| e.detail.clone())
        .unwrap_or_default();
    assert!(why.contains("no new odometry"), "stopped for: {why}");
    // Once the last message is older than the stale limit, the ticks judge both inputs stale
    // (the diagnostics say so); until then, and before the outage, they were fresh.
    assert!(stale_after < 0.6, "the outage outlasts the stale limit");
    let judged: Vec<String> = rig
        .diags
        .iter()
        .filter_map(|d| d.status.first()?.value("ego_odom").map(str::to_string))
        .collect();
    assert!(
        judged.iter().any(|h| h.starts_with("stale (")),
        "the ego odometry was never judged stale: {judged:?}"
    );
    // Over DDS: the stop arrives, and every command from it until fresh data is a stop.
    assert!(first_stop >= first_stop_tick);
    assert!(rig.since(first_stop - 1e-9).all(|(_, c)| rig.is_stop(c)));
    let steps_paused = rig.node.bridge().stats.steps;
    // The data returns.
    rig.last_odom = Instant::now();
    rig.feeding = true;
    rig.run(0.05);
    let returned = rig.now() - 0.05;
    rig.run(0.6);
    let resume = rig
        .since(returned)
        .find(|(_, c)| !rig.is_stop(c))
        .map(|(t, _)| *t)
        .expect("driving resumes with fresh odometry");
    assert!(
        resume - returned <= 2.0 * PERIOD + 0.05,
        "resumed {:.3} s after the data returned",
        resume - returned
    );
    let b = rig.node.bridge();
    assert_eq!(b.stats.watchdog_stops, 1);
    assert!(b.stats.steps > steps_paused);
    let events: Vec<&str> = b.events().iter().map(|e| e.event.as_str()).collect();
    let stop_at = events.iter().position(|&e| e == "watchdog_stop").expect("logged");
    assert!(events[stop_at..].contains(&"resume"));
    eprintln!(
        "watchdog timeline (s since the rig started; period {PERIOD} s, stale after {stale_after} s): \
         last odometry {last_odom:.3}, first stop tick {first_stop_tick:.3} (+{:.3}), first stop command received over DDS {first_stop:.3}, data back {returned:.3}, \
         first driving command {resume:.3} (+{:.3}); steps before/while stopped/after: {steps_before}/{steps_paused}/{}; \
         logged: {}",
        first_stop_tick - last_odom,
        resume - returned,
        b.stats.steps,
        b.events()
            .iter()
            .filter(|e| e.event == "watchdog_stop" || e.event == "resume")
            .map(|e| format!("{} at {:.3} ({})", e.event, e.t, e.detail))
            .collect::<Vec<_>>()
            .join("; ")
    );
}

#[test]
fn emergency_stop_latches_until_an_explicit_reset() {
    if !isolate_test("emergency_stop_latches_until_an_explicit_reset") {
        return;
    }
    let mut rig = Rig::new(Adapter::Ackermann);
    rig.discover();
    rig.start_episode();
    assert!(!rig.is_stop(&rig.received.last().unwrap().1));
    rig.estop.publish(Bool { data: true }).unwrap();
    rig.run(0.05);
    let pressed = rig.now();
    rig.run(0.4);
    assert!(rig.since(pressed + PERIOD).all(|(_, c)| rig.is_stop(c)));
    // Released: still latched.
    rig.estop.publish(Bool { data: false }).unwrap();
    rig.run(0.05);
    let released = rig.now();
    rig.run(0.4);
    assert!(rig.since(released).count() >= 3);
    assert!(rig.since(released).all(|(_, c)| rig.is_stop(c)));
    // A press of the reset (the topic reads false, then true) while the e-stop is asserted
    // again is refused.
    rig.estop.publish(Bool { data: true }).unwrap();
    rig.estop_reset.publish(Bool { data: false }).unwrap();
    rig.run(0.05);
    rig.estop_reset.publish(Bool { data: true }).unwrap();
    rig.run(0.05);
    let refused = rig.now();
    rig.run(0.3);
    assert!(rig.since(refused).all(|(_, c)| rig.is_stop(c)));
    assert!(rig.node.bridge().estop_latched());
    // Released, and the refused press still held: it resets nothing (a reset is a press).
    rig.estop.publish(Bool { data: false }).unwrap();
    rig.run(0.05);
    rig.estop_reset.publish(Bool { data: true }).unwrap();
    rig.run(0.05);
    let held = rig.now();
    rig.run(0.3);
    assert!(rig.since(held).all(|(_, c)| rig.is_stop(c)));
    assert!(rig.node.bridge().estop_latched());
    // The reset button released and pressed again: driving resumes.
    rig.estop_reset.publish(Bool { data: false }).unwrap();
    rig.run(0.05);
    rig.estop_reset.publish(Bool { data: true }).unwrap();
    rig.run(0.05);
    let reset = rig.now();
    rig.run(0.4);
    assert!(
        rig.since(reset).any(|(_, c)| !rig.is_stop(c)),
        "no driving command after the reset; the safety log: {:?}",
        rig.node.bridge().events()
    );
    let b = rig.node.bridge();
    assert!(!b.estop_latched());
    let events: Vec<&str> = b.events().iter().map(|e| e.event.as_str()).collect();
    assert!(events.contains(&"estop_latched"));
    assert!(events.contains(&"estop_reset"));
    let refusal = |why: &str| {
        b.events()
            .iter()
            .any(|e| e.event == "estop_reset_refused" && e.detail.contains(why))
    };
    assert!(refusal("still asserted"), "{:?}", b.events());
    assert!(refusal("already true"), "{:?}", b.events());
}

#[test]
fn bad_messages_stop_the_car_or_are_dropped() {
    if !isolate_test("bad_messages_stop_the_car_or_are_dropped") {
        return;
    }
    let mut rig = Rig::new(Adapter::Ackermann);
    rig.discover();
    rig.start_episode();
    let drive_ok = |rig: &Rig, t: f64| rig.since(t).any(|(_, c)| !rig.is_stop(c));
    let all_stop = |rig: &Rig, t: f64| rig.since(t).all(|(_, c)| rig.is_stop(c));
    assert!(drive_ok(&rig, 0.0));

    // NaN poses: stop until valid data returns.
    let t = rig.now();
    rig.run_with(0.4, |m| m.pose.pose.position.x = f64::NAN);
    assert!(all_stop(&rig, t + PERIOD + 0.03), "NaN poses must stop the car");
    let t = rig.now();
    rig.run(0.4);
    assert!(drive_ok(&rig, t));

    // A wrong frame: stop.
    let t = rig.now();
    rig.run_with(0.4, |m| m.header.frame_id = "odom".into());
    assert!(
        all_stop(&rig, t + PERIOD + 0.03),
        "a wrong frame must stop the car"
    );
    let t = rig.now();
    rig.run(0.4);
    assert!(drive_ok(&rig, t));

    // Out-of-order stamps (after every message, a copy stamped 0.3 s in the past): dropped
    // and counted; the in-order ones keep the car driving. The copies come beside the
    // in-order messages, not in place of every other one: on a saturated host the rig
    // publishes less often, and a tick that saw only replaced messages would rightly stop
    // for "no new odometry since the last step". The offset stays below the stale limit plus
    // the clock skew (0.2 + 0.5 s): a copy read after a stall in the node's loop starts the
    // stream over, is judged against the clock alone and, stamped a second back, would be
    // refused as `late` and stop the car.
    let t = rig.now();
    rig.run_with_extra(0.5, |m| {
        let mut old = m.clone();
        old.header.stamp = Time::from_secs_f64(m.header.stamp.as_secs_f64() - 0.3);
        Some(old)
    });
    assert!(rig.since(t).count() >= 3);
    assert!(
        rig.since(t).all(|(_, c)| !rig.is_stop(c)),
        "out-of-order stamps alone must not stop the car: {:?}",
        rig.node
            .bridge()
            .events()
            .iter()
            .rev()
            .take(4)
            .collect::<Vec<_>>()
    );

    // A jump beyond physical bounds: stop.
    let t = rig.now();
    rig.run_with(0.1, |m| m.pose.pose.position.x += 100.0);
    rig.run_with(0.3, |m| {
        m.pose.pose.position.x += if flip_sign() { 100.0 } else { -100.0 }
    });
    assert!(
        rig.since(t + PERIOD + 0.03).any(|(_, c)| rig.is_stop(c)),
        "a jump must stop the car"
    );

    let s = rig.node.bridge().summary();
    assert!(s.rejected_ego["non_finite"] >= 10);
    assert!(s.rejected_ego["wrong_frame"] >= 10);
    assert!(s.rejected_ego["out_of_order"] >= 2);
    assert!(s.rejected_ego["jump"] >= 1);
    assert_eq!(s.rejected_human.values().sum::<u64>(), 0);
    assert!(s.watchdog_stops >= 3);
    // Nothing non-finite reached the records.
    for r in rig.node.bridge().steps() {
        assert!(r.robot_x.is_finite() && r.phi_hat.is_finite() && r.b_y.is_finite());
    }
}

/// Alternates true/false across calls (a position that keeps jumping back and forth).
fn flip_sign() -> bool {
    use std::sync::atomic::{AtomicBool, Ordering};
    static FLIP: AtomicBool = AtomicBool::new(false);
    !FLIP.fetch_xor(true, Ordering::Relaxed)
}

impl Rig {
    fn trigger_client(
        &mut self,
        service: &bait_ros::config::TopicConfig,
    ) -> Client<TriggerRequest, TriggerResponse> {
        self.test_node
            .create_client(
                service_mapping(self.cfg.services.mapping),
                &ros_name(service).unwrap(),
                &ServiceTypeName::new("std_srvs", "Trigger"),
                qos(service),
                qos(service),
            )
            .unwrap()
    }

    /// Calls a Trigger service (retrying until discovery lets a request through) while the
    /// rig and the node run.
    fn call(&mut self, client: &Client<TriggerRequest, TriggerResponse>) -> TriggerResponse {
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            assert!(Instant::now() < deadline, "no response from the service");
            let id = client.send_request(TriggerRequest::default()).unwrap();
            let wait = Instant::now() + Duration::from_millis(300);
            while Instant::now() < wait {
                self.run(0.01);
                if let Ok(Some((got, response))) = client.receive_response() {
                    if got == id {
                        return response;
                    }
                }
            }
        }
    }
}

#[test]
fn services_start_an_episode_and_reset_the_emergency_stop() {
    if !isolate_test("services_start_an_episode_and_reset_the_emergency_stop") {
        return;
    }
    let mut rig = Rig::new(Adapter::Ackermann);
    let start = rig.trigger_client(&rig.cfg.services.episode_start.clone());
    let reset = rig.trigger_client(&rig.cfg.services.estop_reset.clone());
    rig.discover();
    rig.last_odom = Instant::now();
    rig.feeding = true;
    rig.run(0.3);
    let r = rig.call(&start);
    assert!(r.success, "{}", r.message);
    let called = rig.now();
    rig.run(0.5);
    assert!(
        rig.since(called).any(|(_, c)| !rig.is_stop(c)),
        "the service started the episode"
    );
    let again = rig.call(&start);
    assert!(!again.success && again.message.contains("open"));
    // The e-stop latches; the reset service refuses while it is asserted, then releases.
    rig.estop.publish(Bool { data: true }).unwrap();
    rig.run(0.3);
    assert!(rig.node.bridge().estop_latched());
    let refused = rig.call(&reset);
    assert!(!refused.success);
    assert_eq!(refused.message, "refused: the e-stop input is still asserted");
    rig.estop.publish(Bool { data: false }).unwrap();
    rig.run(0.3);
    assert!(rig.node.bridge().estop_latched());
    let released = rig.call(&reset);
    assert!(released.success, "{}", released.message);
    let at = rig.now();
    rig.run(0.4);
    assert!(rig.since(at).any(|(_, c)| !rig.is_stop(c)));
}

#[test]
fn a_node_whose_episodes_are_done_holds_the_car_at_a_stop_before_it_exits() {
    if !isolate_test("a_node_whose_episodes_are_done_holds_the_car_at_a_stop_before_it_exits") {
        return;
    }
    let mut rig = Rig::new(Adapter::Ackermann);
    rig.discover();
    let before = rig.node.bridge().summary();
    // No episode open and none left to play: `run` skips the control loop and publishes
    // `final_stop_periods` stops (with diagnostics) before it returns.
    rig.node.bridge_mut().set_max_episodes(0);
    let started = rig.now();
    let after = rig.node.run(&std::sync::atomic::AtomicBool::new(false));
    let n = rig.cfg.final_stop_periods as usize;
    assert_eq!(n, 5);
    assert_eq!(after.commands_published - before.commands_published, n);
    assert_eq!(after.stop_commands - before.stop_commands, n);
    assert!(
        rig.now() - started >= n as f64 * PERIOD * 0.9,
        "one stop a period"
    );
    // They arrive over DDS, every one a stop, with the final diagnostics.
    let deadline = Instant::now() + Duration::from_secs(5);
    let mut stops = 0;
    let mut done_diags = 0;
    while (stops < n || done_diags == 0) && Instant::now() < deadline {
        for c in drain(&rig.commands, &mut rig.errors) {
            assert!(is_stop(&c.drive, rig.cfg.watchdog.stop_decel));
            stops += 1;
        }
        done_diags += drain(&rig.diagnostics, &mut rig.errors)
            .iter()
            .filter(|d| d.status.iter().any(|s| s.value("episodes_done") == Some("0")))
            .count();
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(stops >= n, "{stops} of {n} final stops arrived");
    assert!(done_diags > 0);
}

#[test]
fn a_second_signal_ends_the_stop_hold_of_a_node_told_to_stop() {
    if !isolate_test("a_second_signal_ends_the_stop_hold_of_a_node_told_to_stop") {
        return;
    }
    use std::sync::atomic::{AtomicBool, Ordering};
    // A hold of 2 s, so that a busy machine has time to deliver its first stop before the end.
    let mut rig = Rig::configured(Adapter::Ackermann, |c| c.final_stop_periods = 20);
    rig.discover();
    let before = rig.node.bridge().summary();
    let n = rig.cfg.final_stop_periods as usize;
    assert_eq!(n, 20);
    let stop_decel = rig.cfg.watchdog.stop_decel;
    // Told to stop (a first signal) with episodes still to play: the node shuts the bridge down
    // and holds the car at a stop. A second signal, sent once the hold's first stop has
    // arrived over DDS, ends the hold.
    let (shutdown, abort) = (AtomicBool::new(true), AtomicBool::new(false));
    let Rig { node, commands, .. } = &mut rig;
    let (after, heard) = std::thread::scope(|s| {
        let listener = s.spawn(|| {
            let mut errors = 0;
            let mut heard = Vec::new();
            let deadline = Instant::now() + Duration::from_secs(5);
            while heard.is_empty() && Instant::now() < deadline {
                heard.extend(drain(commands, &mut errors));
                std::thread::sleep(Duration::from_millis(2));
            }
            abort.store(true, Ordering::Relaxed);
            heard
        });
        let after = node.run_until(&shutdown, &abort);
        (after, listener.join().unwrap())
    });
    assert!(!heard.is_empty(), "the hold's first stop arrived over DDS");
    assert!(heard.iter().all(|c| is_stop(&c.drive, stop_decel)));
    let held = after.commands_published - before.commands_published;
    assert!(
        (1..n).contains(&held),
        "{held} stops of the {n}-period hold were sent"
    );
    assert_eq!(after.stop_commands - before.stop_commands, held);
    assert!(rig.node.bridge().events().iter().any(|e| e.event == "shutdown"));
}

/// A sample on the e-stop topic that does not decode as a `std_msgs/Bool` (no byte where the
/// bool goes): a broken or foreign publisher.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
struct NotABool {}

impl ros2_client::Message for NotABool {}

impl bait_ros::msg::RosMessage for NotABool {
    const TYPE: &'static str = "std_msgs/msg/Bool";
}

#[test]
fn an_undecodable_emergency_stop_sample_latches_the_stop() {
    if !isolate_test("an_undecodable_emergency_stop_sample_latches_the_stop") {
        return;
    }
    let mut rig = Rig::new(Adapter::Ackermann);
    rig.discover();
    rig.start_episode();
    assert!(!rig.node.bridge().estop_latched());
    let broken: Publisher<NotABool> = advertise(&mut rig.test_node, &rig.cfg.topics.estop.clone()).unwrap();
    // Published until the node has read one (the new writer must be discovered first).
    let deadline = Instant::now() + Duration::from_secs(20);
    while !rig.node.bridge().estop_latched() {
        assert!(
            Instant::now() < deadline,
            "an undecodable e-stop sample did not latch the stop"
        );
        broken.publish(NotABool {}).unwrap();
        rig.run(0.05);
    }
    let latched = rig.now();
    rig.run(0.4);
    assert!(rig.since(latched + PERIOD).count() >= 2);
    assert!(rig.since(latched + PERIOD).all(|(_, c)| rig.is_stop(c)));
    let events: Vec<&str> = rig
        .node
        .bridge()
        .events()
        .iter()
        .map(|e| e.event.as_str())
        .collect();
    assert!(events.contains(&"estop_latched"), "{events:?}");
}

/// A controller of a user's own: keeps lane for its first `finite` decisions, then answers
/// NaN.
struct FailsAfter {
    finite: usize,
}

impl bait::control::Controller for FailsAfter {
    fn act(&mut self, _: &bait::control::Observation<'_>) -> bait::sim::Control {
        match self.finite.checked_sub(1) {
            Some(left) => {
                self.finite = left;
                bait::sim::Control::default()
            }
            None => bait::sim::Control::new(0.0, f64::NAN),
        }
    }
}

#[test]
fn a_node_driving_a_controller_of_ones_own_stops_when_its_control_is_not_finite() {
    if !isolate_test("a_node_driving_a_controller_of_ones_own_stops_when_its_control_is_not_finite") {
        return;
    }
    let mut rig = Rig::driving(
        Adapter::Ackermann,
        |_| {},
        |cfg, model| {
            let own = Box::new(FailsAfter { finite: 5 });
            let bridge = Bridge::with_controller(cfg, model, None, own, "fails-after", 99).unwrap();
            BaitNode::with_bridge(bridge).unwrap()
        },
    );
    rig.discover();
    let started = rig.now();
    rig.start_episode();
    rig.run(1.5);
    let drives = rig.since(started).filter(|(_, c)| !rig.is_stop(c)).count();
    assert!(
        (1..=5).contains(&drives),
        "{drives} drive commands from 5 finite decisions"
    );
    // Every command after the controller failed is a stop, and the diagnostics say why.
    assert!(rig.received.iter().rev().take(5).all(|(_, c)| rig.is_stop(c)));
    let status = &rig.diags.last().unwrap().status[0];
    assert_eq!(status.value("stop"), Some("invalid_control"), "{status:?}");
    let b = rig.node.bridge();
    assert!(b.stats.invalid_controls >= 1);
    assert_eq!(b.steps()[0].controller, "fails-after");
}
