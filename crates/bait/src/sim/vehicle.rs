//! Vehicle state and the kinematic bicycle exactly as CARLO integrates it (SPEC §1).
//!
//! β = atan(½·tan δ); a = u − friction; v′ = clip(v + a·Δt, v_min, v_max);
//! θ′ = θ + ((v + v′)/l_r)·sin β·Δt/2; p′ = p + ((v + v′)/2)·Δt·[cos, sin]((θ + θ′)/2 + β),
//! with l_r = l_f = L/2.

use super::trig::{atan_branchless, sin_cos_branchless, tan_branchless, SIN_COS_LIMIT};
use serde::{Deserialize, Serialize};

/// Pose and speed of one car.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct VehicleState {
    /// Longitudinal position of the centre (m).
    pub x: f64,
    /// Lateral position of the centre (m), positive to the left.
    pub y: f64,
    /// Heading (rad), 0 along the road.
    pub theta: f64,
    /// Speed (m/s).
    pub v: f64,
}

impl VehicleState {
    /// Whether every coordinate is finite.
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.theta.is_finite() && self.v.is_finite()
    }
}

/// One car's control: steering angle and acceleration.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Control {
    /// Steering δ (rad), positive to the left.
    pub steer: f64,
    /// Acceleration command u (m/s²).
    pub accel: f64,
}

impl Control {
    /// A control from (steering, acceleration).
    pub const fn new(steer: f64, accel: f64) -> Self {
        Self { steer, accel }
    }

    /// Both components are finite.
    pub fn is_finite(&self) -> bool {
        self.steer.is_finite() && self.accel.is_finite()
    }
}

/// Physical parameters of one car.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleParams {
    /// Footprint length L (m); l_r = l_f = L/2.
    pub length: f64,
    /// Footprint width (m).
    pub width: f64,
    /// Minimum speed (m/s).
    pub v_min: f64,
    /// Maximum speed (m/s).
    pub v_max: f64,
    /// Steering bound (rad).
    pub steer_max: f64,
    /// Acceleration bound (m/s²).
    pub accel_max: f64,
    /// Constant friction deceleration (m/s²).
    pub friction: f64,
}

impl VehicleParams {
    /// The stop: no steering, this car's hardest braking.
    pub fn stop(&self) -> Control {
        Control::new(0.0, -self.accel_max)
    }

    /// Clips a control to this car's bounds.
    #[inline]
    pub fn clip(&self, c: Control) -> Control {
        Control {
            steer: c.steer.clamp(-self.steer_max, self.steer_max),
            accel: c.accel.clamp(-self.accel_max, self.accel_max),
        }
    }

    /// The state-independent part of a step with `control`: the clipped control, the net
    /// acceleration u − friction, the slip angle β = atan(½·tan δ) and sin β (the branch-free
    /// [`tan`](super::trig::tan), [`atan_branchless`] and [`sin_cos`](super::trig::sin_cos) of [`super::trig`]).
    #[inline(always)]
    pub fn prepare(&self, control: Control) -> PreparedControl {
        self.prepare_lanes(&[control])[0]
    }

    /// [`VehicleParams::prepare`] of L controls side by side: bit for bit the result of
    /// `prepare` control by control, but the branch-free tangent, arctangent and sine run in
    /// loops over the lanes, so they vectorise; a lane beyond [`SIN_COS_LIMIT`] (or NaN) is
    /// repaired with the library's, as [`tan`](super::trig::tan) and [`sin_cos`](super::trig::sin_cos) do.
    #[inline(always)]
    pub fn prepare_lanes<const L: usize>(&self, controls: &[Control; L]) -> [PreparedControl; L] {
        let c = crate::lanes::map(controls, |c| self.clip(c));
        let mut tan = [0.0; L];
        for i in 0..L {
            tan[i] = tan_branchless(c[i].steer);
        }
        for i in 0..L {
            if c[i].steer.abs() < SIN_COS_LIMIT {
                continue;
            }
            tan[i] = c[i].steer.tan();
        }
        let mut beta = [0.0; L];
        for i in 0..L {
            beta[i] = atan_branchless(0.5 * tan[i]);
        }
        let mut sin_beta = [0.0; L];
        for i in 0..L {
            sin_beta[i] = sin_cos_branchless(beta[i]).0;
        }
        for i in 0..L {
            if beta[i].abs() < SIN_COS_LIMIT {
                continue;
            }
            sin_beta[i] = beta[i].sin_cos().0;
        }
        crate::lanes::from_fn(|i| PreparedControl {
            accel: c[i].accel - self.friction,
            beta: beta[i],
            sin_beta: sin_beta[i],
        })
    }

    /// One kinematic-bicycle step of length `dt` (the control is clipped to the bounds first).
    #[inline]
    pub fn step(&self, s: VehicleState, control: Control, dt: f64) -> VehicleState {
        self.advance(s, control, dt, 1)
    }

    /// `substeps` equal steps covering `dt`.
    #[inline]
    pub fn advance(&self, s: VehicleState, control: Control, dt: f64, substeps: usize) -> VehicleState {
        self.advance_prepared(s, &self.prepare(control), dt, substeps)
    }

    /// [`VehicleParams::advance`] with the control prepared by [`VehicleParams::prepare`]
    /// (identical result; a fixed action grid prepares its controls once).
    #[inline(always)]
    pub fn advance_prepared(
        &self,
        s: VehicleState,
        p: &PreparedControl,
        dt: f64,
        substeps: usize,
    ) -> VehicleState {
        self.advance_prepared_lanes(&[s], &[*p], dt, substeps)[0]
    }

    /// [`VehicleParams::advance_prepared`] of L cars side by side, car i from `starts[i]` under
    /// `controls[i]`: bit for bit the result car by car, with the loops over the lanes
    /// ([`VehicleParams::advance_lanes`] for one start under many controls).
    #[inline(always)]
    pub fn advance_prepared_lanes<const L: usize>(
        &self,
        starts: &[VehicleState; L],
        controls: &[PreparedControl; L],
        dt: f64,
        substeps: usize,
    ) -> [VehicleState; L] {
        let mut cars = CarLanes::<L>::default();
        for (i, s) in starts.iter().enumerate() {
            cars.set(i, *s);
        }
        let accel = crate::lanes::map(controls, |p| p.accel);
        let beta = crate::lanes::map(controls, |p| p.beta);
        let sin_beta = crate::lanes::map(controls, |p| p.sin_beta);
        let h = dt / substeps as f64;
        for _ in 0..substeps {
            self.step_lanes(&mut cars, &accel, &beta, &sin_beta, h, L);
        }
        crate::lanes::from_fn(|i| cars.get(i))
    }

    /// One step of length `h` of every lane of `cars` under its prepared control (β = atan(½·tan
    /// δ) already in `beta`, `sin_beta`): v′ = clip(v + a·h), θ′ = θ + ((v + v′)/l_r)·sin β·h/2,
    /// p′ = p + ((v + v′)/2)·h·[cos, sin]((θ + θ′)/2 + β). The loops run over all L lanes with
    /// the branch-free sine and cosine, so they vectorise; a lane i < `repair` whose direction
    /// is beyond [`SIN_COS_LIMIT`] (or NaN) is repaired with the library's, as
    /// [`sin_cos`](super::trig::sin_cos) does.
    #[inline(always)]
    fn step_lanes<const L: usize>(
        &self,
        cars: &mut CarLanes<L>,
        accel: &[f64; L],
        beta: &[f64; L],
        sin_beta: &[f64; L],
        h: f64,
        repair: usize,
    ) {
        // 1/l_r once: the lanes multiply (a division per lane would queue on the divider).
        let inv_l_r = 1.0 / (0.5 * self.length);
        let mut dir = [0.0; L];
        let mut dist = [0.0; L];
        let mut sin = [0.0; L];
        let mut cos = [0.0; L];
        for i in 0..L {
            let (v, theta) = (cars.v[i], cars.theta[i]);
            let v_new = (v + accel[i] * h).clamp(self.v_min, self.v_max);
            let theta_new = theta + ((v + v_new) * inv_l_r) * sin_beta[i] * h / 2.0;
            dir[i] = 0.5 * (theta + theta_new) + beta[i];
            dist[i] = 0.5 * (v + v_new) * h;
            cars.theta[i] = theta_new;
            cars.v[i] = v_new;
        }
        for i in 0..L {
            (sin[i], cos[i]) = sin_cos_branchless(dir[i]);
        }
        for i in 0..repair.min(L) {
            if dir[i].abs() < SIN_COS_LIMIT {
                continue;
            }
            (sin[i], cos[i]) = dir[i].sin_cos();
        }
        for i in 0..L {
            cars.x[i] += dist[i] * cos[i];
            cars.y[i] += dist[i] * sin[i];
        }
    }
}

/// Most cars [`VehicleParams::advance_lanes`] advances at once.
pub const LANES: usize = 16;

/// L cars side by side (by default [`LANES`]), as a structure of arrays (lane i is one car).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CarLanes<const L: usize = LANES> {
    /// Longitudinal positions (m).
    pub x: [f64; L],
    /// Lateral positions (m).
    pub y: [f64; L],
    /// Headings (rad).
    pub theta: [f64; L],
    /// Speeds (m/s).
    pub v: [f64; L],
}

impl<const L: usize> Default for CarLanes<L> {
    fn default() -> Self {
        Self {
            x: [0.0; L],
            y: [0.0; L],
            theta: [0.0; L],
            v: [0.0; L],
        }
    }
}

impl<const L: usize> CarLanes<L> {
    /// Puts `car` into lane `i`.
    #[inline(always)]
    pub fn set(&mut self, i: usize, car: VehicleState) {
        self.x[i] = car.x;
        self.y[i] = car.y;
        self.theta[i] = car.theta;
        self.v[i] = car.v;
    }

    /// The car of lane `i`.
    #[inline(always)]
    pub fn get(&self, i: usize) -> VehicleState {
        VehicleState {
            x: self.x[i],
            y: self.y[i],
            theta: self.theta[i],
            v: self.v[i],
        }
    }
}

/// Prepared controls as a structure of arrays (the fields of [`PreparedControl`], one slice
/// each, all of the same length).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PreparedGrid {
    /// Net accelerations u − friction.
    pub accel: Vec<f64>,
    /// Slip angles β.
    pub beta: Vec<f64>,
    /// sin β.
    pub sin_beta: Vec<f64>,
}

impl PreparedGrid {
    /// The prepared controls, split into arrays.
    pub fn new(controls: &[PreparedControl]) -> Self {
        Self {
            accel: controls.iter().map(|p| p.accel).collect(),
            beta: controls.iter().map(|p| p.beta).collect(),
            sin_beta: controls.iter().map(|p| p.sin_beta).collect(),
        }
    }
}

impl VehicleParams {
    /// [`VehicleParams::advance_prepared`] of one start under each of n ≤ [`LANES`] prepared
    /// controls (`accel`, `beta`, `sin_beta`: the [`PreparedGrid`] fields of those controls),
    /// car i into lane i of `out`. Bit for bit the result of `advance_prepared` lane by lane,
    /// but the loops run over the lanes with the branch-free sine and cosine, so they
    /// vectorise; a lane whose direction is beyond [`SIN_COS_LIMIT`] is repaired with the
    /// library's, as [`sin_cos`](super::trig::sin_cos) does. The loops always run over all [`LANES`] lanes (a
    /// constant trip count vectorises without a scalar remainder); lanes n.. hold the start
    /// advanced under zero controls, to be ignored.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub fn advance_lanes(
        &self,
        start: VehicleState,
        accel: &[f64],
        beta: &[f64],
        sin_beta: &[f64],
        dt: f64,
        substeps: usize,
        out: &mut CarLanes,
    ) {
        debug_assert!(
            accel.len() <= LANES && beta.len() == accel.len() && sin_beta.len() == accel.len(),
            "advance_lanes takes at most {LANES} controls, as three slices of one length"
        );
        let n = accel.len().min(LANES);
        let pad = |src: &[f64]| {
            let mut lanes = [0.0; LANES];
            lanes[..n].copy_from_slice(&src[..n]);
            lanes
        };
        self.advance_lanes_padded(
            start,
            &pad(accel),
            &pad(beta),
            &pad(sin_beta),
            n,
            dt,
            substeps,
            out,
        );
    }

    /// [`VehicleParams::advance_lanes`] with the n controls already padded to [`LANES`]
    /// lanes (lanes n.. are ignored; a fixed action grid pads its blocks once).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub fn advance_lanes_padded(
        &self,
        start: VehicleState,
        accel: &[f64; LANES],
        beta: &[f64; LANES],
        sin_beta: &[f64; LANES],
        n: usize,
        dt: f64,
        substeps: usize,
        out: &mut CarLanes,
    ) {
        let h = dt / substeps as f64;
        out.x.fill(start.x);
        out.y.fill(start.y);
        out.theta.fill(start.theta);
        out.v.fill(start.v);
        for _ in 0..substeps {
            self.step_lanes(out, accel, beta, sin_beta, h, n.min(LANES));
        }
    }
}

/// A control with its state-independent step terms evaluated ([`VehicleParams::prepare`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PreparedControl {
    /// Net acceleration u − friction of the clipped control (m/s²).
    pub accel: f64,
    /// Slip angle β = atan(½·tan δ) of the clipped steering (rad).
    pub beta: f64,
    /// sin β.
    pub sin_beta: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> VehicleParams {
        VehicleParams {
            length: 8.0,
            width: 4.0,
            v_min: 0.0,
            v_max: 1.75,
            steer_max: 0.5,
            accel_max: 0.5,
            friction: 0.06,
        }
    }

    #[test]
    fn straight_step_matches_hand_computation() {
        // v' = 1.5 + (0.25 - 0.06) = 1.69; x' = (1.5 + 1.69)/2 = 1.595.
        let s = params().step(
            VehicleState {
                x: 0.0,
                y: 0.0,
                theta: 0.0,
                v: 1.5,
            },
            Control::new(0.0, 0.25),
            1.0,
        );
        assert!((s.v - 1.69).abs() < 1e-12);
        assert!((s.x - 1.595).abs() < 1e-12);
        assert_eq!(s.y, 0.0);
        assert_eq!(s.theta, 0.0);
    }

    #[test]
    fn steering_step_matches_hand_computation() {
        // δ = 0.5: β = atan(0.5·tan 0.5) = 0.266_646_6…; u = 0 → v' = 1.5 − 0.06 = 1.44.
        let s = params().step(
            VehicleState {
                x: 1.0,
                y: 2.0,
                theta: 0.1,
                v: 1.5,
            },
            Control::new(0.5, 0.0),
            1.0,
        );
        let beta = (0.5_f64 * 0.5_f64.tan()).atan();
        assert!((beta - 0.266_646_6).abs() < 1e-6);
        let v1 = 1.44;
        let th1 = 0.1 + ((1.5 + v1) / 4.0) * beta.sin() * 0.5;
        let d = 0.5 * (1.5 + v1);
        let dir = 0.5 * (0.1 + th1) + beta;
        assert!((s.v - v1).abs() < 1e-12);
        assert!((s.theta - th1).abs() < 1e-12);
        assert!((s.x - (1.0 + d * dir.cos())).abs() < 1e-12);
        assert!((s.y - (2.0 + d * dir.sin())).abs() < 1e-12);
        // Numeric anchors computed by hand: θ' = 0.196 836, x' = 2.345 183, y' = 2.592 776.
        assert!((s.theta - 0.196_836).abs() < 1e-6, "{}", s.theta);
        assert!((s.x - 2.345_183).abs() < 1e-6 && (s.y - 2.592_776).abs() < 1e-6);
    }

    #[test]
    fn speed_and_controls_are_clipped() {
        let p = params();
        let s = p.step(
            VehicleState {
                v: 1.7,
                ..Default::default()
            },
            Control::new(3.0, 9.0),
            1.0,
        );
        assert_eq!(s.v, 1.75);
        let unclipped = p.step(
            VehicleState {
                v: 1.7,
                ..Default::default()
            },
            Control::new(0.5, 0.5),
            1.0,
        );
        assert_eq!(s, unclipped);
        let s = p.step(
            VehicleState {
                v: 0.1,
                ..Default::default()
            },
            Control::new(0.0, -0.5),
            1.0,
        );
        assert_eq!(s.v, 0.0);
    }

    #[test]
    fn lanes_advance_bit_for_bit_as_one_car_at_a_time() {
        let p = params();
        let controls: Vec<PreparedControl> = (0..11)
            .map(|i| p.prepare(Control::new(-0.6 + 0.12 * i as f64, 0.5 - 0.1 * i as f64)))
            .collect();
        let grid = PreparedGrid::new(&controls);
        // The last start's heading is beyond the branch-free range: the library repairs it.
        for theta in [0.0, 0.3, -2.9, 40.0, 3.0e6] {
            let s0 = VehicleState {
                x: 1.0,
                y: -2.0,
                theta,
                v: 1.2,
            };
            for substeps in [1, 3] {
                let mut lanes = CarLanes::default();
                p.advance_lanes(
                    s0,
                    &grid.accel,
                    &grid.beta,
                    &grid.sin_beta,
                    0.7,
                    substeps,
                    &mut lanes,
                );
                for (i, c) in controls.iter().enumerate() {
                    assert_eq!(
                        lanes.get(i),
                        p.advance_prepared(s0, c, 0.7, substeps),
                        "{theta} {i}"
                    );
                }
            }
        }
    }

    #[test]
    fn substeps_cover_the_same_time() {
        let p = params();
        let s0 = VehicleState {
            v: 1.0,
            ..Default::default()
        };
        let one = p.advance(s0, Control::new(0.0, 0.3), 1.0, 1);
        let ten = p.advance(s0, Control::new(0.0, 0.3), 1.0, 10);
        // Straight line under constant acceleration: trapezoidal integration is exact.
        assert!((one.x - ten.x).abs() < 1e-12 && (one.v - ten.v).abs() < 1e-12);
    }
}
