//! From odometry to the model's state, and the watchdog over each input.
//!
//! [`RoadFrame`] turns a map-frame `nav_msgs/Odometry` (RTK GNSS in UTM, or any local map)
//! into the model's (x, y, θ, v) in the road frame of the merge lane. [`OdomInput`] keeps the
//! last valid odometry of one car and judges every new message: a non-finite pose or twist, a
//! wrong `header.frame_id`, a speed or a jump beyond physical bounds makes the input invalid
//! until a valid message arrives; a stamp older than the last accepted one is dropped
//! (out of order); an input whose last valid message arrived more than
//! `stale_periods · period` ago is stale. The node publishes a stop whenever either input is
//! not [`Health::Fresh`].

use crate::config::{RoadFrameConfig, RosConfig};
use crate::msg::Odometry;
use bait::sim::VehicleState;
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
    /// A NaN or infinite pose, orientation or twist, or a degenerate quaternion.
    NonFinite,
    /// `header.frame_id` is not the configured map frame.
    WrongFrame,
    /// The stamp is older than the last accepted one (dropped; the input stays as it was).
    OutOfOrder,
    /// Faster than `watchdog.max_speed`.
    Speed,
    /// Farther than `watchdog.max_jump` from the previous message.
    Jump,
}

impl Rejection {
    /// Every kind, for counters.
    pub const ALL: [Rejection; 5] = [
        Rejection::NonFinite,
        Rejection::WrongFrame,
        Rejection::OutOfOrder,
        Rejection::Speed,
        Rejection::Jump,
    ];

    /// Snake-case name.
    pub fn name(self) -> &'static str {
        match self {
            Rejection::NonFinite => "non_finite",
            Rejection::WrongFrame => "wrong_frame",
            Rejection::OutOfOrder => "out_of_order",
            Rejection::Speed => "speed",
            Rejection::Jump => "jump",
        }
    }
}

/// The state of one input at a control tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Health {
    /// No valid message yet.
    Missing,
    /// The latest message was rejected (not merely out of order) and no valid one followed.
    Invalid(Rejection),
    /// The last valid message arrived this long ago, beyond the limit (s).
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

/// The watchdog over one car's odometry.
#[derive(Debug, Clone)]
pub struct OdomInput {
    frame: RoadFrame,
    frame_id: String,
    max_jump: f64,
    max_speed: f64,
    stale_after: Duration,
    /// Last accepted state, its stamp (s) and arrival.
    last: Option<(VehicleState, f64, Instant)>,
    /// The reference the next message's jump is measured from (the last message that passed
    /// the finiteness and frame checks, accepted or not).
    reference: Option<VehicleState>,
    rejected: Option<Rejection>,
    check_jumps: bool,
    /// Accepted messages.
    pub accepted: u64,
    /// Rejected messages per kind, in [`Rejection::ALL`] order.
    pub rejections: [u64; 5],
}

impl OdomInput {
    /// The watchdog of a (validated) node configuration.
    pub fn new(cfg: &RosConfig) -> Self {
        Self {
            frame: RoadFrame::new(cfg.road),
            frame_id: cfg.frame_id.clone(),
            max_jump: cfg.watchdog.max_jump,
            max_speed: cfg.watchdog.max_speed,
            stale_after: Duration::from_secs_f64(cfg.stale_after()),
            last: None,
            reference: None,
            rejected: None,
            check_jumps: true,
            accepted: 0,
            rejections: [0; 5],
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
                self.last = Some((state, stamp, now));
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
        if values.iter().any(|v| !v.is_finite()) || !(0.5..=1.5).contains(&q_norm) {
            // The stream is broken: the next valid message starts a new reference.
            self.reference = None;
            return Err(Rejection::NonFinite);
        }
        if msg.header.frame_id != self.frame_id {
            self.reference = None;
            return Err(Rejection::WrongFrame);
        }
        // Order and jumps are judged between consecutive messages of an unbroken stream. After
        // a gap (the last accepted message is stale) the stream starts over: the car may have
        // moved on legitimately, and the publisher's clock may have been reset, so one stamp
        // far in the future (a bad clock) cannot lock the input out for good.
        let gap = self
            .last
            .is_none_or(|(_, _, at)| now.saturating_duration_since(at) > self.stale_after);
        let stamp = msg.header.stamp.as_secs_f64();
        if let Some((_, last_stamp, _)) = self.last.filter(|_| !gap) {
            if stamp < last_stamp {
                return Err(Rejection::OutOfOrder);
            }
        }
        let state = self.frame.to_road(p.position.x, p.position.y, q.yaw(), lin.x);
        if !state.x.is_finite() || !state.y.is_finite() || !state.v.is_finite() {
            return Err(Rejection::NonFinite);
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
        if let Some(r) = self.rejected {
            return Health::Invalid(r);
        }
        match self.last {
            None => Health::Missing,
            Some((state, _, at)) => {
                let age = now.saturating_duration_since(at);
                if age > self.stale_after {
                    Health::Stale(age.as_secs_f64())
                } else {
                    Health::Fresh(state)
                }
            }
        }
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
    fn bad_messages_are_rejected_and_invalidate_until_valid_data() {
        let cfg = RosConfig::default();
        let mut input = OdomInput::new(&cfg);
        let t0 = Instant::now();
        assert_eq!(input.health(t0), Health::Missing);
        assert_eq!(input.receive(&odom(0.0, 0.0, 0.0, 1.0, 10.0, "map"), t0), None);
        assert!(input.health(t0).fresh().is_some());
        assert_eq!(
            input.receive(&odom(f64::NAN, 0.0, 0.0, 1.0, 10.1, "map"), t0),
            Some(Rejection::NonFinite)
        );
        assert_eq!(input.health(t0), Health::Invalid(Rejection::NonFinite));
        assert_eq!(input.receive(&odom(0.1, 0.0, 0.0, 1.0, 10.2, "map"), t0), None);
        assert!(input.health(t0).fresh().is_some());
        assert_eq!(
            input.receive(&odom(0.2, 0.0, 0.0, 1.0, 10.3, "odom"), t0),
            Some(Rejection::WrongFrame)
        );
        assert_eq!(input.health(t0), Health::Invalid(Rejection::WrongFrame));
        assert_eq!(input.receive(&odom(0.2, 0.0, 0.0, 1.0, 10.3, "map"), t0), None);
        // An older stamp is dropped without invalidating the input.
        assert_eq!(
            input.receive(&odom(0.15, 0.0, 0.0, 1.0, 10.25, "map"), t0),
            Some(Rejection::OutOfOrder)
        );
        assert!(input.health(t0).fresh().is_some());
        // A jump invalidates; a message consistent with the jumped position then re-validates.
        assert_eq!(
            input.receive(&odom(50.0, 0.0, 0.0, 1.0, 10.4, "map"), t0),
            Some(Rejection::Jump)
        );
        assert_eq!(input.health(t0), Health::Invalid(Rejection::Jump));
        assert_eq!(input.receive(&odom(50.1, 0.0, 0.0, 1.0, 10.5, "map"), t0), None);
        assert_eq!(
            input.receive(&odom(50.2, 0.0, 0.0, 99.0, 10.6, "map"), t0),
            Some(Rejection::Speed)
        );
        assert_eq!(input.rejections, [1, 1, 1, 1, 1]);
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
        input.receive(&odom(0.0, 0.0, 0.0, 1.0, 1.0, "map"), t0);
        assert!(input.health(t0 + Duration::from_millis(190)).fresh().is_some());
        assert!(matches!(
            input.health(t0 + Duration::from_millis(210)),
            Health::Stale(_)
        ));
    }

    #[test]
    fn a_stamp_from_the_future_locks_the_input_out_only_until_it_is_stale() {
        let cfg = RosConfig {
            period: 0.1,
            ..RosConfig::default()
        };
        let mut input = OdomInput::new(&cfg);
        let t0 = Instant::now();
        assert_eq!(input.receive(&odom(0.0, 0.0, 0.0, 1.0, 1.0, "map"), t0), None);
        // One message with a bad clock, then the real ones again.
        let future = f64::from(i32::MAX);
        assert_eq!(input.receive(&odom(0.1, 0.0, 0.0, 1.0, future, "map"), t0), None);
        let soon = t0 + Duration::from_millis(100);
        assert_eq!(
            input.receive(&odom(0.2, 0.0, 0.0, 1.0, 1.2, "map"), soon),
            Some(Rejection::OutOfOrder)
        );
        // The stream is broken (the node stops the car meanwhile); after the gap it starts over.
        let later = t0 + Duration::from_millis(250);
        assert!(matches!(input.health(later), Health::Stale(_)));
        assert_eq!(input.receive(&odom(0.3, 0.0, 0.0, 1.0, 1.3, "map"), later), None);
        assert!(input.health(later).fresh().is_some());
        assert_eq!(
            input.receive(&odom(0.35, 0.0, 0.0, 1.0, 1.25, "map"), later),
            Some(Rejection::OutOfOrder)
        );
    }

    #[test]
    fn without_the_jump_check_cars_may_be_repositioned() {
        let mut input = OdomInput::new(&RosConfig::default());
        input.set_jump_check(false);
        let t0 = Instant::now();
        input.receive(&odom(0.0, 0.0, 0.0, 1.0, 1.0, "map"), t0);
        assert_eq!(input.receive(&odom(90.0, 0.0, 0.0, 1.0, 2.0, "map"), t0), None);
    }
}
