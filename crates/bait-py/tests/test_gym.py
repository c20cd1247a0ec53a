"""bait.gym.RepeatedMergeEnv: the Gymnasium contract, repeated interaction with one human,
rewards and termination, and the trajectory of `bait run` for the same seed and actions."""

import gymnasium
import numpy as np
import pandas as pd
import pytest
from gymnasium.utils.env_checker import check_env

import bait
from bait.gym import RepeatedMergeEnv


@pytest.mark.parametrize("posterior", [False, True])
def test_check_env_passes(small, posterior):
    check_env(RepeatedMergeEnv(small, posterior=posterior), skip_render_check=True)
    env = gymnasium.make("bait/RepeatedMerge-v0", config=small, posterior=posterior)
    check_env(env.unwrapped, skip_render_check=True)
    assert env.observation_space.shape == ((16,) if posterior else (8,))


@pytest.mark.parametrize("steps", [20, 40])
def test_the_same_seed_and_actions_give_the_trajectory_of_bait_run(small, steps):
    # 40 steps: the scripted robot merges, so the merge flag is checked where it turns.
    small.experiment.steps = steps
    episodes, steps = bait.run("scripted-merge", config=small)
    st, ep = pd.DataFrame(steps), pd.DataFrame(episodes)
    world = bait.World(small)
    env = RepeatedMergeEnv(small, posterior=True, streams="scripted-merge")
    obs, info = env.reset(seed=small.experiment.seed)
    for trial, by_trial in st.groupby("trial"):
        if trial > 0:
            obs, info = env.reset(options={"new_subject": True})
        assert info["subject"] == trial
        for episode, rows in by_trial.groupby("episode"):
            if episode > 0:
                obs, info = env.reset()
            assert (info["subject"], info["episode"]) == (trial, episode)
            progress = 0.0
            for row in rows.itertuples():
                assert list(obs[:8]) == [getattr(row, f) for f in bait.STATE_FIELDS]
                obs, reward, terminated, truncated, info = env.step([row.robot_steer, row.robot_accel])
                assert info["human_action"] == row.human_action
                assert (obs[8], obs[9], obs[10], obs[14]) == (
                    row.phi_hat, row.z_hat_progress, row.z_hat_safety, row.b_y)
                assert info["merged"] == world.merged(obs[:8])
                # The terminal lane cost is charged on the episode's last step only.
                assert (info["costs"]["task.lane_terminal"] > 0) == truncated
                progress += info["lane_progress"]
            assert truncated and not terminated
            record = ep[(ep.trial == trial) & (ep.episode == episode)].iloc[0]
            assert progress == pytest.approx(record.lane_progress, abs=1e-9)
            assert info["merged"] == record.merged
    if steps == 40:
        assert ep.merged.any(), "no episode merged: the merge flag was not tested"


def test_an_unseeded_first_reset_draws_a_seed_that_reproduces_the_run(small):
    """Every copy of the environment once started from the configuration's fixed seed, so the
    copies of a vector environment simulated one human with one noise."""

    def run(env, **reset):
        obs, info = env.reset(**reset)
        seen = [obs.copy()]
        for _ in range(small.experiment.steps):
            obs, *_ = env.step(np.array([0.0, 0.2], dtype=np.float32))
            seen.append(obs.copy())
        return np.array(seen), info["seed"]

    a, seed_a = run(RepeatedMergeEnv(small, posterior=True))
    b, seed_b = run(RepeatedMergeEnv(small, posterior=True))
    assert seed_a != seed_b and seed_a != small.experiment.seed
    assert not np.array_equal(a, b), "two unseeded copies met the same human"
    again, seed = run(RepeatedMergeEnv(small, posterior=True), seed=seed_a)
    assert seed == seed_a and np.array_equal(again, a), "info['seed'] reproduces the run"
    env = RepeatedMergeEnv(small, posterior=True)
    env.reset(seed=3)
    assert env.reset()[1]["seed"] == 3, "a later unseeded reset keeps the seed"
    vec = gymnasium.vector.SyncVectorEnv([lambda: RepeatedMergeEnv(small)] * 2)
    obs, _ = vec.reset()
    for _ in range(small.experiment.steps - 1):
        obs, *_ = vec.step(np.zeros((2, 2), dtype=np.float32))
    assert not np.array_equal(obs[0], obs[1]), "the copies of a vector environment differ"


def test_reset_keeps_the_human_and_new_subject_draws_another(small):
    env = RepeatedMergeEnv(small, posterior=True)
    obs, info = env.reset(seed=5)
    prior = obs[8:].copy()
    for _ in range(small.experiment.steps):
        obs, *_ , info = env.step(np.array([0.0, 0.2], dtype=np.float32))
    end = obs[8:].copy()
    assert not np.array_equal(end, prior)
    obs, info = env.reset()
    assert (info["subject"], info["episode"]) == (0, 1)
    assert np.array_equal(obs[8:], end), "the belief carries over to the next episode"
    assert np.array_equal(obs[:8], bait.World(small).reset()), "the physical state resets"
    obs, info = env.reset(options={"new_subject": True})
    assert (info["subject"], info["episode"]) == (1, 0)
    fresh = RepeatedMergeEnv(small, posterior=True)
    fresh.reset(seed=5)
    obs2, _ = fresh.reset(options={"new_subject": True})
    assert np.array_equal(obs, obs2)
    assert not np.array_equal(obs[8:], end)
    obs3, info = env.reset(seed=5)
    assert info["subject"] == 0 and np.array_equal(obs3[8:], prior), "a seed starts again"


def test_reward_is_minus_the_named_task_costs_and_truncation_at_the_step_limit(small):
    env = RepeatedMergeEnv(small)
    env.reset(seed=0)
    for t in range(small.experiment.steps):
        obs, reward, terminated, truncated, info = env.step(np.array([0.05, 9.0], dtype=np.float32))
        assert reward == -sum(info["costs"].values()) == -info["task_cost"]
        assert set(info["costs"]) == set(env.cost_names)
        assert {"lane_progress", "merged", "collision"} <= set(info)
        assert info["robot_action"][1] == small.world.robot.accel_max, "clipped to the bound"
        assert truncated == (t == small.experiment.steps - 1) and not terminated
    with pytest.raises(ValueError, match="reset"):
        env.step(np.zeros(2, dtype=np.float32))


def test_a_collision_terminates(small):
    small.experiment.steps = 40
    env = RepeatedMergeEnv(small)
    env.reset(seed=0)
    for _ in range(40):
        obs, reward, terminated, truncated, info = env.step(np.array([-0.5, -0.5], dtype=np.float32))
        assert terminated == info["collision"]
        if terminated:
            break
    assert terminated and not truncated
    assert info["costs"]["task.collision"] > 0


@pytest.mark.parametrize("value", ["no", 0, 1, None])
def test_new_subject_must_be_a_bool(small, value):
    """`options={"new_subject": "no"}` met a new subject (bool("no") is True)."""
    env = RepeatedMergeEnv(small)
    env.reset(seed=1)
    with pytest.raises(ValueError, match=r"options\['new_subject'\] must be a bool"):
        env.reset(options={"new_subject": value})
    _, info = env.reset(options={"new_subject": np.True_})
    assert info["subject"] == 1
    _, info = env.reset(options={"new_subject": False})
    assert info["subject"] == 1


@pytest.mark.parametrize("options, match", [({"new_subjet": True}, "unknown option"), ([1], "must be a dict")])
def test_an_unknown_or_malformed_option_is_refused(small, options, match):
    """A misspelt option met the same human without a word; a list raised AttributeError."""
    env = RepeatedMergeEnv(small)
    with pytest.raises(ValueError, match=match):
        env.reset(seed=0, options=options)


@pytest.mark.parametrize(
    "action, match",
    [
        ([None, None], r"must be finite, got \[NaN, NaN\]"),
        ([float("inf"), 0.0], "must be finite"),
        ("ab", "must be two numbers, got 'ab'"),
        ({"steer": 1}, "must be two numbers"),
        ([1.0], "must have 2 numbers"),
        ([[1.0, 2.0]], "must be a sequence of 2 numbers"),
    ],
)
def test_a_bad_action_is_a_value_error_naming_the_action(small, action, match):
    env = RepeatedMergeEnv(small)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"the action \[steer, accel\]") as raised:
        env.step(action)
    assert raised.match(match)
    # The environment goes on.
    env.step([0.0, 0.0])


@pytest.mark.parametrize("seed", [2**63, -1, True, 1.5])
def test_a_bad_seed_is_refused_before_anything_is_reseeded(small, seed):
    env = RepeatedMergeEnv(small)
    env.reset(seed=3)
    before = env.np_random.bit_generator.state
    with pytest.raises(ValueError, match="seed must be a whole number from 0 to 9223372036854775807"):
        env.reset(seed=seed)
    assert env.np_random.bit_generator.state == before


def test_an_unknown_streams_controller_names_the_argument(small):
    with pytest.raises(ValueError, match="unknown controller for `streams` `nope`"):
        RepeatedMergeEnv(small, streams="nope")


def test_gymnasium_make_passes_render_mode():
    """`gymnasium.make(..., render_mode=...)` was a TypeError; None is taken, any mode refused."""
    env = gymnasium.make("bait/RepeatedMerge-v0", render_mode=None)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="render_mode"):
        gymnasium.make("bait/RepeatedMerge-v0", render_mode="rgb_array")


def test_a_planner_too_large_for_memory_refuses_a_planner_but_not_the_environment(small):
    """The environment's robot is the agent: it holds no planner, yet a planner's sample count
    too large for memory refused it."""
    small.planner.samples = 10**10
    with pytest.raises(ValueError, match="planner.samples"):
        bait.Planner("bait-adapt", small)
    env = RepeatedMergeEnv(small)
    env.reset(seed=0)
    env.step([0.0, 0.0])
