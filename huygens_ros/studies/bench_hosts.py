"""`huygens-rig bench hosts`: one run split over two hosts, without and with packet loss.

The two hosts are two network namespaces of this machine, made here and removed after
(a veth pair between them, addresses inside them only, SUBNET discovery): clock_1 runs in
one, clock_2, the photogate and the analyzer in the other, each host's part started by
its own `huygens-rig run --nodes ...`.  Loss is a random share of every packet each host
receives from the other, dropped by iptables' statistic match (or nftables' numgen where
iptables is missing; this kernel has no netem).  Each row is timed from the two
launchers' start to their end, and checked: impacts identical to the core's, no clock
declared lost, both launchers exit 0.  Printed side by side: one host, two hosts without
loss, then 1, 3 and 5 % with Fast DDS's own reliability timing and with huygens_ros's
profile (ros/fastdds_profile.xml).  Needs root (namespaces, packet filters).
"""

from __future__ import annotations

import argparse
import contextlib
import itertools
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from huygens_ros.cli import args as cli_args
from huygens_ros.ros.env import FASTDDS_PROFILE

SUBNET = "10.211.0"  # inside the namespaces only: nothing else routes to it
ADDRESS = {"a": f"{SUBNET}.1", "b": f"{SUBNET}.2"}
HOST_NODES = {"a": "clock_1", "b": "clock_2,photogate,analyzer"}
_serial = itertools.count()


def _run(*cmd: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(list(cmd), capture_output=True, text=True, timeout=30)


def loss_tool() -> str:
    """'iptables' or 'nft', whichever drops packets here; '' if neither can."""
    for tool in ("iptables", "nft"):
        if shutil.which(tool):
            return tool
    return ""


def unavailable() -> str:
    """'' if two hosts can be made here, else why not (one line)."""
    if os.geteuid() != 0:
        return "needs root (network namespaces and packet filters)"
    if not shutil.which("ip"):
        return "no `ip` command (iproute2)"
    if not loss_tool():
        return "neither iptables nor nftables is installed (apt-get install iptables)"
    name = f"hyprobe{os.getpid() % 100000}"
    made = _run("ip", "netns", "add", name)
    if made.returncode != 0:
        return f"cannot make a network namespace: {made.stderr.strip()[:100]}"
    try:
        tool = loss_tool()
        r = _run("ip", "netns", "exec", name, *_drop_rule(tool, "lo", 0.5)[0])
        if r.returncode != 0:
            return f"{tool} cannot drop packets in a namespace: {r.stderr.strip()[:100]}"
    finally:
        _run("ip", "netns", "del", name)
    return ""


def _drop_rule(tool: str, dev: str, share: float) -> list[list[str]]:
    """Commands that drop `share` of what arrives on `dev`, at random."""
    if tool == "iptables":
        return [["iptables", "-A", "INPUT", "-i", dev, "-m", "statistic", "--mode", "random",
                 "--probability", f"{share:.6f}", "-j", "DROP"]]
    per_mille = round(share * 1000)
    return [["nft", "add", "table", "inet", "huygens"],
            ["nft", "add", "chain", "inet", "huygens", "input",
             "{ type filter hook input priority 0 ; }"],
            ["nft", "add", "rule", "inet", "huygens", "input", "iifname", dev,
             "numgen", "random", "mod", "1000", "<", str(per_mille), "drop"]]


@dataclass
class Hosts:
    """Two namespaces, `a` and `b`, joined by a veth pair."""

    names: dict[str, str]
    devices: dict[str, str]
    loss: float = 0.0

    def exec_prefix(self, host: str) -> list[str]:
        return ["ip", "netns", "exec", self.names[host]]

    def dropped(self) -> dict[str, int]:
        """Packets dropped so far on each host's input (iptables counts them)."""
        out = {}
        for h in ("a", "b"):
            r = _run(*self.exec_prefix(h), "iptables", "-L", "INPUT", "-v", "-n", "-x")
            out[h] = sum(int(ln.split()[0]) for ln in r.stdout.splitlines()
                         if "DROP" in ln and ln.split()[0].isdigit())
        return out


@contextlib.contextmanager
def two_hosts(*, loss: float = 0.0) -> Iterator[Hosts]:
    """Make the two hosts (names unique to this process and call); always removed."""
    tag = f"hy{os.getpid() % 100000}{next(_serial)}"
    hosts = Hosts({h: f"{tag}{h}" for h in "ab"}, {"a": f"{tag}x", "b": f"{tag}y"}, loss)
    try:
        _make(hosts)
        yield hosts
    finally:
        for h in "ab":
            _run("ip", "netns", "del", hosts.names[h])


def _make(hosts: Hosts) -> None:
    ns, dev = hosts.names, hosts.devices
    steps = [["ip", "netns", "add", ns["a"]], ["ip", "netns", "add", ns["b"]],
             ["ip", "link", "add", dev["a"], "type", "veth", "peer", "name", dev["b"]]]
    for h in "ab":
        steps += [["ip", "link", "set", dev[h], "netns", ns[h]],
                  ["ip", "-n", ns[h], "addr", "add", f"{ADDRESS[h]}/30", "dev", dev[h]],
                  ["ip", "-n", ns[h], "link", "set", "lo", "up"],
                  ["ip", "-n", ns[h], "link", "set", dev[h], "up"],
                  # DDS discovery is multicast: it needs a route out of the veth.
                  ["ip", "-n", ns[h], "route", "add", "224.0.0.0/4", "dev", dev[h]]]
    tool = loss_tool()
    if hosts.loss > 0.0:
        for h in "ab":
            steps += [[*hosts.exec_prefix(h), *rule] for rule in
                      _drop_rule(tool, dev[h], hosts.loss)]
    for cmd in steps:
        r = _run(*cmd)
        if r.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)}: {r.stderr.strip()}")


@dataclass
class Result:
    """One run: seconds, exit codes, logs, the analyzer's summary and the bag's impacts."""

    seconds: float
    codes: dict[str, int]
    logs: dict[str, str]
    summary: dict[str, object] = field(default_factory=dict)
    impacts: dict[str, list[int]] = field(default_factory=dict)

    def declared_lost(self) -> list[str]:
        """Log lines in which a node declared a clock lost."""
        return [ln for text in self.logs.values() for ln in text.splitlines()
                if "] lost " in ln or "]: lost " in ln]

    def silences(self) -> int:
        """How often a node said a peer fell silent (a liveliness lapse)."""
        return sum(t.count(" silent ") for t in self.logs.values())

    def longest_silence(self) -> float:
        """The longest lapse a node saw end (s), 0 if none."""
        found = [float(m.group(1)) for t in self.logs.values()
                 for m in re.finditer(r"is back after (\d+(?:\.\d+)?) s of silence", t)]
        return max(found, default=0.0)


def rig_command() -> list[str]:
    return [str(Path(sys.executable).parent / "huygens-rig"), "run"]


def _env(extra: Mapping[str, str]) -> dict[str, str]:
    from huygens_ros.ros.env import ros_defaults

    env = ros_defaults({**os.environ, "PYTHONUNBUFFERED": "1"})
    env.update(extra)
    return env


def run_two_hosts(hosts: Hosts, run_args: list[str], *, domain: int, out: Path,
                  env: Mapping[str, str] | None = None, timeout: float = 900.0,
                  nodes: Mapping[str, str] = HOST_NODES) -> Result:
    """Each host's part of one run (`run_args` on both), B's recorded into out/bag."""
    e = _env({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", **(env or {})})
    extra = {"b": ["--record", str(out / "bag"), "--summary", str(out / "s.json")]
             if "analyzer" in nodes["b"] else [], "a": []}
    t0 = time.monotonic()
    procs = {}
    for h in ("b", "a"):  # the analyzer's host first, as a lab would start it
        cmd = [*hosts.exec_prefix(h), *rig_command(), *run_args, "--nodes", nodes[h],
               "--domain-id", str(domain), *extra[h]]
        procs[h] = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                    text=True, env=e, stdin=subprocess.DEVNULL)
    logs, codes = {}, {}
    try:
        for h, p in procs.items():
            left = max(1.0, timeout - (time.monotonic() - t0))
            logs[h] = p.communicate(timeout=left)[0]
            codes[h] = p.returncode
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(2)
                with contextlib.suppress(subprocess.TimeoutExpired):
                    p.communicate(timeout=30)
    result = Result(time.monotonic() - t0, codes, logs)
    _read_outputs(result, out)
    return result


def run_one_host(run_args: list[str], *, out: Path, env: Mapping[str, str] | None = None,
                 timeout: float = 900.0) -> Result:
    """The whole run on this host (loopback), recorded into out/bag."""
    cmd = [*rig_command(), *run_args, "--record", str(out / "bag"),
           "--summary", str(out / "s.json")]
    t0 = time.monotonic()
    p = subprocess.run(cmd, capture_output=True, text=True, env=_env(env or {}),
                       timeout=timeout)
    result = Result(time.monotonic() - t0, {"one": p.returncode}, {"one": p.stdout + p.stderr})
    _read_outputs(result, out)
    return result


def _read_outputs(result: Result, out: Path) -> None:
    from huygens_ros.bag.reader import open_bag
    from huygens_ros.ros import cdr

    summary = out / "s.json"
    if summary.is_file():
        result.summary = json.loads(summary.read_text())
    if (out / "bag").is_dir():
        impacts: dict[str, list[int]] = {}
        for _, _, _, raw in open_bag(out / "bag").messages(["/wall/impacts"]):
            name, stamp = cdr.parse_header(raw)
            impacts.setdefault(name, []).append(stamp)
        result.impacts = impacts


def core_impacts(config: Path, periods: int) -> dict[str, list[int]]:
    """The exact result of the pair the config describes: the core's, not any graph's."""
    from huygens_ros.ros import config as ros_config
    from huygens_ros.ros import parameters
    from huygens_ros.sim.params import WallParams
    from huygens_ros.sim.wall import simulate

    cfg = ros_config.load(config, 2)
    cores = ros_config.check_run(cfg, 2)
    values = parameters.Values(parameters.CLOCK, ros_config.node_params(cfg, "clock_1"))
    run = simulate([cores["clock_1"], cores["clock_2"]],
                   WallParams.uniform(2, values.number("alpha")), periods=periods,
                   seed=values.integer("seed"))
    return {f"clock_{k + 1}": [s for s, i in run.impacts if i == k] for k in range(2)}


PAPER_PAIR = """\
/**:
  ros__parameters: {mu: 2.54e-3, h: 0.032, alpha: 7.0e-4, noise: 0.093, seed: 7}
clock_1:
  ros__parameters: {omega: 4.48814}
clock_2:
  ros__parameters: {omega: 4.48784, initial_phase: 2.5132741228718345}
photogate:
  ros__parameters: {timing_uncertainty: 1.0e-3}
"""

# Fast DDS's own reliability timing: a profile file that sets nothing.
EMPTY_PROFILE = ('<?xml version="1.0" encoding="UTF-8"?>\n'
                 '<dds xmlns="http://www.eprosima.com"><profiles/></dds>\n')
DEFAULTS = str(Path(tempfile.gettempdir()) / "huygens_ros-fastdds-defaults.xml")


def _defaults() -> str:
    path = Path(DEFAULTS)
    if not path.is_file() or path.read_text() != EMPTY_PROFILE:
        path.write_text(EMPTY_PROFILE)
    return DEFAULTS


def _row(label: str, r: Result, want: dict[str, list[int]], floor: float | None) -> str:
    same = r.impacts == want
    lost = r.declared_lost()
    ok = all(c == 0 for c in r.codes.values())
    ratio = f"{r.seconds / floor:5.2f}x" if floor else "   - "
    return (f"{label:<34} {r.seconds:7.1f} s {ratio}  impacts "
            f"{'identical' if same else 'DIFFER'}  lost {len(lost)}  silences "
            f"{r.silences():3d} (longest {r.longest_silence():.1f} s)  exit "
            f"{'0' if ok else r.codes}") + "".join(
                f"\n    {h}: {ln}" for h, code in r.codes.items() if code
                for ln in r.logs[h].splitlines() if ln.startswith("huygens-rig: ")
                or " error" in ln)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="huygens-rig bench hosts", description=__doc__)
    ap.add_argument("--periods", type=cli_args.integer(1), default=3000)
    ap.add_argument("--losses", type=cli_args.number(0.0), nargs="+", default=[1, 3, 5],
                    help="percent of each host's input dropped")
    ap.add_argument("--default-periods", type=cli_args.integer(1), default=None,
                    help="periods for the rows with Fast DDS's own timing (default: "
                    "--periods; each lost packet costs them seconds)")
    ap.add_argument("--domain-id", type=cli_args.integer(1, 101), default=77)
    ap.add_argument("--levers", action="store_true",
                    help="instead: each reliability lever alone at the first --losses value")
    args = ap.parse_args(argv)
    why = unavailable()
    if why:
        print(f"huygens-rig bench hosts: {why}", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix="huygens-hosts-") as tmp:
        config = Path(tmp) / "pair.yaml"
        config.write_text(PAPER_PAIR)
        print(f"config: the paper's pair with noise; {args.periods} periods; loss by "
              f"{loss_tool()} on each host's input", flush=True)
        if args.levers:
            _levers(args, config, Path(tmp))
        else:
            _measure(args, config, Path(tmp))
    return 0


def _measure(args: argparse.Namespace, config: Path, tmp: Path) -> list[str]:
    rows: list[str] = []
    serial = itertools.count()

    def out() -> Path:
        d = tmp / f"r{next(serial)}"
        d.mkdir()
        return d

    def show(line: str) -> None:
        rows.append(line)
        print(line, flush=True)

    want = core_impacts(config, args.periods)
    base = ["--config", str(config), "--periods", str(args.periods)]
    plain_env = {"FASTDDS_DEFAULT_PROFILES_FILE": _defaults()}
    with two_hosts() as hosts:
        lossless = run_two_hosts(hosts, base, domain=args.domain_id, out=out())
        floor = lossless.seconds
        show(_row("two hosts, no loss", lossless, want, floor))
        show(_row("two hosts, no loss, Fast DDS defaults", run_two_hosts(
            hosts, base, domain=args.domain_id, out=out(), env=plain_env), want, floor))
    show(_row("one host (loopback: Fast DDS's timing)", run_one_host(base, out=out()),
              want, floor))
    show(_row("one host with the profile", run_one_host(base, out=out(), env={
        "FASTDDS_DEFAULT_PROFILES_FILE": str(FASTDDS_PROFILE)}), want, floor))
    dp = args.default_periods or args.periods
    want_d = want if dp == args.periods else core_impacts(config, dp)
    for pct in args.losses:
        with two_hosts(loss=pct / 100.0) as hosts:
            tuned = run_two_hosts(hosts, base, domain=args.domain_id, out=out())
            show(_row(f"{pct:g} % loss, huygens_ros profile", tuned, want, floor))
            base_d = ["--config", str(config), "--periods", str(dp)]
            plain = run_two_hosts(hosts, base_d, domain=args.domain_id, out=out(),
                                  env=plain_env)
            scale = args.periods / dp
            label = f"{pct:g} % loss, Fast DDS defaults" + (f" ({dp} p)" if dp != args.periods
                                                          else "")
            show(_row(label, plain, want_d, floor / scale))
    return rows


if __name__ == "__main__":
    sys.exit(main())


def profile_variant(path: Path, *, heartbeat: float, response: float) -> Path:
    """huygens_ros's profile with another heartbeat period and response delays (s)."""
    import xml.etree.ElementTree as ET

    ns = "http://www.eprosima.com"
    ET.register_namespace("", ns)
    tree = ET.parse(FASTDDS_PROFILE)
    for tag, value in (("heartbeat_period", heartbeat), ("nack_response_delay", response),
                       ("heartbeat_response_delay", response)):
        for el in tree.iter(f"{{{ns}}}{tag}"):
            el.find(f"{{{ns}}}sec").text = str(int(value))  # type: ignore[union-attr]
            el.find(f"{{{ns}}}nanosec").text = str(round(value % 1 * 1e9))  # type: ignore[union-attr]
    tree.write(path, xml_declaration=True, encoding="UTF-8")
    return path


# (label, heartbeat period s, response delays s, peer_lease s); Fast DDS's are 3 s and 5 ms.
LEVERS = [("Fast DDS defaults: heartbeat 3 s, delays 5 ms", None, None, 1.0),
          ("heartbeat 100 ms, delays 5 ms", 0.1, 0.005, 1.0),
          ("heartbeat 20 ms, delays 5 ms", 0.02, 0.005, 1.0),
          ("heartbeat 20 ms, delays 0 (the profile)", 0.02, 0.0, 1.0),
          ("heartbeat 5 ms, delays 0", 0.005, 0.0, 1.0),
          ("the profile, peer_lease 3 s", 0.02, 0.0, 3.0)]


def _levers(args: argparse.Namespace, config: Path, tmp: Path) -> None:
    """Each lever alone, two hosts at one loss: time, exactness, losses, lapses."""
    pct = args.losses[0]
    want = core_impacts(config, args.periods)
    base = ["--config", str(config), "--periods", str(args.periods)]
    (tmp / "floor").mkdir()
    with two_hosts() as hosts:
        lossless = run_two_hosts(hosts, base, domain=args.domain_id, out=tmp / "floor")
    floor = lossless.seconds
    print(_row("two hosts, no loss", lossless, want, floor), flush=True)
    for k, (label, heartbeat, response, lease) in enumerate(LEVERS):
        out = tmp / f"lever{k}"
        out.mkdir()
        profile = _defaults() if heartbeat is None else str(profile_variant(
            tmp / f"lever{k}.xml", heartbeat=heartbeat, response=response or 0.0))
        lease_cfg = tmp / f"lever{k}.yaml"
        lease_cfg.write_text(config.read_text().replace(
            "seed: 7}", f"seed: 7, peer_lease: {lease}}}"))
        with two_hosts(loss=pct / 100.0) as hosts:
            r = run_two_hosts(hosts, ["--config", str(lease_cfg), "--periods",
                                      str(args.periods)], domain=args.domain_id, out=out,
                              env={"FASTDDS_DEFAULT_PROFILES_FILE": profile})
        print(_row(f"{pct:g} %: {label}", r, want, floor), flush=True)
