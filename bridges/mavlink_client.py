"""A small synchronous MAVLink 2 client for one vehicle: what onboard agents and tests use to fly it.

It keeps the latest message of each type, answers the vehicle's TIMESYNC requests (taking part in lockstep
when asked to), and offers the command, mode, guided-target and mission-protocol calls a companion computer
needs. Waits are bounded by wall-clock timeouts on the client side only; the simulator never sees them.
"""

from __future__ import annotations

import math
import select
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from seasar.bridges.mavlink import Senders, Signing, mav, open_link, parse_link


class MavlinkClientError(RuntimeError):
    """A MAVLink exchange failed; ``result`` carries the MAV_RESULT / MAV_MISSION_RESULT code if any."""

    def __init__(self, msg: str, result: int | None = None) -> None:
        super().__init__(msg)
        self.result = result


ANNOUNCE_PERIOD_S = 0.5  # heartbeat cadence [wall s] until the vehicle has answered
RETRIES = 5  # tries of a request that goes unanswered (command, parameter, mission), sharing its timeout

COPTER_MODES = {"STABILIZE": 0, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6, "LAND": 9, "BRAKE": 17}
ROVER_MODES = {"MANUAL": 0, "HOLD": 4, "LOITER": 5, "AUTO": 10, "RTL": 11, "GUIDED": 15}
# Each table by number, the first name listed for a number winning.
COPTER_MODE_NAMES = {v: k for k, v in reversed(COPTER_MODES.items())}
ROVER_MODE_NAMES = {v: k for k, v in reversed(ROVER_MODES.items())}


@dataclass(frozen=True)
class Waypoint:
    """A mission waypoint in degrees and metres relative to home."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0
    command: int = mav.MAV_CMD_NAV_WAYPOINT
    hold_s: float = 0.0


class VehicleClient:
    """Talks to one vehicle at ``address``, a link URL (``udpout:127.0.0.1:14600``, ``tcp:127.0.0.1:5760``,
    ``/dev/ttyUSB0:57600``: :func:`~seasar.bridges.mavlink.parse_link`), as a GCS / companion computer."""

    def __init__(
        self,
        address: str,
        sysid: int = 255,
        compid: int = mav.MAV_COMP_ID_MISSIONPLANNER,
        mav_type: int = mav.MAV_TYPE_GCS,
        lockstep: bool = False,
        signing_key: bytes | None = None,
        peer_systems: frozenset[int] | None = None,
    ) -> None:
        """``signing_key``: the vehicle link's key; with it this client signs what it sends and acts only on
        frames signed with it, from the autopilot of its own system (a companion computer's) or from any
        other system (``peer_systems`` None: a ground station's) or those in ``peer_systems``, and never
        on one that claims this client's own ids (:class:`~seasar.bridges.mavlink.Senders`)."""
        self.url = parse_link(address)
        try:
            self.link = open_link(self.url, sysid, compid)
        except OSError as e:  # a port taken, a serial device not there
            raise MavlinkClientError(f"cannot open {self.url}: {e.strerror or e}") from None
        self.remote = self.link.remote  # (host, port) it sends to (udpout, tcp); None when it listens
        if signing_key is not None:  # sign what we send; act only on what the vehicle signed
            senders = Senders((sysid, compid), frozenset({1}), peer_systems)
            self.link.signing = Signing(signing_key, senders=senders)
        self.mav_type = mav_type
        self.lockstep = lockstep
        self.target_system = 0
        self.vehicle_type = -1
        self.latest: dict[str, object] = {}
        self.on_message: Callable[[object], None] | None = None
        self.pending_sync: int | None = None  # ts1 of a TIMESYNC request not answered yet (lockstep)
        self.statustext: list[str] = []
        self.commanded_mode: str | None = None  # the mode this client last put the vehicle in
        self.heartbeats = 0  # the vehicle's heartbeats received
        self.commanded_at_hb = 0  # ... when commanded_mode was set
        self.heartbeat_period_ms = 1000  # of the vehicle's (simulated) time
        self.vehicle_time_ms = -1
        self._last_hb_ms = -(10**12)
        self._hb_due = False
        self._announced_s = -math.inf  # wall time of the last heartbeat sent before the vehicle answered
        self._queue: deque = deque(maxlen=100_000)  # received, not yet consumed by wait()
        self._connects = 0  # the link's connections made, as last seen (stream links)

    def close(self) -> None:
        self.link.close()

    def __enter__(self) -> VehicleClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # Receiving -----------------------------------------------------------------------------------------
    def poll(self, timeout_s: float = 0.0) -> list[object]:
        """Receive what is waiting (waiting up to ``timeout_s`` for the first datagram)."""
        if timeout_s > 0:
            self.link.flush_batch()  # whatever waits for an answer must have sent its question
            select.select([self.link.sock], [], [], timeout_s)
        msgs = [m for m, _ in self.link.recv_all()]
        connects = getattr(self.link, "connects", 0)
        if connects != self._connects:  # a stream (re)connected: the vehicle hears nobody until we speak
            self._connects = connects
            self.send_heartbeat()
        for m in msgs:
            t = m.get_type()
            self.latest[t] = m
            if t == "HEARTBEAT" and m.get_srcComponent() == 1:
                self.target_system = m.get_srcSystem()
                self.vehicle_type = m.type
                self.heartbeats += 1
            elif t == "TIMESYNC" and m.tc1 == 0:
                if self.lockstep and m.ts1 < 0:  # the simulator's join request: answer at once
                    self.link.send(self.link.mav.timesync_encode(time.monotonic_ns() or 1, m.ts1))
                elif self.lockstep:
                    self.pending_sync = m.ts1
                else:
                    self.answer_sync(m.ts1, respond_even_if_not_lockstep=False)
            elif t == "STATUSTEXT":
                self.statustext.append(m.text)
            tb = getattr(m, "time_boot_ms", None)
            if tb is not None and m.get_srcComponent() == 1:
                self.vehicle_time_ms = tb
                if tb - self._last_hb_ms >= self.heartbeat_period_ms or tb < self._last_hb_ms:
                    self._last_hb_ms = tb
                    self._hb_due = True
            if self.on_message is not None:
                self.on_message(m)
            self._queue.append(m)
        if self._hb_due and not self.lockstep:
            self.send_heartbeat()
        elif self.target_system == 0 and time.monotonic() - self._announced_s >= ANNOUNCE_PERIOD_S:
            self.send_heartbeat()  # not heard from the vehicle yet: our first heartbeat may have been lost
        return msgs

    def answer_sync(self, ts1: int | None = None, respond_even_if_not_lockstep: bool = True) -> None:
        """Answer a TIMESYNC request; in lockstep this releases the simulator for the next period."""
        ts = self.pending_sync if ts1 is None else ts1
        if ts is None or not respond_even_if_not_lockstep:
            return
        opened = self.link.begin_batch()  # a heartbeat due and the answer: one datagram
        try:
            if self._hb_due:  # in lockstep, heartbeats go out inside the sync window too
                self.send_heartbeat()
            self.link.send(self.link.mav.timesync_encode(time.monotonic_ns(), ts))
        finally:
            if opened:
                self.link.end_batch()
        self.pending_sync = None

    def wait(
        self, pred: Callable[[object], bool], timeout_s: float = 10.0, types: Iterable[str] = ()
    ) -> object:
        """Consume received messages in order until one of ``types`` (any if empty) satisfies ``pred``.

        Messages passed over are dropped from the queue (their latest copy stays in :attr:`latest`).
        """
        types = set(types)
        deadline = time.monotonic() + timeout_s
        q = self._queue
        while True:
            while q:
                m = q.popleft()
                if (not types or m.get_type() in types) and pred(m):
                    return m
            left = deadline - time.monotonic()
            if left <= 0:
                raise MavlinkClientError(f"timed out waiting for {sorted(types) or 'a message'}")
            self.poll(min(left, 0.05))

    def send_heartbeat(self) -> None:
        """HEARTBEAT as a GCS / onboard controller. :meth:`poll` sends one per second of vehicle time and,
        until the vehicle's own heartbeat has arrived, one every ``ANNOUNCE_PERIOD_S`` of wall time: a
        vehicle only talks to a client it has heard from, so a lost first heartbeat (a full socket buffer)
        must not leave the two waiting for each other."""
        self._hb_due = False
        if self.target_system == 0:
            self._announced_s = time.monotonic()
        self.link.send(self.link.mav.heartbeat_encode(self.mav_type, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0))

    def connect(self, timeout_s: float = 10.0) -> object:
        """Announce ourselves (heartbeat) until the vehicle's heartbeat arrives; return it."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.send_heartbeat()
            try:
                return self.wait(lambda m: m.get_srcComponent() == 1, timeout_s=0.5, types=("HEARTBEAT",))
            except MavlinkClientError:
                continue
        raise MavlinkClientError(f"no heartbeat from {self.url}")

    # Commands ------------------------------------------------------------------------------------------
    @property
    def modes(self) -> dict[str, int]:
        return ROVER_MODES if self.vehicle_type == mav.MAV_TYPE_SURFACE_BOAT else COPTER_MODES

    def mode_name(self) -> str:
        hb = self.latest.get("HEARTBEAT")
        if hb is None:
            return ""
        names = ROVER_MODE_NAMES if self.vehicle_type == mav.MAV_TYPE_SURFACE_BOAT else COPTER_MODE_NAMES
        return names.get(hb.custom_mode, str(hb.custom_mode))

    def _ask(self, send: Callable[[int], None], pred: Callable[[object], bool], types: tuple[str, ...],
             timeout_s: float, tries: int = RETRIES) -> object:  # fmt: skip
        """Send (``send(attempt)``) and wait for the answer, sending again when a try's share of
        ``timeout_s`` passes without one (a lossy radio loses either way), as ground stations do."""
        per_try = timeout_s / tries
        for attempt in range(tries):
            send(attempt)
            try:
                return self.wait(pred, per_try, types=types)
            except MavlinkClientError:
                if attempt == tries - 1:
                    raise
        raise AssertionError("unreachable")

    def _forget_acks(self, cmd: int) -> None:
        """Drop queued acknowledgements of ``cmd``: an answer to an earlier try of an earlier exchange must not
        be taken for the answer to the next one."""
        q = self._queue
        if any(m.get_type() == "COMMAND_ACK" and m.command == cmd for m in q):
            kept = [m for m in q if not (m.get_type() == "COMMAND_ACK" and m.command == cmd)]
            q.clear()
            q.extend(kept)

    def command(self, cmd: int, *params: float, timeout_s: float = 5.0, check: bool = True) -> int:
        """COMMAND_LONG with up to 7 params; wait for its COMMAND_ACK and return the result code. Without an
        answer it is sent again, ``confirmation`` counting the retransmissions (the MAVLink command protocol)."""
        p = list(params) + [0.0] * (7 - len(params))
        self._forget_acks(cmd)
        ack = self._ask(
            lambda k: self.link.send(self.link.mav.command_long_encode(self.target_system, 1, cmd, k, *p)),
            lambda m: m.command == cmd, ("COMMAND_ACK",), timeout_s,
        )  # fmt: skip
        if check and ack.result != mav.MAV_RESULT_ACCEPTED:
            raise MavlinkClientError(f"command {cmd} refused (result {ack.result})", ack.result)
        return ack.result

    def command_int(self, cmd: int, frame: int, params: tuple[float, float, float, float], lat_deg: float,
                    lon_deg: float, alt: float, timeout_s: float = 5.0, check: bool = True) -> int:  # fmt: skip
        """COMMAND_INT (positions as degrees * 1e7); wait for the ACK (sending again without one) and return
        the result code."""
        msg = self.link.mav.command_int_encode(
            self.target_system, 1, frame, cmd, 0, 0, *params, int(round(lat_deg * 1e7)),
            int(round(lon_deg * 1e7)), alt,
        )  # fmt: skip
        ack = self._ask(
            lambda k: self.link.send(msg), lambda m: m.command == cmd, ("COMMAND_ACK",), timeout_s
        )
        if check and ack.result != mav.MAV_RESULT_ACCEPTED:
            raise MavlinkClientError(f"command {cmd} refused (result {ack.result})", ack.result)
        return ack.result

    def set_mode(self, name: str, timeout_s: float = 5.0) -> None:
        """Change mode; once accepted, :attr:`commanded_mode` remembers it (a vehicle found in another mode
        later was taken by someone else: a ground station or a failsafe)."""
        self.command(
            mav.MAV_CMD_DO_SET_MODE,
            mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            self.modes[name],
            timeout_s=timeout_s,
        )
        self.commanded_mode, self.commanded_at_hb = name, self.heartbeats

    def arm(self, timeout_s: float = 5.0) -> None:
        self.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, timeout_s=timeout_s)

    def disarm(self, force: bool = False, timeout_s: float = 5.0) -> None:
        self.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196 if force else 0, timeout_s=timeout_s)

    def takeoff(self, alt_m: float, timeout_s: float = 5.0) -> None:
        self.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, alt_m, timeout_s=timeout_s)

    def land(self, timeout_s: float = 5.0) -> None:
        self.command(mav.MAV_CMD_NAV_LAND, timeout_s=timeout_s)
        self.commanded_mode, self.commanded_at_hb = "LAND", self.heartbeats  # it lands in its LAND mode

    def reposition(self, lat_deg: float, lon_deg: float, alt_m: float, speed_m_s: float = -1.0) -> None:
        """DO_REPOSITION (COMMAND_INT, altitude relative to home)."""
        self.command_int(
            mav.MAV_CMD_DO_REPOSITION, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, (speed_m_s, 0, 0, math.nan),
            lat_deg, lon_deg, alt_m,
        )  # fmt: skip

    def goto_local(self, north_m: float, east_m: float, alt_m: float) -> None:
        """SET_POSITION_TARGET_LOCAL_NED to an absolute local point (altitude above sea level)."""
        mask = 0b110111111000  # position only
        self.link.send(
            self.link.mav.set_position_target_local_ned_encode(
                0,
                self.target_system,
                1,
                mav.MAV_FRAME_LOCAL_NED,
                mask,
                north_m,
                east_m,
                -alt_m,
                0,
                0,
                0,
                0,
                0,
                0,
                0,
                0,
            )  # fmt: skip
        )

    def velocity_local(self, vn_m_s: float, ve_m_s: float) -> None:
        """SET_POSITION_TARGET_LOCAL_NED velocity target (refresh within 3 s or the vehicle stops)."""
        mask = 0b110111000111  # velocity only
        self.link.send(
            self.link.mav.set_position_target_local_ned_encode(
                0,
                self.target_system,
                1,
                mav.MAV_FRAME_LOCAL_NED,
                mask,
                0,
                0,
                0,
                vn_m_s,
                ve_m_s,
                0,
                0,
                0,
                0,
                0,
                0,
            )
        )

    def set_message_interval(self, msg_id: int, interval_s: float | None) -> None:
        """Stream message ``msg_id`` every ``interval_s`` seconds (of the vehicle's time); None: stop it."""
        self.command(
            mav.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, -1.0 if interval_s is None else interval_s * 1e6
        )

    # Parameters ----------------------------------------------------------------------------------------
    def get_param(self, name: str, timeout_s: float = 5.0) -> float:
        req = self.link.mav.param_request_read_encode(self.target_system, 1, name.encode(), -1)
        m = self._ask(
            lambda k: self.link.send(req), lambda m: m.param_id == name, ("PARAM_VALUE",), timeout_s
        )
        return float(m.param_value)

    def set_param(self, name: str, value: float, timeout_s: float = 5.0) -> float:
        req = self.link.mav.param_set_encode(
            self.target_system, 1, name.encode(), value, mav.MAV_PARAM_TYPE_REAL32
        )
        m = self._ask(
            lambda k: self.link.send(req), lambda m: m.param_id == name, ("PARAM_VALUE",), timeout_s
        )
        return float(m.param_value)

    def all_params(self, timeout_s: float = 5.0) -> dict[str, float]:
        """Every parameter: the list, then each one missing from it asked for by index until all are in
        (what a ground station does over a lossy link)."""
        enc = self.link.mav
        first = self._ask(lambda k: self.link.send(enc.param_request_list_encode(self.target_system, 1)),
                          lambda m: True, ("PARAM_VALUE",), timeout_s)  # fmt: skip
        count = first.param_count
        got: dict[int, tuple[str, float]] = {first.param_index: (first.param_id, first.param_value)}
        deadline = time.monotonic() + timeout_s
        quiet_s = min(0.5, timeout_s / RETRIES)
        while len(got) < count:
            try:
                m = self.wait(lambda m: True, quiet_s, types=("PARAM_VALUE",))
                got[m.param_index] = (m.param_id, m.param_value)
                continue
            except MavlinkClientError:
                if time.monotonic() > deadline:
                    raise MavlinkClientError(f"timed out with {len(got)} of {count} parameters") from None
            for i in sorted(set(range(count)) - set(got))[:20]:  # the list went quiet: ask for the gaps
                self.link.send(enc.param_request_read_encode(self.target_system, 1, b"", i))
        return {name: value for name, value in got.values()}

    # Missions ------------------------------------------------------------------------------------------
    def upload_mission(self, waypoints: list[Waypoint], timeout_s: float = 5.0) -> None:
        """Upload home (item 0, ArduPilot convention) followed by ``waypoints``; raise unless accepted.

        Over a lossy link: a count that draws no request is sent again, and so is the last item when
        neither the next request nor the final acknowledgement comes (the vehicle re-requests too)."""
        home = self.latest.get("HOME_POSITION")
        items = [Waypoint(home.latitude / 1e7 if home else 0.0, home.longitude / 1e7 if home else 0.0, 0.0)]
        items += waypoints
        enc = self.link.mav

        def item(seq: int) -> object:
            w = items[seq]
            return enc.mission_item_int_encode(
                self.target_system, 1, seq, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, w.command, 0, 1, w.hold_s, 0, 0,
                math.nan, int(round(w.lat_deg * 1e7)), int(round(w.lon_deg * 1e7)), w.alt_m, 0,
            )  # fmt: skip

        count = enc.mission_count_encode(self.target_system, 1, len(items), 0)
        self.link.send(count)
        last: object = count
        deadline = time.monotonic() + timeout_s * max(1, len(items))
        per_try = timeout_s / RETRIES
        while True:
            try:
                m = self.wait(lambda m: True, min(per_try, max(0.05, deadline - time.monotonic())),
                              types=("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"))  # fmt: skip
            except MavlinkClientError:
                if time.monotonic() >= deadline:
                    raise
                self.link.send(last)  # the request or our item went missing: say it again
                continue
            if m.get_type() == "MISSION_ACK":
                if m.type != mav.MAV_MISSION_ACCEPTED:
                    raise MavlinkClientError(f"mission refused (result {m.type})", m.type)
                return
            if not 0 <= m.seq < len(items):
                continue
            last = item(m.seq)
            self.link.send(last)

    def download_mission(self, timeout_s: float = 5.0) -> list[object]:
        enc = self.link.mav
        count = self._ask(lambda k: self.link.send(enc.mission_request_list_encode(self.target_system, 1, 0)),
                          lambda m: True, ("MISSION_COUNT",), timeout_s).count  # fmt: skip
        items = []
        for seq in range(count):
            req = enc.mission_request_int_encode(self.target_system, 1, seq, 0)
            items.append(self._ask(lambda k, r=req: self.link.send(r), lambda m, s=seq: m.seq == s,
                                   ("MISSION_ITEM_INT",), timeout_s))  # fmt: skip
        self.link.send(enc.mission_ack_encode(self.target_system, 1, mav.MAV_MISSION_ACCEPTED, 0))
        return items
