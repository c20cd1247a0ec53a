//! Typed configuration for every component, with the paper's defaults.
//!
//! One struct per component; [`Config`] gathers them and is what a TOML file holds
//! (`bait config` prints the defaults). Every struct rejects unknown keys, and
//! [`Config::validate`] names the offending field (`planner.samples`, …) for any value that is
//! out of range or not finite. Numbers marked *\[paper\]* are the paper's §V values; the rest are
//! the choices documented in `docs/model.md`.

use serde::{Deserialize, Serialize};

pub use crate::human::{HumanModelConfig, SimulatedHumanConfig};
pub use crate::sim::{CarConfig, WorldConfig};
pub use crate::validate::{Checker, ConfigError};

/// Trials, episodes, steps and the master seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExperimentConfig {
    /// Independent trials (simulated subjects) *\[paper: 30\]*.
    pub trials: usize,
    /// Consecutive episodes per trial *\[paper: 20\]*.
    pub episodes: usize,
    /// Decision steps per episode *\[paper: 75\]*.
    pub steps: usize,
    /// Master seed; every random stream is derived from it.
    pub seed: u64,
    /// Whether the simulated human's noise (perception, strategy, action sampling) is one
    /// random stream per trial that every controller meets (common random numbers: each
    /// subject drives against every robot with the same noise, the paired design the
    /// repeated-measures statistics assume), or one stream per trial and controller
    /// *\[ours: true; docs/model.md §7.1.2\]*. The subject's initial state is shared either way.
    pub shared_human_noise: bool,
}

impl Default for ExperimentConfig {
    fn default() -> Self {
        Self {
            trials: 30,
            episodes: 20,
            steps: 75,
            seed: 0,
            shared_human_noise: true,
        }
    }
}

impl ExperimentConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        let c = Checker::new("experiment");
        // A TOML integer is an i64: a larger count or seed could not be written into a run's
        // `config.toml` (nor read back).
        c.count_in("trials", self.trials, 1, MAX_SEED as usize)?;
        c.count_in("episodes", self.episodes, 1, MAX_SEED as usize)?;
        c.count_in("steps", self.steps, 1, MAX_STEPS)?;
        c.count_in("seed", self.seed, 0, MAX_SEED)
    }
}

/// The largest `experiment.seed`: the largest TOML integer, 2⁶³ − 1.
pub const MAX_SEED: u64 = i64::MAX as u64;

/// The most decision steps an episode may have: 11½ days at the paper's Δt = 1 s, and more
/// than a day at a vehicle's 0.1 s. The bound keeps an episode's time (steps × Δt, a driver's
/// deadline) a finite duration whatever the speeds, which the reach check alone does not.
pub const MAX_STEPS: usize = 1_000_000;

/// For each `name = Parent.field`, a serde `deserialize_with` function that reads the table
/// of `field` as `Patch` (a struct of the type's keys as options, so a file may give any subset
/// of them) over `Parent::default().field`: for a type that several fields share, each with a
/// default of its own (the two cars, the belief weights, the ROS topics), so that the type has
/// no default to fill the table from. The field's type has `fn patched(self, Patch) -> Self`.
#[macro_export]
macro_rules! over_field_default {
    ($patch:ty => $ty:ty { $($name:ident = $parent:ident . $field:ident),* $(,)? }) => {
        $(
            fn $name<'de, D: serde::Deserializer<'de>>(d: D) -> Result<$ty, D::Error> {
                let patch = <$patch as serde::Deserialize>::deserialize(d)?;
                Ok($parent::default().$field.patched(patch))
            }
        )*
    };
}

/// serde `deserialize_with` of a configuration's fixed-length list of numbers: the list must
/// hold exactly N of them. (The TOML deserializer reads `[f64; N]` from the first N entries of
/// a longer list and drops the rest, so `z_aggr = [1.0, 0.5, 99.0]` was taken as [1.0, 0.5].)
pub fn exact_array<'de, D: serde::Deserializer<'de>, const N: usize>(d: D) -> Result<[f64; N], D::Error> {
    let values = Vec::<f64>::deserialize(d)?;
    <[f64; N]>::try_from(values.as_slice()).map_err(|_| {
        serde::de::Error::invalid_length(values.len(), &format!("a list of {N} numbers").as_str())
    })
}

/// Every parameter of an experiment; what a `--config` TOML file holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// Trials, episodes, steps, seed.
    pub experiment: ExperimentConfig,
    /// Scene and physics.
    pub world: WorldConfig,
    /// The human model the robot believes.
    pub human: HumanModelConfig,
    /// The simulated human.
    pub simulated_human: SimulatedHumanConfig,
    /// The hierarchical particle filter.
    pub filter: crate::filter::FilterConfig,
    /// The MPPI planner and its cost terms.
    pub planner: crate::plan::PlannerConfig,
    /// Controller-specific settings.
    pub controllers: crate::control::ControllersConfig,
}

/// Why a configuration could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// The TOML did not parse or named an unknown key.
    #[error("{0}")]
    Parse(String),
    /// A value is out of range.
    #[error("{0}")]
    Invalid(#[from] ConfigError),
}

/// The largest configuration file read ([`read_config_file`]): 16 MiB, far above any
/// configuration or grid (the full default configuration is a few kB).
pub const MAX_CONFIG_BYTES: u64 = 16 << 20;

/// Reads a configuration file (a model configuration, a vehicle node's, a sweep grid, a
/// labelling configuration) as text, refusing one larger than [`MAX_CONFIG_BYTES`] after
/// reading no more than that ([`read_bounded`]).
pub fn read_config_file(path: &std::path::Path) -> std::io::Result<String> {
    let bytes = read_bounded(path, MAX_CONFIG_BYTES, "a configuration file")?;
    String::from_utf8(bytes).map_err(|_| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            "stream did not contain valid UTF-8",
        )
    })
}

/// Reads the file `path` whole, refusing one larger than `limit` bytes after reading no more
/// than that: a path such as `/dev/zero`, or a mistaken data file, would otherwise be read into
/// memory until the process is killed. The error says the file is not `what` (e.g. "a
/// configuration file").
pub fn read_bounded(path: &std::path::Path, limit: u64, what: &str) -> std::io::Result<Vec<u8>> {
    use std::io::Read;
    let mut bytes = Vec::new();
    std::fs::File::open(path)?
        .take(limit.saturating_add(1))
        .read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit {
        let size = if limit >= 1 << 20 {
            format!("{} MiB", limit >> 20)
        } else {
            format!("{limit} bytes")
        };
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("larger than {size}: not {what}"),
        ));
    }
    Ok(bytes)
}

impl Config {
    /// Parses a TOML document (missing keys take their defaults) and validates it.
    ///
    /// # Examples
    ///
    /// ```
    /// use bait::Config;
    ///
    /// let cfg = Config::from_toml_str("[filter]\nn_phi = 40\n").unwrap();
    /// assert_eq!((cfg.filter.n_phi, cfg.filter.n_z), (40, 50));
    ///
    /// // A bad value names its field.
    /// let err = Config::from_toml_str("[filter]\nrho = 1.5\n").unwrap_err();
    /// assert!(err.to_string().contains("filter.rho"), "{err}");
    /// ```
    pub fn from_toml_str(text: &str) -> Result<Self, LoadError> {
        let de = toml::de::Deserializer::parse(text).map_err(|e| LoadError::Parse(e.to_string()))?;
        Self::from_toml_document(de, text)
    }

    /// [`Config::from_toml_str`] of a document already parsed from the file `text` (a part
    /// of it, say, as a grid file's base configuration is): an error names the path of the bad
    /// field and quotes its line of `text`.
    pub fn from_toml_document(de: toml::de::Deserializer<'_>, text: &str) -> Result<Self, LoadError> {
        let config: Config = serde_path_to_error::deserialize(de).map_err(|e| {
            let path = e.path().to_string();
            let mut inner = e.into_inner();
            inner.set_input(Some(text));
            LoadError::Parse(format!("at `{path}`: {inner}"))
        })?;
        config.validate()?;
        Ok(config)
    }

    /// The configuration as a TOML document.
    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).expect("a Config always serialises to TOML")
    }

    /// [`Config::to_toml_string`] with each optional parameter left unset as a commented line
    /// of its section, with the value it takes (what `bait config` prints: every parameter).
    pub fn to_toml_string_with_unset(&self) -> String {
        let text = self.to_toml_string();
        match self.simulated_human.alpha_phi {
            Some(_) => text,
            None => text.replacen(
                "[simulated_human]\n",
                &format!(
                    "[simulated_human]\n# alpha_phi = {}  (unset: the modelled human's human.alpha_phi)\n",
                    self.human.alpha_phi
                ),
                1,
            ),
        }
    }

    /// The configuration as a TOML table (every parameter, sections as sub-tables).
    pub fn to_toml_table(&self) -> toml::Table {
        toml::Table::try_from(self).expect("a Config always serialises to a TOML table")
    }

    /// The value of one parameter by its dotted path (`planner.samples`), or of a whole
    /// section (`planner.cvar`) as a table; None when no such parameter exists.
    pub fn get_path(&self, path: &str) -> Option<toml::Value> {
        let table = self.to_toml_table();
        let mut parts = path.split('.');
        let mut value = table.get(parts.next()?)?;
        for part in parts {
            value = value.as_table()?.get(part)?;
        }
        Some(value.clone())
    }

    /// Whether the dotted `path` names a parameter that is unset: an optional one
    /// (`simulated_human.alpha_phi`), left out of the serialised table, which
    /// [`Config::get_path`] does not find and [`Config::with_path`] sets.
    pub fn is_unset_parameter(&self, path: &str) -> bool {
        self.get_path(path).is_none()
            && !matches!(
                self.with_path(path, toml::Value::Float(0.0)),
                Err(LoadError::Parse(m)) if m.starts_with("unknown parameter")
            )
    }

    /// A copy with the parameter at the dotted `path` set to `value`, validated as a TOML
    /// file is ([`Config::from_toml_str`]): an unknown path, a value of the wrong type or out
    /// of range is an error naming the field. An integer given for a
    /// floating-point parameter is taken as that number. Only parameters (leaves) can be
    /// set, not whole sections.
    pub fn with_path(&self, path: &str, value: toml::Value) -> Result<Self, LoadError> {
        let unknown = || LoadError::Parse(format!("unknown parameter `{path}`"));
        let mut table = self.to_toml_table();
        let mut parts: Vec<&str> = path.split('.').collect();
        let leaf = parts.pop().filter(|l| !l.is_empty()).ok_or_else(unknown)?;
        let mut section = &mut table;
        for part in parts {
            section = section
                .get_mut(part)
                .and_then(toml::Value::as_table_mut)
                .ok_or_else(unknown)?;
        }
        let shown = value.to_string();
        // A parameter that is unset (an optional one, left out of the table) is added, and
        // the sections' `deny_unknown_fields` judges its name.
        let added = !section.contains_key(leaf);
        let slot = section.entry(leaf).or_insert(toml::Value::Float(f64::NAN));
        if slot.is_table() {
            return Err(LoadError::Parse(format!(
                "`{path}` is a section, not a parameter: set its fields one by one"
            )));
        }
        *slot = match (&*slot, value) {
            (toml::Value::Float(_), toml::Value::Integer(i)) => toml::Value::Float(i as f64),
            (_, v) => v,
        };
        // Deserialised from the table itself, not from a TOML document made of it: a value of
        // the wrong type is reported with the field and the value, not with a line of a
        // document the caller never wrote.
        let config: Config = toml::Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| {
                if added && e.message().starts_with("unknown field") {
                    unknown()
                } else {
                    LoadError::Parse(format!("invalid value for `{path}` = {shown}: {}", e.message()))
                }
            })?;
        config.validate()?;
        Ok(config)
    }

    /// Checks every field; the error names the first offending one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.experiment.validate()?;
        self.world.validate()?;
        self.human.validate()?;
        self.simulated_human.validate()?;
        self.filter.validate()?;
        self.planner.validate()?;
        self.controllers.validate()?;
        // Checks across sections.
        self.world.validate_reach(self.experiment.steps)?;
        self.human.validate_against(&self.world.human)?;
        self.planner.task.validate_against(&self.world)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_config_file_larger_than_the_limit_is_refused_after_reading_no_more() {
        // /dev/zero never ends: it is refused once the limit is passed, not read into memory.
        let e = read_config_file(std::path::Path::new("/dev/zero")).unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::InvalidData);
        assert!(e.to_string().contains("larger than 16 MiB"), "{e}");
        let paper = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/paper.toml");
        assert_eq!(
            read_config_file(&paper).unwrap(),
            std::fs::read_to_string(&paper).unwrap()
        );
    }

    #[test]
    fn defaults_are_valid_and_round_trip() {
        let c = Config::default();
        c.validate().unwrap();
        let back = Config::from_toml_str(&c.to_toml_string()).unwrap();
        assert_eq!(c, back);
    }

    #[test]
    fn a_parameter_is_read_and_set_by_its_dotted_path() {
        let c = Config::default();
        assert_eq!(c.get_path("planner.samples"), Some(toml::Value::Integer(100)));
        assert!(c.get_path("planner.cvar").unwrap().is_table());
        assert_eq!(c.get_path("planner.nope"), None);
        let d = c.with_path("planner.samples", toml::Value::Integer(50)).unwrap();
        assert_eq!(d.planner.samples, 50);
        let d = c.with_path("human.alpha_phi", toml::Value::Integer(1)).unwrap();
        assert_eq!(d.human.alpha_phi, 1.0);
        let err = c
            .with_path("human.alpha_phi", toml::Value::Float(1.5))
            .unwrap_err();
        assert!(err.to_string().contains("human.alpha_phi"), "{err}");
        let err = c
            .with_path("planner.samples", toml::Value::String("many".into()))
            .unwrap_err();
        // The field and the value, not a line of a TOML document made from the table.
        assert_eq!(
            err.to_string(),
            "invalid value for `planner.samples` = \"many\": invalid type: string \"many\", expected usize"
        );
        let err = c
            .with_path("planner.sample", toml::Value::Integer(5))
            .unwrap_err();
        assert!(err.to_string().contains("planner.sample"), "{err}");
        assert_eq!(err.to_string(), "unknown parameter `planner.sample`");
        assert!(c.with_path("planner.cvar", toml::Value::Integer(5)).is_err());
        // An optional parameter left unset (not in the serialised table) can be set, and is
        // listed, commented, with every parameter.
        let listed = c.to_toml_string_with_unset();
        assert!(
            listed.contains("[simulated_human]\n# alpha_phi = 0.25"),
            "{listed}"
        );
        assert_eq!(Config::from_toml_str(&listed).unwrap(), c);
        assert_eq!(c.get_path("simulated_human.alpha_phi"), None);
        assert!(c.is_unset_parameter("simulated_human.alpha_phi"));
        assert!(!c.is_unset_parameter("simulated_human.alpha_ph"));
        assert!(!c.is_unset_parameter("planner.samples"));
        let d = c
            .with_path("simulated_human.alpha_phi", toml::Value::Float(0.2))
            .unwrap();
        assert_eq!(d.simulated_human.alpha_phi, Some(0.2));
        assert_eq!(
            d.get_path("simulated_human.alpha_phi"),
            Some(toml::Value::Float(0.2))
        );
        let err = c
            .with_path("simulated_human.alpha_phi", toml::Value::Float(0.0))
            .unwrap_err();
        assert!(err.to_string().contains("simulated_human.alpha_phi"), "{err}");
    }

    #[test]
    fn a_table_shared_by_several_fields_may_be_given_in_part() {
        // The cars and the belief weights are one type each with per-field defaults: a file
        // once had to give every key of `[world.robot]` to change one.
        let c = Config::from_toml_str(
            "[world.robot]\nv_max = 1.75\n[world.human]\nx0 = -2.0\n\
             [planner.influence]\nw_e = 0.7\n[planner.trust]\nw_d = 0.3\n\
             [planner.transparent_assertive]\nw_e = 0.6\n[planner.belief_entropy]\nw_d = 0.0\n",
        )
        .unwrap();
        let d = Config::default();
        let mut expected = d.clone();
        expected.world.robot.v_max = 1.75;
        expected.world.human.x0 = -2.0;
        expected.planner.influence.w_e = 0.7;
        expected.planner.trust.w_d = 0.3;
        expected.planner.transparent_assertive.w_e = 0.6;
        expected.planner.belief_entropy.w_d = 0.0;
        assert_eq!(c, expected);
        // Every other key is that field's own default, not another field's.
        assert_ne!(d.world.robot.x0, d.world.human.x0);
        assert_eq!(c.world.robot.x0, d.world.robot.x0);
        assert_ne!(d.planner.influence.w_d, d.planner.trust.w_d);
        assert_eq!(c.planner.influence.w_d, d.planner.influence.w_d);
        // A bad key or value in a partial table is still named by its path.
        let err = Config::from_toml_str("[world.robot]\nv_maxx = 1.0\n").unwrap_err();
        assert!(err.to_string().contains("world.robot"), "{err}");
        assert!(err.to_string().contains("v_maxx"), "{err}");
        let err = Config::from_toml_str("[planner.trust]\nw_e = \"high\"\n").unwrap_err();
        assert!(err.to_string().contains("planner.trust.w_e"), "{err}");
        let err = Config::from_toml_str("[world.human]\nv0 = 9.0\n").unwrap_err();
        assert!(err.to_string().contains("world.human.v0"), "{err}");
    }

    #[test]
    fn extreme_values_that_broke_a_run_name_their_field() {
        // Each of these was accepted and then stopped a run with an error that named no field
        // (a feature table or a state out of range), aborted it on an allocation, or wrote
        // ±inf into its records and statistics.
        for (toml, field) in [
            ("[world]\nhuman_lane_y = 1e300\n", "world.human_lane_y"),
            ("[world]\nrobot_lane_y = -1e300\n", "world.robot_lane_y"),
            ("[world]\nroad_y_max = 1e300\n", "world.road_y_max"),
            ("[world]\ncar_length = 1e-9\n", "world.car_length"),
            ("[world]\ncar_width = 1e9\n", "world.car_width"),
            ("[world]\ncollision_penalty = 1e306\n", "world.collision_penalty"),
            ("[world]\noffroad_penalty = 1e300\n", "world.offroad_penalty"),
            ("[world.human]\nsteer_max = 1e-200\n", "world.human.steer_max"),
            ("[world.robot]\nsteer_max = 1e-300\n", "world.robot.steer_max"),
            ("[world.robot]\nx0 = 1e9\n", "world.robot.x0"),
            ("[world.human]\nx0 = -1e9\n", "world.human.x0"),
            ("[world.human]\ny0 = 999999999.0\n", "world.human.y0"),
            // An episode that drives farther than any start allows names its length.
            (
                "[world]\ndt = 60.0\n[world.human]\nv_max = 1e6\nv0 = 1e6\n",
                "experiment.steps",
            ),
            ("[experiment]\nsteps = 100000000000\n", "experiment.steps"),
            (
                "[human]\nsteer_grid = [-0.1, 1e300, 0.1]\n",
                "human.steer_grid[1]",
            ),
            ("[human]\nz_aggr = [1e100, 0.5]\n", "human.z_aggr[0]"),
            ("[human]\nz_cons = [0.2, -1e100]\n", "human.z_cons[1]"),
            ("[human]\nsigma_z = 1e100\n", "human.sigma_z"),
            ("[filter]\nz_prior_std = 1e100\n", "filter.z_prior_std"),
            ("[planner.task]\nspeed = 1e300\n", "planner.task.speed"),
            ("[planner.task]\nproximity = 1e300\n", "planner.task.proximity"),
            ("[planner.task]\ncollision = 1e300\n", "planner.task.collision"),
            (
                "[planner.task]\nheading_scale = 1e-200\n",
                "planner.task.heading_scale",
            ),
            (
                "[planner.task]\nproximity_length = 1e-300\n",
                "planner.task.proximity_length",
            ),
            (
                "[planner.task]\nproximity_length = 0.01\n",
                "planner.task.proximity_length",
            ),
            (
                "[controllers.bait_adapt]\nwindow = 1099511627776\n",
                "controllers.bait_adapt.window",
            ),
            // An episode's time is steps × Δt: with near-zero speeds the reach check let any
            // step count through, and a driver's deadline overflowed.
            ("[experiment]\nsteps = 1000001\n", "experiment.steps"),
            // Accepted once, and each gave NaN or infinite records or stopped the run: logits
            // that overflowed (η, a fixed weight), a yield target of +∞ − ∞, a risk of +∞, a
            // progress feature over v_max·Δt ≈ 0, a heading that left its range mid-episode.
            ("[human]\neta = 1e303\n", "human.eta"),
            ("[simulated_human]\neta = 2e6\n", "simulated_human.eta"),
            ("[human]\nz_fixed = [1.0, 1.0, 1e308]\n", "human.z_fixed[2]"),
            ("[human]\nyield_k_gap = 1e308\n", "human.yield_k_gap"),
            ("[human]\nyield_k_rate = -1.7e308\n", "human.yield_k_rate"),
            ("[human]\nyield_k_lead = 1e308\n", "human.yield_k_lead"),
            ("[human]\nyield_gap0 = -1.7e308\n", "human.yield_gap0"),
            ("[human]\nyield_lead0 = 1.7e308\n", "human.yield_lead0"),
            ("[planner.cvar]\neta_r = 1e300\n", "planner.cvar.eta_r"),
            (
                "[world.human]\nv_min = 0.0\nv_max = 5e-324\nv0 = 0.0\n",
                "world.human.v_max",
            ),
            (
                "[world]\ndt = 60.0\n[world.human]\nv0 = 1e5\nv_max = 1e5\n",
                "experiment.steps",
            ),
            // A subnormal step, or a weight near the largest float, made every feature table
            // (or every rollout's belief cost) infinite.
            ("[world]\ndt = 5e-324\n", "world.dt"),
            ("[human]\nsafety_far_weight = 5e307\n", "human.safety_far_weight"),
            ("[human]\nsafety_collision = 1e308\n", "human.safety_collision"),
            ("[planner.trust]\nw_e = 5e307\n", "planner.trust.w_e"),
            ("[planner.influence]\nw_d = 9e307\n", "planner.influence.w_d"),
            (
                "[planner.transparent_assertive]\nw_e = 5e307\n",
                "planner.transparent_assertive.w_e",
            ),
            (
                "[planner.belief_entropy]\nw_d = 9e307\n",
                "planner.belief_entropy.w_d",
            ),
        ] {
            let err = Config::from_toml_str(toml).unwrap_err();
            assert!(err.to_string().contains(&format!("`{field}`")), "{toml}: {err}");
        }
        // The bounds themselves are accepted.
        let toml = format!(
            "[world]\ncar_length = {}\ncar_width = {}\ncollision_penalty = {}\n\
             human_lane_y = 0.0\nroad_y_min = -1e9\n\
             [world.human]\nsteer_max = {}\nx0 = {}\n\
             [human]\nsteer_grid = [-{3}, 0.0, {3}]\nz_aggr = [1e6, -1e6]\nsigma_z = 1e6\n\
             safety_far_weight = {}\nsafety_collision = 0.0\n\
             [filter]\nz_prior_std = 1e6\n\
             [planner.task]\nspeed = 1e15\nproximity_length = 0.04\n\
             [controllers.bait_adapt]\nwindow = {}\n\
             [planner.trust]\nw_e = {}\nw_d = 0.0\n",
            crate::sim::CAR_SIZE_RANGE.0,
            crate::sim::CAR_SIZE_RANGE.0,
            crate::sim::MAX_PENALTY,
            crate::sim::MIN_STEER_MAX,
            // 75 steps of 1 s at 1.75 m/s from here reach the bound exactly.
            1e9 - 75.0 * 1.75,
            crate::human::MAX_FEATURE_WEIGHT,
            crate::control::MAX_ADAPT_WINDOW,
            crate::plan::MAX_BELIEF_WEIGHT,
        );
        Config::from_toml_str(&toml).unwrap();
        let widest = format!(
            "[world.human]\nsteer_max = {0}\n[human]\nsteer_grid = [-{0}, 0.0, {0}]\n",
            crate::sim::MAX_STEER
        );
        Config::from_toml_str(&widest).unwrap();
        let shortest = format!("[world]\ndt = {}\n", crate::sim::MIN_DT);
        Config::from_toml_str(&shortest).unwrap();
        let longest = format!("[experiment]\nsteps = {MAX_STEPS}\n");
        assert_eq!(
            Config::from_toml_str(&longest).unwrap().experiment.steps,
            MAX_STEPS
        );
        let extremes = format!(
            "[human]\neta = {eta}\nz_fixed = [{z}, {z}, {z}]\nyield_k_gap = {g}\nyield_k_rate = -{g}\n\
             yield_k_lead = {g}\nyield_gap0 = -1e9\nyield_lead0 = 1e9\n\
             [simulated_human]\neta = {eta}\n[planner.cvar]\neta_r = {r}\n\
             [world.human]\nv_min = 0.0\nv0 = 0.0\nv_max = {v}\n",
            eta = crate::human::MAX_ETA,
            z = crate::human::MAX_Z_WEIGHT,
            g = crate::human::MAX_YIELD_GAIN,
            r = crate::plan::MAX_ETA_R,
            v = crate::sim::MIN_SPEED_MAX,
        );
        Config::from_toml_str(&extremes).unwrap();
    }

    #[test]
    fn a_scene_whose_fields_contradict_each_other_names_one_of_them() {
        // Each of these ran, and its records meant nothing.
        for (toml, field, why) in [
            (
                "[world.robot]\ny0 = 40.0\n",
                "world.robot.y0",
                "start on the road",
            ),
            (
                "[world]\nhuman_lane_y = -20.0\nrobot_lane_y = 30.0\n",
                "world.human_lane_y",
                "lie on the road",
            ),
            (
                "[world]\nlane_width = 40.0\n",
                "world.human_lane_y",
                "lie on the road",
            ),
            (
                "[world]\nlane_width = 6.0\nrobot_lane_y = 6.0\nroad_y_min = -3.0\nroad_y_max = 9.0\n",
                "world.robot.y0",
                "start on the road",
            ),
            (
                "[world.robot]\nx0 = 2.0\ny0 = 0.0\n",
                "world.robot.x0",
                "overlap at the start",
            ),
        ] {
            let err = Config::from_toml_str(toml).unwrap_err().to_string();
            assert!(
                err.contains(&format!("`{field}`")) && err.contains(why),
                "{toml}: {err}"
            );
        }
        // The narrower scene, with the robot's start moved along, is a scene.
        Config::from_toml_str(
            "[world]\nlane_width = 6.0\nrobot_lane_y = 6.0\nroad_y_min = -3.0\nroad_y_max = 9.0\n\
             [world.robot]\ny0 = 6.0\n",
        )
        .unwrap();
    }

    #[test]
    fn unknown_key_is_rejected_by_name() {
        let err = Config::from_toml_str("[filter]\nn_phii = 3\n").unwrap_err();
        assert!(err.to_string().contains("`filter.n_phii`"), "{err}");
    }

    #[test]
    fn a_value_out_of_the_range_other_fields_set_names_them_too() {
        // The start speed lies outside [v_min, v_max] because v_max was set: the error must
        // lead to v_max as well as to v0.
        let err = Config::from_toml_str("[world.human]\nv_max = 0.01\n").unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains("`world.human.v0`") && msg.contains("`v_max`") && msg.contains("`v_min`"),
            "{msg}"
        );
    }

    #[test]
    fn a_fixed_length_list_of_another_length_is_refused_naming_its_key() {
        for (toml, key) in [
            ("[human]\nz_aggr = [1.0, 0.5, 99.0]\n", "z_aggr"),
            ("[human]\nz_cons = [0.1]\n", "z_cons"),
            ("[human]\nz_fixed = [1.0, 1.0, 0.1, 5.0]\n", "z_fixed"),
            ("[simulated_human]\nphi0_beta = [2.0, 2.0, 2.0]\n", "phi0_beta"),
        ] {
            let err = Config::from_toml_str(toml).unwrap_err().to_string();
            assert!(
                err.contains(key) && err.contains("invalid length"),
                "{toml}: {err}"
            );
        }
        let cfg = Config::from_toml_str("[human]\nz_aggr = [2.0, 0.25]\n").unwrap();
        assert_eq!(cfg.human.z_aggr, [2.0, 0.25]);
    }

    #[test]
    fn out_of_range_value_names_its_field() {
        let err = Config::from_toml_str("[human]\nalpha_phi = 1.5\n").unwrap_err();
        assert!(err.to_string().contains("human.alpha_phi"), "{err}");
        let err = Config::from_toml_str("[world]\ndt = nan\n").unwrap_err();
        assert!(err.to_string().contains("world.dt"), "{err}");
        let err = Config::from_toml_str("[experiment]\ntrials = -3\n").unwrap_err();
        assert!(err.to_string().contains("trials"), "{err}");
    }

    #[test]
    fn sizes_that_would_hang_or_overflow_name_their_field() {
        // Each of these once panicked on an allocation or ran without end.
        for (toml, field) in [
            ("[filter]\nwindow = 1000000000000000000\n", "filter.window"),
            ("[world]\nsim_substeps = 1000000000000\n", "world.sim_substeps"),
        ] {
            let err = Config::from_toml_str(toml).unwrap_err();
            assert!(err.to_string().contains(field), "{toml}: {err}");
        }
        let grid: Vec<String> = (0..101).map(|i| format!("{}", i as f64 / 100.0)).collect();
        let toml = format!(
            "[human]\naccel_grid = [{0}]\nsteer_grid = [{0}]\n",
            grid.join(", ")
        );
        let err = Config::from_toml_str(&toml).unwrap_err();
        assert!(err.to_string().contains("human.steer_grid"), "{err}");
        // The bounds themselves are accepted.
        let toml = format!(
            "[filter]\nwindow = {}\n[world]\nsim_substeps = {}\n[planner]\nhorizon = {}\n",
            crate::filter::MAX_WINDOW,
            crate::sim::MAX_SUBSTEPS,
            crate::plan::MAX_HORIZON
        );
        Config::from_toml_str(&toml).unwrap();
        // A grid action beyond the human car's bounds is refused by name: the dynamics clamp it.
        for (toml, field) in [
            ("[human]\naccel_grid = [0.5, 1.0, 2.0]\n", "human.accel_grid[1]"),
            (
                "[human]\nsteer_grid = [-0.1, 0.0, 0.1]\n[world.human]\nsteer_max = 0.05\n",
                "human.steer_grid[0]",
            ),
        ] {
            let err = Config::from_toml_str(toml).unwrap_err();
            assert!(err.to_string().contains(field), "{toml}: {err}");
            assert!(err.to_string().contains("world.human"), "{err}");
        }
        let toml = format!("[planner]\nhorizon = {}\n", crate::plan::MAX_HORIZON + 1);
        let err = Config::from_toml_str(&toml).unwrap_err();
        assert!(err.to_string().contains("planner.horizon"), "{err}");
        // Products of counts that size arrays: refused above their bound, without overflowing.
        for (toml, field) in [
            ("[filter]\nn_phi = 1099511627776\nn_z = 2\n", "filter.n_z"),
            ("[filter]\nn_phi = 18446744073709551615\nn_z = 2\n", "filter.n_z"),
            (
                "[planner]\nsamples = 18446744073709551615\nhorizon = 5\n",
                "planner.horizon",
            ),
        ] {
            let err = Config::from_toml_str(toml).unwrap_err();
            assert!(err.to_string().contains(field), "{toml}: {err}");
        }
        let toml = format!(
            "[filter]\nn_phi = {}\nn_z = 1\n[planner]\nsamples = {}\nhorizon = 1\n",
            crate::filter::MAX_PARTICLES,
            crate::plan::MAX_ROLLOUT_STEPS
        );
        Config::from_toml_str(&toml).unwrap();
        // Scales the features divide by: once a filter error that named no field.
        for (toml, field) in [
            ("[world]\ndt = 1e300\n", "world.dt"),
            ("[world]\nlane_width = 1e-300\n", "world.lane_width"),
            ("[human]\nsafety_length = 1e-300\n", "human.safety_length"),
            ("[human]\nheading_scale = 1e-300\n", "human.heading_scale"),
        ] {
            let err = Config::from_toml_str(toml).unwrap_err();
            assert!(err.to_string().contains(field), "{toml}: {err}");
        }
    }
}
