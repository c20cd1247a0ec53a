//! The simulated ("ground-truth") human of SPEC §3 and paper §V-A.
//!
//! It perceives the robot through the geometric yield target (with perception noise), updates
//! a fast belief by the moving average of eq. belief_proxy only inside the interaction zone,
//! keeps a slow cross-episode belief (moved once per episode toward the episode's mean
//! perceived yield; our addition, see docs/model.md), holds φ^GT = (1 − w)·φ_fast + w·φ_slow,
//! drives z^GT
//! by the OU step of eq. z_ou toward a non-linear attractor (the baseline z_tgt(φ^GT), a
//! cautious bias above an entropy threshold, an aggressive spike after a run of low-entropy
//! steps) and acts by sampling the Boltzmann policy. Its latent state persists across the
//! episodes of a trial; the robot's filter knows none of the overlays.

use super::features::{FeatureModel, Features};
use super::latent::{clamp_phi, entropy_bits, ou_step, smoothstep, z_target, YieldProxy};
use super::policy::{full_z, sample_action};
use super::{HumanModelConfig, SimulatedHumanConfig};
use crate::human::latent::StrategyModel;
use crate::sim::{Control, JointState};
use rand::Rng;
use rand_distr::{Beta, Distribution, StandardNormal};

/// Which overlay of the attractor is active at a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Overlay {
    /// Baseline z_tgt(φ^GT) only.
    None,
    /// Cautious bias toward z_cons (H(φ^GT) above the threshold).
    Cautious,
    /// Aggressive spike: z^GT snapped to z_aggr.
    Spike,
}

/// The latent state of the simulated human.
#[derive(Debug, Clone, PartialEq)]
pub struct SimulatedHuman {
    cfg: SimulatedHumanConfig,
    proxy: YieldProxy,
    strategy: StrategyModel,
    /// Fast belief: the moving average of eq. belief_proxy.
    phi_fast: f64,
    /// Ground-truth belief φ^GT (the blend of the fast and slow beliefs).
    phi: f64,
    /// Ground-truth adapted strategy z^GT (progress, safety).
    z: [f64; 2],
    /// Consecutive steps with H(φ^GT) below the spike threshold.
    low_entropy_run: usize,
    /// Slow cross-episode belief (used when `slow_belief_rate` > 0).
    slow_phi: f64,
    episode_y_sum: f64,
    episode_y_count: usize,
    last_overlay: Overlay,
}

impl SimulatedHuman {
    /// A new subject: φ^GT ~ Beta(a, b), z^GT = z_tgt(φ^GT).
    pub fn new<R: Rng + ?Sized>(model: &HumanModelConfig, cfg: &SimulatedHumanConfig, rng: &mut R) -> Self {
        let phi0 = Beta::new(cfg.phi0_beta[0], cfg.phi0_beta[1]).map_or(0.5, |b| b.sample(rng));
        Self::with_belief(model, cfg, clamp_phi(phi0))
    }

    /// A subject with a given initial belief.
    pub fn with_belief(model: &HumanModelConfig, cfg: &SimulatedHumanConfig, phi0: f64) -> Self {
        let phi = clamp_phi(phi0);
        Self {
            cfg: cfg.clone(),
            proxy: YieldProxy {
                alpha: cfg.alpha_phi.unwrap_or(model.alpha_phi),
                ..YieldProxy::from_config(model)
            },
            strategy: StrategyModel::from_config(model),
            phi_fast: phi,
            phi,
            z: z_target(phi, model.z_cons, model.z_aggr),
            low_entropy_run: 0,
            slow_phi: phi,
            episode_y_sum: 0.0,
            episode_y_count: 0,
            last_overlay: Overlay::None,
        }
    }

    /// Ground-truth belief φ^GT.
    pub fn phi(&self) -> f64 {
        self.phi
    }

    /// Ground-truth adapted strategy z^GT.
    pub fn z(&self) -> [f64; 2] {
        self.z
    }

    /// The overlay applied at the last latent update.
    pub fn overlay(&self) -> Overlay {
        self.last_overlay
    }

    /// The slow cross-episode belief.
    pub fn slow_phi(&self) -> f64 {
        self.slow_phi
    }

    fn blend(&mut self) {
        let w = self.cfg.slow_belief_weight;
        self.phi = clamp_phi((1.0 - w) * self.phi_fast + w * self.slow_phi);
    }

    /// Start of an episode: the per-episode perception tally restarts.
    pub fn begin_episode(&mut self) {
        self.episode_y_sum = 0.0;
        self.episode_y_count = 0;
    }

    /// End of an episode: the slow belief moves toward the episode's mean perceived yield.
    pub fn end_episode(&mut self) {
        if self.episode_y_count > 0 {
            let mean_y = self.episode_y_sum / self.episode_y_count as f64;
            let r = self.cfg.slow_belief_rate;
            self.slow_phi = clamp_phi((1.0 - r) * self.slow_phi + r * mean_y);
            self.blend();
        }
    }

    /// One latent update from the geometry `prev → now` (ġ over Δt): perception and φ^GT
    /// (only while `interacting`), then z^GT toward the overlaid attractor.
    pub fn update<R: Rng + ?Sized>(
        &mut self,
        prev: &JointState,
        now: &JointState,
        dt: f64,
        interacting: bool,
        rng: &mut R,
    ) {
        let noise: f64 = rng.sample(StandardNormal);
        let xi = [rng.sample(StandardNormal), rng.sample(StandardNormal)];
        if interacting {
            let y = (self.proxy.observe(prev, now, dt) + self.cfg.perception_noise * noise).clamp(0.0, 1.0);
            self.phi_fast = clamp_phi(self.proxy.smooth(self.phi_fast, y));
            self.blend();
            self.episode_y_sum += y;
            self.episode_y_count += 1;
        }
        let h = entropy_bits(self.phi);
        if h < self.cfg.spike_entropy {
            self.low_entropy_run += 1;
        } else {
            self.low_entropy_run = 0;
        }
        if self.low_entropy_run >= self.cfg.spike_window {
            self.z = self.strategy.z_aggr;
            self.last_overlay = Overlay::Spike;
            return;
        }
        let base = self.strategy.target(self.phi);
        let w = self.cautious_weight(h);
        let target = [
            (1.0 - w) * base[0] + w * self.strategy.z_cons[0],
            (1.0 - w) * base[1] + w * self.strategy.z_cons[1],
        ];
        self.last_overlay = if w > 0.0 { Overlay::Cautious } else { Overlay::None };
        self.z = ou_step(self.z, target, self.strategy.alpha_ou, self.strategy.sigma_z, xi);
    }

    /// Weight of the cautious bias: 0 at the threshold, 1 at H = 1 bit (smoothstep).
    pub fn cautious_weight(&self, entropy: f64) -> f64 {
        if entropy <= self.cfg.cautious_entropy {
            0.0
        } else {
            smoothstep((entropy - self.cfg.cautious_entropy) / (1.0 - self.cfg.cautious_entropy))
        }
    }

    /// Samples a grid action from π_H(· | s, z^GT) with the robot's held action inside r̄;
    /// `table` is scratch space of length A.
    pub fn act<R: Rng + ?Sized>(
        &self,
        features: &FeatureModel,
        s: &JointState,
        robot_held: Control,
        table: &mut [Features],
        rng: &mut R,
    ) -> usize {
        features.table_into(s, robot_held, table);
        sample_action(table, &full_z(self.z, self.strategy.z_fixed), self.cfg.eta, rng)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn human(phi: f64) -> SimulatedHuman {
        let cfg = SimulatedHumanConfig {
            perception_noise: 0.0,
            slow_belief_weight: 0.0,
            ..Default::default()
        };
        SimulatedHuman::with_belief(&HumanModelConfig::default(), &cfg, phi)
    }

    /// The yield target of a robot holding its lane 10 m to the side (gap not closing).
    fn still_robot_yield() -> f64 {
        let m = HumanModelConfig::default();
        crate::human::latent::sigmoid(m.yield_k_gap * (10.0 - m.yield_gap0))
    }

    fn far_apart() -> JointState {
        let mut s = JointState::default();
        s.robot.y = 10.0;
        s.robot.x = 13.0;
        s
    }

    #[test]
    fn cautious_bias_starts_exactly_at_its_threshold() {
        let h = human(0.5);
        assert_eq!(h.cautious_weight(0.75), 0.0);
        assert!(h.cautious_weight(0.750_001) > 0.0);
        assert_eq!(h.cautious_weight(1.0), 1.0);
        assert!((h.cautious_weight(0.875) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn spike_fires_on_the_sixth_low_entropy_step_and_not_before() {
        // φ = 0.05 has H ≈ 0.286 < 0.70; outside the zone φ^GT stays put.
        let mut h = human(0.05);
        let s = far_apart();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for step in 1..=6 {
            h.update(&s, &s, 1.0, false, &mut rng);
            if step < 6 {
                assert_ne!(h.overlay(), Overlay::Spike, "step {step}");
            } else {
                assert_eq!(h.overlay(), Overlay::Spike);
                assert_eq!(h.z(), HumanModelConfig::default().z_aggr);
            }
        }
    }

    #[test]
    fn belief_moves_only_inside_the_interaction_zone() {
        let mut h = human(0.5);
        let s = far_apart();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        h.update(&s, &s, 1.0, false, &mut rng);
        assert_eq!(h.phi(), 0.5);
        h.update(&s, &s, 1.0, true, &mut rng);
        // Gap 10 m, not closing: y = σ(k_g·(10 − g₀)); φ = 0.75·0.5 + 0.25·y.
        let y = still_robot_yield();
        assert!((h.phi() - (0.375 + 0.25 * y)).abs() < 1e-12);
    }

    /// The default yield target is dominated by the closing rate (docs/model.md §7.1): a robot
    /// holding its position reads as yielding wherever it is, even merged; the fastest merge
    /// (≈ 0.72 m/s lateral) reads as assertive once the robot's centre is over the lane line.
    #[test]
    fn holding_reads_as_yielding_and_closing_fast_as_assertive() {
        let proxy = YieldProxy::from_config(&HumanModelConfig::default());
        let fastest = -1.5 * 0.5f64.sin();
        for gap in [0.0, 2.5, 5.0, 7.5, 10.0] {
            assert!(proxy.target(gap, 0.0, 13.0) > 0.7, "holding at {gap} m");
        }
        for gap in [0.0, 2.5, 4.9] {
            assert!(proxy.target(gap, fastest, 13.0) < 0.5, "closing fast at {gap} m");
        }
        assert!(
            proxy.target(8.0, fastest, 13.0) > 0.5,
            "closing fast, still in its own lane"
        );
    }

    #[test]
    fn its_own_belief_rate_overrides_the_modelled_one() {
        let cfg = SimulatedHumanConfig {
            perception_noise: 0.0,
            slow_belief_weight: 0.0,
            alpha_phi: Some(0.2),
            ..Default::default()
        };
        let mut h = SimulatedHuman::with_belief(&HumanModelConfig::default(), &cfg, 0.5);
        let s = far_apart();
        h.update(&s, &s, 1.0, true, &mut ChaCha8Rng::seed_from_u64(2));
        let y = still_robot_yield();
        assert!((h.phi() - (0.8 * 0.5 + 0.2 * y)).abs() < 1e-12, "{}", h.phi());
    }

    #[test]
    fn slow_memory_carries_the_belief_across_episodes() {
        let cfg = SimulatedHumanConfig {
            perception_noise: 0.0,
            slow_belief_rate: 0.5,
            slow_belief_weight: 0.5,
            ..Default::default()
        };
        let mut h = SimulatedHuman::with_belief(&HumanModelConfig::default(), &cfg, 0.5);
        let s = far_apart();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let y = still_robot_yield();
        h.begin_episode();
        h.update(&s, &s, 1.0, true, &mut rng);
        // Fast belief 0.375 + 0.25·y, slow belief still 0.5.
        assert!(
            (h.phi() - 0.5 * (0.375 + 0.25 * y + 0.5)).abs() < 1e-12,
            "{}",
            h.phi()
        );
        h.end_episode();
        // The slow belief moves halfway toward the episode's mean perceived yield.
        assert!(
            (h.slow_phi() - (0.25 + 0.5 * y)).abs() < 1e-12,
            "{}",
            h.slow_phi()
        );
    }

    #[test]
    fn the_slow_belief_blends_by_its_weight_and_moves_by_its_rate_toward_the_episodes_mean() {
        // Weight 0.25 and rate 0.3 (neither symmetric), α_φ = 0.25: two interacting steps
        // with different readings and one outside the zone, then a second episode whose
        // tally starts afresh, then one with no interacting step.
        let cfg = SimulatedHumanConfig {
            perception_noise: 0.0,
            slow_belief_rate: 0.3,
            slow_belief_weight: 0.25,
            ..Default::default()
        };
        let mut h = SimulatedHuman::with_belief(&HumanModelConfig::default(), &cfg, 0.5);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let m = HumanModelConfig::default();
        let at_gap = |g: f64| {
            let mut s = far_apart();
            s.robot.y = g;
            s
        };
        let reading = |g: f64| crate::human::latent::sigmoid(m.yield_k_gap * (g - m.yield_gap0));
        let (y1, y2) = (reading(10.0), reading(0.0));
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
        h.begin_episode();
        h.update(&at_gap(10.0), &at_gap(10.0), 1.0, true, &mut rng);
        h.update(&at_gap(0.0), &at_gap(0.0), 1.0, true, &mut rng);
        let fast = 0.75 * (0.75 * 0.5 + 0.25 * y1) + 0.25 * y2;
        assert!(close(h.phi(), 0.75 * fast + 0.25 * 0.5), "{}", h.phi());
        h.update(&at_gap(0.0), &at_gap(0.0), 1.0, false, &mut rng);
        assert!(
            close(h.phi(), 0.75 * fast + 0.25 * 0.5),
            "outside the zone nothing is heard"
        );
        h.end_episode();
        let slow = 0.7 * 0.5 + 0.3 * 0.5 * (y1 + y2);
        assert!(close(h.slow_phi(), slow), "{} against {slow}", h.slow_phi());
        assert!(
            close(h.phi(), 0.75 * fast + 0.25 * slow),
            "the blend follows the slow belief"
        );
        h.begin_episode();
        h.update(&at_gap(0.0), &at_gap(0.0), 1.0, true, &mut rng);
        h.end_episode();
        let slow2 = 0.7 * slow + 0.3 * y2;
        assert!(close(h.slow_phi(), slow2), "{} against {slow2}", h.slow_phi());
        h.begin_episode();
        h.update(&at_gap(0.0), &at_gap(0.0), 1.0, false, &mut rng);
        h.end_episode();
        assert!(
            close(h.slow_phi(), slow2),
            "an episode outside the zone leaves it"
        );
    }

    fn quiet(phi: f64) -> SimulatedHuman {
        let model = HumanModelConfig {
            sigma_z: 0.0,
            ..Default::default()
        };
        let cfg = SimulatedHumanConfig {
            perception_noise: 0.0,
            slow_belief_weight: 0.0,
            ..Default::default()
        };
        SimulatedHuman::with_belief(&model, &cfg, phi)
    }

    #[test]
    fn the_attractor_is_z_cons_at_one_bit_and_z_tgt_between_the_thresholds() {
        let m = HumanModelConfig::default();
        let s = far_apart();
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        // φ = 0.5, H = 1 bit: the cautious weight is 1, one OU step halves the way to z_cons.
        let mut h = quiet(0.5);
        let z0 = h.z();
        h.update(&s, &s, 1.0, false, &mut rng);
        assert_eq!(h.overlay(), Overlay::Cautious);
        let want = [
            z0[0] + 0.5 * (m.z_cons[0] - z0[0]),
            z0[1] + 0.5 * (m.z_cons[1] - z0[1]),
        ];
        assert!(
            (h.z()[0] - want[0]).abs() < 1e-12 && (h.z()[1] - want[1]).abs() < 1e-12,
            "{:?}",
            h.z()
        );
        // φ = 0.2, H ≈ 0.722: below the cautious threshold, above the spike's: neither overlay.
        let mut h = quiet(0.2);
        for _ in 0..10 {
            h.update(&s, &s, 1.0, false, &mut rng);
            assert_eq!(h.overlay(), Overlay::None);
        }
        let t = z_target(0.2, m.z_cons, m.z_aggr);
        assert!((h.z()[0] - t[0]).abs() < 1e-12 && (h.z()[1] - t[1]).abs() < 1e-12);
    }

    #[test]
    fn the_spike_ends_on_the_first_uncertain_step() {
        let m = HumanModelConfig::default();
        let s = far_apart();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut h = quiet(0.05);
        for _ in 0..6 {
            h.update(&s, &s, 1.0, false, &mut rng);
        }
        assert_eq!(h.overlay(), Overlay::Spike);
        // Inside the zone the still robot reads as yielding: φ = 0.75·0.05 + 0.25·y ≈ 0.27, H ≈ 0.85.
        h.update(&s, &s, 1.0, true, &mut rng);
        assert!(entropy_bits(h.phi()) > 0.75);
        assert_eq!(h.overlay(), Overlay::Cautious);
        assert_ne!(h.z(), m.z_aggr);
    }

    #[test]
    fn perception_and_strategy_noise_have_their_configured_spread() {
        let cfg = SimulatedHumanConfig {
            slow_belief_weight: 0.0,
            ..Default::default()
        };
        let m = HumanModelConfig::default();
        let mut s = JointState::default();
        s.robot.x = 13.0; // gap 0, not closing: y = σ(1) ≈ 0.73, far from the clip.
        let n = 4000;
        let (mut phi, mut z) = (Vec::new(), Vec::new());
        for seed in 0..n {
            let mut h = SimulatedHuman::with_belief(&m, &cfg, 0.2);
            h.update(&s, &s, 1.0, true, &mut ChaCha8Rng::seed_from_u64(seed));
            phi.push(h.phi());
            z.push(h.z()[0]);
        }
        let sd = |v: &[f64]| {
            let mu = v.iter().sum::<f64>() / v.len() as f64;
            (v.iter().map(|x| (x - mu).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
        };
        let want_phi = m.alpha_phi * cfg.perception_noise;
        assert!((sd(&phi) / want_phi - 1.0).abs() < 0.1, "sd φ {}", sd(&phi));
        assert!((sd(&z) / m.sigma_z - 1.0).abs() < 0.1, "sd z {}", sd(&z));
    }
}
