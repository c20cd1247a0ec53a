//! Every parameter under hostile values: one parameter of a small configuration is set to a
//! value at or beyond its range (NaN, ±∞, zero, negative, tiny, huge, a wrong type, an empty
//! or odd-length list), as a TOML file or a sweep's grid sets it. Either the configuration is
//! refused with an error naming the parameter, or a trial of any controller runs to its end
//! and records only finite values. Nothing panics. A number that is not finite is never a
//! valid value: NaN and ±∞ in any parameter, or in any entry of a list, are refused naming it.

use bait::control::ControllerKind;
use bait::Config;
use bait_lab::runner::run_trial;
use proptest::prelude::*;
use toml::Value;

/// A configuration small enough for a trial per case: one trial of two short episodes.
fn small() -> Config {
    let mut cfg = Config::default();
    cfg.experiment.trials = 1;
    cfg.experiment.episodes = 2;
    cfg.experiment.steps = 6;
    cfg.planner.samples = 16;
    cfg.filter.n_phi = 5;
    cfg.filter.n_z = 8;
    cfg
}

/// The dotted path of every parameter (leaf) of `table`, with its value.
fn leaves(table: &toml::Table, prefix: &str, out: &mut Vec<(String, Value)>) {
    for (key, value) in table {
        let path = if prefix.is_empty() {
            key.clone()
        } else {
            format!("{prefix}.{key}")
        };
        match value {
            Value::Table(t) => leaves(t, &path, out),
            v => out.push((path, v.clone())),
        }
    }
}

fn float() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(0.0),
        Just(-0.0),
        Just(-1.0),
        Just(1e-300),
        Just(1e300),
        Just(0.5),
        Just(2.0),
        Just(100.0),
        -10.0..10.0,
    ]
}

/// A hostile value for a parameter whose default is `like`: mostly of its own type, at and
/// beyond its range, sometimes of another type.
fn hostile(like: &Value) -> BoxedStrategy<Value> {
    let own = match like {
        Value::Float(_) => float().prop_map(Value::Float).boxed(),
        Value::Integer(_) => prop_oneof![
            Just(0i64),
            Just(-1),
            Just(1),
            Just(2),
            Just(7),
            Just(100_000),
            Just(i64::MAX),
            Just(i64::MIN),
        ]
        .prop_map(Value::Integer)
        .boxed(),
        Value::Array(items) => {
            let n = items.len();
            prop_oneof![
                Just(Vec::new()),
                proptest::collection::vec(float(), 1..=n.max(1) + 2),
                proptest::collection::vec(float(), n..=n),
                // Repeated or descending entries.
                float().prop_map(move |x| vec![x; n.max(2)]),
            ]
            .prop_map(|xs| Value::Array(xs.into_iter().map(Value::Float).collect()))
            .boxed()
        }
        Value::Boolean(b) => Just(Value::Boolean(!b)).boxed(),
        Value::String(_) => prop_oneof![
            Just(String::new()),
            Just("nonsense".to_string()),
            Just("moments\n".to_string()),
        ]
        .prop_map(Value::String)
        .boxed(),
        other => Just(other.clone()).boxed(),
    };
    prop_oneof![
        8 => own,
        1 => prop_oneof![
            Just(Value::String("x".into())),
            Just(Value::Boolean(true)),
            Just(Value::Array(Vec::new())),
            Just(Value::Integer(3)),
        ],
    ]
    .boxed()
}

/// A parameter of the small configuration, a hostile value for it, and a controller.
fn case() -> impl Strategy<Value = (String, Value, ControllerKind)> {
    let mut all = Vec::new();
    leaves(&small().to_toml_table(), "", &mut all);
    proptest::sample::select(all).prop_flat_map(|(path, like)| {
        (
            Just(path),
            hostile(&like),
            proptest::sample::select(ControllerKind::ALL.to_vec()),
        )
    })
}

/// Whether a trial of `cfg` is small enough to run in a test case (validation allows runs
/// far larger than that).
fn small_enough(cfg: &Config) -> bool {
    let e = &cfg.experiment;
    let product = |xs: &[usize]| xs.iter().try_fold(1usize, |p, &x| p.checked_mul(x));
    product(&[e.trials, e.episodes, e.steps]).is_some_and(|n| n <= 64)
        && cfg.planner.samples <= 64
        && cfg.planner.horizon <= 20
        && product(&[cfg.filter.n_phi, cfg.filter.n_z]).is_some_and(|n| n <= 400)
        && cfg.filter.window <= 50
        && cfg.world.sim_substeps <= 20
        && cfg.human.accel_grid.len() * cfg.human.steer_grid.len() <= 100
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn a_hostile_value_is_refused_naming_its_parameter_or_runs_to_finite_records(
        (path, value, kind) in case()
    ) {
        let cfg = match small().with_path(&path, value.clone()) {
            Err(e) => {
                // Its dotted path, or its name where a rule between two parameters names
                // the other one's path (`world.human_lane_y` … `[road_y_min, road_y_max]`).
                let message = e.to_string();
                let name = path.rsplit('.').next().unwrap_or(&path);
                prop_assert!(
                    message.contains(&path) || message.contains(name),
                    "`{path}` = {value}: the error does not name it: {message}"
                );
                return Ok(());
            }
            Ok(cfg) => cfg,
        };
        prop_assume!(small_enough(&cfg));
        let result = run_trial(&cfg, kind, 0);
        let result = match result {
            Ok(r) => r,
            Err(e) => {
                return Err(TestCaseError::fail(format!("`{path}` = {value} was accepted, but a {} trial failed: {e}", kind.name())));
            }
        };
        for s in &result.steps {
            prop_assert!(
                s.numbers().all(f64::is_finite),
                "`{path}` = {value}, {}: a value that is not finite: {s:?}", kind.name()
            );
        }
        for e in &result.episodes {
            prop_assert!(e.lane_progress.is_finite(), "`{path}` = {value}, {}: {e:?}", kind.name());
        }
    }
}

/// Each float parameter of `cfg`, and each entry of each list of floats, set to `bad` in
/// turn: the parameter's path (`planner.noise_steer`, `human.accel_grid[1]`) and the value.
fn each_float_set_to(cfg: &Config, bad: f64) -> Vec<(String, String, Value)> {
    let mut all = Vec::new();
    leaves(&cfg.to_toml_table(), "", &mut all);
    let mut cases = Vec::new();
    for (path, like) in all {
        match like {
            Value::Float(_) => cases.push((path.clone(), path, Value::Float(bad))),
            Value::Array(items) => {
                for i in 0..items.len() {
                    if items[i].is_float() {
                        let mut list = items.clone();
                        list[i] = Value::Float(bad);
                        cases.push((format!("{path}[{i}]"), path.clone(), Value::Array(list)));
                    }
                }
            }
            _ => {}
        }
    }
    cases
}

#[test]
fn a_number_that_is_not_finite_is_refused_in_every_parameter_naming_it() {
    let mut checked = 0;
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        for (what, path, value) in each_float_set_to(&small(), bad) {
            let message = match small().with_path(&path, value) {
                Ok(_) => panic!("`{what}` = {bad} was accepted"),
                Err(e) => e.to_string(),
            };
            let name = path.rsplit('.').next().unwrap_or(&path);
            assert!(
                message.contains(&path) || message.contains(name),
                "`{what}` = {bad}: the error does not name it: {message}"
            );
            checked += 1;
        }
    }
    // Every float parameter and list entry (121 of them today), not a handful.
    assert!(checked > 3 * 100, "only {checked} cases");
}
