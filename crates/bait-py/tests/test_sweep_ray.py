"""Sweeps from Python: shards run as tasks on a local Ray cluster (`ray.init(num_cpus=2)`),
merged, give the bytes of the whole grid run as one shard; a rerun recomputes nothing."""

import filecmp
import os
import subprocess
import sys
import time

import pytest

import bait

ray = pytest.importorskip("ray") if os.environ.get("BAIT_REQUIRE_RAY") != "1" else __import__("ray")
from bait import sweep_ray  # noqa: E402

GRID = """
[experiment]
trials = 2
episodes = 2
steps = 10
seed = 4
[filter]
n_phi = 6
n_z = 8
[grid]
"human.alpha_phi" = [0.2, 0.3]
"simulated_human.eta" = [2.0, 10.0]
controllers = ["keep-lane", "scripted-merge"]
"""


def deterministic_files(out):
    files = ["sweep.csv", "grid.toml"]
    for point in sorted(os.listdir(os.path.join(out, "points"))):
        for c in ("keep-lane", "scripted-merge"):
            files += [f"points/{point}/{c}/episodes.csv", f"points/{point}/{c}/steps.csv"]
    return files


@pytest.fixture(scope="module")
def cluster():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_four_ray_shards_merge_to_the_bytes_of_one_machine(tmp_path, cluster):
    grid = tmp_path / "grid.toml"
    grid.write_text(GRID)
    whole, on_ray = tmp_path / "whole", tmp_path / "ray"
    assert bait.sweep_units(str(grid)) == 4 * 2 * 2
    report = bait.sweep_shard(str(grid), str(whole))
    assert report == {"units": 16, "finished": 16, "resumed": 0}
    bait.sweep_merge(str(whole))

    reports, table = sweep_ray.run_sweep(str(grid), str(on_ray), shards=4)
    assert [r["units"] for r in reports] == [4, 4, 4, 4]
    assert sum(r["finished"] for r in reports) == 16
    assert table == str(on_ray / "sweep.csv")
    files = deterministic_files(str(whole))
    assert len(files) == 2 + 4 * 2 * 2
    match, mismatch, errors = filecmp.cmpfiles(whole, on_ray, files, shallow=False)
    assert (mismatch, errors) == ([], [])

    # Resumed: nothing is recomputed, and the merge gives the same bytes again.
    os.remove(on_ray / "sweep.csv")
    assert sweep_ray.main([str(grid), "--out", str(on_ray), "--shards", "4"]) == 0
    reports, _ = sweep_ray.run_sweep(str(grid), str(on_ray), shards=4)
    assert sum(r["resumed"] for r in reports) == 16
    assert filecmp.cmp(whole / "sweep.csv", on_ray / "sweep.csv", shallow=False)


def test_a_bad_grid_exits_2(tmp_path):
    grid = tmp_path / "grid.toml"
    grid.write_text(GRID.replace("[0.2, 0.3]", "[0.2, 1.3]"))
    done = subprocess.run(
        [sys.executable, "-m", "bait.sweep_ray", str(grid), "--out", str(tmp_path / "o"), "--num-cpus", "1"],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 2, done.stderr
    assert "human.alpha_phi" in done.stderr


def test_threads_above_the_clusters_cpus_are_refused(tmp_path, cluster):
    """A shard needing more CPUs than the cluster has waited for ever (Ray's autoscaler
    errors) instead of being refused."""
    grid = tmp_path / "grid.toml"
    grid.write_text(GRID)
    with pytest.raises(ValueError, match=r"threads = 3 per shard .* 2 CPUs of the Ray cluster's largest node"):
        sweep_ray.run_sweep(str(grid), str(tmp_path / "o"), threads=3)
    assert not (tmp_path / "o").exists()


def test_a_shards_threads_are_bounded_by_the_largest_node_not_the_whole_cluster(cluster):
    """On two nodes of one CPU each, threads = 2 passed the check against the cluster's 2 CPUs
    and Ray then waited for ever for a node with 2."""
    one_cpu = {"Alive": True, "Resources": {"CPU": 1.0}}
    assert sweep_ray.largest_node_cpus([one_cpu, dict(one_cpu)]) == 1
    dead = {"Alive": False, "Resources": {"CPU": 8.0}}
    assert sweep_ray.largest_node_cpus([one_cpu, dead, {"Alive": True, "Resources": {}}]) == 1
    assert sweep_ray.largest_node_cpus([]) == 0
    assert sweep_ray.largest_node_cpus(ray.nodes()) == 2


def test_without_an_address_a_cluster_of_its_own_is_started_whatever_ray_address_says(tmp_path):
    """With RAY_ADDRESS set, `ray.init(num_cpus=...)` tried to join it and failed."""
    env = dict(os.environ, RAY_ADDRESS="127.0.0.1:1")
    done = sweep_ray_command(tmp_path, "--num-cpus", "1", "--shards", "1", env=env)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "o" / "sweep.csv").exists()


def test_numpy_counts_are_taken_as_ints(tmp_path, cluster):
    """A NumPy integer passed the count checks, then Ray's ``num_cpus`` refused it with a
    TypeError once the cluster had started."""
    np = pytest.importorskip("numpy")
    grid = tmp_path / "grid.toml"
    grid.write_text(GRID)
    reports, _ = sweep_ray.run_sweep(str(grid), str(tmp_path / "o"), shards=np.int64(2), threads=np.int64(1))
    assert [r["units"] for r in reports] == [8, 8]


def sweep_ray_command(tmp_path, *args, env=None):
    grid = tmp_path / "grid.toml"
    grid.write_text(GRID)
    return subprocess.run(
        [sys.executable, "-m", "bait.sweep_ray", str(grid), "--out", str(tmp_path / "o"), *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )


@pytest.mark.parametrize("args", [["--num-cpus", "0"], ["--num-cpus", "-1"], ["--threads", "0"], ["--shards", "x"]])
def test_a_count_below_one_is_an_argument_error(tmp_path, args):
    done = sweep_ray_command(tmp_path, *args)
    assert done.returncode == 2, done.stderr
    assert f"argument {args[0]}: must be a whole number of at least 1" in done.stderr, done.stderr


@pytest.mark.parametrize(
    "kwargs",
    [{"shards": 0}, {"shards": -3}, {"threads": 0}, {"threads": None}, {"threads": -1}, {"num_cpus": 0}, {"shards": 2.5}, {"threads": True}],
)
def test_run_sweep_refuses_a_count_below_one_naming_it_before_ray_starts(tmp_path, kwargs):
    """Once shards=0 ran one shard, threads=0 failed inside a Ray task, threads=None with a
    TypeError."""
    grid = tmp_path / "grid.toml"
    grid.write_text(GRID)
    (name,) = kwargs
    with pytest.raises(ValueError, match=f"{name} must be a whole number of at least 1"):
        sweep_ray.run_sweep(str(grid), str(tmp_path / "o"), **kwargs)
    assert not (tmp_path / "o").exists()


def test_the_command_refuses_more_threads_than_cpus_in_one_line(tmp_path):
    done = sweep_ray_command(tmp_path, "--num-cpus", "1", "--threads", "2")
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr, done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("error: threads = 2 per shard") and "1 CPUs" in last, done.stderr


def test_no_cluster_at_the_address_is_one_line(tmp_path, monkeypatch, capsys):
    """`--address auto` with no cluster running printed Ray's ConnectionError traceback. (Ray's
    "auto" joins any cluster running on the machine, so the test raises the ConnectionError
    Ray raises then, message and all.)"""

    def no_cluster(**kwargs):
        raise ConnectionError(
            "Could not find any running Ray instance. Please specify the one to connect to by setting\n"
            "`--address` flag or `RAY_ADDRESS` environment variable."
        )

    monkeypatch.setattr(ray, "is_initialized", lambda: False)
    monkeypatch.setattr(ray, "init", no_cluster)
    grid = tmp_path / "grid.toml"
    grid.write_text(GRID)
    assert sweep_ray.main([str(grid), "--out", str(tmp_path / "o"), "--address", "auto"]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("error: cannot reach the Ray cluster at auto: Could not find any running Ray"), lines
    assert captured.out == ""


def test_an_address_where_nothing_listens_fails_in_seconds_in_one_line(tmp_path):
    """`--address 127.0.0.1:1` retried for many minutes (Ray's 20 attempts of up to 30 s)."""
    started = time.monotonic()
    done = sweep_ray_command(tmp_path, "--address", "127.0.0.1:1")
    elapsed = time.monotonic() - started
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr, done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("error: cannot reach the Ray cluster at 127.0.0.1:1: "), done.stderr
    assert elapsed < 20, f"{elapsed:.1f} s"
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("kind", ["file", "other grid"])
def test_an_out_that_cannot_hold_the_sweep_is_refused_before_ray_starts(tmp_path, kind):
    """`--out FILE` (or a folder of another grid's sweep) started a local Ray cluster, and
    only its first shard task failed."""
    out = tmp_path / "o"
    if kind == "file":
        out.write_text("not a folder")
    else:
        out.mkdir()
        (out / "grid.toml").write_text(GRID.replace("seed = 4", "seed = 5"))
    done = sweep_ray_command(tmp_path, "--num-cpus", "1")
    assert done.returncode == 2, done.stderr
    last = done.stderr.strip().splitlines()[-1]
    expected = "invalid value for `out`" if kind == "file" else "holds a sweep of a different grid"
    assert last.startswith("error: ") and expected in last, done.stderr
    assert "Ray" not in done.stderr, f"a cluster was started: {done.stderr}"
    if kind == "other grid":
        assert os.listdir(out) == ["grid.toml"]
