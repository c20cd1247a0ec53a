//! `bait study`: the live user study of paper §VI. A person drives the human car in the
//! browser (a wheel and pedals through the Gamepad API, or the keyboard) against BAIT,
//! episode after episode, one controller after another in counterbalanced order, and rates
//! each controller on the paper's four Likert items.
//!
//! - [`server`]: the axum server (the page, embedded in the binary, and the websocket);
//! - [`driver`]: one participant's protocol and the closed loop, [`bait::session::Session`];
//! - [`physics`]: the person's continuous input, integrated with sub-steps, and the one
//!   action per Δt the model sees;
//! - [`db`]: the SQLite database (WAL, one transaction per step);
//! - [`protocol`]: the websocket messages;
//! - [`counterbalance`]: the condition orders;
//! - [`bot`]: simulated participants (the simulated human of `bait run`) over the same
//!   protocol, for end-to-end tests and load;
//! - [`export`]: the database as `bait run`'s CSV files plus the Likert answers.

/// A line of the server's log on standard error that never panics: `eprintln!` panics when
/// standard error is a pipe whose reader has gone (`bait study serve 2>&1 | tee log`, and
/// `tee` is stopped), which would take a participant's session, or the shutdown, down with it.
macro_rules! log_line {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr().lock(), $($arg)*);
    }};
}
pub(crate) use log_line;

pub mod bot;
pub mod counterbalance;
pub mod db;
pub mod driver;
pub mod export;
pub mod physics;
pub mod protocol;
pub mod server;

use bait::control::ControllerKind;
use bait::Config;
use counterbalance::Counterbalance;

/// Why a study command failed.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// A bad option or file given by the user (exit code 2).
    #[error("{0}")]
    Input(String),
    /// The configuration's sizes would not fit in memory (exit code 2).
    #[error(transparent)]
    Memory(#[from] bait_lab::budget::MemoryError),
    /// The database.
    #[error(transparent)]
    Db(#[from] db::DbError),
    /// Writing the export.
    #[error(transparent)]
    Write(#[from] bait_lab::records::WriteError),
    /// A network or file failure.
    #[error("{0}")]
    Io(String),
}

impl StudyError {
    /// The failure was caused by the user's input (a flag, a file, the database file): the
    /// command line exits with code 2.
    pub fn is_input(&self) -> bool {
        match self {
            StudyError::Input(_) | StudyError::Memory(_) => true,
            StudyError::Db(e) => e.is_input(),
            StudyError::Write(_) | StudyError::Io(_) => false,
        }
    }
}

/// The largest `--max-missed-steps` (0 turns the rule off).
pub const MAX_MISSED_STEPS: usize = 1_000_000;

/// The largest `--max-connections`: each connection holds a thread of its own.
pub const MAX_CONNECTIONS: usize = 4096;

/// The study a server runs.
#[derive(Debug, Clone)]
pub struct Study {
    /// The configuration (the same as the simulation's; `experiment.episodes` is the
    /// episodes per condition).
    pub cfg: Config,
    /// The conditions (controllers).
    pub conditions: Vec<ControllerKind>,
    /// Episodes per condition.
    pub episodes: usize,
    /// Wall-clock length of one Δt (ms).
    pub step_ms: u64,
    /// Countdown before each episode (ms).
    pub countdown_ms: u64,
    /// How long the server waits for the client's `episode_done` (ms).
    pub episode_done_timeout_ms: u64,
    /// A connection from which nothing arrives for this long (no message, no answer to the
    /// server's pings, sent every quarter of it) is closed (ms): a frozen or half-open
    /// client's session ends as a lost connection (the open episode is aborted, to be played
    /// again on resuming) instead of playing on without input.
    pub idle_timeout_ms: u64,
    /// How much longer than `step_ms` a step waits for the client's first input (ms).
    pub input_grace_ms: u64,
    /// An episode in which this many step windows in a row close without any input is
    /// interrupted and driven again (0: never): a page that stopped running while its socket
    /// stays open (the browser still answers pings) would otherwise have its episodes
    /// stored as driven.
    pub max_missed_steps: usize,
    /// Websocket connections served at once; a further one is told the server is busy and
    /// closed (each served one holds a thread with a filter and a planner).
    pub max_connections: usize,
    /// The condition orders.
    pub counterbalance: Counterbalance,
}

/// The options of a study, as the command line gives them.
#[derive(Debug, Clone)]
pub struct StudyOptions {
    /// Episodes per condition.
    pub episodes: usize,
    /// Controller names, comma-separated.
    pub conditions: String,
    /// Wall-clock length of one Δt (ms).
    pub step_ms: u64,
    /// Countdown before each episode (ms).
    pub countdown_ms: u64,
    /// A step closes `step_ms` after its message, but not before the client's first input
    /// for it has arrived, waiting at most this much longer (ms); then the last input is held.
    pub input_grace_ms: u64,
    /// Use every permutation of the conditions when there are at most this many, a
    /// balanced Latin square otherwise.
    pub max_permutations: usize,
    /// Step windows in a row without input that interrupt an episode (0: never).
    pub max_missed_steps: usize,
    /// Websocket connections served at once.
    pub max_connections: usize,
}

impl Default for StudyOptions {
    /// The paper's study: 20 episodes against each of bait-trust, bait-infl, bait-adapt,
    /// Δt = 1 s of wall time, a 3 s countdown, 500 ms of grace for a lagging client's input,
    /// every permutation of up to 24, an episode interrupted after 3 step windows in a row
    /// without input, at most 32 connections at once.
    fn default() -> Self {
        Self {
            episodes: 20,
            conditions: "bait-trust,bait-infl,bait-adapt".into(),
            step_ms: 1000,
            countdown_ms: 3000,
            input_grace_ms: 500,
            max_permutations: 24,
            max_missed_steps: 3,
            max_connections: 32,
        }
    }
}

impl Study {
    /// A checked study of a validated configuration.
    pub fn new(mut cfg: Config, opts: &StudyOptions) -> Result<Self, StudyError> {
        let mut conditions = Vec::new();
        for name in opts
            .conditions
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
        {
            let kind = ControllerKind::from_name(name).ok_or_else(|| {
                let names: Vec<&str> = ControllerKind::ALL.iter().map(|k| k.name()).collect();
                StudyError::Input(format!(
                    "invalid value for `--conditions`: unknown controller `{name}`; one of: {}",
                    names.join(", ")
                ))
            })?;
            if conditions.contains(&kind) {
                return Err(StudyError::Input(format!(
                    "invalid value for `--conditions`: `{name}` is listed twice"
                )));
            }
            conditions.push(kind);
        }
        if conditions.is_empty() {
            return Err(StudyError::Input(
                "invalid value for `--conditions`: no controller given".into(),
            ));
        }
        if opts.episodes == 0 {
            return Err(StudyError::Input(
                "invalid value for `--episodes`: must be at least 1".into(),
            ));
        }
        if !(1..=60_000).contains(&opts.step_ms) {
            return Err(StudyError::Input(
                "invalid value for `--step-ms`: must be from 1 to 60000".into(),
            ));
        }
        if opts.countdown_ms > 60_000 {
            return Err(StudyError::Input(
                "invalid value for `--countdown-ms`: at most 60000".into(),
            ));
        }
        if opts.input_grace_ms > 60_000 {
            return Err(StudyError::Input(
                "invalid value for `--input-grace-ms`: at most 60000".into(),
            ));
        }
        if opts.max_permutations == 0 {
            return Err(StudyError::Input(
                "invalid value for `--max-permutations`: must be at least 1".into(),
            ));
        }
        if opts.max_missed_steps > MAX_MISSED_STEPS {
            return Err(StudyError::Input(format!(
                "invalid value for `--max-missed-steps`: at most {MAX_MISSED_STEPS} (0: never)"
            )));
        }
        if !(1..=MAX_CONNECTIONS).contains(&opts.max_connections) {
            return Err(StudyError::Input(format!(
                "invalid value for `--max-connections`: must be from 1 to {MAX_CONNECTIONS}"
            )));
        }
        cfg.experiment.episodes = opts.episodes;
        cfg.validate().map_err(|e| StudyError::Input(e.to_string()))?;
        // Each participant's closed loop holds a filter and a planner, and up to
        // `--max-connections` run at once; refuse sizes that would abort the server (and
        // every live session) when the last of them joins.
        let sessions = opts.max_connections;
        bait_lab::budget::check_sessions(&cfg, sessions, bait_lab::budget::Robot::Planned).map_err(
            |mut e| {
                e.sizes.push_str(&format!(
                    ", for `--max-connections` = {sessions} participants at once"
                ));
                e
            },
        )?;
        Ok(Self {
            counterbalance: Counterbalance::new(conditions.len(), opts.max_permutations),
            cfg,
            conditions,
            episodes: opts.episodes,
            step_ms: opts.step_ms,
            countdown_ms: opts.countdown_ms,
            episode_done_timeout_ms: 5000,
            idle_timeout_ms: 20_000,
            input_grace_ms: opts.input_grace_ms,
            max_missed_steps: opts.max_missed_steps,
            max_connections: opts.max_connections,
        })
    }

    /// What a database made for this study records about it (checked on every start): what
    /// decides the rows it holds, the timing of a step and the rules that interrupt an
    /// episode among them (episodes driven at another `--step-ms` would otherwise be mixed
    /// into it, with nothing in the database or the export to tell them apart), and the model
    /// build ([`bait_lab::experiment::MODEL_BUILD`]: a block resumed by another build would
    /// replay its finished episodes through another model). A database made before a key was
    /// recorded takes the key's value at its next start.
    pub fn description(&self) -> Vec<(&'static str, String)> {
        vec![
            ("model_build", bait_lab::experiment::MODEL_BUILD.to_string()),
            ("step_ms", self.step_ms.to_string()),
            ("input_grace_ms", self.input_grace_ms.to_string()),
            ("max_missed_steps", self.max_missed_steps.to_string()),
            (
                "conditions",
                self.conditions
                    .iter()
                    .map(|k| k.name())
                    .collect::<Vec<_>>()
                    .join(","),
            ),
            ("episodes", self.episodes.to_string()),
            (
                "max_permutations_rows",
                self.counterbalance.rows().len().to_string(),
            ),
            ("config", self.cfg.to_toml_string()),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_study_too_large_for_memory_is_refused_before_it_serves() {
        let mut cfg = Config::default();
        cfg.planner.samples = 100_000_000_000;
        cfg.validate().unwrap();
        // Once accepted, then the whole server aborted on the first participant's allocation.
        match Study::new(cfg, &StudyOptions::default()) {
            Err(e @ StudyError::Memory(_)) => {
                assert!(e.is_input());
                assert!(e.to_string().contains("planner.samples"), "{e}");
            }
            other => panic!("{:?}", other.err()),
        }
        Study::new(Config::default(), &StudyOptions::default()).unwrap();
    }

    #[test]
    fn the_memory_check_counts_every_participant_the_server_admits() {
        // Planners of a quarter of the memory available: one fits, the default 32 do not.
        let Some(available) = bait_lab::budget::available_memory() else {
            return;
        };
        let mut cfg = Config::default();
        let per_sample = bait_lab::budget::estimate_sessions(&cfg, 1, bait_lab::budget::Robot::Planned)
            .planner
            / (cfg.planner.samples as u64 + 3);
        cfg.planner.samples = (available / 4 / per_sample) as usize;
        let opts = StudyOptions::default();
        assert!(opts.max_connections >= 8);
        match Study::new(cfg.clone(), &opts) {
            Err(e @ StudyError::Memory(_)) => {
                let text = e.to_string();
                assert!(text.contains("planner.samples"), "{text}");
                assert!(
                    text.contains(&format!("`--max-connections` = {}", opts.max_connections)),
                    "{text}"
                );
            }
            other => panic!("{:?}", other.err()),
        }
        let one = StudyOptions {
            max_connections: 1,
            ..StudyOptions::default()
        };
        Study::new(cfg, &one).unwrap();
    }
}
