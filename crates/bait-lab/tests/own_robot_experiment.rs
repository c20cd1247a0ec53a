//! A robot of one's own in the batch experiment: it runs beside the built-in controllers
//! through the same jobs, shards, records and summary, against the same simulated subjects;
//! its records are the same for any thread count and for a resumed run; and a name or stream
//! id that the records, folders or random streams could not tell apart is refused. Humans of
//! one's own take the simulated subjects' place for every robot, and claim the folder.

use bait::control::{Controller, ControllerKind};
use bait::human::{HumanAgent, HumanView};
use bait::rng::StreamRng;
use bait::Config;
use bait_lab::experiment::{
    run_experiment, Contender, ControllerRun, ExperimentError, OwnRobot, OwnSubjects, Progress, RunPlan,
    Subjects,
};
use bait_lab::runner::{controller_stream, run_trial_against_subject, Robot};
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

/// The scripted merger of the built-in controllers under another name and stream id: a
/// robot that is not one of the built-in ones as far as the experiment can tell.
struct Renamed {
    name: &'static str,
    stream_id: u64,
}

impl OwnRobot for Renamed {
    fn name(&self) -> &str {
        self.name
    }

    fn stream_id(&self) -> u64 {
        self.stream_id
    }

    fn build(&self, cfg: &Config, rng: StreamRng) -> Box<dyn Controller + Sync> {
        ControllerKind::ScriptedMerge.build(cfg, rng)
    }
}

fn own(name: &'static str, stream_id: u64) -> Contender {
    Contender::Own(Arc::new(Renamed { name, stream_id }))
}

fn small_config() -> Config {
    let mut cfg = Config::default();
    cfg.experiment.trials = 3;
    cfg.experiment.episodes = 2;
    cfg.experiment.steps = 15;
    cfg.experiment.seed = 5;
    // Each robot meets its own noise: the subject's noise stream then follows the robot's
    // stream id, which the records below check.
    cfg.experiment.shared_human_noise = false;
    cfg
}

fn plan(controllers: Vec<Contender>, out: &Path, threads: usize) -> RunPlan {
    RunPlan {
        threads: Some(threads),
        ..RunPlan::new(controllers, out)
    }
}

/// What a run's episodes came to (lane progress, merge, length): all but the filter's φ̂,
/// whose random stream is the robot's own.
fn outcome(run: &ControllerRun) -> Vec<(u64, bool, usize)> {
    run.episodes()
        .map(|e| (e.lane_progress.to_bits(), e.merged, e.steps))
        .collect()
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn an_own_robot_runs_beside_a_built_in_one_with_its_records_and_summary() {
    let cfg = small_config();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let robots = vec![ControllerKind::KeepLane.into(), own("my-merger", 500)];
    let done = run_experiment(&cfg, &plan(robots.clone(), &out, 2), &|_| {}).unwrap();
    assert_eq!(done.runs.len(), 2);
    assert_eq!(done.runs[1].name(), "my-merger");
    assert_eq!(done.runs[1].kind(), None);
    assert_eq!(done.runs[1].trials.len(), 3);
    let summary = &done.summary.controllers["my-merger"];
    assert_eq!((summary.trials, summary.episodes), (3, 2));
    assert!(done.timing.controllers.contains_key("my-merger"));
    // Its folder holds its records, each row naming it.
    let episodes = String::from_utf8(read(&out.join("my-merger/episodes.csv"))).unwrap();
    assert_eq!(episodes.lines().count(), 1 + 3 * 2, "header + trials × episodes");
    assert!(
        episodes.lines().skip(1).all(|l| l.starts_with("my-merger,")),
        "{episodes}"
    );
    assert!(out.join("my-merger/steps.csv").is_file() && out.join("keep-lane/steps.csv").is_file());
    // Each trial is the loop's own trial of that robot: the trial the runner gives for the
    // same controller on the same streams against the same subject.
    for (t, trial) in done.runs[1].trials.iter().enumerate() {
        let mut controller = ControllerKind::ScriptedMerge.build(&cfg, controller_stream(&cfg, 500, t));
        let direct = run_trial_against_subject(
            &cfg,
            Robot {
                controller: &mut *controller,
                name: "my-merger",
                stream_id: 500,
            },
            t,
        )
        .unwrap();
        assert_eq!(
            serde_json::to_string(&trial.episodes).unwrap(),
            serde_json::to_string(&direct.episodes).unwrap()
        );
    }
    // With the subjects' noise shared (the default), a robot meets the subject every other
    // robot meets: the renamed scripted merger drives the built-in one's episodes.
    let mut shared = cfg.clone();
    shared.experiment.shared_human_noise = true;
    let paired = tmp.path().join("paired");
    let both = vec![ControllerKind::ScriptedMerge.into(), own("my-merger", 500)];
    let done = run_experiment(&shared, &plan(both, &paired, 2), &|_| {}).unwrap();
    assert_eq!(outcome(&done.runs[0]), outcome(&done.runs[1]));
    // The stream id is the robot's own: under another one its subjects' noise differs.
    let other = tmp.path().join("other-id");
    run_experiment(&cfg, &plan(vec![own("my-merger", 501)], &other, 2), &|_| {}).unwrap();
    assert_ne!(
        read(&other.join("steps.csv")),
        read(&out.join("my-merger/steps.csv"))
    );
}

#[test]
fn an_own_robot_is_the_same_for_any_thread_count_and_resumes() {
    let cfg = small_config();
    let tmp = tempfile::tempdir().unwrap();
    let robots = || vec![own("my-merger", 700), ControllerKind::ScriptedMerge.into()];
    let (a, b) = (tmp.path().join("one"), tmp.path().join("two"));
    run_experiment(&cfg, &plan(robots(), &a, 1), &|_| {}).unwrap();
    run_experiment(&cfg, &plan(robots(), &b, 2), &|_| {}).unwrap();
    let files = [
        "my-merger/episodes.csv",
        "my-merger/steps.csv",
        "summary.json",
        "config.toml",
    ];
    for f in files {
        assert_eq!(read(&a.join(f)), read(&b.join(f)), "{f} differs");
    }
    // A killed run: one of its shards gone. The run again resumes the others and runs that
    // one, to the same records.
    std::fs::remove_file(a.join("my-merger/shards/trial-0001.json")).unwrap();
    let (resumed, finished) = (AtomicUsize::new(0), AtomicUsize::new(0));
    run_experiment(&cfg, &plan(robots(), &a, 2), &|p| {
        match p {
            Progress::Resumed => resumed.fetch_add(1, Ordering::Relaxed),
            Progress::Finished => finished.fetch_add(1, Ordering::Relaxed),
        };
    })
    .unwrap();
    assert_eq!((resumed.into_inner(), finished.into_inner()), (5, 1));
    for f in files {
        assert_eq!(read(&a.join(f)), read(&b.join(f)), "{f} differs after the resume");
    }
    // Its shards claim the folder: a run of other controllers into it is refused, naming it.
    let several = vec![
        ControllerKind::KeepLane.into(),
        ControllerKind::ScriptedMerge.into(),
    ];
    let err = run_experiment(&cfg, &plan(several, &a, 1), &|_| {}).unwrap_err();
    assert!(
        matches!(&err, ExperimentError::OtherControllers { held, .. } if held.contains("my-merger")),
        "{err}"
    );
    let single = tmp.path().join("single");
    run_experiment(&cfg, &plan(vec![own("my-merger", 700)], &single, 1), &|_| {}).unwrap();
    let err = run_experiment(
        &cfg,
        &plan(vec![ControllerKind::KeepLane.into()], &single, 1),
        &|_| {},
    )
    .unwrap_err();
    assert!(
        matches!(&err, ExperimentError::OtherControllers { held, .. } if held == "my-merger"),
        "{err}"
    );
}

#[test]
fn a_name_or_stream_id_another_robot_has_is_refused_before_anything_runs() {
    let cfg = small_config();
    let tmp = tempfile::tempdir().unwrap();
    let cases: Vec<(Vec<Contender>, &str)> = vec![
        (vec![own("keep-lane", 500)], "built-in controller's"),
        (vec![own("mine", 3)], "stream id 3 is taken"),
        (vec![own("mine", 0)], "stream id 0 is taken"),
        (vec![own("mine", ControllerKind::ALL.len() as u64)], "is taken"),
        (vec![own("Keep-Lane", 500)], "built-in controller's"),
        (vec![own("summary.json", 500)], "a file or folder the run writes"),
        (vec![own("Config.TOML", 500)], "a file or folder the run writes"),
        (vec![own("shards", 500)], "a file or folder the run writes"),
        (vec![own("../mine", 500)], "a name must be"),
        (vec![own(".mine", 500)], "a name must be"),
        (vec![own("", 500)], "a name must be"),
        (vec![own("my robot", 500)], "a name must be"),
        (
            vec![own("mine", 500), own("mine", 501)],
            "two robots of the run have this name",
        ),
        (
            vec![own("mine", 500), own("MINE", 501)],
            "two robots of the run have this name",
        ),
        (vec![own("mine", 500), own("yours", 500)], "also `mine`'s"),
    ];
    let first_free = ControllerKind::ALL.len() as u64 + 1;
    let out = tmp.path().join("first-free-id");
    run_experiment(&cfg, &plan(vec![own("mine", first_free)], &out, 1), &|_| {}).unwrap();
    for (i, (robots, why)) in cases.into_iter().enumerate() {
        let out = tmp.path().join(format!("case-{i}"));
        let err = run_experiment(&cfg, &plan(robots, &out, 1), &|_| {}).unwrap_err();
        assert!(
            matches!(err, ExperimentError::OwnRobot { .. }) && err.to_string().contains(why),
            "case {i}: {err}"
        );
        assert!(!out.exists(), "case {i}: the refused run wrote {}", out.display());
    }
}

/// A human who always drives the same grid action, whatever happens: humans of one's own
/// that are no simulated subject.
struct SteadyDrivers {
    name: &'static str,
}

struct SteadyDriver {
    action: usize,
}

impl HumanAgent for SteadyDriver {
    fn act(&mut self, _view: &HumanView<'_>) -> usize {
        self.action
    }
}

impl OwnSubjects for SteadyDrivers {
    fn name(&self) -> &str {
        self.name
    }

    fn subject(&self, cfg: &Config, _trial: usize, _stream_id: u64) -> Box<dyn HumanAgent> {
        Box::new(SteadyDriver {
            action: cfg.human.n_actions() / 2,
        })
    }
}

/// Humans who choose an action outside the grid: every trial fails.
struct OffGrid;

impl OwnSubjects for OffGrid {
    fn name(&self) -> &str {
        "off-grid"
    }

    fn subject(&self, cfg: &Config, _trial: usize, _stream_id: u64) -> Box<dyn HumanAgent> {
        Box::new(SteadyDriver {
            action: cfg.human.n_actions(),
        })
    }
}

#[test]
fn a_failed_trial_names_its_controller() {
    // "trial 0, episode 0, step 0: …" did not say which of a reproduction's six controllers.
    let cfg = small_config();
    let tmp = tempfile::tempdir().unwrap();
    let plan = RunPlan {
        subjects: Subjects::Own(Arc::new(OffGrid)),
        ..plan(
            vec![ControllerKind::ScriptedMerge.into()],
            &tmp.path().join("off"),
            1,
        )
    };
    let err = run_experiment(&cfg, &plan, &|_| {}).unwrap_err();
    let text = err.to_string();
    assert!(matches!(err, ExperimentError::Run { ref controller, .. } if controller == "scripted-merge"));
    assert!(
        text.starts_with("scripted-merge, trial ") && text.contains("outside the grid"),
        "{text}"
    );
}

#[test]
fn humans_of_ones_own_meet_every_robot_and_claim_the_folder() {
    let cfg = small_config();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("steady");
    let steady = || {
        Subjects::Own(Arc::new(SteadyDrivers {
            name: "steady-drivers",
        }))
    };
    let robots = || vec![ControllerKind::ScriptedMerge.into(), own("my-merger", 500)];
    let with = |subjects: Subjects, out: &Path| RunPlan {
        subjects,
        ..plan(robots(), out, 2)
    };
    let done = run_experiment(&cfg, &with(steady(), &out), &|_| {}).unwrap();
    // No latent state is known of these humans, and both robots met the same one: the same
    // controller (my-merger is scripted-merge renamed) drives the same episodes (all but the
    // filter's φ̂, whose random stream is the robot's own).
    for run in &done.runs {
        assert_eq!(done.summary.controllers[run.name()].phi_gt_end_per_episode, None);
    }
    assert_eq!(outcome(&done.runs[0]), outcome(&done.runs[1]));
    let simulated = tmp.path().join("simulated");
    run_experiment(&cfg, &with(Subjects::Simulated, &simulated), &|_| {}).unwrap();
    assert_ne!(
        read(&out.join("scripted-merge/steps.csv")),
        read(&simulated.join("scripted-merge/steps.csv"))
    );
    // The folder's config.toml names the subjects and still loads as the configuration.
    let text = String::from_utf8(read(&out.join("config.toml"))).unwrap();
    assert!(text.starts_with("# subjects: steady-drivers "), "{text}");
    assert_eq!(Config::from_toml_str(&text).unwrap(), cfg);
    // The same run resumes; one with the simulated subjects, or other humans, is refused.
    let resumed = AtomicUsize::new(0);
    run_experiment(&cfg, &with(steady(), &out), &|p| {
        if matches!(p, Progress::Resumed) {
            resumed.fetch_add(1, Ordering::Relaxed);
        }
    })
    .unwrap();
    assert_eq!(resumed.into_inner(), 6);
    let err = run_experiment(&cfg, &with(Subjects::Simulated, &out), &|_| {}).unwrap_err();
    assert!(matches!(err, ExperimentError::ConfigMismatch(_)), "{err}");
    let others = Subjects::Own(Arc::new(SteadyDrivers {
        name: "other-drivers",
    }));
    let err = run_experiment(&cfg, &with(others, &out), &|_| {}).unwrap_err();
    assert!(matches!(err, ExperimentError::ConfigMismatch(_)), "{err}");
    // A name config.toml cannot hold on its comment line is refused.
    let bad = Subjects::Own(Arc::new(SteadyDrivers { name: "two\nlines" }));
    let err = run_experiment(&cfg, &with(bad, &tmp.path().join("bad")), &|_| {}).unwrap_err();
    assert!(matches!(err, ExperimentError::OwnSubjects { .. }), "{err}");
}

#[test]
fn a_run_kept_inside_another_claims_itself_and_a_linked_controller_folder_is_checked() {
    let cfg = small_config();
    let tmp = tempfile::tempdir().unwrap();
    let outer = tmp.path().join("results");
    let keep = || vec![Contender::from(ControllerKind::KeepLane)];
    // A run in `results/small`, then one in `results` itself, then each resumed.
    run_experiment(&cfg, &plan(keep(), &outer.join("small"), 1), &|_| {}).unwrap();
    run_experiment(&cfg, &plan(keep(), &outer, 1), &|_| {}).unwrap();
    run_experiment(&cfg, &plan(keep(), &outer, 1), &|_| {}).unwrap();
    run_experiment(&cfg, &plan(keep(), &outer.join("small"), 1), &|_| {}).unwrap();
    // A folder without config.toml whose controller folder is a link to another run's
    // shards cannot be checked against this configuration: refused, not resumed.
    let several = tmp.path().join("several");
    let two = || {
        vec![
            ControllerKind::KeepLane.into(),
            ControllerKind::ScriptedMerge.into(),
        ]
    };
    run_experiment(&cfg, &plan(two(), &several, 1), &|_| {}).unwrap();
    let linked = tmp.path().join("linked");
    std::fs::create_dir(&linked).unwrap();
    std::os::unix::fs::symlink(several.join("keep-lane"), linked.join("keep-lane")).unwrap();
    let err = run_experiment(&cfg, &plan(two(), &linked, 1), &|_| {}).unwrap_err();
    assert!(matches!(err, ExperimentError::Unclaimed(_)), "{err}");
}
