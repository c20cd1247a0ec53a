//! The hot paths allocate nothing: once warm, a whole step of the shared closed loop
//! ([`Session::step`]: the filter's update, the controller's decision, the trajectory
//! prediction and the step report) makes no heap allocation, for every planning controller
//! at the paper's sizes (the counter of `tests/common`, which sees every thread; this binary
//! holds this one test).

mod common;

use bait::control::ControllerKind;
use bait::Config;

#[test]
fn a_warm_session_step_allocates_nothing() {
    // The counter sees an allocation.
    let seen = common::allocations_of(|| {
        std::hint::black_box(vec![1u8; 3]);
    });
    assert_eq!(seen, 1);

    let cfg = Config::default();
    assert_eq!(
        (cfg.planner.samples, cfg.filter.n_phi, cfg.filter.n_z),
        (100, 20, 50),
        "the test runs at the paper's sizes"
    );
    for kind in [
        ControllerKind::BaitAdapt,
        ControllerKind::BaitTrust,
        ControllerKind::BaitInfl,
        ControllerKind::TransparentAssertive,
        ControllerKind::Stackelberg,
        ControllerKind::BeliefEntropyStackelberg,
    ] {
        assert_eq!(
            common::warm_step_allocations(&cfg, kind, 8, 40),
            0,
            "{}",
            kind.name()
        );
    }
}
