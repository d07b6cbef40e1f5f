"""Reading wind and surface current from CF-NetCDF files (xarray) into :class:`seasar.sitl.readers.grid.GridReader`.

What a file may hold (the conventions of the files SAR planners have: CMEMS and HYCOM currents, GFS and ECMWF
winds; the CF standard names, cfconventions.org/standard-names):

* **the two components**, matched by CF ``standard_name`` first, then by variable name (case-insensitive):
  wind ``eastward_wind``/``northward_wind`` or ``x_wind``/``y_wind`` (on a lat/lon grid x is east), else the
  variables ``u10``/``v10`` (ECMWF, GFS as converted by most tools), ``x_wind``/``y_wind``,
  ``eastward_wind``/``northward_wind``, ``ugrd10m``/``vgrd10m`` or ``UGRD_10maboveground``/``VGRD_10maboveground``
  (GFS via OPeNDAP or wgrib2); current ``eastward_sea_water_velocity``/``northward_sea_water_velocity`` (or the
  ``x_``/``y_`` and ``surface_`` forms), else ``uo``/``vo`` (CMEMS) or ``water_u``/``water_v`` (HYCOM). Units
  m/s (``m s-1``, ``m/s``, ``m s**-1``, ...; none means m/s), cm/s, knots (``kt``, ``kn``) or km/h.
* **a lat/lon grid**: 1-D latitude and longitude coordinates (by ``standard_name``, ``units`` degrees_north /
  degrees_east, or the names lat/latitude, lon/longitude), in any order of rows; longitudes 0..360 or
  -180..180 alike (they are unwrapped about the run's origin).
* **time** (optional: without one, or with a single time, the field is constant in time), decoded by xarray
  (CF units ``hours since ...``, an offset in them converted to UTC); or a forecast's steps, a dimension
  with the dates in a coordinate along it (cfgrib's ``step`` and ``valid_time``).
* **a vertical dimension** (optional: depth for a current, height for a wind): the current's level nearest
  the surface, the wind's nearest 10 m.
* **an ensemble dimension** (optional: ``realization``, ``ensemble``, ``member``, ``ensemble_member`` or
  ``number``): every member is kept, for the particles to draw from.
* **a land mask** (optional): a variable of ``standard_name`` ``land_binary_mask`` (1 land) or
  ``sea_binary_mask`` (1 sea), or named ``land_binary_mask`` (1 land), ``lsm`` (land fraction, land above
  0.5) or ``mask`` (CMEMS's and NEMO's, 1 sea, unless its ``flag_meanings`` say otherwise); in a current file
  without one, the nodes whose current is missing at every time (CMEMS's fill values over land) are land.

Missing values elsewhere count as calm (0 m/s). Only the part of the grid within ``WINDOW_M`` of the run's
origin is read, so a global file costs what a regional one does. Every failure is one
:class:`seasar.sitl.readers.base.ForcingError` line naming the file and what is wrong.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from seasar.sitl.geo import KN_M_S
from seasar.sitl.readers.base import ForcingError
from seasar.sitl.readers.grid import GridReader

WINDOW_M = 500_000.0  # the part of a file read: nodes within this of the origin (a 1 m/s drift for 5.8 days)
_EARTH_M_PER_DEG = 111_320.0  # for sizing the window only


@dataclass(frozen=True)
class Quantity:
    """What a reader looks for in a file: the component pairs by standard name and by variable name."""

    name: str  # "wind" or "current"
    standard_names: tuple[tuple[str, str], ...]
    names: tuple[tuple[str, str], ...]
    level_m: float  # the level wanted: 10 m above the sea for the wind, the surface for the current


WIND = Quantity(
    "wind",
    (("eastward_wind", "northward_wind"), ("x_wind", "y_wind")),
    (
        ("u10", "v10"),
        ("x_wind", "y_wind"),
        ("eastward_wind", "northward_wind"),
        ("ugrd10m", "vgrd10m"),
        ("UGRD_10maboveground", "VGRD_10maboveground"),
    ),
    10.0,
)
CURRENT = Quantity(
    "current",
    (
        ("eastward_sea_water_velocity", "northward_sea_water_velocity"),
        ("x_sea_water_velocity", "y_sea_water_velocity"),
        ("surface_eastward_sea_water_velocity", "surface_northward_sea_water_velocity"),
    ),
    (("uo", "vo"), ("water_u", "water_v"), ("eastward_sea_water_velocity", "northward_sea_water_velocity")),
    0.0,
)
QUANTITIES = {"wind": WIND, "current": CURRENT}

ENSEMBLE_DIMS = ("realization", "ensemble", "member", "ensemble_member", "number")
_LAT_NAMES = ("lat", "latitude", "nav_lat", "lat_deg")
_LON_NAMES = ("lon", "longitude", "nav_lon", "lon_deg")
_LAT_UNITS = ("degrees_north", "degree_north", "degree_n", "degrees_n", "degreen", "degreesn")
_LON_UNITS = ("degrees_east", "degree_east", "degree_e", "degrees_e", "degreee", "degreese")
_VERTICAL = ("depth", "height", "altitude", "z", "lev", "level", "deptht", "depthu", "depthv", "elevation")
_M_S = (
    "",
    "m s-1",
    "m/s",
    "m s**-1",
    "m.s-1",
    "m s^-1",
    "meter second-1",
    "meters second-1",
    "metre second-1",
    "metres second-1",
    "meters/second",
    "m sec-1",
    "m/sec",
    "ms-1",
    "meters per second",
    "metres per second",
)
_CM_S = ("cm s-1", "cm/s", "cm s**-1", "cm.s-1", "cm sec-1", "centimeter second-1", "centimeters per second")
_SPEED_UNITS = {  # a unit's factor to m/s ("" : none given, taken as m/s)
    **dict.fromkeys(_M_S, 1.0),
    **dict.fromkeys(_CM_S, 0.01),
    **dict.fromkeys(("knots", "knot", "kt", "kts", "kn"), KN_M_S),  # kn: ISO 80000-3's symbol
    **dict.fromkeys(("km h-1", "km/h", "km h**-1", "kph"), 1.0 / 3.6),
}


@dataclass(frozen=True)
class CFGrid:
    """A file's quantity as read (the window about one origin), in absolute times: what
    :meth:`reader` binds to a search start."""

    source: str
    components: tuple[str, str]  # the variables read
    times: np.ndarray | None  # [T] datetime64[ns], or None: constant in time
    lat_deg: np.ndarray  # [Y] ascending
    lon_deg: np.ndarray  # [X] ascending, continuous about the origin
    uv_m_s: np.ndarray  # [T, M, Y, X, 2] (north, east)
    land: np.ndarray | None  # [Y, X] bool
    origin_deg: tuple[float, float]

    @property
    def members(self) -> int:
        return int(self.uv_m_s.shape[1])

    @functools.cached_property
    def packed(self) -> np.ndarray:
        """``[T, M, Y, X]`` complex, north + i east: what every reader opened on this grid shares."""
        return self.uv_m_s[..., 0] + 1j * self.uv_m_s[..., 1]

    def reader(self, epoch: np.datetime64, frame: Any = None) -> GridReader:
        """The grid with its times in seconds from ``epoch`` (the search start, UTC), converting positions
        with ``frame`` (the run's :class:`seasar.sitl.geo.LocalFrame`, whose origin must be this grid's;
        None: the flat conversion about the origin)."""
        t_s = None
        if self.times is not None:
            t_s = (self.times - epoch) / np.timedelta64(1, "s")
        o = self.origin_deg
        return GridReader(self.source, o, self.lat_deg, self.lon_deg, t_s, self.packed, self.land, frame)


def read_cf(path: str | Path, quantity: str, origin_deg: tuple[float, float]) -> CFGrid:
    """``quantity`` ("wind" or "current") of the CF-NetCDF file at ``path``, within :data:`WINDOW_M` of
    ``origin_deg`` (lat, lon); read once per process per file version (the result is shared, read-only)."""
    p = Path(path)
    try:
        st = p.stat()
    except FileNotFoundError:
        raise ForcingError(f"{p}: no such file") from None
    except OSError as e:
        raise ForcingError(f"{p}: cannot read ({e.strerror or e})") from None
    key = (str(p.resolve()), st.st_mtime_ns, st.st_size)
    return _read_cached(key, quantity, (float(origin_deg[0]), float(origin_deg[1])))


@functools.lru_cache(maxsize=16)
def _read_cached(key: tuple[str, int, int], quantity: str, origin_deg: tuple[float, float]) -> CFGrid:
    path = key[0]
    try:
        import xarray as xr
    except ImportError:  # pragma: no cover - a dependency; guarded for a clear line all the same
        raise ForcingError(
            f"{path}: reading NetCDF forcing needs xarray and h5netcdf (pip install seasar)"
        ) from None
    try:
        ds = xr.open_dataset(path, mask_and_scale=True, decode_times=True)
    except Exception as e:  # noqa: BLE001 - any backend's failure to parse is the same one line
        try:  # a NetCDF file whose time units do not decode: _extract decodes the time it needs and names it
            ds = xr.open_dataset(path, mask_and_scale=True, decode_times=False)
        except Exception:  # noqa: BLE001
            raise ForcingError(f"{path}: cannot read as NetCDF: {_unreadable(path, e)}") from None
    with ds:
        return _extract(ds, path, QUANTITIES[quantity], origin_deg)


_NETCDF_MAGIC = (
    b"CDF\x01",
    b"CDF\x02",
    b"CDF\x05",
    b"\x89HDF\r\n\x1a\n",
)  # NetCDF3 classic/64-bit/CDF5, HDF5


def _unreadable(path: str, e: BaseException) -> str:
    """Why xarray cannot open a file, by its first bytes: empty, GRIB, not NetCDF at all, or a NetCDF file
    that is damaged (then xarray's reason)."""
    try:
        with open(path, "rb") as f:
            head = f.read(16)
    except OSError as err:
        return err.strerror or str(err)
    if not head:
        return "the file is empty"
    if head.startswith(b"GRIB"):
        return (
            "a GRIB file, not NetCDF: convert it first (wgrib2 -netcdf, or xarray with cfgrib; docs/forcing.md, "
            "Using a GFS wind)"
        )
    if not head.startswith(_NETCDF_MAGIC):
        return f"not a NetCDF file (it begins {head[:12]!r}, not with NetCDF's 'CDF' or HDF5's signature)"
    return f"damaged or cut short? ({_short(e)})"


def _short(e: BaseException) -> str:
    text = " ".join(str(e).split()) or e.__class__.__name__
    return text if len(text) <= 160 else text[:157] + "..."


def _extract(ds: Any, path: str, q: Quantity, origin_deg: tuple[float, float]) -> CFGrid:
    u_name, v_name = _components(ds, path, q)
    u, v = ds[u_name], ds[v_name]
    if u.dims != v.dims:
        raise ForcingError(f"{path}: {u_name} has dimensions {u.dims}, {v_name} {v.dims}: they must match")
    lat_dim, lon_dim = _horizontal(ds, u, path)
    dims = {"lat": lat_dim, "lon": lon_dim}
    rest = [d for d in u.dims if d not in (lat_dim, lon_dim)]
    time_dim = next((d for d in rest if _is_time(ds, d)), None)
    time_var = time_dim
    for d in rest if time_dim is None else ():  # a forecast's steps (cfgrib: step, its dates in valid_time)
        time_var = _valid_time(ds, d)
        if time_var is not None:
            time_dim = d
            break
    ens_dim = next((d for d in rest if _is_ensemble(ds, d)), None)
    pick: dict[str, int] = {}
    for d in rest:
        if d in (time_dim, ens_dim):
            continue
        if d.lower() in _VERTICAL or _attr(ds, d, "axis").upper() == "Z" or _attr(ds, d, "positive"):
            pick[d] = _level(ds, d, q.level_m)
        elif u.sizes[d] == 1:
            pick[d] = 0
        else:
            raise ForcingError(
                f"{path}: {u_name} has a dimension {d!r} of size {u.sizes[d]} that is neither time, depth or "
                f"height, nor an ensemble ({', '.join(ENSEMBLE_DIMS)})"
            )
    lat = np.asarray(ds[lat_dim].values, dtype=np.float64)
    lon = np.asarray(ds[lon_dim].values, dtype=np.float64)
    rows, cols, lat, lon = _window(lat, lon, origin_deg, path)
    sel = {**pick, lat_dim: rows, lon_dim: cols}
    scale_u, scale_v = _speed_scale(u, path), _speed_scale(v, path)
    order = [d for d in (time_dim, ens_dim) if d is not None] + [lat_dim, lon_dim]
    try:
        uu = u.isel(sel).transpose(*order).values.astype(np.float64) * scale_u
        vv = v.isel(sel).transpose(*order).values.astype(np.float64) * scale_v
    except Exception as e:  # noqa: BLE001 - a corrupt chunk, a failed decompression
        raise ForcingError(f"{path}: cannot read {u_name}/{v_name} ({_short(e)})") from None
    if time_dim is None:
        uu, vv = uu[None], vv[None]
    if ens_dim is None:
        uu, vv = uu[:, None], vv[:, None]
    missing = ~np.isfinite(uu) | ~np.isfinite(vv)  # [T, M, Y, X]
    uv = np.stack([np.where(missing, 0.0, vv), np.where(missing, 0.0, uu)], -1)  # (north, east)
    land = _land_mask(ds, path, dims, rows, cols, pick)
    if land is None and q.name == "current" and missing.all(axis=(0, 1)).any():
        land = missing.all(axis=(0, 1))
    times = None
    if time_dim is not None:
        times = _decoded_times(ds, time_var, path)
        if len(times) > 1 and not (np.diff(times) > np.timedelta64(0, "ns")).all():
            raise ForcingError(f"{path}: times of {time_var!r} are not increasing")
        if len(times) == 1:
            times = None
    return CFGrid(path, (u_name, v_name), times, lat, lon, uv, land, origin_deg)


def _decoded_times(ds: Any, d: str, path: str) -> np.ndarray:
    """``[T]`` datetime64[ns] of the time coordinate ``d``: as xarray decoded it on opening, or decoded here
    alone where the file was opened undecoded (another variable's time units failed); one line naming the
    units where they do not decode to dates."""
    times = np.asarray(ds[d].values)
    if not np.issubdtype(times.dtype, np.datetime64) and d in ds.variables:
        import xarray as xr

        try:
            times = np.asarray(xr.decode_cf(ds[[d]])[d].values)
        except Exception:  # noqa: BLE001 - xarray's reasons vary; the units are what the user can fix
            pass
    if not np.issubdtype(times.dtype, np.datetime64):
        units, cal = _attr(ds, d, "units"), _attr(ds, d, "calendar")
        detail = f"units {units!r}" + (f", calendar {cal!r}" if cal not in ("", *_CALENDARS) else "")
        raise ForcingError(
            f"{path}: time {d!r} could not be decoded to dates ({detail}); CF times are '<unit> since <date>' "
            "(UTC unless the units give an offset) in the standard calendar, e.g. 'hours since 2024-07-01 00:00:00'"
        )
    return times.astype("datetime64[ns]")


_CALENDARS = ("standard", "gregorian", "proleptic_gregorian")


def _attr(ds: Any, name: str, attr: str) -> str:
    if name not in ds.variables:
        return ""
    return str(ds[name].attrs.get(attr, "")).strip().lower()


def _components(ds: Any, path: str, q: Quantity) -> tuple[str, str]:
    by_standard: dict[str, str] = {}
    for name, var in ds.data_vars.items():
        sn = str(var.attrs.get("standard_name", "")).strip()
        by_standard.setdefault(sn, str(name))
    for east, north in q.standard_names:
        if east in by_standard and north in by_standard:
            return by_standard[east], by_standard[north]
    lower = {str(n).lower(): str(n) for n in ds.data_vars}
    for east, north in q.names:
        if east.lower() in lower and north.lower() in lower:
            return lower[east.lower()], lower[north.lower()]
    wanted = " or ".join(f"{a}/{b}" for a, b in q.standard_names)
    names = ", ".join(f"{a}/{b}" for a, b in q.names)
    have = ", ".join(str(n) for n in ds.data_vars) or "none"
    raise ForcingError(
        f"{path}: no {q.name} components: looked for standard_name {wanted}, then variables {names}; "
        f"the file's variables: {have}"
    )


def _horizontal(ds: Any, u: Any, path: str) -> tuple[str, str]:
    lat_dim = lon_dim = None
    for d in u.dims:
        sn, units = _attr(ds, d, "standard_name"), _attr(ds, d, "units").replace(" ", "")
        if sn == "latitude" or units in _LAT_UNITS or d.lower() in _LAT_NAMES:
            lat_dim = d
        elif sn == "longitude" or units in _LON_UNITS or d.lower() in _LON_NAMES:
            lon_dim = d
    if lat_dim is None or lon_dim is None or lat_dim not in ds.variables or lon_dim not in ds.variables:
        two_d = [n for n in ds.variables if str(n).lower() in _LAT_NAMES + _LON_NAMES and ds[n].ndim == 2]
        how = (
            f"its latitude and longitude are 2-D ({', '.join(map(str, two_d))}): regrid it to a regular "
            "lat/lon grid first (e.g. cdo remapbil)"
            if two_d
            else f"{u.name} has no latitude and longitude dimensions with 1-D coordinates (dims {u.dims})"
        )
        raise ForcingError(f"{path}: needs a regular latitude/longitude grid: {how}")
    return lat_dim, lon_dim


def _is_time(ds: Any, d: str) -> bool:
    if d not in ds.variables:
        return d.lower() in ("time", "t")
    var = ds[d]
    return (
        np.issubdtype(var.dtype, np.datetime64)
        or _attr(ds, d, "standard_name") == "time"
        or _attr(ds, d, "axis") == "t"
        or d.lower() in ("time", "t", "valid_time")
        or " since " in _attr(ds, d, "units")  # undecoded (see _decoded_times): CF's "<unit> since <date>"
    )


def _valid_time(ds: Any, d: str) -> str | None:
    """The coordinate along dimension ``d`` (not ``d``'s own) that holds its times, if any: how cfgrib writes
    a forecast's steps (``step``, a timedelta, with ``valid_time(step)``, the dates)."""
    for name, c in ds.coords.items():
        if name == d or c.dims != (d,):
            continue
        sn = str(c.attrs.get("standard_name", "")).strip().lower()
        if np.issubdtype(c.dtype, np.datetime64) or sn == "time" or str(name).lower() == "valid_time":
            return str(name)
    return None


def _is_ensemble(ds: Any, d: str) -> bool:
    return d.lower() in ENSEMBLE_DIMS or _attr(ds, d, "standard_name") == "realization"


def _level(ds: Any, d: str, level_m: float) -> int:
    """The index of the level nearest ``level_m`` (depths and heights alike, by absolute value); the first
    where the dimension has no coordinate values."""
    if d not in ds.variables:
        return 0
    z = np.abs(np.asarray(ds[d].values, dtype=np.float64))
    return int(np.nanargmin(np.abs(z - level_m))) if z.size and np.isfinite(z).any() else 0


def _window(
    lat: np.ndarray, lon: np.ndarray, origin_deg: tuple[float, float], path: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The rows and columns within :data:`WINDOW_M` of the origin (one node beyond, so the edge cells are
    whole), in ascending order of latitude and of longitude unwrapped about the origin."""
    lat0, lon0 = origin_deg
    if lat.ndim != 1 or lon.ndim != 1 or len(lat) < 2 or len(lon) < 2:
        raise ForcingError(
            f"{path}: needs at least 2 latitudes and 2 longitudes (has {lat.size} x {lon.size})"
        )
    if not (np.isfinite(lat).all() and np.isfinite(lon).all()):
        raise ForcingError(f"{path}: latitude or longitude coordinates hold missing values")
    rel = (lon - lon0 + 180.0) % 360.0 - 180.0  # 0..360 and -180..180 grids alike
    d_lat = WINDOW_M / _EARTH_M_PER_DEG
    d_lon = WINDOW_M / (_EARTH_M_PER_DEG * max(math.cos(math.radians(lat0)), 0.05))
    rows = _with_margin(np.argsort(lat, kind="stable"), lat, lat0 - d_lat, lat0 + d_lat)
    cols = _with_margin(np.argsort(rel, kind="stable"), rel, -d_lon, d_lon)
    if len(rows) < 2 or len(cols) < 2:
        raise ForcingError(
            f"{path}: its grid (lat {lat.min():g}..{lat.max():g}, lon {lon.min():g}..{lon.max():g}) lies farther "
            f"than {WINDOW_M / 1000:g} km from the run's origin ({lat0:g}, {lon0:g})"
        )
    lat_w, rel_w = lat[rows], rel[cols]
    if not (np.diff(lat_w) > 0).all() or not (np.diff(rel_w) > 0).all():
        raise ForcingError(f"{path}: latitudes or longitudes repeat")
    return rows, cols, lat_w, lon0 + rel_w


def _with_margin(order: np.ndarray, values: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """The indices ``order`` (ascending ``values``) whose values lie in ``[lo, hi]``, plus one on each side."""
    v = values[order]
    a = max(int(np.searchsorted(v, lo, side="left")) - 1, 0)
    b = min(int(np.searchsorted(v, hi, side="right")) + 1, len(v))
    return order[a:b]


def _speed_scale(var: Any, path: str) -> float:
    units = str(var.attrs.get("units", "")).strip().lower()
    if units not in _SPEED_UNITS:
        raise ForcingError(f"{path}: {var.name} is in {units!r}; the reader takes m/s, cm/s, knots or km/h")
    return _SPEED_UNITS[units]


def _mask_rule(name: str, var: Any) -> tuple[str, float] | None:
    """How a variable marks land, if it is a land mask: ``("land", v)`` (land where the value is ``v``),
    ``("above", 0.5)`` (land above it) or ``("below", 0.5)`` (land below it: a sea mask); None otherwise."""
    sn = str(var.attrs.get("standard_name", "")).strip().lower()
    low = name.lower()
    if sn == "land_binary_mask" or (not sn and low in ("land_binary_mask", "lsm", "landmask", "land_mask")):
        return ("above", 0.5)
    if sn == "sea_binary_mask":
        return ("below", 0.5)
    if low in ("mask", "tmask"):
        land_value = _flag_value(var, "land")
        return ("land", land_value) if land_value is not None else ("below", 0.5)  # CMEMS, NEMO: 1 sea
    return None


def _land_mask(
    ds: Any, path: str, dims: dict[str, str], rows: np.ndarray, cols: np.ndarray, pick: dict[str, int]
) -> np.ndarray | None:
    """``[Y, X]`` bool from the file's mask variable (see the module docstring), or None without one; a
    missing value is sea."""
    for name, var in ds.data_vars.items():
        rule = _mask_rule(str(name), var)
        if rule is None:
            continue
        lat_dim, lon_dim = dims["lat"], dims["lon"]
        if lat_dim not in var.dims or lon_dim not in var.dims:
            raise ForcingError(
                f"{path}: the land mask {name!r} is not on the velocities' grid ({lat_dim}, {lon_dim})"
            )
        sel: dict[str, Any] = {d: pick.get(d, 0) for d in var.dims if d not in (lat_dim, lon_dim)}
        sel.update({lat_dim: rows, lon_dim: cols})
        a = var.isel(sel).transpose(lat_dim, lon_dim).values.astype(np.float64)
        kind, x = rule
        with np.errstate(invalid="ignore"):
            if kind == "land":
                return np.isclose(a, x)
            return a > x if kind == "above" else a < x
    return None


def _flag_value(var: Any, meaning: str) -> float | None:
    meanings = str(var.attrs.get("flag_meanings", "")).split()
    values = np.atleast_1d(var.attrs.get("flag_values", []))
    if meaning in meanings and len(values) == len(meanings):
        return float(values[meanings.index(meaning)])
    return None
