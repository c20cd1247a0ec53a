//! The optimised rollouts (shared first step, prepared grid controls, each robot action prepared
//! once with the branch-free tan and atan, the grid's human cars
//! advanced side by side with the branch-free sine and cosine, boxed collision test with its
//! early exit, vectorised branch-free exponentials, `pulp` dispatch) against a
//! straightforward reference written from the textbook formulas: per action the joint
//! physics step (library `sin`, `cos`, `tan`, `atan`), the separating-axis overlap test and
//! the five features of SPEC §2 with the library `exp`, the expected action
//! Σ_a a·exp(−η zᵀr̄_a) / Σ_a exp(−η zᵀr̄_a) without any shift, then the physics step, I_int
//! with the library `hypot` and the latent step. Agreement to 1e-12 relative on random
//! starts, posteriors and sequences (states, human actions, φ̂, b_y; I_int equal).

use bait::config::Config;
use bait::filter::Posterior;
use bait::plan::{HumanPredictor, Latent, Rollouts, Surrogate, SurrogateState};
use bait::sim::{Control, JointState, VehicleParams, VehicleState};
use proptest::prelude::*;

/// One kinematic-bicycle step of SPEC §1 with the library's trigonometry.
fn reference_car(p: &VehicleParams, s: VehicleState, c: Control, dt: f64) -> VehicleState {
    let c = p.clip(c);
    let beta = (0.5 * c.steer.tan()).atan();
    let v = (s.v + (c.accel - p.friction) * dt).clamp(p.v_min, p.v_max);
    let theta = s.theta + ((s.v + v) / (0.5 * p.length)) * beta.sin() * dt / 2.0;
    let dir = 0.5 * (s.theta + theta) + beta;
    let dist = 0.5 * (s.v + v) * dt;
    VehicleState {
        x: s.x + dist * dir.cos(),
        y: s.y + dist * dir.sin(),
        theta,
        v,
    }
}

/// The joint physics step (both cars, `substeps` equal steps) with the library's trigonometry.
fn reference_propagate(sur: &Surrogate, s: &JointState, a_r: Control, a_h: Control) -> JointState {
    let w = sur.world();
    let h = w.dt / w.substeps as f64;
    let (mut robot, mut human) = (s.robot, s.human);
    for _ in 0..w.substeps {
        robot = reference_car(&w.robot, robot, a_r, h);
        human = reference_car(&w.human, human, a_h, h);
    }
    JointState { robot, human }
}

/// Footprint overlap by the separating axis theorem with the library's trigonometry.
fn reference_collides(sur: &Surrogate, s: &JointState) -> bool {
    let w = sur.world();
    let cars = [
        (s.robot, w.robot.length, w.robot.width),
        (s.human, w.human.length, w.human.width),
    ];
    let axes = |c: &VehicleState| [(c.theta.cos(), c.theta.sin()), (-c.theta.sin(), c.theta.cos())];
    let radius = |(c, l, wd): &(VehicleState, f64, f64), ax: (f64, f64)| {
        let [u, v] = axes(c);
        0.5 * l * (u.0 * ax.0 + u.1 * ax.1).abs() + 0.5 * wd * (v.0 * ax.0 + v.1 * ax.1).abs()
    };
    let d = (s.human.x - s.robot.x, s.human.y - s.robot.y);
    axes(&s.robot)
        .into_iter()
        .chain(axes(&s.human))
        .all(|ax| (d.0 * ax.0 + d.1 * ax.1).abs() < radius(&cars[0], ax) + radius(&cars[1], ax))
}

/// r̄(s, a_R, a_H) by the formulas of SPEC §2, one action at a time.
fn reference_features(
    cfg: &Config,
    sur: &Surrogate,
    s: &JointState,
    held: Control,
    a_h: Control,
) -> [f64; 5] {
    let w = sur.world();
    let h = &cfg.human;
    let next = reference_propagate(sur, s, held, a_h);
    let progress = -(next.human.x - s.human.x) / (w.human.v_max * w.dt);
    let lateral = (next.robot.y - next.human.y).abs();
    let gap = ((next.robot.x - next.human.x).abs() - 0.5 * (w.robot.length + w.human.length)).max(0.0);
    let safety = if reference_collides(sur, &next) {
        1.0 + h.safety_collision
    } else if lateral < 0.5 * (w.robot.width + w.human.width) + h.safety_lateral_margin {
        (-gap / h.safety_length).exp() + h.safety_collision * (1.0 - gap / h.safety_min_gap).max(0.0)
    } else {
        h.safety_far_weight * (-gap / h.safety_far_length).exp()
    };
    let lane = ((next.human.y - w.road.human_lane_y) / (0.5 * w.road.lane_width)).powi(2);
    let heading = (next.human.theta / h.heading_scale).powi(2);
    let steering = (a_h.steer / w.human.steer_max).powi(2);
    [progress, safety, lane, heading, steering]
}

/// One step of a reference rollout.
struct ReferenceStep {
    state: JointState,
    human: Control,
    phi: f64,
    b_y: f64,
    interacting: bool,
}

/// One reference rollout: the states s^{t+1}, predicted human actions and latents.
fn reference_rollout(
    cfg: &Config,
    sur: &Surrogate,
    start: &SurrogateState,
    actions: &[Control],
) -> Vec<ReferenceStep> {
    let eta = cfg.human.eta;
    let mut s = *start;
    let mut out = Vec::new();
    for &a in actions {
        let a_r = sur.world().robot.clip(a);
        let (mut norm, mut steer, mut accel) = (0.0, 0.0, 0.0);
        for &a_h in sur.features().actions() {
            let r = reference_features(cfg, sur, &s.state, s.held, a_h);
            let weight = (-eta * r.iter().zip(&s.z).map(|(f, z)| f * z).sum::<f64>()).exp();
            norm += weight;
            steer += weight * a_h.steer;
            accel += weight * a_h.accel;
        }
        let human = Control::new(steer / norm, accel / norm);
        let after = reference_propagate(sur, &s.state, a_r, human);
        // I_int with the library's hypot.
        let d = (after.robot.x - after.human.x).hypot(after.robot.y - after.human.y);
        let interacting = d < sur.world().d_interact && after.robot.x > after.human.x;
        let Latent { phi, phi_var, b_y, z } = sur.latent_step(&s, &after, interacting);
        out.push(ReferenceStep {
            state: after,
            human,
            phi,
            b_y,
            interacting,
        });
        s = SurrogateState {
            state: after,
            held: a_r,
            phi,
            z,
            b_y,
            phi_var,
        };
    }
    out
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs()).max(1.0)
}

fn car() -> impl Strategy<Value = VehicleState> {
    (-5.0f64..25.0, -1.0f64..11.0, -0.3f64..0.3, 0.0f64..1.75).prop_map(|(x, y, theta, v)| VehicleState {
        x,
        y,
        theta,
        v,
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn optimised_rollouts_match_the_reference(
        robot in car(),
        human in car(),
        held in (-0.5f64..0.5, -0.5f64..0.5),
        phi in 0.01f64..0.99,
        z in (0.0f64..2.0, 0.0f64..2.0),
        b_y in 0.0f64..1.0,
        phi_var in 0.0f64..0.1,
        seq in prop::collection::vec((-0.7f64..0.7, -0.7f64..0.7), 24),
        // The paper's step, and steps of other lengths and substeps, so that every Δt in the
        // physics and the features is exercised. The paper's step is pinned to 1e-12; the
        // others to 1e-9, since their up to 18 substeps compound the branch-free sine's and
        // cosine's last-bit differences (up to 4e-12 seen), while a Δt left out is off by far
        // more than either.
        (dt, substeps, rel) in prop_oneof![Just((1.0, 1, 1e-12)), Just((0.5, 2, 1e-9)), Just((2.0, 3, 1e-9))],
    ) {
        let mut cfg = Config::default();
        cfg.world.dt = dt;
        cfg.world.sim_substeps = substeps;
        let sur = Surrogate::new(&cfg.world, &cfg.human, &cfg.filter, &cfg.planner, HumanPredictor::ExpectedBoltzmann { eta: cfg.human.eta });
        let posterior = Posterior { phi, z: [z.0, z.1, 1.0, 1.0, 0.1], b_y, phi_var };
        let start = sur.start(&JointState { robot, human }, Control::new(held.0, held.1), &posterior);
        let (k, h) = (4, 6);
        let mut ro = Rollouts::new(k, h);
        for (a, &(d, u)) in ro.actions.iter_mut().zip(&seq) {
            *a = Control::new(d, u);
        }
        let sequences: Vec<Vec<Control>> = (0..k).map(|i| ro.sequence(i).to_vec()).collect();
        let mut table = bait::human::features::FeatureTable::new(sur.features().n_actions());
        ro.run(&start, &sur, &mut table);
        let mut par = Rollouts::new(k, h);
        par.actions.clone_from(&sequences.concat());
        par.run_parallel(&start, &sur, &mut bait::plan::WorkerTables::new(sur.features().n_actions()));
        prop_assert_eq!(&ro, &par);
        for (i, seq) in sequences.iter().enumerate() {
            for (t, want) in reference_rollout(&cfg, &sur, &start, seq).into_iter().enumerate() {
                let (state, human) = (want.state, want.human);
                let j = ro.idx(i, t);
                let got = ro.states[j];
                prop_assert_eq!(ro.interacting[j], want.interacting, "rollout {} step {}", i, t);
                for (g, w) in [
                    (got.robot.x, state.robot.x),
                    (got.robot.y, state.robot.y),
                    (got.robot.theta, state.robot.theta),
                    (got.robot.v, state.robot.v),
                    (got.human.x, state.human.x),
                    (got.human.y, state.human.y),
                    (got.human.theta, state.human.theta),
                    (got.human.v, state.human.v),
                    (ro.human_actions[j].steer, human.steer),
                    (ro.human_actions[j].accel, human.accel),
                    (ro.phi[j], want.phi),
                    (ro.b_y[j], want.b_y),
                ] {
                    prop_assert!(close(g, w, rel), "rollout {i} step {t}: {g} vs {w}");
                }
            }
        }
    }
}
