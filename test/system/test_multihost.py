"""One run over several hosts: `huygens-rig run --nodes ...` on each, one --domain-id.

Two network namespaces made here stand for two machines (veth pair, addresses inside them
only, SUBNET discovery; removed whatever happens): clock_1 in one, clock_2, the photogate
and the analyzer in the other.  Exact as one host, with or without packet loss; a config
that differs between hosts is refused; and a clock that runs on without a peer that was
alive never goes unnoticed, whoever's watch declared it lost.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest
from conftest import BIN, env, pair_config, wait_for, write_config, xfail_if_shared_memory_stall

from huygens_ros.cli.processes import Node, Processes
from huygens_ros.cli.rig import parser, plan
from huygens_ros.ros import config
from huygens_ros.ros.env import DomainInUse, DomainLease, ros_defaults
from huygens_ros.studies import bench_hosts
from huygens_ros.studies.bench_hosts import core_impacts, run_two_hosts, two_hosts

PERIODS = 300  # short: the long runs are `huygens-rig bench hosts`
EPS = 1.5e-4
RIG = str(BIN / "huygens-rig")


def _need_hosts() -> None:
    why = bench_hosts.unavailable()
    if why:
        pytest.skip(f"two hosts on one machine: {why}")


def _domain() -> int:
    """A domain free on this host (the namespaces are hosts of their own)."""
    for d in range(70, 80):
        try:
            with DomainLease(d):
                return d
        except DomainInUse:
            continue
    pytest.skip("every domain 70..79 is held here")


def _pair(tmp_path: Path) -> Path:
    return pair_config(tmp_path / "c.yaml", EPS, noise=0.093, seed=3, timing=1e-3)


def _check_exact(result: bench_hosts.Result, cfg: Path) -> None:
    assert result.codes == {"b": 0, "a": 0}, result.logs
    assert result.impacts == core_impacts(cfg, PERIODS)
    assert result.declared_lost() == [], result.declared_lost()
    assert result.summary["exact"] is True and result.summary["complete"] is True


def test_two_hosts_without_loss_give_the_cores_impacts(tmp_path: Path) -> None:
    _need_hosts()
    cfg = _pair(tmp_path)
    with two_hosts() as hosts:
        r = run_two_hosts(hosts, ["--config", str(cfg), "--periods", str(PERIODS)],
                          domain=_domain(), out=tmp_path, timeout=120)
    _check_exact(r, cfg)
    # Each host ran its own part only.
    assert "clock_1 running" in r.logs["a"] and "clock_2 running" not in r.logs["a"]
    assert "clock_2 running" in r.logs["b"] and "clock_1 running" not in r.logs["b"]


def test_two_hosts_with_3_percent_loss_each_way_stay_exact(tmp_path: Path) -> None:
    _need_hosts()
    cfg = _pair(tmp_path)
    with two_hosts(loss=0.03) as hosts:
        r = run_two_hosts(hosts, ["--config", str(cfg), "--periods", str(PERIODS)],
                          domain=_domain(), out=tmp_path, timeout=180)
        dropped = hosts.dropped()
    _check_exact(r, cfg)
    assert dropped["a"] > 0 and dropped["b"] > 0, dropped  # the loss was real


def test_a_config_that_differs_between_hosts_is_refused(tmp_path: Path) -> None:
    _need_hosts()
    cfg = _pair(tmp_path)
    domain = _domain()
    with two_hosts() as hosts:
        # The same file, another --periods on clock_1's host.
        procs = {}
        for h, periods in (("b", PERIODS), ("a", PERIODS + 1)):
            procs[h] = subprocess.Popen(
                [*hosts.exec_prefix(h), RIG, "run", "--config", str(cfg), "--periods",
                 str(periods), "--nodes", bench_hosts.HOST_NODES[h], "--domain-id",
                 str(domain)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                env={**env(), "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"},
                stdin=subprocess.DEVNULL)
        out = {h: p.communicate(timeout=90)[0] for h, p in procs.items()}
    for h, p in procs.items():
        assert p.returncode != 0, out[h]
        lines = [ln for ln in out[h].splitlines() if "runs another config" in ln]
        assert lines, out[h]
        # Several processes share the pipe, so another's output may land inside a line:
        # the refusal must stand alone on one line at least once.
        assert any(len(ln) < 400 for ln in lines) and "Traceback" not in out[h]
    # Each host names a node of the other host, and where it runs.
    assert any("clock_1 (pid" in ln for ln in out["b"].splitlines())
    assert any(n in out["a"] for n in ("clock_2 (pid", "photogate (pid", "analyzer (pid"))
    assert "clock_1 running" not in out["a"] and "clock_2 running" not in out["b"]


def test_nodes_without_a_domain_id_are_refused(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    from huygens_ros.cli import rig

    assert rig.main(["run", "--periods", "5", "--nodes", "clock_1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--nodes needs --domain-id" in err[0], err
    assert rig.main(["run", "--periods", "5", "--nodes", "clock_3", "--domain-id", "5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--nodes clock_3: not a node of this run" in err[0], err
    assert rig.main(["run", "--periods", "5", "--nodes", "clock_1", "--domain-id", "5",
                     "--record", str(tmp_path / "bag")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--record: the analyzer records" in err[0], err


def test_the_config_hash_leaves_out_only_what_is_the_hosts_own(tmp_path: Path) -> None:
    from huygens_ros.ros.rig_config import run_hash

    cfg = _pair(tmp_path)

    def nodes(*extra: str) -> dict[str, dict[str, object]]:
        return plan(parser().parse_args(["run", "--config", str(cfg), *extra]))[0]

    base = run_hash(nodes("--periods", "100"))
    assert run_hash(nodes("--periods", "100", "--record", "x", "--summary", "y")) == base
    other = tmp_path / "elsewhere" / "c.yaml"  # the same file under another path
    other.parent.mkdir()
    other.write_text(cfg.read_text())
    assert run_hash(plan(parser().parse_args(
        ["run", "--config", str(other), "--periods", "100"]))[0]) == base
    for changed in (["--periods", "101"], ["--periods", "100", "--seed", "4"],
                    ["--periods", "100", "--rate", "2"]):
        assert run_hash(nodes(*changed)) != base, changed


# -- a loss declared by a clock elsewhere --------------------------------------------------
@contextlib.contextmanager
def _by_hand(tmp_path: Path, cfg: Path, *run_args: str,
             env_of: dict[str, dict[str, str]]) -> Iterator[dict[str, Node]]:
    """The run's nodes as each host's `ros2 run` would start them (no launcher to end the
    run when one stalls)."""
    nodes, _ = plan(parser().parse_args(["run", "--config", str(cfg), *run_args]))
    params = tmp_path / "params.yaml"
    config.write(params, nodes)
    with DomainLease() as lease:
        procs = Processes({**ros_defaults(env()), "ROS_DOMAIN_ID": str(lease.domain_id)})
        try:
            yield {name: procs.start(exe, name, params, env=env_of.get(name))
                   for exe, name in (("analyzer", "analyzer"), ("photogate", "photogate"),
                                     ("clock", "clock_1"), ("clock", "clock_2"))}
        finally:
            procs.stop()


def test_a_loss_only_a_clock_declared_still_fails_the_run(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    """clock_2 "on another host" stalls; clock_1 (1 s loss_timeout) declares it lost and runs
    on, the analyzer's own watch (60 s) does not.  The run is no longer the exact model's:
    the analyzer must hear clock_1's verdict, say why, and exit non-zero, and clock_2's
    return must be reported."""
    cfg = write_config(tmp_path / "c.yaml", {"mu": 2.54e-3, "h": 0.032, "alpha": 7e-4},
                       clock_1={"omega": 4.48799 + EPS, "loss_timeout": 1.0},
                       clock_2={"omega": 4.48799 - EPS, "initial_phase": 0.8 * 3.14159265},
                       analyzer={"loss_timeout": 60.0, "stall_timeout": 20.0},
                       photogate={"loss_timeout": 60.0})
    summary = tmp_path / "s.json"
    seen: list[str] = []

    def so_far() -> str:
        got = capfd.readouterr()  # hands each byte over once
        seen.append(got.out + got.err)
        return "".join(seen)

    with _by_hand(tmp_path, cfg, "--periods", "2000", "--rate", "200", "--summary",
                  str(summary), env_of={"clock_2": {"HUYGENS_HOST_KEY": "another-host"}}
                  ) as nodes:
        wait_for(lambda: "clock_2 running" in so_far(), 60, "clock_2 to run")
        os.kill(nodes["clock_2"].proc.pid, signal.SIGSTOP)
        try:
            wait_for(lambda: "running on without it" in so_far(), 30,
                     "clock_1 to declare clock_2 lost")
        finally:
            os.kill(nodes["clock_2"].proc.pid, signal.SIGCONT)
        wait_for(lambda: nodes["analyzer"].code is not None, 90, "the analyzer to end")
    xfail_if_shared_memory_stall(nodes["analyzer"].code, so_far(),
                                 "clock_1 stood still after its peer's return")
    assert nodes["analyzer"].code == 4
    out = json.loads(summary.read_text())
    assert out["exact"] is False and "clock_1 declared it lost" in out["reason"], out["reason"]

