"""ROS 2 parameter files: good ones load and merge, every bad one names its culprit."""

from __future__ import annotations

from pathlib import Path

import pytest
from param_helpers import refused, write

from huygens_ros.errors import ConfigError, ParameterError
from huygens_ros.ros import config
from huygens_ros.sim.params import PAPER_OMEGA, ClockParams

GOOD = """\
/**:
  ros__parameters:
    mu: 0.00254
    alpha: 0.0007
    noise: 0.093
    seed: 1
    gate: 0.01
clock_1:
  ros__parameters:
    omega: 4.48814
    initial_phase: 0.0
/clock_2:
  ros__parameters:
    omega: 4
    stop_at_period: 1000
    stop_mode: run_down
    positions: [0.0, 0.5]
photogate:
  ros__parameters:
    timing_uncertainty: 0.001
analyzer:
  ros__parameters:
    window: 200
    use_sim_time: true
"""


# -- good files -----------------------------------------------------------------------------
def test_a_good_file_loads_every_section(tmp_path: Path) -> None:
    cfg = config.load(write(tmp_path, GOOD), 2)
    assert set(cfg) == {"/**", "clock_1", "clock_2", "photogate", "analyzer"}
    assert cfg["clock_2"]["stop_mode"] == "run_down"
    assert cfg["analyzer"] == {"window": 200, "use_sim_time": True}


def test_an_int_is_accepted_for_a_float(tmp_path: Path) -> None:
    cfg = config.load(write(tmp_path, GOOD), 2)
    assert cfg["clock_2"]["omega"] == 4
    assert config.clock_params(config.node_params(cfg, "clock_2")).omega == 4.0


def test_no_file_or_an_empty_one_is_no_parameters(tmp_path: Path) -> None:
    assert config.load(None, 2) == {}
    assert config.load(write(tmp_path, "# nothing here\n"), 2) == {}


def test_the_shipped_configs_load() -> None:
    shipped = sorted((Path(__file__).resolve().parents[2] / "config").glob("*.yaml"))
    assert shipped
    for path in shipped:
        cfg = config.load(path, 2)
        for node in ("clock_1", "clock_2"):
            config.clock_params(config.node_params(cfg, node))


# -- merging --------------------------------------------------------------------------------
def test_node_params_merge_the_wildcard_then_the_node(tmp_path: Path) -> None:
    cfg = config.load(write(tmp_path, GOOD), 2)
    clock = config.node_params(cfg, "clock_2")
    assert clock["omega"] == 4 and clock["mu"] == 0.00254 and clock["seed"] == 1
    assert "gate" not in clock  # a photogate parameter: the clock never declares it
    gate = config.node_params(cfg, "photogate")
    assert gate == {"seed": 1, "gate": 0.01, "timing_uncertainty": 0.001}


def test_the_node_section_wins_over_the_wildcard(tmp_path: Path) -> None:
    text = "/**:\n  ros__parameters:\n    seed: 1\nclock_1:\n  ros__parameters:\n    seed: 9\n"
    cfg = config.load(write(tmp_path, text), 2)
    assert config.node_params(cfg, "clock_1")["seed"] == 9
    assert config.node_params(cfg, "clock_2")["seed"] == 1


def test_a_node_without_a_section_gets_the_wildcard(tmp_path: Path) -> None:
    # Without clock_2's two positions, which a run of three clocks refuses.
    cfg = config.load(write(tmp_path, GOOD.replace("    positions: [0.0, 0.5]\n", "")), 3)
    assert config.node_params(cfg, "clock_3") == {
        "mu": 0.00254, "alpha": 0.0007, "noise": 0.093, "seed": 1}


# -- bad files ------------------------------------------------------------------------------
def test_a_missing_file_is_named(tmp_path: Path) -> None:
    path = tmp_path / "nope.yaml"
    with pytest.raises(ConfigError, match="does not exist") as e:
        config.load(path, 2)
    assert str(path) in str(e.value)


def test_invalid_yaml_gives_its_line(tmp_path: Path) -> None:
    text = "clock_1:\n  ros__parameters:\n    omega: 4.5\n    mu: [0.1, 0.2\n  oops: 1\n"
    refused(tmp_path, text, "not valid YAML", "line 5")


def test_a_directory_cannot_be_read(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot be read"):
        config.load(tmp_path, 2)


@pytest.mark.parametrize("text", ["- clock_1\n- clock_2\n", "42\n", "just words\n"])
def test_the_top_level_must_be_a_mapping(tmp_path: Path, text: str) -> None:
    refused(tmp_path, text, "top level")


@pytest.mark.parametrize("node", ["clock_3", "clock_0", "photogates", "clock"])
def test_an_unknown_section_is_named(tmp_path: Path, node: str) -> None:
    refused(tmp_path, f"{node}:\n  ros__parameters:\n    seed: 1\n", f"'{node}'",
            "unknown section")


def test_a_third_clock_is_known_when_there_are_three(tmp_path: Path) -> None:
    cfg = config.load(write(tmp_path, "clock_3:\n  ros__parameters:\n    seed: 1\n"), 3)
    assert cfg == {"clock_3": {"seed": 1}}


@pytest.mark.parametrize(
    "section",
    ["clock_1:\n", "clock_1:\n  omega: 4.5\n",
     "clock_1:\n  ros__parameters:\n    omega: 4.5\n  extra: 1\n", "clock_1: [1, 2]\n"],
)
def test_a_section_must_hold_only_ros_parameters(tmp_path: Path, section: str) -> None:
    refused(tmp_path, section, "'clock_1'", "ros__parameters")


def test_ros_parameters_must_be_a_mapping(tmp_path: Path) -> None:
    refused(tmp_path, "photogate:\n  ros__parameters: [1, 2]\n", "photogate", "mapping")


@pytest.mark.parametrize(("node", "name"), [("clock_1", "omgea"), ("photogate", "omega"),
                                            ("analyzer", "gate")])
def test_an_unknown_parameter_is_named(tmp_path: Path, node: str, name: str) -> None:
    refused(tmp_path, f"{node}:\n  ros__parameters:\n    {name}: 1.0\n", f"'{name}'", f"'{node}'")


@pytest.mark.parametrize(
    ("node", "name", "value"),
    [("clock_1", "omega", "fast"), ("clock_2", "seed", "1.5"), ("clock_1", "seed", "true"),
     ("clock_1", "stop_at_period", "2.0"), ("clock_1", "stop_mode", "3"),
     ("clock_1", "positions", "0.5"), ("photogate", "gate", "[0.1]"),
     ("analyzer", "use_sim_time", "1"), ("analyzer", "window", "10.0"),
     ("photogate", "timing_uncertainty", "true")],
)
def test_a_wrong_type_is_named(tmp_path: Path, node: str, name: str, value: str) -> None:
    message = refused(tmp_path, f"{node}:\n  ros__parameters:\n    {name}: {value}\n",
                  f"'{node}.{name}'", "must be a")
    want = {**config.CLOCK_PARAMS, **config.PHOTOGATE_PARAMS, **config.ANALYZER_PARAMS}[name]
    assert want.__name__ in message


def test_a_wrong_type_in_the_wildcard_is_named(tmp_path: Path) -> None:
    refused(tmp_path, "/**:\n  ros__parameters:\n    omega: fast\n", "omega", "must be a")


# -- the clock's values ---------------------------------------------------------------------
def test_clock_params_defaults_are_the_paper_clock() -> None:
    assert config.clock_params({}) == ClockParams(omega=PAPER_OMEGA)


def test_clock_params_takes_every_value() -> None:
    p = config.clock_params({"omega": 4, "mu": 0.001, "h": 0.05, "initial_phase": 1.5,
                             "amplitude": 0.3, "noise": 0.1, "stop_at_period": 7,
                             "stop_mode": "run_down", "seed": 4, "alpha": 1e-3})
    assert p == ClockParams(omega=4.0, mu=0.001, h=0.05, initial_phase=1.5, amplitude=0.3,
                            noise=0.1, stop_at_period=7, stop_mode="run_down")
    assert config.clock_params({"amplitude": 0.0}).amplitude is None  # 0: the limit cycle


@pytest.mark.parametrize(
    ("name", "value"),
    [("mu", -1e-3), ("omega", 0.0), ("omega", -4.0), ("h", 0.0), ("noise", -0.1),
     ("stop_at_period", -1), ("stop_mode", "drop"), ("omega", float("nan")),
     ("initial_phase", float("inf"))],
)
def test_clock_params_refuses_bad_values(name: str, value: object) -> None:
    with pytest.raises(ParameterError) as e:
        config.clock_params({name: value})
    assert e.value.name == name and f"'{name}'" in str(e.value)


def test_clock_params_refuses_what_is_not_a_number() -> None:
    with pytest.raises(ConfigError):
        config.clock_params({"mu": "sticky"})


def test_write_then_load_round_trips(tmp_path: Path) -> None:
    cfg = config.load(write(tmp_path, GOOD), 2)
    path = tmp_path / "out.yaml"
    config.write(path, cfg)
    assert config.load(path, 2) == cfg
