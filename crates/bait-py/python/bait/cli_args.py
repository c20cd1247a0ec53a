"""Argument types shared by the package's command-line tools (`python -m bait.sweep_ray`, the
benchmark script `bench/step_overhead.py`)."""

import argparse


def count(text):
    """An argparse type: a whole number of at least 1."""
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be a whole number of at least 1, got {text!r}")
    return n
