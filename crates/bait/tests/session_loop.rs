//! The step API: a log replayed through a fresh session gives the same posterior and the same
//! robot controls as the run that wrote it; an unknown human action is inferred from the
//! motion; bad calls and bad observations are refused without changing anything.

use bait::control::ControllerKind;
use bait::human::{EpisodeEnd, HumanAgent, HumanView, SimulatedAgent, SimulatedHuman};
use bait::rng::{stream, Purpose};
use bait::session::{ActionSource, HumanInput, Session, SessionError};
use bait::sim::{Control, JointState, World};
use bait::Config;

fn small() -> Config {
    let mut cfg = Config::default();
    cfg.experiment.episodes = 2;
    cfg.experiment.steps = 12;
    cfg
}

fn session(cfg: &Config, kind: ControllerKind, trial: u64) -> Session {
    let c = kind.build(cfg, stream(7, trial, kind.stream_id(), Purpose::Controller));
    Session::new(cfg, c, stream(7, trial, kind.stream_id(), Purpose::Filter)).unwrap()
}

/// One logged step: the state reached and the human's grid action, plus what the session
/// answered (posterior, robot control of the step).
#[derive(Debug, Clone, PartialEq)]
struct Logged {
    to: JointState,
    human_action: usize,
    phi: f64,
    z: [f64; 5],
    b_y: f64,
    robot: Control,
}

fn live_run(cfg: &Config, kind: ControllerKind) -> Vec<Vec<Logged>> {
    let world = World::new(&cfg.world);
    let mut s = session(cfg, kind, 3);
    let mut human = SimulatedAgent::new(
        SimulatedHuman::new(
            &cfg.human,
            &cfg.simulated_human,
            &mut stream(7, 3, 0, Purpose::HumanInit),
        ),
        stream(7, 3, kind.stream_id(), Purpose::Human),
        cfg.human.n_actions(),
    );
    let mut log = Vec::new();
    for _ in 0..cfg.experiment.episodes {
        let start = world.reset();
        human.begin_episode();
        let mut control = s.begin_episode(start).unwrap().control;
        let (mut prev, mut state) = (start, start);
        let mut episode = Vec::new();
        loop {
            let a_h = human.act(&HumanView {
                features: s.features(),
                prev: &prev,
                state: &state,
                robot_held: s.robot_held(),
                interacting: s.interacting(),
            });
            let next = world.propagate(&state, control, s.features().actions()[a_h]);
            let r = s.step(next, HumanInput::Grid(a_h)).unwrap();
            episode.push(Logged {
                to: next,
                human_action: a_h,
                phi: r.posterior.phi,
                z: r.posterior.z,
                b_y: r.posterior.b_y,
                robot: r.robot_action,
            });
            prev = state;
            state = next;
            let Some(d) = r.next else { break };
            control = d.control;
        }
        let summary = s.end_episode().unwrap();
        human.end_episode(&EpisodeEnd::new(state, &summary.outcome));
        log.push(episode);
    }
    log
}

#[test]
fn a_replayed_log_gives_the_same_posterior_and_controls() {
    let cfg = small();
    for kind in [ControllerKind::BaitAdapt, ControllerKind::Stackelberg] {
        let log = live_run(&cfg, kind);
        let world = World::new(&cfg.world);
        let mut replay = session(&cfg, kind, 3);
        for episode in &log {
            let mut control = replay.begin_episode(world.reset()).unwrap().control;
            for row in episode {
                assert_eq!(
                    control,
                    row.robot,
                    "{}: the replay plans the logged control",
                    kind.name()
                );
                let r = replay.step(row.to, HumanInput::Grid(row.human_action)).unwrap();
                assert_eq!(
                    (r.posterior.phi, r.posterior.z, r.posterior.b_y),
                    (row.phi, row.z, row.b_y)
                );
                if let Some(d) = r.next {
                    control = d.control;
                }
            }
            replay.end_episode().unwrap();
        }
        // A session with another filter stream does not reproduce it: the check can fail.
        let c = kind.build(&cfg, stream(7, 3, kind.stream_id(), Purpose::Controller));
        let mut other = Session::new(&cfg, c, stream(8, 3, kind.stream_id(), Purpose::Filter)).unwrap();
        other.begin_episode(world.reset()).unwrap();
        let first = &log[0][0];
        let r = other
            .step(first.to, HumanInput::Grid(first.human_action))
            .unwrap();
        assert_ne!(r.posterior.z, first.z);
    }
}

#[test]
fn an_unknown_human_action_is_inferred_from_the_motion() {
    let cfg = small();
    let world = World::new(&cfg.world);
    let mut s = session(&cfg, ControllerKind::KeepLane, 0);
    let start = world.reset();
    let control = s.begin_episode(start).unwrap().control;
    let taken = s.features().actions()[2];
    let next = world.propagate(&start, control, taken);
    let r = s.step(next, HumanInput::Unknown).unwrap();
    assert_eq!(r.human_source, ActionSource::Inferred);
    let explained = world.propagate(&start, control, r.human_control);
    assert_eq!(
        explained.human, next.human,
        "the inferred action reproduces the motion"
    );
}

#[test]
fn bad_calls_and_observations_change_nothing() {
    let cfg = small();
    let world = World::new(&cfg.world);
    let mut s = session(&cfg, ControllerKind::BaitTrust, 0);
    let start = world.reset();
    assert_eq!(
        s.step(start, HumanInput::Grid(0)).unwrap_err(),
        SessionError::NoEpisode
    );
    assert_eq!(s.end_episode().unwrap_err(), SessionError::NoEpisode);
    let control = s.begin_episode(start).unwrap().control;
    assert_eq!(s.begin_episode(start).unwrap_err(), SessionError::EpisodeOpen(0));
    let before = s.posterior();
    let next = world.propagate(&start, control, Control::default());
    let mut bad = next;
    bad.human.x = f64::NAN;
    assert!(matches!(
        s.step(bad, HumanInput::Grid(0)),
        Err(SessionError::NonFiniteState { .. })
    ));
    assert!(matches!(
        s.step(next, HumanInput::Grid(99)),
        Err(SessionError::ActionOutOfRange { index: 99, .. })
    ));
    assert_eq!(
        s.step(next, HumanInput::Continuous(Control::new(f64::NAN, 0.0)))
            .unwrap_err(),
        SessionError::NonFiniteControl
    );
    assert_eq!(s.posterior(), before);
    assert_eq!(s.step_index(), Some(0));
    // The episode ends at its step count, and a further step is refused.
    let mut state = start;
    let mut control = control;
    for _ in 0..cfg.experiment.steps {
        state = world.propagate(&state, control, Control::default());
        let r = s.step(state, HumanInput::Continuous(Control::default())).unwrap();
        match r.next {
            Some(d) => control = d.control,
            None => break,
        }
    }
    assert!(s.episode_over());
    assert_eq!(
        s.step(state, HumanInput::Grid(0)).unwrap_err(),
        SessionError::EpisodeOver(0)
    );
    let e = s.end_episode().unwrap();
    assert_eq!(e.outcome.steps, cfg.experiment.steps);
    assert_eq!(s.episode(), 1);
}

#[test]
fn resync_reanchors_without_a_filter_update_and_override_changes_the_action_heard() {
    let cfg = small();
    let world = World::new(&cfg.world);
    let mut s = session(&cfg, ControllerKind::BaitAdapt, 5);
    assert_eq!(
        s.resync(world.reset(), Control::default()).unwrap_err(),
        SessionError::NoEpisode
    );
    let start = world.reset();
    let control = s.begin_episode(start).unwrap().control;
    let first = world.propagate(&start, control, Control::default());
    s.step(first, HumanInput::Grid(0)).unwrap();
    let before = s.posterior();
    // A gap: the car braked for a while and is observed elsewhere.
    let mut moved = first;
    moved.robot.x += 3.0;
    moved.human.x += 2.0;
    let brake = Control::new(0.0, -0.5);
    assert_eq!(
        s.resync(moved, Control::new(f64::NAN, 0.0)).unwrap_err(),
        SessionError::NonFiniteRobotControl
    );
    let d = s.resync(moved, brake).unwrap();
    assert_eq!(s.posterior(), before, "the filter hears nothing of the gap");
    assert_eq!(s.step_index(), Some(1));
    assert_eq!(s.state(), Some(moved));
    assert_eq!(s.robot_held(), brake);
    // The car applies another action than planned: the step reports the applied one.
    let applied = Control::new(0.0, 0.1);
    assert_ne!(applied, d.control);
    s.override_control(applied).unwrap();
    let next = world.propagate(&moved, applied, Control::default());
    let r = s.step(next, HumanInput::Grid(0)).unwrap();
    assert_eq!((r.step, r.robot_action, r.from), (1, applied, moved));
}

#[test]
fn an_overridden_control_is_the_one_the_filter_hears() {
    let cfg = small();
    let world = World::new(&cfg.world);
    let kind = ControllerKind::KeepLane;
    let (mut driven, mut replay) = (session(&cfg, kind, 0), session(&cfg, kind, 0));
    let start = world.reset();
    assert_eq!(
        driven.override_control(Control::new(0.1, 0.0)).unwrap_err(),
        SessionError::NoEpisode
    );
    let planned = driven.begin_episode(start).unwrap().control;
    replay.begin_episode(start).unwrap();
    assert_eq!(
        driven.override_control(Control::new(f64::NAN, 0.0)).unwrap_err(),
        SessionError::NonFiniteRobotControl
    );
    let wanted = Control::new(0.2, 100.0);
    let applied = driven.override_control(wanted).unwrap();
    assert_eq!(applied.steer, 0.2);
    assert_eq!(applied.accel, world.robot.accel_max, "clipped to the bound");
    assert_ne!(applied, planned);
    let next = world.propagate(&start, applied, Control::default());
    let r = driven.step(next, HumanInput::Grid(4)).unwrap();
    assert_eq!(r.robot_action, applied);
    let r = replay.step(next, HumanInput::Grid(4)).unwrap();
    assert_eq!(r.robot_action, planned);
    // The next step is heard with the overridden control as the one the human saw: the
    // same observation leaves another posterior than after the controller's own plan.
    let then = world.propagate(&next, Control::default(), Control::default());
    assert_eq!(driven.robot_held(), applied);
    let heard = driven.step(then, HumanInput::Grid(4)).unwrap().posterior;
    assert_ne!(replay.step(then, HumanInput::Grid(4)).unwrap().posterior, heard);
}

#[test]
fn a_resync_teaches_belief_entropy_stackelbergs_own_belief_nothing_of_the_gap() {
    use bait::control::Stackelberg;
    let cfg = small();
    let world = World::new(&cfg.world);
    let controller = Stackelberg::new(&cfg, true, stream(0, 0, 0, Purpose::Controller));
    let mut s = Session::new(&cfg, controller, stream(0, 0, 0, Purpose::Filter)).unwrap();
    let start = world.reset();
    let control = s.begin_episode(start).unwrap().control;
    let first = world.propagate(&start, control, Control::default());
    s.step(first, HumanInput::Grid(0)).unwrap();
    let before = s.controller().yield_belief().unwrap();
    // The robot is observed 4 m closer to the human's lane after the gap: read as one Δt,
    // that is a fast, assertive closing (y near 0), which once moved b_y.
    let mut moved = first;
    moved.robot.y -= 4.0;
    moved.robot.x += 1.0;
    moved.human.x += 1.0;
    let d = s.resync(moved, Control::default()).unwrap();
    assert_eq!(s.controller().yield_belief().unwrap(), before);
    // The next step is one Δt from the re-anchored state: b_y learns from it again.
    let next = world.propagate(&moved, d.control, Control::default());
    s.step(next, HumanInput::Grid(0)).unwrap();
    assert_ne!(s.controller().yield_belief().unwrap(), before);
}
