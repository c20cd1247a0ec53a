//! The hot paths allocate nothing: once warm, a whole step of the shared closed loop
//! ([`Session::step`]: the filter's update, the controller's decision, the trajectory
//! prediction and the step report) makes no heap allocation, for every planning controller
//! at the paper's sizes. `allocation_counter`'s global allocator counts the allocations of
//! the calling thread only, so the other tests running in parallel in this binary do not
//! disturb it.

mod common;

use bait::control::ControllerKind;
use bait::Config;

#[test]
fn the_counter_sees_an_allocation() {
    let info = allocation_counter::measure(|| {
        std::hint::black_box(vec![1u8; 3]);
    });
    assert_eq!(info.count_total, 1);
}

#[test]
fn a_warm_session_step_allocates_nothing() {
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
        let counted = common::warm_step_allocations(&cfg, kind, 8, 40, |step| {
            allocation_counter::measure(step).count_total
        });
        assert_eq!(counted, 0, "{}", kind.name());
    }
}
