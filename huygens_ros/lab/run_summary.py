"""The run's summary: the analysis's findings with what the analyzer node knows of the
run (complete, exact, why not, the messages), and writing it to its files.

Pure (no rclpy).
"""

from __future__ import annotations

from collections.abc import Collection, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

__all__ = ["run_summary", "summary_paths", "write_summary"]


def run_summary(analysis: dict[str, Any], *, complete: bool, revived: bool,
                untrusted: Sequence[str], run: dict[str, Any], counts: Mapping[str, int],
                deterministic: Collection[str]) -> dict[str, Any]:
    """`analysis` (an Analyzer's summary, extended in place) with the run's verdicts.

    complete False: interrupted before the run's end, or a lost clock came back (its
    impacts after the loss were heard by no one).  exact False: some clock's events were
    not all taken into account by the others; "reason" says which and why (`untrusted`,
    in order).
    """
    analysis["complete"] = complete and not revived
    analysis["exact"] = not untrusted
    analysis["reason"] = "; ".join(untrusted) or None
    analysis["run"] = run
    # Protocol chatter (statuses, acks) depends on timing; the physics' topics do not.
    analysis["messages"] = {t: c for t, c in sorted(counts.items()) if t in deterministic}
    return analysis


def summary_paths(*, summary_file: str, record: str) -> list[Path]:
    """Where the summary goes: the file asked for, and summary.json in the bag."""
    targets = [Path(summary_file)] if summary_file else []
    if record:
        targets.append(Path(record) / "summary.json")
    return targets


def write_summary(text: str, paths: Iterable[Path]) -> None:
    """`text` (and a newline) to each path, atomically: a reader sees the old file or the
    whole new one, never half of it."""
    for path in paths:
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text(text + "\n")
        tmp.replace(path)
