"""The part every simulated autopilot shares: MAVLink link, parameters, commands, missions, telemetry.

One :class:`Autopilot` is one MAVLink 2 system (its own system id, component 1, its own UDP port). It reads
and writes its vehicle's row of the :class:`sitl.world.World` arrays; subclasses (``copter.py``,
``boat.py``) implement the modes. Everything is driven by :meth:`Autopilot.tick`, called once per world
step with the simulated time: heartbeats, stream rates and failsafe timeouts count simulated time only.

Mode numbers are ArduPilot's (ArduCopter / Rover), so ground stations decode them; mission item 0 is the
home position, as in ArduPilot, and AUTO starts at item 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from seasar.bridges.mavlink import MavlinkUdp, mav
from seasar.sitl.geo import geodetic_from_ned, ned_from_geodetic
from seasar.sitl.world import World

# MAVLink enums used here, named once.
CUSTOM_MODE_ENABLED = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
SAFETY_ARMED = mav.MAV_MODE_FLAG_SAFETY_ARMED
ACCEPTED = mav.MAV_RESULT_ACCEPTED
DENIED = mav.MAV_RESULT_DENIED
UNSUPPORTED = mav.MAV_RESULT_UNSUPPORTED
FAILED = mav.MAV_RESULT_FAILED
TEMP_REJECTED = mav.MAV_RESULT_TEMPORARILY_REJECTED

CAPABILITIES = (
    mav.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)
FLIGHT_SW_VERSION = (0 << 24) | (1 << 16) | (0 << 8) | 255  # 0.1.0 official
GCS_TYPES = {mav.MAV_TYPE_GCS, mav.MAV_TYPE_ONBOARD_CONTROLLER}

# Telemetry groups (ArduPilot SRx_ names): message id -> which rate field drives it by default.
POSITION_MSGS = ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED")
ATTITUDE_MSGS = ("ATTITUDE",)
STATUS_MSGS = (
    "SYS_STATUS", "BATTERY_STATUS", "EXTENDED_SYS_STATE", "MISSION_CURRENT", "SYSTEM_TIME", "GPS_RAW_INT",
    "VFR_HUD",
)  # fmt: skip


@dataclass
class Param:
    value: float
    ptype: int = mav.MAV_PARAM_TYPE_REAL32
    lo: float = -math.inf
    hi: float = math.inf


@dataclass
class MissionItem:
    """A stored mission item; x/y are degrees * 1e7 for global frames, as MISSION_ITEM_INT carries them."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float

    @classmethod
    def from_msg(cls, m: object) -> MissionItem:
        x, y = m.x, m.y
        if m.get_type() == "MISSION_ITEM":  # float degrees
            x, y = int(round(m.x * 1e7)), int(round(m.y * 1e7))
        return cls(m.seq, m.frame, m.command, m.current, m.autocontinue, m.param1, m.param2, m.param3, m.param4,
                   int(x), int(y), float(m.z))  # fmt: skip


class Autopilot:
    """Base autopilot for vehicle ``index`` of its kind in ``world``. Subclasses define the modes."""

    MAV_TYPE: int = mav.MAV_TYPE_GENERIC
    MODES: dict[str, int] = {}
    DEFAULT_MODE: str = ""
    KIND: str = ""

    def __init__(self, world: World, index: int, sysid: int, bind: tuple[str, int]) -> None:
        self.world = world
        self.sc = world.sc
        self.index = index
        self.sysid = sysid
        self.link = MavlinkUdp(sysid, 1, bind=bind)
        self.mode = self.MODES[self.DEFAULT_MODE]
        self.armed = False
        self.home_ne = (0.0, 0.0)
        self.home_alt_m = 0.0
        self.mission: list[MissionItem] = []
        self.mission_seq = 0
        self._upload: dict | None = None
        self._last_controller_hb_ns = -1
        self.link_lost = False
        self.battery_failsafe = False
        self.params: dict[str, Param] = self.default_params()
        self._param_names = list(self.params)
        self._intervals_ns: dict[str, int] = {}
        self._next_due_ns: dict[str, int] = {}
        self._earliest_due_ns = 0
        self._pending_text: list[tuple[int, str]] = []
        self.set_home_here()
        self._apply_rates()

    # Identity and helpers -------------------------------------------------------------------------------
    @property
    def name(self) -> str:
        return f"{self.KIND}/{self.sysid}"

    @property
    def port(self) -> int:
        return self.link.port

    def connection_string(self) -> str:
        host = self.link.sock.getsockname()[0]
        return f"udpout:{host}:{self.port}"

    def mode_name(self) -> str:
        for k, v in self.MODES.items():
            if v == self.mode:
                return k
        return str(self.mode)

    def text(self, severity: int, msg: str) -> None:
        """Queue a STATUSTEXT (sent on the next tick)."""
        self._pending_text.append((severity, msg))

    def position_ne(self) -> tuple[float, float]:
        raise NotImplementedError

    def altitude_m(self) -> float:
        return 0.0

    def velocity_ne(self) -> tuple[float, float]:
        raise NotImplementedError

    def set_home_here(self) -> None:
        self.home_ne = self.position_ne()
        self.home_alt_m = self.altitude_m()

    def local_from_global(self, lat_e7: int, lon_e7: int) -> tuple[float, float]:
        a = self.sc.area
        return ned_from_geodetic(lat_e7 / 1e7, lon_e7 / 1e7, a.origin_lat_deg, a.origin_lon_deg)

    def global_from_local(self, north_m: float, east_m: float) -> tuple[int, int]:
        a = self.sc.area
        lat, lon = geodetic_from_ned(north_m, east_m, a.origin_lat_deg, a.origin_lon_deg)
        return int(round(lat * 1e7)), int(round(lon * 1e7))

    # Parameters -----------------------------------------------------------------------------------------
    def default_params(self) -> dict[str, Param]:
        fs = self.sc.failsafe
        r = self.sc.mavlink.rates
        i8 = mav.MAV_PARAM_TYPE_INT8
        return {
            "SYSID_THISMAV": Param(float(self.sysid), mav.MAV_PARAM_TYPE_INT16, 1, 254),
            "FS_GCS_ENABLE": Param({"none": 0.0, "rtl": 1.0, "hold": 2.0}[fs.link_loss_action], i8, 0, 2),
            "FS_GCS_TIMEOUT": Param(fs.link_loss_timeout_s, lo=0.5, hi=600.0),
            "SR0_POSITION": Param(r.position_hz, lo=0.0, hi=50.0),
            "SR0_EXTRA1": Param(r.attitude_hz, lo=0.0, hi=50.0),
            "SR0_EXT_STAT": Param(r.status_hz, lo=0.0, hi=50.0),
            "WP_RADIUS": Param(2.0, lo=0.1, hi=100.0),
        }

    def on_param_set(self, name: str, value: float) -> None:
        if name.startswith("SR0_"):
            self._apply_rates()

    def _apply_rates(self) -> None:
        def ns(hz: float) -> int:
            return 0 if hz <= 0 else int(round(1e9 / hz))

        pos, att, st = (self.params[k].value for k in ("SR0_POSITION", "SR0_EXTRA1", "SR0_EXT_STAT"))
        for n in POSITION_MSGS:
            self._intervals_ns[n] = ns(pos)
        for n in ATTITUDE_MSGS:
            self._intervals_ns[n] = ns(att)
        for n in STATUS_MSGS:
            self._intervals_ns[n] = ns(st)
        self._intervals_ns["HEARTBEAT"] = ns(1.0)
        self._earliest_due_ns = 0
        self._intervals_ns.setdefault("HOME_POSITION", ns(0.2))

    def _send_param(self, idx: int, to: tuple[str, int] | None = None) -> None:
        name = self._param_names[idx]
        p = self.params[name]
        self.link.send(
            self.link.mav.param_value_encode(name.encode(), p.value, p.ptype, len(self._param_names), idx), to
        )

    # The tick ---------------------------------------------------------------------------------------------
    def tick(self, now_ns: int, readable: bool = True) -> None:
        """Handle everything received, run the failsafes and modes, and send due telemetry.

        ``readable`` false skips the receive syscall (the fleet polls all sockets at once).
        """
        for m, addr in self.link.recv_all() if readable else ():
            try:
                self.handle(m, addr, now_ns)
            except Exception as e:  # noqa: BLE001 - a malformed-but-parsable message must not stop the vehicle
                self.link.stats.rx_bad += 1
                self.text(mav.MAV_SEVERITY_WARNING, f"dropped {m.get_type()}: {e.__class__.__name__}")
        self.failsafes(now_ns)
        self.control(now_ns)
        self.telemetry(now_ns)

    def control(self, now_ns: int) -> None:  # subclasses write world commands
        raise NotImplementedError

    # Failsafes ---------------------------------------------------------------------------------------------
    def failsafes(self, now_ns: int) -> None:
        timeout_ns = int(self.params["FS_GCS_TIMEOUT"].value * 1e9)
        action = int(self.params["FS_GCS_ENABLE"].value)
        if (
            action
            and self.armed
            and self._last_controller_hb_ns >= 0
            and now_ns - self._last_controller_hb_ns > timeout_ns
            and not self.link_lost
        ):
            self.link_lost = True
            if self.mode == self.MODES["GUIDED"]:
                self.text(
                    mav.MAV_SEVERITY_CRITICAL, "Failsafe: link lost, " + ("RTL" if action == 1 else "hold")
                )
                self.on_link_loss(action)

    def on_link_loss(self, action: int) -> None:
        raise NotImplementedError

    # Incoming messages -------------------------------------------------------------------------------------
    def handle(self, m: object, addr: tuple[str, int], now_ns: int) -> None:
        t = m.get_type()
        tgt = getattr(m, "target_system", None)
        if tgt is not None and tgt not in (0, self.sysid):
            return
        if t == "HEARTBEAT":
            peer = self.link.peers.get(addr)
            if peer is not None:
                peer.sysid, peer.compid, peer.mav_type = m.get_srcSystem(), m.get_srcComponent(), m.type
                peer.last_heartbeat_ns = now_ns
            if m.type in GCS_TYPES:
                self._last_controller_hb_ns = now_ns
                if self.link_lost:
                    self.link_lost = False
                    self.text(mav.MAV_SEVERITY_INFO, "Link regained")
        elif t in ("COMMAND_LONG", "COMMAND_INT"):
            self._on_command(m, addr)
        elif t == "SET_MODE":
            ok = self.set_mode(m.custom_mode) if m.base_mode & CUSTOM_MODE_ENABLED else False
            self._ack(mav.MAV_CMD_DO_SET_MODE, ACCEPTED if ok else DENIED, addr)
        elif t == "PARAM_REQUEST_LIST":
            for i in range(len(self._param_names)):
                self._send_param(i, addr)
        elif t == "PARAM_REQUEST_READ":
            name = m.param_id.rstrip("\x00") if isinstance(m.param_id, str) else m.param_id
            if m.param_index >= 0 and m.param_index < len(self._param_names):
                self._send_param(m.param_index, addr)
            elif name in self.params:
                self._send_param(self._param_names.index(name), addr)
        elif t == "PARAM_SET":
            name = m.param_id.rstrip("\x00")
            if name in self.params:
                p = self.params[name]
                if math.isfinite(m.param_value) and p.lo <= m.param_value <= p.hi:
                    p.value = float(m.param_value)
                    self.on_param_set(name, p.value)
                self._send_param(self._param_names.index(name), addr)
        elif t == "REQUEST_DATA_STREAM":
            self._on_request_data_stream(m)
        elif t in ("SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT"):
            if self.mode == self.MODES["GUIDED"]:
                self.on_position_target(m)
        elif t.startswith("MISSION_"):
            self._on_mission(m, addr)
        elif t == "TIMESYNC":
            self.on_timesync(m, addr)

    def decode_position_target(self, m: object) -> tuple[str, tuple[float, ...]]:
        """A SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT in the local frame.

        Returns ``("position", (north_m, east_m, alt_m))`` (altitude above sea level; the current one when
        z is ignored), ``("velocity", (vn_m_s, ve_m_s))``, or ``("none", ())``. Body frames are rotated by
        the vehicle's yaw; offset frames are taken from its position.
        """
        mask = m.type_mask
        has_pos = (mask & 0b011) != 0b011
        has_alt = not mask & 0b100
        has_vel = (mask & 0b011000) != 0b011000
        frame = m.coordinate_frame
        body = frame in (mav.MAV_FRAME_BODY_OFFSET_NED, mav.MAV_FRAME_BODY_NED)
        c, s = math.cos(self.yaw_rad()), math.sin(self.yaw_rad())
        if m.get_type() == "SET_POSITION_TARGET_GLOBAL_INT":
            if has_pos:
                n, e = self.local_from_global(m.lat_int, m.lon_int)
                rel = frame in (mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
                alt = (self.home_alt_m + m.alt if rel else m.alt) if has_alt else self.altitude_m()
                return "position", (n, e, alt)
            return ("velocity", (m.vx, m.vy)) if has_vel else ("none", ())
        if has_pos:
            x, y, z = m.x, m.y, m.z
            if body:
                x, y = c * x - s * y, s * x + c * y
            if body or frame == mav.MAV_FRAME_LOCAL_OFFSET_NED:
                n0, e0 = self.position_ne()
                return "position", (n0 + x, e0 + y, self.altitude_m() - z if has_alt else self.altitude_m())
            return "position", (x, y, -z if has_alt else self.altitude_m())
        if has_vel:
            vx, vy = (c * m.vx - s * m.vy, s * m.vx + c * m.vy) if body else (m.vx, m.vy)
            return "velocity", (vx, vy)
        return "none", ()

    def on_timesync(self, m: object, addr: tuple[str, int]) -> None:
        """TIMESYNC: answer requests (tc1 == 0); responses feed the lockstep barrier (see fleet.py)."""
        if m.tc1 == 0:
            self.link.send(self.link.mav.timesync_encode(self.world.now_ns, m.ts1), addr)
        else:
            peer = self.link.peers.get(addr)
            if peer is not None:  # a peer that answers our requests takes part in lockstep
                peer.extra["timesync_ns"] = m.ts1
                peer.extra["lockstep"] = True

    def _on_request_data_stream(self, m: object) -> None:
        hz = float(m.req_message_rate) if m.start_stop else 0.0
        sid = m.req_stream_id
        if sid in (mav.MAV_DATA_STREAM_ALL, mav.MAV_DATA_STREAM_POSITION):
            self.params["SR0_POSITION"].value = hz
        if sid in (mav.MAV_DATA_STREAM_ALL, mav.MAV_DATA_STREAM_EXTRA1):
            self.params["SR0_EXTRA1"].value = hz
        if sid in (mav.MAV_DATA_STREAM_ALL, mav.MAV_DATA_STREAM_EXTENDED_STATUS):
            self.params["SR0_EXT_STAT"].value = hz
        self._apply_rates()

    # Commands ----------------------------------------------------------------------------------------------
    def _ack(self, command: int, result: int, addr: tuple[str, int]) -> None:
        self.link.send(self.link.mav.command_ack_encode(command, result), addr)

    def _on_command(self, m: object, addr: tuple[str, int]) -> None:
        cmd = m.command
        is_int = m.get_type() == "COMMAND_INT"
        p = [m.param1, m.param2, m.param3, m.param4]
        if is_int:
            lat_e7, lon_e7, alt = m.x, m.y, m.z
            p5, p6, p7 = lat_e7 / 1e7, lon_e7 / 1e7, alt
        else:
            p5, p6, p7 = m.param5, m.param6, m.param7
            lat_e7, lon_e7 = int(round(p5 * 1e7)), int(round(p6 * 1e7))
        result = UNSUPPORTED
        if cmd == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            result = self.arm(p[0] >= 0.5, force=abs(p[1] - 21196.0) < 0.5)
        elif cmd == mav.MAV_CMD_DO_SET_MODE:
            result = ACCEPTED if (int(p[0]) & CUSTOM_MODE_ENABLED) and self.set_mode(int(p[1])) else DENIED
        elif cmd == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._set_interval(int(p[0]), p[1])
        elif cmd == mav.MAV_CMD_REQUEST_MESSAGE:
            result = ACCEPTED if self._send_named(self._msg_name(int(p[0])), addr) else UNSUPPORTED
        elif cmd == mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._send_named("AUTOPILOT_VERSION", addr)
            result = ACCEPTED
        elif cmd == mav.MAV_CMD_GET_HOME_POSITION:
            self._send_named("HOME_POSITION", addr)
            result = ACCEPTED
        elif cmd == mav.MAV_CMD_DO_SET_HOME:
            if p[0] >= 0.5:
                self.set_home_here()
            else:
                self.home_ne = self.local_from_global(lat_e7, lon_e7)
                self.home_alt_m = float(p7)
            result = ACCEPTED
        elif cmd == mav.MAV_CMD_MISSION_START:
            result = self.start_mission(int(p[0]))
        else:
            result = self.vehicle_command(cmd, p, lat_e7, lon_e7, float(p7), is_int, m)
        self._ack(cmd, result, addr)

    def vehicle_command(
        self, cmd: int, p: list[float], lat_e7: int, lon_e7: int, alt: float, is_int: bool, m: object
    ) -> int:
        return UNSUPPORTED

    def arm(self, arm: bool, force: bool = False) -> int:
        raise NotImplementedError

    def set_mode(self, custom_mode: int) -> bool:
        if custom_mode not in self.MODES.values():
            return False
        if custom_mode != self.mode:
            old = self.mode
            self.mode = custom_mode
            self.on_mode_change(old)
        return True

    def on_mode_change(self, old: int) -> None:
        pass

    def _msg_name(self, msgid: int) -> str:
        cls = mav.mavlink_map.get(msgid)
        return cls.msgname if cls is not None else ""

    def _set_interval(self, msgid: int, interval_us: float) -> int:
        name = self._msg_name(msgid)
        if name not in self._builders():
            return UNSUPPORTED
        if interval_us < 0:
            self._intervals_ns[name] = 0
        elif interval_us == 0:
            self._intervals_ns.pop(name, None)
            self._apply_rates()
        else:
            self._intervals_ns[name] = int(interval_us * 1000)
        self._next_due_ns.pop(name, None)
        self._earliest_due_ns = 0
        return ACCEPTED

    # Missions ---------------------------------------------------------------------------------------------
    def _on_mission(self, m: object, addr: tuple[str, int]) -> None:
        t = m.get_type()
        mtype = getattr(m, "mission_type", 0)
        send = self.link.send
        enc = self.link.mav
        src = (m.get_srcSystem(), m.get_srcComponent())
        if mtype != mav.MAV_MISSION_TYPE_MISSION:
            if t == "MISSION_REQUEST_LIST":
                send(enc.mission_count_encode(*src, 0, mtype), addr)
            elif t == "MISSION_COUNT":
                send(enc.mission_ack_encode(*src, mav.MAV_MISSION_UNSUPPORTED, mtype), addr)
            return
        if t == "MISSION_COUNT":
            if m.count == 0:
                self.mission = []
                self.mission_seq = 0
                send(enc.mission_ack_encode(*src, mav.MAV_MISSION_ACCEPTED, 0), addr)
                return
            self._upload = {"count": m.count, "items": [None] * m.count, "addr": addr, "src": src}
            send(enc.mission_request_int_encode(*src, 0, 0), addr)
        elif t in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            up = self._upload
            if up is None or addr != up["addr"]:
                send(enc.mission_ack_encode(*src, mav.MAV_MISSION_OPERATION_CANCELLED, 0), addr)
                return
            seq = m.seq
            nxt = next((i for i, it in enumerate(up["items"]) if it is None), None)
            if seq != nxt:
                if nxt is not None:
                    send(enc.mission_request_int_encode(*src, nxt, 0), addr)
                return
            up["items"][seq] = MissionItem.from_msg(m)
            if seq + 1 < up["count"]:
                send(enc.mission_request_int_encode(*src, seq + 1, 0), addr)
            else:
                self.mission = up["items"]
                self.mission_seq = 1 if len(self.mission) > 1 else 0
                self._upload = None
                send(enc.mission_ack_encode(*src, mav.MAV_MISSION_ACCEPTED, 0), addr)
                self.text(mav.MAV_SEVERITY_INFO, f"Mission: {len(self.mission)} items")
        elif t == "MISSION_REQUEST_LIST":
            send(enc.mission_count_encode(*src, len(self.mission), 0), addr)
        elif t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            if 0 <= m.seq < len(self.mission):
                it = self.mission[m.seq]
                if t == "MISSION_REQUEST_INT":
                    msg = enc.mission_item_int_encode(
                        *src, it.seq, it.frame, it.command, int(it.seq == self.mission_seq), it.autocontinue,
                        it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, 0,
                    )  # fmt: skip
                else:
                    msg = enc.mission_item_encode(
                        *src, it.seq, it.frame, it.command, int(it.seq == self.mission_seq), it.autocontinue,
                        it.param1, it.param2, it.param3, it.param4, it.x / 1e7, it.y / 1e7, it.z, 0,
                    )  # fmt: skip
                send(msg, addr)
            else:
                send(enc.mission_ack_encode(*src, mav.MAV_MISSION_INVALID_SEQUENCE, 0), addr)
        elif t == "MISSION_CLEAR_ALL":
            self.mission = []
            self.mission_seq = 0
            send(enc.mission_ack_encode(*src, mav.MAV_MISSION_ACCEPTED, 0), addr)
        elif t == "MISSION_SET_CURRENT":
            if 0 <= m.seq < len(self.mission):
                self.mission_seq = max(1, m.seq) if len(self.mission) > 1 else m.seq
                self.on_mission_item_changed()
                send(enc.mission_current_encode(self.mission_seq, len(self.mission)), addr)

    def start_mission(self, first: int = 0) -> int:
        if len(self.mission) < 2:
            return DENIED
        self.mission_seq = max(1, first)
        self.set_mode(self.MODES["AUTO"])
        self.on_mission_item_changed()
        return ACCEPTED

    def on_mission_item_changed(self) -> None:
        pass

    def mission_item_done(self) -> None:
        """Mark the current item reached and move to the next (or stop at the end)."""
        self.link.send(self.link.mav.mission_item_reached_encode(self.mission_seq))
        if self.mission_seq + 1 < len(self.mission):
            self.mission_seq += 1
            self.on_mission_item_changed()
        else:
            self.mission_seq = len(self.mission)  # past the end: mission complete
            self.text(mav.MAV_SEVERITY_INFO, "Mission complete")
            self.on_mission_complete()

    def on_mission_complete(self) -> None:
        pass

    def item_target(self, it: MissionItem) -> tuple[float, float, float]:
        """Local (north, east, altitude above sea) of a mission item; lat/lon 0 means 'here'."""
        if it.x == 0 and it.y == 0:
            n, e = self.position_ne()
        else:
            n, e = self.local_from_global(it.x, it.y)
        alt = it.z
        if it.frame in (mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
            alt = self.home_alt_m + it.z
        return n, e, alt

    # Telemetry --------------------------------------------------------------------------------------------
    def telemetry(self, now_ns: int) -> None:
        for sev, txt in self._pending_text:
            self.link.send(self.link.mav.statustext_encode(sev, txt[:50].encode()))
        self._pending_text.clear()
        if not self.link.peers or now_ns < self._earliest_due_ns:
            return
        earliest = 1 << 62
        nd = self._next_due_ns
        for name, interval in self._intervals_ns.items():
            if interval <= 0:
                continue
            due = nd.get(name, 0)
            if now_ns >= due and (name != "MISSION_CURRENT" or self.mission):
                self._send_named(name, None)
                # Phase is fixed in simulated time: sends fall on multiples of the interval (the first
                # one after a rate change comes at once), so a client that samples every k intervals
                # always reads the state at its own instants.
                due = nd[name] = (now_ns // interval + 1) * interval
            earliest = min(earliest, due)
        self._earliest_due_ns = earliest

    def _builders(self) -> dict:
        b = self.__dict__.get("_builder_table")
        if b is None:
            b = self._builder_table = self._make_builders()
        return b

    def _make_builders(self) -> dict:
        return {
            "HEARTBEAT": self._heartbeat,
            "SYS_STATUS": self._sys_status,
            "BATTERY_STATUS": self._battery_status,
            "GLOBAL_POSITION_INT": self._global_position_int,
            "LOCAL_POSITION_NED": self._local_position_ned,
            "ATTITUDE": self._attitude,
            "HOME_POSITION": self._home_position,
            "EXTENDED_SYS_STATE": self._extended_sys_state,
            "AUTOPILOT_VERSION": self._autopilot_version,
            "GPS_RAW_INT": self._gps_raw_int,
            "VFR_HUD": self._vfr_hud,
            "MISSION_CURRENT": self._mission_current,
            "SYSTEM_TIME": self._system_time,
        }

    def _send_named(self, name: str, to: tuple[str, int] | None) -> bool:
        b = self._builders().get(name)
        if b is None:
            return False
        self.link.send(b(), to)
        return True

    def time_boot_ms(self) -> int:
        return (self.world.now_ns // 1_000_000) & 0xFFFFFFFF

    def _heartbeat(self) -> object:
        base = CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.mode in (self.MODES.get("GUIDED"), self.MODES.get("AUTO")):
            base |= mav.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.armed:
            base |= SAFETY_ARMED
        status = mav.MAV_STATE_ACTIVE if self.armed else mav.MAV_STATE_STANDBY
        if self.battery_failsafe or self.link_lost:
            status = mav.MAV_STATE_CRITICAL
        return self.link.mav.heartbeat_encode(
            self.MAV_TYPE, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, base, self.mode, status
        )

    def battery(self) -> tuple[float, float, float, int, float]:
        """(voltage V, current A, consumed mAh, remaining %, consumed Wh); subclasses override."""
        return 0.0, 0.0, 0.0, -1, 0.0

    def charge_state(self) -> int:
        return mav.MAV_BATTERY_CHARGE_STATE_OK

    def _sys_status(self) -> object:
        v, a, _, pct, _ = self.battery()
        sensors = (
            mav.MAV_SYS_STATUS_SENSOR_3D_GYRO
            | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | mav.MAV_SYS_STATUS_SENSOR_GPS
            | mav.MAV_SYS_STATUS_SENSOR_BATTERY
        )
        s = self.link.stats
        return self.link.mav.sys_status_encode(
            sensors,
            sensors,
            sensors,
            100,
            int(v * 1000),
            int(a * 100),
            pct,
            0,
            min(s.rx_bad, 65535),
            0,
            0,
            0,
            0,
        )

    def _battery_status(self) -> object:
        v, a, mah, pct, wh = self.battery()
        volts = [int(v * 1000)] + [65535] * 9
        return self.link.mav.battery_status_encode(
            0, mav.MAV_BATTERY_FUNCTION_ALL, mav.MAV_BATTERY_TYPE_LIPO, 32767, volts, int(a * 100), int(mah),
            int(round(wh * 36.0)), pct, 0, self.charge_state(),
        )  # fmt: skip

    def _global_position_int(self) -> object:
        n, e = self.position_ne()
        lat, lon = self.global_from_local(n, e)
        vn, ve = self.velocity_ne()
        alt = self.altitude_m()
        hdg = int(math.degrees(self.yaw_rad()) % 360 * 100)
        return self.link.mav.global_position_int_encode(
            self.time_boot_ms(), lat, lon, int(alt * 1000), int((alt - self.home_alt_m) * 1000), int(vn * 100),
            int(ve * 100), int(-self.climb_m_s() * 100), hdg,
        )  # fmt: skip

    def _local_position_ned(self) -> object:
        n, e = self.position_ne()
        vn, ve = self.velocity_ne()
        return self.link.mav.local_position_ned_encode(
            self.time_boot_ms(), n, e, -self.altitude_m(), vn, ve, -self.climb_m_s()
        )

    def _gps_raw_int(self) -> object:
        n, e = self.position_ne()
        lat, lon = self.global_from_local(n, e)
        vn, ve = self.velocity_ne()
        cog = int(math.degrees(math.atan2(ve, vn)) % 360 * 100)
        return self.link.mav.gps_raw_int_encode(
            self.world.now_ns // 1000, 3, lat, lon, int(self.altitude_m() * 1000), 80, 120,
            int(math.hypot(vn, ve) * 100), cog, 14,
        )  # fmt: skip

    def _vfr_hud(self) -> object:
        vn, ve = self.velocity_ne()
        gs = math.hypot(vn, ve)
        hdg = int(math.degrees(self.yaw_rad()) % 360)
        return self.link.mav.vfr_hud_encode(
            gs, gs, hdg, self.throttle_pct(), self.altitude_m(), self.climb_m_s()
        )

    def _attitude(self) -> object:
        r, p, y = self.attitude_rad()
        return self.link.mav.attitude_encode(self.time_boot_ms(), r, p, y, 0.0, 0.0, 0.0)

    def _home_position(self) -> object:
        lat, lon = self.global_from_local(*self.home_ne)
        return self.link.mav.home_position_encode(
            lat, lon, int(self.home_alt_m * 1000), self.home_ne[0], self.home_ne[1], -self.home_alt_m,
            [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
        )  # fmt: skip

    def landed_state(self) -> int:
        return mav.MAV_LANDED_STATE_ON_GROUND

    def _extended_sys_state(self) -> object:
        return self.link.mav.extended_sys_state_encode(mav.MAV_VTOL_STATE_UNDEFINED, self.landed_state())

    def _autopilot_version(self) -> object:
        return self.link.mav.autopilot_version_encode(
            CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0x5EA5, 0x0001, self.sysid
        )

    def _mission_current(self) -> object:
        return self.link.mav.mission_current_encode(self.mission_seq, len(self.mission))

    def _system_time(self) -> object:
        return self.link.mav.system_time_encode(0, self.time_boot_ms())

    # Kinematic views subclasses provide -----------------------------------------------------------------
    def yaw_rad(self) -> float:
        return 0.0

    def climb_m_s(self) -> float:
        return 0.0

    def attitude_rad(self) -> tuple[float, float, float]:
        return 0.0, 0.0, self.yaw_rad()

    def throttle_pct(self) -> int:
        return 0
