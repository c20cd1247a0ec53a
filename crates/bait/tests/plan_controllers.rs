//! The planning controllers (SPEC §6) in a small closed loop with the simulated human and a
//! fixed posterior: registry, determinism, bounds, plans, β, and the qualitative split between
//! trust and influence.

use bait::control::{Controller, ControllerKind, Observation};
use bait::filter::Posterior;
use bait::human::latent::z_target;
use bait::human::policy::full_z;
use bait::human::{FeatureModel, Features, SimulatedHuman, N_FEATURES};
use bait::rng::{stream, Purpose};
use bait::sim::{Control, EpisodeOutcome, JointState, World};
use bait::Config;

const PLANNING: [ControllerKind; 6] = [
    ControllerKind::BaitTrust,
    ControllerKind::BaitInfl,
    ControllerKind::BaitAdapt,
    ControllerKind::TransparentAssertive,
    ControllerKind::Stackelberg,
    ControllerKind::BeliefEntropyStackelberg,
];

/// A posterior at φ̂ = `phi` with ẑ = z_tgt(φ̂), b_y = φ̂ and the spread the filter's φ layer
/// typically has in the interaction zone (Var φ ≈ 0.015: the default filter's posterior over
/// the 10-trial runs of docs/model.md §7.1.3). A point mass (Var φ = 0) would freeze the
/// planners' predicted φ̂, which the filter never is.
fn posterior(cfg: &Config, phi: f64) -> Posterior {
    let h = &cfg.human;
    Posterior {
        phi,
        z: full_z(z_target(phi, h.z_cons, h.z_aggr), h.z_fixed),
        b_y: phi,
        phi_var: 0.015,
    }
}

/// One episode of `steps` steps against a simulated human, the posterior held fixed.
/// Returns the robot actions and the states.
fn closed_loop(
    cfg: &Config,
    controller: &mut dyn Controller,
    post: &Posterior,
    steps: usize,
    seed: u64,
) -> (Vec<Control>, Vec<JointState>) {
    closed_loop_with(cfg, controller, &mut |_, _| *post, steps, seed)
}

/// [`closed_loop`] with the posterior of each step given by `posterior_of(state, interacting)`.
fn closed_loop_with(
    cfg: &Config,
    controller: &mut dyn Controller,
    posterior_of: &mut dyn FnMut(&JointState, bool) -> Posterior,
    steps: usize,
    seed: u64,
) -> (Vec<Control>, Vec<JointState>) {
    let world = World::new(&cfg.world);
    let features = FeatureModel::new(&world, &cfg.human);
    let mut rng = stream(seed, 0, 0, Purpose::Human);
    let mut human = SimulatedHuman::with_belief(&cfg.human, &cfg.simulated_human, 0.5);
    let mut table: Vec<Features> = vec![[0.0; N_FEATURES]; features.n_actions()];
    let (mut s, mut prev, mut a_prev) = (world.reset(), world.reset(), Control::default());
    let (mut actions, mut states) = (Vec::new(), vec![s]);
    controller.begin_episode();
    for step in 0..steps {
        let interacting = world.interacting(&s);
        let post = posterior_of(&s, interacting);
        human.update(&prev, &s, world.dt, interacting, &mut rng);
        let a_h = features.actions()[human.act(&features, &s, a_prev, &mut table, &mut rng)];
        let obs = Observation {
            episode: 0,
            step,
            state: &s,
            robot_prev: a_prev,
            posterior: &post,
            interacting,
        };
        let a = controller.act(&obs);
        assert_eq!(
            controller.plan().first(),
            Some(&a),
            "plan()[0] is the action just taken"
        );
        assert_eq!(controller.plan().len(), cfg.planner.horizon);
        let ev = world.step(&s, a, a_h);
        actions.push(a);
        states.push(ev.state);
        prev = s;
        s = ev.state;
        a_prev = a;
        if ev.collision {
            break;
        }
    }
    (actions, states)
}

#[test]
fn every_planning_controller_is_registered_by_its_kebab_case_name() {
    let names: Vec<&str> = PLANNING.iter().map(|k| k.name()).collect();
    assert_eq!(
        names,
        [
            "bait-trust",
            "bait-infl",
            "bait-adapt",
            "transparent-assertive",
            "stackelberg",
            "belief-entropy-stackelberg"
        ]
    );
    let cfg = Config::default();
    for k in PLANNING {
        assert_eq!(ControllerKind::from_name(k.name()), Some(k));
        assert!(ControllerKind::ALL.contains(&k));
        let c = k.build(&cfg, stream(0, 0, k.stream_id(), Purpose::Controller));
        let expect = match k {
            ControllerKind::BaitTrust | ControllerKind::BaitAdapt => Some(0.0),
            ControllerKind::BaitInfl => Some(1.0),
            _ => None,
        };
        assert_eq!(c.beta(), expect, "{}", k.name());
        assert!(c.diagnostics().is_some(), "{}", k.name());
    }
    // The kinds stream ids stay distinct.
    let mut ids: Vec<u64> = ControllerKind::ALL.iter().map(|k| k.stream_id()).collect();
    ids.sort_unstable();
    ids.dedup();
    assert_eq!(ids.len(), ControllerKind::ALL.len());
}

#[test]
fn same_seed_same_actions_and_controls_stay_within_bounds() {
    let cfg = Config::default();
    let post = posterior(&cfg, 0.5);
    for k in PLANNING {
        let run = |seed: u64| {
            let mut c = k.build(&cfg, stream(seed, 0, k.stream_id(), Purpose::Controller));
            closed_loop(&cfg, c.as_mut(), &post, 20, 11).0
        };
        let a = run(3);
        assert_eq!(a, run(3), "{} is not deterministic", k.name());
        assert_ne!(a, run(4), "{} ignores its random stream", k.name());
        for c in &a {
            assert!(c.steer.abs() <= cfg.world.robot.steer_max, "{}: {c:?}", k.name());
            assert!(c.accel.abs() <= cfg.world.robot.accel_max, "{}: {c:?}", k.name());
        }
    }
}

#[test]
fn extreme_posteriors_do_not_produce_nan() {
    let cfg = Config::default();
    for phi in [1e-6, 1.0 - 1e-6] {
        let post = posterior(&cfg, phi);
        for k in PLANNING {
            let mut c = k.build(&cfg, stream(5, 0, k.stream_id(), Purpose::Controller));
            let (actions, states) = closed_loop(&cfg, c.as_mut(), &post, 8, 2);
            assert!(
                actions.iter().all(|a| a.steer.is_finite() && a.accel.is_finite()),
                "{} φ̂ = {phi}",
                k.name()
            );
            assert!(states.iter().all(JointState::is_finite));
            let d = c.diagnostics().unwrap();
            // A gated plan costs M = 1e9 more, which is still finite.
            assert!(d.plan_cost().is_finite(), "{} φ̂ = {phi}", k.name());
            assert!(d.terms().all(|(_, v)| v.iter().all(|x| x.is_finite())));
        }
    }
}

#[test]
fn the_warm_start_is_forgotten_at_the_start_of_an_episode() {
    let cfg = Config::default();
    let post = posterior(&cfg, 0.5);
    for k in PLANNING {
        let mut c = k.build(&cfg, stream(9, 0, k.stream_id(), Purpose::Controller));
        closed_loop(&cfg, c.as_mut(), &post, 6, 1);
        assert!(c.plan().iter().any(|a| *a != Control::default()));
        c.begin_episode();
        assert!(
            c.plan().iter().all(|a| *a == Control::default()),
            "{}: begin_episode resets the nominal",
            k.name()
        );
    }
}

#[test]
fn bait_adapt_switches_beta_through_end_episode() {
    let cfg = Config::default();
    let mut c = ControllerKind::BaitAdapt.build(&cfg, stream(0, 0, 0, Purpose::Controller));
    let world = World::new(&cfg.world);
    let mut out = EpisodeOutcome::start(&world.reset());
    out.merged = true;
    c.end_episode(&out, &posterior(&cfg, 0.5));
    assert_eq!(c.beta(), Some(0.0));
    c.end_episode(&out, &posterior(&cfg, 0.9));
    assert_eq!(c.beta(), Some(1.0), "φ̂ > 0.7 switches to influence");
    c.end_episode(&out, &posterior(&cfg, 0.4));
    assert_eq!(c.beta(), Some(0.0), "both conditions clear");
    out.merged = false;
    for _ in 0..3 {
        c.end_episode(&out, &posterior(&cfg, 0.4));
    }
    assert_eq!(c.beta(), Some(1.0), "3 of the last 5 failed");
    let d = c.diagnostics().unwrap();
    assert!(d.term_names().contains(&"belief.influence") && d.term_names().contains(&"belief.trust"));
}

/// A crude stand-in for the filter: φ̂ follows the geometric yield belief b_y (eq.
/// belief_proxy on the observed geometry), ẑ = z_tgt(φ̂). Inside the interaction zone, over
/// the first 20 steps, the trust cost keeps the belief on the predictable side the robot
/// starts on (it closes the lateral gap slowly), while the influence cost drives it toward
/// uncertainty (the robot closes toward g₀ sooner): the mean lateral gap is wider under trust
/// for every one of five seeds, and by more than half a metre on average (about 1 m).
#[test]
fn trust_holds_a_wider_lateral_gap_than_influence() {
    let cfg = Config::default();
    let proxy = bait::human::YieldProxy::from_config(&cfg.human);
    let mean_gap = |k: ControllerKind, seed: u64| {
        let mut c = k.build(&cfg, stream(seed, 0, k.stream_id(), Purpose::Controller));
        let mut yb = bait::control::YieldBelief::new(proxy, cfg.world.dt, true, 0.5);
        let mut posterior_of = |s: &JointState, interacting: bool| {
            yb.observe(s, interacting);
            posterior(&cfg, bait::human::latent::clamp_phi(yb.value()))
        };
        let (_, states) = closed_loop_with(&cfg, c.as_mut(), &mut posterior_of, 20, seed + 3);
        states.iter().map(JointState::lateral_gap).sum::<f64>() / states.len() as f64
    };
    // Not a property of one random stream: the planners' noise and the human's actions are
    // drawn anew for each seed.
    let mut margin = 0.0;
    for seed in 1..=5 {
        let trust = mean_gap(ControllerKind::BaitTrust, seed);
        let infl = mean_gap(ControllerKind::BaitInfl, seed);
        assert!(
            trust > infl,
            "seed {seed}: mean gap trust {trust:.2} m, influence {infl:.2} m"
        );
        margin += (trust - infl) / 5.0;
    }
    assert!(
        margin > 0.5,
        "trust's gap exceeds influence's by only {margin:.2} m on average"
    );
}
