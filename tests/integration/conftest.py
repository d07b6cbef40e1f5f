"""Launch ``seasar sitl`` as a real process on loopback and hand its vehicles' addresses to tests."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass

import pytest

CONN_RE = re.compile(r"^\s+(uav|usv)/(\d+)\s+sysid\s+(\d+)\s+(udpout:127\.0\.0\.1:\d+)")


@dataclass
class SitlProcess:
    proc: subprocess.Popen
    vehicles: dict[str, str]  # "uav/1" -> "udpout:127.0.0.1:PORT"
    lines: list[str]

    def stop(self, sig: int = signal.SIGINT, timeout_s: float = 10.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        return self.proc.returncode


def start_sitl(*args: str, timeout_s: float = 20.0) -> SitlProcess:
    """Start ``seasar sitl ARGS --base-port 0`` and wait until it has printed every connection string.

    Without ``--agents`` in ``args`` the fleet runs bare (``--agents none``): the test is the client."""
    extra = [] if "--agents" in args else ["--agents", "none", "--no-log"]
    cmd = [sys.executable, "-m", "seasar", "sitl", "--base-port", "0", *extra, *args]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    vehicles: dict[str, str] = {}
    lines: list[str] = []
    deadline = time.monotonic() + timeout_s
    expected = None
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        m = re.match(r"seasar sitl: (\d+) UAVs, (\d+) USVs", line)
        if m:
            expected = int(m.group(1)) + int(m.group(2))
        c = CONN_RE.match(line)
        if c:
            vehicles[f"{c.group(1)}/{c.group(2)}"] = c.group(4)
        if expected is not None and len(vehicles) == expected:
            return SitlProcess(proc, vehicles, lines)
    proc.kill()
    raise RuntimeError("seasar sitl did not start:\n" + "".join(lines))


@pytest.fixture
def sitl() -> Iterator:
    """Factory fixture: ``sitl("--uavs", "1", ...)``; every process started is stopped at teardown."""
    started: list[SitlProcess] = []

    def factory(*args: str) -> SitlProcess:
        s = start_sitl(*args)
        started.append(s)
        return s

    yield factory
    for s in started:
        s.stop(signal.SIGKILL if s.proc.poll() is None else signal.SIGINT)
