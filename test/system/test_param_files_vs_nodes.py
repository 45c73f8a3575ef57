"""The launcher reads parameter files exactly as real nodes do, and writes files they read
back exactly: a table of cases, each checked against real rclpy nodes given the file
through `--params-file` (one process for the whole table, see rcl_reader.py)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from conftest import StartRig, env

from huygens_ros.errors import ConfigError
from huygens_ros.ros import config, param_file

READER = Path(__file__).with_name("rcl_reader.py")
ROOT = ("/clock_1",)
# Declared by every rclpy node whatever the file says.
ALWAYS = {"use_sim_time", "start_type_description_service"}
# What rcl_reader says of one node ({"params": {name: [type, value]}} or {"error": why}),
# and of every file: file -> node -> that.
Reply = dict[str, Any]
Replies = dict[str, dict[str, Reply]]


@dataclass(frozen=True)
class Case:
    id: str
    text: str
    nodes: tuple[str, ...] = ROOT
    # same: the launcher's reading equals the nodes'; refused: both refuse the file;
    # stricter: rcl takes it (merging or guessing), the launcher refuses it on purpose.
    rule: str = "same"


def section(body: str, node: str = "clock_1") -> str:
    return f"{node}:\n  ros__parameters:\n" + "".join(f"    {b}\n" for b in body.split(";"))


# -- scalars and lists, one parameter each, all in one file -----------------------------------
SCALARS = [
    # doubles as rcl's strtod takes them (PyYAML 1.1 calls most of these strings)
    "7e-4", "2.54E-3", "1e3", "1E3", "1.0e10", "-1e-3", "+1.5", ".5", "5.", "0.0", "-0.0",
    "1.7976931348623157e308", "2.2250738585072014e-308", "0x1p3", "0x1.8", "0x1p-1074",
    "0x1.8p-1073", "08", "0e-400", "9223372036854775808", "-9223372036854775809",
    "0x8000000000000000",
    # what strtod refuses (ERANGE) or cannot take whole: strings
    "1e400", "-1e400", "1.7976931348623159e308", "1e-310", "1e-400",
    "4.9406564584124654e-324", "1e", "1e+", "0x", "1_000", "0b101", "0o17", "12:30",
    "2001-12-14", "infinit",
    # .inf / .nan and C's spellings
    ".inf", "-.Inf", "+.INF", ".NaN", ".nan", ".NAN", ".Nan", "nan", "NaN", "-nan", "inf",
    "-inf", "Infinity", "-INFINITY", "nan(12)",
    # integers as strtoll(text, 0) takes them: decimal, hex, octal
    "1", "-1", "+5", "0", "-0", "010", "0x1F", "0X1f", "-0x10", "9223372036854775807",
    "-9223372036854775808",
    # bools: rcl's 22 spellings, and near misses
    "y", "Y", "n", "N", "yes", "Yes", "YES", "no", "No", "NO", "true", "True", "TRUE",
    "false", "False", "FALSE", "on", "On", "ON", "off", "Off", "OFF", "yEs", "tRUE",
    # strings, quoted or tagged or plain
    "~", "null", "Null", "hold", "a b", '"7e-4"', "'7e-4'", '"true"', "'1'", '""', "''",
    '"a\\tb\\u00e9"', "!!str 5", "!!str true", "!!float 1", "!!int 1.5", "! 5", "&anchor 1.5",
    "1.5 # a comment", "|-\n      5", "|\n      5", ">-\n      1.5",
    # lists
    "[0.0, 0.5]", "[1, 2]", "[true, no]", "[y, n]", "[a, \"b\"]", '["1", "2"]', "[1e3, 2.5]",
    "[0x10, 010]", "[.inf, nan]", "\n      - 1.5\n      - 2.5", "[7e-4]",
]


def scalars_file() -> str:
    return section(";".join(f"x{i}: {t}" for i, t in enumerate(SCALARS)))


# -- whole files ----------------------------------------------------------------------------------
CASES = [
    # which sections reach which node (rclpy: '/*' one name, '/**' any)
    Case("wildcard", "/**:\n  ros__parameters:\n    a: 1.5\n", ("/clock_1", "/ns/clock_1")),
    Case("one-star", "/*:\n  ros__parameters:\n    a: 1.5\n", ("/clock_1", "/ns/clock_1")),
    Case("bare-stars", "'**':\n  ros__parameters:\n    a: 1.5\n", ("/clock_1", "/a/b/clock_1")),
    Case("bare-star", "'*':\n  ros__parameters:\n    a: 1.5\n", ("/clock_1", "/ns/clock_1")),
    Case("no-slash", section("a: 1.5"), ("/clock_1", "/ns/clock_1", "/photogate")),
    Case("slash", section("a: 1.5", "/clock_1"), ("/clock_1", "/ns/clock_1")),
    Case("ns-path", section("a: 1.5", "/ns/clock_1"), ("/clock_1", "/ns/clock_1")),
    Case("ns-nested", "ns:\n  clock_1:\n    ros__parameters:\n      a: 1.5\n",
         ("/clock_1", "/ns/clock_1")),
    Case("ns-nested-slash", "/ns:\n  clock_1:\n    ros__parameters:\n      a: 1.5\n",
         ("/clock_1", "/ns/clock_1")),
    Case("ns-trailing-slash", "ns/:\n  clock_1:\n    ros__parameters:\n      a: 1.5\n",
         ("/ns/clock_1",)),
    Case("ns-two-levels", "a:\n  b:\n    clock_1:\n      ros__parameters:\n        x: 1\n",
         ("/a/b/clock_1", "/b/clock_1")),
    Case("any-ns", section("a: 1.5", "/**/clock_1"), ("/clock_1", "/ns/clock_1", "/a/b/clock_1")),
    Case("one-ns", section("a: 1.5", "/*/clock_1"), ("/clock_1", "/ns/clock_1", "/a/b/clock_1")),
    Case("two-nodes", section("a: 1") + section("a: 2", "photogate"), ("/clock_1", "/photogate")),
    # nested parameter names join with '.'
    Case("nested-names", section("a:;  b: 1;  c:;    d: x;e.f: 2.5")),
    # file order: the later section wins, whichever is the wildcard
    Case("wildcard-last", section("a: 1;b: 1") + "/**:\n  ros__parameters:\n    a: 2\n"),
    Case("wildcard-first", "/**:\n  ros__parameters:\n    a: 2\n" + section("a: 1;b: 1")),
    Case("empty-params", "clock_1:\n  ros__parameters: {}\n"),
    Case("empty-file", "# nothing\n"),
    Case("flow-style", "{clock_1: {ros__parameters: {a: [1.5, 2.5], b: x}}}\n"),
    Case("utf8-bom", "\ufeff" + section("a: 1.5")),
    # both refuse
    Case("mixed-list", section("a: [1, 2.5]"), rule="refused"),
    Case("mixed-bool-list", section("a: [true, 1]"), rule="refused"),
    Case("string-then-int", section("a: [x, 1]"), rule="refused"),
    Case("no-value", section("a:"), rule="refused"),
    Case("no-list-item", section("a:;  - 1.5;  -"), rule="refused"),
    Case("empty-list", section("a: []"), rule="refused"),
    Case("alias", section("a: &x 1.5;b: *x"), rule="refused"),
    Case("empty-ros-parameters", "clock_1:\n  ros__parameters:\n", rule="refused"),
    Case("bad-yaml", section('a: "1.5'), rule="refused"),
    Case("bad-node-name", section("a: 1", "clock-1"), rule="refused"),
    Case("digit-node-name", section("a: 1", "1clock"), rule="refused"),
    Case("double-slash", section("a: 1", "/ns//clock_1"), ("/ns/clock_1",), rule="refused"),
    Case("no-node", "ros__parameters:\n  a: 1\n", rule="refused"),
    Case("value-as-node", "clock_1: 5\n", rule="refused"),
    Case("alias-looking-key", "**:\n  ros__parameters:\n    a: 1.5\n", rule="refused"),
    # rcl takes these; the launcher refuses them (a user's mistake, silently merged)
    Case("duplicate-param", section("a: 1;a: 2"), rule="stricter"),
    Case("duplicate-joined", section("a.b: 1;a:;  b: 2"), rule="stricter"),
    Case("duplicate-section", section("a: 1") + section("b: 2"), rule="stricter"),
    Case("same-node-twice", section("a: 1") + section("a: 2", "/clock_1"), rule="stricter"),
    Case("beside-params", "clock_1:\n  ros__parameters:\n    a: 1\n  x:\n    ros__parameters:\n"
         "      b: 2\n", ("/clock_1", "/x", "/clock_1/x"), rule="stricter"),
    Case("params-prefix", "clock_1:\n  ros__parameters_x:\n    a: 1\n", rule="stricter"),
    Case("list-of-lists", section("a: [[1, 2]]"), rule="stricter"),
    Case("two-documents", section("a: 1") + "---\n" + section("b: 2"), rule="stricter"),
    Case("deep", section("a:" + "".join(";" + "  " * k + f"k{k}:" for k in range(1, 40))
                         + " 1"), rule="stricter"),
]


def typed(value: object) -> list[Any]:
    """[ROS type, value] as rcl_reader prints it."""
    if isinstance(value, list):
        return [param_file.kind(value[0]).upper() + "_ARRAY", [typed(v)[1] for v in value]]
    name = param_file.kind(value).upper()
    return [name, repr(value) if isinstance(value, float) else value]


def launcher(text: str, fqn: str) -> dict[str, list[Any]]:
    sections = param_file.parse(text.encode(), "case.yaml")
    return {k: typed(v) for k, v in param_file.for_node(sections, fqn).items()}


def node_view(got: Reply, expected: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in got["params"].items() if k in expected or k not in ALWAYS}


@pytest.fixture(scope="module")
def nodes(tmp_path_factory: pytest.TempPathFactory) -> Replies:
    """What real nodes received, per file and node: one reader process for the table."""
    root = tmp_path_factory.mktemp("param_files")
    files = {"scalars": (scalars_file(), ROOT)} | {c.id: (c.text, c.nodes) for c in CASES}
    files |= {name: (text, RIG_NODES) for name, text in RIG_FILES.items()}
    cases = []
    for name, (text, fqns) in files.items():
        path = root / f"{name}.yaml"
        path.write_text(text, encoding="utf-8")
        cases.append({"file": str(path), "nodes": list(fqns)})
    for name, params in written().items():
        path = root / f"round-trip-{name}.yaml"
        config.write(path, params)  # the launcher's writer, under test
        files[f"round-trip-{name}"] = ("", ())
        cases.append({"file": str(path), "nodes": [f"/{n}" for n in params]})
    r = subprocess.run([sys.executable, str(READER)], input=json.dumps({"cases": cases}),
                       capture_output=True, text=True, timeout=300, env=env())
    assert r.returncode == 0, r.stderr[-3000:]
    return dict(zip(files, json.loads(r.stdout), strict=True))


@pytest.mark.parametrize("index", range(len(SCALARS)), ids=[repr(s) for s in SCALARS])
def test_a_value_has_the_type_and_value_a_node_gives_it(nodes: Replies, index: int) -> None:
    got = nodes["scalars"]["/clock_1"]
    assert "params" in got, got
    mine = launcher(scalars_file(), "/clock_1")
    assert mine[f"x{index}"] == got["params"][f"x{index}"], SCALARS[index]


def test_the_table_covers_every_kind(nodes: Replies) -> None:
    kinds = {v[0] for v in nodes["scalars"]["/clock_1"]["params"].values()}
    assert {"BOOL", "INTEGER", "DOUBLE", "STRING", "BOOL_ARRAY", "INTEGER_ARRAY",
            "DOUBLE_ARRAY", "STRING_ARRAY"} <= kinds


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_a_file_reaches_the_nodes_it_reaches_in_rcl(nodes: Replies, case: Case) -> None:
    got = nodes[case.id]
    if case.rule == "same":
        for fqn in case.nodes:
            mine = launcher(case.text, fqn)
            assert "params" in got[fqn], got[fqn]
            assert node_view(got[fqn], mine) == mine, fqn
        return
    with pytest.raises(ConfigError) as e:
        param_file.parse(case.text.encode(), "case.yaml")
    assert "\n" not in str(e.value) and "case.yaml" in str(e.value)
    if case.rule == "refused":
        assert all("error" in got[fqn] for fqn in case.nodes), got
    else:  # what the launcher refuses, rcl takes: the table keeps saying so
        assert all("params" in got[fqn] for fqn in case.nodes), got


# -- the rig's own reading, and the files it writes -------------------------------------------
RIG_NODES = ("/clock_1", "/clock_2", "/photogate", "/analyzer")
RIG_FILES = {
    "rig-exponents": ("/**:\n  ros__parameters:\n    alpha: 7e-4\n    mu: 2.54E-3\n"
                      "    positions: [0.0, 0.5]\n    impact_promises: y\n"
                      "clock_2:\n  ros__parameters:\n    omega: 4.48784\n    stop_mode: hold\n"),
    "rig-order": ("clock_1:\n  ros__parameters:\n    seed: 9\n/**:\n  ros__parameters:\n"
                  "    seed: 1\n/**/clock_2:\n  ros__parameters:\n    seed: 5\n"),
}
TRICKY_STRINGS = ["7e-4", "true", "y", "", "null", "~", "a: b", "#x", "'q'", '"dq"', "\n\t",
                  "\r", "é", "\U0001f600", "\x7f", "\x85", "\u2028", "\ufeff", " lead",
                  "trail ", "[1]", "{a}", "*alias", "&anchor", "!tag", "%", "@", "`", "0x1F",
                  "010", ".inf", "- 1", "a\\b"]
TRICKY_FLOATS = [1.0, 4.0, 1e20, 1e-05, -0.0, 5e-324, 2.2250738585072014e-308,
                 1.7976931348623157e308, 0.1, 1 / 3, 123456789012345680.0]


def planned(name: str) -> dict[str, dict[str, object]]:
    """What the launcher writes for a run of RIG_FILES[name] (rig.plan's nodes)."""
    import os
    import tempfile

    from huygens_ros.cli import rig

    # One path per name: the run's description (a written string) holds it.
    path = Path(tempfile.gettempdir()) / f"huygens-test-{os.getpid()}-{name}.yaml"
    try:
        path.write_text(RIG_FILES[name])
        args = rig.parser().parse_args(["run", "--config", str(path), "--periods", "10"])
        return rig.plan(args)[0]
    finally:
        path.unlink(missing_ok=True)


def tricky() -> dict[str, dict[str, object]]:
    clock: dict[str, object] = {f"s{i}": s for i, s in enumerate(TRICKY_STRINGS)}
    clock |= {f"f{i}": f for i, f in enumerate(TRICKY_FLOATS)}
    clock |= {"i0": 0, "i1": -1, "i2": 2**63 - 1, "i3": -2**63, "b0": True, "b1": False,
              "ls": list(TRICKY_STRINGS), "lf": list(TRICKY_FLOATS), "li": [1, 2],
              "lb": [True, False]}
    return {"clock_1": clock, "analyzer": {"run_info": json.dumps({"a": [1.0, "x"]})}}


def written() -> dict[str, dict[str, dict[str, object]]]:
    shared = [0.0, 0.5]  # one list in two sections, as a wildcard's list reaches every node
    return {**{name: planned(name) for name in RIG_FILES}, "values": tricky(),
            "shared-list": {"clock_1": {"positions": shared}, "clock_2": {"positions": shared}}}


@pytest.mark.parametrize("name", [*RIG_FILES, "values", "shared-list"])
def test_written_files_read_back_exactly(nodes: Replies, name: str) -> None:
    params = written()[name]
    got = nodes[f"round-trip-{name}"]
    for fqn in got:
        want = {k: typed(v) for k, v in params[fqn[1:]].items()}
        assert "params" in got[fqn], got[fqn]
        assert node_view(got[fqn], want) == want, fqn


@pytest.mark.parametrize("name", list(RIG_FILES))
def test_the_rig_gives_each_node_what_rcl_would(tmp_path: Path, nodes: Replies,
                                                name: str) -> None:
    """config.load + node_params against the same file given to real nodes."""
    path = tmp_path / "c.yaml"
    path.write_text(RIG_FILES[name])
    cfg = config.load(path, 2)
    for fqn in RIG_NODES:
        mine = {k: typed(v) for k, v in config.node_params(cfg, fqn[1:]).items()}
        # A node sees only what it declares; these readers declare every override.
        declared = config.declared(fqn[1:]) or {}
        got = {k: v for k, v in node_view(nodes[name][fqn], mine).items() if k in declared}
        assert got == mine, fqn
    assert math.isfinite(config.check_run(cfg, 2)["clock_2"].period)


def test_a_run_takes_exponents_and_wildcard_lists(rigs: StartRig, tmp_path: Path) -> None:
    """The hostile tester's file: refused by the launcher (7e-4 'must be a float'), and with
    that fixed, its shared list written as an alias that every node refused."""
    path = tmp_path / "c.yaml"
    path.write_text("/**:\n  ros__parameters:\n    alpha: 7e-4\n    mu: 2.54E-3\n"
                    "    positions: [0.0, 0.5]\n    sound_speed: 6.42e3\n")
    rig = rigs("run", "--config", str(path), "--periods", "30",
               "--summary", str(tmp_path / "s.json"))
    assert rig.wait(120) == 0, rig.text[-2000:]
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["pairs"]["clock_2"]
