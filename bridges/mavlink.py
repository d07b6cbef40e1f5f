"""MAVLink 2 over UDP: one system (sysid, component 1) on one socket, for vehicles and their clients.

Wraps pymavlink's generated ``ardupilotmega`` dialect (pure-Python parsing, robust mode). A vehicle binds a
fixed port and answers every peer that has sent it a datagram (as ArduPilot SITL's ``udpin`` does); a client
binds an ephemeral port and talks to one remote. Garbage and truncated datagrams are counted and dropped,
never raised.
"""

from __future__ import annotations

import socket
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

mav = mavlink2  # re-export: message classes and enums (mav.MAV_CMD_NAV_TAKEOFF, ...)

RCVBUF_BYTES = 4 * 1024 * 1024  # bursts overflow the default buffer (measured: NOTES.md)
MAX_PEERS = 16


@dataclass
class LinkStats:
    rx_datagrams: int = 0
    rx_msgs: int = 0
    rx_bad: int = 0
    tx_msgs: int = 0
    tx_errors: int = 0
    peers_dropped: int = 0


@dataclass
class Peer:
    addr: tuple[str, int]
    sysid: int = 0
    compid: int = 0
    mav_type: int = -1
    last_heartbeat_ns: int = -1
    first_seen_order: int = 0
    extra: dict = field(default_factory=dict)


class MavlinkUdp:
    """A MAVLink 2 system on a non-blocking UDP socket.

    ``bind`` is ``(host, port)``; port 0 picks a free one (see :attr:`port`). With ``remote`` set, every
    message goes there; otherwise to every peer heard from (at most ``MAX_PEERS``, oldest dropped first).
    """

    def __init__(
        self,
        sysid: int,
        compid: int = 1,
        bind: tuple[str, int] = ("127.0.0.1", 0),
        remote: tuple[str, int] | None = None,
    ) -> None:
        self.sysid = sysid
        self.compid = compid
        self.mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        self.rx = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.rx.robust_parsing = True
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF_BYTES)
        except OSError:
            pass
        self.sock.bind(bind)
        self.sock.setblocking(False)
        self.remote = remote
        self.peers: dict[tuple[str, int], Peer] = {}
        self._order = 0
        self.stats = LinkStats()

    @property
    def port(self) -> int:
        return self.sock.getsockname()[1]

    def fileno(self) -> int:
        return self.sock.fileno()

    def close(self) -> None:
        self.sock.close()

    # Receive ----------------------------------------------------------------------------------------
    def recv_all(self, max_datagrams: int = 1000) -> list[tuple[object, tuple[str, int]]]:
        """Drain the socket; return ``[(message, sender)]`` of good messages, in arrival order."""
        out: list[tuple[object, tuple[str, int]]] = []
        for _ in range(max_datagrams):
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                self.stats.rx_bad += 1
                break
            self.stats.rx_datagrams += 1
            if self.remote is None:
                self._note_peer(addr)
            elif addr != self.remote:
                continue
            # A datagram holds whole frames: parse each on its own, so a truncated or hostile one cannot
            # leave bytes behind that corrupt the next sender's frames.
            rx = self.rx
            rx.buf = bytearray()
            rx.buf_index = 0
            rx.expected_length = mavlink2.HEADER_LEN_V1 + 2
            rx.have_prefix_error = False
            try:
                msgs = rx.parse_buffer(data) or []
            except Exception:  # noqa: BLE001 - a hostile datagram must never take the link down
                self.stats.rx_bad += 1
                self.rx = mavlink2.MAVLink(None, srcSystem=self.sysid, srcComponent=self.compid)
                self.rx.robust_parsing = True
                continue
            for m in msgs:
                if m.get_type() == "BAD_DATA":
                    self.stats.rx_bad += 1
                    continue
                self.stats.rx_msgs += 1
                out.append((m, addr))
        return out

    def _note_peer(self, addr: tuple[str, int]) -> None:
        if addr in self.peers:
            return
        if len(self.peers) >= MAX_PEERS:
            oldest = min(self.peers.values(), key=lambda p: p.first_seen_order)
            del self.peers[oldest.addr]
            self.stats.peers_dropped += 1
        self._order += 1
        self.peers[addr] = Peer(addr=addr, first_seen_order=self._order)

    # Send -------------------------------------------------------------------------------------------
    def send(self, msg: object, to: tuple[str, int] | None = None) -> None:
        """Pack ``msg`` with this system's ids and the next sequence number and send it."""
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        targets = [to] if to is not None else ([self.remote] if self.remote is not None else list(self.peers))
        for addr in targets:
            try:
                self.sock.sendto(buf, addr)
                self.stats.tx_msgs += 1
            except (BlockingIOError, InterruptedError):
                self.stats.tx_errors += 1  # socket buffer full: drop, as a radio would
            except OSError:
                self.stats.tx_errors += 1


def parse_connection(text: str) -> tuple[str, int]:
    """``udpout:HOST:PORT`` / ``udp:HOST:PORT`` / ``HOST:PORT`` -> ``(host, port)``; raises ValueError."""
    parts = text.split(":")
    if parts[0] in ("udpout", "udp", "udpin"):
        parts = parts[1:]
    if len(parts) != 2 or not parts[1].isdigit():
        raise ValueError(f"not a UDP MAVLink address: {text!r} (expected udpout:HOST:PORT)")
    return parts[0], int(parts[1])
