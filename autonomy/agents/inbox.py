"""What a process's nodes hear over Zenoh: each node's :class:`Inbox`, and the :class:`Fanout` that holds the
process's subscriptions, counts what arrives and decodes each sample once for every node that wants it."""

from __future__ import annotations

import socket
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from seasar.autonomy.agents.profile import Profile
from seasar.bridges.zenoh import keys
from seasar.bridges.zenoh.codecs import Clock, Sync, decode_key


@dataclass
class Inbox:
    """Messages delivered by Zenoh callbacks (other threads), kept until a period consumes them.

    An arrival writes a byte to :attr:`wake_r`'s pair, so a node can ``select`` on its MAVLink socket and
    its inbox together, while :attr:`want` is set: the node is at a period's end waiting for Zenoh inputs
    (the simulator's clock, its counted frames, the peers' markers). Otherwise arrivals are only queued;
    they are taken by their stamps at the period's end, so fewer wake-ups change no input.
    """

    lock: threading.Lock = field(default_factory=threading.Lock)
    pending: deque = field(default_factory=deque)  # (stamp_ns, key, seq, msg)
    clocks: dict[int, Clock] = field(default_factory=dict)
    syncs: dict[str, Sync] = field(default_factory=dict)  # vehicle -> its latest Sync
    received: dict[str, int] = field(default_factory=dict)  # key -> messages received on it
    seq: int = 0
    decode_errors: int = 0
    want: bool = True  # wake the node on every arrival (set and cleared under the lock)
    profile: Profile | None = None  # times the decoding of each sample, per message kind

    def __post_init__(self) -> None:
        self.wake_r, self._wake_w = socket.socketpair()
        self.wake_r.setblocking(False)
        self._wake_w.setblocking(False)

    def _wake(self) -> None:
        try:
            self._wake_w.send(b"\0")
        except (BlockingIOError, OSError):
            pass  # already signalled (buffer full) or closing

    def drain_wake(self) -> None:
        try:
            while self.wake_r.recv(4096):
                pass
        except (BlockingIOError, OSError):
            pass

    def close(self) -> None:
        self.wake_r.close()
        self._wake_w.close()

    def on_sample(self, key: str, payload: bytes) -> None:
        """A sample of one of this inbox's own subscriptions: decode it and keep it."""
        t0 = time.perf_counter() if self.profile is not None else 0.0
        try:
            msg = decode_key(key, payload)
        except Exception:  # noqa: BLE001 - a malformed payload is dropped and counted, never raised
            self.undecodable()
            return
        if self.profile is not None:
            self.profile.received(key, len(payload), time.perf_counter() - t0)
        self.deliver(key, msg)

    def undecodable(self) -> None:
        with self.lock:
            self.decode_errors += 1

    def deliver(self, key: str, msg: Any, counted: bool = False) -> None:
        """Keep a decoded message (a :class:`Fanout` decodes once for every inbox of its process);
        ``counted``: its arrival was already counted (:meth:`arrived`) when it came in undecoded."""
        with self.lock:
            if isinstance(msg, Clock):
                self.clocks[msg.stamp_ns] = msg
            elif isinstance(msg, Sync):
                old = self.syncs.get(msg.vehicle)
                if old is None or msg.stamp_ns > old.stamp_ns:
                    self.syncs[msg.vehicle] = msg
            else:
                self.seq += 1
                self.pending.append((msg.stamp_ns, key, self.seq, msg))
                if not counted:
                    self.received[key] = self.received.get(key, 0) + 1
            wake = self.want and not counted
        if wake:
            self._wake()

    def take(self, sim_upto_ns: int, agent_before_ns: int) -> list[tuple[str, Any]]:
        """Remove and return, in a deterministic order, the simulator's messages stamped <= ``sim_upto_ns``
        and the agents' messages stamped < ``agent_before_ns``."""
        with self.lock:
            keep, out = deque(), []
            for item in self.pending:
                stamp, key = item[0], item[1]
                lim_ok = stamp <= sim_upto_ns if key.startswith("sar/sim/") else stamp < agent_before_ns
                (out if lim_ok else keep).append(item)
            self.pending = keep
        out.sort(key=lambda it: (it[0], it[1], it[2]))
        return [(k, m) for _, k, _, m in out]


class Fanout:
    """The Zenoh subscriptions of the nodes that share a process (and its session): one subscriber per key
    expression, each sample decoded once and handed to every inbox subscribed to that expression, in the
    order they subscribed. Per-node subscribers would have Zenoh call back, and the codec decode, once per
    node: with a fleet's agents in one process, most of their receiving.

    The inboxes share the decoded message, so its arrays are made read-only: a brain that wrote into a
    peer's map would otherwise change what the other nodes of the process see.
    """

    def __init__(self, session: Any, profile: Profile | None = None) -> None:
        self.session = session
        self.profile = profile
        self._inboxes: dict[str, list[Inbox]] = {}
        self._subs: list[Any] = []
        self._lock = threading.Lock()
        self._raw: deque = deque()  # (targets, key, payload) in arrival order, not decoded yet
        # Per subscribed expression, per key: messages arrived (decoded or not), one count for all the
        # inboxes on that expression. A period waiting for a message is ready once it has arrived: the
        # fanout decodes it before the period takes its inputs.
        self.counts: dict[str, dict[str, int]] = {}
        self.wake_r, self._wake_w = socket.socketpair()  # readable while something waits to be decoded
        self.wake_r.setblocking(False)
        self._wake_w.setblocking(False)

    @staticmethod
    def decoded_at_once(key: str) -> bool:
        """The simulator's clock and the agents' markers: what tells a node that a period is ready."""
        return key.endswith("/sync") or key == keys.clock()

    def subscribe(self, expr: str, inbox: Inbox) -> None:
        targets = self._inboxes.get(expr)
        if targets is None:
            targets = self._inboxes[expr] = []
            self.counts[expr] = {}
            self._subs.append(self.session.declare_subscriber(
                expr, lambda s, e=expr, t=targets: self._on_sample(t, e, str(s.key_expr), s.payload.to_bytes())))  # fmt: skip
        targets.append(inbox)

    def _on_sample(self, targets: list[Inbox], expr: str, key: str, payload: bytes) -> None:
        """A Zenoh callback (another thread): clocks and markers are decoded at once; every other message
        is counted and queued as it came, for :meth:`settle` to decode on the nodes' thread when it has no
        period to run. Decoding here would take the interpreter from a period running on that thread."""
        if self.decoded_at_once(key):
            self._decode(targets, key, payload, counted=False)
            return
        targets = list(targets)
        with self._lock:
            first = not self._raw
            self._raw.append((targets, key, payload))
            counts = self.counts[expr]
            counts[key] = counts.get(key, 0) + 1
        for ib in targets:  # a node at a period's end waiting for inputs: it may be this one
            if ib.want:
                ib._wake()
        if first:
            try:
                self._wake_w.send(b"\0")
            except (BlockingIOError, OSError):
                pass  # already signalled, or closing

    def settle(self) -> None:
        """Decode what has come in, in arrival order, and hand it to its inboxes."""
        try:
            while self.wake_r.recv(4096):
                pass
        except (BlockingIOError, OSError):
            pass
        while True:
            with self._lock:
                if not self._raw:
                    return
                targets, key, payload = self._raw.popleft()
            self._decode(targets, key, payload, counted=True)

    def _decode(self, targets: list[Inbox], key: str, payload: bytes, counted: bool) -> None:
        t0 = time.perf_counter() if self.profile is not None else 0.0
        try:
            msg = decode_key(key, payload)
        except Exception:  # noqa: BLE001 - a malformed payload is dropped and counted, never raised
            for ib in targets:
                ib.undecodable()
            return
        if self.profile is not None:
            self.profile.received(key, len(payload), time.perf_counter() - t0)
        if len(targets) > 1:
            _freeze_arrays(msg)
        for ib in list(targets):
            ib.deliver(key, msg, counted)

    def close(self) -> None:
        for s in self._subs:
            try:
                s.undeclare()
            except Exception:  # noqa: BLE001 - the session may already be closed
                pass
        self._subs.clear()
        self.wake_r.close()
        self._wake_w.close()


def _freeze_arrays(msg: Any) -> None:
    for v in vars(msg).values() if hasattr(msg, "__dict__") else ():
        if isinstance(v, np.ndarray):
            v.setflags(write=False)
