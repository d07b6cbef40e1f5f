"""Recording throughput of the MCAP recorder: in process, and end to end over Zenoh on loopback.

Run by hand: ``.venv/bin/python bench/recorder_throughput.py [--messages N]``. Prints messages/s for
telemetry (small protobuf) and 100 x 100 probability maps (40 kB foxglove.Grid), bytes per message on
disk, and the sustained rate of ``bridges.recorder.record`` fed by one publisher through a hub session.
"""

from __future__ import annotations

import argparse
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from seasar.bridges.recorder import McapRecorder, record
from seasar.bridges.zenoh import bus, codecs, keys
from seasar.bridges.zenoh.config import free_loopback_endpoint, hub_settings, leaf_settings, open_session


def main(n: int) -> None:
    tmp = Path(tempfile.mkdtemp(prefix="seasar-bench-"))
    key = keys.telemetry("uav", 1)
    tele = [
        codecs.VehicleState(i * 10**8, 1, float(i), 0.0, -150.0, 35.9, 120.7, 150.0).encode()
        for i in range(n)
    ]
    t = time.perf_counter()
    with McapRecorder(tmp / "tele.mcap") as rec:
        for p in tele:
            rec.write(key, p)
    dt = time.perf_counter() - t
    size = (tmp / "tele.mcap").stat().st_size
    print(f"in process, telemetry:        {n / dt:8.0f} msg/s, {size / n:6.1f} B/msg on disk")

    rng = np.random.default_rng(0)
    grid = codecs.ProbMap(0, rng.integers(0, 5, (100, 100)), np.zeros((100, 100), int), 100.0).encode()
    m = max(1, n // 50)
    t = time.perf_counter()
    with McapRecorder(tmp / "map.mcap") as rec:
        for _ in range(m):
            rec.write(keys.probmap("uav", 1), grid)
    dt = time.perf_counter() - t
    size = (tmp / "map.mcap").stat().st_size
    print(
        f"in process, 100x100 probmap:  {m / dt:8.0f} msg/s, {size / m:6.0f} B/msg on disk ({len(grid)} B raw)"
    )

    ep = free_loopback_endpoint()
    stop, ready, out = threading.Event(), threading.Event(), {}
    with open_session(hub_settings(ep)) as s:
        th = threading.Thread(
            target=lambda: out.setdefault(
                "stats", record(tmp / "zenoh.mcap", stop, settings=leaf_settings(ep), ready=ready)
            )
        )
        th.start()
        ready.wait()
        pub = bus.Publisher(s, key)
        pub.wait_matching(10)
        t = time.perf_counter()
        for p in tele:
            pub.put_bytes(p)
        stop.set()
        th.join()
        dt = time.perf_counter() - t - 0.3  # record() waits 0.3 s of quiet before closing
    got = out["stats"].messages
    print(f"over Zenoh (hub -> recorder): {got / dt:8.0f} msg/s sustained, {got}/{n} recorded")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--messages", type=int, default=50_000)
    main(ap.parse_args().messages)
