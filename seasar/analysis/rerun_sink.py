"""Decoded name-tree messages -> a Rerun recording: the one code path of ``seasar replay`` and live view.

:class:`RerunSink` takes ``(key, message, stamp_ns)`` as they come (from a log, or live from the Zenoh
fabric) and logs them to a ``rerun.RecordingStream``; :func:`~seasar.analysis.rerun_view.make_blueprint` lays the views out. Entity
paths are the keys (``sar/uav/3/probmap``), with the fields of a stream below its key
(``sar/uav/3/telemetry/battery_pct``); what no key carries is derived under ``derived/`` (the fused map
and the coverage curve). The timeline is ``sim_time``, the messages' simulated time (a duration).

What is drawn where, and in which coordinates: :mod:`seasar.analysis.rerun_view`.

Long series (positions, batteries, coverage) and the map images are buffered and sent with ``send_columns``, at
:meth:`RerunSink.flush` (called by :meth:`close`, and every ``flush_every_s`` of simulated time when set,
which is what live view wants). Camera and sensor frames are not drawn (their effect is the probmaps);
pass them and they are ignored.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from seasar.analysis.logview import FleetMap
from seasar.analysis.rerun_view import (
    CONFIRMED_COLOR,
    CORNER_COLOR,
    CORNERS,
    COVERAGE,
    FAULT_COLOR,
    FOUND,
    FOUND_COLOR,
    FUSED_MAP,
    LEVELS,
    LINK_COLOR,
    PLAN_COLOR,
    POC,
    POS,
    POS_COLOR,
    REPORT,
    REQUEST_COLOR,
    SURVIVOR_TRACK_COLOR,
    SURVIVOR_TRACKS,
    TIMELINE,
    TRUTH_COLOR,
    USV_COLOR,
    UTC_TIMELINE,
    area_corners,
    magma_lut,
    png_indexed,
    poc_levels,
    poc_palette,
    poc_smooth_cells,
    probability_rgb,
    sea_xy,
    uav_color,
    viridis_lut,
)
from seasar.bridges.zenoh import codecs, keys


@dataclass
class _Series:
    """A buffered scalar or point series of one entity."""

    t_ns: list[int] = field(default_factory=list)
    values: list[Any] = field(default_factory=list)


@dataclass
class _Vehicle:
    kind: str
    vid: int
    north_m: float = 0.0
    east_m: float = 0.0
    track: list[tuple[float, float]] = field(default_factory=list)
    next_track_ns: int = 0
    last_track_point_ns: int = -(10**18)
    last_link_ns: int = -(10**18)
    position: _Series | None = None  # the sink's buffers of this vehicle's series
    battery_pct: _Series | None = None
    battery_wh: _Series | None = None


@dataclass
class SinkStats:
    messages: int = 0
    ignored: int = 0  # streams not drawn (camera, sensor, clock, sync, looks)
    images: int = 0


class RerunSink:
    """Logs decoded messages to ``recording`` (a ``rerun.RecordingStream`` already saving or connected).

    ``detect_p``/``false_p`` turn counts into P (the scenario's camera; USV maps use the same, as the
    replay cannot know better); ``track_period_s`` how often a track is re-drawn (a point is kept every
    ``track_step_s``); ``flush_every_s`` sends buffered series every that much simulated time (None: only
    at :meth:`flush` / :meth:`close`); the fused map is drawn at most every ``fused_period_s`` (its
    coverage at every update); images go out in batches of ``image_batch``. Not thread-safe: call from
    one thread.
    """

    def __init__(
        self,
        recording: Any,
        *,
        detect_p: float = 0.9,
        false_p: float = 0.1,
        usv_detect_p: float | None = None,
        usv_false_p: float | None = None,
        track_period_s: float = 60.0,
        track_step_s: float = 10.0,
        flush_every_s: float | None = None,
        fused_period_s: float = 20.0,
        image_batch: int = 128,
        blueprint: Any = None,
        epoch_utc_ns: int | None = None,
        scenario: Any = None,
        poc_period_s: float = 60.0,
    ) -> None:
        self.rec = recording
        self.epoch_utc_ns = epoch_utc_ns  # a SAR case on the earth: a UTC timeline beside sim_time
        self.detect_p, self.false_p = detect_p, false_p
        self.usv_detect_p = detect_p if usv_detect_p is None else usv_detect_p
        self.usv_false_p = false_p if usv_false_p is None else usv_false_p
        self.track_period_ns = int(track_period_s * 1e9)
        self.track_step_ns = int(track_step_s * 1e9)
        self.flush_every_ns = None if flush_every_s is None else int(flush_every_s * 1e9)
        self.stats = SinkStats()
        self._lut = viridis_lut()
        self._scalars: dict[str, _Series] = defaultdict(_Series)
        self._points: dict[str, _Series] = defaultdict(_Series)
        self._vehicles: dict[tuple[str, int], _Vehicle] = {}
        self._fleet_map = FleetMap()
        self._placed: set[str] = set()  # image entities whose transform is logged
        self._images: dict[str, _Series] = defaultdict(_Series)
        self._image_shape: dict[str, tuple[int, int]] = {}
        self._fused_pending: tuple | None = None
        self._next_fused_ns = -(10**18)
        self.fused_period_ns = int(fused_period_s * 1e9)
        self.image_batch = image_batch
        self._confirmed: dict[int, list[codecs.ConfirmedTarget]] = defaultdict(list)
        self._last_truth: tuple | None = None
        self._found_at: dict[int, tuple[float, float, int, int]] = {}  # survivor -> first detection
        self._faults: list[codecs.Fault] = []  # the faults that struck so far (a vehicle's, with a place)
        self._requests: dict[int, codecs.ChargingRequest] = {}  # uav -> open request
        self._assignments: dict[int, dict[str, codecs.ChargingAssignment]] = defaultdict(
            dict
        )  # usv -> id -> a
        self._next_flush_ns: int | None = None
        self._now_ns = 0
        if blueprint is not None:
            recording.send_blueprint(blueprint)
        self.sar: SarLayer | None = (
            None  # a SAR case's layer (its scenario given): POC, POS, survivors' drift
        )
        if scenario is not None and getattr(scenario, "sar", None) is not None:
            self.sar = SarLayer(self, scenario, poc_period_s)

    # -- entry point --------------------------------------------------------------------------------

    def on_message(self, key: str, msg: Any, stamp_ns: int) -> None:
        """Log one decoded message of ``key`` at simulated time ``stamp_ns``. Unknown keys are ignored."""
        try:
            parts = keys.parse_key(key)
        except keys.KeyFormatError:
            self.stats.ignored += 1
            return
        self.stats.messages += 1
        self._now_ns = stamp_ns
        s = parts.stream
        if self.sar is not None:
            self.sar.on_message(s, msg, stamp_ns)  # the looks and the clock are its alone
        if s is keys.Stream.TELEMETRY:
            self._telemetry(key, parts, msg, stamp_ns)
        elif s is keys.Stream.PROBMAP:
            self._probmap(key, parts, msg, stamp_ns)
        elif s is keys.Stream.EVENTS:
            self._time(stamp_ns)
            self.rec.log(key, _text_log(msg))
        elif s is keys.Stream.TRUTH_TARGETS:
            self._truth(key, msg, stamp_ns)
        elif s is keys.Stream.LINK:  # frames a vehicle refused, by reason: an attack shows as a step
            for reason in ("unsigned", "bad_signature", "replayed", "malformed"):
                ser = self._scalars[f"{key}/{reason}"]
                ser.t_ns.append(stamp_ns)
                ser.values.append(float(getattr(msg, reason)))
        elif s is keys.Stream.TARGET:
            self._confirmed_target(key, parts, msg, stamp_ns)
        elif s is keys.Stream.PLAN:
            self._plan(key, msg, stamp_ns)
        elif s is keys.Stream.CHARGE_REQUEST:
            self._request(key, msg, stamp_ns)
        elif s is keys.Stream.CHARGE_ASSIGNMENT:
            self._assignment(parts, msg, stamp_ns)
        elif s is keys.Stream.TRUTH_DETECTIONS:
            self._found(key, msg, stamp_ns)
        elif s is keys.Stream.FAULTS:
            self._fault(key, msg, stamp_ns)
        elif self.sar is None or s not in (keys.Stream.LOOKS, keys.Stream.CLOCK):
            self.stats.ignored += 1
        if self.flush_every_ns is not None:
            if self._next_flush_ns is None:
                self._next_flush_ns = stamp_ns + self.flush_every_ns
            elif stamp_ns >= self._next_flush_ns:
                self.flush()
                self._next_flush_ns = stamp_ns + self.flush_every_ns

    def log_text(self, text: str, level: str = "INFO", stamp_ns: int | None = None) -> None:
        """A line in the events view (``derived/log_report``), e.g. how much of a crashed log was lost."""
        self._time(self._now_ns if stamp_ns is None else stamp_ns)
        import rerun as rr

        self.rec.log(REPORT, rr.TextLog(text, level=level))

    def flush(self) -> None:
        """Send the buffered series (positions, batteries, coverage, images) with ``send_columns``."""
        import rerun as rr

        for path in list(self._images):
            self._flush_images(path)
        if self.sar is not None:
            self.sar.flush()
        series = [
            (self._scalars, lambda v: rr.Scalars.columns(scalars=np.asarray(v, dtype=np.float64))),
            (self._points, lambda v: rr.Points2D.columns(positions=np.asarray(v, dtype=np.float32))),
        ]
        for table, columns in series:
            for path, ser in table.items():
                if not ser.t_ns:
                    continue
                self.rec.send_columns(
                    path,
                    indexes=self._time_columns(ser.t_ns),
                    columns=columns(ser.values),
                )
                ser.t_ns.clear()
                ser.values.clear()

    def close(self) -> None:
        """Flush the series and draw the final tracks. The recording stays open (its owner closes it)."""
        for v in self._vehicles.values():
            self._log_track(v, self._now_ns)
        self._emit_fused()
        if self.sar is not None:
            self.sar.close(self._now_ns)
        self.flush()

    # -- streams ------------------------------------------------------------------------------------

    def _time(self, stamp_ns: int) -> None:
        self.rec.set_time(TIMELINE, duration=np.timedelta64(int(stamp_ns), "ns"))
        if self.epoch_utc_ns is not None:
            self.rec.set_time(UTC_TIMELINE, timestamp=np.datetime64(self.epoch_utc_ns + int(stamp_ns), "ns"))

    def _time_columns(self, t_ns: list[int]) -> list[Any]:
        """The time indexes of a column batch: simulated time, and UTC where the run has an epoch."""
        import rerun as rr

        sim = np.asarray(t_ns, dtype=np.int64)
        out = [rr.TimeColumn(TIMELINE, duration=sim.astype("timedelta64[ns]"))]
        if self.epoch_utc_ns is not None:
            out.append(
                rr.TimeColumn(UTC_TIMELINE, timestamp=(sim + self.epoch_utc_ns).astype("datetime64[ns]"))
            )
        return out

    def _vehicle(self, kind: str, vid: int) -> _Vehicle:
        v = self._vehicles.get((kind, vid))
        if v is None:
            import rerun as rr

            v = self._vehicles[(kind, vid)] = _Vehicle(kind, vid)
            base = keys.telemetry(kind, vid)
            color = uav_color(vid) if kind == "uav" else USV_COLOR
            label = f"{kind.upper()} {vid}"
            self.rec.log(
                f"{base}/position",
                rr.Points2D.from_fields(
                    colors=[color],
                    radii=[60.0 if kind == "uav" else 90.0],
                    labels=[label],
                    show_labels=True,
                    draw_order=40.0,
                ),
                static=True,
            )
            self.rec.log(f"{base}/battery_pct", rr.SeriesLines(colors=[color], names=[label]), static=True)
            self.rec.log(f"{base}/battery_wh", rr.SeriesLines(colors=[color], names=[label]), static=True)
            v.position = self._points[f"{base}/position"]
            v.battery_pct = self._scalars[f"{base}/battery_pct"]
            v.battery_wh = self._scalars[f"{base}/battery_wh"]
        return v

    def _telemetry(self, key: str, parts: keys.KeyParts, m: codecs.VehicleState, stamp_ns: int) -> None:
        assert parts.kind is not None
        v = self._vehicle(parts.kind.value, int(parts.vehicle_id or 0))
        v.north_m, v.east_m = m.north_m, m.east_m
        xy = (m.east_m, -m.north_m)  # sea_xy
        assert v.position is not None and v.battery_pct is not None and v.battery_wh is not None
        v.position.t_ns.append(stamp_ns)
        v.position.values.append(xy)
        v.battery_pct.t_ns.append(stamp_ns)
        v.battery_pct.values.append(m.battery_pct)
        v.battery_wh.t_ns.append(stamp_ns)
        v.battery_wh.values.append(m.battery_wh)
        if stamp_ns - v.last_track_point_ns >= self.track_step_ns:
            v.track.append(xy)
            v.last_track_point_ns = stamp_ns
        if stamp_ns >= v.next_track_ns:
            self._log_track(v, stamp_ns)
            v.next_track_ns = stamp_ns + self.track_period_ns
        if parts.kind is keys.Kind.UAV and m.docked_on:
            self._end_links(int(parts.vehicle_id or 0), stamp_ns)
        self._refresh_links(v, stamp_ns)

    def _log_track(self, v: _Vehicle, stamp_ns: int) -> None:
        import rerun as rr

        if len(v.track) < 1:
            return
        strip = [*v.track, sea_xy(v.north_m, v.east_m)]
        color = uav_color(v.vid) if v.kind == "uav" else USV_COLOR
        self._time(stamp_ns)
        self.rec.log(
            f"{keys.telemetry(v.kind, v.vid)}/track",
            rr.LineStrips2D(
                [strip], colors=[color], radii=[12.0 if v.kind == "uav" else 20.0], draw_order=20.0
            ),
        )

    def _place(self, path: str, m: codecs.ProbMap) -> None:
        if path in self._placed:
            return
        import rerun as rr

        h, _ = m.shape
        c = float(m.cell_m) or 1.0
        # pixel (u, v) -> sea (east, -north): the image's row 0 is the north edge (see probability_rgb)
        top = -(m.origin_north_m + h * c)
        self.rec.log(
            path, rr.Transform3D(translation=[m.origin_east_m, top, 0.0], scale=[c, c, 1.0]), static=True
        )
        self._placed.add(path)

    def _image(
        self,
        path: str,
        n_pos: np.ndarray,
        n_neg: np.ndarray,
        m: codecs.ProbMap,
        d: float,
        f: float,
        stamp_ns: int,
    ) -> None:
        """Buffer one image (sent as columns); its format is logged when the entity's grid shape is new."""
        import rerun as rr

        self._place(path, m)
        shape = m.shape
        if self._image_shape.get(path) != shape:
            self._flush_images(path)
            self._time(stamp_ns)
            fmt = rr.components.ImageFormat(
                width=shape[1], height=shape[0], color_model="RGB", channel_datatype="U8"
            )
            self.rec.log(path, rr.Image.from_fields(format=fmt, draw_order=-10.0))
            self._image_shape[path] = shape
        ser = self._images[path]
        ser.t_ns.append(stamp_ns)
        ser.values.append(probability_rgb(n_pos, n_neg, d, f, self._lut))
        self.stats.images += 1
        if len(ser.t_ns) >= self.image_batch:
            self._flush_images(path)

    def _flush_images(self, path: str) -> None:
        import rerun as rr

        ser = self._images.get(path)
        if ser is None or not ser.t_ns:
            return
        self.rec.send_columns(
            path,
            indexes=self._time_columns(ser.t_ns),
            columns=rr.Image.columns(buffer=np.stack(ser.values).reshape(len(ser.values), -1)),
        )
        ser.t_ns.clear()
        ser.values.clear()

    def _probmap(self, key: str, parts: keys.KeyParts, m: codecs.ProbMap, stamp_ns: int) -> None:
        if parts.kind is keys.Kind.USV:  # a USV's verification-sensor counts: its own image, never fused
            self._image(key, m.n_pos, m.n_neg, m, self.usv_detect_p, self.usv_false_p, stamp_ns)
            return
        uav = int(parts.vehicle_id or 0)
        self._image(key, m.n_pos, m.n_neg, m, self.detect_p, self.false_p, stamp_ns)
        pos, neg = self._fleet_map.update(uav, m)  # Eq. (13), fleet-wide
        ser = self._scalars[COVERAGE]
        ser.t_ns.append(stamp_ns)
        ser.values.append(self._fleet_map.coverage)
        self._fused_pending = (pos, neg, m, stamp_ns)
        if stamp_ns >= self._next_fused_ns:
            self._emit_fused()

    def _emit_fused(self) -> None:
        if self._fused_pending is None:
            return
        pos, neg, m, stamp_ns = self._fused_pending
        self._image(FUSED_MAP, pos, neg, m, self.detect_p, self.false_p, stamp_ns)
        self._next_fused_ns = stamp_ns + self.fused_period_ns
        self._fused_pending = None

    def _truth(self, key: str, m: codecs.TruthTargets, stamp_ns: int) -> None:
        import rerun as rr

        sig = tuple((t.id, round(t.north_m, 1), round(t.east_m, 1)) for t in m.targets)
        if sig == self._last_truth:
            return
        self._last_truth = sig
        self._time(stamp_ns)
        points = rr.Points2D(
            [sea_xy(t.north_m, t.east_m) for t in m.targets],
            colors=[TRUTH_COLOR],
            radii=[50.0],
            labels=[f"T{t.id}" for t in m.targets],
            show_labels=False,
            draw_order=35.0,
        )
        self.rec.log(key, points)

    def _found(self, key: str, m: codecs.TruthDetections, stamp_ns: int) -> None:
        """A SAR case's survivors at their first detection (ground truth), cumulative."""
        import rerun as rr

        for d in m.detections:
            self._found_at.setdefault(d.id, (d.north_m, d.east_m, m.stamp_ns, m.uav_id))
        self._time(stamp_ns)
        got = sorted(self._found_at.items())
        points = rr.Points2D(
            [sea_xy(n, e) for _, (n, e, _, _) in got],
            colors=[FOUND_COLOR],
            radii=[110.0],
            labels=[f"survivor {i} found by UAV {u} at {s / 1e9:.0f} s" for i, (_, _, s, u) in got],
            draw_order=46.0,
        )
        self.rec.log(key, points)

    def _fault(self, key: str, m: codecs.Fault, stamp_ns: int) -> None:
        """An injected fault: a line in the fault log when it strikes and ends, and a marker on the map where
        each vehicle's fault struck (cumulative, labelled with the spec and the time)."""
        import rerun as rr

        self._time(stamp_ns)
        state = "strikes" if m.active else "ends"
        self.rec.log(
            f"{key}/log", rr.TextLog(f"{m.text or m.spec} ({state})", level="WARN" if m.active else "INFO")
        )
        if not m.active or m.vehicle == "all":
            return
        self._faults.append(m)
        points = rr.Points2D(
            [sea_xy(f.north_m, f.east_m) for f in self._faults],
            colors=[FAULT_COLOR],
            radii=[140.0],
            labels=[f"{f.spec} at {f.stamp_ns / 1e9:.0f} s" for f in self._faults],
            draw_order=47.0,
        )
        self.rec.log(key, points)

    def _confirmed_target(
        self, key: str, parts: keys.KeyParts, m: codecs.ConfirmedTarget, stamp_ns: int
    ) -> None:
        import rerun as rr

        got = self._confirmed[int(parts.vehicle_id or 0)]
        got.append(m)
        self._time(stamp_ns)
        points = rr.Points2D(
            [sea_xy(c.north_m, c.east_m) for c in got],
            colors=[CONFIRMED_COLOR],
            radii=[90.0],
            labels=[f"confirmed by USV {c.usv_id} at {c.stamp_ns / 1e9:.0f} s" for c in got],
            draw_order=45.0,
        )
        self.rec.log(key, points)

    def _plan(self, key: str, m: codecs.UsvPlan, stamp_ns: int) -> None:
        import rerun as rr

        self._time(stamp_ns)
        if not m.waypoints:
            self.rec.log(key, rr.Clear(recursive=False))
            return
        v = self._vehicles.get(("usv", int(m.usv_id)))
        strip = ([sea_xy(v.north_m, v.east_m)] if v is not None else []) + [
            sea_xy(n, e) for n, e in m.waypoints
        ]
        self.rec.log(key, rr.LineStrips2D([strip], colors=[PLAN_COLOR], radii=[15.0], draw_order=25.0))

    def _request(self, key: str, m: codecs.ChargingRequest, stamp_ns: int) -> None:
        import rerun as rr

        self._time(stamp_ns)
        uav = int(m.uav_id)
        if m.withdrawn:
            self._requests.pop(uav, None)
            self.rec.log(key, rr.Clear(recursive=False))
            self._end_links(uav, stamp_ns)
            return
        self._requests[uav] = m
        points = rr.Points2D(
            [sea_xy(m.north_m, m.east_m)],
            colors=[REQUEST_COLOR],
            radii=[110.0],
            labels=[
                f"{m.request_id}: {m.energy_wh:.1f} Wh, urgency {m.urgency:.2f}"
                + (", on the water" if m.on_water else "")
            ],
            show_labels=True,
            draw_order=30.0,
        )
        self.rec.log(key, points)

    def _assignment(self, parts: keys.KeyParts, m: codecs.ChargingAssignment, stamp_ns: int) -> None:
        usv = int(parts.vehicle_id or 0)
        if m.cancelled:
            self._assignments[usv].pop(m.request_id, None)
        else:
            self._assignments[usv][m.request_id] = m
        self._log_links(usv, stamp_ns)

    def _log_links(self, usv: int, stamp_ns: int) -> None:
        import rerun as rr

        path = keys.charge_assignment(usv)
        self._time(stamp_ns)
        active = list(self._assignments[usv].values())
        if not active:
            self.rec.log(path, rr.Clear(recursive=False))
            return
        boat = self._vehicles.get(("usv", usv))
        strips, labels = [], []
        for a in active:
            uav = self._vehicles.get(("uav", int(a.uav_id)))
            start = sea_xy(uav.north_m, uav.east_m) if uav is not None else None
            if start is None and int(a.uav_id) in self._requests:
                r = self._requests[int(a.uav_id)]
                start = sea_xy(r.north_m, r.east_m)
            meet = sea_xy(a.rendezvous_north_m, a.rendezvous_east_m)
            end = sea_xy(boat.north_m, boat.east_m) if boat is not None else meet
            strips.append([p for p in (start, meet, end) if p is not None])
            labels.append(f"{a.request_id} -> USV {usv}, ETA {a.eta_stamp_ns / 1e9:.0f} s")
        self.rec.log(
            path, rr.LineStrips2D(strips, colors=[LINK_COLOR], radii=[18.0], labels=labels, draw_order=30.0)
        )

    def _end_links(self, uav: int, stamp_ns: int) -> None:
        for usv, active in self._assignments.items():
            gone = [rid for rid, a in active.items() if int(a.uav_id) == uav]
            for rid in gone:
                del active[rid]
            if gone:
                self._log_links(usv, stamp_ns)

    def _refresh_links(self, v: _Vehicle, stamp_ns: int) -> None:
        """Re-draw the links a moving vehicle takes part in (at most every ``track_step_s``)."""
        if not any(self._assignments.values()) or stamp_ns - v.last_link_ns < self.track_step_ns:
            return
        v.last_link_ns = stamp_ns
        for usv, active in self._assignments.items():
            mine = v.vid == usv if v.kind == "usv" else any(int(a.uav_id) == v.vid for a in active.values())
            if active and mine:
                self._log_links(usv, stamp_ns)


class SarLayer:
    """A SAR case's layer of a :class:`RerunSink` (``derived/sar``): what ``seasar metrics`` says of the case,
    drawn over time. Fed every message the sink takes, in time order (the log's ``sar/sim/clock`` among
    them, as metrics reads it), it keeps a :class:`seasar.analysis.sar.SarAccumulator` (the drift map of
    the fleet's looks, ``sar/uav/<id>/looks``, and the survivors' first detections) and draws:

    * ``derived/sar/poc``: the POC of a survivor not yet found at each multiple of ``poc_period_s`` of
      simulated time, from the looks before it (:func:`~seasar.analysis.rerun_view.poc_levels` as a palette
      PNG, smoothed by :func:`~seasar.analysis.rerun_view.poc_smooth_cells`), at the first message at or
      past it; a frame equal to the one before is not sent, a last one is at the end. A 12 h case at 60 s is 720 frames, whatever the rate of the log;
    * ``derived/sar/pos``: the accumulator's POS curve point for point (``seasar metrics``' curve: every
      ``POS_EVERY_S`` and at the end), and ``derived/sar/found`` the fraction of the survivors found by
      each of those times (columnar);
    * ``derived/sar/survivor_tracks``: each survivor's true position (``sar/sim/truth/targets``) every
      ``track_step_s``, re-drawn every ``track_period_s`` and at the end;
    * ``derived/sar/corners``: the area's corners in degrees and decimal minutes (static).
    """

    def __init__(self, sink: RerunSink, sc: Any, poc_period_s: float) -> None:
        import rerun as rr

        from seasar.analysis.sar import SarAccumulator

        self.sink = sink
        self.acc = SarAccumulator(sc)
        self.survivors = int(sc.sar.survivors)
        self.poc_period_ns = max(int(poc_period_s * 1e9), 1)
        self.frames = 0  # POC frames sent
        self.metrics: Any = None  # the case's SarMetrics, once closed
        self._next_poc_ns = 0
        self._last_png: bytes | None = None
        self._last_poc_ns = -1
        self._poc = _Series()  # frames not sent yet (PNG bytes)
        self._palette = poc_palette(magma_lut())
        self.smooth_cells = poc_smooth_cells(sc.n_cells, sc.sar.particles)
        self._pos_taken = 0  # the accumulator's POS points buffered so far
        self._tracks: dict[int, list[tuple[float, float]]] = defaultdict(list)
        self._track_ns: dict[int, int] = {}
        self._next_tracks_ns = 0
        rec, g = sink.rec, sc.area.grid
        side = g.n_cells * g.cell_m  # the POC grid's row 0 is the south edge: the image's last row
        rec.log(
            POC, rr.Transform3D(translation=[0.0, -side, 0.0], scale=[g.cell_m, g.cell_m, 1.0]), static=True
        )
        rec.log(
            POC,
            rr.EncodedImage.from_fields(
                media_type="image/png", draw_order=-5.0, magnification_filter="Linear"
            ),
            static=True,
        )
        rec.log(POS, rr.SeriesLines(colors=[POS_COLOR], names=["expected POS"], widths=[2.0]), static=True)
        rec.log(FOUND, rr.SeriesLines(colors=[FOUND_COLOR], names=["survivors found"]), static=True)
        corners = area_corners(sc)
        rec.log(
            CORNERS,
            rr.Points2D(
                [sea_xy(n, e) for n, e, _ in corners],
                colors=[CORNER_COLOR],
                radii=[40.0],
                labels=[label for _, _, label in corners],
                show_labels=True,
                draw_order=50.0,
            ),
            static=True,
        )

    def on_message(self, stream: keys.Stream, msg: Any, stamp_ns: int) -> None:
        if stamp_ns >= self._next_poc_ns:  # before this message: the frame holds the looks before its time
            k = stamp_ns // self.poc_period_ns
            self._frame(k * self.poc_period_ns)
            self._next_poc_ns = (k + 1) * self.poc_period_ns
        self.acc.on_message(msg, stamp_ns / 1e9)
        self._take_pos()
        if stream is keys.Stream.TRUTH_TARGETS:
            self._truth(msg, stamp_ns)

    def close(self, end_ns: int) -> None:
        """The last POC frame, the curve's points to the end (``SarAccumulator.result``), the last tracks."""
        if end_ns > self._last_poc_ns:
            self._frame(end_ns)
        self.metrics = self.acc.result(end_ns / 1e9)
        self._take_pos()
        self._log_tracks(end_ns)

    def flush(self) -> None:
        import rerun as rr

        if not self._poc.t_ns:
            return
        self.sink.rec.send_columns(
            POC,
            indexes=self.sink._time_columns(self._poc.t_ns),
            columns=rr.EncodedImage.columns(blob=self._poc.values),
        )
        self._poc.t_ns.clear()
        self._poc.values.clear()

    def _frame(self, t_ns: int) -> None:
        png = png_indexed(poc_levels(self.acc.map.poc(t_ns / 1e9), self.smooth_cells), self._palette)
        if png == self._last_png:
            return
        self._last_png, self._last_poc_ns = png, t_ns
        self._poc.t_ns.append(t_ns)
        self._poc.values.append(png)
        self.frames += 1
        if len(self._poc.t_ns) >= self.sink.image_batch:
            self.flush()

    def _take_pos(self) -> None:
        """Buffer the POS points the accumulator added, with the fraction found by each point's time."""
        new = self.acc.pos[self._pos_taken :]
        if not new:
            return
        self._pos_taken += len(new)
        pos, found = self.sink._scalars[POS], self.sink._scalars[FOUND]
        found_s = list(self.acc.detected_s.values())
        for t_s, x in new:
            t_ns = int(round(t_s * 1e9))
            pos.t_ns.append(t_ns)
            pos.values.append(x)
            found.t_ns.append(t_ns)
            found.values.append(sum(1 for d in found_s if d <= t_s) / max(self.survivors, 1))

    def _truth(self, m: codecs.TruthTargets, stamp_ns: int) -> None:
        step = self.sink.track_step_ns
        for t in m.targets:
            if stamp_ns - self._track_ns.get(t.id, -(10**18)) >= step:
                self._tracks[t.id].append(sea_xy(t.north_m, t.east_m))
                self._track_ns[t.id] = stamp_ns
        if stamp_ns >= self._next_tracks_ns:
            self._log_tracks(stamp_ns)
            self._next_tracks_ns = stamp_ns + self.sink.track_period_ns

    def _log_tracks(self, stamp_ns: int) -> None:
        import rerun as rr

        got = [(i, tr) for i, tr in sorted(self._tracks.items()) if len(tr) >= 2]
        if not got:
            return
        self.sink._time(stamp_ns)
        self.sink.rec.log(
            SURVIVOR_TRACKS,
            rr.LineStrips2D(
                [tr for _, tr in got],
                colors=[SURVIVOR_TRACK_COLOR],
                radii=[14.0],
                labels=[f"survivor {i} (truth)" for i, _ in got],
                draw_order=33.0,
            ),
        )


def _text_log(m: codecs.Event) -> Any:
    import rerun as rr

    who = f"[{m.name}] " if m.name else ""
    return rr.TextLog(f"{who}{m.message}", level=LEVELS.get(m.level, "INFO"))
