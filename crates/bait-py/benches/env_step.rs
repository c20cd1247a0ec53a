//! The bare Rust step of the environment behind `bait.gym.RepeatedMergeEnv` (human,
//! physics, filter update, reward), the baseline of the Python overhead measured by
//! `crates/bait-py/bench/step_overhead.py`.

// criterion_group! generates undocumented functions.
#![allow(missing_docs)]

use bait::sim::Control;
use bait::Config;
use bait_py::env::{MergeEnv, AGENT_STREAM_ID};
use criterion::{criterion_group, criterion_main, Criterion};

fn env_step(c: &mut Criterion) {
    let cfg = Config::default();
    let mut env = MergeEnv::new(&cfg, AGENT_STREAM_ID);
    env.reset(Some(0), false);
    let action = Control::new(0.05, 0.5);
    c.bench_function("env_step", |b| {
        b.iter(|| match env.step(action) {
            Ok(out) if !(out.truncated || out.collision) => out.reward,
            _ => {
                env.reset(None, false);
                0.0
            }
        })
    });
}

criterion_group!(benches, env_step);
criterion_main!(benches);
