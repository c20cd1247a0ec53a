//! `bait sweep` end to end: the Slurm array script, run task by task as Slurm would run it
//! (one `SLURM_ARRAY_TASK_ID` per task) and followed by its merge job, gives the bytes of
//! the whole grid run by one `bait sweep`; bad grids and shards exit 2.

mod common;

use common::{bait, input_error_stderr};
use std::path::Path;
use std::process::Command;
use tempfile::TempDir;

/// A fresh temporary folder, removed when the returned guard is dropped.
fn temp_dir(name: &str) -> TempDir {
    tempfile::Builder::new()
        .prefix(&format!("bait-cli-sweep-{name}-"))
        .tempdir()
        .unwrap()
}

const GRID: &str = r#"
[experiment]
trials = 2
episodes = 2
steps = 10
[filter]
n_phi = 6
n_z = 8
[grid]
"simulated_human.eta" = [2.0, 10.0]
"controllers.scripted_merge.start_step" = [0, 5]
controllers = ["keep-lane", "scripted-merge"]
"#;

fn ok(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{:?}: {}",
        cmd,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn the_slurm_array_and_merge_jobs_give_the_bytes_of_one_machine() {
    let tmp = temp_dir("slurm");
    let dir = tmp.path();
    let grid = dir.join("grid.toml");
    std::fs::write(&grid, GRID).unwrap();
    let (whole, array) = (dir.join("whole"), dir.join("array"));
    ok(bait().arg("sweep").arg(&grid).arg("--out").arg(&whole));
    ok(bait().args(["sweep", "merge"]).arg(&whole));

    let said = ok(bait()
        .args(["sweep", "slurm"])
        .arg(&grid)
        .arg("--out")
        .arg(&array)
        .args(["--array-size", "3"]));
    assert!(said.contains("submit.sh"), "{said}");
    let slurm = array.join("slurm");
    let shard = std::fs::read_to_string(slurm.join("shard.sbatch")).unwrap();
    assert!(shard.contains("#SBATCH --array=0-2\n"), "{shard}");
    assert!(std::fs::read_to_string(slurm.join("submit.sh"))
        .unwrap()
        .contains("--dependency=afterok:"));
    // What Slurm does with the array: tasks 0, 1, 2 of `--array=0-2`, in any order.
    for task in ["2", "0", "1"] {
        let out = Command::new("bash")
            .arg(slurm.join("shard.sbatch"))
            .env("SLURM_ARRAY_TASK_ID", task)
            .env("SLURM_CPUS_PER_TASK", "2")
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "task {task}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let said = String::from_utf8(out.stdout).unwrap();
        // Task K runs units K, K + 3, …: of the 16, six for task 0 and five for the others,
        // none of them run by another task.
        let units = if task == "0" { 6 } else { 5 };
        assert!(
            said.contains(&format!(
                "shard {task}/3: {units} of 16 work units ({units} run, 0 already done)"
            )),
            "{said}"
        );
    }
    ok(Command::new("bash").arg(slurm.join("merge.sbatch")));
    assert_eq!(read(&array.join("sweep.csv")), read(&whole.join("sweep.csv")));
    for point in ["0000", "0001", "0002", "0003"] {
        for f in [
            "keep-lane/steps.csv",
            "scripted-merge/episodes.csv",
            "config.toml",
        ] {
            let rel = Path::new("points").join(point).join(f);
            assert_eq!(
                read(&array.join(&rel)),
                read(&whole.join(&rel)),
                "{}",
                rel.display()
            );
        }
    }
    let rows = String::from_utf8(read(&array.join("sweep.csv"))).unwrap();
    assert_eq!(rows.lines().count(), 1 + 4 * 2 * 2);
}

#[test]
fn bad_grids_and_shards_exit_2() {
    let tmp = temp_dir("bad");
    let dir = tmp.path();
    let grid = dir.join("grid.toml");
    std::fs::write(&grid, GRID.replace("[2.0, 10.0]", "[2.0, -1.0]")).unwrap();
    let out = bait()
        .arg("sweep")
        .arg(&grid)
        .arg("--out")
        .arg(dir.join("o"))
        .output()
        .unwrap();
    assert!(input_error_stderr(&out, "").contains("simulated_human.eta"));
    std::fs::write(&grid, GRID).unwrap();
    // `-1/3` was once taken for an unknown argument `-1`.
    for shard in ["3/3", "a/b", "1/0", "-1/3"] {
        let out = bait()
            .arg("sweep")
            .arg(&grid)
            .arg("--out")
            .arg(dir.join("o"))
            .args(["--shard", shard])
            .output()
            .unwrap();
        let err = input_error_stderr(&out, shard);
        assert!(
            err.starts_with(&format!(
                "error: invalid value for `--shard`: `{shard}` is not K/N"
            )),
            "{shard}: {err}"
        );
    }
    let out = bait()
        .args(["sweep", "merge"])
        .arg(dir.join("missing"))
        .output()
        .unwrap();
    input_error_stderr(&out, "sweep merge of a missing folder");
    // The grid has 4 points × 2 controllers × 2 trials = 16 units: an array of more tasks
    // would hold empty shards, and u64::MAX was written into the script.
    for size in ["0", "17", "18446744073709551615"] {
        let out = bait()
            .args(["sweep", "slurm"])
            .arg(&grid)
            .arg("--out")
            .arg(dir.join("o"))
            .args(["--array-size", size])
            .output()
            .unwrap();
        let err = input_error_stderr(&out, size);
        assert!(err.contains("from 1 to 16"), "{size}: {err}");
        assert!(!dir.join("o").join("slurm").exists(), "{size}");
    }
}

/// `bait sweep GRID --out OUT` and `bait sweep slurm GRID --out OUT` both exit 2 with an
/// error about `--out` that says `says`.
fn assert_out_refused(grid: &Path, out: &Path, says: &str) {
    for args in [vec!["sweep"], vec!["sweep", "slurm"]] {
        let mut cmd = bait();
        cmd.args(&args).arg(grid).arg("--out").arg(out);
        if args.len() == 2 {
            cmd.args(["--array-size", "2"]);
        }
        let res = cmd.output().unwrap();
        let err = input_error_stderr(&res, &format!("{args:?} {}", out.display()));
        // Refused as the flag's value, before the grid is read.
        assert!(
            err.starts_with("error: invalid value ")
                && err.contains("for '--out <OUT>': ")
                && err.contains(says),
            "{args:?} {}: {err}",
            out.display()
        );
    }
}

#[test]
fn an_out_that_is_a_file_is_refused_naming_out() {
    // It once failed with `error: grid.toml: File exists (os error 17)` and exit 1.
    let tmp = temp_dir("out-file");
    let dir = tmp.path();
    let grid = dir.join("grid.toml");
    std::fs::write(&grid, GRID).unwrap();
    for out in [grid.clone(), grid.join("sub")] {
        assert_out_refused(&grid, &out, &format!("{} is not a folder", grid.display()));
    }
    assert_eq!(std::fs::read_to_string(&grid).unwrap(), GRID);
}

#[test]
fn an_out_that_is_a_broken_link_is_refused_up_front() {
    // It once failed late, with `error: out: File exists (os error 17)` and exit 1.
    let tmp = temp_dir("out-link");
    let dir = tmp.path();
    let grid = dir.join("grid.toml");
    std::fs::write(&grid, GRID).unwrap();
    let link = dir.join("out");
    std::os::unix::fs::symlink(dir.join("nowhere").join("o"), &link).unwrap();
    for out in [link.clone(), link.join("sub")] {
        assert_out_refused(
            &grid,
            &out,
            &format!("{} is a broken symbolic link", link.display()),
        );
    }
    assert!(!dir.join("nowhere").exists());
}

#[test]
fn a_merge_of_no_folder_names_its_argument() {
    // A file once said only `cannot read grid.toml/grid.toml: Not a directory (os error 20)`.
    let tmp = temp_dir("merge-file");
    let dir = tmp.path();
    let grid = dir.join("grid.toml");
    std::fs::write(&grid, GRID).unwrap();
    let link = dir.join("link");
    std::os::unix::fs::symlink(dir.join("nowhere"), &link).unwrap();
    for (path, what) in [
        (&grid, "is not a folder"),
        (&dir.join("missing"), "does not exist"),
        (&link, "is a broken symbolic link"),
    ] {
        let res = bait().args(["sweep", "merge"]).arg(path).output().unwrap();
        let err = input_error_stderr(&res, &format!("{}", path.display()));
        assert_eq!(
            err.trim_end(),
            format!(
                "error: invalid value for `DIR`: {} {what}; expected the output folder of a sweep (the --out of `bait sweep`)",
                path.display()
            )
        );
    }
}

/// Writes the grid file `name` of `text` into `dir` and runs `bait sweep` on it into `dir/o`.
fn sweep_of(dir: &std::path::Path, name: &str, text: &str) -> (std::path::PathBuf, std::process::Output) {
    let grid = dir.join(name);
    std::fs::write(&grid, text).unwrap();
    let out = bait()
        .arg("sweep")
        .arg(&grid)
        .arg("--out")
        .arg(dir.join("o"))
        .output()
        .unwrap();
    (grid, out)
}

#[test]
fn a_bad_base_configuration_names_the_line_of_the_grid_file() {
    // The line of the user's file, as `bait run --config` names it (once: line 2 of a
    // document rewritten without `[grid]`).
    let tmp = temp_dir("base-line");
    let dir = tmp.path();
    let (grid, out) = sweep_of(
        dir,
        "grid.toml",
        "# c\n[experiment]\n# c\n# c\nsteps = -4\n[grid]\n\"planner.samples\" = [50]\n",
    );
    let err = input_error_stderr(&out, "");
    assert!(
        err.starts_with(&format!(
            "error: {}: base configuration: at `experiment.steps`: TOML parse error at line 5, column 9",
            grid.display()
        )),
        "{err}"
    );
    assert!(err.contains("5 | steps = -4"), "{err}");
    assert!(!dir.join("o").exists());
}

#[test]
fn a_point_too_large_for_memory_is_refused_naming_the_grid_file() {
    // Point 1 holds 10^10 particles per filter. The refusal once named the point alone.
    let tmp = temp_dir("memory");
    let dir = tmp.path();
    let (grid, out) = sweep_of(
        dir,
        "big.toml",
        "[filter]\nn_z = 100000\n[grid]\n\"filter.n_phi\" = [6, 100000]\ncontrollers = [\"keep-lane\"]\n",
    );
    let stderr = input_error_stderr(&out, "");
    assert!(
        stderr.starts_with(&format!(
            "error: {}: grid point 1: invalid value for `filter.n_phi`: the run would need about ",
            grid.display()
        )),
        "{stderr}"
    );
    // Refused before anything is written.
    assert!(!dir.join("o").exists());
}

#[test]
fn a_point_whose_undefined_test_is_merged_with_it_marked() {
    // One point of ten-step episodes: some pair of controllers gives the same total in every
    // trial (an undefined t-test), which once failed the whole merge.
    let tmp = temp_dir("undefined");
    let dir = tmp.path();
    let grid = dir.join("grid.toml");
    std::fs::write(
        &grid,
        "[experiment]\ntrials = 2\nepisodes = 2\nsteps = 10\n[grid]\n\"simulated_human.eta\" = [10.0]\n",
    )
    .unwrap();
    let out = dir.join("o");
    ok(bait()
        .arg("sweep")
        .arg(&grid)
        .arg("--out")
        .arg(&out)
        .args(["--threads", "1"]));
    ok(bait().args(["sweep", "merge"]).arg(&out));
    assert!(out.join("sweep.csv").exists());
    let stats: serde_json::Value =
        serde_json::from_slice(&read(&out.join("points/0000/stats.json"))).unwrap();
    assert!(!stats["undefined"].as_array().unwrap().is_empty(), "{stats}");
}
