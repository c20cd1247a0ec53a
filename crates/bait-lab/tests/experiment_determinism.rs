//! End-to-end behaviour of the experiment runner: same seed ⇒ byte-identical records and
//! summary for any thread count, the wall-clock timings apart (also through the planner's
//! parallel rollouts and scoring and the filter's parallel likelihoods), and a run killed
//! half-way resumes to exactly the uninterrupted result.

use bait::control::ControllerKind;
use bait::Config;
use bait_lab::experiment::{run_experiment, ExperimentError, Progress, RunPlan, MODEL_BUILD};
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

fn small_config() -> Config {
    let mut cfg = Config::default();
    cfg.experiment.trials = 4;
    cfg.experiment.episodes = 3;
    cfg.experiment.steps = 20;
    cfg.experiment.seed = 11;
    cfg
}

/// A fresh temporary folder, removed when the returned guard is dropped.
fn temp_dir(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("bait-test-{name}-"))
        .tempdir()
        .unwrap()
}

/// Runs the experiment into `out`; returns how many trials it took from their shards.
fn run(cfg: &Config, controllers: &[ControllerKind], out: &Path, threads: usize) -> usize {
    let plan = RunPlan {
        threads: Some(threads),
        ..RunPlan::new(controllers.iter().copied(), out)
    };
    let resumed = AtomicUsize::new(0);
    run_experiment(cfg, &plan, &|p| {
        if matches!(p, Progress::Resumed) {
            resumed.fetch_add(1, Ordering::Relaxed);
        }
    })
    .expect("experiment runs");
    resumed.into_inner()
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn records_are_byte_identical_for_one_and_two_threads() {
    let cfg = small_config();
    let kinds = [ControllerKind::ScriptedMerge];
    let tmp = temp_dir("threads");
    let (a, b) = (tmp.path().join("threads-1"), tmp.path().join("threads-2"));
    run(&cfg, &kinds, &a, 1);
    run(&cfg, &kinds, &b, 2);
    // Every output but the wall-clock timings (the files named `timing.*`).
    for f in ["episodes.csv", "steps.csv", "config.toml", "summary.json"] {
        assert_eq!(read(&a.join(f)), read(&b.join(f)), "{f} differs");
    }
    let timing: serde_json::Value = serde_json::from_slice(&read(&a.join("timing.json"))).unwrap();
    let step = &timing["controllers"]["scripted-merge"]["step_time_ms"];
    assert!(step["median"].as_f64().is_some_and(|ms| ms >= 0.0), "{timing}");
    let episodes = String::from_utf8(read(&a.join("episodes.csv"))).unwrap();
    assert_eq!(episodes.lines().count(), 1 + 4 * 3, "header + trials × episodes");
    // timing.csv joins steps.csv: the same key columns, row by row.
    let keys = |file: &str, header: &str| -> Vec<String> {
        let text = String::from_utf8(read(&a.join(file))).unwrap();
        let mut lines = text.lines();
        assert!(lines.next().unwrap().starts_with(header), "{file}");
        lines
            .map(|l| l.split(',').take(4).collect::<Vec<_>>().join(","))
            .collect()
    };
    let steps = keys("steps.csv", "controller,trial,episode,step,");
    let timed = keys("timing.csv", "controller,trial,episode,step,filter_ms,plan_ms");
    assert_eq!(timed.len(), 4 * 3 * 20);
    assert_eq!(timed, steps);
}

#[test]
fn planners_and_filters_give_the_same_bytes_on_their_parallel_and_sequential_paths() {
    // A small planner that takes its parallel rollout and scoring path (K ≥
    // parallel_min_samples) and a filter whose 650 particles are predicted in three runs of
    // whole ensembles (six of 50 particles, six, one), each run's likelihoods on the pool
    // while the next is drawn (N_φ·N_z ≥ parallel_min_particles), on one and on two threads,
    // against the sequential paths.
    let mut cfg = small_config();
    cfg.experiment.trials = 2;
    cfg.experiment.episodes = 2;
    cfg.experiment.steps = 12;
    cfg.planner.samples = 24;
    cfg.filter.n_phi = 13;
    cfg.filter.n_z = 50;
    let kinds = [ControllerKind::BaitAdapt, ControllerKind::Stackelberg];
    let tmp = temp_dir("parallel-plan");
    let mut parallel = cfg.clone();
    parallel.planner.parallel_min_samples = 1;
    parallel.filter.parallel_min_particles = 1;
    let mut sequential = cfg;
    sequential.planner.parallel_min_samples = 0;
    sequential.filter.parallel_min_particles = 0;
    let (p1, p2, s1) = (
        tmp.path().join("p1"),
        tmp.path().join("p2"),
        tmp.path().join("s1"),
    );
    run(&parallel, &kinds, &p1, 1);
    run(&parallel, &kinds, &p2, 2);
    run(&sequential, &kinds, &s1, 1);
    for kind in kinds {
        let p = Path::new(kind.name()).join("steps.csv");
        let reference = read(&p1.join(&p));
        assert_eq!(
            reference,
            read(&p2.join(&p)),
            "{}: 1 and 2 threads differ",
            p.display()
        );
        assert_eq!(
            reference,
            read(&s1.join(&p)),
            "{}: parallel and sequential differ",
            p.display()
        );
    }
}

#[test]
fn an_interrupted_run_resumes_to_the_same_bytes() {
    let cfg = small_config();
    let kinds = [ControllerKind::KeepLane, ControllerKind::ScriptedMerge];
    let tmp = temp_dir("resume");
    // The resumed run reuses its own folder, as a rerun after a kill does.
    let (full, resumed) = (tmp.path().join("full"), tmp.path().join("resumed"));
    assert_eq!(run(&cfg, &kinds, &full, 2), 0);
    assert_eq!(run(&cfg, &kinds, &resumed, 2), 0);
    // Simulate a kill half-way: the final files and half of the shards are gone, and a
    // half-written temp file is left behind.
    for kind in kinds {
        let dir = resumed.join(kind.name());
        for f in ["episodes.csv", "steps.csv", "timing.csv"] {
            std::fs::remove_file(dir.join(f)).unwrap();
        }
        for t in [1, 3] {
            std::fs::remove_file(dir.join("shards").join(format!("trial-{t:04}.json"))).unwrap();
        }
        std::fs::write(dir.join("shards").join("trial-0003.json.tmp"), b"{\"trunc").unwrap();
    }
    std::fs::remove_file(resumed.join("summary.json")).unwrap();
    // Every trial whose shard survived is taken from it, not run again.
    assert_eq!(
        run(&cfg, &kinds, &resumed, 1),
        kinds.len() * (cfg.experiment.trials - 2)
    );
    for kind in kinds {
        for f in ["episodes.csv", "steps.csv"] {
            let p = Path::new(kind.name()).join(f);
            assert_eq!(
                read(&full.join(&p)),
                read(&resumed.join(&p)),
                "{} differs",
                p.display()
            );
        }
    }
}

/// Runs one small trial of keep-lane into a fresh folder, lets `tamper` change the folder,
/// then runs again with the configuration `again` makes of the first: the second run's
/// result.
fn rerun(
    tag: &str,
    tamper: impl Fn(&Path),
    again: impl Fn(&mut bait::Config),
) -> Result<bait_lab::experiment::Experiment, ExperimentError> {
    let mut cfg = small_config();
    cfg.experiment.trials = 1;
    cfg.experiment.episodes = 1;
    let tmp = temp_dir(tag);
    let out = tmp.path().join("out");
    run(&cfg, &[ControllerKind::KeepLane], &out, 1);
    tamper(&out);
    again(&mut cfg);
    let plan = RunPlan {
        threads: Some(1),
        ..RunPlan::new([ControllerKind::KeepLane], &out)
    };
    run_experiment(&cfg, &plan, &|_| {})
}

/// [`rerun`] with another seed: the error that second run returns.
fn rerun_with_another_seed(tag: &str, tamper: impl Fn(&Path)) -> String {
    rerun(tag, tamper, |cfg| cfg.experiment.seed += 1)
        .unwrap_err()
        .to_string()
}

#[test]
fn a_folder_with_another_configuration_is_refused() {
    let err = rerun_with_another_seed("mismatch", |_| {});
    assert!(err.contains("different configuration"), "{err}");
    // An unreadable configuration is another configuration.
    let err = rerun_with_another_seed("unreadable", |out| {
        std::fs::write(out.join("config.toml"), b"\xff\xfe").unwrap()
    });
    assert!(err.contains("different configuration"), "{err}");
    // So is one that never ends: it is read no further than this configuration's length
    // (read whole, /dev/zero would take all the memory).
    #[cfg(unix)]
    {
        let err = rerun_with_another_seed("devzero", |out| {
            std::fs::remove_file(out.join("config.toml")).unwrap();
            std::os::unix::fs::symlink("/dev/zero", out.join("config.toml")).unwrap();
        });
        assert!(err.contains("different configuration"), "{err}");
    }
}

/// [`rerun`] of the same configuration after `tamper` rewrote the folder's `config.toml`:
/// the error that second run returns, if any.
fn rerun_with_config_text(tag: &str, tamper: impl Fn(&str) -> String) -> Option<ExperimentError> {
    let rewrite = |out: &Path| {
        let path = out.join("config.toml");
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::write(&path, tamper(&text)).unwrap();
    };
    rerun(tag, rewrite, |_| {}).err()
}

#[test]
fn a_run_of_another_model_build_is_refused_naming_both_builds() {
    // Once a run resumed after the model's code changed took the old build's trial shards
    // for the new build's. The folder's claim names the build; the file still loads.
    let build_line = |text: &str| {
        text.lines()
            .find(|l| l.starts_with("# model build: "))
            .map(str::to_string)
    };
    let this = format!("# model build: {MODEL_BUILD} ");
    let held = rerun_with_config_text("same-build", |text| {
        assert!(build_line(text).unwrap().starts_with(&this), "{text}");
        assert_eq!(Config::from_toml_str(text).unwrap().experiment.trials, 1);
        text.to_string()
    });
    assert!(held.is_none(), "{held:?}");
    let other = rerun_with_config_text("other-build", |text| {
        text.replace(&this, "# model build: 0123456789abcdef ")
    });
    match other {
        Some(ExperimentError::BuildMismatch {
            held,
            this,
            configuration,
            ..
        }) => {
            assert_eq!(
                (held.as_str(), this, configuration),
                ("0123456789abcdef", MODEL_BUILD, "this configuration")
            );
        }
        e => panic!("{e:?}"),
    }
    // A folder written before builds were named holds an unnamed build.
    let unnamed = rerun_with_config_text("unnamed-build", |text| {
        text.lines()
            .filter(|l| !l.starts_with("# model build: "))
            .map(|l| format!("{l}\n"))
            .collect()
    });
    match unnamed {
        Some(e @ ExperimentError::BuildMismatch { .. }) => {
            assert!(e.to_string().contains("model build unnamed"), "{e}");
            assert!(e.is_folder_refusal());
        }
        e => panic!("{e:?}"),
    }
    // Another build of another configuration says both.
    let both = rerun_with_config_text("other-build-and-config", |text| {
        text.replace(&this, "# model build: 0123456789abcdef ")
            .replace("trials = 1", "trials = 2")
    });
    match both {
        Some(
            e @ ExperimentError::BuildMismatch {
                configuration: "another configuration",
                ..
            },
        ) => {
            assert!(
                e.to_string()
                    .contains("holds a run of another configuration made by another build"),
                "{e}"
            );
        }
        e => panic!("{e:?}"),
    }
    // This build with another configuration is another configuration; so is a file with two
    // build lines, which no run writes.
    let config = rerun_with_config_text("this-build-other-config", |text| {
        text.replace("trials = 1", "trials = 2")
    });
    assert!(
        matches!(config, Some(ExperimentError::ConfigMismatch(_))),
        "{config:?}"
    );
    let twice = rerun_with_config_text("two-build-lines", |text| {
        text.replace(&this, &format!("# model build: 0123456789abcdef \n{this}"))
    });
    assert!(
        matches!(twice, Some(ExperimentError::ConfigMismatch(_))),
        "{twice:?}"
    );
}

#[test]
#[cfg(unix)]
fn a_shard_that_never_ends_is_read_no_further_than_a_shard_can_be() {
    // A shard linked to /dev/zero is no shard (read whole, it would take all the memory,
    // both to claim the folder and to resume the trial): its trial is run again, and the
    // link is not replaced by the result, which is an error naming it.
    let cfg = small_config();
    let tmp = temp_dir("endless-shard");
    let out = tmp.path().join("out");
    run(&cfg, &[ControllerKind::KeepLane], &out, 1);
    let shard = out.join("shards").join("trial-0002.json");
    std::fs::remove_file(&shard).unwrap();
    std::os::unix::fs::symlink("/dev/zero", &shard).unwrap();
    let plan = RunPlan {
        threads: Some(1),
        ..RunPlan::new([ControllerKind::KeepLane], &out)
    };
    let err = run_experiment(&cfg, &plan, &|_| {}).unwrap_err().to_string();
    assert!(
        err.contains(&shard.display().to_string()) && err.contains("not a regular file"),
        "{err}"
    );
}

#[test]
fn shards_without_their_configuration_are_refused() {
    // Once the shards of the old seed were reused as the new seed's results.
    let err = rerun_with_another_seed("unclaimed", |out| {
        std::fs::remove_file(out.join("config.toml")).unwrap()
    });
    assert!(err.contains("no config.toml"), "{err}");
}

#[test]
fn an_edited_shard_is_run_again() {
    let cfg = small_config();
    let kinds = [ControllerKind::ScriptedMerge];
    let tmp = temp_dir("edited");
    let (full, edited) = (tmp.path().join("full"), tmp.path().join("edited"));
    run(&cfg, &kinds, &full, 1);
    run(&cfg, &kinds, &edited, 1);
    // One controller: its records and shards sit in the folder itself.
    let shard = |t: usize| edited.join("shards").join(format!("trial-{t:04}.json"));
    let edit = |t: usize, f: &dyn Fn(&mut serde_json::Value)| {
        let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(shard(t)).unwrap()).unwrap();
        f(&mut v);
        std::fs::write(shard(t), serde_json::to_vec(&v).unwrap()).unwrap();
    };
    // A lane progress no trial can make, an episode dropped, and step rows dropped: each once
    // passed as a finished trial.
    edit(0, &|v| {
        v["episodes"][0]["lane_progress"] = serde_json::json!(1e308)
    });
    edit(1, &|v| {
        v["episodes"].as_array_mut().unwrap().pop();
    });
    edit(2, &|v| {
        v["steps"].as_array_mut().unwrap().truncate(3);
    });
    run(&cfg, &kinds, &edited, 1);
    for f in ["episodes.csv", "steps.csv"] {
        assert_eq!(read(&full.join(f)), read(&edited.join(f)), "{f} differs");
    }
    // A step row's position near the largest float (its figure's axis overflowed and the run
    // panicked), one beyond any session's reach, a b_y beyond what the statistics sum, and a row of another trial: each once
    // passed into the records.
    edit(3, &|v| v["steps"][4]["robot_x"] = serde_json::json!(8.7e307));
    edit(0, &|v| v["steps"][7]["human_y"] = serde_json::json!(2e9));
    edit(1, &|v| v["steps"][2]["b_y"] = serde_json::json!(1e200));
    edit(2, &|v| v["steps"][9]["trial"] = serde_json::json!(3));
    run(&cfg, &kinds, &edited, 1);
    for f in ["episodes.csv", "steps.csv"] {
        assert_eq!(read(&full.join(f)), read(&edited.join(f)), "{f} differs");
    }
}

#[test]
fn a_folder_of_other_controllers_is_refused_and_the_same_run_resumes() {
    // Shard names carry only the trial: a run of keep-lane once overwrote bait-adapt's
    // shards in the same folder and exited as if nothing happened.
    let mut cfg = small_config();
    cfg.experiment.trials = 2;
    cfg.experiment.episodes = 1;
    cfg.experiment.steps = 6;
    let tmp = temp_dir("controllers");
    let attempt = |kinds: &[ControllerKind], out: &Path| {
        let plan = RunPlan {
            threads: Some(1),
            ..RunPlan::new(kinds.iter().copied(), out.to_path_buf())
        };
        let resumed = AtomicUsize::new(0);
        run_experiment(&cfg, &plan, &|p| {
            if matches!(p, Progress::Resumed) {
                resumed.fetch_add(1, Ordering::Relaxed);
            }
        })
        .map(|_| resumed.into_inner())
        .map_err(|e| e.to_string())
    };
    let (keep, merge) = (ControllerKind::KeepLane, ControllerKind::ScriptedMerge);

    // One controller: its shards sit in the folder itself.
    let single = tmp.path().join("single");
    run(&cfg, &[keep], &single, 1);
    let before = read(&single.join("shards").join("trial-0000.json"));
    for other in [&[merge][..], &[keep, merge]] {
        let err = attempt(other, &single).unwrap_err();
        assert!(
            err.contains("holds a run of keep-lane (this run: ") && err.contains("choose another --out"),
            "{err}"
        );
    }
    assert_eq!(read(&single.join("shards").join("trial-0000.json")), before);
    assert!(!single.join(merge.name()).exists());
    std::fs::remove_file(single.join("shards").join("trial-0001.json")).unwrap();
    assert_eq!(attempt(&[keep], &single), Ok(1), "the same run resumes");

    // Several controllers (as `bait reproduce`): one sub-folder each.
    let several = tmp.path().join("several");
    run(&cfg, &[keep, merge], &several, 1);
    for other in [&[keep][..], &[merge], &[merge, ControllerKind::BaitTrust]] {
        let err = attempt(other, &several).unwrap_err();
        assert!(
            err.contains("holds a run of keep-lane, scripted-merge (this run: "),
            "{err}"
        );
    }
    assert!(!several.join("shards").exists());
    std::fs::remove_file(several.join(keep.name()).join("shards").join("trial-0001.json")).unwrap();
    assert_eq!(attempt(&[keep, merge], &several), Ok(3), "the same run resumes");
}
