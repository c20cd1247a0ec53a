"""Shared small configurations for the Python tests."""

import pytest

import bait


@pytest.fixture
def small():
    """The paper's configuration with short episodes and a small filter."""
    cfg = bait.Config.default()
    cfg.experiment.steps = 20
    cfg.experiment.episodes = 2
    cfg.experiment.trials = 2
    cfg.experiment.seed = 3
    cfg.filter.n_phi = 8
    cfg.filter.n_z = 10
    return cfg
