"""Bad forcing and bad ``[sar]`` keys, as ``seasar sitl --scenario bad.toml`` meets them in a fresh process:
exit code 2 and one line on stderr that names the key, the file where there is one, and what is wrong; never
a traceback. The case is tests/integration/test_foreign_case.py's (off Valparaíso, its own CF conventions),
each time with one thing broken; the unit tests (tests/unit/test_forcing.py, test_readers.py,
test_geodetic_case.py) hold the same lines in process."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from tests.helpers import seasar_process
from tests.integration.test_foreign_case import CASE, write_case

xr = pytest.importorskip("xarray")

pytestmark = pytest.mark.timeout(300)

WIND = "met/era5-like-wind.nc"
CURRENT = "ocean/surface-current.nc"


def _drop_northward_wind(folder: Path) -> None:
    p = folder / WIND
    with xr.open_dataset(p) as ds:
        one = ds.drop_vars("V10M").load()
    one.to_netcdf(folder / "met" / "u-only.nc", engine="h5netcdf")


def _truncate(name: str) -> object:
    def cut(folder: Path) -> None:  # an interrupted download
        data = (folder / name).read_bytes()
        (folder / name).with_name("cut.nc").write_bytes(data[: len(data) // 2])

    return cut


def _write(name: str, data: bytes) -> object:
    return lambda folder: (folder / name).write_bytes(data)


def _time_units(units: str) -> object:
    def edit(folder: Path) -> None:
        with xr.open_dataset(folder / WIND, decode_times=False) as ds:
            bad = ds.load()
        bad["time"].attrs["units"] = units
        bad.to_netcdf(folder / "met" / "badtime.nc", engine="h5netcdf")

    return edit


# (what to do to the folder, the case file's text from CASE, the line's pattern)
CASES = {
    "missing variable": (
        _drop_northward_wind,
        CASE.replace(WIND, "met/u-only.nc"),
        r"sar\.forcing\.wind: \S+u-only\.nc: no wind components: looked for standard_name "
        r"eastward_wind/northward_wind .*the file's variables: U10M$",
    ),
    "time after the file's span": (
        None,
        CASE.replace("2024-07-01T04:45:00-04:00", "2024-07-02T04:45:00-04:00").replace(
            "2024-07-01T10:45:00Z", "2024-07-02T10:45:00Z"
        ),
        r"sar\.forcing\.wind: \S+era5-like-wind\.nc: covers 2024-07-01T00:00Z to 2024-07-02T00:00Z; the case "
        r"needs 2024-07-02T08:45Z to 2024-07-02T11:00Z \(the distress to the end of the run\)$",
    ),
    "distress before the file's first time": (
        None,
        CASE.replace("2024-07-01T04:45:00-04:00", "2024-07-01T01:30:00-04:00"),
        r"sar\.forcing\.current: \S+surface-current\.nc: covers 2024-07-01T06:00Z to 2024-07-01T18:00Z; the "
        r"case needs 2024-07-01T05:30Z to 2024-07-01T11:00Z",
    ),
    "datum west of the grids": (
        None,
        CASE.replace("lon_deg = -71.987", "lon_deg = -74.6"),
        r"sar\.forcing\.wind: \S+era5-like-wind\.nc: the datum \(-33\.04\d+, -74\.600\d\) lies outside its grid "
        r"\(lat -35 to -31, lon -74 to -70\)$",
    ),
    "datum an ocean away": (  # off Cape Town with Chile's files
        None,
        CASE.replace("lat_deg = -33.042, lon_deg = -71.987", "lat_deg = -34.2, lon_deg = 18.1"),
        r"sar\.forcing\.wind: \S+era5-like-wind\.nc: its grid \(lat -35\.\.-31, lon -74\.\.-70\) lies farther "
        r"than 500 km from the run's origin \(-34\.\d+, 18\.\d+\)$",
    ),
    "no such file": (
        None,
        CASE.replace(CURRENT, "ocean/currents.nc"),
        r"sar\.forcing\.current: \S+ocean/currents\.nc: no such file$",
    ),
    "not NetCDF": (  # a proxy's error page saved under the file's name
        _write("ocean/page.nc", b"<html><body>502 Bad Gateway</body></html>\n"),
        CASE.replace(CURRENT, "ocean/page.nc"),
        r"sar\.forcing\.current: \S+page\.nc: cannot read as NetCDF: not a NetCDF file \(it begins "
        r"b'<html><body>', not with NetCDF's 'CDF' or HDF5's signature\)$",
    ),
    "empty file": (
        _write("ocean/empty.nc", b""),
        CASE.replace(CURRENT, "ocean/empty.nc"),
        r"sar\.forcing\.current: \S+empty\.nc: cannot read as NetCDF: the file is empty$",
    ),
    "GRIB under a NetCDF name": (
        _write("met/gfs.nc", b"GRIB" + bytes(200)),
        CASE.replace(WIND, "met/gfs.nc"),
        r"sar\.forcing\.wind: \S+gfs\.nc: cannot read as NetCDF: a GRIB file, not NetCDF: convert it first",
    ),
    "truncated NetCDF3": (
        _truncate(CURRENT),
        CASE.replace(CURRENT, "ocean/cut.nc"),
        r"sar\.forcing\.current: \S+cut\.nc: cannot read as NetCDF: damaged or cut short\? \(",
    ),
    "truncated NetCDF4": (
        _truncate(WIND),
        CASE.replace(WIND, "met/cut.nc"),
        r"sar\.forcing\.wind: \S+cut\.nc: cannot read as NetCDF: damaged or cut short\? \(",
    ),
    "time units that are no CF time": (
        _time_units("hours after the storm"),
        CASE.replace(WIND, "met/badtime.nc"),
        r"sar\.forcing\.wind: \S+badtime\.nc: time 'time' could not be decoded to dates \(units 'hours "
        r"after the storm'\); CF times are '<unit> since <date>'",
    ),
    "time units with a bad date": (  # xarray refuses to open it; the line still names the time
        _time_units("hours since the storm"),
        CASE.replace(WIND, "met/badtime.nc"),
        r"sar\.forcing\.wind: \S+badtime\.nc: time 'time' could not be decoded to dates \(units 'hours "
        r"since the storm'\)",
    ),
    "misspelt [sar] key": (
        None,
        CASE.replace("probable_error_nm", "probable_eror_nm"),
        r"sar\.probable_eror_nm: unknown key \(allowed: .*probable_error_nm",
    ),
    "misspelt [sar.forcing] key": (
        None,
        CASE.replace('wind = "met/', 'winds = "met/'),
        r"sar\.forcing\.winds: unknown key \(allowed: current, wind\)$",
    ),
    "datum latitude out of range": (
        None,
        CASE.replace("lat_deg = -33.042", "lat_deg = -133.042"),
        r"sar\.datum\.lat_deg: must lie in \[-90, 90\]$",
    ),
    "longitude written 0..360": (
        None,
        CASE.replace("lon_deg = -71.987", "lon_deg = 288.013"),
        r"sar\.datum\.lon_deg: must lie in \[-180, 180\]$",
    ),
    "UTC without a zone": (
        None,
        CASE.replace("2024-07-01T04:45:00-04:00", "2024-07-01 04:45"),
        r"sar\.distress_utc: 2024-07-01 04:45 has no time zone",
    ),
    "UTC not ISO 8601": (
        None,
        CASE.replace("2024-07-01T04:45:00-04:00", "01/07/2024 04:45 CLT"),
        r"sar\.distress_utc: not an ISO 8601 time \('01/07/2024 04:45 CLT'",
    ),
}


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("forcing")
    write_case(folder)
    return folder


@pytest.mark.parametrize("name", list(CASES))
def test_bad_forcing_or_sar_key_is_one_line_from_seasar_sitl(files: Path, tmp_path: Path, name: str) -> None:
    prepare, text, pattern = CASES[name]
    assert text != CASE, "the case must differ from the good one"
    folder = tmp_path / "case"
    shutil.copytree(files, folder)
    if prepare is not None:
        prepare(folder)
    bad = folder / "bad.toml"
    bad.write_text(text, encoding="utf-8")
    r = seasar_process("sitl", "--scenario", str(bad), "--lockstep", "--duration-s", "900", "--no-log")
    assert r.returncode == 2, (r.returncode, r.stdout[-2000:], r.stderr[-2000:])
    assert "Traceback" not in r.stderr, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    line = lines[0]
    assert line.startswith(f"seasar: error: {bad}: "), line
    assert re.search(pattern, line), line
    assert len(line) < 600, line


def test_the_good_case_passes_the_same_checks(files: Path) -> None:
    """The cases above fail for what each breaks: the case as written loads (and reads both files)."""
    from seasar.sitl.scenario import load_scenario

    sc = load_scenario(str(files / "case.toml"))
    assert sc.sar.forcing.given == ("wind", "current")
    assert np.isclose(sc.sar.datum.lat_deg, -33.042)
