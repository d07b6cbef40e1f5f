"""The drift env on every kind of case family: the local-metre ones drawn exactly as before, the NetCDF-forced
drift-netcdf read in its frame and time, and a case on the earth (lat/lon datum, UTC times) on a grid larger
than 100 x 100 cells."""

from __future__ import annotations

import dataclasses
import datetime as dt
from pathlib import Path

import numpy as np
import pytest
import torch
import xarray as xr

from seasar.autonomy.envs.drift_env import CaseMix, DriftEnvConfig, DriftSearchEnv, draw_case
from seasar.sitl.models.leeway import leeway_velocity_m_s
from seasar.sitl.scenario import load_scenario

FORCING = Path(__file__).resolve().parents[2] / "sitl" / "scenarios" / "forcing"

# draw_case(CaseMix(), default_rng(k)) as the code before case families on the earth and forecast files
# gave it (recorded at fab2f47). Per k: the family, the first object class, the number of classes, the
# eddy seed | the datum north and east, its radius, the time since distress, the wind north and east, the
# current north and east and its eddy speed (floats as Python's repr writes them: exact)
FROZEN_DRAWS = """
0 drift-mixed raft_no_ballast 1 540765343 | 6606.475926887989 5305.37494025796 1842.0869085453219 7006.170111481901 -2.0828338650044773 -3.571561338765906 -0.0 0.0 0.4238266731833165
1 drift-raft raft_deep_ballast 1 549564284 | 7293.918156743092 4364.3939545841295 1379.5124252076714 3098.2681768851016 9.119626927957329 -7.1513536354386975 0.02523819000962747 0.060213722870284925 0.2769979346917727
2 drift-mixed piw_survival_suit 1 1066073796 | 1886.0263913314773 3424.7855753422664 1508.9196178507111 5499.8580369157435 -4.396707462057174 1.7655696892742763 0.0 0.0 0.3685681580435383
7 drift-mixed piw 3 671191146 | 1536.857131959023 7248.598928679364 1676.4833145024554 4939.533619891702 -4.710906102101215 3.391760541228676 0.0 0.0 0.41206603361887856
"""
# the same code's env (drift-piw, 200 particles, E = 2, seed 0) reset with seed 11 on draw 3's case: the
# first three survivors after the reset, then after one step of heading 0 (north) for every UAV, and the POS
FROZEN_SURVIVORS = [
    [2068.2151590541803, 8530.181307092753],
    [1457.7787958426782, 7042.465356970835],
    [2399.264353830611, 7891.139785957429],
]
FROZEN_SURVIVORS_STEP = [
    [2063.5425401114003, 8538.069880343352],
    [1454.6983240576712, 7038.039744406432],
    [2398.1178601439574, 7889.989126223872],
]
FROZEN_POS_STEP = [0.00994499959051609, 0.0239850003272295]


def test_local_metre_draws_are_the_recorded_ones() -> None:
    mix = CaseMix()
    for line in FROZEN_DRAWS.strip().splitlines():
        labels, numbers = line.split("|")
        k, fam, kind, classes, eddy_seed = labels.split()
        got_fam, c = draw_case(mix, np.random.default_rng(int(k)))
        labels_got = (got_fam, c.objects[0].kind, len(c.objects), c.current.eddy_seed)
        assert labels_got == (fam, kind, int(classes), int(eddy_seed))
        got = (
            (c.datum_north_m, c.datum_east_m, c.datum_radius_m, c.distress_age_s)
            + (c.wind.north_m_s, c.wind.east_m_s)
            + (c.current.north_m_s, c.current.east_m_s, c.current.eddy_speed_m_s)
        )
        assert got == tuple(float(v) for v in numbers.split())  # bit for bit
        assert c.frame is None  # synthetic fields in local metres: no frame to carry
    fam, case = draw_case(mix, np.random.default_rng(3))
    env = DriftSearchEnv(DriftEnvConfig(scenario="drift-piw", episode_s=900, particles=200), n_envs=2, seed=0)
    env.reset(11, options={"case": case})
    assert env.survivors.pos_m[:3].tolist() == FROZEN_SURVIVORS
    step = env.step(torch.zeros((2, env.M), dtype=torch.long))
    assert env.survivors.pos_m[:3].tolist() == FROZEN_SURVIVORS_STEP
    assert step.info["pos"].tolist() == FROZEN_POS_STEP


def _bilinear(ds: xr.Dataset, u: str, v: str, when: np.datetime64, lat: np.ndarray, lon: np.ndarray, **sel):
    """``[N, 2]`` (north, east) of a file's vector, linear in time and in latitude and longitude, by xarray."""
    lat_name = "latitude" if "latitude" in ds.coords else "lat"
    lon_name = "longitude" if "longitude" in ds.coords else "lon"
    out = []
    for y, x in zip(lat, lon, strict=True):
        at = ds.isel(**sel).interp(time=when, **{lat_name: y, lon_name: x})
        out.append([float(at[v].squeeze()), float(at[u].squeeze())])
    return np.asarray(out)


def test_drift_netcdf_survivors_move_as_the_files_say() -> None:
    """Each survivor's displacement over one env step is the files' current plus the Leeway drift in the files'
    wind (its own ensemble member) at its position, the time the case's: the distress at the files' first
    time, the search start two hours later. xarray interpolates the files here, not the project's readers."""
    sc = load_scenario("drift-netcdf")
    env = DriftSearchEnv(
        DriftEnvConfig(scenario="drift-netcdf", episode_s=900, particles=200), n_envs=2, seed=1
    )
    fam, case = draw_case(CaseMix(families=("drift-netcdf",)), np.random.default_rng(4))
    assert case.frame == sc.frame  # kept from the family's scenario
    assert (case.wind, case.current) == (sc.sar.wind, sc.sar.current)  # the files are the truth
    case = dataclasses.replace(case, jibe_per_hour=0.0).in_frame(case.frame)  # the Leeway state fixed
    env.reset(2, options={"case": case})
    env.step(torch.zeros((2, env.M), dtype=torch.long))  # to a later time than the search start
    t0 = env.t_s
    before = env.survivors.pos_m.copy()
    objs = env.survivors.objs
    members = env.survivors.members.wind
    env.step(torch.zeros((2, env.M), dtype=torch.long))
    moved = (env.survivors.pos_m - before) / (env.t_s - t0)
    start = np.datetime64("2025-01-15T00:00:00") + np.timedelta64(int(case.since_distress_s * 1e9), "ns")
    when = start + np.timedelta64(int(t0 * 1e9), "ns")
    lat, lon = sc.frame.geodetic(before[:, 0], before[:, 1])
    with xr.open_dataset(FORCING / "current.nc") as cur, xr.open_dataset(FORCING / "wind.nc") as wind:
        current = _bilinear(cur, "uo", "vo", when, lat, lon)
        w = np.concatenate(
            [
                _bilinear(wind, "u10", "v10", when, lat[i : i + 1], lon[i : i + 1], realization=int(m))
                for i, m in enumerate(members)
            ]
        )
    expected = current + leeway_velocity_m_s(objs, w)
    assert np.abs(moved - expected).max() < 1e-4  # m/s
    assert np.abs(current).max() > 0.05  # a current that moves them (not an empty test)


def test_drift_netcdf_draws_lie_at_sea_in_the_files() -> None:
    mix = CaseMix(families=("drift-netcdf",), datum_box_m=(0.0, 10_000.0))  # the coast is near the NW corner
    frame = load_scenario("drift-netcdf").frame
    with xr.open_dataset(FORCING / "current.nc") as cur:
        mask = cur["land_binary_mask"]
        for k in range(30):
            _, case = draw_case(mix, np.random.default_rng(k))
            lat, lon = frame.geodetic(*case.datum_m)
            assert int(mask.sel(latitude=lat, longitude=lon, method="nearest")) == 0


GEO_CASE = """
name = "geo-test"
seed = 3
[area.grid]
size_m = 15000.0
cell_m = 100.0
[fleet]
uavs = 3
usvs = 1
[time]
duration_s = 3600.0
[sar]
{datum}
probable_error_nm = 1.0
distress_utc = "2025-01-15T01:00:00Z"
search_start_utc = "2025-01-15T03:00:00Z"
survivors = 3
objects = [{{ kind = "piw", share = 1.0 }}]
[sar.forcing]
wind = "{forcing}/wind.nc"
current = "{forcing}/current.nc"
"""
POINT = "datum = { lat_deg = 35.95, lon_deg = 120.90 }"
LINE = (
    'datum_line = [{ lat_deg = 35.94, lon_deg = 120.88, utc = "2025-01-15T00:30:00Z" }, '
    '{ lat_deg = 35.96, lon_deg = 120.92, utc = "2025-01-15T01:00:00Z" }]'
)


@pytest.mark.parametrize("datum", [POINT, LINE], ids=["point", "line"])
def test_a_case_on_the_earth_resets_and_steps_on_a_large_grid(tmp_path: Path, datum: str) -> None:
    path = tmp_path / "geo.toml"
    path.write_text(GEO_CASE.format(datum=datum, forcing=FORCING), encoding="utf-8")
    sc = load_scenario(str(path))
    assert sc.n_cells == 150
    env = DriftSearchEnv(DriftEnvConfig(scenario=str(path), episode_s=900, particles=200), n_envs=2, seed=0)
    mix = CaseMix(families=(str(path),))
    base = sc.sar
    for k in range(3):
        _, case = draw_case(mix, np.random.default_rng(k))
        assert case.frame == sc.frame and case.geodetic
        n, e = case.datum_m  # moved inside the family's box, 1500-8500 m on 10 km scaled to 15 km
        assert 2250.0 <= n <= 12750.0 and 2250.0 <= e <= 12750.0
        lat, lon = case.datum_geodetic
        assert sc.frame.ned(lat, lon) == pytest.approx((n, e), abs=1e-3)  # lat/lon agree with the frame
        assert case.search_start_utc == base.search_start_utc
        age = case.since_distress_s
        assert 0.4 * 7200.0 - 1e-6 <= age <= 3 * 3600.0 + 1e-6  # scaled, and no earlier than the files
        if case.datum_line:  # the line moved whole, its fixes with the distress
            shift = np.asarray(case.datum_m) - np.asarray(base.datum_m)
            assert case.datum_line_m - base.datum_line_m == pytest.approx(np.tile(shift, (2, 1)), abs=1e-3)
            lag = base.since_distress_s - age
            assert case.datum_line_s - base.datum_line_s == pytest.approx([lag, lag], abs=1e-5)
        obs, _ = env.reset(k, options={"case": case})
        assert obs.poc.shape == (2, env.M, 150, 150) and env.state(obs).shape == (2, env.state_dim)
        assert float(obs.poc[:, 0].sum((1, 2)).min()) > 0.5  # most of the cloud inside the area
        centroid = env.cloud.at(0.0).reshape(2, -1, 2).mean(1)
        assert np.all(np.linalg.norm(centroid - np.asarray(case.datum_m), axis=1) < 6000.0)  # about the datum
        step = env.step(torch.zeros((2, env.M), dtype=torch.long))
        assert step.obs.poc.shape == obs.poc.shape


def test_a_case_from_another_frame_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "geo.toml"
    path.write_text(GEO_CASE.format(datum=POINT, forcing=FORCING), encoding="utf-8")
    _, case = draw_case(CaseMix(families=(str(path),)), np.random.default_rng(0))
    env = DriftSearchEnv(DriftEnvConfig(scenario="drift-piw", episode_s=900, particles=200), n_envs=1, seed=0)
    with pytest.raises(ValueError, match="draw it from a family on the env's area"):
        env.reset(0, options={"case": case})
    # a case with forecast files but no frame yet takes the env's
    netcdf = dataclasses.replace(load_scenario("drift-netcdf").sar)
    assert netcdf.frame is None
    env.reset(0, options={"case": netcdf})
    assert env.case.frame == load_scenario("drift-piw").frame


def test_the_distress_moves_in_utc() -> None:
    """A case on the earth keeps its search start and moves its distress: the UTC times say the age."""
    from seasar.autonomy.envs.drift_env import _moved
    from seasar.sitl.sar import GeoPoint, SARCase

    frame = load_scenario("drift-piw").frame
    case = SARCase(
        datum=GeoPoint(35.95, 120.75),
        datum_radius_m=1000.0,
        distress_utc="2025-01-15T00:00:00Z",
        search_start_utc="2025-01-15T02:00:00Z",
    ).in_frame(frame)
    kw = _moved(case, (4000.0, 6000.0), 5400.0)
    assert kw["distress_utc"] == dt.datetime(2025, 1, 15, 0, 30, tzinfo=dt.UTC)
    moved = dataclasses.replace(case, **kw).in_frame(frame)
    assert moved.since_distress_s == 5400.0
    assert moved.datum_m == pytest.approx((4000.0, 6000.0), abs=1e-6)


def test_survivors_drift_on_past_the_episode() -> None:
    """The survivors' track is drifted at reset for the episode's steps; stepping on past them drifts them on
    from its end, to the same positions an env with a longer episode has on its track."""
    short = DriftSearchEnv(
        DriftEnvConfig(scenario="drift-netcdf", episode_s=90, particles=100), n_envs=2, seed=4
    )
    long = DriftSearchEnv(
        DriftEnvConfig(scenario="drift-netcdf", episode_s=180, particles=100), n_envs=2, seed=4
    )
    assert (short.steps, long.steps) == (2, 4)
    still = torch.zeros((2, short.M), dtype=torch.long)
    for k in range(4):
        short.step(still)
        long.step(still)
        assert np.array_equal(short.survivors.pos_m, long.survivors.pos_m), k
    assert not np.array_equal(short.survivors.pos_m, short._track[-1])  # moved on from the track's end
