"""MCAP run log -> Rerun: ``seasar replay RUN.mcap`` (viewer) or ``--save OUT.rrd`` (headless), and the
live view that ``seasar sitl --rerun`` shows while a mission flies. Both feed one :class:`RerunSink`
(:mod:`seasar.analysis.rerun_sink`), so a log replays exactly as it looked live.

* :func:`replay` reads a log with :class:`bridges.mcap_io.LogReader` (a crashed log too: every complete
  chunk is replayed and the loss is reported in the result and as a line in the events view).
* :func:`start_viewer` spawns the native viewer **bound to 127.0.0.1** (``rerun --bind 127.0.0.1``; the
  SDK's ``spawn`` would bind all interfaces) and returns its gRPC URL.
* :class:`LiveView` subscribes to ``sar/**`` on a Zenoh session and drives a sink from its own thread
  (Zenoh callbacks only enqueue), for the launcher's ``--rerun``.

Same setup and teardown in every entry point: :func:`open_recording` (save or connect, blueprint sent),
sink, feed, ``sink.close()``, :func:`close_recording`.
"""

from __future__ import annotations

import os
import queue
import shutil
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from seasar.analysis import metrics as _m
from seasar.analysis.rerun_sink import is_drawn
from seasar.bridges.mcap_io import LogReader, LogReport
from seasar.bridges.zenoh import keys

APPLICATION_ID = "seasar"
BIND = "127.0.0.1"


class ViewerError(RuntimeError):
    """The Rerun viewer could not be started."""


def rerun_executable() -> str:
    """The ``rerun`` CLI next to this interpreter (the venv's), else the one on PATH."""
    here = Path(sys.executable).with_name("rerun")
    if here.exists():
        return str(here)
    found = shutil.which("rerun")
    if found is None:
        raise ViewerError("the rerun viewer is not installed (pip install rerun-sdk)")
    return found


def _free_port() -> int:
    with socket.socket() as s:
        s.bind((BIND, 0))
        return int(s.getsockname()[1])


def start_viewer(port: int | None = None, memory_limit: str = "75%", timeout_s: float = 20.0) -> str:
    """Spawn the native viewer on 127.0.0.1 (detached) and wait until it listens; returns the gRPC URL.

    Raises :class:`ViewerError` when it exits or does not listen within ``timeout_s`` (e.g. no display).
    """
    port = port or _free_port()
    cmd = [rerun_executable(), "--bind", BIND, "--port", str(port), "--memory-limit", memory_limit]
    proc = subprocess.Popen(
        cmd,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if proc.poll() is not None:
            err = (proc.stderr.read() if proc.stderr else b"").decode(errors="replace").strip().splitlines()
            raise ViewerError(
                f"the rerun viewer exited ({proc.returncode}): {err[-1] if err else 'no output'}"
            )
        try:
            with socket.create_connection((BIND, port), timeout=0.2):
                return f"rerun+http://{BIND}:{port}/proxy"
        except OSError:
            time.sleep(0.1)
    proc.kill()
    raise ViewerError(f"the rerun viewer did not listen on {BIND}:{port} within {timeout_s:.0f} s")


def open_recording(
    *, save: str | os.PathLike | None = None, connect_url: str | None = None, blueprint: Any = None,
    recording_id: str | None = None,
) -> Any:  # fmt: skip
    """A ``rerun.RecordingStream`` saving to ``save`` (.rrd) or connected to ``connect_url``, blueprint sent."""
    import rerun as rr

    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
    if save is not None:
        Path(save).parent.mkdir(parents=True, exist_ok=True)
        rec.save(str(save), default_blueprint=blueprint)
    elif connect_url is not None:
        rec.connect_grpc(connect_url, default_blueprint=blueprint)
    else:
        raise ValueError("open_recording needs save or connect_url")
    return rec


def close_recording(rec: Any) -> None:
    """Flush everything to the sink (file or viewer) and disconnect."""
    rec.flush()
    rec.disconnect()


def sink_for(rec: Any, settings: _m.LogSettings, **kw: Any) -> Any:
    """A :class:`seasar.analysis.rerun_sink.RerunSink` with the log's (or scenario's) camera and USV-sensor d/f."""
    from seasar.analysis.rerun_sink import RerunSink

    return RerunSink(rec, detect_p=settings.detect_p, false_p=settings.false_p, usv_detect_p=settings.usv_detect_p,
                     usv_false_p=settings.usv_false_p, **kw)  # fmt: skip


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
) -> ReplayResult:
    """Replay a run log into an .rrd file (``save``) or a running viewer (``connect_url``); with
    ``keep_existing`` an .rrd already at ``save`` is moved aside (:func:`bridges.recorder.move_aside`) once
    the log has opened, instead of being overwritten.

    Raises :class:`bridges.mcap_io.LogError` for a file that is not MCAP (one line, exit code 2 in the CLI).
    """
    from seasar.analysis.rerun_sink import make_blueprint

    t0 = time.perf_counter()
    reader = LogReader(path)
    settings = _m.settings_from_metadata(reader.metadata())
    topics = _m.view_topics(reader)
    uavs, usvs = fleet_ids(topics)
    bp = make_blueprint(uavs, usvs, settings.size_m)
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
    sink = sink_for(rec, settings)
    undecodable: dict[str, int] = {}
    n = 0
    last_ns = 0
    wanted = [t for t in topics if keys.stream_of(t) is not keys.Stream.SYNC]
    for key, msg, t_ns in _m.decoded(_m.time_ordered(reader, wanted), undecodable):
        sink.on_message(key, msg, t_ns)
        n += 1
        last_ns = t_ns
    rep = reader.report
    sink.log_text(rep.describe(), level="INFO" if rep.intact else "WARN", stamp_ns=last_ns)
    sink.close()
    close_recording(rec)
    out = str(save) if save is not None else str(connect_url)
    return ReplayResult(str(path), out, n, sum(undecodable.values()), rep, time.perf_counter() - t0)


LAVAPIPE_ICD = "/usr/share/vulkan/icd.d/lvp_icd.x86_64.json"  # Debian's mesa-vulkan-drivers


def screenshot(
    path: str | os.PathLike,
    png: str | os.PathLike,
    *,
    window_size: str = "1600x1000",
    settle_s: float = 8.0,
    timeout_s: float = 120.0,
) -> ReplayResult:
    """Replay ``path`` into a headless viewer and save a screenshot of the whole window to ``png``.

    Needs a Vulkan adapter: a GPU, or Mesa's lavapipe software rasterizer (Debian ``mesa-vulkan-drivers``;
    its ICD is selected when ``VK_ICD_FILENAMES`` is unset). The viewer's GL backend does not start on
    llvmpipe. The viewer is bound to 127.0.0.1 and stopped afterwards. Raises :class:`ViewerError`.
    """
    import tempfile

    from rerun.experimental import ViewerClient

    port = _free_port()
    env = dict(os.environ)
    args = [rerun_executable(), "--bind", BIND, "--port", str(port), "--headless", "--hide-welcome-screen",
            "--window-size", window_size, "--memory-limit", "50%"]  # fmt: skip
    if "VK_ICD_FILENAMES" not in env and Path(LAVAPIPE_ICD).exists():
        env["VK_ICD_FILENAMES"] = LAVAPIPE_ICD
        args += ["--renderer", "vulkan"]
    runtime = tempfile.mkdtemp(prefix="seasar-rerun-")
    env.setdefault("XDG_RUNTIME_DIR", runtime)
    out = Path(png).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.exists():
        out.unlink()
    log = Path(runtime) / "viewer.log"
    with open(log, "wb") as lf:
        # Own process group: the ``rerun`` entry point runs the viewer binary as a child, and both must go.
        proc = subprocess.Popen(
            args, stdin=subprocess.DEVNULL, stdout=lf, stderr=lf, env=env, start_new_session=True
        )
    try:
        url = f"rerun+http://{BIND}:{port}/proxy"
        t_start = time.monotonic()
        while True:
            if proc.poll() is not None:
                raise ViewerError(f"the headless viewer exited ({proc.returncode}); see {log}")
            try:
                with socket.create_connection((BIND, port), timeout=0.2):
                    break
            except OSError:
                if time.monotonic() > t_start + 30:
                    raise ViewerError(f"the headless viewer did not listen within 30 s; see {log}") from None
                time.sleep(0.1)
        result = replay(path, connect_url=url)
        time.sleep(settle_s)  # let the viewer ingest and lay out (software rendering is slow)
        t_end = time.monotonic() + timeout_s
        last = ""
        while not out.exists():
            if time.monotonic() > t_end:
                raise ViewerError(f"no screenshot within {timeout_s:.0f} s ({last}); viewer log: {log}")
            try:  # each request waits up to 15 s for the viewer; a busy software renderer can miss that
                ViewerClient.connect(url).save_screenshot(str(out))
            except Exception as e:  # the client raises its own error types (timeouts, connection)
                last = str(e).splitlines()[0] if str(e) else type(e).__name__
            for _ in range(50):
                if out.exists():
                    break
                time.sleep(0.2)
        time.sleep(0.5)  # the file is written in one go; give it a moment to be complete
        result.output = str(out)
        return result
    finally:
        import signal

        for sig, wait_s in ((signal.SIGTERM, 10), (signal.SIGKILL, 5)):
            try:
                os.killpg(proc.pid, sig)
                proc.wait(wait_s)
                break
            except (ProcessLookupError, subprocess.TimeoutExpired):
                continue


class LiveView:
    """Live Rerun view of a running mission: subscribes to ``sar/**`` and feeds a :class:`RerunSink`.

    ``session`` a Zenoh session from ``bridges.zenoh.config.open_session``; ``uav_ids``/``usv_ids`` the
    fleet (for the blueprint); ``detect_p``/``false_p`` the UAV camera's and ``usv_detect_p``/``usv_false_p``
    the USV sensor's d and f (scenario ``camera`` and ``usv_sensor``); ``connect_url`` a viewer (default: spawn one on 127.0.0.1) or ``save`` an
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
    ) -> None:
        from seasar.analysis.rerun_sink import make_blueprint

        self.session = session
        bp = make_blueprint(uav_ids, usv_ids, size_m)
        if save is None and connect_url is None:
            connect_url = start_viewer()
        self.rec = open_recording(save=save, connect_url=connect_url, blueprint=bp)
        settings = _m.LogSettings(
            detect_p=detect_p,
            false_p=false_p,
            size_m=size_m,
            usv_detect_p=usv_detect_p,
            usv_false_p=usv_false_p,
        )
        self.sink = sink_for(self.rec, settings, flush_every_s=flush_every_s)
        self._q: queue.Queue = queue.Queue(maxsize=100_000)
        self._sub: Any = None
        self._thread = threading.Thread(target=self._drain, name="rerun-live", daemon=True)
        self.dropped = 0
        self.undecodable = 0

    def on_sample(self, key: str, payload: bytes) -> None:
        """Zenoh callback (any thread): enqueue the raw payload of a drawn stream; the live thread decodes."""
        if not is_drawn(key):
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
