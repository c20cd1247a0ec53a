//! The `bait` binary as a user meets it: bad configurations exit with code 2 and an error
//! naming the field, without writing anything; a small run writes its records.

mod common;

use common::{bait, input_error_stderr};
use std::path::{Path, PathBuf};
use std::process::Command;
use tempfile::TempDir;

/// `bait run` of keep-lane for one trial of one episode, the smallest run there is.
fn keep_lane_once() -> Command {
    let mut c = bait();
    c.args([
        "run",
        "--controller",
        "keep-lane",
        "--trials",
        "1",
        "--episodes",
        "1",
    ]);
    c
}

/// A fresh temporary folder, removed when the returned guard is dropped.
fn temp(name: &str) -> TempDir {
    tempfile::Builder::new()
        .prefix(&format!("bait-cli-{name}-"))
        .tempdir()
        .unwrap()
}

/// The standard output of `o`, which must have succeeded (else the test fails, showing both
/// streams).
fn success_stdout(o: &std::process::Output) -> String {
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        o.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    stdout
}

/// A configuration file `name` in `dir` holding `toml`.
fn write_config(dir: &TempDir, name: &str, toml: &str) -> PathBuf {
    let path = dir.path().join(name);
    std::fs::write(&path, toml).unwrap();
    path
}

/// Runs `bait run` with the configuration `toml`, written into `dir`, and `dir/out` as the
/// output folder: (exit code, stderr, output folder).
fn run_with_config(dir: &Path, toml: &str) -> (i32, String, PathBuf) {
    let cfg = dir.join("bad.toml");
    std::fs::write(&cfg, toml).unwrap();
    let out = dir.join("out");
    let o = keep_lane_once()
        .args(["--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stderr).into_owned(),
        out,
    )
}

#[test]
fn bad_configurations_name_the_field_and_exit_2() {
    let cases = [
        ("unknown", "[filter]\nn_phii = 20\n", "n_phii"),
        ("negative", "[experiment]\ntrials = -1\n", "trials"),
        ("nan", "[world]\ndt = nan\n", "world.dt"),
        (
            "beta",
            "[controllers.bait_adapt]\ninitial_beta = 1.5\n",
            "controllers.bait_adapt.initial_beta",
        ),
        ("zero", "[filter]\nn_z = 0\n", "filter.n_z"),
        ("syntax", "[planner\nsamples = 3\n", "planner"),
    ];
    for (name, toml, field) in cases {
        let tmp = temp(name);
        let (code, stderr, out) = run_with_config(tmp.path(), toml);
        assert_eq!(code, 2, "{name}: {stderr}");
        assert!(
            stderr.contains(field),
            "{name}: error should name `{field}`: {stderr}"
        );
        assert!(!stderr.contains("panicked"), "{name}: {stderr}");
        assert!(!out.exists(), "{name}: no output may be written");
    }
}

#[test]
fn a_config_path_that_is_no_config_file_is_refused_without_reading_it_whole() {
    // /dev/zero never ends: read whole, it would take all the memory.
    let tmp = temp("devzero");
    let out = tmp.path().join("out");
    let o = keep_lane_once()
        .args(["--config", "/dev/zero", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let stderr = input_error_stderr(&o, "");
    assert!(stderr.contains("/dev/zero: larger than 16 MiB"), "{stderr}");
    assert!(!out.exists());
    // So is a table of observations for the statistical tests.
    let o = bait().args(["stats", "anova", "/dev/zero"]).output().unwrap();
    let stderr = input_error_stderr(&o, "");
    assert!(
        stderr.contains("/dev/zero: larger than 64 MiB: not a table"),
        "{stderr}"
    );
}

#[test]
#[cfg(unix)]
fn an_output_folder_whose_config_never_ends_is_another_run() {
    // The folder's config.toml is compared reading no further than the run's own: read
    // whole, /dev/zero would take all the memory.
    let tmp = temp("out-devzero");
    let out = tmp.path().join("out");
    std::fs::create_dir(&out).unwrap();
    std::os::unix::fs::symlink("/dev/zero", out.join("config.toml")).unwrap();
    let o = keep_lane_once().arg("--out").arg(&out).output().unwrap();
    let stderr = input_error_stderr(&o, "");
    assert!(
        stderr.contains(&format!(
            "{} holds a run made with a different configuration",
            out.display()
        )),
        "{stderr}"
    );
}

#[test]
fn unknown_controller_exits_2() {
    let o = bait().args(["run", "--controller", "nope"]).output().unwrap();
    assert!(input_error_stderr(&o, "").contains("keep-lane"));
}

#[test]
fn config_prints_a_loadable_default() {
    let o = bait().arg("config").output().unwrap();
    assert!(o.status.success());
    let text = String::from_utf8(o.stdout).unwrap();
    assert_eq!(
        bait::Config::from_toml_str(&text).unwrap(),
        bait::Config::default()
    );
}

#[test]
fn a_small_run_writes_its_records() {
    let tmp = temp("run");
    let out = tmp.path().join("out");
    // 2 trials × 2 episodes of scripted-merge with `seed` into `out`.
    let run = |seed: &str, out: &Path| {
        let o = bait()
            .args([
                "run",
                "--controller",
                "scripted-merge",
                "--trials",
                "2",
                "--episodes",
                "2",
                "--seed",
                seed,
                "--out",
            ])
            .arg(out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        o
    };
    let o = run("3", &out);
    for f in [
        "config.toml",
        "episodes.csv",
        "steps.csv",
        "timing.csv",
        "summary.json",
        "timing.json",
    ] {
        assert!(out.join(f).exists(), "{f}");
    }
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    let t1 = &summary["controllers"]["scripted-merge"]["table1"];
    for m in ["phi_bce", "phi_mse", "z_mse", "z_cos", "ade_1", "ade_h", "fde_h"] {
        assert!(t1[m]["mean"].as_f64().is_some_and(f64::is_finite), "{m}");
    }
    // The flags took effect: the resolved configuration says so, and the records hold
    // 2 trials × 2 episodes.
    let config = std::fs::read_to_string(out.join("config.toml")).unwrap();
    for line in ["seed = 3", "trials = 2", "episodes = 2"] {
        assert!(
            config.lines().any(|l| l == line),
            "{line} not in config.toml:\n{config}"
        );
    }
    // The folder names the model build that `bait --version` prints.
    let version = success_stdout(&bait().arg("--version").output().unwrap());
    let build = version
        .trim()
        .strip_prefix(concat!("bait ", env!("CARGO_PKG_VERSION"), " (model build "))
        .and_then(|rest| rest.strip_suffix(')'))
        .unwrap_or_else(|| panic!("{version}"));
    assert_eq!(build.len(), 16, "{version}");
    assert!(
        config
            .lines()
            .any(|l| l.starts_with(&format!("# model build: {build} "))),
        "{config}"
    );
    let episodes = std::fs::read_to_string(out.join("episodes.csv")).unwrap();
    assert_eq!(episodes.lines().count(), 1 + 4, "{episodes}");
    // The terminal shows the summary row and where the run went.
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.lines().any(|l| l.starts_with("scripted-merge ")),
        "{stdout}"
    );
    assert!(stdout.contains(&format!("wrote {}", out.display())), "{stdout}");
    // Another seed is another experiment.
    let other = tmp.path().join("seed4");
    run("4", &other);
    assert_ne!(
        std::fs::read(out.join("steps.csv")).unwrap(),
        std::fs::read(other.join("steps.csv")).unwrap()
    );
}

#[test]
fn controllers_lists_every_controller_by_name() {
    let o = bait().arg("controllers").output().unwrap();
    assert!(o.status.success());
    let names: Vec<&str> = bait::control::ControllerKind::ALL
        .iter()
        .map(|k| k.name())
        .collect();
    assert_eq!(
        String::from_utf8_lossy(&o.stdout).lines().collect::<Vec<_>>(),
        names
    );
}

#[test]
fn stats_runs_on_a_long_format_csv_and_rejects_a_broken_one() {
    let fixture = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../bait-lab/tests/fixtures/stats/small_8x3.csv"
    );
    // The SciPy / statsmodels values of the same data (scripts/stats_fixtures.py).
    let expected: serde_json::Value = serde_json::from_slice(
        &std::fs::read(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../bait-lab/tests/fixtures/stats/small_8x3.json"
        ))
        .unwrap(),
    )
    .unwrap();
    let close = |got: &serde_json::Value, want: &serde_json::Value, what: &str| {
        let (g, w) = (got.as_f64().unwrap(), want.as_f64().unwrap());
        assert!(
            (g - w).abs() <= 1e-9 * w.abs().max(1.0),
            "{what}: {g} against SciPy's {w}"
        );
    };
    let run = |test: &str| -> serde_json::Value {
        let o = bait().args(["stats", test, fixture, "--json"]).output().unwrap();
        assert!(
            o.status.success(),
            "{test}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let anova = run("anova");
    for key in ["f", "p", "partial_eta_sq", "epsilon_gg", "p_gg"] {
        close(&anova["rm_anova"][key], &expected["rm_anova"][key], key);
    }
    // Without --json: the same tests as text, the ANOVA's F and every pair's t.
    let o = bait().args(["stats", "anova", fixture]).output().unwrap();
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    let f = expected["rm_anova"]["f"].as_f64().unwrap();
    let num = |v: &serde_json::Value| v.as_f64().unwrap();
    let (p, p_gg) = (
        num(&expected["rm_anova"]["p"]),
        num(&expected["rm_anova"]["p_gg"]),
    );
    assert!(text.contains(&format!("F(2, 14) = {f:.4}, p = {p:.4}")), "{text}");
    assert!(text.contains(&format!("F(1.56, 10.93), p = {p_gg:.4}")), "{text}");
    // A pair's row: its t, and its p and Bonferroni p in the last two columns.
    let row = |text: &str, a: &str, b: &str| -> Vec<String> {
        let line = text.lines().find(|l| l.starts_with(&format!("{a}  {b} ")));
        let line = line.unwrap_or_else(|| panic!("no line of {a} against {b}:\n{text}"));
        line.split_whitespace().map(str::to_string).collect()
    };
    for pair in expected["pairwise_t"].as_array().unwrap() {
        let (a, b) = (pair["a"].as_str().unwrap(), pair["b"].as_str().unwrap());
        let cells = row(&text, a, b);
        let want = [
            format!("{:.4}", num(&pair["t"])),
            format!("{}", num(&pair["df"])),
            format!("{:.4}", num(&pair["p"])),
            format!("{:.4}", num(&pair["p_bonferroni"])),
        ];
        assert_eq!(cells[3..], want, "{a} against {b}:\n{text}");
    }
    // The rank tests as text: Friedman's χ² and p, and each Wilcoxon pair's W, p, Bonferroni p.
    let o = bait().args(["stats", "friedman", fixture]).output().unwrap();
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    let (chi2, p) = (
        num(&expected["friedman"]["chi2"]),
        num(&expected["friedman"]["p"]),
    );
    assert!(
        text.contains(&format!("chi^2(2) = {chi2:.4}, p = {p:.4}")),
        "{text}"
    );
    for pair in expected["pairwise_wilcoxon"].as_array().unwrap() {
        let (a, b) = (pair["a"].as_str().unwrap(), pair["b"].as_str().unwrap());
        let cells = row(&text, a, b);
        let want = [
            format!("{}", num(&pair["statistic"])),
            format!("{:.4}", num(&pair["p"])),
            format!("{:.4}", num(&pair["p_bonferroni"])),
        ];
        assert_eq!(
            [&cells[3], &cells[5], &cells[6]],
            [&want[0], &want[1], &want[2]],
            "{a} against {b}:\n{text}"
        );
    }
    for (got, want) in anova["posthoc"]
        .as_array()
        .unwrap()
        .iter()
        .zip(expected["pairwise_t"].as_array().unwrap())
    {
        assert_eq!((&got["a"], &got["b"]), (&want["a"], &want["b"]));
        close(&got["t"], &want["t"], "t");
        close(&got["p_bonferroni"], &want["p_bonferroni"], "t-test p_bonferroni");
    }
    let friedman = run("friedman");
    close(
        &friedman["friedman"]["chi2"],
        &expected["friedman"]["chi2"],
        "chi2",
    );
    close(
        &friedman["friedman"]["p"],
        &expected["friedman"]["p"],
        "friedman p",
    );
    let wilcoxon = run("wilcoxon");
    let pairs = wilcoxon["wilcoxon"].as_array().unwrap();
    assert_eq!(pairs.len(), 3);
    for (got, want) in pairs
        .iter()
        .zip(expected["pairwise_wilcoxon"].as_array().unwrap())
    {
        assert_eq!((&got["a"], &got["b"]), (&want["a"], &want["b"]));
        close(&got["statistic"], &want["statistic"], "W");
        close(&got["p"], &want["p"], "wilcoxon p");
        close(
            &got["p_bonferroni"],
            &want["p_bonferroni"],
            "wilcoxon p_bonferroni",
        );
    }
    let tmp = temp("stats");
    let bad = tmp.path().join("bad.csv");
    std::fs::write(&bad, "subject,condition,value\ns1,a,1\ns1,b,2\ns2,a,3\n").unwrap();
    let o = bait().args(["stats", "anova"]).arg(&bad).output().unwrap();
    let stderr = input_error_stderr(&o, "");
    assert!(stderr.contains("s2"), "{stderr}");
}

#[test]
fn absurd_sizes_are_refused_before_anything_is_allocated() {
    for (name, toml, field, why) in [
        (
            "particles",
            "[filter]\nn_phi = 100000\nn_z = 100000\n",
            "filter.n_phi",
            "available",
        ),
        // An episode of more than `bait::config::MAX_STEPS` steps is refused by the
        // configuration itself (it was once refused only by the memory its records would take).
        (
            "steps",
            "[experiment]\nsteps = 500000000\n",
            "experiment.steps",
            "must be in 1..=1000000",
        ),
    ] {
        let tmp = temp(name);
        let (code, stderr, out) = run_with_config(tmp.path(), toml);
        assert_eq!(code, 2, "{name}: {stderr}");
        assert!(stderr.contains(field) && stderr.contains(why), "{name}: {stderr}");
        assert!(!out.join("steps.csv").exists());
    }
    // A pool of that many threads once never finished starting; 0 threads is no pool.
    let tmp = temp("threads");
    for threads in ["0", "1025", "18446744073709551615", "two"] {
        for cmd in [
            &["run", "--controller", "keep-lane"][..],
            &["reproduce"],
            &["sweep", "grid.toml"],
        ] {
            let o = bait()
                .args(cmd)
                .args(["--threads", threads, "--out"])
                .arg(tmp.path().join("out"))
                .output()
                .unwrap();
            let stderr = input_error_stderr(&o, &format!("{cmd:?} --threads {threads}"));
            assert!(
                stderr.contains("--threads") && stderr.contains("1024"),
                "{stderr}"
            );
        }
        let o = bait()
            .args([
                "study",
                "bot",
                "--url",
                "http://127.0.0.1:1",
                "--participants",
                threads,
            ])
            .output()
            .unwrap();
        let stderr = input_error_stderr(&o, &format!("--participants {threads}"));
        assert!(stderr.contains("--participants"), "{stderr}");
    }
    // Episode counts of the commands that play them one after another: a count near
    // usize::MAX ran until killed, and `ros run --max-episodes 0` stopped at once with exit 0.
    for episodes in ["0", "10001", "18446744073709551615"] {
        for (cmd, flag) in [
            (&["bench"][..], "--episodes"),
            (&["ros", "demo"], "--episodes"),
            (&["ros", "run"], "--max-episodes"),
            (&["study", "serve", "--db", "never-made.sqlite"], "--episodes"),
        ] {
            let o = bait().args(cmd).args([flag, episodes]).output().unwrap();
            let stderr = input_error_stderr(&o, &format!("{cmd:?} {flag} {episodes}"));
            assert!(stderr.contains(flag) && stderr.contains("10000"), "{stderr}");
        }
    }
    // The study server's limits, out of range: refused before anything is opened.
    for (flag, value, allowed) in [
        ("--max-connections", "0", "from 1 to 4096"),
        ("--max-connections", "4097", "from 1 to 4096"),
        ("--max-missed-steps", "1000001", "at most 1000000"),
    ] {
        let o = bait()
            .args(["study", "serve", "--db", "never-made.sqlite", flag, value])
            .output()
            .unwrap();
        let stderr = input_error_stderr(&o, &format!("{flag} {value}"));
        assert!(stderr.contains(flag) && stderr.contains(allowed), "{stderr}");
        assert!(!Path::new("never-made.sqlite").exists());
    }
    // A negative number is the flag's bad value: it once read as an unknown argument
    // ("unexpected argument '-5' found"), which named no flag.
    for (cmd, flag) in [
        (&["study", "serve", "--db", "x.sqlite"][..], "--step-ms"),
        (&["study", "serve", "--db", "x.sqlite"], "--port"),
        (&["study", "serve", "--db", "x.sqlite"], "--countdown-ms"),
        (&["study", "serve", "--db", "x.sqlite"], "--max-missed-steps"),
        (&["study", "serve", "--db", "x.sqlite"], "--max-connections"),
        (&["study", "bot"], "--seed"),
        (&["ros", "demo"], "--steps"),
        (&["ros", "run"], "--steps"),
        (&["reproduce"], "--threads"),
    ] {
        let o = bait().args(cmd).args([flag, "-5"]).output().unwrap();
        let stderr = input_error_stderr(&o, &format!("{cmd:?} {flag} -5"));
        assert!(
            stderr.contains(&format!("invalid value '-5' for '{flag}")),
            "{stderr}"
        );
    }
}

#[test]
fn ros_demo_runs_the_nodes_over_dds_in_a_namespace_of_its_own() {
    if netns_args().is_none() {
        no_netns_here("ros_demo_runs_the_nodes_over_dds_in_a_namespace_of_its_own");
        return;
    }
    let o = bait()
        .args([
            "ros",
            "demo",
            "--steps",
            "6",
            "--episodes",
            "2",
            // A period of 0.25 s keeps a debug build on a loaded 2-core machine well inside
            // the watchdog's two periods (at 0.1 s, with two busy cores beside it, one run in
            // three stalled).
            "--period",
            "0.25",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["episodes"], 2);
    assert_eq!(v["steps"], 12);
    assert!(v["commands_published"].as_u64().unwrap() >= 12);
    assert_eq!(v["collisions"], 0);
    assert_eq!(v["watchdog_stops"], 0);
    assert_eq!(v["interfaces"], serde_json::json!(["lo"]));
    assert!(v["step_latency_ms"]["median"].as_f64().unwrap() > 0.0);
    assert!(v["human_decisions"].as_u64().unwrap() >= 12);
}

#[test]
fn ros_refuses_a_records_folder_of_an_earlier_drive_and_leaves_it_as_it_was() {
    // A second `bait ros run` into the same folder once overwrote the first drive's records
    // with empty files as it started.
    let tmp = temp("ros-used");
    let car = tmp.path().join("car");
    std::fs::create_dir(&car).unwrap();
    let rows = "controller,trial,episode,step\nbait-adapt,0,0,0\n";
    std::fs::write(car.join("steps.csv"), rows).unwrap();
    for cmd in [&["ros", "run", "--out"][..], &["ros", "demo", "--out"][..]] {
        let o = bait().args(cmd).arg(&car).output().unwrap();
        let stderr = input_error_stderr(&o, &format!("{cmd:?}"));
        assert!(stderr.contains("already holds records (steps.csv)"), "{stderr}");
        assert_eq!(std::fs::read_to_string(car.join("steps.csv")).unwrap(), rows);
        let names: Vec<_> = std::fs::read_dir(&car)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["steps.csv"], "nothing else written");
    }
}

#[test]
fn ros_rejects_bad_node_settings_naming_the_field() {
    for bad in ["-1", "NaN", "1e9"] {
        let o = bait()
            .args(["ros", "demo", &format!("--period={bad}")])
            .output()
            .unwrap();
        let stderr = input_error_stderr(&o, "");
        assert!(
            stderr.contains("--period") && stderr.contains("0.001 to 60"),
            "{stderr}"
        );
    }
    let tmp = temp("ros-bad");
    let cfg = write_config(&tmp, "ros.toml", "[watchdog]\nstale_periods = 0.0\n");
    let o = bait()
        .args(["ros", "demo", "--ros-config"])
        .arg(&cfg)
        .output()
        .unwrap();
    assert!(input_error_stderr(&o, "").contains("watchdog.stale_periods"));
    // A model too large for memory is refused before a node starts.
    let model = write_config(&tmp, "model.toml", "[planner]\nsamples = 100000000000\n");
    let o = bait()
        .args(["ros", "demo", "--config"])
        .arg(&model)
        .output()
        .unwrap();
    let stderr = input_error_stderr(&o, "");
    assert!(
        stderr.contains("planner.samples") && stderr.contains("available"),
        "{stderr}"
    );
    let o = bait().args(["ros", "config"]).output().unwrap();
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("stale_periods = 2.0") && text.contains("[topics.ego_odom]"));
}

fn study_fixture() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../bait-lab/tests/fixtures/study")
}

#[test]
fn label_writes_labels_and_convergence_and_rejects_a_bad_label_config() {
    let tmp = temp("label-cli");
    let dir = tmp.path();
    let out = dir.join("labels.csv");
    let o = bait()
        .args([
            "label",
            study_fixture().to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .args(["--threads", "1"])
        .output()
        .unwrap();
    let stdout = success_stdout(&o);
    assert!(stdout.contains("Table I of the filter"), "{stdout}");
    assert!(
        stdout.contains("labelled 18 of 18 sequences (144 steps)"),
        "{stdout}"
    );
    // The fixture's 4-step episodes are shorter than the horizon: H-ADE and H-FDE have no
    // value (they once read 0.000 (0.000)).
    assert!(
        stdout.contains("| bait-trust | truth |") && stdout.contains("| – | – |"),
        "{stdout}"
    );
    assert!(!stdout.contains("0.000 (0.000)"), "{stdout}");
    let labels = std::fs::read_to_string(&out).unwrap();
    assert!(labels.starts_with("condition,trial,episode,step,phi_label,z_progress_label,z_safety_label\n"));
    // 3 conditions × 6 participants × 2 episodes × 4 steps
    assert_eq!(labels.lines().count(), 1 + 3 * 6 * 2 * 4);
    let conv = std::fs::read_to_string(dir.join("labels_convergence.csv")).unwrap();
    assert_eq!(conv.lines().count(), 1 + 18);
    assert!(conv.lines().skip(1).all(|l| l.contains(",true,")), "{conv}");

    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[label]\nlambda_z = -1\n").unwrap();
    let o = bait()
        .args([
            "label",
            study_fixture().to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .args(["--label-config", bad.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(input_error_stderr(&o, "").contains("label.lambda_z"));
    let o = bait()
        .args(["label", dir.join("nothing").to_str().unwrap()])
        .output()
        .unwrap();
    input_error_stderr(&o, "");
    // Records with a header and no step: nothing to label is an error, not "labelled 0".
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let header = std::fs::read_to_string(study_fixture().join("bait-trust").join("steps.csv")).unwrap();
    std::fs::write(
        empty.join("steps.csv"),
        format!("{}\n", header.lines().next().unwrap()),
    )
    .unwrap();
    let o = bait().args(["label", empty.to_str().unwrap()]).output().unwrap();
    let stderr = input_error_stderr(&o, "");
    assert!(stderr.contains("no step could be labelled"), "{stderr}");
    assert!(!empty.join("labels.csv").exists());
    // A labels file over the records it reads is refused before anything is written: it once
    // replaced steps.csv with the labels.
    let steps = empty.join("steps.csv");
    let before = std::fs::read(&steps).unwrap();
    let o = bait()
        .args(["label", empty.to_str().unwrap(), "--out", steps.to_str().unwrap()])
        .output()
        .unwrap();
    let stderr = input_error_stderr(&o, "");
    assert!(stderr.contains("a file of the records"), "{stderr}");
    assert_eq!(std::fs::read(&steps).unwrap(), before);
    // A convergence file that cannot be replaced stops the labels before either is written
    // (labels.csv was written, then the command failed on the other).
    let blocked = dir.join("blocked");
    std::fs::create_dir_all(blocked.join("labels_convergence.csv")).unwrap();
    let o = bait()
        .args(["label", study_fixture().to_str().unwrap(), "--out"])
        .arg(blocked.join("labels.csv"))
        .output()
        .unwrap();
    let stderr = input_error_stderr(&o, "");
    assert!(stderr.contains("not a regular file"), "{stderr}");
    assert!(!blocked.join("labels.csv").exists());
    // A labels file whose folder is a file, or cannot be written, is refused before the
    // labelling (it once failed only after labelling every step, minutes on a large folder).
    let file = dir.join("a-file");
    std::fs::write(&file, "").unwrap();
    let mut unwritable = vec![file.join("labels.csv")];
    if std::path::Path::new("/proc/self").exists() {
        unwritable.push("/proc/labels.csv".into());
    }
    for out in unwritable {
        let o = bait()
            .args(["label", study_fixture().to_str().unwrap(), "--out"])
            .arg(&out)
            .output()
            .unwrap();
        let stderr = input_error_stderr(&o, "");
        assert!(stderr.contains("--out"), "{stderr}");
        assert!(
            !String::from_utf8_lossy(&o.stdout).contains("human model from"),
            "labelled first"
        );
    }
}

#[test]
fn study_analyze_writes_the_report_and_rejects_a_folder_without_records() {
    let tmp = temp("study-cli");
    let dir = tmp.path();
    let out = dir.join("out");
    let o = bait()
        .args([
            "study",
            "analyze",
            study_fixture().to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "report.md",
        "stats.json",
        "details.json",
        "labels.csv",
        "figures/likert.png",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let o = bait()
        .args([
            "study",
            "analyze",
            empty.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(input_error_stderr(&o, "").contains("no steps.csv"));

    // `--with-bots` keeps simulated participants beside the people (they are left out
    // without it).
    let mixed = dir.join("mixed");
    let copied = std::process::Command::new("cp")
        .arg("-r")
        .arg(study_fixture())
        .arg(&mixed)
        .status()
        .unwrap();
    assert!(copied.success());
    let participants = std::fs::read_to_string(mixed.join("participants.csv")).unwrap();
    let marked: Vec<String> = participants
        .lines()
        .enumerate()
        .map(|(i, l)| match i {
            0 => format!("{l},bot"),
            _ => format!("{l},{}", i <= 3),
        })
        .collect();
    std::fs::write(mixed.join("participants.csv"), marked.join("\n") + "\n").unwrap();
    let kept = dir.join("kept");
    let o = bait()
        .args([
            "study",
            "analyze",
            mixed.to_str().unwrap(),
            "--with-bots",
            "--out",
        ])
        .arg(&kept)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report = std::fs::read_to_string(kept.join("report.md")).unwrap();
    assert!(
        report.contains("**3 of the 6 participants are simulated**"),
        "{report}"
    );
}

#[test]
fn reproduce_writes_every_output_and_only_the_timings_differ_between_thread_counts() {
    let tmp = temp("reproduce");
    let cfg = write_config(
        &tmp,
        "small.toml",
        "[experiment]\nsteps = 12\n[planner]\nsamples = 16\n[filter]\nn_phi = 4\nn_z = 10\n",
    );
    let run = |threads: &str| {
        let out = tmp.path().join(format!("threads-{threads}"));
        let o = bait()
            .args([
                "reproduce",
                "--trials",
                "3",
                "--episodes",
                "2",
                "--seed",
                "5",
                "--threads",
                threads,
            ])
            .arg("--config")
            .arg(&cfg)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        out
    };
    let (one, two) = (run("1"), run("2"));
    for f in [
        "config.toml",
        "summary.json",
        "stats.json",
        "report.md",
        "bait-adapt/steps.csv",
        "stackelberg/episodes.csv",
        "figures/lane_progress.svg",
    ] {
        let read = |dir: &std::path::Path| std::fs::read(dir.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
        assert!(read(&one) == read(&two), "{f} differs between 1 and 2 threads");
    }
    let report = std::fs::read_to_string(one.join("report.md")).unwrap();
    assert!(
        report.contains("## Findings of paper §V") && report.contains("`timing.md`"),
        "{report}"
    );
    let timing = std::fs::read_to_string(one.join("timing.md")).unwrap();
    for name in ["stackelberg", "bait-adapt", "transparent-assertive"] {
        assert!(
            timing.lines().any(|l| l.starts_with(&format!("| {name} |"))),
            "{timing}"
        );
    }
    assert!(one.join("timing.json").is_file() && one.join("figures/timing.png").is_file());
}

#[test]
fn an_output_folder_of_another_run_and_a_one_trial_reproduction_exit_2() {
    let tmp = temp("claimed");
    let small = "[experiment]\nsteps = 5\n";
    let (code, stderr, out) = run_with_config(tmp.path(), small);
    assert_eq!(code, 0, "{stderr}");
    // The same folder with another configuration: the user's choice of --out.
    let (code, stderr, _) = run_with_config(tmp.path(), "[experiment]\nsteps = 6\n");
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("different configuration"), "{stderr}");
    assert!(out.join("steps.csv").exists());
    // reproduce refuses one trial before it runs any (it once ran them all, then failed).
    let o = bait()
        .args(["reproduce", "--trials", "1", "--out"])
        .arg(tmp.path().join("one"))
        .output()
        .unwrap();
    let stderr = input_error_stderr(&o, "");
    assert!(stderr.contains("at least 2"), "{stderr}");
    assert!(!tmp.path().join("one").join("config.toml").exists());
}

#[test]
fn a_reproduction_whose_statistics_are_undefined_writes_its_report_and_says_so() {
    // Ten-step episodes: bait-infl and belief-entropy-stackelberg give the same total in every
    // trial, so their paired t-test is undefined. The run once failed at the end, with the
    // reason three times; now that test alone is marked, and every other one is computed.
    let tmp = temp("undefined");
    let cfg = write_config(&tmp, "tiny.toml", "[experiment]\nsteps = 10\n");
    let out = tmp.path().join("out");
    let o = bait()
        .args([
            "reproduce",
            "--trials",
            "2",
            "--episodes",
            "2",
            "--threads",
            "1",
            "--config",
        ])
        .arg(&cfg)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{stderr}");
    assert_eq!(stderr.matches("undefined because").count(), 1, "{stderr}");
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("| bait-infl ≈ belief-entropy-stackelberg | p > 0.05 | undefined | — (undefined) |"),
        "{report}"
    );
    assert_eq!(report.matches("— (undefined)").count(), 1, "{report}");
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("stats.json")).unwrap()).unwrap();
    let undefined = stats["undefined"].as_array().unwrap();
    assert_eq!(undefined.len(), 1, "{stats}");
    assert_eq!(undefined[0]["test"], "belief-entropy-stackelberg vs bait-infl");
    assert_eq!(stats["posthoc"].as_array().unwrap().len(), 9, "{stats}");
    assert!(
        stats["rm_anova"]["f"].as_f64().is_some_and(f64::is_finite),
        "{stats}"
    );
}

#[test]
fn a_reader_that_closes_the_pipe_ends_the_command_quietly() {
    // `bait label DIR | head -1` once panicked ("failed printing to stdout: Broken pipe").
    let tmp = temp("pipe");
    let mut child = bait()
        .arg("label")
        .arg(study_fixture())
        .arg("--out")
        .arg(tmp.path().join("labels"))
        .args(["--threads", "1"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

/// Every file under `dir`, recursively.
fn files_under(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let path = entry.path();
        if path.is_dir() {
            out.extend(files_under(&path));
        } else {
            out.push(path);
        }
    }
    out
}

#[test]
fn a_write_that_fails_leaves_no_temporary_file_behind() {
    // A file-size limit of 16 KiB (with SIGXFSZ ignored, so the write fails with EFBIG
    // instead of killing the process) lets the small files through and fails the records.
    let tmp = temp("fsize");
    let out = tmp.path().join("out");
    let o = Command::new("sh")
        .args(["-c", r#"trap "" XFSZ; ulimit -f 16; exec "$0" "$@""#])
        .arg(env!("CARGO_BIN_EXE_bait"))
        .args([
            "run",
            "--controller",
            "keep-lane",
            "--trials",
            "1",
            "--episodes",
            "3",
            "--threads",
            "1",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("File too large"), "{stderr}");
    let files = files_under(&out);
    assert!(files.iter().any(|f| f.ends_with("config.toml")), "{files:?}");
    let left: Vec<_> = files
        .iter()
        .filter(|f| f.to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(left.is_empty(), "temporary files left behind: {left:?}");
}

/// `bait <args…> --config <cfg> --out <out>`: (exit code, stderr).
fn bait_into(args: &[&str], cfg: &Path, out: &Path) -> (i32, String) {
    let o = bait()
        .args(args)
        .arg("--config")
        .arg(cfg)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

#[test]
fn a_folder_of_another_controller_is_refused_and_the_same_command_resumes() {
    // Shard names carry no controller: a run of keep-lane into a folder of bait-adapt's
    // shards once overwrote them and exited 0.
    let tmp = temp("controllers");
    let cfg = write_config(
        &tmp,
        "small.toml",
        "[experiment]\nsteps = 6\n[planner]\nsamples = 16\n[filter]\nn_phi = 4\nn_z = 10\n",
    );
    let run = |controller: &str, trials: &str, out: &Path| {
        let args = [
            "run",
            "--controller",
            controller,
            "--trials",
            trials,
            "--episodes",
            "2",
        ];
        bait_into(&args, &cfg, out)
    };
    let det2 = tmp.path().join("det2");
    let (code, stderr) = run("bait-adapt", "2", &det2);
    assert_eq!(code, 0, "{stderr}");
    let shards = || -> Vec<Vec<u8>> {
        (0..2)
            .map(|t| std::fs::read(det2.join("shards").join(format!("trial-{t:04}.json"))).unwrap())
            .collect()
    };
    let before = shards();
    let (code, stderr) = run("keep-lane", "2", &det2);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("holds a run of bait-adapt (this run: keep-lane); choose another --out or delete it"),
        "{stderr}"
    );
    // Another trial count is another configuration, whatever the controller.
    for controller in ["keep-lane", "bait-adapt"] {
        let (code, stderr) = run(controller, "3", &det2);
        assert_eq!(code, 2, "{stderr}");
        assert!(stderr.contains("different configuration"), "{stderr}");
    }
    assert_eq!(shards(), before, "a refused run leaves the shards alone");
    // The same command resumes: its shards are reused (a trial run again would have other
    // timings), and the one deleted is run again.
    std::fs::remove_file(det2.join("shards").join("trial-0001.json")).unwrap();
    let (code, stderr) = run("bait-adapt", "2", &det2);
    assert_eq!(code, 0, "{stderr}");
    assert_eq!(shards()[0], before[0]);

    // A reproduction (one sub-folder per controller) resumes and refuses a single controller.
    let paper = tmp.path().join("paper");
    let reproduce = ["reproduce", "--trials", "2", "--episodes", "2", "--threads", "1"];
    let (code, stderr) = bait_into(&reproduce, &cfg, &paper);
    assert_eq!(code, 0, "{stderr}");
    let shard = paper.join("bait-adapt").join("shards").join("trial-0001.json");
    std::fs::remove_file(&shard).unwrap();
    std::fs::remove_file(paper.join("report.md")).unwrap();
    let (code, stderr) = bait_into(&reproduce, &cfg, &paper);
    assert_eq!(code, 0, "{stderr}");
    assert!(shard.is_file() && paper.join("report.md").is_file());
    let (code, stderr) = run("bait-adapt", "2", &paper);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains(
            "holds a run of bait-adapt, bait-infl, bait-trust, belief-entropy-stackelberg, \
             stackelberg, transparent-assertive (this run: bait-adapt)"
        ),
        "{stderr}"
    );
    assert!(!paper.join("shards").exists() && !paper.join("episodes.csv").exists());
    // and a reproduction refuses a single controller's folder.
    let (code, stderr) = bait_into(&reproduce, &cfg, &det2);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("holds a run of bait-adapt (this run: "),
        "{stderr}"
    );
}

#[test]
fn records_with_a_line_that_never_ends_are_refused_naming_the_file_and_the_line() {
    // A steps.csv whose header line is followed by 1 GiB of zeros without a line break
    // (sparse: it takes no disk), as a file of garbage or a truncated copy may be: read whole
    // it took as much memory, and a larger one all of it; it is refused once a line passes
    // 1 MiB. (`bait label` finds records only as regular files, so this stands in for
    // /dev/zero.)
    let tmp = temp("label-endless");
    let car = tmp.path().join("car");
    std::fs::create_dir_all(&car).unwrap();
    let fixture = std::fs::read_to_string(study_fixture().join("bait-trust").join("steps.csv")).unwrap();
    let steps = car.join("steps.csv");
    std::fs::write(&steps, format!("{}\n", fixture.lines().next().unwrap())).unwrap();
    std::fs::OpenOptions::new()
        .write(true)
        .open(&steps)
        .unwrap()
        .set_len(1 << 30)
        .unwrap();
    for args in [&["label"][..], &["study", "analyze", "--out", "unused"]] {
        let o = bait()
            .args(args)
            .arg(&car)
            .current_dir(tmp.path())
            .output()
            .unwrap();
        let stderr = input_error_stderr(&o, &format!("{args:?}"));
        let want = format!(
            "{}: line 2: longer than 1 MiB: not a CSV file of rows",
            steps.display()
        );
        assert!(stderr.contains(&want), "{args:?}: {stderr}");
    }
    assert!(!car.join("labels.csv").exists());
    assert!(!tmp.path().join("unused").exists());
}

#[test]
fn label_says_a_folder_holds_no_recorded_steps_and_lists_the_reasons_it_rejected_sequences() {
    // An empty steps.csv (a `bait ros run` that saw no traffic) once got "no step could be
    // labelled (the reasons are listed above)" with nothing listed above.
    let tmp = temp("label-empty");
    let car = tmp.path().join("car");
    std::fs::create_dir_all(&car).unwrap();
    std::fs::write(car.join("steps.csv"), b"").unwrap();
    let o = bait().args(["label"]).arg(&car).output().unwrap();
    let stderr = input_error_stderr(&o, "");
    let want = format!(
        "{}: no step could be labelled: no step is recorded in {}",
        car.display(),
        car.join("steps.csv").display()
    );
    assert!(stderr.contains(&want), "{stderr}");
    assert!(!stderr.contains("listed above"), "{stderr}");
    // A sequence with a gap (its second step dropped) is rejected, and its reason listed.
    let fixture = std::fs::read_to_string(study_fixture().join("bait-trust").join("steps.csv")).unwrap();
    let rows: Vec<&str> = fixture
        .lines()
        .enumerate()
        .filter(|(i, l)| *i == 0 || (l.starts_with("bait-trust,0,") && !l.starts_with("bait-trust,0,0,1,")))
        .map(|(_, l)| l)
        .collect();
    std::fs::write(car.join("steps.csv"), rows.join("\n") + "\n").unwrap();
    let o = bait().args(["label"]).arg(&car).output().unwrap();
    let (stdout, stderr) = (
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr),
    );
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(stdout.contains("not labelled: bait-trust trial 0: "), "{stdout}");
    assert!(
        stderr.contains("no step could be labelled (the reasons are listed above)"),
        "{stderr}"
    );
    assert!(!car.join("labels.csv").exists());
}

#[test]
fn a_negative_number_is_a_bad_value_of_its_flag() {
    // clap read `-1` as an unknown flag: "unexpected argument '-1' found".
    for (cmd, flag, named) in [
        (&["run", "--controller", "keep-lane"][..], "--trials", "--trials"),
        (&["reproduce"], "--episodes", "--episodes"),
        (&["run", "--controller", "keep-lane"], "--seed", "--seed"),
        (&["ros", "demo"], "--period", "period"),
    ] {
        let o = bait().args(cmd).args([flag, "-1"]).output().unwrap();
        let stderr = input_error_stderr(&o, &format!("{cmd:?} {flag} -1"));
        assert!(
            stderr.contains(named) && !stderr.contains("unexpected argument"),
            "{stderr}"
        );
    }
}

/// The `unshare` arguments that give this user a network namespace of its own, if any can be
/// made here.
fn netns_args() -> Option<&'static [&'static str]> {
    [&["--net"][..], &["--map-root-user", "--net"]]
        .into_iter()
        .find(|args| {
            Command::new("unshare")
                .args(*args)
                .arg("true")
                .status()
                .is_ok_and(|s| s.success())
        })
}

/// The test `name` needs a network namespace and none can be created here: it fails, unless
/// `BAIT_ROS_SKIP_DDS_TESTS=1` lets the tests that need root skip loudly (as bait-ros's own DDS
/// tests do).
fn no_netns_here(name: &str) {
    bait_ros::netns::cannot_run_here(
        name,
        "cannot create a network namespace here (`unshare --net`); DDS never runs on the host's interfaces",
    );
}

/// A child process killed (and reaped) when dropped, also when an assertion fails first.
struct KillOnDrop(std::process::Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
fn ros_run_writes_records_with_their_header_lines_before_any_traffic_and_stops_on_sigterm() {
    // A node that saw no traffic once left 0-byte CSV files ("No columns to parse"). And
    // `kill` (SIGTERM, what systemd and a launch system send) once ended it mid-command: no
    // final stop, no final records.
    let Some(netns) = netns_args() else {
        no_netns_here(
            "ros_run_writes_records_with_their_header_lines_before_any_traffic_and_stops_on_sigterm",
        );
        return;
    };
    let tmp = temp("ros-empty");
    let run = tmp.path().join("run");
    let o = keep_lane_once().args(["--out"]).arg(&run).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // DDS only inside a network namespace of its own: the node's traffic never leaves it.
    let car = tmp.path().join("car");
    let log = tmp.path().join("ros.stderr");
    let mut node = KillOnDrop(
        Command::new("unshare")
            .args(netns)
            .arg("--")
            .arg(env!("CARGO_BIN_EXE_bait"))
            .args(["ros", "run", "--out"])
            .arg(&car)
            .stdout(std::process::Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .unwrap(),
    );
    // The node writes its records once as it starts, `ros_summary.json` last.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(120);
    while !car.join("ros_summary.json").exists() {
        if let Some(status) = node.0.try_wait().unwrap() {
            panic!(
                "bait ros run exited ({status}): {}",
                std::fs::read_to_string(&log).unwrap()
            );
        }
        assert!(std::time::Instant::now() < deadline, "no records after 120 s");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    // `unshare` runs the node in its own process, so the signal reaches the node.
    let killed = Command::new("kill")
        .args(["-TERM", &node.0.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let status = node.0.wait().unwrap();
    let stderr = std::fs::read_to_string(&log).unwrap();
    assert!(status.success(), "{status}: {stderr}");
    assert!(stderr.contains("bait ros: stopping"), "{stderr}");
    drop(node);
    let header = |path: PathBuf| {
        let text = std::fs::read_to_string(path).unwrap();
        format!("{}\n", text.lines().next().unwrap_or_default())
    };
    for file in ["steps.csv", "episodes.csv"] {
        let written = std::fs::read_to_string(car.join(file)).unwrap();
        assert_eq!(
            written,
            header(run.join(file)),
            "{file}: `bait run`'s header line alone"
        );
    }
    // The safety log holds the shutdown alone, written as the node stopped.
    let safety = std::fs::read_to_string(car.join("safety.csv")).unwrap();
    let lines: Vec<&str> = safety.lines().collect();
    assert_eq!(lines[0], "t,episode,step,event,detail");
    assert_eq!(lines.len(), 2, "{safety}");
    assert!(lines[1].contains(",shutdown,"), "{safety}");
}

#[test]
fn bench_measures_the_configuration_s_sizes_first() {
    // `bench --config` once timed the fixed paper sizes whatever the file said.
    let tmp = temp("bench-config");
    let cfg = write_config(
        &tmp,
        "small.toml",
        "[experiment]\nsteps = 3\n[planner]\nsamples = 7\n[filter]\nn_phi = 3\nn_z = 4\n",
    );
    let o = bait()
        .args(["bench", "--episodes", "1", "--json", "--config"])
        .arg(&cfg)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let rows = rows.as_array().unwrap();
    let sizes: Vec<(u64, u64, u64)> = rows
        .iter()
        .map(|r| {
            let n = |k: &str| r[k].as_u64().unwrap();
            (n("samples"), n("n_phi"), n("n_z"))
        })
        .collect();
    // The headline row, then the scaling rows (none of them equal to it).
    assert_eq!(sizes[0], (7, 3, 4));
    assert_eq!(sizes.len(), 1 + bait_lab::bench::DEFAULT_GRID.len());
    for (got, want) in sizes[1..].iter().zip(bait_lab::bench::DEFAULT_GRID) {
        assert_eq!(*got, (want.0 as u64, want.1 as u64, want.2 as u64));
    }
    for key in ["step_ms", "filter_ms", "plan_ms"] {
        assert!(
            rows[0][key]["median"].is_f64() && rows[0][key]["p99"].is_f64(),
            "{key}"
        );
    }
    assert!(rows[0]["ratio_to_paper"].is_f64() && rows[0]["threads"].as_u64() == Some(1));
    assert_eq!(rows[0]["steps"].as_u64(), Some(3));
}

#[test]
fn memory_refusals_name_the_config_file_and_its_sizes() {
    let tmp = temp("memory-file");
    let big = write_config(&tmp, "big.toml", "[filter]\nn_phi = 100000\nn_z = 100000\n");
    let out = tmp.path().join("out");
    for cmd in [
        &["run", "--controller", "keep-lane", "--out"][..],
        &["reproduce", "--out"],
        // A session of the study server or of the vehicle node holds one filter and planner.
        &["study", "serve", "--port", "0", "--db"],
        &["ros", "run", "--out"],
        &["ros", "demo", "--out"],
    ] {
        let o = bait()
            .args(cmd)
            .arg(&out)
            .arg("--config")
            .arg(&big)
            .output()
            .unwrap();
        let stderr = input_error_stderr(&o, &format!("{cmd:?}"));
        assert!(
            stderr.contains(&format!(
                "error: {}: invalid value for `filter.n_phi`: ",
                big.display()
            )),
            "{cmd:?}: {stderr}"
        );
        assert!(
            stderr.contains("`filter.n_phi` = 100000 × `filter.n_z` = 100000 particles"),
            "{stderr}"
        );
        assert!(
            stderr.contains(&format!("reduce `filter.n_phi` in {}", big.display())),
            "{stderr}"
        );
        assert!(!out.exists());
    }
    // Under an address-space limit (`ulimit -v`, as a batch job may run) the limit is what
    // is available: a run that fits the machine but not the limit is refused by name, not
    // aborted by the allocation (exit 134). The same for a cgroup's limit (unit-tested).
    let over_limit = write_config(
        &tmp,
        "over.toml",
        "[experiment]\ntrials = 2\nepisodes = 1\nsteps = 1\n[filter]\nn_phi = 4000\nn_z = 4000\n",
    );
    let o = std::process::Command::new("bash")
        .arg("-c")
        .arg("ulimit -v 1000000 && exec \"$0\" \"$@\"")
        .arg(env!("CARGO_BIN_EXE_bait"))
        .args(["run", "--controller", "keep-lane", "--threads", "1", "--out"])
        .arg(tmp.path().join("limited"))
        .arg("--config")
        .arg(&over_limit)
        .output()
        .unwrap();
    let stderr = input_error_stderr(&o, "ulimit -v");
    assert!(stderr.contains("invalid value for `filter."), "{stderr}");
    // A figure folder that cannot be made is refused before the rows run (it once failed
    // after all of them, exit 1, without naming the flag).
    let file = tmp.path().join("a-file");
    std::fs::write(&file, "x").unwrap();
    let o = bait().args(["bench", "--figure"]).arg(&file).output().unwrap();
    let stderr = input_error_stderr(&o, "");
    assert!(
        stderr.contains(&format!("--figure {}", file.display())),
        "{stderr}"
    );
    assert!(o.stdout.is_empty(), "no row ran");
    // The bench runs the file's sizes too, so it checks them first.
    let o = bait().args(["bench", "--config"]).arg(&big).output().unwrap();
    let stderr = input_error_stderr(&o, "");
    assert!(
        stderr.contains(&format!(
            "bench row K = 100, N_phi = 100000, N_z = 100000: {}: invalid value for `filter.n_phi`",
            big.display()
        )),
        "{stderr}"
    );
    // A size set by a flag names the flag, not the file: the bench plays `--episodes`.
    let long = write_config(&tmp, "long.toml", "[experiment]\nsteps = 30000\n");
    let o = bait()
        .args(["bench", "--episodes", "10000", "--config"])
        .arg(&long)
        .output()
        .unwrap();
    let stderr = input_error_stderr(&o, "");
    assert!(
        stderr.contains("error: --episodes 10000: bench row K = 100, N_phi = 20, N_z = 50: invalid value for `experiment.episodes`")
            && !stderr.contains("long.toml"),
        "{stderr}"
    );
    let small = write_config(&tmp, "small.toml", "[experiment]\nsteps = 10\n");
    let o = bait()
        .args([
            "run",
            "--controller",
            "keep-lane",
            "--trials",
            "100000000000",
            "--config",
        ])
        .arg(&small)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = input_error_stderr(&o, "");
    assert!(
        stderr.contains("error: --trials 100000000000: invalid value for `experiment.trials`")
            && stderr.contains("`experiment.trials` = 100000000000 × `experiment.episodes` = ")
            && !stderr.contains("small.toml"),
        "{stderr}"
    );
}

#[test]
fn stats_errors_name_the_line_say_a_file_has_no_rows_and_point_friedman_to_wilcoxon() {
    let tmp = temp("stats-errors");
    let stats = |test: &str, name: &str, csv: &str| -> (PathBuf, String) {
        let file = tmp.path().join(name);
        std::fs::write(&file, csv).unwrap();
        let o = bait().args(["stats", test]).arg(&file).output().unwrap();
        let stderr = input_error_stderr(&o, name);
        (file, stderr)
    };
    let (file, stderr) = stats(
        "anova",
        "nan.csv",
        "subject,condition,value\ns1,a,1\ns1,b,2\ns2,a,3\ns2,b,nan\n",
    );
    assert!(
        stderr.contains(&format!(
            "error: {}: line 5, column 3 (subject `s2`, condition `b`): value NaN is not a finite number",
            file.display()
        )),
        "{stderr}"
    );
    let (file, stderr) = stats(
        "wilcoxon",
        "inf.csv",
        "value,subject,condition\n1,s1,a\ninf,s1,b\n",
    );
    assert!(
        stderr.contains(&format!("error: {}: line 3, column 1 ", file.display())),
        "{stderr}"
    );
    for (name, csv) in [("header.csv", "subject,condition,value\n"), ("empty.csv", "")] {
        let (file, stderr) = stats("anova", name, csv);
        assert!(
            stderr.contains(&format!("error: {}: no data rows", file.display())),
            "{stderr}"
        );
        assert!(!stderr.contains("subjects"), "{stderr}");
    }
    let (_, stderr) = stats(
        "friedman",
        "two.csv",
        "subject,condition,value\ns1,a,1\ns1,b,2\ns2,a,3\ns2,b,1\ns3,a,2\ns3,b,5\n",
    );
    assert!(
        stderr.contains("Friedman's test needs at least 3 conditions")
            && stderr.contains("got 2")
            && stderr.contains("`wilcoxon`"),
        "{stderr}"
    );
    // One subject under 100 000 conditions (1.5 MB): before, every test reserved room for
    // the k(k - 1)/2 pairs and the process aborted on the allocation.
    let many: String = std::iter::once("subject,condition,value\n".to_string())
        .chain((0..100_000).map(|c| format!("s,c{c},{c}\n")))
        .collect();
    for test in ["wilcoxon", "friedman", "anova"] {
        let (_, stderr) = stats(test, "many.csv", &many);
        assert!(
            stderr.contains("100000 conditions: at most 1000 are analysed"),
            "{test}: {stderr}"
        );
    }
}

#[test]
fn study_export_names_the_database_and_prints_a_sqlite_error_once() {
    use bait_study::db::{StepExtras, StudyDb};
    let tmp = temp("study-export-errors");
    // A finished study of one participant, one episode of three steps, as the server writes
    // it; `robot_x` replaces the state's x at step 1.
    let make = |name: &str, robot_x: Option<f64>| -> PathBuf {
        let path = tmp.path().join(name);
        let mut cfg = bait::Config::default();
        cfg.experiment.steps = 3;
        let study = bait_study::Study::new(
            cfg,
            &bait_study::StudyOptions {
                episodes: 1,
                conditions: "scripted-merge".into(),
                ..bait_study::StudyOptions::default()
            },
        )
        .unwrap();
        let mut db = StudyDb::open(&path, &study.description()).unwrap();
        db.register("P01", "f", 30, "no", false, |_| vec!["scripted-merge".into()])
            .unwrap();
        let session = db.begin_session("P01", "test", 1, 0).unwrap();
        let kind = bait::control::ControllerKind::from_name("scripted-merge").unwrap();
        let trial = bait_lab::runner::run_trial(&study.cfg, kind, 0).unwrap();
        let e = &trial.episodes[0];
        let id = db
            .begin_episode(session, "P01", 1, "Vehicle A", "scripted-merge", 0, e.episode)
            .unwrap();
        for s in trial.steps.iter().filter(|s| s.episode == e.episode) {
            let mut s = s.clone();
            if s.step == 1 {
                s.robot_x = robot_x.unwrap_or(s.robot_x);
            }
            let car = |x, y, theta, v| bait::sim::VehicleState { x, y, theta, v };
            let extras = StepExtras {
                to: bait::sim::JointState {
                    robot: car(s.robot_x, s.robot_y, s.robot_theta, s.robot_v),
                    human: car(s.human_x, s.human_y, s.human_theta, s.human_v),
                },
                input: bait::sim::Control::new(s.human_steer, s.human_accel),
                input_samples: 1,
                invalid_inputs: 0,
                late_inputs: 0,
                latency_ms: 1.0,
                plan_ms: 1.0,
                filter_ms: 1.0,
            };
            db.insert_step(id, &s, &extras).unwrap();
        }
        db.finish_episode(id, e, &[]).unwrap();
        path
    };
    let export = |db: &Path| {
        let o = bait()
            .args(["study", "export", "--db"])
            .arg(db)
            .arg("--out")
            .arg(db.with_extension("export"))
            .output()
            .unwrap();
        (o.status.code(), String::from_utf8_lossy(&o.stderr).into_owned())
    };
    let good = make("good.sqlite", None);
    assert_eq!(export(&good), (Some(0), String::new()));

    // A bad cell: the file, the table, the row and the column (the file was not named).
    let bad = make("bad-cell.sqlite", Some(f64::INFINITY));
    assert_eq!(
        export(&bad),
        (
            Some(2),
            format!(
                "error: study database {}: table `steps`, row (episode_id 1, step 1), column `robot_x`: \
                 holds inf where a finite real number is expected\n",
                bad.display()
            )
        )
    );

    // A damaged file: the root page of `steps` overwritten. SQLite's message is said once
    // (its error's own cause, "Error code 11: database disk image is malformed", repeats it),
    // naming the file.
    let damaged = make("damaged.sqlite", None);
    let (root, page_size) = {
        let db = StudyDb::open_read_only(&damaged).unwrap();
        (
            db.count("SELECT rootpage FROM sqlite_master WHERE name = 'steps'")
                .unwrap(),
            db.count("PRAGMA page_size").unwrap(),
        )
    };
    let mut bytes = std::fs::read(&damaged).unwrap();
    let at = usize::try_from((root - 1) * page_size).unwrap();
    bytes[at..at + 8].fill(0xff);
    std::fs::write(&damaged, bytes).unwrap();
    let (code, stderr) = export(&damaged);
    assert_eq!(code, Some(2), "a damaged file is a bad input: {stderr}");
    assert_eq!(
        stderr,
        format!(
            "error: study database {}: database disk image is malformed\n",
            damaged.display()
        )
    );
}

/// A `bait study serve --port 0` child on `db` with `args`, and what it printed up to the
/// database line; killed when dropped (also when a test fails).
struct StudyServer {
    child: KillOnDrop,
    lines: Vec<String>,
}

impl StudyServer {
    fn start(db: &Path, args: &[&str]) -> Self {
        Self::start_with_stderr(db, args, std::process::Stdio::null())
    }

    /// [`StudyServer::start`] with the server's standard error going to `stderr`.
    fn start_with_stderr(db: &Path, args: &[&str], stderr: std::process::Stdio) -> Self {
        use std::io::BufRead;
        let mut server = Self {
            child: KillOnDrop(
                bait()
                    .args(["study", "serve", "--port", "0", "--db"])
                    .arg(db)
                    .args(args)
                    .stdout(std::process::Stdio::piped())
                    .stderr(stderr)
                    .spawn()
                    .unwrap(),
            ),
            lines: Vec::new(),
        };
        let stdout = std::io::BufReader::new(server.child.0.stdout.take().unwrap());
        for line in stdout.lines() {
            let line = line.unwrap();
            let last = line.starts_with("database: ");
            server.lines.push(line);
            if last {
                return server;
            }
        }
        panic!(
            "`bait study serve {args:?}` stopped having printed {:?}",
            server.lines
        );
    }

    /// The URL of the `study page:` line.
    fn url(&self) -> String {
        let line = self.lines.iter().find(|l| l.starts_with("study page: ")).unwrap();
        line.split_whitespace().nth(2).unwrap().to_string()
    }
}

#[test]
fn a_bot_that_cannot_reach_the_server_names_the_address() {
    // It said only "a new bot (bot-…): IO error: Connection refused".
    let o = bait()
        .args(["study", "bot", "--url", "http://127.0.0.1:1"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("cannot reach the study server at ws://127.0.0.1:1/ws"),
        "{stderr}"
    );
}

#[test]
fn study_serve_stops_on_sigterm_as_on_ctrl_c_with_the_database_closed() {
    let tmp = temp("study-serve-sigterm");
    let db = tmp.path().join("study.sqlite");
    // Its log goes to a pipe whose reader is gone (`serve 2>&1 | head`, a stopped `tee`): the
    // line it writes as it stops once panicked (exit code 101).
    let mut server = StudyServer::start_with_stderr(&db, &[], std::process::Stdio::piped());
    drop(server.child.0.stderr.take());
    // The open database has its write-ahead log beside it while the server runs.
    let wal = tmp.path().join("study.sqlite-wal");
    assert!(wal.exists(), "no {} while serving", wal.display());
    // `kill` (SIGTERM, also what systemd and docker send) once ended the process without
    // closing the database: the log stayed beside the file, and a copy of the file alone
    // lacked what the log held.
    let killed = std::process::Command::new("kill")
        .args(["-TERM", &server.child.0.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let status = server.child.0.wait().unwrap();
    assert!(status.success(), "{status}");
    assert!(!wal.exists(), "{} left behind", wal.display());
}

#[test]
fn study_serve_on_every_interface_prints_a_url_a_browser_opens() {
    use std::io::{Read, Write};
    let tmp = temp("study-serve-host");
    // It printed http://0.0.0.0:PORT/, which a browser cannot open.
    let any = StudyServer::start(&tmp.path().join("any.sqlite"), &["--host", "0.0.0.0"]);
    let printed = any.lines.join("\n");
    assert!(!printed.contains("http://0.0.0.0"), "{printed}");
    let url = any.url();
    let port = url
        .strip_prefix("http://127.0.0.1:")
        .and_then(|rest| rest.strip_suffix('/'))
        .unwrap_or_else(|| panic!("{printed}"));
    assert_eq!(any.lines[0], format!("study page: {url} on this machine"));
    assert_eq!(
        any.lines[1],
        format!(
            "listening on all interfaces (0.0.0.0:{port}): from another machine, open \
             http://<this machine's address>:{port}/"
        )
    );
    // The URL opens the page.
    let mut http = std::net::TcpStream::connect(format!("127.0.0.1:{port}")).unwrap();
    http.write_all(b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n")
        .unwrap();
    let mut response = String::new();
    http.read_to_string(&mut response).unwrap();
    assert!(response.starts_with("HTTP/1.1 200"), "{response}");
    assert!(response.ends_with(bait_study::server::INDEX_HTML), "{response}");
    drop(any);

    // Loopback is the default, its URL printed as it is.
    let local = StudyServer::start(&tmp.path().join("local.sqlite"), &[]);
    let url = local.url();
    assert!(url.starts_with("http://127.0.0.1:"), "{url}");
    assert_eq!(local.lines[0], format!("study page: {url}"));
    assert!(!local.lines.join("\n").contains("all interfaces"));
}

#[test]
fn study_bot_runs_new_participants_each_time_and_names_them() {
    let tmp = temp("study-bot-again");
    let cfg = write_config(&tmp, "small.toml", "[experiment]\nsteps = 3\n");
    let server = StudyServer::start(
        &tmp.path().join("study.sqlite"),
        &[
            "--episodes",
            "1",
            "--conditions",
            "scripted-merge",
            "--step-ms",
            "5",
            "--countdown-ms",
            "0",
            "--config",
            cfg.to_str().unwrap(),
        ],
    );
    let url = server.url();
    // A second run once found bot-0 and bot-1 done and drove nothing, without a word.
    for ids in [["bot-0", "bot-1"], ["bot-2", "bot-3"]] {
        let o = bait()
            .args(["study", "bot", "--url", &url, "--participants", "2"])
            .output()
            .unwrap();
        let stdout = success_stdout(&o);
        // Each bot drives the practice and the condition's episode.
        assert!(stdout.starts_with("2/2 bots finished: 4 episodes, "), "{stdout}");
        // In the order the server registered them, which is either.
        let [a, b] = ids;
        assert!(
            stdout.contains(&format!("\nparticipants: {a}, {b}\n"))
                || stdout.contains(&format!("\nparticipants: {b}, {a}\n")),
            "{stdout}"
        );
    }
}

#[test]
fn an_output_folder_that_is_a_file_is_refused_as_the_flags_bad_value() {
    // Each once failed late with exit code 1 and a bare "File exists" or "Not a directory".
    let tmp = temp("out-file");
    let file = tmp.path().join("my.toml");
    std::fs::write(&file, "").unwrap();
    let under = file.join("sub");
    let commands: [&[&str]; 8] = [
        &["run", "--controller", "keep-lane"],
        &["reproduce"],
        &["sweep", "grid.toml"],
        &["sweep", "slurm", "grid.toml", "--array-size", "2"],
        &["study", "analyze", "export"],
        &["study", "export", "--db", "study.sqlite"],
        &["ros", "run"],
        &["ros", "demo"],
    ];
    for args in commands {
        for out in [&file, &under] {
            let o = bait()
                .current_dir(tmp.path())
                .args(args)
                .arg("--out")
                .arg(out)
                .output()
                .unwrap();
            let stderr = input_error_stderr(&o, &format!("{args:?} --out {}", out.display()));
            assert!(
                stderr.contains("--out") && stderr.contains(&format!("{} is not a folder", file.display())),
                "{args:?}: {stderr}"
            );
        }
    }
    assert_eq!(std::fs::read(&file).unwrap(), b"", "the file is left as it was");
}

#[test]
fn a_reproduction_killed_at_any_moment_resumes_to_the_same_bytes() {
    // SIGKILL, not a simulated interruption: the process dies wherever it is (a trial, a
    // shard's atomic write, the statistics, a figure, the report), six times over, and the
    // same command then finishes the run with the files of an uninterrupted one.
    let tmp = temp("killed");
    let config = write_config(
        &tmp,
        "small.toml",
        "[experiment]\ntrials = 4\nepisodes = 2\nsteps = 12\n[planner]\nsamples = 16\n[filter]\nn_phi = 5\nn_z = 8\n",
    );
    let reproduce = |out: &Path| {
        let mut c = bait();
        c.args(["reproduce", "--threads", "2", "--config"])
            .arg(&config)
            .arg("--out")
            .arg(out)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped());
        c
    };
    let full = tmp.path().join("full");
    let started = std::time::Instant::now();
    success_stdout(&reproduce(&full).output().unwrap());
    let whole = started.elapsed();

    let killed = tmp.path().join("killed");
    for fraction in [0.1, 0.25, 0.4, 0.55, 0.7, 0.85] {
        let mut child = reproduce(&killed).spawn().unwrap();
        std::thread::sleep(whole.mul_f64(fraction));
        // A run that got to its end first is fine: the next one has nothing left to do.
        let _ = child.kill();
        child.wait().unwrap();
    }
    // The trials whose shards the kills left are taken from them, not run again: each such
    // shard is not written again (the same modification time).
    let shards = |root: &Path| -> Vec<(PathBuf, std::time::SystemTime)> {
        files_under(root)
            .into_iter()
            .filter(|p| {
                p.components().any(|c| c.as_os_str() == "shards")
                    && p.extension().is_some_and(|e| e == "json")
            })
            .map(|p| {
                let modified = std::fs::metadata(&p).and_then(|m| m.modified()).unwrap();
                (p, modified)
            })
            .collect()
    };
    let survived = shards(&killed);
    assert!(!survived.is_empty(), "the kills left no shard to resume from");
    success_stdout(&reproduce(&killed).output().unwrap());
    for (p, modified) in &survived {
        let now = std::fs::metadata(p).and_then(|m| m.modified()).unwrap();
        assert_eq!(&now, modified, "{} was written again, not resumed", p.display());
    }

    // The same files, no half-written one left behind, and the same bytes in every file that
    // holds no wall-clock time.
    let relative = |root: &Path| {
        let mut files: Vec<PathBuf> = files_under(root)
            .into_iter()
            .map(|p| p.strip_prefix(root).unwrap().to_path_buf())
            .collect();
        files.sort();
        files
    };
    let (after_kills, uninterrupted) = (relative(&killed), relative(&full));
    let left_behind: Vec<_> = after_kills
        .iter()
        .filter(|p| !uninterrupted.contains(p))
        .collect();
    let missing: Vec<_> = uninterrupted
        .iter()
        .filter(|p| !after_kills.contains(p))
        .collect();
    assert!(
        left_behind.is_empty() && missing.is_empty(),
        "left behind: {left_behind:?}; missing: {missing:?}"
    );
    let timed = |p: &Path| {
        p.components().any(|c| c.as_os_str() == "shards")
            || p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with("timing"))
    };
    let compared: Vec<_> = relative(&full).into_iter().filter(|p| !timed(p)).collect();
    assert!(compared.len() > 20, "{compared:?}");
    for p in compared {
        assert!(
            std::fs::read(full.join(&p)).unwrap() == std::fs::read(killed.join(&p)).unwrap(),
            "{} differs after the kills",
            p.display()
        );
    }
}
