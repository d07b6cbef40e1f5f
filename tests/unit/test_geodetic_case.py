"""A SAR case on the earth (``[sar] datum = {lat_deg, lon_deg}``, UTC times, NM and knots): it loads, lays its
area over the predicted cloud, flies in the tangent-plane frame, and every malformed key is one line that
names it; the cases in local metres load as they did."""

from __future__ import annotations

import dataclasses
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from seasar.sitl.configlib import ConfigError, dumps_toml, from_dict
from seasar.sitl.geo import KN_M_S, NM_M, LocalFrame, geodesic_m
from seasar.sitl.sar import PLACEMENT_MAX_CELLS, draw_datum, predicted_clouds, search_times
from seasar.sitl.scenario import Scenario, load_scenario, save_scenario

CASE = """\
name = "geo-test"
seed = 3

[sar]
datum = { lat_deg = 35.9512, lon_deg = 120.8423 }
probable_error_nm = 1.0
distress_utc = "2024-06-01T00:00:00Z"
search_start_utc = "2024-06-01T04:00:00Z"
survivors = 3
particles = 2000
wind = { north_kn = 10.0, east_kn = 5.0 }
current = { north_kn = 0.3, east_m_s = -0.1 }
"""


def _write(tmp_path: Path, text: str, name: str = "case.toml") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def _edit(key: str, value: str | None, text: str = CASE) -> str:
    """``CASE`` with ``key`` in ``[sar]`` set to ``value`` (None: removed; a new key goes after ``[sar]``)."""
    lines = text.splitlines()
    at = [i for i, line in enumerate(lines) if line.split("=")[0].strip() == key]
    if at:
        if value is None:
            del lines[at[0]]
        else:
            lines[at[0]] = f"{key} = {value}"
    elif value is not None:
        lines.insert(lines.index("[sar]") + 1, f"{key} = {value}")
    return "\n".join(lines) + "\n"


def test_a_case_on_the_earth_loads(tmp_path: Path) -> None:
    sc = load_scenario(str(_write(tmp_path, CASE)))
    case = sc.sar
    assert case is not None and case.geodetic and sc.geodesy == "enu"
    assert case.probable_error_m == 1852.0 and case.datum_radius_m == 1852.0
    assert case.since_distress_s == 4 * 3600.0
    assert sc.epoch_utc_ns == 1717214400 * 10**9  # 2024-06-01T04:00:00Z
    assert case.wind.north_m_s == pytest.approx(10.0 * KN_M_S) and case.wind.east_m_s == pytest.approx(
        5 * KN_M_S
    )
    assert case.current.north_m_s == pytest.approx(0.3 * KN_M_S) and case.current.east_m_s == -0.1
    # the case flies in the scenario's frame: its datum has local coordinates there
    assert case.frame == sc.frame == LocalFrame(sc.area.origin_lat_deg, sc.area.origin_lon_deg, "enu")
    lat, lon = sc.frame.geodetic(*case.datum_m)
    assert geodesic_m(lat, lon, 35.9512, 120.8423) < 1e-6
    # the local-metre keys are not set, and the scenario reads back from its own TOML (the agents' copy)
    assert (case.datum_north_m, case.datum_east_m, case.distress_age_s) == (None, None, None)
    again = load_scenario(str(save_scenario(sc, tmp_path / "resolved.toml")))
    assert again == sc and again.area == sc.area
    assert from_dict(Scenario, tomllib.loads(dumps_toml(sc))) == sc  # what a log's reader rebuilds


def _held(sc: Scenario, cloud: np.ndarray) -> np.ndarray:
    """``[2]`` share of ``cloud``'s particles (the run's frame) inside the area, along north and east."""
    size = sc.area.grid.size_m
    return ((cloud >= 0.0) & (cloud <= size)).mean(0)


def test_the_area_is_laid_over_the_cloud_of_the_whole_search(tmp_path: Path) -> None:
    long = CASE + "[time]\nduration_s = 21600.0\n"
    sc = load_scenario(str(_write(tmp_path, long)))
    size, cell = sc.area.grid.size_m, sc.area.grid.cell_m
    times = search_times(sc.time.duration_s)
    assert times[0] == 0.0 and times[-1] == 21600.0 and len(times) == 25  # every quarter hour
    clouds = predicted_clouds(sc.sar, size, sc.seed, times)  # the same prediction, in the run's frame
    # at every time of the search the area holds the central 95 % of the cloud along each axis (a square
    # laid over the cloud at the search start loses its tail: the cloud moves ~1 km/h north-east)
    for t, cloud in zip(times, clouds, strict=True):
        assert (_held(sc, cloud) >= 0.95 - 0.01).all(), t
    start, end = clouds[0].mean(0), clouds[-1].mean(0)
    assert np.hypot(*(end - start)) > 3000.0  # the cloud moves over the six hours...
    mid = 0.5 * (start + end)
    assert np.abs(mid - size / 2).max() < 0.15 * size  # ...and the area is laid about its path
    # no side given: the side is the cloud's extent, in whole 100 m cells; more than the 1 NM probable
    # error's 95 % spread (2 x 1.96 sigma, sigma = 1852 m / 1.1774) and the drift together
    assert cell == 100.0 and size % cell == 0.0
    assert 2 * 1.96 * 1852.0 / 1.1774 + 3000.0 < size < 40_000.0
    assert sc.area.name.startswith("over the predicted cloud of the 6 h search")
    # an area the file gives is kept
    given = CASE + "[area]\norigin_lat_deg = 35.90\norigin_lon_deg = 120.80\n"
    sc2 = load_scenario(str(_write(tmp_path, given, "given.toml")))
    assert (sc2.area.origin_lat_deg, sc2.area.origin_lon_deg) == (35.90, 120.80)
    assert sc2.area.grid.size_m == 10_000.0
    # a side the file gives is kept and centred on the cloud's path; given cells are kept
    fixed = long + "[area]\ngrid = { size_m = 20000.0, cell_m = 200.0 }\n"
    sc3 = load_scenario(str(_write(tmp_path, fixed, "fixed.toml")))
    assert (sc3.area.grid.size_m, sc3.area.grid.cell_m) == (20000.0, 200.0)
    c3 = predicted_clouds(sc3.sar, 20000.0, sc3.seed, [0.0, 21600.0])
    assert np.abs(0.5 * (c3[0].mean(0) + c3[1].mean(0)) - 10_000.0).max() < 0.15 * 20_000.0
    cells = long + "[area]\ngrid = { cell_m = 250.0 }\n"
    sc4 = load_scenario(str(_write(tmp_path, cells, "cells.toml")))
    assert sc4.area.grid.cell_m == 250.0 and sc4.area.grid.size_m % 250.0 == 0.0
    assert abs(sc4.area.grid.size_m - size) <= 250.0
    # a smaller share of the cloud gives a smaller area
    tight = long + "[area]\ncover = 0.5\n"
    assert load_scenario(str(_write(tmp_path, tight, "tight.toml"))).area.grid.size_m < 0.8 * size


def test_a_wide_cloud_gets_coarser_cells_not_a_huge_grid(tmp_path: Path) -> None:
    wide = _edit("probable_error_nm", "6.0") + "[time]\nduration_s = 43200.0\n"
    sc = load_scenario(str(_write(tmp_path, wide)))
    grid = sc.area.grid
    assert grid.n_cells <= PLACEMENT_MAX_CELLS and grid.cell_m > 100.0 and grid.cell_m % 50.0 == 0.0
    # the cells are the smallest multiple of 50 m that fits: 50 m finer would need more than the cap
    assert grid.size_m / (grid.cell_m - 50.0) > PLACEMENT_MAX_CELLS
    assert grid.size_m > 4 * 6.0 * 1852.0 / 1.1774  # the 6 NM error's spread alone is ~38 km


def test_a_bad_cover_is_one_line(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"area.cover: must lie in \(0, 1\)"):
        load_scenario(str(_write(tmp_path, CASE + "[area]\ncover = 1.5\n")))


def test_a_datum_line_spreads_the_distress_along_the_track(tmp_path: Path) -> None:
    line = (
        "[\n"
        '  { lat_deg = 35.90, lon_deg = 120.80, utc = "2024-06-01T00:00:00Z" },\n'
        '  { lat_deg = 35.90, lon_deg = 120.90, utc = "2024-06-01T01:00:00Z" },\n'
        '  { lat_deg = 36.00, lon_deg = 120.90, utc = "2024-06-01T03:00:00+00:00" },\n'
        "]"
    )
    text = _edit("datum", None, _edit("datum_line", line))
    sc = load_scenario(str(_write(tmp_path, text)))
    case = sc.sar
    assert (
        case.datum is None
        and len(case.datum_line) == 3
        and case.datum_line_s.tolist() == [-14400, -10800, -3600]
    )
    pts = draw_datum(
        dataclasses.replace(case, datum_radius_m=1.0).in_frame(sc.frame), np.random.default_rng(0), 6000
    )
    fixes = case.datum_line_m
    # a third of the time on the first leg (east), two thirds on the second (north)
    first_leg = np.abs(pts[:, 0] - fixes[0, 0]) < 10.0
    assert first_leg.mean() == pytest.approx(1 / 3, abs=0.03)
    lat, lon = case.datum_geodetic
    assert 35.90 < lat < 36.0 and 120.8 < lon < 120.9


@pytest.mark.parametrize(
    ("key", "value", "line"),
    [
        ("distress_utc", '"2024-06-01T00:00:00"', "sar.distress_utc: 2024-06-01T00:00:00 has no time zone"),
        ("distress_utc", '"the first of June"', "sar.distress_utc: not an ISO 8601 time"),
        ("distress_utc", "2024-06-01T00:00:00", "sar.distress_utc: 2024-06-01 00:00:00 has no time zone"),
        ("distress_utc", "12", "sar.distress_utc: expected str or datetime"),
        ("distress_utc", None, "sar.distress_utc: a case on the earth needs it"),
        ("search_start_utc", '"2024-05-31T23:00:00Z"', "sar.search_start_utc: is before distress_utc"),
        ("search_start_utc", None, "sar.search_start_utc: a case on the earth needs it"),
        (
            "probable_error_nm",
            None,
            "sar.probable_error_nm: a case on the earth needs the datum's probable error",
        ),
        ("probable_error_nm", "-1.0", "sar.probable_error_nm: must be > 0"),
        ("probable_error_nm", '"3 NM"', "sar.probable_error_nm: expected float, got str"),
        ("probable_error_m", "1852.0", "sar.probable_error_nm: the same quantity as probable_error_m"),
        ("datum_north_m", "2000.0", "sar.datum_north_m: a case on the earth (datum or datum_line) takes no"),
        ("distress_age_s", "3600.0", "sar.distress_age_s: a case on the earth"),
        ("datum", "{ lat_deg = 95.0, lon_deg = 120.8 }", "sar.datum.lat_deg: must lie in [-90, 90]"),
        ("datum", "{ lat_deg = 35.9 }", "sar.datum.lon_deg: required"),
        ("datum", "{ lat = 35.9, lon_deg = 120.8 }", "sar.datum.lat: unknown key"),
        (
            "datum_line",
            '[{ lat_deg = 35.9, lon_deg = 120.8, utc = "2024-06-01T00:00:00Z" }]',
            "sar.datum_line: give a datum",
        ),
        ("wind", "{ north_kn = 10.0, north_m_s = 5.0 }", "sar.wind.north_kn: the same quantity as north_m_s"),
        ("wind", '{ north_kn = "ten" }', "sar.wind.north_kn: expected float, got str"),
        ("forecast", "{ current_sd_kn = true }", "sar.forecast.current_sd_kn: expected float, got bool"),
    ],
)
def test_each_malformed_key_is_one_line_naming_it(
    tmp_path: Path, key: str, value: str | None, line: str
) -> None:
    with pytest.raises(ConfigError) as e:
        load_scenario(str(_write(tmp_path, _edit(key, value))))
    msg = str(e.value)
    assert "\n" not in msg and line in msg, msg


@pytest.mark.parametrize(
    ("text", "line"),
    [
        (
            '[sar]\ndistress_utc = "2024-06-01T00:00:00Z"\n',
            "sar.distress_utc: UTC times go with a datum on the earth",
        ),
        (
            "[sar]\ndatum_line = [\n  { lat_deg = 1.0, lon_deg = 2.0 },\n]\n",
            "sar.datum_line[0].utc: required",
        ),
        (
            '[sar]\ndatum_line = [{ lat_deg = 1.0, lon_deg = 2.0, utc = "2024-06-01T01:00:00Z" },'
            ' { lat_deg = 1.0, lon_deg = 2.1, utc = "2024-06-01T00:00:00Z" }]\nprobable_error_m = 100.0\n'
            'distress_utc = "2024-06-01T00:00:00Z"\nsearch_start_utc = "2024-06-01T02:00:00Z"\n',
            "sar.datum_line[1].utc: must be later than the fix before it",
        ),
        (
            CASE + "[area]\norigin_lat_deg = 35.0\n",
            "area.origin_lon_deg: give both origin keys, or neither",
        ),
        (
            CASE + "[area]\norigin_lat_deg = 55.0\norigin_lon_deg = 10.0\n",
            "sar.datum: 7",  # ... km from the area's origin (more than 500 km)
        ),
        ("[sar]\nprobable_errr_nm = 1.0\n", "sar.probable_errr_nm: unknown key (allowed: "),
    ],
)
def test_more_malformed_cases(tmp_path: Path, text: str, line: str) -> None:
    with pytest.raises(ConfigError) as e:
        load_scenario(str(_write(tmp_path, text)))
    assert line in str(e.value) and "\n" not in str(e.value), str(e.value)


def test_nm_and_knots_in_a_case_in_local_metres(tmp_path: Path) -> None:
    text = "[sar]\ndatum_radius_nm = 0.5\ncurrent = { north_kn = 1.0, tide_kn = 0.5 }\n"
    case = load_scenario(str(_write(tmp_path, text))).sar
    assert case.datum_radius_m == 926.0 and case.probable_error_m == 926.0
    assert case.current.north_m_s == pytest.approx(KN_M_S) and case.current.tide_m_s == pytest.approx(
        0.5 * KN_M_S
    )
    assert not case.geodetic and case.datum_m == (5000.0, 5000.0) and case.since_distress_s == 3600.0
    assert NM_M * 0.5 == 926.0


@pytest.mark.parametrize("name", ["drift-piw", "drift-raft", "drift-mixed"])
def test_the_local_metre_cases_load_as_they_did(name: str) -> None:
    sc = load_scenario(name)
    raw = tomllib.loads(Path(f"sitl/scenarios/{name}.toml").read_text(encoding="utf-8"))["sar"]
    case = sc.sar
    assert not case.geodetic and sc.geodesy == "flat" and sc.epoch_utc_ns is None and case.frame is None
    assert case.datum_m == (raw["datum_north_m"], raw["datum_east_m"])
    assert case.probable_error_m == raw["datum_radius_m"] and case.since_distress_s == raw["distress_age_s"]


def test_a_bad_case_is_one_line_from_the_command_line(tmp_path: Path) -> None:
    f = _write(tmp_path, _edit("search_start_utc", '"2024-06-01 04:00"'))
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "seasar",
            "sitl",
            "--scenario",
            str(f),
            "--lockstep",
            "--duration-s",
            "1",
            "--no-log",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert "sar.search_start_utc: 2024-06-01 04:00 has no time zone" in lines[0]


def test_the_docs_example_loads_and_summarises_as_shown(tmp_path: Path) -> None:
    """docs/geodetic-cases.md's case is a case, and its summary lines are the page's."""
    from seasar.analysis.metrics import geo_view

    page = (Path(__file__).resolve().parents[2] / "docs" / "geodetic-cases.md").read_text(encoding="utf-8")
    toml = re.search(r"```toml\n(.*?)```", page, re.S).group(1)
    sc = load_scenario(str(_write(tmp_path, toml)))
    assert sc.sar.geodetic and sc.time.duration_s == 7200.0
    for line in geo_view(sc, sc.epoch_utc_ns).summary_lines(0.0, 7198.0):
        assert line in page, line
