//! Sweeps: a grid run as four shards and merged gives the same bytes as the whole grid run on
//! one machine, each unit is seeded as `bait run` seeds it, a finished unit is never
//! recomputed, and a lost or half-written unit is recomputed on the next run of its shard.

use bait::control::ControllerKind;
use bait_lab::experiment::Progress;
use bait_lab::runner::run_trial;
use bait_lab::sweep::{merge, point_dir, run_shard, Grid, Shard, SweepError, TABLE_FILE};
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

const GRID: &str = r#"
[experiment]
trials = 3
episodes = 2
steps = 12
seed = 5
[filter]
n_phi = 6
n_z = 8
[grid]
"human.alpha_phi" = [0.2, 0.3]
"simulated_human.eta" = [1.0, 10.0]
controllers = ["keep-lane", "scripted-merge"]
"#;

/// A fresh temporary folder, removed when the returned guard is dropped.
fn temp_dir(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("bait-sweep-{name}-"))
        .tempdir()
        .unwrap()
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Every deterministic output of a merged sweep, by relative path.
fn deterministic_files(grid: &Grid, out: &Path) -> Vec<(String, Vec<u8>)> {
    let mut files = vec![(TABLE_FILE.to_string(), read(&out.join(TABLE_FILE)))];
    for p in &grid.points {
        let dir = point_dir(out, p.index);
        for f in ["config.toml", "summary.json"] {
            files.push((format!("{}/{f}", p.index), read(&dir.join(f))));
        }
        for k in &grid.controllers {
            for f in ["episodes.csv", "steps.csv"] {
                files.push((
                    format!("{}/{}/{f}", p.index, k.name()),
                    read(&dir.join(k.name()).join(f)),
                ));
            }
        }
    }
    files
}

fn counted_shard(grid: &Grid, out: &Path, shard: Shard) -> (usize, usize) {
    let (finished, resumed) = (AtomicUsize::new(0), AtomicUsize::new(0));
    let report = run_shard(grid, out, shard, Some(2), &|p| {
        match p {
            Progress::Finished => finished.fetch_add(1, Ordering::Relaxed),
            Progress::Resumed => resumed.fetch_add(1, Ordering::Relaxed),
        };
    })
    .expect("shard runs");
    let counts = (finished.into_inner(), resumed.into_inner());
    assert_eq!((report.finished, report.resumed), counts);
    counts
}

#[test]
fn four_shards_merge_to_the_bytes_of_one_machine_and_resume() {
    let grid = Grid::from_toml_str(GRID).unwrap();
    let units = grid.units().len();
    assert_eq!(units, 4 * 2 * 3);
    let tmp = temp_dir("shards");
    let (whole, sharded) = (tmp.path().join("whole"), tmp.path().join("sharded"));

    assert_eq!(counted_shard(&grid, &whole, Shard::WHOLE), (units, 0));
    merge(&whole, Some(1)).unwrap();

    let mut done = 0;
    for index in 0..4 {
        let shard = Shard { index, count: 4 };
        if index == 2 {
            // Merging before every shard has run is refused.
            let err = merge(&sharded, None).unwrap_err();
            assert!(matches!(err, SweepError::Incomplete { missing, .. } if missing == units - done));
        }
        let (finished, resumed) = counted_shard(&grid, &sharded, shard);
        assert_eq!(resumed, 0);
        done += finished;
    }
    assert_eq!(done, units, "the four shards cover every unit once");
    merge(&sharded, Some(2)).unwrap();
    let expected = deterministic_files(&grid, &whole);
    assert_eq!(deterministic_files(&grid, &sharded), expected);

    // The tidy table: a header and one row per unit, carrying the point's overrides; the
    // overrides change the results.
    let table = String::from_utf8(read(&sharded.join(TABLE_FILE))).unwrap();
    let rows: Vec<&str> = table.lines().collect();
    assert_eq!(rows.len(), 1 + units);
    assert!(rows[0]
        .starts_with("point,human.alpha_phi,simulated_human.eta,controller,trial,episodes,lane_progress"));
    assert!(rows[1].starts_with("0,0.2,1.0,keep-lane,0,2,"), "{}", rows[1]);
    let progress_of = |point: usize| -> Vec<String> {
        rows[1..]
            .iter()
            .filter(|r| r.starts_with(&format!("{point},")))
            .map(|r| r.split(',').nth(6).unwrap().to_string())
            .collect()
    };
    assert_ne!(progress_of(0), progress_of(1), "eta changes the simulated human");

    // Each unit is the trial `bait run` runs with the point's configuration.
    let point = &grid.points[3];
    let direct = run_trial(&point.config, ControllerKind::ScriptedMerge, 2).unwrap();
    let shard: bait_lab::runner::TrialResult = serde_json::from_slice(&read(
        &point_dir(&sharded, 3).join("scripted-merge/shards/trial-0002.json"),
    ))
    .unwrap();
    assert_eq!(shard.episodes, direct.episodes);
    assert_eq!(shard.steps, direct.steps);

    // A rerun recomputes nothing; a lost unit and a corrupt one are recomputed, by their own
    // shards only, and the merge gives the same bytes again.
    for index in 0..4 {
        assert_eq!(counted_shard(&grid, &sharded, Shard { index, count: 4 }).0, 0);
    }
    let lost = point_dir(&sharded, 1).join("keep-lane/shards/trial-0001.json");
    let corrupt = point_dir(&sharded, 2).join("scripted-merge/shards/trial-0000.json");
    std::fs::remove_file(&lost).unwrap();
    std::fs::write(&corrupt, b"{\"controller\": \"scripted-mer").unwrap();
    std::fs::remove_file(sharded.join(TABLE_FILE)).unwrap();
    // Unit numbers: point·6 + controller·3 + trial → 1·6 + 0 + 1 = 7 (shard 3), 2·6 + 3 + 0 =
    // 15 (shard 3).
    assert_eq!(
        counted_shard(&grid, &sharded, Shard { index: 1, count: 4 }),
        (0, 6)
    );
    assert_eq!(
        counted_shard(&grid, &sharded, Shard { index: 3, count: 4 }),
        (2, 4)
    );
    merge(&sharded, None).unwrap();
    assert_eq!(deterministic_files(&grid, &sharded), expected);

    // Another grid is refused in the same folder.
    let other = Grid::from_toml_str(&GRID.replace("[0.2, 0.3]", "[0.2, 0.4]")).unwrap();
    let err = run_shard(&other, &sharded, Shard::WHOLE, Some(1), &|_| {}).unwrap_err();
    assert!(matches!(err, SweepError::GridMismatch(_)), "{err}");
    assert!(err.is_input());
}

#[test]
#[cfg(unix)]
fn a_grid_copy_that_never_ends_is_another_grid() {
    // The copy is read no further than the grid's length: read whole, /dev/zero would take
    // all the memory.
    let grid = Grid::from_toml_str(GRID).unwrap();
    let tmp = temp_dir("endless-grid");
    std::os::unix::fs::symlink("/dev/zero", tmp.path().join(bait_lab::sweep::GRID_FILE)).unwrap();
    let err = bait_lab::sweep::check_out(&grid, tmp.path()).unwrap_err();
    assert!(matches!(err, SweepError::GridMismatch(_)), "{err}");
}

#[test]
fn a_sweep_and_a_run_do_not_share_a_folder() {
    // Both once went ahead, leaving grid.toml and points/ beside a run's config.toml,
    // shards/ and steps.csv.
    let grid = Grid::from_toml_str(GRID).unwrap();
    let tmp = temp_dir("shared-out");
    let run = tmp.path().join("run");
    std::fs::create_dir_all(&run).unwrap();
    std::fs::write(run.join("config.toml"), bait::Config::default().to_toml_string()).unwrap();
    let err = bait_lab::sweep::check_out(&grid, &run).unwrap_err();
    assert!(matches!(err, SweepError::RunFolder(_)) && err.is_input(), "{err}");
    assert!(!run.join(bait_lab::sweep::GRID_FILE).exists());

    let sweep = tmp.path().join("sweep");
    run_shard(&grid, &sweep, Shard { index: 0, count: 1 }, Some(1), &|_| {}).unwrap();
    let plan = bait_lab::experiment::RunPlan::new([ControllerKind::KeepLane], sweep.clone());
    let err = bait_lab::experiment::run_experiment(&grid.base, &plan, &|_| {}).unwrap_err();
    assert!(
        matches!(err, bait_lab::experiment::ExperimentError::SweepFolder(_)),
        "{err}"
    );
    assert!(!sweep.join("config.toml").exists() && !sweep.join("shards").exists());
}
