"""Wall time and peak memory (all processes together) of whole SITL missions.

    .venv/bin/python bench/mission.py [--case paper|large|all] [--duration-s 9000]

``paper``: 5 UAVs + 3 USVs, one agent process per vehicle, three battery endurances (9000 s simulated).
``large``: 50 UAVs + 10 USVs with ``--agents inproc``. Both run as fast as possible in lockstep (the
simulator waits for the agents, so the mission is the one a slow machine would fly too); ``--paced`` runs
them in paced mode at no speed cap instead, where agents that cannot keep up fall behind their vehicles.
Memory is the largest sum of resident set sizes of the launcher and all its descendants, sampled every
0.2 s from /proc.
Targets on a 2-core machine: the paper mission under 2 minutes of wall time, the large fleet under 4 GiB.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _tree(pid: int) -> list[int]:
    kids: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        kids.setdefault(ppid, []).append(int(d.name))
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        todo.extend(kids.get(p, []))
    return out


def _rss_bytes(pids: list[int]) -> int:
    total = 0
    for p in pids:
        try:
            for line in Path(f"/proc/{p}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    total += int(line.split()[1]) * 1024
        except OSError:
            pass
    return total


def run_case(args: list[str]) -> tuple[float, int, str]:
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "seasar", "sitl", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)  # fmt: skip
    peak = 0
    while proc.poll() is None:
        peak = max(peak, _rss_bytes(_tree(proc.pid)))
        time.sleep(0.2)
    wall = time.perf_counter() - t0
    out = proc.stdout.read()
    if proc.returncode != 0:
        raise SystemExit(f"seasar sitl failed ({proc.returncode}):\n{out[-2000:]}")
    return wall, peak, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", choices=("paper", "large", "all"), default="all")
    ap.add_argument("--duration-s", type=float, default=9000.0, help="simulated seconds (paper case)")
    ap.add_argument("--large-duration-s", type=float, default=1800.0, help="simulated seconds (large case)")
    ap.add_argument("--paced", action="store_true", help="paced mode, no speed cap, instead of lockstep")
    a = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}")
    tmp = Path(tempfile.mkdtemp(prefix="seasar-bench-"))
    how, mode = (["--speedup", "0"], "paced, no cap") if a.paced else (["--lockstep"], "lockstep")
    how = [*how, "--base-port", "0"]
    cases = []
    if a.case in ("paper", "all"):
        cases.append((f"paper 5+3, agents proc, {mode}", [*how, "--duration-s", f"{a.duration_s:g}",
                                                          "--log", str(tmp / "paper.mcap")], a.duration_s))  # fmt: skip
    if a.case in ("large", "all"):
        cases.append((f"large 50+10, agents inproc, {mode}", ["--uavs", "50", "--usvs", "10", "--agents", "inproc",
                      *how, "--duration-s", f"{a.large_duration_s:g}", "--log", str(tmp / "large.mcap")],
                      a.large_duration_s))  # fmt: skip
    for name, args, sim_s in cases:
        wall, peak, out = run_case(args)
        summary = out[out.find("mission summary") :].strip().splitlines()
        print(f"{name}: {sim_s:g} s simulated in {wall:.1f} s wall ({sim_s / wall:.1f}x), "
              f"peak memory {peak / 2**30:.2f} GiB")  # fmt: skip
        for line in summary[1:]:
            print("   " + line.strip())


if __name__ == "__main__":
    main()
