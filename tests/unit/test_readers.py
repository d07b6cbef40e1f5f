"""The forcing readers against hand-computed values on tiny synthetic datasets (sitl/readers).

Each dataset is written to a real NetCDF file (xarray, h5netcdf) and read back through
:func:`seasar.sitl.readers.cf.read_cf`, so the name mapping, the coordinates and the decoding are the ones a
real file meets. Positions are local (north, east) metres about the grid's origin; the grids' spacing is a
few hundredths of a degree, so a few km.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from seasar.sitl.geo import ned_from_geodetic
from seasar.sitl.readers.base import ForcingError
from seasar.sitl.readers.cf import read_cf

xr = pytest.importorskip("xarray")

ORIGIN = (36.0, 120.0)
START = np.datetime64("2025-01-15T00:00:00", "ns")


def _coords(lat: np.ndarray, lon: np.ndarray, hours: np.ndarray | None) -> dict:
    c = {
        "lat": ("lat", lat, {"standard_name": "latitude", "units": "degrees_north"}),
        "lon": ("lon", lon, {"standard_name": "longitude", "units": "degrees_east"}),
    }
    if hours is not None:
        c["time"] = ("time", START + (np.asarray(hours) * 3600).astype("timedelta64[s]"))
    return c


def write(
    path: Path,
    east: np.ndarray,
    north: np.ndarray,
    lat: np.ndarray,
    lon: np.ndarray,
    hours: np.ndarray | None = (0.0, 1.0, 2.0),
    names: tuple[str, str] = ("uo", "vo"),
    standard_names: tuple[str, str] | None = None,
    dims: tuple[str, ...] = ("time", "lat", "lon"),
    extra: dict | None = None,
    extra_coords: dict | None = None,
    units: str = "m s-1",
) -> Path:
    """A NetCDF file of one vector (``east``/``north`` shaped as ``dims``) on the given grid."""
    attrs_u, attrs_v = {"units": units}, {"units": units}
    if standard_names:
        attrs_u["standard_name"], attrs_v["standard_name"] = standard_names
    data = {names[0]: (dims, east, attrs_u), names[1]: (dims, north, attrs_v), **(extra or {})}
    ds = xr.Dataset(
        data, coords={**_coords(lat, lon, hours if "time" in dims else None), **(extra_coords or {})}
    )
    ds.to_netcdf(path, engine="h5netcdf")
    return path


def uniform(value: float, shape: tuple[int, ...]) -> np.ndarray:
    return np.full(shape, value, dtype=np.float64)


LAT = np.array([36.0, 36.05, 36.1])
LON = np.array([120.0, 120.05, 120.1, 120.15])


def local(lat: float, lon: float) -> np.ndarray:
    """The local metres of a geodetic point about ORIGIN, as ``[1, 2]``."""
    n, e = ned_from_geodetic(lat, lon, *ORIGIN)
    return np.array([[n, e]])


def reader(path: Path, quantity: str = "current"):
    return read_cf(path, quantity, ORIGIN).reader(START)


# -- interpolation -------------------------------------------------------------------------------------


def _ramp(tmp_path: Path) -> tuple[Path, np.ndarray]:
    """East component = node value v[t, i, j] = 100 t + 10 i + j (distinct everywhere), north = -that."""
    t, i, j = np.meshgrid(np.arange(3), np.arange(3), np.arange(4), indexing="ij")
    v = 100.0 * t + 10.0 * i + j + 0.5 * i * j  # the i*j term: bilinear, not linear
    return write(tmp_path / "ramp.nc", v, -v, LAT, LON), v


def test_bilinear_at_nodes_centres_and_edges(tmp_path: Path) -> None:
    path, v = _ramp(tmp_path)
    r = reader(path)
    # at a node: the node's value
    assert r.at(0.0, local(36.05, 120.1))[0] == pytest.approx([-v[0, 1, 2], v[0, 1, 2]], abs=1e-9)
    # at a cell centre: the mean of its four corners
    centre = v[0, 1:3, 2:4].mean()
    assert r.at(0.0, local(36.075, 120.125))[0] == pytest.approx([-centre, centre], abs=1e-6)
    # half way along an edge (between two nodes of a row, and of a column): their mean
    assert r.at(0.0, local(36.0, 120.025))[0, 1] == pytest.approx(v[0, 0, :2].mean(), abs=1e-6)
    assert r.at(0.0, local(36.025, 120.15))[0, 1] == pytest.approx(v[0, :2, 3].mean(), abs=1e-6)


def test_linear_in_time_halfway_and_held_past_the_ends(tmp_path: Path) -> None:
    path, v = _ramp(tmp_path)
    r = reader(path)
    p = local(36.05, 120.05)
    assert r.at(1800.0, p)[0, 1] == pytest.approx(0.5 * (v[0, 1, 1] + v[1, 1, 1]), abs=1e-9)
    assert r.at(5400.0, p)[0, 1] == pytest.approx(0.5 * (v[1, 1, 1] + v[2, 1, 1]), abs=1e-9)
    assert r.at(-600.0, p)[0, 1] == pytest.approx(v[0, 1, 1])  # before the first time: the first
    assert r.at(9000.0, p)[0, 1] == pytest.approx(v[2, 1, 1])
    assert r.time_range_s == (0.0, 7200.0)
    inside = r.covers(3600.0, np.vstack([p, local(36.2, 120.05)]))
    assert inside.tolist() == [True, False]
    assert not r.covers(7300.0, p)[0]


def test_uniform_current_moves_a_particle_1800_m_east_in_an_hour(tmp_path: Path) -> None:
    shape = (3, len(LAT), len(LON))
    r = reader(write(tmp_path / "c.nc", uniform(0.5, shape), uniform(0.0, shape), LAT, LON))
    p = local(36.04, 120.04)
    start = p.copy()
    for k in range(60):  # one-minute Euler steps
        p = p + r.at(60.0 * k, p) * 60.0
    assert (p - start)[0] == pytest.approx([0.0, 1800.0], abs=1e-6)


# -- what a file may call its variables ----------------------------------------------------------------

WIND_NAMINGS = [
    (("eastward_wind", "northward_wind"), ("ua", "va")),  # by standard name, whatever the variables' names
    (("x_wind", "y_wind"), ("wx", "wy")),
    (None, ("u10", "v10")),
    (None, ("U10", "V10")),
    (None, ("x_wind", "y_wind")),
    (None, ("ugrd10m", "vgrd10m")),
]
CURRENT_NAMINGS = [
    (("eastward_sea_water_velocity", "northward_sea_water_velocity"), ("a", "b")),
    (("x_sea_water_velocity", "y_sea_water_velocity"), ("a", "b")),
    (None, ("uo", "vo")),
    (None, ("water_u", "water_v")),
]


@pytest.mark.parametrize(
    "quantity, standard, names",
    [("wind", s, n) for s, n in WIND_NAMINGS] + [("current", s, n) for s, n in CURRENT_NAMINGS],
)
def test_each_accepted_naming(tmp_path: Path, quantity: str, standard: tuple | None, names: tuple) -> None:
    shape = (3, len(LAT), len(LON))
    east, north = uniform(3.0, shape), uniform(-2.0, shape)
    path = write(tmp_path / "f.nc", east, north, LAT, LON, names=names, standard_names=standard)
    g = read_cf(path, quantity, ORIGIN)
    assert g.components == names
    assert g.reader(START).at(0.0, local(36.05, 120.05))[0] == pytest.approx([-2.0, 3.0])


def test_standard_name_wins_over_a_variable_name(tmp_path: Path) -> None:
    """A file holding u10/v10 and another pair marked eastward_wind/northward_wind reads the marked pair."""
    shape = (3, len(LAT), len(LON))
    extra = {
        "u10": (("time", "lat", "lon"), uniform(9.0, shape)),
        "v10": (("time", "lat", "lon"), uniform(9.0, shape)),
    }
    marked = ("eastward_wind", "northward_wind")
    east, north = uniform(1.0, shape), uniform(2.0, shape)
    path = write(
        tmp_path / "f.nc", east, north, LAT, LON, names=("a", "b"), standard_names=marked, extra=extra
    )
    assert read_cf(path, "wind", ORIGIN).components == ("a", "b")


def test_units_cm_s_and_knots(tmp_path: Path) -> None:
    shape = (3, len(LAT), len(LON))
    cm = reader(write(tmp_path / "cm.nc", uniform(50.0, shape), uniform(0.0, shape), LAT, LON, units="cm/s"))
    kn = reader(write(tmp_path / "kn.nc", uniform(1.0, shape), uniform(0.0, shape), LAT, LON, units="knots"))
    p = local(36.05, 120.05)
    assert cm.at(0.0, p)[0, 1] == pytest.approx(0.5)
    assert kn.at(0.0, p)[0, 1] == pytest.approx(1852.0 / 3600.0)


@pytest.mark.parametrize(
    ("units", "m_s"),
    [("m s**-1", 1.0), ("ms-1", 1.0), ("cm s**-1", 0.01), ("kn", 1852.0 / 3600.0), ("km/h", 1000.0 / 3600.0)],
)
def test_more_spellings_of_speed(tmp_path: Path, units: str, m_s: float) -> None:
    """ERA5's ``m s**-1``, ISO's knot ``kn``, a wind in km/h: each one unit of it."""
    shape = (3, len(LAT), len(LON))
    r = reader(write(tmp_path / "u.nc", uniform(1.0, shape), uniform(0.0, shape), LAT, LON, units=units))
    assert r.at(0.0, local(36.05, 120.05))[0] == pytest.approx([0.0, m_s])


# -- grids as files have them ---------------------------------------------------------------------------


def test_longitudes_0_360_read_as_minus_180_180(tmp_path: Path) -> None:
    """A grid about the prime meridian written 0..360 (as GFS does: the origin's west is near 360) gives the
    numbers of the same grid written -180..180."""
    origin = (50.0, -0.05)
    lon_signed = np.array([-0.2, -0.1, 0.0, 0.1])
    lat = np.array([49.9, 50.0, 50.1])
    _, i, j = np.meshgrid(np.arange(3), np.arange(3), np.arange(4), indexing="ij")
    east = 10.0 * i + j
    a = write(tmp_path / "signed.nc", east, -east, lat, lon_signed)
    order = np.argsort(lon_signed % 360.0)  # 0.0, 0.1, 359.8, 359.9: the file's columns in 0..360 order
    b = write(tmp_path / "wrapped.nc", east[..., order], -east[..., order], lat, (lon_signed % 360.0)[order])
    ra, rb = read_cf(a, "current", origin).reader(START), read_cf(b, "current", origin).reader(START)
    pts = np.array([[0.0, 0.0], [3000.0, -9000.0], [-8000.0, 7000.0], [5000.0, 1000.0]])
    assert rb.at(0.0, pts) == pytest.approx(ra.at(0.0, pts), abs=1e-12)
    n, e = ned_from_geodetic(50.0, 359.95 - 360.0, *origin)  # half way between columns -0.1 and 0.0
    assert rb.at(0.0, np.array([[n, e]]))[0, 1] == pytest.approx(10.0 + 1.5, abs=1e-6)


def test_latitudes_north_to_south_and_a_depth_dimension(tmp_path: Path) -> None:
    """Rows north to south (GFS's order) and a depth axis (CMEMS's): the surface level, the same numbers."""
    path, v = _ramp(tmp_path)
    ref = reader(path)
    lat_desc = LAT[::-1]
    z = np.stack([v[:, ::-1, :], 100.0 + v[:, ::-1, :]], 1)  # depth 0.5 m is the ramp, 10 m another field
    depth = {"depth": ("depth", np.array([0.494, 10.0]), {"standard_name": "depth", "positive": "down"})}
    f = write(
        tmp_path / "deep.nc", z, -z, lat_desc, LON, dims=("time", "depth", "lat", "lon"), extra_coords=depth
    )
    r = reader(f)
    pts = np.array([[100.0, 200.0], [3000.0, 5000.0], [9000.0, 12000.0]])
    assert r.at(1234.0, pts) == pytest.approx(ref.at(1234.0, pts), abs=1e-9)


def test_a_netcdf3_file_reads_through_scipy(tmp_path: Path) -> None:
    """NetCDF3 (classic) files, as some tools still write them, read the same (xarray's scipy engine)."""
    path, v = _ramp(tmp_path)
    classic = tmp_path / "classic.nc"
    xr.open_dataset(path).load().to_netcdf(classic, engine="scipy")
    assert classic.read_bytes()[:3] == b"CDF"
    p = np.array([[1234.0, 5678.0], [8000.0, 100.0]])
    assert reader(classic).at(1800.0, p) == pytest.approx(reader(path).at(1800.0, p), abs=1e-9)


def test_constant_in_time_without_a_time_dimension(tmp_path: Path) -> None:
    shape = (len(LAT), len(LON))
    r = reader(
        write(tmp_path / "c.nc", uniform(0.3, shape), uniform(0.1, shape), LAT, LON, dims=("lat", "lon"))
    )
    assert r.time_range_s == (-np.inf, np.inf)
    assert r.at(-1e6, local(36.05, 120.05))[0] == pytest.approx([0.1, 0.3])


# -- ensembles -------------------------------------------------------------------------------------------


def test_ensemble_member_per_particle_and_mean(tmp_path: Path) -> None:
    shape = (3, 4, len(LAT), len(LON))
    east = np.broadcast_to(np.arange(4.0)[None, :, None, None], shape).copy()  # member m blows m m/s east
    ens = {"realization": ("realization", np.arange(4))}
    dims = ("time", "realization", "lat", "lon")
    f = write(
        tmp_path / "w.nc", east, np.zeros(shape), LAT, LON, names=("u10", "v10"), dims=dims, extra_coords=ens
    )
    r = read_cf(f, "wind", ORIGIN).reader(START)
    assert r.members == 4
    p = np.repeat(local(36.05, 120.05), 4, 0)
    assert r.at(0.0, p, np.array([3, 0, 2, 1]))[:, 1] == pytest.approx([3.0, 0.0, 2.0, 1.0])
    assert r.at(0.0, p)[:, 1] == pytest.approx([1.5] * 4)  # no member: the ensemble mean


# -- land ------------------------------------------------------------------------------------------------


def test_land_from_a_mask_variable_and_from_missing_currents(tmp_path: Path) -> None:
    shape = (3, len(LAT), len(LON))
    land = np.zeros((len(LAT), len(LON)), dtype=np.int8)
    land[2, :] = 1  # the northern row is land
    mask = {"land_binary_mask": (("lat", "lon"), land, {"standard_name": "land_binary_mask"})}
    a = reader(write(tmp_path / "a.nc", uniform(0.1, shape), uniform(0.1, shape), LAT, LON, extra=mask))
    sea_mask = {"mask": (("lat", "lon"), 1 - land)}  # CMEMS's: 1 sea
    b = reader(write(tmp_path / "b.nc", uniform(0.1, shape), uniform(0.1, shape), LAT, LON, extra=sea_mask))
    u = uniform(0.1, shape)
    u[:, 2, :] = np.nan  # CMEMS's fill over land, no mask variable
    c = reader(write(tmp_path / "c.nc", u, u.copy(), LAT, LON))
    pts = np.vstack([local(36.1, 120.05), local(36.09, 120.1), local(36.06, 120.1), local(36.0, 120.0)])
    for r in (a, b, c):
        assert r.has_land
        assert r.land(pts).tolist() == [True, True, False, False]
    # a land node counts as calm in the interpolation: half way to it, half the speed
    assert c.at(0.0, local(36.075, 120.05))[0, 1] == pytest.approx(0.05)
    no_land = reader(write(tmp_path / "d.nc", uniform(0.1, shape), uniform(0.1, shape), LAT, LON))
    assert not no_land.has_land and no_land.land(pts) is None


# -- bad files -------------------------------------------------------------------------------------------


def test_bad_files_are_one_line_naming_the_file(tmp_path: Path) -> None:
    shape = (3, len(LAT), len(LON))
    missing = write(
        tmp_path / "m.nc", uniform(1.0, shape), uniform(1.0, shape), LAT, LON, names=("foo", "bar")
    )
    with pytest.raises(
        ForcingError, match=r"m\.nc: no wind components: looked for standard_name .*u10/v10.*foo, bar"
    ):
        read_cf(missing, "wind", ORIGIN)
    with pytest.raises(ForcingError, match=r"nope\.nc: no such file"):
        read_cf(tmp_path / "nope.nc", "wind", ORIGIN)
    junk = tmp_path / "junk.nc"
    junk.write_bytes(b"this is not a NetCDF file\n" * 10)
    with pytest.raises(ForcingError, match=r"junk\.nc: cannot read as NetCDF"):
        read_cf(junk, "current", ORIGIN)
    far = write(tmp_path / "far.nc", uniform(1.0, shape), uniform(1.0, shape), LAT - 30.0, LON)
    with pytest.raises(ForcingError, match=r"far\.nc: its grid .* lies farther than 500 km"):
        read_cf(far, "current", ORIGIN)
    odd = write(
        tmp_path / "odd.nc", uniform(1.0, shape), uniform(1.0, shape), LAT, LON, units="furlongs/fortnight"
    )
    with pytest.raises(ForcingError, match=r"odd\.nc: uo is in 'furlongs/fortnight'"):
        read_cf(odd, "current", ORIGIN)
    for e in (ForcingError("x"),):
        assert "\n" not in str(e)


def test_why_a_file_does_not_open_by_its_first_bytes(tmp_path: Path) -> None:
    """A file xarray cannot open: empty, GRIB, not NetCDF at all, or a NetCDF file cut short; each named."""
    shape = (3, len(LAT), len(LON))
    good = write(tmp_path / "good.nc", uniform(1.0, shape), uniform(1.0, shape), LAT, LON)
    cut = tmp_path / "cut.nc"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    cases = {
        b"": r"empty\.nc: cannot read as NetCDF: the file is empty$",
        b"GRIB\x00\x00\x01"
        + bytes(100): r"grib\.nc: cannot read as NetCDF: a GRIB file, not NetCDF: convert it",
        b"<?xml version='1.0'?><error/>": r"xml\.nc: cannot read as NetCDF: not a NetCDF file \(it begins b'<\?xml",
    }
    for (data, pattern), name in zip(cases.items(), ("empty", "grib", "xml"), strict=True):
        (tmp_path / f"{name}.nc").write_bytes(data)
        with pytest.raises(ForcingError, match=pattern):
            read_cf(tmp_path / f"{name}.nc", "current", ORIGIN)
    with pytest.raises(ForcingError, match=r"cut\.nc: cannot read as NetCDF: damaged or cut short\? \("):
        read_cf(cut, "current", ORIGIN)
    assert read_cf(good, "current", ORIGIN).members == 1  # the same bytes whole read


@pytest.mark.parametrize(
    ("units", "calendar", "line"),
    [
        (
            "hours after the storm",
            None,
            r"time 'time' could not be decoded to dates \(units 'hours after the storm'\)",
        ),
        (
            "hours since the storm",
            None,
            r"time 'time' could not be decoded to dates \(units 'hours since the storm'\)",
        ),
        (
            "days since 2025-01-15",
            "360_day",
            r"\(units 'days since 2025-01-15', calendar '360_day'\); CF times",
        ),
    ],
)
def test_time_units_that_do_not_decode_are_named(
    tmp_path: Path, units: str, calendar: str | None, line: str
) -> None:
    shape = (3, len(LAT), len(LON))
    ds = xr.Dataset(
        {
            "uo": (("time", "lat", "lon"), uniform(1.0, shape)),
            "vo": (("time", "lat", "lon"), uniform(1.0, shape)),
        },
        coords={
            **{k: v for k, v in _coords(LAT, LON, None).items()},
            "time": (
                "time",
                [0.0, 1.0, 2.0],
                {"units": units, **({"calendar": calendar} if calendar else {})},
            ),
        },
    )
    path = tmp_path / "t.nc"
    ds.to_netcdf(path, engine="h5netcdf")
    with pytest.raises(ForcingError, match=line):
        read_cf(path, "current", ORIGIN)


def test_a_bad_time_elsewhere_in_the_file_does_not_stop_the_reader(tmp_path: Path) -> None:
    """Another variable's undecodable time units (xarray then refuses the whole file) leave the components'
    own time, decoded alone, with its zone offset converted to UTC."""
    shape = (3, len(LAT), len(LON))
    ds = xr.Dataset(
        {
            "uo": (("time", "lat", "lon"), uniform(1.0, shape)),
            "vo": (("time", "lat", "lon"), uniform(2.0, shape)),
            "analysis_time": ((), 0.0, {"units": "hours since the analysis"}),
        },
        coords={
            **_coords(LAT, LON, None),
            "time": ("time", [0.0, 1.0, 2.0], {"units": "hours since 2025-01-14 21:00:00 -03:00"}),
        },
    )
    path = tmp_path / "t.nc"
    ds.to_netcdf(path, engine="h5netcdf")
    with pytest.raises(ValueError):  # what xarray does with the file as a whole
        xr.open_dataset(path).close()
    grid = read_cf(path, "current", ORIGIN)
    assert grid.times[0] == START and grid.times[-1] == START + np.timedelta64(2, "h")
    assert grid.uv_m_s[0, 0, 0, 0].tolist() == [2.0, 1.0]  # (north, east)


def test_a_point_beyond_the_mesh_of_a_tangent_plane_is_converted_exactly(tmp_path: Path) -> None:
    """The tangent plane's conversion is read off a mesh over the grid; a point beyond the mesh (a datum west
    of the grid, which the refusal names) is converted exactly, not clamped to the mesh's edge."""
    from seasar.sitl.geo import LocalFrame

    shape = (3, len(LAT), len(LON))
    frame = LocalFrame(36.0, 120.0, "enu")
    r = read_cf(
        write(tmp_path / "c.nc", uniform(1.0, shape), uniform(1.0, shape), LAT, LON), "current", ORIGIN
    )
    r = r.reader(START, frame)
    pts = np.array([[5000.0, 5000.0], [-30_000.0, -250_000.0], [80_000.0, 4000.0]])
    lat, lon = r.geodetic(pts)
    elat, elon = frame.geodetic(pts[:, 0], pts[:, 1])
    assert np.allclose(lat[1:], elat[1:], atol=1e-9) and np.allclose(lon[1:], elon[1:], atol=1e-9)
    assert abs(lat[0] - elat[0]) < 1e-6 and abs(lon[0] - elon[0]) < 1e-6  # on the mesh: a mm or so
    assert lon[1] < 117.3 and lat[2] > 36.7  # far beyond the grid (lon 120.0-120.15, lat 36.0-36.1)
    assert not r.covers(0.0, pts[1:]).any() and r.covers(0.0, np.array([[3000.0, 3000.0]]))[0]


def test_a_forecasts_steps_with_their_dates_in_valid_time(tmp_path: Path) -> None:
    """What xarray and cfgrib write from a GFS GRIB file's several forecast hours (docs/forcing.md, "Using a
    GFS wind"): a ``step`` dimension (timedelta), its dates in ``valid_time(step)``, ``time`` the scalar
    reference time, a scalar ``heightAboveGround``."""
    steps = np.arange(0, 4) * np.timedelta64(3, "h")
    shape = (len(steps), len(LAT), len(LON))
    dims = ("step", "latitude", "longitude")
    east = np.broadcast_to(np.arange(len(steps), dtype=float)[:, None, None], shape)  # 0, 1, 2, 3 m/s
    ds = xr.Dataset(
        {
            "u10": (dims, east, {"units": "m s**-1", "standard_name": "unknown"}),
            "v10": (dims, uniform(-1.0, shape), {"units": "m s**-1", "standard_name": "unknown"}),
        },
        coords={
            "time": ((), START - np.timedelta64(6, "h"), {"standard_name": "forecast_reference_time"}),
            "step": ("step", steps, {"standard_name": "forecast_period"}),
            "valid_time": ("step", START + steps, {"standard_name": "time"}),
            "heightAboveGround": ((), 10.0),
            "latitude": ("latitude", LAT, {"units": "degrees_north"}),
            "longitude": ("longitude", LON, {"units": "degrees_east"}),
        },
    )
    path = tmp_path / "gfs.nc"
    ds.to_netcdf(path, engine="h5netcdf")
    r = reader(path, "wind")
    assert r.time_range_s == (0.0, 9 * 3600.0)
    p = local(36.05, 120.05)
    assert r.at(4.5 * 3600.0, p)[0] == pytest.approx([-1.0, 1.5])  # half way between the 2nd and 3rd step


# -- the located query against an independent interpolation ----------------------------------------------


@pytest.mark.parametrize("even", [True, False])
def test_located_values_and_land_match_scipys_bilinear_and_the_nearest_node(even: bool) -> None:
    """Many random positions, a third beyond the grid: the value (each member's and the mean) is scipy's
    bilinear interpolation in latitude and longitude at the clamped point, the land flag the mask at the
    nearest node and sea beyond; one location serves both (on an evenly spaced grid the index comes from the
    folded metres-to-index map, on an uneven one through latitude and longitude), in double precision and
    in single."""
    from scipy.interpolate import RegularGridInterpolator

    from seasar.sitl.geo import geodetic_from_ned
    from seasar.sitl.readers.grid import GridReader

    lat = np.array([35.9, 35.95, 36.0, 36.05, 36.1]) if even else np.array([35.9, 35.93, 36.0, 36.08, 36.1])
    lon = np.linspace(119.9, 120.2, 7) if even else np.array([119.9, 119.95, 120.02, 120.1, 120.12, 120.2])
    rng = np.random.default_rng(5)
    uv = rng.normal(size=(2, 3, len(lat), len(lon), 2))  # [T, M, Y, X, (north, east)]
    mask = rng.random((len(lat), len(lon))) < 0.3
    r = GridReader("test", ORIGIN, lat, lon, np.array([0.0, 3600.0]), uv, mask)
    pos = rng.uniform(-20_000.0, 20_000.0, (3000, 2))
    la, lo = geodetic_from_ned(pos[:, 0], pos[:, 1], *ORIGIN)
    la, lo = np.asarray(la), np.asarray(lo)
    cl = np.column_stack([np.clip(la, lat[0], lat[-1]), np.clip(lo, lon[0], lon[-1])])
    t, w = 900.0, 0.25  # a quarter of the way from the first time to the second
    member = rng.integers(0, 3, len(pos))
    want = np.zeros((len(pos), 2))
    for m in range(3):
        g = uv[0, m] * (1 - w) + uv[1, m] * w
        want[member == m] = RegularGridInterpolator((lat, lon), g)(cl[member == m])
    mean = RegularGridInterpolator((lat, lon), (uv[0] * (1 - w) + uv[1] * w).mean(0))(cl)
    pts = r.locate(pos)
    assert np.abs(r.at_points(t, pts, member) - want).max() < 1e-9
    assert np.abs(r.at(t, pos, member) - want).max() < 1e-9
    assert np.abs(r.at(t, pos) - mean).max() < 1e-9
    inside = (la >= lat[0]) & (la <= lat[-1]) & (lo >= lon[0]) & (lo <= lon[-1])
    near = mask[np.abs(cl[:, :1] - lat[None]).argmin(1), np.abs(cl[:, 1:] - lon[None]).argmin(1)] & inside
    assert 0.1 < inside.mean() < 0.9 and near.any() and (inside & ~near).any()
    assert r.land_points(pts).tolist() == near.tolist()
    assert r.land(pos).tolist() == near.tolist()
    single = r.locate(pos, np.float32)  # the particle clouds' query: within float32's rounding
    assert r.at_points(t, single, member).dtype == np.float32
    assert np.abs(r.at_points(t, single, member) - want).max() < 1e-5
    assert r.land_points(single).tolist() == near.tolist()
