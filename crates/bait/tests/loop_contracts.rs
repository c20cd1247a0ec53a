//! Contracts of the loop that no other test reached: bait-adapt hands the β its arbiter chose
//! to the planner's belief weights, an episode's records carry the β in force during it (not
//! the one its end chose), the CVaR gate weighs the spread by η_r, and a collision ends the
//! episode at once.

use bait::control::{Bait, BaitMode, Controller};
use bait::filter::Posterior;
use bait::plan::CvarGate;
use bait::rng::{stream, Purpose};
use bait::session::{HumanInput, Session};
use bait::sim::{EpisodeOutcome, World};
use bait::Config;

fn post(phi: f64) -> Posterior {
    Posterior {
        phi,
        z: [0.6, 0.75, 1.0, 1.0, 0.1],
        b_y: phi,
        phi_var: 0.015,
    }
}

#[test]
fn bait_adapt_hands_its_beta_to_the_planner() {
    let cfg = Config::default();
    let mut c = Bait::new(BaitMode::Adapt, &cfg, stream(0, 0, 0, Purpose::Controller));
    let weights = |c: &Bait| {
        c.planner()
            .objective
            .belief
            .iter()
            .map(|t| t.weight)
            .collect::<Vec<_>>()
    };
    assert_eq!(weights(&c), [0.0, 1.0]);
    let mut out = EpisodeOutcome::start(&World::new(&cfg.world).reset());
    out.merged = true;
    c.end_episode(&out, &post(0.9));
    assert_eq!(weights(&c), [1.0, 0.0]);
    c.end_episode(&out, &post(0.4));
    assert_eq!(weights(&c), [0.0, 1.0]);
}

#[test]
fn the_gate_weighs_the_spread_by_eta_r() {
    let g = CvarGate {
        eta_r: 0.25,
        tau: 2.5,
        penalty: 1e9,
    };
    let r = g.risk(&[0.0, 0.0, 0.0, 0.0, 5.0]);
    assert_eq!((r.value, r.gated), (1.5, false));
}

/// A session of the built-in controller `kind` on trial 0's streams, as `bait run` makes it.
fn session_of(cfg: &Config, kind: bait::control::ControllerKind) -> Session {
    let c = kind.build(cfg, stream(0, 0, kind.stream_id(), Purpose::Controller));
    Session::new(cfg, c, stream(0, 0, kind.stream_id(), Purpose::Filter)).unwrap()
}

#[test]
fn a_collision_ends_the_episode() {
    let mut cfg = Config::default();
    cfg.experiment.steps = 12;
    let mut s = session_of(&cfg, bait::control::ControllerKind::KeepLane);
    let world = World::new(&cfg.world);
    let start = world.reset();
    s.begin_episode(start).unwrap();
    let mut hit = start;
    hit.robot.x = hit.human.x + 1.0;
    hit.robot.y = hit.human.y;
    let r = s.step(hit, HumanInput::Grid(0)).unwrap();
    assert!(r.collision && r.next.is_none());
    assert!(s.episode_over());
    let e = s.end_episode().unwrap();
    assert!(e.outcome.collision && e.outcome.steps == 1);
}

#[test]
fn an_episode_records_the_beta_in_force_during_it() {
    // bait-adapt starts in trust; an episode too short to merge fails the success rate, so
    // its end switches to influence. The episode's summary and its steps carry the β that
    // planned them (0), the next episode's steps the new one (1).
    let mut cfg = Config::default();
    cfg.experiment.steps = 2;
    let mut s = session_of(&cfg, bait::control::ControllerKind::BaitAdapt);
    let world = World::new(&cfg.world);
    let play = |s: &mut Session| {
        let mut state = world.reset();
        s.begin_episode(state).unwrap();
        let mut betas = Vec::new();
        while !s.episode_over() {
            state.human.x += 1.0;
            betas.push(s.step(state, HumanInput::Grid(7)).unwrap().beta);
        }
        (betas, s.end_episode().unwrap())
    };
    let (betas, first) = play(&mut s);
    assert!(!first.outcome.merged);
    assert_eq!(betas, [Some(0.0), Some(0.0)]);
    assert_eq!(first.beta, Some(0.0));
    let (betas, second) = play(&mut s);
    assert_eq!(betas, [Some(1.0), Some(1.0)]);
    assert_eq!(second.beta, Some(1.0));
}
