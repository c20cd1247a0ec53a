#!/usr/bin/env python3
"""Where a BAIT step's time goes: classifies the samples of a `perf record --call-graph dwarf`
profile of `bait run` / `bait reproduce` into the columns of the performance note.

Usage:
    perf record -F 2000 --call-graph dwarf,16384 -o prof.data -- \
        target/release/bait run --controller bait-adapt --trials 1 --episodes 6 --threads 1 --out /tmp/p
    perf script -i prof.data -F comm,ip,sym,srcline --inline | scripts/profile_table.py

Each sample is read leaf first (inlined frames included). Its *phase* is the outermost frame
that names one (filter update, planner, trajectory predictor, simulated human; a filter frame
is also one in `filter/hierarchical.rs` or `filter/likelihood.rs` source, because perf, which
lists the inlined frames of an address first, often names the generic update (its own frame)
`update<…>` without its type, and the pipelined likelihood runs in `rayon::join` jobs; a planner frame is also one in the rollouts'
or the surrogate's source, because perf's unwinding can stop in the rollouts' `pulp`
dispatch frame before it reaches the planner's); its *kind* is the innermost frame that
names one:

- features: `human/features.rs`, the feature-side collision test;
- boltzmann: `human/policy.rs` and the filter's window likelihood (`filter/likelihood.rs`,
  `log_prob_*`, `window_log_likelihoods`), their `exp`/`ln`;
- physics: `sim/vehicle.rs`, `World::propagate`;
- costs: `plan::cost` (task terms, belief costs, CVaR gate) and what they call; a cost sample
  counts for the planner even when its stack does not reach the planner's frames (the scores
  run in a rayon job);
- weights+resampling: `filter/weights.rs`, `filter/resample.rs`, the filter's predict step
  (Beta kernel, OU noise) and its moments in the planner's surrogate (`filter/moments.rs`),
  Liu-West, MPPI weights and sampling noise;
- bookkeeping: everything else (runner, records, formatting, allocation, I/O).
"""

import collections
import sys

PHASES = [
    ("filter", ("HierarchicalFilter::update", "hierarchical.rs", "likelihood.rs")),
    ("plan", ("Controller>::act", "Mppi::", "Planner::", "control::bait::", "control::stackelberg::",
              "plan::cost::", "rollout.rs", "surrogate.rs", "mppi.rs")),
    ("predictor", ("TrajectoryPredictor::predict",)),
    ("human-sim", ("SimulatedAgent", "SimulatedHuman")),
]

KINDS = [
    ("boltzmann", ("policy.rs", "likelihood.rs", "log_prob_buffered", "window_log_likelihoods", "log_likelihood",
                   "boltzmann")),
    ("features", ("features.rs", "collision.rs", "feature_")),
    ("physics", ("vehicle.rs", "World::propagate", "world.rs")),
    ("costs", ("plan::cost::",)),
    ("weights+resampling", ("weights.rs", "resample.rs", "latent.rs", "moments.rs", "liu_west", "resample_z", "reweight_z",
                            "HierarchicalFilter::predict", "mppi_weights", "Mppi::sample", "Mppi::update",
                            "rand", "Beta", "StandardNormal")),
]


def frames(lines):
    """(symbol, srcline) pairs, leaf first."""
    out = []
    i = 1
    while i < len(lines):
        sym = lines[i].strip().split(None, 1)
        sym = sym[1] if len(sym) > 1 else ""
        src = lines[i + 1].strip() if i + 1 < len(lines) else ""
        out.append((sym, src))
        i += 2
    return out


# The branch-free exp/ln live in policy.rs but serve every caller: their samples go to the
# caller's kind.
SHARED = ("exp_branchless", "ln_branchless")


def classify(fr):
    phase = "bookkeeping"
    for sym, src in reversed(fr):
        hit = next((p for p, keys in PHASES if any(k in sym or k in src for k in keys)), None)
        if hit:
            phase = hit
            break
    kind = "bookkeeping"
    if any("Objective::score" in sym for sym, _ in fr):
        kind = "costs"
    for sym, src in fr:
        if kind == "costs":
            break
        if any(k in sym for k in SHARED):
            continue
        hit = next((k for k, keys in KINDS if any(x in sym or x in src for x in keys)), None)
        if hit:
            kind = hit
            break
    if phase in ("predictor", "human-sim", "bookkeeping"):
        kind = "bookkeeping" if phase == "bookkeeping" else kind
    return phase, kind


def main():
    text = sys.stdin.read()
    counts = collections.Counter()
    # The leaf source files of the samples no phase claimed, to show on stderr what a pattern
    # that no longer matches lets fall into bookkeeping.
    unclaimed = collections.Counter()
    total = 0
    for block in text.split("\n\n"):
        lines = [l for l in block.splitlines() if l.strip()]
        if not lines or not lines[0].startswith("bait"):
            continue
        fr = frames(lines)
        phase, kind = classify(fr)
        counts[(phase, kind)] += 1
        if phase == "bookkeeping":
            files = [src.split(":")[0] for _, src in fr if src and not src.startswith("[")]
            unclaimed[files[0] if files else "?"] += 1
        total += 1
    kinds = ["features", "boltzmann", "physics", "costs", "weights+resampling", "bookkeeping"]
    phases = ["filter", "plan", "predictor", "human-sim", "bookkeeping"]
    print(f"samples: {total}")
    print("| phase | " + " | ".join(kinds) + " | total |")
    print("|---" * (len(kinds) + 2) + "|")
    for p in phases:
        row = [counts[(p, k)] for k in kinds]
        if sum(row) == 0:
            continue
        print(f"| {p} | " + " | ".join(f"{100 * c / total:.1f}%" for c in row) + f" | {100 * sum(row) / total:.1f}% |")
    col = [sum(counts[(p, k)] for p in phases) for k in kinds]
    print("| all | " + " | ".join(f"{100 * c / total:.1f}%" for c in col) + " | 100% |")
    if unclaimed:
        print("bookkeeping samples by leaf source file (check that none belongs to a phase):", file=sys.stderr)
        for src, c in unclaimed.most_common(5):
            print(f"  {100 * c / total:5.1f}%  {src}", file=sys.stderr)


if __name__ == "__main__":
    main()
