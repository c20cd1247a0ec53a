"""Parameter sweeps on a Ray cluster: ``python -m bait.sweep_ray GRID.toml --out DIR``.

Cuts the grid's work units into shards (``--shards``, default: one per CPU of the cluster),
runs each shard as a Ray task (``bait.sweep_shard``, the code of ``bait sweep --shard
K/N``), then merges them (``bait sweep merge``). A rerun resumes: units that any earlier run
finished are loaded, not recomputed. ``--address`` joins a running cluster (``auto`` or
``ray://host:port``); without it a local cluster of its own is started with ``--num-cpus``
CPUs (whatever ``RAY_ADDRESS`` says). Without Ray (``pip install ray``), with no cluster at
``--address`` (found out in about 5 s: :data:`CONNECT_SETTINGS`), or with ``--threads`` above
the CPUs of the cluster's largest node (no shard could ever be scheduled), the command says so in one line and exits with status 2.
"""

import argparse
import numbers
import operator
import os
import sys

import bait
from bait.cli_args import count

#: Ray's settings (environment variables) for joining a running cluster at an address, so that
#: an address where none runs fails in about 5 s, not after Ray's 20 attempts of up to 30 s
#: each (it seemed to retry without end): one attempt (``RAY_gcs_server_port_wait_time_s``,
#: default 20) waiting 2 s for the cluster's GCS (``RAY_py_gcs_connect_timeout_s``, default 30)
#: over a channel given 1 s to connect (``RAY_gcs_rpc_server_connect_timeout_s``, default 5).
#: A running cluster answers in milliseconds; a value already in the environment wins. Ray
#: reads the last two when it is imported: see :func:`bound_connect`.
CONNECT_SETTINGS = {
    "RAY_gcs_server_port_wait_time_s": "1",
    "RAY_py_gcs_connect_timeout_s": "2",
    "RAY_gcs_rpc_server_connect_timeout_s": "1",
}


def bound_connect():
    """Put :data:`CONNECT_SETTINGS` in the environment where it has none of its own; call it
    before Ray is first imported in the process, or only the attempts are bounded."""
    for name, value in CONNECT_SETTINGS.items():
        os.environ.setdefault(name, value)


def _check_count(name, value, optional):
    """``value`` as a Python int, or ValueError naming ``name`` unless it is a whole number of
    at least 1 (or None, when ``optional``); a bool is no number. A NumPy integer becomes an
    int, which Ray's ``num_cpus`` requires."""
    if value is None and optional:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise ValueError(f"{name} must be a whole number of at least 1, got {value!r}")
    return operator.index(value)


def largest_node_cpus(nodes):
    """The most CPUs one live node of a Ray cluster has (``ray.nodes()``), 0 for none."""
    return max(
        (n.get("Resources", {}).get("CPU", 0) for n in nodes if n.get("Alive")),
        default=0,
    )


def run_sweep(grid, out, shards=None, address=None, num_cpus=None, threads=1):
    """Run the sweep of ``grid`` into ``out`` on Ray and merge it; returns the per-shard
    reports and the path of the tidy table.

    Raises ValueError for a bad grid, or when a shard's ``threads`` are more than the CPUs of
    the cluster's largest node (Ray would wait for ever for a node that can take it), and Ray's
    ConnectionError when no cluster runs at ``address`` (within about 5 s if Ray is first
    imported here: :func:`bound_connect`). ``shards`` and ``num_cpus`` (None: the cluster's)
    and ``threads`` must be whole numbers of at least 1, else ValueError naming them, before
    any cluster is started."""
    shards = _check_count("shards", shards, True)
    num_cpus = _check_count("num_cpus", num_cpus, True)
    threads = _check_count("threads", threads, False)
    if address:
        bound_connect()
    import ray

    grid = os.path.abspath(grid)
    out = os.path.abspath(out)
    units = bait.sweep_units(grid, out)  # checks the grid and `out` before a cluster is started
    if not ray.is_initialized():
        if address:
            ray.init(address=address)
        else:
            # "local": a cluster of its own, whatever RAY_ADDRESS or a cluster left on the
            # machine (/tmp/ray/ray_current_cluster) name.
            ray.init(address="local", num_cpus=num_cpus, include_dashboard=False)
    # A shard's threads run on one node: the largest node's CPUs bound them, not the cluster's.
    cpus = largest_node_cpus(ray.nodes())
    if threads > cpus:
        raise ValueError(
            f"threads = {threads} per shard (--threads) is more than the {cpus:g} CPUs of the Ray "
            "cluster's largest node: no shard could be scheduled"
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
    if args.address:
        bound_connect()  # before Ray is imported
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
