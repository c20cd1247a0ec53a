//! Every term's value for every rollout step, with the per-rollout gate reading and totals:
//! the named breakdown the diagnostics and logs read.

use super::Risk;
use crate::sim::collision::OrientedBox;
use crate::sim::VehicleState;

/// Every term's value for every rollout step, plus the per-rollout gate and totals.
/// Allocated once (see [`Scores::new`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Scores {
    pub(super) k: usize,
    pub(super) h: usize,
    pub(super) n_task: usize,
    pub(super) n_belief: usize,
    /// Term values, laid out `[k][term][t]` (rollout k's terms one after the other, task
    /// terms first, then belief terms; each term's H steps contiguous).
    pub terms: Vec<f64>,
    /// c_task per step (the gated task terms), K × H.
    pub task: Vec<f64>,
    /// Task terms outside the gate (the terminal lane cost) per step, K × H.
    pub task_soft: Vec<f64>,
    /// C_belief per step, K × H.
    pub belief: Vec<f64>,
    /// The gate's reading per rollout.
    pub risk: Vec<Risk>,
    /// J_k per rollout (+∞ if not finite).
    pub total: Vec<f64>,
    /// The worst-case pursuer at s^1 … s^H and its footprint (shared by every rollout).
    pub(super) pursuer: Vec<(VehicleState, OrientedBox)>,
}

impl Scores {
    /// Storage for an objective with `n_task` and `n_belief` terms over K × H steps.
    pub fn new(n_task: usize, n_belief: usize, k: usize, h: usize) -> Self {
        let n = k * h;
        let zero = Risk {
            mean: 0.0,
            std: 0.0,
            value: 0.0,
            gated: false,
        };
        Self {
            k,
            h,
            n_task,
            n_belief,
            terms: vec![0.0; (n_task + n_belief) * n],
            task: vec![0.0; n],
            task_soft: vec![0.0; n],
            belief: vec![0.0; n],
            risk: vec![zero; k],
            total: vec![0.0; k],
            pursuer: vec![
                (
                    VehicleState::default(),
                    OrientedBox::of_car(&VehicleState::default(), 0.0, 0.0)
                );
                h
            ],
        }
    }

    /// Every value 0 and every rollout gated with an infinite risk: the scores of a call that
    /// did not plan.
    pub(crate) fn clear_as_gated(&mut self) {
        for v in [
            &mut self.terms,
            &mut self.task,
            &mut self.task_soft,
            &mut self.belief,
        ] {
            v.fill(0.0);
        }
        self.risk.fill(Risk {
            mean: 0.0,
            std: 0.0,
            value: f64::INFINITY,
            gated: true,
        });
        self.total.fill(f64::INFINITY);
    }

    /// Number of terms.
    pub fn n_terms(&self) -> usize {
        self.n_task + self.n_belief
    }

    /// Number of task sub-terms (the first terms).
    pub fn n_task_terms(&self) -> usize {
        self.n_task
    }

    /// Per-step values of term `j` for rollout `k` (length H).
    pub fn term(&self, j: usize, k: usize) -> &[f64] {
        let base = (k * self.n_terms() + j) * self.h;
        &self.terms[base..base + self.h]
    }

    /// Per-step c_task of rollout `k`.
    pub fn task_of(&self, k: usize) -> &[f64] {
        &self.task[k * self.h..(k + 1) * self.h]
    }

    /// Per-step task cost outside the gate of rollout `k`.
    pub fn task_soft_of(&self, k: usize) -> &[f64] {
        &self.task_soft[k * self.h..(k + 1) * self.h]
    }

    /// Per-step C_belief of rollout `k`.
    pub fn belief_of(&self, k: usize) -> &[f64] {
        &self.belief[k * self.h..(k + 1) * self.h]
    }
}
