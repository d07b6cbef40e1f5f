"""A SAR case written by someone else, flown in the SITL: a planner off Valparaíso, Chile (southern and western
hemispheres, negative latitudes and longitudes) writes the case as docs/geodetic-cases.md and
docs/forcing.md tell a user to, with forecast files of their own conventions, unlike the bundled ones
(bench/make_forcing.py):

* the wind (NetCDF4): ``U10M``/``V10M``, found by their CF standard names ``eastward_wind``/``northward_wind``
  only, on ``(time, height, lat, lon)`` with a 10 m height level, latitudes south to north, longitudes
  -180..180, ``time`` in "hours since 2024-07-01 00:00:00", units ``m s**-1`` (ERA5's spelling);
* the current (NetCDF3, through scipy): ``ssu``/``ssv``, by their standard names
  ``eastward_sea_water_velocity``/``northward_sea_water_velocity`` only, no depth dimension, on dimensions
  named ``y``/``x`` (latitudes north to south, longitudes 0..360), ``time`` in "minutes since 2024-07-01
  06:00:00", units ``cm/s``, missing (NaN) over the coast as CMEMS fills land;
* the distress time in Chilean winter time (``-04:00``), the search start as a TOML date-time.

The fields are uniform in space, so the drift of the planners' cloud is analytic: the current's integral
(its northward part grows linearly in time, so a misread time axis shows) plus the mean Leeway of the
object class, worked out here from the published table (docs/assumptions.md, "Drift: SAR cases"), never
from the code under test. The forecast error is set to zero: the planners' forecast is the files.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from tests.helpers import seasar_process

xr = pytest.importorskip("xarray")
vincenty = pytest.importorskip("pymap3d.vincenty")

pytestmark = pytest.mark.timeout(600)

DATUM = (-33.0420, -71.9870)  # 30 km off Valparaíso
DISTRESS_LOCAL = "2024-07-01T04:45:00-04:00"  # 08:45 UTC
DISTRESS_S = 8 * 3600 + 45 * 60  # seconds after 2024-07-01T00:00Z
START_S = 10 * 3600 + 45 * 60  # the search start, 10:45 UTC
DURATION_S = 900.0
DAY0_NS = 1719792000 * 10**9  # 2024-07-01T00:00:00Z

WIND_EN = (6.0, 8.0)  # (east, north) m/s: 10 m/s towards bearing 36.87 (from the south-west)
CURRENT_EAST_CM_S = -12.0
CURRENT_NORTH_CM_S = (18.0, 1.5)  # at 06:00 UTC, and its growth per hour (the current file's first time)
COAST_LON = -71.65  # the current file's land (NaN) east of this

# LIFE-RAFT-DB-10 (life raft, deep ballast), OBJECTPROP.DAT as docs/assumptions.md lists it: downwind slope
# [% of U10] and offset [cm/s], then the right and the left crosswind branch's slope and offset.
DW_SLOPE, DW_OFFSET = 0.0352, -0.0250
CW_RIGHT, CW_LEFT = (0.0062, -0.0300), (-0.0045, -0.0020)
DW_STD = 0.0610  # m/s, the downwind regression error
JIBE_PER_HOUR = 0.04  # Allen 2005, OpenDrift's default


def write_wind(path: Path) -> None:
    lat = np.arange(-35.0, -31.0 + 1e-9, 0.25)  # south to north
    lon = np.arange(-74.0, -70.0 + 1e-9, 0.25)
    hours = np.arange(0.0, 25.0)  # 2024-07-01 00:00 .. 2024-07-02 00:00 UTC
    shape = (len(hours), 1, len(lat), len(lon))
    ds = xr.Dataset(
        {
            "U10M": (
                ("time", "height", "lat", "lon"),
                np.full(shape, WIND_EN[0], np.float32),
                {"standard_name": "eastward_wind", "units": "m s**-1"},
            ),
            "V10M": (
                ("time", "height", "lat", "lon"),
                np.full(shape, WIND_EN[1], np.float32),
                {"standard_name": "northward_wind", "units": "m s**-1"},
            ),
        },  # fmt: skip
        coords={
            "time": ("time", hours, {"units": "hours since 2024-07-01 00:00:00", "calendar": "standard"}),
            "height": ("height", [10.0], {"units": "m", "positive": "up", "axis": "Z"}),
            "lat": ("lat", lat, {"standard_name": "latitude", "units": "degrees_north"}),
            "lon": ("lon", lon, {"standard_name": "longitude", "units": "degrees_east"}),
        },
    )
    ds.to_netcdf(path, engine="h5netcdf")


def write_current(path: Path) -> None:
    lat = np.round(np.arange(-32.0, -34.0 - 1e-9, -0.05), 4)  # north to south
    lon = np.round(np.arange(286.0, 288.6 + 1e-9, 0.05), 4)  # 0..360: -74.0 .. -71.4
    minutes = np.arange(0.0, 12 * 60 + 1, 60.0)  # hourly, 06:00 .. 18:00 UTC
    shape = (len(minutes), len(lat), len(lon))
    land = np.broadcast_to(lon - 360.0 > COAST_LON, shape)
    north = CURRENT_NORTH_CM_S[0] + CURRENT_NORTH_CM_S[1] * minutes / 60.0
    v = np.where(land, np.nan, np.broadcast_to(north[:, None, None], shape))
    u = np.where(land, np.nan, CURRENT_EAST_CM_S)
    ds = xr.Dataset(
        {
            "ssu": (
                ("time", "y", "x"),
                u.astype(np.float32),
                {"standard_name": "eastward_sea_water_velocity", "units": "cm/s"},
            ),
            "ssv": (
                ("time", "y", "x"),
                v.astype(np.float32),
                {"standard_name": "northward_sea_water_velocity", "units": "cm/s"},
            ),
        },  # fmt: skip
        coords={
            "time": ("time", minutes, {"units": "minutes since 2024-07-01 06:00:00", "axis": "T"}),
            "y": ("y", lat, {"standard_name": "latitude", "units": "degrees_north"}),
            "x": ("x", lon, {"standard_name": "longitude", "units": "degrees_east"}),
        },
    )
    ds.to_netcdf(path, format="NETCDF3_64BIT", engine="scipy")


CASE = f"""\
# A deep-ballast life raft and its crew, adrift off Valparaíso after a fishing boat's mayday at 04:45 local
# time (UTC-4); the search starts at 10:45 UTC.
name = "raft-off-valparaiso"
seed = 11

[fleet]
uavs = 2
usvs = 1

[time]
duration_s = {DURATION_S}

[sar]
datum = {{ lat_deg = {DATUM[0]}, lon_deg = {DATUM[1]} }}
probable_error_nm = 0.5
distress_utc = "{DISTRESS_LOCAL}"
search_start_utc = 2024-07-01T10:45:00Z
survivors = 3
particles = 20000
objects = [{{ kind = "raft_deep_ballast", share = 1.0 }}]
forecast = {{ wind_dir_sd_deg = 0.0, wind_speed_sd_frac = 0.0, current_speed_sd_frac = 0.0, current_sd_kn = 0.0 }}

[sar.forcing]
wind = "met/era5-like-wind.nc"
current = "ocean/surface-current.nc"
"""


def write_case(folder: Path) -> Path:
    (folder / "met").mkdir()
    (folder / "ocean").mkdir()
    write_wind(folder / "met" / "era5-like-wind.nc")
    write_current(folder / "ocean" / "surface-current.nc")
    case = folder / "case.toml"
    case.write_text(CASE, encoding="utf-8")
    return case


# -- the expected drift, by hand -------------------------------------------------------------------------


def expected_drift_m(t_s: float) -> tuple[float, float]:
    """(north, east) metres of the cloud's centroid from the datum ``t_s`` seconds after the distress: the
    current's integral plus the mean Leeway of LIFE-RAFT-DB-10 in the uniform wind."""
    h0 = (DISTRESS_S - 6 * 3600) / 3600.0  # hours after the current file's 06:00 at the distress
    h1 = h0 + t_s / 3600.0
    a, b = CURRENT_NORTH_CM_S
    cur_n = (a * (h1 - h0) + 0.5 * b * (h1**2 - h0**2)) * 3600.0 / 100.0
    cur_e = CURRENT_EAST_CM_S / 100.0 * t_s
    u10 = math.hypot(*WIND_EN)
    down = np.array([WIND_EN[1], WIND_EN[0]]) / u10  # (north, east) unit, downwind
    cross = np.array([down[1], -down[0]])  # 90 degrees anticlockwise of downwind (positive crosswind)
    # downwind: slope * U10 + offset (the regression error has mean 0: its draw is cut at z < -11.5 only)
    dw = (DW_SLOPE * u10 + DW_OFFSET) * t_s
    # crosswind: each branch with chance 1/2; a jibe flips the slope's sign, keeps the offset, so the mean
    # slope decays as exp(-2 k t), k the jibe rate; the mean offset stays
    k = -math.log(1.0 - JIBE_PER_HOUR) / 3600.0
    mean_slope = 0.5 * (CW_RIGHT[0] + CW_LEFT[0])
    mean_offset = 0.5 * (CW_RIGHT[1] + CW_LEFT[1])
    cw = mean_slope * u10 * (1.0 - math.exp(-2.0 * k * t_s)) / (2.0 * k) + mean_offset * t_s
    n, e = cur_n + dw * down[0] + cw * cross[0], cur_e + dw * down[1] + cw * cross[1]
    return float(n), float(e)


# -- the run ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def flown(tmp_path_factory: pytest.TempPathFactory) -> dict:
    folder = tmp_path_factory.mktemp("valparaiso")
    case = write_case(folder)
    log = folder / "run.mcap"
    flags = f"--lockstep --agents inproc --duration-s {DURATION_S:g} --base-port 0".split()
    run = seasar_process("sitl", "--scenario", str(case), *flags, "--log", str(log), timeout_s=540)
    out = folder / "plan.geojson"
    export = seasar_process("export", str(log), "--format", "geojson", "--out", str(out), timeout_s=240)
    return {"run": run, "export": export, "log": log, "geojson": out}


def test_the_case_flies_in_its_utc(flown: dict) -> None:
    run = flown["run"]
    assert run.returncode == 0, run.stderr
    assert "Traceback" not in run.stderr
    out = run.stdout
    assert "utc        2024-07-01T10:45:00Z .. 2024-07-01T10:59:58Z" in out, out
    assert "datum      33°02.520'S 071°59.220'W, probable error 0.5 NM (0.9 km)" in out, out
    targets = [line for line in out.splitlines() if line.lstrip().startswith("target ")]
    assert len(targets) == 3 and all("'S " in t and "'W, " in t for t in targets), out
    start_ns = DAY0_NS + START_S * 10**9
    with open(flown["log"], "rb") as f:
        raw = make_reader(f)
        times = [m.log_time for _, _, m in raw.iter_messages()]
        meta = {m.name: m.metadata for m in raw.iter_metadata()}
    assert min(times) == start_ns and max(times) <= start_ns + int((DURATION_S + 1) * 1e9)
    assert max(times) >= start_ns + int((DURATION_S - 60) * 1e9)
    assert meta["seasar.run"]["search_start_utc"] == "2024-07-01T10:45:00Z"


def _features(flown: dict) -> dict[str, list[dict]]:
    exp = flown["export"]
    assert exp.returncode == 0, exp.stderr
    doc = json.loads(flown["geojson"].read_text(encoding="utf-8"))
    assert doc["type"] == "FeatureCollection"
    kinds: dict[str, list[dict]] = {}
    for f in doc["features"]:
        kinds.setdefault(f["properties"]["kind"], []).append(f)
    return kinds


def test_the_export_puts_the_datum_where_it_was_given(flown: dict) -> None:
    kinds = _features(flown)
    (datum,) = kinds["datum"]
    lon, lat = datum["geometry"]["coordinates"][:2]
    dist_m, _ = vincenty.vdist(DATUM[0], DATUM[1], lat, lon)
    assert float(dist_m) < 50.0, (lat, lon, float(dist_m))
    # and the rest of the plan in the same hemispheres, through the autopilots' GLOBAL_POSITION_INT: every
    # vehicle's track within 10 km of the datum (the cloud drifts 4 km; the area is 2.2 NM a side)
    tracks = kinds["track"]
    assert len(tracks) == 3
    for t in tracks:
        pts = np.asarray(t["geometry"]["coordinates"])[:, :2]
        d, _ = vincenty.vdist(np.full(len(pts), DATUM[0]), np.full(len(pts), DATUM[1]), pts[:, 1], pts[:, 0])
        assert len(pts) >= 2 and float(np.max(d)) < 10_000.0, t["properties"]


def test_the_drift_line_moves_with_the_files_current_and_the_leeway(flown: dict) -> None:
    (drift,) = _features(flown)["drift"]
    coords = drift["geometry"]["coordinates"]
    utc = drift["properties"]["utc"]
    assert len(coords) == len(utc) >= 3
    assert utc[0] == "2024-07-01T08:45:00Z" and utc[1] == "2024-07-01T10:45:00Z"
    assert utc[-1] == "2024-07-01T11:00:00Z"
    # the function above, once more with a pencil at 2 h 15 min (8100 s) from the distress: the current
    # north 18 + 1.5 h cm/s over h = 2.75 .. 5.0 (1458 + 470.8 m), east -0.12 m/s (-972 m); the downwind
    # 0.327 m/s (2648.7 m towards (0.8, 0.6)); the crosswind 62.9 - 129.6 = -66.7 m towards (0.6, -0.8)
    assert expected_drift_m(8100.0) == pytest.approx(
        (1928.8 + 2119.0 - 40.0, -972.0 + 1589.2 + 53.4), abs=1.0
    )
    # the tolerance: the centroid of the planners' 20,000 particles about a datum of sigma 786 m (0.5 NM
    # probable error over 1.1774), each with a downwind error of DW_STD (U10 / 20 + 1/2) = 61 mm/s (490 m in
    # 2 h 15 min), is off by sqrt(786^2 + 490^2) / sqrt(20,000) = 6.6 m per axis (1 sigma); five of those,
    # and 5 m for the tangent plane's meridian convergence over the 5 km between the area's origin and the
    # datum (0.03 degrees, 2 m in 4 km): 38 m. Measured: 2.3 m at worst. Leaving out the downwind offset
    # moves the 2 h 15 min vertex by 204 m, the crosswind offsets 128 m, a current file's time axis read an
    # hour off 122 m, the wind's components swapped 750 m.
    sigma = 0.5 * 1852.0 / math.sqrt(2.0 * math.log(2.0))
    spread = DW_STD * (math.hypot(*WIND_EN) / 20.0 + 0.5) * 8100.0
    tolerance_m = 5.0 * math.hypot(sigma, spread) / math.sqrt(20_000) + 5.0
    assert 35.0 < tolerance_m < 40.0
    t0 = DAY0_NS // 10**9
    worst = 0.0
    for (lon, lat), when in zip(coords, utc, strict=True):
        t_s = _unix_s(when) - (t0 + DISTRESS_S)
        n, e = expected_drift_m(t_s)
        az = math.degrees(math.atan2(e, n)) % 360.0
        dist = math.hypot(n, e)
        lat_x, lon_x = DATUM if dist == 0.0 else vincenty.vreckon(DATUM[0], DATUM[1], dist, az)
        off_m, _ = vincenty.vdist(float(lat_x), float(lon_x), lat, lon)
        worst = max(worst, float(off_m))
        assert float(off_m) < tolerance_m, (when, (lat, lon), (float(lat_x), float(lon_x)), float(off_m))
    # and it did move: 4 km north-north-east in the 2 h 15 min
    lon1, lat1 = coords[-1]
    moved, bearing = vincenty.vdist(DATUM[0], DATUM[1], lat1, lon1)
    assert 3900.0 < float(moved) < 4200.0 and 5.0 < float(bearing) < 15.0, (
        float(moved),
        float(bearing),
        worst,
    )


def _unix_s(iso: str) -> float:
    from datetime import datetime

    return datetime.fromisoformat(iso.replace("Z", "+00:00")).timestamp()
