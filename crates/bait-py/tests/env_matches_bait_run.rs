//! The environment is the loop of `bait run`: driven with the controls `bait run
//! --controller scripted-merge` recorded, on that controller's random streams and the same
//! seed, it passes through the same states, the human takes the same actions and the filter
//! ends each step with the same posterior, episode after episode with the same subject and
//! again with the next one.

use bait::control::ControllerKind;
use bait::plan::cost::{CostTerm, StepView, TaskTerm};
use bait::sim::{Control, World};
use bait::Config;
use bait_lab::runner::run_trial;
use bait_py::env::{EnvError, MergeEnv, AGENT_STREAM_ID};

fn cfg() -> Config {
    let mut cfg = Config::default();
    cfg.experiment.episodes = 3;
    cfg.experiment.steps = 30;
    cfg.experiment.seed = 9;
    cfg
}

fn replay(env: &mut MergeEnv, cfg: &Config, kind: ControllerKind, trial: usize) {
    let run = run_trial(cfg, kind, trial).unwrap();
    for episode in 0..cfg.experiment.episodes {
        assert_eq!(env.episode(), episode);
        let rows: Vec<_> = run.steps.iter().filter(|r| r.episode == episode).collect();
        for (i, row) in rows.iter().enumerate() {
            let s = env.state();
            assert_eq!(
                [
                    s.robot.x,
                    s.robot.y,
                    s.robot.theta,
                    s.robot.v,
                    s.human.x,
                    s.human.y,
                    s.human.theta,
                    s.human.v
                ],
                [
                    row.robot_x,
                    row.robot_y,
                    row.robot_theta,
                    row.robot_v,
                    row.human_x,
                    row.human_y,
                    row.human_theta,
                    row.human_v
                ],
                "trial {trial}, episode {episode}, step {i}"
            );
            let out = env.step(Control::new(row.robot_steer, row.robot_accel)).unwrap();
            assert_eq!(out.human_action, row.human_action);
            assert_eq!(
                (out.posterior.phi, out.posterior.b_y),
                (row.phi_hat, row.b_y),
                "trial {trial}, episode {episode}, step {i}"
            );
            let last = i + 1 == rows.len();
            assert_eq!(out.truncated || out.collision, last);
        }
        let rec = &run.episodes[episode];
        assert_eq!(rec.steps, rows.len());
        assert!(matches!(env.step(Control::default()), Err(EnvError::NeedsReset)));
        if episode + 1 < cfg.experiment.episodes {
            env.reset(None, false);
        }
    }
}

#[test]
fn the_same_seed_and_actions_give_the_trajectory_of_bait_run() {
    let cfg = cfg();
    for kind in [ControllerKind::ScriptedMerge, ControllerKind::KeepLane] {
        let mut env = MergeEnv::new(&cfg, kind.stream_id());
        env.reset(Some(cfg.experiment.seed), false);
        replay(&mut env, &cfg, kind, 0);
        env.reset(None, true);
        assert_eq!(env.subject(), 1);
        replay(&mut env, &cfg, kind, 1);
    }
}

#[test]
fn another_seed_gives_another_trajectory_and_every_stream_meets_the_same_subject() {
    let cfg = cfg();
    let kind = ControllerKind::ScriptedMerge;
    let run = run_trial(&cfg, kind, 0).unwrap();
    let first = &run.steps[0];
    let action = Control::new(first.robot_steer, first.robot_accel);
    let human_actions = |env: &mut MergeEnv| -> Vec<usize> {
        (0..20).map(|_| env.step(action).unwrap().human_action).collect()
    };
    let expected: Vec<usize> = {
        let mut env = MergeEnv::new(&cfg, kind.stream_id());
        env.reset(Some(9), false);
        human_actions(&mut env)
    };
    let mut env = MergeEnv::new(&cfg, kind.stream_id());
    env.reset(Some(9), false);
    assert_eq!(human_actions(&mut env), expected, "reseeding reproduces");
    env.reset(Some(10), false);
    assert_ne!(human_actions(&mut env), expected);
    // The subject's noise is shared by every robot (`experiment.shared_human_noise`), so the
    // agent's own streams meet the same human; with per-robot noise they do not.
    let mut env = MergeEnv::new(&cfg, AGENT_STREAM_ID);
    env.reset(Some(9), false);
    assert_eq!(human_actions(&mut env), expected, "the same subject");
    let mut own = cfg.clone();
    own.experiment.shared_human_noise = false;
    let mut env = MergeEnv::new(&own, AGENT_STREAM_ID);
    env.reset(Some(9), false);
    assert_ne!(human_actions(&mut env), expected);
}

#[test]
fn the_reward_is_minus_the_named_task_costs() {
    let cfg = cfg();
    let mut env = MergeEnv::new(&cfg, AGENT_STREAM_ID);
    env.reset(Some(1), false);
    let out = env.step(Control::new(0.3, 1.0)).unwrap();
    let names: Vec<&str> = out.costs.iter().map(|(n, _)| *n).collect();
    assert_eq!(names, env.cost_names());
    assert!(names.contains(&"task.lane") && names.contains(&"task.collision"));
    let total: f64 = out.costs.iter().map(|(_, c)| c).sum();
    assert_eq!(out.reward, -total);
    assert!(out.reward < 0.0);
    assert_eq!(out.action.steer, cfg.world.robot.steer_max.min(0.3));

    // Each term is the planner's task term of this step: from the state before to the state
    // after, with the control applied now and the one held before (the first step's), as a
    // plan's first step; the two controls differ, so a term that read the held control in
    // place of the applied one would differ.
    let first = out;
    let before = env.state();
    let out = env.step(Control::new(-0.1, -0.4)).unwrap();
    assert_ne!(out.action, first.action);
    let world = World::new(&cfg.world);
    let view = StepView {
        step: 0,
        before: &before,
        after: &out.state,
        action: out.action,
        prev_action: first.action,
        phi: out.posterior.phi,
        b_y: out.posterior.b_y,
        interacting: world.interacting(&out.state),
        terminal: false,
        pursuer: None,
    };
    let terms = TaskTerm::all(&cfg.planner.task, &world);
    assert_eq!(terms.len(), out.costs.len());
    for (term, (name, cost)) in terms.iter().zip(&out.costs) {
        assert_eq!(term.name(), *name);
        assert_eq!(term.cost(&view), *cost, "{name}");
    }
    let with_held = StepView {
        action: first.action,
        ..view
    };
    assert!(
        terms
            .iter()
            .zip(&out.costs)
            .any(|(t, (_, c))| t.cost(&with_held) != *c),
        "some term reads the control applied now"
    );
}
