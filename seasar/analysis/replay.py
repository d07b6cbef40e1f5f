"""MCAP run log -> Rerun: ``seasar replay RUN.mcap`` (viewer) or ``--save OUT.rrd`` (headless), and the
live view that ``seasar sitl --rerun`` shows while a mission flies. Both feed one :class:`RerunSink`
(:mod:`seasar.analysis.rerun_sink`), so a log replays exactly as it looked live.

* :func:`replay` reads a log with :class:`seasar.bridges.mcap_io.LogReader` (a crashed log too: every
  complete chunk is replayed and the loss is reported in the result and as a line in the events view).
* :func:`screenshot` replays into a headless viewer and saves a picture of it.
* :class:`LiveView` subscribes to ``sar/**`` on a Zenoh session and drives a sink from its own thread
  (Zenoh callbacks only enqueue), for the launcher's ``--rerun``.

The viewer process and the recording streams are :mod:`seasar.bridges.rerun_io`. Same setup and teardown
in every entry point: ``open_recording`` (save or connect, blueprint sent), sink, feed, ``sink.close()``,
``close_recording``.
"""

from __future__ import annotations

import os
import queue
import threading
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from seasar.analysis.logview import LogSettings, decoded, settings_from_metadata, time_ordered, view_topics
from seasar.analysis.rerun_view import is_drawn, sar_title
from seasar.bridges.mcap_io import LogReader, LogReport
from seasar.bridges.rerun_io import (
    ViewerError,
    close_recording,
    headless_viewer,
    open_recording,
    save_screenshot,
    start_viewer,
)
from seasar.bridges.zenoh import keys


def sink_for(rec: Any, settings: LogSettings, **kw: Any) -> Any:
    """A :class:`seasar.analysis.rerun_sink.RerunSink` with the log's (or scenario's) camera and USV-sensor d/f."""
    from seasar.analysis.rerun_sink import RerunSink

    return RerunSink(
        rec,
        detect_p=settings.detect_p,
        false_p=settings.false_p,
        usv_detect_p=settings.usv_detect_p,
        usv_false_p=settings.usv_false_p,
        **kw,
    )


def fleet_ids(topics: Iterable[str]) -> tuple[list[int], list[int]]:
    """UAV and USV system ids that appear in ``topics``."""
    uavs, usvs = set(), set()
    for t in topics:
        try:
            p = keys.parse_key(t)
        except keys.KeyFormatError:
            continue
        if p.kind is keys.Kind.UAV:
            uavs.add(int(p.vehicle_id or 0))
        elif p.kind is keys.Kind.USV:
            usvs.add(int(p.vehicle_id or 0))
    return sorted(uavs), sorted(usvs)


@dataclass
class ReplayResult:
    path: str
    output: str  # the .rrd written, or the viewer URL
    messages: int  # messages handed to the sink
    undecodable: int
    report: LogReport
    wall_s: float
    extra: dict[str, Any] = field(default_factory=dict)

    def describe(self) -> str:
        return f"replayed {self.messages} messages of {self.path} to {self.output} in {self.wall_s:.2f} s" + (
            f" ({self.undecodable} undecodable skipped)" if self.undecodable else ""
        )


def replay(
    path: str | os.PathLike,
    *,
    save: str | os.PathLike | None = None,
    connect_url: str | None = None,
    keep_existing: bool = False,
    poc_period_s: float = 60.0,
) -> ReplayResult:
    """Replay a run log into an .rrd file (``save``) or a running viewer (``connect_url``); with
    ``keep_existing`` an .rrd already at ``save`` is moved aside (:func:`bridges.recorder.move_aside`) once
    the log has opened, instead of being overwritten. A SAR case's log (its scenario in the metadata) also
    gets the case's layer (:class:`seasar.analysis.rerun_sink.SarLayer`: the POC every ``poc_period_s`` of
    simulated time, the POS curve, the survivors' drift); ``extra`` then holds ``poc_frames`` and ``sar``
    (the case's :class:`seasar.analysis.sar.SarMetrics` as the replay computed them).

    Raises :class:`bridges.mcap_io.LogError` for a file that is not MCAP (one line, exit code 2 in the CLI).
    """
    from seasar.analysis.rerun_view import make_blueprint

    t0 = time.perf_counter()
    reader = LogReader(path)
    settings = settings_from_metadata(reader.metadata())
    topics = view_topics(reader)
    uavs, usvs = fleet_ids(topics)
    sc = settings.scenario_obj
    sar = sc if sc is not None and sc.sar is not None else None  # a SAR case: its layer (derived/sar)
    bp = make_blueprint(uavs, usvs, settings.size_m, sar_title(sar) if sar is not None else None)
    run = reader.metadata().get("seasar.run", {})
    if save is not None and keep_existing:
        from seasar.bridges.recorder import move_aside

        move_aside(save)
    rec = open_recording(
        save=save,
        connect_url=connect_url,
        blueprint=bp,
        recording_id=f"{Path(path).stem}-{run.get('seed', '')}",
    )
    sink = sink_for(rec, settings, epoch_utc_ns=reader.epoch_utc_ns, scenario=sar, poc_period_s=poc_period_s)
    undecodable: dict[str, int] = {}
    n = 0
    last_ns = 0
    wanted = [t for t in topics if keys.stream_of(t) is not keys.Stream.SYNC]
    if sar is not None:  # the clock moves the POC and the POS curve on as it moves metrics' (to the same end)
        wanted = sorted({*wanted, keys.clock()} & set(reader.topics()))
    for key, msg, t_ns in decoded(time_ordered(reader, wanted), undecodable):
        sink.on_message(key, msg, t_ns)
        n += 1
        last_ns = t_ns
    rep = reader.report
    sink.log_text(rep.describe(), level="INFO" if rep.intact else "WARN", stamp_ns=last_ns)
    sink.close()
    close_recording(rec)
    out = str(save) if save is not None else str(connect_url)
    result = ReplayResult(str(path), out, n, sum(undecodable.values()), rep, time.perf_counter() - t0)
    if sink.sar is not None:
        result.extra.update(poc_frames=sink.sar.frames, sar=sink.sar.metrics)
    return result


def screenshot(
    path: str | os.PathLike,
    png: str | os.PathLike,
    *,
    window_size: str = "1600x1000",
    settle_s: float = 8.0,
    timeout_s: float = 120.0,
    poc_period_s: float = 60.0,
) -> ReplayResult:
    """Replay ``path`` into a headless viewer (:func:`seasar.bridges.rerun_io.headless_viewer`: a GPU or
    Mesa's lavapipe) and save a screenshot of the whole window to ``png``. Raises :class:`ViewerError` (one
    line: no Vulkan driver, what to install; the viewer died, why) and leaves a file already at ``png`` as
    it was unless a new picture replaces it."""
    with headless_viewer(window_size) as viewer:
        try:
            result = replay(path, connect_url=viewer.url, poc_period_s=poc_period_s)
        except RuntimeError as e:  # the SDK's gRPC sink gave up: most likely the viewer is gone
            viewer.check()
            first = str(e).splitlines()[0] if str(e) else type(e).__name__
            raise ViewerError(f"the headless viewer took no data ({first}); see {viewer.log}") from None
        t_end = time.monotonic() + settle_s
        while time.monotonic() < t_end:  # let the viewer ingest and lay out (software rendering is slow)
            viewer.check()
            time.sleep(0.2)
        save_screenshot(viewer.url, png, timeout_s, check=viewer.check)
    result.output = str(Path(png).resolve())
    return result


class LiveView:
    """Live Rerun view of a running mission: subscribes to ``sar/**`` and feeds a :class:`RerunSink`.

    ``session`` a Zenoh session from ``bridges.zenoh.config.open_session``; ``uav_ids``/``usv_ids`` the
    fleet (for the blueprint); ``detect_p``/``false_p`` the UAV camera's and ``usv_detect_p``/``usv_false_p``
    the USV sensor's d and f (scenario ``camera`` and ``usv_sensor``); ``scenario`` a SAR case's scenario
    (None: no SAR layer), whose layer then takes the looks and the clock too; ``connect_url`` a viewer (default: spawn one on 127.0.0.1) or ``save`` an
    .rrd. Series go out every ``flush_every_s`` of simulated time. Use as a context manager, or
    :meth:`start` / :meth:`stop`::

        with LiveView(session, [1, 2], [101], detect_p=0.9, false_p=0.1):
            fleet.run(...)
    """

    def __init__(
        self,
        session: Any,
        uav_ids: Iterable[int],
        usv_ids: Iterable[int],
        *,
        detect_p: float = 0.9,
        false_p: float = 0.1,
        size_m: float = 10_000.0,
        connect_url: str | None = None,
        save: str | os.PathLike | None = None,
        flush_every_s: float = 2.0,
        usv_detect_p: float = 0.98,
        usv_false_p: float = 0.02,
        scenario: Any = None,
    ) -> None:
        from seasar.analysis.rerun_view import make_blueprint

        self.session = session
        sar = scenario if scenario is not None and getattr(scenario, "sar", None) is not None else None
        bp = make_blueprint(uav_ids, usv_ids, size_m, sar_title(sar) if sar is not None else None)
        if save is None and connect_url is None:
            connect_url = start_viewer()
        self.rec = open_recording(save=save, connect_url=connect_url, blueprint=bp)
        settings = LogSettings(
            detect_p=detect_p,
            false_p=false_p,
            size_m=size_m,
            usv_detect_p=usv_detect_p,
            usv_false_p=usv_false_p,
        )
        self.sink = sink_for(self.rec, settings, flush_every_s=flush_every_s, scenario=sar)
        self._q: queue.Queue = queue.Queue(maxsize=100_000)
        self._sub: Any = None
        self._thread = threading.Thread(target=self._drain, name="rerun-live", daemon=True)
        self.dropped = 0
        self.undecodable = 0

    def on_sample(self, key: str, payload: bytes) -> None:
        """Zenoh callback (any thread): enqueue the raw payload of a drawn stream; the live thread decodes."""
        if not is_drawn(key, sar=self.sink.sar is not None):
            return
        try:
            self._q.put_nowait((key, payload))
        except queue.Full:
            self.dropped += 1  # a viewer that cannot keep up must not stall the mission

    def _drain(self) -> None:
        from seasar.bridges.zenoh import codecs

        while True:
            item = self._q.get()
            if item is None:
                break
            key, payload = item
            try:
                msg = codecs.decode_key(key, payload)
            except (codecs.CodecError, keys.KeyFormatError):
                self.undecodable += 1
                continue
            self.sink.on_message(key, msg, int(msg.stamp_ns))

    def start(self) -> LiveView:
        from seasar.bridges.zenoh import bus

        self._thread.start()
        self._sub = bus.subscribe(self.session, keys.ALL, self.on_sample, raw=True, allow_truth=True)
        return self

    def stop(self) -> None:
        if self._sub is not None:
            self._sub.undeclare()
            self._sub = None
        if self._thread.is_alive():
            self._q.put(None)
            self._thread.join()
        self.sink.close()
        close_recording(self.rec)

    def __enter__(self) -> LiveView:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
