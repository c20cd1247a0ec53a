//! The filter's weights stay normalised and finite under adversarial inputs, invalid
//! transitions are rejected with an error (never a panic, never NaN in the weights), the
//! filter stays usable after an error, and a layer whose weights all vanish is
//! re-initialised from its prior.

use bait::config::{HumanModelConfig, WorldConfig};
use bait::filter::weights::is_normalised;
use bait::filter::{FilterConfig, FilterError, HierarchicalFilter};
use bait::human::FeatureModel;
use bait::sim::Transition;
use bait::sim::{Control, JointState, VehicleState, World};
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn small_filter(cfg: FilterConfig, seed: u64) -> (HierarchicalFilter, ChaCha8Rng) {
    let human = HumanModelConfig::default();
    let features = FeatureModel::new(&World::new(&WorldConfig::default()), &human);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (HierarchicalFilter::new(&cfg, &human, features, &mut rng), rng)
}

fn small_cfg() -> FilterConfig {
    FilterConfig {
        n_phi: 4,
        n_z: 6,
        window: 3,
        ..Default::default()
    }
}

fn assert_healthy(f: &HierarchicalFilter) {
    assert!(
        is_normalised(f.phi_weights(), 1e-9),
        "φ weights {:?}",
        f.phi_weights()
    );
    for i in 0..f.config().n_phi {
        assert!(
            is_normalised(f.z_weights(i), 1e-9),
            "z weights {:?}",
            f.z_weights(i)
        );
        assert!(f
            .z_particles(i)
            .iter()
            .all(|z| z[0].is_finite() && z[1].is_finite()));
    }
    assert!(f.phi_particles().iter().all(|&p| p > 0.0 && p < 1.0));
    let post = f.posterior();
    assert!(post.phi > 0.0 && post.phi < 1.0, "{post:?}");
    assert!(post.z.iter().all(|z| z.is_finite()), "{post:?}");
    assert!((0.0..=1.0).contains(&post.b_y), "{post:?}");
}

// Strategies are boxed: the nested unboxed types overflow the test thread's stack in debug.

/// A coordinate: ordinary, huge, tiny, or not finite.
fn coord() -> BoxedStrategy<f64> {
    prop_oneof![
        12 => -30.0f64..30.0,
        2 => -1e6f64..1e6,
        2 => prop_oneof![Just(1e150), Just(-1e150), Just(1e300), Just(-1e300), Just(1e-300), Just(0.0)],
        1 => prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(f64::NEG_INFINITY)],
    ]
    .boxed()
}

fn vehicle() -> BoxedStrategy<VehicleState> {
    (coord(), coord(), coord(), coord())
        .prop_map(|(x, y, theta, v)| VehicleState { x, y, theta, v })
        .boxed()
}

fn control() -> BoxedStrategy<Control> {
    (coord(), coord()).prop_map(|(s, a)| Control::new(s, a)).boxed()
}

fn transition() -> BoxedStrategy<Transition> {
    (vehicle(), vehicle(), control(), 0usize..20, vehicle(), vehicle())
        .prop_map(|(r0, h0, held, a, r1, h1)| Transition {
            from: JointState { robot: r0, human: h0 },
            robot_held: held,
            robot_action: Control::default(),
            human_action: a,
            to: JointState { robot: r1, human: h1 },
        })
        .boxed()
}

fn finite_state(s: &JointState) -> bool {
    s.is_finite()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]

    /// Any sequence of transitions: invalid ones are rejected with the right error and leave
    /// the filter untouched, valid ones keep every weight normalised and finite.
    #[test]
    fn weights_stay_normalised_under_adversarial_transitions(
        trs in prop::collection::vec((transition(), any::<bool>()), 1..12),
        seed in any::<u64>(),
    ) {
        let (mut f, mut rng) = small_filter(small_cfg(), seed);
        for (tr, interacting) in &trs {
            let before = (f.phi_particles().to_vec(), f.phi_weights().to_vec(), f.posterior(), f.window_len());
            let held_ok = tr.robot_held.steer.is_finite() && tr.robot_held.accel.is_finite();
            let valid_input = finite_state(&tr.from) && finite_state(&tr.to) && held_ok && tr.human_action < 15;
            match f.update(tr, *interacting, &mut rng) {
                Ok(()) => prop_assert!(valid_input, "accepted an invalid transition {tr:?}"),
                Err(e) => {
                    if !finite_state(&tr.from) {
                        prop_assert_eq!(e, FilterError::NonFiniteState { which: "from" });
                    } else if !finite_state(&tr.to) {
                        prop_assert_eq!(e, FilterError::NonFiniteState { which: "to" });
                    } else if !held_ok {
                        prop_assert_eq!(e, FilterError::NonFiniteControl);
                    } else if tr.human_action >= 15 {
                        prop_assert_eq!(e, FilterError::ActionOutOfRange { index: tr.human_action, n_actions: 15 });
                    } else {
                        // Finite but extreme (e.g. a heading of 1e150 rad overflows a feature).
                        prop_assert_eq!(e, FilterError::NonFiniteFeatures);
                    }
                    let after = (f.phi_particles().to_vec(), f.phi_weights().to_vec(), f.posterior(), f.window_len());
                    prop_assert_eq!(before, after, "an Err must leave the filter untouched");
                }
            }
            assert_healthy(&f);
        }
        // Still usable: an ordinary transition is accepted.
        let world = f.features().world().clone();
        let s = world.reset();
        let tr = Transition { from: s, robot_held: Control::default(), robot_action: Control::default(), human_action: 7, to: world.propagate(&s, Control::default(), Control::new(0.0, 0.0)) };
        prop_assert!(f.update(&tr, true, &mut rng).is_ok());
        assert_healthy(&f);
    }

    /// Finite states of moderate size (up to 1e6 m, ±1e6 rad) are always accepted, even though
    /// they give huge features and log-likelihoods of order −1e10 and beyond.
    #[test]
    fn huge_but_finite_likelihoods_are_absorbed(
        seq in prop::collection::vec((
            prop::array::uniform4(-1e6f64..1e6), prop::array::uniform4(-1e6f64..1e6),
            0usize..15, any::<bool>()), 1..10),
        seed in any::<u64>(),
    ) {
        let (mut f, mut rng) = small_filter(small_cfg(), seed);
        for (r, h, a, interacting) in seq {
            let from = JointState {
                robot: VehicleState { x: r[0], y: r[1], theta: r[2], v: r[3] },
                human: VehicleState { x: h[0], y: h[1], theta: h[2], v: h[3] },
            };
            let world = f.features().world().clone();
            let to = world.propagate(&from, Control::default(), f.features().actions()[a]);
            let tr = Transition { from, robot_held: Control::new(0.1, -0.2), robot_action: Control::default(), human_action: a, to };
            prop_assert!(f.update(&tr, interacting, &mut rng).is_ok());
            assert_healthy(&f);
        }
    }
}

#[test]
fn out_of_range_action_is_rejected_and_the_filter_goes_on() {
    let (mut f, mut rng) = small_filter(small_cfg(), 1);
    let world = f.features().world().clone();
    let s = world.reset();
    let to = world.propagate(&s, Control::default(), Control::default());
    let bad = Transition {
        from: s,
        robot_held: Control::default(),
        robot_action: Control::default(),
        human_action: 15,
        to,
    };
    let err = f.update(&bad, true, &mut rng).unwrap_err();
    assert_eq!(
        err,
        FilterError::ActionOutOfRange {
            index: 15,
            n_actions: 15
        }
    );
    assert!(err.to_string().contains("15"), "{err}");
    assert_eq!(f.window_len(), 0);
    assert_eq!(f.b_y(), 0.5);
    let good = Transition {
        human_action: 7,
        ..bad
    };
    f.update(&good, true, &mut rng).unwrap();
    assert_eq!(f.window_len(), 1);
    assert_healthy(&f);
}

/// Through the public API: with σ of the geometric likelihood so small that σ² underflows,
/// N(b_y; φ, σ²) is 0 for every particle, every φ weight vanishes on an interacting step and
/// the whole hierarchy must be redrawn from its prior — finite, normalised, uniform.
#[test]
fn phi_layer_is_reinitialised_when_every_weight_vanishes() {
    let cfg = FilterConfig {
        geo_sigma: 1e-300,
        ..small_cfg()
    };
    let (mut f, mut rng) = small_filter(cfg, 2);
    let world = f.features().world().clone();
    let s = world.reset();
    let tr = Transition {
        from: s,
        robot_held: Control::default(),
        robot_action: Control::default(),
        human_action: 7,
        to: world.propagate(&s, Control::default(), Control::default()),
    };
    // Outside the interaction zone the geometric channel is off: a normal update.
    f.update(&tr, false, &mut rng).unwrap();
    assert!(!f.diagnostics().reinit_phi);
    for _ in 0..3 {
        let phis = f.phi_particles().to_vec();
        f.update(&tr, true, &mut rng).unwrap();
        let d = f.diagnostics();
        assert!(d.reinit_phi, "{d:?}");
        assert!(!d.resampled_phi);
        assert_healthy(&f);
        let n = f.config().n_phi as f64;
        assert!(f.phi_weights().iter().all(|&w| (w - 1.0 / n).abs() < 1e-15));
        assert_ne!(f.phi_particles(), &phis[..], "redrawn, not kept");
    }
}
