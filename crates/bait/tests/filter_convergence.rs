//! Convergence of the hierarchical filter on synthetic humans that follow the filter's own
//! generative model (paper §IV-A):
//!
//! - *action channel*: φ drifts by the mixture-Beta kernel (slower than the filter assumes:
//!   κ = 5000, no resets), z follows the OU step of eq. z_ou toward z_tgt(φ), actions are
//!   sampled from the Boltzmann policy with the filter's η on states produced by a scripted
//!   merging robot and the human driving with those actions (`World::step`); the geometric
//!   channel is off (I_int = false) because φ here is not tied to the geometry;
//! - *both channels*: φ is the noise-free moving average of the yield target inside the
//!   interaction zone (exactly what the filter's b_y computes, i.e. the simulated human
//!   without perception noise or overlays), z as above, I_int from the world.
//!
//! Scores are the mean squared errors over the second half of each run (φ: (φ̂ − φ)²; z: the
//! mean over the two adapted dims of (ẑ − z)²), averaged over a few fixed seeds.
//! Each test states explicit bounds on the mean φ and z squared errors over the second half
//! of the run and checks that the prior-only estimate (φ̂ = 0.5, ẑ = z_tgt(0.5): what a
//! filter that never reweights reports) fails the same bounds.

use bait::config::{HumanModelConfig, WorldConfig};
use bait::filter::{FilterConfig, HierarchicalFilter};
use bait::human::latent::{clamp_phi, ou_step, z_target, BetaKernel, YieldProxy};
use bait::human::policy::{full_z, sample_action};
use bait::human::{FeatureModel, Features, N_FEATURES};
use bait::sim::Transition;
use bait::sim::{Control, JointState, World};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// Concentration of the synthetic human's φ drift (per-step std ≈ √(φ(1 − φ)/κ) ≈ 0.004 at
/// φ = 0.1): slow, so that the truth stays informative against the prior; the filter itself
/// keeps the paper's κ = 50.
const TRUTH_KAPPA: f64 = 5000.0;

/// A scripted robot: cruises at 1.5 m/s and heads for the human's lane from step 3 on while
/// its rear bumper is at least 1 m ahead of the human's front bumper.
fn robot_action(world: &World, s: &JointState, step: usize) -> Control {
    let gap = s.robot.x - s.human.x - world.robot.length;
    let lane = if step >= 3 && gap >= 1.0 {
        world.road.human_lane_y
    } else {
        world.road.robot_lane_y
    };
    let steer = 0.05 * (lane - s.robot.y) - 1.0 * s.robot.theta;
    let accel = 1.0 * (1.5 - s.robot.v);
    world.robot.clip(Control::new(steer, accel))
}

#[derive(Clone, Copy, PartialEq)]
enum PhiDynamics {
    /// Mixture-Beta drift, geometric channel off.
    Kernel,
    /// Moving average of the yield target inside the zone, geometric channel on.
    Geometric,
}

#[derive(Debug, Default)]
struct Scores {
    phi_mse: f64,
    z_mse: f64,
    prior_phi_mse: f64,
    prior_z_mse: f64,
}

fn run(seed: u64, phi0: f64, episodes: usize, dynamics: PhiDynamics) -> Scores {
    let world = World::new(&WorldConfig::default());
    let human = HumanModelConfig::default();
    let features = FeatureModel::new(&world, &human);
    let mut rng_h = ChaCha8Rng::seed_from_u64(seed);
    let mut rng_f = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
    // The paper's filter, paper sizes (N_φ = 20, N_z = 50, W = 5).
    let mut filter = HierarchicalFilter::new(&FilterConfig::default(), &human, features.clone(), &mut rng_f);
    let truth_kernel = BetaKernel {
        kappa: TRUTH_KAPPA,
        reset_prob: 0.0,
        reset_shape: 1.0,
    };
    let proxy = YieldProxy::from_config(&human);
    let mut phi = phi0;
    let mut z = z_target(phi, human.z_cons, human.z_aggr);
    let prior_z = z_target(0.5, human.z_cons, human.z_aggr);
    let mut table: Vec<Features> = vec![[0.0; N_FEATURES]; features.n_actions()];
    let mut errs: Vec<(f64, f64, f64, f64)> = Vec::new();
    for _ in 0..episodes {
        filter.begin_episode();
        let mut s = world.reset();
        let mut held = Control::default();
        let mut prev = s;
        for step in 0..75 {
            // Latent step before acting (the filter predicts, then weighs a^t).
            if step > 0 || !errs.is_empty() {
                match dynamics {
                    PhiDynamics::Kernel => phi = truth_kernel.sample(phi, &mut rng_h),
                    PhiDynamics::Geometric => {
                        if world.interacting(&s) {
                            let y = proxy.observe(&prev, &s, world.dt);
                            phi = clamp_phi(proxy.smooth(phi, y));
                        }
                    }
                }
                let xi = [rng_h.sample(StandardNormal), rng_h.sample(StandardNormal)];
                z = ou_step(
                    z,
                    z_target(phi, human.z_cons, human.z_aggr),
                    human.alpha_ou,
                    human.sigma_z,
                    xi,
                );
            }
            features.table_into(&s, held, &mut table);
            let a_h = sample_action(&table, &full_z(z, human.z_fixed), human.eta, &mut rng_h);
            let a_r = robot_action(&world, &s, step);
            let ev = world.step(&s, a_r, features.actions()[a_h]);
            let tr = Transition {
                from: s,
                robot_held: held,
                robot_action: a_r,
                human_action: a_h,
                to: ev.state,
            };
            let interacting = dynamics == PhiDynamics::Geometric && world.interacting(&ev.state);
            filter.update(&tr, interacting, &mut rng_f).unwrap();
            let post = filter.posterior();
            let ze = ((post.z[0] - z[0]).powi(2) + (post.z[1] - z[1]).powi(2)) / 2.0;
            let pze = ((prior_z[0] - z[0]).powi(2) + (prior_z[1] - z[1]).powi(2)) / 2.0;
            errs.push(((post.phi - phi).powi(2), ze, (0.5 - phi).powi(2), pze));
            prev = s;
            s = ev.state;
            held = a_r;
            if ev.collision {
                break;
            }
        }
    }
    let tail = &errs[errs.len() / 2..];
    let n = tail.len() as f64;
    Scores {
        phi_mse: tail.iter().map(|e| e.0).sum::<f64>() / n,
        z_mse: tail.iter().map(|e| e.1).sum::<f64>() / n,
        prior_phi_mse: tail.iter().map(|e| e.2).sum::<f64>() / n,
        prior_z_mse: tail.iter().map(|e| e.3).sum::<f64>() / n,
    }
}

/// Averages the scores of several runs.
fn mean_scores(runs: &[(u64, f64)], dynamics: PhiDynamics) -> Scores {
    let n = runs.len() as f64;
    let mut m = Scores::default();
    for &(seed, phi0) in runs {
        let s = run(seed, phi0, 4, dynamics);
        println!("seed {seed}, φ0 = {phi0}: {s:?}");
        m.phi_mse += s.phi_mse / n;
        m.z_mse += s.z_mse / n;
        m.prior_phi_mse += s.prior_phi_mse / n;
        m.prior_z_mse += s.prior_z_mse / n;
    }
    println!("mean: {m:?}");
    m
}

/// Action evidence alone, 300 steps (4 episodes) per run.
///
/// Measured (these seeds): filter φ MSE ≈ 0.047, z MSE ≈ 0.033; the prior-only estimate scores
/// φ ≈ 0.137, z ≈ 0.072 (a filter with the reweighting switched off, T_φ = 1e12 and
/// α_z = 1e-12, scores the same: ≈ 0.17 / 0.088 over 48 runs). Over 24 seeds per start the
/// filter averaged 0.040 / 0.029 (worst single run 0.10 / 0.054) against the prior's 0.162 /
/// 0.085. The filter's own κ = 50 forgets φ within a few steps, which bounds what actions
/// alone can achieve (with κ = 5000 it reaches ≈ 0.012 / 0.017).
#[test]
fn action_evidence_tracks_a_slowly_drifting_human() {
    let m = mean_scores(&[(0, 0.1), (1, 0.9)], PhiDynamics::Kernel);
    let (phi_bound, z_bound) = (0.08, 0.045);
    assert!(m.phi_mse < phi_bound, "φ MSE {} ≥ {phi_bound}", m.phi_mse);
    assert!(m.z_mse < z_bound, "z MSE {} ≥ {z_bound}", m.z_mse);
    // The bounds are discriminating: the prior-only estimate fails both.
    assert!(m.prior_phi_mse > phi_bound && m.prior_z_mse > z_bound, "{m:?}");
}

/// Both channels, 300 steps per run, I_int from the world.
///
/// Measured (these seeds, the closing-rate-dominated yield target of docs/model.md §7.1):
/// filter φ MSE ≈ 0.003, z MSE ≈ 0.014 (the z floor is about the OU stationary variance
/// σ_z²/(1 − (1 − α_ou)²) ≈ 0.013 of the truth around its attractor); prior-only φ ≈ 0.059,
/// z ≈ 0.036 (the scripted merge now reads between ≈ 0.3 and 0.95, so the truth stays nearer
/// the prior than with the level-dominated target, where the bounds were 0.03 / 0.025).
#[test]
fn geometric_and_action_evidence_track_the_belief_closely() {
    let m = mean_scores(&[(0, 0.1), (1, 0.9)], PhiDynamics::Geometric);
    let (phi_bound, z_bound) = (0.012, 0.017);
    assert!(m.phi_mse < phi_bound, "φ MSE {} ≥ {phi_bound}", m.phi_mse);
    assert!(m.z_mse < z_bound, "z MSE {} ≥ {z_bound}", m.z_mse);
    assert!(
        m.prior_phi_mse > 4.0 * phi_bound && m.prior_z_mse > 2.0 * z_bound,
        "{m:?}"
    );
}
