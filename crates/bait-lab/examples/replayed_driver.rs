//! A [`HumanAgent`] from a log: replays the human actions of a recorded `steps.csv` (here
//! bait's `examples/data/`, a `bait-adapt` run), trial by trial and episode by episode, against
//! the controller of the recording with the recording's seeds. The robot then sees exactly what it saw, so it
//! plans exactly the recorded controls; the replayed records leave the ground truth empty.
//!
//! `cargo run -p bait-lab --example replayed_driver [-- STEPS.csv CONFIG.toml]`

use bait::control::ControllerKind;
use bait::human::{EpisodeEnd, HumanAgent, HumanView};
use bait::Config;
use bait_lab::records::StepRecord;
use bait_lab::runner::{build_controller, run_trial_with, Robot};

/// Replays the recorded grid actions of one trial, one episode after the other.
struct ReplayedDriver {
    episodes: Vec<Vec<usize>>,
    episode: usize,
    step: usize,
}

impl HumanAgent for ReplayedDriver {
    fn begin_episode(&mut self) {
        self.step = 0;
    }

    fn end_episode(&mut self, _end: &EpisodeEnd) {
        self.episode += 1;
    }

    fn act(&mut self, view: &HumanView<'_>) -> usize {
        let recorded = self
            .episodes
            .get(self.episode)
            .and_then(|e| e.get(self.step))
            .copied();
        self.step += 1;
        // Past the end of the log the driver coasts (the grid action nearest zero control).
        recorded.unwrap_or_else(|| view.features.nearest_action(bait::sim::Control::default()))
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let data = concat!(env!("CARGO_MANIFEST_DIR"), "/../bait/examples/data");
    let mut args = std::env::args().skip(1);
    let steps = args.next().unwrap_or_else(|| format!("{data}/steps.csv"));
    let config = args.next().unwrap_or_else(|| format!("{data}/config.toml"));
    let cfg = Config::from_toml_str(&std::fs::read_to_string(&config)?)?;
    let log: Vec<StepRecord> = csv::Reader::from_path(&steps)?
        .deserialize()
        .collect::<Result<_, _>>()?;
    if log.is_empty() {
        return Err("no rows".into());
    }
    // Each (controller, trial) of the log is replayed against a controller of its own.
    let (mut replayed, mut same) = (0, 0);
    for recorded in log.chunk_by(|a, b| a.controller == b.controller && a.trial == b.trial) {
        let (first, trial) = (&recorded[0], recorded[0].trial);
        let kind = ControllerKind::from_name(&first.controller).ok_or("unknown controller")?;
        let mut episodes: Vec<Vec<usize>> = Vec::new();
        for r in recorded {
            if episodes.len() <= r.episode {
                episodes.resize(r.episode + 1, Vec::new());
            }
            episodes[r.episode].push(r.human_action);
        }
        let mut driver = ReplayedDriver {
            episodes,
            episode: 0,
            step: 0,
        };
        let mut controller = build_controller(&cfg, kind, trial);
        let robot = Robot {
            controller: &mut *controller,
            name: kind.name(),
            stream_id: kind.stream_id(),
        };
        let replay = run_trial_with(&cfg, robot, trial, &mut driver)?;
        same += replay
            .steps
            .iter()
            .zip(recorded)
            .filter(|(a, b)| {
                (a.robot_steer, a.robot_accel, a.phi_hat) == (b.robot_steer, b.robot_accel, b.phi_hat)
            })
            .count();
        replayed += replay.steps.len();
        let progress: f64 = replay.episodes.iter().map(|e| e.lane_progress).sum();
        println!(
            "trial {trial}: replayed {} steps against `{}`; lane progress {progress:.2}; ground truth recorded: {}",
            replay.steps.len(),
            kind.name(),
            replay.steps.iter().any(|r| r.phi_gt.is_some())
        );
    }
    println!(
        "{same} of {} recorded steps replayed with the recorded robot control and φ̂",
        log.len()
    );
    if same != log.len() || replayed != log.len() {
        return Err("the replay departed from the recording".into());
    }
    Ok(())
}
