"""Typed publish/subscribe over a Zenoh session: keys from :mod:`.keys`, payloads from :mod:`.codecs`.

::

    from seasar.bridges.zenoh import bus, keys
    from seasar.bridges.zenoh.config import open_session

    with open_session() as s:
        pub = bus.Publisher(s, keys.probmap("uav", 3))
        pub.put(ProbMap(stamp_ns, n_pos, n_neg, 100.0))
        sub = bus.subscribe(s, keys.all_of_stream("uav", "probmap"), lambda key, msg: ...)

Publishers are reliable and block rather than drop when a queue is full, so the recorder and lockstep runs
see every message. Zenoh runs callbacks on its own threads and swallows their exceptions: :func:`subscribe`
reports them on stderr with the key, and keeps the subscription alive.
"""

from __future__ import annotations

import sys
import time
import traceback
from collections.abc import Callable
from typing import Any

import zenoh

from seasar.bridges.zenoh import codecs, keys


class Publisher:
    """A declared publisher for one concrete key; ``put`` encodes with the key's codec (type-checked)."""

    def __init__(
        self, session: zenoh.Session, key: str, express: bool = False, remote_only: bool = False
    ) -> None:
        """``express``: each put leaves at once instead of waiting to fill a batch with what follows (for
        the message a lockstep period waits on at once: the simulator's clock). ``remote_only``: the
        session's own subscribers are not sent the puts (the caller hands them over itself)."""
        self.key = key
        self.codec = codecs.codec_for_key(key)
        self._pub = session.declare_publisher(
            key,
            congestion_control=zenoh.CongestionControl.BLOCK,
            reliability=zenoh.Reliability.RELIABLE,
            express=express,
            allowed_destination=zenoh.Locality.REMOTE if remote_only else None,
        )

    def put(self, msg: Any) -> None:
        self._pub.put(self.codec.encode(msg))

    def put_bytes(self, payload: bytes) -> None:
        """Publish an already encoded payload (a replay, a relay)."""
        self._pub.put(payload)

    @property
    def matching(self) -> bool:
        """Whether some subscriber on the fabric matches this key."""
        return bool(self._pub.matching_status.matching)

    def wait_matching(self, timeout_s: float = 10.0) -> bool:
        """Block (wall time, for start-up only) until a subscriber matches; False on timeout."""
        t_end = time.monotonic() + timeout_s
        while not self.matching:
            if time.monotonic() > t_end:
                return False
            time.sleep(0.01)
        return True

    def undeclare(self) -> None:
        self._pub.undeclare()


def put(session: zenoh.Session, key: str, msg: Any) -> None:
    """One-off publication of ``msg`` on ``key`` (prefer a :class:`Publisher` for a repeated stream)."""
    session.put(key, codecs.encode(key, msg), congestion_control=zenoh.CongestionControl.BLOCK)


class TruthAccessError(PermissionError):
    """A subscription that would receive ground truth (``sar/sim/truth/**``) without ``allow_truth``."""


def touches_truth(key_expr: str) -> bool:
    """Whether a key expression intersects ``sar/sim/truth/**`` (``sar/**`` does, ``sar/uav/*/probmap`` not)."""
    return zenoh.KeyExpr(key_expr).intersects(zenoh.KeyExpr(keys.TRUTH_ALL))


def subscribe(
    session: zenoh.Session,
    key_expr: str,
    callback: Callable[[str, Any], None],
    *,
    raw: bool = False,
    allow_truth: bool = False,
) -> zenoh.Subscriber:
    """Subscribe to ``key_expr``; ``callback(key, msg)`` runs on a Zenoh thread for every sample.

    ``msg`` is the decoded message, or the payload ``bytes`` when ``raw`` (the recorder's case). A sample
    whose callback raises (an undecodable payload, a key outside the name tree) is reported on stderr.
    Ground truth is out of bounds for agents: a ``key_expr`` that intersects ``sar/sim/truth/**`` raises
    :class:`TruthAccessError` unless ``allow_truth`` (the recorder, metrics, the simulator's own tools).
    """
    if not allow_truth and touches_truth(key_expr):
        raise TruthAccessError(f"{key_expr!r} reaches ground truth ({keys.TRUTH_ALL}); pass allow_truth=True")

    def on_sample(sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        try:
            payload = sample.payload.to_bytes()
            callback(key, payload if raw else codecs.decode_key(key, payload))
        except Exception:  # Zenoh would swallow it silently
            print(f"seasar: error in subscriber callback for {key}:", file=sys.stderr)
            traceback.print_exc(file=sys.stderr)

    return session.declare_subscriber(key_expr, on_sample)


__all__ = ["Publisher", "TruthAccessError", "put", "subscribe", "touches_truth"]
