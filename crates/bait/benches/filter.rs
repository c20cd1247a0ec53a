//! Benchmark of one `HierarchicalFilter::update` at the paper's sizes (N_φ = 20, N_z = 50,
//! W = 5, A = 15) and at 100 × 100 particles (the likelihoods on the rayon pool, as
//! configured by default, and on the calling thread alone), on a mid-merge state with a full
//! window.
//!
//! `cargo bench -p bait --bench filter` reports criterion's estimates and then, from a plain
//! timing loop of 20 000 updates at the paper's sizes, the median, p99 and max of a single
//! update (that loop runs unless a name filter leaves out `filter_update_percentiles`).

use bait::config::{HumanModelConfig, WorldConfig};
use bait::filter::{FilterConfig, HierarchicalFilter};
use bait::human::FeatureModel;
use bait::sim::Transition;
use bait::sim::{Control, JointState, VehicleState, World};
use criterion::Criterion;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;
use std::time::Instant;

/// A filter of N_φ × N_z particles with a full window and a transition in the middle of a
/// merge (robot 8 m ahead, half-way across, closing the lateral gap), inside the interaction
/// zone.
fn setup(
    n_phi: usize,
    n_z: usize,
    parallel_min_particles: usize,
) -> (HierarchicalFilter, Transition, ChaCha8Rng) {
    let world = World::new(&WorldConfig::default());
    let human = HumanModelConfig::default();
    let features = FeatureModel::new(&world, &human);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let cfg = FilterConfig {
        n_phi,
        n_z,
        parallel_min_particles,
        ..FilterConfig::default()
    };
    assert_eq!((cfg.window, features.n_actions()), (5, 15));
    let mut filter = HierarchicalFilter::new(&cfg, &human, features.clone(), &mut rng);
    let from = JointState {
        robot: VehicleState {
            x: 18.0,
            y: 5.0,
            theta: -0.12,
            v: 1.5,
        },
        human: VehicleState {
            x: 10.0,
            y: 0.2,
            theta: 0.01,
            v: 1.6,
        },
    };
    let held = Control::new(-0.2, 0.0);
    let robot = Control::new(-0.15, 0.0);
    let mut tr = Transition {
        from,
        robot_held: held,
        robot_action: robot,
        human_action: 0,
        to: from,
    };
    for a in [8, 7, 10, 4, 7] {
        tr.human_action = a;
        tr.to = world.propagate(&from, robot, features.actions()[a]);
        filter
            .update(&tr, world.interacting(&tr.to), &mut rng)
            .expect("valid transition");
    }
    (filter, tr, rng)
}

fn bench_update(c: &mut Criterion) {
    let parallel = FilterConfig::default().parallel_min_particles;
    for (name, n_phi, n_z, parallel_min) in [
        ("filter_update_paper_sizes", 20, 50, parallel),
        ("filter_update_100x100", 100, 100, parallel),
        ("filter_update_100x100_one_thread", 100, 100, 0),
    ] {
        let (mut filter, tr, mut rng) = setup(n_phi, n_z, parallel_min);
        c.bench_function(name, |b| {
            b.iter(|| {
                filter
                    .update(black_box(&tr), black_box(true), &mut rng)
                    .expect("valid")
            })
        });
    }
}

/// The name a criterion filter selects the plain timing loop by.
const PERCENTILES: &str = "filter_update_percentiles";

/// Median / p99 / max of single updates from a plain timing loop.
fn percentiles() {
    let (mut filter, tr, mut rng) = setup(20, 50, 0);
    for _ in 0..500 {
        filter.update(&tr, true, &mut rng).expect("valid");
    }
    let n = 20_000;
    let mut t = Vec::with_capacity(n);
    for _ in 0..n {
        let start = Instant::now();
        filter.update(black_box(&tr), true, &mut rng).expect("valid");
        t.push(start.elapsed().as_secs_f64() * 1e6);
    }
    t.sort_by(f64::total_cmp);
    let q = |p: f64| t[((p * n as f64) as usize).min(n - 1)];
    println!(
        "filter update (N_φ = 20, N_z = 50, W = 5, A = 15), {n} single updates: \
         median {:.1} µs, p90 {:.1} µs, p99 {:.1} µs, max {:.1} µs",
        q(0.5),
        q(0.9),
        q(0.99),
        t[n - 1]
    );
}

fn main() {
    let mut c = Criterion::default().configure_from_args();
    bench_update(&mut c);
    c.final_summary();
    // Only when benchmarking for real (`cargo bench` passes `--bench`), not in `--test` mode,
    // and unless a name filter leaves it out (`cargo bench --bench filter -- 100x100`).
    let args: Vec<String> = std::env::args().skip(1).collect();
    let filters: Vec<&String> = args.iter().filter(|a| !a.starts_with('-')).collect();
    let wanted = filters.is_empty() || filters.iter().any(|f| PERCENTILES.contains(f.as_str()));
    if args.iter().any(|a| a == "--bench") && wanted {
        percentiles();
    }
}
