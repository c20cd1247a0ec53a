//! One whole BAIT control step at the paper's sizes (N_φ = 20, N_z = 50, K = 100, H = 5):
//! the filter hears a transition and `bait-adapt` plans on the new posterior. The state comes
//! from 20 steps of a real episode against the simulated human, so the particles and the warm
//! start are as in closed loop. Also scaled in K and in N_φ·N_z.

// criterion's macros generate undocumented public functions.
#![allow(missing_docs)]

use bait::control::{ControllerKind, Observation};
use bait::filter::HierarchicalFilter;
use bait::human::{FeatureModel, SimulatedHuman, N_FEATURES};
use bait::rng::{stream, Purpose};
use bait::sim::Transition;
use bait::sim::{Control, World};
use bait::Config;
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use std::hint::black_box;

fn whole_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("step");
    for (k, n_phi, n_z) in [(100usize, 20usize, 50usize), (1_000, 20, 50), (100, 40, 100)] {
        let mut cfg = Config::default();
        cfg.planner.samples = k;
        cfg.filter.n_phi = n_phi;
        cfg.filter.n_z = n_z;
        let world = World::new(&cfg.world);
        let features = FeatureModel::new(&world, &cfg.human);
        let mut human_rng = stream(0, 0, 1, Purpose::Human);
        let mut filter_rng = stream(0, 0, 1, Purpose::Filter);
        let mut human = SimulatedHuman::with_belief(&cfg.human, &cfg.simulated_human, 0.5);
        let mut filter = HierarchicalFilter::new(&cfg.filter, &cfg.human, features.clone(), &mut filter_rng);
        let mut controller = ControllerKind::BaitAdapt.build(&cfg, stream(0, 0, 1, Purpose::Controller));
        let mut table = vec![[0.0; N_FEATURES]; features.n_actions()];
        let (mut s, mut prev) = (world.reset(), Control::default());
        let mut s_prev = s;
        let mut last = None;
        for step in 0..20 {
            let interacting = world.interacting(&s);
            human.update(&s_prev, &s, world.dt, interacting, &mut human_rng);
            let a_h = human.act(&features, &s, prev, &mut table, &mut human_rng);
            let posterior = filter.posterior();
            let obs = Observation {
                episode: 0,
                step,
                state: &s,
                robot_prev: prev,
                posterior: &posterior,
                interacting,
            };
            let a_r = controller.act(&obs);
            let next = world.step(&s, a_r, features.actions()[a_h]).state;
            let tr = Transition {
                from: s,
                robot_held: prev,
                robot_action: a_r,
                human_action: a_h,
                to: next,
            };
            filter
                .update(&tr, world.interacting(&next), &mut filter_rng)
                .expect("finite states");
            last = Some(tr);
            s_prev = s;
            s = next;
            prev = a_r;
        }
        let tr = last.expect("20 steps played");
        group.sample_size(if k >= 1_000 { 20 } else { 50 });
        let id = format!("K{k}-particles{}", n_phi * n_z);
        group.bench_with_input(BenchmarkId::from_parameter(id), &k, |b, _| {
            b.iter(|| {
                filter
                    .update(black_box(&tr), true, &mut filter_rng)
                    .expect("finite states");
                let posterior = filter.posterior();
                let obs = Observation {
                    episode: 0,
                    step: 20,
                    state: &s,
                    robot_prev: prev,
                    posterior: &posterior,
                    interacting: true,
                };
                black_box(controller.act(&obs))
            })
        });
    }
    group.finish();
}

criterion_group!(benches, whole_step);
criterion_main!(benches);
