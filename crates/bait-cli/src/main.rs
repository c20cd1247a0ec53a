//! `bait`: run, reproduce and analyse BAIT experiments from the command line.
//!
//! A thin clap layer over `bait-lab`. Exit codes: 0 success, 2 bad input (usage, an invalid
//! or unreadable configuration, a bad data file), 1 any other failure.

use anyhow::Context;
use bait::control::ControllerKind;
use bait::Config;
use bait_lab::experiment::{run_experiment, Progress, RunPlan};
use bait_lab::summary::render;
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "bait",
    version,
    about = "Belief-Aware Influence and Trust: repeated lane-merge experiments"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(clap::Args)]
struct Common {
    /// Number of trials (simulated subjects).
    #[arg(long)]
    trials: Option<usize>,
    /// Episodes per trial.
    #[arg(long)]
    episodes: Option<usize>,
    /// Master seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Configuration file (TOML); missing keys take the paper's defaults.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Worker threads (default: one per core).
    #[arg(long)]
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
        #[arg(long, default_value = "results/run")]
        out: PathBuf,
        #[command(flatten)]
        common: Common,
    },
    /// Reproduce the paper's simulation experiment: every controller, statistics, figures, report.
    Reproduce {
        /// Output folder (an interrupted run in it is resumed).
        #[arg(long, default_value = "results/paper")]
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
    /// Time the filter, the planner and a whole control step at the paper's sizes and beyond.
    Bench {
        /// Controller to time.
        #[arg(long, default_value = "bait-adapt")]
        controller: String,
        /// Episodes (of the configured steps) played per row.
        #[arg(long, default_value_t = 2)]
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
    /// Print the default configuration (every parameter, as TOML).
    Config,
    /// List the controllers.
    Controllers,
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

fn load_config(common: &Common) -> anyhow::Result<Config> {
    let mut cfg = match &common.config {
        None => Config::default(),
        Some(path) => {
            let text = std::fs::read_to_string(path)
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
    if common.threads == Some(0) {
        return Err(input_err("invalid value for `--threads`: must be at least 1"));
    }
    Ok(cfg)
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

fn run(
    cfg: &Config,
    controllers: Vec<ControllerKind>,
    out: &Path,
    threads: Option<usize>,
) -> anyhow::Result<()> {
    let plan = RunPlan {
        controllers,
        out: out.to_path_buf(),
        threads,
    };
    let bar = progress_bar((plan.controllers.len() * cfg.experiment.trials) as u64);
    let started = std::time::Instant::now();
    let (_, summary) = run_experiment(cfg, &plan, &|p| {
        if matches!(p, Progress::Resumed) {
            bar.set_message("resumed");
        }
        bar.inc(1);
    })
    .with_context(|| format!("running into {}", out.display()))?;
    bar.finish_and_clear();
    print!("{}", render(&summary));
    println!(
        "wrote {} in {:.1} s",
        out.display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

fn reproduce(cfg: &Config, out: &Path, threads: Option<usize>) -> anyhow::Result<()> {
    let controllers = bait_lab::reproduce::paper_controllers();
    let bar = progress_bar((controllers.len() * cfg.experiment.trials) as u64);
    let started = std::time::Instant::now();
    let result = bait_lab::reproduce::reproduce(cfg, out.to_path_buf(), threads, &|_| bar.inc(1))
        .with_context(|| format!("reproducing into {}", out.display()))?;
    bar.finish_and_clear();
    print!("{}", render(&result.summary));
    let a = &result.stats.rm_anova;
    println!(
        "rm-ANOVA on total lane progress: F({:.0}, {:.0}) = {:.2}, p = {:.3e}, partial eta^2 = {:.3}",
        a.df1, a.df2, a.f, a.p, a.partial_eta_sq
    );
    println!(
        "wrote {} (report.md, summary.json, stats.json, figures/) in {:.1} s",
        out.display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

fn stats(test: StatsTest, file: &Path, json: bool) -> anyhow::Result<()> {
    use bait_lab::stats;
    let reader =
        std::fs::File::open(file).map_err(|e| input_err(format!("cannot read {}: {e}", file.display())))?;
    let table = stats::LongTable::from_csv_reader(reader)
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
        println!("{}", serde_json::to_string_pretty(&value)?);
    } else {
        println!("{text}");
    }
    Ok(())
}

fn dispatch(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Config => {
            print!("{}", Config::default().to_toml_string());
            Ok(())
        }
        Command::Controllers => {
            for k in ControllerKind::ALL {
                println!("{}", k.name());
            }
            Ok(())
        }
        Command::Reproduce { out, common } => {
            let cfg = load_config(&common)?;
            reproduce(&cfg, &out, common.threads)
        }
        Command::Stats { test, file, json } => stats(test, &file, json),
        Command::Bench {
            controller,
            episodes,
            config,
            json,
            figure,
        } => {
            let kind = parse_controller(&controller)?;
            let common = Common {
                trials: None,
                episodes: None,
                seed: None,
                config,
                threads: None,
            };
            let cfg = load_config(&common)?;
            if episodes == 0 {
                return Err(input_err("invalid value for `--episodes`: must be at least 1"));
            }
            let rows = bait_lab::bench::run_bench(&cfg, kind, &bait_lab::bench::DEFAULT_GRID, episodes)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&rows)?);
            } else {
                println!(
                    "per-step wall time of `{}` (median and p99); the planner's rollouts run on {} threads \
                     when K >= {}:",
                    kind.name(),
                    rayon::current_num_threads(),
                    cfg.planner.parallel_min_samples
                );
                print!("{}", bait_lab::bench::render_bench(&rows));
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
            run(&cfg, vec![kind], &out, common.threads)
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match dispatch(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            if e.downcast_ref::<InputError>().is_some() {
                ExitCode::from(2)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}
