"""The photogate's progress report on ``/photogate/status``, named (pure, no rclpy).

The analyzer's sequencer releases a crossing only once nothing stamped before it can
still be on its way: the report says how far the gate has processed every clock (its
mark) and how many crossings of each clock it had sent by then.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from huygens_ros.sim.lockstep import ClockState, clock_state

GATE_HEAD = 3  # state, crossings, mark; then sent[N]


@dataclass(frozen=True, slots=True)
class GateStatus:
    state: ClockState  # RUNNING, or DONE once every clock is done and all it saw is sent
    crossings: int  # crossings published in all
    mark_ns: int  # every clock's motion up to here is processed
    sent: tuple[int, ...]  # crossings published per clock

    def encode(self) -> list[int]:
        return [int(self.state), self.crossings, self.mark_ns, *self.sent]

    @classmethod
    def decode(cls, data: Sequence[int], n: int) -> GateStatus:
        if len(data) != GATE_HEAD + n:
            raise ValueError(
                f"photogate status has {len(data)} numbers, expected {GATE_HEAD + n}")
        d = [int(x) for x in data]
        return cls(clock_state(d[0]), d[1], d[2], tuple(d[GATE_HEAD:]))

    @property
    def done(self) -> bool:
        return self.state == ClockState.DONE
