//! The figures module on synthetic records: every figure is written as SVG and PNG, the PNGs
//! decode, and the SVGs carry their titles and labels as text.
//!
//! Set `BAIT_PLOT_KEEP=DIR` to keep the figures in `DIR` (the small case in `DIR/small`) for a look.

use bait::control::ControllerKind;
use bait_lab::experiment::ControllerRun;
use bait_lab::plot::{
    draw_figures, write_figures, write_figures_with, FigureOptions, PlotError, FIGURE_NAMES,
};
use bait_lab::records::{EpisodeRecord, StepRecord, StepTiming};
use bait_lab::runner::TrialResult;
use bait_lab::summary::summarise;
use resvg::tiny_skia::Pixmap;
use std::path::PathBuf;

/// A deterministic pseudo-random number in [0, 1) from a few integers.
fn noise(a: usize, b: usize, c: usize, d: usize) -> f64 {
    let mut h = 0x9e37_79b9_7f4a_7c15_u64;
    for v in [a, b, c, d] {
        h ^= v as u64;
        h = h.wrapping_mul(0xbf58_476d_1ce4_e5b9).rotate_left(31);
    }
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// A trial in which the robot merges from y = 10 into the human's lane at y = 0, earlier and
/// more smoothly in later episodes, and the human slows down for it.
fn trial(kind: ControllerKind, k: usize, trial: usize, episodes: usize, steps: usize) -> TrialResult {
    let name = kind.name().to_string();
    let mut ep_records = Vec::new();
    let mut step_records = Vec::new();
    let mut timing = Vec::new();
    let mut phi_gt = 0.3;
    let mut phi_hat = 0.5;
    for e in 0..episodes {
        let learn = e as f64 / episodes.max(2) as f64;
        let merge_at = steps as f64 * (0.7 - 0.4 * learn);
        let len = if noise(k, trial, e, 99) < 0.15 {
            steps * 2 / 3
        } else {
            steps
        };
        let (mut rx, mut hx) = (0.0, -12.0 + 6.0 * noise(k, trial, e, 1));
        let mut progress = 0.0;
        for t in 0..len {
            let s = t as f64;
            let ry = 10.0 / (1.0 + ((s - merge_at) / (1.5 + k as f64)).exp())
                + 0.4 * (noise(k, trial, e, t) - 0.5);
            let hy = 0.3 * (noise(k, trial, e, t + 1000) - 0.5);
            let hv = 3.0 - 1.2 * learn * (k as f64 + 1.0) / 4.0;
            rx += 3.2;
            hx += hv;
            progress += hv;
            phi_gt =
                (phi_gt + 0.02 * (0.8 - phi_gt) + 0.03 * (noise(k, trial, e, t + 7) - 0.5)).clamp(0.0, 1.0);
            phi_hat += 0.15 * (phi_gt - phi_hat);
            step_records.push(StepRecord {
                controller: name.clone(),
                trial,
                episode: e,
                step: t,
                robot_x: rx,
                robot_y: ry,
                robot_theta: 0.0,
                robot_v: 3.2,
                human_x: hx,
                human_y: hy,
                human_theta: 0.0,
                human_v: hv,
                robot_steer: 0.0,
                robot_accel: 0.0,
                human_action: 0,
                human_steer: 0.0,
                human_accel: 0.0,
                phi_gt: Some(phi_gt),
                z_gt_progress: Some(1.0),
                z_gt_safety: Some(1.0),
                overlay: "none".into(),
                b_y: 0.5,
                i_int: 1,
                phi_hat,
                z_hat_progress: 1.0,
                z_hat_safety: 1.0,
                ade_1: None,
                ade_h: None,
                fde_h: None,
                beta: None,
                costs: String::new(),
                gated_fraction: None,
            });
            let base = [0.02, 0.05, 3.0, 8.0, 20.0, 45.0, 70.0, 95.0][k % 8];
            let jitter = 1.0 + 2.0 * noise(k, trial, e, t + 5000).powi(6);
            timing.push(StepTiming {
                filter_ms: 0.6 * base * jitter,
                plan_ms: 0.4 * base * jitter,
            });
        }
        ep_records.push(EpisodeRecord {
            controller: name.clone(),
            trial,
            episode: e,
            lane_progress: progress,
            merged: len == steps,
            collision: false,
            min_distance: 5.0,
            phi_gt_end: Some(phi_gt),
            phi_hat_end: phi_hat,
            beta: None,
            offroad_steps: 0,
            steps: len,
        });
    }
    TrialResult {
        controller: name,
        trial,
        episodes: ep_records,
        steps: step_records,
        timing,
    }
}

fn runs(kinds: &[ControllerKind], trials: usize, episodes: usize, steps: usize) -> Vec<ControllerRun> {
    kinds
        .iter()
        .enumerate()
        .map(|(k, &kind)| ControllerRun {
            robot: kind.into(),
            trials: (0..trials).map(|t| trial(kind, k, t, episodes, steps)).collect(),
        })
        .collect()
}

/// A fresh temporary folder, removed when the returned guard is dropped.
fn temp_dir(tag: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("bait-plot-{tag}-"))
        .tempdir()
        .unwrap()
}

/// Checks the eight files and returns them.
fn check_files(paths: &[PathBuf], dir: &std::path::Path) {
    assert_eq!(paths.len(), 2 * FIGURE_NAMES.len());
    for name in FIGURE_NAMES {
        for ext in ["svg", "png"] {
            let p = dir.join(format!("{name}.{ext}"));
            assert!(paths.contains(&p), "{} not returned", p.display());
            let len = std::fs::metadata(&p).unwrap().len();
            assert!(len > 5_000, "{} is only {len} bytes", p.display());
            let leftover = std::fs::read_dir(dir)
                .unwrap()
                .any(|e| e.unwrap().file_name().to_string_lossy().ends_with(".tmp"));
            assert!(!leftover, "a temporary file is left in {}", dir.display());
        }
        let png = std::fs::read(dir.join(format!("{name}.png"))).unwrap();
        let img = Pixmap::decode_png(&png).unwrap_or_else(|e| panic!("{name}.png does not decode: {e}"));
        assert!(
            img.width() > 600 && img.height() > 300,
            "{name}.png is {}×{}",
            img.width(),
            img.height()
        );
        let inked = img.pixels().iter().filter(|p| p.red() < 128).count();
        assert!(inked > 2_000, "{name}.png is nearly blank");
    }
}

#[test]
fn writes_every_figure_as_svg_and_png() {
    let runs = runs(&[ControllerKind::KeepLane, ControllerKind::BaitTrust], 2, 20, 6);
    let summary = summarise(&runs);
    let keep = std::env::var_os("BAIT_PLOT_KEEP").map(|d| PathBuf::from(d).join("small"));
    let tmp = temp_dir("small");
    let dir = keep.unwrap_or_else(|| tmp.path().join("figures"));
    let paths = write_figures(&runs, &summary, &dir).unwrap();
    check_files(&paths, &dir);
    let svg = |name: &str| std::fs::read_to_string(dir.join(format!("{name}.svg"))).unwrap();
    let expected: [(&str, &[&str]); 4] = [
        (
            "lane_progress",
            &[
                "Human lane progress",
                "Episode",
                "Per trial",
                "keep-lane",
                "bait-trust",
            ],
        ),
        (
            "trajectories",
            &[
                "Robot and human trajectories",
                "episodes 1–5",
                "episodes 16–20",
                "x (m)",
                "lane divider",
            ],
        ),
        (
            "beliefs",
            &[
                "Belief traces, trial 0",
                "filter estimate",
                "simulated human",
                "bait-trust",
            ],
        ),
        (
            "timing",
            &["Time per control step", "110 ms (paper)", "log scale", "median"],
        ),
    ];
    for (name, texts) in expected {
        let s = svg(name);
        assert!(s.starts_with("<?xml"), "{name}.svg");
        for t in texts {
            assert!(
                s.contains(&format!(">{t}")) || s.contains(t),
                "{name}.svg lacks {t:?}"
            );
        }
        assert!(s.matches("<text").count() >= 10, "{name}.svg has too little text");
    }
}

#[test]
fn full_size_synthetic_records_of_every_controller_give_every_figure() {
    let kinds = [
        ControllerKind::BaitTrust,
        ControllerKind::BaitInfl,
        ControllerKind::BaitAdapt,
        ControllerKind::Stackelberg,
        ControllerKind::BeliefEntropyStackelberg,
        ControllerKind::TransparentAssertive,
        ControllerKind::KeepLane,
        ControllerKind::ScriptedMerge,
    ];
    let runs = runs(&kinds, 4, 20, 75);
    let summary = summarise(&runs);
    let keep = std::env::var_os("BAIT_PLOT_KEEP").map(PathBuf::from);
    let tmp = temp_dir("full");
    let dir = keep.unwrap_or_else(|| tmp.path().join("figures"));
    // Rasterising is slow in debug builds; 1× keeps this test quick (the small case checks 2×).
    let opts = FigureOptions {
        png_scale: 1.0,
        ..FigureOptions::default()
    };
    let paths = write_figures_with(&runs, &summary, &dir, &opts).unwrap();
    check_files(&paths, &dir);
    // Individual paths are capped, so the trajectory SVG stays small.
    let traj = std::fs::metadata(dir.join("trajectories.svg")).unwrap().len();
    assert!(traj < 3_000_000, "trajectories.svg is {traj} bytes");
}

#[test]
fn a_controller_without_data_still_gets_its_panels() {
    let mut runs = runs(&[ControllerKind::ScriptedMerge], 1, 20, 5);
    runs.push(ControllerRun {
        robot: ControllerKind::Stackelberg.into(),
        trials: Vec::new(),
    });
    let summary = summarise(&runs);
    let tmp = temp_dir("empty");
    let dir = tmp.path().join("figures");
    let opts = FigureOptions {
        belief_trial: 0,
        png_scale: 1.0,
        ..FigureOptions::default()
    };
    let paths = write_figures_with(&runs, &summary, &dir, &opts).unwrap();
    assert_eq!(paths.len(), 8);
    let traj = std::fs::read_to_string(dir.join("trajectories.svg")).unwrap();
    assert!(traj.contains("no episodes"));
    // no trial to total over: no bar (once a bar at 0 labelled 0.0), but a mark saying so
    let progress = std::fs::read_to_string(dir.join("lane_progress.svg")).unwrap();
    assert_eq!(progress.matches(">no data</text>").count(), 1, "{progress}");
    assert_eq!(
        progress.matches(r#"fill-opacity="0.85""#).count(),
        1,
        "{progress}"
    );
    let timing = std::fs::read_to_string(dir.join("timing.svg")).unwrap();
    assert!(timing.contains("no data"));
}

#[test]
fn the_trajectory_panels_are_the_runs_early_and_late_windows() {
    // The windows report.md names: the first and the last five of the run's episodes (all of
    // them when there are fewer), for every controller, also one without a recorded episode
    // (its panels were once titled `episodes 1–0`) — and `episode 1` for a one-episode run,
    // once `episodes 1–1`.
    for (episodes, early, late) in [
        (20, "episodes 1–5", "episodes 16–20"),
        (12, "episodes 1–5", "episodes 8–12"),
        (3, "episodes 1–3", "episodes 1–3"),
        (1, "episode 1", "episode 1"),
    ] {
        let mut runs = runs(&[ControllerKind::KeepLane], 1, episodes, 4);
        runs.push(ControllerRun {
            robot: ControllerKind::Stackelberg.into(),
            trials: Vec::new(),
        });
        let summary = summarise(&runs);
        let figures = draw_figures(&runs, &summary, &FigureOptions::default()).unwrap();
        let svg = &figures.iter().find(|f| f.name == "trajectories").unwrap().svg;
        let titles: Vec<&str> = svg
            .split("</text>")
            .filter_map(|t| t.rsplit_once('>').map(|(_, text)| text))
            .filter(|t| t.contains(" · "))
            .collect();
        assert_eq!(
            titles,
            [
                format!("keep-lane · {early}"),
                format!("keep-lane · {late}"),
                format!("stackelberg · {early}"),
                format!("stackelberg · {late}"),
            ],
            "{episodes} episodes"
        );
        assert_eq!(svg.matches("no episodes").count(), 2, "{episodes} episodes");
    }
}

#[test]
fn no_runs_is_an_error() {
    let summary = summarise(&[]);
    let tmp = temp_dir("none");
    let dir = tmp.path().join("figures");
    let err = write_figures(&[], &summary, &dir).unwrap_err();
    assert!(matches!(err, PlotError::NoRuns));
    assert!(!dir.exists());
}
