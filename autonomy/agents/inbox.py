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


class Waker:
    """A socket pair a thread can ``select`` on: :meth:`wake` makes :attr:`wake_r` readable (from any
    thread), :meth:`drain` empties it."""

    def __init__(self) -> None:
        self.wake_r, self._wake_w = socket.socketpair()
        self.wake_r.setblocking(False)
        self._wake_w.setblocking(False)

    def wake(self) -> None:
        try:
            self._wake_w.send(b"\0")
        except (BlockingIOError, OSError):
            pass  # already signalled (buffer full) or closing

    def drain(self) -> None:
        try:
            while self.wake_r.recv(4096):
                pass
        except (BlockingIOError, OSError):
            pass

    def close(self) -> None:
        self.wake_r.close()
        self._wake_w.close()


def undeclare_all(subs: list) -> None:
    """Undeclare Zenoh subscribers, whose session may already be closed."""
    for sub in subs:
        try:
            sub.undeclare()
        except Exception:  # noqa: BLE001 - the session may already be closed
            pass
    subs.clear()


@dataclass
class Inbox(Waker):
    """One node's messages, handed over by its process's :class:`Fanout`, kept until a period takes them.

    An arrival makes :attr:`wake_r` readable, so a node can ``select`` on its MAVLink socket and its inbox
    together, while :attr:`want` is set: the node is at a period's end waiting for Zenoh inputs (the
    simulator's clock, its counted frames, the peers' markers). Otherwise arrivals are only queued; they
    are taken by their stamps at the period's end, so fewer wake-ups change no input.
    """

    lock: threading.Lock = field(default_factory=threading.Lock)
    pending: deque = field(default_factory=deque)  # (stamp_ns, key, seq, msg)
    clocks: dict[int, Clock] = field(default_factory=dict)
    syncs: dict[str, Sync] = field(default_factory=dict)  # vehicle -> its latest Sync
    seq: int = 0
    decode_errors: int = 0
    want: bool = True  # wake the node on every arrival (set and cleared under the lock)

    def __post_init__(self) -> None:
        Waker.__init__(self)

    def undecodable(self) -> None:
        with self.lock:
            self.decode_errors += 1

    def deliver(self, key: str, msg: Any) -> None:
        """Keep a decoded message. A clock or a marker wakes a waiting node (it may be what the node waits
        for); any other message woke it when it arrived undecoded (:class:`Fanout` counts it then)."""
        with self.lock:
            marker = True
            if isinstance(msg, Clock):
                self.clocks[msg.stamp_ns] = msg
            elif isinstance(msg, Sync):
                old = self.syncs.get(msg.vehicle)
                if old is None or msg.stamp_ns > old.stamp_ns:
                    self.syncs[msg.vehicle] = msg
            else:
                marker = False
                self.seq += 1
                self.pending.append((msg.stamp_ns, key, self.seq, msg))
            wake = marker and self.want
        if wake:
            self.wake()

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


class Fanout(Waker):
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
        Waker.__init__(self)  # readable while something waits to be decoded
        # Per subscribed expression, per key: messages arrived (decoded or not), one count for all the
        # inboxes on that expression. A period waiting for a message is ready once it has arrived: the
        # fanout decodes it before the period takes its inputs.
        self.counts: dict[str, dict[str, int]] = {}
        # Vehicles whose agents share this process but not one session (keys: a session per agent). What
        # they publish is handed to the process's inboxes at once (deliver_local), as one shared session
        # hands its own puts to its own subscribers, and the router's copies of it are dropped.
        self.local_prefixes: tuple[str, ...] = ()
        self._local_exprs: dict[str, list[str]] = {}  # key -> our expressions it falls under
        # An agent restarted in the middle of a mission (rejoin) never hears what was published before it
        # subscribed: per key, how many messages the first clock or marker naming the key counted that had
        # not arrived here, so its periods wait only for what it can hear. Empty otherwise.
        self.rejoin = False
        self.before: dict[str, int] = {}

    @staticmethod
    def decoded_at_once(key: str) -> bool:
        """The simulator's clock and the agents' markers: what tells a node that a period is ready."""
        return key.endswith("/sync") or key == keys.clock()

    def subscribe(self, expr: str, inbox: Inbox, session: Any = None) -> None:
        """Hand ``expr``'s messages to ``inbox`` too. The first inbox on an expression declares its subscriber,
        on ``session`` (default: the fanout's): with keys each agent has a session of its own, whose
        certificate the router allows its own reads, and an expression several agents read is still
        received and decoded once for the process."""
        targets = self._inboxes.get(expr)
        if targets is None:
            targets = self._inboxes[expr] = []
            self.counts[expr] = {}
            self._subs.append((session or self.session).declare_subscriber(
                expr, lambda s, e=expr, t=targets: self._on_sample(t, e, str(s.key_expr), s.payload.to_bytes())))  # fmt: skip
        targets.append(inbox)

    def _on_sample(self, targets: list[Inbox], expr: str, key: str, payload: bytes) -> None:
        """A Zenoh callback (another thread): clocks and markers are decoded at once; every other message
        is counted and queued as it came, for :meth:`settle` to decode on the nodes' thread when it has no
        period to run. Decoding here would take the interpreter from a period running on that thread."""
        if self.local_prefixes and key.startswith(self.local_prefixes):
            return  # a co-located agent's own message, already delivered (only it may publish there)
        self._arrived(targets, expr, key, payload)

    def deliver_local(self, key: str, payload: bytes) -> None:
        """A message a co-located agent just put (on its own session): to every inbox here that reads it."""
        exprs = self._local_exprs.get(key)
        if exprs is None:
            import zenoh

            k = zenoh.KeyExpr(key)
            exprs = self._local_exprs[key] = [e for e in self._inboxes if zenoh.KeyExpr(e).intersects(k)]
        for e in exprs:
            self._arrived(self._inboxes[e], e, key, payload)

    def _arrived(self, targets: list[Inbox], expr: str, key: str, payload: bytes) -> None:
        if self.decoded_at_once(key):
            self._decode(targets, key, payload)
            return
        targets = list(targets)
        with self._lock:
            first = not self._raw
            self._raw.append((targets, key, payload))
            counts = self.counts[expr]
            counts[key] = counts.get(key, 0) + 1
        for ib in targets:  # a node at a period's end waiting for inputs: it may be this one
            if ib.want:
                ib.wake()
        if first:
            self.wake()

    def settle(self) -> None:
        """Decode what has come in, in arrival order, and hand it to its inboxes."""
        self.drain()
        while True:
            with self._lock:
                if not self._raw:
                    return
                targets, key, payload = self._raw.popleft()
            self._decode(targets, key, payload)

    def _decode(self, targets: list[Inbox], key: str, payload: bytes) -> None:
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
        if self.rejoin and isinstance(msg, Clock | Sync):
            self._note_before(msg.counts)
        for ib in list(targets):
            ib.deliver(key, msg)

    def _note_before(self, counts: dict[str, int]) -> None:
        with self._lock:
            for key, n in counts.items():
                if key not in self.before:
                    arrived = max((c.get(key, 0) for c in self.counts.values()), default=0)
                    self.before[key] = max(0, n - arrived)

    def close(self) -> None:
        undeclare_all(self._subs)
        Waker.close(self)


def _freeze_arrays(msg: Any) -> None:
    for v in vars(msg).values() if hasattr(msg, "__dict__") else ():
        if isinstance(v, np.ndarray):
            v.setflags(write=False)
