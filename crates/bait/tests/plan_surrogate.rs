//! The deterministic surrogate (paper §IV-B) propagates the posterior exactly by the
//! equations: expected Boltzmann human action on the held robot action, the joint physics
//! step, eq. belief_proxy for b_y, the filter's φ kernel and geometric channel on φ̂ and Var φ,
//! noise-free eq. z_ou for ẑ — and the cost terms read what it produced.

use bait::filter::Posterior;
use bait::human::features::FeatureTable;
use bait::human::latent::{clamp_phi, ou_step, sigmoid, z_target};
use bait::human::policy::{best_response, expected_action, full_z};
use bait::human::FeatureModel;
use bait::plan::cost::{cost_infl, cost_trust};
use bait::plan::{BeliefTerm, HumanPredictor, Mppi, Objective, Rollouts, Surrogate};
use bait::sim::{Control, World};
use bait::Config;

fn sequence() -> Vec<Control> {
    vec![
        Control::new(-0.3, 0.1),
        Control::new(-0.5, 0.0),
        Control::new(-0.2, -0.2),
        Control::new(0.1, 0.3),
        Control::new(0.0, 0.0),
    ]
}

#[test]
fn surrogate_rollout_matches_the_equations_step_by_step() {
    // The paper's step, and a shorter one of two substeps (every Δt of the equations shows).
    let mut short = Config::default();
    short.world.dt = 0.5;
    short.world.sim_substeps = 2;
    for cfg in [Config::default(), short] {
        rollout_matches_the_equations(&cfg);
    }
}

fn rollout_matches_the_equations(cfg: &Config) {
    let h = &cfg.human;
    let world = World::new(&cfg.world);
    let features = FeatureModel::new(&world, h);
    let surrogate = Surrogate::new(
        &cfg.world,
        &cfg.human,
        &cfg.filter,
        &cfg.planner,
        HumanPredictor::ExpectedBoltzmann { eta: h.eta },
    );
    let mut s0 = world.reset();
    s0.robot.y = 7.0;
    s0.robot.theta = -0.1;
    let held0 = Control::new(-0.1, 0.05);
    let posterior = Posterior {
        phi: 0.35,
        z: [0.5, 0.8, h.z_fixed[0], h.z_fixed[1], h.z_fixed[2]],
        b_y: 0.6,
        phi_var: 0.02,
    };
    let start = surrogate.start(&s0, held0, &posterior);
    let f = &cfg.filter;

    let seq = sequence();
    let mut ro = Rollouts::new(1, seq.len());
    ro.sequence_mut(0).copy_from_slice(&seq);
    let mut table = FeatureTable::new(features.n_actions());
    ro.start = start;
    ro.run_one(0, &surrogate, &mut table);

    // By hand.
    let (mut s, mut held, mut phi, mut b_y, mut z) = (s0, held0, posterior.phi, posterior.b_y, posterior.z);
    let mut var = posterior.phi_var;
    for (t, &a) in seq.iter().enumerate() {
        // (i) expected Boltzmann action under ẑ^t, the human seeing a_R^{t−1}.
        let tab = FeatureTable::from_rows(&features.table(&s, held));
        let a_h = expected_action(&tab, features.actions(), &z, h.eta);
        // (ii) joint physics step.
        let next = world.propagate(&s, a, a_h);
        // (iii) the two components of the mixture-Beta kernel (every step): drift (weight
        // 1 − ε, mean φ̂, variance Var φ + E[φ(1 − φ)]/(κ + 1)) and reset (ε, 1/2,
        // 1/(4(2c + 1))); inside the zone y^t, eq. belief_proxy for b_y, and the geometric
        // channel's Gaussian update of each component, reweighted by N(b_y; m_i, V_i + R);
        // the mixture collapsed to its mean and variance; noise-free eq. z_ou.
        let eps = f.reset_prob;
        let mut parts = [
            (1.0 - eps, phi, var + (phi - var - phi * phi) / (f.kappa + 1.0)),
            (eps, 0.5, 1.0 / (4.0 * (2.0 * f.reset_shape + 1.0))),
        ];
        if world.interacting(&next) {
            let g = next.lateral_gap();
            let gdot = (g - s.lateral_gap()) / cfg.world.dt;
            let y = sigmoid(h.yield_k_gap * (g - h.yield_gap0) + h.yield_k_rate * gdot);
            b_y = (1.0 - h.alpha_phi) * b_y + h.alpha_phi * y;
            let r = f.t_phi * f.geo_sigma * f.geo_sigma;
            for (w, m, v) in &mut parts {
                let like = (-(b_y - *m).powi(2) / (2.0 * (*v + r))).exp() / (*v + r).sqrt();
                *w *= like;
                *m += *v / (*v + r) * (b_y - *m);
                *v *= r / (*v + r);
            }
        }
        let total = parts[0].0 + parts[1].0;
        let mean = (parts[0].0 * parts[0].1 + parts[1].0 * parts[1].1) / total;
        let second = (parts[0].0 * (parts[0].2 + parts[0].1 * parts[0].1)
            + parts[1].0 * (parts[1].2 + parts[1].1 * parts[1].1))
            / total;
        var = second - mean * mean;
        phi = clamp_phi(mean);
        let i = ro.idx(0, t);
        // The sums above run in another order than the surrogate's, so φ̂ agrees to rounding;
        // ẑ is then checked exactly from the rollout's φ̂.
        assert!(
            (ro.phi[i] - phi).abs() < 1e-12,
            "step {t}: {} vs {phi}",
            ro.phi[i]
        );
        phi = ro.phi[i];
        let zz = ou_step(
            [z[0], z[1]],
            z_target(phi, h.z_cons, h.z_aggr),
            h.alpha_ou,
            0.0,
            [0.0, 0.0],
        );
        z = full_z(zz, h.z_fixed);

        assert_eq!(ro.human_actions[i], a_h, "step {t}");
        assert_eq!(ro.states[i], next, "step {t}");
        assert_eq!(ro.interacting[i], world.interacting(&next));
        assert_eq!(ro.b_y[i], b_y, "step {t}");
        assert_eq!(ro.z[i], zz, "step {t}");
        s = next;
        held = a;
    }
    assert!(
        ro.interacting.iter().all(|&i| i),
        "the scene stays inside the interaction zone"
    );

    // The belief terms read φ̂^{t+1} and the gate of eq. BAIT-adapt.
    let beta = 0.3;
    let objective = Objective::new(
        &cfg.planner,
        surrogate.world(),
        BeliefTerm::arbitrated(&cfg.planner, beta),
    );
    let mut scores = objective.scores(1, seq.len());
    objective.score(&ro, &mut scores);
    for t in 0..seq.len() {
        let p = ro.phi[t];
        let expect =
            beta * cost_infl(p, cfg.planner.influence) + (1.0 - beta) * cost_trust(p, cfg.planner.trust);
        assert!((scores.belief_of(0)[t] - expect).abs() < 1e-12);
        assert!(p > 0.0 && p < 1.0, "the surrogate keeps φ̂ inside (0, 1): {p}");
    }
}

#[test]
fn best_responder_plays_the_argmin_of_its_fixed_weights() {
    let cfg = Config::default();
    let h = &cfg.human;
    let world = World::new(&cfg.world);
    let features = FeatureModel::new(&world, h);
    let z = full_z(z_target(0.5, h.z_cons, h.z_aggr), h.z_fixed);
    let surrogate = Surrogate::new(
        &cfg.world,
        &cfg.human,
        &cfg.filter,
        &cfg.planner,
        HumanPredictor::BestResponse { z },
    );
    let mut s0 = world.reset();
    s0.robot.y = 3.0;
    let start = surrogate.start(
        &s0,
        Control::default(),
        &Posterior {
            phi: 0.5,
            z,
            b_y: 0.5,
            phi_var: 0.0,
        },
    );
    let seq = sequence();
    let mut ro = Rollouts::new(1, seq.len());
    ro.sequence_mut(0).copy_from_slice(&seq);
    ro.start = start;
    ro.run_one(0, &surrogate, &mut FeatureTable::new(features.n_actions()));
    let (mut s, mut held) = (s0, Control::default());
    for (t, &a) in seq.iter().enumerate() {
        let a_h = features.actions()[best_response(&FeatureTable::from_rows(&features.table(&s, held)), &z)];
        assert_eq!(ro.human_actions[ro.idx(0, t)], a_h, "step {t}");
        s = world.propagate(&s, a, a_h);
        held = a;
    }
}

#[test]
fn extreme_posteriors_give_finite_costs_and_bounded_controls() {
    let cfg = Config::default();
    let h = &cfg.human;
    for mode_beta in [0.0, 1.0] {
        for phi in [1e-6, 1.0 - 1e-6, 0.0, 1.0, f64::NAN] {
            let surrogate = Surrogate::new(
                &cfg.world,
                &cfg.human,
                &cfg.filter,
                &cfg.planner,
                HumanPredictor::ExpectedBoltzmann { eta: h.eta },
            );
            let objective = Objective::new(
                &cfg.planner,
                surrogate.world(),
                BeliefTerm::arbitrated(&cfg.planner, mode_beta),
            );
            let mut mppi = Mppi::new(&cfg.planner, &surrogate, &objective);
            let z = full_z(z_target(clamp_phi(phi), h.z_cons, h.z_aggr), h.z_fixed);
            let start = surrogate.start(
                &surrogate.world().reset(),
                Control::default(),
                &Posterior {
                    phi,
                    z,
                    b_y: phi,
                    phi_var: 0.0,
                },
            );
            let mut rng = bait::rng::stream(1, 2, 3, bait::rng::Purpose::Controller);
            for _ in 0..3 {
                let a = mppi.optimize(&start, &surrogate, &objective, &mut rng);
                assert!(
                    a.steer.abs() <= cfg.world.robot.steer_max && a.accel.abs() <= cfg.world.robot.accel_max
                );
            }
            assert!(mppi.scores().total.iter().all(|j| j.is_finite()), "φ̂ = {phi}");
            assert!(mppi.weights().iter().all(|w| w.is_finite()));
            assert!(mppi.rollouts().phi.iter().all(|p| *p > 0.0 && *p < 1.0));
            assert!(mppi
                .nominal()
                .iter()
                .all(|c| c.steer.is_finite() && c.accel.is_finite()));
        }
    }
}
