//! `bait ros demo`: the BAIT node, a simulated vehicle and a simulated human-car node, each a
//! ROS 2 node with its own DDS participant, talking only over DDS.
//!
//! [`run`] must be called inside a network namespace whose only interface is `lo` (the
//! command re-executes itself under `unshare`, see [`crate::netns`]); it refuses otherwise,
//! so DDS multicast never reaches the host's interfaces. A driver node plays the episode
//! protocol: it resets the simulated cars ([`crate::sim::RESET_TOPIC`]), publishes the
//! episode start, and waits for the BAIT node's diagnostics to report the episode closed.

use crate::bridge::RunSummary;
use crate::config::RosConfig;
use crate::msg::{Bool, DiagnosticArray, Odometry};
use crate::node::{advertise, context, drain, new_node, subscribe, BaitNode, NodeError};
use crate::sim::{reset_topic, HumanCarSim, VehicleSim};
use bait::Config;
use serde::Serialize;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

/// Why the demo failed.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    /// Not inside a namespace whose only interface is lo.
    #[error("refusing to start DDS outside an isolated network namespace (interfaces: {0:?})")]
    NotIsolated(Vec<String>),
    /// A node could not be created.
    #[error(transparent)]
    Node(#[from] NodeError),
    /// The nodes never found each other, or an episode never ended.
    #[error("timed out: {0}")]
    Timeout(String),
    /// The system refused a thread for one of the nodes.
    #[error("cannot start the thread of {0}: {1}")]
    Thread(String, String),
}

/// What `bait ros demo` prints.
#[derive(Debug, Clone, Serialize)]
pub struct DemoSummary {
    /// The BAIT node's run.
    #[serde(flatten)]
    pub run: RunSummary,
    /// Grid actions the simulated human chose.
    pub human_decisions: usize,
    /// The network interfaces of the namespace the demo ran in.
    pub interfaces: Vec<String>,
}

fn spawn<T: Send + 'static>(
    name: &str,
    ready: mpsc::Sender<Result<(), String>>,
    body: impl FnOnce(mpsc::Sender<Result<(), String>>) -> T + Send + 'static,
) -> Result<std::thread::JoinHandle<T>, DemoError> {
    std::thread::Builder::new()
        .name(name.to_string())
        .spawn(move || body(ready))
        .map_err(|e| DemoError::Thread(name.to_string(), e.to_string()))
}

/// Waits for a diagnostic that satisfies `done` until `deadline` (None: no deadline).
fn wait_diag(
    diag: &ros2_client::Subscription<DiagnosticArray>,
    errors: &mut u64,
    deadline: impl Into<Option<Instant>>,
    what: &str,
    mut done: impl FnMut(&crate::msg::DiagnosticStatus) -> bool,
) -> Result<(), DemoError> {
    let deadline = deadline.into();
    while deadline.is_none_or(|d| Instant::now() < d) {
        for d in drain(diag, errors) {
            if d.status.iter().any(&mut done) {
                return Ok(());
            }
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    Err(DemoError::Timeout(what.to_string()))
}

/// Runs `episodes` episodes of `model.experiment.steps` steps at `cfg.period` and returns the
/// summary; the BAIT node's records go to `out` when given.
pub fn run(
    cfg: &RosConfig,
    model: &Config,
    episodes: usize,
    out: Option<&Path>,
) -> Result<DemoSummary, DemoError> {
    let interfaces = crate::netns::interfaces().unwrap_or_default();
    if interfaces != ["lo"] {
        return Err(DemoError::NotIsolated(interfaces));
    }
    let shutdown = Arc::new(AtomicBool::new(false));
    let (ready_tx, ready_rx) = mpsc::channel::<Result<(), String>>();

    let vehicle = {
        let (cfg, model, stop) = (cfg.clone(), model.clone(), shutdown.clone());
        spawn("sim-vehicle", ready_tx.clone(), move |ready| {
            match VehicleSim::new(&cfg, &model) {
                Ok(mut v) => {
                    let _ = ready.send(Ok(()));
                    v.run(&stop);
                }
                Err(e) => {
                    let _ = ready.send(Err(e.to_string()));
                }
            }
            0
        })?
    };
    // A node thread the system refuses stops the ones already running.
    let stop_all = || shutdown.store(true, Ordering::Relaxed);
    let human = {
        let (cfg, model, stop) = (cfg.clone(), model.clone(), shutdown.clone());
        spawn(
            "sim-human-car",
            ready_tx.clone(),
            move |ready| match HumanCarSim::new(&cfg, &model) {
                Ok(mut h) => {
                    let _ = ready.send(Ok(()));
                    h.run(&stop);
                    h.actions.len()
                }
                Err(e) => {
                    let _ = ready.send(Err(e.to_string()));
                    0
                }
            },
        )
    };
    let human = match human {
        Ok(human) => human,
        Err(e) => {
            stop_all();
            let _ = vehicle.join();
            return Err(e);
        }
    };
    let bait = {
        let (cfg, model, stop) = (cfg.clone(), model.clone(), shutdown.clone());
        let out = out.map(Path::to_path_buf);
        spawn("bait-node", ready_tx, move |ready| {
            match BaitNode::new(&cfg, &model, out.as_deref()) {
                Ok(mut n) => {
                    n.bridge_mut().set_max_episodes(episodes);
                    let _ = ready.send(Ok(()));
                    Some(n.run(&stop))
                }
                Err(e) => {
                    let _ = ready.send(Err(e.to_string()));
                    None
                }
            }
        })
    };
    let bait = match bait {
        Ok(bait) => bait,
        Err(e) => {
            stop_all();
            let _ = human.join();
            let _ = vehicle.join();
            return Err(e);
        }
    };
    let result = drive(cfg, model, episodes, &ready_rx, &shutdown);
    shutdown.store(true, Ordering::Relaxed);
    let human_decisions = human.join().unwrap_or(0);
    let _ = vehicle.join();
    let run = bait.join().ok().flatten();
    result?;
    Ok(DemoSummary {
        run: run.ok_or_else(|| DemoError::Timeout("the BAIT node did not finish".into()))?,
        human_decisions,
        interfaces,
    })
}

/// The driver: waits for the three nodes, then plays the episodes.
fn drive(
    cfg: &RosConfig,
    model: &Config,
    episodes: usize,
    ready: &mpsc::Receiver<Result<(), String>>,
    shutdown: &AtomicBool,
) -> Result<(), DemoError> {
    for _ in 0..3 {
        match ready.recv_timeout(Duration::from_secs(30)) {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(DemoError::Node(NodeError::Dds(e))),
            Err(_) => return Err(DemoError::Timeout("a node did not start".into())),
        }
    }
    let ctx = context(cfg.domain_id, cfg.loopback_only)?;
    let mut node = new_node(&ctx, "demo_driver")?;
    let reset = advertise::<Bool>(&mut node, &reset_topic())?;
    let start = advertise::<Bool>(&mut node, &cfg.topics.episode_start)?;
    let diag = subscribe::<DiagnosticArray>(&mut node, &cfg.topics.diagnostics)?;
    let ego = subscribe::<Odometry>(&mut node, &cfg.topics.ego_odom)?;
    let human = subscribe::<Odometry>(&mut node, &cfg.topics.human_odom)?;
    let mut errors = 0;

    // Discovery: the driver hears all three nodes.
    let deadline = Instant::now() + Duration::from_secs(30);
    let (mut seen_ego, mut seen_human) = (false, false);
    wait_diag(&diag, &mut errors, deadline, "discovering the BAIT node", |_| {
        true
    })?;
    while !(seen_ego && seen_human) {
        if Instant::now() > deadline {
            return Err(DemoError::Timeout("discovering the simulated cars".into()));
        }
        seen_ego |= !drain(&ego, &mut errors).is_empty();
        seen_human |= !drain(&human, &mut errors).is_empty();
        std::thread::sleep(Duration::from_millis(5));
    }
    // Let the writers' matches settle too (discovery is symmetric but not simultaneous).
    std::thread::sleep(Duration::from_millis(500));

    let period = Duration::from_secs_f64(cfg.period);
    // Twice the episode's periods and a margin; a time beyond any deadline waits forever.
    let episode_time = Duration::try_from_secs_f64(cfg.period * (model.experiment.steps as f64 * 2.0 + 10.0))
        .ok()
        .and_then(|t| t.checked_add(Duration::from_secs(30)));
    for k in 0..episodes {
        if shutdown.load(Ordering::Relaxed) {
            break;
        }
        reset
            .publish(Bool { data: true })
            .map_err(|e| DemoError::Node(NodeError::Dds(format!("{e:?}"))))?;
        // The cars publish their start poses within a few sub-steps; the node must see them
        // (and no older pose) before the episode opens.
        std::thread::sleep(period.max(Duration::from_millis(300)));
        let open = |d: &crate::msg::DiagnosticStatus| d.value("phase") == Some("episode");
        let mut opened = Err(DemoError::Timeout(format!("episode {k} did not start")));
        for _ in 0..3 {
            start
                .publish(Bool { data: true })
                .map_err(|e| DemoError::Node(NodeError::Dds(format!("{e:?}"))))?;
            opened = wait_diag(
                &diag,
                &mut errors,
                Instant::now() + period * 3 + Duration::from_secs(1),
                "episode start",
                open,
            );
            if opened.is_ok() {
                break;
            }
        }
        opened?;
        let done = (k + 1).to_string();
        wait_diag(
            &diag,
            &mut errors,
            episode_time.and_then(|t| Instant::now().checked_add(t)),
            &format!("episode {k} did not end"),
            |d| d.value("episodes_done") == Some(done.as_str()),
        )?;
    }
    Ok(())
}
