"""An agent paced by the wall clock (seasar agent without --lockstep / --paced): when its periods run and
how they are stamped (autonomy/agents/node.py ``Node._wall_period``)."""

from __future__ import annotations

from types import SimpleNamespace

from seasar.autonomy.agents import node as node_mod
from seasar.autonomy.agents.node import Node

P = 2_000_000_000  # the period [ns]


def _node() -> Node:
    n = Node.__new__(Node)  # only what the wall-clock pacing reads
    n.period_ns, n.last_period_ns, n._wall_due = P, -1, -1.0
    n.lockstep, n.wall_clock = False, True
    n.client = SimpleNamespace(target_system=0, vehicle_time_ms=-1, pending_sync=None)
    return n


def _run(n: Node) -> int | None:
    t = n.due_period()
    if t is not None:
        n.last_period_ns = t
    return t


def test_periods_run_on_wall_time_stamped_with_the_vehicle_clock(monkeypatch) -> None:
    clock = [100.0]  # the wall clock [s]
    monkeypatch.setattr(node_mod, "time", SimpleNamespace(monotonic=lambda: clock[0]))
    n = _node()
    assert _run(n) is None  # the vehicle not heard yet
    n.client.target_system = 1
    assert _run(n) == 0  # heard, no telemetry time yet: the first period at once, at 0
    clock[0] = 101.9
    assert _run(n) is None  # not a period of wall time yet
    n.client.vehicle_time_ms = 63_500  # a real autopilot's clock: 63.5 s since boot
    clock[0] = 102.0
    assert _run(n) == 62 * 10**9  # on the period grid of the vehicle's time
    clock[0] = 104.0  # the vehicle's telemetry stalled: one period on, not the same stamp again
    assert _run(n) == 64 * 10**9
    clock[0] = 111.0  # a late loop: one period now, then the next a period later (no burst)
    n.client.vehicle_time_ms = 72_100
    assert _run(n) == 72 * 10**9
    assert _run(n) is None
    clock[0] = 112.9
    assert _run(n) is None
    clock[0] = 113.0
    assert _run(n) == 74 * 10**9
