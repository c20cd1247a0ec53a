//! `bait ros`: the BAIT node on a vehicle over ROS 2, and a self-contained demo of it.

use crate::stop_signal::StopSignal;
use crate::{episodes_arg, input_err, load_config, memory_err, Common};
use anyhow::Context;
use bait_ros::bridge::{BridgeError, Records};
use bait_ros::node::NodeError;
use bait_ros::RosConfig;
use std::ffi::OsString;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// What `bait ros` does.
#[derive(clap::Subcommand)]
pub(crate) enum RosAction {
    /// Run the BAIT node against the vehicle's ROS 2 graph (topics, QoS, road frame and
    /// safety limits from --ros-config).
    Run {
        /// Node configuration (TOML; `bait ros config` prints the defaults).
        #[arg(long)]
        ros_config: Option<PathBuf>,
        /// Stop after this many episodes, 1 to 10 000 (default: run until killed).
        #[arg(long, value_parser = episodes_arg, allow_negative_numbers = true)]
        max_episodes: Option<usize>,
        /// Steps per episode.
        #[arg(long, allow_negative_numbers = true)]
        steps: Option<usize>,
        /// Records folder (steps.csv, episodes.csv, safety.csv, ros_summary.json).
        #[arg(long, default_value = "results/ros", value_parser = crate::folder_arg)]
        out: PathBuf,
        /// Master seed (the filter's and the planner's random streams).
        #[arg(long, allow_negative_numbers = true)]
        seed: Option<u64>,
        /// Model configuration (TOML); missing keys take the paper's defaults.
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// The node, a simulated vehicle and a simulated human car over DDS, inside a network
    /// namespace of their own.
    Demo {
        /// Steps per episode.
        #[arg(long, default_value_t = 75, allow_negative_numbers = true)]
        steps: usize,
        /// Episodes, 1 to 10 000.
        #[arg(long, default_value_t = 2, value_parser = episodes_arg, allow_negative_numbers = true)]
        episodes: usize,
        /// Control period (s, 0.001 to 60); the simulated cars run the scene at world.dt per
        /// period.
        #[arg(long, value_parser = period_arg, allow_negative_numbers = true)]
        period: Option<f64>,
        /// Node configuration (TOML).
        #[arg(long)]
        ros_config: Option<PathBuf>,
        /// Model configuration (TOML).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Records folder.
        #[arg(long, value_parser = crate::folder_arg)]
        out: Option<PathBuf>,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Print the default node configuration (TOML).
    Config,
}

/// A control period in seconds, within the node's bounds.
fn period_arg(s: &str) -> Result<f64, String> {
    use bait_ros::config::{MAX_PERIOD, MIN_PERIOD};
    match s.parse::<f64>() {
        Ok(p) if (MIN_PERIOD..=MAX_PERIOD).contains(&p) => Ok(p),
        _ => Err(format!(
            "must be a number of seconds from {MIN_PERIOD} to {MAX_PERIOD}"
        )),
    }
}

/// Two flags that Ctrl-C (SIGINT) or, on Unix, SIGTERM (what `kill`, systemd and a launch
/// system send) set: the first signal sets the first, so that the node holds the car at a
/// stop, closes its episode and writes its records before it exits instead of dying
/// mid-command; a second signal sets the second, which ends that stop hold at once (the
/// records are already written). The handlers are installed before this returns.
fn stop_on_signal() -> anyhow::Result<(Arc<AtomicBool>, Arc<AtomicBool>)> {
    let (stop_flag, abort_flag) = (Arc::new(AtomicBool::new(false)), Arc::new(AtomicBool::new(false)));
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the signal handler")?;
    let stop = runtime
        .block_on(async { StopSignal::install() })
        .context("installing the SIGINT and SIGTERM handlers")?;
    let (set_stop, set_abort) = (stop_flag.clone(), abort_flag.clone());
    std::thread::spawn(move || {
        runtime.block_on(stop.wait());
        // The handlers for the second signal, before the node hears of the first (tokio keeps
        // its process-wide handlers installed, so a signal in between is not fatal).
        let again = runtime.block_on(async { StopSignal::install() });
        let _ = writeln!(
            std::io::stderr().lock(),
            "bait ros: stopping (the car is held at a stop, the records written; a second \
             Ctrl-C or SIGTERM ends the hold)"
        );
        set_stop.store(true, Ordering::Relaxed);
        if let Ok(again) = again {
            runtime.block_on(again.wait());
            let _ = writeln!(std::io::stderr().lock(), "bait ros: second signal, exiting now");
            set_abort.store(true, Ordering::Relaxed);
        }
    });
    Ok((stop_flag, abort_flag))
}

fn load_ros_config(path: Option<&Path>) -> anyhow::Result<RosConfig> {
    match path {
        None => Ok(RosConfig::default()),
        Some(path) => {
            let text = bait::config::read_config_file(path)
                .map_err(|e| input_err(format!("cannot read {}: {e}", path.display())))?;
            RosConfig::from_toml_str(&text).map_err(|e| input_err(format!("{}: {e}", path.display())))
        }
    }
}

pub(crate) fn ros(action: RosAction) -> anyhow::Result<()> {
    match action {
        RosAction::Config => {
            out!("{}", RosConfig::default().to_toml_string());
            Ok(())
        }
        RosAction::Run {
            ros_config,
            max_episodes,
            steps,
            out,
            seed,
            config,
        } => {
            let cfg = load_ros_config(ros_config.as_deref())?;
            // A vehicle node plays episodes until stopped: the experiment's trials and
            // episodes do not apply, so only the seed and the model are taken.
            let common = Common {
                trials: None,
                episodes: None,
                seed,
                config,
                threads: None,
            };
            let mut model = load_config(&common)?;
            if let Some(s) = steps {
                model.experiment.steps = s;
            }
            model.validate().map_err(|e| input_err(e.to_string()))?;
            bait_lab::budget::check_sessions(&model, 1, bait_lab::budget::Robot::Planned)
                .map_err(|e| memory_err(e, common.config.as_deref()))?;
            if (cfg.period - model.world.dt).abs() > 1e-9 {
                eprintln!(
                    "warning: the control period ({} s) differs from the model's world.dt ({} s): \
                     the filter and the planner assume one step of world.dt per period",
                    cfg.period, model.world.dt
                );
            }
            // Before any DDS traffic: a folder of an earlier drive is refused as it stands.
            Records::check_unused(&out).map_err(|e| input_err(e.to_string()))?;
            // The handlers first: a signal once the records exist stops the node cleanly (one
            // right after they were written once killed it outright).
            let (stop, abort) = stop_on_signal()?;
            // The bridge writes the records' files (their header lines) as it is made.
            let mut node = bait_ros::node::BaitNode::new(&cfg, &model, Some(&out)).map_err(|e| match e {
                NodeError::Bridge(e @ BridgeError::RecordsExist { .. }) => input_err(e.to_string()),
                e => {
                    anyhow::Error::new(e).context(format!("starting the node (records in {})", out.display()))
                }
            })?;
            if let Some(n) = max_episodes {
                node.bridge_mut().set_max_episodes(n);
            }
            eprintln!(
                "bait ros: node `{}` on domain {} ({}), period {} s; waiting for odometry on {} and {}",
                cfg.node_name,
                cfg.domain_id,
                if cfg.loopback_only {
                    "loopback only"
                } else {
                    "all interfaces"
                },
                cfg.period,
                cfg.topics.ego_odom.name,
                cfg.topics.human_odom.name
            );
            let summary = node.run_until(&stop, &abort);
            outln!("{}", serde_json::to_string_pretty(&summary)?);
            Ok(())
        }
        RosAction::Demo {
            steps,
            episodes,
            period,
            ros_config,
            config,
            out,
            json,
        } => {
            let mut cfg = load_ros_config(ros_config.as_deref())?;
            if let Some(p) = period {
                cfg.period = p;
            }
            // The demo's nodes only ever talk over the namespace's loopback.
            cfg.loopback_only = true;
            cfg.validate().map_err(|e| input_err(e.to_string()))?;
            let common = Common {
                trials: None,
                episodes: Some(episodes),
                seed: None,
                config,
                threads: None,
            };
            let mut model = load_config(&common)?;
            model.experiment.steps = steps;
            model.validate().map_err(|e| input_err(e.to_string()))?;
            bait_lab::budget::check_sessions(&model, 1, bait_lab::budget::Robot::Planned)
                .map_err(|e| memory_err(e, common.config.as_deref()))?;
            if steps == 0 {
                return Err(input_err("`--steps` must be at least 1"));
            }
            if let Some(dir) = &out {
                Records::check_unused(dir).map_err(|e| input_err(e.to_string()))?;
            }
            if !bait_ros::netns::reexecuted() {
                let args: Vec<OsString> = std::env::args_os().skip(1).collect();
                let status = bait_ros::netns::reexec_isolated(&args)
                    .map_err(|e| anyhow::anyhow!("cannot run `unshare` for a network namespace: {e}"))?;
                return match status.code() {
                    Some(0) => Ok(()),
                    Some(2) => Err(input_err("the demo refused its input (see above)")),
                    code => Err(anyhow::anyhow!(
                        "the demo failed inside its network namespace (exit {code:?}); it needs \
                         root or unprivileged user namespaces for `unshare --net`"
                    )),
                };
            }
            bait_ros::netns::prepare()?;
            let summary = bait_ros::demo::run(&cfg, &model, episodes, out.as_deref())?;
            if json {
                outln!("{}", serde_json::to_string_pretty(&summary)?);
            } else {
                let r = &summary.run;
                outln!(
                    "bait ros demo ({} in a network namespace with only {:?}): {} episodes, {} steps, \
                     {} commands published ({} stops), merged {}, collisions {}, watchdog stops {}, \
                     overruns {}, plans without a safe rollout {}; step latency median {:.2} ms, \
                     p99 {:.2} ms at a {} s period",
                    cfg.controller,
                    summary.interfaces,
                    r.episodes,
                    r.steps,
                    r.commands_published,
                    r.stop_commands,
                    r.merged,
                    r.collisions,
                    r.watchdog_stops,
                    r.overruns,
                    r.no_safe_plans,
                    r.step_latency_ms.median,
                    r.step_latency_ms.p99,
                    r.period_s
                );
            }
            Ok(())
        }
    }
}
