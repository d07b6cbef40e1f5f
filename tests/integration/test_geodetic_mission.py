"""A SAR case on the earth flown in the SITL: its MCAP log times are the case's UTC (the first one is its
search start), the payloads and every reader of the log keep simulated time, the autopilots' latitudes and
longitudes are the tangent-plane frame's, and the summary speaks in degrees, minutes and NM."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from mcap.reader import make_reader

from seasar.bridges.mcap_io import LogReader
from seasar.sitl.geo import geodesic_m
from seasar.sitl.scenario import load_scenario
from tests.helpers import seasar_process

pytestmark = pytest.mark.timeout(300)

START_NS = 1717214400 * 10**9  # 2024-06-01T04:00:00Z
CASE = """\
name = "geo-mission"
seed = 3

[fleet]
uavs = 2
usvs = 1

[sar]
datum = { lat_deg = 35.9512, lon_deg = 120.8423 }
probable_error_nm = 1.0
distress_utc = "2024-06-01T00:00:00Z"
search_start_utc = "2024-06-01T04:00:00Z"
survivors = 3
particles = 2000
wind = { north_kn = 10.0, east_kn = 5.0 }
current = { north_kn = 0.3, east_kn = -0.2 }
"""


def test_a_case_on_the_earth_logs_in_its_utc(tmp_path: Path) -> None:
    scen = tmp_path / "case.toml"
    scen.write_text(CASE, encoding="utf-8")
    log = tmp_path / "run.mcap"
    flags = "--lockstep --duration-s 120 --agents inproc --base-port 0".split()
    r = seasar_process("sitl", "--scenario", str(scen), *flags, "--log", str(log), timeout_s=240)
    assert r.returncode == 0, r.stderr
    # the file as any MCAP reader sees it (Foxglove's timeline): UTC from the search start on
    with open(log, "rb") as f:
        raw = make_reader(f)
        times = [m.log_time for _, _, m in raw.iter_messages()]
        run = next(m for m in raw.iter_metadata() if m.name == "seasar.run").metadata
    assert min(times) == START_NS and max(times) <= START_NS + 121 * 10**9
    assert run["epoch_utc_ns"] == str(START_NS) and run["search_start_utc"] == "2024-06-01T04:00:00Z"
    # this project's reader takes the epoch off: simulated time, as the payloads' stamps
    reader = LogReader(log)
    assert reader.epoch_utc_ns == START_NS
    msgs = list(reader.messages())
    assert msgs[0].log_time_ns == 0 and all(0 <= m.log_time_ns <= 121 * 10**9 for m in msgs)
    # the telemetry's lat/lon is the tangent-plane frame's position (GLOBAL_POSITION_INT, 1e-7 deg)
    sc = load_scenario(str(scen))
    tele = [m.decode() for m in msgs if m.topic == "sar/uav/1/telemetry"][-1]
    lat, lon = sc.frame.geodetic(tele.north_m, tele.east_m)
    assert sc.geodesy == "enu" and geodesic_m(lat, lon, tele.lat_deg, tele.lon_deg) < 0.05
    # the summary in SAR terms: UTC, degrees and decimal minutes, NM beside km
    out = r.stdout
    assert "utc        2024-06-01T04:00:00Z .. 2024-06-01T04:01:" in out, out
    assert re.search(r"datum      35°57\.072'N 120°50\.538'E, probable error 1\.0 NM \(1\.9 km\)", out), out
    side = sc.area.grid.size_m  # laid over the cloud of the default search period
    cells = sc.area.grid.n_cells
    first = f"  area     {side / 1000:.1f} km square over the predicted cloud of the 1 h search, {cells} x {cells}"
    assert first + " cells of 100 m\n" in out, out  # the run's first lines say which area it flies
    assert side % 100.0 == 0.0 and sc.area.name.startswith("over the predicted cloud of the 1 h search")
    assert re.search(
        rf"area       {side / 1852:.1f} NM \({side / 1000:.1f} km\) square centred at "
        r"\d\d°\d\d\.\d{3}'N \d{3}°\d\d\.\d{3}'E",
        out,
    ), out
    targets = re.findall(
        r"target \d +at \d\d°\d\d\.\d{3}'N \d{3}°\d\d\.\d{3}'E, \d+\.\d NM \(\d+\.\d km\) from", out
    )
    assert len(targets) == 3, out
    m = seasar_process("metrics", str(log), "--json", timeout_s=120)
    assert m.returncode == 0, m.stderr
    geo = json.loads(m.stdout)["geo"]
    assert geo["epoch_utc"] == "2024-06-01T04:00:00Z" and geo["geodesy"] == "enu"
    assert geo["origin_deg"] == [sc.area.origin_lat_deg, sc.area.origin_lon_deg]
    # and the replay, with its UTC timeline beside sim_time
    rrd = tmp_path / "run.rrd"
    rp = seasar_process("replay", str(log), "--save", str(rrd), timeout_s=120)
    assert rp.returncode == 0 and rrd.stat().st_size > 0, rp.stderr
