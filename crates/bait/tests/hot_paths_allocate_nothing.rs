//! The hot paths allocate nothing: once warm, a whole step of the shared closed loop
//! ([`Session::step`]: the filter's update, the controller's decision, the trajectory
//! prediction and the step report) makes no heap allocation, for every planning controller
//! at the paper's sizes. `allocation_counter`'s global allocator counts the allocations of
//! the calling thread only, so the other tests running in parallel in this binary do not
//! disturb it.

use bait::control::ControllerKind;
use bait::human::{FeatureModel, SimulatedHuman, N_FEATURES};
use bait::rng::{stream, Purpose};
use bait::session::{HumanInput, Session};
use bait::sim::{Control, World};
use bait::Config;

#[test]
fn the_counter_sees_an_allocation() {
    let info = allocation_counter::measure(|| {
        std::hint::black_box(vec![1u8; 3]);
    });
    assert_eq!(info.count_total, 1);
}

/// Allocations of the warm steps of one episode of `kind` driven through [`Session::step`],
/// the closed loop that the batch runner, the live study and the vehicle bridge share: the
/// filter, the controller, the trajectory prediction and the step report (the simulated
/// human and the world are not counted).
fn session_allocations_after_warm_up(kind: ControllerKind, warm: usize, steps: usize) -> u64 {
    let cfg = Config::default();
    let world = World::new(&cfg.world);
    let features = FeatureModel::new(&world, &cfg.human);
    let mut human_rng = stream(0, 0, 1, Purpose::Human);
    let mut human = SimulatedHuman::with_belief(&cfg.human, &cfg.simulated_human, 0.5);
    let controller = kind.build(&cfg, stream(0, 0, kind.stream_id(), Purpose::Controller));
    let mut session = Session::new(&cfg, controller, stream(0, 0, kind.stream_id(), Purpose::Filter));
    let mut table = vec![[0.0; N_FEATURES]; features.n_actions()];
    let mut s = world.reset();
    let mut control = session.begin_episode(s).expect("valid start").control;
    let (mut s_prev, mut prev) = (s, Control::default());
    let mut counted = 0;
    for step in 0..warm + steps {
        human.update(&s_prev, &s, world.dt, world.interacting(&s), &mut human_rng);
        let a_h = human.act(&features, &s, prev, &mut table, &mut human_rng);
        let next = world.step(&s, control, features.actions()[a_h]).state;
        let mut decided = None;
        let info = allocation_counter::measure(|| {
            // Every way a driver reports the human's action: the runner's grid index, the
            // study's continuous control and the vehicle bridge's unobserved action.
            let input = match step % 3 {
                0 => HumanInput::Grid(a_h),
                1 => HumanInput::Continuous(features.actions()[a_h]),
                _ => HumanInput::Unknown,
            };
            let report = session.step(next, input).expect("valid step");
            decided = report.next.map(|d| d.control);
        });
        if step >= warm {
            counted += info.count_total;
        }
        (s_prev, s, prev) = (s, next, control);
        control = decided.expect("the episode is longer than the test");
    }
    counted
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
        assert_eq!(
            session_allocations_after_warm_up(kind, 8, 40),
            0,
            "{}",
            kind.name()
        );
    }
}
