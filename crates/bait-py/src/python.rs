//! The pyo3 layer: the extension module `bait._bait`, re-exported by the pure-Python package
//! `bait` (`python/bait/__init__.py`).
//!
//! Arrays in and out are NumPy float64: a joint state is `[x_R, y_R, θ_R, v_R, x_H, y_H, θ_H,
//! v_H]`, a control `[steer, accel]`, a posterior `[φ̂, ẑ_0 … ẑ_4, b_y, Var φ]`. Every error a
//! caller can cause is a Python exception (ValueError for a bad value, naming the field for
//! a configuration), never a panic.

use crate::columns::to_columns;
use crate::env::{MergeEnv, AGENT_STREAM_ID};
use bait::control::{Controller, ControllerKind, Observation};
use bait::filter::{HierarchicalFilter, Posterior};
use bait::human::FeatureModel;
use bait::rng::{stream, Purpose, StreamRng};
use bait::session::{HumanInput, Session, StepReport};
use bait::sim::Transition;
use bait::sim::{Control, JointState, VehicleState, World};
use bait::Config;
use bait_lab::budget::Robot;
use bait_lab::experiment::MAX_THREADS;
use bait_lab::runner::{build_controller, run_trial};
use bait_lab::sweep;
use numpy::{PyArray1, PyArray2, PyReadonlyArray1};
use pyo3::exceptions::{PyAttributeError, PyKeyError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use rayon::prelude::*;
use std::ops::RangeInclusive;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// The RuntimeError of a configuration read or written while it is being written (a value's
/// `tolist()` that touches the configuration it is assigned to).
fn in_use(e: impl std::fmt::Display) -> PyErr {
    PyRuntimeError::new_err(format!("the configuration is being written: {e}"))
}

fn value_err(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

// ---------------------------------------------------------------- conversions

fn toml_to_py(py: Python<'_>, v: &toml::Value) -> PyResult<Py<PyAny>> {
    Ok(match v {
        toml::Value::String(s) => s.into_pyobject(py)?.into_any().unbind(),
        toml::Value::Integer(i) => i.into_pyobject(py)?.into_any().unbind(),
        toml::Value::Float(f) => f.into_pyobject(py)?.into_any().unbind(),
        toml::Value::Boolean(b) => PyBool::new(py, *b).to_owned().into_any().unbind(),
        toml::Value::Datetime(d) => d.to_string().into_pyobject(py)?.into_any().unbind(),
        toml::Value::Array(a) => {
            let items = a
                .iter()
                .map(|x| toml_to_py(py, x))
                .collect::<PyResult<Vec<_>>>()?;
            PyList::new(py, items)?.into_any().unbind()
        }
        toml::Value::Table(t) => {
            let d = PyDict::new(py);
            for (k, x) in t {
                d.set_item(k, toml_to_py(py, x)?)?;
            }
            d.into_any().unbind()
        }
    })
}

/// The deepest nesting of lists and tables a configuration value may have (the configuration's
/// own are two deep): a list that holds itself, or an object whose `tolist()` returns itself,
/// recursed until the stack overflowed.
const MAX_VALUE_DEPTH: usize = 32;

/// A Python value as a configuration value, `depth` levels of lists and tables down.
fn py_to_toml(v: &Bound<'_, PyAny>, depth: usize) -> PyResult<toml::Value> {
    if depth > MAX_VALUE_DEPTH {
        return Err(value_err(format!(
            "lists and tables nested more than {MAX_VALUE_DEPTH} deep (does the value hold itself?)"
        )));
    }
    if v.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(v.extract()?));
    }
    if v.is_instance_of::<PyInt>() {
        return Ok(toml::Value::Integer(v.extract()?));
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(v.extract()?));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(v.extract()?));
    }
    if let Ok(d) = v.cast::<PyDict>() {
        let mut t = toml::Table::new();
        for (k, x) in d.iter() {
            t.insert(k.extract()?, py_to_toml(&x, depth + 1)?);
        }
        return Ok(toml::Value::Table(t));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() || v.hasattr("tolist")? {
        let items = if v.hasattr("tolist")? {
            v.call_method0("tolist")?
        } else {
            v.clone()
        };
        if !items.is_instance_of::<PyList>() && !items.is_instance_of::<PyTuple>() {
            // A NumPy scalar: its `tolist()` is a Python number.
            return py_to_toml(&items, depth + 1);
        }
        let mut a = Vec::new();
        for x in items.try_iter()? {
            a.push(py_to_toml(&x?, depth + 1)?);
        }
        return Ok(toml::Value::Array(a));
    }
    Err(value_err(format!(
        "cannot use a {} as a configuration value",
        v.get_type().name()?
    )))
}

fn floats<const N: usize>(v: &Bound<'_, PyAny>, what: &str) -> PyResult<[f64; N]> {
    let values: Vec<f64> = if let Ok(a) = v.extract::<PyReadonlyArray1<'_, f64>>() {
        a.as_slice()
            .map(<[f64]>::to_vec)
            .unwrap_or_else(|_| a.as_array().to_vec())
    } else if let Ok(a) = v.extract::<PyReadonlyArray1<'_, f32>>() {
        a.as_array().iter().map(|&x| f64::from(x)).collect()
    } else {
        v.extract()
            .map_err(|_| value_err(format!("{what} must be a sequence of {N} numbers")))?
    };
    values
        .try_into()
        .map_err(|v: Vec<f64>| value_err(format!("{what} must have {N} numbers, got {}", v.len())))
}

/// A grid action index (`what` names it in the error): a Python or NumPy integer from 0 on,
/// never a bool (`True` is no action index, though Python counts it as the integer 1).
fn grid_index(v: &Bound<'_, PyAny>, what: &str) -> PyResult<usize> {
    if v.is_instance_of::<PyBool>() {
        return Err(value_err(format!(
            "{what} must be a non-negative integer grid index, not a bool"
        )));
    }
    v.extract::<usize>()
        .map_err(|_| value_err(format!("{what} must be a non-negative integer grid index")))
}

/// The argument `what` when given (not None): a whole number in `allowed` (a Python or NumPy
/// integer, never a bool: `True` is no count, though Python counts it as the integer 1), else
/// ValueError naming the argument and the numbers allowed (pyo3 raised OverflowError, naming
/// neither, for a negative number).
fn whole_number(
    v: Option<&Bound<'_, PyAny>>,
    what: &str,
    allowed: RangeInclusive<u64>,
) -> PyResult<Option<u64>> {
    let Some(v) = v.filter(|v| !v.is_none()) else {
        return Ok(None);
    };
    match (!v.is_instance_of::<PyBool>())
        .then(|| v.extract::<u64>().ok())
        .flatten()
    {
        Some(n) if allowed.contains(&n) => Ok(Some(n)),
        _ => Err(value_err(format!(
            "{what} must be a whole number from {} to {}, got {}",
            allowed.start(),
            allowed.end(),
            v.repr()?
        ))),
    }
}

/// An index or count argument (`trial`, `step`, `n`, …): a whole number from 0 a usize holds
/// ([`whole_number`]), `default` when None.
fn usize_arg(v: Option<&Bound<'_, PyAny>>, what: &str, default: usize) -> PyResult<usize> {
    // Within usize by the range: the cast loses nothing.
    Ok(whole_number(v, what, 0..=usize::MAX as u64)?.map_or(default, |n| n as usize))
}

/// A seed or stream argument: a whole number from 0 a u64 holds ([`whole_number`]), None
/// when None.
fn u64_arg(v: Option<&Bound<'_, PyAny>>, what: &str) -> PyResult<Option<u64>> {
    whole_number(v, what, 0..=u64::MAX)
}

/// A seed that becomes the configuration's `experiment.seed`: 0 to [`bait::config::MAX_SEED`]
/// (a larger one could not be written into a configuration, whose getters then failed).
fn config_seed_arg(v: Option<&Bound<'_, PyAny>>) -> PyResult<Option<u64>> {
    whole_number(v, "seed", 0..=bait::config::MAX_SEED)
}

/// The argument `threads`: None (one per core), or a whole number from 1 to [`MAX_THREADS`]
/// as the CLI's `--threads` takes it, else ValueError naming the argument.
fn threads_of(threads: Option<&Bound<'_, PyAny>>) -> PyResult<Option<usize>> {
    // Within usize by the range: the cast loses nothing.
    Ok(whole_number(threads, "threads", 1..=MAX_THREADS as u64)?.map(|n| n as usize))
}

fn state_from(v: &Bound<'_, PyAny>) -> PyResult<JointState> {
    let s = floats::<8>(v, "a joint state")?;
    Ok(JointState {
        robot: VehicleState {
            x: s[0],
            y: s[1],
            theta: s[2],
            v: s[3],
        },
        human: VehicleState {
            x: s[4],
            y: s[5],
            theta: s[6],
            v: s[7],
        },
    })
}

/// A joint state a session could be in ([`JointState::is_in_range`]), or a ValueError naming
/// `what` (beyond the range the physics and the costs overflow: NaN costs from finite states).
fn state_in_range(v: &Bound<'_, PyAny>, what: &str) -> PyResult<JointState> {
    let s = state_from(v)?;
    if s.is_in_range() {
        Ok(s)
    } else {
        Err(value_err(format!(
            "{what} must be finite and in range (positions within 1e9 m, headings within 1e6 rad, \
             speeds within 1e6 m/s), got {:?}",
            state_values(&s)
        )))
    }
}

fn state_values(s: &JointState) -> [f64; 8] {
    [
        s.robot.x,
        s.robot.y,
        s.robot.theta,
        s.robot.v,
        s.human.x,
        s.human.y,
        s.human.theta,
        s.human.v,
    ]
}

fn state_to<'py>(py: Python<'py>, s: &JointState) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, &state_values(s))
}

fn control_from(v: &Bound<'_, PyAny>) -> PyResult<Control> {
    let [steer, accel] = floats::<2>(v, "a control [steer, accel]")?;
    Ok(Control::new(steer, accel))
}

/// The environment's action: two finite numbers, else ValueError naming the action.
fn action_from(v: &Bound<'_, PyAny>) -> PyResult<Control> {
    let [steer, accel] = floats::<2>(v, "the action [steer, accel]")?;
    if !(steer.is_finite() && accel.is_finite()) {
        return Err(value_err(format!(
            "the action [steer, accel] must be finite, got [{steer}, {accel}]"
        )));
    }
    Ok(Control::new(steer, accel))
}

fn control_to<'py>(py: Python<'py>, c: Control) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, &[c.steer, c.accel])
}

fn posterior_values(p: &Posterior) -> [f64; 8] {
    [p.phi, p.z[0], p.z[1], p.z[2], p.z[3], p.z[4], p.b_y, p.phi_var]
}

fn posterior_to<'py>(py: Python<'py>, p: &Posterior) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, &posterior_values(p))
}

/// A posterior `[phi, z0..z4, b_y, phi_var]` as a filter can give it: every entry finite,
/// φ̂ and b_y probabilities in [0, 1], Var φ from 0 to 1/4 (the most a variable in [0, 1]
/// can have); else ValueError naming the argument `what` and the entry.
fn posterior_from(v: &Bound<'_, PyAny>, what: &str) -> PyResult<Posterior> {
    let p = floats::<8>(v, &format!("{what} [phi, z0..z4, b_y, phi_var]"))?;
    if !p.iter().all(|x| x.is_finite()) {
        return Err(value_err(format!("{what} must be finite, got {p:?}")));
    }
    for (name, value, max) in [("phi", p[0], 1.0), ("b_y", p[6], 1.0), ("phi_var", p[7], 0.25)] {
        if !(0.0..=max).contains(&value) {
            return Err(value_err(format!(
                "{what}: {name} must be from 0 to {max}, got {value}"
            )));
        }
    }
    Ok(Posterior {
        phi: p[0],
        z: [p[1], p[2], p[3], p[4], p[5]],
        b_y: p[6],
        phi_var: p[7],
    })
}

fn controls_to<'py>(py: Python<'py>, plan: &[Control]) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let rows: Vec<Vec<f64>> = plan.iter().map(|c| vec![c.steer, c.accel]).collect();
    if rows.is_empty() {
        return Ok(numpy::PyArray2::zeros(py, [0, 2], false));
    }
    PyArray2::from_vec2(py, &rows).map_err(value_err)
}

fn kind_of(name: &str) -> PyResult<ControllerKind> {
    named_kind(name, "controller")
}

/// The built-in controller `name`, or a ValueError naming the argument `what` it was given as.
fn named_kind(name: &str, what: &str) -> PyResult<ControllerKind> {
    ControllerKind::from_name(name).ok_or_else(|| {
        let names: Vec<&str> = ControllerKind::ALL.iter().map(|k| k.name()).collect();
        value_err(format!("unknown {what} `{name}`; one of: {}", names.join(", ")))
    })
}

fn config_of(config: Option<PyRef<'_, PyConfig>>) -> Config {
    config.map(|c| c.inner.clone()).unwrap_or_default()
}

/// The configuration of one closed loop (a filter, and a planner when `robot` plans), refused
/// with ValueError, naming the field, when they would not fit in the memory available now, as
/// `bait run` refuses it.
fn loop_config(config: Option<PyRef<'_, PyConfig>>, robot: Robot) -> PyResult<Config> {
    let cfg = config_of(config);
    bait_lab::budget::check_sessions(&cfg, 1, robot).map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(cfg)
}

fn costs_dict<'py>(py: Python<'py>, terms: &[(&'static str, f64)]) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (name, value) in terms {
        d.set_item(*name, *value)?;
    }
    Ok(d)
}

/// A record's value in Python; an empty one (null: a `None` field) is NaN, the float
/// `pandas.read_csv` reads the record's empty CSV cell as, so that a DataFrame of the
/// records and one of their CSV file agree.
fn json_to_py(py: Python<'_>, v: &serde_json::Value) -> PyResult<Py<PyAny>> {
    Ok(match v {
        serde_json::Value::Null => f64::NAN.into_pyobject(py)?.into_any().unbind(),
        serde_json::Value::Bool(b) => PyBool::new(py, *b).to_owned().into_any().unbind(),
        serde_json::Value::Number(n) => match (n.as_i64(), n.as_u64()) {
            (Some(i), _) => i.into_pyobject(py)?.into_any().unbind(),
            (None, Some(u)) => u.into_pyobject(py)?.into_any().unbind(),
            _ => n
                .as_f64()
                .unwrap_or(f64::NAN)
                .into_pyobject(py)?
                .into_any()
                .unbind(),
        },
        serde_json::Value::String(s) => s.into_pyobject(py)?.into_any().unbind(),
        other => other.to_string().into_pyobject(py)?.into_any().unbind(),
    })
}

fn columns_dict<'py, 'de, T: serde::Serialize + serde::Deserialize<'de>>(
    py: Python<'py>,
    records: &[T],
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (name, values) in to_columns(records) {
        let items = values
            .iter()
            .map(|v| json_to_py(py, v))
            .collect::<PyResult<Vec<_>>>()?;
        d.set_item(name, PyList::new(py, items)?)?;
    }
    Ok(d)
}

// ---------------------------------------------------------------- Config

/// Every parameter of an experiment, validated exactly as a TOML file is.
///
/// `Config.default()`, `Config.from_toml(text)`, `.to_toml()`; parameters by attribute
/// (`cfg.planner.samples = 50`) or by dotted path (`cfg["planner.samples"]`); a bad value
/// raises ValueError naming the field and leaves the configuration unchanged.
#[pyclass(name = "Config", module = "bait")]
pub struct PyConfig {
    inner: Config,
}

impl PyConfig {
    fn get_value(&self, py: Python<'_>, path: &str) -> PyResult<Py<PyAny>> {
        match self.inner.get_path(path) {
            Some(v) => toml_to_py(py, &v),
            // An optional parameter left unset reads as None.
            None if self.inner.is_unset_parameter(path) => Ok(py.None()),
            None => Err(PyAttributeError::new_err(format!(
                "no configuration parameter `{path}`"
            ))),
        }
    }

    /// Sets `path` of the configuration `slf` to `value`. The value is converted before the
    /// configuration is borrowed: the conversion may run Python code (a `tolist()`) that reads
    /// or writes the same configuration.
    fn set_value(slf: &Bound<'_, Self>, path: &str, value: &Bound<'_, PyAny>) -> PyResult<()> {
        // A value no configuration can hold (an integer beyond 64 bits, an object that is no
        // number, text, list or table) is a bad value of the field like any other.
        let v = py_to_toml(value, 0)
            .map_err(|e| PyValueError::new_err(format!("invalid value for `{path}`: {e}")))?;
        let mut this = slf.try_borrow_mut().map_err(in_use)?;
        this.inner = this.inner.with_path(path, v).map_err(value_err)?;
        Ok(())
    }

    /// The configuration `slf`, read ([`in_use`] while it is being written).
    fn read<'py>(slf: &Bound<'py, Self>) -> PyResult<PyRef<'py, Self>> {
        slf.try_borrow().map_err(in_use)
    }

    fn attribute(slf: &Bound<'_, Self>, path: String) -> PyResult<Py<PyAny>> {
        let py = slf.py();
        let is_section = Self::read(slf)?
            .inner
            .get_path(&path)
            .is_some_and(|v| v.is_table());
        if is_section {
            let section = PySection {
                config: slf.clone().unbind(),
                prefix: path,
            };
            Ok(Py::new(py, section)?.into_any())
        } else {
            Self::read(slf)?.get_value(py, &path)
        }
    }
}

#[pymethods]
impl PyConfig {
    /// The paper's defaults.
    #[staticmethod]
    fn default() -> Self {
        Self {
            inner: Config::default(),
        }
    }

    /// Parses a TOML document (missing keys take their defaults) and validates it.
    #[staticmethod]
    fn from_toml(text: &str) -> PyResult<Self> {
        Ok(Self {
            inner: Config::from_toml_str(text).map_err(value_err)?,
        })
    }

    /// Every parameter as a TOML document.
    fn to_toml(&self) -> String {
        self.inner.to_toml_string()
    }

    /// Every parameter as nested dicts.
    fn to_dict(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        toml_to_py(py, &toml::Value::Table(self.inner.to_toml_table()))
    }

    /// The value at a dotted path.
    fn get(&self, py: Python<'_>, path: &str) -> PyResult<Py<PyAny>> {
        self.get_value(py, path)
    }

    /// Sets the parameter at a dotted path (ValueError naming the field if invalid).
    fn set(slf: &Bound<'_, Self>, path: &str, value: &Bound<'_, PyAny>) -> PyResult<()> {
        Self::set_value(slf, path, value)
    }

    /// An independent copy.
    fn copy(&self) -> Self {
        Self {
            inner: self.inner.clone(),
        }
    }

    fn __copy__(&self) -> Self {
        self.copy()
    }

    fn __deepcopy__(&self, _memo: &Bound<'_, PyAny>) -> Self {
        self.copy()
    }

    /// Pickles as its TOML text (for `copy`, `gymnasium.make`, Ray and multiprocessing).
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, (String,))> {
        let from_toml = slf.get_type().getattr("from_toml")?;
        Ok((from_toml, (Self::read(slf)?.inner.to_toml_string(),)))
    }

    fn __getitem__(&self, py: Python<'_>, path: &str) -> PyResult<Py<PyAny>> {
        self.get_value(py, path)
            .map_err(|_| PyKeyError::new_err(path.to_string()))
    }

    fn __setitem__(slf: &Bound<'_, Self>, path: &str, value: &Bound<'_, PyAny>) -> PyResult<()> {
        Self::set_value(slf, path, value)
    }

    fn __getattr__(slf: &Bound<'_, Self>, name: String) -> PyResult<Py<PyAny>> {
        Self::attribute(slf, name)
    }

    /// `cfg.name = value` is `cfg["name"] = value`: a section (`cfg.planner = 3`) or an
    /// unknown name is refused with the same ValueError, not an AttributeError about the
    /// class.
    fn __setattr__(slf: &Bound<'_, Self>, name: &str, value: &Bound<'_, PyAny>) -> PyResult<()> {
        Self::set_value(slf, name, value)
    }

    fn __dir__(&self) -> Vec<String> {
        let mut names: Vec<String> = self.inner.to_toml_table().keys().cloned().collect();
        names.extend(
            ["default", "from_toml", "to_toml", "to_dict", "get", "set", "copy"]
                .iter()
                .map(|s| s.to_string()),
        );
        names
    }

    fn __eq__(&self, other: PyRef<'_, PyConfig>) -> bool {
        self.inner == other.inner
    }

    fn __repr__(&self) -> String {
        format!("bait.Config.from_toml('''\n{}''')", self.inner.to_toml_string())
    }
}

/// A section of a [`PyConfig`] (`cfg.planner`, `cfg.planner.cvar`): attribute reads and
/// writes go to the configuration by dotted path.
#[pyclass(name = "ConfigSection", module = "bait")]
pub struct PySection {
    config: Py<PyConfig>,
    prefix: String,
}

#[pymethods]
impl PySection {
    fn __getattr__(&self, py: Python<'_>, name: &str) -> PyResult<Py<PyAny>> {
        PyConfig::attribute(self.config.bind(py), format!("{}.{name}", self.prefix))
    }

    fn __setattr__(&self, py: Python<'_>, name: &str, value: &Bound<'_, PyAny>) -> PyResult<()> {
        PyConfig::set_value(self.config.bind(py), &format!("{}.{name}", self.prefix), value)
    }

    fn __dir__(&self, py: Python<'_>) -> PyResult<Vec<String>> {
        Ok(
            match PyConfig::read(self.config.bind(py))?.inner.get_path(&self.prefix) {
                Some(toml::Value::Table(t)) => t.keys().cloned().collect(),
                _ => Vec::new(),
            },
        )
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        let value = PyConfig::read(self.config.bind(py))?.inner.get_path(&self.prefix);
        Ok(format!(
            "[{}]\n{}",
            self.prefix,
            value.map(|v| v.to_string()).unwrap_or_default()
        ))
    }
}

// ---------------------------------------------------------------- World

/// The two-lane merge scene: start state, physics, the human's action grid.
#[pyclass(name = "World", module = "bait")]
pub struct PyWorld {
    world: World,
    features: FeatureModel,
}

#[pymethods]
impl PyWorld {
    #[new]
    #[pyo3(signature = (config = None))]
    fn new(config: Option<PyRef<'_, PyConfig>>) -> Self {
        let cfg = config_of(config);
        let world = World::new(&cfg.world);
        Self {
            features: FeatureModel::new(&world, &cfg.human),
            world,
        }
    }

    /// s^0, the state every episode starts from.
    fn reset<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        state_to(py, &self.world.reset())
    }

    /// One decision step of both cars.
    fn propagate<'py>(
        &self,
        py: Python<'py>,
        state: &Bound<'py, PyAny>,
        robot: &Bound<'py, PyAny>,
        human: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let s = self.world.propagate(
            &state_in_range(state, "state")?,
            control_from(robot)?,
            control_from(human)?,
        );
        Ok(state_to(py, &s))
    }

    /// The human model's action grid, one [steer, accel] row per action.
    fn human_actions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        controls_to(py, self.features.actions())
    }

    /// I_int: the cars interact in this state.
    fn interacting(&self, state: &Bound<'_, PyAny>) -> PyResult<bool> {
        Ok(self.world.interacting(&state_from(state)?))
    }

    /// The robot has merged in this state.
    fn merged(&self, state: &Bound<'_, PyAny>) -> PyResult<bool> {
        Ok(self.world.merged(&state_from(state)?))
    }

    /// The footprints overlap.
    fn collides(&self, state: &Bound<'_, PyAny>) -> PyResult<bool> {
        Ok(self.world.collides(&state_from(state)?))
    }
}

// ---------------------------------------------------------------- Filter

/// The hierarchical particle filter over (φ, z), updated one observed transition at a time.
#[pyclass(name = "Filter", module = "bait")]
pub struct PyFilter {
    filter: HierarchicalFilter,
    rng: StreamRng,
    world: World,
}

#[pymethods]
impl PyFilter {
    /// A filter drawn from its prior; its random stream is `bait::rng::stream(seed, trial,
    /// stream, Filter)` (a built-in controller's stream id reproduces that controller's
    /// filter in `bait run`); `seed`, `trial` and `stream_id` are 0 when None.
    #[new]
    #[pyo3(signature = (config = None, seed = None, trial = None, stream_id = None))]
    fn new(
        config: Option<PyRef<'_, PyConfig>>,
        seed: Option<&Bound<'_, PyAny>>,
        trial: Option<&Bound<'_, PyAny>>,
        stream_id: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let seed = u64_arg(seed, "seed")?.unwrap_or(0);
        let trial = u64_arg(trial, "trial")?.unwrap_or(0);
        let stream_id = u64_arg(stream_id, "stream_id")?.unwrap_or(0);
        let cfg = loop_config(config, Robot::Driven)?;
        let world = World::new(&cfg.world);
        let features = FeatureModel::new(&world, &cfg.human);
        let mut rng = stream(seed, trial, stream_id, Purpose::Filter);
        let filter = HierarchicalFilter::new(&cfg.filter, &cfg.human, features, &mut rng);
        Ok(Self { filter, rng, world })
    }

    /// Call at the start of every episode (the physical state resets).
    fn begin_episode(&mut self) {
        self.filter.begin_episode();
    }

    /// Hears one transition (s^t, a_R^{t−1} the human saw, a_R^t, a_H^t as a grid index,
    /// s^{t+1}) and returns the posterior [φ̂, ẑ_0 … ẑ_4, b_y, Var φ].
    #[pyo3(signature = (from_state, robot_held, robot_action, human_action, to_state))]
    fn update<'py>(
        &mut self,
        py: Python<'py>,
        from_state: &Bound<'py, PyAny>,
        robot_held: &Bound<'py, PyAny>,
        robot_action: &Bound<'py, PyAny>,
        human_action: &Bound<'py, PyAny>,
        to_state: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let human_action = grid_index(human_action, "human_action")?;
        let n_actions = self.filter.features().n_actions();
        if human_action >= n_actions {
            return Err(value_err(format!(
                "human action {human_action} is outside the grid of {n_actions} actions"
            )));
        }
        let tr = Transition {
            from: state_from(from_state)?,
            robot_held: control_from(robot_held)?,
            robot_action: control_from(robot_action)?,
            human_action,
            to: state_from(to_state)?,
        };
        let interacting = self.world.interacting(&tr.to);
        self.filter
            .update(&tr, interacting, &mut self.rng)
            .map_err(value_err)?;
        Ok(posterior_to(py, &self.filter.posterior()))
    }

    /// The posterior [φ̂, ẑ_0 … ẑ_4, b_y, Var φ].
    fn posterior<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        posterior_to(py, &self.filter.posterior())
    }

    /// The φ particles.
    fn phi_particles<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.filter.phi_particles())
    }

    /// The φ particles' normalised weights.
    fn phi_weights<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.filter.phi_weights())
    }
}

// ---------------------------------------------------------------- Planner

fn plan_dict<'py>(py: Python<'py>, control: Control, c: &dyn Controller) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("control", control_to(py, control))?;
    d.set_item("plan", controls_to(py, c.plan())?)?;
    match c.diagnostics() {
        Some(diag) => {
            let terms: Vec<(&'static str, f64)> = diag
                .terms()
                .map(|(name, values)| (name, values.iter().sum::<f64>()))
                .collect();
            d.set_item("costs", costs_dict(py, &terms)?)?;
            d.set_item("gated_fraction", diag.gated_fraction)?;
        }
        None => d.set_item("costs", py.None())?,
    }
    d.set_item("beta", c.beta())?;
    Ok(d)
}

/// A controller (by default `bait-adapt`, the belief-aware MPPI planner) asked for the
/// robot's control from a state and a posterior.
#[pyclass(name = "Planner", module = "bait")]
pub struct PyPlanner {
    controller: Box<dyn Controller + Sync>,
    world: World,
}

/// The controller, the configuration and the trial of a loop made from Python (a planner or
/// a session): the controller's name, the configuration (the defaults when None) and the
/// trial (0 when None), each checked.
fn loop_of(
    controller: &str,
    config: Option<PyRef<'_, PyConfig>>,
    trial: Option<&Bound<'_, PyAny>>,
) -> PyResult<(ControllerKind, Config, usize)> {
    Ok((
        kind_of(controller)?,
        loop_config(config, Robot::Planned)?,
        usize_arg(trial, "trial", 0)?,
    ))
}

#[pymethods]
impl PyPlanner {
    /// The controller `controller` of trial `trial` (None: 0) on its `bait run` random stream.
    #[new]
    #[pyo3(signature = (controller = "bait-adapt", config = None, trial = None))]
    fn new(
        controller: &str,
        config: Option<PyRef<'_, PyConfig>>,
        trial: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let (kind, cfg, trial) = loop_of(controller, config, trial)?;
        Ok(Self {
            controller: build_controller(&cfg, kind, trial),
            world: World::new(&cfg.world),
        })
    }

    /// Plans from `state` and `posterior` ([φ̂, ẑ_0 … ẑ_4, b_y, Var φ]) after the robot's previous
    /// control `robot_prev`; returns {control, plan (H × 2), costs (per term, summed over
    /// the horizon; None without a planner), gated_fraction, beta}. `step` 0 starts an
    /// episode (the warm start is forgotten); None is step 1 of episode 0.
    #[pyo3(signature = (state, posterior, robot_prev = None, step = None, episode = None))]
    fn plan<'py>(
        &mut self,
        py: Python<'py>,
        state: &Bound<'py, PyAny>,
        posterior: &Bound<'py, PyAny>,
        robot_prev: Option<&Bound<'py, PyAny>>,
        step: Option<&Bound<'py, PyAny>>,
        episode: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let step = usize_arg(step, "step", 1)?;
        let episode = usize_arg(episode, "episode", 0)?;
        let state = state_in_range(state, "state")?;
        let posterior = posterior_from(posterior, "posterior")?;
        let robot_prev = robot_prev.map(control_from).transpose()?.unwrap_or_default();
        if !robot_prev.is_finite() {
            return Err(value_err(format!(
                "robot_prev must be finite, got [{}, {}]",
                robot_prev.steer, robot_prev.accel
            )));
        }
        let control = self.controller.act(&Observation {
            episode,
            step,
            state: &state,
            robot_prev,
            posterior: &posterior,
            interacting: self.world.interacting(&state),
        });
        plan_dict(py, control, &*self.controller)
    }

    /// Forgets the warm start (a new episode).
    fn reset(&mut self) {
        self.controller.begin_episode();
    }
}

// ---------------------------------------------------------------- Session

fn report_dict<'py>(py: Python<'py>, r: &StepReport<'_>) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("episode", r.episode)?;
    d.set_item("step", r.step)?;
    d.set_item("from_state", state_to(py, &r.from))?;
    d.set_item("to_state", state_to(py, &r.to))?;
    d.set_item("robot_action", control_to(py, r.robot_action))?;
    d.set_item("human_action", r.human_action)?;
    d.set_item("human_control", control_to(py, r.human_control))?;
    d.set_item("human_source", format!("{:?}", r.human_source).to_lowercase())?;
    d.set_item("interacting", r.interacting)?;
    d.set_item("posterior", posterior_to(py, &r.posterior))?;
    d.set_item("beta", r.beta)?;
    match r.costs {
        Some(c) => {
            d.set_item("costs", costs_dict(py, &c.terms)?)?;
            d.set_item("gated", c.gated)?;
        }
        None => d.set_item("costs", py.None())?,
    }
    let predicted: Vec<Vec<f64>> = r.predicted.iter().map(|s| vec![s.human.x, s.human.y]).collect();
    d.set_item(
        "predicted_human",
        if predicted.is_empty() {
            PyArray2::zeros(py, [0, 2], false)
        } else {
            PyArray2::from_vec2(py, &predicted).map_err(value_err)?
        },
    )?;
    d.set_item("plan_ms", r.plan_ms)?;
    d.set_item("filter_ms", r.filter_ms)?;
    d.set_item("lane_progress", r.lane_progress)?;
    d.set_item("collision", r.collision)?;
    d.set_item("human_offroad", r.human_offroad)?;
    d.set_item("next", r.next.map(|n| control_to(py, n.control)))?;
    Ok(d)
}

/// The step API (`bait::session::Session`): one controller facing one human for the
/// episodes of a trial, fed one observed step at a time.
#[pyclass(name = "Session", module = "bait")]
pub struct PySession {
    session: Session<Box<dyn Controller + Sync>>,
}

#[pymethods]
impl PySession {
    /// A session of `controller` for trial `trial` (None: 0), on the random streams `bait
    /// run` gives that trial (the configuration's seed).
    #[new]
    #[pyo3(signature = (controller = "bait-adapt", config = None, trial = None))]
    fn new(
        controller: &str,
        config: Option<PyRef<'_, PyConfig>>,
        trial: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let (kind, cfg, trial) = loop_of(controller, config, trial)?;
        let filter_rng = stream(
            cfg.experiment.seed,
            trial as u64,
            kind.stream_id(),
            Purpose::Filter,
        );
        Ok(Self {
            session: Session::new(&cfg, build_controller(&cfg, kind, trial), filter_rng)
                .map_err(value_err)?,
        })
    }

    /// Opens the next episode at `state` and returns the robot's first control.
    fn begin_episode<'py>(
        &mut self,
        py: Python<'py>,
        state: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let d = self
            .session
            .begin_episode(state_from(state)?)
            .map_err(value_err)?;
        Ok(control_to(py, d.control))
    }

    /// Feeds the observed state s^{t+1} and the human's action: a grid index, a control
    /// [steer, accel], or None (inferred from the motion). Returns the step's report; its
    /// `next` is the robot's next control, None once the episode is over.
    #[pyo3(signature = (observed, human = None))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        observed: &Bound<'py, PyAny>,
        human: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let observed = state_from(observed)?;
        let input = match human {
            None => HumanInput::Unknown,
            // A Python or NumPy integer is a grid index (a bool, a Python int too, is refused).
            Some(h) if h.is_instance_of::<PyInt>() || h.extract::<i64>().is_ok() => {
                HumanInput::Grid(grid_index(h, "a human grid action")?)
            }
            Some(h) => HumanInput::Continuous(control_from(h)?),
        };
        let report = self.session.step(observed, input).map_err(value_err)?;
        report_dict(py, &report)
    }

    /// Replaces the robot's control for the step in flight (clipped to the bounds).
    fn override_control<'py>(
        &mut self,
        py: Python<'py>,
        control: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let c = self
            .session
            .override_control(control_from(control)?)
            .map_err(value_err)?;
        Ok(control_to(py, c))
    }

    /// Closes the episode: {episode, lane_progress, merged, collision, min_distance,
    /// offroad_steps, steps, posterior, beta}.
    fn end_episode<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let e = self.session.end_episode().map_err(value_err)?;
        let d = PyDict::new(py);
        d.set_item("episode", e.episode)?;
        d.set_item("lane_progress", e.outcome.lane_progress)?;
        d.set_item("merged", e.outcome.merged)?;
        d.set_item("collision", e.outcome.collision)?;
        d.set_item("min_distance", e.outcome.min_distance)?;
        d.set_item("offroad_steps", e.outcome.offroad_steps)?;
        d.set_item("steps", e.outcome.steps)?;
        d.set_item("posterior", posterior_to(py, &e.posterior))?;
        d.set_item("beta", e.beta)?;
        Ok(d)
    }

    /// The posterior after the last step.
    #[getter]
    fn posterior<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        posterior_to(py, &self.session.posterior())
    }

    /// The robot's previous control (what the human sees).
    #[getter]
    fn robot_held<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        control_to(py, self.session.robot_held())
    }

    /// I_int in the current state.
    #[getter]
    fn interacting(&self) -> bool {
        self.session.interacting()
    }

    /// Index of the open (or next) episode.
    #[getter]
    fn episode(&self) -> usize {
        self.session.episode()
    }

    /// The open episode is over and waits for end_episode().
    #[getter]
    fn episode_over(&self) -> bool {
        self.session.episode_over()
    }
}

// ---------------------------------------------------------------- batch runs and sweeps

/// Runs `trials` trials of `controller` against the simulated human (as `bait run`) and
/// returns (episodes, steps): the records as dicts of columns, ready for
/// `pandas.DataFrame` (a field without a value is NaN, as `pandas.read_csv` reads it). A run that would not fit in memory is refused with ValueError naming
/// the field, as `bait run` refuses it; Ctrl-C raises KeyboardInterrupt once the trials in
/// flight end (no trial starts after it).
#[pyfunction]
#[pyo3(signature = (controller, trials = None, episodes = None, seed = None, config = None, steps = None))]
fn run<'py>(
    py: Python<'py>,
    controller: &str,
    trials: Option<&Bound<'py, PyAny>>,
    episodes: Option<&Bound<'py, PyAny>>,
    seed: Option<&Bound<'py, PyAny>>,
    config: Option<PyRef<'py, PyConfig>>,
    steps: Option<&Bound<'py, PyAny>>,
) -> PyResult<(Bound<'py, PyDict>, Bound<'py, PyDict>)> {
    let kind = kind_of(controller)?;
    let mut cfg = config_of(config);
    for (path, what, value) in [
        ("experiment.trials", "trials", trials),
        ("experiment.episodes", "episodes", episodes),
        ("experiment.steps", "steps", steps),
    ] {
        // At most what a TOML integer holds: the configuration checks the rest.
        if let Some(n) = whole_number(value, what, 1..=i64::MAX as u64)? {
            cfg = cfg
                .with_path(path, toml::Value::Integer(n as i64))
                .map_err(value_err)?;
        }
    }
    if let Some(seed) = config_seed_arg(seed)? {
        cfg.experiment.seed = seed;
    }
    // The memory check of `bait run`: one controller, one trial at a time per worker thread.
    bait_lab::budget::check(&cfg, 1, rayon::current_num_threads()).map_err(value_err)?;
    let results = interruptible(py, |stop| {
        (0..cfg.experiment.trials)
            .into_par_iter()
            .map(|t| (!stop.load(Ordering::Relaxed)).then(|| run_trial(&cfg, kind, t)))
            .collect::<Vec<_>>()
    })?
    .into_iter()
    .flatten()
    .collect::<Result<Vec<_>, _>>()
    .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    let episodes: Vec<_> = results.iter().flat_map(|t| t.episodes.iter().cloned()).collect();
    let steps: Vec<_> = results.iter().flat_map(|t| t.steps.iter().cloned()).collect();
    Ok((columns_dict(py, &episodes)?, columns_dict(py, &steps)?))
}

/// How often [`interruptible`] runs Python's signal handlers.
const SIGNAL_POLL: Duration = Duration::from_millis(50);

/// Sets `done` and wakes `waiter` when dropped: when the work of [`interruptible`] returns or
/// panics.
struct Finished<'a> {
    done: &'a AtomicBool,
    waiter: std::thread::Thread,
}

impl Drop for Finished<'_> {
    fn drop(&mut self) {
        self.done.store(true, Ordering::Release);
        self.waiter.unpark();
    }
}

/// Runs `work` on a helper thread with the GIL released, while this thread runs Python's
/// signal handlers every [`SIGNAL_POLL`], so that Ctrl-C reaches a long call: an exception a
/// handler raises (KeyboardInterrupt) sets the flag `work` is given, waits for `work` to
/// return (it should check the flag between units of work, such as trials) and is raised.
/// A panic of `work` is passed on.
fn interruptible<T: Send>(py: Python<'_>, work: impl FnOnce(&AtomicBool) -> T + Send) -> PyResult<T> {
    let (stop, done) = (AtomicBool::new(false), AtomicBool::new(false));
    let waiter = std::thread::current();
    std::thread::scope(|scope| {
        let (stop, done) = (&stop, &done);
        let handle = scope.spawn(move || {
            let _finished = Finished { done, waiter };
            work(stop)
        });
        let mut interrupted = Ok(());
        while !done.load(Ordering::Acquire) {
            py.detach(|| std::thread::park_timeout(SIGNAL_POLL));
            if interrupted.is_ok() {
                interrupted = py.check_signals();
                if interrupted.is_err() {
                    stop.store(true, Ordering::Relaxed);
                }
            }
        }
        let out = py
            .detach(|| handle.join())
            .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
        interrupted.map(|()| out)
    })
}

/// A sweep's error as Python's: an output folder that is none names the argument `out` (the
/// command line's `--out` or `DIR`).
fn sweep_err(e: sweep::SweepError) -> PyErr {
    match e {
        sweep::SweepError::NotAFolder { reason, .. } => {
            value_err(format!("invalid value for `out`: {reason}"))
        }
        e if e.is_input() => value_err(e),
        e => PyRuntimeError::new_err(e.to_string()),
    }
}

/// The number of work units of a grid file; with `out`, also checks (writing nothing) that
/// `out` can hold its sweep: a folder, or none yet, whose grid file, if any, is the same grid
/// (ValueError naming `out` otherwise).
#[pyfunction]
#[pyo3(signature = (grid, out = None))]
fn sweep_units(grid: PathBuf, out: Option<PathBuf>) -> PyResult<usize> {
    let grid = sweep::Grid::load(&grid).map_err(sweep_err)?;
    if let Some(out) = out {
        sweep::check_out(&grid, &out).map_err(sweep_err)?;
    }
    Ok(grid.units().len())
}

/// Runs (or resumes) shard `index`/`count` (None: 0/1) of the sweep of `grid` into `out` (as
/// `bait sweep GRID --out OUT --shard index/count`); returns {units, finished, resumed}.
/// Ctrl-C raises KeyboardInterrupt once the units in flight end (they are saved: a rerun
/// resumes).
#[pyfunction]
#[pyo3(signature = (grid, out, index = None, count = None, threads = None))]
fn sweep_shard<'py>(
    py: Python<'py>,
    grid: PathBuf,
    out: PathBuf,
    index: Option<&Bound<'py, PyAny>>,
    count: Option<&Bound<'py, PyAny>>,
    threads: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let (index, count) = (usize_arg(index, "index", 0)?, usize_arg(count, "count", 1)?);
    if count == 0 || index >= count {
        return Err(value_err(format!(
            "index must be below count, and count at least 1: got index {index}, count {count}"
        )));
    }
    let shard: sweep::Shard = format!("{index}/{count}").parse().map_err(sweep_err)?;
    let threads = threads_of(threads)?;
    let grid = sweep::Grid::load(&grid).map_err(sweep_err)?;
    let report = interruptible(py, |stop| {
        sweep::run_shard_until(&grid, &out, shard, threads, &|_| {}, stop)
    })?
    .map_err(sweep_err)?;
    let d = PyDict::new(py);
    d.set_item("units", report.units)?;
    d.set_item("finished", report.finished)?;
    d.set_item("resumed", report.resumed)?;
    Ok(d)
}

/// Merges the finished shards in `out` (as `bait sweep merge OUT`); returns the path of the
/// tidy table. Ctrl-C raises KeyboardInterrupt once the grid point in hand is merged.
#[pyfunction]
#[pyo3(signature = (out, threads = None))]
fn sweep_merge(py: Python<'_>, out: PathBuf, threads: Option<&Bound<'_, PyAny>>) -> PyResult<String> {
    let threads = threads_of(threads)?;
    let merged = interruptible(py, |stop| sweep::merge_until(&out, threads, stop))?.map_err(sweep_err)?;
    Ok(merged.table.display().to_string())
}

// ---------------------------------------------------------------- the environment core

/// The Rust side of `bait.gym.RepeatedMergeEnv` (see `bait_py::env`).
#[pyclass(name = "MergeEnvCore", module = "bait")]
pub struct PyMergeEnv {
    env: MergeEnv,
    with_posterior: bool,
}

impl PyMergeEnv {
    fn observation<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let mut obs = state_values(&self.env.state()).to_vec();
        if self.with_posterior {
            let p = self.env.posterior().unwrap_or(Posterior {
                phi: 0.5,
                z: [0.0; 5],
                b_y: 0.5,
                phi_var: 0.0,
            });
            obs.extend_from_slice(&posterior_values(&p));
        }
        PyArray1::from_vec(py, obs)
    }

    fn base_info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("subject", self.env.subject())?;
        d.set_item("episode", self.env.episode())?;
        if let Some(p) = self.env.posterior() {
            d.set_item("posterior", posterior_to(py, &p))?;
        }
        Ok(d)
    }
}

#[pymethods]
impl PyMergeEnv {
    /// `streams`: the built-in controller whose random streams the human and the filter use
    /// (as in `bait run --controller NAME`), or None for the agent's own.
    #[new]
    #[pyo3(signature = (config = None, streams = None, posterior = false))]
    fn new(config: Option<PyRef<'_, PyConfig>>, streams: Option<&str>, posterior: bool) -> PyResult<Self> {
        let cfg = loop_config(config, Robot::Driven)?;
        let stream_id = streams
            .map(|name| named_kind(name, "controller for `streams`"))
            .transpose()?
            .map_or(AGENT_STREAM_ID, |k| k.stream_id());
        Ok(Self {
            env: MergeEnv::new(&cfg, stream_id),
            with_posterior: posterior,
        })
    }

    /// Observation length: 8, or 16 with the posterior.
    #[getter]
    fn obs_size(&self) -> usize {
        if self.with_posterior {
            16
        } else {
            8
        }
    }

    /// The robot's control bounds: ([−steer_max, −accel_max], [steer_max, accel_max]).
    #[getter]
    fn action_bounds(&self) -> ([f64; 2], [f64; 2]) {
        let r = &self.env.world().robot;
        ([-r.steer_max, -r.accel_max], [r.steer_max, r.accel_max])
    }

    /// Steps per episode.
    #[getter]
    fn max_steps(&self) -> usize {
        self.env.config().experiment.steps
    }

    /// The names of the reward's cost terms.
    #[getter]
    fn cost_names(&self) -> Vec<&'static str> {
        self.env.cost_names()
    }

    /// The configuration in force (its seed is the last one given to reset).
    #[getter]
    fn config(&self) -> PyConfig {
        PyConfig {
            inner: self.env.config().clone(),
        }
    }

    /// Starts an episode: (observation, info).
    #[pyo3(signature = (seed = None, new_subject = false))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<&Bound<'py, PyAny>>,
        new_subject: bool,
    ) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, PyDict>)> {
        self.env.reset(config_seed_arg(seed)?, new_subject);
        Ok((self.observation(py), self.base_info(py)?))
    }

    /// One step: (observation, reward, terminated, truncated, info).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: &Bound<'py, PyAny>,
    ) -> PyResult<(Bound<'py, PyArray1<f64>>, f64, bool, bool, Bound<'py, PyDict>)> {
        let out = self.env.step(action_from(action)?).map_err(value_err)?;
        let info = self.base_info(py)?;
        info.set_item("step", out.step)?;
        info.set_item("costs", costs_dict(py, &out.costs)?)?;
        info.set_item("task_cost", -out.reward)?;
        info.set_item("lane_progress", out.lane_progress)?;
        info.set_item("merged", out.merged)?;
        info.set_item("collision", out.collision)?;
        info.set_item("human_offroad", out.human_offroad)?;
        info.set_item("human_action", out.human_action)?;
        info.set_item("robot_action", control_to(py, out.action))?;
        Ok((
            self.observation(py),
            out.reward,
            out.collision,
            out.truncated,
            info,
        ))
    }
}

/// Mean wall time (s) of `n` bare Rust environment steps with a fixed action (no Python in
/// the loop), the baseline of the Python overhead benchmark (`seed` None: 0). A filter too
/// large for memory is refused with ValueError, as `RepeatedMergeEnv` refuses it. Ctrl-C
/// raises KeyboardInterrupt within 1024 steps.
#[pyfunction]
#[pyo3(signature = (n, config = None, seed = None))]
fn bench_rust_steps(
    py: Python<'_>,
    n: &Bound<'_, PyAny>,
    config: Option<PyRef<'_, PyConfig>>,
    seed: Option<&Bound<'_, PyAny>>,
) -> PyResult<f64> {
    let n = usize_arg(Some(n), "n", 0)?;
    let seed = config_seed_arg(seed)?.unwrap_or(0);
    let cfg = loop_config(config, Robot::Driven)?;
    interruptible(py, |stop| {
        let mut env = MergeEnv::new(&cfg, AGENT_STREAM_ID);
        env.reset(Some(seed), false);
        let action = Control::new(0.05, 0.5);
        let started = std::time::Instant::now();
        for _ in 0..n {
            // Ctrl-C: checked every step. An atomic load is nothing beside a step; every 1024
            // steps was a quarter of a second in a release build but 25 s in a debug one
            // (`maturin develop`), where the interrupt test's 30 s came near.
            if stop.load(Ordering::Relaxed) {
                break;
            }
            match env.step(action) {
                Ok(out) if !(out.truncated || out.collision) => {}
                _ => {
                    env.reset(None, false);
                }
            }
        }
        started.elapsed().as_secs_f64() / n.max(1) as f64
    })
}

/// The controller names.
#[pyfunction]
fn controllers() -> Vec<&'static str> {
    ControllerKind::ALL.iter().map(|k| k.name()).collect()
}

/// The extension module `bait._bait`.
#[pymodule]
#[pyo3(name = "_bait")]
fn bait_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyConfig>()?;
    m.add_class::<PySection>()?;
    m.add_class::<PyWorld>()?;
    m.add_class::<PyFilter>()?;
    m.add_class::<PyPlanner>()?;
    m.add_class::<PySession>()?;
    m.add_class::<PyMergeEnv>()?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_units, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_shard, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_merge, m)?)?;
    m.add_function(wrap_pyfunction!(bench_rust_steps, m)?)?;
    m.add_function(wrap_pyfunction!(controllers, m)?)?;
    // The largest seed (of `experiment.seed`, `run`, an environment's `reset`).
    m.add("MAX_SEED", bait::config::MAX_SEED)?;
    Ok(())
}
