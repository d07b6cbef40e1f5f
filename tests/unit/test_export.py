"""``seasar export``: a scripted SAR log (1 UAV, 1 USV, two minutes) written out in every format and read
back by third-party readers (json, shapely, xml.etree, pymavlink's mavwp), positions checked against a
geodetic conversion that is not the code under test; and every bad input is one line, exit 2, no file.

The log (times in s from the search start): a case with its datum 1200 m N, 800 m E of the origin (35.90 N,
120.70 E); UAV 1 takes off at (500, 500) and flies east at 150 m; USV 101 sails north; UAV 1 publishes
looks of a 3 x 3 block of cells every 20 s; USV 101 plans a route of three cells at 30 s and clears it at
90 s (an empty plan), confirms a target at 100 s.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import shapely.geometry

from seasar.analysis import export
from seasar.bridges.recorder import McapRecorder, RunInfo
from seasar.bridges.zenoh import codecs, keys
from seasar.cli import main
from seasar.sitl import geo
from tests.helpers import raft_east_case
from tests.unit.mini_mission import write_mission

pytestmark = pytest.mark.timeout(120)

S = 1_000_000_000
ORIGIN = (35.90, 120.70)
DATUM_M = (1200.0, 800.0)
SCENARIO_TOML = f"""name = "mini-sar"
seed = 5
[area]
origin_lat_deg = {ORIGIN[0]}
origin_lon_deg = {ORIGIN[1]}
grid = {{ size_m = 4000.0, cell_m = 100.0 }}
[fleet]
uavs = 1
usvs = 1
[time]
duration_s = 120.0
[sar]
datum_north_m = {DATUM_M[0]}
datum_east_m = {DATUM_M[1]}
datum_radius_m = 300.0
distress_age_s = 1800.0
survivors = 2
particles = 500
wind = {{ north_m_s = 3.0, east_m_s = 3.0 }}
current = {{ north_m_s = 0.3, east_m_s = 0.3 }}
"""
PLAN_CELLS = ((1250.0, 850.0), (1350.0, 950.0), (1450.0, 1050.0))
KML = {"k": "http://www.opengis.net/kml/2.2"}
GPX = {"g": "http://www.topografix.com/GPX/1/1"}


def _state(t: int, sysid: int, north: float, east: float, alt: float) -> codecs.VehicleState:
    lat, lon = geo.geodetic_from_ned(north, east, *ORIGIN)
    return codecs.VehicleState(
        t * S, sysid, north, east, -alt, round(lat, 7), round(lon, 7), alt, battery_wh=90.0
    )


def uav_position(t: int) -> tuple[float, float, float]:
    """UAV 1: on the water until 5 s, climbing to 150 m by 10 s, then east at 10 m/s."""
    alt = 0.0 if t < 5 else min(150.0, 30.0 * (t - 5))
    return 500.0, 500.0 + 10.0 * max(0, t - 10), alt


def sar_messages() -> list[tuple[str, object]]:
    out: list[tuple[str, object]] = []
    for t in range(0, 121):
        ts = t * S
        out.append((keys.clock(), codecs.Clock(ts, ("uav/1", "usv/101"))))
        n, e, alt = uav_position(t)
        out.append((keys.telemetry("uav", 1), _state(t, 1, n, e, alt)))
        out.append((keys.telemetry("usv", 101), _state(t, 101, 300.0 + 2.0 * t, 1500.0, 0.0)))
        if t % 20 == 10:
            r0, c0 = 17, 12 + t // 20
            cells = tuple((r0 + dr, c0 + dc) for dr in range(3) for dc in range(3))
            look = codecs.Look(1, ts, cells, tuple(False for _ in cells))
            out.append((keys.looks(1), codecs.Looks(ts, 1, (look,))))
        if t == 30:
            out.append((keys.plan(101), codecs.UsvPlan(ts, 101, PLAN_CELLS)))
        if t == 90:
            out.append((keys.plan(101), codecs.UsvPlan(ts, 101, ())))
        if t == 100:
            out.append((keys.target(101), codecs.ConfirmedTarget(ts, 101, 1250.0, 850.0, 12, 8)))
    return out


def write_sar_log(path: Path, epoch: str | None = None) -> Path:
    extra = {"duration_s": "120"} | ({"search_start_utc": epoch} if epoch else {})
    info = RunInfo(
        scenario="mini-sar",
        seed=5,
        policies={"search": "scripted", "planner": "greedy"},
        scenario_toml=SCENARIO_TOML,
        extra=extra,
    )
    with McapRecorder(path, info, flush_interval_s=None) as rec:
        for key, msg in sar_messages():
            assert rec.write_message(key, msg), key
    return path


def independent_geodetic(north_m: float, east_m: float, lat0: float, lon0: float) -> tuple[float, float]:
    """pymap3d's NED -> geodetic where it is installed, else a sphere of the mean earth radius (good to
    0.3 % of the offset: under 10 m over the few km of these cases)."""
    try:
        import pymap3d
    except ImportError:
        r = 6_371_008.8
        lat = lat0 + math.degrees(north_m / r)
        return lat, lon0 + math.degrees(east_m / (r * math.cos(math.radians(lat0))))
    lat, lon, _ = pymap3d.ned2geodetic(north_m, east_m, 0.0, lat0, lon0, 0.0)
    return float(lat), float(lon)


def metres_between(a: tuple[float, float], b: tuple[float, float]) -> float:
    """Haversine distance of two (lat, lon) points [m]."""
    p1, p2 = math.radians(a[0]), math.radians(b[0])
    dp, dl = p2 - p1, math.radians(b[1] - a[1])
    h = math.sin(dp / 2) ** 2 + math.cos(p1) * math.cos(p2) * math.sin(dl / 2) ** 2
    return 2 * 6_371_008.8 * math.asin(math.sqrt(h))


@pytest.fixture(scope="module")
def sar_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_sar_log(tmp_path_factory.mktemp("sar") / "sar.mcap")


@pytest.fixture(scope="module")
def case(sar_log: Path) -> export.CasePlan:
    return export.read_case(sar_log)


def _export(tmp_path: Path, log: Path, fmt: str, name: str, *extra: str) -> Path:
    out = tmp_path / name
    assert main(["export", str(log), "--format", fmt, "--out", str(out), *extra]) == 0
    return out


# -- GeoJSON -------------------------------------------------------------------------------------------


def test_geojson_is_one_feature_collection_of_the_six_kinds(sar_log: Path, tmp_path: Path) -> None:
    fc = json.loads(_export(tmp_path, sar_log, "geojson", "case.geojson").read_text())
    assert fc["type"] == "FeatureCollection" and fc["seasar"]["times"] == "search start"
    kinds = [f["properties"]["kind"] for f in fc["features"]]
    assert set(kinds) == {"datum", "drift", "poc", "area", "track", "find"}
    assert kinds.count("datum") == kinds.count("drift") == kinds.count("area") == kinds.count("find") == 1
    for f in fc["features"]:
        geom = shapely.geometry.shape(f["geometry"])
        assert geom.is_valid, f["properties"]
        for lon, lat in np.asarray(geom.exterior.coords if geom.geom_type == "Polygon" else geom.coords):
            assert 120.6 < lon < 120.8 and 35.8 < lat < 36.0  # [lon, lat] order
            assert round(lon, 7) == lon and round(lat, 7) == lat  # 7 decimals
    by_kind = {f["properties"]["kind"]: f for f in fc["features"]}
    # RFC 7946: exterior rings counter-clockwise
    assert shapely.geometry.shape(by_kind["area"]["geometry"]).exterior.is_ccw
    assert shapely.geometry.shape(by_kind["poc"]["geometry"]).exterior.is_ccw


def test_the_datum_lands_where_an_independent_conversion_puts_it(sar_log: Path, tmp_path: Path) -> None:
    fc = json.loads(_export(tmp_path, sar_log, "geojson", "case.geojson").read_text())
    (datum,) = [f for f in fc["features"] if f["properties"]["kind"] == "datum"]
    lon, lat = datum["geometry"]["coordinates"]
    assert metres_between((lat, lon), independent_geodetic(*DATUM_M, *ORIGIN)) < 50.0
    assert datum["properties"]["utc"] == "-PT1800S"  # the distress, half an hour before the search


def test_the_drift_line_has_a_time_per_vertex_and_moves_downwind(sar_log: Path, tmp_path: Path) -> None:
    fc = json.loads(_export(tmp_path, sar_log, "geojson", "case.geojson").read_text())
    (drift,) = [f for f in fc["features"] if f["properties"]["kind"] == "drift"]
    coords, utc = drift["geometry"]["coordinates"], drift["properties"]["utc"]
    assert len(coords) == len(utc) >= 3 and utc[:2] == ["-PT1800S", "PT0S"] and utc[-1] == "PT120S"
    (lon0, lat0), (lon1, lat1) = coords[0], coords[-1]
    assert lat1 > lat0 and lon1 > lon0  # wind and current to the north-east carry the cloud that way


def test_a_track_starts_at_the_first_telemetry(sar_log: Path, tmp_path: Path) -> None:
    fc = json.loads(_export(tmp_path, sar_log, "geojson", "case.geojson").read_text())
    tracks = {f["properties"]["vehicle"]: f for f in fc["features"] if f["properties"]["kind"] == "track"}
    assert set(tracks) == {"uav/1", "usv/101"}
    first = _state(0, 1, *uav_position(0))
    assert tracks["uav/1"]["geometry"]["coordinates"][0] == [first.lon_deg, first.lat_deg]
    assert len(tracks["uav/1"]["geometry"]["coordinates"]) == len(tracks["uav/1"]["properties"]["utc"]) == 121


def test_poc_cells_carry_the_drift_maps_probability(case: export.CasePlan) -> None:
    p = np.array([c.probability for c in case.poc])
    assert case.poc_measure == "poc" and len(p) > 10
    assert (p > 0).all() and (np.diff(p) <= 0).all()  # most probable first
    assert 0.5 < case.poc_total <= 1.0 + 1e-6  # 1 less what drifted out of the area
    assert export.POC_KEPT * case.poc_total <= p.sum() <= case.poc_total + 1e-9
    looked = {(17 + dr, 12 + k + dc) for k in range(6) for dr in range(3) for dc in range(3)}
    assert not looked & {(c.row, c.col) for c in case.poc[:3]}  # negative looks lowered their POC


def test_utc_times_where_the_log_carries_the_case_epoch(tmp_path: Path) -> None:
    log = write_sar_log(tmp_path / "utc.mcap", epoch="2024-09-14T06:00:00Z")
    fc = json.loads(_export(tmp_path, log, "geojson", "case.geojson").read_text())
    assert fc["seasar"]["times"] == "UTC" and fc["seasar"]["search_start_utc"] == "2024-09-14T06:00:00Z"
    by_kind = {f["properties"]["kind"]: f for f in fc["features"]}
    assert by_kind["datum"]["properties"]["utc"] == "2024-09-14T05:30:00Z"
    assert by_kind["find"]["properties"]["utc"] == "2024-09-14T06:01:40Z"
    assert by_kind["drift"]["properties"]["utc"][-1] == "2024-09-14T06:02:00Z"
    root = ET.parse(_export(tmp_path, log, "gpx", "case.gpx")).getroot()
    times = [e.text for e in root.findall("g:trk/g:trkseg/g:trkpt/g:time", GPX)]
    assert times[0] == "2024-09-14T06:00:00Z" and len(times) == 2 * 121 + len(export.read_case(log).drift)


# -- KML and GPX ----------------------------------------------------------------------------------------


def test_kml_parses_with_a_placemark_per_feature(
    sar_log: Path, case: export.CasePlan, tmp_path: Path
) -> None:
    root = ET.parse(_export(tmp_path, sar_log, "kml", "case.kml")).getroot()
    assert root.tag == f"{{{KML['k']}}}kml"
    folders = {f.findtext("k:name", namespaces=KML): f for f in root.findall("k:Document/k:Folder", KML)}
    assert set(folders) == {"Case", "POC", "Tracks", "Finds"}
    assert len(folders["Case"].findall("k:Placemark", KML)) == 3  # datum, drift, area
    assert len(folders["POC"].findall("k:Placemark/k:Polygon", KML)) == len(case.poc)
    assert len(folders["Tracks"].findall("k:Placemark/k:LineString", KML)) == 2
    assert len(folders["Finds"].findall("k:Placemark/k:Point", KML)) == 1
    datum = folders["Case"].find("k:Placemark/k:Point/k:coordinates", KML).text
    lon, lat, _ = (float(v) for v in datum.split(","))
    assert metres_between((lat, lon), independent_geodetic(*DATUM_M, *ORIGIN)) < 50.0


def test_gpx_parses_with_a_track_per_vehicle(sar_log: Path, case: export.CasePlan, tmp_path: Path) -> None:
    root = ET.parse(_export(tmp_path, sar_log, "gpx", "case.gpx")).getroot()
    assert root.tag == f"{{{GPX['g']}}}gpx" and root.get("version") == "1.1"
    trks = {t.findtext("g:name", namespaces=GPX): t for t in root.findall("g:trk", GPX)}
    assert set(trks) == {"uav/1", "usv/101", "drift (predicted cloud centroid)"}
    assert len(trks["uav/1"].findall("g:trkseg/g:trkpt", GPX)) == 121
    assert len(root.findall("g:wpt", GPX)) == 2  # the datum and the find
    first = trks["usv/101"].find("g:trkseg/g:trkpt", GPX)
    assert first.findtext("g:desc", namespaces=GPX) == "t = PT0S from the search start"
    assert root.find("g:trk/g:trkseg/g:trkpt/g:time", GPX) is None  # no UTC epoch: no times in UTC


# -- mission files -----------------------------------------------------------------------------------


def test_wpl_is_qgc_wpl_110_line_by_line(sar_log: Path, tmp_path: Path) -> None:
    from pymavlink import mavwp

    _export(tmp_path, sar_log, "wpl", "m.waypoints")
    files = sorted(p.name for p in tmp_path.iterdir())
    assert files == ["m-uav1.waypoints", "m-usv101.waypoints"]
    for name in files:
        lines = (tmp_path / name).read_text().splitlines()
        assert lines[0] == "QGC WPL 110"
        rows = [ln.split("\t") for ln in lines[1:]]
        assert all(len(r) == 12 for r in rows)
        assert [int(r[0]) for r in rows] == list(range(len(rows)))
        assert [int(r[1]) for r in rows] == [1] + [0] * (len(rows) - 1)  # home is the current item
        loader = mavwp.MAVWPLoader()
        assert loader.load(str(tmp_path / name)) == len(rows)
    usv = [ln.split("\t") for ln in (tmp_path / "m-usv101.waypoints").read_text().splitlines()[1:]]
    # the USV's latest route that held cells (the empty plan at 90 s clears nothing it flew)
    assert len(usv) == 1 + len(PLAN_CELLS) and {r[3] for r in usv[1:]} == {"16"}
    for row, (n, e) in zip(usv[1:], PLAN_CELLS, strict=True):
        assert metres_between((float(row[8]), float(row[9])), independent_geodetic(n, e, *ORIGIN)) < 50.0
    uav = [ln.split("\t") for ln in (tmp_path / "m-uav1.waypoints").read_text().splitlines()[1:]]
    assert uav[1][3] == "22" and float(uav[1][10]) == 150.0  # a take-off to the search altitude
    assert all(float(r[10]) == 150.0 for r in uav[2:])  # then the flown line at 150 m, simplified
    assert len(uav) < 10


def test_qgc_plan_has_the_documented_keys(sar_log: Path, tmp_path: Path) -> None:
    out = _export(tmp_path, sar_log, "qgc", "uav.plan", "--vehicle", "uav/1")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["uav.plan"]  # one vehicle: FILE itself
    plan = json.loads(out.read_text())
    assert plan["fileType"] == "Plan" and plan["version"] == 1 and plan["groundStation"]
    assert plan["geoFence"] == {"circles": [], "polygons": [], "version": 2}
    assert plan["rallyPoints"] == {"points": [], "version": 2}
    m = plan["mission"]
    documented = "version firmwareType globalPlanAltitudeMode vehicleType cruiseSpeed hoverSpeed items"
    assert (
        {*documented.split(), "plannedHomePosition"} <= set(m)
        and m["version"] == 2
        and m["vehicleType"] == 2
        and m["firmwareType"] == 3
    )
    assert len(m["plannedHomePosition"]) == 3 and m["items"]
    for i, item in enumerate(m["items"], start=1):
        assert item["type"] == "SimpleItem" and item["doJumpId"] == i and item["autoContinue"] is True
        assert len(item["params"]) == 7 and item["frame"] == 3
        assert {"command", "AltitudeMode", "Altitude", "AMSLAltAboveTerrain"} <= set(item)
    assert m["items"][0]["command"] == 22


def test_the_search_action_plan_names_case_area_assignments(sar_log: Path, tmp_path: Path) -> None:
    text = _export(tmp_path, sar_log, "sap", "sap.md").read_text()
    for heading in (
        "# Search action plan: mini-sar",
        "## 1. Situation",
        "## 2. Search area",
        "## 3. Execution: assignments",
        "## 4. Expected results",
        "## 5. Finds",
    ):
        assert heading in text
    lat, lon = independent_geodetic(*DATUM_M, *ORIGIN)
    (line,) = [ln for ln in text.splitlines() if ln.startswith("| Datum |")]
    deg, minutes = line.split("| Datum | ")[1].split("'")[0].split("° ")
    assert abs(int(deg) + float(minutes) / 60 - lat) < 50 / 111_000
    assert "| A (SW) | 35° 54.000' N | 120° 42.000' E |" in text  # the origin, in degrees and minutes
    assert "| uav/1 |" in text and "| usv/101 |" in text and "300 m (0.16 NM)" in text
    assert "POS (expected, cumulative)" in text and "POD = POS / POC" in text
    assert "| 1 | usv/101 | T+00:01:40 |" in text


def test_a_paper_log_exports_its_fused_map(tmp_path: Path) -> None:
    log = tmp_path / "mini.mcap"
    write_mission(log)
    case = export.read_case(log)
    assert not case.is_sar and case.poc_measure == "p_target" and case.drift == []
    assert len(case.poc) == 19  # every cell looked at (coverage 0.19 of 100)
    fc = export.geojson(case)
    assert {f["properties"]["kind"] for f in fc["features"]} == {"area", "poc", "track", "find"}
    assert "static targets" in _export(tmp_path, log, "sap", "sap.md").read_text()


# -- pure parts ---------------------------------------------------------------------------------------


def test_simplify_keeps_the_corners() -> None:
    line = np.array([[0.0, x] for x in range(0, 101, 10)] + [[y, 100.0] for y in range(10, 101, 10)])
    line[3, 0] = 4.0  # a bump under the tolerance
    assert export.simplify(line, 5.0).tolist() == [0, 10, 20]
    assert 3 in export.simplify(line, 3.0).tolist()
    assert export.simplify(line[:2], 5.0).tolist() == [0, 1]


def test_the_run_clock_writes_utc_or_durations() -> None:
    rel = export.RunClock()
    assert (rel.iso(305.0), rel.iso(-7200.0), rel.label(3725.0), rel.label(-60.0)) == (
        "PT305S",
        "-PT7200S",
        "T+01:02:05",
        "T-00:01:00",
    )
    utc = export.RunClock(
        export.epoch_utc({"seasar.run": {"search_start_utc": "2024-09-14T08:00:00+02:00"}}, None)
    )
    assert utc.iso(60.0) == "2024-09-14T06:01:00Z" and utc.label(0.0) == "2024-09-14 06:00 UTC"
    assert utc.seconds(7 * S) == 7.0  # simulated stamps count from the search start
    assert utc.seconds(int(utc.epoch_utc.timestamp()) * S + 7 * S) == 7.0  # and so do stamps in Unix time
    with pytest.raises(export.ExportError, match="search_start_utc: not an ISO 8601 time"):
        export.epoch_utc({"seasar.run": {"search_start_utc": "at dawn"}}, None)


# -- bad input --------------------------------------------------------------------------------------


def _one_line(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0] and "error:" in err[0], err
    return err[0]


def test_bad_inputs_are_one_line_and_leave_no_file(
    sar_log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out" / "case.geojson"
    out.parent.mkdir()
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    assert "is not an MCAP file" in _one_line(
        capsys, ["export", str(junk), "--format", "geojson", "--out", str(out)]
    )
    empty = tmp_path / "empty.mcap"
    McapRecorder(empty, RunInfo(scenario="mini-sar", scenario_toml=SCENARIO_TOML)).close()
    line = _one_line(capsys, ["export", str(empty), "--format", "kml", "--out", str(out)])
    assert "no message of the mission" in line
    lost = tmp_path / "lost.mcap"  # a log that names no scenario it holds or ships: nowhere on the earth
    with McapRecorder(lost, RunInfo(scenario="nowhere"), flush_interval_s=None) as rec:
        rec.write_message(keys.telemetry("uav", 1), _state(0, 1, 0.0, 0.0, 0.0))
    line = _one_line(capsys, ["export", str(lost), "--format", "gpx", "--out", str(out)])
    assert "holds no scenario" in line
    grounded = tmp_path / "grounded.mcap"  # a UAV that never took off has no route to fly
    with McapRecorder(grounded, RunInfo(scenario_toml=SCENARIO_TOML), flush_interval_s=None) as rec:
        for t in range(3):
            rec.write_message(keys.telemetry("uav", 1), _state(t, 1, 10.0, 10.0, 0.0))
    line = _one_line(
        capsys, ["export", str(grounded), "--format", "qgc", "--out", str(out), "--vehicle", "uav/1"]
    )
    assert "--vehicle uav/1: no route to write" in line
    line = _one_line(capsys, ["export", str(tmp_path / "nope.mcap"), "--format", "kml", "--out", str(out)])
    assert "cannot read" in line
    line = _one_line(capsys, ["export", str(sar_log), "--format", "shapefile", "--out", str(out)])
    assert "--format: invalid choice: 'shapefile'" in line
    line = _one_line(
        capsys, ["export", str(sar_log), "--format", "gpx", "--out", str(tmp_path / "no" / "x.gpx")]
    )
    assert "--out" in line and "no such directory" in line
    line = _one_line(capsys, ["export", str(sar_log), "--format", "gpx", "--out", str(tmp_path)])
    assert "is a directory" in line
    line = _one_line(
        capsys, ["export", str(sar_log), "--format", "wpl", "--out", str(out), "--vehicle", "uav/9"]
    )
    assert "--vehicle uav/9: not in the log" in line and "uav/1, usv/101" in line
    assert list(out.parent.iterdir()) == []


def test_a_write_that_fails_leaves_no_partial_file(
    sar_log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "m-uav1.plan").write_text("the old one")
    real = export.os.replace
    calls = []

    def replace_once(src: object, dst: object) -> None:  # the second rename fails: a full disk, say
        calls.append(dst)
        if len(calls) == 2:
            raise OSError(28, "No space left on device")
        real(src, dst)

    monkeypatch.setattr(export.os, "replace", replace_once)
    line = _one_line(capsys, ["export", str(sar_log), "--format", "qgc", "--out", str(tmp_path / "m.plan")])
    assert "--out" in line and "No space left on device" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m-uav1.plan"]  # no temporary file left
    json.loads((tmp_path / "m-uav1.plan").read_text())  # whole: the new one, renamed before the failure


GEODETIC_TOML = raft_east_case("raft-east", seed=1, particles=500)


def test_a_case_on_the_earth_exports_its_own_datum_error_and_distress(tmp_path: Path) -> None:
    """A case given in degrees and UTC (no local datum keys): the export's datum is the given position, its
    probable error the given 1 NM, its distress 4 h before the search start."""
    log = tmp_path / "earth.mcap"
    info = RunInfo(scenario="raft-east", seed=1, policies={"search": "scripted"}, scenario_toml=GEODETIC_TOML,
                   extra={"duration_s": "120", "search_start_utc": "2024-06-01T04:00:00Z"})  # fmt: skip
    with McapRecorder(log, info, flush_interval_s=None) as rec:
        for t in range(0, 121, 10):
            assert rec.write_message(keys.clock(), codecs.Clock(t * S, ("uav/1", "usv/101")))
    fc = json.loads(_export(tmp_path, log, "geojson", "earth.geojson").read_text())
    (datum,) = [f for f in fc["features"] if f["properties"]["kind"] == "datum"]
    lon, lat = datum["geometry"]["coordinates"]
    assert metres_between((lat, lon), (35.9512, 120.8423)) < 1.0
    assert datum["properties"]["utc"] == "2024-06-01T00:00:00Z"
    sap = _export(tmp_path, log, "sap", "earth.md").read_text()
    assert "1852 m (1.00 NM)" in sap, sap[:2000]


def test_the_search_action_plan_gives_each_sensors_sweep_widths(tmp_path: Path) -> None:
    """Under ``[camera] detection = "sweep_width"`` the plan names each UAV's sensor and its sweep width per
    object class of the case at the search altitude (docs/assumptions.md's table at 150 m: EO 240 m for a
    deep-ballast raft, 60 m for a person in the water; IR 200 m and 100 m), EO and IR in turn."""
    toml = GEODETIC_TOML.replace(
        "survivors = 2\n",
        'survivors = 2\nobjects = [{ kind = "raft_deep_ballast", share = 1.0 }, { kind = "piw", share = 1.0 }]\n',
    ).replace("[fleet]\nuavs = 1", "[fleet]\nuavs = 2")
    toml += '[camera]\ndetection = "sweep_width"\nsensors = ["eo", "ir"]\n'
    log = tmp_path / "sweep.mcap"
    info = RunInfo(scenario="raft-east", seed=1, policies={"search": "scripted"}, scenario_toml=toml,
                   extra={"duration_s": "120", "search_start_utc": "2024-06-01T04:00:00Z"})  # fmt: skip
    with McapRecorder(log, info, flush_interval_s=None) as rec:
        for t in range(0, 121, 10):
            assert rec.write_message(keys.clock(), codecs.Clock(t * S, ("uav/1", "uav/2", "usv/101")))
            for uav in (1, 2):
                assert rec.write_message(
                    keys.telemetry("uav", uav), _state(t, uav, 500.0 * uav, 500.0, 150.0)
                )
    sap = _export(tmp_path, log, "sap", "sweep.md").read_text()
    (row1,) = [ln for ln in sap.splitlines() if ln.startswith("| uav/1 |")]
    (row2,) = [ln for ln in sap.splitlines() if ln.startswith("| uav/2 |")]
    assert "(EO: W 240 m raft_deep_ballast, 60 m piw)" in row1, row1
    assert "(IR: W 200 m raft_deep_ballast, 100 m piw)" in row2, row2
    assert "C = W / S per class" in sap
