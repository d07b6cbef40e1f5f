"""Where an agent process's time goes: wall and CPU time per part of the period, and per message kind received.

A :class:`Profile` is shared by the nodes of one process (``seasar agent --profile FILE``). Each node times
the parts of :meth:`Node.service <seasar.autonomy.agents.node.Node.service>`:

- ``mavlink``: receiving and parsing the vehicle's datagrams;
- ``check``: whether a period is due (every wake-up, a due one or not);
- ``wait``: a lockstep period's request is in, the inputs it needs (the simulator's clock, the peers'
  markers) are not: wall time from the request's arrival to the period's start;
- ``inputs``: decoding what is still undecoded and taking the period's messages from the inbox, in order;
- ``brain``: the brain's period (the policy, the planner, the scheduler included);
- ``state``: the node's telemetry state and its marker, built (queued, not yet put);
- ``answer``: the reply to the request, which releases the simulator;
- ``publish``: putting the period's messages on Zenoh, once the process has nothing more to answer.

Every Zenoh sample's decoding is timed per message kind (``uav/telemetry``, ``sim/clock``): clocks and
markers on Zenoh's threads as they arrive, the rest on the nodes' thread when it is idle (``Fanout``).
:meth:`Profile.write` saves it all as JSON with the span of simulated time covered, so figures can be given per simulated second.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

PARTS = ("mavlink", "check", "wait", "inputs", "brain", "state", "answer", "publish")


@dataclass
class Profile:
    parts: dict[str, list[float]] = field(default_factory=dict)  # "uav.brain" -> [calls, wall_s, cpu_s]
    inbound: dict[str, list[float]] = field(default_factory=dict)  # "uav/telemetry" -> [count, bytes, s]
    first_ns: int | None = None
    last_ns: int = 0
    periods: int = 0

    def add(self, kind: str, part: str, wall_s: float, cpu_s: float) -> None:
        row = self.parts.setdefault(f"{kind}.{part}", [0, 0.0, 0.0])
        row[0] += 1
        row[1] += wall_s
        row[2] += cpu_s

    def received(self, key: str, nbytes: int, decode_s: float) -> None:
        """One sample on ``key`` (``sar/uav/3/telemetry``), decoded in ``decode_s`` (called on Zenoh threads;
        a lost update under a race only blurs a figure)."""
        parts = key.split("/")
        kind = f"{parts[1]}/{parts[-1]}" if len(parts) >= 3 else key
        row = self.inbound.setdefault(kind, [0, 0, 0.0])
        row[0] += 1
        row[1] += nbytes
        row[2] += decode_s

    def period(self, t_ns: int) -> None:
        self.periods += 1
        if self.first_ns is None:
            self.first_ns = t_ns
        self.last_ns = max(self.last_ns, t_ns)

    def as_dict(self) -> dict:
        usage = os.times()
        return {
            "pid": os.getpid(),
            "sim_s": 0.0 if self.first_ns is None else (self.last_ns - self.first_ns) / 1e9,
            "periods": self.periods,
            "process_cpu_s": usage.user + usage.system,
            "parts": {k: {"calls": int(v[0]), "wall_s": v[1], "cpu_s": v[2]} for k, v in sorted(self.parts.items())},
            "inbound": {k: {"count": int(v[0]), "bytes": int(v[1]), "decode_s": v[2]}
                        for k, v in sorted(self.inbound.items())},
        }  # fmt: skip

    def write(self, path: str | Path) -> None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(json.dumps(self.as_dict(), indent=1) + "\n")


class Timer:
    """Times one part: ``with Timer(profile, "uav", "brain"):`` (a no-op when ``profile`` is None)."""

    __slots__ = ("profile", "kind", "part", "_w", "_c")

    def __init__(self, profile: Profile | None, kind: str, part: str) -> None:
        self.profile, self.kind, self.part = profile, kind, part

    def __enter__(self) -> Timer:
        if self.profile is not None:
            self._w, self._c = time.perf_counter(), time.thread_time()
        return self

    def __exit__(self, *exc: object) -> None:
        if self.profile is not None:
            self.profile.add(
                self.kind, self.part, time.perf_counter() - self._w, time.thread_time() - self._c
            )
