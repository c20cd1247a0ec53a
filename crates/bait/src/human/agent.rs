//! The human side of the interaction as the episode runner drives it: anything that, seeing
//! the physical state, chooses a grid action each step. The simulated human is one
//! [`HumanAgent`]; a replayed log or a live driver (whose continuous action is mapped to the
//! nearest grid action by [`FeatureModel::nearest_action`]) are others. Only a simulated human
//! knows its latent state, so the ground truth is optional.

use super::features::{FeatureModel, Features, N_FEATURES};
use super::simulated::{Overlay, SimulatedHuman};
use crate::rng::StreamRng;
use crate::sim::{Control, EpisodeOutcome, JointState};

/// The latent state of a human whose model is known (the simulated one).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundTruth {
    /// Belief φ^GT.
    pub phi: f64,
    /// Adapted strategy z^GT (progress, safety).
    pub z: [f64; 2],
    /// The overlay of the attractor at the last update.
    pub overlay: Overlay,
}

/// What the human sees when it must act at step t.
#[derive(Debug, Clone, Copy)]
pub struct HumanView<'a> {
    /// The feature map and action grid.
    pub features: &'a FeatureModel,
    /// The state before the last step, s^{t−1} (s^t itself at the start of an episode).
    pub prev: &'a JointState,
    /// The current state s^t.
    pub state: &'a JointState,
    /// The robot's previous action a_R^{t−1}, held (the human cannot see a_R^t).
    pub robot_held: Control,
    /// Whether I_int holds in s^t.
    pub interacting: bool,
}

/// How an episode ended, as a [`HumanAgent`] is told at its end: what the human saw last,
/// which its last action never shows it (after a collision, the colliding state).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeEnd {
    /// The episode's final state s^T.
    pub state: JointState,
    /// The robot ended merged ahead of the human, without collision.
    pub merged: bool,
    /// The episode ended in a collision.
    pub collision: bool,
    /// The human's lane progress summed over the episode.
    pub lane_progress: f64,
}

impl EpisodeEnd {
    /// The end at `state` of an episode with `outcome`.
    pub fn new(state: JointState, outcome: &EpisodeOutcome) -> Self {
        Self {
            state,
            merged: outcome.merged,
            collision: outcome.collision,
            lane_progress: outcome.lane_progress,
        }
    }
}

/// A human driver the episode runner can drive.
pub trait HumanAgent: Send {
    /// Start of an episode (the physical state has been reset).
    fn begin_episode(&mut self) {}

    /// End of an episode, and how it ended (a human whose trust drops after a collision, say,
    /// reads it here).
    fn end_episode(&mut self, end: &EpisodeEnd) {
        let _ = end;
    }

    /// Perceives the step `prev → state` and chooses the grid action a_H^t.
    fn act(&mut self, view: &HumanView<'_>) -> usize;

    /// The latent state, when it is known (None for a replayed or live driver).
    fn ground_truth(&self) -> Option<GroundTruth> {
        None
    }
}

/// The simulated human of SPEC §3 with its own random stream.
#[derive(Debug, Clone)]
pub struct SimulatedAgent {
    human: SimulatedHuman,
    rng: StreamRng,
    table: Vec<Features>,
}

impl SimulatedAgent {
    /// Wraps a simulated human; `rng` drives its perception, strategy noise and actions.
    pub fn new(human: SimulatedHuman, rng: StreamRng, n_actions: usize) -> Self {
        Self {
            human,
            rng,
            table: vec![[0.0; N_FEATURES]; n_actions],
        }
    }

    /// The simulated human.
    pub fn human(&self) -> &SimulatedHuman {
        &self.human
    }
}

impl HumanAgent for SimulatedAgent {
    fn begin_episode(&mut self) {
        self.human.begin_episode();
    }

    /// The simulated human's slow belief moves on what it perceived during the episode.
    fn end_episode(&mut self, _end: &EpisodeEnd) {
        self.human.end_episode();
    }

    fn act(&mut self, view: &HumanView<'_>) -> usize {
        let dt = view.features.world().dt;
        self.human
            .update(view.prev, view.state, dt, view.interacting, &mut self.rng);
        if self.table.len() != view.features.n_actions() {
            self.table = vec![[0.0; N_FEATURES]; view.features.n_actions()];
        }
        self.human.act(
            view.features,
            view.state,
            view.robot_held,
            &mut self.table,
            &mut self.rng,
        )
    }

    fn ground_truth(&self) -> Option<GroundTruth> {
        Some(GroundTruth {
            phi: self.human.phi(),
            z: self.human.z(),
            overlay: self.human.overlay(),
        })
    }
}
