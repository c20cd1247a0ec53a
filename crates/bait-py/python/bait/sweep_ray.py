"""Parameter sweeps on a Ray cluster: ``python -m bait.sweep_ray GRID.toml --out DIR``.

Cuts the grid's work units into shards (``--shards``, default: one per CPU of the cluster),
runs each shard as a Ray task (``bait.sweep_shard``, the code of ``bait sweep --shard
K/N``), then merges them (``bait sweep merge``). A rerun resumes: units that any earlier run
finished are loaded, not recomputed. ``--address`` joins a running cluster (``auto`` or
``ray://host:port``); without it a local cluster is started with ``--num-cpus`` CPUs.
Without Ray (``pip install ray``), with no cluster at ``--address``, or with ``--threads``
above the cluster's CPUs (no shard could ever be scheduled), the command says so in one line
and exits with status 2.
"""

import argparse
import os
import sys

import bait
from bait.cli_args import count


def run_sweep(grid, out, shards=None, address=None, num_cpus=None, threads=1):
    """Run the sweep of ``grid`` into ``out`` on Ray and merge it; returns the per-shard
    reports and the path of the tidy table.

    Raises ValueError for a bad grid, or when a shard's ``threads`` are more than the
    cluster's CPUs (Ray would wait for ever for a node that can take it), and Ray's
    ConnectionError when no cluster runs at ``address``."""
    import ray

    grid = os.path.abspath(grid)
    out = os.path.abspath(out)
    units = bait.sweep_units(grid)  # checks the grid before a cluster is started
    if not ray.is_initialized():
        if address:
            ray.init(address=address)
        else:
            ray.init(num_cpus=num_cpus, include_dashboard=False)
    cpus = ray.cluster_resources().get("CPU", 0)
    if threads > cpus:
        raise ValueError(
            f"threads = {threads} per shard (--threads) is more than the {cpus:g} CPUs of the Ray "
            "cluster: no shard could be scheduled"
        )
    if shards is None:
        shards = max(1, int(ray.cluster_resources().get("CPU", 1)))
    shards = max(1, min(shards, units))

    @ray.remote(num_cpus=threads)
    def shard(index):
        return index, bait.sweep_shard(grid, out, index, shards, threads)

    reports = dict(ray.get([shard.remote(k) for k in range(shards)]))
    table = bait.sweep_merge(out)
    return [reports[k] for k in range(shards)], table


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m bait.sweep_ray", description=__doc__.split("\n\n")[0])
    p.add_argument("grid", help="grid file: a config file plus a [grid] table")
    p.add_argument("--out", required=True, help="output folder (an interrupted sweep in it is resumed)")
    p.add_argument("--shards", type=count, help="number of shards (default: the cluster's CPUs)")
    p.add_argument("--address", help="address of a running Ray cluster (default: start a local one)")
    p.add_argument("--num-cpus", type=count, help="CPUs of the local cluster (default: all)")
    p.add_argument("--threads", type=count, default=1, help="worker threads (and Ray CPUs) per shard")
    args = p.parse_args(argv)
    try:
        import ray  # noqa: F401  (run_sweep imports it again; here a missing Ray is one line)
    except ImportError as e:
        print(
            f"error: python -m bait.sweep_ray needs Ray, which cannot be imported ({e}): pip install ray",
            file=sys.stderr,
        )
        return 2
    try:
        reports, table = run_sweep(args.grid, args.out, args.shards, args.address, args.num_cpus, args.threads)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except ConnectionError as e:
        # Ray found no cluster at --address (its message may span lines).
        print(f"error: cannot reach the Ray cluster at {args.address}: {' '.join(str(e).split())}", file=sys.stderr)
        return 2
    for k, r in enumerate(reports):
        print(f"shard {k}/{len(reports)}: {r['units']} work units ({r['finished']} run, {r['resumed']} already done)")
    print(f"wrote {table}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
