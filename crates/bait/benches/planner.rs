//! One belief-aware MPPI plan call (BAIT, β = 1, H = 5) at K ∈ {100, 1 000, 10 000} from the
//! start of an episode, warm-started as in closed loop.

// criterion's macros generate undocumented public functions.
#![allow(missing_docs)]

use bait::filter::Posterior;
use bait::human::latent::z_target;
use bait::human::policy::full_z;
use bait::plan::{BeliefTerm, HumanPredictor, Planner};
use bait::rng::{stream, Purpose};
use bait::sim::Control;
use bait::Config;
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use std::hint::black_box;

fn plan_call(c: &mut Criterion) {
    let mut group = c.benchmark_group("plan");
    for k in [100usize, 1_000, 10_000] {
        let mut cfg = Config::default();
        cfg.planner.samples = k;
        let h = &cfg.human;
        let posterior = Posterior {
            phi: 0.5,
            z: full_z(z_target(0.5, h.z_cons, h.z_aggr), h.z_fixed),
            b_y: 0.5,
            phi_var: 0.0,
        };
        let mut planner = Planner::new(
            &cfg.planner,
            &cfg.world,
            &cfg.human,
            &cfg.filter,
            HumanPredictor::ExpectedBoltzmann { eta: cfg.human.eta },
            BeliefTerm::arbitrated(&cfg.planner, 1.0),
        );
        let state = planner.surrogate.world().reset();
        let mut rng = stream(0, 0, 0, Purpose::Controller);
        group.sample_size(if k >= 10_000 { 20 } else { 50 });
        group.bench_with_input(BenchmarkId::new("K", k), &k, |b, _| {
            b.iter(|| black_box(planner.plan(black_box(&state), Control::default(), &posterior, &mut rng)))
        });
    }
    group.finish();
}

criterion_group!(benches, plan_call);
criterion_main!(benches);
