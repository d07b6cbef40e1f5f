"""The agents' radio in the SITL harness: what of its peers' messages a node hands its brain, and when.

Zenoh delivers every message (the lockstep barrier counts them all, so a run stays reproducible); the
scenario's link faults (``seasar.sitl.faults``) then decide, per receiver, which of the peers' messages
were lost on the air and which come late. A verdict depends only on the fault seed and the message's
identity (sender, receiver, key, stamp and its index on its key), never on arrival order or wall time.
Distance for a ``range`` impairment is from the sender's latest telemetry to the receiver's own position.

The simulator's own streams (the vehicle's sensors, the clock) and the lockstep markers are not radio
traffic and pass untouched. The brain never sees the plan: it only hears less, later.
"""

from __future__ import annotations

import heapq
import math
from typing import Any

from seasar.bridges.zenoh import keys
from seasar.bridges.zenoh.codecs import VehicleState
from seasar.sitl.faults import LinkModel


class Radio:
    def __init__(self, model: LinkModel, me: str) -> None:
        self.model = model
        self.me = me
        self.lost = 0
        self._where: dict[str, tuple[float, float]] = {}  # vehicle -> its latest reported position
        self._index: dict[str, int] = {}  # per key, messages judged so far
        self._held: list[tuple[int, int, str, Any]] = []  # (due_ns, order, key, message)
        self._order = 0

    def hear(self, inputs: list[tuple[str, Any]], now_ns: int, own_m: tuple[float, float] | None) -> list:
        """The inputs of the period ending at ``now_ns`` as the radio lets them through: lost ones dropped,
        late ones held until due (then handed over first, in the order they were due)."""
        out: list[tuple[str, Any]] = []
        for key, msg in inputs:
            parts = keys.parse_key(key)
            if parts.sim or parts.kind is None or parts.stream is keys.Stream.SYNC:
                out.append((key, msg))
                continue
            sender = f"{parts.kind.value}/{parts.vehicle_id}"
            if sender == self.me:
                out.append((key, msg))
                continue
            if isinstance(msg, VehicleState):
                self._where[sender] = (msg.north_m, msg.east_m)
            i = self._index[key] = self._index.get(key, 0) + 1
            at = self._where.get(sender)
            dist = None if at is None or own_m is None else math.hypot(at[0] - own_m[0], at[1] - own_m[1])
            stamp = int(getattr(msg, "stamp_ns", now_ns))
            v = self.model.judge(stamp / 1e9, (sender, self.me), dist, sender, self.me, key, stamp, i)
            if v.lost:
                self.lost += 1
                continue
            due = stamp + int(v.delay_s * 1e9)
            if v.delay_s > 0 and due > now_ns:
                self._order += 1
                heapq.heappush(self._held, (due, self._order, key, msg))
                continue
            out.append((key, msg))
        late = []
        while self._held and self._held[0][0] <= now_ns:
            _, _, key, msg = heapq.heappop(self._held)
            late.append((key, msg))
        return late + out


__all__ = ["Radio"]
