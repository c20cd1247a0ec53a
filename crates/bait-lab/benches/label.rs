//! Benchmark of the pseudo-label optimisation (eq. pseudo_label).
//!
//! `cargo bench -p bait-lab --bench label` reports criterion's estimate for one 20 × 75-step
//! sequence, then labels a whole 30 × 20 × 75 run (30 sequences, rayon over sequences, one
//! per core) once and prints its wall time. The sequences come from `scripted-merge` trials
//! against the simulated human (fast to generate, with merges, yields and blocks in them).

use bait::config::Config;
use bait::control::ControllerKind;
use bait_lab::label::{label_steps, HumanModel, LabelConfig};
use bait_lab::records::StepRecord;
use bait_lab::runner::run_trial;
use criterion::Criterion;
use rayon::prelude::*;
use std::hint::black_box;
use std::time::Instant;

fn trials(cfg: &Config, n: usize) -> Vec<StepRecord> {
    (0..n)
        .into_par_iter()
        .flat_map_iter(|t| {
            run_trial(cfg, ControllerKind::ScriptedMerge, t)
                .expect("the default configuration runs")
                .steps
        })
        .collect()
}

fn main() {
    let cfg = Config::default();
    let model = HumanModel::from_config(&cfg);
    let label_cfg = LabelConfig::default();
    let one = trials(&cfg, 1);
    let mut c = Criterion::default().sample_size(10).configure_from_args();
    c.bench_function("label one 20x75 sequence", |b| {
        b.iter(|| black_box(label_steps(&one, &model, &label_cfg)))
    });
    c.final_summary();

    let run = trials(&cfg, 30);
    let started = Instant::now();
    let labels = label_steps(&run, &model, &label_cfg);
    let seconds = started.elapsed().as_secs_f64();
    let converged = labels.reports().filter(|r| r.converged).count();
    println!(
        "30 x 20 x 75 run: {} sequences ({converged} converged) labelled in {seconds:.1} s on {} threads",
        labels.sequences.len(),
        rayon::current_num_threads()
    );
}
