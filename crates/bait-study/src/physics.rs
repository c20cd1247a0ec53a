//! The live driver's physics: a person's continuous input integrated with sub-steps, and the
//! one action per Δt the model sees.
//!
//! Within step t the driver's input is a piecewise-constant signal over the step's window of
//! `W` ms: the value held at the end of the last step until the first sample, then each
//! sample's value from its time on (times are the client's offsets since it received the
//! step, clamped to [0, W]). The window is split into `world.sim_substeps` equal parts; part k
//! is integrated with the kinematic bicycle ([`bait::sim::VehicleParams::step`], Δt/n) under
//! the signal's time mean over that part, while the robot holds a_R^t for the whole step
//! ([`bait::sim::VehicleParams::advance`]). The human action the model hears is the time
//! mean over the whole window, passed as [`bait::session::HumanInput::Continuous`] (the
//! session maps it to the nearest grid action). A constant input gives exactly
//! [`bait::sim::World::propagate`].

use bait::sim::{Control, JointState, World};

/// One input sample: (ms since the start of the window, control).
pub type Sample = (f64, Control);

/// The time mean of the piecewise-constant input over each of `parts` equal parts of a
/// window of `window_ms`, starting from `held`. `samples` must be sorted by time.
pub fn part_means(held: Control, samples: &[Sample], window_ms: f64, parts: usize) -> Vec<Control> {
    let parts = parts.max(1);
    let width = window_ms / parts as f64;
    let mut means = Vec::with_capacity(parts);
    let mut value = held;
    let mut next = 0;
    for k in 0..parts {
        let (a, b) = (k as f64 * width, (k + 1) as f64 * width);
        // Samples at or before the start of the part set its first value.
        while next < samples.len() && samples[next].0 <= a {
            value = samples[next].1;
            next += 1;
        }
        let mut segments = vec![(a, value)];
        while next < samples.len() && samples[next].0 < b {
            value = samples[next].1;
            segments.push((samples[next].0, value));
            next += 1;
        }
        means.push(time_mean(&segments, b));
    }
    means
}

/// The time mean of segments (start, value) ending at `end`; exactly the value when all
/// values are equal.
fn time_mean(segments: &[(f64, Control)], end: f64) -> Control {
    let first = segments[0].1;
    if segments.iter().all(|&(_, v)| v == first) {
        return first;
    }
    let total = end - segments[0].0;
    if total <= 0.0 {
        return segments[segments.len() - 1].1;
    }
    let (mut s, mut acc) = (0.0, 0.0);
    for (i, &(t, v)) in segments.iter().enumerate() {
        let until = segments.get(i + 1).map_or(end, |n| n.0);
        let w = (until - t) / total;
        s += w * v.steer;
        acc += w * v.accel;
    }
    Control::new(s, acc)
}

/// The mean of equally long parts; exactly the value when all are equal.
pub fn overall_mean(parts: &[Control]) -> Control {
    let first = parts.first().copied().unwrap_or_default();
    if parts.iter().all(|&p| p == first) {
        return first;
    }
    let n = parts.len() as f64;
    Control::new(
        parts.iter().map(|p| p.steer).sum::<f64>() / n,
        parts.iter().map(|p| p.accel).sum::<f64>() / n,
    )
}

/// s^{t+1}: the robot holds `robot` for Δt; the human car follows one part mean per sub-step.
pub fn advance(world: &World, s: &JointState, robot: Control, human_parts: &[Control]) -> JointState {
    let n = human_parts.len().max(1);
    let h = world.dt / n as f64;
    JointState {
        robot: world.robot.advance(s.robot, robot, world.dt, n),
        human: human_parts
            .iter()
            .fold(s.human, |st, &c| world.human.step(st, c, h)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bait::Config;

    #[test]
    fn a_constant_input_is_the_models_own_step() {
        let mut cfg = Config::default();
        cfg.world.sim_substeps = 4;
        let world = World::new(&cfg.world);
        let s = world.reset();
        let (r, h) = (Control::new(-0.1, 0.25), Control::new(0.1, -0.5));
        let parts = part_means(Control::default(), &[(0.0, h)], 1000.0, 4);
        assert_eq!(parts, vec![h; 4]);
        assert_eq!(overall_mean(&parts), h);
        assert_eq!(advance(&world, &s, r, &parts), world.propagate(&s, r, h));
    }

    #[test]
    fn inputs_are_time_weighted_within_each_part() {
        let held = Control::new(0.0, 0.0);
        let a = Control::new(0.4, 0.2);
        let b = Control::new(-0.2, -0.4);
        // Held for 250 ms, `a` for 250 ms, then `b` from 500 ms on.
        let parts = part_means(held, &[(250.0, a), (500.0, b)], 1000.0, 2);
        assert!((parts[0].steer - 0.2).abs() < 1e-12 && (parts[0].accel - 0.1).abs() < 1e-12);
        assert_eq!(parts[1], b);
        let mean = overall_mean(&parts);
        assert!((mean.steer - 0.0).abs() < 1e-12 && (mean.accel + 0.15).abs() < 1e-12);
        // No sample: the held value for the whole step.
        assert_eq!(part_means(a, &[], 1000.0, 3), vec![a; 3]);
        // The human car responds within the step: a later steer moves it less.
        let mut cfg = Config::default();
        cfg.world.sim_substeps = 10;
        let world = World::new(&cfg.world);
        let s = world.reset();
        let steer = Control::new(0.5, 0.0);
        let early = advance(
            &world,
            &s,
            Control::default(),
            &part_means(held, &[(0.0, steer)], 1000.0, 10),
        );
        let late = advance(
            &world,
            &s,
            Control::default(),
            &part_means(held, &[(800.0, steer)], 1000.0, 10),
        );
        assert!(early.human.y > late.human.y && late.human.y > s.human.y);
    }
}
