"""A forecast on a latitude/longitude grid as a reader: bilinear in space, linear in time, pure numpy.

The grid is what :mod:`seasar.sitl.readers.cf` reads from a CF-NetCDF file (or what a test builds): 1-D
latitudes and longitudes (ascending, the longitudes continuous about the run's origin), times in seconds
from the search start (or none: constant in time), the vector ``uv [T, M, Y, X, 2]`` (north, east) m/s with
``M`` ensemble members (1 without an ensemble), and optionally a land mask ``[Y, X]``.

A query locates the particles first (:meth:`GridReader.locate`): their local metres to fractional grid
indices, in one multiply-add per axis where the frame's conversion is affine and the axes evenly spaced (the
two maps folded into one), else through latitude and longitude (the frame's conversion or its mesh, below,
then ``np.interp`` on an uneven axis). Each cell's bilinear form ``a + b wx + (c + d wx) wy`` is tabled per time
step and the two steps about ``t_s`` blended once for the whole grid (kept for the next query at the same
time: a drift asks for the same time once per step), so a value costs four gathers by the particle's cell and
a few passes over ``N`` whatever the grid's size. One location serves the value and the land flag
(:meth:`GridReader.at_points`, :meth:`GridReader.land_points`). Outside the grid a particle takes the nearest
edge's value and outside the time range the nearest time's (:meth:`GridReader.covers` says where the data
are); the land mask is read at the nearest node (a cell is land or sea as a whole).

A frame whose conversion is not the flat one (the tangent plane, tens of microseconds a point) is sampled
once on a mesh of local metres over the grid (:class:`GeodeticMesh`, at most 256 x 256 nodes, cached per
frame and grid) and read bilinearly there: the error is the conversion's curvature over a mesh cell, a few
centimetres at most, against a forecast grid's kilometres.
"""

from __future__ import annotations

import bisect
import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from seasar.sitl.geo import geodetic_from_ned


class GridReader:
    """One vector quantity on a lat/lon grid (see the module docstring)."""

    def __init__(
        self,
        source: str,
        origin_deg: tuple[float, float],
        lat_deg: np.ndarray,
        lon_deg: np.ndarray,
        t_s: np.ndarray | None,
        uv_m_s: np.ndarray,
        land: np.ndarray | None = None,
        frame: Any = None,
    ) -> None:
        """``lat_deg [Y]``, ``lon_deg [X]`` ascending (``Y, X >= 2``); ``t_s [T]`` ascending or None (then
        ``T = 1``); ``uv_m_s [T, M, Y, X, 2]`` (north, east), finite, or the same as complex ``north + i east``
        ``[T, M, Y, X]`` (taken as it is, not copied: how a file's grid is shared by the readers opened on
        it); ``land [Y, X]`` bool or None;
        ``frame``: the run's local frame (:class:`seasar.sitl.geo.LocalFrame`: ``origin_lat_deg``,
        ``origin_lon_deg``, ``method``, ``geodetic(north_m, east_m)``), whose origin then replaces
        ``origin_deg``; None: the flat conversion about ``origin_deg``."""
        self.source = source
        if frame is not None:
            origin_deg = (frame.origin_lat_deg, frame.origin_lon_deg)
        self.origin_deg = (float(origin_deg[0]), float(origin_deg[1]))
        self.frame = frame
        self.lat_deg = np.asarray(lat_deg, dtype=np.float64)
        self.lon_deg = np.asarray(lon_deg, dtype=np.float64)
        ny, nx = len(self.lat_deg), len(self.lon_deg)
        # [T, M, Y, X] complex: north + i east, so that one gather fetches both components of a node
        if np.iscomplexobj(uv_m_s):
            packed = np.asarray(uv_m_s)
        else:
            uv = np.asarray(uv_m_s, dtype=np.float64)
            if uv.shape[-1:] != (2,):
                raise ValueError(f"uv_m_s must end in (north, east), got {uv.shape}")
            packed = uv[..., 0] + 1j * uv[..., 1]
        if packed.ndim != 4 or packed.shape[2:] != (ny, nx) or ny < 2 or nx < 2:
            raise ValueError(
                f"uv_m_s must be [T, M, {ny}, {nx}(, 2)] with at least 2 x 2 nodes, got {packed.shape}"
            )
        self.t_s = None if t_s is None else np.asarray(t_s, dtype=np.float64)
        if self.t_s is not None and len(self.t_s) != packed.shape[0]:
            raise ValueError(f"{len(self.t_s)} times for {packed.shape[0]} steps of uv_m_s")
        self.members = int(packed.shape[1])
        self._uv = packed.reshape(packed.shape[0], self.members, ny * nx)  # [T, M, Y X]
        self._ny, self._nx = ny, nx
        self._rows = np.arange(ny, dtype=np.float64)
        self._cols = np.arange(nx, dtype=np.float64)
        self._lat_step = _regular_step(self.lat_deg)  # evenly spaced axes: an index is arithmetic
        self._lon_step = _regular_step(self.lon_deg)
        self._affine = _affine_map(self._convert)  # a linear conversion (the flat frame): two multiply-adds
        self._mesh = None if self._affine is not None else GeodeticMesh.over(frame, self.extent_deg)
        self.land_mask = None if land is None or not np.any(land) else np.asarray(land, dtype=bool)
        self.has_land = self.land_mask is not None
        self._fold = _fold_index_map(self._affine, self.lat_deg, self.lon_deg, self._lat_step, self._lon_step)
        self._slices: dict[tuple[int, bool], np.ndarray] = {}  # time steps' bilinear forms, by (k, mean)
        self._coef_t: float | None = None
        self._t_list = [] if self.t_s is None else self.t_s.tolist()  # for bisect, cheaper than numpy's
        self._coef: dict[tuple[bool, int], np.ndarray] = {}  # at _coef_t, by (mean, bytes per float)

    # -- what it covers ------------------------------------------------------------------------------
    @property
    def time_range_s(self) -> tuple[float, float]:
        if self.t_s is None or len(self.t_s) == 1:
            return (-math.inf, math.inf)
        return (float(self.t_s[0]), float(self.t_s[-1]))

    @property
    def extent_deg(self) -> tuple[float, float, float, float]:
        """``(lat_min, lat_max, lon_min, lon_max)`` of the grid's nodes."""
        return (
            float(self.lat_deg[0]),
            float(self.lat_deg[-1]),
            float(self.lon_deg[0]),
            float(self.lon_deg[-1]),
        )

    def _convert(self, north_m: np.ndarray, east_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The frame's own conversion (exact, whatever it costs), the longitudes continuous about the origin."""
        lat0, lon0 = self.origin_deg
        if self.frame is not None:
            lat, lon = self.frame.geodetic(north_m, east_m)
        else:
            lat, lon = geodetic_from_ned(north_m, east_m, lat0, lon0)
        lon = lon0 + (np.asarray(lon, dtype=np.float64) - lon0 + 180.0) % 360.0 - 180.0
        return np.asarray(lat, dtype=np.float64), lon

    def geodetic(self, pos_m: np.ndarray, exact_beyond: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(lat, lon) degrees ``[N]`` of local positions ``[N, 2]``, the longitudes continuous about the
        origin: by the frame's affine map where its conversion is linear, else read off its mesh, and a
        point beyond the mesh by the frame's exact conversion (``exact_beyond``; the queries, which clamp to
        the grid anyway, take the mesh's edge and skip the check)."""
        n, e = pos_m[:, 0], pos_m[:, 1]
        if self._affine is not None:
            (a0, an, ae), (b0, bn, be) = self._affine
            return a0 + n * an + e * ae, b0 + n * bn + e * be
        assert self._mesh is not None
        return self._mesh.geodetic(pos_m, exact_beyond)

    def _inside(self, lat: np.ndarray, lon: np.ndarray) -> np.ndarray:
        """``[N]`` bool: within the grid's nodes (to a hundred-millionth of a degree, a millimetre)."""
        la0, la1, lo0, lo1 = self.extent_deg
        eps = 1e-8
        return (lat >= la0 - eps) & (lat <= la1 + eps) & (lon >= lo0 - eps) & (lon <= lo1 + eps)

    def covers(self, t_s: float, pos_m: np.ndarray) -> np.ndarray:
        t0, t1 = self.time_range_s
        lat, lon = self.geodetic(pos_m)
        inside = self._inside(lat, lon)
        return inside & (t0 <= t_s <= t1)

    # -- values --------------------------------------------------------------------------------------
    def _fractional(self, pos_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fractional (row, column) ``[N]`` each, clamped to the grid."""
        lat, lon = self.geodetic(pos_m, exact_beyond=False)
        return _index(lat, self.lat_deg, self._rows, self._lat_step), _index(
            lon, self.lon_deg, self._cols, self._lon_step
        )

    def _slice(self, k: int, mean: bool) -> np.ndarray:
        """``[4, K (Y - 1)(X - 1)]`` complex: the cells' bilinear forms (see :meth:`at_points`) of time step
        ``k``, of every member in turn (``K = M``) or of the ensemble mean (``mean``, ``K = 1``); the last few
        kept (a drift moves through the steps in order)."""
        key = (k, mean)
        if key not in self._slices:
            grid = self._uv[k]  # [M, Y X]
            if mean:
                grid = grid.mean(0)[None] if self.members > 1 else grid[:1]
            if len(self._slices) >= 4:
                del self._slices[next(iter(self._slices))]  # the oldest
            self._slices[key] = _cell_coefficients(grid.reshape(len(grid), self._ny, self._nx))
        return self._slices[key]

    def _coefficients(self, t_s: float, mean: bool, dtype: Any) -> np.ndarray:
        """:meth:`_slice`'s forms at ``t_s``, linear between the two time steps about it (held past the
        ends), complex of ``dtype``'s precision; kept for the time (a drift asks for each time once per
        quantity)."""
        if self._coef_t != t_s:
            self._coef_t, self._coef = t_s, {}
        key = (mean, np.dtype(dtype).itemsize)
        if key not in self._coef:
            ts = self.t_s
            if ts is None or len(ts) == 1:
                coef = self._slice(0, mean)
            else:
                tl = self._t_list
                k = min(max(bisect.bisect_right(tl, t_s) - 1, 0), len(tl) - 2)
                w = min(max((t_s - tl[k]) / (tl[k + 1] - tl[k]), 0.0), 1.0)
                if w == 0.0 or w == 1.0:
                    coef = self._slice(k + int(w), mean)
                else:
                    coef = self._slice(k, mean) * (1.0 - w) + self._slice(k + 1, mean) * w
            self._coef[key] = coef.astype(np.complex64) if key[1] == 4 else coef
        return self._coef[key]

    def locate(self, pos_m: np.ndarray, dtype: Any = np.float64) -> GridPoints:
        """Where positions ``[N, 2]`` lie on the grid, for :meth:`at_points` and :meth:`land_points` (one
        conversion for both, and for any time). ``dtype`` float32: the fractions and the values in single
        precision (half the bytes a query moves; a fraction then within about 1e-6 of a cell, a value within
        float32's rounding, 1e-7 of it); the default float64 is :meth:`at`'s and :meth:`land`'s."""
        if self._fold is not None:  # an affine frame and evenly spaced axes: the index is affine in metres
            fy, iny = _folded(pos_m, self._fold[0], self._ny, self.has_land, dtype)
            fx, inx = _folded(pos_m, self._fold[1], self._nx, self.has_land, dtype)
            inside = None if iny is None or inx is None else iny & inx
        else:
            lat, lon = self.geodetic(pos_m, exact_beyond=False)  # beyond the mesh is beyond the grid: sea
            fy = _index(lat, self.lat_deg, self._rows, self._lat_step).astype(dtype, copy=False)
            fx = _index(lon, self.lon_deg, self._cols, self._lon_step).astype(dtype, copy=False)
            inside = self._inside(lat, lon) if self.has_land else None
        rows, cols = np.floor(fy), np.floor(fx)  # fy, fx clamped to the grid: the south-west node
        np.minimum(rows, self._ny - 2, out=rows)  # (the last row and column: the last cell's far side)
        np.minimum(cols, self._nx - 2, out=cols)
        cell = rows.astype(np.int64) * (self._nx - 1)
        cell += cols.astype(np.int64)
        return GridPoints(cell, fy - rows, fx - cols, fy, fx, inside)

    def at(self, t_s: float, pos_m: np.ndarray, member: np.ndarray | None = None) -> np.ndarray:
        return self.at_points(t_s, self.locate(pos_m), member)

    def at_points(self, t_s: float, pts: GridPoints, member: np.ndarray | None = None) -> np.ndarray:
        """:meth:`at` at located positions: a cell's value is ``a + b wx + (c + d wx) wy`` of its four
        corners' (``a`` the south-west one, ``b, c, d`` the differences), four gathers by the cell fetch all
        it needs."""
        mean = member is None or self.members == 1
        table = self._coefficients(t_s, mean, pts.wx.dtype)
        cell = pts.cell
        if not mean:
            cell = np.asarray(member, dtype=np.int64) * ((self._ny - 1) * (self._nx - 1)) + cell
        wx, wy = pts.wx, pts.wy
        v = table[3].take(cell)
        v *= wx
        v += table[2].take(cell)
        v *= wy
        v += table[0].take(cell)
        b = table[1].take(cell)
        b *= wx
        v += b  # [N] complex, north + i east
        return v.view(wx.dtype).reshape(len(v), 2)  # (north, east): the real and imaginary parts

    def parts(self, t_s: float, pos_m: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """A forecast error turns the whole vector of a gridded forecast (there is no uniform part to tell
        apart): ``(at(t_s, pos_m), None)``."""
        return self.at(t_s, pos_m), None

    def land(self, pos_m: np.ndarray) -> np.ndarray | None:
        if self.land_mask is None:
            return None
        return self.land_points(self.locate(pos_m))

    def land_points(self, pts: GridPoints) -> np.ndarray | None:
        """:meth:`land` at located positions: the mask at the nearest node, sea outside the grid."""
        if self.land_mask is None:
            return None
        assert pts.inside is not None  # a reader with a mask locates with it
        node = np.rint(pts.fy).astype(np.int64) * self._nx
        node += np.rint(pts.fx).astype(np.int64)
        hit = self.land_mask.reshape(-1).take(node)
        hit &= pts.inside
        return hit


@dataclass(frozen=True)
class GridPoints:
    """Positions located on a :class:`GridReader`'s grid (:meth:`GridReader.locate`): ``[N]`` each."""

    cell: np.ndarray  # the cell (row of south-west nodes, ``i (X - 1) + j``), int64
    wy: np.ndarray  # the fraction of the way to the cell's northern nodes
    wx: np.ndarray  # to its eastern ones
    fy: np.ndarray  # the fractional row, clamped to the grid
    fx: np.ndarray  # the fractional column
    inside: np.ndarray | None  # within the grid's nodes (only where the reader has a land mask)


def _cell_coefficients(grid: np.ndarray) -> np.ndarray:
    """``[K, Y, X]`` complex node values: ``[4, K (Y - 1)(X - 1)]``, each cell's ``(a, b, c, d)`` with
    ``a`` its south-west node, ``b`` the step east, ``c`` north, ``d`` the cross term."""
    a = grid[:, :-1, :-1]
    b = grid[:, :-1, 1:] - a
    c = grid[:, 1:, :-1] - a
    d = grid[:, 1:, 1:] - grid[:, 1:, :-1] - b
    return np.stack([a.reshape(-1), b.reshape(-1), c.reshape(-1), d.reshape(-1)])


def _fold_index_map(
    affine: Any, lat: np.ndarray, lon: np.ndarray, lat_step: float | None, lon_step: float | None
) -> Any:
    """``((row0, drow/dn, drow/de), (col0, dcol/dn, dcol/de))``: the fractional grid index of local metres
    where the frame's conversion is affine and both axes evenly spaced, else None."""
    if affine is None or lat_step is None or lon_step is None:
        return None
    out = []
    for (c0, cn, ce), axis0, step in ((affine[0], lat[0], lat_step), (affine[1], lon[0], lon_step)):
        out.append((float((c0 - axis0) / step), float(cn / step), float(ce / step), 1e-8 / step))
    return tuple(out)


def _folded(
    pos_m: np.ndarray, fold: Any, n: int, inside: bool, dtype: Any
) -> tuple[np.ndarray, np.ndarray | None]:
    """The clamped fractional index ``[N]`` (of ``dtype``) along one axis from its folded map, and
    (``inside``) whether each position lies within the axis's nodes (to a hundred-millionth of a degree, as
    :meth:`GridReader.covers`)."""
    i0, i_n, i_e, eps = fold
    if i_n != 0.0:  # (the flat frame's north moves only the row, its east only the column)
        raw = np.multiply(pos_m[:, 0], i_n, dtype=dtype)
        if i_e != 0.0:
            raw += np.multiply(pos_m[:, 1], i_e, dtype=dtype)
    else:
        raw = np.multiply(pos_m[:, 1], i_e, dtype=dtype)
    raw += i0
    within = None
    if inside:
        within = raw >= -eps
        within &= raw <= n - 1.0 + eps
    np.maximum(raw, 0.0, out=raw)  # (the ufuncs: np.clip's wrapper costs more than they do on a few points)
    return np.minimum(raw, n - 1.0, out=raw), within


REGULAR_TOLERANCE = 1e-4  # of a step: what float32 coordinates (about 2e-6 degrees) leave of an even grid


def _regular_step(axis: np.ndarray) -> float | None:
    """The step of an evenly spaced axis (first to last over the intervals), or None."""
    steps = np.diff(axis)
    step = (axis[-1] - axis[0]) / (len(axis) - 1)
    return float(step) if np.abs(steps - step).max() <= REGULAR_TOLERANCE * step else None


def _index(x: np.ndarray, axis: np.ndarray, ramp: np.ndarray, step: float | None) -> np.ndarray:
    """The fractional index of ``x`` on ``axis`` (ascending), clamped to ``[0, len - 1]``: arithmetic on an
    evenly spaced axis, ``np.interp`` on another."""
    if step is None:
        return np.interp(x, axis, ramp)
    return np.clip((x - axis[0]) * (1.0 / step), 0.0, len(axis) - 1.0)


def _affine_map(convert: Any) -> tuple[tuple[float, float, float], tuple[float, float, float]] | None:
    """``((lat0, dlat/dn, dlat/de), (lon0, dlon/dn, dlon/de))`` when ``convert(north, east)`` is affine (to
    1e-10 degrees, a hundredth of a millimetre, over 200 km), else None."""
    probe_n = np.array([0.0, 1000.0, 0.0, 150_000.0, -120_000.0])
    probe_e = np.array([0.0, 0.0, 1000.0, -130_000.0, 90_000.0])
    lat, lon = convert(probe_n, probe_e)
    rows = []
    for v in (lat, lon):
        c = (float(v[0]), (v[1] - v[0]) / 1000.0, (v[2] - v[0]) / 1000.0)
        if np.abs(c[0] + probe_n * c[1] + probe_e * c[2] - v).max() > 1e-10:
            return None
        rows.append(c)
    return rows[0], rows[1]


class GeodeticMesh:
    """A frame's ``geodetic(north_m, east_m)`` sampled on a regular mesh of local metres and read bilinearly
    (see the module docstring): ``[Ny, Nx]`` nodes of spacing ``step_m`` from ``(north0_m, east0_m)``, over
    the local box of a lat/lon extent and a margin; beyond it, the frame's exact conversion."""

    MAX_NODES = 256  # per axis

    def __init__(self, frame: Any, extent_deg: tuple[float, float, float, float]) -> None:
        la0, la1, lo0, lo1 = extent_deg
        # the extent's outline in local metres (its edges bend in the frame: sample them)
        s = np.linspace(0.0, 1.0, 33)
        lat = np.concatenate(
            [la0 + (la1 - la0) * s, np.full(33, la1), la1 - (la1 - la0) * s, np.full(33, la0)]
        )
        lon = np.concatenate(
            [np.full(33, lo0), lo0 + (lo1 - lo0) * s, np.full(33, lo1), lo1 - (lo1 - lo0) * s]
        )
        n, e = frame.ned(lat, lon)
        n, e = np.asarray(n, dtype=np.float64), np.asarray(e, dtype=np.float64)
        span = max(n.max() - n.min(), e.max() - e.min())
        margin = 0.05 * span + 1000.0
        self.step_m = (span + 2.0 * margin) / (self.MAX_NODES - 1)
        self.north0_m, self.east0_m = n.min() - margin, e.min() - margin
        ny = min(int(math.ceil((n.max() - n.min() + 2.0 * margin) / self.step_m)) + 1, self.MAX_NODES)
        nx = min(int(math.ceil((e.max() - e.min() + 2.0 * margin) / self.step_m)) + 1, self.MAX_NODES)
        rows = self.north0_m + self.step_m * np.arange(ny)
        cols = self.east0_m + self.step_m * np.arange(nx)
        mn, me = np.meshgrid(rows, cols, indexing="ij")
        mlat, mlon = frame.geodetic(mn.ravel(), me.ravel())
        lon0 = frame.origin_lon_deg
        mlon = lon0 + (np.asarray(mlon) - lon0 + 180.0) % 360.0 - 180.0  # continuous about the origin
        self._table = np.asarray(mlat, dtype=np.float64) + 1j * mlon  # [Ny Nx]: lat + i lon
        self._ny, self._nx = ny, nx
        self._frame = frame

    @classmethod
    def over(cls, frame: Any, extent_deg: tuple[float, float, float, float]) -> GeodeticMesh:
        return _mesh_cached(frame, extent_deg)

    def geodetic(self, pos_m: np.ndarray, exact_beyond: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(lat, lon) degrees ``[N]`` of local positions ``[N, 2]``: off the mesh where it covers them; where
        it does not (a point beyond the grid and its margin), by the frame's exact conversion
        (``exact_beyond``: a message naming such a point, the datum west of the grid, must not name the mesh's
        edge), else the mesh's edge."""
        ny, nx = self._ny, self._nx
        ry = (pos_m[:, 0] - self.north0_m) / self.step_m
        rx = (pos_m[:, 1] - self.east0_m) / self.step_m
        fy, fx = np.clip(ry, 0.0, ny - 1), np.clip(rx, 0.0, nx - 1)
        i0 = np.minimum(fy.astype(np.int64), ny - 2)
        j0 = np.minimum(fx.astype(np.int64), nx - 2)
        wy, wx = fy - i0, fx - j0
        t, c = self._table, i0 * nx + j0
        v = (t[c] * (1.0 - wx) + t[c + 1] * wx) * (1.0 - wy) + (
            t[c + nx] * (1.0 - wx) + t[c + nx + 1] * wx
        ) * wy
        lat, lon = v.real, v.imag
        beyond = exact_beyond and len(ry) > 0
        if beyond and (ry.min() < 0.0 or rx.min() < 0.0 or ry.max() > ny - 1 or rx.max() > nx - 1):
            off = (fy != ry) | (fx != rx)  # (lat, lon are views of v, a fresh array: written in place)
            elat, elon = self._frame.geodetic(pos_m[off, 0], pos_m[off, 1])
            lon0 = self._frame.origin_lon_deg
            lat[off] = np.asarray(elat, dtype=np.float64)
            lon[off] = lon0 + (np.asarray(elon, dtype=np.float64) - lon0 + 180.0) % 360.0 - 180.0
        return lat, lon


@functools.lru_cache(maxsize=32)
def _mesh_cached(frame: Any, extent_deg: tuple[float, float, float, float]) -> GeodeticMesh:
    return GeodeticMesh(frame, extent_deg)
