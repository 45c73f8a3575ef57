"""`huygens-rig bench faults`: a bounded soak of short runs, each hit by one random fault.

Every run is the paper's slow-detuning pair with noise and a 1 ms gate error, recorded.  At a
random moment one fault strikes: SIGKILL or SIGSTOP/SIGCONT of a random node or of the
launcher, Ctrl-C at start-up, mid-run or during shutdown, SIGHUP, or nothing (the control).
Then, for every run:

- it ended within its bound;
- its exit code says what happened (0 clean, 130 Ctrl-C, 129 hang-up, non-zero naming the
  node for a killed node, -9 for a killed launcher);
- its bag is complete, or repairs, and the impacts in it are the core's run: all of it for
  a run that finished, a prefix of it for one cut short, and up to the last knock of a
  killed clock for a run that lost one;
- no process of the run is left (each run's processes carry a tag in their environment).

The moments are drawn from a seed, so a failing run can be repeated with `--only K`.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import yaml

from huygens_ros.cli import args as cli_args

NODES = ("clock_1", "clock_2", "photogate", "analyzer")
KINDS = ("none", "kill-node", "stop-node", "kill-launcher", "stop-launcher",
         "int-start", "int-mid", "int-end", "hup")
TAG = "HUYGENS_SOAK_TAG"
T0 = 0.8 * 3.141592653589793
PAIR = {"mu": 2.54e-3, "h": 0.032, "alpha": 7e-4, "noise": 0.093}
EPS = 1.5e-4
STALL = (2.0, 3.0)  # s a stopped process stays stopped: past the peers' 1 s lease
ORPHAN_BOUND = 3.0  # s after the launcher's end by which every node must be gone


@dataclass
class Outcome:
    index: int
    kind: str
    target: str
    at: float  # s after the launch
    code: int | None = None
    seconds: float = 0.0
    impacts: int = 0
    failures: list[str] = field(default_factory=list)


def write_config(path: Path, seed: int) -> Path:
    doc = {
        "/**": {"ros__parameters": {**PAIR, "seed": seed}},
        "clock_1": {"ros__parameters": {"omega": 4.48799 + EPS}},
        "clock_2": {"ros__parameters": {"omega": 4.48799 - EPS, "initial_phase": T0}},
        "photogate": {"ros__parameters": {"timing_uncertainty": 1e-3}},
    }
    path.write_text(yaml.safe_dump(doc))
    return path


def core_impacts(periods: int, seed: int) -> dict[str, list[int]]:
    """The exact model's impacts for the soak's case, clock by clock."""
    from huygens_ros.sim.fast import simulate
    from huygens_ros.sim.params import ClockParams, WallParams

    mu, h, noise = PAIR["mu"], PAIR["h"], PAIR["noise"]
    clocks = [ClockParams(omega=4.48799 + EPS, mu=mu, h=h, noise=noise),
              ClockParams(omega=4.48799 - EPS, initial_phase=T0, mu=mu, h=h, noise=noise)]
    run = simulate(clocks, WallParams.uniform(2, PAIR["alpha"]), periods=periods, seed=seed)
    return {f"clock_{k + 1}": [s for s, i in run.impacts if i == k] for k in range(2)}


def tagged(tag: str) -> dict[int, str]:
    """pid -> node name (or 'launcher') of every live process carrying `tag`."""
    needle = f"{TAG}={tag}".encode()
    out: dict[int, str] = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            if needle not in (d / "environ").read_bytes().split(b"\0"):
                continue
            stat = (d / "stat").read_text()
            args = (d / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if stat.rsplit(")", 1)[1].split()[0] == "Z":
            continue  # exited, not yet reaped by its parent
        names = [a[len(b"__node:="):].decode() for a in args if a.startswith(b"__node:=")]
        out[int(d.name)] = names[0] if names else "launcher"
    return out


def catches_hup(pid: int) -> bool:
    """The launcher's entry point has its stop handler (it takes SIGHUP, Python does not)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    caught = next(int(ln.split()[1], 16) for ln in status.splitlines() if ln.startswith("SigCgt"))
    return bool(caught >> (signal.SIGHUP - 1) & 1)


def wait_until(cond: Callable[[], bool], timeout: float, poll: float = 0.02) -> bool:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            return False
        time.sleep(poll)
    return True


class Launch:
    """One `huygens-rig run` of the soak, its output and its processes."""

    def __init__(self, argv: list[str], tag: str) -> None:
        env = {**os.environ, TAG: tag, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
        self.tag = tag
        self.start = time.monotonic()
        self.proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, text=True, env=env,
                                     start_new_session=True)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._pump, daemon=True)
        self._reader.start()

    def _pump(self) -> None:
        assert self.proc.stdout is not None
        for line in iter(self.proc.stdout.readline, ""):
            self.lines.append(line.rstrip("\n"))

    def nodes(self) -> dict[str, int]:
        return {name: pid for pid, name in tagged(self.tag).items() if name != "launcher"}

    def text(self) -> str:
        return "\n".join(self.lines)

    def printed(self, pattern: str) -> bool:
        return any(re.search(pattern, line) for line in list(self.lines))


def strike(run: Launch, kind: str, target: str, at: float, rng: random.Random) -> str:
    """Carry out the fault `at` s after the launch (mid-run kinds: after the nodes are up);
    what was hit, '' if the run had ended before it."""
    if kind == "none":
        return "-"
    if kind == "int-start":
        wait_until(lambda: catches_hup(run.proc.pid) or run.proc.poll() is not None, 30)
    else:
        wait_until(lambda: len(run.nodes()) == len(NODES) or run.proc.poll() is not None, 60)
    at += time.monotonic() - run.start
    if kind == "int-end":
        # During shutdown: once the summary has been printed, the nodes are closing.
        if not wait_until(lambda: run.printed(r'"pairs"') or run.proc.poll() is not None, 120):
            return ""
    else:
        left = at - (time.monotonic() - run.start)
        wait_until(lambda: run.proc.poll() is not None, max(0.0, left))
    if run.proc.poll() is not None:
        return ""
    if kind in ("int-start", "int-mid", "int-end"):
        run.proc.send_signal(signal.SIGINT)
        return "launcher"
    if kind == "hup":
        run.proc.send_signal(signal.SIGHUP)
        return "launcher"
    if kind in ("kill-launcher", "stop-launcher"):
        pid = run.proc.pid
    else:
        pid = run.nodes().get(target, 0)
        if not pid:
            return ""
    if kind.startswith("kill"):
        os.kill(pid, signal.SIGKILL)
    else:
        os.kill(pid, signal.SIGSTOP)
        time.sleep(rng.uniform(*STALL))  # the fault itself is a stall of this length
        os.kill(pid, signal.SIGCONT)
    return target if kind.endswith("node") else "launcher"


def expected_codes(kind: str, hit: str) -> set[int]:
    if hit == "":  # the run had already ended before the fault: a clean run
        return {0}
    return {
        "none": {0}, "stop-node": {0}, "stop-launcher": {0},
        "kill-launcher": {-signal.SIGKILL},
        "int-start": {130}, "int-mid": {130}, "int-end": {130},
        "hup": {129},
        "kill-node": {1},
    }[kind]


def read_impacts(bag: Path, failures: list[str]) -> dict[str, list[int]] | None:
    """The bag's impacts per clock; a bag without its summary is repaired first."""
    from huygens_ros.bag.reader import open_bag
    from huygens_ros.errors import HuygensError
    from huygens_ros.ros import cdr

    rig = str(Path(sys.executable).parent / "huygens-rig")
    try:
        reader = open_bag(bag)
    except HuygensError:
        fixed = subprocess.run([rig, "repair", str(bag)], capture_output=True, text=True,
                               timeout=120, stdin=subprocess.DEVNULL)
        if fixed.returncode != 0:
            failures.append(f"repair failed: {fixed.stderr.strip()[-300:]}")
            return None
        try:
            reader = open_bag(bag)
        except HuygensError as e:
            failures.append(f"repaired bag unreadable: {e}")
            return None
    out: dict[str, list[int]] = {"clock_1": [], "clock_2": []}
    for _, _, _, raw in reader.messages(["/wall/impacts"]):
        name, stamp = cdr.parse_header(raw)
        out[name].append(stamp)
    return out


def check_impacts(got: dict[str, list[int]], want: dict[str, list[int]], *, whole: bool,
                  lost: str | None, failures: list[str]) -> None:
    if lost is not None:
        # Up to the dead clock's last knock the run is the exact model's; after it, the
        # survivor runs free, which the core does not model.
        last = got[lost][-1] if got[lost] else 0
        got = {k: [s for s in v if s <= last] for k, v in got.items()}
        want = {k: [s for s in v if s <= last] for k, v in want.items()}
    for name in want:
        g, w = got.get(name, []), want[name]
        if g != w[: len(g)]:
            first = next((i for i, (a, b) in enumerate(zip(g, w, strict=False)) if a != b),
                         min(len(g), len(w)))
            failures.append(f"{name}'s impacts leave the core's run at impact {first}")
        elif whole and lost is None and len(g) != len(w):
            failures.append(f"{name}: {len(g)} impacts in the bag, the core has {len(w)}")


def one_run(k: int, *, periods: int, seed: int, rate: float, workdir: Path,
            bound: float) -> Outcome:
    rng = random.Random(f"{seed}/{k}")
    kind = KINDS[k % len(KINDS)] if k < len(KINDS) else rng.choice(KINDS)
    target = rng.choice(NODES)
    duration = periods * 1.4 / rate  # of the paced run, start-up excluded
    # Start-up faults count from the launch, the others from when every node is up.
    at = rng.uniform(0.0, 1.0) if kind == "int-start" else rng.uniform(0.1, 0.8 * duration)
    # Start-up: from when the entry point has its handler (Python's own start-up, a few
    # tens of ms, is before any of this project's code runs).
    run_seed = rng.randrange(1, 2**31)
    cfg = write_config(workdir / f"run{k}.yaml", run_seed)
    bag = workdir / f"bag{k}"
    tag = f"{os.getpid()}-{k}-{time.time_ns()}"
    argv = [str(Path(sys.executable).parent / "huygens-rig"), "run", "--config", str(cfg),
            "--periods", str(periods), "--rate", str(rate), "--record", str(bag)]
    run = Launch(argv, tag)
    hit = strike(run, kind, target, at, rng)
    out = Outcome(k, kind, hit or "(ended before the fault)", round(at, 3))
    ended = wait_until(lambda: run.proc.poll() is not None, bound)
    out.seconds = round(time.monotonic() - run.start, 2)
    if not ended:
        out.failures.append(f"did not end within {bound:.0f} s")
        os.killpg(run.proc.pid, signal.SIGKILL)
        run.proc.wait()
    out.code = run.proc.returncode
    if not wait_until(lambda: not tagged(tag), ORPHAN_BOUND):
        left = tagged(tag)
        out.failures.append(f"left running: {sorted(left.values())}")
        for pid in left:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    run._reader.join(timeout=5)
    if out.code not in expected_codes(kind, hit):
        out.failures.append(f"exit code {out.code}, expected {sorted(expected_codes(kind, hit))}")
    lost = hit if kind == "kill-node" and hit.startswith("clock_") else None
    if kind == "kill-node" and hit and hit not in run.text():
        out.failures.append(f"the launcher's output does not name {hit}")
    if "Traceback" in run.text():
        out.failures.append("a traceback was printed")
    got = read_impacts(bag, out.failures) if bag.exists() else None
    if got is None and not out.failures and out.code == 0:
        out.failures.append("no bag")  # a run stopped before the recorder opened has none
    if got is not None:
        out.impacts = sum(len(v) for v in got.values())
        whole = out.code == 0
        check_impacts(got, core_impacts(periods, run_seed), whole=whole, lost=lost,
                      failures=out.failures)
    if out.failures:
        (workdir / f"run{k}.log").write_text(run.text())
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="huygens-rig bench faults", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=cli_args.integer(1), default=27)
    ap.add_argument("--periods", type=cli_args.integer(50), default=600)
    ap.add_argument("--rate", type=cli_args.number(1.0, ""), default=300.0,
                    help="simulated/real time of each run (paced, so a fault lands mid-run)")
    ap.add_argument("--seed", type=cli_args.integer(0), default=0)
    ap.add_argument("--only", type=cli_args.integer(0), default=None,
                    help="repeat run K of this seed alone")
    ap.add_argument("--bound", type=cli_args.number(10.0, ""), default=90.0,
                    help="s a run may take before it counts as a hang")
    ap.add_argument("--out", type=Path, default=None, help="write the results as JSON here")
    args = ap.parse_args(argv)
    indices = [args.only] if args.only is not None else list(range(args.runs))
    outcomes = []
    with tempfile.TemporaryDirectory(prefix="huygens-soak-") as tmp:
        for k in indices:
            o = one_run(k, periods=args.periods, seed=args.seed, rate=args.rate,
                        workdir=Path(tmp), bound=args.bound)
            outcomes.append(o)
            status = "ok" if not o.failures else "FAIL: " + "; ".join(o.failures)
            print(f"run {k:3d} {o.kind:13s} {o.target:24s} at {o.at:6.2f} s  exit {o.code!s:4s}"
                  f" {o.seconds:6.1f} s  {o.impacts:5d} impacts  {status}", flush=True)
            if o.failures:
                kept = Path(tempfile.mkdtemp(prefix=f"huygens-soak-failed-{k}-"))
                for p in Path(tmp).glob(f"*{k}*"):
                    os.replace(p, kept / p.name)
                print(f"         kept in {kept}", flush=True)
    kinds = Counter(o.kind for o in outcomes)
    failed = [o for o in outcomes if o.failures]
    by_kind = ", ".join(f"{k} {kinds[k]}" for k in KINDS if kinds[k])
    print(f"faults: {len(outcomes)} runs; {by_kind}")
    print(f"faults: {len(outcomes) - len(failed)} passed, {len(failed)} failed")
    if args.out is not None:
        args.out.write_text(json.dumps([asdict(o) for o in outcomes], indent=1))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
