"""Parameter files as the nodes read them: bounded, exact types, no silent nonsense.

Each of these was a bug found by a hostile tester; the table against real nodes is in
test/graph/test_param_files.py.
"""

from __future__ import annotations

import math
import os
import resource
import subprocess
import sys
from pathlib import Path

import pytest
from param_helpers import refused, write

from huygens_ros.errors import HuygensError
from huygens_ros.ros import config

RIG = str(Path(sys.executable).parent / "huygens-rig")
LIMIT = 1 << 30  # address space for a refused file's run: a bounded reader needs far less


def rig_refuses(config_path: str, *words: str) -> str:
    """`huygens-rig run --config F` in a bounded process: one line, exit 2, no traceback."""

    def bound() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (LIMIT, LIMIT))

    r = subprocess.run([RIG, "run", "--config", config_path, "--periods", "1"],
                       capture_output=True, text=True, timeout=30, preexec_fn=bound)
    err = r.stderr.strip()
    assert r.returncode == 2, (r.returncode, err[-2000:])
    assert "Traceback" not in err and len(err.splitlines()) == 1, err[-2000:]
    assert config_path in err, err
    for w in words:
        assert w in err, err
    return err


def clock(body: str, node: str = "clock_1") -> str:
    return f"{node}:\n  ros__parameters:\n" + "".join(f"    {b}\n" for b in body.split(";"))


# -- 1. numbers as rcl reads them ------------------------------------------------------------
@pytest.mark.parametrize(("text", "name", "value"), [
    ("7e-4", "alpha", 7e-4), ("2.54E-3", "mu", 2.54e-3), ("1e3", "sound_speed", 1000.0),
    ("1.0e10", "sound_speed", 1e10), (".5", "initial_phase", 0.5), ("5.", "omega", 5.0),
    ("0x10", "seed", 16), ("010", "seed", 8), ("08", "omega", 8.0), ("+3", "seed", 3),
])
def test_numbers_have_the_type_a_node_gives_them(tmp_path: Path, text: str, name: str,
                                                 value: object) -> None:
    cfg = config.load(write(tmp_path, clock(f"{name}: {text}")), 2)
    got = cfg["clock_1"][name]
    assert got == value and type(got) is type(value)


@pytest.mark.parametrize(("text", "name"), [
    ("y", "impact_promises"), ("Off", "use_sim_time"), ("NO", "impact_promises")])
def test_every_bool_spelling_of_rcl_is_a_bool(tmp_path: Path, text: str, name: str) -> None:
    cfg = config.load(write(tmp_path, clock(f"{name}: {text}")), 2)
    assert isinstance(cfg["clock_1"][name], bool)


@pytest.mark.parametrize("text", ['"7e-4"', "'0.5'", "!!str 1.5", "1e400", "null", "~"])
def test_what_a_node_reads_as_a_string_is_not_a_float(tmp_path: Path, text: str) -> None:
    refused(tmp_path, clock(f"alpha: {text}"), "'clock_1.alpha'", "must be a float", "string")


def test_an_integer_list_is_made_doubles_and_a_mixed_one_refused(tmp_path: Path) -> None:
    cfg = config.load(write(tmp_path, clock("positions: [0, 1]")), 2)
    assert cfg["clock_1"]["positions"] == [0.0, 1.0]
    assert all(type(x) is float for x in cfg["clock_1"]["positions"])
    refused(tmp_path, clock("positions: [0, 0.5]"), "'clock_1.positions'", "one type", "line 3")
    refused(tmp_path, clock("positions: []"), "'clock_1.positions'", "empty list")


def test_sections_apply_in_file_order_as_rcl_applies_them(tmp_path: Path) -> None:
    text = clock("seed: 9") + "/**:\n  ros__parameters:\n    seed: 1\n"
    cfg = config.load(write(tmp_path, text), 2)
    assert config.node_params(cfg, "clock_1")["seed"] == 1  # the later section wins


def test_namespaced_and_nested_forms(tmp_path: Path) -> None:
    cfg = config.load(write(tmp_path, "/**/clock_2:\n  ros__parameters:\n    seed: 4\n"), 2)
    assert config.node_params(cfg, "clock_2")["seed"] == 4
    assert "seed" not in config.node_params(cfg, "clock_1")
    refused(tmp_path, "ns:\n  clock_1:\n    ros__parameters:\n      seed: 4\n",
            "unknown section 'ns/clock_1'", "namespace /")
    refused(tmp_path, "/ns/clock_1:\n  ros__parameters:\n    seed: 4\n", "'/ns/clock_1'")
    refused(tmp_path, "clock_1:\n  ros__parameters_x:\n    seed: 1\n",
            "'ros__parameters_x'", "exactly ros__parameters")


def test_an_empty_ros_parameters_is_refused_like_rcl_does(tmp_path: Path) -> None:
    refused(tmp_path, "clock_1:\n  ros__parameters:\n", "'clock_1.ros__parameters'", "empty")
    assert config.load(write(tmp_path, "clock_1:\n  ros__parameters: {}\n"), 2) == {
        "clock_1": {}}


# -- 2. bounded reading -----------------------------------------------------------------------
def test_a_fifo_is_refused_at_once(tmp_path: Path) -> None:
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    rig_refuses(str(fifo), "not a regular file")


def test_dev_zero_is_refused_at_once() -> None:
    rig_refuses("/dev/zero", "not a regular file")


def test_a_file_over_the_cap_is_refused(tmp_path: Path) -> None:
    path = write(tmp_path, "# " + "x" * (1 << 20) + "\n")
    rig_refuses(str(path), "larger than")


def test_a_billion_laughs_is_refused_at_its_first_alias(tmp_path: Path) -> None:
    rows = ['a0: &a0 [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]']
    rows += [f"    a{k}: &a{k} [*a{k - 1}, *a{k - 1}, *a{k - 1}, *a{k - 1}, *a{k - 1}, "
             f"*a{k - 1}, *a{k - 1}, *a{k - 1}, *a{k - 1}]" for k in range(1, 10)]
    text = "clock_1:\n  ros__parameters:\n    " + "\n".join(rows) + "\n    coupling: *a9\n"
    path = write(tmp_path, text)
    assert len(text) < 1000
    err = rig_refuses(str(path), "alias", "line 4")
    assert "*a0" in err


def test_deep_nesting_is_refused_not_a_recursion_error(tmp_path: Path) -> None:
    path = write(tmp_path, "clock_1:\n  ros__parameters:\n    x: " + "[" * 100000 + "]" * 100000)
    rig_refuses(str(path), "nest")  # libyaml's own depth limit, or ours without it


# -- 3. written files --------------------------------------------------------------------------
def test_write_leaves_no_alias_and_reads_back_typed(tmp_path: Path) -> None:
    shared = [0.0, 0.5]
    nodes = {"clock_1": {"positions": shared, "omega": 4.0, "stop_mode": "hold"},
             "clock_2": {"positions": shared, "omega": 1e20, "stop_mode": "run_down"},
             "analyzer": {"run_info": '{"a": "7e-4", "b": true}', "record": "", "window": 3}}
    path = tmp_path / "out.yaml"
    config.write(path, nodes)
    text = path.read_text()
    assert "&" not in text and "*" not in text, text
    assert "omega: 4.0\n" in text
    from huygens_ros.ros import param_file

    got = {s.name: s.params for s in param_file.read(path)}
    assert got == nodes
    for node in nodes:
        for name, value in nodes[node].items():
            assert type(got[node][name]) is type(value), (node, name)


# -- 4. duplicates -----------------------------------------------------------------------------
@pytest.mark.parametrize(("text", "words"), [
    (clock("seed: 1;seed: 2"), ("duplicate key 'seed'", "line 4", "line 3")),
    (clock("seed: 1") + clock("seed: 2"), ("duplicate key 'clock_1'", "line 4")),
    (clock("seed: 1") + clock("seed: 2", node="/clock_1"), ("'/clock_1'", "same node")),
])
def test_duplicates_are_refused_with_their_lines(tmp_path: Path, text: str,
                                                 words: tuple[str, ...]) -> None:
    refused(tmp_path, text, *words)


# -- 5. nonsense values ------------------------------------------------------------------------
@pytest.mark.parametrize(("body", "key", "valid"), [
    ("amplitude: -1.0", "clock_1.amplitude", ">= 0"),
    ("amplitude: 0.001", "clock_1.amplitude", "> 4*mu/omega"),
    ("alpha: .nan", "clock_1.alpha", "finite"),
    ("omega: .inf", "clock_1.omega", "finite"),
    ("noise: nan", "clock_1.noise", "finite"),
    ("sound_speed: 0.0", "clock_1.sound_speed", "> 0"),
    ("sound_speed: -6420.0", "clock_1.sound_speed", "> 0"),
    ("coupling: [0.0, 0.1, 0.1]", "clock_1.coupling", "4 numbers"),
    ("coupling: [0.1, 0.1, 0.1, 0.0]", "clock_1.coupling", "diagonal"),
    ("positions: [0.0, 0.5, 1.0]", "clock_1.positions", "2 positions"),
    ("mu: 1.0e10", "clock_1.mu", "< h*omega/4"),
    ("mu: 0.0", "clock_1.mu", "> 0"),
    ("stop_mode: drop", "clock_1.stop_mode", "hold"),
    ("stop_at_period: -1", "clock_1.stop_at_period", ">= 0"),
    ("seed: -1", "clock_1.seed", ">= 0"),
    ("motion_every: 0", "clock_1.motion_every", ">= 1"),
    ("quiet_time: 2.0", "clock_1.quiet_time", "(0, 1]"),
    ("peer_lease: 0.0", "clock_1.peer_lease", "> 0"),
])
def test_nonsense_is_refused_naming_the_parameter_and_its_range(
        tmp_path: Path, body: str, key: str, valid: str) -> None:
    message = refused(tmp_path, clock(body), f"'{key}'", valid, "line 3")
    assert message.count("config file") == 1


def test_nonsense_in_the_wildcard_names_the_node_it_reaches(tmp_path: Path) -> None:
    refused(tmp_path, "/**:\n  ros__parameters:\n    timing_uncertainty: -1.0\n",
            "'photogate.timing_uncertainty'", ">= 0", "line 3")
    refused(tmp_path, "analyzer:\n  ros__parameters:\n    window: 0\n", "'analyzer.window'")


def test_the_rig_plans_or_refuses_but_never_crashes(tmp_path: Path) -> None:
    """Extreme values inside the valid ranges: the launcher's theory must not divide by 0."""
    from huygens_ros.cli import rig

    limit = 0.032 * 4.48799 / 4.0
    for mu in (0.0, 1e-12, 0.5 * limit, limit * (1 - 1e-12), 1e10):
        for alpha in (-10.0, 0.0, 1e-9, 10.0):
            for omega2 in (1e-6, 4.48799, 1e6):
                text = (f"/**:\n  ros__parameters:\n    mu: {mu!r}\n    alpha: {alpha!r}\n"
                        f"clock_2:\n  ros__parameters:\n    omega: {omega2!r}\n")
                args = rig.parser().parse_args(["run", "--config", str(write(tmp_path, text))])
                try:
                    rig.plan(args)
                except HuygensError:
                    pass


def test_a_valid_run_file_still_plans(tmp_path: Path) -> None:
    from huygens_ros.cli import rig

    text = "/**:\n  ros__parameters:\n    positions: [0.0, 0.5]\n    alpha: 7e-4\n"
    args = rig.parser().parse_args(["run", "--config", str(write(tmp_path, text))])
    nodes, info = rig.plan(args)
    assert nodes["clock_1"]["positions"] == [0.0, 0.5] and nodes["clock_2"]["alpha"] == 7e-4
    assert math.isfinite(info["predictions"]["locked_delay_paper"])
