//! The parallel hot paths allocate nothing either: once warm, a whole step of the shared
//! closed loop ([`Session::step`]) with the planner's rollouts and scores and the filter's
//! likelihoods on a two-thread rayon pool makes no heap allocation on any thread. The
//! allocator of this test binary (`stats_alloc`) counts the allocations of every thread, so
//! the binary holds this one test: nothing else runs while a step is measured.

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
fn allocations_of(f: impl FnOnce()) -> usize {
    let region = Region::new(ALLOCATOR);
    f();
    let change = region.change();
    change.allocations + change.reallocations
}

/// Allocations of the warm steps of one episode of `kind` through [`Session::step`] with
/// `cfg`, the session running on a worker of `pool` (as the batch runner's trials do).
fn warm_allocations(cfg: &Config, kind: ControllerKind, pool: &rayon::ThreadPool) -> usize {
    pool.install(|| {
        let world = World::new(&cfg.world);
        let features = FeatureModel::new(&world, &cfg.human);
        let mut human_rng = stream(0, 0, 1, Purpose::Human);
        let mut human = SimulatedHuman::with_belief(&cfg.human, &cfg.simulated_human, 0.5);
        let controller = kind.build(cfg, stream(0, 0, kind.stream_id(), Purpose::Controller));
        let mut session = Session::new(cfg, controller, stream(0, 0, kind.stream_id(), Purpose::Filter));
        let mut table = vec![[0.0; N_FEATURES]; features.n_actions()];
        let mut s = world.reset();
        let mut control = session.begin_episode(s).expect("valid start").control;
        let (mut s_prev, mut prev) = (s, Control::default());
        let (warm, steps) = (6, 14);
        let mut counted = 0;
        for step in 0..warm + steps {
            human.update(&s_prev, &s, world.dt, world.interacting(&s), &mut human_rng);
            let a_h = human.act(&features, &s, prev, &mut table, &mut human_rng);
            let next = world.step(&s, control, features.actions()[a_h]).state;
            let mut decided = None;
            let n = allocations_of(|| {
                let report = session.step(next, HumanInput::Grid(a_h)).expect("valid step");
                decided = report.next.map(|d| d.control);
            });
            if step >= warm {
                counted += n;
            }
            (s_prev, s, prev) = (s, next, control);
            control = decided.expect("the episode is longer than the test");
        }
        counted
    })
}

#[test]
fn a_warm_parallel_session_step_allocates_nothing_on_any_thread() {
    // The counter sees an allocation on another thread.
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    let seen = allocations_of(|| {
        pool.install(|| {
            rayon::join(
                || std::hint::black_box(vec![1u8; 3]),
                || std::hint::black_box(vec![2u8; 3]),
            )
        });
    });
    assert!(seen >= 2, "{seen}");

    let mut cfg = Config::default();
    cfg.planner.samples = 1000;
    cfg.filter.n_phi = 40;
    cfg.filter.n_z = 100;
    assert!(cfg.planner.parallel_rollouts() && cfg.filter.parallel_likelihoods());
    for kind in [ControllerKind::BaitAdapt, ControllerKind::Stackelberg] {
        assert_eq!(warm_allocations(&cfg, kind, &pool), 0, "{}", kind.name());
    }
}
