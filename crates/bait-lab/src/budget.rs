//! The memory a run needs, estimated from its configuration before anything is allocated,
//! so that an absurd size (`experiment.steps = 1e11`, `filter.n_phi = n_z = 1e5`) is refused
//! with an error naming the field instead of aborting the process when an allocation fails.
//!
//! The estimate counts what grows with the configuration: the filter of every trial running
//! at once (one per worker thread), the planner's rollouts and scores of those trials, and the
//! records that an experiment keeps until it writes them (every step of every trial of every
//! controller, with their serialised shard and CSV bytes). Constant overheads are ignored.
//!
//! A refusal ([`MemoryError`]) names the field to reduce and the sizes behind the part of the
//! estimate it drives; a caller that read the configuration from a file names that file too
//! ([`MemoryError::in_file`]).

use bait::Config;
use std::fmt;
use std::path::{Path, PathBuf};

/// Bytes per filter particle (φ, z, weights, log-likelihoods, resampling scratch).
const FILTER_BYTES_PER_PARTICLE: u64 = 96;
/// Bytes per window step and grid action of the filter's history (the feature row, its
/// logit row and the spreads).
const FILTER_BYTES_PER_WINDOW_ACTION: u64 = 128;
/// Bytes per planner rollout step and cost term (states, actions, latents, per-term scores).
const PLANNER_BYTES_PER_SAMPLE_STEP: u64 = 160;
/// Bytes per planner rollout step and objective term.
const PLANNER_BYTES_PER_TERM: u64 = 8;
/// Bytes per step record kept in memory, with its shard JSON and CSV row while written.
const RECORD_BYTES_PER_STEP: u64 = 1_600;

/// What a run is estimated to need, by part (bytes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MemoryEstimate {
    /// Filters of the trials running at once.
    pub filter: u64,
    /// Planners of the trials running at once.
    pub planner: u64,
    /// Records kept until written.
    pub records: u64,
}

impl MemoryEstimate {
    /// Everything.
    pub fn total(&self) -> u64 {
        self.filter
            .saturating_add(self.planner)
            .saturating_add(self.records)
    }
}

/// Formats a byte count in binary units.
fn human(bytes: u64) -> String {
    const UNITS: [&str; 6] = ["B", "KiB", "MiB", "GiB", "TiB", "PiB"];
    let mut value = bytes as f64;
    let mut unit = 0;
    while value >= 1024.0 && unit + 1 < UNITS.len() {
        value /= 1024.0;
        unit += 1;
    }
    format!("{value:.1} {}", UNITS[unit])
}

impl fmt::Display for MemoryEstimate {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} (filter {}, planner {}, records {})",
            human(self.total()),
            human(self.filter),
            human(self.planner),
            human(self.records)
        )
    }
}

/// A run that would not fit in memory.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MemoryError {
    /// The dotted path of the field that drives the largest part of the estimate.
    pub field: &'static str,
    /// The sizes behind that part, as the configuration sets them (``"`planner.samples` =
    /// 1000000000 × `planner.horizon` = 20 rollout steps per planner"``).
    pub sizes: String,
    /// The estimate.
    pub estimate: MemoryEstimate,
    /// The memory available (bytes).
    pub available: u64,
    /// The configuration file the sizes were read from, when the caller knows it
    /// ([`MemoryError::in_file`]).
    pub config_file: Option<PathBuf>,
}

impl MemoryError {
    /// "about X, but Y is available": the estimate against the memory available, without the
    /// advice to change a field
    /// (for sizes the user did not choose, such as a bench's scaling rows).
    pub fn shortfall(&self) -> String {
        format!(
            "about {}, but {} is available",
            self.estimate,
            human(self.available)
        )
    }

    /// The same error for a configuration read from `path`: the message names the file.
    pub fn in_file(mut self, path: &Path) -> Self {
        self.config_file = Some(path.to_path_buf());
        self
    }
}

impl fmt::Display for MemoryError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some(file) = &self.config_file {
            write!(f, "{}: ", file.display())?;
        }
        write!(
            f,
            "invalid value for `{}`: the run would need {}: {}; reduce `{}`",
            self.field,
            self.shortfall(),
            self.sizes,
            self.field
        )?;
        if let Some(file) = &self.config_file {
            write!(f, " in {}", file.display())?;
        }
        Ok(())
    }
}

impl std::error::Error for MemoryError {}

/// The part of an estimate a field drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Part {
    /// [`MemoryEstimate::filter`].
    Filter,
    /// [`MemoryEstimate::planner`].
    Planner,
    /// [`MemoryEstimate::records`].
    Records,
}

impl Part {
    /// The largest part of `estimate`.
    fn largest(estimate: &MemoryEstimate) -> Self {
        if estimate.filter >= estimate.planner && estimate.filter >= estimate.records {
            Part::Filter
        } else if estimate.planner >= estimate.records {
            Part::Planner
        } else {
            Part::Records
        }
    }

    /// The sizes of `cfg` behind this part, for `controllers` controllers, as a message
    /// shows them.
    fn sizes(self, cfg: &Config, controllers: usize) -> String {
        match self {
            Part::Filter => format!(
                "`filter.n_phi` = {} × `filter.n_z` = {} particles and `filter.window` = {} steps × \
                 {} grid actions (`human.accel_grid` × `human.steer_grid`) per filter",
                cfg.filter.n_phi,
                cfg.filter.n_z,
                cfg.filter.window,
                cfg.human.n_actions()
            ),
            Part::Planner => format!(
                "`planner.samples` = {} × `planner.horizon` = {} rollout steps per planner",
                cfg.planner.samples, cfg.planner.horizon
            ),
            Part::Records => format!(
                "{controllers} controller{} × `experiment.trials` = {} × `experiment.episodes` = {} × \
                 `experiment.steps` = {} step records",
                if controllers == 1 { "" } else { "s" },
                cfg.experiment.trials,
                cfg.experiment.episodes,
                cfg.experiment.steps
            ),
        }
    }
}

/// The memory a run of `controllers` controllers on `threads` worker threads needs.
pub fn estimate(cfg: &Config, controllers: usize, threads: usize) -> MemoryEstimate {
    let e = &cfg.experiment;
    let concurrent = (threads.max(1) as u64).min((controllers as u64).saturating_mul(e.trials as u64).max(1));
    let filter = filter_bytes(cfg).saturating_mul(concurrent);
    let planner = planner_bytes(cfg).saturating_mul(concurrent);
    let steps = (controllers as u64)
        .saturating_mul(e.trials as u64)
        .saturating_mul(e.episodes as u64)
        .saturating_mul(e.steps as u64);
    MemoryEstimate {
        filter,
        planner,
        records: steps.saturating_mul(RECORD_BYTES_PER_STEP),
    }
}

/// The memory of one session's filter: its particles and its history window.
fn filter_bytes(cfg: &Config) -> u64 {
    let particles = (cfg.filter.n_phi as u64).saturating_mul(cfg.filter.n_z as u64);
    let window = (cfg.filter.window as u64).saturating_mul(cfg.human.n_actions() as u64);
    particles
        .saturating_mul(FILTER_BYTES_PER_PARTICLE)
        .saturating_add(window.saturating_mul(FILTER_BYTES_PER_WINDOW_ACTION))
}

/// The memory of one session's planner: its rollouts and their scores, and what the horizon
/// alone sizes (the nominal, the chosen plan's rollout and scores, its diagnostics, the
/// predicted trajectory), counted as three more rollouts: a single long rollout needs about
/// three times its own bytes.
fn planner_bytes(cfg: &Config) -> u64 {
    (cfg.planner.samples as u64)
        .saturating_add(3)
        .saturating_mul(cfg.planner.horizon as u64)
        .saturating_mul(PLANNER_BYTES_PER_SAMPLE_STEP + 16 * PLANNER_BYTES_PER_TERM)
}

/// Who chooses the robot's actions in a live closed loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Robot {
    /// A built-in controller, which plans (the live study's participants, a vehicle node).
    Planned,
    /// An agent outside the loop (the Gymnasium environment; a bare filter): no planner.
    Driven,
}

/// The memory of `sessions` closed loops running at once that keep no records in memory:
/// their filters, and their planners when `robot` plans.
pub fn estimate_sessions(cfg: &Config, sessions: usize, robot: Robot) -> MemoryEstimate {
    let sessions = sessions.max(1) as u64;
    let planner = match robot {
        Robot::Planned => planner_bytes(cfg).saturating_mul(sessions),
        Robot::Driven => 0,
    };
    MemoryEstimate {
        filter: filter_bytes(cfg).saturating_mul(sessions),
        planner,
        records: 0,
    }
}

/// The memory this process may still take, or None where none of the limits can be read:
/// the least of what the system says is available (`MemAvailable` of /proc/meminfo), what
/// the process's memory cgroup and each cgroup above it leave (its limit less its usage: a
/// container's, or a Slurm job's `--mem`; cgroup v2 and v1) and what its address-space limit
/// leaves (`ulimit -v`: the soft limit of /proc/self/limits less the VmSize of
/// /proc/self/status).
pub fn available_memory() -> Option<u64> {
    let read = |path: &str| std::fs::read_to_string(path).ok();
    let system = read("/proc/meminfo").and_then(|t| meminfo_available(&t));
    let cgroup = read("/proc/self/cgroup").and_then(|t| cgroup_headroom(&t, |p| read(p)));
    let address = match (read("/proc/self/limits"), read("/proc/self/status")) {
        (Some(limits), Some(status)) => address_space_headroom(&limits, &status),
        _ => None,
    };
    [system, cgroup, address].into_iter().flatten().min()
}

/// `MemAvailable` of /proc/meminfo's text, in bytes.
fn meminfo_available(meminfo: &str) -> Option<u64> {
    let line = meminfo.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib.saturating_mul(1024))
}

/// The least headroom (limit less usage) of the memory cgroups named by /proc/self/cgroup's
/// text `cgroups` and of their ancestors, the files read by `read` (None for an unlimited or
/// unreadable one): cgroup v2 (`0::/path`: `memory.max`, `memory.current`) and v1
/// (`N:memory:/path`: `memory.limit_in_bytes`, `memory.usage_in_bytes`).
fn cgroup_headroom(cgroups: &str, read: impl Fn(&str) -> Option<String>) -> Option<u64> {
    let number = |text: Option<String>| text.and_then(|t| t.trim().parse::<u64>().ok());
    let mut least: Option<u64> = None;
    for line in cgroups.lines() {
        let mut parts = line.splitn(3, ':');
        let (_, controllers, path) = (
            parts.next(),
            parts.next().unwrap_or(""),
            parts.next().unwrap_or(""),
        );
        let (root, limit, usage) = if controllers.is_empty() {
            ("/sys/fs/cgroup", "memory.max", "memory.current")
        } else if controllers.split(',').any(|c| c == "memory") {
            (
                "/sys/fs/cgroup/memory",
                "memory.limit_in_bytes",
                "memory.usage_in_bytes",
            )
        } else {
            continue;
        };
        let mut dir = std::path::PathBuf::from(path);
        loop {
            let at = format!("{root}{}", dir.display())
                .trim_end_matches('/')
                .to_string();
            // "max" (v2) does not parse: no limit here.
            if let (Some(l), Some(u)) = (
                number(read(&format!("{at}/{limit}"))),
                number(read(&format!("{at}/{usage}"))),
            ) {
                let room = l.saturating_sub(u);
                least = Some(least.map_or(room, |m| m.min(room)));
            }
            if !dir.pop() {
                break;
            }
        }
    }
    least
}

/// The soft address-space limit of /proc/self/limits' text less the VmSize of
/// /proc/self/status's, in bytes (None when unlimited or unreadable).
fn address_space_headroom(limits: &str, status: &str) -> Option<u64> {
    let line = limits.lines().find(|l| l.starts_with("Max address space"))?;
    let soft: u64 = line["Max address space".len()..]
        .split_whitespace()
        .next()?
        .parse()
        .ok()?;
    let size = status.lines().find(|l| l.starts_with("VmSize:"))?;
    let kib: u64 = size.split_whitespace().nth(1)?.parse().ok()?;
    Some(soft.saturating_sub(kib.saturating_mul(1024)))
}

/// The field whose size drives `part` of a run of `cfg`: the one furthest above its default
/// within that part.
fn culprit(cfg: &Config, part: Part) -> &'static str {
    let d = Config::default();
    let ratio = |v: usize, default: usize| v as f64 / default.max(1) as f64;
    match part {
        Part::Filter => {
            let particles = ratio(cfg.filter.n_phi, d.filter.n_phi) * ratio(cfg.filter.n_z, d.filter.n_z);
            let window = ratio(cfg.filter.window, d.filter.window);
            let grid = ratio(cfg.human.n_actions(), d.human.n_actions());
            if window * grid > particles {
                if window >= grid {
                    "filter.window"
                } else {
                    "human.steer_grid"
                }
            } else if ratio(cfg.filter.n_phi, d.filter.n_phi) >= ratio(cfg.filter.n_z, d.filter.n_z) {
                "filter.n_phi"
            } else {
                "filter.n_z"
            }
        }
        Part::Planner => {
            if ratio(cfg.planner.samples, d.planner.samples) >= ratio(cfg.planner.horizon, d.planner.horizon)
            {
                "planner.samples"
            } else {
                "planner.horizon"
            }
        }
        Part::Records => {
            let e = &cfg.experiment;
            let candidates = [
                ("experiment.trials", ratio(e.trials, d.experiment.trials)),
                ("experiment.episodes", ratio(e.episodes, d.experiment.episodes)),
                ("experiment.steps", ratio(e.steps, d.experiment.steps)),
            ];
            candidates
                .iter()
                .fold(candidates[0], |best, &c| if c.1 > best.1 { c } else { best })
                .0
        }
    }
}

/// Refuses a run whose estimate exceeds `available` bytes.
pub fn check_against(
    cfg: &Config,
    controllers: usize,
    threads: usize,
    available: u64,
) -> Result<MemoryEstimate, MemoryError> {
    refuse_above(cfg, controllers, estimate(cfg, controllers, threads), available)
}

/// Refuses `estimate` (of a run of `cfg` with `controllers` controllers) above `available`
/// bytes.
fn refuse_above(
    cfg: &Config,
    controllers: usize,
    estimate: MemoryEstimate,
    available: u64,
) -> Result<MemoryEstimate, MemoryError> {
    if estimate.total() > available {
        let part = Part::largest(&estimate);
        return Err(MemoryError {
            field: culprit(cfg, part),
            sizes: part.sizes(cfg, controllers),
            estimate,
            available,
            config_file: None,
        });
    }
    Ok(estimate)
}

/// Refuses a run that would not fit in the memory available now (no check where the
/// available memory cannot be read).
pub fn check(cfg: &Config, controllers: usize, threads: usize) -> Result<MemoryEstimate, MemoryError> {
    match available_memory() {
        Some(available) => check_against(cfg, controllers, threads, available),
        None => Ok(estimate(cfg, controllers, threads)),
    }
}

/// Refuses `sessions` live closed loops ([`estimate_sessions`]) that would not fit in
/// `available` bytes.
pub fn check_sessions_against(
    cfg: &Config,
    sessions: usize,
    robot: Robot,
    available: u64,
) -> Result<MemoryEstimate, MemoryError> {
    // No records: the records part, the only one that counts controllers, is never the largest.
    refuse_above(cfg, 0, estimate_sessions(cfg, sessions, robot), available)
}

/// Refuses `sessions` live closed loops that would not fit in the memory available now (no
/// check where the available memory cannot be read).
pub fn check_sessions(cfg: &Config, sessions: usize, robot: Robot) -> Result<MemoryEstimate, MemoryError> {
    match available_memory() {
        Some(available) => check_sessions_against(cfg, sessions, robot, available),
        None => Ok(estimate_sessions(cfg, sessions, robot)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GIB: u64 = 1 << 30;

    #[test]
    fn the_paper_experiment_fits_in_a_few_hundred_megabytes() {
        let e = check_against(&Config::default(), 6, 2, 4 * GIB).unwrap();
        assert!(e.total() > 100 << 20 && e.total() < GIB, "{e}");
    }

    #[test]
    fn the_memory_available_is_the_least_the_system_a_cgroup_or_an_address_limit_leaves() {
        assert_eq!(
            meminfo_available("MemTotal: 100 kB\nMemAvailable:   2048 kB\n"),
            Some(2 << 20)
        );
        // v2: the job's cgroup is limited, its parent more tightly; "max" is no limit.
        let files = |p: &str| -> Option<String> {
            match p {
                "/sys/fs/cgroup/slurm/job_1/memory.max" => Some("1000000\n".into()),
                "/sys/fs/cgroup/slurm/job_1/memory.current" => Some("400000\n".into()),
                "/sys/fs/cgroup/slurm/memory.max" => Some("700000\n".into()),
                "/sys/fs/cgroup/slurm/memory.current" => Some("500000\n".into()),
                "/sys/fs/cgroup/memory.max" => Some("max\n".into()),
                "/sys/fs/cgroup/memory/docker/x/memory.limit_in_bytes" => Some("300000\n".into()),
                "/sys/fs/cgroup/memory/docker/x/memory.usage_in_bytes" => Some("100000\n".into()),
                _ => None,
            }
        };
        assert_eq!(cgroup_headroom("0::/slurm/job_1\n", files), Some(200_000));
        assert_eq!(
            cgroup_headroom("4:memory:/docker/x\n1:cpu:/\n", files),
            Some(200_000)
        );
        assert_eq!(cgroup_headroom("0::/elsewhere\n", files), None);
        let limits = "Limit                     Soft Limit           Hard Limit           Units\n\
                      Max address space         8000000              unlimited            bytes\n";
        assert_eq!(
            address_space_headroom(limits, "VmSize:\t    1000 kB\n"),
            Some(8_000_000 - 1_024_000)
        );
        let unlimited = "Max address space         unlimited            unlimited            bytes\n";
        assert_eq!(address_space_headroom(unlimited, "VmSize: 1 kB\n"), None);
    }

    #[test]
    fn a_single_long_rollout_counts_what_its_horizon_alone_sizes() {
        // One sample of 10⁴ steps: the nominal, the chosen plan's rollout, its scores and
        // diagnostics are as long as the rollout itself (measured: about three times its bytes).
        let mut cfg = Config::default();
        cfg.planner.samples = 1;
        cfg.planner.keep_nominal_sample = false;
        cfg.planner.horizon = 10_000;
        let one = estimate_sessions(&cfg, 1, Robot::Planned).planner;
        assert_eq!(
            one,
            4 * 10_000 * (PLANNER_BYTES_PER_SAMPLE_STEP + 16 * PLANNER_BYTES_PER_TERM)
        );
    }

    #[test]
    fn absurd_sizes_name_their_field() {
        let mut cfg = Config::default();
        cfg.experiment.steps = 100_000_000_000;
        let err = check_against(&cfg, 1, 2, 24 * GIB).unwrap_err();
        assert_eq!(err.field, "experiment.steps");
        assert!(err.to_string().contains("experiment.steps"), "{err}");

        let mut cfg = Config::default();
        cfg.filter.n_phi = 100_000;
        cfg.filter.n_z = 100_000;
        assert_eq!(
            check_against(&cfg, 1, 2, 24 * GIB).unwrap_err().field,
            "filter.n_phi"
        );
        cfg.filter.n_phi = 20;
        cfg.filter.n_z = 1_000_000_000;
        assert_eq!(
            check_against(&cfg, 1, 2, 24 * GIB).unwrap_err().field,
            "filter.n_z"
        );

        let mut cfg = Config::default();
        cfg.planner.samples = 1_000_000_000;
        assert_eq!(
            check_against(&cfg, 1, 2, 24 * GIB).unwrap_err().field,
            "planner.samples"
        );

        // The history window: W feature tables of A rows per filter.
        let mut cfg = Config::default();
        cfg.filter.window = bait::filter::MAX_WINDOW;
        cfg.human.accel_grid = (0..100).map(|i| i as f64 / 200.0).collect();
        cfg.human.steer_grid = (0..100).map(|i| i as f64 / 1000.0).collect();
        cfg.validate().unwrap();
        assert_eq!(
            check_against(&cfg, 1, 2, 8 * GIB).unwrap_err().field,
            "filter.window"
        );
        cfg.filter.window = 50;
        assert!(check_against(&cfg, 1, 2, 8 * GIB).is_ok());
    }

    #[test]
    fn the_message_names_the_sizes_and_the_file_they_come_from() {
        let mut cfg = Config::default();
        cfg.filter.n_phi = 100_000;
        cfg.filter.n_z = 100_000;
        let err = check_against(&cfg, 1, 2, 24 * GIB).unwrap_err();
        let text = err.to_string();
        assert!(text.starts_with("invalid value for `filter.n_phi`: "), "{text}");
        assert!(
            text.contains("`filter.n_phi` = 100000 × `filter.n_z` = 100000 particles"),
            "{text}"
        );
        let text = err.in_file(Path::new("configs/big.toml")).to_string();
        assert!(
            text.starts_with("configs/big.toml: invalid value for `filter.n_phi`: "),
            "{text}"
        );
        assert!(
            text.ends_with("; reduce `filter.n_phi` in configs/big.toml"),
            "{text}"
        );

        let mut cfg = Config::default();
        cfg.planner.samples = 1_000_000_000;
        let text = check_against(&cfg, 1, 2, 24 * GIB).unwrap_err().to_string();
        assert!(
            text.contains("`planner.samples` = 1000000000 × `planner.horizon` = "),
            "{text}"
        );

        let mut cfg = Config::default();
        cfg.experiment.trials = 7;
        cfg.experiment.steps = 100_000_000_000;
        let text = check_against(&cfg, 3, 2, 24 * GIB).unwrap_err().to_string();
        assert!(
            text.contains("3 controllers × `experiment.trials` = 7 × `experiment.episodes` = ")
                && text.contains("`experiment.steps` = 100000000000 step records"),
            "{text}"
        );
    }

    #[test]
    fn live_sessions_count_their_filters_and_planners_but_no_records() {
        let mut cfg = Config::default();
        cfg.experiment.steps = 100_000_000_000;
        let live = check_sessions_against(&cfg, 1, Robot::Planned, 24 * GIB).unwrap();
        assert_eq!(live.records, 0);
        assert_eq!(
            check_sessions_against(&cfg, 4, Robot::Planned, 24 * GIB)
                .unwrap()
                .filter,
            4 * live.filter
        );
        cfg.planner.samples = 1_000_000_000_000;
        let err = check_sessions_against(&cfg, 1, Robot::Planned, 24 * GIB).unwrap_err();
        assert_eq!(err.field, "planner.samples");
        // A loop an agent drives has no planner to hold.
        let driven = check_sessions_against(&cfg, 1, Robot::Driven, 24 * GIB).unwrap();
        assert_eq!((driven.planner, driven.filter), (0, live.filter));
    }

    #[test]
    fn the_estimate_saturates_instead_of_overflowing() {
        let mut cfg = Config::default();
        cfg.experiment.trials = usize::MAX;
        cfg.experiment.steps = usize::MAX;
        assert_eq!(estimate(&cfg, 6, 2).total(), u64::MAX);
    }
}
