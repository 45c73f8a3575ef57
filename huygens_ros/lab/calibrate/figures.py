"""The fit drawn: the data against the calibrated twin (a record of the same cycles).

fit_delay.png: clock 2's delay behind clock 1 in periods over time; fit_periods.png:
each clock's running-average period (window ``WINDOW``) over time.  Small PNGs.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from huygens_ros.lab.calibrate.data import Record

WINDOW = 100
DPI = 72
SIZE = (7.0, 3.2)


def _hours(t: np.ndarray) -> np.ndarray:
    return t / 3600.0


def delay_figure(path: Path, data: Record, twin: Record) -> None:
    fig, ax = plt.subplots(figsize=SIZE, dpi=DPI)
    for rec, label, style in ((data, "data", "-"), (twin, "calibrated twin", "--")):
        cycles, d = rec.delay(1)
        t = rec.dense(0)[cycles]
        ax.plot(_hours(t), d, style, lw=0.8, label=label)
    ax.set_xlabel("time (h)")
    ax.set_ylabel("delay of clock 2 (periods)")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _running(rec: Record, k: int) -> tuple[np.ndarray, np.ndarray]:
    t = rec.dense(k)
    if len(t) <= WINDOW:
        return np.empty(0), np.empty(0)
    p = (t[WINDOW:] - t[:-WINDOW]) / WINDOW
    ok = ~np.isnan(p)
    return t[WINDOW:][ok], p[ok]


def periods_figure(path: Path, data: Record, twin: Record) -> None:
    fig, axes = plt.subplots(1, data.clocks, figsize=SIZE, dpi=DPI, sharey=True)
    for k, ax in enumerate(np.atleast_1d(axes)):
        for rec, label, style in ((data, "data", "-"), (twin, "calibrated twin", "--")):
            t, p = _running(rec, k)
            ax.plot(_hours(t), p, style, lw=0.8, label=label)
        ax.set_title(f"clock_{k + 1}: period, running mean of {WINDOW}", fontsize=9)
        ax.set_xlabel("time (h)")
        ax.grid(alpha=0.3)
    np.atleast_1d(axes)[0].set_ylabel("period (s)")
    np.atleast_1d(axes)[0].legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
