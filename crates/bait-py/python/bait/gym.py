"""``RepeatedMergeEnv``: the repeated lane merge as a Gymnasium environment.

The agent drives the robot car against the simulated human of ``bait run``, through the one
closed loop (``bait::session::Session``: its filter and episode bookkeeping run every step).

- **Repeated interaction:** ``reset()`` starts the next episode with the *same* human, whose
  latent state persists (and so does the robot's filter); ``reset(options={"new_subject":
  True})`` meets the next simulated subject; ``reset(seed=s)`` starts again from the first
  subject of seed ``s``. The first ``reset()`` without a seed draws one from Gymnasium's
  ``np_random`` (seeded from the operating system's entropy, as Gymnasium does), so copies of
  the environment, as in a vector environment, meet different subjects; ``info["seed"]``
  names the seed in force, which reproduces the run.
- **Observation:** both cars' states ``[x_R, y_R, theta_R, v_R, x_H, y_H, theta_H, v_H]``,
  followed by the filter's posterior ``[phi, z_0..z_4, b_y, phi_var]`` when ``posterior=True``.
- **Action:** ``[steer, accel]`` within the robot's bounds (clipped to them).
- **Reward:** minus the task cost of the step (the planner's task terms scored on the real
  step); ``info["costs"]`` has the named terms, and ``info`` also the lane progress, merge
  and collision.
- **Termination:** ``terminated`` on a collision, ``truncated`` at the step limit
  (``experiment.steps``).

With ``streams="scripted-merge"`` (any built-in controller), the filter uses that
controller's random streams (the human's noise is the subject's, shared by every robot unless
``experiment.shared_human_noise`` is off), so the same seed and the same actions reproduce
``bait run --controller scripted-merge`` step for step.
"""

import numbers

import gymnasium
import numpy as np
from gymnasium import spaces

from . import MAX_SEED, Config, MergeEnvCore


class RepeatedMergeEnv(gymnasium.Env):
    """The agent drives the robot car; see the module docs."""

    metadata = {"render_modes": []}

    def __init__(self, config=None, posterior=False, streams=None, render_mode=None):
        """``config``: a :class:`bait.Config` (default: the paper's); ``posterior``: add the
        filter's posterior to the observation; ``streams``: a built-in controller whose random
        streams to share (None: the agent's own); ``render_mode``: None (the environment does
        not render; ``gymnasium.make`` passes it)."""
        if render_mode is not None:
            raise ValueError(f"render_mode must be None (the environment does not render), got {render_mode!r}")
        self.render_mode = None
        if config is None:
            config = Config.default()
        self._core = MergeEnvCore(config, streams, posterior)
        low, high = self._core.action_bounds
        self.action_space = spaces.Box(np.array(low, dtype=np.float32), np.array(high, dtype=np.float32), dtype=np.float32)
        n = self._core.obs_size
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float64)
        self.max_episode_steps = self._core.max_steps
        self.cost_names = tuple(self._core.cost_names)
        # The seed in force once a reset has chosen one (None before the first reset).
        self._seed = None

    def reset(self, *, seed=None, options=None):
        """Start an episode: with the same human, a new one (``options={"new_subject":
        True}``, a bool: anything else is ValueError) or, given ``seed``, the first subject
        of that seed (the first reset without one draws a seed from ``np_random``);
        ``info["seed"]`` is the seed in force."""
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or not 0 <= seed <= MAX_SEED):
            # Refused before Gymnasium reseeds `np_random`: a refused reset changes nothing.
            raise ValueError(f"seed must be a whole number from 0 to {MAX_SEED}, got {seed!r}")
        super().reset(seed=seed)
        if options is None:
            options = {}
        if not isinstance(options, dict):
            raise ValueError(f"options must be a dict (or None), got {options!r}")
        unknown = sorted(set(options) - {"new_subject"})
        if unknown:
            # A misspelt option would otherwise meet the same human without a word.
            raise ValueError(f"unknown option(s) {unknown}: the one option is 'new_subject'")
        new_subject = options.get("new_subject", False)
        if not isinstance(new_subject, (bool, np.bool_)):
            # bool("no") is True: only a real bool says which human to meet.
            raise ValueError(f"options['new_subject'] must be a bool, got {new_subject!r}")
        if seed is None and self._seed is None:
            # Gymnasium's convention: an unseeded first reset seeds from entropy (through
            # `np_random`), not from the configuration's fixed `experiment.seed`.
            seed = int(self.np_random.integers(0, MAX_SEED, endpoint=True))
        if seed is not None:
            self._seed = seed
        obs, info = self._core.reset(seed, bool(new_subject))
        info["seed"] = self._seed
        return obs, info

    def step(self, action):
        """One decision step: ``(obs, reward, terminated, truncated, info)``; ValueError naming
        the action when it is not two finite numbers ``[steer, accel]``."""
        try:
            action = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError) as e:
            raise ValueError(f"the action [steer, accel] must be two numbers, got {action!r}") from e
        return self._core.step(action)

    @property
    def config(self):
        """A copy of the configuration in force: changing it changes nothing here (make a new
        environment with the changed configuration)."""
        return self._core.config


gymnasium.register(id="bait/RepeatedMerge-v0", entry_point="bait.gym:RepeatedMergeEnv")
