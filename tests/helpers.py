"""Helpers several test modules share."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MAVPROXY = shutil.which("mavproxy.py", path=str(Path(sys.executable).parent))
"""MAVProxy's script (installed by the [dev] extra), or None."""


def run_mavproxy(master: str, modules: str, script: list[tuple[float, str]], cwd: Path) -> str:
    """Run MAVProxy on ``master`` with ``modules``, typing each ``(delay_s, line)`` of ``script`` after its
    delay (the script should end with ``exit``); return everything it printed."""
    proc = subprocess.Popen(
        [sys.executable, MAVPROXY, f"--master={master}", "--nodtr", f"--default-modules={modules}",
         f"--state-basedir={cwd}"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=cwd,
    )  # fmt: skip
    try:
        for delay, line in script:
            time.sleep(delay)
            proc.stdin.write(line + "\n")
            proc.stdin.flush()
        out, _ = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
    return out


def seasar_process(
    *args: str, cwd: Path | None = None, timeout_s: float = 120
) -> subprocess.CompletedProcess:
    """``python -m seasar ARGS`` in a fresh process (this checkout first on the path); output captured."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    return subprocess.run(
        [sys.executable, "-m", "seasar", *args],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        cwd=cwd,
        env=env,
    )
