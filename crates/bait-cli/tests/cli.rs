//! The `bait` binary as a user meets it: bad configurations exit with code 2 and an error
//! naming the field, without writing anything; a small run writes its records.

use std::path::PathBuf;
use std::process::Command;

fn bait() -> Command {
    Command::new(env!("CARGO_BIN_EXE_bait"))
}

fn temp(name: &str) -> PathBuf {
    let p = std::env::temp_dir().join(format!("bait-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&p);
    p
}

fn run_with_config(name: &str, toml: &str) -> (i32, String, PathBuf) {
    let dir = temp(name);
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("bad.toml");
    std::fs::write(&cfg, toml).unwrap();
    let out = dir.join("out");
    let o = bait()
        .args([
            "run",
            "--controller",
            "keep-lane",
            "--trials",
            "1",
            "--episodes",
            "1",
            "--config",
        ])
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
        let (code, stderr, out) = run_with_config(name, toml);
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
fn unknown_controller_exits_2() {
    let o = bait().args(["run", "--controller", "nope"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("keep-lane"));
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
    let out = temp("run");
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
            "3",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "config.toml",
        "episodes.csv",
        "steps.csv",
        "timing.csv",
        "summary.json",
    ] {
        assert!(out.join(f).exists(), "{f}");
    }
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    let t1 = &summary["controllers"]["scripted-merge"]["table1"];
    for m in ["phi_bce", "phi_mse", "z_mse", "z_cos", "ade_1", "ade_h", "fde_h"] {
        assert!(t1[m]["mean"].as_f64().is_some_and(f64::is_finite), "{m}");
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn stats_runs_on_a_long_format_csv_and_rejects_a_broken_one() {
    let fixture = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../bait-lab/tests/fixtures/stats/small_8x3.csv"
    );
    for test in ["anova", "friedman", "wilcoxon"] {
        let o = bait().args(["stats", test, fixture, "--json"]).output().unwrap();
        assert!(
            o.status.success(),
            "{test}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert!(v.is_object(), "{test}");
    }
    let dir = temp("stats");
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.csv");
    std::fs::write(&bad, "subject,condition,value\ns1,a,1\ns1,b,2\ns2,a,3\n").unwrap();
    let o = bait().args(["stats", "anova"]).arg(&bad).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("s2"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

fn study_fixture() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../bait-lab/tests/fixtures/study")
}

#[test]
fn label_writes_labels_and_convergence_and_rejects_a_bad_label_config() {
    let dir = temp("label-cli");
    std::fs::create_dir_all(&dir).unwrap();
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
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains("Table I of the filter"), "{stdout}");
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
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("label.lambda_z"));
    let o = bait()
        .args(["label", dir.join("nothing").to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn study_analyze_writes_the_report_and_rejects_a_folder_without_records() {
    let dir = temp("study-cli");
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
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no steps.csv"));
    std::fs::remove_dir_all(&dir).unwrap();
}
