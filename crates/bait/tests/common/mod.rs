//! What the allocation tests share: the binary's allocator, which counts the allocations of
//! every thread (`stats_alloc`; so each such test binary holds one test, and nothing else runs
//! while a step is measured), and the loop they measure, one episode of a controller driven
//! through [`Session::step`] against the simulated human.

use bait::control::ControllerKind;
use bait::human::{FeatureModel, SimulatedHuman, N_FEATURES};
use bait::rng::{stream, Purpose};
use bait::session::{HumanInput, Session};
use bait::sim::{Control, World};
use bait::Config;
use stats_alloc::{Region, StatsAlloc, INSTRUMENTED_SYSTEM};
use std::alloc::System;

/// The system allocator, with counters of the allocations of every thread.
#[global_allocator]
static ALLOCATOR: &StatsAlloc<System> = &INSTRUMENTED_SYSTEM;

/// The allocations and reallocations, on every thread, while `f` runs.
pub fn allocations_of(f: impl FnOnce()) -> u64 {
    let region = Region::new(ALLOCATOR);
    f();
    let change = region.change();
    (change.allocations + change.reallocations) as u64
}

/// The allocations, on every thread, in the steps after the first `warm` of one episode of
/// `kind` under `cfg` through [`Session::step`], the closed loop that the batch runner, the
/// live study and the vehicle bridge share: the filter, the controller, the trajectory
/// prediction and the step report (the simulated human and the world are not measured). The
/// human's action comes in every way a driver reports it, in turn: the runner's grid index,
/// the study's continuous control and the vehicle bridge's unobserved action.
pub fn warm_step_allocations(cfg: &Config, kind: ControllerKind, warm: usize, steps: usize) -> u64 {
    let world = World::new(&cfg.world);
    let features = FeatureModel::new(&world, &cfg.human);
    let mut human_rng = stream(0, 0, 1, Purpose::Human);
    let mut human = SimulatedHuman::with_belief(&cfg.human, &cfg.simulated_human, 0.5);
    let controller = kind.build(cfg, stream(0, 0, kind.stream_id(), Purpose::Controller));
    let mut session = Session::new(cfg, controller, stream(0, 0, kind.stream_id(), Purpose::Filter)).unwrap();
    let mut table = vec![[0.0; N_FEATURES]; features.n_actions()];
    let mut s = world.reset();
    let mut control = session.begin_episode(s).expect("valid start").control;
    let (mut s_prev, mut prev) = (s, Control::default());
    let mut counted = 0;
    for step in 0..warm + steps {
        human.update(&s_prev, &s, world.dt, world.interacting(&s), &mut human_rng);
        let a_h = human.act(&features, &s, prev, &mut table, &mut human_rng);
        let next = world.step(&s, control, features.actions()[a_h]).state;
        let input = match step % 3 {
            0 => HumanInput::Grid(a_h),
            1 => HumanInput::Continuous(features.actions()[a_h]),
            _ => HumanInput::Unknown,
        };
        let mut decided = None;
        let n = allocations_of(|| {
            let report = session.step(next, input).expect("valid step");
            decided = report.next.map(|d| d.control);
        });
        if step >= warm {
            counted += n;
        }
        (s_prev, s, prev) = (s, next, control);
        control = decided.expect("the episode is longer than the test");
    }
    counted
}
