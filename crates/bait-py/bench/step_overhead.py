"""Python overhead per ``RepeatedMergeEnv.step`` against the bare Rust step.

Both loops play the same environment (the paper's configuration, seed 0) with the same
fixed action, resetting at the end of each episode: once from Python through
``env.step`` (argument conversion, the info dict, NumPy arrays), once inside Rust with no
Python in the loop (``bait.bench_rust_steps``). Build the package with ``maturin develop
--release`` first; a debug build times the debug Rust code.

    python crates/bait-py/bench/step_overhead.py [--steps N] [--repeats R] [--posterior]
        [--particles N_PHI N_Z]

The filter update dominates the step at the paper's sizes (N_phi = 20, N_z = 50); a small
filter (``--particles 2 2``) leaves the overhead itself visible. The fastest run of each
loop is reported (the least disturbed by other load), and the median.
"""

import argparse
import statistics
import time

import numpy as np

import bait
from bait.cli_args import count
from bait.gym import RepeatedMergeEnv


def python_step_seconds(n, posterior, config):
    env = RepeatedMergeEnv(config, posterior=posterior)
    env.reset(seed=0)
    action = np.array([0.05, 0.5], dtype=np.float32)
    started = time.perf_counter()
    for _ in range(n):
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return (time.perf_counter() - started) / n


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=count, default=3000)
    p.add_argument("--repeats", type=count, default=5)
    p.add_argument("--posterior", action="store_true", help="observations with the posterior")
    p.add_argument("--particles", type=int, nargs=2, metavar=("N_PHI", "N_Z"), help="filter size")
    args = p.parse_args(argv)
    config = bait.Config.default()
    rust, python = [], []
    try:
        if args.particles:
            config.filter.n_phi, config.filter.n_z = args.particles
        for _ in range(args.repeats):
            rust.append(bait.bench_rust_steps(args.steps, config))
            python.append(python_step_seconds(args.steps, args.posterior, config))
    except ValueError as e:
        # A filter size the configuration refuses, or one too large for memory.
        p.error(str(e))
    print(
        f"filter {config.filter.n_phi} x {config.filter.n_z} particles, posterior in obs: {args.posterior}, "
        f"{args.steps} steps per run, {args.repeats} runs"
    )
    print(f"{'':22} {'fastest':>10} {'median':>10}")
    r, py = min(rust), min(python)
    rm, pm = statistics.median(rust), statistics.median(python)
    print(f"{'bare Rust step (us)':22} {r * 1e6:10.1f} {rm * 1e6:10.1f}")
    print(f"{'Python env.step (us)':22} {py * 1e6:10.1f} {pm * 1e6:10.1f}")
    print(f"{'Python overhead (us)':22} {(py - r) * 1e6:10.1f} {(pm - rm) * 1e6:10.1f}")


if __name__ == "__main__":
    main()
