"""BAIT (Belief-Aware Influence and Trust) from Python.

The Rust implementation behind a thin layer; NumPy float64 arrays in and out:

- a joint state is ``[x_R, y_R, theta_R, v_R, x_H, y_H, theta_H, v_H]``;
- a control is ``[steer, accel]``;
- a posterior is ``[phi, z_0, z_1, z_2, z_3, z_4, b_y, phi_var]`` (``phi_var``: the
  variance of the filter's phi layer, which the planner's surrogate propagates).

Contents:

- :class:`Config`: every parameter, ``Config.default()``, ``Config.from_toml(text)``,
  ``.to_toml()``, attribute access (``cfg.planner.samples = 50``) validated exactly as a
  TOML file is (a bad value raises ``ValueError`` naming the field);
- :class:`World`: the scene and its physics;
- :class:`Filter`: the hierarchical particle filter, updated with one transition at a time;
- :class:`Planner`: a controller's plan from a state and a posterior;
- :class:`Session`: the step API, the one closed loop (``begin_episode``, ``step``,
  ``end_episode``);
- :func:`run`: trials of a controller against the simulated human, as ``bait run``, returned
  as pandas-ready column dicts;
- :mod:`bait.gym`: the Gymnasium environment ``RepeatedMergeEnv``;
- :mod:`bait.sweep_ray`: parameter sweeps on a Ray cluster.
"""

from ._bait import (
    MAX_SEED,
    Config,
    ConfigSection,
    Filter,
    MergeEnvCore,
    Planner,
    Session,
    World,
    bench_rust_steps,
    controllers,
    sweep_merge,
    sweep_shard,
    sweep_units,
)
from ._bait import run as _run

#: The names of a posterior array's entries.
POSTERIOR_FIELDS = ("phi", "z0", "z1", "z2", "z3", "z4", "b_y", "phi_var")
#: The names of a joint state array's entries.
STATE_FIELDS = ("robot_x", "robot_y", "robot_theta", "robot_v", "human_x", "human_y", "human_theta", "human_v")


def run(controller, trials=None, episodes=None, seed=None, config=None, steps=None):
    """Run ``trials`` trials of ``controller`` against the simulated human, exactly as
    ``bait run`` does (same seeds, same records).

    Returns ``(episodes, steps)``: the episode and step records, each a dict of columns
    (``pandas.DataFrame(episodes)`` gives the table of ``episodes.csv``, a field without a
    value NaN as ``pandas.read_csv`` reads its empty cell). Arguments left as None take the
    configuration's values. A run that would not fit in memory raises ``ValueError`` naming
    the field, as ``bait run`` refuses it; Ctrl-C raises ``KeyboardInterrupt`` once the
    trials in flight end.
    """
    return _run(controller, trials=trials, episodes=episodes, seed=seed, config=config, steps=steps)


__all__ = [
    "MAX_SEED",
    "Config",
    "ConfigSection",
    "Filter",
    "MergeEnvCore",
    "Planner",
    "POSTERIOR_FIELDS",
    "STATE_FIELDS",
    "Session",
    "World",
    "bench_rust_steps",
    "controllers",
    "run",
    "sweep_merge",
    "sweep_shard",
    "sweep_units",
]
