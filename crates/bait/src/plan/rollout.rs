//! K × H rollouts as plain structure-of-arrays data, separate from the algorithm.
//!
//! Each array is indexed by `k * H + t` (rollout k, horizon step t). Entry t holds the robot
//! action a_R^t applied at step t, the predicted human action a_H^t, and everything *after*
//! the step: s^{t+1}, φ̂^{t+1}, b_y^{t+1}, ẑ^{t+1} and I_int(s^{t+1}). The shared start
//! state s^t is kept once. All arrays are allocated in [`Rollouts::new`] and only
//! overwritten afterwards.

use super::surrogate::{Surrogate, SurrogateState};
use crate::human::features::Features;
use crate::sim::{Control, JointState};

/// K rollouts of H steps.
#[derive(Debug, Clone, PartialEq)]
pub struct Rollouts {
    k: usize,
    h: usize,
    /// The shared start of every rollout.
    pub start: SurrogateState,
    /// Robot actions a_R^t (the sampled sequences), K × H.
    pub actions: Vec<Control>,
    /// Predicted human actions a_H^t, K × H.
    pub human_actions: Vec<Control>,
    /// Physical states s^{t+1}, K × H.
    pub states: Vec<JointState>,
    /// Belief estimates φ̂^{t+1}, K × H.
    pub phi: Vec<f64>,
    /// Yield beliefs b_y^{t+1}, K × H.
    pub b_y: Vec<f64>,
    /// Adapted strategy estimates ẑ^{t+1} (progress, safety), K × H.
    pub z: Vec<[f64; 2]>,
    /// I_int(s^{t+1}), K × H.
    pub interacting: Vec<bool>,
}

impl Rollouts {
    /// Zeroed storage for `k` rollouts of `h` steps.
    pub fn new(k: usize, h: usize) -> Self {
        let n = k * h;
        Self {
            k,
            h,
            start: SurrogateState {
                state: JointState::default(),
                held: Control::default(),
                phi: 0.5,
                z: [0.0; 5],
                b_y: 0.5,
            },
            actions: vec![Control::default(); n],
            human_actions: vec![Control::default(); n],
            states: vec![JointState::default(); n],
            phi: vec![0.0; n],
            b_y: vec![0.0; n],
            z: vec![[0.0; 2]; n],
            interacting: vec![false; n],
        }
    }

    /// Number of rollouts K.
    #[inline]
    pub fn samples(&self) -> usize {
        self.k
    }

    /// Horizon H.
    #[inline]
    pub fn horizon(&self) -> usize {
        self.h
    }

    /// Flat index of rollout `k`, step `t`.
    #[inline]
    pub fn idx(&self, k: usize, t: usize) -> usize {
        k * self.h + t
    }

    /// The action sequence of rollout `k`.
    #[inline]
    pub fn sequence(&self, k: usize) -> &[Control] {
        &self.actions[k * self.h..(k + 1) * self.h]
    }

    /// The action sequence of rollout `k`, to write.
    #[inline]
    pub fn sequence_mut(&mut self, k: usize) -> &mut [Control] {
        &mut self.actions[k * self.h..(k + 1) * self.h]
    }

    /// The state before step `t` of rollout `k` (s^t: the start for t = 0).
    #[inline]
    pub fn before(&self, k: usize, t: usize) -> &JointState {
        if t == 0 {
            &self.start.state
        } else {
            &self.states[self.idx(k, t - 1)]
        }
    }

    /// Rolls every sequence out from `start` through the surrogate (`table`: scratch of A rows).
    pub fn run(&mut self, start: &SurrogateState, surrogate: &Surrogate, table: &mut [Features]) {
        self.start = *start;
        for k in 0..self.k {
            self.run_one(k, surrogate, table);
        }
    }

    /// Rolls sequence `k` out from the stored start.
    pub fn run_one(&mut self, k: usize, surrogate: &Surrogate, table: &mut [Features]) {
        let mut s = self.start;
        for t in 0..self.h {
            let i = self.idx(k, t);
            let step = surrogate.step(&s, self.actions[i], table);
            // Store the clipped action actually applied.
            self.actions[i] = step.next.held;
            self.human_actions[i] = step.human;
            self.states[i] = step.next.state;
            self.phi[i] = step.next.phi;
            self.b_y[i] = step.next.b_y;
            self.z[i] = [step.next.z[0], step.next.z[1]];
            self.interacting[i] = step.interacting;
            s = step.next;
        }
    }
}
