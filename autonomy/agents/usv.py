"""The USV's onboard brain: second-phase search over the UAVs' fused map and charging service.

Each period (``time.agent_period_s`` of simulated time, 2 s in the bundled scenarios) the USV

- fuses the UAV maps it receives (Eq. (13), element-wise max of the latest counts of every UAV);
- updates its verification map from its own short-range sensor and publishes a confirmed target the first
  time a cell's posterior under that sensor reaches ``confirm_p`` (a cell falling to ``clear_p`` is
  cleared); USVs share their verification counts on ``sar/usv/<id>/probmap`` so all of them agree which
  cells are resolved;
- every ``replan_s``, when the set of unresolved cells above epsilon has changed, plans routes for all live
  USVs with the planner policy (every USV runs the same deterministic plan on the same inputs and keeps
  its own route), uploads its route as a MAVLink mission and flies it in AUTO;
- every ``schedule_s`` runs the charging scheduler policy over the open requests (the same on every USV),
  publishes its own assignments, and while it has a UAV to serve steers to the rendezvous in GUIDED and
  holds a steady course once the UAV is close, until the UAV is on its deck; the search route then
  resumes with the UAV charging aboard.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from seasar.autonomy.agents.inbox import run_context
from seasar.autonomy.agents.node import Brain, Node
from seasar.autonomy.agents.override import BACK, STANDING, TAKEN, Override
from seasar.autonomy.charging import SCHEDULERS, make_scheduler
from seasar.autonomy.charging.base import (
    Assignment,
    FleetConstants,
    OpenRequest,
    Plan,
    UAVStatus,
    USVCommand,
    USVStatus,
)
from seasar.autonomy.charging.follow import predicted_request
from seasar.autonomy.driftmap import CloudSpec, cloud_for
from seasar.autonomy.plan import PLANNERS, plan_routes
from seasar.autonomy.plan.follow import drift_stations
from seasar.autonomy.probmap import probability
from seasar.bridges.mavlink import mav
from seasar.bridges.mavlink_client import MavlinkClientError, Waypoint
from seasar.bridges.zenoh import keys
from seasar.bridges.zenoh.checks import RunContext
from seasar.bridges.zenoh.codecs import (
    CameraDetections,
    ChargingAssignment,
    ChargingRequest,
    ConfirmedTarget,
    LandedState,
    LogLevel,
    ProbMap,
    UsvPlan,
    VehicleState,
)
from seasar.sitl.scenario import Scenario

STEADY_COURSE_M = 250.0  # hold a steady course once the UAV is this close
STEADY_SPEED_M_S = 1.0  # the steady course's speed, on the USV's heading, while the UAV comes down onto it
COMMIT_M = 50.0  # a UAV descending (or waiting with a request) this close to a USV is that USV's, for good
ALONGSIDE_M = 10.0  # a USV picking up a UAV from the water stops this close to it
PREPOSITION_MIN_SPEED_M_S = 1.0  # an idle USV leaves its search route when the scheduler wants it this fast
PREPOSITION_LINGER_S = 60.0  # ... and resumes it once the scheduler has not wanted that for this long
PREPOSITION_ARRIVED_M = 5.0  # a pre-positioning USV stops this close to the commanded point
STATIONS_S = 60.0  # the drift stations (planner / scheduler ``follow``) are worked out again this often
STATION_MOVED_M = 300.0  # the ``follow`` planner replans when a station has moved this far
DRIFT_HORIZON_MARGIN_S = 600.0  # the cloud's horizon past the mission's end: the UAV agents' (uav.py), so the
# agents of one process share one cloud


def _out(states: dict[int, VehicleState], sid: int) -> bool:
    """Whether vehicle ``sid`` is out of the mission by its telemetry: a fault put it out of action, or its
    agent stands back (an operator has it)."""
    st = states.get(sid)
    return st is not None and (st.disabled or st.agent_standby)


def _cancellation(old: ChargingAssignment, now_ns: int) -> ChargingAssignment:
    """What tells the UAV of ``old`` that its USV no longer serves that request."""
    return ChargingAssignment(
        now_ns,
        old.request_id,
        old.uav_id,
        old.usv_id,
        old.rendezvous_north_m,
        old.rendezvous_east_m,
        old.eta_stamp_ns,
        cancelled=True,
    )


def _ensure_guided(c: Any) -> None:
    if c.mode_name() != "GUIDED":
        c.set_mode("GUIDED")


@dataclass(frozen=True)
class USVConfig:
    """What a USV's brain is given for the run, fixed from its start to its end."""

    sc: Scenario
    sysid: int  # ours
    usv_sysids: tuple[int, ...]
    uav_sysids: tuple[int, ...]
    planner: str = PLANNERS.default  # the second-phase route planner, by its name in the planner registry
    scheduler: str = SCHEDULERS.default  # the charging scheduler, by its name in the scheduler registry
    epsilon: float = 0.6  # a cell the UAVs saw is a route candidate above this probability
    confirm_p: float = 0.995  # a cell's verification probability that confirms its target
    clear_p: float = 0.01  # ... and that clears it
    replan_s: float = 120.0  # the route is planned again this often (if its candidates changed)
    schedule_s: float = 10.0  # the charging scheduler runs this often
    share_s: float = 30.0  # the verification counts go out to the other USVs this often
    max_route_points: int = 60  # the route covers at most this many candidates, the most probable first

    @cached_property
    def constants(self) -> FleetConstants:
        """The charging rules' quantities (thresholds, the charge), from the scenario's vehicles."""
        return FleetConstants.from_params(self.sc.uav, self.sc.usv, self.sc.charger)

    @cached_property
    def replan_ns(self) -> int:
        return int(self.replan_s * 1e9)

    @cached_property
    def schedule_ns(self) -> int:
        return int(self.schedule_s * 1e9)

    @cached_property
    def share_ns(self) -> int:
        return int(self.share_s * 1e9)


@dataclass(eq=False)
class USVState:
    """What a USV's brain has learnt and decided so far; its periods change it."""

    fused_pos: np.ndarray  # [n_cells, n_cells] int32: the UAVs' maps, max-fused (Eq. (13))
    fused_neg: np.ndarray
    ver_pos: np.ndarray  # [n_cells, n_cells] int32: the USVs' verification counts (own sensor, max-fused)
    ver_neg: np.ndarray
    # What changed in the verification counts since _verify last looked: every cell ("all"), the flat
    # indices of the cells this USV's sensor saw (a list of arrays), or nothing (None).
    ver_changed: str | list[np.ndarray] | None = "all"
    uav_maps: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)  # since the last fusion
    uav_states: dict[int, VehicleState] = field(default_factory=dict)  # latest telemetry per vehicle
    usv_states: dict[int, VehicleState] = field(default_factory=dict)
    requests: dict[int, ChargingRequest] = field(default_factory=dict)  # latest per UAV
    confirmed: set[tuple[int, int]] = field(default_factory=set)  # (row, col) of the confirmed targets
    live: tuple[str, ...] = ()  # the agents in the mission, by the latest clock
    stood_down: bool = False  # a fault put our boat out of action
    override: Override = field(default_factory=lambda: Override(("GUIDED", "AUTO", "HOLD")))  # override.py
    route_cells: tuple = ()  # the fleet's second-phase candidate cells
    route: tuple = ()  # this USV's own route over them
    serving: dict[int, ChargingAssignment] = field(default_factory=dict)  # uav -> my assignment
    committed: dict[int, int] = field(default_factory=dict)  # uav -> the USV it is coming down onto
    commands: dict[int, USVCommand] = field(default_factory=dict)  # the latest plan's, per USV
    # What the hull is doing: "idle" (no route of its own: holding), "search" (its route, in AUTO), "serve"
    # (steering for a UAV, or a steady course under it) or "preposition" (where the scheduler wants it).
    # Strings, not an enum: these comparisons run every period, and an Enum member costs a lookup in 3.11.
    mode: str = "idle"
    preposition: USVCommand | None = None  # the scheduler's latest command while we have nothing to serve
    preposition_wanted_ns: int = 0  # when the scheduler last wanted this USV to pre-position
    stations: np.ndarray | None = None  # the drift stations [K, 2] (``follow`` only), None before the first
    route_stations: np.ndarray | None = None  # ... those the current route was planned to
    next_stations_ns: int = 0
    next_plan_ns: int = 0
    next_schedule_ns: int = 0
    next_share_ns: int = 0


class USVBrain(Brain):
    """One USV's onboard brain: its configuration for the run (``cfg``), what it has learnt and decided
    (``state``), and the charging scheduler it runs (made at ``start``)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        """Takes the fields of :class:`USVConfig`."""
        cfg = self.cfg = USVConfig(*args, **kwargs)
        n = cfg.sc.n_cells
        self.state = USVState(*(np.zeros((n, n), np.int32) for _ in range(4)))
        self._scheduler: Any = None

    def subscriptions(self) -> list[str]:
        return list(keys.agent_reads("usv", self.cfg.sysid))

    def run_context(self) -> RunContext:
        return run_context(self.cfg.sc)

    def start(self, node: Node) -> None:
        self._scheduler = make_scheduler(self.cfg.scheduler, self.cfg.constants)
        self._scheduler.reset()
        if hasattr(self._scheduler, "set_stations"):  # ``follow``: predictions clipped to the area
            self._scheduler.area_m = self.cfg.sc.area.grid.size_m

    # Inputs ----------------------------------------------------------------------------------------------
    def _ingest(self, node: Node, inputs: list[tuple[str, Any]]) -> None:
        s = self.state
        uav_states, usv_states = s.uav_states, s.usv_states
        for key, msg in inputs:
            parts = keys.parse_key(key)
            if type(msg) is VehicleState:  # most of what a period takes: every vehicle's telemetry
                (uav_states if parts.kind == "uav" else usv_states)[msg.system_id] = msg
            elif isinstance(msg, ProbMap):
                if parts.kind == "uav":
                    s.uav_maps[parts.vehicle_id] = (np.asarray(msg.n_pos), np.asarray(msg.n_neg))
                elif parts.vehicle_id != node.sysid:  # another USV's verification counts
                    np.maximum(s.ver_pos, msg.n_pos, out=s.ver_pos)
                    np.maximum(s.ver_neg, msg.n_neg, out=s.ver_neg)
                    s.ver_changed = "all"
            elif isinstance(msg, CameraDetections):
                k = len(msg.theta)
                if k:  # scatter_observations for one grid, on the counts in place
                    idx = np.asarray(msg.cells, np.int64).reshape(k, 2)
                    flat = idx[:, 0] * s.ver_pos.shape[1] + idx[:, 1]
                    th = np.asarray(msg.theta, bool)
                    np.add.at(s.ver_pos.reshape(-1), flat[th], 1)
                    np.add.at(s.ver_neg.reshape(-1), flat[~th], 1)
                    if isinstance(s.ver_changed, list):
                        s.ver_changed.append(flat)
                    elif s.ver_changed is None:
                        s.ver_changed = [flat]
            elif isinstance(msg, ChargingRequest):
                s.requests[msg.uav_id] = msg
            elif isinstance(msg, ConfirmedTarget):
                s.confirmed.add((msg.row, msg.col))
        for _sid, (p, n) in s.uav_maps.items():
            np.maximum(s.fused_pos, p, out=s.fused_pos)
            np.maximum(s.fused_neg, n, out=s.fused_neg)
        s.uav_maps.clear()

    def _verify(self, node: Node, now_ns: int) -> None:
        """Confirm every cell whose verification probability reached ``confirm_p``.

        A cell's probability follows from its own counts only, and every cell over the threshold was
        confirmed when _verify last looked; so only the cells changed since can be new (in row-major
        order, as over the whole grid).
        """
        s, cfg = self.state, self.cfg
        changed, s.ver_changed = s.ver_changed, None
        if changed is None:
            return
        us = cfg.sc.usv_sensor
        if changed == "all":
            p = probability(s.ver_pos, s.ver_neg, us.detect_p, us.false_p)
            hits = np.argwhere(p >= cfg.confirm_p)
        else:
            flat = np.unique(np.concatenate(changed))
            p = probability(s.ver_pos.reshape(-1)[flat], s.ver_neg.reshape(-1)[flat], us.detect_p, us.false_p)
            hits = np.stack(np.divmod(flat[p >= cfg.confirm_p], s.ver_pos.shape[1]), axis=1)
        cell = cfg.sc.area.grid.cell_m
        for r, c in hits:
            rc = (int(r), int(c))
            if rc in s.confirmed:
                continue
            s.confirmed.add(rc)
            target = ConfirmedTarget(now_ns, node.sysid, (r + 0.5) * cell, (c + 0.5) * cell, rc[0], rc[1])
            node.publish(keys.target(node.sysid), target)
            node.log(now_ns, f"target confirmed in cell ({rc[0]}, {rc[1]})")

    # The period ------------------------------------------------------------------------------------------
    def period(self, node: Node, now_ns: int, inputs: list[tuple[str, Any]]) -> None:
        """Take in what was heard, check the guards, then the period's steps: confirm targets, and on their
        own clocks share the verification counts, schedule the charging and plan the route; then steer."""
        s, cfg = self.state, self.cfg
        self._ingest(node, inputs)
        clock = node.fanout.clock(now_ns)
        if clock is not None:
            s.live = clock.live
        if self._preempted(node, now_ns):
            return
        self._verify(node, now_ns)
        if now_ns >= s.next_share_ns:
            counts = ProbMap(now_ns, s.ver_pos.copy(), s.ver_neg.copy(), cfg.sc.area.grid.cell_m)
            node.publish(keys.probmap("usv", node.sysid), counts)
            s.next_share_ns = now_ns + cfg.share_ns
        if now_ns >= s.next_schedule_ns and not cfg.sc.charger.base_vessel:  # there the UAVs go to the base
            self._schedule(node, now_ns)
            s.next_schedule_ns = now_ns + cfg.schedule_ns
        if now_ns >= s.next_plan_ns:
            self._plan(node, now_ns)
            s.next_plan_ns = now_ns + cfg.replan_ns
        self._steer(node, now_ns)

    def _preempted(self, node: Node, now_ns: int) -> bool:
        """The guards before the period's steps; True when the period ends with them.

        No telemetry yet: wait. Engine gone: out of the mission while it lasts, the charging queue handed
        over; back in when it returns. Taken by an operator or a failsafe: stand back, the queue handed over,
        until handed back. Disarmed: arm first."""
        s = self.state
        c = node.client
        hb = c.latest.get("HEARTBEAT")
        if hb is None or c.latest.get("LOCAL_POSITION_NED") is None:
            return True
        if hb.system_status == mav.MAV_STATE_EMERGENCY:
            self._stand_down(node, now_ns)
            return True
        if s.stood_down:  # the engine is back (a ground station's SIM_ENGINE_FAIL 0)
            s.stood_down = False
            node.log(now_ns, "engine back: rejoining the mission")
            self._rejoin(now_ns)
        took = s.override.check(c, True)
        if took == TAKEN:
            node.standby = True
            how = f"{s.override.by} took the USV ({c.mode_name()})"
            node.log(now_ns, f"{how}: standing back, handing over the charging queue", LogLevel.WARNING)
            self._give_back_queue(node, now_ns)
            return True
        if took == STANDING:
            return True
        if took == BACK:
            node.standby = False
            node.log(now_ns, f"handed back in {c.mode_name()}: resuming")
            self._rejoin(now_ns)
        if not hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED:
            try:
                c.arm()
            except MavlinkClientError as e:
                node.log(now_ns, f"arm failed: {e}", LogLevel.WARNING)
                return True
        return False

    def _rejoin(self, now_ns: int) -> None:
        """Back in the mission: from idle, scheduling and planning at once."""
        s = self.state
        s.mode = "idle"
        s.next_schedule_ns = s.next_plan_ns = now_ns

    def _live_usvs(self, node: Node) -> list[int]:
        """The USVs in the mission: live agents, heard from, and not put out of action by a fault (their
        telemetry says so; every USV sees the same, so they agree on who serves)."""
        s = self.state
        live = [u for u in self.cfg.usv_sysids if f"usv/{u}" in s.live or u == node.sysid]
        return [u for u in live if (u in s.usv_states or u == node.sysid) and not _out(s.usv_states, u)]

    def _chargers(self, node: Node) -> list[int]:
        """The USVs in the mission whose pad can take a UAV: not one blocked by a UAV out of action on it
        (its motors failed on the deck; it stays there), which still searches but charges no one."""
        blocked = {st.docked_on for st in self.state.uav_states.values() if st.disabled and st.docked_on}
        return [u for u in self._live_usvs(node) if u not in blocked]

    def _stand_down(self, node: Node, now_ns: int) -> None:
        """Our boat is out of action: give back every UAV we were serving (the others take them over)."""
        s = self.state
        if s.stood_down:
            return
        s.stood_down = True
        node.log(
            now_ns, "engine failure: out of the mission, handing over the charging queue", LogLevel.WARNING
        )
        self._give_back_queue(node, now_ns)

    def _give_back_queue(self, node: Node, now_ns: int) -> None:
        """Cancel every assignment we hold, so that the other USVs' schedules take those UAVs over."""
        s = self.state
        for _uid, old in sorted(s.serving.items()):
            node.publish(keys.charge_assignment(node.sysid), _cancellation(old, now_ns))
        s.serving.clear()
        s.commands, s.preposition = {}, None

    def _shared_pos(self, node: Node, sid: int) -> tuple[float, float]:
        """A USV's position as every USV sees it (its telemetry of the last period), for decisions all USVs
        must take alike; our own fresher fix only until our first telemetry has come back."""
        st = self.state.usv_states.get(sid)
        if st is None:
            return self._my_pos(node)
        return st.north_m, st.east_m

    def _my_pos(self, node: Node) -> tuple[float, float]:
        lp = node.client.latest["LOCAL_POSITION_NED"]
        return float(lp.x), float(lp.y)

    # Charging ------------------------------------------------------------------------------------------
    def _committed(self, node: Node) -> dict[int, int]:
        """UAV -> the USV it is landing on (or hovering over with an open request, within COMMIT_M; a UAV
        waiting on the water is not committed: the schedule may send any USV for it).

        Judged from telemetry alone, so every USV agrees: such a UAV is no longer scheduled (a late
        reassignment would send it away from the deck under it), and counts as that deck's next occupant.
        """
        s = self.state
        usv_pos = {u: self._shared_pos(node, u) for u in self._live_usvs(node)}
        out: dict[int, int] = {}
        for uid, st in sorted(s.uav_states.items()):
            r = s.requests.get(uid)
            asking = r is not None and not r.withdrawn
            if st.docked_on or not (st.landed_state == LandedState.LANDING or asking) or not usv_pos:
                continue
            if self._on_water(uid):  # waiting on the water: any USV may still come for it (as in the env)
                continue
            dists = ((u, math.hypot(p[0] - st.north_m, p[1] - st.east_m)) for u, p in usv_pos.items())
            sid, d = min(dists, key=lambda x: (x[1], x[0]))
            if d <= COMMIT_M:
                out[uid] = sid
        return out

    def _schedule(self, node: Node, now_ns: int) -> None:
        """Run the charging scheduler (the same on every USV, over what every USV hears alike) and serve
        what it gives us: the open requests and the chargers' state in, our assignments out, the
        assignments taken from us cancelled, our pre-positioning command kept."""
        s = self.state
        committed = s.committed = self._committed(node)
        reqs = self._open_requests(committed)
        usvs = self._charger_status(node, committed)
        if not usvs:
            return
        uavs = [
            UAVStatus(u, (st.north_m, st.east_m), st.battery_wh, bool(st.docked_on), (st.vn_m_s, st.ve_m_s))
            for u, st in sorted(s.uav_states.items())
        ]
        if hasattr(self._scheduler, "set_stations"):
            stations = self._stations(node, now_ns)
            if stations is not None:
                self._scheduler.set_stations(stations)
        try:
            plan = self._scheduler.plan(reqs, usvs, now_ns / 1e9, uavs)
        except Exception as e:  # noqa: BLE001 - a scheduler fault must not take the boat's agent down
            name = self.cfg.scheduler
            node.log(now_ns, f"scheduler {name} failed: {e.__class__.__name__}: {e}", LogLevel.ERROR)
            s.commands, s.preposition = {}, None  # no stale command outlives a failed plan
            return
        mine = self._mine(node, plan, committed)
        self._announce(node, now_ns, mine)
        self._release(node, now_ns, mine, committed)
        self._keep_commands(node, now_ns, plan, mine)

    def _open_requests(self, committed: dict[int, int]) -> list[OpenRequest]:
        """The requests to schedule: open, from UAVs in the mission, on no deck, committed to none."""
        s = self.state
        live_uavs = {u for u in self.cfg.uav_sysids if f"uav/{u}" in s.live and not _out(s.uav_states, u)}
        reqs = []
        for uid, r in sorted(s.requests.items()):
            st = s.uav_states.get(uid)
            if r.withdrawn or uid not in live_uavs or (st is not None and st.docked_on) or uid in committed:
                continue
            pos = (st.north_m, st.east_m) if st is not None else (r.north_m, r.east_m)
            reqs.append(OpenRequest(uid, pos, r.energy_wh, r.urgency, r.stamp_ns / 1e9, self._on_water(uid)))
        return reqs

    def _charger_status(self, node: Node, committed: dict[int, int]) -> list[USVStatus]:
        """The chargers, each with when its pad is free: once the UAV on it (or coming down onto it) with the
        least energy has charged."""
        s, k = self.state, self.cfg.constants
        usvs = []
        for sid in self._chargers(node):
            pos = self._shared_pos(node, sid)
            docked = [u for u, st in s.uav_states.items() if st.docked_on == sid or committed.get(u) == sid]
            free_s = 0.0
            if docked:
                e = min(s.uav_states[u].battery_wh for u in docked)
                free_s = float(max(0.0, k.charge_s(e)))
            usvs.append(USVStatus(sid, pos, free_s, bool(docked)))
        return usvs

    def _mine(self, node: Node, plan: Plan, committed: dict[int, int]) -> dict[int, Assignment]:
        """The UAVs we serve: the plan's assignments to us, and any UAV committed to our deck that still asks
        and is not served yet (ours for good, coming down or waiting by us: make sure it knows)."""
        s = self.state
        mine = {a.uav_id: a for a in plan.assignments if a.usv_id == node.sysid}
        for uid, sid in committed.items():
            if sid != node.sysid or uid in s.serving:
                continue
            r, st = s.requests.get(uid), s.uav_states.get(uid)
            if r is not None and not r.withdrawn and st is not None:
                mine[uid] = Assignment(uid, sid, (st.north_m, st.east_m), 0.0)
        return mine

    def _announce(self, node: Node, now_ns: int, mine: dict[int, Assignment]) -> None:
        """Tell each UAV newly ours (or ours under a new request) where and when to meet."""
        s = self.state
        for uid, a in mine.items():
            r = s.requests[uid]
            old = s.serving.get(uid)
            if old is None or old.request_id != r.request_id:
                n, e = a.rendezvous_m[0], a.rendezvous_m[1]
                eta_ns = now_ns + int(a.eta_s * 1e9)
                msg = ChargingAssignment(now_ns, r.request_id, uid, node.sysid, n, e, eta_ns)
                node.publish(keys.charge_assignment(node.sysid), msg)
                node.log(now_ns, f"serving UAV {uid} (request {r.request_id}, eta {a.eta_s:.0f} s)")
                s.serving[uid] = msg

    def _release(
        self, node: Node, now_ns: int, mine: dict[int, Assignment], committed: dict[int, int]
    ) -> None:
        """Stop serving the UAVs no longer ours, cancelling what they were told; not one coming down onto our
        deck (served with a steady course until it docks), nor one on it (served)."""
        s = self.state
        for uid in [u for u in s.serving if u not in mine]:
            if committed.get(uid) == node.sysid:
                continue
            old = s.serving.pop(uid)
            st = s.uav_states.get(uid)
            if st is not None and st.docked_on == node.sysid:
                continue
            r = s.requests.get(uid)
            if r is not None and not r.withdrawn and r.request_id == old.request_id:
                node.publish(keys.charge_assignment(node.sysid), _cancellation(old, now_ns))

    def _keep_commands(self, node: Node, now_ns: int, plan: Plan, mine: dict[int, Assignment]) -> None:
        """The plan's commands to the USVs; ours, with nothing to serve, is a pre-positioning one (the
        classical schedulers hold)."""
        s = self.state
        s.commands = {cmd.usv_id: cmd for cmd in plan.commands}
        own = s.commands.get(node.sysid)
        s.preposition = own if own is not None and not mine and own.speed_m_s > 0.0 else None
        if s.preposition is not None and own.speed_m_s >= PREPOSITION_MIN_SPEED_M_S:
            s.preposition_wanted_ns = now_ns

    def _on_water(self, uid: int) -> bool:
        """Whether UAV ``uid`` waits on the water for a deck: its open request says so and its telemetry
        shows it down and not on a deck (once it takes off it is an airborne request again)."""
        s = self.state
        r, st = s.requests.get(uid), s.uav_states.get(uid)
        if r is None or not r.on_water or r.withdrawn or st is None or st.docked_on:
            return False
        return st.landed_state == LandedState.ON_GROUND

    # Steering ------------------------------------------------------------------------------------------
    def _steer(self, node: Node, now_ns: int) -> None:
        """Serve a UAV that waits for us; else pre-position where the scheduler asks; else back to our search
        route (or hold, without one)."""
        s = self.state
        me = self._my_pos(node)
        waiting = [u for u in s.serving if not (s.uav_states.get(u) and s.uav_states[u].docked_on)]
        try:
            if waiting:
                self._serve(node, me, waiting)
                s.mode = "serve"
            elif self._pre_positioning(now_ns):
                self._preposition(node, me)
                s.mode = "preposition"
            elif s.mode in ("serve", "idle", "preposition"):
                self._back_to_route(node)
        except MavlinkClientError as e:
            node.log(now_ns, f"command failed: {e}", LogLevel.WARNING)

    def _serve(self, node: Node, me: tuple[float, float], waiting: list[int]) -> None:
        """Steer for the UAV to serve first (one coming down onto our deck, else the most urgent): alongside
        it on the water, a steady course under it once close, else to the rendezvous."""
        s = self.state
        c = node.client
        landing = [u for u in waiting if s.committed.get(u) == node.sysid]
        uid = min(landing or waiting, key=lambda u: -s.requests[u].urgency if u in s.requests else 0)
        st = s.uav_states.get(uid)
        d = math.hypot(st.north_m - me[0], st.east_m - me[1]) if st is not None else math.inf
        if st is not None and self._on_water(uid):  # come alongside, then hold while it takes off
            _ensure_guided(c)
            if d > ALONGSIDE_M:
                c.goto_local(st.north_m, st.east_m, 0.0)
            else:
                c.velocity_local(0.0, 0.0)
        elif d <= STEADY_COURSE_M:
            att = c.latest.get("ATTITUDE")
            h = att.yaw if att is not None else 0.0
            _ensure_guided(c)
            c.velocity_local(STEADY_SPEED_M_S * math.cos(h), STEADY_SPEED_M_S * math.sin(h))
        else:
            cmd = s.commands.get(node.sysid)
            tgt = cmd.target_m if cmd is not None else ((st.north_m, st.east_m) if st else me)
            _ensure_guided(c)
            c.goto_local(tgt[0], tgt[1], 0.0)

    def _preposition(self, node: Node, me: tuple[float, float]) -> None:
        """No UAV to serve, but the scheduler (SCS / IDDPG) moves this USV towards a UAV that will ask soon:
        charging readiness comes before the second-phase search. At the commanded speed, as in the env,
        slowing to stop on the point; holding while the scheduler holds (lingering)."""
        cmd = self.state.preposition
        vn = ve = 0.0
        if cmd is not None:
            dn, de = cmd.target_m[0] - me[0], cmd.target_m[1] - me[1]
            d = math.hypot(dn, de)
            if d > PREPOSITION_ARRIVED_M:
                v = min(cmd.speed_m_s, d / (node.period_ns / 1e9))
                vn, ve = dn / d * v, de / d * v
        _ensure_guided(node.client)
        node.client.velocity_local(vn, ve)

    def _back_to_route(self, node: Node) -> None:
        """Fly our search route in AUTO; without one, hold (once, on leaving a UAV or the scheduler)."""
        s = self.state
        if s.route:
            node.client.set_mode("AUTO")
            s.mode = "search"
        elif s.mode in ("serve", "preposition"):
            node.client.set_mode("HOLD")
            s.mode = "idle"

    def _pre_positioning(self, now_ns: int) -> bool:
        """Whether to follow the scheduler's pre-positioning command now: it asked for at least
        PREPOSITION_MIN_SPEED_M_S within the last PREPOSITION_LINGER_S (entering needs the latest plan to ask
        so; every plan, or a failed one, replaces the command; the linger keeps a USV that has just arrived,
        or whose UAV has just asked, from flapping between its search route and the command every slot)."""
        s = self.state
        if s.mode != "preposition":
            return s.preposition is not None and s.preposition.speed_m_s >= PREPOSITION_MIN_SPEED_M_S
        return now_ns - s.preposition_wanted_ns <= PREPOSITION_LINGER_S * 1e9

    # Drift stations (planner and scheduler ``follow``) -------------------------------------------------
    def _drift_poc(self, now_ns: int) -> np.ndarray | None:
        """The predicted POC of a survivor not yet found, per cell ``[n, n]`` (row 0 the south edge), up to a
        factor: the case's particles (the UAVs' cloud) binned at ``now_ns``, each cell faded by the UAVs'
        negative looks at it, ``((1 - d) / (1 - f))^n(-)`` of the fused counts; None without a SAR case."""
        sc = self.cfg.sc
        case = sc.sar
        if case is None:
            return None
        g, n = sc.area.grid, sc.n_cells
        spec = CloudSpec(
            case, g.size_m, (sc.seed,), case.particles, sc.time.duration_s + DRIFT_HORIZON_MARGIN_S
        )
        rc = np.floor(cloud_for(spec).at(now_ns / 1e9) / g.cell_m).astype(np.int64)
        inside = ((rc >= 0) & (rc < n)).all(axis=1)
        hist = np.bincount(rc[inside, 0] * n + rc[inside, 1], minlength=n * n).reshape(n, n)
        cam = sc.camera
        return hist * ((1.0 - cam.detect_p) / (1.0 - cam.false_p)) ** self.state.fused_neg

    def _stations(self, node: Node, now_ns: int) -> np.ndarray:
        """The drift stations, one per USV in the mission (:func:`drift_stations`): in the predicted POC mass
        (the UAVs' maps' likely cells without a SAR case), pulled towards the UAVs' predicted request points;
        worked out again every STATIONS_S."""
        s, sc = self.state, self.cfg.sc
        if s.stations is not None and now_ns < s.next_stations_ns:
            return s.stations
        s.next_stations_ns = now_ns + int(STATIONS_S * 1e9)
        poc = self._drift_poc(now_ns)
        if poc is None:
            cam = sc.camera
            p = probability(s.fused_pos, s.fused_neg, cam.detect_p, cam.false_p)
            poc = np.where((s.fused_pos + s.fused_neg) > 0, p, 0.0)
        usv_pos = np.array([self._shared_pos(node, u) for u in self._chargers(node)]).reshape(-1, 2)
        pts = []
        for _uid, st in sorted(s.uav_states.items()):
            if st.docked_on or st.disabled or st.battery_wh <= 0.0:
                continue
            d = float(np.hypot(*(usv_pos - (st.north_m, st.east_m)).T).min()) if len(usv_pos) else 0.0
            pos, vel, size = (st.north_m, st.east_m), (st.vn_m_s, st.ve_m_s), sc.area.grid.size_m
            pts.append(predicted_request(pos, vel, st.battery_wh, self.cfg.constants, d, area_m=size)[1])
        k = len(self._live_usvs(node))
        s.stations = drift_stations(poc, sc.area.grid.cell_m, k, np.array(pts) if pts else None, seed=sc.seed)
        return s.stations

    def _stations_moved(self, stations: np.ndarray | None) -> bool:
        """Whether the stations moved by STATION_MOVED_M (or changed in number) since the route was planned."""
        old = self.state.route_stations
        if stations is None or old is None or len(old) != len(stations):
            return stations is not old
        return bool(np.hypot(*(stations - old).T).max() > STATION_MOVED_M) if len(old) else False

    # Second-phase search -------------------------------------------------------------------------------
    def _plan(self, node: Node, now_ns: int) -> None:
        s, cfg = self.state, self.cfg
        sc = cfg.sc
        cam = sc.camera
        p = probability(s.fused_pos, s.fused_neg, cam.detect_p, cam.false_p)
        us = sc.usv_sensor
        pv = probability(s.ver_pos, s.ver_neg, us.detect_p, us.false_p)
        resolved = (pv >= cfg.confirm_p) | (pv <= cfg.clear_p)
        for r, c in s.confirmed:
            resolved[r, c] = True
        seen = (s.fused_pos + s.fused_neg) > 0
        cand = np.where(seen & ~resolved, p, 0.0)
        cells = tuple(map(tuple, np.argwhere(cand > cfg.epsilon)))
        if len(cells) > cfg.max_route_points:  # the most probable first
            order = np.argsort(-cand[tuple(np.array(cells).T)], kind="stable")[: cfg.max_route_points]
            cells = tuple(cells[i] for i in sorted(order))
        follow = cfg.planner == "follow"
        stations = self._stations(node, now_ns) if follow else None
        if cells == s.route_cells and not (follow and self._stations_moved(stations)):
            return
        live = self._live_usvs(node)
        me = self._my_pos(node)
        starts = np.array(
            [me if u == node.sysid else (s.usv_states[u].north_m, s.usv_states[u].east_m) for u in live]
        )
        cell = sc.area.grid.cell_m
        route: list[tuple[float, float]] = []
        if cells or (follow and stations is not None and len(stations)):
            pts = (np.array(cells, dtype=float).reshape(-1, 2) + 0.5) * cell
            plan = plan_routes(
                starts, pts, method=cfg.planner, objective="max", seed=sc.seed, stations_m=stations
            )
            mine = plan.routes[live.index(node.sysid)]
            route = [(float(pts[i, 0]), float(pts[i, 1])) for i in mine]
            if follow and "stations_m" in plan.info:  # and on to our station, to wait there for the UAVs
                end = plan.info["stations_m"][live.index(node.sysid)]
                route.append((float(end[0]), float(end[1])))
        s.route_cells, s.route_stations = cells, stations
        s.route = tuple(route)
        node.publish(keys.plan(node.sysid), UsvPlan(now_ns, node.sysid, tuple(route)))
        if not route:
            return
        frame = sc.frame  # the run's: flat for the paper's box, the tangent plane for a case on the earth
        wps = [Waypoint(*frame.geodetic(n, e), 0.0, hold_s=10.0) for n, e in route]
        try:
            node.client.upload_mission(wps)
            if s.mode not in ("serve", "preposition"):
                node.client.set_mode("AUTO")
                s.mode = "search"
        except MavlinkClientError as e:
            node.log(now_ns, f"mission upload failed: {e}", LogLevel.WARNING)
        node.log(now_ns, f"route of {len(route)} cells ({len(cells)} candidates over {len(live)} USVs)")
