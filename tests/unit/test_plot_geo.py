"""The map panel of a SAR case (seasar.analysis.plot_geo): the POC's highest-probability regions against a
Gaussian's closed form, the smoothing against the density a histogram was drawn from, the latitude and
longitude ticks against pymap3d's tangent plane, the NM scale by hand, and the plot of a case on the earth
written from a log."""

from __future__ import annotations

import math
import re
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pymap3d
import pytest

from seasar.analysis import plot_geo
from seasar.bridges.recorder import McapRecorder, RunInfo
from seasar.bridges.zenoh import codecs, keys
from seasar.cli import main
from seasar.sitl.configlib import dumps_toml
from seasar.sitl.geo import LocalFrame
from seasar.sitl.scenario import load_scenario
from tests.helpers import raft_east_case

pytestmark = pytest.mark.timeout(120)

# Radii of the highest-probability discs of an isotropic 2-D Gaussian, in sigmas: sqrt(-2 ln(1 - q)).
R50_SIGMA = 1.1774
R90_SIGMA = 2.1460
S = 1_000_000_000


def _gaussian_grid(n: int, sigma: float) -> np.ndarray:
    x = np.arange(n) - (n - 1) / 2.0
    return np.exp(-(x[None, :] ** 2 + x[:, None] ** 2) / (2.0 * sigma**2))


def _region_radius(density: np.ndarray, level: float) -> float:
    """The radius of the disc of the same area as the cells at or above ``level`` [cells]."""
    return math.sqrt(np.count_nonzero(density >= level) / math.pi)


def test_hpd_levels_of_a_gaussian_are_its_50_and_90_percent_discs() -> None:
    sigma = 30.0
    d = _gaussian_grid(401, sigma)
    l50, l90 = plot_geo.hpd_levels(d, (0.5, 0.9))
    assert _region_radius(d, l50) / sigma == pytest.approx(R50_SIGMA, rel=0.01)
    assert _region_radius(d, l90) / sigma == pytest.approx(R90_SIGMA, rel=0.01)
    # the level is the density on the disc's rim: exp(-r^2 / 2) = 1 - q of the peak
    assert l50 == pytest.approx(0.5, rel=0.02) and l90 == pytest.approx(0.1, rel=0.02)
    # scaling the density scales the levels and leaves the regions
    assert plot_geo.hpd_levels(7.0 * d, (0.5,))[0] == pytest.approx(7.0 * l50)


def test_hpd_levels_refuse_an_empty_density_and_bad_shares() -> None:
    with pytest.raises(ValueError, match="no mass"):
        plot_geo.hpd_levels(np.zeros((4, 4)))
    with pytest.raises(ValueError, match="fractions"):
        plot_geo.hpd_levels(np.ones((4, 4)), (0.5, 1.5))


def test_a_smoothed_histogram_of_particles_has_the_gaussians_regions() -> None:
    """Particles from N(0, sigma^2 I) binned into cells (the POC map's speckle), smoothed by Scott's bandwidth:
    closer to the density they were drawn from than the raw cells, and its 50 % / 90 % regions the discs."""
    rng = np.random.default_rng(4)
    n, sigma, cells = 40_000, 12.0, 100
    pts = rng.normal(0.0, sigma, size=(n, 2)) + cells / 2.0
    hist, _, _ = np.histogram2d(pts[:, 0], pts[:, 1], bins=cells, range=[[0, cells], [0, cells]])
    poc = hist / n
    h = plot_geo.scott_sigma_cells(poc, n)
    assert h == pytest.approx(sigma * n ** (-1.0 / 6.0), rel=0.05)
    smooth = plot_geo.smooth_poc(poc, poc, h)  # no looks yet: the POC is the prior
    assert smooth.sum() == pytest.approx(poc.sum(), rel=1e-9)  # the area's edges reflect: no mass lost
    x = np.arange(cells) + 0.5 - cells / 2.0
    truth = np.exp(-(x[None, :] ** 2 + x[:, None] ** 2) / (2 * sigma**2)) / (2 * math.pi * sigma**2)
    err_raw = np.sqrt(np.mean((poc - truth) ** 2))
    err_smooth = np.sqrt(np.mean((smooth - truth) ** 2))
    assert err_smooth < 0.3 * err_raw
    l50, l90 = plot_geo.hpd_levels(smooth)
    sigma_seen = math.hypot(sigma, h)  # the kernel widens the cloud by its own spread
    assert _region_radius(smooth, l50) / sigma_seen == pytest.approx(R50_SIGMA, rel=0.04)
    assert _region_radius(smooth, l90) / sigma_seen == pytest.approx(R90_SIGMA, rel=0.04)


def test_the_searched_ground_stays_sharp_under_the_smoothing() -> None:
    """A Gaussian cloud searched along a strip 5 cells wide (a sweep of 500 m on 100 m cells) that left 10 % of its particles' weight there
    (what negative looks do): the smoothed POC is near the true one (the density times the strip's factor,
    renormalised), in the strip as well as out of it, and nearer than one Gaussian kernel over the POC."""
    rng = np.random.default_rng(7)
    n, sigma, cells = 40_000, 12.0, 100
    pts = rng.normal(0.0, sigma, size=(n, 2)) + cells / 2.0
    in_strip = (pts[:, 1] >= 47) & (pts[:, 1] < 52)  # columns 47 to 51
    w = np.where(in_strip, 0.1, 1.0)
    w /= w.sum()
    bins = {"bins": cells, "range": [[0, cells], [0, cells]]}
    prior = np.histogram2d(pts[:, 0], pts[:, 1], **bins)[0] / n
    poc = np.histogram2d(pts[:, 0], pts[:, 1], weights=w, **bins)[0]
    x = np.arange(cells) + 0.5 - cells / 2.0
    truth = np.exp(-(x[None, :] ** 2 + x[:, None] ** 2) / (2 * sigma**2))
    truth[:, 47:52] *= 0.1
    truth /= truth.sum()
    h = plot_geo.scott_sigma_cells(prior, n)
    ours = plot_geo.smooth_poc(poc, prior, h)
    plain = plot_geo.gaussian_smooth(poc, h)
    core = slice(35, 65)  # the cloud's middle, 2.5 sigma across
    ratio = ours[core, 49].mean() / ours[core, [40, 58]].mean()
    truth_ratio = truth[core, 49].mean() / truth[core, [40, 58]].mean()
    assert ratio == pytest.approx(truth_ratio, rel=0.25)
    assert plain[core, 49].mean() / plain[core, [40, 58]].mean() > 2 * truth_ratio  # one kernel fills it in

    away = np.r_[0:44, 55:cells]  # columns off the strip and its edges

    def rms(a: np.ndarray, cols: np.ndarray | slice = slice(None)) -> float:
        return float(np.sqrt(np.mean((a - truth)[:, cols] ** 2)))

    assert rms(ours) < 0.7 * min(rms(poc), rms(plain))
    assert rms(ours, away) < 0.25 * rms(poc, away)  # off the strip: the sampling noise smoothed away


def test_scott_bandwidth_by_hand() -> None:
    """sigma 10 cells, 4096 particles: 10 * 4096^(-1/6) = 10 / 4 = 2.5 cells; never below half a cell."""
    d = _gaussian_grid(201, 10.0)
    assert plot_geo.scott_sigma_cells(d, 4096) == pytest.approx(2.5, rel=0.01)
    assert plot_geo.scott_sigma_cells(d, 10**12) == 0.5
    assert plot_geo.scott_sigma_cells(np.zeros((5, 5)), 100) == 0.5


@pytest.mark.parametrize(
    ("value", "step", "text"),
    [
        (35.95, 1.0, "35°57'N"),
        (35.0 + 57.5 / 60, 0.5, "35°57.5'N"),
        (-120.5, 2.0, "120°30'W"),
        (35.999999, 1.0, "36°00'N"),  # 59.99994' rounds into the next degree
        (-(2 + 0.2 / 60), 0.1, "2°00.2'S"),
        (120.0, 60.0, "120°00'E"),
    ],
)
def test_tick_text(value: float, step: float, text: str) -> None:
    hemis = ("N", "S") if text.endswith(("N", "S")) else ("E", "W")
    assert plot_geo.tick_text(value, step, *hemis) == text


def _parse_dm(label: str) -> float:
    m = re.fullmatch(r"(\d+)°(\d+(?:\.\d+)?)'([NSEW])", label)
    assert m, label
    v = int(m.group(1)) + float(m.group(2)) / 60.0
    return -v if m.group(3) in "SW" else v


def _pymap3d_north_at(lat: float, lon0: float, lon1: float, east_m: float, origin: tuple) -> float:
    """Where the parallel ``lat`` crosses the line east = east_m in pymap3d's tangent plane (sea surface)."""
    lons = np.linspace(lon0, lon1, 4001)
    n, e, _ = pymap3d.geodetic2ned(np.full_like(lons, lat), lons, 0.0, *origin, 0.0)
    return float(np.interp(east_m, e, n))


def _pymap3d_east_at(lon: float, lat0: float, lat1: float, north_m: float, origin: tuple) -> float:
    """Where the meridian ``lon`` crosses the line north = north_m in pymap3d's tangent plane."""
    lats = np.linspace(lat0, lat1, 4001)
    n, e, _ = pymap3d.geodetic2ned(lats, np.full_like(lats, lon), 0.0, *origin, 0.0)
    return float(np.interp(north_m, n, e))


@pytest.mark.parametrize("origin", [(35.90, 120.70), (-17.0, 179.8), (61.0, -4.5)])
def test_ticks_sit_where_pymap3d_puts_their_parallels_and_meridians(origin: tuple[float, float]) -> None:
    """A 50 km panel (the long case's size) from -5 km: each tick's label is a round latitude (longitude),
    and its position is where pymap3d's tangent plane puts that parallel (meridian) on the panel's left
    (bottom) edge, to 0.5 m; 50 km east of the origin a parallel has curved ~100 m from a straight line."""
    frame = LocalFrame(*origin, "enu")
    fig, ax = plt.subplots()
    x0_km, x1_km, y0_km, y1_km = -5.0, 45.0, -5.0, 45.0
    ax.set_xlim(x0_km, x1_km)
    ax.set_ylim(y0_km, y1_km)
    plot_geo.geodetic_axes(ax, frame)
    ys, xs = ax.get_yticks(), ax.get_xticks()
    lats = [_parse_dm(t.get_text()) for t in ax.get_yticklabels()]
    lons = [_parse_dm(t.get_text()) for t in ax.get_xticklabels()]
    plt.close(fig)
    assert 3 <= len(lats) <= 6 and 3 <= len(lons) <= 5
    lat_span, lon_span = origin[0] + np.array([-0.2, 0.6]), origin[1] + np.array([-0.2, 0.9])
    for y, lat in zip(ys, lats, strict=True):
        assert abs(lat * 60 - round(lat * 60)) < 1e-6  # whole minutes at this size
        north = _pymap3d_north_at(lat, *lon_span, x0_km * 1e3, origin)
        assert y * 1e3 == pytest.approx(north, abs=0.5)
    for x, lon in zip(xs, lons, strict=True):
        lon_u = lon + 360.0 if lon < origin[1] - 90 else lon  # past 180 E the label reads W
        east = _pymap3d_east_at(lon_u, *lat_span, y0_km * 1e3, origin)
        assert x * 1e3 == pytest.approx(east, abs=0.5)
    assert all(np.diff(ys) > 0) and all(np.diff(xs) > 0)
    if origin[1] > 179:  # the panel crosses 180 degrees: its last meridians are labelled W
        assert min(lons) < 0 < max(lons)


def test_the_scale_bar_is_a_round_length_within_a_quarter_of_the_panel() -> None:
    assert plot_geo.scale_nm(8.7) == 1.0  # a quarter: 2.175 km = 1.17 NM
    assert plot_geo.scale_nm(50.0) == 5.0  # 12.5 km = 6.75 NM
    assert plot_geo.scale_nm(1.0) == 0.1  # 0.25 km = 0.135 NM


CASE = raft_east_case("raft-plot", seed=2, particles=2000)


def _write_case_log(path: Path, toml: str, name: str) -> None:
    """A 2-minute log of the case (its area laid as the SITL lays it, its epoch recorded as the SITL does): a
    UAV flying east over the area's middle, looking (theta 0) as it goes."""
    case = path.with_suffix(".toml")
    case.write_text(toml)
    sc = load_scenario(str(case))
    info = RunInfo(scenario=name, seed=2, policies={"search": "scripted"}, scenario_toml=dumps_toml(sc),
                   extra={"duration_s": "120"}, epoch_utc_ns=sc.epoch_utc_ns)  # fmt: skip
    with McapRecorder(path, info, flush_interval_s=None) as rec:
        for t in range(0, 121, 2):
            ts = t * S
            assert rec.write_message(keys.clock(), codecs.Clock(ts, ("uav/1", "usv/101")))
            east = 2000.0 + 40.0 * t
            state = codecs.VehicleState(ts, 1, 4000.0, east, -150.0, 0.0, 0.0, 150.0, battery_wh=90.0)
            assert rec.write_message(keys.telemetry("uav", 1), state)
            usv = codecs.VehicleState(ts, 101, 3000.0, 3000.0, 0.0, 0.0, 0.0, 0.0, battery_wh=900.0)
            assert rec.write_message(keys.telemetry("usv", 101), usv)
            if t % 10 == 0:
                r0, c0 = 39, int(east // 100)
                cells = tuple((r0 + dr, c0 + dc) for dr in range(3) for dc in range(3))
                look = codecs.Look(1, ts, cells, tuple(False for _ in cells))
                assert rec.write_message(keys.looks(1), codecs.Looks(ts, 1, (look,)))


def _plotted_map_axes(log: Path, png: Path, monkeypatch: pytest.MonkeyPatch):  # noqa: ANN202
    """Run ``seasar metrics LOG --plot PNG``; the map panel of the figure it drew."""
    seen = []
    close = plt.close
    monkeypatch.setattr(plt, "close", lambda fig=None: (seen.append(fig), close(fig))[-1])
    assert main(["metrics", str(log), "--plot", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    (fig,) = [f for f in seen if f is not None]
    return fig.axes[0]


def test_the_plot_of_a_case_on_the_earth_speaks_latitude_longitude_and_poc_regions(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    log = tmp_path / "earth.mcap"
    _write_case_log(log, CASE, "raft-plot")
    ax = _plotted_map_axes(log, tmp_path / "earth.png", monkeypatch)
    assert ax.get_xlabel() == "longitude (WGS 84)" and ax.get_ylabel() == "latitude (WGS 84)"
    assert all(t.get_text().endswith("E") for t in ax.get_xticklabels())
    assert all(t.get_text().endswith("N") for t in ax.get_yticklabels())
    labels = ax.get_legend_handles_labels()[1]
    assert "POC 50 % region" in labels and "POC 90 % region" in labels
    assert "2024-06-01T04:02:00Z" in ax.get_title()
    scale = [a for a in ax.artists if type(a).__name__ == "AnchoredSizeBar"]
    assert len(scale) == 1 and scale[0].txt_label.get_text() == "1 NM"  # a 10 km area: 1 NM bar


def test_a_case_in_local_metres_keeps_its_km_axes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    toml = (Path(__file__).parents[2] / "sitl" / "scenarios" / "drift-piw.toml").read_text()
    toml = toml.replace("[sar]\n", "[sar]\nparticles = 2000\n")
    log = tmp_path / "local.mcap"
    _write_case_log(log, toml, "drift-piw")
    ax = _plotted_map_axes(log, tmp_path / "local.png", monkeypatch)
    assert ax.get_xlabel() == "east [km]" and ax.get_ylabel() == "north [km]"
    assert not [a for a in ax.artists if type(a).__name__ == "AnchoredSizeBar"]
    assert "POC 50 % region" in ax.get_legend_handles_labels()[1]  # the density is every SAR case's
