"""MAVLink 2 over UDP: one system (sysid, component 1) on one socket, for vehicles and their clients.

Wraps pymavlink's generated ``ardupilotmega`` dialect (pure-Python parsing, robust mode). A vehicle binds a
fixed port and answers every peer that has sent it a valid MAVLink message (as ArduPilot SITL's ``udpin``
does, minus the senders of garbage: they never become peers, so a flood of junk cannot evict a real client
or draw replies); a client binds an ephemeral port and talks to one remote. Garbage and truncated datagrams
are counted and dropped, never raised.

With a :class:`Signing` on the link (``link.signing``), every frame it sends is MAVLink 2 signed and every
frame it receives must carry a good signature and a fresh timestamp; anything else is counted and dropped
before it is parsed further, so it is never acted on and never makes its sender a peer (:class:`Signing`
says how, and where pymavlink's own check is not safe to use).
"""

from __future__ import annotations

import contextlib
import hashlib
import operator
import socket
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

mav = mavlink2  # re-export: message classes and enums (mav.MAV_CMD_NAV_TAKEOFF, ...)

RCVBUF_BYTES = 4 * 1024 * 1024  # bursts overflow the default buffer (measured: NOTES.md)
MAX_PEERS = 16
MAX_DATAGRAM_BYTES = 1200  # a batch's datagrams stay under a typical path MTU (1500) less headers


@dataclass
class LinkStats:
    rx_datagrams: int = 0
    rx_msgs: int = 0
    rx_bad: int = 0
    tx_msgs: int = 0
    tx_errors: int = 0
    peers_dropped: int = 0
    # Signing on: frames refused, by cause (Signing.accept).
    rx_unsigned: int = 0  # no signature (other than the messages allowed unsigned)
    rx_bad_signature: int = 0  # a signature that is not the link's key's
    rx_replayed: int = 0  # a timestamp not newer than its stream's, or a new stream a minute behind our clock
    rx_future: int = 0  # a timestamp more than FUTURE_WINDOW ahead of our clock
    rx_own_id: int = 0  # the receiver's own system and component ids: a reflection of its own frames
    rx_foreign: int = 0  # a sender that is not this link's ground station or onboard computer

    @property
    def rx_rejected(self) -> int:
        """Frames dropped by the signing check, all causes."""
        return sum(getattr(self, f"rx_{c}") for c in SIGNING_REFUSALS)

    def refusals(self) -> dict[str, int]:
        """The signing check's refusals by cause (the names of ``LinkStatus``'s counts)."""
        return {c: getattr(self, f"rx_{c}") for c in SIGNING_REFUSALS}


SIGNING_REFUSALS = ("unsigned", "bad_signature", "replayed", "future", "own_id", "foreign")
"""Why :meth:`Signing.accept` refuses a frame: each counted in ``LinkStats.rx_<cause>``."""


SIGNING_EPOCH_S = 1420070400  # 2015-01-01 00:00 UTC: MAVLink 2 signing timestamps count 10 us from here
NEW_STREAM_WINDOW = 6_000_000  # a new stream's timestamp may lag our clock by one minute (in 10 us units)
FUTURE_WINDOW = 500_000  # a timestamp may lead our clock by 5 s (clock skew between hosts; NTP keeps < 0.1 s)
MAX_TIMESTAMP = (1 << 48) - 1  # the field is 48 bits: a send clock never goes past it (it would wrap)
MAX_STREAMS = 1024  # streams remembered per link; the stalest is forgotten past this
UNSIGNED_OK = frozenset({109, 166})  # RADIO_STATUS, RADIO: radios inject them unsigned (ArduPilot allows it)
_SIG_LEN = 13  # link id (1) + timestamp (6) + signature (6)


def signing_now() -> int:
    """The wall clock as a signing timestamp (10 us units since 2015-01-01 UTC)."""
    return max(0, int((time.time() - SIGNING_EPOCH_S) * 100_000))


@dataclass(frozen=True)
class Senders:
    """Who may send on a signed link, by the MAVLink ids in a frame's header (ArduPilot's rule with
    ``SYSID_ENFORCE`` set, ``libraries/GCS_MAVLink/GCS_Common.cpp`` ``accept_packet``: the components of the
    receiver's own system, which is how a companion computer joins its vehicle, and the ground station's
    system ids).

    ``own``: the receiver's ``(sysid, compid)``; a frame that claims them is a reflection of the receiver's
    own frames (refused as ``own_id``). ``components``: the other components of the receiver's own system
    it takes frames from (a vehicle: its onboard computer; an onboard computer: its autopilot);
    ``systems``: the other system ids it takes frames from (a vehicle: ``SYSID_MYGCS``; a client: the
    vehicle's), or None for any. Anything else is refused as ``foreign``.
    """

    own: tuple[int, int]
    components: frozenset[int] = frozenset()
    systems: frozenset[int] | None = None

    def verdict(self, sysid: int, compid: int) -> str | None:
        """None to take the frame; else the cause to count (``"own_id"`` or ``"foreign"``)."""
        if sysid == self.own[0]:
            if compid == self.own[1]:
                return "own_id"
            return None if compid in self.components else "foreign"
        if self.systems is None or sysid in self.systems:
            return None
        return "foreign"


class Signing:
    """MAVLink 2 message signing for one end of a link (the MAVLink 2 signing specification).

    Outgoing: :meth:`sign` turns an unsigned MAVLink 2 frame into a signed one (incompatibility flag 0x01,
    CRC recomputed, then link id, a 48-bit timestamp and the first 6 bytes of SHA-256 over the secret
    key and the frame). The timestamp is this end's wall clock in 10 us units and never repeats: each frame
    takes ``max(last + 1, now)``, capped at 48 bits. Nothing received moves it: the specification has a
    receiver follow the newest timestamp it has seen (for systems without a clock), which lets one frame
    from the far future, correctly signed by anyone holding the key, push the receiver's own clock past
    2^48 so its frames wrap to zero and every receiver drops them as replays. Here every host has a wall
    clock (NTP-synchronised across hosts), so the clock alone vouches for the timestamp. It is transport
    metadata, outside the simulated world (no log holds it).

    Incoming: :meth:`accept` takes a whole frame and says whether to act on it, checking in this order:

    1. a signature (unsigned frames are refused, but for :data:`UNSIGNED_OK`) made with the key;
    2. a sender this link takes frames from (``senders``, :class:`Senders`; None: any);
    3. a timestamp at most :data:`FUTURE_WINDOW` ahead of this end's clock;
    4. newer than the newest one seen on the frame's stream (link id, system, component); a stream not
       seen before may lag this end's clock by at most a minute (:data:`NEW_STREAM_WINDOW`).

    Only a frame that passes all four advances its stream's timestamp. pymavlink's ``check_signature``
    stores a frame's timestamp for its stream *before* it checks the signature, so one forged frame with a
    huge timestamp and a legitimate sender's ids makes every later genuine frame of that sender "old",
    locking it out until restart. That is why links here never give pymavlink the key (it parses signed
    frames unchecked) and this class judges them. Each refusal is counted by cause in the link's
    :class:`LinkStats`.
    """

    def __init__(
        self, secret: bytes, link_id: int = 0, clock=signing_now, senders: Senders | None = None
    ) -> None:  # noqa: ANN001
        if len(secret) != 32:
            raise ValueError(f"a MAVLink 2 signing key is 32 bytes, not {len(secret)}")
        if not 0 <= link_id <= 255:
            raise ValueError(f"a signing link id lies in 0-255, not {link_id}")
        self._secret = bytes(secret)
        self.link_id = link_id
        self._clock = clock
        self.senders = senders
        self.timestamp = min(clock(), MAX_TIMESTAMP)
        self.streams: dict[tuple[int, int, int], int] = {}

    def __repr__(self) -> str:  # never the key
        return f"Signing(link_id={self.link_id}, streams={len(self.streams)})"

    def _digest(self, data: bytes) -> bytes:
        return hashlib.sha256(self._secret + data).digest()[:6]

    def sign(self, frame: bytes) -> bytes:
        """The signed form of an unsigned MAVLink 2 ``frame`` (a MAVLink 1 frame cannot be signed: as is)."""
        if frame[0] != 253:
            return frame
        body = bytearray(frame[:-2])
        body[2] |= 0x01
        msgid = body[7] | (body[8] << 8) | (body[9] << 16)
        cls = mavlink2.mavlink_map.get(msgid)
        extra = cls.crc_extra if cls is not None else 0
        crc = _crc(bytes(body[1:]) + bytes((extra,)))
        self.timestamp = min(max(self.timestamp + 1, self._clock()), MAX_TIMESTAMP)
        body += _CRC.pack(crc) + struct.pack("<BQ", self.link_id, self.timestamp)[:7]
        return bytes(body) + self._digest(bytes(body))

    def accept(self, frame: bytes, stats: LinkStats) -> bool:
        """Whether to act on ``frame`` (a whole MAVLink frame); counts what it refuses in ``stats``."""
        signed = len(frame) > 12 and frame[0] == 253 and frame[2] & 0x01
        if not signed:
            msgid = frame_msgid(frame)
            if msgid in UNSIGNED_OK:
                return True
            stats.rx_unsigned += 1
            return False
        if len(frame) < 12 + _SIG_LEN or self._digest(frame[:-6]) != frame[-6:]:
            stats.rx_bad_signature += 1
            return False
        if self.senders is not None:
            cause = self.senders.verdict(frame[5], frame[6])
            if cause is not None:
                if cause == "own_id":
                    stats.rx_own_id += 1
                else:
                    stats.rx_foreign += 1
                return False
        ts = int.from_bytes(frame[-12:-6], "little")
        now = self._clock()
        if ts > now + FUTURE_WINDOW:
            stats.rx_future += 1
            return False
        stream = (frame[-13], frame[5], frame[6])
        last = self.streams.get(stream)
        if (last is not None and ts <= last) or (last is None and ts + NEW_STREAM_WINDOW < now):
            stats.rx_replayed += 1
            return False
        if last is None and len(self.streams) >= MAX_STREAMS:
            del self.streams[min(self.streams, key=self.streams.__getitem__)]
        self.streams[stream] = ts
        return True


def frame_msgid(frame: bytes) -> int:
    """The message id of a MAVLink 2 or 1 frame (-1 if it is too short to hold one)."""
    if frame[:1] == bytes((253,)) and len(frame) >= 10:
        return frame[7] | (frame[8] << 8) | (frame[9] << 16)
    return frame[5] if len(frame) >= 6 else -1


def _crc(data: bytes) -> int:
    if mavlink2.mcrf4xx is not None:
        return mavlink2.mcrf4xx(data, 0xFFFF)
    return mavlink2.x25crc(data).crc


@dataclass
class Peer:
    addr: tuple[str, int]
    sysid: int = 0
    compid: int = 0
    mav_type: int = -1
    last_heartbeat_ns: int = -1
    first_seen_order: int = 0
    extra: dict = field(default_factory=dict)


class _Batching:
    """:meth:`batch`, the context manager over a link's ``begin_batch`` / ``end_batch``: what is sent inside
    goes out in as few writes as fit, frames in order, as an autopilot's link sends what its loop wrote (a
    UDP link: one datagram of at most ``MAX_DATAGRAM_BYTES`` per destination per tick; a stream: one write
    per connection). Receivers parse every frame of a write (:meth:`MavlinkUdp.recv_all`)."""

    def begin_batch(self) -> bool:  # pragma: no cover - each link defines it
        raise NotImplementedError

    def end_batch(self) -> None:  # pragma: no cover - each link defines it
        raise NotImplementedError

    @contextlib.contextmanager
    def batch(self):  # noqa: ANN201
        if not self.begin_batch():  # nested: the outer batch sends
            yield
            return
        try:
            yield
        finally:
            self.end_batch()


class MavlinkUdp(_Batching):
    """A MAVLink 2 system on a non-blocking UDP socket.

    ``bind`` is ``(host, port)``; port 0 picks a free one (see :attr:`port`). With ``remote`` set, every
    message goes there; otherwise to every peer a valid message came from (at most ``MAX_PEERS``, oldest
    dropped first).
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
        self._batch: dict[tuple[str, int], list] | None = None  # per destination: [frames, how many]
        self.signing: Signing | None = None  # set it to sign what goes out and judge what comes in
        # Called with (frame, destination) before each send; False holds the frame back (a simulated radio
        # that loses or delays it; the gate's owner sends it later with send_frame).
        self.tx_gate: Callable[[bytes, tuple[str, int]], bool] | None = None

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
            if self.remote is not None and addr != self.remote:
                continue
            # A datagram holds whole frames: parse each on its own, so a truncated or hostile one cannot
            # leave bytes behind that corrupt the next sender's frames.
            ms = decode_frames(data)
            if ms is not None:
                for m in ms:
                    self._accept(m, addr, out)
                continue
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
                self._accept(m, addr, out)
        return out

    def _accept(self, m: object, addr: tuple[str, int], out: list) -> None:
        """Count a decoded message and queue it; a sender becomes a peer with its first message of a known
        type (an unknown id carries no CRC extra, so nothing vouches that it is MAVLink at all). With
        signing on, a frame the signing check refuses is counted there and goes no further."""
        if self.signing is not None and not self.signing.accept(bytes(m.get_msgbuf()), self.stats):
            return
        self.stats.rx_msgs += 1
        if self.remote is None and addr not in self.peers and not m.get_type().startswith("UNKNOWN_"):
            self._note_peer(addr)
        out.append((m, addr))

    def _note_peer(self, addr: tuple[str, int]) -> None:
        if len(self.peers) >= MAX_PEERS:
            oldest = min(self.peers.values(), key=lambda p: p.first_seen_order)
            del self.peers[oldest.addr]
            self.stats.peers_dropped += 1
        self._order += 1
        self.peers[addr] = Peer(addr=addr, first_seen_order=self._order)

    # Send -------------------------------------------------------------------------------------------
    def send(self, msg: object, to: tuple[str, int] | None = None) -> None:
        """Pack ``msg`` with this system's ids and the next sequence number and send it (or, inside
        :meth:`batch`, queue it for its destination's next datagram)."""
        buf = pack(msg, self.mav)
        if self.signing is not None:
            buf = self.signing.sign(buf)
        self.mav.seq = (self.mav.seq + 1) % 256
        targets = [to] if to is not None else ([self.remote] if self.remote is not None else list(self.peers))
        for addr in targets:
            if self.tx_gate is not None and not self.tx_gate(buf, addr):
                continue
            if self._batch is None:
                self._sendto(buf, addr, 1)
                continue
            held = self._batch.setdefault(addr, [bytearray(), 0])
            if len(held[0]) + len(buf) > MAX_DATAGRAM_BYTES:
                self._sendto(bytes(held[0]), addr, held[1])
                held[0], held[1] = bytearray(), 0
            held[0] += buf
            held[1] += 1

    def send_frame(self, frame: bytes, to: tuple[str, int]) -> None:
        """Send one frame already packed (and signed) as it is, past the gate."""
        self._sendto(frame, to, 1)

    def _sendto(self, data: bytes, addr: tuple[str, int], msgs: int) -> None:
        """One datagram of ``msgs`` messages; counted as sent, or as lost if the socket refuses it."""
        try:
            self.sock.sendto(data, addr)
            self.stats.tx_msgs += msgs
        except (BlockingIOError, InterruptedError):
            self.stats.tx_errors += msgs  # socket buffer full: drop, as a radio would
        except OSError:
            self.stats.tx_errors += msgs

    def begin_batch(self) -> bool:
        """:meth:`batch` without the context manager (the simulator's loop opens one per vehicle per
        step); False if one is already open, which then sends. Pair a True with :meth:`end_batch`."""
        if self._batch is not None:
            return False
        self._batch = {}
        return True

    def end_batch(self) -> None:
        """Send what the open batch holds and close it (nothing, if none is open)."""
        held, self._batch = self._batch, None
        if held:
            for addr, (data, msgs) in held.items():
                if msgs:
                    self._sendto(bytes(data), addr, msgs)

    def flush_batch(self) -> None:
        """Send what an open batch holds so far and keep it open (before waiting for an answer to it)."""
        if self._batch:
            self.end_batch()
            self._batch = {}


_HEADER = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")
_FAST: dict[type, tuple | None] = {}


def _fast_spec(cls: type) -> tuple | None:
    """(unpacker, wire-ordered field names, crc_extra, msgid) for messages of scalar fields only."""
    spec = _FAST.get(cls, False)
    if spec is False:
        scalar = not any(cls.array_lengths) and not any(t == "char" for t in cls.fieldtypes)
        spec = (cls.unpacker, tuple(cls.ordered_fieldnames), cls.crc_extra, cls.id) if scalar else None
        _FAST[cls] = spec
    return spec


def pack(msg: object, mav_: object) -> bytes:
    """The MAVLink 2 frame of ``msg`` (unsigned), as ``msg.pack(mav_)`` makes it, about 3x faster.

    pymavlink's generic packer builds a header object and a bytearray per message; the telemetry the
    simulator streams is mostly scalar messages, which this packs straight from their struct (payload with
    trailing zeros trimmed, header, CRC-16/MCRF4XX with the message's CRC extra, via fastcrc). Messages
    with arrays or strings, and signed links, take pymavlink's path. A unit test checks both give the
    same bytes.
    """
    spec = _fast_spec(type(msg))
    if spec is None or mavlink2.mcrf4xx is None or mav_.signing.sign_outgoing:
        return msg.pack(mav_)
    unpacker, names, crc_extra, msgid = spec
    payload = unpacker.pack(*[getattr(msg, n) for n in names])
    plen = len(payload)
    while plen > 1 and payload[plen - 1] == 0:
        plen -= 1
    head = _HEADER.pack(
        253, plen, 0, 0, mav_.seq, mav_.srcSystem, mav_.srcComponent, msgid & 0xFFFF, msgid >> 16
    )
    body = head + payload[:plen]
    crc = mavlink2.mcrf4xx(body[1:] + bytes((crc_extra,)), 0xFFFF)
    return body + _CRC.pack(crc)


_RX: dict[int, tuple | None] = {}


def _rx_spec(msgid: int) -> tuple | None:
    """(class, unpacker, wire size, [(index, count)] in constructor order, crc_extra, has chars) of a
    message id, or None for ids this dialect does not know."""
    spec = _RX.get(msgid, False)
    if spec is False:
        cls = mavlink2.mavlink_map.get(msgid)
        spec = None
        if cls is not None:
            starts = [sum(cls.lengths[:o]) for o in range(len(cls.lengths))]
            items = tuple((starts[o], cls.lengths[o]) for o in cls.orders)
            chars = any(t == "char" for t in cls.fieldtypes)
            if len(items) > 1 and all(k == 1 for _, k in items):  # scalars only: one C call orders them
                items = operator.itemgetter(*(i for i, _ in items))
            spec = (cls, cls.unpacker, cls.unpacker.size, items, cls.crc_extra, chars)
        _RX[msgid] = spec
    return spec


def decode_frame(data: bytes) -> object | None:
    """The message of a datagram that is exactly one unsigned MAVLink 2 frame with a good CRC, as
    pymavlink's parser would build it (fields, header, sequence), or None: then the datagram takes
    pymavlink's robust parser, which counts what is bad.

    pymavlink parses byte by byte in Python (about 40 us per message); the simulator and every agent
    parse every telemetry message, so this path (one struct unpack and one C CRC) carries most of the
    link's load. A unit test checks it against pymavlink on every message the simulator sends.
    """
    n = len(data)
    if n < 12 or data[0] != 253 or data[2] > 1 or mavlink2.mcrf4xx is None:
        return None
    signed = data[2] == 1
    end = data[1] + 12  # the frame's end before its signature
    if n != end + (_SIG_LEN if signed else 0):
        return None
    msgid = data[7] | (data[8] << 8) | (data[9] << 16)
    spec = _rx_spec(msgid)
    if spec is None:
        return None
    cls, unpacker, size, items, crc_extra, chars = spec
    crc = data[end - 2] | (data[end - 1] << 8)
    if mavlink2.mcrf4xx(data[1 : end - 2] + bytes((crc_extra,)), 0xFFFF) != crc:
        return None
    payload = data[10 : end - 2]
    if len(payload) < size:
        payload += bytes(size - len(payload))  # MAVLink 2 trims trailing zeros
    t = unpacker.unpack(payload[:size] if len(payload) > size else payload)
    if type(items) is tuple:
        vals = [t[i] if k == 1 else list(t[i : i + k]) for i, k in items]
    else:
        vals = items(t)
    if chars:
        vals = [v.rstrip(b"\0") if isinstance(v, bytes) else v for v in vals]
    try:
        m = cls(*vals)
    except Exception:  # noqa: BLE001 - let pymavlink's parser judge it
        return None
    buf = bytearray(data)
    m._signed = signed  # (a signed frame's signature is judged by the link's Signing, not here)
    m._msgbuf = buf
    m._payload = buf[6 : end - 2]
    m._crc = crc
    h = m._header  # the message made its own: fill it in (as MAVLink_header(...) would) rather than a new one
    h.mlen, h.seq, h.srcSystem, h.srcComponent = data[1], data[4], data[5], data[6]
    h.incompat_flags, h.compat_flags = data[2], data[3]
    return m


def decode_frames(data: bytes) -> list[object] | None:
    """The messages of a datagram of whole unsigned MAVLink 2 frames, back to back, each as
    :func:`decode_frame` builds it; None if any part is not one (the datagram then takes pymavlink's
    parser)."""
    n = len(data)
    if n >= 12 and n == data[1] + 12 + (_SIG_LEN if data[2] == 1 else 0):
        m = decode_frame(data)
        return None if m is None else [m]
    out, i = [], 0
    while i < n:
        if n - i < 12 or data[i] != 253:
            return None
        end = i + data[i + 1] + 12 + (_SIG_LEN if data[i + 2] == 1 else 0)
        m = decode_frame(data[i:end]) if end <= n else None
        if m is None:
            return None
        out.append(m)
        i = end
    return out or None


# Links by URL ---------------------------------------------------------------------------------------------

LINK_FORMS = (
    "udp:HOST:PORT (listen), udpout:HOST:PORT (send to), tcp:HOST:PORT (connect), tcpin:HOST:PORT (listen), "
    "/dev/DEVICE[:BAUD] or serial:/dev/DEVICE[:BAUD] (a serial port)"
)
DEFAULT_BAUD = 115200  # pymavlink mavutil.mavlink_connection's default
RECONNECT_S = 0.5  # wall seconds between two tries to reach a TCP vehicle that is not there (tcp)
DIAL_TIMEOUT_S = 5.0  # wall seconds a TCP connect may take before it is tried again
MAX_PENDING_BYTES = 1 << 20  # unsent bytes a stream holds for a peer that does not read; beyond: dropped


@dataclass(frozen=True)
class LinkUrl:
    """A MAVLink link as pymavlink's ``mavutil`` writes it. ``kind``: ``udp`` (listen on HOST:PORT and answer
    whoever sends; ``udpin`` is the same), ``udpout`` (send to HOST:PORT from a free port), ``tcp`` (connect
    to HOST:PORT, as to ArduPilot SITL's ``tcp:5760``), ``tcpin`` (listen on HOST:PORT for the vehicle), or
    ``serial`` (``host`` is the device, ``port`` the baud rate)."""

    kind: str
    host: str
    port: int

    def __str__(self) -> str:
        if self.kind == "serial":
            return f"serial:{self.host}:{self.port}"
        return f"{self.kind}:{self.host}:{self.port}"

    @property
    def address(self) -> tuple[str, int]:
        return self.host, self.port


def parse_link(text: str) -> LinkUrl:
    """A link URL (:data:`LINK_FORMS`; a bare ``HOST:PORT`` is ``udpout``, as it always was here) as a
    :class:`LinkUrl`; a ValueError of one line naming the accepted forms otherwise."""

    def bad(why: str) -> ValueError:
        return ValueError(f"not a MAVLink link: {text!r} ({why}; expected {LINK_FORMS})")

    kind, rest = "udpout", text
    head, sep, tail = text.partition(":")
    if sep and head in ("udp", "udpin", "udpout", "tcp", "tcpin", "serial"):
        kind, rest = ("udp" if head == "udpin" else head), tail
    elif text.startswith("/"):
        kind = "serial"
    if kind == "serial":
        dev, _, baud = rest.partition(":")
        if not dev.startswith("/") or len(dev) < 2:
            raise bad("a serial device is a path, e.g. /dev/ttyUSB0")
        if baud and not baud.isdigit():
            raise bad(f"the baud rate {baud!r} is not a number")
        rate = int(baud) if baud else DEFAULT_BAUD
        if not 50 <= rate <= 10_000_000:
            raise bad("the baud rate must lie in 50-10000000")
        return LinkUrl("serial", dev, rate)
    host, sep, port = rest.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise bad("no HOST:PORT")
    if not 0 < int(port) <= 65535:
        raise bad("the port must lie in 1-65535")
    return LinkUrl(kind, host, int(port))


def parse_connection(text: str) -> tuple[str, int]:
    """``(host, port)`` of a UDP link URL (``udpout:HOST:PORT``, ...); ValueError for any other."""
    url = parse_link(text)
    if url.kind not in ("udp", "udpout"):
        raise ValueError(f"not a UDP MAVLink link: {text!r} (expected udpout:HOST:PORT or udp:HOST:PORT)")
    return url.address


def open_link(url: str | LinkUrl, sysid: int, compid: int = 1, serve: bool = False):  # noqa: ANN201
    """The link of ``url`` for MAVLink system ``(sysid, compid)``: a :class:`MavlinkUdp` for ``udp`` and
    ``udpout``, else a :class:`MavlinkStream`. Both offer the same calls (``send``, ``recv_all``, ``sock``
    to wait on, batches, ``signing``, ``stats``). ``serve``: a vehicle's end, which answers only peers that
    sent it a valid message. Raises OSError when a port cannot be bound or a device opened."""
    u = parse_link(url) if isinstance(url, str) else url
    if u.kind == "udpout":
        # A vehicle on this machine is reached from loopback; one on another host from any interface.
        local = u.host.startswith("127.") or u.host == "localhost"
        return MavlinkUdp(sysid, compid, bind=("127.0.0.1" if local else "0.0.0.0", 0), remote=u.address)
    if u.kind == "udp":
        return MavlinkUdp(sysid, compid, bind=u.address)
    return MavlinkStream(sysid, compid, u, serve=serve)


def _say(line: str) -> None:
    import sys

    print(f"seasar: {line}", file=sys.stderr, flush=True)


class _Conn:
    """One byte stream of a :class:`MavlinkStream`: a connected TCP socket or a serial port's descriptor."""

    def __init__(self, sock: socket.socket | None = None, fd: int = -1, keep: object = None) -> None:
        self.sock, self.fd, self.keep = sock, fd if sock is None else sock.fileno(), keep
        self.rx = bytearray()
        self.tx = bytearray()
        self.heard = False  # a good message has come in on it

    def read(self) -> bytes:
        """What is waiting (b"" if nothing); raises EOFError when the far end has closed."""
        import os

        try:
            data = self.sock.recv(65536) if self.sock is not None else os.read(self.fd, 65536)
        except (BlockingIOError, InterruptedError):
            return b""
        if not data and self.sock is not None:
            raise EOFError("closed by the far end")
        return data

    def write(self, data: bytes) -> None:
        """Send what is held and ``data``; what the stream will not take now stays held (OSError: broken)."""
        import os

        self.tx += data
        while self.tx:
            try:
                n = self.sock.send(self.tx) if self.sock is not None else os.write(self.fd, self.tx)
            except (BlockingIOError, InterruptedError):
                return
            del self.tx[:n]

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
        if self.keep is not None:  # the pyserial port that owns the descriptor
            self.keep.close()


class MavlinkStream(_Batching):
    """A MAVLink 2 system over byte streams: TCP (``tcp``: connect; ``tcpin``: listen) or a serial port,
    with :class:`MavlinkUdp`'s calls, so a client or a vehicle takes either.

    Frames are cut out of the stream by their length and each is parsed on its own (:func:`decode_frame`,
    else pymavlink's robust parser); bytes that do not start a good frame are skipped one at a time until
    one does, counted in ``stats.rx_bad``. With :attr:`signing` set every frame is signed and judged exactly
    as on UDP (the key is per link, the transport changes nothing).

    A dropped connection is counted (:attr:`drops`) and said once on stderr; a ``tcp`` link then dials
    again every :data:`RECONNECT_S` wall seconds (also when the vehicle is not there yet), a ``tcpin`` link
    takes the next connection. A ``tcpin`` link holds several connections; each far end is a peer, keyed
    by its address (``serve``: a vehicle answers only peers that sent a valid message, as on UDP; otherwise
    everything goes to every connection). :attr:`sock` is what to wait on for input (an epoll over the
    link's descriptors, which stays the same across reconnections)."""

    def __init__(self, sysid: int, compid: int, url: LinkUrl, serve: bool = False,
                 say: Callable[[str], None] | None = _say) -> None:  # fmt: skip
        import select

        self.sysid, self.compid, self.url, self.serve = sysid, compid, url, serve
        self.say = say  # None: count drops without a word (a vehicle, whose clients come and go)
        self.mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        self.stats = LinkStats()
        self.signing: Signing | None = None
        self.tx_gate: Callable[[bytes, tuple[str, int]], bool] | None = None
        self.peers: dict[tuple[str, int], Peer] = {}
        self.remote: tuple[str, int] | None = None
        self.drops = 0  # connections lost (on which the far end had been heard)
        self.connects = 0  # connections made: a client says who it is on each (the far end waits to hear it)
        self._order = 0
        self._batch: dict[tuple[str, int], bytearray] | None = None
        self._conns: dict[tuple[str, int], _Conn] = {}
        self._ep = select.epoll()
        self.sock = self._ep
        self._listener: socket.socket | None = None
        self._dialing: tuple[socket.socket, float] | None = None
        self._next_dial = 0.0
        self._down_said = False
        if url.kind == "tcpin":
            ls = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            ls.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                ls.bind(url.address)
                ls.listen(8)
            except OSError:
                ls.close()
                self._ep.close()
                raise
            ls.setblocking(False)
            self._listener = ls
            self.url = LinkUrl(url.kind, url.host, ls.getsockname()[1])  # (port 0: the one it took)
            self._ep.register(ls.fileno(), select.EPOLLIN)
        elif url.kind == "tcp":
            self.remote = url.address
            self._dial()
        elif url.kind == "serial":
            self._open_serial()
        else:
            raise ValueError(f"not a stream link: {url}")

    @property
    def port(self) -> int:
        return self._listener.getsockname()[1] if self._listener is not None else self.url.port

    def fileno(self) -> int:
        return self._ep.fileno()

    @property
    def connected(self) -> int:
        """How many connections are up."""
        return len(self._conns)

    def close(self) -> None:
        for c in self._conns.values():
            c.close()
        self._conns.clear()
        if self._dialing is not None:
            self._dialing[0].close()
            self._dialing = None
        if self._listener is not None:
            self._listener.close()
        self._ep.close()

    # Connections ---------------------------------------------------------------------------------------
    def _open_serial(self) -> None:
        try:
            import serial  # pyserial
        except ImportError:
            raise OSError(f"{self.url}: a serial link needs pyserial (pip install pyserial)") from None
        try:
            port = serial.Serial(self.url.host, self.url.port, timeout=0, exclusive=True)
        except (serial.SerialException, ValueError) as e:
            import os

            errno_ = getattr(e, "errno", None)
            raise OSError(errno_ or 0, os.strerror(errno_) if errno_ else str(e)) from None
        import os

        os.set_blocking(port.fileno(), False)
        self._add((self.url.host, self.url.port), _Conn(fd=port.fileno(), keep=port))
        self.connects += 1

    def _add(self, addr: tuple[str, int], c: _Conn) -> None:
        import select

        self._conns[addr] = c
        self._ep.register(c.fd, select.EPOLLIN)

    def _dial(self) -> None:
        """Start a connection to the ``tcp`` vehicle (non-blocking: :meth:`_maintain` sees it through)."""
        import select

        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.setblocking(False)
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        try:
            s.connect(self.url.address)
        except (BlockingIOError, InterruptedError):
            self._dialing = (s, time.monotonic() + DIAL_TIMEOUT_S)
            self._ep.register(s.fileno(), select.EPOLLOUT)
            return
        except OSError as e:
            s.close()
            self._dial_failed(e.strerror or str(e))
            return
        self._connected(s)

    def _connected(self, s: socket.socket) -> None:
        self._add(self.url.address, _Conn(s))
        self.connects += 1

    def _dial_failed(self, why: str) -> None:
        self._next_dial = time.monotonic() + RECONNECT_S
        if not self._down_said and self.say is not None:
            self.say(f"MAVLink {self.url}: cannot connect ({why}); trying every {RECONNECT_S:g} s")
        self._down_said = True

    def _lost(self, addr: tuple[str, int], why: str) -> None:
        """A connection is gone: counted, said once, its peer forgotten (a lockstep participant's entry
        stays, closed, so whoever waits on it times out as on a silent UDP peer)."""
        c = self._conns.pop(addr)
        self._ep.unregister(c.fd)
        c.close()
        if self.url.kind == "tcp":
            self._next_dial = time.monotonic() + (0.0 if c.heard else RECONNECT_S)
        if not c.heard:  # a connection that closed before the vehicle spoke: as a failed dial, unsaid
            self.peers.pop(addr, None)
            return
        self.drops += 1
        p = self.peers.get(addr)
        if p is not None and not p.extra.get("lockstep"):
            del self.peers[addr]
        then = {"tcp": "reconnecting", "tcpin": "waiting for the next connection"}.get(self.url.kind, "")
        if self.say is not None:
            self.say(f"MAVLink {self.url}: the connection with {addr[0]}:{addr[1]} was lost ({why}); drop "
                     f"{self.drops}" + (f", {then}" if then else ""))  # fmt: skip
        self._down_said = True

    def _heard(self, c: _Conn) -> None:
        """The first good message on a connection: the link is back, if it was down (said once)."""
        c.heard = True
        if self._down_said and self.say is not None:
            self.say(f"MAVLink {self.url}: connected again")
        self._down_said = False

    def _maintain(self) -> None:
        """Take waiting connections (``tcpin``), see a connect through or start the next one (``tcp``)."""
        if self._listener is not None:
            while True:
                try:
                    s, addr = self._listener.accept()
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    break
                s.setblocking(False)
                s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                for gone in [a for a, p in self.peers.items() if a not in self._conns and a != addr]:
                    if not self.peers[gone].extra.get("lockstep"):
                        del self.peers[gone]
                self._add(addr[:2], _Conn(s))
                self.connects += 1
        if self.url.kind != "tcp" or self._conns:
            return
        if self._dialing is not None:
            s, give_up = self._dialing
            err = s.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR)
            import select

            ready = bool(select.select([], [s], [], 0)[1])
            if ready or err or time.monotonic() > give_up:
                self._ep.unregister(s.fileno())
                self._dialing = None
                if ready and not err:
                    self._connected(s)
                else:
                    s.close()
                    self._dial_failed(os_strerror(err) if err else "timed out")
            return
        if time.monotonic() >= self._next_dial:
            self._dial()

    # Receive ----------------------------------------------------------------------------------------
    def recv_all(self, max_reads: int = 1000) -> list[tuple[object, tuple[str, int]]]:
        """Read every connection; return ``[(message, sender)]`` of good messages, in arrival order."""
        self._maintain()
        out: list[tuple[object, tuple[str, int]]] = []
        for addr, c in list(self._conns.items()):
            try:
                if c.tx:
                    c.write(b"")
                for _ in range(max_reads):
                    data = c.read()
                    if not data:
                        break
                    self.stats.rx_datagrams += 1
                    c.rx += data
                    before = len(out)
                    self._frames(c.rx, addr, out)
                    if len(out) > before and not c.heard:
                        self._heard(c)
            except (EOFError, OSError) as e:
                self._frames(c.rx, addr, out)
                self._lost(addr, getattr(e, "strerror", None) or str(e) or e.__class__.__name__)
        return out

    def _frames(self, buf: bytearray, addr: tuple[str, int], out: list) -> None:
        """Cut the whole frames out of ``buf`` (what is left is the start of the next one)."""
        i, n = 0, len(buf)
        while i < n:
            j = i
            while j < n and buf[j] not in (253, 254):
                j += 1
            if j > i:
                self.stats.rx_bad += 1  # a run of bytes that starts no frame
                i = j
                continue
            if buf[i] == 253:
                if n - i < 10:
                    break
                size = buf[i + 1] + 12 + (_SIG_LEN if buf[i + 2] & 0x01 else 0)
            else:
                if n - i < 6:
                    break
                size = buf[i + 1] + 8
            if n - i < size:
                k = _whole_frame_after(buf, i + 1)
                if k < 0:
                    break  # the rest of a frame still to come
                self.stats.rx_bad += 1  # a false start before a whole frame: skip to that one
                i = k
                continue
            frame = bytes(buf[i : i + size])
            m = decode_frame(frame) if frame[0] == 253 else None
            if m is None:
                m = self._parse_alone(frame)
            if m is None:  # not a frame after all: look for one from the next byte
                self.stats.rx_bad += 1
                i += 1
                continue
            i += size
            self._accept(m, addr, out)
        del buf[:i]

    def _parse_alone(self, frame: bytes) -> object | None:
        """pymavlink's reading of one candidate frame (MAVLink 1, unknown ids), or None if it is not one."""
        rx = mavlink2.MAVLink(None, srcSystem=self.sysid, srcComponent=self.compid)
        rx.robust_parsing = True
        try:
            msgs = rx.parse_buffer(frame) or []
        except Exception:  # noqa: BLE001 - a hostile stream must never take the link down
            return None
        good = [m for m in msgs if m.get_type() != "BAD_DATA"]
        return good[0] if len(good) == 1 and len(msgs) == 1 else None

    def _accept(self, m: object, addr: tuple[str, int], out: list) -> None:
        """As :meth:`MavlinkUdp._accept`: the signing check, then a sender of a known type becomes a peer."""
        if self.signing is not None and not self.signing.accept(bytes(m.get_msgbuf()), self.stats):
            return
        self.stats.rx_msgs += 1
        if addr not in self.peers and not m.get_type().startswith("UNKNOWN_"):
            if len(self.peers) >= MAX_PEERS:
                oldest = min(self.peers.values(), key=lambda p: p.first_seen_order)
                del self.peers[oldest.addr]
                self.stats.peers_dropped += 1
            self._order += 1
            self.peers[addr] = Peer(addr=addr, first_seen_order=self._order)
        out.append((m, addr))

    # Send -------------------------------------------------------------------------------------------
    def send(self, msg: object, to: tuple[str, int] | None = None) -> None:
        """Pack, sign and send ``msg`` (inside a batch: held until its end) to ``to``, or to every peer
        (``serve``) or every connection."""
        if not self._conns and self.url.kind == "tcp":
            self._maintain()  # a connect under way may have completed
        buf = pack(msg, self.mav)
        if self.signing is not None:
            buf = self.signing.sign(buf)
        self.mav.seq = (self.mav.seq + 1) % 256
        if to is not None:
            targets = [to]
        else:
            targets = [a for a in self.peers if a in self._conns] if self.serve else list(self._conns)
        for addr in targets:
            if self.tx_gate is not None and not self.tx_gate(buf, addr):
                continue
            if self._batch is None:
                self._write(buf, addr, 1)
            else:
                self._batch.setdefault(addr, bytearray()).extend(buf)
                self._held[addr] = self._held.get(addr, 0) + 1

    def send_frame(self, frame: bytes, to: tuple[str, int]) -> None:
        """Send one frame already packed (and signed) as it is, past the gate."""
        self._write(frame, to, 1)

    def _write(self, data: bytes, addr: tuple[str, int], msgs: int) -> None:
        c = self._conns.get(addr)
        if c is None or len(c.tx) + len(data) > MAX_PENDING_BYTES:
            self.stats.tx_errors += msgs  # not connected, or a peer that does not read: dropped
            return
        try:
            c.write(data)
            self.stats.tx_msgs += msgs
        except OSError as e:
            self.stats.tx_errors += msgs
            self._lost(addr, e.strerror or str(e))

    def begin_batch(self) -> bool:
        if self._batch is not None:
            return False
        self._batch, self._held = {}, {}
        return True

    def end_batch(self) -> None:
        held, self._batch = self._batch, None
        if held:
            for addr, data in held.items():
                self._write(bytes(data), addr, self._held.get(addr, 0))

    def flush_batch(self) -> None:
        if self._batch:
            self.end_batch()
            self._batch, self._held = {}, {}


def _whole_frame_after(buf: bytearray, start: int) -> int:
    """Where in ``buf`` from ``start`` a whole, good MAVLink 2 frame begins (-1: nowhere). A stream whose
    next frame seems to be longer than what is in could be a false start (junk with a 0xFD in it) before
    a real frame that would otherwise wait for the next bytes."""
    k = buf.find(b"\xfd", start)
    while k >= 0 and len(buf) - k >= 12:
        size = buf[k + 1] + 12 + (_SIG_LEN if buf[k + 2] & 0x01 else 0)
        if len(buf) - k >= size and decode_frame(bytes(buf[k : k + size])) is not None:
            return k
        k = buf.find(b"\xfd", k + 1)
    return -1


def os_strerror(err: int) -> str:
    import os

    return os.strerror(err)
