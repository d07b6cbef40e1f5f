"""A search-and-rescue case: the datum, the objects in the water, the wind and the current, the forecast.

The scenario's ``[sar]`` table (:class:`SARCase`) is what a SAR mission coordinator knows when the search
starts: the last known position and its probable error, the time since the distress, how many people or
craft of which classes are missing, and how long they can survive. It also holds the *true* wind and
current (``[sar.wind]``, ``[sar.current]``, or the forecast files of ``[sar.forcing]``: :mod:`seasar.sitl.forcing`),
which only the simulator uses, and the size of the forecast's error (``[sar.forecast]``), from which every
planner draws the same forecast (:func:`forecast_forcing`).

Times are seconds of simulated time from the start of the search (t = 0, when the fleet starts); the
distress was :attr:`SARCase.since_distress_s` earlier. Positions are local (north, east) metres of the area.

A case is written in one of two ways (docs/geodetic-cases.md):

* **in local metres** (the paper's area and the bundled drift cases): ``datum_north_m``, ``datum_east_m``,
  ``datum_radius_m`` and ``distress_age_s``, in the area's flat frame;
* **on the earth**, as a SAR planner has it: ``datum = { lat_deg, lon_deg }`` (or ``datum_line``, a vessel's
  last known track: fixes with their UTC times), ``probable_error_nm`` (or ``_m``), ``distress_utc`` and
  ``search_start_utc`` (:mod:`seasar.sitl.utc`). Such a case flies in the tangent-plane frame
  (:mod:`seasar.sitl.geo`'s ``enu``), the scenario gives it its frame (:meth:`SARCase.in_frame`), and a
  scenario without an ``[area]`` origin lays its area over the cloud predicted for the search (:func:`lay_area_over_search`).

Lengths may be given in nautical miles and speeds in knots wherever SAR people write them (``_nm`` beside
``_m``, ``_kn`` beside ``_m_s``: one of the two, converted on loading; ``seasar.sitl.configlib``).

The survivors (:func:`draw_survivors`): positions at the distress drawn from a circular normal about the
datum whose 50 % circle is the probable error (IAMSAR's probable error of position; about a point of the
datum line, :func:`draw_datum`), a class each by the case's shares, their Leeway coefficients; then drifted
to the search start under the true fields.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from seasar.sitl.configlib import REQUIRED, ConfigError, check, documented
from seasar.sitl.forcing import ForcingFiles, Members, open_forcing
from seasar.sitl.geo import LocalFrame, geodetic_from_ned
from seasar.sitl.models.fields import Field, random_eddies
from seasar.sitl.models.leeway import (
    CLASS_NAMES,
    JIBE_PER_HOUR,
    LeewayObjects,
    draw_objects,
    drift_step,
    jibe,
)
from seasar.sitl.readers import Forcing, PerturbedReader, Reader, SyntheticReader
from seasar.sitl.utc import EXAMPLE, epoch_ns, parse_utc

SIGMA_PER_PROBABLE_ERROR = 1.0 / math.sqrt(2.0 * math.log(2.0))  # sigma = R50 / 1.1774 (circular normal)


@dataclass(frozen=True)
class FieldConfig:
    """A wind or current field (:mod:`seasar.sitl.models.fields`): a mean, seeded eddies, a tidal rotation."""

    north_m_s: float = documented(
        0.0, "Mean of the field, north component (where it flows to)", also=("north_kn",)
    )
    east_m_s: float = documented(0.0, "Mean of the field, east component", also=("east_kn",))
    eddies: int = documented(0, "Gaussian eddies over the area, placed by eddy_seed (0-100)", "count")
    eddy_speed_m_s: float = documented(
        0.3, "Peak speed of an eddy (each drawn from 0.5-1 times it)", also=("eddy_speed_kn",)
    )
    eddy_radius_m: float = documented(2000.0, "Radius of an eddy (each drawn from 0.6-1.4 times it)")
    eddy_seed: int = documented(0, "Seed of the eddies' centres, sizes and senses of rotation", "seed")
    tide_m_s: float = documented(
        0.0, "Speed of the rotary tidal part, turning clockwise once a tidal period", also=("tide_kn",)
    )
    tide_period_s: float = documented(12.4206 * 3600.0, "Period of the tide (M2: 12.42 h)")
    tide_phase_deg: float = documented(0.0, "Compass bearing of the tidal part at the start of the search")

    def __post_init__(self) -> None:
        check(0 <= self.eddies <= 100, "eddies", "must be between 0 and 100")
        check(self.eddy_radius_m > 0, "eddy_radius_m", "must be > 0")
        check(self.tide_period_s > 0, "tide_period_s", "must be > 0")
        for name in ("north_m_s", "east_m_s", "eddy_speed_m_s", "tide_m_s"):
            check(abs(getattr(self, name)) <= 60.0, name, "must lie in [-60, 60] m/s")

    def build(self, size_m: float) -> Field:
        rng = np.random.default_rng(self.eddy_seed)
        eddies = random_eddies(rng, self.eddies, size_m, self.eddy_radius_m, self.eddy_speed_m_s)
        return Field(
            (self.north_m_s, self.east_m_s), eddies, self.tide_m_s, self.tide_period_s, self.tide_phase_deg
        )


@dataclass(frozen=True)
class ForecastError:
    """How far the forecast a planner gets is off the truth: the wind's mean turned by N(0, dir_sd) and
    every part scaled by 1 + N(0, speed_sd); the current's scaled alike and its mean offset by N(0, sd) per
    component. The same spread perturbs each of the planner's particles (its ensemble)."""

    wind_dir_sd_deg: float = documented(10.0, "Standard deviation of the forecast wind's direction error")
    wind_speed_sd_frac: float = documented(
        0.10, "Standard deviation of the forecast wind's relative speed error"
    )
    current_speed_sd_frac: float = documented(
        0.20, "Standard deviation of the forecast current's relative speed error"
    )
    current_sd_m_s: float = documented(
        0.05, "Standard deviation of the forecast current's mean, per component", also=("current_sd_kn",)
    )

    def __post_init__(self) -> None:
        for name in ("wind_dir_sd_deg", "wind_speed_sd_frac", "current_speed_sd_frac", "current_sd_m_s"):
            check(0.0 <= getattr(self, name) <= 90.0, name, "must lie in [0, 90]")


@dataclass(frozen=True)
class ObjectShare:
    """One class of object in the water and its share of the survivors."""

    kind: str = documented(REQUIRED, f"Leeway object class: {', '.join(CLASS_NAMES)}")
    share: float = documented(
        1.0, "Relative share of the survivors of this class (normalised over the classes)", "weight"
    )

    def __post_init__(self) -> None:
        check(self.kind in CLASS_NAMES, "kind", f"must be one of {', '.join(CLASS_NAMES)}")
        check(self.share > 0, "share", "must be > 0")


# What a case in local metres takes when it leaves a key out (the middle of the paper's 10 km area).
LOCAL_DATUM_M = (5000.0, 5000.0)
LOCAL_PROBABLE_ERROR_M = 500.0
LOCAL_DISTRESS_AGE_S = 3600.0
_GEODETIC_ONLY = ("distress_utc", "search_start_utc")
_LOCAL_ONLY = ("datum_north_m", "datum_east_m", "distress_age_s")


@dataclass(frozen=True)
class GeoPoint:
    """A position on the earth (WGS 84): ``{ lat_deg = 35.95, lon_deg = 120.85 }``."""

    lat_deg: float = documented(REQUIRED, "Latitude, north positive (WGS 84)")
    lon_deg: float = documented(REQUIRED, "Longitude, east positive (WGS 84)")

    def __post_init__(self) -> None:
        check(-90.0 <= self.lat_deg <= 90.0, "lat_deg", "must lie in [-90, 90]")
        check(-180.0 <= self.lon_deg <= 180.0, "lon_deg", "must lie in [-180, 180]")


@dataclass(frozen=True)
class TrackFix:
    """One fix of a datum line (a vessel's last known track): where it was, and when."""

    lat_deg: float = documented(REQUIRED, "Latitude of the fix, north positive (WGS 84)")
    lon_deg: float = documented(REQUIRED, "Longitude of the fix, east positive (WGS 84)")
    utc: str | dt.datetime = documented(
        REQUIRED, f"When the vessel was there (ISO 8601 with a zone: {EXAMPLE})"
    )

    def __post_init__(self) -> None:
        check(-90.0 <= self.lat_deg <= 90.0, "lat_deg", "must lie in [-90, 90]")
        check(-180.0 <= self.lon_deg <= 180.0, "lon_deg", "must lie in [-180, 180]")
        parse_utc(self.utc, "utc")

    @property
    def time_ns(self) -> int:
        """The fix's time, nanoseconds since the Unix epoch (UTC)."""
        return epoch_ns(parse_utc(self.utc, "utc"))


@dataclass(frozen=True)
class SARCase:
    """The ``[sar]`` table (see the module docstring): in local metres, or on the earth (``datum`` or
    ``datum_line``, with UTC times); the two ways' keys do not mix."""

    datum_north_m: float | None = documented(
        None,
        "Last known position (the datum), north of the area's origin (a case in local metres; absent: 5000)",
    )
    datum_east_m: float | None = documented(
        None,
        "Last known position (the datum), east of the area's origin (a case in local metres; absent: 5000)",
    )
    datum_radius_m: float | None = documented(
        None,
        "Probable error of the datum: the radius holding the survivors with 50 % probability (absent: 500 m "
        "for a case in local metres; a case on the earth must give it)",
        also=("datum_radius_nm", "probable_error_m", "probable_error_nm"),
    )
    distress_age_s: float | None = documented(
        None, "Time from the distress to the start of the search (a case in local metres; absent: 3600)"
    )
    survivors: int = documented(4, "Survivors in the water (0-1000)", "count")
    objects: tuple[ObjectShare, ...] = documented(
        (ObjectShare("piw"),), "The classes of object in the water, with their shares ([[sar.objects]])"
    )
    survival_time_s: float = documented(6 * 3600.0, "How long a survivor lasts, from the distress")
    jibe_per_hour: float = documented(
        JIBE_PER_HOUR, "Probability per hour that an object jibes (its crosswind leeway changes sign)", "1/h"
    )
    drift_step_s: float = documented(
        60.0, "Integration step of the drift (the simulator's and the planners')"
    )
    particles: int = documented(20_000, "The planners' Monte Carlo sample of the case", "count")
    wind: FieldConfig = documented(
        FieldConfig(), "The true wind 10 m above the sea (only the simulator reads it)"
    )
    current: FieldConfig = documented(FieldConfig(), "The true surface current (only the simulator reads it)")
    forcing: ForcingFiles = documented(
        ForcingFiles(),
        "Forecast files (CF-NetCDF) of the wind and the current instead of [sar.wind] and [sar.current]",
    )
    forecast: ForecastError = documented(
        ForecastError(), "How far the forecast the planners get is off the true wind and current"
    )
    datum: GeoPoint | None = documented(
        None, "Last known position on the earth: { lat_deg = ..., lon_deg = ... } (a case on the earth)"
    )
    datum_line: tuple[TrackFix, ...] = documented(
        (),
        "A datum line instead of a point: the vessel's last known track, two or more fixes "
        "{ lat_deg, lon_deg, utc } in time order; the distress happened where it was at some time between the "
        "first and the last fix",
    )
    distress_utc: str | dt.datetime | None = documented(
        None, f"When the distress happened (ISO 8601 with a zone, e.g. {EXAMPLE}; a case on the earth)"
    )
    search_start_utc: str | dt.datetime | None = documented(
        None, "When the search starts, simulated time 0 and the log's first time (ISO 8601 with a zone)"
    )
    # Not a key: the local frame the scenario flies the case in (Scenario gives it, in_frame), which a
    # case on the earth needs to place its datum.
    frame: LocalFrame | None = field(
        default=None, init=False, metadata={"help": "The local frame of the run (set by the scenario)"}
    )

    def __post_init__(self) -> None:
        check(self.probable_error_m > 0, "datum_radius_m", "must be > 0")
        check(
            self.datum is None or not self.datum_line, "datum_line", "give a datum or a datum line, not both"
        )
        if self.geodetic:
            self._check_geodetic()
        else:
            for key in _GEODETIC_ONLY:
                check(
                    getattr(self, key) is None,
                    key,
                    "UTC times go with a datum on the earth (datum = { lat_deg, lon_deg } or datum_line); "
                    "a case in local metres takes distress_age_s",
                )
        check(self.since_distress_s >= 0, "distress_age_s", "must be >= 0")
        check(0 <= self.survivors <= 1000, "survivors", "must be between 0 and 1000")
        check(len(self.objects) >= 1, "objects", "needs at least one class")
        check(self.survival_time_s > 0, "survival_time_s", "must be > 0")
        check(0.0 <= self.jibe_per_hour < 1.0, "jibe_per_hour", "must lie in [0, 1)")
        check(1.0 <= self.drift_step_s <= 3600.0, "drift_step_s", "must lie in [1, 3600] s")
        check(100 <= self.particles <= 1_000_000, "particles", "must be between 100 and 1000000")

    def _check_geodetic(self) -> None:
        for key in _LOCAL_ONLY:
            check(
                getattr(self, key) is None,
                key,
                "a case on the earth (datum or datum_line) takes no local-metre keys: its datum is in "
                "lat/lon and its times in UTC (distress_utc, search_start_utc)",
            )
        check(
            self.datum_radius_m is not None,
            "probable_error_nm",
            "a case on the earth needs the datum's probable error: probable_error_nm (or probable_error_m)",
        )
        for key in _GEODETIC_ONLY:
            check(
                getattr(self, key) is not None,
                key,
                f"a case on the earth needs it (ISO 8601 with a zone, e.g. {EXAMPLE!r})",
            )
        distress = parse_utc(self.distress_utc, "distress_utc")  # type: ignore[arg-type]
        start = parse_utc(self.search_start_utc, "search_start_utc")  # type: ignore[arg-type]
        check(
            start >= distress,
            "search_start_utc",
            f"is before distress_utc ({start:%Y-%m-%dT%H:%M:%SZ} < {distress:%Y-%m-%dT%H:%M:%SZ})",
        )
        if self.datum_line:
            check(len(self.datum_line) >= 2, "datum_line", "needs two fixes or more (one fix: give datum)")
            times = [f.time_ns for f in self.datum_line]
            for i in range(1, len(times)):
                check(times[i] > times[i - 1], f"datum_line[{i}].utc", "must be later than the fix before it")

    # Derived values ---------------------------------------------------------------------------------
    @property
    def geodetic(self) -> bool:
        """Whether the case is written on the earth (lat/lon datum, UTC times)."""
        return self.datum is not None or bool(self.datum_line)

    @property
    def probable_error_m(self) -> float:
        """The datum's probable error (the 50 % radius) [m]."""
        return LOCAL_PROBABLE_ERROR_M if self.datum_radius_m is None else self.datum_radius_m

    @property
    def sigma_m(self) -> float:
        """The standard deviation (per axis) of the datum's circular normal."""
        return self.probable_error_m * SIGMA_PER_PROBABLE_ERROR

    @property
    def distress_ns(self) -> int | None:
        """The distress, nanoseconds since the Unix epoch (UTC); None for a case in local metres."""
        return None if self.distress_utc is None else epoch_ns(parse_utc(self.distress_utc, "distress_utc"))

    @property
    def search_start_ns(self) -> int | None:
        """The search start (simulated time 0), nanoseconds since the Unix epoch; None in local metres."""
        if self.search_start_utc is None:
            return None
        return epoch_ns(parse_utc(self.search_start_utc, "search_start_utc"))

    @property
    def since_distress_s(self) -> float:
        """Time from the distress to the search start [s] (``distress_age_s``, or the two UTC times apart)."""
        if self.geodetic:
            return (self.search_start_ns - self.distress_ns) / 1e9  # type: ignore[operator]
        return LOCAL_DISTRESS_AGE_S if self.distress_age_s is None else self.distress_age_s

    def in_frame(self, frame: LocalFrame) -> SARCase:
        """This case placed in the run's local frame (a copy; what :class:`seasar.sitl.scenario.Scenario`
        does with a case on the earth, so its datum has local coordinates)."""
        out = dataclasses.replace(self)
        object.__setattr__(out, "frame", frame)  # a frozen copy's one field that is no key, set once here
        return out

    def _frame(self) -> LocalFrame:
        if self.frame is None:
            raise ConfigError(
                "sar.datum: a case on the earth has no local position until a scenario places it "
                "(Scenario, or SARCase.in_frame)"
            )
        return self.frame

    @property
    def datum_line_m(self) -> np.ndarray | None:
        """``[K, 2]`` (north, east) of the datum line's fixes in the run's frame; None without a line."""
        if not self.datum_line:
            return None
        lat = np.array([f.lat_deg for f in self.datum_line])
        lon = np.array([f.lon_deg for f in self.datum_line])
        n, e = self._frame().ned(lat, lon)
        return np.stack([np.asarray(n, dtype=float), np.asarray(e, dtype=float)], -1)

    @property
    def datum_line_s(self) -> np.ndarray | None:
        """``[K]`` the datum line's fix times in simulated seconds (negative: before the search start)."""
        if not self.datum_line:
            return None
        t0 = self.search_start_ns
        return np.array([(f.time_ns - t0) / 1e9 for f in self.datum_line])  # type: ignore[operator]

    @property
    def datum_m(self) -> tuple[float, float]:
        """The datum in the run's local frame: the point, or the mean of the datum line (by time)."""
        if self.datum is not None:
            n, e = self._frame().ned(self.datum.lat_deg, self.datum.lon_deg)
            return (float(n), float(e))
        if self.datum_line:
            pts, t = self.datum_line_m, self.datum_line_s
            assert pts is not None and t is not None
            w = np.diff(t)  # each leg's share of the time, at its midpoint
            mid = 0.5 * (pts[1:] + pts[:-1])
            c = (mid * w[:, None]).sum(0) / w.sum()
            return (float(c[0]), float(c[1]))
        return (
            LOCAL_DATUM_M[0] if self.datum_north_m is None else self.datum_north_m,
            LOCAL_DATUM_M[1] if self.datum_east_m is None else self.datum_east_m,
        )

    @property
    def datum_geodetic(self) -> tuple[float, float] | None:
        """The datum's (lat_deg, lon_deg): the point, or the datum line's mean; None in local metres."""
        if self.datum is not None:
            return (self.datum.lat_deg, self.datum.lon_deg)
        if self.datum_line:
            lat, lon = self._frame().geodetic(*self.datum_m)
            return (float(lat), float(lon))
        return None

    @property
    def class_weights(self) -> np.ndarray:
        """``[C]`` probability of each class of CLASS_NAMES for one survivor."""
        w = np.zeros(len(CLASS_NAMES))
        for o in self.objects:
            w[CLASS_NAMES.index(o.kind)] += o.share
        return w / w.sum()


@dataclass(frozen=True)
class FieldError:
    """One draw of a forecast error, as it acts on a (wind, current) pair: the wind's uniform part (mean and
    tide) turned clockwise by ``wind_turn_deg`` and all of it scaled by ``wind_scale``; the current scaled
    by ``current_scale`` and its mean offset by ``current_offset_m_s`` (north, east)."""

    wind_scale: float = 1.0
    wind_turn_deg: float = 0.0
    current_scale: float = 1.0
    current_offset_m_s: tuple[float, float] = (0.0, 0.0)

    def apply(self, wind: Field, current: Field) -> tuple[Field, Field]:
        return (
            wind.scaled(self.wind_scale, self.wind_turn_deg),
            current.scaled(self.current_scale, 0.0, self.current_offset_m_s),
        )


def draw_field_errors(fe: ForecastError, rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
    """``n`` draws of :class:`ForecastError`'s spread as arrays ``[n]``: wind scale, wind turn [rad], current
    scale, current offset ``[n, 2]`` (scales clipped at 0)."""
    w_scale = np.maximum(0.0, 1.0 + fe.wind_speed_sd_frac * rng.standard_normal(n))
    w_turn = np.radians(fe.wind_dir_sd_deg) * rng.standard_normal(n)
    c_scale = np.maximum(0.0, 1.0 + fe.current_speed_sd_frac * rng.standard_normal(n))
    c_off = fe.current_sd_m_s * rng.standard_normal((n, 2))
    return w_scale, w_turn, c_scale, c_off


def forecast_error(case: SARCase, seed: int) -> FieldError:
    """The forecast error of a run (seeded by the run's seed: every agent of the run gets the same)."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5EA5A2]))
    ws, wt, cs, co = draw_field_errors(case.forecast, rng, 1)
    return FieldError(
        float(ws[0]), float(np.degrees(wt[0])), float(cs[0]), (float(co[0, 0]), float(co[0, 1]))
    )


def forecast_fields(case: SARCase, size_m: float, seed: int) -> tuple[Field, Field]:
    """The (wind, current) forecast every planner of a run gets: the truth with the run's forecast error."""
    return forecast_error(case, seed).apply(case.wind.build(size_m), case.current.build(size_m))


def forecast_forcing(case: SARCase, size_m: float, seed: int) -> Forcing:
    """:func:`forecast_fields` for any forcing: the case's readers (:func:`seasar.sitl.forcing.open_forcing`)
    with the run's forecast error, the synthetic fields exactly as :func:`forecast_fields` gives them, a
    forecast file's grid by :class:`seasar.sitl.readers.PerturbedReader` (an ensemble by its mean)."""
    err = forecast_error(case, seed)
    truth = open_forcing(case, size_m)
    wind_f, current_f = forecast_fields(case, size_m, seed)
    wind: Reader = SyntheticReader(wind_f)
    current: Reader = SyntheticReader(current_f)
    if not isinstance(truth.wind_reader, SyntheticReader):
        wind = PerturbedReader(truth.wind_reader, err.wind_scale, err.wind_turn_deg)
    if not isinstance(truth.current_reader, SyntheticReader):
        current = PerturbedReader(truth.current_reader, err.current_scale, 0.0, err.current_offset_m_s)
    return Forcing(wind, current)


@dataclass
class Drifters:
    """Objects drifting under one forcing (the simulator's survivors, or a planner's particles): where they
    are, their Leeway state, the ensemble member each drifts in (where a reader has an ensemble) and whether
    it has stranded (reached land: it moves no more)."""

    pos_m: np.ndarray  # [N, 2]
    objs: LeewayObjects
    members: Members = field(default_factory=Members)
    stranded: np.ndarray | None = None  # [N] bool

    def __post_init__(self) -> None:
        if self.stranded is None:
            self.stranded = np.zeros(len(self.pos_m), dtype=bool)


def draw_datum(case: SARCase, rng: np.random.Generator, n: int) -> np.ndarray:
    """``[n, 2]`` positions at the distress in the run's frame: the circular normal of the probable error
    about the datum point, or about where the vessel was on its datum line at a time drawn uniformly between
    the first and the last fix (interpolated linearly between fixes in the local frame)."""
    if not case.datum_line:
        return np.asarray(case.datum_m)[None, :] + case.sigma_m * rng.standard_normal((n, 2))
    pts, t = case.datum_line_m, case.datum_line_s
    assert pts is not None and t is not None
    when = t[0] + (t[-1] - t[0]) * rng.random(n)
    on_line = np.stack([np.interp(when, t, pts[:, 0]), np.interp(when, t, pts[:, 1])], -1)
    return on_line + case.sigma_m * rng.standard_normal((n, 2))


def draw_survivors(case: SARCase, rng: np.random.Generator) -> Drifters:
    """The survivors at the distress (before any drift): positions about the datum, classes, Leeway draws."""
    n = case.survivors
    pos = draw_datum(case, rng, n)
    cls = rng.choice(len(CLASS_NAMES), size=n, p=case.class_weights)
    return Drifters(pos, draw_objects(cls, rng))


PLACEMENT_PARTICLES = (
    2000  # the sample that places a case's area (centroid error sigma / 45, a 2.5 % quantile's 0.12 sigma)
)
PLACEMENT_STEP_S = 300.0  # the placement's drift step (the case's own, 60 s, where shorter than this)
PLACEMENT_COVER = 0.95  # the share of the predicted cloud, along each axis at each time, a laid area holds
PLACEMENT_EVERY_S = 900.0  # how often over the search period the predicted cloud is looked at
PLACEMENT_MAX_CELLS = 250  # cells along a laid area's side before its cells grow (see lay_area_over_search)
PLACEMENT_MIN_SIDE_M = 2000.0  # the smallest side a laid area takes
_PLACEMENT_SALT = 0xA4EA


def predicted_clouds(
    case: SARCase, size_m: float, seed: int, times_s: Sequence[float], n: int = PLACEMENT_PARTICLES
) -> list[np.ndarray]:
    """``[n, 2]`` (north, east) positions in the case's frame of the cloud the planners predict at each of
    ``times_s`` (simulated s, ascending): ``n`` particles drawn about the datum and drifted under the run's
    forecast (:func:`forecast_forcing`, seeded by the run's ``seed``) from the distress, in steps of
    :data:`PLACEMENT_STEP_S` (an estimate of where the cloud goes, not the planners' own prediction)."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, _PLACEMENT_SALT]))
    forcing = forecast_forcing(case, size_m, seed)
    wind, current = forcing.wind_reader, forcing.current_reader
    pos = draw_datum(case, rng, n)
    d = Drifters(pos, draw_objects(rng.choice(len(CLASS_NAMES), size=n, p=case.class_weights), rng))
    t, out, step = -case.since_distress_s, [], max(case.drift_step_s, PLACEMENT_STEP_S)
    for t_s in times_s:
        t = drift(d, wind, current, t, t_s, step, rng, case.jibe_per_hour)
        out.append(d.pos_m.copy())
    return out


def _square_about(lat: float, lon: float, size_m: float) -> tuple[float, float]:
    """(lat, lon) of the south-west corner of the square of side ``size_m`` centred on (lat, lon) in its own
    tangent-plane frame (a second step takes out the plane's curvature, a few metres at 5 km)."""
    half = 0.5 * size_m
    corner = geodetic_from_ned(-half, -half, lat, lon, "enu")
    frame = LocalFrame(float(corner[0]), float(corner[1]), "enu")
    n, e = frame.ned(lat, lon)
    lat, lon = frame.geodetic(n - half, e - half)
    return (float(lat), float(lon))


def _datum_frame(case: SARCase, size_m: float) -> LocalFrame:
    """The frame of the square of side ``size_m`` centred on the datum (the datum line's middle fix)."""
    point = case.datum if case.datum is not None else case.datum_line[len(case.datum_line) // 2]
    return LocalFrame(*_square_about(point.lat_deg, point.lon_deg, size_m), "enu")


@dataclass(frozen=True)
class LaidArea:
    """A square search area laid over a case's predicted cloud for the whole search period
    (:func:`lay_area_over_search`)."""

    origin_lat_deg: float  # the south-west corner
    origin_lon_deg: float
    size_m: float
    cell_m: float
    cloud_extent_m: tuple[float, float]  # (north, east) extent of the cloud over the period at its cover


def search_times(duration_s: float, every_s: float = PLACEMENT_EVERY_S) -> list[float]:
    """The times (simulated s) at which a laid area looks at the predicted cloud: the search start, every
    ``every_s``, and the end."""
    k = max(1, math.ceil(duration_s / every_s))
    return [duration_s * i / k for i in range(k + 1)]


def lay_area_over_search(
    case: SARCase,
    seed: int,
    duration_s: float,
    size_m: float | None = None,
    cell_m: float | None = None,
    cover: float = PLACEMENT_COVER,
) -> LaidArea:
    """The square area over the cloud the planners predict for the whole search period, ``[0,
    duration_s]``: at each of :func:`search_times` the central ``cover`` of the cloud along north and east
    (its quantiles), the box that holds all of them, and the square about that box's centre. Its side is
    ``size_m`` where given, else the box's larger side (at least :data:`PLACEMENT_MIN_SIDE_M`) rounded up to
    whole cells; its cells are ``cell_m`` where given, else 100 m, or the smallest multiple of 50 m that
    keeps a side within :data:`PLACEMENT_MAX_CELLS` cells. The cloud is drifted in a frame with the datum at
    the centre of a square of the given side (10 km if none: synthetic eddies are laid over that area)."""
    check(0.0 < cover < 1.0, "area.cover", "must lie in (0, 1)")
    frame = _datum_frame(case, size_m or 10_000.0)
    clouds = predicted_clouds(case.in_frame(frame), size_m or 10_000.0, seed, search_times(duration_s))
    q = 0.5 * (1.0 - cover)
    lo = np.min([np.quantile(c, q, axis=0) for c in clouds], axis=0)
    hi = np.max([np.quantile(c, 1.0 - q, axis=0) for c in clouds], axis=0)
    need = max(float(np.max(hi - lo)), PLACEMENT_MIN_SIDE_M)
    if cell_m is None:
        cell_m = 100.0
        if need > PLACEMENT_MAX_CELLS * cell_m:
            cell_m = 50.0 * math.ceil(need / (50.0 * PLACEMENT_MAX_CELLS))
    side = size_m if size_m is not None else cell_m * math.ceil(need / cell_m - 1e-9)
    mid = 0.5 * (lo + hi)
    lat, lon = _square_about(*frame.geodetic(float(mid[0]), float(mid[1])), side)
    extent = (float(hi[0] - lo[0]), float(hi[1] - lo[1]))
    return LaidArea(lat, lon, float(side), float(cell_m), extent)


def drift(
    d: Drifters,
    wind: Reader | Field,
    current: Reader | Field,
    t0_s: float,
    t1_s: float,
    step_s: float,
    rng: np.random.Generator,
    jibe_per_hour: float,
) -> float:
    """Advance ``d`` in place from ``t0_s`` to ``t1_s`` in steps of at most ``step_s`` (explicit Euler,
    jibing after each step) under the readers ``wind`` and ``current`` (a synthetic
    :class:`seasar.sitl.models.fields.Field` is read as it is), each object in its ensemble members
    (``d.members``); an object whose step would end on land (either reader's mask) strands where it was and
    moves no more. Returns the time reached (``t1_s``)."""
    forcing = Forcing(*(SyntheticReader(r) if isinstance(r, Field) else r for r in (wind, current)))
    land = forcing.has_land
    t = t0_s
    while t < t1_s - 1e-9:
        dt = min(step_s, t1_s - t)
        w, c = forcing.wind(t, d.pos_m, d.members.wind), forcing.current(t, d.pos_m, d.members.current)
        pos = drift_step(d.pos_m, d.objs, w, c, dt)
        if land:
            d.stranded = d.stranded | forcing.land(pos)
            pos = np.where(d.stranded[:, None], d.pos_m, pos)
        d.pos_m = pos
        jibe(d.objs, rng.random(len(d.objs)), dt, jibe_per_hour)
        t += dt
    return t1_s
