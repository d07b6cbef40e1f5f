"""A SAR case forced by CF-NetCDF files (sitl/forcing.py): scenario loading, the drift of survivors and of
the planners' particles, ensembles, stranding on land, the bad-forcing lines, and the synthetic numbers
unchanged.

The files are tiny grids written here (``tests.unit.test_readers.write``) over a 10 km area at 36 N 120 E;
positions are local (north, east) metres about the area's south-west corner.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from seasar.sitl.scenario import Scenario, load_scenario, save_scenario
from tests.unit.test_readers import START, write

pytest.importorskip("xarray")

LAT = np.round(np.arange(35.9, 36.25, 0.05), 4)  # 35.9 .. 36.2 N
LON = np.round(np.arange(119.9, 120.35, 0.05), 4)  # 119.9 .. 120.3 E
HOURS = np.arange(0.0, 4.0)  # 00:00 .. 03:00 UTC


def scenario_text(extra_sar: str = "", duration_s: float = 3600.0, forcing: str = "") -> str:
    return f"""
name = "forced"
seed = 3
[area]
origin_lat_deg = 36.0
origin_lon_deg = 120.0
grid = {{ size_m = 10000.0, cell_m = 100.0 }}
[fleet]
uavs = 1
usvs = 0
[time]
duration_s = {duration_s}
[sar]
datum_north_m = 5000.0
datum_east_m = 5000.0
datum_radius_m = 1.0
distress_age_s = 0.0
survivors = 3
particles = 400
{extra_sar}
[sar.forcing]
{forcing or 'wind = "wind.nc"' + chr(10) + 'current = "current.nc"'}
"""


def field_files(
    folder: Path,
    current: tuple[float, float] = (0.0, 0.5),
    wind: tuple[float, float] = (0.0, 0.0),
    land_from_lat: float | None = None,
    members: np.ndarray | None = None,
) -> None:
    """``wind.nc`` and ``current.nc`` (north, east) uniform on the grid, hourly 00:00-03:00 UTC; land north of
    ``land_from_lat`` (a mask variable); ``members [M, 2]`` makes the wind an ensemble of those vectors."""
    shape = (len(HOURS), len(LAT), len(LON))
    extra = None
    if land_from_lat is not None:
        land = np.broadcast_to((LAT >= land_from_lat)[:, None], (len(LAT), len(LON))).astype(np.int8)
        extra = {"land_binary_mask": (("lat", "lon"), land, {"standard_name": "land_binary_mask"})}
    cn, ce = (np.full(shape, v) for v in current)
    write(folder / "current.nc", ce, cn, LAT, LON, hours=HOURS, extra=extra)
    if members is None:
        wn, we = (np.full(shape, v) for v in wind)
        write(folder / "wind.nc", we, wn, LAT, LON, hours=HOURS, names=("u10", "v10"))
    else:
        m = len(members)
        ens = (len(HOURS), m, len(LAT), len(LON))
        wn = np.broadcast_to(members[None, :, 0, None, None], ens).copy()
        we = np.broadcast_to(members[None, :, 1, None, None], ens).copy()
        dims = ("time", "realization", "lat", "lon")
        coords = {"realization": ("realization", np.arange(m))}
        write(
            folder / "wind.nc",
            we,
            wn,
            LAT,
            LON,
            hours=HOURS,
            names=("u10", "v10"),
            dims=dims,
            extra_coords=coords,
        )


def load(folder: Path, text: str | None = None) -> Scenario:
    path = folder / "case.toml"
    path.write_text(text or scenario_text(), encoding="utf-8")
    return load_scenario(str(path))


# -- loading ---------------------------------------------------------------------------------------------


def test_paths_relative_to_the_scenario_file_and_a_round_trip(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "data").mkdir()
    field_files(tmp_path / "data")
    text = scenario_text(forcing='wind = "data/wind.nc"\ncurrent = "data/current.nc"')
    monkeypatch.chdir("/")  # not the scenario's folder: the paths are the file's
    sc = load(tmp_path, text)
    assert sc.sar.forcing.current == str((tmp_path / "data" / "current.nc").resolve())
    saved = save_scenario(sc, tmp_path / "elsewhere.toml")
    assert load_scenario(str(saved)) == sc


def test_the_bundled_example_loads_and_reads_its_files() -> None:
    from seasar.sitl.forcing import open_forcing

    sc = load_scenario("drift-netcdf")
    f = open_forcing(sc.sar, sc.area.grid.size_m)
    assert f.wind_reader.members == 5 and f.current_reader.has_land
    # the search starts 2 h after the files' first time (the distress); both cover the 4 h of search
    assert f.wind_reader.time_range_s[0] == -7200.0 and f.time_range_s[1] >= sc.time.duration_s
    v = f.current(0.0, np.array([[2000.0, 3500.0]]))
    assert 0.05 < np.hypot(*v[0]) < 1.0  # a plausible surface current at the datum


def test_search_start_utc_sets_the_files_times(tmp_path: Path) -> None:
    """A case on the earth reads its files at its UTC times: t = 0 is search_start_utc."""
    from seasar.sitl.forcing import forcing_epoch, open_forcing

    field_files(tmp_path)
    sar = """datum = { lat_deg = 36.045, lon_deg = 120.055 }
probable_error_m = 100.0
distress_utc = "2025-01-15T00:30:00Z"
search_start_utc = "2025-01-15T01:00:00Z"
"""
    text = scenario_text(sar).replace(
        "datum_north_m = 5000.0\ndatum_east_m = 5000.0\ndatum_radius_m = 1.0\ndistress_age_s = 0.0\n", ""
    )
    sc = load(tmp_path, text)
    f = open_forcing(sc.sar, 10_000.0)
    assert forcing_epoch(sc.sar, {}) == np.datetime64("2025-01-15T01:00:00", "ns")
    assert f.current_reader.time_range_s == (-3600.0, 7200.0)


def test_a_case_on_the_earth_lays_its_area_over_the_cloud_the_files_drive(tmp_path: Path) -> None:
    """Without an [area] origin, the area is centred on the forecast cloud's path over the search: 0.5 m/s
    to the east from an hour before the search start to its end (an hour later) puts the cloud 1800 m east of
    the datum at the start and 3600 m at the end, so the datum some 2700 m west of the centre (less the
    run's forecast error)."""
    field_files(tmp_path, current=(0.0, 0.5))
    sar = """datum = { lat_deg = 36.045, lon_deg = 120.055 }
probable_error_m = 100.0
distress_utc = "2025-01-15T00:30:00Z"
search_start_utc = "2025-01-15T01:30:00Z"
"""
    text = scenario_text(sar).replace("origin_lat_deg = 36.0\norigin_lon_deg = 120.0\n", "")
    text = text.replace(
        "datum_north_m = 5000.0\ndatum_east_m = 5000.0\ndatum_radius_m = 1.0\ndistress_age_s = 0.0\n", ""
    )
    sc = load(tmp_path, text)
    north, east = sc.sar.datum_m
    assert north == pytest.approx(5000.0, abs=150.0)
    assert east == pytest.approx(5000.0 - 2700.0, abs=550.0)  # current scale sd 0.2, offset sd 0.05 m/s


def test_a_perturbed_grid_turns_scales_and_offsets_the_whole_vector(tmp_path: Path) -> None:
    from seasar.sitl.readers import PerturbedReader
    from seasar.sitl.readers.cf import read_cf

    field_files(tmp_path, current=(0.0, 1.0))
    r = read_cf(tmp_path / "current.nc", "current", (36.0, 120.0)).reader(START)
    p = np.array([[1000.0, 2000.0], [4000.0, 500.0]])
    turned = PerturbedReader(r, scale=2.0, turn_deg=90.0, offset_m_s=(0.1, 0.0)).at(0.0, p)
    assert turned == pytest.approx(np.array([[-2.0 + 0.1, 0.0]] * 2), abs=1e-12)  # east turned to south


# -- the drift -------------------------------------------------------------------------------------------


def test_uniform_current_moves_the_survivors_1800_m_east_in_an_hour(tmp_path: Path) -> None:
    from seasar.sitl.forcing import open_forcing
    from seasar.sitl.sar import draw_survivors, drift

    field_files(tmp_path, current=(0.0, 0.5))
    sc = load(tmp_path)
    f = open_forcing(sc.sar, 10_000.0)
    d = draw_survivors(sc.sar, np.random.default_rng(0))
    start = d.pos_m.copy()
    drift(d, f.wind_reader, f.current_reader, 0.0, 3600.0, 60.0, np.random.default_rng(1), 0.04)
    assert d.pos_m - start == pytest.approx(np.tile([0.0, 1800.0], (3, 1)), abs=1e-6)
    # the planners' particles too, with their forecast error: centred on 1800 m east, within its spread
    from seasar.autonomy.driftmap import CloudSpec, ParticleCloud

    c = ParticleCloud(CloudSpec(sc.sar, 10_000.0, (sc.seed,), 400, 3600.0))
    moved = (c.traj[-1] - c.traj[0]).mean(0)
    assert moved == pytest.approx([0.0, 1800.0], abs=250.0)  # current scale sd 0.2, offset sd 0.05 m/s


def test_ensemble_members_drawn_per_particle_and_one_for_the_truth(tmp_path: Path) -> None:
    from seasar.autonomy.driftmap import CloudSpec, ParticleCloud
    from seasar.sitl.world import World

    # member 0 blows 10 m/s east, member 1 10 m/s north; no current: each particle goes downwind of its own
    field_files(tmp_path, current=(0.0, 0.0), members=np.array([[0.0, 10.0], [10.0, 0.0]]))
    sc = load(tmp_path)
    spec = CloudSpec(sc.sar, 10_000.0, (sc.seed,), 400, 3600.0)
    c = ParticleCloud(spec)
    m = c.members.wind
    assert m is not None and set(np.unique(m)) == {0, 1} and 0.4 < m.mean() < 0.6
    d = (c.traj[-1] - c.traj[0]).astype(np.float64)
    # each group goes downwind of its own member, PIW's 0.96 % of 10 m/s and its error for an hour (345 m
    # and more: a draw that would drift upwind is drawn again), on top of the run's current error that both
    # share
    north, east = d[m == 0].mean(0) - d[m == 1].mean(0)
    assert 300.0 < east < 480.0 and north == pytest.approx(-east, abs=60.0)
    assert np.array_equal(ParticleCloud(spec).members.wind, m)  # seeded
    w = World(sc)
    truth = w.survivors.members.wind
    assert truth is not None and len(set(truth.tolist())) == 1  # the survivors share one member
    again = World(dataclasses.replace(sc, seed=sc.seed))
    assert np.array_equal(again.survivors.members.wind, truth)


def test_land_strands_survivors_and_particles(tmp_path: Path) -> None:
    from seasar.autonomy.driftmap import CloudSpec, ParticleCloud
    from seasar.sitl.forcing import open_forcing
    from seasar.sitl.sar import draw_survivors, drift

    # 0.5 m/s north towards land from 36.1 N: the node at 36.1 is nearest from 36.075 N (8.33 km) on
    field_files(tmp_path, current=(0.5, 0.0), land_from_lat=36.1)
    sc = load(tmp_path, scenario_text(duration_s=3 * 3600.0))
    f = open_forcing(sc.sar, 10_000.0)
    d = draw_survivors(sc.sar, np.random.default_rng(0))
    drift(d, f.wind_reader, f.current_reader, 0.0, 3 * 3600.0, 60.0, np.random.default_rng(1), 0.04)
    edge_m = 0.075 / 180.0 * np.pi * 6_357_000.0  # about 8.33 km north of 36 N
    assert d.stranded.all()
    assert (d.pos_m[:, 0] < edge_m).all() and (d.pos_m[:, 0] > edge_m - 35.0).all()  # one 30 m step short
    c = ParticleCloud(CloudSpec(sc.sar, 10_000.0, (sc.seed,), 400, 3 * 3600.0))
    assert c.stranded.mean() > 0.5
    assert not f.land(c.traj[-1].astype(np.float64)).any()  # none ended on land
    held = c.traj[-1][c.stranded] == c.traj[-2][c.stranded]
    assert held.all()


# -- bad forcing: one line each through the command line ---------------------------------------------------


def _bad(tmp_path: Path, capsys: pytest.CaptureFixture, text: str) -> str:
    from seasar.cli import main

    path = tmp_path / "case.toml"
    path.write_text(text, encoding="utf-8")
    assert main(["sitl", "--scenario", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    return err[0]


def test_bad_forcing_lines(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    field_files(tmp_path)
    shape = (len(HOURS), len(LAT), len(LON))
    zeros = np.zeros(shape)
    write(tmp_path / "novars.nc", zeros, zeros, LAT, LON, hours=HOURS, names=("foo", "bar"))
    write(tmp_path / "far.nc", zeros, zeros, LAT + 1.0, LON, hours=HOURS)
    n = 4  # 35.9 .. 36.05 N: the datum (36.045 N) inside, the area's north edge (36.09 N) not
    write(tmp_path / "narrow.nc", zeros[:, :n], zeros[:, :n], LAT[:n], LON, hours=HOURS)
    (tmp_path / "junk.nc").write_text("not a NetCDF file\n" * 20)
    ashore = {"land_binary_mask": (("lat", "lon"), np.ones((len(LAT), len(LON)), np.int8))}
    write(tmp_path / "ashore.nc", zeros, zeros, LAT, LON, hours=HOURS, extra=ashore)
    cases = [
        ('current = "novars.nc"', 3600.0, r"sar\.forcing\.current: .*novars\.nc: no current components"),
        (
            'current = "far.nc"',
            3600.0,
            r"sar\.forcing\.current: .*far\.nc: the datum \(36\.0451, 120\.0555\) lies outside its grid",
        ),
        (
            'current = "narrow.nc"',
            3600.0,
            r"sar\.forcing\.current: .*narrow\.nc: the search area reaches beyond its grid \(lat 35\.9 to 36\.05, "
            r"lon 119\.9 to 120\.3\) at the corner\(s\) \(36\.0901, 120\.0000\), \(36\.0901, 120\.1109\); give a file",
        ),
        ('current = "junk.nc"', 3600.0, r"sar\.forcing\.current: .*junk\.nc: cannot read as NetCDF"),
        ('wind = "missing.nc"', 3600.0, r"sar\.forcing\.wind: .*missing\.nc: no such file"),
        ('current = "ashore.nc"', 3600.0, r"sar\.forcing\.current: .*ashore\.nc: the datum lies on land"),
        (
            'current = "current.nc"',
            6 * 3600.0,
            r"sar\.forcing\.current: .*current\.nc: covers 2025-01-15T00:00Z to 2025-01-15T03:00Z; the case needs "
            r"2025-01-15T00:00Z to 2025-01-15T06:00Z",
        ),
    ]
    for forcing, duration_s, needle in cases:
        line = _bad(tmp_path, capsys, scenario_text(forcing=forcing, duration_s=duration_s))
        assert line.startswith("seasar: error: ") and str(tmp_path / "case.toml") in line
        import re

        assert re.search(needle, line), line


def test_bad_forcing_in_a_fresh_process_is_one_line(tmp_path: Path) -> None:
    from tests.helpers import seasar_process

    path = tmp_path / "case.toml"
    path.write_text(scenario_text(forcing='current = "nowhere.nc"'), encoding="utf-8")
    out = seasar_process("sitl", "--scenario", str(path), timeout_s=120)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "nowhere.nc: no such file" in lines[0] and "Traceback" not in out.stderr


# -- the synthetic reader's numbers ------------------------------------------------------------------------


def test_synthetic_reader_is_the_fields_bit_for_bit() -> None:
    """The drift through the readers is the drift the fields gave before them: the old loop (field_at and
    drift_step, jibing after each step) against sar.drift, on a case with eddies and a tide."""
    from seasar.sitl.forcing import open_forcing
    from seasar.sitl.models.fields import field_at
    from seasar.sitl.models.leeway import drift_step, jibe
    from seasar.sitl.sar import FieldConfig, draw_survivors, drift

    sc = load_scenario("drift-mixed")
    case = dataclasses.replace(
        sc.sar,
        wind=FieldConfig(north_m_s=4.0, east_m_s=6.0, eddies=3, tide_m_s=0.5),
        current=FieldConfig(north_m_s=0.1, eddies=4, eddy_speed_m_s=0.4, tide_m_s=0.2, tide_phase_deg=30.0),
    )
    f = open_forcing(case, 10_000.0)
    wind, current = case.wind.build(10_000.0), case.current.build(10_000.0)
    a = draw_survivors(case, np.random.default_rng(5))
    b = draw_survivors(case, np.random.default_rng(5))
    ra, rb = np.random.default_rng(9), np.random.default_rng(9)
    drift(a, f.wind_reader, f.current_reader, -3600.0, 1800.0, 60.0, ra, 0.04)
    t = -3600.0
    while t < 1800.0 - 1e-9:
        b.pos_m = drift_step(b.pos_m, b.objs, field_at(wind, b.pos_m, t), field_at(current, b.pos_m, t), 60.0)
        jibe(b.objs, rb.random(len(b.objs)), 60.0, 0.04)
        t += 60.0
    assert np.array_equal(a.pos_m, b.pos_m) and not a.stranded.any()


# -- against OpenDrift on the bundled files ------------------------------------------------------------------


def test_the_bundled_files_drift_as_opendrift_drifts_them() -> None:
    """``tests/data/forcing_opendrift.json`` is OpenDrift's Leeway on the bundled files (written by
    ``bench/forcing_vs_opendrift.py --opendrift`` in a scratch environment: OpenDrift is never a dependency);
    the same objects from the same point through seasar's readers: the centroid within 5 % of the distance
    drifted and the RMS radius within 15 %, every hour of six (measured: 0.8 % and 1 %)."""
    import importlib.util
    import json

    bench = Path(__file__).resolve().parents[2] / "bench" / "forcing_vs_opendrift.py"
    spec = importlib.util.spec_from_file_location("forcing_vs_opendrift", bench)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    ref = json.loads((Path(__file__).resolve().parents[1] / "data" / "forcing_opendrift.json").read_text())
    rows = mod.compare(ref, mod.run_seasar(2000, 1))
    assert len(rows) == 12
    for r in rows:
        assert r["centroid_frac"] < 0.05, r
        assert abs(r["rms_ratio"] - 1.0) < 0.15, r


def test_a_forcing_path_from_the_home_folder_is_the_users_home(tmp_path: Path, monkeypatch) -> None:  # noqa: ANN001
    """``wind = "~/forecasts/wind.nc"`` is read from the home folder, as a shell reads it, not from a folder
    named ``~`` beside the scenario."""
    home = tmp_path / "home"
    (home / "forecasts").mkdir(parents=True)
    field_files(home / "forecasts")
    monkeypatch.setenv("HOME", str(home))
    cases = tmp_path / "cases"
    cases.mkdir()
    text = scenario_text(forcing='wind = "~/forecasts/wind.nc"\ncurrent = "~/forecasts/current.nc"')
    sc = load(cases, text)
    assert sc.sar.forcing.wind == str(home / "forecasts" / "wind.nc")
