//! From odometry to the model's state, and the watchdog over each input.
//!
//! [`RoadFrame`] turns a map-frame `nav_msgs/Odometry` (RTK GNSS in UTM, or any local map)
//! into the model's (x, y, θ, v) in the road frame of the merge lane. [`OdomInput`] keeps the
//! last valid odometry of one car and judges every new message: a non-finite pose or twist, a
//! wrong `header.frame_id`, a `child_frame_id` that is no body frame (empty, or the map
//! frame: the twist would not be the car's forward speed), a position beyond the session's range, a speed or a jump beyond
//! physical bounds, or a stamp too far from the node's clock (`late` or `future`, by
//! `watchdog.max_clock_skew`) makes the input invalid until a valid message arrives, and
//! until the next tick has seen it ([`OdomInput::mark_seen`]) even if a valid one follows at
//! once; a stamp not newer than the last accepted one is dropped (out of order, or the same
//! message repeated); an input whose last valid message arrived, or was stamped, more than
//! `stale_periods · period` ago (plus the clock skew for the stamp) is stale, so a publisher
//! that repeats one message goes stale like one that went silent. The node publishes a stop
//! whenever either input is not [`Health::Fresh`].

use crate::config::{RoadFrameConfig, RosConfig};
use crate::msg::{Odometry, Time};
use bait::sim::{JointState, VehicleState};
use std::fmt;
use std::time::{Duration, Instant};

/// The map → road transform of [`RoadFrameConfig`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoadFrame {
    cfg: RoadFrameConfig,
    cos: f64,
    sin: f64,
}

impl RoadFrame {
    /// The transform of a (validated) configuration.
    pub fn new(cfg: RoadFrameConfig) -> Self {
        let (sin, cos) = cfg.heading.sin_cos();
        Self { cfg, cos, sin }
    }

    /// A map pose (x, y, yaw) and forward speed as the model's state in the road frame.
    pub fn to_road(&self, x: f64, y: f64, yaw: f64, speed: f64) -> VehicleState {
        let (dx, dy) = (x - self.cfg.origin_x, y - self.cfg.origin_y);
        let s = self.cfg.scale;
        VehicleState {
            x: (self.cos * dx + self.sin * dy) * s,
            y: (-self.sin * dx + self.cos * dy) * s,
            theta: wrap_angle(yaw - self.cfg.heading),
            v: speed * s,
        }
    }

    /// A road-frame state as a map pose (x, y, yaw) and forward speed.
    pub fn to_map(&self, r: &VehicleState) -> (f64, f64, f64, f64) {
        let s = self.cfg.scale;
        let (rx, ry) = (r.x / s, r.y / s);
        (
            self.cfg.origin_x + self.cos * rx - self.sin * ry,
            self.cfg.origin_y + self.sin * rx + self.cos * ry,
            wrap_angle(r.theta + self.cfg.heading),
            r.v / s,
        )
    }
}

/// An angle in (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let t = a.rem_euclid(std::f64::consts::TAU);
    if t > std::f64::consts::PI {
        t - std::f64::consts::TAU
    } else {
        t
    }
}

/// Why a message was not accepted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Rejection {
    /// A NaN or infinite pose, orientation or twist, or a quaternion whose norm is further
    /// from 1 than `watchdog.quaternion_tolerance`.
    NonFinite,
    /// `header.frame_id` is not the configured map frame.
    WrongFrame,
    /// `child_frame_id` is empty or the map frame itself: the twist is not given in the car's
    /// body frame, so `twist.linear.x` is not its forward speed.
    ChildFrame,
    /// The stamp is not newer than the last accepted one: an older message, or the same one
    /// again (dropped; the input stays as it was, and goes stale if nothing newer comes).
    OutOfOrder,
    /// Faster than `watchdog.max_speed`.
    Speed,
    /// Farther than `watchdog.max_jump` from the previous message.
    Jump,
    /// A finite position beyond the session's range ([`JointState::MAX_POSITION`]).
    OutOfRange,
    /// Stamped more than the stale limit plus `watchdog.max_clock_skew` before it arrived (by
    /// the node's clock): old data (a replayed bag, a queue that backed up).
    Late,
    /// Stamped more than `watchdog.max_clock_skew` after it arrived (by the node's clock):
    /// the publisher's clock is wrong.
    Future,
}

impl Rejection {
    /// Every kind, for counters.
    pub const ALL: [Rejection; 9] = [
        Rejection::NonFinite,
        Rejection::WrongFrame,
        Rejection::ChildFrame,
        Rejection::OutOfOrder,
        Rejection::Speed,
        Rejection::Jump,
        Rejection::OutOfRange,
        Rejection::Late,
        Rejection::Future,
    ];

    /// Snake-case name.
    pub fn name(self) -> &'static str {
        match self {
            Rejection::NonFinite => "non_finite",
            Rejection::WrongFrame => "wrong_frame",
            Rejection::ChildFrame => "child_frame",
            Rejection::OutOfOrder => "out_of_order",
            Rejection::Speed => "speed",
            Rejection::Jump => "jump",
            Rejection::OutOfRange => "out_of_range",
            Rejection::Late => "late",
            Rejection::Future => "future",
        }
    }
}

/// The state of one input at a control tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Health {
    /// No valid message yet.
    Missing,
    /// A message was rejected (not merely out of order) and no valid one followed, or one was
    /// rejected since the last tick ([`OdomInput::mark_seen`]) even if a valid one followed.
    Invalid(Rejection),
    /// The last valid message arrived, or was stamped, this long ago, beyond the limit (s).
    Stale(f64),
    /// Usable.
    Fresh(VehicleState),
}

impl Health {
    /// The state when fresh.
    pub fn fresh(&self) -> Option<VehicleState> {
        match self {
            Health::Fresh(s) => Some(*s),
            _ => None,
        }
    }
}

impl fmt::Display for Health {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Health::Missing => f.write_str("missing"),
            Health::Invalid(r) => write!(f, "invalid ({})", r.name()),
            Health::Stale(age) => write!(f, "stale ({:.0} ms old)", age * 1e3),
            Health::Fresh(_) => f.write_str("fresh"),
        }
    }
}

/// The last accepted message of one input.
#[derive(Debug, Clone, Copy)]
struct Accepted {
    state: VehicleState,
    /// `header.stamp` (s since the epoch).
    stamp: f64,
    /// When it arrived.
    at: Instant,
}

/// The watchdog over one car's odometry.
#[derive(Debug, Clone)]
pub struct OdomInput {
    frame: RoadFrame,
    frame_id: String,
    max_jump: f64,
    max_speed: f64,
    /// `watchdog.max_clock_skew`, None when stamps are not compared with the node's clock
    /// (`watchdog.check_stamp_clock` false).
    max_clock_skew: Option<f64>,
    quaternion_tolerance: f64,
    stale_after: Duration,
    /// A node-clock instant and the wall-clock time (s since the epoch) at it: the node's
    /// clock at any instant, to compare with the stamps ([`OdomInput::set_clock`]).
    clock: (Instant, f64),
    last: Option<Accepted>,
    /// The reference the next message's jump is measured from (the last message that passed
    /// the finiteness and frame checks, accepted or not).
    reference: Option<VehicleState>,
    rejected: Option<Rejection>,
    /// A rejection since the last [`OdomInput::mark_seen`]: held so that the next tick sees it
    /// even when a valid message followed before that tick.
    unseen: Option<Rejection>,
    check_jumps: bool,
    /// Accepted messages.
    pub accepted: u64,
    /// Rejected messages per kind, in [`Rejection::ALL`] order.
    pub rejections: [u64; Rejection::ALL.len()],
}

impl OdomInput {
    /// The watchdog of a (validated) node configuration; its clock is the wall clock now.
    pub fn new(cfg: &RosConfig) -> Self {
        Self {
            frame: RoadFrame::new(cfg.road),
            frame_id: cfg.frame_id.clone(),
            max_jump: cfg.watchdog.max_jump,
            max_speed: cfg.watchdog.max_speed,
            max_clock_skew: cfg
                .watchdog
                .check_stamp_clock
                .then_some(cfg.watchdog.max_clock_skew),
            quaternion_tolerance: cfg.watchdog.quaternion_tolerance,
            stale_after: Duration::from_secs_f64(cfg.stale_after()),
            clock: (Instant::now(), Time::now().as_secs_f64()),
            last: None,
            reference: None,
            rejected: None,
            unseen: None,
            check_jumps: true,
            accepted: 0,
            rejections: [0; Rejection::ALL.len()],
        }
    }

    /// Sets the node's clock: the wall-clock time `wall` (s since the epoch) at `at`. The
    /// node calls it whenever it reads, so that a step of the wall clock (NTP) is followed.
    pub fn set_clock(&mut self, at: Instant, wall: f64) {
        self.clock = (at, wall);
    }

    /// The node's wall-clock time at `at` (s since the epoch).
    pub fn wall_time(&self, at: Instant) -> f64 {
        let (i0, w0) = self.clock;
        if at >= i0 {
            w0 + (at - i0).as_secs_f64()
        } else {
            w0 - (i0 - at).as_secs_f64()
        }
    }

    /// Whether a jump makes a message invalid. Off between episodes, when the cars may be
    /// repositioned: any finite message in the right frame is accepted then.
    pub fn set_jump_check(&mut self, on: bool) {
        self.check_jumps = on;
    }

    /// Judges a message that arrived at `now`; returns the rejection, if any.
    pub fn receive(&mut self, msg: &Odometry, now: Instant) -> Option<Rejection> {
        let verdict = self.judge(msg, now);
        match verdict {
            Ok((state, stamp)) => {
                self.last = Some(Accepted {
                    state,
                    stamp,
                    at: now,
                });
                self.reference = Some(state);
                self.rejected = None;
                self.accepted += 1;
                None
            }
            Err(r) => {
                let i = Rejection::ALL.iter().position(|&k| k == r).unwrap_or(0);
                self.rejections[i] += 1;
                if r != Rejection::OutOfOrder {
                    self.rejected = Some(r);
                    self.unseen = Some(r);
                }
                Some(r)
            }
        }
    }

    fn judge(&mut self, msg: &Odometry, now: Instant) -> Result<(VehicleState, f64), Rejection> {
        let p = &msg.pose.pose;
        let q = &p.orientation;
        let lin = &msg.twist.twist.linear;
        let values = [
            p.position.x,
            p.position.y,
            p.position.z,
            q.x,
            q.y,
            q.z,
            q.w,
            lin.x,
            lin.y,
            lin.z,
        ];
        let q_norm = (q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w).sqrt();
        let tol = self.quaternion_tolerance;
        if values.iter().any(|v| !v.is_finite()) || !(1.0 - tol..=1.0 + tol).contains(&q_norm) {
            // The stream is broken: the next valid message starts a new reference.
            self.reference = None;
            return Err(Rejection::NonFinite);
        }
        if msg.header.frame_id != self.frame_id {
            self.reference = None;
            return Err(Rejection::WrongFrame);
        }
        // nav_msgs/Odometry gives the twist in `child_frame_id`; the model reads linear.x as
        // the car's forward speed, which only a body frame gives.
        if msg.child_frame_id.is_empty() || msg.child_frame_id == msg.header.frame_id {
            self.reference = None;
            return Err(Rejection::ChildFrame);
        }
        // Order and jumps are judged between consecutive messages of an unbroken stream. After
        // a gap (the last accepted message is stale) the stream starts over: the car may have
        // moved on legitimately, and the publisher's clock may have been reset.
        let gap = self
            .last
            .is_none_or(|a| now.saturating_duration_since(a.at) > self.stale_after);
        let stamp = msg.header.stamp.as_secs_f64();
        if let Some(a) = self.last.filter(|_| !gap) {
            // The same stamp again is a repeat, not news: a frozen publisher goes stale.
            if stamp <= a.stamp {
                return Err(Rejection::OutOfOrder);
            }
        }
        // The stamp against the node's clock at arrival: a message stamped long before it
        // arrived is old data, one stamped after it arrived comes from a wrong clock.
        if let Some(skew) = self.max_clock_skew {
            let lag = self.wall_time(now) - stamp;
            if lag < -skew {
                self.reference = None;
                return Err(Rejection::Future);
            }
            if lag > self.stale_after.as_secs_f64() + skew {
                self.reference = None;
                return Err(Rejection::Late);
            }
        }
        let state = self.frame.to_road(p.position.x, p.position.y, q.yaw(), lin.x);
        if !state.x.is_finite() || !state.y.is_finite() || !state.v.is_finite() {
            self.reference = None;
            return Err(Rejection::NonFinite);
        }
        if state.x.abs() > JointState::MAX_POSITION || state.y.abs() > JointState::MAX_POSITION {
            self.reference = None;
            return Err(Rejection::OutOfRange);
        }
        let reference = self.reference.replace(state).filter(|_| !gap);
        if state.v.abs() > self.max_speed {
            return Err(Rejection::Speed);
        }
        if self.check_jumps {
            if let Some(r) = reference {
                if (state.x - r.x).hypot(state.y - r.y) > self.max_jump {
                    return Err(Rejection::Jump);
                }
            }
        }
        Ok((state, stamp))
    }

    /// The input's health at `now`.
    pub fn health(&self, now: Instant) -> Health {
        if let Some(r) = self.rejected.or(self.unseen) {
            return Health::Invalid(r);
        }
        match self.last {
            None => Health::Missing,
            Some(a) => {
                let age = now.saturating_duration_since(a.at).as_secs_f64();
                let limit = self.stale_after.as_secs_f64();
                if age > limit {
                    return Health::Stale(age);
                }
                // How long ago the message was stamped, by the node's clock, when stamps are
                // compared with it.
                if let Some(skew) = self.max_clock_skew {
                    let stamp_age = self.wall_time(now) - a.stamp;
                    if stamp_age > limit + skew {
                        return Health::Stale(stamp_age);
                    }
                }
                Health::Fresh(a.state)
            }
        }
    }

    /// A tick has seen the input's health: a rejection that a valid message has since
    /// cleared no longer makes it invalid.
    pub fn mark_seen(&mut self) {
        self.unseen = None;
    }

    /// The stamp of the last accepted message (s since the epoch).
    pub fn last_stamp(&self) -> Option<f64> {
        self.last.map(|a| a.stamp)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::{Header, Quaternion, Time};

    fn odom(x: f64, y: f64, yaw: f64, v: f64, stamp: f64, frame: &str) -> Odometry {
        let mut m = Odometry {
            header: Header {
                stamp: Time::from_secs_f64(stamp),
                frame_id: frame.to_string(),
            },
            child_frame_id: "base_link".to_string(),
            ..Odometry::default()
        };
        m.pose.pose.position.x = x;
        m.pose.pose.position.y = y;
        m.pose.pose.orientation = Quaternion::from_yaw(yaw);
        m.twist.twist.linear.x = v;
        m
    }

    #[test]
    fn road_frame_rotates_translates_and_scales() {
        let f = RoadFrame::new(RoadFrameConfig {
            origin_x: 500_000.0,
            origin_y: 4_400_000.0,
            heading: std::f64::consts::FRAC_PI_2,
            scale: 0.5,
        });
        // 10 m north of the origin, heading north, is 5 model metres along the road.
        let s = f.to_road(500_000.0, 4_400_010.0, std::f64::consts::FRAC_PI_2, 2.0);
        assert!((s.x - 5.0).abs() < 1e-9 && s.y.abs() < 1e-9 && s.theta.abs() < 1e-12);
        assert_eq!(s.v, 1.0);
        // 4 m west is 2 model metres to the left.
        let s = f.to_road(499_996.0, 4_400_000.0, 0.0, 0.0);
        assert!(s.x.abs() < 1e-9 && (s.y - 2.0).abs() < 1e-9);
        assert!((s.theta + std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        let (x, y, yaw, v) = f.to_map(&s);
        assert!((x - 499_996.0).abs() < 1e-6 && (y - 4_400_000.0).abs() < 1e-6);
        assert!(yaw.abs() < 1e-12 && v == 0.0);
    }

    #[test]
    fn a_twist_in_no_body_frame_is_rejected() {
        // A twist in the map frame (or in no named frame) is not the car's forward speed.
        let cfg = RosConfig::default();
        let mut input = OdomInput::new(&cfg);
        let t0 = Instant::now();
        input.set_clock(t0, 11.0);
        for (k, child) in ["map", ""].into_iter().enumerate() {
            let stamp = 10.0 + 0.2 * k as f64;
            let mut world_twist = odom(0.0, 0.0, 0.0, 1.0, stamp, "map");
            world_twist.child_frame_id = child.into();
            assert_eq!(
                input.receive(&world_twist, t0),
                Some(Rejection::ChildFrame),
                "`{child}`"
            );
            assert_eq!(input.health(t0), Health::Invalid(Rejection::ChildFrame));
            assert_eq!(
                input.receive(&odom(0.0, 0.0, 0.0, 1.0, stamp + 0.1, "map"), t0),
                None
            );
            input.mark_seen();
            assert!(input.health(t0).fresh().is_some());
        }
    }

    #[test]
    fn bad_messages_are_rejected_and_invalidate_until_valid_data() {
        let cfg = RosConfig::default();
        let mut input = OdomInput::new(&cfg);
        let t0 = Instant::now();
        // The node's clock reads 11 s at t0: the stamps below are 0.4 to 1 s old.
        input.set_clock(t0, 11.0);
        assert_eq!(input.health(t0), Health::Missing);
        assert_eq!(input.receive(&odom(0.0, 0.0, 0.0, 1.0, 10.0, "map"), t0), None);
        assert!(input.health(t0).fresh().is_some());
        assert_eq!(
            input.receive(&odom(f64::NAN, 0.0, 0.0, 1.0, 10.1, "map"), t0),
            Some(Rejection::NonFinite)
        );
        assert_eq!(input.health(t0), Health::Invalid(Rejection::NonFinite));
        assert_eq!(input.receive(&odom(0.1, 0.0, 0.0, 1.0, 10.2, "map"), t0), None);
        // Valid again, but the rejection holds until a tick has seen it.
        assert_eq!(input.health(t0), Health::Invalid(Rejection::NonFinite));
        input.mark_seen();
        assert!(input.health(t0).fresh().is_some());
        assert_eq!(
            input.receive(&odom(0.2, 0.0, 0.0, 1.0, 10.3, "odom"), t0),
            Some(Rejection::WrongFrame)
        );
        assert_eq!(input.health(t0), Health::Invalid(Rejection::WrongFrame));
        assert_eq!(input.receive(&odom(0.2, 0.0, 0.0, 1.0, 10.3, "map"), t0), None);
        input.mark_seen();
        // An older stamp is dropped without invalidating the input, and so is the same stamp
        // again (a repeated message).
        assert_eq!(
            input.receive(&odom(0.15, 0.0, 0.0, 1.0, 10.25, "map"), t0),
            Some(Rejection::OutOfOrder)
        );
        assert_eq!(
            input.receive(&odom(0.2, 0.0, 0.0, 1.0, 10.3, "map"), t0),
            Some(Rejection::OutOfOrder)
        );
        assert!(input.health(t0).fresh().is_some());
        // A jump invalidates; a message consistent with the jumped position then re-validates
        // (once a tick has seen the jump).
        assert_eq!(
            input.receive(&odom(50.0, 0.0, 0.0, 1.0, 10.4, "map"), t0),
            Some(Rejection::Jump)
        );
        assert_eq!(input.health(t0), Health::Invalid(Rejection::Jump));
        assert_eq!(input.receive(&odom(50.1, 0.0, 0.0, 1.0, 10.5, "map"), t0), None);
        assert_eq!(input.health(t0), Health::Invalid(Rejection::Jump));
        input.mark_seen();
        assert!(input.health(t0).fresh().is_some());
        assert_eq!(
            input.receive(&odom(50.2, 0.0, 0.0, 99.0, 10.6, "map"), t0),
            Some(Rejection::Speed)
        );
        // Finite, but beyond the session's range.
        assert_eq!(
            input.receive(&odom(2e9, 0.0, 0.0, 1.0, 10.7, "map"), t0),
            Some(Rejection::OutOfRange)
        );
        assert_eq!(input.rejections, [1, 1, 0, 2, 1, 1, 1, 0, 0]);
        assert_eq!(input.accepted, 4);
    }

    #[test]
    fn an_input_goes_stale_after_the_configured_periods() {
        let cfg = RosConfig {
            period: 0.1,
            ..RosConfig::default()
        };
        let mut input = OdomInput::new(&cfg);
        let t0 = Instant::now();
        input.set_clock(t0, 1.0);
        input.receive(&odom(0.0, 0.0, 0.0, 1.0, 1.0, "map"), t0);
        assert!(input.health(t0 + Duration::from_millis(190)).fresh().is_some());
        assert!(matches!(
            input.health(t0 + Duration::from_millis(210)),
            Health::Stale(_)
        ));
    }

    #[test]
    fn a_stamp_from_the_future_is_refused_and_does_not_lock_the_input_out() {
        let cfg = RosConfig {
            period: 0.1,
            ..RosConfig::default()
        };
        let mut input = OdomInput::new(&cfg);
        let t0 = Instant::now();
        input.set_clock(t0, 1.0);
        assert_eq!(input.receive(&odom(0.0, 0.0, 0.0, 1.0, 1.0, "map"), t0), None);
        // One message with a bad clock, then the real ones again.
        let future = f64::from(i32::MAX);
        assert_eq!(
            input.receive(&odom(0.1, 0.0, 0.0, 1.0, future, "map"), t0),
            Some(Rejection::Future)
        );
        assert_eq!(input.health(t0), Health::Invalid(Rejection::Future));
        let soon = t0 + Duration::from_millis(100);
        assert_eq!(input.receive(&odom(0.2, 0.0, 0.0, 1.0, 1.1, "map"), soon), None);
        input.mark_seen();
        assert!(input.health(soon).fresh().is_some());
        // Within the skew it is accepted (and orders the stream from then on).
        let skew = cfg.watchdog.max_clock_skew;
        assert_eq!(
            input.receive(&odom(0.3, 0.0, 0.0, 1.0, 1.1 + 0.9 * skew, "map"), soon),
            None
        );
        assert_eq!(
            input.receive(&odom(0.35, 0.0, 0.0, 1.0, 1.1, "map"), soon),
            Some(Rejection::OutOfOrder)
        );
    }

    #[test]
    fn a_simulators_clock_is_accepted_when_stamps_are_not_compared_with_the_nodes() {
        let mut cfg = RosConfig {
            period: 0.1,
            ..RosConfig::default()
        };
        cfg.watchdog.check_stamp_clock = false;
        let mut input = OdomInput::new(&cfg);
        let t0 = Instant::now();
        // The node's wall clock says 2026; the simulator's /clock started at 0.
        input.set_clock(t0, 1.8e9);
        assert_eq!(input.receive(&odom(0.0, 0.0, 0.0, 1.0, 3.0, "map"), t0), None);
        assert!(input.health(t0).fresh().is_some());
        // Repeats still go stale, by arrival time.
        let later = t0 + Duration::from_millis(150);
        assert_eq!(
            input.receive(&odom(0.0, 0.0, 0.0, 1.0, 3.0, "map"), later),
            Some(Rejection::OutOfOrder)
        );
        assert!(matches!(
            input.health(t0 + Duration::from_millis(250)),
            Health::Stale(_)
        ));
        // Compared with the node's clock (the default), the same stamp is decades late.
        cfg.watchdog.check_stamp_clock = true;
        let mut checked = OdomInput::new(&cfg);
        checked.set_clock(t0, 1.8e9);
        assert_eq!(
            checked.receive(&odom(0.0, 0.0, 0.0, 1.0, 3.0, "map"), t0),
            Some(Rejection::Late)
        );
    }

    #[test]
    fn without_the_jump_check_cars_may_be_repositioned() {
        let mut input = OdomInput::new(&RosConfig::default());
        input.set_jump_check(false);
        let t0 = Instant::now();
        input.set_clock(t0, 2.0);
        input.receive(&odom(0.0, 0.0, 0.0, 1.0, 1.0, "map"), t0);
        assert_eq!(input.receive(&odom(90.0, 0.0, 0.0, 1.0, 2.0, "map"), t0), None);
    }

    #[test]
    fn an_unnormalised_quaternion_that_is_accepted_gives_its_true_yaw() {
        // |q| in [0.5, 1.5] passes the check, and yaw() = atan2(2(wz+xy), w²+x²−y²−z²) is the
        // yaw of the normalised rotation (1 − 2(y²+z²) in the second argument is right only
        // for a unit quaternion: scaled by 1.4 the yaw was off by tens of degrees).
        let mut input = OdomInput::new(&RosConfig::default());
        let mut m = odom(0.0, 0.0, 1.2, 1.0, Time::now().as_secs_f64(), "map");
        let q = m.pose.pose.orientation;
        m.pose.pose.orientation = Quaternion {
            x: q.x * 1.4,
            y: q.y * 1.4,
            z: q.z * 1.4,
            w: q.w * 1.4,
        };
        assert_eq!(input.receive(&m, Instant::now()), None, "accepted");
        let theta = input.health(Instant::now()).fresh().unwrap().theta;
        assert!((theta - 1.2).abs() < 1e-9, "yaw 1.2 rad read as {theta:.4} rad");
    }

    #[test]
    fn a_message_accepted_goes_stale_by_its_stamp_before_its_arrival() {
        // Accepted just inside the stamp limit (stale limit + clock skew before it arrived),
        // it is fresh on arrival and stale once its stamp is past the limit, while its arrival
        // age is still well under the stale limit.
        let cfg = RosConfig::default();
        let mut input = OdomInput::new(&cfg);
        let (t0, wall) = (Instant::now(), 1.0e9);
        input.set_clock(t0, wall);
        let (limit, skew) = (cfg.stale_after(), cfg.watchdog.max_clock_skew);
        let eps = (limit / 4.0).min(0.05);
        let stamp = wall - (limit + skew - eps);
        assert_eq!(input.receive(&odom(0.0, 0.0, 0.0, 1.0, stamp, "map"), t0), None);
        assert!(input.health(t0).fresh().is_some(), "{:?}", input.health(t0));
        let later = t0 + Duration::from_secs_f64(2.0 * eps);
        assert!(2.0 * eps < limit, "the arrival age stays under the limit");
        assert!(
            matches!(input.health(later), Health::Stale(age) if age > limit + skew),
            "{:?}",
            input.health(later)
        );
    }

    #[test]
    fn stamps_far_from_the_node_clock_are_not_fresh() {
        // The stamp is checked against the node's clock, not only used to order messages: a
        // sample stamped an hour ago (a replayed bag, a queue that backed up, a publisher with
        // a wrong clock) or a day ahead is not "fresh".
        let mut input = OdomInput::new(&RosConfig::default());
        let now = Time::now().as_secs_f64();
        let t0 = Instant::now();
        input.receive(&odom(0.0, 0.0, 0.0, 1.0, now - 3600.0, "map"), t0);
        assert!(input.health(t0).fresh().is_none(), "an hour-old sample is fresh");
        let mut input = OdomInput::new(&RosConfig::default());
        input.receive(&odom(0.0, 0.0, 0.0, 1.0, now + 86_400.0, "map"), t0);
        assert!(
            input.health(t0).fresh().is_none(),
            "a sample stamped tomorrow is fresh"
        );
    }
}
