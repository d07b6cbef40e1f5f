"""The simulated sea area: vehicles' physical state, docking and charging, targets and sensors.

The world owns ground truth and physics; the autopilots own modes and commands and talk to it only by
writing setpoints into :class:`UAVCommands` / :class:`USVCommands` and reading state back. Each
:meth:`World.step` advances every vehicle by ``dt_s`` through the pure batched models in ``sitl.models``
(UAVs as one batch, USVs as another), so the SITL flies exactly the functions the trainers use.

Randomness comes from one ``numpy.random.SeedSequence`` of the scenario seed, split into independent streams
(targets, initial state, sensors, and the survivors' drift of a SAR case), so a seed fixes everything the
world does given the same commands.

With a SAR case (the scenario's ``[sar]`` table) the targets are its survivors (:mod:`seasar.sitl.sar`):
drawn about the datum at the distress, drifted to the search start under the true wind and current (the
case's readers, :func:`seasar.sitl.forcing.open_forcing`; one member of an ensemble), and drifted on at
every step (stranding where they reach land); a camera frame that sees one with theta = 1 at its cell
records it (:attr:`CameraFrame.hits`), which the simulator publishes as ground truth (detecting by sweep
width, the survivors the frame's draw detected: :meth:`World._sweep_frame`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from seasar.sitl.configlib import ConfigError
from seasar.sitl.forcing import open_forcing, truth_members
from seasar.sitl.models import (
    attitude_from_motion,
    charging_urgency,
    deck_landing_step,
    footprint_cells,
    footprint_half_cells,
    harvested_energy_wh,
    limit_speed,
    observe,
    residual_energy_wh,
    step_point_mass,
    step_vertical,
    targets_in_cells,
    track_velocity,
    uav_energy_step_wh,
    usv_energy_step_wh,
    usv_travel_distance_m,
)
from seasar.sitl.sar import draw_survivors, drift
from seasar.sitl.scenario import Scenario

SURVIVOR_UPDATE_S = 1.0  # survivors drift in steps of this much simulated time (at most 0.5 m at a time)
DECK_CAPTURE_RADIUS_M = 25.0  # precision-landing beacon acquisition radius (assumptions: docking)
LANDED_EPS_M = 0.05


class Cmd(IntEnum):
    """What a vehicle's controller asks of its physics this step."""

    HOLD = 0  # brake and hold the position in ``pos``
    POSITION = 1  # fly to ``pos`` (and ``alt`` for UAVs) at up to ``speed``
    VELOCITY = 2  # track ``vel`` (horizontal), hold ``alt``
    LAND = 3  # descend here; land on a USV deck if one is within capture radius
    IDLE = 4  # motors off (UAV) / drifting (USV)


# Plain ints for the hot comparisons (IntEnum attribute lookups cost more than the numpy work).
_HOLD, _POSITION, _VELOCITY, _LAND, _IDLE = (int(c) for c in Cmd)


@dataclass
class UAVCommands:
    kind: np.ndarray  # [M] Cmd
    pos_m: np.ndarray  # [M, 2] north, east
    alt_m: np.ndarray  # [M] target altitude above sea level
    vel_m_s: np.ndarray  # [M, 2]
    speed_m_s: np.ndarray  # [M] speed limit for POSITION


@dataclass
class USVCommands:
    kind: np.ndarray  # [N] Cmd
    pos_m: np.ndarray  # [N, 2]
    vel_m_s: np.ndarray  # [N, 2]
    speed_m_s: np.ndarray  # [N]


@dataclass
class CameraFrame:
    """One camera frame: the cells in view and theta_k for each (Eq. (1)'s observation model)."""

    vehicle: int  # UAV index
    stamp_ns: int
    pos_m: tuple[float, float]
    alt_m: float
    cells: np.ndarray  # [K, 2] int (row = north, col = east), only valid cells
    theta: np.ndarray  # [K] bool
    hits: tuple[int, ...] = ()  # SAR case: the survivors seen with theta = 1 at their cell (ground truth)


@dataclass
class WorldEvents:
    """Things that happened in the last step, for the autopilots and the logs."""

    touchdown: list[tuple[int, int]] = field(default_factory=list)  # (uav, usv or -1 for water)
    liftoff: list[tuple[int, int]] = field(default_factory=list)  # (uav, usv or -1)
    charge_full: list[int] = field(default_factory=list)


def _spawn_streams(seed: int, n: int) -> list[np.random.Generator]:
    return [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(n)]


def place_targets(sc: Scenario, rng: np.random.Generator) -> np.ndarray:
    """Target positions ``[T, 2]`` (north, east) metres inside the area, uniform or Gaussian clusters."""
    t = sc.targets
    size = sc.area.grid.size_m
    if t.count == 0:
        return np.zeros((0, 2))
    if t.layout == "list":
        return np.asarray(t.positions_m, dtype=float).reshape(t.count, 2)
    margin = min(500.0, size / 10.0)
    if t.layout == "uniform":
        return rng.uniform(margin, size - margin, size=(t.count, 2))
    centres = rng.uniform(size * 0.2, size * 0.8, size=(t.clusters, 2))
    which = rng.integers(0, t.clusters, size=t.count)
    pts = centres[which] + rng.normal(0.0, t.cluster_sigma_m, size=(t.count, 2))
    return np.clip(pts, margin, size - margin)


class World:
    """All vehicles and targets of one scenario, stepped together in simulated time."""

    def __init__(self, sc: Scenario) -> None:
        self.sc = sc
        self._frame_pod = sc.frame_pod()  # fixed by the scenario: worked out once, not at every frame check
        m, n = sc.fleet.uavs, sc.fleet.usvs
        self.n_uav, self.n_usv = m, n
        self.dt_s = sc.time.dt_s
        self.dt_ns = int(round(sc.time.dt_s * 1e9))
        self.now_ns = 0
        self.step_count = 0
        rng_targets, rng_init, self.rng_sensor = _spawn_streams(sc.seed, 3)
        size = sc.area.grid.size_m
        margin = min(500.0, size / 10.0)

        # Targets (ground truth) ----------------------------------------------------------------------
        self.survivors = None  # a SAR case's drifting survivors (seasar.sitl.sar.Drifters)
        if sc.sar is None:
            self.targets_m = place_targets(sc, rng_targets)  # [T, 2]
            self.target_cells = (
                np.floor(self.targets_m / sc.area.grid.cell_m).astype(int).clip(0, sc.n_cells - 1)
            )
        else:
            self._init_survivors()

        # USVs ----------------------------------------------------------------------------------------
        self.usv_pos = rng_init.uniform(margin, size - margin, size=(n, 2))
        self.usv_vel = np.zeros((n, 2))
        self.usv_yaw = rng_init.uniform(-math.pi, math.pi, size=n)
        self.usv_energy_used_wh = np.zeros(n)  # Eq. (8), cumulative per USV
        self.usv_distance_m = np.zeros(n)
        # Charging decks: the USVs' (0 .. n-1), and in the base_vessel world the base vessel's pads after them
        # (n .. n + pads - 1), which alone charge there (docs/assumptions.md, "Charging worlds").
        ch = sc.charger
        self.charging_world = ch.world
        self.n_pads = ch.pads(n) if ch.base_vessel else 0
        self.base_pos = np.asarray(ch.base_at_m(size), dtype=float)  # [2] north, east
        if ch.base_vessel and not ((self.base_pos >= 0.0) & (self.base_pos <= size)).all():
            where = tuple(float(x) for x in self.base_pos)
            raise ConfigError(f"charger.base_m: {where} lies outside the area (0 .. {size:g} m)")
        if ch.base_vessel and sc.fleet.uav_start == "deck":
            raise ConfigError("fleet.uav_start: 'deck' has no charging deck in charger.world = 'base_vessel'")
        self.deck_occupant = np.full(n + self.n_pads, -1, dtype=int)
        self.deck_delivered_wh = np.zeros(n + self.n_pads)  # energy each deck put into the UAVs (swaps too)
        self.usv_cmd = USVCommands(
            kind=np.full(n, int(Cmd.HOLD)),
            pos_m=self.usv_pos.copy(),
            vel_m_s=np.zeros((n, 2)),
            speed_m_s=np.full(n, sc.usv.cruise_speed_m_s),
        )

        # UAVs ----------------------------------------------------------------------------------------
        if sc.fleet.uav_start == "deck" and m > n:
            raise ConfigError("fleet.uav_start: 'deck' needs at least as many USVs as UAVs (one pad each)")
        self.uav_pos = rng_init.uniform(margin, size - margin, size=(m, 2))
        if sc.fleet.uav_start_m:  # drawn all the same, so the streams after it do not move
            self.uav_pos = np.asarray(sc.fleet.uav_start_m, dtype=float).reshape(m, 2)
        self.uav_on_deck = np.full(m, -1, dtype=int)
        if sc.fleet.uav_start == "deck":
            for i in range(m):
                self.uav_on_deck[i] = i
                self.deck_occupant[i] = i
                self.uav_pos[i] = self.usv_pos[i]
        self.uav_alt = np.where(self.uav_on_deck >= 0, sc.usv.deck_height_m, 0.0)
        self.uav_vel = np.zeros((m, 2))
        self.uav_vz = np.zeros(m)
        self.uav_accel = np.zeros((m, 2))
        self.uav_yaw = rng_init.uniform(-math.pi, math.pi, size=m)
        self._attitude: tuple | None = (
            None  # (the motion arrays it was worked out from, [(roll, pitch, yaw)])
        )
        frac = rng_init.uniform(sc.fleet.uav_battery_min_frac, sc.fleet.uav_battery_max_frac, size=m)
        self.uav_energy_wh = frac * sc.uav.e_max_wh
        self.uav_capacity_wh = np.full(m, sc.uav.e_max_wh)  # what each battery holds full (a fault lowers it)
        self.uav_energy_drawn_wh = np.zeros(m)  # cumulative Eq. (10)
        self.uav_energy_harvested_wh = np.zeros(m)  # cumulative E_har
        self.uav_airborne = np.zeros(m, dtype=bool)
        self.uav_charging = np.zeros(m, dtype=bool)
        self.uav_cmd = UAVCommands(
            kind=np.full(m, int(Cmd.IDLE)),
            pos_m=self.uav_pos.copy(),
            alt_m=self.uav_alt.copy(),
            vel_m_s=np.zeros((m, 2)),
            speed_m_s=np.full(m, sc.uav.cruise_speed_m_s),
        )

        # Sensors -------------------------------------------------------------------------------------
        self.camera_last_pos = self.uav_pos.copy()
        self.camera_last_ns = np.full(m, -(10**18), dtype=np.int64)
        self.usv_sensor_last_ns = np.full(n, -(10**18), dtype=np.int64)
        self.events = WorldEvents()

    def _init_survivors(self) -> None:
        sc, case = self.sc, self.sc.sar
        assert case is not None
        # a fourth stream of the seed (the first three are the static scenario's, left as they were)
        self.rng_drift = np.random.default_rng(np.random.SeedSequence(sc.seed).spawn(4)[3])
        size = sc.area.grid.size_m
        forcing = open_forcing(case, size)  # the truth: the case's synthetic fields or its forecast files
        self.wind, self.current = forcing.wind_reader, forcing.current_reader
        self.survivors = draw_survivors(case, self.rng_drift)
        self.survivors.members = truth_members(forcing, sc.seed, len(self.survivors.pos_m))
        self.drifted_to_s = drift(
            self.survivors,
            self.wind,
            self.current,
            -case.since_distress_s,
            0.0,
            case.drift_step_s,
            self.rng_drift,
            case.jibe_per_hour,
        )
        self._survivor_cells()

    def _survivor_cells(self) -> None:
        """Targets from the survivors' positions; one outside the area is in no cell (row -1)."""
        s = self.survivors
        assert s is not None
        self.targets_m = s.pos_m
        n, c = self.sc.n_cells, self.sc.area.grid.cell_m
        cells = np.floor(s.pos_m / c).astype(int)
        out = ((cells < 0) | (cells >= n)).any(-1)
        cells[out] = -1
        self.target_cells = cells

    # Derived values ----------------------------------------------------------------------------------
    @property
    def now_s(self) -> float:
        return self.now_ns / 1e9

    def is_base_deck(self, deck: int) -> bool:
        """Whether deck index ``deck`` (a UAV's ``uav_on_deck``, an event's) is a pad of the base vessel."""
        return deck >= self.n_usv

    def _decks(self) -> tuple[np.ndarray, np.ndarray]:
        """Position and velocity of every deck, ``[n + pads, 2]`` each: the USVs', then the base's pads."""
        if not self.n_pads:
            return self.usv_pos, self.usv_vel
        pads = np.broadcast_to(self.base_pos, (self.n_pads, 2))
        still = np.zeros((self.n_pads, 2))
        return np.concatenate([self.usv_pos, pads]), np.concatenate([self.usv_vel, still])

    def uav_surface_alt(self) -> np.ndarray:
        """Height of what is under each UAV: its deck if docked, else the sea (0 m). ``[M]`` (the base vessel's
        pads stand as high as a USV's deck)."""
        return np.where(self.uav_on_deck >= 0, self.sc.usv.deck_height_m, 0.0)

    def uav_urgency(self) -> np.ndarray:
        """Eq. (12) for every UAV, ``[M]``."""
        return charging_urgency(self.uav_energy_wh, self.sc.uav)

    def footprint_half(self, alt_m: float) -> int:
        return footprint_half_cells(self.sc.camera.footprint_m(alt_m), self.sc.area.grid.cell_m)

    # Physics -----------------------------------------------------------------------------------------
    def step(self) -> WorldEvents:
        """Advance every vehicle by one ``dt_s`` under the current commands; return what happened."""
        sc, dt = self.sc, self.dt_s
        self.events = WorldEvents()
        self._step_usvs(dt)
        self._step_uavs(dt)
        # Energy: Eq. (10) draw while airborne, Eq. (11) charge while docked, both in one clamp.
        hspeed = np.hypot(self.uav_vel[:, 0], self.uav_vel[:, 1])
        drawn = uav_energy_step_wh(hspeed, self.uav_airborne.astype(float), dt, sc.uav)
        docked = (self.uav_on_deck >= 0) & ~self.uav_airborne
        cap = self.uav_capacity_wh
        self.uav_charging = docked & (self.uav_energy_wh < cap - 1e-9)
        harvested = harvested_energy_wh(self.uav_charging.astype(float), dt, sc.charger)
        before = self.uav_energy_wh
        after = np.minimum(residual_energy_wh(before, harvested, drawn, sc.uav), cap)
        put_in = np.minimum(harvested, np.maximum(cap - before, 0.0))
        self.uav_energy_drawn_wh += drawn
        full = self.uav_charging & (after >= cap - 1e-9)
        if sc.charger.instant_swap:  # the deck swaps the battery: what it lacked counts as put in
            swap = docked & (after < cap - 1e-9)
            put_in = put_in + np.where(swap, cap - after, 0.0)
            after = np.where(swap, cap, after)
            full |= swap
            self.uav_charging = self.uav_charging & ~swap
        self.uav_energy_harvested_wh += put_in
        for i in np.nonzero(docked & (put_in > 0.0))[0]:
            self.deck_delivered_wh[self.uav_on_deck[i]] += put_in[i]
        for i in np.nonzero(full)[0]:
            self.events.charge_full.append(int(i))
        self.uav_energy_wh = after
        self.now_ns += self.dt_ns
        if self.survivors is not None and self.now_s >= self.drifted_to_s + SURVIVOR_UPDATE_S - 1e-9:
            case = sc.sar
            self.drifted_to_s = drift(
                self.survivors,
                self.wind,
                self.current,
                self.drifted_to_s,
                self.now_s,
                case.drift_step_s,
                self.rng_drift,
                case.jibe_per_hour,
            )
            self._survivor_cells()
        self.step_count += 1
        return self.events

    def _step_usvs(self, dt: float) -> None:
        p, c = self.sc.usv, self.usv_cmd
        if self.n_usv == 0:
            return
        prev = self.usv_pos
        kind = c.kind
        vel_mode = kind == _VELOCITY
        idle = kind == _IDLE
        free = vel_mode | idle
        # POSITION / HOLD: point-mass to the commanded point. VELOCITY: track it. IDLE: coast to a stop.
        speed = np.where(kind == _POSITION, np.minimum(c.speed_m_s, p.max_speed_m_s), p.max_speed_m_s)
        new_pos, new_vel = step_point_mass(prev, self.usv_vel, c.pos_m, speed, p.max_accel_m_s2, dt)
        if free.any():
            target_vel = np.where(vel_mode[:, None], c.vel_m_s, 0.0)
            accel = np.where(vel_mode, p.max_accel_m_s2, 0.2 * p.max_accel_m_s2)  # drifting boats slow gently
            fv = limit_speed(track_velocity(self.usv_vel, target_vel, 1.0, dt * accel), p.max_speed_m_s)
            new_vel = np.where(free[:, None], fv, new_vel)
            new_pos = np.where(free[:, None], prev + fv * dt, new_pos)
        self.usv_pos = new_pos
        self.usv_vel = new_vel
        moving = np.hypot(new_vel[:, 0], new_vel[:, 1]) > 0.2
        self.usv_yaw = np.where(moving, np.arctan2(new_vel[:, 1], new_vel[:, 0]), self.usv_yaw)
        dist = usv_travel_distance_m(self.usv_pos, prev)  # Eq. (6)
        self.usv_distance_m += dist
        self.usv_energy_used_wh += usv_energy_step_wh(dist, dt, p)  # Eq. (7), summed per Eq. (8)

    def _step_uavs(self, dt: float) -> None:
        sc, p, c = self.sc, self.sc.uav, self.uav_cmd
        m = self.n_uav
        if m == 0:
            return
        prev_vel = self.uav_vel.copy()
        kind = c.kind
        surface = self.uav_surface_alt()

        # Free flight (POSITION / HOLD / VELOCITY) -------------------------------------------------------
        speed = np.where(kind == _POSITION, np.minimum(c.speed_m_s, p.max_speed_m_s), p.max_speed_m_s)
        new_pos, new_vel = step_point_mass(self.uav_pos, self.uav_vel, c.pos_m, speed, p.max_accel_m_s2, dt)
        vel_mode = kind == _VELOCITY
        if vel_mode.any():
            vt = limit_speed(track_velocity(self.uav_vel, c.vel_m_s, p.max_accel_m_s2, dt), p.max_speed_m_s)
            new_vel = np.where(vel_mode[:, None], vt, new_vel)
            new_pos = np.where(vel_mode[:, None], self.uav_pos + vt * dt, new_pos)
        new_alt = step_vertical(self.uav_alt, c.alt_m, p.climb_rate_m_s, p.descent_rate_m_s, dt)

        # A docked UAV rides its deck until it climbs off.
        deck_pos, deck_vel = self._decks()
        docked = self.uav_on_deck >= 0
        taking_off = docked & (kind != _IDLE) & (kind != _LAND) & (c.alt_m > surface + 0.1)
        for i in np.nonzero(docked & ~taking_off)[0]:
            u = self.uav_on_deck[i]
            new_pos[i], new_vel[i], new_alt[i] = deck_pos[u], deck_vel[u], sc.usv.deck_height_m
        for i in np.nonzero(taking_off)[0]:
            u = self.uav_on_deck[i]
            new_pos[i], new_vel[i] = deck_pos[u], deck_vel[u]
            self.deck_occupant[u] = -1
            self.uav_on_deck[i] = -1
            self.events.liftoff.append((int(i), int(u)))

        # Landing: on a deck within beacon range with a free pad, else straight down to the sea.
        landing = (kind == _LAND) & ~docked & self.uav_airborne
        for i in np.nonzero(landing)[0]:
            u = self._deck_for(i)
            if u < 0:
                hp, hv = step_point_mass(
                    self.uav_pos[i : i + 1],
                    self.uav_vel[i : i + 1],
                    self.uav_pos[i : i + 1],
                    p.max_speed_m_s,
                    p.max_accel_m_s2,
                    dt,
                )
                new_pos[i], new_vel[i] = hp[0], hv[0]
                new_alt[i] = max(0.0, self.uav_alt[i] - p.descent_rate_m_s * dt)
                continue
            lp, lv, la, touched = deck_landing_step(
                self.uav_pos[i : i + 1],
                self.uav_vel[i : i + 1],
                self.uav_alt[i : i + 1],
                deck_pos[u : u + 1],
                deck_vel[u : u + 1],
                sc.usv.deck_height_m,
                p.max_speed_m_s,
                p.max_accel_m_s2,
                p.descent_rate_m_s,
                dt,
            )
            new_pos[i], new_vel[i], new_alt[i] = lp[0], lv[0], la[0]
            if bool(touched[0]):
                self.uav_on_deck[i] = u
                self.deck_occupant[u] = i

        # Motors off: nothing moves (a UAV on the water floats where it is).
        idle = (kind == _IDLE) & ~docked
        new_vel[idle] = 0.0
        new_pos[idle] = self.uav_pos[idle]
        new_alt[idle] = np.minimum(self.uav_alt[idle], surface[idle])

        # Airborne transitions.
        surface = self.uav_surface_alt()
        was = self.uav_airborne
        now_air = new_alt > surface + LANDED_EPS_M
        for i in np.nonzero(was & ~now_air)[0]:
            new_alt[i] = surface[i]
            new_vel[i] = deck_vel[self.uav_on_deck[i]] if self.uav_on_deck[i] >= 0 else 0.0
            self.events.touchdown.append((int(i), int(self.uav_on_deck[i])))
        for i in np.nonzero(~was & now_air & (self.uav_on_deck < 0))[0]:
            if not any(e[0] == i for e in self.events.liftoff):
                self.events.liftoff.append((int(i), -1))
        self.uav_airborne = now_air
        self.uav_accel = (new_vel - prev_vel) / dt
        self.uav_vz = (new_alt - self.uav_alt) / dt
        self.uav_pos, self.uav_vel, self.uav_alt = new_pos, new_vel, new_alt
        moving = np.hypot(new_vel[:, 0], new_vel[:, 1]) > 0.5
        self.uav_yaw = np.where(moving, np.arctan2(new_vel[:, 1], new_vel[:, 0]), self.uav_yaw)

    def _deck_for(self, i: int) -> int:
        """The deck whose precision-landing beacon UAV ``i`` has acquired (free pad, in range), or -1: a USV's,
        or in the base_vessel world (where no USV deck takes a UAV) one of the base vessel's pads."""
        if self.n_pads:
            if np.hypot(*(self.base_pos - self.uav_pos[i])) > DECK_CAPTURE_RADIUS_M:
                return -1
            occ = self.deck_occupant[self.n_usv :]
            free = np.flatnonzero((occ < 0) | (occ == i))
            return self.n_usv + int(free[0]) if len(free) else -1
        if self.n_usv == 0:
            return -1
        d = np.sqrt(((self.usv_pos - self.uav_pos[i]) ** 2).sum(-1))
        free = (self.deck_occupant < 0) | (self.deck_occupant == i)
        d = np.where(free, d, np.inf)
        u = int(np.argmin(d))
        return u if d[u] <= DECK_CAPTURE_RADIUS_M else -1

    def uav_attitude(self, i: int) -> tuple[float, float, float]:
        """Roll, pitch, yaw [rad] of UAV ``i`` (:func:`attitude_from_motion`), worked out for the whole fleet
        once per state: :meth:`step` puts new motion arrays in place, and each vehicle's ATTITUDE reads its row."""
        hit = self._attitude
        if (
            hit is None
            or hit[0] is not self.uav_accel
            or hit[1] is not self.uav_vel
            or hit[2] is not self.uav_yaw
        ):
            r, p, y = attitude_from_motion(self.uav_accel, self.uav_vel, self.uav_yaw)
            rows = list(zip(r.tolist(), p.tolist(), y.tolist(), strict=True))
            hit = self._attitude = (self.uav_accel, self.uav_vel, self.uav_yaw, rows)
        return hit[3][i]

    # Sensors -----------------------------------------------------------------------------------------
    def camera_frames(self, trigger_dist_m: float, max_period_s: float) -> list[CameraFrame]:
        """Frames taken this step: a UAV at search height triggers by distance (as ArduPilot's CAM_TRIGG_DIST)
        and at least every ``max_period_s`` while hovering. theta per Eq. (1)'s model with (d, f), or with
        ``[camera] detection = "sweep_width"`` by the frame POD of each UAV's sensor (:meth:`_sweep_frame`)."""
        sc = self.sc
        out: list[CameraFrame] = []
        if self.n_uav == 0:
            return out
        moved = np.sqrt(((self.uav_pos - self.camera_last_pos) ** 2).sum(-1))
        due = (moved >= trigger_dist_m - 1e-6) | (self.now_ns - self.camera_last_ns >= max_period_s * 1e9)
        up = self.uav_airborne & (self.uav_alt >= 0.9 * sc.uav.search_alt_m)
        pod = self._frame_pod  # [M, C] with detection by sweep width, else None
        for i in np.nonzero(due & up)[0]:
            half = self.footprint_half(float(self.uav_alt[i]))
            c = sc.camera
            if pod is not None:
                out.append(self._sweep_frame(int(i), half, pod[i]))
            else:
                out.append(
                    self._frame(
                        int(i),
                        self.uav_pos[i],
                        float(self.uav_alt[i]),
                        half,
                        self.target_cells,
                        c.detect_p,
                        c.false_p,
                        hits=self.survivors is not None,
                    )
                )
            self.camera_last_pos[i] = self.uav_pos[i]
            self.camera_last_ns[i] = self.now_ns
        return out

    def _sweep_frame(self, vehicle: int, half: int, pod: np.ndarray) -> CameraFrame:
        """One UAV frame detecting by sweep width (``[camera] detection = "sweep_width"``): each target in
        view is detected with ``pod[its class]`` (``[C]``, :meth:`Scenario.frame_pod`), independently; a cell
        reports theta = 1 where it holds a detected target, or else by a false alarm (f). The static targets
        of a case without ``[sar]`` count as persons in water (class 0). ``hits``: the detected survivors."""
        sc = self.sc
        pos_m = self.uav_pos[vehicle]
        idx, valid = footprint_cells(pos_m[None], sc.area.grid.cell_m, sc.n_cells, half)
        cells, keep = idx[0], valid[0]  # [K, 2], [K]
        tc = self.target_cells  # [T, 2]
        cls = self.survivors.objs.cls if self.survivors is not None else np.zeros(len(tc), dtype=int)
        at = (cells[:, None, :] == tc[None, :, :]).all(-1) & keep[:, None]  # [K, T]
        in_view = at.any(0)  # [T]
        detected = in_view & (self.rng_sensor.random(len(tc)) < pod[cls])  # [T]
        false_alarm = self.rng_sensor.random(len(cells)) < sc.camera.false_p  # [K]
        theta = (at & detected[None, :]).any(1) | false_alarm
        seen = tuple(int(t) for t in np.flatnonzero(detected)) if self.survivors is not None else ()
        return CameraFrame(
            vehicle,
            self.now_ns,
            (float(pos_m[0]), float(pos_m[1])),
            float(self.uav_alt[vehicle]),
            cells[keep],
            theta[keep],
            seen,
        )

    def _frame(
        self,
        vehicle: int,
        pos_m: np.ndarray,
        alt_m: float,
        half: int,
        target_cells: np.ndarray,
        detect_p: float,
        false_p: float,
        hits: bool = False,
    ) -> CameraFrame:
        """One sensor frame over the block of cells around ``pos_m``: theta by Eq. (1)'s model; with
        ``hits``, which of ``target_cells`` (by index) it saw with theta = 1."""
        sc = self.sc
        idx, valid = footprint_cells(pos_m[None], sc.area.grid.cell_m, sc.n_cells, half)
        present = targets_in_cells(target_cells, idx)
        theta = observe(present, self.rng_sensor.random(present.shape), detect_p, false_p)
        keep = valid[0]
        seen: tuple[int, ...] = ()
        if hits and len(target_cells):
            # which targets sit in a cell reported theta = 1: [K, T] -> the targets with any
            at = (idx[0][:, None, :] == target_cells[None, :, :]).all(-1) & (theta[0] & keep)[:, None]
            seen = tuple(int(i) for i in np.flatnonzero(at.any(0)))
        return CameraFrame(
            vehicle,
            self.now_ns,
            (float(pos_m[0]), float(pos_m[1])),
            alt_m,
            idx[0][keep],
            theta[0][keep],
            seen,
        )

    def usv_sensor_frames(self, period_s: float) -> list[CameraFrame]:
        """The USVs' short-range sensor: cells within ``usv_sensor.range_m`` with its higher (d, f)."""
        sc = self.sc
        out: list[CameraFrame] = []
        due = self.now_ns - self.usv_sensor_last_ns >= period_s * 1e9
        half = footprint_half_cells(2.0 * sc.usv_sensor.range_m, sc.area.grid.cell_m)
        us = sc.usv_sensor
        for u in np.nonzero(due)[0]:
            # Only targets actually within range are seen by the short-range sensor.
            near = np.sqrt(((self.targets_m - self.usv_pos[u]) ** 2).sum(-1)) <= us.range_m
            out.append(
                self._frame(
                    int(u), self.usv_pos[u], 0.0, half, self.target_cells[near], us.detect_p, us.false_p
                )
            )
            self.usv_sensor_last_ns[u] = self.now_ns
        return out
