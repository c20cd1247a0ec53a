//! The episode runner: drives one trial (a simulated subject meeting one controller for all
//! episodes), with the hierarchical filter running as an observer under every controller.
//!
//! Step t: the simulated human updates its latent state from the geometry and samples a_H^t
//! (seeing the robot's previous action); the controller chooses a_R^t from s^t and the
//! filter's posterior; the world steps; the filter hears the transition; the records, the
//! estimation errors of Table I and the predictions for 1-ADE / H-ADE / H-FDE are kept.

use crate::records::{EpisodeRecord, StepRecord, StepTiming};
use bait::control::{ControllerKind, Observation, Transition};
use bait::filter::{HierarchicalFilter, Posterior, TrajectoryPredictor};
use bait::human::simulated::Overlay;
use bait::human::{FeatureModel, HumanAgent, HumanView, SimulatedAgent, SimulatedHuman};
use bait::rng::{stream, Purpose};
use bait::sim::{Control, EpisodeOutcome, World};
use bait::Config;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Everything one trial produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialResult {
    /// Controller name.
    pub controller: String,
    /// Trial index.
    pub trial: usize,
    /// One record per episode.
    pub episodes: Vec<EpisodeRecord>,
    /// One record per step.
    pub steps: Vec<StepRecord>,
    /// Wall-clock timing per step (not deterministic; kept apart from the records).
    pub timing: Vec<StepTiming>,
}

/// Why a trial could not run.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The human chose an action outside the grid.
    #[error(
        "trial {trial}, episode {episode}, step {step}: the human chose action {action}, outside the grid"
    )]
    Human {
        /// Trial index.
        trial: usize,
        /// Episode index.
        episode: usize,
        /// Step index.
        step: usize,
        /// The action index.
        action: usize,
    },
    /// The filter rejected an observation.
    #[error("trial {trial}, episode {episode}, step {step}: {message}")]
    Filter {
        /// Trial index.
        trial: usize,
        /// Episode index.
        episode: usize,
        /// Step index.
        step: usize,
        /// The filter's message.
        message: String,
    },
}

fn overlay_name(o: Overlay) -> &'static str {
    match o {
        Overlay::None => "none",
        Overlay::Cautious => "cautious",
        Overlay::Spike => "spike",
    }
}

/// Fills the displacement errors of an episode's step rows. `predicted[t·H + k]` is the human
/// position predicted at step t for step t + 1 + k; `actual[t]` is the human position at step t
/// (the last entry is the final state). Rows whose horizon runs past the episode get no H-step
/// errors; the last row gets no 1-step error.
fn resolve_predictions(
    steps: &mut [StepRecord],
    predicted: &[(f64, f64)],
    actual: &[(f64, f64)],
    horizon: usize,
) {
    for (t, row) in steps.iter_mut().enumerate() {
        let err = |k: usize| {
            let (px, py) = predicted[t * horizon + k];
            let (ax, ay) = actual[t + 1 + k];
            (px - ax).hypot(py - ay)
        };
        let available = actual.len().saturating_sub(t + 1).min(horizon);
        if available >= 1 {
            row.ade_1 = Some(err(0));
        }
        if available >= horizon {
            row.ade_h = Some((0..horizon).map(err).sum::<f64>() / horizon as f64);
            row.fde_h = Some(err(horizon - 1));
        }
    }
}

/// The simulated human of `trial` under `kind`: the subject (its initial belief) depends on
/// the trial only, its noise stream on the trial and the controller.
pub fn simulated_subject(cfg: &Config, kind: ControllerKind, trial: usize) -> SimulatedAgent {
    let seed = cfg.experiment.seed;
    let human = SimulatedHuman::new(
        &cfg.human,
        &cfg.simulated_human,
        &mut stream(seed, trial as u64, 0, Purpose::HumanInit),
    );
    SimulatedAgent::new(
        human,
        stream(seed, trial as u64, kind.stream_id(), Purpose::Human),
        cfg.human.n_actions(),
    )
}

/// Runs one trial of `kind` against the simulated human and returns its records.
/// Deterministic in (config, kind, trial).
pub fn run_trial(cfg: &Config, kind: ControllerKind, trial: usize) -> Result<TrialResult, RunError> {
    run_trial_with(cfg, kind, trial, &mut simulated_subject(cfg, kind, trial))
}

/// Runs one trial of `kind` against any human (a simulated, replayed or live driver).
pub fn run_trial_with(
    cfg: &Config,
    kind: ControllerKind,
    trial: usize,
    human: &mut dyn HumanAgent,
) -> Result<TrialResult, RunError> {
    let seed = cfg.experiment.seed;
    let cid = kind.stream_id();
    let world = World::new(&cfg.world);
    let features = FeatureModel::new(&world, &cfg.human);
    let mut filter_rng = stream(seed, trial as u64, cid, Purpose::Filter);
    let mut filter = HierarchicalFilter::new(&cfg.filter, &cfg.human, features.clone(), &mut filter_rng);
    let mut controller = kind.build(cfg, stream(seed, trial as u64, cid, Purpose::Controller));
    let horizon = cfg.planner.horizon;
    let name = kind.name().to_string();

    let mut predictor = TrajectoryPredictor::new(features.n_actions(), horizon);
    let mut robot_future: Vec<Control> = Vec::with_capacity(horizon);
    let mut predictions: Vec<(f64, f64)> = Vec::with_capacity(cfg.experiment.steps * horizon);
    let mut actual: Vec<(f64, f64)> = Vec::with_capacity(cfg.experiment.steps + 1);
    let mut episodes = Vec::with_capacity(cfg.experiment.episodes);
    let mut steps: Vec<StepRecord> = Vec::with_capacity(cfg.experiment.episodes * cfg.experiment.steps);
    let mut timing = Vec::with_capacity(cfg.experiment.episodes * cfg.experiment.steps);
    let mut posterior: Posterior = filter.posterior();

    for episode in 0..cfg.experiment.episodes {
        let mut s = world.reset();
        let mut s_prev = s;
        let mut a_r_prev = Control::default();
        let mut outcome = EpisodeOutcome::start(&s);
        human.begin_episode();
        filter.begin_episode();
        controller.begin_episode();
        let episode_start = steps.len();
        predictions.clear();
        actual.clear();
        actual.push((s.human.x, s.human.y));
        for step in 0..cfg.experiment.steps {
            let interacting = world.interacting(&s);
            let a_h = human.act(&HumanView {
                features: &features,
                prev: &s_prev,
                state: &s,
                robot_held: a_r_prev,
                interacting,
            });
            if a_h >= features.n_actions() {
                return Err(RunError::Human {
                    trial,
                    episode,
                    step,
                    action: a_h,
                });
            }
            let human_control = features.actions()[a_h];

            let t_plan = Instant::now();
            let obs = Observation {
                episode,
                step,
                state: &s,
                robot_prev: a_r_prev,
                posterior: &posterior,
                interacting,
            };
            let a_r = controller.act(&obs);
            let plan_ms = t_plan.elapsed().as_secs_f64() * 1e3;

            // Predict the human over the horizon from the current posterior and the robot's plan.
            robot_future.clear();
            robot_future.extend(controller.plan().iter().copied().take(horizon));
            if robot_future.is_empty() {
                robot_future.push(a_r);
            }
            let predicted = predictor.predict(&features, &cfg.human, &posterior, &s, a_r_prev, &robot_future);

            let ev = world.step(&s, a_r, human_control);
            let tr = Transition {
                from: s,
                robot_held: a_r_prev,
                robot_action: a_r,
                human_action: a_h,
                to: ev.state,
            };
            let t_filter = Instant::now();
            filter
                .update(&tr, world.interacting(&ev.state), &mut filter_rng)
                .map_err(|e| RunError::Filter {
                    trial,
                    episode,
                    step,
                    message: e.to_string(),
                })?;
            let filter_ms = t_filter.elapsed().as_secs_f64() * 1e3;
            posterior = filter.posterior();
            outcome.record(&ev);

            let diag = controller.diagnostics();
            let truth = human.ground_truth();
            predictions.extend(predicted.iter().map(|p| (p.human.x, p.human.y)));
            steps.push(StepRecord {
                controller: name.clone(),
                trial,
                episode,
                step,
                robot_x: s.robot.x,
                robot_y: s.robot.y,
                robot_theta: s.robot.theta,
                robot_v: s.robot.v,
                human_x: s.human.x,
                human_y: s.human.y,
                human_theta: s.human.theta,
                human_v: s.human.v,
                robot_steer: a_r.steer,
                robot_accel: a_r.accel,
                human_action: a_h,
                human_steer: human_control.steer,
                human_accel: human_control.accel,
                phi_gt: truth.map(|t| t.phi),
                z_gt_progress: truth.map(|t| t.z[0]),
                z_gt_safety: truth.map(|t| t.z[1]),
                overlay: truth.map_or("", |t| overlay_name(t.overlay)).to_string(),
                b_y: posterior.b_y,
                i_int: u8::from(interacting),
                phi_hat: posterior.phi,
                z_hat_progress: posterior.z[0],
                z_hat_safety: posterior.z[1],
                ade_1: None,
                ade_h: None,
                fde_h: None,
                beta: controller.beta(),
                costs: diag.map(|d| d.breakdown_string()).unwrap_or_default(),
                gated_fraction: diag.map(|d| d.gated_fraction),
            });
            timing.push(StepTiming { filter_ms, plan_ms });
            actual.push((ev.state.human.x, ev.state.human.y));
            s_prev = s;
            s = ev.state;
            a_r_prev = a_r;
            if ev.collision {
                break;
            }
        }
        resolve_predictions(&mut steps[episode_start..], &predictions, &actual, horizon);
        outcome.finish(&world, &s);
        human.end_episode();
        let beta = controller.beta();
        controller.end_episode(&outcome, &posterior);
        episodes.push(EpisodeRecord {
            controller: name.clone(),
            trial,
            episode,
            lane_progress: outcome.lane_progress,
            merged: outcome.merged,
            collision: outcome.collision,
            min_distance: outcome.min_distance,
            phi_gt_end: human.ground_truth().map(|t| t.phi),
            phi_hat_end: posterior.phi,
            beta,
            offroad_steps: outcome.offroad_steps,
            steps: outcome.steps,
        });
    }
    Ok(TrialResult {
        controller: name,
        trial,
        episodes,
        steps,
        timing,
    })
}
