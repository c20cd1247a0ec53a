//! Feeds a recorded `steps.csv` of `bait run` or `bait reproduce` (here `examples/data/`,
//! written by `bait run --controller bait-adapt` with `examples/data/config.toml`) through
//! fresh hierarchical filters seeded as the run's were (one per controller and trial), and
//! checks that they reproduce the recorded posterior φ̂, ẑ, b_y exactly. (A vehicle's
//! records, `bait ros`, are states measured by odometry, not the model's physics, so they do
//! not replay exactly.)
//!
//! `cargo run --example filter_replay [-- STEPS.csv CONFIG.toml]`
//!
//! A row holds the state at the start of step t and both actions; the state after the step
//! is the next row's, or, for an episode's last step, the model's physics applied to the row.

use bait::control::ControllerKind;
use bait::filter::HierarchicalFilter;
use bait::human::FeatureModel;
use bait::rng::{stream, Purpose};
use bait::sim::Transition;
use bait::sim::{Control, JointState, VehicleState, World};
use bait::Config;
use serde::Deserialize;

/// The columns of `steps.csv` that the replay reads.
#[derive(Debug, Deserialize)]
struct Row {
    controller: String,
    trial: usize,
    episode: usize,
    robot_x: f64,
    robot_y: f64,
    robot_theta: f64,
    robot_v: f64,
    human_x: f64,
    human_y: f64,
    human_theta: f64,
    human_v: f64,
    robot_steer: f64,
    robot_accel: f64,
    human_action: usize,
    b_y: f64,
    phi_hat: f64,
    z_hat_progress: f64,
    z_hat_safety: f64,
}

impl Row {
    fn state(&self) -> JointState {
        JointState {
            robot: VehicleState {
                x: self.robot_x,
                y: self.robot_y,
                theta: self.robot_theta,
                v: self.robot_v,
            },
            human: VehicleState {
                x: self.human_x,
                y: self.human_y,
                theta: self.human_theta,
                v: self.human_v,
            },
        }
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let data = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/data");
    let mut args = std::env::args().skip(1);
    let steps = args.next().unwrap_or_else(|| format!("{data}/steps.csv"));
    let config = args.next().unwrap_or_else(|| format!("{data}/config.toml"));
    let text = std::fs::read_to_string(&config).map_err(|e| format!("{config}: {e}"))?;
    let cfg = Config::from_toml_str(&text).map_err(|e| format!("{config}: {e}"))?;
    let rows: Vec<Row> = csv::Reader::from_path(&steps)
        .and_then(|r| r.into_deserialize().collect::<Result<_, _>>())
        .map_err(|e| format!("{steps}: {e}"))?;
    if rows.is_empty() {
        return Err(format!("{steps}: no rows").into());
    }
    let world = World::new(&cfg.world);
    let features = FeatureModel::new(&world, &cfg.human);
    let mut worst = 0.0_f64;
    // Each (controller, trial) was filtered by a filter of its own, seeded by the trial's stream.
    for sequence in rows.chunk_by(|a, b| a.controller == b.controller && a.trial == b.trial) {
        let first = &sequence[0];
        let kind = ControllerKind::from_name(&first.controller).ok_or("unknown controller")?;
        let mut rng = stream(
            cfg.experiment.seed,
            first.trial as u64,
            kind.stream_id(),
            Purpose::Filter,
        );
        let mut filter = HierarchicalFilter::new(&cfg.filter, &cfg.human, features.clone(), &mut rng);
        let mut held = Control::default();
        for (i, row) in sequence.iter().enumerate() {
            if i == 0 || sequence[i - 1].episode != row.episode {
                filter.begin_episode();
                held = Control::default();
            }
            let robot_action = Control::new(row.robot_steer, row.robot_accel);
            let to = match sequence.get(i + 1) {
                Some(next) if next.episode == row.episode => next.state(),
                _ => world.propagate(&row.state(), robot_action, features.actions()[row.human_action]),
            };
            let tr = Transition {
                from: row.state(),
                robot_held: held,
                robot_action,
                human_action: row.human_action,
                to,
            };
            filter.update(&tr, world.interacting(&to), &mut rng)?;
            let p = filter.posterior();
            for (got, logged) in [
                (p.phi, row.phi_hat),
                (p.z[0], row.z_hat_progress),
                (p.z[1], row.z_hat_safety),
                (p.b_y, row.b_y),
            ] {
                worst = worst.max((got - logged).abs());
            }
            held = robot_action;
        }
    }
    println!(
        "replayed {} steps: largest difference from the recorded posterior {worst:e}",
        rows.len()
    );
    if worst != 0.0 {
        return Err("the replay does not reproduce the recorded posterior".into());
    }
    Ok(())
}
