"""A SAR case's forcing: the ``[sar.forcing]`` table, the readers it opens, and what a drift draws from them.

A case drifts in the synthetic fields of ``[sar.wind]`` and ``[sar.current]`` unless ``[sar.forcing]`` names
forecast files (CF-NetCDF) for either (:mod:`seasar.sitl.readers`; docs/forcing.md). :func:`open_forcing`
opens the pair of readers in the case's frame (``case.frame``, which the scenario gives every case) and time:
seconds from the search start, which a case on the earth gives in UTC (``search_start_utc``); a case in local
metres takes the distress to be the latest first time of its files. :func:`check_forcing` is what loading a
scenario checks (one :class:`seasar.sitl.readers.base.ForcingError` line each): the files readable and
holding the quantity, the case's time from the distress to the end of the run inside their times, the datum
inside their grids and at sea.

An ensemble file is the forecast's uncertainty: :func:`truth_members` gives the survivors the one member
they drift in (drawn by the run's seed), :func:`draw_members` each planner's particle its own.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from seasar.sitl.configlib import documented
from seasar.sitl.readers.base import Forcing, ForcingError, Reader
from seasar.sitl.readers.cf import CFGrid, read_cf
from seasar.sitl.readers.synthetic import SyntheticReader

_TRUTH_SALT = 0x7A07  # the survivors' ensemble member, a stream apart from the world's others
QUANTITIES = ("wind", "current")


@dataclass(frozen=True)
class ForcingFiles:
    """Forecast files of the wind and the current (CF-NetCDF; docs/forcing.md) in place of the synthetic
    ``[sar.wind]`` and ``[sar.current]``; either may be given alone."""

    wind: str = documented(
        "",
        "CF-NetCDF file of the wind 10 m above the sea (eastward_wind/northward_wind, x_wind/y_wind or u10/v10; "
        "an ensemble dimension is the forecast's spread), relative to the scenario file; empty: [sar.wind]",
    )
    current: str = documented(
        "",
        "CF-NetCDF file of the surface current (eastward_/northward_sea_water_velocity or uo/vo, with a land "
        "mask where it has one), relative to the scenario file; empty: [sar.current]",
    )

    def path(self, quantity: str) -> str:
        return getattr(self, quantity)

    @property
    def given(self) -> tuple[str, ...]:
        """The quantities that come from a file."""
        return tuple(q for q in QUANTITIES if self.path(q))


def resolve_paths(data: dict[str, Any], base: Path) -> dict[str, Any]:
    """A parsed scenario file with ``[sar.forcing]``'s relative paths made absolute against ``base`` (the
    scenario file's folder), so the scenario reads the same files wherever it is loaded from or saved to.
    Anything malformed is left for the loader to name."""
    sar = data.get("sar")
    forcing = sar.get("forcing") if isinstance(sar, dict) else None
    if not isinstance(forcing, dict):
        return data
    resolved = dict(forcing)
    for q in QUANTITIES:
        v = forcing.get(q)
        if isinstance(v, str) and v:
            path = Path(v).expanduser()  # "~/forecasts/wind.nc" is the user's home, as a shell reads it
            resolved[q] = str(path if path.is_absolute() else (base / path).resolve())
    return {**data, "sar": {**sar, "forcing": resolved}}


def _grids(case: Any) -> dict[str, CFGrid]:
    files, frame = case.forcing, case.frame
    if not files.given:
        return {}
    if frame is None:
        raise ForcingError(
            "sar.forcing: the case has no local frame (a case opens its files in its scenario's)"
        )
    origin = (frame.origin_lat_deg, frame.origin_lon_deg)
    out = {}
    for q in files.given:
        try:
            out[q] = read_cf(files.path(q), q, origin)
        except ForcingError as e:
            raise ForcingError(f"sar.forcing.{q}: {e}") from None
    return out


def forcing_epoch(case: Any, grids: dict[str, CFGrid]) -> np.datetime64 | None:
    """UTC of the search start: the case's ``search_start_utc``, else the latest first time of the files
    plus the time since the distress (the distress at the forecast's start); None when no file has times."""
    start_ns = case.search_start_ns
    if start_ns is not None:
        return np.datetime64(int(start_ns), "ns")
    firsts = [g.times[0] for g in grids.values() if g.times is not None]
    if not firsts:
        return None
    return max(firsts) + np.timedelta64(int(round(case.since_distress_s * 1e9)), "ns")


def open_forcing(case: Any, size_m: float) -> Forcing:
    """The (wind, current) readers of ``case`` (a :class:`seasar.sitl.sar.SARCase`): its files where
    ``[sar.forcing]`` names them, else its synthetic fields laid over an area of ``size_m``."""
    grids = _grids(case)
    epoch = forcing_epoch(case, grids) if grids else None
    readers: list[Reader] = []
    for q in QUANTITIES:
        if q in grids:
            readers.append(grids[q].reader(epoch, case.frame))
        else:
            readers.append(SyntheticReader(getattr(case, q).build(size_m)))
    return Forcing(*readers)


def check_forcing(case: Any, size_m: float, duration_s: float) -> None:
    """Refuse forcing that cannot drive ``case`` for a run of ``duration_s`` (see the module docstring): one
    :class:`ForcingError` line naming the key, the file and what is wrong."""
    if not case.forcing.given:
        return
    grids = _grids(case)
    epoch = forcing_epoch(case, grids)
    forcing = open_forcing(case, size_m)
    t0, t1 = -case.since_distress_s, float(duration_s)
    datum = np.asarray(case.datum_m, dtype=np.float64)[None, :]
    for q in case.forcing.given:
        r = forcing.wind_reader if q == "wind" else forcing.current_reader
        a, b = r.time_range_s
        key = f"sar.forcing.{q}: {r.source}"
        if a > t0 + 1e-6 or b < t1 - 1e-6:
            raise ForcingError(
                f"{key}: covers {_utc(epoch, a)} to {_utc(epoch, b)}; the case needs {_utc(epoch, t0)} to "
                f"{_utc(epoch, t1)} (the distress to the end of the run)"
            )
        t_in = min(max(0.0, a), b)
        if not r.covers(t_in, datum)[0]:
            lat, lon = r.geodetic(datum)
            la0, la1, lo0, lo1 = r.extent_deg
            raise ForcingError(
                f"{key}: the datum ({lat[0]:.4f}, {lon[0]:.4f}) lies outside its grid (lat {la0:g} to {la1:g}, "
                f"lon {lo0:g} to {lo1:g})"
            )
        land = r.land(datum)
        if land is not None and land[0]:
            raise ForcingError(f"{key}: the datum lies on land by the file's land mask")
        corners = np.array([[0.0, 0.0], [0.0, size_m], [size_m, 0.0], [size_m, size_m]])
        outside = ~r.covers(t_in, corners)
        if outside.any():  # particles there would drift in the edge's values, unsaid
            lat, lon = r.geodetic(corners[outside])
            la0, la1, lo0, lo1 = r.extent_deg
            where = ", ".join(f"({a:.4f}, {o:.4f})" for a, o in zip(lat, lon, strict=True))
            raise ForcingError(
                f"{key}: the search area reaches beyond its grid (lat {la0:g} to {la1:g}, lon {lo0:g} to "
                f"{lo1:g}) at the corner(s) {where}; give a file that covers the whole area"
            )


def _utc(epoch: np.datetime64 | None, t_s: float) -> str:
    if epoch is None or not np.isfinite(t_s):
        return "any time" if not np.isfinite(t_s) else f"t = {t_s:+.0f} s"
    t = epoch + np.timedelta64(int(round(t_s * 1e9)), "ns")
    return f"{np.datetime_as_string(t, unit='m')}Z"


@dataclass(frozen=True)
class Members:
    """The ensemble member each object drifts in, per quantity: ``[N]`` ints, or None where the reader has
    no ensemble."""

    wind: np.ndarray | None = None
    current: np.ndarray | None = None

    def take(self, idx: np.ndarray) -> Members:
        pick = [None if m is None else m[idx] for m in (self.wind, self.current)]
        return Members(*pick)

    @classmethod
    def concatenate(cls, parts: list[Members]) -> Members:
        out = []
        for q in QUANTITIES:
            arrays = [getattr(p, q) for p in parts]
            out.append(None if any(a is None for a in arrays) else np.concatenate(arrays))
        return cls(*out)


def draw_members(forcing: Forcing, rng: np.random.Generator, n: int) -> Members:
    """Each of ``n`` particles a member of every ensemble reader, uniformly (a planner's spread)."""
    draws = []
    for r in (forcing.wind_reader, forcing.current_reader):
        draws.append(rng.integers(0, r.members, size=n) if r.members > 1 else None)
    return Members(*draws)


def truth_members(forcing: Forcing, seed: int, n: int) -> Members:
    """The member the ``n`` survivors of the run of ``seed`` drift in, one per ensemble reader, drawn by the
    seed (the truth is one of the ensemble's forecasts, which the planners do not know)."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, _TRUTH_SALT]))
    draws = []
    for r in (forcing.wind_reader, forcing.current_reader):
        draws.append(np.full(n, int(rng.integers(0, r.members))) if r.members > 1 else None)
    return Members(*draws)
