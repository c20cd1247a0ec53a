"""Tests of scripts/profile_table.py on real `perf script -F comm,ip,sym,srcline --inline`
samples of `bait run` (perf_samples.txt, one sample per block, in this order):

1. a planner sample in the bicycle step;
2. a planner sample in the scores;
3. a filter sample at the paper's size whose update frame perf names `update<…>` (no
   `HierarchicalFilter::update` anywhere in it);
4. a sample writing the records (csv);
5. a filter sample from a rayon job of the pipelined likelihood (100 × 100 particles): no
   frame of `hierarchical.rs` at all.

Samples 3 and 5 are the ones the script misfiled as bookkeeping before it matched the
filter's source files.
"""

import io
import pathlib
import sys
from contextlib import redirect_stderr, redirect_stdout

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

import profile_table  # noqa: E402

SAMPLES = (pathlib.Path(__file__).with_name("perf_samples.txt")).read_text()
WANT = [
    ("plan", "physics"),
    ("plan", "costs"),
    ("filter", "boltzmann"),
    ("bookkeeping", "bookkeeping"),
    ("filter", "boltzmann"),
]


def blocks():
    out = []
    for block in SAMPLES.split("\n\n"):
        lines = [l for l in block.splitlines() if l.strip()]
        if lines:
            out.append(lines)
    return out


def test_every_sample_gets_its_phase_and_kind():
    got = [profile_table.classify(profile_table.frames(lines)) for lines in blocks()]
    assert got == WANT


def test_the_table_counts_the_samples_and_names_what_falls_into_bookkeeping():
    out, err = io.StringIO(), io.StringIO()
    sys.stdin = io.StringIO(SAMPLES)
    try:
        with redirect_stdout(out), redirect_stderr(err):
            profile_table.main()
    finally:
        sys.stdin = sys.__stdin__
    table = out.getvalue()
    assert "samples: 5" in table
    assert "| filter | 0.0% | 40.0% | 0.0% | 0.0% | 0.0% | 0.0% | 40.0% |" in table
    assert "| plan | 0.0% | 0.0% | 20.0% | 20.0% | 0.0% | 0.0% | 40.0% |" in table
    assert "| bookkeeping | 0.0% | 0.0% | 0.0% | 0.0% | 0.0% | 20.0% | 20.0% |" in table
    # The one bookkeeping sample is reported by its leaf source file.
    assert "bookkeeping samples by leaf source file" in err.getvalue()
    assert "20.0%" in err.getvalue()
