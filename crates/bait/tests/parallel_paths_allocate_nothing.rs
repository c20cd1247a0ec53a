//! The parallel hot paths allocate nothing either: once warm, a whole step of the shared
//! closed loop ([`Session::step`]) with the planner's rollouts and scores and the filter's
//! likelihoods on a two-thread rayon pool makes no heap allocation on any thread (the counter of
//! `tests/common`; this binary holds this one test).

mod common;

use bait::control::ControllerKind;
use bait::Config;
#[test]
fn a_warm_parallel_session_step_allocates_nothing_on_any_thread() {
    // The counter sees an allocation on another thread.
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    let seen = common::allocations_of(|| {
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
        // The session runs on a worker of the pool, as the batch runner's trials do.
        let counted = pool.install(|| common::warm_step_allocations(&cfg, kind, 6, 14));
        assert_eq!(counted, 0, "{}", kind.name());
    }
}
