//! The hot paths allocate nothing: once warm, a control step of every planning controller at
//! the paper's sizes (the filter's update and the controller's decision), and a whole step of
//! the shared closed loop ([`Session::step`]), make no heap allocation. `allocation_counter`'s global allocator counts the allocations of the calling
//! thread only, so the other tests running in parallel in this binary do not disturb it.

use bait::control::{ControllerKind, Observation};
use bait::filter::HierarchicalFilter;
use bait::human::{FeatureModel, SimulatedHuman, N_FEATURES};
use bait::rng::{stream, Purpose};
use bait::session::{HumanInput, Session};
use bait::sim::{Control, Transition, World};
use bait::Config;
/// Plays one episode of `kind` against the simulated human at the default (paper) sizes and
/// returns the allocations made by the filter updates and the controller's decisions of the
/// steps after the first `warm` (the simulated human and the world are not counted).
fn allocations_after_warm_up(kind: ControllerKind, warm: usize, steps: usize) -> u64 {
    let cfg = Config::default();
    let world = World::new(&cfg.world);
    let features = FeatureModel::new(&world, &cfg.human);
    let mut human_rng = stream(0, 0, 1, Purpose::Human);
    let mut filter_rng = stream(0, 0, 1, Purpose::Filter);
    let mut human = SimulatedHuman::with_belief(&cfg.human, &cfg.simulated_human, 0.5);
    let mut filter = HierarchicalFilter::new(&cfg.filter, &cfg.human, features.clone(), &mut filter_rng);
    let mut controller = kind.build(&cfg, stream(0, 0, 1, Purpose::Controller));
    let mut table = vec![[0.0; N_FEATURES]; features.n_actions()];
    let (mut s, mut prev) = (world.reset(), Control::default());
    let mut s_prev = s;
    let mut counted = 0;
    for step in 0..warm + steps {
        let interacting = world.interacting(&s);
        human.update(&s_prev, &s, world.dt, interacting, &mut human_rng);
        let a_h = human.act(&features, &s, prev, &mut table, &mut human_rng);
        let mut a_r = Control::default();
        let acting = allocation_counter::measure(|| {
            let posterior = filter.posterior();
            let obs = Observation {
                episode: 0,
                step,
                state: &s,
                robot_prev: prev,
                posterior: &posterior,
                interacting,
            };
            a_r = controller.act(&obs);
        });
        let next = world.step(&s, a_r, features.actions()[a_h]).state;
        let tr = Transition {
            from: s,
            robot_held: prev,
            robot_action: a_r,
            human_action: a_h,
            to: next,
        };
        let updating = allocation_counter::measure(|| {
            filter
                .update(&tr, world.interacting(&next), &mut filter_rng)
                .expect("finite states");
        });
        if step >= warm {
            counted += acting.count_total + updating.count_total;
        }
        s_prev = s;
        s = next;
        prev = a_r;
    }
    counted
}

#[test]
fn a_warm_control_step_allocates_nothing() {
    assert_eq!(cfg_sizes(), (100, 20, 50), "the test runs at the paper's sizes");
    for kind in [
        ControllerKind::BaitAdapt,
        ControllerKind::BaitTrust,
        ControllerKind::BaitInfl,
        ControllerKind::TransparentAssertive,
        ControllerKind::Stackelberg,
        ControllerKind::BeliefEntropyStackelberg,
    ] {
        assert_eq!(allocations_after_warm_up(kind, 8, 40), 0, "{}", kind.name());
    }
}

#[test]
fn the_counter_sees_an_allocation() {
    let info = allocation_counter::measure(|| {
        std::hint::black_box(vec![1u8; 3]);
    });
    assert_eq!(info.count_total, 1);
}

fn cfg_sizes() -> (usize, usize, usize) {
    let cfg = Config::default();
    (cfg.planner.samples, cfg.filter.n_phi, cfg.filter.n_z)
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
            let report = session.step(next, HumanInput::Grid(a_h)).expect("valid step");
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
    for kind in [ControllerKind::BaitAdapt, ControllerKind::Stackelberg] {
        assert_eq!(
            session_allocations_after_warm_up(kind, 8, 40),
            0,
            "{}",
            kind.name()
        );
    }
}
