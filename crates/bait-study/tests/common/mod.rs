//! Shared helpers of the study's integration tests: a small study on a temporary database,
//! served in-process on 127.0.0.1, port 0.

#![allow(dead_code)]

use bait::Config;
use bait_study::server::Server;
use bait_study::{Study, StudyOptions};
use std::path::PathBuf;

/// A fresh temporary folder.
pub fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("bait-study-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A short study: `steps` steps per episode, `episodes` per condition.
pub fn small_study(conditions: &str, episodes: usize, steps: usize, step_ms: u64) -> Study {
    let mut cfg = Config::default();
    cfg.experiment.steps = steps;
    Study::new(
        cfg,
        &StudyOptions {
            episodes,
            conditions: conditions.into(),
            step_ms,
            countdown_ms: 0,
            max_permutations: 24,
        },
    )
    .unwrap()
}

/// Starts a server on 127.0.0.1:0.
pub async fn serve(db: &std::path::Path, study: Study) -> Server {
    Server::start(db, "127.0.0.1", 0, study).await.unwrap()
}
