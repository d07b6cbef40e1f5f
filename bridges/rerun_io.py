"""Rerun at the edge: the viewer process (spawned bound to 127.0.0.1, never all interfaces; headless for
screenshots) and recording streams (an .rrd file or a running viewer). What is drawn into a recording is
the application's (``seasar.analysis``); this module knows only how to open, feed and close one.

* :func:`start_viewer` spawns the native viewer **bound to 127.0.0.1** (``rerun --bind 127.0.0.1``; the
  SDK's ``spawn`` would bind all interfaces) and returns its gRPC URL.
* :func:`open_recording` / :func:`close_recording`: the same setup and teardown for every entry point
  (save or connect, blueprint sent; flush and disconnect).
* :func:`headless_viewer` / :func:`save_screenshot`: a viewer with no window, for pictures of a replay.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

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


LAVAPIPE_ICD = "/usr/share/vulkan/icd.d/lvp_icd.x86_64.json"  # Debian's mesa-vulkan-drivers


@contextlib.contextmanager
def headless_viewer(window_size: str = "1600x1000", listen_timeout_s: float = 30.0) -> Iterator[str]:
    """A headless viewer on 127.0.0.1 for the ``with`` block; yields its gRPC URL, stops it afterwards.

    Needs a Vulkan adapter: a GPU, or Mesa's lavapipe software rasterizer (Debian ``mesa-vulkan-drivers``;
    its ICD is selected when ``VK_ICD_FILENAMES`` is unset). The viewer's GL backend does not start on
    llvmpipe. Raises :class:`ViewerError` when it exits or does not listen in time.
    """
    port = _free_port()
    env = dict(os.environ)
    args = [rerun_executable(), "--bind", BIND, "--port", str(port), "--headless", "--hide-welcome-screen",
            "--window-size", window_size, "--memory-limit", "50%"]  # fmt: skip
    if "VK_ICD_FILENAMES" not in env and Path(LAVAPIPE_ICD).exists():
        env["VK_ICD_FILENAMES"] = LAVAPIPE_ICD
        args += ["--renderer", "vulkan"]
    runtime = tempfile.mkdtemp(prefix="seasar-rerun-")
    env.setdefault("XDG_RUNTIME_DIR", runtime)
    log = Path(runtime) / "viewer.log"
    with open(log, "wb") as lf:
        # Own process group: the ``rerun`` entry point runs the viewer binary as a child, and both must go.
        proc = subprocess.Popen(
            args, stdin=subprocess.DEVNULL, stdout=lf, stderr=lf, env=env, start_new_session=True
        )
    try:
        t_start = time.monotonic()
        while True:
            if proc.poll() is not None:
                raise ViewerError(f"the headless viewer exited ({proc.returncode}); see {log}")
            try:
                with socket.create_connection((BIND, port), timeout=0.2):
                    break
            except OSError:
                if time.monotonic() > t_start + listen_timeout_s:
                    raise ViewerError(
                        f"the headless viewer did not listen within {listen_timeout_s:.0f} s; see {log}"
                    ) from None
                time.sleep(0.1)
        yield f"rerun+http://{BIND}:{port}/proxy"
    finally:
        for sig, wait_s in ((signal.SIGTERM, 10), (signal.SIGKILL, 5)):
            try:
                os.killpg(proc.pid, sig)
                proc.wait(wait_s)
                break
            except (ProcessLookupError, subprocess.TimeoutExpired):
                continue


def save_screenshot(url: str, png: str | os.PathLike, timeout_s: float = 120.0) -> Path:
    """Ask the viewer at ``url`` for a screenshot of its whole window into ``png``, retrying until one is
    written or ``timeout_s`` passes (then :class:`ViewerError`). Returns the file's absolute path."""
    from rerun.experimental import ViewerClient

    out = Path(png).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.exists():
        out.unlink()
    t_end = time.monotonic() + timeout_s
    last = ""
    while not out.exists():
        if time.monotonic() > t_end:
            raise ViewerError(f"no screenshot within {timeout_s:.0f} s ({last})")
        try:  # each request waits up to 15 s for the viewer; a busy software renderer can miss that
            ViewerClient.connect(url).save_screenshot(str(out))
        except Exception as e:  # the client raises its own error types (timeouts, connection)
            last = str(e).splitlines()[0] if str(e) else type(e).__name__
        for _ in range(50):
            if out.exists():
                break
            time.sleep(0.2)
    time.sleep(0.5)  # the file is written in one go; give it a moment to be complete
    return out
