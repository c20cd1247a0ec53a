"""bench/step_overhead.py refuses bad arguments as argparse errors (exit 2, one message)."""

import importlib.util
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "bench" / "step_overhead.py"


@pytest.fixture(scope="module")
def step_overhead():
    spec = importlib.util.spec_from_file_location("step_overhead", BENCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize(
    "argv, message",
    [
        # --steps 0 divided by zero, --repeats 0 took min() of no runs.
        (["--steps", "0"], "argument --steps: must be a whole number of at least 1, got '0'"),
        (["--repeats", "0"], "argument --repeats: must be a whole number of at least 1, got '0'"),
        (["--steps", "-5"], "argument --steps: must be a whole number of at least 1"),
        # A filter too large for memory aborted the interpreter.
        (["--steps", "1", "--particles", "100000", "100000"], "invalid value for `filter.n_phi`"),
        (["--steps", "1", "--particles", "0", "5"], "filter.n_phi"),
    ],
)
def test_bad_arguments_are_argparse_errors(step_overhead, capsys, argv, message):
    with pytest.raises(SystemExit) as exited:
        step_overhead.main(argv)
    assert exited.value.code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err, err
