"""bait.Config: defaults, TOML both ways, every parameter by attribute, validated as in Rust."""

import pytest

import bait


def leaves(d, prefix=""):
    for k, v in d.items():
        path = f"{prefix}{k}"
        if isinstance(v, dict):
            yield from leaves(v, path + ".")
        else:
            yield path, v


def test_defaults_round_trip_through_toml():
    cfg = bait.Config.default()
    text = cfg.to_toml()
    assert "[planner]" in text
    assert bait.Config.from_toml(text) == cfg
    assert bait.Config.from_toml("[planner]\nsamples = 7\n").planner.samples == 7


def test_every_parameter_is_an_attribute_and_can_be_set_back():
    cfg = bait.Config.default()
    paths = list(leaves(cfg.to_dict()))
    assert len(paths) > 60
    for path, value in paths:
        node = cfg
        for part in path.split("."):
            node = getattr(node, part)
        assert node == value, path
        assert cfg[path] == value
        *sections, leaf = path.split(".")
        owner = cfg
        for part in sections:
            owner = getattr(owner, part)
        setattr(owner, leaf, value)
    assert cfg == bait.Config.default()


def test_an_optional_parameter_left_unset_reads_none_and_can_be_set():
    # simulated_human.alpha_phi, unset, is the modelled human's: it was "no configuration
    # parameter" to read, though it could be set.
    cfg = bait.Config.default()
    assert cfg.simulated_human.alpha_phi is None
    assert cfg["simulated_human.alpha_phi"] is None
    cfg.simulated_human.alpha_phi = 0.2
    assert cfg.simulated_human.alpha_phi == 0.2
    assert "alpha_phi = 0.2" in cfg.to_toml()
    with pytest.raises(AttributeError):
        cfg.simulated_human.alpha_ph


def test_setting_a_parameter_changes_the_config():
    cfg = bait.Config.default()
    cfg.planner.samples = 50
    cfg.planner.cvar.tau = 3
    cfg["human.alpha_phi"] = 0.2
    assert (cfg.planner.samples, cfg.planner.cvar.tau, cfg.human.alpha_phi) == (50, 3.0, 0.2)
    assert isinstance(cfg.planner.cvar.tau, float)
    assert "samples = 50" in cfg.to_toml()
    assert cfg != bait.Config.default()
    copy = cfg.copy()
    copy.planner.samples = 60
    assert cfg.planner.samples == 50


@pytest.mark.parametrize(
    "path, value",
    [
        ("human.alpha_phi", 1.5),
        ("planner.samples", 0),
        ("planner.samples", "many"),
        ("world.dt", float("nan")),
        ("filter.n_phi", -3),
        ("planner.cvar.tau", [1, 2]),
        # A start no session takes: reset once panicked on it.
        ("world.robot.x0", 2e9),
        ("world.human.y0", -2e9),
    ],
)
def test_a_bad_value_raises_value_error_naming_the_field(path, value):
    cfg = bait.Config.default()
    *sections, leaf = path.split(".")
    owner = cfg
    for part in sections:
        owner = getattr(owner, part)
    with pytest.raises(ValueError, match=path.replace(".", r"\.")):
        setattr(owner, leaf, value)
    assert cfg == bait.Config.default(), "nothing changed"


def test_unknown_names_and_bad_files_are_refused():
    cfg = bait.Config.default()
    with pytest.raises(AttributeError):
        cfg.planner.sampels
    with pytest.raises(ValueError, match="planner.sampels"):
        cfg.planner.sampels = 3
    with pytest.raises(KeyError):
        cfg["nope.nothing"]
    with pytest.raises(ValueError, match="section"):
        cfg["planner.cvar"] = 1
    # Assigning a section as an attribute gives the message of `cfg["planner"] = 3` (it was
    # an AttributeError saying the class has no attribute `planner`).
    with pytest.raises(ValueError, match="`planner` is a section"):
        cfg.planner = 3
    with pytest.raises(ValueError, match="unknown parameter `nope`"):
        cfg.nope = 3
    with pytest.raises(ValueError, match=r"filter\.n_phii"):
        bait.Config.from_toml("[filter]\nn_phii = 3\n")
    with pytest.raises(ValueError, match=r"human\.alpha_phi"):
        bait.Config.from_toml("[human]\nalpha_phi = 1.5\n")


def test_a_config_pickles_and_copies():
    import copy
    import pickle

    cfg = bait.Config.default()
    cfg.planner.samples = 42
    for other in (pickle.loads(pickle.dumps(cfg)), copy.deepcopy(cfg), copy.copy(cfg)):
        assert other == cfg and other.planner.samples == 42


@pytest.mark.parametrize(
    "path, value, shown",
    [
        ("world.dt", "x", '"x"'),
        ("filter.n_phi", -3, "-3"),
        ("filter.n_phi", 1.5, "1.5"),
        ("experiment.seed", True, "true"),
        ("planner.cvar.tau", [1, 2], "[1, 2]"),
    ],
)
def test_a_value_of_the_wrong_type_names_the_field_and_the_value_not_a_toml_line(path, value, shown):
    # The value is checked as a TOML document is; the message once quoted a line of the
    # document built internally ("TOML parse error at line 137, column 6 | dt = "x"").
    cfg = bait.Config.default()
    *sections, leaf = path.split(".")
    owner = cfg
    for part in sections:
        owner = getattr(owner, part)
    with pytest.raises(ValueError) as raised:
        setattr(owner, leaf, value)
    message = str(raised.value)
    assert message.startswith(f"invalid value for `{path}` = {shown}: "), message
    assert "line" not in message and "TOML" not in message and "|" not in message, message
    assert "\n" not in message, message
    assert cfg == bait.Config.default(), "nothing changed"


@pytest.mark.parametrize("value", [2**70, -(2**70), object()])
def test_a_value_no_configuration_can_hold_is_a_bad_value_of_its_field(value):
    # An integer beyond 64 bits raised OverflowError, naming no field.
    cfg = bait.Config.default()
    with pytest.raises(ValueError) as raised:
        cfg.planner.samples = value
    assert str(raised.value).startswith("invalid value for `planner.samples`: "), raised.value
    assert cfg == bait.Config.default(), "nothing changed"


def test_a_value_that_holds_itself_is_refused_not_recursed_into():
    # A list that holds itself, or a `tolist()` that returns its object, recursed until the
    # interpreter crashed (SIGSEGV).
    cycle = []
    cycle.append(cycle)

    class Itself:
        def tolist(self):
            return self

    deep = [1.0]
    for _ in range(3000):
        deep = [deep]
    cfg = bait.Config.default()
    for value in [cycle, Itself(), deep, {"a": {"b": cycle}}]:
        with pytest.raises(ValueError, match=r"invalid value for `planner\.samples`: .*nested more than 32 deep"):
            cfg.planner.samples = value
    assert cfg == bait.Config.default(), "nothing changed"


def test_a_value_whose_conversion_reads_or_writes_the_config_is_converted_first():
    # The configuration was borrowed while `tolist()` ran: reading it there panicked
    # ("Already mutably borrowed").
    cfg = bait.Config.default()

    class ReadsIt:
        def tolist(self):
            return cfg.planner.samples + 1

    class WritesIt:
        def tolist(self):
            cfg.planner.horizon = 7
            return 50

    cfg["planner.samples"] = ReadsIt()
    assert cfg.planner.samples == 101
    cfg.planner.samples = WritesIt()
    assert (cfg.planner.samples, cfg.planner.horizon) == (50, 7)
    cfg.set("planner.samples", ReadsIt())
    assert cfg.planner.samples == 51


def test_a_loop_too_large_for_memory_is_refused_naming_the_field():
    """A filter, a controller, a session or an env whose particles would not fit in memory
    raises ValueError instead of aborting the interpreter on a failed allocation."""
    import os

    if not os.path.exists("/proc/meminfo"):
        pytest.skip("no /proc/meminfo: the memory check cannot run")
    cfg = bait.Config.default()
    cfg.filter.n_phi = 60000
    cfg.filter.n_z = 60000
    with pytest.raises(ValueError, match=r"filter\.n_(phi|z)"):
        bait.Filter(cfg)
    with pytest.raises(ValueError, match=r"filter\.n_(phi|z)"):
        bait.Session("bait-adapt", cfg)
    # A batch run and the benchmark's Rust loop aborted the interpreter ("memory allocation
    # of 160000000000 bytes failed").
    with pytest.raises(ValueError, match=r"filter\.n_(phi|z)"):
        bait.run("keep-lane", trials=1, episodes=1, steps=1, config=cfg)
    with pytest.raises(ValueError, match=r"filter\.n_(phi|z)"):
        bait.bench_rust_steps(1, cfg)


def test_a_seed_is_what_a_toml_integer_holds_everywhere():
    """A seed of 2**63 or more was taken by the file, the env's reset and bait.run, and then
    every getter of the configuration panicked (it could not be written as TOML)."""
    from bait.gym import RepeatedMergeEnv

    with pytest.raises(ValueError, match=r"experiment\.seed"):
        bait.Config.from_toml("[experiment]\nseed = 18446744073709551615")
    env = RepeatedMergeEnv()
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=2**63)
    env.reset(seed=2**63 - 1)
    assert env.config.experiment.seed == 2**63 - 1
    with pytest.raises(ValueError, match="seed"):
        bait.run("keep-lane", seed=2**63)
