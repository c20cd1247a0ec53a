//! `bait`: run, reproduce and analyse BAIT experiments from the command line.
//!
//! A thin clap layer over `bait-lab`. Exit codes: 0 success, 2 bad input (usage, an invalid
//! or unreadable configuration, a bad data file), 1 any other failure.

use anyhow::Context;
use bait::control::ControllerKind;
use bait::Config;
use bait_lab::experiment::MAX_THREADS;
use bait_lab::experiment::{files, run_experiment, ExperimentError, Progress, RunPlan};
use bait_lab::summary::render;
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// `print!` to standard output that returns, instead of panicking on, a failed write: a
/// reader that closed the pipe (`bait label DIR | head -1`) ends the command quietly with
/// [`StdoutClosed`], any other failure is an error.
macro_rules! out {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        match write!(std::io::stdout().lock(), $($arg)*) {
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {
                return Err(crate::StdoutClosed.into())
            }
            written => written.context("writing to standard output")?,
        }
    }};
}

/// [`out!`] with a newline, as `println!`.
macro_rules! outln {
    () => {
        out!("\n")
    };
    ($($arg:tt)*) => {
        out!("{}\n", format_args!($($arg)*))
    };
}

mod ros;
mod stop_signal;

/// Standard output was closed by its reader: the command stops, and exits 0 without a
/// message, as Unix tools do.
#[derive(Debug)]
struct StdoutClosed;

impl std::fmt::Display for StdoutClosed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("standard output was closed")
    }
}

impl std::error::Error for StdoutClosed {}

#[derive(Parser)]
#[command(
    name = "bait",
    version = bait_lab::experiment::VERSION_WITH_BUILD,
    about = "Belief-Aware Influence and Trust: repeated lane-merge experiments"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(clap::Args)]
struct Common {
    /// Number of trials (simulated subjects).
    #[arg(long, allow_negative_numbers = true)]
    trials: Option<usize>,
    /// Episodes per trial.
    #[arg(long, allow_negative_numbers = true)]
    episodes: Option<usize>,
    /// Master seed.
    #[arg(long, allow_negative_numbers = true)]
    seed: Option<u64>,
    /// Configuration file (TOML); missing keys take the paper's defaults.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Worker threads, 1 to 1024 (default: one per core).
    #[arg(long, value_parser = threads_arg, allow_negative_numbers = true)]
    threads: Option<usize>,
}

#[derive(Subcommand)]
enum Command {
    /// Run one controller against the simulated human.
    Run {
        /// Controller name (see `bait controllers`).
        #[arg(long)]
        controller: String,
        /// Output folder.
        #[arg(long, default_value = "results/run", value_parser = folder_arg)]
        out: PathBuf,
        #[command(flatten)]
        common: Common,
    },
    /// Reproduce the paper's simulation experiment: every controller, statistics, figures, report.
    Reproduce {
        /// Output folder (an interrupted run in it is resumed).
        #[arg(long, default_value = "results/paper", value_parser = folder_arg)]
        out: PathBuf,
        #[command(flatten)]
        common: Common,
    },
    /// Statistical tests on your own long-format CSV (columns subject, condition, value).
    Stats {
        /// Which test.
        #[arg(value_enum)]
        test: StatsTest,
        /// The CSV file.
        file: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Time the filter, the planner and a whole control step: at the configuration's sizes (the
    /// paper's by default), then at the scaling sizes.
    Bench {
        /// Controller to time.
        #[arg(long, default_value = "bait-adapt")]
        controller: String,
        /// Episodes (of the configured steps) played per row, 1 to 10 000.
        #[arg(long, default_value_t = 2, value_parser = episodes_arg, allow_negative_numbers = true)]
        episodes: usize,
        /// Configuration file (TOML).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
        /// Also draw the scaling figure (bench_scaling.svg / .png) into this folder.
        #[arg(long)]
        figure: Option<PathBuf>,
    },
    /// Pseudo-labels (φ, z) for every recorded sequence by joint trajectory optimisation
    /// (eq. pseudo_label).
    Label {
        /// Records folder (`bait run`, `bait reproduce` or `bait study export` output).
        dir: PathBuf,
        /// Labels file (default DIR/labels.csv); the objective and convergence per sequence go
        /// beside it (`<name>_convergence.csv`).
        #[arg(long)]
        out: Option<PathBuf>,
        #[command(flatten)]
        label: LabelArgs,
    },
    /// The user study (paper §VI): serve it to people in the browser, drive it with bots, export it.
    Study {
        #[command(subcommand)]
        command: StudyCommand,
    },
    /// Parameter sweeps: a grid of config overrides × controllers × trials, in shards.
    Sweep(SweepArgs),
    /// Print the default configuration (every parameter, as TOML).
    Config,
    /// List the controllers.
    Controllers,
    /// BAIT on a vehicle over ROS 2 (pure Rust DDS): the node, and a demo in a network namespace.
    Ros {
        #[command(subcommand)]
        action: ros::RosAction,
    },
}

/// Settings of the pseudo-label optimisation.
#[derive(clap::Args)]
struct LabelArgs {
    /// Labelling settings (TOML with a `[label]` table); missing keys take the defaults.
    #[arg(long)]
    label_config: Option<PathBuf>,
    /// Worker threads, 1 to 1024 (default: one per core).
    #[arg(long, value_parser = threads_arg, allow_negative_numbers = true)]
    threads: Option<usize>,
}

/// `bait study …`
/// `bait sweep GRID.toml --out DIR [--shard K/N]`, or one of its subcommands.
#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
struct SweepArgs {
    #[command(subcommand)]
    action: Option<SweepAction>,
    /// Grid file: a config file (the base) plus a `[grid]` table of "dotted.path" = [values]
    /// and an optional `controllers` list.
    #[arg(required = true)]
    grid: Option<PathBuf>,
    /// Output folder (an interrupted sweep in it is resumed).
    #[arg(long, required = true, value_parser = folder_arg)]
    out: Option<PathBuf>,
    /// Run only shard K of N (0 <= K < N): every N-th work unit from unit K.
    // A value that begins with `-` (`-1/3`) is the shard's, refused as one, not an unknown flag.
    #[arg(long, default_value = "0/1", allow_hyphen_values = true)]
    shard: String,
    /// Worker threads, 1 to 1024 (default: one per core).
    #[arg(long, value_parser = threads_arg, allow_negative_numbers = true)]
    threads: Option<usize>,
}

#[derive(Subcommand)]
enum SweepAction {
    /// Collect the finished shards into per-point summaries and the tidy table sweep.csv.
    Merge {
        /// The sweep's output folder.
        dir: PathBuf,
    },
    /// Write Slurm scripts: an array job of one shard per task and a dependent merge job.
    Slurm {
        /// Grid file.
        grid: PathBuf,
        /// Output folder of the sweep (the scripts go to DIR/slurm/).
        #[arg(long, value_parser = folder_arg)]
        out: PathBuf,
        /// Number of array tasks (shards).
        #[arg(long, allow_negative_numbers = true)]
        array_size: usize,
    },
}

/// The subcommands of `bait study`.
#[derive(Subcommand)]
enum StudyCommand {
    /// The paper's §VI on an exported study: lane progress and Likert tests, in-person
    /// Table I against pseudo-labels, figures, OUT/report.md and OUT/stats.json.
    Analyze {
        /// Exported study folder (`<condition>/steps.csv`, `likert.csv`, `participants.csv`).
        dir: PathBuf,
        /// Output folder.
        #[arg(long, value_parser = folder_arg)]
        out: PathBuf,
        /// Analyse simulated participants (`bot` = true in participants.csv) beside people
        /// instead of leaving them out.
        #[arg(long)]
        with_bots: bool,
        #[command(flatten)]
        label: LabelArgs,
    },
    /// Serve the study page and its websocket (loopback unless --host says otherwise).
    Serve {
        /// The study database (SQLite, created if missing; a participant id resumes in it).
        #[arg(long)]
        db: PathBuf,
        /// Address to bind.
        #[arg(long, default_value = "127.0.0.1")]
        host: String,
        /// Port (0: any free port).
        #[arg(long, default_value_t = 8080, allow_negative_numbers = true)]
        port: u16,
        /// Wall-clock length of one decision step Δt (ms).
        #[arg(long, default_value_t = 1000, allow_negative_numbers = true)]
        step_ms: u64,
        /// Episodes per condition (1 to 10000).
        #[arg(long, default_value_t = 20, value_parser = episodes_arg, allow_negative_numbers = true)]
        episodes: usize,
        /// The conditions (controllers), comma-separated.
        #[arg(long, default_value = "bait-trust,bait-infl,bait-adapt")]
        conditions: String,
        /// Countdown before each episode (ms).
        #[arg(long, default_value_t = 3000, allow_negative_numbers = true)]
        countdown_ms: u64,
        /// A step waits at most this much longer than --step-ms for the client's first input (ms).
        #[arg(long, default_value_t = 500, allow_negative_numbers = true)]
        input_grace_ms: u64,
        /// Use every permutation of the conditions up to this many, a balanced Latin square beyond.
        #[arg(long, default_value_t = 24, allow_negative_numbers = true)]
        max_permutations: usize,
        /// An episode in which this many step windows in a row get no input from the page is
        /// interrupted and driven again (0: never).
        #[arg(long, default_value_t = 3, allow_negative_numbers = true)]
        max_missed_steps: usize,
        /// Websocket connections served at once (each a participant's closed loop); more are
        /// refused.
        #[arg(long, default_value_t = 32, allow_negative_numbers = true)]
        max_connections: usize,
        /// Configuration file (TOML); missing keys take the paper's defaults.
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Simulated participants (the simulated human of `bait run`) over the websocket protocol.
    Bot {
        /// The server's URL, e.g. http://127.0.0.1:8080.
        #[arg(long)]
        url: String,
        /// Number of bots driving at once, 1 to 1024.
        #[arg(long, default_value_t = 1, value_parser = bots_arg, allow_negative_numbers = true)]
        participants: usize,
        /// Seed of the simulated humans (default: the server's experiment seed, as `bait run`).
        #[arg(long, allow_negative_numbers = true)]
        seed: Option<u64>,
    },
    /// Export the database: <condition>/{episodes,steps}.csv as `bait run` writes them, <condition>/live.csv,
    /// likert.csv, comments.csv, participants.csv, sessions.csv, config.toml.
    Export {
        /// The study database.
        #[arg(long)]
        db: PathBuf,
        /// Output folder.
        #[arg(long, value_parser = folder_arg)]
        out: PathBuf,
    },
}

/// The tests of `bait stats`.
#[derive(Clone, Copy, clap::ValueEnum)]
enum StatsTest {
    /// Repeated-measures one-way ANOVA (Greenhouse–Geisser reported) with Bonferroni paired t-tests.
    Anova,
    /// Friedman test with Bonferroni-corrected pairwise Wilcoxon signed-rank tests.
    Friedman,
    /// Wilcoxon signed-rank tests between every pair of conditions (Bonferroni-corrected).
    Wilcoxon,
}

/// A failure caused by the user's input: exit code 2.
#[derive(Debug)]
struct InputError(String);

impl std::fmt::Display for InputError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for InputError {}

fn input_err(msg: impl Into<String>) -> anyhow::Error {
    InputError(msg.into()).into()
}

/// An output folder that belongs to another run is the user's choice of `--out` (exit 2).
fn folder_err(e: ExperimentError) -> anyhow::Error {
    if e.is_folder_refusal() {
        input_err(e.to_string())
    } else {
        e.into()
    }
}

fn load_config(common: &Common) -> anyhow::Result<Config> {
    let mut cfg = match &common.config {
        None => Config::default(),
        Some(path) => {
            let text = bait::config::read_config_file(path)
                .map_err(|e| input_err(format!("cannot read {}: {e}", path.display())))?;
            Config::from_toml_str(&text).map_err(|e| input_err(format!("{}: {e}", path.display())))?
        }
    };
    if let Some(t) = common.trials {
        cfg.experiment.trials = t;
    }
    if let Some(e) = common.episodes {
        cfg.experiment.episodes = e;
    }
    if let Some(s) = common.seed {
        cfg.experiment.seed = s;
    }
    cfg.validate().map_err(|e| input_err(e.to_string()))?;
    Ok(cfg)
}

/// A configuration from an optional file alone (no experiment overrides).
fn load_config_file(config: Option<PathBuf>) -> anyhow::Result<Config> {
    load_config(&Common {
        trials: None,
        episodes: None,
        seed: None,
        config,
        threads: None,
    })
}

/// `--threads`: a count from 1 to [`MAX_THREADS`].
fn threads_arg(s: &str) -> Result<usize, String> {
    count_arg(s, MAX_THREADS)
}

/// The most bots `bait study bot` runs at once: a sanity bound (each holds a websocket and a
/// simulated human; a count near `usize::MAX` overflowed their allocation).
const MAX_BOTS: usize = 1024;

/// `study bot --participants`: a count from 1 to [`MAX_BOTS`].
fn bots_arg(s: &str) -> Result<usize, String> {
    count_arg(s, MAX_BOTS)
}

/// The most episodes `bench --episodes`, `ros demo --episodes`, `ros run --max-episodes` and
/// `study serve --episodes` accept: a sanity bound (a count near `usize::MAX` ran until
/// killed, and a study server once took one and had its bots drive without end).
const MAX_EPISODES_ARG: usize = 10_000;

/// An output folder: refused (naming the flag, exit code 2) when it, or the nearest part of
/// its path that exists, is not a folder ([`bait_lab::records::check_output_folder`]); it once
/// failed late, with exit code 1 and a bare "File exists" or "Not a directory".
pub(crate) fn folder_arg(s: &str) -> Result<PathBuf, String> {
    if s.is_empty() {
        return Err("must name a folder".into());
    }
    let path = PathBuf::from(s);
    bait_lab::records::check_output_folder(&path)?;
    Ok(path)
}

/// An episode count from 1 to [`MAX_EPISODES_ARG`].
pub(crate) fn episodes_arg(s: &str) -> Result<usize, String> {
    count_arg(s, MAX_EPISODES_ARG)
}

/// A whole number from 1 to `max`.
fn count_arg(s: &str, max: usize) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(n) if (1..=max).contains(&n) => Ok(n),
        _ => Err(format!("must be a whole number from 1 to {max}")),
    }
}

/// Refuses, as bad input, a run of `controllers` controllers that would not fit in memory,
/// naming where the size too large came from: `--trials` or `--episodes` of `common` for the
/// field it set, else its `--config` file.
fn check_memory(cfg: &Config, common: &Common, controllers: usize) -> anyhow::Result<()> {
    let threads = common.threads.unwrap_or_else(rayon::current_num_threads);
    bait_lab::budget::check(cfg, controllers, threads).map_err(|e| {
        let flag = match e.field {
            "experiment.trials" => common.trials.map(|n| format!("--trials {n}")),
            "experiment.episodes" => common.episodes.map(|n| format!("--episodes {n}")),
            _ => None,
        };
        match flag {
            Some(flag) => input_err(format!("{flag}: {e}")),
            None => memory_err(e, common.config.as_deref()),
        }
    })?;
    Ok(())
}

/// A memory refusal as a bad input, naming the configuration file its sizes came from.
pub(crate) fn memory_err(e: bait_lab::budget::MemoryError, config: Option<&Path>) -> anyhow::Error {
    input_err(
        match config {
            Some(path) => e.in_file(path),
            None => e,
        }
        .to_string(),
    )
}

fn parse_controller(name: &str) -> anyhow::Result<ControllerKind> {
    ControllerKind::from_name(name).ok_or_else(|| {
        let names: Vec<&str> = ControllerKind::ALL.iter().map(|k| k.name()).collect();
        input_err(format!(
            "unknown controller `{name}`; one of: {}",
            names.join(", ")
        ))
    })
}

fn progress_bar(total: u64) -> ProgressBar {
    let bar = ProgressBar::new(total);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {wide_bar} {pos}/{len} trials ({eta} left)",
        )
        .expect("static template"),
    );
    bar
}

fn run(cfg: &Config, common: &Common, controllers: Vec<ControllerKind>, out: &Path) -> anyhow::Result<()> {
    check_memory(cfg, common, controllers.len())?;
    let plan = RunPlan {
        threads: common.threads,
        ..RunPlan::new(controllers, out)
    };
    let bar = progress_bar((plan.controllers.len() * cfg.experiment.trials) as u64);
    let started = std::time::Instant::now();
    let done = run_experiment(cfg, &plan, &|p| {
        if matches!(p, Progress::Resumed) {
            bar.set_message("resumed");
        }
        bar.inc(1);
    })
    .map_err(folder_err)
    .with_context(|| format!("running into {}", out.display()))?;
    bar.finish_and_clear();
    out!("{}", render(&done.summary, &done.timing));
    outln!(
        "wrote {} in {:.1} s",
        out.display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

fn reproduce(cfg: &Config, common: &Common, out: &Path) -> anyhow::Result<()> {
    let controllers = bait_lab::reproduce::paper_controllers();
    // The paired tests need two subjects: say so before running every trial.
    if cfg.experiment.trials < 2 {
        return Err(input_err(
            "`experiment.trials` must be at least 2 for `reproduce` (its statistics pair the trials)",
        ));
    }
    check_memory(cfg, common, controllers.len())?;
    let bar = progress_bar((controllers.len() * cfg.experiment.trials) as u64);
    let started = std::time::Instant::now();
    let result = bait_lab::reproduce::reproduce(cfg, out.to_path_buf(), common.threads, &|_| bar.inc(1))
        .map_err(|e| match e {
            bait_lab::reproduce::ReproduceError::Experiment(e) => folder_err(e),
            other => other.into(),
        })
        .with_context(|| format!("reproducing into {}", out.display()))?;
    bar.finish_and_clear();
    out!("{}", render(&result.summary, &result.timing));
    let stats = &result.stats;
    if let Some(a) = &stats.rm_anova {
        outln!(
            "rm-ANOVA on total lane progress over {} (the paper's conditions): F({:.0}, {:.0}) = {:.2}, p = {:.3e}, partial eta^2 = {:.3}",
            stats.conditions.join(", "),
            a.df1,
            a.df2,
            a.f,
            a.p,
            a.partial_eta_sq
        );
    }
    for u in &stats.undefined {
        eprintln!(
            "warning: {}: {}; report.md marks the findings that need it",
            u.test, u.reason
        );
    }
    outln!(
        "wrote {} (report.md, summary.json, stats.json, timing.md, figures/) in {:.1} s",
        out.display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

fn stats(test: StatsTest, file: &Path, json: bool) -> anyhow::Result<()> {
    use bait_lab::stats;
    // A table of observations (subject, condition, value) is small: 64 MiB holds some 3·10⁶.
    let bytes = bait::config::read_bounded(file, 64 << 20, "a table of observations")
        .map_err(|e| input_err(format!("cannot read {}: {e}", file.display())))?;
    let table = stats::LongTable::from_csv_reader(bytes.as_slice())
        .map_err(|e| input_err(format!("{}: {e}", file.display())))?;
    let bad = |e: stats::StatsError| input_err(format!("{}: {e}", file.display()));
    let (text, value) = match test {
        StatsTest::Anova => {
            let a = stats::rm_anova(&table).map_err(bad)?;
            let t = stats::pairwise_paired_t(&table).map_err(bad)?;
            let text = format!("{a}\n{}", stats::render_pairwise_t(&t));
            (text, serde_json::json!({ "rm_anova": a, "posthoc": t }))
        }
        StatsTest::Friedman => {
            let f = stats::friedman(&table).map_err(bad)?;
            let w = stats::pairwise_wilcoxon(&table).map_err(bad)?;
            let text = format!("{f}\n{}", stats::render_pairwise_wilcoxon(&w));
            (text, serde_json::json!({ "friedman": f, "posthoc": w }))
        }
        StatsTest::Wilcoxon => {
            let w = stats::pairwise_wilcoxon(&table).map_err(bad)?;
            let text = stats::render_pairwise_wilcoxon(&w);
            (text, serde_json::json!({ "wilcoxon": w }))
        }
    };
    if json {
        outln!("{}", serde_json::to_string_pretty(&value)?);
    } else {
        outln!("{text}");
    }
    Ok(())
}

/// The labelling settings and a thread pool sized by `--threads`.
fn label_setup(args: &LabelArgs) -> anyhow::Result<(bait_lab::label::LabelConfig, rayon::ThreadPool)> {
    let cfg = match &args.label_config {
        None => bait_lab::label::LabelConfig::default(),
        Some(path) => {
            let text = bait::config::read_config_file(path)
                .map_err(|e| input_err(format!("cannot read {}: {e}", path.display())))?;
            bait_lab::label::LabelConfig::from_toml_str(&text)
                .map_err(|e| input_err(format!("{}: {e}", path.display())))?
        }
    };
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(n) = args.threads {
        pool = pool.num_threads(n);
    }
    Ok((cfg, pool.build()?))
}

fn label(dir: &Path, out: Option<PathBuf>, args: &LabelArgs) -> anyhow::Result<()> {
    use bait_lab::label;
    let (cfg, pool) = label_setup(args)?;
    let out = out.unwrap_or_else(|| dir.join("labels.csv"));
    if let Some(record) = label::output_over_records(dir, &out) {
        return Err(input_err(format!(
            "--out {}: the labels would be written over {}, a file of the records; choose another file",
            out.display(),
            record.display()
        )));
    }
    // Checked before the labelling, which can take minutes.
    label::check_labels_output(&out).map_err(|e| input_err(format!("--out: {e}")))?;
    let started = std::time::Instant::now();
    let (records, labelling) = pool
        .install(|| label::label_folder(dir, &cfg))
        .map_err(|e| input_err(e.to_string()))?;
    let seconds = started.elapsed().as_secs_f64();
    for r in &records {
        outln!("{}: human model from {}", r.dir.display(), r.config_source);
    }
    for rep in labelling.reports().filter(|r| r.steps == 0) {
        outln!(
            "not labelled: {} trial {}: {}",
            rep.condition,
            rep.trial,
            rep.status
        );
    }
    let steps: usize = labelling.reports().map(|r| r.steps).sum();
    if steps == 0 {
        return Err(input_err(format!(
            "{}: no step could be labelled (the reasons are listed above)",
            dir.display()
        )));
    }
    let conv = label::write_labels(&out, &labelling)?;
    out!(
        "{}",
        label::render_checks(&label::check_labels(&records, &labelling))
    );
    let labelled = labelling.reports().filter(|r| r.steps > 0).count();
    outln!(
        "labelled {labelled} of {} sequences ({steps} steps) in {seconds:.1} s on {} threads; wrote {} and {}",
        labelling.sequences.len(),
        pool.current_num_threads(),
        out.display(),
        conv.display()
    );
    Ok(())
}

fn study_analyze(
    dir: &Path,
    out: &Path,
    bots: bait_lab::study::Bots,
    args: &LabelArgs,
) -> anyhow::Result<()> {
    use bait_lab::study::{analyze_folder_with, StudyError};
    let (cfg, pool) = label_setup(args)?;
    let started = std::time::Instant::now();
    let result = pool
        .install(|| analyze_folder_with(dir, out, &cfg, bots))
        .map_err(|e| match e {
            StudyError::Write(_) | StudyError::Plot(_) => anyhow::Error::new(e),
            other => input_err(other.to_string()),
        })?;
    let a = &result.analysis;
    outln!(
        "{} participants, conditions {}; {} exclusions (listed in the report)",
        a.participants.len(),
        a.conditions.join(", "),
        a.exclusions.len()
    );
    for n in &a.notes {
        outln!("note: {n}");
    }
    outln!(
        "wrote {} ({} files) in {:.1} s",
        out.join(files::REPORT).display(),
        result.files.len(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

fn sweep_err(e: bait_lab::sweep::SweepError) -> anyhow::Error {
    if e.is_input() {
        input_err(e.to_string())
    } else {
        e.into()
    }
}

/// `path` made absolute against the current folder (the Slurm jobs run elsewhere).
fn absolute(path: &Path) -> anyhow::Result<PathBuf> {
    Ok(std::path::absolute(path)?)
}

fn sweep(args: SweepArgs) -> anyhow::Result<()> {
    use bait_lab::sweep;
    match args.action {
        Some(SweepAction::Merge { dir }) => {
            let merged = sweep::merge(&dir, None).map_err(sweep_err)?;
            for ((point, summary), timing) in merged
                .grid
                .points
                .iter()
                .zip(&merged.summaries)
                .zip(&merged.timings)
            {
                let overrides: Vec<String> = point
                    .overrides
                    .iter()
                    .map(|(k, v)| format!("{k} = {v}"))
                    .collect();
                outln!("point {:04}: {}", point.index, overrides.join(", "));
                out!("{}", render(summary, timing));
                outln!();
            }
            outln!("wrote {}", merged.table.display());
            Ok(())
        }
        Some(SweepAction::Slurm {
            grid,
            out,
            array_size,
        }) => {
            let bait = std::env::current_exe().context("locating the bait executable")?;
            let submit = sweep::write_slurm(&absolute(&grid)?, &absolute(&out)?, array_size, &bait)
                .map_err(sweep_err)?;
            outln!(
                "wrote {}; submit with: bash {}",
                submit.display(),
                sweep::shell_quote(&submit.display().to_string())
            );
            Ok(())
        }
        None => {
            let (Some(grid_path), Some(out)) = (args.grid, args.out) else {
                return Err(input_err("usage: bait sweep GRID.toml --out DIR [--shard K/N]"));
            };
            let shard: sweep::Shard = args.shard.parse().map_err(sweep_err)?;
            let grid = sweep::Grid::load(&grid_path).map_err(sweep_err)?;
            let total = grid.unit_count();
            let bar = progress_bar(total.div_ceil(shard.count) as u64);
            let started = std::time::Instant::now();
            let report =
                sweep::run_shard(&grid, &out, shard, args.threads, &|_| bar.inc(1)).map_err(sweep_err)?;
            bar.finish_and_clear();
            outln!(
                "shard {}/{}: {} of {} work units ({} run, {} already done) into {} in {:.1} s",
                shard.index,
                shard.count,
                report.units,
                total,
                report.finished,
                report.resumed,
                out.display(),
                started.elapsed().as_secs_f64()
            );
            Ok(())
        }
    }
}

fn study_err(e: bait_study::StudyError) -> anyhow::Error {
    if e.is_input() {
        input_err(e.to_string())
    } else {
        anyhow::Error::new(e)
    }
}

fn study(command: StudyCommand) -> anyhow::Result<()> {
    let runtime = || tokio::runtime::Runtime::new().context("starting the async runtime");
    match command {
        StudyCommand::Analyze {
            dir,
            out,
            with_bots,
            label,
        } => {
            let bots = if with_bots {
                bait_lab::study::Bots::Kept
            } else {
                bait_lab::study::Bots::LeftOutBesidePeople
            };
            study_analyze(&dir, &out, bots, &label)
        }
        StudyCommand::Serve {
            db,
            host,
            port,
            step_ms,
            episodes,
            conditions,
            countdown_ms,
            input_grace_ms,
            max_permutations,
            max_missed_steps,
            max_connections,
            config,
        } => {
            let cfg = load_config_file(config.clone())?;
            let opts = bait_study::StudyOptions {
                episodes,
                conditions,
                step_ms,
                countdown_ms,
                input_grace_ms,
                max_permutations,
                max_missed_steps,
                max_connections,
            };
            let study = bait_study::Study::new(cfg, &opts).map_err(|e| match e {
                bait_study::StudyError::Memory(e) => memory_err(e, config.as_deref()),
                e => study_err(e),
            })?;
            runtime()?.block_on(async {
                // The handlers first: a signal once the page is announced stops the server
                // cleanly (a SIGTERM right after the announcement once killed it outright).
                let stop = stop_signal::StopSignal::install()
                    .context("installing the SIGINT and SIGTERM handlers")?;
                let server = bait_study::server::Server::start(&db, &host, port, study)
                    .await
                    .map_err(study_err)?;
                if server.on_all_interfaces() {
                    let addr = server.addr();
                    outln!("study page: {} on this machine", server.url());
                    outln!(
                        "listening on all interfaces ({addr}): from another machine, open \
                         http://<this machine's address>:{}/",
                        addr.port()
                    );
                } else {
                    outln!("study page: {}", server.url());
                }
                outln!(
                    "database: {} (Ctrl-C or SIGTERM stops; a participant id resumes where it left)",
                    db.display()
                );
                server.run_until(stop.wait()).await.map_err(study_err)
            })
        }
        StudyCommand::Bot {
            url,
            participants,
            seed,
        } => {
            let started = std::time::Instant::now();
            let bots = runtime()?
                .block_on(bait_study::bot::run_bots(&url, participants, seed))
                .map_err(study_err)?;
            let steps: usize = bots.iter().map(|b| b.steps).sum();
            let episodes: usize = bots.iter().map(|b| b.episodes).sum();
            let errors: usize = bots.iter().map(|b| b.errors.len()).sum();
            let done = bots.iter().filter(|b| b.done).count();
            let ids: Vec<&str> = bots
                .iter()
                .map(|b| b.participant.as_str())
                .filter(|id| !id.is_empty())
                .collect();
            outln!(
                "{done}/{participants} bots finished: {episodes} episodes, {steps} steps driven, {errors} error messages, {:.1} s",
                started.elapsed().as_secs_f64()
            );
            outln!(
                "participants: {}",
                if ids.is_empty() {
                    "none".to_string()
                } else {
                    ids.join(", ")
                }
            );
            if done < participants {
                anyhow::bail!("{} bot(s) did not finish the study", participants - done);
            }
            Ok(())
        }
        StudyCommand::Export { db, out } => {
            let summary = bait_study::export::export(&db, &out).map_err(study_err)?;
            for c in &summary.conditions {
                let latency = c.latency_ms.map_or(String::new(), |(median, p99)| {
                    format!("; step latency median {median:.2} ms, p99 {p99:.2} ms")
                });
                let aborted = match c.aborted {
                    0 => String::new(),
                    n => format!("; {n} aborted attempt(s), not exported"),
                };
                outln!(
                    "{}: {} episodes, {} steps{latency}{aborted}",
                    c.condition,
                    c.episodes,
                    c.steps
                );
            }
            outln!(
                "{} participants, {} sessions, {} Likert rows; wrote {}",
                summary.participants,
                summary.sessions,
                summary.likert_rows,
                out.display()
            );
            for note in summary.notes() {
                outln!("note: {note}");
            }
            Ok(())
        }
    }
}

fn dispatch(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Study { command } => study(command),
        Command::Config => {
            out!("{}", Config::default().to_toml_string_with_unset());
            Ok(())
        }
        Command::Controllers => {
            for k in ControllerKind::ALL {
                outln!("{}", k.name());
            }
            Ok(())
        }
        Command::Reproduce { out, common } => {
            let cfg = load_config(&common)?;
            reproduce(&cfg, &common, &out)
        }
        Command::Stats { test, file, json } => stats(test, &file, json),
        Command::Ros { action } => ros::ros(action),
        Command::Label {
            dir,
            out,
            label: args,
        } => label(&dir, out, &args),
        Command::Sweep(args) => sweep(args),
        Command::Bench {
            controller,
            episodes,
            config,
            json,
            figure,
        } => {
            let kind = parse_controller(&controller)?;
            let cfg = load_config_file(config.clone())?;
            // The figure is drawn once every row has run: a folder that cannot be made is
            // refused before, not after minutes of benchmarks.
            if let Some(dir) = &figure {
                std::fs::create_dir_all(dir)
                    .map_err(|e| input_err(format!("--figure {}: {e}", dir.display())))?;
            }
            // The configuration's own sizes first, then the scaling rows.
            let grid = bait_lab::bench::bench_grid(&cfg);
            // A refusal names `--episodes` (which the bench plays, not the file's), or the file.
            let bench = bait_lab::bench::run_bench(&cfg, kind, &grid, episodes).map_err(|e| match e {
                bait_lab::bench::BenchError::Memory(row) if row.source.field == "experiment.episodes" => {
                    input_err(format!("--episodes {episodes}: {row}"))
                }
                bait_lab::bench::BenchError::Memory(row) => {
                    let name = row.name();
                    memory_err(row.source, config.as_deref()).context(name)
                }
                run => run.into(),
            })?;
            // A scaling row too large for this machine is left out, with the reason.
            for row in &bench.skipped {
                eprintln!("warning: {}", row.left_out());
            }
            let rows = bench.rows;
            if json {
                outln!("{}", serde_json::to_string_pretty(&rows)?);
            } else {
                outln!(
                    "per-step wall time of `{}` (median and p99); the planner's rollouts run on {} threads \
                     when K >= {}, the filter's likelihoods when N_phi*N_z >= {} (0: never)",
                    kind.name(),
                    rayon::current_num_threads(),
                    cfg.planner.parallel_min_samples,
                    cfg.filter.parallel_min_particles
                );
                let source = match &config {
                    Some(path) => path.display().to_string(),
                    None => "the default configuration".to_string(),
                };
                outln!(
                    "first row: the sizes of {source} (planner.samples, filter.n_phi, filter.n_z); then K and \
                     N_phi*N_z scaled from the paper's K = {}, N_phi*N_z = {}:",
                    bait_lab::bench::PAPER_SAMPLES,
                    bait_lab::bench::PAPER_PARTICLES
                );
                out!("{}", bait_lab::bench::render_bench(&rows));
            }
            if let Some(dir) = figure {
                for path in bait_lab::plot::write_bench_figure(&rows, &dir)? {
                    eprintln!("wrote {}", path.display());
                }
            }
            Ok(())
        }
        Command::Run {
            controller,
            out,
            common,
        } => {
            let kind = parse_controller(&controller)?;
            let cfg = load_config(&common)?;
            run(&cfg, &common, vec![kind], &out)
        }
    }
}

/// `e` and its causes, joined by ": ", leaving out a cause whose text the error above it
/// already ends with (an error that shows its source in its own message would otherwise
/// repeat it: "a vs b: undefined: undefined").
fn error_chain(e: &anyhow::Error) -> String {
    let mut text = String::new();
    let mut above = String::new();
    for cause in e.chain() {
        let here = cause.to_string();
        if !above.ends_with(&here) {
            if !text.is_empty() {
                text.push_str(": ");
            }
            text.push_str(&here);
        }
        above = here;
    }
    text
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match dispatch(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if e.downcast_ref::<StdoutClosed>().is_some() => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", error_chain(&e));
            if e.downcast_ref::<InputError>().is_some() {
                ExitCode::from(2)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_error_chain_names_each_cause_once() {
        let pair = bait_lab::stats::StatsError::Pair {
            a: "x".into(),
            b: "y".into(),
            source: Box::new(bait_lab::stats::StatsError::ZeroVariance {
                test: "paired t-test",
                reason: "all paired differences are equal",
            }),
        };
        let e = anyhow::Error::new(pair).context("reproducing into out");
        assert_eq!(
            error_chain(&e),
            "reproducing into out: x vs y: paired t-test: undefined because all paired differences are equal"
        );
        let io = std::io::Error::other("disk full");
        let e = anyhow::Error::new(io).context("writing steps.csv");
        assert_eq!(error_chain(&e), "writing steps.csv: disk full");
    }
}
