"""The library from Python: the filter, the planner, the step API and batch runs, checked
against the records of the batch runner (`bait run`)."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

import bait


def test_run_returns_pandas_ready_columns_and_is_deterministic(small):
    episodes, steps = bait.run("scripted-merge", config=small)
    ep = pd.DataFrame(episodes)
    st = pd.DataFrame(steps)
    assert list(ep.columns[:5]) == ["controller", "trial", "episode", "lane_progress", "merged"]
    assert len(ep) == 2 * 2 and len(st) == 2 * 2 * 20
    assert st["phi_hat"].between(0, 1).all()
    assert st["phi_gt"].notna().all()
    again = pd.DataFrame(bait.run("scripted-merge", config=small)[1])
    pd.testing.assert_frame_equal(st, again)
    other = pd.DataFrame(bait.run("scripted-merge", config=small, seed=4)[1])
    assert not st["human_action"].equals(other["human_action"])
    with pytest.raises(ValueError, match="unknown controller"):
        bait.run("nope", config=small)
    with pytest.raises(ValueError, match="trials must be a whole number from 1 to"):
        bait.run("keep-lane", trials=0, config=small)


def test_a_session_replays_the_batch_runner(small):
    """The step API fed the states and human actions `bait run` recorded plans the same robot
    controls and ends each step with the same posterior."""
    small.experiment.trials = 1
    small.experiment.steps = 8
    _, steps = bait.run("bait-trust", config=small)
    st = pd.DataFrame(steps)
    world = bait.World(small)
    actions = world.human_actions()
    session = bait.Session("bait-trust", small, trial=0)
    for _, rows in st.groupby("episode"):
        state = world.reset()
        control = session.begin_episode(state)
        for row in rows.itertuples():
            assert np.allclose(state, [getattr(row, f) for f in bait.STATE_FIELDS], rtol=0, atol=0)
            assert (control[0], control[1]) == (row.robot_steer, row.robot_accel)
            nxt = world.propagate(state, control, actions[row.human_action])
            report = session.step(nxt, np.int64(row.human_action))
            assert report["human_source"] == "grid"
            assert report["posterior"][0] == row.phi_hat
            assert report["posterior"][6] == row.b_y
            assert set(report["costs"]) >= {"task.lane", "task.collision"}
            state, control = nxt, report["next"]
        assert control is None, "the episode ends at its step count"
        summary = session.end_episode()
        assert summary["steps"] == len(rows)
    with pytest.raises(ValueError, match="no episode"):
        session.step(state, 0)
    session.begin_episode(world.reset())
    with pytest.raises(ValueError, match="non-negative"):
        session.step(world.reset(), -1)
    # True is a Python int, but no action index (it was taken as grid action 1).
    with pytest.raises(ValueError, match="not a bool"):
        session.step(world.reset(), True)
    with pytest.raises(ValueError, match="outside the grid"):
        session.step(world.reset(), 10_000)
    report = session.step(world.propagate(world.reset(), np.zeros(2), actions[2]), None)
    assert report["human_source"] == "inferred" and report["human_action"] == 2
    report = session.step(world.propagate(report["to_state"], report["next"], actions[1]), actions[1] + 0.01)
    assert report["human_source"] == "mapped" and report["human_action"] == 1


def test_run_takes_its_trials_episodes_and_steps(small):
    episodes, steps = map(pd.DataFrame, bait.run("keep-lane", trials=3, episodes=1, steps=5, config=small))
    assert len(episodes) == 3 and len(steps) == 15
    assert sorted(episodes.trial) == [0, 1, 2] and set(episodes.episode) == {0}


def test_the_filter_replays_the_estimates_of_bait_run(small):
    # The filter of trial 0 under a controller, fed the run's transitions, gives the run's
    # estimates exactly (the same random stream; the held action is the previous one).
    small.experiment.trials = 1
    name = "scripted-merge"
    steps = pd.DataFrame(bait.run(name, config=small)[1])
    world = bait.World(small)
    actions = world.human_actions()
    f = bait.Filter(small, seed=small.experiment.seed, trial=0, stream_id=bait.controllers().index(name) + 1)
    for _, rows in steps.groupby("episode"):
        f.begin_episode()
        held = np.zeros(2)
        for row in rows.itertuples():
            s = np.array([getattr(row, k) for k in bait.STATE_FIELDS])
            a = np.array([row.robot_steer, row.robot_accel])
            post = f.update(s, held, a, row.human_action, world.propagate(s, a, actions[row.human_action]))
            assert (post[0], post[1], post[2], post[6]) == (
                row.phi_hat, row.z_hat_progress, row.z_hat_safety, row.b_y), row.step
            held = a


def test_the_filter_hears_a_transition_and_refuses_a_bad_one(small):
    world = bait.World(small)
    f = bait.Filter(small, seed=1)
    prior = f.posterior()
    assert prior.shape == (8,)
    s0 = world.reset()
    robot, human = np.array([0.0, 0.3]), world.human_actions()[3]
    s1 = world.propagate(s0, robot, human)
    post = f.update(s0, np.zeros(2), robot, 3, s1)
    assert post.shape == (8,) and 0 < post[0] < 1
    assert not np.array_equal(post, prior)
    w = f.phi_weights()
    assert w.shape == f.phi_particles().shape == (small.filter.n_phi,)
    assert abs(w.sum() - 1) < 1e-9
    # The last entry is the phi layer's variance around phi-hat.
    spread = np.sum(w * (f.phi_particles() - post[0]) ** 2)
    assert post[7] > 0 and abs(post[7] - spread) < 1e-12
    with pytest.raises(ValueError, match="outside the grid"):
        f.update(s0, np.zeros(2), robot, 999, s1)
    bad = s1.copy()
    bad[0] = np.nan
    with pytest.raises(ValueError):
        f.update(s0, np.zeros(2), robot, 3, bad)
    with pytest.raises(ValueError, match="8 numbers"):
        f.update(s0[:5], np.zeros(2), robot, 3, s1)
    with pytest.raises(ValueError, match="human_action .*not a bool"):
        f.update(s0, np.zeros(2), robot, True, s1)
    assert np.array_equal(f.posterior(), post), "a refused update changes nothing"


def test_the_planner_plans_from_a_posterior(small):
    world = bait.World(small)
    state = world.reset()
    prior = bait.Filter(small).posterior()
    planner = bait.Planner("bait-trust", small)
    plan = planner.plan(state, prior, step=0)
    bounds = np.array([small.world.robot.steer_max, small.world.robot.accel_max])
    assert plan["control"].shape == (2,) and np.all(np.abs(plan["control"]) <= bounds)
    assert plan["plan"].shape == (small.planner.horizon, 2)
    assert "task.lane" in plan["costs"] and plan["beta"] is not None
    sure = prior.copy()
    sure[0] = 0.99
    other = bait.Planner("bait-trust", small).plan(state, sure, step=0)
    assert not np.array_equal(other["plan"], plan["plan"]), "the posterior steers the plan"
    nan = prior.copy()
    nan[0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        planner.plan(state, nan)
    assert bait.Planner("keep-lane", small).plan(state, prior)["costs"] is None
    # A finite state beyond any session's range gave NaN and infinite costs.
    for far in [[1e308] * 8, [*state[:2], 1e300, *state[3:]]]:
        with pytest.raises(ValueError, match="state must be finite and in range"):
            planner.plan(np.array(far), prior)
        with pytest.raises(ValueError, match="state must be finite and in range"):
            world.propagate(np.array(far), [0.0, 0.0], [0.0, 0.0])


@pytest.mark.parametrize(
    "robot_prev, posterior, match",
    [
        ([np.nan, np.nan], {}, "robot_prev must be finite"),
        ([np.inf, -np.inf], {}, "robot_prev must be finite"),
        (None, {0: 5.0}, "posterior: phi must be from 0 to 1"),
        (None, {0: -0.1}, "posterior: phi must be from 0 to 1"),
        (None, {6: 1.5}, "posterior: b_y must be from 0 to 1"),
        (None, {7: -1.0}, "posterior: phi_var must be from 0 to 0.25"),
        (None, {7: 0.3}, "posterior: phi_var must be from 0 to 0.25"),
        (None, {3: np.inf}, "posterior must be finite"),
    ],
)
def test_the_planner_refuses_a_previous_control_or_posterior_no_filter_gives(small, robot_prev, posterior, match):
    """A non-finite robot_prev and a posterior out of its range were planned from without
    complaint (a non-finite state or posterior was already refused)."""
    state = bait.World(small).reset()
    post = bait.Filter(small).posterior()
    for i, v in posterior.items():
        post[i] = v
    with pytest.raises(ValueError, match=match):
        bait.Planner("bait-trust", small).plan(state, post, robot_prev=robot_prev)


def test_a_run_too_large_for_memory_is_refused_as_bait_run_refuses_it():
    # No records check: 10**11 steps allocated until the machine ran out of memory.
    if not os.path.exists("/proc/meminfo"):
        pytest.skip("no /proc/meminfo: the memory check cannot run")
    # 30 trials of 20 episodes of the most steps an episode may have: beyond memory.
    with pytest.raises(ValueError, match=r"invalid value for `experiment\.steps`: the run would need .*[GT]iB"):
        bait.run("keep-lane", trials=30, episodes=20, steps=10**6)
    # Beyond that, the configuration refuses the count itself.
    with pytest.raises(ValueError, match=r"experiment\.steps.*must be in 1\.\.=1000000"):
        bait.run("keep-lane", trials=1, episodes=1, steps=5 * 10**8)


def assert_stopped_by_sigint(proc, what):
    """`proc` printed `started` and runs `what`: one SIGINT a second later ends it with
    KeyboardInterrupt within 30 s, before it printed `finished`."""
    assert proc.stdout.readline() == "started\n"
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    try:
        out, err = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        pytest.fail(f"{what} went on 30 s after SIGINT")
    assert proc.returncode != 0 and "KeyboardInterrupt" in err, err
    assert "finished" not in out


def test_ctrl_c_interrupts_a_run():
    """SIGINT during `bait.run` raises KeyboardInterrupt within a trial's time (the run could
    not be interrupted: this one takes minutes)."""
    code = (
        "import bait\n"
        "cfg = bait.Config.default()\n"
        "cfg.filter.n_phi = 4\n"
        "cfg.filter.n_z = 4\n"
        "print('started', flush=True)\n"
        "bait.run('bait-adapt', trials=4000, episodes=5, steps=75, config=cfg)\n"
        "print('finished', flush=True)\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert_stopped_by_sigint(proc, "bait.run")


def test_ctrl_c_interrupts_the_rust_step_benchmark():
    """SIGINT during `bait.bench_rust_steps` raises KeyboardInterrupt (it was heard only once
    all the steps were done: half a minute for three million)."""
    code = (
        "import bait\n"
        "print('started', flush=True)\n"
        "bait.bench_rust_steps(100_000_000)\n"
        "print('finished', flush=True)\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert_stopped_by_sigint(proc, "bait.bench_rust_steps")


@pytest.mark.parametrize("threads", [0, 1025, 10**6, 2**70, -1, True, 1.5, "2"])
def test_threads_are_bounded_as_the_cli_bounds_them(tmp_path, threads):
    """`threads` from 1 to 1024 as `bait sweep --threads` (10**6 spawned thousands of
    threads; only 0 was refused)."""
    missing = str(tmp_path / "missing.toml")
    with pytest.raises(ValueError, match="threads must be a whole number from 1 to 1024"):
        bait.sweep_shard(missing, str(tmp_path / "out"), 0, 1, threads)
    with pytest.raises(ValueError, match="threads must be a whole number from 1 to 1024"):
        bait.sweep_merge(str(tmp_path / "out"), threads)
    # The bound itself is accepted: the next error is the missing grid's.
    with pytest.raises(ValueError, match="missing.toml"):
        bait.sweep_shard(missing, str(tmp_path / "out"), 0, 1, 1024)


def whole_number_arguments(small):
    """Every whole-number argument of the package, as (name, call with a value for it)."""
    world, prior = bait.World(small), bait.Filter(small).posterior()
    planner = bait.Planner("keep-lane", small)
    return [
        ("trials", lambda v: bait.run("keep-lane", trials=v, config=small)),
        ("episodes", lambda v: bait.run("keep-lane", episodes=v, config=small)),
        ("steps", lambda v: bait.run("keep-lane", steps=v, config=small)),
        ("seed", lambda v: bait.run("keep-lane", seed=v, config=small)),
        ("seed", lambda v: bait.Filter(small, seed=v)),
        ("trial", lambda v: bait.Filter(small, trial=v)),
        ("stream_id", lambda v: bait.Filter(small, stream_id=v)),
        ("trial", lambda v: bait.Planner("keep-lane", small, trial=v)),
        ("step", lambda v: planner.plan(world.reset(), prior, step=v)),
        ("episode", lambda v: planner.plan(world.reset(), prior, episode=v)),
        ("trial", lambda v: bait.Session("keep-lane", small, trial=v)),
        ("index", lambda v: bait.sweep_shard("missing.toml", "out", index=v)),
        ("count", lambda v: bait.sweep_shard("missing.toml", "out", count=v)),
        ("n", lambda v: bait.bench_rust_steps(v, small)),
        ("seed", lambda v: bait.bench_rust_steps(1, small, v)),
        ("seed", lambda v: bait.MergeEnvCore(small).reset(v)),
    ]


@pytest.mark.parametrize("value", [-1, -(2**70), 2**70, True, 1.5, "2"])
def test_a_negative_or_other_bad_count_names_its_argument(small, value):
    """A negative count (and the other whole-number arguments) raised pyo3's OverflowError,
    naming neither the argument nor what it takes."""
    for name, call in whole_number_arguments(small):
        with pytest.raises(ValueError, match=rf"^{name} must be a whole number from \d+ to \d+, got "):
            call(value)


def test_steps_without_a_planner_are_nan_as_read_csv_reads_them(small, tmp_path):
    """`pandas.DataFrame(steps)` of a controller without a planner held None where
    `pandas.read_csv` of its steps.csv (here a one-point sweep's, seeded as `bait run`) gives
    NaN."""
    grid = tmp_path / "grid.toml"
    grid.write_text(small.to_toml() + '[grid]\n"experiment.seed" = [3]\ncontrollers = ["keep-lane"]\n')
    bait.sweep_shard(str(grid), str(tmp_path / "out"))
    bait.sweep_merge(str(tmp_path / "out"))
    from_csv = pd.read_csv(tmp_path / "out" / "points" / "0000" / "steps.csv")
    from_run = pd.DataFrame(bait.run("keep-lane", config=small)[1])
    assert from_run["beta"].isna().all() and from_run["beta"].dtype == np.float64
    # `costs` is text, empty without a planner ("" here; read_csv reads any empty cell as NaN).
    assert (from_run["costs"] == "").all()
    pd.testing.assert_frame_equal(from_run.drop(columns="costs"), from_csv.drop(columns="costs"))


def test_ctrl_c_interrupts_a_sweep_shard(tmp_path):
    """SIGINT during `bait.sweep_shard` raises KeyboardInterrupt within a unit's time (the
    shard could not be interrupted: this one takes minutes)."""
    grid = tmp_path / "grid.toml"
    grid.write_text(
        "[experiment]\ntrials = 4000\nepisodes = 5\nsteps = 75\n[filter]\nn_phi = 4\nn_z = 4\n"
        '[grid]\n"simulated_human.eta" = [10.0]\ncontrollers = ["bait-adapt"]\n'
    )
    code = (
        "import sys, bait\n"
        "print('started', flush=True)\n"
        "bait.sweep_shard(sys.argv[1], sys.argv[2])\n"
        "print('finished', flush=True)\n"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code, str(grid), str(tmp_path / "out")],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert_stopped_by_sigint(proc, "bait.sweep_shard")


def test_the_env_the_session_and_the_planner_work_from_another_thread(small):
    """Each once panicked ("unsendable, but sent to another thread") when used on a thread
    other than the one that made it, and leaked when dropped there."""
    import concurrent.futures
    import gc

    from bait.gym import RepeatedMergeEnv

    world = bait.World(small)
    state = world.reset()
    prior = bait.Filter(small).posterior()
    env = RepeatedMergeEnv(small)
    env.reset(seed=0)
    session = bait.Session("bait-trust", small, trial=0)
    planner = bait.Planner("bait-trust", small)
    with concurrent.futures.ThreadPoolExecutor(1) as pool:
        stepped = pool.submit(env.step, np.zeros(2)).result()
        control = pool.submit(session.begin_episode, state).result()
        plan = pool.submit(planner.plan, state, prior, step=0).result()
        made = pool.submit(lambda: bait.Planner("bait-trust", small)).result()
    assert env.observation_space.contains(stepped[0])
    assert control.shape == (2,)
    # Made on the pool's thread, used and dropped on this one; the same plan.
    assert np.array_equal(made.plan(state, prior, step=0)["plan"], plan["plan"])
    del env, session, planner, made
    gc.collect()


def test_the_sweep_functions_take_paths_and_name_their_own_arguments(small, tmp_path):
    """They took only `str` (a pathlib.Path was a TypeError) and named the command line's
    `--shard`, `--out` and `DIR`."""
    grid = tmp_path / "grid.toml"
    grid.write_text(small.to_toml() + '[grid]\n"experiment.seed" = [3]\ncontrollers = ["keep-lane"]\n')
    assert bait.sweep_units(grid) == small.experiment.trials
    with pytest.raises(ValueError, match="index must be below count.*index 2, count 2"):
        bait.sweep_shard(grid, tmp_path / "out", index=2, count=2)
    with pytest.raises(ValueError, match="invalid value for `out`"):
        bait.sweep_shard(grid, grid)
    with pytest.raises(ValueError, match="invalid value for `out`"):
        bait.sweep_merge(tmp_path / "missing")
    report = bait.sweep_shard(grid, tmp_path / "out")
    assert report["finished"] == report["units"]
    assert bait.sweep_merge(tmp_path / "out").endswith("sweep.csv")
