"""Write reference drift statistics from OpenDrift's Leeway model.

The project has its own implementation of the Leeway drift model (US Coast
Guard / SAROPS; Allen & Plourde 1999).  This script produces the reference
data that implementation is held to: it runs OpenDrift's ``Leeway`` model for
a few object classes under constant, idealised forcing and writes the
statistics of the drifting cloud, hour by hour, to a small JSON file
(``tests/data/leeway_opendrift.json``).  The tests only read that JSON file.

OpenDrift is GPL-2.0.  It is never a dependency of this project: it is not in
``pyproject.toml``, and this script imports nothing from ``seasar``.  It is
run by hand, with an interpreter from a scratch virtual environment outside
the repository::

    python3 -m venv /tmp/odvenv
    /tmp/odvenv/bin/pip install opendrift
    /tmp/odvenv/bin/python bench/drift_vs_opendrift.py \\
        --out tests/data/leeway_opendrift.json

(``--elements`` defaults to 5000 and ``--seed`` to 1.)

Set-up of every run:

* one class from ``CLASSES`` (keys of OpenDrift's ``OBJECTPROP.DAT``; the
  class is passed to ``seed_elements`` as the 1-based row number OpenDrift
  gives that key, because the ``seed:object_type`` setting only accepts the
  long description);
* one forcing from ``FORCINGS``, given as OpenDrift *fallback* environment
  values, so no reader at all is involved.  ``x_*``/``y_*`` are the eastward
  and northward components of the vector the wind blows / the water flows
  TOWARDS, in m/s;
* no land: ``general:use_auto_landmask`` off and ``land_binary_mask`` 0;
* no wind or current uncertainty (``drift:wind_uncertainty``,
  ``drift:current_uncertainty`` and ``drift:current_uncertainty_uniform`` 0);
  no horizontal diffusion (OpenDrift's Leeway has no ``horizontal_diffusivity``
  variable, so it never applies a random walk; should a version add one, the
  script sets it to 0);
* no Stokes drift, no capsizing (OpenDrift's defaults, set explicitly);
* ``--elements`` elements at ``LON0``, ``LAT0`` with radius 0 at
  ``START_TIME``; jibe probability 0.04 per hour (OpenDrift's default); time
  step 10 minutes; output every hour; 6 hours.

Before each run numpy's global generator (which OpenDrift draws from: per
element leeway errors at seeding, jibes at every step) is seeded with
``--seed``, so every rerun with the same OpenDrift and numpy gives the same
file.

Positions are turned into local metres north and east of the start point
with a local equirectangular conversion on the WGS84 ellipsoid (radii from
pyproj's WGS84 ``Geod``)::

    phi_m = (lat + lat0) / 2                      (radians)
    w     = 1 - e2 * sin(phi_m)**2
    M     = a * (1 - e2) / w**1.5                 (meridional radius)
    N     = a / sqrt(w)                           (prime-vertical radius)
    north = (lat - lat0) * pi/180 * M
    east  = (lon - lon0) * pi/180 * N * cos(phi_m)

with a = 6378137 m and e2 = 0.00669438.  OpenDrift moves an element each
step along a WGS84 geodesic of length speed * dt, with the azimuth taken anew
every step, so these are the metres it moved the element: for a constant
0.37 m/s east, 0.2 m/s north over 6 h this recovers the 7992 m, 4320 m to
0.1 m.  The spherical form (the same with M = N = R = 6371000 m and cos(lat0))
is about 0.2 % off here, some 15 m after 6 h; an azimuthal equidistant
projection about the start point puts a few metres of spurious northing on
an eastward drift (parallels curve on that map).  The start point (lon0,
lat0) is the one OpenDrift actually used: it stores lon/lat as float32, so it
is float32(LON0), float32(LAT0), a few decimetres from the nominal point.  The
centroid is also given in degrees, for anyone who wants another conversion.

For each hour 0..6 the file gives the number of active elements, the
centroid (mean) displacement north and east (m), the covariance matrix of
the cloud about its centroid ([[nn, ne], [ne, ee]], m^2, normalised by N, not
N - 1), and the RMS radius about the centroid (m), which is the square root
of the covariance's trace.  Metres are rounded to 0.1, m^2 to 1.  Per class
it also gives the nine OBJECTPROP.DAT coefficients as OpenDrift read them.

Reading the numbers: OpenDrift seeds even-numbered elements on the "right"
branch (CWR* coefficients) and odd-numbered ones on the "left" branch (CWL*),
draws each element's errors once at seeding, and on a jibe flips only the
sign of the element's crosswind slope.  It adds a positive crosswind leeway
to the LEFT of downwind (north of an eastward wind), so its "right" branch,
whose slopes are positive, drifts to the left.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import shlex
import sys
from datetime import datetime, timedelta
from pathlib import Path
from typing import Any

import numpy as np
import opendrift
import pyproj
from opendrift.models.leeway import Leeway

CLASSES: list[str] = ["PIW-1", "PIW-4", "LIFE-RAFT-DB-10", "LIFE-RAFT-NB-1"]

FORCINGS: dict[str, dict[str, float]] = {
    "wind10_east_current02_north": {
        "x_wind": 10.0,
        "y_wind": 0.0,
        "x_sea_water_velocity": 0.0,
        "y_sea_water_velocity": 0.2,
    },
    "wind5_north_nocurrent": {
        "x_wind": 0.0,
        "y_wind": 5.0,
        "x_sea_water_velocity": 0.0,
        "y_sea_water_velocity": 0.0,
    },
}

LON0: float = 120.70
LAT0: float = 35.90
START_TIME: datetime = datetime(2024, 1, 1, 0, 0, 0)
DURATION_HOURS: int = 6
TIME_STEP_MINUTES: int = 10
OUTPUT_STEP_MINUTES: int = 60
JIBE_PROBABILITY_PER_HOUR: float = 0.04

# OpenDrift's names for the nine OBJECTPROP.DAT numbers, grouped as the file
# writes them: (group, field, OpenDrift key).
COEFFICIENT_KEYS: list[tuple[str, str, str]] = [
    ("downwind", "slope_pct", "DWSLOPE"),
    ("downwind", "offset_cm_s", "DWOFFSET"),
    ("downwind", "std_cm_s", "DWSTD"),
    ("crosswind_right", "slope_pct", "CWRSLOPE"),
    ("crosswind_right", "offset_cm_s", "CWROFFSET"),
    ("crosswind_right", "std_cm_s", "CWRSTD"),
    ("crosswind_left", "slope_pct", "CWLSLOPE"),
    ("crosswind_left", "offset_cm_s", "CWLOFFSET"),
    ("crosswind_left", "std_cm_s", "CWLSTD"),
]

# Settings that switch random or extra processes off.  Keys a given
# OpenDrift version lacks are skipped (and listed in the output file).
QUIET_SETTINGS: dict[str, Any] = {
    "general:use_auto_landmask": False,
    "environment:fallback:land_binary_mask": 0.0,
    "drift:wind_uncertainty": 0.0,
    "drift:current_uncertainty": 0.0,
    "drift:current_uncertainty_uniform": 0.0,
    "drift:horizontal_diffusivity": 0.0,
    "environment:fallback:horizontal_diffusivity": 0.0,
    "drift:stokes_drift": False,
    "processes:capsizing": False,
    "seed:jibe_probability": JIBE_PROBABILITY_PER_HOUR,
}


def object_type_number(model: Leeway, key: str) -> int:
    """Return OpenDrift's 1-based row number for an OBJECTPROP.DAT key."""
    for number, props in model.leewayprop.items():
        if props["OBJKEY"] == key:
            return int(number)
    raise KeyError(f"{key!r} is not an OBJECTPROP.DAT key of this OpenDrift")


def coefficients(model: Leeway, number: int) -> dict[str, Any]:
    """The class's OBJECTPROP.DAT row as OpenDrift parsed it."""
    props = model.leewayprop[number]
    out: dict[str, Any] = {
        "object_type": number,
        "description": props["Description"],
    }
    for group, field, key in COEFFICIENT_KEYS:
        out.setdefault(group, {})[field] = round(float(props[key]), 4)
    return out


def configure(model: Leeway, forcing: dict[str, float]) -> list[str]:
    """Apply the quiet settings and the constant forcing.

    Returns the quiet-setting keys this OpenDrift does not have.
    """
    config_keys = set(model.get_configspec().keys())
    skipped: list[str] = []
    for key, value in QUIET_SETTINGS.items():
        if key in config_keys:
            model.set_config(key, value)
        else:
            skipped.append(key)
    for variable, value in forcing.items():
        model.set_config(f"environment:fallback:{variable}", value)
    return skipped


def local_metres(lon: np.ndarray, lat: np.ndarray, lon0: float, lat0: float) -> tuple[np.ndarray, np.ndarray]:
    """Metres north and east of (lon0, lat0), WGS84 radii at mid-latitude."""
    wgs84 = pyproj.Geod(ellps="WGS84")
    a = float(wgs84.a)
    e2 = float(wgs84.es)
    phi_m = np.radians((lat + lat0) / 2.0)
    w = 1.0 - e2 * np.sin(phi_m) ** 2
    meridional = a * (1.0 - e2) / w**1.5
    prime_vertical = a / np.sqrt(w)
    north = np.radians(lat - lat0) * meridional
    east = np.radians(lon - lon0) * prime_vertical * np.cos(phi_m)
    return north, east


def cloud_statistics(north: np.ndarray, east: np.ndarray) -> dict[str, Any]:
    """Centroid, covariance (normalised by N) and RMS radius of a cloud."""
    cn = float(north.mean())
    ce = float(east.mean())
    dn = north - cn
    de = east - ce
    cnn = float(np.mean(dn * dn))
    cne = float(np.mean(dn * de))
    cee = float(np.mean(de * de))
    return {
        "centroid_north_m": round(cn, 1),
        "centroid_east_m": round(ce, 1),
        "cov_m2": [[round(cnn), round(cne)], [round(cne), round(cee)]],
        "rms_radius_m": round(float(np.sqrt(cnn + cee)), 1),
    }


def run_case(
    key: str, forcing: dict[str, float], elements: int, seed: int
) -> tuple[dict[str, Any], list[dict[str, Any]], list[str]]:
    """Run one class under one forcing.

    Returns the class coefficients, the hourly statistics and the quiet
    settings this OpenDrift lacks.
    """
    model = Leeway(loglevel=30, seed=seed)
    skipped = configure(model, forcing)
    number = object_type_number(model, key)
    np.random.seed(seed)
    model.seed_elements(
        lon=LON0,
        lat=LAT0,
        radius=0,
        number=elements,
        time=START_TIME,
        object_type=number,
    )
    model.run(
        duration=timedelta(hours=DURATION_HOURS),
        time_step=timedelta(minutes=TIME_STEP_MINUTES),
        time_step_output=timedelta(minutes=OUTPUT_STEP_MINUTES),
    )
    lon = np.asarray(model.result["lon"].values, dtype=np.float64)
    lat = np.asarray(model.result["lat"].values, dtype=np.float64)
    status = np.asarray(model.result["status"].values)
    lon0 = lon[0, 0]
    lat0 = lat[0, 0]
    if not (np.all(lon[:, 0] == lon0) and np.all(lat[:, 0] == lat0)):
        raise RuntimeError("elements did not all start at one point")
    hours = []
    for index in range(lon.shape[1]):
        active = np.isfinite(lon[:, index]) & (status[:, index] == 0)
        lon_i = lon[active, index]
        lat_i = lat[active, index]
        north, east = local_metres(lon_i, lat_i, lon0, lat0)
        row: dict[str, Any] = {
            "t_h": index * OUTPUT_STEP_MINUTES / 60,
            "n_active": int(active.sum()),
            "centroid_lon_deg": round(float(lon_i.mean()), 7),
            "centroid_lat_deg": round(float(lat_i.mean()), 7),
        }
        row.update(cloud_statistics(north, east))
        hours.append(row)
    return coefficients(model, number), hours, skipped


def print_table(cases: dict[str, Any]) -> None:
    """Print the centroid and spread at the last hour of every run."""
    header = f"{'class':<16} {'forcing':<28} {'t_h':>4} {'north_m':>9} {'east_m':>9} {'rms_m':>8} {'n':>6}"
    print(header)
    print("-" * len(header))
    for key, case in cases.items():
        for name, hours in case["runs"].items():
            last = hours[-1]
            print(
                f"{key:<16} {name:<28} {last['t_h']:>4g} "
                f"{last['centroid_north_m']:>9.1f} "
                f"{last['centroid_east_m']:>9.1f} "
                f"{last['rms_radius_m']:>8.1f} {last['n_active']:>6d}"
            )


def main() -> None:
    parser = argparse.ArgumentParser(description="Write Leeway reference statistics from OpenDrift.")
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("tests/data/leeway_opendrift.json"),
        help="JSON file to write",
    )
    parser.add_argument("--elements", type=int, default=5000, help="elements per run")
    parser.add_argument("--seed", type=int, default=1, help="numpy random seed for each run")
    args = parser.parse_args()

    cases: dict[str, Any] = {}
    skipped: set[str] = set()
    for key in CLASSES:
        runs: dict[str, Any] = {}
        coeffs: dict[str, Any] = {}
        for name, forcing in FORCINGS.items():
            coeffs, hours, missing = run_case(key, forcing, args.elements, args.seed)
            skipped.update(missing)
            runs[name] = hours
        cases[key] = {"coefficients": coeffs, "runs": runs}

    document: dict[str, Any] = {
        "source": "OpenDrift Leeway model (opendrift.models.leeway.Leeway)",
        "opendrift_version": importlib.metadata.version("opendrift"),
        "opendrift_version_attribute": opendrift.__version__,
        "numpy_version": np.__version__,
        "command": shlex.join([sys.executable, *sys.argv]),
        "elements": args.elements,
        "seed": args.seed,
        "time_step_s": TIME_STEP_MINUTES * 60,
        "output_step_s": OUTPUT_STEP_MINUTES * 60,
        "duration_s": DURATION_HOURS * 3600,
        "start_time": START_TIME.isoformat(),
        "seed_lon_deg": LON0,
        "seed_lat_deg": LAT0,
        "seed_radius_m": 0,
        "jibe_probability_per_hour": JIBE_PROBABILITY_PER_HOUR,
        "settings": {k: v for k, v in QUIET_SETTINGS.items() if k not in skipped},
        "settings_absent_in_this_version": sorted(skipped),
        "forcings": FORCINGS,
        "conventions": {
            "forcing": "x_/y_ are east/north components of the vector the "
            "wind blows and the water flows TOWARDS, m/s",
            "local_metres": "north = (lat - lat0) * pi/180 * M, east = "
            "(lon - lon0) * pi/180 * N * cos(phi_m), WGS84 meridional (M) "
            "and prime-vertical (N) radii at phi_m = (lat + lat0) / 2; "
            "lon0, lat0 = float32(seed_lon_deg), float32(seed_lat_deg), "
            "the start point OpenDrift used",
            "cov_m2": "[[nn, ne], [ne, ee]] about the centroid, divided by N; rms_radius_m = sqrt(nn + ee)",
            "rounding": "metres to 0.1, m^2 to 1",
            "coefficients": "OBJECTPROP.DAT: slope in % of wind speed, offset and std in cm/s",
        },
        "classes": cases,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(document, indent=1) + "\n")
    print_table(cases)
    print(f"wrote {args.out} ({args.out.stat().st_size} bytes)")


if __name__ == "__main__":
    main()
