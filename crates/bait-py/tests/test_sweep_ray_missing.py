"""`python -m bait.sweep_ray` on a machine without Ray: one line saying so, exit status 2.

Runs without Ray installed (and with it: a `ray` package placed first on the path hides the
real one), so it is not part of `test_sweep_ray.py`, which needs Ray."""

import os
import subprocess
import sys


def test_without_ray_the_command_says_so_in_one_line_and_exits_2(tmp_path):
    hidden = tmp_path / "no-ray" / "ray"
    hidden.mkdir(parents=True)
    (hidden / "__init__.py").write_text(
        'raise ModuleNotFoundError("No module named \'ray\'", name="ray")\n'
    )
    grid = tmp_path / "grid.toml"
    grid.write_text('[experiment]\ntrials = 1\n[grid]\n"human.alpha_phi" = [0.2]\n')
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(hidden.parent), env.get("PYTHONPATH")]))
    done = subprocess.run(
        [sys.executable, "-m", "bait.sweep_ray", str(grid), "--out", str(tmp_path / "out")],
        capture_output=True,
        text=True,
        env=env,
    )
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert "needs Ray" in lines[0] and "pip install ray" in lines[0], lines[0]
    assert done.stdout == ""
    assert not (tmp_path / "out").exists()
