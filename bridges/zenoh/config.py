"""The one Zenoh session-config builder: every session in the code base, its tests and examples comes from here.

Zenoh's built-in default configuration scouts by UDP multicast on 224.0.0.224 over the real network
interface. That is forbidden in this project, so nothing outside this module may call ``zenoh.open`` or
``zenoh.Config`` (a test scans the tree). What this module builds instead:

* **peer mode** (the embedded default, :func:`peer_config`): multicast scouting off; gossip on but confined
  (``multihop: false``, so a peer only learns of peers one hop away, from the sessions it is linked to);
  listen on ``tcp/127.0.0.1:0`` (a free loopback port) unless told otherwise. A peer that is given
  ``connect`` endpoints still listens on loopback: a peer with no listen endpoint that connects to a hub
  does not receive the other leaves' data (seen with eclipse-zenoh 1.10 over loopback).
* **router mode** (:func:`router_config`): what ``seasar router`` runs for fleets spread over several
  machines; listens on ``tcp/127.0.0.1:7447`` unless told otherwise.

Multi-machine runs give endpoint lists (a scenario's ``[zenoh]`` table, or the command line's
``--zenoh-connect`` / ``--zenoh-listen``) to :class:`ZenohSettings`. Endpoints are Zenoh locators,
``<proto>/<host>:<port>`` (``tcp/10.0.0.5:7447``).

Topology on one machine: with multicast off nobody finds anybody by chance, so one process of a run (the
launcher or the world) is the **hub**, listening on a known loopback port (:func:`hub_settings`), and
every other process is a **leaf** that connects to it (:func:`leaf_settings`); gossip then links the
leaves directly. :func:`free_loopback_endpoint` picks the hub's port.

Typical use::

    from seasar.bridges.zenoh.config import open_session, ZenohSettings

    with open_session() as session:                       # loopback peer
        ...
    with open_session(ZenohSettings(connect=("tcp/127.0.0.1:7447",))) as session:
        ...
"""

from __future__ import annotations

import contextlib
import json
import re
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

if TYPE_CHECKING:  # pragma: no cover
    import zenoh

LOOPBACK_LISTEN = "tcp/127.0.0.1:0"
"""The default listen endpoint of a peer: any free TCP port on loopback."""

DEFAULT_ROUTER_ENDPOINT = "tcp/127.0.0.1:7447"
"""The default endpoint of ``seasar router`` (Zenoh's registered port, on loopback)."""

_PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws", "unixsock-stream")
_ENDPOINT_RE = re.compile(r"^(?P<proto>[a-z-]+)/(?P<addr>[^#?]+)(?P<rest>[?#].*)?$")

Mode = Literal["peer", "router"]


class EndpointError(ValueError):
    """A malformed Zenoh endpoint (locator) string."""


def check_endpoint(endpoint: str) -> str:
    """Validate one locator ``<proto>/<host>:<port>`` and return it unchanged; raise :class:`EndpointError`."""
    m = _ENDPOINT_RE.match(endpoint.strip())
    if not m or m.group("proto") not in _PROTOCOLS:
        raise EndpointError(
            f"bad Zenoh endpoint {endpoint!r}: expected <proto>/<host>:<port> with proto in {', '.join(_PROTOCOLS)}"
        )
    addr = m.group("addr")
    if m.group("proto") != "unixsock-stream":
        port = re.search(r":(\d{1,5})$", addr)
        if not port:
            raise EndpointError(f"bad Zenoh endpoint {endpoint!r}: missing :<port>")
        if int(port.group(1)) > 65535:
            raise EndpointError(f"bad Zenoh endpoint {endpoint!r}: the port must lie in 0-65535")
    return endpoint.strip()


def is_loopback(endpoint: str) -> bool:
    """Whether a locator stays on this machine (127.0.0.0/8, ``localhost``, ``[::1]`` or a unix socket)."""
    m = _ENDPOINT_RE.match(endpoint)
    if not m:
        return False
    if m.group("proto") == "unixsock-stream":
        return True
    host = m.group("addr").rsplit(":", 1)[0]
    return host.startswith("127.") or host in ("localhost", "[::1]")


@dataclass(frozen=True)
class ZenohSettings:
    """What a session needs to know about the network; the defaults are the loopback-only embedded peer.

    ``listen = None`` means the mode's default (``tcp/127.0.0.1:0`` for a peer, ``tcp/127.0.0.1:7447``
    for a router); an explicit empty tuple means "listen nowhere" (allowed only for a peer with ``connect``
    endpoints, and then it will not receive data relayed between other peers).
    """

    mode: Mode = "peer"
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if self.mode not in ("peer", "router"):
            raise EndpointError(f"bad Zenoh mode {self.mode!r}: expected 'peer' or 'router'")
        for e in self.connect + (self.listen or ()):
            check_endpoint(e)
        if self.listen == () and not self.connect:
            raise EndpointError("a Zenoh session with no listen and no connect endpoint reaches nobody")

    @property
    def listen_endpoints(self) -> tuple[str, ...]:
        """The listen endpoints actually used (the mode's default when ``listen`` is None)."""
        if self.listen is not None:
            return self.listen
        return (DEFAULT_ROUTER_ENDPOINT,) if self.mode == "router" else (LOOPBACK_LISTEN,)

    @property
    def loopback_only(self) -> bool:
        """True when every endpoint, listen and connect, stays on this machine."""
        return all(is_loopback(e) for e in self.connect + self.listen_endpoints)


def free_loopback_endpoint() -> str:
    """``tcp/127.0.0.1:<port>`` with a port that was free a moment ago (for a run's hub)."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def hub_settings(endpoint: str, connect: Sequence[str] = ()) -> ZenohSettings:
    """The hub of a run: a peer listening on ``endpoint`` (and connecting to ``connect``, e.g. a router)."""
    return ZenohSettings("peer", tuple(connect), (check_endpoint(endpoint),))


def leaf_settings(hub_endpoint: str, listen: Sequence[str] | None = None) -> ZenohSettings:
    """A leaf of a run: connects to the hub, listens on loopback (``tcp/127.0.0.1:0``) unless told otherwise."""
    return ZenohSettings("peer", (check_endpoint(hub_endpoint),), None if listen is None else tuple(listen))


def config_dict(settings: ZenohSettings | None = None) -> dict[str, Any]:
    """The JSON5 configuration tree for ``settings`` (a plain dict; what :func:`build_config` loads)."""
    s = settings or ZenohSettings()
    return {
        "mode": s.mode,
        "connect": {"endpoints": list(s.connect)},
        "listen": {"endpoints": list(s.listen_endpoints)},
        "scouting": {
            "multicast": {"enabled": False, "listen": False},
            "gossip": {"enabled": True, "multihop": False},
        },
    }


def build_config(settings: ZenohSettings | None = None) -> zenoh.Config:
    """The ``zenoh.Config`` for ``settings`` (default: loopback peer). The only place a Config is made."""
    import zenoh

    return zenoh.Config.from_json5(json.dumps(config_dict(settings)))


def peer_config(connect: Sequence[str] = (), listen: Sequence[str] | None = None) -> zenoh.Config:
    """A peer-mode config (see :func:`build_config`)."""
    return build_config(ZenohSettings("peer", tuple(connect), None if listen is None else tuple(listen)))


def router_config(listen: Sequence[str] | None = None, connect: Sequence[str] = ()) -> zenoh.Config:
    """A router-mode config listening on ``listen`` (default ``tcp/127.0.0.1:7447``)."""
    return build_config(ZenohSettings("router", tuple(connect), None if listen is None else tuple(listen)))


def open_raw(settings: ZenohSettings | None = None) -> zenoh.Session:
    """Open a session from ``settings``; the caller must ``close()`` it. Prefer :func:`open_session`."""
    import zenoh

    return zenoh.open(build_config(settings))


@contextlib.contextmanager
def open_session(settings: ZenohSettings | None = None) -> Iterator[zenoh.Session]:
    """Context manager: a session built from ``settings`` (default: loopback peer), closed on exit."""
    session = open_raw(settings)
    try:
        yield session
    finally:
        session.close()
